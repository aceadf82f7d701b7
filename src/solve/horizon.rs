//! Where the shooter's plane crosses a receiving surface: a receiver whose cell it
//! crosses gets light on its part in front only, in two parts by their height above that
//! plane (the light falls steeply towards it), each taking its form factors at its
//! centroid.

use glam::DVec3;

use super::contact;
use crate::geom::Parallelogram;

/// Where the plane of a shooter (`corner` on it, unit `normal`) crosses the surface
/// `shape`: `[a, b, c]` with `a s + b t + c` the height above that plane at (s, t); `None`
/// where the surface lies wholly on one side (within `1e-9 * scale`).
pub(super) fn horizon(shape: &Parallelogram, corner: DVec3, normal: DVec3, scale: f64) -> Option<[f64; 3]> {
    let h0 = normal.dot(shape.origin - corner);
    let (hs, ht) = (normal.dot(shape.edge_s), normal.dot(shape.edge_t));
    let heights = [h0, h0 + hs, h0 + ht, h0 + hs + ht];
    let tolerance = 1e-9 * scale;
    (heights.iter().any(|&h| h > tolerance) && heights.iter().any(|&h| h < -tolerance)).then_some([hs, ht, h0])
}

/// The part of the cell `[s0, s1] x [t0, t1]` where `h = h[0] s + h[1] t + h[2] > 0`, if
/// the line `h = 0` crosses the cell, as two parts: below and above half the cell's
/// greatest `h`. Each with its share of the cell's area and its centroid (a part of no
/// area: share 0 at the other's centroid).
#[inline]
pub(super) fn parts_in_front(h: &[f64; 3], s0: f64, s1: f64, t0: f64, t1: f64) -> Option<[(f64, (f64, f64)); 2]> {
    if !crosses(h, s0, s1, t0, t1) {
        return None;
    }
    let cell = [(s0, t0), (s1, t0), (s1, t1), (s0, t1)];
    let height = |(s, t): (f64, f64)| h[0] * s + h[1] * t + h[2];
    let top = cell.iter().map(|&p| height(p)).fold(f64::NEG_INFINITY, f64::max);
    let area = (s1 - s0) * (t1 - t0);
    let front = contact::clip_where(&cell, height);
    let near = contact::clip_where(front.as_slice(), |p| 0.5 * top - height(p));
    let far = contact::clip_where(front.as_slice(), |p| height(p) - 0.5 * top);
    let (a_near, a_far) = (contact::area(near.as_slice()), contact::area(far.as_slice()));
    if area <= 0.0 || a_near + a_far <= 0.0 {
        return None;
    }
    let centroid = |part: &contact::Poly, other: &contact::Poly, a: f64| {
        contact::centroid(if a > 0.0 { part.as_slice() } else { other.as_slice() })
    };
    Some([(a_near / area, centroid(&near, &far, a_near)), (a_far / area, centroid(&far, &near, a_far))])
}

/// Whether the line `h[0] s + h[1] t + h[2] = 0` crosses the box `[s0, s1] x [t0, t1]`
/// (some corner in front of it, `h > 0`, and some not).
#[inline(always)]
pub(super) fn crosses(h: &[f64; 3], s0: f64, s1: f64, t0: f64, t1: f64) -> bool {
    let (a, b) = ((h[0] * s0).min(h[0] * s1), (h[0] * s0).max(h[0] * s1));
    let (c, d) = ((h[1] * t0).min(h[1] * t1), (h[1] * t0).max(h[1] * t1));
    b + d + h[2] > 0.0 && a + c + h[2] <= 0.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_cell_splits_in_front_of_the_shooters_plane_into_two_parts_by_height() {
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        // (h, cell): the two parts' shares and centroids, or no crossing.
        type Parts = Option<[(f64, (f64, f64)); 2]>;
        let cases: [([f64; 3], [f64; 4], Parts); 5] = [
            // h = s - 0.3 on the unit cell: in front for s > 0.3, greatest h 0.7.
            ([1.0, 0.0, -0.3], [0.0, 1.0, 0.0, 1.0], Some([(0.35, (0.475, 0.5)), (0.35, (0.825, 0.5))])),
            // The other way round: in front for s < 0.3.
            ([-1.0, 0.0, 0.3], [0.0, 1.0, 0.0, 1.0], Some([(0.15, (0.225, 0.5)), (0.15, (0.075, 0.5))])),
            // Along t, on a cell 2 x 4 from (1, 2): in front for t > 5, of 2 to 6.
            ([0.0, 2.0, -10.0], [1.0, 3.0, 2.0, 6.0], Some([(0.125, (2.0, 5.25)), (0.125, (2.0, 5.75))])),
            // Wholly in front, wholly behind: not crossed.
            ([1.0, 0.0, 0.5], [0.0, 1.0, 0.0, 1.0], None),
            ([1.0, 1.0, -3.0], [0.0, 1.0, 0.0, 1.0], None),
        ];
        for (h, [s0, s1, t0, t1], expected) in cases {
            let got = parts_in_front(&h, s0, s1, t0, t1);
            match (got, expected) {
                (None, None) => {}
                (Some(got), Some(want)) => {
                    for ((a, (s, t)), (b, (u, v))) in got.iter().zip(&want) {
                        assert!(close(*a, *b) && close(*s, *u) && close(*t, *v), "{h:?}: {got:?} vs {want:?}");
                    }
                }
                _ => panic!("{h:?}: {got:?} vs {expected:?}"),
            }
        }
    }
}
