//! Disk space kept back so that a full disk can still be cleaned up through the API: a
//! file in the data directory, given up when a delete finds the disk full (SQLite needs
//! room to record even a delete), and topped up again, as far as there is room, after.
//!
//! Its bytes are pseudo-random, so a compressing filesystem holds them at full size.

use std::fs::OpenOptions;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::{Duration, Instant};

/// The reserve's name in the data directory.
pub const RESERVE_FILE: &str = "gnrad.reserve";

/// The reserve's size: room for a delete, and for the checkpoint before it, to land in
/// the write-ahead log and the database on a full disk.
pub const DEFAULT_RESERVE_BYTES: u64 = 16 << 20;

/// On a small filesystem the reserve takes at most this fraction of it.
const MOST_OF_FILESYSTEM: u64 = 16;

/// A reserve the disk could not hold at full size is topped up at most this often.
const TOP_UP_EVERY: Duration = Duration::from_secs(2);

const CHUNK: usize = 64 << 10;

pub struct DiskReserve {
    path: PathBuf,
    bytes: u64,
    /// When a top-up last stopped short (the disk was full).
    short_at: Mutex<Option<Instant>>,
}

/// The reserve for a data directory in `dir`: `wanted` bytes, or a sixteenth of a
/// filesystem too small for that.
pub fn size_for(dir: &Path, wanted: u64) -> u64 {
    super::filesystem::space(dir).map_or(wanted, |space| (space.total / MOST_OF_FILESYSTEM).min(wanted))
}

impl DiskReserve {
    /// The reserve of `bytes` in `dir`, made as far as the disk has room.
    pub fn new(dir: &Path, bytes: u64) -> DiskReserve {
        let reserve = DiskReserve { path: dir.join(RESERVE_FILE), bytes, short_at: Mutex::new(None) };
        reserve.top_up();
        reserve
    }

    /// Bytes held back now.
    pub fn held(&self) -> u64 {
        std::fs::metadata(&self.path).map_or(0, |m| m.len())
    }

    /// The full size it is topped up to.
    pub fn size(&self) -> u64 {
        self.bytes
    }

    /// Gives the reserve's space back to the filesystem; whether there was any.
    pub fn release(&self) -> bool {
        let held = self.held();
        if held == 0 {
            return false;
        }
        match std::fs::remove_file(&self.path) {
            Ok(()) => {
                tracing::warn!(
                    bytes = held,
                    "the disk is full: released the disk reserve so jobs can be deleted; it is made again when there \
                     is room"
                );
                *self.short_at.lock().unwrap_or_else(|p| p.into_inner()) = None;
                true
            }
            Err(e) => {
                tracing::warn!("the disk is full and the disk reserve {} cannot be removed: {e}", self.path.display());
                false
            }
        }
    }

    /// Fills the reserve up to its size as far as the disk has room (keeping what fits);
    /// after a top-up stopped short, tries again only every few seconds.
    pub fn top_up(&self) {
        let held = self.held();
        if held >= self.bytes {
            return;
        }
        let mut short_at = self.short_at.lock().unwrap_or_else(|p| p.into_inner());
        if short_at.is_some_and(|t| t.elapsed() < TOP_UP_EVERY) {
            return;
        }
        match self.fill(held) {
            Ok(()) => {
                if short_at.take().is_some() {
                    tracing::info!(bytes = self.bytes, "the disk reserve is whole again");
                }
            }
            Err(e) => {
                if short_at.is_none() {
                    tracing::warn!(
                        held = self.held(),
                        wanted = self.bytes,
                        "the disk reserve {} cannot be made whole: {e}",
                        self.path.display()
                    );
                }
                *short_at = Some(Instant::now());
            }
        }
    }

    fn fill(&self, mut held: u64) -> std::io::Result<()> {
        let mut file = OpenOptions::new().create(true).append(true).open(&self.path)?;
        let mut noise = Noise(held ^ 0x9e37_79b9_7f4a_7c15 ^ u64::from(std::process::id()));
        let mut chunk = vec![0u8; CHUNK];
        while held < self.bytes {
            let n = CHUNK.min((self.bytes - held) as usize);
            noise.fill(&mut chunk[..n]);
            file.write_all(&chunk[..n])?;
            held += n as u64;
        }
        file.flush()
    }
}

/// xorshift64: incompressible enough, and fast.
struct Noise(u64);

impl Noise {
    fn fill(&mut self, bytes: &mut [u8]) {
        for word in bytes.chunks_mut(8) {
            let mut x = self.0.max(1);
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            self.0 = x;
            word.copy_from_slice(&x.to_le_bytes()[..word.len()]);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reserve_is_made_released_and_made_again() {
        let dir = std::env::temp_dir().join(format!("gnrad-reserve-{}", uuid::Uuid::new_v4()));
        std::fs::create_dir_all(&dir).unwrap();
        let reserve = DiskReserve::new(&dir, 200_000);
        assert_eq!(reserve.held(), 200_000);
        let bytes = std::fs::read(dir.join(RESERVE_FILE)).unwrap();
        assert!(bytes.iter().filter(|b| **b == 0).count() < bytes.len() / 100, "not zeros");
        assert!(reserve.release());
        assert_eq!(reserve.held(), 0);
        assert!(!reserve.release(), "nothing left to release");
        reserve.top_up();
        assert_eq!(reserve.held(), 200_000);
        let size = size_for(&dir, DEFAULT_RESERVE_BYTES);
        assert!(size > 0 && size <= DEFAULT_RESERVE_BYTES, "{size}");
        let _ = std::fs::remove_dir_all(dir);
    }
}
