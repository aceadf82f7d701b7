//! The form-factor inner loop: Lambert's contour formula (as in [`super::formfactor`])
//! from a row of [`LANES`] receivers on one plane to one shooting polygon, written so the
//! compiler vectorises it across the receivers.
//!
//! Everything that depends only on the shooter and the receiving surface is done once per
//! shot and surface ([`Polygon::new`]): the shooter is expressed in the receiving plane's
//! own frame (receivers at z = 0, the plane's normal +z) and clipped to the part above the
//! plane (the clip is the same for every point of a plane). Per receiver there remain, per
//! polygon edge, a cross product, a square root, one division and an arctangent, which
//! is a polynomial here (to 7e-13 on [0, 1]) so that it vectorises.
//!
//! Numbers are `f64`: the closed-form tests ask for 1e-6 relative accuracy of single form
//! factors, which `f32`'s 6e-8 rounding, amplified by the formula's cancellation, does
//! not give. The speed comes from the width instead: 8 receivers at once with AVX-512,
//! 4 with AVX2, chosen at run time ([`Kernel::detect`], dispatched by `isa`); the variants
//! agree to a few ulps (AVX-512 refines approximate square roots and reciprocals, and
//! evaluates the arctangent by Horner's rule, the others by Estrin's), and each machine
//! uses one variant for all threads, so results never depend on the number of threads.

use std::f64::consts::{FRAC_PI_2, PI};

use glam::DVec3;

use super::isa;

/// Receivers per call.
pub const LANES: usize = 8;

/// A clipped convex polygon has at most this many vertices (a quadrilateral clipped by
/// one plane gains at most one; the slack covers round-off in the clip).
const MAX_VERTICES: usize = 8;

/// The clip plane sits this far (relative to the geometry's size) above the receiving
/// plane, as in `formfactor::point_to_polygon`: no clipped vertex is numerically on it.
const CLIP_EPS: f64 = 1e-12;

/// A shooting polygon in a receiving plane's frame, clipped to the half-space above the
/// plane, with its edge vectors; and the shooter's own plane (receivers behind it see
/// nothing: shooters are one-sided).
#[derive(Clone, Debug)]
pub struct Polygon {
    count: usize,
    /// Vertex k, with vertex `count` repeating vertex 0.
    px: [f64; MAX_VERTICES + 1],
    py: [f64; MAX_VERTICES + 1],
    pz: [f64; MAX_VERTICES + 1],
    /// Edge k = vertex k+1 - vertex k.
    ex: [f64; MAX_VERTICES],
    ey: [f64; MAX_VERTICES],
    ez: [f64; MAX_VERTICES],
    /// A receiver at local (x, y) is in front of the shooter when
    /// `front_x * x + front_y * y > front_c`.
    front_x: f64,
    front_y: f64,
    front_c: f64,
}

/// A receiving plane's frame: `origin`, unit axes `axis_x`, `axis_y` in the plane and its
/// unit normal.
#[derive(Clone, Copy, Debug)]
pub struct Frame {
    pub origin: DVec3,
    pub axis_x: DVec3,
    pub axis_y: DVec3,
    pub normal: DVec3,
}

impl Frame {
    pub fn local(&self, p: DVec3) -> DVec3 {
        let q = p - self.origin;
        DVec3::new(q.dot(self.axis_x), q.dot(self.axis_y), q.dot(self.normal))
    }

    pub fn local_dir(&self, d: DVec3) -> DVec3 {
        DVec3::new(d.dot(self.axis_x), d.dot(self.axis_y), d.dot(self.normal))
    }
}

impl Polygon {
    /// The shooter `corners` (a convex polygon of 3 to 7 vertices, counter-clockwise seen
    /// from its front, unit front normal `normal`) as seen from the plane of `frame`;
    /// `scale` is the size of the geometry (sets the clip margin). `None` if no part of
    /// it is above the plane (or it has another number of vertices).
    pub fn new(frame: &Frame, corners: &[DVec3], normal: DVec3, scale: f64) -> Option<Polygon> {
        let n = corners.len();
        if !(3..MAX_VERTICES).contains(&n) {
            return None;
        }
        let mut local = [DVec3::ZERO; MAX_VERTICES];
        for (l, &c) in local.iter_mut().zip(corners) {
            *l = frame.local(c);
        }
        let eps = CLIP_EPS * scale;
        let mut clipped = [DVec3::ZERO; MAX_VERTICES];
        let mut m = 0;
        for k in 0..n {
            let (a, b) = (local[k], local[(k + 1) % n]);
            let (da, db) = (a.z - eps, b.z - eps);
            // (A convex polygon of n < MAX_VERTICES vertices clips to at most n + 1; a
            // non-convex one, such as the L of `contact::uncovered_exact`, can cross the
            // plane more often: one that would not fit is refused, not overrun.)
            if da > 0.0 {
                *clipped.get_mut(m)? = a;
                m += 1;
            }
            if (da > 0.0) != (db > 0.0) {
                *clipped.get_mut(m)? = a + (da / (da - db)) * (b - a);
                m += 1;
            }
        }
        if m < 3 {
            return None;
        }
        let mut p = Polygon {
            count: m,
            px: [0.0; MAX_VERTICES + 1],
            py: [0.0; MAX_VERTICES + 1],
            pz: [0.0; MAX_VERTICES + 1],
            ex: [0.0; MAX_VERTICES],
            ey: [0.0; MAX_VERTICES],
            ez: [0.0; MAX_VERTICES],
            front_x: 0.0,
            front_y: 0.0,
            front_c: 0.0,
        };
        for k in 0..=m {
            let v = clipped[k % m];
            (p.px[k], p.py[k], p.pz[k]) = (v.x, v.y, v.z);
        }
        for k in 0..m {
            let e = clipped[(k + 1) % m] - clipped[k];
            (p.ex[k], p.ey[k], p.ez[k]) = (e.x, e.y, e.z);
        }
        // In front: normal . (x - corner0) > 0, with x = (x, y, 0) locally.
        let n = frame.local_dir(normal);
        (p.front_x, p.front_y, p.front_c) = (n.x, n.y, n.dot(local[0]));
        Some(p)
    }

    /// Whether it is the shooter's quadrilateral itself, above the plane (unclipped, or
    /// touching the plane along an edge or at a corner, clipped only by the margin).
    pub fn is_whole_quad(&self) -> bool {
        self.count == 4 && self.pz[..4].iter().all(|&z| z > 0.0)
    }
}

/// Fused or separate multiply-add: the same kernel source is compiled with hardware FMA
/// (for AVX2, under `isa::dispatch`) or without (portable).
trait Arith {
    fn fma(a: f64, b: f64, c: f64) -> f64;
}

struct Fused;
struct Separate;

impl Arith for Fused {
    #[inline(always)]
    fn fma(a: f64, b: f64, c: f64) -> f64 {
        a.mul_add(b, c)
    }
}

impl Arith for Separate {
    #[inline(always)]
    fn fma(a: f64, b: f64, c: f64) -> f64 {
        a * b + c
    }
}

/// atan(t) = t + t^3 P(t^2) for t in [0, 1]: P of degree 12, fitted (Lawson's weighted
/// least squares on Chebyshev nodes) to the arctangent's absolute error, at most 6.7e-13
/// (relative, 5.6e-12). A form factor sums three to eight such angles, each times a
/// cosine, over 2 pi: it is off by at most 1e-12. That is far below what any test or
/// figure asks (1e-6 of a form factor), and costs 13 multiply-adds, not the 19 of
/// SLEEF's 1-ulp `atan2k` (`cargo bench --bench solve -- kernel` measures the kernel).
/// Highest coefficient first.
const ATAN_COEFFICIENTS: [f64; 13] = [
    -0.000_246_809_222_261_390_46,
    0.002_029_686_738_592_939_6,
    -0.007_844_553_157_704_715,
    0.019_243_969_980_236_558,
    -0.034_483_382_144_775_025,
    0.049_853_448_162_388_195,
    -0.063_341_544_793_162_76,
    0.076_025_670_775_556_08,
    -0.090_739_096_448_741_81,
    0.111_089_653_571_552_05,
    -0.142_855_479_273_716_58,
    0.199_999_931_467_362_22,
    -0.333_333_332_258_538_9,
];

/// atan(t) for t in [0, 1]. The polynomial in t^2 by Estrin's scheme: pairs, then pairs
/// of pairs, with t^4 and t^8 computed alongside: six operations deep instead of
/// Horner's fourteen (the kernel's loop waits on this chain more than it computes).
#[inline(always)]
fn atan01<A: Arith>(t: f64) -> f64 {
    // a[k] is the coefficient of x^k, x = t^2.
    const C: [f64; 13] = ATAN_COEFFICIENTS;
    let a = |k: usize| C[12 - k];
    let x = t * t;
    let x2 = x * x;
    let x4 = x2 * x2;
    let x8 = x4 * x4;
    let q = |k: usize| A::fma(a(k + 1), x, a(k));
    let r0 = A::fma(q(2), x2, q(0));
    let r1 = A::fma(q(6), x2, q(4));
    let r2 = A::fma(q(10), x2, q(8));
    let s0 = A::fma(r1, x4, r0);
    let s1 = A::fma(a(12), x4, r2);
    let u = A::fma(s1, x8, s0);
    A::fma(u * x, t, t)
}

/// Form factors from receivers at local (x[l], y[l], 0) with normal +z to `poly`.
#[inline(always)]
fn row<A: Arith>(poly: &Polygon, x: &[f64; LANES], y: &[f64; LANES], out: &mut [f64; LANES]) {
    let mut sum = [0.0f64; LANES];
    for k in 0..poly.count {
        let (px, py, pz) = (poly.px[k], poly.py[k], poly.pz[k]);
        let (qx, qy, qz) = (poly.px[k + 1], poly.py[k + 1], poly.pz[k + 1]);
        let (ex, ey, ez) = (poly.ex[k], poly.ey[k], poly.ez[k]);
        for l in 0..LANES {
            // R_k = P_k - x and R_k+1; R_k x R_k+1 = R_k x E_k, better conditioned.
            let ax = px - x[l];
            let ay = py - y[l];
            let bx = qx - x[l];
            let by = qy - y[l];
            let cx = A::fma(ay, ez, -(pz * ey));
            let cy = A::fma(pz, ex, -(ax * ez));
            let cz = A::fma(ax, ey, -(ay * ex));
            let c2 = A::fma(cx, cx, A::fma(cy, cy, cz * cz));
            let d = A::fma(ax, bx, A::fma(ay, by, pz * qz));
            let r = c2.sqrt();
            // theta = atan2(r, d) in [0, pi], from atan on [0, 1].
            let ad = d.abs();
            // (As max and min, not as selects on `r > ad`: LLVM carries such selects
            // through the arithmetic below and computes the division and the arctangent
            // for both cases.)
            let big = r.max(ad);
            let small = r.min(ad);
            let inv = 1.0 / (big * r);
            let t = small * r * inv; // small / big
            let w = cz * big * inv; // n . c / |c|
            let mut theta = atan01::<A>(t);
            theta = if r > ad { FRAC_PI_2 - theta } else { theta };
            theta = if d < 0.0 { PI - theta } else { theta };
            // A zero cross product: x, R_k, R_k+1 collinear; the edge contributes 0.
            let term = if r > 0.0 { theta * w } else { 0.0 };
            sum[l] += term;
        }
    }
    for l in 0..LANES {
        let front = A::fma(poly.front_x, x[l], poly.front_y * y[l]) > poly.front_c;
        let f = -sum[l] * (0.5 / PI);
        // Written positively so that NaN gives 0.
        out[l] = if front && f > 0.0 { f } else { 0.0 };
    }
}

pub use super::isa::Kernel;

impl Kernel {
    /// Form factors from `LANES` receivers at local `(x, y)` to `poly` into `out`.
    #[inline]
    pub fn row(self, poly: &Polygon, x: &[f64; LANES], y: &[f64; LANES], out: &mut [f64; LANES]) {
        isa::dispatch(
            self,
            #[inline(always)]
            |isa| match isa {
                Kernel::Portable => row::<Separate>(poly, x, y, out),
                #[cfg(target_arch = "x86_64")]
                Kernel::Avx2 => row::<Fused>(poly, x, y, out),
                // SAFETY: `dispatch` passes `Avx512` only where the CPU has its features.
                #[cfg(target_arch = "x86_64")]
                Kernel::Avx512 => unsafe { row_avx512(poly, x, y, out) },
            },
        )
    }
}

/// AVX-512, written out: the square root and the division of each edge (the divider is
/// this loop's bottleneck) become approximate reciprocals refined by two Newton steps
/// (14 bits to 28 to 56: full precision, within an ulp or two), which run on the FMA
/// units. Its own `target_feature` lets it call the intrinsics; `Kernel::row` reaches it
/// through `isa::dispatch` like the other variants.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx512f,avx2,fma")]
fn row_avx512(poly: &Polygon, x: &[f64; LANES], y: &[f64; LANES], out: &mut [f64; LANES]) {
    use std::arch::x86_64::*;
    const C: [f64; 13] = ATAN_COEFFICIENTS;
    // SAFETY: `x`, `y` and `out` are arrays of exactly 8 f64, what a 512-bit access reads.
    let (xv, yv) = unsafe { (_mm512_loadu_pd(x.as_ptr()), _mm512_loadu_pd(y.as_ptr())) };
    let zero = _mm512_setzero_pd();
    let half = _mm512_set1_pd(0.5);
    let three_halves = _mm512_set1_pd(1.5);
    let two = _mm512_set1_pd(2.0);
    let mut sum = zero;
    for k in 0..poly.count {
        let (px, py, pz) = (poly.px[k], poly.py[k], poly.pz[k]);
        let (qx, qy, qz) = (poly.px[k + 1], poly.py[k + 1], poly.pz[k + 1]);
        let (ex, ey, ez) = (poly.ex[k], poly.ey[k], poly.ez[k]);
        let ax = _mm512_sub_pd(_mm512_set1_pd(px), xv);
        let ay = _mm512_sub_pd(_mm512_set1_pd(py), yv);
        let bx = _mm512_sub_pd(_mm512_set1_pd(qx), xv);
        let by = _mm512_sub_pd(_mm512_set1_pd(qy), yv);
        let cx = _mm512_fmsub_pd(ay, _mm512_set1_pd(ez), _mm512_set1_pd(pz * ey));
        let cy = _mm512_fnmadd_pd(ax, _mm512_set1_pd(ez), _mm512_set1_pd(pz * ex));
        let cz = _mm512_fmsub_pd(ax, _mm512_set1_pd(ey), _mm512_mul_pd(ay, _mm512_set1_pd(ex)));
        let c2 = _mm512_fmadd_pd(cx, cx, _mm512_fmadd_pd(cy, cy, _mm512_mul_pd(cz, cz)));
        let d = _mm512_fmadd_pd(ax, bx, _mm512_fmadd_pd(ay, by, _mm512_set1_pd(pz * qz)));
        // 1 / |c|.
        let mut ir = _mm512_rsqrt14_pd(c2);
        for _ in 0..2 {
            let h = _mm512_mul_pd(_mm512_mul_pd(half, c2), _mm512_mul_pd(ir, ir));
            ir = _mm512_mul_pd(ir, _mm512_sub_pd(three_halves, h));
        }
        let r = _mm512_mul_pd(c2, ir);
        let ad = _mm512_abs_pd(d);
        // 1 / |d|.
        let mut id = _mm512_rcp14_pd(ad);
        for _ in 0..2 {
            id = _mm512_mul_pd(id, _mm512_fnmadd_pd(ad, id, two));
        }
        let r_big = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(r, ad);
        // min / max of r and |d|.
        let t = _mm512_mask_blend_pd(r_big, _mm512_mul_pd(r, id), _mm512_mul_pd(ad, ir));
        let w = _mm512_mul_pd(cz, ir);
        let t2 = _mm512_mul_pd(t, t);
        let mut u = _mm512_set1_pd(C[0]);
        for &c in &C[1..] {
            u = _mm512_fmadd_pd(u, t2, _mm512_set1_pd(c));
        }
        let mut theta = _mm512_fmadd_pd(_mm512_mul_pd(u, t2), t, t);
        theta = _mm512_mask_sub_pd(theta, r_big, _mm512_set1_pd(FRAC_PI_2), theta);
        let d_neg = _mm512_cmp_pd_mask::<_CMP_LT_OQ>(d, zero);
        theta = _mm512_mask_sub_pd(theta, d_neg, _mm512_set1_pd(PI), theta);
        // A zero cross product: the edge contributes 0 (its lanes hold NaN, unselected).
        let r_pos = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(r, zero);
        sum = _mm512_mask_add_pd(sum, r_pos, sum, _mm512_mul_pd(theta, w));
    }
    let lhs = _mm512_fmadd_pd(_mm512_set1_pd(poly.front_x), xv, _mm512_mul_pd(_mm512_set1_pd(poly.front_y), yv));
    let front = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(lhs, _mm512_set1_pd(poly.front_c));
    let f = _mm512_mul_pd(sum, _mm512_set1_pd(-0.5 / PI));
    let positive = _mm512_cmp_pd_mask::<_CMP_GT_OQ>(f, zero);
    let result = _mm512_maskz_mov_pd(front & positive, f);
    // SAFETY: as above.
    unsafe { _mm512_storeu_pd(out.as_mut_ptr(), result) };
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solve::formfactor::point_to_polygon;

    fn frame(origin: DVec3, axis_x: DVec3, normal: DVec3) -> Frame {
        let axis_x = axis_x.normalize();
        let normal = normal.normalize();
        Frame { origin, axis_x, axis_y: normal.cross(axis_x), normal }
    }

    use crate::solve::test_rng::rng;

    /// A random receiving plane (`f`: at `origin`, with `normal`) and a random
    /// parallelogram near it (corner `p0`, edges `e1`, `e2`, normal `sn`), partly below
    /// the plane in some cases (clipped); `None` for a nearly degenerate one.
    struct Case {
        f: Frame,
        origin: DVec3,
        normal: DVec3,
        p0: DVec3,
        e1: DVec3,
        e2: DVec3,
        sn: DVec3,
    }

    fn random_case(next: &mut impl FnMut() -> f64) -> Option<Case> {
        let origin = DVec3::new(next(), next(), next()) * 4.0 - 2.0;
        let normal = (DVec3::new(next(), next(), next()) - 0.5).normalize();
        let f = frame(origin, normal.any_orthonormal_vector(), normal);
        let p0 = origin + normal * (next() * 2.0 - 0.3) + (DVec3::new(next(), next(), next()) - 0.5) * 3.0;
        let e1 = (DVec3::new(next(), next(), next()) - 0.5) * 2.0;
        let e2 = (DVec3::new(next(), next(), next()) - 0.5) * 2.0;
        let cross = e1.cross(e2);
        (cross.length() >= 1e-3).then(|| Case { f, origin, normal, p0, e1, e2, sn: cross.normalize() })
    }

    #[test]
    fn atan_polynomial_is_accurate_on_the_unit_interval() {
        for k in 0..=10_000 {
            let t = f64::from(k) / 10_000.0;
            let err = (atan01::<Separate>(t) - t.atan()).abs();
            assert!(err <= 6.8e-13, "{t}: {err:e}");
            assert!((atan01::<Fused>(t) - t.atan()).abs() <= 6.8e-13);
        }
    }

    #[test]
    fn every_variant_matches_the_reference_form_factor() {
        let mut next = rng(0x5EED_1234_ABCD_0001);
        let mut checked = 0;
        let kernels = [Kernel::Portable, Kernel::detect()];
        for case in 0..400 {
            let Some(Case { f, origin, normal, p0, e1, e2, sn }) = random_case(&mut next) else { continue };
            let corners = [p0, p0 + e1, p0 + e1 + e2, p0 + e2];
            let Some(poly) = Polygon::new(&f, &corners, sn, 10.0) else { continue };
            let mut x = [0.0; LANES];
            let mut y = [0.0; LANES];
            for l in 0..LANES {
                x[l] = next() * 3.0 - 1.5;
                y[l] = next() * 3.0 - 1.5;
            }
            for kernel in kernels {
                let mut out = [0.0; LANES];
                kernel.row(&poly, &x, &y, &mut out);
                for l in 0..LANES {
                    let p = origin + f.axis_x * x[l] + f.axis_y * y[l];
                    let want = point_to_polygon(p, normal, &corners, sn);
                    let tol = 1e-9 * want.abs() + 1e-12;
                    assert!((out[l] - want).abs() <= tol, "case {case} lane {l}: {} vs {want}", out[l]);
                    checked += usize::from(want > 0.0);
                }
            }
        }
        assert!(checked > 1000, "too few non-zero cases: {checked}");
    }

    #[test]
    fn a_non_convex_polygon_sees_as_much_as_its_convex_pieces_together() {
        // An L (a unit square less its upper right quarter, six vertices) over random
        // receiving planes, clipped by them in some cases: its form factor from each
        // receiver must be the sum of its two rectangles' (the scalar reference, which
        // clips each).
        let mut next = rng(0x5EED_1234_ABCD_0002);
        let mut checked = 0;
        for case in 0..400 {
            let Some(Case { f, origin, normal, p0, e1, e2, sn }) = random_case(&mut next) else { continue };
            let at = |s: f64, t: f64| p0 + s * e1 + t * e2;
            let l = [at(0.0, 0.0), at(1.0, 0.0), at(1.0, 0.5), at(0.5, 0.5), at(0.5, 1.0), at(0.0, 1.0)];
            let lower = [at(0.0, 0.0), at(1.0, 0.0), at(1.0, 0.5), at(0.0, 0.5)];
            let upper = [at(0.0, 0.5), at(0.5, 0.5), at(0.5, 1.0), at(0.0, 1.0)];
            let poly = Polygon::new(&f, &l, sn, 10.0);
            for _ in 0..LANES {
                let (x, y) = (next() * 3.0 - 1.5, next() * 3.0 - 1.5);
                let p = origin + f.axis_x * x + f.axis_y * y;
                let want = point_to_polygon(p, normal, &lower, sn) + point_to_polygon(p, normal, &upper, sn);
                let mut out = [0.0; LANES];
                if let Some(poly) = &poly {
                    Kernel::detect().row(poly, &[x; LANES], &[y; LANES], &mut out);
                }
                let tol = 1e-9 * want.abs() + 1e-12;
                assert!((out[0] - want).abs() <= tol, "case {case}: {} vs {want}", out[0]);
                checked += usize::from(want > 0.0);
            }
        }
        assert!(checked > 1000, "too few non-zero cases: {checked}");
    }
}
