//! `cosim bench ...`: the benchmarks. Each prints its rows to stdout as they are measured
//! (runs of the process set report their progress on stderr too), and says how many of its
//! runs stopped: a benchmark with a failed run exits 1. A benchmark measures; the tests assert.

use crate::{Error, RunOptions};
use membrane_node::bench::{run, BenchRow};
use schemas::scene::MembraneSolverKind;
use std::fmt::Write;

/// How a benchmark went: its runs, and how many of them stopped (each is a row that says why).
#[derive(Debug, Clone, Copy, Default)]
pub struct Outcome {
    pub runs: usize,
    pub stopped: usize,
}

impl Outcome {
    fn count(&mut self, ok: bool) {
        self.runs += 1;
        self.stopped += usize::from(!ok);
    }

    /// Ok if no run stopped, else [`Error::BenchStopped`].
    pub fn result(self) -> Result<(), Error> {
        match self.stopped {
            0 => Ok(()),
            stopped => Err(Error::BenchStopped { stopped, runs: self.runs }),
        }
    }
}

const SIZES: [usize; 3] = [240, 2_400, 24_000];
const DTS: [f64; 2] = [1e-2, 1e-3];

/// Steepest descent needs about kappa * ln(1/tol) / 2 iterations, kappa = 1 + 4 gamma h^2 / (sigma hx^2)
/// on the benchmark membrane (L = 1, sigma = gamma = 1). Beyond this many per step the
/// descent is not run: it would take minutes and say nothing new.
const DESCENT_ITERATION_BUDGET: f64 = 2.0e5;

/// Wall time a measurement aims for.
const MEASURE_SECONDS: f64 = 0.3;

fn descent_iterations(elements: usize, dt: f64) -> f64 {
    let hx = 1.0 / elements as f64;
    let kappa = 1.0 + 4.0 * dt * dt / (hx * hx);
    0.5 * kappa * (1e10f64).ln()
}

/// `cosim bench membrane`: steps per second of each membrane solver, in-process (no
/// exchange), and the dmf-exact over dmf-descent speed ratio.
pub fn membrane(steps: usize) -> Result<Outcome, Error> {
    let mut outcome = Outcome::default();
    println!(
        "membrane solvers, fixed ends, L = 1, sigma = gamma = 1, in-process (no exchange); descent tolerance 1e-10"
    );
    println!(
        "{:<12} {:>8} {:>8} {:>8} {:>12} {:>14} {:>10}",
        "solver", "M", "dt", "steps", "seconds", "steps/s", "iter/step"
    );
    let mut ratio = String::new();
    for &dt in &DTS {
        for &m in &SIZES {
            let mut rows: Vec<BenchRow> = Vec::new();
            for kind in [
                MembraneSolverKind::DmfExact,
                MembraneSolverKind::DmfNewmark,
                MembraneSolverKind::DmfDescent,
            ] {
                let solver = kind.name();
                if kind == MembraneSolverKind::DmfDescent && descent_iterations(m, dt) > DESCENT_ITERATION_BUDGET {
                    println!(
                        "{solver:<12} {m:>8} {dt:>8.0e} {:>8} (not run: about {:.0e} iterations per step predicted)",
                        "-",
                        descent_iterations(m, dt)
                    );
                    continue;
                }
                let fail = |e| Error::node_failed(format!("{solver} at M = {m}, dt = {dt}: {e}"));
                // Size each measurement to about MEASURE_SECONDS from a short first timing;
                // a first timing that already took that long is the measurement.
                let probe = run(solver, m, dt, 3).map_err(fail)?;
                let n = ((MEASURE_SECONDS * probe.steps_per_second) as usize).clamp(3, steps.max(3) * 100);
                let row = match probe.seconds >= MEASURE_SECONDS || n == probe.steps {
                    true => probe,
                    false => run(solver, m, dt, n).map_err(fail)?,
                };
                outcome.count(true);
                println!(
                    "{:<12} {:>8} {:>8.0e} {:>8} {:>12.4} {:>14.1} {:>10.1}",
                    row.solver, row.elements, row.dt, row.steps, row.seconds, row.steps_per_second, row.mean_iterations
                );
                rows.push(row);
            }
            let sps = |name: &str| rows.iter().find(|r| r.solver == name).map(|r| r.steps_per_second);
            if let (Some(e), Some(d)) = (
                sps(MembraneSolverKind::DmfExact.name()),
                sps(MembraneSolverKind::DmfDescent.name()),
            ) {
                let _ = writeln!(
                    ratio,
                    "  M = {m:>6}, dt = {dt:.0e}: dmf-exact is {:.0} times faster than dmf-descent",
                    e / d
                );
            }
        }
    }
    println!("speed ratio:\n{ratio}");
    Ok(outcome)
}

/// `cosim bench fluid`: the dam break and the hydrostatic tank in-process
/// (`fluid_node::measure::bench::report`), each run's progress on stderr.
pub fn fluid(resolutions: &[usize], full: bool) -> Result<Outcome, Error> {
    let mut current: Option<(String, crate::progress::Progress)> = None;
    let mut progress = |label: &str, t: f64, t_end: f64| {
        // Progress counts milliseconds of simulated time, the dam break's step.
        let total = (t_end * 1e3).round() as u64;
        if current.as_ref().is_none_or(|(l, _)| l != label) {
            if let Some((_, p)) = &current {
                p.finish();
            }
            current = Some((label.to_string(), crate::progress::Progress::counting(label, total, "ms simulated", false)));
        }
        if let Some((_, p)) = current.as_mut() {
            p.update((t * 1e3).round() as u64, || format!("t = {t:.3} s"));
        }
    };
    let result = fluid_node::measure::bench::report(resolutions, full, &mut |l| println!("{l}"), &mut progress);
    if let Some((_, p)) = &current {
        p.finish();
    }
    let runs = resolutions.len() * schemas::fluid_scene::FluidSolverKind::PARTICLES.len() * 2;
    result.map_err(|e| Error::node_failed(e.to_string()))?;
    Ok(Outcome { runs, stopped: 0 })
}

/// A benchmark's run of scene `text` with `overrides`, logged to `out`; its progress is
/// reported under `label`.
fn bench_plan(
    label: String,
    source: &str,
    text: &str,
    overrides: &[String],
    out: std::path::PathBuf,
) -> Result<(crate::Scene, RunOptions), Error> {
    let scene = crate::parse_scene(source, text, overrides)?;
    let mut options = RunOptions::new(out);
    options.label = Some(label);
    Ok((scene, options))
}

/// The reason a run stopped, for a table row: the error's first sentence.
fn first_sentence(e: &str) -> &str {
    e.split(". ").next().unwrap_or(e)
}

/// `cosim bench coupling`: the coupled scenes with each acceleration at one tolerance, run
/// as the real process set: passes per step (mean and most), unconverged steps, wall time,
/// and the exchange's share of the step time; explicit coupling alongside where it is stable.
pub fn coupling(t_end: f64, tolerance: f64) -> Result<Outcome, Error> {
    // (scene, overrides, what it is, whether explicit coupling is stable on it)
    let cases: [(&str, &[&str], &str, bool); 2] = [
        ("membrane-wave", &[], "validation: added mass 0.58 x membrane", true),
        (
            "membrane-wave-light",
            &["fluid.spacing=0.025", "membrane.elements=40"],
            "hard case: added mass 35 x membrane (half resolution); explicit coupling must stop as unstable",
            false,
        ),
    ];
    let schemes: [(&str, &[&str]); 4] = [
        ("explicit", &["coupling.scheme=explicit"]),
        (
            "constant",
            &["coupling.scheme=implicit", "coupling.acceleration=constant"],
        ),
        ("aitken", &["coupling.scheme=implicit", "coupling.acceleration=aitken"]),
        (
            "iqn-ils",
            &["coupling.scheme=implicit", "coupling.acceleration=iqn-ils"],
        ),
    ];
    let dir = crate::scratch::TempDir::create("bench-coupling")?;
    let mut outcome = Outcome::default();
    println!(
        "coupled runs to t = {t_end}, implicit tolerance {tolerance:e}, relaxation from each scene"
    );
    println!(
        "{:<22} {:<9} {:>6} {:>8} {:>6} {:>11} {:>9} {:>12} {:>10}",
        "scene", "scheme", "steps", "passes", "most", "unconverged", "wall s", "exchange p50", "exch share"
    );
    for (scene, extra, what, explicit_stable) in cases {
        println!("# {scene}: {what}");
        for (name, keys) in schemes {
            let mut overrides: Vec<String> = extra.iter().chain(keys.iter()).map(|s| s.to_string()).collect();
            overrides.push(format!("time.t_end={t_end}"));
            overrides.push(format!("coupling.tolerance={tolerance:e}"));
            let (source, text) = crate::scenes::resolve(scene)?;
            let label = format!("bench coupling {scene} {name}");
            let (s, options) = bench_plan(label, &source, &text, &overrides, dir.join(&format!("{scene}-{name}.mcap")))?;
            let result = crate::run(&s, &options);
            // The added-mass instability caught is the row's finding, not a failed run.
            let may_stop = name == "explicit" && !explicit_stable;
            match &result {
                Err(e) if may_stop => outcome.count(matches!(e, Error::Unstable(_))),
                r => outcome.count(r.is_ok()),
            }
            match result {
                Ok(sum) => {
                    let c = sum.coupling.as_ref();
                    println!(
                        "{:<22} {:<9} {:>6} {:>8.2} {:>6} {:>11} {:>9.2} {:>9.1} us {:>9.1} %",
                        scene,
                        name,
                        sum.steps,
                        c.map_or(0.0, |c| c.mean_iterations),
                        c.map_or(0, |c| c.max_iterations),
                        c.map_or(0, |c| c.unconverged_steps),
                        sum.wall_seconds,
                        1e6 * sum.exchange_median,
                        100.0 * sum.exchange_total / sum.stepping_seconds.max(1e-300),
                    );
                }
                Err(e) => {
                    println!("{scene:<22} {name:<9} stopped: {}", first_sentence(&e.message()));
                }
            }
        }
    }
    Ok(outcome)
}

/// `cosim bench pump`: the scene at each coupling scheme, spacing and force amplitude (a
/// factor on its `membrane.force`), run as the real process set to `t_end`: the net area
/// through `fluid.flux_section` per `output.period`, the mean and sample standard deviation
/// over the periods after the first, and the wall time. A run that stops is reported with
/// the step and the reason, and the others go on. Every scene is checked before any runs.
pub fn pump(
    scene: &str,
    amplitudes: &[f64],
    spacings: &[f64],
    schemes: &[String],
    t_end: f64,
) -> Result<Outcome, Error> {
    let (source, text) = crate::scenes::resolve(scene)?;
    let base = crate::parse_scene(&source, &text, &[] as &[&str])?;
    if base.fluid.flux_section.is_none() || base.output.period.is_none() {
        return Err(Error::bad_input(format!(
            "{source}: `cosim bench pump` needs fluid.flux_section and output.period in the scene"
        )));
    }
    let force = base.membrane.force.clone();
    let mut plans = Vec::new();
    let dir = crate::scratch::TempDir::create("bench-pump")?;
    for scheme in schemes {
        for &spacing in spacings {
            for &a in amplitudes {
                let overrides = vec![
                    format!("time.t_end={t_end}"),
                    format!("fluid.spacing={spacing}"),
                    format!("coupling.scheme={scheme}"),
                    format!("membrane.force=\"{a}*({force})\""),
                ];
                let out = dir.join(&format!("{scheme}-{spacing}-{a}.mcap"));
                let label = format!("bench pump {scheme} spacing {spacing} A = {a}");
                plans.push((
                    (scheme.clone(), spacing, a),
                    bench_plan(label, &source, &text, &overrides, out)?,
                ));
            }
        }
    }
    let mut outcome = Outcome::default();
    println!(
        "{source}: net area through x = {} per period of {} (force {force} times A), to t = {t_end}; mean and sample std over periods 2..N",
        base.fluid.flux_section.unwrap_or_default(),
        base.output.period.unwrap_or_default(),
    );
    println!(
        "{:<9} {:>8} {:>5} {:>9} {:>8}  {:>9} {:>9} {:>8}  per period",
        "scheme", "spacing", "A", "particles", "wall s", "mean", "std", "mean/std"
    );
    for ((scheme, spacing, a), (s, options)) in &plans {
        let result = crate::run(s, options);
        outcome.count(result.is_ok());
        match result {
            Ok(sum) => {
                let areas: Vec<f64> = sum.flux_periods.iter().map(|f| f.0).collect();
                let rest = areas.get(1..).unwrap_or(&[]);
                let n = rest.len() as f64;
                let mean = rest.iter().sum::<f64>() / n.max(1.0);
                let std = (rest.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0).max(1.0)).sqrt();
                let ratio = if rest.len() >= 2 && std > 0.0 {
                    format!("{:>8.2}", mean / std)
                } else {
                    format!("{:>8}", "-")
                };
                let list: Vec<String> = areas.iter().map(|x| format!("{x:.4}")).collect();
                println!(
                    "{:<9} {:>8} {:>5} {:>9} {:>8.1}  {:>9.4} {:>9.4} {ratio}  {}",
                    scheme,
                    spacing,
                    a,
                    sum.fluid.as_ref().map_or(0, |f| f.fluid_particles),
                    sum.wall_seconds,
                    mean,
                    std,
                    list.join(" ")
                );
            }
            Err(e) => {
                println!("{scheme:<9} {spacing:>8} {a:>5} stopped: {}", first_sentence(&e.message()));
            }
        }
    }
    Ok(outcome)
}

/// `cosim bench droplet`: the surface membrane's accuracy against its cost (a drop settling
/// to Young's parabola, by resolution and eps), and the sliding drop's speed against the
/// slope and alpha (the droplet-slope scene with the hydrostatic liquid, in-process).
pub fn droplet() -> Result<Outcome, Error> {
    use membrane_node::bench::settle_drop;
    let mut outcome = Outcome::default();
    println!(
        "drop at rest, no gravity, V = 0.1 on [0, 2], from a flatter start, 3000 steps (t = 60), tolerance 1e-8"
    );
    println!(
        "{:>6} {:>6} {:>8} {:>8} {:>11} {:>11} {:>9} {:>10} {:>9}",
        "theta", "M", "hx", "eps", "R error %", "slope err %", "wall s", "us/step", "iter/step"
    );
    for (theta, start) in [(20.0, 10.0), (45.0, 25.0), (60.0, 30.0), (90.0, 60.0)] {
        for (m, k) in [(200, 4.0), (400, 4.0), (800, 4.0), (1600, 4.0), (800, 8.0), (1600, 8.0)] {
            let d = settle_drop(theta, start, 0.1, m, k, 1e-8).map_err(|e| Error::node_failed(e.to_string()))?;
            outcome.count(true);
            let hx = 2.0 / m as f64;
            println!(
                "{theta:>6} {m:>6} {hx:>8.5} {:>8.4} {:>11.3} {:>11.3} {:>9.2} {:>10.1} {:>9.1}",
                k * hx,
                100.0 * d.half_width_error,
                100.0 * d.slope_error,
                d.seconds,
                1e6 * d.seconds / d.steps as f64,
                d.mean_iterations
            );
        }
    }
    println!(
        "\nsliding drop (droplet-slope: V = 0.3, theta = 60, hydrostatic liquid, dt = 0.02), speed from the centroid over t in [2, 4]"
    );
    println!(
        "{:>7} {:>6} {:>10} {:>18} {:>12} {:>10} {:>10} {:>9}",
        "slope", "alpha", "speed", "alpha U / g sin", "nodes/step", "rear deg", "front deg", "wall s"
    );
    for (slope, alpha) in [
        (15.0, 1.0),
        (30.0, 1.0),
        (45.0, 1.0),
        (60.0, 1.0),
        (45.0, 0.5),
        (45.0, 2.0),
    ] {
        let r = slide(slope, alpha).map_err(Error::node_failed)?;
        outcome.count(true);
        let sin = f64::to_radians(slope).sin();
        println!(
            "{slope:>7} {alpha:>6} {:>10.4} {:>18.4} {:>12.3} {:>10.2} {:>10.2} {:>9.2}",
            r.0,
            r.0 * alpha / sin,
            r.4,
            r.1,
            r.2,
            r.3
        );
    }
    Ok(outcome)
}

/// droplet-slope at `slope_deg` and `alpha`, stepped in-process with the hydrostatic loads:
/// (mean speed over the second half, rear and front angles at the end, wall seconds, mesh
/// nodes the drop moves per step).
/// The drop must not reach the domain's end, where it stops.
fn slide(slope_deg: f64, alpha: f64) -> Result<(f64, f64, f64, f64, f64), String> {
    let (source, text) = crate::scenes::resolve("droplet-slope").map_err(|e| e.to_string())?;
    let (sin, cos) = slope_deg.to_radians().sin_cos();
    // t = 4: the fastest drop here (U = 1) stops short of the domain's end.
    let overrides = [
        format!("fluid.gravity=[{sin},{}]", -cos),
        format!("membrane.surface.alpha={alpha}"),
        "time.t_end=4".to_string(),
    ];
    let scene = fluid_node::load_scene(&source, &text, &overrides).map_err(|e| e.to_string())?;
    let mut m = membrane_node::model::Membrane::from_scene(&scene)?;
    let h = fluid_node::hydrostatic::Hydrostatic {
        rho: scene.fluid.rho,
        gravity: scene.fluid.gravity,
    };
    let eps = scene
        .membrane
        .surface
        .eps(scene.membrane.length, scene.membrane.elements);
    let x = m.x().to_vec();
    let (mut f_p, f_v) = (vec![0.0; x.len()], vec![0.0; x.len()]);
    let steps = scene.steps();
    let centroid = |eta: &[f64]| {
        membrane_node::droplet::measure(&x, eta, eps)
            .ok_or_else(|| format!("slope {slope_deg}, alpha {alpha}: the drop cannot be measured"))
    };
    let start = std::time::Instant::now();
    let mut mid = None;
    for step in 1..=steps {
        h.loads(&x, m.eta(), &mut f_p);
        m.advance(&f_p, &f_v)?;
        if step == steps / 2 {
            mid = Some((m.t(), centroid(m.eta())?.centroid));
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    let end = centroid(m.eta())?;
    if end.right.x > scene.membrane.length - 0.05 {
        return Err(format!(
            "slope {slope_deg}, alpha {alpha}: the drop reached the domain's end"
        ));
    }
    let (t_mid, c_mid) = mid.ok_or("the run is too short")?;
    let speed = (end.centroid - c_mid) / (m.t() - t_mid);
    let hx = scene.membrane.length / scene.membrane.elements as f64;
    Ok((
        speed,
        end.left.angle_deg,
        end.right.angle_deg,
        seconds,
        speed * scene.time.dt / hx,
    ))
}
