//! Precomputed Multidimensional Lightcuts (Condon, Walter & Bala, §3;
//! algorithms.md §5): a semi-dynamic scene — fixed geometry, materials,
//! lights and camera, plus *sockets* whose content is chosen later — is
//! precomputed once for a view, and each filling of the sockets then renders
//! from the cache.
//!
//! | stage | what | where |
//! |---|---|---|
//! | (a) | particle trace over the static scene; particles entering a socket are saved, and continued through the empty sockets | [`particles::trace_static`], [`lights::StaticLights::trace`] |
//! | (b) | static lights (with the empty continuations most fillings keep) and their tree | [`lights::StaticLights`] |
//! | (c) | per pixel: the cut over the static tree, visibility marked visible / occluded / unknown | [`precompute()`] |
//! | (d) | saved particles continued through the filled scene, socket emitters' lights → dynamic tree; the empty continuations the content changed → a tree of lights subtracted | [`lights::StaticLights::dynamic`] |
//! | (e) | unknown visibilities resolved in the filled scene | [`render()`] |
//! | (f) | cached cuts refined against the dynamic tree, the cached value the base of the threshold | [`render()`] |
//! | (g) | pixels that see socket content cut from scratch over both trees | [`render()`] |
//!
//! **What a cached cut keeps.** Stage (c) refines each pixel's cut exactly as
//! MDLC does over the static lights, but a shadow ray that is not blocked by
//! static geometry and crosses a socket box is *unknown*: the estimate counts
//! it as visible (content can only block light, so the cut's total is an
//! upper estimate). The pairs of known visibility are summed into the record's
//! base colour; only the unknown pairs are stored, 8 bytes each
//! ([`cache::CutNode`]: light kind and node, gather node, gather
//! representative, flag), and a pixel with no unknown pair is stored as its
//! colour alone (the paper's future work). The paper keeps every node; we do
//! not need them, because:
//!
//! * if no unknown ray turns out blocked, every pair's bound is still at most
//!   ε times the (unchanged) static total, so the cut stays valid as it is;
//! * if content blocks some of them and the resolved static value drops by
//!   more than [`PrecomputeParams::recut_drop`] (10%) of the precomputed
//!   total, the bounds of the remaining pairs may exceed ε times the new
//!   total: the pixel is cut again from scratch, like a socket pixel (counted
//!   in `RenderStats`' `recut_pixels`). Below that drop each pair's bound is
//!   within `ε / (1 − recut_drop)` of the new total. A cut that reached the
//!   cut size cap (flagged in its record) is not cut again: its bounds did
//!   not meet the threshold before the shadow either, and a cut from scratch
//!   would reach the cap as well, through much the same pairs.
//!
//! Either way the pixel's cut is then extended with the dynamic lights by
//! refinement from their roots on top of the resolved static value
//! ([`crate::cut::refine::refine_from`]): adding lights or refining only makes a
//! cut more accurate, which is why a cached cut can be extended. The same
//! refinement takes away the static lights the filling removes (the empty
//! continuations of the particle paths its content changed, see
//! [`lights`]): they have a tree of their own whose pairs count negatively,
//! each bounded by the magnitude of its contribution. A pixel any
//! of whose camera paths (through mirrors and glass too) meets a socket box
//! is not cached at all (`Recompute`) and is cut from scratch over the static,
//! dynamic and removed trees side by side ([`crate::light_tree::LightTrees::concat`]).
//!
//! The image matches a from-scratch MDLC render of the filled scene with the
//! same lights ([`lights::DynamicLights::filled`]: the static set less the
//! removed lights, then the dynamic set) to within the error threshold; the tests check it against MDLC and brute
//! force. The same seed gives the same image at any thread count.

pub mod cache;
pub mod lights;
pub mod partial;
pub mod particles;
mod precompute;
mod resolve;

pub use precompute::{precompute, PrecomputeStats};
pub use resolve::{filled_lights, render, OpenCache, PmdlcOutput, PmdlcStats};

use crate::accel::AccelParams;
use crate::error::{Error, Result};
use crate::light_tree::TreeParams;
use crate::lights::{Light, LightParams};
use crate::render::RenderParams;
use crate::scene::Scene;
use cache::{CacheKey, FingerprintBuilder};
use particles::SavedParticle;
use serde::{Deserialize, Serialize};

/// Random-number stream of the gather draws of render-time refinement.
const STREAM_PMDLC: u64 = crate::streams::PMDLC;

/// Settings of a precomputation (all of them are part of the cache's key but
/// `recut_drop` and `threads`-like choices, which only the render uses).
#[derive(Clone, Debug, PartialEq)]
pub struct PrecomputeParams {
    /// Image size, gather points, ε, max cut, seed, specular depth (the
    /// method is ignored). Defaults as [`RenderParams`].
    pub render: RenderParams,
    /// Light generation. Defaults as [`LightParams`].
    pub lights: LightParams,
    /// Light tree. Defaults as [`TreeParams`].
    pub tree: TreeParams,
    /// Ray tracing settings (robust or not). Default robust.
    pub accel: AccelParams,
    /// Tile edge of the cache's records, in pixels. Default 32.
    pub tile_size: u32,
    /// Share of a cached cut's precomputed total that socket content may
    /// block before the pixel is cut again from scratch (see the module doc).
    /// Render-time only. Default 0.1.
    pub recut_drop: f32,
    /// Pixels cut from scratch at render time (socket and recut pixels) start
    /// from the regional cut of a grid of this many regions over the image
    /// (Hybrid MDLC's seeding, over the static and dynamic trees); `None`
    /// cuts them from the trees' roots. Render-time only. Default 16 × 16.
    pub socket_regions: Option<(u32, u32)>,
}

impl Default for PrecomputeParams {
    fn default() -> Self {
        PrecomputeParams {
            render: RenderParams::default(),
            lights: LightParams::default(),
            tree: TreeParams::default(),
            accel: AccelParams::default(),
            tile_size: 32,
            recut_drop: 0.1,
            socket_regions: Some((16, 16)),
        }
    }
}

/// Progress of a long stage: `(stage name, units done since the last call, total units of the stage)`.
pub type Progress<'a> = &'a (dyn Fn(&str, u64, u64) + Sync);

/// Everything a cache depends on: the static part of `scene` (any filling of
/// it: content is excluded) — geometry, materials and textures, lights and
/// environment, socket boxes — the camera, the film size, and every setting
/// of `params` that changes what is cached.
pub fn cache_key(scene: &Scene, params: &PrecomputeParams) -> CacheKey {
    let part = scene.static_part();
    let (n_tri, n_vert, n_mat, n_tex, n_lights) = (
        part.triangles,
        part.vertices,
        part.materials,
        part.textures,
        part.lights,
    );
    let m = &scene.mesh;
    let flat = |v: &[crate::math::Vec3]| v.iter().flat_map(|p| p.to_array()).collect::<Vec<f32>>();
    let mut geometry = FingerprintBuilder::new()
        .f32s("positions", &flat(&m.positions[..n_vert]))
        .f32s("normals", &flat(&m.normals[..n_vert]))
        .f32s(
            "uvs",
            &m.uvs[..n_vert].iter().flat_map(|p| p.to_array()).collect::<Vec<f32>>(),
        )
        .u32s(
            "indices",
            &m.indices[..n_tri].iter().flatten().copied().collect::<Vec<u32>>(),
        )
        .u32s(
            "materials",
            &m.material[..n_tri].iter().map(|x| x.0).collect::<Vec<u32>>(),
        );
    for s in &scene.sockets {
        geometry = geometry
            .str("socket", &s.name)
            .f32s("box", &[s.bounds.min.to_array(), s.bounds.max.to_array()].concat());
    }
    let materials = FingerprintBuilder::new().str("materials", &format!("{:?}", &scene.materials[..n_mat]));
    let mut textures = FingerprintBuilder::new();
    for t in &scene.textures[..n_tex] {
        textures = textures
            .u32s("size", &[t.width, t.height])
            .f32s("texels", &flat(&t.texels));
    }
    let lights = FingerprintBuilder::new()
        .str("lights", &format!("{:?}", &scene.lights[..n_lights]))
        .str("environment", &format!("{:?}", scene.environment))
        .finish();
    let r = &params.render;
    CacheKey::new()
        .hashed("scene", geometry.finish())
        .hashed(MATERIAL_PART, materials.finish())
        .hashed("texture set", textures.finish())
        .hashed("light set", lights)
        .part(
            "camera",
            FingerprintBuilder::new()
                .str("camera", &format!("{:?}", scene.camera))
                .finish(),
            format!("{:?}", scene.camera.position),
        )
        .value("image size", format!("{}x{}", r.width, r.height))
        .value("gather points per pixel", r.spp)
        .f32("epsilon", r.error)
        .value("max cut", r.max_cut)
        .value("seed", r.seed)
        .value("specular depth", r.specular_depth)
        .f32("glossy follow exponent", r.glossy_follow)
        .value("camera path sampling", crate::gather::point::CAMERA_PATHS_VERSION)
        .value("static lights", STATIC_LIGHTS_VERSION)
        .value("light settings", format!("{:?}", params.lights))
        .value("tree settings", format!("{:?}", params.tree))
        .value("ray settings", if params.accel.robust { "robust" } else { "fast" })
}

/// The cache's blob of static VPLs (the saved particles' empty
/// continuations last), saved particles, continuation lengths and path count.
#[derive(Serialize, Deserialize)]
struct StaticBlob {
    vpls: Vec<Light>,
    saved: Vec<SavedParticle>,
    continued: Vec<u32>,
    paths: u64,
}

impl StaticBlob {
    /// The static lights it holds, for `scene`'s static part.
    fn lights(self, scene: &Scene, params: &LightParams) -> std::result::Result<lights::StaticLights, String> {
        lights::StaticLights::from_parts(scene, params, self.vpls, self.saved, self.continued, self.paths)
            .map_err(|e| format!("corrupt static-lights section: {e}"))
    }
}

/// A hash (FNV-1a, 64 bits) of a pixel's gather points, every field but the
/// emission by its bit pattern: a conditional record's cut holds when the
/// filled scene's points hash alike (the camera paths missed the socket
/// content). The emission the points saw is left out: a render takes it
/// from its own points, never from the cache, so content that only hides
/// (or reflects) light the paths saw directly leaves the cut valid.
fn points_hash(points: &[crate::gather::GatherPoint]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: f32| {
        for b in x.to_bits().to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for p in points {
        for v in [p.position, p.ng, p.ns, p.wo, p.bsdf.kd, p.bsdf.ks, p.bsdf.kt] {
            v.to_array().into_iter().for_each(&mut eat);
        }
        eat(p.bsdf.exponent);
        let mf = &p.bsdf.mf;
        eat(mf.alpha_x);
        eat(mf.alpha_y);
        mf.tint.to_array().into_iter().for_each(&mut eat);
        eat(p.strength);
    }
    h
}

const STATIC_BLOB: &str = "static-lights";
/// What the static lights hold, as part of the cache's key: since version 2
/// the saved particles' empty continuations ([`lights::StaticLights::continued`]),
/// which a binary that does not subtract them must not read as plain static lights.
const STATIC_LIGHTS_VERSION: u32 = 2;
const MATERIALS_BLOB: &str = "static-materials";
/// The key part of the static materials: the one part a render may find
/// changed (a material edit, re-shaded; see [`render()`]).
const MATERIAL_PART: &str = "material set";

/// The static part's materials (the first materials, before any socket's).
fn static_materials(scene: &Scene) -> &[crate::scene::Material] {
    &scene.materials[..scene.static_part().materials]
}

fn encode_materials(scene: &Scene) -> Result<Vec<u8>> {
    serde_json::to_vec(static_materials(scene))
        .map_err(|e| Error::InvalidParam(format!("cache: cannot encode the static materials: {e}")))
}

fn decode_materials(bytes: &[u8]) -> std::result::Result<Vec<crate::scene::Material>, String> {
    serde_json::from_slice(bytes).map_err(|e| format!("corrupt static-materials section: {e}"))
}

fn encode_static(st: &lights::StaticLights) -> Result<Vec<u8>> {
    serde_json::to_vec(&StaticBlob {
        vpls: st.vpls().to_vec(),
        saved: st.saved.clone(),
        continued: st.continued.clone(),
        paths: st.paths,
    })
    .map_err(|e| Error::InvalidParam(format!("cache: cannot encode the static lights: {e}")))
}

fn decode_static(bytes: &[u8]) -> std::result::Result<StaticBlob, String> {
    serde_json::from_slice(bytes).map_err(|e| format!("corrupt static-lights section: {e}"))
}
