//! The adaptive mesh on triangles: patches a shadow's edge crosses are split deeper at
//! the pause, and their new elements re-gather the direct light, so each ends at the
//! closed form at its own centroid.

use glam::DVec3;
use gnrad::scene::{Limits, Scene, TriangleMesh};

use super::solve_own;

/// Howell's catalogue B-3: a differential area parallel to an x by y rectangle at height h
/// over one of its corners.
fn corner_factor(x: f64, y: f64, h: f64) -> f64 {
    let (a, b) = (x / h, y / h);
    let (ra, rb) = ((1.0 + a * a).sqrt(), (1.0 + b * b).sqrt());
    (a / ra * (b / ra).atan() + b / rb * (a / rb).atan()) / (2.0 * std::f64::consts::PI)
}

/// B-3 by superposition: from a point at the origin to the rectangle [x0, x1] x [y0, y1]
/// at height h facing it.
fn rectangle_factor(x0: f64, x1: f64, y0: f64, y1: f64, h: f64) -> f64 {
    let f = |x: f64, y: f64| x.signum() * y.signum() * corner_factor(x.abs(), y.abs(), h);
    f(x1, y1) - f(x0, y1) - f(x1, y0) + f(x0, y0)
}

/// A floor of 8 x 8 squares (4 m) as 128 triangles, a square lamp (0.5 m, at height 1)
/// and a black plate at height 0.5 over x < 0: the shadow's edge runs along x = 0, its
/// penumbra from x = -0.25 to 0.25.
#[test]
fn triangles_a_shadow_edge_crosses_are_refined_and_re_gather_the_direct_light() {
    let script = "gn_material lamp radiosity reflect {0 0 0} emission {1 1 1}\n\
                  gn_material floor radiosity reflect {0.5 0.5 0.5} emission {0 0 0}\n\
                  gn_material black radiosity reflect {0 0 0} emission {0 0 0}\n\
                  gn_model lamp polygon {{-0.25 -0.25 1} {-0.25 0.25 1} {0.25 0.25 1} {0.25 -0.25 1}} material lamp\n\
                  gn_model plate polygon {{-2 -2 0.5} {-2 2 0.5} {0 2 0.5} {0 -2 0.5}} material black\n\
                  gn_camera c eye {0 -3 1} lookat {0 0 0} up {0 0 1} shadows 4\n\
                  gn_render c threshold 0.001\n";
    let mut scene = Scene::from_script(script, &Limits::default()).expect("a valid scene");
    let (n, side) = (8u32, 4.0);
    let mut vertices = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            let at = |k: u32| -side / 2.0 + side * f64::from(k) / f64::from(n);
            vertices.push(DVec3::new(at(i), at(j), 0.0));
        }
    }
    let v = |i: u32, j: u32| j * (n + 1) + i;
    let triangles = (0..n)
        .flat_map(|j| {
            (0..n).flat_map(move |i| [[v(i, j), v(i + 1, j), v(i + 1, j + 1)], [v(i, j), v(i + 1, j + 1), v(i, j + 1)]])
        })
        .collect();
    scene.meshes.push(TriangleMesh { name: "floor".into(), material: 1, vertices, triangles });
    let own = solve_own(&scene);
    let tris = &own.mesh.triangles;
    let floor = tris.first_patch[2] as usize..tris.first_patch[3] as usize;
    let start = tris.level[floor.start..floor.end].iter().copied().min().unwrap_or(0);
    let elements = &own.solution.receiver_radiosity[own.mesh.receiver_count()..];
    let (mut refined, mut far_refined, mut checked) = (0, 0, 0);
    for p in floor {
        let c = tris.corners[p];
        let centre = (c[0] + c[1] + c[2]) / 3.0;
        if tris.level[p] > start {
            refined += 1;
            far_refined += usize::from(centre.x.abs() > 1.0);
        }
        for e in tris.elements(p) {
            let x = tris.element_center[e];
            let b = elements[e].x;
            if x.x > 0.3 {
                let f = rectangle_factor(-0.25 - x.x, 0.25 - x.x, -0.25 - x.y, 0.25 - x.y, 1.0);
                assert!(
                    (b - 0.5 * f).abs() < 1e-9,
                    "lit element at {x} (level {}): {b}, Howell {}",
                    tris.level[p],
                    0.5 * f
                );
                checked += 1;
            } else if x.x < -0.3 {
                assert!(b.abs() < 1e-12, "element at {x} (level {}) in the umbra: {b}", tris.level[p]);
                checked += 1;
            }
        }
    }
    assert!(refined > 0, "no floor triangle was refined (all at level {start})");
    assert_eq!(far_refined, 0, "{far_refined} triangles refined far from the shadow's edge");
    assert!(checked > 100);
}
