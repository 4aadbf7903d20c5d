//! Throughput of the fluid solvers on a dam break (Martin & Moyce's column, a = 0.1 m,
//! height 2a, tank 6a long), for the benchmark tables.

use crate::diagnostics::StageTimes;
use crate::solver::{build, FluidError};
use schemas::fluid_scene::{FluidBlock, FluidSection, FluidSolverKind, WallSpec};
use std::fmt;
use std::time::Instant;

/// Column width a (m).
pub const A: f64 = 0.1;

/// One measurement.
#[derive(Debug, Clone, PartialEq)]
pub struct BenchRow {
    pub solver: String,
    /// Spacing a / resolution.
    pub resolution: usize,
    pub threads: usize,
    pub particles: usize,
    pub fluid: usize,
    /// Steps (sub-steps of the adaptive stepping).
    pub steps: u64,
    pub seconds: f64,
    /// Fluid particles times sub-steps per wall-clock second.
    pub fluid_steps_per_second: f64,
    pub mean_ppe_iterations: f64,
    pub stages: StageTimes,
}

impl fmt::Display for BenchRow {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let total = self.stages.total().max(f64::MIN_POSITIVE);
        write!(
            f,
            "{:<10} a/{:<3} threads {} particles {:>6} (fluid {:>6}) steps {:>5} {:>8.2} s {:>10.0} fluid-steps/s ppe-it {:>5.1} |",
            self.solver,
            self.resolution,
            self.threads,
            self.particles,
            self.fluid,
            self.steps,
            self.seconds,
            self.fluid_steps_per_second,
            self.mean_ppe_iterations
        )?;
        for (name, t) in StageTimes::NAMES.iter().zip(self.stages.as_array()) {
            write!(f, " {name} {:.0}%", 100.0 * t / total)?;
        }
        Ok(())
    }
}

/// The dam-break section at spacing a / resolution.
pub fn dam_break_section(solver: FluidSolverKind, resolution: usize) -> FluidSection {
    FluidSection {
        solver,
        spacing: A / resolution as f64,
        adaptive_dt: true,
        blocks: vec![FluidBlock {
            x: [0.0, A],
            y: [0.0, 2.0 * A],
            velocity: [0.0, 0.0],
            under_membrane: false,
        }],
        walls: vec![WallSpec {
            tank: Some([0.0, 6.0 * A, 0.0, 3.0 * A]),
            polyline: None,
        }],
        ..FluidSection::default()
    }
}

/// Dimensionless time of the last Martin & Moyce point (T = t sqrt(2 g / a)).
const T_LAST: f64 = 3.33;

/// A measured run of the dam break: the row, and the RMS front error if it was measured.
/// `progress` hears the simulated time and the end time after every step.
fn dam_break_run(
    solver: FluidSolverKind,
    resolution: usize,
    threads: usize,
    t_end: Option<f64>,
    front: bool,
    progress: &mut (dyn FnMut(f64, f64) + Send),
) -> Result<(BenchRow, Option<f64>), FluidError> {
    let section = dam_break_section(solver.clone(), resolution);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads.max(1))
        .build()
        .map_err(|e| FluidError::Invalid(format!("thread pool: {e}")))?;
    let dt = 1e-3;
    pool.install(|| {
        let mut fluid = build(&section, dt)?;
        let particles = fluid.particles().len();
        let nfluid = fluid.particles().count(crate::Kind::Fluid);
        let (mut stages, mut steps, mut iterations, mut seconds) = (StageTimes::default(), 0u64, 0u64, 0.0);
        let whole = T_LAST / (2.0 * crate::measure::validation::G / A).sqrt() + 2.0 * dt;
        let t_end = if front { whole } else { t_end.unwrap_or(whole) };
        let mut each = |d: &crate::StepDiagnostics, s: f64| {
            stages.add(&d.stages);
            steps += u64::from(d.substeps);
            iterations += u64::from(d.ppe_iterations);
            seconds += s;
            progress(d.time, t_end);
        };
        let mut error = None;
        if front {
            let run = crate::measure::validation::dam_break_front(fluid.as_mut(), A, dt, &mut each)?;
            error = Some(run.error.rms);
        } else {
            while fluid.time() < t_end - 1e-12 {
                let t = Instant::now();
                let d = fluid.step(dt.min(t_end - fluid.time()))?;
                each(&d, t.elapsed().as_secs_f64());
            }
        }
        let row = BenchRow {
            solver: solver.name().into(),
            resolution,
            threads,
            particles,
            fluid: nfluid,
            steps,
            seconds,
            fluid_steps_per_second: nfluid as f64 * steps as f64 / seconds.max(f64::MIN_POSITIVE),
            mean_ppe_iterations: iterations as f64 / steps.max(1) as f64,
            stages,
        };
        Ok((row, error))
    })
}

/// Resolutions from this one on are timed over a short window only (the full run to
/// T = 3.33 on both solvers and thread counts would take far longer than the report's budget).
pub const SHORT_FROM: usize = 80;
/// The window (s) of the short runs.
pub const SHORT_WINDOW: f64 = 0.02;

/// The benchmark report: the dam break at a/r for each r of `resolutions`, both solvers, 1 and
/// 2 threads, with the RMS front error against Martin & Moyce (to T = 3.33, from the 1-thread
/// run; results are identical on 2 threads; from [`SHORT_FROM`] on timed over
/// [`SHORT_WINDOW`] only unless `full`), then the hydrostatic bottom-pressure noise. Each
/// line goes to `line` as soon as it is measured; `progress` hears (the run, simulated time,
/// its end) after every step of a dam-break run.
pub fn report(
    resolutions: &[usize],
    full: bool,
    line: &mut dyn FnMut(&str),
    progress: &mut (dyn FnMut(&str, f64, f64) + Send),
) -> Result<(), FluidError> {
    line(&format!(
        "Dam break (Martin & Moyce column a = {A} m, 2a high, tank 6a), to T = t sqrt(2g/a) = {T_LAST} unless noted; \
         steps count sub-steps; time is wall time in the step calls"
    ));
    line(&format!(
        "{:<10} {:>5} {:>3} {:>9} {:>7} {:>6} {:>8} {:>12} {:>7}  {:<58} front RMS err",
        "solver",
        "res",
        "thr",
        "particles",
        "fluid",
        "steps",
        "wall s",
        "fl-steps/s",
        "ppe-it",
        "stage shares % (nb/expl/coll/asm/solve/corr)"
    ));
    for &r in resolutions {
        for solver in FluidSolverKind::PARTICLES {
            let short = !full && r >= SHORT_FROM;
            let mut err = None;
            for threads in [1, 2] {
                let label = format!("bench fluid {solver} a/{r} {threads} thread{}", if threads == 1 { "" } else { "s" });
                let mut tick = |t: f64, t_end: f64| progress(&label, t, t_end);
                let (row, e) = if short {
                    dam_break_run(solver.clone(), r, threads, Some(SHORT_WINDOW), false, &mut tick)?
                } else {
                    dam_break_run(solver.clone(), r, threads, None, threads == 1, &mut tick)?
                };
                if e.is_some() {
                    err = e;
                }
                let total = row.stages.total().max(f64::MIN_POSITIVE);
                let shares: Vec<String> = row
                    .stages
                    .as_array()
                    .iter()
                    .map(|t| format!("{:.0}", 100.0 * t / total))
                    .collect();
                let err_text = match (short, threads, err) {
                    (true, _, _) => format!("n/a: timed over t < {SHORT_WINDOW} s only (--full for all)"),
                    (false, 1, Some(e)) => format!("{e:.4}"),
                    _ => "(same as 1 thread)".to_string(),
                };
                line(&format!(
                    "{:<10} a/{:<3} {:>3} {:>9} {:>7} {:>6} {:>8.2} {:>12.3e} {:>7.1}  {:<58} {}",
                    row.solver,
                    row.resolution,
                    row.threads,
                    row.particles,
                    row.fluid,
                    row.steps,
                    row.seconds,
                    row.fluid_steps_per_second,
                    row.mean_ppe_iterations,
                    shares.join("/"),
                    err_text
                ));
            }
        }
    }
    line("\nHydrostatic tank (0.1 m wide, H = 0.2 m, spacing 5 mm, dt 5e-4, sampled over t in [0.5, 1] s):");
    for solver in FluidSolverKind::PARTICLES {
        let label = format!("bench fluid hydrostatic {solver}");
        let n = hydrostatic_with(solver.clone(), &mut |t, t_end| progress(&label, t, t_end))?;
        line(&format!(
            "{:<10} bottom pressure / rho g (H - y) = {:.4}   std / rho g H = {:.3e}   ({} samples)",
            solver, n.ratio, n.std_over_rho_g_h, n.samples
        ));
    }
    Ok(())
}

/// The hydrostatic case of tests/hydrostatic_pressure.rs, with the bottom-pressure noise.
pub fn hydrostatic(solver: FluidSolverKind) -> Result<crate::measure::validation::HydrostaticNoise, FluidError> {
    hydrostatic_with(solver, &mut |_, _| {})
}

/// [`hydrostatic`], telling `progress` the simulated time and the end time after each step.
fn hydrostatic_with(
    solver: FluidSolverKind,
    progress: &mut dyn FnMut(f64, f64),
) -> Result<crate::measure::validation::HydrostaticNoise, FluidError> {
    let (w, depth) = (0.1, 0.2);
    let section = FluidSection {
        solver,
        spacing: 0.005,
        blocks: vec![FluidBlock {
            x: [0.0, w],
            y: [0.0, depth],
            velocity: [0.0, 0.0],
            under_membrane: false,
        }],
        walls: vec![WallSpec {
            tank: Some([0.0, w, 0.0, 0.3]),
            polyline: None,
        }],
        ..FluidSection::default()
    };
    let dt = 5e-4;
    let mut fluid = build(&section, dt)?;
    let rho = section.rho;
    crate::measure::validation::hydrostatic_noise(fluid.as_mut(), rho, depth, dt, 0.5, 1.0, progress)
}
