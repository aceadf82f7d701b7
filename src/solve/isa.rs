//! The one dispatch over the instruction sets the solver's hot loops are compiled for:
//! AVX-512 (with AVX2 and FMA), AVX2 with FMA, or the build's portable target. Each
//! machine runs one of them for all threads (`Kernel::detect`), so results never depend
//! on the number of threads. The kernel's variants agree to a few ulps; code outside the
//! kernel computes the same bits on every variant (no floating-point contraction).

/// Which compiled variant of the hot loops this machine runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kernel {
    /// Portable: no FMA, whatever vector width the build targets.
    Portable,
    #[cfg(target_arch = "x86_64")]
    Avx2,
    #[cfg(target_arch = "x86_64")]
    Avx512,
}

impl Kernel {
    /// The widest variant this CPU supports, or a narrower one named by the environment
    /// variable `GNRAD_KERNEL` (`portable`, `avx2`), to measure or check the others on
    /// one machine (like `RAYON_NUM_THREADS`, read by the process, not the scene).
    pub fn detect() -> Kernel {
        let wanted = std::env::var("GNRAD_KERNEL").unwrap_or_default();
        if wanted == "portable" {
            return Kernel::Portable;
        }
        #[cfg(target_arch = "x86_64")]
        if wanted == "avx2" && std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma")
        {
            return Kernel::Avx2;
        }
        #[cfg(target_arch = "x86_64")]
        {
            if std::arch::is_x86_feature_detected!("avx512f")
                && std::arch::is_x86_feature_detected!("avx2")
                && std::arch::is_x86_feature_detected!("fma")
            {
                return Kernel::Avx512;
            }
            if std::arch::is_x86_feature_detected!("avx2") && std::arch::is_x86_feature_detected!("fma") {
                return Kernel::Avx2;
            }
        }
        Kernel::Portable
    }
}

/// Runs `body` compiled for `kernel`'s instruction set and returns what it returns; `body`
/// is given `kernel`, to pick code only that instruction set has (intrinsics). Only what
/// is inlined into the variant's entry is compiled with its features, so `body` must be
/// an `#[inline(always)]` closure calling `#[inline(always)]` functions.
#[inline(always)]
pub(super) fn dispatch<R>(kernel: Kernel, body: impl FnOnce(Kernel) -> R) -> R {
    match kernel {
        // SAFETY: `Kernel::detect` returns these variants only where the CPU has their
        // features.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => unsafe { on_avx512(body) },
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => unsafe { on_avx2(body) },
        Kernel::Portable => body(Kernel::Portable),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
fn on_avx512<R>(body: impl FnOnce(Kernel) -> R) -> R {
    body(Kernel::Avx512)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn on_avx2<R>(body: impl FnOnce(Kernel) -> R) -> R {
    body(Kernel::Avx2)
}
