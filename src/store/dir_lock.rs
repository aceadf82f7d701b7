//! One process at a time serves a data directory: the embedded store holds an exclusive
//! lock on `gnrad.lock` in it while it is open. The kernel drops the lock when the
//! process ends, however it ends, so a crashed node's successor is not kept out.

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, Write};
use std::path::Path;

use super::StoreError;

/// The lock file's name in the data directory; it holds the locking process's id.
pub const LOCK_FILE: &str = "gnrad.lock";

/// The held lock; dropping it releases the directory.
#[derive(Debug)]
pub struct DirLock {
    _file: File,
}

impl DirLock {
    /// Locks `dir`, or says which process serves it. On a filesystem without locks the
    /// store opens unlocked, with a warning.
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
                // The process id is only for the message another process prints: a full
                // disk may refuse it, and that is fine.
                let _ = file.set_len(0).and_then(|()| writeln!(file, "{}", std::process::id()));
                Ok(Some(DirLock { _file: file }))
            }
            Err(TryLockError::WouldBlock) => {
                let mut pid = String::new();
                let _ = file.rewind().and_then(|()| file.read_to_string(&mut pid));
                let pid = pid.trim();
                let by = if pid.is_empty() { String::new() } else { format!(" (pid {pid})") };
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

    #[test]
    fn a_locked_directory_names_its_process_and_is_free_once_released() {
        let dir = std::env::temp_dir().join(format!("gnrad-lock-{}", uuid::Uuid::new_v4()));
        std::fs::create_dir_all(&dir).unwrap();
        let held = DirLock::acquire(&dir).unwrap();
        assert!(held.is_some(), "this filesystem has locks");
        let Err(StoreError::InUse(message)) = DirLock::acquire(&dir) else { panic!("locked twice") };
        assert!(message.contains(&format!("(pid {})", std::process::id())), "{message}");
        assert!(message.contains("another --data directory"), "{message}");
        drop(held);
        assert!(DirLock::acquire(&dir).unwrap().is_some());
        let _ = std::fs::remove_dir_all(dir);
    }
}
