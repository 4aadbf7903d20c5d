//! Coupled runs of the real process set: `cosim` with a membrane node and a fluid node, the
//! loads and the boundary crossing shared memory every step.

use std::path::Path;
use std::process::Stdio;
use std::time::{Duration, Instant};

mod common;
use common::*;

#[derive(Clone, PartialEq, prost::Message)]
struct CouplingMsg {
    #[prost(uint64, tag = "2")]
    step: u64,
    #[prost(uint32, tag = "4")]
    iterations: u32,
    #[prost(double, repeated, tag = "5")]
    residuals: Vec<f64>,
    #[prost(bool, tag = "7")]
    converged: bool,
    #[prost(double, tag = "8")]
    energy: f64,
    #[prost(double, tag = "11")]
    membrane_energy: f64,
    #[prost(double, tag = "12")]
    fluid_kinetic_energy: f64,
    #[prost(double, tag = "13")]
    fluid_potential_energy: f64,
    #[prost(double, tag = "14")]
    work_external: f64,
    #[prost(double, tag = "15")]
    work_fluid: f64,
    #[prost(double, tag = "16")]
    dissipated_membrane: f64,
    #[prost(double, tag = "17")]
    dissipated_fluid: f64,
}

#[derive(Clone, PartialEq, prost::Message)]
struct FluidDiagnosticsMsg {
    #[prost(uint64, tag = "2")]
    step: u64,
    #[prost(double, tag = "22")]
    fluid_area: f64,
}

/// The time and amplitude of the first Fourier mode cos(2 pi x / L) of each logged membrane
/// state.
fn mode_series(path: &Path) -> (Vec<f64>, Vec<f64>) {
    let states: Vec<MembraneStateMsg> = decode(path, "/membrane/state");
    let length = 1.0;
    let (mut times, mut amp) = (Vec::new(), Vec::new());
    for s in &states {
        let h = length / s.x.len() as f64;
        let a: f64 =
            s.x.iter()
                .zip(&s.eta)
                .map(|(x, e)| e * (2.0 * std::f64::consts::PI * x).cos() * h)
                .sum();
        times.push(s.t);
        amp.push(2.0 * a / length);
    }
    (times, amp)
}

/// Linear interpolation of the zero crossings of `amp` over `times`: all, or the upward ones.
fn zero_crossings(times: &[f64], amp: &[f64], upward_only: bool) -> Vec<f64> {
    (1..amp.len())
        .filter(|&i| if upward_only { amp[i - 1] < 0.0 && amp[i] >= 0.0 } else { (amp[i - 1] > 0.0) != (amp[i] > 0.0) })
        .map(|i| times[i - 1] + (times[i] - times[i - 1]) * amp[i - 1] / (amp[i - 1] - amp[i]))
        .collect()
}

/// The amplitude of the first mode of each logged membrane state, and its angular frequency
/// from the mean spacing of the zero crossings.
fn mode_frequency(path: &Path) -> (f64, Vec<f64>) {
    let (times, amp) = mode_series(path);
    let crossings = zero_crossings(&times, &amp, false);
    assert!(crossings.len() >= 3, "too few zero crossings: {crossings:?}");
    let half = (crossings[crossings.len() - 1] - crossings[0]) / (crossings.len() - 1) as f64;
    (std::f64::consts::PI / half, amp)
}

/// The amplitude the first mode keeps per period, from the first whole period to the last:
/// the studies' `mode-amplitude-kept` metric on the log.
fn kept_per_period(path: &Path) -> f64 {
    use cosim::study::spec::{Measure, Metric};
    let metric = Metric {
        name: "kept".into(),
        measure: Measure::ModeAmplitudeKept,
        reference: None,
        mode: Some("cos(2*pi*x/L)".into()),
        shift: None,
        after: None,
    };
    let measured = cosim::study::metrics::measure(path, &[metric]).unwrap_or_else(|e| panic!("{}", e.message()));
    measured.values["kept"]
}

/// Whole periods of the first mode in the log (between upward zero crossings).
fn whole_periods(path: &Path) -> usize {
    let (times, amp) = mode_series(path);
    zero_crossings(&times, &amp, true).len().saturating_sub(1)
}

/// Start `cosim run glass` to `t_end`; returns it and its two node processes, once both run.
fn spawn_glass(out: &Path, t_end: &str) -> (std::process::Child, Vec<u32>) {
    let run = cosim()
        .args([
            "run",
            "glass",
            "--quiet",
            "--set",
            &format!("time.t_end={t_end}"),
            "--out",
            out.to_str().unwrap(),
        ])
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    let mut nodes = Vec::new();
    while nodes.len() < 2 && start.elapsed() < Duration::from_secs(20) {
        nodes = children_of(run.id());
        std::thread::sleep(Duration::from_millis(20));
    }
    assert_eq!(
        nodes.len(),
        2,
        "cosim should run a membrane and a fluid process: {nodes:?}"
    );
    (run, nodes)
}

#[test]
fn glass_runs_as_three_processes_with_area_and_volume_conserved() {
    let out = out_file("glass");
    let (mut run, nodes) = spawn_glass(&out, "1");
    assert!(nodes.iter().all(|&p| p != run.id() && p != std::process::id()));
    let status = run.wait().unwrap();
    let mut err = String::new();
    std::io::Read::read_to_string(run.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(status.success(), "{err}");

    let states: Vec<MembraneStateMsg> = decode(&out, "/membrane/state");
    assert_eq!(states.len(), 501, "the membrane state goes out every coupled step");
    let v0 = states[0].volume;
    for s in &states {
        assert!(
            ((s.volume - v0) / v0).abs() < 1e-10,
            "step {}: volume {} vs {v0}",
            s.step,
            s.volume
        );
    }
    let fluid: Vec<FluidDiagnosticsMsg> = decode(&out, "/fluid/diagnostics");
    assert!(fluid.len() > 50);
    for f in &fluid[1..] {
        assert!(
            ((f.fluid_area - v0) / v0).abs() < 5e-3,
            "step {}: fluid area {} vs membrane volume {v0}",
            f.step,
            f.fluid_area
        );
    }
    let coupling: Vec<CouplingMsg> = decode(&out, "/coupling");
    assert_eq!(coupling.len(), 500);
    assert!(coupling.iter().all(|c| c.iterations == 1 && c.energy.is_finite()));
    let loads: Vec<LoadsMsg> = decode(&out, "/fluid/loads");
    assert_eq!(loads.len(), 500);
    assert_eq!(loads.last().unwrap().f_p.len(), 241);
    // the water pushes back: the loads vary along the membrane once it moves
    let last = &loads.last().unwrap().f_p;
    let spread = last.iter().cloned().fold(f64::MIN, f64::max) - last.iter().cloned().fold(f64::MAX, f64::min);
    assert!(spread > 1e-3, "loads {last:?}");
    assert!(messages(&out).iter().any(|(t, _, _)| t == "/fluid/particles"));
}

/// The coupled run's energy balance: the energy-conserving membrane loses nothing (its
/// balance closes to rounding, the work its solver reports being its scheme's own), the
/// first-order one loses what its scheme dissipates, and what the fluid and the coupling lose
/// is the rest; the per-step balances add up to the summary's, and to the change of what both
/// sides hold. Two periods of `membrane-wave`, implicit coupling.
#[test]
fn the_energy_balance_closes_on_the_membrane_and_leaves_the_fluid_s_loss() {
    for solver in ["dmf-newmark", "dmf-exact"] {
        let out = out_file(&format!("energy-{solver}"));
        let sets = [&format!("membrane.solver={solver}")[..], "coupling.scheme=implicit", "time.t_end=1.4"];
        let mut args = run_args("membrane-wave", &out, &sets);
        args.retain(|a| *a != "--quiet");
        let run = cosim().args(args).output().unwrap();
        let text = String::from_utf8_lossy(&run.stdout);
        assert!(run.status.success() && text.contains("Energy from step 1"), "{text}");
        let steps: Vec<CouplingMsg> = decode(&out, "/coupling");
        let sum = |f: fn(&CouplingMsg) -> f64| steps[1..].iter().map(f).sum::<f64>();
        let (input, membrane, fluid) = (sum(|c| c.work_external), sum(|c| c.dissipated_membrane), sum(|c| c.dissipated_fluid));
        let held = |c: &CouplingMsg| c.membrane_energy + c.fluid_kinetic_energy + c.fluid_potential_energy;
        let (first, last) = (&steps[0], steps.last().unwrap());
        assert!(input > 1e-4, "{solver}: the force's work {input}");
        assert!((held(last) - held(first) - (input - membrane - fluid)).abs() < 1e-9 * input, "{solver}");
        let summary: Vec<RunSummaryMsg> = decode(&out, "/run/summary");
        let s = &summary[0];
        assert_eq!((s.work_external, s.dissipated_membrane, s.dissipated_fluid), (input, membrane, fluid));
        assert!(steps.iter().all(|c| c.fluid_potential_energy == 0.0), "no gravity in membrane-wave");
        match solver {
            "dmf-newmark" => assert!(membrane.abs() < 1e-9 * input, "{solver}: the membrane lost {membrane} of {input}"),
            _ => assert!(membrane > 0.2 * input && steps.iter().all(|c| c.dissipated_membrane > -1e-12 * input), "{solver}: {membrane} of {input}"),
        }
    }
}

/// `membrane-wave` with `overrides`, three periods of the coupled mode (T = 0.688): the
/// mode's measured angular frequency.
fn membrane_wave_omega(name: &str, overrides: &[&str]) -> f64 {
    let out = out_file(name);
    let mut args = vec!["run", "membrane-wave", "--quiet", "--set", "time.t_end=2.1"];
    for o in overrides {
        args.extend(["--set", o]);
    }
    args.extend(["--out", out.to_str().unwrap()]);
    run_ok(&args);
    mode_frequency(&out).0
}

/// Linear theory of membrane-wave's mode (k = 2 pi, H = 0.25, sigma = 0.3, gamma = rho = 1)
/// under gravity g: omega^2 = (gamma k^2 + rho g) / (sigma + rho / (k tanh kH)).
fn linear_theory_omega(g: f64) -> f64 {
    let k = 2.0 * std::f64::consts::PI;
    let added = 1.0 / (k * (k * 0.25).tanh());
    ((k * k + g) / (0.3 + added)).sqrt()
}

#[test]
fn added_mass_lowers_the_membrane_frequency_as_linear_theory_says() {
    let omega = membrane_wave_omega("membrane-wave", &[]);
    let theory = linear_theory_omega(0.0);
    let vacuum = (4.0 * std::f64::consts::PI.powi(2) / 0.3).sqrt();
    // 3 %: twice the scatter seen across resolutions and dt; a missing added mass is +26 %,
    // a doubled one -14 %.
    assert!(
        ((omega - theory) / theory).abs() < 0.03,
        "omega {omega} vs linear theory {theory} (in vacuo {vacuum})"
    );
}

/// Under gravity the sealed layer cannot fall: validation estimates its speed from the
/// membrane's motion (not free fall, 2.2 m/s, which would refuse the scene's dt), the run goes
/// at the scene's own dt, and the hydrostatic pressure stiffens the mode by rho g.
#[test]
fn membrane_wave_under_gravity_runs_at_its_own_dt_stiffened_by_rho_g() {
    let gravity = "fluid.gravity=[0, -9.81]";
    let shown = run_ok(&["validate", "membrane-wave", "--set", gravity]);
    assert!(shown.contains("ok (1380 steps of 0.005"), "{shown}");
    let omega = membrane_wave_omega("membrane-wave-gravity", &[gravity]);
    // 10.20 (9.13 without gravity; a wrong sign of rho g gives 7.9)
    let theory = linear_theory_omega(9.81);
    assert!(
        ((omega - theory) / theory).abs() < 0.03,
        "omega {omega} vs linear theory {theory}"
    );
}

/// membrane-wave's mode 1 (k = 2 pi, sigma = 0.3, gamma = rho = 1) on a layer of depth `h`
/// under gravity `g`, by linear theory.
fn layer_omega(g: f64, h: f64) -> f64 {
    let k = 2.0 * std::f64::consts::PI;
    ((k * k + g) / (0.3 + 1.0 / (k * (k * h).tanh()))).sqrt()
}

/// The outside potential-flow fluid (examples/python/fluid_potential.py, on the Python SDK)
/// runs membrane-wave without a particle, and its mode keeps linear theory's period on other
/// depths and under gravity too: the model is exactly linear theory but for the coupling's
/// lag of a step in the added mass.
#[test]
fn a_potential_flow_fluid_from_outside_keeps_linear_theory_s_period() {
    let script = repo_root().join("examples/python/fluid_potential.py");
    let command = format!("fluid.command=[\"{}\", \"{}\"]", python_exe().display(), script.display());
    for (name, g, depth) in [("potential", 0.0, 0.25), ("potential-deep-g", 9.81, 0.5), ("potential-shallow", 0.0, 0.1)] {
        let (eta0, gravity) = (format!("membrane.eta0=\"{depth}\""), format!("fluid.gravity=[0, {}]", -g));
        let omega = membrane_wave_omega(name, &[&command, "fluid.solver=\"potential-flow\"", &eta0, &gravity]);
        let theory = layer_omega(g, depth);
        eprintln!("{name}: omega {omega:.5}, linear theory {theory:.5} ({:+.3} %)", 100.0 * (omega / theory - 1.0));
        // A missing added mass is +26 % at H = 0.25, a wrong sign of rho g -22 % at H = 0.5.
        assert!(
            ((omega - theory) / theory).abs() < 0.005,
            "{name}: omega {omega} vs linear theory {theory}"
        );
    }
    // A model that does not fit the scene says why, and the run names the node.
    let out = out_file("potential-fixed-ends");
    let stderr = run_fails(&["run", "glass", "--quiet", "--set", &command, "--set", "fluid.solver=\"potential-flow\"", "--out", out.to_str().unwrap()]);
    assert!(stderr.contains("the fluid node") && stderr.contains("the layer is periodic"), "{stderr}");
}

/// The energy-conserving membrane (`dmf-newmark`) on the exact linear fluid
/// (examples/python/fluid_potential.py): implicit coupling keeps the mode's amplitude, and
/// explicit coupling loses what its lag of one step in the added-mass force costs,
/// exp(-pi m_a / (sigma + m_a) omega dt) a period, at every dt.
#[test]
fn explicit_coupling_loses_the_lag_s_share_a_period_and_implicit_keeps_the_amplitude() {
    let script = repo_root().join("examples/python/fluid_potential.py");
    let command = format!("fluid.command=[\"{}\", \"{}\"]", python_exe().display(), script.display());
    let k = 2.0 * std::f64::consts::PI;
    let added = 1.0 / (k * (k * 0.25).tanh());
    let omega = linear_theory_omega(0.0);
    for (scheme, dt) in [("explicit", 0.0025), ("explicit", 0.01), ("implicit", 0.005)] {
        let out = out_file(&format!("lag-{scheme}-{dt}"));
        let (scheme_key, dt_key) = (format!("coupling.scheme={scheme}"), format!("time.dt={dt}"));
        let sets = [&command[..], "fluid.solver=\"potential-flow\"", "membrane.solver=dmf-newmark", &scheme_key, &dt_key];
        run_ok(&run_args("membrane-wave", &out, &sets));
        let kept = kept_per_period(&out);
        let lag = if scheme == "explicit" { dt } else { 0.0 };
        let law = (-std::f64::consts::PI * added / (0.3 + added) * omega * lag).exp();
        eprintln!("{scheme} dt {dt}: kept {kept:.5} a period, the lag law {law:.5}");
        // 0.974 and 0.900 for explicit: a lag of half a step or two steps is 1.3-10 % off
        assert!((kept - law).abs() < 2e-3, "{scheme} at dt {dt}: kept {kept} a period, the lag law {law}");
    }
}

/// The same on the MPS fluid at the scene's resolution: implicit coupling, which has no lag,
/// keeps the inviscid mode's amplitude within 3 % a period (explicit coupling: 0.89).
#[test]
fn the_mps_layer_keeps_an_inviscid_mode_s_amplitude_under_implicit_coupling() {
    let out = out_file("mps-energy-implicit");
    run_ok(&run_args("membrane-wave", &out, &["membrane.solver=dmf-newmark", "coupling.scheme=implicit", "time.t_end=3.0"]));
    let (periods, kept) = (whole_periods(&out), kept_per_period(&out));
    eprintln!("{periods} whole periods: kept {kept:.4} a period");
    assert!(periods >= 3, "three whole periods: {periods}");
    assert!((kept - 1.0).abs() < 0.03, "kept {kept} a period over {periods} periods");
}

#[test]
fn explicit_coupling_of_a_light_membrane_is_stopped_as_unstable() {
    let out = out_file("light-explicit");
    let started = Instant::now();
    let err = run_fails(&["run", "membrane-wave-light", "--quiet", "--out", out.to_str().unwrap()]);
    assert!(
        err.contains("unstable") && err.contains("coupling.scheme = \"implicit\""),
        "{err}"
    );
    assert!(!err.contains("NaN") && !err.contains("not finite"), "{err}");
    assert!(started.elapsed() < Duration::from_secs(60));
    // the log up to the stop decodes
    let coupling: Vec<CouplingMsg> = decode(&out, "/coupling");
    assert!(
        coupling.len() >= 2 && coupling.len() < 200,
        "stopped after {} steps",
        coupling.len()
    );
}

#[test]
fn implicit_coupling_of_a_light_membrane_is_stable_for_ten_periods() {
    let out = out_file("light-implicit");
    // the hard case at half the resolution (the instability does not depend on it)
    run_ok(&[
        "run",
        "membrane-wave-light",
        "--quiet",
        "--set",
        "coupling.scheme=implicit",
        "--set",
        "fluid.spacing=0.025",
        "--set",
        "membrane.elements=40",
        "--out",
        out.to_str().unwrap(),
    ]);
    let coupling: Vec<CouplingMsg> = decode(&out, "/coupling");
    assert_eq!(coupling.len(), 860);
    // a step that reaches coupling.max_iterations restarts the quasi-Newton model and goes on
    let unconverged = coupling.iter().filter(|c| !c.converged).count();
    assert!(unconverged <= 9, "{unconverged} of 860 steps unconverged");
    // after the force pulse (over by t = 0.3, step 60) the energy can only decay
    let e0 = coupling[60].energy;
    let most = coupling[60..].iter().map(|c| c.energy).fold(0.0, f64::max);
    assert!(
        e0 > 0.0 && most <= 1.05 * e0,
        "the energy must not grow: {most} after {e0}"
    );
    let (omega, amp) = mode_frequency(&out);
    let k = 2.0 * std::f64::consts::PI;
    let theory = (k * k / (0.005 + 1.0 / (k * (k * 0.25).tanh()))).sqrt();
    assert!(((omega - theory) / theory).abs() < 0.05, "omega {omega} vs {theory}");
    let t = 4.3;
    assert!(omega * t / (2.0 * std::f64::consts::PI) > 9.5, "ten periods");
    assert!(amp.iter().all(|a| a.abs() < 0.02), "bounded amplitude");
}

#[test]
fn a_killed_fluid_node_stops_a_coupled_run_within_two_seconds() {
    let out = out_file("coupled-killed");
    let (mut run, nodes) = spawn_glass(&out, "1000");
    std::thread::sleep(Duration::from_millis(1500));
    // the fluid node is the second one started
    let fluid = *nodes.iter().max().unwrap();
    let (status, took, err) = kill_and_wait(fluid, &mut run, Duration::from_secs(10));
    assert_eq!(status.code(), Some(1), "{err}");
    assert!(took < Duration::from_secs(2), "took {took:?}");
    assert!(err.contains("fluid") && err.contains(&fluid.to_string()), "{err}");
    let states: Vec<MembraneStateMsg> = decode(&out, "/membrane/state");
    assert!(states.len() > 2);
    for w in states.windows(2) {
        assert_eq!(w[1].step, w[0].step + 1, "steps logged in order up to the failure");
    }
}

/// `cosim run glass` to t = 0.2 (100 steps) with `sets`, logged to `name`.mcap.
fn glass_log(name: &str, sets: &[&str]) -> std::path::PathBuf {
    let out = out_file(name);
    let mut args = vec!["run", "glass", "--quiet", "--set", "time.t_end=0.2", "--out", out.to_str().unwrap()];
    for s in sets {
        args.extend(["--set", s]);
    }
    run_ok(&args);
    out
}

/// `cosim replay` of `log`: its exit code, stdout and stderr.
fn replay_cli(log: &Path, args: &[&str]) -> (Option<i32>, String, String) {
    let out = cosim().arg("replay").arg(log).args(args).output().expect("cosim starts");
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    (out.status.code(), text(&out.stdout), text(&out.stderr))
}

/// The library's replay of `log`'s `role`, in-process, with `overrides`.
fn replay_lib(log: &Path, role: cosim::Role, overrides: &[&str]) -> cosim::Replay {
    let options = cosim::ReplayOptions {
        overrides: overrides.iter().map(|o| o.to_string()).collect(),
        quiet: true,
        backend: cosim::Backend::InProcess,
        ..cosim::ReplayOptions::new(role)
    };
    cosim::replay(log, &options).expect("the replay runs")
}

#[test]
fn the_membrane_replayed_against_the_logged_loads_reproduces_its_logged_states() {
    for scheme in ["explicit", "implicit"] {
        let out = glass_log(&format!("replay-{scheme}"), &[&format!("coupling.scheme={scheme}")]);
        let loads: Vec<LoadsMsg> = decode(&out, "/fluid/loads");
        assert_eq!(loads.len(), 100);
        // as processes, from the command line
        let (code, table, err) = replay_cli(&out, &["--role", "membrane", "--quiet"]);
        assert_eq!(code, Some(0), "{err}");
        assert!(table.contains("100 steps") && table.contains("identical to the log, bit for bit"), "{table}");
        // in-process, from the library: every logged eta, eta_t, volume and lambda, bit for bit
        let r = replay_lib(&out, cosim::Role::Membrane, &[]);
        assert_eq!(r.steps, 100);
        assert!(r.identical(), "{scheme}: {r}");
        let names: Vec<&str> = r.deviations.iter().map(|d| d.quantity).collect();
        assert_eq!(names, ["eta", "eta_t", "volume", "lambda"]);
        assert!(r.deviations.iter().all(|d| d.max == 0.0 && d.first_step.is_none()), "{r}");
    }
}

/// The fluid given the logged membrane boundary returns the logged loads, bit for bit, with
/// explicit and with implicit coupling (the log holds the last pass of each step).
#[test]
fn the_fluid_replayed_against_the_logged_boundary_returns_its_logged_loads() {
    for scheme in ["explicit", "implicit"] {
        let out = glass_log(&format!("replay-fluid-{scheme}"), &[&format!("coupling.scheme={scheme}")]);
        let returned: Vec<LoadsMsg> = decode(&out, "/fluid/returned");
        assert_eq!(returned.len(), 101, "the start and every step");
        let (code, table, err) = replay_cli(&out, &["--role", "fluid", "--quiet"]);
        assert_eq!(code, Some(0), "{err}");
        assert!(table.contains("identical to the log, bit for bit"), "{table}");
        let r = replay_lib(&out, cosim::Role::Fluid, &[]);
        assert_eq!((r.steps, r.solver.as_str()), (100, "mps-hs-hl"));
        assert!(r.identical(), "{scheme}: {r}");
        assert_eq!(r.deviations.len(), 2, "f_p and f_v");
    }
}

/// Another membrane solver against the same loads: a measurement, exit 0, with the deviation
/// per quantity and the first step that differs; its own log replays to itself.
#[test]
fn another_membrane_solver_replayed_against_the_logged_loads_deviates_measurably() {
    let out = glass_log("replay-newmark", &[]);
    let newmark = out_file("replay-newmark-replayed");
    let set = "membrane.solver=dmf-newmark";
    let (code, table, err) = replay_cli(
        &out,
        &["--role", "membrane", "--set", set, "--quiet", "--out", newmark.to_str().unwrap()],
    );
    assert_eq!(code, Some(0), "{err}");
    assert!(table.contains("dmf-newmark; the log's: dmf-exact") && table.contains("differs from the log from step 1"), "{table}");
    let r = replay_lib(&out, cosim::Role::Membrane, &[set]);
    assert_eq!(r.first_difference(), Some(1), "{r}");
    for d in r.deviations.iter().filter(|d| d.quantity != "volume") {
        assert!(d.max > 0.0 && d.max.is_finite() && d.rms > 0.0 && d.rms <= d.max, "{r}");
        assert!(d.first_step.is_some(), "{r}");
    }
    // eta moves by a small fraction of the membrane's travel: both solvers are second order
    let eta = &r.deviations[0];
    assert!(eta.max < 1e-3, "{r}");
    // the replay's log holds its inputs and states: replayed by the same solver, identical
    let states: Vec<MembraneStateMsg> = decode(&newmark, "/membrane/state");
    assert_eq!(states.len(), 101);
    assert!(replay_lib(&newmark, cosim::Role::Membrane, &[set]).identical());
}

/// A log with nothing coupled in it: a clear message naming the log and what it lacks, exit 2.
#[test]
fn replaying_a_log_without_coupled_data_is_refused_as_bad_input() {
    let out = out_file("replay-string");
    run_ok(&["run", "string", "--quiet", "--set", "time.t_end=0.05", "--out", out.to_str().unwrap()]);
    let (code, _, err) = replay_cli(&out, &["--role", "membrane"]);
    assert_eq!(code, Some(2), "{err}");
    let o = out.display().to_string();
    assert!(err.contains(&o) && err.contains("/fluid/loads") && err.contains("membrane alone"), "{err}");
    let (code, _, err) = replay_cli(&out, &["--role", "fluid"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains(&o) && err.contains("no fluid"), "{err}");
    let (code, _, err) = replay_cli(Path::new("/nonexistent/run.mcap"), &["--role", "membrane"]);
    assert_eq!(code, Some(2), "{err}");
    assert!(err.contains("/nonexistent/run.mcap"), "{err}");
}

/// `--out` naming the log being read (by another path too) is refused before anything is
/// written: the log is left as it was.
#[test]
fn replay_and_render_refuse_to_write_over_the_log_they_read() {
    let log = glass_log("overwrite", &[]);
    let before = std::fs::read(&log).unwrap();
    let other = log.parent().unwrap().join(".").join(log.file_name().unwrap());
    for out in [&log, &other] {
        let (code, _, err) = replay_cli(&log, &["--role", "membrane", "--quiet", "--out", out.to_str().unwrap()]);
        assert_eq!(code, Some(2), "{err}");
        assert!(err.contains("the log being read") && err.contains("another path"), "{err}");
        let render = cosim().args(["render"]).arg(&log).arg("--out").arg(out).output().unwrap();
        let err = String::from_utf8_lossy(&render.stderr);
        assert_eq!(render.status.code(), Some(2), "{err}");
        assert!(err.contains("the log being read"), "{err}");
        assert_eq!(std::fs::read(&log).unwrap(), before, "the log is untouched");
    }
}

/// Each value's bits: equal bits, not just equal values (0.0 and -0.0 differ here).
fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// The built-in solvers stepped in the test's own process (no process, no shared memory) log
/// the bits the process set logs: the coupled glass, and a drop on the hydrostatic liquid.
#[test]
fn in_process_and_as_processes_a_run_logs_the_same_bits() {
    for (name, set) in [("glass", "time.t_end=0.2"), ("droplet-rest", "time.t_end=0.4")] {
        let scene = cosim::load_scene(name, &[set]).expect("the scene loads");
        let inside = out_file(&format!("{name}-in-process"));
        let outside = out_file(&format!("{name}-processes"));
        let summary = cosim::run(&scene, &cosim::RunOptions::new(&inside).quiet().in_process()).expect("in-process");
        assert_eq!(summary.steps, scene.steps());
        let mut processes = cosim::RunOptions::new(&outside).quiet();
        processes.node_program = Some(env!("CARGO_BIN_EXE_cosim").into());
        cosim::run(&scene, &processes).expect("as processes");
        let a: Vec<MembraneStateMsg> = decode(&inside, "/membrane/state");
        let b: Vec<MembraneStateMsg> = decode(&outside, "/membrane/state");
        assert!(a.len() > 2, "{name}: {} states", a.len());
        assert_eq!(a.len(), b.len(), "{name}");
        for (a, b) in a.iter().zip(&b) {
            assert_eq!(a.step, b.step);
            assert_eq!(bits(&a.eta), bits(&b.eta), "{name}: eta at step {}", a.step);
            assert_eq!(bits(&a.eta_t), bits(&b.eta_t), "{name}: eta_t at step {}", a.step);
            assert_eq!(a.volume.to_bits(), b.volume.to_bits(), "{name}: volume at step {}", a.step);
            assert_eq!(a.lambda.to_bits(), b.lambda.to_bits(), "{name}: lambda at step {}", a.step);
        }
        let (la, lb): (Vec<LoadsMsg>, Vec<LoadsMsg>) = (decode(&inside, "/fluid/loads"), decode(&outside, "/fluid/loads"));
        assert!(!la.is_empty(), "{name}: no loads logged");
        assert_eq!(la, lb, "{name}: the loads");
    }
}

#[test]
fn two_coupled_runs_at_once_do_not_interfere() {
    let outs = [out_file("coupled-a"), out_file("coupled-b")];
    let runs: Vec<std::process::Child> = outs
        .iter()
        .map(|o| {
            cosim()
                .args([
                    "run",
                    "glass",
                    "--quiet",
                    "--set",
                    "time.t_end=0.1",
                    "--out",
                    o.to_str().unwrap(),
                ])
                .stderr(Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for r in runs {
        let o = r.wait_with_output().unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    let [a, b] = outs.map(|o| decode::<LoadsMsg>(&o, "/fluid/loads"));
    assert_eq!(a.len(), 50);
    assert_eq!(a, b, "the same scene gives the same loads, run beside another");
}
