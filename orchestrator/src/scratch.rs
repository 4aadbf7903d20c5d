//! A folder in the system's temporary directory that lives as long as its owner: the run's
//! resolved scene, a benchmark's logs. It is removed on drop, so every exit path that unwinds
//! (an error, the end of the run) leaves nothing behind.

use std::path::PathBuf;

pub struct TempDir(PathBuf);

impl TempDir {
    /// `<temp>/cosim-<name>`, created empty.
    pub fn create(name: &str) -> Result<Self, String> {
        let dir = std::env::temp_dir().join(format!("cosim-{name}"));
        std::fs::create_dir_all(&dir).map_err(|e| format!("{}: cannot create: {e}", dir.display()))?;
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
