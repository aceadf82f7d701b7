//! The size and free space of the filesystem holding a data directory (statvfs), for the
//! readiness probe and the disk reserve.

use std::path::Path;

/// A filesystem's size and what an unprivileged process may still write on it, in bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Space {
    pub total: u64,
    pub available: u64,
}

/// The space of the filesystem holding `dir`; `None` where it cannot be learnt.
#[cfg(unix)]
pub fn space(dir: &Path) -> Option<Space> {
    use std::os::unix::ffi::OsStrExt;
    let path = std::ffi::CString::new(dir.as_os_str().as_bytes()).ok()?;
    let mut stat = std::mem::MaybeUninit::<libc::statvfs>::uninit();
    // SAFETY: `path` is a NUL-terminated string and `stat` a buffer statvfs fills in.
    let rc = unsafe { libc::statvfs(path.as_ptr(), stat.as_mut_ptr()) };
    if rc != 0 {
        return None;
    }
    // SAFETY: statvfs returned 0, so it filled `stat`.
    let stat = unsafe { stat.assume_init() };
    #[allow(clippy::unnecessary_cast)] // the field types differ between platforms
    let (blocks, available, fragment) = (stat.f_blocks as u64, stat.f_bavail as u64, stat.f_frsize as u64);
    Some(Space { total: blocks.saturating_mul(fragment), available: available.saturating_mul(fragment) })
}

#[cfg(not(unix))]
pub fn space(_dir: &Path) -> Option<Space> {
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_temporary_directory_has_a_size_and_free_space() {
        let space = space(&std::env::temp_dir()).expect("statvfs answers");
        assert!(space.total > 0 && space.available > 0 && space.available <= space.total, "{space:?}");
    }
}
