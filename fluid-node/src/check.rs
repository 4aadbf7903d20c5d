//! The built-in fluid solver's own checks of a scene, beyond the format's
//! (`schemas::scene::Scene::validate`): where the particles start ([`crate::geometry`]) and
//! whether a fixed `time.dt` keeps them under the Courant and viscous limits
//! ([`crate::speed`]). Errors name the file and the key, as the format's do.

use crate::cells::NEIGHBOUR_SKIN;
use crate::geometry::lattice::{block_points, lattice_origin};
use crate::geometry::walls::{locate_on_polyline, WallDistance};
use schemas::fluid_scene::FluidSection;
use schemas::formula::Formula;
use schemas::scene::{membrane_args, BoundaryKind, Check, Scene, SceneError, MEMBRANE_FORMULA_VARS};

/// Check what the built-in fluid solver needs of `scene` (a scene without a particle fluid
/// passes): the fluid's lattice against its walls and periodic range ([`check_fluid`]), the
/// fixed time step, and a coupled fluid's lattice against the membrane.
pub fn check_scene(scene: &Scene, file: &str) -> Result<(), SceneError> {
    if !scene.has_fluid() || scene.fluid.outside() {
        return Ok(());
    }
    check_fluid(&scene.fluid, file)?;
    crate::speed::validate_scene_step(scene, file)?;
    if scene.coupled() {
        check_under_membrane(scene, file)?;
    }
    Ok(())
}

/// [`Scene::load`] (parse, apply `key=value` overrides, validate the format), then
/// [`check_scene`]: the path a scene takes to the built-in fluid solver.
pub fn load_scene(file: &str, text: &str, overrides: &[String]) -> Result<Scene, SceneError> {
    let scene = Scene::load(file, text, overrides)?;
    check_scene(&scene, file)?;
    Ok(scene)
}

/// The section's particles have room: a periodic range of at least three neighbour-search
/// radii, and every fluid lattice point inside the periodic range, and on the fluid side of
/// the walls, at least half a spacing from each wall line.
pub fn check_fluid(f: &FluidSection, file: &str) -> Result<(), SceneError> {
    if !f.enabled() {
        return Ok(());
    }
    let check = Check::new(file);
    let l0 = f.spacing;
    if let Some([x0, x1]) = f.periodic_x {
        let cells = (x1 - x0) / l0;
        let need = 3.0 * search_radius(f);
        if cells < need - 1e-9 {
            return check.fail(
                "fluid.periodic_x",
                format!("the period is {cells:.1} spacings; it must be at least {need} (three particle search radii)"),
            );
        }
    }
    let walls: Vec<Vec<[f64; 2]>> = f.walls.iter().map(|w| w.points()).collect();
    // Every fluid lattice point: inside the periodic range, and on the fluid side of the
    // walls, at least half a spacing from each wall line.
    for (i, b) in f.blocks.iter().enumerate() {
        let key = format!("fluid.blocks[{i}]");
        for p in block_points(f, b) {
            if let Some([x0, x1]) = f.periodic_x {
                if p[0] < x0 || p[0] >= x1 {
                    return check.fail(
                        &key,
                        format!(
                            "has fluid at x = {:.6}, outside the periodic range fluid.periodic_x = [{x0}, {x1})",
                            p[0]
                        ),
                    );
                }
            }
            let mut nearest: Option<(usize, WallDistance)> = None;
            for (k, w) in walls.iter().enumerate() {
                if let Some(d) = locate_on_polyline(w, p) {
                    if nearest.is_none_or(|(_, n)| d.distance < n.distance) {
                        nearest = Some((k, d));
                    }
                }
            }
            if let Some((k, d)) = nearest {
                if d.solid {
                    return check.fail(
                        &key,
                        format!(
                            "has fluid at ({:.6}, {:.6}), outside fluid.walls[{k}] (on its solid side)",
                            p[0], p[1]
                        ),
                    );
                }
                if d.distance < 0.5 * l0 * (1.0 - 1e-6) {
                    return check.fail(
                        &key,
                        format!(
                            "has fluid at ({:.6}, {:.6}), {:.3} spacings from fluid.walls[{k}]; fluid must start at least half a spacing from a wall",
                            p[0],
                            p[1],
                            d.distance / l0
                        ),
                    );
                }
            }
        }
    }
    Ok(())
}

/// The particle search radius in spacings (largest kernel radius plus the skin).
fn search_radius(f: &FluidSection) -> f64 {
    f.r_e.max(f.r_e_laplacian).max(f.r_e_density) + NEIGHBOUR_SKIN
}

/// A coupled fluid's lattice has a line at x = 0, where the membrane starts, and each block's
/// lattice points lie in the membrane's span and half a spacing under its eta0 (a block
/// filled `under_membrane`: at least one under eta0).
fn check_under_membrane(scene: &Scene, file: &str) -> Result<(), SceneError> {
    let check = Check::new(file);
    let (m, f) = (&scene.membrane, &scene.fluid);
    let o = lattice_origin(f);
    let offset = o[0] / f.spacing;
    if (offset - offset.round()).abs() > 1e-6 {
        return check.fail(
            "fluid.walls",
            format!(
                "the particle lattice must have a line at x = 0, where the membrane starts; its origin is at x = {}",
                o[0]
            ),
        );
    }
    let eta0 = Formula::compile(&m.eta0, MEMBRANE_FORMULA_VARS).map_err(|p| check.error("membrane.eta0", p))?;
    for (i, b) in f.blocks.iter().enumerate() {
        let mut under = 0usize;
        for p in block_points(f, b) {
            let x = match m.boundary {
                BoundaryKind::Periodic => p[0].rem_euclid(m.length),
                BoundaryKind::Fixed if (0.0..=m.length).contains(&p[0]) => p[0],
                BoundaryKind::Fixed => {
                    return check.fail(
                        &format!("fluid.blocks[{i}]"),
                        format!(
                            "has a particle at x = {:.6}, outside the membrane's span [0, {}]: a coupled fluid \
                             lies under the membrane",
                            p[0], m.length
                        ),
                    )
                }
            };
            let top = eta0.eval(&membrane_args(x, 0.0, m.length)).unwrap_or(f64::NAN);
            if b.under_membrane {
                // The fluid node keeps only the points under eta0 (see FluidBlock).
                under += (p[1] < top) as usize;
                continue;
            }
            if top.is_nan() || p[1] + 0.5 * f.spacing > top + 1e-9 * f.spacing {
                return check.fail(
                    &format!("fluid.blocks[{i}]"),
                    format!(
                        "reaches above the membrane: the particle at ({:.6}, {:.6}) is not half a spacing below \
                         eta0 = {top:.6}",
                        p[0], p[1]
                    ),
                );
            }
        }
        if b.under_membrane && under == 0 {
            return check.fail(
                &format!("fluid.blocks[{i}]"),
                format!(
                    "has under_membrane = true, and no lattice point of its box x = {:?}, y = {:?} lies under \
                     membrane.eta0 (`{}`): it would hold no fluid",
                    b.x, b.y, m.eta0
                ),
            );
        }
    }
    Ok(())
}
