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

/// The scene's emitting faces as a distribution to sample points from, for
/// next-event estimation on camera paths (`gather::point`): a face is chosen
/// in proportion to its power (luminance of π·L·A), a point uniformly on it.
/// [`EmitterSampler::pdf_area`] gives the same density for a point that a ray
/// found, so that the two strategies can be weighted against each other.
#[derive(Clone, Debug, Default)]
pub struct EmitterSampler {
    faces: Vec<EmitterFace>,
    /// Cumulative face probabilities (last = 1).
    cdf: Vec<f32>,
    /// Per emissive triangle: the area density of its front face and of its back face (0 when it does not emit there).
    by_triangle: std::collections::HashMap<u32, [f32; 2]>,
    /// The largest luminance of a face's radiance.
    max_luminance: f32,
}

/// A point drawn from an [`EmitterSampler`].
#[derive(Clone, Copy, Debug)]
pub struct EmitterSample {
    /// The point.
    pub position: Vec3,
    /// Unit normal the face emits about.
    pub normal: Vec3,
    /// Emitted radiance.
    pub radiance: Vec3,
    /// Triangle index.
    pub triangle: u32,
    /// Density per unit area of drawing this point.
    pub pdf_area: f32,
}

impl EmitterSampler {
    /// The sampler over every emitting face of `scene` (empty without emitters).
    pub fn new(scene: &Scene) -> Self {
        let faces = emitter_faces(scene);
        let weights: Vec<f32> = faces
            .iter()
            .map(|f| luminance(f.power()))
            .map(|w| if w.is_finite() && w > 0.0 { w } else { 0.0 })
            .collect();
        let total: f64 = weights.iter().map(|&w| w as f64).sum();
        if faces.is_empty() || total <= 0.0 {
            return EmitterSampler::default();
        }
        let mut cdf = Vec::with_capacity(faces.len());
        let mut by_triangle = std::collections::HashMap::new();
        let mut acc = 0.0f64;
        for (f, &w) in faces.iter().zip(&weights) {
            acc += w as f64;
            cdf.push((acc / total) as f32);
            let p = (w as f64 / total) as f32 / f.area;
            let front = scene.mesh.cross(f.triangle as usize).dot(f.normal) > 0.0;
            by_triangle.entry(f.triangle).or_insert([0.0; 2])[usize::from(!front)] = p;
        }
        if let Some(last) = cdf.last_mut() {
            *last = 1.0;
        }
        let max_luminance = faces
            .iter()
            .map(|f| luminance(f.radiance))
            .filter(|l| l.is_finite())
            .fold(0.0, f32::max);
        EmitterSampler {
            faces,
            cdf,
            by_triangle,
            max_luminance,
        }
    }
    /// The largest luminance of an emitting face's radiance (0 without emitters).
    pub fn max_luminance(&self) -> f32 {
        self.max_luminance
    }
    /// True when the scene emits from no face.
    pub fn is_empty(&self) -> bool {
        self.faces.is_empty()
    }
    /// A point on an emitting face: `u` chooses the face, `uv` the point on it.
    pub fn sample(&self, scene: &Scene, u: f32, uv: Vec2) -> Option<EmitterSample> {
        if self.faces.is_empty() {
            return None;
        }
        let i = self.cdf.partition_point(|&c| c <= u).min(self.faces.len() - 1);
        let f = &self.faces[i];
        let prev = if i == 0 { 0.0 } else { self.cdf[i - 1] };
        let p = self.cdf[i] - prev;
        if p <= 0.0 {
            return None;
        }
        let [a, b, c] = scene.mesh.corners(f.triangle as usize);
        let (b1, b2) = sample_uniform_triangle(uv);
        Some(EmitterSample {
            position: a * (1.0 - b1 - b2) + b * b1 + c * b2,
            normal: f.normal,
            radiance: f.radiance,
            triangle: f.triangle,
            pdf_area: p / f.area,
        })
    }
    /// The area density with which [`EmitterSampler::sample`] draws a point of
    /// triangle `triangle` on its front (`front`: the side its vertex order's
    /// normal points to) or back face; 0 for a face that does not emit.
    pub fn pdf_area(&self, triangle: u32, front: bool) -> f32 {
        self.by_triangle.get(&triangle).map_or(0.0, |p| p[usize::from(!front)])
    }

    /// What the sampler draws from, as bits: per face its triangle, corners
    /// (in `scene`, the scene it was made for), normal, radiance and
    /// cumulative probability. Two samplers with equal keys draw the same
    /// points for the same numbers: camera paths' next-event estimates kept
    /// from one render are valid for another only then (a filling with
    /// emitting content changes every face's probability).
    pub fn key(&self, scene: &Scene) -> Vec<u32> {
        let mut key = Vec::with_capacity(self.faces.len() * 17);
        for (f, &c) in self.faces.iter().zip(&self.cdf) {
            key.push(f.triangle);
            let corners = scene.mesh.corners(f.triangle as usize);
            for v in corners.iter().chain([&f.normal, &f.radiance]) {
                key.extend(v.to_array().map(f32::to_bits));
            }
            key.push(c.to_bits());
        }
        key
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::cornell::cornell_box;

    /// Faces are drawn in proportion to their power, points uniformly on
    /// them, and the density a drawn point reports is the one
    /// [`EmitterSampler::pdf_area`] gives for it (the two strategies of a
    /// camera path's next-event estimation must agree on it); a two-sided
    /// emitter is two faces, a triangle that does not emit has density 0.
    #[test]
    fn emitter_sampler_densities_agree_with_its_draws() {
        let mut scene = cornell_box();
        let faces = emitter_faces(&scene);
        assert!(!faces.is_empty());
        let s = EmitterSampler::new(&scene);
        let total: f32 = faces.iter().map(|f| luminance(f.power())).sum();
        let mut rng = Rng::new(7, 0, 0);
        let mut counts = std::collections::HashMap::new();
        let n = 20_000;
        for _ in 0..n {
            let d = s
                .sample(&scene, rng.next_f32(), Vec2::new(rng.next_f32(), rng.next_f32()))
                .unwrap();
            let front = scene.mesh.cross(d.triangle as usize).dot(d.normal) > 0.0;
            let expect = s.pdf_area(d.triangle, front);
            assert!(
                (d.pdf_area - expect).abs() <= 1e-4 * expect,
                "{} vs {}",
                d.pdf_area,
                expect
            );
            let [a, b, c] = scene.mesh.corners(d.triangle as usize);
            // On the triangle: its sub-triangles' areas add up to its area.
            let area = |p: Vec3, q: Vec3, r: Vec3| 0.5 * (q - p).cross(r - p).length();
            let whole = area(a, b, c);
            let parts = area(d.position, b, c) + area(a, d.position, c) + area(a, b, d.position);
            assert!((parts - whole).abs() < 1e-3 * whole);
            *counts.entry(d.triangle).or_insert(0u32) += 1;
        }
        for f in &faces {
            let share = luminance(f.power()) / total;
            let got = counts.get(&f.triangle).copied().unwrap_or(0) as f32 / n as f32;
            assert!(
                (got - share).abs() < 0.03,
                "face of triangle {}: {got} vs {share}",
                f.triangle
            );
            assert!((s.pdf_area(f.triangle, true) - share / f.area).abs() < 1e-4 * share / f.area);
            assert_eq!(s.pdf_area(f.triangle, false), 0.0, "one-sided");
        }
        let dark = (0..scene.mesh.material.len() as u32)
            .find(|t| !faces.iter().any(|f| f.triangle == *t))
            .unwrap();
        assert_eq!(s.pdf_area(dark, true), 0.0);
        // Two-sided: each face gets half the triangle's share.
        let light_mat = scene.mesh.material[faces[0].triangle as usize].0 as usize;
        scene.materials[light_mat].two_sided = true;
        let s2 = EmitterSampler::new(&scene);
        let t = faces[0].triangle;
        assert!(s2.pdf_area(t, true) > 0.0);
        assert!((s2.pdf_area(t, true) - s2.pdf_area(t, false)).abs() < 1e-6 * s2.pdf_area(t, true));
        assert!((s2.pdf_area(t, true) - 0.5 * s.pdf_area(t, true)).abs() < 1e-4 * s.pdf_area(t, true));
        assert!(EmitterSampler::default().is_empty());
        assert!(EmitterSampler::default()
            .sample(&scene, 0.5, Vec2::splat(0.5))
            .is_none());
    }
}
