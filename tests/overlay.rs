//! The mesh overlay (`mesh.png`, `gnrad render --mesh`): its lines against where a known
//! mesh's edges project, the adaptive mesh's refinement seen in it, and the command line.

mod common;

use std::convert::Infallible;

use common::solve::scene;
use gnrad::pipeline::{Pipeline, Rendered};
use gnrad::render::overlay::{draw, wireframe, Edge, Wireframe};
use gnrad::render::{decode_png, Backlog, Image};
use gnrad::scene::Scene;
use gnrad::solve::Cancel;

/// A lit square from (-1, -1) to (1, 1) facing a camera 2 away with a 90 degree field of
/// view: the view spans [-2, 2] each way, so in a 64 x 64 image world x (or y) lands on
/// image column 32 (1 + x / 2) (the camera's right is +x, its up +y).
fn square(options: &str) -> Scene {
    scene(&format!(
        "gn_material m radiosity reflect 0.5 0.5 0.5 emission 0.5 0.5 0.5\n\
         gn_model front recsurface {{{{-1 -1 0}} {{1 -1 0}} {{-1 1 0}}}} subdivide 4 4 {options} material m\n\
         gn_camera c eye 0 0 2 lookat 0 0 0 fov 90 size 64 64 samples 1\n\
         gn_render c threshold 0.01 mesh fixed\n"
    ))
}

/// The image column (or row, counted from the bottom) where world x (or y) projects.
fn projected(x: f64) -> u32 {
    (32.0 * (1.0 + x / 2.0)).round() as u32
}

/// Runs `scene` through the pipeline, as the command line and the service do.
fn rendered(scene: &Scene) -> (Pipeline<'_>, Rendered) {
    let pipeline = Pipeline::new(scene);
    let pool = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
    let sink = |_: u64, _: Image| Ok::<(), Infallible>(());
    let rendered = pool.install(|| pipeline.render(Backlog::Skip, sink, &mut (), &Cancel::new())).ok().unwrap();
    (pipeline, rendered)
}

/// The wireframe of a run's solver mesh, at the camera's size.
fn solver_wireframe(pipeline: &Pipeline, rendered: &Rendered) -> Wireframe {
    let product = pipeline.product(rendered);
    wireframe(product.scene, product.solver_mesh, product.image.width, product.image.height)
}

/// Whether pixel (x, y) is on a line of a square whose edges (world coordinates, outline
/// included, the same set along x and y and symmetric about 0) are `edges`: an edge
/// projecting to the pixel boundary c marks the pixels just before it (column c - 1, or
/// row c - 1: rows count from the top, and the set is symmetric), across the square.
fn on_lines(edges: &[f64], x: u32, y: u32) -> bool {
    let inside = projected(-1.0)..projected(1.0);
    let on = |c: u32| edges.iter().any(|&e| projected(e) == c + 1);
    (on(x) && inside.contains(&y)) || (on(y) && inside.contains(&x))
}

/// Columns and rows inside the square's interior (its outline's pixels left out) whose
/// every pixel across the square passes `edge`.
fn full_lines(wires: &Wireframe, edge: impl Fn(Edge) -> bool) -> [usize; 2] {
    let across = projected(-1.0)..projected(1.0);
    let interior = projected(-1.0)..projected(1.0) - 1;
    let columns = interior.clone().filter(|&c| across.clone().all(|y| edge(wires.at(c, y)))).count();
    let rows = interior.filter(|&r| across.clone().all(|x| edge(wires.at(x, r)))).count();
    [columns, rows]
}

#[test]
fn a_fixed_4x4_square_shows_three_interior_patch_lines_each_way_and_nothing_inside_its_patches() {
    let scene = square("");
    let (pipeline, rendered) = rendered(&scene);
    assert!(rendered.solver_mesh.is_none(), "mesh fixed solves on the display mesh");
    let wires = solver_wireframe(&pipeline, &rendered);
    let outline_and_patches = [-1.0, -0.5, 0.0, 0.5, 1.0];
    for y in 0..64 {
        for x in 0..64 {
            let want = if on_lines(&outline_and_patches, x, y) { Edge::Patch } else { Edge::None };
            assert_eq!(wires.at(x, y), want, "pixel ({x}, {y})");
        }
    }
    let lines = full_lines(&wires, |e| e == Edge::Patch);
    assert_eq!(lines, [3, 3]);
    let count = wires.edges.iter().filter(|e| **e != Edge::None).count();
    println!("fixed 4 x 4 square, 64 x 64: {lines:?} interior lines (columns, rows), {count} line pixels");

    // Drawn: exactly the line pixels change.
    let overlay = draw(&rendered.image, &wires);
    for (k, (a, b)) in overlay.pixels.iter().zip(&rendered.image.pixels).enumerate() {
        assert_eq!(a != b, wires.edges[k] != Edge::None, "pixel {k}");
    }
}

#[test]
fn a_fixed_square_with_elements_shows_element_lines_between_stronger_patch_lines() {
    let scene = square("elements 2 2");
    let (pipeline, rendered) = rendered(&scene);
    let wires = solver_wireframe(&pipeline, &rendered);
    let patches = [-1.0, -0.5, 0.0, 0.5, 1.0];
    let elements = [-0.75, -0.25, 0.25, 0.75];
    for y in 0..64 {
        for x in 0..64 {
            let want = if on_lines(&patches, x, y) {
                Edge::Patch
            } else if on_lines(&elements, x, y) {
                Edge::Element
            } else {
                Edge::None
            };
            assert_eq!(wires.at(x, y), want, "pixel ({x}, {y})");
        }
    }
    let patch_lines = full_lines(&wires, |e| e == Edge::Patch);
    // Element lines are crossed by patch lines, which win where they meet.
    let all_lines = full_lines(&wires, |e| e != Edge::None);
    let element_lines = [all_lines[0] - patch_lines[0], all_lines[1] - patch_lines[1]];
    assert_eq!((patch_lines, element_lines), ([3, 3], [4, 4]));
    println!("fixed 4 x 4 square, elements 2 2: {patch_lines:?} patch lines, {element_lines:?} element lines");

    // The square is uniformly lit: a patch line's pixel is further from it than an
    // element line's.
    let overlay = draw(&rendered.image, &wires);
    let centre = |x: u32, y: u32| rendered.image.pixel(x, y);
    let distance =
        |a: [u8; 3], b: [u8; 3]| a.iter().zip(b).map(|(p, q)| (i32::from(*p) - i32::from(q)).abs()).sum::<i32>();
    let (patch, element) = ((23, 21), (19, 21));
    assert_eq!((wires.at(patch.0, patch.1), wires.at(element.0, element.1)), (Edge::Patch, Edge::Element));
    let d_patch = distance(overlay.pixel(patch.0, patch.1), centre(patch.0, patch.1));
    let d_element = distance(overlay.pixel(element.0, element.1), centre(element.0, element.1));
    assert!(d_patch > d_element && d_element > 0, "patch line {d_patch}, element line {d_element}");
}

/// A floor 2 x 2 seen from straight above, lit by a small lamp just beyond its x = 0
/// edge near its z = 0 corner (out of the camera's view): the light falls off steeply
/// there and is nearly even at the far corner. The camera's right is -x and its up +z,
/// so the lamp's corner of the floor is the image's lower right.
const LAMP_IN_A_CORNER: &str = "\
gn_material floor radiosity reflect 0.6 0.6 0.6 shade gouraud
gn_material lamp radiosity reflect 0 0 0 emission 40 40 40
gn_model floor recsurface {{0 0 0} {0 0 2} {2 0 0}} subdivide 8 8 material floor
gn_model lamp recsurface {{-0.4 0.3 0.2} {-0.2 0.3 0.2} {-0.4 0.3 0.4}} material lamp
gn_camera top eye 1 3 1 lookat 1 0 1 up 0 0 1 fov 40 size 256 256 samples 1
gn_render top threshold 0.001 mesh adaptive
";

#[test]
fn the_adaptive_mesh_shows_more_lines_where_the_solver_refined() {
    let scene = scene(LAMP_IN_A_CORNER);
    let (pipeline, rendered) = rendered(&scene);
    let solver = rendered.solver_mesh.as_ref().expect("mesh adaptive keeps the solver's mesh");
    // The floor's plan is 3 x 3 patches (s along z, t along x); the solver refined the
    // lamp's corner patch further than the far corner's.
    let plan = solver.plan.as_ref().unwrap();
    assert_eq!(plan.patches[0], [3, 3]);
    let level = |i: u32, j: u32| solver.surfaces[solver.piece_patch(0, i, j).0].piece.level;
    let (near_level, far_level) = (level(0, 0), level(2, 2));
    assert!(near_level > far_level, "levels: near {near_level}, far {far_level}");

    // Floor point (x, z) in the image: 3 above it with a 40 degree view, a world unit is
    // 128 / (3 tan 20) pixels; the image's right is -x and its up +z.
    let scale = 128.0 / (3.0 * 20f64.to_radians().tan());
    let pixel = |x: f64, z: f64| ((128.0 + (1.0 - x) * scale) as u32, (128.0 - (z - 1.0) * scale) as u32);
    // The middle of a plan patch (each is 2/3 a side), 4 pixels inside its edges.
    let region = |i: u32, j: u32| {
        let (z0, x0) = (f64::from(i) * 2.0 / 3.0, f64::from(j) * 2.0 / 3.0);
        let (a, b) = (pixel(x0 + 2.0 / 3.0, z0 + 2.0 / 3.0), pixel(x0, z0));
        (a.0 + 4..b.0 - 4, a.1 + 4..b.1 - 4)
    };
    let wires = solver_wireframe(&pipeline, &rendered);
    let lines = |(xs, ys): (std::ops::Range<u32>, std::ops::Range<u32>)| {
        let pixels = ys.len() * xs.len();
        let on = ys.flat_map(|y| xs.clone().map(move |x| (x, y))).filter(|&(x, y)| wires.at(x, y) != Edge::None);
        (on.count(), pixels)
    };
    let (near, near_pixels) = lines(region(0, 0));
    let (far, far_pixels) = lines(region(2, 2));
    assert_eq!(near_pixels, far_pixels);
    println!(
        "lamp in a corner, 256 x 256: the lamp's corner patch (level {near_level}) {near} line pixels of \
         {near_pixels}, the far corner's (level {far_level}) {far}"
    );
    // Each level doubles the element lines a side: at least 1.5 times the line pixels a
    // level (a little less than double where lines cross).
    let want = 1.5f64.powi(i32::from(near_level - far_level));
    assert!(near as f64 > want * far as f64 && far > 0, "near {near}, far {far}, want {want} times");
}

#[test]
fn render_with_mesh_writes_the_overlay_as_a_png_beside_the_image() {
    let dir = std::env::temp_dir().join(format!("gnrad-overlay-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let script = dir.join("lamp.gn");
    std::fs::write(&script, LAMP_IN_A_CORNER.replace("size 256 256", "size 64 48")).unwrap();
    let gnrad = |mesh: &std::path::Path| {
        std::process::Command::new(env!("CARGO_BIN_EXE_gnrad"))
            .arg("render")
            .arg(&script)
            .arg("-o")
            .arg(dir.join("lamp.png"))
            .arg("--mesh")
            .arg(mesh)
            .arg("--threads")
            .arg("2")
            .output()
            .unwrap()
    };
    let mesh = dir.join("lamp-mesh.png");
    let out = gnrad(&mesh);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(stdout.contains(&format!("and {}", mesh.display())), "{stdout}");
    let image = decode_png(&std::fs::read(dir.join("lamp.png")).unwrap()).unwrap();
    let overlay = decode_png(&std::fs::read(&mesh).unwrap()).unwrap();
    assert_eq!((overlay.width, overlay.height), (64, 48));
    let changed = overlay.pixels.iter().zip(&image.pixels).filter(|(a, b)| a != b).count();
    assert!(changed > 100 && changed < overlay.pixels.len(), "{changed} of {} pixels changed", overlay.pixels.len());

    // A name that is not an image, or in a directory that does not exist, is refused
    // before the solve, and nothing is written.
    let _ = std::fs::remove_file(dir.join("lamp.png"));
    let bad = gnrad(&dir.join("lamp-mesh.jpg"));
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("end it in .png or .ppm"), "{bad:?}");
    let missing = gnrad(&dir.join("no-such-dir").join("mesh.png"));
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("is not a directory"), "{missing:?}");
    assert!(!dir.join("lamp.png").exists());
    std::fs::remove_dir_all(&dir).unwrap();
}
