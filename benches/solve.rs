//! Solver benchmarks: the form-factor kernel, one full shot, and whole Cornell-box solves
//! at about 1k, 10k and 50k patches with shadows 0 and 4. Prints figures; on a noisy
//! machine compare ratios within one run.
//!
//!     cargo bench --bench solve              # everything
//!     cargo bench --bench solve -- kernel    # only benchmarks whose name contains "kernel"
//!     cargo bench --bench solve -- triangles # the triangle BVH on a million triangles
//!     cargo bench --bench solve -- mesh-scale # load, solve and memory of a million triangles

use std::hint::black_box;
use std::time::Instant;

use glam::DVec3;
use gnrad::mesh::Mesh;
use gnrad::scene::{Limits, Scene};
use gnrad::solve::{formfactor::point_to_polygon, Cancel, SolveConfig, Solver};

mod triangles;

fn cornell(walls: u32, shadows: u32, threshold: f64) -> Scene {
    let src = std::fs::read_to_string("scenes/cornell.gn").expect("run from the crate root");
    let src = src
        .replace("set walls 16", &format!("set walls {walls}"))
        .replace("shadows 4", &format!("shadows {shadows}"))
        .replace("threshold 0.01", &format!("threshold {threshold} mesh fixed"));
    Scene::from_script(&src, &Limits::default()).expect("cornell.gn is valid")
}

fn kernel() {
    let quad =
        [DVec3::new(0.0, 0.0, 1.0), DVec3::new(0.0, 1.0, 1.0), DVec3::new(1.0, 1.0, 1.0), DVec3::new(1.0, 0.0, 1.0)];
    let normal = -DVec3::Z;
    let n = 2_000_000;
    let start = Instant::now();
    let mut sum = 0.0;
    for k in 0..n {
        let x = DVec3::new((k % 1000) as f64 * 1e-3, (k / 1000 % 1000) as f64 * 1e-3, 0.0);
        sum += point_to_polygon(black_box(x), DVec3::Z, black_box(&quad), normal);
    }
    let s = start.elapsed().as_secs_f64();
    black_box(sum);
    println!("kernel/point_to_polygon      {:8.1} ns per call", s / n as f64 * 1e9);
}

/// The vectorised form-factor row (`solve::kernel`): 8 receivers to one quadrilateral.
fn kernel_row() {
    use gnrad::solve::kernel::{Frame, Kernel, Polygon, LANES};
    let frame = Frame { origin: DVec3::ZERO, axis_x: DVec3::X, axis_y: DVec3::Y, normal: DVec3::Z };
    let corners =
        [DVec3::new(0.0, 0.0, 1.0), DVec3::new(0.0, 1.0, 1.0), DVec3::new(1.0, 1.0, 1.0), DVec3::new(1.0, 0.0, 1.0)];
    let poly = Polygon::new(&frame, &corners, -DVec3::Z, 10.0).expect("above the plane");
    #[cfg(target_arch = "x86_64")]
    let kernels = [Kernel::Portable, Kernel::Avx2, Kernel::detect()];
    #[cfg(not(target_arch = "x86_64"))]
    let kernels = [Kernel::Portable];
    for kernel in kernels {
        let n = 1_000_000;
        let mut x = [0.0; LANES];
        let y = [0.3; LANES];
        let mut out = [0.0; LANES];
        let mut sum = 0.0;
        let start = Instant::now();
        for k in 0..n {
            for (l, x) in x.iter_mut().enumerate() {
                *x = (k % 1000) as f64 * 1e-3 + l as f64 * 1e-4;
            }
            kernel.row(black_box(&poly), black_box(&x), black_box(&y), &mut out);
            sum += out[k % LANES];
        }
        let s = start.elapsed().as_secs_f64();
        black_box(sum);
        println!("kernel/row {:?}: {:8.2} ns per receiver", kernel, s / (n * LANES) as f64 * 1e9);
    }
}

fn one_shot() {
    for shadows in [0, 4] {
        let scene = cornell(40, shadows, 0.01);
        let mesh = Mesh::new(&scene);
        let mut solver = Solver::new(&scene, &mesh);
        solver.shoot_next(); // the light: cheap-ish, most receivers see it
        let shots = 20;
        let start = Instant::now();
        for _ in 0..shots {
            solver.shoot_next();
        }
        let s = start.elapsed().as_secs_f64() / shots as f64;
        println!(
            "shot/cornell {:6} patches shadows {shadows}: {:8.2} ms per shot, {:.2e} receiver updates/s",
            mesh.patch_count(),
            s * 1e3,
            mesh.patch_count() as f64 / s
        );
    }
}

fn whole_solve() {
    for (walls, threshold) in [(12, 0.01), (40, 0.05), (100, 0.1)] {
        for shadows in [0, 4] {
            let scene = cornell(walls, shadows, threshold);
            let mesh = Mesh::new(&scene);
            let solution = Solver::new(&scene, &mesh).run(&SolveConfig::from_scene(&scene), &mut (), &Cancel::new());
            let st = &solution.stats;
            println!(
                "solve/cornell {:6} patches shadows {shadows} threshold {threshold}: {:8.3} s, {:6} shots, {:.2e} receiver updates/s",
                mesh.patch_count(),
                st.seconds,
                st.shots,
                st.receiver_updates as f64 / st.seconds
            );
        }
    }
}

fn main() {
    let filter: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let run = |name: &str| filter.is_empty() || filter.iter().any(|f| name.contains(f.as_str()));
    println!("threads: {}", rayon::current_num_threads());
    if run("kernel") {
        kernel();
        kernel_row();
    }
    if run("shot") {
        one_shot();
    }
    if run("solve") {
        whole_solve();
    }
    if run("triangles") {
        triangles::run();
    }
    if filter.iter().any(|f| f == "mesh-scale") {
        let args: Vec<String> = std::env::args().collect();
        let copies = args.iter().position(|a| a == "--copies").and_then(|k| args.get(k + 1)?.parse().ok());
        triangles::scale::run(copies.unwrap_or(16));
    }
}
