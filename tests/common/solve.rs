//! Scenes, meshes and solves for the tests that check what the library computes: a
//! scene from a script, a solve with the scene's own settings, the values a surface or
//! an element ends with, the receiver kinds a test runs over, and the closed forms of
//! Howell's catalogue that several tests compare against.

#![allow(dead_code)]

use std::f64::consts::PI;
use std::path::{Path, PathBuf};

use glam::DVec3;
use gnrad::gn::LineIndex;
use gnrad::mesh::Mesh;
use gnrad::scene::{Limits, MemoryFiles, MeshMode, Scene, SolveSettings, TriangleMesh};
use gnrad::solve::{Cancel, Solution, SolveConfig, Solver};

/// The scene a script describes, within the default limits, as the solver tests on the
/// user's own mesh take it: `mesh fixed` (and its classic relaxation) unless the script
/// names a mesh or an overshoot itself. A refused script fails the test with its errors.
pub fn scene(src: &str) -> Scene {
    let mut scene = Scene::from_script(src, &Limits::default()).unwrap_or_else(|e| panic!("script refused: {e:?}"));
    if !src.contains(" mesh ") {
        scene.solve.mesh = MeshMode::Fixed;
        if !src.contains("overshoot") {
            scene.solve.relaxation = SolveSettings::default_relaxation(MeshMode::Fixed);
        }
    }
    scene
}

/// The text of a benchmark scene in `benches/scenes/`.
pub fn bench_scene(name: &str) -> String {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("benches/scenes").join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The text of the scene `name` in `scenes/`.
pub fn shipped_scene(name: &str) -> String {
    let path = shipped_scenes_dir().join(name);
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `scenes/cornell.gn` with `walls` x `walls` patches on each wall.
pub fn cornell(walls: u32) -> String {
    let src = shipped_scene("cornell.gn");
    assert!(src.contains("set walls 16"), "cornell.gn sets its walls' patches with `set walls 16`");
    src.replace("set walls 16", &format!("set walls {walls}"))
}

fn shipped_scenes_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes")
}

/// Every `.gn` file in `scenes/`, sorted.
pub fn shipped_scenes() -> Vec<PathBuf> {
    let dir = shipped_scenes_dir();
    let entries = std::fs::read_dir(&dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display()));
    let mut paths: Vec<PathBuf> = entries
        .map(|e| e.expect("a directory entry").path())
        .filter(|p| p.extension().is_some_and(|e| e == "gn"))
        .collect();
    paths.sort();
    paths
}

/// The scene in the script file at `path`.
pub fn load(path: &Path) -> Scene {
    let src = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let files = files_beside(path);
    Scene::from_script_with(&src, &Limits::default(), &files).unwrap_or_else(|e| panic!("{}: {e:?}", path.display()))
}

/// The files beside `path` (those a script may name: `.obj` and `.mtl`), by name.
pub fn files_beside(path: &Path) -> MemoryFiles {
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut files = MemoryFiles::new();
    for entry in std::fs::read_dir(dir).unwrap_or_else(|e| panic!("{}: {e}", dir.display())) {
        let p = entry.expect("a directory entry").path();
        if p.extension().is_some_and(|x| x == "obj" || x == "mtl") {
            let name = p.file_name().and_then(|n| n.to_str()).expect("a file name").to_string();
            files = files.with(&name, std::fs::read(&p).expect("readable"));
        }
    }
    files
}

/// A valid scene of five patches (a floor of 2 x 2 under a one-patch light) that tests
/// of the language vary line by line.
pub const BASE: &str = "\
gn_material white radiosity reflect 0.5 0.5 0.5
gn_material lamp radiosity reflect 0 0 0 emission 1 1 1
gn_model floor recsurface {{0 0 0} {0 0 1} {1 0 0}} subdivide 2 2 material white
gn_model light recsurface {{0 1 0} {1 1 0} {0 1 1}} material lamp
gn_camera cam eye 0.5 0.5 -2 lookat 0.5 0.5 0
gn_render cam
";

/// `BASE` with line `n` (1-based) replaced by `text`.
pub fn base_with_line(n: usize, text: &str) -> String {
    BASE.lines().enumerate().map(|(i, l)| if i + 1 == n { text } else { l }).collect::<Vec<_>>().join("\n") + "\n"
}

/// The errors refusing `src` within `limits`: (line, column, message, help), lines and
/// columns 1-based; every error's span must lie inside the script.
pub fn errors(src: &str, limits: &Limits) -> Vec<(usize, usize, String, Option<String>)> {
    let errors = Scene::from_script(src, limits).expect_err("the script must be refused");
    let lines = LineIndex::new(src);
    errors
        .iter()
        .map(|e| {
            assert!(e.span.start <= src.len() && e.span.end <= src.len(), "span outside the script: {e:?}");
            let at = lines.line_col(e.span.start);
            (at.line, at.column, e.message.clone(), e.help.clone())
        })
        .collect()
}

/// Solves `scene` with its own settings on a thread of the current rayon pool (the
/// global one, called from a test's own thread), as the command line and the service
/// run a solve: called from outside the pool, every step of every shot would be a cold
/// hand-off to it.
pub fn solve(scene: &Scene, mesh: &Mesh) -> Solution {
    rayon::scope(|_| Solver::new(scene, mesh).run(&SolveConfig::from_scene(scene), &mut (), &Cancel::new()))
}

/// Meshes and solves `scene` with its own settings.
pub fn mesh_and_solve(scene: &Scene) -> (Mesh, Solution) {
    let mesh = Mesh::new(scene);
    let solution = solve(scene, &mesh);
    (mesh, solution)
}

/// The index of the surface called `name`.
pub fn surface(scene: &Scene, name: &str) -> usize {
    scene.surfaces.iter().position(|s| s.name == name).unwrap_or_else(|| panic!("no surface `{name}`"))
}

/// The area-weighted mean radiosity (red) of each surface named in `names`, from one
/// solve of `scene`.
pub fn surface_means<const N: usize>(scene: &Scene, names: [&str; N]) -> [f64; N] {
    let (mesh, solution) = mesh_and_solve(scene);
    names.map(|name| mesh.surface_mean(surface(scene, name), &solution.radiosity).x)
}

/// Surface `name`'s area-weighted mean radiosity (red) in `scene` solved.
pub fn surface_mean(scene: &Scene, name: &str) -> f64 {
    let [mean] = surface_means(scene, [name]);
    mean
}

/// The red radiosity at receiver (i, j) of a script's first surface (its floor), solved
/// with the script's own settings.
pub fn floor_element(script: &str, i: u32, j: u32) -> f64 {
    let (mesh, solution) = mesh_and_solve(&scene(script));
    solution.receiver_radiosity[mesh.surfaces[0].receiver(i, j)].x
}

/// Solves `scene` on a pool of one thread and on one of two, checks that the two agree
/// to the bit (shots, patches' radiosity, receivers' radiosity), and returns the first.
pub fn solve_on_one_and_two_threads(scene: &Scene, mesh: &Mesh) -> Solution {
    let run = |threads| {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
        pool.install(|| solve(scene, mesh))
    };
    let (one, two) = (run(1), run(2));
    assert_eq!(one.stats.shots, two.stats.shots);
    let bits = |v: &[DVec3]| v.iter().flat_map(|b| b.to_array().map(f64::to_bits)).collect::<Vec<_>>();
    assert_eq!(bits(&one.radiosity), bits(&two.radiosity));
    assert_eq!(bits(&one.receiver_radiosity), bits(&two.receiver_radiosity));
    one
}

/// The mean of `f` weighted by the areas `a`.
pub fn area_mean(f: &[f64], a: &[f64]) -> f64 {
    f.iter().zip(a).map(|(f, a)| f * a).sum::<f64>() / a.iter().sum::<f64>()
}

/// Where a surface receives light: at its patch centres (a surface without `elements`),
/// or, split into elements, at its element centres or at its element vertices.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Receivers {
    Patches,
    Centres,
    Vertices,
}

impl Receivers {
    pub fn has_elements(self) -> bool {
        self != Receivers::Patches
    }

    /// A surface's mesh options: `plain` x `plain` patches, or with elements `patches` x
    /// `patches` patches of `elements` each, received at this kind's points.
    pub fn mesh(self, plain: u32, patches: u32, elements: [u32; 2]) -> String {
        match self {
            Receivers::Patches => format!("subdivide {plain} {plain}"),
            _ => format!("subdivide {patches} {patches} {}", self.elements(elements)),
        }
    }

    /// The options that split each patch into `m` x `n` elements received at this kind's
    /// points; none for patches.
    pub fn elements(self, [m, n]: [u32; 2]) -> String {
        match self {
            Receivers::Patches => String::new(),
            Receivers::Centres => format!("elements {m} {n} receivers centres"),
            Receivers::Vertices => format!("elements {m} {n} receivers vertices"),
        }
    }
}

/// One `#[test]` per receiver kind for a test body `fn name(kind: Receivers)`:
/// `receiver_kinds!(name, [patches, centres, vertices]);` makes the tests `name::patches`,
/// `name::centres` and `name::vertices`, which run in parallel and fail by name.
#[macro_export]
macro_rules! receiver_kinds {
    (@kind patches) => {
        $crate::common::solve::Receivers::Patches
    };
    (@kind centres) => {
        $crate::common::solve::Receivers::Centres
    };
    (@kind vertices) => {
        $crate::common::solve::Receivers::Vertices
    };
    ($name:ident, [$($kind:ident),+ $(,)?]) => {
        mod $name {
            $(
                #[test]
                fn $kind() {
                    super::$name($crate::receiver_kinds!(@kind $kind));
                }
            )+
        }
    };
}

/// Howell's catalogue B-3: from a differential element on the normal through one corner
/// of a parallel a x b rectangle at distance c.
pub fn corner_parallel(a: f64, b: f64, c: f64) -> f64 {
    let (x, y) = (a / c, b / c);
    let (sx, sy) = ((1.0 + x * x).sqrt(), (1.0 + y * y).sqrt());
    (x / sx * (y / sx).atan() + y / sy * (x / sy).atan()) / (2.0 * PI)
}

/// Howell B-3 composed: from a point at (x, y, 0), facing +z, to the parallel rectangle
/// [x0, x1] x [y0, y1] at height c (signed sums of corner rectangles).
pub fn point_to_parallel_rectangle(x: f64, y: f64, [x0, x1, y0, y1]: [f64; 4], c: f64) -> f64 {
    let g = |a: f64, b: f64| a.signum() * b.signum() * corner_parallel(a.abs(), b.abs(), c);
    g(x1 - x, y1 - y) - g(x0 - x, y1 - y) - g(x1 - x, y0 - y) + g(x0 - x, y0 - y)
}

/// Howell's catalogue C-14: from a w x l rectangle to a perpendicular h x l one sharing
/// its edge of length l.
pub fn perpendicular_common_edge(w: f64, h: f64, l: f64) -> f64 {
    let (w, h) = (w / l, h / l);
    let (w2, h2) = (w * w, h * h);
    let d = (w2 + h2).sqrt();
    let log = ((1.0 + w2) * (1.0 + h2) / (1.0 + w2 + h2)).ln()
        + w2 * (w2 * (1.0 + w2 + h2) / ((1.0 + w2) * (w2 + h2))).ln()
        + h2 * (h2 * (1.0 + h2 + w2) / ((1.0 + h2) * (h2 + w2))).ln();
    (w * (1.0 / w).atan() + h * (1.0 / h).atan() - d * (1.0 / d).atan() + log / 4.0) / (PI * w)
}

/// Howell's catalogue C-13: from the rectangle [x0, x1] x [y0, y1] to the parallel
/// rectangle [a0, a1] x [b0, b1] at distance c, its sides parallel to the first's.
pub fn parallel_rectangles([x0, x1, y0, y1]: [f64; 4], [a0, a1, b0, b1]: [f64; 4], c: f64) -> f64 {
    let g = |x: f64, y: f64| {
        let (rx, ry) = ((x * x + c * c).sqrt(), (y * y + c * c).sqrt());
        y * rx * (y / rx).atan() + x * ry * (x / ry).atan() - c * c / 2.0 * (x * x + y * y + c * c).ln()
    };
    let mut sum = 0.0;
    for (i, x) in [x0, x1].into_iter().enumerate() {
        for (j, y) in [y0, y1].into_iter().enumerate() {
            for (k, a) in [a0, a1].into_iter().enumerate() {
                for (l, b) in [b0, b1].into_iter().enumerate() {
                    let sign = if (i + j + k + l) % 2 == 0 { 1.0 } else { -1.0 };
                    sum += sign * g(x - a, y - b);
                }
            }
        }
    }
    sum / (2.0 * PI * (x1 - x0) * (y1 - y0))
}

/// The parallelogram `o + s a + t b` (s, t in [0, 1]) as `n` x `n` squares of two
/// triangles each, facing along a x b.
pub fn grid(name: &str, material: usize, o: DVec3, a: DVec3, b: DVec3, n: u32) -> TriangleMesh {
    let mut vertices = Vec::new();
    for j in 0..=n {
        for i in 0..=n {
            vertices.push(o + a * (f64::from(i) / f64::from(n)) + b * (f64::from(j) / f64::from(n)));
        }
    }
    let mut triangles = Vec::new();
    for j in 0..n {
        for i in 0..n {
            let v = |i: u32, j: u32| j * (n + 1) + i;
            triangles.push([v(i, j), v(i + 1, j), v(i + 1, j + 1)]);
            triangles.push([v(i, j), v(i + 1, j + 1), v(i, j + 1)]);
        }
    }
    TriangleMesh { name: name.into(), material, vertices, triangles }
}
