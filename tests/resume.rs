//! Checkpoints and `cosim resume`: a run of 2N steps that writes a checkpoint after step N,
//! and the run resumed from it for the N steps after, give the same bits on every state topic
//! at every step after the checkpoint; what a checkpoint does not fit is refused by name.

mod common;

use common::{cosim, messages, out_file, run_args, run_ok};
use schemas::topics;
use std::path::{Path, PathBuf};

/// The topics that carry the physics (no wall times): as orchestrator/examples/state_hash.rs.
const STATE: [&str; 7] = [
    topics::MEMBRANE_STATE,
    topics::FLUID_PARTICLES,
    topics::FLUID_LOADS,
    topics::FLUID_RETURNED,
    topics::DROPLET,
    topics::FLUID_FLUX,
    topics::FLUID_MARKED,
];

/// The accumulated part of /run/summary (no wall times).
#[derive(Clone, PartialEq, prost::Message)]
struct Accumulated {
    #[prost(uint64, tag = "1")]
    steps: u64,
    #[prost(double, tag = "2")]
    t_end: f64,
    #[prost(double, tag = "4")]
    max_volume_error: f64,
    #[prost(double, tag = "5")]
    energy_start: f64,
    #[prost(double, tag = "6")]
    energy_end: f64,
}

/// (topic, log time, payload) of the state messages of `log` logged after `after` (ns).
fn states_after(log: &Path, after: u64) -> Vec<(String, u64, Vec<u8>)> {
    messages(log)
        .into_iter()
        .filter(|(topic, t, _)| STATE.contains(&topic.as_str()) && *t > after)
        .collect()
}

/// Run `scene` with `sets` for 2N steps (`t_end`), checkpointing every N (`every`), resume
/// from the step-N checkpoint (with `resume_flags`), and compare every state message after it.
fn resumes_bit_for_bit(name: &str, scene: &str, sets: &[&str], every: u64, t_end: &str, resume_flags: &[&str]) {
    let full = out_file(&format!("{name}-full"));
    let every_set = format!("output.checkpoint_every={every}");
    let t_end_set = format!("time.t_end={t_end}");
    let mut all: Vec<&str> = vec!["output.every=1", &every_set, &t_end_set];
    all.extend_from_slice(sets);
    run_ok(&run_args(scene, &full, &all));
    let ckpt = cosim::checkpoint_path(&full, every);
    assert!(ckpt.exists(), "{name}: no checkpoint {}", ckpt.display());
    assert!(!cosim::checkpoint_path(&full, every + 1).exists());
    let resumed = out_file(&format!("{name}-resumed"));
    let mut args = vec![
        "resume",
        ckpt.to_str().unwrap(),
        "--quiet",
        "--out",
        resumed.to_str().unwrap(),
    ];
    args.extend_from_slice(resume_flags);
    run_ok(&args);
    let resumed_msgs = messages(&resumed);
    let loaded = resumed_msgs
        .iter()
        .find(|(topic, _, _)| {
            topic == topics::MEMBRANE_STATE || topic == topics::FLUID_RETURNED || topic == topics::FLUID_PARTICLES
        })
        .map(|(_, t, _)| *t)
        .expect("the resumed log has the loaded state");
    let (a, b) = (states_after(&full, loaded), states_after(&resumed, loaded));
    assert!(
        a.iter()
            .any(|(t, _, _)| t == topics::MEMBRANE_STATE || t == topics::FLUID_PARTICLES),
        "{name}: no state after the checkpoint"
    );
    assert_eq!(
        a.len(),
        b.len(),
        "{name}: {} state messages after the checkpoint, {} resumed",
        a.len(),
        b.len()
    );
    for (x, y) in a.iter().zip(&b) {
        assert!(x == y, "{name}: {} at t = {} ns differs after resuming", x.0, x.1);
    }
    // the loaded state itself is logged as the run that saved it logged it
    let at = |log: &[(String, u64, Vec<u8>)]| -> Vec<(String, u64, Vec<u8>)> {
        log.iter()
            .filter(|(topic, t, _)| *t == loaded && topic == topics::MEMBRANE_STATE)
            .cloned()
            .collect()
    };
    assert_eq!(
        at(&messages(&full)),
        at(&resumed_msgs),
        "{name}: the loaded step's membrane state"
    );
    let summary = |log: &Path| common::decode::<Accumulated>(log, topics::SUMMARY);
    assert_eq!(summary(&full), summary(&resumed), "{name}: /run/summary");
}

#[test]
fn string_resumes_bit_for_bit_with_each_membrane_solver() {
    for solver in ["dmf-exact", "dmf-descent", "dmf-newmark"] {
        let set = format!("membrane.solver={solver}");
        resumes_bit_for_bit(&format!("string-{solver}"), "string", &[&set], 50, "0.1", &[]);
    }
}

#[test]
fn glass_explicit_resumes_bit_for_bit() {
    resumes_bit_for_bit("glass-explicit", "glass", &[], 10, "0.04", &[]);
}

#[test]
fn glass_implicit_iqn_ils_resumes_bit_for_bit() {
    let sets = [
        "coupling.scheme=implicit",
        "coupling.acceleration=iqn-ils",
        "coupling.reuse=4",
    ];
    resumes_bit_for_bit("glass-iqnils", "glass", &sets, 10, "0.04", &[]);
}

#[test]
fn glass_implicit_aitken_resumes_bit_for_bit_in_process() {
    let sets = ["coupling.scheme=implicit", "coupling.acceleration=aitken"];
    resumes_bit_for_bit("glass-aitken", "glass", &sets, 10, "0.04", &["--in-process"]);
}

#[test]
fn pump_resumes_bit_for_bit_in_the_middle_of_a_period() {
    // a forcing period of 20 steps, the checkpoint 5 steps into the second
    resumes_bit_for_bit("pump", "pump", &["output.period=0.2"], 25, "0.5", &[]);
}

#[test]
fn droplet_slope_mps_resumes_bit_for_bit() {
    resumes_bit_for_bit("droplet-slope-mps", "droplet-slope-mps", &[], 20, "0.2", &[]);
}

#[test]
fn a_finished_run_resumed_with_a_later_end_continues_as_a_longer_run() {
    // the checkpoint after the last step of a 0.05 run, resumed to 0.1, against a 0.1 run
    let short = out_file("extend-short");
    run_ok(&run_args(
        "string",
        &short,
        &["time.t_end=0.05", "output.checkpoint_every=50"],
    ));
    let long = out_file("extend-long");
    run_ok(&run_args("string", &long, &["time.t_end=0.1"]));
    let resumed = out_file("extend-resumed");
    let ckpt = cosim::checkpoint_path(&short, 50);
    let c = ckpt.to_str().unwrap();
    run_ok(&[
        "resume",
        c,
        "--quiet",
        "--out",
        resumed.to_str().unwrap(),
        "--set",
        "time.t_end=0.1",
    ]);
    let after = 50_000_000; // t = 0.05 s in ns
    let (a, b) = (states_after(&long, after), states_after(&resumed, after));
    assert!(
        !a.is_empty() && a == b,
        "{} and {} state messages after step 50",
        a.len(),
        b.len()
    );
}

/// `membrane.command` running `script` (from the repository root) with the tests' Python.
fn python_node(script: &str) -> String {
    let script = common::repo_root().join(script);
    format!(
        "membrane.command=[\"{}\", \"{}\"]",
        common::python_exe().display(),
        script.display()
    )
}

#[test]
fn a_python_membrane_resumes_bit_for_bit() {
    let node = python_node("examples/python/membrane_dmf.py");
    resumes_bit_for_bit("python-string", "string", &[&node], 30, "0.06", &[]);
}

#[test]
fn a_python_solver_without_checkpoints_stops_a_checkpointing_run_with_why() {
    let node = python_node("examples/python/membrane_leapfrog.py");
    let log = out_file("python-no-save");
    let e = common::run_fails(&run_args(
        "string",
        &log,
        &["time.t_end=0.02", "output.checkpoint_every=5", &node],
    ));
    assert!(
        e.contains("membrane node failed at step 5") && e.contains("does not implement save_checkpoint(path)"),
        "{e}"
    );
}

/// A checkpoint of a short `string` run (after step 10 of 20), and its log.
fn string_checkpoint(name: &str) -> (PathBuf, PathBuf) {
    let log = out_file(name);
    run_ok(&run_args(
        "string",
        &log,
        &["time.t_end=0.02", "output.checkpoint_every=10"],
    ));
    (cosim::checkpoint_path(&log, 10), log)
}

/// `cosim resume` with `args` fails as bad input; its stderr.
fn refused(args: &[&str]) -> String {
    let out = cosim().args(args).output().expect("cosim starts");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(2), "cosim {args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

#[test]
fn a_checkpoint_that_does_not_fit_is_refused_by_name() {
    let (ckpt, log) = string_checkpoint("refusals");
    let c = ckpt.to_str().unwrap();
    let e = refused(&["resume", c, "--quiet", "--set", "membrane.sigma=2"]);
    assert!(e.contains("membrane.sigma") && e.contains("may change only"), "{e}");
    let e = refused(&["resume", c, "--quiet", "--set", "time.t_end=0.01"]);
    assert!(e.contains("time.t_end") && e.contains("nothing to resume"), "{e}");
    // damaged: a byte flipped in the middle, and the file cut short
    let bytes = std::fs::read(&ckpt).unwrap();
    let damaged = common::scratch().join("damaged.ckpt");
    let mut flipped = bytes.clone();
    flipped[bytes.len() / 2] ^= 0x10;
    std::fs::write(&damaged, &flipped).unwrap();
    let e = refused(&["resume", damaged.to_str().unwrap(), "--quiet"]);
    assert!(e.contains("damaged.ckpt") && e.contains("damaged"), "{e}");
    std::fs::write(&damaged, &bytes[..bytes.len() - 100]).unwrap();
    let e = refused(&["resume", damaged.to_str().unwrap(), "--quiet"]);
    assert!(e.contains("damaged"), "{e}");
    // not a checkpoint at all, and a missing file
    let e = refused(&["resume", log.to_str().unwrap(), "--quiet"]);
    assert!(e.contains("not a cosim checkpoint"), "{e}");
    let e = refused(&["resume", "no-such.ckpt", "--quiet"]);
    assert!(e.contains("no-such.ckpt"), "{e}");
    // another format version
    let mut other = bytes.clone();
    other[8] = other[8].wrapping_add(1);
    std::fs::write(&damaged, &other).unwrap();
    let e = refused(&["resume", damaged.to_str().unwrap(), "--quiet"]);
    assert!(e.contains("format version"), "{e}");
}

#[test]
fn the_scene_hash_covers_the_physics_and_not_what_a_resume_may_change() {
    use schemas::checkpoint::{decode, encode, scene_hash};
    let scene = cosim::load_scene("string", &["time.t_end=0.5", "output.every=3", "run.timeout=5"]).unwrap();
    let same = cosim::load_scene("string", &[] as &[&str]).unwrap();
    let other = cosim::load_scene("string", &["membrane.sigma=2"]).unwrap();
    assert_eq!(
        scene_hash(&scene),
        scene_hash(&same),
        "t_end, output and run do not change the hash"
    );
    assert_ne!(scene_hash(&scene), scene_hash(&other));
    let blob = encode("membrane", &scene_hash(&other), 3, &0u8).unwrap();
    let e = decode::<u8>(&blob, "membrane", Some(&scene_hash(&scene))).unwrap_err();
    assert!(e.to_string().contains("another scene"), "{e}");
}
