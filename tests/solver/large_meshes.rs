//! Scenes of triangles alone, and meshes large enough (`LARGE_MESH` elements, 16,384) that
//! light reaches them by roulette and their reflected light goes in stochastic sweeps:
//! shadows without any parallelogram in the scene, a closed room's energy balance, the
//! same result on any number of threads, and the furnished room solving to its threshold.

use glam::DVec3;
use gnrad::mesh::Mesh;
use gnrad::scene::{Limits, MemoryFiles, Scene};
use gnrad::solve::{solve, Cancel, Observer, Progress, Solution, Stop};

use super::triangles::cube_faces;
use crate::common::solve::{grid, point_to_parallel_rectangle, solve_on_one_and_two_threads};

/// A square lamp (side 0.5, at height 2, facing down), a black square (side 1, at height 1)
/// under it and a floor of 40 x 40 squares (side 4) under both: triangles alone.
#[test]
fn a_triangle_blocks_light_in_a_scene_of_triangles_alone() {
    let script = "gn_material lamp radiosity reflect {0 0 0} emission {1 1 1}\n\
                  gn_material floor radiosity reflect {0.5 0.5 0.5} emission {0 0 0}\n\
                  gn_material black radiosity reflect {0 0 0} emission {0 0 0}\n\
                  gn_model lamp polygon {{-0.25 -0.25 2} {-0.25 0.25 2} {0.25 0.25 2} {0.25 -0.25 2}} material lamp\n\
                  gn_camera c eye {0 -5 1} lookat {0 0 1} up {0 0 1} shadows 4\n\
                  gn_render c threshold 0.0001 mesh fixed\n";
    let mut scene = Scene::from_script(script, &Limits::default()).expect("a valid scene");
    let v = DVec3::new;
    scene.meshes.push(grid("floor", 1, v(-2.0, -2.0, 0.0), v(4.0, 0.0, 0.0), v(0.0, 4.0, 0.0), 40));
    scene.meshes.push(grid("shade", 2, v(-0.5, -0.5, 1.0), v(0.0, 1.0, 0.0), v(1.0, 0.0, 0.0), 1));
    let mesh = Mesh::new(&scene);
    assert!(mesh.surfaces.is_empty());
    let solution = solve(&scene, &mesh, &mut (), &Cancel::new());
    let tris = &mesh.triangles;
    let elements = &solution.receiver_radiosity[mesh.receiver_count()..];
    let floor = tris.first_patch[1] as usize..tris.first_patch[2] as usize;
    let (mut umbra, mut lit) = (0, 0);
    for p in floor {
        for e in tris.elements(p) {
            let x = tris.element_center[e];
            let b = elements[e].x;
            // Every ray from within 0.75 of the axis to the lamp crosses the black square;
            // none from beyond 1.25 does.
            if x.x.abs().max(x.y.abs()) < 0.7 {
                assert_eq!(b, 0.0, "element at {x} in the umbra");
                umbra += 1;
            } else if x.x.abs().min(x.y.abs()) > 1.3 {
                let f = point_to_parallel_rectangle(x.x, x.y, [-0.25, 0.25, -0.25, 0.25], 2.0);
                assert!((b - 0.5 * f).abs() < 1e-9 * f.max(1e-3), "element at {x}: {b}, Howell {}", 0.5 * f);
                lit += 1;
            }
        }
    }
    assert!(umbra > 100 && lit > 100, "{umbra} in the umbra, {lit} lit");
}

/// A large triangle lamp (6 m across, at height 2) and a black square close under it (at
/// 1.5, 5 m a side): a floor point under the square's middle sees none of the lamp (every
/// ray to it crosses the square), whichever half of the ray the square is in.
#[test]
fn a_blocker_close_under_a_large_triangle_lamp_shadows_the_floor() {
    let script = "gn_material lamp radiosity reflect {0 0 0} emission {1 1 1}\n\
                  gn_material floor radiosity reflect {0.5 0.5 0.5} emission {0 0 0}\n\
                  gn_material black radiosity reflect {0 0 0} emission {0 0 0}\n\
                  gn_model lamp polygon {{-3 -3 2} {0 3 2} {3 -3 2}} material lamp\n\
                  gn_model blocker polygon {{-2.5 -2.75 1.5} {2.5 -2.75 1.5} {2.5 2.25 1.5} {-2.5 2.25 1.5}} material black\n\
                  gn_camera c eye {0 -5 1} lookat {0 0 1} up {0 0 1} shadows 4\n\
                  gn_render c threshold 0.0001\n";
    let mut scene = Scene::from_script(script, &Limits::default()).expect("a valid scene");
    let v = DVec3::new;
    scene.meshes.push(grid("floor", 1, v(-2.0, -3.0, 0.0), v(4.0, 0.0, 0.0), v(0.0, 4.0, 0.0), 20));
    let mesh = Mesh::new(&scene);
    let solution = solve(&scene, &mesh, &mut (), &Cancel::new());
    let tris = &mesh.triangles;
    let elements = &solution.receiver_radiosity[mesh.receiver_count()..];
    let floor = tris.first_patch[2] as usize..tris.first_patch[3] as usize;
    let mut under = 0;
    for e in floor.flat_map(|p| tris.elements(p)) {
        let x = tris.element_center[e];
        if (x - v(0.0, -1.0, 0.0)).length() < 0.25 {
            assert_eq!(elements[e].x, 0.0, "floor element at {x} under the blocker");
            under += 1;
        }
    }
    assert!(under > 0);
}

/// A closed unit cube of 37 x 37 squares a face (16,428 triangles): the floor emits 1,
/// every face reflects 0.5, so all light lands on the faces and the radiosity power is
/// the emitted power over 1 - 0.5. (A lamp outside, facing away, makes the script a
/// scene; its light never enters.)
fn lit_room() -> Scene {
    let script = "gn_material wall radiosity reflect {0.5 0.5 0.5} emission {0 0 0}\n\
                  gn_material floor radiosity reflect {0.5 0.5 0.5} emission {1 1 1}\n\
                  gn_model tag polygon {{3 3 3} {3 4 3} {4 3 3}} material floor\n\
                  gn_camera c eye {0.5 0.5 0.5} lookat {0.5 0.5 0} up {0 1 0} shadows 1\n\
                  gn_render c threshold 0.001\n";
    let mut scene = Scene::from_script(script, &Limits::default()).expect("a valid scene");
    scene.meshes.extend(cube_faces(37, [1, 0, 0, 0, 0, 0]));
    scene
}

/// The cube's radiosity power: over its faces' elements (the meshes after the script's).
fn radiosity_power(mesh: &Mesh, solution: &Solution) -> f64 {
    let tris = &mesh.triangles;
    let elements = &solution.receiver_radiosity[mesh.receiver_count()..];
    let first = tris.first_element[tris.first_patch[1] as usize] as usize;
    (first..tris.element_count()).map(|e| elements[e].x * tris.element_area(e)).sum()
}

#[test]
fn sweeps_keep_a_closed_room_s_energy_balance() {
    let scene = lit_room();
    let mesh = Mesh::new(&scene);
    assert!(mesh.triangles.element_count() >= 16_384);
    let solution = solve(&scene, &mesh, &mut (), &Cancel::new());
    assert_eq!(solution.stats.stop, Stop::Converged);
    // The reflected light went in sweeps: far fewer shots than groups.
    assert!(
        solution.stats.shots * 10 < mesh.triangles.group_count() as u64,
        "{} shots for {} groups",
        solution.stats.shots,
        mesh.triangles.group_count()
    );
    let power = radiosity_power(&mesh, &solution);
    // Within the unshot fraction left (0.001 of the emitted, over 1 - rho) and the point
    // samples' error at the floor's edges.
    assert!((power - 2.0).abs() < 0.01, "radiosity power {power}, not 2");
    let elements = &solution.receiver_radiosity[mesh.receiver_count()..];
    assert!(elements.iter().all(|b| b.is_finite() && b.min_element() >= 0.0));
}

/// The same balance with parallelograms in the room: the floor (emitting) and the walls
/// x = 0 and x = 1 as surfaces of 4 x 4 patches of 4 x 4 elements (vertex receivers),
/// the ceiling and the walls y = 0 and y = 1 as 53 x 53 squares of two triangles.
#[test]
fn sweeps_land_on_parallelograms_and_keep_the_balance() {
    let script = "gn_material wall radiosity reflect {0.5 0.5 0.5} emission {0 0 0}\n\
                  gn_material floor radiosity reflect {0.5 0.5 0.5} emission {1 1 1}\n\
                  gn_model floor recsurface {{0 0 0} {1 0 0} {0 1 0}} subdivide 4 4 elements 4 4 material floor\n\
                  gn_model left recsurface {{0 0 0} {0 1 0} {0 0 1}} subdivide 4 4 elements 4 4 material wall\n\
                  gn_model right recsurface {{1 0 0} {1 0 1} {1 1 0}} subdivide 4 4 elements 4 4 material wall\n\
                  gn_camera c eye {0.5 0.5 0.5} lookat {0.5 0.5 0} up {0 1 0} shadows 1\n\
                  gn_render c threshold 0.001 mesh fixed\n";
    let mut scene = Scene::from_script(script, &Limits::default()).expect("a valid scene");
    let faces = cube_faces(53, [0; 6]);
    scene.meshes.extend(faces.into_iter().enumerate().filter(|(k, _)| (1..4).contains(k)).map(|(_, f)| f));
    let mesh = Mesh::new(&scene);
    assert_eq!(mesh.surfaces.len(), 3);
    assert!(mesh.triangles.element_count() >= 16_384);
    let solution = solve(&scene, &mesh, &mut (), &Cancel::new());
    assert_eq!(solution.stats.stop, Stop::Converged);
    let tris = &mesh.triangles;
    let elements = &solution.receiver_radiosity[mesh.receiver_count()..];
    let on_triangles: f64 = elements.iter().enumerate().map(|(e, b)| b.x * tris.element_area(e)).sum();
    let on_surfaces: f64 = (0..mesh.patch_count()).map(|p| solution.radiosity[p].x * mesh.patch_area[p]).sum();
    let power = on_triangles + on_surfaces;
    assert!((power - 2.0).abs() < 0.01, "radiosity power {power} ({on_surfaces} on the surfaces), not 2");
    // The walls x = 0 and x = 1 see the room alike: their means agree within the noise.
    let wall = |s: usize| {
        let sm = &mesh.surfaces[s];
        let range = sm.first_patch as usize..(sm.first_patch + sm.u * sm.v) as usize;
        range.clone().map(|p| solution.radiosity[p].x).sum::<f64>() / range.len() as f64
    };
    assert!((wall(1) - wall(2)).abs() < 0.02 * wall(1), "the side walls at {} and {}", wall(1), wall(2));
}

#[test]
fn sweeps_and_roulette_give_the_same_solution_on_one_thread_and_two() {
    let scene = lit_room();
    let mesh = Mesh::new(&scene);
    solve_on_one_and_two_threads(&scene, &mesh);
}

/// Records the largest unshot fraction after the first shots of direct light.
struct Peak(f64);

impl Observer for Peak {
    fn progress(&mut self, progress: &Progress) {
        if progress.shots > 10 {
            self.0 = self.0.max(progress.unshot_fraction);
        }
    }
}

/// The furnished room (62,644 triangles: books a few millimetres apart on shelves, lamps
/// of thousands of small emitting triangles) reaches its threshold, its unshot light
/// falling, never growing.
#[test]
fn the_furnished_room_solves_to_its_threshold() {
    let read = |name: &str| std::fs::read(format!("scenes/{name}")).expect("scenes/ is in the repository");
    let files = MemoryFiles::new()
        .with("furnished-room.obj", read("furnished-room.obj"))
        .with("furnished-room.mtl", read("furnished-room.mtl"));
    let src = String::from_utf8(read("furnished-room.gn")).expect("UTF-8");
    let scene = Scene::from_script_with(&src, &Limits::default(), &files).expect("a valid scene");
    let mesh = Mesh::new(&scene);
    let mut peak = Peak(0.0);
    let solution = solve(&scene, &mesh, &mut peak, &Cancel::new());
    assert_eq!(solution.stats.stop, Stop::Converged);
    assert!(solution.stats.unshot_fraction <= 0.01);
    assert!(peak.0 < 0.5, "the unshot light grew back to {} of the emitted", peak.0);
    let elements = &solution.receiver_radiosity[mesh.receiver_count()..];
    assert!(elements.iter().all(|b| b.is_finite() && b.min_element() >= 0.0));
}
