//! cosim, the orchestrator of a fluid-membrane co-simulation, as a library: load a scene, run
//! it (each solver a node process across iceoryx2 shared memory, or the built-in solvers in
//! this process), log it to MCAP, replay one side of a logged run ([`replay()`]), draw a log
//! ([`render`]).
//!
//! ```
//! use cosim::{load_scene, run, RunOptions};
//!
//! // The built-in sealed glass, membrane and MPS fluid coupled, for ten steps.
//! let scene = load_scene("glass", &["time.t_end=0.02"])?;
//! let out = std::env::temp_dir().join(format!("glass-doc-{}.mcap", std::process::id()));
//! let summary = run(&scene, &RunOptions::new(&out).quiet().in_process())?;
//! assert_eq!(summary.steps, 10);
//! assert!(summary.membrane.unwrap().max_volume_error < 1e-10);
//! std::fs::remove_file(&out).ok();
//! # Ok::<(), cosim::Error>(())
//! ```
//!
//! Errors are [`Error`]s by kind; [`Error::exit_code`] is what the `cosim` binary exits with
//! (2 bad input, 1 a run that failed).
//!
//! The coupling ([`coupling`]) drives two [`Participant`]s through [`Participants`]: each a
//! node process ([`NodeLink`]) or a built-in solver in this process ([`InProcess`]); both take
//! and give the wire payloads, so a built-in solver gives the same bits either way.

pub mod bench;
pub mod coupling;
mod energy;
mod error;
mod exchange;
mod launch;
mod launcher;
pub mod live;
mod liveness;
mod log;
pub mod logread;
mod participant;
mod progress;
pub mod render;
pub mod replay;
mod report;
mod run;
pub mod scenes;
mod scratch;
mod sides;
pub mod stop;
pub mod study;
mod views;

pub use coupling::scheme::{Coupler, Participants, StepRecord};
pub use error::{Error, Failure, BAD_INPUT, FAILED};
pub use exchange::NodeLink;
pub use launcher::Backend;
pub use log::{repair, Repaired};
pub use participant::{InProcess, Participant};
pub use replay::{replay, Replay, ReplayOptions, Role};
pub use report::{CheckpointRecord, CouplingSummary, FluidSummary, MembraneSummary, Summary};
pub use run::{checkpoint_path, default_out, default_resume_out, resume, run, RunOptions};
pub use schemas::scene::Scene;

/// Read a scene (a TOML file if one exists at `arg`, else a built-in name: [`scenes::BUILT_IN`]),
/// apply `overrides` (`section.key=value`, as `--set` takes them) and check it: its format, and
/// what the built-in fluid solver needs of it.
pub fn load_scene(arg: &str, overrides: &[impl AsRef<str>]) -> Result<Scene, Error> {
    let (source, text) = scenes::resolve(arg)?;
    parse_scene(&source, &text, overrides)
}

/// [`load_scene`] of scene text, `source` naming it in messages.
pub fn parse_scene(source: &str, text: &str, overrides: &[impl AsRef<str>]) -> Result<Scene, Error> {
    let overrides: Vec<String> = overrides.iter().map(|o| o.as_ref().to_string()).collect();
    fluid_node::load_scene(source, text, &overrides).map_err(|e| Error::bad_input(e.to_string()))
}

/// One line on what a scene runs: `200 steps of 0.005, membrane dmf-exact with 240 elements,
/// fluid mps`.
pub fn describe(scene: &Scene) -> String {
    let membrane = if scene.has_membrane() {
        format!("membrane {} with {} elements", scene.membrane.solver, scene.membrane.elements)
    } else {
        "no membrane".to_string()
    };
    let fluid = if scene.has_fluid() || scene.hydrostatic() {
        format!("fluid {}", scene.fluid.solver)
    } else {
        "no fluid".to_string()
    };
    format!("{} steps of {}, {membrane}, {fluid}", scene.steps(), scene.time.dt)
}
