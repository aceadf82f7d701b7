//! The scale target of triangle meshes: the furnished room sixteen times
//! (`scripts/furnished-room.py --copies 16`: 1,002,304 triangles, generated into the
//! temporary directory on first use) loaded from its script and OBJ, meshed and solved to
//! the script's threshold (0.01) on every thread as the pipeline solves it (`mesh
//! adaptive`: refined at the pause), with the peak memory of the process.
//! Prints each figure beside its target. `--copies N` runs N rooms instead.
//!
//!     cargo bench --bench solve -- mesh-scale
//!     cargo bench --bench solve -- mesh-scale --copies 1

use std::time::Instant;

use gnrad::cli::DirFiles;
use gnrad::mesh::{Mesh, Plan};
use gnrad::scene::{Limits, Scene};
use gnrad::solve::{solve_adaptive, Cancel, Observer, Progress, Refinement, SolveConfig};

use super::{generated_rooms, peak_rss_kib};

/// Prints the unshot fraction every few seconds, so a long solve shows where it is.
struct Every(Instant);

impl Observer for Every {
    fn progress(&mut self, p: &Progress) {
        if self.0.elapsed().as_secs_f64() >= 10.0 {
            println!(
                "mesh-scale/progress  shot {:6}  unshot {:.4}  {:6.1} s",
                p.shots,
                p.unshot_fraction,
                p.elapsed.as_secs_f64()
            );
            self.0 = Instant::now();
        }
    }
}

pub fn run(copies: u32) {
    let Some(obj) = generated_rooms(copies) else { return };
    let script = obj.with_extension("gn");
    let mark = |ok: bool| if ok { "ok" } else { "MISSED" };
    let limits = Limits::default();

    let start = Instant::now();
    let src = match std::fs::read_to_string(&script) {
        Ok(s) => s,
        Err(e) => return println!("mesh-scale: cannot read {}: {e}", script.display()),
    };
    let files = DirFiles::beside(&script, limits.max_file_bytes);
    let scene = match Scene::from_script_with(&src, &limits, &files) {
        Ok(s) => s,
        Err(d) => return println!("mesh-scale: the generated scene is invalid: {d:?}"),
    };
    let load = start.elapsed().as_secs_f64();
    let triangles = scene.triangle_count();
    println!("mesh-scale/load      {load:8.2} s   {triangles} triangles (target < 3 s: {})", mark(load < 3.0));

    // As the pipeline solves `mesh adaptive` (the default): from the automatic plan,
    // refined at the pause.
    let start = Instant::now();
    let plan = Plan::automatic(&scene);
    let mesh = Mesh::from_plan(&scene, &plan);
    let meshed = start.elapsed().as_secs_f64();
    println!(
        "mesh-scale/mesh      {meshed:8.2} s   {} elements in {} groups",
        mesh.triangles.element_count(),
        mesh.triangles.group_count()
    );
    drop(mesh);

    let start = Instant::now();
    let refinement = Refinement { tolerance: scene.solve.tolerance, budget: scene.solve.budget };
    let config = SolveConfig::from_scene(&scene);
    let (mesh, solution) =
        solve_adaptive(&scene, plan, refinement, &config, &mut Every(Instant::now()), &Cancel::new());
    let solved = start.elapsed().as_secs_f64();
    let s = &solution.stats;
    println!(
        "mesh-scale/solve     {solved:8.2} s   {} shots to unshot {:.4} ({:?}) on {} threads, {} elements at the end (target < 60 s: {})",
        s.shots,
        s.unshot_fraction,
        s.stop,
        rayon::current_num_threads(),
        mesh.triangles.element_count(),
        mark(solved < 60.0)
    );
    let peak = peak_rss_kib() as f64 / 1024.0;
    println!("mesh-scale/memory    {peak:8.0} MiB peak resident (target < 1024 MiB: {})", mark(peak < 1024.0));
}
