//! Stages (d)–(g) of Precomputed MDLC (algorithms.md §5): with the sockets
//! filled, the dynamic lights and their tree (and the tree of the static
//! lights the filling takes away, counted negatively), then per pixel of the cache:
//! unknown visibilities resolved, the cached cut refined against the dynamic
//! tree with the resolved static value as the base of the threshold, and
//! pixels that see socket content cut the same way over a static cut of
//! their own (made against the static scene and the content their points
//! lie on, kept between renders: [`SocketCut`]), or, where content shadows
//! a cut by more than `recut_drop`, from scratch over both trees
//! (docs/precomputed.md, stage (g)).

use super::cache::{CacheReader, PixelRecord};
use super::lights::StaticLights;
use super::{
    cache_key, decode_materials, decode_static, points_hash, static_materials, PrecomputeParams, Progress,
    MATERIALS_BLOB, MATERIAL_PART, STATIC_BLOB, STREAM_PMDLC,
};
use crate::accel::Accel;
use crate::cut::refine::{refine_from, CutContext, CutScratch};
use crate::error::{Error, Result};
use crate::gather::point::{
    emitted, material_bit, points_for_pixel_touching, points_for_pixel_watched, replay_holds, RayRecord, Watched,
};
use crate::gather::{GatherPoint, GatherTree};
use crate::light_tree::{LightTrees, NodeId};
use crate::lights::{LightKind, LightSet};
use crate::math::{luminance, Aabb, Rng, Vec3};
use crate::render::{lap, Assembly, PixelResult, RenderOutput};
use crate::scene::Scene;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// What a [`render`] did, stage by stage (the paper's Table 2). Per-pixel
/// stages run interleaved on every thread; their seconds are the render's
/// wall time split in proportion to the thread time each took.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PmdlcStats {
    /// Opening and checking the cache, decoding the static lights, seconds.
    pub load_seconds: f64,
    /// Stage (d): continuing the saved particles and the socket emitters' lights, seconds.
    pub dynamic_lights_seconds: f64,
    /// Stage (d): static and dynamic light trees, seconds.
    pub trees_seconds: f64,
    /// Gather points of every pixel (camera rays, gather trees), seconds.
    pub gather_points: f64,
    /// Reading the cut records and evaluating their unknown pairs, seconds.
    pub cut_reconstruction: f64,
    /// Stage (e): shadow rays of the unknown pairs in the filled scene, seconds.
    pub visibility_resolution: f64,
    /// Stage (f): refining cached cuts against the dynamic tree, seconds.
    pub dynamic_refinement: f64,
    /// Stage (g): socket pixels (their static cut, kept or made, its unknown
    /// pairs resolved and the dynamic trees refined on top) and pixels cut
    /// from scratch over both trees, seconds.
    pub socket_pixels: f64,
    /// The regional cuts that seed them (`PrecomputeParams::socket_regions`), seconds.
    pub socket_regional_seconds: f64,
    /// The per-pixel stages together (wall), seconds.
    pub pixels_seconds: f64,
    /// Pixels that see socket content (cut from scratch).
    pub socket_pixel_count: u64,
    /// Pixels whose camera paths cross a socket box but miss its content: their conditional cut is used.
    pub conditional_kept_count: u64,
    /// Cached pixels that content shadowed past `recut_drop` (cut from scratch).
    pub recut_pixel_count: u64,
    /// Pixels cached as a colour alone.
    pub resolved_pixel_count: u64,
    /// Pixels cached with unknown pairs.
    pub cut_pixel_count: u64,
    /// Unknown pairs resolved (one shadow ray each).
    pub unknown_pairs: u64,
    /// Of those, blocked by socket content.
    pub unknown_blocked: u64,
    /// Static lights.
    pub static_lights: usize,
    /// Dynamic lights (socket emitters' direct lights and dynamic VPLs).
    pub dynamic_lights: usize,
    /// Dynamic VPLs among them.
    pub dynamic_vpls: usize,
    /// Static VPLs taken away: the empty continuations of the saved
    /// particles whose path the content changed.
    pub removed_vpls: usize,
    /// Saved particles whose path the content did not change (their VPLs stay static).
    pub unchanged_particles: usize,
    /// Size of the cache file, bytes.
    pub cache_bytes: u64,
    /// Static materials changed since the precomputation (a material edit).
    pub materials_edited: usize,
    /// Cached pixels re-shaded for a material edit (their value scaled).
    pub reshaded_pixel_count: u64,
    /// Cached pixels a material edit made cut from scratch.
    pub material_recut_pixel_count: u64,
    /// Conditional pixels (camera paths that cross a socket box) whose gather
    /// points were kept from an earlier render: their rays that met a box
    /// found the same again (see `KeptConditional`).
    #[serde(default)]
    pub conditional_points_kept_count: u64,
    /// Pixels of a diffuse edit whose gather points were those from before
    /// the edit (their camera paths meet no edited material), found this render.
    #[serde(default)]
    pub points_before_edit_count: u64,
    /// Pixels taken from the latest strided render of the same request (the
    /// studio's preview) instead of rendered again; they are counted in the
    /// counts above as well.
    #[serde(default)]
    pub strided_pixels_reused: u64,
    /// Socket pixels whose static cut (over the static lights, in the static
    /// scene and the content their points lie on) was kept from an earlier
    /// render: the same points and the same content there (see `SocketCut`).
    #[serde(default)]
    pub socket_static_cuts_kept_count: u64,
    /// Socket pixels whose static cut the other sockets' content shadowed past
    /// `recut_drop`: cut from scratch over every tree instead.
    #[serde(default)]
    pub socket_recut_count: u64,
    /// Socket pixels shadowed past `recut_drop` whose static cut had reached
    /// the cut size cap: resolved and refined on with the dynamic lights, not
    /// cut again (a cut from scratch would reach the cap as well).
    #[serde(default)]
    pub socket_capped_resolved_count: u64,
    /// Cached pixels shadowed past `recut_drop` whose cut had reached the cut
    /// size cap when it was precomputed: resolved, not cut again.
    #[serde(default)]
    pub capped_resolved_pixel_count: u64,
}

/// The per-channel factor by which a material edit scales the reflected light
/// of a pixel whose gather points were `old` before the edit and are `new`
/// after it, if it is one: the same camera paths (positions and normals),
/// every point's BSDF purely diffuse before and after (or unchanged), and
/// one factor `kd_new / kd_old` for all of them. Then every pair's estimate
/// and bound scale by it, so the cached cut and its base colour can be
/// reused. `None`: the pixel must be cut again.
fn reshade_factor(old: &[GatherPoint], new: &[GatherPoint]) -> Option<Vec3> {
    if old.len() != new.len() {
        return None;
    }
    let mut factor: Option<Vec3> = None;
    for (o, n) in old.iter().zip(new) {
        if o.position != n.position || o.ns != n.ns || o.reflects() != n.reflects() {
            return None;
        }
        if !o.reflects() {
            continue;
        }
        let r = if o.bsdf == n.bsdf {
            Vec3::ONE
        } else if o.bsdf.ks == Vec3::ZERO
            && n.bsdf.ks == Vec3::ZERO
            && !o.bsdf.mf.present()
            && !n.bsdf.mf.present()
            && o.bsdf.kt == Vec3::ZERO
            && n.bsdf.kt == Vec3::ZERO
            && o.bsdf.kd.min_element() > 0.0
        {
            n.bsdf.kd / o.bsdf.kd
        } else {
            return None;
        };
        match factor {
            None => factor = Some(r),
            Some(f) if (f - r).abs().max_element() <= 1e-5 * f.max_element().max(1e-20) => {}
            Some(_) => return None,
        }
    }
    Some(factor.unwrap_or(Vec3::ONE))
}

/// The filled scene's lights as Precomputed MDLC shades them — the static
/// lights of the cache, then the dynamic ones — for a from-scratch render to
/// compare with (`accel` over the filled `scene`). Traces the static part
/// itself (no cache needed).
pub fn filled_lights(scene: &Scene, accel: &Accel, params: &PrecomputeParams) -> Result<LightSet> {
    let static_scene = scene.with_variants(&[])?;
    let static_accel = Accel::build_with(&static_scene, &params.accel)?;
    let st = StaticLights::trace(&static_scene, &static_accel, &params.lights)?;
    drop(static_accel);
    Ok(st.dynamic(scene, accel, &params.lights).filled(&st))
}

#[derive(Default)]
struct Scratch {
    points: Vec<GatherPoint>,
    old_points: Vec<GatherPoint>,
    tree: GatherTree,
    cut: CutScratch,
    /// A cut record's unknown pairs: their estimate and shadow segment.
    pairs: Vec<(Vec3, crate::accel::Segment)>,
}

/// Thread-time counters of one tile, nanoseconds and counts.
#[derive(Clone, Copy, Default)]
struct Counters {
    t_gather: u64,
    t_recon: u64,
    t_vis: u64,
    t_dyn: u64,
    t_socket: u64,
    socket: u64,
    recut: u64,
    resolved: u64,
    cut: u64,
    unknown: u64,
    blocked: u64,
    reshaded: u64,
    material_recut: u64,
    kept: u64,
    points_before_edit: u64,
    points_replayed: u64,
    socket_kept: u64,
    socket_recut: u64,
    socket_capped_resolved: u64,
    capped_resolved: u64,
}

impl Counters {
    /// The counts alone, the times zero.
    fn counts(&self) -> Counters {
        Counters {
            t_gather: 0,
            t_recon: 0,
            t_vis: 0,
            t_dyn: 0,
            t_socket: 0,
            ..*self
        }
    }
    fn add(&mut self, o: &Counters) {
        self.t_gather += o.t_gather;
        self.t_recon += o.t_recon;
        self.t_vis += o.t_vis;
        self.t_dyn += o.t_dyn;
        self.t_socket += o.t_socket;
        self.socket += o.socket;
        self.recut += o.recut;
        self.resolved += o.resolved;
        self.cut += o.cut;
        self.unknown += o.unknown;
        self.blocked += o.blocked;
        self.reshaded += o.reshaded;
        self.material_recut += o.material_recut;
        self.kept += o.kept;
        self.points_before_edit += o.points_before_edit;
        self.points_replayed += o.points_replayed;
        self.socket_kept += o.socket_kept;
        self.socket_recut += o.socket_recut;
        self.socket_capped_resolved += o.socket_capped_resolved;
        self.capped_resolved += o.capped_resolved;
    }
}

/// What [`render`] returns.
#[derive(Clone, Debug)]
pub struct PmdlcOutput {
    /// The image, cut sizes (pairs refined at render time) and counters.
    pub output: RenderOutput,
    /// The stages.
    pub stats: PmdlcStats,
    /// The filled scene's lights ([`super::lights::DynamicLights::filled`]).
    pub lights: LightSet,
}

/// Render the filled `scene` (`accel` over it) from the cache at `path`,
/// made by [`super::precompute()`] for the same static scene, camera and
/// `params`; a cache for anything else is refused ([`Error::Cache`] naming
/// what differs), as is a truncated or corrupt one. `progress` gets
/// `(stage, units just done, total)`.
pub fn render(
    scene: &Scene,
    accel: &Accel,
    path: &Path,
    params: &PrecomputeParams,
    progress: Progress,
) -> Result<PmdlcOutput> {
    let cache = OpenCache::open(scene, path, params)?;
    let last = std::sync::Mutex::new(String::new());
    let seen = std::sync::atomic::AtomicU64::new(0);
    // Cumulative counts to increments, stage by stage.
    let incremental = |stage: &str, done: u64, total: u64| {
        if let Ok(mut l) = last.lock() {
            if *l != stage {
                *l = stage.to_string();
                seen.store(0, std::sync::atomic::Ordering::Relaxed);
            }
        }
        let before = seen.fetch_max(done, std::sync::atomic::Ordering::Relaxed);
        if done >= before {
            progress(stage, done - before, total);
        }
    };
    let mut out = cache.render(
        scene,
        accel,
        params,
        &crate::control::Control::progress_only(&incremental),
    )?;
    out.stats.trees_seconds += cache.trees_seconds;
    Ok(out)
}

/// A cache opened and checked once, with its static lights decoded and
/// their trees built: every filling of the sockets (and every edit of the
/// static materials' diffuse colours) renders from it without reading the
/// file's header, key or static lights again.
pub struct OpenCache {
    path: std::path::PathBuf,
    reader: CacheReader,
    /// The static materials the cache was made with (`None`: an older cache without them).
    materials: Option<Vec<crate::scene::Material>>,
    st: StaticLights,
    static_trees: LightTrees,
    /// Opening, checking and decoding, seconds.
    pub load_seconds: f64,
    /// Building the static trees, seconds.
    pub trees_seconds: f64,
    /// Gather points kept between renders (see [`PointStore`]); at most
    /// [`POINT_STORES`], the least recently used dropped first.
    stores: std::sync::Mutex<Vec<std::sync::Arc<PointStore>>>,
    /// Keep gather points between renders.
    keep_points: bool,
    /// The latest strided render's pixels, for a full render of the same request.
    strided: std::sync::Mutex<Option<std::sync::Arc<StridedPixels>>>,
}

/// The pixels a strided render ([`OpenCache::render_strided`], `stride` > 1)
/// rendered, with the regional cuts it seeded its socket pixels from: a
/// full render of the same request takes them instead of rendering them
/// again (each pixel's result depends on that pixel's record, gather points
/// and random stream alone, so it is the same bit for bit). The studio
/// previews every change with a strided render and then renders it in full.
struct StridedPixels {
    request: RequestKey,
    stride: u32,
    /// Row by row, the strided image's pixels.
    pixels: Vec<PixelResult>,
    /// Their counters (the counts, not the times, add to the full render's).
    counters: Counters,
    regional: Option<Vec<crate::regional::RegionalCut>>,
}

/// What a Precomputed MDLC render's pixels depend on besides the cache:
/// the static materials, each socket's content, the emitters, the camera
/// and the parameters.
#[derive(PartialEq)]
struct RequestKey {
    materials: Vec<crate::scene::Material>,
    contents: Vec<u64>,
    emitters: Vec<u32>,
    camera: String,
    params: PrecomputeParams,
}

/// Identity of each socket's content in a filled scene: its variant, its
/// triangles (positions, normals, texture coordinates, materials), its
/// materials and its lights, hashed. Equal keys: the same content.
fn content_keys(scene: &Scene) -> Vec<u64> {
    use std::hash::{Hash, Hasher};
    scene
        .sockets
        .iter()
        .map(|socket| {
            let mut h = std::hash::DefaultHasher::new();
            socket.name.hash(&mut h);
            let Some(fill) = &socket.fill else {
                return h.finish();
            };
            // Nothing of where the content lies in the scene (an earlier
            // socket's content moves it): the variant, and its data.
            fill.variant.hash(&mut h);
            fill.triangles.len().hash(&mut h);
            let variant = &socket.variants[fill.variant];
            let mesh = &scene.mesh;
            for t in fill.triangles.clone() {
                for &v in &mesh.indices[t] {
                    let v = v as usize;
                    let (p, n, uv) = (mesh.positions[v], mesh.normals[v], mesh.uvs[v]);
                    for f in p.to_array().into_iter().chain(n.to_array()).chain(uv.to_array()) {
                        f.to_bits().hash(&mut h);
                    }
                }
                (mesh.material[t].0 as usize)
                    .wrapping_sub(fill.materials_start)
                    .hash(&mut h);
            }
            // The materials, naming the variant's own textures from its first.
            let materials = fill.materials_start..fill.materials_start + variant.materials.len();
            for m in scene.materials.get(materials).unwrap_or_default() {
                let mut m = m.clone();
                for t in m.texture_refs_mut().into_iter().flatten() {
                    t.0 = t.0.wrapping_sub(fill.textures_start as u32);
                }
                format!("{m:?}").hash(&mut h);
            }
            variant.textures.len().hash(&mut h);
            let lights = fill.lights_start..fill.lights_start + variant.lights.len();
            format!("{:?}", scene.lights.get(lights)).hash(&mut h);
            h.finish()
        })
        .collect()
}

/// Sets of static materials (each with one set of emitters) whose gather
/// points an [`OpenCache`] keeps, the least recently used dropped first:
/// the two of the latest render (for an edit, the cache's own materials,
/// the "before" side, and the edit's), or that render's and the one before.
/// At least 2.
pub const POINT_STORES: usize = 2;

/// The gather points of a cache's *unconditional* pixels (records `Resolved`
/// and `Cut`: their camera paths never enter a socket box, so their points
/// depend on the static scene, the camera, the sampling and the static
/// materials, and on the filling only through its emitters, which their
/// next-event estimates draw from), found once for one list of static
/// materials and one set of emitters and reused by every later render: the
/// same function of the same inputs, so a warm render equals a fresh one
/// bit for bit.
struct PointStore {
    materials: Vec<crate::scene::Material>,
    /// The filled scene's emitters ([`crate::lights::direct::EmitterSampler::key`]):
    /// the points' next-event emission draws from them, so content that
    /// emits (a lamp) needs a store of its own.
    emitters: Vec<u32>,
    pixels: Vec<std::sync::OnceLock<KeptPoints>>,
    /// The points of the *conditional* pixels (records `Conditional` and
    /// `Recompute`: their rays may meet socket content), the latest found for
    /// each, with the rays that met a socket box ([`KeptConditional`]).
    conditional: Vec<std::sync::Mutex<Option<Box<KeptConditional>>>>,
    /// The socket pixels' static cuts, the latest made for each ([`SocketCut`]).
    socket_cuts: Vec<std::sync::Mutex<Option<Box<SocketCut>>>>,
}

/// A socket pixel's cut over the static lights, made with shadow rays
/// against the static scene and the content of the sockets its gather points
/// lie in (`sockets`), the rays that cross the other sockets' boxes left
/// unknown: a function of the points, the static lights and that content
/// alone, so a later render whose points and content there are the same
/// (another socket changed) takes it and only resolves its unknown pairs
/// against the content of the moment (and refines the dynamic lights on top).
struct SocketCut {
    /// [`points_hash`] and count of the points it was cut for.
    points: (u64, usize),
    /// The sockets whose content its rays saw, and [`contents_key`] of it.
    sockets: u64,
    content: u64,
    /// The known pairs' sum.
    known: Vec3,
    /// The unknown pairs' estimates and shadow segments.
    unknown: Box<[(Vec3, crate::accel::Segment)]>,
    /// Its size (pairs).
    cut: u32,
}

/// A conditional pixel's gather points with what they depend on beyond a
/// [`PointStore`]'s key: the rays of its paths that met a socket box and
/// what each found ([`RayRecord`]; the others cannot meet content), and,
/// when one of them hit content, the content itself (its materials shade
/// the path). While every recorded ray finds the same again
/// ([`replay_holds`]), the paths are the same and so are the points, bit
/// for bit: a socket change re-traces only those rays instead of the paths.
struct KeptConditional {
    points: Box<[GatherPoint]>,
    touched: u128,
    rays: Box<[RayRecord]>,
    /// The sockets whose content a recorded ray hit (bit `i`: socket `i`,
    /// from the 64th on bit 63), and [`contents_key`] of their content then.
    hit_sockets: u64,
    content: u64,
}

/// Triangle `t` of a filled scene named independently of where the content
/// lies in the scene's mesh: a static triangle by its index, socket `i`'s
/// content's by `(i + 1) << 32` plus its index within the content (`fills`:
/// each filled socket's triangles and index). A socket's content moves in
/// the mesh when an earlier socket's changes size; named so, a ray that hit
/// it hits the same triangle again.
fn content_triangle(fills: &[(std::ops::Range<u32>, usize)], t: u32) -> u64 {
    match fills.iter().find(|(range, _)| range.contains(&t)) {
        Some((range, i)) => ((*i as u64 + 1) << 32) | u64::from(t - range.start),
        None => u64::from(t),
    }
}

/// Hash of the content keys of the sockets of `mask` (bit 63 stands for
/// every socket from the 64th on).
fn contents_key(contents: &[u64], mask: u64) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut h = std::hash::DefaultHasher::new();
    for (i, c) in contents.iter().enumerate() {
        if mask & (1u64 << i.min(63)) != 0 {
            (i, c).hash(&mut h);
        }
    }
    h.finish()
}

/// A pixel's kept gather points and the materials its camera paths met
/// ([`crate::gather::point::points_for_pixel_touching`]).
struct KeptPoints {
    points: Box<[GatherPoint]>,
    touched: u128,
}

impl PointStore {
    /// A conditional pixel's points into `scratch`, and the materials their
    /// paths met: those kept in `store` if their recorded rays find in
    /// `accel` what they found then and the sockets whose content they hit
    /// hold the same content (`fills`: each filled socket's triangles in
    /// the scene; `contents`: [`content_keys`]), else found by `find`, its
    /// rays recorded, and kept. The flag: the kept points were used.
    fn conditional_points_into(
        store: &PointStore,
        pixel: usize,
        accel: &Accel,
        (fills, contents): (&[(std::ops::Range<u32>, usize)], &[u64]),
        scratch: &mut Vec<GatherPoint>,
        find: impl FnOnce(&mut Vec<GatherPoint>, &mut Watched) -> u128,
    ) -> (u128, bool) {
        let mut slot = store.conditional[pixel].lock().unwrap_or_else(|e| e.into_inner());
        if let Some(kept) = slot.as_deref() {
            if contents_key(contents, kept.hit_sockets) == kept.content
                && replay_holds(accel, &kept.rays, |t| content_triangle(fills, t))
            {
                scratch.clear();
                scratch.extend_from_slice(&kept.points);
                return (kept.touched, true);
            }
        }
        let mut watched = Watched::recording();
        let touched = find(scratch, &mut watched);
        let mut rays = watched.log.unwrap_or_default();
        RayRecord::rebase_hits(&mut rays, |t| content_triangle(fills, t));
        // Content triangles are named from `1 << 32` on (socket + 1 above).
        let hit_sockets = (rays.iter().filter_map(|r| r.hit()))
            .filter(|&name| name >> 32 != 0)
            .fold(0u64, |m, name| m | 1u64 << ((name >> 32) - 1).min(63));
        *slot = Some(Box::new(KeptConditional {
            points: scratch.as_slice().into(),
            touched,
            rays: rays.into(),
            hit_sockets,
            content: contents_key(contents, hit_sockets),
        }));
        (touched, false)
    }

    /// Pixel `pixel`'s points and the materials their paths met: kept in
    /// `store` (found by `find` into `scratch` the first time), or without a
    /// store found into `scratch`.
    fn points_of<'a>(
        store: Option<&'a PointStore>,
        pixel: usize,
        scratch: &'a mut Vec<GatherPoint>,
        find: impl FnOnce(&mut Vec<GatherPoint>) -> u128,
    ) -> (&'a [GatherPoint], u128) {
        match store {
            Some(store) => {
                let kept = store.pixels[pixel].get_or_init(|| {
                    let touched = find(scratch);
                    KeptPoints {
                        points: scratch.as_slice().into(),
                        touched,
                    }
                });
                (&kept.points, kept.touched)
            }
            None => {
                let touched = find(scratch);
                (scratch, touched)
            }
        }
    }
}

/// The point stores of one render: for the scene's materials and for the
/// cache's before an edit.
#[derive(Clone, Copy)]
struct Stores<'a> {
    new: Option<&'a PointStore>,
    old: Option<&'a PointStore>,
    /// The socket boxes as the precomputation watched them, each filled
    /// socket's triangles (with its index), and [`content_keys`].
    boxes: &'a [Aabb],
    fills: &'a [(std::ops::Range<u32>, usize)],
    contents: &'a [u64],
    /// A material edit that changed only diffuse reflectances: the
    /// [`material_bit`]s of the edited static materials. A pixel whose
    /// camera paths meet none of them has the points it had before the edit.
    diffuse_edit: Option<u128>,
}

impl OpenCache {
    /// Keep (`true`, the default) or do not keep the gather points of the
    /// unconditional pixels between renders (memory: about 150 bytes per
    /// gather point per kept material set).
    /// The same switch keeps the latest strided render's pixels for a full
    /// render of the same request.
    pub fn keep_points(&mut self, keep: bool) {
        self.keep_points = keep;
        if !keep {
            self.stores.lock().unwrap_or_else(|e| e.into_inner()).clear();
            *self.strided.lock().unwrap_or_else(|e| e.into_inner()) = None;
        }
    }

    /// The stores for static `materials` and, for a material edit, for the
    /// cache's materials `before` it, both with `emitters` (each made empty
    /// if none is kept for them). Past [`POINT_STORES`] the least recently
    /// used others are dropped: a render's two stores are always kept (an
    /// edit after a render of other emitters once dropped the store of the
    /// cache's own materials that it needed next).
    #[allow(clippy::type_complexity)]
    fn stores(
        &self,
        materials: &[crate::scene::Material],
        before: Option<&[crate::scene::Material]>,
        emitters: &[u32],
    ) -> (Option<std::sync::Arc<PointStore>>, Option<std::sync::Arc<PointStore>>) {
        if !self.keep_points {
            return (None, None);
        }
        let pixels = self.reader.grid().width as usize * self.reader.grid().height as usize;
        let mut stores = self.stores.lock().unwrap_or_else(|e| e.into_inner());
        let mut take = |materials: &[crate::scene::Material]| match stores
            .iter()
            .position(|s| s.materials == materials && s.emitters == emitters)
        {
            Some(i) => stores.remove(i),
            None => std::sync::Arc::new(PointStore {
                materials: materials.to_vec(),
                emitters: emitters.to_vec(),
                pixels: (0..pixels).map(|_| std::sync::OnceLock::new()).collect(),
                conditional: (0..pixels).map(|_| std::sync::Mutex::new(None)).collect(),
                socket_cuts: (0..pixels).map(|_| std::sync::Mutex::new(None)).collect(),
            }),
        };
        let new = take(materials);
        let old = before.map(take);
        // Most recently used last.
        stores.extend([Some(new.clone()), old.clone()].into_iter().flatten());
        while stores.len() > POINT_STORES {
            stores.remove(0);
        }
        (Some(new), old)
    }

    /// Open the cache at `path` for `scene` (any filling; its static part,
    /// camera and `params` must be those the cache was made for, but for the
    /// static materials' diffuse colours) and build the static trees.
    pub fn open(scene: &Scene, path: &Path, params: &PrecomputeParams) -> Result<OpenCache> {
        params.render.validate()?;
        let t = Instant::now();
        let key = cache_key(scene, params);
        let (reader, differing) = CacheReader::open_allowing(path, &key, &[MATERIAL_PART])?;
        let corrupt = |msg: String| Error::Cache { path: path.into(), msg };
        let materials = match reader.blob(MATERIALS_BLOB)? {
            Some(old) => Some(decode_materials(&old).map_err(corrupt)?),
            None if differing.is_empty() => None,
            None => {
                return Err(corrupt(
                    "the cache has no static-materials section; re-run precompute".into(),
                ))
            }
        };
        let blob = reader
            .blob(STATIC_BLOB)?
            .ok_or_else(|| corrupt("the cache has no static-lights section; re-run precompute".into()))?;
        let st = decode_static(&blob)
            .and_then(|b| b.lights(scene, &params.lights))
            .map_err(corrupt)?;
        let load_seconds = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let static_trees = LightTrees::build(&st.set, &params.tree);
        Ok(OpenCache {
            path: path.into(),
            reader,
            materials,
            st,
            static_trees,
            load_seconds,
            trees_seconds: t.elapsed().as_secs_f64(),
            stores: Default::default(),
            keep_points: true,
            strided: Default::default(),
        })
    }

    /// The cache file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Stages (d)–(g): render the filled `scene` (`accel` over it; the same
    /// static part, camera and `params` as [`OpenCache::open`] was given)
    /// with progress (`"dynamic lights"`, `"regional"`, `"pixels"`) and
    /// cancellation. The stats' `load_seconds` are the opening's; its
    /// `trees_seconds` only the dynamic trees' (the static trees were built
    /// by `open`, [`OpenCache::trees_seconds`]).
    pub fn render(
        &self,
        scene: &Scene,
        accel: &Accel,
        params: &PrecomputeParams,
        ctl: &crate::control::Control,
    ) -> Result<PmdlcOutput> {
        self.render_strided(scene, accel, params, ctl, 1)
    }

    /// [`OpenCache::render`] of every `stride`-th pixel of every
    /// `stride`-th row only (`stride` ≥ 1): an image of
    /// `⌈width / stride⌉ × ⌈height / stride⌉` pixels whose pixel `(i, j)` is,
    /// bit for bit, pixel `(i·stride, j·stride)` of the full render (the same
    /// records, gather points and random streams). The studio's preview when
    /// the cache fits: a sample of the final image at a fraction of its cost.
    pub fn render_strided(
        &self,
        scene: &Scene,
        accel: &Accel,
        params: &PrecomputeParams,
        ctl: &crate::control::Control,
        stride: u32,
    ) -> Result<PmdlcOutput> {
        if stride == 0 {
            return Err(Error::InvalidParam("a pmdlc pixel stride must be at least 1".into()));
        }
        let r = &params.render;
        r.validate()?;
        let path = self.path.as_path();
        let reader = &self.reader;
        let st = &self.st;
        let static_trees = &self.static_trees;
        let corrupt = |msg: String| Error::Cache { path: path.into(), msg };
        let mut stats = PmdlcStats {
            load_seconds: self.load_seconds,
            cache_bytes: reader.file_len(),
            ..PmdlcStats::default()
        };
        // A material edit: the scene as it was precomputed, to compare gather points with.
        let new = static_materials(scene);
        let before_edit: Option<Scene> = match &self.materials {
            Some(old) if old.as_slice() != new => {
                if old.len() != new.len() {
                    return Err(corrupt(format!(
                        "the cache was made for another material set ({} static materials vs {} now); re-run precompute",
                        old.len(),
                        new.len()
                    )));
                }
                if let Some((o, _)) = old
                    .iter()
                    .zip(new)
                    .find(|(o, n)| o.emission != n.emission || o.two_sided != n.two_sided)
                {
                    return Err(corrupt(format!(
                        "the cache was made for another material set (the emission of static material `{}` changed, \
                         which changes the lights); re-run precompute",
                        o.name
                    )));
                }
                stats.materials_edited = old.iter().zip(new).filter(|(o, n)| o != n).count();
                let mut s = scene.clone();
                s.materials[..old.len()].clone_from_slice(old);
                Some(s)
            }
            _ => None,
        };
        ctl.check()?;

        // (d) dynamic lights and the trees.
        ctl.report("dynamic lights", 0, 1);
        let t = Instant::now();
        let dynamic = st.dynamic(scene, accel, &params.lights);
        stats.dynamic_lights_seconds = t.elapsed().as_secs_f64();
        ctl.report("dynamic lights", 1, 1);
        ctl.check()?;
        let t = Instant::now();
        let dynamic_trees = LightTrees::build(&dynamic.set, &params.tree);
        let removed_trees = LightTrees::build(&dynamic.removed, &params.tree);
        let (trees, roots) = LightTrees::concat(&[static_trees, &dynamic_trees, &removed_trees]);
        // The removed lights' nodes follow the static and dynamic ones.
        let removed_from = LightKind::ALL.map(|k| static_trees.get(k).nodes.len() + dynamic_trees.get(k).nodes.len());
        let lights = LightSet::concat(&LightSet::concat(&st.set, &dynamic.set), &dynamic.removed);
        stats.trees_seconds = t.elapsed().as_secs_f64();
        stats.static_lights = st.set.len();
        stats.dynamic_lights = dynamic.set.len();
        stats.dynamic_vpls = dynamic.set.vpl_count;
        stats.removed_vpls = dynamic.removed.len();
        stats.unchanged_particles = dynamic.unchanged;
        let static_len = LightKind::ALL.map(|k| static_trees.get(k).nodes.len());
        let dyn_roots: [Vec<NodeId>; 3] = std::array::from_fn(|k| {
            roots[k]
                .iter()
                .copied()
                .filter(|n| n.0 as usize >= static_len[k])
                .collect()
        });
        let mut ctx = CutContext::new(accel, &lights, &trees);
        ctx.roots = std::borrow::Cow::Owned(roots);
        // The removed lights count negatively: their contribution is taken
        // off what the cached cuts, which include them, estimate.
        ctx.subtract_from(removed_from);
        // They are also few and spread over the scene: the dynamic
        // refinement bounds their small clusters member by member.
        ctx.bound_members_from(static_len);
        let ctx = ctx;
        // The gather points of the unconditional pixels kept from earlier
        // renders: for the scene's static materials, and for the cache's
        // (a material edit compares with those).
        let emitters = accel.emitters().key(scene);
        let (new_store, old_store) = self.stores(new, before_edit.as_ref().map(static_materials), &emitters);
        // A full render of the request the latest strided render was of
        // takes that render's pixels.
        let contents = content_keys(scene);
        let boxes = super::particles::socket_boxes(scene);
        let fills: Vec<(std::ops::Range<u32>, usize)> = (scene.sockets.iter().enumerate())
            .filter_map(|(i, s)| {
                let f = s.fill.as_ref()?;
                Some((f.triangles.start as u32..f.triangles.end as u32, i))
            })
            .collect();
        let request = self.keep_points.then(|| RequestKey {
            materials: new.to_vec(),
            contents: contents.clone(),
            emitters,
            camera: format!("{:?}", scene.camera),
            params: params.clone(),
        });
        let reuse = match (&request, stride) {
            (Some(request), 1) => self
                .strided
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .clone()
                .filter(|p| p.request == *request),
            _ => None,
        };
        let (output, stats, sampled) = render_pixels(
            scene,
            accel,
            params,
            ctl,
            reader,
            before_edit.as_ref(),
            &ctx,
            &static_len,
            &dyn_roots,
            corrupt,
            stats,
            stride,
            Stores {
                new: new_store.as_deref(),
                old: old_store.as_deref(),
                diffuse_edit: self.materials.as_deref().and_then(|old| diffuse_edit(old, new)),
                boxes: &boxes,
                fills: &fills,
                contents: &contents,
            },
            reuse.as_deref(),
        )?;
        drop(ctx);
        if let (Some(request), Some((pixels, counters, regional))) = (request, sampled) {
            *self.strided.lock().unwrap_or_else(|e| e.into_inner()) = Some(std::sync::Arc::new(StridedPixels {
                request,
                stride,
                pixels,
                counters,
                regional,
            }));
        }
        Ok(PmdlcOutput {
            output,
            stats,
            lights: dynamic.filled(st),
        })
    }
}

/// The partial shadow scenes of one render ([`Accel::partial_shadow`]),
/// each built when a socket pixel first needs it: index 0 the static part
/// alone, `1 + i` with socket `i`'s content.
struct Partials<'a> {
    scene: &'a Scene,
    accel: &'a Accel,
    scenes: Vec<std::sync::OnceLock<std::result::Result<crate::accel::PartialShadow, String>>>,
}

impl<'a> Partials<'a> {
    fn new(scene: &'a Scene, accel: &'a Accel) -> Self {
        Partials {
            scene,
            accel,
            scenes: (0..=scene.sockets.len()).map(|_| std::sync::OnceLock::new()).collect(),
        }
    }

    fn get(&self, socket: Option<usize>) -> Result<&crate::accel::PartialShadow> {
        let i = socket.map_or(0, |i| i + 1);
        self.scenes[i]
            .get_or_init(|| self.accel.partial_shadow(self.scene, socket).map_err(|e| e.to_string()))
            .as_ref()
            .map_err(|e| Error::Accel(e.clone()))
    }
}

/// What a socket pixel's static cut gives this render: the estimate with
/// its unknown pairs counted visible (`pre`) and resolved against the
/// content of the moment, its size, and the shadow rays traced for it now
/// (none when kept).
#[derive(Clone, Copy)]
struct SocketStatic {
    pre: Vec3,
    resolved: Vec3,
    cut: u32,
    rays: u32,
}

/// A socket pixel's static cut ([`SocketCut`]): kept in `store` from an
/// earlier render when it holds for these points and content, else cut over
/// the static lights (`static_roots`) with shadow rays against the static
/// scene and the content of the sockets whose boxes hold a gather point
/// (every socket when two or more do), the rays crossing the other sockets'
/// boxes unknown; then its unknown pairs resolved against the content.
#[allow(clippy::too_many_arguments)]
fn socket_static_cut(
    ctx: &CutContext,
    partials: &Partials,
    static_roots: &[Vec<NodeId>; 3],
    (boxes, contents): (&[Aabb], &[u64]),
    gt: &GatherTree,
    points: &[GatherPoint],
    cut_params: &crate::cut::CutParams,
    scratch: &mut CutScratch,
    (seed, pixel): (u64, u64),
    store: Option<&PointStore>,
    c: &mut Counters,
) -> Result<SocketStatic> {
    let n = boxes.len();
    let inside = (boxes.iter().enumerate())
        .filter(|(_, b)| points.iter().any(|p| b.contains_point(p.position, 0.0)))
        .fold(0u64, |m, (i, _)| m | 1u64 << i.min(63));
    // One socket's content (or none: points in no box, of paths that met
    // content and went on, e.g. reflections in the microwave's door) with
    // the others unknown, or every socket's. (Points in no box taking every
    // socket's content instead, to spare the 2,232 kitchen pixels whose
    // static cut content then shadows by more than `recut_drop`, measured:
    // the 5,146 kept static cuts of a table change were lost.)
    // The socket whose content the rays see (`Some(None)`: none), or every
    // socket's (`None`: the full accelerator, no box unknown).
    let one =
        (inside.count_ones() <= 1 && n > 1 && n < 64).then(|| (inside != 0).then(|| inside.trailing_zeros() as usize));
    let sockets = match one {
        Some(_) => inside,
        None => u64::MAX,
    };
    let key = (points_hash(points), points.len());
    let content = contents_key(contents, sockets);
    let mut slot = store.map(|s| s.socket_cuts[pixel as usize].lock().unwrap_or_else(|e| e.into_inner()));
    if let Some(kept) = (slot.as_deref().and_then(|s| s.as_deref()))
        .filter(|k| k.points == key && k.sockets == sockets && k.content == content)
    {
        c.socket_kept += 1;
        let (pre, resolved) = resolve_against_content(ctx, kept.known, kept.unknown.iter().copied(), c);
        return Ok(SocketStatic {
            pre,
            resolved,
            cut: kept.cut,
            rays: 0,
        });
    }
    let (partial, unknown) = match one {
        Some(socket) => {
            let others = (boxes.iter().enumerate()).filter(|&(i, _)| Some(i) != socket);
            (Some(partials.get(socket)?), others.map(|(_, b)| *b).collect())
        }
        None => (None, Vec::new()),
    };
    let sctx = ctx.with_partial_shadow(partial, unknown, static_roots);
    let mut rng = Rng::new(seed, crate::render::STREAM_GATHER_TREE, pixel);
    let res = crate::cut::refine::refine(&sctx, gt, cut_params, scratch, &mut rng);
    let mut known = Vec3::ZERO;
    let mut unknown = Vec::new();
    for p in scratch.live_pairs(&sctx, gt) {
        if p.visibility == crate::cut::refine::PairVisibility::Unknown {
            let ln = ctx.light_tree(p.kind).node(NodeId(p.light));
            let seg = ctx.pair_segment(p.kind, &gt.points[p.grep as usize], ln.representative.0);
            unknown.push((p.estimate, seg));
        } else {
            known += p.estimate;
        }
    }
    let known = known.max(Vec3::ZERO);
    let (pre, resolved) = resolve_against_content(ctx, known, unknown.iter().copied(), c);
    if let Some(guard) = slot.as_mut() {
        **guard = Some(Box::new(SocketCut {
            points: key,
            sockets,
            content,
            known,
            unknown: unknown.into(),
            cut: res.cut_size,
        }));
    }
    Ok(SocketStatic {
        pre,
        resolved,
        cut: res.cut_size,
        rays: res.shadow_rays,
    })
}

/// A cut's value before and after its unknown pairs (estimate and shadow
/// segment) are traced against the content (`known`: the other pairs' sum).
/// An unknown pair's segment meets a socket box and nothing of the static
/// scene, so only the content can block it.
fn resolve_against_content(
    ctx: &CutContext,
    known: Vec3,
    unknown: impl Iterator<Item = (Vec3, crate::accel::Segment)>,
    c: &mut Counters,
) -> (Vec3, Vec3) {
    let (mut pre, mut resolved) = (known, known);
    for (value, seg) in unknown {
        pre += value;
        c.unknown += 1;
        if ctx.occluded_by_content(&seg) {
            c.blocked += 1;
        } else {
            resolved += value;
        }
    }
    (pre, resolved)
}

/// True when a static cut whose value the content takes from `pre` to
/// `resolved` must be cut again from scratch: shadowed past the drop
/// (`keep` = 1 − `recut_drop`), unless it reached the cut size cap (`capped`).
/// A capped cut's bounds did not meet the threshold anyway, and a cut from
/// scratch would reach the cap too, through much the same pairs (refinement
/// takes them in the order of their bounds, which no shadow changes), at the
/// cost of ~1,000 more pairs; such a cut is counted in `capped_resolved`.
fn cut_again(pre: Vec3, resolved: Vec3, keep: f32, capped: bool, capped_resolved: &mut u64) -> bool {
    let dropped = luminance(resolved) < keep * luminance(pre);
    *capped_resolved += (dropped && capped) as u64;
    dropped && !capped
}

/// Stages (e)–(g) over every tile of the cache.
#[allow(clippy::too_many_arguments)]
fn render_pixels(
    scene: &Scene,
    accel: &Accel,
    params: &PrecomputeParams,
    ctl: &crate::control::Control,
    reader: &CacheReader,
    before_edit: Option<&Scene>,
    ctx: &CutContext,
    static_len: &[usize; 3],
    dyn_roots: &[Vec<NodeId>; 3],
    corrupt: impl Fn(String) -> Error + Sync,
    mut stats: PmdlcStats,
    stride: u32,
    stores: Stores,
    reuse: Option<&StridedPixels>,
) -> Result<(RenderOutput, PmdlcStats, Option<SampledPixels>)> {
    let r = &params.render;
    let cut_params = r.cut_params();
    // The dynamic refinement bounds the sparse trees' clusters member by
    // member (the socket pixels' cuts, over the static tree too, were
    // measured slower with it: 2.02 → 2.31 s on the kitchen, shadow rays
    // the same within 0.2%).
    let dyn_params = crate::cut::CutParams {
        members: true,
        ..cut_params
    };
    let sampling = r.sampling();
    // Hybrid seeding of the pixels cut from scratch: regional cuts over both trees.
    let t_regional = Instant::now();
    let regional = match reuse {
        Some(p) => p.regional.clone(),
        None => params.socket_regions.map(|(rx, ry)| {
            let (rx, ry) = (rx.min(r.width), ry.min(r.height));
            crate::regional::grid_cuts(scene, accel, ctx, r, (rx, ry), crate::method::Footprint::Region, ctl)
        }),
    };
    ctl.check()?;
    stats.socket_regional_seconds = t_regional.elapsed().as_secs_f64();
    let grid = reader.grid();
    let tiles = grid.count();
    let keep = 1.0 - params.recut_drop.clamp(0.0, 1.0);
    let (w, h) = (r.width.div_ceil(stride), r.height.div_ceil(stride));
    // The pixels rendered: every `stride`-th of every `stride`-th row.
    let sampled = |x: u32, y: u32| x.is_multiple_of(stride) && y.is_multiple_of(stride);
    let sampled_in = |x0: u32, y0: u32, x1: u32, y1: u32| {
        let n = |a: u32, b: u32| (b.div_ceil(stride) - a.div_ceil(stride)) as u64;
        n(x0, x1) * n(y0, y1)
    };
    // The socket pixels' static cuts: over the static trees' roots, with
    // shadow rays against partial scenes.
    let static_roots: [Vec<NodeId>; 3] = std::array::from_fn(|k| {
        ctx.roots[k]
            .iter()
            .copied()
            .filter(|n| (n.0 as usize) < static_len[k])
            .collect()
    });
    let partials = Partials::new(scene, accel);
    let pixel_count = ctl.stage("pixels", w as u64 * h as u64);
    let t_pixels = Instant::now();
    type TileOut = (Vec<(u32, u32, PixelResult)>, Counters);
    let out: Vec<Result<TileOut>> = (0..tiles as usize)
        .into_par_iter()
        .map_init(Scratch::default, |s, i| {
            if ctl.cancelled() {
                return Err(Error::Cancelled);
            }
            let (x0, y0, x1, y1) = grid.rect(i);
            let todo = sampled_in(x0, y0, x1, y1);
            if todo == 0 {
                return Ok((Vec::new(), Counters::default()));
            }
            let records = reader.read_tile(i)?;
            let mut px = Vec::with_capacity(todo as usize);
            let mut c = Counters::default();
            let mut recs = records.into_iter();
            for y in y0..y1 {
                for x in x0..x1 {
                    let Some(rec) = recs.next() else {
                        return Err(corrupt(format!("tile {i} has too few records")));
                    };
                    if !sampled(x, y) {
                        continue;
                    }
                    if let Some(p) = reuse.filter(|p| x % p.stride == 0 && y % p.stride == 0) {
                        let row = r.width.div_ceil(p.stride) as usize;
                        px.push((x, y, p.pixels[(y / p.stride) as usize * row + (x / p.stride) as usize]));
                        continue;
                    }
                    let mut clock = Instant::now();
                    let pixel = y as u64 * r.width as u64 + x as u64;
                    // A pixel cached without condition: its camera paths never
                    // enter a socket box, so its gather points are the same for
                    // every filling (and kept for the next render).
                    let unconditional = matches!(rec, PixelRecord::Resolved(_) | PixelRecord::Cut { .. });
                    let find = |scene: &Scene, out: &mut Vec<GatherPoint>| {
                        points_for_pixel_touching(scene, accel, (x, y), &sampling, out)
                    };
                    let kept = stores.new.filter(|_| unconditional);
                    // A diffuse edit (with points kept): the points from before
                    // the edit where the pixel's paths meet no edited material.
                    let mut old_points_found = None;
                    let mut touched_now = u128::MAX;
                    let conditional_store = stores.new.filter(|_| !unconditional);
                    let points = match (before_edit, stores.diffuse_edit, kept, conditional_store) {
                        (Some(old), Some(edited), Some(_), _) => {
                            let (before, touched) =
                                PointStore::points_of(stores.old, pixel as usize, &mut s.old_points, |o| find(old, o));
                            old_points_found = Some(before);
                            let copied = &mut c.points_before_edit;
                            PointStore::points_of(kept, pixel as usize, &mut s.points, |o| {
                                if touched & edited != 0 {
                                    return find(scene, o);
                                }
                                *copied += 1;
                                o.clear();
                                o.extend_from_slice(before);
                                touched
                            })
                            .0
                        }
                        // A conditional pixel's points are kept too (with a
                        // store), with the rays that met a socket box (see
                        // `KeptConditional`).
                        (_, _, _, Some(store)) => {
                            let (touched, replayed) = PointStore::conditional_points_into(
                                store,
                                pixel as usize,
                                accel,
                                (stores.fills, stores.contents),
                                &mut s.points,
                                |o, w| points_for_pixel_watched(scene, accel, (x, y), &sampling, o, stores.boxes, w),
                            );
                            c.points_replayed += replayed as u64;
                            touched_now = touched;
                            &s.points
                        }
                        // Without a store, a conditional pixel's rays are not watched.
                        _ => {
                            let (points, touched) =
                                PointStore::points_of(kept, pixel as usize, &mut s.points, |o| find(scene, o));
                            touched_now = touched;
                            points
                        }
                    };
                    s.tree.build(points);
                    let emitted = emitted(points);
                    let gather = s.tree.points.len() as u32;
                    c.t_gather += lap(&mut clock);
                    let mut rng = Rng::new(r.seed, STREAM_PMDLC, pixel);
                    // A conditional record holds if the camera paths missed the content.
                    let rec = match rec {
                        PixelRecord::Conditional { points: hash, record } => {
                            if points_hash(points) == hash {
                                c.kept += 1;
                                *record
                            } else {
                                PixelRecord::Recompute
                            }
                        }
                        r => r,
                    };
                    // A material edit: the factor the cached value scales by, or None to cut again.
                    let mut factor = Some(Vec3::ONE);
                    let mut socket_static: Option<SocketStatic> = None;
                    if let (Some(old), false) = (&before_edit, matches!(rec, PixelRecord::Recompute)) {
                        let kept = stores.old.filter(|_| unconditional);
                        // Paths that meet no edited material (points kept, so a
                        // cold render checks this): the same points before the edit.
                        let same = stores.new.is_some() && stores.diffuse_edit.is_some_and(|e| touched_now & e == 0);
                        let old_points = match old_points_found {
                            Some(p) => p,
                            None if same => {
                                c.points_before_edit += 1;
                                points
                            }
                            None => PointStore::points_of(kept, pixel as usize, &mut s.old_points, |o| find(old, o)).0,
                        };
                        factor = reshade_factor(old_points, points)
                            .filter(|f| f.max_element() == 0.0 || f.max_element() <= f.min_element() / keep);
                        match factor {
                            None => c.material_recut += 1,
                            Some(f) if f != Vec3::ONE => c.reshaded += 1,
                            Some(_) => {}
                        }
                        c.t_gather += lap(&mut clock);
                    }
                    // The resolved static value, or None to cut from scratch.
                    let base = match (factor, rec) {
                        (None, _) => None,
                        // A socket pixel: its static cut (kept or made now,
                        // see `SocketCut`), resolved against the content.
                        (Some(_), PixelRecord::Recompute | PixelRecord::Conditional { .. }) => {
                            c.socket += 1;
                            c.t_gather += lap(&mut clock);
                            let st = socket_static_cut(
                                ctx,
                                &partials,
                                &static_roots,
                                (stores.boxes, stores.contents),
                                &s.tree,
                                points,
                                &cut_params,
                                &mut s.cut,
                                (r.seed, pixel),
                                conditional_store,
                                &mut c,
                            )?;
                            c.t_socket += lap(&mut clock);
                            let capped = st.cut >= cut_params.max_cut;
                            if cut_again(st.pre, st.resolved, keep, capped, &mut c.socket_capped_resolved) {
                                c.socket_recut += 1;
                                None
                            } else {
                                socket_static = Some(st);
                                Some(st.resolved)
                            }
                        }
                        (Some(f), PixelRecord::Resolved(b)) => {
                            c.resolved += 1;
                            Some(Vec3::from_array(b) * f)
                        }
                        (Some(f), PixelRecord::Cut { base, nodes, capped }) => {
                            c.cut += 1;
                            let gt = &s.tree;
                            let known = Vec3::from_array(base) * f;
                            let pairs = &mut s.pairs;
                            pairs.clear();
                            for n in &nodes {
                                let kind = LightKind::from_index((n.light >> 30) as usize);
                                let node = n.light & ((1 << 30) - 1);
                                let (g, rep) = (n.gather() as usize, n.representative() as usize);
                                if node as usize >= static_len[kind.index()]
                                    || g >= gt.nodes.len()
                                    || rep >= gt.points.len()
                                {
                                    return Err(corrupt(format!(
                                        "pixel ({x}, {y}): a cached node names a light or gather node that does not exist; re-run precompute"
                                    )));
                                }
                                let ln = ctx.light_tree(kind).node(NodeId(node));
                                let (mg, seg) = ctx.eval_pair(kind, &gt.points[rep], ln.representative.0);
                                pairs.push((mg * ln.intensity * gt.nodes[g].strength, seg));
                            }
                            c.t_recon += lap(&mut clock);
                            // Precompute traced the unknown pairs' segments
                            // against the static scene.
                            let (pre, resolved) = resolve_against_content(ctx, known, pairs.iter().copied(), &mut c);
                            c.t_vis += lap(&mut clock);
                            if cut_again(pre, resolved, keep, capped, &mut c.capped_resolved) {
                                c.recut += 1;
                                None
                            } else {
                                Some(resolved)
                            }
                        }
                    };
                    let mut clock = Instant::now();
                    let res = match base {
                        Some(b) => {
                            // A socket pixel's dynamic lights lie on the content its
                            // points lie on, mostly hidden from them: member bounds
                            // (tighter, so fewer pairs and so fewer shadow rays)
                            // left 15% of a block face's light out on the Cornell
                            // box (`a_static_material_edit_is_reshaded_from_the_old_cache`).
                            let params = if socket_static.is_some() { &cut_params } else { &dyn_params };
                            let res = refine_from(ctx, &s.tree, params, &mut s.cut, &mut rng, b, dyn_roots);
                            match socket_static {
                                Some(_) => c.t_socket += lap(&mut clock),
                                None => c.t_dyn += lap(&mut clock),
                            }
                            res
                        }
                        None => {
                            let res = match &regional {
                                Some(cuts) => crate::regional::refine_from_regional(
                                    ctx,
                                    &s.tree,
                                    &cut_params,
                                    &mut s.cut,
                                    &mut rng,
                                    &cuts[crate::regional::region_of(r.width, r.height, params.socket_regions.unwrap_or((1, 1)), x, y)],
                                ),
                                None => {
                                    refine_from(ctx, &s.tree, &cut_params, &mut s.cut, &mut rng, Vec3::ZERO, &ctx.roots)
                                }
                            };
                            c.t_socket += lap(&mut clock);
                            res
                        }
                    };
                    // The clamp's share is not tracked here: unclamped = clamped.
                    let radiance = res.radiance.max(Vec3::ZERO) + emitted;
                    px.push((x, y, PixelResult {
                        radiance,
                        unclamped: radiance,
                        compensated: Vec3::ZERO,
                        // A socket pixel's cut: the static and the dynamic
                        // pairs, each part capped on its own (their sum may
                        // pass the cap while neither part reaches it).
                        cut: res.cut_size + socket_static.map_or(0, |st| st.cut),
                        rays: res.shadow_rays + socket_static.map_or(0, |st| st.rays),
                        gather,
                        capped: (res.cut_size >= cut_params.max_cut
                            || socket_static.is_some_and(|st| st.cut >= cut_params.max_cut))
                            as u32,
                    }));
                }
            }
            pixel_count.add(todo);
            Ok((px, c))
        })
        .collect();
    let pixels_wall = t_pixels.elapsed().as_secs_f64();

    let mut assembly = Assembly::new(w, h, r.spp);
    let mut c = Counters::default();
    ctl.check()?;
    // A strided render's pixels, row by row, to keep for a full render.
    let mut sampled_pixels = (stride > 1).then(|| vec![PixelResult::default(); w as usize * h as usize]);
    for o in out {
        let (px, tc) = o?;
        c.add(&tc);
        for (x, y, p) in &px {
            assembly.set(x / stride, y / stride, p);
            if let Some(all) = &mut sampled_pixels {
                all[(y / stride) as usize * w as usize + (x / stride) as usize] = *p;
            }
        }
    }
    let sampled = sampled_pixels.map(|p| (p, c.counts(), regional));
    if let Some(p) = reuse {
        c.add(&p.counters);
        stats.strided_pixels_reused = p.pixels.len() as u64;
    }
    let mut output = assembly.finish();
    output.stats.shadow_rays += c.unknown;
    let thread_ns = (c.t_gather + c.t_recon + c.t_vis + c.t_dyn + c.t_socket).max(1) as f64;
    let share = |ns: u64| pixels_wall * ns as f64 / thread_ns;
    stats.gather_points = share(c.t_gather);
    stats.cut_reconstruction = share(c.t_recon);
    stats.visibility_resolution = share(c.t_vis);
    stats.dynamic_refinement = share(c.t_dyn);
    stats.socket_pixels = share(c.t_socket);
    stats.pixels_seconds = pixels_wall;
    stats.socket_pixel_count = c.socket;
    stats.recut_pixel_count = c.recut;
    stats.resolved_pixel_count = c.resolved;
    stats.cut_pixel_count = c.cut;
    stats.unknown_pairs = c.unknown;
    stats.unknown_blocked = c.blocked;
    stats.reshaded_pixel_count = c.reshaded;
    stats.conditional_kept_count = c.kept;
    stats.material_recut_pixel_count = c.material_recut;
    stats.points_before_edit_count = c.points_before_edit;
    stats.conditional_points_kept_count = c.points_replayed;
    stats.socket_static_cuts_kept_count = c.socket_kept;
    stats.socket_recut_count = c.socket_recut;
    stats.socket_capped_resolved_count = c.socket_capped_resolved;
    stats.capped_resolved_pixel_count = c.capped_resolved;
    Ok((output, stats, sampled))
}

/// The [`material_bit`]s of the static materials that differ between `old`
/// and `new` when they differ in their diffuse reflectance alone (else `None`).
fn diffuse_edit(old: &[crate::scene::Material], new: &[crate::scene::Material]) -> Option<u128> {
    if old.len() != new.len() {
        return None;
    }
    let mut bits = 0;
    for (i, (o, n)) in old.iter().zip(new).enumerate() {
        if o != n {
            let only_kd = crate::scene::Material {
                diffuse: n.diffuse,
                ..o.clone()
            };
            if only_kd != *n {
                return None;
            }
            bits |= material_bit(i as u32);
        }
    }
    Some(bits)
}

/// A strided render's pixels (row by row), counters and regional cuts (see [`StridedPixels`]).
type SampledPixels = (Vec<PixelResult>, Counters, Option<Vec<crate::regional::RegionalCut>>);
