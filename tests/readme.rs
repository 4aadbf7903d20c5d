//! Every command the README shows in its `sh` blocks runs as shown: in order, in a fresh
//! folder (a later command may read what an earlier one wrote), through `bash` with this
//! build's `cosim` and the tests' Python (with the node SDK) on PATH. Runs get a short
//! `time.t_end` and benchmarks their smallest setting, appended to the command as written;
//! each must exit 0. The README's Python node is the one in examples/python/.

use std::path::Path;
use std::process::Command;

mod common;
use common::*;

/// What is appended to a README command so that the suite stays short. `None`: a command
/// this test does not know how to shorten (so a new one cannot slip through untried).
fn shortened(cmd: &str) -> Option<String> {
    let words: Vec<&str> = cmd.split_whitespace().collect();
    let extra = match words.as_slice() {
        ["cosim", "run", ..] => "--set time.t_end=0.1",
        ["cosim", "bench", "membrane", ..] => "--steps 1",
        ["cosim", "bench", "fluid", ..] => "--resolutions 10",
        ["cosim", "bench", "coupling", ..] => "--t-end 0.02",
        ["cosim", "bench", "pump", ..] => "--t-end 0.1",
        ["cosim", "bench", "droplet"] => "",
        ["cosim", "scenes" | "validate" | "render" | "replay" | "resume" | "repair", ..] => "",
        // It serves until stopped: stopped as Ctrl-C stops it.
        ["cosim", "serve", ..] => return Some(format!("timeout --preserve-status -s INT 3 {cmd}")),
        // --list, --print, --dry-run and --plan run no point.
        ["cosim", "study", ..] if ["--list", "--print", "--dry-run", "--plan"].iter().any(|f| words.contains(f)) => "",
        [exe, ..] if exe.ends_with("/ppe_bound") => "",
        _ => return None,
    };
    Some(format!("{cmd} {extra}"))
}

/// The README's shell commands, comments cut, `cargo run` spelled as the binaries it runs
/// (the test must not start a second cargo inside the first); the test command itself and
/// the PATH line (the test sets PATH) are left out.
fn readme_commands(examples: &Path) -> Vec<String> {
    let readme = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap();
    let mut out = Vec::new();
    let mut in_sh = false;
    for line in readme.lines() {
        match line.trim() {
            "```sh" => in_sh = true,
            "```" => in_sh = false,
            l if in_sh && !l.is_empty() => {
                let cmd = l.split(" # ").next().unwrap_or(l).trim();
                if cmd.starts_with("cargo test") || cmd.starts_with("export PATH=") {
                    continue;
                }
                let cmd = match cmd.strip_prefix("cargo run --release --example ") {
                    Some(rest) => {
                        let (name, args) = rest.split_once(" -- ").unwrap_or((rest, ""));
                        format!("{} {args}", examples.join(name.trim()).display())
                    }
                    None => cmd.replacen("cargo run --release --", "cosim", 1),
                };
                out.push(cmd.trim().to_string());
            }
            _ => {}
        }
    }
    out
}

#[test]
fn every_readme_command_runs_as_shown() {
    let bin = Path::new(env!("CARGO_BIN_EXE_cosim")).parent().unwrap().to_path_buf();
    let examples = bin.join("examples");
    let work = scratch().join("readme");
    std::fs::create_dir_all(&work).unwrap();
    // Commands name the repository's examples/ as from its root, and run `python3` with the
    // SDK installed: the tests' environment, first on PATH.
    std::os::unix::fs::symlink(repo_root().join("examples"), work.join("examples")).unwrap();
    let python_bin = python_exe().parent().unwrap().to_path_buf();
    let path = format!(
        "{}:{}:{}",
        bin.display(),
        python_bin.display(),
        std::env::var("PATH").unwrap_or_default()
    );
    let temp_before = cosim_temp_entries();
    let commands = readme_commands(&examples);
    assert!(commands.len() >= 15, "too few README commands found: {commands:?}");
    assert!(commands[0] == "cosim run", "the main command: {:?}", commands[0]);
    for cmd in commands {
        let line = shortened(&cmd).unwrap_or_else(|| panic!("README command `{cmd}`: this test cannot shorten it"));
        let out = Command::new("bash")
            .args(["-c", &line])
            .current_dir(&work)
            .env("PATH", &path)
            .env("IOX2_LOG_LEVEL", "Error")
            .output()
            .expect("bash runs");
        let stderr = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "README command `{line}` failed ({}): {stderr}", out.status);
        assert!(!stderr.contains("panicked"), "`{line}`: {stderr}");
        let left: Vec<String> = cosim_temp_entries().difference(&temp_before).cloned().collect();
        assert!(left.is_empty(), "`{line}` left {left:?} in the temporary directory");
    }
}

#[test]
fn the_readme_shows_the_python_node_as_it_is_in_examples() {
    let readme = std::fs::read_to_string(repo_root().join("README.md")).unwrap();
    let node = std::fs::read_to_string(repo_root().join("examples/python/membrane_leapfrog.py")).unwrap();
    assert!(
        readme.contains(&format!("```python\n{node}```")),
        "README.md's Python node differs from examples/python/membrane_leapfrog.py"
    );
}
