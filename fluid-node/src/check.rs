//! The built-in fluid solver's own checks of a scene, beyond the format's
//! (`schemas::scene::Scene::validate`): that a fixed `time.dt` keeps the fluid under its
//! Courant and viscous limits ([`crate::speed`]). Errors name the file and the key, as the
//! format's do.

use schemas::scene::{Scene, SceneError};

/// Check what the built-in fluid solver needs of `scene` (a scene without a particle fluid
/// passes). `file` only names the source in errors.
pub fn check_scene(scene: &Scene, file: &str) -> Result<(), SceneError> {
    if !scene.has_fluid() {
        return Ok(());
    }
    crate::speed::validate_scene_step(scene, file)
}

/// [`Scene::load`] (parse, apply `key=value` overrides, validate the format), then
/// [`check_scene`]: the path a scene takes to the built-in fluid solver.
pub fn load_scene(file: &str, text: &str, overrides: &[String]) -> Result<Scene, SceneError> {
    let scene = Scene::load(file, text, overrides)?;
    check_scene(&scene, file)?;
    Ok(scene)
}
