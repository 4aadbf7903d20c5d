//! MPS (Moving Particle Semi-implicit) fluid solvers in 2-D, built from the `[fluid]` section
//! of a scene. See docs/physics.md section 2.1 and [`mps`] for the step.

pub mod bench;
pub mod cells;
pub mod deflation;
pub mod diagnostics;
pub mod geometry;
pub mod hydrostatic;
pub mod interface;
pub mod kernel;
pub mod mps;
pub mod mps_hs_hl;
pub mod node;
pub mod particles;
pub mod ppe;
pub mod rigid;
pub mod solver;
pub mod timestep;
pub mod validation;

pub use diagnostics::{StageTimes, StepDiagnostics};
pub use particles::{Kind, Particles};
pub use solver::{build, build_coupled, FluidError, FluidSolver, FluidState};
