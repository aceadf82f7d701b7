//! Substructuring end to end: the `elements`, `receivers` and `overshoot` options, the
//! limits counting elements, the mesh's element numbering, element-resolution images and
//! frames, and (ignored: minutes) the 30k room against the plain solve.

mod common;

use common::solve::{base_with_line, cornell, errors, mesh_and_solve, scene, Receivers, BASE};
use glam::DVec3;
use gnrad::mesh::Mesh;
use gnrad::pipeline::FrameObserver;
use gnrad::render::{self, Renderer};
use gnrad::scene::{Limits, MeshMode, Scene};
use gnrad::solve::{Cancel, SolveConfig, Solver};

/// `BASE` with its floor's patches split into 3 x 4 elements: 2 x 2 x 12 elements and the
/// light, 49 in all.
fn base() -> String {
    let floor = "subdivide 2 2 material white";
    assert!(BASE.contains(floor));
    BASE.replace(floor, "subdivide 2 2 elements 3 4 material white")
}

/// The first error refusing `src`: (line, column, message, help).
fn error(src: &str, limits: &Limits) -> (usize, usize, String, Option<String>) {
    errors(src, limits).swap_remove(0)
}

#[test]
fn elements_parse_in_every_form_and_count() {
    for form in ["elements 3 4", "elements {3 4}", "-elements 3 4"] {
        let src = base_with_line(
            3,
            &format!("gn_model floor recsurface {{{{0 0 0}} {{0 0 1}} {{1 0 0}}}} subdivide 2 2 {form} material white"),
        );
        let s = scene(&src);
        assert_eq!(s.surfaces[0].elements, Some([3, 4]), "{form}");
        assert_eq!(s.surfaces[1].elements, None);
        assert_eq!(s.patch_count(), 5);
        assert_eq!(s.element_count(), 2 * 2 * 12 + 1);
        assert!(!s.surfaces[0].vertex_receivers);
    }
    let s = scene(&base().replace("elements 3 4", "elements 3 4 receivers vertices"));
    assert!(s.surfaces[0].vertex_receivers);
    let s = scene(&base().replace("gn_render cam", "gn_render cam overshoot 1.3"));
    assert_eq!(s.solve.relaxation, 1.3);
    assert_eq!(scene(&base()).solve.relaxation, 1.0);
    // Unparsed by the fixed-mesh helper: the solver's own mesh overshoots by default.
    let own = Scene::from_script(&base(), &Limits::default()).unwrap();
    assert_eq!((own.solve.mesh, own.solve.relaxation), (MeshMode::Adaptive, 1.2));
    let fixed =
        Scene::from_script(&base().replace("gn_render cam", "gn_render cam mesh fixed"), &Limits::default()).unwrap();
    assert_eq!((fixed.solve.mesh, fixed.solve.relaxation), (MeshMode::Fixed, 1.0));
}

#[test]
fn element_errors_point_at_the_option() {
    let limits = Limits::default();
    // (script, line, the text the error must start at, message)
    let cases: &[(String, usize, &str, &str)] = &[
        (base().replace("elements 3 4", "elements 0 4"), 3, "0 4", "elements must be at least 1 1"),
        (base().replace("elements 3 4", "elements 3"), 3, "material", "expected a whole number, found `material`"),
        (base().replace("elements 3 4", "elements 3 x"), 3, "x", "expected a whole number, found `x`"),
        (base().replace("elements 3 4", "elements 3 4 receivers corners"), 3, "corners", "unknown receivers `corners`"),
        (
            base().replace("subdivide 2 2 elements 3 4", "subdivide 2 2 receivers vertices"),
            3,
            "vertices",
            "`receivers` applies to elements",
        ),
        (base().replace("elements 3 4", "elements 1 300000000"), 3, "1 300000000", "subdivide x elements is at most"),
        (base().replace("gn_render cam", "gn_render cam overshoot 2.5"), 6, "2.5", "overshoot is a factor"),
        (base().replace("gn_render cam", "gn_render cam overshoot 0.5"), 6, "0.5", "overshoot is a factor"),
    ];
    for (src, line, at, message) in cases {
        let (l, c, m, _) = error(src, &limits);
        assert!(m.contains(message), "{message:?}: got {m:?}");
        let text = src.lines().nth(line - 1).unwrap();
        let column = text.rfind(at).unwrap() + 1;
        assert_eq!((l, c), (*line, column), "{message:?} at {l}:{c}");
    }
    let (_, _, _, help) = error(&base().replace("elements 3 4", "elements 3 4 receivers vertice"), &limits);
    assert_eq!(help.as_deref(), Some("did you mean `vertices`?"));
    let (_, _, _, help) = error(&base().replace("elements 3 4", "element 3 4"), &limits);
    assert_eq!(help.as_deref(), Some("did you mean `elements`?"));
}

#[test]
fn the_patch_limit_counts_elements_before_anything_is_allocated() {
    // 2 x 2 patches of 3 x 4 elements and the light: 49 elements, 5 patches. The floor
    // alone passes a limit of 40.
    let limits = Limits { max_patches: 40, ..Limits::default() };
    let (line, column, message, help) = error(&base(), &limits);
    let floor = base().lines().nth(2).unwrap().to_string();
    assert_eq!((line, column), (3, floor.find("3 4").unwrap() + 1), "the error points at `elements`");
    assert!(message.contains("49 elements (5 patches), over the limit of 40"), "{message}");
    assert!(help.is_some_and(|h| h.contains("counts elements")));
    assert!(Scene::from_script(&base(), &Limits { max_patches: 49, ..Limits::default() }).is_ok());
    // A hostile split is refused at once (no allocation: this would be 10^14 elements).
    let start = std::time::Instant::now();
    let (_, _, message, _) = error(&base().replace("elements 3 4", "elements 10000000 10000000"), &Limits::default());
    assert!(message.contains("at most") || message.contains("over the limit"), "{message}");
    assert!(start.elapsed().as_secs_f64() < 1.0);
    let (_, _, message, _) = error(&base().replace("elements 3 4", "elements 1000 1000"), &Limits::default());
    assert!(message.contains("over the limit of 1000000"), "{message}");
}

#[test]
fn the_mesh_numbers_elements_patch_by_patch_and_receivers_by_rows() {
    for kind in [Receivers::Centres, Receivers::Vertices] {
        let s = scene(&base().replace("elements 3 4", &kind.elements([3, 4])));
        let mesh = Mesh::new(&s);
        let sm = &mesh.surfaces[0];
        assert_eq!(sm.element_grid(), (6, 8), "{kind:?}");
        assert_eq!(mesh.element_count(), 49, "{kind:?}");
        let vertices = kind == Receivers::Vertices;
        assert_eq!(sm.receiver_grid(), if vertices { (7, 9) } else { (6, 8) }, "{kind:?}");
        assert_eq!(mesh.receiver_count(), sm.receiver_count() + 1, "{kind:?}");
        let mut seen = vec![false; sm.element_count()];
        for j in 0..8 {
            for i in 0..6 {
                let e = sm.element(i, j);
                let (pi, pj) = (i / 3, j / 4);
                let first = sm.patch_first_element((pj * 2 + pi) as usize);
                assert!((first..first + 12).contains(&e), "{kind:?}: element ({i}, {j}) in patch ({pi}, {pj})");
                assert!(!seen[e], "{kind:?}: element ({i}, {j}) numbered twice");
                seen[e] = true;
                // The element's centre lies in it.
                let (s, t) = ((f64::from(i) + 0.5) / 6.0, (f64::from(j) + 0.5) / 8.0);
                assert_eq!(sm.element_at(s, t), (i, j), "{kind:?}");
            }
        }
        // Receivers inside the surface, on its edges moved just inside.
        let (cols, rows) = sm.receiver_grid();
        for j in 0..rows {
            for i in 0..cols {
                let (s, t) = (sm.receiver_s(i), sm.receiver_t(j));
                assert!(s > 0.0 && s < 1.0 && t > 0.0 && t < 1.0, "{kind:?}: receiver ({i}, {j}) at ({s}, {t})");
            }
        }
    }
}

/// A lit floor of 2 x 2 patches of 8 x 8 elements with a sharp shadow, flat or Gouraud,
/// received as `kind` says.
fn shadowed(shade: &str, kind: Receivers) -> Scene {
    let elements = kind.elements([8, 8]);
    scene(&format!(
        "gn_material floor radiosity reflect 0.6 0.6 0.6 shade {shade}\n\
         gn_material black radiosity reflect 0 0 0\n\
         gn_material lamp radiosity reflect 0 0 0 emission 5 5 5\n\
         gn_model floor recsurface {{{{0 0 0}} {{0 0 1}} {{1 0 0}}}} subdivide 2 2 {elements} material floor\n\
         gn_model plate recsurface {{{{0.3 0.5 -1}} {{0.3 0.5 2}} {{2 0.5 -1}}}} material black\n\
         gn_model lamp recsurface {{{{0.45 1 0.45}} {{0.55 1 0.45}} {{0.45 1 0.55}}}} material lamp\n\
         gn_camera cam eye 0.5 2 0.5 lookat 0.5 0 0.5 up 0 0 1 fov 40 size 64 64 samples 1 iteration 1\n\
         gn_render cam threshold 0.001 maxshots 1\n"
    ))
}

#[test]
fn images_show_element_resolution() {
    // Patch resolution is 2 x 2 on the floor; per receiver, 16 x 16 elements: the image
    // of the receiver values has far more distinct shades than the per-patch image.
    for kind in [Receivers::Centres, Receivers::Vertices] {
        for shade in ["flat", "gouraud"] {
            let s = shadowed(shade, kind);
            let (mesh, solution) = mesh_and_solve(&s);
            let renderer = Renderer::new(&s, &mesh);
            let coarse = renderer.render(&solution.radiosity, None);
            let fine = renderer.render(&solution.receiver_radiosity, None);
            let distinct = |img: &render::Image| {
                let mut v: Vec<[u8; 3]> = img.pixels.clone();
                v.sort_unstable();
                v.dedup();
                v.len()
            };
            let (c, f) = (distinct(&coarse), distinct(&fine));
            assert!(f >= 2 * c, "{kind:?} {shade}: {c} shades per patch, {f} per receiver");
        }
    }
}

#[test]
fn flat_shows_elements_and_gouraud_interpolates_element_vertices() {
    let s = shadowed("flat", Receivers::Centres);
    let mesh = Mesh::new(&s);
    let sm = &mesh.surfaces[0];
    let values: Vec<DVec3> = (0..mesh.receiver_count()).map(|k| DVec3::splat(k as f64)).collect();
    let shading = render::Shading::new(&s, &mesh, &values);
    // Flat: constant inside an element, the element's own receiver.
    let (cols, _) = sm.receiver_grid();
    for (i, j) in [(0u32, 0u32), (5, 7), (15, 15)] {
        let want = values[sm.first_receiver as usize + (j * cols + i) as usize];
        for (fs, ft) in [(0.1, 0.1), (0.5, 0.5), (0.9, 0.2)] {
            let (u, t) = ((f64::from(i) + fs) / 16.0, (f64::from(j) + ft) / 16.0);
            assert_eq!(shading.flat(0, u, t), want);
        }
    }
    // Vertex receivers: Gouraud takes the receivers' values at the element vertices.
    let s = shadowed("gouraud", Receivers::Vertices);
    let mesh = Mesh::new(&s);
    let sm = &mesh.surfaces[0];
    let values: Vec<DVec3> = (0..mesh.receiver_count()).map(|k| DVec3::splat((k * k) as f64)).collect();
    let shading = render::Shading::new(&s, &mesh, &values);
    let (cols, _) = sm.receiver_grid();
    for (i, j) in [(1u32, 1u32), (8, 3), (15, 16)] {
        let want = values[sm.first_receiver as usize + (j * cols + i) as usize];
        let got = shading.at(0, f64::from(i) / 16.0, f64::from(j) / 16.0);
        assert!((got - want).length() <= 1e-9 * want.length().max(1.0), "({i}, {j}): {got} vs {want}");
    }
}

#[test]
fn iteration_frames_show_elements_as_they_come() {
    let mut s = shadowed("gouraud", Receivers::Centres);
    s.solve.max_shots = Some(3);
    let mesh = Mesh::new(&s);
    let renderer = Renderer::new(&s, &mesh);
    let mut frames = Vec::new();
    let mut observer = FrameObserver::new(&renderer, Some((32, 32)), |shots, image| frames.push((shots, image)));
    let solution = Solver::new(&s, &mesh).run(&SolveConfig::from_scene(&s), &mut observer, &Cancel::new());
    assert_eq!(solution.stats.shots, 3);
    assert_eq!(frames.iter().map(|(n, _)| *n).collect::<Vec<_>>(), [1, 2, 3]);
    // The last frame is the final image, at element resolution.
    let last = &frames[2].1;
    assert_eq!(last, &renderer.render(&solution.receiver_radiosity, Some((32, 32))));
}

#[test]
fn surfaces_with_and_without_elements_mix() {
    // The Cornell box with elements on some walls only: the solve converges and its
    // plain walls match a fully plain solve closely.
    let mut plain = scene(&cornell(4));
    plain.solve.threshold = 1e-3;
    let mut mixed = plain.clone();
    for (k, surface) in mixed.surfaces.iter_mut().enumerate() {
        if k % 2 == 0 && surface.subdivide == [4, 4] {
            surface.elements = Some([4, 4]);
        }
    }
    assert!(mixed.surfaces.iter().any(|s| s.elements.is_some()) && mixed.surfaces.iter().any(|s| s.elements.is_none()));
    let ((pm, a), (mm, b)) = (mesh_and_solve(&plain), mesh_and_solve(&mixed));
    let mean = |mesh: &Mesh, r: &[DVec3]| -> f64 {
        (0..mesh.patch_count()).map(|p| mesh.patch_area[p] * r[p].element_sum()).sum::<f64>()
            / mesh.patch_area.iter().sum::<f64>()
    };
    let (x, y) = (mean(&pm, &a.radiosity), mean(&mm, &b.radiosity));
    assert!((x - y).abs() <= 0.03 * x, "room mean {x} plain vs {y} mixed");
    assert_eq!(b.receiver_radiosity.len(), mm.receiver_count());
}
