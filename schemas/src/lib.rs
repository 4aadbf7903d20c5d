//! What every cosim process agrees on: the wire (shared-memory payloads and the command
//! protocol), how the services of one run are named and opened, the scene-file format and
//! the MCAP topics. Solvers and the orchestrator both depend on this crate and on nothing of
//! each other.

pub mod fluid_scene;
pub mod checkpoint;
pub mod formula;
pub mod node_loop;
pub mod particle;
mod solver_kind;
pub mod scene;
pub mod services;
pub mod topics;
pub mod wire;
