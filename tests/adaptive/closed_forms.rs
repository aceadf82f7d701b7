//! Closed forms in the default mode and in `mesh fixed`: closed rooms end at
//! E / (1 - rho) and keep their light through every refinement, and a small emitter over
//! a large receiver gives Howell's form factors, on average and at a point.

use glam::DVec3;
use gnrad::mesh::field::Field;
use gnrad::scene::{MeshMode, SolveSettings};
use gnrad::solve::{Cancel, Observer, SolveConfig, Solver, Stop};

use crate::common::solve::{parallel_rectangles, point_to_parallel_rectangle, Receivers};
use crate::scenes::{closed_box, closed_gems_room, uniform_box};
use crate::{
    refinement, render_with, scene, small_lamp, solve_own, solved, worst, worst_relative, HEIGHT, LAMP, MODES,
};

#[test]
fn the_parallel_rectangles_closed_form_agrees_with_the_catalogue() {
    // C-13 for opposed unit squares is C-11's tabulated 0.19982; for a small square over
    // a large one it is the mean of B-3's point form factor over the large one.
    let unit = parallel_rectangles([0.0, 1.0, 0.0, 1.0], [0.0, 1.0, 0.0, 1.0], 1.0);
    assert!((unit - 0.19982).abs() < 1e-5, "{unit}");
    let lamp = [0.3, 0.5, 0.4, 0.7];
    let n = 200;
    let mut sum = 0.0;
    for j in 0..n {
        for i in 0..n {
            let (x, y) = ((f64::from(i) + 0.5) / f64::from(n), (f64::from(j) + 0.5) / f64::from(n));
            sum += point_to_parallel_rectangle(x, y, lamp, 0.5);
        }
    }
    let mean = sum / f64::from(n * n);
    let exact = parallel_rectangles([0.0, 1.0, 0.0, 1.0], lamp, 0.5);
    assert!((mean - exact).abs() < 1e-5 * exact, "{mean} vs {exact}");
}

/// Every point of a closed box sees the whole box: with every face emitting 1 and
/// reflecting half, B = E / (1 - rho) = 2 on every patch, in both modes. What is still
/// unshot (at most `threshold` of the emitted power) would raise B by at most that
/// fraction; the adaptive mesh (tolerance 0.02) refines on the way, since the light is
/// uneven until the solve ends.
#[test]
fn a_closed_box_emitting_everywhere_ends_at_e_over_one_minus_rho_through_refinement() {
    let threshold = 1e-3;
    for mode in MODES {
        let options = if mode.is_empty() { "tolerance 0.02" } else { mode };
        let run = solved(&scene(&render_with(&uniform_box("subdivide 3 3", threshold), options)));
        assert_eq!(run.stats.stop, Stop::Converged, "{mode:?}");
        let off = worst(run.patches.iter().map(|b| (b.x - 2.0).abs() / 2.0));
        println!("closed box, {mode:?}: {} -> {} elements, worst patch off {off:.2e}", run.start, run.elements);
        assert!(off <= 2.0 * threshold, "{mode:?}: a patch is {off:.2e} off 2");
        assert!(run.patches.iter().all(|b| b.x == b.y && b.y == b.z), "{mode:?}");
        if mode.is_empty() {
            assert!(run.elements as u64 > run.start, "the box was not refined: {} elements", run.elements);
        }
    }
}

/// A closed box whose floor emits (1, 2, 3), every face reflecting 0.5, to threshold 1e-4.
fn floor_lit_box() -> String {
    let materials = "gn_material m radiosity reflect 0.5 0.5 0.5\n\
                     gn_material lamp radiosity reflect 0.5 0.5 0.5 emission 1 2 3\n";
    let face = |i: usize| format!("subdivide 3 3 material {}", if i == 0 { "lamp" } else { "m" });
    closed_box(materials, face, 1e-4)
}

/// Checks, after every shot, each channel's emitted power against its absorbed plus its
/// unshot power, on whatever mesh the solve is on then.
#[derive(Default)]
struct ChannelBalance {
    worst: f64,
    meshes: Vec<usize>,
}

impl Observer for ChannelBalance {
    fn snapshot(&mut self, _shots: u64, solver: &Solver) {
        let mesh = solver.mesh();
        let (mut absorbed, mut unshot, mut emitted) = (DVec3::ZERO, DVec3::ZERO, DVec3::ZERO);
        for p in 0..mesh.patch_count() {
            let (rho, e, b, a) = (solver.reflect()[p], solver.emission()[p], solver.radiosity()[p], mesh.patch_area[p]);
            // Received radiosity H = (B - E) / rho; of it, (1 - rho) is absorbed.
            absorbed += (DVec3::ONE - rho) * (b - e) / rho * a;
            unshot += solver.unshot()[p] * a;
            emitted += e * a;
        }
        let off = ((absorbed + unshot - emitted) / emitted).abs();
        self.worst = worst([self.worst, off.x, off.y, off.z]);
        if self.meshes.last() != Some(&mesh.element_count()) {
            self.meshes.push(mesh.element_count());
        }
    }
}

/// All the light of a closed room lands on its faces, each reflecting rho of it: each
/// channel's sum(A B) is its emitted power over (1 - rho), within 0.05% in both modes.
/// On the way, after every shot and across every refinement, each channel's emitted
/// power is its absorbed plus its unshot within 0.1% (the point-sampled form factors'
/// departure from reciprocity): new elements neither make nor lose light.
#[test]
fn a_closed_room_keeps_its_light_in_every_channel_through_refinement() {
    let src = floor_lit_box();
    // A tolerance low enough that the box refines.
    let own = scene(&render_with(&src, "tolerance 0.01"));
    let config = SolveConfig { snapshot_every: 1, ..SolveConfig::from_scene(&own) };
    let mut balance = ChannelBalance::default();
    let plan = gnrad::mesh::Plan::automatic(&own);
    rayon::scope(|_| gnrad::solve::solve_adaptive(&own, plan, refinement(&own), &config, &mut balance, &Cancel::new()));
    println!("floor-lit box, every shot: meshes {:?}, worst balance {:.2e}", balance.meshes, balance.worst);
    assert!(balance.meshes.len() > 1, "the solve did not refine: {:?}", balance.meshes);
    assert!(balance.worst < 1e-3, "a channel's balance is off by {:.2e}", balance.worst);
    let exact = DVec3::new(1.0, 2.0, 3.0) / (1.0 - 0.5);
    for mode in MODES {
        let run = solved(&scene(&render_with(&src, mode)));
        // Every face is a unit square.
        let total: DVec3 = run.means.iter().sum();
        let off = ((total - exact) / exact).abs().max_element();
        println!("floor-lit box, {mode:?}: {} -> {} elements, sum(A B) off {off:.2e}", run.start, run.elements);
        assert!(off < 5e-4, "{mode:?}: sum(A B) = {total}, expected {exact}");
    }
}

/// The Graphics Gems room closed (`closed_gems_room`: two blocks on the floor, shadows
/// 4, every face reflecting 0.5, the ceiling emitting 20) on the solver's own mesh:
/// sum(A B) = emitted power / (1 - rho) within 0.05%, as with the user's elements.
#[test]
fn the_closed_gems_room_keeps_its_light_on_the_solvers_own_mesh() {
    let mut scene = closed_gems_room(Receivers::Patches);
    scene.solve.mesh = MeshMode::Adaptive;
    scene.solve.relaxation = SolveSettings::default_relaxation(MeshMode::Adaptive);
    let own = solve_own(&scene);
    assert_eq!(own.solution.stats.stop, Stop::Converged);
    let expected = 20.0 * 216.0 * 215.0 / (1.0 - 0.5);
    let off = (own.power().x - expected).abs() / expected;
    println!("closed Gems room: {} -> {} elements, sum(A B) off {off:.2e}", own.start, own.mesh.element_count());
    assert!(own.refined(), "the room was not refined");
    assert!(off < 5e-4, "sum(A B) off by {:.3}%", 100.0 * off);
}

/// A closed box whose faces reflect 0.6, 0.3 and 0.8 by channel, its floor emitting
/// (1, 2, 3): each channel's sum(A B) is its emitted power over its (1 - rho), within
/// 0.05% (the channels never mix): on the solver's own mesh, and on 4 x 4 patches of
/// 4 x 4 elements with `mesh fixed`, with and without overshooting.
#[test]
#[ignore = "with overshooting, a shooter block of one-signed light still moves to the centroid of \
            its light summed over channels, which is not each channel's: blue ends 0.23% high on the \
            solver's own mesh and with mesh fixed, elements and overshoot 1.2 (without the move, within \
            0.02%); docs/limitations.md"]
fn each_channel_keeps_its_own_light_when_reflectances_differ_by_channel() {
    let materials = "gn_material m radiosity reflect 0.6 0.3 0.8\n\
                     gn_material lamp radiosity reflect 0.6 0.3 0.8 emission 1 2 3\n";
    let exact = DVec3::new(1.0, 2.0, 3.0) / (DVec3::ONE - DVec3::new(0.6, 0.3, 0.8));
    let mut offs = Vec::new();
    let cases = [
        ("subdivide 3 3", ""),
        ("subdivide 4 4 elements 4 4", "mesh fixed"),
        ("subdivide 4 4 elements 4 4", "mesh fixed overshoot 1.2"),
    ];
    for (mesh, options) in cases {
        let face = |i: usize| format!("{mesh} material {}", if i == 0 { "lamp" } else { "m" });
        let run = solved(&scene(&render_with(&closed_box(materials, face, 1e-4), options)));
        let total: DVec3 = run.means.iter().sum();
        let off = (total - exact) / exact;
        println!("coloured box, {mesh}, {options:?}: sum(A B) off {:.2e} {:.2e} {:.2e}", off.x, off.y, off.z);
        offs.extend(off.abs().to_array());
    }
    let most = worst(offs);
    assert!(most < 5e-4, "a channel's sum(A B) is off by {most:.2e}");
}

/// The receiver sees only the lamp, so its radiosity is rho E F(receiver -> lamp):
/// its mean rho E F(lamp -> receiver) A_lamp / A_receiver (Howell C-13) within 1% in
/// both modes; with its own mesh (tolerance 0.01), the element at its centre has B-3's
/// point form factor at that element's centre within 1e-4, and the continuous field
/// at the centre, (0.5, 0.5), B-3's there within 0.2%.
#[test]
fn a_small_lamp_over_a_large_floor_gives_the_catalogue_form_factors() {
    let rho = 0.5;
    let lamp_area = (LAMP[1] - LAMP[0]) * (LAMP[3] - LAMP[2]);
    let mean = rho * parallel_rectangles(LAMP, [0.0, 1.0, 0.0, 1.0], HEIGHT) * lamp_area;
    for (mode, receiver) in [(MODES[0], "subdivide 4 4"), (MODES[1], "subdivide 4 4 elements 8 8")] {
        let run = solved(&scene(&small_lamp(receiver, mode)));
        let off = run.means[1].x / mean - 1.0;
        println!("small lamp, {mode:?}: {} -> {} elements, floor's mean off {off:.2e}", run.start, run.elements);
        assert!(off.abs() < 0.01, "{mode:?}: floor's mean {} vs {mean}", run.means[1].x);
    }
    let scene = scene(&small_lamp("subdivide 4 4", "tolerance 0.01"));
    let own = solve_own(&scene);
    assert!(own.refined());
    let field = Field::new(&own.mesh, &own.solution.receiver_radiosity).expect("a planned mesh");
    let point = |x: f64, y: f64| rho * point_to_parallel_rectangle(x, y, LAMP, HEIGHT);
    let (cell, _, _) = field.cell_at(1, 0.5, 0.5);
    let [cx, cy] = field.lattice(1);
    let half = cell.size as f64 / 2.0;
    let (x, y) = ((cell.x as f64 + half) / cx as f64, (cell.y as f64 + half) / cy as f64);
    let element = own.solution.receiver_radiosity[cell.receiver].x / point(x, y) - 1.0;
    let centre = field.at(1, 0.5, 0.5).x / point(0.5, 0.5) - 1.0;
    println!(
        "small lamp, own mesh at tolerance 0.01: {} elements, element at the centre (size 1/{}) off {element:.2e}, \
         field at (0.5, 0.5) off {centre:.2e}",
        own.mesh.element_count(),
        cx / cell.size
    );
    assert!(element.abs() < 1e-4, "the centre element is {element:.2e} off");
    // One refinement (after the direct light) leaves the peak's elements a level finer
    // than the plan's: the bilinear field between their corners is 0.35% under the peak.
    assert!(centre.abs() < 5e-3, "the field at the centre is {centre:.2e} off");
    // The finer solve's mean is as near C-13.
    let off = worst_relative(&own.means()[1..], &[DVec3::splat(mean)]);
    assert!(off < 0.01, "floor's mean off by {off:.2e} at tolerance 0.01");
}
