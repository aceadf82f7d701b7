//! Form factors interpolated across a tile far from the shooter, or from a block of it,
//! for its size: their ratios to the point-to-point form factor, which carries the fast
//! 1 / r^4 and cosine variation and leaves a nearly constant ratio, from eight exact ones
//! at the tile's corners and edge midpoints by the quadratic serendipity basis, at an
//! eighth of the kernel's work.

use glam::DVec3;

use super::band::ShotContext;
use super::kernel::{Polygon, LANES};
use super::receiving::Receiving;
use super::surfaces::SurfaceInfo;
use super::tile::Tile;
use super::tuning::{FAR_TILE, MAX_LEVEL, MAX_TILE_BLOCKS};
use crate::geom::Aabb;
use crate::mesh::SurfaceMesh;

/// The eight nodes (xi, eta) of the quadratic serendipity square: corners, then edge
/// midpoints.
const SERENDIPITY: [(f64, f64); LANES] =
    [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0), (0.0, -1.0), (1.0, 0.0), (0.0, 1.0), (-1.0, 0.0)];

/// A block far from a whole tile: its form factors' serendipity nodes there (ratios to
/// the point form factor of `point`).
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct InterpolatedBlock {
    pub(super) block: u16,
    pub(super) nodes: [f64; LANES],
    pub(super) point: PointShooter,
}

/// A tile's blocks when it is near the shooter: `interpolated[..n]` far from the whole
/// tile, and `refined[..m]` the ones each row refines as its own distance asks.
/// (Scratch space, made once per thread: `run_bands`.)
pub(super) struct TileBlocks {
    pub(super) interpolated: [InterpolatedBlock; MAX_TILE_BLOCKS],
    pub(super) refined: [u16; MAX_TILE_BLOCKS],
}

impl TileBlocks {
    pub(super) fn new() -> TileBlocks {
        TileBlocks { interpolated: [InterpolatedBlock::default(); MAX_TILE_BLOCKS], refined: [0; MAX_TILE_BLOCKS] }
    }
}

/// A shooting polygon as a point: its centre and normal in a receiving plane's frame, and
/// its area.
#[derive(Clone, Copy, Debug, Default)]
pub(super) struct PointShooter {
    pub(super) center: DVec3,
    pub(super) normal: DVec3,
    pub(super) area: f64,
}

/// The point-to-point form factor from receivers (x, y) of a plane (its frame's
/// coordinates) to a polygon as a point at its centre: A cos cos / (pi r^2).
#[inline(always)]
pub(super) fn point_form_factor(point: &PointShooter, x: &[f64; LANES], y: &[f64; LANES]) -> [f64; LANES] {
    let (c, n) = (point.center, point.normal);
    let k = point.area / std::f64::consts::PI;
    let mut out = [0.0; LANES];
    for l in 0..LANES {
        let (dx, dy) = (c.x - x[l], c.y - y[l]);
        let r2 = dx * dx + dy * dy + c.z * c.z;
        let cs = -(dx * n.x + dy * n.y + c.z * n.z);
        out[l] = k * c.z * cs / (r2 * r2);
    }
    out
}

/// The quadratic serendipity basis (the weight of each node of `SERENDIPITY`; exact for
/// every quadratic, and for x^2 y and x y^2) for a row of lanes at `xi[l]`, `eta`:
/// computed once a row, it serves every polygon interpolated there.
#[inline(always)]
pub(super) fn serendipity_basis(xi: &[f64; LANES], eta: f64) -> [[f64; LANES]; 8] {
    let mut basis = [[0.0; LANES]; 8];
    let (ym, yp, yy) = (1.0 - eta, 1.0 + eta, 1.0 - eta * eta);
    for (l, &xi) in xi.iter().enumerate() {
        let (xm, xp, xx) = (1.0 - xi, 1.0 + xi, 1.0 - xi * xi);
        basis[0][l] = 0.25 * xm * ym * (-xi - eta - 1.0);
        basis[1][l] = 0.25 * xp * ym * (xi - eta - 1.0);
        basis[2][l] = 0.25 * xp * yp * (xi + eta - 1.0);
        basis[3][l] = 0.25 * xm * yp * (-xi + eta - 1.0);
        basis[4][l] = 0.5 * xx * ym;
        basis[5][l] = 0.5 * xp * yy;
        basis[6][l] = 0.5 * xx * yp;
        basis[7][l] = 0.5 * xm * yy;
    }
    basis
}

/// The interpolant of node values `f` in each lane of a row, from its `basis`.
#[inline(always)]
pub(super) fn interpolate(basis: &[[f64; LANES]; 8], f: &[f64; LANES]) -> [f64; LANES] {
    let mut out = [0.0; LANES];
    for (b, &f) in basis.iter().zip(f) {
        for l in 0..LANES {
            out[l] += b[l] * f;
        }
    }
    out
}

/// Each lane's coordinate xi in [-1, 1] across a tile (of at least two columns).
#[inline(always)]
pub(super) fn tile_xi(tile: &Tile, ss: &[f64; LANES]) -> [f64; LANES] {
    let (s0, s1) = (ss[0], ss[tile.ncol.max(2) as usize - 1]);
    let mut xi = [0.0; LANES];
    for (l, v) in xi.iter_mut().enumerate() {
        *v = 2.0 * (ss[l] - s0) / (s1 - s0) - 1.0;
    }
    xi
}

/// The (s, t) span `[s0, s1, t0, t1]` of a tile's receivers (`ss`: each lane's s).
#[inline(always)]
fn receiver_span(sm: &SurfaceMesh, tile: &Tile, ss: &[f64; LANES]) -> [f64; 4] {
    let (s0, s1) = (ss[0], ss[tile.ncol as usize - 1]);
    let (t0, t1) = (sm.receiver_t(tile.row0), sm.receiver_t(tile.row0 + tile.nrow - 1));
    [s0, s1, t0, t1]
}

/// The corners of a tile's receivers' span, counter-clockwise from its first.
#[inline(always)]
fn receiver_corners(sm: &SurfaceMesh, tile: &Tile, ss: &[f64; LANES]) -> [DVec3; 4] {
    let [s0, s1, t0, t1] = receiver_span(sm, tile, ss);
    [sm.shape.point(s0, t0), sm.shape.point(s1, t0), sm.shape.point(s1, t1), sm.shape.point(s0, t1)]
}

impl ShotContext<'_> {
    /// Whether a tile is far enough from the shooter, for its size, to interpolate its
    /// form factors (and sees the shooter as one polygon): at least `FAR_TILE` times its
    /// diagonal away, and at least three receivers each way.
    #[inline(always)]
    pub(super) fn far_tile(&self, sm: &SurfaceMesh, tile: &Tile, ss: &[f64; LANES], levels: usize) -> bool {
        if tile.ncol < 3 || tile.nrow < 3 {
            return false;
        }
        let corners = receiver_corners(sm, tile, ss);
        let distance = Aabb::from_points(&corners).distance(&self.shooter.bounds);
        let diagonal = (corners[2] - corners[0]).length().max((corners[3] - corners[1]).length());
        distance >= FAR_TILE * diagonal && self.shooter.level_for(distance, levels) == 0
    }

    /// For a tile too near the shooter to see it whole: its blocks (refined from the whole
    /// patch while the tile is nearer than `near` times their size) sorted into those at
    /// least `FAR_TILE` diagonals from the tile, whose form factors it interpolates, and
    /// the rest, which each row refines as its own distance asks. Returns how many of
    /// each; `None` where the tile is too small, the shooter not wholly in front of the
    /// plane (form factors clipped) or the blocks too many.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    pub(super) fn split_blocks(
        &self,
        sm: &SurfaceMesh,
        info: &SurfaceInfo,
        tile: &Tile,
        ss: &[f64; LANES],
        rec: &Receiving,
        out: &mut TileBlocks,
    ) -> Option<(usize, usize)> {
        if tile.ncol < 3 || tile.nrow < 3 || rec.levels < 2 {
            return None;
        }
        let shooter = self.shooter;
        let corners = receiver_corners(sm, tile, ss);
        let tile_box = Aabb::from_points(&corners);
        let diagonal = (corners[2] - corners[0]).length().max((corners[3] - corners[1]).length());
        let root = &shooter.blocks[0];
        if shooter.near * root.size <= tile_box.distance(&root.bounds) {
            return None;
        }
        let mut stack = [0u16; 4 * MAX_LEVEL + 4];
        let children = usize::from(root.child_count);
        stack[..children].copy_from_slice(&root.children[..children]);
        let mut top = children;
        let (mut interpolated, mut refined) = (0, 0);
        while top > 0 {
            top -= 1;
            let b = usize::from(stack[top]);
            let block = &shooter.blocks[b];
            let distance = tile_box.distance(&block.bounds);
            let children = usize::from(block.child_count);
            let whole = shooter.near * block.size <= distance;
            // (A block none of whose children can be far enough to interpolate is left to
            // the rows: the rows far from it need none of them.)
            let hopeful = distance + 1.5 * block.size >= FAR_TILE * diagonal;
            if !whole && children > 0 && usize::from(block.level) + 1 < rec.levels && hopeful {
                stack[top..top + children].copy_from_slice(&block.children[..children]);
                top += children;
                continue;
            }
            let Some(poly) = rec.polygon(b) else { continue };
            if whole && distance >= FAR_TILE * diagonal && poly.is_whole_quad() {
                let point = PointShooter {
                    center: info.frame.local(block.center),
                    normal: rec.shooter_normal,
                    area: block.area,
                };
                if let Some(nodes) = self.tile_nodes(sm, info, tile, ss, poly, &point) {
                    *out.interpolated.get_mut(interpolated)? = InterpolatedBlock { block: b as u16, nodes, point };
                    interpolated += 1;
                    continue;
                }
            }
            *out.refined.get_mut(refined)? = b as u16;
            refined += 1;
        }
        Some((interpolated, refined))
    }

    /// The form factors to `poly` at a tile's eight serendipity nodes, as ratios to the
    /// point-to-point form factor to `point`; `None` where one is not finite and positive.
    ///
    /// Never inlined: inlined into the AVX-512 band, rustc 1.95 computes its node ratios
    /// wrong for blocks (`tests/solver.rs`, `every_element_near_a_shooter_with_elements...`
    /// catches it). Called once per tile and polygon, it costs nothing out of line.
    #[inline(never)]
    pub(super) fn tile_nodes(
        &self,
        sm: &SurfaceMesh,
        info: &SurfaceInfo,
        tile: &Tile,
        ss: &[f64; LANES],
        poly: &Polygon,
        point: &PointShooter,
    ) -> Option<[f64; LANES]> {
        let [s0, s1, t0, t1] = receiver_span(sm, tile, ss);
        let mut x = [0.0; LANES];
        let mut y = [0.0; LANES];
        for (k, (a, b)) in SERENDIPITY.iter().enumerate() {
            let s = s0 + 0.5 * (a + 1.0) * (s1 - s0);
            let t = t0 + 0.5 * (b + 1.0) * (t1 - t0);
            x[k] = s * info.sx + t * info.tx;
            y[k] = t * info.ty;
        }
        let mut f = [0.0; LANES];
        self.kernel.row(poly, &x, &y, &mut f);
        // Interpolate the ratio to the point-to-point form factor, which carries the
        // fast 1 / r^4 and cosine variation: the ratio is nearly constant.
        let point = point_form_factor(point, &x, &y);
        for (f, p) in f.iter_mut().zip(&point) {
            if !(*p > 0.0 && f.is_finite()) {
                return None;
            }
            *f /= p;
        }
        Some(f)
    }
}
