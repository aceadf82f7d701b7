//! Progressive-refinement radiosity (Cohen, Chen, Wallace and Greenberg 1988) with
//! substructuring (patches shoot, elements receive; Cohen, Greenberg, Immel and Brock
//! 1986), exact point-to-polygon form factors and shadow-ray visibility.
//!
//! Pure computation: no I/O, no async runtime, no HTTP. Progress, intermediate snapshots
//! and cancellation go through [`Observer`] and [`Cancel`].
//!
//! Per RGB channel: B = dB = E; repeatedly the patch with the largest unshot power
//! shoots to every receiver x on the other surfaces: B(x) += rho dB_i F(x -> i) V(x),
//! with F the exact form factor from the receiver point to the shooter's polygon and V
//! the unblocked fraction of its shadow rays. Receivers are the patch centres (the
//! seed's rule) or, on surfaces with `elements`, the element centres or vertices (see
//! `mesh`). Each element keeps its own unshot radiosity (what its receivers got); a
//! patch's is the mean of its elements', and it shoots the elements' light: receivers
//! far from it (at least `NEAR` times its size away) see it as one polygon of uniform
//! radiosity, nearer ones see blocks of its elements with their own radiosities (a
//! hierarchy of up to 2^MAX_LEVEL x 2^MAX_LEVEL blocks, refined per receiver row only
//! where the row is nearer than `NEAR` times a block's size), and its rays aim where its
//! light is (`visibility::weighted_samples`). So shots scale with the patches, accuracy with
//! the elements.
//!
//! Two accelerations keep the fixed point of the iteration (the radiosity equation):
//!
//! - Overshooting (`SolveSettings::relaxation`, `gn_render ... overshoot F`): a shot
//!   sends F times the unshot radiosity and leaves (1 - F) times it, negative, to be
//!   taken back later (over-relaxed Southwell iteration; Gortler, Cohen and Slusallek
//!   1994). F = 1.2 needs about 40% fewer shots to a threshold, and its residual, of
//!   both signs, leaves the solution nearer the converged one. Unshot power counts by
//!   size, element by element. Patches that reflect nothing are not overshot: no light
//!   comes back to them, so their debt would only cost shots.
//! - Coarse shots: once the unshot power is below `COARSE_BELOW` of the emitted power, in
//!   scenes of many patches holding several elements each, shots are received at the
//!   centres of each patch's quarters only, each standing for the elements of its
//!   quarter; but the patches next to the shooter, whose light varies too steeply
//!   across a quarter, on their elements (`COARSE_NEAR`). Every receiver of a coarse
//!   shot sees the shooter's blocks whole from nearer (`COARSE_SHOT_NEAR`).
//!
//! The solve stops when the unshot power is at most `threshold` x the emitted power,
//! after `max_shots`, or when cancelled.
//!
//! A shot runs in three steps per receiving surface, the surfaces in parallel (one
//! fork-join a shot), allocation-free once the buffers have grown:
//! 1. the shooter (and its blocks) clipped and expressed in the surface's frame
//!    (`kernel::Polygon`), the candidate occluders and their shadows on the surface's
//!    plane (`visibility`);
//! 2. per band of 8 receiver rows (in parallel on large surfaces): per tile of up to
//!    8 x 8 receivers, the shadows that meet it (none: no rays; one covering it: no form
//!    factors either), the form factors 8 receivers at a time (`kernel`, AVX-512 or AVX2
//!    where the CPU has them), point-in-shadow tests for the rays, and the receivers'
//!    radiosity (structure of arrays);
//! 3. each of its elements' and patches' share;
//!
//! then the next shooter and the unshot total, summed in a fixed order. Every receiver,
//! element and patch is computed independently given the shooter, so results are
//! bit-identical whatever the number of threads.

pub mod ambient;
pub mod contact;
pub mod formfactor;
pub mod kernel;
pub mod visibility;

/// A deterministic, dependency-free random source for the solver's unit tests.
#[cfg(test)]
mod test_rng {
    /// xorshift64, as floats in [0, 1).
    pub fn rng(seed: u64) -> impl FnMut() -> f64 {
        let mut s = seed;
        move || {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 11) as f64 / (1u64 << 53) as f64
        }
    }
}

use std::cell::RefCell;
use std::ops::Range;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use glam::DVec3;

use crate::geom::{Aabb, Parallelogram};
use crate::mesh::{Mesh, SurfaceMesh};
use crate::scene::{Scene, SolveSettings};
use kernel::{Frame, Kernel, Polygon, LANES};
use visibility::{Cast, Occluders, PlaneCoords, Shadow};

/// Cooperative cancellation: cheap to clone, checked before every shot.
#[derive(Clone, Debug, Default)]
pub struct Cancel(Arc<AtomicBool>);

impl Cancel {
    pub fn new() -> Cancel {
        Cancel::default()
    }

    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }

    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// Reported after every shot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    pub shots: u64,
    /// Unshot power / emitted power: 1 at the start, falling to the threshold.
    pub unshot_fraction: f64,
    pub elapsed: Duration,
}

impl Progress {
    /// How far a solve that stops at `threshold` (and after `max_shots`, if given) has
    /// got, in [0, 1]. The unshot fraction falls roughly geometrically from 1, so by
    /// power the measure is ln(unshot) / ln(threshold), and 1 once the unshot fraction is
    /// at or below the threshold, where the solve stops (so at threshold 1 a solve is done
    /// before its first shot); by shots it is shots / max_shots. The further of the two,
    /// so it never falls as the solve goes on.
    pub fn fraction_done(&self, threshold: f64, max_shots: Option<u64>) -> f64 {
        let unshot = self.unshot_fraction;
        let by_power = if unshot <= threshold {
            1.0
        } else if unshot.is_nan() || unshot >= 1.0 || threshold <= 0.0 {
            0.0 // no power shot yet (or not a number), or a threshold no solve reaches
        } else {
            (unshot.ln() / threshold.ln()).clamp(0.0, 1.0)
        };
        let by_shots = match max_shots {
            Some(0) => 1.0,
            Some(max) => (self.shots as f64 / max as f64).min(1.0),
            None => 0.0,
        };
        by_power.max(by_shots)
    }
}

#[cfg(test)]
mod fraction_done_tests {
    use super::Progress;
    use std::time::Duration;

    fn at(shots: u64, unshot_fraction: f64) -> Progress {
        Progress { shots, unshot_fraction, elapsed: Duration::from_secs(1) }
    }

    #[test]
    fn progress_is_logarithmic_in_the_unshot_fraction_or_counts_shots() {
        assert_eq!(at(0, 1.0).fraction_done(0.01, None), 0.0);
        assert!((at(1, 0.1).fraction_done(0.01, None) - 0.5).abs() < 1e-12);
        assert_eq!(at(1, 0.01).fraction_done(0.01, None), 1.0);
        assert_eq!(at(1, 0.001).fraction_done(0.01, None), 1.0);
        assert_eq!(at(50, 0.5).fraction_done(0.01, Some(100)), 0.5);
        assert_eq!(at(500, 0.9).fraction_done(0.01, Some(1000)), 0.5);
        assert_eq!(at(7, f64::NAN).fraction_done(0.01, Some(14)), 0.5);
        // A shot limit of 0 stops the solve before its first shot.
        assert_eq!(at(0, 1.0).fraction_done(0.01, Some(0)), 1.0);
    }

    #[test]
    fn at_threshold_1_a_solve_is_done_before_its_first_shot() {
        // The solve stops once the unshot fraction is at or below the threshold: at
        // threshold 1 that is at the start, where the unshot fraction is 1.
        assert_eq!(at(0, 1.0).fraction_done(1.0, None), 1.0);
        assert_eq!(at(0, 1.0).fraction_done(1.0, Some(1000)), 1.0);
        assert_eq!(at(3, 0.4).fraction_done(1.0, None), 1.0);
    }

    #[test]
    fn progress_never_falls_as_the_unshot_fraction_falls_and_ends_at_1() {
        for threshold in [1e-4, 0.01, 0.1, 0.5, 0.99, 1.0] {
            let mut last = 0.0;
            for k in 0..=400 {
                let unshot = 1.2 * (1e-5f64 / 1.2).powf(k as f64 / 400.0);
                let done = at(k, unshot).fraction_done(threshold, Some(1000));
                assert!((0.0..=1.0).contains(&done), "{threshold} {unshot}: {done}");
                assert!(done >= last, "threshold {threshold}: {last} then {done} at unshot {unshot}");
                if unshot <= threshold {
                    assert_eq!(done, 1.0, "threshold {threshold}, unshot {unshot}");
                }
                last = done;
            }
        }
    }
}

/// Watches a solve. Both methods run on the solving thread between shots, so they
/// should be quick (hand heavy work such as rendering a frame to another thread if the
/// solve must not wait for it).
pub trait Observer {
    fn progress(&mut self, _progress: &Progress) {}
    /// Called every `snapshot_every` shots with the solver's current state.
    fn snapshot(&mut self, _shots: u64, _solver: &Solver) {}
}

impl Observer for () {}

/// Why a solve stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    Converged,
    MaxShots,
    Cancelled,
    /// The unshot light became non-finite or grew past `DIVERGED` times the emitted
    /// power: a fault in the solve, not a result (it would run on to `max_shots`, a
    /// million shots in the service, or end "converged" on NaNs that compare false).
    Diverged,
}

/// Unshot power past this many times the emitted power means the solve diverged. With
/// reflectances below 1 and overshooting below 2 a sound solve stays near 1 (the 10k
/// Gems room that once diverged was at 1e25 two hundred shots after it left 0.06).
const DIVERGED: f64 = 1e6;

/// Why a solve stops before its next shot, if it does: `unshot` power and the patch
/// with the most (`None`: nothing left to shoot), after `shots` shots.
fn stop_before_shot(
    unshot: f64,
    shooter: Option<usize>,
    emitted: f64,
    shots: u64,
    settings: &SolveSettings,
    cancelled: bool,
) -> Option<Stop> {
    if !unshot.is_finite() || unshot > DIVERGED * emitted {
        Some(Stop::Diverged)
    } else if unshot <= settings.threshold * emitted || shooter.is_none() {
        Some(Stop::Converged)
    } else if settings.max_shots.is_some_and(|m| shots >= m) {
        Some(Stop::MaxShots)
    } else if cancelled {
        Some(Stop::Cancelled)
    } else {
        None
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct SolveStats {
    pub shots: u64,
    pub unshot_fraction: f64,
    /// The solve's wall time.
    pub seconds: f64,
    /// Receivers updated (form factors evaluated or culled as blocked), over all shots.
    pub receiver_updates: u64,
    pub stop: Stop,
}

impl SolveStats {
    /// For a solve that diverged (`Stop::Diverged`), what to tell its user: a fault in the
    /// solver, which no image of it would show.
    pub fn divergence(&self) -> Option<String> {
        (self.stop == Stop::Diverged).then(|| {
            format!(
                "internal error in the solver: the unshot light diverged after {} shots (unshot fraction {:e})",
                self.shots, self.unshot_fraction
            )
        })
    }
}

/// A finished (or stopped) solve.
#[derive(Clone, Debug)]
pub struct Solution {
    /// Radiosity per patch, in mesh order (with elements, the area-weighted mean of the
    /// patch's elements).
    pub radiosity: Vec<DVec3>,
    /// Radiosity per receiver, in mesh receiver order: patch centres, or element vertices
    /// on surfaces with `elements`. This is what images show (`render::Renderer::render`
    /// takes either slice).
    pub receiver_radiosity: Vec<DVec3>,
    pub stats: SolveStats,
}

/// How to run a solve, beyond what the scene says.
#[derive(Clone, Debug)]
pub struct SolveConfig {
    pub settings: SolveSettings,
    /// Call `Observer::snapshot` every this many shots; 0 for never.
    pub snapshot_every: u64,
}

impl SolveConfig {
    pub fn from_scene(scene: &Scene) -> SolveConfig {
        SolveConfig { settings: scene.solve.clone(), snapshot_every: scene.camera.iteration }
    }
}

/// Receiver rows per parallel work item.
const BAND_ROWS: u32 = 8;
/// Below this many receivers a range of bands is not split between threads (the 2k room
/// measured: 4096, serial, 0.075 s; 1024, 0.060 s; 400, 0.057 s; 200, no better).
const BAND_GRAIN: usize = 400;
/// Patches per partial sum of the unshot total (`Solver::find_next`).
const PATCH_CHUNK: usize = 128;
/// Finest level of a shooting patch's hierarchy (level L cuts it into up to 2^L x 2^L
/// blocks of elements).
const MAX_LEVEL: usize = 4;
/// A block of a shooting patch shoots as one polygon to receivers at least this many
/// times its size away; nearer receivers see its children (the blocks of the next level
/// within it), so a row next to one edge of a large shooter sees fine blocks there and
/// coarse ones across the rest. (3 until blocks shot whole sent their light from their
/// light's centroid, the first-order term that the extra refinement bought: at 2 the
/// element rooms move by at most 0.04% and take 20-28% less time; at 1.6 the 2k rooms
/// take 8.6-9.2% fewer instructions, the worst surfaces of seven 2k layouts move by at
/// most 0.07%, of the larger rooms by at most 0.12%; at 1.5 the worst element of the
/// closed-form test of blocks, `every_element_near_a_shooter_...`, went from 2.7e-4 to
/// 4.7e-4.)
const NEAR: f64 = 1.6;
/// `NEAR` in coarse shots (`COARSE_BELOW`), for all their receivers (those of the patches
/// next to the shooter too). What a block shot whole gets wrong is a share of the light
/// it sends, and coarse shots send the last 2% of the light; a row's refinement costs as
/// much as in the first shots. The 2k slot room: 6.6% fewer instructions. Its surfaces'
/// means, and those of 19 layouts of about 2k elements and of the 10k, 30k and 100k
/// rooms, move by at most 0.07 points.
const COARSE_SHOT_NEAR: f64 = 1.0;
/// A block of several elements whose uncovered part (`contact`) its convex cut leaves
/// more than this share of out shoots whole, and counts `SCATTERED_SIZE` times its size
/// for `Shooter::near`.
const SCATTERED: f64 = 0.1;
const SCATTERED_SIZE: f64 = 2.0;
/// A tile at least this many times its diagonal from the shooter, or from a block of it,
/// (whose polygon the tile's plane does not clip) has its form factors to it
/// interpolated from eight exact ones: their ratios to the point-to-point form factor,
/// by `serendipity_basis` (every element within 0.05% of the closed forms in
/// `tests/solver.rs`).
const FAR_TILE: f64 = 1.1;
/// Blocks a tile sorts at most into interpolated ones and ones its rows refine; with
/// more, its rows refine from the whole patch.
const MAX_TILE_BLOCKS: usize = 160;
/// Shadows a tile keeps at most; with more it keeps its surface's whole list.
const MAX_TILE_SHADOWS: usize = 64;
/// Once the unshot power is below this fraction of the emitted power, shots are
/// received at the centres of each patch's quarters only (`coarse_grid`), each standing
/// for its quarter's elements: the light still to come is a small, smooth remainder
/// whose detail within a patch no longer shows, and such a shot costs four receivers a
/// patch, not its elements. Only where patches hold
/// several elements (`COARSE_ELEMENTS` on average: else a shot costs little more) and
/// are many (`COARSE_PATCHES`: few patches are too large to stand for their elements;
/// at 104, the 2k room's, coarse shots take a quarter off its solve and move no
/// surface's mean by more than 0.2%).
const COARSE_BELOW: f64 = 0.02;
/// A coarse shot splits a patch in two along a side of at least this many elements
/// (below, a coarse receiver per quarter would cost too near a whole shot; at 6, a
/// block's face of one patch of 5 x 5 elements was one receiver, and off by 2.8%).
const COARSE_SPLIT: u32 = 5;
const COARSE_ELEMENTS: usize = 8;
const COARSE_PATCHES: usize = 100;
/// In a coarse shot, a surface's patches less than this many of their quarters' sizes
/// from the shooter take it on their elements: next to the shooter a quarter's light
/// varies steeply across it, and its centre stood for it badly. (The patches of a floor
/// that a block stands on shoot late, having less free area or light: a face of the
/// block on a floor of 16 x 16 patches of 5 x 5 elements got 4.2% too little of the
/// floor's light.) At 1 the 2k room's solve took 15% more instructions, at 0.5 7%, no
/// surface's mean more than 0.2% apart.
const COARSE_NEAR: f64 = 0.5;
/// ... if those patches are at least this share of their surface (all of it, with vertex
/// receivers: a row of vertices between the two kinds would take both). Fewer move the
/// surface's mean little and cost as much: on every surface beside the shooter, patches
/// of elements instead of a few quarters.
const COARSE_NEAR_SHARE: f64 = 0.25;

/// A band of up to `BAND_ROWS` receiver rows of one surface: receivers
/// `start .. start + rows * cols`, contiguous in receiver order; those of its columns
/// `col0 .. col1` get the shot (all but in part of a coarse shot: `Pass::run`).
#[derive(Clone, Copy, Debug)]
struct Band {
    surface: u32,
    row0: u32,
    rows: u32,
    start: usize,
    col0: u32,
    col1: u32,
}

/// Every surface's receivers (of `surfaces`, a grid of them) as bands of up to
/// `BAND_ROWS` whole rows, in surface order.
fn bands_over(surfaces: &[SurfaceMesh]) -> Vec<Band> {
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

/// What one surface needs for the solve, fixed at the start.
#[derive(Clone, Debug)]
struct SurfaceInfo {
    frame: Frame,
    /// Receiver at grid coordinates (s, t): local x = s * sx + t * tx, y = t * ty.
    sx: f64,
    tx: f64,
    ty: f64,
    reflect: DVec3,
    emission: DVec3,
    corners: [DVec3; 4],
    bounds: Aabb,
    /// The footprints of the surfaces lying on it, in its (s, t) (`contact::covers`).
    covers: Vec<contact::Quad2>,
    /// Its element-centre receivers whose elements a cover's edge crosses, by receiver.
    straddles: Vec<Straddle>,
    /// The same for its coarse receivers (patch quarters, `coarse_grid`), and per element
    /// the share of its quarter's light a coarse shot gives it (`coarse_straddles`;
    /// empty: all alike).
    coarse_straddles: Vec<Straddle>,
    coarse_weights: Vec<f64>,
    /// With vertex receivers and covers, per element the weights of its four vertices
    /// (`corner_weights`; empty: a quarter each).
    corner_weights: Vec<[f64; 4]>,
}

/// An element-centre receiver whose element a cover's edge crosses: it gets light on its
/// free share only, piece by piece of its free part.
#[derive(Clone, Copy, Debug)]
struct Straddle {
    /// Its receiver within the surface (row * columns + column).
    receiver: u32,
    /// The share of its element no cover takes.
    free: f64,
    /// The convex pieces of its free part, in the surface's (s, t) (`contact::free_pieces`):
    /// each takes its form factors at its centroid and sees the shooter from its own ray
    /// origins, and counts by its share. (One visibility for the whole element let an L's
    /// arm in a block's shadow borrow the light of the arm beside the lit face: the 2k
    /// room's floor at the short block's corner was 38% too bright in direct light.)
    pieces: [contact::Piece; contact::FREE_PIECES],
    piece_count: u8,
}

/// `pieces_of` for a receiver that straddles no cover's edge.
const NO_STRADDLE: u32 = u32::MAX;

/// The straddling receivers of a surface of element centres (`covers` in its (s, t)), for
/// shots of `rays` ray targets.
fn straddles(sm: &SurfaceMesh, covers: &[contact::Quad2], rays: u8) -> Vec<Straddle> {
    let mut out = Vec::new();
    if covers.is_empty() || !sm.has_elements || sm.vertex_receivers {
        return out;
    }
    let (cols, rows) = sm.element_grid();
    let (w, h) = (1.0 / f64::from(cols), 1.0 / f64::from(rows));
    let k = usize::from(rays.clamp(1, 4));
    let offsets = visibility::origin_offsets(k);
    let samples = &offsets[..k];
    for ((i, j), free) in free_shares(sm, covers) {
        if free <= 1e-9 || free >= 1.0 - 1e-9 {
            continue;
        }
        let (s0, t0) = (f64::from(i) * w, f64::from(j) * h);
        let (mut pieces, mut piece_count) = contact::free_pieces(s0, s0 + w, t0, t0 + h, covers, samples);
        if piece_count == 0 {
            // Next to nothing free, but some: the part beyond one edge.
            let free_point = match contact::uncovered(s0, s0 + w, t0, t0 + h, covers) {
                contact::Uncovered::Part { vertices, count, .. } => contact::centroid(&vertices[..count]),
                contact::Uncovered::Whole => (sm.receiver_s(i), sm.receiver_t(j)),
            };
            pieces[0] = contact::Piece { centroid: free_point, share: 1.0, origins: [free_point; 4] };
            piece_count = 1;
        }
        let receiver = sm.receiver(i, j) as u32 - sm.first_receiver;
        out.push(Straddle { receiver, free, pieces, piece_count: piece_count as u8 });
    }
    // In receiver order: a band finds a tile's straddles by searching for its rows.
    out.sort_unstable_by_key(|st| st.receiver);
    out
}

/// Per element (in element order) of a surface of vertex receivers that covers lie on,
/// the weights of its vertices (i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1): its free
/// share spread over its uncovered vertices. An element a block's edge crosses is shot
/// from its free part at its radiosity over that share (`prepare_shooter`); the plain
/// mean of its vertices, lit where they are free, made a sliver's free part shine
/// hundreds of times brighter than its light, and the 10k Gems room with vertex
/// receivers diverged between the floor and the tall block's face. Empty if nothing
/// lies on the surface.
fn corner_weights(sm: &SurfaceMesh, covers: &[contact::Quad2]) -> Vec<[f64; 4]> {
    if covers.is_empty() || !sm.has_elements || !sm.vertex_receivers {
        return Vec::new();
    }
    free_shares(sm, covers)
        .map(|((i, j), free)| {
            let corners = [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
                .map(|(i, j)| !contact::is_covered(sm.receiver_s(i), sm.receiver_t(j), covers));
            let open = corners.iter().filter(|&&c| c).count();
            if open == 0 || free >= 1.0 - 1e-9 {
                [0.25 * free.min(1.0); 4]
            } else {
                corners.map(|c| if c { free / open as f64 } else { 0.0 })
            }
        })
        .collect()
}

/// A surface's elements in element order (patch by patch, row by row within a patch):
/// each one's (i, j) in the element grid and the share of it no cover takes.
fn free_shares<'a>(sm: &'a SurfaceMesh, covers: &'a [contact::Quad2]) -> impl Iterator<Item = ((u32, u32), f64)> + 'a {
    let (cols, rows) = sm.element_grid();
    let (w, h) = (1.0 / f64::from(cols), 1.0 / f64::from(rows));
    let [m, n] = sm.elements;
    (0..sm.v)
        .flat_map(move |pj| {
            (0..sm.u).flat_map(move |pi| (0..n).flat_map(move |b| (0..m).map(move |a| (pi * m + a, pj * n + b))))
        })
        .map(move |(i, j)| {
            let (s0, t0) = (f64::from(i) * w, f64::from(j) * h);
            ((i, j), contact::free_share(s0, s0 + w, t0, t0 + h, covers))
        })
}

/// A coarse shot's view of a surface that others lie on (`covers`): its quarters (of
/// `coarse`) that a cover's edge crosses, which take their light piece by piece of their
/// free part as straddling elements do, and per element (of `sm`) its share of its
/// quarter's light: its free share over the mean of its quarter's elements'. (A quarter
/// seen from its centre alone went dark if the centre lay under a block, and lit the
/// elements under a block if not: its elements beside the tall block of the Gems room
/// were up to 12% off.) No weights if no quarter needs them.
fn coarse_straddles(
    sm: &SurfaceMesh,
    coarse: &SurfaceMesh,
    covers: &[contact::Quad2],
    rays: u8,
) -> (Vec<Straddle>, Vec<f64>) {
    let straddling = straddles(coarse, covers, rays);
    if straddling.is_empty() {
        return (straddling, Vec::new());
    }
    let mut free = Vec::with_capacity(sm.element_count());
    let mut quarter_of = Vec::with_capacity(sm.element_count());
    let mut quarter = vec![(0.0, 0u32); coarse.receiver_count()];
    for ((i, j), f) in free_shares(sm, covers) {
        let q = coarse_receiver(sm, coarse, i, j) - coarse.first_receiver as usize;
        (quarter[q].0, quarter[q].1) = (quarter[q].0 + f, quarter[q].1 + 1);
        free.push(f);
        quarter_of.push(q);
    }
    for (f, &q) in free.iter_mut().zip(&quarter_of) {
        let mean = quarter[q].0 / f64::from(quarter[q].1.max(1));
        *f = if mean > 1e-9 { *f / mean } else { 0.0 };
    }
    (straddling, free)
}

/// `Receiving::polygon_of` for a block no row of the surface refines to, and for one
/// some row may refine to (so its children may have polygons) wholly behind the plane.
const NO_POLYGON: u16 = u16::MAX;
const BEHIND: u16 = u16::MAX - 1;

/// One receiving surface's part of a shot.
#[derive(Clone, Debug, Default)]
struct Receiving {
    /// The surface gets light this shot.
    active: bool,
    /// Levels of the shooter's hierarchy prepared for it (1: the whole patch only).
    levels: usize,
    /// The shooter's blocks as polygons in its frame, and per block of the prepared
    /// levels where its polygon is (`BEHIND`: wholly behind the surface's plane;
    /// `NO_POLYGON`: never refined to for this surface: its parent is at least
    /// `Shooter::near` times its size away from the whole surface). (Kept from shot to
    /// shot: no allocation once grown.)
    polygons: Vec<Polygon>,
    polygon_of: Vec<u16>,
    /// The surfaces that may block its rays, and their shadows on its plane.
    candidates: Vec<u32>,
    shadows: Vec<Shadow>,
    /// Some ray target has no shadow projection: trace its rays.
    trace: bool,
    /// The shot's ray targets as this surface's receivers aim at them: those behind its
    /// plane moved onto the part of the shooter in front (`target_in_front`), or for a
    /// shooter with elements partly behind it or covered, at the light of the part in
    /// front (`Shooter::aim_in_front`).
    targets: [DVec3; 4],
    /// Each target's share of the light the surface gets (`Shooter::aim_in_front`).
    weights: [f64; 4],
    /// The targets and the shooter's normal in the surface's frame, to weight each ray
    /// by the light it stands for.
    targets_local: [DVec3; 4],
    shooter_normal: DVec3,
    /// The shooter as a point in the surface's frame, for the point-to-point form factor
    /// far tiles interpolate against.
    point: PointShooter,
    /// Where the shooter's plane crosses the surface: `[a, b, c]` with `a s + b t + c`
    /// the height above that plane at (s, t). A receiver whose cell it crosses gets the
    /// light on its part in front only.
    horizon: Option<[f64; 3]>,
}

impl Receiving {
    /// Block `b`'s polygon, if it has one for this surface.
    #[inline(always)]
    fn polygon(&self, b: usize) -> Option<&Polygon> {
        self.polygons.get(usize::from(*self.polygon_of.get(b)?))
    }
}

/// A block of the shooting patch's elements, shooting as one polygon.
#[derive(Clone, Copy, Debug)]
struct Block {
    /// The polygon its light leaves from: its corners (the first four; for a block of
    /// several elements, moved by its light's centroid less its centre), or where a
    /// surface lies on part of it (`contact`), the part beyond that surface's edge
    /// (`shape[..shape_len]`).
    shape: [DVec3; contact::PART_VERTICES],
    shape_len: u8,
    /// What it sends: the relaxation factor times its elements' mean unshot radiosity.
    power: DVec3,
    /// The visibility target (stratum) its rays go to.
    stratum: u8,
    /// Its level, its box and longest edge (a row at least `Shooter::near` times that
    /// away sees it whole), and its blocks at the next level (none for a single element).
    level: u8,
    bounds: Aabb,
    size: f64,
    children: [u16; 4],
    child_count: u8,
    /// Its centre and area: the block as a point, for interpolated form factors (of
    /// `shape`).
    center: DVec3,
    area: f64,
}

impl Block {
    fn shape(&self) -> &[DVec3] {
        &self.shape[..usize::from(self.shape_len)]
    }
}

/// The shooter of the current shot.
#[derive(Clone, Debug)]
struct Shooter {
    center: DVec3,
    bounds: Aabb,
    /// Ray targets on the shooter for element-vertex receivers, and their weights.
    samples: [DVec3; 4],
    weights: [f64; 4],
    sample_count: usize,
    /// `blocks[level_start[l]..level_start[l + 1]]`: level l's blocks (level 0: the
    /// whole patch).
    level_start: [usize; MAX_LEVEL + 2],
    /// The longest block edge at each level.
    level_size: [f64; MAX_LEVEL + 1],
    levels: usize,
    blocks: Vec<Block>,
    /// A block shoots whole to receivers at least this many times its size away: `NEAR`,
    /// or in a coarse shot `COARSE_SHOT_NEAR`.
    near: f64,
    /// Its rays aim where its light is (`samples` weighted), and surfaces lie on part of
    /// it: surfaces that see only part of its light aim at that part (`aim_in_front`).
    weighted: bool,
    covered: bool,
}

impl Shooter {
    fn new() -> Shooter {
        Shooter {
            center: DVec3::ZERO,
            bounds: Aabb::EMPTY,
            samples: [DVec3::ZERO; 4],
            weights: [0.0; 4],
            sample_count: 0,
            level_start: [0; MAX_LEVEL + 2],
            level_size: [0.0; MAX_LEVEL + 1],
            levels: 0,
            blocks: Vec::new(),
            near: NEAR,
            weighted: false,
            covered: false,
        }
    }

    /// Ray targets and weights for a receiving surface on `plane` that this shooter lies
    /// partly behind, or that sees it around covers: per stratum, the centroid of the
    /// light of its finest blocks (their uncovered parts) in front of the plane, and the
    /// stratum's share of that light. A stratum's centroid over the whole patch can lie
    /// behind the plane or under a block that hides the rest of the stratum from it (a
    /// face across a slot from a block saw a floor patch's light through targets under
    /// the block: 28% dark). `None` where no light is in front.
    fn aim_in_front(&self, plane: &Parallelogram, scale: f64, targets: &mut [DVec3; 4]) -> Option<[f64; 4]> {
        let finest = &self.blocks[self.level_start[self.levels - 1]..self.level_start[self.levels]];
        let (mut weight, mut moment) = ([0.0f64; 4], [DVec3::ZERO; 4]);
        for block in finest {
            if plane.distance(block.center) <= 1e-6 * scale {
                continue;
            }
            let q = usize::from(block.stratum);
            let v = block.power.abs().element_sum() * block.area;
            weight[q] += v;
            moment[q] += v * block.center;
        }
        let total: f64 = weight[..self.sample_count].iter().sum();
        if !(total > 0.0 && total.is_finite()) {
            return None;
        }
        let mut weights = [0.0; 4];
        for q in 0..self.sample_count {
            if weight[q] > 0.0 {
                targets[q] = moment[q] / weight[q];
            }
            weights[q] = weight[q] / total;
        }
        Some(weights)
    }

    /// The coarsest level whose blocks are at most 1/`near` of `distance` (the finest
    /// level if none is), among the first `levels`.
    fn level_for(&self, distance: f64, levels: usize) -> usize {
        (0..levels).find(|&l| self.near * self.level_size[l] <= distance).unwrap_or(levels - 1)
    }
}

/// The progressive-refinement state: radiosity per receiver, unshot radiosity per
/// element, and radiosity and unshot radiosity per patch.
pub struct Solver<'m> {
    mesh: &'m Mesh,
    shadow_rays: u8,
    /// Each shot sends this times the shooter's unshot radiosity (see `run`).
    relaxation: f64,
    kernel: Kernel,
    /// Per patch: reflectance and emission, copied from the material.
    reflect: Vec<DVec3>,
    emission: Vec<DVec3>,
    radiosity: Vec<DVec3>,
    unshot: Vec<DVec3>,
    /// Per element (patch by patch): unshot radiosity; a patch's is their mean.
    element_unshot: Channels,
    /// Per patch: its unshot power, sum over its elements of area x |unshot| (over
    /// channels). Shooters are chosen, and the solve stopped, by it.
    patch_power: Vec<f64>,
    /// Per receiver, by channel (structure of arrays, so a row of receivers updates in
    /// three vector operations).
    receiver_radiosity: Channels,
    /// Per receiver: what the last shot added (valid where it was received: on the
    /// surfaces that got light, in a coarse shot only on their patches near the shooter).
    delta: Channels,
    /// Coarse shots: per surface its coarse receivers (the centres of each patch's
    /// quarters: `coarse_grid`), the bands over them, and what the last coarse shot
    /// added to each (valid on the quarters it was received on).
    coarse_surfaces: Vec<SurfaceMesh>,
    coarse_bands: Vec<Band>,
    coarse_delta: Channels,
    /// Per coarse receiver: what coarse shots added, not yet in `receiver_radiosity`
    /// (added to the receivers in its quarter of the patch when they are read).
    pending: Channels,
    surfaces: Vec<SurfaceInfo>,
    bands: Vec<Band>,
    occluders: Occluders,
    /// The current shot.
    shooter: Shooter,
    /// Per surface, for the current shot.
    receiving: Vec<Receiving>,
    /// Total unshot power and the patch with the most, kept current.
    next: (f64, Option<usize>),
    /// The scene's size, for relative tolerances.
    scale: f64,
    /// Sum over patches and channels of E x A.
    emitted_power: f64,
    shots: u64,
    receiver_updates: u64,
}

impl<'m> Solver<'m> {
    pub fn new(scene: &Scene, mesh: &'m Mesh) -> Solver<'m> {
        let material_of = |p: usize| &scene.materials[mesh.surfaces[mesh.patch_surface[p] as usize].material as usize];
        let n = mesh.patch_count();
        let reflect: Vec<DVec3> = (0..n).map(|p| material_of(p).reflect).collect();
        let emission: Vec<DVec3> = (0..n).map(|p| material_of(p).emission).collect();
        let mut surfaces: Vec<SurfaceInfo> = mesh
            .surfaces
            .iter()
            .map(|sm| {
                let material = &scene.materials[sm.material as usize];
                surface_info(sm, material.reflect, material.emission)
            })
            .collect();
        let mut receiver_radiosity = Channels::with_capacity(mesh.receiver_count());
        let mut element_unshot = Channels::with_capacity(mesh.element_count());
        let bands = bands_over(&mesh.surfaces);
        let mut bounds = Aabb::EMPTY;
        for (sm, info) in mesh.surfaces.iter().zip(&surfaces) {
            receiver_radiosity.extend(info.emission, sm.receiver_count());
            element_unshot.extend(info.emission, sm.element_count());
            bounds = bounds.union(info.bounds);
        }
        let scale = bounds.extent().max_element().max(bounds.min.abs().max(bounds.max.abs()).max_element());
        let occluders = Occluders::new(mesh);
        for (r, info) in surfaces.iter_mut().enumerate() {
            info.covers = contact::covers(occluders.bvh(), r, scale);
            info.straddles = straddles(&mesh.surfaces[r], &info.covers, scene.solve.shadow_rays);
            info.corner_weights = corner_weights(&mesh.surfaces[r], &info.covers);
        }
        // An emitter that others lie on emits from its free part only: each element starts
        // at its free share of the emission, each patch at its elements' mean, and only
        // that counts as emitted (else an element half under a cover, which shoots from
        // its free part, would send its whole emission through it: twice the light).
        let mut emitted = emission.clone();
        for (sm, info) in mesh.surfaces.iter().zip(&surfaces) {
            if info.covers.is_empty() || info.emission == DVec3::ZERO {
                continue;
            }
            let per_patch = (sm.elements[0] * sm.elements[1]) as usize;
            for (k, ((i, j), share)) in free_shares(sm, &info.covers).enumerate() {
                let e = sm.first_element as usize + k;
                for c in [&mut element_unshot.r, &mut element_unshot.g, &mut element_unshot.b] {
                    c[e] *= share;
                }
                if !sm.vertex_receivers {
                    let q = sm.receiver(i, j);
                    for c in [&mut receiver_radiosity.r, &mut receiver_radiosity.g, &mut receiver_radiosity.b] {
                        c[q] *= share;
                    }
                }
                emitted[sm.first_patch as usize + k / per_patch] -= info.emission * ((1.0 - share) / per_patch as f64);
            }
        }
        let emitted_power = emitted.iter().zip(&mesh.patch_area).map(|(e, a)| e.element_sum() * a).sum();
        let coarse_surfaces = coarse_grid(mesh);
        for (r, info) in surfaces.iter_mut().enumerate() {
            (info.coarse_straddles, info.coarse_weights) =
                coarse_straddles(&mesh.surfaces[r], &coarse_surfaces[r], &info.covers, scene.solve.shadow_rays);
        }
        let coarse_count = coarse_surfaces.iter().map(SurfaceMesh::receiver_count).sum();
        let coarse_bands = bands_over(&coarse_surfaces);
        let mut solver = Solver {
            mesh,
            shadow_rays: scene.solve.shadow_rays,
            relaxation: relaxation(scene.solve.relaxation),
            kernel: Kernel::detect(),
            radiosity: emitted.clone(),
            patch_power: emitted.iter().zip(&mesh.patch_area).map(|(e, a)| e.abs().element_sum() * a).collect(),
            unshot: emitted,
            reflect,
            emission,
            element_unshot,
            receiver_radiosity,
            delta: Channels::zeros(mesh.receiver_count()),
            coarse_surfaces,
            coarse_bands,
            coarse_delta: Channels::zeros(coarse_count),
            pending: Channels::zeros(coarse_count),
            receiving: vec![Receiving::default(); mesh.surfaces.len()],
            surfaces,
            bands,
            occluders,
            shooter: Shooter::new(),
            next: (0.0, None),
            scale,
            emitted_power,
            shots: 0,
            receiver_updates: 0,
        };
        solver.find_next();
        solver
    }

    pub fn mesh(&self) -> &Mesh {
        self.mesh
    }

    pub fn shots(&self) -> u64 {
        self.shots
    }

    /// Radiosity per patch so far.
    pub fn radiosity(&self) -> &[DVec3] {
        &self.radiosity
    }

    /// Radiosity per receiver so far (patch centres, or element vertices on surfaces
    /// with `elements`).
    pub fn receiver_radiosity(&self) -> Vec<DVec3> {
        receivers_with_pending(
            self.mesh,
            &self.receiver_radiosity,
            (&self.coarse_surfaces, &self.surfaces),
            &self.pending,
        )
    }

    /// Unshot radiosity per patch (negative where overshooting sent more than came in).
    pub fn unshot(&self) -> &[DVec3] {
        &self.unshot
    }

    pub fn reflect(&self) -> &[DVec3] {
        &self.reflect
    }

    pub fn emission(&self) -> &[DVec3] {
        &self.emission
    }

    pub fn emitted_power(&self) -> f64 {
        self.emitted_power
    }

    /// Total unshot power (over patches and channels, by size) and the patch with the
    /// most.
    fn unshot_power(&self) -> (f64, Option<usize>) {
        self.next
    }

    pub fn unshot_fraction(&self) -> f64 {
        if self.emitted_power > 0.0 {
            self.unshot_power().0 / self.emitted_power
        } else {
            0.0
        }
    }

    /// The ambient estimate for display (Cohen et al.); it never changes the solution.
    pub fn ambient(&self) -> DVec3 {
        ambient::ambient(&self.mesh.patch_area, &self.reflect, &self.unshot)
    }

    /// Radiosity per patch with the ambient estimate added, for intermediate images.
    pub fn radiosity_with_ambient(&self) -> Vec<DVec3> {
        ambient::with_ambient(&self.radiosity, &self.reflect, self.ambient())
    }

    /// Radiosity per receiver with the ambient estimate added, for intermediate images.
    pub fn receiver_radiosity_with_ambient(&self) -> Vec<DVec3> {
        let ambient = self.ambient();
        let mut out = self.receiver_radiosity();
        for (sm, info) in self.mesh.surfaces.iter().zip(&self.surfaces) {
            let range = sm.first_receiver as usize..sm.first_receiver as usize + sm.receiver_count();
            for b in &mut out[range] {
                *b += info.reflect * ambient;
            }
        }
        out
    }

    /// Shoots the patch with the most unshot power. Returns it, or `None` if nothing is
    /// left to shoot.
    pub fn shoot_next(&mut self) -> Option<usize> {
        let (_, shooter) = self.unshot_power();
        let shooter = shooter?;
        self.shoot(shooter);
        Some(shooter)
    }

    /// Shoots patch `shooter`'s unshot radiosity (times the relaxation factor, if it
    /// reflects any light) to every
    /// receiver on other surfaces.
    pub fn shoot(&mut self, shooter: usize) {
        let mesh = self.mesh;
        // A patch that reflects nothing never gets light back, so overshooting it would
        // only leave a debt for it to shoot back: it shoots exactly its unshot light.
        let omega = if self.reflect[shooter].max_element() > 0.0 { self.relaxation } else { 1.0 };
        let rays = self.shadow_rays;
        let shooter_surface = mesh.patch_surface[shooter] as usize;
        let corners = mesh.patch_corners(shooter);
        let normal = mesh.patch_normal(shooter);
        let coarse = mesh.patch_count() >= COARSE_PATCHES
            && mesh.element_count() >= COARSE_ELEMENTS * mesh.patch_count()
            && self.unshot_fraction() < COARSE_BELOW;
        self.prepare_shooter(shooter, omega);
        self.shooter.near = if coarse { COARSE_SHOT_NEAR } else { NEAR };
        let shot = &self.shooter;

        // Per receiving surface, the surfaces in parallel (`run_surfaces`): (1) what the
        // surface receives: the shooter's blocks clipped to its plane, its candidate
        // occluders and their shadows; (2) its receivers, band by band (in a coarse
        // shot, the patch quarters but near the shooter: `run_surfaces`); (3) its
        // elements and patches gather the increments. One
        // fork-join a shot, not one a step: no surface waits for the slowest one's
        // step before.
        let prep = ReceivingContext {
            mesh,
            occluders: &self.occluders,
            shooter_shape: &mesh.surfaces[shooter_surface].shape,
            shooter_surface,
            corners,
            normal,
            any_power: shot.blocks.iter().any(|b| b.power.abs().max_element() > 0.0),
            shot,
            rays,
            scale: self.scale,
        };
        let fine = ShotContext {
            mesh,
            receivers: &mesh.surfaces,
            surfaces: &self.surfaces,
            shooter: &self.shooter,
            rays,
            kernel: self.kernel,
            coarse: false,
        };
        let shot = Shot {
            prep,
            gather: GatherContext {
                mesh,
                coarse: coarse.then_some(&self.coarse_surfaces[..]),
                surfaces: &self.surfaces,
                kernel: self.kernel,
            },
            fine: Pass { ctx: fine, bands: &self.bands },
            coarse: coarse.then(|| Pass {
                ctx: ShotContext { receivers: &self.coarse_surfaces, coarse: true, ..fine },
                bands: &self.coarse_bands,
            }),
        };
        let u = &mut self.element_unshot;
        let out = ShotSlices {
            fine: PassSlices::of(&mut self.receiver_radiosity, &mut self.delta),
            coarse: coarse.then(|| PassSlices::of(&mut self.pending, &mut self.coarse_delta)),
            patches: GatherSlices {
                radiosity: &mut self.radiosity,
                unshot: &mut self.unshot,
                power: &mut self.patch_power,
                ur: &mut u.r,
                ug: &mut u.g,
                ub: &mut u.b,
            },
        };
        run_surfaces(&shot, &mut self.receiving, 0, out);
        let updates: u64 = mesh
            .surfaces
            .iter()
            .zip(&self.receiving)
            .filter(|(_, r)| r.active)
            .map(|(s, _)| s.receiver_count() as u64)
            .sum();

        // The shooter keeps what it overshot (negative unshot radiosity, taken back by
        // later shots); the next shooter.
        let sm = &mesh.surfaces[shooter_surface];
        let first = sm.patch_first_element(shooter - sm.first_patch as usize);
        let count = (sm.elements[0] * sm.elements[1]) as usize;
        for channel in [&mut self.element_unshot.r, &mut self.element_unshot.g, &mut self.element_unshot.b] {
            for u in &mut channel[first..first + count] {
                *u *= 1.0 - omega;
            }
        }
        self.unshot[shooter] *= 1.0 - omega;
        self.patch_power[shooter] *= (1.0 - omega).abs();
        self.find_next();
        self.shots += 1;
        self.receiver_updates += updates;
    }

    /// Fills `self.shooter` for patch `shooter`: its blocks at every level with their
    /// powers, and its ray targets.
    fn prepare_shooter(&mut self, shooter: usize, omega: f64) {
        let mesh = self.mesh;
        let (s, pi, pj) = mesh.patch_coords(shooter);
        let sm = &mesh.surfaces[s];
        let covers = &self.surfaces[s].covers;
        let corners = mesh.patch_corners(shooter);
        let (origin, es, et) = (corners[0], corners[1] - corners[0], corners[3] - corners[0]);
        let [m, n] = sm.elements;
        let first = sm.patch_first_element(shooter - sm.first_patch as usize);
        let u = &self.element_unshot;
        let unshot_of = |i: u32, j: u32| u.get(first + (j * m + i) as usize);
        let rays = self.shadow_rays;
        let shot = &mut self.shooter;
        shot.center = mesh.patch_center[shooter];
        shot.bounds = Aabb::from_points(&corners);
        // Ray targets: for a patch with elements, where its unshot light is.
        let (samples, weights, count) = if sm.has_elements && rays > 0 {
            visibility::weighted_samples(rays, &corners, m, n, &|i, j| unshot_of(i, j).abs().element_sum())
        } else {
            let (samples, count) = visibility::shooter_samples(rays.max(1), &corners);
            (samples, visibility::equal_weights(count), count)
        };
        (shot.samples, shot.weights, shot.sample_count) = (samples, weights, count);
        shot.weighted = sm.has_elements && rays > 0;
        shot.covered = !covers.is_empty();
        let (ks, kt) = visibility::strata(count, es.length() >= et.length());
        // Blocks, level by level: level l cuts the M x N elements into up to 2^l x 2^l.
        shot.blocks.clear();
        shot.levels = 0;
        for level in 0..=MAX_LEVEL {
            let (parts_s, parts_t) = ((1u32 << level).min(m), (1u32 << level).min(n));
            shot.level_start[level] = shot.blocks.len();
            let mut size: f64 = 0.0;
            for b in 0..parts_t {
                let (j0, j1) = (b * n / parts_t, (b + 1) * n / parts_t);
                for a in 0..parts_s {
                    let (i0, i1) = (a * m / parts_s, (a + 1) * m / parts_s);
                    let (mut sum, mut weight, mut moment_s, mut moment_t) = (DVec3::ZERO, 0.0, 0.0, 0.0);
                    for j in j0..j1 {
                        for i in i0..i1 {
                            let u = unshot_of(i, j);
                            sum += u;
                            let w = u.element_sum();
                            weight += w;
                            moment_s += w * (f64::from(i) + 0.5);
                            moment_t += w * (f64::from(j) + 0.5);
                        }
                    }
                    let mean = sum / f64::from((i1 - i0) * (j1 - j0));
                    let (s0, s1) = (f64::from(i0) / f64::from(m), f64::from(i1) / f64::from(m));
                    let (t0, t1) = (f64::from(j0) / f64::from(n), f64::from(j1) / f64::from(n));
                    let p = |s: f64, t: f64| origin + s * es + t * et;
                    let (cs, ct) = (0.5 * (s0 + s1), 0.5 * (t0 + t1));
                    let stratum =
                        ((ct * kt as f64) as usize).min(kt - 1) * ks + ((cs * ks as f64) as usize).min(ks - 1);
                    let corners = [p(s0, t0), p(s1, t0), p(s1, t1), p(s0, t1)];
                    let block_size = ((s1 - s0) * es).length().max(((t1 - t0) * et).length());
                    let area = ((s1 - s0) * es).cross((t1 - t0) * et).length();
                    let mut block = Block {
                        shape: [corners[0], corners[1], corners[2], corners[3], corners[3], corners[3]],
                        shape_len: 4,
                        power: mean * omega,
                        stratum: stratum as u8,
                        level: level as u8,
                        bounds: Aabb::from_points(&corners),
                        size: block_size,
                        children: [0; 4],
                        child_count: 0,
                        center: p(cs, ct),
                        area,
                    };
                    let mut cut = false;
                    if !covers.is_empty() {
                        // In the surface's (s, t): its light leaves from its uncovered part.
                        let (u, v) = (f64::from(sm.u), f64::from(sm.v));
                        let (i, j) = (f64::from(pi), f64::from(pj));
                        let (a0, a1, b0, b1) = ((i + s0) / u, (i + s1) / u, (j + t0) / v, (j + t1) / v);
                        let single = (i1 - i0) * (j1 - j0) == 1;
                        let part = if sm.has_elements { contact::uncovered_exact } else { contact::uncovered };
                        match part(a0, a1, b0, b1, covers) {
                            contact::Uncovered::Part { ratio, free, .. }
                                if !single && ratio < (1.0 - SCATTERED) * free =>
                            {
                                // Its one convex part would move much of the light to the
                                // wrong place (wholly behind a plane the free part is in
                                // front of, say): it shoots from all of itself, and nearer
                                // rows see its children, whose parts fit better.
                                block.size *= SCATTERED_SIZE;
                            }
                            contact::Uncovered::Part { vertices, count, ratio, .. } => {
                                for (k, &(a, b)) in vertices[..count].iter().enumerate() {
                                    block.shape[k] = sm.shape.point(a, b);
                                }
                                block.shape_len = count as u8;
                                let (ca, cb) = contact::centroid(&vertices[..count]);
                                block.center = sm.shape.point(ca, cb);
                                block.area = area * ratio;
                                block.power = mean * omega / ratio;
                                cut = true;
                            }
                            contact::Uncovered::Whole => {}
                        }
                    }
                    // A block of several elements, shot whole from rows at least `near` of
                    // its sizes away, sends its light from where its light is: moved by its
                    // light's centroid. To first order in the form factor's variation over
                    // the block, that is the light of its elements one by one (the light of
                    // y is B(y) f(y), f(y) ~ f(c) (1 + g.(y - c)): the sum is B A f(c) (1 +
                    // g.d), d the light's centroid less c), where its mean from its centre
                    // missed the g.d term: when a block's brighter part is also the nearer
                    // (a wall's top, seen from the ceiling), too little. Not for a block a
                    // cover cuts (its shape is its free part). The centroid is of the light
                    // summed over channels, and kept within the block (overshooting leaves
                    // unshot light of both signs, whose centroid can lie outside). A block
                    // whose light is a debt (negative: overshot) is shifted as well: it
                    // takes back light that went out from its light's centroid; taken
                    // back from its centre, each debt left the shift's correction behind
                    // once more, and the converged light depended on the overshoot (the
                    // Graphics Gems room's ceiling, solved to 1e-5, +0.74% with `overshoot
                    // 1.6` against +0.08% with 1.0; now +0.24%).
                    if (i1 - i0) * (j1 - j0) > 1 && !cut && weight != 0.0 {
                        let ds = (moment_s / weight / f64::from(m) - cs).clamp(-(s1 - s0) / 2.0, (s1 - s0) / 2.0);
                        let dt = (moment_t / weight / f64::from(n) - ct).clamp(-(t1 - t0) / 2.0, (t1 - t0) / 2.0);
                        let shift = ds * es + dt * et;
                        for v in &mut block.shape[..4] {
                            *v += shift;
                        }
                        block.center += shift;
                    }
                    size = size.max(block.size);
                    shot.blocks.push(block);
                    // Its parent: the block of the level above holding its first element
                    // (the levels nest: level l's cuts are among level l + 1's); unless
                    // that is a single element, which the next level only repeats.
                    if level > 0 {
                        let (above_s, above_t) = ((1u32 << (level - 1)).min(m), (1u32 << (level - 1)).min(n));
                        let (pa, pb) = (part_of(i0, m, above_s), part_of(j0, n, above_t));
                        let single = (pa + 1) * m / above_s - pa * m / above_s == 1
                            && (pb + 1) * n / above_t - pb * n / above_t == 1;
                        if !single {
                            let parent = shot.level_start[level - 1] + (pb * above_s + pa) as usize;
                            let child = (shot.blocks.len() - 1) as u16;
                            let up = &mut shot.blocks[parent];
                            up.children[usize::from(up.child_count)] = child;
                            up.child_count += 1;
                        }
                    }
                }
            }
            shot.level_size[level] = size;
            shot.levels = level + 1;
            if parts_s == m && parts_t == n {
                break;
            }
        }
        shot.level_start[shot.levels] = shot.blocks.len();
        // A patch without elements that surfaces lie on: its rays aim at the centre of
        // its uncovered part, not at points under the covers (whose rays the surface on
        // them blocks).
        if !shot.weighted && !covers.is_empty() {
            let free = shot.blocks[0].center;
            shot.center = free;
            for sample in &mut shot.samples[..count] {
                let (a, b) = sm.shape.coords(*sample);
                if contact::is_covered(a, b, covers) {
                    *sample = free;
                }
            }
        }
    }

    /// The unshot total and the next shooter (`self.next`), from the patches' unshot
    /// power, in patch order (ties go to the lower index); the total summed in partial
    /// sums of `PATCH_CHUNK` patches (less rounding than one running sum).
    fn find_next(&mut self) {
        let mut total = 0.0;
        let mut best: Option<(f64, usize)> = None;
        for (c, chunk) in self.patch_power.chunks(PATCH_CHUNK).enumerate() {
            let mut sum = 0.0;
            for (k, &power) in chunk.iter().enumerate() {
                // Negative unshot radiosity (overshot) counts by its size.
                sum += power;
                if power > 0.0 && best.is_none_or(|(b, _)| power > b) {
                    best = Some((power, c * PATCH_CHUNK + k));
                }
            }
            total += sum;
        }
        self.next = (total, best.map(|(_, p)| p));
    }

    /// Runs to a stop (threshold, maximum shots or cancellation), reporting to `observer`.
    /// Each shot's steps run in parallel on the current rayon pool: call it on a thread of
    /// that pool (`ThreadPool::install`), as the service and the command line do; from
    /// another thread every step is a cold hand-off to the pool (5-10% slower).
    pub fn run(mut self, config: &SolveConfig, observer: &mut dyn Observer, cancel: &Cancel) -> Solution {
        let start = Instant::now();
        let settings = &config.settings;
        self.relaxation = relaxation(settings.relaxation);
        let stop = loop {
            let (unshot, shooter) = self.unshot_power();
            let cancelled = cancel.is_cancelled();
            if let Some(stop) = stop_before_shot(unshot, shooter, self.emitted_power, self.shots, settings, cancelled) {
                break stop;
            }
            if let Some(p) = shooter {
                self.shoot(p);
            }
            let progress =
                Progress { shots: self.shots, unshot_fraction: self.unshot_fraction(), elapsed: start.elapsed() };
            observer.progress(&progress);
            if config.snapshot_every > 0 && self.shots.is_multiple_of(config.snapshot_every) {
                observer.snapshot(self.shots, &self);
            }
        };
        let stats = SolveStats {
            shots: self.shots,
            unshot_fraction: self.unshot_fraction(),
            seconds: start.elapsed().as_secs_f64(),
            receiver_updates: self.receiver_updates,
            stop,
        };
        let receiver_radiosity = receivers_with_pending(
            self.mesh,
            &self.receiver_radiosity,
            (&self.coarse_surfaces, &self.surfaces),
            &self.pending,
        );
        Solution { radiosity: self.radiosity, receiver_radiosity, stats }
    }
}

/// Solves a scene with its own settings.
pub fn solve(scene: &Scene, mesh: &Mesh, observer: &mut dyn Observer, cancel: &Cancel) -> Solution {
    Solver::new(scene, mesh).run(&SolveConfig::from_scene(scene), observer, cancel)
}

/// The relaxation factor used for a requested one: within [1, 1.9] (over-relaxed
/// Southwell iteration converges for factors below 2; 1 is classic progressive
/// refinement).
fn relaxation(requested: f64) -> f64 {
    if requested.is_finite() {
        requested.clamp(1.0, 1.9)
    } else {
        1.0
    }
}

fn surface_info(sm: &SurfaceMesh, reflect: DVec3, emission: DVec3) -> SurfaceInfo {
    let shape = &sm.shape;
    let axis_x = shape.edge_s.normalize();
    let frame = Frame { origin: shape.origin, axis_x, axis_y: shape.normal.cross(axis_x), normal: shape.normal };
    let corners = shape.corners();
    SurfaceInfo {
        frame,
        sx: shape.edge_s.dot(axis_x),
        tx: shape.edge_t.dot(axis_x),
        ty: shape.edge_t.dot(frame.axis_y),
        reflect,
        emission,
        corners,
        bounds: Aabb::from_points(&corners),
        covers: Vec::new(),
        coarse_straddles: Vec::new(),
        coarse_weights: Vec::new(),
        corner_weights: Vec::new(),
        straddles: Vec::new(),
    }
}

/// Per surface, its coarse receivers: the centres of each patch's quarters (halves or
/// the centre, where a patch is under `COARSE_SPLIT` elements across), numbered after
/// each other.
fn coarse_grid(mesh: &Mesh) -> Vec<SurfaceMesh> {
    let mut next = 0;
    mesh.surfaces
        .iter()
        .map(|sm| {
            let coarse = SurfaceMesh {
                elements: sm.elements.map(|k| if k >= COARSE_SPLIT { 2 } else { 1 }),
                vertex_receivers: false,
                first_element: next,
                first_receiver: next,
                ..sm.clone()
            };
            next += coarse.receiver_count() as u32;
            coarse
        })
        .collect()
}

/// The coarse receiver (of `coarse`, surface `sm`'s coarse grid) standing for element
/// (i, j) of the surface's element grid: the one in its patch's quarter.
#[inline(always)]
fn coarse_receiver(sm: &SurfaceMesh, coarse: &SurfaceMesh, i: u32, j: u32) -> usize {
    let ([m, n], [cm, cn]) = (sm.elements, coarse.elements);
    coarse.receiver((i / m) * cm + (i % m) * cm / m, (j / n) * cn + (j % n) * cn / n)
}

/// Per receiver: `radiosity` plus what coarse shots left `pending` (per coarse receiver:
/// an element centre takes its quarter's, a vertex the mean of the quarters around it).
fn receivers_with_pending(
    mesh: &Mesh,
    radiosity: &Channels,
    (coarse, surfaces): (&[SurfaceMesh], &[SurfaceInfo]),
    pending: &Channels,
) -> Vec<DVec3> {
    let mut out = radiosity.to_vec();
    if pending.r.iter().chain(&pending.g).chain(&pending.b).all(|p| *p == 0.0) {
        return out;
    }
    for ((sm, csm), info) in mesh.surfaces.iter().zip(coarse).zip(surfaces) {
        let (cols, rows) = sm.receiver_grid();
        let (ecols, erows) = sm.element_grid();
        let weights = &info.coarse_weights;
        let at = |i: u32, j: u32| {
            let (i, j) = (i.min(ecols - 1), j.min(erows - 1));
            let share = if weights.is_empty() { 1.0 } else { weights[sm.element(i, j) - sm.first_element as usize] };
            pending.get(coarse_receiver(sm, csm, i, j)) * share
        };
        for j in 0..rows {
            for i in 0..cols {
                let add = if sm.vertex_receivers {
                    // Vertex (i, j) is a corner of the elements (i - 1 or i, j - 1 or j).
                    let (i0, j0) = (i.saturating_sub(1), j.saturating_sub(1));
                    0.25 * (at(i0, j0) + at(i, j0) + at(i0, j) + at(i, j))
                } else {
                    at(i, j)
                };
                out[sm.first_receiver as usize + (j * cols + i) as usize] += add;
            }
        }
    }
    out
}

/// The part of the cell `[s0, s1] x [t0, t1]` where `h = h[0] s + h[1] t + h[2] > 0`, if
/// the line `h = 0` crosses the cell, as two parts: below and above half the cell's
/// greatest `h`. Each with its share of the cell's area and its centroid (a part of no
/// area: share 0 at the other's centroid).
fn parts_in_front(h: &[f64; 3], s0: f64, s1: f64, t0: f64, t1: f64) -> Option<[(f64, (f64, f64)); 2]> {
    if !crosses(h, s0, s1, t0, t1) {
        return None;
    }
    let cell = [(s0, t0), (s1, t0), (s1, t1), (s0, t1)];
    let height = |(s, t): (f64, f64)| h[0] * s + h[1] * t + h[2];
    let top = cell.iter().map(|&p| height(p)).fold(f64::NEG_INFINITY, f64::max);
    let area = (s1 - s0) * (t1 - t0);
    let front = contact::clip_where(&cell, height);
    let near = contact::clip_where(front.as_slice(), |p| 0.5 * top - height(p));
    let far = contact::clip_where(front.as_slice(), |p| height(p) - 0.5 * top);
    let (a_near, a_far) = (contact::area(near.as_slice()), contact::area(far.as_slice()));
    if area <= 0.0 || a_near + a_far <= 0.0 {
        return None;
    }
    let centroid = |part: &contact::Poly, other: &contact::Poly, a: f64| {
        contact::centroid(if a > 0.0 { part.as_slice() } else { other.as_slice() })
    };
    Some([(a_near / area, centroid(&near, &far, a_near)), (a_far / area, centroid(&far, &near, a_far))])
}

/// Whether the line `h[0] s + h[1] t + h[2] = 0` crosses the box `[s0, s1] x [t0, t1]`
/// (some corner in front of it, `h > 0`, and some not).
#[inline(always)]
fn crosses(h: &[f64; 3], s0: f64, s1: f64, t0: f64, t1: f64) -> bool {
    let (a, b) = ((h[0] * s0).min(h[0] * s1), (h[0] * s0).max(h[0] * s1));
    let (c, d) = ((h[1] * t0).min(h[1] * t1), (h[1] * t0).max(h[1] * t1));
    b + d + h[2] > 0.0 && a + c + h[2] <= 0.0
}

/// Which of `parts` equal cuts of `count` elements (part a: `a * count / parts ..
/// (a + 1) * count / parts`) holds element `i`.
fn part_of(i: u32, count: u32, parts: u32) -> u32 {
    (0..parts).find(|&a| i < (a + 1) * count / parts).unwrap_or(parts - 1)
}

/// The distance between two boxes (0 if they meet).
fn box_distance(a: &Aabb, b: &Aabb) -> f64 {
    let gap = (a.min - b.max).max(b.min - a.max).max(DVec3::ZERO);
    gap.length()
}

/// Per receiver or element, the three channels.
#[derive(Clone, Debug, Default)]
struct Channels {
    r: Vec<f64>,
    g: Vec<f64>,
    b: Vec<f64>,
}

impl Channels {
    fn with_capacity(n: usize) -> Channels {
        Channels { r: Vec::with_capacity(n), g: Vec::with_capacity(n), b: Vec::with_capacity(n) }
    }

    fn zeros(n: usize) -> Channels {
        Channels { r: vec![0.0; n], g: vec![0.0; n], b: vec![0.0; n] }
    }

    fn extend(&mut self, value: DVec3, n: usize) {
        self.r.extend(std::iter::repeat_n(value.x, n));
        self.g.extend(std::iter::repeat_n(value.y, n));
        self.b.extend(std::iter::repeat_n(value.z, n));
    }

    fn get(&self, k: usize) -> DVec3 {
        DVec3::new(self.r[k], self.g[k], self.b[k])
    }

    fn to_vec(&self) -> Vec<DVec3> {
        (0..self.r.len()).map(|k| self.get(k)).collect()
    }
}

/// A run of receivers' radiosity channels and last-shot deltas, for step 2 of a shot.
struct BandSlices<'a> {
    r: &'a mut [f64],
    g: &'a mut [f64],
    b: &'a mut [f64],
    dr: &'a mut [f64],
    dg: &'a mut [f64],
    db: &'a mut [f64],
}

impl<'a> BandSlices<'a> {
    fn len(&self) -> usize {
        self.r.len()
    }

    fn reborrow(&mut self) -> BandSlices<'_> {
        BandSlices { r: self.r, g: self.g, b: self.b, dr: self.dr, dg: self.dg, db: self.db }
    }

    fn split_at(self, k: usize) -> (BandSlices<'a>, BandSlices<'a>) {
        let (r1, r2) = self.r.split_at_mut(k);
        let (g1, g2) = self.g.split_at_mut(k);
        let (b1, b2) = self.b.split_at_mut(k);
        let (dr1, dr2) = self.dr.split_at_mut(k);
        let (dg1, dg2) = self.dg.split_at_mut(k);
        let (db1, db2) = self.db.split_at_mut(k);
        (
            BandSlices { r: r1, g: g1, b: b1, dr: dr1, dg: dg1, db: db1 },
            BandSlices { r: r2, g: g2, b: b2, dr: dr2, dg: dg2, db: db2 },
        )
    }
}

/// One way a shot's light is received: onto the mesh's receivers, or (coarse shots)
/// onto the patches' quarters.
struct Pass<'a> {
    ctx: ShotContext<'a>,
    /// Every surface's bands over these receivers, in surface order.
    bands: &'a [Band],
}

impl Pass<'_> {
    /// Surface `s`'s bands.
    fn bands_of(&self, s: usize) -> &[Band] {
        let from = self.bands.partition_point(|b| (b.surface as usize) < s);
        let to = self.bands.partition_point(|b| (b.surface as usize) <= s);
        &self.bands[from..to]
    }

    /// The patches of surface `s` near the shooter for the size of its cells here
    /// (`COARSE_NEAR`), as their columns and rows (over-estimated: from the first to
    /// the last column, and row, such a patch can be in).
    fn near_patches(&self, s: usize) -> Option<Rect> {
        let grid = &self.ctx.receivers[s];
        let shape = &grid.shape;
        let (cols, rows) = grid.element_grid();
        let reach =
            COARSE_NEAR * (shape.edge_s.length() / f64::from(cols)).max(shape.edge_t.length() / f64::from(rows));
        let shooter = &self.ctx.shooter.bounds;
        if box_distance(&self.ctx.surfaces[s].bounds, shooter) >= reach {
            return None;
        }
        // The strips of patches along each side within reach.
        let strips = |count: u32, strip: &dyn Fn(f64, f64) -> [DVec3; 4]| {
            let n = f64::from(count);
            let near = |k: &u32| {
                box_distance(&Aabb::from_points(&strip(f64::from(*k) / n, f64::from(*k + 1) / n)), shooter) < reach
            };
            Some((0..count).find(near)?..(0..count).rev().find(near)? + 1)
        };
        let columns = strips(grid.u, &|s0, s1| {
            [shape.point(s0, 0.0), shape.point(s1, 0.0), shape.point(s0, 1.0), shape.point(s1, 1.0)]
        })?;
        let rows = strips(grid.v, &|t0, t1| {
            [shape.point(0.0, t0), shape.point(1.0, t0), shape.point(0.0, t1), shape.point(1.0, t1)]
        })?;
        Some(Rect { columns, rows })
    }

    /// Surface `s`'s receivers in `parts` (of its receiver grid here), band by band
    /// (`rec`: its step 1).
    fn run(&self, s: usize, rec: &Receiving, out: &mut PassSlices, parts: &[Rect]) {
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
struct Rect {
    columns: Range<u32>,
    rows: Range<u32>,
}

impl Rect {
    fn contains(&self, i: u32, j: u32) -> bool {
        self.columns.contains(&i) && self.rows.contains(&j)
    }

    /// Its cells' part of a grid of `[m, n]` cells to each of them.
    fn scaled(&self, [m, n]: [u32; 2]) -> Rect {
        Rect { columns: self.columns.start * m..self.columns.end * m, rows: self.rows.start * n..self.rows.end * n }
    }

    /// Its share of a `cols` x `rows` grid.
    fn share(&self, cols: u32, rows: u32) -> f64 {
        (self.columns.len() * self.rows.len()) as f64 / (f64::from(cols) * f64::from(rows))
    }

    /// A `cols` x `rows` grid less this rectangle, as up to four rectangles.
    fn complement(&self, cols: u32, rows: u32) -> [Rect; 4] {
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
struct Shot<'a> {
    prep: ReceivingContext<'a>,
    gather: GatherContext<'a>,
    fine: Pass<'a>,
    coarse: Option<Pass<'a>>,
}

/// A pass's receivers of a run of surfaces, from receiver `base` on.
struct PassSlices<'a> {
    out: BandSlices<'a>,
    base: usize,
}

impl<'a> PassSlices<'a> {
    /// Every receiver of a pass: radiosity `c`, this shot's increments `d`.
    fn of(c: &'a mut Channels, d: &'a mut Channels) -> PassSlices<'a> {
        let out = BandSlices { r: &mut c.r, g: &mut c.g, b: &mut c.b, dr: &mut d.r, dg: &mut d.g, db: &mut d.b };
        PassSlices { out, base: 0 }
    }

    /// The receivers of the surfaces before `surface` (by `bands`, the pass's), and the
    /// rest.
    fn split_at(self, bands: &[Band], surface: usize) -> (PassSlices<'a>, PassSlices<'a>) {
        let k = bands.partition_point(|b| (b.surface as usize) < surface);
        // (A band past this run starts past its end.)
        let split = bands.get(k).map_or(self.out.len(), |b| (b.start - self.base).min(self.out.len()));
        let (a, b) = self.out.split_at(split);
        (PassSlices { out: a, base: self.base }, PassSlices { out: b, base: self.base + split })
    }

    fn increments(&self) -> Increments<'_> {
        Increments { r: self.out.dr, g: self.out.dg, b: self.out.db, base: self.base }
    }
}

/// What a shot writes for a run of surfaces: each pass's receivers, and the surfaces'
/// patches and elements.
struct ShotSlices<'a> {
    fine: PassSlices<'a>,
    coarse: Option<PassSlices<'a>>,
    patches: GatherSlices<'a>,
}

/// The three steps of a shot for the receiving surfaces `first..` (`receiving`, `out`
/// theirs), split in halves over the pool: each surface is prepared (step 1), then its
/// bands run (step 2), then its elements and patches gather (step 3).
fn run_surfaces(shot: &Shot, receiving: &mut [Receiving], first: usize, out: ShotSlices) {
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
    if !rec.active {
        return;
    }
    let rec = &*rec;
    let sm = &shot.prep.mesh.surfaces[first];
    let ShotSlices { mut fine, coarse, patches } = out;
    // In a coarse shot, the patches near the shooter take it on their elements, the
    // rest on their quarters. (All on elements with vertex receivers: a row of vertices
    // between the two would take both.)
    let everything = Rect { columns: 0..sm.u, rows: 0..sm.v };
    let (near, mut coarse) = match (&shot.coarse, coarse) {
        (Some(pass), Some(slices)) => {
            let near = pass.near_patches(first).filter(|r| r.share(sm.u, sm.v) >= COARSE_NEAR_SHARE);
            let near = near.map(|near| if sm.vertex_receivers { everything.clone() } else { near });
            (near, Some((pass, slices)))
        }
        _ => (Some(everything.clone()), None),
    };
    let whole = |(cols, rows): (u32, u32)| Rect { columns: 0..cols, rows: 0..rows };
    if let Some(near) = &near {
        let part = if *near == everything { whole(sm.receiver_grid()) } else { near.scaled(sm.elements) };
        shot.fine.run(first, rec, &mut fine, &[part]);
    }
    if let Some((pass, slices)) = &mut coarse {
        let grid = &pass.ctx.receivers[first];
        let (cols, rows) = grid.receiver_grid();
        match &near {
            Some(near) => pass.run(first, rec, slices, &near.scaled(grid.elements).complement(cols, rows)),
            None => pass.run(first, rec, slices, &[whole((cols, rows))]),
        }
    }
    let d = SurfaceIncrements {
        fine: fine.increments(),
        coarse: coarse.as_ref().map(|(_, slices)| slices.increments()),
        fine_patches: near,
    };
    gather_surface(&shot.gather, first, &d, patches);
}

/// Runs `op` on every band, splitting the bands between threads (rayon) down to about
/// `BAND_GRAIN` receivers. `out` starts at receiver `base`.
fn run_bands<F>(bands: &[Band], out: BandSlices, base: usize, op: &F)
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
        // Per thread, once: zeroing it per run of bands took 4% of a 30k solve.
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

/// What a shot's gathering (step 3) reads.
#[derive(Clone, Copy)]
struct GatherContext<'a> {
    mesh: &'a Mesh,
    /// A coarse shot: these surfaces' coarse grids, whose increments the elements of
    /// the patches not received on elements take their shares of
    /// (`SurfaceInfo::coarse_weights`).
    coarse: Option<&'a [SurfaceMesh]>,
    surfaces: &'a [SurfaceInfo],
    /// The instruction set the element loops are compiled for.
    kernel: Kernel,
}

/// The patches of a run of surfaces (radiosity, unshot radiosity, unshot power), with
/// their elements' unshot radiosity.
struct GatherSlices<'a> {
    radiosity: &'a mut [DVec3],
    unshot: &'a mut [DVec3],
    power: &'a mut [f64],
    ur: &'a mut [f64],
    ug: &'a mut [f64],
    ub: &'a mut [f64],
}

impl<'a> GatherSlices<'a> {
    /// The first `patches` patches and their first `elements` elements, and the rest.
    fn split_at(self, patches: usize, elements: usize) -> (GatherSlices<'a>, GatherSlices<'a>) {
        let (r1, r2) = self.radiosity.split_at_mut(patches);
        let (u1, u2) = self.unshot.split_at_mut(patches);
        let (p1, p2) = self.power.split_at_mut(patches);
        let (ur1, ur2) = self.ur.split_at_mut(elements);
        let (ug1, ug2) = self.ug.split_at_mut(elements);
        let (ub1, ub2) = self.ub.split_at_mut(elements);
        (
            GatherSlices { radiosity: r1, unshot: u1, power: p1, ur: ur1, ug: ug1, ub: ub1 },
            GatherSlices { radiosity: r2, unshot: u2, power: p2, ur: ur2, ug: ug2, ub: ub2 },
        )
    }
}

/// One receiving surface's increments from a shot, from its first receiver on (of the
/// grid shot: elements, or a coarse shot's quarters).
struct Increments<'a> {
    r: &'a [f64],
    g: &'a [f64],
    b: &'a [f64],
    /// The index of the surface's first receiver in the whole grid.
    base: usize,
}

impl Increments<'_> {
    #[inline(always)]
    fn get(&self, k: usize) -> DVec3 {
        let k = k - self.base;
        DVec3::new(self.r[k], self.g[k], self.b[k])
    }
}

/// One receiving surface's increments from a shot: on its receivers, and in a coarse
/// shot on its quarters, for its patches outside `fine_patches`.
struct SurfaceIncrements<'a> {
    fine: Increments<'a>,
    coarse: Option<Increments<'a>>,
    fine_patches: Option<Rect>,
}

/// Adds a shot's increments `d` to surface `s`'s elements and patches (`out`: its
/// own), and sets its patches' unshot power.
fn gather_surface(ctx: &GatherContext, s: usize, d: &SurfaceIncrements, out: GatherSlices) {
    match ctx.kernel {
        // SAFETY: `Kernel::detect` chose these variants only where the CPU has the
        // features.
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx512 => unsafe { gather_surface_avx512(ctx, s, d, out) },
        #[cfg(target_arch = "x86_64")]
        Kernel::Avx2 => unsafe { gather_surface_avx2(ctx, s, d, out) },
        Kernel::Portable => gather_surface_impl(ctx, s, d, out),
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
fn gather_surface_avx512(ctx: &GatherContext, s: usize, d: &SurfaceIncrements, out: GatherSlices) {
    gather_surface_impl(ctx, s, d, out);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn gather_surface_avx2(ctx: &GatherContext, s: usize, d: &SurfaceIncrements, out: GatherSlices) {
    gather_surface_impl(ctx, s, d, out);
}

#[inline(always)]
fn gather_surface_impl(ctx: &GatherContext, s: usize, d: &SurfaceIncrements, out: GatherSlices) {
    let mesh = ctx.mesh;
    let fine = &d.fine;
    let GatherSlices { radiosity, unshot, power, ur, ug, ub } = out;
    let sm = &mesh.surfaces[s];
    let (first_patch, first_element) = (sm.first_patch as usize, sm.first_element as usize);
    let [m, n] = sm.elements;
    let per_patch = (m * n) as usize;
    let cols = sm.receiver_grid().0 as usize;
    // Patch (pi, pj) of the surface is its patch number pj * U + pi.
    let patches = (0..sm.v).flat_map(|pj| (0..sm.u).map(move |pi| (pi, pj)));
    for (local, (pi, pj)) in patches.enumerate() {
        let e0 = sm.patch_first_element(local) - first_element;
        let mut sum = DVec3::ZERO;
        // The patch's unshot power, element by element (overshooting can leave
        // elements of both signs, which a patch mean would hide).
        let size;
        let on_quarters = match (ctx.coarse, &d.coarse) {
            (Some(grids), Some(inc)) if !d.fine_patches.as_ref().is_some_and(|r| r.contains(pi, pj)) => {
                Some((&grids[s], inc))
            }
            _ => None,
        };
        if let Some((csm, dq)) = on_quarters {
            // Each quarter's elements: its coarse receiver's increment (the
            // quarters of `coarse_receiver`).
            let [cm, cn] = csm.elements;
            let mut sizes = Lanes::default();
            for b in 0..cn {
                for a in 0..cm {
                    let inc = dq.get(csm.receiver(pi * cm + a, pj * cn + b));
                    let (i0, i1) = ((a * m).div_ceil(cm), ((a + 1) * m).div_ceil(cm));
                    for j in (b * n).div_ceil(cn)..((b + 1) * n).div_ceil(cn) {
                        let e = e0 + (j * m) as usize;
                        let run = e + i0 as usize..e + i1 as usize;
                        let weights = &ctx.surfaces[s].coarse_weights;
                        if weights.is_empty() {
                            sum += inc * f64::from(i1 - i0);
                            let rows = [&mut ur[run.clone()], &mut ug[run.clone()], &mut ub[run]];
                            add_constant(rows, inc, &mut sizes);
                        } else {
                            // A surface others lie on: each element its share.
                            for (k, &w) in run.clone().zip(&weights[run.start..]) {
                                let v = inc * w;
                                sum += v;
                                (ur[k], ug[k], ub[k]) = (ur[k] + v.x, ug[k] + v.y, ub[k] + v.z);
                                sizes.add(k - run.start, ur[k].abs() + ug[k].abs() + ub[k].abs());
                            }
                        }
                    }
                }
            }
            size = sizes.total();
        } else if sm.vertex_receivers {
            // Each element: the mean of its four vertices (where covers lie on the
            // surface, `SurfaceInfo::corner_weights`).
            let base = sm.receiver(pi * m, pj * n) - fine.base;
            let corners = &ctx.surfaces[s].corner_weights;
            let mut sizes = Lanes::default();
            for j in 0..n as usize {
                let row = base + j * cols;
                for i in 0..m as usize {
                    let k = row + i;
                    let e = e0 + j * m as usize + i;
                    let w = corners.get(e).unwrap_or(&[0.25; 4]);
                    let ks = [k, k + 1, k + cols, k + cols + 1];
                    let at = |c: &[f64]| ks.iter().zip(w).map(|(&k, w)| w * c[k]).sum::<f64>();
                    let inc = DVec3::new(at(fine.r), at(fine.g), at(fine.b));
                    ur[e] += inc.x;
                    ug[e] += inc.y;
                    ub[e] += inc.z;
                    sizes.add(i, ur[e].abs() + ug[e].abs() + ub[e].abs());
                    sum += inc;
                }
            }
            size = sizes.total();
        } else {
            // Each element is its centre's receiver: row by row, slices that
            // line up (so the loop vectorises).
            // (Sums in lanes: one running sum would chain every addition.)
            let base = sm.receiver(pi * m, pj * n) - fine.base;
            let m = m as usize;
            let (mut sizes, mut sr, mut sg, mut sb) =
                (Lanes::default(), Lanes::default(), Lanes::default(), Lanes::default());
            for j in 0..n as usize {
                let (k, e) = (base + j * cols, e0 + j * m);
                let (dr, dg, db) = (&fine.r[k..k + m], &fine.g[k..k + m], &fine.b[k..k + m]);
                let (er, eg, eb) = (&mut ur[e..e + m], &mut ug[e..e + m], &mut ub[e..e + m]);
                add_row([er, eg, eb], [dr, dg, db], &mut sizes, [&mut sr, &mut sg, &mut sb]);
            }
            size = sizes.total();
            sum = DVec3::new(sr.total(), sg.total(), sb.total());
        }
        let inc = sum / per_patch as f64;
        radiosity[local] += inc;
        unshot[local] += inc;
        power[local] = size / per_patch as f64 * mesh.patch_area[first_patch + local];
    }
}

/// A sum kept in `LANES` independent parts (by index), added up in a fixed order at the
/// end: independent additions vectorise where one running sum would wait for each
/// addition before the next, and the result still does not depend on threads.
#[derive(Clone, Copy, Default)]
struct Lanes([f64; LANES]);

impl Lanes {
    #[inline(always)]
    fn add(&mut self, i: usize, v: f64) {
        self.0[i % LANES] += v;
    }

    #[inline(always)]
    fn total(&self) -> f64 {
        self.0.iter().sum()
    }
}

/// Adds a row of receivers' increments `d` to elements' unshot radiosity `e` (RGB), and
/// to `sizes` the elements' new sizes |r| + |g| + |b| and to `sums` the increments: in
/// whole vectors of `LANES`, then the rest.
#[inline(always)]
fn add_row([er, eg, eb]: [&mut [f64]; 3], [dr, dg, db]: [&[f64]; 3], sizes: &mut Lanes, sums: [&mut Lanes; 3]) {
    let whole = er.len() / LANES * LANES;
    let [sr, sg, sb] = sums;
    for c in (0..whole).step_by(LANES) {
        let (er, eg, eb) = (&mut er[c..c + LANES], &mut eg[c..c + LANES], &mut eb[c..c + LANES]);
        let (dr, dg, db) = (&dr[c..c + LANES], &dg[c..c + LANES], &db[c..c + LANES]);
        for l in 0..LANES {
            er[l] += dr[l];
            eg[l] += dg[l];
            eb[l] += db[l];
            sizes.0[l] += er[l].abs() + eg[l].abs() + eb[l].abs();
            sr.0[l] += dr[l];
            sg.0[l] += dg[l];
            sb.0[l] += db[l];
        }
    }
    for i in whole..er.len() {
        er[i] += dr[i];
        eg[i] += dg[i];
        eb[i] += db[i];
        sizes.add(i, er[i].abs() + eg[i].abs() + eb[i].abs());
        sr.add(i, dr[i]);
        sg.add(i, dg[i]);
        sb.add(i, db[i]);
    }
}

/// Adds the same increment `inc` to a row of elements' unshot radiosity, and their new
/// sizes to `sizes`.
#[inline(always)]
fn add_constant([er, eg, eb]: [&mut [f64]; 3], inc: DVec3, sizes: &mut Lanes) {
    let whole = er.len() / LANES * LANES;
    for c in (0..whole).step_by(LANES) {
        let (er, eg, eb) = (&mut er[c..c + LANES], &mut eg[c..c + LANES], &mut eb[c..c + LANES]);
        for l in 0..LANES {
            er[l] += inc.x;
            eg[l] += inc.y;
            eb[l] += inc.z;
            sizes.0[l] += er[l].abs() + eg[l].abs() + eb[l].abs();
        }
    }
    for i in whole..er.len() {
        er[i] += inc.x;
        eg[i] += inc.y;
        eb[i] += inc.z;
        sizes.add(i, er[i].abs() + eg[i].abs() + eb[i].abs());
    }
}

/// What step 1 of a shot reads: the shooter, for each receiving surface.
struct ReceivingContext<'a> {
    mesh: &'a Mesh,
    occluders: &'a Occluders,
    shooter_shape: &'a Parallelogram,
    shooter_surface: usize,
    corners: [DVec3; 4],
    normal: DVec3,
    /// Some block of the shooter has light to send (else no surface receives).
    any_power: bool,
    shot: &'a Shooter,
    rays: u8,
    scale: f64,
}

impl ReceivingContext<'_> {
    /// Fills surface `r`'s part of the shot (`rec`, reusing its buffers).
    fn prepare(&self, r: usize, info: &SurfaceInfo, rec: &mut Receiving) {
        let (mesh, shot, corners, normal) = (self.mesh, self.shot, &self.corners, self.normal);
        let sm = &mesh.surfaces[r];
        rec.active = false;
        rec.trace = false;
        rec.polygons.clear();
        rec.polygon_of.clear();
        rec.candidates.clear();
        rec.shadows.clear();
        let facing = r != self.shooter_surface
            && self.any_power
            && info.reflect.max_element() > 0.0
            && visibility::in_front(self.shooter_shape, &info.corners)
            && visibility::in_front(&sm.shape, corners);
        if !facing {
            return;
        }
        rec.levels = shot.level_for(box_distance(&info.bounds, &shot.bounds), shot.levels) + 1;
        // Only the blocks some row of this surface can refine to: the children of the
        // whole patch and of the blocks near the surface for their size (parents come
        // before their children). A block behind the plane may have children in front
        // of it: where covers cut them, their parts need not lie within its part.
        rec.polygon_of.resize(shot.level_start[rec.levels], NO_POLYGON);
        let place =
            |rec: &mut Receiving, b: usize| match Polygon::new(&info.frame, shot.blocks[b].shape(), normal, self.scale)
            {
                Some(poly) => {
                    rec.polygon_of[b] = rec.polygons.len() as u16;
                    rec.polygons.push(poly);
                }
                None => rec.polygon_of[b] = BEHIND,
            };
        place(rec, 0);
        if rec.polygon_of[0] == BEHIND && rec.levels == 1 {
            return;
        }
        for b in 0..shot.level_start[rec.levels - 1] {
            let block = &shot.blocks[b];
            let near = b == 0 || shot.near * block.size > box_distance(&info.bounds, &block.bounds);
            if rec.polygon_of[b] == NO_POLYGON || !near {
                continue;
            }
            for &c in &block.children[..usize::from(block.child_count)] {
                place(rec, usize::from(c));
            }
        }
        rec.active = true;
        let shape = &sm.shape;
        let h0 = normal.dot(shape.origin - corners[0]);
        let (hs, ht) = (normal.dot(shape.edge_s), normal.dot(shape.edge_t));
        let heights = [h0, h0 + hs, h0 + ht, h0 + hs + ht];
        let tolerance = 1e-9 * self.scale;
        rec.horizon =
            (heights.iter().any(|&h| h > tolerance) && heights.iter().any(|&h| h < -tolerance)).then_some([hs, ht, h0]);
        let count = if sm.has_elements { shot.sample_count } else { 1 };
        let mut targets = if sm.has_elements { shot.samples } else { [shot.center; 4] };
        for target in &mut targets[..count] {
            *target = visibility::target_in_front(&sm.shape, corners, *target);
        }
        rec.weights = if sm.has_elements { shot.weights } else { [1.0, 0.0, 0.0, 0.0] };
        let behind = corners.iter().any(|&c| sm.shape.distance(c) < -1e-6 * self.scale);
        if sm.has_elements && shot.weighted && (behind || shot.covered) {
            if let Some(weights) = shot.aim_in_front(&sm.shape, self.scale, &mut targets) {
                rec.weights = weights;
            }
        } else if sm.has_elements && behind && self.rays > 0 {
            if let Some((t, weights)) = visibility::strata_in_front(&sm.shape, corners, count as u8) {
                (targets, rec.weights) = (t, weights);
            }
        }
        rec.targets = targets;
        rec.targets_local = targets.map(|t| info.frame.local(t));
        rec.shooter_normal = info.frame.local_dir(normal);
        rec.point = PointShooter {
            center: info.frame.local(shot.blocks[0].center),
            normal: rec.shooter_normal,
            area: shot.blocks[0].area,
        };
        if self.rays == 0 {
            return;
        }
        self.occluders.fill(mesh, r, self.shooter_surface, corners, &mut rec.candidates);
        let coords = PlaneCoords { sx: info.sx, tx: info.tx, ty: info.ty };
        for &o in &rec.candidates {
            let occluder = visibility::occluder_local(&mesh.surfaces[o as usize].shape, &info.frame);
            for (k, &target) in rec.targets_local[..count].iter().enumerate() {
                match Shadow::cast_local(&occluder, &coords, target, k as u8, self.scale) {
                    Cast::Shadow(sh) => rec.shadows.push(sh),
                    Cast::None => {}
                    Cast::Trace => rec.trace = true,
                }
            }
        }
    }
}

/// What step 2 of a shot reads.
#[derive(Clone, Copy)]
struct ShotContext<'a> {
    mesh: &'a Mesh,
    /// The receiving surfaces' grids: the mesh's, or (a coarse shot's coarse pass) their
    /// patches' quarters.
    receivers: &'a [SurfaceMesh],
    surfaces: &'a [SurfaceInfo],
    shooter: &'a Shooter,
    rays: u8,
    kernel: Kernel,
    /// A coarse shot's coarse pass: `receivers` are patch quarters (which straddle by
    /// `SurfaceInfo::coarse_straddles`).
    coarse: bool,
}

impl ShotContext<'_> {
    /// One band's receivers. Compiled for the kernel's instruction set, so the culling
    /// and shading loops vectorise as the kernel does.
    fn band(&self, rec: &Receiving, band: &Band, out: BandSlices, scratch: &mut TileBlocks) {
        match self.kernel {
            // SAFETY: `Kernel::detect` chose these variants only where the CPU has the
            // features.
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx512 => unsafe { band_avx512(self, rec, band, out, scratch) },
            #[cfg(target_arch = "x86_64")]
            Kernel::Avx2 => unsafe { band_avx2(self, rec, band, out, scratch) },
            Kernel::Portable => self.band_impl(rec, band, out, scratch),
        }
    }

    /// Band `band` of the surface that `rec` (its step 1) is for.
    #[inline(always)]
    fn band_impl(&self, rec: &Receiving, band: &Band, out: BandSlices, tile_blocks: &mut TileBlocks) {
        let s = band.surface as usize;
        if !rec.active {
            return;
        }
        let BandSlices { r: out_r, g: out_g, b: out_b, dr, dg, db } = out;
        let sm = &self.receivers[s];
        let info = &self.surfaces[s];
        let shooter = self.shooter;
        let (cols, _) = sm.receiver_grid();
        let cols_us = cols as usize;
        let shadows = &rec.shadows[..];
        let candidates = &rec.candidates[..];
        let mut cache: Option<u32> = None;
        let mut col0 = band.col0;
        // Half a receiver's cell, in (s, t).
        let half_cell = {
            let (c, r) = sm.element_grid();
            (0.5 / f64::from(c), 0.5 / f64::from(r))
        };
        while col0 < band.col1 {
            let ncol = tile_span(band.col1 - col0, LANES as u32);
            let n = ncol as usize;
            let tile = Tile { col0, row0: band.row0, ncol, nrow: band.rows };
            let mut buffer = [0u16; MAX_TILE_SHADOWS];
            let view = if self.rays == 0 || candidates.is_empty() {
                View::Clear
            } else if rec.trace {
                View::Trace
            } else {
                self.classify(sm, &tile, shadows, &mut buffer)
            };
            // The shadows that meet the tile, where `classify` listed them.
            let list = match view {
                View::Partial(k) if k <= MAX_TILE_SHADOWS => Vec16::Some(&buffer[..k]),
                _ => Vec16::All,
            };
            // Per row: the visibility of each lane's rays, per target (stratum).
            let mut vis = [[[1.0f64; LANES]; 4]; LANES];
            match view {
                View::Clear => {}
                View::Blocked => {
                    for row in &mut vis[..band.rows as usize] {
                        *row = [[0.0; LANES]; 4];
                    }
                }
                View::Partial(_) => self.shade(sm, &tile, shadows, list, &mut vis),
                View::Trace => self.trace(sm, &tile, candidates, &rec.targets, &mut vis, &mut cache),
            }
            // Receivers whose elements a cover's edge crosses: light on their free share,
            // piece by piece (`pieces_of`: which straddle each receiver of the tile is, if
            // one).
            let mut pieces_of = [[NO_STRADDLE; LANES]; LANES];
            let straddles = if self.coarse { &info.coarse_straddles } else { &info.straddles };
            let straddled = !straddles.is_empty()
                && !matches!(view, View::Blocked)
                && straddle(straddles, band, &tile, cols, &mut pieces_of);
            let (mut ss, mut ray_ss) = ([0.0; LANES], [0.0; LANES]);
            for l in 0..LANES {
                let i = col0 + (l as u32).min(ncol - 1);
                (ss[l], ray_ss[l]) = (sm.receiver_s(i), sm.ray_s(i));
            }
            let s_end = ss[LANES - 1];
            // A tile far from the shooter for its size sees it as one polygon whose form
            // factor varies smoothly over the tile (shadows or not: visibility is taken
            // per receiver), so eight exact values (its corners and edge midpoints) give
            // the rest by quadratic serendipity interpolation, at an eighth of the
            // kernel's work.
            // Not where the shooter's plane crosses the tile: there the form factors fall
            // to nothing along a line, which no quadratic follows.
            let xi = tile_xi(&tile, &ss);
            let (t_lo, t_hi) = (sm.receiver_t(tile.row0), sm.receiver_t(tile.row0 + tile.nrow.max(2) - 1));
            let crossed = rec.horizon.is_some_and(|h| {
                let (s0, s1) = (ss[0] - half_cell.0, ss[(ncol - 1) as usize] + half_cell.0);
                let (t0, t1) =
                    (sm.receiver_t(tile.row0) - half_cell.1, sm.receiver_t(tile.row0 + tile.nrow - 1) + half_cell.1);
                crosses(&h, s0, s1, t0, t1)
            });
            let smooth = !crossed && !matches!(view, View::Blocked);
            let far = smooth && self.far_tile(sm, &tile, &ss, rec.levels);
            let nodes = match rec.polygon(0) {
                Some(poly) if far && poly.is_whole_quad() => self.tile_nodes(sm, info, &tile, &ss, poly, &rec.point),
                _ => None,
            };
            let far = nodes.is_some();
            // Near the shooter: the blocks far from the whole tile interpolate as the
            // whole shooter does for far tiles; the rows refine the others.
            let split = if far || !smooth { None } else { self.split_blocks(sm, info, &tile, &ss, rec, tile_blocks) };
            let per_block_rays = sm.has_elements && matches!(view, View::Partial(_) | View::Trace);
            let targets = shooter.sample_count.clamp(1, 4);
            // The stratum rays' origin offsets across an element (one origin where they
            // all leave from the receiver: vertex receivers).
            let offsets = self.origin_offsets(sm);
            let spread = if offsets.iter().all(|&o| o == (0.0, 0.0)) { &offsets[..1] } else { &offsets[..targets] };
            for (r, vr) in vis.iter().enumerate().take(band.rows as usize) {
                let row = r * cols_us + col0 as usize;
                let mut delta = [[0.0f64; LANES]; 3];
                if !matches!(view, View::Blocked) {
                    let t = sm.receiver_t(band.row0 + r as u32);
                    let mut x = [0.0; LANES];
                    for l in 0..LANES {
                        x[l] = ss[l] * info.sx + t * info.tx;
                    }
                    let y = [t * info.ty; LANES];
                    // A row near the shooter for its size sees its blocks, each as fine as
                    // the row's distance to it asks.
                    let row_box = Aabb::from_points(&[sm.shape.point(ss[0], t), sm.shape.point(s_end, t)]);
                    let pieces = |l: usize| {
                        let k = pieces_of[r][l];
                        (straddled && k != NO_STRADDLE).then(|| &straddles[k as usize])
                    };
                    // A straddling element takes its form factors at the centroids of the
                    // pieces of its free part, and its visibility from each piece's ray
                    // origins, weighted by their shares: its centre may lie under a cover,
                    // behind the plane of a face that lights the free part (the floor of a
                    // slot between two blocks), and around a cover's corner one point
                    // cannot stand for both arms of the L. A row evaluates once per piece
                    // of its most divided element.
                    let mut most =
                        (0..LANES).filter_map(pieces).map(|st| usize::from(st.piece_count)).max().unwrap_or(0);
                    // A cell the shooter's plane crosses gets the light on its part in
                    // front only, in two parts by their height above that plane (the
                    // light falls steeply towards it), each taking its form factors at
                    // its centroid. (At its centre, a cell half behind a block's face lit
                    // by it took the face's light over all of itself, or none.)
                    let mut halves = [None; LANES];
                    if let (Some(h), true, false) = (rec.horizon, crossed, sm.vertex_receivers) {
                        for (l, half) in halves.iter_mut().enumerate() {
                            if pieces(l).is_none() {
                                let (s0, s1) = (ss[l] - half_cell.0, ss[l] + half_cell.0);
                                *half = parts_in_front(&h, s0, s1, t - half_cell.1, t + half_cell.1);
                            }
                        }
                        if halves.iter().any(Option::is_some) {
                            most = most.max(2);
                        }
                    }
                    // Where each lane's own rays to the finest blocks leave (in (s, t)):
                    // its stratum rays' origins, spread over the element (a penumbra
                    // across it lights it in part); a piece's own, or a half's centroid,
                    // below. Only where those rays can be cast.
                    let mut row_origins = [([(0.0, 0.0); 4], spread.len()); LANES];
                    if per_block_rays {
                        let ray_t = sm.ray_t(band.row0 + r as u32);
                        for ((o, _), &s) in row_origins.iter_mut().zip(&ray_ss) {
                            for (o, d) in o.iter_mut().zip(spread) {
                                *o = (s + d.0, ray_t + d.1);
                            }
                        }
                    }
                    for piece in 0..most.max(1) {
                        let (mut xp, mut yp, mut box_p) = (x, y, row_box);
                        let mut weight = [if piece == 0 { 1.0 } else { 0.0 }; LANES];
                        let mut vp = *vr;
                        let mut origins = row_origins;
                        for l in 0..LANES {
                            let Some(st) = pieces(l) else { continue };
                            let count = usize::from(st.piece_count);
                            let p = &st.pieces[piece.min(count - 1)];
                            let (fs, ft) = p.centroid;
                            origins[l] = (p.origins, targets);
                            xp[l] = fs * info.sx + ft * info.tx;
                            yp[l] = ft * info.ty;
                            box_p = box_p.union(Aabb::from_points(&[sm.shape.point(fs, ft)]));
                            // On its free share only (an element of fewer pieces repeats its
                            // last, at no weight).
                            if piece < count {
                                weight[l] = p.share * st.free;
                                let v = self.piece_visibility(sm, rec, &view, list, p, &mut cache);
                                for (target, v) in vp.iter_mut().zip(v) {
                                    target[l] = v;
                                }
                            } else {
                                weight[l] = 0.0;
                            }
                        }
                        for (l, half) in halves.iter().enumerate() {
                            let Some(parts) = half else { continue };
                            let (share, (fs, ft)) = parts[piece.min(1)];
                            origins[l] = ([(fs, ft); 4], 1);
                            xp[l] = fs * info.sx + ft * info.tx;
                            yp[l] = ft * info.ty;
                            box_p = box_p.union(Aabb::from_points(&[sm.shape.point(fs, ft)]));
                            weight[l] = if piece < 2 { share } else { 0.0 };
                        }
                        let (x, y, row_box, vr) = (&xp, &yp, &box_p, &vp);
                        // The light the row's receivers at local (x, y) get (before their
                        // free shares).
                        let mut part = [[0.0f64; LANES]; 3];
                        let level =
                            if far { 0 } else { shooter.level_for(box_distance(row_box, &shooter.bounds), rec.levels) };
                        let mut f = [0.0; LANES];
                        if level == 0 {
                            if let Some(f8) = &nodes {
                                let eta = 2.0 * (t - t_lo) / (t_hi - t_lo) - 1.0;
                                let ratio = interpolate(&serendipity_basis(&xi, eta), f8);
                                let point = point_form_factor(&rec.point, x, y);
                                for l in 0..LANES {
                                    f[l] = ratio[l] * point[l];
                                }
                            } else if let Some(poly) = rec.polygon(0) {
                                self.kernel.row(poly, x, y, &mut f);
                            }
                            let power = shooter.blocks[0].power;
                            let weights = rec.weights;
                            let mut v = [0.0; LANES];
                            if sm.has_elements && matches!(view, View::Partial(_) | View::Trace) {
                                // Each ray stands for the light of its part of the shooter: its
                                // weight times its point-to-point form factor, cos cos / r^2
                                // (Wallace, Elmquist and Haines 1989). Light from a shooter seen
                                // at a grazing angle comes mostly from its parts far from the
                                // receiving plane; equal weights would let the rest decide.
                                let ns = rec.shooter_normal;
                                let (mut num, mut den, mut plain) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
                                for (k, q) in rec.targets_local.iter().enumerate() {
                                    for l in 0..LANES {
                                        let (dx, dy, dz) = (q.x - x[l], q.y - y[l], q.z);
                                        let r2 = dx * dx + dy * dy + dz * dz;
                                        let cs = -(dx * ns.x + dy * ns.y + dz * ns.z);
                                        let a = weights[k] * dz.max(0.0) * cs.max(0.0) / (r2 * r2);
                                        num[l] += a * vr[k][l];
                                        den[l] += a;
                                        plain[l] += weights[k] * vr[k][l];
                                    }
                                }
                                for l in 0..LANES {
                                    // (A target at the receiver itself, in scenes whose surfaces
                                    // cross, would weigh infinitely: fall back to the weights.)
                                    let weighted = num[l] / den[l];
                                    v[l] = if den[l] > 0.0 && weighted.is_finite() { weighted } else { plain[l] };
                                }
                            } else {
                                for l in 0..LANES {
                                    v[l] = weights[0] * vr[0][l]
                                        + weights[1] * vr[1][l]
                                        + weights[2] * vr[2][l]
                                        + weights[3] * vr[3][l];
                                }
                            }
                            for l in 0..LANES {
                                let v = v[l];
                                let fv = f[l] * v;
                                part[0][l] = power.x * fv;
                                part[1][l] = power.y * fv;
                                part[2][l] = power.z * fv;
                            }
                        } else {
                            // The tile's interpolated blocks, then depth first from its other
                            // blocks (or the whole patch's children): a block at least `near`
                            // times its size from the row shoots whole, a nearer one as its
                            // children (prepared for this surface: it is nearer still to it).
                            let stratum_of =
                                |block: &Block| if sm.has_elements { usize::from(block.stratum) } else { 0 };
                            let mut stack = [0u16; 4 * MAX_LEVEL + MAX_TILE_BLOCKS];
                            let mut top = 0;
                            if let Some((interpolated, refined)) = split {
                                let eta = 2.0 * (t - t_lo) / (t_hi - t_lo) - 1.0;
                                let basis = serendipity_basis(&xi, eta);
                                for ib in &tile_blocks.interpolated[..interpolated] {
                                    let block = &shooter.blocks[usize::from(ib.block)];
                                    let point = point_form_factor(&ib.point, x, y);
                                    let vs = &vr[stratum_of(block)];
                                    let ratio = interpolate(&basis, &ib.nodes);
                                    for l in 0..LANES {
                                        let fv = ratio[l] * point[l] * vs[l];
                                        part[0][l] += block.power.x * fv;
                                        part[1][l] += block.power.y * fv;
                                        part[2][l] += block.power.z * fv;
                                    }
                                }
                                stack[..refined].copy_from_slice(&tile_blocks.refined[..refined]);
                                top = refined;
                            } else {
                                let root = &shooter.blocks[0];
                                stack[..usize::from(root.child_count)]
                                    .copy_from_slice(&root.children[..usize::from(root.child_count)]);
                                top += usize::from(root.child_count);
                            }
                            while top > 0 {
                                top -= 1;
                                let b = usize::from(stack[top]);
                                let block = &shooter.blocks[b];
                                let children = usize::from(block.child_count);
                                if children > 0
                                    && usize::from(block.level) + 1 < rec.levels
                                    && shooter.near * block.size > box_distance(row_box, &block.bounds)
                                {
                                    stack[top..top + children].copy_from_slice(&block.children[..children]);
                                    top += children;
                                    continue;
                                }
                                let Some(poly) = rec.polygon(b) else { continue };
                                self.kernel.row(poly, x, y, &mut f);
                                let mut own = [0.0; LANES];
                                // (Not to a block centre on or behind the receiving plane,
                                // where a ray would pass behind the receiver: the shooter
                                // crosses that plane, and the stratum's targets lie in
                                // front of it.)
                                let vs = if children == 0
                                    && per_block_rays
                                    && sm.shape.distance(block.center) > 1e-9 * block.size
                                {
                                    // A finest block near the row, from a receiver that
                                    // some target is hidden from: its own rays (from the
                                    // lane's ray origins), not its stratum's. A narrow gap
                                    // (a slot between two blocks) shows a receiver a sliver
                                    // of a large shooter, where a stratum's one target sees
                                    // all of it or none. (Where every target is seen, the
                                    // shooter is taken as seen whole, as before: a ray per
                                    // block there too costs another tenth of the 2k room's
                                    // instructions and moves no face of the rooms that
                                    // resolve the slot by more than 0.06 points.)
                                    for (l, v) in own.iter_mut().enumerate().take(n) {
                                        // (A traced view holds the targets' weighted sum,
                                        // whose rounding may leave it a hair under 1.)
                                        if (0..targets).all(|k| vr[k][l] >= 1.0 - 1e-9) {
                                            *v = 1.0;
                                            continue;
                                        }
                                        if weight[l] == 0.0 || f[l] == 0.0 {
                                            continue;
                                        }
                                        let (st, count) = origins[l];
                                        let mut points = [DVec3::ZERO; 4];
                                        for (p, &(os, ot)) in points.iter_mut().zip(&st[..count]) {
                                            *p = sm.shape.point(os, ot);
                                        }
                                        *v = visibility::unblocked_fraction(
                                            self.mesh,
                                            candidates,
                                            &points[..count],
                                            block.center,
                                            &mut cache,
                                        );
                                    }
                                    &own
                                } else {
                                    &vr[stratum_of(block)]
                                };
                                for l in 0..LANES {
                                    let fv = f[l] * vs[l];
                                    part[0][l] += block.power.x * fv;
                                    part[1][l] += block.power.y * fv;
                                    part[2][l] += block.power.z * fv;
                                }
                            }
                        }
                        for (d, p) in delta.iter_mut().zip(&part) {
                            for l in 0..LANES {
                                d[l] += weight[l] * p[l];
                            }
                        }
                    }
                }
                let rho = info.reflect;
                for (channel, dchannel, (rho, d)) in [
                    (&mut *out_r, &mut *dr, (rho.x, &delta[0])),
                    (&mut *out_g, &mut *dg, (rho.y, &delta[1])),
                    (&mut *out_b, &mut *db, (rho.z, &delta[2])),
                ] {
                    if n == LANES {
                        let (c, dc) = (&mut channel[row..row + LANES], &mut dchannel[row..row + LANES]);
                        for l in 0..LANES {
                            let v = rho * d[l];
                            dc[l] = v;
                            c[l] += v;
                        }
                    } else {
                        for l in 0..n {
                            let v = rho * d[l];
                            dchannel[row + l] = v;
                            channel[row + l] += v;
                        }
                    }
                }
            }
            col0 += ncol;
        }
    }

    /// A straddling receiver's visibility of each target from piece `piece` of its free
    /// part: its rays leave from the piece's origins (tested against the tile's shadows
    /// `list`, or traced where the surface's rays are).
    #[inline(always)]
    fn piece_visibility(
        &self,
        sm: &SurfaceMesh,
        rec: &Receiving,
        view: &View,
        list: Vec16,
        piece: &contact::Piece,
        cache: &mut Option<u32>,
    ) -> [f64; 4] {
        let mut v = [1.0; 4];
        let count = self.shooter.sample_count.clamp(1, 4);
        for (q, vq) in v.iter_mut().enumerate().take(count) {
            let (s, t) = piece.origins[q];
            let blocked = match view {
                View::Clear => false,
                View::Blocked => true,
                View::Trace => {
                    let origin = [sm.shape.point(s, t)];
                    visibility::unblocked_fraction(self.mesh, &rec.candidates, &origin, rec.targets[q], cache) <= 0.5
                }
                View::Partial(_) => list.blocks(&rec.shadows, s, t, q as u8),
            };
            *vq = if blocked { 0.0 } else { 1.0 };
        }
        v
    }

    /// Whether a tile is far enough from the shooter, for its size, to interpolate its
    /// form factors (and sees the shooter as one polygon): at least `FAR_TILE` times its
    /// diagonal away, and at least three receivers each way.
    #[inline(always)]
    fn far_tile(&self, sm: &SurfaceMesh, tile: &Tile, ss: &[f64; LANES], levels: usize) -> bool {
        if tile.ncol < 3 || tile.nrow < 3 {
            return false;
        }
        let (s0, s1) = (ss[0], ss[tile.ncol as usize - 1]);
        let (t0, t1) = (sm.receiver_t(tile.row0), sm.receiver_t(tile.row0 + tile.nrow - 1));
        let corners = [sm.shape.point(s0, t0), sm.shape.point(s1, t0), sm.shape.point(s1, t1), sm.shape.point(s0, t1)];
        let distance = box_distance(&Aabb::from_points(&corners), &self.shooter.bounds);
        let diagonal = (corners[2] - corners[0]).length().max((corners[3] - corners[1]).length());
        distance >= FAR_TILE * diagonal && self.shooter.level_for(distance, levels) == 0
    }

    /// For a tile too near the shooter to see it whole: its blocks (refined from the whole
    /// patch while the tile is nearer than `near` times their size) sorted into those at
    /// least `FAR_TILE` diagonals from the tile, whose form factors it interpolates, and
    /// the rest, which each row refines as its own distance asks. Returns how many of
    /// each; `None` where the tile is too small, the shooter not wholly in front of the
    /// plane (form factors clipped) or the blocks too many.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn split_blocks(
        &self,
        sm: &SurfaceMesh,
        info: &SurfaceInfo,
        tile: &Tile,
        ss: &[f64; LANES],
        rec: &Receiving,
        out: &mut TileBlocks,
    ) -> Option<(usize, usize)> {
        if tile.ncol < 3 || tile.nrow < 3 || rec.levels < 2 {
            return None;
        }
        let shooter = self.shooter;
        let (s0, s1) = (ss[0], ss[tile.ncol as usize - 1]);
        let (t0, t1) = (sm.receiver_t(tile.row0), sm.receiver_t(tile.row0 + tile.nrow - 1));
        let corners = [sm.shape.point(s0, t0), sm.shape.point(s1, t0), sm.shape.point(s1, t1), sm.shape.point(s0, t1)];
        let tile_box = Aabb::from_points(&corners);
        let diagonal = (corners[2] - corners[0]).length().max((corners[3] - corners[1]).length());
        let root = &shooter.blocks[0];
        if shooter.near * root.size <= box_distance(&tile_box, &root.bounds) {
            return None;
        }
        let mut stack = [0u16; 4 * MAX_LEVEL + 4];
        let children = usize::from(root.child_count);
        stack[..children].copy_from_slice(&root.children[..children]);
        let mut top = children;
        let (mut interpolated, mut refined) = (0, 0);
        while top > 0 {
            top -= 1;
            let b = usize::from(stack[top]);
            let block = &shooter.blocks[b];
            let distance = box_distance(&tile_box, &block.bounds);
            let children = usize::from(block.child_count);
            let whole = shooter.near * block.size <= distance;
            // (A block none of whose children can be far enough to interpolate is left to
            // the rows: the rows far from it need none of them.)
            let hopeful = distance + 1.5 * block.size >= FAR_TILE * diagonal;
            if !whole && children > 0 && usize::from(block.level) + 1 < rec.levels && hopeful {
                stack[top..top + children].copy_from_slice(&block.children[..children]);
                top += children;
                continue;
            }
            let Some(poly) = rec.polygon(b) else { continue };
            if whole && distance >= FAR_TILE * diagonal && poly.is_whole_quad() {
                let point = PointShooter {
                    center: info.frame.local(block.center),
                    normal: rec.shooter_normal,
                    area: block.area,
                };
                if let Some(nodes) = self.tile_nodes(sm, info, tile, ss, poly, &point) {
                    *out.interpolated.get_mut(interpolated)? = InterpolatedBlock { block: b as u16, nodes, point };
                    interpolated += 1;
                    continue;
                }
            }
            *out.refined.get_mut(refined)? = b as u16;
            refined += 1;
        }
        Some((interpolated, refined))
    }

    /// The form factors to `poly` at a tile's eight serendipity nodes, as ratios to the
    /// point-to-point form factor to `point`; `None` where one is not finite and positive.
    ///
    /// Never inlined: inlined into the AVX-512 band (rustc 1.95), its node ratios came
    /// out wrong for blocks (a 3.5% error that the debug build, AVX2 and portable code do
    /// not show; `tests/solver.rs`, `every_element_near_a_shooter_with_elements...`).
    /// Called once per tile and polygon, it costs nothing measurable out of line.
    #[inline(never)]
    fn tile_nodes(
        &self,
        sm: &SurfaceMesh,
        info: &SurfaceInfo,
        tile: &Tile,
        ss: &[f64; LANES],
        poly: &Polygon,
        point: &PointShooter,
    ) -> Option<[f64; LANES]> {
        let (s0, s1) = (ss[0], ss[tile.ncol as usize - 1]);
        let (t0, t1) = (sm.receiver_t(tile.row0), sm.receiver_t(tile.row0 + tile.nrow - 1));
        let mut x = [0.0; LANES];
        let mut y = [0.0; LANES];
        for (k, (a, b)) in SERENDIPITY.iter().enumerate() {
            let s = s0 + 0.5 * (a + 1.0) * (s1 - s0);
            let t = t0 + 0.5 * (b + 1.0) * (t1 - t0);
            x[k] = s * info.sx + t * info.tx;
            y[k] = t * info.ty;
        }
        let mut f = [0.0; LANES];
        self.kernel.row(poly, &x, &y, &mut f);
        // Interpolate the ratio to the point-to-point form factor, which carries the
        // fast 1 / r^4 and cosine variation: the ratio is nearly constant.
        let point = point_form_factor(point, &x, &y);
        for (f, p) in f.iter_mut().zip(&point) {
            if !(*p > 0.0 && f.is_finite()) {
                return None;
            }
            *f /= p;
        }
        Some(f)
    }

    /// Per ray target, where its rays leave a receiver, relative to it in (s, t): for
    /// element centres, spread over the element (`visibility::origin_offsets`); vertices
    /// are points.
    #[inline(always)]
    fn origin_offsets(&self, sm: &SurfaceMesh) -> [(f64, f64); 4] {
        if !sm.has_elements || sm.vertex_receivers {
            return [(0.0, 0.0); 4];
        }
        let (cols, rows) = sm.element_grid();
        visibility::origin_offsets(self.shooter.sample_count).map(|(a, b)| (a / f64::from(cols), b / f64::from(rows)))
    }

    /// The (s, t) box of a tile's ray origins.
    #[inline(always)]
    fn origin_box(&self, sm: &SurfaceMesh, tile: &Tile) -> (f64, f64, f64, f64) {
        let (c1, r1) = (tile.col0 + tile.ncol - 1, tile.row0 + tile.nrow - 1);
        if sm.has_elements || self.rays <= 1 {
            // Element centres' rays leave from within half an element of them.
            let (cols, rows) = sm.element_grid();
            let (hs, ht) = if sm.has_elements && !sm.vertex_receivers {
                (0.5 / f64::from(cols), 0.5 / f64::from(rows))
            } else {
                (0.0, 0.0)
            };
            (sm.ray_s(tile.col0) - hs, sm.ray_s(c1) + hs, sm.ray_t(tile.row0) - ht, sm.ray_t(r1) + ht)
        } else {
            (
                corner_coord(tile.col0, sm.u),
                corner_coord(c1 + 1, sm.u),
                corner_coord(tile.row0, sm.v),
                corner_coord(r1 + 1, sm.v),
            )
        }
    }

    /// A tile's view of the shooter: the shadows that meet its ray origins (their indices
    /// into `shadows`, in `buffer`), or that it is wholly in one shadow per target.
    #[inline(always)]
    fn classify(
        &self,
        sm: &SurfaceMesh,
        tile: &Tile,
        shadows: &[Shadow],
        buffer: &mut [u16; MAX_TILE_SHADOWS],
    ) -> View {
        let (s0, s1, t0, t1) = self.origin_box(sm, tile);
        let mut n = 0;
        // Targets (bit k) wholly covered by one shadow.
        let mut covered = 0u8;
        for (k, sh) in shadows.iter().enumerate() {
            if !sh.meets(s0, s1, t0, t1) {
                continue;
            }
            if covered & (1 << sh.target) == 0 && sh.covers(s0, s1, t0, t1) {
                covered |= 1 << sh.target;
            }
            if n < MAX_TILE_SHADOWS {
                buffer[n] = k as u16;
            }
            n += 1;
        }
        let targets = if sm.has_elements { self.shooter.sample_count } else { 1 };
        // Targets of weight 0 draw no ray, but their blocks may still shoot: all count.
        let needed = (1u8 << targets) - 1;
        if n == 0 {
            View::Clear
        } else if covered & needed == needed {
            View::Blocked
        } else {
            View::Partial(n)
        }
    }

    /// The tile's receivers' visibility per target (1 or 0 per ray; for patch centres
    /// with corner rays, the unblocked fraction, in target 0), from `list` (or all) of
    /// `shadows`.
    #[inline(always)]
    fn shade(
        &self,
        sm: &SurfaceMesh,
        tile: &Tile,
        shadows: &[Shadow],
        list: Vec16,
        vis: &mut [[[f64; LANES]; 4]; LANES],
    ) {
        let blocked = |s: f64, t: f64, target: u8| list.blocks(shadows, s, t, target);
        let (nc, nr) = (tile.ncol as usize, tile.nrow as usize);
        if sm.has_elements {
            // Per target, the row's ray origins.
            let offsets = self.origin_offsets(sm);
            let mut ss = [[0.0; LANES]; 4];
            for (k, row) in ss.iter_mut().enumerate() {
                for (l, s) in row.iter_mut().enumerate() {
                    *s = sm.ray_s(tile.col0 + (l as u32).min(tile.ncol - 1)) + offsets[k].0;
                }
            }
            for (r, vr) in vis.iter_mut().enumerate().take(nr) {
                let t = sm.ray_t(tile.row0 + r as u32);
                match list {
                    Vec16::Some(ix) => {
                        for &i in ix {
                            let sh = &shadows[i as usize];
                            let k = usize::from(sh.target);
                            sh.block_row(&ss[k], t + offsets[k].1, &mut vr[k]);
                        }
                    }
                    Vec16::All => {
                        for sh in shadows {
                            let k = usize::from(sh.target);
                            sh.block_row(&ss[k], t + offsets[k].1, &mut vr[k]);
                        }
                    }
                }
            }
        } else if self.rays <= 1 {
            for (r, vr) in vis.iter_mut().enumerate().take(nr) {
                let t = sm.ray_t(tile.row0 + r as u32);
                for (c, v) in vr[0].iter_mut().enumerate().take(nc) {
                    if blocked(sm.ray_s(tile.col0 + c as u32), t, 0) {
                        *v = 0.0;
                    }
                }
            }
        } else {
            // Rays from each patch's first K corners; a corner's ray is shared by the
            // (up to four) patches of the tile around it.
            let mut seen = [[0.0f64; LANES + 1]; LANES + 1];
            for (j, row) in seen.iter_mut().enumerate().take(nr + 1) {
                let t = corner_coord(tile.row0 + j as u32, sm.v);
                for (i, v) in row.iter_mut().enumerate().take(nc + 1) {
                    let s = corner_coord(tile.col0 + i as u32, sm.u);
                    *v = if blocked(s, t, 0) { 0.0 } else { 1.0 };
                }
            }
            let k = usize::from(self.rays.min(4));
            let corners = [(0, 0), (1, 0), (1, 1), (0, 1)];
            for (r, vr) in vis.iter_mut().enumerate().take(nr) {
                for c in 0..nc {
                    let clear: f64 = corners[..k].iter().map(|(di, dj)| seen[r + dj][c + di]).sum();
                    vr[0][c] = clear / k as f64;
                }
            }
        }
    }

    /// Visibility by tracing every ray (for a target in the receiving plane): the
    /// weighted fraction, the same for every target.
    fn trace(
        &self,
        sm: &SurfaceMesh,
        tile: &Tile,
        candidates: &[u32],
        targets: &[DVec3; 4],
        vis: &mut [[[f64; LANES]; 4]; LANES],
        cache: &mut Option<u32>,
    ) {
        let shooter = self.shooter;
        // The same for every receiver of the tile.
        let samples = shooter.sample_count;
        let w = visibility::equal_weights(samples);
        let weights = if shooter.weights[..samples].iter().sum::<f64>() > 0.0 { &shooter.weights } else { &w };
        let offsets = self.origin_offsets(sm);
        for (r, vr) in vis.iter_mut().enumerate().take(tile.nrow as usize) {
            for c in 0..tile.ncol as usize {
                let (i, j) = (tile.col0 + c as u32, tile.row0 + r as u32);
                let v = if sm.has_elements {
                    let (s, t) = (sm.ray_s(i), sm.ray_t(j));
                    (0..samples)
                        .map(|q| {
                            let origin = sm.shape.point(s + offsets[q].0, t + offsets[q].1);
                            let (target, weight) = (&targets[q..q + 1], &weights[q..q + 1]);
                            visibility::unblocked_weight(self.mesh, candidates, origin, target, weight, cache)
                        })
                        .sum()
                } else if self.rays <= 1 {
                    visibility::unblocked_fraction(self.mesh, candidates, &[sm.receiver_point(i, j)], targets[0], cache)
                } else {
                    let k = usize::from(self.rays.min(4));
                    let corners = [(0, 0), (1, 0), (1, 1), (0, 1)];
                    let origins =
                        corners.map(|(di, dj)| sm.shape.point(corner_coord(i + di, sm.u), corner_coord(j + dj, sm.v)));
                    visibility::unblocked_fraction(self.mesh, candidates, &origins[..k], targets[0], cache)
                };
                for target in vr.iter_mut() {
                    target[c] = v;
                }
            }
        }
    }
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
fn band_avx512(ctx: &ShotContext, rec: &Receiving, band: &Band, out: BandSlices, scratch: &mut TileBlocks) {
    ctx.band_impl(rec, band, out, scratch);
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
fn band_avx2(ctx: &ShotContext, rec: &Receiving, band: &Band, out: BandSlices, scratch: &mut TileBlocks) {
    ctx.band_impl(rec, band, out, scratch);
}

/// For the receivers of `tile` whose cells a cover's edge crosses (`straddles`, of the
/// grid being shot: elements, or a coarse shot's quarters): which straddle each is, into
/// `pieces_of`. Whether there were any.
#[inline(always)]
fn straddle(
    straddles: &[Straddle],
    band: &Band,
    tile: &Tile,
    cols: u32,
    pieces_of: &mut [[u32; LANES]; LANES],
) -> bool {
    let mut any = false;
    for (r, row) in pieces_of.iter_mut().enumerate().take(band.rows as usize) {
        let first = (band.row0 + r as u32) * cols + tile.col0;
        let from = straddles.partition_point(|x| x.receiver < first);
        for (k, st) in straddles[from..].iter().take_while(|x| x.receiver < first + tile.ncol).enumerate() {
            row[(st.receiver - first) as usize] = (from + k) as u32;
            any = true;
        }
    }
    any
}

/// The eight nodes (xi, eta) of the quadratic serendipity square: corners, then edge
/// midpoints.
const SERENDIPITY: [(f64, f64); LANES] =
    [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0), (0.0, -1.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)];

/// A block far from a whole tile: its form factors' serendipity nodes there (ratios to
/// the point form factor of `point`).
#[derive(Clone, Copy, Debug, Default)]
struct InterpolatedBlock {
    block: u16,
    nodes: [f64; LANES],
    point: PointShooter,
}

/// A tile's blocks when it is near the shooter: `interpolated[..n]` far from the whole
/// tile, and `refined[..m]` the ones each row refines as its own distance asks.
/// (Scratch space, made once per thread: `run_bands`.)
struct TileBlocks {
    interpolated: [InterpolatedBlock; MAX_TILE_BLOCKS],
    refined: [u16; MAX_TILE_BLOCKS],
}

impl TileBlocks {
    fn new() -> TileBlocks {
        TileBlocks { interpolated: [InterpolatedBlock::default(); MAX_TILE_BLOCKS], refined: [0; MAX_TILE_BLOCKS] }
    }
}

/// A shooting polygon as a point: its centre and normal in a receiving plane's frame, and
/// its area.
#[derive(Clone, Copy, Debug, Default)]
struct PointShooter {
    center: DVec3,
    normal: DVec3,
    area: f64,
}

/// The point-to-point form factor from receivers (x, y) of a plane (its frame's
/// coordinates) to a polygon as a point at its centre: A cos cos / (pi r^2).
#[inline(always)]
fn point_form_factor(point: &PointShooter, x: &[f64; LANES], y: &[f64; LANES]) -> [f64; LANES] {
    let (c, n) = (point.center, point.normal);
    let k = point.area / std::f64::consts::PI;
    let mut out = [0.0; LANES];
    for l in 0..LANES {
        let (dx, dy) = (c.x - x[l], c.y - y[l]);
        let r2 = dx * dx + dy * dy + c.z * c.z;
        let cs = -(dx * n.x + dy * n.y + c.z * n.z);
        out[l] = k * c.z * cs / (r2 * r2);
    }
    out
}

/// The quadratic serendipity basis (the weight of each node of `SERENDIPITY`; exact for
/// every quadratic, and for x^2 y and x y^2) for a row of lanes at `xi[l]`, `eta`:
/// computed once a row, it serves every polygon interpolated there.
#[inline(always)]
fn serendipity_basis(xi: &[f64; LANES], eta: f64) -> [[f64; LANES]; 8] {
    let mut basis = [[0.0; LANES]; 8];
    let (ym, yp, yy) = (1.0 - eta, 1.0 + eta, 1.0 - eta * eta);
    for (l, &xi) in xi.iter().enumerate() {
        let (xm, xp, xx) = (1.0 - xi, 1.0 + xi, 1.0 - xi * xi);
        basis[0][l] = 0.25 * xm * ym * (-xi - eta - 1.0);
        basis[1][l] = 0.25 * xp * ym * (xi - eta - 1.0);
        basis[2][l] = 0.25 * xp * yp * (xi + eta - 1.0);
        basis[3][l] = 0.25 * xm * yp * (-xi + eta - 1.0);
        basis[4][l] = 0.5 * xx * ym;
        basis[5][l] = 0.5 * xp * yy;
        basis[6][l] = 0.5 * xx * yp;
        basis[7][l] = 0.5 * xm * yy;
    }
    basis
}

/// The interpolant of node values `f` in each lane of a row, from its `basis`.
#[inline(always)]
fn interpolate(basis: &[[f64; LANES]; 8], f: &[f64; LANES]) -> [f64; LANES] {
    let mut out = [0.0; LANES];
    for (b, &f) in basis.iter().zip(f) {
        for l in 0..LANES {
            out[l] += b[l] * f;
        }
    }
    out
}

/// The next tile's (or band's) width along a run of `left` receivers, at most `most`:
/// where a full one would leave fewer than 3, the last two share what is left, so no
/// tile is too narrow to interpolate (`far_tile`, `split_blocks`).
fn tile_span(left: u32, most: u32) -> u32 {
    if left > most && left < most + 3 {
        left.div_ceil(2)
    } else {
        left.min(most)
    }
}

/// Each lane's coordinate xi in [-1, 1] across a tile (of at least two columns).
#[inline(always)]
fn tile_xi(tile: &Tile, ss: &[f64; LANES]) -> [f64; LANES] {
    let (s0, s1) = (ss[0], ss[tile.ncol.max(2) as usize - 1]);
    let mut xi = [0.0; LANES];
    for (l, v) in xi.iter_mut().enumerate() {
        *v = 2.0 * (ss[l] - s0) / (s1 - s0) - 1.0;
    }
    xi
}

/// A tile's view of the shooter.
#[derive(Clone, Copy, Debug)]
enum View {
    /// No shadow meets it: visibility 1.
    Clear,
    /// Wholly in shadow for every target: visibility 0.
    Blocked,
    /// This many shadows meet it.
    Partial(usize),
    /// Rays must be traced.
    Trace,
}

/// Which of a surface's shadows a tile tests.
#[derive(Clone, Copy)]
enum Vec16<'a> {
    Some(&'a [u16]),
    All,
}

impl Vec16<'_> {
    /// Whether a shadow for `target` among these (of `shadows`) holds (s, t): the ray from
    /// there to that target is blocked.
    #[inline(always)]
    fn blocks(self, shadows: &[Shadow], s: f64, t: f64, target: u8) -> bool {
        let hit = |sh: &Shadow| sh.target == target && sh.contains(s, t);
        match self {
            Vec16::Some(ix) => ix.iter().any(|&k| hit(&shadows[usize::from(k)])),
            Vec16::All => shadows.iter().any(hit),
        }
    }
}

/// A block of receivers: columns `col0 .. col0 + ncol`, rows `row0 .. row0 + nrow`.
#[derive(Clone, Copy, Debug)]
struct Tile {
    col0: u32,
    row0: u32,
    ncol: u32,
    nrow: u32,
}

/// Parallelogram coordinate of patch-grid vertex `i` of `cells`, moved
/// `mesh::RAY_EDGE_INSET` of a patch inside the surface on its edges (so a ray from a
/// corner on a seam does not start under the rim of the surface across it).
fn corner_coord(i: u32, cells: u32) -> f64 {
    crate::mesh::vertex_coord(i, cells, crate::mesh::RAY_EDGE_INSET)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Limits;

    #[test]
    fn a_cell_splits_in_front_of_the_shooters_plane_into_two_parts_by_height() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        // (h, cell): the two parts' shares and centroids, or no crossing.
        type Parts = Option<[(f64, (f64, f64)); 2]>;
        let cases: [([f64; 3], [f64; 4], Parts); 5] = [
            // h = s - 0.3 on the unit cell: in front for s > 0.3, greatest h 0.7.
            ([1.0, 0.0, -0.3], [0.0, 1.0, 0.0, 1.0], Some([(0.35, (0.475, 0.5)), (0.35, (0.825, 0.5))])),
            // The other way round: in front for s < 0.3.
            ([-1.0, 0.0, 0.3], [0.0, 1.0, 0.0, 1.0], Some([(0.15, (0.225, 0.5)), (0.15, (0.075, 0.5))])),
            // Along t, on a cell 2 x 4 from (1, 2): in front for t > 5, of 2 to 6.
            ([0.0, 2.0, -10.0], [1.0, 3.0, 2.0, 6.0], Some([(0.125, (2.0, 5.25)), (0.125, (2.0, 5.75))])),
            // Wholly in front, wholly behind: not crossed.
            ([1.0, 0.0, 0.5], [0.0, 1.0, 0.0, 1.0], None),
            ([1.0, 1.0, -3.0], [0.0, 1.0, 0.0, 1.0], None),
        ];
        for (h, [s0, s1, t0, t1], expected) in cases {
            let got = parts_in_front(&h, s0, s1, t0, t1);
            match (got, expected) {
                (None, None) => {}
                (Some(got), Some(want)) => {
                    for ((a, (s, t)), (b, (u, v))) in got.iter().zip(&want) {
                        assert!(close(*a, *b) && close(*s, *u) && close(*t, *v), "{h:?}: {got:?} vs {want:?}");
                    }
                }
                _ => panic!("{h:?}: {got:?} vs {expected:?}"),
            }
        }
    }

    #[test]
    fn a_solve_stops_for_divergence_first_then_convergence_the_shot_limit_and_cancellation() {
        let settings = SolveSettings { threshold: 0.01, max_shots: Some(10), shadow_rays: 0, relaxation: 1.0 };
        let diverged = Some(Stop::Diverged);
        // (unshot power, a shooter left, shots done, cancelled): the stop, emitting 2.
        let cases = [
            ((1.0, true, 3, false), None),
            ((0.02, true, 3, false), Some(Stop::Converged)),
            ((1.0, false, 3, false), Some(Stop::Converged)),
            ((1.0, true, 10, false), Some(Stop::MaxShots)),
            ((1.0, true, 3, true), Some(Stop::Cancelled)),
            ((0.0, true, 10, true), Some(Stop::Converged)),
            ((2e6, true, 3, false), None),
            ((2.1e6, true, 3, false), diverged),
            // NaN compares false with the threshold and with every power: without the
            // guard it ran to max_shots, or stopped "converged" with no shooter.
            ((f64::NAN, true, 3, false), diverged),
            ((f64::NAN, false, 3, false), diverged),
            ((f64::INFINITY, true, 10, true), diverged),
        ];
        for ((unshot, shooter, shots, cancelled), want) in cases {
            let got = stop_before_shot(unshot, shooter.then_some(0), 2.0, shots, &settings, cancelled);
            assert_eq!(got, want, "unshot {unshot}, shooter {shooter}, shots {shots}, cancelled {cancelled}");
        }
    }

    #[test]
    fn a_solve_whose_unshot_light_turns_non_finite_stops_at_once_as_diverged() {
        let src = include_str!("../../scenes/twopatch.gn");
        let scene = Scene::from_script(src, &Limits::default()).expect("a valid scene");
        let mesh = Mesh::new(&scene);
        let mut solver = Solver::new(&scene, &mesh);
        // What a fault in a shot would leave (the gather sums the patches' powers).
        solver.next = (f64::NAN, Some(0));
        let mut config = SolveConfig::from_scene(&scene);
        config.settings.max_shots = Some(1_000_000);
        let solution = solver.run(&config, &mut (), &Cancel::new());
        assert_eq!((solution.stats.stop, solution.stats.shots), (Stop::Diverged, 0));
    }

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

    #[test]
    fn coarse_receivers_split_each_patch_into_quarters_that_its_elements_fill() {
        let src = "gn_material m radiosity reflect 0.5 0.5 0.5\n\
                   gn_material e radiosity reflect 0 0 0 emission 1 1 1\n\
                   gn_model a recsurface {{0 0 0} {1 0 0} {0 1 0}} subdivide 2 1 elements 7 2 material m\n\
                   gn_model b recsurface {{0 0 1} {0 1 1} {1 0 1}} subdivide 1 3 elements 1 1 material e\n\
                   gn_camera c eye 0 0 -5 lookat 0 0 0\ngn_render c\n";
        let scene = Scene::from_script(src, &Limits::default()).expect("a valid scene");
        let mesh = Mesh::new(&scene);
        let coarse = coarse_grid(&mesh);
        // Halves along sides of at least COARSE_SPLIT elements (7 x 2 elements: two
        // halves a patch), numbered surface after surface.
        assert_eq!(coarse.iter().map(SurfaceMesh::receiver_count).collect::<Vec<_>>(), [2 * 2, 3]);
        assert_eq!((coarse[0].first_receiver, coarse[1].first_receiver), (0, 4));
        for (sm, csm) in mesh.surfaces.iter().zip(&coarse) {
            let (cols, rows) = sm.element_grid();
            let mut used = vec![0; csm.receiver_count()];
            for j in 0..rows {
                for i in 0..cols {
                    let k = coarse_receiver(sm, csm, i, j);
                    let local = k - csm.first_receiver as usize;
                    let (ci, cj) = (
                        (local % csm.receiver_grid().0 as usize) as u32,
                        (local / csm.receiver_grid().0 as usize) as u32,
                    );
                    // In the element's own patch.
                    assert_eq!((ci / csm.elements[0], cj / csm.elements[1]), (i / sm.elements[0], j / sm.elements[1]));
                    used[local] += 1;
                }
            }
            assert!(used.iter().all(|&n| n > 0), "every quarter stands for some elements: {used:?}");
        }
    }

    #[test]
    fn each_shooter_block_is_tiled_by_its_children_at_the_next_level() {
        for (m, n) in [(12, 12), (5, 5), (12, 7), (3, 1), (1, 1), (16, 9), (6, 11)] {
            let src = format!(
                "gn_material m radiosity reflect 0.5 0.5 0.5 emission 1 1 1\n\
                 gn_model a recsurface {{{{0 0 0}} {{2 0 0}} {{0 1 0}}}} subdivide 1 1 elements {m} {n} material m\n\
                 gn_camera c eye 0 0 -5 lookat 0 0 0\ngn_render c\n"
            );
            let scene = Scene::from_script(&src, &Limits::default()).expect("a valid scene");
            let mesh = Mesh::new(&scene);
            let mut solver = Solver::new(&scene, &mesh);
            solver.prepare_shooter(0, 1.0);
            let shot = &solver.shooter;
            let area = |b: &Block| (b.shape[1] - b.shape[0]).cross(b.shape[3] - b.shape[0]).length();
            for (k, block) in shot.blocks.iter().enumerate() {
                let children = &block.children[..usize::from(block.child_count)];
                let single = area(block) <= 2.0 / f64::from(m * n) * (1.0 + 1e-9);
                let last = usize::from(block.level) + 1 == shot.levels;
                assert_eq!(children.is_empty(), single || last, "{m} x {n}: block {k} at level {}", block.level);
                if children.is_empty() {
                    continue;
                }
                let sum: f64 = children.iter().map(|&c| area(&shot.blocks[usize::from(c)])).sum();
                assert!((sum - area(block)).abs() <= 1e-12, "{m} x {n}: block {k}'s children cover {sum}");
                let power: DVec3 = children
                    .iter()
                    .map(|&c| {
                        let c = &shot.blocks[usize::from(c)];
                        c.power * area(c)
                    })
                    .sum();
                assert!((power / area(block) - block.power).length() <= 1e-12);
                for &c in children {
                    let c = &shot.blocks[usize::from(c)];
                    assert_eq!(c.level, block.level + 1);
                    assert!(c.shape[..4]
                        .iter()
                        .all(|p| p.cmpge(block.bounds.min - 1e-12).all() && p.cmple(block.bounds.max + 1e-12).all()));
                }
            }
        }
    }
}
