//! Hybrid MDLC (Condon, Walter & Bala §4; algorithms.md §6): a coarse regional
//! cut per image region, refined per pixel, with the regional lights'
//! visibility tested coherently.
//!
//! ```text
//! regional pass: render the reduced image (one MDLC pixel per region: by
//!                default the region's central pixel, or gather points spread
//!                over the region — `Footprint`); keep each cut's light
//!                nodes as a cut of the light trees (the deepest node of every
//!                light: the common refinement of its gather nodes' cuts)
//! per block of pixels inside a region:
//!     gather points and gather trees of every pixel
//!     for every pixel and regional light: gather representative, M·G, shadow segment
//!     visibility: all segments of the block ordered light by light, pixels in
//!                 Morton order, traced as Embree 16-wide packets (coherent), or
//!                 one by one pixel by pixel (incoherent)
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
use crate::gather::point::{emitted, points_for_pixel, PixelSampling};
use crate::gather::{GatherPoint, GatherTree};
use crate::light_tree::{LightTrees, NodeId};
use crate::lights::{LightKind, LightSet};
use crate::math::{Rng, Vec3};
use crate::render::{lap, Assembly, PixelResult, RenderOutput, RenderParams, STREAM_GATHER_TREE};
use crate::scene::Scene;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

/// Largest block edge of the pixel phase, in pixels.
pub const BLOCK: u32 = 16;

/// Random stream of the regional pass's pixel samples (apart from the image's).
const STREAM_REGIONAL: u64 = 11;

/// Where the regional pass of a grid takes a region's gather points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Footprint {
    /// The region's central pixel, sampled as the pixel phase samples every
    /// pixel: the regional cut is one pixel's cut, which is what it seeds.
    Pixel,
    /// The reduced image's pixel: gather points spread over the whole
    /// region. Its cut is the common refinement of what every part of the
    /// region needed, bounded over region-sized gather clusters, and holds
    /// more lights than most of the region's pixels need (Country Kitchen,
    /// 16×16 regions: 460 seeds where half the pixels need ≈ 305 pairs).
    Region,
    /// `Pixel` for regions whose longer side is at most
    /// [`AUTO_PIXEL_SIDE`] pixels, `Region` for larger ones: one pixel's cut
    /// stops fitting a region that is a large part of the image (Cornell box
    /// 512², one region: its central pixel's cut had 998 lights, at the cut
    /// cap, and left every pixel no room to refine — 2.7% error, 0.77× MDLC;
    /// with `Region` 0.5% and 1.06×).
    Auto,
}

/// Longest region side, in pixels, that [`Footprint::Auto`] samples at the
/// central pixel (measured: `Pixel` won at regions of 171×96 and 128² px and
/// lost at 342×192 and 256², on the kitchen and the Cornell box).
pub const AUTO_PIXEL_SIDE: u32 = 192;

/// How the regional lights' shadow rays are traced.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Visibility {
    /// A block's segments ordered light by light (pixels in Morton order), as Embree 16-wide packets.
    Coherent,
    /// One ray at a time, pixel by pixel (the paper's implementation).
    Incoherent,
}

/// Settings of Hybrid MDLC.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HybridParams {
    /// Regions across and down, 1 to 64 each. Default 32 × 32 (the fastest grid but one on both benchmark scenes; 64 × 64 gains 1–3% more for a regional pass four times as long).
    pub regions: (u32, u32),
    /// Visibility mode. Default coherent.
    pub visibility: Visibility,
    /// Hierarchical regions: start from the whole image and split a region
    /// into quadrants while the cuts of its quadrants (each seeded with the
    /// region's cut and refined at the quadrant's own sample) grow by more
    /// than [`ADAPTIVE_GROWTH`] over it, down to [`ADAPTIVE_MIN_SIDE`] pixels
    /// a side; `regions` is then ignored. Default false.
    pub adaptive: bool,
    /// Where a grid's regional pass samples each region (hierarchical
    /// regions always sample the whole region: their split test compares a
    /// region's cut with its quadrants'). Default [`Footprint::Auto`].
    pub footprint: Footprint,
}

/// A region is split when a quadrant's cut, seeded with the region's, grows
/// by more than this share of the region's cut size: the region's cut does not
/// fit the quadrant.
pub const ADAPTIVE_GROWTH: f32 = 0.1;
/// Smallest region side of hierarchical regions, in pixels.
pub const ADAPTIVE_MIN_SIDE: u32 = 4;

impl Default for HybridParams {
    fn default() -> Self {
        HybridParams {
            regions: (32, 32),
            visibility: Visibility::Coherent,
            adaptive: false,
            footprint: Footprint::Auto,
        }
    }
}

/// What a hybrid render did (the paper's Table 4 columns). Per-pixel phases
/// run interleaved on every thread; their seconds are the phase's wall time
/// split in proportion to the thread time each took.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HybridStats {
    /// Regions across and down (of the grid; (0, 0) for hierarchical regions).
    pub regions: (u32, u32),
    /// Number of regions (leaves of the hierarchy for hierarchical regions).
    pub region_count: u64,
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
    /// Regions whose regional pass sampled their central pixel ([`Footprint`]).
    pub central_pixel_regions: u64,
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
        by_kind[k.index()].push(l);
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

/// A shadow segment traced from its light end: the same points (the
/// segment's parameter range mirrored), but every segment to one light now
/// starts at the same point, which is what makes a block's rays to one light
/// coherent for Embree's packet traversal. Directional segments (to infinity)
/// stay as they are.
#[inline]
fn from_the_light(seg: Segment, kind: LightKind) -> Segment {
    if kind == LightKind::Directional {
        return seg;
    }
    // Points o + t·d, t ∈ [0, tfar], traced as (o + tfar·d) − u·d. The
    // reversed ray's end is rounded (the origin was offset off the gather
    // surface by a few ULPs only, the new origin lies a whole segment away),
    // so it stops a relative 1e-4 short of the gather point: without that
    // margin it ended inside the surface often enough to darken the image
    // by 2–4%.
    Segment {
        origin: seg.origin + seg.dir * seg.tfar,
        dir: -seg.dir,
        tfar: seg.tfar - 1e-4,
    }
}

/// Interleave the bits of `x` and `y` (< 2¹⁶): the Morton (Z-order) index.
fn morton(x: u32, y: u32) -> u64 {
    let spread = |v: u32| -> u64 {
        let mut v = v as u64 & 0xffff;
        v = (v | (v << 8)) & 0x00ff_00ff;
        v = (v | (v << 4)) & 0x0f0f_0f0f;
        v = (v | (v << 2)) & 0x3333_3333;
        (v | (v << 1)) & 0x5555_5555
    };
    spread(x) | (spread(y) << 1)
}

/// The sampling of the reduced image of a `regions` grid: one pixel per
/// region, the image's samples per pixel, a seed of its own.
fn reduced_sampling(params: &RenderParams, (rx, ry): (u32, u32)) -> PixelSampling {
    PixelSampling {
        width: rx,
        height: ry,
        seed: params.seed ^ STREAM_REGIONAL,
        ..params.sampling()
    }
}

/// The pixel rectangle `(x0, y0, x1, y1)` of region `(i, j)`, end exclusive.
fn region_rect(w: u32, h: u32, (rx, ry): (u32, u32), i: u32, j: u32) -> (u32, u32, u32, u32) {
    let (x0, x1) = (i * w / rx, (i + 1) * w / rx);
    let (y0, y1) = (j * h / ry, (j + 1) * h / ry);
    (x0, y0, x1, y1)
}

#[derive(Clone, Copy, Default)]
struct Times {
    gather: u64,
    recon: u64,
    vis: u64,
    refine: u64,
    rays: u64,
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
    let cut_params = params.cut_params();

    // The regional pass: one cut per region.
    let t = Instant::now();
    let regions: Vec<(Rect, RegionalCut, Rendered)> = if hybrid.adaptive {
        adaptive_regions(scene, accel, &ctx, params, &cut_params)
            .into_iter()
            .map(|(rect, cut)| (rect, cut, None))
            .collect()
    } else {
        // The reduced image: one MDLC pixel per region.
        grid_pass(scene, accel, &ctx, params, (rx, ry), hybrid.footprint)
            .into_iter()
            .enumerate()
            .map(|(r, (cut, rendered))| (region_rect(w, h, (rx, ry), r as u32 % rx, r as u32 / rx), cut, rendered))
            .collect()
    };
    let regional_seconds = t.elapsed().as_secs_f64();
    let mut unique: Vec<(usize, u32)> = regions
        .iter()
        .flat_map(|(_, c, _)| c.iter())
        .map(|&(k, l)| (k.index(), l))
        .collect();
    unique.sort_unstable();
    unique.dedup();

    // Blocks of at most BLOCK² pixels, each inside one region.
    let mut blocks = Vec::new();
    for (r, &((x0, y0, x1, y1), _, _)) in regions.iter().enumerate() {
        let mut by = y0;
        while by < y1 {
            let mut bx = x0;
            while bx < x1 {
                blocks.push((r, (bx, by, (bx + BLOCK).min(x1), (by + BLOCK).min(y1))));
                bx += BLOCK;
            }
            by += BLOCK;
        }
    }
    let full = params.sampling();
    let coherent = hybrid.visibility == Visibility::Coherent;
    let t_pixels = Instant::now();
    type BlockOut = (Vec<(u32, u32, PixelResult)>, Times);
    let out: Vec<BlockOut> = blocks
        .par_iter()
        .map_init(BlockScratch::default, |s, &(region, (x0, y0, x1, y1))| {
            let (cut, rendered) = (&regions[region].1, regions[region].2);
            // The block's pixel the regional pass rendered, if any (local index).
            let done = rendered
                .filter(|&(x, y, _)| (x0..x1).contains(&x) && (y0..y1).contains(&y))
                .map(|(x, y, _)| ((y - y0) * (x1 - x0) + (x - x0)) as usize);
            let mut times = Times::default();
            let mut clock = Instant::now();
            let n = ((x1 - x0) * (y1 - y0)) as usize;
            s.trees.resize_with(n, GatherTree::default);
            s.draws.clear();
            s.emitted.clear();
            for (k, (x, y)) in (y0..y1).flat_map(|y| (x0..x1).map(move |x| (x, y))).enumerate() {
                if done == Some(k) {
                    // Rendered by the regional pass: nothing to gather again.
                    s.points.clear();
                } else {
                    points_for_pixel(scene, accel, (x, y), &full, &mut s.points);
                }
                s.trees[k].build(&s.points);
                s.emitted.push(emitted(&s.points));
                let pixel = y as u64 * w as u64 + x as u64;
                s.draws.push(GoldenSequence::new(&mut Rng::new(
                    params.seed,
                    STREAM_GATHER_TREE,
                    pixel,
                )));
            }
            times.gather += lap(&mut clock);
            // Pixels in Morton order: a packet of consecutive rays to one
            // light covers a square of pixels, not a row.
            s.order_px.clear();
            s.order_px.extend(0..n);
            let bw = (x1 - x0) as usize;
            s.order_px
                .sort_unstable_by_key(|&k| morton((k % bw) as u32, (k / bw) as u32));

            // Evaluate every regional light at every pixel's gather root.
            s.seeds.clear();
            s.segments.clear();
            s.ray_of.clear();
            s.seed_light.clear();
            for &k in &s.order_px {
                let gt = &s.trees[k];
                if gt.nodes.is_empty() || done == Some(k) {
                    continue;
                }
                for (li, &light) in cut.iter().enumerate() {
                    let (seed, seg) = seed_at_root(&ctx, gt, light, &mut s.draws[k]);
                    let ray = match seg {
                        Some(seg) => {
                            s.segments.push(from_the_light(seg, seed.kind));
                            (s.segments.len() - 1) as u32
                        }
                        None => u32::MAX,
                    };
                    s.ray_of.push(ray);
                    s.seed_light.push(li as u32);
                    s.seeds.push((k as u32, seed));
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
            for &k in &s.order_px {
                let (x, y) = (x0 + k as u32 % (x1 - x0), y0 + k as u32 / (x1 - x0));
                if let Some((_, _, out)) = rendered.filter(|_| done == Some(k)) {
                    px.push((x, y, out));
                    continue;
                }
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
                    PixelResult::of_cut(&res, cut_params.max_cut)
                        .with_emission(s.emitted[k], s.trees[k].points.len() as u32),
                ));
            }
            times.refine += lap(&mut clock);
            progress((n) as u64);
            (px, times)
        })
        .collect();
    let pixels_wall = t_pixels.elapsed().as_secs_f64();

    let mut assembly = Assembly::new(w, h, params.spp);
    let mut t = Times::default();
    for (px, bt) in &out {
        t.gather += bt.gather;
        t.recon += bt.recon;
        t.vis += bt.vis;
        t.refine += bt.refine;
        t.rays += bt.rays;
        for (x, y, p) in px {
            assembly.set(*x, *y, p);
        }
    }
    let mut output = assembly.finish();
    output.stats.shadow_rays += t.rays;
    let thread_ns = (t.gather + t.recon + t.vis + t.refine).max(1) as f64;
    let share = |ns: u64| pixels_wall * ns as f64 / thread_ns;
    let total_seconds = t_total.elapsed().as_secs_f64();
    let visibility_seconds = share(t.vis);
    let stats = HybridStats {
        regions: if hybrid.adaptive { (0, 0) } else { (rx, ry) },
        region_count: regions.len() as u64,
        visibility: Some(hybrid.visibility),
        regional_seconds,
        gather_seconds: share(t.gather),
        reconstruction_seconds: share(t.recon) + visibility_seconds,
        visibility_seconds,
        refinement_seconds: share(t.refine),
        total_seconds,
        visibility_share: visibility_seconds / total_seconds.max(1e-12),
        unique_lights: unique.len() as u64,
        regional_cut_mean: regions.iter().map(|(_, c, _)| c.len()).sum::<usize>() as f64 / regions.len() as f64,
        final_cut_mean: output.stats.cut_mean,
        central_pixel_regions: regions.iter().filter(|r| r.2.is_some()).count() as u64,
        visibility_rays: t.rays,
        visibility_rays_per_second: t.rays as f64 / visibility_seconds.max(1e-12),
    };
    Ok((output, stats))
}

/// The regional light cuts of a `regions.0 × regions.1` grid over the
/// image of `params` (the reduced image, as `render` makes them), each
/// region sampled as `footprint` says, for the lights and trees of `ctx` (its
/// roots). Precomputed MDLC seeds the pixels it cuts from scratch with them.
pub fn grid_cuts(
    scene: &Scene,
    accel: &Accel,
    ctx: &CutContext,
    params: &RenderParams,
    regions: (u32, u32),
    footprint: Footprint,
) -> Vec<RegionalCut> {
    grid_pass(scene, accel, ctx, params, regions, footprint)
        .into_iter()
        .map(|(cut, _)| cut)
        .collect()
}

/// A pixel rectangle `(x0, y0, x1, y1)`, end exclusive.
type Rect = (u32, u32, u32, u32);

/// A pixel the regional pass rendered in full (a region's central pixel):
/// the pixel phase keeps its result.
type Rendered = Option<(u32, u32, PixelResult)>;

/// [`grid_cuts`], and with [`Footprint::Pixel`] each region's central pixel
/// rendered: its MDLC cut is the one the image's MDLC would make (the same
/// gather points and random streams), so its result is final.
fn grid_pass(
    scene: &Scene,
    accel: &Accel,
    ctx: &CutContext,
    params: &RenderParams,
    (rx, ry): (u32, u32),
    footprint: Footprint,
) -> Vec<(RegionalCut, Rendered)> {
    let cut_params = params.cut_params();
    let reduced = reduced_sampling(params, (rx, ry));
    let full = params.sampling();
    (0..rx * ry)
        .into_par_iter()
        .map_init(
            || (Vec::<GatherPoint>::new(), GatherTree::default(), CutScratch::default()),
            |(points, gt, scratch), r| {
                let (x0, y0, x1, y1) = region_rect(params.width, params.height, (rx, ry), r % rx, r / rx);
                let footprint = match footprint {
                    Footprint::Auto if (x1 - x0).max(y1 - y0) <= AUTO_PIXEL_SIDE => Footprint::Pixel,
                    Footprint::Auto => Footprint::Region,
                    f => f,
                };
                let center = match footprint {
                    Footprint::Region | Footprint::Auto => {
                        points_for_pixel(scene, accel, (r % rx, r / rx), &reduced, points);
                        None
                    }
                    Footprint::Pixel => {
                        let (x, y) = ((x0 + x1) / 2, (y0 + y1) / 2);
                        points_for_pixel(scene, accel, (x, y), &full, points);
                        Some((x, y))
                    }
                };
                gt.build(points);
                let mut rng = match center {
                    None => Rng::new(params.seed ^ STREAM_REGIONAL, STREAM_GATHER_TREE, r as u64),
                    // The stream the image's MDLC refines this pixel with.
                    Some((x, y)) => Rng::new(
                        params.seed,
                        STREAM_GATHER_TREE,
                        y as u64 * params.width as u64 + x as u64,
                    ),
                };
                let res = refine(ctx, gt, &cut_params, scratch, &mut rng);
                let cut = or_roots(
                    ctx,
                    light_cut_of(ctx, scratch.live_pairs(ctx, gt).map(|p| (p.kind, p.light))),
                );
                let rendered = center.map(|(x, y)| {
                    (
                        x,
                        y,
                        PixelResult::of_cut(&res, cut_params.max_cut)
                            .with_emission(emitted(points), gt.points.len() as u32),
                    )
                });
                (cut, rendered)
            },
        )
        .collect()
}

/// The region of pixel `(x, y)` in a `regions` grid over a `w × h` image.
pub fn region_of(w: u32, h: u32, (rx, ry): (u32, u32), x: u32, y: u32) -> usize {
    // Region i covers [⌊i·w/rx⌋, ⌊(i+1)·w/rx⌋).
    let pick = |p: u32, size: u32, n: u32| {
        let i = (p as u64 * n as u64 / size as u64) as u32;
        if (p as u64) >= (i as u64 + 1) * size as u64 / n as u64 {
            (i + 1).min(n - 1)
        } else {
            i
        }
    };
    (pick(y, h, ry) * rx + pick(x, w, rx)) as usize
}

/// Refine gather tree `gt`'s cut from `cut` at its gather root, each
/// regional light's shadow ray traced one by one.
pub fn refine_from_regional(
    ctx: &CutContext,
    gt: &GatherTree,
    params: &CutParams,
    scratch: &mut CutScratch,
    rng: &mut Rng,
    cut: &RegionalCut,
) -> crate::cut::refine::CutResult {
    let mut draws = GoldenSequence::new(rng);
    if gt.nodes.is_empty() {
        return refine_seeded(ctx, gt, params, scratch, &mut draws, &[]);
    }
    let mut rays = 0;
    let seeds: Vec<SeedPair> = cut
        .iter()
        .map(|&light| {
            let (mut seed, seg) = seed_at_root(ctx, gt, light, &mut draws);
            if let Some(seg) = seg {
                rays += 1;
                seed.visible = !ctx.occluded(&seg);
            }
            seed
        })
        .collect();
    let mut res = refine_seeded(ctx, gt, params, scratch, &mut draws, &seeds);
    res.shadow_rays += rays;
    res
}

/// Regional light `(kind, node)` at the root of gather tree `gt` (not empty):
/// its gather representative drawn from `draws`, its `M·G`, and its shadow
/// segment, `None` when `M·G` is zero (no ray needed). The seed says visible
/// until the caller traces the segment.
fn seed_at_root(
    ctx: &CutContext,
    gt: &GatherTree,
    (kind, l): (LightKind, u32),
    draws: &mut GoldenSequence,
) -> (SeedPair, Option<Segment>) {
    let node = ctx.light_tree(kind).node(NodeId(l));
    let grep = gt.sample_member(&gt.nodes[0], draws.next_u());
    let (mgv, mgv_u, seg) = ctx.eval_at(kind, &gt.points[grep as usize], node.representative.0);
    let seed = SeedPair {
        kind,
        light: l,
        grep,
        mgv,
        mgv_u,
        visible: true,
    };
    (seed, seg)
}

/// The roots of every tree when a cut came out empty (no gather point in the region's sample).
fn or_roots(ctx: &CutContext, cut: RegionalCut) -> RegionalCut {
    if !cut.is_empty() {
        return cut;
    }
    LightKind::ALL
        .into_iter()
        .filter_map(|k| ctx.light_tree(k).root().map(|n| (k, n.0)))
        .collect()
}

/// The gather points of a region's sample: one camera sample at each of
/// `spp` pixels spread over the rectangle (stratified in x, radical inverse in
/// y), each of strength `1/spp`.
fn region_points(
    scene: &Scene,
    accel: &Accel,
    params: &RenderParams,
    (x0, y0, x1, y1): (u32, u32, u32, u32),
    out: &mut Vec<GatherPoint>,
    tmp: &mut Vec<GatherPoint>,
) {
    out.clear();
    let one = PixelSampling {
        spp: 1,
        seed: params.seed ^ STREAM_REGIONAL,
        ..params.sampling()
    };
    let (rw, rh) = ((x1 - x0) as f32, (y1 - y0) as f32);
    for i in 0..params.spp {
        let fx = (i as f32 + 0.5) / params.spp as f32;
        let fy = crate::math::radical_inverse(i, 2);
        let x = (x0 + (fx * rw) as u32).min(x1 - 1);
        let y = (y0 + (fy * rh) as u32).min(y1 - 1);
        points_for_pixel(scene, accel, (x, y), &one, tmp);
        out.extend(tmp.iter().map(|p| GatherPoint {
            strength: p.strength / params.spp as f32,
            ..*p
        }));
    }
}

/// Hierarchical regions: the whole image first; a region's quadrants get cuts
/// seeded with its cut; a quadrant whose cut grew by more than
/// [`ADAPTIVE_GROWTH`] is split again (down to [`ADAPTIVE_MIN_SIDE`]).
fn adaptive_regions(
    scene: &Scene,
    accel: &Accel,
    ctx: &CutContext,
    params: &RenderParams,
    cut_params: &CutParams,
) -> Vec<((u32, u32, u32, u32), RegionalCut)> {
    // The cut of one region, seeded with `seed_cut` (or from the roots).
    let cut_of = |rect: (u32, u32, u32, u32), seed_cut: Option<&RegionalCut>, id: u64| -> RegionalCut {
        let (mut points, mut tmp) = (Vec::new(), Vec::new());
        region_points(scene, accel, params, rect, &mut points, &mut tmp);
        let mut gt = GatherTree::default();
        gt.build(&points);
        let mut scratch = CutScratch::default();
        let mut rng = Rng::new(params.seed ^ STREAM_REGIONAL, STREAM_GATHER_TREE, id);
        match seed_cut {
            None => {
                refine(ctx, &gt, cut_params, &mut scratch, &mut rng);
            }
            Some(cut) if !gt.nodes.is_empty() => {
                refine_from_regional(ctx, &gt, cut_params, &mut scratch, &mut rng, cut);
            }
            Some(cut) => return cut.clone(),
        }
        or_roots(
            ctx,
            light_cut_of(ctx, scratch.live_pairs(ctx, &gt).map(|p| (p.kind, p.light))),
        )
    };
    let root = (0, 0, params.width, params.height);
    let mut done = Vec::new();
    let mut level = vec![(root, cut_of(root, None, 0), 1u64)];
    while !level.is_empty() {
        let next: Vec<_> = level
            .into_par_iter()
            .map(|(rect, cut, id)| {
                let (x0, y0, x1, y1) = rect;
                let (w, h) = (x1 - x0, y1 - y0);
                if w <= ADAPTIVE_MIN_SIDE && h <= ADAPTIVE_MIN_SIDE {
                    return (vec![(rect, cut)], Vec::new());
                }
                let (xm, ym) = (x0 + w / 2, y0 + h / 2);
                let mut kids = Vec::new();
                for (q, r) in [(x0, y0, xm, ym), (xm, y0, x1, ym), (x0, ym, xm, y1), (xm, ym, x1, y1)]
                    .into_iter()
                    .enumerate()
                {
                    if r.0 < r.2 && r.1 < r.3 {
                        kids.push((r, 4 * id + q as u64));
                    }
                }
                let kid_cuts: Vec<_> = kids
                    .iter()
                    .map(|&(r, kid)| (r, cut_of(r, Some(&cut), kid), kid))
                    .collect();
                let grew = kid_cuts
                    .iter()
                    .any(|(_, c, _)| c.len() as f32 > (1.0 + ADAPTIVE_GROWTH) * cut.len() as f32);
                if grew {
                    (Vec::new(), kid_cuts)
                } else {
                    // The region's cut fits its quadrants: keep their (seeded) cuts.
                    (kid_cuts.into_iter().map(|(r, c, _)| (r, c)).collect(), Vec::new())
                }
            })
            .collect::<Vec<_>>()
            .into_iter()
            .fold(Vec::new(), |mut acc, (finished, more)| {
                done.extend(finished);
                acc.extend(more);
                acc
            });
        level = next;
    }
    // Deterministic order whatever the threads: by rectangle.
    done.sort_by_key(|&((x0, y0, _, _), _)| (y0, x0));
    done
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn region_of_inverts_region_rect() {
        for (w, h, r) in [
            (683, 384, (16, 16)),
            (10, 7, (3, 2)),
            (64, 64, (64, 64)),
            (5, 5, (1, 1)),
        ] {
            for j in 0..r.1 {
                for i in 0..r.0 {
                    let (x0, y0, x1, y1) = region_rect(w, h, r, i, j);
                    for y in y0..y1 {
                        for x in x0..x1 {
                            assert_eq!(
                                region_of(w, h, r, x, y),
                                (j * r.0 + i) as usize,
                                "{w}x{h} {r:?} ({x},{y})"
                            );
                        }
                    }
                }
            }
        }
    }
}

#[derive(Default)]
struct BlockScratch {
    order_px: Vec<usize>,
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
