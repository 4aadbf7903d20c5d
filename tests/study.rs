//! `cosim study`: a tiny study run with two jobs (its CSV, its PNG, a rerun reusing every
//! point), the same points planned, run by GNU parallel and collected (the same errors), bad
//! study files refused naming the file and the key, and every built-in study resolved.

use std::path::{Path, PathBuf};
use std::process::Command;

mod common;
use common::*;

/// The string (T = 2) at two resolutions and two solvers, 5.6 s: about 280 steps a point.
const TINY: &str = r#"
title = "tiny: the string's period"
scene = "string"
set = ["time.t_end=5.6", "time.dt=0.02", "output.every=1"]
series = ["membrane.solver"]

[grid]
"membrane.elements" = [20, 40]
"membrane.solver" = ["dmf-exact", "dmf-newmark"]

[[metrics]]
name = "period"
measure = "mode-period"
mode = "sin(2*pi*x/L)"
reference = 2.0

[[metrics]]
name = "period_vs_finest"
measure = "mode-period"
mode = "sin(2*pi*x/L)"
reference = "finest"
"#;

fn write_study(name: &str, text: &str) -> PathBuf {
    let path = scratch().join(format!("{name}.toml"));
    std::fs::write(&path, text).unwrap();
    path
}

fn csv_rows(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines().map(|l| l.split(',').map(String::from).collect::<Vec<_>>());
    let header = lines.next().expect("a header");
    (header, lines.collect())
}

/// The columns `names` of every row, the rows sorted (a plan's order is its own).
fn columns(path: &Path, names: &[&str]) -> Vec<Vec<String>> {
    let (header, rows) = csv_rows(path);
    let at: Vec<usize> = names
        .iter()
        .map(|n| header.iter().position(|h| h == n).unwrap_or_else(|| panic!("no column {n} in {header:?}")))
        .collect();
    let mut out: Vec<Vec<String>> = rows.iter().map(|r| at.iter().map(|&i| r[i].clone()).collect()).collect();
    out.sort();
    out
}

fn png_size(path: &Path) -> (u32, u32) {
    let decoder = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let info = decoder.read_info().unwrap();
    (info.info().width, info.info().height)
}

fn result_mtimes(dir: &Path) -> Vec<(PathBuf, std::time::SystemTime)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(dir.join("points")).unwrap().flatten() {
        let r = e.path().join("result.toml");
        if let Ok(m) = std::fs::metadata(&r) {
            out.push((r, m.modified().unwrap()));
        }
    }
    out.sort();
    out
}

#[test]
fn a_tiny_study_runs_reruns_from_its_cache_and_a_plan_run_by_gnu_parallel_collects_the_same() {
    let study = write_study("tiny", TINY);
    let out = scratch().join("tiny-out");
    let s = study.to_str().unwrap();
    let printed = run_ok(&["study", s, "--jobs", "2", "--out", out.to_str().unwrap()]);
    assert!(printed.contains("4 run, 0 reused"), "{printed}");
    let csv = out.join("tiny.csv");
    let (header, rows) = csv_rows(&csv);
    for col in [
        "membrane.elements",
        "membrane.solver",
        "series",
        "status",
        "wall_s",
        "cpu_s",
        "steps",
        "particles",
        "elements",
        "period_value",
        "period",
        "period_vs_finest_value",
        "period_vs_finest",
    ] {
        assert!(header.iter().any(|h| h == col), "no column {col} in {header:?}");
    }
    assert_eq!(rows.len(), 4, "{rows:?}");
    let col = |n: &str| header.iter().position(|h| h == n).unwrap();
    for r in &rows {
        assert_eq!(r[col("status")], "ok", "{r:?}");
        assert_eq!(r[col("steps")], "280", "{r:?}");
        let cpu: f64 = r[col("cpu_s")].parse().unwrap();
        assert!(cpu > 0.0, "the CPU time of the run and its nodes: {r:?}");
        // Second order in space: at 20 and 40 elements the period is within 1 % of T = 2.
        let err: f64 = r[col("period")].parse().unwrap();
        assert!(err > 0.0 && err < 1e-2, "{r:?}");
    }
    // The finest point (40 elements, the last of equals) is its own reference.
    assert!(rows.iter().any(|r| r[col("period_vs_finest")].parse::<f64>().unwrap() == 0.0), "{rows:?}");
    assert_eq!(png_size(&out.join("tiny.png")), (1600, 600));

    let before = result_mtimes(&out);
    assert_eq!(before.len(), 4);
    let again = run_ok(&["study", s, "--jobs", "2", "--out", out.to_str().unwrap()]);
    assert!(again.contains("0 run, 4 reused"), "{again}");
    assert_eq!(result_mtimes(&out), before, "a rerun rewrote a point's result");

    let plan = scratch().join("tiny-plan");
    run_ok(&["study", s, "--plan", plan.to_str().unwrap()]);
    let jobs = std::fs::read_to_string(plan.join("jobs.txt")).unwrap();
    assert_eq!(jobs.lines().count(), 4);
    let parallel = gnu_parallel();
    let status = Command::new("perl")
        .arg(&parallel)
        .args(["--will-cite", "-j", "2", "sh", "{}/run.sh", "::::"])
        .arg(plan.join("jobs.txt"))
        .env("IOX2_LOG_LEVEL", "Error")
        .status()
        .expect("perl runs GNU parallel");
    assert!(status.success(), "GNU parallel ran the jobs: {status}");
    let collected = run_ok(&["study", "tiny", "--collect", plan.to_str().unwrap()]);
    assert!(collected.contains("4 points (0 failed)"), "{collected}");
    let errors = ["membrane.elements", "membrane.solver", "status", "steps", "period_value", "period", "period_vs_finest"];
    assert_eq!(columns(&plan.join("tiny.csv"), &errors), columns(&csv, &errors));
}

/// GNU parallel: on PATH, or unpacked from Debian's package into target/tools (no root
/// needed); otherwise the test fails saying what to install.
fn gnu_parallel() -> PathBuf {
    if let Ok(out) = Command::new("sh").args(["-c", "command -v parallel"]).output() {
        let path = String::from_utf8_lossy(&out.stdout).trim().to_string();
        if out.status.success() && !path.is_empty() {
            return PathBuf::from(path);
        }
    }
    let tools = Path::new(env!("CARGO_TARGET_TMPDIR")).parent().unwrap().join("tools");
    let exe = tools.join("usr/bin/parallel");
    if exe.exists() {
        return exe;
    }
    std::fs::create_dir_all(&tools).unwrap();
    let download = Command::new("apt-get").args(["download", "parallel"]).current_dir(&tools).output();
    let deb = std::fs::read_dir(&tools)
        .unwrap()
        .flatten()
        .map(|e| e.path())
        .find(|p| p.extension().is_some_and(|e| e == "deb"));
    let unpacked = deb.as_ref().is_some_and(|deb| {
        Command::new("dpkg-deb").arg("-x").arg(deb).arg(&tools).status().is_ok_and(|s| s.success())
    });
    assert!(
        unpacked && exe.exists(),
        "GNU parallel is needed: it is not on PATH, and `apt-get download parallel` + `dpkg-deb -x` into {} did not work ({:?}); install it (Debian/Ubuntu: apt-get install parallel)",
        tools.display(),
        download.map(|o| String::from_utf8_lossy(&o.stderr).into_owned())
    );
    exe
}

fn refused(name: &str, text: &str, expect: &[&str]) {
    let path = write_study(name, text);
    let out = cosim().args(["study", path.to_str().unwrap(), "--dry-run"]).output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(2), "{name}: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(stderr.contains(path.to_str().unwrap()), "{name}: the file is named: {stderr}");
    for e in expect {
        assert!(stderr.contains(e), "{name}: `{e}` in: {stderr}");
    }
}

#[test]
fn bad_study_files_are_refused_naming_the_file_and_the_key() {
    refused("unknown-key", &TINY.replace("series =", "serie ="), &["unknown field `serie`"]);
    refused(
        "unknown-metric",
        &TINY.replace("measure = \"mode-period\"\nmode = \"sin(2*pi*x/L)\"\nreference = 2.0", "measure = \"speed\"\nreference = 2.0"),
        &["unknown variant `speed`", "metrics"],
    );
    refused("empty-grid", &TINY.replace("[20, 40]", "[]"), &["grid.membrane.elements", "empty"]);
    refused(
        "unknown-scene-key",
        &TINY.replace("\"membrane.elements\" = [20, 40]", "\"membrane.elementz\" = [20, 40]"),
        &["membrane.elementz"],
    );
    refused("no-reference", &TINY.replace("reference = 2.0\n", ""), &["metrics[0].reference"]);
}

#[test]
fn every_built_in_study_parses_and_resolves_its_points() {
    let list = run_ok(&["study", "--list"]);
    let names: Vec<&str> = list.lines().filter_map(|l| l.split_whitespace().next()).collect();
    for want in ["membrane", "membrane-wave", "energy", "dam-break", "hydrostatic", "droplet", "pump"] {
        assert!(names.contains(&want), "{want} in {list}");
    }
    for name in names {
        let printed = run_ok(&["study", name, "--print"]);
        assert!(printed.contains("[[metrics]]"), "{name}: {printed}");
        let dry = run_ok(&["study", name, "--dry-run"]);
        let points = dry.lines().count() - 1;
        assert!(points >= 2, "{name}: {dry}");
        assert!(dry.contains(&format!("{points} points")), "{name}: {dry}");
    }
}
