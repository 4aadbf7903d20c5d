//! Membrane solvers for the volume-constrained wave equation (discrete Morse flow), and the
//! node process that runs one of them under the `cosim` orchestrator.

pub mod bench;
pub mod dmf_descent;
pub mod dmf_exact;
pub mod dmf_newmark;
pub mod dmf_surface;
pub mod droplet;
pub mod mesh;
pub mod model;
pub mod node;
pub mod solver;
pub mod start;
pub mod tridiag;

pub use dmf_descent::DescentOptions;
pub use solver::build;
pub use solver::{Boundary, History, MembraneParams, MembraneSolver, SolverError, StepReport};
