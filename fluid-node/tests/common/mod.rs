//! Shared helpers of the fluid tests: scenes from TOML text, run loops, measurements.
#![allow(dead_code, unused_imports)]

pub use fluid_node::measure::validation::{fluid_indices, martin_moyce, surge_front, G};
use fluid_node::{build, FluidSolver};
use schemas::scene::Scene;

/// Load a scene from TOML text (the path a user's file takes) and build its fluid.
pub fn fluid(text: &str, overrides: &[&str]) -> (Scene, Box<dyn FluidSolver>) {
    let overrides: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
    let scene = fluid_node::load_scene("test.toml", text, &overrides).unwrap_or_else(|e| panic!("{e}"));
    let fluid = build(&scene.fluid, scene.time.dt).unwrap_or_else(|e| panic!("{e}"));
    (scene, fluid)
}
