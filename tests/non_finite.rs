//! Values that make non-finite numbers: refused at load with the key where they can be known
//! bad up front, otherwise the run stops at the step that made one, naming the role, the step
//! and the quantity, and the log up to there reads with the standard readers (seeking and
//! streaming) and holds no NaN or infinity in any message. A run never exits 0 with one.

use std::path::Path;
use std::sync::Mutex;

mod common;
use common::*;

/// What tests/python/non_finite.py finds in a log: messages read seeking and streaming, and
/// the first non-finite value (topic, step, field), if any.
fn scan_log(path: &Path) -> serde_json::Value {
    let script = repo_root().join("tests/python/non_finite.py");
    let out = python().arg(&script).arg(path).output().expect("python starts");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{}: the standard readers fail: {stderr}", path.display());
    serde_json::from_slice(&out.stdout).expect("the script prints JSON")
}

/// The log reads both ways, with the same messages, none of them holding a non-finite value;
/// returns how many messages it holds.
fn assert_log_finite(what: &str, path: &Path) -> u64 {
    let scan = scan_log(path);
    assert_eq!(scan["non_finite"], serde_json::Value::Null, "{what}: the log holds a non-finite value: {scan}");
    assert_eq!(scan["seeking"], scan["streaming"], "{what}: seeking and streaming read differ: {scan}");
    scan["streaming"].as_u64().unwrap()
}

/// Run `scene` with `sets` expecting a failed run (exit 1) whose message holds all of `says`;
/// checks the log and that nothing is left behind, and returns the messages it holds.
fn stops(what: &str, scene: &str, sets: &[&str], says: &[&str]) -> u64 {
    // One run at a time: what is left behind is told from what a run beside it has open.
    static ONE_RUN: Mutex<()> = Mutex::new(());
    let _alone = ONE_RUN.lock().unwrap_or_else(|e| e.into_inner());
    let out = out_file(what);
    let (shm, temp) = (iceoryx_files(), cosim_temp_entries());
    let stderr = run_fails(&run_args(scene, &out, sets));
    for s in says {
        assert!(stderr.contains(s), "{what}: the message lacks `{s}`: {stderr}");
    }
    assert!(stderr.contains(&out.display().to_string()), "{what}: the message does not name the log: {stderr}");
    assert_nothing_left(what, &shm, &temp);
    assert_log_finite(what, &out)
}

#[test]
fn a_start_beyond_floating_point_range_stops_before_the_first_step_naming_the_keys() {
    for solver in ["dmf-exact", "dmf-newmark", "dmf-descent"] {
        let sets = ["time.t_end=0.05", "membrane.sigma=1e-300"];
        let solver_set = format!("membrane.solver={solver}");
        stops(
            &format!("sigma-{solver}"),
            "string",
            &[sets[0], sets[1], &solver_set],
            &["membrane", "step 0", "energy is not finite (inf)", "membrane.sigma"],
        );
    }
}

#[test]
fn a_membrane_state_that_overflows_mid_run_stops_at_its_step() {
    let force = "membrane.force=\"1e300*t*sin(pi*x/L)\"";
    for (solver, quantity) in [
        ("dmf-exact", "energy is not finite (inf)"),
        ("dmf-newmark", "energy is not finite (inf)"),
        ("dmf-descent", "residual is not finite at node 1"),
    ] {
        let solver_set = format!("membrane.solver={solver}");
        let logged = stops(
            &format!("force-{solver}"),
            "string",
            &["time.t_end=0.05", "output.every=1", force, &solver_set],
            &["the membrane node failed at step 2", quantity],
        );
        assert!(logged > 0, "{solver}: the steps before the failure are logged");
    }
}

#[test]
fn a_non_finite_value_from_an_outside_node_is_refused_before_it_is_logged() {
    let script = repo_root().join("tests/python/faulty_membrane.py");
    let command = format!(
        "membrane.command=[\"{}\", \"{}\", \"nan\"]",
        python_exe().display(),
        script.display()
    );
    stops(
        "outside-nan",
        "string",
        &["time.t_end=0.1", "output.every=1", &command],
        &["the membrane node (faulty (nan)) sent a non-finite eta_t at node 3 in step 2 (the value is NaN)"],
    );
}

#[test]
fn a_hydrostatic_pressure_beyond_range_is_named() {
    stops(
        "hydrostatic",
        "droplet-rest",
        &["time.t_end=0.04", "fluid.rho=1e308", "fluid.gravity=[0, -1e10]"],
        &["step 0", "hydrostatic pressure f_p is not finite at membrane node", "fluid.rho"],
    );
}

/// A formula that is not finite at a node is refused at load, naming the key and the x.
#[test]
fn a_formula_not_finite_at_a_node_is_refused_by_key_and_x() {
    for (set, says) in [
        ("membrane.eta0=\"1 + sqrt(x - 1)\"", "key `membrane.eta0`: formula `1 + sqrt(x - 1)` evaluates to NaN at x = 0"),
        ("membrane.force=\"exp(1000*x)\"", "key `membrane.force`: formula `exp(1000*x)` evaluates to inf at x = 0.71"),
        ("membrane.eta_t0=\"1/(x - 1)\"", "key `membrane.eta_t0`: formula `1/(x - 1)` evaluates to"),
        ("membrane.force=\"1e300*t*1e300\"", "key `membrane.force`: formula `1e300*t*1e300` evaluates to inf at t = 10"),
    ] {
        let out = cosim().args(["validate", "string", "--set", set]).output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{set}: {stderr}");
        assert!(stderr.contains(says), "{set}: {stderr}");
    }
}
