//! The triangle BVH on one furnished room (`scenes/furnished-room.obj`, 62,644 triangles)
//! and at scale (`scripts/furnished-room.py --copies 16`: 1,002,304 triangles, generated
//! into the temporary directory on first use): build time, bytes a triangle, and
//! nearest-hit and any-hit rays a second on one and on all threads.
//!
//!     cargo bench --bench solve -- triangles

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::process::Command;
use std::time::Instant;

use glam::DVec3;
use gnrad::geom::{Ray, Triangle, TriangleBvh};
use rayon::prelude::*;

pub mod scale;

const COPIES: u32 = 16;
const RAYS: usize = 1_000_000;

pub fn run() {
    // One room (in the caches) and sixteen (a million triangles, in memory).
    scene_figures(Path::new("scenes/furnished-room.obj").to_path_buf(), 1);
    if let Some(path) = generated_rooms(COPIES) {
        scene_figures(path, COPIES);
    }
}

fn scene_figures(path: PathBuf, copies: u32) {
    let start = Instant::now();
    let Some(Mesh { vertices, faces, tris, rooms }) = read_obj(&path) else {
        println!("triangles: cannot read {}", path.display());
        return;
    };
    println!(
        "triangles/furnished-room x{copies}: {} triangles, read in {:.2} s (a minimal reader, not the scene's)",
        tris.len(),
        start.elapsed().as_secs_f64()
    );
    let before = peak_rss_kib();
    let (start, cpu) = (Instant::now(), cpu_seconds());
    let Some(bvh) = TriangleBvh::from_indexed(&vertices, &faces) else {
        println!("triangles: the OBJ's indices are out of range");
        return;
    };
    let (build, cpu) = (start.elapsed().as_secs_f64(), cpu_seconds() - cpu);
    let bytes = bvh.heap_bytes();
    println!(
        "triangles/bvh from_indexed    {build:8.3} s on {} threads ({cpu:.3} s of CPU), {:.1} bytes a triangle ({:.1} MB); peak RSS {} -> {} MiB",
        rayon::current_num_threads(),
        bytes as f64 / tris.len() as f64,
        bytes as f64 / 1e6,
        before / 1024,
        peak_rss_kib() / 1024
    );
    let (start, cpu) = (Instant::now(), cpu_seconds());
    let deduplicated = TriangleBvh::new(&tris);
    println!(
        "triangles/bvh new             {:8.3} s ({:.3} s of CPU; from Triangles, corners hashed), {:.1} bytes a triangle",
        start.elapsed().as_secs_f64(),
        cpu_seconds() - cpu,
        deduplicated.heap_bytes() as f64 / tris.len() as f64
    );
    drop(deduplicated);
    let (nearest, segments) = rays(&tris, &rooms);
    for threads in [1, rayon::current_num_threads()] {
        let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a thread pool");
        let (rate, hits) = pool.install(|| throughput(&nearest, |r| bvh.nearest(r, 1e-9, f64::INFINITY).is_some()));
        println!("triangles/nearest             {:8.2} M rays/s on {threads} threads ({:.1}% hit)", rate / 1e6, hits);
        let (rate, hits) =
            pool.install(|| throughput(&segments, |r| bvh.any_hit(r, 1e-9, 1.0 - 1e-9, |_| false).is_some()));
        println!(
            "triangles/any_hit segments    {:8.2} M rays/s on {threads} threads ({:.1}% blocked)",
            rate / 1e6,
            hits
        );
    }
}

/// Rays a second and the percentage `f` says yes to.
fn throughput(rays: &[Ray], f: impl Fn(&Ray) -> bool + Sync) -> (f64, f64) {
    let start = Instant::now();
    let yes = rays.par_chunks(4096).map(|c| c.iter().filter(|r| f(black_box(r))).count()).sum::<usize>();
    let s = start.elapsed().as_secs_f64();
    (rays.len() as f64 / s, 100.0 * yes as f64 / rays.len() as f64)
}

/// Radiosity-like rays: from a point on a random triangle into its front hemisphere
/// (nearest hits), and segments between points of two random triangles of one room
/// (shadow rays).
fn rays(tris: &[Triangle], rooms: &[usize]) -> (Vec<Ray>, Vec<Ray>) {
    let mut s = 0x2545_F491_4F6C_DD1Du64;
    let mut next = move || {
        s ^= s >> 12;
        s ^= s << 25;
        s ^= s >> 27;
        (s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    };
    let per_room = tris.len() / rooms.len().max(1);
    let point = |k: usize, next: &mut dyn FnMut() -> f64| {
        let (u, v) = (next(), next());
        let (u, v) = if u + v > 1.0 { (1.0 - u, 1.0 - v) } else { (u, v) };
        tris[k].point(u, v)
    };
    let mut nearest = Vec::with_capacity(RAYS);
    let mut segments = Vec::with_capacity(RAYS);
    for _ in 0..RAYS {
        let k = (next() * tris.len() as f64) as usize % tris.len();
        let n = tris[k].normal();
        let d = DVec3::new(next() - 0.5, next() - 0.5, next() - 0.5);
        let d = if d.dot(n) < 0.0 { d - 2.0 * d.dot(n) * n } else { d };
        nearest.push(Ray::new(point(k, &mut next), d));
        let room = k / per_room.max(1);
        let j = (room * per_room + (next() * per_room as f64) as usize).min(tris.len() - 1);
        let a = point(k, &mut next);
        segments.push(Ray::new(a, point(j, &mut next) - a));
    }
    (nearest, segments)
}

/// The OBJ of `copies` generated rooms (its script beside it), made on first use (needs
/// `python3`).
pub fn generated_rooms(copies: u32) -> Option<PathBuf> {
    let dir = std::env::temp_dir().join("gnrad-bench-triangles");
    let name = format!("rooms-{copies}");
    let path = dir.join(format!("{name}.obj"));
    if path.exists() {
        return Some(path);
    }
    let status = Command::new("python3")
        .args(["scripts/furnished-room.py", "--copies", &copies.to_string(), "--name", &name, "--out"])
        .arg(&dir)
        .status();
    match status {
        Ok(s) if s.success() => Some(path),
        other => {
            println!("triangles: skipped, scripts/furnished-room.py did not run ({other:?})");
            None
        }
    }
}

/// The benchmark's scene: positions, index triples, the same as `Triangle`s, and where
/// each room's triangles begin.
struct Mesh {
    vertices: Vec<DVec3>,
    faces: Vec<[u32; 3]>,
    tris: Vec<Triangle>,
    rooms: Vec<usize>,
}

/// The OBJ's `v` and `f` lines (faces fanned: the script writes convex ones) as
/// vertices and index triples, the same as `Triangle`s, and where each room's begin
/// (groups are named `rK_...`).
fn read_obj(path: &Path) -> Option<Mesh> {
    let text = std::fs::read_to_string(path).ok()?;
    let mut vertices = Vec::new();
    let mut tris = Vec::new();
    let mut faces = Vec::new();
    let mut rooms = Vec::new();
    let mut room = None;
    for line in text.lines() {
        let mut words = line.split_whitespace();
        match words.next() {
            Some("v") => {
                let c: Vec<f64> = words.map(|w| w.parse().ok()).collect::<Option<_>>()?;
                vertices.push(DVec3::new(*c.first()?, *c.get(1)?, *c.get(2)?));
            }
            Some("g") => {
                let r = words.next()?.split('_').next()?.to_string();
                if room.as_ref() != Some(&r) {
                    rooms.push(tris.len());
                    room = Some(r);
                }
            }
            Some("f") => {
                let idx: Vec<u32> = words.map(|w| w.parse::<u32>().ok()?.checked_sub(1)).collect::<Option<_>>()?;
                for k in 1..idx.len().saturating_sub(1) {
                    let p = |i: u32| vertices.get(i as usize).copied();
                    if let Some(t) = Triangle::new(p(idx[0])?, p(idx[k])?, p(idx[k + 1])?) {
                        tris.push(t);
                        faces.push([idx[0], idx[k], idx[k + 1]]);
                    }
                }
            }
            _ => {}
        }
    }
    Some(Mesh { vertices, faces, tris, rooms })
}

/// CPU seconds the process has used (all threads): on a machine others share, the
/// figure its wall time is taken from.
fn cpu_seconds() -> f64 {
    let mut t = libc::timespec { tv_sec: 0, tv_nsec: 0 };
    // SAFETY: clock_gettime writes one timespec through a valid pointer.
    let ok = unsafe { libc::clock_gettime(libc::CLOCK_PROCESS_CPUTIME_ID, &mut t) } == 0;
    if ok {
        t.tv_sec as f64 + t.tv_nsec as f64 * 1e-9
    } else {
        0.0
    }
}

/// The process's peak resident set (VmHWM), in KiB (0 where /proc is not there).
pub fn peak_rss_kib() -> u64 {
    let status = std::fs::read_to_string("/proc/self/status").unwrap_or_default();
    status
        .lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.trim().trim_end_matches("kB").trim().parse().ok())
        .unwrap_or(0)
}
