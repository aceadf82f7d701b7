//! Coarse shots and overshooting: late in a solve, shots are received at patch centres,
//! halves or quarters and their light kept pending for the elements; overshooting
//! changes the path to the fixed point. Neither may move where the solve ends.

use glam::DVec3;
use gnrad::mesh::Mesh;
use gnrad::solve::formfactor::point_to_polygon;
use gnrad::solve::Stop;

use crate::common::solve::{
    cornell, mesh_and_solve, scene, solve, solve_on_one_and_two_threads, surface_means, Receivers,
};
use crate::receiver_kinds;
use crate::scenes::{closed_gems_room, has_coarse_shots, uniform_box};

/// 216 patches of 16 elements in a closed box with uniform emission: below 2% unshot,
/// shots are received at patch centres and spread over the elements (and, with vertex
/// receivers, over the vertices around). The patches still converge to B = 2 within
/// 0.05%; the elements, which get the last 2% of their light as their patch's centre
/// sees it, within 0.3%.
fn with_many_elements_per_patch_the_tail_of_the_solve_stays_exact(kind: Receivers) {
    let threshold = 1e-4;
    let scene = scene(&uniform_box(&kind.mesh(24, 6, [4, 4]), threshold));
    let (_, solution) = mesh_and_solve(&scene);
    assert_eq!(solution.stats.stop, Stop::Converged, "{kind:?}");
    for b in &solution.radiosity {
        assert!((b.x - 2.0).abs() <= 2.0 * 5e-4, "{kind:?}: patch {b}");
    }
    for b in &solution.receiver_radiosity {
        assert!((b.x - 2.0).abs() <= 2.0 * 3e-3, "{kind:?}: receiver {b}");
    }
}
receiver_kinds!(with_many_elements_per_patch_the_tail_of_the_solve_stays_exact, [centres, vertices]);

#[test]
fn coarse_shots_with_overshooting_keep_the_closed_box_at_e_over_one_minus_rho() {
    // 6 x 36 patches of 6 x 2 elements: enough patches and elements for coarse shots
    // (received at patch halves, their light kept pending for the elements until their
    // patch shoots) once the unshot power is small. Overshooting leaves elements of both
    // signs, so pending light changes signs too. The box must still end at E / (1 - rho):
    // on average within the threshold (no light lost or counted twice in the pending
    // bookkeeping), everywhere within 1% (receiving the last 2% at patch halves costs
    // most near the box's edges).
    let threshold = 1e-3;
    let mut scene = scene(&uniform_box(&Receivers::Centres.mesh(36, 6, [6, 2]), threshold));
    scene.solve.relaxation = 1.2;
    let mesh = Mesh::new(&scene);
    assert!(mesh.patch_count() >= 200 && mesh.element_count() >= 8 * mesh.patch_count());
    let solution = solve(&scene, &mesh);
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

#[test]
fn coarse_shots_leave_the_floor_under_a_block_dark() {
    // Late shots (the last 2% of the light) are received at patch quarters, each quarter's
    // value standing for its elements. On a surface that others lie on, a quarter a
    // cover's edge crosses takes its light piece by piece of its free part, and its
    // elements share it by their free shares, so the elements wholly under a block (each
    // sees every shooter through the block) stay dark: at most 0.1% of the floor's mean.
    let scene = closed_gems_room(Receivers::Centres);
    let (mesh, solution) = mesh_and_solve(&scene);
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
    // its plane within 0.2%, the light of the coarse shots included. Solved to threshold
    // 1e-4: at 1e-3 the floor patch beside the middle of the face's foot, 15% free, may
    // still be unshot.
    let (src, at) = block_on_floor("subdivide 1 1 elements 8 8", 1e-4);
    let scene = scene(&src);
    let (mesh, solution) = mesh_and_solve(&scene);
    assert!(has_coarse_shots(&mesh));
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

#[test]
fn overshooting_converges_to_the_classic_solution() {
    // Over-relaxed shots end at the same solution as classic progressive refinement,
    // in fewer shots: every patch of the Cornell room within 0.1%.
    let mut classic = scene(&cornell(6));
    classic.solve.threshold = 1e-5;
    let mesh = Mesh::new(&classic);
    let mut fast = classic.clone();
    fast.solve.relaxation = 1.2;
    let (a, b) = (solve(&classic, &mesh), solve(&fast, &mesh));
    assert!(b.stats.shots < a.stats.shots, "{} vs {} shots", b.stats.shots, a.stats.shots);
    for (x, y) in a.radiosity.iter().zip(&b.radiosity) {
        assert!((*x - *y).abs().max_element() <= 1e-3 * x.max_element().max(1e-3), "{x} vs {y}");
    }
}

#[test]
fn the_converged_light_does_not_depend_on_the_overshoot() {
    // Overshooting changes the path to the fixed point, not the fixed point. A block of
    // elements shot whole sends its light from its light's centroid, also when its
    // unshot light is a debt (negative: it had overshot) or has both signs, so no debt
    // leaves a correction in the room twice. A table lit near one corner by a small
    // lamp lights a ceiling above it, which lights it back, solved to 1e-7: with
    // overshoot 1.6 and 1.9 the ceiling's and the table's means are those without
    // overshooting within 1%.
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
    let names = ["ceiling", "table"];
    let plain = surface_means(&scene(&script(1.0)), names);
    for overshoot in [1.6, 1.9] {
        let got = surface_means(&scene(&script(overshoot)), names);
        for ((name, got), p) in names.into_iter().zip(got).zip(plain) {
            let off = (got - p) / p;
            assert!(
                off.abs() < 0.01,
                "{name}, overshoot {overshoot}: {got:.6} against {p:.6} without, {:+.2}%",
                100.0 * off
            );
        }
    }
}
