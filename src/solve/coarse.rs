//! Coarse shots: once the unshot power is below `COARSE_BELOW` of the emitted power, in
//! scenes of many patches holding several elements each, shots are received at the
//! centres of each patch's quarters only, each standing for the elements of its quarter:
//! the light still to come is a small, smooth remainder whose detail within a patch no
//! longer shows, and such a shot costs four receivers a patch, not its elements. The
//! patches next to the shooter, whose light varies too steeply across a quarter, take
//! it on their elements (`COARSE_NEAR`). What coarse shots add waits per quarter
//! (`pending`) until the receivers are read.

use glam::DVec3;

use super::contact;
use super::schedule::{Channels, Pass, Rect};
use super::straddle::{free_shares, straddles, Straddle};
use super::surfaces::SurfaceInfo;
use super::tuning::{COARSE_BELOW, COARSE_ELEMENTS, COARSE_NEAR, COARSE_NEAR_SHARE, COARSE_PATCHES, COARSE_SPLIT};
use crate::geom::Aabb;
use crate::mesh::{Mesh, SurfaceMesh};

/// Whether a shot with `unshot_fraction` of the emitted power left is coarse: where
/// patches are many and hold several elements each, once little light is left.
pub(super) fn is_coarse_shot(mesh: &Mesh, unshot_fraction: f64) -> bool {
    mesh.patch_count() >= COARSE_PATCHES
        && mesh.element_count() >= COARSE_ELEMENTS * mesh.patch_count()
        && unshot_fraction < COARSE_BELOW
}

/// Per surface, its coarse receivers: the centres of each patch's quarters (halves or
/// the centre, where a patch is under `COARSE_SPLIT` elements across), numbered after
/// each other.
pub(super) fn coarse_grid(mesh: &Mesh) -> Vec<SurfaceMesh> {
    let mut next = 0;
    mesh.surfaces
        .iter()
        .map(|sm| {
            let coarse = SurfaceMesh {
                elements: sm.elements.map(|k| if k >= COARSE_SPLIT { 2 } else { 1 }),
                vertex_receivers: false,
                first_element: next,
                first_receiver: next,
                ..sm.clone()
            };
            next += coarse.receiver_count() as u32;
            coarse
        })
        .collect()
}

/// The coarse receiver (of `coarse`, surface `sm`'s coarse grid) standing for element
/// (i, j) of the surface's element grid: the one in its patch's quarter.
#[inline(always)]
pub(super) fn coarse_receiver(sm: &SurfaceMesh, coarse: &SurfaceMesh, i: u32, j: u32) -> usize {
    let ([m, n], [cm, cn]) = (sm.elements, coarse.elements);
    coarse.receiver((i / m) * cm + (i % m) * cm / m, (j / n) * cn + (j % n) * cn / n)
}

/// Per receiver: `radiosity` plus what coarse shots left `pending` (per coarse receiver:
/// an element centre takes its quarter's, a vertex the mean of the quarters around it).
pub(super) fn receivers_with_pending(
    mesh: &Mesh,
    radiosity: &Channels,
    (coarse, surfaces): (&[SurfaceMesh], &[SurfaceInfo]),
    pending: &Channels,
) -> Vec<DVec3> {
    let mut out = radiosity.to_vec();
    if pending.r.iter().chain(&pending.g).chain(&pending.b).all(|p| *p == 0.0) {
        return out;
    }
    for ((sm, csm), info) in mesh.surfaces.iter().zip(coarse).zip(surfaces) {
        let (cols, rows) = sm.receiver_grid();
        let (ecols, erows) = sm.element_grid();
        let weights = &info.coarse_weights;
        let at = |i: u32, j: u32| {
            let (i, j) = (i.min(ecols - 1), j.min(erows - 1));
            let share = if weights.is_empty() { 1.0 } else { weights[sm.element(i, j) - sm.first_element as usize] };
            pending.get(coarse_receiver(sm, csm, i, j)) * share
        };
        for j in 0..rows {
            for i in 0..cols {
                let add = if sm.vertex_receivers {
                    // Vertex (i, j) is a corner of the elements (i - 1 or i, j - 1 or j).
                    let (i0, j0) = (i.saturating_sub(1), j.saturating_sub(1));
                    0.25 * (at(i0, j0) + at(i, j0) + at(i0, j) + at(i, j))
                } else {
                    at(i, j)
                };
                out[sm.first_receiver as usize + (j * cols + i) as usize] += add;
            }
        }
    }
    out
}

/// A coarse shot's view of a surface that others lie on (`covers`): its quarters (of
/// `coarse`) that a cover's edge crosses, which take their light piece by piece of their
/// free part as straddling elements do, and per element (of `sm`) its share of its
/// quarter's light: its free share over the mean of its quarter's elements'. (A quarter
/// seen from its centre alone would go dark where the centre lies under a cover, and
/// light the elements under it where not.) No weights if no quarter needs them.
pub(super) fn coarse_straddles(
    sm: &SurfaceMesh,
    coarse: &SurfaceMesh,
    covers: &[contact::Quad2],
    rays: u8,
) -> (Vec<Straddle>, Vec<f64>) {
    let straddling = straddles(coarse, covers, rays);
    if straddling.is_empty() {
        return (straddling, Vec::new());
    }
    let mut free = Vec::with_capacity(sm.element_count());
    let mut quarter_of = Vec::with_capacity(sm.element_count());
    let mut quarter = vec![(0.0, 0u32); coarse.receiver_count()];
    for ((i, j), f) in free_shares(sm, covers) {
        let q = coarse_receiver(sm, coarse, i, j) - coarse.first_receiver as usize;
        (quarter[q].0, quarter[q].1) = (quarter[q].0 + f, quarter[q].1 + 1);
        free.push(f);
        quarter_of.push(q);
    }
    for (f, &q) in free.iter_mut().zip(&quarter_of) {
        let mean = quarter[q].0 / f64::from(quarter[q].1.max(1));
        *f = if mean > 1e-9 { *f / mean } else { 0.0 };
    }
    (straddling, free)
}

/// In a shot received by `coarse` (a coarse shot's coarse pass), the patches of surface
/// `s` (grid `sm`) that take it on their elements: those near the shooter, if they are at
/// least `COARSE_NEAR_SHARE` of the surface, and then with vertex receivers all of them
/// (a row of vertices between the two kinds would take both). `None`: all take it on
/// quarters. Without a coarse pass, all take it on elements.
pub(super) fn fine_patches(coarse: Option<&Pass>, s: usize, sm: &SurfaceMesh) -> Option<Rect> {
    let everything = Rect { columns: 0..sm.u, rows: 0..sm.v };
    let Some(pass) = coarse else { return Some(everything) };
    let near = pass.near_patches(s).filter(|r| r.share(sm.u, sm.v) >= COARSE_NEAR_SHARE);
    near.map(|near| if sm.vertex_receivers { everything } else { near })
}

impl Pass<'_> {
    /// The patches of surface `s` near the shooter for the size of its cells here
    /// (`COARSE_NEAR`), as their columns and rows (over-estimated: from the first to
    /// the last column, and row, such a patch can be in).
    pub(super) fn near_patches(&self, s: usize) -> Option<Rect> {
        let grid = &self.ctx.receivers[s];
        let shape = &grid.shape;
        let (cols, rows) = grid.element_grid();
        let reach =
            COARSE_NEAR * (shape.edge_s.length() / f64::from(cols)).max(shape.edge_t.length() / f64::from(rows));
        let shooter = &self.ctx.shooter.bounds;
        if self.ctx.surfaces[s].bounds.distance(shooter) >= reach {
            return None;
        }
        // The strips of patches along each side within reach.
        let strips = |count: u32, strip: &dyn Fn(f64, f64) -> [DVec3; 4]| {
            let n = f64::from(count);
            let near =
                |k: &u32| Aabb::from_points(&strip(f64::from(*k) / n, f64::from(*k + 1) / n)).distance(shooter) < reach;
            Some((0..count).find(near)?..(0..count).rev().find(near)? + 1)
        };
        let columns = strips(grid.u, &|s0, s1| {
            [shape.point(s0, 0.0), shape.point(s1, 0.0), shape.point(s0, 1.0), shape.point(s1, 1.0)]
        })?;
        let rows = strips(grid.v, &|t0, t1| {
            [shape.point(0.0, t0), shape.point(1.0, t0), shape.point(0.0, t1), shape.point(1.0, t1)]
        })?;
        Some(Rect { columns, rows })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Limits, Scene};

    #[test]
    fn coarse_receivers_split_each_patch_into_quarters_that_its_elements_fill() {
        let src = "gn_material m radiosity reflect 0.5 0.5 0.5\n\
                   gn_material e radiosity reflect 0 0 0 emission 1 1 1\n\
                   gn_model a recsurface {{0 0 0} {1 0 0} {0 1 0}} subdivide 2 1 elements 7 2 material m\n\
                   gn_model b recsurface {{0 0 1} {0 1 1} {1 0 1}} subdivide 1 3 elements 1 1 material e\n\
                   gn_camera c eye 0 0 -5 lookat 0 0 0\ngn_render c\n";
        let scene = Scene::from_script(src, &Limits::default()).expect("a valid scene");
        let mesh = Mesh::new(&scene);
        let coarse = coarse_grid(&mesh);
        // Halves along sides of at least COARSE_SPLIT elements (7 x 2 elements: two
        // halves a patch), numbered surface after surface.
        assert_eq!(coarse.iter().map(SurfaceMesh::receiver_count).collect::<Vec<_>>(), [2 * 2, 3]);
        assert_eq!((coarse[0].first_receiver, coarse[1].first_receiver), (0, 4));
        for (sm, csm) in mesh.surfaces.iter().zip(&coarse) {
            let (cols, rows) = sm.element_grid();
            let mut used = vec![0; csm.receiver_count()];
            for j in 0..rows {
                for i in 0..cols {
                    let k = coarse_receiver(sm, csm, i, j);
                    let local = k - csm.first_receiver as usize;
                    let (ci, cj) = (
                        (local % csm.receiver_grid().0 as usize) as u32,
                        (local / csm.receiver_grid().0 as usize) as u32,
                    );
                    // In the element's own patch.
                    assert_eq!((ci / csm.elements[0], cj / csm.elements[1]), (i / sm.elements[0], j / sm.elements[1]));
                    used[local] += 1;
                }
            }
            assert!(used.iter().all(|&n| n > 0), "every quarter stands for some elements: {used:?}");
        }
    }
}
