//! A shot from a group of triangle patches (`mesh::Triangles::group`). A group of one
//! patch shoots as that triangle, a quadtree of its midpoint split. A group of many small
//! triangles shoots as a cluster: per direction class of its patches one square of the
//! class's area, at its centroid, facing its mean normal, sending the class's light (so
//! the flux it sends is theirs), which receivers farther than `NEAR` times its size see
//! as any other shooter (their rays aim at the squares' centres and pass the group's own
//! triangles); nearer triangles see its patches one by one, a ray to each.

use glam::DVec3;

use super::shooter::{Block, Shooter};
use super::solver::{ShooterPlace, Solver};
use super::triangles::{self, prepare_triangle_shooter, Emitter, Source};
use super::tuning::{COARSE_SHOT_NEAR, NEAR};
use crate::geom::{Aabb, Parallelogram};
use crate::mesh::Triangles;

/// One direction class of a group, as a square of light.
#[derive(Clone, Copy, Debug)]
struct Square {
    corners: [DVec3; 4],
    normal: DVec3,
    /// The radiosity it sends.
    power: DVec3,
    center: DVec3,
    side: f64,
}

impl Solver<'_> {
    /// Shoots triangle group `g`'s unshot light (each patch overshooting by the relaxation
    /// factor if it reflects any light). Returns the receivers updated.
    pub(super) fn shoot_group(&mut self, g: usize) -> u64 {
        let mesh = self.mesh;
        let tris = &mesh.triangles;
        let patches = tris.group(g);
        let omega = |p: usize, reflect: &[DVec3], relaxation: f64| {
            if reflect[p].max_element() > 0.0 {
                relaxation
            } else {
                1.0
            }
        };
        let coarse = super::coarse::is_coarse_shot(mesh, self.unshot_fraction());
        let near = if coarse { COARSE_SHOT_NEAR } else { NEAR };
        let mut updates = 0;
        // A group of one patch shoots as its triangle (a needle too thin to make the
        // parallelogram its receiving steps take shoots as a group).
        let single = match *patches {
            [p] => ShooterPlace::triangle(tris, p as usize).map(|place| (p as usize, place)),
            _ => None,
        };
        if let Some((p, place)) = single {
            let w = omega(p, &self.triangles.reflect, self.relaxation);
            prepare_triangle_shooter(&mut self.shooter, tris, &self.triangles.element_unshot, p, self.shadow_rays, w);
            self.triangles.shot(tris, g, self.relaxation);
            self.shooter.near = near;
            updates += self.receive(&place, coarse);
            updates += self.triangles_receive_shooter(&place, Some(g));
        } else {
            let weights: Vec<f64> =
                patches.iter().map(|&p| omega(p as usize, &self.triangles.reflect, self.relaxation)).collect();
            let light = GroupLight::new(tris, g, &self.triangles.unshot, &weights);
            // What the group keeps is set before it receives: its own patches see its
            // squares too, and what they get of them is new unshot light.
            self.triangles.shot(tris, g, self.relaxation);
            updates += self.receive_squares(&light.squares, g, near, coarse);
            let source = light.source(tris, g);
            let roulette = self.roulette();
            updates += triangles::receive(
                mesh,
                &self.occluders,
                &mut self.triangles,
                &source,
                self.shadow_rays,
                self.scale,
                roulette,
            );
        }
        updates
    }

    /// Sends group `g`'s shot light (`shot`, per patch) once to the parallelograms
    /// receiving (`self.only`), as its squares, while the solve moves onto a refined
    /// mesh. Returns the receivers updated.
    pub(super) fn regather_group(&mut self, g: usize, shot: &[DVec3]) -> u64 {
        let tris = &self.mesh.triangles;
        let ones = vec![1.0; tris.group(g).len()];
        self.receive_squares(&squares(tris, shot, g, &ones), g, NEAR, false)
    }

    /// The parallelograms' reception of group `g`'s `squares`, one shot a square (their
    /// blocks seen whole beyond `near` times their size). Returns the receivers updated.
    fn receive_squares(&mut self, squares: &[Square], g: usize, near: f64, coarse: bool) -> u64 {
        let mut updates = 0;
        for sq in squares {
            prepare_square(&mut self.shooter, sq, g);
            self.shooter.near = near;
            if let Some(shape) = Parallelogram::new(sq.corners[0], sq.corners[1], sq.corners[3]) {
                let place = ShooterPlace { surface: None, shape, corners: sq.corners, normal: sq.normal };
                updates += self.receive(&place, coarse);
            }
        }
        updates
    }

    /// The shot of `self.shooter` (a patch or a triangle, at `place`) onto the triangle
    /// elements: receivers far from it see it whole, nearer ones its finest blocks.
    pub(super) fn triangles_receive_shooter(&mut self, place: &ShooterPlace, group: Option<usize>) -> u64 {
        if self.mesh.triangles.is_empty() {
            return 0;
        }
        let light = ShooterLight::new(&self.shooter, place);
        let source = light.source(&self.shooter, place, group);
        let (mesh, roulette) = (self.mesh, self.roulette());
        triangles::receive(mesh, &self.occluders, &mut self.triangles, &source, self.shadow_rays, self.scale, roulette)
    }
}

/// What a prepared shooter (a patch or a triangle) sends, as the triangles see it: its
/// whole for far receivers, its finest blocks for near ones.
pub(super) struct ShooterLight {
    far: [Emitter; 1],
    near: Vec<Emitter>,
}

impl ShooterLight {
    pub(super) fn new(shot: &Shooter, place: &ShooterPlace) -> ShooterLight {
        let finest = &shot.blocks[shot.level_start[shot.levels - 1]..shot.level_start[shot.levels]];
        ShooterLight {
            far: [Emitter::of_block(&shot.blocks[0], place.normal)],
            near: finest.iter().map(|b| Emitter::of_block(b, place.normal)).collect(),
        }
    }

    /// The source of `shot` (this light's shooter) at `place`, from triangle group `group`
    /// if it is one.
    pub(super) fn source<'a>(&'a self, shot: &'a Shooter, place: &ShooterPlace, group: Option<usize>) -> Source<'a> {
        let count = shot.sample_count.max(1);
        Source {
            far: &self.far,
            near: &self.near,
            near_apart: false,
            center: shot.blocks[0].center,
            size: shot.blocks[0].size,
            bounds: shot.bounds,
            targets: &shot.samples[..count],
            weights: &shot.weights[..count],
            group,
            surface: place.surface,
            plane: Some((place.corners[0], place.normal)),
        }
    }
}

/// What a group of several patches sends, as the triangles see it: its squares (for far
/// receivers, with their centres as ray targets, weighted by flux) and its patches (for
/// near ones).
pub(super) struct GroupLight {
    squares: Vec<Square>,
    far: Vec<Emitter>,
    near: Vec<Emitter>,
    targets: Vec<DVec3>,
    shares: Vec<f64>,
}

impl GroupLight {
    /// Group `g` sending `light` (per patch) times `omega` (per patch, in the group's order).
    pub(super) fn new(tris: &Triangles, g: usize, light: &[DVec3], omega: &[f64]) -> GroupLight {
        let squares = squares(tris, light, g, omega);
        let near = tris
            .group(g)
            .iter()
            .zip(omega)
            .map(|(&p, &w)| {
                let (p, c) = (p as usize, tris.corners[p as usize]);
                Emitter {
                    shape: [c[0], c[1], c[2], c[2], c[2], c[2]],
                    len: 3,
                    normal: tris.normal[p],
                    power: w * light[p],
                }
            })
            .collect();
        let far = squares
            .iter()
            .map(|sq| Emitter {
                shape: [sq.corners[0], sq.corners[1], sq.corners[2], sq.corners[3], sq.corners[3], sq.corners[3]],
                len: 4,
                normal: sq.normal,
                power: sq.power,
            })
            .collect();
        let targets = squares.iter().map(|sq| sq.center).collect();
        let flux: Vec<f64> = squares.iter().map(|sq| sq.power.abs().element_sum() * sq.side * sq.side).collect();
        let total: f64 = flux.iter().sum();
        let shares = flux.iter().map(|f| if total > 0.0 { f / total } else { 0.0 }).collect();
        GroupLight { squares, far, near, targets, shares }
    }

    /// The source the triangles receive from group `g` sending this light.
    pub(super) fn source<'a>(&'a self, tris: &Triangles, g: usize) -> Source<'a> {
        let b = tris.group_bounds[g];
        Source {
            far: &self.far,
            near: &self.near,
            near_apart: true,
            center: b.centroid(),
            size: tris.group_size[g],
            bounds: b,
            targets: &self.targets,
            weights: &self.shares,
            group: Some(g),
            surface: None,
            plane: None,
        }
    }
}

/// Group `g`'s squares: per direction class of its patches, the class's area as a square
/// at its centroid facing its mean normal, sending the area-weighted mean of its patches'
/// `unshot` radiosity, each times its patch's `omega` (in the group's patch order).
fn squares(tris: &Triangles, unshot: &[DVec3], g: usize, omega: &[f64]) -> Vec<Square> {
    let mut area = [0.0f64; 6];
    let mut moment = [DVec3::ZERO; 6];
    let mut normal = [DVec3::ZERO; 6];
    let mut light = [DVec3::ZERO; 6];
    for (k, &p) in tris.group(g).iter().enumerate() {
        let p = p as usize;
        let c = usize::from(tris.patch_class[p]);
        let a = tris.area[p];
        area[c] += a;
        moment[c] += a * (tris.corners[p][0] + tris.corners[p][1] + tris.corners[p][2]) / 3.0;
        normal[c] += a * tris.normal[p];
        light[c] += a * omega[k] * unshot[p];
    }
    (0..6)
        .filter(|&c| area[c] > 0.0 && light[c] != DVec3::ZERO)
        .filter_map(|c| {
            let n = normal[c].try_normalize()?;
            let center = moment[c] / area[c];
            let side = area[c].sqrt();
            let u = n.any_orthonormal_vector();
            let w = n.cross(u);
            let h = 0.5 * side;
            let corners =
                [center - h * u - h * w, center + h * u - h * w, center + h * u + h * w, center - h * u + h * w];
            Some(Square { corners, normal: n, power: light[c] / area[c], center, side })
        })
        .collect()
}

/// Fills `shot` as one square of light shooting whole, from group `g` (whose triangles
/// its rays pass).
fn prepare_square(shot: &mut Shooter, sq: &Square, g: usize) {
    let c = sq.corners;
    shot.blocks.clear();
    shot.blocks.push(Block {
        shape: [c[0], c[1], c[2], c[3], c[3], c[3]],
        shape_len: 4,
        power: sq.power,
        stratum: 0,
        level: 0,
        bounds: Aabb::from_points(&c),
        size: sq.side,
        children: [0; 4],
        child_count: 0,
        center: sq.center,
        area: sq.side * sq.side,
    });
    shot.levels = 1;
    shot.level_start[0] = 0;
    shot.level_start[1] = 1;
    shot.level_size[0] = sq.side;
    shot.center = sq.center;
    shot.bounds = Aabb::from_points(&c);
    shot.samples = [sq.center; 4];
    shot.weights = [1.0, 0.0, 0.0, 0.0];
    shot.sample_count = 1;
    shot.weighted = false;
    shot.covered = false;
    shot.passes = Some(g as u32);
}
