//! The adaptive solve (`mesh adaptive`): the solver's own plan (`Plan::automatic`),
//! refined as the solution evolves. At each unshot fraction of `PAUSES` the solve stops,
//! finds the patches whose elements disagree with their neighbours by more than the
//! tolerance times the scene's mean radiosity, splits their elements (`Plan::refine`:
//! 2:1 balanced, within the budget), moves onto the refined mesh (`Solver::remesh`: the
//! new elements re-gather the light shot so far) and goes on.

use std::time::Instant;

use glam::DVec3;

use super::control::{Cancel, Observer, Solution, SolveConfig};
use super::penumbra;
use super::solver::{relaxation, Solver};
use super::tuning::PAUSES;
use crate::mesh::field::Field;
use crate::mesh::plan::MAX_LEVEL;
use crate::mesh::{Mesh, Plan};
use crate::scene::Scene;

/// How far an adaptive solve refines.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Refinement {
    /// A patch is refined where two neighbouring elements differ by more than this
    /// times the scene's mean radiosity.
    pub tolerance: f64,
    /// The most elements the mesh may have.
    pub budget: u64,
}

/// Solves `scene` on a mesh of its own that follows the light, starting from `plan`.
/// Returns the mesh it ended on and the solution on it.
pub fn solve_adaptive(
    scene: &Scene,
    plan: Plan,
    refinement: Refinement,
    config: &SolveConfig,
    observer: &mut dyn Observer,
    cancel: &Cancel,
) -> (Mesh, Solution) {
    let start = Instant::now();
    let mesh = Mesh::from_plan(scene, &plan);
    let mut solver = Solver::new(scene, &mesh);
    solver.relaxation = relaxation(config.settings.relaxation);
    let run = Run { scene, refinement, config, start };
    let (finer, solution) = run.go(solver, plan, 0, observer, cancel);
    (finer.unwrap_or(mesh), solution)
}

struct Run<'a> {
    scene: &'a Scene,
    refinement: Refinement,
    config: &'a SolveConfig,
    start: Instant,
}

impl Run<'_> {
    /// Goes on with `solver` (on the mesh of `plan`) from pause `round`; returns the mesh
    /// it refined to, if it did, and the solution.
    fn go(
        &self,
        mut solver: Solver<'_>,
        mut plan: Plan,
        mut round: usize,
        observer: &mut dyn Observer,
        cancel: &Cancel,
    ) -> (Option<Mesh>, Solution) {
        loop {
            let pause = PAUSES.get(round).copied().filter(|&p| p > self.config.settings.threshold);
            if let Some(stop) = solver.run_until(self.config, observer, cancel, self.start, pause) {
                return (None, solver.finish(self.start, stop));
            }
            round += 1;
            let wanted = to_refine(&solver, &plan, self.refinement.tolerance);
            let raised = plan.refine(&wanted, self.refinement.budget);
            let triangles = triangles_to_refine(&solver, self.refinement.tolerance);
            if raised + plan.refine_triangles(&triangles, self.refinement.budget) == 0 {
                continue;
            }
            let mesh = Mesh::from_plan(self.scene, &plan);
            let finer = solver.remesh(self.scene, &mesh);
            let (deeper, solution) = self.go(finer, plan, round, observer, cancel);
            return (Some(deeper.unwrap_or(mesh)), solution);
        }
    }
}

/// Surfaces darker than this share of the scene's mean radiosity are refined as if they
/// were this bright (their light matters less, to the image and to the others).
const DARK: f64 = 0.1;

/// The plan patches (surface, row-major patch) to refine, worst first: those holding an
/// element whose light bends across it (its neighbours' sum less twice its own, either
/// way) by more than `tolerance` times its surface's mean radiosity (the mean of the three
/// channels, by area; at least `DARK` times the scene's), or an element a shadow's edge
/// of more than that contrast crosses (`penumbra::raise_at_edges`).
pub(super) fn to_refine(solver: &Solver, plan: &Plan, tolerance: f64) -> Vec<(usize, usize)> {
    let mesh = solver.mesh();
    let values = solver.receiver_radiosity();
    let Some(field) = Field::new(mesh, &values) else { return Vec::new() };
    let light = |v: DVec3| v.element_sum() / 3.0;
    let (mut sum, mut area) = (0.0, 0.0);
    for sm in mesh.surfaces.iter().filter(|sm| sm.has_elements) {
        let a = sm.shape.area() / sm.receiver_count() as f64;
        let first = sm.first_receiver as usize;
        sum += values[first..first + sm.receiver_count()].iter().map(|&v| light(v) * a).sum::<f64>();
        area += sm.shape.area();
    }
    if area <= 0.0 || sum <= 0.0 {
        return Vec::new();
    }
    let scene_mean = sum / area;
    let mut wanted = Vec::new();
    for (s, sp) in plan.surfaces.iter().enumerate() {
        if !sp.has_elements {
            continue;
        }
        let (weighted, cells) = field.cells(s).fold((0.0, 0.0), |(w, n), c| {
            let a = (c.size * c.size) as f64;
            (w + light(values[c.receiver]) * a, n + a)
        });
        let limit = tolerance * (weighted / cells).max(DARK * scene_mean);
        let [cx, cy] = field.lattice(s);
        let per = sp.elements.map(|e| u64::from(e) << MAX_LEVEL);
        let mut worst = vec![0.0f64; sp.patch_count()];
        for c in field.cells(s) {
            let here = light(values[c.receiver]);
            let at = |x: u64, y: u64| (x < cx && y < cy).then(|| light(values[field.cell(s, x, y).receiver]));
            // The second difference each way: how far the light bends across the element
            // (a linear change is what Gouraud shading and a mean already get right).
            let bend = |a: Option<f64>, b: Option<f64>| match (a, b) {
                (Some(a), Some(b)) => (a + b - 2.0 * here).abs(),
                _ => 0.0,
            };
            let differ = bend(at(c.x.wrapping_sub(1), c.y), at(c.x + c.size, c.y))
                .max(bend(at(c.x, c.y.wrapping_sub(1)), at(c.x, c.y + c.size)));
            let k = (c.y / per[1]) as usize * sp.patches[0] as usize + (c.x / per[0]) as usize;
            worst[k] = worst[k].max(differ);
        }
        // An edge across an element shows in the second difference as only about half
        // its contrast, so the penumbra rule catches edges the bend rule misses.
        penumbra::raise_at_edges(solver, &field, (s, sp), limit, &mut worst);
        for (k, &w) in worst.iter().enumerate() {
            if w > limit && sp.levels[k] < MAX_LEVEL {
                wanted.push((w, s, k));
            }
        }
    }
    wanted.sort_by(|a, b| b.0.total_cmp(&a.0).then((a.1, a.2).cmp(&(b.1, b.2))));
    wanted.into_iter().map(|(_, s, k)| (s, k)).collect()
}

/// The triangle patches to refine, worst first: those split into elements whose light
/// (the mean of the three channels) departs from the plane that best fits it over the
/// patch (least squares over the elements' centroids: a linear change is what Gouraud
/// shading already gets right) by more than `tolerance` times their mesh's mean radiosity
/// (at least `DARK` times the triangles' mean): a shadow's edge or a bend across the patch.
pub(super) fn triangles_to_refine(solver: &Solver, tolerance: f64) -> Vec<usize> {
    let tris = &solver.mesh().triangles;
    let values = solver.triangle_element_radiosity();
    let light = |v: DVec3| v.element_sum() / 3.0;
    let meshes = tris.first_patch.len().saturating_sub(1);
    let mut mean = vec![(0.0, 0.0); meshes];
    for p in 0..tris.patch_count() {
        let m = &mut mean[tris.patch_mesh[p] as usize];
        let a = tris.area[p] / tris.elements(p).len() as f64;
        m.0 += tris.elements(p).map(|e| light(values[e]) * a).sum::<f64>();
        m.1 += tris.area[p];
    }
    let (sum, area) = mean.iter().fold((0.0, 0.0), |(s, a), m| (s + m.0, a + m.1));
    if area <= 0.0 || sum <= 0.0 {
        return Vec::new();
    }
    let floor = DARK * sum / area;
    let mut wanted: Vec<(f64, usize)> = (0..tris.patch_count())
        .filter(|&p| tris.level[p] >= 1 && tris.level[p] < crate::mesh::triangles::MAX_TRIANGLE_LEVEL)
        .filter_map(|p| {
            let points: Vec<(DVec3, f64)> =
                tris.elements(p).map(|e| (tris.element_center[e], light(values[e]))).collect();
            let departure = off_plane(&tris.corners[p], &points);
            let (s, a) = mean[tris.patch_mesh[p] as usize];
            let limit = tolerance * (s / a.max(f64::MIN_POSITIVE)).max(floor);
            (departure > limit).then_some((departure, p))
        })
        .collect();
    wanted.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    wanted.into_iter().map(|(_, p)| p).collect()
}

/// The largest departure of `points` (a position in triangle `c` and a value) from the
/// plane a + b s + c t (s, t along the triangle's edges 0->1 and 0->2) fitted to them by
/// least squares.
fn off_plane(c: &[DVec3; 3], points: &[(DVec3, f64)]) -> f64 {
    let at: Vec<(f64, f64, f64)> = points
        .iter()
        .map(|&(x, v)| {
            let (s, t) = crate::mesh::triangles::barycentric(c, x);
            (s, t, v)
        })
        .collect();
    // The normal equations of the fit, solved by Cramer's rule.
    let mut m = [[0.0f64; 3]; 3];
    let mut r = [0.0f64; 3];
    for &(s, t, v) in &at {
        let row = [1.0, s, t];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += row[i] * row[j];
            }
            r[i] += row[i] * v;
        }
    }
    let det = |m: &[[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1]) - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let d = det(&m);
    if d.abs() < 1e-12 {
        return 0.0;
    }
    let solve = |k: usize| {
        let mut mk = m;
        for (i, row) in mk.iter_mut().enumerate() {
            row[k] = r[i];
        }
        det(&mk) / d
    };
    let (a, b, cc) = (solve(0), solve(1), solve(2));
    at.iter().map(|&(s, t, v)| (v - (a + b * s + cc * t)).abs()).fold(0.0, f64::max)
}
