//! The display mapping from linear radiosity to 8-bit sRGB, per channel:
//!
//! 1. v = radiosity x exposure (the camera's `exposure`, default 1);
//! 2. clamp v to [0, 1] (NaN maps to 0);
//! 3. the sRGB transfer function (IEC 61966-2-1):
//!    12.92 v for v <= 0.0031308, else 1.055 v^(1/2.4) - 0.055;
//! 4. round(255 x) to an 8-bit code value.
//!
//! Deterministic: no dithering, no tone curve beyond the clamp.

use glam::DVec3;

/// The sRGB transfer function (IEC 61966-2-1) of a linear value in [0, 1].
pub fn srgb_encode(v: f64) -> f64 {
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// One channel: clamp, encode, quantise.
pub fn channel_to_byte(v: f64) -> u8 {
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    (srgb_encode(v) * 255.0).round().clamp(0.0, 255.0) as u8
}

/// The displayed colour of `radiosity` at `exposure`.
pub fn to_srgb8(radiosity: DVec3, exposure: f64) -> [u8; 3] {
    let v = radiosity * exposure;
    [channel_to_byte(v.x), channel_to_byte(v.y), channel_to_byte(v.z)]
}

/// [`channel_to_byte`] without `powf`: the same byte from the 255 thresholds where the
/// byte steps up (the mapping is monotone), found once by bisection over the `f64`s in
/// [0, 1], and a bucket table that starts the search a step or two below: a few
/// nanoseconds a channel instead of about fifteen. The plan-rendered images use it
/// (`render::plan`); a test holds it to the formula around every step.
pub struct SrgbTable {
    /// `threshold[k]`: the least `v` with `channel_to_byte(v) >= k`; `threshold[0]` = 0
    /// and `threshold[256]` = infinity (never reached).
    threshold: [f64; 257],
    /// Per bucket `b` (values `v` with `v * BUCKETS` in `[b, b + 1)`, and `b = BUCKETS`
    /// for 1): the byte at its lower end.
    start: Box<[u8; BUCKETS + 1]>,
    /// The most thresholds strictly inside one bucket: the steps from its start.
    steps: usize,
}

/// Buckets of [0, 1) (a power of two, so `v * BUCKETS` is exact).
const BUCKETS: usize = 4096;

impl SrgbTable {
    fn new() -> SrgbTable {
        let mut threshold = [0.0; 257];
        for (k, slot) in threshold.iter_mut().enumerate().take(256).skip(1) {
            // Positive f64s order as their bits: bisect on the bits of [0, 1].
            let (mut lo, mut hi) = (0u64, 1.0f64.to_bits());
            while lo < hi {
                let mid = lo + (hi - lo) / 2;
                if usize::from(channel_to_byte(f64::from_bits(mid))) >= k {
                    hi = mid;
                } else {
                    lo = mid + 1;
                }
            }
            *slot = f64::from_bits(lo);
        }
        threshold[256] = f64::INFINITY;
        let steps_up_to = |v: f64| threshold[1..256].iter().take_while(|t| **t <= v).count();
        let mut start = Box::new([0u8; BUCKETS + 1]);
        let mut steps = 0;
        for (b, slot) in start.iter_mut().enumerate() {
            let low = b as f64 / BUCKETS as f64;
            let at = steps_up_to(low);
            *slot = at as u8;
            let inside = threshold[1..256].iter().filter(|t| **t > low && **t * (BUCKETS as f64) < (b + 1) as f64);
            steps = steps.max(inside.count());
        }
        SrgbTable { threshold, start, steps }
    }

    /// The table (built on first use, in about a millisecond).
    pub fn get() -> &'static SrgbTable {
        static TABLE: std::sync::OnceLock<SrgbTable> = std::sync::OnceLock::new();
        TABLE.get_or_init(SrgbTable::new)
    }

    /// `channel_to_byte(v)`, bit for bit.
    #[inline]
    pub fn channel(&self, v: f64) -> u8 {
        // The clamp: values up to 0 give 0, from 1 up 255; NaN stays NaN, takes bucket 0
        // (`as` maps it to 0) and passes no threshold, so it gives 0.
        let v = v.clamp(0.0, 1.0);
        let mut k = self.start[((v * BUCKETS as f64) as usize).min(BUCKETS)];
        // Extra steps are harmless (each only passes a threshold at or below v), so the
        // first is taken unconditionally (`steps` is 1 for this table).
        k += u8::from(v >= self.threshold[usize::from(k) + 1]);
        for _ in 1..self.steps {
            k += u8::from(v >= self.threshold[usize::from(k) + 1]);
        }
        k
    }

    /// The values with byte `k`: `[lower, upper)` (the first unbounded below, the last
    /// above).
    #[inline]
    pub fn range(&self, k: u8) -> (f64, f64) {
        let k = usize::from(k);
        (if k == 0 { f64::NEG_INFINITY } else { self.threshold[k] }, self.threshold[k + 1])
    }

    /// `to_srgb8(radiosity, exposure)`, bit for bit.
    #[inline]
    pub fn to_srgb8(&self, radiosity: DVec3, exposure: f64) -> [u8; 3] {
        let v = radiosity * exposure;
        [self.channel(v.x), self.channel(v.y), self.channel(v.z)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_gives_the_same_bytes_as_the_formula() {
        let table = SrgbTable::get();
        // Around every step, a thousand f64s either side.
        for k in 1..256 {
            let t = table.threshold[k].to_bits();
            for bits in t.saturating_sub(1000)..t + 1000 {
                let v = f64::from_bits(bits);
                assert_eq!(table.channel(v), channel_to_byte(v), "v = {v:e} (step {k})");
            }
        }
        // Spread over [0, 1] and beyond, and the special values.
        let mut x = 0x9E37_79B9_7F4A_7C15u64;
        for _ in 0..1_000_000 {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            let v = (x >> 11) as f64 / (1u64 << 53) as f64 * 1.2 - 0.1;
            assert_eq!(table.channel(v), channel_to_byte(v), "v = {v:e}");
        }
        for v in [0.0, -0.0, 1.0, f64::NAN, f64::INFINITY, f64::NEG_INFINITY, f64::MIN_POSITIVE, 5e-324, 1.0 - 1e-16] {
            assert_eq!(table.channel(v), channel_to_byte(v), "v = {v:e}");
        }
        assert_eq!(table.to_srgb8(DVec3::new(0.25, 0.5, 2.0), 2.0), to_srgb8(DVec3::new(0.25, 0.5, 2.0), 2.0));
        for k in 0..=255u8 {
            let (lo, hi) = table.range(k);
            assert!(lo < hi);
            if k > 0 {
                assert_eq!(table.channel(lo), k);
                assert_eq!(channel_to_byte(lo), k);
            }
            if k < 255 {
                assert_eq!(channel_to_byte(f64::from_bits(hi.to_bits() - 1)), k);
            }
        }
        // A step or two from each bucket's start.
        assert!((1..=2).contains(&table.steps), "{} steps", table.steps);
    }

    #[test]
    fn known_values() {
        assert_eq!(to_srgb8(DVec3::ZERO, 1.0), [0, 0, 0]);
        assert_eq!(to_srgb8(DVec3::ONE, 1.0), [255, 255, 255]);
        assert_eq!(to_srgb8(DVec3::splat(7.0), 1.0), [255, 255, 255]);
        assert_eq!(to_srgb8(DVec3::splat(-1.0), 1.0), [0, 0, 0]);
        assert_eq!(channel_to_byte(f64::NAN), 0);
        // Linear 0.5 is sRGB 0.7354 -> 188; 0.18 (mid grey) -> 118.
        assert_eq!(channel_to_byte(0.5), 188);
        assert_eq!(channel_to_byte(0.18), 118);
        // Exposure scales before the clamp.
        assert_eq!(to_srgb8(DVec3::splat(0.25), 2.0), [188, 188, 188]);
        // The two branches meet (continuity at the threshold).
        let t = 0.003_130_8;
        assert!((12.92 * t - (1.055 * f64::powf(t, 1.0 / 2.4) - 0.055)).abs() < 1e-6);
    }

    #[test]
    fn monotone() {
        let mut last = 0;
        for k in 0..=1000 {
            let b = channel_to_byte(f64::from(k) / 1000.0);
            assert!(b >= last);
            last = b;
        }
    }
}
