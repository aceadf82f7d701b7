//! The scene's triangle meshes as the solver and the renderer see them. Every input
//! triangle is a patch (it shoots, and the patch JSON reports it), split by the 4-way
//! midpoint rule into 4^level elements, which receive at their centroids. Level l is
//! the (s, t) grid of n = 2^l steps along two edges: row j holds n - j upright triangles
//! and n - j - 1 inverted ones between them, so no element position is stored but its
//! centre.

use glam::DVec3;

use crate::geom::{Aabb, Ray, TriangleBvh};
use crate::scene::{MeshMode, Scene};

/// Finest split of a triangle patch: 4^MAX_TRIANGLE_LEVEL elements.
pub const MAX_TRIANGLE_LEVEL: u8 = 3;

/// The triangle patches and elements of a scene, in scene mesh order.
#[derive(Clone, Debug, Default)]
pub struct Triangles {
    /// Per scene mesh: its material and its patches `first_patch[k]..first_patch[k + 1]`.
    pub material: Vec<u32>,
    pub first_patch: Vec<u32>,
    /// Per patch: corners (counter-clockwise from the front), unit normal, area, level,
    /// its scene mesh, and its three shading vertices (shared with the triangles it
    /// shares them with in the scene mesh; numbered over all meshes).
    pub corners: Vec<[DVec3; 3]>,
    pub normal: Vec<DVec3>,
    pub area: Vec<f64>,
    pub level: Vec<u8>,
    pub patch_mesh: Vec<u32>,
    pub shading: Vec<[u32; 3]>,
    pub shading_count: usize,
    /// Per patch, its elements `first_element[p]..first_element[p + 1]`.
    pub first_element: Vec<u32>,
    /// Per element: its centroid and patch.
    pub element_center: Vec<DVec3>,
    pub element_patch: Vec<u32>,
    /// Groups of patches that shoot together and receive through shared samples
    /// (`group`): group g's patches are `group_patches[group_start[g]..group_start[g + 1]]`.
    pub group_start: Vec<u32>,
    pub group_patches: Vec<u32>,
    /// Per patch: its group and its direction class (the signed axis nearest its normal,
    /// 0..6), by which a group's patches are sampled.
    pub patch_group: Vec<u32>,
    pub patch_class: Vec<u8>,
    /// Per group: its box and longest side.
    pub group_bounds: Vec<Aabb>,
    pub group_size: Vec<f64>,
    /// The tree over the groups (`group_nodes`).
    pub(super) nodes: Vec<super::triangle_groups::GroupNode>,
    /// The patches for ray tests (primitive k is patch k).
    bvh: Option<TriangleBvh>,
}

impl Triangles {
    /// Per triangle of `scene` (in scene mesh order), the level its mesh mode starts it
    /// at: 0 with `mesh fixed`; with `mesh adaptive` split until its longest edge is at
    /// most the plan's base element (to `MAX_TRIANGLE_LEVEL`, and no deeper than keeps the
    /// elements within the scene's `budget`).
    pub fn planned_levels(scene: &Scene) -> Vec<u8> {
        let element = match scene.solve.mesh {
            MeshMode::Fixed => None,
            MeshMode::Adaptive => Some(super::plan::scene_size(scene) / super::plan::ELEMENTS_ACROSS_SCENE),
        };
        levels_for(scene, element)
    }

    /// The triangles of `scene` split to `levels` (one a triangle, in scene mesh order),
    /// grouped as its mesh mode groups them.
    pub fn with_levels(scene: &Scene, levels: &[u8]) -> Triangles {
        let mut t = Triangles::split(scene, levels);
        let emits: Vec<bool> = (0..t.patch_count())
            .map(|p| scene.materials[t.material[t.patch_mesh[p] as usize] as usize].emission.max_element() > 0.0)
            .collect();
        let cell = match scene.solve.mesh {
            MeshMode::Fixed => None,
            MeshMode::Adaptive => Some(
                super::plan::scene_size(scene) / super::plan::ELEMENTS_ACROSS_SCENE * super::plan::ELEMENTS_PER_PATCH,
            ),
        };
        t.make_groups(cell, &|p| emits[p]);
        t
    }

    /// The triangles of `scene`, each split until its longest edge is at most about
    /// `element` (as `planned_levels`); `None` keeps every triangle one element. Not
    /// grouped.
    pub fn new(scene: &Scene, element: Option<f64>) -> Triangles {
        Triangles::split(scene, &levels_for(scene, element))
    }

    /// The triangles of `scene`, triangle k split to `levels[k]` (0 past the end).
    fn split(scene: &Scene, levels: &[u8]) -> Triangles {
        let mut t = Triangles::default();
        let mut k_all = 0;
        for m in &scene.meshes {
            t.material.push(m.material as u32);
            t.first_patch.push(t.corners.len() as u32);
            let mesh_index = t.material.len() as u32 - 1;
            let base = t.shading_count as u32;
            for (k, tri) in m.triangles.iter().enumerate() {
                let c = m.corners(k);
                let cross = (c[1] - c[0]).cross(c[2] - c[0]);
                let level = levels.get(k_all).copied().unwrap_or(0).min(MAX_TRIANGLE_LEVEL);
                k_all += 1;
                t.corners.push(c);
                t.normal.push(cross.normalize_or_zero());
                t.area.push(0.5 * cross.length());
                t.level.push(level);
                t.patch_mesh.push(mesh_index);
                t.shading.push(tri.map(|v| base + v));
                t.first_element.push(t.element_center.len() as u32);
                let p = t.corners.len() as u32 - 1;
                for e in 0..elements_of(level) {
                    let s = sub_triangle(&c, level, e);
                    t.element_center.push((s[0] + s[1] + s[2]) / 3.0);
                    t.element_patch.push(p);
                }
            }
            t.shading_count += m.vertices.len();
        }
        t.first_patch.push(t.corners.len() as u32);
        t.first_element.push(t.element_center.len() as u32);
        // A Scene's corners are finite, so the tree is built whenever there are triangles.
        t.bvh = if t.corners.is_empty() { None } else { TriangleBvh::from_corners(&t.corners) };
        t
    }

    pub fn patch_count(&self) -> usize {
        self.corners.len()
    }

    pub fn element_count(&self) -> usize {
        self.element_center.len()
    }

    pub fn is_empty(&self) -> bool {
        self.corners.is_empty()
    }

    /// Patch `p`'s elements.
    pub fn elements(&self, p: usize) -> std::ops::Range<usize> {
        self.first_element[p] as usize..self.first_element[p + 1] as usize
    }

    /// Element `e`'s corners (counter-clockwise from the front).
    pub fn element_corners(&self, e: usize) -> [DVec3; 3] {
        let p = self.element_patch[e] as usize;
        sub_triangle(&self.corners[p], self.level[p], e - self.first_element[p] as usize)
    }

    /// Element `e`'s area (a patch's elements are equal).
    pub fn element_area(&self, e: usize) -> f64 {
        let p = self.element_patch[e] as usize;
        self.area[p] / elements_of(self.level[p]) as f64
    }

    /// The longest edge of patch `p`.
    pub fn patch_size(&self, p: usize) -> f64 {
        longest_edge(&self.corners[p])
    }

    /// Per shading vertex, the area-weighted mean of the patches' values around it
    /// (`per_patch`), for Gouraud shading.
    pub fn vertex_means(&self, per_patch: &[DVec3]) -> Vec<DVec3> {
        let mut sum = vec![DVec3::ZERO; self.shading_count];
        let mut weight = vec![0.0; self.shading_count];
        for (p, vs) in self.shading.iter().enumerate() {
            for &v in vs {
                sum[v as usize] += self.area[p] * per_patch[p];
                weight[v as usize] += self.area[p];
            }
        }
        sum.iter().zip(&weight).map(|(s, &w)| if w > 0.0 { *s / w } else { DVec3::ZERO }).collect()
    }

    /// Per patch, the area-weighted mean of its elements' values (`per_element`).
    pub fn patch_means(&self, per_element: &[DVec3]) -> Vec<DVec3> {
        (0..self.patch_count())
            .map(|p| {
                let r = self.elements(p);
                let n = r.len() as f64;
                per_element[r].iter().copied().sum::<DVec3>() / n
            })
            .collect()
    }

    /// Which element of patch `p` holds the point of barycentric coordinates (u, v)
    /// along edges 0->1 and 0->2.
    pub fn element_at(&self, p: usize, u: f64, v: f64) -> usize {
        self.first_element[p] as usize + index_at(self.level[p], u, v)
    }

    /// Whether some triangle, but the patches `passes` names, blocks the segment from
    /// `ray.origin` to `ray.origin + ray.dir`, its two ends excluded. Edges count: a ray
    /// through the edge two triangles share is blocked.
    pub fn blocks_but(&self, ray: &Ray, passes: impl Fn(usize) -> bool) -> bool {
        const T_EPS: f64 = 1e-9;
        self.bvh.as_ref().is_some_and(|b| b.any_hit(ray, T_EPS, 1.0 - T_EPS, passes).is_some())
    }

    /// As `blocks_but`, for the segment's part up to `end` (in units of `ray.dir`).
    pub fn blocks_until(&self, ray: &Ray, end: f64, passes: impl Fn(usize) -> bool) -> bool {
        const T_EPS: f64 = 1e-9;
        self.bvh.as_ref().is_some_and(|b| b.any_hit(ray, T_EPS, end - T_EPS, passes).is_some())
    }

    /// Whether some triangle's box overlaps `query`.
    pub fn any_in_box(&self, query: &Aabb) -> bool {
        self.bvh.as_ref().is_some_and(|b| b.any_overlapping(query))
    }

    /// The nearest triangle `ray` hits at a distance in (t_min, t_max) (in units of
    /// `ray.dir`): its patch, distance, barycentric (u, v) and whether it hit the front.
    pub fn nearest(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<(usize, f64, f64, f64, bool)> {
        let (p, hit) = self.bvh.as_ref()?.nearest(ray, t_min, t_max)?;
        Some((p, hit.t, hit.u, hit.v, hit.front))
    }
}

/// Per triangle of `scene`, the level that splits it until its longest edge is at most
/// about `element` (to `MAX_TRIANGLE_LEVEL`), no deeper than keeps the elements within
/// the scene's `budget`; all 0 for `None`.
fn levels_for(scene: &Scene, element: Option<f64>) -> Vec<u8> {
    let wanted = |c: &[DVec3; 3]| match element {
        Some(e) if e > 0.0 && longest_edge(c) > e => {
            ((longest_edge(c) / e).log2().ceil() as u8).min(MAX_TRIANGLE_LEVEL)
        }
        _ => 0,
    };
    let levels: Vec<u8> =
        scene.meshes.iter().flat_map(|m| (0..m.triangles.len()).map(|k| wanted(&m.corners(k)))).collect();
    let mut count = [0u64; MAX_TRIANGLE_LEVEL as usize + 1];
    for &l in &levels {
        count[usize::from(l)] += 1;
    }
    let elements_within =
        |cap: u8| (0..=MAX_TRIANGLE_LEVEL).map(|l| count[usize::from(l)] * elements_of(l.min(cap)) as u64).sum::<u64>();
    let cap = (0..=MAX_TRIANGLE_LEVEL).rev().find(|&c| elements_within(c) <= scene.solve.budget).unwrap_or(0);
    levels.into_iter().map(|l| l.min(cap)).collect()
}

/// Which element of a triangle split to `level` holds the point of barycentric
/// coordinates (u, v), as an index among its elements.
pub fn index_at(level: u8, u: f64, v: f64) -> usize {
    let n = 1u32 << level;
    let (x, y) = (u.clamp(0.0, 1.0) * f64::from(n), v.clamp(0.0, 1.0) * f64::from(n));
    let j = (y.floor() as u32).min(n - 1);
    let i = (x.floor() as u32).min(n - 1 - j);
    let (fx, fy) = (x - f64::from(i), y - f64::from(j));
    // In cell (i, j) the upright triangle is fx + fy <= 1, the inverted one beyond.
    let inverted = fx + fy > 1.0 && i + j < n - 1;
    row_start(n, j) + 2 * i as usize + usize::from(inverted)
}

/// Barycentric coordinates (along edges 0->1 and 0->2) of a point of triangle `c`'s plane.
pub fn barycentric(c: &[DVec3; 3], x: DVec3) -> (f64, f64) {
    let (e1, e2, d) = (c[1] - c[0], c[2] - c[0], x - c[0]);
    let (a, b, cc) = (e1.dot(e1), e1.dot(e2), e2.dot(e2));
    let (p, q) = (d.dot(e1), d.dot(e2));
    let det = a * cc - b * b;
    ((cc * p - b * q) / det, (a * q - b * p) / det)
}

/// Which element of triangle `c` split to `coarse` holds the centroid of element `k` of
/// its split to `fine` (its parent, where `fine` is the deeper).
pub fn holding(c: &[DVec3; 3], coarse: u8, fine: u8, k: usize) -> usize {
    let s = sub_triangle(c, fine, k);
    let (u, v) = barycentric(c, (s[0] + s[1] + s[2]) / 3.0);
    index_at(coarse, u, v)
}

/// The signed axis nearest `n`: 0 +x, 1 -x, 2 +y, 3 -y, 4 +z, 5 -z.
pub fn direction_class(n: DVec3) -> u8 {
    let a = n.abs();
    let (axis, value) = if a.x >= a.y && a.x >= a.z {
        (0, n.x)
    } else if a.y >= a.z {
        (1, n.y)
    } else {
        (2, n.z)
    };
    2 * axis + u8::from(value < 0.0)
}

/// The longest edge of triangle `c`.
pub fn longest_edge(c: &[DVec3; 3]) -> f64 {
    [(c[1] - c[0]), (c[2] - c[1]), (c[0] - c[2])].iter().map(|e| e.length()).fold(0.0, f64::max)
}

/// Elements of a patch at `level`.
pub fn elements_of(level: u8) -> usize {
    1 << (2 * u32::from(level))
}

/// Where row j's elements start among a patch's, at n steps a side: rows before it hold
/// 2 (n - j') - 1 each.
fn row_start(n: u32, j: u32) -> usize {
    (0..j).map(|r| 2 * (n - r) as usize - 1).sum()
}

/// Element `k` of a triangle `c` split to `level`: row by row along the edge 0->2, in a
/// row upright and inverted triangles alternating along the edge 0->1.
pub fn sub_triangle(c: &[DVec3; 3], level: u8, k: usize) -> [DVec3; 3] {
    let n = 1u32 << level;
    let (mut j, mut k) = (0u32, k);
    while k >= 2 * (n - j) as usize - 1 {
        k -= 2 * (n - j) as usize - 1;
        j += 1;
    }
    let (i, inverted) = ((k / 2) as u32, k % 2 == 1);
    let at = |a: u32, b: u32| {
        c[0] + (c[1] - c[0]) * (f64::from(a) / f64::from(n)) + (c[2] - c[0]) * (f64::from(b) / f64::from(n))
    };
    if inverted {
        [at(i + 1, j), at(i + 1, j + 1), at(i, j + 1)]
    } else {
        [at(i, j), at(i + 1, j), at(i, j + 1)]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(t: &[DVec3; 3]) -> f64 {
        0.5 * (t[1] - t[0]).cross(t[2] - t[0]).length()
    }

    #[test]
    fn a_midpoint_split_tiles_its_triangle_with_equal_counter_clockwise_triangles() {
        let c = [DVec3::new(0.0, 0.0, 0.0), DVec3::new(2.0, 0.0, 0.0), DVec3::new(0.5, 1.5, 0.0)];
        let normal = (c[1] - c[0]).cross(c[2] - c[0]).normalize();
        for level in 0..=MAX_TRIANGLE_LEVEL {
            let n = elements_of(level);
            let mut centroid = DVec3::ZERO;
            for k in 0..n {
                let s = sub_triangle(&c, level, k);
                assert!((area(&s) - area(&c) / n as f64).abs() < 1e-12, "level {level} element {k}");
                assert!((s[1] - s[0]).cross(s[2] - s[0]).dot(normal) > 0.0, "level {level} element {k} flipped");
                centroid += (s[0] + s[1] + s[2]) / 3.0;
            }
            // Equal areas tiling the triangle: their centroids average to its centroid.
            assert!((centroid / n as f64 - (c[0] + c[1] + c[2]) / 3.0).length() < 1e-12);
        }
    }

    #[test]
    fn the_element_at_a_point_is_the_one_whose_triangle_holds_it() {
        let c = [DVec3::ZERO, DVec3::X, DVec3::Y];
        let t = Triangles {
            corners: vec![c],
            level: vec![2],
            first_element: vec![0, 16],
            area: vec![0.5],
            ..Triangles::default()
        };
        let mut seed = 7u64;
        for _ in 0..2000 {
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let u = (seed >> 11) as f64 / (1u64 << 53) as f64;
            seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            let v = (seed >> 11) as f64 / (1u64 << 53) as f64 * (1.0 - u);
            let e = t.element_at(0, u, v);
            let s = sub_triangle(&c, 2, e);
            // Barycentric test of (u, v, 0) in s.
            let p = DVec3::new(u, v, 0.0);
            let inside = (0..3).all(|k| (s[(k + 1) % 3] - s[k]).cross(p - s[k]).z >= -1e-12);
            assert!(inside, "({u}, {v}) not in element {e}: {s:?}");
        }
    }
}
