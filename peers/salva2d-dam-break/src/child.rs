//! One run as a child process, timed: the CPU seconds (user + system) of the child and of every
//! descendant it waited for, from getrusage(RUSAGE_CHILDREN) before and after the child is
//! reaped, and its wall seconds. Children run one at a time, so the difference is this one's.

use crate::Error;
use std::process::{Command, Output, Stdio};
use std::time::Instant;

/// A finished child: its output and what it cost.
#[derive(Debug)]
pub struct Timed {
    pub output: Output,
    pub cpu_seconds: f64,
    pub wall_seconds: f64,
}

/// User + system CPU seconds of the reaped children of this process so far.
fn children_cpu_seconds() -> Result<f64, Error> {
    let mut usage = std::mem::MaybeUninit::<libc::rusage>::zeroed();
    // SAFETY: getrusage writes a whole `rusage` into the pointer it is given, which points at
    // one; RUSAGE_CHILDREN is a valid `who`. Its result is checked before the value is read.
    let rc = unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, usage.as_mut_ptr()) };
    if rc != 0 {
        return Err(Error::RunFailed(format!(
            "getrusage(RUSAGE_CHILDREN): {}",
            std::io::Error::last_os_error()
        )));
    }
    // SAFETY: getrusage returned 0, so it filled the struct (and it was zeroed before).
    let usage = unsafe { usage.assume_init() };
    let secs = |t: libc::timeval| t.tv_sec as f64 + 1e-6 * t.tv_usec as f64;
    Ok(secs(usage.ru_utime) + secs(usage.ru_stime))
}

/// Run `command` to its end with `threads` rayon threads, its stdout and stderr captured.
/// A child that cannot start, or exits unsuccessfully, is an error naming `what` with the end
/// of its stderr.
pub fn run(mut command: Command, threads: usize, what: &str) -> Result<Timed, Error> {
    command
        .env("RAYON_NUM_THREADS", threads.to_string())
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let cpu0 = children_cpu_seconds()?;
    let start = Instant::now();
    let child = command
        .spawn()
        .map_err(|e| Error::RunFailed(format!("{what}: cannot start {:?}: {e}", command.get_program())))?;
    let output = child
        .wait_with_output()
        .map_err(|e| Error::RunFailed(format!("{what}: waiting for it: {e}")))?;
    let wall_seconds = start.elapsed().as_secs_f64();
    let cpu_seconds = children_cpu_seconds()? - cpu0;
    if !output.status.success() {
        let stderr = String::from_utf8_lossy(&output.stderr);
        let lines: Vec<&str> = stderr.lines().collect();
        let tail = lines[lines.len().saturating_sub(8)..].join(" | ");
        return Err(Error::RunFailed(format!("{what}: {} ({tail})", output.status)));
    }
    Ok(Timed {
        output,
        cpu_seconds,
        wall_seconds,
    })
}
