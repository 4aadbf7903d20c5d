//! Checkpoints of a whole run, and resuming from one.
//!
//! Every `output.checkpoint_every` steps the run writes `<out stem>.step-<step>.ckpt` beside
//! its log: the resolved scene, each participant's blob (as its node wrote it) and what the
//! orchestrator itself carries between steps (the coupler and what its acceleration has
//! learnt, the instability watch, the flux sums, the droplet's last shape, the summary's
//! accumulators). [`resume`] starts new participants, loads them, restores the rest and
//! drives the steps after the checkpoint, so that they come out bit for bit as in the run
//! that wrote it.

use super::{close, Run, RunOptions};
use crate::coupling::divergence::Divergence;
use crate::coupling::scheme::CouplerState;
use crate::launcher::Launcher;
use crate::log::McapLog;
use crate::report::{CheckpointRecord, Stats, Summary};
use crate::sides::{log_loads, FluidSideState};
use crate::Error;
use schemas::checkpoint::{self, CheckpointError};
use schemas::topics::{self, DropletState};
use std::path::{Path, PathBuf};

/// What the run file holds: the `run` blob of `schemas::checkpoint`.
#[derive(serde::Serialize, serde::Deserialize)]
struct RunCheckpoint {
    /// The resolved scene, TOML.
    scene: String,
    step: u64,
    t: f64,
    orchestrator: OrchestratorState,
    membrane: Option<Vec<u8>>,
    fluid: Option<Vec<u8>>,
}

/// What the orchestrator carries from one step to the next.
#[derive(Clone, serde::Serialize, serde::Deserialize)]
struct OrchestratorState {
    coupler: CouplerState,
    divergence: Divergence,
    stats: Stats,
    fluid: Option<FluidSideState>,
    droplet: Option<DropletState>,
}

/// The keys a resumed run may change: they do not touch the physics (nor the scene hash).
const MAY_CHANGE: [&str; 3] = ["time.t_end", "output.", "run."];

/// Where the checkpoint after `step` of the run logging to `out` goes: beside the log.
pub fn checkpoint_path(out: &Path, step: u64) -> PathBuf {
    let stem = out
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    out.with_file_name(format!("{stem}.step-{step}.ckpt"))
}

impl Run<'_> {
    fn saved_state(&self) -> OrchestratorState {
        OrchestratorState {
            coupler: self.coupler.saved(),
            divergence: self.divergence.clone(),
            stats: self.stats.clone(),
            fluid: self.fluid.as_ref().map(|f| f.saved()),
            droplet: self.membrane.as_ref().and_then(|m| m.droplet()),
        }
    }

    fn resume_state(&mut self, s: OrchestratorState, file: &str) -> Result<(), Error> {
        self.coupler
            .resume(s.coupler)
            .map_err(|e| Error::bad_input(format!("{file}: {e}")))?;
        (self.divergence, self.stats) = (s.divergence, s.stats);
        if let (Some(f), Some(saved)) = (self.fluid.as_mut(), s.fluid) {
            f.resume(saved);
        }
        if let Some(m) = self.membrane.as_mut() {
            m.resume(s.droplet);
        }
        Ok(())
    }

    /// Write the checkpoint after `step` beside the log `out`.
    pub(super) fn write_checkpoint(&mut self, step: u64, out: &Path) -> Result<(), Error> {
        let started = std::time::Instant::now();
        let t = step as f64 * self.scene.time.dt;
        let membrane = match self.membrane.as_mut() {
            Some(m) => Some(m.p.save(step, t)?),
            None => None,
        };
        let fluid = match self.fluid.as_mut() {
            Some(f) => Some(f.p.save(step, t)?),
            None => None,
        };
        let body = RunCheckpoint {
            scene: self.scene.to_toml(),
            step,
            t,
            orchestrator: self.saved_state(),
            membrane,
            fluid,
        };
        let path = checkpoint_path(out, step);
        let bytes = checkpoint::encode("run", &checkpoint::scene_hash(self.scene), step, &body)
            .map_err(|e| Error::io(format!("{}: {e}", path.display())))?;
        checkpoint::write_file(&path, &bytes)
            .map_err(|e| Error::io(format!("{}: cannot write: {e}", path.display())))?;
        self.stats.checkpoints.push(CheckpointRecord {
            step,
            bytes: bytes.len() as u64,
            seconds: started.elapsed().as_secs_f64(),
        });
        Ok(())
    }

    /// Load the participants from `c` and log their loaded states (the step of `c`), which
    /// the run that saved them has already counted: the orchestrator's state is put back
    /// after the logging.
    fn take_loaded(&mut self, c: RunCheckpoint, log: &mut McapLog, file: &str) -> Result<(), Error> {
        let (step, t, dt) = (c.step, c.t, self.scene.time.dt);
        for (side, blob) in [("membrane", &c.membrane), ("fluid", &c.fluid)] {
            let p = match side {
                "membrane" => self.membrane.as_mut().map(|m| &mut m.p),
                _ => self.fluid.as_mut().map(|f| &mut f.p),
            };
            match (p, blob) {
                (Some(p), Some(blob)) => {
                    p.start()?;
                    p.load(blob, step, t)?;
                }
                (None, None) => {}
                _ => {
                    return Err(Error::bad_input(format!(
                        "{file}: the checkpoint and the scene differ in having a {side}"
                    )))
                }
            }
        }
        self.resume_state(c.orchestrator.clone(), file)?;
        if let Some(m) = self.membrane.as_mut() {
            m.record(log, step, t, 0.0, &mut self.stats, true)?;
        }
        if let Some(f) = self.fluid.as_mut() {
            f.record(log, step, t, dt, &mut self.stats, true)?;
        }
        if let (Some(m), Some(f)) = (&self.membrane, &self.fluid) {
            log_loads(log, topics::FLUID_RETURNED, t, step, &m.x, f.loads())?;
        }
        self.resume_state(c.orchestrator, file)
    }
}

/// Continue the run whose checkpoint is `file`, with `overrides` of the keys that may change
/// ([`MAY_CHANGE`]), as `options` say: the steps after the checkpoint to the scene's end.
pub fn resume(file: &Path, overrides: &[String], options: &RunOptions) -> Result<Summary, Error> {
    let name = file.display().to_string();
    let (header, c) = read(file)?;
    if let Some(key) = overrides
        .iter()
        .map(|o| o.split_once('=').map_or(o.as_str(), |(k, _)| k).trim())
        .find(|k| {
            !MAY_CHANGE
                .iter()
                .any(|m| k == m || (m.ends_with('.') && k.starts_with(m)))
        })
    {
        return Err(Error::bad_input(format!(
            "{name}: key `{key}`: a resumed run may change only time.t_end, output.* and run.* (the rest is the checkpoint's physics)"
        )));
    }
    let scene = crate::parse_scene(&format!("{name} (its scene)"), &c.scene, overrides)?;
    if checkpoint::scene_hash(&scene) != header.scene_hash {
        return Err(Error::bad_input(format!(
            "{name}: its scene does not match its hash: the file was altered"
        )));
    }
    if scene.steps() <= c.step {
        return Err(Error::bad_input(format!(
            "{name}: key `time.t_end`: the checkpoint is after step {} and time.t_end = {} ends at step {}: nothing to resume (set a later time.t_end)",
            c.step,
            scene.time.t_end,
            scene.steps()
        )));
    }
    let launcher = Launcher::new(&scene, options.backend, options.node_program.as_deref())?;
    let mut log = McapLog::create(&options.out, &scene.to_toml(), &scene.title)?;
    let label = options.label.as_deref().unwrap_or(&scene.title);
    let first = c.step + 1;
    let result = Run::launch(&scene, &launcher)
        .and_then(|mut r| r.take_loaded(c, &mut log, &name).map(|()| r))
        .and_then(|r| r.drive(first, label, options, &mut log));
    close(log, &launcher, result, &options.out)
}

/// The run checkpoint in `file`, or a message naming the file and what is wrong with it.
fn read(file: &Path) -> Result<(checkpoint::Header, RunCheckpoint), Error> {
    let name = file.display();
    let bytes = std::fs::read(file).map_err(|e| Error::bad_input(format!("{name}: {e}")))?;
    checkpoint::decode::<RunCheckpoint>(&bytes, "run", None).map_err(|e| match e {
        CheckpointError::Kind { found, .. } => Error::bad_input(format!(
            "{name}: holds a {found} node's state, not a run's: resume from the .ckpt file beside the log"
        )),
        e => Error::bad_input(format!("{name}: {e}")),
    })
}

/// Where a resumed run logs when `--out` is not given: the checkpoint's name with `.mcap`.
pub fn default_resume_out(file: &Path) -> PathBuf {
    file.with_extension("mcap")
}
