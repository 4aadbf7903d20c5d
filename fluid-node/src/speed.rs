//! The built-in fluid's largest speed as estimated before a run, for the Courant check of a
//! fixed `time.dt`. An estimate, not a bound: the fluid node measures every sub-step's speed
//! and stops a run that breaks the limit, naming the largest dt that would have passed.
//!
//! - A fluid with a free surface (alone, or a droplet's liquid) can fall: the initial speed
//!   plus the smaller of free fall over its height, sqrt(2 g H), and the viscous terminal
//!   speed across it, g D^2 / (8 nu) ([`fall_speed`]).
//! - A fluid sealed under a membrane cannot fall: gravity only sets its hydrostatic pressure,
//!   and it moves as the membrane moves it. Linear theory of a membrane over a layer of depth
//!   H (docs/coupling.md) makes each membrane mode k an oscillator with the fluid's added mass,
//!   m_k = sigma + rho / (k tanh kH), and stiffness gamma k^2 + rho g. Each mode is started from
//!   the membrane's initial velocity and its initial shape's departure from equilibrium, and
//!   driven by the force's projection; the largest speed of its surface particles is the
//!   mode's velocity over tanh kH (the horizontal flow that feeds it). The estimate is the
//!   initial block speed plus the sum of the modes' largest speeds ([`sealed_speed`]).

use crate::geometry::lattice::block_points;
use crate::timestep::{Limits, VISCOUS_NUMBER};
use schemas::fluid_scene::{FluidBlock, FluidSection};
use schemas::formula::Formula;
use schemas::scene::{membrane_args, BoundaryKind, Check, MembraneSection, Scene, SceneError, MEMBRANE_FORMULA_VARS};
use std::f64::consts::PI;

/// Points at which the membrane's formulas are sampled for the modal estimate.
const SAMPLES: usize = 128;
/// Modes the estimate follows (the lowest ones; higher modes of a smooth forcing are small).
const MODES: usize = 32;
/// Force samples in time at most; the oscillators are advanced exactly between them.
const TIME_SAMPLES: usize = 2000;

/// How the speed was estimated, for the message of a refused time step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SpeedModel {
    /// A free surface: free fall or the viscous terminal speed.
    Fall,
    /// Sealed under a membrane: its modes in linear theory.
    SealedModes,
}

impl SpeedModel {
    pub fn describe(self) -> &'static str {
        match self {
            SpeedModel::Fall => "the initial speed plus the smaller of free fall sqrt(2 g H) and the terminal speed g D^2/(8 nu)",
            SpeedModel::SealedModes => {
                "the speed of a fluid sealed under the membrane, which moves with it: the initial speed plus each of \
                 the membrane's modes in linear theory (from its initial velocity, its initial shape and the force, \
                 with the fluid's added mass) over tanh(kH)"
            }
        }
    }
}

/// The largest speed, in the membrane's linear theory, of a fluid layer sealed under it
/// (see the module documentation). `Err` holds the key of the formula that failed to
/// evaluate, and why.
pub fn sealed_speed(m: &MembraneSection, f: &FluidSection, t_end: f64, dt: f64) -> Result<f64, (String, String)> {
    let compile = |key: &'static str, src: &str| {
        Formula::compile(src, MEMBRANE_FORMULA_VARS)
            .map(|g| (key, g))
            .map_err(|e| (key.to_string(), e))
    };
    let (eta0, eta_t0, force) = (
        compile("membrane.eta0", &m.eta0)?,
        compile("membrane.eta_t0", &m.eta_t0)?,
        compile("membrane.force", &m.force)?,
    );
    let basis = Basis::new(m.boundary, m.length);
    let at = |(key, g): &(&str, Formula), t: f64| -> Result<Vec<f64>, (String, String)> {
        basis
            .x
            .iter()
            .map(|&x| g.eval(&membrane_args(x, t, m.length)).map_err(|e| (key.to_string(), e)))
            .collect()
    };
    let shape = at(&eta0, 0.0)?;
    let depth = layer_depth(f, &basis, &shape);
    if depth <= 0.0 {
        return Ok(block_speed(f));
    }
    let g_down = -f.gravity[1];
    let modes: Vec<Mode> = (1..=MODES)
        .map(|n| {
            let k = basis.wavenumber(n);
            let mass = m.sigma + f.rho / (k * (k * depth).tanh());
            // A fluid above the membrane's weight would make low modes unstable; the estimate
            // leaves that to the node's check and keeps the elastic stiffness.
            let stiffness = (m.gamma * k * k + f.rho * g_down).max(m.gamma * k * k);
            Mode {
                mass,
                omega: (stiffness / mass).sqrt(),
                surface: 1.0 / (k * depth).tanh(),
            }
        })
        .collect();
    let mut x = basis.project(&basis.departure(m.boundary, &shape), MODES);
    let mut v = basis.project(&remove_mean(at(&eta_t0, 0.0)?), MODES);
    let mut peak: Vec<f64> = v.iter().map(|c| c.abs()).collect();
    let steps = (t_end / dt).round().max(1.0) as usize;
    let samples = steps.min(TIME_SAMPLES);
    let h = t_end / samples as f64;
    let uses_time = force.1.uses(1);
    let mut load = basis.project(&remove_mean(at(&force, 0.0)?), MODES);
    for s in 0..samples {
        if uses_time {
            load = basis.project(&remove_mean(at(&force, (s as f64 + 0.5) * h)?), MODES);
        }
        for (i, md) in modes.iter().enumerate() {
            (x[i], v[i]) = md.advance(x[i], v[i], load[i], h);
            peak[i] = peak[i].max(v[i].abs());
        }
    }
    let membrane: f64 = modes.iter().zip(&peak).map(|(md, p)| p * md.surface).sum();
    Ok(block_speed(f) + membrane)
}

/// The largest initial speed of the fluid's blocks.
pub fn block_speed(f: &FluidSection) -> f64 {
    f.blocks
        .iter()
        .map(|b| b.velocity[0].hypot(b.velocity[1]))
        .fold(0.0, f64::max)
}

/// The speed a fluid with a free surface may reach: the initial block speed plus the smaller
/// of free fall over its extent along gravity (down to the lowest wall), sqrt(2 g H), and the
/// viscous terminal speed across it, g D^2 / (8 nu).
pub fn fall_speed(f: &FluidSection) -> f64 {
    let g = (f.gravity[0].powi(2) + f.gravity[1].powi(2)).sqrt();
    let mut speed = block_speed(f);
    if g > 0.0 && !f.blocks.is_empty() {
        let down = [f.gravity[0] / g, f.gravity[1] / g];
        let across = [-down[1], down[0]];
        let corners = |b: &FluidBlock| [[b.x[0], b.y[0]], [b.x[1], b.y[0]], [b.x[0], b.y[1]], [b.x[1], b.y[1]]];
        let proj = |p: [f64; 2], e: [f64; 2]| p[0] * e[0] + p[1] * e[1];
        let (mut top, mut bottom) = (f64::INFINITY, f64::NEG_INFINITY);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        for b in &f.blocks {
            for c in corners(b) {
                top = top.min(proj(c, down));
                bottom = bottom.max(proj(c, down));
                lo = lo.min(proj(c, across));
                hi = hi.max(proj(c, across));
            }
        }
        for w in &f.walls {
            for c in w.points() {
                bottom = bottom.max(proj(c, down));
            }
        }
        let free_fall = (2.0 * g * (bottom - top)).sqrt();
        let nu = f.mu / f.rho;
        let terminal = if nu > 0.0 {
            g * (hi - lo).powi(2) / (8.0 * nu)
        } else {
            f64::INFINITY
        };
        speed += free_fall.min(terminal);
    }
    speed
}

/// Check a fixed time step (`time.dt`, when `adaptive_dt` is false) of a fluid with a free
/// surface against the Courant and viscous limits. With `adaptive_dt` the solver picks
/// sub-steps and this passes.
pub fn validate_step(f: &FluidSection, file: &str, dt: f64) -> Result<(), SceneError> {
    check_step(f, file, dt, fall_speed(f), SpeedModel::Fall)
}

/// The scene's fixed time step against the fluid's limits, at the speed this kind of fluid
/// can reach: sealed under the membrane, or with a free surface.
pub fn validate_scene_step(scene: &Scene, file: &str) -> Result<(), SceneError> {
    let f = &scene.fluid;
    if !f.enabled() || f.adaptive_dt {
        return Ok(());
    }
    let (speed, model) = if scene.sealed() {
        let speed = sealed_speed(&scene.membrane, f, scene.time.t_end, scene.time.dt)
            .map_err(|(key, problem)| Check::new(file).error(&key, problem))?;
        (speed, SpeedModel::SealedModes)
    } else {
        (fall_speed(f), SpeedModel::Fall)
    };
    check_step(f, file, scene.time.dt, speed, model)
}

/// Check a fixed time step against the limits at the largest speed `speed`, estimated by
/// `model` (named in the message).
pub fn check_step(f: &FluidSection, file: &str, dt: f64, speed: f64, model: SpeedModel) -> Result<(), SceneError> {
    let check = Check::new(file);
    if !f.enabled() || f.adaptive_dt {
        return Ok(());
    }
    let lim = Limits::new(f.spacing, f.rho, f.mu, f.courant, speed);
    if dt > lim.courant_dt {
        return check.fail("time.dt", format!(
            "the fixed step {dt} breaks the fluid's Courant limit: dt * u / spacing = {:.3} > fluid.courant = {} \
             with u = {:.4} estimated as {}; the largest fixed dt that passes is {:.3e}, or set \
             fluid.adaptive_dt = true (sub-steps under the limit, sized by the speeds as they come)",
            dt * speed / f.spacing,
            f.courant,
            speed,
            model.describe(),
            largest_passing(lim.courant_dt)
        ));
    }
    if dt > lim.viscous_dt {
        return check.fail("time.dt", format!(
            "the fixed step {dt} breaks the fluid's viscous limit dt <= {VISCOUS_NUMBER} rho spacing^2 / mu; \
             the largest fixed dt that passes is {:.3e}, or set fluid.adaptive_dt = true",
            largest_passing(lim.viscous_dt)
        ));
    }
    Ok(())
}

/// `limit` rounded down to four significant digits, so that the number a message prints is
/// itself a step that passes.
fn largest_passing(limit: f64) -> f64 {
    let scale = 10f64.powi(limit.log10().floor() as i32 - 3);
    let d = (limit / scale).floor() * scale;
    if d <= limit {
        d
    } else {
        limit
    }
}

/// One membrane mode over the layer: an undamped oscillator.
struct Mode {
    mass: f64,
    omega: f64,
    /// The surface particles' largest speed per unit of the mode's velocity, 1 / tanh kH.
    surface: f64,
}

impl Mode {
    /// Position and velocity after `h` under the force (per unit area) `load`, held over
    /// the interval: the exact solution, so the sampling in time needs no stability limit.
    fn advance(&self, x: f64, v: f64, load: f64, h: f64) -> (f64, f64) {
        let w = self.omega;
        let rest = load / (self.mass * w * w);
        let (s, c) = (w * h).sin_cos();
        let d = x - rest;
        (rest + d * c + v / w * s, -d * w * s + v * c)
    }
}

/// The sample points and the modes of the membrane's span: sines for fixed ends (the
/// membrane's own modes), cosines and sines for periodic ends (both counted as one mode of
/// amplitude hypot(a, b)).
struct Basis {
    boundary: BoundaryKind,
    length: f64,
    x: Vec<f64>,
    /// Per mode, the quadrature weight times cos(kx) and sin(kx) at each sample (validation
    /// projects the force at every time sample: the table makes that a product).
    cos: Vec<Vec<f64>>,
    sin: Vec<Vec<f64>>,
}

impl Basis {
    fn new(boundary: BoundaryKind, length: f64) -> Self {
        let x: Vec<f64> = match boundary {
            BoundaryKind::Fixed => (0..=SAMPLES).map(|i| length * i as f64 / SAMPLES as f64).collect(),
            BoundaryKind::Periodic => (0..SAMPLES).map(|i| length * i as f64 / SAMPLES as f64).collect(),
        };
        let w = length / SAMPLES as f64;
        let weight = |i: usize| match boundary == BoundaryKind::Fixed && (i == 0 || i == SAMPLES) {
            true => 0.5 * w,
            false => w,
        };
        let k = |n: usize| wavenumber(boundary, length, n);
        let table = |f: fn(f64) -> f64| -> Vec<Vec<f64>> {
            (1..=MODES)
                .map(|n| x.iter().enumerate().map(|(i, &xi)| weight(i) * f(k(n) * xi)).collect())
                .collect()
        };
        let (cos, sin) = (table(f64::cos), table(f64::sin));
        Self {
            boundary,
            length,
            x,
            cos,
            sin,
        }
    }

    fn wavenumber(&self, n: usize) -> f64 {
        wavenumber(self.boundary, self.length, n)
    }

    /// The amplitudes of modes 1..=modes (at most [`MODES`]) of `g` (trapezoidal rule on the
    /// samples).
    fn project(&self, g: &[f64], modes: usize) -> Vec<f64> {
        let dot = |row: &[f64]| row.iter().zip(g).map(|(w, v)| w * v).sum::<f64>();
        (0..modes.min(MODES))
            .map(|n| {
                let (a, b) = (dot(&self.cos[n]), dot(&self.sin[n]));
                let scale = 2.0 / self.length;
                match self.boundary {
                    BoundaryKind::Fixed => scale * b,
                    BoundaryKind::Periodic => scale * a.hypot(b),
                }
            })
            .collect()
    }

    /// The shape's departure from the equilibrium of the same volume (and, with fixed ends,
    /// the same end heights): the parabola through the ends with that volume, or the mean.
    fn departure(&self, boundary: BoundaryKind, shape: &[f64]) -> Vec<f64> {
        match boundary {
            BoundaryKind::Periodic => remove_mean(shape.to_vec()),
            BoundaryKind::Fixed => {
                let (l, n) = (self.length, shape.len() - 1);
                let (a, b) = (shape[0], shape[n]);
                let mean = trapezoid_mean(shape);
                // p(x) = a + (b - a) x / L + c x (L - x), whose mean is (a + b) / 2 + c L^2 / 6.
                let c = (mean - 0.5 * (a + b)) * 6.0 / (l * l);
                self.x
                    .iter()
                    .zip(shape)
                    .map(|(&x, &s)| s - (a + (b - a) * x / l + c * x * (l - x)))
                    .collect()
            }
        }
    }
}

fn wavenumber(boundary: BoundaryKind, length: f64, n: usize) -> f64 {
    match boundary {
        BoundaryKind::Fixed => n as f64 * PI / length,
        BoundaryKind::Periodic => 2.0 * n as f64 * PI / length,
    }
}

fn trapezoid_mean(g: &[f64]) -> f64 {
    let n = g.len() - 1;
    (0.5 * (g[0] + g[n]) + g[1..n].iter().sum::<f64>()) / n as f64
}

/// `g` less its mean: the volume constraint's multiplier takes up the uniform part.
fn remove_mean(mut g: Vec<f64>) -> Vec<f64> {
    let mean = g.iter().sum::<f64>() / g.len() as f64;
    g.iter_mut().for_each(|v| *v -= mean);
    g
}

/// The mean depth of the fluid under the membrane: its blocks' area over the span (the
/// lattice points under eta0 for a block filled `under_membrane`).
fn layer_depth(f: &FluidSection, basis: &Basis, shape: &[f64]) -> f64 {
    let l0 = f.spacing;
    let top = |x: f64| {
        let i = ((x.rem_euclid(basis.length)) / basis.length * SAMPLES as f64).round() as usize;
        shape[i.min(shape.len() - 1)]
    };
    let points: usize = f
        .blocks
        .iter()
        .map(|b| {
            let pts = block_points(f, b);
            match b.under_membrane {
                true => pts.iter().filter(|p| p[1] < top(p[0])).count(),
                false => pts.len(),
            }
        })
        .sum();
    points as f64 * l0 * l0 / basis.length
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_oscillator_step_is_exact() {
        let md = Mode {
            mass: 2.0,
            omega: 3.0,
            surface: 1.0,
        };
        let (mut x, mut v) = (0.1, 0.0);
        for _ in 0..1000 {
            (x, v) = md.advance(x, v, 0.0, 2.0 * PI / 3.0 / 1000.0);
        }
        assert!((x - 0.1).abs() < 1e-12 && v.abs() < 1e-12, "{x} {v}");
        // A suddenly applied load: the mode overshoots to twice the static deflection, at
        // the speed omega * static.
        let (mut peak, mut x, mut v) = (0.0f64, 0.0, 0.0);
        for _ in 0..1000 {
            (x, v) = md.advance(x, v, 1.8, 1e-3);
            peak = peak.max(v.abs());
        }
        let static_ = 1.8 / (2.0 * 9.0);
        assert!((peak - 3.0 * static_).abs() < 1e-6 * peak, "{peak}");
    }

    #[test]
    fn a_single_mode_projects_to_its_amplitude() {
        for boundary in [BoundaryKind::Fixed, BoundaryKind::Periodic] {
            let b = Basis::new(boundary, 2.0);
            let k3 = b.wavenumber(3);
            let g: Vec<f64> = b.x.iter().map(|&x| 0.7 * (k3 * x).sin()).collect();
            let c = b.project(&g, 5);
            assert!((c[2] - 0.7).abs() < 1e-9, "{boundary:?}: {c:?}");
            assert!(c[0].abs() < 1e-9 && c[4].abs() < 1e-9, "{boundary:?}: {c:?}");
        }
    }

    /// membrane-wave's pulse, A cos(kx) exp(-((t - t0)/tau)^2), leaves its mode moving at
    /// (A / m) tau sqrt(pi) exp(-(omega tau)^2 / 4), m = sigma + rho / (k tanh kH); the layer's
    /// surface moves at that over tanh kH. A sealed fluid under gravity moves no faster.
    fn membrane_wave(overrides: &[&str]) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../orchestrator/src/scenes/membrane-wave.toml"))
            .unwrap();
        let o: Vec<String> = overrides.iter().map(|s| s.to_string()).collect();
        crate::load_scene("membrane-wave.toml", &text, &o)
    }

    #[test]
    fn a_sealed_fluid_moves_as_the_membrane_in_linear_theory() {
        let s = membrane_wave(&[]).unwrap();
        let (m, f) = (&s.membrane, &s.fluid);
        let (k, h) = (2.0 * std::f64::consts::PI, 0.25);
        let mass = m.sigma + f.rho / (k * (k * h).tanh());
        let omega = (m.gamma * k * k / mass).sqrt();
        let tau = 0.05f64;
        let v = 0.4 / mass * tau * std::f64::consts::PI.sqrt() * (-(omega * tau).powi(2) / 4.0).exp();
        let want = v / (k * h).tanh();
        let got = sealed_speed(m, f, s.time.t_end, s.time.dt).unwrap();
        assert!((got / want - 1.0).abs() < 0.01, "estimate {got}, linear theory {want}");
        // Gravity stiffens the mode (rho g): the speed falls a little, and free fall (2.2 m/s
        // over the 0.25 deep layer) is no part of it.
        let g = membrane_wave(&["fluid.gravity=[0, -9.81]"]).unwrap();
        let got_g = sealed_speed(&g.membrane, &g.fluid, g.time.t_end, g.time.dt).unwrap();
        assert!(got_g < got && got_g > 0.8 * got, "{got_g} against {got}");
        assert!(fall_speed(&g.fluid) > 2.2);
    }

    #[test]
    fn a_refused_step_names_the_largest_step_that_passes() {
        let e = membrane_wave(&["membrane.force=\"40*cos(2*pi*x)*exp(-(((t-0.15)/0.05)^2))\""]).unwrap_err();
        assert_eq!(e.key, "time.dt", "{e}");
        assert!(e.problem.contains("fluid.adaptive_dt = true") && e.problem.contains("sealed"), "{e}");
        let dt = e
            .problem
            .split("the largest fixed dt that passes is ")
            .nth(1)
            .and_then(|r| r.split([',', ' ']).next())
            .unwrap_or_else(|| panic!("no dt in {e}"));
        let force = "membrane.force=\"40*cos(2*pi*x)*exp(-(((t-0.15)/0.05)^2))\"";
        let ok = membrane_wave(&[force, &format!("time.dt={dt}")]);
        assert!(ok.is_ok(), "dt = {dt} from the message: {ok:?}");
        assert!(dt.parse::<f64>().unwrap() > 3e-4, "{dt}");
    }
}
