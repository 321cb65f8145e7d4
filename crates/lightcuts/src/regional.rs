//! Regional cuts (Condon, Walter & Bala §4; algorithms.md §6), shared by
//! Hybrid MDLC, which refines every pixel from its region's cut, and
//! Precomputed MDLC, which seeds the pixels it cuts from scratch with them.
//!
//! ```text
//! grid:     one MDLC pixel per region (the reduced image's pixel, or the
//!           region's central pixel — Footprint), its multidimensional cut
//!           turned into a cut of the light trees (light_cut_of)
//! adaptive: the whole image first; a region's quadrants are cut seeded with
//!           the region's cut, and split again while their cuts grow
//! a pixel:  refine_from_regional — the regional lights evaluated at the
//!           pixel's gather root, then MDLC refinement
//! ```

use crate::accel::{Accel, Segment};
use crate::control::Control;
use crate::cut::refine::{refine, refine_seeded, CutContext, CutScratch, GoldenSequence, SeedPair};
use crate::cut::CutParams;
use crate::gather::point::{emitted, points_for_pixel, PixelSampling};
use crate::gather::{GatherPoint, GatherTree};
use crate::light_tree::NodeId;
use crate::lights::LightKind;
use crate::math::Rng;
use crate::method::Footprint;
use crate::render::{PixelResult, RenderParams, STREAM_GATHER_TREE};
use crate::scene::Scene;
use rayon::prelude::*;

/// Random stream of the regional pass's pixel samples (apart from the image's).
pub(crate) const STREAM_REGIONAL: u64 = crate::streams::REGIONAL_SEED;

/// Longest region side, in pixels, that [`crate::method::Footprint::Auto`] samples at the
/// central pixel (measured: `Pixel` won at regions of 171×96 and 128² px and
/// lost at 342×192 and 256², on the kitchen and the Cornell box).
pub const AUTO_PIXEL_SIDE: u32 = 192;

/// A region is split when a quadrant's cut, seeded with the region's, grows
/// by more than this share of the region's cut size: the region's cut does not
/// fit the quadrant.
pub const ADAPTIVE_GROWTH: f32 = 0.1;
/// Smallest region side of hierarchical regions, in pixels.
pub const ADAPTIVE_MIN_SIDE: u32 = 4;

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
pub(crate) fn region_rect(w: u32, h: u32, (rx, ry): (u32, u32), i: u32, j: u32) -> (u32, u32, u32, u32) {
    let (x0, x1) = (i * w / rx, (i + 1) * w / rx);
    let (y0, y1) = (j * h / ry, (j + 1) * h / ry);
    (x0, y0, x1, y1)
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
    grid_pass(scene, accel, ctx, params, regions, footprint, &Control::none())
        .into_iter()
        .map(|(cut, _)| cut)
        .collect()
}

/// A pixel rectangle `(x0, y0, x1, y1)`, end exclusive.
pub(crate) type Rect = (u32, u32, u32, u32);

/// A pixel the regional pass rendered in full (a region's central pixel):
/// the pixel phase keeps its result.
pub(crate) type Rendered = Option<(u32, u32, PixelResult)>;

/// [`grid_cuts`], and with [`Footprint::Pixel`] each region's central pixel
/// rendered: its MDLC cut is the one the image's MDLC would make (the same
/// gather points and random streams), so its result is final.
pub(crate) fn grid_pass(
    scene: &Scene,
    accel: &Accel,
    ctx: &CutContext,
    params: &RenderParams,
    (rx, ry): (u32, u32),
    footprint: Footprint,
    ctl: &Control,
) -> Vec<(RegionalCut, Rendered)> {
    let done = ctl.stage("regional", rx as u64 * ry as u64);
    let cut_params = params.cut_params();
    let reduced = reduced_sampling(params, (rx, ry));
    let full = params.sampling();
    (0..rx * ry)
        .into_par_iter()
        .map_init(
            || (Vec::<GatherPoint>::new(), GatherTree::default(), CutScratch::default()),
            |(points, gt, scratch), r| {
                if ctl.cancelled() {
                    // The caller checks the token before using any cut.
                    return (Vec::new(), None);
                }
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
                done.add(1);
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
pub(crate) fn seed_at_root(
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
pub(crate) fn adaptive_regions(
    scene: &Scene,
    accel: &Accel,
    ctx: &CutContext,
    params: &RenderParams,
    cut_params: &CutParams,
    ctl: &Control,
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
    while !level.is_empty() && !ctl.cancelled() {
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
