//! Helpers shared by the integration tests: problem set-up and signal measurements.
#![allow(dead_code)]

use membrane_node::{build, Boundary, DescentOptions, MembraneParams, MembraneSolver};
use schemas::scene::MembraneSolverKind;

pub const KINDS: [&str; 3] = ["dmf-descent", "dmf-exact", "dmf-newmark"];

pub fn params(length: f64, elements: usize, sigma: f64, gamma: f64, boundary: Boundary, dt: f64) -> MembraneParams {
    MembraneParams {
        length,
        elements,
        sigma,
        gamma,
        boundary,
        dt,
    }
}

/// Node positions of a mesh with these parameters.
pub fn nodes(p: &MembraneParams) -> Vec<f64> {
    let count = match p.boundary {
        Boundary::Fixed => p.elements + 1,
        Boundary::Periodic => p.elements,
    };
    (0..count).map(|i| i as f64 * p.length / p.elements as f64).collect()
}

pub fn solver(kind: &str, p: &MembraneParams, eta0: &[f64], eta_t0: &[f64], load0: &[f64]) -> Box<dyn MembraneSolver> {
    build(&MembraneSolverKind::from_name(kind), p, DescentOptions::default(), eta0, eta_t0, load0)
        .unwrap_or_else(|e| panic!("building {kind}: {e}"))
}

/// An asymmetric shape with curvature everywhere, so lambda and every mode are active.
pub fn lumpy(x: f64) -> f64 {
    1.0 + 0.2 * x * (1.0 - x) + 0.05 * (3.0 * std::f64::consts::PI * x).sin()
}

pub fn max_abs(v: &[f64]) -> f64 {
    v.iter().fold(0.0, |m, a| m.max(a.abs()))
}

pub fn max_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).fold(0.0, |m, (x, y)| m.max((x - y).abs()))
}

/// The standing-wave problem of the analytic tests: on [0, L] with L = 2, sigma = 0.5,
/// gamma = 2 (wave speed 2, so the mode sin(2 pi x / L) has period T = 1),
/// eta0 = H + A sin(2 pi x / L), at rest, no load.
pub struct StandingWave {
    pub boundary: Boundary,
    pub elements: usize,
    pub dt: f64,
}

pub const WAVE_LENGTH: f64 = 2.0;
pub const WAVE_SIGMA: f64 = 0.5;
pub const WAVE_GAMMA: f64 = 2.0;
pub const WAVE_H: f64 = 1.0;
pub const WAVE_A: f64 = 0.05;
/// L / sqrt(gamma / sigma).
pub const WAVE_PERIOD: f64 = 1.0;

impl StandingWave {
    pub fn params(&self) -> MembraneParams {
        params(
            WAVE_LENGTH,
            self.elements,
            WAVE_SIGMA,
            WAVE_GAMMA,
            self.boundary,
            self.dt,
        )
    }

    /// Period of the semi-discrete (space-discretised, time-exact) mode: 2 pi / omega_h with
    /// omega_h = (2 / hx) sqrt(gamma / sigma) sin(pi hx / L).
    pub fn semi_discrete_period(&self) -> f64 {
        let hx = WAVE_LENGTH / self.elements as f64;
        let omega_h = 2.0 / hx * (WAVE_GAMMA / WAVE_SIGMA).sqrt() * (std::f64::consts::PI * hx / WAVE_LENGTH).sin();
        2.0 * std::f64::consts::PI / omega_h
    }

    /// eta - H at x = L/4 (a node: elements must be a multiple of 4), sampled at every step for
    /// `periods` analytic periods; the largest |lambda| seen is returned too.
    pub fn run(&self, kind: &str, periods: f64) -> (Vec<f64>, f64) {
        assert_eq!(self.elements % 4, 0, "x = L/4 must be a node");
        let p = self.params();
        let x = nodes(&p);
        let eta0: Vec<f64> = x
            .iter()
            .map(|x| WAVE_H + WAVE_A * (2.0 * std::f64::consts::PI * x / WAVE_LENGTH).sin())
            .collect();
        let zero = vec![0.0; x.len()];
        let mut membrane = solver(kind, &p, &eta0, &zero, &zero);
        let probe = self.elements / 4;
        let steps = (periods * WAVE_PERIOD / self.dt).ceil() as usize;
        let mut samples = Vec::with_capacity(steps + 1);
        samples.push(membrane.history().eta[probe] - WAVE_H);
        let mut lambda_max: f64 = 0.0;
        for _ in 0..steps {
            let report = membrane.step(&zero).unwrap_or_else(|e| panic!("{kind}: {e}"));
            lambda_max = lambda_max.max(report.lambda.abs());
            samples.push(membrane.history().eta[probe] - WAVE_H);
        }
        (samples, lambda_max)
    }
}

/// Mean period from successive upward zero crossings (linear interpolation between samples).
pub fn crossing_period(samples: &[f64], dt: f64) -> f64 {
    let crossings: Vec<f64> = samples
        .windows(2)
        .enumerate()
        .filter(|(_, w)| w[0] < 0.0 && w[1] >= 0.0)
        .map(|(n, w)| (n as f64 + w[0] / (w[0] - w[1])) * dt)
        .collect();
    assert!(
        crossings.len() >= 3,
        "need at least two full periods, got {} crossings",
        crossings.len()
    );
    (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64
}

/// Log-decay of the amplitude per period. For any sampled damped sinusoid
/// a_n = A r^n cos(theta n + phi) the quantity a_n^2 - a_{n-1} a_{n+1} equals
/// A^2 r^{2n} sin^2 theta exactly, so its ratio between two times gives the envelope's decay
/// independently of where the samples fall within a period.
pub fn log_decay_per_period(samples: &[f64], dt: f64, period: f64) -> f64 {
    let q = |n: usize| samples[n] * samples[n] - samples[n - 1] * samples[n + 1];
    let (first, last) = (1, samples.len() - 2);
    let per_step = 0.5 * (q(first) / q(last)).ln() / (last - first) as f64;
    per_step * period / dt
}

/// Observed orders log2(e_k / e_{k+1}) of errors under halving.
pub fn orders(errors: &[f64]) -> Vec<f64> {
    errors.windows(2).map(|e| (e[0] / e[1]).log2()).collect()
}

/// Values in scientific notation, for test logs.
pub fn scientific(values: &[f64]) -> String {
    values.iter().map(|v| format!("{v:.3e}")).collect::<Vec<_>>().join(", ")
}
