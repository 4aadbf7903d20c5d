//! What the process tests share: the `cosim` binary, output files, run helpers, the MCAP
//! stream and the process table.
#![allow(dead_code)] // each test binary uses its own part

use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::{Duration, Instant};

pub fn cosim() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_cosim"));
    c.env("IOX2_LOG_LEVEL", "Error");
    c
}

pub fn out_file(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("cosim-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir.join(format!("{name}.mcap"))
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

pub fn alive(pid: u32) -> bool {
    Path::new(&format!("/proc/{pid}")).exists()
        && !std::fs::read_to_string(format!("/proc/{pid}/stat"))
            .map(|s| s.contains(") Z "))
            .unwrap_or(true)
}

/// `/membrane/state` as protobuf; field numbers follow the declaration order of
/// `schemas::topics::MembraneState`, which is what the embedded schema says.
#[derive(Clone, PartialEq, prost::Message)]
pub struct MembraneStateMsg {
    #[prost(double, tag = "1")]
    pub t: f64,
    #[prost(uint64, tag = "2")]
    pub step: u64,
    #[prost(double, repeated, tag = "3")]
    pub x: Vec<f64>,
    #[prost(double, repeated, tag = "4")]
    pub eta: Vec<f64>,
    #[prost(double, repeated, tag = "5")]
    pub eta_t: Vec<f64>,
    #[prost(double, tag = "6")]
    pub volume: f64,
    #[prost(double, tag = "7")]
    pub lambda: f64,
    #[prost(uint32, tag = "8")]
    pub iterations: u32,
    #[prost(double, tag = "9")]
    pub residual: f64,
}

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
