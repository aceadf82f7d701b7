//! How the triangle patches shoot and receive together: small patches in groups of a few
//! neighbours (a group shoots whole), and a binary tree over the groups (a shot walks it
//! from the root, so a receiving region far from the shooter is weighed, and most often
//! passed over, whole). Both are cut by the median of the centroids along the longest
//! side of their box, so a group is compact and a node's groups are a run of indices.

use glam::DVec3;

use super::triangles::{direction_class, Triangles};
use crate::geom::Aabb;

/// Most patches a group holds, and a group of emitting patches (which shoot element by
/// element, so fewer shots of direct light matter more than their rays).
pub const GROUP_PATCHES: usize = 8;
pub const EMITTER_GROUP_PATCHES: usize = 256;

/// A node of the tree over the groups: its box and groups `first..end`; a node of more
/// than one group has two children (`children`), each half of its groups.
#[derive(Clone, Copy, Debug)]
pub struct GroupNode {
    pub bounds: Aabb,
    pub first: u32,
    pub end: u32,
    pub children: Option<[u32; 2]>,
}

impl Triangles {
    /// Groups the patches: with a `cell` size, every patch at least half a cell long
    /// alone, the others in groups of at most `GROUP_PATCHES` neighbours (of
    /// `EMITTER_GROUP_PATCHES` where they emit: emitting patches group only with
    /// emitting ones) whose box is at most a cell long; with none, every patch alone (the
    /// user's mesh: each triangle shoots). Then builds the tree over the groups.
    pub fn make_groups(&mut self, cell: Option<f64>, emits: &dyn Fn(usize) -> bool) {
        let n = self.patch_count();
        let centroid = |p: usize| (self.corners[p][0] + self.corners[p][1] + self.corners[p][2]) / 3.0;
        let mut small: [Vec<Item>; 2] = [Vec::with_capacity(n), Vec::new()];
        let mut groups: Vec<Vec<u32>> = Vec::new();
        for p in 0..n {
            match cell {
                Some(c) if c > 0.0 && self.patch_size(p) < 0.5 * c => {
                    small[usize::from(emits(p))].push((centroid(p), p as u32));
                }
                _ => groups.push(vec![p as u32]),
            }
        }
        for (most, small) in [GROUP_PATCHES, EMITTER_GROUP_PATCHES].into_iter().zip(&mut small) {
            let Some(c) = cell else { break };
            let mut leaves = Vec::new();
            split(small, &mut leaves, &|items: &[Item]| {
                items.len() <= most && {
                    let b = items
                        .iter()
                        .fold(Aabb::EMPTY, |b, &(_, p)| self.corners[p as usize].iter().fold(b, |b, &x| b.grow(x)));
                    b.extent().max_element() <= c
                }
            });
            groups.extend(leaves.into_iter().map(|items| items.into_iter().map(|(_, p)| p).collect()));
        }
        // The tree orders the groups: each node's groups are a run.
        let boxes: Vec<Aabb> = groups
            .iter()
            .map(|g| g.iter().fold(Aabb::EMPTY, |b, &p| self.corners[p as usize].iter().fold(b, |b, &x| b.grow(x))))
            .collect();
        let mut items: Vec<Item> = boxes.iter().enumerate().map(|(g, b)| (b.centroid(), g as u32)).collect();
        let mut order = Vec::with_capacity(groups.len());
        split(&mut items, &mut order, &|items: &[Item]| items.len() <= 1);
        let order: Vec<u32> = order.into_iter().flatten().map(|(_, g)| g).collect();

        self.group_start = vec![0];
        self.group_patches = Vec::with_capacity(n);
        self.group_bounds = Vec::with_capacity(order.len());
        self.group_size = Vec::with_capacity(order.len());
        self.patch_group = vec![0; n];
        for (g, &old) in order.iter().enumerate() {
            for &p in &groups[old as usize] {
                self.patch_group[p as usize] = g as u32;
                self.group_patches.push(p);
            }
            self.group_start.push(self.group_patches.len() as u32);
            let b = boxes[old as usize];
            self.group_bounds.push(b);
            self.group_size.push(b.extent().max_element());
        }
        self.patch_class = self.normal.iter().map(|&n| direction_class(n)).collect();
        self.nodes.clear();
        if !order.is_empty() {
            build_nodes(&mut self.nodes, &self.group_bounds, 0, order.len() as u32);
        }
    }

    pub fn group_count(&self) -> usize {
        self.group_start.len().saturating_sub(1)
    }

    /// Group `g`'s patches.
    pub fn group(&self, g: usize) -> &[u32] {
        &self.group_patches[self.group_start[g] as usize..self.group_start[g + 1] as usize]
    }

    /// The tree over the groups, its root first (empty without triangles).
    pub fn group_nodes(&self) -> &[GroupNode] {
        &self.nodes
    }
}

/// A patch or a group to sort into runs: its centroid and index.
type Item = (DVec3, u32);

/// Cuts `items` at the median of their points along the longest side of their box until
/// `done` takes a run, and appends the runs to `out` in order.
fn split(items: &mut [Item], out: &mut Vec<Vec<Item>>, done: &dyn Fn(&[Item]) -> bool) {
    if items.is_empty() {
        return;
    }
    if items.len() == 1 || done(items) {
        out.push(items.to_vec());
        return;
    }
    let b = items.iter().fold(Aabb::EMPTY, |b, &(x, _)| b.grow(x));
    let e = b.extent();
    let axis = if e.x >= e.y && e.x >= e.z {
        0
    } else if e.y >= e.z {
        1
    } else {
        2
    };
    let mid = items.len() / 2;
    items.select_nth_unstable_by(mid, |a, b| a.0[axis].total_cmp(&b.0[axis]).then(a.1.cmp(&b.1)));
    let (left, right) = items.split_at_mut(mid);
    split(left, out, done);
    split(right, out, done);
}

/// Appends the node over groups `first..end` (and its subtree) to `nodes`; returns its index.
fn build_nodes(nodes: &mut Vec<GroupNode>, bounds: &[Aabb], first: u32, end: u32) -> u32 {
    let index = nodes.len() as u32;
    let b = bounds[first as usize..end as usize].iter().fold(Aabb::EMPTY, |b, x| b.union(*x));
    nodes.push(GroupNode { bounds: b, first, end, children: None });
    if end - first > 1 {
        let mid = first + (end - first) / 2;
        let left = build_nodes(nodes, bounds, first, mid);
        let right = build_nodes(nodes, bounds, mid, end);
        nodes[index as usize].children = Some([left, right]);
    }
    index
}
