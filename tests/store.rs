//! The embedded SQLite backend: the conformance suite every backend passes, and a
//! database that survives being closed and opened again.

mod common;

use common::conformance;
use gnrad::store::sqlite::SqliteBackend;
use gnrad::store::{Backend, Status};

#[test]
fn sqlite_backend_conforms() {
    let backend = SqliteBackend::in_memory().unwrap();
    conformance::run_all(&backend);
}

#[test]
fn sqlite_survives_reopening() {
    let dir = std::env::temp_dir().join(format!("gnrad-sqlite-{}", uuid::Uuid::new_v4()));
    let id = {
        let backend = SqliteBackend::open(&dir).unwrap();
        backend.enqueue(&conformance::new_job(), 10).unwrap().id
    };
    let backend = SqliteBackend::open(&dir).unwrap();
    assert_eq!(backend.get(id).unwrap().unwrap().status, Status::Queued);
    let _ = std::fs::remove_dir_all(dir);
}
