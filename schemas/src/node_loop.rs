//! The node side of the protocol as one state machine, so that every node built on this
//! crate answers commands the same way: steps in order, repeats a step from its save when
//! asked for a later coupling iteration, reports failures with the step, and stops on Finish.

use crate::checkpoint;
use crate::scene::Scene;
use crate::services::{create_node, NodeArgs, NodeEnd, Svc, TransportError};
use crate::wire::{Command, CommandKind, Reply, ReplyKind, FLAG_SNAPSHOT};
use serde::de::DeserializeOwned;
use serde::Serialize;
use std::time::{Duration, Instant};

/// What every node starts from: the scene it was given, its waits, its iceoryx2 node.
pub struct NodeSetup {
    pub scene: Scene,
    /// Longest wait for the orchestrator to connect or answer (`run.timeout`).
    pub timeout: Duration,
    /// How long a wait spins before blocking (`run.spin_us`).
    pub spin: Duration,
    pub node: iceoryx2::node::Node<Svc>,
    /// [`checkpoint::scene_hash`] of the scene: a checkpoint of another scene is refused.
    pub scene_hash: String,
}

impl NodeSetup {
    /// Read and check the scene file named in `args`, and create the node for its run and role.
    pub fn open(args: &NodeArgs) -> Result<Self, String> {
        let file = args.scene.display().to_string();
        let text = std::fs::read_to_string(&args.scene).map_err(|e| format!("{file}: {e}"))?;
        let scene = Scene::load(&file, &text, &[]).map_err(|e| e.to_string())?;
        let timeout = Duration::from_secs_f64(scene.run.timeout);
        let spin = Duration::from_micros(scene.run.spin_us);
        let node = create_node(&args.run, &args.role).map_err(|e| e.to_string())?;
        Ok(Self {
            scene_hash: checkpoint::scene_hash(&scene),
            scene,
            timeout,
            spin,
            node,
        })
    }
}

/// What a solver gives the protocol loop.
pub trait Stepper {
    /// A saved state to repeat a step from.
    type Saved;
    /// Index of the current state (0 before the first step).
    fn step_index(&self) -> u64;
    fn time(&self) -> f64;
    fn save(&self) -> Self::Saved;
    /// The step index a save was taken at.
    fn saved_step(saved: &Self::Saved) -> u64;
    fn restore(&mut self, saved: &Self::Saved);
    /// Take the step `cmd` asks for, with the command's payload as input.
    fn advance(&mut self, cmd: &Command, input: &[f64]) -> Result<(), String>;
    /// Length of the `State` payload for these command flags.
    fn state_len(&self, flags: u32) -> usize;
    /// Write the `State` payload; `seconds` is the wall time of the step just taken.
    fn write_state(&self, flags: u32, seconds: f64, out: &mut [f64]);
    /// What a checkpoint holds: the saved state and whatever else a later step reads (kept
    /// apart from [`Stepper::Saved`] when it is costly to copy every step).
    type Durable: Serialize + DeserializeOwned;
    fn durable(&self) -> Self::Durable;
    /// Carry on from `d` as if the steps up to it had just been taken here.
    fn resume(&mut self, d: Self::Durable) -> Result<(), String>;
}

/// The checkpoint blob of `s` in `role`, of the scene hashed `scene_hash`.
pub fn save_blob<S: Stepper>(s: &S, role: &str, scene_hash: &str) -> Result<Vec<u8>, String> {
    checkpoint::encode(role, scene_hash, s.step_index(), &s.durable()).map_err(|e| e.to_string())
}

/// Carry `s` on from the checkpoint blob `bytes` (`what` names it in messages); the step loaded.
pub fn load_blob<S: Stepper>(s: &mut S, bytes: &[u8], role: &str, scene_hash: &str, what: &str) -> Result<u64, String> {
    let (header, d) = checkpoint::decode::<S::Durable>(bytes, role, Some(scene_hash)).map_err(|e| format!("{what}: {e}"))?;
    s.resume(d).map_err(|e| format!("{what}: {e}"))?;
    if s.step_index() != header.step {
        return Err(format!("{what}: says step {} but holds step {}", header.step, s.step_index()));
    }
    Ok(header.step)
}

/// Send a `State` reply for the current state.
pub fn send_state<S: Stepper>(end: &NodeEnd, s: &S, flags: u32, seconds: f64) -> Result<(), String> {
    let header = Reply::new(ReplyKind::State, s.step_index(), s.time(), "");
    end.send(header, s.state_len(flags), |out| s.write_state(flags, seconds, out))
        .map_err(|e| e.to_string())
}

/// The save a step is repeated from: iteration 0 of a step starts it from the current state
/// and saves that; a later iteration of the same step (implicit coupling) restores the save.
/// The node loop and an in-process caller keep one each, so both repeat steps alike.
pub struct Repeats<S: Stepper> {
    saved: Option<S::Saved>,
}

impl<S: Stepper> Default for Repeats<S> {
    fn default() -> Self {
        Self { saved: None }
    }
}

impl<S: Stepper> Repeats<S> {
    /// Get `s` ready for the `Advance` command `cmd`; Err says why the command is out of turn.
    pub fn prepare(&mut self, s: &mut S, cmd: &Command) -> Result<(), String> {
        if cmd.iteration == 0 {
            let expected = s.step_index() + 1;
            if cmd.step != expected {
                return Err(format!("asked for step {} but the next step is {expected}", cmd.step));
            }
            self.saved = Some(s.save());
            return Ok(());
        }
        match &self.saved {
            Some(c) if S::saved_step(c) + 1 == cmd.step => {
                s.restore(c);
                Ok(())
            }
            _ => Err(format!(
                "asked to repeat step {} (iteration {}), which was not started",
                cmd.step, cmd.iteration
            )),
        }
    }
}

/// Who a node is, for its checkpoints: its role and the hash of its scene.
pub struct Identity<'a> {
    pub role: &'a str,
    pub scene_hash: &'a str,
}

/// `Save`: write the blob to the command's path and say `Saved`.
fn save_to<S: Stepper>(end: &NodeEnd, s: &S, id: &Identity, payload: &[f64]) -> Result<(), String> {
    let path = checkpoint::path_from_payload(payload)?;
    let blob = save_blob(s, id.role, id.scene_hash)?;
    checkpoint::write_file(&path, &blob).map_err(|e| format!("cannot write the checkpoint {}: {e}", path.display()))?;
    end.send(Reply::new(ReplyKind::Saved, s.step_index(), s.time(), ""), 0, |_| {})
        .map_err(|e| e.to_string())
}

/// `Load`: read the blob at the command's path, carry on from it, send its state.
fn load_from<S: Stepper>(end: &NodeEnd, s: &mut S, id: &Identity, payload: &[f64]) -> Result<(), String> {
    let path = checkpoint::path_from_payload(payload)?;
    let what = format!("the checkpoint {}", path.display());
    let bytes = std::fs::read(&path).map_err(|e| format!("{what}: {e}"))?;
    load_blob(s, &bytes, id.role, id.scene_hash, &what)?;
    send_state(end, s, FLAG_SNAPSHOT, 0.0)
}

/// Answer commands until `Finish` (Ok) or a failure (reported to the orchestrator, then Err).
/// The wait for a command lasts as long as the orchestrator lives (`alive` ends it when it
/// is gone): it may be waiting for the other node's long step, and it is the one that
/// decides when a node has been silent too long.
pub fn serve<S: Stepper>(
    end: &NodeEnd,
    s: &mut S,
    id: &Identity,
    mut alive: impl FnMut() -> Result<(), String>,
) -> Result<(), String> {
    let mut repeats = Repeats::<S>::default();
    loop {
        let sample = end.receive(Duration::MAX, &mut alive).map_err(|e| match e {
            TransportError::PeerGone(m) => m,
            e => format!("this node's wait for the orchestrator's next command failed: {e}"),
        })?;
        let cmd: Command = *sample.user_header();
        match CommandKind::from_u32(cmd.kind) {
            Some(CommandKind::Advance) => {
                if let Err(msg) = repeats.prepare(s, &cmd) {
                    return Err(end.report_error(cmd.step, cmd.t, msg));
                }
                let start = Instant::now();
                let result = s.advance(&cmd, sample.payload());
                drop(sample);
                if let Err(e) = result {
                    return Err(end.report_error(cmd.step, cmd.t, e));
                }
                send_state(end, s, cmd.flags, start.elapsed().as_secs_f64())?;
            }
            Some(kind @ (CommandKind::Save | CommandKind::Load)) => {
                let result = match kind {
                    CommandKind::Save => save_to(end, s, id, sample.payload()),
                    _ => load_from(end, s, id, sample.payload()),
                };
                drop(sample);
                if let Err(e) = result {
                    return Err(end.report_error(cmd.step, cmd.t, e));
                }
            }
            Some(CommandKind::Finish) => {
                drop(sample);
                end.send(Reply::new(ReplyKind::Bye, s.step_index(), s.time(), ""), 0, |_| {})
                    .map_err(|e| e.to_string())?;
                return Ok(());
            }
            None => {
                let msg = format!("unknown command kind {}", cmd.kind);
                return Err(end.report_error(cmd.step, cmd.t, msg));
            }
        }
    }
}
