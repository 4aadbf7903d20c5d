//! The case both codes run: the built-in `dam-break` scene at spacing a / resolution (with the
//! user's `--set` overrides), its particles from the project's own lattice, and how a run of
//! it is measured (the surge front after every output step, its RMS error against Martin &
//! Moyce, the front at T* = 3.33).

use crate::Error;
use fluid_node::measure::validation::{interpolate, martin_moyce, rms_relative_error, surge_front};
use fluid_node::{Kind, Particles};
use schemas::fluid_scene::FluidSection;

/// The built-in scene both codes run.
pub const SCENE: &str = "dam-break";

/// The last point of Martin & Moyce: both runs go past it and report the front there.
pub const T_STAR_END: f64 = 3.33;

/// The dam break at one resolution.
#[derive(Debug, Clone)]
pub struct Case {
    /// Spacing a / resolution.
    pub resolution: usize,
    /// Column width a (m), from the scene's first fluid block.
    pub a: f64,
    /// The fluid section as `cosim` runs it.
    pub fluid: FluidSection,
    /// The output step (the scene's `time.dt`): both record the front after each.
    pub dt: f64,
    /// Output steps to run: past T* = 3.33 by two (as the project's validation does).
    pub steps: u64,
    /// The scene overrides `cosim run` gets, ours first, then the user's.
    pub overrides: Vec<String>,
}

impl Case {
    /// The scene at spacing a / `resolution` with the user's `extra` overrides, checked as
    /// `cosim` checks it.
    pub fn load(resolution: usize, extra: &[String]) -> Result<Self, Error> {
        let base = cosim::load_scene(SCENE, &[] as &[&str]).map_err(|e| Error::BadInput(e.message()))?;
        let block = base
            .fluid
            .blocks
            .first()
            .ok_or_else(|| Error::BadInput(format!("scene {SCENE}: no fluid block to take the column width from")))?;
        let a = block.x[1] - block.x[0];
        let spacing = a / resolution as f64;
        let scale = time_scale(a, base.fluid.gravity);
        let dt = base.time.dt;
        let steps = (T_STAR_END / scale / dt).ceil() as u64 + 2;
        let mut overrides = vec![
            format!("fluid.spacing={spacing}"),
            format!("time.t_end={}", steps as f64 * dt),
            // The particles after every step: the front is measured on the same instants as
            // the peer's.
            "output.every=1".to_string(),
        ];
        overrides.extend(extra.iter().cloned());
        let scene = cosim::load_scene(SCENE, &overrides).map_err(|e| Error::BadInput(format!("--set: {}", e.message())))?;
        Ok(Self {
            resolution,
            a,
            dt: scene.time.dt,
            steps: scene.steps() as u64,
            fluid: scene.fluid,
            overrides,
        })
    }

    /// T* per second of simulated time: sqrt(2 g / a).
    pub fn time_scale(&self) -> f64 {
        time_scale(self.a, self.fluid.gravity)
    }
}

fn time_scale(a: f64, gravity: [f64; 2]) -> f64 {
    (2.0 * gravity[0].hypot(gravity[1]) / a).sqrt()
}

/// The front Z = x / a of fluid particles at `points` (the project's definition:
/// [`surge_front`]).
pub fn front(points: impl IntoIterator<Item = [f64; 2]>, l0: f64, a: f64) -> f64 {
    let mut p = Particles::default();
    for x in points {
        p.push(Kind::Fluid, x, [0.0, 0.0]);
    }
    surge_front(&p, l0) / a
}

/// What a front history (T*, Z) measures.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FrontMeasure {
    /// RMS relative error over Martin & Moyce's points, unshifted.
    pub rms: f64,
    /// The same against their clock shifted by [`GATE_SHIFT`] (their gate's opening time),
    /// as `cosim study dam-break`'s `front_shifted`.
    pub rms_shifted: f64,
    /// The front at T* = 3.33, in a.
    pub at_end: f64,
}

/// The shift of Martin & Moyce's clock, in T*, for [`FrontMeasure::rms_shifted`]: the points
/// move to T* - 0.3, those before 0 are left out (docs/fluid.md, the gate delay).
pub const GATE_SHIFT: f64 = 0.3;

/// The RMS errors and the end front of `history`; an error if it stops short of T* = 3.33.
pub fn measure(history: &[(f64, f64)], code: &str) -> Result<FrontMeasure, Error> {
    let short = || Error::RunFailed(format!("{code}: the front history ends before T* = {T_STAR_END}"));
    let error = rms_relative_error(history, &martin_moyce()).ok_or_else(short)?;
    let shifted: Vec<(f64, f64)> = martin_moyce()
        .into_iter()
        .map(|(t, z)| (t - GATE_SHIFT, z))
        .filter(|&(t, _)| t > 0.0)
        .collect();
    let rms_shifted = rms_relative_error(history, &shifted).ok_or_else(short)?.rms;
    let at_end = interpolate(history, T_STAR_END).ok_or_else(short)?;
    Ok(FrontMeasure { rms: error.rms, rms_shifted, at_end })
}
