//! The orchestrator's side of a node's channels: send a command, wait for the one reply,
//! and turn every way that can fail into a message that names the node.

use crate::launch::NodeProcess;
use crate::liveness::Liveness;
use crate::Error;
use iceoryx2::sample::Sample;
use schemas::services::{OrchestratorEnd, Svc, TransportError};
use schemas::wire::{Command, CommandKind, Reply, ReplyKind, PROTOCOL_VERSION};
use std::path::PathBuf;
use std::time::{Duration, Instant};

/// A node's answer, still in shared memory.
pub type ReplySample = Sample<Svc, [f64], Reply>;

pub struct NodeLink {
    pub process: NodeProcess,
    end: OrchestratorEnd,
    timeout: Duration,
    /// The solver the node runs, from its Hello.
    pub solver: String,
    /// The node positions it announced.
    pub x: Vec<f64>,
    /// Time spent waiting on this node's replies (exchange + its compute), seconds, per request.
    pub waits: Vec<f64>,
    /// The payload of the last state received.
    state: Vec<f64>,
    /// Where the node writes its checkpoint blob and reads one back (in the run's folder).
    scratch: PathBuf,
}

impl NodeLink {
    /// Wait for a freshly started node to open its ports and say Hello; `scratch` is the file
    /// its checkpoints pass through.
    pub fn connect(process: NodeProcess, end: OrchestratorEnd, timeout: Duration, scratch: PathBuf) -> Result<Self, Error> {
        let mut link = Self {
            process,
            end,
            timeout,
            solver: String::new(),
            x: Vec::new(),
            waits: Vec::new(),
            state: Vec::new(),
            scratch,
        };
        let role = link.process.role.clone();
        let mut watch = Watch::new(&mut link.process, timeout, "its connection");
        let connected = link.end.wait_for_peer(Duration::MAX, || watch.check());
        let silent = watch.silent;
        connected.map_err(|e| {
            let message = format!("the {role} node did not connect: {e}");
            match e {
                TransportError::PeerGone(m) if silent => Error::timeout(m),
                TransportError::Timeout(_) => Error::timeout(message),
                TransportError::PeerGone(_) => Error::node_died(message),
                TransportError::Ipc(_) => Error::ipc(message),
            }
        })?;
        let hello = link.receive("its hello")?;
        let h = *hello.user_header();
        match ReplyKind::from_u32(h.kind) {
            Some(ReplyKind::Hello) if h.value == PROTOCOL_VERSION => {
                link.solver = h.text();
                link.x = hello.payload().to_vec();
            }
            Some(ReplyKind::Hello) => {
                return Err(Error::protocol(format!(
                    "the {role} node speaks protocol {} but cosim speaks {PROTOCOL_VERSION}",
                    h.value
                )))
            }
            _ => {
                return Err(Error::protocol(format!(
                    "the {role} node sent {} instead of its hello",
                    describe(&h)
                )))
            }
        }
        Ok(link)
    }

    pub fn role(&self) -> &str {
        &self.process.role
    }

    /// Receive one reply; a `Reply::Error` becomes an error carrying the node's message.
    pub fn receive(&mut self, what: &str) -> Result<ReplySample, Error> {
        let role = self.process.role.clone();
        let start = Instant::now();
        let mut watch = Watch::new(&mut self.process, self.timeout, what);
        // No bound on the answer itself: a slow step is no fault, a silent node is.
        let received = self.end.receive(Duration::MAX, || watch.check());
        let silent = watch.silent;
        let sample = received.map_err(|e| match e {
            TransportError::Timeout(s) => Error::timeout(format!("the {role} node did not answer in {s:.1} s ({what})")),
            TransportError::PeerGone(m) if crate::stop::urgent() => interrupted(m),
            TransportError::PeerGone(m) if silent => Error::timeout(m),
            TransportError::PeerGone(m) => Error::node_died(m),
            // The wait is the orchestrator's own: the node did nothing wrong (yet).
            e => Error::ipc(format!("cosim's wait for the {role} node ({what}) failed: {e}")),
        })?;
        self.waits.push(start.elapsed().as_secs_f64());
        let h = *sample.user_header();
        if ReplyKind::from_u32(h.kind) == Some(ReplyKind::Error) {
            return Err(failed_at(&format!("the {role} node"), h.step, &h.text()));
        }
        Ok(sample)
    }

    /// Receive a `State` reply for `step`.
    pub fn receive_state(&mut self, step: u64) -> Result<ReplySample, Error> {
        let s = self.receive(&format!("the state of step {step}"))?;
        let h = *s.user_header();
        if ReplyKind::from_u32(h.kind) != Some(ReplyKind::State) || h.step != step {
            return Err(Error::protocol(format!(
                "the {} node sent {} where the state of step {step} was due",
                self.role(),
                describe(&h)
            )));
        }
        Ok(s)
    }

    /// Receive the `State` of `step` and keep a copy of its payload (the sample goes back to
    /// shared memory at once).
    fn keep_state(&mut self, step: u64) -> Result<(), Error> {
        let reply = self.receive_state(step)?;
        self.state.clear();
        self.state.extend_from_slice(reply.payload());
        Ok(())
    }

    /// Send a command with a payload of `len` values written by `fill`.
    pub fn send(&mut self, cmd: Command, len: usize, fill: impl FnOnce(&mut [f64])) -> Result<(), Error> {
        self.end
            .send(cmd, len, fill)
            .map_err(|e| Error::ipc(format!("sending to the {} node: {e}", self.role())))
    }

    /// Ask the node to finish, wait for its goodbye and for the process to exit 0.
    pub fn finish(&mut self, step: u64, t: f64) -> Result<(), Error> {
        self.send(Command::new(CommandKind::Finish, step, t, 0.0), 0, |_| {})?;
        let bye = self.receive("its goodbye")?;
        let kind = ReplyKind::from_u32(bye.user_header().kind);
        drop(bye);
        if kind != Some(ReplyKind::Bye) {
            return Err(Error::protocol(format!("the {} node did not say goodbye", self.role())));
        }
        let status = self.process.wait_exit(self.timeout)?;
        if !status.success() {
            return Err(Error::node_died(format!(
                "the {} node exited with {status} after finishing",
                self.role()
            )));
        }
        Ok(())
    }
}

impl crate::Participant for NodeLink {
    fn role(&self) -> &str {
        &self.process.role
    }

    fn solver(&self) -> &str {
        &self.solver
    }

    fn hello(&self) -> &[f64] {
        &self.x
    }

    fn start(&mut self) -> Result<(), Error> {
        self.keep_state(0)
    }

    fn advance(&mut self, cmd: Command, input: &[f64]) -> Result<(), Error> {
        self.send(cmd, input.len(), |p| p.copy_from_slice(input))?;
        self.keep_state(cmd.step)
    }

    fn state(&self) -> &[f64] {
        &self.state
    }

    fn last_wait(&self) -> Option<f64> {
        self.waits.last().copied()
    }

    fn finish(&mut self, step: u64, t: f64) -> Result<(), Error> {
        NodeLink::finish(self, step, t)
    }

    fn save(&mut self, step: u64, t: f64) -> Result<Vec<u8>, Error> {
        let path = schemas::checkpoint::path_to_payload(&self.scratch);
        self.send(Command::new(CommandKind::Save, step, t, 0.0), path.len(), |p| p.copy_from_slice(&path))?;
        let reply = self.receive("its checkpoint")?;
        let h = *reply.user_header();
        drop(reply);
        if ReplyKind::from_u32(h.kind) != Some(ReplyKind::Saved) || h.step != step {
            return Err(Error::protocol(format!(
                "the {} node sent {} where Saved (step {step}) was due",
                self.role(),
                describe(&h)
            )));
        }
        let read = std::fs::read(&self.scratch);
        let _ = std::fs::remove_file(&self.scratch);
        read.map_err(|e| Error::io(format!("the {} node's checkpoint {}: {e}", self.role(), self.scratch.display())))
    }

    fn load(&mut self, blob: &[u8], step: u64, t: f64) -> Result<(), Error> {
        std::fs::write(&self.scratch, blob).map_err(|e| Error::io(format!("{}: {e}", self.scratch.display())))?;
        let path = schemas::checkpoint::path_to_payload(&self.scratch);
        let sent = self.send(Command::new(CommandKind::Load, step, t, 0.0), path.len(), |p| p.copy_from_slice(&path));
        let loaded = sent.and_then(|()| self.keep_state(step));
        let _ = std::fs::remove_file(&self.scratch);
        loaded
    }
}

/// What a wait on a node checks between slices: a second signal, the process's death, and
/// its signs of life while it owes `what`.
struct Watch<'a> {
    process: &'a mut NodeProcess,
    liveness: Liveness,
    what: &'a str,
    /// The wait ended because the node showed no sign of life.
    silent: bool,
}

impl<'a> Watch<'a> {
    fn new(process: &'a mut NodeProcess, timeout: Duration, what: &'a str) -> Self {
        let liveness = Liveness::new(process.pid(), timeout);
        Self {
            process,
            liveness,
            what,
            silent: false,
        }
    }

    fn check(&mut self) -> Result<(), String> {
        if crate::stop::urgent() {
            return Err(format!("stopped at once by a second signal while waiting for {}", self.what));
        }
        self.process.check()?;
        self.liveness.check().map_err(|s| {
            self.silent = true;
            format!(
                "the {} node (pid {}) showed no sign of life for {:.1} s while it owed {}: {}",
                self.process.role,
                self.process.pid(),
                s.seconds,
                self.what,
                s.state
            )
        })
    }
}

fn describe(h: &Reply) -> String {
    match ReplyKind::from_u32(h.kind) {
        Some(k) => format!("{k:?} (step {})", h.step),
        None => format!("an unknown reply kind {}", h.kind),
    }
}

/// A solver's report of a failure at `step` as an error naming `who` (`the membrane node`):
/// a report that starts with `step N` names its own step.
pub fn failed_at(who: &str, step: u64, text: &str) -> Error {
    Error::node_failed(match text.strip_prefix("step ") {
        Some(rest) => format!("{who} failed at step {rest}"),
        None => format!("{who} failed at step {step}: {text}"),
    })
}

/// The run stopped by a second signal, with `message`.
fn interrupted(message: String) -> Error {
    let signal = crate::stop::requested().unwrap_or(signal_hook::consts::SIGINT);
    Error::Interrupted {
        signal,
        failure: crate::error::Failure { message, log: None },
    }
}
