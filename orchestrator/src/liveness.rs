//! Whether a node that has not answered yet is still working: the CPU time it (and any
//! process it started) uses. A slow step uses CPU time; a stopped (Ctrl-Z, SIGSTOP) or
//! deadlocked node uses none. So `run.timeout` bounds the time a node shows no sign of life,
//! not the time a step may take, and nothing is asked of the node itself: a solver in any
//! language is watched alike. A node that waits on something outside this machine without
//! using CPU time for `run.timeout` is taken for hung.

use procfs::process::{all_processes, Process};
use std::collections::HashMap;
use std::time::{Duration, Instant};

/// How often the process's CPU time is read while waiting.
const LOOK_EVERY: Duration = Duration::from_millis(250);
/// A gap this long between two looks means this process was itself stopped (the whole
/// process group after Ctrl-Z) or starved: the silence clock starts again then.
const OWN_STOP: Duration = Duration::from_secs(2);

/// Watches one node process while the orchestrator waits for it.
pub struct Liveness {
    pid: i32,
    timeout: Duration,
    cpu: Option<u64>,
    last_sign: Instant,
    last_look: Instant,
}

/// The node showed no sign of life for `seconds`; `state` says what the kernel says of it.
#[derive(Debug, Clone, PartialEq)]
pub struct Silence {
    pub seconds: f64,
    pub state: String,
}

impl Liveness {
    /// Start watching `pid`: the wait starts now. Nothing is read until the first look, a
    /// [`LOOK_EVERY`] later, which takes the CPU time it finds as a sign of life: a wait
    /// shorter than that (most steps) costs no reading of `/proc` at all.
    pub fn new(pid: u32, timeout: Duration) -> Self {
        let now = Instant::now();
        let pid = i32::try_from(pid).unwrap_or(i32::MAX);
        Self {
            pid,
            timeout,
            cpu: None,
            last_sign: now,
            last_look: now,
        }
    }

    /// Ok while the node used CPU time within the last `timeout`, or its use cannot be read
    /// (the process is gone: the death check reports that).
    pub fn check(&mut self) -> Result<(), Silence> {
        let now = Instant::now();
        let since_look = now - self.last_look;
        if since_look < LOOK_EVERY {
            return Ok(());
        }
        self.last_look = now;
        if since_look > OWN_STOP {
            self.last_sign = now;
        }
        let cpu = cpu_ticks(self.pid);
        if cpu.is_none() || cpu != self.cpu {
            self.cpu = cpu;
            self.last_sign = now;
            return Ok(());
        }
        let silent = now - self.last_sign;
        if silent < self.timeout {
            return Ok(());
        }
        Err(Silence {
            seconds: silent.as_secs_f64(),
            state: state_of(self.pid),
        })
    }
}

/// CPU ticks used by `pid` and its descendants (threads included, exited children once
/// reaped); `None` if the process cannot be read.
fn cpu_ticks(pid: i32) -> Option<u64> {
    let stat = Process::new(pid).ok()?.stat().ok()?;
    let own = stat.utime + stat.stime + (stat.cutime + stat.cstime).max(0) as u64;
    Some(own + descendants_ticks(pid))
}

/// CPU ticks of every live descendant of `pid` (a node started through a wrapper script).
fn descendants_ticks(pid: i32) -> u64 {
    let Ok(procs) = all_processes() else { return 0 };
    let stats: Vec<_> = procs.filter_map(|p| p.ok()?.stat().ok()).collect();
    let mut children: HashMap<i32, Vec<usize>> = HashMap::new();
    for (i, s) in stats.iter().enumerate() {
        children.entry(s.ppid).or_default().push(i);
    }
    let (mut total, mut todo) = (0, vec![pid]);
    while let Some(parent) = todo.pop() {
        for &i in children.get(&parent).into_iter().flatten() {
            total += stats[i].utime + stats[i].stime;
            todo.push(stats[i].pid);
        }
    }
    total
}

/// What the kernel says the process is doing, in words.
fn state_of(pid: i32) -> String {
    let state = Process::new(pid).and_then(|p| p.stat()).map(|s| s.state);
    match state {
        Ok('T') | Ok('t') => "it is stopped (SIGSTOP, Ctrl-Z or a debugger)".into(),
        Ok('D') => "it is blocked in the kernel (disk or device wait) and used no CPU time".into(),
        Ok('S') => "it is asleep and used no CPU time (deadlocked, or waiting on something else)".into(),
        Ok(c) => format!("it used no CPU time (process state {c})"),
        Err(_) => "its state cannot be read".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::Command;

    fn waited(l: &mut Liveness, for_: Duration) -> Result<(), Silence> {
        let start = Instant::now();
        while start.elapsed() < for_ {
            l.check()?;
            std::thread::sleep(Duration::from_millis(20));
        }
        Ok(())
    }

    #[test]
    fn a_busy_process_is_alive_and_a_sleeping_one_is_silent() {
        let mut busy = Command::new("sh").args(["-c", "while :; do :; done"]).spawn().unwrap();
        let mut sleeper = Command::new("sleep").arg("30").spawn().unwrap();
        let timeout = Duration::from_millis(800);
        let busy_seen = waited(&mut Liveness::new(busy.id(), timeout), Duration::from_secs(3));
        let sleep_seen = waited(&mut Liveness::new(sleeper.id(), timeout), Duration::from_secs(3));
        for c in [&mut busy, &mut sleeper] {
            let _ = c.kill();
            let _ = c.wait();
        }
        assert_eq!(busy_seen, Ok(()));
        let silence = sleep_seen.unwrap_err();
        assert!(silence.seconds >= 0.8, "{silence:?}");
        assert!(silence.state.contains("asleep"), "{silence:?}");
    }

    #[test]
    fn a_busy_grandchild_keeps_its_wrapper_alive_and_a_stopped_process_is_named() {
        // `sh -c` forks for a pipeline: the loop runs in a child of the shell.
        let mut wrapper = Command::new("sh").args(["-c", "(while :; do :; done) | cat"]).spawn().unwrap();
        let mut stopped = Command::new("sleep").arg("30").spawn().unwrap();
        let _ = Command::new("kill").args(["-STOP", &stopped.id().to_string()]).status();
        let timeout = Duration::from_millis(800);
        let wrapper_seen = waited(&mut Liveness::new(wrapper.id(), timeout), Duration::from_secs(3));
        let stopped_seen = waited(&mut Liveness::new(stopped.id(), timeout), Duration::from_secs(3));
        let _ = Command::new("pkill").args(["-P", &wrapper.id().to_string()]).status();
        for c in [&mut wrapper, &mut stopped] {
            let _ = c.kill();
            let _ = c.wait();
        }
        assert_eq!(wrapper_seen, Ok(()));
        assert!(stopped_seen.unwrap_err().state.contains("stopped"));
    }
}
