//! An outside membrane node that breaks the protocol or hangs (tests/python/faulty_membrane.py,
//! on the Python SDK) fails the run with a message naming the membrane node and what it did,
//! and leaves nothing behind: no node process, no shared memory, no temporary entry. Its
//! own test binary with one test, so that no other run adds files while it looks.

use std::process::Command;

mod common;
use common::*;

/// Whether a process runs tests/python/faulty_membrane.py.
fn faulty_node_running() -> bool {
    Command::new("pgrep")
        .args(["-f", "faulty_membrane.py"])
        .output()
        .is_ok_and(|o| !o.stdout.is_empty())
}

#[test]
fn a_misbehaving_outside_node_is_named_with_its_fault_and_leaves_nothing_behind() {
    let script = repo_root().join("tests/python/faulty_membrane.py");
    let out = out_file("faulty");
    let (shm, temp) = (iceoryx_files(), cosim_temp_entries());
    for (mode, timeout, says) in [
        ("wrong-size", "30", "the membrane node's state has the wrong length"),
        ("wrong-step", "30", "the membrane node sent State (step 3) where the state of step 2 was due"),
        ("no-hello", "2", "showed no sign of life for 2.0 s while it owed its connection"),
        ("raises", "30", "the membrane node failed at step 2: RuntimeError: the membrane tore at x = 0.5"),
        ("hangs", "1", "showed no sign of life for 1."),
        ("old-protocol", "30", "the membrane node speaks protocol 2 but cosim speaks 4"),
    ] {
        let command = format!(
            "membrane.command=[\"{}\", \"{}\", \"{mode}\"]",
            python_exe().display(),
            script.display()
        );
        let timeout = format!("run.timeout={timeout}");
        let stderr = run_fails(&run_args("string", &out, &["time.t_end=0.1", &command, &timeout]));
        assert!(stderr.contains(says), "{mode}: {stderr}");
        assert!(!faulty_node_running(), "{mode}: the node outlived the run");
        assert_nothing_left(mode, &shm, &temp);
    }
    // A node that computes for three times `run.timeout` is slow, not hung: the run goes on.
    let command = format!(
        "membrane.command=[\"{}\", \"{}\", \"busy\"]",
        python_exe().display(),
        script.display()
    );
    run_ok(&run_args("string", &out, &["time.t_end=0.1", &command, "run.timeout=1"]));
    assert_nothing_left("busy", &shm, &temp);
}
