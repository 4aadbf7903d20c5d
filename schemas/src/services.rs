//! How the services of one run are named and opened, and the one way to wait on them.
//!
//! Each node role has four services, all named under `cosim/<run>/<role>/` so that two runs
//! never share one: `cmd` (orchestrator -> node, [`Command`] header), `reply` (node ->
//! orchestrator, [`Reply`] header), and two event services `cmd-ev` / `reply-ev` that wake the
//! receiver. Both sides open them through [`Endpoint::orchestrator`] / [`Endpoint::node`], so
//! their settings always agree. A receive spins for a short while (cheap when the answer is
//! quick) and then blocks on the event, waking at least every [`POLL`] to check the peer.

use crate::wire::{Command, Reply, ReplyKind};
use iceoryx2::port::listener::{Listener, ListenerWaitError};
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::sample::Sample;
use std::fmt::Debug;
use std::time::{Duration, Instant};

/// The iceoryx2 service flavour of every cosim channel: inter-process.
pub type Svc = ipc::Service;

/// Longest uninterrupted block while waiting, so liveness checks run often.
pub const POLL: Duration = Duration::from_millis(20);

/// The settings both ends give every service (docs/protocol.md lists them for nodes in other
/// languages: a service only opens when they agree). Data services (`cmd`, `reply`): one
/// publisher, one subscriber, no history, this many samples buffered at the subscriber.
pub const MAX_PUBLISHERS: usize = 1;
pub const MAX_SUBSCRIBERS: usize = 1;
pub const HISTORY_SIZE: usize = 0;
pub const BUFFER_SIZE: usize = 4;
/// Samples a publisher may hold on loan at once.
pub const MAX_LOANED_SAMPLES: usize = 2;
/// Event services (`cmd-ev`, `reply-ev`): one notifier, one listener.
pub const MAX_NOTIFIERS: usize = 1;
pub const MAX_LISTENERS: usize = 1;

/// Transport failures, each saying what was being waited for.
#[derive(Debug, Clone, thiserror::Error)]
pub enum TransportError {
    #[error("timed out after {0:.1} s")]
    Timeout(f64),
    #[error("{0}")]
    PeerGone(String),
    #[error("shared memory: {0}")]
    Ipc(String),
}

fn ipc<E: Debug>(what: &str) -> impl FnOnce(E) -> TransportError + '_ {
    move |e| TransportError::Ipc(format!("{what}: {e:?}"))
}

/// The name of one service of a run.
pub fn service_name(run: &str, role: &str, what: &str) -> String {
    format!("cosim/{run}/{role}/{what}")
}

/// Create this process's iceoryx2 node, named after the run and role so `iox2 node list`
/// shows who is who. Quiet unless IOX2_LOG_LEVEL says otherwise.
pub fn create_node(run: &str, role: &str) -> Result<Node<Svc>, TransportError> {
    set_log_level_from_env_or(LogLevel::Error);
    let name = format!("cosim-{run}-{role}");
    let name: NodeName = name.as_str().try_into().map_err(ipc("node name"))?;
    NodeBuilder::new()
        .name(&name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<Svc>()
        .map_err(ipc("create node"))
}

/// One side of a role's channel pair: sends `Tx` headers, receives `Rx` headers.
pub struct Endpoint<Tx: Debug + Default + ZeroCopySend + 'static, Rx: Debug + ZeroCopySend + 'static> {
    publisher: Publisher<Svc, [f64], Tx>,
    subscriber: Subscriber<Svc, [f64], Rx>,
    notifier: Notifier<Svc>,
    listener: Listener<Svc>,
    tx_service: iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [f64], Tx>,
    tx_event: iceoryx2::service::port_factory::event::PortFactory<Svc>,
    spin: Duration,
}

/// The orchestrator's end of a node's channels.
pub type OrchestratorEnd = Endpoint<Command, Reply>;
/// A node's end of its channels.
pub type NodeEnd = Endpoint<Reply, Command>;

fn data_service<H: Debug + ZeroCopySend + 'static>(
    node: &Node<Svc>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::publish_subscribe::PortFactory<Svc, [f64], H>, TransportError> {
    let sn: ServiceName = name.try_into().map_err(ipc("service name"))?;
    node.service_builder(&sn)
        .publish_subscribe::<[f64]>()
        .user_header::<H>()
        .max_publishers(MAX_PUBLISHERS)
        .max_subscribers(MAX_SUBSCRIBERS)
        .history_size(HISTORY_SIZE)
        .subscriber_max_buffer_size(BUFFER_SIZE)
        .open_or_create()
        .map_err(ipc(name))
}

fn event_service(
    node: &Node<Svc>,
    name: &str,
) -> Result<iceoryx2::service::port_factory::event::PortFactory<Svc>, TransportError> {
    let sn: ServiceName = name.try_into().map_err(ipc("service name"))?;
    node.service_builder(&sn)
        .event()
        .max_notifiers(MAX_NOTIFIERS)
        .max_listeners(MAX_LISTENERS)
        .open_or_create()
        .map_err(ipc(name))
}

impl<Tx: Debug + Default + ZeroCopySend + 'static, Rx: Debug + ZeroCopySend + 'static> Endpoint<Tx, Rx> {
    fn open(
        node: &Node<Svc>,
        run: &str,
        role: &str,
        tx: &str,
        rx: &str,
        max_len: usize,
        spin: Duration,
    ) -> Result<Self, TransportError> {
        let tx_service = data_service::<Tx>(node, &service_name(run, role, tx))?;
        let rx_service = data_service::<Rx>(node, &service_name(run, role, rx))?;
        let tx_event = event_service(node, &service_name(run, role, &format!("{tx}-ev")))?;
        let rx_event = event_service(node, &service_name(run, role, &format!("{rx}-ev")))?;
        let publisher = tx_service
            .publisher_builder()
            .initial_max_slice_len(max_len.max(1))
            .allocation_strategy(AllocationStrategy::PowerOfTwo)
            .max_loaned_samples(MAX_LOANED_SAMPLES)
            .create()
            .map_err(ipc("publisher"))?;
        let subscriber = rx_service
            .subscriber_builder()
            .buffer_size(BUFFER_SIZE)
            .create()
            .map_err(ipc("subscriber"))?;
        let notifier = tx_event.notifier_builder().create().map_err(ipc("notifier"))?;
        let listener = rx_event.listener_builder().create().map_err(ipc("listener"))?;
        Ok(Self {
            publisher,
            subscriber,
            notifier,
            listener,
            tx_service,
            tx_event,
            spin,
        })
    }

    /// Whether the peer's receiving ports exist: messages sent before that are lost.
    pub fn peer_connected(&self) -> bool {
        self.tx_service.dynamic_config().number_of_subscribers() > 0
            && self.tx_event.dynamic_config().number_of_listeners() > 0
    }

    /// Send one message: `header`, and a payload of `len` values written by `fill`.
    pub fn send(&self, header: Tx, len: usize, fill: impl FnOnce(&mut [f64])) -> Result<(), TransportError> {
        let mut sample = self.publisher.loan_slice_uninit(len).map_err(ipc("loan"))?;
        *sample.user_header_mut() = header;
        let mut sample = sample.write_from_fn(|_| 0.0);
        fill(sample.payload_mut());
        sample.send().map_err(ipc("send"))?;
        self.notifier.notify().map_err(ipc("notify"))?;
        Ok(())
    }

    /// Wait for the next message until `timeout` has passed. `check` runs at least every
    /// [`POLL`] while blocked and ends the wait with its error (the peer died, say).
    pub fn receive(
        &self,
        timeout: Duration,
        mut check: impl FnMut() -> Result<(), String>,
    ) -> Result<Sample<Svc, [f64], Rx>, TransportError> {
        let start = Instant::now();
        loop {
            if let Some(s) = self.subscriber.receive().map_err(ipc("receive"))? {
                return Ok(s);
            }
            let waited = start.elapsed();
            if waited < self.spin {
                std::hint::spin_loop();
                continue;
            }
            check().map_err(TransportError::PeerGone)?;
            if waited >= timeout {
                return Err(TransportError::Timeout(waited.as_secs_f64()));
            }
            let block = POLL.min(timeout - waited);
            match self.listener.timed_wait(|_| {}, block) {
                // A signal (a stopped and continued process: Ctrl-Z, then fg) cut the wait
                // short: that is no failure; wait on.
                Ok(_) | Err(ListenerWaitError::InterruptSignal) => {}
                Err(e) => return Err(ipc("wait")(e)),
            }
        }
    }

    /// Wait until the peer's receiving ports exist, or fail like [`Endpoint::receive`].
    pub fn wait_for_peer(
        &self,
        timeout: Duration,
        mut check: impl FnMut() -> Result<(), String>,
    ) -> Result<(), TransportError> {
        let start = Instant::now();
        while !self.peer_connected() {
            check().map_err(TransportError::PeerGone)?;
            if start.elapsed() >= timeout {
                return Err(TransportError::Timeout(start.elapsed().as_secs_f64()));
            }
            std::thread::sleep(Duration::from_micros(200));
        }
        Ok(())
    }
}

impl OrchestratorEnd {
    /// The orchestrator's end for `role`; `max_len` is the longest payload it will send.
    pub fn orchestrator(
        node: &Node<Svc>,
        run: &str,
        role: &str,
        max_len: usize,
        spin: Duration,
    ) -> Result<Self, TransportError> {
        Self::open(node, run, role, "cmd", "reply", max_len, spin)
    }
}

impl NodeEnd {
    /// A node's end for `role`; `max_len` is the longest payload it will send.
    pub fn node(
        node: &Node<Svc>,
        run: &str,
        role: &str,
        max_len: usize,
        spin: Duration,
    ) -> Result<Self, TransportError> {
        Self::open(node, run, role, "reply", "cmd", max_len, spin)
    }
}

/// What a node is started with (the orchestrator appends these to any node command).
#[derive(Debug, Clone)]
pub struct NodeArgs {
    pub run: String,
    pub role: String,
    pub scene: std::path::PathBuf,
}

impl NodeArgs {
    /// Parse `--run ID --role ROLE --scene FILE` (in any order) from `args`.
    pub fn parse(args: impl IntoIterator<Item = String>) -> Result<Self, String> {
        let (mut run, mut role, mut scene) = (None, None, None);
        let mut it = args.into_iter();
        while let Some(a) = it.next() {
            let slot = match a.as_str() {
                "--run" => &mut run,
                "--role" => &mut role,
                "--scene" => &mut scene,
                other => {
                    return Err(format!(
                        "unexpected argument `{other}`; expected --run ID --role ROLE --scene FILE"
                    ))
                }
            };
            *slot = Some(it.next().ok_or_else(|| format!("`{a}` needs a value"))?);
        }
        Ok(Self {
            run: run.ok_or("missing --run ID")?,
            role: role.unwrap_or_else(|| "membrane".into()),
            scene: scene.ok_or("missing --scene FILE")?.into(),
        })
    }
}

/// The orchestrator is our parent: once it is gone (we were re-parented) nobody will ever
/// send another command, so stop instead of waiting out the timeout.
pub fn orphan_check() -> impl FnMut() -> Result<(), String> {
    let parent = std::os::unix::process::parent_id();
    move || {
        if std::os::unix::process::parent_id() != parent {
            Err("the orchestrator exited".into())
        } else {
            Ok(())
        }
    }
}

impl NodeEnd {
    /// Tell the orchestrator what went wrong (best effort: it may be gone); returns `msg`.
    pub fn report_error(&self, step: u64, t: f64, msg: String) -> String {
        let _ = self.send(Reply::new(ReplyKind::Error, step, t, &msg), 0, |_| {});
        msg
    }
}

/// Let a node outlive the signals a terminal sends its whole process group (Ctrl-C: SIGINT; a
/// closed terminal: SIGHUP): the orchestrator gets them too and tells the node to finish,
/// which it must live to hear. They only cut a wait short, which is retried.
pub fn outlive_terminal_signals() -> Result<(), String> {
    for signal in [signal_hook::consts::SIGINT, signal_hook::consts::SIGHUP] {
        let heard = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        signal_hook::flag::register(signal, heard).map_err(|e| format!("cannot catch signal {signal}: {e}"))?;
    }
    Ok(())
}
