//! The readiness probe's answer: whether the store can take and run jobs now, and if
//! not, why ([`Unready`]), plus the free-space check the embedded store makes before its
//! write probe.
//!
//! A probe is a real committed write (each backend upserts this node's row in a small
//! table), so it fails on what a job's writes would fail on: a database that is away,
//! read-only, locked by another process or damaged. A full disk does not always fail a
//! small write (SQLite may rewrite pages its WAL already holds), so the embedded store
//! also asks the filesystem how much space is left.

use std::path::Path;

/// Below this much free space on the data directory's filesystem, the embedded store
/// reports the disk full: a job's frames and outputs could not be stored.
pub const MIN_FREE_BYTES: u64 = 16 << 20;

/// Why the store cannot take and run jobs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum UnreadyReason {
    /// The database does not answer (PostgreSQL away, a lock held by another process).
    StoreUnavailable,
    /// No space left for the store's writes.
    DiskFull,
    /// The database answers but refuses writes (a read-only file or server).
    ReadOnly,
    /// The database reports its file damaged.
    Corrupt,
}

impl UnreadyReason {
    /// The stable code `/readyz` reports.
    pub fn code(self) -> &'static str {
        match self {
            UnreadyReason::StoreUnavailable => "store_unavailable",
            UnreadyReason::DiskFull => "disk_full",
            UnreadyReason::ReadOnly => "store_read_only",
            UnreadyReason::Corrupt => "store_corrupt",
        }
    }
}

/// What a failed probe found.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{detail}")]
pub struct Unready {
    pub reason: UnreadyReason,
    /// For people: what failed, in the store's words.
    pub detail: String,
}

impl Unready {
    pub fn new(reason: UnreadyReason, detail: impl Into<String>) -> Unready {
        Unready { reason, detail: detail.into() }
    }
}

/// `DiskFull` when the filesystem holding `dir` has less than [`MIN_FREE_BYTES`] free for
/// unprivileged writers; a filesystem that cannot say is not held against the store.
pub fn check_free_space(dir: &Path) -> Result<(), Unready> {
    match super::filesystem::space(dir).map(|space| space.available) {
        Some(free) => enough_space(free, dir),
        None => Ok(()),
    }
}

fn enough_space(free: u64, dir: &Path) -> Result<(), Unready> {
    if free >= MIN_FREE_BYTES {
        return Ok(());
    }
    Err(Unready::new(
        UnreadyReason::DiskFull,
        format!(
            "{} KiB free on the filesystem of {}; the store needs at least {} MiB to keep jobs' frames and outputs",
            free >> 10,
            dir.display(),
            MIN_FREE_BYTES >> 20
        ),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn too_little_free_space_is_a_full_disk() {
        let dir = Path::new("/data");
        assert_eq!(enough_space(MIN_FREE_BYTES, dir), Ok(()));
        let full = enough_space(MIN_FREE_BYTES - 1, dir).unwrap_err();
        assert_eq!(full.reason, UnreadyReason::DiskFull);
        assert!(full.detail.contains("/data"), "{}", full.detail);
        assert_eq!(full.reason.code(), "disk_full");
    }
}
