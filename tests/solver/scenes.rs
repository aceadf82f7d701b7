//! Scenes that several of the solver's test files build: an emitter and a receiver read
//! back after one shot, a closed box, and the benchmarks' Graphics Gems room closed.

use glam::DVec3;
use gnrad::mesh::Mesh;
use gnrad::scene::Scene;
use gnrad::solve::Solver;

use crate::common::solve::{area_mean, bench_scene, scene, Receivers};

/// An emitter (E = 1, rho = 0) and a receiving surface (rho = 0.5) meshed by `receiver`
/// (its `subdivide` and `elements` options); `extra` adds lines (blockers).
pub fn pair_script(emitter: &str, receiver: &str, mesh: &str, shadows: u32, extra: &str) -> String {
    format!(
        "gn_material lamp radiosity reflect 0 0 0 emission 1 1 1\n\
         gn_material grey radiosity reflect 0.5 0.5 0.5\n\
         gn_material black radiosity reflect 0 0 0\n\
         gn_model emitter recsurface {emitter} material lamp\n\
         gn_model receiver recsurface {receiver} {mesh} material grey\n\
         {extra}\n\
         gn_camera c eye 0 0 -5 lookat 0 0 0 shadows {shadows}\n\
         gn_render c\n"
    )
}

/// Every patch's and every receiver's radiosity after one shot of the first patch.
pub struct FirstShot {
    pub mesh: Mesh,
    pub radiosity: Vec<DVec3>,
    pub receivers: Vec<DVec3>,
}

/// Shoots the first patch of `src`'s scene once (the first surface's first patch).
pub fn first_shot(src: &str) -> FirstShot {
    let scene = scene(src);
    let mesh = Mesh::new(&scene);
    let mut solver = Solver::new(&scene, &mesh);
    solver.shoot(0);
    let (radiosity, receivers) = (solver.radiosity().to_vec(), solver.receiver_radiosity());
    FirstShot { mesh, radiosity, receivers }
}

/// What the receiving surface (the second) got from one shot of the first, a one-patch
/// emitter of E = 1: form factors B / (rho E) with rho = 0.5.
pub struct Received {
    /// Per patch of the receiving surface, and the patch's area.
    pub patches: Vec<f64>,
    pub areas: Vec<f64>,
    /// Per receiver (patch centres, element centres or element vertices).
    pub receivers: Vec<f64>,
    has_elements: bool,
}

impl Received {
    /// The values at `kind`'s receivers: per patch for patches, per receiver with
    /// elements; checks that the surface was meshed as `kind` says.
    pub fn at(&self, kind: Receivers) -> &[f64] {
        assert_eq!(self.has_elements, kind.has_elements(), "the receiving surface is meshed as {kind:?}");
        if kind.has_elements() {
            &self.receivers
        } else {
            &self.patches
        }
    }

    /// The area-weighted mean form factor over the receiving surface, meshed as `kind`.
    pub fn mean(&self, kind: Receivers) -> f64 {
        self.at(kind);
        area_mean(&self.patches, &self.areas)
    }
}

/// One shot of the first surface (one patch) to the second: see [`Received`].
pub fn shoot_emitter(src: &str) -> Received {
    let FirstShot { mesh, radiosity, receivers } = first_shot(src);
    assert_eq!(mesh.surfaces[0].patch_count(), 1, "the emitter is one patch");
    let r = &mesh.surfaces[1];
    let patches = r.first_patch as usize..r.first_patch as usize + r.patch_count();
    let points = r.first_receiver as usize..r.first_receiver as usize + r.receiver_count();
    Received {
        patches: patches.clone().map(|p| radiosity[p].x / 0.5).collect(),
        areas: patches.map(|p| mesh.patch_area[p]).collect(),
        receivers: receivers[points].iter().map(|b| b.x / 0.5).collect(),
        has_elements: r.has_elements,
    }
}

/// The six inward-facing faces of a closed unit cube, face `i` given its mesh and
/// material options by `face(i)` (face 0 is the floor), the materials declared by
/// `materials`; solved to `threshold`.
pub fn closed_box(materials: &str, face: impl Fn(usize) -> String, threshold: f64) -> String {
    let faces = [
        "{{0 0 0} {0 0 1} {1 0 0}}", // floor, +y
        "{{0 1 0} {1 1 0} {0 1 1}}", // ceiling, -y
        "{{0 0 0} {0 1 0} {0 0 1}}", // x = 0, +x
        "{{1 0 0} {1 0 1} {1 1 0}}", // x = 1, -x
        "{{0 0 0} {1 0 0} {0 1 0}}", // z = 0, +z
        "{{0 0 1} {0 1 1} {1 0 1}}", // z = 1, -z
    ];
    let mut s = materials.to_string();
    for (i, f) in faces.iter().enumerate() {
        s += &format!("gn_model f{i} recsurface {f} {}\n", face(i));
    }
    s + &format!("gn_camera c eye 0.5 0.5 0.5 view 0 0 1\ngn_render c threshold {threshold}\n")
}

/// A closed box whose every face emits 1 and reflects half, all faces meshed by `mesh`:
/// every point sees the whole box, so B = E / (1 - rho) = 2 everywhere.
pub fn uniform_box(mesh: &str, threshold: f64) -> String {
    let materials = "gn_material m radiosity reflect 0.5 0.5 0.5 emission 1 1 1\n";
    closed_box(materials, |_| format!("{mesh} material m"), threshold)
}

/// The Graphics Gems room of the benchmarks (`gems-room-2k-e4.gn`: two blocks on the
/// floor, 104 patches with elements) closed by a front wall, every surface of
/// reflectance 0.5, the ceiling emitting 20 instead of the hanging lamp (whose unlit
/// back would absorb what reaches it), solved to threshold 1e-4; its surfaces' elements
/// received as `kind` says, or as plain patches, the same room without its elements.
pub fn closed_gems_room(kind: Receivers) -> Scene {
    let mut closed = String::new();
    for line in bench_scene("gems-room-2k-e4.gn").lines().filter(|l| !l.starts_with("gn_model light")) {
        let mut line = line.to_string();
        if line.starts_with("gn_material") {
            let (head, _) = line.split_once(" reflect").expect("a reflectance");
            line = format!("{head} reflect 0.5 0.5 0.5");
        }
        if line.starts_with("gn_model ceiling") {
            line = line.replace("material grey", "material ceiling");
        }
        for [m, n] in [[4, 4], [5, 5], [5, 4], [4, 5]] {
            let elements = format!(" elements {m} {n} ");
            let options = kind.elements([m, n]);
            line = line.replace(&elements, &if options.is_empty() { " ".to_string() } else { format!(" {options} ") });
        }
        closed += &line.replace("threshold 0.001", "threshold 0.0001");
        closed += "\n";
    }
    closed += &format!(
        "gn_material ceiling radiosity reflect 0.5 0.5 0.5 emission 20 20 20\n\
         gn_model front recsurface {{{{0 0 215}} {{0 221 215}} {{216 0 215}}}} subdivide 4 4 {} material grey\n",
        kind.elements([4, 4])
    );
    let scene = scene(&closed);
    let with_elements = scene.surfaces.iter().filter(|s| s.elements.is_some()).count();
    assert_eq!(with_elements, if kind.has_elements() { 18 } else { 0 }, "the closed room's surfaces as {kind:?}");
    scene
}

/// The scene has coarse shots: at least 100 patches, 8 elements a patch on average.
pub fn has_coarse_shots(mesh: &Mesh) -> bool {
    mesh.patch_count() >= 100 && mesh.element_count() >= 8 * mesh.patch_count()
}
