//! Gn scripts for the service tests, from `scenes/`, and scratch directories.

use std::path::{Path, PathBuf};

pub fn scene(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes").join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// A solve of a few seconds: long enough to be interrupted mid-way (on the user's mesh:
/// the solver's own solves the Cornell box in a fraction of a second).
pub fn long_scene() -> String {
    scene("cornell.gn").replace("set walls 16", "set walls 24").replace("threshold 0.01", "threshold 0.004 mesh fixed")
}

/// A solve that runs until cancelled (a fine mesh of the user's, a tiny threshold).
pub fn endless_scene() -> String {
    scene("cornell.gn")
        .replace("set walls 16", "set walls 40")
        .replace("threshold 0.01", "threshold 0.000001 mesh fixed")
}

/// A fresh, empty directory under the system's temporary directory.
pub fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("gnrad-{name}-{}", uuid::Uuid::new_v4()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    dir
}
