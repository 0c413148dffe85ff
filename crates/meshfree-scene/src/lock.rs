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

/// Whether process `pid` runs: `/proc/PID` on Linux, a zombie (killed, not yet reaped: a rank
/// that mpirun killed, in a container whose first process reaps nothing) counting as gone;
/// elsewhere every lock counts as held.
fn process_alive(pid: u32) -> bool {
    if !Path::new("/proc/self").exists() {
        return true;
    }
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // `pid (name) state …`: the state follows the name's closing parenthesis.
        Ok(stat) => !stat
            .rsplit_once(')')
            .is_some_and(|(_, rest)| matches!(rest.trim_start().chars().next(), Some('Z' | 'X'))),
        Err(_) => Path::new(&format!("/proc/{pid}")).exists(),
    }
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    /// A run killed and not yet reaped (a zombie) holds no lock; a live one does.
    #[test]
    fn a_lock_of_a_killed_unreaped_process_is_taken_over() {
        let dir = std::env::temp_dir().join(format!("meshfree-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let lock = dir.join(".lock");
        // Not waited for: once it exits, it stays a zombie of this process.
        let child = std::process::Command::new("true").spawn().unwrap();
        let pid = child.id();
        let stat = format!("/proc/{pid}/stat");
        let started = std::time::Instant::now();
        while !std::fs::read_to_string(&stat).is_ok_and(|s| s.contains(") Z")) {
            assert!(started.elapsed().as_secs() < 10, "the child never exited");
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        std::fs::write(&lock, pid.to_string()).unwrap();
        assert!(
            OutputLock::acquire(&dir).is_ok(),
            "a zombie's lock is stale"
        );
        std::fs::write(&lock, std::process::id().to_string()).unwrap();
        assert!(matches!(
            OutputLock::acquire(&dir),
            Err(SceneError::Locked { .. })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
        drop(child);
    }
}
