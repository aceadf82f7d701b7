//! Rendering: image files, the display mapping against a closed-form radiosity, every
//! scene in `scenes/`, and intermediate frames.

mod common;

use common::solve::{corner_parallel, load, scene, shipped_scene, shipped_scenes};
use glam::DVec3;
use gnrad::mesh::Mesh;
use gnrad::pipeline::FrameObserver;
use gnrad::render::frames::Frames;
use gnrad::render::{self, display, encode_png, frame_name, read_ppm, write_ppm, Image, Renderer};
use gnrad::solve::{solve, Cancel, SolveConfig, Solver};

/// A small lit room: a flat floor and a Gouraud back wall under a lamp, frames every 3
/// shots, 10 shots in all.
const ROOM: &str = "\
gn_material white radiosity reflect 0.7 0.7 0.7 shade gouraud
gn_material floor radiosity reflect 0.5 0.4 0.3
gn_material lamp radiosity reflect 0 0 0 emission 8 8 8
gn_model floor recsurface {{0 0 0} {0 0 1} {1 0 0}} subdivide 6 6 material floor
gn_model back recsurface {{0 0 1} {0 1 1} {1 0 1}} subdivide 6 6 material white
gn_model lamp recsurface {{0.4 0.99 0.4} {0.6 0.99 0.4} {0.4 0.99 0.6}} material lamp
gn_camera cam eye 0.5 0.6 -1.2 lookat 0.5 0.4 0.5 fov 50 size 40 30 samples 2 iteration 3 output room.png
gn_render cam threshold 0.01 maxshots 10
";

#[test]
fn png_and_ppm_of_one_render_decode_to_the_same_pixels() {
    let scene = scene(ROOM);
    let mesh = Mesh::new(&scene);
    let solution = solve(&scene, &mesh, &mut (), &Cancel::new());
    let image = render::render(&scene, &mesh, &solution.radiosity, None);
    assert_eq!((image.width, image.height), (40, 30));
    assert!(image.pixels.iter().any(|p| p.iter().any(|c| *c > 20)), "the render is black");

    let mut ppm = Vec::new();
    write_ppm(&image, &mut ppm).unwrap();
    let from_ppm = read_ppm(&ppm).unwrap();
    assert_eq!(from_ppm, image);

    let png = encode_png(&image).unwrap();
    let decoded = render::decode_png(&png).unwrap();
    assert_eq!((decoded.width, decoded.height), (40, 30));
    assert_eq!(decoded.pixels, from_ppm.pixels);

    // Frames' faster PNG: the same pixels.
    let fast = render::encode_png_fast(&image).unwrap();
    assert_eq!(render::decode_png(&fast).unwrap().pixels, image.pixels);
}

#[test]
fn twopatch_centre_pixel_shows_the_closed_form_radiosity() {
    let scene = scene(&shipped_scene("twopatch.gn"));
    let mesh = Mesh::new(&scene);
    let solution = solve(&scene, &mesh, &mut (), &Cancel::new());
    let image = render::render(&scene, &mesh, &solution.radiosity, None);
    // The unit emitter seen from the receiver's centre is four 0.5 x 0.5 corner rectangles.
    let f = 4.0 * corner_parallel(0.5, 0.5, 1.0);
    // (Midpoint quadrature of cos^2 / (pi r^2) over the square agrees: 0.2394565.)
    assert!((f - 0.239_456_5).abs() < 1e-6, "F = {f}");
    // Reflectance x emission x F.
    let expected = 0.5 * f;
    // The display mapping, written out: exposure 1, clamp, sRGB, round(255 x).
    let v = (expected * scene.camera.exposure).clamp(0.0, 1.0);
    let srgb = if v <= 0.0031308 { 12.92 * v } else { 1.055 * v.powf(1.0 / 2.4) - 0.055 };
    let code = (255.0 * srgb).round() as i32;
    assert_eq!(code, i32::from(display::channel_to_byte(expected)));
    let (cx, cy) = (scene.camera.width / 2, scene.camera.height / 2);
    for c in image.pixel(cx, cy) {
        assert!((i32::from(c) - code).abs() <= 1, "centre pixel {c}, expected {code}");
    }
}

#[test]
fn every_scene_parses_solves_and_renders() {
    let paths = shipped_scenes();
    assert!(paths.len() >= 15, "{} scenes", paths.len());
    for path in &paths {
        let mut scene = load(path);
        // A few shots exercise every step of a solve and of a render.
        scene.solve.max_shots = Some(scene.solve.max_shots.map_or(20, |m| m.min(20)));
        let mesh = Mesh::new(&scene);
        let solution = solve(&scene, &mesh, &mut (), &Cancel::new());
        let image = render::render(&scene, &mesh, &solution.radiosity, Some((48, 48)));
        assert_eq!(image.pixels.len(), 48 * 48);
        let lit = image.pixels.iter().filter(|p| p.iter().any(|c| *c > 0)).count();
        assert!(lit > 48 * 48 / 10, "{}: only {lit} pixels are not black", path.display());
        render::Format::from_name(&scene.camera.output).unwrap();
    }
}

#[test]
fn plan_rendered_frames_equal_ray_cast_frames_for_every_scene() {
    let paths = shipped_scenes();
    let (mut flat, mut gouraud) = (0, 0);
    for path in &paths {
        let mut scene = load(path);
        scene.solve.max_shots = Some(20);
        let mesh = Mesh::new(&scene);
        let renderer = Renderer::new(&scene, &mesh);
        let solution = solve(&scene, &mesh, &mut (), &Cancel::new());
        let frames = Frames::new(&renderer, Some((48, 40)));
        assert!(frames.plan().is_some(), "{}", path.display());
        assert_eq!(
            frames.render(&solution.receiver_radiosity),
            renderer.render(&solution.receiver_radiosity, Some((48, 40))),
            "{}",
            path.display()
        );
        for m in &scene.materials {
            match m.shade {
                gnrad::scene::Shade::Gouraud => gouraud += 1,
                gnrad::scene::Shade::Flat => flat += 1,
            }
        }
    }
    assert!(flat > 0 && gouraud > 0, "the scenes shade both ways");
}

#[test]
fn intermediate_frames_come_every_iteration_shots() {
    let scene = scene(ROOM);
    let mesh = Mesh::new(&scene);
    let renderer = Renderer::new(&scene, &mesh);
    let mut frames: Vec<(u64, Image)> = Vec::new();
    let mut observer = FrameObserver::new(&renderer, Some((16, 12)), |shots, image| frames.push((shots, image)));
    let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut observer, &Cancel::new());
    assert_eq!(solution.stats.shots, 10);
    let shots: Vec<u64> = frames.iter().map(|(s, _)| *s).collect();
    assert_eq!(shots, [3, 6, 9]);
    assert!(frames.iter().all(|(_, img)| (img.width, img.height) == (16, 12)));
    // Without `addambient`, the frames brighten as the solve goes on (no pixel darkens).
    for pair in frames.windows(2) {
        assert!(pair[0].1.pixels.iter().zip(&pair[1].1.pixels).all(|(a, b)| a.iter().zip(b).all(|(x, y)| x <= y)));
    }
    let names: Vec<String> = shots.iter().map(|s| frame_name(&scene.camera.output, *s)).collect();
    assert_eq!(names, ["room.3.png", "room.6.png", "room.9.png"]);
}

#[test]
fn ambient_frames_are_brighter_early_on() {
    let first_frame = |add_ambient: bool| {
        let mut scene = scene(ROOM);
        scene.camera.add_ambient = add_ambient;
        let mesh = Mesh::new(&scene);
        let renderer = Renderer::new(&scene, &mesh);
        let mut frames = Vec::new();
        Solver::new(&scene, &mesh).run(
            &SolveConfig::from_scene(&scene),
            &mut FrameObserver::new(&renderer, None, |_, image| frames.push(image)),
            &Cancel::new(),
        );
        frames.swap_remove(0)
    };
    let sum = |img: &Image| img.pixels.iter().flatten().map(|c| u64::from(*c)).sum::<u64>();
    assert!(sum(&first_frame(true)) > sum(&first_frame(false)));
}

/// The command line: the output is written where `-o` says, frames go to `--frames` with
/// the shot number before the extension.
#[test]
fn render_command_writes_the_image_and_named_frames() {
    let dir = std::env::temp_dir().join(format!("gnrad-render-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let script = dir.join("room.gn");
    std::fs::write(&script, ROOM).unwrap();
    let out = dir.join("final.ppm");
    let frames = dir.join("frames");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_gnrad"))
        .arg("render")
        .arg(&script)
        .arg("-o")
        .arg(&out)
        .arg("--frames")
        .arg(&frames)
        .arg("--threads")
        .arg("2")
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let image = read_ppm(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!((image.width, image.height), (40, 30));
    let mut names: Vec<String> =
        std::fs::read_dir(&frames).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort();
    assert_eq!(names, ["final.3.ppm", "final.6.ppm", "final.9.ppm"]);
    // The last frame (shot 9) is close to, but not, the final image (shot 10).
    let last = read_ppm(&std::fs::read(frames.join("final.9.ppm")).unwrap()).unwrap();
    assert_eq!((last.width, last.height), (40, 30));

    // One frame a shot: every one is written (the command line skips none unless told).
    let every = std::fs::read_to_string(&script).unwrap().replace("iteration 3", "iteration 1");
    std::fs::write(&script, every).unwrap();
    let all = dir.join("all");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_gnrad"))
        .arg("render")
        .arg(&script)
        .arg("-o")
        .arg(dir.join("final.png"))
        .arg("--frames")
        .arg(&all)
        .output()
        .unwrap();
    assert!(status.status.success(), "{}", String::from_utf8_lossy(&status.stderr));
    let mut names: Vec<String> =
        std::fs::read_dir(&all).unwrap().map(|e| e.unwrap().file_name().to_string_lossy().into_owned()).collect();
    names.sort_by_key(|n| n.split('.').nth(1).and_then(|k| k.parse::<u64>().ok()));
    let want: Vec<String> = (1..=10).map(|k| format!("final.{k}.png")).collect();
    assert_eq!(names, want);

    // An output name without a known output type is refused before solving.
    let bad = std::process::Command::new(env!("CARGO_BIN_EXE_gnrad"))
        .arg("render")
        .arg(&script)
        .arg("-o")
        .arg(dir.join("final.jpg"))
        .output()
        .unwrap();
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("end it in .png, .ppm or .json"));
    // So is one in a directory that does not exist.
    let missing = std::process::Command::new(env!("CARGO_BIN_EXE_gnrad"))
        .arg("render")
        .arg(&script)
        .arg("-o")
        .arg(dir.join("no-such-dir").join("final.png"))
        .output()
        .unwrap();
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("is not a directory"));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn flat_shading_is_constant_over_a_patch_in_the_image() {
    // Looking straight down at a 2 x 2 flat floor: each quadrant of the image is one colour.
    let src = "\
gn_material m radiosity reflect 0.5 0.5 0.5 emission 0.1 0.2 0.3
gn_model floor recsurface {{0 0 0} {1 0 0} {0 1 0}} subdivide 2 2 material m
gn_camera top eye 0.5 0.5 1 lookat 0.5 0.5 0 fov 40 size 20 20 samples 1
gn_render top
";
    let scene = scene(src);
    let mesh = Mesh::new(&scene);
    let radiosity: Vec<DVec3> = (0..4).map(|p| DVec3::splat(0.1 + 0.2 * p as f64)).collect();
    let image = render::render(&scene, &mesh, &radiosity, None);
    // fov 40 from height 1 sees [0.136, 0.864]: all inside the floor.
    for (x, y) in [(2, 2), (8, 8), (2, 8), (8, 2)] {
        assert_eq!(image.pixel(x, y), image.pixel(2, 2), "top-left quadrant");
    }
    let quadrants = [image.pixel(2, 2), image.pixel(17, 2), image.pixel(2, 17), image.pixel(17, 17)];
    for (i, a) in quadrants.iter().enumerate() {
        for b in &quadrants[i + 1..] {
            assert_ne!(a, b);
        }
    }
}
