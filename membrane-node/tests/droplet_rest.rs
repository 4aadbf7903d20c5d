//! A drop at rest without gravity (beta = 0): the surface membrane settles to the parabola of
//! physics.md section 5, half-width R = sqrt(3 V / (2 s)), edge slope s = 2 sin(theta / 2),
//! whichever side it starts from; volume, eta >= 0 and the minimiser's residual hold at every step.

use membrane_node::dmf_surface::{DmfSurface, SurfaceParams};
use membrane_node::droplet::{measure, slope_of_angle};
use membrane_node::{Boundary, MembraneParams, MembraneSolver};

const VOLUME: f64 = 0.1;
const TOLERANCE: f64 = 1e-8;

/// The drop's relative errors (half-width, mean edge slope) after relaxing from a parabola of
/// angle `start_deg` to Young's angle `theta_deg` on [0, 2] with `elements` elements and
/// eps = `eps_elements` elements; also the largest energy rise of a step, relative.
fn settle(theta_deg: f64, start_deg: f64, elements: usize, eps_elements: f64) -> (f64, f64, f64) {
    let length = 2.0;
    let hx = length / elements as f64;
    let params = MembraneParams {
        length,
        elements,
        sigma: 1.0,
        gamma: 1.0,
        boundary: Boundary::Fixed,
        dt: 0.02,
    };
    let s0 = slope_of_angle(start_deg);
    let r0 = (1.5 * VOLUME / s0).sqrt();
    let x: Vec<f64> = (0..=elements).map(|i| i as f64 * hx).collect();
    let eta0: Vec<f64> = x
        .iter()
        .map(|&x| (0.5 * s0 * r0 * (1.0 - ((x - 1.0) / r0).powi(2))).max(0.0))
        .collect();
    let n = x.len();
    let gamma_s = vec![-theta_deg.to_radians().cos(); n];
    let surface = SurfaceParams {
        beta: 0.0,
        alpha: 1.0,
        eps: eps_elements * hx,
        gamma_s: gamma_s.clone(),
        gamma_s_wetted: gamma_s,
        max_iterations: 1000,
        tolerance: TOLERANCE,
    };
    let eps = surface.eps;
    let mut drop = DmfSurface::new(&params, surface, &eta0, &vec![0.0; n]).expect("builds");
    let zero = vec![0.0; n];
    let v0: f64 = drop.history().eta.iter().sum::<f64>() * hx;
    let mut energy = drop.energy();
    let mut rise = 0.0_f64;
    for step in 1..=3000 {
        let r = drop.step(&zero).unwrap_or_else(|e| panic!("step {step}: {e}"));
        let h = drop.history();
        assert!(h.eta.iter().all(|&e| e >= 0.0), "eta < 0 at step {step}");
        let v: f64 = h.eta.iter().sum::<f64>() * hx;
        assert!(
            ((v - v0) / v0).abs() < 1e-10,
            "volume drift {} at step {step}",
            (v - v0) / v0
        );
        assert!(r.residual <= TOLERANCE, "residual {} at step {step}", r.residual);
        let e = drop.energy();
        rise = rise.max((e - energy) / energy.abs());
        energy = e;
    }
    let shape = measure(&x, &drop.history().eta, eps).expect("a measurable drop");
    let s = slope_of_angle(theta_deg);
    let r = (1.5 * VOLUME / s).sqrt();
    let half_width = 0.5 * (shape.right.x - shape.left.x);
    let slope = 0.5 * (shape.left.slope + shape.right.slope);
    (half_width / r - 1.0, slope / s - 1.0, rise)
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
            let (r_err, s_err, _) = settle(theta, start, 800, 4.0);
            assert!(
                r_err.abs() < 0.02,
                "theta {theta} from {start}: half-width error {r_err:+.4}"
            );
            assert!(
                s_err.abs() < 0.03,
                "theta {theta} from {start}: slope error {s_err:+.4}"
            );
        }
    }
}

#[test]
fn refining_the_mesh_and_eps_together_shrinks_the_shape_error() {
    // hx / 4 and eps / 2: eps -> 0 while it spans ever more elements.
    for (theta, flatter, _) in ANGLES {
        let (r0, s0, _) = settle(theta, flatter, 200, 4.0);
        let (r1, s1, _) = settle(theta, flatter, 800, 8.0);
        let (coarse, fine) = (r0.abs().max(s0.abs()), r1.abs().max(s1.abs()));
        assert!(
            fine < 0.75 * coarse,
            "theta {theta}: error {coarse:.4} at hx = 0.01, eps = 0.04 and {fine:.4} at hx = 0.0025, eps = 0.02"
        );
    }
}

#[test]
fn the_surface_energy_never_rises_while_a_drop_relaxes() {
    // beta = 0 and no load: each step minimises energy + alpha |eta - eta^n|^2 / 2h, so the
    // energy cannot rise (to the minimiser's tolerance).
    for (theta, flatter, steeper) in ANGLES {
        for start in [flatter, steeper] {
            let (_, _, rise) = settle(theta, start, 400, 4.0);
            assert!(
                rise < 1e-9,
                "theta {theta} from {start}: energy rose by {rise:e} in a step"
            );
        }
    }
}
