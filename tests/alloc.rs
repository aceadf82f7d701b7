//! The solver's inner loop allocates nothing once its buffers have grown: a shot's
//! polygons, shadows, bands and gathers reuse the solver's own buffers, so a shot costs
//! its arithmetic and no allocator's locks or page faults, on however many threads. Its
//! own test binary, because it counts every allocation of the process.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};

mod common;

use common::solve::{bench_scene, scene};
use gnrad::mesh::Mesh;
use gnrad::solve::Solver;

/// The system allocator, counting allocations (and reallocations).
struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

// SAFETY: every call is passed on to the system allocator unchanged.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc(layout) }
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.alloc_zeroed(layout) }
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        unsafe { System.realloc(ptr, layout, new_size) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Shots that grow a buffer come first (each surface's polygons, shadows and candidate
/// lists grow to the largest any shooter has needed): after these, none allocates.
const WARM_UP_SHOTS: usize = 100;

#[test]
fn shots_allocate_nothing_once_the_buffers_have_grown() {
    // The 2k Gems room: elements, covers (the blocks on the floor), plain patches (the
    // light), and coarse shots at the end, on two threads as the service solves.
    let scene = scene(&bench_scene("gems-room-2k-e4.gn"));
    let mesh = Mesh::new(&scene);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().expect("a thread pool");
    let per_shot = pool.install(|| {
        let mut solver = Solver::new(&scene, &mesh);
        let mut per_shot = Vec::with_capacity(1000);
        while solver.unshot_fraction() > scene.solve.threshold && per_shot.len() < 1000 {
            let before = ALLOCATIONS.load(Ordering::Relaxed);
            solver.shoot_next();
            per_shot.push(ALLOCATIONS.load(Ordering::Relaxed) - before);
        }
        per_shot
    });
    assert!(per_shot.len() > 2 * WARM_UP_SHOTS, "{} shots: too few to tell", per_shot.len());
    let late: Vec<(usize, usize)> =
        per_shot.iter().copied().enumerate().skip(WARM_UP_SHOTS).filter(|&(_, n)| n > 0).collect();
    assert!(late.is_empty(), "shots after the first {WARM_UP_SHOTS} that allocated (shot, allocations): {late:?}");
}
