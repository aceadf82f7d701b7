//! The random draws of solves on large meshes (roulette, scouting, sweeps): each a hash
//! of the shot, the purpose (`Stream`) and a key (a node, a ray, an element), so any
//! thread draws alike and no two purposes or shots share draws.

/// What a draw is for.
#[derive(Clone, Copy, Debug)]
pub(super) enum Stream {
    Roulette = 1,
    Hidden = 2,
    Scout = 3,
    Sweep = 4,
}

/// SplitMix64's finaliser.
fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

fn unit(z: u64) -> f64 {
    (z >> 11) as f64 / (1u64 << 53) as f64
}

/// A sequence of uniform numbers in [0, 1) for (`shot`, `stream`, `key`).
pub(super) struct Draws(u64);

impl Draws {
    pub(super) fn new(shot: u64, stream: Stream, key: u64) -> Draws {
        let head = mix(shot.wrapping_add(0x9E37_79B9_7F4A_7C15) ^ ((stream as u64) << 56));
        Draws(mix(head ^ key.wrapping_mul(0xD1B5_4A32_D192_ED03)))
    }

    pub(super) fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        unit(mix(self.0))
    }
}

/// One uniform number in [0, 1) for (`shot`, `stream`, `key`).
pub(super) fn uniform(shot: u64, stream: Stream, key: u64) -> f64 {
    Draws::new(shot, stream, key).next()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_and_shots_draw_apart_and_evenly() {
        // The collision the old seeding had: one stream's shot s against another's s ^ c.
        let a: Vec<f64> = (0..64).map(|k| uniform(5, Stream::Roulette, k)).collect();
        let b: Vec<f64> = (0..64).map(|k| uniform(5 ^ 0x5EED, Stream::Hidden, k)).collect();
        assert!(a.iter().zip(&b).all(|(x, y)| x != y));
        let mut d = Draws::new(1, Stream::Sweep, 2);
        let n = 100_000;
        let mean = (0..n).map(|_| d.next()).sum::<f64>() / f64::from(n);
        assert!((mean - 0.5).abs() < 0.005, "mean {mean}");
    }
}
