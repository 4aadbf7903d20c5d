//! A drop at rest without gravity (beta = 0): the surface membrane settles to the parabola of
//! physics.md section 5, half-width R = sqrt(3 V / (2 s)), edge slope s = 2 sin(theta / 2),
//! whichever side it starts from; volume, eta >= 0 and the minimiser's residual hold at every step.

use membrane_node::bench::{settle_drop, DropSettle};

const VOLUME: f64 = 0.1;
const TOLERANCE: f64 = 1e-8;

fn settle(theta: f64, start: f64, elements: usize, eps_elements: f64) -> DropSettle {
    let d = settle_drop(theta, start, VOLUME, elements, eps_elements, TOLERANCE)
        .unwrap_or_else(|e| panic!("theta {theta} from {start}, M = {elements}: {e}"));
    assert!(d.max_volume_drift < 1e-10, "volume drift {:e}", d.max_volume_drift);
    assert!(d.min_eta >= 0.0, "eta {} < 0", d.min_eta);
    assert!(d.max_residual <= TOLERANCE, "residual {:e}", d.max_residual);
    d
}

/// (Young's angle, a start flatter than it, a start steeper than it), degrees.
const ANGLES: [(f64, f64, f64); 4] = [
    (20.0, 10.0, 40.0),
    (45.0, 25.0, 80.0),
    (60.0, 30.0, 85.0),
    (90.0, 60.0, 89.0),
];

#[test]
fn a_drop_without_gravity_settles_to_youngs_parabola_from_either_side() {
    // The droplet scenes' resolution: hx = 0.0025, eps = 4 hx.
    for (theta, flatter, steeper) in ANGLES {
        for start in [flatter, steeper] {
            let d = settle(theta, start, 800, 4.0);
            assert!(
                d.half_width_error.abs() < 0.02,
                "theta {theta} from {start}: half-width error {:+.4}",
                d.half_width_error
            );
            assert!(
                d.slope_error.abs() < 0.03,
                "theta {theta} from {start}: slope error {:+.4}",
                d.slope_error
            );
        }
    }
}

#[test]
fn refining_the_mesh_and_eps_together_shrinks_the_shape_error() {
    // hx / 4 and eps / 2: eps -> 0 while it spans ever more elements.
    for (theta, flatter, _) in ANGLES {
        let coarse = settle(theta, flatter, 200, 4.0);
        let fine = settle(theta, flatter, 800, 8.0);
        let err = |d: &DropSettle| d.half_width_error.abs().max(d.slope_error.abs());
        assert!(
            err(&fine) < 0.75 * err(&coarse),
            "theta {theta}: error {:.4} at hx = 0.01, eps = 0.04 and {:.4} at hx = 0.0025, eps = 0.02",
            err(&coarse),
            err(&fine)
        );
    }
}

#[test]
fn the_surface_energy_never_rises_while_a_drop_relaxes() {
    // beta = 0 and no load: each step minimises energy + alpha |eta - eta^n|^2 / 2h, so the
    // energy cannot rise (to the minimiser's tolerance).
    for (theta, flatter, steeper) in ANGLES {
        for start in [flatter, steeper] {
            let d = settle(theta, start, 400, 4.0);
            assert!(
                d.max_energy_rise < 1e-9,
                "theta {theta} from {start}: energy rose by {:e} in a step",
                d.max_energy_rise
            );
        }
    }
}
