//! Materials: a Lambertian diffuse term (optionally textured), glossy
//! lobes (normalised Phong for OBJ/MTL; a GGX microfacet lobe, see
//! `scene::microfacet`), a Lambertian diffuse transmission, and an
//! emission that makes the triangles an area light; or, instead of all the
//! scattering terms, a specular (delta) surface: a mirror or a dielectric.
//!
//! The BSDF of a non-specular surface, with `n` the shading normal on the
//! viewer's side, is
//! `f(ωo, ωi) = kd/π + ks·(n+2)/(2π)·max(0, r·ωi)^n` for `ωi` above the
//! surface and `f = kt/π` below it (diffuse transmission), with `r` the mirror
//! reflection of `ωo`. What lightcuts needs of it, `M = f·|cos θi|`, is
//! evaluated here; its upper bound over a box of directions lives in
//! `cut::bound` (algorithms.md §3). Specular surfaces cannot be bounded:
//! camera paths and particles follow them (see `gather::point` and
//! `lights::particle`), and shadow rays pass through dielectrics.
//!
//! The GGX lobe adds its own `M` (`Material::microfacet`, bounded in
//! `cut::microfacet_bound`).
//!
//! How production materials map onto this (pbrt-v4 and glTF loaders):
//! diffuse → `kd`; coated diffuse → `kd` darkened by the coat
//! ([`coated_diffuse_factor`] at normal incidence, [`coat_transmission`] at
//! the view and light angles) under a GGX coat lobe with the coating's
//! dielectric Fresnel; conductor → a GGX lobe with the conductor's complex
//! Fresnel (a mirror when perfectly smooth); glTF metal/rough → a GGX lobe
//! with Schlick's Fresnel; dielectric → [`Specular::Dielectric`]; diffuse
//! transmission → `kd` and `kt`. OBJ/MTL `Ns` stays a Phong exponent
//! ([`phong_exponent_from_alpha`] converts a roughness when one is needed).

pub use super::microfacet::{Fresnel, MicrofacetLobe};
use crate::math::{Vec2, Vec3};
use serde::{Deserialize, Serialize};
use std::f32::consts::{FRAC_1_PI, PI};

/// Index of a material in `Scene::materials`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct MaterialId(pub u32);

/// Index of a texture in `Scene::textures`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TextureId(pub u32);

/// A surface material.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Material {
    /// Name (from the MTL file), for messages.
    pub name: String,
    /// Diffuse reflectance `kd`, linear RGB in [0, 1] (multiplied by the texture if any).
    pub diffuse: Vec3,
    /// Diffuse texture (`map_Kd`), linear RGB.
    pub diffuse_texture: Option<TextureId>,
    /// Glossy reflectance `ks`, linear RGB in [0, 1].
    pub specular: Vec3,
    /// Texture multiplying `ks` (glTF metals take their colour from the base-colour texture).
    pub specular_texture: Option<TextureId>,
    /// Diffuse transmittance `kt`, linear RGB in [0, 1]: light passing through to the other side
    /// (a thin translucent sheet such as a blind). Zero for opaque surfaces.
    pub transmission: Vec3,
    /// A specular (delta) surface; when not [`Specular::None`] it replaces the diffuse, glossy and
    /// transmission terms.
    pub specular_kind: Specular,
    /// Phong exponent `n` of the glossy lobe (`Ns`), ≥ 0.
    pub exponent: f32,
    /// Emitted radiance (`Ke`), W·sr⁻¹·m⁻² per channel; non-zero makes the triangle an area light.
    pub emission: Vec3,
    /// Emits from both faces (the default is the front face only).
    pub two_sided: bool,
    /// A GGX microfacet reflection lobe (pbrt-v4 conductors, coats, rough
    /// dielectric interfaces, glTF metal/rough), beside or instead of the Phong
    /// lobe; absent ([`MicrofacetLobe::NONE`]) by default. `specular_texture`
    /// multiplies its tint.
    #[serde(default)]
    pub microfacet: MicrofacetLobe,
    /// Bump map, normal map and alpha mask (none by default).
    #[serde(default)]
    pub maps: SurfaceMaps,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            name: "default".into(),
            diffuse: Vec3::splat(0.5),
            diffuse_texture: None,
            specular: Vec3::ZERO,
            specular_texture: None,
            transmission: Vec3::ZERO,
            specular_kind: Specular::None,
            exponent: 0.0,
            emission: Vec3::ZERO,
            two_sided: false,
            microfacet: MicrofacetLobe::NONE,
            maps: SurfaceMaps::default(),
        }
    }
}

/// Textures that change the surface itself rather than its colour: a bump
/// map (pbrt-v4's `displacement`), a tangent-space normal map (`normalmap`)
/// and an alpha mask (a shape's `alpha`). Applied in
/// [`crate::scene::surface::SurfacePoint::from_hit`] (the shading normal) and
/// in `accel` (masked hits are skipped by every ray). See docs/accuracy.md.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurfaceMaps {
    /// Displacement along the shading normal, in world units: the mean of the
    /// texture's channels times `displacement_scale`. Only its gradient over
    /// the surface matters (the surface is not moved).
    pub displacement: Option<TextureId>,
    /// Factor of the displacement texture (pbrt's imagemap `scale`).
    pub displacement_scale: f32,
    /// Tangent-space normal map (linear texels `2c − 1`; x along ∂p/∂u, z the shading normal).
    pub normal_map: Option<TextureId>,
    /// Opacity in [0, 1] (1: opaque, 0: the surface is not there).
    pub alpha: f32,
    /// Texture multiplying `alpha` (the mean of its channels).
    pub alpha_texture: Option<TextureId>,
}

impl Default for SurfaceMaps {
    fn default() -> Self {
        SurfaceMaps {
            displacement: None,
            displacement_scale: 1.0,
            normal_map: None,
            alpha: 1.0,
            alpha_texture: None,
        }
    }
}

impl SurfaceMaps {
    /// True when the shading normal is changed (a bump or normal map).
    pub fn perturbs_normal(&self) -> bool {
        self.displacement.is_some() || self.normal_map.is_some()
    }
    /// True when some hits may be masked out.
    pub fn is_masked(&self) -> bool {
        self.alpha < 1.0 || self.alpha_texture.is_some()
    }
}

/// A specular surface: one that reflects (and refracts) in single directions,
/// which lightcuts cannot bound, so paths are followed through it.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub enum Specular {
    /// Not specular: the diffuse, glossy and transmission terms apply.
    #[default]
    None,
    /// A perfect mirror with this reflectance (a smooth conductor).
    Mirror {
        /// Reflectance per channel.
        reflectance: Vec3,
    },
    /// A smooth dielectric (glass, water): Fresnel-weighted specular reflection and refraction.
    /// Shadow rays pass straight through it (see `accel`).
    Dielectric {
        /// Index of refraction of the inside relative to the outside (the side the normal points to).
        eta: f32,
        /// Colour multiplying transmitted light (1 for clear glass).
        tint: Vec3,
    },
}

/// Phong exponent `2/α² − 2` of a microfacet roughness α (Walter et al. 2007's
/// Beckmann–Phong correspondence), at least 1 and at most 10,000.
pub fn phong_exponent_from_alpha(alpha: f32) -> f32 {
    let a = alpha.max(1e-3);
    (2.0 / (a * a) - 2.0).clamp(1.0, 10_000.0)
}

/// Normal-incidence Fresnel reflectance of a conductor with complex index `eta + i·k`.
pub fn conductor_f0(eta: Vec3, k: Vec3) -> Vec3 {
    let one = Vec3::ONE;
    (((eta - one) * (eta - one)) + k * k) / (((eta + one) * (eta + one)) + k * k)
}

/// Normal-incidence Fresnel reflectance of a dielectric interface of relative index `eta`.
pub fn dielectric_f0(eta: f32) -> f32 {
    let r = (eta - 1.0) / (eta + 1.0);
    r * r
}

/// Hemispherical (cosine-weighted) average of the Fresnel reflectance of an
/// interface of relative index `eta`, seen from the near side: `F_dr` of the
/// smooth-plastic model (0.092 from outside and 0.596 from inside glass of η 1.5).
pub fn diffuse_fresnel_reflectance(eta: f32) -> f32 {
    // ∫ F(cos θ) 2 cos θ sin θ dθ = ∫₀¹ F(μ) 2μ dμ, midpoint rule.
    let n = 512;
    (0..n)
        .map(|i| {
            let mu = (i as f32 + 0.5) / n as f32;
            fresnel_dielectric(mu, eta) * 2.0 * mu
        })
        .sum::<f32>()
        / n as f32
}

/// The factor a smooth dielectric coat of index `eta` scales the albedo `rho` of
/// the diffuse base under it by: `(1 − F0)² / (η² (1 − ρ·F_dr,int))` (the
/// smooth-plastic model of Weidlich & Wilkie / Mitsuba's `plastic`, at normal
/// incidence): light is refracted in, reflected diffusely, partly reflected
/// back down at the coat from inside, and refracted out, with the η² of the
/// radiance change. For η 1.5 and ρ 0.58 it is 0.62.
pub fn coated_diffuse_factor(eta: f32, rho: f32) -> f32 {
    let f0 = dielectric_f0(eta);
    let fdr_int = diffuse_fresnel_reflectance(1.0 / eta);
    (1.0 - f0) * (1.0 - f0) / (eta * eta * (1.0 - rho.clamp(0.0, 1.0) * fdr_int))
}

/// Unpolarised Fresnel reflectance of a dielectric interface: `cos_i` is the
/// cosine of the incident direction with the normal on its side, `eta` the
/// index of the far side relative to the near side. 1 under total internal reflection.
pub fn fresnel_dielectric(cos_i: f32, eta: f32) -> f32 {
    let cos_i = cos_i.clamp(0.0, 1.0);
    let sin2_t = (1.0 - cos_i * cos_i) / (eta * eta);
    if sin2_t >= 1.0 {
        return 1.0;
    }
    let cos_t = (1.0 - sin2_t).sqrt();
    let rs = (cos_i - eta * cos_t) / (cos_i + eta * cos_t);
    let rp = (eta * cos_i - cos_t) / (eta * cos_i + cos_t);
    0.5 * (rs * rs + rp * rp)
}

impl Material {
    /// True when the material emits light.
    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }
    /// True when it has a glossy lobe.
    pub fn is_glossy(&self) -> bool {
        self.specular.max_element() > 0.0 || self.microfacet.present()
    }
    /// True for a specular (delta) surface, which paths are followed through.
    pub fn is_specular(&self) -> bool {
        self.specular_kind != Specular::None
    }
    /// Every texture the material refers to (colour, glossy, bump, normal and
    /// alpha maps), for code that renumbers textures when it merges or splits
    /// texture lists.
    pub fn texture_refs_mut(&mut self) -> [&mut Option<TextureId>; 5] {
        [
            &mut self.diffuse_texture,
            &mut self.specular_texture,
            &mut self.maps.displacement,
            &mut self.maps.normal_map,
            &mut self.maps.alpha_texture,
        ]
    }
    /// True when an alpha mask may let rays pass through it (see [`SurfaceMaps`]).
    pub fn is_alpha_masked(&self) -> bool {
        self.maps.is_masked()
    }
    /// True for a surface shadow rays pass through (a dielectric).
    pub fn is_transparent_to_shadow_rays(&self) -> bool {
        matches!(self.specular_kind, Specular::Dielectric { .. })
    }

    /// The index of the dielectric coat over the diffuse base of a coated
    /// diffuse material (pbrt-v4's `coateddiffuse`: a dielectric-Fresnel GGX
    /// lobe beside the diffuse term; [`SurfaceBsdf::coat_eta`] where the
    /// diffuse term is not zero), or `None`. Its `diffuse` is the base's reflectance already
    /// darkened by the coat ([`coated_diffuse_factor`], channel by channel;
    /// for a textured base the factor at ρ = 0, the rest baked into the
    /// texture), as the pbrt loader makes it.
    pub fn coat_eta(&self) -> Option<f32> {
        match self.microfacet.fresnel {
            Fresnel::Dielectric { eta } if self.microfacet.present() => Some(eta),
            _ => None,
        }
    }

    /// The diffuse reflectance as a scene's author gives it and a colour
    /// edit sets it ([`Material::set_reflectance`]): `diffuse` itself, but
    /// for a coated diffuse material the base's reflectance under the coat
    /// (pbrt's `reflectance`), which the loader darkened by the coat:
    /// `d = ρ·c / (1 − ρ·F_dr)` inverted channel by channel,
    /// `ρ = d / (c + d·F_dr)` (`c = (1 − F0)²/η²`, see
    /// [`coated_diffuse_factor`]); for a textured base, the tint of the
    /// texture, `d / c`.
    pub fn reflectance(&self) -> Vec3 {
        let Some(eta) = self.coat_eta() else {
            return self.diffuse;
        };
        let c = coated_diffuse_factor(eta, 0.0);
        if self.diffuse_texture.is_some() {
            return (self.diffuse / c).min(Vec3::ONE);
        }
        let fdr = diffuse_fresnel_reflectance(1.0 / eta);
        let rho = |d: f32| (d / (c + d * fdr)).clamp(0.0, 1.0);
        Vec3::new(rho(self.diffuse.x), rho(self.diffuse.y), rho(self.diffuse.z))
    }

    /// Set the diffuse reflectance as [`Material::reflectance`] reports it:
    /// for a coated diffuse material `diffuse` becomes `ρ` darkened by the
    /// coat as the loader darkens it (a textured base: the tint times the
    /// factor at ρ = 0). Setting the value `reflectance` reports leaves the
    /// material bit for bit as it was.
    pub fn set_reflectance(&mut self, rho: Vec3) {
        if rho == self.reflectance() {
            return;
        }
        self.diffuse = match self.coat_eta() {
            None => rho,
            Some(eta) if self.diffuse_texture.is_some() => rho * coated_diffuse_factor(eta, 0.0),
            Some(eta) => {
                rho * Vec3::new(
                    coated_diffuse_factor(eta, rho.x),
                    coated_diffuse_factor(eta, rho.y),
                    coated_diffuse_factor(eta, rho.z),
                )
            }
        };
    }
}

/// The material at one surface point, with the texture already looked up: all
/// that shading and bounding need.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceBsdf {
    /// Diffuse reflectance at this point.
    pub kd: Vec3,
    /// Glossy reflectance.
    pub ks: Vec3,
    /// Phong exponent.
    pub exponent: f32,
    /// Diffuse transmittance (light from below the surface).
    pub kt: Vec3,
    /// GGX reflection lobe (absent: zero tint).
    pub mf: MicrofacetLobe,
    /// Index of a dielectric coat over the diffuse term (pbrt-v4's
    /// `coateddiffuse`), 0 for none: the diffuse term is then scaled by
    /// [`coat_transmission`] of `cos θo` and of `cos θi`.
    pub coat_eta: f32,
}

/// How much of the light a smooth dielectric coat of index `eta` passes at
/// incidence cosine `cos`, relative to normal incidence: `(1 − F(cos))/(1 − F0)`,
/// in [0, 1] (F grows towards grazing). With it the coated base is the
/// smooth-plastic model's `ρ (1 − F(θi))(1 − F(θo)) / (π η² (1 − ρ F_dr,int))`
/// (Weidlich & Wilkie; Tungsten's and Mitsuba's `plastic`), of which
/// [`coated_diffuse_factor`] is the normal-incidence part.
#[inline]
pub fn coat_transmission(cos: f32, eta: f32) -> f32 {
    ((1.0 - fresnel_dielectric(cos, eta)) / (1.0 - dielectric_f0(eta))).clamp(0.0, 1.0)
}

impl SurfaceBsdf {
    /// Normalisation of the Phong lobe, (n+2)/(2π).
    #[inline]
    pub fn lobe_norm(&self) -> f32 {
        (self.exponent + 2.0) * (0.5 / PI)
    }
    /// A non-transmitting BSDF of diffuse reflectance `kd`, glossy reflectance `ks` and Phong exponent `exponent`.
    pub fn reflective(kd: Vec3, ks: Vec3, exponent: f32) -> Self {
        SurfaceBsdf {
            kd,
            ks,
            exponent,
            kt: Vec3::ZERO,
            mf: MicrofacetLobe::NONE,
            coat_eta: 0.0,
        }
    }
    /// True when the BSDF has a glossy term (Phong or microfacet).
    #[inline]
    pub fn glossy(&self) -> bool {
        self.ks.max_element() > 0.0 || self.mf.present()
    }
    /// Multiply every term by `w` (a path's throughput).
    #[inline]
    pub fn scale(&mut self, w: Vec3) {
        self.kd *= w;
        self.ks *= w;
        self.kt *= w;
        self.mf.tint *= w;
    }
    /// True when any term is non-zero.
    #[inline]
    pub fn scatters(&self) -> bool {
        self.kd.max_element() > 0.0 || self.ks.max_element() > 0.0 || self.kt.max_element() > 0.0 || self.mf.present()
    }
    /// `M = f(ωo, ωi) · |n·ωi|` for shading normal `n` (on the viewer's side), unit view direction
    /// `wo` (towards the viewer) and unit light direction `wi` (towards the light).
    #[inline]
    pub fn eval_m(&self, n: Vec3, wo: Vec3, wi: Vec3) -> Vec3 {
        let cos_i = n.dot(wi);
        if cos_i <= 0.0 {
            return self.kt * (FRAC_1_PI * -cos_i);
        }
        let mut f = self.kd * FRAC_1_PI;
        if self.coat_eta > 0.0 {
            f *= coat_transmission(cos_i, self.coat_eta) * coat_transmission(n.dot(wo), self.coat_eta);
        }
        if self.ks.max_element() > 0.0 {
            let r = 2.0 * n.dot(wo) * n - wo;
            let c = r.dot(wi);
            if c > 0.0 {
                f += self.ks * (self.lobe_norm() * c.powf(self.exponent));
            }
        }
        let m = f * cos_i;
        if self.mf.present() {
            m + self.mf.eval_m(n, wo, wi)
        } else {
            m
        }
    }
}

/// An RGB texture in linear colour (8-bit sRGB files are decoded on load).
#[derive(Clone, Debug, PartialEq)]
pub struct Texture {
    /// Source file, for messages.
    pub path: String,
    /// Width in texels.
    pub width: u32,
    /// Height in texels.
    pub height: u32,
    /// Row-major texels, row 0 at the top of the image.
    pub texels: Vec<Vec3>,
}

impl Texture {
    /// Bilinear lookup with repeat wrapping; `uv.y = 0` is the bottom of the image (OBJ convention).
    pub fn lookup(&self, uv: Vec2) -> Vec3 {
        let (w, h) = (self.width as i64, self.height as i64);
        let x = uv.x * self.width as f32 - 0.5;
        let y = (1.0 - uv.y) * self.height as f32 - 0.5;
        if !x.is_finite() || !y.is_finite() {
            return self.texels[0];
        }
        let (x0, y0) = (x.floor(), y.floor());
        let (fx, fy) = (x - x0, y - y0);
        let at = |i: i64, j: i64| {
            let (i, j) = (i.rem_euclid(w), j.rem_euclid(h));
            self.texels[(j * w + i) as usize]
        };
        let (i, j) = (x0 as i64, y0 as i64);
        let top = at(i, j) * (1.0 - fx) + at(i + 1, j) * fx;
        let bot = at(i, j + 1) * (1.0 - fx) + at(i + 1, j + 1) * fx;
        top * (1.0 - fy) + bot * fy
    }

    /// The mean of the three channels of [`Texture::lookup`]: the value of a float texture.
    pub fn lookup_float(&self, uv: Vec2) -> f32 {
        let c = self.lookup(uv);
        (c.x + c.y + c.z) / 3.0
    }
}

/// Opacity at texture coordinates `uv` of a surface with maps `maps`
/// (`textures`: the scene's), in [0, 1].
pub fn alpha_at(maps: &SurfaceMaps, textures: &[Texture], uv: Vec2) -> f32 {
    let mut a = maps.alpha;
    if let Some(t) = maps.alpha_texture.and_then(|t| textures.get(t.0 as usize)) {
        a *= t.lookup_float(uv);
    }
    a.clamp(0.0, 1.0)
}

/// Whether an alpha-masked hit of a ray with this origin and direction is
/// skipped, at opacity `a`: never at 1, always at 0, otherwise when a hash of
/// the ray (uniform in [0, 1)) exceeds `a`, as pbrt-v4 does: stochastic
/// transparency that is the same for the same ray, whatever the thread.
pub fn alpha_skips(a: f32, origin: Vec3, dir: Vec3) -> bool {
    if a >= 1.0 {
        return false;
    }
    if a <= 0.0 {
        return true;
    }
    let mut h: u64 = 0x9e37_79b9_7f4a_7c15;
    for x in [origin.x, origin.y, origin.z, dir.x, dir.y, dir.z] {
        h ^= x.to_bits() as u64;
        h = h.wrapping_mul(0xff51_afd7_ed55_8ccd);
        h ^= h >> 33;
    }
    h = h.wrapping_mul(0xc4ce_b9fe_1a85_ec53);
    h ^= h >> 33;
    let u = (h >> 40) as f32 / (1u64 << 24) as f32;
    u > a
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diffuse_m_is_albedo_over_pi_times_cosine() {
        let b = SurfaceBsdf::reflective(Vec3::splat(0.5), Vec3::ZERO, 0.0);
        let wi = Vec3::new(0.6, 0.0, 0.8);
        let m = b.eval_m(Vec3::Z, Vec3::Z, wi);
        assert!((m.x - 0.5 / PI * 0.8).abs() < 1e-6);
        assert_eq!(b.eval_m(Vec3::Z, Vec3::Z, -wi), Vec3::ZERO);
        let t = SurfaceBsdf {
            kt: Vec3::splat(0.25),
            ..b
        };
        assert!((t.eval_m(Vec3::Z, Vec3::Z, -wi).x - 0.25 / PI * 0.8).abs() < 1e-6);
    }

    /// pbrt-v4's coateddiffuse as we draw it (GGX coat + Fresnel-attenuated
    /// base): the coat passes all light at normal incidence relative to F0 and
    /// none at grazing, and coat + base reflect at most what arrives, from
    /// every angle (white furnace), for a white base.
    #[test]
    fn coated_diffuse_conserves_energy() {
        assert!((coat_transmission(1.0, 1.5) - 1.0).abs() < 1e-6);
        assert!(coat_transmission(0.0, 1.5) < 1e-6);
        let mut last = 0.0;
        for i in 0..=100 {
            let t = coat_transmission(i as f32 / 100.0, 1.5);
            assert!(t >= last - 1e-6 && t <= 1.0, "monotone in [0, 1]");
            last = t;
        }
        for eta in [1.33f32, 1.5, 2.0] {
            let kd = Vec3::splat(coated_diffuse_factor(eta, 1.0));
            let b = SurfaceBsdf {
                mf: MicrofacetLobe::new(0.3, 0.3, Fresnel::Dielectric { eta }, Vec3::ONE),
                coat_eta: eta,
                ..SurfaceBsdf::reflective(kd, Vec3::ZERO, 0.0)
            };
            for cos_o in [1.0f32, 0.7, 0.3, 0.05] {
                let wo = Vec3::new((1.0 - cos_o * cos_o).sqrt(), 0.0, cos_o);
                // ∫ M dω over the hemisphere, midpoint rule in (cos θ, φ).
                let (nt, np) = (400, 200);
                let mut e = 0.0f64;
                for i in 0..nt {
                    let c = (i as f32 + 0.5) / nt as f32;
                    let sn = (1.0 - c * c).sqrt();
                    for j in 0..np {
                        let phi = 2.0 * PI * (j as f32 + 0.5) / np as f32;
                        let wi = Vec3::new(sn * phi.cos(), sn * phi.sin(), c);
                        e += b.eval_m(Vec3::Z, wo, wi).x as f64;
                    }
                }
                let e = e * 2.0 * std::f64::consts::PI / (nt * np) as f64;
                assert!(e <= 1.02, "η {eta} cos {cos_o}: coated white albedo {e}");
                assert!(e > 0.5 || cos_o < 0.1, "η {eta} cos {cos_o}: albedo {e}");
            }
        }
    }

    #[test]
    fn fresnel_limits() {
        assert!((fresnel_dielectric(1.0, 1.5) - dielectric_f0(1.5)).abs() < 1e-6);
        assert!((fresnel_dielectric(0.0, 1.5) - 1.0).abs() < 1e-6);
        // Total internal reflection going from glass to air beyond the critical angle.
        assert_eq!(fresnel_dielectric(0.5, 1.0 / 1.5), 1.0);
        let f0 = conductor_f0(Vec3::splat(1.5), Vec3::ZERO);
        assert!((f0.x - 0.04).abs() < 1e-6);
        assert!(phong_exponent_from_alpha(1.0) >= 1.0 && phong_exponent_from_alpha(0.1) > 100.0);
        // Known values of the diffuse Fresnel reflectance of glass (η 1.5).
        assert!((diffuse_fresnel_reflectance(1.5) - 0.092).abs() < 0.003);
        assert!((diffuse_fresnel_reflectance(1.0 / 1.5) - 0.596).abs() < 0.005);
        assert!((coated_diffuse_factor(1.5, 0.578596) - 0.62).abs() < 0.01);
    }
}
