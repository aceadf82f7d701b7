//! Surfaces that touch: faces meeting at a seam, a wall standing across a floor's cells,
//! covers lying face down on a surface (a box's bottom on the floor), and floor elements
//! that a box's edges cross. Each gets the light of the part of it that is free, seen
//! from there, against closed forms or against the same scene finely meshed.

use std::sync::OnceLock;

use glam::DVec3;
use gnrad::mesh::Mesh;
use gnrad::scene::Scene;
use gnrad::solve::formfactor::point_to_polygon;
use gnrad::solve::{Solver, Stop};

use crate::common::solve::{
    corner_parallel, floor_element, mesh_and_solve, perpendicular_common_edge, scene, surface_means, Receivers,
};
use crate::receiver_kinds;
use crate::scenes::{first_shot, pair_script, shoot_emitter};

/// A unit square wall standing on a unit square floor at x = x0, facing +x, across a
/// middle column of 5 (0.4 to 0.6): only the floor in front of it sees it, so the
/// floor's mean is Howell C-14 over that part, within 1%, however the wall's plane
/// crosses the column (patches, or one patch of 5 x 5 elements).
fn a_cell_the_shooters_plane_crosses_gets_the_light_in_front_of_it(kind: Receivers) {
    assert!((perpendicular_common_edge(1.0, 1.0, 1.0) - 0.20004).abs() < 1e-5);
    for x0 in [0.52, 0.55, 0.58] {
        let exact = perpendicular_common_edge(1.0 - x0, 1.0, 1.0) * (1.0 - x0);
        let wall = format!("{{{{{x0} 0 0}} {{{x0} 1 0}} {{{x0} 0 1}}}}");
        let floor = "{{0 0 0} {1 0 0} {0 1 0}}";
        let mean = shoot_emitter(&pair_script(&wall, floor, &kind.mesh(5, 1, [5, 5]), 0, "")).mean(kind);
        assert!((mean - exact).abs() <= 0.01 * exact, "x0 = {x0}, {kind:?}: {mean} vs {exact}");
    }
}
receiver_kinds!(a_cell_the_shooters_plane_crosses_gets_the_light_in_front_of_it, [patches, centres]);

/// A floor and a wall meeting at an edge, lit by a lamp: receivers on (or next to) the
/// seam must not be shadowed by the wall they touch. So with 4 rays every patch and
/// receiver gets exactly what it gets with no visibility test.
fn rays_touching_shared_edges_are_not_blocked(kind: Receivers) {
    let mesh = kind.mesh(4, 2, [3, 3]);
    let src = |k| {
        format!(
            "gn_material lamp radiosity reflect 0 0 0 emission 1 1 1\n\
             gn_material grey radiosity reflect 0.5 0.5 0.5\n\
             gn_model emitter recsurface {{{{0.2 1 0.2}} {{0.8 1 0.2}} {{0.2 1 0.8}}}} material lamp\n\
             gn_model floor recsurface {{{{0 0 0}} {{0 0 1}} {{1 0 0}}}} {mesh} material grey\n\
             gn_model wall recsurface {{{{0 0 0}} {{0 1 0}} {{0 0 1}}}} {mesh} material grey\n\
             gn_camera c eye 0 0 -5 lookat 0 0 0 shadows {k}\ngn_render c\n"
        )
    };
    let (rays, open) = (first_shot(&src(4)), first_shot(&src(0)));
    assert_eq!(open.mesh.surfaces[1].has_elements, kind.has_elements());
    assert_eq!((rays.radiosity, rays.receivers), (open.radiosity, open.receivers), "{kind:?}");
}
receiver_kinds!(rays_touching_shared_edges_are_not_blocked, [patches, centres, vertices]);

/// A face lit from above and in front, with a black face across its top edge (a box's
/// top) that overhangs it by 2e-4 of its size, as the Graphics Gems room's rounded
/// coordinates make the short block's top overhang a side by 0.2 mm. Rays leaving from
/// the seam itself (plain patches' corners, vertex receivers) would pass under that rim
/// and lose the top row's light; they leave from just inside the face, so each kind of
/// receiver is within 0.5% of the exact mean form factor (an unoccluded view: every
/// point sees all of the lamp).
fn rays_from_a_faces_edge_pass_the_rim_of_a_face_that_stands_a_hair_in_front_of_it(kind: Receivers) {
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
    let shot = first_shot(&format!(
        "gn_material lamp radiosity reflect 0 0 0 emission 1 1 1\n\
         gn_material grey radiosity reflect 0.5 0.5 0.5\n\
         gn_material black radiosity reflect 0 0 0\n\
         gn_model lamp recsurface {{{{-1 2 0.2}} {{2 2 0.2}} {{-1 2 2}}}} material lamp\n\
         gn_model face recsurface {{{{0 0 0}} {{1 0 0}} {{0 1 0}}}} {} material grey\n\
         gn_model top recsurface {{{{0 1 -1}} {{0 1 0.0002}} {{1 1 -1}}}} material black\n\
         gn_camera c eye 0.5 0.5 5 lookat 0.5 0.5 0 shadows 4\n\
         gn_render c\n",
        kind.mesh(5, 1, [5, 5])
    ));
    assert_eq!(shot.mesh.surfaces[1].has_elements, kind.has_elements());
    let f = shot.mesh.surface_mean(1, &shot.radiosity).x / 0.5;
    assert!(((f - exact) / exact).abs() < 0.005, "{kind:?}: mean form factor {f}, exact {exact}");
}
receiver_kinds!(
    rays_from_a_faces_edge_pass_the_rim_of_a_face_that_stands_a_hair_in_front_of_it,
    [patches, centres, vertices]
);

#[test]
fn an_emitter_partly_under_a_cover_emits_from_its_free_part_only() {
    // A unit lamp panel (4 x 4 elements, facing +z) with a black plate lying face down on
    // it from x = 0 to 0.375, across its second column of elements: the lamp emits 0.625
    // of its area, and a point 0.5 above the free part's corner (0.375, 0) gets Howell
    // B-3 for the 0.625 x 1 free part (so the half-covered column sends the light of its
    // free half only).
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

/// Boxes (name, x0, x1, height) over z0..z1 standing on a floor of `floor` (its
/// `subdivide` and `elements` options) in a lit unit room; the boxes' faces are 8 x 8
/// elements received as `faces` says, their bottoms one patch lying on the floor. Box
/// `b`'s faces are `b_west`, `b_east`, `b_top`, `b_bottom`, `b_south` and `b_north`.
fn boxes_on_a_floor(boxes: &[(&str, f64, f64, f64)], (z0, z1): (f64, f64), floor: &str, faces: Receivers) -> Scene {
    let e = faces.elements([8, 8]);
    let mut models = String::new();
    for &(n, x0, x1, h) in boxes {
        models += &format!(
            "gn_model {n}_west recsurface {{{{{x0} 0 {z0}}} {{{x0} 0 {z1}}} {{{x0} {h} {z0}}}}} {e} material b\n\
             gn_model {n}_east recsurface {{{{{x1} 0 {z0}}} {{{x1} {h} {z0}}} {{{x1} 0 {z1}}}}} {e} material b\n\
             gn_model {n}_top recsurface {{{{{x0} {h} {z0}}} {{{x1} {h} {z0}}} {{{x0} {h} {z1}}}}} {e} material b\n\
             gn_model {n}_bottom recsurface {{{{{x0} 0 {z0}}} {{{x1} 0 {z0}}} {{{x0} 0 {z1}}}}} material b\n\
             gn_model {n}_south recsurface {{{{{x0} 0 {z0}}} {{{x0} {h} {z0}}} {{{x1} 0 {z0}}}}} {e} material b\n\
             gn_model {n}_north recsurface {{{{{x0} 0 {z1}}} {{{x1} 0 {z1}}} {{{x0} {h} {z1}}}}} {e} material b\n"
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
         {models}\
         gn_camera c eye 0.5 0.5 3 lookat 0.5 0.5 0 shadows 4\n\
         gn_render c threshold 0.0001\n"
    ))
}

/// One box from x = `x0` to `x1` (z 0.4 to 0.6, 0.25 high) on a floor of 2 x 2 patches
/// of `floor / 2` x `floor / 2` elements, all received as `kind` says.
fn box_on_a_floor(x0: f64, x1: f64, floor: u32, kind: Receivers) -> Scene {
    let floor = format!("subdivide 2 2 {}", kind.elements([floor / 2, floor / 2]));
    boxes_on_a_floor(&[("box", x0, x1, 0.25)], (0.4, 0.6), &floor, kind)
}

#[test]
fn vertex_receivers_under_a_boxs_edge_converge() {
    // The box's west face stands 1e-4 inside a column of floor elements (16 x 16), so an
    // element there keeps a sliver of 0.16% free, with two vertices outside the box. It
    // shoots from the sliver at its radiosity over that share, which with vertex
    // receivers on the floor and on the box's faces must stay finite: the solve must
    // converge, and the floor's mean light match the same floor's with centre receivers
    // within 3%.
    let floor_mean = |kind: Receivers| {
        let mut scene = box_on_a_floor(0.375 + 1e-4, 0.7, 16, kind);
        if kind == Receivers::Vertices {
            scene.solve.max_shots = Some(20000);
        }
        let (mesh, solution) = mesh_and_solve(&scene);
        assert_eq!(mesh.surfaces[0].vertex_receivers, kind == Receivers::Vertices);
        assert_eq!(solution.stats.stop, Stop::Converged, "{kind:?}");
        assert!(solution.radiosity.iter().all(|b| b.is_finite()), "{kind:?}");
        mesh.surface_mean(0, &solution.radiosity).x
    };
    let (v, c) = (floor_mean(Receivers::Vertices), floor_mean(Receivers::Centres));
    assert!(((v - c) / c).abs() < 0.03, "floor with vertex receivers {v}, with centres {c}");
}

/// Where the box's edges cross the floor's elements: beside their centres (x0 = 0.415,
/// x1 = 0.71) and beyond them (x0 = 0.335, x1 = 0.585).
const BOX_EDGES: [(f64, f64); 2] = [(0.415, 0.71), (0.335, 0.585)];

/// The floor's, the west face's and the east face's means for each box of `BOX_EDGES`,
/// on a floor of 8 x 8 elements and on one of 64 x 64: solved once for the two tests
/// that read them.
fn box_on_a_floor_means() -> &'static [[[f64; 3]; 2]; 2] {
    static MEANS: OnceLock<[[[f64; 3]; 2]; 2]> = OnceLock::new();
    MEANS.get_or_init(|| {
        BOX_EDGES.map(|(x0, x1)| {
            [8, 64].map(|floor| {
                surface_means(&box_on_a_floor(x0, x1, floor, Receivers::Centres), ["floor", "box_west", "box_east"])
            })
        })
    })
}

#[test]
fn a_floor_around_a_box_keeps_its_light_wherever_its_elements_edges_fall() {
    // Floor elements across the box's edges take their form factors on their free parts
    // (beside the box, in front of the planes of the faces that light them), and those
    // around a corner of the box send the light of each arm of their L from that arm: a
    // floor of 8 x 8 elements gets the light of one of 64 x 64 within 0.3%, wherever the
    // box's edges cross its elements.
    for ((x0, x1), [coarse, fine]) in BOX_EDGES.into_iter().zip(box_on_a_floor_means()) {
        let (c, f) = (coarse[0], fine[0]);
        assert!(f > 0.0 && ((c - f) / f).abs() < 0.003, "box {x0}..{x1}: floor {c} on 8 x 8, {f} on 64 x 64");
    }
}

#[test]
fn a_box_face_gets_the_light_of_the_floor_beside_it_wherever_the_floor_elements_edges_fall() {
    // The west and east faces see the floor beside them at point-blank range. With the
    // floor in 8 x 8 elements, the box's edges cross floor elements whose centres lie
    // under the box (x0 = 0.415, x1 = 0.71) or beside it (0.335): the floor's elements
    // send their light from their parts beside the box, so each face's light is the one
    // it gets on a floor of 64 x 64 elements, within 2.5%.
    for ((x0, x1), [coarse, fine]) in BOX_EDGES.into_iter().zip(box_on_a_floor_means()) {
        for (k, name) in [(1, "west"), (2, "east")] {
            let (c, f) = (coarse[k], fine[k]);
            assert!(f > 0.0 && ((c - f) / f).abs() < 0.025, "box {x0}..{x1}, {name}: {c} on 8 x 8, {f} on 64 x 64");
        }
    }
}

#[test]
fn a_floor_element_in_a_slot_narrower_than_its_rays_spread_still_gets_light() {
    // Boxes at x < 0.35 and x > 0.40 leave a slot a fifth of a floor element wide: all
    // four of the element's ray origins would be under a box, whose faces block their
    // rays. Its rays leave from its free part, so its radiosity over its free share is
    // that of the slot on a floor of 40 x 40 elements (two rows of them exactly fill
    // it), within 15%.
    let slot = |floor: &str| {
        boxes_on_a_floor(&[("w", 0.1, 0.35, 0.3), ("e", 0.4, 0.7, 0.3)], (0.25, 0.75), floor, Receivers::Centres)
    };
    // The floor's s runs along z (columns), t along x (rows).
    let (mesh, coarse) = mesh_and_solve(&slot("subdivide 1 1 elements 4 4"));
    let (floor, coarse) = (&mesh.surfaces[0], coarse.receiver_radiosity);
    let element = (coarse[floor.receiver(1, 1)].x + coarse[floor.receiver(2, 1)].x) / 2.0 / 0.2;
    let (mesh, fine) = mesh_and_solve(&slot("subdivide 1 1 elements 40 40"));
    let (floor, fine) = (&mesh.surfaces[0], fine.receiver_radiosity);
    let cells: Vec<f64> = (10..30).flat_map(|i| [14, 15].map(|j| fine[floor.receiver(i, j)].x)).collect();
    let expected = cells.iter().sum::<f64>() / cells.len() as f64;
    assert!(
        expected > 0.0 && ((element - expected) / expected).abs() < 0.15,
        "slot element {element}, fine {expected}"
    );
}

#[test]
fn faces_across_a_slot_get_the_light_of_the_floor_between_them_however_large_its_patches() {
    // The floor between two boxes lights the faces across the slot. A floor patch under
    // both boxes cannot send its light from one convex part of what they leave free: it
    // sends each piece's light from that piece, so the faces get the light of the slot
    // whatever the floor's patches. Against a floor of 32 x 32 small patches: floors of
    // 4 x 4 and 8 x 8 patches within 2.5%; the one-patch floor within 12% (four rays per
    // receiver, each standing for a quarter of a patch the size of the room, cannot
    // resolve a slot's worth of it).
    let two_boxes = |floor: &str| {
        boxes_on_a_floor(&[("w", 0.2, 0.45, 0.25), ("e", 0.5, 0.8, 0.4)], (0.35, 0.65), floor, Receivers::Centres)
    };
    let faces = ["w_east", "e_west"];
    let fine = surface_means(&two_boxes("subdivide 32 32 elements 2 2"), faces);
    for (floor, within) in [
        ("subdivide 1 1 elements 16 16", 0.12),
        ("subdivide 4 4 elements 16 16", 0.025),
        ("subdivide 8 8 elements 8 8", 0.025),
    ] {
        let coarse = surface_means(&two_boxes(floor), faces);
        for ((name, c), f) in faces.into_iter().zip(coarse).zip(fine) {
            assert!(f > 0.0 && ((c - f) / f).abs() < within, "{floor}, {name}: {c}, on 32 x 32 patches {f}");
        }
    }
}

#[test]
fn a_floor_element_around_a_boxs_corner_gets_the_light_of_each_arm_as_that_arm_sees_the_lamp() {
    // Around a box's corner a floor element's free part is an L; with a lamp off to one
    // side of the box one arm lies in the box's shadow and the other is lit, and each
    // arm sees the lamp from its own ray origins. Against the exact direct light over
    // the free part (point-to-polygon form factor to a small lamp times the ray test to
    // its centre, on a 200 x 200 grid), for six box corners across the element, thin Ls
    // among them: within 18% (four rays per arm).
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
