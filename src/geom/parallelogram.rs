use glam::DVec3;

use super::{Aabb, Hit, Ray};

/// Below this `sin` of the angle between the edges a parallelogram is treated
/// as degenerate: its normal and its (s, t) coordinates would be dominated by
/// round-off.
const MIN_SIN_ANGLE: f64 = 1e-12;

/// The closed parallelogram `origin + s * edge_s + t * edge_t`, `s, t` in
/// `[0, 1]`. Only [`Parallelogram::new`] builds one, so every value is finite
/// and non-degenerate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Parallelogram {
    pub origin: DVec3,
    pub edge_s: DVec3,
    pub edge_t: DVec3,
    /// Unit front normal, `normalize(edge_s x edge_t)`.
    pub normal: DVec3,
    /// Dual basis: `q . dual_s = s` and `q . dual_t = t` for any in-plane
    /// offset `q = s * edge_s + t * edge_t`, so a hit's coordinates cost two
    /// dot products.
    dual_s: DVec3,
    dual_t: DVec3,
    area: f64,
}

impl Parallelogram {
    /// The parallelogram `p0 + s (p1 - p0) + t (p2 - p0)`, `s, t` in `[0, 1]`.
    /// Returns `None` if degenerate (collinear or coincident points) or if
    /// any input or derived quantity is not finite.
    pub fn new(p0: DVec3, p1: DVec3, p2: DVec3) -> Option<Self> {
        Parallelogram::from_edges(p0, p1 - p0, p2 - p0)
    }

    /// The parallelogram `origin + s edge_s + t edge_t`, `s, t` in `[0, 1]`, under the
    /// same checks as [`Parallelogram::new`]. A part of another cut by scaling its edges
    /// keeps its shape exactly, however small (no corner is rounded to a neighbour).
    pub fn from_edges(p0: DVec3, edge_s: DVec3, edge_t: DVec3) -> Option<Self> {
        let cross = edge_s.cross(edge_t);
        let area = cross.length();
        let scale = edge_s.length() * edge_t.length();
        if !(p0.is_finite() && area.is_finite() && scale.is_finite()) || area <= MIN_SIN_ANGLE * scale {
            return None;
        }
        // For q = s es + t et: q x et = s (es x et) and es x q = t (es x et),
        // so s = q . (et x w) and t = q . (w x es) with w = cross / |cross|^2.
        let w = cross / (area * area);
        let dual_s = edge_t.cross(w);
        let dual_t = w.cross(edge_s);
        let normal = cross / area;
        if !(w.is_finite() && dual_s.is_finite() && dual_t.is_finite() && normal.is_finite()) {
            return None;
        }
        Some(Self { origin: p0, edge_s, edge_t, normal, dual_s, dual_t, area })
    }

    /// The corners in boundary order `p0, p0 + es, p0 + es + et, p0 + et`,
    /// counter-clockwise seen from the front (the side `normal` points to).
    pub fn corners(&self) -> [DVec3; 4] {
        let p0 = self.origin;
        [p0, p0 + self.edge_s, p0 + self.edge_s + self.edge_t, p0 + self.edge_t]
    }

    pub fn point(&self, s: f64, t: f64) -> DVec3 {
        self.origin + s * self.edge_s + t * self.edge_t
    }

    pub fn area(&self) -> f64 {
        self.area
    }

    /// The (s, t) coordinates of `p`'s projection onto the parallelogram's plane.
    #[inline]
    pub fn coords(&self, p: DVec3) -> (f64, f64) {
        let q = p - self.origin;
        (q.dot(self.dual_s), q.dot(self.dual_t))
    }

    /// Signed distance of `p` from the plane, positive in front.
    #[inline]
    pub fn distance(&self, p: DVec3) -> f64 {
        (p - self.origin).dot(self.normal)
    }

    pub fn aabb(&self) -> Aabb {
        Aabb::from_points(&self.corners())
    }

    /// Nearest intersection with `t` in the open interval `(t_min, t_max)`,
    /// hitting either side. The parallelogram is closed: points with `s` or
    /// `t` exactly 0 or 1 count as inside, so a ray aimed exactly at an edge
    /// shared by two surfaces hits at least one of them.
    #[inline]
    pub fn intersect(&self, ray: &Ray, t_min: f64, t_max: f64) -> Option<Hit> {
        let denom = ray.dir.dot(self.normal);
        if denom == 0.0 {
            // Parallel: no hit, or (ray in the plane) a segment, which we
            // ignore as it has zero measure for any purpose here.
            return None;
        }
        let w = ray.origin - self.origin;
        let t = -w.dot(self.normal) / denom;
        // Written positively so that NaN (from a non-finite ray) is a miss.
        let in_range = t > t_min && t < t_max;
        if !in_range {
            return None;
        }
        let q = w + t * ray.dir;
        let s = q.dot(self.dual_s);
        let u = q.dot(self.dual_t);
        let inside = (0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&u);
        inside.then_some(Hit { t, s, u, front: denom < 0.0 })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn v(x: f64, y: f64, z: f64) -> DVec3 {
        DVec3::new(x, y, z)
    }

    /// The unit square in z = 0, front normal +z.
    fn unit_square() -> Parallelogram {
        Parallelogram::new(DVec3::ZERO, DVec3::X, DVec3::Y).unwrap()
    }

    fn down_at(x: f64, y: f64) -> Ray {
        Ray::new(v(x, y, 1.0), v(0.0, 0.0, -1.0))
    }

    #[test]
    fn degenerate_inputs_are_rejected() {
        let p0 = v(1.0, 2.0, 3.0);
        assert!(Parallelogram::new(p0, p0, v(0.0, 0.0, 0.0)).is_none());
        assert!(Parallelogram::new(p0, v(0.0, 0.0, 0.0), p0).is_none());
        assert!(Parallelogram::new(p0, p0, p0).is_none());
        // Collinear.
        assert!(Parallelogram::new(p0, p0 + v(1.0, 1.0, 1.0), p0 + v(-2.0, -2.0, -2.0)).is_none());
        // Nearly collinear beyond the threshold.
        assert!(Parallelogram::new(DVec3::ZERO, DVec3::X, v(1.0, 1e-14, 0.0)).is_none());
        // Non-finite.
        assert!(Parallelogram::new(v(f64::NAN, 0.0, 0.0), DVec3::X, DVec3::Y).is_none());
        assert!(Parallelogram::new(DVec3::ZERO, v(f64::INFINITY, 0.0, 0.0), DVec3::Y).is_none());
        assert!(Parallelogram::new(DVec3::ZERO, v(1e300, 0.0, 0.0), v(0.0, 1e300, 0.0)).is_none());
        // Tiny but well-shaped is fine.
        let tiny = Parallelogram::new(DVec3::ZERO, v(1e-9, 0.0, 0.0), v(0.0, 1e-9, 0.0)).unwrap();
        assert!((tiny.area() - 1e-18).abs() < 1e-30);
    }

    #[test]
    fn corners_point_area_normal_aabb() {
        let p0 = v(1.0, 2.0, 3.0);
        let es = v(2.0, 0.0, 0.0);
        let et = v(1.0, 3.0, 0.0);
        let p = Parallelogram::new(p0, p0 + es, p0 + et).unwrap();
        assert_eq!(p.corners(), [p0, p0 + es, p0 + es + et, p0 + et]);
        assert_eq!(p.normal, DVec3::Z);
        assert!((p.area() - 6.0).abs() < 1e-15);
        assert_eq!(p.point(0.5, 1.0), p0 + 0.5 * es + et);
        assert_eq!(p.aabb(), Aabb::new(v(1.0, 2.0, 3.0), v(4.0, 5.0, 3.0)));
        // Counter-clockwise seen from the front: consecutive corner edges turn
        // left about the normal.
        let c = p.corners();
        for k in 0..4 {
            let a = c[(k + 1) % 4] - c[k];
            let b = c[(k + 2) % 4] - c[(k + 1) % 4];
            assert!(a.cross(b).dot(p.normal) > 0.0);
        }
    }

    #[test]
    fn hit_inside_with_coordinates() {
        let h = unit_square().intersect(&down_at(0.3, 0.4), 0.0, f64::INFINITY).unwrap();
        assert_eq!(h.t, 1.0);
        assert!((h.s - 0.3).abs() < 1e-15 && (h.u - 0.4).abs() < 1e-15);
        assert!(h.front);
    }

    #[test]
    fn miss_outside() {
        let sq = unit_square();
        for (x, y) in [(-0.01, 0.5), (1.01, 0.5), (0.5, -0.01), (0.5, 1.01), (2.0, 2.0)] {
            assert!(sq.intersect(&down_at(x, y), 0.0, f64::INFINITY).is_none(), "{x} {y}");
        }
    }

    #[test]
    fn edges_and_corners_are_inside() {
        let sq = unit_square();
        for (x, y) in [(0.0, 0.5), (1.0, 0.5), (0.5, 0.0), (0.5, 1.0), (0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
            let h = sq.intersect(&down_at(x, y), 0.0, f64::INFINITY).unwrap();
            assert_eq!((h.s, h.u), (x, y));
        }
    }

    #[test]
    fn back_side_and_front_flag() {
        let sq = unit_square();
        let up = Ray::new(v(0.5, 0.5, -2.0), v(0.0, 0.0, 4.0));
        let h = sq.intersect(&up, 0.0, f64::INFINITY).unwrap();
        assert!(!h.front);
        assert_eq!(h.t, 0.5);
        // Oblique from the front.
        let oblique = Ray::new(v(0.0, 0.0, 1.0), v(0.5, 0.25, -1.0));
        let h = sq.intersect(&oblique, 0.0, f64::INFINITY).unwrap();
        assert!(h.front);
        assert!((h.s - 0.5).abs() < 1e-15 && (h.u - 0.25).abs() < 1e-15);
    }

    #[test]
    fn t_range_is_open_and_behind_origin_misses() {
        let sq = unit_square();
        let r = down_at(0.5, 0.5); // hits at t = 1
        assert!(sq.intersect(&r, 0.0, 1.0).is_none());
        assert!(sq.intersect(&r, 1.0, 2.0).is_none());
        assert!(sq.intersect(&r, 0.999, 1.001).is_some());
        // Pointing away: the plane is behind the origin.
        let away = Ray::new(r.origin, -r.dir);
        assert!(sq.intersect(&away, 0.0, f64::INFINITY).is_none());
        // ...but found with a negative t_min.
        let h = sq.intersect(&away, -10.0, 0.0).unwrap();
        assert_eq!(h.t, -1.0);
        // Non-unit dir: t is in units of dir.
        let long = Ray::new(v(0.5, 0.5, 3.0), v(0.0, 0.0, -6.0));
        assert_eq!(sq.intersect(&long, 0.0, 1.0).unwrap().t, 0.5);
    }

    #[test]
    fn parallel_and_bad_rays_miss() {
        let sq = unit_square();
        let above = Ray::new(v(-1.0, 0.5, 1.0), v(1.0, 0.0, 0.0));
        assert!(sq.intersect(&above, f64::NEG_INFINITY, f64::INFINITY).is_none());
        let in_plane = Ray::new(v(-1.0, 0.5, 0.0), v(1.0, 0.0, 0.0));
        assert!(sq.intersect(&in_plane, f64::NEG_INFINITY, f64::INFINITY).is_none());
        let zero = Ray::new(v(0.5, 0.5, 1.0), DVec3::ZERO);
        assert!(sq.intersect(&zero, f64::NEG_INFINITY, f64::INFINITY).is_none());
        let nan = Ray::new(v(0.5, 0.5, f64::NAN), v(0.0, 0.0, -1.0));
        assert!(sq.intersect(&nan, f64::NEG_INFINITY, f64::INFINITY).is_none());
    }

    #[test]
    fn skewed_parallelogram_coordinates() {
        let p0 = v(1.0, 2.0, 3.0);
        let es = v(2.0, 0.5, 0.3);
        let et = v(0.7, 1.5, -0.4);
        let p = Parallelogram::new(p0, p0 + es, p0 + et).unwrap();
        let n = es.cross(et).normalize();
        assert!((p.normal - n).length() < 1e-15);
        assert!((p.area() - es.cross(et).length()).abs() < 1e-14);
        let dir = v(-0.3, 0.8, 1.1);
        for &(s, u) in &[(0.25, 0.8), (0.0, 0.0), (0.9, 0.1), (0.5, 0.5)] {
            let target = p0 + s * es + u * et;
            let ray = Ray::new(target - 3.0 * dir, dir);
            let h = p.intersect(&ray, 0.0, f64::INFINITY).unwrap();
            assert!((h.t - 3.0).abs() < 1e-13, "{h:?}");
            assert!((h.s - s).abs() < 1e-13 && (h.u - u).abs() < 1e-13, "{h:?}");
            assert_eq!(h.front, dir.dot(n) < 0.0);
        }
        // Outside along s beyond 1 and t below 0.
        for &(s, u) in &[(1.01, 0.5), (0.5, -0.01), (-0.2, 1.2)] {
            let target = p0 + s * es + u * et;
            let ray = Ray::new(target + 2.0 * dir, -dir);
            assert!(p.intersect(&ray, 0.0, f64::INFINITY).is_none());
        }
        // The aabb contains all corners.
        let b = p.aabb();
        assert!(p.corners().iter().all(|&c| b.contains(c)));
    }
}
