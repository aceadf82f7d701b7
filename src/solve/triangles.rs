//! The triangle patches' part of a solve (`mesh::Triangles`): their light, the shooter a
//! triangle patch makes (a quadtree of its midpoint split, so the parallelograms'
//! receiving steps take it as they take a patch of elements), and the shot onto their
//! elements from any shooter. The shot walks the tree over the groups from its root,
//! skipping what lies behind a flat shooter and, on large meshes, playing Russian
//! roulette on what could get little of its flux or lies out of its sight (`reached`);
//! each reached element gets the exact form factor at its centroid to the shooter's
//! polygons (the whole shooter where it is far for its size), times the share of rays to
//! the shooter's targets nothing blocks.

use glam::DVec3;
use rayon::prelude::*;

use super::draws::{uniform, Draws, Stream};
use super::formfactor::point_to_polygon;
use super::shooter::{Block, Shooter};
use super::tuning::{FLUX_MARGIN, MAX_LEVEL, NEAR, OCCLUDED_KEEP, SCOUT_HITS, SCOUT_RAYS};
use super::visibility::{self, Occluders};
use crate::geom::{Aabb, Ray};
use crate::mesh::triangles::{barycentric, elements_of, holding, index_at, longest_edge, sub_triangle};
use crate::mesh::{Mesh, Triangles};
use crate::scene::Scene;

/// The light of the triangle patches and elements.
#[derive(Clone, Debug, Default)]
pub(super) struct TriangleLight {
    /// Per patch: reflectance and emission (its material's), radiosity and unshot
    /// radiosity (its elements' means) and unshot power (area x |unshot| over channels).
    pub(super) reflect: Vec<DVec3>,
    pub(super) emission: Vec<DVec3>,
    pub(super) radiosity: Vec<DVec3>,
    pub(super) unshot: Vec<DVec3>,
    pub(super) power: Vec<f64>,
    /// Per element: radiosity and unshot radiosity.
    pub(super) element_radiosity: Vec<DVec3>,
    pub(super) element_unshot: Vec<DVec3>,
    /// Per group: its patches' unshot power (a group shoots whole), and whether it has
    /// emitted light not yet shot (which it shoots element by element, not in a sweep).
    pub(super) group_power: Vec<f64>,
    pub(super) emission_unshot: Vec<bool>,
}

impl TriangleLight {
    pub(super) fn new(scene: &Scene, tris: &Triangles) -> TriangleLight {
        let material = |p: usize| &scene.materials[tris.material[tris.patch_mesh[p] as usize] as usize];
        let n = tris.patch_count();
        let reflect: Vec<DVec3> = (0..n).map(|p| material(p).reflect).collect();
        let emission: Vec<DVec3> = (0..n).map(|p| material(p).emission).collect();
        let power = (0..n).map(|p| emission[p].abs().element_sum() * tris.area[p]).collect();
        let element_radiosity: Vec<DVec3> = tris.element_patch.iter().map(|&p| emission[p as usize]).collect();
        let mut light = TriangleLight {
            group_power: Vec::new(),
            emission_unshot: (0..tris.group_count())
                .map(|g| tris.group(g).iter().any(|&p| emission[p as usize].max_element() > 0.0))
                .collect(),
            radiosity: emission.clone(),
            unshot: emission.clone(),
            power,
            element_unshot: element_radiosity.clone(),
            element_radiosity,
            reflect,
            emission,
        };
        light.update_group_power(tris);
        light
    }

    /// Sum over patches and channels of E x A.
    pub(super) fn emitted_power(&self, tris: &Triangles) -> f64 {
        self.emission.iter().zip(&tris.area).map(|(e, a)| e.element_sum() * a).sum()
    }

    /// After group `g` shot its unshot light, `relaxation` times that of each patch that
    /// reflects light: what it keeps (overshot).
    pub(super) fn shot(&mut self, tris: &Triangles, g: usize, relaxation: f64) {
        for &p in tris.group(g) {
            let p = p as usize;
            let omega = if self.reflect[p].max_element() > 0.0 { relaxation } else { 1.0 };
            for u in &mut self.element_unshot[tris.elements(p)] {
                *u *= 1.0 - omega;
            }
            self.unshot[p] *= 1.0 - omega;
            self.power[p] *= (1.0 - omega).abs();
        }
        self.group_power[g] = tris.group(g).iter().map(|&p| self.power[p as usize]).sum();
        self.emission_unshot[g] = false;
    }

    /// This light moved from triangles `old` onto `new`, the same patches split as deep
    /// or deeper: an element of a deeper patch starts with the radiosity and unshot
    /// radiosity of the old element holding its centroid (the same light on the same
    /// area); the patches' means and the groups' powers follow.
    pub(super) fn moved(mut self, old: &Triangles, new: &Triangles) -> TriangleLight {
        if new.element_count() == old.element_count() {
            return self;
        }
        let mut radiosity = Vec::with_capacity(new.element_count());
        let mut unshot = Vec::with_capacity(new.element_count());
        for p in 0..new.patch_count() {
            let (from, to) = (old.level[p], new.level[p]);
            let first = old.first_element[p] as usize;
            for k in 0..elements_of(to) {
                let parent = first + if from == to { k } else { holding(&new.corners[p], from, to, k) };
                radiosity.push(self.element_radiosity[parent]);
                unshot.push(self.element_unshot[parent]);
            }
        }
        (self.element_radiosity, self.element_unshot) = (radiosity, unshot);
        for p in 0..new.patch_count() {
            self.refresh_patch(new, p);
        }
        self.update_group_power(new);
        self
    }

    /// Patch `p`'s radiosity, unshot radiosity and unshot power from its elements'.
    pub(super) fn refresh_patch(&mut self, tris: &Triangles, p: usize) {
        let range = tris.elements(p);
        let n = range.len() as f64;
        self.radiosity[p] = self.element_radiosity[range.clone()].iter().copied().sum::<DVec3>() / n;
        self.unshot[p] = self.element_unshot[range.clone()].iter().copied().sum::<DVec3>() / n;
        self.power[p] =
            self.element_unshot[range].iter().map(|u| u.abs().element_sum()).sum::<f64>() / n * tris.area[p];
    }

    /// Every group's unshot power from its patches'.
    pub(super) fn update_group_power(&mut self, tris: &Triangles) {
        let power = &self.power;
        (0..tris.group_count())
            .into_par_iter()
            .with_min_len(64)
            .map(|g| tris.group(g).iter().map(|&p| power[p as usize]).sum())
            .collect_into_vec(&mut self.group_power);
    }
}

/// Fills `shot` for triangle patch `p` sending `omega` times `element_unshot` (per
/// element; the unshot light, or while a solve moves onto a refined mesh the light shot
/// so far): its blocks level by level down its midpoint
/// split (level l: its 4^l sub-triangles, each sending `omega` times the mean unshot
/// radiosity of its elements), and one ray target (its centroid) or, for 4 rays and a
/// split patch, the centroids of its four halves-of-edges triangles.
pub(super) fn prepare_triangle_shooter(
    shot: &mut Shooter,
    tris: &Triangles,
    element_unshot: &[DVec3],
    p: usize,
    rays: u8,
    omega: f64,
) {
    let c = tris.corners[p];
    let level = usize::from(tris.level[p]).min(MAX_LEVEL);
    let first = tris.first_element[p] as usize;
    // Per level, per block: the sum of its elements' unshot radiosity.
    let mut sums: Vec<Vec<DVec3>> = (0..=level).map(|l| vec![DVec3::ZERO; elements_of(l as u8)]).collect();
    for e in 0..elements_of(level as u8) {
        let s = sub_triangle(&c, level as u8, e);
        let (u, v) = barycentric(&c, (s[0] + s[1] + s[2]) / 3.0);
        for (l, sum) in sums.iter_mut().enumerate() {
            sum[index_at(l as u8, u, v)] += element_unshot[first + e];
        }
    }
    shot.blocks.clear();
    shot.levels = level + 1;
    let strata = rays >= 4 && level >= 1;
    for (l, sum) in sums.iter().enumerate() {
        shot.level_start[l] = shot.blocks.len();
        let per_block = (elements_of(level as u8) / elements_of(l as u8)) as f64;
        let mut size: f64 = 0.0;
        for (k, total) in sum.iter().enumerate() {
            let s = sub_triangle(&c, l as u8, k);
            let center = (s[0] + s[1] + s[2]) / 3.0;
            let (u, v) = barycentric(&c, center);
            let edge = longest_edge(&s);
            size = size.max(edge);
            shot.blocks.push(Block {
                shape: [s[0], s[1], s[2], s[2], s[2], s[2]],
                shape_len: 3,
                power: *total / per_block * omega,
                stratum: if strata { index_at(1, u, v) as u8 } else { 0 },
                level: l as u8,
                bounds: Aabb::from_points(&s),
                size: edge,
                children: [0; 4],
                child_count: 0,
                center,
                area: tris.area[p] / elements_of(l as u8) as f64,
            });
            if l > 0 {
                let parent = shot.level_start[l - 1] + index_at(l as u8 - 1, u, v);
                let child = (shot.blocks.len() - 1) as u16;
                let up = &mut shot.blocks[parent];
                up.children[usize::from(up.child_count)] = child;
                up.child_count += 1;
            }
        }
        shot.level_size[l] = size;
    }
    shot.level_start[shot.levels] = shot.blocks.len();
    shot.center = (c[0] + c[1] + c[2]) / 3.0;
    shot.bounds = Aabb::from_points(&c);
    if strata {
        let level1 = shot.level_start[1];
        for q in 0..4 {
            shot.samples[q] = shot.blocks[level1 + q].center;
        }
        (shot.weights, shot.sample_count) = (visibility::equal_weights(4), 4);
    } else {
        (shot.samples, shot.weights, shot.sample_count) = ([shot.center; 4], visibility::equal_weights(1), 1);
    }
    shot.weighted = false;
    shot.covered = false;
    shot.passes = tris.patch_group.get(p).copied();
}

/// A polygon of light, as the triangle elements see a shot.
#[derive(Clone, Copy, Debug)]
pub(super) struct Emitter {
    pub(super) shape: [DVec3; 6],
    pub(super) len: u8,
    pub(super) normal: DVec3,
    /// What it sends: radiosity (times the relaxation factor).
    pub(super) power: DVec3,
}

impl Emitter {
    pub(super) fn of_block(b: &Block, normal: DVec3) -> Emitter {
        Emitter { shape: b.shape, len: b.shape_len, normal, power: b.power }
    }

    fn shape(&self) -> &[DVec3] {
        &self.shape[..usize::from(self.len)]
    }
}

/// What a shot sends, as the triangle elements see it.
pub(super) struct Source<'a> {
    /// What a receiver at least `NEAR` times `size` from `center` sees (the shooter
    /// whole), and what a nearer one sees.
    pub(super) far: &'a [Emitter],
    pub(super) near: &'a [Emitter],
    /// Whether a near receiver traces a ray to each near emitter's centroid on its own
    /// (a group's patches, which may hide one another) instead of to the shared targets.
    pub(super) near_apart: bool,
    pub(super) center: DVec3,
    pub(super) size: f64,
    pub(super) bounds: Aabb,
    /// Where its rays aim, and each target's weight.
    pub(super) targets: &'a [DVec3],
    pub(super) weights: &'a [f64],
    /// The triangle group shooting: its triangles do not block the rays to the targets
    /// (a cluster shoots from points among them).
    pub(super) group: Option<usize>,
    /// The parallelogram surface shooting: its rays' far end is on it.
    pub(super) surface: Option<usize>,
    /// A point and the front normal of the plane the shooter lies in, if it is flat:
    /// receivers wholly behind it get nothing.
    pub(super) plane: Option<(DVec3, DVec3)>,
}

impl Source<'_> {
    /// The flux it sends (over channels, by size).
    pub(super) fn flux(&self) -> f64 {
        self.far.iter().map(|b| b.power.abs().element_sum() * polygon_area(b.shape())).sum()
    }
}

/// Russian roulette on the tree over the groups (`Triangles::group_nodes`): a node that
/// can get at most less than `quantum` of the shot's flux (by its box's solid angle
/// from the shooter's box) is passed over, but with probability bound / quantum, when
/// it takes quantum / bound times its light. The expected light is the exact one; a shot
/// costs about its flux over `quantum`, not the scene's size. A quantum of 0 plays none.
#[derive(Clone, Copy, Debug)]
pub(super) struct Roulette {
    pub(super) quantum: f64,
    /// The shot's seed: the draws are a hash of it and the node (any thread count draws alike).
    pub(super) seed: u64,
}

/// The shot of `source` onto the triangle elements: adds each element's increment to
/// its radiosity and unshot radiosity and updates its patch's means and power and its
/// group's power. Returns the elements that got light.
pub(super) fn receive(
    mesh: &Mesh,
    occluders: &Occluders,
    light: &mut TriangleLight,
    source: &Source,
    rays: u8,
    scale: f64,
    roulette: Roulette,
) -> u64 {
    let tris = &mesh.triangles;
    let flux = source.flux();
    if tris.group_nodes().is_empty() || flux.is_nan() || flux <= 0.0 {
        return 0;
    }
    let ctx = Ctx { mesh, occluders, light, source, rays, scale };
    let reached = ctx.reached(flux, roulette);
    // Per reached group, its elements' irradiance (times the roulette's weight).
    let irradiance: Vec<Vec<DVec3>> = reached
        .par_iter()
        .map(|&(g, w, _)| {
            let mut out = Vec::new();
            for &p in tris.group(g as usize) {
                out.extend(tris.elements(p as usize).map(|e| w * ctx.element_irradiance(e)));
            }
            out
        })
        .collect();
    // A shot cannot put more flux on the triangles than it sends. Point samples at the
    // elements' centroids overrate it by a few percent on coarse meshes (and keep
    // B = E / (1 - rho) in closed rooms), so only an overrating past `FLUX_MARGIN`, which
    // a shot's light would grow by from receiver to receiver, is scaled down to it.
    let sent: DVec3 = source.far.iter().map(|b| b.power * polygon_area(b.shape())).sum();
    // (Counted where no roulette played: a kept node's weighted light is a draw, which
    // would often pass the margin and bias the shot down if scaled.)
    let mut received = DVec3::ZERO;
    for (&(g, ..), irr) in reached.iter().zip(&irradiance).filter(|((.., played), _)| !played) {
        let areas =
            tris.group(g as usize).iter().flat_map(|&p| tris.elements(p as usize).map(|e| tris.element_area(e)));
        received += irr.iter().zip(areas).map(|(i, a)| *i * a).sum::<DVec3>();
    }
    let scale_down = DVec3::from_array(std::array::from_fn(|c| {
        if received[c] * sent[c] > 0.0 && received[c].abs() > FLUX_MARGIN * sent[c].abs() {
            FLUX_MARGIN * sent[c] / received[c]
        } else {
            1.0
        }
    }));
    let mut updated = 0;
    for (&(g, ..), irr) in reached.iter().zip(&irradiance) {
        if irr.iter().all(|i| *i == DVec3::ZERO) {
            continue;
        }
        let mut k = 0;
        for &p in tris.group(g as usize) {
            let p = p as usize;
            let reflect = light.reflect[p] * scale_down;
            for e in tris.elements(p) {
                let increment = reflect * irr[k];
                light.element_radiosity[e] += increment;
                light.element_unshot[e] += increment;
                k += 1;
            }
            light.refresh_patch(tris, p);
            updated += tris.elements(p).len() as u64;
        }
        light.group_power[g as usize] = tris.group(g as usize).iter().map(|&p| light.power[p as usize]).sum();
    }
    updated
}

/// The irradiance `source` sends to each element of `elements` (its centroid, normal and
/// corners), every one evaluated (no roulette): for re-gathering onto refined elements.
pub(super) fn irradiance_at(
    mesh: &Mesh,
    occluders: &Occluders,
    light: &TriangleLight,
    source: &Source,
    (rays, scale): (u8, f64),
    elements: &[(DVec3, DVec3, [DVec3; 3])],
) -> Vec<DVec3> {
    let ctx = Ctx { mesh, occluders, light, source, rays, scale };
    elements.par_iter().with_min_len(64).map(|(x, n, c)| ctx.irradiance_at(*x, *n, c)).collect()
}

/// What every group and element of a shot reads.
struct Ctx<'a> {
    mesh: &'a Mesh,
    occluders: &'a Occluders,
    light: &'a TriangleLight,
    source: &'a Source<'a>,
    rays: u8,
    scale: f64,
}

impl Ctx<'_> {
    /// The groups the shot reaches, the weight of each (1, or more where the roulette let
    /// a node through) and whether a roulette played on its path, from the root of the
    /// tree down: a node wholly behind the shooter's plane is skipped, one that can get
    /// less than the quantum plays.
    fn reached(&self, flux: f64, roulette: Roulette) -> Vec<(u32, f64, bool)> {
        let nodes = self.mesh.triangles.group_nodes();
        let scouted = (roulette.quantum > 0.0).then(|| self.scout(roulette.seed));
        let seen = scouted.as_deref();
        let mut out = Vec::new();
        // Each node with its weight and whether an ancestor was kept as hidden (the rule
        // plays once a path, so weights do not grow by its inverse at every level).
        let mut stack = vec![(0u32, 1.0f64, false, false)];
        while let Some((k, w, hidden, played)) = stack.pop() {
            let node = &nodes[k as usize];
            if self.source.plane.is_some_and(|(x, n)| behind(&node.bounds, x, n)) {
                continue;
            }
            let bound = w * flux_bound(flux, &self.source.bounds, &node.bounds);
            let (w, played) = if roulette.quantum > 0.0 && bound < roulette.quantum {
                if uniform(roulette.seed, Stream::Roulette, u64::from(k)) * roulette.quantum >= bound {
                    continue;
                }
                (w * roulette.quantum / bound, true)
            } else {
                (w, played)
            };
            // A node none of the shot's scouting rays hit, though `SCOUT_HITS` of them
            // would have were it in full sight, is most likely hidden (behind walls): it
            // is played for too, at `OCCLUDED_KEEP`.
            let (w, hidden) = match seen {
                Some(seen) if !hidden && seen[node.end as usize] == seen[node.first as usize] => {
                    let expected = SCOUT_RAYS as f64 * flux_bound(1.0, &self.source.bounds, &node.bounds);
                    if expected < SCOUT_HITS {
                        (w, false)
                    } else if uniform(roulette.seed, Stream::Hidden, u64::from(k)) < OCCLUDED_KEEP {
                        (w / OCCLUDED_KEEP, true)
                    } else {
                        continue;
                    }
                }
                _ => (w, hidden),
            };
            match node.children {
                Some([a, b]) => {
                    stack.push((b, w, hidden, played || hidden));
                    stack.push((a, w, hidden, played || hidden));
                }
                None => out.push((node.first, w, played || hidden)),
            }
        }
        out
    }

    /// `SCOUT_RAYS` rays from the shooter as it emits (a point of an emitter, the
    /// emitters by flux, a cosine-distributed direction) to the first triangle they hit:
    /// per group g, how many groups before it were hit (`seen[g]`, g up to the count),
    /// so a node's groups were hit if `seen[end] > seen[first]`.
    fn scout(&self, seed: u64) -> Vec<u32> {
        let (tris, source) = (&self.mesh.triangles, self.source);
        let emitters = if source.near_apart { source.near } else { source.far };
        let flux: Vec<f64> = emitters.iter().map(|b| b.power.abs().element_sum() * polygon_area(b.shape())).collect();
        let total: f64 = flux.iter().sum();
        let mut hit = vec![false; tris.group_count()];
        if total > 0.0 {
            let groups: Vec<u32> = (0..SCOUT_RAYS)
                .into_par_iter()
                .with_min_len(256)
                .filter_map(|r| {
                    let mut rng = Draws::new(seed, Stream::Scout, u64::from(r));
                    let mut pick = rng.next() * total;
                    let b = emitters.iter().zip(&flux).find(|(_, f)| {
                        pick -= **f;
                        pick < 0.0
                    });
                    let b = b.map_or(&emitters[emitters.len() - 1], |(b, _)| b);
                    let origin =
                        polygon_point(b.shape(), rng.next(), rng.next(), rng.next()) + b.normal * (1e-7 * self.scale);
                    let ray = Ray::new(origin, cosine_direction(b.normal, rng.next(), rng.next()));
                    let wall =
                        self.occluders.bvh().nearest(&ray, 0.0, f64::INFINITY).map_or(f64::INFINITY, |(_, h)| h.t);
                    tris.nearest(&ray, 0.0, wall).map(|(q, ..)| tris.patch_group[q])
                })
                .collect();
            for g in groups {
                hit[g as usize] = true;
            }
        }
        let mut seen = Vec::with_capacity(hit.len() + 1);
        seen.push(0);
        for h in hit {
            seen.push(seen[seen.len() - 1] + u32::from(h));
        }
        seen
    }

    /// The irradiance element `e` gets from the shot (none if it reflects nothing), its
    /// rays leaving its centroid.
    fn element_irradiance(&self, e: usize) -> DVec3 {
        let tris = &self.mesh.triangles;
        let p = tris.element_patch[e] as usize;
        if self.light.reflect[p].max_element() <= 0.0 {
            return DVec3::ZERO;
        }
        self.irradiance_at(tris.element_center[e], tris.normal[p], &tris.element_corners(e))
    }

    /// The irradiance the shot sends to an element at `x` facing `n` with `corners`.
    fn irradiance_at(&self, x: DVec3, n: DVec3, corners: &[DVec3; 3]) -> DVec3 {
        let size = longest_edge(corners);
        let source = self.source;
        let far = (x - source.center).length() >= NEAR * source.size;
        let emitters = if far { source.far } else { source.near };
        let origin = x + n * (1e-7 * self.scale);
        let mut gathered = DVec3::ZERO;
        if !far && source.near_apart {
            for b in emitters {
                if b.power != DVec3::ZERO {
                    let f = element_form_factor(x, n, corners, size, b);
                    if f > 0.0 && (self.rays == 0 || self.clear(origin, centroid(b.shape()), None)) {
                        gathered += b.power * f;
                    }
                }
            }
            return gathered;
        }
        for b in emitters {
            if b.power != DVec3::ZERO {
                gathered += b.power * element_form_factor(x, n, corners, size, b);
            }
        }
        if gathered == DVec3::ZERO || self.rays == 0 {
            return gathered;
        }
        gathered * self.unblocked(origin)
    }

    /// The weighted share of rays from `origin` to the shot's targets that no surface and
    /// no triangle (but the shooting group's) blocks.
    fn unblocked(&self, origin: DVec3) -> f64 {
        let source = self.source;
        let total: f64 = source.weights.iter().sum();
        let mut clear = 0.0;
        for (q, &target) in source.targets.iter().enumerate() {
            let w = if total > 0.0 { source.weights[q] } else { 1.0 / source.targets.len() as f64 };
            if self.clear(origin, target, source.group) {
                clear += w;
            }
        }
        clear
    }

    /// Whether nothing blocks the segment from `origin` to `target`: no surface but the
    /// shooting one, no triangle but group `passes`'s. For a group of several patches
    /// (whose squares' centres lie among them) the triangles are tested only up to where
    /// the segment enters the group's box: inside it the group's own triangles, which it
    /// passes, are where the slow part of the trace would be.
    fn clear(&self, origin: DVec3, target: DVec3, passes: Option<usize>) -> bool {
        let source = self.source;
        let tris = &self.mesh.triangles;
        let ray = Ray::new(origin, target - origin);
        let skip_surface = |k: usize| Some(k) == source.surface;
        if self.occluders.bvh().any_hit(&ray, visibility::T_EPS, 1.0 - visibility::T_EPS, skip_surface).is_some() {
            return false;
        }
        let end = match passes {
            Some(g) if tris.group(g).len() > 1 => entry(&ray, &tris.group_bounds[g]).unwrap_or(1.0),
            _ => 1.0,
        };
        !tris.blocks_until(&ray, end, |p| Some(tris.patch_group[p] as usize) == passes)
    }
}

/// Where `ray` (t in [0, 1]) enters box `b`: 0 if it starts inside, `None` if it misses.
fn entry(ray: &Ray, b: &Aabb) -> Option<f64> {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for a in 0..3 {
        let (o, d) = (ray.origin[a], ray.dir[a]);
        if d.abs() < f64::MIN_POSITIVE {
            if o < b.min[a] || o > b.max[a] {
                return None;
            }
            continue;
        }
        let (t0, t1) = ((b.min[a] - o) / d, (b.max[a] - o) / d);
        lo = lo.max(t0.min(t1));
        hi = hi.min(t0.max(t1));
    }
    (lo <= hi).then_some(lo)
}

/// The form factor from an element (centroid `x`, normal `n`, `corners`, longest edge
/// `size`) to emitter `b`: at the centroid, or where the centroid is within a tenth of
/// the element's size of the emitter's plane, the mean over its 16 sub-triangles'
/// centroids (two faces a gap apart would each see the other whole at their centroids,
/// whatever their split, and make light).
fn element_form_factor(x: DVec3, n: DVec3, corners: &[DVec3; 3], size: f64, b: &Emitter) -> f64 {
    let shape = b.shape();
    if (x - shape[0]).dot(b.normal).abs() >= 0.1 * size {
        return form_factor(x, n, shape, b.normal);
    }
    let sum: f64 = (0..16)
        .map(|k| {
            let s = sub_triangle(corners, 2, k);
            form_factor((s[0] + s[1] + s[2]) / 3.0, n, shape, b.normal)
        })
        .sum();
    sum / 16.0
}

/// An upper bound of the flux a shooter in box `from` sending `flux` puts on anything in
/// box `to`: a diffuse emitter's intensity is at most its flux over pi in any direction,
/// and the box subtends at most its largest projected area over the squared distance.
pub(super) fn flux_bound(flux: f64, from: &Aabb, to: &Aabb) -> f64 {
    let d = from.distance(to);
    let e = to.extent();
    let projected = DVec3::new(e.y * e.z, e.x * e.z, e.x * e.y).length();
    if d <= 0.0 {
        return flux;
    }
    flux * (projected / (std::f64::consts::PI * d * d)).min(1.0)
}

/// Whether box `b` lies wholly behind the plane through `x` facing `n`.
fn behind(b: &Aabb, x: DVec3, n: DVec3) -> bool {
    // The box's corner furthest along n.
    let far = DVec3::select(n.cmpge(DVec3::ZERO), b.max, b.min);
    (far - x).dot(n) <= 0.0
}

/// A uniform point of convex polygon `poly` from three uniform numbers (a fan
/// triangle by area, then a point of it).
fn polygon_point(poly: &[DVec3], r0: f64, r1: f64, r2: f64) -> DVec3 {
    let area = |k: usize| 0.5 * (poly[k] - poly[0]).cross(poly[k + 1] - poly[0]).length();
    let total = polygon_area(poly);
    let mut pick = r0 * total;
    let mut k = 1;
    while k + 2 < poly.len() && pick >= area(k) {
        pick -= area(k);
        k += 1;
    }
    triangle_point(&[poly[0], poly[k], poly[k + 1]], r1, r2)
}

/// A uniform point of triangle `c` from two uniform numbers.
pub(super) fn triangle_point(c: &[DVec3; 3], r1: f64, r2: f64) -> DVec3 {
    let s = r1.sqrt();
    c[0] * (1.0 - s) + c[1] * (s * (1.0 - r2)) + c[2] * (s * r2)
}

/// A cosine-distributed direction about unit normal `n` from two uniform numbers.
pub(super) fn cosine_direction(n: DVec3, r1: f64, r2: f64) -> DVec3 {
    let (t1, t2) = n.any_orthonormal_pair();
    let phi = std::f64::consts::TAU * r1;
    let (sin, cos) = (r2.sqrt(), (1.0 - r2).sqrt());
    t1 * (sin * phi.cos()) + t2 * (sin * phi.sin()) + n * cos
}

fn centroid(poly: &[DVec3]) -> DVec3 {
    poly.iter().copied().sum::<DVec3>() / poly.len() as f64
}

fn polygon_area(poly: &[DVec3]) -> f64 {
    (1..poly.len().saturating_sub(1)).map(|k| 0.5 * (poly[k] - poly[0]).cross(poly[k + 1] - poly[0]).length()).sum()
}

/// The form factor from a differential area to a convex polygon of any size (split into
/// a fan where it has more vertices than `point_to_polygon` takes).
fn form_factor(x: DVec3, n: DVec3, poly: &[DVec3], normal: DVec3) -> f64 {
    if poly.len() <= 4 {
        return point_to_polygon(x, n, poly, normal);
    }
    (1..poly.len() - 1).map(|k| point_to_polygon(x, n, &[poly[0], poly[k], poly[k + 1]], normal)).sum()
}
