//! Penumbrae: where a shadow's edge crosses a receiver. In a shot sending at least
//! `PENUMBRA_SHOT` of the emitted power, a receiver whose shadow rays disagree (some
//! targets seen, some hidden) records the light the shot would have brought it unshadowed
//! (the largest such: `Solver::penumbra`, written by `band` through its band's slice): the
//! contrast of the edge across it. The adaptive solve refines a patch holding an element
//! whose record is more than its tolerance times the scene's mean radiosity
//! (`raise_at_edges`), even where the second difference, which sees an edge across an
//! element as about half its contrast, does not.

use glam::DVec3;

use super::kernel::LANES;
use super::shooter::Shooter;
use super::solver::Solver;
use super::tuning::PENUMBRA_SHOT;
use crate::mesh::field::Field;
use crate::mesh::plan::{SurfacePlan, MAX_LEVEL};

/// Visibility within this of 0 or 1 counts as 0 or 1 (a traced view holds a weighted sum).
const EXACT: f64 = 1e-9;
/// The least share of a receiver's rays taken as seeing the shooter, for its unshadowed
/// light (half of one ray in four).
const LEAST_SEEN: f64 = 0.125;

/// Whether a shot from `shooter` records penumbrae: it sends at least `PENUMBRA_SHOT` of
/// the emitted power.
pub(super) fn records(shooter: &Shooter, emitted_power: f64) -> bool {
    let whole = &shooter.blocks[0];
    whole.power.abs().element_sum() * whole.area >= f64::from(PENUMBRA_SHOT) * emitted_power
}

/// Raises `out` (a tile row's receivers, at most `LANES`) to the unshadowed light of each
/// lane whose visibility of the first `targets` targets in `vis` (per target and lane,
/// weighted by `weights`) is not all 0 nor all 1: the light it got, `delta` (per channel,
/// before the reflectance `rho`; the mean of the channels), over the share it saw.
#[inline(always)]
pub(super) fn record(
    out: &mut [f32],
    (vis, weights, targets): (&[[f64; LANES]; 4], &[f64; 4], usize),
    delta: &[[f64; LANES]; 3],
    rho: DVec3,
) {
    let (mut lo, mut hi, mut seen) = ([1.0f64; LANES], [0.0f64; LANES], [0.0f64; LANES]);
    let total: f64 = weights[..targets].iter().sum();
    for (v, &w) in vis[..targets].iter().zip(weights) {
        for l in 0..LANES {
            lo[l] = if v[l] < lo[l] { v[l] } else { lo[l] };
            hi[l] = if v[l] > hi[l] { v[l] } else { hi[l] };
            seen[l] += w * v[l];
        }
    }
    let rho = rho / 3.0;
    for (l, p) in out.iter_mut().enumerate() {
        if hi[l] > EXACT && lo[l] < 1.0 - EXACT {
            let light = rho.x * delta[0][l] + rho.y * delta[1][l] + rho.z * delta[2][l];
            let share = if total > 0.0 { seen[l] / total } else { hi[l] };
            *p = p.max((light / share.max(LEAST_SEEN)) as f32);
        }
    }
}

/// Raises `worst` (per plan patch of surface `s`, row by row) to the largest record of its
/// elements past `limit`: the contrast of a shadow's edge across one of them.
pub(super) fn raise_at_edges(
    solver: &Solver,
    field: &Field,
    (s, sp): (usize, &SurfacePlan),
    limit: f64,
    worst: &mut [f64],
) {
    let per = sp.elements.map(|e| u64::from(e) << MAX_LEVEL);
    for c in field.cells(s) {
        let record = f64::from(solver.penumbra[c.receiver]);
        if record > limit {
            let k = (c.y / per[1]) as usize * sp.patches[0] as usize + (c.x / per[0]) as usize;
            worst[k] = worst[k].max(record);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::{Mesh, Plan};
    use crate::scene::{Limits, Scene};
    use crate::solve::adapt::to_refine;
    use crate::solve::control::{Cancel, SolveConfig};

    // A small square lamp facing down, a thin plate half way down over part of a big floor.
    const LAMP: (f64, f64, f64) = (99.0, 101.0, 200.0); // x from, x to, height
    const PLATE: (f64, f64) = (78.125, 100.0); // its edge's x (it covers x <= that), height
    const FLOOR: f64 = 200.0; // the floor's side

    /// The scene, its floor (surface 0) subdivided by `floor` (the rest of its command).
    fn scene(floor: &str) -> Scene {
        let ((l0, l1, lh), (pe, ph)) = (LAMP, PLATE);
        let src = format!(
            "gn_material grey radiosity reflect 0.5 0.5 0.5\n\
             gn_material black radiosity reflect 0 0 0\n\
             gn_material lamp radiosity reflect 0 0 0 emission 100 100 100\n\
             gn_model floor recsurface {{{{0 0 0}} {{0 0 {FLOOR}}} {{{FLOOR} 0 0}}}} {floor} material grey\n\
             gn_model plate recsurface {{{{0 {ph} 0}} {{0 {ph} {FLOOR}}} {{{pe} {ph} 0}}}} subdivide 1 1 material black\n\
             gn_model lamp recsurface {{{{{l0} {lh} 99}} {{{l1} {lh} 99}} {{{l0} {lh} 101}}}} subdivide 1 1 material lamp\n\
             gn_camera main eye 100 150 -300 lookat 100 50 100 fov 60 size 64 64 shadows 4\n\
             gn_render main threshold 0.001\n"
        );
        Scene::from_script(&src, &Limits::default()).expect("a valid scene")
    }

    /// Where on the floor the lamp is partly hidden: x from the last point that sees none of
    /// it to the first that sees all of it (a floor point at x sees lamp point lx past the
    /// plate's plane at x + (lx - x) h / H, hidden where that is under the plate).
    fn penumbra_band() -> (f64, f64) {
        let ((l0, l1, lh), (pe, ph)) = (LAMP, PLATE);
        let f = ph / lh;
        ((pe - l1 * f) / (1.0 - f), (pe - l0 * f) / (1.0 - f))
    }

    #[test]
    fn the_receivers_under_a_sharp_shadows_edge_are_in_penumbra_and_those_away_from_it_are_not() {
        let scene = scene("subdivide 10 10 elements 2 2");
        let mesh = Mesh::new(&scene);
        let mut solver = Solver::new(&scene, &mesh);
        assert_eq!(solver.shoot_next(), Some(mesh.surfaces[2].first_patch as usize), "the lamp shoots first");
        let (lo, hi) = penumbra_band();
        assert!(hi - lo < 0.25 * FLOOR / 20.0, "a sharp shadow: its penumbra {lo}..{hi} is thinner than an element");
        let sm = &mesh.surfaces[0];
        let (cols, rows) = sm.receiver_grid();
        // The floor's (s, t) run along z and x: half an element along x.
        let half = 0.5 * FLOOR / f64::from(rows);
        let (mut edge, mut away, mut worst) = (0, 0, 0.0f64);
        for (i, j) in (0..rows).flat_map(|j| (0..cols).map(move |i| (i, j))) {
            let x = sm.receiver_point(i, j).x;
            let record = solver.penumbra[sm.receiver(i, j)];
            if x + half <= lo || x - half >= hi {
                // No point of the element sees part of the lamp.
                assert_eq!(record, 0.0, "element at x = {x}, away from the edge");
                away += 1;
            } else if x - 0.5 * half <= lo && hi <= x + 0.5 * half {
                // The edge crosses its middle half: its rays (spread from 1/8 to 7/8 of it)
                // leave from the umbra and from the light.
                // It records the light the lamp would have brought it unshadowed: the
                // reflectance times the emission times the form factor from its centre to
                // the lamp (small and far: A cos cos / (pi r^2)).
                let p = sm.receiver_point(i, j);
                let to_lamp = DVec3::new(0.5 * (LAMP.0 + LAMP.1), LAMP.2, 100.0) - p;
                let cos = to_lamp.y / to_lamp.length();
                let area = (LAMP.1 - LAMP.0) * 2.0;
                let unshadowed = 0.5 * 100.0 * area * cos * cos / (std::f64::consts::PI * to_lamp.length_squared());
                let error = (f64::from(record) - unshadowed) / unshadowed;
                assert!(error.abs() < 0.01, "element at x = {x}, under the edge: {record} against {unshadowed}");
                worst = worst.max(error.abs());
                edge += 1;
            }
        }
        eprintln!("penumbra x = {lo}..{hi}: {edge} elements recorded, within {:.3}% of the unshadowed light; {away} away from it without", 100.0 * worst);
        assert_eq!((edge, away), (cols as usize, (cols * (rows - 1)) as usize));
    }

    #[test]
    fn recording_penumbrae_leaves_the_radiosity_bit_for_bit_as_it_was() {
        let src = include_str!("../../benches/scenes/gems-room-2k-e4.gn");
        let scene = Scene::from_script(src, &Limits::default()).expect("a valid scene");
        let mesh = Mesh::new(&scene);
        let config = SolveConfig::from_scene(&scene);
        let run = |records: bool| {
            let mut solver = Solver::new(&scene, &mesh);
            solver.records_penumbrae = records;
            let start = std::time::Instant::now();
            solver.run_until(&config, &mut (), &Cancel::new(), start, None);
            (solver.receiver_radiosity(), solver.radiosity().to_vec(), solver.penumbra.clone())
        };
        let (with, without) = (run(true), run(false));
        let bits = |v: &[DVec3]| v.iter().flat_map(|b| b.to_array().map(f64::to_bits)).collect::<Vec<u64>>();
        assert_eq!(bits(&with.0), bits(&without.0), "receivers");
        assert_eq!(bits(&with.1), bits(&without.1), "patches");
        assert!(with.2.iter().filter(|&&p| p > 0.0).count() > 100, "the blocks' shadows are recorded");
        assert!(without.2.iter().all(|&p| p == 0.0));
    }

    #[test]
    fn the_penumbra_record_is_the_same_on_one_thread_and_two() {
        let src = include_str!("../../benches/scenes/gems-room-2k-e4.gn");
        let scene = Scene::from_script(src, &Limits::default()).expect("a valid scene");
        let mesh = Mesh::new(&scene);
        let config = SolveConfig::from_scene(&scene);
        let run = |threads: usize| {
            let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a pool");
            pool.install(|| {
                let mut solver = Solver::new(&scene, &mesh);
                solver.run_until(&config, &mut (), &Cancel::new(), std::time::Instant::now(), None);
                solver.penumbra.iter().map(|p| p.to_bits()).collect::<Vec<u32>>()
            })
        };
        assert_eq!(run(1), run(2));
    }

    /// The floor's plan patches (row-major) whose x-range holds the penumbra band.
    fn edge_patches(plan: &Plan) -> Vec<usize> {
        let sp = &plan.surfaces[0];
        let (lo, hi) = penumbra_band();
        let width = FLOOR / f64::from(sp.patches[1]);
        (0..sp.patch_count())
            .filter(|&k| {
                let j = (k / sp.patches[0] as usize) as f64;
                j * width <= lo && hi <= (j + 1.0) * width
            })
            .collect()
    }

    #[test]
    fn a_sharp_shadows_edge_refines_the_patches_it_crosses_where_the_second_difference_alone_does_not() {
        let scene = scene("subdivide 4 4");
        let plan = Plan::automatic(&scene);
        let mesh = Mesh::from_plan(&scene, &plan);
        let mut solver = Solver::new(&scene, &mesh);
        solver.shoot_next();
        let edge = edge_patches(&plan);
        assert_eq!(edge.len(), plan.surfaces[0].patches[0] as usize, "one row of patches along the edge");
        let tolerance = 1.0;
        // The floor's mean radiosity (its elements are equal in size), against which the
        // tolerance is taken, and the edge's contrast there.
        let floor = &mesh.surfaces[0];
        let range = floor.first_receiver as usize..floor.first_receiver as usize + floor.receiver_count();
        let light: Vec<f64> =
            solver.receiver_radiosity()[range.clone()].iter().map(|b| b.element_sum() / 3.0).collect();
        let mean = light.iter().sum::<f64>() / light.len() as f64;
        let contrast = solver.penumbra[range].iter().fold(0.0f32, |a, &b| a.max(b));
        eprintln!("edge contrast {:.2} x the mean radiosity", f64::from(contrast) / mean);
        let mut wanted: Vec<(usize, usize)> = to_refine(&solver, &plan, tolerance);
        wanted.sort();
        eprintln!("with penumbrae: {wanted:?}");
        solver.penumbra.fill(0.0);
        let alone = to_refine(&solver, &plan, tolerance);
        eprintln!("second difference alone: {alone:?}");
        assert_eq!(wanted, edge.iter().map(|&k| (0, k)).collect::<Vec<_>>());
        assert!(alone.iter().all(|w| !wanted.contains(w)), "{alone:?}");
    }

    #[test]
    fn an_adaptive_solve_refines_along_a_sharp_shadows_edge() {
        let scene = scene("subdivide 4 4");
        let plan = Plan::automatic(&scene);
        let config = SolveConfig::from_scene(&scene);
        let refinement = crate::solve::Refinement { tolerance: 1.0, budget: 1_000_000 };
        let (mesh, _) =
            crate::solve::solve_adaptive(&scene, plan.clone(), refinement, &config, &mut (), &Cancel::new());
        let levels = &Plan::of(&mesh).expect("a planned mesh").surfaces[0].levels;
        eprintln!("levels {levels:?}");
        // The patches the edge crosses are the finest, every other one coarser (2:1 balance
        // raises their neighbours).
        let edge = edge_patches(&plan);
        let finest = edge.iter().map(|&k| levels[k]).min().unwrap_or(0);
        let others = (0..levels.len()).filter(|k| !edge.contains(k)).map(|k| levels[k]).max().unwrap_or(0);
        assert!(finest > others, "{levels:?}");
    }
}
