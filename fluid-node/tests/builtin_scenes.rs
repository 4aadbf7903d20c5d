//! The built-in fluid scenes of the orchestrator load, validate, survive the round trip
//! through `Scene::to_toml` (the resolved scene a node reads back) and take a step.

use fluid_node::build;
use schemas::scene::Scene;

#[test]
fn builtin_fluid_scenes_load_and_step() {
    for name in ["hydrostatic", "dam-break", "poiseuille"] {
        let path = format!("{}/../orchestrator/src/scenes/{name}.toml", env!("CARGO_MANIFEST_DIR"));
        let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
        let scene = Scene::load(&path, &text, &[]).unwrap_or_else(|e| panic!("{e}"));
        fluid_node::check_scene(&scene, &path).unwrap_or_else(|e| panic!("{e}"));
        let again =
            fluid_node::load_scene("resolved.toml", &scene.to_toml(), &[]).unwrap_or_else(|e| panic!("{name} resolved: {e}"));
        assert_eq!(again, scene, "{name}: the resolved scene differs");
        let mut f = build(&scene.fluid, scene.time.dt).unwrap_or_else(|e| panic!("{name}: {e}"));
        let d = f.step(scene.time.dt).unwrap_or_else(|e| panic!("{name}: {e}"));
        println!("{name}: {} particles, {d}", f.particles().len());
    }
}
