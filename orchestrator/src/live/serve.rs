//! `cosim serve`: a finished log played over the live server, so that a log on another
//! machine can be watched without copying it. Playback starts when the first client
//! subscribes to a channel, at the chosen speed (simulated seconds per wall second); the
//! viewer's playback bar pauses, plays, seeks and changes the speed (the protocol's
//! playback control). At the end of the log the server keeps serving until it is stopped
//! (Ctrl-C), or stops there with `once`.

use super::{Live, Playback};
use crate::logread::LogFile;
use crate::Error;
use foxglove::websocket::{
    ChannelView, Client, PlaybackCommand, PlaybackControlRequest, PlaybackState, PlaybackStatus, ServerListener,
};
use foxglove::Schema;
use std::net::SocketAddr;
use std::path::Path;
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

/// The player looks for a stop at least this often.
const NAP: Duration = Duration::from_millis(100);

#[derive(Debug, Clone, PartialEq)]
pub struct ServeOptions {
    pub addr: SocketAddr,
    /// Simulated seconds per wall second.
    pub speed: f64,
    /// Stop at the end of the log instead of serving on.
    pub once: bool,
}

/// What [`serve`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct Served {
    /// Messages sent (a seek back sends some again).
    pub sent: usize,
    /// The log's messages.
    pub messages: usize,
}

struct Channel {
    topic: String,
    encoding: String,
    schema: Option<Schema>,
}

/// A log's channels and messages, in log-time order.
struct Messages {
    channels: Vec<Channel>,
    /// (channel, log time ns, data)
    list: Vec<(usize, u64, Vec<u8>)>,
}

impl Messages {
    fn read(log: &LogFile) -> Result<Self, Error> {
        let bad = |e: String| Error::bad_input(format!("{}: {e}", log.name));
        let stream = mcap::MessageStream::new(log.bytes()).map_err(|e| bad(format!("not a readable MCAP file: {e}")))?;
        let (mut channels, mut ids, mut list) = (Vec::<Channel>::new(), Vec::<u16>::new(), Vec::new());
        for m in stream {
            // A torn end (a killed run's log) plays up to where it breaks off.
            let Ok(m) = m else { break };
            let index = match ids.iter().position(|&id| id == m.channel.id) {
                Some(i) => i,
                None => {
                    ids.push(m.channel.id);
                    channels.push(Channel {
                        topic: m.channel.topic.clone(),
                        encoding: m.channel.message_encoding.clone(),
                        schema: m.channel.schema.as_ref().map(|s| Schema::new(&s.name, &s.encoding, s.data.to_vec())),
                    });
                    channels.len() - 1
                }
            };
            list.push((index, m.log_time, m.data.into_owned()));
        }
        if list.is_empty() {
            return Err(bad("the log holds no message to serve".into()));
        }
        list.sort_by_key(|m| m.1);
        Ok(Self { channels, list })
    }

    fn range(&self) -> (u64, u64) {
        (self.list[0].1, self.list[self.list.len() - 1].1)
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum Status {
    /// No client has subscribed yet.
    Waiting,
    Playing,
    Paused,
    Ended,
}

/// Where playback stands: the next message to send, and the wall instant at which log time
/// `anchor.1` is (was) played.
struct Clock {
    status: Status,
    speed: f64,
    next: usize,
    anchor: (Instant, u64),
    range: (u64, u64),
}

impl Clock {
    /// The log time playing now.
    fn now(&self) -> u64 {
        let (wall, t) = self.anchor;
        let t = match self.status {
            Status::Playing => t.saturating_add((wall.elapsed().as_secs_f64() * self.speed * 1e9) as u64),
            _ => t,
        };
        t.clamp(self.range.0, self.range.1)
    }

    /// The wall instant log time `t` is due.
    fn due(&self, t: u64) -> Instant {
        let (wall, t0) = self.anchor;
        wall + Duration::from_secs_f64(t.saturating_sub(t0) as f64 / 1e9 / self.speed)
    }

    /// The state to tell the clients, at log time `current_time`.
    fn state(&self, current_time: u64, did_seek: bool, request_id: Option<String>) -> PlaybackState {
        PlaybackState {
            status: match self.status {
                Status::Playing => PlaybackStatus::Playing,
                Status::Waiting | Status::Paused => PlaybackStatus::Paused,
                Status::Ended => PlaybackStatus::Ended,
            },
            current_time,
            playback_speed: self.speed as f32,
            did_seek,
            request_id,
        }
    }
}

/// The clock, shared by the player and the server's listener.
struct Shared {
    clock: Mutex<Clock>,
    wake: Condvar,
    /// Each message's log time, for seeks.
    times: Vec<u64>,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Clock> {
        self.clock.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Apply a viewer's request: speed, then seek, then play or pause.
    fn control(&self, request: PlaybackControlRequest) -> PlaybackState {
        let mut c = self.lock();
        let now = c.now();
        if request.playback_speed.is_finite() && request.playback_speed > 0.0 {
            c.speed = f64::from(request.playback_speed);
        }
        let mut at = now;
        if let Some(seek) = request.seek_time {
            at = seek.clamp(c.range.0, c.range.1);
            c.next = self.times.partition_point(|&t| t < at);
        }
        c.status = match request.playback_command {
            PlaybackCommand::Pause => Status::Paused,
            PlaybackCommand::Play if c.status == Status::Ended && request.seek_time.is_none() => {
                // Play at the end: from the start again.
                (at, c.next) = (c.range.0, 0);
                Status::Playing
            }
            PlaybackCommand::Play => Status::Playing,
        };
        c.anchor = (Instant::now(), at);
        self.wake.notify_all();
        c.state(at, request.seek_time.is_some(), Some(request.request_id))
    }
}

struct Listener(Arc<Shared>);

impl ServerListener for Listener {
    fn on_subscribe(&self, _client: Client, _channel: ChannelView) {
        let mut c = self.0.lock();
        if c.status == Status::Waiting {
            c.status = Status::Playing;
            c.anchor = (Instant::now(), c.range.0);
            self.0.wake.notify_all();
        }
    }

    fn on_playback_control_request(&self, request: PlaybackControlRequest) -> Option<PlaybackState> {
        Some(self.0.control(request))
    }
}

/// What the player does next.
enum Next {
    Send(usize),
    Wait(Duration),
    /// The end was reached just now.
    Ended,
    Stop,
}

/// Serve the log at `path` as `options` say, until the end (`once`) or a stop signal;
/// `started` is told the address once the server listens.
pub fn serve(path: &Path, options: &ServeOptions, started: impl FnOnce(SocketAddr, usize, (u64, u64))) -> Result<Served, Error> {
    if !(options.speed > 0.0 && options.speed.is_finite()) {
        return Err(Error::bad_input(format!("--speed {}: give a positive speed", options.speed)));
    }
    let log = LogFile::open(path)?;
    let messages = Messages::read(&log)?;
    let range = messages.range();
    let shared = Arc::new(Shared {
        clock: Mutex::new(Clock {
            status: Status::Waiting,
            speed: options.speed,
            next: 0,
            anchor: (Instant::now(), range.0),
            range,
        }),
        wake: Condvar::new(),
        times: messages.list.iter().map(|m| m.1).collect(),
    });
    let playback = Playback {
        range,
        listener: Arc::new(Listener(shared.clone())),
    };
    let mut live = Live::start_with(options.addr, &log.name, Some(playback))?;
    for ch in &messages.channels {
        live.offer(&ch.topic, &ch.encoding, ch.schema.clone())?;
    }
    started(live.addr(), messages.list.len(), range);
    let mut sent = 0;
    loop {
        match next(&shared, messages.list.len(), options.once) {
            Next::Send(i) => {
                let (channel, t, data) = &messages.list[i];
                let ch = &messages.channels[*channel];
                live.publish(&ch.topic, &ch.encoding, || ch.schema.clone(), *t, data)?;
                sent += 1;
            }
            Next::Wait(d) => {
                let c = shared.lock();
                drop(shared.wake.wait_timeout(c, d.min(NAP)));
            }
            Next::Ended => {
                let c = shared.lock();
                let state = c.state(c.now(), false, None);
                drop(c);
                if let Some(h) = live.handle() {
                    h.broadcast_playback_state(state);
                }
            }
            Next::Stop => break,
        }
    }
    Ok(Served {
        sent,
        messages: messages.list.len(),
    })
}

/// The player's next move over `n` messages.
fn next(shared: &Shared, n: usize, once: bool) -> Next {
    if crate::stop::requested().is_some() {
        return Next::Stop;
    }
    let mut c = shared.lock();
    match c.status {
        Status::Playing if c.next >= n => {
            c.status = Status::Ended;
            c.anchor = (Instant::now(), c.range.1);
            Next::Ended
        }
        Status::Playing => {
            let due = c.due(shared.times[c.next]);
            let now = Instant::now();
            if due > now {
                return Next::Wait(due - now);
            }
            c.next += 1;
            Next::Send(c.next - 1)
        }
        Status::Ended if once => Next::Stop,
        Status::Waiting | Status::Paused | Status::Ended => Next::Wait(NAP),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn shared(status: Status, times: Vec<u64>) -> Shared {
        let range = (times[0], times[times.len() - 1]);
        Shared {
            clock: Mutex::new(Clock {
                status,
                speed: 1.0,
                next: 0,
                anchor: (Instant::now(), range.0),
                range,
            }),
            wake: Condvar::new(),
            times,
        }
    }

    fn request(command: PlaybackCommand, speed: f32, seek: Option<u64>) -> PlaybackControlRequest {
        PlaybackControlRequest {
            playback_command: command,
            playback_speed: speed,
            seek_time: seek,
            request_id: "r".into(),
        }
    }

    #[test]
    fn a_seek_moves_to_the_first_message_at_or_after_it_and_pause_holds_the_time() {
        let s = shared(Status::Playing, vec![0, 10, 20, 30, 40]);
        let state = s.control(request(PlaybackCommand::Pause, 2.0, Some(25)));
        assert_eq!(state.status, PlaybackStatus::Paused);
        assert_eq!((state.current_time, state.playback_speed, state.did_seek), (25, 2.0, true));
        assert_eq!(s.lock().next, 3);
        assert!(matches!(next(&s, 5, false), Next::Wait(_)));
        // Seeks outside the log land on its ends; a bad speed is ignored.
        let state = s.control(request(PlaybackCommand::Pause, f32::NAN, Some(1000)));
        assert_eq!((state.current_time, state.playback_speed), (40, 2.0));
        assert_eq!(s.lock().next, 4, "the last message, at the end time, is still to play");
    }

    #[test]
    fn playing_sends_every_message_in_order_then_ends_and_play_starts_again() {
        let s = shared(Status::Playing, vec![0, 0, 1, 2]);
        let mut sent = Vec::new();
        loop {
            match next(&s, 4, true) {
                Next::Send(i) => sent.push(i),
                Next::Wait(d) => std::thread::sleep(d),
                Next::Ended => {}
                Next::Stop => break,
            }
        }
        assert_eq!(sent, [0, 1, 2, 3]);
        assert_eq!(s.lock().status, Status::Ended);
        let state = s.control(request(PlaybackCommand::Play, 1.0, None));
        assert_eq!((state.status, state.current_time), (PlaybackStatus::Playing, 0));
        assert_eq!(s.lock().next, 0);
    }
}
