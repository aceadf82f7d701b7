//! Shadows: what an occluder between a shooter and a receiver takes away, wholly, in
//! part, or not at all, for every kind of receiver, against symmetry and against the
//! exact direct light.

use glam::DVec3;
use gnrad::solve::formfactor::point_to_polygon;

use crate::common::solve::{floor_element, Receivers};
use crate::receiver_kinds;
use crate::scenes::{first_shot, pair_script, shoot_emitter};

/// The receiving unit square on z = 0, facing +z.
const RECEIVER: &str = "{{0 0 0} {1 0 0} {0 1 0}}";
/// An emitting unit square 2 above it, facing it.
const ABOVE: &str = "{{0 0 2} {0 1 2} {1 0 2}}";

/// An opaque plate between two parallel plates leaves the receiver wholly dark, with 1
/// to 4 shadow rays; without visibility tests the plate is ignored and the receiver
/// gets the unblocked light.
fn an_opaque_plate_between_two_plates_casts_a_full_shadow(kind: Receivers) {
    let plate = "gn_model plate recsurface {{-1 -1 1} {2 -1 1} {-1 2 1}} material black";
    let shoot = |shadows, extra| shoot_emitter(&pair_script(ABOVE, RECEIVER, &kind.mesh(8, 2, [4, 4]), shadows, extra));
    for k in 1..=4 {
        let r = shoot(k, plate);
        r.at(kind);
        assert!(r.patches.iter().chain(&r.receivers).all(|f| *f == 0.0), "{kind:?} shadows {k}: {:?}", r.patches);
    }
    let (blocked, open) = (shoot(0, plate), shoot(0, ""));
    assert_eq!((&blocked.patches, &blocked.receivers), (&open.patches, &open.receivers), "{kind:?}");
    assert!(open.patches.iter().all(|f| *f > 0.0), "{kind:?}");
}
receiver_kinds!(an_opaque_plate_between_two_plates_casts_a_full_shadow, [patches, centres, vertices]);

/// Halfway between two equal squares, a plate over x < 0.5: by symmetry, half of the
/// exchanged power crosses the midplane at x < 0.5, so the plate blocks half of it
/// (within 5%) with 1 to 4 shadow rays.
fn a_half_covering_plate_blocks_about_half(kind: Receivers) {
    let plate = "gn_model plate recsurface {{-1 -1 1} {0.5 -1 1} {-1 2 1}} material black";
    for k in 1..=4 {
        let shoot = |extra| shoot_emitter(&pair_script(ABOVE, RECEIVER, &kind.mesh(16, 4, [4, 4]), k, extra));
        let ratio = shoot(plate).mean(kind) / shoot("").mean(kind);
        assert!((ratio - 0.5).abs() < 0.05, "{kind:?} shadows {k}: ratio {ratio}");
    }
}
receiver_kinds!(a_half_covering_plate_blocks_about_half, [patches, centres, vertices]);

/// The emitter stands across the receiver's plane (z = 0), its centre behind it. A wall
/// between them, from z = -0.3 to just above the plane, blocks the rays aimed at the
/// emitter's centre but none aimed at its part in front (z > 0), the only part whose
/// light reaches the receiver. So its rays must aim there: with 4 rays every receiver
/// gets exactly what it gets with no visibility test.
fn a_shooter_straddling_the_receiving_plane_is_not_shadowed_from_behind_it(kind: Receivers) {
    let emitter = "{{1.5 0 -0.6} {1.5 0 0.4} {1.5 1 -0.6}}";
    let behind = "gn_model wall recsurface {{1.3 -1 -0.3} {1.3 2 -0.3} {1.3 -1 0.001}} material black";
    let shoot = |shadows| first_shot(&pair_script(emitter, RECEIVER, &kind.mesh(4, 4, [4, 4]), shadows, behind));
    let (open, rays) = (shoot(0), shoot(4));
    assert_eq!(open.mesh.surfaces[1].has_elements, kind.has_elements());
    assert!(open.receivers.iter().any(|b| b.x > 0.0), "{kind:?}: the receiver is lit");
    assert_eq!(rays.receivers, open.receivers, "{kind:?}");
}
receiver_kinds!(a_shooter_straddling_the_receiving_plane_is_not_shadowed_from_behind_it, [patches, centres, vertices]);

#[test]
fn an_element_partly_under_an_occluder_is_partly_lit() {
    // One patch of 2 x 2 elements under a distant lamp; just above it a plate covers
    // x < 0.3, 60% of the first column of elements and their centres. The rays leave
    // from across each element, so those elements get a share of the open value near
    // their uncovered fraction (0.4), not the 0 of their centre; the second column is
    // lit in full.
    let emitter = "{{-2 -2 3} {-2 3 3} {3 -2 3}}";
    let plate = "gn_model plate recsurface {{-1 -1 0.01} {0.3 -1 0.01} {-1 2 0.01}} material black";
    let mesh = Receivers::Centres.mesh(1, 1, [2, 2]);
    let shoot = |shadows: u32, extra: &str| shoot_emitter(&pair_script(emitter, RECEIVER, &mesh, shadows, extra));
    let (open, covered) = (shoot(0, ""), shoot(4, plate));
    let (open, covered) = (open.at(Receivers::Centres), covered.at(Receivers::Centres));
    for k in [0, 2] {
        let share = covered[k] / open[k];
        assert!((0.25..=0.65).contains(&share), "element {k}: {share} of the open value");
    }
    for k in [1, 3] {
        assert_eq!(covered[k], open[k], "element {k}");
    }
}

#[test]
fn an_element_a_shadow_edge_crosses_near_the_shooter_is_lit_in_part() {
    // A floor of 8 x 8 elements 0.6 below a 2 x 2 lamp of 4 x 4 elements, and a black
    // plate 2 cm over the floor whose edge (x = 0.86) crosses an element (x from 0.75 to
    // 1) beside its centre: the element is 44% free. Each finest block of the lamp is
    // seen by rays from the element's four ray origins, spread over it, so the element
    // is lit in part, where rays from its centre alone (under the plate) would leave it
    // dark. Against the exact light: from each point of the element, the part of the
    // lamp the plate's edge leaves in view is a rectangle, so the point-to-polygon form
    // factor to it, averaged over a 200 x 200 grid of the element: within 15% (two of
    // the four origins are free).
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
fn a_receiver_near_a_shooter_sees_each_of_its_elements_by_its_own_ray() {
    // A floor element 0.6 below a 2 x 2 lamp of 4 x 4 elements, and four small plates
    // halfway up, each hiding exactly one stratum's ray target (the centre of a quarter of
    // the lamp) from it: a square of 0.1 of the lamp each. One ray per stratum would call
    // the whole lamp hidden (no light at all); a ray per element (the finest blocks the
    // element's row sees) finds the rest of it. Against the exact direct light, the
    // point-to-polygon form factor to the lamp less those to the four hidden squares:
    // within 1.5% (each element's ray sees its element whole).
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
