//! Triangle meshes in the solve: closed boxes of triangles (and of triangles and
//! parallelograms together) keep B = E / (1 - rho), the light between a triangle and a
//! parallelogram is Lambert's form factor both ways, and a triangle blocks light.

use glam::DVec3;
use gnrad::mesh::Mesh;
use gnrad::scene::{Limits, Scene, TriangleMesh};
use gnrad::solve::{solve, Cancel, Solution};

use crate::common::solve::grid;

/// A cube [0, 1]^3's six inward faces, each as two triangles (counter-clockwise seen
/// from inside), the faces `as_triangles` selects; the others as parallelograms.
fn cube(as_triangles: [bool; 6], emission: f64, reflect: f64, shadows: u8, mesh: &str) -> Scene {
    // Per face: a corner and two edges b, a (a x b points into the cube).
    let faces: [([f64; 3], [f64; 3], [f64; 3]); 6] = [
        ([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]), // floor z = 0, normal +z
        ([0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]), // ceiling, -z
        ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]), // y = 0, +y
        ([0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), // y = 1, -y
        ([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]), // x = 0, +x
        ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]), // x = 1, -x
    ];
    let v = |a: [f64; 3]| DVec3::from_array(a);
    let mut script = format!(
        "gn_material m radiosity reflect {{{reflect} {reflect} {reflect}}} emission {{{emission} {emission} {emission}}}\n"
    );
    for (k, (o, b, a)) in faces.iter().enumerate() {
        if !as_triangles[k] {
            let (o, a, b) = (v(*o), v(*o) + v(*a), v(*o) + v(*b));
            script += &format!(
                "gn_model f{k} recsurface {{{{{} {} {}}} {{{} {} {}}} {{{} {} {}}}}} subdivide 4 4 material m\n",
                o.x, o.y, o.z, a.x, a.y, a.z, b.x, b.y, b.z
            );
        }
    }
    // A surface is required; one far away and facing away stands in when all faces are
    // triangles.
    if as_triangles.iter().all(|&t| t) {
        script += "gn_model away recsurface {{10 10 10} {11 10 10} {10 11 10}} material m\n";
    }
    script += &format!(
        "gn_camera c eye {{0.5 0.5 0.5}} lookat {{0.5 0.5 0}} up {{0 1 0}} shadows {shadows}\n\
         gn_render c threshold 0.0001 mesh {mesh}\n"
    );
    let mut scene = Scene::from_script(&script, &Limits::default()).expect("a valid scene");
    for (k, (o, b, a)) in faces.iter().enumerate() {
        if as_triangles[k] {
            let (o, a, b) = (v(*o), v(*a), v(*b));
            scene.meshes.push(TriangleMesh {
                name: format!("t{k}"),
                material: 0,
                vertices: vec![o, o + a, o + a + b, o + b],
                triangles: vec![[0, 1, 2], [0, 2, 3]],
            });
        }
    }
    scene
}

fn run(scene: &Scene) -> (Mesh, Solution) {
    let mesh = Mesh::new(scene);
    let solution = solve(scene, &mesh, &mut (), &Cancel::new());
    (mesh, solution)
}

#[test]
fn a_closed_box_of_triangles_converges_to_e_over_one_minus_rho() {
    for (shadows, mesh) in [(0, "fixed"), (4, "fixed"), (4, "adaptive")] {
        let scene = cube([true; 6], 1.0, 0.5, shadows, mesh);
        let (mesh_, solution) = run(&scene);
        let tris = &mesh_.triangles;
        assert_eq!(tris.patch_count(), 12);
        let elements = &solution.receiver_radiosity[mesh_.receiver_count()..];
        assert_eq!(elements.len(), tris.element_count());
        for (e, b) in elements.iter().enumerate() {
            for c in b.to_array() {
                assert!((c - 2.0).abs() < 2e-3, "{mesh}, {shadows} rays: element {e} at {c}, not 2");
            }
        }
    }
}

#[test]
fn a_closed_box_of_triangles_and_parallelograms_converges_to_e_over_one_minus_rho() {
    // Light crosses between the two kinds both ways.
    let scene = cube([true, false, true, false, false, true], 1.0, 0.5, 4, "fixed");
    let (mesh, solution) = run(&scene);
    for (e, b) in solution.receiver_radiosity[mesh.receiver_count()..].iter().enumerate() {
        assert!((b.x - 2.0).abs() < 2e-3, "triangle element {e}: {}", b.x);
    }
    for (p, b) in solution.radiosity.iter().enumerate() {
        assert!((b.x - 2.0).abs() < 2e-3, "parallelogram patch {p}: {}", b.x);
    }
}

/// A unit square lamp 1 above a floor, and between them a triangle wider than both: no
/// floor point sees the lamp, and a floor without it gets the light of Lambert's form
/// factor from a point under a square's centre (Howell's catalogue, B-3, a differential area
/// parallel to a rectangle over its corner, for the four quarters: for a square of side
/// a at height h, F = (4/pi) q atan(q), q = x / sqrt(1 + x^2), x = a / (2h)).
#[test]
fn a_triangle_between_a_lamp_and_a_floor_casts_its_shadow() {
    let script = String::from(
        "gn_material lamp radiosity reflect {0 0 0} emission {1 1 1}\n\
             gn_material floor radiosity reflect {0.5 0.5 0.5} emission {0 0 0}\n\
             gn_model lamp recsurface {{-0.5 -0.5 1} {-0.5 0.5 1} {0.5 -0.5 1}} material lamp\n\
             gn_model floor recsurface {{-0.01 -0.01 0} {0.01 -0.01 0} {-0.01 0.01 0}} material floor\n\
             gn_camera c eye {0 -3 0.5} lookat {0 0 0.5} up {0 0 1} shadows 4\n\
             gn_render c maxshots 1 mesh fixed\n",
    );
    for occluded in [false, true] {
        let mut scene = Scene::from_script(&script, &Limits::default()).expect("a valid scene");
        if occluded {
            // Facing down (its front to the floor), at height 0.5, covering the lamp's shadow cone.
            let (a, b, c) = (DVec3::new(-3.0, -3.0, 0.5), DVec3::new(-3.0, 6.0, 0.5), DVec3::new(6.0, -3.0, 0.5));
            scene.meshes.push(TriangleMesh {
                name: "shade".into(),
                material: 1,
                vertices: vec![a, b, c],
                triangles: vec![[0, 1, 2]],
            });
        }
        let (_, solution) = run(&scene);
        let floor = solution.radiosity[1].x;
        let x: f64 = 0.5;
        let q = x / (1.0 + x * x).sqrt();
        let f = 2.0 / std::f64::consts::PI * q * q.atan() * 2.0;
        let expected = if occluded { 0.0 } else { 0.5 * f };
        assert!((floor - expected).abs() < 2e-3 * f, "occluded {occluded}: floor {floor}, expected {expected}");
    }
}

/// The cube's six inward faces as `n` x `n` squares of two triangles each, one mesh a
/// face, with a small far side surface outside (a scene needs one).
fn tessellated_cube(n: u32, mesh: &str, shadows: u8) -> Scene {
    let script = format!(
        "gn_material m radiosity reflect {{0.5 0.5 0.5}} emission {{1 1 1}}\n\
         gn_model away recsurface {{{{0 0 -0.01}} {{0 1 -0.01}} {{1 0 -0.01}}}} material m\n\
         gn_camera c eye {{0.5 0.5 0.5}} lookat {{0.5 0.5 0}} up {{0 1 0}} shadows {shadows}\n\
         gn_render c threshold 0.0001 mesh {mesh}\n"
    );
    let mut scene = Scene::from_script(&script, &Limits::default()).expect("a valid scene");
    scene.meshes.extend(cube_faces(n, [0; 6]));
    scene
}

/// The unit cube's six inward faces as `n` x `n` squares of two triangles each, one mesh
/// a face (floor z = 0 first), face k of material `materials[k]`.
pub(crate) fn cube_faces(n: u32, materials: [usize; 6]) -> Vec<TriangleMesh> {
    let faces: [([f64; 3], [f64; 3], [f64; 3]); 6] = [
        ([0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]),
        ([0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]),
        ([0.0, 0.0, 0.0], [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
        ([0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ([0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]),
        ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, 1.0, 0.0]),
    ];
    let mut meshes = Vec::new();
    for (k, (o, a, b)) in faces.iter().enumerate() {
        let (o, a, b) = (DVec3::from_array(*o), DVec3::from_array(*a), DVec3::from_array(*b));
        meshes.push(grid(&format!("face{k}"), materials[k], o, a, b, n));
    }
    meshes
}

#[test]
fn a_closed_box_of_many_small_triangles_shooting_in_groups_converges_to_e_over_one_minus_rho() {
    let scene = tessellated_cube(16, "adaptive", 0);
    let (mesh, solution) = run(&scene);
    let tris = &mesh.triangles;
    let elements = &solution.receiver_radiosity[mesh.receiver_count()..];
    let worst = elements.iter().map(|b| (b.x - 2.0).abs()).fold(0.0, f64::max);
    let mean = elements.iter().map(|b| b.x).sum::<f64>() / elements.len() as f64;
    assert!(
        tris.group_count() * 10 < tris.patch_count(),
        "{} groups of {} patches",
        tris.group_count(),
        tris.patch_count()
    );
    assert!((mean - 2.0).abs() < 0.01, "mean {mean}");
    assert!(worst < 0.04, "worst element {worst} off");
}

#[test]
fn the_triangles_split_no_deeper_than_the_budget_allows() {
    let mut scene = tessellated_cube(16, "adaptive", 0);
    let unbounded = Mesh::new(&scene).triangles.element_count() as u64;
    scene.solve.budget = 4000;
    let bounded = Mesh::new(&scene).triangles.element_count() as u64;
    assert!(unbounded > 4000, "the cube splits into {unbounded} elements");
    assert!(bounded <= 4000, "{bounded} elements over a budget of 4000");
}

/// A closed box of triangles standing on a floor of triangles, its bottom face coplanar
/// with and touching the floor, under a lamp: the floor under the box and the box's
/// bottom get no light (the touching faces hide each other), the floor beside it does.
#[test]
fn a_box_of_triangles_standing_on_a_floor_of_triangles_darkens_what_it_touches() {
    let script = "gn_material lamp radiosity reflect {0 0 0} emission {1 1 1}\n\
                  gn_material grey radiosity reflect {0.5 0.5 0.5} emission {0 0 0}\n\
                  gn_model lamp polygon {{-0.5 -0.5 2} {-0.5 0.5 2} {0.5 0.5 2} {0.5 -0.5 2}} material lamp\n\
                  gn_camera c eye {0 -3 1} lookat {0 0 0} up {0 0 1} shadows 4\n\
                  gn_render c threshold 0.001 mesh fixed\n";
    let mut scene = Scene::from_script(script, &Limits::default()).expect("a valid scene");
    let v = DVec3::new;
    scene.meshes.push(grid("floor", 1, v(-2.0, -2.0, 0.0), v(4.0, 0.0, 0.0), v(0.0, 4.0, 0.0), 20));
    // The box [-0.5, 0.5]^2 x [0, 0.6], its faces out (the bottom's front down, on the floor).
    let (lo, hi) = (v(-0.5, -0.5, 0.0), v(0.5, 0.5, 0.6));
    let faces = [
        (lo, v(0.0, 1.0, 0.0), v(1.0, 0.0, 0.0)),                  // bottom, -z
        (v(lo.x, lo.y, hi.z), v(1.0, 0.0, 0.0), v(0.0, 1.0, 0.0)), // top, +z
        (lo, v(1.0, 0.0, 0.0), v(0.0, 0.0, 0.6)),                  // y = -0.5, -y
        (v(lo.x, hi.y, lo.z), v(0.0, 0.0, 0.6), v(1.0, 0.0, 0.0)), // y = 0.5, +y
        (lo, v(0.0, 0.0, 0.6), v(0.0, 1.0, 0.0)),                  // x = -0.5, -x
        (v(hi.x, lo.y, lo.z), v(0.0, 1.0, 0.0), v(0.0, 0.0, 0.6)), // x = 0.5, +x
    ];
    for (k, (o, a, b)) in faces.into_iter().enumerate() {
        scene.meshes.push(grid(&format!("box{k}"), 1, o, a, b, 5));
    }
    let mesh = Mesh::new(&scene);
    let solution = solve(&scene, &mesh, &mut (), &Cancel::new());
    let tris = &mesh.triangles;
    let elements = &solution.receiver_radiosity[mesh.receiver_count()..];
    let range = |m: usize| tris.first_patch[m] as usize..tris.first_patch[m + 1] as usize;
    let (mut under, mut beside) = (0, 0);
    for p in range(1) {
        let x = tris.element_center[tris.elements(p).start];
        let b = elements[tris.elements(p).start].x;
        if x.x.abs().max(x.y.abs()) < 0.45 {
            assert_eq!(b, 0.0, "floor at {x} under the box");
            under += 1;
        } else if x.x.abs().max(x.y.abs()) > 0.6 && x.x.abs().max(x.y.abs()) < 1.5 {
            assert!(b > 0.0, "floor at {x} beside the box");
            beside += 1;
        }
    }
    for p in range(2) {
        assert_eq!(elements[tris.elements(p).start].x, 0.0, "the box's bottom");
    }
    let top: f64 = range(3).map(|p| elements[tris.elements(p).start].x).sum();
    assert!(under > 0 && beside > 0 && top > 0.0);
}
