//! `gnrad render FILE`: solve a scene, write its camera's image (or another of a run's
//! outputs, picked by the output file's extension), with `--mesh` the image with the
//! solver's mesh drawn over it, and, with the camera's `iteration N`,
//! an intermediate frame every N shots (named by `render::frame_name`; with
//! `--skip-frames`, those that would slow the solve by more than 2% are skipped).

use std::fs::File;
use std::io::{BufWriter, IsTerminal as _, Write as _};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::{Duration, Instant};

use anyhow::Context as _;
use indicatif::{ProgressBar, ProgressStyle};

use super::{with_scene, LimitArgs};
use crate::export::Output;
use crate::pipeline::{Pipeline, Watch};
use crate::render::{encode_png, frame_name, write_frame, write_ppm, Backlog, Format, Image, ImageError};
use crate::scene::SolveSettings;
use crate::solve::{Cancel, Progress, SolveStats};

#[derive(Debug, clap::Args)]
pub struct RenderArgs {
    /// The Gn script to render.
    pub file: PathBuf,
    /// The file to write; its extension picks which of the run's outputs it is: the
    /// image (.png, .ppm) or another (an unknown extension lists them). Default: the
    /// camera's `output` label, in the current directory.
    #[arg(short, long, value_name = "OUT.png|OUT.ppm|...")]
    pub output: Option<PathBuf>,
    /// Also write the final image with the solver's mesh drawn over it (the edges of its
    /// elements, and more strongly of its shooting patches), as PNG or PPM.
    #[arg(long, value_name = "OUT.png|OUT.ppm")]
    pub mesh: Option<PathBuf>,
    /// Where intermediate frames go (created if missing). Default: next to the output.
    #[arg(long, value_name = "DIR")]
    pub frames: Option<PathBuf>,
    /// Skip intermediate frames that would take more than 2% of the solve's time (the
    /// first two and the last always come), as the service does. Without it every
    /// frame is written, and the solve waits for them if it must.
    #[arg(long)]
    pub skip_frames: bool,
    /// Worker threads for the solve and the render (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    #[command(flatten)]
    pub limits: LimitArgs,
}

pub fn run(args: &RenderArgs) -> anyhow::Result<ExitCode> {
    with_scene(&args.file, &args.limits.limits(), |scene| {
        let output = args.output.clone().unwrap_or_else(|| PathBuf::from(&scene.camera.output));
        let name = output
            .file_name()
            .and_then(|n| n.to_str())
            .with_context(|| format!("{} is not a file name", output.display()))?
            .to_string();
        // Refuse a bad output name before spending the solve on it.
        let kind = Output::by_extension(&name)?;
        // Frames are images: in the output's format if it is one, else PNG.
        let (frame_format, frame_base) = match Format::from_name(&name) {
            Ok(format) => (format, name.clone()),
            Err(_) => (Format::Png, Path::new(&name).with_extension("png").to_string_lossy().into_owned()),
        };
        let frames_dir = match &args.frames {
            Some(dir) => dir.clone(),
            None => output.parent().map(Path::to_path_buf).unwrap_or_default(),
        };
        if let Some(dir) = output.parent().filter(|d| !d.as_os_str().is_empty()) {
            anyhow::ensure!(dir.is_dir(), "cannot write {}: {} is not a directory", output.display(), dir.display());
        }
        let mesh = args.mesh.as_deref().map(mesh_output).transpose()?;
        let want_frames = scene.camera.iteration > 0;
        if want_frames && args.frames.is_some() {
            std::fs::create_dir_all(&frames_dir).with_context(|| format!("cannot create {}", frames_dir.display()))?;
        }
        let pool = super::thread_pool(args.threads)?;
        let pipeline = Pipeline::new(&scene);
        pool.install(|| {
            let mut frames_written = 0u64;
            // A frame that cannot be written stops the solve: a failed run.
            let sink = |shots: u64, image: Image| {
                write_frame_file(&frames_dir.join(frame_name(&frame_base, shots)), &image, frame_format)?;
                frames_written += 1;
                anyhow::Ok(())
            };
            // Every frame, the solve waiting for the frame thread if it must; or, with
            // --skip-frames, frames skipped rather than slow it.
            let backlog = if args.skip_frames { Backlog::Skip } else { Backlog::Wait };
            let mut reporter = Reporter::new(&scene.solve);
            let rendered = pipeline.render(backlog, sink, &mut reporter, &Cancel::new()).map_err(super::stopped)?;
            let bytes = (kind.encode)(&pipeline.product(&rendered))
                .with_context(|| format!("cannot write {}", output.display()))?;
            write_bytes(&output, &bytes)?;
            let mut wrote = output.display().to_string();
            if let Some((path, format)) = &mesh {
                let bytes = image_bytes(&pipeline.product(&rendered).mesh_overlay(), *format)
                    .with_context(|| format!("cannot write {}", path.display()))?;
                write_bytes(path, &bytes)?;
                wrote = format!("{wrote} and {}", path.display());
            }
            let st = &rendered.solution.stats;
            let frames = if want_frames {
                let dir = if frames_dir.as_os_str().is_empty() { Path::new(".") } else { &frames_dir };
                format!(", {frames_written} frames in {}", dir.display())
            } else {
                String::new()
            };
            println!(
                "shots {} ({:?}), unshot fraction {:.5}, solve {:.2} s, render {:.2} s: wrote {}{frames}",
                st.shots, st.stop, st.unshot_fraction, st.seconds, rendered.render_seconds, wrote
            );
            Ok(ExitCode::SUCCESS)
        })
    })
}

/// Writes the frame `image` to `path` in `format`.
fn write_frame_file(path: &Path, image: &Image, format: Format) -> anyhow::Result<()> {
    let file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    write_frame(image, format, BufWriter::new(file)).with_context(|| format!("cannot write {}", path.display()))
}

/// The overlay's file and format, checked before the solve: a `.png` or `.ppm` name in a
/// directory that exists.
fn mesh_output(path: &Path) -> anyhow::Result<(PathBuf, Format)> {
    let name =
        path.file_name().and_then(|n| n.to_str()).with_context(|| format!("{} is not a file name", path.display()))?;
    let format = Format::from_name(name).with_context(|| format!("--mesh {}", path.display()))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        anyhow::ensure!(dir.is_dir(), "cannot write {}: {} is not a directory", path.display(), dir.display());
    }
    Ok((path.to_path_buf(), format))
}

/// Writes `bytes` to `path`.
fn write_bytes(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let mut file = File::create(path).with_context(|| format!("cannot create {}", path.display()))?;
    file.write_all(bytes).and_then(|()| file.flush()).with_context(|| format!("cannot write {}", path.display()))
}

/// A final image's bytes in `format`.
fn image_bytes(image: &Image, format: Format) -> Result<Vec<u8>, ImageError> {
    match format {
        Format::Png => encode_png(image),
        Format::Ppm => {
            let mut bytes = Vec::new();
            write_ppm(image, &mut bytes)?;
            Ok(bytes)
        }
    }
}

/// Solve progress on stderr: a bar when stderr is a terminal, else a line a second.
struct Reporter {
    bar: Option<ProgressBar>,
    threshold: f64,
    max_shots: Option<u64>,
    last_line: Option<Instant>,
}

impl Reporter {
    fn new(settings: &SolveSettings) -> Reporter {
        let bar = std::io::stderr().is_terminal().then(|| {
            let style = ProgressStyle::with_template("{spinner} [{bar:30}] {msg}")
                .unwrap_or_else(|_| ProgressStyle::default_bar());
            let bar = ProgressBar::new(1000).with_style(style.progress_chars("=> "));
            bar.enable_steady_tick(Duration::from_millis(200));
            bar
        });
        Reporter { bar, threshold: settings.threshold, max_shots: settings.max_shots, last_line: None }
    }
}

impl Watch for Reporter {
    fn progress(&mut self, p: &Progress) {
        let done = p.fraction_done(self.threshold, self.max_shots);
        let eta =
            if done > 0.0 { format_duration(p.elapsed.as_secs_f64() * (1.0 - done) / done) } else { "?".to_string() };
        let message =
            format!("shots {}, unshot {:.5} (stop at {}), eta {eta}", p.shots, p.unshot_fraction, self.threshold);
        match &self.bar {
            Some(bar) => {
                bar.set_position((done * 1000.0) as u64);
                bar.set_message(message);
            }
            None => {
                if self.last_line.is_none_or(|t| t.elapsed() >= Duration::from_secs(1)) {
                    self.last_line = Some(Instant::now());
                    eprintln!("gnrad: {message}");
                }
            }
        }
    }

    fn solved(&mut self, _stats: &SolveStats) {
        if let Some(bar) = &self.bar {
            bar.finish_and_clear();
        }
    }
}

fn format_duration(seconds: f64) -> String {
    if !seconds.is_finite() {
        return "?".to_string();
    }
    let s = seconds.round() as u64;
    if s >= 60 {
        format!("{}m{:02}s", s / 60, s % 60)
    } else {
        format!("{s}s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_read_as_minutes_and_seconds() {
        assert_eq!(format_duration(125.4), "2m05s");
        assert_eq!(format_duration(42.0), "42s");
        assert_eq!(format_duration(f64::INFINITY), "?");
    }
}
