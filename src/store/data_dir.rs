//! The embedded store's data directory, checked before its database is used: a
//! directory that has held a store is never silently restarted from nothing.
//!
//! The first start writes a store id twice: into the database (`store_identity`) and
//! into a marker file beside it, `gnrad-data.json`. Every later start refuses, naming the
//! files and the fix, when the marker is there but the database is missing, empty, or
//! holds another id, and when the database's write-ahead log was deleted after an
//! unclean stop (its `-shm` index is there, the `-wal` is not). Removing the marker is the
//! documented way to accept the database as it is (or to start empty).

use std::io::Write as _;
use std::path::{Path, PathBuf};

use rusqlite::{Connection, OptionalExtension};
use uuid::Uuid;

use super::StoreError;

/// The database's file name in the data directory.
pub const DATABASE: &str = "gnrad.sqlite3";
/// The marker's file name in the data directory.
pub const MARKER: &str = "gnrad-data.json";

const IDENTITY_SCHEMA: &str =
    "CREATE TABLE IF NOT EXISTS store_identity (one INTEGER PRIMARY KEY CHECK (one = 1), store_id TEXT NOT NULL)";

/// The files of a data directory.
pub struct DataDir {
    pub dir: PathBuf,
}

impl DataDir {
    pub fn new(dir: &Path) -> DataDir {
        DataDir { dir: dir.to_path_buf() }
    }

    pub fn database(&self) -> PathBuf {
        self.dir.join(DATABASE)
    }

    pub fn marker(&self) -> PathBuf {
        self.dir.join(MARKER)
    }

    fn sidecar(&self, suffix: &str) -> PathBuf {
        self.dir.join(format!("{DATABASE}{suffix}"))
    }

    /// Before the database is opened (which would create it): the store id the marker
    /// holds, if any, or the refusal of a used directory whose database is gone.
    pub fn check_files(&self) -> Result<Option<String>, StoreError> {
        let (db, wal, shm) = (self.database(), self.sidecar("-wal"), self.sidecar("-shm"));
        if shm.exists() && !wal.exists() && db.exists() {
            return Err(StoreError::Refused(format!(
                "{} is there but {DATABASE}-wal is not: the database's write-ahead log was deleted after gnrad \
                 stopped without closing it, so the jobs written since its last checkpoint are lost and {DATABASE} \
                 may hold an older state. Restore {DATABASE} and {DATABASE}-wal from a backup, or, to go on with the \
                 database as it is, delete {DATABASE}-shm.",
                shm.display(),
            )));
        }
        let Some(store_id) = self.read_marker()? else { return Ok(None) };
        let size = std::fs::metadata(&db).ok().map(|m| m.len());
        let problem = match size {
            None => "is missing",
            Some(0) => "is empty (0 bytes)",
            Some(_) => return Ok(Some(store_id)),
        };
        Err(self.lost(&store_id, problem))
    }

    /// The store id of the marker file; a marker gnrad did not write is refused.
    fn read_marker(&self) -> Result<Option<String>, StoreError> {
        let path = self.marker();
        let text = match std::fs::read_to_string(&path) {
            Ok(text) => text,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
            Err(e) => return Err(StoreError::Unavailable(format!("cannot read {}: {e}", path.display()))),
        };
        let id = serde_json::from_str::<serde_json::Value>(&text)
            .ok()
            .and_then(|v| v.get("store_id").and_then(|id| id.as_str()).map(str::to_string))
            .filter(|id| Uuid::parse_str(id).is_ok());
        match id {
            Some(id) => Ok(Some(id)),
            None => Err(StoreError::Refused(format!(
                "{} is not a marker gnrad wrote (it holds no store_id). Remove it if {DATABASE} beside it is the \
                 right database.",
                path.display(),
            ))),
        }
    }

    /// After the integrity check, before the schema is touched: the id the store goes
    /// on with. The database's and the marker's must agree when both are there; a
    /// marker with a database that holds no id means the database lost its contents.
    pub fn check_identity(&self, conn: &Connection, marker: Option<String>) -> Result<String, StoreError> {
        let stored = stored_identity(conn)?;
        match (marker, stored) {
            (Some(marker), Some(stored)) if marker == stored => Ok(stored),
            (Some(marker), Some(stored)) => Err(StoreError::Refused(format!(
                "{} was written for the store {marker}, but {DATABASE} beside it belongs to another store ({stored}). \
                 Put back this store's database, or, to go on with the database that is there, remove {MARKER}.",
                self.marker().display(),
            ))),
            (Some(marker), None) => Err(self.lost(
                &marker,
                "holds no gnrad store (it was truncated or replaced, or its -wal file was deleted before it was \
                 written back)",
            )),
            (None, Some(stored)) => Ok(stored),
            (None, None) => Ok(Uuid::new_v4().to_string()),
        }
    }

    /// Records `store_id` in the database (made durable by a checkpoint) and then in the
    /// marker, so a marker never names an id its database might not hold.
    pub fn record(&self, conn: &Connection, store_id: &str) -> Result<(), StoreError> {
        conn.execute_batch(IDENTITY_SCHEMA)?;
        let inserted =
            conn.execute("INSERT OR IGNORE INTO store_identity (one, store_id) VALUES (1, ?1)", [store_id])?;
        if inserted == 1 {
            conn.query_row("PRAGMA wal_checkpoint(FULL)", [], |_| Ok(()))?;
        }
        if self.read_marker()?.as_deref() != Some(store_id) {
            self.write_marker(store_id)?;
        }
        Ok(())
    }

    /// Writes the marker through a temporary file, synced, then renamed into place.
    fn write_marker(&self, store_id: &str) -> Result<(), StoreError> {
        let path = self.marker();
        let text = serde_json::json!({
            "store_id": store_id,
            "database": DATABASE,
            "about": "gnrad refuses to start when this directory's database is missing, empty or another store's; \
                      remove this file to accept the database as it is, or to start an empty store",
        });
        let tmp = self.dir.join(format!("{MARKER}.tmp"));
        let write = || -> std::io::Result<()> {
            let mut file = std::fs::File::create(&tmp)?;
            file.write_all(format!("{text:#}\n").as_bytes())?;
            file.sync_all()?;
            std::fs::rename(&tmp, &path)?;
            std::fs::File::open(&self.dir)?.sync_all()
        };
        write().map_err(|e| StoreError::Unavailable(format!("cannot write {}: {e}", path.display())))
    }

    /// The refusal of a directory whose marker names `store_id` but whose database `problem`.
    fn lost(&self, store_id: &str, problem: &str) -> StoreError {
        StoreError::Refused(format!(
            "{} has held the gnrad store {store_id} (its marker is {MARKER}), but its database {DATABASE} {problem}: \
             the jobs it held are not there. Restore {DATABASE} from a backup, or, to start with an empty store, \
             remove {MARKER}.",
            self.dir.display(),
        ))
    }
}

/// The store id the database holds, if it has one.
fn stored_identity(conn: &Connection) -> Result<Option<String>, StoreError> {
    let has_table: bool = conn.query_row(
        "SELECT EXISTS (SELECT 1 FROM sqlite_master WHERE type = 'table' AND name = 'store_identity')",
        [],
        |r| r.get(0),
    )?;
    if !has_table {
        return Ok(None);
    }
    Ok(conn.query_row("SELECT store_id FROM store_identity WHERE one = 1", [], |r| r.get(0)).optional()?)
}
