//! Validation measures shared by the tests and the benchmark report: the dam-break surge front
//! against Martin & Moyce (1952) and the noise of the hydrostatic bottom pressure.

use crate::particles::{Kind, Particles};
use crate::solver::{FluidError, FluidSolver};

/// Gravity (m/s^2) the validation cases use (the scene default).
pub const G: f64 = 9.81;

/// Martin & Moyce (1952), (T, Z): surge front Z = x/a against T = t sqrt(2 g / a).
const MARTIN_MOYCE_CSV: &str = include_str!("../../data/martin_moyce_1952_surge_front.csv");

/// Indices of the fluid particles.
pub fn fluid_indices(p: &Particles) -> Vec<usize> {
    (0..p.len()).filter(|&i| p.kind[i] == Kind::Fluid).collect()
}

/// The surge front of the particles `p` (spacing `l0`): [`surge_front_of`] their fluid.
pub fn surge_front(p: &Particles, l0: f64) -> f64 {
    let fluid: Vec<[f64; 2]> = fluid_indices(p).into_iter().map(|i| p.position[i]).collect();
    surge_front_of(&fluid, l0)
}

/// The surge front: the largest x of a fluid particle (of the positions `fluid`) with at
/// least two fluid neighbours within 2.1 spacings (isolated splashes do not count), plus half
/// a spacing (the particle's own extent, so that the front of the column starts at its
/// edge). Shared by the in-process measurement and the one from a logged run.
pub fn surge_front_of(fluid: &[[f64; 2]], l0: f64) -> f64 {
    let r2 = (2.1 * l0).powi(2);
    // Candidates from the right: the first with two close fluid neighbours is the front.
    let mut by_x: Vec<usize> = (0..fluid.len()).collect();
    by_x.sort_by(|&a, &b| fluid[b][0].total_cmp(&fluid[a][0]));
    for &i in &by_x {
        let xi = fluid[i];
        let near = fluid
            .iter()
            .enumerate()
            .filter(|&(j, q)| {
                let d = [q[0] - xi[0], q[1] - xi[1]];
                j != i && d[0] * d[0] + d[1] * d[1] < r2
            })
            .take(2)
            .count();
        if near >= 2 {
            return xi[0] + 0.5 * l0;
        }
    }
    f64::NEG_INFINITY
}

/// (T, Z) of Martin & Moyce (1952), from fluid-node/data/martin_moyce_1952_surge_front.csv.
pub fn martin_moyce() -> Vec<(f64, f64)> {
    MARTIN_MOYCE_CSV
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with('T') && !l.trim().is_empty())
        .map(|l| {
            let (t, z) = l.split_once(',').expect("T,Z");
            (t.trim().parse().expect("T"), z.trim().parse().expect("Z"))
        })
        .collect()
}

/// Linear interpolation in a history of (t, value) sorted by t; `None` past its end.
pub fn interpolate(hist: &[(f64, f64)], t: f64) -> Option<f64> {
    let k = hist.iter().position(|h| h.0 >= t)?;
    if k == 0 {
        return Some(hist[0].1);
    }
    let (a, b) = (hist[k - 1], hist[k]);
    Some(a.1 + (b.1 - a.1) * (t - a.0) / (b.0 - a.0))
}

/// The comparison of a simulated front history with the measurements.
#[derive(Debug, Clone, PartialEq)]
pub struct FrontError {
    /// (T, Z measured, Z simulated) at the measured points.
    pub points: Vec<(f64, f64, f64)>,
    /// RMS of the relative errors (Z_sim - Z) / Z.
    pub rms: f64,
}

/// RMS relative error of the front history `hist` (T, Z) against `data` (T, Z); `None` if the
/// history ends before the last measured point.
pub fn rms_relative_error(hist: &[(f64, f64)], data: &[(f64, f64)]) -> Option<FrontError> {
    let mut points = Vec::with_capacity(data.len());
    let mut sum = 0.0;
    for &(t, z) in data {
        let zs = interpolate(hist, t)?;
        sum += ((zs - z) / z).powi(2);
        points.push((t, z, zs));
    }
    Some(FrontError {
        rms: (sum / data.len().max(1) as f64).sqrt(),
        points,
    })
}

/// The result of [`dam_break_front`].
#[derive(Debug, Clone, PartialEq)]
pub struct FrontRun {
    pub error: FrontError,
    /// (T, Z) after every step, from T = 0.
    pub history: Vec<(f64, f64)>,
    /// Sub-steps taken.
    pub substeps: u64,
}

/// Run a dam break of column width `a` (the column's front at x = a, its back wall at x = 0)
/// in steps of `dt` past the last point of Martin & Moyce, recording the front, and compare.
/// `each` sees every step's diagnostics and the wall seconds of the step call alone.
pub fn dam_break_front(
    fluid: &mut dyn FluidSolver,
    a: f64,
    dt: f64,
    mut each: impl FnMut(&crate::StepDiagnostics, f64),
) -> Result<FrontRun, FluidError> {
    let data = martin_moyce();
    let t_scale = (2.0 * G / a).sqrt();
    let t_last = data.last().map_or(0.0, |d| d.0) / t_scale;
    let mut history = vec![(0.0, surge_front(fluid.particles(), fluid.spacing()) / a)];
    let mut substeps = 0u64;
    while fluid.time() < t_last + 2.0 * dt {
        let t = std::time::Instant::now();
        let d = fluid.step(dt)?;
        each(&d, t.elapsed().as_secs_f64());
        substeps += u64::from(d.substeps);
        history.push((
            fluid.time() * t_scale,
            surge_front(fluid.particles(), fluid.spacing()) / a,
        ));
    }
    let error = rms_relative_error(&history, &data)
        .ok_or_else(|| FluidError::Invalid("the dam-break run ended before the last measured point".into()))?;
    Ok(FrontRun {
        error,
        history,
        substeps,
    })
}

/// The bottom-layer sums of the hydrostatic check: over fluid particles with y < l0 (the
/// bottom at y = 0, the surface at `depth`), (sum p, sum rho g (depth - y), count).
pub fn bottom_pressure(p: &Particles, l0: f64, rho: f64, g: f64, depth: f64) -> (f64, f64, usize) {
    let fluid = (0..p.len())
        .filter(|&i| p.kind[i] == Kind::Fluid)
        .map(|i| (p.position[i][1], p.pressure[i]));
    bottom_pressure_of(fluid, l0, rho, g, depth)
}

/// [`bottom_pressure`] of fluid particles given as (y, p).
pub fn bottom_pressure_of(
    fluid: impl Iterator<Item = (f64, f64)>,
    l0: f64,
    rho: f64,
    g: f64,
    depth: f64,
) -> (f64, f64, usize) {
    let (mut p_sum, mut ref_sum, mut count) = (0.0, 0.0, 0);
    for (y, p) in fluid.filter(|&(y, _)| y < l0) {
        p_sum += p;
        ref_sum += rho * g * (depth - y);
        count += 1;
    }
    (p_sum, ref_sum, count)
}

/// The bottom-pressure samples of water at rest of depth H, summed up to [`HydrostaticNoise`].
#[derive(Debug, Clone, Copy, Default)]
pub struct BottomSamples {
    p_sum: f64,
    ref_sum: f64,
    s1: f64,
    s2: f64,
    n: usize,
}

impl BottomSamples {
    /// One instant's [`bottom_pressure`] sums, with rho g H.
    pub fn add(&mut self, (p, r, c): (f64, f64, usize), rho_g_h: f64) {
        self.p_sum += p;
        self.ref_sum += r;
        let mean = p / c.max(1) as f64 / rho_g_h;
        self.s1 += mean;
        self.s2 += mean * mean;
        self.n += 1;
    }

    pub fn noise(&self) -> HydrostaticNoise {
        let n = self.n.max(1) as f64;
        let m = self.s1 / n;
        let var = (self.s2 / n - m * m).max(0.0);
        HydrostaticNoise {
            ratio: self.p_sum / self.ref_sum,
            std_over_rho_g_h: var.sqrt(),
            samples: self.n,
        }
    }
}

/// Time statistics of the bottom pressure of water at rest of depth H.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HydrostaticNoise {
    /// Time mean of sum p / sum rho g (H - y) over the bottom layer.
    pub ratio: f64,
    /// Time standard deviation of the bottom layer's mean pressure, over rho g H.
    pub std_over_rho_g_h: f64,
    pub samples: usize,
}

/// Water of depth `depth` at rest in a tank: steps of `dt` to `t_end`, sampling the bottom
/// pressure after `t_settle`.
pub fn hydrostatic_noise(
    fluid: &mut dyn FluidSolver,
    rho: f64,
    depth: f64,
    dt: f64,
    t_settle: f64,
    t_end: f64,
    progress: &mut dyn FnMut(f64, f64),
) -> Result<HydrostaticNoise, FluidError> {
    let l0 = fluid.spacing();
    let mut samples = BottomSamples::default();
    while fluid.time() < t_end - 1e-9 * dt {
        fluid.step(dt)?;
        progress(fluid.time(), t_end);
        if fluid.time() > t_settle {
            samples.add(bottom_pressure(fluid.particles(), l0, rho, G, depth), rho * G * depth);
        }
    }
    Ok(samples.noise())
}
