//! What each surface needs for a solve, fixed at its start: its frame and material, the
//! surfaces lying on it and what they make of its receivers, and the light the solve
//! starts from (an emitter that others lie on emits from its free part only).

use glam::DVec3;

use super::coarse::coarse_straddles;
use super::contact;
use super::kernel::Frame;
use super::schedule::Channels;
use super::straddle::{corner_weights, free_shares, straddles, Straddle};
use super::visibility::Occluders;
use crate::geom::Aabb;
use crate::mesh::{Mesh, SurfaceMesh};
use crate::scene::Scene;

/// What one surface needs for the solve, fixed at the start.
#[derive(Clone, Debug)]
pub(super) struct SurfaceInfo {
    pub(super) frame: Frame,
    /// Receiver at grid coordinates (s, t): local x = s * sx + t * tx, y = t * ty.
    pub(super) sx: f64,
    pub(super) tx: f64,
    pub(super) ty: f64,
    pub(super) reflect: DVec3,
    pub(super) emission: DVec3,
    pub(super) corners: [DVec3; 4],
    pub(super) bounds: Aabb,
    /// The footprints of the surfaces lying on it, in its (s, t) (`contact::covers`).
    pub(super) covers: Vec<contact::Quad2>,
    /// Its element-centre receivers whose elements a cover's edge crosses, by receiver.
    pub(super) straddles: Vec<Straddle>,
    /// The same for its coarse receivers (patch quarters, `coarse_grid`), and per element
    /// the share of its quarter's light a coarse shot gives it (`coarse_straddles`;
    /// empty: all alike).
    pub(super) coarse_straddles: Vec<Straddle>,
    pub(super) coarse_weights: Vec<f64>,
    /// With vertex receivers and covers, per element the weights of its four vertices
    /// (`corner_weights`; empty: a quarter each).
    pub(super) corner_weights: Vec<[f64; 4]>,
}

impl SurfaceInfo {
    /// Surface `sm` with its material's `reflect` and `emission`; nothing lies on it yet.
    fn new(sm: &SurfaceMesh, reflect: DVec3, emission: DVec3) -> SurfaceInfo {
        let shape = &sm.shape;
        let axis_x = shape.edge_s.normalize();
        let frame = Frame { origin: shape.origin, axis_x, axis_y: shape.normal.cross(axis_x), normal: shape.normal };
        let corners = shape.corners();
        SurfaceInfo {
            frame,
            sx: shape.edge_s.dot(axis_x),
            tx: shape.edge_t.dot(axis_x),
            ty: shape.edge_t.dot(frame.axis_y),
            reflect,
            emission,
            corners,
            bounds: Aabb::from_points(&corners),
            covers: Vec::new(),
            coarse_straddles: Vec::new(),
            coarse_weights: Vec::new(),
            corner_weights: Vec::new(),
            straddles: Vec::new(),
        }
    }

    /// Finds the surfaces lying on surface `r` (`sm`, its coarse grid `coarse`) and what
    /// they make of its receivers in shots of `rays` ray targets; `scale` is the scene's
    /// size.
    pub(super) fn lay_covers(
        &mut self,
        r: usize,
        (sm, coarse): (&SurfaceMesh, &SurfaceMesh),
        occluders: &Occluders,
        scale: f64,
        rays: u8,
    ) {
        self.covers = contact::covers(occluders.bvh(), r, scale);
        self.straddles = straddles(sm, &self.covers, rays);
        self.corner_weights = corner_weights(sm, &self.covers);
        (self.coarse_straddles, self.coarse_weights) = coarse_straddles(sm, coarse, &self.covers, rays);
    }
}

/// Every surface of `mesh` with its material from `scene`.
pub(super) fn surface_infos(scene: &Scene, mesh: &Mesh) -> Vec<SurfaceInfo> {
    mesh.surfaces
        .iter()
        .map(|sm| {
            let material = &scene.materials[sm.material as usize];
            SurfaceInfo::new(sm, material.reflect, material.emission)
        })
        .collect()
}

/// The scene's size, for relative tolerances: the larger of the extent of its surfaces and
/// triangles and their farthest coordinate from the origin (1 for an empty scene).
pub(super) fn scene_scale(surfaces: &[SurfaceInfo], tris: &crate::mesh::Triangles) -> f64 {
    let mut bounds = surfaces.iter().fold(Aabb::EMPTY, |b, info| b.union(info.bounds));
    if let Some(root) = tris.group_nodes().first() {
        bounds = bounds.union(root.bounds);
    }
    if bounds.is_empty() {
        return 1.0;
    }
    bounds.extent().max_element().max(bounds.min.abs().max(bounds.max.abs()).max_element())
}

/// The light a solve starts from.
pub(super) struct StartingLight {
    /// Per receiver: its surface's emission.
    pub(super) receiver_radiosity: Channels,
    /// Per element: its surface's emission, on its free share where covers lie.
    pub(super) element_unshot: Channels,
    /// Per patch: the mean of its elements' emission.
    pub(super) emitted: Vec<DVec3>,
}

/// Each surface's emission (`emission` per patch) on its receivers and elements. An
/// emitter that others lie on emits from its free part only: each element starts at its
/// free share of the emission, each patch at its elements' mean, and only that counts as
/// emitted (an element half under a cover shoots from its free part, so its whole
/// emission through it would double its light).
pub(super) fn starting_light(mesh: &Mesh, surfaces: &[SurfaceInfo], emission: &[DVec3]) -> StartingLight {
    let mut receiver_radiosity = Channels::with_capacity(mesh.receiver_count());
    let mut element_unshot = Channels::with_capacity(mesh.element_count());
    for (sm, info) in mesh.surfaces.iter().zip(surfaces) {
        receiver_radiosity.extend(info.emission, sm.receiver_count());
        element_unshot.extend(info.emission, sm.element_count());
    }
    let mut emitted = emission.to_vec();
    for (sm, info) in mesh.surfaces.iter().zip(surfaces) {
        if info.covers.is_empty() || info.emission == DVec3::ZERO {
            continue;
        }
        let per_patch = (sm.elements[0] * sm.elements[1]) as usize;
        for (k, ((i, j), share)) in free_shares(sm, &info.covers).enumerate() {
            let e = sm.first_element as usize + k;
            for c in [&mut element_unshot.r, &mut element_unshot.g, &mut element_unshot.b] {
                c[e] *= share;
            }
            if !sm.vertex_receivers {
                let q = sm.receiver(i, j);
                for c in [&mut receiver_radiosity.r, &mut receiver_radiosity.g, &mut receiver_radiosity.b] {
                    c[q] *= share;
                }
            }
            emitted[sm.first_patch as usize + k / per_patch] -= info.emission * ((1.0 - share) / per_patch as f64);
        }
    }
    StartingLight { receiver_radiosity, element_unshot, emitted }
}
