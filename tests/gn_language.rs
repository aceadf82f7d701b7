//! What Gn scripts may say, and that equivalent spellings mean the same scene.

mod common;

use common::solve::{load, shipped_scenes, BASE};
use gnrad::scene::{Limits, MeshMode, Scene, Shade, SolveSettings};

/// The scene a script describes, as the language gives it (no test defaults).
fn parsed(src: &str) -> Scene {
    Scene::from_script(src, &Limits::default()).unwrap_or_else(|e| panic!("script refused: {e:?}"))
}

/// `BASE` with its floor as 2 x 3 patches, so that a swapped pair of counts shows.
fn room() -> String {
    let floor = "subdivide 2 2 material white";
    assert!(BASE.contains(floor));
    BASE.replace(floor, "subdivide 2 3 material white")
}

#[test]
fn dashes_braces_and_bare_numbers_are_equivalent() {
    let spelled = "\
gn_material white radiosity -reflect {0.5 0.5 0.5}
gn_material lamp radiosity -emission {1 1 1} -reflect 0 0 0
gn_model floor recsurface {0 0 0} {0 0 1} {1 0 0} -material white -subdivide {2 3}
gn_model light recsurface 0 1 0  1 1 0  0 1 1 material lamp
gn_camera cam -lookat {0.5 0.5 0} -eye {0.5 0.5 -2}
gn_render cam
";
    assert_eq!(parsed(&room()), parsed(spelled));
}

#[test]
fn variables_semicolons_continuations_and_comments() {
    let src = "\
# a comment line
set n 2 ;# a trailing comment
set grey {0.5 0.5 0.5}
gn_material white radiosity reflect $grey; gn_material lamp radiosity \\
    reflect 0 0 0 emission 1 1 1
gn_model floor recsurface {{0 0 0} {0 0 1} {1 0 0}} subdivide $n ${n}3 material white
gn_model light recsurface {{0 1 0} {1 1 0} {0 1 1}} material \"lamp\"
gn_camera cam eye 0.5 0.5 -2 lookat 0.5 0.5 0
gn_render cam
";
    let s = parsed(src);
    assert_eq!(s.surfaces[0].subdivide, [2, 23]);
    assert_eq!(s.materials, parsed(&room()).materials);
}

#[test]
fn defaults_are_as_documented() {
    let s = parsed(&room());
    assert_eq!(s.materials[0].shade, Shade::Flat);
    assert_eq!(s.surfaces[1].subdivide, [1, 1]);
    let c = &s.camera;
    assert_eq!(
        (c.fov_deg, c.width, c.height, c.iteration, c.add_ambient, c.samples, c.exposure),
        (50.0, 256, 256, 0, false, 2, 1.0)
    );
    assert_eq!(c.output, "cam.png");
    assert_eq!(s.solve.threshold, 0.1);
    assert_eq!(s.solve.max_shots, None);
    assert_eq!(s.solve.shadow_rays, 4);
    assert_eq!((s.solve.mesh, s.solve.tolerance, s.solve.budget), (MeshMode::Adaptive, 0.5, 2_000_000));
    assert_eq!(SolveSettings::DEFAULT_TOLERANCE, 0.5);
    assert_eq!(Limits::default().max_elements, 2_000_000);
}

#[test]
fn mesh_tolerance_and_budget_reach_the_solve_settings() {
    let render = |options: &str| parsed(&room().replace("gn_render cam", &format!("gn_render cam {options}"))).solve;
    for form in ["mesh fixed", "-mesh fixed", "mesh {fixed}"] {
        assert_eq!(render(form).mesh, MeshMode::Fixed, "{form}");
    }
    let s = render("mesh adaptive tolerance 0.2 budget 300");
    assert_eq!((s.mesh, s.tolerance, s.budget), (MeshMode::Adaptive, 0.2, 300));
    let s = render("-budget 7 -tolerance 1e-3");
    assert_eq!((s.mesh, s.tolerance, s.budget), (MeshMode::Adaptive, 0.001, 7));
    // The bounds: a tolerance of 1 and a budget of 1 are allowed.
    let s = render("tolerance 1 budget 1");
    assert_eq!((s.tolerance, s.budget), (1.0, 1));
    // `mesh fixed` keeps the other settings.
    let s = render("threshold 0.01 maxshots 9 overshoot 1.2 mesh fixed");
    assert_eq!((s.threshold, s.max_shots, s.relaxation, s.mesh), (0.01, Some(9), 1.2, MeshMode::Fixed));
}

#[test]
fn camera_options_reach_the_scene() {
    let src = room().replace(
        "gn_camera cam eye 0.5 0.5 -2 lookat 0.5 0.5 0",
        "gn_camera cam eye 0 0 0 view 0 0 2 up 0 2 0 fov 30 size 64 32 output a.ppm iteration 40 addambient shadows 1 samples 3 exposure 2",
    );
    let s = parsed(&(src + "\n").replace("gn_render cam", "gn_render cam threshold 0.01 maxshots 99"));
    let c = &s.camera;
    assert_eq!(c.forward, glam::DVec3::Z);
    assert_eq!(c.up, glam::DVec3::Y);
    assert_eq!(
        (c.fov_deg, c.width, c.height, c.output.as_str(), c.iteration, c.add_ambient),
        (30.0, 64, 32, "a.ppm", 40, true)
    );
    assert_eq!(
        (s.solve.shadow_rays, c.samples, c.exposure, s.solve.threshold, s.solve.max_shots),
        (1, 3, 2.0, 0.01, Some(99))
    );
}

#[test]
fn declarations_may_come_in_any_order() {
    let reordered: String = room().lines().rev().map(|l| format!("{l}\n")).collect();
    let (a, b) = (parsed(&room()), parsed(&reordered));
    assert_eq!(a.camera, b.camera);
    assert_eq!(a.patch_count(), b.patch_count());
}

#[test]
fn the_shipped_scenes_are_valid() {
    let paths = shipped_scenes();
    assert!(!paths.is_empty(), "scenes/ holds scenes");
    for path in paths {
        load(&path);
    }
}
