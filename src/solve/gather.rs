//! Step 3 of a shot, per receiving surface: its elements take their receivers'
//! increments (each element its centre's, the mean of its vertices', or in a coarse shot
//! its quarter's), and its patches the mean of their elements' with their new unshot
//! power, summed in a fixed order.

use glam::DVec3;

use super::isa::{self, Kernel};
use super::kernel::LANES;
use super::schedule::{ChannelsMut, Rect};
use super::surfaces::SurfaceInfo;
use crate::mesh::{Mesh, SurfaceMesh};

/// What a shot's gathering (step 3) reads.
#[derive(Clone, Copy)]
pub(super) struct GatherContext<'a> {
    pub(super) mesh: &'a Mesh,
    /// A coarse shot: these surfaces' coarse grids, whose increments the elements of
    /// the patches not received on elements take their shares of
    /// (`SurfaceInfo::coarse_weights`).
    pub(super) coarse: Option<&'a [SurfaceMesh]>,
    pub(super) surfaces: &'a [SurfaceInfo],
    /// The instruction set the element loops are compiled for.
    pub(super) kernel: Kernel,
}

/// The patches of a run of surfaces (radiosity, unshot radiosity, unshot power), with
/// their elements' unshot radiosity.
pub(super) struct GatherSlices<'a> {
    pub(super) radiosity: &'a mut [DVec3],
    pub(super) unshot: &'a mut [DVec3],
    pub(super) power: &'a mut [f64],
    pub(super) elements: ChannelsMut<'a>,
}

impl<'a> GatherSlices<'a> {
    /// The first `patches` patches and their first `elements` elements, and the rest.
    pub(super) fn split_at(self, patches: usize, elements: usize) -> (GatherSlices<'a>, GatherSlices<'a>) {
        let (r1, r2) = self.radiosity.split_at_mut(patches);
        let (u1, u2) = self.unshot.split_at_mut(patches);
        let (p1, p2) = self.power.split_at_mut(patches);
        let (e1, e2) = self.elements.split_at(elements);
        (
            GatherSlices { radiosity: r1, unshot: u1, power: p1, elements: e1 },
            GatherSlices { radiosity: r2, unshot: u2, power: p2, elements: e2 },
        )
    }
}

/// One receiving surface's increments from a shot, from its first receiver on (of the
/// grid shot: elements, or a coarse shot's quarters).
pub(super) struct Increments<'a> {
    pub(super) r: &'a [f64],
    pub(super) g: &'a [f64],
    pub(super) b: &'a [f64],
    /// The index of the surface's first receiver in the whole grid.
    pub(super) base: usize,
}

impl Increments<'_> {
    #[inline(always)]
    pub(super) fn get(&self, k: usize) -> DVec3 {
        let k = k - self.base;
        DVec3::new(self.r[k], self.g[k], self.b[k])
    }
}

/// One receiving surface's increments from a shot: on its receivers, and in a coarse
/// shot on its quarters, for its patches outside `fine_patches`.
pub(super) struct SurfaceIncrements<'a> {
    pub(super) fine: Increments<'a>,
    pub(super) coarse: Option<Increments<'a>>,
    pub(super) fine_patches: Option<Rect>,
}

/// Adds a shot's increments `d` to surface `s`'s elements and patches (`out`: its own),
/// and sets its patches' unshot power. Compiled for the instruction set of `ctx.kernel`,
/// so the element loops vectorise to its width.
pub(super) fn gather_surface(ctx: &GatherContext, s: usize, d: &SurfaceIncrements, out: GatherSlices) {
    isa::dispatch(
        ctx.kernel,
        #[inline(always)]
        |_| gather_patches(ctx, s, d, out),
    )
}

/// A patch of the surface being gathered: its column and row, and its first element
/// within the surface.
#[derive(Clone, Copy)]
struct PatchAt {
    pi: u32,
    pj: u32,
    e0: usize,
}

impl PatchAt {
    /// Its first receiver within `fine` (increments of surface `sm`'s receivers) and the
    /// surface's receivers across.
    #[inline(always)]
    fn receivers(&self, sm: &SurfaceMesh, fine: &Increments) -> (usize, usize) {
        let [m, n] = sm.elements;
        (sm.receiver(self.pi * m, self.pj * n) - fine.base, sm.receiver_grid().0 as usize)
    }
}

#[inline(always)]
fn gather_patches(ctx: &GatherContext, s: usize, d: &SurfaceIncrements, out: GatherSlices) {
    let mesh = ctx.mesh;
    let GatherSlices { radiosity, unshot, power, elements: ChannelsMut { r: ur, g: ug, b: ub } } = out;
    let sm = &mesh.surfaces[s];
    let info = &ctx.surfaces[s];
    let (first_patch, first_element) = (sm.first_patch as usize, sm.first_element as usize);
    let per_patch = (sm.elements[0] * sm.elements[1]) as usize;
    // Patch (pi, pj) of the surface is its patch number pj * U + pi.
    let patches = (0..sm.v).flat_map(|pj| (0..sm.u).map(move |pi| (pi, pj)));
    for (local, (pi, pj)) in patches.enumerate() {
        let patch = PatchAt { pi, pj, e0: sm.patch_first_element(local) - first_element };
        let elements = [&mut *ur, &mut *ug, &mut *ub];
        let on_quarters = match (ctx.coarse, &d.coarse) {
            (Some(grids), Some(inc)) if !d.fine_patches.as_ref().is_some_and(|r| r.contains(pi, pj)) => {
                Some((&grids[s], inc))
            }
            _ => None,
        };
        // The patch's increment summed over its elements, and its new unshot power
        // element by element (overshooting can leave elements of both signs, which a
        // patch mean would hide).
        let (sum, size) = match on_quarters {
            Some((csm, dq)) => gather_quarters(sm, info, csm, dq, patch, elements),
            None if sm.vertex_receivers => gather_vertices(sm, info, &d.fine, patch, elements),
            None => gather_centres(sm, &d.fine, patch, elements),
        };
        let inc = sum / per_patch as f64;
        radiosity[local] += inc;
        unshot[local] += inc;
        power[local] = size / per_patch as f64 * mesh.patch_area[first_patch + local];
    }
}

/// A patch received on its quarters (of `csm`, their increments `dq`): each quarter's
/// elements take its increment, where covers lie on the surface each its share
/// (`SurfaceInfo::coarse_weights`).
#[inline(always)]
fn gather_quarters(
    sm: &SurfaceMesh,
    info: &SurfaceInfo,
    csm: &SurfaceMesh,
    dq: &Increments,
    PatchAt { pi, pj, e0 }: PatchAt,
    [ur, ug, ub]: [&mut [f64]; 3],
) -> (DVec3, f64) {
    let [m, n] = sm.elements;
    let [cm, cn] = csm.elements;
    let weights = &info.coarse_weights;
    let mut sum = DVec3::ZERO;
    let mut sizes = Lanes::default();
    for b in 0..cn {
        for a in 0..cm {
            let inc = dq.get(csm.receiver(pi * cm + a, pj * cn + b));
            let (i0, i1) = ((a * m).div_ceil(cm), ((a + 1) * m).div_ceil(cm));
            for j in (b * n).div_ceil(cn)..((b + 1) * n).div_ceil(cn) {
                let e = e0 + (j * m) as usize;
                let run = e + i0 as usize..e + i1 as usize;
                if weights.is_empty() {
                    sum += inc * f64::from(i1 - i0);
                    let rows = [&mut ur[run.clone()], &mut ug[run.clone()], &mut ub[run]];
                    add_constant(rows, inc, &mut sizes);
                } else {
                    for (k, &w) in run.clone().zip(&weights[run.start..]) {
                        let v = inc * w;
                        sum += v;
                        (ur[k], ug[k], ub[k]) = (ur[k] + v.x, ug[k] + v.y, ub[k] + v.z);
                        sizes.add(k - run.start, ur[k].abs() + ug[k].abs() + ub[k].abs());
                    }
                }
            }
        }
    }
    (sum, sizes.total())
}

/// A patch of vertex receivers (their increments `fine`): each element takes the mean of
/// its four vertices' (where covers lie on the surface, `SurfaceInfo::corner_weights`).
#[inline(always)]
fn gather_vertices(
    sm: &SurfaceMesh,
    info: &SurfaceInfo,
    fine: &Increments,
    patch: PatchAt,
    [ur, ug, ub]: [&mut [f64]; 3],
) -> (DVec3, f64) {
    let [m, n] = sm.elements;
    let ((base, cols), e0) = (patch.receivers(sm, fine), patch.e0);
    let corners = &info.corner_weights;
    let mut sum = DVec3::ZERO;
    let mut sizes = Lanes::default();
    for j in 0..n as usize {
        let row = base + j * cols;
        for i in 0..m as usize {
            let k = row + i;
            let e = e0 + j * m as usize + i;
            let w = corners.get(e).unwrap_or(&[0.25; 4]);
            let ks = [k, k + 1, k + cols, k + cols + 1];
            let at = |c: &[f64]| ks.iter().zip(w).map(|(&k, w)| w * c[k]).sum::<f64>();
            let inc = DVec3::new(at(fine.r), at(fine.g), at(fine.b));
            ur[e] += inc.x;
            ug[e] += inc.y;
            ub[e] += inc.z;
            sizes.add(i, ur[e].abs() + ug[e].abs() + ub[e].abs());
            sum += inc;
        }
    }
    (sum, sizes.total())
}

/// A patch of element-centre receivers (their increments `fine`): each element takes its
/// centre's, row by row in slices that line up, so the loop vectorises (and sums in lanes:
/// one running sum would chain every addition).
#[inline(always)]
fn gather_centres(sm: &SurfaceMesh, fine: &Increments, patch: PatchAt, [ur, ug, ub]: [&mut [f64]; 3]) -> (DVec3, f64) {
    let [m, n] = sm.elements;
    let ((base, cols), e0) = (patch.receivers(sm, fine), patch.e0);
    let m = m as usize;
    let (mut sizes, mut sr, mut sg, mut sb) = (Lanes::default(), Lanes::default(), Lanes::default(), Lanes::default());
    for j in 0..n as usize {
        let (k, e) = (base + j * cols, e0 + j * m);
        let (dr, dg, db) = (&fine.r[k..k + m], &fine.g[k..k + m], &fine.b[k..k + m]);
        let (er, eg, eb) = (&mut ur[e..e + m], &mut ug[e..e + m], &mut ub[e..e + m]);
        add_row([er, eg, eb], [dr, dg, db], &mut sizes, [&mut sr, &mut sg, &mut sb]);
    }
    (DVec3::new(sr.total(), sg.total(), sb.total()), sizes.total())
}

/// A sum kept in `LANES` independent parts (by index), added up in a fixed order at the
/// end: independent additions vectorise where one running sum would wait for each
/// addition before the next, and the result still does not depend on threads.
#[derive(Clone, Copy, Default)]
struct Lanes([f64; LANES]);

impl Lanes {
    #[inline(always)]
    fn add(&mut self, i: usize, v: f64) {
        self.0[i % LANES] += v;
    }

    #[inline(always)]
    fn total(&self) -> f64 {
        self.0.iter().sum()
    }
}

/// Adds a row of receivers' increments `d` to elements' unshot radiosity `e` (RGB), and
/// to `sizes` the elements' new sizes |r| + |g| + |b| and to `sums` the increments: in
/// whole vectors of `LANES`, then the rest.
#[inline(always)]
fn add_row([er, eg, eb]: [&mut [f64]; 3], [dr, dg, db]: [&[f64]; 3], sizes: &mut Lanes, sums: [&mut Lanes; 3]) {
    let whole = er.len() / LANES * LANES;
    let [sr, sg, sb] = sums;
    for c in (0..whole).step_by(LANES) {
        let (er, eg, eb) = (&mut er[c..c + LANES], &mut eg[c..c + LANES], &mut eb[c..c + LANES]);
        let (dr, dg, db) = (&dr[c..c + LANES], &dg[c..c + LANES], &db[c..c + LANES]);
        for l in 0..LANES {
            er[l] += dr[l];
            eg[l] += dg[l];
            eb[l] += db[l];
            sizes.0[l] += er[l].abs() + eg[l].abs() + eb[l].abs();
            sr.0[l] += dr[l];
            sg.0[l] += dg[l];
            sb.0[l] += db[l];
        }
    }
    for i in whole..er.len() {
        er[i] += dr[i];
        eg[i] += dg[i];
        eb[i] += db[i];
        sizes.add(i, er[i].abs() + eg[i].abs() + eb[i].abs());
        sr.add(i, dr[i]);
        sg.add(i, dg[i]);
        sb.add(i, db[i]);
    }
}

/// Adds the same increment `inc` to a row of elements' unshot radiosity, and their new
/// sizes to `sizes`.
#[inline(always)]
fn add_constant([er, eg, eb]: [&mut [f64]; 3], inc: DVec3, sizes: &mut Lanes) {
    let whole = er.len() / LANES * LANES;
    for c in (0..whole).step_by(LANES) {
        let (er, eg, eb) = (&mut er[c..c + LANES], &mut eg[c..c + LANES], &mut eb[c..c + LANES]);
        for l in 0..LANES {
            er[l] += inc.x;
            eg[l] += inc.y;
            eb[l] += inc.z;
            sizes.0[l] += er[l].abs() + eg[l].abs() + eb[l].abs();
        }
    }
    for i in whole..er.len() {
        er[i] += inc.x;
        eg[i] += inc.y;
        eb[i] += inc.z;
        sizes.add(i, er[i].abs() + eg[i].abs() + eb[i].abs());
    }
}
