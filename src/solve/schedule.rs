//! How a shot's work is laid out and run: every surface's receivers as bands of rows, the
//! channels of radiosity and increments they write, split into disjoint slices per
//! surface and per band, and the one fork-join of a shot (`run_surfaces`): the receiving
//! surfaces in parallel, each prepared (step 1, `receiving`), its bands run (step 2,
//! `band`, in parallel on large surfaces), then its elements and patches gathered (step 3,
//! `gather`). Every receiver, element and patch is computed independently given the
//! shooter, so results do not depend on the number of threads.

use std::cell::RefCell;
use std::ops::Range;

use glam::DVec3;

use super::band::ShotContext;
use super::coarse::fine_patches;
use super::gather::{gather_surface, GatherContext, GatherSlices, Increments, SurfaceIncrements};
use super::interpolate::TileBlocks;
use super::receiving::{Receiving, ReceivingContext};
use super::tuning::{BAND_GRAIN, BAND_ROWS};
use crate::mesh::SurfaceMesh;

/// A band of up to `BAND_ROWS` receiver rows of one surface: receivers
/// `start .. start + rows * cols`, contiguous in receiver order; those of its columns
/// `col0 .. col1` get the shot (all but in part of a coarse shot: `Pass::run`).
#[derive(Clone, Copy, Debug)]
pub(super) struct Band {
    pub(super) surface: u32,
    pub(super) row0: u32,
    pub(super) rows: u32,
    pub(super) start: usize,
    pub(super) col0: u32,
    pub(super) col1: u32,
}

/// Every surface's receivers (of `surfaces`, a grid of them) as bands of up to
/// `BAND_ROWS` whole rows, in surface order.
pub(super) fn bands_over(surfaces: &[SurfaceMesh]) -> Vec<Band> {
    let mut bands = Vec::new();
    for (s, sm) in surfaces.iter().enumerate() {
        let (cols, rows) = sm.receiver_grid();
        let mut row0 = 0;
        while row0 < rows {
            let band_rows = tile_span(rows - row0, BAND_ROWS);
            let start = sm.first_receiver as usize + row0 as usize * cols as usize;
            bands.push(Band { surface: s as u32, row0, rows: band_rows, start, col0: 0, col1: cols });
            row0 += band_rows;
        }
    }
    bands
}

/// The next tile's (or band's) width along a run of `left` receivers, at most `most`:
/// where a full one would leave fewer than 3, the last two share what is left, so no
/// tile is too narrow to interpolate (`far_tile`, `split_blocks`).
#[inline]
pub(super) fn tile_span(left: u32, most: u32) -> u32 {
    if left > most && left < most + 3 {
        left.div_ceil(2)
    } else {
        left.min(most)
    }
}

/// Per receiver or element, the three channels.
#[derive(Clone, Debug, Default)]
pub(super) struct Channels {
    pub(super) r: Vec<f64>,
    pub(super) g: Vec<f64>,
    pub(super) b: Vec<f64>,
}

impl Channels {
    pub(super) fn with_capacity(n: usize) -> Channels {
        Channels { r: Vec::with_capacity(n), g: Vec::with_capacity(n), b: Vec::with_capacity(n) }
    }

    pub(super) fn zeros(n: usize) -> Channels {
        Channels { r: vec![0.0; n], g: vec![0.0; n], b: vec![0.0; n] }
    }

    pub(super) fn extend(&mut self, value: DVec3, n: usize) {
        self.r.extend(std::iter::repeat_n(value.x, n));
        self.g.extend(std::iter::repeat_n(value.y, n));
        self.b.extend(std::iter::repeat_n(value.z, n));
    }

    #[inline]
    pub(super) fn get(&self, k: usize) -> DVec3 {
        DVec3::new(self.r[k], self.g[k], self.b[k])
    }

    pub(super) fn to_vec(&self) -> Vec<DVec3> {
        (0..self.r.len()).map(|k| self.get(k)).collect()
    }
}

/// A run of the three channels of `Channels`, borrowed to write.
pub(super) struct ChannelsMut<'a> {
    pub(super) r: &'a mut [f64],
    pub(super) g: &'a mut [f64],
    pub(super) b: &'a mut [f64],
}

impl<'a> ChannelsMut<'a> {
    pub(super) fn of(c: &'a mut Channels) -> ChannelsMut<'a> {
        ChannelsMut { r: &mut c.r, g: &mut c.g, b: &mut c.b }
    }

    pub(super) fn len(&self) -> usize {
        self.r.len()
    }

    pub(super) fn reborrow(&mut self) -> ChannelsMut<'_> {
        ChannelsMut { r: self.r, g: self.g, b: self.b }
    }

    /// The first `k` of each channel, and the rest.
    pub(super) fn split_at(self, k: usize) -> (ChannelsMut<'a>, ChannelsMut<'a>) {
        let (r1, r2) = self.r.split_at_mut(k);
        let (g1, g2) = self.g.split_at_mut(k);
        let (b1, b2) = self.b.split_at_mut(k);
        (ChannelsMut { r: r1, g: g1, b: b1 }, ChannelsMut { r: r2, g: g2, b: b2 })
    }
}

/// A run of receivers' radiosity, last-shot increments and penumbra record (the fine
/// pass's receivers only: `penumbra`), for step 2 of a shot.
pub(super) struct BandSlices<'a> {
    pub(super) radiosity: ChannelsMut<'a>,
    pub(super) delta: ChannelsMut<'a>,
    pub(super) penumbra: Option<&'a mut [f32]>,
}

impl<'a> BandSlices<'a> {
    pub(super) fn len(&self) -> usize {
        self.radiosity.len()
    }

    pub(super) fn reborrow(&mut self) -> BandSlices<'_> {
        BandSlices {
            radiosity: self.radiosity.reborrow(),
            delta: self.delta.reborrow(),
            penumbra: self.penumbra.as_deref_mut(),
        }
    }

    pub(super) fn split_at(self, k: usize) -> (BandSlices<'a>, BandSlices<'a>) {
        let (r1, r2) = self.radiosity.split_at(k);
        let (d1, d2) = self.delta.split_at(k);
        let (p1, p2) = match self.penumbra {
            Some(p) => {
                let (a, b) = p.split_at_mut(k);
                (Some(a), Some(b))
            }
            None => (None, None),
        };
        (BandSlices { radiosity: r1, delta: d1, penumbra: p1 }, BandSlices { radiosity: r2, delta: d2, penumbra: p2 })
    }
}

/// One way a shot's light is received: onto the mesh's receivers, or (coarse shots)
/// onto the patches' quarters.
pub(super) struct Pass<'a> {
    pub(super) ctx: ShotContext<'a>,
    /// Every surface's bands over these receivers, in surface order.
    pub(super) bands: &'a [Band],
}

impl Pass<'_> {
    /// Surface `s`'s bands.
    pub(super) fn bands_of(&self, s: usize) -> &[Band] {
        let from = self.bands.partition_point(|b| (b.surface as usize) < s);
        let to = self.bands.partition_point(|b| (b.surface as usize) <= s);
        &self.bands[from..to]
    }

    /// Surface `s`'s receivers in `parts` (of its receiver grid here), band by band
    /// (`rec`: its step 1).
    pub(super) fn run(&self, s: usize, rec: &Receiving, out: &mut PassSlices, parts: &[Rect]) {
        let cols = self.ctx.receivers[s].receiver_grid().0 as usize;
        run_bands(self.bands_of(s), out.out.reborrow(), out.base, &|band, mut out, scratch| {
            for part in parts {
                let (lo, hi) = (part.rows.start.max(band.row0), part.rows.end.min(band.row0 + band.rows));
                let (col0, col1) = (part.columns.start.max(band.col0), part.columns.end.min(band.col1));
                if lo >= hi || col0 >= col1 {
                    continue;
                }
                let skip = (lo - band.row0) as usize * cols;
                let (_, rest) = out.reborrow().split_at(skip);
                let (part, _) = rest.split_at((hi - lo) as usize * cols);
                let part_band = Band { row0: lo, rows: hi - lo, start: band.start + skip, col0, col1, ..*band };
                self.ctx.band(rec, &part_band, part, scratch);
            }
        });
    }
}

/// Columns and rows of a grid.
#[derive(Clone, Debug, PartialEq)]
pub(super) struct Rect {
    pub(super) columns: Range<u32>,
    pub(super) rows: Range<u32>,
}

impl Rect {
    /// All of a `cols` x `rows` grid.
    pub(super) fn whole((cols, rows): (u32, u32)) -> Rect {
        Rect { columns: 0..cols, rows: 0..rows }
    }

    #[inline]
    pub(super) fn contains(&self, i: u32, j: u32) -> bool {
        self.columns.contains(&i) && self.rows.contains(&j)
    }

    /// Its cells' part of a grid of `[m, n]` cells to each of them.
    pub(super) fn scaled(&self, [m, n]: [u32; 2]) -> Rect {
        Rect { columns: self.columns.start * m..self.columns.end * m, rows: self.rows.start * n..self.rows.end * n }
    }

    /// Its share of a `cols` x `rows` grid.
    pub(super) fn share(&self, cols: u32, rows: u32) -> f64 {
        (self.columns.len() * self.rows.len()) as f64 / (f64::from(cols) * f64::from(rows))
    }

    /// A `cols` x `rows` grid less this rectangle, as up to four rectangles.
    pub(super) fn complement(&self, cols: u32, rows: u32) -> [Rect; 4] {
        let (c, r) = (&self.columns, &self.rows);
        [
            Rect { columns: 0..cols, rows: 0..r.start },
            Rect { columns: 0..cols, rows: r.end..rows },
            Rect { columns: 0..c.start, rows: r.clone() },
            Rect { columns: c.end..cols, rows: r.clone() },
        ]
    }
}

/// What a shot reads: step 1's and step 3's contexts and the passes its surfaces
/// receive by: the fine one, and in coarse shots the coarse one, for every patch but
/// those near the shooter (`Pass::near_patches`, if `COARSE_NEAR_SHARE` of their
/// surface).
pub(super) struct Shot<'a> {
    pub(super) prep: ReceivingContext<'a>,
    /// Into the receiving surfaces' elements and patches; `None` while new elements
    /// re-gather (only their receivers take the light).
    pub(super) gather: Option<GatherContext<'a>>,
    pub(super) fine: Pass<'a>,
    pub(super) coarse: Option<Pass<'a>>,
}

/// A pass's receivers of a run of surfaces, from receiver `base` on.
pub(super) struct PassSlices<'a> {
    pub(super) out: BandSlices<'a>,
    pub(super) base: usize,
}

impl<'a> PassSlices<'a> {
    /// Every receiver of a pass: radiosity `c`, this shot's increments `d`, and where the
    /// pass records them, its penumbrae `p` (`penumbra`).
    pub(super) fn of(c: &'a mut Channels, d: &'a mut Channels, p: Option<&'a mut [f32]>) -> PassSlices<'a> {
        let out = BandSlices { radiosity: ChannelsMut::of(c), delta: ChannelsMut::of(d), penumbra: p };
        PassSlices { out, base: 0 }
    }

    /// The receivers of the surfaces before `surface` (by `bands`, the pass's), and the
    /// rest.
    pub(super) fn split_at(self, bands: &[Band], surface: usize) -> (PassSlices<'a>, PassSlices<'a>) {
        let k = bands.partition_point(|b| (b.surface as usize) < surface);
        // (A band past this run starts past its end.)
        let split = bands.get(k).map_or(self.out.len(), |b| (b.start - self.base).min(self.out.len()));
        let (a, b) = self.out.split_at(split);
        (PassSlices { out: a, base: self.base }, PassSlices { out: b, base: self.base + split })
    }

    pub(super) fn increments(&self) -> Increments<'_> {
        let delta = &self.out.delta;
        Increments { r: delta.r, g: delta.g, b: delta.b, base: self.base }
    }
}

/// What a shot writes for a run of surfaces: each pass's receivers, and the surfaces'
/// patches and elements.
pub(super) struct ShotSlices<'a> {
    pub(super) fine: PassSlices<'a>,
    pub(super) coarse: Option<PassSlices<'a>>,
    pub(super) patches: GatherSlices<'a>,
}

/// The three steps of a shot for the receiving surfaces `first..` (`receiving`, `out`
/// theirs), split in halves over the pool.
pub(super) fn run_surfaces(shot: &Shot, receiving: &mut [Receiving], first: usize, out: ShotSlices) {
    if receiving.len() > 1 {
        let mid = receiving.len() / 2;
        let surfaces = &shot.prep.mesh.surfaces;
        let (sm0, sm1) = (&surfaces[first], &surfaces[first + mid]);
        let (pa, pb) = out
            .patches
            .split_at((sm1.first_patch - sm0.first_patch) as usize, (sm1.first_element - sm0.first_element) as usize);
        let (fa, fb) = out.fine.split_at(shot.fine.bands, first + mid);
        let (ca, cb) = match (out.coarse, &shot.coarse) {
            (Some(c), Some(pass)) => {
                let (a, b) = c.split_at(pass.bands, first + mid);
                (Some(a), Some(b))
            }
            _ => (None, None),
        };
        let (ra, rb) = receiving.split_at_mut(mid);
        rayon::join(
            || run_surfaces(shot, ra, first, ShotSlices { fine: fa, coarse: ca, patches: pa }),
            || run_surfaces(shot, rb, first + mid, ShotSlices { fine: fb, coarse: cb, patches: pb }),
        );
        return;
    }
    let Some(rec) = receiving.first_mut() else { return };
    shot.prep.prepare(first, &shot.fine.ctx.surfaces[first], rec);
    if rec.active {
        receive_surface(shot, rec, first, out);
    }
}

/// Steps 2 and 3 of a shot for surface `s` (`rec`: its step 1): its bands, on elements
/// and, in a coarse shot, on the quarters of the patches not near the shooter; then its
/// elements and patches.
fn receive_surface(shot: &Shot, rec: &Receiving, s: usize, out: ShotSlices) {
    let sm = &shot.prep.mesh.surfaces[s];
    let ShotSlices { mut fine, coarse, patches } = out;
    let mut coarse = shot.coarse.as_ref().zip(coarse);
    let near = fine_patches(coarse.as_ref().map(|(pass, _)| *pass), s, sm);
    if let Some(near) = &near {
        let everything = Rect::whole((sm.u, sm.v));
        let part = if *near == everything { Rect::whole(sm.receiver_grid()) } else { near.scaled(sm.elements) };
        shot.fine.run(s, rec, &mut fine, &[part]);
    }
    if let Some((pass, slices)) = &mut coarse {
        let grid = &pass.ctx.receivers[s];
        let (cols, rows) = grid.receiver_grid();
        match &near {
            Some(near) => pass.run(s, rec, slices, &near.scaled(grid.elements).complement(cols, rows)),
            None => pass.run(s, rec, slices, &[Rect::whole((cols, rows))]),
        }
    }
    let d = SurfaceIncrements {
        fine: fine.increments(),
        coarse: coarse.as_ref().map(|(_, slices)| slices.increments()),
        fine_patches: near,
    };
    if let Some(gather) = &shot.gather {
        gather_surface(gather, s, &d, patches);
    }
}

/// Runs `op` on every band, splitting the bands between threads (rayon) down to about
/// `BAND_GRAIN` receivers. `out` starts at receiver `base`.
pub(super) fn run_bands<F>(bands: &[Band], out: BandSlices, base: usize, op: &F)
where
    F: Fn(&Band, BandSlices, &mut TileBlocks) + Sync,
{
    if bands.len() > 1 && out.len() > BAND_GRAIN {
        let mid = bands.len() / 2;
        let split = bands[mid].start - base;
        let (a, b) = out.split_at(split);
        rayon::join(|| run_bands(&bands[..mid], a, base, op), || run_bands(&bands[mid..], b, base + split, op));
        return;
    }
    thread_local! {
        // Per thread, once: it is large, and zeroing it per run of bands would show.
        static SCRATCH: RefCell<TileBlocks> = RefCell::new(TileBlocks::new());
    }
    SCRATCH.with_borrow_mut(|scratch| {
        let mut rest = out;
        let mut offset = base;
        for (k, band) in bands.iter().enumerate() {
            let end = bands.get(k + 1).map_or(offset + rest.len(), |next| next.start);
            let (this, tail) = rest.split_at(end - offset);
            op(band, this, scratch);
            rest = tail;
            offset = end;
        }
    });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_rectangle_and_its_complement_cover_the_grid_once() {
        // A coarse shot receives the near patches on elements and the rest on quarters:
        // every cell exactly once, wherever the rectangle lies.
        let (cols, rows) = (5, 4);
        for rect in [
            Rect { columns: 1..3, rows: 1..2 },
            Rect { columns: 0..5, rows: 0..4 },
            Rect { columns: 0..1, rows: 3..4 },
            Rect { columns: 4..5, rows: 0..4 },
            Rect { columns: 2..3, rows: 0..1 },
        ] {
            let parts = rect.complement(cols, rows);
            for (i, j) in (0..rows).flat_map(|j| (0..cols).map(move |i| (i, j))) {
                let times = parts.iter().chain([&rect]).filter(|r| r.contains(i, j)).count();
                assert_eq!(times, 1, "{rect:?}: cell ({i}, {j})");
            }
        }
        assert_eq!(Rect { columns: 1..3, rows: 1..2 }.share(cols, rows), 0.1);
        assert_eq!(Rect { columns: 1..2, rows: 0..3 }.scaled([4, 2]), Rect { columns: 4..8, rows: 0..6 });
    }
}
