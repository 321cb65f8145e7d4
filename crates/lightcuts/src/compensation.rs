//! Bias compensation for the VPL clamp (docs/algorithms.md §1a, after Kollig &
//! Keller 2004, "Illumination in the presence of weak singularities": the
//! correction term of their bounded estimator, and the bias compensation of
//! the many-light survey of Dachsbacher et al. 2014): the energy the clamp
//! removes, put back by a short path-traced correction at the gather points.
//!
//! The clamp replaces a VPL's `cos φ / d²` by `cos φ / max(d², c²)`, so a VPL
//! at distance `d` from the gather point `x` loses the share
//! [`weight`]`(d) = max(0, 1 − d²/c²)` of its unclamped contribution. Written as
//! an integral over the directions ω at `x`, the lost light is
//!
//! ```text
//!     L_lost(x) = ∫ f(x, ω) cos θ · weight(|x − y|) · L_vpl(y → x) dω,   y = the surface seen along ω
//! ```
//!
//! where `L_vpl(y → x)` is the light the VPLs at `y` stand for: `y`'s diffuse
//! reflection (`kd/π`) of the light arriving on `x`'s side, plus its diffuse
//! transmission (`kt/π`) of the light arriving on the far side (a VPL is left
//! only for those terms, `lights::particle`). Only `y` closer than `c`
//! matters, so each sample is a ray of length `c`:
//!
//! ```text
//! for each reflecting gather point x (strength S), n = ⌈samples / points⌉ times:
//!     ω ~ x's BSDF (diffuse, transmission, Phong, GGX lobe: one-sample mixture, pdf p;
//!         at the first level the pixel's paths share one jittered grid: [`CompensationParams::stratify`])
//!     y = first hit along ω within c, else nothing
//!     roulette: go on with probability w = weight(d), then count w as 1
//!     L(y) = y's diffuse terms lit by every light, all oriented ones clamped
//!            (VPLs and area-light samples): brute force for brute force
//!          + the same correction at y (one sample), up to max_depth levels
//!     add S · f cos θ / p · w · L(y) / n
//! otherwise (`joint`, the default) the hits y of all the pixel's paths, at
//! every level, each with its path's weight W = S/n · Π f cos θ / p · w in its
//! BSDF, form one gather tree, and one multidimensional cut of it against
//! the light trees (ε = error of the sum, at most max_cut pairs per hit)
//! gives Σ W · L_direct(y) (`joint` off: one cut per hit, at most max_cut nodes)
//! ```
//!
//! Kollig & Keller estimate `L(y)` with the clamped estimator and recurse into
//! the same correction at `y`; the recursion stops by itself (a level
//! continues only when its ray hits within `c`) and is cut at `max_depth`.
//! The estimate is unbiased up to that depth with respect to the unclamped VPL
//! sum in expectation over VPL sets, and it brings back no splotch: `y` is
//! lit by the whole light set, never by one VPL alone at a singular distance.
//! The correction is noise instead (⌈samples / points⌉ paths per gather
//! point); its
//! deviation is reported in docs/accuracy.md.
//!
//! Random numbers: stream `streams::CLAMP_COMPENSATION`, index = pixel, drawn in
//! gather-point order, so the correction depends on (seed, pixel) only.
//! Brute force, lightcuts, MDLC and hybrid MDLC compensate; Precomputed MDLC
//! does not (its cached cuts cannot hold a per-render stochastic term:
//! `precomputed` leaves its images uncompensated).

use crate::accel::offset_ray_origin;
use crate::cut::refine::{refine, CutContext, CutNode, CutScratch};
use crate::cut::CutParams;
use crate::gather::{GatherPoint, GatherTree};
use crate::lights::{Light, LightKind};
use crate::math::{luminance, sample_cosine_hemisphere, sample_phong_lobe, Frame, Rng, Vec2, Vec3};
use crate::scene::material::{Specular, SurfaceBsdf};
use crate::scene::microfacet::MicrofacetLobe;
use crate::scene::surface::SurfacePoint;
use crate::scene::Scene;
use crate::shade::{eval_mg, shadow_segment};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::f32::consts::PI;

/// Random-number stream of the correction (`Rng::new(seed, stream, pixel)`).
pub const STREAM: u64 = crate::streams::CLAMP_COMPENSATION;
/// Stream of the gather representatives of the joint cut ([`CompensationParams::joint`]).
pub const JOINT_STREAM: u64 = crate::streams::COMPENSATION_JOINT_CUT;

/// Settings of the clamp compensation (`RenderParams::clamp_compensation`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CompensationParams {
    /// Add the correction. Default true (off: `lightcuts render --no-clamp-compensation`).
    pub enabled: bool,
    /// Correction paths per pixel, shared out over its reflecting gather
    /// points (each gets ⌈samples / points⌉, at least 1). Default 12: two
    /// per gather point at the default 8 (with the roulette, cheaper and less
    /// noisy than the earlier 8 paths without it; docs/accuracy.md).
    pub samples: u32,
    /// Most levels of the recursion (1 = only at the gather points). Default 2.
    pub max_depth: u32,
    /// Relative error ε of the cut that lights a hit point (not brute force):
    /// the correction is a few percent of the image, so a loose cut's error
    /// is a small share of it. Default 0.1.
    pub error: f32,
    /// Largest cut that lights the hits (not brute force): with
    /// [`CompensationParams::joint`], the joint cut of a pixel's hits has at
    /// most `max_cut` pairs per hit; without it, each hit's own cut at most
    /// `max_cut` nodes. Default 30 (for the joint cut: kitchen correction
    /// noise 2.66% against 2.77% for per-hit cuts of 60, with 44% fewer
    /// instructions; per-hit cuts need about 60: their fixed representatives
    /// bias a smaller cut, 30 put back ~19% less in the kitchen).
    pub max_cut: u32,
    /// Light all of a pixel's hits (every path, every level) with one
    /// multidimensional cut over a gather tree of them, each hit weighted by
    /// its path (`f cos θ / p · w` along the path, in its BSDF; its
    /// luminance as the hit's strength), instead of a cut per hit (not
    /// brute force). The correction is their sum, which is what the one cut
    /// bounds; its threshold is `error` of that sum. Default true (the
    /// hits of a pixel lie within the clamp distance of its gather points,
    /// so one cut serves them all, as MDLC's serves a pixel's gather points).
    pub joint: bool,
    /// Russian roulette by the weight: a hit at weight `w` is lit with
    /// probability `w` and then counted with weight 1 (unbiased; hits the
    /// clamp barely touches are rarely lit). Default true.
    pub roulette: bool,
    /// Stratify the first bounce of a pixel's paths: the directions of all
    /// its paths (over all its gather points) come from the cells of one
    /// jittered grid over the square the BSDF samples are drawn from, each
    /// path's cell chosen at random (so every path on its own is still
    /// uniformly distributed and the estimate unbiased), instead of
    /// independent random numbers. Default true.
    pub stratify: bool,
    /// Light the hit points with every oriented light clamped, the direct
    /// ones (area-light samples) too. Default true: the VPLs a hit stands for
    /// carry the area light's bounded irradiance, not the `1/d²` singularity
    /// of one of its point samples (unclamped, those gave the kitchen's
    /// correction a heavy tail and 14% more than the clamp removed).
    pub clamp_direct: bool,
}

impl Default for CompensationParams {
    fn default() -> Self {
        CompensationParams {
            enabled: true,
            samples: 12,
            max_depth: 2,
            error: 0.1,
            max_cut: 30,
            joint: true,
            roulette: true,
            stratify: true,
            clamp_direct: true,
        }
    }
}

/// The share of a VPL's unclamped contribution that the clamp removes at
/// squared distance `d2` with squared clamp distance `c2`:
/// `1 − G_clamped/G = max(0, 1 − d²/c²)` (0 with the clamp off).
#[inline]
pub fn weight(d2: f32, c2: f32) -> f32 {
    if c2 <= 0.0 || d2 >= c2 {
        0.0
    } else {
        1.0 - d2.max(0.0) / c2
    }
}

/// Per-thread scratch of the correction.
#[derive(Default)]
pub struct CompensationScratch {
    tree: GatherTree,
    cut: CutScratch,
    /// The pixel's lit hits, each with its path's weight in its BSDF and
    /// strength, lit together by one cut ([`CompensationParams::joint`]).
    hits: Vec<GatherPoint>,
    /// The cells of the pixel's paths ([`Strata::draw`]).
    cells: Vec<u32>,
}

/// A jittered grid of `nx × ny` cells over the unit square, the smallest
/// near-square one with at least as many cells as a pixel has paths.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Strata {
    nx: u32,
    ny: u32,
}

impl Strata {
    /// The grid for `paths` paths, and in `cells` their cells: the first
    /// `paths` entries of a uniformly random permutation of all cells
    /// (a partial Fisher–Yates shuffle), so each path's cell is uniform over
    /// the grid and no two paths share one.
    fn draw(paths: u32, rng: &mut Rng, cells: &mut Vec<u32>) -> Strata {
        let nx = (paths as f32).sqrt().ceil().max(1.0) as u32;
        let ny = paths.div_ceil(nx).max(1);
        let m = nx * ny;
        cells.clear();
        cells.extend(0..m);
        for i in 0..paths {
            let j = i + ((rng.next_f32() * (m - i) as f32) as u32).min(m - i - 1);
            cells.swap(i as usize, j as usize);
        }
        Strata { nx, ny }
    }

    /// The point of cell `c` jittered by `(a, b)` in [0, 1)²: uniform over
    /// the cell, so over the square for a uniformly drawn cell.
    #[inline]
    fn point(self, c: u32, a: f32, b: f32) -> (f32, f32) {
        let (i, j) = (c % self.nx, c / self.nx);
        let u = ((i as f32 + a) / self.nx as f32).min(1.0 - f32::EPSILON / 2.0);
        let v = ((j as f32 + b) / self.ny as f32).min(1.0 - f32::EPSILON / 2.0);
        (u, v)
    }
}

/// What the correction added to one pixel.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Correction {
    /// Radiance added (already weighted by the gather points' strengths).
    pub radiance: Vec3,
    /// Rays traced: the correction paths' and the shadow rays lighting their hits.
    pub rays: u32,
}

/// The correction of one render: the scene, its lights and the settings.
pub struct Compensator<'a> {
    scene: &'a Scene,
    ctx: &'a CutContext<'a>,
    /// The context the hit points' cuts are refined over: `ctx` with every
    /// oriented node clamped (`None`: `ctx` itself).
    lookup: Option<CutContext<'a>>,
    params: CompensationParams,
    cut: CutParams,
    brute: bool,
    /// Light the pixel's hits with one joint cut: `params.joint`, not brute force.
    joint: bool,
    seed: u64,
    clamp: f32,
}

impl<'a> Compensator<'a> {
    /// The correction for a render with `params` (`brute`: light hit points
    /// by brute force), or `None` when it has nothing to do: turned off, the
    /// clamp off, or no VPL.
    pub fn new(
        scene: &'a Scene,
        ctx: &'a CutContext<'a>,
        params: CompensationParams,
        seed: u64,
        brute: bool,
    ) -> Option<Self> {
        let clamp = ctx.lights.clamp_distance;
        let has_vpl = ctx.lights.of(LightKind::Oriented).iter().any(|l| l.is_vpl);
        let idle = !params.enabled || params.samples == 0 || params.max_depth == 0;
        if idle || clamp.is_nan() || clamp <= 0.0 || !has_vpl {
            return None;
        }
        let direct = ctx.lights.of(LightKind::Oriented).iter().any(|l| !l.is_vpl);
        let lookup = (params.clamp_direct && direct && !brute).then(|| {
            // Every oriented node clamped as a VPL; mapped in parallel (a
            // render starts with this, 42 k nodes for 21 k lights).
            let nodes = LightKind::ALL.map(|kind| {
                let all = kind == LightKind::Oriented;
                ctx.nodes[kind as usize]
                    .par_iter()
                    .with_min_len(4096)
                    .map(|n| CutNode {
                        is_vpl: n.is_vpl || all,
                        clamped: n.clamped || all,
                        ..*n
                    })
                    .collect()
            });
            CutContext {
                accel: ctx.accel,
                lights: ctx.lights,
                trees: ctx.trees,
                clamp2: ctx.clamp2,
                nodes: std::borrow::Cow::Owned(nodes),
                record: None,
                roots: ctx.roots.clone(),
                unknown_boxes: ctx.unknown_boxes.clone(),
                shadow: ctx.shadow,
                members_from: ctx.members_from,
                member_leaves: ctx.member_leaves.clone(),
            }
        });
        Some(Compensator {
            scene,
            ctx,
            lookup,
            params,
            cut: CutParams {
                error: params.error,
                max_cut: params.max_cut.max(1),
                ..CutParams::default()
            },
            brute,
            joint: params.joint && !brute,
            seed,
            clamp,
        })
    }

    /// The correction of pixel `pixel` (its index `y·width + x`, naming its
    /// random numbers) with gather points `points`.
    pub fn pixel(&self, points: &[GatherPoint], pixel: u64, scratch: &mut CompensationScratch) -> Correction {
        let mut out = Correction::default();
        let count = points.iter().filter(|p| p.reflects()).count() as u32;
        if count == 0 {
            return out;
        }
        let n = self.params.samples.div_ceil(count).max(1);
        let mut rng = Rng::new(self.seed, STREAM, pixel);
        let grid = if self.params.stratify {
            Some(Strata::draw(n * count, &mut rng, &mut scratch.cells))
        } else {
            None
        };
        scratch.hits.clear();
        let mut k = 0;
        for gp in points.iter().filter(|p| p.reflects()) {
            let mut sum = Vec3::ZERO;
            let share = Vec3::splat(gp.strength / n as f32);
            for _ in 0..n {
                let cell = grid.map(|g| (g, scratch.cells[k]));
                k += 1;
                sum += self.sample(gp, 1, cell, &mut rng, scratch, &mut out.rays, share);
            }
            out.radiance += sum * share;
        }
        if self.joint && !scratch.hits.is_empty() {
            let CompensationScratch { tree, cut, hits, .. } = scratch;
            tree.build(hits);
            let params = CutParams {
                max_cut: self.cut.max_cut.saturating_mul(hits.len() as u32),
                ..self.cut
            };
            let c = refine(
                self.lookup.as_ref().unwrap_or(self.ctx),
                tree,
                &params,
                cut,
                &mut Rng::new(self.seed, JOINT_STREAM, pixel),
            );
            out.rays += c.shadow_rays;
            out.radiance += c.radiance;
        }
        out
    }

    /// One correction path from `gp` at recursion level `depth` (1 = a gather point).
    /// `cell`: the path's cell of the pixel's strata (the first bounce only).
    /// `upstream`: the path's weight before this bounce (from the pixel):
    /// with [`CompensationParams::joint`] the hits go into `scratch.hits`
    /// with it and this returns only what is lit here (nothing).
    #[allow(clippy::too_many_arguments)]
    fn sample(
        &self,
        gp: &GatherPoint,
        depth: u32,
        cell: Option<(Strata, u32)>,
        rng: &mut Rng,
        scratch: &mut CompensationScratch,
        rays: &mut u32,
        upstream: Vec3,
    ) -> Vec3 {
        let mut u = [rng.next_f32(), rng.next_f32(), rng.next_f32()];
        if let Some((g, c)) = cell {
            (u[1], u[2]) = g.point(c, u[1], u[2]);
        }
        let Some((wi, f_over_p)) = sample_bsdf(&gp.bsdf, gp.ns, gp.wo, gp.refl, u) else {
            return Vec3::ZERO;
        };
        // The ray must leave on the side the sample is for (shading and
        // geometric normals can disagree).
        let front = wi.dot(gp.ns) > 0.0;
        if (wi.dot(gp.ng) > 0.0) != front {
            return Vec3::ZERO;
        }
        let n = if front { gp.ng } else { -gp.ng };
        let origin = offset_ray_origin(gp.position, n);
        *rays += 1;
        let Some(hit) = self.ctx.accel.intersect(origin, wi, 0.0, self.clamp) else {
            return Vec3::ZERO;
        };
        let sp = SurfacePoint::from_hit(self.scene, &hit);
        let mut w = weight((sp.position - gp.position).length_squared(), self.clamp * self.clamp);
        if w <= 0.0 || self.scene.materials[sp.material as usize].specular_kind != Specular::None {
            return Vec3::ZERO;
        }
        if self.params.roulette {
            if rng.next_f32() >= w {
                return Vec3::ZERO;
            }
            w = 1.0;
        }
        // Only the diffuse terms: VPLs stand for nothing else (no Phong, no
        // GGX lobe; a hit on a rough metal, which holds no VPL, adds nothing).
        let full = sp.bsdf(self.scene);
        let bsdf = SurfaceBsdf {
            ks: Vec3::ZERO,
            mf: MicrofacetLobe::NONE,
            ..full
        };
        if !bsdf.scatters() {
            return Vec3::ZERO;
        }
        let wo = -wi;
        let (ng, ns) = if sp.ng.dot(wo) < 0.0 {
            (-sp.ng, -sp.ns)
        } else {
            (sp.ng, sp.ns)
        };
        let y = GatherPoint {
            position: sp.position,
            ng,
            ns,
            wo,
            refl: (2.0 * ns.dot(wo) * ns - wo).normalize_or_zero(),
            bsdf,
            strength: 1.0,
            emitted: Vec3::ZERO,
        };
        let here = upstream * f_over_p * w;
        let mut l = if self.joint {
            let lum = luminance(here);
            if lum > 0.0 {
                let mut hit = y;
                hit.bsdf.scale(here / lum);
                hit.strength = lum;
                scratch.hits.push(hit);
            }
            Vec3::ZERO
        } else {
            self.light_at(&y, scratch, rays)
        };
        if depth < self.params.max_depth {
            l += self.sample(&y, depth + 1, None, rng, scratch, rays, here);
        }
        f_over_p * w * l
    }

    /// The light `clamped` evaluates at a hit point: oriented lights clamped
    /// like VPLs when `clamp_direct` is set.
    #[inline]
    fn hit_light(&self, l: &Light, kind: LightKind) -> Light {
        Light {
            is_vpl: l.is_vpl || (self.params.clamp_direct && kind == LightKind::Oriented),
            ..*l
        }
    }

    /// Reflected radiance at `y` (strength 1) from every light, VPLs clamped.
    fn light_at(&self, y: &GatherPoint, scratch: &mut CompensationScratch, rays: &mut u32) -> Vec3 {
        if self.brute {
            let mut sum = Vec3::ZERO;
            for kind in LightKind::ALL {
                for l in self.ctx.lights.of(kind) {
                    let clamped = self.hit_light(l, kind);
                    let (mg, _) = eval_mg(y.position, y.ns, y.wo, &y.bsdf, &clamped, kind, self.ctx.clamp2);
                    if mg == Vec3::ZERO {
                        continue;
                    }
                    *rays += 1;
                    if !self.ctx.occluded(&shadow_segment(y.position, y.ng, l, kind)) {
                        sum += mg * l.intensity;
                    }
                }
            }
            sum
        } else {
            scratch.tree.single(y);
            // A single-point tree draws no representatives: a fixed generator
            // keeps `rng`'s sequence (the paths) the same as brute force's.
            let c = refine(
                self.lookup.as_ref().unwrap_or(self.ctx),
                &scratch.tree,
                &self.cut,
                &mut scratch.cut,
                &mut Rng::new(0, STREAM, 0),
            );
            *rays += c.shadow_rays;
            c.radiance
        }
    }
}

/// Sample a direction from `bsdf` at a point with shading normal `ns`, view
/// direction `wo` and mirror direction `refl`, from the one-sample mixture of
/// its diffuse (cosine about `ns`), transmission (cosine about `−ns`), Phong
/// (about `refl`) and GGX (visible normals) terms chosen in proportion to
/// their luminances (the GGX lobe's: its Fresnel term at `wo`).
/// Returns the direction and `f·|cos θ| / pdf` with the mixture's pdf.
fn sample_bsdf(bsdf: &SurfaceBsdf, ns: Vec3, wo: Vec3, refl: Vec3, u: [f32; 3]) -> Option<(Vec3, Vec3)> {
    let glossy = bsdf.ks.max_element() > 0.0 && refl != Vec3::ZERO;
    let (ld, lt) = (luminance(bsdf.kd).max(0.0), luminance(bsdf.kt).max(0.0));
    let lg = if glossy { luminance(bsdf.ks).max(0.0) } else { 0.0 };
    let lm = luminance(bsdf.mf.albedo_hint(ns, wo)).max(0.0);
    let total = ld + lt + lg + lm;
    if total.is_nan() || total <= 0.0 {
        return None;
    }
    let (pd, pt, pg, pm) = (ld / total, lt / total, lg / total, lm / total);
    let uv = Vec2::new(u[1], u[2]);
    let wi = if u[0] < pd {
        Frame::from_z(ns).to_world(sample_cosine_hemisphere(uv))
    } else if u[0] < pd + pt {
        Frame::from_z(-ns).to_world(sample_cosine_hemisphere(uv))
    } else if u[0] < pd + pt + pg {
        Frame::from_z(refl).to_world(sample_phong_lobe(uv, bsdf.exponent))
    } else {
        bsdf.mf.sample(ns, wo, uv)?.0
    };
    let cos = ns.dot(wi);
    let mut pdf = pd * cos.max(0.0) / PI + pt * (-cos).max(0.0) / PI;
    if pg > 0.0 {
        let c = refl.dot(wi);
        if c > 0.0 {
            pdf += pg * (bsdf.exponent + 1.0) * (0.5 / PI) * c.powf(bsdf.exponent);
        }
    }
    if pm > 0.0 {
        pdf += pm * bsdf.mf.pdf(ns, wo, wi);
    }
    if pdf.is_nan() || pdf <= 0.0 {
        return None;
    }
    let m = bsdf.eval_m(ns, wo, wi);
    if m.max_element() > 0.0 {
        Some((wi, m / pdf))
    } else {
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn weight_is_the_share_the_clamp_removes() {
        assert_eq!(weight(0.0, 4.0), 1.0);
        assert_eq!(weight(4.0, 4.0), 0.0);
        assert_eq!(weight(9.0, 4.0), 0.0);
        assert_eq!(weight(1.0, 0.0), 0.0, "clamp off: nothing removed");
        assert!((weight(1.0, 4.0) - 0.75).abs() < 1e-6);
        // Against the clamp itself: 1 − clamped/unclamped of a VPL's M·G.
        let bsdf = SurfaceBsdf::reflective(Vec3::splat(0.5), Vec3::splat(0.3), 20.0);
        let (p, n) = (Vec3::ZERO, Vec3::Z);
        let wo = Vec3::new(0.3, 0.1, 1.0).normalize();
        let c2 = 0.25f32;
        let mut rng = Rng::new(7, 0, 0);
        for _ in 0..1000 {
            let pos = Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, rng.next_f32() * 0.8 + 0.01);
            let l = Light::oriented(pos, Vec3::new(0.1, 0.2, -1.0).normalize(), Vec3::ONE, true);
            let (mg, mgu) = eval_mg(p, n, wo, &bsdf, &l, LightKind::Oriented, c2);
            if mgu.x <= 0.0 {
                continue;
            }
            let share = 1.0 - mg.x / mgu.x;
            let w = weight(pos.length_squared(), c2);
            assert!((share - w).abs() < 1e-4, "at {pos}: clamp removed {share}, weight {w}");
        }
    }

    #[test]
    fn strata_give_each_path_its_own_uniformly_drawn_cell() {
        let mut rng = Rng::new(11, 0, 0);
        let mut cells = Vec::new();
        for paths in [1u32, 2, 3, 5, 8, 12, 16, 17, 40] {
            let g = Strata::draw(paths, &mut rng, &mut cells);
            let m = g.nx * g.ny;
            assert!(m >= paths && m < paths + g.nx, "{paths} paths: grid {g:?}");
            let mut seen = vec![false; m as usize];
            for &c in &cells[..paths as usize] {
                assert!(
                    c < m && !seen[c as usize],
                    "{paths} paths: cell {c} twice or out of the grid"
                );
                seen[c as usize] = true;
                let (u, v) = g.point(c, 0.999_999, 0.0);
                let (i, j) = (c % g.nx, c / g.nx);
                assert!(u < 1.0 && v < 1.0);
                assert!(
                    (u * g.nx as f32) as u32 == i && (v * g.ny as f32) as u32 == j,
                    "point outside its cell"
                );
            }
        }
        // Each path's cell is uniform over the grid (what keeps the estimate
        // unbiased): 12 paths on a 4 x 3 grid, the first and the last path's
        // cells counted over many pixels.
        let trials = 60_000;
        let mut first = [0u32; 12];
        let mut last = [0u32; 12];
        for _ in 0..trials {
            Strata::draw(11, &mut rng, &mut cells);
            first[cells[0] as usize] += 1;
            last[cells[10] as usize] += 1;
        }
        let expect = trials as f32 / 12.0;
        for c in 0..12 {
            for (name, h) in [("first", &first), ("last", &last)] {
                let dev = (h[c] as f32 - expect).abs() / expect;
                assert!(
                    dev < 0.05,
                    "{name} path: cell {c} drawn {} times, expected {expect}",
                    h[c]
                );
            }
        }
    }

    #[test]
    fn mixture_sampling_estimates_the_albedo() {
        // E[f cos / pdf] over the mixture = ∫ f cos = kd + kt + ks·(lobe part above the horizon).
        let bsdf = SurfaceBsdf {
            kd: Vec3::splat(0.4),
            ks: Vec3::splat(0.2),
            exponent: 10.0,
            kt: Vec3::splat(0.1),
            ..SurfaceBsdf::reflective(Vec3::ZERO, Vec3::ZERO, 0.0)
        };
        let ns = Vec3::Z;
        let wo = Vec3::Z;
        let refl = Vec3::Z;
        let mut rng = Rng::new(3, 0, 0);
        let n = 200_000;
        let mut sum = Vec3::ZERO;
        for _ in 0..n {
            let u = [rng.next_f32(), rng.next_f32(), rng.next_f32()];
            if let Some((_, w)) = sample_bsdf(&bsdf, ns, wo, refl, u) {
                sum += w;
            }
        }
        let mean = sum.x / n as f32;
        // Phong lobe about the normal: ∫ (n+2)/(2π) cos^n cos dω = 1.
        let exact = 0.4 + 0.1 + 0.2;
        assert!((mean - exact).abs() < 0.01, "mean {mean}, exact {exact}");
    }
}
