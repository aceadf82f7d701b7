//! The solve as a process: the same bits on any number of threads, cancellation within
//! one shot, progress and snapshots when asked, a display estimate that never changes
//! the solution, and the shot limit.

use gnrad::mesh::Mesh;
use gnrad::scene::Scene;
use gnrad::solve::{Cancel, Observer, Progress, SolveConfig, Solver, Stop};

use crate::common::solve::{cornell, mesh_and_solve, scene, solve_on_one_and_two_threads, Receivers};
use crate::receiver_kinds;

/// The Cornell room, as plain patches (6 x 6 a wall, at most 150 shots) or with
/// elements (3 x 3 patches of 3 x 3 elements a wall, at most 60 shots).
fn cornell_room(kind: Receivers) -> Scene {
    let mut s = match kind {
        Receivers::Patches => scene(&cornell(6)),
        _ => scene(
            &cornell(3)
                .replace("subdivide $walls $walls", &format!("subdivide $walls $walls {}", kind.elements([3, 3]))),
        ),
    };
    assert_eq!(s.surfaces.iter().any(|s| s.elements.is_some()), kind.has_elements(), "cornell.gn meshed as {kind:?}");
    s.solve.max_shots = Some(if kind.has_elements() { 60 } else { 150 });
    s
}

/// Solving on one thread or on two gives the same shots and the same bits, with and
/// without overshooting.
fn results_are_bit_identical_with_one_or_two_threads(kind: Receivers) {
    for overshoot in [1.0, 1.2] {
        let mut scene = cornell_room(kind);
        scene.solve.relaxation = overshoot;
        solve_on_one_and_two_threads(&scene, &Mesh::new(&scene));
    }
}
receiver_kinds!(results_are_bit_identical_with_one_or_two_threads, [patches, centres]);

/// Cancels the solve once it reports `at` shots, and records what it reports.
struct CancelAfter {
    cancel: Cancel,
    at: u64,
    progress: Vec<Progress>,
    snapshots: Vec<u64>,
}

impl Observer for CancelAfter {
    fn progress(&mut self, p: &Progress) {
        self.progress.push(*p);
        if p.shots == self.at {
            self.cancel.cancel();
        }
    }
    fn snapshot(&mut self, shots: u64, _solver: &Solver) {
        self.snapshots.push(shots);
    }
}

/// A solve cancelled after shot 25 stops there, having reported progress after every
/// shot and a snapshot every 10; its unshot fraction falls (progressive refinement
/// shoots the most first).
fn cancellation_stops_within_one_shot_and_progress_and_snapshots_are_reported(kind: Receivers) {
    let scene = cornell_room(kind);
    let mesh = Mesh::new(&scene);
    let cancel = Cancel::new();
    let mut obs = CancelAfter { cancel: cancel.clone(), at: 25, progress: Vec::new(), snapshots: Vec::new() };
    let config = SolveConfig { snapshot_every: 10, ..SolveConfig::from_scene(&scene) };
    let solution = Solver::new(&scene, &mesh).run(&config, &mut obs, &cancel);
    assert_eq!((solution.stats.stop, solution.stats.shots), (Stop::Cancelled, 25), "{kind:?}");
    assert_eq!(obs.snapshots, [10, 20], "{kind:?}");
    assert_eq!(obs.progress.iter().map(|p| p.shots).collect::<Vec<_>>(), (1..=25).collect::<Vec<_>>(), "{kind:?}");
    let (first, last) = (obs.progress[0], obs.progress[obs.progress.len() - 1]);
    assert!(last.unshot_fraction < first.unshot_fraction, "{kind:?}");
}
receiver_kinds!(cancellation_stops_within_one_shot_and_progress_and_snapshots_are_reported, [patches, centres]);

/// The ambient estimate brightens what intermediate images show, per patch and per
/// receiver, and leaves the solver's radiosity as it was.
fn the_ambient_estimate_never_changes_the_solution(kind: Receivers) {
    let scene = cornell_room(kind);
    let mesh = Mesh::new(&scene);
    let mut solver = Solver::new(&scene, &mesh);
    for _ in 0..20 {
        solver.shoot_next();
    }
    let (patches, receivers) = (solver.radiosity().to_vec(), solver.receiver_radiosity());
    let (shown_patches, shown_receivers) = (solver.radiosity_with_ambient(), solver.receiver_radiosity_with_ambient());
    assert_eq!(solver.radiosity(), &patches[..], "{kind:?}");
    assert_eq!(solver.receiver_radiosity(), receivers, "{kind:?}");
    assert!(shown_patches.iter().zip(&patches).all(|(s, b)| s.cmpge(*b).all()), "{kind:?}");
    assert!(shown_receivers.iter().zip(&receivers).all(|(s, b)| s.cmpge(*b).all()), "{kind:?}");
    assert!(solver.ambient().min_element() > 0.0, "{kind:?}");
}
receiver_kinds!(the_ambient_estimate_never_changes_the_solution, [patches, centres]);

/// `maxshots` stops the solve at that many shots.
fn max_shots_stops_the_solve(kind: Receivers) {
    let scene = cornell_room(kind);
    let (_, solution) = mesh_and_solve(&scene);
    let limit = scene.solve.max_shots.expect("a shot limit");
    assert_eq!((solution.stats.stop, solution.stats.shots), (Stop::MaxShots, limit), "{kind:?}");
}
receiver_kinds!(max_shots_stops_the_solve, [patches, centres]);
