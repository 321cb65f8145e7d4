//! Four light clusters bounded against one gather cluster in one 4-wide SSE
//! pass (algorithms.md §3–4): the bound of [`super::bound::bound_pair`], lane
//! by lane the same arithmetic in the same order, so each lane's result is
//! the scalar bound's (tested for equality below; the scalar bound is tested
//! against the exact `M·G` of random members in `cut::bound`). Refinement
//! uses it when a step replaces a light node by its up to four grandchildren
//! (`cut::refine`), gathering the four nodes' bound data into
//! structure-of-arrays registers.
//!
//! The wide pass covers the common case: omni and oriented lights against a
//! gather cluster whose members reflect and transmit diffusely only (no
//! glossy or microfacet lobe, [`wide_applies`]; diffuse transmission, as in
//! the kitchen's blinds, is a second cosine pass below the surface); anything
//! else goes through the scalar bound lane by lane. SSE2 is part of baseline
//! x86-64, so no feature detection is needed; other targets use the scalar
//! bound.

use super::bound::{bound_pair, GatherBound};
use super::refine::CutNode;
use crate::lights::LightKind;
use crate::math::{Cone, CosFrame, Vec3};
#[cfg(target_arch = "x86_64")]
use std::f32::consts::FRAC_1_PI;

/// True if [`bound_pair4`] bounds clusters of `kind` against `g` in one SIMD
/// pass (else it calls the scalar bound per lane).
#[inline(always)]
pub fn wide_applies(g: &GatherBound, kind: LightKind) -> bool {
    cfg!(target_arch = "x86_64")
        && kind != LightKind::Directional
        && !g.ks_max.cmpgt(Vec3::ZERO).any()
        && !g.mf.present()
}

/// The scalar bound of one light node against `g` (what `cut::refine` calls
/// for a single pair).
#[inline(always)]
pub fn bound_node(g: &GatherBound, kind: LightKind, n: &CutNode, clamp2: f32) -> Vec3 {
    let lframe = CosFrame::unpack(&n.frame);
    let cone = Cone {
        axis: lframe.axis(),
        cos_half: n.cos_half,
    };
    bound_pair(g, kind, &n.bounds, &cone, &lframe, n.slab, n.clamp2(clamp2))
}

/// [`bound_node`] of the first `count` (1 to 4) of `nodes` against `g`;
/// lanes from `count` on are zero. `clamp2`: the squared VPL clamp distance
/// ([`CutNode::clamp2`] picks per node whether it applies).
#[inline]
pub fn bound_pair4(g: &GatherBound, kind: LightKind, nodes: [&CutNode; 4], count: usize, clamp2: f32) -> [Vec3; 4] {
    #[cfg(target_arch = "x86_64")]
    if wide_applies(g, kind) {
        return sse::bound4(g, kind, nodes, count, clamp2);
    }
    let mut out = [Vec3::ZERO; 4];
    for (o, n) in out.iter_mut().zip(nodes).take(count) {
        *o = bound_node(g, kind, n, clamp2);
    }
    out
}

/// Point lights in structure-of-arrays form, four lanes from `at` on:
/// positions, unit normals and squared clamp distances (0 for a light that
/// is not a VPL), each array padded so that four values can be read.
#[derive(Clone, Copy)]
pub struct PointLanes<'a> {
    /// Positions, by axis.
    pub p: [&'a [f32]; 3],
    /// Unit normals, by axis (unused for omni lights).
    pub n: [&'a [f32]; 3],
    /// Squared clamp distances.
    pub clamp2: &'a [f32],
}

/// [`crate::cut::bound::point_bounds`] of the four point lights of `kind`
/// (omni or oriented) at `lanes[at..at + 4]` against `g` (which must be a
/// [`wide_applies`] cluster) with bounding sphere `sphere`: per lane the
/// reflection and transmission factors, and whether the light lies outside
/// the sphere (else the factors are meaningless). Lane by lane the same
/// arithmetic as the scalar function (tested equal below).
#[inline]
pub fn point_bounds4(
    g: &GatherBound,
    sphere: (Vec3, f32),
    kind: LightKind,
    lanes: PointLanes,
    at: usize,
) -> ([f32; 4], [f32; 4], [bool; 4]) {
    #[cfg(target_arch = "x86_64")]
    {
        sse::points4(g, sphere, kind == LightKind::Oriented, lanes, at)
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        let (mut front, mut back, mut ok) = ([0.0; 4], [0.0; 4], [false; 4]);
        for k in 0..4 {
            let v = |a: [&[f32]; 3]| Vec3::new(a[0][at + k], a[1][at + k], a[2][at + k]);
            if let Some((f, b)) =
                crate::cut::bound::point_bounds(g, sphere, kind, v(lanes.p), v(lanes.n), lanes.clamp2[at + k])
            {
                (front[k], back[k], ok[k]) = (f, b, true);
            }
        }
        (front, back, ok)
    }
}

#[cfg(target_arch = "x86_64")]
pub(super) mod sse {
    use super::*;
    use std::arch::x86_64::*;
    use std::ops::{Add, Div, Mul, Sub};

    /// Four floats in an SSE register.
    #[derive(Clone, Copy)]
    struct F4(__m128);

    // SAFETY (every intrinsic below): SSE and SSE2 are part of the x86-64
    // baseline; the intrinsics only read and write registers.
    impl F4 {
        #[inline(always)]
        fn splat(x: f32) -> F4 {
            F4(unsafe { _mm_set1_ps(x) })
        }
        #[inline(always)]
        fn new(x: [f32; 4]) -> F4 {
            F4(unsafe { _mm_setr_ps(x[0], x[1], x[2], x[3]) })
        }
        #[inline(always)]
        fn to_array(self) -> [f32; 4] {
            let mut o = [0.0f32; 4];
            unsafe { _mm_storeu_ps(o.as_mut_ptr(), self.0) };
            o
        }
        /// `_mm_min_ps`: as `f32::min` for numbers.
        #[inline(always)]
        fn min(self, o: F4) -> F4 {
            F4(unsafe { _mm_min_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn max(self, o: F4) -> F4 {
            F4(unsafe { _mm_max_ps(self.0, o.0) })
        }
        /// `-x` (the sign bit flipped, as scalar negation).
        #[inline(always)]
        fn neg(self) -> F4 {
            F4(unsafe { _mm_xor_ps(self.0, _mm_set1_ps(-0.0)) })
        }
        #[inline(always)]
        fn abs(self) -> F4 {
            F4(unsafe { _mm_andnot_ps(_mm_set1_ps(-0.0), self.0) })
        }
        #[inline(always)]
        fn sqrt(self) -> F4 {
            F4(unsafe { _mm_sqrt_ps(self.0) })
        }
        #[inline(always)]
        fn lt(self, o: F4) -> F4 {
            F4(unsafe { _mm_cmplt_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn le(self, o: F4) -> F4 {
            F4(unsafe { _mm_cmple_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn gt(self, o: F4) -> F4 {
            F4(unsafe { _mm_cmpgt_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn ge(self, o: F4) -> F4 {
            F4(unsafe { _mm_cmpge_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn eq(self, o: F4) -> F4 {
            F4(unsafe { _mm_cmpeq_ps(self.0, o.0) })
        }
        #[inline(always)]
        fn or(self, o: F4) -> F4 {
            F4(unsafe { _mm_or_ps(self.0, o.0) })
        }
        /// Lanes of `a` where the mask `self` is set, else of `b`.
        #[inline(always)]
        fn select(self, a: F4, b: F4) -> F4 {
            F4(unsafe { _mm_or_ps(_mm_and_ps(self.0, a.0), _mm_andnot_ps(self.0, b.0)) })
        }
    }
    impl Add for F4 {
        type Output = F4;
        #[inline(always)]
        fn add(self, o: F4) -> F4 {
            F4(unsafe { _mm_add_ps(self.0, o.0) })
        }
    }
    impl Sub for F4 {
        type Output = F4;
        #[inline(always)]
        fn sub(self, o: F4) -> F4 {
            F4(unsafe { _mm_sub_ps(self.0, o.0) })
        }
    }
    impl Mul for F4 {
        type Output = F4;
        #[inline(always)]
        fn mul(self, o: F4) -> F4 {
            F4(unsafe { _mm_mul_ps(self.0, o.0) })
        }
    }
    impl Div for F4 {
        type Output = F4;
        #[inline(always)]
        fn div(self, o: F4) -> F4 {
            F4(unsafe { _mm_div_ps(self.0, o.0) })
        }
    }

    type V3 = [F4; 3];

    #[inline(always)]
    fn splat3(v: Vec3) -> V3 {
        [F4::splat(v.x), F4::splat(v.y), F4::splat(v.z)]
    }
    #[inline(always)]
    fn sub3(a: V3, b: V3) -> V3 {
        [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
    }

    /// `crate::math::slab_along`, lane by lane.
    #[inline(always)]
    fn slab_along(w: V3, axis: V3, slab: [F4; 2], bmin: V3, bmax: V3) -> [F4; 2] {
        let dw = sub3(w, axis);
        let cmin = |w: V3| {
            ((w[0] * bmin[0]).min(w[0] * bmax[0]) + (w[1] * bmin[1]).min(w[1] * bmax[1]))
                + (w[2] * bmin[2]).min(w[2] * bmax[2])
        };
        let cmax = |w: V3| {
            ((w[0] * bmin[0]).max(w[0] * bmax[0]) + (w[1] * bmin[1]).max(w[1] * bmax[1]))
                + (w[2] * bmin[2]).max(w[2] * bmax[2])
        };
        let lo = cmin(w).max(slab[0] + cmin(dw));
        let hi = cmax(w).min(slab[1] + cmax(dw));
        let mag = |k: usize| (w[k] * bmin[k]).abs().max((w[k] * bmax[k]).abs());
        let e = F4::splat(1e-6) * (lo.abs().max(hi.abs()) + ((mag(0) + mag(1)) + mag(2)));
        [lo - e, hi + e]
    }

    /// `CosFrame::max_cos_signed_in_box_capped`, lane by lane; `cols[i][k]`
    /// is component `i` of the frame's axis `k` (x, y, z).
    #[inline(always)]
    fn max_cos_capped(cols: &[V3; 3], bmin: V3, bmax: V3, zcap: F4) -> F4 {
        let zero = F4::splat(0.0);
        let (mut lo, mut hi) = ([zero; 3], [zero; 3]);
        for i in 0..3 {
            for k in 0..3 {
                let a = cols[i][k] * bmin[i];
                let c = cols[i][k] * bmax[i];
                lo[k] = lo[k] + a.min(c);
                hi[k] = hi[k] + a.max(c);
            }
        }
        let zmax = hi[2].min(zcap);
        let z2 = zmax * zmax;
        // Behind the plane: the negative bound.
        let (fx, fy) = (lo[0].abs().max(hi[0].abs()), lo[1].abs().max(hi[1].abs()));
        let r2n = fx * fx + fy * fy;
        let neg = (zmax / (r2n + z2).sqrt() * F4::splat(1.0 - 1e-5)).max(F4::splat(-1.0));
        // In front.
        let dx = lo[0].max(zero) - hi[0].min(zero);
        let dy = lo[1].max(zero) - hi[1].min(zero);
        let r2 = dx * dx + dy * dy;
        let pos = (zmax / (r2 + z2).sqrt() * F4::splat(1.0 + 1e-5)).min(F4::splat(1.0));
        let pos = r2.le(zero).select(F4::splat(1.0), pos);
        zmax.lt(zero).select(neg, zmax.eq(zero).select(zero, pos))
    }

    /// `cut::bound::widen_by_cone`, lane by lane (`cb`: the cone's cosine).
    #[inline(always)]
    fn widen(c: F4, cb: F4) -> F4 {
        let (zero, one) = (F4::splat(0.0), F4::splat(1.0));
        let sb = ((one - cb) * (one + cb)).max(zero).sqrt();
        let s = ((one - c) * (one + c)).max(zero).sqrt();
        // `clamp(0, 1)` as `f32::clamp` (a NaN stays NaN).
        let x = c * cb + s * sb + F4::splat(1e-4);
        let x = x.lt(zero).select(zero, x);
        let x = x.gt(one).select(one, x);
        let r = c.ge(cb).select(one, x);
        cb.ge(one).or(c.ge(one)).select(c.max(zero), r)
    }

    /// `1 − 1e-5` and the cosines' margin of [`crate::cut::bound::point_bounds`].
    pub(super) const DMIN_SCALE: f32 = 1.0 - 1e-5;

    /// `cos(max(0, θ − δ))` from `cos θ = c` and `δ`'s cosine and sine
    /// (`sd ≥ 0`: δ in [0, π]; else 1), plus 1e-4, clamped to [0, 1]: as
    /// `crate::cut::bound::cos_less`.
    #[inline(always)]
    fn cos_less(c: F4, cd: F4, sd: F4) -> F4 {
        let (zero, one) = (F4::splat(0.0), F4::splat(1.0));
        let s = ((one - c) * (one + c)).max(zero).sqrt();
        let x = c * cd + s * sd + F4::splat(1e-4);
        let x = x.lt(zero).select(zero, x);
        let x = x.gt(one).select(one, x);
        c.ge(cd).or(sd.lt(zero)).select(one, x)
    }

    /// [`super::point_bounds4`].
    #[inline(always)]
    pub(super) fn points4(
        g: &GatherBound,
        (c, r): (Vec3, f32),
        oriented: bool,
        l: super::PointLanes,
        at: usize,
    ) -> ([f32; 4], [f32; 4], [bool; 4]) {
        let (zero, one) = (F4::splat(0.0), F4::splat(1.0));
        let load = |a: &[f32]| {
            let a = &a[at..at + 4];
            F4::new([a[0], a[1], a[2], a[3]])
        };
        let v = [
            load(l.p[0]) - F4::splat(c.x),
            load(l.p[1]) - F4::splat(c.y),
            load(l.p[2]) - F4::splat(c.z),
        ];
        let d = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        let dmin = (d - F4::splat(r)) * F4::splat(DMIN_SCALE);
        let u = [v[0] / d, v[1] / d, v[2] / d];
        let sa = (F4::splat(r) / d).min(one);
        let ca = ((one - sa) * (one + sa)).max(zero).sqrt();
        let cos_l = if oriented {
            let ct = zero - (load(l.n[0]) * u[0] + load(l.n[1]) * u[1] + load(l.n[2]) * u[2]);
            cos_less(ct, ca, sa)
        } else {
            one
        };
        let a = g.normal_cone.axis;
        let cb = F4::splat(g.normal_cone.cos_half);
        let sb = ((one - cb) * (one + cb)).max(zero).sqrt();
        let cd = cb * ca - sb * sa;
        let sd = sb * ca + cb * sa;
        let cg = F4::splat(a.x) * u[0] + F4::splat(a.y) * u[1] + F4::splat(a.z) * u[2];
        let gfac = cos_l / (dmin * dmin).max(load(l.clamp2));
        let front = cos_less(cg, cd, sd) * gfac;
        let back = cos_less(zero - cg, cd, sd) * gfac;
        let ok = dmin.gt(zero).to_array();
        (front.to_array(), back.to_array(), ok.map(|m| m.to_bits() != 0))
    }

    /// [`bound_pair4`] for [`wide_applies`] pairs.
    #[inline(always)]
    pub(super) fn bound4(g: &GatherBound, kind: LightKind, n: [&CutNode; 4], count: usize, clamp2: f32) -> [Vec3; 4] {
        #[inline(always)]
        fn gather4(n: &[&CutNode; 4], f: impl Fn(&CutNode) -> f32) -> F4 {
            F4::new([f(n[0]), f(n[1]), f(n[2]), f(n[3])])
        }
        let lane = |f: fn(&CutNode) -> f32| gather4(&n, f);
        let lmin = [
            lane(|c| c.bounds.min.x),
            lane(|c| c.bounds.min.y),
            lane(|c| c.bounds.min.z),
        ];
        let lmax = [
            lane(|c| c.bounds.max.x),
            lane(|c| c.bounds.max.y),
            lane(|c| c.bounds.max.z),
        ];
        let lslab = [lane(|c| c.slab[0]), lane(|c| c.slab[1])];
        let fr = |j: usize| gather4(&n, |c| c.frame[j]);
        // Packed frame: column i is (frame[3i], frame[3i + 1], frame[3i + 2]).
        let lcols = [[fr(0), fr(1), fr(2)], [fr(3), fr(4), fr(5)], [fr(6), fr(7), fr(8)]];
        let b = [lcols[0][2], lcols[1][2], lcols[2][2]];
        let (gmin, gmax) = (splat3(g.bounds.min), splat3(g.bounds.max));
        let a = splat3(g.normal_cone.axis);
        let gslab = [F4::splat(g.slab[0]), F4::splat(g.slab[1])];
        let nc = g.nframe.cols();
        let ncols = [
            splat3(Vec3::from(nc[0])),
            splat3(Vec3::from(nc[1])),
            splat3(Vec3::from(nc[2])),
        ];

        // The material: cosine at the gather points over directions D = B_l − B_g.
        let (dmin, dmax) = (sub3(lmin, gmax), sub3(lmax, gmin));
        let ly = slab_along(a, b, lslab, lmin, lmax);
        let front = ly[1] - gslab[0];
        let cos_n = widen(
            max_cos_capped(&ncols, dmin, dmax, front),
            F4::splat(g.normal_cone.cos_half),
        );
        let t1 = F4::splat(FRAC_1_PI) * cos_n;
        // Diffuse transmission: the cosine below the surface, over −D.
        let has_kt = g.kt_max.max_element() > 0.0;
        let tb = if has_kt {
            let below = (
                [dmax[0].neg(), dmax[1].neg(), dmax[2].neg()],
                [dmin[0].neg(), dmin[1].neg(), dmin[2].neg()],
            );
            let cos_b = widen(
                max_cos_capped(&ncols, below.0, below.1, gslab[1] - ly[0]),
                F4::splat(g.normal_cone.cos_half),
            );
            F4::splat(FRAC_1_PI) * cos_b
        } else {
            F4::splat(0.0)
        };
        // The cosine at the lights, over −D.
        let one = F4::splat(1.0);
        let geo = if kind == LightKind::Oriented {
            let lcos = lane(|c| c.cos_half);
            let (bmin, bmax) = (sub3(gmin, lmax), sub3(gmax, lmin));
            let gx = slab_along(b, a, gslab, gmin, gmax);
            let geo = widen(max_cos_capped(&lcols, bmin, bmax, gx[1] - lslab[0]), lcos);
            lcos.gt(F4::splat(0.0)).select(geo, one)
        } else {
            one
        };
        // 1/d² (raised to the clamp for all-VPL clusters).
        let zero = F4::splat(0.0);
        let d = |k: usize| (lmin[k] - gmax[k]).max(gmin[k] - lmax[k]).max(zero);
        let (dx, dy, dz) = (d(0), d(1), d(2));
        let c2 = gather4(&n, |c| c.clamp2(clamp2));
        let d2 = (dx * dx + dy * dy + dz * dz).max(c2);
        let t2 = geo / d2;

        let (cos_n, t1, tb, geo, d2, t2) = (
            cos_n.to_array(),
            t1.to_array(),
            tb.to_array(),
            geo.to_array(),
            d2.to_array(),
            t2.to_array(),
        );
        let mut out = [Vec3::ZERO; 4];
        for i in 0..count {
            // The scalar bound's tail, as `bound_material_capped` and `bound_pair` end.
            let back = if has_kt { g.kt_max * tb[i] } else { Vec3::ZERO };
            let m = if cos_n[i] <= 0.0 {
                back
            } else {
                (g.kd_max * t1[i]).max(back)
            };
            if m == Vec3::ZERO || (kind == LightKind::Oriented && geo[i] <= 0.0) {
                continue;
            }
            out[i] = if d2[i] <= 0.0 { Vec3::INFINITY } else { m * t2[i] };
        }
        out
    }
}

/// True if [`point_bounds8`] runs here (the CPU has AVX).
#[inline]
pub fn point_bounds8_available() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// [`point_bounds4`] for eight lights at once (`lanes[at..at + 8]`; the
/// arrays padded so that eight values can be read): with AVX where the CPU
/// has it, the same operations lane by lane, so the same bits (tested equal
/// below); else two [`point_bounds4`] passes.
#[inline]
pub fn point_bounds8(
    g: &GatherBound,
    sphere: (Vec3, f32),
    kind: LightKind,
    lanes: PointLanes,
    at: usize,
) -> ([f32; 8], [f32; 8], [bool; 8]) {
    #[cfg(target_arch = "x86_64")]
    {
        if point_bounds8_available() {
            // SAFETY: the CPU has AVX (checked just above).
            return unsafe { avx::points8(g, sphere, kind == LightKind::Oriented, lanes, at) };
        }
    }
    let mut out = ([0.0; 8], [0.0; 8], [false; 8]);
    for half in 0..2 {
        let (f, b, o) = point_bounds4(g, sphere, kind, lanes, at + 4 * half);
        let r = 4 * half..4 * half + 4;
        out.0[r.clone()].copy_from_slice(&f);
        out.1[r.clone()].copy_from_slice(&b);
        out.2[r].copy_from_slice(&o);
    }
    out
}

#[cfg(target_arch = "x86_64")]
mod avx {
    use super::*;
    use std::arch::x86_64::*;

    /// Eight floats in an AVX register.
    #[derive(Clone, Copy)]
    struct F8(__m256);

    // SAFETY (every intrinsic below): these functions are only called from
    // `points8`, which requires AVX; the intrinsics only read and write
    // registers (and `load` reads eight floats of a slice, bounds-checked).
    impl F8 {
        #[inline]
        #[target_feature(enable = "avx")]
        fn splat(x: f32) -> F8 {
            F8(_mm256_set1_ps(x))
        }
        #[inline]
        #[target_feature(enable = "avx")]
        fn load(a: &[f32]) -> F8 {
            let a = &a[..8];
            F8(unsafe { _mm256_loadu_ps(a.as_ptr()) })
        }
        #[inline]
        #[target_feature(enable = "avx")]
        fn to_array(self) -> [f32; 8] {
            let mut o = [0.0f32; 8];
            unsafe { _mm256_storeu_ps(o.as_mut_ptr(), self.0) };
            o
        }
        #[inline]
        #[target_feature(enable = "avx")]
        fn sqrt(self) -> F8 {
            F8(_mm256_sqrt_ps(self.0))
        }
        /// Lanes of `a` where the mask `self` is set, else of `b`.
        #[inline]
        #[target_feature(enable = "avx")]
        fn select(self, a: F8, b: F8) -> F8 {
            F8(_mm256_or_ps(_mm256_and_ps(self.0, a.0), _mm256_andnot_ps(self.0, b.0)))
        }
    }

    /// Lane-wise operations of two registers, each one intrinsic.
    macro_rules! lanewise {
        ($($(#[$doc:meta])* $name:ident => $op:expr;)*) => {
            impl F8 {
                $(
                    $(#[$doc])*
                    #[inline]
                    #[target_feature(enable = "avx")]
                    fn $name(self, o: F8) -> F8 {
                        F8($op(self.0, o.0))
                    }
                )*
            }
        };
    }
    lanewise! {
        add => _mm256_add_ps;
        sub => _mm256_sub_ps;
        mul => _mm256_mul_ps;
        div => _mm256_div_ps;
        /// As `_mm_min_ps` (the second operand where either is NaN).
        min => _mm256_min_ps;
        max => _mm256_max_ps;
        /// As `_mm_cmplt_ps` (ordered); `gt` and `ge` likewise.
        lt => _mm256_cmp_ps::<_CMP_LT_OS>;
        gt => _mm256_cmp_ps::<_CMP_GT_OS>;
        ge => _mm256_cmp_ps::<_CMP_GE_OS>;
        or => _mm256_or_ps;
    }

    /// `sse::cos_less`, eight lanes.
    #[inline]
    #[target_feature(enable = "avx")]
    fn cos_less(c: F8, cd: F8, sd: F8) -> F8 {
        let (zero, one) = (F8::splat(0.0), F8::splat(1.0));
        let s = one.sub(c).mul(one.add(c)).max(zero).sqrt();
        let x = c.mul(cd).add(s.mul(sd)).add(F8::splat(1e-4));
        let x = x.lt(zero).select(zero, x);
        let x = x.gt(one).select(one, x);
        c.ge(cd).or(sd.lt(zero)).select(one, x)
    }

    /// `sse::points4`, eight lanes: the same operations in the same order.
    #[target_feature(enable = "avx")]
    pub(super) fn points8(
        g: &GatherBound,
        (c, r): (Vec3, f32),
        oriented: bool,
        l: super::PointLanes,
        at: usize,
    ) -> ([f32; 8], [f32; 8], [bool; 8]) {
        let (zero, one) = (F8::splat(0.0), F8::splat(1.0));
        let load = |a: &[f32]| F8::load(&a[at..]);
        let v = [
            load(l.p[0]).sub(F8::splat(c.x)),
            load(l.p[1]).sub(F8::splat(c.y)),
            load(l.p[2]).sub(F8::splat(c.z)),
        ];
        let d = v[0].mul(v[0]).add(v[1].mul(v[1])).add(v[2].mul(v[2])).sqrt();
        let dmin = d.sub(F8::splat(r)).mul(F8::splat(super::sse::DMIN_SCALE));
        let u = [v[0].div(d), v[1].div(d), v[2].div(d)];
        let sa = F8::splat(r).div(d).min(one);
        let ca = one.sub(sa).mul(one.add(sa)).max(zero).sqrt();
        let cos_l = if oriented {
            let dot = load(l.n[0])
                .mul(u[0])
                .add(load(l.n[1]).mul(u[1]))
                .add(load(l.n[2]).mul(u[2]));
            cos_less(zero.sub(dot), ca, sa)
        } else {
            one
        };
        let a = g.normal_cone.axis;
        let cb = F8::splat(g.normal_cone.cos_half);
        let sb = one.sub(cb).mul(one.add(cb)).max(zero).sqrt();
        let cd = cb.mul(ca).sub(sb.mul(sa));
        let sd = sb.mul(ca).add(cb.mul(sa));
        let cg = F8::splat(a.x)
            .mul(u[0])
            .add(F8::splat(a.y).mul(u[1]))
            .add(F8::splat(a.z).mul(u[2]));
        let gfac = cos_l.div(dmin.mul(dmin).max(load(l.clamp2)));
        let front = cos_less(cg, cd, sd).mul(gfac);
        let back = cos_less(zero.sub(cg), cd, sd).mul(gfac);
        let ok = dmin.gt(zero).to_array();
        (front.to_array(), back.to_array(), ok.map(|m| m.to_bits() != 0))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cut::refine::CutContext;
    use crate::math::{sample_uniform_sphere, Aabb, Rng, Vec2};
    use crate::scene::material::SurfaceBsdf;

    fn rand_dir(rng: &mut Rng) -> Vec3 {
        sample_uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()))
    }

    /// Random diffuse (or, a third of the time, glossy — the scalar
    /// fallback — or diffusely transmitting) gather cluster of 1–8 points
    /// around `centre`.
    fn rand_cluster(rng: &mut Rng, centre: Vec3) -> GatherBound {
        let r = [0.0, 0.01, 0.1, 0.5][(rng.next_u32() % 4) as usize];
        let base = rand_dir(rng);
        let spread = [0.0, 0.1, 0.5, 2.0][(rng.next_u32() % 4) as usize];
        let kind = rng.next_u32() % 6;
        let mut gb: Option<GatherBound> = None;
        for _ in 0..1 + rng.next_u32() % 8 {
            let p = centre + Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, rng.next_f32() - 0.5) * (2.0 * r);
            let n = (base + rand_dir(rng) * (rng.next_f32() * spread)).normalize();
            let wo = rand_dir(rng);
            let refl = (2.0 * n.dot(wo) * n - wo).normalize();
            let kd = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
            let bsdf = match kind {
                0 => SurfaceBsdf::reflective(kd, Vec3::splat(0.3), 20.0),
                1 => SurfaceBsdf {
                    kt: Vec3::splat(0.2),
                    ..SurfaceBsdf::reflective(kd, Vec3::ZERO, 0.0)
                },
                _ => SurfaceBsdf::reflective(kd, Vec3::ZERO, 0.0),
            };
            let one = GatherBound::point(p, n, refl, &bsdf);
            gb = Some(match gb {
                None => one,
                Some(g) => g.union(&one),
            });
        }
        gb.unwrap()
    }

    /// Every lane of the wide bound equals the scalar bound of its node (so
    /// it is as true a bound as the scalar one, which `cut::bound`'s tests
    /// check against the exact `M·G`), over the light-tree nodes of the
    /// Cornell box (omni, oriented, clamped VPL clusters and leaves) against
    /// random gather clusters inside and around the box, including the
    /// degenerate ones (a point, a cluster touching a light's box).
    #[test]
    fn wide_bound_equals_scalar_bound() {
        let crate::cut::refine::tests::Fixture {
            accel, lights, trees, ..
        } = crate::cut::refine::tests::fixture_with(2000);
        let ctx = CutContext::new(&accel, &lights, &trees);
        let scene_box: Aabb = lights
            .of(LightKind::Oriented)
            .iter()
            .fold(Aabb::EMPTY, |b, l| b.union(Aabb::point(l.position)));
        let mut rng = Rng::new(11, 0, 0);
        let (mut wide, mut nonzero) = (0, 0);
        // The box has only oriented lights; their nodes stand in for the
        // other kinds too (the bound reads only the node's data).
        let nodes = &ctx.nodes[LightKind::Oriented as usize];
        assert!(nodes.len() > 1000);
        for kind in [LightKind::Oriented, LightKind::Omni, LightKind::Directional] {
            for case in 0..20_000 {
                let e = scene_box.extent();
                let c = scene_box.min + Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * e * 1.2 - e * 0.1;
                // Now and then a gather cluster at a light's own position.
                let c = if case % 7 == 0 {
                    nodes[(rng.next_u32() as usize) % nodes.len()].position
                } else {
                    c
                };
                let g = rand_cluster(&mut rng, c);
                let count = 1 + (rng.next_u32() % 4) as usize;
                let pick = |rng: &mut Rng| &nodes[(rng.next_u32() as usize) % nodes.len()];
                let four = [pick(&mut rng), pick(&mut rng), pick(&mut rng), pick(&mut rng)];
                let clamp2 = [0.0, 0.0025, ctx.clamp2][(rng.next_u32() % 3) as usize];
                let got = bound_pair4(&g, kind, four, count, clamp2);
                wide += wide_applies(&g, kind) as u32;
                for i in 0..4 {
                    let want = if i < count {
                        bound_node(&g, kind, four[i], clamp2)
                    } else {
                        Vec3::ZERO
                    };
                    let same = (0..3).all(|k| got[i][k] == want[k] || (got[i][k].is_nan() && want[k].is_nan()));
                    assert!(same, "{kind:?} case {case} lane {i}: wide {} scalar {want}", got[i]);
                    nonzero += (want != Vec3::ZERO) as u32;
                }
            }
        }
        assert!(wide > 20_000 && nonzero > 20_000, "wide {wide}, nonzero {nonzero}");
    }

    /// The eight-wide AVX point bounds are those of two four-wide SSE passes,
    /// bit for bit (where the CPU has AVX; else there is nothing to compare).
    #[test]
    fn point_bounds8_equals_two_point_bounds4() {
        if !point_bounds8_available() {
            println!("no AVX here: point_bounds8 is not used");
            return;
        }
        let crate::cut::refine::tests::Fixture { lights, .. } = crate::cut::refine::tests::fixture_with(2000);
        let ls = lights.of(LightKind::Oriented);
        let scene_box: Aabb = ls.iter().fold(Aabb::EMPTY, |b, l| b.union(Aabb::point(l.position)));
        let mut rng = Rng::new(13, 0, 0);
        let mut compared = 0;
        for case in 0..5_000 {
            let e = scene_box.extent();
            let c = scene_box.min + Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * e * 1.2 - e * 0.1;
            let g = rand_cluster(&mut rng, c);
            if !wide_applies(&g, LightKind::Oriented) {
                continue;
            }
            let sphere = crate::cut::bound::gather_sphere(&g);
            let pick: [usize; 8] = std::array::from_fn(|_| (rng.next_u32() as usize) % ls.len());
            let clamp2 = [0.0, 0.0025, 0.05][(rng.next_u32() % 3) as usize];
            let pos = |k: usize| {
                if case % 5 == 0 && k == 3 {
                    sphere.0
                } else {
                    ls[pick[k]].position
                }
            };
            // Eight lanes, padded as the member leaves are.
            let soa = |f: &dyn Fn(usize) -> f32| -> Vec<f32> { (0..8).map(f).chain([0.0; 7]).collect() };
            let p: Vec<Vec<f32>> = (0..3).map(|a| soa(&|k| pos(k)[a])).collect();
            let n: Vec<Vec<f32>> = (0..3).map(|a| soa(&|k| ls[pick[k]].normal[a])).collect();
            let c2 = soa(&|_| clamp2);
            let lanes = PointLanes {
                p: [&p[0], &p[1], &p[2]],
                n: [&n[0], &n[1], &n[2]],
                clamp2: &c2,
            };
            for kind in [LightKind::Oriented, LightKind::Omni] {
                let (f8, b8, o8) = point_bounds8(&g, sphere, kind, lanes, 0);
                for half in 0..2 {
                    let (f4, b4, o4) = point_bounds4(&g, sphere, kind, lanes, 4 * half);
                    for k in 0..4 {
                        let i = 4 * half + k;
                        assert_eq!(o8[i], o4[k], "case {case} lane {i}");
                        if o4[k] {
                            assert_eq!(
                                (f8[i].to_bits(), b8[i].to_bits()),
                                (f4[k].to_bits(), b4[k].to_bits()),
                                "case {case} lane {i}"
                            );
                            compared += 1;
                        }
                    }
                }
            }
        }
        assert!(compared > 10_000, "{compared} lanes compared");
    }

    /// Every lane of [`point_bounds4`] equals the scalar
    /// [`crate::cut::bound::point_bounds`] of its light (which `cut::bound`'s
    /// tests check against the exact `M·G`): the Cornell box's lights, as
    /// oriented (clamped or not) and as omni lights, against random diffuse
    /// gather clusters in and around the box, lights inside a cluster's
    /// sphere included.
    #[test]
    fn point_bounds4_equals_scalar_point_bounds() {
        let crate::cut::refine::tests::Fixture { lights, .. } = crate::cut::refine::tests::fixture_with(2000);
        let ls = lights.of(LightKind::Oriented);
        let scene_box: Aabb = ls.iter().fold(Aabb::EMPTY, |b, l| b.union(Aabb::point(l.position)));
        let mut rng = Rng::new(12, 0, 0);
        let (mut outside, mut inside) = (0, 0);
        for case in 0..20_000 {
            let e = scene_box.extent();
            let c = scene_box.min + Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * e * 1.2 - e * 0.1;
            let g = rand_cluster(&mut rng, c);
            if !wide_applies(&g, LightKind::Oriented) {
                continue;
            }
            let sphere = crate::cut::bound::gather_sphere(&g);
            let pick: [usize; 4] = std::array::from_fn(|_| (rng.next_u32() as usize) % ls.len());
            let clamp2 = [0.0, 0.0025, 0.05][(rng.next_u32() % 3) as usize];
            // Now and then a light inside the cluster's sphere.
            let pos = |k: usize| {
                if case % 5 == 0 && k == 0 {
                    sphere.0
                } else {
                    ls[pick[k]].position
                }
            };
            let soa = |f: &dyn Fn(usize) -> f32| -> Vec<f32> { (0..4).map(f).collect() };
            let p: Vec<Vec<f32>> = (0..3).map(|a| soa(&|k| pos(k)[a])).collect();
            let n: Vec<Vec<f32>> = (0..3).map(|a| soa(&|k| ls[pick[k]].normal[a])).collect();
            let c2 = vec![clamp2; 4];
            let lanes = PointLanes {
                p: [&p[0], &p[1], &p[2]],
                n: [&n[0], &n[1], &n[2]],
                clamp2: &c2,
            };
            for kind in [LightKind::Oriented, LightKind::Omni] {
                let (front, back, ok) = point_bounds4(&g, sphere, kind, lanes, 0);
                for k in 0..4 {
                    let want = crate::cut::bound::point_bounds(&g, sphere, kind, pos(k), ls[pick[k]].normal, clamp2);
                    let got = ok[k].then_some((front[k], back[k]));
                    assert_eq!(got, want, "{kind:?} case {case} lane {k}");
                    if want.is_some() {
                        outside += 1;
                    } else {
                        inside += 1;
                    }
                }
            }
        }
        assert!(outside > 20_000 && inside > 1000, "outside {outside}, inside {inside}");
    }
}
