//! What the process tests share: the `cosim` binary, output files, run helpers, the MCAP
//! stream and the process table.
#![allow(dead_code)] // each test binary uses its own part

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use std::time::{Duration, Instant};

pub fn cosim() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cosim"));
    c.env("IOX2_LOG_LEVEL", "Error");
    c
}

/// This test binary's scratch folder, under target/ (cargo's `CARGO_TARGET_TMPDIR`), emptied
/// when the binary first asks for it: tests write nothing outside target/.
pub fn scratch() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let exe = std::env::current_exe().expect("the test binary's path");
        let name = exe.file_stem().map_or("test".into(), |s| s.to_string_lossy().into_owned());
        let name = name.rsplit_once('-').map_or(name.clone(), |(n, _)| n.to_string());
        let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join(name);
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).expect("scratch folder under target/");
        dir
    })
}

/// The `cosim*` entries of the system's temporary directory (runs and benchmarks make their
/// folders there and must remove them).
pub fn cosim_temp_entries() -> BTreeSet<String> {
    std::fs::read_dir(std::env::temp_dir())
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with("cosim"))
                .collect()
        })
        .unwrap_or_default()
}

/// Every iceoryx2 file (shared-memory segments, service and node records) that exists now.
pub fn iceoryx_files() -> BTreeSet<String> {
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

/// No iceoryx2 file and no `cosim*` temporary entry beyond those of `shm` and `temp`
/// (taken before `what` ran).
pub fn assert_nothing_left(what: &str, shm: &BTreeSet<String>, temp: &BTreeSet<String>) {
    let shm_left: Vec<String> = iceoryx_files().difference(shm).cloned().collect();
    assert!(shm_left.is_empty(), "{what}: shared memory left behind: {shm_left:?}");
    let temp_left: Vec<String> = cosim_temp_entries().difference(temp).cloned().collect();
    assert!(temp_left.is_empty(), "{what}: left in {}: {temp_left:?}", std::env::temp_dir().display());
}

pub fn out_file(name: &str) -> PathBuf {
    scratch().join(format!("{name}.mcap"))
}

/// The Python interpreter of the log-reading tests and the outside nodes: a virtual
/// environment under target/ holding tests/python/requirements.txt (the repository's node
/// SDK among them), made on first use (about a minute, most of it pip downloading rerun-sdk)
/// and made again when the requirements change, so the test command needs nothing installed
/// by hand but python3 itself. `COSIM_PYTHON` names the interpreter to make it from
/// (default `python3`).
pub fn python_exe() -> &'static Path {
    static PYTHON: OnceLock<PathBuf> = OnceLock::new();
    PYTHON.get_or_init(|| {
        bootstrap_python().unwrap_or_else(|e| panic!("setting up the tests' Python environment: {e}"))
    })
}

/// [`python_exe`] as a command, without the user's site packages.
pub fn python() -> Command {
    let mut c = Command::new(python_exe());
    c.env("PYTHONNOUSERSITE", "1");
    c
}

/// The repository's root folder.
pub fn repo_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn bootstrap_python() -> Result<PathBuf, String> {
    let root = repo_root();
    let requirements = root.join("tests/python/requirements.txt");
    // The SDK is installed editable: only its own requirements call for a new environment.
    let mut want = String::new();
    for file in [&requirements, &root.join("python/pyproject.toml")] {
        want += &std::fs::read_to_string(file).map_err(|e| format!("{}: {e}", file.display()))?;
    }
    let target = Path::new(env!("CARGO_TARGET_TMPDIR")).parent().expect("target/tmp has a parent");
    let env = target.join("python-env");
    let exe = env.join("bin/python");
    let stamp = env.join("requirements.installed");
    // Test binaries run one after another, the tests of one in threads: a file lock keeps a
    // second process from using a half-made environment.
    let lock = std::fs::File::create(target.join("python-env.lock")).map_err(|e| e.to_string())?;
    lock.lock().map_err(|e| format!("locking the Python environment: {e}"))?;
    if std::fs::read_to_string(&stamp).is_ok_and(|s| s == want) && exe.exists() {
        return Ok(exe);
    }
    let base = std::env::var("COSIM_PYTHON").unwrap_or_else(|_| "python3".into());
    eprintln!(
        "setting up the tests' Python environment in {} from {} (first use: about a minute)",
        env.display(),
        requirements.display()
    );
    let started = Instant::now();
    let _ = std::fs::remove_dir_all(&env);
    let run = |c: &mut Command, what: &str| -> Result<(), String> {
        let out = c.env("PYTHONNOUSERSITE", "1").output().map_err(|e| format!("{what}: {e}"))?;
        if out.status.success() {
            Ok(())
        } else {
            Err(format!("{what} failed: {}", String::from_utf8_lossy(&out.stderr).trim()))
        }
    };
    run(
        Command::new(&base).args(["-m", "venv"]).arg(&env),
        &format!("{base} -m venv (on Debian the package python3-venv provides it)"),
    )?;
    run(
        Command::new(&exe)
            .args(["-m", "pip", "install", "--quiet", "--disable-pip-version-check", "-r"])
            .arg(&requirements)
            .current_dir(&root),
        "pip install -r tests/python/requirements.txt",
    )?;
    std::fs::write(&stamp, &want).map_err(|e| format!("{}: {e}", stamp.display()))?;
    eprintln!("Python environment ready in {:.0} s", started.elapsed().as_secs_f64());
    Ok(exe)
}

pub fn run_ok(args: &[&str]) -> String {
    let out = cosim().args(args).output().expect("cosim starts");
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "cosim {args:?} failed: {stderr}");
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Run cosim expecting a failed run (exit 1, not a panic); returns its stderr.
pub fn run_fails(args: &[&str]) -> String {
    let out = cosim().args(args).output().expect("cosim starts");
    let stderr = String::from_utf8_lossy(&out.stderr).into_owned();
    assert_eq!(out.status.code(), Some(1), "cosim {args:?}: {stderr}");
    assert!(!stderr.contains("panicked"), "{stderr}");
    stderr
}

/// (topic, log_time, data) of every message, read in streaming mode (no summary needed).
pub fn messages(path: &Path) -> Vec<(String, u64, Vec<u8>)> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .expect("MCAP magic")
        .map(|m| {
            let m = m.expect("message decodes");
            (m.channel.topic.clone(), m.log_time, m.data.into_owned())
        })
        .collect()
}

pub fn children_of(pid: u32) -> Vec<u32> {
    let out = Command::new("pgrep")
        .args(["-P", &pid.to_string()])
        .output()
        .expect("pgrep");
    String::from_utf8_lossy(&out.stdout)
        .lines()
        .filter_map(|l| l.trim().parse().ok())
        .collect()
}

/// The pid of the first node process `cosim` (pid `pid`) starts.
pub fn first_child(pid: u32) -> u32 {
    let start = Instant::now();
    loop {
        if let Some(&c) = children_of(pid).first() {
            return c;
        }
        assert!(
            start.elapsed() < Duration::from_secs(10),
            "the membrane node never started"
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Wait (at most `limit`) for process `pid` to be gone; `what` says whose process it is.
pub fn assert_exits(pid: u32, limit: Duration, what: &str) {
    let start = Instant::now();
    while alive(pid) {
        assert!(start.elapsed() < limit, "{what} (pid {pid}) did not exit within {limit:?}");
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// The arguments of `cosim run SCENE --quiet --out OUT` with `--set` for each of `sets`.
pub fn run_args<'a>(scene: &'a str, out: &'a Path, sets: &[&'a str]) -> Vec<&'a str> {
    let mut args = vec!["run", scene, "--quiet", "--out", out.to_str().expect("a UTF-8 path")];
    for s in sets {
        args.extend(["--set", s]);
    }
    args
}

pub fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
        && !std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .map(|s| s.contains(") Z "))
            .unwrap_or(true)
}

/// `/membrane/state` and `/fluid/loads` as the library reads them back.
#[allow(unused_imports)] // each test binary uses its own part
pub use cosim::logread::{LoadsMsg, MembraneStateMsg, RunSummaryMsg};

/// Every message on `topic`, decoded as `M`.
pub fn decode<M: prost::Message + Default>(path: &Path, topic: &str) -> Vec<M> {
    messages(path)
        .into_iter()
        .filter(|(t, _, _)| t == topic)
        .map(|(_, _, d)| M::decode(d.as_slice()).expect("protobuf decodes"))
        .collect()
}

/// SIGKILL process `pid`, then wait (at most `limit`) for `run` to exit; returns its status,
/// how long it took, and its stderr.
pub fn kill_and_wait(
    pid: u32,
    run: &mut std::process::Child,
    limit: Duration,
) -> (std::process::ExitStatus, Duration, String) {
    let killed = Instant::now();
    Command::new("kill").args(["-KILL", &pid.to_string()]).status().unwrap();
    let status = loop {
        if let Some(s) = run.try_wait().unwrap() {
            break s;
        }
        assert!(
            killed.elapsed() < limit,
            "cosim did not notice the dead node within {limit:?}"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    let took = killed.elapsed();
    let mut err = String::new();
    std::io::Read::read_to_string(run.stderr.as_mut().unwrap(), &mut err).unwrap();
    (status, took, err)
}

/// Start `cosim` with `args`, let it run half a second, SIGKILL its first node (the
/// membrane's, or the fluid's when there is no membrane) and wait for cosim to exit: its
/// status, how long it took to notice, its stderr, and the killed node's pid.
pub fn kill_first_node(args: &[&str]) -> (std::process::ExitStatus, Duration, String, u32) {
    let mut run = cosim()
        .args(args)
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    let node = first_child(run.id());
    std::thread::sleep(Duration::from_millis(500));
    let (status, took, stderr) = kill_and_wait(node, &mut run, Duration::from_secs(5));
    (status, took, stderr, node)
}

/// One particle of a logged `foxglove.PointCloud` (the 32-byte points of /fluid/particles).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Particle {
    pub x: f64,
    pub y: f64,
    pub vx: f64,
    pub vy: f64,
    pub kind: u8,
}

/// The particles of a /fluid/particles message.
pub fn point_cloud(data: &[u8]) -> Vec<Particle> {
    use prost::Message;
    let pc = foxglove::messages::PointCloud::decode(data).expect("PointCloud decodes");
    let stride = pc.point_stride as usize;
    pc.data
        .chunks_exact(stride)
        .map(|p| {
            let f = |o: usize| f32::from_le_bytes([p[o], p[o + 1], p[o + 2], p[o + 3]]) as f64;
            Particle {
                x: f(0),
                y: f(4),
                vx: f(12),
                vy: f(16),
                kind: p[28],
            }
        })
        .collect()
}

/// What the run of orchestrator `pid` left behind: its `cosim-<pid>-` temporary folders and
/// the iceoryx2 node records of its processes (their details name the run, `cosim-<pid>-`).
/// Unlike [`assert_nothing_left`], this holds on a machine where other runs come and go.
pub fn run_leftovers(pid: u32) -> Vec<String> {
    let own = format!("cosim-{pid}-");
    let mut left: Vec<String> = cosim_temp_entries().into_iter().filter(|e| e.contains(&own)).collect();
    let nodes = std::fs::read_dir("/tmp/iceoryx2/nodes").into_iter().flatten().flatten();
    for node in nodes {
        let details = node.path().join("iox2_node.details");
        if std::fs::read_to_string(&details).is_ok_and(|d| d.contains(&format!("name = \"{own}"))) {
            left.push(node.path().display().to_string());
        }
    }
    left
}
