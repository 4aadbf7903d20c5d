//! The faults a run meets in use, each tried at random moments: a node killed (SIGKILL), a
//! node stopped (SIGSTOP) past `run.timeout`, cosim itself killed. The seed is printed;
//! `COSIM_FAULT_SEED=N` draws the same moments again. Each trial asserts the exit code, that
//! the message names what failed, that the log reads with the standard Python reader (seeking
//! and streaming), and that nothing is left in shared memory or the temporary folder. One
//! test, so that no other run of this binary adds files while it looks.

use std::path::Path;
use std::process::{Child, Stdio};
use std::time::Duration;

mod common;
use common::*;

/// A coupled run long enough to be hit anywhere: the glass for 4 s (2000 steps).
fn glass(out: &Path, sets: &[&str]) -> Child {
    let mut args = run_args("glass", out, &["time.t_end=4"]);
    for s in sets {
        args.extend(["--set", s]);
    }
    cosim().args(args).stderr(Stdio::piped()).spawn().expect("cosim starts")
}

/// The pid of `run`'s node for `role`, once it has started.
fn node_of(run: &Child, role: &str) -> u32 {
    let wanted = format!("--role\0{role}\0");
    for _ in 0..1000 {
        for pid in children_of(run.id()) {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            if String::from_utf8_lossy(&cmdline).contains(&wanted) {
                return pid;
            }
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("the {role} node of cosim (pid {}) never started", run.id());
}

/// The log reads with Python's seeking and streaming readers alike, CRCs checked, and holds
/// messages unless `may_be_empty` (a fault before the first step leaves a valid empty log).
fn assert_log_reads(what: &str, out: &Path, may_be_empty: bool) {
    let script = repo_root().join("tests/python/read_log.py");
    let read = python().arg(script).arg(out).output().expect("python starts");
    let said = String::from_utf8_lossy(&read.stdout);
    assert!(read.status.success(), "{what}: {}", String::from_utf8_lossy(&read.stderr));
    let counts: Vec<u64> = said
        .split(|c: char| !c.is_ascii_digit())
        .filter_map(|n| n.parse().ok())
        .collect();
    assert!(counts.len() == 2 && counts[0] == counts[1], "{what}: {said}");
    assert!(may_be_empty || counts[0] > 0, "{what}: no messages: {said}");
}

/// `run`'s exit status and stderr, waiting at most `limit` (a hang is a failure).
fn ended(run: &mut Child, limit: Duration, what: &str) -> (Option<i32>, String) {
    let start = std::time::Instant::now();
    let status = loop {
        if let Some(s) = run.try_wait().unwrap() {
            break s;
        }
        assert!(start.elapsed() < limit, "{what}: cosim did not end within {limit:?}");
        std::thread::sleep(Duration::from_millis(10));
    };
    let mut err = String::new();
    std::io::Read::read_to_string(run.stderr.as_mut().unwrap(), &mut err).unwrap();
    assert!(!err.contains("panicked"), "{what}: {err}");
    (status.code(), err)
}

fn signal(sig: &str, pid: u32) {
    let ok = std::process::Command::new("kill").args([sig, &pid.to_string()]).status().unwrap().success();
    assert!(ok, "kill {sig} {pid}");
}

/// A membrane node on the Python SDK (the dmf-exact example), to fault an outside solver too.
fn python_membrane() -> String {
    let script = repo_root().join("examples/python/membrane_dmf.py");
    format!("membrane.command=[\"{}\", \"{}\"]", python_exe().display(), script.display())
}

struct Trial<'a> {
    what: String,
    role: &'a str,
    sets: Vec<String>,
    /// The node may not have reached its first step at the fault: a Python node's interpreter
    /// and imports take 0.5-0.8 s to start, longer than the shortest moment.
    may_be_empty: bool,
}

/// SIGKILL `role`'s node after `delay`: cosim names it, exits 1, the log is whole.
fn killed_node(t: &Trial, delay: Duration) {
    let out = out_file(&t.what.replace(' ', "-"));
    let sets: Vec<&str> = t.sets.iter().map(String::as_str).collect();
    let mut run = glass(&out, &sets);
    let node = node_of(&run, t.role);
    std::thread::sleep(delay);
    signal("-KILL", node);
    let (code, err) = ended(&mut run, Duration::from_secs(20), &t.what);
    assert_eq!(code, Some(1), "{}: {err}", t.what);
    let named = format!("the {} node (pid {node}", t.role);
    assert!(err.contains(&named) && err.contains("killed by signal 9"), "{}: {err}", t.what);
    assert_log_reads(&t.what, &out, t.may_be_empty);
}

/// SIGSTOP `role`'s node after `delay`, `run.timeout` = 2: cosim names it as stopped, kills it,
/// exits 1, the log is whole.
fn stopped_node(t: &Trial, delay: Duration) {
    let out = out_file(&t.what.replace(' ', "-"));
    let mut sets: Vec<&str> = t.sets.iter().map(String::as_str).collect();
    sets.push("run.timeout=2");
    let mut run = glass(&out, &sets);
    let node = node_of(&run, t.role);
    std::thread::sleep(delay);
    signal("-STOP", node);
    let (code, err) = ended(&mut run, Duration::from_secs(30), &t.what);
    assert_eq!(code, Some(1), "{}: {err}", t.what);
    let named = format!("the {} node (pid {node}) showed no sign of life for 2.", t.role);
    assert!(err.contains(&named) && err.contains("it is stopped"), "{}: {err}", t.what);
    assert!(!alive(node), "{}: the stopped node outlived the run", t.what);
    assert_log_reads(&t.what, &out, t.may_be_empty);
}

/// SIGKILL cosim itself after `delay`: its nodes end at once, and the next run removes what
/// the killed one could not (its folder and shared memory).
fn killed_orchestrator(what: &str, delay: Duration) {
    let out = out_file(&what.replace(' ', "-"));
    let mut run = glass(&out, &[]);
    let nodes = [node_of(&run, "membrane"), node_of(&run, "fluid")];
    std::thread::sleep(delay);
    signal("-KILL", run.id());
    let _ = ended(&mut run, Duration::from_secs(5), what);
    for n in nodes {
        assert_exits(n, Duration::from_secs(5), what);
    }
    run_ok(&run_args("string", &out_file("after-killed-cosim"), &["time.t_end=0.01"]));
}

#[test]
fn faults_at_random_moments_are_named_and_leave_a_readable_log_and_nothing_behind() {
    let seed = std::env::var("COSIM_FAULT_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or_else(|| fastrand::u64(..));
    eprintln!("fault trials: COSIM_FAULT_SEED={seed}");
    let mut rng = fastrand::Rng::with_seed(seed);
    let python = python_membrane();
    let (shm, temp) = (iceoryx_files(), cosim_temp_entries());
    let trial = |what: &str, role, sets: &[&str]| Trial {
        what: what.to_string(),
        role,
        sets: sets.iter().map(|s| s.to_string()).collect(),
        may_be_empty: sets.contains(&python.as_str()),
    };
    let mut moment = || Duration::from_millis(rng.u64(200..2500));
    for i in 0..3 {
        for role in ["membrane", "fluid"] {
            let t = trial(&format!("killed {role} {i}"), role, &[]);
            killed_node(&t, moment());
            assert_nothing_left(&t.what, &shm, &temp);
        }
    }
    for i in 0..2 {
        let t = trial(&format!("killed python membrane {i}"), "membrane", &[python.as_str()]);
        killed_node(&t, moment());
        assert_nothing_left(&t.what, &shm, &temp);
    }
    for t in [
        trial("stopped membrane", "membrane", &[]),
        trial("stopped fluid", "fluid", &[]),
        trial("stopped python membrane", "membrane", &[python.as_str()]),
    ] {
        stopped_node(&t, moment());
        assert_nothing_left(&t.what, &shm, &temp);
    }
    for i in 0..2 {
        let what = format!("killed cosim {i}");
        killed_orchestrator(&what, moment());
        assert_nothing_left(&what, &shm, &temp);
    }
}
