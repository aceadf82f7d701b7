//! The binned SAH build of a BVH: the flattened depth-first node array over the
//! primitives' padded boxes.

use glam::DVec3;

use super::{Node, STACK};
use crate::geom::Aabb;

/// Leaves at most this size are always accepted.
pub(super) const MAX_LEAF: usize = 4;
/// Up to this many primitives a leaf is made when the SAH says splitting
/// does not pay.
const MAX_SAH_LEAF: usize = 8;
/// SAH cost of one node traversal relative to one primitive test.
const TRAVERSAL_COST: f64 = 1.0;
/// Bins of the SAH split search along an axis.
const BINS: usize = 16;
/// From this depth on, nodes split at the object median, which halves the
/// count each level: SAH alone can build arbitrarily deep trees on skewed
/// input (e.g. exponentially spaced primitives).
const MEDIAN_DEPTH: usize = 32;

/// The state of a build: the primitives' padded boxes and their centres, the primitive
/// order being partitioned into leaves, and the nodes made so far.
pub(super) struct Builder<'a> {
    pub(super) bounds: &'a [Aabb],
    pub(super) centroids: &'a [DVec3],
    pub(super) order: Vec<usize>,
    pub(super) nodes: Vec<Node>,
}

impl Builder<'_> {
    /// Builds the subtree over `order[start..end]` (non-empty) and returns
    /// its node index. Recursion depth is bounded by `STACK`.
    pub(super) fn build(&mut self, start: usize, end: usize, depth: usize) -> usize {
        let index = self.nodes.len();
        let items = &self.order[start..end];
        let bounds = items.iter().fold(Aabb::EMPTY, |b, &i| b.union(self.bounds[i]));
        let count = end - start;
        self.nodes.push(Node { bounds, start, count });
        if count <= MAX_LEAF || depth + 1 >= STACK {
            return index;
        }
        let centroid_bounds = items.iter().fold(Aabb::EMPTY, |b, &i| b.grow(self.centroids[i]));
        let extent = centroid_bounds.extent();
        let axis = if extent.x >= extent.y && extent.x >= extent.z {
            0
        } else if extent.y >= extent.z {
            1
        } else {
            2
        };
        let mid = if depth >= MEDIAN_DEPTH || extent[axis] <= 0.0 {
            self.median_split(start, end, axis)
        } else {
            match self.sah_split(start, end, axis, &centroid_bounds, &bounds) {
                Some(mid) => mid,
                None if count <= MAX_SAH_LEAF => return index,
                None => self.median_split(start, end, axis),
            }
        };
        self.build(start, mid, depth + 1);
        let right = self.build(mid, end, depth + 1);
        self.nodes[index].start = right;
        self.nodes[index].count = 0;
        index
    }

    /// Partitions at the object median along `axis`; always splits in two
    /// non-empty halves, whatever the centroids.
    fn median_split(&mut self, start: usize, end: usize, axis: usize) -> usize {
        let mid = start + (end - start) / 2;
        let centroids = self.centroids;
        self.order[start..end]
            .select_nth_unstable_by(mid - start, |&a, &b| centroids[a][axis].total_cmp(&centroids[b][axis]));
        mid
    }

    /// Binned SAH split along `axis` (whose centroid extent is > 0).
    /// Partitions `order[start..end]` and returns the split point, or `None`
    /// if no split beats a leaf.
    fn sah_split(
        &mut self,
        start: usize,
        end: usize,
        axis: usize,
        centroid_bounds: &Aabb,
        node_bounds: &Aabb,
    ) -> Option<usize> {
        let lo = centroid_bounds.min[axis];
        let scale = BINS as f64 / (centroid_bounds.max[axis] - lo);
        let centroids = self.centroids;
        // The smallest centroid lands in bin 0 and the largest in the last,
        // so every candidate split has both sides non-empty.
        let bin_of = |i: usize| (((centroids[i][axis] - lo) * scale) as usize).min(BINS - 1);
        let mut bin_bounds = [Aabb::EMPTY; BINS];
        let mut bin_count = [0usize; BINS];
        for &i in &self.order[start..end] {
            let b = bin_of(i);
            bin_bounds[b] = bin_bounds[b].union(self.bounds[i]);
            bin_count[b] += 1;
        }
        // right_cost[k]: SAH term of bins k.. (for splits before bin k).
        let mut right_cost = [0.0f64; BINS];
        let (mut acc, mut n) = (Aabb::EMPTY, 0usize);
        for k in (1..BINS).rev() {
            acc = acc.union(bin_bounds[k]);
            n += bin_count[k];
            right_cost[k] = acc.surface_area() * n as f64;
        }
        let (mut acc, mut n) = (Aabb::EMPTY, 0usize);
        let (mut split, mut cost) = (0, f64::INFINITY);
        for k in 1..BINS {
            acc = acc.union(bin_bounds[k - 1]);
            n += bin_count[k - 1];
            let c = acc.surface_area() * n as f64 + right_cost[k];
            if c < cost {
                (split, cost) = (k, c);
            }
        }
        if split == 0 {
            return None;
        }
        // Costs are unnormalised (times the node's area) so that a flat node
        // (area 0) does not divide by zero.
        let area = node_bounds.surface_area();
        let leaf_cost = (end - start) as f64 * area;
        if TRAVERSAL_COST * area + cost >= leaf_cost && end - start <= MAX_SAH_LEAF {
            return None;
        }
        let (mut i, mut j) = (start, end);
        while i < j {
            if bin_of(self.order[i]) < split {
                i += 1;
            } else {
                j -= 1;
                self.order.swap(i, j);
            }
        }
        (i > start && i < end).then_some(i)
    }
}
