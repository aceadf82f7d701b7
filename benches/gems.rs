//! gnrad against the classic radiosity programs on their own scene: the test room of the
//! Graphics Gems II progressive radiosity program (`benches/scenes/README.md`). Prints
//! figures; on a shared machine compare ratios within one run (each timed solve is the
//! best of `--runs`, default 3).
//!
//!     cargo bench --bench gems                    # elements, frames, scaling (minutes)
//!     cargo bench --bench gems -- elements        # the rooms re-expressed with elements
//!     cargo bench --bench gems -- given           # the 2k and 10k rooms as given (plain)
//!     cargo bench --bench gems -- given-all       # ... and the 30k and 100k (an hour)
//!     cargo bench --bench gems -- agreement       # 30k with elements vs plain 30k (minutes)
//!     cargo bench --bench gems -- frames          # what progress and frames cost a solve
//!     cargo bench --bench gems -- memory          # peak memory per element, 100k elements
//!     cargo bench --bench gems -- reference       # recompute the fine reference (40 min)
//!
//! Accuracy is measured against the fine reference, `scenes/gems-room-100k.reference.json`:
//! per surface, the area-weighted mean radiosity (mean of R, G, B); the figure is the
//! largest relative difference over the surfaces that get any light.

use std::collections::HashMap;
use std::time::Instant;

use glam::DVec3;
use gnrad::mesh::Mesh;
use gnrad::render::{FrameObserver, Renderer};
use gnrad::scene::{Limits, Scene};
use gnrad::solve::{Cancel, Observer, Progress, Solution, SolveConfig, Solver};

const SCENES: &str = "benches/scenes";

/// The reference programs, measured on a machine like ours (`scenes/README.md`).
const REFERENCES: &[(&str, u64, f64)] = &[
    ("Graphics Gems II PR, 41 patches", 1_900, 0.21),
    ("Graphics Gems II PR, 164 patches", 7_600, 1.3),
    ("Graphics Gems II PR, 164 patches", 30_400, 4.0),
    ("hierarchical Galerkin (RenderPark)", 4_718, 0.26),
    ("hierarchical Galerkin (RenderPark)", 15_786, 1.9),
];

fn load(name: &str) -> Scene {
    let src = std::fs::read_to_string(format!("{SCENES}/{name}")).expect("run from the crate root");
    scene_from(&src)
}

fn scene_from(src: &str) -> Scene {
    Scene::from_script(src, &Limits { max_patches: 1_000_000, ..Limits::default() }).expect("a valid benchmark scene")
}

/// Per surface name, the mean radiosity (mean over R, G, B) of a solution.
fn surface_means(scene: &Scene, mesh: &Mesh, radiosity: &[DVec3]) -> Vec<(String, f64)> {
    scene
        .surfaces
        .iter()
        .zip(&mesh.surfaces)
        .map(|(s, sm)| {
            let range = sm.first_patch as usize..sm.first_patch as usize + sm.patch_count();
            let area: f64 = range.clone().map(|p| mesh.patch_area[p]).sum();
            let sum: f64 = range.map(|p| mesh.patch_area[p] * radiosity[p].element_sum() / 3.0).sum();
            (s.name.clone(), sum / area)
        })
        .collect()
}

/// The reference's per-surface means, if the file is there.
fn reference() -> Option<HashMap<String, f64>> {
    let text = std::fs::read_to_string(format!("{SCENES}/gems-room-100k.reference.json")).ok()?;
    let json: serde_json::Value = serde_json::from_str(&text).ok()?;
    let mut out = HashMap::new();
    for s in json.get("surfaces")?.as_array()? {
        let name = s.get("name")?.as_str()?.to_string();
        let mean: Vec<f64> = s.get("mean")?.as_array()?.iter().filter_map(serde_json::Value::as_f64).collect();
        out.insert(name, mean.iter().sum::<f64>() / mean.len().max(1) as f64);
    }
    Some(out)
}

/// The largest relative difference of `means` from `against`, and where.
fn worst(means: &[(String, f64)], against: &HashMap<String, f64>) -> (f64, String) {
    means
        .iter()
        .filter_map(|(name, m)| {
            let r = *against.get(name)?;
            (r > 0.0).then(|| ((m - r).abs() / r, name.clone()))
        })
        .fold((0.0, String::new()), |a, b| if b.0 > a.0 { b } else { a })
}

struct Run {
    patches: usize,
    elements: usize,
    solution: Solution,
    means: Vec<(String, f64)>,
}

/// Solves `scene` `runs` times; keeps the fastest.
fn solve(scene: &Scene, runs: usize) -> Run {
    let mesh = Mesh::new(scene);
    let config = SolveConfig::from_scene(scene);
    let mut best: Option<Solution> = None;
    for _ in 0..runs.max(1) {
        let s = Solver::new(scene, &mesh).run(&config, &mut (), &Cancel::new());
        if best.as_ref().is_none_or(|b| s.stats.seconds < b.stats.seconds) {
            best = Some(s);
        }
    }
    let solution = best.expect("at least one run");
    let means = surface_means(scene, &mesh, &solution.radiosity);
    Run { patches: mesh.patch_count(), elements: mesh.element_count(), solution, means }
}

fn accuracy(run: &Run, reference: &Option<HashMap<String, f64>>) -> String {
    match reference {
        Some(r) => {
            let (w, name) = worst(&run.means, r);
            let without: HashMap<String, f64> =
                r.iter().filter(|(k, _)| *k != "short_c").map(|(k, v)| (k.clone(), *v)).collect();
            let (w2, _) = worst(&run.means, &without);
            format!("worst {:5.2}% ({name}), {:4.2}% without short_c", 100.0 * w, 100.0 * w2)
        }
        None => "no reference file".to_string(),
    }
}

/// The reference programs' figures nearest in element count, as ratios to `seconds`.
fn versus(elements: usize, seconds: f64) -> String {
    let mut parts = Vec::new();
    for (name, e, s) in REFERENCES {
        let ratio = *e as f64 / elements as f64;
        if (0.5..=2.0).contains(&ratio) {
            parts.push(format!("{:.1}x faster than {name} ({e} elements, {s} s)", s / seconds));
        }
    }
    parts.join("; ")
}

fn elements(runs: usize, reference: &Option<HashMap<String, f64>>) -> Vec<(usize, f64)> {
    println!("== The rooms re-expressed with elements (patches shoot, elements receive)");
    let mut points = Vec::new();
    for name in [
        "gems-room-2k-e4.gn",
        "gems-room-10k-e4.gn",
        "gems-room-30k-e8.gn",
        "gems-room-30k-e4.gn",
        "gems-room-100k-e16.gn",
        "gems-room-100k-e8.gn",
    ] {
        let scene = load(name);
        let run = solve(&scene, runs);
        let st = &run.solution.stats;
        println!(
            "elements/{name:24} {:5} patches {:6} elements {:6} shots {:7.3} s  {}",
            run.patches,
            run.elements,
            st.shots,
            st.seconds,
            accuracy(&run, reference)
        );
        let vs = versus(run.elements, st.seconds);
        if !vs.is_empty() {
            println!("    {vs}");
        }
        points.push((run.elements, st.seconds));
    }
    points
}

/// How time grows with the element count: the slope of log(time) over log(elements).
fn scaling(points: &[(usize, f64)]) {
    let n = points.len() as f64;
    if points.len() < 2 {
        return;
    }
    let xs: Vec<f64> = points.iter().map(|(e, _)| (*e as f64).ln()).collect();
    let ys: Vec<f64> = points.iter().map(|(_, s)| s.ln()).collect();
    let (mx, my) = (xs.iter().sum::<f64>() / n, ys.iter().sum::<f64>() / n);
    let slope = xs.iter().zip(&ys).map(|(x, y)| (x - mx) * (y - my)).sum::<f64>()
        / xs.iter().map(|x| (x - mx) * (x - mx)).sum::<f64>();
    println!("scaling: time grows as elements^{slope:.2} over these rooms");
}

fn given(runs: usize, all: bool, reference: &Option<HashMap<String, f64>>) {
    println!("== The rooms as given (one element per patch, receivers at patch centres)");
    let mut names = vec!["gems-room-2k.gn", "gems-room-10k.gn"];
    if all {
        names.extend(["gems-room-30k.gn", "gems-room-100k.gn"]);
    }
    for name in names {
        for overshoot in [1.0, 1.2] {
            let mut scene = load(name);
            scene.solve.relaxation = overshoot;
            let run = solve(&scene, if name.contains("2k") { runs } else { 1 });
            let st = &run.solution.stats;
            println!(
                "given/{name:20} overshoot {overshoot}: {:6} patches {:7} shots {:8.3} s  {}",
                run.patches,
                st.shots,
                st.seconds,
                accuracy(&run, reference)
            );
        }
    }
}

/// The 30k room with elements against the plain solve at the same element resolution
/// (every element a patch).
fn agreement() {
    println!("== 30k with elements against the plain solve at the same element resolution");
    let name = "gems-room-30k-e8.gn";
    let src = std::fs::read_to_string(format!("{SCENES}/{name}")).expect("run from the crate root");
    let with = scene_from(&src);
    let mut plain = with.clone();
    for s in &mut plain.surfaces {
        if let Some([m, n]) = s.elements.take() {
            s.subdivide = [s.subdivide[0] * m, s.subdivide[1] * n];
        }
    }
    let a = solve(&with, 1);
    let b = solve(&plain, 1);
    let against: HashMap<String, f64> = b.means.iter().cloned().collect();
    let (w, surface) = worst(&a.means, &against);
    let others: HashMap<String, f64> =
        against.iter().filter(|(k, _)| *k != "short_c").map(|(k, v)| (k.clone(), *v)).collect();
    let (w2, _) = worst(&a.means, &others);
    println!(
        "agreement/{name}: elements {} patches {:.2} s, plain {} patches {:.2} s ({} shots): worst {:.2}% ({surface}), {:.2}% without short_c",
        a.patches,
        a.solution.stats.seconds,
        b.patches,
        b.solution.stats.seconds,
        b.solution.stats.shots,
        100.0 * w,
        100.0 * w2
    );
    for ((name, x), (_, y)) in a.means.iter().zip(&b.means) {
        if *y > 0.0 {
            println!("    {name:12} elements {x:.5} plain {y:.5} {:+.2}%", 100.0 * (x - y) / y);
        }
    }
}

/// An observer like the command line's: a progress line built on every shot.
struct Reporting {
    lines: usize,
    last: String,
}

impl Observer for Reporting {
    fn progress(&mut self, p: &Progress) {
        self.last = format!("shots {}, unshot {:.5}", p.shots, p.unshot_fraction);
        self.lines += 1;
    }
}

/// Takes what a frame would show, every snapshot (as the service and the CLI do before
/// they render).
struct Copying {
    values: usize,
}

impl Observer for Copying {
    fn snapshot(&mut self, _shots: u64, solver: &Solver) {
        self.values += gnrad::render::frames::displayed_radiosity(solver, false).len();
    }
}

fn frames(runs: usize) {
    println!("== What progress reports and intermediate frames cost a solve (30k elements)");
    let scene = load("gems-room-30k-e8.gn");
    let mesh = Mesh::new(&scene);
    let renderer = Renderer::new(&scene, &mesh);
    let base = SolveConfig::from_scene(&scene);
    let every = 100;
    let time = |config: &SolveConfig, observer: &mut dyn Observer| {
        (0..runs.max(1))
            .map(|_| Solver::new(&scene, &mesh).run(config, observer, &Cancel::new()).stats.seconds)
            .fold(f64::INFINITY, f64::min)
    };
    let plain = time(&base, &mut ());
    let reporting = time(&base, &mut Reporting { lines: 0, last: String::new() });
    let snap = SolveConfig { snapshot_every: every, ..base.clone() };
    let copying = time(&snap, &mut Copying { values: 0 });
    let mut frames_seen = 0usize;
    let mut observer = FrameObserver::new(&renderer, Some((64, 64)), |_, _| frames_seen += 1);
    let rendering = time(&snap, &mut observer);
    println!("frames/none                {plain:7.3} s");
    println!("frames/progress every shot {reporting:7.3} s  ({:+.1}%)", 100.0 * (reporting / plain - 1.0));
    println!("frames/snapshot every {every}  {copying:7.3} s  ({:+.1}%)", 100.0 * (copying / plain - 1.0));
    println!(
        "frames/64x64 frame every {every} {rendering:7.3} s  ({:+.1}%, rendering on the solving thread)",
        100.0 * (rendering / plain - 1.0)
    );
}

/// The process's peak resident memory (VmHWM), bytes.
fn peak_memory() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

fn memory() {
    println!("== Peak memory of a solve, 100k elements (run first: the peak only grows)");
    let before = peak_memory();
    let scene = load("gems-room-100k-e8.gn");
    let mesh = Mesh::new(&scene);
    let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
    let after = peak_memory();
    match (before, after) {
        (Some(b), Some(a)) => println!(
            "memory/gems-room-100k-e8: {} elements, {} receivers: peak grew by {:.1} MB, {:.0} bytes per element ({} shots)",
            mesh.element_count(),
            mesh.receiver_count(),
            (a - b) as f64 / 1e6,
            (a - b) as f64 / mesh.element_count() as f64,
            solution.stats.shots
        ),
        _ => println!("memory: /proc/self/status not readable here"),
    }
}

fn recompute_reference() {
    println!("== Recomputing the fine reference: the 100k room as given, threshold 1e-4");
    let mut scene = load("gems-room-100k.gn");
    scene.solve.threshold = 1e-4;
    scene.solve.relaxation = 1.0;
    let start = Instant::now();
    let run = solve(&scene, 1);
    let mesh = Mesh::new(&scene);
    let surfaces: Vec<serde_json::Value> = scene
        .surfaces
        .iter()
        .zip(&mesh.surfaces)
        .map(|(s, sm)| {
            let range = sm.first_patch as usize..sm.first_patch as usize + sm.patch_count();
            let area: f64 = range.clone().map(|p| mesh.patch_area[p]).sum();
            let mean = range.fold(DVec3::ZERO, |acc, p| acc + run.solution.radiosity[p] * mesh.patch_area[p]) / area;
            serde_json::json!({ "name": s.name, "mean": mean.to_array() })
        })
        .collect();
    let json = serde_json::json!({
        "scene": "gems-room-100k.gn",
        "threshold": 1e-4,
        "overshoot": 1.0,
        "note": "Per-surface mean radiosity (area-weighted over patches, RGB) of the 100k room solved as given (99,254 patches, shadows 4) to threshold 1e-4 by classic progressive refinement; recompute with `cargo bench --bench gems -- reference`.",
        "shots": run.solution.stats.shots,
        "seconds": (run.solution.stats.seconds * 10.0).round() / 10.0,
        "surfaces": surfaces,
    });
    let path = format!("{SCENES}/gems-room-100k.reference.json");
    match serde_json::to_string_pretty(&json).map(|text| std::fs::write(&path, text + "\n")) {
        Ok(Ok(())) => println!("reference: wrote {path} in {:.0} s", start.elapsed().as_secs_f64()),
        other => println!("reference: could not write {path}: {other:?}"),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let runs =
        args.iter().position(|a| a == "--runs").and_then(|i| args.get(i + 1)).and_then(|n| n.parse().ok()).unwrap_or(3);
    let filter: Vec<&String> = args.iter().filter(|a| !a.starts_with("--") && a.parse::<usize>().is_err()).collect();
    let explicit = |name: &str| filter.iter().any(|f| f.as_str() == name);
    let run = |name: &str| filter.is_empty() || explicit(name);
    println!("threads: {}", rayon::current_num_threads());
    let reference = reference();
    if explicit("memory") || filter.is_empty() {
        memory();
    }
    if run("elements") {
        let points = elements(runs, &reference);
        scaling(&points);
    }
    if explicit("given") || explicit("given-all") {
        given(runs, explicit("given-all"), &reference);
    }
    if explicit("agreement") {
        agreement();
    }
    if run("frames") {
        frames(runs);
    }
    if explicit("reference") {
        recompute_reference();
    }
    for path in filter.iter().filter(|f| f.ends_with(".gn")) {
        file(path, runs, &reference);
    }
}

/// Any scene file (`cargo bench --bench gems -- path/to/room.gn`): time, and each
/// surface against the reference, to try a variant of a room.
fn file(path: &str, runs: usize, reference: &Option<HashMap<String, f64>>) {
    let src = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let run = solve(&scene_from(&src), runs);
    let st = &run.solution.stats;
    println!(
        "file/{path}: {} patches {} elements {} shots {:.3} s  {}",
        run.patches,
        run.elements,
        st.shots,
        st.seconds,
        accuracy(&run, reference)
    );
    for (name, m) in &run.means {
        if let Some(r) = reference.as_ref().and_then(|r| r.get(name)).filter(|r| **r > 0.0) {
            println!("    {name:12} {m:.5} reference {r:.5} {:+.2}%", 100.0 * (m - r) / r);
        }
    }
}
