//! The progressive-refinement state and its shot loop: per RGB channel, B = dB = E;
//! repeatedly the patch with the largest unshot power shoots to every receiver on the
//! other surfaces, B(x) += rho dB_i F(x -> i) V(x), until the stop rule
//! (`control::stop_before_shot`) says otherwise. Overshooting (`SolveSettings::relaxation`)
//! sends F times the unshot radiosity and leaves (1 - F) times it, negative, to be taken
//! back later (over-relaxed Southwell iteration; Gortler, Cohen and Slusallek 1994): it
//! reaches a threshold in fewer shots and keeps the fixed point of the iteration.

use std::time::Instant;

use glam::DVec3;

use super::ambient;
use super::band::ShotContext;
use super::coarse::{coarse_grid, is_coarse_shot, receivers_with_pending};
use super::control::{stop_before_shot, Cancel, Observer, Progress, Solution, SolveConfig, SolveStats, Stop};
use super::gather::{GatherContext, GatherSlices};
use super::isa::Kernel;
use super::penumbra;
use super::receiving::{Receiving, ReceivingContext};
use super::schedule::{bands_over, run_surfaces, Band, Channels, ChannelsMut, Pass, PassSlices, Shot, ShotSlices};
use super::shooter::Shooter;
use super::surfaces::{scene_scale, starting_light, surface_infos, StartingLight, SurfaceInfo};
use super::triangles::{Roulette, TriangleLight};
use super::tuning::{COARSE_SHOT_NEAR, LARGE_MESH, NEAR, PATCH_CHUNK, ROULETTE_QUANTA};
use super::visibility::Occluders;
use crate::geom::Parallelogram;
use crate::mesh::{Mesh, SurfaceMesh};
use crate::scene::Scene;

/// The progressive-refinement state: radiosity per receiver, unshot radiosity per
/// element, and radiosity and unshot radiosity per patch.
pub struct Solver<'m> {
    pub(super) mesh: &'m Mesh,
    pub(super) shadow_rays: u8,
    /// Each shot sends this times the shooter's unshot radiosity (see `run`).
    pub(super) relaxation: f64,
    pub(super) kernel: Kernel,
    /// Per patch: reflectance and emission, copied from the material.
    pub(super) reflect: Vec<DVec3>,
    pub(super) emission: Vec<DVec3>,
    pub(super) radiosity: Vec<DVec3>,
    pub(super) unshot: Vec<DVec3>,
    /// Per element (patch by patch): unshot radiosity; a patch's is their mean.
    pub(super) element_unshot: Channels,
    /// Per patch: its unshot power, sum over its elements of area x |unshot| (over
    /// channels). Shooters are chosen, and the solve stopped, by it.
    pub(super) patch_power: Vec<f64>,
    /// Per receiver, by channel (structure of arrays, so a row of receivers updates in
    /// three vector operations).
    pub(super) receiver_radiosity: Channels,
    /// Per receiver: what the last shot added (valid where it was received: on the
    /// surfaces that got light, in a coarse shot only on their patches near the shooter).
    pub(super) delta: Channels,
    /// Per receiver: the largest unshadowed light (the mean of its channels) of the shots
    /// its shadow rays disagreed in (`penumbra`), recorded only while `records_penumbrae`.
    pub(super) penumbra: Vec<f32>,
    pub(super) records_penumbrae: bool,
    /// Coarse shots: per surface its coarse receivers (the centres of each patch's
    /// quarters: `coarse_grid`), the bands over them, and what the last coarse shot
    /// added to each (valid on the quarters it was received on).
    pub(super) coarse_surfaces: Vec<SurfaceMesh>,
    pub(super) coarse_bands: Vec<Band>,
    pub(super) coarse_delta: Channels,
    /// Per coarse receiver: what coarse shots added, not yet in `receiver_radiosity`
    /// (added to the receivers in its quarter of the patch when they are read).
    pub(super) pending: Channels,
    pub(super) surfaces: Vec<SurfaceInfo>,
    pub(super) bands: Vec<Band>,
    pub(super) occluders: Occluders,
    /// The current shot.
    pub(super) shooter: Shooter,
    /// Per surface, for the current shot.
    pub(super) receiving: Vec<Receiving>,
    /// While new elements re-gather: the surfaces that receive (the others are left
    /// out), and only their receivers take the light (`Solver::remesh`).
    pub(super) only: Option<Vec<bool>>,
    /// Total unshot power and the patch with the most, kept current.
    pub(super) next: (f64, Option<usize>),
    /// The scene's size, for relative tolerances.
    pub(super) scale: f64,
    /// Sum over patches and channels of E x A.
    pub(super) emitted_power: f64,
    pub(super) shots: u64,
    pub(super) receiver_updates: u64,
    /// The triangle patches' light (`mesh.triangles`). Shooters are numbered over both
    /// kinds: the parallelograms' patches first, then the triangles' groups.
    pub(super) triangles: TriangleLight,
}

impl<'m> Solver<'m> {
    pub fn new(scene: &Scene, mesh: &'m Mesh) -> Solver<'m> {
        let material_of = |p: usize| &scene.materials[mesh.surfaces[mesh.patch_surface[p] as usize].material as usize];
        let n = mesh.patch_count();
        let reflect: Vec<DVec3> = (0..n).map(|p| material_of(p).reflect).collect();
        let emission: Vec<DVec3> = (0..n).map(|p| material_of(p).emission).collect();
        let rays = scene.solve.shadow_rays;
        let mut surfaces = surface_infos(scene, mesh);
        let scale = scene_scale(&surfaces, &mesh.triangles);
        let occluders = Occluders::new(mesh);
        let coarse_surfaces = coarse_grid(mesh);
        for (r, info) in surfaces.iter_mut().enumerate() {
            info.lay_covers(r, (&mesh.surfaces[r], &coarse_surfaces[r]), &occluders, scale, rays);
        }
        let StartingLight { receiver_radiosity, element_unshot, emitted } = starting_light(mesh, &surfaces, &emission);
        let triangles = TriangleLight::new(scene, &mesh.triangles);
        let emitted_power = emitted.iter().zip(&mesh.patch_area).map(|(e, a)| e.element_sum() * a).sum::<f64>()
            + triangles.emitted_power(&mesh.triangles);
        let coarse_count = coarse_surfaces.iter().map(SurfaceMesh::receiver_count).sum();
        let mut solver = Solver {
            mesh,
            shadow_rays: rays,
            relaxation: relaxation(scene.solve.relaxation),
            kernel: Kernel::detect(),
            radiosity: emitted.clone(),
            patch_power: emitted.iter().zip(&mesh.patch_area).map(|(e, a)| e.abs().element_sum() * a).collect(),
            unshot: emitted,
            reflect,
            emission,
            element_unshot,
            receiver_radiosity,
            delta: Channels::zeros(mesh.receiver_count()),
            penumbra: vec![0.0; mesh.receiver_count()],
            records_penumbrae: true,
            coarse_bands: bands_over(&coarse_surfaces),
            coarse_surfaces,
            coarse_delta: Channels::zeros(coarse_count),
            pending: Channels::zeros(coarse_count),
            receiving: vec![Receiving::default(); mesh.surfaces.len()],
            only: None,
            surfaces,
            bands: bands_over(&mesh.surfaces),
            occluders,
            shooter: Shooter::new(),
            next: (0.0, None),
            scale,
            emitted_power,
            shots: 0,
            receiver_updates: 0,
            triangles,
        };
        solver.find_next();
        solver
    }

    pub fn mesh(&self) -> &Mesh {
        self.mesh
    }

    pub fn shots(&self) -> u64 {
        self.shots
    }

    /// Radiosity per parallelogram patch so far (`Solution::radiosity` has the triangle
    /// patches' after them).
    pub fn radiosity(&self) -> &[DVec3] {
        &self.radiosity
    }

    /// Radiosity per receiver so far (patch centres, or element vertices on surfaces
    /// with `elements`), then per triangle element.
    pub fn receiver_radiosity(&self) -> Vec<DVec3> {
        let mut out = receivers_with_pending(
            self.mesh,
            &self.receiver_radiosity,
            (&self.coarse_surfaces, &self.surfaces),
            &self.pending,
        );
        out.extend_from_slice(&self.triangles.element_radiosity);
        out
    }

    /// Radiosity per triangle element so far.
    pub fn triangle_element_radiosity(&self) -> &[DVec3] {
        &self.triangles.element_radiosity
    }

    /// Unshot radiosity per patch (negative where overshooting sent more than came in).
    pub fn unshot(&self) -> &[DVec3] {
        &self.unshot
    }

    pub fn reflect(&self) -> &[DVec3] {
        &self.reflect
    }

    pub fn emission(&self) -> &[DVec3] {
        &self.emission
    }

    pub fn emitted_power(&self) -> f64 {
        self.emitted_power
    }

    /// Total unshot power (over patches and channels, by size) and the patch with the
    /// most.
    fn unshot_power(&self) -> (f64, Option<usize>) {
        self.next
    }

    pub fn unshot_fraction(&self) -> f64 {
        if self.emitted_power > 0.0 {
            self.unshot_power().0 / self.emitted_power
        } else {
            0.0
        }
    }

    /// The ambient estimate for display (Cohen et al.); it never changes the solution.
    pub fn ambient(&self) -> DVec3 {
        if self.mesh.triangles.is_empty() {
            return ambient::ambient(&self.mesh.patch_area, &self.reflect, &self.unshot);
        }
        let t = &self.triangles;
        let area = [&self.mesh.patch_area[..], &self.mesh.triangles.area[..]].concat();
        let reflect = [&self.reflect[..], &t.reflect[..]].concat();
        let unshot = [&self.unshot[..], &t.unshot[..]].concat();
        ambient::ambient(&area, &reflect, &unshot)
    }

    /// Radiosity per patch, then per triangle patch, with the ambient estimate added, for
    /// intermediate images.
    pub fn radiosity_with_ambient(&self) -> Vec<DVec3> {
        let ambient = self.ambient();
        let mut out = ambient::with_ambient(&self.radiosity, &self.reflect, ambient);
        out.extend(ambient::with_ambient(&self.triangles.radiosity, &self.triangles.reflect, ambient));
        out
    }

    /// Radiosity per receiver, then per triangle element, with the ambient estimate
    /// added, for intermediate images.
    pub fn receiver_radiosity_with_ambient(&self) -> Vec<DVec3> {
        let ambient = self.ambient();
        let mut out = self.receiver_radiosity();
        for (sm, info) in self.mesh.surfaces.iter().zip(&self.surfaces) {
            let range = sm.first_receiver as usize..sm.first_receiver as usize + sm.receiver_count();
            for b in &mut out[range] {
                *b += info.reflect * ambient;
            }
        }
        let first = self.mesh.receiver_count();
        for (e, b) in out[first..].iter_mut().enumerate() {
            *b += self.triangles.reflect[self.mesh.triangles.element_patch[e] as usize] * ambient;
        }
        out
    }

    /// Shoots the patch with the most unshot power. Returns it, or `None` if nothing is
    /// left to shoot.
    pub fn shoot_next(&mut self) -> Option<usize> {
        let (_, shooter) = self.unshot_power();
        let shooter = shooter?;
        self.shoot(shooter);
        Some(shooter)
    }

    /// Shoots patch `shooter`'s unshot radiosity (times the relaxation factor, if it
    /// reflects any light) to every receiver on other surfaces: a parallelogram patch, or
    /// past their count triangle patch `shooter - mesh.patch_count()`.
    pub fn shoot(&mut self, shooter: usize) {
        let updates = match shooter.checked_sub(self.mesh.patch_count()) {
            Some(g) if self.sweeps() && !self.triangles.emission_unshot[g] => self.sweep(),
            Some(g) => self.shoot_group(g),
            None => self.shoot_patch(shooter),
        };
        self.find_next();
        self.shots += 1;
        self.receiver_updates += updates;
    }

    /// Shoots parallelogram patch `shooter`. Returns the receivers updated.
    fn shoot_patch(&mut self, shooter: usize) -> u64 {
        // A patch that reflects nothing never gets light back, so overshooting it would
        // only leave a debt for it to shoot back: it shoots exactly its unshot light.
        let omega = if self.reflect[shooter].max_element() > 0.0 { self.relaxation } else { 1.0 };
        let coarse = is_coarse_shot(self.mesh, self.unshot_fraction());
        self.prepare_shooter(shooter, omega);
        let place = ShooterPlace::patch(self.mesh, shooter);
        let surface = self.mesh.patch_surface[shooter] as usize;
        self.shooter.near = if coarse { COARSE_SHOT_NEAR } else { NEAR };
        let mut updates = self.receive(&place, coarse);
        updates += self.triangles_receive_shooter(&place, None);
        // The shooter keeps what it overshot (negative unshot radiosity, taken back by
        // later shots).
        let sm = &self.mesh.surfaces[surface];
        let first = sm.patch_first_element(shooter - sm.first_patch as usize);
        let count = (sm.elements[0] * sm.elements[1]) as usize;
        for channel in [&mut self.element_unshot.r, &mut self.element_unshot.g, &mut self.element_unshot.b] {
            for u in &mut channel[first..first + count] {
                *u *= 1.0 - omega;
            }
        }
        self.unshot[shooter] *= 1.0 - omega;
        self.patch_power[shooter] *= (1.0 - omega).abs();
        updates
    }

    /// The current shot's roulette on the triangles (`triangles::Roulette`): with at
    /// least `LARGE_MESH` triangle elements light comes in quanta of the emitted power
    /// over `ROULETTE_QUANTA` per element; smaller meshes get every shot exactly.
    pub(super) fn roulette(&self) -> Roulette {
        let elements = self.mesh.triangles.element_count();
        let quantum =
            if elements >= LARGE_MESH { self.emitted_power / (ROULETTE_QUANTA * elements as f64) } else { 0.0 };
        Roulette { quantum, seed: self.shots }
    }

    /// Fills `self.shooter` for patch `shooter`, sending `omega` times its unshot light.
    pub(super) fn prepare_shooter(&mut self, shooter: usize, omega: f64) {
        let covers = &self.surfaces[self.mesh.patch_surface[shooter] as usize].covers;
        self.shooter.prepare(self.mesh, shooter, covers, &self.element_unshot, self.shadow_rays, omega);
    }

    /// The three steps of the shot from the shooter at `place` (`self.shooter`,
    /// prepared) on every receiving surface, the surfaces in parallel (`run_surfaces`):
    /// one fork-join a shot, not one a step, so no surface waits for the slowest one's
    /// step before. Returns the receivers updated.
    pub(super) fn receive(&mut self, place: &ShooterPlace, coarse: bool) -> u64 {
        let mesh = self.mesh;
        let rays = self.shadow_rays;
        let shot = &self.shooter;
        let prep = ReceivingContext {
            only: self.only.as_deref(),
            mesh,
            occluders: &self.occluders,
            shooter_shape: &place.shape,
            shooter_surface: place.surface,
            corners: place.corners,
            normal: place.normal,
            any_power: shot.blocks.iter().any(|b| b.power.abs().max_element() > 0.0),
            shot,
            rays,
            scale: self.scale,
        };
        let fine = ShotContext {
            mesh,
            receivers: &mesh.surfaces,
            surfaces: &self.surfaces,
            shooter: shot,
            rays,
            kernel: self.kernel,
            coarse: false,
            records_penumbrae: self.records_penumbrae && penumbra::records(shot, self.emitted_power),
        };
        let shot = Shot {
            prep,
            gather: self.only.is_none().then_some(GatherContext {
                mesh,
                coarse: coarse.then_some(&self.coarse_surfaces[..]),
                surfaces: &self.surfaces,
                kernel: self.kernel,
            }),
            fine: Pass { ctx: fine, bands: &self.bands },
            coarse: coarse.then(|| Pass {
                ctx: ShotContext { receivers: &self.coarse_surfaces, coarse: true, records_penumbrae: false, ..fine },
                bands: &self.coarse_bands,
            }),
        };
        let out = ShotSlices {
            fine: PassSlices::of(&mut self.receiver_radiosity, &mut self.delta, Some(&mut self.penumbra)),
            coarse: coarse.then(|| PassSlices::of(&mut self.pending, &mut self.coarse_delta, None)),
            patches: GatherSlices {
                radiosity: &mut self.radiosity,
                unshot: &mut self.unshot,
                power: &mut self.patch_power,
                elements: ChannelsMut::of(&mut self.element_unshot),
            },
        };
        run_surfaces(&shot, &mut self.receiving, 0, out);
        mesh.surfaces
            .iter()
            .zip(&self.receiving)
            .filter(|(_, r)| r.active)
            .map(|(s, _)| s.receiver_count() as u64)
            .sum()
    }

    /// The unshot total and the next shooter (`self.next`), from the patches' unshot
    /// power, in patch order (ties go to the lower index); the total summed in partial
    /// sums of `PATCH_CHUNK` patches (less rounding than one running sum).
    pub(super) fn find_next(&mut self) {
        let mut total = 0.0;
        let mut best: Option<(f64, usize)> = None;
        for (c, chunk) in self.patch_power.chunks(PATCH_CHUNK).enumerate() {
            let mut sum = 0.0;
            for (k, &power) in chunk.iter().enumerate() {
                // Negative unshot radiosity (overshot) counts by its size.
                sum += power;
                if power > 0.0 && best.is_none_or(|(b, _)| power > b) {
                    best = Some((power, c * PATCH_CHUNK + k));
                }
            }
            total += sum;
        }
        let first_triangle = self.patch_power.len();
        for (c, chunk) in self.triangles.group_power.chunks(PATCH_CHUNK).enumerate() {
            let mut sum = 0.0;
            for (k, &power) in chunk.iter().enumerate() {
                sum += power;
                if power > 0.0 && best.is_none_or(|(b, _)| power > b) {
                    best = Some((power, first_triangle + c * PATCH_CHUNK + k));
                }
            }
            total += sum;
        }
        self.next = (total, best.map(|(_, p)| p));
    }

    /// Runs to a stop (threshold, maximum shots or cancellation), reporting to `observer`.
    /// Each shot's steps run in parallel on the current rayon pool: call it on a thread of
    /// that pool (`ThreadPool::install`), as the service and the command line do; from
    /// another thread every step is a cold hand-off to the pool, which is slower.
    pub fn run(mut self, config: &SolveConfig, observer: &mut dyn Observer, cancel: &Cancel) -> Solution {
        let start = Instant::now();
        self.relaxation = relaxation(config.settings.relaxation);
        let stop = self.run_until(config, observer, cancel, start, None);
        self.finish(start, stop.unwrap_or(Stop::Converged))
    }

    /// Shoots until the stop rule stops the solve (returning why), or, with `pause`,
    /// until the unshot fraction is at most `pause` (returning `None`). `start` is when
    /// the solve began, for progress.
    pub(super) fn run_until(
        &mut self,
        config: &SolveConfig,
        observer: &mut dyn Observer,
        cancel: &Cancel,
        start: Instant,
        pause: Option<f64>,
    ) -> Option<Stop> {
        let settings = &config.settings;
        loop {
            let (unshot, shooter) = self.unshot_power();
            let cancelled = cancel.is_cancelled();
            if let Some(stop) = stop_before_shot(unshot, shooter, self.emitted_power, self.shots, settings, cancelled) {
                return Some(stop);
            }
            if pause.is_some_and(|p| self.unshot_fraction() <= p) {
                return None;
            }
            if let Some(p) = shooter {
                self.shoot(p);
            }
            let progress =
                Progress { shots: self.shots, unshot_fraction: self.unshot_fraction(), elapsed: start.elapsed() };
            observer.progress(&progress);
            if config.snapshot_every > 0 && self.shots.is_multiple_of(config.snapshot_every) {
                observer.snapshot(self.shots, self);
            }
        }
    }

    /// The solution, for a solve that began at `start` and stopped for `stop`.
    pub(super) fn finish(self, start: Instant, stop: Stop) -> Solution {
        let stats = SolveStats {
            shots: self.shots,
            unshot_fraction: self.unshot_fraction(),
            seconds: start.elapsed().as_secs_f64(),
            receiver_updates: self.receiver_updates,
            elements: (self.mesh.element_count() + self.mesh.triangles.element_count()) as u64,
            stop,
        };
        let receiver_radiosity = self.receiver_radiosity();
        let mut radiosity = self.radiosity;
        radiosity.extend_from_slice(&self.triangles.radiosity);
        Solution { radiosity, receiver_radiosity, stats }
    }
}

/// Where the current shot's shooter lies: its parallelogram surface (if it is a patch of
/// one), the plane it shoots from (the surface's, a triangle's, a group's sample's), its
/// corners (a triangle's last repeated) and front normal.
pub(super) struct ShooterPlace {
    pub(super) surface: Option<usize>,
    pub(super) shape: Parallelogram,
    pub(super) corners: [DVec3; 4],
    pub(super) normal: DVec3,
}

impl ShooterPlace {
    /// Parallelogram patch `p` of `mesh`, on its surface's plane.
    pub(super) fn patch(mesh: &Mesh, p: usize) -> ShooterPlace {
        let surface = mesh.patch_surface[p] as usize;
        let (shape, corners, normal) = (mesh.surfaces[surface].shape, mesh.patch_corners(p), mesh.patch_normal(p));
        ShooterPlace { surface: Some(surface), shape, corners, normal }
    }

    /// Triangle patch `p` of `tris` (none for a needle too thin for a `Parallelogram`,
    /// which a mesh's validation, checking areas only, lets through).
    pub(super) fn triangle(tris: &crate::mesh::Triangles, p: usize) -> Option<ShooterPlace> {
        let c = tris.corners[p];
        let shape = Parallelogram::new(c[0], c[1], c[2])?;
        Some(ShooterPlace { surface: None, shape, corners: [c[0], c[1], c[2], c[2]], normal: tris.normal[p] })
    }
}

/// Solves a scene with its own settings.
pub fn solve(scene: &Scene, mesh: &Mesh, observer: &mut dyn Observer, cancel: &Cancel) -> Solution {
    Solver::new(scene, mesh).run(&SolveConfig::from_scene(scene), observer, cancel)
}

/// The relaxation factor used for a requested one: within [1, 1.9] (over-relaxed
/// Southwell iteration converges for factors below 2; 1 is classic progressive
/// refinement).
pub(super) fn relaxation(requested: f64) -> f64 {
    if requested.is_finite() {
        requested.clamp(1.0, 1.9)
    } else {
        1.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Limits;

    #[test]
    fn a_solve_whose_unshot_light_turns_non_finite_stops_at_once_as_diverged() {
        let src = include_str!("../../scenes/twopatch.gn");
        let scene = Scene::from_script(src, &Limits::default()).expect("a valid scene");
        let mesh = Mesh::new(&scene);
        let mut solver = Solver::new(&scene, &mesh);
        // What a fault in a shot would leave (the gather sums the patches' powers).
        solver.next = (f64::NAN, Some(0));
        let mut config = SolveConfig::from_scene(&scene);
        config.settings.max_shots = Some(1_000_000);
        let solution = solver.run(&config, &mut (), &Cancel::new());
        assert_eq!((solution.stats.stop, solution.stats.shots), (Stop::Diverged, 0));
    }
}
