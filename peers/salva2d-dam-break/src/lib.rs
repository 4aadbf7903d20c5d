//! The dam break (Martin & Moyce's column) in salva2d 0.11 (DFSPH) and in this project's `mps`,
//! each run as a child process in alternating rounds: CPU seconds to T* = 3.33 against the
//! RMS surge-front error, on the same lattice, with the same front definition.
//!
//! [`scene`] the case both run; [`salva`] the peer's run; [`ours`] the `cosim` run and its log;
//! [`child`] a child's CPU and wall time; [`rounds`] the alternation; [`report`] the table
//! and the CSV; [`cli`] the command line.

pub mod child;
pub mod cli;
pub mod ours;
pub mod report;
pub mod rounds;
pub mod salva;
pub mod scene;

/// What stopped the benchmark.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An argument or a file the user gave is wrong.
    #[error("{0}")]
    BadInput(String),
    /// A run failed, or its output could not be read.
    #[error("{0}")]
    RunFailed(String),
}

impl Error {
    /// 2 for bad input, 1 for a failed run (as `cosim` exits).
    pub fn exit_code(&self) -> i32 {
        match self {
            Error::BadInput(_) => 2,
            Error::RunFailed(_) => 1,
        }
    }
}
