//! Moving a solve in progress onto a refined mesh of the same plan (`Mesh::from_plan`):
//! the patches stay, some with their elements split. Unrefined elements keep their
//! light; the new elements re-gather the light every patch has shot so far (its
//! radiosity less its unshot, per element), so they hold what they would have had if
//! they had existed from the start, and the converged answer does not depend on when
//! they were made. What the old elements shot stays shot: a new element's unshot light
//! is its re-gathered radiosity less its parent's shot light.

use glam::DVec3;

use super::schedule::Channels;
use super::solver::{ShooterPlace, Solver};
use super::triangles::prepare_triangle_shooter;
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

/// What a solve keeps of its old mesh while it moves: per receiver its radiosity, per
/// element its unshot light, per patch its state.
struct Old<'m> {
    mesh: &'m Mesh,
    receivers: Vec<DVec3>,
    element_unshot: Channels,
    radiosity: Vec<DVec3>,
    unshot: Vec<DVec3>,
    power: Vec<f64>,
    relaxation: f64,
    shots: u64,
    receiver_updates: u64,
}

impl<'m> Solver<'m> {
    /// This solve's state moved onto `mesh`, a refinement of its own (planned) mesh: the
    /// same plan patches, each at its level or higher. The old state is dropped before
    /// the new is built, but for what the move reads (two values a receiver), so the
    /// peak stays near one solver's.
    pub(super) fn remesh<'n>(self, scene: &Scene, mesh: &'n Mesh) -> Solver<'n> {
        let old = Old {
            mesh: self.mesh,
            receivers: self.receiver_radiosity(),
            element_unshot: self.element_unshot,
            radiosity: self.radiosity,
            unshot: self.unshot,
            power: self.patch_power,
            relaxation: self.relaxation,
            shots: self.shots,
            receiver_updates: self.receiver_updates,
        };
        let triangles = self.triangles;
        let mut new = Solver::new(scene, mesh);
        new.relaxation = old.relaxation;
        // Refined triangles' elements start with their parents' light.
        new.triangles = triangles.moved(&old.mesh.triangles, &mesh.triangles);
        // Each refined patch's elements start at their emission (kept), then take what
        // they re-gather; meanwhile their unshot light holds their parent's shot light,
        // which every patch re-gathers from.
        let mut refined_piece = vec![false; mesh.surfaces.len()];
        let mut refined = Vec::new();
        let mut kept = Vec::new();
        for_each_patch(old.mesh, mesh, |old_patch, patch, links| {
            let piece = mesh.patch_surface[patch] as usize;
            for link in &links {
                let shot = old.receivers[link.old_receiver] - old.element_unshot.get(link.old_element);
                set(&mut new.element_unshot, link.element, shot);
            }
            if mesh.surfaces[piece].piece.level
                > old.mesh.surfaces[old.mesh.patch_surface[old_patch] as usize].piece.level
            {
                refined_piece[piece] = true;
                let start: Vec<DVec3> = links.iter().map(|l| new.receiver_radiosity.get(l.receiver)).collect();
                refined.push((patch, links, start));
            } else {
                kept.push((old_patch, patch, links));
            }
        });
        if !refined.is_empty() {
            for (_, links, _) in &refined {
                for link in links {
                    set(&mut new.receiver_radiosity, link.receiver, DVec3::ZERO);
                }
            }
            new.only = Some(refined_piece);
            for from in 0..mesh.patch_count() {
                if patch_has_light(mesh, from, &new.element_unshot) {
                    new.receiver_updates += new.regather(from);
                }
            }
            let tris = &mesh.triangles;
            let shot_light: Vec<DVec3> = new
                .triangles
                .element_radiosity
                .iter()
                .zip(&new.triangles.element_unshot)
                .map(|(b, u)| *b - *u)
                .collect();
            let shot_patches = tris.patch_means(&shot_light);
            for g in 0..tris.group_count() {
                if let [t] = *tris.group(g) {
                    if shot_light[tris.elements(t as usize)].iter().any(|v| *v != DVec3::ZERO) {
                        new.receiver_updates += new.regather_triangle(t as usize, &shot_light);
                    }
                } else {
                    new.receiver_updates += new.regather_group(g, &shot_patches);
                }
            }
            new.only = None;
        }
        for (old_patch, patch, links) in kept {
            for link in links {
                set(&mut new.receiver_radiosity, link.receiver, old.receivers[link.old_receiver]);
                set(&mut new.element_unshot, link.element, old.element_unshot.get(link.old_element));
            }
            new.radiosity[patch] = old.radiosity[old_patch];
            new.unshot[patch] = old.unshot[old_patch];
            new.patch_power[patch] = old.power[old_patch];
        }
        for (patch, links, start) in refined {
            let (mut radiosity, mut unshot, mut size) = (DVec3::ZERO, DVec3::ZERO, 0.0);
            for (link, start) in links.iter().zip(start) {
                let b = start + new.receiver_radiosity.get(link.receiver);
                let u = b - new.element_unshot.get(link.element);
                set(&mut new.receiver_radiosity, link.receiver, b);
                set(&mut new.element_unshot, link.element, u);
                (radiosity, unshot, size) = (radiosity + b, unshot + u, size + u.abs().element_sum());
            }
            let n = links.len() as f64;
            new.radiosity[patch] = radiosity / n;
            new.unshot[patch] = unshot / n;
            new.patch_power[patch] = size / n * mesh.patch_area[patch];
        }
        new.shots = old.shots;
        new.receiver_updates += old.receiver_updates + new.regather_direct(&old.mesh.triangles);
        new.find_next();
        new
    }

    /// Sends patch `from`'s element values (what `element_unshot` holds while the solve
    /// moves: the light each has shot) once to the receiving surfaces (`self.only`): only
    /// their receivers take the light. Returns the receivers updated.
    fn regather(&mut self, from: usize) -> u64 {
        let covers = &self.surfaces[self.mesh.patch_surface[from] as usize].covers;
        self.shooter.prepare(self.mesh, from, covers, &self.element_unshot, self.shadow_rays, 1.0);
        self.shooter.near = NEAR;
        self.receive(&ShooterPlace::patch(self.mesh, from), false)
    }

    /// As `regather` for triangle patch `t`, whose elements have shot `shot_light`.
    fn regather_triangle(&mut self, t: usize, shot_light: &[DVec3]) -> u64 {
        let tris = &self.mesh.triangles;
        prepare_triangle_shooter(&mut self.shooter, tris, shot_light, t, self.shadow_rays, 1.0);
        self.shooter.near = NEAR;
        match ShooterPlace::triangle(&self.mesh.triangles, t) {
            Some(place) => self.receive(&place, false),
            None => 0,
        }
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
