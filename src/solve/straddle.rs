//! Elements that a cover's edge crosses (a block standing on part of a floor element):
//! each takes light on its free share only, piece by piece of its free part, and with
//! vertex receivers each vertex counts by the free share it stands for.

use super::contact;
use super::kernel::LANES;
use super::schedule::Band;
use super::tile::Tile;
use super::visibility;
use crate::mesh::SurfaceMesh;

/// An element-centre receiver whose element a cover's edge crosses: it gets light on its
/// free share only, piece by piece of its free part.
#[derive(Clone, Copy, Debug)]
pub(super) struct Straddle {
    /// Its receiver within the surface (row * columns + column).
    pub(super) receiver: u32,
    /// The share of its element no cover takes.
    pub(super) free: f64,
    /// The convex pieces of its free part, in the surface's (s, t) (`contact::free_pieces`):
    /// each takes its form factors at its centroid and sees the shooter from its own ray
    /// origins, and counts by its share, so an L's arm in a shadow does not borrow the
    /// light of the arm beside a lit face.
    pub(super) pieces: [contact::Piece; contact::FREE_PIECES],
    pub(super) piece_count: u8,
}

/// `pieces_of` for a receiver that straddles no cover's edge.
pub(super) const NO_STRADDLE: u32 = u32::MAX;

/// The straddling receivers of a surface of element centres (`covers` in its (s, t)), for
/// shots of `rays` ray targets.
pub(super) fn straddles(sm: &SurfaceMesh, covers: &[contact::Quad2], rays: u8) -> Vec<Straddle> {
    let mut out = Vec::new();
    if covers.is_empty() || !sm.has_elements || sm.vertex_receivers {
        return out;
    }
    let (cols, rows) = sm.element_grid();
    let (w, h) = (1.0 / f64::from(cols), 1.0 / f64::from(rows));
    let k = usize::from(rays.clamp(1, 4));
    let offsets = visibility::origin_offsets(k);
    let samples = &offsets[..k];
    for ((i, j), free) in free_shares(sm, covers) {
        if free <= 1e-9 || free >= 1.0 - 1e-9 {
            continue;
        }
        let (s0, t0) = (f64::from(i) * w, f64::from(j) * h);
        let (mut pieces, mut piece_count) = contact::free_pieces(s0, s0 + w, t0, t0 + h, covers, samples);
        if piece_count == 0 {
            // Next to nothing free, but some: the part beyond one edge.
            let free_point = match contact::uncovered(s0, s0 + w, t0, t0 + h, covers) {
                contact::Uncovered::Part { vertices, count, .. } => contact::centroid(&vertices[..count]),
                contact::Uncovered::Whole => (sm.receiver_s(i), sm.receiver_t(j)),
            };
            pieces[0] = contact::Piece { centroid: free_point, share: 1.0, origins: [free_point; 4] };
            piece_count = 1;
        }
        let receiver = sm.receiver(i, j) as u32 - sm.first_receiver;
        out.push(Straddle { receiver, free, pieces, piece_count: piece_count as u8 });
    }
    // In receiver order: a band finds a tile's straddles by searching for its rows.
    out.sort_unstable_by_key(|st| st.receiver);
    out
}

/// Per element (in element order) of a surface of vertex receivers that covers lie on,
/// the weights of its vertices (i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1): its free
/// share spread over its uncovered vertices. An element a block's edge crosses is shot
/// from its free part at its radiosity over that share (`Shooter::prepare`), so its
/// vertices must not give it more light than its free share takes: the plain mean of
/// free vertices would make a sliver shine far brighter than its light and can make the
/// solve diverge. Empty if nothing lies on the surface.
pub(super) fn corner_weights(sm: &SurfaceMesh, covers: &[contact::Quad2]) -> Vec<[f64; 4]> {
    if covers.is_empty() || !sm.has_elements || !sm.vertex_receivers {
        return Vec::new();
    }
    free_shares(sm, covers)
        .map(|((i, j), free)| {
            let corners = [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)]
                .map(|(i, j)| !contact::is_covered(sm.receiver_s(i), sm.receiver_t(j), covers));
            let open = corners.iter().filter(|&&c| c).count();
            if open == 0 || free >= 1.0 - 1e-9 {
                [0.25 * free.min(1.0); 4]
            } else {
                corners.map(|c| if c { free / open as f64 } else { 0.0 })
            }
        })
        .collect()
}

/// A surface's elements in element order (patch by patch, row by row within a patch):
/// each one's (i, j) in the element grid and the share of it no cover takes.
pub(super) fn free_shares<'a>(
    sm: &'a SurfaceMesh,
    covers: &'a [contact::Quad2],
) -> impl Iterator<Item = ((u32, u32), f64)> + 'a {
    let (cols, rows) = sm.element_grid();
    let (w, h) = (1.0 / f64::from(cols), 1.0 / f64::from(rows));
    let [m, n] = sm.elements;
    (0..sm.v)
        .flat_map(move |pj| {
            (0..sm.u).flat_map(move |pi| (0..n).flat_map(move |b| (0..m).map(move |a| (pi * m + a, pj * n + b))))
        })
        .map(move |(i, j)| {
            let (s0, t0) = (f64::from(i) * w, f64::from(j) * h);
            ((i, j), contact::free_share(s0, s0 + w, t0, t0 + h, covers))
        })
}

/// For the receivers of `tile` whose cells a cover's edge crosses (`straddles`, of the
/// grid being shot: elements, or a coarse shot's quarters): which straddle each is, into
/// `pieces_of`. Whether there were any.
#[inline(always)]
pub(super) fn tile_straddles(
    straddles: &[Straddle],
    band: &Band,
    tile: &Tile,
    cols: u32,
    pieces_of: &mut [[u32; LANES]; LANES],
) -> bool {
    let mut any = false;
    for (r, row) in pieces_of.iter_mut().enumerate().take(band.rows as usize) {
        let first = (band.row0 + r as u32) * cols + tile.col0;
        let from = straddles.partition_point(|x| x.receiver < first);
        for (k, st) in straddles[from..].iter().take_while(|x| x.receiver < first + tile.ncol).enumerate() {
            row[(st.receiver - first) as usize] = (from + k) as u32;
            any = true;
        }
    }
    any
}
