//! A stochastic sweep: every triangle element with unshot reflected light shoots it at
//! once, as rays (the stochastic ray method of Neumann, Feda, Kopp and Purgathofer 1994;
//! stochastic Jacobi iteration in Bekaert's terms). An element sends at least one ray,
//! and one for each `quantum` of its flux, from a uniform point of it in a
//! cosine-distributed direction; each ray carries an equal share of the element's flux
//! to the first thing it hits, whose element (a triangle's, or a parallelogram surface's)
//! takes its reflectance times that flux over its area. Flux is conserved exactly (what no element gets has left the scene, or hit
//! a face from behind), and a sweep costs rays in proportion to the flux it shoots, not
//! shots times receivers: it is how the reflected light of large meshes is solved.
//! Light from emitters is still shot element by element (`receive`), with shadow rays.

use glam::DVec3;
use rayon::prelude::*;

use super::draws::{Draws, Stream};
use super::schedule::Channels;
use super::solver::Solver;
use super::triangles::{cosine_direction, triangle_point};
use crate::geom::Ray;
use crate::mesh::Mesh;

impl Solver<'_> {
    /// Whether reflected light on the triangles is shot in sweeps: with at least
    /// `LARGE_MESH` triangle elements, and not while the solve moves onto a refined mesh
    /// (whose re-gathering is deterministic).
    pub(super) fn sweeps(&self) -> bool {
        self.mesh.triangles.element_count() >= super::tuning::LARGE_MESH
            && self.emitted_power > 0.0
            && self.only.is_none()
    }

    /// One sweep of the unshot light of every triangle group that has shot its emitted
    /// light. Returns the elements that got light.
    pub(super) fn sweep(&mut self) -> u64 {
        let mesh = self.mesh;
        let tris = &mesh.triangles;
        let quantum = self.roulette().quantum;
        debug_assert!(quantum > 0.0, "sweeps are for large meshes");
        let mut parallelogram = Landings {
            reflect: &self.reflect,
            element_unshot: &mut self.element_unshot,
            receivers: &mut self.receiver_radiosity,
            radiosity: &mut self.radiosity,
            unshot: &mut self.unshot,
        };
        let mut touched_patches: Vec<u32> = Vec::new();
        // The shooting elements, each with its rays and the flux a ray carries; their
        // unshot light is taken before any lands (a Jacobi step).
        let light = &mut self.triangles;
        let mut shooters: Vec<(u32, u32, DVec3)> = Vec::new();
        let mut touched: Vec<u32> = Vec::new();
        for g in 0..tris.group_count() {
            if light.group_power[g] <= 0.0 || light.emission_unshot[g] {
                continue;
            }
            for &p in tris.group(g) {
                for e in tris.elements(p as usize) {
                    let flux = light.element_unshot[e] * tris.element_area(e);
                    let power = flux.abs().element_sum();
                    if power > 0.0 {
                        let rays = (power / quantum).ceil().clamp(1.0, 1e6) as u32;
                        shooters.push((e as u32, rays, flux / f64::from(rays)));
                        light.element_unshot[e] = DVec3::ZERO;
                    }
                }
                touched.push(p);
            }
        }
        let (seed, scale, occluders) = (self.shots, self.scale, &self.occluders);
        let mut updated = 0;
        // In batches of about `BATCH_RAYS` rays, so the hits in memory stay few.
        let mut start = 0;
        while start < shooters.len() {
            let (mut end, mut rays) = (start, 0u64);
            while end < shooters.len() && rays < BATCH_RAYS {
                rays += u64::from(shooters[end].1);
                end += 1;
            }
            let hits: Vec<Vec<(Landing, DVec3)>> = shooters[start..end]
                .par_chunks(64)
                .map(|chunk| {
                    let mut out = Vec::new();
                    for &(e, n, flux) in chunk {
                        let e = e as usize;
                        let normal = tris.normal[tris.element_patch[e] as usize];
                        let corners = tris.element_corners(e);
                        let mut rng = Draws::new(seed, Stream::Sweep, e as u64);
                        for _ in 0..n {
                            let (r1, r2) = (rng.next(), rng.next());
                            let origin = triangle_point(&corners, r1, r2) + normal * (1e-7 * scale);
                            let ray = Ray::new(origin, cosine_direction(normal, rng.next(), rng.next()));
                            let wall = occluders.bvh().nearest(&ray, 0.0, f64::INFINITY);
                            let limit = wall.map_or(f64::INFINITY, |(_, h)| h.t);
                            match (tris.nearest(&ray, 0.0, limit), wall) {
                                (Some((q, _, u, v, true)), _) => {
                                    out.push((Landing::Triangle(tris.element_at(q, u, v) as u32), flux));
                                }
                                (None, Some((k, h))) if h.front => {
                                    let (i, j) = mesh.surfaces[k].element_at(h.s, h.u);
                                    out.push((Landing::Surface(k as u32, i, j), flux));
                                }
                                _ => {}
                            }
                        }
                    }
                    out
                })
                .collect();
            for &(landing, flux) in hits.iter().flatten() {
                match landing {
                    Landing::Triangle(e) => {
                        let e = e as usize;
                        let p = tris.element_patch[e] as usize;
                        let increment = light.reflect[p] * flux / tris.element_area(e);
                        light.element_radiosity[e] += increment;
                        light.element_unshot[e] += increment;
                        touched.push(p as u32);
                    }
                    Landing::Surface(k, i, j) => {
                        let p = parallelogram.land(mesh, k as usize, i, j, flux);
                        touched_patches.push(p as u32);
                    }
                }
                updated += 1;
            }
            start = end;
        }
        touched.sort_unstable();
        touched.dedup();
        let mut groups: Vec<u32> = touched.iter().map(|&p| tris.patch_group[p as usize]).collect();
        for &p in &touched {
            light.refresh_patch(tris, p as usize);
        }
        groups.sort_unstable();
        groups.dedup();
        for g in groups {
            let g = g as usize;
            light.group_power[g] = tris.group(g).iter().map(|&p| light.power[p as usize]).sum();
        }
        touched_patches.sort_unstable();
        touched_patches.dedup();
        for p in touched_patches {
            let p = p as usize;
            let sm = &mesh.surfaces[mesh.patch_surface[p] as usize];
            let first = sm.patch_first_element(p - sm.first_patch as usize);
            let count = (sm.elements[0] * sm.elements[1]) as usize;
            let size: f64 = (first..first + count).map(|e| self.element_unshot.get(e).abs().element_sum()).sum();
            self.patch_power[p] = size / count as f64 * mesh.patch_area[p];
        }
        updated
    }
}

/// Where a sweep's ray lands: a triangle element, or element (i, j) of a parallelogram
/// surface's element grid.
#[derive(Clone, Copy, Debug)]
enum Landing {
    Triangle(u32),
    Surface(u32, u32, u32),
}

/// The parallelograms' light a sweep's rays land in.
struct Landings<'a> {
    reflect: &'a [DVec3],
    element_unshot: &'a mut Channels,
    receivers: &'a mut Channels,
    radiosity: &'a mut [DVec3],
    unshot: &'a mut [DVec3],
}

impl Landings<'_> {
    /// Adds `flux` landing on element (i, j) of surface `k`: its reflected share over the
    /// element's area to the element's unshot light, to its receiver (or, with vertex
    /// receivers, to its four corners, each taking the mean of the elements around it)
    /// and to its patch's means. Returns the patch.
    fn land(&mut self, mesh: &Mesh, k: usize, i: u32, j: u32, flux: DVec3) -> usize {
        let sm = &mesh.surfaces[k];
        let [m, n] = sm.elements;
        let (columns, rows) = sm.element_grid();
        let local = (j / n * sm.u + i / m) as usize;
        let patch = sm.first_patch as usize + local;
        let element = sm.patch_first_element(local) + ((j % n) * m + i % m) as usize;
        let increment = self.reflect[patch] * flux * (f64::from(columns) * f64::from(rows) / sm.shape.area());
        add(self.element_unshot, element, increment);
        if sm.vertex_receivers {
            for (a, b) in [(i, j), (i + 1, j), (i, j + 1), (i + 1, j + 1)] {
                let around = (1 + u32::from(a > 0 && a < columns)) * (1 + u32::from(b > 0 && b < rows));
                add(self.receivers, sm.receiver(a, b), increment / f64::from(around));
            }
        } else {
            add(self.receivers, sm.receiver(i, j), increment);
        }
        let share = increment / f64::from(m * n);
        self.radiosity[patch] += share;
        self.unshot[patch] += share;
        patch
    }
}

fn add(c: &mut Channels, k: usize, v: DVec3) {
    c.r[k] += v.x;
    c.g[k] += v.y;
    c.b[k] += v.z;
}

/// Rays a sweep traces between applying their hits.
const BATCH_RAYS: u64 = 1 << 18;
