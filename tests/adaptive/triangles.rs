//! The adaptive mesh on triangles: patches a shadow's edge crosses are split deeper at
//! the pause, and their new elements re-gather the direct light, so each ends at the
//! closed form at its own centroid.

use glam::DVec3;
use gnrad::scene::{Limits, Scene};

use super::solve_own;
use crate::common::solve::{grid, point_to_parallel_rectangle};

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
    let v = DVec3::new;
    scene.meshes.push(grid("floor", 1, v(-2.0, -2.0, 0.0), v(4.0, 0.0, 0.0), v(0.0, 4.0, 0.0), 8));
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
                let f = point_to_parallel_rectangle(x.x, x.y, [-0.25, 0.25, -0.25, 0.25], 1.0);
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
