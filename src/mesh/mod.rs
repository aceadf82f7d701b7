//! The patch mesh the solver and the renderer share: each surface's U x V patches and its
//! (U+1) x (V+1) vertex grid, each patch's M x N elements (`elements`, 1 x 1 without it)
//! and the points where light is received, numbered so that every relation is arithmetic
//! (O(1), no pointers), with per-patch data in contiguous arrays (structure of arrays) so
//! the solver's inner loop streams through memory.
//!
//! Numbering: surface `s` owns patches `first_patch .. first_patch + U*V` and vertices
//! `first_vertex .. first_vertex + (U+1)*(V+1)`. Patch (i, j), with i along P0->P1 and j
//! along P0->P2, is `first_patch + j*U + i`; vertex (i, j) is `first_vertex + j*(U+1) + i`.
//!
//! Elements: the surface's element grid is (U*M) x (V*N) cells; element (i, j) lies in
//! patch (i / M, j / N), and elements are numbered patch by patch (`SurfaceMesh::element`).
//! Patches shoot; elements receive (substructuring, Cohen et al. 1986). A surface without
//! `elements` receives at its patch centres: one receiver per patch, receiver (i, j) =
//! patch (i, j). A surface with `elements` receives at its element centres, (U*M) x (V*N)
//! receivers, or with `receivers vertices` at its element vertices (Wallace, Elmquist and
//! Haines 1989): (U*M + 1) x (V*N + 1) receivers, receiver (i, j) at (s, t) =
//! (i / (U*M), j / (V*N)), an element's radiosity the mean of its four vertices'. A
//! patch's radiosity is the mean of its elements'. Receivers are numbered
//! `first_receiver + j * cols + i`.

pub mod field;
pub mod plan;
pub mod triangle_groups;
pub mod triangles;

use glam::DVec3;

use crate::geom::Parallelogram;
use crate::scene::Scene;

pub use plan::{Plan, SurfacePlan};
pub use triangles::Triangles;

/// Receivers on a surface's edges are moved this fraction of an element into the
/// surface, so that a receiver on a seam between two surfaces sees the other one as the
/// points just inside its own surface do (the limit of the form factor, not its value in
/// the other surface's plane), and its shadow rays do not start inside the other one.
pub const EDGE_INSET: f64 = 1e-4;

/// Shadow rays from a receiver on a surface's edge (a vertex receiver, or a plain
/// patch's corner) leave this fraction of a cell inside it. The surface across the seam
/// may stand a hair in front of this one's plane (the Gems room's blocks are rounded to
/// 0.04 mm: the top of the short block overhangs a face by 0.2 mm), and rays from the
/// seam itself would pass under that rim, so that the face's top row of plain patches
/// would lose most of the light from the ceiling and the left wall.
pub const RAY_EDGE_INSET: f64 = 0.125;

/// One surface's place in the mesh.
#[derive(Clone, Debug)]
pub struct SurfaceMesh {
    /// The surface's exact geometry (for ray casting and form factors).
    pub shape: Parallelogram,
    /// Cells along P0->P1 (`u`) and along P0->P2 (`v`).
    pub u: u32,
    pub v: u32,
    pub first_patch: u32,
    pub first_vertex: u32,
    /// Index into `Scene::materials`.
    pub material: u32,
    /// Elements per patch along P0->P1 and P0->P2 (`[1, 1]` without `elements`).
    pub elements: [u32; 2],
    /// The surface has `elements`: its receivers cast their shadow rays to points
    /// spread over the shooter (not from their corners to its centre, as without).
    pub has_elements: bool,
    /// The surface receives at its element vertices (`receivers vertices`), not at its
    /// element centres.
    pub vertex_receivers: bool,
    pub first_element: u32,
    pub first_receiver: u32,
    /// Which part of which scene surface it is (the whole surface, but in a planned mesh).
    pub piece: Piece,
}

/// Where a [`SurfaceMesh`] lies on its scene surface: in a planned mesh
/// ([`Mesh::from_plan`]) a rectangle of the plan's patch grid, all at one level.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Piece {
    /// The scene surface.
    pub surface: u32,
    /// Its first patch (i, j) in the plan's patch grid of that surface.
    pub first: [u32; 2],
    /// The refinement level of its patches (elements = base elements x 2^level).
    pub level: u8,
}

/// A planned mesh's map from each scene surface's plan patches to the pieces holding them.
#[derive(Clone, Debug)]
pub struct PlanLayout {
    /// Per scene surface: its plan's patches each way.
    pub patches: Vec<[u32; 2]>,
    /// Per scene surface: its plan's elements per patch at level 0.
    pub base_elements: Vec<[u32; 2]>,
    /// Per scene surface, per plan patch (row-major): the piece (index into `surfaces`).
    pub piece_of_patch: Vec<Vec<u32>>,
}

impl SurfaceMesh {
    pub fn patch_count(&self) -> usize {
        self.u as usize * self.v as usize
    }

    pub fn vertex_count(&self) -> usize {
        (self.u as usize + 1) * (self.v as usize + 1)
    }

    /// The global index of patch (i, j).
    pub fn patch(&self, i: u32, j: u32) -> usize {
        self.first_patch as usize + j as usize * self.u as usize + i as usize
    }

    /// The global index of vertex (i, j), 0 <= i <= U, 0 <= j <= V.
    pub fn vertex(&self, i: u32, j: u32) -> usize {
        self.first_vertex as usize + j as usize * (self.u as usize + 1) + i as usize
    }

    /// The patch holding parallelogram coordinates (s, t) in [0, 1]^2 (edges go to the
    /// last patch, so s = 1 is inside).
    pub fn patch_at(&self, s: f64, t: f64) -> (u32, u32) {
        cell_at(self.u, self.v, s, t)
    }

    /// Element columns (along P0->P1) and rows: U*M and V*N.
    #[inline]
    pub fn element_grid(&self) -> (u32, u32) {
        (self.u * self.elements[0], self.v * self.elements[1])
    }

    pub fn element_count(&self) -> usize {
        let (c, r) = self.element_grid();
        c as usize * r as usize
    }

    /// The global index of element (i, j) of the element grid. Elements are numbered
    /// patch by patch (a patch's M x N elements are contiguous, row by row), so a run of
    /// patches owns a run of elements.
    #[inline]
    pub fn element(&self, i: u32, j: u32) -> usize {
        let [m, n] = self.elements;
        let patch = (j / n) as usize * self.u as usize + (i / m) as usize;
        self.first_element as usize + patch * (m * n) as usize + (j % n) as usize * m as usize + (i % m) as usize
    }

    /// The global index of the first element of patch `local` (0-based within the
    /// surface).
    #[inline]
    pub fn patch_first_element(&self, local: usize) -> usize {
        self.first_element as usize + local * (self.elements[0] * self.elements[1]) as usize
    }

    /// The element holding (s, t) in [0, 1]^2, in element-grid coordinates.
    pub fn element_at(&self, s: f64, t: f64) -> (u32, u32) {
        let (c, r) = self.element_grid();
        cell_at(c, r, s, t)
    }

    /// Receiver columns and rows: the element grid (U*M) x (V*N), or its vertex grid
    /// (U*M + 1) x (V*N + 1) with vertex receivers.
    #[inline]
    pub fn receiver_grid(&self) -> (u32, u32) {
        let (c, r) = self.element_grid();
        if self.vertex_receivers {
            (c + 1, r + 1)
        } else {
            (c, r)
        }
    }

    pub fn receiver_count(&self) -> usize {
        let (c, r) = self.receiver_grid();
        c as usize * r as usize
    }

    /// The global index of receiver (i, j).
    #[inline]
    pub fn receiver(&self, i: u32, j: u32) -> usize {
        self.first_receiver as usize + j as usize * self.receiver_grid().0 as usize + i as usize
    }

    /// Parallelogram coordinate of receiver column `i` (0 <= i < receiver columns) along
    /// P0->P1: an element centre, or an element vertex moved `EDGE_INSET` of an element
    /// inside the surface on its edges.
    #[inline]
    pub fn receiver_s(&self, i: u32) -> f64 {
        receiver_coord(self.vertex_receivers, i, self.element_grid().0)
    }

    /// As [`SurfaceMesh::receiver_s`], along P0->P2.
    #[inline]
    pub fn receiver_t(&self, j: u32) -> f64 {
        receiver_coord(self.vertex_receivers, j, self.element_grid().1)
    }

    /// Where the shadow rays of receiver column `i` leave, along P0->P1: the receiver,
    /// or for a vertex on the surface's edge, `RAY_EDGE_INSET` of an element inside.
    #[inline]
    pub fn ray_s(&self, i: u32) -> f64 {
        ray_coord(self.vertex_receivers, i, self.element_grid().0)
    }

    /// As [`SurfaceMesh::ray_s`], along P0->P2.
    #[inline]
    pub fn ray_t(&self, j: u32) -> f64 {
        ray_coord(self.vertex_receivers, j, self.element_grid().1)
    }

    /// Where receiver (i, j) is.
    #[inline]
    pub fn receiver_point(&self, i: u32, j: u32) -> DVec3 {
        self.shape.point(self.receiver_s(i), self.receiver_t(j))
    }
}

/// The cell of a `cols` x `rows` grid holding (s, t) (edges go to the last cell).
fn cell_at(cols: u32, rows: u32, s: f64, t: f64) -> (u32, u32) {
    let i = ((s * f64::from(cols)) as u32).min(cols - 1);
    let j = ((t * f64::from(rows)) as u32).min(rows - 1);
    (i, j)
}

/// Coordinate of receiver `i`'s ray origin along a side of `cells` cells.
#[inline]
fn ray_coord(at_vertices: bool, i: u32, cells: u32) -> f64 {
    cell_coord(at_vertices, i, cells, RAY_EDGE_INSET)
}

/// Coordinate of receiver `i` along a side of `cells` cells.
#[inline]
fn receiver_coord(at_vertices: bool, i: u32, cells: u32) -> f64 {
    cell_coord(at_vertices, i, cells, EDGE_INSET)
}

/// Coordinate of cell `i`'s centre, or of grid vertex `i`, along a side of `cells` cells
/// (a vertex on the side's ends moved `inset` of a cell inside).
#[inline]
fn cell_coord(at_vertices: bool, i: u32, cells: u32, inset: f64) -> f64 {
    if at_vertices {
        vertex_coord(i, cells, inset)
    } else {
        (f64::from(i) + 0.5) / f64::from(cells)
    }
}

/// Coordinate of grid vertex `i` of `cells` cells, moved `inset` of a cell inside on the
/// side's ends.
#[inline]
pub fn vertex_coord(i: u32, cells: u32, inset: f64) -> f64 {
    let cells = f64::from(cells);
    (f64::from(i) / cells).clamp(inset / cells, 1.0 - inset / cells)
}

#[derive(Clone, Debug)]
pub struct Mesh {
    pub surfaces: Vec<SurfaceMesh>,
    /// Per patch: centre point.
    pub patch_center: Vec<DVec3>,
    /// Per patch: area.
    pub patch_area: Vec<f64>,
    /// Per patch: the surface it belongs to (for the patch -> (surface, i, j) map).
    pub patch_surface: Vec<u32>,
    /// Per vertex: position.
    pub vertex_position: Vec<DVec3>,
    element_count: usize,
    receiver_count: usize,
    /// For a planned mesh, where each scene surface's plan patches are; `None`: every
    /// surface is one piece, the scene surface of the same index.
    pub plan: Option<PlanLayout>,
    /// The scene's triangle meshes: their patches and elements, numbered apart from the
    /// parallelograms' (`Triangles`).
    pub triangles: Triangles,
}

impl Mesh {
    /// Meshes a validated scene (whose patch count the limits have already bounded) as
    /// the user wrote it: its patches, their `elements` and its `receivers`.
    pub fn new(scene: &Scene) -> Mesh {
        let layout = scene.surfaces.iter().map(|s| (s.elements, s.elements.is_some() && s.vertex_receivers)).collect();
        Mesh::with_elements(scene, layout, &Triangles::planned_levels(scene))
    }

    /// Meshes each scene surface as its `subdivide` says, with the elements and receivers
    /// given per surface (`None`: one element a patch, receiving at its centre), and each
    /// triangle split to its level of `triangle_levels`.
    pub fn with_elements(scene: &Scene, layout: Vec<(Option<[u32; 2]>, bool)>, triangle_levels: &[u8]) -> Mesh {
        let mut mesh = Mesh::empty();
        mesh.triangles = Triangles::with_levels(scene, triangle_levels);
        for (index, (surface, (elements, vertex_receivers))) in scene.surfaces.iter().zip(layout).enumerate() {
            let [p0, p1, p2] = surface.corners;
            // Validation refused degenerate surfaces, so this cannot fail for a Scene.
            let Some(shape) = Parallelogram::new(p0, p1, p2) else { continue };
            let [u, v] = surface.subdivide;
            let sm = SurfaceMesh {
                shape,
                u,
                v,
                first_patch: mesh.patch_center.len() as u32,
                first_vertex: mesh.vertex_position.len() as u32,
                material: surface.material as u32,
                elements: elements.unwrap_or([1, 1]),
                has_elements: elements.is_some(),
                vertex_receivers: elements.is_some() && vertex_receivers,
                first_element: mesh.element_count as u32,
                first_receiver: mesh.receiver_count as u32,
                piece: Piece { surface: index as u32, first: [0, 0], level: 0 },
            };
            mesh.push_surface(sm);
        }
        mesh
    }

    fn empty() -> Mesh {
        Mesh {
            surfaces: Vec::new(),
            patch_center: Vec::new(),
            patch_area: Vec::new(),
            patch_surface: Vec::new(),
            vertex_position: Vec::new(),
            element_count: 0,
            receiver_count: 0,
            plan: None,
            triangles: Triangles::default(),
        }
    }

    /// Appends surface `sm` (its first patch, vertex, element and receiver already set
    /// to the mesh's counts) with its patches and vertices.
    fn push_surface(&mut self, sm: SurfaceMesh) {
        let index = self.surfaces.len() as u32;
        let (u, v, shape) = (sm.u, sm.v, sm.shape);
        self.element_count += sm.element_count();
        self.receiver_count += sm.receiver_count();
        let area = shape.area() / (f64::from(u) * f64::from(v));
        self.patch_center.reserve(sm.patch_count());
        for j in 0..v {
            for i in 0..u {
                let s = (f64::from(i) + 0.5) / f64::from(u);
                let t = (f64::from(j) + 0.5) / f64::from(v);
                self.patch_center.push(shape.point(s, t));
                self.patch_area.push(area);
                self.patch_surface.push(index);
            }
        }
        self.vertex_position.reserve(sm.vertex_count());
        for j in 0..=v {
            for i in 0..=u {
                self.vertex_position.push(shape.point(f64::from(i) / f64::from(u), f64::from(j) / f64::from(v)));
            }
        }
        self.surfaces.push(sm);
    }

    /// The scene surfaces the mesh covers (its pieces' surfaces).
    pub fn scene_surface_count(&self) -> usize {
        self.surfaces.last().map_or(0, |sm| sm.piece.surface as usize + 1)
    }

    /// The piece holding plan patch (i, j) of scene surface `surface`, and the patch's
    /// (i, j) within it. In an unplanned mesh the patches are the surface's own.
    pub fn piece_patch(&self, surface: usize, i: u32, j: u32) -> (usize, (u32, u32)) {
        let piece = match &self.plan {
            Some(plan) => plan.piece_of_patch[surface][(j * plan.patches[surface][0] + i) as usize] as usize,
            None => surface,
        };
        let first = self.surfaces[piece].piece.first;
        (piece, (i - first[0], j - first[1]))
    }

    /// The element and the patch (global indices) holding (s, t) in [0, 1]^2 of scene
    /// surface `surface` (edges go to the last ones), in a planned mesh or an unplanned
    /// one; `None` if the mesh does not cover that surface.
    pub fn element_at(&self, surface: usize, s: f64, t: f64) -> Option<(usize, usize)> {
        let (s, t) = (s.clamp(0.0, 1.0), t.clamp(0.0, 1.0));
        let Some(plan) = &self.plan else {
            let sm = self.surfaces.get(surface).filter(|sm| sm.piece.surface as usize == surface)?;
            let (i, j) = sm.element_at(s, t);
            let [m, n] = sm.elements;
            return Some((sm.element(i, j), sm.patch(i / m, j / n)));
        };
        let [p, q] = *plan.patches.get(surface)?;
        let (pi, pj) = cell_at(p, q, s, t);
        let (piece, (li, lj)) = self.piece_patch(surface, pi, pj);
        let sm = &self.surfaces[piece];
        let [m, n] = sm.elements;
        // The element within the patch, from the point's place in it.
        let (a, b) = cell_at(m, n, s * f64::from(p) - f64::from(pi), t * f64::from(q) - f64::from(pj));
        Some((sm.element(li * m + a, lj * n + b), sm.patch(li, lj)))
    }

    pub fn patch_count(&self) -> usize {
        self.patch_center.len()
    }

    /// The area-weighted mean over scene surface `s` of `per_patch` (a value per patch of
    /// the mesh, such as radiosity): over its pieces in a planned mesh, over surface `s`'s
    /// own patches in an unplanned one.
    pub fn surface_mean(&self, s: usize, per_patch: &[DVec3]) -> DVec3 {
        let (mut sum, mut area) = (DVec3::ZERO, 0.0);
        for sm in self.surfaces.iter().filter(|sm| sm.piece.surface as usize == s) {
            let patches = sm.first_patch as usize..sm.first_patch as usize + sm.patch_count();
            for (b, a) in per_patch[patches.clone()].iter().zip(&self.patch_area[patches]) {
                sum += *b * *a;
                area += a;
            }
        }
        sum / area
    }

    pub fn vertex_count(&self) -> usize {
        self.vertex_position.len()
    }

    /// Elements over all surfaces (a patch without `elements` is one element).
    pub fn element_count(&self) -> usize {
        self.element_count
    }

    /// Points where light is received, over all surfaces: patch centres, or element
    /// vertices on surfaces with `elements`.
    /// The length of a per-receiver radiosity slice (`Solution::receiver_radiosity`):
    /// the parallelograms' receivers, then the triangle elements.
    pub fn receiver_value_count(&self) -> usize {
        self.receiver_count() + self.triangles.element_count()
    }

    /// The length of a per-patch radiosity slice (`Solution::radiosity`): the
    /// parallelograms' patches, then the triangle patches.
    pub fn patch_value_count(&self) -> usize {
        self.patch_count() + self.triangles.patch_count()
    }

    pub fn receiver_count(&self) -> usize {
        self.receiver_count
    }

    /// Whether some surface has `elements`.
    pub fn has_elements(&self) -> bool {
        self.surfaces.iter().any(|s| s.has_elements)
    }

    /// Patch -> (surface, i, j).
    pub fn patch_coords(&self, patch: usize) -> (usize, u32, u32) {
        let s = self.patch_surface[patch] as usize;
        let sm = &self.surfaces[s];
        let local = (patch - sm.first_patch as usize) as u32;
        (s, local % sm.u, local / sm.u)
    }

    /// The patch's four vertices in boundary order (counter-clockwise seen from the front):
    /// (i, j), (i+1, j), (i+1, j+1), (i, j+1).
    pub fn patch_vertices(&self, patch: usize) -> [usize; 4] {
        let (s, i, j) = self.patch_coords(patch);
        let sm = &self.surfaces[s];
        [sm.vertex(i, j), sm.vertex(i + 1, j), sm.vertex(i + 1, j + 1), sm.vertex(i, j + 1)]
    }

    pub fn patch_corners(&self, patch: usize) -> [DVec3; 4] {
        self.patch_vertices(patch).map(|v| self.vertex_position[v])
    }

    /// The patch's unit front normal.
    pub fn patch_normal(&self, patch: usize) -> DVec3 {
        self.surfaces[self.patch_surface[patch] as usize].shape.normal
    }

    /// Vertex -> (its surface, the 1 to 4 patches of that surface sharing it). Only
    /// patches of one surface share a vertex: surfaces are meshed independently.
    pub fn vertex_patches(&self, surface: usize, vertex: usize) -> impl Iterator<Item = usize> + '_ {
        let sm = &self.surfaces[surface];
        let local = (vertex - sm.first_vertex as usize) as u32;
        let (i, j) = (local % (sm.u + 1), local / (sm.u + 1));
        let is = i.saturating_sub(1)..=i.min(sm.u - 1);
        let js = j.saturating_sub(1)..=j.min(sm.v - 1);
        js.flat_map(move |pj| is.clone().map(move |pi| sm.patch(pi, pj)))
    }

    /// Per-vertex values as the mean of the patches sharing each vertex (the seed's
    /// Gouraud rule), for any per-patch quantity.
    pub fn vertex_means(&self, per_patch: &[DVec3]) -> Vec<DVec3> {
        let mut out = Vec::with_capacity(self.vertex_count());
        for (s, sm) in self.surfaces.iter().enumerate() {
            for v in sm.first_vertex as usize..sm.first_vertex as usize + sm.vertex_count() {
                let (sum, n) =
                    self.vertex_patches(s, v).fold((DVec3::ZERO, 0.0), |(sum, n), p| (sum + per_patch[p], n + 1.0));
                out.push(sum / n);
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Limits;

    fn scene_with(u: u32, v: u32) -> Scene {
        let src = format!(
            "gn_material m radiosity reflect 0.5 0.5 0.5 emission 1 1 1\n\
             gn_model a recsurface {{{{0 0 0}} {{2 0 0}} {{0.5 3 0}}}} subdivide {u} {v} material m\n\
             gn_model b recsurface {{{{0 0 1}} {{0 0 2}} {{1 0 1}}}} subdivide 3 2 material m\n\
             gn_camera c eye 0 0 5 lookat 0 0 0\ngn_render c\n"
        );
        Scene::from_script(&src, &Limits::default()).unwrap()
    }

    #[test]
    fn index_relations_hold_for_odd_and_even_subdivisions() {
        for (u, v) in [(1, 1), (2, 2), (3, 5), (4, 7), (6, 1)] {
            let scene = scene_with(u, v);
            let mesh = Mesh::new(&scene);
            assert_eq!(mesh.patch_count() as u64, scene.patch_count());
            assert_eq!(mesh.vertex_count(), (u as usize + 1) * (v as usize + 1) + 12);
            for (s, sm) in mesh.surfaces.iter().enumerate() {
                for j in 0..sm.v {
                    for i in 0..sm.u {
                        let p = sm.patch(i, j);
                        assert_eq!(mesh.patch_coords(p), (s, i, j));
                        let verts = mesh.patch_vertices(p);
                        // Every vertex of the patch lists the patch among its sharers.
                        for vtx in verts {
                            assert!(mesh.vertex_patches(s, vtx).any(|q| q == p));
                        }
                        // The centre is the mean of the corners (parallelogram cells).
                        let corners = mesh.patch_corners(p);
                        let mean = corners.iter().sum::<DVec3>() / 4.0;
                        assert!((mean - mesh.patch_center[p]).length() < 1e-12);
                        // The area is the cell's: |edge_s x edge_t| of the corners.
                        let cell = (corners[1] - corners[0]).cross(corners[3] - corners[0]).length();
                        assert!((cell - mesh.patch_area[p]).abs() < 1e-12);
                    }
                }
                // Sharers per vertex: 1 at corners, 2 on edges, 4 inside (for U, V > 1).
                let total: usize = (sm.first_vertex as usize..sm.first_vertex as usize + sm.vertex_count())
                    .map(|vtx| mesh.vertex_patches(s, vtx).count())
                    .sum();
                assert_eq!(total, 4 * sm.patch_count());
                let area: f64 = (sm.first_patch as usize..sm.first_patch as usize + sm.patch_count())
                    .map(|p| mesh.patch_area[p])
                    .sum();
                assert!((area - sm.shape.area()).abs() < 1e-9 * sm.shape.area());
            }
        }
    }

    #[test]
    fn patch_at_maps_coordinates_to_cells() {
        let scene = scene_with(4, 3);
        let mesh = Mesh::new(&scene);
        let sm = &mesh.surfaces[0];
        assert_eq!(sm.patch_at(0.0, 0.0), (0, 0));
        assert_eq!(sm.patch_at(0.3, 0.5), (1, 1));
        assert_eq!(sm.patch_at(1.0, 1.0), (3, 2));
    }

    #[test]
    fn element_at_finds_the_element_and_patch_holding_a_point_in_plain_and_planned_meshes() {
        // The user's mesh with `elements`: each element's centre is in that element.
        let src = "gn_material m radiosity reflect 0.5 0.5 0.5 emission 1 1 1\n\
                   gn_model a recsurface {{0 0 0} {2 0 0} {0.5 3 0}} subdivide 3 2 elements 2 3 material m\n\
                   gn_model b recsurface {{0 0 1} {0 0 2} {1 0 1}} subdivide 2 2 material m\n\
                   gn_camera c eye 0 0 5 lookat 0 0 0\ngn_render c\n";
        let mesh = Mesh::new(&Scene::from_script(src, &Limits::default()).unwrap());
        let mut seen = vec![false; mesh.element_count()];
        for (s, sm) in mesh.surfaces.iter().enumerate() {
            let (cols, rows) = sm.element_grid();
            for j in 0..rows {
                for i in 0..cols {
                    let (u, v) = ((f64::from(i) + 0.5) / f64::from(cols), (f64::from(j) + 0.5) / f64::from(rows));
                    let (element, patch) = mesh.element_at(s, u, v).unwrap();
                    assert_eq!(element, sm.element(i, j));
                    assert_eq!(patch, sm.patch(i / sm.elements[0], j / sm.elements[1]));
                    seen[element] = true;
                }
            }
        }
        assert!(seen.iter().all(|&s| s));
        assert_eq!(mesh.element_at(2, 0.5, 0.5), None);

        // The solver's planned mesh, refined unevenly: the same element as the field's
        // lookup (its receivers are element centres, receiver (i, j) of a piece being
        // its element (i, j)).
        let scene =
            Scene::from_script(include_str!("../../benches/scenes/gems-room-2k.gn"), &Limits::default()).unwrap();
        let mut plan = Plan::automatic(&scene);
        plan.refine(&[(1, 5), (1, 5), (1, 6)], u64::MAX);
        let mesh = Mesh::from_plan(&scene, &plan);
        let values = vec![DVec3::ZERO; mesh.receiver_count()];
        let field = field::Field::new(&mesh, &values).unwrap();
        for s in 0..mesh.scene_surface_count() {
            for b in 0..89 {
                for a in 0..97 {
                    let (u, v) = ((f64::from(a) + 0.31) / 97.0, (f64::from(b) + 0.63) / 89.0);
                    let receiver = field.cell_at(s, u, v).0.receiver;
                    let sm = mesh
                        .surfaces
                        .iter()
                        .find(|sm| {
                            (sm.first_receiver as usize..sm.first_receiver as usize + sm.receiver_count())
                                .contains(&receiver)
                        })
                        .unwrap();
                    let local = (receiver - sm.first_receiver as usize) as u32;
                    let (i, j) = (local % sm.receiver_grid().0, local / sm.receiver_grid().0);
                    let want = (sm.element(i, j), sm.patch(i / sm.elements[0], j / sm.elements[1]));
                    assert_eq!(mesh.element_at(s, u, v), Some(want), "surface {s} at ({u}, {v})");
                }
            }
        }
    }

    #[test]
    fn vertex_means_average_the_sharing_patches() {
        let scene = scene_with(2, 2);
        let mesh = Mesh::new(&scene);
        let values: Vec<DVec3> = (0..mesh.patch_count()).map(|p| DVec3::splat(p as f64)).collect();
        let means = mesh.vertex_means(&values);
        let sm = &mesh.surfaces[0];
        assert_eq!(means[sm.vertex(1, 1)], DVec3::splat(1.5)); // (0 + 1 + 2 + 3) / 4
        assert_eq!(means[sm.vertex(0, 0)], DVec3::splat(0.0));
        assert_eq!(means[sm.vertex(1, 0)], DVec3::splat(0.5));
    }
}
