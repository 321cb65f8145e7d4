//! Stages (a) and (d) of precomputed MDLC (algorithms.md §5): the particle
//! trace split at the socket boxes.
//!
//! * [`trace_static`] traces a fixed number of particle paths through the
//!   static scene (sockets empty). VPLs deposited before a path first enters a
//!   socket box are static; at that moment the particle is saved
//!   ([`SavedParticle`]: entry point, direction, power, depth and the whole
//!   random-number state) and the static trace of that path stops.
//! * [`continue_particles`] continues the saved particles through the filled
//!   scene, depositing the dynamic VPLs.
//! * [`trace_fixed`] is the from-scratch reference: the same paths through
//!   the filled scene in one go.
//!
//! **Exactness.** A path's segment "enters a socket" when the ray, before its
//! hit on the static scene (or to infinity on a miss), meets the socket box
//! grown by twice [`Socket::tolerance`] (variant content lies within one
//! tolerance of the box, so any hit on content lies past the entry point).
//! The particle is saved at the entry point `o + t·d` (or at its origin `o`
//! if the ray starts inside the box) and continued from there with tnear 0:
//! the entry point is in free space, since static geometry never crosses a
//! box's interior. A hit on static geometry inside or on the boundary of a
//! box (the floor a socket stands on) is found by the continuation, so it
//! counts as dynamic, which is right: the content may shadow it.
//!
//! [`trace_fixed`] restarts each ray at the same place (its first socket
//! entry, computed by the same expression), so that the union of the static
//! and continued VPLs equals its VPLs bit for bit, as a multiset. Without
//! that restart the from-scratch trace differs only by float rounding (the
//! restart moves the ray origin along the ray, in free space); on a scene
//! without sockets [`trace_fixed`] is exactly [`crate::lights::particle::trace`]
//! with its path count.
//!
//! Light emitted *inside* a socket (an emissive variant, a variant's lights)
//! starts paths of its own ([`trace_socket_emitters`], their own random
//! streams and path count), so the static paths stay the same for every
//! filling; a from-scratch `lights::particle::trace` of such a filled scene
//! would split its paths over all emitters instead, so for such a variant
//! [`trace_fixed`] is not the reference (`super::lights` builds the light set
//! both renders use). Directional and environment sources are sized by
//! `Scene::bounds`, which includes the socket boxes, so they do not change
//! with the content either.
//!
//! [`Socket::tolerance`]: crate::scene::socket::Socket::tolerance

use crate::accel::Accel;
use crate::error::{Error, Result};
use crate::lights::particle::{scatter, Emitters, Particle};
use crate::lights::{Light, LightParams};
use crate::math::{Aabb, Rng, Vec3};
use crate::scene::Scene;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// A particle saved where its path first entered a socket box: everything the
/// rest of its path depends on. (Russian roulette's continuation probability
/// is recomputed at each hit from the material, so it needs no state.)
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SavedParticle {
    /// Index of the path (its random numbers come from `(seed, particle stream, path)`).
    pub path: u64,
    /// Where the path continues from, with tnear 0: the box entry point, or
    /// the segment's origin if it starts inside the box.
    pub origin: Vec3,
    /// Direction of the segment.
    pub dir: Vec3,
    /// Power carried (already divided by the source's selection probability,
    /// not yet by the number of paths).
    pub power: Vec3,
    /// Ray segments traced so far (hits processed); the path ends at `LightParams::max_depth`.
    pub depth: u32,
    /// The random-number generator's state at the entry.
    pub rng: Rng,
}

impl SavedParticle {
    fn from_particle(path: u64, p: Particle) -> SavedParticle {
        SavedParticle {
            path,
            origin: p.origin,
            dir: p.dir,
            power: p.power,
            depth: p.depth,
            rng: p.rng,
        }
    }
    fn to_particle(&self) -> Particle {
        Particle {
            origin: self.origin,
            dir: self.dir,
            power: self.power,
            depth: self.depth,
            rng: self.rng.clone(),
        }
    }
}

/// The result of [`trace_static`].
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct StaticTrace {
    /// VPLs deposited before their path first entered a socket box
    /// (intensities divided by [`StaticTrace::paths`]).
    pub vpls: Vec<Light>,
    /// The particles that entered a socket box, in path order.
    pub saved: Vec<SavedParticle>,
    /// Number of paths traced (all of them, saved or not).
    pub paths: u64,
}

/// The number of paths the ordinary trace ([`crate::lights::particle::trace`])
/// needs for `params.indirect` VPLs in `scene`: the fixed path count to use
/// for the static scene and for every filling of it.
pub fn static_path_count(scene: &Scene, accel: &Accel, params: &LightParams) -> u64 {
    crate::lights::particle::trace(scene, accel, params).1
}

/// What a path does at a socket box.
#[derive(Clone, Copy, PartialEq, Eq)]
enum Mode {
    /// Stop and return the particle at its first entry (the static trace).
    Save,
    /// Restart the ray at its first entry and go on (the from-scratch reference).
    Split,
    /// Ignore the boxes (a continuation; a scene without sockets).
    Plain,
}

/// The socket boxes, grown by twice their tolerance.
pub(crate) fn socket_boxes(scene: &Scene) -> Vec<Aabb> {
    scene
        .sockets
        .iter()
        .map(|s| {
            let t = Vec3::splat(2.0 * s.tolerance());
            Aabb {
                min: s.bounds.min - t,
                max: s.bounds.max + t,
            }
        })
        .collect()
}

/// The ray parameter where `o + t·d` (t ≥ 0) first enters one of `boxes`
/// before `t_hit`, 0 if it starts inside one; `None` if it meets none.
fn first_entry(boxes: &[Aabb], o: Vec3, d: Vec3, t_hit: f32) -> Option<f32> {
    let mut best: Option<f32> = None;
    'boxes: for b in boxes {
        let (mut t0, mut t1) = (f32::NEG_INFINITY, f32::INFINITY);
        for k in 0..3 {
            let (lo, hi, ok, dk) = (b.min[k], b.max[k], o[k], d[k]);
            if dk == 0.0 {
                if ok < lo || ok > hi {
                    continue 'boxes;
                }
                continue;
            }
            let (ta, tb) = ((lo - ok) / dk, (hi - ok) / dk);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
        if t0 <= t1 && t1 > 0.0 && t0 < t_hit {
            let te = t0.max(0.0);
            best = Some(best.map_or(te, |b: f32| b.min(te)));
        }
    }
    best
}

/// Trace particle `p` on in `mode`; VPLs (undivided) go to `vpls`. Returns
/// the particle at its first socket entry in [`Mode::Save`].
fn run(
    scene: &Scene,
    accel: &Accel,
    params: &LightParams,
    boxes: &[Aabb],
    mut p: Particle,
    mode: Mode,
    vpls: &mut Vec<Light>,
) -> Option<Particle> {
    let mut watch = mode != Mode::Plain && !boxes.is_empty();
    while p.depth < params.max_depth {
        let hit = accel.intersect(p.origin, p.dir, 0.0, f32::INFINITY);
        if watch {
            let t_hit = hit.as_ref().map_or(f32::INFINITY, |h| h.t);
            if let Some(te) = first_entry(boxes, p.origin, p.dir, t_hit) {
                if te > 0.0 {
                    p.origin += p.dir * te;
                }
                if mode == Mode::Save {
                    return Some(p);
                }
                watch = false;
                if te > 0.0 {
                    continue;
                }
            }
        }
        let Some(hit) = hit else {
            break;
        };
        p.depth += 1;
        if !scatter(scene, &hit, &mut p, vpls) {
            break;
        }
    }
    None
}

fn divide(vpls: &mut [Light], paths: u64) {
    let inv = 1.0 / paths.max(1) as f32;
    for v in vpls {
        v.intensity *= inv;
    }
}

/// Stage (a): trace paths `0..paths` through the static scene `scene` (every
/// socket empty or unfilled), keeping the VPLs deposited before each path's
/// first socket entry and saving the particles that enter a socket.
/// A scene with socket content is [`Error::InvalidParam`].
pub fn trace_static(scene: &Scene, accel: &Accel, params: &LightParams, paths: u64) -> Result<StaticTrace> {
    if scene.static_triangles() != scene.mesh.len()
        || scene
            .sockets
            .iter()
            .any(|s| s.fill.as_ref().is_some_and(|f| f.variant != 0))
    {
        return Err(Error::InvalidParam(
            "the static particle trace needs the scene with its sockets empty".into(),
        ));
    }
    let Some(em) = Emitters::new(scene, params) else {
        return Ok(StaticTrace {
            paths,
            ..StaticTrace::default()
        });
    };
    let boxes = socket_boxes(scene);
    let results: Vec<(Vec<Light>, Option<SavedParticle>)> = (0..paths)
        .into_par_iter()
        .map(|i| {
            let mut vpls = Vec::new();
            let saved = em
                .start(params, i)
                .and_then(|p| run(scene, accel, params, &boxes, p, Mode::Save, &mut vpls))
                .map(|p| SavedParticle::from_particle(i, p));
            (vpls, saved)
        })
        .collect();
    let mut out = StaticTrace {
        paths,
        ..StaticTrace::default()
    };
    for (v, s) in results {
        out.vpls.extend(v);
        out.saved.extend(s);
    }
    divide(&mut out.vpls, paths);
    Ok(out)
}

/// Stage (d): continue each saved particle through the filled scene `scene`
/// from its entry point, same direction and random-number state, depositing
/// VPLs as the ordinary trace does. Intensities are divided by `paths` (the
/// static trace's path count); the VPLs come in the order of `saved`.
pub fn continue_particles(
    scene: &Scene,
    accel: &Accel,
    params: &LightParams,
    saved: &[SavedParticle],
    paths: u64,
) -> Vec<Light> {
    continue_each(scene, accel, params, saved, paths)
        .into_iter()
        .flatten()
        .collect()
}

/// [`continue_particles`] particle by particle: each saved particle's VPLs
/// (intensities divided by `paths`), in the order of `saved`.
pub fn continue_each(
    scene: &Scene,
    accel: &Accel,
    params: &LightParams,
    saved: &[SavedParticle],
    paths: u64,
) -> Vec<Vec<Light>> {
    saved
        .par_iter()
        .map(|s| {
            let mut vpls = Vec::new();
            run(scene, accel, params, &[], s.to_particle(), Mode::Plain, &mut vpls);
            divide(&mut vpls, paths);
            vpls
        })
        .collect()
}

/// The reference: paths `0..paths` traced through `scene` from scratch, each
/// ray restarted at its first socket entry (see the module doc). The VPLs'
/// intensities are divided by `paths`; they come in path order.
pub fn trace_fixed(scene: &Scene, accel: &Accel, params: &LightParams, paths: u64) -> Vec<Light> {
    let Some(em) = Emitters::new(scene, params) else {
        return Vec::new();
    };
    let boxes = socket_boxes(scene);
    let results: Vec<Vec<Light>> = (0..paths)
        .into_par_iter()
        .map(|i| {
            let mut vpls = Vec::new();
            if let Some(p) = em.start(params, i) {
                run(scene, accel, params, &boxes, p, Mode::Split, &mut vpls);
            }
            vpls
        })
        .collect();
    let mut out: Vec<Light> = results.into_iter().flatten().collect();
    divide(&mut out, paths);
    out
}

/// Path indices of socket emitters' particles start here (their own random streams).
const SOCKET_PATH_BASE: u64 = 1 << 40;

/// Particles of the light emitted by socket content (emissive triangles past
/// the static ones, and the variants' lights), traced through the filled
/// `scene`. The path count is the static trace's `static_paths` scaled by
/// the content's share of power, `static_paths · P_content / P_static`
/// (between 256 and `4 · static_paths`; `static_paths` when nothing static
/// emits), so each particle carries about the power a static one does.
/// Returns the VPLs (intensities divided by the path count) and that count.
pub fn trace_socket_emitters(
    scene: &Scene,
    accel: &Accel,
    params: &LightParams,
    static_paths: u64,
    static_power: f32,
) -> (Vec<Light>, u64) {
    let (faces, lights) = socket_emitters(scene);
    let Some(em) = Emitters::of(scene, params, &faces, &lights) else {
        return (Vec::new(), 0);
    };
    if params.indirect == 0 || static_paths == 0 {
        return (Vec::new(), 0);
    }
    let paths = if static_power > 0.0 {
        ((static_paths as f64 * em.power() as f64 / static_power as f64).ceil() as u64).clamp(256, 4 * static_paths)
    } else {
        static_paths
    };
    let results: Vec<Vec<Light>> = (0..paths)
        .into_par_iter()
        .map(|i| {
            let mut vpls = Vec::new();
            if let Some(p) = em.start(params, SOCKET_PATH_BASE + i) {
                run(scene, accel, params, &[], p, Mode::Plain, &mut vpls);
            }
            vpls
        })
        .collect();
    let mut out: Vec<Light> = results.into_iter().flatten().collect();
    divide(&mut out, paths);
    (out, paths)
}

/// Total particle-source power (luminance) of the static part of `scene`
/// (its emitting static faces, static lights and environment).
pub fn static_source_power(scene: &Scene, params: &LightParams) -> f32 {
    let part = scene.static_part();
    let (n_tri, n_lights) = (part.triangles, part.lights);
    let faces: Vec<_> = crate::lights::direct::emitter_faces(scene)
        .into_iter()
        .filter(|f| (f.triangle as usize) < n_tri)
        .collect();
    let sources = Emitters::of(scene, params, &faces, &scene.lights[..n_lights]).map_or(0.0, |e| e.power());
    let r = 0.5 * scene.bounds().diagonal().max(1e-6);
    let env: f32 = crate::lights::direct::environment_directions(scene, params)
        .iter()
        .map(|&(_, irr)| crate::math::luminance(irr) * std::f32::consts::PI * r * r)
        .sum();
    sources + env
}

/// The emitting faces and explicit lights of `scene`'s socket content.
pub fn socket_emitters(scene: &Scene) -> (Vec<crate::lights::direct::EmitterFace>, Vec<crate::scene::SceneLight>) {
    let part = scene.static_part();
    let (n_tri, n_lights) = (part.triangles, part.lights);
    let faces = crate::lights::direct::emitter_faces(scene)
        .into_iter()
        .filter(|f| (f.triangle as usize) >= n_tri)
        .collect();
    (faces, scene.lights[n_lights.min(scene.lights.len())..].to_vec())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::accel::thread_pool;
    use crate::scene::load::load;

    const CAMERA: &str = "[camera]\nposition = [0, 2, 6]\nlook_at = [0, 0, 0]\nfov_y = 40\n";
    /// A 4×4 quad at y = 0.
    const QUAD_OBJ: &str = "v -2 0 -2\nv 2 0 -2\nv 2 0 2\nv -2 0 2\nf 1 3 2\nf 1 4 3\n";
    /// A unit cube [0,1]³.
    const CUBE_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
        f 1 3 2\nf 1 4 3\nf 5 6 7\nf 5 7 8\nf 1 2 6\nf 1 6 5\nf 4 8 7\nf 4 7 3\nf 1 5 8\nf 1 8 4\nf 2 3 7\nf 2 7 6\n";

    /// A floor and a ceiling, a point light between them, and a socket
    /// standing on the floor with variants `block` (a diffuse cube inside),
    /// `glossy` (a floating Phong cube) and `mirror` (a mirror cube, made so in [`load_scene`]).
    fn scene_text() -> String {
        format!(
            "{CAMERA}\
            [[light]]\ntype = \"point\"\nposition = [0.3, 2.5, 0.2]\nintensity = 10\n\
            [[mesh]]\nfile = \"quad.obj\"\nmaterial = {{ kd = 0.7 }}\n\
            [[mesh]]\nfile = \"quad.obj\"\ntransform = {{ translate = [0, 3, 0] }}\nmaterial = {{ kd = [0.6, 0.5, 0.4] }}\n\
            [[socket]]\nname = \"s\"\nmin = [-1, 0, -1]\nmax = [1, 1.5, 1]\n\
            [[socket.variant]]\nname = \"block\"\n[[socket.variant.mesh]]\nfile = \"cube.obj\"\n\
            transform = {{ scale = 0.8, translate = [-0.4, 0, -0.5] }}\nmaterial = {{ kd = [0.2, 0.8, 0.3] }}\n\
            [[socket.variant]]\nname = \"glossy\"\n[[socket.variant.mesh]]\nfile = \"cube.obj\"\n\
            transform = {{ scale = 0.6, translate = [0.1, 0.2, -0.3] }}\nmaterial = {{ kd = 0.2, ks = 0.6, ns = 20 }}\n\
            [[socket.variant]]\nname = \"mirror\"\n[[socket.variant.mesh]]\nfile = \"cube.obj\"\n\
            transform = {{ scale = 0.7, translate = [-0.6, 0, -0.2] }}\n"
        )
    }

    fn load_scene() -> (tempfile::TempDir, Scene) {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("quad.obj"), QUAD_OBJ).unwrap();
        std::fs::write(dir.path().join("cube.obj"), CUBE_OBJ).unwrap();
        let p = dir.path().join("scene.toml");
        std::fs::write(&p, scene_text()).unwrap();
        let mut s = load(&p).unwrap();
        // The mirror variant's material is a perfect mirror (not expressible in the scene file's override).
        let v = s.sockets[0].variant("mirror").unwrap();
        for m in &mut s.sockets[0].variants[v].materials {
            m.specular_kind = crate::scene::material::Specular::Mirror {
                reflectance: Vec3::splat(0.9),
            };
        }
        (dir, s)
    }

    fn params() -> LightParams {
        LightParams {
            indirect: 3000,
            ..LightParams::default()
        }
    }

    /// Every field of a light, as bits, for an exact multiset comparison.
    fn key(l: &Light) -> [u32; 12] {
        let v = |x: Vec3| [x.x.to_bits(), x.y.to_bits(), x.z.to_bits()];
        let (p, n, i) = (v(l.position), v(l.normal), v(l.intensity));
        [
            p[0],
            p[1],
            p[2],
            n[0],
            n[1],
            n[2],
            i[0],
            i[1],
            i[2],
            l.cos_outer.to_bits(),
            l.cos_inner.to_bits(),
            l.is_vpl as u32,
        ]
    }

    fn sorted(a: &[Light]) -> Vec<[u32; 12]> {
        let mut k: Vec<_> = a.iter().map(key).collect();
        k.sort_unstable();
        k
    }

    /// Static trace + continuation through `filled`, and the from-scratch reference.
    fn split_and_reference(s: &Scene, filled: &Scene, p: &LightParams) -> (StaticTrace, Vec<Light>, Vec<Light>) {
        let accel_s = Accel::build(s).unwrap();
        let accel_f = Accel::build(filled).unwrap();
        let paths = static_path_count(s, &accel_s, p);
        let st = trace_static(s, &accel_s, p, paths).unwrap();
        let cont = continue_particles(filled, &accel_f, p, &st.saved, st.paths);
        let reference = trace_fixed(filled, &accel_f, p, paths);
        (st, cont, reference)
    }

    #[test]
    fn union_equals_the_from_scratch_trace_for_glossy_and_mirror_content() {
        let (_d, s) = load_scene();
        let p = params();
        for variant in ["glossy", "mirror"] {
            let filled = s.with_variants(&[("s".into(), variant.into())]).unwrap();
            let (st, cont, reference) = split_and_reference(&s, &filled, &p);
            assert!(!st.saved.is_empty() && !cont.is_empty(), "{variant}");
            let mut union = st.vpls.clone();
            union.extend_from_slice(&cont);
            assert_eq!(sorted(&union), sorted(&reference), "{variant}");
        }
    }

    #[test]
    fn union_equals_the_from_scratch_trace_of_the_filled_scene() {
        let (_d, s) = load_scene();
        let filled = s.with_variants(&[("s".into(), "block".into())]).unwrap();
        let p = params();
        let (st, cont, reference) = split_and_reference(&s, &filled, &p);
        eprintln!(
            "paths {}, saved {}, static VPLs {}, continued VPLs {}, reference VPLs {}",
            st.paths,
            st.saved.len(),
            st.vpls.len(),
            cont.len(),
            reference.len()
        );
        assert!(st.paths > 0);
        assert!(!st.saved.is_empty(), "no particle entered the socket");
        assert!(st.saved.len() < st.paths as usize, "every particle entered the socket");
        assert!(!st.vpls.is_empty() && !cont.is_empty());
        // Saved particles are at or inside the (grown) box and in path order.
        let b = socket_boxes(&s)[0];
        for w in st.saved.windows(2) {
            assert!(w[0].path < w[1].path);
        }
        for sp in &st.saved {
            assert!(b.contains_point(sp.origin, 1e-4), "{:?}", sp.origin);
            assert!(sp.depth < p.max_depth && sp.power.is_finite());
        }
        let mut union = st.vpls.clone();
        union.extend_from_slice(&cont);
        assert_eq!(union.len(), reference.len());
        assert_eq!(sorted(&union), sorted(&reference));
        // The block matters: some continued VPLs lie on it (inside the box,
        // off the floor), and the reference differs from the static scene's.
        assert!(cont
            .iter()
            .any(|l| l.position.y > 1e-3 && l.position.y < 0.8 - 1e-3 && b.contains_point(l.position, 0.0)));
        let accel_s = Accel::build(&s).unwrap();
        let empty_ref = trace_fixed(&s, &accel_s, &p, st.paths);
        assert_ne!(sorted(&empty_ref), sorted(&reference));
    }

    #[test]
    fn static_lights_less_the_removed_plus_the_dynamic_are_the_from_scratch_trace() {
        // Empty continuations kept as static lights, those a filling changes
        // taken away again: the filled set is still exactly the filled scene's trace.
        let (_d, s) = load_scene();
        let p = params();
        let accel_s = Accel::build(&s).unwrap();
        let st = super::super::lights::StaticLights::trace(&s, &accel_s, &p).unwrap();
        let kept: u32 = st.continued.iter().sum();
        assert_eq!(st.continued.len(), st.saved.len());
        assert!(kept > 0, "no empty continuation was kept");
        assert!(st.continued.contains(&0), "every empty continuation was kept");
        let vpls = |set: &crate::lights::LightSet| -> Vec<Light> {
            [&set.omni[..], &set.oriented, &set.directional]
                .concat()
                .into_iter()
                .filter(|l| l.is_vpl)
                .collect()
        };
        let (mut removed, mut unchanged) = (0, 0);
        for variant in ["", "block", "glossy", "mirror"] {
            let choice: Vec<(String, String)> = if variant.is_empty() {
                Vec::new()
            } else {
                vec![("s".into(), variant.into())]
            };
            let filled = s.with_variants(&choice).unwrap();
            let accel_f = Accel::build(&filled).unwrap();
            let dl = st.dynamic(&filled, &accel_f, &p);
            let set = dl.filled(&st);
            assert_eq!(set.vpl_count, vpls(&set).len(), "{variant}");
            let reference = trace_fixed(&filled, &accel_f, &p, st.paths);
            assert_eq!(sorted(&vpls(&set)), sorted(&reference), "{variant}");
            assert_eq!(dl.removed.len(), dl.removed_at.len());
            for (l, &i) in dl.removed.oriented.iter().zip(&dl.removed_at) {
                assert_eq!(key(l), key(&st.set.oriented[i]));
            }
            if variant.is_empty() {
                assert!(dl.removed.is_empty(), "the empty filling changes no path");
            }
            removed += dl.removed.len();
            unchanged += dl.unchanged;
        }
        assert!(removed > 0 && unchanged > 0, "removed {removed}, unchanged {unchanged}");
    }

    #[test]
    fn with_the_empty_variant_the_union_is_the_static_scenes_trace() {
        let (_d, s) = load_scene();
        let empty = s.with_variants(&[]).unwrap();
        let p = params();
        let (st, cont, reference) = split_and_reference(&s, &empty, &p);
        assert!(!st.saved.is_empty());
        let mut union = st.vpls.clone();
        union.extend_from_slice(&cont);
        assert_eq!(sorted(&union), sorted(&reference));
        let accel_s = Accel::build(&s).unwrap();
        assert_eq!(sorted(&trace_fixed(&s, &accel_s, &p, st.paths)), sorted(&reference));
        // The split changes the ordinary trace by rounding only.
        let (plain, n) = crate::lights::particle::trace(&s, &accel_s, &p);
        assert_eq!(n, st.paths);
        assert_eq!(plain.len(), reference.len());
        let total = |v: &[Light]| v.iter().map(|l| l.intensity.as_dvec3()).sum::<glam::DVec3>();
        let (a, b) = (total(&plain), total(&reference));
        assert!((a - b).abs().max_element() <= 1e-4 * a.max_element(), "{a} vs {b}");
    }

    #[test]
    fn without_sockets_the_fixed_trace_is_the_ordinary_trace() {
        let (_d, mut s) = load_scene();
        s.sockets.clear();
        let accel = Accel::build(&s).unwrap();
        let p = params();
        let (plain, n) = crate::lights::particle::trace(&s, &accel, &p);
        let fixed = trace_fixed(&s, &accel, &p, n);
        assert_eq!(
            plain.iter().map(key).collect::<Vec<_>>(),
            fixed.iter().map(key).collect::<Vec<_>>()
        );
        let st = trace_static(&s, &accel, &p, n).unwrap();
        assert!(st.saved.is_empty());
        assert_eq!(
            st.vpls.iter().map(key).collect::<Vec<_>>(),
            fixed.iter().map(key).collect::<Vec<_>>()
        );
    }

    #[test]
    fn results_do_not_depend_on_the_thread_count() {
        let (_d, s) = load_scene();
        let filled = s.with_variants(&[("s".into(), "block".into())]).unwrap();
        let p = params();
        let run_in = |threads: usize| {
            thread_pool(threads).unwrap().install(|| {
                let (st, cont, _) = split_and_reference(&s, &filled, &p);
                (
                    st.vpls.iter().map(key).collect::<Vec<_>>(),
                    st.saved,
                    cont.iter().map(key).collect::<Vec<_>>(),
                )
            })
        };
        let one = run_in(1);
        assert!(!one.1.is_empty());
        assert_eq!(one, run_in(2));
    }

    #[test]
    fn saved_particles_round_trip_through_serde() {
        let (_d, s) = load_scene();
        let accel = Accel::build(&s).unwrap();
        let p = LightParams {
            indirect: 300,
            ..LightParams::default()
        };
        let st = trace_static(&s, &accel, &p, static_path_count(&s, &accel, &p)).unwrap();
        let json = serde_json::to_string(&st.saved).unwrap();
        let back: Vec<SavedParticle> = serde_json::from_str(&json).unwrap();
        assert_eq!(back, st.saved);
        let filled = s.with_variants(&[("s".into(), "block".into())]).unwrap();
        let accel_f = Accel::build(&filled).unwrap();
        let a = continue_particles(&filled, &accel_f, &p, &st.saved, st.paths);
        let b = continue_particles(&filled, &accel_f, &p, &back, st.paths);
        assert_eq!(
            a.iter().map(key).collect::<Vec<_>>(),
            b.iter().map(key).collect::<Vec<_>>()
        );
    }

    #[test]
    fn a_filled_scene_is_refused_by_the_static_trace() {
        let (_d, s) = load_scene();
        let filled = s.with_variants(&[("s".into(), "block".into())]).unwrap();
        let accel = Accel::build(&filled).unwrap();
        assert!(matches!(
            trace_static(&filled, &accel, &params(), 10),
            Err(Error::InvalidParam(_))
        ));
    }

    #[test]
    fn box_entry_is_found_before_the_hit_only() {
        let b = [Aabb {
            min: Vec3::ZERO,
            max: Vec3::ONE,
        }];
        let d = Vec3::X;
        let o = Vec3::new(-1.0, 0.5, 0.5);
        assert_eq!(first_entry(&b, o, d, f32::INFINITY), Some(1.0));
        assert_eq!(first_entry(&b, o, d, 0.5), None, "blocked before the box");
        assert_eq!(first_entry(&b, Vec3::splat(0.5), d, 0.1), Some(0.0), "starts inside");
        assert_eq!(
            first_entry(&b, Vec3::new(2.0, 0.5, 0.5), d, f32::INFINITY),
            None,
            "behind"
        );
        assert_eq!(
            first_entry(&b, Vec3::new(-1.0, 2.0, 0.5), d, f32::INFINITY),
            None,
            "parallel, outside"
        );
        // A ray down onto the box's floor enters through its top.
        let te = first_entry(&b, Vec3::new(0.5, 3.0, 0.5), -Vec3::Y, 3.0).unwrap();
        assert_eq!(te, 2.0);
    }
}
