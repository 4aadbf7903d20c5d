//! One solver as a run drives it, wherever it runs: a node process across shared memory
//! ([`crate::NodeLink`]), or a built-in solver stepped in this process ([`InProcess`]: the
//! membrane, the MPS fluid, the hydrostatic liquid). Both take and give the payloads of
//! `schemas::wire::layout`, so the run loop, the coupling scheme and the log cannot tell them
//! apart, and a built-in solver gives the same bits either way.

use crate::exchange::failed_at;
use crate::Error;
use fluid_node::hydrostatic::HydrostaticLiquid;
use fluid_node::node::FluidNode;
use membrane_node::model::Membrane;
use schemas::node_loop::{self, Repeats, Stepper};
use schemas::scene::Scene;
use schemas::wire::{layout, Command};
use std::time::Instant;

/// A solver's side of the protocol: a hello, the start state, then a state per `Advance`.
pub trait Participant {
    /// `membrane` or `fluid`.
    fn role(&self) -> &str;
    /// The solver's name, from its hello.
    fn solver(&self) -> &str;
    /// The payload of its hello: the membrane's node positions, the fluid's
    /// `layout::FluidHello`.
    fn hello(&self) -> &[f64];
    /// Take the start state (step 0).
    fn start(&mut self) -> Result<(), Error>;
    /// Take step `cmd.step` with `input` (`cmd.iteration` 0), or repeat it from where it
    /// started (a later iteration).
    fn advance(&mut self, cmd: Command, input: &[f64]) -> Result<(), Error>;
    /// The payload of the last state.
    fn state(&self) -> &[f64];
    /// Seconds spent waiting for the last state, exchange included; `None` in-process, where
    /// nothing is exchanged.
    fn last_wait(&self) -> Option<f64>;
    /// The run is over after step `step` at time `t`.
    fn finish(&mut self, step: u64, t: f64) -> Result<(), Error>;
    /// The solver's whole state after step `step` (at `t`), as the checkpoint blob its node
    /// writes (`schemas::checkpoint`).
    fn save(&mut self, step: u64, t: f64) -> Result<Vec<u8>, Error>;
    /// Carry on from `blob` (a [`Participant::save`] after step `step`, at `t`): the last
    /// state is then that step's, with a particle snapshot.
    fn load(&mut self, blob: &[u8], step: u64, t: f64) -> Result<(), Error>;
}

/// A built-in solver stepped in this process: no process, no shared memory. It repeats steps
/// as a node process does ([`Repeats`]), and writes the state the process would send.
pub struct InProcess<S: Stepper> {
    role: &'static str,
    solver: String,
    hello: Vec<f64>,
    stepper: S,
    repeats: Repeats<S>,
    state: Vec<f64>,
    /// `schemas::checkpoint::scene_hash` of its scene, for its checkpoints.
    scene_hash: String,
}

impl<S: Stepper> InProcess<S> {
    /// `stepper` of `scene` in `role`, announcing `solver` and `hello` as its node would.
    pub fn new(scene: &Scene, role: &'static str, solver: &str, hello: Vec<f64>, stepper: S) -> Self {
        Self {
            role,
            solver: solver.to_string(),
            hello,
            stepper,
            repeats: Repeats::default(),
            state: Vec::new(),
            scene_hash: schemas::checkpoint::scene_hash(scene),
        }
    }

    fn write_state(&mut self, flags: u32, seconds: f64) {
        self.state.resize(self.stepper.state_len(flags), 0.0);
        self.stepper.write_state(flags, seconds, &mut self.state);
    }

    fn failed(&self, step: u64, text: &str) -> Error {
        failed_at(&format!("the {} solver", self.role), step, text)
    }
}

impl InProcess<Membrane> {
    /// The scene's membrane, built in this process.
    pub fn membrane(scene: &Scene) -> Result<Self, Error> {
        let m = Membrane::from_scene(scene).map_err(|e| failed_at("the membrane solver", 0, &e))?;
        let hello = m.x().to_vec();
        Ok(Self::new(scene, "membrane", m.solver_name(), hello, m))
    }
}

impl InProcess<FluidNode> {
    /// The scene's MPS fluid, built in this process (`file` names the scene in messages).
    pub fn fluid(scene: &Scene, file: &str) -> Result<Self, Error> {
        let f = FluidNode::from_scene(scene, file).map_err(|e| failed_at("the fluid solver", 0, &e))?;
        let (name, info) = f.hello();
        let mut hello = vec![0.0; layout::FluidHello::LEN];
        info.write_to(&mut hello);
        Ok(Self::new(scene, "fluid", name, hello, f))
    }
}

impl InProcess<HydrostaticLiquid> {
    /// The scene's hydrostatic liquid (`fluid.solver = "hydrostatic"`).
    pub fn hydrostatic(scene: &Scene) -> Result<Self, Error> {
        let h = HydrostaticLiquid::from_scene(scene).map_err(|e| failed_at("the fluid solver", 0, &e))?;
        let mut hello = vec![0.0; layout::FluidHello::LEN];
        h.hello().write_to(&mut hello);
        Ok(Self::new(scene, "fluid", HydrostaticLiquid::NAME, hello, h))
    }
}

impl<S: Stepper> Participant for InProcess<S> {
    fn role(&self) -> &str {
        self.role
    }

    fn solver(&self) -> &str {
        &self.solver
    }

    fn hello(&self) -> &[f64] {
        &self.hello
    }

    fn start(&mut self) -> Result<(), Error> {
        // A node sends its start state with a snapshot, for the log's first particles.
        self.write_state(schemas::wire::FLAG_SNAPSHOT, 0.0);
        Ok(())
    }

    fn advance(&mut self, cmd: Command, input: &[f64]) -> Result<(), Error> {
        self.repeats
            .prepare(&mut self.stepper, &cmd)
            .map_err(|e| self.failed(cmd.step, &e))?;
        let start = Instant::now();
        self.stepper
            .advance(&cmd, input)
            .map_err(|e| self.failed(cmd.step, &e))?;
        self.write_state(cmd.flags, start.elapsed().as_secs_f64());
        Ok(())
    }

    fn state(&self) -> &[f64] {
        &self.state
    }

    fn last_wait(&self) -> Option<f64> {
        None
    }

    fn finish(&mut self, _step: u64, _t: f64) -> Result<(), Error> {
        Ok(())
    }

    fn save(&mut self, step: u64, _t: f64) -> Result<Vec<u8>, Error> {
        node_loop::save_blob(&self.stepper, self.role, &self.scene_hash).map_err(|e| self.failed(step, &e))
    }

    fn load(&mut self, blob: &[u8], step: u64, _t: f64) -> Result<(), Error> {
        let what = format!("the {} checkpoint", self.role);
        node_loop::load_blob(&mut self.stepper, blob, self.role, &self.scene_hash, &what)
            .map_err(|e| self.failed(step, &e))?;
        self.write_state(schemas::wire::FLAG_SNAPSHOT, 0.0);
        Ok(())
    }
}
