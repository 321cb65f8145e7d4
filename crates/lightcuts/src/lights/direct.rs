//! Direct lights (algorithms.md §1): emissive triangles are stratified into
//! oriented point lights, each carrying its share of the emitted power;
//! point and spot lights become omni lights, directional lights stay directional,
//! and an environment light is importance-sampled into
//! `LightParams::environment_lights` directional lights
//! (`Environment::sample_directions`), as the Lightcuts paper does with its
//! HDR environment maps.
//!
//! Allocation: `LightParams::area_samples` lights are split over the emissive
//! triangles in proportion to their power (luminance of π·L·A per emitting
//! face), at least one per face. Within a triangle the samples are a
//! Cranley–Patterson-rotated Hammersley set mapped onto the triangle, so they
//! are stratified. A sample of a triangle of area `A` with `n` samples carries
//! intensity `L·A/n` (W/sr on its normal; cosine emission).

use super::{Light, LightParams, LightSet};
use crate::math::{luminance, radical_inverse, sample_uniform_triangle, Rng, Vec2, Vec3};
use crate::scene::{Scene, SceneLight};
use std::f32::consts::PI;

/// Random-number stream of area-light sampling.
const STREAM_AREA: u64 = crate::streams::AREA;

/// One emitting face of a triangle.
#[derive(Clone, Copy, Debug)]
pub struct EmitterFace {
    /// Triangle index.
    pub triangle: u32,
    /// Unit normal the face emits about.
    pub normal: Vec3,
    /// Emitted radiance.
    pub radiance: Vec3,
    /// Area.
    pub area: f32,
}

impl EmitterFace {
    /// Emitted power π·L·A (W per channel).
    pub fn power(&self) -> Vec3 {
        self.radiance * (PI * self.area)
    }
}

/// Every emitting face of the scene (two per two-sided emissive triangle).
pub fn emitter_faces(scene: &Scene) -> Vec<EmitterFace> {
    let mut faces = Vec::new();
    for (t, m) in scene.mesh.material.iter().enumerate() {
        let mat = &scene.materials[m.0 as usize];
        if !mat.is_emissive() {
            continue;
        }
        let area = scene.mesh.area(t);
        let n = scene.mesh.cross(t).normalize_or_zero();
        if area <= 0.0 || n == Vec3::ZERO {
            continue;
        }
        faces.push(EmitterFace {
            triangle: t as u32,
            normal: n,
            radiance: mat.emission,
            area,
        });
        if mat.two_sided {
            faces.push(EmitterFace {
                triangle: t as u32,
                normal: -n,
                radiance: mat.emission,
                area,
            });
        }
    }
    faces
}

/// The direct lights of `scene` (no VPLs).
pub fn generate(scene: &Scene, params: &LightParams) -> LightSet {
    let mut set = LightSet::default();

    // Stratify area lights in proportion to power.
    let faces = emitter_faces(scene);
    let total: f32 = faces.iter().map(|f| luminance(f.power())).sum();
    stratify_faces(scene, params, &faces, total, 0, &mut set.oriented);
    // The environment.
    for (towards, irradiance) in environment_directions(scene, params) {
        set.directional.push(Light::directional(towards, irradiance));
    }

    // Explicit lights.
    for l in &scene.lights {
        push_explicit(&mut set, l);
    }
    set
}

/// Add the point light of an explicit scene light to `set`: point and spot
/// lights are omni lights, directional lights directional.
pub fn push_explicit(set: &mut LightSet, l: &SceneLight) {
    match *l {
        SceneLight::Point { position, intensity } => set.omni.push(Light::omni(position, intensity)),
        SceneLight::Spot {
            position,
            direction,
            intensity,
            cos_inner,
            cos_outer,
        } => set
            .omni
            .push(Light::spot(position, direction, intensity, cos_inner, cos_outer)),
        SceneLight::Directional { direction, irradiance } => set
            .directional
            .push(Light::directional(-direction.normalize(), irradiance)),
    }
}

/// Stratify emitting `faces` into oriented lights, `params.area_samples ·
/// lum(power)/total` per face (at least one), appended to `out`. Face `i`
/// draws its rotation from random stream `(seed, area, stream_base + i)`.
/// [`generate`] passes every face of the scene and their total power;
/// Precomputed MDLC passes a socket's emitting faces with the static scene's
/// total, so that they get the same density of lights as the static emitters
/// without changing those.
pub fn stratify_faces(
    scene: &Scene,
    params: &LightParams,
    faces: &[EmitterFace],
    total: f32,
    stream_base: u64,
    out: &mut Vec<Light>,
) {
    for (fi, f) in faces.iter().enumerate() {
        let share = if total > 0.0 {
            luminance(f.power()) / total
        } else {
            1.0 / faces.len() as f32
        };
        let n = ((params.area_samples as f32 * share).round() as u32).clamp(1, params.area_samples.max(1));
        let [a, b, c] = scene.mesh.corners(f.triangle as usize);
        let mut rng = Rng::new(params.seed, STREAM_AREA, stream_base + fi as u64);
        let rot = Vec2::new(rng.next_f32(), rng.next_f32());
        let intensity = f.radiance * (f.area / n as f32);
        for i in 0..n {
            let u = (Vec2::new((i as f32 + 0.5) / n as f32, radical_inverse(i, 2)) + rot).fract();
            let (b1, b2) = sample_uniform_triangle(u);
            let p = a * (1.0 - b1 - b2) + b * b1 + c * b2;
            out.push(Light::oriented(p, f.normal, intensity, false));
        }
    }
}

/// The directional lights `(towards_light, irradiance)` standing in for the
/// scene's environment light (none without one).
pub fn environment_directions(scene: &Scene, params: &LightParams) -> Vec<(Vec3, Vec3)> {
    scene.environment.as_ref().map_or_else(Vec::new, |e| {
        e.sample_directions(&scene.textures, params.environment_lights, params.seed)
    })
}
