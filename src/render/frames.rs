//! Intermediate frames: with the camera's `iteration N`, an image every N shots, of the
//! solution so far, with the ambient estimate added when the camera says `addambient`.
//!
//! A frame is named after the output with the shot number inserted before the extension,
//! as the seed did: `cornell.png` at shot 40 is `cornell.40.png`; a name without an
//! extension gets `.40` appended.
//!
//! Frames are gathered through a [`ViewPlan`] (built once per job, the cost of one
//! ray-cast image; bit-identical to ray casting), so one costs milliseconds, not a ray
//! cast per sample. [`FrameObserver`] renders them on the solving thread;
//! [`with_frame_thread`] renders them, and hands them to their sink (which encodes and
//! stores or writes them), on a thread of its own, so the solve only copies the displayed
//! radiosity every N shots. While the solve runs, frames take at most [`FRAME_SHARE`] of
//! its time; the others wait, to come after it ([`Backlog::Wait`]: every frame; the solve
//! waits only with [`WAIT_QUEUE`] waiting), or are skipped ([`Backlog::Skip`]: the newest
//! of them replaces the last of [`FRAME_QUEUE`] waiting).

use std::borrow::Cow;
use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use glam::DVec3;

use super::{Image, Renderer, ViewPlan};
use crate::solve::{Cancel, Observer, Solver};

/// The file name of the frame at `shots` for output file name `output` (a file name, not
/// a path: a dot in a directory name would be taken for the extension).
pub fn frame_name(output: &str, shots: u64) -> String {
    match output.rfind('.') {
        Some(dot) if dot > 0 => format!("{}.{shots}{}", &output[..dot], &output[dot..]),
        _ => format!("{output}.{shots}"),
    }
}

/// What an intermediate image shows of a solve in progress: the radiosity per receiver
/// (element resolution; one per patch where no surface has `elements`), with the ambient
/// estimate added if asked. [`Renderer::render`] takes it as it is.
pub fn displayed_radiosity<'s>(solver: &'s Solver, add_ambient: bool) -> Cow<'s, [DVec3]> {
    if add_ambient {
        Cow::Owned(solver.receiver_radiosity_with_ambient())
    } else {
        Cow::Owned(solver.receiver_radiosity())
    }
}

/// How a job's frames are made: a view at the camera's size (or another), through a
/// view plan when the view is small enough for one ([`ViewPlan::MAX_SAMPLES`]), else ray
/// cast.
pub struct Frames<'a> {
    renderer: &'a Renderer<'a>,
    size: Option<(u32, u32)>,
    plan: Option<ViewPlan<'a>>,
}

impl<'a> Frames<'a> {
    /// Frames of `renderer`'s camera at its size, or at `size`. Builds the view plan here,
    /// rows in parallel: the cost of one ray-cast image, once.
    pub fn new(renderer: &'a Renderer<'a>, size: Option<(u32, u32)>) -> Frames<'a> {
        let plan = ViewPlan::new(renderer, renderer.mesh().receiver_count(), size);
        Frames { renderer, size, plan }
    }

    /// Frames ray cast one by one, without a plan (the seed's way).
    pub fn ray_cast(renderer: &'a Renderer<'a>, size: Option<(u32, u32)>) -> Frames<'a> {
        Frames { renderer, size, plan: None }
    }

    pub fn renderer(&self) -> &'a Renderer<'a> {
        self.renderer
    }

    /// The view plan, if the frames have one.
    pub fn plan(&self) -> Option<&ViewPlan<'a>> {
        self.plan.as_ref()
    }

    /// The plan, if it reads `radiosity` (one value per receiver).
    fn plan_for(&self, radiosity: &[DVec3]) -> Option<&ViewPlan<'a>> {
        self.plan.as_ref().filter(|plan| plan.values() == radiosity.len())
    }

    /// The frame of `radiosity` (one value per patch or per receiver), rows in parallel.
    pub fn render(&self, radiosity: &[DVec3]) -> Image {
        match self.plan_for(radiosity) {
            Some(plan) => plan.par_render(radiosity),
            None => self.renderer.render(radiosity, self.size),
        }
    }

    /// The final image of `radiosity` at the camera's size: through the plan if it is
    /// of that size (the same pixels as ray casting, without casting a ray), else ray
    /// cast.
    pub fn final_image(&self, radiosity: &[DVec3]) -> Image {
        let camera = &self.renderer.scene().camera;
        match self.plan_for(radiosity).filter(|plan| plan.size() == (camera.width, camera.height)) {
            Some(plan) => plan.par_render(radiosity),
            None => self.renderer.render(radiosity, None),
        }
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
        let radiosity = displayed_radiosity(solver, self.frames.renderer.scene().camera.add_ambient);
        self.frames.render(&radiosity)
    }
}

impl<F: FnMut(u64, Image)> Observer for FrameObserver<'_, F> {
    fn snapshot(&mut self, shots: u64, solver: &Solver) {
        let image = self.frame(solver);
        (self.sink)(shots, image);
    }
}

/// Frames a frame thread holds at most, waiting to be rendered (each is the displayed
/// radiosity, 24 bytes a receiver, or a ray-cast image). Three, so that with
/// [`Backlog::Skip`] the first two frames are kept whenever the frame thread starts.
pub const FRAME_QUEUE: usize = 3;

/// With [`Backlog::Wait`], frames waiting at most (fewer if they hold more than
/// [`WAIT_QUEUE_BYTES`], but at least [`FRAME_QUEUE`]): beyond it the solve waits for
/// the frame thread, which then renders frames whatever their share.
pub const WAIT_QUEUE: usize = 32;

/// With [`Backlog::Wait`], the most bytes of displayed radiosity waiting (32 frames of
/// 100k receivers hold 77 MB).
pub const WAIT_QUEUE_BYTES: usize = 128 << 20;

/// The share of the solve's time that rendering and sinking frames may take while it
/// runs (on the frame thread, which competes with the solve for cores and caches: on two
/// cores, a frame thread free to render every frame slowed a 30k solve by 14%).
pub const FRAME_SHARE: f64 = 0.02;

/// What a frame thread does when frames come faster than it renders them.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backlog {
    /// Every frame is rendered: as many as [`FRAME_SHARE`] allows while the solve runs,
    /// the rest once it ends; with [`WAIT_QUEUE`] frames waiting the solve waits for the
    /// frame thread (`gnrad render` by default).
    Wait,
    /// The solve never waits, and frames take at most [`FRAME_SHARE`] of its time: the
    /// frame thread starts a frame only while its frames so far have taken no more, and
    /// with [`FRAME_QUEUE`] frames waiting the newest replaces the last waiting one. So
    /// the first two frames always come, then as many as the share allows, and the
    /// newest frame when the solve ends (the service and `gnrad render`).
    Skip,
}

enum Pending {
    /// The displayed radiosity, to gather through the plan.
    Radiosity(u64, Vec<DVec3>),
    /// A frame ray cast on the solving thread (the view has no plan).
    Image(u64, Image),
}

impl Pending {
    /// The bytes it holds.
    fn bytes(&self) -> usize {
        match self {
            Pending::Radiosity(_, radiosity) => std::mem::size_of_val(radiosity.as_slice()),
            Pending::Image(_, image) => std::mem::size_of_val(image.pixels.as_slice()),
        }
    }
}

struct QueueState {
    pending: VecDeque<Pending>,
    /// The bytes `pending` holds (its bound with [`Backlog::Wait`]).
    bytes: usize,
    /// The solve is waiting for room in `pending` ([`Backlog::Wait`]).
    solver_waiting: bool,
    /// No more frames will come.
    closed: bool,
    /// The frame thread has stopped (it panicked): frames are dropped.
    gone: bool,
    /// When the frames began, and the time spent rendering and sinking them so far.
    started: Instant,
    busy: Duration,
}

/// The bounded queue between the solving thread and the frame thread.
struct Queue {
    state: Mutex<QueueState>,
    to_renderer: Condvar,
    to_solver: Condvar,
    backlog: Backlog,
}

impl Queue {
    fn new(backlog: Backlog) -> Queue {
        let state = QueueState {
            pending: VecDeque::new(),
            bytes: 0,
            solver_waiting: false,
            closed: false,
            gone: false,
            started: Instant::now(),
            busy: Duration::ZERO,
        };
        Queue { state: Mutex::new(state), to_renderer: Condvar::new(), to_solver: Condvar::new(), backlog }
    }

    fn lock(&self) -> MutexGuard<'_, QueueState> {
        // The state stays consistent whoever panicked holding it.
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// When the next frame may start: once the frames' time is within the share; at once
    /// when the solve has ended or waits for room.
    fn not_before(&self, state: &QueueState) -> Option<Instant> {
        (!state.closed && !state.solver_waiting).then(|| state.started + state.busy.div_f64(FRAME_SHARE))
    }

    /// Whether a frame ray cast on the solving thread is to be made now: every one with
    /// [`Backlog::Wait`], else once it is within the share.
    fn due(&self) -> bool {
        let state = self.lock();
        self.backlog == Backlog::Wait || self.not_before(&state).is_none_or(|t| Instant::now() >= t)
    }

    /// Counts `spent` into the frames' time.
    fn spent(&self, spent: Duration) {
        self.lock().busy += spent;
    }

    /// Whether one more frame of `bytes` may wait.
    fn has_room(&self, state: &QueueState, bytes: usize) -> bool {
        let waiting = state.pending.len();
        match self.backlog {
            Backlog::Skip => waiting < FRAME_QUEUE,
            Backlog::Wait => waiting < FRAME_QUEUE || (waiting < WAIT_QUEUE && state.bytes + bytes <= WAIT_QUEUE_BYTES),
        }
    }

    fn push(&self, item: Pending) {
        let bytes = item.bytes();
        let mut state = self.lock();
        loop {
            if state.gone {
                return;
            }
            if self.has_room(&state, bytes) {
                state.pending.push_back(item);
                state.bytes += bytes;
                self.to_renderer.notify_one();
                return;
            }
            match (self.backlog, state.pending.back_mut()) {
                (Backlog::Skip, Some(last)) => {
                    let replaced = std::mem::replace(last, item).bytes();
                    state.bytes = state.bytes - replaced + bytes;
                    return;
                }
                _ => {
                    state.solver_waiting = true;
                    self.to_renderer.notify_one();
                    state = self.to_solver.wait(state).unwrap_or_else(|e| e.into_inner());
                    state.solver_waiting = false;
                }
            }
        }
    }

    /// The next frame, once it is due; `None` once the queue is closed and empty. Once
    /// closed, the frames left are due at once.
    fn pop(&self) -> Option<Pending> {
        let mut state = self.lock();
        loop {
            let wait = self.not_before(&state).and_then(|t| t.checked_duration_since(Instant::now()));
            if let Some(wait) = wait {
                state = self.to_renderer.wait_timeout(state, wait).unwrap_or_else(|e| e.into_inner()).0;
                continue;
            }
            if let Some(item) = state.pending.pop_front() {
                state.bytes -= item.bytes();
                self.to_solver.notify_one();
                return Some(item);
            }
            if state.closed {
                return None;
            }
            state = self.to_renderer.wait(state).unwrap_or_else(|e| e.into_inner());
        }
    }

    fn close(&self) {
        self.lock().closed = true;
        self.to_renderer.notify_all();
    }

    fn leave(&self) {
        let mut state = self.lock();
        state.gone = true;
        state.pending.clear();
        state.bytes = 0;
        self.to_solver.notify_all();
    }
}

/// Closes the queue when dropped (also when the solve panics, so the frame thread ends).
struct CloseOnDrop<'q>(&'q Queue);

impl Drop for CloseOnDrop<'_> {
    fn drop(&mut self) {
        self.0.close();
    }
}

/// Marks the frame thread gone when dropped (also when it panics, so the solve never
/// waits for it).
struct LeaveOnDrop<'q>(&'q Queue);

impl Drop for LeaveOnDrop<'_> {
    fn drop(&mut self) {
        self.0.leave();
    }
}

/// The solving thread's end of a frame thread: an [`Observer`] whose snapshots copy the
/// displayed radiosity and queue it (or, for a view without a plan, ray cast the frame
/// here, if it is due, and queue the image).
pub struct FrameFeed<'a, F> {
    frames: &'a Frames<'a>,
    queue: &'a Queue,
    /// The sink, shared with the frame thread; used here only if that thread could not
    /// be started (frames are then rendered on the solving thread).
    sink: &'a Mutex<F>,
    inline: bool,
}

impl<F: FnMut(u64, Image)> Observer for FrameFeed<'_, F> {
    fn snapshot(&mut self, shots: u64, solver: &Solver) {
        let add_ambient = self.frames.renderer.scene().camera.add_ambient;
        if self.inline {
            let image = self.frames.render(&displayed_radiosity(solver, add_ambient));
            (self.sink.lock().unwrap_or_else(|e| e.into_inner()))(shots, image);
            return;
        }
        let radiosity = displayed_radiosity(solver, add_ambient);
        let item = if self.frames.plan_for(&radiosity).is_some() {
            Pending::Radiosity(shots, radiosity.into_owned())
        } else if self.queue.due() {
            let start = Instant::now();
            let image = self.frames.render(&radiosity);
            self.queue.spent(start.elapsed());
            Pending::Image(shots, image)
        } else {
            return;
        };
        self.queue.push(item);
    }
}

/// Runs `solve` (given the [`Observer`] that feeds the frames: combine it with others as
/// needed) while a thread of its own renders `frames` and hands each, with its shot
/// number, to `sink`, in shot order, as `backlog` says. Returns once the solve has
/// returned and the frame thread has handled the frames still queued (at most
/// [`FRAME_QUEUE`]), so every frame is in `sink` by then. Frames still queued once
/// `cancel` is set are dropped.
///
/// The frame thread gathers on itself, never through the rayon pool (a solve waiting on
/// a full queue may hold the pool's threads). If it cannot be started, frames are
/// rendered on the solving thread. A panic in `sink` or the frame thread stops the
/// frames and is resumed here once the solve is done.
pub fn with_frame_thread<'a, F, R>(
    frames: &'a Frames<'a>,
    backlog: Backlog,
    cancel: &Cancel,
    sink: F,
    solve: impl FnOnce(&mut FrameFeed<'_, F>) -> R,
) -> R
where
    F: FnMut(u64, Image) + Send,
{
    let queue = Queue::new(backlog);
    let sink = Mutex::new(sink);
    std::thread::scope(|scope| {
        let (queue, sink) = (&queue, &sink);
        let thread = std::thread::Builder::new()
            .name("gnrad-frames".into())
            .spawn_scoped(scope, move || {
                let _leave = LeaveOnDrop(queue);
                while let Some(item) = queue.pop() {
                    if cancel.is_cancelled() {
                        continue;
                    }
                    let start = Instant::now();
                    let (shots, image) = match item {
                        Pending::Radiosity(shots, radiosity) => match frames.plan_for(&radiosity) {
                            Some(plan) => (shots, plan.render(&radiosity)),
                            None => continue,
                        },
                        Pending::Image(shots, image) => (shots, image),
                    };
                    (sink.lock().unwrap_or_else(|e| e.into_inner()))(shots, image);
                    queue.spent(start.elapsed());
                }
            })
            .ok();
        let mut feed = FrameFeed { frames, queue, sink, inline: thread.is_none() };
        let result = {
            let _close = CloseOnDrop(queue);
            solve(&mut feed)
        };
        if let Some(Err(panic)) = thread.map(|t| t.join()) {
            std::panic::resume_unwind(panic);
        }
        result
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Mesh;
    use crate::scene::{Limits, Scene};
    use crate::solve::{SolveConfig, Stop};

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
    ) -> (Vec<(u64, Image)>, crate::solve::Solution) {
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
        // The same frames as the seed's way: ray cast on the solving thread.
        let mesh = Mesh::new(&scene);
        let renderer = Renderer::new(&scene, &mesh);
        let mut cast = Vec::new();
        let mut observer =
            FrameObserver::with_frames(Frames::ray_cast(&renderer, None), |s, image| cast.push((s, image)));
        Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut observer, &Cancel::new());
        assert_eq!(got, cast);
        // With the ambient estimate too.
        let mut ambient = scene.clone();
        ambient.camera.add_ambient = true;
        let (got, _) = threaded(&ambient, Backlog::Wait, &Cancel::new(), |_, _| {});
        let renderer = Renderer::new(&ambient, &mesh);
        let mut cast = Vec::new();
        let mut observer =
            FrameObserver::with_frames(Frames::ray_cast(&renderer, None), |s, image| cast.push((s, image)));
        Solver::new(&ambient, &mesh).run(&SolveConfig::from_scene(&ambient), &mut observer, &Cancel::new());
        assert_eq!(got, cast);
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

    #[test]
    fn final_images_through_the_plan_equal_ray_cast_images() {
        let scene = room(5, 30);
        let mesh = Mesh::new(&scene);
        let renderer = Renderer::new(&scene, &mesh);
        let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
        let frames = Frames::new(&renderer, None);
        assert!(frames.plan().is_some());
        for radiosity in [&solution.receiver_radiosity, &solution.radiosity] {
            assert_eq!(frames.final_image(radiosity), renderer.render(radiosity, None));
        }
        // A plan of another size is not used for the final image.
        let small = Frames::new(&renderer, Some((8, 6)));
        assert_eq!(
            small.final_image(&solution.receiver_radiosity),
            renderer.render(&solution.receiver_radiosity, None)
        );
        assert_eq!(
            small.render(&solution.receiver_radiosity),
            renderer.render(&solution.receiver_radiosity, Some((8, 6)))
        );
    }

    #[test]
    fn frame_names_insert_the_shot_count_before_the_extension() {
        assert_eq!(frame_name("cornell.png", 40), "cornell.40.png");
        assert_eq!(frame_name("a.b.ppm", 7), "a.b.7.ppm");
        assert_eq!(frame_name("plain", 120), "plain.120");
    }
}
