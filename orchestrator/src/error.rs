//! What can go wrong, by kind, and the exit code each kind gives `cosim`: bad input 2, a run
//! (or a replay, a benchmark, a picture) that failed 1.

use std::fmt;
use std::path::{Path, PathBuf};

/// Exit code of bad input: a scene, a log or an argument.
pub const BAD_INPUT: u8 = 2;
/// Exit code of work that failed: a node died, a solver diverged, a timeout, a file.
pub const FAILED: u8 = 1;

/// A failure of a run, and the log it leaves (`None` if it failed before the log was made).
#[derive(Debug, Clone, PartialEq)]
pub struct Failure {
    pub message: String,
    pub log: Option<PathBuf>,
}

impl fmt::Display for Failure {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match &self.log {
            Some(log) => write!(
                f,
                "{} (the log up to there is in {})",
                self.message,
                log.display()
            ),
            None => f.write_str(&self.message),
        }
    }
}

/// Every error of the library. The message says what, where and (for bad input) which file
/// and key; [`Error::exit_code`] is the code `cosim` exits with.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A scene, a log or an argument is wrong: the message names the file, the key and the
    /// problem.
    #[error("{0}")]
    BadInput(String),
    /// A node process could not be started (its command, and why).
    #[error("{0}")]
    NodeStart(Failure),
    /// A node process ended (exited, was killed) while the run needed it.
    #[error("{0}")]
    NodeDied(Failure),
    /// A solver reported that it failed, with the step.
    #[error("{0}")]
    NodeFailed(Failure),
    /// A node did not answer, or did not exit, in time (`run.timeout`).
    #[error("{0}")]
    Timeout(Failure),
    /// A node answered out of protocol: the wrong reply, length or version.
    #[error("{0}")]
    Protocol(Failure),
    /// A node's state holds a value that is not finite (NaN, inf): the message names the
    /// node, the step, the quantity and where. Nothing non-finite is logged or coupled.
    #[error("{0}")]
    NonFinite(Failure),
    /// The coupling is unstable: the instability watch stopped it, or a load is not finite.
    #[error("{0}")]
    Unstable(Failure),
    /// Shared memory (iceoryx2) failed.
    #[error("{0}")]
    Ipc(Failure),
    /// A file could not be made, written or read: the log, the run's folder, a picture.
    #[error("{0}")]
    Io(Failure),
    /// A signal (SIGINT, SIGTERM, SIGHUP) stopped the run; the log is finished up to there.
    #[error("{failure}")]
    Interrupted { signal: i32, failure: Failure },
    /// Some of a benchmark's runs stopped; its table says why.
    #[error("{stopped} of the benchmark's {runs} runs stopped (their rows say why)")]
    BenchStopped { stopped: usize, runs: usize },
}

impl Error {
    /// The code `cosim` exits with: [`BAD_INPUT`] or [`FAILED`].
    pub fn exit_code(&self) -> u8 {
        match self {
            Error::BadInput(_) => BAD_INPUT,
            // As shells report a process a signal ended: 130 for SIGINT, 143 for SIGTERM.
            Error::Interrupted { signal, .. } => (128 + signal).clamp(0, 255) as u8,
            _ => FAILED,
        }
    }

    /// The message without the note on the log.
    pub fn message(&self) -> String {
        match self.failure() {
            Some(f) => f.message.clone(),
            None => self.to_string(),
        }
    }

    /// The log a failed run leaves, if it got as far as making one.
    pub fn log(&self) -> Option<&Path> {
        self.failure().and_then(|f| f.log.as_deref())
    }

    /// The same error, saying that the log up to it is in `log`.
    pub fn with_log(mut self, log: &Path) -> Self {
        if let Some(f) = self.failure_mut() {
            f.log = Some(log.to_path_buf());
        }
        self
    }
}

/// For every kind that is a run's [`Failure`]: a constructor from a message, with no log yet
/// (`Error::io(msg)`), and the access to its failure.
macro_rules! failure_kinds {
    ($($name:ident => $variant:ident,)*) => {
        impl Error {
            $(
                #[doc = concat!("An [`Error::", stringify!($variant), "`] with `message` and no log yet.")]
                pub fn $name(message: impl Into<String>) -> Self {
                    Error::$variant(Failure { message: message.into(), log: None })
                }
            )*

            fn failure(&self) -> Option<&Failure> {
                match self {
                    $(Error::$variant(f))|* => Some(f),
                    Error::Interrupted { failure, .. } => Some(failure),
                    Error::BadInput(_) | Error::BenchStopped { .. } => None,
                }
            }

            fn failure_mut(&mut self) -> Option<&mut Failure> {
                match self {
                    $(Error::$variant(f))|* => Some(f),
                    Error::Interrupted { failure, .. } => Some(failure),
                    Error::BadInput(_) | Error::BenchStopped { .. } => None,
                }
            }
        }
    };
}

failure_kinds! {
    node_start => NodeStart,
    node_died => NodeDied,
    node_failed => NodeFailed,
    timeout => Timeout,
    protocol => Protocol,
    unstable => Unstable,
    non_finite => NonFinite,
    ipc => Ipc,
    io => Io,
}

impl Error {
    /// A [`Error::BadInput`] with `message`.
    pub fn bad_input(message: impl Into<String>) -> Self {
        Error::BadInput(message.into())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_input_exits_2_and_failures_1_with_the_log_named() {
        assert_eq!(Error::bad_input("scene.toml: key `a`: no").exit_code(), 2);
        let e = Error::node_died("the membrane node (pid 7) was killed by signal 9");
        assert_eq!(e.exit_code(), 1);
        assert_eq!(e.to_string(), "the membrane node (pid 7) was killed by signal 9");
        let e = e.with_log(Path::new("run.mcap"));
        assert_eq!(
            e.to_string(),
            "the membrane node (pid 7) was killed by signal 9 (the log up to there is in run.mcap)"
        );
        assert_eq!(e.message(), "the membrane node (pid 7) was killed by signal 9");
        assert_eq!(e.log(), Some(Path::new("run.mcap")));
        assert_eq!(Error::BenchStopped { stopped: 1, runs: 4 }.exit_code(), 1);
    }
}
