//! One process at a time serves a data directory: the embedded store holds an exclusive
//! lock on `gnrad.lock` in it while it is open. The kernel drops the lock when the
//! process ends, however it ends, so a crashed node's successor is not kept out. Within
//! one process the directory may be opened again (a test's server restarted on it while
//! the old one's last references go away).

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::Path;
use std::sync::OnceLock;

use super::StoreError;

/// The lock file's name in the data directory. It holds the locking process's id and a
/// token of that process (ids repeat across containers: each may be pid 1).
pub const LOCK_FILE: &str = "gnrad.lock";

/// The held lock; dropping it releases the directory.
#[derive(Debug)]
pub struct DirLock {
    _file: File,
}

/// A token of this process, random per start.
fn this_process() -> &'static str {
    static TOKEN: OnceLock<String> = OnceLock::new();
    TOKEN.get_or_init(|| uuid::Uuid::new_v4().simple().to_string())
}

impl DirLock {
    /// Locks `dir`, or says which process serves it. `None`: this process holds the
    /// lock already, or the filesystem has no locks (with a warning).
    pub fn acquire(dir: &Path) -> Result<Option<DirLock>, StoreError> {
        let path = dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| StoreError::Unavailable(format!("cannot open {}: {e}", path.display())))?;
        match file.try_lock() {
            Ok(()) => {
                // Only for the message another process prints: a full disk may refuse it.
                let holder = format!("{} {}\n", std::process::id(), this_process());
                let _ = file.set_len(0).and_then(|()| file.write_all(holder.as_bytes()));
                Ok(Some(DirLock { _file: file }))
            }
            Err(TryLockError::WouldBlock) => {
                let mut holder = String::new();
                let _ = file.rewind().and_then(|()| file.read_to_string(&mut holder));
                let mut words = holder.split_whitespace();
                let (pid, token) = (words.next(), words.next());
                if token == Some(this_process()) {
                    return Ok(None);
                }
                let by = pid.map_or_else(String::new, |pid| format!(" (pid {pid})"));
                Err(StoreError::InUse(format!(
                    "the data directory {} is in use by another gnrad process{by}; stop that process, or give this \
                     node another --data directory",
                    dir.display()
                )))
            }
            Err(TryLockError::Error(e)) => {
                tracing::warn!(
                    "cannot lock {} ({e}): nothing stops a second process from serving this data directory",
                    path.display()
                );
                Ok(None)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::Command;

    /// Whether another process can take the lock now (util-linux's `flock`), or `None`
    /// without that command.
    fn free_for_another_process(path: &Path) -> Option<bool> {
        let status = Command::new("flock").args(["--nonblock", "--exclusive"]).arg(path).arg("true").status().ok()?;
        Some(status.success())
    }

    #[test]
    fn a_locked_directory_is_refused_to_other_processes_and_free_once_released() {
        let dir = std::env::temp_dir().join(format!("gnrad-lock-{}", uuid::Uuid::new_v4()));
        std::fs::create_dir_all(&dir).unwrap();
        let held = DirLock::acquire(&dir).unwrap();
        assert!(held.is_some(), "this filesystem has locks");
        assert!(DirLock::acquire(&dir).unwrap().is_none(), "this process may open it again");
        let text = std::fs::read_to_string(dir.join(LOCK_FILE)).unwrap();
        assert!(text.starts_with(&format!("{} ", std::process::id())), "{text}");
        match free_for_another_process(&dir.join(LOCK_FILE)) {
            Some(free) => assert!(!free, "another process took the lock"),
            None => eprintln!("\n*** SKIPPED the other-process half: no `flock` command ***\n"),
        }
        // A process that is not this one holds it: refused, naming that process.
        std::fs::write(dir.join(LOCK_FILE), "4242 not-this-process\n").unwrap();
        let Err(StoreError::InUse(message)) = DirLock::acquire(&dir) else { panic!("locked twice") };
        assert!(message.contains("in use by another gnrad process (pid 4242)"), "{message}");
        assert!(message.contains("another --data directory"), "{message}");
        drop(held);
        if let Some(free) = free_for_another_process(&dir.join(LOCK_FILE)) {
            assert!(free, "released");
        }
        assert!(DirLock::acquire(&dir).unwrap().is_some());
        let _ = std::fs::remove_dir_all(dir);
    }
}
