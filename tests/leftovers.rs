//! Runs leave nothing behind outside the log they were asked for: no shared memory (iceoryx2
//! segments, service and node records) and no `cosim-*` entry in the temporary directory,
//! whether the run ends cleanly, fails, loses a killed node, writes checkpoints and is
//! resumed, or is a benchmark. Its own test binary with one test: cargo runs test binaries
//! one after another, so no other run adds files while this one looks. (The tests themselves
//! write only under target/.)

mod common;
use common::*;

#[test]
fn runs_leave_no_shared_memory_and_no_temporary_files_on_any_ending() {
    let (shm, temp) = (iceoryx_files(), cosim_temp_entries());
    let out = out_file("leftovers");
    let o = out.to_str().unwrap();

    run_ok(&["run", "glass", "--quiet", "--set", "time.t_end=0.02", "--out", o]);
    assert_nothing_left("a clean coupled run", &shm, &temp);

    run_fails(&["run", "membrane-wave-light", "--quiet", "--out", o]);
    assert_nothing_left("a run stopped as unstable", &shm, &temp);

    let (status, _, stderr, _) = kill_first_node(&["run", "glass", "--quiet", "--set", "time.t_end=1000", "--out", o]);
    assert!(!status.success(), "{stderr}");
    assert_nothing_left("a run whose membrane node was killed", &shm, &temp);

    run_ok(&["run", "glass", "--quiet", "--set", "time.t_end=0.02", "--set", "output.checkpoint_every=5", "--out", o]);
    let ckpt = cosim::checkpoint_path(&out, 5);
    let resumed = out_file("leftovers-resumed");
    run_ok(&["resume", ckpt.to_str().unwrap(), "--quiet", "--out", resumed.to_str().unwrap()]);
    assert_nothing_left("a run that wrote checkpoints, and its resumption", &shm, &temp);

    run_ok(&["bench", "coupling", "--t-end", "0.02"]);
    assert_nothing_left("the coupling benchmark", &shm, &temp);
    run_ok(&["bench", "pump", "--amplitudes", "1", "--t-end", "0.05"]);
    assert_nothing_left("the pump benchmark", &shm, &temp);
}
