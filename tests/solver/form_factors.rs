//! Form factors against closed forms: Howell's catalogue for points and for whole
//! surfaces, at every kind of receiver, including the receivers whose form factors the
//! solver interpolates and those that see a shooter's blocks.

use crate::common::solve::{corner_parallel, point_to_parallel_rectangle, scene, surface_mean, Receivers};
use crate::receiver_kinds;
use crate::scenes::{pair_script, shoot_emitter};

/// A point receiver under one corner of a parallel a x b rectangle at height c gets
/// Howell B-3 within 1e-6: the point is a tiny one-patch receiver centred at the
/// origin, its one element's centre, or the middle vertex of its 2 x 2 elements.
fn a_receiver_gets_the_closed_form_point_form_factor(kind: Receivers) {
    let receiver = "{{-0.001 -0.001 0} {0.001 -0.001 0} {-0.001 0.001 0}}";
    let (mesh, at) = match kind {
        Receivers::Patches | Receivers::Centres => (kind.mesh(1, 1, [1, 1]), 0),
        Receivers::Vertices => (kind.mesh(1, 1, [2, 2]), 4),
    };
    for (a, b, c) in [(2.0, 3.0, 1.0), (0.5, 0.5, 1.0), (4.0, 1.0, 0.25), (1.0, 1.0, 10.0)] {
        let emitter = format!("{{{{0 0 {c}}} {{0 {b} {c}}} {{{a} 0 {c}}}}}");
        let f = shoot_emitter(&pair_script(&emitter, receiver, &mesh, 0, "")).at(kind)[at];
        let exact = corner_parallel(a, b, c);
        assert!((f - exact).abs() <= 1e-6 * exact, "{kind:?} a={a} b={b} c={c}: {f} vs {exact}");
    }
}
receiver_kinds!(a_receiver_gets_the_closed_form_point_form_factor, [patches, centres, vertices]);

/// The mean form factor from the unit square `emitter` to the unit square on z = 0
/// facing +z, received as 32 x 32 patches or as 4 x 4 patches of 8 x 8 elements.
fn mean_to_unit_square(kind: Receivers, emitter: &str) -> f64 {
    let src = pair_script(emitter, "{{0 0 0} {1 0 0} {0 1 0}}", &kind.mesh(32, 4, [8, 8]), 0, "");
    shoot_emitter(&src).mean(kind)
}

/// Howell C-11: two directly opposed unit squares at distance 1 exchange F = 0.19982;
/// the receiver's mean must be within 0.5% of it.
fn opposed_unit_squares_tend_to_the_catalogue_value(kind: Receivers) {
    let mean = mean_to_unit_square(kind, "{{0 0 1} {0 1 1} {1 0 1}}");
    assert!((mean - 0.19982).abs() <= 0.005 * 0.19982, "{kind:?}: {mean}");
}
receiver_kinds!(opposed_unit_squares_tend_to_the_catalogue_value, [patches, centres, vertices]);

/// Howell C-14: perpendicular unit squares with a common edge exchange F = 0.20004; the
/// receiver's mean must be within 1% of it. The emitter stands in the plane x = 0
/// facing +x, the receiver on z = 0 facing +z, sharing the y axis: receivers on the
/// shared edge take the limit from inside the receiver, not the zero of the emitter's
/// plane.
fn perpendicular_unit_squares_sharing_an_edge_tend_to_the_catalogue_value(kind: Receivers) {
    let mean = mean_to_unit_square(kind, "{{0 0 0} {0 1 0} {0 0 1}}");
    assert!((mean - 0.20004).abs() <= 0.01 * 0.20004, "{kind:?}: {mean}");
}
receiver_kinds!(perpendicular_unit_squares_sharing_an_edge_tend_to_the_catalogue_value, [patches, centres, vertices]);

#[test]
fn every_element_of_a_large_receiver_gets_its_closed_form_point_form_factor() {
    // A 4 x 4 plate of 2 x 2 patches of 16 x 16 elements under a unit emitter 3 above
    // one corner: most tiles of receivers are far from the emitter for their size, so
    // their form factors are interpolated from eight exact ones. Every element, with
    // and without shadow rays, must still match the closed form within 0.05%.
    let emitter = "{{0 0 3} {0 1 3} {1 0 3}}";
    let receiver = "{{-2 -2 0} {2 -2 0} {-2 2 0}}";
    let kind = Receivers::Centres;
    for shadows in [0, 4] {
        let src = pair_script(emitter, receiver, &kind.mesh(32, 2, [16, 16]), shadows, "");
        let received = shoot_emitter(&src);
        let values = received.at(kind);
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
    // whole emitter on every element, with and without shadow rays.
    for shadows in [0, 4] {
        let src = format!(
            "gn_material lamp radiosity reflect 0 0 0 emission 1 1 1\n\
             gn_material grey radiosity reflect 0.5 0.5 0.5\n\
             gn_model emitter recsurface {{{{0 0 1}} {{0 4 1}} {{4 0 1}}}} subdivide 1 1 elements 16 16 material lamp\n\
             gn_model receiver recsurface {{{{-8 -8 0}} {{8 -8 0}} {{-8 8 0}}}} subdivide 1 1 elements 64 64 material grey\n\
             gn_camera c eye 0 0 -5 lookat 0 0 0 shadows {shadows}\n\
             gn_render c\n"
        );
        let received = shoot_emitter(&src);
        let values = received.at(Receivers::Centres);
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
fn a_patch_shot_whole_sends_its_light_from_where_its_light_is() {
    // A wall lit by a lamp in front of its top, seen from a parallel surface 4 wall
    // sizes away: the wall's elements shoot as one block (it is at least `NEAR` block
    // sizes away), and the block sends its light from its light's centroid, so the far
    // surface sees the wall's bright top, the part nearer to it, brighter than the rest.
    // That is exact to first order in the form factor's variation over the block:
    // against the same wall as 8 x 8 patches, each shooting alone, within 1.5%.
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
        surface_mean(&scene, "far")
    };
    let (whole, alone) = (far("subdivide 1 1 elements 8 8"), far("subdivide 8 8"));
    let off = (whole - alone) / alone;
    assert!(alone > 0.0 && off.abs() < 0.015, "far surface {whole} with the wall's elements, {alone} with its patches");
}
