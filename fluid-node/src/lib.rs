//! MPS (Moving Particle Semi-implicit) fluid solvers in 2-D, built from the `[fluid]` section
//! of a scene. See docs/physics.md section 2.1 and [`mps`] for the step.

pub mod bench;
pub mod cells;
pub mod check;
pub mod diagnostics;
pub mod geometry;
pub mod hydrostatic;
pub mod boundary;
pub mod kernel;
pub mod mps;
pub mod node;
pub mod particles;
pub mod pressure;
pub mod rigid;
pub mod solver;
pub mod speed;
pub mod timestep;
pub mod validation;

pub use check::{check_scene, load_scene};
pub use diagnostics::{StageTimes, StepDiagnostics};
pub use particles::{Kind, Particles};
pub use solver::{build, build_coupled, FluidError, FluidSolver, FluidState};
