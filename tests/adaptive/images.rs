//! What a user sees: surface means that do not depend on the hand layout of a surface's
//! elements, and a coarse Cornell room's image against a fine fixed mesh's.

use gnrad::render::Image;

use crate::common::solve::shipped_scene;
use crate::{render_with, run, scene, shadowed_floor, solved, worst, worst_relative};

/// Hand layouts of the floor's elements, as different as a user's guesses.
const LAYOUTS: [&str; 3] = ["subdivide 2 2 elements 2 2", "subdivide 3 1 elements 1 5", "subdivide 1 1 elements 3 3"];

/// The floor under the plate's shadow, meshed by three hand layouts of its elements,
/// solved on the solver's own mesh (which starts from them): the floor's and the wall's
/// mean radiosity (the plate is black) within 5% of the first layout's. As the user meshed them (`mesh
/// fixed`) the same layouts are over 10% apart (20%), so the agreement is the refinement's.
#[test]
fn hand_layouts_of_a_surface_solve_adaptively_to_the_same_means() {
    for mode in ["tolerance 0.05", "mesh fixed"] {
        let runs: Vec<_> = LAYOUTS
            .iter()
            .map(|floor| solved(&scene(&shadowed_floor(floor, &format!("threshold 0.001 {mode}")))))
            .collect();
        let apart = worst(runs[1..].iter().map(|r| worst_relative(&r.means[1..], &runs[0].means[1..])));
        let elements: Vec<_> = runs.iter().map(|r| (r.start, r.elements)).collect();
        println!("layouts, {mode:?}: elements {elements:?}, surface means apart by at most {apart:.2e}");
        for run in &runs {
            assert!(run.means[1].min_element() > 0.0 && run.means[3].min_element() > 0.0, "{mode:?}: unlit");
        }
        if mode != "mesh fixed" {
            // One refinement, a level above each layout, brings them within 5% of each other
            // (from 20% as written); within 1% would take the deeper refinement that
            // docs/limitations.md describes.
            assert!(apart < 0.05, "the layouts' means are {:.2}% apart", 100.0 * apart);
        } else {
            assert!(apart > 0.10, "the fixed layouts are only {:.2}% apart: the scene tests nothing", 100.0 * apart);
        }
    }
}

/// `src` with every surface's `subdivide` options replaced by `mesh` (`U V`, and any
/// options that follow, such as `elements`).
fn meshed(src: &str, mesh: &str) -> String {
    let lines = src.lines().map(|line| match line.split_once(" subdivide ") {
        Some((head, tail)) => {
            let rest: Vec<&str> = tail.split_whitespace().skip(2).collect();
            format!("{head} subdivide {mesh} {}", rest.join(" "))
        }
        None => line.to_string(),
    });
    lines.collect::<Vec<_>>().join("\n") + "\n"
}

/// Per pixel, the luminance (Rec. 709) of the linear colour an image's sRGB bytes show.
fn luminance(image: &Image) -> Vec<f64> {
    let linear = |c: u8| {
        let v = f64::from(c) / 255.0;
        if v <= 0.04045 {
            v / 12.92
        } else {
            ((v + 0.055) / 1.055).powf(2.4)
        }
    };
    image.pixels.iter().map(|p| 0.2126 * linear(p[0]) + 0.7152 * linear(p[1]) + 0.0722 * linear(p[2])).collect()
}

/// The mean and the 99th percentile of the per-pixel luminance difference between
/// `image` and `reference`, relative to the reference's mean luminance.
fn image_difference(image: &Image, reference: &Image) -> (f64, f64) {
    let (a, b) = (luminance(image), luminance(reference));
    assert_eq!(a.len(), b.len());
    let mean = b.iter().sum::<f64>() / b.len() as f64;
    let mut d: Vec<f64> = a.iter().zip(&b).map(|(x, y)| (x - y).abs() / mean).collect();
    d.sort_by(f64::total_cmp);
    let p99 = d[(d.len() * 99).div_ceil(100) - 1];
    (d.iter().sum::<f64>() / d.len() as f64, p99)
}

/// `scenes/cornell.gn` with every surface at `mesh`, rendered 128 x 128 with `options`.
fn cornell_image(mesh: &str, options: &str) -> (Image, usize) {
    let mut scene = scene(&render_with(&meshed(&shipped_scene("cornell.gn"), mesh), options));
    (scene.camera.width, scene.camera.height) = (128, 128);
    let run = run(&scene);
    (run.image, run.elements)
}

/// The Cornell room written coarse (`subdivide 4 4` everywhere), rendered by the
/// default mode, against the same room as fine as 32 x 32 patches a surface would be:
/// 8 x 8 patches of 4 x 4 elements with `mesh fixed` (its 32 x 32 receivers a surface;
/// it renders within 0.4% mean and 4.1% p99 of `subdivide 32 32`, which takes 25 s:
/// `a_coarse_cornell_room_renders_near_the_fine_fixed_mesh`). The per-pixel luminance
/// difference relative to the mean luminance: its mean and 99th percentile (measured
/// 1.95% and 14.8%) under 2.5% and 18.5%.
#[test]
fn a_coarse_cornell_room_renders_near_a_fine_fixed_mesh() {
    let (coarse, elements) = cornell_image("4 4", "");
    let (fine, fine_elements) = cornell_image("8 8 elements 4 4", "mesh fixed");
    let (mean, p99) = image_difference(&coarse, &fine);
    println!(
        "Cornell room at subdivide 4 4 ({elements} elements) against 8 x 8 patches of 4 x 4 elements fixed \
         ({fine_elements}): luminance difference mean {:.2}%, p99 {:.2}% of the mean luminance",
        100.0 * mean,
        100.0 * p99
    );
    assert!(mean < 0.025 && p99 < 0.185, "mean {mean:.4}, p99 {p99:.4}");
}

/// [`a_coarse_cornell_room_renders_near_a_fine_fixed_mesh`] against the issue's
/// reference itself, `subdivide 32 32` everywhere with `mesh fixed` (16,384 patches, all
/// shooting: about 25 s on two cores): measured 2.19% and 17.8%, held under 2.8% and 22%.
#[test]
#[ignore = "25 s: the reference solves 16,384 patches, every one shooting"]
fn a_coarse_cornell_room_renders_near_the_fine_fixed_mesh() {
    let (coarse, elements) = cornell_image("4 4", "");
    let (fine, _) = cornell_image("32 32", "mesh fixed");
    let (mean, p99) = image_difference(&coarse, &fine);
    println!(
        "Cornell room at subdivide 4 4 ({elements} elements) against subdivide 32 32 fixed: luminance difference \
         mean {:.2}%, p99 {:.2}% of the mean luminance",
        100.0 * mean,
        100.0 * p99
    );
    assert!(mean < 0.028 && p99 < 0.22, "mean {mean:.4}, p99 {p99:.4}");
}
