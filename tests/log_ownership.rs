//! The log is owned and durable: a second run on a file another run is writing is refused
//! and spoils nothing; a full disk stops the run with a log that the standard readers read;
//! a damaged log is refused by every reader, naming where. Each case checks the exit code,
//! the message, the log with the Python readers (seeking and streaming) and that the run left
//! no iceoryx2 node records and no temporary folder ([`run_leftovers`]).

mod common;

use common::*;
use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Read `log` with the Python readers in `mode` (seeking, streaming); their output.
fn python_read(log: &Path, mode: &str) -> Output {
    let script = repo_root().join("tests/python/decode_mcap.py");
    python()
        .arg(script)
        .arg(log)
        .arg(mode)
        .output()
        .expect("the tests' Python runs")
}

/// Both Python readers decode `log`, and see `topic` in it.
fn python_reads(log: &Path, topic: &str) {
    for mode in ["seeking", "streaming"] {
        let res = python_read(log, mode);
        let stdout = String::from_utf8_lossy(&res.stdout);
        assert!(res.status.success(), "{mode}: {}", String::from_utf8_lossy(&res.stderr));
        assert!(stdout.contains(&format!("\"{topic}\"")), "{mode}: no {topic}: {stdout}");
    }
}

/// `cosim run string` to `out` until stopped.
fn endless(out: &Path) -> std::process::Child {
    use std::os::unix::process::CommandExt;
    cosim()
        .args(run_args("string", out, &["time.t_end=100000"]))
        .process_group(0)
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Wait until `path` holds at least `bytes`.
fn wait_for_bytes(path: &Path, bytes: u64) {
    let start = Instant::now();
    while std::fs::metadata(path).map_or(0, |m| m.len()) < bytes {
        assert!(
            start.elapsed() < Duration::from_secs(20),
            "{} never grew",
            path.display()
        );
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Run `cosim` with `args` to its end: its output, and the run left nothing behind.
fn cosim_output(args: &[&str]) -> Output {
    let run = cosim()
        .args(args)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let pid = run.id();
    let out = run.wait_with_output().unwrap();
    assert_eq!(
        run_leftovers(pid),
        Vec::<String>::new(),
        "cosim {args:?} left these behind"
    );
    out
}

fn signal(pid: u32, sig: &str) {
    assert!(Command::new("kill")
        .args([sig, &pid.to_string()])
        .status()
        .unwrap()
        .success());
}

#[test]
fn a_second_run_on_the_same_out_is_refused_and_the_first_log_stays_whole() {
    let out = out_file("owned");
    let first = endless(&out);
    wait_for_bytes(&out, 1);
    let second = cosim_output(&run_args("string", &out, &["time.t_end=0.01"]));
    let stderr = String::from_utf8_lossy(&second.stderr);
    assert_eq!(second.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("another run is writing this log") && stderr.contains(out.to_str().unwrap()),
        "{stderr}"
    );
    // The first run goes on writing: its log grows past what it held when the second came.
    let held = std::fs::metadata(&out).unwrap().len();
    wait_for_bytes(&out, held + 1);
    let pid = first.id();
    signal(pid, "-INT");
    let end = first.wait_with_output().unwrap();
    assert_eq!(run_leftovers(pid), Vec::<String>::new());
    assert_eq!(end.status.code(), Some(130), "{}", String::from_utf8_lossy(&end.stderr));
    python_reads(&out, "/run/summary");
    assert!(
        mcap::Summary::read(&std::fs::read(&out).unwrap()).unwrap().is_some(),
        "the first log has its summary"
    );
    // Free again once the first run is over; a run to its end says it was not stopped.
    assert!(cosim_output(&run_args("string", &out, &["time.t_end=0.02"]))
        .status
        .success());
    let summary = decode::<RunSummaryMsg>(&out, "/run/summary");
    assert_eq!(summary.len(), 1);
    assert!(
        !summary[0].interrupted && summary[0].stopped_by.is_empty(),
        "{:?}",
        summary[0]
    );
    assert_eq!((summary[0].steps, summary[0].steps_planned), (20, 20));
}

/// A tmpfs of `size` mounted at `dir` for as long as it lives (root only; `None` where it
/// cannot be mounted).
struct SmallDisk<'a>(&'a Path);

impl<'a> SmallDisk<'a> {
    fn mount(dir: &'a Path, size: &str) -> Option<Self> {
        std::fs::create_dir_all(dir).unwrap();
        let ok = Command::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success());
        ok.then_some(Self(dir))
    }
}

impl Drop for SmallDisk<'_> {
    fn drop(&mut self) {
        let _ = Command::new("umount").arg(self.0).status();
        let _ = std::fs::remove_dir(self.0);
    }
}

#[test]
fn a_full_disk_stops_the_run_and_leaves_a_log_the_readers_read() {
    // A device that is always full: every write fails with ENOSPC.
    let full = cosim_output(&run_args("string", Path::new("/dev/full"), &["time.t_end=2"]));
    let stderr = String::from_utf8_lossy(&full.stderr);
    assert_eq!(full.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains("/dev/full") && stderr.contains("No space left on device"),
        "{stderr}"
    );

    // A filesystem that fills up mid-run.
    let dir = scratch().join("small-disk");
    let Some(_disk) = SmallDisk::mount(&dir, "2m") else {
        eprintln!("note: cannot mount a tmpfs here (not root?): the full filesystem case is not run");
        return;
    };
    let out = dir.join("full.mcap");
    let run = endless(&out);
    let pid = run.id();
    let end = run.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&end.stderr);
    assert_eq!(end.status.code(), Some(1), "{stderr}");
    assert!(
        stderr.contains(out.to_str().unwrap()) && stderr.contains("No space left on device"),
        "{stderr}"
    );
    assert!(
        stderr.contains("readable up to its last complete chunk, with a valid end"),
        "{stderr}"
    );
    python_reads(&out, "/membrane/state");
    let steps = decode::<MembraneStateMsg>(&out, "/membrane/state");
    assert!(steps.len() > 10, "{} states kept", steps.len());
    assert_eq!(run_leftovers(pid), Vec::<String>::new());
}

#[test]
fn a_damaged_log_is_refused_by_every_reader_naming_the_byte() {
    let out = out_file("whole");
    run_ok(&run_args("string", &out, &["time.t_end=0.5"]));
    let mut bytes = std::fs::read(&out).unwrap();
    let summary = mcap::Summary::read(&bytes).unwrap().expect("a summary");
    let chunk = summary
        .chunk_indexes
        .iter()
        .max_by_key(|c| c.compressed_size)
        .expect("a chunk");
    // The middle of its compressed data, past the record's header.
    let at = (chunk.chunk_start_offset + chunk.chunk_length / 2) as usize;
    bytes[at] ^= 0x5a;
    bytes[at + 1] ^= 0xa5;
    let damaged = out_file("damaged");
    std::fs::write(&damaged, &bytes).unwrap();
    let name = damaged.to_str().unwrap();
    let expected = format!("{name}: damaged at byte {}: chunk", chunk.chunk_start_offset);
    let png = out_file("damaged").with_extension("png");
    for args in [
        vec!["render", name, "--out", png.to_str().unwrap()],
        vec!["replay", name, "--role", "membrane"],
    ] {
        let res = cosim_output(&args);
        let stderr = String::from_utf8_lossy(&res.stderr);
        assert_eq!(res.status.code(), Some(2), "{args:?}: {stderr}");
        assert!(stderr.contains(&expected), "{args:?}: {stderr}");
    }
    assert!(!png.exists(), "no picture of a damaged log");
    for mode in ["seeking", "streaming"] {
        let res = python_read(&damaged, mode);
        assert_eq!(res.status.code(), Some(1), "{mode}: Python read a damaged log");
        // The chunk's CRC, or zstd's own check of the frame.
        let stderr = String::from_utf8_lossy(&res.stderr);
        assert!(stderr.contains("CRC") || stderr.contains("corrupt"), "{mode}: {stderr}");
    }
    // The log as written renders.
    run_ok(&[
        "render",
        out.to_str().unwrap(),
        "--out",
        out.with_extension("png").to_str().unwrap(),
    ]);
}

#[test]
fn a_killed_run_leaves_its_log_in_place_and_cosim_repair_ends_it() {
    let out = out_file("killed");
    let run = endless(&out);
    let pid = run.id();
    wait_for_bytes(&out, 100_000);
    // A log being written: read up to its last complete chunk; not repaired under the run.
    let png = out.with_extension("png");
    let live = cosim_output(&["render", out.to_str().unwrap(), "--out", png.to_str().unwrap()]);
    assert!(live.status.success(), "{}", String::from_utf8_lossy(&live.stderr));
    let busy = cosim_output(&["repair", out.to_str().unwrap()]);
    let stderr = String::from_utf8_lossy(&busy.stderr);
    assert_eq!(busy.status.code(), Some(1), "{stderr}");
    assert!(stderr.contains("another run is writing this log"), "{stderr}");
    signal(pid, "-KILL");
    let _ = run.wait_with_output().unwrap();
    // Torn where the kill cut it: the seeking Python reader cannot use it as it is.
    assert!(
        !python_read(&out, "seeking").status.success(),
        "a torn log read as whole"
    );
    let torn = std::fs::read(&out).unwrap();
    let repaired = cosim_output(&["repair", out.to_str().unwrap()]);
    let stdout = String::from_utf8_lossy(&repaired.stdout);
    assert!(
        repaired.status.success() && stdout.contains("ended after its last complete record"),
        "{stdout}"
    );
    python_reads(&out, "/membrane/state");
    // What was complete is kept: every state the torn log streamed.
    let kept = std::fs::read(&out).unwrap();
    assert!(kept.len() > torn.len() / 2 && kept[..kept.len() - 50] == torn[..kept.len() - 50]);
    let again = cosim_output(&["repair", out.to_str().unwrap()]);
    assert!(String::from_utf8_lossy(&again.stdout).contains("complete already"));
    // The kernel dropped the lock with the process: the next run takes the file, and removes
    // what the killed one could not.
    assert!(cosim_output(&run_args("string", &out, &["time.t_end=0.01"]))
        .status
        .success());
    assert_eq!(run_leftovers(pid), Vec::<String>::new());
}
