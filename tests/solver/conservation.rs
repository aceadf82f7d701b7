//! Conservation laws: closed rooms end at E / (1 - rho), every shot balances emitted
//! against absorbed and unshot power, form factors are reciprocal, and a patch's light is
//! the mean of its elements'.

use glam::DVec3;
use gnrad::mesh::Mesh;
use gnrad::solve::formfactor::point_to_polygon;
use gnrad::solve::{Cancel, Observer, SolveConfig, Solver, Stop};

use crate::common::solve::{mesh_and_solve, scene, Receivers};
use crate::receiver_kinds;
use crate::scenes::{closed_box, closed_gems_room, first_shot, pair_script, uniform_box, FirstShot};

/// Every point of a closed box sees the whole box: the form factors from it sum to 1, so
/// with uniform emission B = E + rho B, B = 1 / (1 - 0.5) = 2 at every patch and every
/// receiver, with and without overshooting. What is still unshot is at most `threshold`
/// of the emitted power, and it would have raised B by at most that fraction of the
/// final B.
fn closed_box_with_uniform_emission_converges_to_e_over_one_minus_rho(kind: Receivers) {
    let threshold = 1e-3;
    for overshoot in [1.0, 1.2] {
        let mut scene = scene(&uniform_box(&kind.mesh(6, 3, [3, 2]), threshold));
        scene.solve.relaxation = overshoot;
        let (_, solution) = mesh_and_solve(&scene);
        assert_eq!(solution.stats.stop, Stop::Converged, "{kind:?}, overshoot {overshoot}");
        assert!(solution.stats.unshot_fraction <= threshold, "{kind:?}, overshoot {overshoot}");
        for b in solution.radiosity.iter().chain(&solution.receiver_radiosity) {
            assert!((b.x - 2.0).abs() <= 2.0 * 2.0 * threshold, "{kind:?}, overshoot {overshoot}: {b}");
            assert_eq!(b.x, b.y);
        }
    }
}
receiver_kinds!(closed_box_with_uniform_emission_converges_to_e_over_one_minus_rho, [patches, centres, vertices]);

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

/// A closed room whose floor alone emits, its walls of differing reflectance per
/// channel: after every shot, with and without overshooting, the emitted power is the
/// absorbed plus the unshot within 1% (the residual is the point-sampled form factors'
/// departure from reciprocity). With elements the lamp's floor receives at its
/// vertices, so the case of centres has both kinds of receiver in one room.
fn energy_balances_at_every_shot_in_a_closed_room(kind: Receivers) {
    let materials = "gn_material m radiosity reflect 0.6 0.3 0.8\n\
                     gn_material lamp radiosity reflect 0.2 0.2 0.2 emission 1 2 3\n";
    let walls = kind.mesh(8, 4, [2, 3]);
    let lamp = if kind.has_elements() { Receivers::Vertices.mesh(8, 4, [2, 3]) } else { walls.clone() };
    let face = |i: usize| if i == 0 { format!("{lamp} material lamp") } else { format!("{walls} material m") };
    let src = closed_box(materials, face, 1e-3);
    for overshoot in [1.0, 1.2] {
        let mut scene = scene(&src);
        scene.solve.relaxation = overshoot;
        let mesh = Mesh::new(&scene);
        let config = SolveConfig { snapshot_every: 1, ..SolveConfig::from_scene(&scene) };
        let mut check = EnergyBalance { worst: 0.0, checked: 0 };
        let solution = Solver::new(&scene, &mesh).run(&config, &mut check, &Cancel::new());
        assert_eq!(check.checked, solution.stats.shots);
        assert!(check.worst < 0.01, "{kind:?}, overshoot {overshoot}: energy balance off by {:.4}", check.worst);
    }
}
receiver_kinds!(energy_balances_at_every_shot_in_a_closed_room, [patches, centres, vertices]);

#[test]
fn reciprocity_holds_for_random_patch_pairs() {
    // A_i F_ij = A_j F_ji, with F_ij integrated over patch i by the midpoint rule, for
    // twenty random pairs of parallelograms that face each other.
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

/// All the light of a closed room lands on some surface, so sum(A B) = emitted power /
/// (1 - rho): the shadows of the Gems room's two blocks (shadows 4) must lose no light.
/// With elements each receiver sees the blocks of the shooter near it: within 0.06%;
/// as plain patches, receivers next to a large shooter's edge see it from their centres
/// only and miss some of its light: within 1%.
fn a_closed_room_with_two_blocks_keeps_its_light_at_e_over_one_minus_rho(kind: Receivers) {
    let tolerance = if kind.has_elements() { 6e-4 } else { 0.01 };
    let scene = closed_gems_room(kind);
    let (mesh, solution) = mesh_and_solve(&scene);
    assert_eq!(solution.stats.stop, Stop::Converged);
    let total: f64 = (0..mesh.patch_count()).map(|p| solution.radiosity[p].x * mesh.patch_area[p]).sum();
    let expected = 20.0 * 216.0 * 215.0 / (1.0 - 0.5);
    let off = (total - expected).abs() / expected;
    assert!(off < tolerance, "{kind:?}: sum(A B) off by {:.4}%", 100.0 * off);
}
receiver_kinds!(a_closed_room_with_two_blocks_keeps_its_light_at_e_over_one_minus_rho, [patches, centres, vertices]);

/// A patch's radiosity is the mean of its elements' (an element's, with vertex
/// receivers, the mean of its four vertices'), to 1e-12, after a shot with shadow rays
/// from an emitter over part of the receiver.
fn a_patch_is_the_mean_of_its_elements(kind: Receivers) {
    let src = pair_script(
        "{{0.2 0.3 1} {0.2 0.9 1} {0.7 0.3 1}}",
        "{{0 0 0} {1 0 0} {0 1 0}}",
        &kind.mesh(12, 3, [4, 4]),
        4,
        "",
    );
    let FirstShot { mesh, radiosity, receivers: values } = first_shot(&src);
    let r = &mesh.surfaces[1];
    assert_eq!(r.vertex_receivers, kind == Receivers::Vertices);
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
            let patch = radiosity[r.patch(pi, pj)].x;
            assert!((patch - sum / 16.0).abs() <= 1e-12 * patch.max(1e-12), "{kind:?} patch ({pi}, {pj})");
        }
    }
}
receiver_kinds!(a_patch_is_the_mean_of_its_elements, [centres, vertices]);
