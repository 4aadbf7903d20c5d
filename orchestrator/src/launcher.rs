//! Where each role's solver runs: a node process of the run (the built-in node, or the
//! scene's outside command), or this process ([`Backend`]). The hydrostatic liquid always
//! runs in this process: there is nothing to solve.

use crate::exchange::NodeLink;
use crate::launch::NodeProcess;
use crate::participant::{InProcess, Participant};
use crate::scratch::TempDir;
use crate::Error;
use schemas::scene::Scene;
use schemas::services::{create_node, OrchestratorEnd, Svc};
use schemas::wire::layout;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Where the built-in solvers run.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Backend {
    /// Each solver in a node process of its own, across shared memory (what `cosim` does).
    #[default]
    Processes,
    /// The built-in solvers in this process: no process, no shared memory, the same results.
    /// An outside solver (`membrane.command`) cannot run so.
    InProcess,
}

/// Starts the participants of one run (or replay).
pub(crate) struct Launcher {
    processes: Option<ProcessSet>,
}

impl Launcher {
    /// Participants for `scene` on `backend`; `program` runs the built-in nodes
    /// ([`crate::RunOptions::node_program`]).
    pub fn new(scene: &Scene, backend: Backend, program: Option<&Path>) -> Result<Self, Error> {
        let processes = match backend {
            Backend::Processes => Some(ProcessSet::create(scene, program)?),
            Backend::InProcess => {
                if let Some(role) = ["membrane", "fluid"].into_iter().find(|r| !command(scene, r).is_empty()) {
                    return Err(Error::bad_input(format!(
                        "{role}.command names an outside solver, which runs only as a node process"
                    )));
                }
                None
            }
        };
        Ok(Self { processes })
    }

    /// The membrane's participant.
    pub fn membrane(&self, scene: &Scene) -> Result<Box<dyn Participant>, Error> {
        match &self.processes {
            Some(p) => Ok(Box::new(p.start(
                scene,
                "membrane",
                layout::membrane_in_len(scene.membrane_x().len()),
            )?)),
            None => Ok(Box::new(InProcess::membrane(scene)?)),
        }
    }

    /// The fluid's participant, coupled to `n` membrane nodes (0 for a fluid alone).
    pub fn fluid(&self, scene: &Scene, n: usize) -> Result<Box<dyn Participant>, Error> {
        if scene.hydrostatic() {
            return Ok(Box::new(InProcess::hydrostatic(scene)?));
        }
        match &self.processes {
            Some(p) => Ok(Box::new(p.start(scene, "fluid", layout::fluid_in_len(n).max(1))?)),
            None => Ok(Box::new(InProcess::fluid(scene, &scene.title)?)),
        }
    }

    /// After a failure: a node that died cannot remove its shared memory; do it for it.
    pub fn reclaim(&self) {
        if let Some(p) = &self.processes {
            p.node.try_cleanup_dead_nodes();
        }
    }
}

/// The command that runs `role`'s node: the scene's outside solver, or none (the built-in).
fn command<'a>(scene: &'a Scene, role: &str) -> &'a [String] {
    match role {
        "membrane" => &scene.membrane.command,
        "fluid" => &scene.fluid.command,
        _ => &[],
    }
}

/// What the node processes of a run share: its id (in every service name, so concurrent runs
/// never meet), its folder with the scene file they read, and the orchestrator's iceoryx2 node.
struct ProcessSet {
    run: String,
    program: Option<PathBuf>,
    dir: TempDir,
    node: iceoryx2::node::Node<Svc>,
    timeout: Duration,
    spin: Duration,
}

impl ProcessSet {
    fn create(scene: &Scene, program: Option<&Path>) -> Result<Self, Error> {
        let run = run_id();
        crate::scratch::reclaim_stale();
        let dir = TempDir::create(run_dir_name(&run))?;
        let file = scene_file(&dir);
        std::fs::write(&file, scene.to_toml()).map_err(|e| Error::io(format!("{}: {e}", file.display())))?;
        let node = create_node(&run, "orchestrator").map_err(|e| Error::ipc(e.to_string()))?;
        // Shared memory left by runs that were killed is reclaimed here.
        node.try_cleanup_dead_nodes();
        Ok(Self {
            run,
            program: program.map(Path::to_path_buf),
            dir,
            node,
            timeout: Duration::from_secs_f64(scene.run.timeout),
            spin: Duration::from_micros(scene.run.spin_us),
        })
    }

    /// Start `role`'s node, whose commands carry at most `max_len` values, and wait for its hello.
    fn start(&self, scene: &Scene, role: &str, max_len: usize) -> Result<NodeLink, Error> {
        let end = OrchestratorEnd::orchestrator(&self.node, &self.run, role, max_len, self.spin)
            .map_err(|e| Error::ipc(e.to_string()))?;
        let program = self.program.as_deref();
        let process = NodeProcess::spawn(role, command(scene, role), program, &self.run, &scene_file(&self.dir))?;
        NodeLink::connect(process, end, self.timeout, self.dir.join(&format!("{role}.ckpt")))
    }
}

/// The scene as resolved, with every override and default: what the nodes read.
fn scene_file(dir: &TempDir) -> PathBuf {
    dir.join("scene.toml")
}

/// A unique id per run: service names carry it, so concurrent runs never meet.
fn run_id() -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos())
        .unwrap_or(0);
    format!("{}-{:x}", std::process::id(), nanos & 0xffff_ffff_ffff)
}

/// The run's folder is named after the part of the run id after the pid (the folder's own
/// name starts with the pid).
fn run_dir_name(run: &str) -> &str {
    run.split_once('-').map_or(run, |(_, rest)| rest)
}
