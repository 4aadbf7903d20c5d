//! The membrane node process: opens its services, builds the membrane from the scene, and
//! answers the orchestrator's commands (schemas::node_loop) until told to finish. Any failure
//! is reported to the orchestrator as a `Reply::Error` before the process exits non-zero.

use crate::model::{Checkpoint, Membrane};
use schemas::node_loop::{send_state, serve, Identity, NodeSetup, Stepper};
use schemas::services::{orphan_check, NodeArgs, NodeEnd};
use schemas::wire::{layout, Command, Reply, ReplyKind, PROTOCOL_VERSION};

/// Run the node to completion; returns the process exit code.
pub fn run(args: &NodeArgs) -> i32 {
    match schemas::services::outlive_terminal_signals().and_then(|()| start(args)) {
        Ok(()) => 0,
        Err(e) => {
            eprintln!("membrane node: {e}");
            2
        }
    }
}

fn start(args: &NodeArgs) -> Result<(), String> {
    let NodeSetup {
        scene,
        timeout,
        spin,
        node,
        scene_hash,
    } = NodeSetup::open(args)?;
    let n = scene.membrane_x().len();
    let end =
        NodeEnd::node(&node, &args.run, &args.role, layout::membrane_out_len(n), spin).map_err(|e| e.to_string())?;
    let mut alive = orphan_check();
    end.wait_for_peer(timeout, &mut alive)
        .map_err(|e| format!("waiting for the orchestrator: {e}"))?;

    let mut membrane = Membrane::from_scene(&scene).map_err(|e| end.report_error(0, 0.0, e))?;
    let mut hello = Reply::new(ReplyKind::Hello, 0, 0.0, membrane.solver_name());
    hello.value = PROTOCOL_VERSION;
    let x = membrane.x().to_vec();
    end.send(hello, n, |p| p.copy_from_slice(&x))
        .map_err(|e| e.to_string())?;
    send_state(&end, &membrane, 0, 0.0)?;
    let id = Identity {
        role: &args.role,
        scene_hash: &scene_hash,
    };
    serve(&end, &mut membrane, &id, alive)
}

impl Stepper for Membrane {
    type Saved = Checkpoint;
    type Durable = Checkpoint;

    fn step_index(&self) -> u64 {
        Membrane::step_index(self)
    }

    fn time(&self) -> f64 {
        self.t()
    }

    fn save(&self) -> Checkpoint {
        self.checkpoint()
    }

    fn saved_step(saved: &Checkpoint) -> u64 {
        saved.step()
    }

    fn restore(&mut self, saved: &Checkpoint) {
        Membrane::restore(self, saved)
    }

    fn advance(&mut self, cmd: &Command, input: &[f64]) -> Result<(), String> {
        let n = self.nodes();
        if input.len() != layout::membrane_in_len(n) {
            return Err(format!(
                "step {}: expected {} load values, got {}",
                cmd.step,
                layout::membrane_in_len(n),
                input.len()
            ));
        }
        Membrane::advance(self, &input[..n], &input[n..]).map(|_| ())
    }

    fn state_len(&self, _flags: u32) -> usize {
        layout::membrane_out_len(self.nodes())
    }

    fn write_state(&self, _flags: u32, seconds: f64, out: &mut [f64]) {
        Membrane::write_state(self, seconds, out)
    }

    fn durable(&self) -> Checkpoint {
        self.checkpoint()
    }

    fn resume(&mut self, d: Checkpoint) -> Result<(), String> {
        self.check_checkpoint(&d)?;
        Membrane::restore(self, &d);
        Ok(())
    }
}
