//! Surfaces lying on others, face to face (a block's bottom on the floor): the part of a
//! surface they cover gets no light and sends none. So a shooting block of elements that
//! a cover's edge crosses sends its light from its uncovered part, and an element a
//! cover's edge crosses receives on its free share only, as its rays from there see.
//! Shot from the whole element, half of it under the block, a floor element's light would
//! reach the block's face beside it only from the part in front of the face's plane, and
//! the face would get half the light of the floor next to it.

use super::tuning::MIN_PIECE_SHARE;
use crate::geom::Bvh;

/// A convex polygon in a surface's (s, t) coordinates, counter-clockwise.
pub type Quad2 = [(f64, f64); 4];

/// Whether two unit normals are opposite (to this in their dot product).
const FACING: f64 = 1e-9;
/// How near to a surface's plane, for the scene's size, a cover must lie.
const ON_PLANE: f64 = 1e-9;

/// The footprints, in surface `r`'s (s, t) coordinates, of the other surfaces lying on
/// it face to face (coplanar, facing the other way, overlapping it); `surfaces` holds
/// every surface (primitive k is surface k), `scale` the scene's size.
pub fn covers(surfaces: &Bvh, r: usize, scale: f64) -> Vec<Quad2> {
    let shapes = surfaces.prims();
    let a = &shapes[r];
    let mut found = Vec::new();
    surfaces.overlapping(&a.aabb(), |c| found.push(c));
    found.sort_unstable();
    let mut out = Vec::new();
    for c in found {
        let cover = &shapes[c];
        if c == r || a.normal.dot(cover.normal) > -1.0 + FACING {
            continue;
        }
        let corners = cover.corners();
        if corners.iter().any(|&p| a.distance(p).abs() > ON_PLANE * scale) {
            continue;
        }
        let quad = counter_clockwise(corners.map(|p| a.coords(p)));
        if covered_area(&[(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)], &quad) > 0.0 {
            out.push(quad);
        }
    }
    out
}

/// The most vertices of an [`Uncovered::Part`].
pub const PART_VERTICES: usize = 6;

/// What of the (s, t) rectangle `[s0, s1] x [t0, t1]` sends light, given `covers`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Uncovered {
    /// No cover meets it (or covers take all of it: nothing to move the light to).
    Whole,
    /// Covers take part of it: the light goes to this convex part (`count` vertices,
    /// counter-clockwise), whose area is `ratio` of the rectangle's; `free` of it is
    /// uncovered (more than `ratio` where the free part is not convex: around a cover's
    /// corner, or a rectangle two covers leave free on more than one side).
    Part { vertices: [(f64, f64); PART_VERTICES], count: usize, ratio: f64, free: f64 },
}

/// The part of a rectangle its light comes from: the whole rectangle, or the part of it
/// beyond the covers that meet it, each cut away along the one of its edges that keeps
/// the most (a cover's edge crossing it: exactly its free part; two covers' edges, as
/// an element in the slot between two blocks: the strip between them; a cover's corner
/// inside it: the larger side).
pub fn uncovered(s0: f64, s1: f64, t0: f64, t1: f64, covers: &[Quad2]) -> Uncovered {
    let rect = [(s0, t0), (s1, t0), (s1, t1), (s0, t1)];
    let whole = area(&rect);
    let mut part = Poly::from(&rect);
    let (mut cut, mut covered) = (false, 0.0);
    for quad in covers {
        let c = covered_area(&rect, quad);
        covered += c;
        if c <= 1e-12 * whole {
            continue;
        }
        cut = true;
        // The part beyond edge p -> q lies to its right (the cover is to its left).
        let beyond = (0..4).map(|k| clip_half(part.as_slice(), (quad[(k + 1) % 4], quad[k])));
        part = beyond.max_by(|a, b| area(a.as_slice()).total_cmp(&area(b.as_slice()))).unwrap_or_default();
    }
    let a = area(part.as_slice());
    if !cut || a <= 1e-12 * whole || part.len > PART_VERTICES {
        return Uncovered::Whole;
    }
    let mut vertices = [(0.0, 0.0); PART_VERTICES];
    vertices[..part.len].copy_from_slice(part.as_slice());
    // As `free_share`, from the covered areas already found.
    let free = (1.0 - covered / whole).max(0.0).max(a / whole);
    Uncovered::Part { vertices, count: part.len, ratio: a / whole, free }
}

/// As [`uncovered`], but where one cover alone meets the rectangle and leaves it a free
/// part no convex cut holds (an L around the cover's corner: the cut keeps one arm and
/// sends the other's light from it, beside the face the arm runs along), the part is the
/// whole free part, as one polygon of up to [`PART_VERTICES`] vertices (not convex:
/// point-to-polygon form factors do not need it), with `ratio` its share.
pub fn uncovered_exact(s0: f64, s1: f64, t0: f64, t1: f64, covers: &[Quad2]) -> Uncovered {
    let cut = uncovered(s0, s1, t0, t1, covers);
    let Uncovered::Part { ratio, free, .. } = cut else { return cut };
    if ratio >= free - 1e-9 {
        return cut;
    }
    let rect = [(s0, t0), (s1, t0), (s1, t1), (s0, t1)];
    let whole = area(&rect);
    let mut meeting = covers.iter().filter(|q| covered_area(&rect, q) > 1e-12 * whole);
    let (Some(quad), None) = (meeting.next(), meeting.next()) else { return cut };
    // Each piece lies beyond the line of its edge, the later ones inside it: from the
    // last, each earlier piece joins the union along its line.
    let (pieces, count) = beyond_edges(&Poly::from(&rect), quad, 1e-12 * whole);
    let Some(((last, _), earlier)) = pieces[..count].split_last() else { return cut };
    let size = s1 - s0 + t1 - t0;
    let mut l = *last;
    for (piece, k) in earlier.iter().rev() {
        let line = (quad[*k], quad[(*k + 1) % 4]);
        let Some(joined) = merge_along(piece, &l, line, size) else { return cut };
        l = joined;
    }
    let a = area(l.as_slice());
    if l.len > PART_VERTICES || (a - free * whole).abs() > 1e-9 * whole {
        return cut;
    }
    let mut vertices = [(0.0, 0.0); PART_VERTICES];
    vertices[..l.len].copy_from_slice(l.as_slice());
    Uncovered::Part { vertices, count: l.len, ratio: a / whole, free }
}

/// `poly` less the convex `quad`, as disjoint convex parts: for each edge k of `quad`,
/// the part beyond it and inside the edges before it (with k), those of more than
/// `least` area.
fn beyond_edges(poly: &Poly, quad: &Quad2, least: f64) -> ([(Poly, usize); 4], usize) {
    let mut parts = [(Poly::default(), 0); 4];
    let mut count = 0;
    let mut inside = *poly;
    for k in 0..4 {
        if inside.len == 0 {
            break;
        }
        let (a, b) = (quad[k], quad[(k + 1) % 4]);
        let beyond = clip_half(inside.as_slice(), (b, a));
        if area(beyond.as_slice()) > least {
            parts[count] = (beyond, k);
            count += 1;
        }
        inside = clip_half(inside.as_slice(), (a, b));
    }
    (parts, count)
}

/// The union of convex, counter-clockwise `a` and `b`, which lie on either side of
/// `line` and touch along it (`b`'s edge on it within `a`'s), as one counter-clockwise
/// polygon without repeated or collinear vertices; `size` the scale of lengths.
fn merge_along(a: &Poly, b: &Poly, (p, q): ((f64, f64), (f64, f64)), size: f64) -> Option<Poly> {
    let (dx, dy) = (q.0 - p.0, q.1 - p.1);
    let norm = (dx * dx + dy * dy).sqrt();
    let on = |v: (f64, f64)| ((dx * (v.1 - p.1) - dy * (v.0 - p.0)) / norm).abs() <= 1e-9 * size;
    let edge_on = |poly: &Poly| (0..poly.len).find(|&i| on(poly.v[i]) && on(poly.v[(i + 1) % poly.len]));
    let (ia, ib) = (edge_on(a)?, edge_on(b)?);
    let mut joined = [(0.0, 0.0); 2 * POLY];
    let mut n = 0;
    for k in 0..a.len {
        joined[n] = a.v[(ia + 1 + k) % a.len];
        n += 1;
    }
    for k in 0..b.len {
        joined[n] = b.v[(ib + 1 + k) % b.len];
        n += 1;
    }
    // Drop repeated vertices, then those on the line through their neighbours.
    let mut out = Poly::default();
    let mut kept = [(0.0, 0.0); 2 * POLY];
    let mut m = 0;
    for &v in &joined[..n] {
        let same = |w: (f64, f64)| (v.0 - w.0).abs() <= 1e-12 * size && (v.1 - w.1).abs() <= 1e-12 * size;
        if m == 0 || !same(kept[m - 1]) {
            kept[m] = v;
            m += 1;
        }
    }
    while m > 1
        && (kept[0].0 - kept[m - 1].0).abs() <= 1e-12 * size
        && (kept[0].1 - kept[m - 1].1).abs() <= 1e-12 * size
    {
        m -= 1;
    }
    for i in 0..m {
        let (u, v, w) = (kept[(i + m - 1) % m], kept[i], kept[(i + 1) % m]);
        let cross = (v.0 - u.0) * (w.1 - v.1) - (v.1 - u.1) * (w.0 - v.0);
        if cross.abs() > 1e-12 * size * size {
            if out.len == POLY {
                return None;
            }
            out.v[out.len] = v;
            out.len += 1;
        }
    }
    (out.len >= 3).then_some(out)
}

/// The most pieces [`free_pieces`] returns (`tuning::FREE_PIECES`).
pub const FREE_PIECES: usize = super::tuning::FREE_PIECES;

/// A convex piece of a free part.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Piece {
    /// Its centroid (s, t): where its form factors are taken.
    pub centroid: (f64, f64),
    /// Its share of the free area.
    pub share: f64,
    /// Where its rays leave, one per ray target: the first `samples.len()` the pattern
    /// [`free_pieces`] was given, over the piece's bounding box, each point outside the
    /// piece pulled towards the centroid until inside; the rest the centroid.
    pub origins: [(f64, f64); 4],
}

/// What `covers` leave free of the (s, t) rectangle `[s0, s1] x [t0, t1]`, as up to
/// [`FREE_PIECES`] convex pieces (the shares sum to 1; pieces under `MIN_PIECE_SHARE` of
/// it are left out), each with a ray origin inside it per `samples` offset (in its bounding
/// box's sizes from the box's centre, each within +-1/2; at most four). Around a cover's
/// corner the free part is an L, which no one point stands for: the arm beside one face
/// sees that face at point-blank range, the other does not, and one arm may lie in a
/// block's shadow that the other is clear of. Each cover splits every piece into its
/// parts beyond each of the cover's edges and inside the edges before (`beyond_edges`).
/// Empty where next to nothing is free.
pub fn free_pieces(
    s0: f64,
    s1: f64,
    t0: f64,
    t1: f64,
    covers: &[Quad2],
    samples: &[(f64, f64)],
) -> ([Piece; FREE_PIECES], usize) {
    const MOST: usize = 16;
    let rect = [(s0, t0), (s1, t0), (s1, t1), (s0, t1)];
    let whole = area(&rect);
    let mut pieces = [Poly::default(); MOST];
    let mut count = 1;
    pieces[0] = Poly::from(&rect);
    for quad in covers {
        if covered_area(&rect, quad) <= 1e-12 * whole {
            continue;
        }
        let mut next = [Poly::default(); MOST];
        let mut n = 0;
        for piece in &pieces[..count] {
            let (parts, m) = beyond_edges(piece, quad, 1e-12 * whole);
            for (part, _) in &parts[..m] {
                if n < MOST {
                    next[n] = *part;
                    n += 1;
                }
            }
        }
        pieces = next;
        count = n;
    }
    let mut sized = [(0.0, 0usize); MOST];
    for (k, (slot, piece)) in sized.iter_mut().zip(&pieces[..count]).enumerate() {
        *slot = (area(piece.as_slice()), k);
    }
    let sized = &mut sized[..count];
    sized.sort_unstable_by(|a, b| b.0.total_cmp(&a.0));
    let free: f64 = sized.iter().map(|p| p.0).sum();
    let mut out = [Piece::default(); FREE_PIECES];
    if free <= 1e-9 * whole {
        return (out, 0);
    }
    let mut n = 0;
    for &(size, k) in sized.iter().take(FREE_PIECES).filter(|p| p.0 >= MIN_PIECE_SHARE * free) {
        let poly = pieces[k].as_slice();
        let centroid = centroid(poly);
        let mut origins = [centroid; 4];
        let (lo, hi) = poly.iter().fold(((f64::MAX, f64::MAX), (f64::MIN, f64::MIN)), |(lo, hi), v| {
            ((lo.0.min(v.0), lo.1.min(v.1)), (hi.0.max(v.0), hi.1.max(v.1)))
        });
        for (origin, (a, b)) in origins.iter_mut().zip(samples) {
            let point = (0.5 * (lo.0 + hi.0) + a * (hi.0 - lo.0), 0.5 * (lo.1 + hi.1) + b * (hi.1 - lo.1));
            // A convex piece holds its centroid, so some point on the way to it is inside.
            let pulled = |f: f64| (centroid.0 + f * (point.0 - centroid.0), centroid.1 + f * (point.1 - centroid.1));
            *origin = [1.0, 0.75, 0.5, 0.25].into_iter().map(pulled).find(|&p| inside(poly, p)).unwrap_or(centroid);
        }
        out[n] = Piece { centroid, share: size, origins };
        n += 1;
    }
    let kept: f64 = out[..n].iter().map(|p| p.share).sum();
    for piece in &mut out[..n] {
        piece.share /= kept;
    }
    (out, n)
}

/// Whether `p` lies strictly inside convex `poly` (either orientation).
fn inside(poly: &[(f64, f64)], p: (f64, f64)) -> bool {
    let (n, sign) = (poly.len(), signed_area(poly).signum());
    (0..n).all(|k| {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        sign * ((b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0)) > 0.0
    })
}

/// The share of the (s, t) rectangle `[s0, s1] x [t0, t1]` that `covers` leave free
/// (covers taken not to overlap one another, as solid blocks' bottoms do not).
pub fn free_share(s0: f64, s1: f64, t0: f64, t1: f64, covers: &[Quad2]) -> f64 {
    let rect = [(s0, t0), (s1, t0), (s1, t1), (s0, t1)];
    let whole = area(&rect);
    let covered: f64 = covers.iter().map(|quad| covered_area(&rect, quad)).sum();
    (1.0 - covered / whole).max(0.0)
}

/// Whether (s, t) lies inside one of `covers` (on an edge counts as inside).
pub fn is_covered(s: f64, t: f64, covers: &[Quad2]) -> bool {
    covers.iter().any(|quad| {
        (0..4).all(|k| {
            let (a, b) = (quad[k], quad[(k + 1) % 4]);
            (b.0 - a.0) * (t - a.1) - (b.1 - a.1) * (s - a.0) >= 0.0
        })
    })
}

fn counter_clockwise(mut quad: Quad2) -> Quad2 {
    if signed_area(&quad) < 0.0 {
        quad.reverse();
    }
    quad
}

fn signed_area(poly: &[(f64, f64)]) -> f64 {
    let n = poly.len();
    (0..n).map(|k| poly[k].0 * poly[(k + 1) % n].1 - poly[(k + 1) % n].0 * poly[k].1).sum::<f64>() * 0.5
}

/// The area of a polygon (either orientation).
pub fn area(poly: &[(f64, f64)]) -> f64 {
    signed_area(poly).abs()
}

/// A convex polygon of at most `POLY` vertices, on the stack: blocks are cut every shot,
/// and a shot allocates nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct Poly {
    v: [(f64, f64); POLY],
    len: usize,
}

/// A rectangle cut by a convex quadrilateral's four edges has at most eight vertices.
const POLY: usize = 8;

impl Poly {
    fn from(points: &[(f64, f64)]) -> Poly {
        let mut p = Poly::default();
        p.v[..points.len()].copy_from_slice(points);
        p.len = points.len();
        p
    }

    pub fn as_slice(&self) -> &[(f64, f64)] {
        &self.v[..self.len]
    }
}

/// `poly` cut to the left of the directed line a -> b (Sutherland-Hodgman); a vertex
/// past `POLY` (not possible for the cuts made here) is dropped.
fn clip_half(poly: &[(f64, f64)], (a, b): ((f64, f64), (f64, f64))) -> Poly {
    clip_where(poly, |p| (b.0 - a.0) * (p.1 - a.1) - (b.1 - a.1) * (p.0 - a.0))
}

/// The part of the convex `poly` where `side >= 0` (`side` affine: a half-plane),
/// Sutherland-Hodgman; a vertex past `POLY` is dropped.
pub fn clip_where(poly: &[(f64, f64)], side: impl Fn((f64, f64)) -> f64) -> Poly {
    let mut out = Poly::default();
    let mut push = |p| {
        if out.len < POLY {
            out.v[out.len] = p;
            out.len += 1;
        }
    };
    for k in 0..poly.len() {
        let (p, q) = (poly[k], poly[(k + 1) % poly.len()]);
        let (dp, dq) = (side(p), side(q));
        if dp >= 0.0 {
            push(p);
        }
        if (dp >= 0.0) != (dq >= 0.0) {
            let u = dp / (dp - dq);
            push((p.0 + u * (q.0 - p.0), p.1 + u * (q.1 - p.1)));
        }
    }
    out
}

/// The area of the rectangle `rect` (corners counter-clockwise from its lowest) that the
/// convex, counter-clockwise `quad` covers.
fn covered_area(rect: &[(f64, f64); 4], quad: &Quad2) -> f64 {
    let (lo, hi) = (rect[0], rect[2]);
    let outside = quad.iter().all(|p| p.0 <= lo.0)
        || quad.iter().all(|p| p.0 >= hi.0)
        || quad.iter().all(|p| p.1 <= lo.1)
        || quad.iter().all(|p| p.1 >= hi.1);
    if outside {
        return 0.0;
    }
    let mut out = Poly::from(rect);
    for k in 0..4 {
        if out.len == 0 {
            break;
        }
        out = clip_half(out.as_slice(), (quad[k], quad[(k + 1) % 4]));
    }
    area(out.as_slice())
}

/// The centroid of a polygon of non-zero area.
pub fn centroid(poly: &[(f64, f64)]) -> (f64, f64) {
    let n = poly.len();
    let (mut cx, mut cy) = (0.0, 0.0);
    for k in 0..n {
        let (p, q) = (poly[k], poly[(k + 1) % n]);
        let w = p.0 * q.1 - q.0 * p.1;
        cx += (p.0 + q.0) * w;
        cy += (p.1 + q.1) * w;
    }
    let a = signed_area(poly);
    (cx / (6.0 * a), cy / (6.0 * a))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geom::Parallelogram;
    use glam::DVec3;

    fn floor_and_box_bottom(x0: f64, x1: f64) -> Vec<Parallelogram> {
        let floor = Parallelogram::new(DVec3::ZERO, DVec3::new(0.0, 0.0, 1.0), DVec3::new(1.0, 0.0, 0.0)).unwrap();
        let bottom =
            Parallelogram::new(DVec3::new(x0, 0.0, 0.4), DVec3::new(x1, 0.0, 0.4), DVec3::new(x0, 0.0, 0.6)).unwrap();
        let above =
            Parallelogram::new(DVec3::new(x0, 0.1, 0.4), DVec3::new(x1, 0.1, 0.4), DVec3::new(x0, 0.1, 0.6)).unwrap();
        vec![floor, bottom, above]
    }

    fn covers(shapes: &[Parallelogram], r: usize) -> Vec<Quad2> {
        super::covers(&Bvh::new(shapes.to_vec()), r, 1.0)
    }

    #[test]
    fn a_surface_face_down_on_another_covers_it_and_one_above_does_not() {
        let shapes = floor_and_box_bottom(0.3, 0.5);
        let found = covers(&shapes, 0);
        assert_eq!(found.len(), 1);
        // The floor's s runs along z, t along x: the bottom covers s 0.4..0.6, t 0.3..0.5.
        assert!((area(&found[0]) - 0.04).abs() < 1e-12);
        assert_eq!(covers(&shapes, 1).len(), 1, "and the floor covers the bottom");
        assert!(covers(&shapes, 2).is_empty());
    }

    #[test]
    fn a_rectangle_an_edge_crosses_sends_its_light_from_beyond_the_edge() {
        let cover = counter_clockwise([(0.25, 0.0), (1.0, 0.0), (1.0, 1.0), (0.25, 1.0)]);
        match uncovered(0.0, 1.0, 0.0, 1.0, &[cover]) {
            Uncovered::Part { vertices, count, ratio, free } => {
                assert!((ratio - 0.25).abs() < 1e-12 && (free - 0.25).abs() < 1e-12);
                let (cx, cy) = centroid(&vertices[..count]);
                assert!((cx - 0.125).abs() < 1e-12 && (cy - 0.5).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
        // Untouched, or wholly covered: the whole rectangle.
        assert_eq!(uncovered(0.0, 0.2, 0.0, 1.0, &[cover]), Uncovered::Whole);
        assert_eq!(uncovered(0.3, 0.9, 0.0, 1.0, &[cover]), Uncovered::Whole);
        assert!((free_share(0.0, 1.0, 0.0, 1.0, &[cover]) - 0.25).abs() < 1e-12);
        assert!(is_covered(0.5, 0.5, &[cover]) && !is_covered(0.2, 0.5, &[cover]));
        // Two covers from either side: the strip between them.
        let other = counter_clockwise([(-1.0, 0.0), (0.1, 0.0), (0.1, 1.0), (-1.0, 1.0)]);
        match uncovered(0.0, 1.0, 0.0, 1.0, &[cover, other]) {
            Uncovered::Part { vertices, count, ratio, free } => {
                assert!((ratio - 0.15).abs() < 1e-12 && (free - 0.15).abs() < 1e-12);
                let (cx, _) = centroid(&vertices[..count]);
                assert!((cx - 0.175).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
        // A cover's corner inside: the larger side beyond one of its edges, of a free
        // part that is not convex.
        let corner = counter_clockwise([(0.5, 0.75), (2.0, 0.75), (2.0, 2.0), (0.5, 2.0)]);
        match uncovered(0.0, 1.0, 0.0, 1.0, &[corner]) {
            Uncovered::Part { ratio, free, .. } => {
                assert!((ratio - 0.75).abs() < 1e-12 && (free - 0.875).abs() < 1e-12)
            }
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_rectangle_a_covers_corner_takes_a_corner_of_sends_its_light_from_the_whole_l() {
        // The unit square less its upper right quarter: the L of six vertices, area 3/4
        // (the convex cut keeps half of the square).
        let corner = counter_clockwise([(0.5, 0.5), (2.0, 0.5), (2.0, 2.0), (0.5, 2.0)]);
        match uncovered_exact(0.0, 1.0, 0.0, 1.0, &[corner]) {
            Uncovered::Part { vertices, count, ratio, free } => {
                assert_eq!(count, 6);
                assert!((ratio - 0.75).abs() < 1e-12 && (free - 0.75).abs() < 1e-12);
                assert!((signed_area(&vertices[..count]) - 0.75).abs() < 1e-12, "counter-clockwise");
                let (cs, ct) = centroid(&vertices[..count]);
                assert!((cs - 5.0 / 12.0).abs() < 1e-12 && (ct - 5.0 / 12.0).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
        // Rotated, its corner inside: still the whole free part.
        let diamond = counter_clockwise([(0.6, 0.2), (1.4, 0.6), (1.0, 1.4), (0.2, 1.0)]);
        let free = free_share(0.0, 1.0, 0.0, 1.0, &[diamond]);
        match uncovered_exact(0.0, 1.0, 0.0, 1.0, &[diamond]) {
            Uncovered::Part { vertices, count, ratio, .. } => {
                assert!((ratio - free).abs() < 1e-12 && (area(&vertices[..count]) - free).abs() < 1e-12);
            }
            other => panic!("{other:?}"),
        }
        // An edge across: the same cut as `uncovered`.
        let edge = counter_clockwise([(0.25, 0.0), (1.0, 0.0), (1.0, 1.0), (0.25, 1.0)]);
        assert_eq!(uncovered_exact(0.0, 1.0, 0.0, 1.0, &[edge]), uncovered(0.0, 1.0, 0.0, 1.0, &[edge]));
    }

    #[test]
    fn the_free_part_around_a_covers_corner_comes_in_pieces_off_each_of_its_edges() {
        // The unit square less its upper right quarter: an L of area 3/4, whose pieces'
        // shares and area-weighted centroid must be the L's (5/12 each way).
        let corner = counter_clockwise([(0.5, 0.5), (2.0, 0.5), (2.0, 2.0), (0.5, 2.0)]);
        let rooks = [(-0.375, -0.125), (-0.125, 0.375), (0.125, -0.375), (0.375, 0.125)];
        let (pieces, n) = free_pieces(0.0, 1.0, 0.0, 1.0, &[corner], &rooks);
        assert_eq!(n, 2);
        let shares: f64 = pieces[..n].iter().map(|p| p.share).sum();
        let cs: f64 = pieces[..n].iter().map(|p| p.centroid.0 * p.share).sum();
        let ct: f64 = pieces[..n].iter().map(|p| p.centroid.1 * p.share).sum();
        assert!((shares - 1.0).abs() < 1e-12 && (cs - 5.0 / 12.0).abs() < 1e-12 && (ct - 5.0 / 12.0).abs() < 1e-12);
        for piece in &pieces[..n] {
            assert!(!is_covered(piece.centroid.0, piece.centroid.1, &[corner]));
            // Each piece's rays leave from inside it, spread over it: four distinct points.
            for (k, &(s, t)) in piece.origins.iter().enumerate() {
                assert!(!is_covered(s, t, &[corner]) && (0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t));
                assert!(piece.origins[..k].iter().all(|&o| o != (s, t)));
            }
        }
        // An edge across: one piece, the free strip, its origins the pattern over it.
        let edge = counter_clockwise([(0.25, 0.0), (1.0, 0.0), (1.0, 1.0), (0.25, 1.0)]);
        let (pieces, n) = free_pieces(0.0, 1.0, 0.0, 1.0, &[edge], &rooks);
        assert_eq!(n, 1);
        assert!((pieces[0].centroid.0 - 0.125).abs() < 1e-12 && (pieces[0].centroid.1 - 0.5).abs() < 1e-12);
        assert!((pieces[0].share - 1.0).abs() < 1e-12);
        for (&(s, t), (a, b)) in pieces[0].origins.iter().zip(rooks) {
            assert!((s - (0.125 + 0.25 * a)).abs() < 1e-12 && (t - (0.5 + b)).abs() < 1e-12);
        }
        // A slot between two covers: the strip between them.
        let other = counter_clockwise([(-1.0, 0.0), (0.1, 0.0), (0.1, 1.0), (-1.0, 1.0)]);
        let (pieces, n) = free_pieces(0.0, 1.0, 0.0, 1.0, &[edge, other], &rooks);
        assert_eq!(n, 1);
        assert!((pieces[0].centroid.0 - 0.175).abs() < 1e-12);
        // Wholly covered: none.
        assert_eq!(free_pieces(0.3, 0.9, 0.0, 1.0, &[edge], &rooks).1, 0);
    }
}
