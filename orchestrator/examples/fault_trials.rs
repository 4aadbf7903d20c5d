//! The faults a run meets in use, tried TRIALS times each at random moments of a coupled run
//! (the glass, 2000 steps), as a table: how cosim ended (exit codes), the seconds from the
//! fault to its exit, whether the log then reads with Python's standard readers (seeking and
//! streaming, CRCs checked) and what was left in shared memory or the temporary folder.
//!
//! ```sh
//! cargo test --release --test faults   # builds cosim and the tests' Python environment
//! cargo run --release -p orchestrator --example fault_trials -- 10 [SEED]
//! ```

use std::collections::BTreeMap;
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// What is done to the run, and to which process.
#[derive(Clone, Copy)]
enum Fault {
    KillNode(&'static str),
    StopNode(&'static str),
    GroupSignal(&'static str),
    SignalCosim(&'static str),
    TwoCtrlC,
    KillCosim,
    PauseGroup,
}

impl Fault {
    fn name(self) -> String {
        match self {
            Fault::KillNode(r) => format!("SIGKILL to the {r} node"),
            Fault::StopNode(r) => format!("SIGSTOP to the {r} node (run.timeout = 2)"),
            Fault::GroupSignal(s) => format!("{s} to the process group"),
            Fault::SignalCosim(s) => format!("{s} to cosim"),
            Fault::TwoCtrlC => "SIGINT twice, 50 ms apart, to the group".into(),
            Fault::KillCosim => "SIGKILL to cosim (leftovers after the next run, the log after `cosim repair`)".into(),
            Fault::PauseGroup => "SIGSTOP, 3 s, SIGCONT to the group (run.timeout = 1)".into(),
        }
    }

    fn sets(self) -> &'static [&'static str] {
        match self {
            Fault::StopNode(_) => &["run.timeout=2"],
            Fault::PauseGroup => &["run.timeout=1"],
            _ => &[],
        }
    }

    /// Do it to `run`; the moment from which the time to stop counts.
    fn apply(self, run: &Child) -> Instant {
        let group = format!("-{}", run.id());
        match self {
            Fault::KillNode(r) => kill("-KILL", &node(run, r).to_string()),
            Fault::StopNode(r) => kill("-STOP", &node(run, r).to_string()),
            Fault::GroupSignal(s) => kill(s, &group),
            Fault::SignalCosim(s) => kill(s, &run.id().to_string()),
            Fault::TwoCtrlC => {
                let at = kill("-INT", &group);
                std::thread::sleep(Duration::from_millis(50));
                kill("-INT", &group);
                at
            }
            Fault::KillCosim => kill("-KILL", &run.id().to_string()),
            Fault::PauseGroup => {
                kill("-STOP", &group);
                std::thread::sleep(Duration::from_secs(3));
                kill("-CONT", &group)
            }
        }
    }
}

fn kill(signal: &str, target: &str) -> Instant {
    let at = Instant::now();
    let _ = Command::new("kill").args([signal, "--", target]).status();
    at
}

/// The pid of `run`'s node for `role` (`--role ROLE` on its command line), once it runs.
fn node(run: &Child, role: &str) -> u32 {
    let pattern = format!("[-]-role {role}");
    for _ in 0..500 {
        let out = Command::new("pgrep").args(["-P", &run.id().to_string(), "-f", &pattern]).output();
        let pids = out.map(|o| String::from_utf8_lossy(&o.stdout).into_owned()).unwrap_or_default();
        if let Some(pid) = pids.split_whitespace().next().and_then(|p| p.parse().ok()) {
            return pid;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    panic!("the {role} node of cosim (pid {}) never started", run.id());
}

/// What run `pid` left: its `cosim-<pid>-*` temporary folders, and iceoryx2 node records and
/// services that name it (other runs on the machine do not count).
fn residue(pid: u32) -> Vec<String> {
    let (mark, service) = (format!("cosim-{pid}-"), format!("cosim/{pid}-"));
    let mut found = Vec::new();
    for e in std::fs::read_dir(std::env::temp_dir()).into_iter().flatten().flatten() {
        if e.file_name().to_string_lossy().starts_with(&mark) {
            found.push(e.path().display().to_string());
        }
    }
    for dir in ["/tmp/iceoryx2/nodes", "/tmp/iceoryx2/services"] {
        for e in std::fs::read_dir(dir).into_iter().flatten().flatten() {
            let files = std::fs::read_dir(e.path()).into_iter().flatten().flatten().map(|f| f.path());
            let names_run = |p: PathBuf| {
                std::fs::read(&p).is_ok_and(|b| {
                    let text = String::from_utf8_lossy(&b);
                    text.contains(&mark) || text.contains(&service)
                })
            };
            if std::iter::once(e.path()).chain(files).any(names_run) {
                found.push(e.path().display().to_string());
            }
        }
    }
    found
}

/// Whether both Python readers read the whole log (`None`: no Python environment yet).
fn log_reads(python: &Path, script: &Path, log: &Path) -> Option<bool> {
    python.exists().then(|| {
        let out = Command::new(python).arg(script).arg(log).env("PYTHONNOUSERSITE", "1").output();
        out.is_ok_and(|o| o.status.success())
    })
}

struct Outcome {
    code: String,
    /// cosim's last line on stderr.
    said: String,
    seconds: f64,
    reads: Option<bool>,
    left: usize,
}

fn trial(cosim: &Path, fault: Fault, delay: Duration, out: &Path, py: (&Path, &Path)) -> Outcome {
    let mut cmd = Command::new(cosim);
    let t_end = if matches!(fault, Fault::PauseGroup) { "time.t_end=1" } else { "time.t_end=4" };
    cmd.args(["run", "glass", "--quiet", "--set", t_end, "--out"]).arg(out);
    for s in fault.sets() {
        cmd.args(["--set", s]);
    }
    let mut run = cmd.process_group(0).stderr(Stdio::piped()).env("IOX2_LOG_LEVEL", "Error").spawn().expect("cosim starts");
    std::thread::sleep(delay);
    let at = fault.apply(&run);
    let mut said = String::new();
    let _ = std::io::Read::read_to_string(run.stderr.as_mut().expect("piped"), &mut said);
    let status = run.wait().expect("cosim ends");
    let seconds = at.elapsed().as_secs_f64();
    if matches!(fault, Fault::KillCosim) {
        std::thread::sleep(Duration::from_millis(500));
        let next = out.with_extension("next.mcap");
        let _ = Command::new(cosim).args(["run", "string", "--quiet", "--set", "time.t_end=0.01", "--out"]).arg(&next).status();
        let _ = Command::new(cosim).arg("repair").arg(out).stderr(Stdio::null()).status();
    }
    use std::os::unix::process::ExitStatusExt;
    let code = match (status.code(), status.signal()) {
        (Some(c), _) => format!("exit {c}"),
        (_, Some(s)) => format!("signal {s}"),
        _ => "?".into(),
    };
    let left = residue(run.id()).len();
    let said = said.lines().last().unwrap_or("").to_string();
    Outcome { code, said, seconds, reads: log_reads(py.0, py.1, out), left }
}

fn row(fault: Fault, outcomes: &[Outcome]) -> String {
    let mut codes = BTreeMap::new();
    for o in outcomes {
        *codes.entry(o.code.clone()).or_insert(0) += 1;
    }
    let codes: Vec<String> = codes.iter().map(|(c, n)| format!("{c} ×{n}")).collect();
    let mut secs: Vec<f64> = outcomes.iter().map(|o| o.seconds).collect();
    secs.sort_by(f64::total_cmp);
    let reads = outcomes.iter().filter(|o| o.reads == Some(true)).count();
    let unread = outcomes.iter().any(|o| o.reads.is_none());
    let left = outcomes.iter().filter(|o| o.left > 0).count();
    format!(
        "| {} | {} | {} | {:.2} / {:.2} | {} | {left} of {} |",
        fault.name(),
        outcomes.len(),
        codes.join(", "),
        secs[secs.len() / 2],
        secs[secs.len() - 1],
        if unread { "not read".to_string() } else { format!("{reads} of {}", outcomes.len()) },
        outcomes.len()
    )
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let trials: usize = args.get(1).and_then(|a| a.parse().ok()).unwrap_or(5).max(1);
    let seed: u64 = args.get(2).and_then(|a| a.parse().ok()).unwrap_or_else(|| fastrand::u64(..));
    let exe = std::env::current_exe().expect("own path");
    let target = exe.parent().and_then(Path::parent).expect("target/release/examples");
    let cosim = target.join("cosim");
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let python = root.join("target/python-env/bin/python");
    let script = root.join("tests/python/read_log.py");
    let dir = std::env::temp_dir().join(format!("fault-trials-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a folder for the logs");
    let mut rng = fastrand::Rng::with_seed(seed);
    println!("fault trials: {trials} each, seed {seed}, a glass run of 2000 steps hit 0.2-2.5 s after its start\n");
    println!("| fault | trials | outcome | seconds to exit (median / max) | log reads (seeking and streaming) | runs leaving files |");
    println!("|---|---|---|---|---|---|");
    let faults = [
        Fault::KillNode("membrane"),
        Fault::KillNode("fluid"),
        Fault::StopNode("membrane"),
        Fault::StopNode("fluid"),
        Fault::GroupSignal("-INT"),
        Fault::SignalCosim("-TERM"),
        Fault::GroupSignal("-HUP"),
        Fault::TwoCtrlC,
        Fault::PauseGroup,
        Fault::KillCosim,
    ];
    let mut messages = Vec::new();
    for fault in faults {
        let outcomes: Vec<Outcome> = (0..trials)
            .map(|i| {
                let delay = Duration::from_millis(rng.u64(200..2500));
                let out = dir.join(format!("trial-{i}.mcap"));
                trial(&cosim, fault, delay, &out, (&python, &script))
            })
            .collect();
        println!("{}", row(fault, &outcomes));
        messages.extend(outcomes.into_iter().map(|o| (fault.name(), o.said)).filter(|(_, m)| !m.is_empty()));
    }
    println!("\nWhat cosim said (the first trial of each fault):\n");
    let mut seen = std::collections::BTreeSet::new();
    messages.retain(|(fault, _)| seen.insert(fault.clone()));
    for (fault, said) in messages {
        println!("- {fault}: `{said}`");
    }
    let _ = std::fs::remove_dir_all(&dir);
}
