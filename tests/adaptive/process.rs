//! The adaptive solve as a process: the same bits on one thread or two, the same answer
//! whenever its elements were made, and its mesh within the budget and the service's
//! element limit.

use glam::DVec3;
use gnrad::mesh::Plan;
use gnrad::scene::{Limits, Scene};
use gnrad::solve::{Refinement, Stop};

use crate::common::solve::cornell;
use crate::{scene, scene_within, shadowed_floor, small_lamp, solve_own, solve_plan, solved, worst_relative};

/// `scenes/cornell.gn` as a user writes it, coarse: 4 x 4 patches a wall (its blocks
/// and lamp as written), solved to `threshold`.
fn coarse_cornell(threshold: f64) -> Scene {
    let src = cornell(4);
    assert!(src.contains("threshold 0.01"));
    scene(&src.replace("threshold 0.01", &format!("threshold {threshold}")))
}

/// The bits of every value in `values`.
fn bits(values: &[DVec3]) -> Vec<u64> {
    values.iter().flat_map(|b| b.to_array().map(f64::to_bits)).collect()
}

/// The Cornell room run through the pipeline on its own mesh (to threshold 0.03: it
/// refines twice) on a pool of one thread and on one of two ends on the same mesh with
/// the same shots, the same bits per user patch and per display receiver, and the same
/// final image.
#[test]
fn adaptive_results_are_bit_identical_with_one_or_two_threads() {
    let scene = coarse_cornell(0.03);
    let on = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
        pool.install(|| solved(&scene))
    };
    let (one, two) = (on(1), on(2));
    println!("Cornell room on 1 and 2 threads: {} -> {} elements, {} shots", one.start, one.elements, one.stats.shots);
    assert!(one.elements as u64 > one.start, "the room was not refined");
    assert_eq!((one.elements, one.stats.shots), (two.elements, two.stats.shots));
    assert_eq!(bits(&one.patches), bits(&two.patches));
    assert_eq!(bits(&one.receivers), bits(&two.receivers));
    assert_eq!(one.image, two.image);
}

/// A scene that refines, solved to threshold 1e-4 adaptively, and the plan it ended on
/// solved from the start with no refinement (every element there from the first shot):
/// every surface's mean radiosity, in every channel, within 0.5%. New elements re-gather
/// the light shot before they were made; without it they would miss it. What remains
/// is where shadow rays went: they aim where a shooter's light is, which differs
/// between the shots of the two solves.
fn the_answer_does_not_depend_on_when_elements_were_made(scene: &Scene, name: &str) {
    let adaptive = solve_own(scene);
    assert_eq!(adaptive.solution.stats.stop, Stop::Converged, "{name}");
    assert!(adaptive.refined(), "{name}: not refined");
    let plan = Plan::of(&adaptive.mesh).expect("a planned mesh");
    let scratch = solve_plan(scene, plan, Refinement { tolerance: f64::INFINITY, budget: 0 });
    assert_eq!(scratch.mesh.element_count(), adaptive.mesh.element_count(), "{name}");
    let off = worst_relative(&adaptive.means(), &scratch.means());
    println!(
        "{name}: {} -> {} elements, surface means against the final plan from the start: worst {:.2e}",
        adaptive.start,
        adaptive.mesh.element_count(),
        off
    );
    assert!(off < 5e-3, "{name}: a surface mean differs by {:.3}%", 100.0 * off);
}

/// The Cornell room from 4 x 4 patches a wall: measured 0.32% (0.16% without shadow rays).
#[test]
fn the_cornell_rooms_answer_does_not_depend_on_when_its_elements_were_made() {
    the_answer_does_not_depend_on_when_elements_were_made(&coarse_cornell(1e-4), "Cornell room");
}

/// The floor under a plate's shadow, beside a wall: measured 0.017%.
#[test]
fn a_shadowed_floors_answer_does_not_depend_on_when_its_elements_were_made() {
    let floor = shadowed_floor("subdivide 2 2", "threshold 0.0001");
    the_answer_does_not_depend_on_when_elements_were_made(&scene(&floor), "shadowed floor");
}

/// With `budget N` the final mesh has at most max(N, the starting plan's) elements,
/// whatever N: below the start (no refinement), between, and above what the solve
/// makes unbounded; a budget between refines up to it and no further.
#[test]
fn the_budget_bounds_the_adaptive_mesh() {
    let lamp = scene(&small_lamp("subdivide 4 4", "tolerance 0.02"));
    let free = solve_own(&lamp);
    let (start, most) = (free.start, free.mesh.element_count() as u64);
    assert!(most > start + 500, "the floor refines too little to test: {start} -> {most}");
    for budget in [1, start - 1, start, start + 200, (start + most) / 2, most - 1, most + 1000] {
        let mut within = lamp.clone();
        within.solve.budget = budget;
        let own = solve_own(&within);
        let elements = own.mesh.element_count() as u64;
        println!("budget {budget}: {start} -> {elements} elements");
        assert!(elements <= budget.max(start), "budget {budget}: {elements} elements");
        if budget > start + 200 {
            assert!(own.refined(), "budget {budget}: not refined");
        }
    }
    // The budget as a script gives it, through the pipeline.
    let half = (start + most) / 2;
    let run = solved(&scene(&small_lamp("subdivide 4 4", &format!("tolerance 0.02 budget {half}"))));
    assert!(run.elements as u64 <= half && run.elements as u64 > start, "budget {half}: {} elements", run.elements);
}

/// The service's element limit (`--max-elements`, `Limits::max_elements`) is the budget
/// of a script that gives none, so the run stays within it; a script's own budget under
/// the limit holds as given.
#[test]
fn the_element_limit_bounds_a_run_without_a_budget() {
    let free = solve_own(&scene(&small_lamp("subdivide 4 4", "tolerance 0.02")));
    let (start, most) = (free.start, free.mesh.element_count() as u64);
    let limit = (start + most) / 2;
    let limits = Limits { max_elements: limit, ..Limits::default() };
    let limited = scene_within(&small_lamp("subdivide 4 4", "tolerance 0.02"), &limits);
    assert_eq!(limited.solve.budget, limit);
    let run = solved(&limited);
    println!("element limit {limit}: {start} -> {} elements (unbounded {most})", run.elements);
    assert!(run.elements as u64 <= limit && run.elements as u64 > start, "{} elements", run.elements);
    let under = scene_within(&small_lamp("subdivide 4 4", &format!("tolerance 0.02 budget {}", start + 200)), &limits);
    let run = solved(&under);
    assert!(run.elements as u64 <= start + 200, "{} elements", run.elements);
}
