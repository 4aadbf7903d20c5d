//! Starting node processes and watching them.
//!
//! A node is a child OS process: either this binary (`cosim node <role>`) or any command the
//! scene names. Its stderr is kept (the last lines) so that a crash can be reported with what
//! the node said; a node that outlives its handle is killed.

use crate::Error;
use std::collections::VecDeque;
use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

const KEPT_LINES: usize = 20;

pub struct NodeProcess {
    pub role: String,
    /// The command line, for messages.
    pub command: String,
    child: Child,
    status: Option<ExitStatus>,
    stderr: Arc<Mutex<VecDeque<String>>>,
}

impl NodeProcess {
    /// Start the node for `role`: `command` from the scene, or the built-in node, which
    /// `program` runs as `PROGRAM node ROLE` (`None`: this executable, the `cosim` binary).
    pub fn spawn(
        role: &str,
        command: &[String],
        program: Option<&Path>,
        run: &str,
        scene_file: &Path,
    ) -> Result<Self, Error> {
        let (program, mut args) = match command.split_first() {
            Some((p, rest)) => (p.into(), rest.to_vec()),
            None => (built_in(program)?, vec!["node".to_string(), role.to_string()]),
        };
        args.extend([
            "--run".into(),
            run.into(),
            "--role".into(),
            role.into(),
            "--scene".into(),
        ]);
        args.push(scene_file.display().to_string());
        let shown = format!("{} {}", Path::new(&program).display(), args.join(" "));
        let mut child = Command::new(&program)
            .args(&args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|e| Error::node_start(format!("cannot start the {role} node `{shown}`: {e}")))?;
        let stderr = Arc::new(Mutex::new(VecDeque::new()));
        if let Some(pipe) = child.stderr.take() {
            let sink = Arc::clone(&stderr);
            std::thread::spawn(move || {
                for line in BufReader::new(pipe).lines().map_while(Result::ok) {
                    let mut q = sink.lock().unwrap_or_else(|p| p.into_inner());
                    if q.len() == KEPT_LINES {
                        q.pop_front();
                    }
                    q.push_back(line);
                }
            });
        }
        Ok(Self {
            role: role.into(),
            command: shown,
            child,
            status: None,
            stderr,
        })
    }

    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Ok while the process runs; once it has exited, a message naming it and how it ended
    /// (what the transport's waits report as their peer gone).
    pub fn check(&mut self) -> Result<(), String> {
        if self.status.is_none() {
            match self.child.try_wait() {
                Ok(None) => return Ok(()),
                Ok(Some(s)) => self.status = Some(s),
                Err(e) => return Err(format!("cannot watch the {} node (pid {}): {e}", self.role, self.pid())),
            }
        }
        Err(self.death_message())
    }

    fn death_message(&self) -> String {
        use std::os::unix::process::ExitStatusExt;
        let how = match self.status {
            Some(s) => match (s.code(), s.signal()) {
                (Some(c), _) => format!("exited with code {c}"),
                (None, Some(sig)) => format!("was killed by signal {sig}"),
                _ => "ended".into(),
            },
            None => "is running".into(),
        };
        let said = self.last_words();
        let said = if said.is_empty() {
            String::new()
        } else {
            format!("; it said: {said}")
        };
        format!(
            "the {} node (pid {}, `{}`) {how}{said}",
            self.role,
            self.pid(),
            self.command
        )
    }

    /// The node's last stderr lines, joined.
    pub fn last_words(&self) -> String {
        let q = self.stderr.lock().unwrap_or_else(|p| p.into_inner());
        q.iter().cloned().collect::<Vec<_>>().join(" | ")
    }

    /// Wait up to `timeout` for the process to exit by itself; kill it after that.
    pub fn wait_exit(&mut self, timeout: Duration) -> Result<ExitStatus, Error> {
        let start = Instant::now();
        loop {
            match self.child.try_wait() {
                Ok(Some(s)) => {
                    self.status = Some(s);
                    return Ok(s);
                }
                Ok(None) if start.elapsed() < timeout => std::thread::sleep(Duration::from_millis(2)),
                Ok(None) => {
                    self.kill();
                    return Err(Error::timeout(format!(
                        "the {} node (pid {}) did not exit within {:.1} s and was killed",
                        self.role,
                        self.pid(),
                        timeout.as_secs_f64()
                    )));
                }
                Err(e) => return Err(Error::node_died(format!("cannot wait for the {} node: {e}", self.role))),
            }
        }
    }

    pub fn kill(&mut self) {
        if self.status.is_none() {
            let _ = self.child.kill();
            self.status = self.child.wait().ok();
        }
    }
}

/// The program of the built-in nodes: `program`, or this executable.
fn built_in(program: Option<&Path>) -> Result<PathBuf, Error> {
    match program {
        Some(p) => Ok(p.to_path_buf()),
        None => std::env::current_exe().map_err(|e| Error::node_start(format!("cannot locate the cosim binary: {e}"))),
    }
}

impl Drop for NodeProcess {
    fn drop(&mut self) {
        self.kill();
    }
}
