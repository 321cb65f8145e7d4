//! The particle trace of instant radiosity (Keller 1997; algorithms.md §1):
//! particles leave the lights, and at each hit on a surface with diffuse
//! reflectance an oriented VPL is stored; paths continue by Russian roulette.
//!
//! * A particle leaving source `s` (chosen with probability `p_s` ∝ luminance
//!   of its power) carries `Φ = Φ_s / p_s`; after all paths are traced every
//!   VPL is divided by the number of paths `N`, so the VPLs' total is an
//!   unbiased estimate of the indirect light.
//! * At a hit with diffuse reflectance `kd`, the VPL's intensity is `Φ·kd/π`
//!   on the surface normal, facing the side the particle came from.
//! * At a surface with diffuse transmittance `kt` (a blind, a lamp shade) a
//!   second VPL of intensity `Φ·kt/π` faces the far side: the light that
//!   passes through.
//! * The path continues with probability `q = min(1, max(kd + kt + ks))` by
//!   one of the three terms, chosen in proportion to luminance (`p_x =
//!   lum(x)/lum(kd + kt + ks)`), its power multiplied by `x/(q·p_x)`: diffuse
//!   reflection and transmission in a cosine-distributed direction on their
//!   side; the glossy lobe by sampling it about the mirror direction (weight
//!   `ks·(n+2)/(n+1)·cos θ/(q·p_s)`), so light reflected by metals reaches the
//!   diffuse surfaces it lands on as VPLs. VPLs themselves are stored for the
//!   diffuse terms only (a VPL emits diffusely).
//! * Specular surfaces (mirrors, glass) store no VPL: the particle reflects or
//!   refracts (Fresnel-chosen) and goes on, its power multiplied by the
//!   reflectance or tint (`SurfacePoint::specular_bounce`), so caustic light
//!   through glass and off mirrors reaches the surfaces behind as VPLs.
//! * Paths are traced in batches, in parallel, each from its own RNG seeded by
//!   its index, and taken in index order until `indirect` VPLs exist: the VPL
//!   set does not depend on the number of threads.

use super::direct::emitter_faces;
use super::{Light, LightParams};
use crate::accel::{offset_ray_origin, Accel, Hit};
use crate::math::{
    luminance, sample_cosine_hemisphere, sample_phong_lobe, sample_uniform_cone, sample_uniform_sphere,
    sample_uniform_triangle, Frame, Rng, Vec2, Vec3,
};
use crate::scene::material::{coat_transmission, dielectric_f0, diffuse_fresnel_reflectance, Specular};
use crate::scene::surface::SurfacePoint;
use crate::scene::{Scene, SceneLight};
use rayon::prelude::*;
use std::f32::consts::PI;

/// Random-number stream of particle paths.
const STREAM_PARTICLE: u64 = crate::streams::PARTICLE;

/// A place particles start from.
#[derive(Clone, Copy, Debug)]
enum Source {
    Face {
        corners: [Vec3; 3],
        normal: Vec3,
        power: Vec3,
    },
    Point {
        position: Vec3,
        intensity: Vec3,
    },
    Spot {
        light: Light,
    },
    Directional {
        towards: Vec3,
        irradiance: Vec3,
        center: Vec3,
        radius: f32,
    },
}

impl Source {
    fn power(&self) -> Vec3 {
        match *self {
            Source::Face { power, .. } => power,
            Source::Point { intensity, .. } => intensity * (4.0 * PI),
            Source::Spot { light } => light.intensity * (2.0 * PI * (1.0 - light.cos_outer)),
            Source::Directional { irradiance, radius, .. } => irradiance * (PI * radius * radius),
        }
    }

    /// Origin, direction and power (before dividing by the selection probability).
    fn emit(&self, rng: &mut Rng) -> (Vec3, Vec3, Vec3) {
        let u1 = Vec2::new(rng.next_f32(), rng.next_f32());
        let u2 = Vec2::new(rng.next_f32(), rng.next_f32());
        match *self {
            Source::Face {
                corners: [a, b, c],
                normal,
                power,
            } => {
                let (b1, b2) = sample_uniform_triangle(u1);
                let p = a * (1.0 - b1 - b2) + b * b1 + c * b2;
                let d = Frame::from_z(normal).to_world(sample_cosine_hemisphere(u2));
                (offset_ray_origin(p, normal), d, power)
            }
            Source::Point { position, intensity } => (position, sample_uniform_sphere(u1), intensity * (4.0 * PI)),
            Source::Spot { light } => {
                let d = Frame::from_z(light.normal).to_world(sample_uniform_cone(u1, light.cos_outer));
                let w = light.spot_factor(d) * 2.0 * PI * (1.0 - light.cos_outer);
                (light.position, d, light.intensity * w)
            }
            Source::Directional {
                towards,
                irradiance,
                center,
                radius,
            } => {
                let f = Frame::from_z(towards);
                let disk = crate::math::sample_uniform_disk(u1) * radius;
                let o = center + towards * (2.0 * radius) + f.x * disk.x + f.y * disk.y;
                (o, -towards, irradiance * (PI * radius * radius))
            }
        }
    }
}

fn sources(scene: &Scene, params: &LightParams) -> Vec<Source> {
    sources_of(scene, params, &emitter_faces(scene), true, &scene.lights)
}

/// The sources of the given emitting faces, explicit lights and (if `environment`) the environment.
fn sources_of(
    scene: &Scene,
    params: &LightParams,
    faces: &[super::direct::EmitterFace],
    environment: bool,
    lights: &[SceneLight],
) -> Vec<Source> {
    let mut out: Vec<Source> = faces
        .iter()
        .map(|f| Source::Face {
            corners: scene.mesh.corners(f.triangle as usize),
            normal: f.normal,
            power: f.power(),
        })
        .collect();
    // The scene's bounds include its socket boxes: the same disk for every filling.
    let bounds = scene.bounds();
    let (center, radius) = (bounds.center(), 0.5 * bounds.diagonal().max(1e-6));
    if environment {
        for (towards, irradiance) in super::direct::environment_directions(scene, params) {
            out.push(Source::Directional {
                towards,
                irradiance,
                center,
                radius,
            });
        }
    }
    for l in lights {
        out.push(match *l {
            SceneLight::Point { position, intensity } => Source::Point { position, intensity },
            SceneLight::Spot {
                position,
                direction,
                intensity,
                cos_inner,
                cos_outer,
            } => Source::Spot {
                light: Light::spot(position, direction, intensity, cos_inner, cos_outer),
            },
            SceneLight::Directional { direction, irradiance } => Source::Directional {
                towards: -direction.normalize(),
                irradiance,
                center,
                radius,
            },
        });
    }
    out
}

/// The particle sources of a scene and their selection CDF (∝ luminance of power).
pub(crate) struct Emitters {
    srcs: Vec<Source>,
    cdf: Vec<f32>,
}

impl Emitters {
    /// The scene's sources; `None` if it has none with positive power.
    pub(crate) fn new(scene: &Scene, params: &LightParams) -> Option<Emitters> {
        Self::from_sources(sources(scene, params))
    }

    /// The sources among the given emitting faces and explicit lights of
    /// `scene` (no environment): the light of socket content.
    pub(crate) fn of(
        scene: &Scene,
        params: &LightParams,
        faces: &[super::direct::EmitterFace],
        lights: &[SceneLight],
    ) -> Option<Emitters> {
        Self::from_sources(sources_of(scene, params, faces, false, lights))
    }

    /// Total power (luminance) of the sources.
    pub(crate) fn power(&self) -> f32 {
        self.cdf.last().copied().unwrap_or(0.0)
    }

    fn from_sources(srcs: Vec<Source>) -> Option<Emitters> {
        let mut cdf = Vec::with_capacity(srcs.len());
        let mut acc = 0.0f32;
        for s in &srcs {
            acc += luminance(s.power()).max(0.0);
            cdf.push(acc);
        }
        (!srcs.is_empty() && acc > 0.0).then_some(Emitters { srcs, cdf })
    }

    /// The particle of path `index` as it leaves its source (depth 0), or
    /// `None` if the chosen source has zero probability.
    pub(crate) fn start(&self, params: &LightParams, index: u64) -> Option<Particle> {
        let (srcs, cdf) = (&self.srcs, &self.cdf);
        let mut rng = Rng::new(params.seed, STREAM_PARTICLE, index);
        // Choose a source.
        let u = rng.next_f32() * cdf[cdf.len() - 1];
        let s = cdf.partition_point(|&c| c <= u).min(srcs.len() - 1);
        let p_s = (cdf[s] - if s == 0 { 0.0 } else { cdf[s - 1] }) / cdf[cdf.len() - 1];
        if p_s <= 0.0 {
            return None;
        }
        let (origin, dir, power) = srcs[s].emit(&mut rng);
        Some(Particle {
            origin,
            dir,
            power: power / p_s,
            depth: 0,
            rng,
        })
    }
}

/// A particle in flight: the ray it is about to trace (from `origin` with
/// tnear 0), its power, the number of ray segments traced so far, and its
/// random-number state. Everything the rest of its path depends on.
#[derive(Clone, Debug)]
pub(crate) struct Particle {
    pub origin: Vec3,
    pub dir: Vec3,
    pub power: Vec3,
    pub depth: u32,
    pub rng: Rng,
}

/// One bounce: the particle has hit `hit`; deposit its VPLs into `vpls` and
/// set up its next ray. Returns false when the path ends. (The caller counts
/// `depth`.)
pub(crate) fn scatter(scene: &Scene, hit: &Hit, p: &mut Particle, vpls: &mut Vec<Light>) -> bool {
    let Particle {
        origin,
        dir,
        power,
        rng,
        ..
    } = p;
    let sp = SurfacePoint::from_hit(scene, hit);
    if !power.is_finite() {
        return false;
    }
    let kind = scene.materials[sp.material as usize].specular_kind;
    if kind != Specular::None {
        let Some(b) = sp.specular_bounce(kind, -*dir, rng.next_f32()) else {
            return false;
        };
        *power *= b.weight;
        if power.max_element() <= 0.0 {
            return false;
        }
        *origin = b.origin;
        *dir = b.dir;
        return true;
    }
    // Face the side the particle arrived from.
    let flip = sp.ng.dot(*dir) > 0.0;
    let (mut ng, mut ns) = if flip { (-sp.ng, -sp.ns) } else { (sp.ng, sp.ns) };
    let bsdf = sp.bsdf(scene);
    let (mut kd, kt) = (bsdf.kd, bsdf.kt);
    // Under a coat, the light reaching the base is the coat's transmission at
    // the arrival angle; the VPL (a cosine emitter) carries the coat's
    // transmission averaged over its cosine lobe, `(1 − F_dr)/(1 − F0)`.
    let mut coat_out = 1.0;
    if bsdf.coat_eta > 0.0 {
        let eta = bsdf.coat_eta;
        kd *= coat_transmission(ns.dot(-*dir), eta);
        coat_out = (1.0 - diffuse_fresnel_reflectance(eta)) / (1.0 - dielectric_f0(eta));
    }
    if kd.max_element() > 0.0 {
        vpls.push(Light::oriented(sp.position, ns, *power * kd * (coat_out / PI), true));
    }
    if kt.max_element() > 0.0 {
        vpls.push(Light::oriented(sp.position, -ns, *power * kt * (1.0 / PI), true));
    }
    let ks = bsdf.ks;
    let wo = -*dir;
    // The microfacet lobe's share, by its Fresnel reflectance seen from the
    // particle (its albedo is at most that: G ≤ 1 loses, never adds).
    let km = bsdf.mf.albedo_hint(ns, wo);
    let albedo = kd + kt + ks + km;
    let q = albedo.max_element().min(1.0);
    if q <= 0.0 || rng.next_f32() >= q {
        return false;
    }
    // Choose the term to scatter by, in proportion to luminance.
    let (ld, lt, ls, lm) = (luminance(kd), luminance(kt), luminance(ks), luminance(km));
    let total = (ld + lt + ls + lm).max(1e-12);
    let u = rng.next_f32() * total;
    if u >= ld + lt + ls && lm > 0.0 {
        // Microfacet reflection: sample the visible normals; weight f·cos/pdf = F·G/G1.
        let p_m = lm / total;
        let Some((wi, w)) = bsdf.mf.sample(ns, wo, Vec2::new(rng.next_f32(), rng.next_f32())) else {
            return false;
        };
        if ns.dot(wi) <= 0.0 || wi.dot(ng) <= 0.0 {
            return false;
        }
        *power *= w / (q * p_m);
        *dir = wi;
        *origin = offset_ray_origin(sp.position, ng);
        return true;
    }
    if u >= ld + lt && ls > 0.0 {
        // Glossy reflection: sample the normalised Phong lobe about the
        // mirror direction; weight f·cos/pdf = ks·(n+2)/(n+1)·cos θ.
        let p_s = ls / total;
        let r = (2.0 * ns.dot(wo) * ns - wo).normalize();
        let u = Vec2::new(rng.next_f32(), rng.next_f32());
        let wi = Frame::from_z(r).to_world(sample_phong_lobe(u, bsdf.exponent));
        let cos_i = ns.dot(wi);
        if cos_i <= 0.0 || wi.dot(ng) <= 0.0 {
            return false;
        }
        *power *= ks * ((bsdf.exponent + 2.0) / (bsdf.exponent + 1.0) * cos_i / (q * p_s));
        *dir = wi;
        *origin = offset_ray_origin(sp.position, ng);
        return true;
    }
    if u >= ld && lt > 0.0 {
        *power *= kt / (q * lt / total);
        ng = -ng;
        ns = -ns;
    } else {
        *power *= kd / (q * ld / total);
    }
    let local = sample_cosine_hemisphere(Vec2::new(rng.next_f32(), rng.next_f32()));
    if bsdf.coat_eta > 0.0 && !(u >= ld && lt > 0.0) {
        // Leaving through the coat.
        *power *= coat_transmission(local.z, bsdf.coat_eta);
    }
    *dir = Frame::from_z(ns).to_world(local);
    if dir.dot(ng) <= 0.0 {
        return false;
    }
    *origin = offset_ray_origin(sp.position, ng);
    true
}

/// Trace one particle path; VPL intensities are not yet divided by the path count.
fn trace_path(scene: &Scene, accel: &Accel, em: &Emitters, params: &LightParams, index: u64) -> Vec<Light> {
    let mut vpls = Vec::new();
    let Some(mut p) = em.start(params, index) else {
        return vpls;
    };
    while p.depth < params.max_depth {
        let Some(hit) = accel.intersect(p.origin, p.dir, 0.0, f32::INFINITY) else {
            break;
        };
        p.depth += 1;
        if !scatter(scene, &hit, &mut p, &mut vpls) {
            break;
        }
    }
    vpls
}

/// Trace particle paths until at least `params.indirect` VPLs exist. Returns
/// the VPLs (intensities already divided by the number of paths) and that number.
pub fn trace(scene: &Scene, accel: &Accel, params: &LightParams) -> (Vec<Light>, u64) {
    let wanted = params.indirect as usize;
    let Some(em) = Emitters::new(scene, params).filter(|_| wanted > 0) else {
        return (Vec::new(), 0);
    };
    let batch = (wanted / 4).clamp(256, 65_536) as u64;
    // A scene that makes no VPLs (everything black) must still end.
    let max_paths = 64 * wanted as u64 + 1024;
    let mut vpls: Vec<Light> = Vec::with_capacity(wanted + 64);
    let mut paths = 0u64;
    'outer: while paths < max_paths {
        let start = paths;
        let results: Vec<Vec<Light>> = (start..start + batch)
            .into_par_iter()
            .map(|i| trace_path(scene, accel, &em, params, i))
            .collect();
        for r in results {
            paths += 1;
            vpls.extend(r);
            if vpls.len() >= wanted {
                break 'outer;
            }
        }
    }
    let inv = 1.0 / paths.max(1) as f32;
    for v in &mut vpls {
        v.intensity *= inv;
    }
    (vpls, paths)
}
