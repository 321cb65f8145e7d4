//! Render drivers: one per [`Method`], each reading like its algorithm box.
//!
//! ```text
//! for each pixel (rows in parallel, RNG seeded by (seed, pixel)):
//!     gather points  = gather::point::points_for_pixel(...)        // K camera samples
//!     brute:     Σ_gather Σ_lights S·I·M·G·V                        // the reference
//!     lightcuts: Σ_gather cut::refine(single-point gather tree)     // one cut per gather point
//!     mdlc:      cut::refine(GatherTree::build(gather points))      // one product cut per pixel
//!     pixel      = that + Σ_gather S·Le (emitters seen directly)
//! ```
//!
//! The image depends only on the inputs and the seed, never on the number of
//! threads: every pixel's random numbers come from its own generator.

pub mod brute;

use crate::accel::{Accel, Segment};
use crate::control::Control;
use crate::cut::refine::{refine, CutContext, CutResult, CutScratch};
use crate::cut::CutParams;
use crate::error::{Error, Result};
use crate::gather::point::{emitted, points_for_pixel, PixelSampling};
use crate::gather::{GatherPoint, GatherTree};
use crate::image::Image;
use crate::light_tree::LightTrees;
use crate::lights::LightSet;
use crate::math::{luminance, Rng, Vec3};
use crate::scene::Scene;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Mutex;

/// Random-number stream of the pairs' gather representatives.
pub(crate) const STREAM_GATHER_TREE: u64 = crate::streams::GATHER_TREE;

pub use crate::method::Method;

/// Render settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RenderParams {
    /// Method: which driver renders, and its own settings. Default MDLC.
    /// [`render`] renders brute force, lightcuts and MDLC; hybrid and
    /// Precomputed MDLC have their drivers (`hybrid::render`,
    /// `precomputed::render`), and [`crate::session::Session`] picks the driver
    /// from the method.
    pub method: Method,
    /// Image width in pixels. Default 512.
    pub width: u32,
    /// Image height in pixels. Default 512.
    pub height: u32,
    /// Gather points per pixel. Default 8.
    pub spp: u32,
    /// Relative error threshold ε. Default 0.02.
    pub error: f32,
    /// Maximum cut size. Default 1000.
    pub max_cut: u32,
    /// Random seed. Default 1.
    pub seed: u64,
    /// Most specular bounces (mirrors, glass) a camera path follows before it
    /// must reach a surface that can gather. Default 8.
    pub specular_depth: u32,
    /// Glossy lobes with a Phong exponent at least this large are followed by
    /// camera paths instead of gathered (`gather::point::GLOSSY_FOLLOW_EXPONENT`,
    /// 100); `f32::INFINITY` gathers every lobe.
    pub glossy_follow: f32,
    /// The VPL clamp's bias compensation (`compensation`): on by default;
    /// brute force, lightcuts, MDLC and hybrid MDLC add it, Precomputed MDLC
    /// does not.
    #[serde(default)]
    pub clamp_compensation: crate::compensation::CompensationParams,
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams {
            method: Method::Mdlc,
            width: 512,
            height: 512,
            spp: 8,
            error: 0.02,
            max_cut: 1000,
            seed: 1,
            specular_depth: 8,
            glossy_follow: crate::gather::point::GLOSSY_FOLLOW_EXPONENT,
            clamp_compensation: crate::compensation::CompensationParams::default(),
        }
    }
}

impl RenderParams {
    /// Check ranges: positive sizes and spp, ε in (0, 1), max_cut ≥ 1.
    pub fn validate(&self) -> Result<()> {
        if self.width == 0 || self.height == 0 {
            return Err(Error::InvalidParam(format!(
                "image size must be positive (got {}x{})",
                self.width, self.height
            )));
        }
        if self.spp == 0 {
            return Err(Error::InvalidParam("spp must be positive".into()));
        }
        if !(self.error > 0.0 && self.error < 1.0) {
            return Err(Error::InvalidParam(format!(
                "error must be in (0, 1) (got {})",
                self.error
            )));
        }
        if self.max_cut == 0 {
            return Err(Error::InvalidParam("max-cut must be at least 1".into()));
        }
        Ok(())
    }
}

impl RenderParams {
    /// The cut settings (ε and the largest cut).
    pub fn cut_params(&self) -> CutParams {
        CutParams {
            error: self.error,
            max_cut: self.max_cut,
            ..CutParams::default()
        }
    }
    /// How the image's pixels are sampled (a reduced image changes the size and seed).
    pub fn sampling(&self) -> PixelSampling {
        PixelSampling {
            width: self.width,
            height: self.height,
            spp: self.spp,
            seed: self.seed,
            specular_depth: self.specular_depth,
            glossy_follow: self.glossy_follow,
        }
    }
}

/// Nanoseconds since `*t`, and `*t` set to now: the per-phase thread-time
/// counters of the hybrid and precomputed drivers.
#[inline]
pub(crate) fn lap(t: &mut std::time::Instant) -> u64 {
    let now = std::time::Instant::now();
    let ns = (now - *t).as_nanos() as u64;
    *t = now;
    ns
}

/// Counters of one render.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RenderStats {
    /// Shadow rays traced.
    pub shadow_rays: u64,
    /// Camera rays traced.
    pub camera_rays: u64,
    /// Gather points that hit a reflecting surface.
    pub gather_points: u64,
    /// Mean cut size per pixel (pairs for MDLC; summed over a pixel's gather
    /// points for lightcuts; lights × gather points for brute force).
    pub cut_mean: f64,
    /// Largest cut size of any pixel.
    pub cut_max: u64,
    /// Pixels whose cut stopped at `max_cut` pairs (lightcuts: gather points).
    pub cut_capped: u64,
    /// Share of the image's luminance (direct, indirect and emitted, summed over all pixels)
    /// that the VPL clamp removed and its compensation did not put back:
    /// 1 − (clamped + compensation) / unclamped.
    pub clamp_removed_fraction: f64,
    /// Share of the unclamped luminance the clamp's compensation put back
    /// (`compensation`; 0 with it off): the clamp removed
    /// `clamp_removed_fraction + clamp_compensated_fraction`.
    #[serde(default)]
    pub clamp_compensated_fraction: f64,
}

/// What a render returns.
#[derive(Clone, Debug)]
pub struct RenderOutput {
    /// The image.
    pub image: Image,
    /// Cut size per pixel.
    pub cut_size: Vec<f32>,
    /// Counters.
    pub stats: RenderStats,
}

/// Result of shading one pixel (every method's).
#[derive(Clone, Copy, Debug, Default)]
pub(crate) struct PixelResult {
    /// Radiance, emission included.
    pub(crate) radiance: Vec3,
    /// The same without the VPL clamp.
    pub(crate) unclamped: Vec3,
    /// The clamp's compensation (included in `radiance`).
    pub(crate) compensated: Vec3,
    /// Cut size.
    pub(crate) cut: u32,
    /// Shadow rays traced.
    pub(crate) rays: u32,
    /// Gather points (those that reflect).
    pub(crate) gather: u32,
    /// Cuts that reached the size limit.
    pub(crate) capped: u32,
}

impl PixelResult {
    /// The pixel one cut shaded (`max_cut`: the cut size limit), before emission.
    pub(crate) fn of_cut(c: &CutResult, max_cut: u32) -> Self {
        PixelResult {
            radiance: c.radiance,
            unclamped: c.radiance_unclamped,
            compensated: Vec3::ZERO,
            cut: c.cut_size,
            rays: c.shadow_rays,
            gather: 0,
            capped: (c.cut_size >= max_cut) as u32,
        }
    }

    /// Add the light the camera paths saw directly, and set the gather-point count.
    pub(crate) fn with_emission(mut self, emitted: Vec3, gather: u32) -> Self {
        self.radiance += emitted;
        self.unclamped += emitted;
        self.gather = gather;
        self
    }

    /// Add the clamp's compensation (`compensation`).
    pub(crate) fn with_correction(mut self, c: crate::compensation::Correction) -> Self {
        self.radiance += c.radiance;
        self.compensated += c.radiance;
        self.rays += c.rays;
        self
    }
}

/// The image and counters of a render, assembled from its pixels' results.
/// Sums run in the order pixels are added, so a fixed order gives the same
/// counters at any thread count.
pub(crate) struct Assembly {
    width: u32,
    height: u32,
    pixels: Vec<Vec3>,
    cut_size: Vec<f32>,
    stats: RenderStats,
    cut_sum: u64,
    clamped: f64,
    unclamped: f64,
    compensated: f64,
}

impl Assembly {
    /// An empty `w × h` image rendered at `spp` camera samples per pixel.
    pub(crate) fn new(w: u32, h: u32, spp: u32) -> Self {
        Assembly {
            width: w,
            height: h,
            pixels: vec![Vec3::ZERO; (w * h) as usize],
            cut_size: vec![0.0; (w * h) as usize],
            stats: RenderStats {
                camera_rays: w as u64 * h as u64 * spp as u64,
                ..Default::default()
            },
            cut_sum: 0,
            clamped: 0.0,
            unclamped: 0.0,
            compensated: 0.0,
        }
    }

    /// Pixel `(x, y)`'s result.
    pub(crate) fn set(&mut self, x: u32, y: u32, r: &PixelResult) {
        let idx = (y * self.width + x) as usize;
        self.pixels[idx] = r.radiance;
        self.cut_size[idx] = r.cut as f32;
        self.cut_sum += r.cut as u64;
        self.stats.cut_max = self.stats.cut_max.max(r.cut as u64);
        self.stats.shadow_rays += r.rays as u64;
        self.stats.gather_points += r.gather as u64;
        self.stats.cut_capped += r.capped as u64;
        self.clamped += luminance(r.radiance) as f64;
        self.unclamped += luminance(r.unclamped) as f64;
        self.compensated += luminance(r.compensated) as f64;
    }

    /// The image, its cut sizes and counters (mean cut, clamped energy).
    pub(crate) fn finish(mut self) -> RenderOutput {
        let (w, h) = (self.width, self.height);
        self.stats.cut_mean = self.cut_sum as f64 / (w as f64 * h as f64);
        self.stats.clamp_removed_fraction = if self.unclamped > 0.0 {
            ((self.unclamped - self.clamped) / self.unclamped).max(0.0)
        } else {
            0.0
        };
        self.stats.clamp_compensated_fraction = if self.unclamped > 0.0 {
            self.compensated / self.unclamped
        } else {
            0.0
        };
        RenderOutput {
            image: Image {
                width: w,
                height: h,
                pixels: self.pixels,
            },
            cut_size: self.cut_size,
            stats: self.stats,
        }
    }
}

#[derive(Default)]
struct Scratch {
    points: Vec<GatherPoint>,
    tree: GatherTree,
    cut: CutScratch,
    compensation: crate::compensation::CompensationScratch,
}

/// Render an image with brute force, lightcuts or MDLC (`params.method`).
/// `progress` is called with the number of pixels just finished.
pub fn render(
    scene: &Scene,
    accel: &Accel,
    lights: &LightSet,
    trees: &LightTrees,
    params: &RenderParams,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<RenderOutput> {
    let last = std::sync::atomic::AtomicU64::new(0);
    let report = |_: &str, done: u64, _: u64| {
        let before = last.fetch_max(done, std::sync::atomic::Ordering::Relaxed);
        if done > before {
            progress(done - before);
        }
    };
    render_with(
        scene,
        accel,
        lights,
        trees,
        params,
        &Control::progress_only(&report),
        None,
    )
}

/// Render as [`render`] does and also return every shadow segment it traced
/// (in no particular order): the rays of a real render, for measuring the
/// ray tracer alone on the same work (`lightcuts bench`).
pub fn render_recording_rays(
    scene: &Scene,
    accel: &Accel,
    lights: &LightSet,
    trees: &LightTrees,
    params: &RenderParams,
) -> Result<(RenderOutput, Vec<Segment>)> {
    let rec = Mutex::new(Vec::new());
    let out = render_with(scene, accel, lights, trees, params, &Control::none(), Some(&rec))?;
    Ok((out, rec.into_inner().unwrap_or_default()))
}

/// [`render`] with a progress callback (stage `"pixels"`) and cancellation,
/// and optionally recording the shadow segments.
pub(crate) fn render_with(
    scene: &Scene,
    accel: &Accel,
    lights: &LightSet,
    trees: &LightTrees,
    params: &RenderParams,
    ctl: &Control,
    record: Option<&Mutex<Vec<Segment>>>,
) -> Result<RenderOutput> {
    if matches!(params.method, Method::Hybrid(_) | Method::Pmdlc(_)) {
        return Err(Error::InvalidParam(format!(
            "render::render shades brute force, lightcuts and mdlc, not {} (use the session, or hybrid::render / precomputed::render)",
            params.method
        )));
    }
    params.validate()?;
    let (w, h) = (params.width, params.height);
    let mut ctx = CutContext::new(accel, lights, trees);
    ctx.record = record;
    let cut_params = params.cut_params();
    let sampling = params.sampling();
    let brute = params.method == Method::Brute;
    let comp = crate::compensation::Compensator::new(scene, &ctx, params.clamp_compensation, params.seed, brute);

    let pixels = ctl.stage("pixels", w as u64 * h as u64);
    let rows: Vec<Vec<PixelResult>> = (0..h)
        .into_par_iter()
        .map_init(Scratch::default, |s, y| {
            let row = (0..w)
                .map(|x| {
                    if ctl.cancelled() {
                        return PixelResult::default();
                    }
                    let pixel = y as u64 * w as u64 + x as u64;
                    points_for_pixel(scene, accel, (x, y), &sampling, &mut s.points);
                    let r = match params.method {
                        Method::Brute => brute::shade_pixel(&ctx, &s.points),
                        Method::Lightcuts => {
                            let mut acc = PixelResult::default();
                            let mut rng = Rng::new(params.seed, STREAM_GATHER_TREE, pixel);
                            for p in &s.points {
                                s.tree.single(p);
                                let c = refine(&ctx, &s.tree, &cut_params, &mut s.cut, &mut rng);
                                acc.radiance += c.radiance;
                                acc.unclamped += c.radiance_unclamped;
                                acc.cut += c.cut_size;
                                acc.rays += c.shadow_rays;
                                acc.capped += (c.cut_size >= cut_params.max_cut) as u32;
                            }
                            acc
                        }
                        Method::Mdlc | Method::Hybrid(_) | Method::Pmdlc(_) => {
                            let mut rng = Rng::new(params.seed, STREAM_GATHER_TREE, pixel);
                            s.tree.build(&s.points);
                            let c = refine(&ctx, &s.tree, &cut_params, &mut s.cut, &mut rng);
                            PixelResult::of_cut(&c, cut_params.max_cut)
                        }
                    };
                    let r = match &comp {
                        Some(c) => r.with_correction(c.pixel(&s.points, pixel, &mut s.compensation)),
                        None => r,
                    };
                    let gather = s.points.iter().filter(|p| p.reflects()).count() as u32;
                    r.with_emission(emitted(&s.points), gather)
                })
                .collect();
            pixels.add(w as u64);
            row
        })
        .collect();
    ctl.check()?;

    // Assemble the image and the counters (in pixel order: deterministic sums).
    let mut out = Assembly::new(w, h, params.spp);
    for (y, row) in rows.iter().enumerate() {
        for (x, r) in row.iter().enumerate() {
            out.set(x as u32, y as u32, r);
        }
    }
    Ok(out.finish())
}
