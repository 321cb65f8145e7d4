//! The two light sets of Precomputed MDLC (algorithms.md §5, stages a, b and
//! d): the *static* lights, fixed for every filling of the sockets, and the
//! *dynamic* lights of one filling.
//!
//! * Static: the direct lights of the static part (its emitters stratified
//!   as `lights::direct` does, its environment and explicit lights) and the
//!   VPLs the static particle trace left before each path entered a socket
//!   ([`super::particles::trace_static`]).
//! * Dynamic: the saved particles continued through the filled scene
//!   ([`super::particles::continue_particles`]); the direct lights of light
//!   emitted inside a socket (emissive content stratified at the static
//!   emitters' density of lights per unit power, and a variant's explicit
//!   lights); and that light's own particles
//!   ([`super::particles::trace_socket_emitters`]).
//!
//! The filled scene's light set is the static set followed by the dynamic
//! one ([`LightSet::concat`]); a from-scratch MDLC render of the filled scene
//! with that set is what Precomputed MDLC must match. Adding light inside a
//! socket leaves the static set unchanged (a from-scratch `LightSet::generate`
//! of the filled scene would re-split the area-light samples and the
//! particle paths over all emitters: the same light, different samples).

use super::particles::{
    continue_particles, socket_emitters, static_path_count, static_source_power, trace_socket_emitters, trace_static,
    SavedParticle,
};
use crate::accel::Accel;
use crate::error::Result;
use crate::lights::direct::{emitter_faces, environment_directions, push_explicit, stratify_faces};
use crate::lights::{Light, LightParams, LightSet};
use crate::math::luminance;
use crate::scene::Scene;

/// Random-stream offset of socket emitters' area-light samples.
const SOCKET_AREA_STREAM_BASE: u64 = crate::streams::SOCKET_AREA_INDEX_BASE;

/// The static lights and what the dynamic ones start from.
#[derive(Clone, Debug, Default)]
pub struct StaticLights {
    /// Direct lights of the static part, then the static VPLs.
    pub set: LightSet,
    /// Particles saved where they entered a socket.
    pub saved: Vec<SavedParticle>,
    /// Particle paths of the static trace.
    pub paths: u64,
    /// Particle-source power (luminance) of the static part.
    pub source_power: f32,
    /// Power (luminance) of the static emitting faces (the area-light density reference).
    pub face_power: f32,
}

impl StaticLights {
    /// Stages (a)–(b): trace the static part of `scene` (its sockets empty:
    /// `accel` must be built over that scene).
    pub fn trace(scene: &Scene, accel: &Accel, params: &LightParams) -> Result<StaticLights> {
        let paths = if params.indirect > 0 && scene.has_light() {
            static_path_count(scene, accel, params)
        } else {
            0
        };
        let trace = trace_static(scene, accel, params, paths)?;
        Ok(Self::from_parts(scene, params, trace.vpls, trace.saved, paths))
    }

    /// The static lights from the static VPLs and saved particles of a trace
    /// (as a cache holds them); the direct lights are made again from
    /// `scene`'s static part (any filling of it).
    pub fn from_parts(
        scene: &Scene,
        params: &LightParams,
        vpls: Vec<Light>,
        saved: Vec<SavedParticle>,
        paths: u64,
    ) -> StaticLights {
        let part = scene.static_part();
        let (n_tri, n_lights) = (part.triangles, part.lights);
        let faces: Vec<_> = emitter_faces(scene)
            .into_iter()
            .filter(|f| (f.triangle as usize) < n_tri)
            .collect();
        let face_power: f32 = faces.iter().map(|f| luminance(f.power())).sum();
        let mut set = LightSet::default();
        stratify_faces(scene, params, &faces, face_power, 0, &mut set.oriented);
        for (towards, irradiance) in environment_directions(scene, params) {
            set.directional.push(Light::directional(towards, irradiance));
        }
        for l in &scene.lights[..n_lights] {
            push_explicit(&mut set, l);
        }
        set.clamp_distance = params.clamp_distance * scene.bounds().diagonal();
        set.vpl_count = vpls.len();
        set.particle_paths = paths;
        set.oriented.extend(vpls);
        StaticLights {
            set,
            saved,
            paths,
            source_power: static_source_power(scene, params),
            face_power,
        }
    }

    /// The static VPLs (the tail of `set.oriented`).
    pub fn vpls(&self) -> &[Light] {
        &self.set.oriented[self.set.oriented.len() - self.set.vpl_count..]
    }

    /// Stage (d): the dynamic lights of the filled `scene` (`accel` over it).
    pub fn dynamic(&self, scene: &Scene, accel: &Accel, params: &LightParams) -> LightSet {
        let mut set = LightSet {
            clamp_distance: self.set.clamp_distance,
            ..LightSet::default()
        };
        let (faces, lights) = socket_emitters(scene);
        let total = if self.face_power > 0.0 {
            self.face_power
        } else {
            faces.iter().map(|f| luminance(f.power())).sum()
        };
        stratify_faces(scene, params, &faces, total, SOCKET_AREA_STREAM_BASE, &mut set.oriented);
        for l in &lights {
            push_explicit(&mut set, l);
        }
        let mut vpls = continue_particles(scene, accel, params, &self.saved, self.paths);
        let (lamp_vpls, _) = trace_socket_emitters(scene, accel, params, self.paths, self.source_power);
        vpls.extend(lamp_vpls);
        set.vpl_count = vpls.len();
        set.oriented.extend(vpls);
        set
    }
}
