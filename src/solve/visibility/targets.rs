//! Where a shot's rays aim on the shooter and where they leave a receiver: n-rooks points
//! over the shooter's strata, weighted by where its light is, moved in front of a
//! receiving plane the shooter lies partly behind.

use glam::DVec3;

use crate::geom::Parallelogram;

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
/// area in front. (Moving each n-rooks point in front alone would put the targets of
/// strata mostly behind the plane on one point, at equal weights, and a face lit by the
/// sliver of a lamp in front of its plane would see it through the wrong rays.) `None`
/// if no part is in front.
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
        // nothing. (Moving each n-rooks point in front alone would put three of the four
        // rays on the strip's centre, at equal weights.)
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
