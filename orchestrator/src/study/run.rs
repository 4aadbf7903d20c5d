//! Running one point: `cosim run` of its resolved scene as a child process of this
//! executable, timed by wall clock and by the CPU time of the child and every process it
//! waited for (its nodes), from wait4's resource usage; then its metrics from its log.

use super::metrics;
use super::spec::Metric;
use crate::Error;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::os::unix::process::CommandExt;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// The files of a point's directory.
pub const SCENE_FILE: &str = "scene.toml";
pub const RESULT_FILE: &str = "result.toml";
pub const LOG_FILE: &str = "log.mcap";
/// The metrics a point measures (beside its scene, so that a job directory is self-contained).
pub const METRICS_FILE: &str = "metrics.toml";

/// What a point gave: written to its `result.toml`, read back to continue a study or by
/// `--collect`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PointResult {
    /// `ok`, or why the run or a metric failed.
    pub status: String,
    pub wall_seconds: f64,
    /// User plus system CPU time of the run and its node processes.
    pub cpu_seconds: f64,
    pub steps: u64,
    /// Fluid particles (0 without a fluid process) and membrane elements.
    pub particles: u64,
    pub elements: u64,
    /// Each metric's measured value, by metric name.
    pub values: BTreeMap<String, f64>,
}

impl PointResult {
    pub fn ok(&self) -> bool {
        self.status == "ok"
    }
}

#[derive(Serialize, Deserialize)]
pub struct MetricsFile {
    pub metrics: Vec<Metric>,
}

/// Write a point's directory: its resolved scene and its metrics.
pub fn prepare(dir: &Path, scene_toml: &str, metrics: &[Metric]) -> Result<(), Error> {
    let io = |e: std::io::Error| Error::io(format!("{}: {e}", dir.display()));
    std::fs::create_dir_all(dir).map_err(io)?;
    std::fs::write(dir.join(SCENE_FILE), scene_toml).map_err(io)?;
    let m = toml::to_string(&MetricsFile { metrics: metrics.to_vec() }).map_err(|e| Error::io(e.to_string()))?;
    std::fs::write(dir.join(METRICS_FILE), m).map_err(io)
}

/// The result already in `dir`, if a finished run left one.
pub fn cached(dir: &Path) -> Option<PointResult> {
    let text = std::fs::read_to_string(dir.join(RESULT_FILE)).ok()?;
    toml::from_str(&text).ok()
}

/// Run the point in `dir` (prepared by [`prepare`]) with the executable `exe`, measure it
/// and write its result; the log is removed unless `keep_log`. A run interrupted by a signal
/// writes no result (it is run again when the study continues).
pub fn run_point(exe: &Path, dir: &Path, keep_log: bool) -> Result<PointResult, Error> {
    let text = std::fs::read_to_string(dir.join(METRICS_FILE))
        .map_err(|e| Error::bad_input(format!("{}: cannot read: {e}", dir.join(METRICS_FILE).display())))?;
    let metrics: MetricsFile = toml::from_str(&text)
        .map_err(|e| Error::bad_input(format!("{}: {e}", dir.join(METRICS_FILE).display())))?;
    let log = dir.join(LOG_FILE);
    let (timing, stderr) = spawn_timed(exe, dir, &log)?;
    if let Some(signal) = crate::stop::requested() {
        if !keep_log {
            std::fs::remove_file(&log).ok();
        }
        return Err(Error::Interrupted {
            signal,
            failure: crate::Failure {
                message: format!("{}: stopped by {}", dir.display(), crate::stop::name(signal)),
                log: None,
            },
        });
    }
    let mut result = PointResult {
        status: "ok".into(),
        wall_seconds: timing.wall,
        cpu_seconds: timing.cpu,
        steps: 0,
        particles: 0,
        elements: 0,
        values: BTreeMap::new(),
    };
    if timing.code != Some(0) {
        let why = stderr.lines().rfind(|l| !l.trim().is_empty()).unwrap_or("no message");
        let exit = timing.code.map_or("by a signal".to_string(), |c| format!("with {c}"));
        result.status = format!("run failed (exit {exit}): {why}");
    } else {
        match metrics::measure(&log, &metrics.metrics) {
            Ok(m) => {
                (result.steps, result.particles, result.elements) = (m.steps, m.particles, m.elements);
                result.values = m.values;
            }
            Err(e) => result.status = format!("metric failed: {}", e.message()),
        }
    }
    if !keep_log {
        std::fs::remove_file(&log).ok();
    }
    let text = toml::to_string(&result).map_err(|e| Error::io(e.to_string()))?;
    std::fs::write(dir.join(RESULT_FILE), text).map_err(|e| Error::io(format!("{}: {e}", dir.display())))?;
    Ok(result)
}

struct Timing {
    wall: f64,
    cpu: f64,
    code: Option<i32>,
}

/// `exe run DIR/scene.toml --out LOG --quiet`, waited for with wait4: its wall time, the CPU
/// time of it and its reaped descendants, its exit code; and its stderr. A stop signal this
/// process gets is passed on to the child (which ends its run cleanly).
fn spawn_timed(exe: &Path, dir: &Path, log: &Path) -> Result<(Timing, String), Error> {
    let stderr_path: PathBuf = dir.join("stderr.txt");
    let stderr_file =
        std::fs::File::create(&stderr_path).map_err(|e| Error::io(format!("{}: {e}", stderr_path.display())))?;
    let started = Instant::now();
    // Its own process group: a terminal's Ctrl-C reaches the study alone, which passes it on
    // once (a second signal would stop the run without waiting for its step).
    let child = Command::new(exe)
        .process_group(0)
        .arg("run")
        .arg(dir.join(SCENE_FILE))
        .arg("--out")
        .arg(log)
        .arg("--quiet")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(stderr_file)
        .spawn()
        .map_err(|e| Error::node_start(format!("{}: cannot start `{} run`: {e}", dir.display(), exe.display())))?;
    let pid = child.id() as i32;
    let mut forwarded = false;
    let (status, usage) = loop {
        match wait4_nohang(pid).map_err(|e| Error::io(format!("waiting for `cosim run` of {}: {e}", dir.display())))? {
            Some(done) => break done,
            None => {
                if let (Some(signal), false) = (crate::stop::requested(), forwarded) {
                    // SAFETY: kill(2) with a pid this process spawned and has not reaped yet
                    // (wait4 above has not returned it), so the pid is still the child's.
                    unsafe { libc::kill(pid, signal) };
                    forwarded = true;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
        }
    };
    // The child is reaped: `child` must not be waited for again (dropping it does not wait).
    drop(child);
    let wall = started.elapsed().as_secs_f64();
    let seconds = |t: libc::timeval| t.tv_sec as f64 + 1e-6 * t.tv_usec as f64;
    let cpu = seconds(usage.ru_utime) + seconds(usage.ru_stime);
    let code = libc::WIFEXITED(status).then(|| libc::WEXITSTATUS(status));
    let stderr = std::fs::read_to_string(&stderr_path).unwrap_or_default();
    std::fs::remove_file(&stderr_path).ok();
    Ok((Timing { wall, cpu, code }, stderr))
}

/// wait4(pid, WNOHANG): the status and resource usage once the child has ended.
fn wait4_nohang(pid: i32) -> std::io::Result<Option<(i32, libc::rusage)>> {
    let mut status = 0;
    // SAFETY: an all-zero rusage is a valid value of the plain C struct.
    let mut usage: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: wait4 writes only into `status` and `usage`, both live and of the types it
    // expects; `pid` is a child of this process.
    let r = unsafe { libc::wait4(pid, &mut status, libc::WNOHANG, &mut usage) };
    match r {
        0 => Ok(None),
        r if r == pid => Ok(Some((status, usage))),
        _ => Err(std::io::Error::last_os_error()),
    }
}
