//! The blocking worker pool: plain threads, never the async runtime's. Each claims a job,
//! solves it, renders its frames and final image, encodes them, and hands the bytes to
//! the store; the API only serves stored bytes.

use std::panic::{catch_unwind, AssertUnwindSafe};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use super::jobs::{Claim, Jobs};
use super::state::Outcome;
use crate::export::PatchesJson;
use crate::mesh::Mesh;
use crate::render::frames::{with_frame_thread, Backlog, Frames};
use crate::render::{encode_png, encode_png_fast, write_ppm, Image, Renderer};
use crate::solve::{Observer, Progress, SolveConfig, SolveStats, Solver, Stop};
use crate::store::{JobError, JobProgress, Results};

/// Progress reaches this node's readers at most this often (the database, less often).
const PROGRESS_EVERY: Duration = Duration::from_millis(100);

/// Starts `count` workers on `jobs`. They run until `jobs.shutdown()`.
pub fn spawn(count: usize, jobs: Arc<Jobs>) -> Vec<JoinHandle<()>> {
    (0..count)
        .filter_map(|k| {
            let jobs = jobs.clone();
            std::thread::Builder::new()
                .name(format!("gnrad-worker-{k}"))
                .spawn(move || {
                    // The worker's own solve threads: a solve run inside its pool hands
                    // work between threads it already runs on (from outside, each
                    // parallel step of a shot is a cold hand-off: 5-10% slower), and
                    // no other job's work can stall it.
                    let pool = rayon::ThreadPoolBuilder::new()
                        .thread_name(move |t| format!("gnrad-worker-{k}-solve-{t}"))
                        .build()
                        .map_err(|e| tracing::warn!("worker {k} solves on the shared pool: {e}"))
                        .ok();
                    while let Some(claim) = jobs.claim() {
                        match &pool {
                            Some(pool) => pool.install(|| run(&jobs, claim)),
                            None => run(&jobs, claim),
                        }
                    }
                })
                .map_err(|e| tracing::error!("cannot start worker {k}: {e}"))
                .ok()
        })
        .collect()
}

enum RunEnd {
    Done(Results),
    Stopped,
}

/// Runs one job; whatever happens in the solve (even a panic), the job ends in a state.
fn run(jobs: &Jobs, claim: Claim) {
    run_with(jobs, claim, solve_and_render)
}

fn run_with(jobs: &Jobs, claim: Claim, job: impl FnOnce(&Jobs, &Claim) -> Result<RunEnd, JobError>) {
    let id = claim.id;
    let started = Instant::now();
    let result = catch_unwind(AssertUnwindSafe(|| job(jobs, &claim)));
    jobs.observe_run(started.elapsed().as_secs_f64());
    let attempt = claim.attempt;
    match result {
        Ok(Ok(RunEnd::Done(results))) => jobs.finish(id, attempt, Outcome::Succeeded, Some(&results), None),
        Ok(Ok(RunEnd::Stopped)) if !jobs.still_held(id, attempt) => jobs.release(id, attempt),
        Ok(Ok(RunEnd::Stopped)) if jobs.is_shutting_down() && !jobs.cancel_requested(id) => jobs.release(id, attempt),
        Ok(Ok(RunEnd::Stopped)) => jobs.finish(id, attempt, Outcome::Canceled, None, None),
        Ok(Err(error)) => {
            tracing::error!(job = %id, code = %error.code, "job failed: {}", error.message);
            jobs.finish(id, attempt, Outcome::Failed, None, Some(error));
        }
        Err(panic) => {
            let message = panic
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| panic.downcast_ref::<String>().cloned())
                .unwrap_or_else(|| "unknown panic".to_string());
            tracing::error!(job = %id, "solve panicked: {message}");
            let error =
                JobError { code: "solve_panicked".into(), message: format!("internal error in the solver: {message}") };
            jobs.finish(id, attempt, Outcome::Failed, None, Some(error));
        }
    }
}

fn solve_and_render(jobs: &Jobs, claim: &Claim) -> Result<RunEnd, JobError> {
    let scene = &claim.scene;
    let mesh = Mesh::new(scene);
    let renderer = Renderer::new(scene, &mesh);
    let mut config = SolveConfig::from_scene(scene);
    config.settings.max_shots = Some(claim.max_shots);
    // Frames come from a view plan built once, here (about one ray-cast image), and are
    // gathered, encoded and stored on a frame thread while the solve goes on; a frame
    // thread that falls behind skips to the newest frame rather than slow the solve.
    let frames = (config.snapshot_every > 0).then(|| Frames::new(&renderer, None));
    let started = Instant::now();
    let solution = match &frames {
        Some(frames) => {
            let sink = |shots: u64, image: Image| store_frame(jobs, claim, shots, &image);
            with_frame_thread(frames, Backlog::Skip, &claim.cancel, sink, |feed| {
                let mut observer = JobObserver::new(jobs, claim, started, Some(feed));
                Solver::new(scene, &mesh).run(&config, &mut observer, &claim.cancel)
            })
        }
        None => {
            Solver::new(scene, &mesh).run(&config, &mut JobObserver::new(jobs, claim, started, None), &claim.cancel)
        }
    };
    JobObserver::new(jobs, claim, started, None).report(solution.stats.shots, solution.stats.unshot_fraction, true);
    if solution.stats.stop == Stop::Cancelled {
        return Ok(RunEnd::Stopped);
    }
    if let Some(error) = diverged(&solution.stats) {
        return Err(error);
    }
    let render_failed = |e: String| JobError { code: "render_failed".into(), message: e };
    let image = match &frames {
        Some(frames) => frames.final_image(&solution.receiver_radiosity),
        None => renderer.render(&solution.receiver_radiosity, None),
    };
    let png = encode_png(&image).map_err(|e| render_failed(e.to_string()))?;
    let mut ppm = Vec::with_capacity(image.pixels.len() * 3 + 20);
    write_ppm(&image, &mut ppm).map_err(|e| render_failed(e.to_string()))?;
    let patches_json =
        serde_json::to_vec(&PatchesJson::new(scene, &mesh, &solution)).map_err(|e| render_failed(e.to_string()))?;
    Ok(RunEnd::Done(Results { png, ppm, patches_json }))
}

/// The error of a job whose solve diverged (`Stop::Diverged`; retrying would only diverge
/// again).
fn diverged(stats: &SolveStats) -> Option<JobError> {
    stats.divergence().map(|message| JobError { code: "solve_diverged".into(), message })
}

/// Encodes a frame and stores it (on the frame thread).
fn store_frame(jobs: &Jobs, claim: &Claim, shots: u64, image: &Image) {
    match encode_png_fast(image) {
        Ok(png) => jobs.add_frame(claim.id, claim.attempt, shots, &png),
        Err(e) => tracing::warn!(job = %claim.id, "frame {shots} not encoded: {e}"),
    }
}

/// Reports a job's solve: throttled progress, and a frame every `iteration` shots
/// (through `frames`, the frame thread's feed).
struct JobObserver<'a, 'f> {
    jobs: &'a Jobs,
    claim: &'a Claim,
    frames: Option<&'f mut dyn Observer>,
    started: Instant,
    last_report: Option<Instant>,
    threshold: f64,
}

impl<'a, 'f> JobObserver<'a, 'f> {
    fn new(jobs: &'a Jobs, claim: &'a Claim, started: Instant, frames: Option<&'f mut dyn Observer>) -> Self {
        JobObserver { jobs, claim, frames, started, last_report: None, threshold: claim.scene.solve.threshold }
    }

    fn report(&mut self, shots: u64, unshot_fraction: f64, force: bool) {
        let now = Instant::now();
        if !force && self.last_report.is_some_and(|t| now - t < PROGRESS_EVERY) {
            return;
        }
        self.last_report = Some(now);
        let max_shots = self.claim.max_shots;
        let fraction = fraction_done(unshot_fraction, self.threshold, shots, max_shots);
        let elapsed = self.started.elapsed().as_secs_f64();
        let eta_s = (fraction > 0.01).then(|| elapsed * (1.0 - fraction) / fraction);
        let progress = JobProgress { shots, max_shots, unshot_fraction, fraction, eta_s };
        self.jobs.progress(self.claim.id, self.claim.attempt, progress, force);
    }
}

impl Observer for JobObserver<'_, '_> {
    fn progress(&mut self, p: &Progress) {
        self.report(p.shots, p.unshot_fraction, false);
    }

    fn snapshot(&mut self, shots: u64, solver: &Solver) {
        if let Some(frames) = &mut self.frames {
            frames.snapshot(shots, solver);
        }
        self.report(shots, solver.unshot_fraction(), false);
    }
}

/// Estimated fraction of the solve done: the unshot fraction falls roughly
/// geometrically from 1 to the threshold, so progress is measured on a log scale; a shot
/// limit, if nearer, takes over.
pub fn fraction_done(unshot_fraction: f64, threshold: f64, shots: u64, max_shots: u64) -> f64 {
    let by_energy = if unshot_fraction >= 1.0 || threshold >= 1.0 {
        0.0
    } else if unshot_fraction <= threshold {
        1.0
    } else {
        (unshot_fraction.ln() / threshold.ln()).clamp(0.0, 1.0)
    };
    let by_shots = if max_shots == 0 { 0.0 } else { (shots as f64 / max_shots as f64).min(1.0) };
    by_energy.max(by_shots)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Limits, Scene};
    use crate::service::state::Status;

    fn jobs() -> Arc<Jobs> {
        let backend = Arc::new(crate::store::sqlite::SqliteBackend::in_memory().unwrap());
        let config = super::super::jobs::JobsConfig {
            node: "test".into(),
            queue_limit: 4,
            retain_finished: 10,
            max_frames: 4,
            max_shots: 100,
            lease: Duration::from_secs(30),
            max_attempts: 3,
            progress_every: Duration::from_secs(1),
        };
        Jobs::new(backend, config).unwrap()
    }

    const TWOPATCH: &str = include_str!("../../scenes/twopatch.gn");

    fn twopatch() -> Scene {
        Scene::from_script(TWOPATCH, &Limits::default()).unwrap()
    }

    #[test]
    fn a_panicking_solve_fails_its_job_and_the_worker_goes_on() {
        let jobs = jobs();
        let first = jobs.submit(&twopatch(), TWOPATCH.into()).unwrap();
        let second = jobs.submit(&twopatch(), TWOPATCH.into()).unwrap();
        let claim = jobs.claim().unwrap();
        run_with(&jobs, claim, |_, _| panic!("boom"));
        let failed = jobs.get(first.id).unwrap().unwrap();
        assert_eq!(failed.status, Status::Failed);
        let error = failed.error.unwrap();
        assert_eq!(error.code, "solve_panicked");
        assert!(error.message.contains("boom"));
        // The same worker takes and finishes the next job.
        run(&jobs, jobs.claim().unwrap());
        assert_eq!(jobs.get(second.id).unwrap().unwrap().status, Status::Succeeded);
        assert!(!jobs.artifact(second.id, crate::store::IMAGE_PNG).unwrap().unwrap().is_empty());
    }

    #[test]
    fn a_diverged_solve_fails_its_job_with_solve_diverged_and_the_next_job_runs() {
        let jobs = jobs();
        let first = jobs.submit(&twopatch(), TWOPATCH.into()).unwrap();
        let second = jobs.submit(&twopatch(), TWOPATCH.into()).unwrap();
        let stats =
            SolveStats { shots: 7, unshot_fraction: f64::NAN, seconds: 0.1, receiver_updates: 0, stop: Stop::Diverged };
        run_with(&jobs, jobs.claim().unwrap(), |_, _| Err(diverged(&stats).unwrap()));
        let failed = jobs.get(first.id).unwrap().unwrap();
        assert_eq!(failed.status, Status::Failed);
        let error = failed.error.unwrap();
        assert_eq!(error.code, "solve_diverged");
        assert!(error.message.contains("after 7 shots"), "{}", error.message);
        run(&jobs, jobs.claim().unwrap());
        assert_eq!(jobs.get(second.id).unwrap().unwrap().status, Status::Succeeded);
    }

    #[test]
    fn fraction_is_logarithmic_in_the_unshot_fraction() {
        assert_eq!(fraction_done(1.0, 0.01, 0, 1000), 0.0);
        assert!((fraction_done(0.1, 0.01, 1, 1_000_000) - 0.5).abs() < 1e-12);
        assert_eq!(fraction_done(0.005, 0.01, 1, 1_000_000), 1.0);
        assert_eq!(fraction_done(0.9, 0.01, 500, 1000), 0.5);
    }
}
