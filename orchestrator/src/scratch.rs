//! A folder in the system's temporary directory that lives as long as its owner: the run's
//! resolved scene, a benchmark's logs. It is removed on drop, so every exit path that unwinds
//! (an error, the end of the run) leaves nothing behind; the folders of a process that was
//! killed outright (SIGKILL) are removed by the next run ([`reclaim_stale`]).

use crate::Error;
use std::path::PathBuf;

pub struct TempDir(PathBuf);

impl TempDir {
    /// `<temp>/cosim-<pid>-<name>`, created empty: the pid says whose it is.
    pub fn create(name: &str) -> Result<Self, Error> {
        let dir = std::env::temp_dir().join(format!("cosim-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(format!("{}: cannot create: {e}", dir.display())))?;
        Ok(Self(dir))
    }

    pub fn join(&self, name: &str) -> PathBuf {
        self.0.join(name)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// Remove the `cosim-<pid>-...` folders of processes that no longer exist (killed before
/// they could remove their own), as iceoryx2's dead-node cleanup does for shared memory.
/// A pid that is alive again (reused) keeps its folder: only the dead are certain.
pub fn reclaim_stale() {
    let Ok(entries) = std::fs::read_dir(std::env::temp_dir()) else {
        return;
    };
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some(pid) = name
            .strip_prefix("cosim-")
            .and_then(|rest| rest.split('-').next())
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if !std::path::Path::new(&format!("/proc/{pid}")).exists() && e.path().is_dir() {
            let _ = std::fs::remove_dir_all(e.path());
        }
    }
}
