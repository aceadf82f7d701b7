//! A frame thread: renders a solve's intermediate frames, and hands them to their sink
//! (which encodes and stores or writes them), on a thread of its own, so the solving
//! thread only copies the displayed radiosity every N shots into a bounded queue. While
//! the solve runs, frames take at most [`FRAME_SHARE`] of its time; the others wait, to
//! come after it ([`Backlog::Wait`]: every frame; the solve waits only with
//! [`WAIT_QUEUE`] waiting), or are skipped ([`Backlog::Skip`]: the newest of them
//! replaces the last of [`FRAME_QUEUE`] waiting).
//!
//! It knows nothing of the solver: it is fed plain radiosity slices ([`FrameFeed::push`])
//! and told by a predicate when the run is cancelled.

use std::collections::VecDeque;
use std::sync::{Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use glam::DVec3;

use super::frames::Frames;
use super::Image;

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

/// The solving thread's end of a frame thread: [`push`](FrameFeed::push) queues the
/// displayed radiosity of a frame (or, for a view without a plan, ray casts the frame
/// here, if it is due, and queues the image).
pub struct FrameFeed<'a, F> {
    frames: &'a Frames<'a>,
    queue: &'a Queue,
    /// The sink, shared with the frame thread; used here only if that thread could not
    /// be started (frames are then rendered on the solving thread).
    sink: &'a Mutex<F>,
    inline: bool,
}

impl<F: FnMut(u64, Image)> FrameFeed<'_, F> {
    /// Hands over the frame at `shots` of `radiosity` (what it shows: one value per
    /// receiver or per patch).
    pub fn push(&mut self, shots: u64, radiosity: Vec<DVec3>) {
        if self.inline {
            let image = self.frames.render(&radiosity);
            (self.sink.lock().unwrap_or_else(|e| e.into_inner()))(shots, image);
            return;
        }
        let item = if self.frames.plan_for(&radiosity).is_some() {
            Pending::Radiosity(shots, radiosity)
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

/// Runs `work` (which feeds the frames through the [`FrameFeed`] it is given) while a
/// thread of its own renders `frames` and hands each, with its shot number, to `sink`,
/// in shot order, as `backlog` says. Returns once `work` has returned and the frame
/// thread has handled the frames still queued (at most [`FRAME_QUEUE`] with `Skip`,
/// [`WAIT_QUEUE`] with `Wait`), so every frame is in `sink` by then. Frames still queued
/// once `cancelled` says so are dropped.
///
/// The frame thread gathers on itself, never through the rayon pool (a solve waiting on
/// a full queue may hold the pool's threads). If it cannot be started, frames are
/// rendered on the feeding thread. A panic in `sink` or the frame thread stops the
/// frames and is resumed here once `work` is done.
pub fn run<'a, F, R>(
    frames: &'a Frames<'a>,
    backlog: Backlog,
    cancelled: &(dyn Fn() -> bool + Sync),
    sink: F,
    work: impl FnOnce(&mut FrameFeed<'_, F>) -> R,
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
                    if cancelled() {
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
            work(&mut feed)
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
    use crate::render::frames::tests::room;
    use crate::render::Renderer;

    /// Frame `shots` of the test: every receiver at `shots`.
    fn frame(mesh: &Mesh, shots: u64) -> Vec<DVec3> {
        vec![DVec3::splat(shots as f64 / 100.0); mesh.receiver_count()]
    }

    #[test]
    fn a_slow_sink_with_skip_gets_the_first_two_and_the_newest_frames_in_order() {
        let scene = room();
        let mesh = Mesh::new(&scene);
        let renderer = Renderer::new(&scene, &mesh);
        let frames = Frames::new(&renderer, None);
        assert!(frames.plan().is_some());
        let mut got = Vec::new();
        let sink = |shots: u64, image: Image| {
            std::thread::sleep(Duration::from_millis(20));
            got.push((shots, image));
        };
        run(&frames, Backlog::Skip, &|| false, sink, |feed| {
            for shots in 1..=60 {
                feed.push(shots, frame(&mesh, shots));
            }
        });
        let shots: Vec<u64> = got.iter().map(|(s, _)| *s).collect();
        assert_eq!(shots[..2], [1, 2], "{shots:?}");
        assert_eq!(shots.last(), Some(&60), "{shots:?}");
        assert!(shots.windows(2).all(|w| w[0] < w[1]), "{shots:?}");
        assert!(shots.len() < 60, "{shots:?}");
        for (shots, image) in &got {
            assert_eq!(image, &frames.render(&frame(&mesh, *shots)), "frame {shots}");
        }
    }

    #[test]
    fn with_wait_every_frame_comes_and_a_cancelled_run_drops_the_queued_ones() {
        let scene = room();
        let mesh = Mesh::new(&scene);
        let renderer = Renderer::new(&scene, &mesh);
        let frames = Frames::new(&renderer, None);
        let mut got = Vec::new();
        run(
            &frames,
            Backlog::Wait,
            &|| false,
            |shots, _| got.push(shots),
            |feed| {
                for shots in 1..=20 {
                    feed.push(shots, frame(&mesh, shots));
                }
            },
        );
        assert_eq!(got, (1..=20).collect::<Vec<_>>());
        let mut none = Vec::new();
        run(&frames, Backlog::Wait, &|| true, |shots, _| none.push(shots), |feed| feed.push(1, frame(&mesh, 1)));
        assert!(none.is_empty());
    }
}
