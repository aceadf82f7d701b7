//! Visibility between receivers and a shooter, by shadow rays, and how the solver
//! answers them without tracing most of them. Kept apart from the form factors
//! (`formfactor`, `kernel`), as the seed did, so either can be replaced on its own.
//!
//! The rays (`shadows K`): a receiver at a patch centre casts K rays from its centre
//! (K = 1) or its corners (K = 2..4) to the shooter's centre, as the seed did; a receiver
//! at an element vertex casts K rays from the vertex to K points on the shooter
//! ([`weighted_samples`]), as in Wallace, Elmquist and Haines (1989). The visibility is
//! the (weighted) fraction of rays no other surface blocks. A ray is blocked by a
//! surface it crosses strictly between its ends (ray parameter in `(T_EPS, 1 - T_EPS)`)
//! and strictly inside its edges (coordinates in `(EDGE_EPS, 1 - EDGE_EPS)`), so rays
//! that start on a seam or graze a shared edge are not blocked ([`blocks`]).
//!
//! Culling (Haines and Wallace 1991, "Shaft culling for efficient ray-traced
//! radiosity", in the form a shot allows):
//!
//! 1. Per shot and receiving surface ([`Occluders`]): the surfaces that could lie between
//!    the shooter and the receiving surface, found through a BVH over the surfaces' boxes
//!    (inside the box around both) and kept if in front of both planes.
//! 2. All rays of a receiving surface to one target point start on one plane, so the
//!    rays a candidate blocks are exactly those starting inside its *shadow*: the
//!    candidate, shrunk by `EDGE_EPS` and cut to the slab `T_EPS < t < 1 - T_EPS` of ray
//!    parameters, projected from the target onto the plane ([`Shadow`]), a convex
//!    polygon in the surface's (s, t) coordinates. Per tile of receivers, shadows whose
//!    box misses the tile are dropped; no shadow left: the tile sees the shooter whole;
//!    a tile inside a shadow for every target is in umbra (no rays, no form factors).
//! 3. Each remaining receiver's rays are point-in-polygon tests against the tile's
//!    shadows: the same answer as tracing the ray, for a few multiply-adds.
//!
//! A target (nearly) in the receiving plane has no such projection; the surface's rays
//! to it are traced instead ([`unblocked_fraction`]), against the candidates.

use glam::DVec3;

use crate::geom::{Bvh, Parallelogram, Ray};
use crate::mesh::Mesh;

use super::kernel::Frame;

/// Ray parameters within this of either end do not count: the ray starts on the
/// receiver and ends on the shooter, and must not be blocked by where it touches them.
pub const T_EPS: f64 = 1e-9;
/// Hits within this of an occluder's edge (in its s, t coordinates) do not count, so a
/// ray grazing an edge that two surfaces share is not blocked by it.
pub const EDGE_EPS: f64 = 1e-9;
/// Most vertices of a shadow: a quadrilateral cut by two planes.
const SHADOW_VERTICES: usize = 6;

/// The scene's surfaces as occluders: a BVH over them, for per-shot candidate lists.
pub struct Occluders {
    bvh: Bvh,
}

impl Occluders {
    pub fn new(mesh: &Mesh) -> Occluders {
        Occluders { bvh: Bvh::new(mesh.surfaces.iter().map(|s| s.shape).collect()) }
    }

    /// The BVH over every surface (primitive k is surface k).
    pub fn bvh(&self) -> &Bvh {
        &self.bvh
    }

    /// Receiving surface `r`'s candidate occluders for a shot from a patch of surface
    /// `shooter_surface` with corners `shooter`, into `list` (cleared first; no
    /// allocation once it has grown), in surface order.
    pub fn fill(&self, mesh: &Mesh, r: usize, shooter_surface: usize, shooter: &[DVec3; 4], list: &mut Vec<u32>) {
        list.clear();
        let receiver = &mesh.surfaces[r].shape;
        let shooter_plane = &mesh.surfaces[shooter_surface].shape;
        let shaft_box = crate::geom::Aabb::from_points(shooter).union(receiver.aabb());
        self.bvh.overlapping(&shaft_box, |o| {
            if o == r || o == shooter_surface {
                return;
            }
            let corners = mesh.surfaces[o].shape.corners();
            if in_front(shooter_plane, &corners) && in_front(receiver, &corners) {
                list.push(o as u32);
            }
        });
        // Leaf order depends on the tree, not the scene order: sort for a stable list.
        list.sort_unstable();
    }
}

/// Whether any of `points` lies strictly in front of the plane of `plane`.
pub fn in_front(plane: &Parallelogram, points: &[DVec3; 4]) -> bool {
    let scale = plane.edge_s.length() + plane.edge_t.length();
    points.iter().any(|p| plane.normal.dot(*p - plane.origin) > 1e-9 * scale)
}

/// A ray target for receivers on `plane`: `target` if it is in front of the plane, else
/// the centroid of the part of the shooting patch (corners `c`) in front of it. Light
/// reaches the plane only from that part (the form factor is clipped to it), so a ray
/// aimed behind the plane would test visibility of light that does not come.
pub fn target_in_front(plane: &Parallelogram, c: &[DVec3; 4], target: DVec3) -> DVec3 {
    let scale = plane.edge_s.length() + plane.edge_t.length();
    if plane.normal.dot(target - plane.origin) > 1e-6 * scale {
        return target;
    }
    match part_in_front(plane, c) {
        (centroid, area) if area > 0.0 && area.is_finite() => centroid,
        _ => target,
    }
}

/// Ray targets and weights on a shooting patch of uniform light (corners `c`) for
/// receivers on `plane`, which it lies partly behind: for each of the `k` [`strata`],
/// the centroid of its part in front of the plane, weighted by that part's share of the
/// area in front. (The n-rooks points, each moved in front alone, put the targets of
/// strata mostly behind the plane on one point, at equal weights: a face lit by the
/// sliver of a lamp in front of its plane saw it through the wrong rays, 5.6% too
/// bright in direct light.) `None` if no part is in front.
pub fn strata_in_front(plane: &Parallelogram, c: &[DVec3; 4], k: u8) -> Option<([DVec3; 4], [f64; 4])> {
    let k = usize::from(k.clamp(1, 4));
    let (o, es, et) = (c[0], c[1] - c[0], c[3] - c[0]);
    let (ks, kt) = strata(k, es.length() >= et.length());
    let (mut targets, mut weights) = ([DVec3::ZERO; 4], [0.0; 4]);
    for b in 0..kt {
        for a in 0..ks {
            let (s0, s1) = (a as f64 / ks as f64, (a + 1) as f64 / ks as f64);
            let (t0, t1) = (b as f64 / kt as f64, (b + 1) as f64 / kt as f64);
            let p = |s: f64, t: f64| o + s * es + t * et;
            let (centroid, area) = part_in_front(plane, &[p(s0, t0), p(s1, t0), p(s1, t1), p(s0, t1)]);
            if area > 0.0 && area.is_finite() {
                targets[b * ks + a] = centroid;
                weights[b * ks + a] = area;
            }
        }
    }
    let total: f64 = weights.iter().sum();
    if !(total > 0.0 && total.is_finite()) {
        return None;
    }
    // A stratum wholly behind counts for nothing; its ray aims at a lit stratum's point.
    let lit = weights.iter().position(|&w| w > 0.0).map_or(DVec3::ZERO, |q| targets[q]);
    for (w, t) in weights.iter_mut().zip(&mut targets) {
        if *w == 0.0 {
            *t = lit;
        }
        *w /= total;
    }
    Some((targets, weights))
}

/// The centroid and area of the part of quadrilateral `c` in front of `plane`
/// (Sutherland-Hodgman, one plane; a fan of triangles). Area 0 if none is.
fn part_in_front(plane: &Parallelogram, c: &[DVec3; 4]) -> (DVec3, f64) {
    let height = |p: DVec3| plane.normal.dot(p - plane.origin);
    let mut part = [DVec3::ZERO; 8];
    let mut n = 0;
    for k in 0..4 {
        let (a, b) = (c[k], c[(k + 1) % 4]);
        let (ha, hb) = (height(a), height(b));
        if ha > 0.0 {
            part[n] = a;
            n += 1;
        }
        if (ha > 0.0) != (hb > 0.0) {
            part[n] = a + (b - a) * (ha / (ha - hb));
            n += 1;
        }
    }
    let (mut area, mut sum) = (0.0, DVec3::ZERO);
    for k in 1..n.saturating_sub(1) {
        let (p, q, r) = (part[0], part[k], part[k + 1]);
        let a = (q - p).cross(r - p).length();
        area += a;
        sum += a * (p + q + r) / 3.0;
    }
    if area > 0.0 {
        (sum / area, area)
    } else {
        (DVec3::ZERO, 0.0)
    }
}

/// Where the ray to each of `k` targets leaves an element, relative to its centre, in
/// element sizes along (s, t): the n-rooks pattern of [`shooter_samples`] over the
/// element. So the rays sample the element's area as well as the shooter's, and an
/// element half covered by an occluder is about half lit.
pub fn origin_offsets(k: usize) -> [(f64, f64); 4] {
    let k = k.clamp(1, 4);
    let mut out = [(0.0, 0.0); 4];
    for (i, &j) in ROOKS[k - 1].iter().enumerate() {
        out[i] = ((i as f64 + 0.5) / k as f64 - 0.5, (j as f64 + 0.5) / k as f64 - 0.5);
    }
    out
}

/// Rows of the k x k n-rooks patterns, k = 1 to 4.
const ROOKS: [&[usize]; 4] = [&[0], &[0, 1], &[0, 2, 1], &[1, 3, 0, 2]];

/// The `k` points on a shooting patch (corners `c` in boundary order) in an n-rooks
/// pattern over the patch's (s, t) square, one point in each row and each column of a
/// k x k grid (k = 1: the centre; k = 4: the rotated grid (1/8, 3/8), (3/8, 7/8),
/// (5/8, 1/8), (7/8, 5/8)).
pub fn shooter_samples(k: u8, c: &[DVec3; 4]) -> ([DVec3; 4], usize) {
    let k = usize::from(k.clamp(1, 4));
    let (o, es, et) = (c[0], c[1] - c[0], c[3] - c[0]);
    let mut out = [DVec3::ZERO; 4];
    for (i, &j) in ROOKS[k - 1].iter().enumerate() {
        let s = (i as f64 + 0.5) / k as f64;
        let t = (j as f64 + 0.5) / k as f64;
        out[i] = o + s * es + t * et;
    }
    (out, k)
}

/// Weights 1/count for the first `count` targets, 0 for the others.
pub fn equal_weights(count: usize) -> [f64; 4] {
    let mut w = [0.0; 4];
    for x in w.iter_mut().take(count) {
        *x = 1.0 / count as f64;
    }
    w
}

/// The strata of a shooting patch for `k` ray targets: (columns, rows) of its (s, t)
/// square (k = 4: 2 x 2; 2 and 3: slices across its longer side, `s_longer` if that is
/// P0->P1; 1: the whole patch). Stratum (a, b) is number `b * columns + a`.
pub fn strata(k: usize, s_longer: bool) -> (usize, usize) {
    match k {
        4 => (2, 2),
        0 | 1 => (1, 1),
        k if s_longer => (k, 1),
        k => (1, k),
    }
}

/// The `k` points that rays from element vertices aim at on a shooting patch (`corners`
/// in boundary order, with `m` x `n` elements), with their weights (summing to 1): the
/// patch is cut into k [`strata`], and each stratum's point is the centroid of the
/// elements' unshot light (`power(i, j)` for element (i, j), >= 0) in it, and its weight
/// the stratum's share of that light. So a ray aims where the patch's light is: a part
/// of a patch covered by another surface (dark) draws no weight. A dark patch falls back
/// to the n-rooks points with equal weights.
pub fn weighted_samples(
    k: u8,
    corners: &[DVec3; 4],
    m: u32,
    n: u32,
    power: &dyn Fn(u32, u32) -> f64,
) -> ([DVec3; 4], [f64; 4], usize) {
    let k = usize::from(k.clamp(1, 4));
    let (origin, es, et) = (corners[0], corners[1] - corners[0], corners[3] - corners[0]);
    let (ks, kt) = strata(k, es.length() >= et.length());
    let mut weight = [0.0f64; 4];
    let mut moment = [(0.0f64, 0.0f64); 4];
    for j in 0..n {
        for i in 0..m {
            let v = power(i, j).max(0.0);
            let u = (f64::from(i) + 0.5) / f64::from(m);
            let w = (f64::from(j) + 0.5) / f64::from(n);
            let a = ((u * ks as f64) as usize).min(ks - 1);
            let b = ((w * kt as f64) as usize).min(kt - 1);
            let q = b * ks + a;
            weight[q] += v;
            moment[q].0 += v * u;
            moment[q].1 += v * w;
        }
    }
    let total: f64 = weight[..k].iter().sum();
    if total.is_nan() || total <= 0.0 {
        let (p, count) = shooter_samples(k as u8, corners);
        return (p, equal_weights(count), count);
    }
    let mut points = [DVec3::ZERO; 4];
    let mut weights = [0.0; 4];
    for q in 0..k {
        let (a, b) = (q % ks, q / ks);
        let (u, w) = if weight[q] > 0.0 {
            (moment[q].0 / weight[q], moment[q].1 / weight[q])
        } else {
            ((a as f64 + 0.5) / ks as f64, (b as f64 + 0.5) / kt as f64)
        };
        points[q] = origin + u * es + w * et;
        weights[q] = weight[q] / total;
    }
    (points, weights, k)
}

/// The rays from a receiving plane to one target point that an occluder blocks: those
/// starting strictly inside this convex polygon, in the receiving surface's (s, t)
/// coordinates.
#[derive(Clone, Copy, Debug)]
pub struct Shadow {
    /// Which of the shot's ray targets it is for.
    pub target: u8,
    count: u8,
    /// Edge k: inside where `a[k] s + b[k] t + c[k] > 0`.
    a: [f64; SHADOW_VERTICES],
    b: [f64; SHADOW_VERTICES],
    c: [f64; SHADOW_VERTICES],
    /// Bounding box in (s, t).
    pub s_lo: f64,
    pub s_hi: f64,
    pub t_lo: f64,
    pub t_hi: f64,
}

/// Local (x, y) in a receiving plane's frame to the surface's (s, t): the inverse of
/// x = s sx + t tx, y = t ty.
#[derive(Clone, Copy, Debug)]
pub struct PlaneCoords {
    pub sx: f64,
    pub tx: f64,
    pub ty: f64,
}

impl PlaneCoords {
    fn st(&self, x: f64, y: f64) -> (f64, f64) {
        let t = y / self.ty;
        ((x - t * self.tx) / self.sx, t)
    }
}

/// What [`Shadow::cast`] found.
pub enum Cast {
    Shadow(Shadow),
    /// The occluder blocks no ray to this target.
    None,
    /// The target is (nearly) in the receiving plane: rays must be traced.
    Trace,
}

impl Shadow {
    /// The shadow of `occluder` on the plane of `frame` (coordinates `coords`) seen from
    /// `target` (world), for target number `index`; `scale` is the scene's size.
    pub fn cast(
        occluder: &Parallelogram,
        frame: &Frame,
        coords: &PlaneCoords,
        target: DVec3,
        index: u8,
        scale: f64,
    ) -> Cast {
        Shadow::cast_local(&occluder_local(occluder, frame), coords, frame.local(target), index, scale)
    }

    /// [`Shadow::cast`] for an occluder already in the plane's frame (`occluder_local`:
    /// once for all of a shot's targets) and a target `q` in it.
    pub fn cast_local(quad: &[DVec3; 4], coords: &PlaneCoords, q: DVec3, index: u8, scale: f64) -> Cast {
        // Written so that NaN also traces.
        if q.z.is_nan() || q.z.abs() <= 1e-9 * scale {
            return Cast::Trace;
        }
        // Each vertex with its ray parameter t = height / target height, cut to the slab
        // of ray parameters (T_EPS, 1 - T_EPS); most occluders lie wholly inside it.
        let mut poly = [(DVec3::ZERO, 0.0); SHADOW_VERTICES + 2];
        let mut inside = 0;
        let inv_qz = 1.0 / q.z;
        for (p, &v) in poly.iter_mut().zip(quad) {
            let t = v.z * inv_qz;
            *p = (v, t);
            inside += usize::from(t > T_EPS && t < 1.0 - T_EPS);
        }
        let m = if inside == 4 {
            4
        } else {
            let mut tmp = [(DVec3::ZERO, 0.0); SHADOW_VERTICES + 2];
            let n = clip(&poly[..4], &mut tmp, |t| t - T_EPS);
            clip(&tmp[..n], &mut poly, |t| (1.0 - T_EPS) - t)
        };
        if m < 3 {
            return Cast::None;
        }
        // Project from the target: the ray from plane point X to q passes v at t, so
        // X = (v - t q) / (1 - t).
        let mut st = [(0.0, 0.0); SHADOW_VERTICES + 2];
        for k in 0..m {
            let (v, t) = poly[k];
            let w = 1.0 / (1.0 - t);
            st[k] = coords.st((v.x - t * q.x) * w, (v.y - t * q.y) * w);
        }
        let m = m.min(SHADOW_VERTICES);
        let area: f64 = (0..m)
            .map(|k| {
                let (p, r) = (st[k], st[if k + 1 == m { 0 } else { k + 1 }]);
                p.0 * r.1 - r.0 * p.1
            })
            .sum();
        if area.is_nan() || area == 0.0 {
            return Cast::None;
        }
        let orient = area.signum();
        let mut shadow = Shadow {
            target: index,
            count: m as u8,
            a: [0.0; SHADOW_VERTICES],
            b: [0.0; SHADOW_VERTICES],
            c: [1.0; SHADOW_VERTICES],
            s_lo: f64::INFINITY,
            s_hi: f64::NEG_INFINITY,
            t_lo: f64::INFINITY,
            t_hi: f64::NEG_INFINITY,
        };
        for k in 0..m {
            let (p, r) = (st[k], st[if k + 1 == m { 0 } else { k + 1 }]);
            let (dx, dy) = (r.0 - p.0, r.1 - p.1);
            shadow.a[k] = -dy * orient;
            shadow.b[k] = dx * orient;
            shadow.c[k] = (dy * p.0 - dx * p.1) * orient;
            shadow.s_lo = shadow.s_lo.min(p.0);
            shadow.s_hi = shadow.s_hi.max(p.0);
            shadow.t_lo = shadow.t_lo.min(p.1);
            shadow.t_hi = shadow.t_hi.max(p.1);
        }
        Cast::Shadow(shadow)
    }

    /// Whether the ray from (s, t) is blocked: (s, t) strictly inside.
    #[inline(always)]
    pub fn contains(&self, s: f64, t: f64) -> bool {
        (0..self.count as usize).all(|k| self.a[k] * s + self.b[k] * t + self.c[k] > 0.0)
    }

    /// Clears `clear[l]` (sets it to 0) for the lanes whose ray from (s[l], t) is
    /// blocked. Vectorises over the lanes. `clear` must be finite and at least 0 (the
    /// solver's are 0 or 1): a lane is cleared by multiplying it by 0.
    #[inline(always)]
    pub fn block_row(&self, s: &[f64; 8], t: f64, clear: &mut [f64; 8]) {
        // Per lane 1 once outside some edge (NaN counts as outside, as in `contains`), else
        // 0, as f64 lanes (selects and a multiply, which vectorise; bools did not).
        let mut outside = [0.0f64; 8];
        for k in 0..self.count as usize {
            let (a, c) = (self.a[k], self.b[k] * t + self.c[k]);
            for l in 0..8 {
                outside[l] = if a * s[l] + c > 0.0 { outside[l] } else { 1.0 };
            }
        }
        for l in 0..8 {
            clear[l] *= outside[l];
        }
    }

    /// Whether it contains the whole box `[s0, s1] x [t0, t1]` (convex: its corners).
    #[inline(always)]
    pub fn covers(&self, s0: f64, s1: f64, t0: f64, t1: f64) -> bool {
        self.s_lo < s0
            && s1 < self.s_hi
            && self.t_lo < t0
            && t1 < self.t_hi
            && self.contains(s0, t0)
            && self.contains(s1, t0)
            && self.contains(s1, t1)
            && self.contains(s0, t1)
    }

    /// Whether its box meets the box `[s0, s1] x [t0, t1]`.
    #[inline(always)]
    pub fn meets(&self, s0: f64, s1: f64, t0: f64, t1: f64) -> bool {
        self.s_lo <= s1 && s0 <= self.s_hi && self.t_lo <= t1 && t0 <= self.t_hi
    }
}

/// `occluder` without its `EDGE_EPS` rim, in the coordinates of `frame` (what
/// [`Shadow::cast_local`] takes).
pub fn occluder_local(occluder: &Parallelogram, frame: &Frame) -> [DVec3; 4] {
    let (lo, hi) = (EDGE_EPS, 1.0 - EDGE_EPS);
    [(lo, lo), (hi, lo), (hi, hi), (lo, hi)].map(|(s, u)| frame.local(occluder.point(s, u)))
}

/// Sutherland-Hodgman: the points of the convex polygon `p` (point, ray parameter) where
/// `keep(t) > 0`, into `out`; returns their number.
fn clip(p: &[(DVec3, f64)], out: &mut [(DVec3, f64); SHADOW_VERTICES + 2], keep: impl Fn(f64) -> f64) -> usize {
    let mut n = 0;
    for k in 0..p.len() {
        let (a, b) = (p[k], p[(k + 1) % p.len()]);
        let (ka, kb) = (keep(a.1), keep(b.1));
        if ka > 0.0 && n < out.len() {
            out[n] = a;
            n += 1;
        }
        if ((ka > 0.0) != (kb > 0.0)) && n < out.len() {
            let f = ka / (ka - kb);
            out[n] = (a.0 + (b.0 - a.0) * f, a.1 + (b.1 - a.1) * f);
            n += 1;
        }
    }
    n
}

/// The weighted fraction of rays from `origin` to `targets` that no candidate blocks:
/// the sum of the `weights` of the unblocked rays. Traces the rays.
pub fn unblocked_weight(
    mesh: &Mesh,
    candidates: &[u32],
    origin: DVec3,
    targets: &[DVec3],
    weights: &[f64],
    cache: &mut Option<u32>,
) -> f64 {
    let mut clear = 0.0;
    for (&target, &w) in targets.iter().zip(weights) {
        if w > 0.0 && !blocked(mesh, candidates, &Ray::new(origin, target - origin), cache) {
            clear += w;
        }
    }
    clear
}

/// The fraction of rays from `origins` to `target` that no candidate blocks (the seed's
/// form: every ray to the shooter's centre). Traces the rays.
pub fn unblocked_fraction(
    mesh: &Mesh,
    candidates: &[u32],
    origins: &[DVec3],
    target: DVec3,
    cache: &mut Option<u32>,
) -> f64 {
    if candidates.is_empty() || origins.is_empty() {
        return 1.0;
    }
    let clear = origins.iter().filter(|&&o| !blocked(mesh, candidates, &Ray::new(o, target - o), cache)).count();
    clear as f64 / origins.len() as f64
}

fn blocked(mesh: &Mesh, candidates: &[u32], ray: &Ray, cache: &mut Option<u32>) -> bool {
    if let Some(c) = *cache {
        if candidates.contains(&c) && blocks(&mesh.surfaces[c as usize].shape, ray) {
            return true;
        }
    }
    for &o in candidates {
        if Some(o) != *cache && blocks(&mesh.surfaces[o as usize].shape, ray) {
            *cache = Some(o);
            return true;
        }
    }
    false
}

/// Whether `shape` blocks the segment `ray.origin .. ray.origin + ray.dir`, not counting
/// its two ends or hits on the shape's edges.
pub fn blocks(shape: &Parallelogram, ray: &Ray) -> bool {
    match shape.intersect(ray, T_EPS, 1.0 - T_EPS) {
        Some(hit) => hit.s > EDGE_EPS && hit.s < 1.0 - EDGE_EPS && hit.u > EDGE_EPS && hit.u < 1.0 - EDGE_EPS,
        None => false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn square(z: f64, lo: f64, hi: f64) -> [DVec3; 4] {
        [DVec3::new(lo, lo, z), DVec3::new(hi, lo, z), DVec3::new(hi, hi, z), DVec3::new(lo, hi, z)]
    }

    #[test]
    fn shooter_samples_are_n_rooks() {
        let c = square(0.0, 0.0, 1.0);
        for k in 1..=4u8 {
            let (pts, n) = shooter_samples(k, &c);
            assert_eq!(n, usize::from(k));
            let mut xs: Vec<f64> = pts[..n].iter().map(|p| p.x).collect();
            let mut ys: Vec<f64> = pts[..n].iter().map(|p| p.y).collect();
            xs.sort_by(f64::total_cmp);
            ys.sort_by(f64::total_cmp);
            for i in 0..n {
                let want = (i as f64 + 0.5) / n as f64;
                assert!((xs[i] - want).abs() < 1e-15 && (ys[i] - want).abs() < 1e-15, "k {k}");
            }
        }
    }

    use crate::solve::test_rng::rng;

    #[test]
    fn shadows_answer_as_the_traced_rays_do() {
        // A receiving plane z = 0 (the unit square's plane, (s, t) = (x, y)), random
        // occluders and targets above it: every ray from a random plane point is blocked
        // exactly when it starts inside the occluder's shadow.
        let plane = Parallelogram::new(DVec3::ZERO, DVec3::X, DVec3::Y).unwrap();
        let frame = Frame { origin: DVec3::ZERO, axis_x: DVec3::X, axis_y: DVec3::Y, normal: DVec3::Z };
        let coords = PlaneCoords { sx: 1.0, tx: 0.0, ty: 1.0 };
        let mut next = rng(0xC0FF_EE00_1234_5678);
        let (mut blocked_rays, mut rays) = (0, 0);
        for _ in 0..300 {
            let v = |n: &mut dyn FnMut() -> f64, lo: f64, hi: f64| DVec3::new(n(), n(), n()) * (hi - lo) + lo;
            let o = v(&mut next, -1.0, 2.0);
            let (e1, e2) = (v(&mut next, -1.0, 1.0), v(&mut next, -1.0, 1.0));
            let Some(occluder) = Parallelogram::new(o, o + e1, o + e2) else { continue };
            let mut target = v(&mut next, -1.0, 2.0);
            target.z = next() * 3.0 + 0.1;
            let cast = Shadow::cast(&occluder, &frame, &coords, target, 0, 4.0);
            // In rows of 8 origins sharing t, as the solver's rows test them (`block_row`,
            // which must clear exactly the blocked lanes and leave the rest as they were).
            for _ in 0..25 {
                let t = next() * 4.0 - 1.5;
                let ss: [f64; 8] = std::array::from_fn(|_| next() * 4.0 - 1.5);
                let before: [f64; 8] = std::array::from_fn(|l| if l == 3 { 0.0 } else { 1.0 });
                let mut row = before;
                if let Cast::Shadow(sh) = &cast {
                    sh.block_row(&ss, t, &mut row);
                }
                for (l, &s) in ss.iter().enumerate() {
                    let origin = plane.point(s, t);
                    let traced = blocks(&occluder, &Ray::new(origin, target - origin));
                    let shadowed = match &cast {
                        Cast::Shadow(sh) => sh.contains(s, t),
                        Cast::None => false,
                        Cast::Trace => panic!("target above the plane"),
                    };
                    assert_eq!(traced, shadowed, "occluder {occluder:?} target {target} at ({s}, {t})");
                    let expected = if traced { 0.0 } else { before[l] };
                    assert_eq!(row[l], expected, "block_row: occluder {occluder:?} target {target} at ({s}, {t})");
                    rays += 1;
                    blocked_rays += usize::from(traced);
                }
            }
        }
        assert!(blocked_rays > rays / 50, "too few blocked rays to be a test: {blocked_rays} of {rays}");
    }

    /// A unit square standing across the plane z = 0, from z = -0.75 to 0.25.
    fn square_across_the_plane() -> [DVec3; 4] {
        [
            DVec3::new(2.0, 0.0, -0.75),
            DVec3::new(2.0, 1.0, -0.75),
            DVec3::new(2.0, 1.0, 0.25),
            DVec3::new(2.0, 0.0, 0.25),
        ]
    }

    #[test]
    fn a_target_behind_the_plane_moves_to_the_centroid_of_the_shooter_part_in_front() {
        let plane = Parallelogram::new(DVec3::ZERO, DVec3::X, DVec3::Y).unwrap();
        // A unit square standing across z = 0 from z = -0.75 to 0.25: the part in front
        // is 1 x 0.25, centred at z = 0.125.
        let c = square_across_the_plane();
        let moved = target_in_front(&plane, &c, DVec3::new(2.0, 0.5, -0.25));
        assert!((moved - DVec3::new(2.0, 0.5, 0.125)).length() < 1e-12, "{moved}");
        // A target in front stays; a shooter wholly behind leaves it as it was.
        let front = DVec3::new(2.0, 0.3, 0.1);
        assert_eq!(target_in_front(&plane, &c, front), front);
        let back = c.map(|p| p - DVec3::Z);
        assert_eq!(target_in_front(&plane, &back, DVec3::new(2.0, 0.5, -1.0)), DVec3::new(2.0, 0.5, -1.0));
    }

    #[test]
    fn a_lamp_partly_behind_the_plane_is_aimed_at_per_stratum_at_its_part_in_front() {
        let plane = Parallelogram::new(DVec3::ZERO, DVec3::X, DVec3::Y).unwrap();
        // The square of the test above: strata 2 x 2 over (s along y, t along z). Its part
        // in front (z 0 to 0.25) lies in the strata of t > 0.5 only, a 0.5 x 0.25 strip in
        // each, centred at z = 0.125 and y = 0.25 or 0.75; the strata behind count for
        // nothing. (Moving each n-rooks point in front alone put three of the four rays on
        // the strip's centre, at equal weights.)
        let c = square_across_the_plane();
        let (targets, weights) = strata_in_front(&plane, &c, 4).expect("a part in front");
        assert_eq!(weights, [0.0, 0.0, 0.5, 0.5]);
        assert!((targets[2] - DVec3::new(2.0, 0.25, 0.125)).length() < 1e-12, "{}", targets[2]);
        assert!((targets[3] - DVec3::new(2.0, 0.75, 0.125)).length() < 1e-12, "{}", targets[3]);
        // A ray of no weight still aims at a point of the lamp in front.
        assert!(targets[..2].iter().all(|&t| t == targets[2]));
        assert!(strata_in_front(&plane, &c.map(|p| p - DVec3::Z), 4).is_none());
    }
}
