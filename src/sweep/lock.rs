//! `DIR/sweep.lock`: one sweep at a time writes into a directory.
//!
//! The lock file is created exclusively (`create_new`) and holds the owner's process id. A
//! second sweep into the same directory is refused while that process lives. A lock left by a
//! killed sweep (kill -9 skips the removal on drop) is stale: where `/proc` exists, a lock
//! whose process is gone, or is not a rodload, is taken over with a note on stderr.

use std::io::Write as _;
use std::path::{Path, PathBuf};

/// Holds `DIR/sweep.lock` until dropped.
#[derive(Debug)]
pub struct DirLock {
    path: PathBuf,
}

/// Whether process `pid` is alive and a rodload (None: cannot tell on this system).
fn rodload_alive(pid: u32) -> Option<bool> {
    if !Path::new("/proc/self").exists() {
        return None;
    }
    let cmdline = std::fs::read(format!("/proc/{pid}/cmdline"));
    Some(cmdline.is_ok_and(|c| String::from_utf8_lossy(&c).contains("rodload")))
}

impl DirLock {
    /// Take the lock of `dir`, or say who holds it.
    pub fn acquire(dir: &Path) -> anyhow::Result<Self> {
        let path = dir.join("sweep.lock");
        for _ in 0..2 {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut f) => {
                    writeln!(f, "{}", std::process::id())
                        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
                    return Ok(Self { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let text = std::fs::read_to_string(&path).unwrap_or_default();
                    let pid = text.trim().parse::<u32>().ok();
                    match pid.map(rodload_alive) {
                        Some(Some(false)) => {
                            eprintln!(
                                "note: {} was left by process {} (no longer running, e.g. killed); taking it over",
                                path.display(),
                                text.trim()
                            );
                            std::fs::remove_file(&path)
                                .map_err(|e| anyhow::anyhow!("cannot remove the stale {}: {e}", path.display()))?;
                        }
                        _ => anyhow::bail!(
                            "another sweep (process {}) is writing into {}: wait for it to finish, or choose \
                             another --out (if no sweep runs there, remove {})",
                            pid.map_or("unknown".into(), |p| p.to_string()),
                            dir.display(),
                            path.display()
                        ),
                    }
                }
                Err(e) => anyhow::bail!("cannot create {}: {e}", path.display()),
            }
        }
        anyhow::bail!("cannot take {}: it keeps reappearing (another sweep starting?)", path.display())
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_lock_is_refused_and_a_stale_one_taken_over() {
        let dir = std::env::temp_dir().join(format!("rodload-lock-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let first = DirLock::acquire(&dir).unwrap();
        // The test binary's own command line holds "rodload" (rodload-<hash>).
        let e = DirLock::acquire(&dir).unwrap_err().to_string();
        assert!(e.contains("another sweep") && e.contains(&std::process::id().to_string()), "{e}");
        drop(first);
        assert!(!dir.join("sweep.lock").exists());
        // A lock of a process that is not running: pid 4194304 is above Linux's pid_max limit.
        std::fs::write(dir.join("sweep.lock"), "4194304\n").unwrap();
        if Path::new("/proc/self").exists() {
            let again = DirLock::acquire(&dir).unwrap();
            drop(again);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }
}
