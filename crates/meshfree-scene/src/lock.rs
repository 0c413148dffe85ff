//! The output folder's lock: `DIR/.lock`, holding the process id, while a run writes `DIR`.

use crate::error::SceneError;
use std::path::{Path, PathBuf};

/// `DIR/.lock` while a run writes `DIR`.
pub(crate) struct OutputLock {
    path: PathBuf,
}

impl OutputLock {
    pub(crate) fn acquire(dir: &Path) -> Result<Self, SceneError> {
        let path = dir.join(".lock");
        // pid 0: a lock being written this instant by another run, or unreadable.
        let locked = |pid: u32| SceneError::Locked {
            dir: dir.display().to_string(),
            pid,
        };
        // A second try after taking over a stale lock.
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut file) => {
                    use std::io::Write;
                    write!(file, "{}", std::process::id()).map_err(|e| SceneError::io(&path, e))?;
                    return Ok(Self { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let pid = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|t| t.trim().parse::<u32>().ok());
                    match pid {
                        // A lock whose process is gone (killed, crashed) is taken over.
                        Some(pid) if !process_alive(pid) => {
                            let _ = std::fs::remove_file(&path);
                        }
                        other => return Err(locked(other.unwrap_or(0))),
                    }
                }
                Err(e) => return Err(SceneError::io(&path, e)),
            }
        }
        Err(locked(0))
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

/// Whether process `pid` exists: `/proc/PID` on Linux; elsewhere every lock counts as held.
fn process_alive(pid: u32) -> bool {
    if Path::new("/proc/self").exists() {
        Path::new(&format!("/proc/{pid}")).exists()
    } else {
        true
    }
}
