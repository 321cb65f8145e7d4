//! Gather points (algorithms.md §4): the camera samples of a pixel, stratified
//! over the pixel (anti-aliasing) and over the lens (depth of field), each with
//! a strength `S`; a pixel's strengths sum to 1 (box filter one pixel wide).
//!
//! Samples: a Hammersley set of `K` points (film: (i+½)/K and the base-2
//! radical inverse; lens: radical inverses in bases 3 and 5), Cranley–Patterson
//! rotated by the pixel's own random offset, so every pixel is stratified and
//! the sample set depends only on (seed, pixel).

use crate::accel::Accel;
use crate::math::{radical_inverse, Rng, Vec2, Vec3};
use crate::scene::material::SurfaceBsdf;
use crate::scene::surface::SurfacePoint;
use crate::scene::Scene;

/// Random-number stream of pixel sampling.
pub const STREAM_PIXEL: u64 = 3;

/// A camera sample that hit a surface: everything needed to shade it.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GatherPoint {
    /// Position.
    pub position: Vec3,
    /// Unit geometric normal, on the viewer's side.
    pub ng: Vec3,
    /// Unit shading normal, on the viewer's side.
    pub ns: Vec3,
    /// Unit direction towards the viewer.
    pub wo: Vec3,
    /// Mirror reflection of `wo` about `ns` (axis of the glossy lobe).
    pub refl: Vec3,
    /// The BSDF here.
    pub bsdf: SurfaceBsdf,
    /// Strength `S` (the sample's share of its pixel's filter weight).
    pub strength: f32,
    /// Radiance emitted towards the viewer (an area light seen directly).
    pub emitted: Vec3,
}

impl GatherPoint {
    /// True if the BSDF can reflect anything (points that cannot only add emission).
    pub fn reflects(&self) -> bool {
        self.bsdf.kd.max_element() > 0.0 || self.bsdf.ks.max_element() > 0.0
    }
}

/// How pixels are sampled.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct PixelSampling {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Camera samples per pixel.
    pub spp: u32,
    /// Random seed.
    pub seed: u64,
}

/// The gather points of pixel `(x, y)`. Samples that miss the scene add
/// nothing (black background) but keep their share of the filter: every
/// returned point has strength `1/spp`.
pub fn points_for_pixel(
    scene: &Scene,
    accel: &Accel,
    (x, y): (u32, u32),
    sampling: &PixelSampling,
    out: &mut Vec<GatherPoint>,
) {
    let PixelSampling {
        width,
        height,
        spp,
        seed,
    } = *sampling;
    out.clear();
    let pixel = y as u64 * width as u64 + x as u64;
    let mut rng = Rng::new(seed, STREAM_PIXEL, pixel);
    let rot = [rng.next_f32(), rng.next_f32(), rng.next_f32(), rng.next_f32()];
    let strength = 1.0 / spp as f32;
    for i in 0..spp {
        let film = Vec2::new(
            ((i as f32 + 0.5) / spp as f32 + rot[0]).fract(),
            (radical_inverse(i, 2) + rot[1]).fract(),
        );
        let lens = Vec2::new(
            (radical_inverse(i, 3) + rot[2]).fract(),
            (radical_inverse(i, 5) + rot[3]).fract(),
        );
        let ray = scene
            .camera
            .generate_ray(Vec2::new(x as f32, y as f32) + film, width, height, lens);
        let Some(hit) = accel.intersect(ray.origin, ray.dir, 0.0, f32::INFINITY) else {
            continue;
        };
        let sp = SurfacePoint::from_hit(scene, &hit);
        let wo = -ray.dir;
        let emitted = sp.emitted(scene, wo);
        let (ng, ns) = if sp.ng.dot(wo) < 0.0 {
            (-sp.ng, -sp.ns)
        } else {
            (sp.ng, sp.ns)
        };
        let refl = (2.0 * ns.dot(wo) * ns - wo).normalize_or_zero();
        out.push(GatherPoint {
            position: sp.position,
            ng,
            ns,
            wo,
            refl,
            bsdf: sp.bsdf(scene),
            strength,
            emitted,
        });
    }
}
