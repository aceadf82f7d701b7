//! Writes on a full disk. A write that fails for want of space is tried once more after
//! a checkpoint: the write-ahead log then starts over in the space it already has, and a
//! deleted job's pages, on SQLite's freelist, take new data without the file growing. A
//! delete or an eviction may then also give up the [`DiskReserve`], so space can always
//! be freed through the API; the reserve is topped up again after.
//!
//! What a full disk leaves for the reserve to cover is the database growth the last
//! checkpoint could not make: the log is checkpointed once it holds a quarter of the
//! reserve, so that growth stays within it (unless one job's results exceed it).

use rusqlite::{Connection, Transaction, TransactionBehavior};

use super::super::disk_reserve::DiskReserve;
use super::{SqliteBackend, StoreError};

impl From<rusqlite::Error> for StoreError {
    fn from(e: rusqlite::Error) -> StoreError {
        if e.sqlite_error_code() == Some(rusqlite::ErrorCode::DiskFull) {
            return StoreError::DiskFull(e.to_string());
        }
        StoreError::Unavailable(e.to_string())
    }
}

impl SqliteBackend {
    /// Runs `f` in a write transaction. One that fails for want of disk space is tried
    /// again after a checkpoint; one that `frees_space` may then also give up the disk
    /// reserve for a last try.
    pub(super) fn write<T>(
        &self,
        frees_space: bool,
        f: impl Fn(&Transaction) -> Result<T, StoreError>,
    ) -> Result<T, StoreError> {
        let mut conn = self.lock();
        let mut result = transact(&mut conn, &f);
        if matches!(result, Err(StoreError::DiskFull(_))) {
            checkpoint(&conn);
            result = transact(&mut conn, &f);
        }
        if !frees_space {
            return result;
        }
        let reserve = self.reserve.as_ref();
        if matches!(result, Err(StoreError::DiskFull(_))) && reserve.is_some_and(DiskReserve::release) {
            checkpoint(&conn);
            result = transact(&mut conn, &f);
        }
        if let (Ok(_), Some(reserve)) = (&result, reserve) {
            reserve.top_up();
        }
        result
    }

    /// The database's pages, and how many of them are free (deleted jobs' space, which
    /// new data takes before the file grows).
    pub fn pages(&self) -> Result<(u64, u64), StoreError> {
        let conn = self.lock();
        let count: i64 = conn.query_row("PRAGMA page_count", [], |r| r.get(0))?;
        let free: i64 = conn.query_row("PRAGMA freelist_count", [], |r| r.get(0))?;
        Ok((count as u64, free as u64))
    }

    /// Caps the database at `pages` pages (SQLite's `max_page_count`): a disk full for
    /// this database alone, for tests.
    pub fn cap_pages(&self, pages: u64) -> Result<(), StoreError> {
        self.lock().query_row(&format!("PRAGMA max_page_count = {pages}"), [], |_| Ok(()))?;
        Ok(())
    }
}

/// Has the log checkpointed once it holds a quarter of `reserve_bytes` (SQLite's
/// default, 1000 pages, at most).
pub(super) fn checkpoint_within(conn: &Connection, reserve_bytes: u64) -> Result<(), StoreError> {
    let page: i64 = conn.query_row("PRAGMA page_size", [], |r| r.get(0))?;
    let pages = (reserve_bytes.min(i64::MAX as u64) as i64 / 4 / page.max(512)).clamp(16, 1000);
    conn.pragma_update(None, "wal_autocheckpoint", pages)?;
    Ok(())
}

fn transact<T>(conn: &mut Connection, f: &impl Fn(&Transaction) -> Result<T, StoreError>) -> Result<T, StoreError> {
    let tx = conn.transaction_with_behavior(TransactionBehavior::Immediate)?;
    let value = f(&tx)?;
    tx.commit()?;
    Ok(value)
}

/// Copies the log into the database, so the next write starts the log over; on a full
/// disk this may fail, and the write after it says so.
fn checkpoint(conn: &Connection) {
    let _ = conn.query_row("PRAGMA wal_checkpoint(PASSIVE)", [], |_| Ok(()));
}
