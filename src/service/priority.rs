//! The solver threads' scheduling priority: they run a few nice levels below the HTTP
//! runtime, so that with every core solving, a status poll still gets a core at once.
//!
//! On Linux the nice value is a thread's own (and a thread it starts inherits it), so a
//! worker lowers itself and its solve pool's threads, and the frame thread a solve starts
//! follows. Elsewhere the nice value is the whole process's, so nothing is changed.

use std::sync::Once;

/// The nice value the solver threads take: `levels` below the calling thread's (the
/// HTTP runtime's), at most 19; `None` when `levels` is 0 (their priority is left alone).
pub fn solver_nice(levels: u32) -> Option<i32> {
    if levels == 0 {
        return None;
    }
    let levels = i32::try_from(levels).unwrap_or(i32::MAX);
    Some(current_thread_nice().unwrap_or(0).saturating_add(levels).min(19))
}

/// Gives the calling thread the nice value `nice`; says once in the log when it cannot.
pub fn lower_current_thread(nice: i32) {
    if let Err(e) = set_current_thread_nice(nice) {
        static WARNED: Once = Once::new();
        WARNED.call_once(|| {
            tracing::warn!("solver threads keep the HTTP runtime's priority (cannot set nice {nice}: {e})");
        });
    }
}

/// The calling thread's nice value.
#[cfg(target_os = "linux")]
pub fn current_thread_nice() -> Option<i32> {
    // getpriority returns -1 both for nice -1 and on error: errno tells them apart.
    // SAFETY: plain system calls on the calling thread, and its own errno.
    unsafe {
        *libc::__errno_location() = 0;
        let nice = libc::getpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t);
        (nice != -1 || *libc::__errno_location() == 0).then_some(nice)
    }
}

#[cfg(not(target_os = "linux"))]
pub fn current_thread_nice() -> Option<i32> {
    None
}

#[cfg(target_os = "linux")]
fn set_current_thread_nice(nice: i32) -> std::io::Result<()> {
    // SAFETY: a plain system call on the calling thread.
    let done = unsafe { libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, nice) };
    if done == 0 {
        Ok(())
    } else {
        Err(std::io::Error::last_os_error())
    }
}

#[cfg(not(target_os = "linux"))]
fn set_current_thread_nice(_nice: i32) -> std::io::Result<()> {
    Err(std::io::Error::new(std::io::ErrorKind::Unsupported, "a per-thread nice value needs Linux"))
}

#[cfg(all(test, target_os = "linux"))]
mod tests {
    use super::*;

    #[test]
    fn a_lowered_thread_and_the_threads_it_starts_run_at_the_lower_priority() {
        let base = current_thread_nice().unwrap();
        let (lowered, child) = std::thread::spawn(move || {
            lower_current_thread(solver_nice(3).unwrap());
            let child = std::thread::spawn(current_thread_nice).join().unwrap();
            (current_thread_nice(), child)
        })
        .join()
        .unwrap();
        let want = Some((base + 3).min(19));
        assert_eq!((lowered, child), (want, want));
        // The calling thread keeps its own.
        assert_eq!(current_thread_nice(), Some(base));
        assert_eq!(solver_nice(0), None);
        assert_eq!(solver_nice(100), Some(19));
    }
}
