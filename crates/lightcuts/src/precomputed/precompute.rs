//! Stages (a)–(c) of Precomputed MDLC (algorithms.md §5): the static particle
//! trace, the static light tree, and every pixel's cut over it with its
//! unknown visibilities, written to the cache (see the parent module's doc for
//! what a record keeps and why).

use super::cache::{CacheWriter, CutNode, PixelRecord, Visibility};
use super::lights::StaticLights;
use super::particles::socket_boxes;
use super::{
    cache_key, encode_materials, encode_static, points_hash, PrecomputeParams, Progress, MATERIALS_BLOB, STATIC_BLOB,
};
use crate::accel::Accel;
use crate::cut::refine::{refine, CutContext, CutScratch, PairVisibility};
use crate::error::{Error, Result};
use crate::gather::point::points_for_pixel_watching;
use crate::gather::{GatherPoint, GatherTree};
use crate::light_tree::LightTrees;
use crate::math::{Rng, Vec3};
use crate::render::STREAM_GATHER_TREE;
use crate::scene::Scene;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;

/// Largest light-tree node index a cached node can name (30 bits; the top two hold the light kind).
const MAX_LIGHT_NODE: u32 = (1 << 30) - 1;

/// What [`precompute`] did.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PrecomputeStats {
    /// Stage (a): the static particle trace, seconds.
    pub particle_seconds: f64,
    /// Stage (b): static direct lights and light tree, seconds.
    pub tree_seconds: f64,
    /// Stage (c): the per-pixel cuts, seconds.
    pub cuts_seconds: f64,
    /// Writing the cache, seconds.
    pub write_seconds: f64,
    /// Static lights (direct and VPLs).
    pub static_lights: usize,
    /// Static VPLs among them.
    pub static_vpls: usize,
    /// Particles saved at socket entries.
    pub saved_particles: usize,
    /// Particle paths traced.
    pub particle_paths: u64,
    /// Pixels stored as a colour alone.
    pub resolved_pixels: u64,
    /// Pixels stored as a colour and unknown nodes.
    pub cut_pixels: u64,
    /// Pixels a camera path of which meets a socket box: their cut is stored
    /// conditionally, valid if the filled scene's gather points are the same.
    pub socket_pixels: u64,
    /// Unknown nodes stored.
    pub unknown_nodes: u64,
    /// Mean static cut size (pairs) over the cached pixels.
    pub cut_mean: f64,
    /// Shadow rays traced by stage (c).
    pub shadow_rays: u64,
    /// Size of the cache file, bytes.
    pub cache_bytes: u64,
}

/// Precompute `scene` (its socket content, if any, is ignored: the static
/// part is what is cached) for the view and settings of `params` and write
/// the cache atomically to `path`.
pub fn precompute(
    scene: &Scene,
    params: &PrecomputeParams,
    path: &Path,
    progress: Progress,
) -> Result<PrecomputeStats> {
    params.render.validate()?;
    let key = cache_key(scene, params);
    let scene = scene.with_variants(&[])?;
    let accel = Accel::build_with(&scene, &params.accel)?;
    let mut stats = PrecomputeStats::default();

    // (a) the static particle trace.
    progress("static particles", 0, 1);
    let t = Instant::now();
    let st = StaticLights::trace(&scene, &accel, &params.lights)?;
    stats.particle_seconds = t.elapsed().as_secs_f64();
    progress("static particles", 1, 1);
    stats.static_lights = st.set.len();
    stats.static_vpls = st.set.vpl_count;
    stats.saved_particles = st.saved.len();
    stats.particle_paths = st.paths;

    // (b) the static tree.
    progress("static tree", 0, 1);
    let t = Instant::now();
    let trees = LightTrees::build(&st.set, &params.tree);
    stats.tree_seconds = t.elapsed().as_secs_f64();
    progress("static tree", 1, 1);

    // (c) the cuts.
    let t = Instant::now();
    let mut ctx = CutContext::new(&accel, &st.set, &trees);
    ctx.unknown_boxes = socket_boxes(&scene);
    let r = &params.render;
    let cut_params = r.cut_params();
    let sampling = r.sampling();
    let mut writer = CacheWriter::new(key, r.width, r.height, params.tile_size)?;
    let grid = writer.grid();
    let tiles = grid.count();
    progress("static cuts", 0, tiles);
    type TileOut = (Vec<PixelRecord>, [u64; 6]);
    let out: Vec<Result<TileOut>> = (0..tiles as usize)
        .into_par_iter()
        .map_init(
            || (Vec::<GatherPoint>::new(), GatherTree::default(), CutScratch::default()),
            |(points, gt, scratch), i| {
                let (x0, y0, x1, y1) = grid.rect(i);
                let mut records = Vec::with_capacity(grid.pixels(i));
                // resolved, cut, socket, unknown nodes, cut pairs, rays
                let mut c = [0u64; 6];
                for y in y0..y1 {
                    for x in x0..x1 {
                        let crossed =
                            points_for_pixel_watching(&scene, &accel, (x, y), &sampling, points, &ctx.unknown_boxes);
                        // A pixel whose camera paths cross a socket box: its cut holds
                        // only if they miss the content (a conditional record).
                        let conditional = crossed.then(|| points_hash(points));
                        let pixel = y as u64 * r.width as u64 + x as u64;
                        let mut rng = Rng::new(r.seed, STREAM_GATHER_TREE, pixel);
                        gt.build(points);
                        let res = refine(&ctx, gt, &cut_params, scratch, &mut rng);
                        c[4] += res.cut_size as u64;
                        c[5] += res.shadow_rays as u64;
                        let capped = res.cut_size >= cut_params.max_cut;
                        records.push(pixel_record(scratch.live_pairs(&ctx, gt), conditional, capped, &mut c)?);
                    }
                }
                progress("static cuts", 1, tiles);
                Ok((records, c))
            },
        )
        .collect();
    let mut cut_pairs = 0u64;
    for (i, o) in out.into_iter().enumerate() {
        let (records, c) = o?;
        writer.add_tile(i, &records)?;
        stats.resolved_pixels += c[0];
        stats.cut_pixels += c[1];
        stats.socket_pixels += c[2];
        stats.unknown_nodes += c[3];
        cut_pairs += c[4];
        stats.shadow_rays += c[5];
    }
    let cached = stats.resolved_pixels + stats.cut_pixels;
    stats.cut_mean = if cached > 0 {
        cut_pairs as f64 / cached as f64
    } else {
        0.0
    };
    stats.cuts_seconds = t.elapsed().as_secs_f64();

    progress("write cache", 0, 1);
    let t = Instant::now();
    writer.add_blob(STATIC_BLOB, encode_static(&st)?)?;
    writer.add_blob(MATERIALS_BLOB, encode_materials(&scene)?)?;
    stats.cache_bytes = writer.write(path)?;
    stats.write_seconds = t.elapsed().as_secs_f64();
    progress("write cache", 1, 1);
    Ok(stats)
}

/// Stage (c)'s record of one pixel from its finished cut: known pairs summed
/// into the base colour, unknown ones kept; `conditional` wraps it with the
/// hash of the gather points; `capped`: the cut reached the cut size cap.
/// Counts go into `c` (resolved, cut, conditional,
/// unknown pairs). Shared with [`super::partial`], whose caches must be
/// byte-identical to [`precompute`]'s.
pub(crate) fn pixel_record(
    pairs: impl Iterator<Item = crate::cut::refine::CutPair>,
    conditional: Option<u64>,
    capped: bool,
    c: &mut [u64; 6],
) -> Result<PixelRecord> {
    let mut base = Vec3::ZERO;
    let mut nodes = Vec::new();
    for p in pairs {
        if p.visibility == PairVisibility::Unknown {
            if p.light > MAX_LIGHT_NODE {
                return Err(Error::InvalidParam(format!(
                    "precompute: light node {} exceeds the cache format's limit {MAX_LIGHT_NODE}",
                    p.light
                )));
            }
            let light = ((p.kind.index() as u32) << 30) | p.light;
            nodes.push(CutNode::new(light, p.gather, p.grep, Visibility::Unknown)?);
        } else {
            base += p.estimate;
        }
    }
    let base = base.max(Vec3::ZERO).to_array();
    c[3] += nodes.len() as u64;
    let record = if nodes.is_empty() {
        PixelRecord::Resolved(base)
    } else {
        PixelRecord::Cut { base, nodes, capped }
    };
    Ok(match conditional {
        Some(points) => {
            c[2] += 1;
            PixelRecord::Conditional {
                points,
                record: Box::new(record),
            }
        }
        None => {
            c[if matches!(record, PixelRecord::Resolved(_)) {
                0
            } else {
                1
            }] += 1;
            record
        }
    })
}
