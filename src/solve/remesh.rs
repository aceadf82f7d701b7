//! Moving a solve in progress onto a refined mesh of the same plan (`Mesh::from_plan`):
//! the patches stay, some with their elements split. Unrefined elements keep their
//! light; the new elements re-gather the light every patch has shot so far (its
//! radiosity less its unshot, per element), so they hold what they would have had if
//! they had existed from the start, and the converged answer does not depend on when
//! they were made. What the old elements shot stays shot: a new element's unshot light
//! is its re-gathered radiosity less its parent's shot light.

use glam::DVec3;

use super::schedule::Channels;
use super::solver::Solver;
use super::tuning::NEAR;
use crate::mesh::Mesh;
use crate::scene::Scene;

/// One element of the new mesh: its index and receiver, and its parent's in the old.
struct Link {
    element: usize,
    receiver: usize,
    old_element: usize,
    old_receiver: usize,
}

impl Solver<'_> {
    /// This solve's state moved onto `mesh`, a refinement of its own (planned) mesh: the
    /// same plan patches, each at its level or higher.
    pub(super) fn remesh<'n>(&self, scene: &Scene, mesh: &'n Mesh) -> Solver<'n> {
        let old = self.mesh;
        let old_receivers = self.receiver_radiosity();
        let mut new = Solver::new(scene, mesh);
        new.relaxation = self.relaxation;
        let start = new.receiver_radiosity.clone();
        // Per new element: the light its parent has shot; which pieces hold refined patches.
        let mut shot = Channels::zeros(mesh.element_count());
        let mut refined_piece = vec![false; mesh.surfaces.len()];
        let mut refined_patches = Vec::new();
        let mut kept_patches = Vec::new();
        for_each_patch(old, mesh, |old_patch, patch, links| {
            let sm = &mesh.surfaces[mesh.patch_surface[patch] as usize];
            let refined = sm.piece.level > old.surfaces[old.patch_surface[old_patch] as usize].piece.level;
            for link in &links {
                let value = old_receivers[link.old_receiver] - self.element_unshot.get(link.old_element);
                set(&mut shot, link.element, value);
            }
            if refined {
                refined_piece[mesh.patch_surface[patch] as usize] = true;
                refined_patches.push((patch, links));
            } else {
                kept_patches.push((old_patch, patch, links));
            }
        });
        if !refined_patches.is_empty() {
            new.receiver_radiosity = Channels::zeros(mesh.receiver_count());
            new.only = Some(refined_piece);
            let mut n = 0;
            for from in 0..mesh.patch_count() {
                if patch_has_light(mesh, from, &shot) {
                    n += 1;
                    new.receiver_updates += new.regather(from, &shot);
                }
            }
            if std::env::var_os("GNRAD_ADAPT_DEBUG").is_some() {
                eprintln!("  regathered from {n} patches");
            }
            new.only = None;
        }
        let gathered = std::mem::take(&mut new.receiver_radiosity);
        new.receiver_radiosity = start;
        for (old_patch, patch, links) in kept_patches {
            for link in links {
                set(&mut new.receiver_radiosity, link.receiver, old_receivers[link.old_receiver]);
                set(&mut new.element_unshot, link.element, self.element_unshot.get(link.old_element));
            }
            new.radiosity[patch] = self.radiosity[old_patch];
            new.unshot[patch] = self.unshot[old_patch];
            new.patch_power[patch] = self.patch_power[old_patch];
        }
        for (patch, links) in refined_patches {
            let (mut radiosity, mut unshot, mut size) = (DVec3::ZERO, DVec3::ZERO, 0.0);
            for link in &links {
                let b = new.receiver_radiosity.get(link.receiver) + gathered.get(link.receiver);
                let u = b - shot.get(link.element);
                set(&mut new.receiver_radiosity, link.receiver, b);
                set(&mut new.element_unshot, link.element, u);
                (radiosity, unshot, size) = (radiosity + b, unshot + u, size + u.abs().element_sum());
            }
            let n = links.len() as f64;
            new.radiosity[patch] = radiosity / n;
            new.unshot[patch] = unshot / n;
            new.patch_power[patch] = size / n * mesh.patch_area[patch];
        }
        new.shots = self.shots;
        new.receiver_updates += self.receiver_updates;
        new.find_next();
        new
    }

    /// Sends patch `from`'s `values` (per element) once to the receiving surfaces, as a
    /// shot does, leaving every unshot light as it is. Returns the receivers updated.
    pub(super) fn regather(&mut self, from: usize, values: &Channels) -> u64 {
        let covers = &self.surfaces[self.mesh.patch_surface[from] as usize].covers;
        self.shooter.prepare(self.mesh, from, covers, values, self.shadow_rays, 1.0);
        self.shooter.near = NEAR;
        self.receive(from, false)
    }
}

fn set(c: &mut Channels, k: usize, v: DVec3) {
    (c.r[k], c.g[k], c.b[k]) = (v.x, v.y, v.z);
}

/// Whether patch `p`'s elements have any light in `values`.
fn patch_has_light(mesh: &Mesh, p: usize, values: &Channels) -> bool {
    let sm = &mesh.surfaces[mesh.patch_surface[p] as usize];
    let first = sm.patch_first_element(p - sm.first_patch as usize);
    let count = (sm.elements[0] * sm.elements[1]) as usize;
    (first..first + count).any(|e| values.get(e) != DVec3::ZERO)
}

/// Calls `f(old patch, new patch, links)` for every plan patch of two planned meshes of one
/// plan, the links giving each new element of the patch its parent in the old mesh.
fn for_each_patch(old: &Mesh, new: &Mesh, mut f: impl FnMut(usize, usize, Vec<Link>)) {
    let Some(plan) = &new.plan else { return };
    for (s, &[pu, pv]) in plan.patches.iter().enumerate() {
        for j in 0..pv {
            for i in 0..pu {
                let (op, (oi, oj)) = old.piece_patch(s, i, j);
                let (np, (ni, nj)) = new.piece_patch(s, i, j);
                let (osm, nsm) = (&old.surfaces[op], &new.surfaces[np]);
                let shift = nsm.piece.level - osm.piece.level;
                let ([om, on], [nm, nn]) = (osm.elements, nsm.elements);
                let old_first = osm.patch_first_element((oj * osm.u + oi) as usize);
                let new_first = nsm.patch_first_element((nj * nsm.u + ni) as usize);
                let mut links = Vec::with_capacity((nm * nn) as usize);
                for b in 0..nn {
                    for a in 0..nm {
                        let (pa, pb) = (a >> shift, b >> shift);
                        links.push(Link {
                            element: new_first + (b * nm + a) as usize,
                            receiver: nsm.receiver(ni * nm + a, nj * nn + b),
                            old_element: old_first + (pb * om + pa) as usize,
                            old_receiver: osm.receiver(oi * om + pa, oj * on + pb),
                        });
                    }
                }
                f(
                    osm.first_patch as usize + (oj * osm.u + oi) as usize,
                    nsm.first_patch as usize + (nj * nsm.u + ni) as usize,
                    links,
                );
            }
        }
    }
}
