//! Watching a run in Foxglove while it runs: a WebSocket server speaking the
//! `foxglove.websocket.v1` protocol (the `foxglove` crate's) that offers every channel of the
//! run's log, with the log's schemas, as the run writes it (`cosim run --live`), or plays a
//! finished log ([`serve()`], `cosim serve`).
//!
//! Message times and the server's clock are simulation time, nanoseconds from t = 0, as in
//! the log. A client never holds the run back: publishing copies a message into the queue of
//! each client subscribed to its channel and returns; a client that reads slower than the run
//! writes loses the oldest messages of its queue of [`BACKLOG`] (the crate's policy). The
//! server runs on a runtime of its own with one worker thread, so it takes no solver's core.

mod pace;
mod serve;

pub use pace::Pace;
pub use serve::{serve, ServeOptions};

use crate::Error;
use foxglove::websocket::{Capability, ServerListener};
use foxglove::{ChannelBuilder, Context, PartialMetadata, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use std::collections::HashMap;
use std::net::SocketAddr;
use std::sync::Arc;
use std::time::Duration;

/// Where `--live` serves without an address.
pub const DEFAULT_ADDR: &str = "127.0.0.1:8765";

/// Messages queued for each client before its oldest are dropped.
pub const BACKLOG: usize = 1024;

/// How long a stopping server waits for its clients to take the close.
const CLOSE_WAIT: Duration = Duration::from_secs(2);

/// How long a stopping server with clients lets their queues drain first: the crate drops
/// what is queued when it stops, and tells no queue's length.
const DRAIN: Duration = Duration::from_secs(1);

/// A running server and the channels it offers.
pub struct Live {
    context: Arc<Context>,
    /// `None` once stopped.
    server: Option<WebSocketServerHandle>,
    runtime: Option<tokio::runtime::Runtime>,
    channels: HashMap<String, Arc<RawChannel>>,
    addr: SocketAddr,
    /// The last time sent to the clients' clocks.
    time: Option<u64>,
}

/// A log's time range and the listener that takes a viewer's play, pause and seek.
pub(crate) struct Playback {
    pub range: (u64, u64),
    pub listener: Arc<dyn ServerListener>,
}

impl Live {
    /// Serve on `addr` (port 0: a free port, [`Live::addr`] says which) under `name`.
    pub fn start(addr: SocketAddr, name: &str) -> Result<Self, Error> {
        Self::start_with(addr, name, None)
    }

    pub(crate) fn start_with(addr: SocketAddr, name: &str, playback: Option<Playback>) -> Result<Self, Error> {
        let cannot = |e: String| Error::io(format!("cannot serve on {addr}: {e}"));
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(1)
            .thread_name("cosim-live")
            .enable_all()
            .build()
            .map_err(|e| cannot(e.to_string()))?;
        let context = Context::new();
        let mut server = WebSocketServer::new()
            .name(name)
            .bind(addr.ip().to_string(), addr.port())
            .context(&context)
            .capabilities([Capability::Time])
            .message_backlog_size(BACKLOG)
            .tokio_runtime(runtime.handle());
        if let Some(p) = playback {
            server = server.playback_time_range(p.range.0, p.range.1).listener(p.listener);
        }
        let handle = server.start_blocking().map_err(|e| cannot(e.to_string()))?;
        Ok(Self {
            addr: SocketAddr::new(addr.ip(), handle.port()),
            context,
            server: Some(handle),
            runtime: Some(runtime),
            channels: HashMap::new(),
            time: None,
        })
    }

    /// The address it listens on.
    pub fn addr(&self) -> SocketAddr {
        self.addr
    }

    /// Clients connected now.
    pub fn clients(&self) -> usize {
        self.server.as_ref().map_or(0, |s| s.client_count())
    }

    pub(crate) fn handle(&self) -> Option<&WebSocketServerHandle> {
        self.server.as_ref()
    }

    /// Offer `topic` (its schema from `schema`, asked once) if not yet offered, and send
    /// `data`, one encoded message logged at `log_time` ns, to the clients subscribed to it;
    /// the clients' clocks move to `log_time`.
    pub fn publish(
        &mut self,
        topic: &str,
        encoding: &str,
        schema: impl FnOnce() -> Option<Schema>,
        log_time: u64,
        data: &[u8],
    ) -> Result<(), Error> {
        if !self.channels.contains_key(topic) {
            self.offer(topic, encoding, schema())?;
        }
        self.channels[topic].log_with_meta(data, PartialMetadata::with_log_time(log_time));
        self.tick(log_time);
        Ok(())
    }

    /// Advertise `topic` to the clients (again: no change).
    pub fn offer(&mut self, topic: &str, encoding: &str, schema: Option<Schema>) -> Result<(), Error> {
        if self.channels.contains_key(topic) {
            return Ok(());
        }
        let channel = ChannelBuilder::new(topic)
            .message_encoding(encoding)
            .schema(schema)
            .context(&self.context)
            .build_raw()
            .map_err(|e| Error::io(format!("live server: cannot offer {topic}: {e}")))?;
        self.channels.insert(topic.to_string(), channel);
        Ok(())
    }

    /// Move the clients' clocks to `log_time` ns (when it changed).
    pub fn tick(&mut self, log_time: u64) {
        if self.time != Some(log_time) {
            self.time = Some(log_time);
            if let Some(s) = &self.server {
                s.broadcast_time(log_time);
            }
        }
    }
}

impl Drop for Live {
    /// Let the clients' queues drain, close every client's connection and the listening
    /// socket, then the runtime.
    fn drop(&mut self) {
        if self.clients() > 0 {
            std::thread::sleep(DRAIN);
        }
        for c in self.channels.values() {
            c.close();
        }
        let (Some(server), Some(runtime)) = (self.server.take(), self.runtime.take()) else {
            return;
        };
        let stopping = server.stop();
        runtime.block_on(async {
            let _ = tokio::time::timeout(CLOSE_WAIT, stopping.wait()).await;
        });
        runtime.shutdown_timeout(CLOSE_WAIT);
    }
}
