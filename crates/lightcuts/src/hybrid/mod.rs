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
use crate::compensation::CompensationScratch;
use crate::cut::refine::{refine_seeded, CutContext, CutScratch, GoldenSequence, SeedPair};
use crate::error::{Error, Result};
use crate::gather::point::{emitted, points_for_pixel};
use crate::gather::{GatherPoint, GatherTree};
use crate::light_tree::LightTrees;
use crate::lights::{LightKind, LightSet};
use crate::math::{Rng, Vec3};
use crate::render::{lap, Assembly, PixelResult, RenderOutput, RenderParams, STREAM_GATHER_TREE};
use crate::scene::Scene;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::time::Instant;

pub use crate::method::{Coherence, Footprint, HybridParams, Regions};
use crate::regional::{adaptive_regions, grid_pass, region_rect, seed_at_root, Rect, Rendered};
pub use crate::regional::{RegionalCut, ADAPTIVE_GROWTH, ADAPTIVE_MIN_SIDE, AUTO_PIXEL_SIDE};

/// Largest block edge of the pixel phase, in pixels.
pub const BLOCK: u32 = 16;

/// What a hybrid render did (the paper's Table 4 columns). Per-pixel phases
/// run interleaved on every thread; their seconds are the phase's wall time
/// split in proportion to the thread time each took.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct HybridStats {
    /// Regions across and down (of the grid; (0, 0) for hierarchical regions).
    pub regions: (u32, u32),
    /// Number of regions (leaves of the hierarchy for hierarchical regions).
    pub region_count: u64,
    /// How the regional lights' shadow rays were traced.
    pub visibility: Option<Coherence>,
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

#[derive(Clone, Copy, Default)]
struct Times {
    gather: u64,
    recon: u64,
    vis: u64,
    refine: u64,
    rays: u64,
}

/// Render with Hybrid MDLC over the given lights and trees (`params.method`
/// is not looked at). `progress` is called with the number of pixels just
/// finished.
pub fn render(
    scene: &Scene,
    accel: &Accel,
    lights: &LightSet,
    trees: &LightTrees,
    params: &RenderParams,
    hybrid: &HybridParams,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<(RenderOutput, HybridStats)> {
    // The pixel phase reports cumulative counts; hand on the increments.
    let last = std::sync::atomic::AtomicU64::new(0);
    let incremental = |stage: &str, done: u64, _: u64| {
        if stage == "pixels" {
            let before = last.fetch_max(done, std::sync::atomic::Ordering::Relaxed);
            if done > before {
                progress(done - before);
            }
        }
    };
    render_with(
        scene,
        accel,
        lights,
        trees,
        params,
        hybrid,
        &crate::control::Control::progress_only(&incremental),
    )
}

/// [`render`] with progress (stages `"regional"`, then `"pixels"`) and cancellation.
pub(crate) fn render_with(
    scene: &Scene,
    accel: &Accel,
    lights: &LightSet,
    trees: &LightTrees,
    params: &RenderParams,
    hybrid: &HybridParams,
    ctl: &crate::control::Control,
) -> Result<(RenderOutput, HybridStats)> {
    params.validate()?;
    let (w, h) = (params.width, params.height);
    let (adaptive, (rx, ry)) = match hybrid.regions.grid(w, h) {
        Some(grid) => (false, grid),
        None => (true, (1, 1)),
    };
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
    let regions: Vec<(Rect, RegionalCut, Rendered)> = if adaptive {
        adaptive_regions(scene, accel, &ctx, params, &cut_params, ctl)
            .into_iter()
            .map(|(rect, cut)| (rect, cut, None))
            .collect()
    } else {
        // The reduced image: one MDLC pixel per region.
        grid_pass(scene, accel, &ctx, params, (rx, ry), hybrid.footprint, ctl)
            .into_iter()
            .enumerate()
            .map(|(r, (cut, rendered))| (region_rect(w, h, (rx, ry), r as u32 % rx, r as u32 / rx), cut, rendered))
            .collect()
    };
    ctl.check()?;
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
    let comp = crate::compensation::Compensator::new(scene, &ctx, params.clamp_compensation, params.seed, false);
    // The clamp's compensation, from the pixel's gather points in camera order
    // (the same correction as MDLC's for the pixel): those the block gathered,
    // or, for the pixel the regional pass rendered (`gathered` false: the
    // block skipped it), gathered here.
    let correct = |points: &mut Vec<GatherPoint>,
                   gathered: bool,
                   cs: &mut CompensationScratch,
                   (x, y): (u32, u32),
                   r: PixelResult| match &comp {
        Some(c) => {
            if !gathered {
                points_for_pixel(scene, accel, (x, y), &full, points);
            }
            r.with_correction(c.pixel(points, y as u64 * w as u64 + x as u64, cs))
        }
        None => r,
    };
    let coherent = hybrid.coherence == Coherence::Coherent;
    let pixel_count = ctl.stage("pixels", w as u64 * h as u64);
    let t_pixels = Instant::now();
    type BlockOut = (Vec<(u32, u32, PixelResult)>, Times);
    let out: Vec<BlockOut> = blocks
        .par_iter()
        .map_init(BlockScratch::default, |s, &(region, (x0, y0, x1, y1))| {
            if ctl.cancelled() {
                return (Vec::new(), Times::default());
            }
            let (cut, rendered) = (&regions[region].1, regions[region].2);
            // The block's pixel the regional pass rendered, if any (local index).
            let done = rendered
                .filter(|&(x, y, _)| (x0..x1).contains(&x) && (y0..y1).contains(&y))
                .map(|(x, y, _)| ((y - y0) * (x1 - x0) + (x - x0)) as usize);
            let mut times = Times::default();
            let mut clock = Instant::now();
            let n = ((x1 - x0) * (y1 - y0)) as usize;
            s.trees.resize_with(n, GatherTree::default);
            s.pixel_points.resize_with(n, Vec::new);
            s.draws.clear();
            s.emitted.clear();
            for (k, (x, y)) in (y0..y1).flat_map(|y| (x0..x1).map(move |x| (x, y))).enumerate() {
                let points = &mut s.pixel_points[k];
                if done == Some(k) {
                    // Rendered by the regional pass: nothing to gather again.
                    points.clear();
                } else {
                    points_for_pixel(scene, accel, (x, y), &full, points);
                }
                s.trees[k].build(points);
                s.emitted.push(emitted(points));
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
                    px.push((
                        x,
                        y,
                        correct(&mut s.pixel_points[k], false, &mut s.compensation, (x, y), out),
                    ));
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
                let r = PixelResult::of_cut(&res, cut_params.max_cut)
                    .with_emission(s.emitted[k], s.trees[k].points.len() as u32);
                px.push((
                    x,
                    y,
                    correct(&mut s.pixel_points[k], true, &mut s.compensation, (x, y), r),
                ));
            }
            times.refine += lap(&mut clock);
            pixel_count.add(n as u64);
            (px, times)
        })
        .collect();
    ctl.check()?;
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
        regions: if adaptive { (0, 0) } else { (rx, ry) },
        region_count: regions.len() as u64,
        visibility: Some(hybrid.coherence),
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

#[derive(Default)]
struct BlockScratch {
    compensation: CompensationScratch,
    order_px: Vec<usize>,
    /// Each pixel's gather points, in camera order.
    pixel_points: Vec<Vec<GatherPoint>>,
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
