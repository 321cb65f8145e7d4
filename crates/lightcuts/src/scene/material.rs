//! Materials: a Lambertian diffuse term (optionally textured) plus one glossy
//! lobe (normalised Phong, from OBJ `Ks`/`Ns`), and an emission that makes the
//! triangles an area light.
//!
//! The BRDF is `f(ωo, ωi) = kd/π + ks·(n+2)/(2π)·max(0, r·ωi)^n`, with `r` the
//! mirror reflection of `ωo` about the shading normal. What lightcuts needs of
//! it, `M = f·cos θi`, is evaluated here; its upper bound over a box of
//! directions lives in `cut::bound` (algorithms.md §3).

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
    /// Phong exponent `n` of the glossy lobe (`Ns`), ≥ 0.
    pub exponent: f32,
    /// Emitted radiance (`Ke`), W·sr⁻¹·m⁻² per channel; non-zero makes the triangle an area light.
    pub emission: Vec3,
    /// Emits from both faces (the default is the front face only).
    pub two_sided: bool,
}

impl Default for Material {
    fn default() -> Self {
        Material {
            name: "default".into(),
            diffuse: Vec3::splat(0.5),
            diffuse_texture: None,
            specular: Vec3::ZERO,
            exponent: 0.0,
            emission: Vec3::ZERO,
            two_sided: false,
        }
    }
}

impl Material {
    /// True when the material emits light.
    pub fn is_emissive(&self) -> bool {
        self.emission.max_element() > 0.0
    }
    /// True when it has a glossy lobe.
    pub fn is_glossy(&self) -> bool {
        self.specular.max_element() > 0.0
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
}

impl SurfaceBsdf {
    /// Normalisation of the Phong lobe, (n+2)/(2π).
    #[inline]
    pub fn lobe_norm(&self) -> f32 {
        (self.exponent + 2.0) * (0.5 / PI)
    }
    /// `M = f(ωo, ωi) · max(0, n·ωi)` for shading normal `n`, unit view direction
    /// `wo` (towards the viewer) and unit light direction `wi` (towards the light).
    #[inline]
    pub fn eval_m(&self, n: Vec3, wo: Vec3, wi: Vec3) -> Vec3 {
        let cos_i = n.dot(wi);
        if cos_i <= 0.0 {
            return Vec3::ZERO;
        }
        let mut f = self.kd * FRAC_1_PI;
        if self.ks.max_element() > 0.0 {
            let r = 2.0 * n.dot(wo) * n - wo;
            let c = r.dot(wi);
            if c > 0.0 {
                f += self.ks * (self.lobe_norm() * c.powf(self.exponent));
            }
        }
        f * cos_i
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
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn diffuse_m_is_albedo_over_pi_times_cosine() {
        let b = SurfaceBsdf {
            kd: Vec3::splat(0.5),
            ks: Vec3::ZERO,
            exponent: 0.0,
        };
        let wi = Vec3::new(0.6, 0.0, 0.8);
        let m = b.eval_m(Vec3::Z, Vec3::Z, wi);
        assert!((m.x - 0.5 / PI * 0.8).abs() < 1e-6);
        assert_eq!(b.eval_m(Vec3::Z, Vec3::Z, -wi), Vec3::ZERO);
    }
}
