//! Every tuned constant of the solver, one a line, with what it trades and the benchmark
//! that re-tunes it. Accuracy figures compare per-surface means with the fine reference
//! (`cargo bench --bench gems`); speed figures are whole solves. Numerical tolerances
//! (ray and clip margins) are not tuned and stay with the code they guard.

/// Receiver rows per band, the unit of parallel work and a tile's height (at most `LANES`): `cargo bench --bench gems -- elements`.
pub(super) const BAND_ROWS: u32 = 8;
/// Fewest receivers a run of bands is split between threads at (fork-join cost against balance): `cargo bench --bench gems -- elements`.
pub(super) const BAND_GRAIN: usize = 400;
/// Patches per partial sum of the unshot total (rounding of the stop rule, not speed): `cargo bench --bench solve -- solve`.
pub(super) const PATCH_CHUNK: usize = 128;
/// Finest level of a shooter's block hierarchy, level L cutting it into up to 2^L x 2^L blocks: `cargo bench --bench gems -- layouts`.
pub(super) const MAX_LEVEL: usize = 4;
/// A block shoots whole to receivers at least this many of its sizes away (accuracy near a shooter against time): `cargo bench --bench gems -- layouts`.
pub(super) const NEAR: f64 = 1.6;
/// `NEAR` in coarse shots, which send the last, smooth light: `cargo bench --bench gems -- layouts`.
pub(super) const COARSE_SHOT_NEAR: f64 = 1.0;
/// A block whose convex cut by covers leaves out more than this share of its free part shoots whole: `cargo bench --bench gems -- layouts`.
pub(super) const SCATTERED: f64 = 0.1;
/// ... and counts as this many times its size for `NEAR`, so nearer rows see its children: `cargo bench --bench gems -- layouts`.
pub(super) const SCATTERED_SIZE: f64 = 2.0;
/// Most convex pieces of its free part an element a cover's edge crosses takes its light on: `cargo bench --bench gems -- layouts`.
pub(super) const FREE_PIECES: usize = 3;
/// ... leaving out pieces under this share of the free part: `cargo bench --bench gems -- layouts`.
pub(super) const MIN_PIECE_SHARE: f64 = 0.05;
/// Tiles at least this many diagonals from a block interpolate its form factors from eight exact ones: `cargo bench --bench gems -- layouts`.
pub(super) const FAR_TILE: f64 = 1.1;
/// Most blocks a tile sorts into interpolated and refined ones; with more its rows refine from the whole patch: `cargo bench --bench gems -- elements`.
pub(super) const MAX_TILE_BLOCKS: usize = 160;
/// Most shadows a tile lists; with more it tests its surface's whole list: `cargo bench --bench gems -- elements`.
pub(super) const MAX_TILE_SHADOWS: usize = 64;
/// Unshot fraction below which shots are coarse, received on patch quarters (time against detail): `cargo bench --bench gems -- layouts`.
pub(super) const COARSE_BELOW: f64 = 0.02;
/// A coarse shot halves a patch along a side of at least this many elements (else one receiver a side): `cargo bench --bench gems -- layouts`.
pub(super) const COARSE_SPLIT: u32 = 5;
/// Coarse shots only where patches hold at least this many elements on average (else they save little): `cargo bench --bench gems -- elements`.
pub(super) const COARSE_ELEMENTS: usize = 8;
/// ... and are at least this many (fewer patches are too large to stand for their elements): `cargo bench --bench gems -- elements`.
pub(super) const COARSE_PATCHES: usize = 100;
/// In a coarse shot, patches within this many quarter sizes of the shooter take it on their elements: `cargo bench --bench gems -- layouts`.
pub(super) const COARSE_NEAR: f64 = 0.5;
/// ... if those patches are at least this share of their surface (else they cost as much and move its mean little): `cargo bench --bench gems -- layouts`.
pub(super) const COARSE_NEAR_SHARE: f64 = 0.25;
/// Unshot fractions at which an adaptive solve pauses to refine its mesh (early: shadows and the slot's light are placed; later: finer indirect light) : `cargo bench --bench gems -- written`.
pub(super) const PAUSES: [f64; 1] = [0.6];
/// Shots sending at least this share of the emitted power record penumbrae, which the adaptive solve refines at (direct light and the largest reflections; lower, faint indirect shadows cost elements and no accuracy): `cargo bench --bench gems -- written`.
pub(super) const PENUMBRA_SHOT: f32 = 0.02;
/// Light reaches triangles by Russian roulette below the emitted power over this many quanta per triangle element (noise against time): `cargo bench --bench solve -- mesh-scale`.
pub(super) const ROULETTE_QUANTA: f64 = 16.0;
/// From this many triangle elements light reaches them by roulette, and in scenes of triangles alone reflected light goes in stochastic sweeps (`sweep`): `cargo bench --bench solve -- mesh-scale`.
pub(super) const LARGE_MESH: usize = 16_384;
/// Rays a shot onto a large mesh first traces from the shooter, to find the groups in its sight: `cargo bench --bench solve -- mesh-scale`.
pub(super) const SCOUT_RAYS: u32 = 4096;
/// A node of triangles none of them hit, though this many would in full sight (its box's solid angle), gets the shot with `OCCLUDED_KEEP` (noise where a box's bound overrates its sight, against time): `cargo bench --bench solve -- mesh-scale`.
pub(super) const SCOUT_HITS: f64 = 8.0;
/// ... that probability (its light then times its inverse; once on a path from the root, so weights stay at most its inverse): `cargo bench --bench solve -- mesh-scale`.
pub(super) const OCCLUDED_KEEP: f64 = 0.0625;
/// A shot puts at most this times its flux on the triangles (point samples' overrating let through, against light made): `cargo test --test obj_files closed`.
pub(super) const FLUX_MARGIN: f64 = 1.1;
