//! The solver's side of intermediate frames: what a frame shows of a solve in progress,
//! and the [`Observer`]s that render frames on the solving thread ([`FrameObserver`]) or
//! feed them to the render layer's frame thread ([`with_frame_thread`]).

use glam::DVec3;

use crate::mesh::{field, Mesh};
use crate::render::frame_thread::{self, FrameFeed};
use crate::render::{Backlog, Frames, Image, Renderer};
use crate::solve::{Cancel, Observer, Solver};

/// What an intermediate image shows of a solve in progress on the display mesh
/// `display`: the radiosity per receiver (element resolution; one per patch where no
/// surface has `elements`), with the ambient estimate added if asked, resampled from the
/// solver's own mesh where it has one (`mesh adaptive`). [`Renderer::render`] on
/// `display` takes it as it is.
pub fn displayed_radiosity(solver: &Solver, add_ambient: bool, display: &Mesh) -> Vec<DVec3> {
    let values = if add_ambient { solver.receiver_radiosity_with_ambient() } else { solver.receiver_radiosity() };
    if solver.mesh().plan.is_some() {
        field::resample(solver.mesh(), &values, display).1
    } else {
        values
    }
}

/// An [`Observer`] that renders a frame at every snapshot and hands it, with the shot
/// number, to `sink` (which writes it, keeps it, or sends it elsewhere). Rendering runs
/// on the solving thread, so the solve waits for each frame, as the seed's did (but a
/// frame is a gather through the view plan, not a ray cast, unless the view is too large
/// for a plan).
pub struct FrameObserver<'r, F> {
    frames: Frames<'r>,
    sink: F,
}

impl<'r, F: FnMut(u64, Image)> FrameObserver<'r, F> {
    /// Frames of `renderer`'s scene at the camera's size, or at `size` (builds their view
    /// plan: see [`Frames::new`]).
    pub fn new(renderer: &'r Renderer<'r>, size: Option<(u32, u32)>, sink: F) -> FrameObserver<'r, F> {
        FrameObserver { frames: Frames::new(renderer, size), sink }
    }

    /// Frames made as `frames` says.
    pub fn with_frames(frames: Frames<'r>, sink: F) -> FrameObserver<'r, F> {
        FrameObserver { frames, sink }
    }

    /// The frame for the solver's current state.
    pub fn frame(&self, solver: &Solver) -> Image {
        let renderer = self.frames.renderer();
        let radiosity = displayed_radiosity(solver, renderer.scene().camera.add_ambient, renderer.mesh());
        self.frames.render(&radiosity)
    }
}

impl<F: FnMut(u64, Image)> Observer for FrameObserver<'_, F> {
    fn snapshot(&mut self, shots: u64, solver: &Solver) {
        let image = self.frame(solver);
        (self.sink)(shots, image);
    }
}

/// The solving thread's end of a frame thread, as an [`Observer`]: each snapshot pushes
/// the displayed radiosity to the frame thread.
pub struct FeedObserver<'f, 'a, F> {
    feed: &'f mut FrameFeed<'a, F>,
    add_ambient: bool,
    display: &'f Mesh,
}

impl<F: FnMut(u64, Image)> Observer for FeedObserver<'_, '_, F> {
    fn snapshot(&mut self, shots: u64, solver: &Solver) {
        self.feed.push(shots, displayed_radiosity(solver, self.add_ambient, self.display));
    }
}

/// Runs `solve` (given the [`Observer`] that feeds the frames: combine it with others as
/// needed) while a frame thread renders `frames` and hands each, with its shot number,
/// to `sink`, in shot order, as `backlog` says (see [`frame_thread::run`]). Frames still
/// queued once `cancel` is set are dropped.
pub fn with_frame_thread<'a, F, R>(
    frames: &'a Frames<'a>,
    backlog: Backlog,
    cancel: &Cancel,
    sink: F,
    solve: impl FnOnce(&mut FeedObserver<'_, '_, F>) -> R,
) -> R
where
    F: FnMut(u64, Image) + Send,
{
    let add_ambient = frames.renderer().scene().camera.add_ambient;
    let display = frames.renderer().mesh();
    let cancelled = || cancel.is_cancelled();
    frame_thread::run(frames, backlog, &cancelled, sink, |feed| solve(&mut FeedObserver { feed, add_ambient, display }))
}

#[cfg(test)]
mod tests {
    use std::time::{Duration, Instant};

    use super::*;
    use crate::mesh::Mesh;
    use crate::render::frame_thread::WAIT_QUEUE;
    use crate::scene::{Limits, Scene};
    use crate::solve::{Solution, SolveConfig, Stop};

    /// A lit room: Gouraud walls (one with elements), a flat floor; a frame every
    /// `iteration` shots, `shots` shots.
    fn room(iteration: u64, shots: u64) -> Scene {
        let src = format!(
            "gn_material white radiosity reflect 0.7 0.7 0.7 shade gouraud\n\
             gn_material floor radiosity reflect 0.5 0.4 0.3\n\
             gn_material lamp radiosity reflect 0 0 0 emission 8 8 8\n\
             gn_model floor recsurface {{{{0 0 0}} {{0 0 1}} {{1 0 0}}}} subdivide 6 6 material floor\n\
             gn_model back recsurface {{{{0 0 1}} {{0 1 1}} {{1 0 1}}}} subdivide 3 3 elements 3 3 material white\n\
             gn_model left recsurface {{{{0 0 0}} {{0 1 0}} {{0 0 1}}}} subdivide 4 4 material white\n\
             gn_model lamp recsurface {{{{0.4 0.99 0.4}} {{0.6 0.99 0.4}} {{0.4 0.99 0.6}}}} material lamp\n\
             gn_camera cam eye 0.5 0.6 -1.2 lookat 0.5 0.4 0.5 fov 50 size 40 30 samples 2 iteration {iteration}\n\
             gn_render cam threshold 0.0001 maxshots {shots}\n"
        );
        Scene::from_script(&src, &Limits::default()).unwrap()
    }

    /// The frames that reach `sink` through a frame thread, and the solve.
    fn threaded(
        scene: &Scene,
        backlog: Backlog,
        cancel: &Cancel,
        mut sink: impl FnMut(u64, &Image) + Send,
    ) -> (Vec<(u64, Image)>, Solution) {
        let mesh = Mesh::new(scene);
        let renderer = Renderer::new(scene, &mesh);
        let frames = Frames::new(&renderer, None);
        assert!(frames.plan().is_some());
        let mut got = Vec::new();
        let solution = with_frame_thread(
            &frames,
            backlog,
            cancel,
            |shots, image: Image| {
                sink(shots, &image);
                got.push((shots, image));
            },
            |feed| Solver::new(scene, &mesh).run(&SolveConfig::from_scene(scene), feed, cancel),
        );
        (got, solution)
    }

    #[test]
    fn frames_from_a_frame_thread_arrive_at_every_iteration_and_equal_ray_cast_frames() {
        let scene = room(3, 20);
        let (got, solution) = threaded(&scene, Backlog::Wait, &Cancel::new(), |_, _| {});
        assert_eq!(solution.stats.shots, 20);
        let shots: Vec<u64> = got.iter().map(|(s, _)| *s).collect();
        assert_eq!(shots, [3, 6, 9, 12, 15, 18]);
        // The same frames as the seed's way, ray cast on the solving thread; with the
        // ambient estimate too.
        let mesh = Mesh::new(&scene);
        for add_ambient in [false, true] {
            let mut scene = scene.clone();
            scene.camera.add_ambient = add_ambient;
            let (got, _) = threaded(&scene, Backlog::Wait, &Cancel::new(), |_, _| {});
            let renderer = Renderer::new(&scene, &mesh);
            let mut cast = Vec::new();
            let mut observer =
                FrameObserver::with_frames(Frames::ray_cast(&renderer, None), |s, image| cast.push((s, image)));
            Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut observer, &Cancel::new());
            assert_eq!(got, cast, "add_ambient {add_ambient}");
        }
    }

    #[test]
    fn skipped_frames_keep_the_first_two_and_the_newest_in_shot_order() {
        // A sink far slower than the shots: most frames must be skipped.
        let scene = room(1, 60);
        let slow = |_: u64, _: &Image| std::thread::sleep(Duration::from_millis(20));
        let (got, solution) = threaded(&scene, Backlog::Skip, &Cancel::new(), slow);
        assert_eq!(solution.stats.shots, 60);
        let shots: Vec<u64> = got.iter().map(|(s, _)| *s).collect();
        assert_eq!(shots[..2], [1, 2], "{shots:?}");
        assert_eq!(shots.last(), Some(&60), "{shots:?}");
        assert!(shots.windows(2).all(|w| w[0] < w[1]), "{shots:?}");
        assert!(shots.len() < 60, "{shots:?}");
        // Whatever was skipped, each frame shows its own shot.
        let every = threaded(&scene, Backlog::Wait, &Cancel::new(), |_, _| {}).0;
        for (shot, image) in &got {
            assert_eq!(image, &every[*shot as usize - 1].1, "frame {shot}");
        }
    }

    #[test]
    fn every_frame_comes_yet_the_solve_never_waits_for_fewer_than_wait_queue_frames() {
        // The sink holds the frames until the solve has returned (or for 5 s): the
        // solve's 20 frames must all wait in the queue, not the solve for the sink.
        let scene = room(1, 20);
        const { assert!(20 < WAIT_QUEUE) };
        let mesh = Mesh::new(&scene);
        let renderer = Renderer::new(&scene, &mesh);
        let frames = Frames::new(&renderer, None);
        let solved = std::sync::atomic::AtomicBool::new(false);
        let mut after = Vec::new();
        let deadline = Instant::now() + Duration::from_secs(5);
        let sink = |shots: u64, _: Image| {
            while !solved.load(std::sync::atomic::Ordering::Acquire) && Instant::now() < deadline {
                std::thread::sleep(Duration::from_millis(1));
            }
            after.push((shots, solved.load(std::sync::atomic::Ordering::Acquire)));
        };
        let solution = with_frame_thread(&frames, Backlog::Wait, &Cancel::new(), sink, |feed| {
            let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), feed, &Cancel::new());
            solved.store(true, std::sync::atomic::Ordering::Release);
            solution
        });
        assert_eq!(solution.stats.shots, 20);
        assert_eq!(after, (1..=20).map(|s| (s, true)).collect::<Vec<_>>());
    }

    #[test]
    fn a_solve_cancelled_from_the_sink_stops_and_drops_the_queued_frames() {
        let scene = room(1, 200);
        let cancel = Cancel::new();
        let (got, solution) = threaded(&scene, Backlog::Wait, &cancel, |_, _| cancel.cancel());
        assert_eq!(solution.stats.stop, Stop::Cancelled);
        assert!(solution.stats.shots < 200);
        assert_eq!(got.len(), 1);
    }

    #[test]
    fn a_panicking_sink_reaches_the_caller_and_does_not_hang_the_solve() {
        let scene = room(1, 40);
        for backlog in [Backlog::Wait, Backlog::Skip] {
            let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                threaded(&scene, backlog, &Cancel::new(), |shots, _| assert!(shots < 2, "sink failed at {shots}"))
            }));
            let panic = result.expect_err("the sink's panic comes back");
            let message = panic.downcast_ref::<String>().cloned().unwrap_or_default();
            assert!(message.contains("sink failed at"), "{message}");
        }
    }
}
