//! A conservative bound of the GGX microfacet lobe's `M = f·cos θi`
//! (`scene::microfacet`) over a cluster of gather points and a box of light
//! directions (algorithms.md §3; docs/accuracy.md, "Materials").
//!
//! With the shading normal `n`, view `wo`, light direction `wi` and half
//! vector `h`, `M = tint · F(wo·h) · D(h) · G(wo, wi) / (4 cos θo)`. Each factor
//! is bounded on its own:
//!
//! * **Half-vector angle.** `wi` is `wo` turned half a turn about `h`, the
//!   mirror direction `r` is `wo` turned half a turn about `n`; the two half
//!   turns compose to a rotation by `2θh`, so `∠(wi, r) ≤ 2θh`. The existing
//!   mirror-direction cone bound gives `cos ∠(wi, r) ≤ cos_r`, hence
//!   `cos θh ≤ c = sqrt((1 + cos_r)/2)`.
//! * **D.** `D = 1/(π αx αy cos⁴θ (1 + tan²θ (cos²φ/αx² + sin²φ/αy²))²)`; the
//!   bracket is at least `1 + tan²θ/A²` with `A = max(αx, αy)` and
//!   `αx αy ≥ a·A`, `a` the cluster's smallest `min(αx, αy)`, so
//!   `D ≤ 1/(π a) · A³/(c²A² + s²)²` (`s² = 1 − c²`; decreasing in θ for `A ≤ 1`).
//!   Over the cluster's range of `A` the right side peaks at `A = √3·s/c`, so
//!   it is taken at that value clamped to the range. For one isotropic point
//!   this is `D` at the smallest reachable θh, exactly.
//! * **G / cos θo.** `G ≤ G1(wo)` and `G1(wo)/cos θo = 2/(cos θo + sqrt(cos²θo + α(φ)² sin²θo))`,
//!   decreasing in `cos θo` and in `α(φ) ≥ a`: taken at the cluster's smallest
//!   `cos θo` and `a`.
//! * **F.** `wo·h = cos(∠(wo, wi)/2)` and `cos ∠(wo, wi) ≥ −m`, `m` the bound
//!   of the cosine between `−wo` (a cone) and the direction box. The Fresnel
//!   curves used (dielectric from outside, Schlick, conductors) are largest at
//!   an end of any interval `[c0, 1]` of `cos` (they fall from grazing, a
//!   conductor's may dip first, then rise), so each member stores
//!   `tint·max(F(c0), F(1))` at a few `c0` ([`F_COS`]) and the cluster their
//!   maxima; the bound uses the largest `c0` below `wo·h`'s lower bound.
//!
//! Tested against the exact `M` of random members (isotropic, anisotropic,
//! α down to 1e-3) in this module's tests and through `cut::bound`'s.

use crate::cut::bound::{max_cos_in_frame, widen_by_cone};
use crate::gather::tree::GatherBound;
use crate::math::{Aabb, Cone, CosFrame, Vec3};
use crate::scene::material::SurfaceBsdf;
use std::f32::consts::PI;

/// The cosines `c0` at which the Fresnel maxima over `[c0, 1]` are stored.
pub const F_COS: [f32; 5] = [0.0, 0.4, 0.6, 0.8, 0.95];

/// What the bound needs of a cluster's microfacet lobes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MicrofacetBound {
    /// Per entry of [`F_COS`]: the largest `tint·F(cos)` for `cos ≥ F_COS[k]`
    /// over the members; all zero when no member has a lobe.
    pub f_hi: [Vec3; 5],
    /// Smallest `min(αx, αy)`.
    pub a_min: f32,
    /// Smallest `max(αx, αy)`.
    pub big_lo: f32,
    /// Largest `max(αx, αy)`.
    pub big_hi: f32,
    /// Smallest `n·wo`.
    pub cos_o_min: f32,
    /// Cone of the view directions `wo`.
    pub wo_cone: Cone,
    /// Frame about `−wo_cone.axis`.
    pub neg_wo_frame: CosFrame,
}

impl MicrofacetBound {
    /// No lobe.
    pub fn none() -> Self {
        MicrofacetBound {
            f_hi: [Vec3::ZERO; 5],
            a_min: 1.0,
            big_lo: 1.0,
            big_hi: 1.0,
            cos_o_min: 1.0,
            wo_cone: Cone::direction(Vec3::Z),
            neg_wo_frame: CosFrame::new(-Vec3::Z),
        }
    }
    /// True when some member has a lobe.
    #[inline]
    pub fn present(&self) -> bool {
        self.f_hi[0].max_element() > 0.0
    }
    /// The bound data of one gather point (shading normal `ns`, mirror direction `refl` of its view).
    pub fn point(ns: Vec3, refl: Vec3, bsdf: &SurfaceBsdf) -> Self {
        let mf = &bsdf.mf;
        if !mf.present() {
            return MicrofacetBound::none();
        }
        // refl = 2(n·wo)n − wo, so wo = 2(n·refl)n − refl.
        let cos_o = ns.dot(refl);
        let wo = (2.0 * cos_o * ns - refl).normalize_or_zero();
        let f1 = mf.fresnel.eval(1.0);
        let f_hi = F_COS.map(|c| mf.tint * mf.fresnel.eval(c).max(f1));
        let wo_cone = Cone::direction(wo);
        MicrofacetBound {
            f_hi,
            a_min: mf.alpha_x.min(mf.alpha_y),
            big_lo: mf.alpha_max(),
            big_hi: mf.alpha_max(),
            cos_o_min: cos_o.clamp(0.0, 1.0),
            wo_cone,
            neg_wo_frame: CosFrame::new(-wo_cone.axis),
        }
    }
    /// The bound data of the union of two clusters.
    pub fn union(&self, o: &MicrofacetBound) -> Self {
        if !o.present() {
            return *self;
        }
        if !self.present() {
            return *o;
        }
        let mut f_hi = self.f_hi;
        for (a, b) in f_hi.iter_mut().zip(o.f_hi) {
            *a = a.max(b);
        }
        let wo_cone = self.wo_cone.union(o.wo_cone);
        MicrofacetBound {
            f_hi,
            a_min: self.a_min.min(o.a_min),
            big_lo: self.big_lo.min(o.big_lo),
            big_hi: self.big_hi.max(o.big_hi),
            cos_o_min: self.cos_o_min.min(o.cos_o_min),
            wo_cone,
            neg_wo_frame: CosFrame::new(-wo_cone.axis),
        }
    }
}

/// Upper bound of the microfacet lobes' `M` over cluster `g` for light
/// directions in box `dirs` (vectors from gather points to lights). The caller
/// has already checked that some direction is above the surface.
#[inline]
pub fn bound_microfacet(g: &GatherBound, dirs: &Aabb) -> Vec3 {
    let b = &g.mf;
    if !b.present() {
        return Vec3::ZERO;
    }
    // Half-vector angle, from the mirror-direction cone.
    let cos_r = widen_by_cone(max_cos_in_frame(&g.rframe, dirs), &g.refl_cone);
    let c2 = (0.5 * (1.0 + cos_r)).min(1.0);
    let s2 = 1.0 - c2;
    // D at the worst roughness of the cluster's range.
    let a_star = if c2 > 0.0 { (3.0 * s2 / c2).sqrt() } else { b.big_hi };
    let a = a_star.clamp(b.big_lo, b.big_hi);
    let q = c2 * a * a + s2;
    let d = if q > 0.0 {
        a * a * a / (PI * b.a_min * q * q)
    } else {
        f32::INFINITY
    };
    // G1(wo)/cos θo.
    let co = b.cos_o_min;
    let g1 = 2.0 / (co + (co * co + b.a_min * b.a_min * (1.0 - co * co)).sqrt());
    // Fresnel: wo·h ≥ sqrt((1 − m)/2).
    let m = widen_by_cone(max_cos_in_frame(&b.neg_wo_frame, dirs), &b.wo_cone);
    let oh = (0.5 * (1.0 - m)).max(0.0).sqrt();
    let mut f = b.f_hi[0];
    for (k, c0) in F_COS.iter().enumerate().skip(1) {
        if oh >= *c0 {
            f = b.f_hi[k];
        }
    }
    f * (0.25 * d * g1)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{sample_uniform_sphere, Rng, Vec2};
    use crate::scene::material::{Fresnel, MicrofacetLobe};

    fn rand_dir(rng: &mut Rng) -> Vec3 {
        sample_uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()))
    }
    fn rand_in(rng: &mut Rng, c: Vec3, r: f32) -> Vec3 {
        c + Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, rng.next_f32() - 0.5) * (2.0 * r)
    }
    fn rand_alpha(rng: &mut Rng) -> f32 {
        [1e-3, 0.01, 0.05, 0.1, 0.3, 0.7, 1.0][(rng.next_u32() % 7) as usize] * (0.5 + rng.next_f32()).min(1.0)
    }
    fn rand_fresnel(rng: &mut Rng) -> Fresnel {
        match rng.next_u32() % 4 {
            0 => Fresnel::One,
            1 => Fresnel::Dielectric {
                eta: 1.0 + 1.5 * rng.next_f32(),
            },
            2 => Fresnel::Schlick {
                f0: Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()),
            },
            _ => Fresnel::Conductor {
                eta: Vec3::new(
                    0.1 + 2.0 * rng.next_f32(),
                    0.1 + 2.0 * rng.next_f32(),
                    0.1 + 2.0 * rng.next_f32(),
                ),
                k: Vec3::new(5.0 * rng.next_f32(), 5.0 * rng.next_f32(), 5.0 * rng.next_f32()),
            },
        }
    }

    #[test]
    fn fresnel_is_largest_at_an_end_of_every_interval() {
        let mut rng = Rng::new(3, 0, 0);
        for _ in 0..20_000 {
            let f = rand_fresnel(&mut rng);
            let c0 = rng.next_f32();
            let hi = f.eval(c0).max(f.eval(1.0));
            for _ in 0..16 {
                let c = c0 + (1.0 - c0) * rng.next_f32();
                assert!(
                    f.eval(c).cmple(hi + Vec3::splat(1e-5)).all(),
                    "{f:?}: F({c}) > max(F({c0}), F(1))"
                );
            }
        }
    }

    /// Random clusters of 1–4 gather points with microfacet lobes (isotropic,
    /// anisotropic, α from 1e-3 to 1) and random direction boxes: the bound
    /// covers the exact `M` of every member and direction, and is tight
    /// (within 2x) somewhere.
    fn check(max_gather: u32, anisotropic: bool, seed: u64) {
        let mut rng = Rng::new(seed, max_gather as u64, anisotropic as u64);
        let mut worst = 0.0f32;
        for case in 0..100_000 {
            let ng = 1 + rng.next_u32() % max_gather;
            let base_n = rand_dir(&mut rng);
            let spread = if rng.next_f32() < 0.3 {
                0.0
            } else {
                rng.next_f32() * 0.5
            };
            let mut members = Vec::new();
            let mut gb: Option<GatherBound> = None;
            for _ in 0..ng {
                let n = (base_n + rand_dir(&mut rng) * spread).normalize();
                let mut wo = rand_dir(&mut rng);
                if wo.dot(n) < 0.0 {
                    wo = -wo;
                }
                let refl = (2.0 * n.dot(wo) * n - wo).normalize();
                let ax = rand_alpha(&mut rng);
                let ay = if anisotropic { rand_alpha(&mut rng) } else { ax };
                let tint = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
                let mut bsdf = SurfaceBsdf::reflective(Vec3::ZERO, Vec3::ZERO, 0.0);
                bsdf.mf = MicrofacetLobe::new(ax, ay, rand_fresnel(&mut rng), tint);
                let one = GatherBound::point(Vec3::ZERO, n, refl, &bsdf);
                gb = Some(match gb {
                    None => one,
                    Some(g) => g.union(&one),
                });
                members.push((n, wo, bsdf));
            }
            let gb = gb.unwrap();
            // Direction box: around the mirror direction of a member half the time.
            let centre = if rng.next_f32() < 0.5 {
                let (n, wo, _) = members[0];
                2.0 * n.dot(wo) * n - wo
            } else {
                rand_dir(&mut rng)
            };
            let r = rng.next_f32() * [0.0, 0.02, 0.1, 0.5][(rng.next_u32() % 4) as usize];
            let dirs = Aabb::point(rand_in(&mut rng, centre, r)).grow(rand_in(&mut rng, centre, r));
            let bound = bound_microfacet(&gb, &dirs);
            for &(n, wo, bsdf) in &members {
                for _ in 0..4 {
                    let t = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
                    let v = dirs.min + (dirs.max - dirs.min) * t;
                    if v.length_squared() <= 1e-12 {
                        continue;
                    }
                    let wi = v.normalize();
                    let exact = bsdf.mf.eval_m(n, wo, wi);
                    let ok = exact.cmple(bound * (1.0 + 1e-3) + Vec3::splat(1e-6)).all();
                    assert!(
                        ok,
                        "case {case}: exact {exact} > bound {bound}\n n {n} wo {wo} wi {wi} {:?}\n {:?}",
                        bsdf.mf, gb.mf
                    );
                    if bound.max_element() > 0.0 && bound.is_finite() {
                        worst = worst.max(exact.max_element() / bound.max_element());
                    }
                }
            }
        }
        assert!(worst > 0.5, "bound never within 2x of exact (worst ratio {worst})");
    }

    #[test]
    fn bound_is_conservative_for_single_isotropic_points() {
        check(1, false, 1);
    }
    #[test]
    fn bound_is_conservative_for_single_anisotropic_points() {
        check(1, true, 2);
    }
    #[test]
    fn bound_is_conservative_for_clusters() {
        check(4, false, 3);
        check(4, true, 4);
    }

    #[test]
    fn bound_equals_peak_for_a_light_at_the_mirror_direction() {
        // One isotropic point, one direction exactly at the mirror direction: D is
        // at its peak, so the bound is within the F-table and G1 ≥ G slack.
        let n = Vec3::Z;
        let wo = Vec3::new(0.6, 0.0, 0.8);
        let r = 2.0 * n.dot(wo) * n - wo;
        let mut bsdf = SurfaceBsdf::reflective(Vec3::ZERO, Vec3::ZERO, 0.0);
        bsdf.mf = MicrofacetLobe::new(0.05, 0.05, Fresnel::One, Vec3::ONE);
        let gb = GatherBound::point(Vec3::ZERO, n, r, &bsdf);
        let b = bound_microfacet(&gb, &Aabb::point(r));
        let e = bsdf.mf.eval_m(n, wo, r);
        assert!(e.x <= b.x * 1.0001 && e.x > 0.95 * b.x, "exact {e} bound {b}");
    }
}
