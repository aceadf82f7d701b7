//! One run of a scene, as the command line and the service worker both make it:
//! scene -> mesh -> solve (with its frames on a frame thread) -> final image -> exports.
//!
//! The pipeline is where the solver meets the renderer: it adapts the solver's
//! [`Observer`] callbacks to the caller's [`Watch`] (progress, on the solving thread) and
//! to the render layer's frame thread (fed the displayed radiosity every N shots, see
//! [`frames`]), and applies one rule to every run's end ([`Stopped`]). The callers keep
//! only what is theirs: where frames and images go, and how progress is shown.

pub mod frames;

use std::convert::Infallible;
use std::time::Instant;

use crate::export::{patches, Product};
use crate::mesh::field::{display_layout, display_triangle_levels, resample};
use crate::mesh::{Mesh, Plan};
use crate::render::{Backlog, Frames, Image, Renderer};
use crate::scene::{MeshMode, Scene};
use crate::solve::{
    solve_adaptive, Cancel, Observer, Progress, Refinement, Solution, SolveConfig, SolveStats, Solver, Stop,
};
pub use frames::{displayed_radiosity, with_frame_thread, FrameObserver};

/// What the caller hears of a run, on the solving thread (keep it quick).
pub trait Watch {
    /// After every shot.
    fn progress(&mut self, _progress: &Progress) {}
    /// Once, when the solve has stopped, before the final image.
    fn solved(&mut self, _stats: &SolveStats) {}
}

impl Watch for () {}

/// Why a run has no result.
#[derive(Debug, PartialEq)]
pub enum Stopped<E = Infallible> {
    /// The frame sink failed (and the solve was cancelled for it): its first error.
    Frame(E),
    /// The solve was cancelled.
    Cancelled,
    /// The solve diverged: a fault in the solver, with the message for the user.
    Diverged(String),
}

/// A finished run: the solution and its final image.
pub struct Rendered {
    /// On the display mesh ([`Pipeline::mesh`]).
    pub solution: Solution,
    /// The mesh the solver ended on: with `mesh adaptive` its own (pieces of the scene's
    /// surfaces, `Mesh::from_plan`); `None` with `mesh fixed`, where it is the display mesh.
    pub solver_mesh: Option<Mesh>,
    pub image: Image,
    /// Seconds spent on images besides the frames: the frames' view plan and the final
    /// image.
    pub render_seconds: f64,
}

/// A scene ready to solve: its display mesh, the solver's plan, and how to solve it.
pub struct Pipeline<'s> {
    scene: &'s Scene,
    /// What images and patch JSON are made of: the user's patches (with `mesh adaptive`,
    /// split into display elements as fine as the plan may refine), which with `mesh
    /// fixed` the solver also works on.
    mesh: Mesh,
    /// With `mesh adaptive`, the solver's starting plan.
    plan: Option<Plan>,
    config: SolveConfig,
}

impl<'s> Pipeline<'s> {
    /// Meshes `scene`, to solve it with its own settings.
    pub fn new(scene: &'s Scene) -> Pipeline<'s> {
        let config = SolveConfig::from_scene(scene);
        match scene.solve.mesh {
            MeshMode::Fixed => Pipeline { scene, mesh: Mesh::new(scene), plan: None, config },
            MeshMode::Adaptive => {
                let plan = Plan::automatic(scene);
                let mesh = Mesh::with_elements(scene, display_layout(scene, &plan), &display_triangle_levels(&plan));
                Pipeline { scene, mesh, plan: Some(plan), config }
            }
        }
    }

    /// Stops the solve after `max_shots` whatever the scene says (the service's cap).
    pub fn with_max_shots(mut self, max_shots: u64) -> Pipeline<'s> {
        self.config.settings.max_shots = Some(max_shots);
        self
    }

    pub fn scene(&self) -> &'s Scene {
        self.scene
    }

    /// The display mesh (the solver's too with `mesh fixed`).
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// Solves, without frames or images (`gnrad solve`).
    pub fn solve(&self, watch: &mut dyn Watch, cancel: &Cancel) -> Result<Solution, Stopped> {
        let (_, solution) = self.run_solver(&mut Watching { watch, frames: None }, cancel);
        watch.solved(&solution.stats);
        ended(&solution.stats)?;
        Ok(solution)
    }

    /// Solves and renders: with the camera's `iteration N` a frame every N shots goes to
    /// `sink` from a frame thread (as `backlog` says), then the final image. A frame the
    /// sink cannot take cancels the solve and ends the run with its error.
    pub fn render<S, E>(
        &self,
        backlog: Backlog,
        mut sink: S,
        watch: &mut dyn Watch,
        cancel: &Cancel,
    ) -> Result<Rendered, Stopped<E>>
    where
        S: FnMut(u64, Image) -> Result<(), E> + Send,
        E: Send,
    {
        let renderer = Renderer::new(self.scene, &self.mesh);
        // Frames through a view plan built once (about one ray-cast image), gathered and
        // handed to the sink on a frame thread while the solve goes on.
        let start = Instant::now();
        let frames = (self.config.snapshot_every > 0).then(|| Frames::new(&renderer, None));
        let plan_seconds = start.elapsed().as_secs_f64();
        let mut frame_error = None;
        let (solver_mesh, solution) = match &frames {
            Some(frames) => {
                let sink = |shots: u64, image: Image| {
                    if let Err(e) = sink(shots, image) {
                        frame_error.get_or_insert(e);
                        cancel.cancel();
                    }
                };
                with_frame_thread(frames, backlog, cancel, sink, |feed| {
                    self.run_solver(&mut Watching { watch: &mut *watch, frames: Some(feed) }, cancel)
                })
            }
            None => self.run_solver(&mut Watching { watch: &mut *watch, frames: None }, cancel),
        };
        watch.solved(&solution.stats);
        if let Some(e) = frame_error {
            return Err(Stopped::Frame(e));
        }
        ended(&solution.stats)?;
        let start = Instant::now();
        let image = match &frames {
            Some(frames) => frames.final_image(&solution.receiver_radiosity),
            None => renderer.render(&solution.receiver_radiosity, None),
        };
        let render_seconds = plan_seconds + start.elapsed().as_secs_f64();
        Ok(Rendered { solution, solver_mesh, image, render_seconds })
    }

    /// The solution as patch JSON (`docs/patches-json.md`).
    pub fn patches_json(&self, solution: &Solution) -> serde_json::Result<Vec<u8>> {
        patches::to_json(self.scene, &self.mesh, solution)
    }

    /// A finished run's product, from which every output of
    /// [`OUTPUTS`](crate::export::OUTPUTS) is encoded.
    pub fn product<'a>(&'a self, rendered: &'a Rendered) -> Product<'a> {
        let solver_mesh = rendered.solver_mesh.as_ref().unwrap_or(&self.mesh);
        Product {
            scene: self.scene,
            mesh: &self.mesh,
            solution: &rendered.solution,
            image: &rendered.image,
            solver_mesh,
        }
    }

    /// Solves, returning the solver's own mesh (with `mesh adaptive`) and the solution
    /// on the display mesh.
    fn run_solver(&self, observer: &mut dyn Observer, cancel: &Cancel) -> (Option<Mesh>, Solution) {
        let Some(plan) = &self.plan else {
            return (None, Solver::new(self.scene, &self.mesh).run(&self.config, observer, cancel));
        };
        let settings = &self.scene.solve;
        let refinement = Refinement { tolerance: settings.tolerance, budget: settings.budget };
        let (mesh, solution) = solve_adaptive(self.scene, plan.clone(), refinement, &self.config, observer, cancel);
        let (radiosity, receiver_radiosity) = resample(&mesh, &solution.receiver_radiosity, &self.mesh);
        (Some(mesh), Solution { radiosity, receiver_radiosity, stats: solution.stats })
    }
}

/// Whether a solve that stopped with `stats` has a result to show.
fn ended<E>(stats: &SolveStats) -> Result<(), Stopped<E>> {
    if stats.stop == Stop::Cancelled {
        return Err(Stopped::Cancelled);
    }
    match stats.divergence() {
        Some(message) => Err(Stopped::Diverged(message)),
        None => Ok(()),
    }
}

/// The solver's observer for a run: progress to the caller's [`Watch`], snapshots to
/// the frames.
struct Watching<'w, 'f> {
    watch: &'w mut dyn Watch,
    frames: Option<&'f mut dyn Observer>,
}

impl Observer for Watching<'_, '_> {
    fn progress(&mut self, progress: &Progress) {
        self.watch.progress(progress);
    }

    fn snapshot(&mut self, shots: u64, solver: &Solver) {
        if let Some(frames) = &mut self.frames {
            frames.snapshot(shots, solver);
        }
    }
}
