//! The two light sets of Precomputed MDLC (algorithms.md §5, stages a, b and
//! d): the *static* lights, fixed for every filling of the sockets, and the
//! *dynamic* lights of one filling.
//!
//! * Static: the direct lights of the static part (its emitters stratified
//!   as `lights::direct` does, its environment and explicit lights) and the
//!   VPLs the static particle trace left before each path entered a socket
//!   ([`super::particles::trace_static`]).
//!   Also static: each saved particle's path continued through the static
//!   scene, the sockets empty (its *empty continuation*): the VPLs it leaves
//!   are those of every filling whose content that path misses.
//! * Dynamic: the saved particles continued through the filled scene
//!   ([`super::particles::continue_each`]) whose path is not their empty
//!   continuation, bit for bit (the content changed it); the direct lights of light
//!   emitted inside a socket (emissive content stratified at the static
//!   emitters' density of lights per unit power, and a variant's explicit
//!   lights); and that light's own particles
//!   ([`super::particles::trace_socket_emitters`]).
//!
//! The filled scene's light set ([`DynamicLights::filled`]) is the static
//! set less the empty continuations of the particles whose path the content
//! changed, followed by the dynamic set; a from-scratch MDLC render of the
//! filled scene with that set is what Precomputed MDLC must match. Precomputed
//! MDLC itself keeps the empty continuations that most of the sockets'
//! variants leave alone in its cached cuts and subtracts the ones a filling
//! changes with a tree of their own ([`DynamicLights::removed`]): on the
//! Country Kitchen, for the teapot and the coffee maker, the render refines
//! 92 added and 48 subtracted lights against their trees instead of 1,586. Adding light inside a
//! socket leaves the static set unchanged (a from-scratch `LightSet::generate`
//! of the filled scene would re-split the area-light samples and the
//! particle paths over all emitters: the same light, different samples).

use super::particles::{
    continue_each, socket_emitters, static_path_count, static_source_power, trace_socket_emitters, trace_static,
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
    /// Per saved particle, the number of VPLs of its empty continuation kept
    /// as static lights (0 where most variants change the path): they are
    /// the last VPLs of `set.oriented`, in the order of `saved`. Empty: no
    /// continuation kept, every saved particle's VPLs are dynamic.
    pub continued: Vec<u32>,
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
        let mut vpls = trace.vpls;
        let each = continue_each(scene, accel, params, &trace.saved, paths);
        let stable = stable_continuations(scene, params, &trace.saved, &each, paths)?;
        let mut continued = Vec::with_capacity(each.len());
        for (v, keep) in each.into_iter().zip(stable) {
            continued.push(if keep { v.len() as u32 } else { 0 });
            if keep {
                vpls.extend(v);
            }
        }
        Self::from_parts(scene, params, vpls, trace.saved, continued, paths).map_err(crate::error::Error::InvalidParam)
    }

    /// The static lights from the static VPLs (empty continuations last),
    /// saved particles and continuation lengths of a trace (as a cache holds
    /// them); the direct lights are made again from `scene`'s static part
    /// (any filling of it). Err: `continued` does not fit `saved` and `vpls`.
    pub fn from_parts(
        scene: &Scene,
        params: &LightParams,
        vpls: Vec<Light>,
        saved: Vec<SavedParticle>,
        continued: Vec<u32>,
        paths: u64,
    ) -> std::result::Result<StaticLights, String> {
        let total: u64 = continued.iter().map(|&c| u64::from(c)).sum();
        if !continued.is_empty() && (continued.len() != saved.len() || total > vpls.len() as u64) {
            return Err(format!(
                "the static lights' continuation lengths ({} of them, {total} VPLs) do not fit its {} saved particles and {} VPLs",
                continued.len(),
                saved.len(),
                vpls.len()
            ));
        }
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
        Ok(StaticLights {
            set,
            saved,
            continued,
            paths,
            source_power: static_source_power(scene, params),
            face_power,
        })
    }

    /// The static VPLs (the tail of `set.oriented`).
    pub fn vpls(&self) -> &[Light] {
        &self.set.oriented[self.set.oriented.len() - self.set.vpl_count..]
    }

    /// Stage (d): the dynamic lights of the filled `scene` (`accel` over it),
    /// and the empty continuations they replace.
    pub fn dynamic(&self, scene: &Scene, accel: &Accel, params: &LightParams) -> DynamicLights {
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
        let each = continue_each(scene, accel, params, &self.saved, self.paths);
        let mut removed = LightSet {
            clamp_distance: self.set.clamp_distance,
            ..LightSet::default()
        };
        let mut removed_at = Vec::new();
        let mut vpls = Vec::new();
        let mut unchanged = 0;
        let mut at = self.set.oriented.len() - self.continued.iter().map(|&c| c as usize).sum::<usize>();
        for (i, new) in each.into_iter().enumerate() {
            let n = self.continued.get(i).copied().unwrap_or(0);
            let old = &self.set.oriented[at..at + n as usize];
            if same_lights(old, &new) {
                unchanged += 1;
            } else {
                removed.oriented.extend_from_slice(old);
                removed_at.extend(at..at + n as usize);
                vpls.extend(new);
            }
            at += n as usize;
        }
        let (lamp_vpls, _) = trace_socket_emitters(scene, accel, params, self.paths, self.source_power);
        vpls.extend(lamp_vpls);
        set.vpl_count = vpls.len();
        set.oriented.extend(vpls);
        removed.vpl_count = removed.oriented.len();
        DynamicLights {
            set,
            removed,
            removed_at,
            unchanged,
        }
    }
}

/// Which saved particles' empty continuations (`each`, of `saved` in the
/// static `scene`) are kept as static lights: those that at most half of
/// every socket's non-empty variants change, each variant tried alone in its
/// socket. Correct whatever the choice — a kept continuation that a filling
/// changes is subtracted ([`DynamicLights::removed`]) — but only worth it
/// where it mostly holds: a subtracted continuation costs the render twice
/// what a dynamic one does, and the cached cuts' error of its lights is not
/// cancelled. (The Cornell box's blocks fill their boxes and change most
/// paths; the kitchen's table items change 3–42% of them.)
fn stable_continuations(
    scene: &Scene,
    params: &LightParams,
    saved: &[SavedParticle],
    each: &[Vec<Light>],
    paths: u64,
) -> Result<Vec<bool>> {
    let mut stable = vec![true; saved.len()];
    if saved.is_empty() || scene.sockets.iter().all(|s| s.variants.len() <= 1) {
        return Ok(stable);
    }
    let mut parts = crate::accel::AccelParts::new(scene, &crate::accel::AccelParams::default())?;
    for socket in &scene.sockets {
        let mut changed = vec![0usize; saved.len()];
        let tried = socket.variants.len() - 1;
        for variant in &socket.variants[1..] {
            let filled = scene.with_variants(&[(socket.name.clone(), variant.name.clone())])?;
            let accel = parts.accel(&filled)?;
            let cont = continue_each(&filled, &accel, params, saved, paths);
            for (i, (a, b)) in each.iter().zip(&cont).enumerate() {
                if !same_lights(a, b) {
                    changed[i] += 1;
                }
            }
        }
        for (keep, c) in stable.iter_mut().zip(changed) {
            *keep &= 2 * c <= tried;
        }
    }
    Ok(stable)
}

/// Two lists of VPLs lie at the same places, bit for bit (positions and
/// normals): the same path. Intensities are not compared: a path that misses
/// the content crosses only static surfaces, so its intensities change only
/// with a static material edit, and the static lights keep the precomputed
/// materials' light anyway (a material edit re-shades the gather points only).
fn same_lights(a: &[Light], b: &[Light]) -> bool {
    let bits = |v: crate::math::Vec3| v.to_array().map(f32::to_bits);
    a.len() == b.len()
        && a.iter().zip(b).all(|(x, y)| {
            bits(x.position) == bits(y.position) && bits(x.normal) == bits(y.normal) && x.is_vpl == y.is_vpl
        })
}

/// The lights one filling adds to and takes from the static set.
#[derive(Clone, Debug, Default)]
pub struct DynamicLights {
    /// Added: the socket emitters' direct lights and particles, and the
    /// continuations of the saved particles whose path the content changed.
    pub set: LightSet,
    /// Taken away: the empty continuations of those particles (static VPLs,
    /// intensities as they are; Precomputed MDLC subtracts their contribution).
    pub removed: LightSet,
    /// Where `removed`'s lights are in the static set's `oriented` list.
    pub removed_at: Vec<usize>,
    /// Saved particles whose continuation is their empty continuation.
    pub unchanged: usize,
}

impl DynamicLights {
    /// The filled scene's lights: `st`'s set less `removed`, then `set`.
    pub fn filled(&self, st: &StaticLights) -> LightSet {
        let mut drop = vec![false; st.set.oriented.len()];
        for &i in &self.removed_at {
            drop[i] = true;
        }
        let kept = LightSet {
            omni: st.set.omni.clone(),
            oriented: st
                .set
                .oriented
                .iter()
                .zip(&drop)
                .filter(|(_, &d)| !d)
                .map(|(l, _)| *l)
                .collect(),
            directional: st.set.directional.clone(),
            vpl_count: st.set.vpl_count - self.removed_at.len(),
            particle_paths: st.set.particle_paths,
            clamp_distance: st.set.clamp_distance,
        };
        LightSet::concat(&kept, &self.set)
    }
}
