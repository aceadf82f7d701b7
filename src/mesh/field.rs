//! The radiosity of a planned mesh ([`Mesh::from_plan`]) as a field over each scene
//! surface, read at any (s, t), and resampled onto the display mesh (the user's patches).
//!
//! An element's value is its centre receiver's. The continuous field is bilinear in each
//! element between its corner values; a corner shared by elements that all have it as a
//! corner takes their mean (the seed's Gouraud rule), and a corner lying inside a coarser
//! element's edge (a T-vertex, where a patch one level finer meets it) takes that edge's
//! linear interpolation, so the field has no cracks or jumps between levels. Corners are
//! found on one integer lattice per surface, at the finest level (`plan::MAX_LEVEL`).

use glam::DVec3;

use super::plan::MAX_LEVEL;
use super::triangles::{elements_of, holding, MAX_TRIANGLE_LEVEL};
use super::{Mesh, PlanLayout, Triangles};

/// An element of a planned mesh, placed on its surface's lattice.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Cell {
    /// Its receiver (centre receivers: one per element).
    pub receiver: usize,
    /// Its lower corner and side on the lattice.
    pub x: u64,
    pub y: u64,
    pub size: u64,
}

/// Reads a planned mesh's per-receiver values as fields over its scene surfaces.
pub struct Field<'a> {
    mesh: &'a Mesh,
    plan: &'a PlanLayout,
    values: &'a [DVec3],
}

impl<'a> Field<'a> {
    /// The field of `values` (one per receiver of `mesh`), or `None` if `mesh` is not
    /// planned.
    pub fn new(mesh: &'a Mesh, values: &'a [DVec3]) -> Option<Field<'a>> {
        let plan = mesh.plan.as_ref()?;
        Some(Field { mesh, plan, values })
    }

    /// Lattice cells across scene surface `s`, each way.
    pub fn lattice(&self, s: usize) -> [u64; 2] {
        let [p, q] = self.plan.patches[s];
        let [m, n] = self.plan.base_elements[s];
        [u64::from(p) * (u64::from(m) << MAX_LEVEL), u64::from(q) * (u64::from(n) << MAX_LEVEL)]
    }

    /// The element of surface `s` holding lattice cell (x, y).
    pub fn cell(&self, s: usize, x: u64, y: u64) -> Cell {
        let [m, n] = self.plan.base_elements[s].map(u64::from);
        let (per_s, per_t) = (m << MAX_LEVEL, n << MAX_LEVEL);
        let (pi, pj) = ((x / per_s) as u32, (y / per_t) as u32);
        let (piece, (li, lj)) = self.mesh.piece_patch(s, pi, pj);
        let sm = &self.mesh.surfaces[piece];
        let shift = MAX_LEVEL - sm.piece.level;
        let (a, b) = ((x % per_s) >> shift, (y % per_t) >> shift);
        let [em, en] = sm.elements;
        let receiver = sm.receiver(li * em + a as u32, lj * en + b as u32);
        let size = 1u64 << shift;
        Cell { receiver, x: u64::from(pi) * per_s + (a << shift), y: u64::from(pj) * per_t + (b << shift), size }
    }

    /// The element of surface `s` holding (s, t) in [0, 1]^2 (edges go to the last one),
    /// and the point's lattice coordinates.
    pub fn cell_at(&self, s: usize, u: f64, v: f64) -> (Cell, f64, f64) {
        let [cx, cy] = self.lattice(s);
        let (x, y) = (u.clamp(0.0, 1.0) * cx as f64, v.clamp(0.0, 1.0) * cy as f64);
        let cell = self.cell(s, (x as u64).min(cx - 1), (y as u64).min(cy - 1));
        (cell, x, y)
    }

    /// The continuous field at (s, t) of surface `s`.
    pub fn at(&self, s: usize, u: f64, v: f64) -> DVec3 {
        self.at_cached(s, u, v, &mut None)
    }

    /// As [`Field::at`], keeping the last element's corner values in `last` (points read
    /// in order mostly fall in the element of the one before).
    fn at_cached(&self, s: usize, u: f64, v: f64, last: &mut Option<(usize, usize, [DVec3; 4])>) -> DVec3 {
        let (c, x, y) = self.cell_at(s, u, v);
        let fs = ((x - c.x as f64) / c.size as f64).clamp(0.0, 1.0);
        let ft = ((y - c.y as f64) / c.size as f64).clamp(0.0, 1.0);
        let [v00, v10, v01, v11] = match last {
            Some((ls, lr, corners)) if *ls == s && *lr == c.receiver => *corners,
            _ => {
                let corner = |dx: u64, dy: u64| self.vertex(s, c.x + dx * c.size, c.y + dy * c.size);
                let corners = [corner(0, 0), corner(1, 0), corner(0, 1), corner(1, 1)];
                *last = Some((s, c.receiver, corners));
                corners
            }
        };
        (1.0 - ft) * ((1.0 - fs) * v00 + fs * v10) + ft * ((1.0 - fs) * v01 + fs * v11)
    }

    /// The field at lattice point (x, y) of surface `s`, an element corner.
    fn vertex(&self, s: usize, x: u64, y: u64) -> DVec3 {
        let [cx, cy] = self.lattice(s);
        let mut around: [Option<Cell>; 4] = [None; 4];
        for (k, (dx, dy)) in [(0, 0), (1, 0), (0, 1), (1, 1)].into_iter().enumerate() {
            let (qx, qy) = (x.wrapping_sub(dx), y.wrapping_sub(dy));
            if qx < cx && qy < cy {
                let c = self.cell(s, qx, qy);
                if !around[..k].contains(&Some(c)) {
                    around[k] = Some(c);
                }
            }
        }
        let mut sum = DVec3::ZERO;
        let mut count = 0.0;
        for c in around.into_iter().flatten() {
            let on_x = x == c.x || x == c.x + c.size;
            let on_y = y == c.y || y == c.y + c.size;
            if !on_y {
                // Inside c's edge at x: the edge's interpolation.
                let f = (y - c.y) as f64 / c.size as f64;
                return (1.0 - f) * self.vertex(s, x, c.y) + f * self.vertex(s, x, c.y + c.size);
            }
            if !on_x {
                let f = (x - c.x) as f64 / c.size as f64;
                return (1.0 - f) * self.vertex(s, c.x, y) + f * self.vertex(s, c.x + c.size, y);
            }
            sum += self.values[c.receiver];
            count += 1.0;
        }
        sum / count
    }

    /// Every element of scene surface `s`, piece by piece.
    pub fn cells(&self, s: usize) -> impl Iterator<Item = Cell> + '_ {
        let [m, n] = self.plan.base_elements[s].map(u64::from);
        let pieces = self.mesh.surfaces.iter().filter(move |sm| sm.piece.surface as usize == s);
        pieces.flat_map(move |sm| {
            let shift = MAX_LEVEL - sm.piece.level;
            let (x0, y0) =
                (u64::from(sm.piece.first[0]) * (m << MAX_LEVEL), u64::from(sm.piece.first[1]) * (n << MAX_LEVEL));
            let (cols, rows) = sm.receiver_grid();
            (0..rows).flat_map(move |j| {
                (0..cols).map(move |i| Cell {
                    receiver: sm.receiver(i, j),
                    x: x0 + (u64::from(i) << shift),
                    y: y0 + (u64::from(j) << shift),
                    size: 1 << shift,
                })
            })
        })
    }

    /// The area mean over each cell of a `u` x `v` grid of scene surface `s` (the user's
    /// patches, row by row) of the elements' values: the exact mean of the piecewise
    /// constant field.
    pub fn cell_means(&self, s: usize, [u, v]: [u32; 2]) -> Vec<DVec3> {
        let [cx, cy] = self.lattice(s);
        let mut sums = vec![DVec3::ZERO; u as usize * v as usize];
        for c in self.cells(s) {
            let value = self.values[c.receiver];
            for (i, ls) in overlaps(c.x, c.size, cx, u) {
                for (j, lt) in overlaps(c.y, c.size, cy, v) {
                    sums[j * u as usize + i] += value * (ls * lt);
                }
            }
        }
        sums
    }
}

/// The cells of a grid of `cells` over `lattice` that lattice interval [x, x + size)
/// overlaps, each with the share of a grid cell it covers.
fn overlaps(x: u64, size: u64, lattice: u64, cells: u32) -> impl Iterator<Item = (usize, f64)> {
    let n = f64::from(cells);
    let (a, b) = (x as f64 / lattice as f64 * n, (x + size) as f64 / lattice as f64 * n);
    let first = (a.floor() as usize).min(cells as usize - 1);
    let last = (b.ceil() as usize).clamp(first + 1, cells as usize);
    (first..last).filter_map(move |i| {
        let share = b.min(i as f64 + 1.0) - a.max(i as f64);
        (share > 0.0).then_some((i, share))
    })
}

/// Most display cells along a side of a surface, and in all: the display is as fine as
/// the finest elements the plan allows, up to these.
const DISPLAY_SIDE: u64 = 256;
const DISPLAY_TOTAL: u64 = 1 << 22;

/// How the display mesh of a planned solve meshes each scene surface (for
/// [`Mesh::with_elements`]): the user's patches; on Gouraud surfaces split into elements
/// as fine as the plan's finest (up to `DISPLAY_SIDE` a side and `DISPLAY_TOTAL` in all),
/// receiving at their vertices; on flat ones one value a patch.
pub fn display_layout(scene: &crate::scene::Scene, plan: &super::Plan) -> Vec<(Option<[u32; 2]>, bool)> {
    let wanted: Vec<Option<[u64; 2]>> = scene
        .surfaces
        .iter()
        .enumerate()
        .map(|(s, surface)| {
            let gouraud = scene.materials[surface.material].shade == crate::scene::Shade::Gouraud;
            gouraud.then(|| {
                let [p, q] = plan.surfaces[s].patches.map(u64::from);
                let [m, n] = plan.surfaces[s].elements.map(u64::from);
                let lattice = [p * (m << MAX_LEVEL), q * (n << MAX_LEVEL)];
                [0, 1].map(|k| {
                    let user = u64::from(surface.subdivide[k]);
                    lattice[k].min(DISPLAY_SIDE).div_ceil(user).max(1)
                })
            })
        })
        .collect();
    let total = |shrink: u64| -> u64 {
        scene
            .surfaces
            .iter()
            .zip(&wanted)
            .map(|(surface, w)| {
                let k = w.map_or([1, 1], |k| k.map(|x| x.div_ceil(shrink)));
                (u64::from(surface.subdivide[0]) * k[0] + 1) * (u64::from(surface.subdivide[1]) * k[1] + 1)
            })
            .sum()
    };
    let mut shrink = 1;
    while shrink < DISPLAY_SIDE && total(shrink) > DISPLAY_TOTAL {
        shrink *= 2;
    }
    wanted
        .iter()
        .map(|w| match w {
            Some(k) => (Some(k.map(|x| x.div_ceil(shrink) as u32)), true),
            None => (None, false),
        })
        .collect()
}

/// A planned solve's per-receiver `values` as the display mesh `display` (made by
/// [`display_layout`]) shows them: per display patch the mean of the elements over it,
/// and per display receiver the field there (a vertex) or its patch's mean (a centre).
/// The triangles' elements (after the receivers in `values`) are the same on both
/// meshes: they pass through, their patches' means after the display patches.
pub fn resample(planned: &Mesh, values: &[DVec3], display: &Mesh) -> (Vec<DVec3>, Vec<DVec3>) {
    let all = values;
    let (values, triangles) = values.split_at(planned.receiver_count().min(values.len()));
    let Some(field) = Field::new(planned, values) else {
        return (Vec::new(), all.to_vec());
    };
    let mut patches = Vec::with_capacity(display.patch_count());
    let mut receivers = Vec::with_capacity(display.receiver_count());
    for sm in &display.surfaces {
        let s = sm.piece.surface as usize;
        let means = field.cell_means(s, [sm.u, sm.v]);
        if sm.vertex_receivers {
            let (cols, rows) = sm.element_grid();
            let mut last = None;
            for j in 0..=rows {
                for i in 0..=cols {
                    let (u, v) = (f64::from(i) / f64::from(cols), f64::from(j) / f64::from(rows));
                    receivers.push(field.at_cached(s, u, v, &mut last));
                }
            }
        } else {
            receivers.extend_from_slice(&means);
        }
        patches.extend(means);
    }
    let on_display = resample_triangles(&planned.triangles, triangles, &display.triangles);
    patches.extend(display.triangles.patch_means(&on_display));
    receivers.extend(on_display);
    (patches, receivers)
}

/// The values of `planned`'s triangle elements (`values`) on `display`'s, the same
/// patches split to other levels: a display element takes the mean of the planned
/// elements whose centroids it holds, or, where it is the finer, the planned element
/// holding its centroid. Empty if the values do not fit the planned triangles.
fn resample_triangles(planned: &Triangles, values: &[DVec3], display: &Triangles) -> Vec<DVec3> {
    if values.len() != planned.element_count() || planned.patch_count() != display.patch_count() {
        return Vec::new();
    }
    if planned.level == display.level {
        return values.to_vec();
    }
    let mut out = vec![DVec3::ZERO; display.element_count()];
    for p in 0..display.patch_count() {
        let c = display.corners[p];
        let (lp, ld) = (planned.level[p], display.level[p]);
        let (pf, df) = (planned.first_element[p] as usize, display.first_element[p] as usize);
        if lp >= ld {
            let per = (elements_of(lp) / elements_of(ld)) as f64;
            for k in 0..elements_of(lp) {
                out[df + holding(&c, ld, lp, k)] += values[pf + k] / per;
            }
        } else {
            for k in 0..elements_of(ld) {
                out[df + k] = values[pf + holding(&c, lp, ld, k)];
            }
        }
    }
    out
}

/// The display mesh's triangle levels for a planned solve: a triangle the plan splits
/// (so one the adaptive rule may split deeper) at the finest level, shallower if that
/// passes `DISPLAY_TOTAL` elements (never below its planned level); the others as planned.
pub fn display_triangle_levels(plan: &super::Plan) -> Vec<u8> {
    let count = |cap: u8| -> u64 {
        plan.triangles.iter().map(|&l| elements_of(if l >= 1 { l.max(cap) } else { l }) as u64).sum()
    };
    let cap = (1..=MAX_TRIANGLE_LEVEL).rev().find(|&c| count(c) <= DISPLAY_TOTAL).unwrap_or(1);
    plan.triangles.iter().map(|&l| if l >= 1 { l.max(cap) } else { l }).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::Plan;
    use crate::scene::{Limits, Scene};

    fn planned() -> (Scene, Mesh) {
        let scene =
            Scene::from_script(include_str!("../../benches/scenes/gems-room-2k.gn"), &Limits::default()).unwrap();
        let mut plan = Plan::automatic(&scene);
        // The floor: one patch two levels up, its neighbours one (2:1 balance).
        plan.refine(&[(1, 5), (1, 5)], u64::MAX);
        let mesh = Mesh::from_plan(&scene, &plan);
        (scene, mesh)
    }

    /// A smooth function of the receiver's position, so the field's continuity is tested
    /// against values that differ between every two elements.
    fn values_of(mesh: &Mesh) -> Vec<DVec3> {
        let mut out = vec![DVec3::ZERO; mesh.receiver_count()];
        for sm in &mesh.surfaces {
            let (cols, rows) = sm.receiver_grid();
            for j in 0..rows {
                for i in 0..cols {
                    let p = sm.receiver_point(i, j);
                    out[sm.receiver(i, j)] = DVec3::new(p.x * 0.01, (p.z * 0.02).sin() + 2.0, p.x * p.z * 1e-4);
                }
            }
        }
        out
    }

    #[test]
    fn the_field_has_no_jumps_where_a_finer_patch_meets_a_coarser_one() {
        let (_, mesh) = planned();
        let values = values_of(&mesh);
        let field = Field::new(&mesh, &values).unwrap();
        // Across every line of the floor's lattice where elements meet, at many points
        // along it, the field from both sides agrees as the gap closes.
        let [cx, cy] = field.lattice(1);
        let gap = 1e-9;
        let mut checked = 0;
        for k in 0..97 {
            let w = (f64::from(k) + 0.37) / 97.0;
            for x in 1..cx {
                let u = x as f64 / cx as f64;
                let jump = (field.at(1, u - gap, w) - field.at(1, u + gap, w)).length();
                assert!(jump < 1e-6, "jump {jump} at s = {u}, t = {w}");
                checked += 1;
            }
            for y in 1..cy {
                let v = y as f64 / cy as f64;
                let jump = (field.at(1, w, v - gap) - field.at(1, w, v + gap)).length();
                assert!(jump < 1e-6, "jump {jump} at s = {w}, t = {v}");
            }
        }
        assert!(checked > 1000);
        // The plain vertex-mean rule at T-vertices (without the edge interpolation) would
        // jump: the test's values differ between the fine elements along such an edge.
        let levels: Vec<u8> =
            mesh.surfaces.iter().filter(|sm| sm.piece.surface == 1).map(|sm| sm.piece.level).collect();
        assert!(levels.contains(&2) && levels.contains(&1) && levels.contains(&0), "{levels:?}");
    }

    #[test]
    fn cell_means_integrate_the_elements_exactly() {
        let (scene, mesh) = planned();
        let values = values_of(&mesh);
        let field = Field::new(&mesh, &values).unwrap();
        let values = &values;
        for (s, surface) in scene.surfaces.iter().enumerate() {
            let pieces: Vec<_> = mesh.surfaces.iter().filter(|sm| sm.piece.surface as usize == s).collect();
            let area: f64 = pieces.iter().map(|sm| sm.shape.area()).sum();
            let exact: DVec3 = pieces
                .iter()
                .flat_map(|sm| {
                    let a = sm.shape.area() / sm.receiver_count() as f64;
                    (0..sm.receiver_count()).map(move |k| values[sm.first_receiver as usize + k] * a)
                })
                .sum::<DVec3>()
                / area;
            for grid in [surface.subdivide, [1, 1], [7, 3]] {
                let means = field.cell_means(s, grid);
                let mean = means.iter().sum::<DVec3>() / means.len() as f64;
                assert!((mean - exact).length() < 1e-9 * exact.length().max(1.0), "surface {s}, grid {grid:?}");
            }
        }
    }
}
