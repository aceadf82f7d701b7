//! The solver's own layout of a scene (`mesh adaptive`): per surface a grid of shooting
//! patches, each with a square-ish grid of elements at a refinement level, and the mesh
//! it makes. The user's `subdivide` is then only the display resolution.
//!
//! A surface's plan is P x Q patches over its (s, t); patch (i, j) at level l has
//! (M 2^l) x (N 2^l) elements, M x N the surface's base elements: refining a patch splits
//! each of its elements into four (a quadtree over (s, t) whose top levels are the patch
//! grid). Levels of patches sharing an edge differ by at most one (2:1 balance), so an
//! element edge meets at most two finer ones. [`Mesh::from_plan`] groups each surface's
//! patches of one level into rectangles (greedily, row by row), each a [`SurfaceMesh`]
//! piece with the regular grid the solver works on.

use glam::DVec3;

use super::{Mesh, Piece, SurfaceMesh, Triangles};
use crate::geom::{Bvh, Parallelogram};
use crate::scene::Scene;

/// Finest refinement level: a patch's elements are split at most this many times each
/// way (elements up to 2^MAX_LEVEL times finer than the plan's base).
pub const MAX_LEVEL: u8 = 3;

/// The base element of an automatic plan is about the scene's size over this: the room
/// of the Gems program (2.2 m) gets elements of about 14 cm, patches of 4 x 4 of them.
pub(super) const ELEMENTS_ACROSS_SCENE: f64 = 16.0;
/// Base elements per patch side in an automatic plan.
pub(super) const ELEMENTS_PER_PATCH: f64 = 4.0;
/// Where a surface faces another across a narrow gap (the slot between two blocks), its
/// elements start no wider than this times the gap: the light between them changes over
/// the gap's width.
const ELEMENTS_PER_GAP: f64 = 1.0;
/// Most nearby surfaces a surface is checked against for narrow gaps.
const GAP_CANDIDATES: usize = 256;

/// One surface's plan.
#[derive(Clone, Debug, PartialEq)]
pub struct SurfacePlan {
    /// Shooting patches along P0->P1 and P0->P2.
    pub patches: [u32; 2],
    /// Elements per patch at level 0, each way.
    pub elements: [u32; 2],
    /// The surface receives on elements (shadow rays spread over the shooter); false for
    /// emitters that reflect nothing, whose patches only shoot.
    pub has_elements: bool,
    /// Per patch, row by row (`j * P + i`): its level.
    pub levels: Vec<u8>,
}

impl SurfacePlan {
    fn uniform(patches: [u32; 2], elements: [u32; 2], has_elements: bool) -> SurfacePlan {
        let n = patches[0] as usize * patches[1] as usize;
        SurfacePlan { patches, elements, has_elements, levels: vec![0; n] }
    }

    pub fn patch_count(&self) -> usize {
        self.levels.len()
    }

    /// Elements of patch `k` (row-major index).
    pub fn patch_elements(&self, k: usize) -> u64 {
        let l = u32::from(self.levels[k]);
        u64::from(self.elements[0] << l) * u64::from(self.elements[1] << l)
    }

    pub fn element_count(&self) -> u64 {
        (0..self.patch_count()).map(|k| self.patch_elements(k)).sum()
    }

    /// The level of patch (i, j).
    pub fn level(&self, i: u32, j: u32) -> u8 {
        self.levels[(j * self.patches[0] + i) as usize]
    }

    /// The patches sharing an edge with patch `k`.
    fn neighbours(&self, k: usize) -> impl Iterator<Item = usize> {
        let [p, q] = self.patches.map(|x| x as usize);
        let (i, j) = (k % p, k / p);
        let left = (i > 0).then(|| k - 1);
        let right = (i + 1 < p).then(|| k + 1);
        let down = (j > 0).then(|| k - p);
        let up = (j + 1 < q).then(|| k + p);
        [left, right, down, up].into_iter().flatten()
    }
}

/// The solver's layout of every surface of a scene, in scene order.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub surfaces: Vec<SurfacePlan>,
    /// Per triangle of the scene's meshes (in scene mesh order), its split level.
    pub triangles: Vec<u8>,
}

impl Plan {
    /// The solver's starting layout. A surface with `elements` keeps the user's patches
    /// and elements; the others get patches of about `ELEMENTS_PER_PATCH` square
    /// elements of about the scene's size over `ELEMENTS_ACROSS_SCENE`, whatever their
    /// `subdivide`. An emitter that reflects nothing gets patches of one element's size
    /// and no elements: it only shoots, and its patches sample its visibility.
    pub fn automatic(scene: &Scene) -> Plan {
        Plan::automatic_within(scene, scene.solve.budget)
    }

    /// As [`Plan::automatic`], the gap refinement within `budget` elements.
    pub fn automatic_within(scene: &Scene, budget: u64) -> Plan {
        let mut element = scene_size(scene) / ELEMENTS_ACROSS_SCENE;
        // A scene of many large surfaces starts coarser, so its plan fits the budget (the
        // user's own `elements` stay as given: the patch limit bounds them).
        let mut plan = Plan::with_element_size(scene, element);
        for _ in 0..8 {
            let count = plan.element_count();
            if count <= budget {
                break;
            }
            element *= (count as f64 / budget.max(1) as f64).sqrt().max(1.5);
            plan = Plan::with_element_size(scene, element);
        }
        plan.refine_gaps(scene, budget);
        plan
    }

    /// The starting plan with base elements of about `element`.
    fn with_element_size(scene: &Scene, element: f64) -> Plan {
        let surfaces = scene
            .surfaces
            .iter()
            .map(|surface| {
                if let Some(elements) = surface.elements {
                    return SurfacePlan::uniform(surface.subdivide, elements, true);
                }
                let [p0, p1, p2] = surface.corners;
                let lengths = [(p1 - p0).length(), (p2 - p0).length()];
                if scene.materials[surface.material].reflect.max_element() <= 0.0 {
                    let patches = lengths.map(|l| cells(l, element));
                    return SurfacePlan::uniform(patches, [1, 1], false);
                }
                let patches = lengths.map(|l| cells(l, element * ELEMENTS_PER_PATCH));
                let elements = [0, 1].map(|k| cells(lengths[k] / f64::from(patches[k]), element));
                SurfacePlan::uniform(patches, elements, true)
            })
            .collect();
        Plan { surfaces, triangles: Triangles::planned_levels(scene) }
    }

    /// Refines the patches that face another surface across a gap narrower than their
    /// elements (`ELEMENTS_PER_GAP`), before any light is known.
    fn refine_gaps(&mut self, scene: &Scene, budget: u64) {
        let shapes: Vec<(usize, Parallelogram)> = scene
            .surfaces
            .iter()
            .enumerate()
            .filter_map(|(k, s)| Some((k, Parallelogram::new(s.corners[0], s.corners[1], s.corners[2])?)))
            .collect();
        let bvh = Bvh::new(shapes.iter().map(|(_, p)| *p).collect());
        let mut wanted_levels: Vec<Vec<u8>> = self.surfaces.iter().map(|sp| vec![0; sp.patch_count()]).collect();
        for &(a, pa) in &shapes {
            let sp = &self.surfaces[a];
            if !sp.has_elements {
                continue;
            }
            let [pu, pv] = sp.patches;
            let size = [
                pa.edge_s.length() / f64::from(pu * sp.elements[0]),
                pa.edge_t.length() / f64::from(pv * sp.elements[1]),
            ];
            let element = size[0].max(size[1]);
            // Only surfaces nearer than an element can make a gap narrower than one; a
            // surface looks at no more than `GAP_CANDIDATES` of them (a pile of coincident
            // surfaces would otherwise cost the square of their number).
            let mut near = Vec::new();
            bvh.overlapping(&pa.aabb().padded(element), |k| {
                if near.len() < GAP_CANDIDATES {
                    near.push(k);
                }
            });
            for (b, pb) in near.into_iter().map(|k| shapes[k]) {
                let gap = pa.distance(pb.origin);
                // Facing: nearly opposite normals, each in front of the other, not touching.
                if b == a || pa.normal.dot(pb.normal) > -0.9 || gap <= 1e-6 * element || pb.distance(pa.origin) <= 0.0 {
                    continue;
                }
                let level = (element / (ELEMENTS_PER_GAP * gap)).log2().ceil();
                if level < 1.0 {
                    continue;
                }
                let level = (level as u8).min(MAX_LEVEL);
                // B's footprint on A's plane, grown by the gap, in A's (s, t).
                let (mut lo, mut hi) = ((f64::INFINITY, f64::INFINITY), (f64::NEG_INFINITY, f64::NEG_INFINITY));
                for c in pb.corners() {
                    let (s, t) = pa.coords(c);
                    (lo, hi) = ((lo.0.min(s), lo.1.min(t)), (hi.0.max(s), hi.1.max(t)));
                }
                let grow = (gap / pa.edge_s.length(), gap / pa.edge_t.length());
                for j in 0..pv {
                    for i in 0..pu {
                        let (s0, s1) = (f64::from(i) / f64::from(pu), f64::from(i + 1) / f64::from(pu));
                        let (t0, t1) = (f64::from(j) / f64::from(pv), f64::from(j + 1) / f64::from(pv));
                        if s1 > lo.0 - grow.0 && s0 < hi.0 + grow.0 && t1 > lo.1 - grow.1 && t0 < hi.1 + grow.1 {
                            let w = &mut wanted_levels[a][(j * pu + i) as usize];
                            *w = (*w).max(level);
                        }
                    }
                }
            }
        }
        for level in 1..=MAX_LEVEL {
            let wanted: Vec<(usize, usize)> = wanted_levels
                .iter()
                .enumerate()
                .flat_map(|(s, w)| w.iter().enumerate().filter(move |(_, &l)| l >= level).map(move |(k, _)| (s, k)))
                .filter(|&(s, k)| self.surfaces[s].levels[k] < level)
                .collect();
            self.refine(&wanted, budget);
        }
    }

    pub fn element_count(&self) -> u64 {
        self.surfaces.iter().map(SurfacePlan::element_count).sum()
    }

    /// The plan a planned mesh was made from.
    pub fn of(mesh: &Mesh) -> Option<Plan> {
        let layout = mesh.plan.as_ref()?;
        let mut surfaces: Vec<SurfacePlan> = layout
            .patches
            .iter()
            .zip(&layout.base_elements)
            .map(|(&patches, &elements)| SurfacePlan::uniform(patches, elements, true))
            .collect();
        for sm in &mesh.surfaces {
            let sp = &mut surfaces[sm.piece.surface as usize];
            sp.has_elements = sm.has_elements;
            let [i0, j0] = sm.piece.first;
            for j in j0..j0 + sm.v {
                for i in i0..i0 + sm.u {
                    sp.levels[(j * sp.patches[0] + i) as usize] = sm.piece.level;
                }
            }
        }
        Some(Plan { surfaces, triangles: mesh.triangles.level.clone() })
    }

    /// Raises each patch of `wanted` (surface, row-major patch) one level, then the
    /// patches 2:1 balance asks for, in the order given, as long as the plan stays within
    /// `budget` elements. Returns how many patches were raised.
    pub fn refine(&mut self, wanted: &[(usize, usize)], budget: u64) -> usize {
        let mut total = self.element_count();
        let mut raised = 0;
        for &(s, k) in wanted {
            let plan = &mut self.surfaces[s];
            if plan.levels[k] >= MAX_LEVEL || total + 3 * plan.patch_elements(k) > budget {
                continue;
            }
            // The patch and every neighbour it would leave two levels below, as (patch,
            // new level) pairs: the cascade touches a few patches, not the surface.
            let mut raise = vec![(k, plan.levels[k] + 1)];
            let level_of = |raise: &[(usize, u8)], p: usize| {
                raise.iter().find(|(q, _)| *q == p).map_or(plan.levels[p], |&(_, l)| l)
            };
            let mut next = 0;
            while next < raise.len() {
                let (at, level) = raise[next];
                next += 1;
                for n in plan.neighbours(at) {
                    let theirs = level_of(&raise, n);
                    if level > theirs + 1 {
                        raise.push((n, theirs + 1));
                    }
                }
            }
            let added: u64 = raise.iter().map(|&(p, _)| 3 * plan.patch_elements(p)).sum();
            if total + added > budget {
                continue;
            }
            total += added;
            raised += raise.len();
            for (p, level) in raise {
                plan.levels[p] = level;
            }
        }
        raised
    }
}

impl Plan {
    /// Raises each triangle of `wanted` one level (to `MAX_TRIANGLE_LEVEL`), in the order
    /// given, as long as the plan's elements and the triangles' stay within `budget`.
    /// Returns how many were raised.
    pub fn refine_triangles(&mut self, wanted: &[usize], budget: u64) -> usize {
        let elements = |l: u8| crate::mesh::triangles::elements_of(l) as u64;
        let mut total = self.element_count() + self.triangles.iter().map(|&l| elements(l)).sum::<u64>();
        let mut raised = 0;
        for &k in wanted {
            let Some(level) = self.triangles.get(k).copied() else { continue };
            let added = elements(level + 1) - elements(level);
            if level >= crate::mesh::triangles::MAX_TRIANGLE_LEVEL || total + added > budget {
                continue;
            }
            self.triangles[k] = level + 1;
            total += added;
            raised += 1;
        }
        raised
    }
}

/// How many cells of about `size` a side of `length` takes (at least one).
fn cells(length: f64, size: f64) -> u32 {
    ((length / size).round() as u32).max(1)
}

/// The scene's size: the largest extent of its surfaces' bounding box.
pub(super) fn scene_size(scene: &Scene) -> f64 {
    let (lo, hi) = scene.surfaces.iter().fold((DVec3::INFINITY, DVec3::NEG_INFINITY), |(lo, hi), s| {
        let [p0, p1, p2] = s.corners;
        let p3 = p1 + p2 - p0;
        [p0, p1, p2, p3].iter().fold((lo, hi), |(lo, hi), &p| (lo.min(p), hi.max(p)))
    });
    let vertices = scene.meshes.iter().flat_map(|m| &m.vertices);
    let (lo, hi) = vertices.fold((lo, hi), |(lo, hi), &p| (lo.min(p), hi.max(p)));
    (hi - lo).max_element().max(f64::MIN_POSITIVE)
}

impl Mesh {
    /// The solver's mesh of `plan`: each surface's patches of one level grouped into
    /// rectangles, each rectangle one [`SurfaceMesh`] (a piece: its own parallelogram,
    /// patch grid and element grid, receiving at element centres).
    pub fn from_plan(scene: &Scene, plan: &Plan) -> Mesh {
        let mut mesh = Mesh::empty();
        mesh.triangles = Triangles::with_levels(scene, &plan.triangles);
        let mut piece_of_patch = Vec::with_capacity(plan.surfaces.len());
        for (index, (surface, sp)) in scene.surfaces.iter().zip(&plan.surfaces).enumerate() {
            let [p0, p1, p2] = surface.corners;
            let [pu, pv] = sp.patches;
            let mut owner = vec![u32::MAX; sp.patch_count()];
            // Validation refused degenerate surfaces, so this cannot fail for a Scene.
            let Some(whole) = Parallelogram::new(p0, p1, p2) else {
                piece_of_patch.push(owner);
                continue;
            };
            for j in 0..pv {
                for i in 0..pu {
                    if owner[(j * pu + i) as usize] != u32::MAX {
                        continue;
                    }
                    let level = sp.level(i, j);
                    let free = |i: u32, j: u32, owner: &[u32]| {
                        owner[(j * pu + i) as usize] == u32::MAX && sp.level(i, j) == level
                    };
                    let mut w = 1;
                    while i + w < pu && free(i + w, j, &owner) {
                        w += 1;
                    }
                    let mut h = 1;
                    while j + h < pv && (i..i + w).all(|x| free(x, j + h, &owner)) {
                        h += 1;
                    }
                    let (s0, t0) = (f64::from(i) / f64::from(pu), f64::from(j) / f64::from(pv));
                    let (ws, ht) = (f64::from(w) / f64::from(pu), f64::from(h) / f64::from(pv));
                    // Scaled edges of a valid surface make a valid piece, however small.
                    let shape = Parallelogram::from_edges(whole.point(s0, t0), whole.edge_s * ws, whole.edge_t * ht)
                        .unwrap_or(whole);
                    let piece = mesh.surfaces.len() as u32;
                    for y in j..j + h {
                        for x in i..i + w {
                            owner[(y * pu + x) as usize] = piece;
                        }
                    }
                    let elements = sp.elements.map(|e| e << level);
                    let sm = SurfaceMesh {
                        shape,
                        u: w,
                        v: h,
                        first_patch: mesh.patch_center.len() as u32,
                        first_vertex: mesh.vertex_position.len() as u32,
                        material: surface.material as u32,
                        elements,
                        has_elements: sp.has_elements,
                        vertex_receivers: false,
                        first_element: mesh.element_count as u32,
                        first_receiver: mesh.receiver_count as u32,
                        piece: Piece { surface: index as u32, first: [i, j], level },
                    };
                    mesh.push_surface(sm);
                }
            }
            piece_of_patch.push(owner);
        }
        mesh.plan = Some(super::PlanLayout {
            patches: plan.surfaces.iter().map(|s| s.patches).collect(),
            base_elements: plan.surfaces.iter().map(|s| s.elements).collect(),
            piece_of_patch,
        });
        mesh
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Limits;

    fn gems_2k() -> Scene {
        Scene::from_script(include_str!("../../benches/scenes/gems-room-2k.gn"), &Limits::default()).unwrap()
    }

    #[test]
    fn an_automatic_plan_does_not_depend_on_the_users_subdivision() {
        let a = Plan::automatic(&gems_2k());
        let b = Plan::automatic(
            &Scene::from_script(include_str!("../../benches/scenes/gems-room-30k.gn"), &Limits::default()).unwrap(),
        );
        assert_eq!(a, b);
        // Walls of 2.2 m: 4 x 4 patches of 4 x 4 elements; the lamp shoots from small
        // patches without elements.
        assert_eq!((a.surfaces[0].patches, a.surfaces[0].elements), ([4, 4], [4, 4]));
        assert!(!a.surfaces[5].has_elements);
    }

    #[test]
    fn refining_keeps_neighbouring_levels_within_one() {
        let mut plan = Plan::automatic(&gems_2k());
        let before = plan.element_count();
        // Patch (0, 0) of the floor three times: its neighbours follow at two, then one.
        for _ in 0..3 {
            plan.refine(&[(1, 0)], u64::MAX);
        }
        let floor = &plan.surfaces[1];
        assert_eq!(floor.level(0, 0), 3);
        for k in 0..floor.patch_count() {
            for n in floor.neighbours(k) {
                assert!(floor.levels[k].abs_diff(floor.levels[n]) <= 1, "{k} and {n}");
            }
        }
        assert_eq!(floor.level(1, 0), 2);
        assert_eq!(floor.level(2, 0), 1);
        assert!(plan.element_count() > before);
        // A budget that the next refinement would pass stops it.
        let at = plan.element_count();
        assert_eq!(plan.refine(&[(0, 5)], at + 10), 0);
        assert_eq!(plan.element_count(), at);
    }

    #[test]
    fn the_pieces_of_a_plan_tile_each_surface_exactly() {
        let scene = gems_2k();
        let mut plan = Plan::automatic(&scene);
        plan.refine(&[(1, 5), (1, 6), (0, 0), (10, 0)], u64::MAX);
        let mesh = Mesh::from_plan(&scene, &plan);
        assert_eq!(mesh.element_count() as u64, plan.element_count());
        for (s, surface) in scene.surfaces.iter().enumerate() {
            let [p0, p1, p2] = surface.corners;
            let whole = Parallelogram::new(p0, p1, p2).unwrap();
            let area: f64 =
                mesh.surfaces.iter().filter(|sm| sm.piece.surface as usize == s).map(|sm| sm.shape.area()).sum();
            assert!((area - whole.area()).abs() < 1e-9 * whole.area(), "surface {s}");
            let patches: usize =
                mesh.surfaces.iter().filter(|sm| sm.piece.surface as usize == s).map(SurfaceMesh::patch_count).sum();
            assert_eq!(patches, plan.surfaces[s].patch_count());
        }
        // Every patch of the plan maps to a piece of its level holding it.
        for (s, sp) in plan.surfaces.iter().enumerate() {
            for j in 0..sp.patches[1] {
                for i in 0..sp.patches[0] {
                    let (piece, local) = mesh.piece_patch(s, i, j);
                    let sm = &mesh.surfaces[piece];
                    assert_eq!(sm.piece.level, sp.level(i, j));
                    assert_eq!(local, (i - sm.piece.first[0], j - sm.piece.first[1]));
                }
            }
        }
    }

    #[test]
    fn pieces_smaller_than_the_coordinates_resolve_are_kept_not_dropped() {
        // Patches 2e-11 wide at x = 1e6, below the spacing of f64 there: each piece is cut
        // from the surface's scaled edges, so the raised patch keeps its own piece.
        let src = "gn_material grey radiosity reflect 0.5 0.5 0.5 shade gouraud\n\
            gn_material lamp radiosity reflect 0 0 0 emission 100 100 100\n\
            gn_model lamp recsurface {{999999.999998 -0.6 0} {999999.999998 -0.6 1} {1000000 -0.6 0}} \
            subdivide 1 1 elements 1 1 material lamp\n\
            gn_model floor recsurface {{999999.999998 0 0} {1000000 0 0} {999999.999998 0 1}} \
            subdivide 100000 1 elements 1 1 material grey\n\
            gn_model lid recsurface {{999999.999998 -0.3 0} {999999.999998 -0.3 1} {1000000 -0.3 0}} \
            subdivide 1 1 elements 1 1 material grey\n\
            gn_camera main eye 999999 0.5 0.5 lookat 1000000 -0.3 0.5 up 0 0 1\n\
            gn_render main budget 100005\n";
        let scene = Scene::from_script(src, &Limits::default()).unwrap();
        let mut plan = Plan::automatic(&scene);
        plan.refine(&[(1, 500)], u64::MAX);
        assert_eq!(plan.surfaces[1].levels[500], 1);
        let mesh = Mesh::from_plan(&scene, &plan);
        assert_eq!(mesh.element_count() as u64, plan.element_count());
        for (i, &piece) in mesh.plan.as_ref().unwrap().piece_of_patch[1].iter().enumerate() {
            let sm = &mesh.surfaces[piece as usize];
            assert_eq!(sm.piece.surface, 1);
            assert!((sm.piece.first[0]..sm.piece.first[0] + sm.u).contains(&(i as u32)), "patch {i}");
        }
    }
}
