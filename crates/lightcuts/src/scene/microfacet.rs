//! Trowbridge–Reitz (GGX) microfacet reflection lobes, as pbrt-v4 defines its
//! conductor, the reflection of a rough dielectric interface and the coat of
//! coated diffuse (docs/accuracy.md, "Materials").
//!
//! In the local frame of the shading normal `n` (z up, x and y tangents), with
//! roughness `αx`, `αy`:
//!
//! * distribution of normals `D(m) = 1 / (π αx αy cos⁴θm (1 + tan²θm (cos²φm/αx² + sin²φm/αy²))²)`;
//! * Smith's auxiliary `Λ(w) = (sqrt(1 + α(φ)² tan²θ) − 1) / 2`, `α(φ)² = cos²φ αx² + sin²φ αy²`;
//!   masking `G1(w) = 1/(1 + Λ(w))`, height-correlated masking–shadowing
//!   `G(wo, wi) = 1/(1 + Λ(wo) + Λ(wi))`;
//! * reflection `f(wo, wi) = D(h) F(wo·h) G(wo, wi) / (4 cos θo cos θi)`, `h` the half vector;
//! * sampling: the visible normals of `wo` (Heitz 2018), `pdf(m) = G1(wo) max(0, wo·m) D(m) / cos θo`,
//!   so a reflected direction carries `f cos θi / pdf = F(wo·m) G(wo, wi) / G1(wo)`.
//!
//! A lobe is isotropic when `αx = αy`; then only the angles to `n` matter and
//! no tangent frame is made. Anisotropic lobes use the tangents of
//! [`Frame::from_z`] about the shading normal (our meshes carry no `dpdu`):
//! the shared scenes all give `uroughness = vroughness`.
//! Roughness is clamped to `[ALPHA_MIN, 1]`.

use crate::math::{sample_uniform_disk, Frame, Vec2, Vec3};
use serde::{Deserialize, Serialize};
use std::f32::consts::PI;

/// Smallest roughness a lobe keeps (pbrt-v4 treats α < 1e-3 as perfectly smooth).
pub const ALPHA_MIN: f32 = 1e-3;

/// The Fresnel reflectance of a lobe's microfacets, a function of `cos = wo·m`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Fresnel {
    /// Reflects everything (`F = 1`).
    #[default]
    One,
    /// A conductor of complex index `eta + i·k` per channel (relative to the outside).
    Conductor {
        /// Real part of the index per channel.
        eta: Vec3,
        /// Absorption coefficient per channel.
        k: Vec3,
    },
    /// A dielectric interface of relative index `eta`, seen from outside (coats, glass).
    Dielectric {
        /// Index of the inside relative to the outside.
        eta: f32,
    },
    /// Schlick's approximation `F0 + (1 − F0)(1 − cos)⁵` (glTF's metal/rough model).
    Schlick {
        /// Reflectance at normal incidence.
        f0: Vec3,
    },
}

/// Unpolarised Fresnel reflectance of a conductor of complex index `eta + i k`
/// for incident cosine `cos_i` (from outside).
pub fn fresnel_complex(cos_i: f32, eta: f32, k: f32) -> f32 {
    // Complex arithmetic on (re, im) pairs.
    let mul = |a: (f32, f32), b: (f32, f32)| (a.0 * b.0 - a.1 * b.1, a.0 * b.1 + a.1 * b.0);
    let div = |a: (f32, f32), b: (f32, f32)| {
        let d = b.0 * b.0 + b.1 * b.1;
        ((a.0 * b.0 + a.1 * b.1) / d, (a.1 * b.0 - a.0 * b.1) / d)
    };
    let sqrt = |a: (f32, f32)| {
        let r = (a.0 * a.0 + a.1 * a.1).sqrt();
        let re = (0.5 * (r + a.0)).max(0.0).sqrt();
        let im = (0.5 * (r - a.0)).max(0.0).sqrt().copysign(a.1);
        (re, im)
    };
    let norm = |a: (f32, f32)| a.0 * a.0 + a.1 * a.1;
    let c = cos_i.clamp(0.0, 1.0);
    let e = (eta, k);
    let sin2_i = 1.0 - c * c;
    // sin²θt = sin²θi / η², cos θt = sqrt(1 − sin²θt).
    let s2t = div((sin2_i, 0.0), mul(e, e));
    let ct = sqrt((1.0 - s2t.0, -s2t.1));
    let ec = (e.0 * c, e.1 * c);
    let r_par = div((ec.0 - ct.0, ec.1 - ct.1), (ec.0 + ct.0, ec.1 + ct.1));
    let ect = mul(e, ct);
    let r_perp = div((c - ect.0, -ect.1), (c + ect.0, ect.1));
    (0.5 * (norm(r_par) + norm(r_perp))).clamp(0.0, 1.0)
}

impl Fresnel {
    /// The reflectance at `cos = wo·m`, per channel.
    #[inline]
    pub fn eval(&self, cos: f32) -> Vec3 {
        match *self {
            Fresnel::One => Vec3::ONE,
            Fresnel::Conductor { eta, k } => Vec3::new(
                fresnel_complex(cos, eta.x, k.x),
                fresnel_complex(cos, eta.y, k.y),
                fresnel_complex(cos, eta.z, k.z),
            ),
            Fresnel::Dielectric { eta } => Vec3::splat(super::material::fresnel_dielectric(cos, eta)),
            Fresnel::Schlick { f0 } => {
                let m = (1.0 - cos.clamp(0.0, 1.0)).powi(5);
                f0 + (Vec3::ONE - f0) * m
            }
        }
    }
    /// The conductor of pbrt-v4's `reflectance` parameter: index 1 and
    /// `k = 2 sqrt(r) / sqrt(1 − r)`, which reflects `r` at normal incidence.
    pub fn conductor_from_reflectance(r: Vec3) -> Fresnel {
        let r = r.clamp(Vec3::ZERO, Vec3::splat(0.9999));
        let k = 2.0 * r.map(f32::sqrt) / (Vec3::ONE - r).map(f32::sqrt);
        Fresnel::Conductor { eta: Vec3::ONE, k }
    }
}

/// One GGX reflection lobe: `tint · f` with `f` as in the module comment. A
/// lobe with a zero tint is absent ([`MicrofacetLobe::NONE`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct MicrofacetLobe {
    /// Roughness along the first tangent.
    pub alpha_x: f32,
    /// Roughness along the second tangent.
    pub alpha_y: f32,
    /// The microfacets' Fresnel reflectance.
    pub fresnel: Fresnel,
    /// Colour multiplying the lobe (a texture's value, a path's throughput); zero: no lobe.
    pub tint: Vec3,
}

impl Default for MicrofacetLobe {
    fn default() -> Self {
        MicrofacetLobe::NONE
    }
}

/// `D` of a local direction `m` (z along the normal).
#[inline]
pub fn ggx_d(m: Vec3, ax: f32, ay: f32) -> f32 {
    let z2 = m.z * m.z;
    if z2 <= 0.0 {
        return 0.0;
    }
    let e = (m.x * m.x / (ax * ax) + m.y * m.y / (ay * ay)) / z2;
    1.0 / (PI * ax * ay * z2 * z2 * (1.0 + e) * (1.0 + e))
}

/// Smith's `Λ` of a local direction `w`.
#[inline]
pub fn ggx_lambda(w: Vec3, ax: f32, ay: f32) -> f32 {
    let z2 = w.z * w.z;
    if z2 <= 0.0 {
        return f32::INFINITY;
    }
    let a2t2 = (ax * ax * w.x * w.x + ay * ay * w.y * w.y) / z2;
    0.5 * ((1.0 + a2t2).sqrt() - 1.0)
}

impl MicrofacetLobe {
    /// No lobe.
    pub const NONE: MicrofacetLobe = MicrofacetLobe {
        alpha_x: 1.0,
        alpha_y: 1.0,
        fresnel: Fresnel::One,
        tint: Vec3::ZERO,
    };
    /// A lobe of roughness `(alpha_x, alpha_y)` (clamped to `[ALPHA_MIN, 1]`), Fresnel `fresnel`, colour `tint`.
    pub fn new(alpha_x: f32, alpha_y: f32, fresnel: Fresnel, tint: Vec3) -> Self {
        let c = |a: f32| if a.is_finite() { a.clamp(ALPHA_MIN, 1.0) } else { 1.0 };
        MicrofacetLobe {
            alpha_x: c(alpha_x),
            alpha_y: c(alpha_y),
            fresnel,
            tint,
        }
    }
    /// True when the lobe is there.
    #[inline]
    pub fn present(&self) -> bool {
        self.tint.max_element() > 0.0
    }
    /// True when `αx = αy`.
    #[inline]
    pub fn isotropic(&self) -> bool {
        self.alpha_x == self.alpha_y
    }
    /// The larger roughness.
    #[inline]
    pub fn alpha_max(&self) -> f32 {
        self.alpha_x.max(self.alpha_y)
    }
    /// Local coordinates of `v` about `n` (only `z` is meaningful to an isotropic lobe).
    #[inline]
    fn local(&self, frame: Option<&Frame>, n: Vec3, v: Vec3) -> Vec3 {
        match frame {
            Some(f) => f.to_local(v),
            None => {
                let z = n.dot(v);
                Vec3::new((1.0 - z * z).max(0.0).sqrt(), 0.0, z)
            }
        }
    }
    /// `f(wo, wi) · cos θi` for unit `wo`, `wi` and shading normal `n` (zero unless both are above).
    #[inline]
    pub fn eval_m(&self, n: Vec3, wo: Vec3, wi: Vec3) -> Vec3 {
        if n.dot(wo) <= 0.0 || n.dot(wi) <= 0.0 || !self.present() {
            return Vec3::ZERO;
        }
        let frame = (!self.isotropic()).then(|| Frame::from_z(n));
        let lam_o = ggx_lambda(self.local(frame.as_ref(), n, wo), self.alpha_x, self.alpha_y);
        self.eval_m_from(n, wo, wi, frame.as_ref(), lam_o)
    }
    /// What [`MicrofacetLobe::sample`], [`MicrofacetLobe::eval_m`] and
    /// [`MicrofacetLobe::pdf`] compute of the shading normal `n` and `wo`
    /// alone, once for many directions: the `_at` forms give the same
    /// results bit for bit.
    #[inline]
    pub fn at(&self, n: Vec3, wo: Vec3) -> MicrofacetAt {
        let frame = Frame::from_z(n);
        let lo = frame.to_local(wo);
        let (ax, ay) = (self.alpha_x, self.alpha_y);
        let (wh, t1, t2) = self.stretched_view(lo);
        let co = n.dot(wo);
        // An isotropic lobe's evaluation takes `wo` about `n` alone (its `Λ` then differs in rounding).
        let lo_eval = if self.isotropic() { self.local(None, n, wo) } else { lo };
        MicrofacetAt {
            frame,
            n,
            wo,
            lo,
            wh,
            t1,
            t2,
            co,
            lam_o: ggx_lambda(lo, ax, ay),
            lam_o_eval: ggx_lambda(lo_eval, ax, ay),
        }
    }
    /// [`MicrofacetLobe::eval_m`] at `at` (made by [`MicrofacetLobe::at`] of this lobe).
    #[inline]
    pub fn eval_m_at(&self, at: &MicrofacetAt, wi: Vec3) -> Vec3 {
        if at.co <= 0.0 || at.n.dot(wi) <= 0.0 || !self.present() {
            return Vec3::ZERO;
        }
        let frame = (!self.isotropic()).then_some(&at.frame);
        self.eval_m_from(at.n, at.wo, wi, frame, at.lam_o_eval)
    }
    /// The tail of [`MicrofacetLobe::eval_m`] for `wo` and `wi` above `n`,
    /// given the frame (anisotropic lobes only) and `Λ(wo)`.
    #[inline]
    fn eval_m_from(&self, n: Vec3, wo: Vec3, wi: Vec3, frame: Option<&Frame>, lam_o: f32) -> Vec3 {
        let h = wo + wi;
        let hl = h.length_squared();
        if hl <= 0.0 {
            return Vec3::ZERO;
        }
        let h = h / hl.sqrt();
        let (ax, ay) = (self.alpha_x, self.alpha_y);
        let (li, lh) = (self.local(frame, n, wi), self.local(frame, n, h));
        let d = ggx_d(lh, ax, ay);
        let g = 1.0 / (1.0 + lam_o + ggx_lambda(li, ax, ay));
        let f = self.fresnel.eval(wo.dot(h));
        self.tint * f * (d * g / (4.0 * n.dot(wo)))
    }
    /// The visible-normal sampling's view `lo` stretched to the hemisphere
    /// configuration, and two tangents about it.
    #[inline]
    fn stretched_view(&self, lo: Vec3) -> (Vec3, Vec3, Vec3) {
        let wh = Vec3::new(self.alpha_x * lo.x, self.alpha_y * lo.y, lo.z).normalize();
        let t1 = if wh.z < 0.99999 {
            Vec3::Z.cross(wh).normalize()
        } else {
            Vec3::X
        };
        (wh, t1, wh.cross(t1))
    }
    /// A rough estimate of the lobe's albedo seen from `wo` (its Fresnel term
    /// at `n·wo`), to choose between lobes when sampling.
    #[inline]
    pub fn albedo_hint(&self, n: Vec3, wo: Vec3) -> Vec3 {
        if !self.present() {
            return Vec3::ZERO;
        }
        self.tint * self.fresnel.eval(n.dot(wo))
    }
    /// Sample a reflected direction by the visible normals of `wo` (`n` the
    /// shading normal, `wo` above it). Returns `(wi, f·cos θi / pdf)`, or `None`
    /// when the sampled direction falls below the surface.
    pub fn sample(&self, n: Vec3, wo: Vec3, u: Vec2) -> Option<(Vec3, Vec3)> {
        let frame = Frame::from_z(n);
        let lo = frame.to_local(wo);
        if lo.z <= 0.0 || !self.present() {
            return None;
        }
        self.sample_from(&frame, lo, self.stretched_view(lo), None, u)
    }
    /// [`MicrofacetLobe::sample`] at `at` (made by [`MicrofacetLobe::at`] of this lobe).
    #[inline]
    pub fn sample_at(&self, at: &MicrofacetAt, u: Vec2) -> Option<(Vec3, Vec3)> {
        if at.lo.z <= 0.0 || !self.present() {
            return None;
        }
        self.sample_from(&at.frame, at.lo, (at.wh, at.t1, at.t2), Some(at.lam_o), u)
    }
    /// The tail of [`MicrofacetLobe::sample`] for `lo` (`wo` in `frame`,
    /// above the surface), its stretched view and `Λ(wo)` if known.
    #[inline]
    fn sample_from(
        &self,
        frame: &Frame,
        lo: Vec3,
        (wh, t1, t2): (Vec3, Vec3, Vec3),
        lam_o: Option<f32>,
        u: Vec2,
    ) -> Option<(Vec3, Vec3)> {
        let (ax, ay) = (self.alpha_x, self.alpha_y);
        // A point on the disk, squeezed to the visible half of the projected hemisphere.
        let mut p = sample_uniform_disk(u);
        let hgt = (1.0 - p.x * p.x).max(0.0).sqrt();
        let s = 0.5 * (1.0 + wh.z);
        p.y = (1.0 - s) * hgt + s * p.y;
        let pz = (1.0 - p.x * p.x - p.y * p.y).max(0.0).sqrt();
        let nh = t1 * p.x + t2 * p.y + wh * pz;
        let m = Vec3::new(ax * nh.x, ay * nh.y, nh.z.max(1e-6)).normalize();
        let om = lo.dot(m);
        if om <= 0.0 {
            return None;
        }
        let li = 2.0 * om * m - lo;
        if li.z <= 0.0 {
            return None;
        }
        let (lam_o, lam_i) = (lam_o.unwrap_or_else(|| ggx_lambda(lo, ax, ay)), ggx_lambda(li, ax, ay));
        let g_over_g1 = (1.0 + lam_o) / (1.0 + lam_o + lam_i);
        let weight = self.tint * self.fresnel.eval(om) * g_over_g1;
        Some((frame.to_world(li).normalize(), weight))
    }
    /// The density (solid angle) with which [`MicrofacetLobe::sample`] picks `wi`.
    pub fn pdf(&self, n: Vec3, wo: Vec3, wi: Vec3) -> f32 {
        if n.dot(wo) <= 0.0 || n.dot(wi) <= 0.0 {
            return 0.0;
        }
        let frame = Frame::from_z(n);
        let lam_o = ggx_lambda(frame.to_local(wo), self.alpha_x, self.alpha_y);
        self.pdf_from(&frame, n, wo, wi, lam_o)
    }
    /// [`MicrofacetLobe::pdf`] at `at` (made by [`MicrofacetLobe::at`] of this lobe).
    #[inline]
    pub fn pdf_at(&self, at: &MicrofacetAt, wi: Vec3) -> f32 {
        if at.co <= 0.0 || at.n.dot(wi) <= 0.0 {
            return 0.0;
        }
        self.pdf_from(&at.frame, at.n, at.wo, wi, at.lam_o)
    }
    /// The tail of [`MicrofacetLobe::pdf`] for `wo` and `wi` above `n`, given
    /// the frame about `n` and `Λ(wo)` in it.
    #[inline]
    fn pdf_from(&self, frame: &Frame, n: Vec3, wo: Vec3, wi: Vec3, lam_o: f32) -> f32 {
        let h = (wo + wi).normalize();
        let g1 = 1.0 / (1.0 + lam_o);
        // pdf(m) / (4 wo·m) with pdf(m) = G1 (wo·m) D / cos θo.
        g1 * ggx_d(frame.to_local(h), self.alpha_x, self.alpha_y) / (4.0 * n.dot(wo))
    }
}

/// A [`MicrofacetLobe`] at one shading normal and view direction
/// ([`MicrofacetLobe::at`]): what its sampling, evaluation and density
/// share between directions.
#[derive(Clone, Copy, Debug)]
pub struct MicrofacetAt {
    frame: Frame,
    n: Vec3,
    wo: Vec3,
    /// `wo` in `frame`.
    lo: Vec3,
    /// The visible-normal sampling's stretched view and its tangents.
    wh: Vec3,
    t1: Vec3,
    t2: Vec3,
    /// `n·wo`.
    co: f32,
    /// `Λ(wo)` as sampling and the density take it, and as evaluation does.
    lam_o: f32,
    lam_o_eval: f32,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::{sample_uniform_sphere, Rng};

    fn rand_dir(rng: &mut Rng) -> Vec3 {
        sample_uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()))
    }
    fn above(rng: &mut Rng, n: Vec3) -> Vec3 {
        let v = rand_dir(rng);
        if v.dot(n) < 0.0 {
            -v
        } else {
            v
        }
    }

    #[test]
    fn d_is_normalised_projected_area() {
        // ∫ D(m) cos θm dω = 1, by stratified sampling of the hemisphere (cos-weighted).
        for (ax, ay) in [(0.5, 0.5), (0.2, 0.6), (0.9, 0.1), (0.1, 0.1)] {
            let n = 400;
            let mut s = 0.0f64;
            for i in 0..n {
                for j in 0..n {
                    // Uniform in (cos²θ, φ): dω cos θ = ½ d(cos²θ) dφ.
                    let c2 = (i as f32 + 0.5) / n as f32;
                    let phi = 2.0 * PI * (j as f32 + 0.5) / n as f32;
                    let (c, sn) = (c2.sqrt(), (1.0 - c2).sqrt());
                    let m = Vec3::new(sn * phi.cos(), sn * phi.sin(), c);
                    s += f64::from(ggx_d(m, ax, ay)) * f64::from(PI);
                }
            }
            let s = s / f64::from(n * n);
            // Low roughness concentrates D near cos²θ = 1: a coarse grid is within a few percent.
            assert!((s - 1.0).abs() < 0.03, "∫D cos = {s} for ({ax}, {ay})");
        }
    }

    #[test]
    fn conductor_fresnel_limits() {
        // k = 0: a dielectric of the same index.
        for c in [0.1, 0.5, 0.9, 1.0] {
            let a = fresnel_complex(c, 1.5, 0.0);
            let b = super::super::material::fresnel_dielectric(c, 1.5);
            assert!((a - b).abs() < 1e-4, "{c}: {a} vs {b}");
        }
        let f = Fresnel::conductor_from_reflectance(Vec3::new(0.9, 0.5, 0.1)).eval(1.0);
        assert!((f - Vec3::new(0.9, 0.5, 0.1)).abs().max_element() < 1e-3, "{f}");
        assert!(fresnel_complex(0.0, 0.2, 3.0) > 0.99);
        // Copper at normal incidence matches conductor_f0.
        let (eta, k) = (Vec3::new(0.2, 0.92, 1.1), Vec3::new(3.9, 2.45, 2.14));
        let f0 = super::super::material::conductor_f0(eta, k);
        let f = (Fresnel::Conductor { eta, k }).eval(1.0);
        assert!((f - f0).abs().max_element() < 1e-4, "{f} vs {f0}");
    }

    fn lobes() -> Vec<MicrofacetLobe> {
        let cu = Fresnel::Conductor {
            eta: Vec3::new(0.2, 0.92, 1.1),
            k: Vec3::new(3.9, 2.45, 2.14),
        };
        vec![
            MicrofacetLobe::new(0.3, 0.3, Fresnel::One, Vec3::ONE),
            MicrofacetLobe::new(0.05, 0.05, Fresnel::One, Vec3::ONE),
            MicrofacetLobe::new(0.6, 0.6, Fresnel::One, Vec3::ONE),
            MicrofacetLobe::new(1.0, 1.0, Fresnel::One, Vec3::ONE),
            MicrofacetLobe::new(0.1, 0.5, Fresnel::One, Vec3::ONE),
            MicrofacetLobe::new(0.2, 0.2, cu, Vec3::ONE),
            MicrofacetLobe::new(0.3, 0.3, Fresnel::Dielectric { eta: 1.5 }, Vec3::ONE),
            MicrofacetLobe::new(0.4, 0.4, Fresnel::Schlick { f0: Vec3::splat(0.04) }, Vec3::ONE),
        ]
    }

    /// Directional albedo two ways: `E[f cos/pdf]` with the visible-normal
    /// sampler, and `∫ f cos dω` by uniform hemisphere sampling. With F = 1 it
    /// must not exceed 1 (energy is lost to single scattering, never gained),
    /// and the two estimates agree.
    #[test]
    fn white_furnace_sampled_matches_evaluated() {
        let mut rng = Rng::new(7, 0, 0);
        let n = Vec3::new(0.3, -0.2, 0.9).normalize();
        for lobe in lobes() {
            for cos_o in [0.95f32, 0.6, 0.2] {
                let f = Frame::from_z(n);
                let wo = f.to_world(Vec3::new((1.0 - cos_o * cos_o).sqrt(), 0.0, cos_o));
                let k = 200_000;
                let mut sampled = Vec3::ZERO;
                let mut pdf_check = 0.0f64;
                for _ in 0..k {
                    if let Some((wi, w)) = lobe.sample(n, wo, Vec2::new(rng.next_f32(), rng.next_f32())) {
                        sampled += w;
                        // The weight is f cos / pdf.
                        let p = lobe.pdf(n, wo, wi);
                        let e = lobe.eval_m(n, wo, wi);
                        if p > 1e-3 && p < 1e4 {
                            pdf_check =
                                pdf_check.max(f64::from(((e / p - w).abs() / w.max_element().max(1e-3)).max_element()));
                        }
                    }
                }
                sampled /= k as f32;
                let mut uniform = Vec3::ZERO;
                // The sharpest lobe needs many uniform samples; use the pdf-weighted form instead for it.
                let ku = 400_000;
                for _ in 0..ku {
                    let wi = above(&mut rng, n);
                    uniform += lobe.eval_m(n, wo, wi) * (2.0 * PI);
                }
                uniform /= ku as f32;
                if lobe.fresnel == Fresnel::One {
                    assert!(sampled.x <= 1.0 + 1e-3, "{lobe:?} cos {cos_o}: albedo {sampled}");
                    // (α = 1 at normal incidence keeps 1 − ln 2 ≈ 0.31: D = 1/π, G = 2cos/(1 + cos).)
                    assert!(sampled.x > 0.25, "{lobe:?} cos {cos_o}: albedo {sampled}");
                }
                assert!(
                    pdf_check < 2e-2,
                    "{lobe:?}: f cos / pdf differs from the weight by {pdf_check}"
                );
                let tol = if lobe.alpha_max() < 0.1 { 0.15 } else { 0.03 };
                assert!(
                    ((sampled - uniform).abs() / uniform.max(Vec3::splat(1e-3))).max_element() < tol,
                    "{lobe:?} cos {cos_o}: sampled {sampled} vs evaluated {uniform}"
                );
            }
        }
    }

    #[test]
    fn reciprocal() {
        let mut rng = Rng::new(8, 0, 0);
        for lobe in lobes() {
            for _ in 0..10_000 {
                let n = rand_dir(&mut rng);
                let (a, b) = (above(&mut rng, n), above(&mut rng, n));
                // f = M / cos θi.
                let fab = lobe.eval_m(n, a, b) / n.dot(b);
                let fba = lobe.eval_m(n, b, a) / n.dot(a);
                let d = (fab - fba).abs().max_element();
                assert!(
                    d <= 1e-3 * fab.max_element().max(1.0),
                    "{lobe:?}: f(a,b) {fab} vs f(b,a) {fba}"
                );
            }
        }
    }
}
