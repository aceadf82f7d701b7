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
        let light = &self.triangles;
        // The shooting elements, each with its rays.
        let mut shooters: Vec<(u32, u32)> = Vec::new();
        for g in 0..tris.group_count() {
            if light.group_power[g] <= 0.0 || light.emission_unshot[g] {
                continue;
            }
            for &p in tris.group(g) {
                for e in tris.elements(p as usize) {
                    let power = light.element_unshot[e].abs().element_sum() * tris.element_area(e);
                    if power > 0.0 {
                        shooters.push((e as u32, (power / quantum).ceil().clamp(1.0, 1e6) as u32));
                    }
                }
            }
        }
        let seed = self.shots;
        let scale = self.scale;
        let occluders = &self.occluders;
        let hits: Vec<Vec<(u32, DVec3)>> = shooters
            .par_chunks(256)
            .map(|chunk| {
                let mut out = Vec::new();
                for &(e, n) in chunk {
                    let e = e as usize;
                    let p = tris.element_patch[e] as usize;
                    let normal = tris.normal[p];
                    let flux = light.element_unshot[e] * tris.element_area(e) / f64::from(n);
                    let corners = tris.element_corners(e);
                    let (t1, t2) = normal.any_orthonormal_pair();
                    let mut rng = Rng::new(seed, e as u64);
                    for _ in 0..n {
                        let origin = uniform_point(&corners, rng.next(), rng.next()) + normal * (1e-7 * scale);
                        let (r1, r2) = (rng.next(), rng.next());
                        let phi = std::f64::consts::TAU * r1;
                        let (sin, cos) = (r2.sqrt(), (1.0 - r2).sqrt());
                        let dir = t1 * (sin * phi.cos()) + t2 * (sin * phi.sin()) + normal * cos;
                        let ray = Ray::new(origin, dir);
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
        let light = &mut self.triangles;
        let mut touched: Vec<u32> = Vec::with_capacity(shooters.len());
        for &(e, _) in &shooters {
            light.element_unshot[e as usize] = DVec3::ZERO;
            touched.push(tris.element_patch[e as usize]);
        }
        let mut updated = 0;
        for &(e, flux) in hits.iter().flatten() {
            let e = e as usize;
            let p = tris.element_patch[e] as usize;
            let increment = light.reflect[p] * flux / tris.element_area(e);
            light.element_radiosity[e] += increment;
            light.element_unshot[e] += increment;
            touched.push(p as u32);
            updated += 1;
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

/// A uniform point of triangle `c` from two uniform numbers.
fn uniform_point(c: &[glam::DVec3; 3], r1: f64, r2: f64) -> DVec3 {
    let s = r1.sqrt();
    c[0] * (1.0 - s) + c[1] * (s * (1.0 - r2)) + c[2] * (s * r2)
}

/// SplitMix64, seeded by the sweep and the shooting element, so any thread draws alike.
struct Rng(u64);

impl Rng {
    fn new(seed: u64, key: u64) -> Rng {
        Rng(seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) ^ key.wrapping_mul(0xD1B5_4A32_D192_ED03))
    }

    /// A uniform number in [0, 1).
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}
