//! Shadows: all rays of a receiving surface to one target start on one plane, so the rays
//! a candidate occluder blocks are exactly those starting inside its shadow, a convex
//! polygon in the surface's (s, t) coordinates, and a ray becomes a point-in-polygon
//! test.

use glam::DVec3;

use super::{EDGE_EPS, T_EPS};
use crate::geom::Parallelogram;
use crate::solve::kernel::Frame;

/// Most vertices of a shadow: a quadrilateral cut by two planes.
const SHADOW_VERTICES: usize = 6;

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
        // 0, as f64 lanes (selects and a multiply, which vectorise where bools do not).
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

#[cfg(test)]
mod tests {
    use super::super::blocks;
    use super::*;
    use crate::geom::Ray;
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
}
