//! The triangles' part of moving a solve onto a refined mesh (`Solver::remesh`). A
//! refined triangle's new elements start with their parent's light
//! (`TriangleLight::moved`), then re-gather the direct light: for every emitter that has
//! shot its emission, the difference between what it sends to the new element and what
//! it sends to the parent, so a shadow's edge across the patch comes out at the new
//! elements' size. Reflected light stays the parent's (it varies slowly; the shots after
//! the move reach the new elements themselves).

use glam::DVec3;

use super::group_shot::{GroupLight, ShooterLight};
use super::solver::{ShooterPlace, Solver};
use super::surfaces::starting_light;
use super::triangles::{self, flux_bound, prepare_triangle_shooter, Source};
use crate::geom::Aabb;
use crate::mesh::triangles::{elements_of, holding, sub_triangle};
use crate::mesh::Triangles;

impl Solver<'_> {
    /// Re-gathers the direct light onto the triangles split deeper than in `old` (the
    /// mesh the solve moved from). Returns the elements updated.
    pub(super) fn regather_direct(&mut self, old: &Triangles) -> u64 {
        let mesh = self.mesh;
        let tris = &mesh.triangles;
        // The new elements of refined patches, and their parents.
        let (mut children, mut parents, mut index) = (Vec::new(), Vec::new(), Vec::new());
        for p in 0..tris.patch_count() {
            let (from, to) = (old.level[p], tris.level[p]);
            if to <= from || self.triangles.reflect[p].max_element() <= 0.0 {
                continue;
            }
            let c = tris.corners[p];
            for k in 0..elements_of(to) {
                let s = sub_triangle(&c, to, k);
                let up = sub_triangle(&c, from, holding(&c, from, to, k));
                children.push(((s[0] + s[1] + s[2]) / 3.0, tris.normal[p], s));
                parents.push(((up[0] + up[1] + up[2]) / 3.0, tris.normal[p], up));
                index.push(tris.first_element[p] as usize + k);
            }
        }
        if children.is_empty() {
            return 0;
        }
        let mut delta = vec![DVec3::ZERO; children.len()];
        // On large meshes an emitter re-gathers only where it could send a roulette
        // quantum or more (the parent's light stands elsewhere).
        let quantum = self.roulette().quantum;
        let boxes: Vec<Aabb> = parents.iter().map(|(_, _, c)| Aabb::from_points(c)).collect();
        let mut add = |solver: &Solver, source: &Source| {
            let flux = source.flux();
            let near: Vec<usize> =
                (0..boxes.len()).filter(|&k| flux_bound(flux, &source.bounds, &boxes[k]) >= quantum).collect();
            let pick = |all: &[(DVec3, DVec3, [DVec3; 3])]| near.iter().map(|&k| all[k]).collect::<Vec<_>>();
            let settings = (solver.shadow_rays, solver.scale);
            let (occluders, light) = (&solver.occluders, &solver.triangles);
            let now = triangles::irradiance_at(mesh, occluders, light, source, settings, &pick(&children));
            let before = triangles::irradiance_at(mesh, occluders, light, source, settings, &pick(&parents));
            for ((&k, a), b) in near.iter().zip(now).zip(before) {
                delta[k] += a - b;
            }
        };
        // The triangle emitters that have shot, sending their emission.
        let emission = &self.triangles.emission;
        let element_emission: Vec<DVec3> = tris.element_patch.iter().map(|&p| emission[p as usize]).collect();
        for g in 0..tris.group_count() {
            let patches = tris.group(g);
            let emits = patches.iter().any(|&p| emission[p as usize].max_element() > 0.0);
            if !emits || self.triangles.emission_unshot[g] {
                continue;
            }
            match (patches, ShooterPlace::triangle(tris, patches[0] as usize)) {
                ([p], Some(place)) => {
                    let (p, rays) = (*p as usize, self.shadow_rays);
                    prepare_triangle_shooter(&mut self.shooter, tris, &element_emission, p, rays, 1.0);
                    let light = ShooterLight::new(&self.shooter, &place);
                    add(self, &light.source(&self.shooter, &place, Some(g)));
                }
                _ => {
                    let light = GroupLight::new(tris, g, emission, &vec![1.0; patches.len()]);
                    add(self, &light.source(tris, g));
                }
            }
        }
        // The parallelogram emitters that have shot.
        let start = starting_light(mesh, &self.surfaces, &self.emission);
        for p in 0..mesh.patch_count() {
            if self.emission[p].max_element() <= 0.0 || self.unshot[p] == self.emission[p] {
                continue;
            }
            let covers = &self.surfaces[mesh.patch_surface[p] as usize].covers;
            self.shooter.prepare(mesh, p, covers, &start.element_unshot, self.shadow_rays, 1.0);
            let place = ShooterPlace::patch(mesh, p);
            let light = ShooterLight::new(&self.shooter, &place);
            add(self, &light.source(&self.shooter, &place, None));
        }
        let light = &mut self.triangles;
        let mut touched = Vec::new();
        for (d, &e) in delta.iter().zip(&index) {
            let p = tris.element_patch[e] as usize;
            let increment = light.reflect[p] * *d;
            light.element_radiosity[e] += increment;
            light.element_unshot[e] += increment;
            touched.push(p);
        }
        touched.dedup();
        for &p in &touched {
            light.refresh_patch(tris, p);
        }
        light.update_group_power(tris);
        children.len() as u64
    }
}
