//! SQLite's own check of the database file at start (`PRAGMA integrity_check`): a
//! damaged file is refused with what SQLite found and what to do, rather than accepted
//! and left to fail jobs one by one.
//!
//! The check reads every page: about 0.6 s for a store of 1,000 small jobs (150 MB) and
//! 6 s for 1,000 jobs with twenty 150 KB frames each (4 GB), with the file in the page
//! cache. `quick_check`, which skips comparing indexes with their tables, takes as long:
//! the time is in reading the pages.

use std::time::{Duration, Instant};

use rusqlite::{Connection, ErrorCode};

use super::data_dir::{DataDir, DATABASE, MARKER};
use super::StoreError;

/// The most problems quoted from the check.
const QUOTED_PROBLEMS: usize = 3;

/// Checks every page of the database: the structure of every b-tree, the records in
/// them, and that each index matches its table. Returns how long it took.
pub fn check(conn: &Connection, data: &DataDir) -> Result<Duration, StoreError> {
    let started = Instant::now();
    let found = integrity_check(conn);
    let problems = match found {
        Ok(rows) if rows.len() == 1 && rows[0] == "ok" => return Ok(started.elapsed()),
        Ok(rows) if rows.is_empty() => vec!["a problem it did not describe".to_string()],
        Ok(rows) => rows,
        Err(rusqlite::Error::SqliteFailure(e, message))
            if matches!(e.code, ErrorCode::DatabaseCorrupt | ErrorCode::NotADatabase) =>
        {
            vec![message.unwrap_or_else(|| e.to_string())]
        }
        Err(e) => return Err(StoreError::Unavailable(format!("cannot check {}: {e}", data.database().display()))),
    };
    Err(damaged(data, &problems))
}

/// The check's rows, as lines of one message (a row may hold several lines, the first
/// naming the database).
fn integrity_check(conn: &Connection) -> rusqlite::Result<Vec<String>> {
    let mut stmt = conn.prepare(&format!("PRAGMA integrity_check({QUOTED_PROBLEMS})"))?;
    let rows = stmt.query_map([], |r| r.get::<_, String>(0))?.collect::<rusqlite::Result<Vec<_>>>()?;
    Ok(rows
        .iter()
        .flat_map(|row| row.lines())
        .map(str::trim)
        .filter(|line| !line.is_empty() && !line.starts_with("***"))
        .map(str::to_string)
        .collect())
}

fn damaged(data: &DataDir, problems: &[String]) -> StoreError {
    StoreError::Refused(format!(
        "{} is damaged; SQLite's check found: {}. gnrad will not start on a damaged store. Restore {DATABASE} (with \
         {DATABASE}-wal, if any) from a backup; or move {DATABASE}, {DATABASE}-wal, {DATABASE}-shm and {MARKER} out \
         of {} and restart to start with an empty store (`sqlite3 {DATABASE} .recover` may salvage some of its jobs).",
        data.database().display(),
        problems.join("; "),
        data.dir.display(),
    ))
}
