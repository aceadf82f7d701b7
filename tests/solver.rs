//! The solver against closed forms from the literature and conservation laws, never
//! against its own earlier output.

use std::f64::consts::PI;

use glam::DVec3;
use gnrad::mesh::Mesh;
use gnrad::scene::{Limits, Scene};
use gnrad::solve::{formfactor::point_to_polygon, Cancel, Observer, Progress, Solution, SolveConfig, Solver, Stop};

fn scene(src: &str) -> Scene {
    Scene::from_script(src, &Limits::default()).unwrap_or_else(|e| panic!("{e:?}"))
}

/// Howell's catalogue B-3: a differential element on the normal through one corner of a
/// parallel a x b rectangle at distance c.
fn corner_parallel(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let (sx, sy) = ((1.0 + x * x).sqrt(), (1.0 + y * y).sqrt());
    (x / sx * (y / sx).atan() + y / sy * (x / sy).atan()) / (2.0 * PI)
}

/// An emitter (E = 1, rho = 0) and a receiver surface; `extra` adds lines (blockers).
fn pair_script(emitter: &str, receiver: &str, subdivide: u32, shadows: u32, extra: &str) -> String {
    format!(
        "gn_material lamp radiosity reflect 0 0 0 emission 1 1 1\n\
         gn_material grey radiosity reflect 0.5 0.5 0.5\n\
         gn_material black radiosity reflect 0 0 0\n\
         gn_model emitter recsurface {emitter} material lamp\n\
         gn_model receiver recsurface {receiver} subdivide {subdivide} {subdivide} material grey\n\
         {extra}\n\
         gn_camera c eye 0 0 -5 lookat 0 0 0 shadows {shadows}\n\
         gn_render c\n"
    )
}

/// Form factor from each receiver patch's centre to the emitter, read back from one shot:
/// B_j = rho_j x E x F_j, with rho = 0.5 and E = 1.
fn receiver_form_factors(src: &str) -> (Vec<f64>, Vec<f64>) {
    let scene = scene(src);
    let mesh = Mesh::new(&scene);
    let mut solver = Solver::new(&scene, &mesh);
    let emitter = &mesh.surfaces[0];
    assert_eq!(emitter.patch_count(), 1);
    solver.shoot(emitter.first_patch as usize);
    let r = &mesh.surfaces[1];
    let range = r.first_patch as usize..r.first_patch as usize + r.patch_count();
    let f = range.clone().map(|p| solver.radiosity()[p].x / 0.5).collect();
    let a = range.map(|p| mesh.patch_area[p]).collect();
    (f, a)
}

fn area_mean(f: &[f64], a: &[f64]) -> f64 {
    f.iter().zip(a).map(|(f, a)| f * a).sum::<f64>() / a.iter().sum::<f64>()
}

#[test]
fn point_to_rectangle_form_factor_matches_the_closed_form() {
    // A tiny receiver centred at the origin, under one corner of a 2 x 3 rectangle at height c.
    for (a, b, c) in [(2.0, 3.0, 1.0), (0.5, 0.5, 1.0), (4.0, 1.0, 0.25), (1.0, 1.0, 10.0)] {
        let emitter = format!("{{{{0 0 {c}}} {{0 {b} {c}}} {{{a} 0 {c}}}}}");
        let receiver = "{{-0.001 -0.001 0} {0.001 -0.001 0} {-0.001 0.001 0}}";
        let (f, _) = receiver_form_factors(&pair_script(&emitter, receiver, 1, 0, ""));
        let exact = corner_parallel(a, b, c);
        assert!((f[0] - exact).abs() <= 1e-6 * exact, "a={a} b={b} c={c}: {} vs {exact}", f[0]);
    }
}

#[test]
fn opposed_unit_squares_tend_to_the_catalogue_value() {
    // Howell C-11: two directly opposed unit squares at distance 1: F = 0.19982.
    let src = pair_script("{{0 0 1} {0 1 1} {1 0 1}}", "{{0 0 0} {1 0 0} {0 1 0}}", 32, 0, "");
    let (f, a) = receiver_form_factors(&src);
    let mean = area_mean(&f, &a);
    assert!((mean - 0.19982).abs() <= 0.005 * 0.19982, "{mean}");
}

#[test]
fn perpendicular_unit_squares_sharing_an_edge_tend_to_the_catalogue_value() {
    // Howell C-14: perpendicular unit squares with a common edge: F = 0.20004.
    // Emitter in the plane x = 0 facing +x; receiver on z = 0 facing +z, sharing the y axis.
    let src = pair_script("{{0 0 0} {0 1 0} {0 0 1}}", "{{0 0 0} {1 0 0} {0 1 0}}", 32, 0, "");
    let (f, a) = receiver_form_factors(&src);
    let mean = area_mean(&f, &a);
    assert!((mean - 0.20004).abs() <= 0.01 * 0.20004, "{mean}");
}

/// Howell's catalogue C-14: from a w x l rectangle to a perpendicular h x l one sharing
/// its edge of length l.
fn perpendicular_common_edge(w: f64, h: f64, l: f64) -> f64 {
    let (w, h) = (w / l, h / l);
    let (w2, h2) = (w * w, h * h);
    let d = (w2 + h2).sqrt();
    let log = ((1.0 + w2) * (1.0 + h2) / (1.0 + w2 + h2)).ln()
        + w2 * (w2 * (1.0 + w2 + h2) / ((1.0 + w2) * (w2 + h2))).ln()
        + h2 * (h2 * (1.0 + h2 + w2) / ((1.0 + h2) * (h2 + w2))).ln();
    (w * (1.0 / w).atan() + h * (1.0 / h).atan() - d * (1.0 / d).atan() + log / 4.0) / (PI * w)
}

#[test]
fn a_cell_the_shooters_plane_crosses_gets_the_light_in_front_of_it() {
    // A unit square wall standing on a unit square floor at x = x0, facing +x, across a
    // middle column of 5 (0.4 to 0.6): only the floor in front of it sees it (Howell
    // C-14 over that part). At its centre the crossed column was wholly lit or wholly
    // dark (-7% to -25% of the floor's light).
    assert!((perpendicular_common_edge(1.0, 1.0, 1.0) - 0.20004).abs() < 1e-5);
    for x0 in [0.52, 0.55, 0.58] {
        let exact = perpendicular_common_edge(1.0 - x0, 1.0, 1.0) * (1.0 - x0);
        let wall = format!("{{{{{x0} 0 0}} {{{x0} 1 0}} {{{x0} 0 1}}}}");
        let floor = "{{0 0 0} {1 0 0} {0 1 0}}";
        let (f, a) = receiver_form_factors(&pair_script(&wall, floor, 5, 0, ""));
        let patches = area_mean(&f, &a);
        let (f, a, _) = receiver_form_factors_elements(&pair_script_elements(&wall, floor, 1, 5, "centres", 0, ""));
        let elements = area_mean(&f, &a);
        for (what, mean) in [("patches", patches), ("elements", elements)] {
            assert!((mean - exact).abs() <= 0.01 * exact, "x0 = {x0}, {what}: {mean} vs {exact}");
        }
    }
}

/// A closed unit cube, every face inward-facing, subdivided n x n.
fn closed_box(material: &str, n: u32, threshold: f64) -> String {
    let faces = [
        "{{0 0 0} {0 0 1} {1 0 0}}", // floor, +y
        "{{0 1 0} {1 1 0} {0 1 1}}", // ceiling, -y
        "{{0 0 0} {0 1 0} {0 0 1}}", // x = 0, +x
        "{{1 0 0} {1 0 1} {1 1 0}}", // x = 1, -x
        "{{0 0 0} {1 0 0} {0 1 0}}", // z = 0, +z
        "{{0 0 1} {0 1 1} {1 0 1}}", // z = 1, -z
    ];
    let mut s = format!("gn_material m radiosity {material}\n");
    for (i, f) in faces.iter().enumerate() {
        s += &format!("gn_model f{i} recsurface {f} subdivide {n} {n} material m\n");
    }
    s + &format!("gn_camera c eye 0.5 0.5 0.5 view 0 0 1\ngn_render c threshold {threshold}\n")
}

#[test]
fn closed_box_with_uniform_emission_converges_to_e_over_one_minus_rho() {
    // Every point of a closed box sees the whole box: the form factors from it sum to 1,
    // so B = E + rho B, B = 1 / (1 - 0.5) = 2 everywhere.
    let threshold = 1e-3;
    let scene = scene(&closed_box("reflect 0.5 0.5 0.5 emission 1 1 1", 6, threshold));
    let mesh = Mesh::new(&scene);
    let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
    assert_eq!(solution.stats.stop, Stop::Converged);
    assert!(solution.stats.unshot_fraction <= threshold);
    for b in &solution.radiosity {
        // What is still unshot is at most `threshold` of the emitted power, and it would
        // have raised B by at most that fraction of the final B.
        assert!((b.x - 2.0).abs() <= 2.0 * 2.0 * threshold, "{b}");
        assert_eq!(b.x, b.y);
    }
}

/// Checks emitted = absorbed + unshot after every shot.
struct EnergyBalance {
    worst: f64,
    checked: u64,
}

impl Observer for EnergyBalance {
    fn snapshot(&mut self, _shots: u64, solver: &Solver) {
        let mesh = solver.mesh();
        let mut absorbed = 0.0;
        let mut unshot = 0.0;
        for p in 0..mesh.patch_count() {
            let (rho, e, b, db) =
                (solver.reflect()[p], solver.emission()[p], solver.radiosity()[p], solver.unshot()[p]);
            // Received radiosity H = (B - E) / rho; of it, (1 - rho) is absorbed.
            let received = (b - e) / rho;
            absorbed += ((DVec3::ONE - rho) * received).element_sum() * mesh.patch_area[p];
            unshot += db.element_sum() * mesh.patch_area[p];
        }
        let emitted = solver.emitted_power();
        self.worst = self.worst.max(((absorbed + unshot) - emitted).abs() / emitted);
        self.checked += 1;
    }
}

#[test]
fn energy_balances_at_every_shot_in_a_closed_room() {
    // Only the floor emits; walls of differing reflectance.
    let mut src = closed_box("reflect 0.6 0.3 0.8", 8, 1e-3);
    src = src.replace(
        "gn_model f0 recsurface {{0 0 0} {0 0 1} {1 0 0}} subdivide 8 8 material m",
        "gn_material lamp radiosity reflect 0.2 0.2 0.2 emission 1 2 3\n\
         gn_model f0 recsurface {{0 0 0} {0 0 1} {1 0 0}} subdivide 8 8 material lamp",
    );
    let scene = scene(&src);
    let mesh = Mesh::new(&scene);
    let config = SolveConfig { snapshot_every: 1, ..SolveConfig::from_scene(&scene) };
    let mut check = EnergyBalance { worst: 0.0, checked: 0 };
    let solution = Solver::new(&scene, &mesh).run(&config, &mut check, &Cancel::new());
    assert_eq!(check.checked, solution.stats.shots);
    // The residual is the point-sampled form factors' departure from reciprocity.
    assert!(check.worst < 0.01, "energy balance off by {:.4}", check.worst);
}

#[test]
fn an_opaque_plate_between_two_plates_casts_a_full_shadow() {
    let emitter = "{{0 0 2} {0 1 2} {1 0 2}}";
    let receiver = "{{0 0 0} {1 0 0} {0 1 0}}";
    let plate = "gn_model plate recsurface {{-1 -1 1} {2 -1 1} {-1 2 1}} material black";
    for k in 1..=4 {
        let (f, _) = receiver_form_factors(&pair_script(emitter, receiver, 8, k, plate));
        assert!(f.iter().all(|f| *f == 0.0), "shadows {k}: {f:?}");
    }
    // Without visibility the plate is ignored: the receiver gets the unblocked value.
    let (blocked, _) = receiver_form_factors(&pair_script(emitter, receiver, 8, 0, plate));
    let (open, _) = receiver_form_factors(&pair_script(emitter, receiver, 8, 0, ""));
    assert_eq!(blocked, open);
    assert!(open.iter().all(|f| *f > 0.0));
}

#[test]
fn a_half_covering_plate_blocks_about_half() {
    // Halfway between two equal squares, a plate over x < 0.5: by symmetry, half of the
    // exchanged power crosses the midplane at x < 0.5.
    let emitter = "{{0 0 2} {0 1 2} {1 0 2}}";
    let receiver = "{{0 0 0} {1 0 0} {0 1 0}}";
    let plate = "gn_model plate recsurface {{-1 -1 1} {0.5 -1 1} {-1 2 1}} material black";
    for k in 1..=4 {
        let (half, a) = receiver_form_factors(&pair_script(emitter, receiver, 16, k, plate));
        let (open, _) = receiver_form_factors(&pair_script(emitter, receiver, 16, k, ""));
        let ratio = area_mean(&half, &a) / area_mean(&open, &a);
        assert!((ratio - 0.5).abs() < 0.05, "shadows {k}: ratio {ratio}");
    }
}

#[test]
fn rays_touching_shared_edges_are_not_blocked() {
    // A floor and a wall meeting at an edge, lit by a lamp: receiver corners on the seam
    // must not be shadowed by the wall they touch. So with 4 rays the floor patches by
    // the wall receive exactly what they receive with no visibility test.
    let src = |k| {
        format!(
            "gn_material lamp radiosity reflect 0 0 0 emission 1 1 1\n\
             gn_material grey radiosity reflect 0.5 0.5 0.5\n\
             gn_model emitter recsurface {{{{0.2 1 0.2}} {{0.8 1 0.2}} {{0.2 1 0.8}}}} material lamp\n\
             gn_model floor recsurface {{{{0 0 0}} {{0 0 1}} {{1 0 0}}}} subdivide 4 4 material grey\n\
             gn_model wall recsurface {{{{0 0 0}} {{0 1 0}} {{0 0 1}}}} subdivide 4 4 material grey\n\
             gn_camera c eye 0 0 -5 lookat 0 0 0 shadows {k}\ngn_render c\n"
        )
    };
    let shoot = |k| {
        let scene = scene(&src(k));
        let mesh = Mesh::new(&scene);
        let mut solver = Solver::new(&scene, &mesh);
        solver.shoot(0);
        solver.radiosity().to_vec()
    };
    assert_eq!(shoot(4), shoot(0));
}

#[test]
fn rays_from_a_faces_edge_pass_the_rim_of_a_face_that_stands_a_hair_in_front_of_it() {
    // A face lit from above and in front, with a black face across its top edge (a box's
    // top) that overhangs it by 2e-4 of its size, as the Graphics Gems room's rounded
    // coordinates make the short block's top overhang a side by 0.2 mm. Rays from the
    // seam itself (plain patches' corners, vertex receivers) passed under that rim: the
    // top row lost most of its light, the face's mean 13.8% (plain) and 14.8% (vertices).
    // Each kind of receiver must now be within 0.5% of the exact mean form factor (an
    // unoccluded view: every point sees all of the lamp; measured -0.06%, +0.12%, -0.06%).
    let lamp =
        [DVec3::new(-1.0, 2.0, 0.2), DVec3::new(2.0, 2.0, 0.2), DVec3::new(2.0, 2.0, 2.0), DVec3::new(-1.0, 2.0, 2.0)];
    let n = 200;
    let exact = (0..n * n)
        .map(|k| {
            let (x, y) = ((f64::from(k % n) + 0.5) / f64::from(n), (f64::from(k / n) + 0.5) / f64::from(n));
            point_to_polygon(DVec3::new(x, y, 0.0), DVec3::Z, &lamp, DVec3::NEG_Y)
        })
        .sum::<f64>()
        / f64::from(n * n);
    for receivers in ["subdivide 5 5", "subdivide 1 1 elements 5 5 receivers vertices", "subdivide 1 1 elements 5 5"] {
        let scene = scene(&format!(
            "gn_material lamp radiosity reflect 0 0 0 emission 1 1 1\n\
             gn_material grey radiosity reflect 0.5 0.5 0.5\n\
             gn_material black radiosity reflect 0 0 0\n\
             gn_model lamp recsurface {{{{-1 2 0.2}} {{2 2 0.2}} {{-1 2 2}}}} material lamp\n\
             gn_model face recsurface {{{{0 0 0}} {{1 0 0}} {{0 1 0}}}} {receivers} material grey\n\
             gn_model top recsurface {{{{0 1 -1}} {{0 1 0.0002}} {{1 1 -1}}}} material black\n\
             gn_camera c eye 0.5 0.5 5 lookat 0.5 0.5 0 shadows 4\n\
             gn_render c\n"
        ));
        let mesh = Mesh::new(&scene);
        let mut solver = Solver::new(&scene, &mesh);
        solver.shoot(0);
        let f = mesh.surface_mean(1, solver.radiosity()).x / 0.5;
        assert!(((f - exact) / exact).abs() < 0.005, "{receivers}: mean form factor {f}, exact {exact}");
    }
}

#[test]
fn reciprocity_holds_for_random_patch_pairs() {
    // A_i F_ij = A_j F_ji, with F_ij integrated over patch i by the midpoint rule.
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut rnd = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut rnd_vec = |scale: f64| DVec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5) * scale;
    let mut tested = 0;
    while tested < 20 {
        let (o1, o2) = (rnd_vec(0.5) - DVec3::Z, rnd_vec(0.5) + DVec3::Z);
        let patch_a = [o1, o1 + rnd_vec(1.0), o1 + rnd_vec(1.0)];
        let patch_b = [o2, o2 + rnd_vec(1.0), o2 + rnd_vec(1.0)];
        let (Some(a), Some(b)) = (
            gnrad::geom::Parallelogram::new(patch_a[0], patch_a[1], patch_a[2]),
            gnrad::geom::Parallelogram::new(patch_b[0], patch_b[1], patch_b[2]),
        ) else {
            continue;
        };
        let integrate = |from: &gnrad::geom::Parallelogram, to: &gnrad::geom::Parallelogram| {
            let n = 48;
            let corners = to.corners();
            let mut sum = 0.0;
            for j in 0..n {
                for i in 0..n {
                    let x = from.point((i as f64 + 0.5) / n as f64, (j as f64 + 0.5) / n as f64);
                    sum += point_to_polygon(x, from.normal, &corners, to.normal);
                }
            }
            sum / (n * n) as f64
        };
        let (fab, fba) = (integrate(&a, &b), integrate(&b, &a));
        if fab < 1e-3 {
            continue; // not facing each other enough to test
        }
        let (lhs, rhs) = (a.area() * fab, b.area() * fba);
        assert!((lhs - rhs).abs() <= 2e-3 * lhs.max(rhs), "A_i F_ij = {lhs}, A_j F_ji = {rhs}");
        tested += 1;
    }
}

fn cornell_small() -> Scene {
    let src = std::fs::read_to_string("scenes/cornell.gn").unwrap().replace("set walls 16", "set walls 6");
    let mut s = scene(&src);
    s.solve.max_shots = Some(150);
    s
}

/// Solves `scene` on a pool of one thread and on one of two, checks that the two agree
/// to the bit (shots, patches' radiosity, receivers' radiosity), and returns the first.
fn solve_on_one_and_two_threads(scene: &Scene, mesh: &Mesh) -> Solution {
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().unwrap();
        pool.install(|| Solver::new(scene, mesh).run(&SolveConfig::from_scene(scene), &mut (), &Cancel::new()))
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(one.stats.shots, two.stats.shots);
    let bits = |v: &[DVec3]| v.iter().flat_map(|b| b.to_array().map(f64::to_bits)).collect::<Vec<_>>();
    assert_eq!(bits(&one.radiosity), bits(&two.radiosity));
    assert_eq!(bits(&one.receiver_radiosity), bits(&two.receiver_radiosity));
    one
}

#[test]
fn results_are_bit_identical_with_one_or_two_threads() {
    let scene = cornell_small();
    solve_on_one_and_two_threads(&scene, &Mesh::new(&scene));
}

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

#[test]
fn cancellation_stops_within_one_shot_and_progress_and_snapshots_are_reported() {
    let scene = cornell_small();
    let mesh = Mesh::new(&scene);
    let cancel = Cancel::new();
    let mut obs = CancelAfter { cancel: cancel.clone(), at: 25, progress: Vec::new(), snapshots: Vec::new() };
    let config = SolveConfig { snapshot_every: 10, ..SolveConfig::from_scene(&scene) };
    let solution = Solver::new(&scene, &mesh).run(&config, &mut obs, &cancel);
    assert_eq!(solution.stats.stop, Stop::Cancelled);
    assert_eq!(solution.stats.shots, 25);
    assert_eq!(obs.snapshots, [10, 20]);
    assert_eq!(obs.progress.iter().map(|p| p.shots).collect::<Vec<_>>(), (1..=25).collect::<Vec<_>>());
    // The unshot fraction falls (progressive refinement shoots the most first).
    assert!(obs.progress.last().unwrap().unshot_fraction < obs.progress[0].unshot_fraction);
}

#[test]
fn the_ambient_estimate_never_changes_the_solution() {
    let scene = cornell_small();
    let mesh = Mesh::new(&scene);
    let mut solver = Solver::new(&scene, &mesh);
    for _ in 0..20 {
        solver.shoot_next();
    }
    let before = solver.radiosity().to_vec();
    let shown = solver.radiosity_with_ambient();
    assert_eq!(solver.radiosity(), &before[..]);
    assert!(shown.iter().zip(&before).all(|(s, b)| s.cmpge(*b).all()));
    assert!(solver.ambient().min_element() > 0.0);
}

#[test]
fn max_shots_stops_the_solve() {
    let scene = cornell_small();
    let mesh = Mesh::new(&scene);
    let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
    assert_eq!((solution.stats.stop, solution.stats.shots), (Stop::MaxShots, 150));
}

// ---------------------------------------------------------------------------------------
// The same closed forms and laws with substructuring: surfaces with `elements M N`
// receive at their element centres (the default) or vertices (`receivers vertices`), and
// a patch's radiosity is the mean of its elements'.
// ---------------------------------------------------------------------------------------

const RECEIVERS: [&str; 2] = ["centres", "vertices"];

/// `pair_script` with the receiver split into `m` x `m` elements per patch.
fn pair_script_elements(
    emitter: &str,
    receiver: &str,
    subdivide: u32,
    m: u32,
    receivers: &str,
    shadows: u32,
    extra: &str,
) -> String {
    pair_script(emitter, receiver, subdivide, shadows, extra).replace(
        &format!("subdivide {subdivide} {subdivide} material grey"),
        &format!("subdivide {subdivide} {subdivide} elements {m} {m} receivers {receivers} material grey"),
    )
}

/// After one shot from the emitter: the receiver surface's per-patch form factors and
/// areas, and its per-receiver form factors.
fn receiver_form_factors_elements(src: &str) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let scene = scene(src);
    let mesh = Mesh::new(&scene);
    assert!(mesh.surfaces[1].has_elements, "the receiver has elements");
    let mut solver = Solver::new(&scene, &mesh);
    solver.shoot(mesh.surfaces[0].first_patch as usize);
    let r = &mesh.surfaces[1];
    let patches = r.first_patch as usize..r.first_patch as usize + r.patch_count();
    let f = patches.clone().map(|p| solver.radiosity()[p].x / 0.5).collect();
    let a = patches.map(|p| mesh.patch_area[p]).collect();
    let receivers = solver.receiver_radiosity();
    let points = (r.first_receiver as usize..r.first_receiver as usize + r.receiver_count())
        .map(|k| receivers[k].x / 0.5)
        .collect();
    (f, a, points)
}

#[test]
fn with_elements_a_receiver_gets_the_closed_form_point_form_factor() {
    // The tiny receiver of the test above: one element, whose centre is the origin, or
    // 2 x 2 elements, whose middle vertex is.
    for (a, b, c) in [(2.0, 3.0, 1.0), (0.5, 0.5, 1.0), (4.0, 1.0, 0.25), (1.0, 1.0, 10.0)] {
        let emitter = format!("{{{{0 0 {c}}} {{0 {b} {c}}} {{{a} 0 {c}}}}}");
        let receiver = "{{-0.001 -0.001 0} {0.001 -0.001 0} {-0.001 0.001 0}}";
        let exact = corner_parallel(a, b, c);
        for (m, receivers, at) in [(1, "centres", 0), (2, "vertices", 4)] {
            let src = pair_script_elements(&emitter, receiver, 1, m, receivers, 0, "");
            let (_, _, v) = receiver_form_factors_elements(&src);
            assert!((v[at] - exact).abs() <= 1e-6 * exact, "{receivers} a={a} b={b} c={c}: {} vs {exact}", v[at]);
        }
    }
}

#[test]
fn with_elements_opposed_unit_squares_tend_to_the_catalogue_value() {
    // Howell C-11 again, the receiver as 4 x 4 patches of 8 x 8 elements.
    for receivers in RECEIVERS {
        let src =
            pair_script_elements("{{0 0 1} {0 1 1} {1 0 1}}", "{{0 0 0} {1 0 0} {0 1 0}}", 4, 8, receivers, 0, "");
        let (f, a, _) = receiver_form_factors_elements(&src);
        let mean = area_mean(&f, &a);
        assert!((mean - 0.19982).abs() <= 0.005 * 0.19982, "{receivers}: {mean}");
    }
}

#[test]
fn with_elements_perpendicular_unit_squares_tend_to_the_catalogue_value() {
    // Howell C-14 again: vertices on the shared edge take the limit from inside the
    // receiver, not the zero of the emitter's plane.
    for receivers in RECEIVERS {
        let src =
            pair_script_elements("{{0 0 0} {0 1 0} {0 0 1}}", "{{0 0 0} {1 0 0} {0 1 0}}", 4, 8, receivers, 0, "");
        let (f, a, _) = receiver_form_factors_elements(&src);
        let mean = area_mean(&f, &a);
        assert!((mean - 0.20004).abs() <= 0.01 * 0.20004, "{receivers}: {mean}");
    }
}

#[test]
fn with_elements_a_patch_is_the_mean_of_its_elements() {
    for receivers in RECEIVERS {
        let src = pair_script_elements(
            "{{0.2 0.3 1} {0.2 0.9 1} {0.7 0.3 1}}",
            "{{0 0 0} {1 0 0} {0 1 0}}",
            3,
            4,
            receivers,
            4,
            "",
        );
        let scene = scene(&src);
        let mesh = Mesh::new(&scene);
        let mut solver = Solver::new(&scene, &mesh);
        solver.shoot(0);
        let r = &mesh.surfaces[1];
        let values = solver.receiver_radiosity();
        let (cols, _) = r.receiver_grid();
        let k = |i: u32, j: u32| values[r.first_receiver as usize + (j * cols + i) as usize].x;
        for pj in 0..r.v {
            for pi in 0..r.u {
                let mut sum = 0.0;
                for j in pj * 4..pj * 4 + 4 {
                    for i in pi * 4..pi * 4 + 4 {
                        sum += if r.vertex_receivers {
                            0.25 * (k(i, j) + k(i + 1, j) + k(i, j + 1) + k(i + 1, j + 1))
                        } else {
                            k(i, j)
                        };
                    }
                }
                let patch = solver.radiosity()[r.patch(pi, pj)].x;
                assert!((patch - sum / 16.0).abs() <= 1e-12 * patch.max(1e-12), "{receivers} patch ({pi}, {pj})");
            }
        }
    }
}

#[test]
fn with_elements_closed_box_with_uniform_emission_converges_to_e_over_one_minus_rho() {
    let threshold = 1e-3;
    for (receivers, overshoot) in [("centres", 1.0), ("vertices", 1.0), ("centres", 1.2), ("vertices", 1.2)] {
        let src = closed_box("reflect 0.5 0.5 0.5 emission 1 1 1", 3, threshold)
            .replace("subdivide 3 3", &format!("subdivide 3 3 elements 3 2 receivers {receivers}"));
        let mut scene = scene(&src);
        scene.solve.relaxation = overshoot;
        let mesh = Mesh::new(&scene);
        let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
        assert_eq!(solution.stats.stop, Stop::Converged);
        for b in solution.radiosity.iter().chain(&solution.receiver_radiosity) {
            assert!((b.x - 2.0).abs() <= 2.0 * 2.0 * threshold, "{receivers}, overshoot {overshoot}: {b}");
            assert_eq!(b.x, b.y);
        }
    }
}

#[test]
fn with_elements_energy_balances_at_every_shot_in_a_closed_room() {
    let mut src = closed_box("reflect 0.6 0.3 0.8", 4, 1e-3).replace("subdivide 4 4", "subdivide 4 4 elements 2 3");
    src = src.replace(
        "gn_model f0 recsurface {{0 0 0} {0 0 1} {1 0 0}} subdivide 4 4 elements 2 3 material m",
        "gn_material lamp radiosity reflect 0.2 0.2 0.2 emission 1 2 3\n\
         gn_model f0 recsurface {{0 0 0} {0 0 1} {1 0 0}} subdivide 4 4 elements 2 3 receivers vertices material lamp",
    );
    for overshoot in [1.0, 1.2] {
        let mut scene = scene(&src);
        scene.solve.relaxation = overshoot;
        let mesh = Mesh::new(&scene);
        let config = SolveConfig { snapshot_every: 1, ..SolveConfig::from_scene(&scene) };
        let mut check = EnergyBalance { worst: 0.0, checked: 0 };
        let solution = Solver::new(&scene, &mesh).run(&config, &mut check, &Cancel::new());
        assert_eq!(check.checked, solution.stats.shots);
        assert!(check.worst < 0.01, "overshoot {overshoot}: energy balance off by {:.4}", check.worst);
    }
}

#[test]
fn with_elements_an_opaque_plate_between_two_plates_casts_a_full_shadow() {
    let emitter = "{{0 0 2} {0 1 2} {1 0 2}}";
    let receiver = "{{0 0 0} {1 0 0} {0 1 0}}";
    let plate = "gn_model plate recsurface {{-1 -1 1} {2 -1 1} {-1 2 1}} material black";
    for receivers in RECEIVERS {
        let script = |k, extra| pair_script_elements(emitter, receiver, 2, 4, receivers, k, extra);
        for k in 1..=4 {
            let (f, _, v) = receiver_form_factors_elements(&script(k, plate));
            assert!(f.iter().chain(&v).all(|f| *f == 0.0), "{receivers} shadows {k}: {f:?}");
        }
        let (blocked, _, vb) = receiver_form_factors_elements(&script(0, plate));
        let (open, _, vo) = receiver_form_factors_elements(&script(0, ""));
        assert_eq!((blocked, vb), (open.clone(), vo));
        assert!(open.iter().all(|f| *f > 0.0));
    }
}

#[test]
fn with_elements_a_half_covering_plate_blocks_about_half() {
    let emitter = "{{0 0 2} {0 1 2} {1 0 2}}";
    let receiver = "{{0 0 0} {1 0 0} {0 1 0}}";
    let plate = "gn_model plate recsurface {{-1 -1 1} {0.5 -1 1} {-1 2 1}} material black";
    for receivers in RECEIVERS {
        for k in 1..=4 {
            let script = |extra| pair_script_elements(emitter, receiver, 4, 4, receivers, k, extra);
            let (half, a, _) = receiver_form_factors_elements(&script(plate));
            let (open, _, _) = receiver_form_factors_elements(&script(""));
            let ratio = area_mean(&half, &a) / area_mean(&open, &a);
            assert!((ratio - 0.5).abs() < 0.05, "{receivers} shadows {k}: ratio {ratio}");
        }
    }
}

#[test]
fn with_elements_rays_touching_shared_edges_are_not_blocked() {
    // The floor and wall of the test above, with elements: receivers on (or next to) the
    // seam are not shadowed by the wall they touch.
    for receivers in RECEIVERS {
        let src = |k| {
            format!(
                "gn_material lamp radiosity reflect 0 0 0 emission 1 1 1\n\
                 gn_material grey radiosity reflect 0.5 0.5 0.5\n\
                 gn_model emitter recsurface {{{{0.2 1 0.2}} {{0.8 1 0.2}} {{0.2 1 0.8}}}} material lamp\n\
                 gn_model floor recsurface {{{{0 0 0}} {{0 0 1}} {{1 0 0}}}} subdivide 2 2 elements 3 3 receivers {receivers} material grey\n\
                 gn_model wall recsurface {{{{0 0 0}} {{0 1 0}} {{0 0 1}}}} subdivide 2 2 elements 3 3 receivers {receivers} material grey\n\
                 gn_camera c eye 0 0 -5 lookat 0 0 0 shadows {k}\ngn_render c\n"
            )
        };
        let shoot = |k| {
            let scene = scene(&src(k));
            let mesh = Mesh::new(&scene);
            let mut solver = Solver::new(&scene, &mesh);
            solver.shoot(0);
            (solver.radiosity().to_vec(), solver.receiver_radiosity())
        };
        assert_eq!(shoot(4), shoot(0), "{receivers}");
    }
}

fn cornell_elements() -> Scene {
    let src = std::fs::read_to_string("scenes/cornell.gn")
        .unwrap()
        .replace("set walls 16", "set walls 3")
        .replace("subdivide $walls $walls", "subdivide $walls $walls elements 3 3");
    let mut s = scene(&src);
    assert!(s.surfaces.iter().any(|s| s.elements.is_some()), "cornell.gn subdivides by $walls");
    s.solve.max_shots = Some(60);
    s
}

#[test]
fn with_elements_results_are_bit_identical_with_one_or_two_threads() {
    for overshoot in [1.0, 1.2] {
        let mut scene = cornell_elements();
        scene.solve.relaxation = overshoot;
        solve_on_one_and_two_threads(&scene, &Mesh::new(&scene));
    }
}

#[test]
fn with_elements_cancellation_snapshots_ambient_and_max_shots_work() {
    let scene = cornell_elements();
    let mesh = Mesh::new(&scene);
    let cancel = Cancel::new();
    let mut obs = CancelAfter { cancel: cancel.clone(), at: 25, progress: Vec::new(), snapshots: Vec::new() };
    let config = SolveConfig { snapshot_every: 10, ..SolveConfig::from_scene(&scene) };
    let solution = Solver::new(&scene, &mesh).run(&config, &mut obs, &cancel);
    assert_eq!((solution.stats.stop, solution.stats.shots), (Stop::Cancelled, 25));
    assert_eq!(obs.snapshots, [10, 20]);
    assert!(obs.progress.last().unwrap().unshot_fraction < obs.progress[0].unshot_fraction);

    let mut solver = Solver::new(&scene, &mesh);
    for _ in 0..20 {
        solver.shoot_next();
    }
    let before = solver.receiver_radiosity();
    let shown = solver.receiver_radiosity_with_ambient();
    assert_eq!(solver.receiver_radiosity(), before);
    assert!(shown.iter().zip(&before).all(|(s, b)| s.cmpge(*b).all()));

    let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
    assert_eq!((solution.stats.stop, solution.stats.shots), (Stop::MaxShots, 60));
}

#[test]
fn overshooting_converges_to_the_classic_solution() {
    // Over-relaxed shots end at the same solution as classic progressive refinement,
    // in fewer shots.
    let src = std::fs::read_to_string("scenes/cornell.gn").unwrap().replace("set walls 16", "set walls 6");
    let mut classic = scene(&src);
    classic.solve.threshold = 1e-5;
    let mesh = Mesh::new(&classic);
    let mut fast = classic.clone();
    fast.solve.relaxation = 1.2;
    let a = Solver::new(&classic, &mesh).run(&SolveConfig::from_scene(&classic), &mut (), &Cancel::new());
    let b = Solver::new(&fast, &mesh).run(&SolveConfig::from_scene(&fast), &mut (), &Cancel::new());
    assert!(b.stats.shots < a.stats.shots, "{} vs {} shots", b.stats.shots, a.stats.shots);
    for (x, y) in a.radiosity.iter().zip(&b.radiosity) {
        assert!((*x - *y).abs().max_element() <= 1e-3 * x.max_element().max(1e-3), "{x} vs {y}");
    }
}

#[test]
fn with_many_elements_per_patch_the_tail_of_the_solve_stays_exact() {
    // 216 patches of 16 elements: below 2% unshot, shots are received at patch centres and
    // spread over the elements (and, with vertex receivers, over the vertices around).
    // A closed box with uniform emission: the patches still converge to B = 2, within
    // 0.05%; the elements get the last 2% of their light as their patch's centre sees
    // it, which in this box of 36 patches a face is at most 0.3% off their own.
    let threshold = 1e-4;
    for receivers in RECEIVERS {
        let src = closed_box("reflect 0.5 0.5 0.5 emission 1 1 1", 6, threshold)
            .replace("subdivide 6 6", &format!("subdivide 6 6 elements 4 4 receivers {receivers}"));
        let scene = scene(&src);
        let mesh = Mesh::new(&scene);
        let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
        assert_eq!(solution.stats.stop, Stop::Converged);
        for b in &solution.radiosity {
            assert!((b.x - 2.0).abs() <= 2.0 * 5e-4, "{receivers}: patch {b}");
        }
        for b in &solution.receiver_radiosity {
            assert!((b.x - 2.0).abs() <= 2.0 * 3e-3, "{receivers}: receiver {b}");
        }
    }
}

#[test]
fn a_shooter_straddling_the_receiving_plane_is_not_shadowed_from_behind_it() {
    // The emitter stands across the receiver's plane (z = 0), its centre behind it. A
    // wall between them, from z = -0.3 to just above the plane, blocks the rays aimed at
    // the emitter's centre but none aimed at its part in front (z > 0), the only part
    // whose light reaches the receiver. So its rays must aim there: with 4 rays the
    // receiver gets exactly what it gets with no visibility test.
    let emitter = "{{1.5 0 -0.6} {1.5 0 0.4} {1.5 1 -0.6}}";
    let receiver = "{{0 0 0} {1 0 0} {0 1 0}}";
    let behind = "gn_model wall recsurface {{1.3 -1 -0.3} {1.3 2 -0.3} {1.3 -1 0.001}} material black";
    for elements in ["", "elements 4 4 receivers centres", "elements 4 4 receivers vertices"] {
        let shoot = |shadows: u32| {
            let src = pair_script(emitter, receiver, 4, shadows, behind)
                .replace("subdivide 4 4 material grey", &format!("subdivide 4 4 {elements} material grey"));
            let scene = scene(&src);
            let mesh = Mesh::new(&scene);
            let mut solver = Solver::new(&scene, &mesh);
            solver.shoot(mesh.surfaces[0].first_patch as usize);
            solver.receiver_radiosity()
        };
        let (open, rays) = (shoot(0), shoot(4));
        assert!(open.iter().any(|b| b.x > 0.0), "{elements:?}: the receiver is lit");
        assert_eq!(rays, open, "{elements:?}");
    }
}

#[test]
fn an_element_partly_under_an_occluder_is_partly_lit() {
    // One patch of 2 x 2 elements under a distant lamp; just above it a plate covers
    // x < 0.3, 60% of the first column of elements and their centres. The rays leave
    // from across each element, so those elements get a share of the open value near
    // their uncovered fraction (0.4), not the 0 of their centre; the second column is
    // lit in full.
    let emitter = "{{-2 -2 3} {-2 3 3} {3 -2 3}}";
    let receiver = "{{0 0 0} {1 0 0} {0 1 0}}";
    let plate = "gn_model plate recsurface {{-1 -1 0.01} {0.3 -1 0.01} {-1 2 0.01}} material black";
    let shoot = |shadows: u32, extra: &str| {
        let src = pair_script(emitter, receiver, 1, shadows, extra)
            .replace("subdivide 1 1 material grey", "subdivide 1 1 elements 2 2 material grey");
        let scene = scene(&src);
        let mesh = Mesh::new(&scene);
        let mut solver = Solver::new(&scene, &mesh);
        solver.shoot(mesh.surfaces[0].first_patch as usize);
        let r = &mesh.surfaces[1];
        solver.receiver_radiosity()[r.first_receiver as usize..][..4].iter().map(|b| b.x).collect::<Vec<_>>()
    };
    let (open, covered) = (shoot(0, ""), shoot(4, plate));
    for k in [0, 2] {
        let share = covered[k] / open[k];
        assert!((0.25..=0.65).contains(&share), "element {k}: {share} of the open value");
    }
    for k in [1, 3] {
        assert_eq!(covered[k], open[k], "element {k}");
    }
}

/// Howell B-3 composed: the form factor from a point at (x, y, 0), facing +z, to the
/// parallel rectangle [x0, x1] x [y0, y1] at height c (signed corner sums).
fn point_to_parallel_rectangle(x: f64, y: f64, [x0, x1, y0, y1]: [f64; 4], c: f64) -> f64 {
    let g = |a: f64, b: f64| a.signum() * b.signum() * corner_parallel(a.abs(), b.abs(), c);
    g(x1 - x, y1 - y) - g(x0 - x, y1 - y) - g(x1 - x, y0 - y) + g(x0 - x, y0 - y)
}

#[test]
fn every_element_of_a_large_receiver_gets_its_closed_form_point_form_factor() {
    // A 4 x 4 plate of 2 x 2 patches of 16 x 16 elements under a unit emitter 3 above
    // one corner: most tiles of receivers are far from the emitter for their size, so
    // their form factors are interpolated from eight exact ones. Every element, with
    // and without shadow rays, must still match the closed form within 0.05%.
    let emitter = "{{0 0 3} {0 1 3} {1 0 3}}";
    let receiver = "{{-2 -2 0} {2 -2 0} {-2 2 0}}";
    for shadows in [0, 4] {
        let src = pair_script_elements(emitter, receiver, 2, 16, "centres", shadows, "");
        let (_, _, values) = receiver_form_factors_elements(&src);
        assert_eq!(values.len(), 32 * 32);
        let mut worst: f64 = 0.0;
        for (k, v) in values.iter().enumerate() {
            let (i, j) = ((k % 32) as f64, (k / 32) as f64);
            let (x, y) = (-2.0 + (i + 0.5) / 8.0, -2.0 + (j + 0.5) / 8.0);
            let exact = point_to_parallel_rectangle(x, y, [0.0, 1.0, 0.0, 1.0], 3.0);
            worst = worst.max((v - exact).abs() / exact);
        }
        assert!(worst <= 5e-4, "shadows {shadows}: worst relative error {worst:.2e}");
    }
}

#[test]
fn every_element_near_a_shooter_with_elements_gets_its_closed_form_point_form_factor() {
    // A 4 x 4 emitter of 16 x 16 elements 1 above a 16 x 16 receiver of 64 x 64 elements:
    // tiles of receivers too near the emitter to see it whole see its blocks, and those
    // far from a whole tile are interpolated (the rest refined row by row). The emitter
    // is uniform, so the blocks' form factors must add up to the closed form for the
    // whole emitter on every element, with and without shadow rays. (This caught a
    // miscompiled interpolation in the AVX-512 band.)
    for shadows in [0, 4] {
        let src = format!(
            "gn_material lamp radiosity reflect 0 0 0 emission 1 1 1\n\
             gn_material grey radiosity reflect 0.5 0.5 0.5\n\
             gn_model emitter recsurface {{{{0 0 1}} {{0 4 1}} {{4 0 1}}}} subdivide 1 1 elements 16 16 material lamp\n\
             gn_model receiver recsurface {{{{-8 -8 0}} {{8 -8 0}} {{-8 8 0}}}} subdivide 1 1 elements 64 64 material grey\n\
             gn_camera c eye 0 0 -5 lookat 0 0 0 shadows {shadows}\n\
             gn_render c\n"
        );
        let (_, _, values) = receiver_form_factors_elements(&src);
        assert_eq!(values.len(), 64 * 64);
        let mut worst: (f64, usize) = (0.0, 0);
        for (k, v) in values.iter().enumerate() {
            let (i, j) = ((k % 64) as f64, (k / 64) as f64);
            let (x, y) = (-8.0 + (i + 0.5) / 4.0, -8.0 + (j + 0.5) / 4.0);
            let exact = point_to_parallel_rectangle(x, y, [0.0, 4.0, 0.0, 4.0], 1.0);
            let error = (v - exact).abs() / exact;
            if error > worst.0 {
                worst = (error, k);
            }
        }
        assert!(worst.0 <= 5e-4, "shadows {shadows}: worst relative error {:.2e} at element {}", worst.0, worst.1);
    }
}

#[test]
fn with_elements_coarse_shots_keep_the_closed_box_at_e_over_one_minus_rho() {
    // 6 x 36 patches of 6 x 2 elements: enough patches and elements for coarse shots
    // (received at patch halves, their light kept pending for the elements until their
    // patch shoots) once the unshot power is small. Overshooting leaves elements of both
    // signs, so pending light changes signs too. The box must still end at E / (1 - rho):
    // on average within the threshold (no light lost or counted twice in the pending
    // bookkeeping), everywhere within 1% (receiving the last 2% at patch halves costs
    // 0.8% near the box's edges).
    let threshold = 1e-3;
    let src = closed_box("reflect 0.5 0.5 0.5 emission 1 1 1", 6, threshold)
        .replace("subdivide 6 6", "subdivide 6 6 elements 6 2");
    let mut scene = scene(&src);
    scene.solve.relaxation = 1.2;
    let mesh = Mesh::new(&scene);
    assert!(mesh.patch_count() >= 200 && mesh.element_count() >= 8 * mesh.patch_count());
    let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
    assert_eq!(solution.stats.stop, Stop::Converged);
    let mut worst: f64 = 0.0;
    for b in solution.radiosity.iter().chain(&solution.receiver_radiosity) {
        worst = worst.max((b.x - 2.0).abs() / 2.0);
    }
    // Equal patches: the mean is the energy balance.
    let mean = solution.radiosity.iter().map(|b| b.x).sum::<f64>() / solution.radiosity.len() as f64;
    assert!((mean - 2.0).abs() <= 2.0 * threshold, "mean {mean}");
    assert!(worst <= 0.01, "worst relative error {worst}");
}

/// The Graphics Gems room of the benchmarks (`benches/scenes/gems-room-2k-e4.gn`: two
/// blocks on the floor, 104 patches with elements) closed by a front wall, every surface
/// of reflectance 0.5, the ceiling emitting instead of the hanging lamp (whose unlit back
/// would absorb what reaches it), solved to threshold 1e-4.
fn closed_gems_room(elements: bool) -> Scene {
    let src = std::fs::read_to_string("benches/scenes/gems-room-2k-e4.gn").expect("run from the crate root");
    let mut closed = String::new();
    for line in src.lines().filter(|l| !l.starts_with("gn_model light")) {
        let mut line = line.to_string();
        if line.starts_with("gn_material") {
            let (head, _) = line.split_once(" reflect").expect("a reflectance");
            line = format!("{head} reflect 0.5 0.5 0.5");
        }
        if line.starts_with("gn_model ceiling") {
            line = line.replace("material grey", "material ceiling");
        }
        if !elements {
            for k in ["4 4", "5 5", "5 4", "4 5"] {
                line = line.replace(&format!(" elements {k}"), "");
            }
        }
        closed += &line.replace("threshold 0.001", "threshold 0.0001");
        closed += "\n";
    }
    closed += "gn_material ceiling radiosity reflect 0.5 0.5 0.5 emission 20 20 20\n\
               gn_model front recsurface {{0 0 215} {0 221 215} {216 0 215}} subdivide 4 4 elements 4 4 material grey\n";
    if !elements {
        closed = closed.replace("subdivide 4 4 elements 4 4 material grey", "subdivide 4 4 material grey");
    }
    scene(&closed)
}

#[test]
fn a_closed_room_with_two_blocks_keeps_its_light_at_e_over_one_minus_rho() {
    // All the light lands on some surface, so sum(A B) = emitted power / (1 - rho): the
    // blocks' shadows (shadows 4) must lose no light. With elements each receiver sees
    // the blocks of the shooter near it: within 0.05% (measured, the unshot rest
    // included: 0.003%); without, receivers next to a large shooter's edge see it from
    // their centres only and miss some of its light (measured 0.5%).
    for (elements, tolerance) in [(true, 5e-4), (false, 0.01)] {
        let scene = closed_gems_room(elements);
        let mesh = Mesh::new(&scene);
        let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
        assert_eq!(solution.stats.stop, Stop::Converged);
        let total: f64 = (0..mesh.patch_count()).map(|p| solution.radiosity[p].x * mesh.patch_area[p]).sum();
        let expected = 20.0 * 216.0 * 215.0 / (1.0 - 0.5);
        let off = (total - expected).abs() / expected;
        assert!(off < tolerance, "elements {elements}: sum(A B) off by {:.4}%", 100.0 * off);
    }
}

/// The scene has coarse shots: at least 100 patches, 8 elements a patch on average.
fn has_coarse_shots(mesh: &Mesh) -> bool {
    mesh.patch_count() >= 100 && mesh.element_count() >= 8 * mesh.patch_count()
}

#[test]
fn coarse_shots_leave_the_floor_under_a_block_dark() {
    // Late shots (the last 2% of the light) are received at patch quarters, each quarter's
    // value standing for its elements. On a floor with blocks on it, a quarter's centre
    // under a block left the free elements of its quarter dark, and one beside a block
    // lit the elements under it: in the benchmark's open room, floor elements beside the
    // tall block moved by up to 12% when another surface's patches changed (and so when
    // coarse shots began), and by 0.1% without coarse shots. On a surface that others lie
    // on, a quarter a cover's edge crosses now takes its light piece by piece of its free
    // part, and its elements share it by their free shares. The elements wholly under
    // a block must stay dark (each sees every shooter through the block): in this closed
    // room they reached 0.42% of the floor's mean radiosity; now 0.
    let scene = closed_gems_room(true);
    let mesh = Mesh::new(&scene);
    let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
    assert!(solution.stats.shots > 0 && has_coarse_shots(&mesh), "a room with coarse shots");
    // The blocks' footprints in (x, z), corners in order (benches/scenes/gems-room-2k-e4.gn).
    let footprints = [
        [(53.104, 64.104), (109.36, 96.604), (76.896, 152.896), (20.604, 120.396)],
        [(134.104, 67.104), (190.396, 99.604), (157.896, 155.896), (101.604, 123.396)],
    ];
    let inside = |(x, z): (f64, f64), q: &[(f64, f64); 4]| {
        (0..4).all(|k| {
            let ((x0, z0), (x1, z1)) = (q[k], q[(k + 1) % 4]);
            (x1 - x0) * (z - z0) - (z1 - z0) * (x - x0) > 0.0
        })
    };
    let floor = &mesh.surfaces[1];
    assert_eq!(scene.surfaces[1].name, "floor");
    let (cols, rows) = floor.element_grid();
    let (mut under, mut count, mut total) = (0.0f64, 0, 0.0);
    for j in 0..rows {
        for i in 0..cols {
            // The floor's s runs along z (216 x 215 cm), t along x.
            let corner =
                |a: u32, b: u32| (216.0 * f64::from(b) / f64::from(rows), 215.0 * f64::from(a) / f64::from(cols));
            let b = solution.receiver_radiosity[floor.receiver(i, j)].x;
            total += b;
            let corners = [corner(i, j), corner(i + 1, j), corner(i + 1, j + 1), corner(i, j + 1)];
            if footprints.iter().any(|q| corners.iter().all(|&c| inside(c, q))) {
                under = under.max(b);
                count += 1;
            }
        }
    }
    let mean = total / f64::from(cols * rows);
    assert!(count >= 10, "{count} elements wholly under the blocks");
    assert!(under <= 1e-3 * mean, "an element under a block has radiosity {under}, the floor's mean {mean}");
}

#[test]
fn an_emitter_partly_under_a_cover_emits_from_its_free_part_only() {
    // A unit lamp panel (4 x 4 elements, facing +z) with a black plate lying face down on
    // it from x = 0 to 0.375, across its second column of elements: a point 0.5 above the
    // free part's corner (0.375, 0) gets Howell B-3 for the 0.625 x 1 free part, and the
    // lamp emits 0.625 of its area. (Each element started with the whole emission, and
    // the half-covered column sent it through its free half: twice its light.)
    let src = "gn_material lamp radiosity reflect 0 0 0 emission 1 1 1\n\
               gn_material grey radiosity reflect 0.5 0.5 0.5\n\
               gn_material black radiosity reflect 0 0 0\n\
               gn_model lamp recsurface {{0 0 0} {1 0 0} {0 1 0}} elements 4 4 material lamp\n\
               gn_model plate recsurface {{0 0 0} {0 1 0} {0.375 0 0}} material black\n\
               gn_model point recsurface {{0.374 -0.001 0.5} {0.374 0.001 0.5} {0.376 -0.001 0.5}} material grey\n\
               gn_camera c eye 0 0 -5 lookat 0 0 0 shadows 0\n\
               gn_render c\n";
    let scene = scene(src);
    let mesh = Mesh::new(&scene);
    let mut solver = Solver::new(&scene, &mesh);
    let emitted = solver.emitted_power();
    assert!((emitted - 3.0 * 0.625).abs() <= 1e-9, "emitted power {emitted}, not 3 x 0.625");
    solver.shoot(mesh.surfaces[0].first_patch as usize);
    let point = mesh.surfaces[2].first_patch as usize;
    let f = solver.radiosity()[point].x / 0.5;
    let exact = corner_parallel(0.625, 1.0, 0.5);
    assert!((f - exact).abs() <= 2e-3 * exact, "{f} vs {exact}");
}

/// A lit room with a box standing on its floor from x = `x0` to `x1` (z 0.4 to 0.6, 0.25
/// high, its bottom face down on the floor), the floor `floor` x `floor` elements.
fn box_on_a_floor(x0: f64, x1: f64, floor: u32) -> Scene {
    scene(&box_on_a_floor_script(x0, x1, floor))
}

fn box_on_a_floor_script(x0: f64, x1: f64, floor: u32) -> String {
    let (z0, z1, h, e) = (0.4, 0.6, 0.25, floor / 2);
    format!(
        "gn_material w radiosity reflect 0.7 0.7 0.7\n\
         gn_material f radiosity reflect 0.8 0.8 0.8\n\
         gn_material b radiosity reflect 0.6 0.6 0.6\n\
         gn_material lamp radiosity reflect 0 0 0 emission 10 10 10\n\
         gn_model floor recsurface {{{{0 0 0}} {{0 0 1}} {{1 0 0}}}} subdivide 2 2 elements {e} {e} material f\n\
         gn_model ceiling recsurface {{{{0 1 0}} {{1 1 0}} {{0 1 1}}}} subdivide 4 4 elements 4 4 material w\n\
         gn_model back recsurface {{{{0 0 0}} {{1 0 0}} {{0 1 0}}}} subdivide 4 4 elements 4 4 material w\n\
         gn_model left recsurface {{{{0 0 0}} {{0 1 0}} {{0 0 1}}}} subdivide 4 4 elements 4 4 material w\n\
         gn_model right recsurface {{{{1 0 0}} {{1 0 1}} {{1 1 0}}}} subdivide 4 4 elements 4 4 material w\n\
         gn_model lamp recsurface {{{{0.4 0.99 0.4}} {{0.6 0.99 0.4}} {{0.4 0.99 0.6}}}} subdivide 2 2 material lamp\n\
         gn_model west recsurface {{{{{x0} 0 {z0}}} {{{x0} 0 {z1}}} {{{x0} {h} {z0}}}}} elements 8 8 material b\n\
         gn_model east recsurface {{{{{x1} 0 {z0}}} {{{x1} {h} {z0}}} {{{x1} 0 {z1}}}}} elements 8 8 material b\n\
         gn_model top recsurface {{{{{x0} {h} {z0}}} {{{x1} {h} {z0}}} {{{x0} {h} {z1}}}}} elements 8 8 material b\n\
         gn_model bottom recsurface {{{{{x0} 0 {z0}}} {{{x1} 0 {z0}}} {{{x0} 0 {z1}}}}} material b\n\
         gn_model south recsurface {{{{{x0} 0 {z0}}} {{{x0} {h} {z0}}} {{{x1} 0 {z0}}}}} elements 8 8 material b\n\
         gn_model north recsurface {{{{{x0} 0 {z1}}} {{{x1} 0 {z1}}} {{{x0} {h} {z1}}}}} elements 8 8 material b\n\
         gn_camera c eye 0.5 0.5 3 lookat 0.5 0.5 0 shadows 4\n\
         gn_render c threshold 0.0001\n"
    )
}

#[test]
fn vertex_receivers_under_a_boxs_edge_converge() {
    // The box's west face stands 1e-4 inside a column of floor elements (16 x 16), so an
    // element there keeps a sliver of 0.16% free, with two vertices outside the box. It
    // shoots from the sliver at its radiosity over that share; with its radiosity the
    // plain mean of its vertices (half of them lit) the sliver shone 300 times too
    // bright, and with the box's faces of vertex receivers too, the floor and the faces
    // fed each other until the light was no longer finite (the 10k Gems room with vertex
    // receivers: unshot light 1e25 times the emitted after 1,400 shots). The solve must
    // converge, and the floor's mean light match the same floor's with centre receivers
    // within 3%.
    let src = box_on_a_floor_script(0.375 + 1e-4, 0.7, 16);
    let vertices = src
        .replace("elements 8 8 material f", "elements 8 8 receivers vertices material f")
        .replace("elements 8 8 material b", "elements 8 8 receivers vertices material b")
        .replace("threshold 0.0001", "threshold 0.0001 maxshots 20000");
    assert_ne!(src, vertices);
    let floor_mean = |src: &str| {
        let scene = scene(src);
        let mesh = Mesh::new(&scene);
        let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
        assert_eq!(solution.stats.stop, Stop::Converged);
        assert!(solution.radiosity.iter().all(|b| b.is_finite()));
        mesh.surface_mean(0, &solution.radiosity).x
    };
    let (v, c) = (floor_mean(&vertices), floor_mean(&src));
    assert!(((v - c) / c).abs() < 0.03, "floor with vertex receivers {v}, with centres {c}");
}

#[test]
fn a_floor_around_a_box_keeps_its_light_wherever_its_elements_edges_fall() {
    // Floor elements across the box's edges took their form factors at their centres,
    // under the box and behind the planes of the faces that light their free parts; and
    // those around a corner of the box sent the light of both arms of their L from one:
    // the floor of 8 x 8 elements was 0.78% darker than one of 64 x 64 (box 0.415 to
    // 0.71). Now within 0.3% (measured -0.12% and -0.07%; since each piece of the free
    // part sees the shooter from its own ray origins, +0.19% and +0.00%).
    for (x0, x1) in [(0.415, 0.71), (0.335, 0.585)] {
        let (coarse, fine) = (box_on_a_floor(x0, x1, 8), box_on_a_floor(x0, x1, 64));
        let (c, f) = (face_mean(&coarse, "floor"), face_mean(&fine, "floor"));
        assert!(f > 0.0 && ((c - f) / f).abs() < 0.003, "box {x0}..{x1}: floor {c} on 8 x 8, {f} on 64 x 64");
    }
}

/// The red radiosity of element (i, j) of a script's first surface (its floor), solved
/// with the script's own settings.
fn floor_element(script: &str, i: u32, j: u32) -> f64 {
    let scene = scene(script);
    let mesh = Mesh::new(&scene);
    let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
    solution.receiver_radiosity[mesh.surfaces[0].receiver(i, j)].x
}

/// Surface `name`'s mean radiosity (red) in `scene` solved.
fn face_mean(scene: &Scene, name: &str) -> f64 {
    let mesh = Mesh::new(scene);
    let solution = Solver::new(scene, &mesh).run(&SolveConfig::from_scene(scene), &mut (), &Cancel::new());
    let s = scene.surfaces.iter().position(|s| s.name == name).expect("the face");
    mesh.surface_mean(s, &solution.radiosity).x
}

/// Two boxes on a floor of `floor` (`subdivide P P elements E E`) with a slot between
/// them: the west box's east face and the east box's west face look at each other
/// across it.
fn two_boxes_on_a_floor(floor: &str) -> Scene {
    boxes_on_a_floor(&[("w", 0.2, 0.45, 0.25), ("e", 0.5, 0.8, 0.4)], (0.35, 0.65), floor)
}

/// Boxes (name, x0, x1, height) over z0..z1 on a floor of `floor` in a lit unit room.
fn boxes_on_a_floor(boxes: &[(&str, f64, f64, f64)], (z0, z1): (f64, f64), floor: &str) -> Scene {
    let mut faces = String::new();
    for &(n, x0, x1, h) in boxes {
        faces += &format!(
            "gn_model {n}_west recsurface {{{{{x0} 0 {z0}}} {{{x0} 0 {z1}}} {{{x0} {h} {z0}}}}} elements 8 8 material b\n\
             gn_model {n}_east recsurface {{{{{x1} 0 {z0}}} {{{x1} {h} {z0}}} {{{x1} 0 {z1}}}}} elements 8 8 material b\n\
             gn_model {n}_top recsurface {{{{{x0} {h} {z0}}} {{{x1} {h} {z0}}} {{{x0} {h} {z1}}}}} elements 8 8 material b\n\
             gn_model {n}_bottom recsurface {{{{{x0} 0 {z0}}} {{{x1} 0 {z0}}} {{{x0} 0 {z1}}}}} material b\n\
             gn_model {n}_south recsurface {{{{{x0} 0 {z0}}} {{{x0} {h} {z0}}} {{{x1} 0 {z0}}}}} elements 8 8 material b\n\
             gn_model {n}_north recsurface {{{{{x0} 0 {z1}}} {{{x1} 0 {z1}}} {{{x0} {h} {z1}}}}} elements 8 8 material b\n"
        );
    }
    scene(&format!(
        "gn_material w radiosity reflect 0.7 0.7 0.7\n\
         gn_material f radiosity reflect 0.8 0.8 0.8\n\
         gn_material b radiosity reflect 0.6 0.6 0.6\n\
         gn_material lamp radiosity reflect 0 0 0 emission 10 10 10\n\
         gn_model floor recsurface {{{{0 0 0}} {{0 0 1}} {{1 0 0}}}} {floor} material f\n\
         gn_model ceiling recsurface {{{{0 1 0}} {{1 1 0}} {{0 1 1}}}} subdivide 4 4 elements 4 4 material w\n\
         gn_model back recsurface {{{{0 0 0}} {{1 0 0}} {{0 1 0}}}} subdivide 4 4 elements 4 4 material w\n\
         gn_model left recsurface {{{{0 0 0}} {{0 1 0}} {{0 0 1}}}} subdivide 4 4 elements 4 4 material w\n\
         gn_model right recsurface {{{{1 0 0}} {{1 0 1}} {{1 1 0}}}} subdivide 4 4 elements 4 4 material w\n\
         gn_model lamp recsurface {{{{0.4 0.99 0.4}} {{0.6 0.99 0.4}} {{0.4 0.99 0.6}}}} subdivide 2 2 material lamp\n\
         {faces}\
         gn_camera c eye 0.5 0.5 3 lookat 0.5 0.5 0 shadows 4\n\
         gn_render c threshold 0.0001\n"
    ))
}

#[test]
fn a_floor_element_in_a_slot_narrower_than_its_rays_spread_still_gets_light() {
    // Boxes at x < 0.35 and x > 0.40 leave a slot a fifth of a floor element wide: all
    // four of the element's ray origins are under a box, whose faces blocked their rays:
    // it was 83% dark. Its rays now leave from its free part: its radiosity over its free
    // share must be that of the slot on a floor of 40 x 40 elements (two rows of them
    // exactly fill it), within 15% (measured +7.8%).
    let slot = |floor: &str| boxes_on_a_floor(&[("w", 0.1, 0.35, 0.3), ("e", 0.4, 0.7, 0.3)], (0.25, 0.75), floor);
    let receivers = |scene: &Scene| {
        let mesh = Mesh::new(scene);
        let solution = Solver::new(scene, &mesh).run(&SolveConfig::from_scene(scene), &mut (), &Cancel::new());
        (mesh, solution.receiver_radiosity)
    };
    // The floor's s runs along z (columns), t along x (rows).
    let (mesh, coarse) = receivers(&slot("subdivide 1 1 elements 4 4"));
    let floor = &mesh.surfaces[0];
    let element = (coarse[floor.receiver(1, 1)].x + coarse[floor.receiver(2, 1)].x) / 2.0 / 0.2;
    let (mesh, fine) = receivers(&slot("subdivide 1 1 elements 40 40"));
    let floor = &mesh.surfaces[0];
    let cells: Vec<f64> = (10..30).flat_map(|i| [14, 15].map(|j| fine[floor.receiver(i, j)].x)).collect();
    let expected = cells.iter().sum::<f64>() / cells.len() as f64;
    assert!(
        expected > 0.0 && ((element - expected) / expected).abs() < 0.15,
        "slot element {element}, fine {expected}"
    );
}

#[test]
fn an_element_a_shadow_edge_crosses_near_the_shooter_is_lit_in_part() {
    // The floor and lamp of the test above, and a black plate 2 cm over the floor whose
    // edge (x = 0.86) crosses an element (x from 0.75 to 1) beside its centre: the element
    // is 44% free. Each finest block of the lamp is seen by rays from the element's four
    // ray origins, spread over it, so the element is lit in part; rays from its centre
    // alone (under the plate) left it dark. Against the exact light: from each point of
    // the element, the part of the lamp the plate's edge leaves in view is a rectangle, so
    // the point-to-polygon form factor to it, averaged over a 200 x 200 grid of the
    // element: within 15% (two of the four origins are free: measured +10.8%).
    let (rho, e, h, edge, gap) = (0.5, 1.0, 0.6, 0.86, 0.02);
    let script = format!(
        "gn_material f radiosity reflect {rho} {rho} {rho}\n\
         gn_material b radiosity reflect 0 0 0\n\
         gn_material lamp radiosity reflect 0 0 0 emission {e} {e} {e}\n\
         gn_model floor recsurface {{{{0 0 0}} {{0 0 2}} {{2 0 0}}}} elements 8 8 material f\n\
         gn_model lamp recsurface {{{{0 {h} 0}} {{2 {h} 0}} {{0 {h} 2}}}} elements 4 4 material lamp\n\
         gn_model plate recsurface {{{{{edge} {gap} -0.5}} {{{edge} {gap} 2.5}} {{2.5 {gap} -0.5}}}} material b\n\
         gn_camera c eye 1 1 4 lookat 1 0 1 shadows 4\n\
         gn_render c threshold 0.0001\n"
    );
    // The floor's s runs along z, t along x: element (3, 3) is x and z from 0.75 to 1.
    let got = floor_element(&script, 3, 3);
    let n = 200;
    let mut sum = 0.0;
    for a in 0..n {
        for b in 0..n {
            let (x, z) = (0.75 + 0.25 * (a as f64 + 0.5) / n as f64, 0.75 + 0.25 * (b as f64 + 0.5) / n as f64);
            // A ray from (x, 0) to the lamp at x' passes the plate's height at x + (x' - x)
            // gap / h: in view where that is short of the edge.
            let reach = (x + (edge - x) * h / gap).clamp(0.0, 2.0);
            if reach > 0.0 {
                let seen = [(0.0, 0.0), (reach, 0.0), (reach, 2.0), (0.0, 2.0)].map(|(lx, lz)| DVec3::new(lx, h, lz));
                sum += point_to_polygon(DVec3::new(x, 0.0, z), DVec3::Y, &seen, -DVec3::Y);
            }
        }
    }
    let expected = rho * e * sum / (n * n) as f64;
    let off = (got - expected) / expected;
    assert!(off.abs() < 0.15, "element {got:.5}, exact {expected:.5}, {:+.1}%", 100.0 * off);
}

#[test]
fn the_converged_light_does_not_depend_on_the_overshoot() {
    // Overshooting changes the path to the fixed point, not the fixed point. A block of
    // elements shot whole sends its light from its light's centroid; one whose unshot
    // light was a debt (negative: it had overshot) was shot back from its centre, so
    // every debt left the centroid's correction in the room once more: in the Graphics
    // Gems room the ceiling's mean, solved to 1e-5, was +0.08% with `overshoot 1.0` and
    // +0.74% with 1.6. Here a table lit near one corner by a small lamp lights a ceiling
    // above it, which lights it back, solved to 1e-7: with overshoot 1.6 and 1.9 the
    // ceiling was 3.2% and 21% dark; now within 1% (measured +0.52% and +0.15%: blocks
    // whose unshot light has both signs still send it from a centroid kept within them).
    let script = |overshoot: f64| {
        format!(
            "gn_material white radiosity reflect 0.8 0.8 0.8\n\
             gn_material lamp radiosity reflect 0 0 0 emission 50 50 50\n\
             gn_model table recsurface {{{{0 0 0}} {{0 0 1}} {{1 0 0}}}} subdivide 1 1 elements 8 8 material white\n\
             gn_model ceiling recsurface {{{{-0.5 1.4 -0.5}} {{1.5 1.4 -0.5}} {{-0.5 1.4 1.5}}}} subdivide 2 2 elements 4 4 material white\n\
             gn_model lamp recsurface {{{{0.05 0.3 0.05}} {{0.15 0.3 0.05}} {{0.05 0.3 0.15}}}} material lamp\n\
             gn_camera c eye 0.5 0.7 4 lookat 0.5 0.7 0 shadows 4\n\
             gn_render c threshold 0.0000001 overshoot {overshoot}\n"
        )
    };
    let without = scene(&script(1.0));
    let plain = ["ceiling", "table"].map(|name| face_mean(&without, name));
    for overshoot in [1.6, 1.9] {
        let s = scene(&script(overshoot));
        for (name, p) in ["ceiling", "table"].into_iter().zip(plain) {
            let got = face_mean(&s, name);
            let off = (got - p) / p;
            assert!(
                off.abs() < 0.01,
                "{name}, overshoot {overshoot}: {got:.6} against {p:.6} without, {:+.2}%",
                100.0 * off
            );
        }
    }
}

#[test]
fn a_receiver_near_a_shooter_sees_each_of_its_elements_by_its_own_ray() {
    // A floor element 0.6 below a 2 x 2 lamp of 4 x 4 elements, and four small plates
    // halfway up, each hiding exactly one stratum's ray target (the centre of a quarter of
    // the lamp) from it: a square of 0.1 of the lamp each. One ray per stratum called the
    // whole lamp hidden (no light at all); a ray per element (the finest blocks the
    // element's row sees) finds the rest of it. Against the exact direct light: the
    // point-to-polygon form factor to the lamp less those to the four hidden squares
    // (0.86% of it). Each element's ray sees its element whole: measured +0.86%.
    let (rho, e, h) = (0.5, 1.0, 0.6);
    let r = DVec3::new(0.875, 0.0, 0.875);
    let quarters = [(0.5, 0.5), (1.5, 0.5), (0.5, 1.5), (1.5, 1.5)].map(|(x, z)| DVec3::new(x, h, z));
    let mut script = format!(
        "gn_material f radiosity reflect {rho} {rho} {rho}\n\
         gn_material b radiosity reflect 0 0 0\n\
         gn_material lamp radiosity reflect 0 0 0 emission {e} {e} {e}\n\
         gn_model floor recsurface {{{{0 0 0}} {{0 0 2}} {{2 0 0}}}} elements 8 8 material f\n\
         gn_model lamp recsurface {{{{0 {h} 0}} {{2 {h} 0}} {{0 {h} 2}}}} elements 4 4 material lamp\n"
    );
    for (k, q) in quarters.iter().enumerate() {
        // Halfway between the receiver and the target, facing down.
        let c = (r + *q) / 2.0;
        let (x0, x1, z0, z1, y) = (c.x - 0.05, c.x + 0.05, c.z - 0.05, c.z + 0.05, c.y);
        script += &format!(
            "gn_model plate{k} recsurface {{{{{x0} {y} {z0}}} {{{x1} {y} {z0}}} {{{x0} {y} {z1}}}}} material b\n"
        );
    }
    script += "gn_camera c eye 1 1 4 lookat 1 0 1 shadows 4\ngn_render c threshold 0.0001\n";
    let got = floor_element(&script, 3, 3);
    let square = |c: DVec3, half: f64| {
        [(-half, -half), (half, -half), (half, half), (-half, half)].map(|(dx, dz)| c + DVec3::new(dx, 0.0, dz))
    };
    let lamp = point_to_polygon(r, DVec3::Y, &square(DVec3::new(1.0, h, 1.0), 1.0), -DVec3::Y);
    let hidden: f64 = quarters.iter().map(|q| point_to_polygon(r, DVec3::Y, &square(*q, 0.05), -DVec3::Y)).sum();
    let expected = rho * e * (lamp - hidden);
    let off = (got - expected) / expected;
    assert!(
        off.abs() < 0.015,
        "element {got:.5}, exact {expected:.5} ({:.2}% hidden), {:+.2}%",
        100.0 * hidden / lamp,
        100.0 * off
    );
}

#[test]
fn faces_across_a_slot_get_the_light_of_the_floor_between_them_however_large_its_patches() {
    // The floor between two boxes lights the faces across the slot. A floor patch under
    // both boxes cannot send its light from one convex part of what they leave free:
    // cut along one edge of each box, all that was left of a one-patch floor lay beyond
    // the east box, behind the plane of its west face, which then got no light from the
    // floor at all, and the rays of both faces aimed under the boxes: 32% and 22% dark
    // (in the Graphics Gems room, a face 9% dark on a floor of 3 x 3 patches). Against a
    // floor of 32 x 32 small patches: floors of 4 x 4 and 8 x 8 patches within 2.5%; the
    // one-patch floor within 12% (measured 11%: four rays per receiver, each standing for
    // a quarter of a patch the size of the room, cannot resolve a slot's worth of it).
    let fine = two_boxes_on_a_floor("subdivide 32 32 elements 2 2");
    let faces = ["w_east", "e_west"].map(|name| face_mean(&fine, name));
    for (floor, within) in [
        ("subdivide 1 1 elements 16 16", 0.12),
        ("subdivide 4 4 elements 16 16", 0.025),
        ("subdivide 8 8 elements 8 8", 0.025),
    ] {
        let coarse = two_boxes_on_a_floor(floor);
        for (name, f) in ["w_east", "e_west"].into_iter().zip(faces) {
            let c = face_mean(&coarse, name);
            assert!(f > 0.0 && ((c - f) / f).abs() < within, "{floor}, {name}: {c}, on 32 x 32 patches {f}");
        }
    }
}

#[test]
fn a_box_face_gets_the_light_of_the_floor_beside_it_wherever_the_floor_elements_edges_fall() {
    // The west and east faces see the floor beside them at point-blank range. With the
    // floor in 8 x 8 elements, the box's edges cross floor elements whose centres lie
    // under the box (x0 = 0.415, x1 = 0.71) or beside it (0.335): each face's light must
    // still be the one it gets on a floor of 64 x 64 elements, within 2.5%. (Before the
    // floor's elements sent their light from their parts beside the box, the faces were
    // up to 4.1% dark; now within 2.1%.)
    for (x0, x1) in [(0.415, 0.71), (0.335, 0.585)] {
        let (coarse, fine) = (box_on_a_floor(x0, x1, 8), box_on_a_floor(x0, x1, 64));
        for name in ["west", "east"] {
            let (c, f) = (face_mean(&coarse, name), face_mean(&fine, name));
            assert!(f > 0.0 && ((c - f) / f).abs() < 0.025, "box {x0}..{x1}, {name}: {c} on 8 x 8, {f} on 64 x 64");
        }
    }
}

#[test]
fn a_floor_element_around_a_boxs_corner_gets_the_light_of_each_arm_as_that_arm_sees_the_lamp() {
    // Around a box's corner a floor element's free part is an L; with a lamp off to one
    // side of the box one arm lies in the box's shadow and the other is lit. The element took one
    // visibility for both arms, from its ray origins outside the box (in the Graphics Gems
    // room a floor element at the short block's corner was 38% too bright in direct
    // light). Each arm now sees the lamp from its own origins. Against the exact direct
    // light over the free part (point-to-polygon form factor to a small lamp times the
    // ray test to its centre, on a 200 x 200 grid), for six box corners across the
    // element: within 18% (measured -14.4% to +3.3%, four rays per arm; before: -19%,
    // -11%, +39%, and a thin L wholly dark though part of it sees the lamp).
    let (rho, e, lamp) = (0.5, 100.0, DVec3::new(0.95, 0.9, 0.3));
    let lamp_square =
        [(-0.01, -0.01), (0.01, -0.01), (0.01, 0.01), (-0.01, 0.01)].map(|(dx, dz)| lamp + DVec3::new(dx, 0.0, dz));
    let (x1, z1, h) = (0.8, 0.8, 0.3);
    let (lo, size) = (0.375, 0.125);
    for (x0, z0) in [(0.41, 0.44), (0.40, 0.47), (0.45, 0.40), (0.39, 0.39), (0.47, 0.46), (0.43, 0.485)] {
        let script = format!(
            "gn_material f radiosity reflect {rho} {rho} {rho}\n\
             gn_material b radiosity reflect 0 0 0\n\
             gn_material lamp radiosity reflect 0 0 0 emission {e} {e} {e}\n\
             gn_model floor recsurface {{{{0 0 0}} {{0 0 1}} {{1 0 0}}}} elements 8 8 material f\n\
             gn_model lamp recsurface {{{{0.94 0.9 0.29}} {{0.96 0.9 0.29}} {{0.94 0.9 0.31}}}} material lamp\n\
             gn_model west recsurface {{{{{x0} 0 {z0}}} {{{x0} 0 {z1}}} {{{x0} {h} {z0}}}}} material b\n\
             gn_model east recsurface {{{{{x1} 0 {z0}}} {{{x1} {h} {z0}}} {{{x1} 0 {z1}}}}} material b\n\
             gn_model top recsurface {{{{{x0} {h} {z0}}} {{{x1} {h} {z0}}} {{{x0} {h} {z1}}}}} material b\n\
             gn_model bottom recsurface {{{{{x0} 0 {z0}}} {{{x1} 0 {z0}}} {{{x0} 0 {z1}}}}} material b\n\
             gn_model south recsurface {{{{{x0} 0 {z0}}} {{{x0} {h} {z0}}} {{{x1} 0 {z0}}}}} material b\n\
             gn_model north recsurface {{{{{x0} 0 {z1}}} {{{x1} 0 {z1}}} {{{x0} {h} {z1}}}}} material b\n\
             gn_camera c eye 0.5 0.5 3 lookat 0.5 0.5 0 shadows 4\n\
             gn_render c threshold 0.0001\n"
        );
        // The floor's s runs along z (columns), t along x (rows): element (3, 3).
        let got = floor_element(&script, 3, 3);
        // The box, as the ray test sees it: does the segment from p to the lamp enter it?
        let blocked = |p: DVec3| {
            let d = lamp - p;
            let (mut t0, mut t1) = (0.0f64, 1.0f64);
            for (o, dv, a, b) in [(p.x, d.x, x0, x1), (p.y, d.y, 0.0, h), (p.z, d.z, z0, z1)] {
                let (ta, tb) = ((a - o) / dv, (b - o) / dv);
                t0 = t0.max(ta.min(tb));
                t1 = t1.min(ta.max(tb));
            }
            t0 < t1
        };
        let n = 200;
        let mut sum = 0.0;
        for a in 0..n {
            for b in 0..n {
                let (x, z) = (lo + size * (a as f64 + 0.5) / n as f64, lo + size * (b as f64 + 0.5) / n as f64);
                let p = DVec3::new(x, 0.0, z);
                if (x > x0 && z > z0) || blocked(p) {
                    continue;
                }
                sum += point_to_polygon(p, DVec3::Y, &lamp_square, -DVec3::Y);
            }
        }
        let expected = rho * e * sum / (n * n) as f64;
        let off = (got - expected) / expected;
        assert!(off.abs() < 0.18, "corner ({x0}, {z0}): element {got:.5}, exact {expected:.5}, {:+.1}%", 100.0 * off);
    }
}

#[test]
fn a_patch_shot_whole_sends_its_light_from_where_its_light_is() {
    // A wall lit by a lamp in front of its top, seen from a parallel surface 4 wall
    // sizes away: the wall's elements shoot as one block (it is at least `NEAR` block
    // sizes away), which sent their mean radiosity from the block's centre, so the far
    // surface (facing the wall from above its middle) saw the wall's bright top, the
    // part nearer to it, no brighter than the rest. The block now shoots from its
    // light's centroid, which is exact to first order in the form factor's variation
    // over the block. Against the same wall as 8 x 8 patches, each shooting alone:
    // within 1.5% (measured -1.0%: the second order; before, -3.3%).
    let far = |wall: &str| {
        let scene = scene(&format!(
            "gn_material w radiosity reflect 0.8 0.8 0.8\n\
             gn_material r radiosity reflect 0.5 0.5 0.5\n\
             gn_material lamp radiosity reflect 0 0 0 emission 100 100 100\n\
             gn_model wall recsurface {{{{0 0 0}} {{1 0 0}} {{0 1 0}}}} {wall} material w\n\
             gn_model lamp recsurface {{{{0.4 0.9 0.3}} {{0.4 1.0 0.3}} {{0.6 0.9 0.3}}}} material lamp\n\
             gn_model far recsurface {{{{0 0.5 4}} {{0 1.5 4}} {{1 0.5 4}}}} subdivide 4 4 material r\n\
             gn_camera c eye 0.5 0.5 8 lookat 0.5 0.5 0 shadows 0\n\
             gn_render c threshold 0.00001\n"
        ));
        face_mean(&scene, "far")
    };
    let (whole, alone) = (far("subdivide 1 1 elements 8 8"), far("subdivide 8 8"));
    let off = (whole - alone) / alone;
    assert!(alone > 0.0 && off.abs() < 0.015, "far surface {whole} with the wall's elements, {alone} with its patches");
}

/// The mean over the unit square face `o + u e1 + v e2` (normal `n`) of the point form
/// factor to the convex polygon `floor` (normal +y), by the midpoint rule in u and in w
/// with v = w^2, which smooths the logarithmic rise of the light towards v = 0, where
/// the face stands on the floor.
fn face_to_floor(o: DVec3, e1: DVec3, e2: DVec3, n: DVec3, floor: &[DVec3]) -> f64 {
    let k = 200;
    let mut sum = 0.0;
    for a in 0..k {
        for b in 0..k {
            let (u, w) = ((a as f64 + 0.5) / k as f64, (b as f64 + 0.5) / k as f64);
            let p = o + u * e1 + w * w * e2;
            // A fan of triangles: form factors add over disjoint parts.
            let f: f64 = (1..floor.len() - 1)
                .map(|i| point_to_polygon(p, n, &[floor[0], floor[i], floor[i + 1]], DVec3::Y))
                .sum();
            sum += 2.0 * w * f;
        }
    }
    sum / (k * k) as f64
}

/// A unit block turned 30 degrees about its vertical axis, standing on an emitting
/// 8 x 8 floor of 16 x 16 patches of 5 x 5 elements, its front face (`front`: its
/// `subdivide ... elements ...`) reflecting half, the rest black; solved to `threshold`.
/// So many patches of many elements that once the unshot light is below 2% shots are
/// received at patch quarters, and the floor's patches under the block's edges, with
/// less free area, shoot last. With `at`, which maps the block's own coordinates into
/// the scene's.
fn block_on_floor(front: &str, threshold: f64) -> (String, impl Fn(f64, f64, f64) -> DVec3) {
    let (c, s) = (30f64.to_radians().cos(), 30f64.to_radians().sin());
    let at = move |x: f64, y: f64, z: f64| {
        let (x, z) = (x - 0.5, z - 0.5);
        DVec3::new(x * c + z * s, y, -x * s + z * c)
    };
    let v = |p: DVec3| format!("{{{} {} {}}}", p.x, p.y, p.z);
    let rect = |a: (f64, f64, f64), b: (f64, f64, f64), d: (f64, f64, f64)| {
        format!("{{{} {} {}}}", v(at(a.0, a.1, a.2)), v(at(b.0, b.1, b.2)), v(at(d.0, d.1, d.2)))
    };
    let black = "subdivide 1 1 elements 2 2 material black";
    let faces = [
        ("front", rect((0.0, 0.0, 1.0), (1.0, 0.0, 1.0), (0.0, 1.0, 1.0)), &*format!("{front} material grey")),
        ("top", rect((0.0, 1.0, 0.0), (0.0, 1.0, 1.0), (1.0, 1.0, 0.0)), black),
        ("left", rect((0.0, 0.0, 0.0), (0.0, 0.0, 1.0), (0.0, 1.0, 0.0)), black),
        ("right", rect((1.0, 0.0, 0.0), (1.0, 1.0, 0.0), (1.0, 0.0, 1.0)), black),
        ("back", rect((0.0, 0.0, 0.0), (0.0, 1.0, 0.0), (1.0, 0.0, 0.0)), black),
        ("bottom", rect((0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)), black),
    ];
    let mut src = "gn_material lamp radiosity reflect 0 0 0 emission 1 1 1\n\
                   gn_material grey radiosity reflect 0.5 0.5 0.5\n\
                   gn_material black radiosity reflect 0 0 0\n\
                   gn_model floor recsurface {{-4 0 -4} {-4 0 4} {4 0 -4}} subdivide 16 16 elements 5 5 material lamp\n"
        .to_string();
    for (name, shape, rest) in faces {
        src += &format!("gn_model {name} recsurface {shape} {rest}\n");
    }
    src += &format!("gn_camera c eye 0 0.5 9 lookat 0 0.5 0 shadows 4\ngn_render c threshold {threshold}\n");
    (src, at)
}

#[test]
fn a_face_of_a_block_gets_the_light_of_the_floor_it_stands_on_in_coarse_shots_too() {
    // `block_on_floor`'s front face must get the exact light of the floor in front of
    // its plane. (Taken at the centres of its quarters, it got 4.2% too little.) To
    // threshold 1e-4: at 1e-3 the patch beside the middle of its foot, 15% free, may be
    // left unshot (0.06% of the light in all).
    let (src, at) = block_on_floor("subdivide 1 1 elements 8 8", 1e-4);
    let scene = scene(&src);
    let mesh = Mesh::new(&scene);
    assert!(has_coarse_shots(&mesh));
    let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
    let front = &mesh.surfaces[1];
    let patches = front.first_patch as usize..front.first_patch as usize + front.patch_count();
    let got = patches.map(|p| solution.radiosity[p].x).sum::<f64>() / front.patch_count() as f64 / 0.5;

    // The floor in front of the face's plane, counter-clockwise seen from above.
    let (o, e1, e2) = (at(0.0, 0.0, 1.0), at(1.0, 0.0, 1.0) - at(0.0, 0.0, 1.0), DVec3::Y);
    let n = e1.cross(e2).normalize();
    let square = [(-4.0, -4.0), (-4.0, 4.0), (4.0, 4.0), (4.0, -4.0)].map(|(x, z)| DVec3::new(x, 0.0, z));
    let mut floor = Vec::new();
    for (k, &a) in square.iter().enumerate() {
        let b = square[(k + 1) % 4];
        let (da, db) = (n.dot(a - o), n.dot(b - o));
        if da >= 0.0 {
            floor.push(a);
        }
        if (da >= 0.0) != (db >= 0.0) {
            floor.push(a + (b - a) * (da / (da - db)));
        }
    }
    let exact = face_to_floor(o, e1, e2, n, &floor);
    assert!((exact - 0.422250).abs() < 1e-5, "quadrature: {exact}");
    assert!((got - exact).abs() <= 0.002 * exact, "{got} vs {exact}");
}

#[test]
fn coarse_shots_received_partly_on_elements_keep_every_patch_the_mean_of_its_elements() {
    // `block_on_floor` with the front face as 2 x 2 patches of 6 x 6 elements: a coarse
    // shot from the floor beside its foot takes one or two of its patches (a quarter or
    // half of it) on their elements and the rest on their patches' quarters. Each patch
    // must be the mean of its elements' receivers (the light of both kinds of shot), and
    // the result independent of the threads.
    let (src, _) = block_on_floor("subdivide 2 2 elements 6 6", 1e-3);
    let scene = scene(&src);
    let mesh = Mesh::new(&scene);
    assert!(has_coarse_shots(&mesh));
    let one = solve_on_one_and_two_threads(&scene, &mesh);
    let front = &mesh.surfaces[1];
    let [m, n] = front.elements;
    for (pj, pi) in (0..front.v).flat_map(|pj| (0..front.u).map(move |pi| (pj, pi))) {
        let mean = (0..n)
            .flat_map(|b| (0..m).map(move |a| (pi * m + a, pj * n + b)))
            .map(|(i, j)| one.receiver_radiosity[front.receiver(i, j)].x)
            .sum::<f64>()
            / f64::from(m * n);
        let patch = one.radiosity[front.patch(pi, pj)].x;
        assert!(patch > 0.05, "patch ({pi}, {pj}) lit: {patch}");
        assert!((patch - mean).abs() <= 1e-12 * patch, "patch ({pi}, {pj}): {patch} against its elements' {mean}");
    }
}
