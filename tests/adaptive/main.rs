//! The adaptive solve (`mesh adaptive`, the default) against closed forms from the
//! literature and conservation laws, never against its own output: closed rooms, form
//! factors, the same answer however and whenever its elements were made, on any number
//! of threads, within its element budget, and a coarse scene's image against a fine one.

#[path = "../common/mod.rs"]
mod common;
#[allow(dead_code)]
#[path = "../solver/scenes.rs"]
mod scenes;

mod closed_forms;
mod images;
mod process;
mod triangles;

use std::convert::Infallible;

use glam::DVec3;
use gnrad::mesh::{Mesh, Plan};
use gnrad::pipeline::Pipeline;
use gnrad::render::{Backlog, Image};
use gnrad::scene::{Limits, MeshMode, Scene};
use gnrad::solve::{solve_adaptive, Cancel, Refinement, Solution, SolveConfig, SolveStats};

/// The scene a script describes, within `limits`, as users get it: `mesh adaptive`
/// unless the script says `mesh fixed`.
pub fn scene_within(src: &str, limits: &Limits) -> Scene {
    let scene = Scene::from_script(src, limits).unwrap_or_else(|e| panic!("script refused: {e:?}"));
    let fixed = src.contains("mesh fixed");
    assert_eq!(scene.solve.mesh, if fixed { MeshMode::Fixed } else { MeshMode::Adaptive });
    scene
}

/// [`scene_within`] the default limits.
pub fn scene(src: &str) -> Scene {
    scene_within(src, &Limits::default())
}

/// `src` with `options` added to its `gn_render` command.
pub fn render_with(src: &str, options: &str) -> String {
    assert_eq!(src.matches("gn_render ").count(), 1, "one gn_render command");
    let (head, tail) = src.split_once("gn_render ").expect("a gn_render command");
    let (camera, rest) = tail.split_once(|c: char| c.is_whitespace()).unwrap_or((tail, ""));
    format!("{head}gn_render {camera} {options} {rest}")
}

/// The two ways of meshing, as `gn_render` options: the default and `mesh fixed`.
pub const MODES: [&str; 2] = ["", "mesh fixed"];

/// The lamp of the form-factor scene: a 0.2 x 0.2 square 0.5 above the middle of the
/// unit receiver, facing it.
pub const LAMP: [f64; 4] = [0.4, 0.6, 0.4, 0.6];
pub const HEIGHT: f64 = 0.5;

/// The emitter (E = 1, rho = 0) over the unit receiver (rho = 0.5), to threshold 1e-3.
pub fn small_lamp(receiver: &str, options: &str) -> String {
    let [x0, x1, y0, y1] = LAMP;
    let emitter = format!("{{{{{x0} {y0} {HEIGHT}}} {{{x0} {y1} {HEIGHT}}} {{{x1} {y0} {HEIGHT}}}}}");
    let src = scenes::pair_script(&emitter, "{{0 0 0} {1 0 0} {0 1 0}}", receiver, 4, "");
    render_with(&src, &format!("threshold 0.001 {options}"))
}

/// A lamp over the unit floor, a black plate between them over x < 0.45 casting a
/// shadow across the floor, and a wall at x = 1 facing the floor; the floor meshed by
/// `floor` (its `subdivide` and `elements`), with `options` added to its `gn_render`.
pub fn shadowed_floor(floor: &str, options: &str) -> String {
    let lamp = "{{0.3 0.3 0.6} {0.3 0.7 0.6} {0.7 0.3 0.6}}";
    let extra = "gn_model plate recsurface {{-1 -1 0.3} {0.45 -1 0.3} {-1 2 0.3}} material black\n\
                 gn_model wall recsurface {{1 0 0} {1 0 1} {1 1 0}} subdivide 2 2 material grey";
    let src = scenes::pair_script(lamp, "{{0 0 0} {1 0 0} {0 1 0}}", floor, 4, extra);
    render_with(&src, options)
}

/// An adaptive solve: the element count of the plan it started from, the mesh it ended
/// on and the solution there.
pub struct Own {
    pub start: u64,
    pub mesh: Mesh,
    pub solution: Solution,
}

impl Own {
    /// Every scene surface's area-weighted mean radiosity.
    pub fn means(&self) -> Vec<DVec3> {
        let surfaces = self.mesh.scene_surface_count();
        (0..surfaces).map(|s| self.mesh.surface_mean(s, &self.solution.radiosity)).collect()
    }

    /// sum(A B) over the mesh, per channel.
    pub fn power(&self) -> DVec3 {
        let m = &self.mesh;
        (0..m.patch_count()).map(|p| self.solution.radiosity[p] * m.patch_area[p]).sum()
    }

    /// Whether the solve refined its starting plan.
    pub fn refined(&self) -> bool {
        self.mesh.element_count() as u64 > self.start
    }
}

/// Solves `scene` adaptively from `plan` as the pipeline does (the scene's settings, on
/// a thread of the current rayon pool).
pub fn solve_plan(scene: &Scene, plan: Plan, refinement: Refinement) -> Own {
    let start = plan.element_count();
    let config = SolveConfig::from_scene(scene);
    let (mesh, solution) = rayon::scope(|_| solve_adaptive(scene, plan, refinement, &config, &mut (), &Cancel::new()));
    Own { start, mesh, solution }
}

/// The scene's own refinement settings.
pub fn refinement(scene: &Scene) -> Refinement {
    Refinement { tolerance: scene.solve.tolerance, budget: scene.solve.budget }
}

/// Solves `scene` adaptively from its automatic plan with its own settings.
pub fn solve_own(scene: &Scene) -> Own {
    solve_plan(scene, Plan::automatic(scene), refinement(scene))
}

/// A run of the pipeline, as `gnrad render` and the service make it.
pub struct Run {
    /// Per scene surface, the mean over the display mesh (the user's patches).
    pub means: Vec<DVec3>,
    /// Per user patch, its radiosity; per display receiver, its radiosity.
    pub patches: Vec<DVec3>,
    pub receivers: Vec<DVec3>,
    pub stats: SolveStats,
    /// Elements of the starting plan and of the mesh the solver ended on (the user's
    /// mesh with `mesh fixed`).
    pub start: u64,
    pub elements: usize,
    pub image: Image,
}

/// Runs `scene` through the pipeline to its final image, on a thread of the current
/// rayon pool.
pub fn run(scene: &Scene) -> Run {
    let pipeline = Pipeline::new(scene);
    let rendered =
        rayon::scope(|_| pipeline.render(Backlog::Skip, |_, _| Ok::<(), Infallible>(()), &mut (), &Cancel::new()));
    let rendered = rendered.unwrap_or_else(|e| panic!("the run stopped: {e:?}"));
    let display = pipeline.mesh();
    let means = (0..scene.surfaces.len()).map(|s| display.surface_mean(s, &rendered.solution.radiosity)).collect();
    let (start, elements) = match &rendered.solver_mesh {
        Some(mesh) => (Plan::automatic(scene).element_count(), mesh.element_count()),
        None => (display.element_count() as u64, display.element_count()),
    };
    Run {
        means,
        patches: rendered.solution.radiosity,
        receivers: rendered.solution.receiver_radiosity,
        stats: rendered.solution.stats,
        start,
        elements,
        image: rendered.image,
    }
}

/// [`run`] with a small image, for the tests that read only the solution.
pub fn solved(scene: &Scene) -> Run {
    let mut small = scene.clone();
    (small.camera.width, small.camera.height) = (16, 16);
    run(&small)
}

/// The largest relative difference between two lists of values, over every channel (0
/// where both are 0, infinite where only `b` is, NaN if any is NaN).
pub fn worst_relative(a: &[DVec3], b: &[DVec3]) -> f64 {
    assert_eq!(a.len(), b.len());
    let pairs = a.iter().zip(b).flat_map(|(a, b)| a.to_array().into_iter().zip(b.to_array()));
    worst(pairs.map(|(a, b)| if a == b { 0.0 } else { (a - b).abs() / b.abs() }))
}

/// The largest of `values` (at least 0), or NaN if any is NaN.
pub fn worst(values: impl IntoIterator<Item = f64>) -> f64 {
    values.into_iter().fold(0.0, |worst, d| if d.is_nan() || worst.is_nan() { f64::NAN } else { worst.max(d) })
}
