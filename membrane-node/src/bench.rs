//! Throughput of one membrane solver on a fixed reference problem, for the benchmark tables.
//!
//! The problem: fixed ends on [0, 1], at rest from a lumpy shape with many modes
//! (eta0 = 1 + 0.2 x(1-x) + 0.05 sin(3 pi x) + 0.01 sin(40 pi x)), sigma = gamma = 1, under a
//! steady non-uniform load (so lambda works every step), descent tolerance 1e-10. A single
//! eigenmode would flatter the descent, which then converges in one iteration. A short untimed warm-up first, so the timing excludes
//! construction and first-touch effects.

use std::time::Instant;

use crate::dmf_descent::DescentOptions;
use crate::solver::{build, Boundary, MembraneParams, SolverError};
use schemas::scene::MembraneSolverKind;

/// Warm-up: a tenth of the timed steps, at least one and at most this many.
const WARM_UP_STEPS: usize = 20;

/// One measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchRow {
    pub solver: String,
    pub elements: usize,
    pub dt: f64,
    pub steps: usize,
    pub seconds: f64,
    pub steps_per_second: f64,
    /// Mean minimiser iterations per timed step (1 for the direct solvers).
    pub mean_iterations: f64,
}

/// Times `steps` steps of `solver` on the reference problem.
pub fn run(solver: &str, elements: usize, dt: f64, steps: usize) -> Result<BenchRow, SolverError> {
    if steps == 0 {
        return Err(SolverError::Invalid("benchmark `steps` must be at least 1".into()));
    }
    let params = MembraneParams {
        length: 1.0,
        elements,
        sigma: 1.0,
        gamma: 1.0,
        boundary: Boundary::Fixed,
        dt,
    };
    params.validate()?;
    let pi = std::f64::consts::PI;
    let xs: Vec<f64> = (0..=elements).map(|i| i as f64 / elements as f64).collect();
    let eta0: Vec<f64> = xs
        .iter()
        .map(|&x| 1.0 + 0.2 * x * (1.0 - x) + 0.05 * (3.0 * pi * x).sin() + 0.01 * (40.0 * pi * x).sin())
        .collect();
    let load: Vec<f64> = xs.iter().map(|&x| 0.5 + x).collect();
    let zero = vec![0.0; eta0.len()];
    let options = DescentOptions {
        tolerance: 1e-10,
        ..Default::default()
    };
    let kind = MembraneSolverKind::from_name(solver);
    let mut membrane = build(&kind, &params, options, &eta0, &zero, &load)?;
    for _ in 0..(steps / 10).clamp(1, WARM_UP_STEPS) {
        membrane.step(&load)?;
    }
    let mut iterations = 0u64;
    let start = Instant::now();
    for _ in 0..steps {
        iterations += u64::from(membrane.step(&load)?.iterations);
    }
    let seconds = start.elapsed().as_secs_f64();
    Ok(BenchRow {
        solver: membrane.name().to_string(),
        elements,
        dt,
        steps,
        seconds,
        steps_per_second: if seconds > 0.0 {
            steps as f64 / seconds
        } else {
            f64::INFINITY
        },
        mean_iterations: iterations as f64 / steps as f64,
    })
}

/// A drop relaxing to rest without gravity (beta = 0): the validation problem of
/// `dmf-surface`, whose answer is Young's parabola (physics.md section 5).
#[derive(Debug, Clone, PartialEq)]
pub struct DropSettle {
    /// Relative errors of the half-width and the mean edge slope against the parabola.
    pub half_width_error: f64,
    pub slope_error: f64,
    /// Over every step: the largest |volume drift| (relative), the smallest eta, the largest
    /// stationarity residual and the largest rise of the energy in a step (relative).
    pub max_volume_drift: f64,
    pub min_eta: f64,
    pub max_residual: f64,
    pub max_energy_rise: f64,
    pub steps: usize,
    pub seconds: f64,
    /// Active-set iterations (tridiagonal solves) per step.
    pub mean_iterations: f64,
}

/// Relax a drop of area `volume` on [0, 2] from the parabola of angle `start_deg` towards
/// Young's angle `theta_deg` (gamma_g = 1, alpha = 1, dt = 0.02, 3000 steps: t = 60, many
/// relaxation times), with `elements` elements and eps = `eps_elements` elements.
pub fn settle_drop(
    theta_deg: f64,
    start_deg: f64,
    volume: f64,
    elements: usize,
    eps_elements: f64,
    tolerance: f64,
) -> Result<DropSettle, SolverError> {
    use crate::dmf_surface::{DmfSurface, SurfaceParams};
    use crate::droplet::{measure, slope_of_angle};
    use crate::solver::MembraneSolver;
    const STEPS: usize = 3000;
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
    let r0 = (1.5 * volume / s0).sqrt();
    let x: Vec<f64> = (0..=elements).map(|i| i as f64 * hx).collect();
    let eta0: Vec<f64> = x
        .iter()
        .map(|&x| (0.5 * s0 * r0 * (1.0 - ((x - 0.5 * length) / r0).powi(2))).max(0.0))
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
        tolerance,
    };
    let eps = surface.eps;
    let mut drop = DmfSurface::new(&params, surface, &eta0, &vec![0.0; n])?;
    let zero = vec![0.0; n];
    let area = |eta: &[f64]| eta.iter().sum::<f64>() * hx;
    let v0 = area(&drop.history().eta);
    let mut energy = drop.energy();
    let (mut drift, mut min_eta, mut residual, mut rise, mut iterations) =
        (0.0_f64, f64::INFINITY, 0.0_f64, 0.0_f64, 0);
    let start = Instant::now();
    for _ in 0..STEPS {
        let r = drop.step(&zero)?;
        let eta = &drop.history().eta;
        drift = drift.max(((area(eta) - v0) / v0).abs());
        min_eta = eta.iter().fold(min_eta, |m, &e| m.min(e));
        residual = residual.max(r.residual);
        iterations += u64::from(r.iterations);
        let e = drop.energy();
        rise = rise.max((e - energy) / energy.abs());
        energy = e;
    }
    let seconds = start.elapsed().as_secs_f64();
    let shape = measure(&x, &drop.history().eta, eps)
        .ok_or_else(|| SolverError::Invalid(format!("the settled drop is too thin to measure at M = {elements}")))?;
    let s = slope_of_angle(theta_deg);
    let r = (1.5 * volume / s).sqrt();
    Ok(DropSettle {
        half_width_error: 0.5 * (shape.right.x - shape.left.x) / r - 1.0,
        slope_error: 0.5 * (shape.left.slope + shape.right.slope) / s - 1.0,
        max_volume_drift: drift,
        min_eta,
        max_residual: residual,
        max_energy_rise: rise,
        steps: STEPS,
        seconds,
        mean_iterations: iterations as f64 / STEPS as f64,
    })
}
