//! gnrad against the classic radiosity programs on their own scene: the test room of the
//! Graphics Gems II progressive radiosity program (`benches/scenes/README.md`). Prints
//! figures; on a shared machine compare ratios within one run (each timed solve is the
//! best of `--runs`, default 3).
//!
//!     cargo bench --bench gems                    # memory, elements, scaling, frames (minutes)
//!     cargo bench --bench gems -- elements        # the rooms re-expressed with elements
//!     cargo bench --bench gems -- layouts         # the 2k room in other layouts of ~2k elements
//!     cargo bench --bench gems -- given           # the 2k and 10k rooms as given (plain)
//!     cargo bench --bench gems -- given-all       # ... and the 30k and 100k (an hour)
//!     cargo bench --bench gems -- agreement       # 30k with elements vs plain 30k (minutes)
//!     cargo bench --bench gems -- agreement F.gn  # any room with elements vs plain
//!     cargo bench --bench gems -- frames          # what progress and frames cost a solve
//!     cargo bench --bench gems -- frames --runs 25  # ... to a per cent or two (7 minutes)
//!     cargo bench --bench gems -- memory          # peak memory per element, 100k elements
//!     cargo bench --bench gems -- reference       # recompute the fine reference (40 min)
//!     cargo bench --bench gems -- map A.gn B.gn floor  # where two solves differ, element by element
//!     cargo bench --bench gems -- transport A.gn B.gn  # ... surface by surface, by the light's path
//!     cargo bench --bench gems -- feet            # the blocks' faces lit by the floor alone, by element size
//!
//! Accuracy is measured against the fine reference, `scenes/gems-room-100k.reference.json`:
//! per surface, the area-weighted mean radiosity (mean of R, G, B); the figure is the
//! largest relative difference over the surfaces that get any light.

use std::collections::HashMap;
use std::time::Instant;

use glam::DVec3;
use gnrad::mesh::{Mesh, Plan};
use gnrad::pipeline::{displayed_radiosity, with_frame_thread, FrameObserver};
use gnrad::render::{encode_png, encode_png_fast, Backlog, Frames, Image, Renderer};
use gnrad::scene::{Limits, Scene, SolveSettings};
use gnrad::solve::{Cancel, Observer, Progress, Refinement, Solution, SolveConfig, Solver};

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
    scene_from(&script(name))
}

/// The text of benchmark scene `name`.
fn script(name: &str) -> String {
    std::fs::read_to_string(format!("{SCENES}/{name}")).expect("run from the crate root")
}

/// The scene in file `path` (any path: the variants the modes take on the command line).
fn scene_file(path: &str) -> Scene {
    scene_from(&std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}")))
}

fn scene_from(src: &str) -> Scene {
    Scene::from_script(src, &Limits { max_patches: 1_000_000, ..Limits::default() }).expect("a valid benchmark scene")
}

/// Per surface name, the mean radiosity (mean over R, G, B) of a solution.
fn surface_means(scene: &Scene, mesh: &Mesh, radiosity: &[DVec3]) -> Vec<(String, f64)> {
    scene.surfaces.iter().enumerate().map(|(k, s)| (s.name.clone(), surface_mean(mesh, k, radiosity))).collect()
}

/// Surface `k`'s area-weighted mean radiosity, the mean of R, G and B.
fn surface_mean(mesh: &Mesh, k: usize, radiosity: &[DVec3]) -> f64 {
    mesh.surface_mean(k, radiosity).element_sum() / 3.0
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
            // A NaN mean is as wrong as can be (compared as it is, the fold would skip it).
            let error = (m - r).abs() / r;
            (r > 0.0).then(|| (if error.is_nan() { f64::INFINITY } else { error }, name.clone()))
        })
        .fold((0.0, String::new()), |a, b| if b.0 > a.0 { b } else { a })
}

struct Run {
    patches: usize,
    elements: usize,
    solution: Solution,
    means: Vec<(String, f64)>,
}

/// Solves `scene` `runs` times; keeps the fastest. With GNRAD_ADAPTIVE set, adaptively.
fn solve(scene: &Scene, runs: usize) -> Run {
    if std::env::var_os("GNRAD_ADAPTIVE").is_some() {
        return solve_adaptive(scene, runs);
    }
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
        "gems-room-2k-e4-floor5.gn",
        "gems-room-2k-slot.gn",
        "gems-room-10k-e4.gn",
        "gems-room-30k-e12.gn",
        "gems-room-30k-e8.gn",
        "gems-room-30k-e4.gn",
        "gems-room-100k-e16.gn",
        "gems-room-100k-e8.gn",
    ] {
        let scene = load(name);
        let run = solve(&scene, runs);
        let st = &run.solution.stats;
        println!(
            "elements/{name:26} {:5} patches {:6} elements {:6} shots {:7.3} s  {}",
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

/// The 2k room in layouts of about 2k elements (`layouts`), in two families. The first:
/// 2k-e4 and the floor5 room, and each with one surface, or the short block, cut
/// otherwise. The second: the slot room (2k-e4 with the slot's faces and the floor in
/// finer elements), and it with one surface, the short block's other faces or the slot's
/// faces cut otherwise. At this size a block face's mean moves by about a per cent with
/// where elements and rays fall (see docs/performance.md, Not reached): how far is what
/// this prints.
fn layouts(runs: usize, reference: &Option<HashMap<String, f64>>) {
    println!("== The 2k room in layouts of about 2k elements");
    let (e4, floor5, slot) =
        (script("gems-room-2k-e4.gn"), script("gems-room-2k-e4-floor5.gn"), script("gems-room-2k-slot.gn"));
    // A layout: the room it starts from, and per edit the `gn_model` lines it applies to
    // (by name prefix) and what it replaces there.
    type Edit = (&'static str, &'static str, &'static str);
    let uniform: [(&str, &str, &[Edit]); 9] = [
        ("2k-e4", &e4, &[]),
        ("2k-e4, floor 3 x 3 a patch", &e4, &[("floor", "elements 4 4", "elements 3 3")]),
        ("2k-e4, floor 6 x 6 a patch", &e4, &[("floor", "elements 4 4", "elements 6 6")]),
        ("2k-e4, light 3 x 3 patches", &e4, &[("light", "subdivide 2 2", "subdivide 3 3")]),
        ("floor5", &floor5, &[]),
        ("floor5, light 3 x 3 patches", &floor5, &[("light", "subdivide 2 2", "subdivide 3 3")]),
        ("floor5, ceiling 5 x 5 a patch", &floor5, &[("ceiling", "elements 4 4", "elements 5 5")]),
        ("floor5, short block 6 x 6", &floor5, &[("short_", "elements 5 5", "elements 6 6")]),
        (
            "floor5, floor 10 x 10 patches of 2 x 2",
            &floor5,
            &[("floor", "subdivide 4 4 elements 5 5", "subdivide 10 10 elements 2 2")],
        ),
    ];
    let short_faces = ["short_a", "short_b", "short_d", "short_top"].map(|f| (f, "elements 5 5", "elements 6 6"));
    let walls = ["left", "back", "right"].map(|w| (w, "elements 4 4", "elements 5 5"));
    let slotted: [(&str, &str, &[Edit]); 10] = [
        ("slot", &slot, &[]),
        ("slot, light 3 x 3 patches", &slot, &[("light", "subdivide 2 2", "subdivide 3 3")]),
        ("slot, ceiling 3 x 3 a patch", &slot, &[("ceiling", "elements 4 4", "elements 3 3")]),
        ("slot, ceiling 5 x 5 a patch", &slot, &[("ceiling", "elements 4 4", "elements 5 5")]),
        ("slot, floor 5 x 5 a patch", &slot, &[("floor", "elements 6 6", "elements 5 5")]),
        ("slot, floor 7 x 7 a patch", &slot, &[("floor", "elements 6 6", "elements 7 7")]),
        (
            "slot, floor 8 x 8 patches of 3 x 3",
            &slot,
            &[("floor", "subdivide 4 4 elements 6 6", "subdivide 8 8 elements 3 3")],
        ),
        ("slot, short block's other faces 6 x 6", &slot, &short_faces),
        ("slot, walls 5 x 5 a patch", &slot, &walls),
        (
            "slot, the slot's faces 12 across",
            &slot,
            &[("short_c", "elements 10 10", "elements 12 12"), ("tall_a", "elements 10 8", "elements 12 10")],
        ),
    ];
    for family in [&uniform[..], &slotted[..]] {
        let mut within = 0;
        for &(name, base, edits) in family {
            let src = edits.iter().fold(base.to_string(), |src, &(prefix, from, to)| relayout(&src, prefix, from, to));
            let run = solve(&scene_from(&src), runs);
            let st = &run.solution.stats;
            within += usize::from(reference.as_ref().is_some_and(|r| worst(&run.means, r).0 <= 0.01));
            println!(
                "layouts/{name:40} {:4} patches {:5} elements {:4} shots {:6.3} s  {}",
                run.patches,
                run.elements,
                st.shots,
                st.seconds,
                accuracy(&run, reference)
            );
        }
        if reference.is_some() {
            println!("layouts: {within} of {} within 1% on every surface", family.len());
        }
    }
}

/// `src` with `from` replaced by `to` in the `gn_model` lines of the surfaces whose names
/// start with `prefix` (at least one, each holding `from`).
fn relayout(src: &str, prefix: &str, from: &str, to: &str) -> String {
    let prefix = format!("gn_model {prefix}");
    let mut edited = 0;
    let lines: Vec<String> = src
        .lines()
        .map(|line| {
            if !line.starts_with(&prefix) {
                return line.to_string();
            }
            assert!(line.contains(from), "no {from:?} in {line}");
            edited += 1;
            line.replace(from, to)
        })
        .collect();
    assert!(edited > 0, "no line starts with {prefix:?}");
    lines.join("\n")
}

/// The blocks on the floor under the lamp, without the room's walls and ceiling, so that
/// the block faces' light is the floor's, undiluted: how the faces converge at their feet.
/// The 2k room's patches with its elements cut in 1, 2 and 4 each way, and only the
/// floor's or only the blocks', against the same scene with 4 times the patches and 8
/// times the elements each way (about 1.7 cm), solved to 1e-4 (itself within 0.3% of
/// one with twice those elements each way). Per cent per face.
fn feet() {
    println!("== The blocks on the floor, without walls and ceiling: the faces' light from the floor");
    let walls = ["ceiling", "left", "back", "right"];
    let open: String = script("gems-room-2k-e4.gn")
        .lines()
        .filter(|l| !walls.iter().any(|w| l.starts_with(&format!("gn_model {w} "))))
        .collect::<Vec<_>>()
        .join("\n");
    let fine = scene_from(
        &open
            .replace("threshold 0.001", "threshold 0.0001")
            .lines()
            .map(|l| subdivided(l, 4, 2, |_| true))
            .collect::<Vec<_>>()
            .join("\n"),
    );
    let reference = solve(&fine, 1);
    let reference: HashMap<String, f64> = reference.means.into_iter().collect();
    let faces = ["short_a", "short_b", "short_c", "short_d", "tall_a", "tall_b", "tall_c", "tall_d"];
    println!(
        "feet/{:32} {:>8} {:>5}  {}",
        "elements cut",
        "elements",
        "shots",
        faces.map(|f| format!("{f:>8}")).join("")
    );
    // Which surfaces' elements a case cuts.
    type Which = fn(&str) -> bool;
    let cases: [(&str, u32, Which); 5] = [
        ("1 x 1 (the 2k room's)", 1, |_| true),
        ("2 x 2", 2, |_| true),
        ("4 x 4", 4, |_| true),
        ("4 x 4, the floor's only", 4, |name| name == "floor"),
        ("4 x 4, the blocks' only", 4, |name| name.starts_with("short_") || name.starts_with("tall_")),
    ];
    for (name, k, which) in cases {
        let src = open.lines().map(|l| subdivided(l, 1, k, which)).collect::<Vec<_>>().join("\n");
        let run = solve(&scene_from(&src), 1);
        let means: HashMap<&str, f64> = run.means.iter().map(|(n, m)| (n.as_str(), *m)).collect();
        let errors = faces.map(|f| format!("{:+7.2}%", 100.0 * (means[f] / reference[f] - 1.0)));
        println!("feet/{name:32} {:>8} {:>5}  {}", run.elements, run.solution.stats.shots, errors.join(""));
    }
}

/// A `gn_model` line with its patches multiplied by `patches` each way, and its elements
/// (if it has them, and `which` takes its name) by `elements`; other lines unchanged.
fn subdivided(line: &str, patches: u32, elements: u32, which: impl Fn(&str) -> bool) -> String {
    let words: Vec<&str> = line.split(' ').collect();
    if words.first() != Some(&"gn_model") || !words.get(1).is_some_and(|n| which(n)) {
        return line.to_string();
    }
    let mut out: Vec<String> = words.iter().map(|w| w.to_string()).collect();
    for (key, factor) in [("subdivide", patches), ("elements", elements)] {
        if let Some(i) = words.iter().position(|w| *w == key) {
            for w in &mut out[i + 1..i + 3] {
                let n: u32 = w.parse().expect("a count after subdivide or elements");
                *w = (n * factor).to_string();
            }
        }
    }
    out.join(" ")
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

/// The 30k room with elements (or the scene files given: `agreement path/to/room.gn`)
/// against the plain solve at the same element resolution (every element a patch).
fn agreement(path: &str) {
    println!("== {path} with elements against the plain solve at the same element resolution");
    let name = path.rsplit('/').next().unwrap_or(path);
    let with = scene_file(path);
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
        self.values += displayed_radiosity(solver, false, solver.mesh()).len();
    }
}

/// A frame sink like the service's: encode the PNG (the service then stores it).
fn encode_sink(frames: &mut Vec<u64>) -> impl FnMut(u64, Image) + Send + '_ {
    move |shots, image| {
        let png = encode_png_fast(&image).expect("a frame encodes");
        std::hint::black_box(png);
        frames.push(shots);
    }
}

/// The process's CPU time so far (user and system, all threads, exited ones too), s.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    // The fields after the command name (in parentheses): utime and stime are the 12th
    // and 13th, in clock ticks (100 a second).
    let fields: Vec<&str> = stat.rsplit(')').next().unwrap_or("").split_whitespace().collect();
    let ticks = |k: usize| fields.get(k).and_then(|f| f.parse::<f64>().ok()).unwrap_or(0.0);
    (ticks(11) + ticks(12)) / 100.0
}

/// The best of `runs` timings of `f`.
fn best_ms<R>(runs: usize, mut f: impl FnMut() -> R) -> f64 {
    (0..runs.max(1))
        .map(|_| {
            let start = Instant::now();
            std::hint::black_box(f());
            start.elapsed().as_secs_f64() * 1e3
        })
        .fold(f64::INFINITY, f64::min)
}

fn frames(runs: usize) {
    println!("== What progress reports and intermediate frames cost a solve (30k elements)");
    let scene = load("gems-room-30k-e8.gn");
    let mesh = Mesh::new(&scene);
    let renderer = Renderer::new(&scene, &mesh);
    let base = SolveConfig::from_scene(&scene);
    let every = 100;
    let snap = SolveConfig { snapshot_every: every, ..base.clone() };
    let small = Some((64, 64));
    // Once per job, before the solve: the view plans (one ray-cast image each).
    let start = Instant::now();
    let plan_small = Frames::new(&renderer, small);
    let small_ms = start.elapsed().as_secs_f64() * 1e3;
    let start = Instant::now();
    let plan_full = Frames::new(&renderer, None);
    let full_ms = start.elapsed().as_secs_f64() * 1e3;
    let cast_small = Frames::ray_cast(&renderer, small);
    let cast_full = Frames::ray_cast(&renderer, None);
    let run = |config: &SolveConfig, observer: &mut dyn Observer| {
        Solver::new(&scene, &mesh).run(config, observer, &Cancel::new()).stats.seconds
    };
    // What the service does is a frame thread with `Backlog::Skip` (`gnrad render`:
    // `Backlog::Wait`); the cases labelled "before" ray cast each frame on the solving
    // thread, for comparison.
    type Case<'a> = (&'static str, Box<dyn FnMut() -> (f64, usize) + 'a>);
    let threaded = |frames, backlog, progress| threaded(frames, backlog, progress, &run, &snap);
    let mut cases: Vec<Case> = vec![
        ("none", Box::new(|| (run(&base, &mut ()), 0))),
        ("progress every shot", Box::new(|| (run(&base, &mut Reporting { lines: 0, last: String::new() }), 0))),
        ("snapshot every 100", Box::new(|| (run(&snap, &mut Copying { values: 0 }), 0))),
        (
            "64x64 every 100: before (ray cast, solving thread)",
            Box::new(|| {
                let mut n = 0;
                let seconds =
                    run(&snap, &mut FrameObserver::with_frames(Frames::ray_cast(&renderer, small), |_, _| n += 1));
                (seconds, n)
            }),
        ),
        ("64x64 every 100: plan, frame thread, PNG (service, CLI)", threaded(&plan_small, Backlog::Skip, false)),
        ("64x64 every 100: plan, frame thread, PNG, every frame", threaded(&plan_small, Backlog::Wait, false)),
        (
            "512x512 every 100: before (ray cast, solving thread)",
            Box::new(|| {
                let mut n = 0;
                let seconds =
                    run(&snap, &mut FrameObserver::with_frames(Frames::ray_cast(&renderer, None), |_, _| n += 1));
                (seconds, n)
            }),
        ),
        ("512x512 every 100: plan, frame thread, PNG (service, CLI)", threaded(&plan_full, Backlog::Skip, false)),
        ("512x512 every 100: plan, frame thread, PNG, every frame", threaded(&plan_full, Backlog::Wait, false)),
        ("progress every shot + 512x512 frames (service, CLI)", threaded(&plan_full, Backlog::Skip, true)),
    ];
    // Per case and round: the case and, next to it, a plain solve (before it in even
    // rounds, after it in odd ones), so that each is compared with a plain solve run
    // under the same load: wall seconds, the process's CPU seconds (every thread, the
    // frame thread's too) and frames.
    struct Timed {
        wall: f64,
        cpu: f64,
        frames: usize,
    }
    let timed = |case: &mut Box<dyn FnMut() -> (f64, usize) + '_>| {
        let cpu = cpu_seconds();
        let (wall, frames) = case();
        Timed { wall, cpu: cpu_seconds() - cpu, frames }
    };
    let mut pairs: Vec<Vec<(Timed, Timed)>> = (0..cases.len()).map(|_| Vec::new()).collect();
    for round in 0..runs.max(1) {
        let (plain, rest) = cases.split_at_mut(1);
        for (case, pairs) in rest.iter_mut().zip(&mut pairs[1..]) {
            let (a, b) = if round % 2 == 0 {
                let p = timed(&mut plain[0].1);
                (p, timed(&mut case.1))
            } else {
                let c = timed(&mut case.1);
                (timed(&mut plain[0].1), c)
            };
            pairs.push((a, b));
        }
    }
    let median = |mut v: Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let plains: Vec<f64> = pairs.iter().flatten().map(|(p, _)| p.wall).collect();
    let best_plain = plains.iter().copied().fold(f64::INFINITY, f64::min);
    println!(
        "({} rounds, each case next to a plain solve; the best wall time, then the median over the rounds of case / plain: wall, and the process's cpu)",
        runs.max(1)
    );
    println!("frames/{:60} {best_plain:7.3} s", cases[0].0);
    for ((name, _), pairs) in cases.iter().zip(&pairs).skip(1) {
        let best = pairs.iter().min_by(|a, b| a.1.wall.total_cmp(&b.1.wall)).map(|(_, c)| (c.wall, c.frames));
        let (seconds, frames) = best.unwrap_or((f64::NAN, 0));
        let wall = median(pairs.iter().map(|(p, c)| c.wall / p.wall - 1.0).collect());
        let cpu = median(pairs.iter().map(|(p, c)| c.cpu / p.cpu - 1.0).collect());
        let shown = if frames > 0 { format!(", {frames} frames") } else { String::new() };
        println!("frames/{name:60} {seconds:7.3} s  (median {:+.1}%, cpu {:+.1}%){shown}", 100.0 * wall, 100.0 * cpu);
    }
    // What one frame costs, and the plans.
    let mut config = base.clone();
    config.settings.max_shots = Some(300);
    let radiosity = Solver::new(&scene, &mesh).run(&config, &mut (), &Cancel::new()).receiver_radiosity;
    let plan = plan_full.plan().expect("512 x 512 has a plan");
    let gather = best_ms(runs * 3, || plan.render(&radiosity));
    let image = plan.render(&radiosity);
    let png = best_ms(runs * 3, || encode_png_fast(&image));
    let png_default = best_ms(runs * 3, || encode_png(&image));
    let cast = best_ms(runs, || cast_full.final_image(&radiosity));
    let through = best_ms(runs, || plan_full.final_image(&radiosity));
    let gather_small = best_ms(runs * 3, || plan_small.plan().map(|p| p.render(&radiosity)));
    let cast_small_ms = best_ms(runs, || cast_small.render(&radiosity));
    assert!(plan_full.final_image(&radiosity) == cast_full.final_image(&radiosity), "plan and ray cast disagree");
    println!(
        "frames/512x512 plan: built in {full_ms:.0} ms ({:.0} MB), once per job; a frame {gather:.1} ms (one thread) + PNG {png:.1} ms (fast; default {png_default:.1} ms), ray cast {cast:.0} ms; final image through the plan {through:.1} ms",
        plan.bytes() as f64 / 1e6
    );
    println!(
        "frames/64x64 plan: built in {small_ms:.1} ms; a frame {gather_small:.2} ms (one thread), ray cast {cast_small_ms:.1} ms"
    );
}

type SolveFn<'a> = dyn Fn(&SolveConfig, &mut dyn Observer) -> f64 + 'a;

/// A solve with its frames on a frame thread (and a progress line every shot, if asked):
/// its seconds and the frames that reached the sink.
fn threaded<'a>(
    frames: &'a Frames<'a>,
    backlog: Backlog,
    progress: bool,
    run: &'a SolveFn<'a>,
    config: &'a SolveConfig,
) -> Box<dyn FnMut() -> (f64, usize) + 'a> {
    Box::new(move || {
        let mut seen = Vec::new();
        let seconds = with_frame_thread(frames, backlog, &Cancel::new(), encode_sink(&mut seen), |feed| {
            let mut reporting = Reporting { lines: 0, last: String::new() };
            let mut both = Both { frames: feed, progress: progress.then_some(&mut reporting) };
            run(config, &mut both)
        });
        (seconds, seen.len())
    })
}

/// Frames and, optionally, a progress line every shot.
struct Both<'a, F> {
    frames: &'a mut F,
    progress: Option<&'a mut Reporting>,
}

impl<F: Observer> Observer for Both<'_, F> {
    fn progress(&mut self, p: &Progress) {
        if let Some(r) = &mut self.progress {
            r.progress(p);
        }
    }

    fn snapshot(&mut self, shots: u64, solver: &Solver) {
        self.frames.snapshot(shots, solver);
    }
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

/// Peak memory of an adaptive solve reaching about 100k elements (run alone: the peak
/// only grows): the 100k-e8 room's layout as the start, refined within a budget.
fn memory_adaptive() {
    println!("== Peak memory of an adaptive solve, about 100k elements (run alone)");
    let before = peak_memory();
    let scene = load("gems-room-100k-e8.gn");
    let config = SolveConfig::from_scene(&scene);
    let refinement = Refinement { tolerance: SolveSettings::DEFAULT_TOLERANCE, budget: 110_000 };
    let plan = Plan::automatic_within(&scene, refinement.budget);
    let start = plan.element_count();
    let (mesh, solution) = gnrad::solve::solve_adaptive(&scene, plan, refinement, &config, &mut (), &Cancel::new());
    let after = peak_memory();
    match (before, after) {
        (Some(b), Some(a)) => println!(
            "memory-adaptive/gems-room-100k-e8: {start} elements at the start, {} at the end: peak grew by {:.1} MB, {:.0} bytes per element ({} shots)",
            mesh.element_count(),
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
        .enumerate()
        .map(|(k, s)| {
            let mean = mesh.surface_mean(k, &run.solution.radiosity);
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
    // As the service's workers and the command line solve: on a thread of the pool the
    // solve's parallel steps use (from outside it every hand-off is a cold one).
    rayon::ThreadPoolBuilder::new().build().expect("a thread pool").install(bench);
}

fn bench() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let runs =
        args.iter().position(|a| a == "--runs").and_then(|i| args.get(i + 1)).and_then(|n| n.parse().ok()).unwrap_or(3);
    let filter: Vec<&String> = args.iter().filter(|a| !a.starts_with("--") && a.parse::<usize>().is_err()).collect();
    let explicit = |name: &str| filter.iter().any(|f| f.as_str() == name);
    let run = |name: &str| filter.is_empty() || explicit(name);
    println!("threads: {}", rayon::current_num_threads());
    let reference = reference();
    if explicit("memory-adaptive") {
        memory_adaptive();
        return;
    }
    if explicit("memory") || filter.is_empty() {
        memory();
    }
    if run("elements") {
        let points = elements(runs, &reference);
        scaling(&points);
    }
    if explicit("layouts") {
        layouts(runs, &reference);
    }
    if explicit("written") {
        written(runs, &reference);
    }
    if explicit("feet") {
        feet();
    }
    if explicit("given") || explicit("given-all") {
        given(runs, explicit("given-all"), &reference);
    }
    let files: Vec<&String> = filter.iter().copied().filter(|f| f.ends_with(".gn")).collect();
    if explicit("agreement") {
        if files.is_empty() {
            agreement(&format!("{SCENES}/gems-room-30k-e8.gn"));
        }
        for path in &files {
            agreement(path);
        }
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "map") {
        match (args.get(i + 1), args.get(i + 2), args.get(i + 3)) {
            (Some(a), Some(b), Some(surface)) => map(a, b, surface),
            _ => println!("usage: map A.gn B.gn SURFACE"),
        }
        return;
    }
    if let Some(i) = args.iter().position(|a| a == "transport") {
        match (args.get(i + 1), args.get(i + 2)) {
            (Some(a), Some(b)) => transport(a, b),
            _ => println!("usage: transport A.gn B.gn"),
        }
        return;
    }
    if run("frames") {
        frames(runs);
    }
    if explicit("reference") {
        recompute_reference();
    }
    for path in files {
        file(path, runs, &reference);
    }
}

/// Solves `scene` adaptively (`mesh adaptive`) `runs` times; keeps the fastest.
fn solve_adaptive(scene: &Scene, runs: usize) -> Run {
    let config = SolveConfig::from_scene(scene);
    let tolerance =
        std::env::var("GNRAD_TOLERANCE").ok().and_then(|t| t.parse().ok()).unwrap_or(SolveSettings::DEFAULT_TOLERANCE);
    let refinement = Refinement { tolerance, budget: 2_000_000 };
    let mut best: Option<(Mesh, Solution)> = None;
    let mut start = Plan::automatic(scene);
    if let Some(level) = std::env::var("GNRAD_UNIFORM").ok().and_then(|l| l.parse::<u8>().ok()) {
        for sp in start.surfaces.iter_mut().filter(|sp| sp.has_elements) {
            sp.levels.iter_mut().for_each(|l| *l = level);
        }
    }
    for _ in 0..runs.max(1) {
        let (mesh, s) =
            gnrad::solve::solve_adaptive(scene, start.clone(), refinement, &config, &mut (), &Cancel::new());
        if best.as_ref().is_none_or(|b| s.stats.seconds < b.1.stats.seconds) {
            best = Some((mesh, s));
        }
    }
    let (mut mesh, mut solution) = best.expect("at least one run");
    if std::env::var_os("GNRAD_FROM_SCRATCH").is_some() {
        // The final plan solved from the start, without refinement.
        let plan = Plan::of(&mesh).expect("a planned mesh");
        let (m, s) = gnrad::solve::solve_adaptive(
            scene,
            plan,
            Refinement { tolerance: f64::INFINITY, budget: 0 },
            &config,
            &mut (),
            &Cancel::new(),
        );
        (mesh, solution) = (m, s);
    }
    let means = scene
        .surfaces
        .iter()
        .enumerate()
        .map(|(k, s)| (s.name.clone(), mesh.surface_mean(k, &solution.radiosity).element_sum() / 3.0))
        .collect();
    Run { patches: mesh.patch_count(), elements: mesh.element_count(), solution, means }
}

/// The rooms as written (no `elements`) solved adaptively, beside the hand-tuned rooms
/// of the same size in the same run.
fn written(runs: usize, reference: &Option<HashMap<String, f64>>) {
    println!("== Rooms as written, adaptive mesh, against hand-tuned rooms (best of {runs})");
    let all = [("2k", "2k-e4"), ("2k", "2k-slot"), ("10k", "10k-e4"), ("30k", "30k-e12"), ("100k", "100k-e16")];
    let only = std::env::var("GNRAD_ROOMS").unwrap_or_default();
    let pairs = all.into_iter().filter(|(w, t)| only.is_empty() || only.split(',').any(|o| o == *w || o == *t));
    for (written, tuned) in pairs {
        let a = solve_adaptive(&load(&format!("gems-room-{written}.gn")), runs);
        let b = solve(&load(&format!("gems-room-{tuned}.gn")), runs);
        let (sa, sb) = (&a.solution.stats, &b.solution.stats);
        println!(
            "written/{written:5}: {:5} patches {:6} elements {:5} shots {:.3} s  {}",
            a.patches,
            a.elements,
            sa.shots,
            sa.seconds,
            accuracy(&a, reference)
        );
        println!(
            "  tuned/{tuned:7}: {:5} patches {:6} elements {:5} shots {:.3} s  {}   ratio {:.2}",
            b.patches,
            b.elements,
            sb.shots,
            sb.seconds,
            accuracy(&b, reference),
            sa.seconds / sb.seconds
        );
    }
}

/// Any scene file (`cargo bench --bench gems -- path/to/room.gn`): time, and each
/// surface against the reference, to try a variant of a room.
fn file(path: &str, runs: usize, reference: &Option<HashMap<String, f64>>) {
    let run = solve(&scene_file(path), runs);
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

/// `map A.gn B.gn SURFACE`: where two solves of the same geometry differ on a surface
/// (such as a floor's error at the blocks' edges). Per
/// element of A (rows along P0->P2, top row last), its radiosity less the mean of B's
/// elements whose centres it holds, in per cent of B's surface mean; then B's means.
fn map(a: &str, b: &str, name: &str) {
    let solve_one = |path: &str| {
        let scene = scene_file(path);
        let mesh = Mesh::new(&scene);
        let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
        let k = scene.surfaces.iter().position(|s| s.name == name).unwrap_or_else(|| panic!("{path}: no {name}"));
        let sm = mesh.surfaces[k].clone();
        let (cols, rows) = sm.receiver_grid();
        let grid: Vec<f64> = (0..rows)
            .flat_map(|j| (0..cols).map(move |i| (i, j)))
            .map(|(i, j)| solution.receiver_radiosity[sm.receiver(i, j)].element_sum() / 3.0)
            .collect();
        (cols, rows, grid)
    };
    let (ac, ar, av) = solve_one(a);
    let (bc, br, bv) = solve_one(b);
    let (mut sum, mut count) = (vec![0.0; av.len()], vec![0.0; av.len()]);
    for j in 0..br {
        for i in 0..bc {
            let (s, t) = ((f64::from(i) + 0.5) / f64::from(bc), (f64::from(j) + 0.5) / f64::from(br));
            let (ci, cj) = (((s * f64::from(ac)) as u32).min(ac - 1), ((t * f64::from(ar)) as u32).min(ar - 1));
            sum[(cj * ac + ci) as usize] += bv[(j * bc + i) as usize];
            count[(cj * ac + ci) as usize] += 1.0;
        }
    }
    let b_means: Vec<f64> = sum.iter().zip(&count).map(|(s, n)| s / n).collect();
    let b_mean = bv.iter().sum::<f64>() / bv.len() as f64;
    println!("{name}: {a} less {b}, per cent of {b}'s mean {b_mean:.5}");
    let rows = |cell: &dyn Fn(usize) -> String| {
        for j in (0..ar).rev() {
            println!("{}", (0..ac).map(|i| cell((j * ac + i) as usize)).collect::<String>());
        }
    };
    rows(&|k| format!("{:+6.1}", 100.0 * (av[k] - b_means[k]) / b_mean));
    println!("{b}, per element of {a}:");
    rows(&|k| format!("{:6.3}", b_means[k]));
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (ma, mb) = (mean(&av), mean(&b_means));
    println!("means: {a} {ma:.5e}, {b} resampled {mb:.5e} ({:+.2}%)", 100.0 * (ma - mb) / mb);
}

/// `transport A.gn B.gn`: where two solves of the same room differ, by the path the light
/// took. Per receiving surface, its mean's difference (A less B, in per cent of B's mean)
/// and the surfaces whose shots made most of it: each shot's change to every surface's
/// mean is booked to the shooter's surface (overshooting's debts included), so a
/// receiver's paths sum to its mean less its emission. With B a fine solve (100k-e8), the
/// pairs with the largest differences are where A's discretisation loses or gains light.
fn transport(a: &str, b: &str) {
    let solve_one = |path: &str| {
        let scene = scene_file(path);
        let mesh = Mesh::new(&scene);
        let threshold = SolveConfig::from_scene(&scene).settings.threshold;
        let n = scene.surfaces.len();
        let means =
            |solver: &Solver| -> Vec<f64> { (0..n).map(|k| surface_mean(&mesh, k, solver.radiosity())).collect() };
        let mut solver = Solver::new(&scene, &mesh);
        // by_path[from][to]: what `from`'s shots added to `to`'s mean.
        let mut by_path = vec![vec![0.0; n]; n];
        let mut before = means(&solver);
        let emitted = before.clone();
        while solver.unshot_fraction() > threshold {
            let Some(shooter) = solver.shoot_next() else { break };
            let after = means(&solver);
            let from = mesh.patch_surface[shooter] as usize;
            for (to, (a, b)) in after.iter().zip(&before).enumerate() {
                by_path[from][to] += a - b;
            }
            before = after;
        }
        let names: Vec<String> = scene.surfaces.iter().map(|s| s.name.clone()).collect();
        (names, by_path, before, emitted, solver.shots())
    };
    let (names, path_a, mean_a, _, shots_a) = solve_one(a);
    let (names_b, path_b, mean_b, emitted, shots_b) = solve_one(b);
    assert_eq!(names, names_b, "the same surfaces in the same order");
    println!("{a} ({shots_a} shots) less {b} ({shots_b} shots), per cent of {b}'s mean:");
    println!("  receiver: total; largest differences by shooting surface (its share of the receiver's light in {b})");
    for (to, name) in names.iter().enumerate() {
        // Emitters (whose mean is their emission) and surfaces no light reaches.
        let m = mean_b[to];
        if emitted[to] > 0.0 || m <= 0.0 {
            continue;
        }
        let mut paths: Vec<(f64, &str, f64)> = (0..names.len())
            .filter(|&from| path_a[from][to] != 0.0 || path_b[from][to] != 0.0)
            .map(|from| {
                (100.0 * (path_a[from][to] - path_b[from][to]) / m, names[from].as_str(), 100.0 * path_b[from][to] / m)
            })
            .collect();
        paths.sort_by(|x, y| y.0.abs().total_cmp(&x.0.abs()));
        let listed: Vec<String> =
            paths.iter().take(4).map(|(d, from, share)| format!("{from} {d:+.2} (of {share:.1}%)")).collect();
        println!("  {name:12} {:+.2}%: {}", 100.0 * (mean_a[to] - m) / m, listed.join(", "));
    }
}
