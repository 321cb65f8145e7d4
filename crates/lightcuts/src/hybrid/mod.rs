//! Hybrid MDLC (Condon, Walter & Bala §4; algorithms.md §6): a coarse regional
//! cut per image region, refined per pixel, with the regional lights'
//! visibility tested coherently.
//!
//! ```text
//! regional pass: render the reduced image (one MDLC pixel per region, its
//!                gather points spread over the region); keep each cut's light
//!                nodes as a cut of the light trees (the deepest node of every
//!                light: the common refinement of its gather nodes' cuts)
//! per block of pixels inside a region:
//!     gather points and gather trees of every pixel
//!     for every pixel and regional light: gather representative, M·G, shadow segment
//!     visibility: all segments of the block in one Embree stream, ordered
//!                 light by light (coherent), or one by one pixel by pixel (incoherent)
//!     per pixel: the regional pairs (gather root, light) with their estimates
//!                and bounds on the heap, then MDLC refinement to the threshold
//! ```
//!
//! Both visibility modes trace the same segments and get the same answers,
//! so they give the same image (tested); the image depends only on the seed,
//! not on the number of threads. Regions are `regions.0 × regions.1` equal
//! parts of the image (the last row and column take the remainder); blocks
//! are at most [`BLOCK`] pixels a side, so a batch holds at most
//! `BLOCK² × regional cut size` segments.

use crate::accel::{Accel, Segment};
use crate::cut::refine::{refine, refine_seeded, CutContext, CutScratch, GoldenSequence, SeedPair};
use crate::cut::CutParams;
use crate::error::{Error, Result};
use crate::gather::point::{points_for_pixel, PixelSampling};
use crate::gather::{GatherPoint, GatherTree};
use crate::image::Image;
use crate::light_tree::{LightTrees, NodeId};
use crate::lights::{LightKind, LightSet};
use crate::math::{luminance, Rng, Vec3};
use crate::render::{RenderOutput, RenderParams, RenderStats, STREAM_GATHER_TREE};
use crate::scene::Scene;
use crate::shade::{eval_mg, shadow_segment};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Largest block edge of the pixel phase, in pixels.
pub const BLOCK: u32 = 16;

/// Random stream of the regional pass's pixel samples (apart from the image's).
const STREAM_REGIONAL: u64 = 11;

/// How the regional lights' shadow rays are traced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Visibility {
    /// All of a block's segments in one Embree stream call, light by light.
    Coherent,
    /// One ray at a time, pixel by pixel (the paper's implementation).
    Incoherent,
}

/// Settings of Hybrid MDLC.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HybridParams {
    /// Regions across and down, 1 to 64 each. Default 8 × 8.
    pub regions: (u32, u32),
    /// Visibility mode. Default coherent.
    pub visibility: Visibility,
}

impl Default for HybridParams {
    fn default() -> Self {
        HybridParams {
            regions: (8, 8),
            visibility: Visibility::Coherent,
        }
    }
}

/// What a hybrid render did (the paper's Table 4 columns). Per-pixel phases
/// run interleaved on every thread; their seconds are the phase's wall time
/// split in proportion to the thread time each took.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HybridStats {
    /// Regions across and down.
    pub regions: (u32, u32),
    /// Visibility mode.
    pub visibility: Option<Visibility>,
    /// The regional pass, seconds.
    pub regional_seconds: f64,
    /// Gather points of every pixel, seconds.
    pub gather_seconds: f64,
    /// Reconstruction: evaluating the regional lights at every pixel, seconds.
    pub reconstruction_seconds: f64,
    /// Of it, the regional lights' shadow rays, seconds.
    pub visibility_seconds: f64,
    /// Refinement after reconstruction, seconds.
    pub refinement_seconds: f64,
    /// The whole render, seconds.
    pub total_seconds: f64,
    /// Share of the total in the regional lights' visibility.
    pub visibility_share: f64,
    /// Distinct light nodes over all regional cuts.
    pub unique_lights: u64,
    /// Mean regional cut size (light nodes).
    pub regional_cut_mean: f64,
    /// Mean final cut size per pixel (pairs).
    pub final_cut_mean: f64,
    /// Regional lights' shadow rays traced.
    pub visibility_rays: u64,
    /// Of those, per second of visibility time.
    pub visibility_rays_per_second: f64,
}

/// The regional cut of one region: light nodes forming a cut of each tree.
pub type RegionalCut = Vec<(LightKind, u32)>;

/// The deepest light node of every light among the light nodes of a
/// multidimensional cut: a cut of each light tree (the common refinement of
/// the light cuts of its gather nodes).
pub fn light_cut_of(ctx: &CutContext, pairs: impl Iterator<Item = (LightKind, u32)>) -> RegionalCut {
    let mut out = Vec::new();
    let mut by_kind: [Vec<u32>; 3] = Default::default();
    for (k, l) in pairs {
        by_kind[kind_index(k)].push(l);
    }
    for (k, kind) in LightKind::ALL.into_iter().enumerate() {
        let nodes = &mut by_kind[k];
        nodes.sort_unstable();
        nodes.dedup();
        let tree = ctx.light_tree(kind);
        // Depth-first layout: node n's subtree is [n, n + 2·count − 1). A node
        // is kept when no other listed node lies strictly inside its subtree.
        for (i, &n) in nodes.iter().enumerate() {
            let end = n + 2 * tree.node(NodeId(n)).count - 1;
            let has_descendant = nodes.get(i + 1).is_some_and(|&m| m < end);
            if !has_descendant {
                out.push((kind, n));
            }
        }
    }
    out
}

fn kind_index(k: LightKind) -> usize {
    match k {
        LightKind::Omni => 0,
        LightKind::Oriented => 1,
        LightKind::Directional => 2,
    }
}

/// The pixel rectangle `(x0, y0, x1, y1)` of region `(i, j)`, end exclusive.
fn region_rect(w: u32, h: u32, (rx, ry): (u32, u32), i: u32, j: u32) -> (u32, u32, u32, u32) {
    let (x0, x1) = (i * w / rx, (i + 1) * w / rx);
    let (y0, y1) = (j * h / ry, (j + 1) * h / ry);
    (x0, y0, x1, y1)
}

#[derive(Clone, Copy, Default)]
struct PixelOut {
    radiance: Vec3,
    unclamped: Vec3,
    cut: u32,
    rays: u32,
    capped: u32,
}

#[derive(Clone, Copy, Default)]
struct Times {
    gather: u64,
    recon: u64,
    vis: u64,
    refine: u64,
    rays: u64,
}

fn lap(t: &mut Instant) -> u64 {
    let now = Instant::now();
    let ns = (now - *t).as_nanos() as u64;
    *t = now;
    ns
}

/// Render with Hybrid MDLC over the given lights and trees.
pub fn render(
    scene: &Scene,
    accel: &Accel,
    lights: &LightSet,
    trees: &LightTrees,
    params: &RenderParams,
    hybrid: &HybridParams,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(RenderOutput, HybridStats)> {
    params.validate()?;
    let (w, h) = (params.width, params.height);
    let (rx, ry) = hybrid.regions;
    if !(1..=64).contains(&rx) || !(1..=64).contains(&ry) || rx > w || ry > h {
        return Err(Error::InvalidParam(format!(
            "regions {rx}x{ry}: 1 to 64 a side and at most the image size ({w}x{h})"
        )));
    }
    let t_total = Instant::now();
    let ctx = CutContext::new(accel, lights, trees);
    let cut_params = CutParams {
        error: params.error,
        max_cut: params.max_cut,
    };
    let sampling = |width, height, seed| PixelSampling {
        width,
        height,
        spp: params.spp,
        seed,
        specular_depth: params.specular_depth,
        glossy_follow: params.glossy_follow,
    };

    // The regional pass: the reduced image, one MDLC cut per region.
    let t = Instant::now();
    let reduced = sampling(rx, ry, params.seed ^ STREAM_REGIONAL);
    let regional: Vec<RegionalCut> = (0..rx * ry)
        .into_par_iter()
        .map_init(
            || (Vec::<GatherPoint>::new(), GatherTree::default(), CutScratch::default()),
            |(points, gt, scratch), r| {
                let (i, j) = (r % rx, r / rx);
                points_for_pixel(scene, accel, (i, j), &reduced, points);
                gt.build(points);
                let mut rng = Rng::new(params.seed ^ STREAM_REGIONAL, STREAM_GATHER_TREE, r as u64);
                refine(&ctx, gt, &cut_params, scratch, &mut rng);
                let cut = light_cut_of(&ctx, scratch.live_pairs(&ctx, gt).map(|p| (p.kind, p.light)));
                if cut.is_empty() {
                    // No gather point in the region's sample: start from the roots.
                    LightKind::ALL
                        .into_iter()
                        .filter_map(|k| ctx.light_tree(k).root().map(|n| (k, n.0)))
                        .collect()
                } else {
                    cut
                }
            },
        )
        .collect();
    let regional_seconds = t.elapsed().as_secs_f64();
    let mut unique: Vec<(usize, u32)> = regional.iter().flatten().map(|&(k, l)| (kind_index(k), l)).collect();
    unique.sort_unstable();
    unique.dedup();

    // Blocks of at most BLOCK² pixels, each inside one region.
    let mut blocks = Vec::new();
    for j in 0..ry {
        for i in 0..rx {
            let (x0, y0, x1, y1) = region_rect(w, h, (rx, ry), i, j);
            let mut by = y0;
            while by < y1 {
                let mut bx = x0;
                while bx < x1 {
                    blocks.push((
                        (j * rx + i) as usize,
                        (bx, by, (bx + BLOCK).min(x1), (by + BLOCK).min(y1)),
                    ));
                    bx += BLOCK;
                }
                by += BLOCK;
            }
        }
    }
    let full = sampling(w, h, params.seed);
    let coherent = hybrid.visibility == Visibility::Coherent;
    let t_pixels = Instant::now();
    type BlockOut = (Vec<(u32, u32, PixelOut)>, Times);
    let out: Vec<BlockOut> = blocks
        .par_iter()
        .map_init(BlockScratch::default, |s, &(region, (x0, y0, x1, y1))| {
            let cut = &regional[region];
            let mut times = Times::default();
            let mut clock = Instant::now();
            let n = ((x1 - x0) * (y1 - y0)) as usize;
            s.trees.resize_with(n, GatherTree::default);
            s.draws.clear();
            s.emitted.clear();
            for (k, (x, y)) in (y0..y1).flat_map(|y| (x0..x1).map(move |x| (x, y))).enumerate() {
                points_for_pixel(scene, accel, (x, y), &full, &mut s.points);
                s.trees[k].build(&s.points);
                s.emitted
                    .push(s.points.iter().map(|p| p.emitted * p.strength).sum::<Vec3>());
                let pixel = y as u64 * w as u64 + x as u64;
                s.draws.push(GoldenSequence::new(&mut Rng::new(
                    params.seed,
                    STREAM_GATHER_TREE,
                    pixel,
                )));
            }
            times.gather += lap(&mut clock);

            // Evaluate every regional light at every pixel's gather root.
            s.seeds.clear();
            s.segments.clear();
            s.ray_of.clear();
            s.seed_light.clear();
            for k in 0..n {
                let gt = &s.trees[k];
                if gt.nodes.is_empty() {
                    continue;
                }
                for (li, &(kind, l)) in cut.iter().enumerate() {
                    let node = ctx.light_tree(kind).node(NodeId(l));
                    let grep = gt.sample_member(&gt.nodes[0], s.draws[k].next_u());
                    let gp = &gt.points[grep as usize];
                    let light = &lights.of(kind)[node.representative.0 as usize];
                    let (mgv, mgv_u) = eval_mg(gp.position, gp.ns, gp.wo, &gp.bsdf, light, kind, ctx.clamp2);
                    let ray = if mgv == Vec3::ZERO {
                        u32::MAX
                    } else {
                        s.segments.push(shadow_segment(gp.position, gp.ng, light, kind));
                        (s.segments.len() - 1) as u32
                    };
                    s.ray_of.push(ray);
                    s.seed_light.push(li as u32);
                    s.seeds.push((
                        k as u32,
                        SeedPair {
                            kind,
                            light: l,
                            grep,
                            mgv,
                            mgv_u,
                            visible: true,
                        },
                    ));
                }
            }
            times.recon += lap(&mut clock);

            // Visibility of all of them.
            s.blocked.clear();
            if coherent {
                // Light by light: the segments of one light from all pixels are
                // adjacent (a counting sort of the segments by regional light).
                s.counts.clear();
                s.counts.resize(cut.len() + 1, 0);
                for (i, &r) in s.ray_of.iter().enumerate() {
                    if r != u32::MAX {
                        s.counts[s.seed_light[i] as usize + 1] += 1;
                    }
                }
                for i in 1..s.counts.len() {
                    s.counts[i] += s.counts[i - 1];
                }
                s.order.clear();
                s.order.resize(s.segments.len(), 0);
                for (i, &r) in s.ray_of.iter().enumerate() {
                    if r != u32::MAX {
                        let c = &mut s.counts[s.seed_light[i] as usize];
                        s.order[*c as usize] = r;
                        *c += 1;
                    }
                }
                s.batch.clear();
                s.batch.extend(s.order.iter().map(|&r| s.segments[r as usize]));
                accel.occluded_batch(&s.batch, true, &mut s.answers);
                s.blocked.resize(s.segments.len(), false);
                for (&r, &b) in s.order.iter().zip(&s.answers) {
                    s.blocked[r as usize] = b;
                }
            } else {
                s.blocked
                    .extend(s.segments.iter().map(|seg| accel.occluded_segment(seg)));
            }
            times.vis += lap(&mut clock);
            times.rays += s.segments.len() as u64;

            // Per pixel: the regional pairs, then refinement.
            let mut px = Vec::with_capacity(n);
            let mut si = 0;
            for (k, (x, y)) in (y0..y1).flat_map(|y| (x0..x1).map(move |x| (x, y))).enumerate() {
                s.pixel_seeds.clear();
                while si < s.seeds.len() && s.seeds[si].0 == k as u32 {
                    let mut seed = s.seeds[si].1;
                    let r = s.ray_of[si];
                    seed.visible = r == u32::MAX || !s.blocked[r as usize];
                    s.pixel_seeds.push(seed);
                    si += 1;
                }
                let res = refine_seeded(
                    &ctx,
                    &s.trees[k],
                    &cut_params,
                    &mut s.cut,
                    &mut s.draws[k],
                    &s.pixel_seeds,
                );
                px.push((
                    x,
                    y,
                    PixelOut {
                        radiance: res.radiance + s.emitted[k],
                        unclamped: res.radiance_unclamped + s.emitted[k],
                        cut: res.cut_size,
                        rays: res.shadow_rays,
                        capped: (res.cut_size >= cut_params.max_cut) as u32,
                    },
                ));
            }
            times.refine += lap(&mut clock);
            progress((n) as u64);
            (px, times)
        })
        .collect();
    let pixels_wall = t_pixels.elapsed().as_secs_f64();

    let mut image = vec![Vec3::ZERO; (w * h) as usize];
    let mut cut_size = vec![0.0f32; (w * h) as usize];
    let mut rs = RenderStats {
        camera_rays: w as u64 * h as u64 * params.spp as u64,
        ..Default::default()
    };
    let mut t = Times::default();
    let (mut clamped, mut unclamped, mut cut_sum) = (0.0f64, 0.0f64, 0u64);
    for (px, bt) in &out {
        t.gather += bt.gather;
        t.recon += bt.recon;
        t.vis += bt.vis;
        t.refine += bt.refine;
        t.rays += bt.rays;
        for &(x, y, p) in px {
            let idx = (y * w + x) as usize;
            image[idx] = p.radiance;
            cut_size[idx] = p.cut as f32;
            cut_sum += p.cut as u64;
            rs.cut_max = rs.cut_max.max(p.cut as u64);
            rs.shadow_rays += p.rays as u64;
            rs.cut_capped += p.capped as u64;
            clamped += luminance(p.radiance) as f64;
            unclamped += luminance(p.unclamped) as f64;
        }
    }
    rs.shadow_rays += t.rays;
    rs.cut_mean = cut_sum as f64 / (w as f64 * h as f64);
    rs.clamp_removed_fraction = if unclamped > 0.0 {
        ((unclamped - clamped) / unclamped).max(0.0)
    } else {
        0.0
    };
    let thread_ns = (t.gather + t.recon + t.vis + t.refine).max(1) as f64;
    let share = |ns: u64| pixels_wall * ns as f64 / thread_ns;
    let total_seconds = t_total.elapsed().as_secs_f64();
    let visibility_seconds = share(t.vis);
    let stats = HybridStats {
        regions: (rx, ry),
        visibility: Some(hybrid.visibility),
        regional_seconds,
        gather_seconds: share(t.gather),
        reconstruction_seconds: share(t.recon) + visibility_seconds,
        visibility_seconds,
        refinement_seconds: share(t.refine),
        total_seconds,
        visibility_share: visibility_seconds / total_seconds.max(1e-12),
        unique_lights: unique.len() as u64,
        regional_cut_mean: regional.iter().map(Vec::len).sum::<usize>() as f64 / regional.len() as f64,
        final_cut_mean: rs.cut_mean,
        visibility_rays: t.rays,
        visibility_rays_per_second: t.rays as f64 / visibility_seconds.max(1e-12),
    };
    Ok((
        RenderOutput {
            image: Image {
                width: w,
                height: h,
                pixels: image,
            },
            cut_size,
            stats: rs,
        },
        stats,
    ))
}

#[derive(Default)]
struct BlockScratch {
    points: Vec<GatherPoint>,
    trees: Vec<GatherTree>,
    draws: Vec<GoldenSequence>,
    emitted: Vec<Vec3>,
    seeds: Vec<(u32, SeedPair)>,
    pixel_seeds: Vec<SeedPair>,
    segments: Vec<Segment>,
    ray_of: Vec<u32>,
    seed_light: Vec<u32>,
    counts: Vec<u32>,
    order: Vec<u32>,
    batch: Vec<Segment>,
    answers: Vec<bool>,
    blocked: Vec<bool>,
    cut: CutScratch,
}
