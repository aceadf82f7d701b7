//! A stochastic sweep: every triangle element with unshot reflected light shoots it at
//! once, as rays (the stochastic ray method of Neumann, Feda, Kopp and Purgathofer 1994;
//! stochastic Jacobi iteration in Bekaert's terms). An element sends at least one ray,
//! and one for each `quantum` of its flux, from a uniform point of it in a
//! cosine-distributed direction; each ray carries an equal share of the element's flux
//! to the first thing it hits, whose element takes its reflectance times that flux over
//! its area. Flux is conserved exactly (what no element gets has left the scene, or hit
//! a face from behind), and a sweep costs rays in proportion to the flux it shoots, not
//! shots times receivers: it is how the reflected light of large meshes is solved.
//! Light from emitters is still shot element by element (`receive`), so shadows from
//! lamps are exact.

use glam::DVec3;
use rayon::prelude::*;

use super::solver::Solver;
use super::triangles::{cosine_direction, SplitMix};
use crate::geom::Ray;

impl Solver<'_> {
    /// Whether reflected light on the triangles is shot in sweeps: in scenes of
    /// triangles alone, with at least `LARGE_MESH` triangle elements.
    pub(super) fn sweeps(&self) -> bool {
        self.mesh.surfaces.is_empty()
            && self.mesh.triangles.element_count() >= super::tuning::LARGE_MESH
            && self.emitted_power > 0.0
    }

    /// One sweep of the unshot light of every group that has shot its emitted light. Returns the elements that got light.
    pub(super) fn sweep(&mut self) -> u64 {
        let tris = &self.mesh.triangles;
        let quantum = self.roulette().quantum;
        debug_assert!(quantum > 0.0, "sweeps are for large meshes");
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
            let hits: Vec<Vec<(u32, DVec3)>> = shooters[start..end]
                .par_chunks(64)
                .map(|chunk| {
                    let mut out = Vec::new();
                    for &(e, n, flux) in chunk {
                        let e = e as usize;
                        let normal = tris.normal[tris.element_patch[e] as usize];
                        let corners = tris.element_corners(e);
                        let mut rng = SplitMix::new(seed, e as u64);
                        for _ in 0..n {
                            let (r1, r2) = (rng.next(), rng.next());
                            let origin = uniform_point(&corners, r1, r2) + normal * (1e-7 * scale);
                            let ray = Ray::new(origin, cosine_direction(normal, rng.next(), rng.next()));
                            let wall =
                                occluders.bvh().nearest(&ray, 0.0, f64::INFINITY).map_or(f64::INFINITY, |(_, h)| h.t);
                            if let Some((q, _, u, v, true)) = tris.nearest(&ray, 0.0, wall) {
                                out.push((tris.element_at(q, u, v) as u32, flux));
                            }
                        }
                    }
                    out
                })
                .collect();
            for &(e, flux) in hits.iter().flatten() {
                let e = e as usize;
                let p = tris.element_patch[e] as usize;
                let increment = light.reflect[p] * flux / tris.element_area(e);
                light.element_radiosity[e] += increment;
                light.element_unshot[e] += increment;
                touched.push(p as u32);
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
        updated
    }
}

/// Rays a sweep traces between applying their hits.
const BATCH_RAYS: u64 = 1 << 18;

/// A uniform point of triangle `c` from two uniform numbers.
fn uniform_point(c: &[DVec3; 3], r1: f64, r2: f64) -> DVec3 {
    let s = r1.sqrt();
    c[0] * (1.0 - s) + c[1] * (s * (1.0 - r2)) + c[2] * (s * r2)
}
