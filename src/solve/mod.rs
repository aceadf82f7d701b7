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
//! the unblocked fraction of its shadow rays. Receivers are the patch centres or, on
//! surfaces with `elements`, the element centres or vertices (see `mesh`). Each element
//! keeps its own unshot radiosity; a patch's is the mean of its elements', and it shoots
//! the elements' light as a hierarchy of blocks (`shooter`). So shots scale with the
//! patches, accuracy with the elements. Overshooting and coarse shots (`coarse`) speed it
//! up and keep the fixed point of the iteration. The solve stops when the unshot power is
//! at most `threshold` x the emitted power, after `max_shots`, or when cancelled
//! (`control`).
//!
//! The files, by concept:
//!
//! - `control`: the caller's side (cancel, observe, stop rule, solution); `tuning`: every
//!   tuned constant; `solver`: the state and the shot loop.
//! - `shooter`: the shooting patch's blocks and aim; `surfaces`, `straddle`: what each
//!   surface needs, and the elements that covers lying on it cut; `coarse`: coarse shots.
//! - A shot (`schedule`: bands, slices and the one fork-join) runs three steps per
//!   receiving surface, the surfaces in parallel, allocation-free once the buffers have
//!   grown: `receiving` (step 1: the shooter clipped to the surface's plane, occluders and
//!   shadows), `band` (step 2: per band of rows and tile of receivers, its `tile`
//!   visibility and `interpolate`d or exact form factors, then each `row`'s light, with
//!   `horizon` where the shooter's plane crosses the surface) and `gather` (step 3:
//!   elements and patches).
//! - `adapt`, `remesh`, `penumbra`: the adaptive solve, the move onto a refined mesh, and
//!   the record of where shadow rays disagreed, which the refinement reads.
//! - `triangles`, `group_shot`, `sweep`, `triangle_remesh`: triangle meshes' light, the
//!   shots of their groups, the stochastic sweeps of their reflected light on large
//!   meshes, and their part of the move onto a refined mesh.
//! - `kernel` (the form-factor inner loop), `isa` (the one dispatch over AVX-512, AVX2 and
//!   portable code), `formfactor`, `visibility`, `contact`, `ambient`: the numerical parts,
//!   each replaceable on its own.
//!
//! Every receiver, element and patch is computed independently given the shooter, and
//! every sum is taken in a fixed order, so results are bit-identical whatever the number
//! of threads.

pub mod ambient;
pub mod contact;
pub mod formfactor;
pub mod kernel;
pub mod visibility;

mod adapt;
mod band;
mod coarse;
mod control;
mod draws;
mod gather;
mod group_shot;
mod horizon;
mod interpolate;
mod isa;
mod penumbra;
mod receiving;
mod remesh;
mod row;
mod schedule;
mod shooter;
mod solver;
mod straddle;
mod surfaces;
mod sweep;
mod tile;
mod triangle_remesh;
mod triangles;
mod tuning;

#[cfg(test)]
mod test_rng;

pub use adapt::{solve_adaptive, Refinement};
pub use control::{Cancel, Observer, Progress, Solution, SolveConfig, SolveStats, Stop};
pub use solver::{solve, Solver};
