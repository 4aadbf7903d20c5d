//! MPS (Moving Particle Semi-implicit) fluid solvers in 2-D, built from the `[fluid]` section
//! of a scene. See docs/physics.md section 2.1 and docs/fluid.md.
//!
//! The solver: [`solver`] the [`FluidSolver`] trait and its factory; [`mps`] the step, a stage
//! per function; [`pressure`] the pressure equation and its solver; [`boundary`] the membrane
//! and its valves as the fluid's moving boundary; [`rigid`] the valves; [`geometry`] the
//! particles a scene starts with; [`cells`] the neighbour search; [`kernel`], [`timestep`],
//! [`particles`], [`diagnostics`]; [`hydrostatic`] the liquid at rest that needs no particles.
//! What the built-in fluid checks of a scene before a run: [`check`], with [`speed`].
//!
//! Around it: [`node`] runs a solver as a process of a co-simulation; [`measure`] holds the
//! validation measures and the benchmark.

pub mod boundary;
pub mod cells;
pub mod check;
pub mod diagnostics;
pub mod geometry;
pub mod hydrostatic;
pub mod kernel;
pub mod mps;
pub mod particles;
pub mod pressure;
pub mod rigid;
pub mod solver;
pub mod speed;
pub mod timestep;

pub mod measure;
pub mod node;

pub use check::{check_scene, load_scene};
pub use diagnostics::{StageTimes, StepDiagnostics};
pub use particles::{Kind, Particles};
pub use solver::{build, build_coupled, FluidError, FluidSolver, FluidState};
