//! Runs leave nothing behind outside the log they were asked for: no shared memory (iceoryx2
//! segments, service and node records) and no `cosim-*` entry in the temporary directory,
//! whether the run ends cleanly, fails, loses a killed node, or is a benchmark. Its own test
//! binary with one test: cargo runs test binaries one after another, so no other run adds
//! files while this one looks. (The tests themselves write only under target/.)

use std::collections::BTreeSet;
use std::path::Path;

mod common;
use common::*;

/// Every iceoryx2 file (shared-memory segments, service and node records) that exists now.
fn iceoryx_files() -> BTreeSet<String> {
    fn walk(dir: &Path, out: &mut BTreeSet<String>) {
        let Ok(entries) = std::fs::read_dir(dir) else { return };
        for e in entries.flatten() {
            let p = e.path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.file_name().is_some_and(|n| n.to_string_lossy().starts_with("iox2_")) {
                out.insert(p.display().to_string());
            }
        }
    }
    let mut out = BTreeSet::new();
    walk(Path::new("/dev/shm"), &mut out);
    walk(Path::new("/tmp/iceoryx2"), &mut out);
    out
}

fn assert_nothing_left(what: &str, shm: &BTreeSet<String>, temp: &BTreeSet<String>) {
    let shm_left: Vec<String> = iceoryx_files().difference(shm).cloned().collect();
    assert!(shm_left.is_empty(), "{what}: shared memory left behind: {shm_left:?}");
    let temp_left: Vec<String> = cosim_temp_entries().difference(temp).cloned().collect();
    assert!(temp_left.is_empty(), "{what}: left in {}: {temp_left:?}", std::env::temp_dir().display());
}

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

    run_ok(&["bench", "coupling", "--t-end", "0.02"]);
    assert_nothing_left("the coupling benchmark", &shm, &temp);
    run_ok(&["bench", "pump", "--amplitudes", "1", "--t-end", "0.05"]);
    assert_nothing_left("the pump benchmark", &shm, &temp);
}
