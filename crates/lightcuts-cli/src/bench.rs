//! `lightcuts bench`: the benchmark of the README's performance section, in one
//! run so that every ratio compares numbers measured side by side on the same
//! (shared, noisy) machine. Times are medians of `--repeat` runs.
//!
//! What it measures on the built-in Cornell box (20,000 VPLs + the area light):
//! lightcuts at 1 gather point and MDLC at 8 at `--size`; both again at
//! `--brute-size` next to brute force with the same lights and gather points
//! (speedup); the light-tree build for `--tree-lights` random lights; and the
//! shadow rays of a real render traced alone, one by one and as one Embree
//! stream, against the render's own ray count and time (share of render time
//! spent tracing).

use anyhow::Result;
use clap::Args;
use lightcuts::control::CancelToken;
use lightcuts::light_tree::{LightTree, TreeParams};
use lightcuts::lights::{Light, LightKind};
use lightcuts::math::{Rng, Vec3};
use lightcuts::render::{render_recording_rays, Method};
use lightcuts::scene::cornell::cornell_box;
use lightcuts::session::{RenderRequest, RenderResult, Session, Settings};
use rayon::prelude::*;
use serde_json::json;
use std::path::PathBuf;
use std::time::Instant;

/// `lightcuts bench` flags.
#[derive(Debug, Args)]
pub struct BenchArgs {
    /// Image side for the lightcuts and MDLC timings, pixels.
    #[arg(long, default_value_t = 512)]
    pub size: u32,
    /// Image side for the comparison with brute force, pixels.
    #[arg(long, default_value_t = 128)]
    pub brute_size: u32,
    /// Gather points per pixel of the brute-force run that MDLC is compared with.
    #[arg(long, default_value_t = 8)]
    pub brute_spp: u32,
    /// Indirect VPLs.
    #[arg(long, default_value_t = 20_000)]
    pub indirect: u32,
    /// Relative error threshold ε.
    #[arg(long, default_value_t = 0.02)]
    pub error: f32,
    /// Worker threads (0 = one per core).
    #[arg(long, default_value_t = 2)]
    pub threads: usize,
    /// Repetitions of each timing (the median is reported).
    #[arg(long, default_value_t = 3)]
    pub repeat: usize,
    /// Random lights for the light-tree build timing.
    #[arg(long, default_value_t = 1_000_000)]
    pub tree_lights: usize,
    /// Write the figures as JSON here too.
    #[arg(long)]
    pub json: Option<PathBuf>,
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn timed<T>(repeat: usize, mut f: impl FnMut() -> Result<T>) -> Result<(f64, T)> {
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..repeat.max(1) {
        let t = Instant::now();
        let r = f()?;
        times.push(t.elapsed().as_secs_f64());
        last = Some(r);
    }
    Ok((median(times), last.expect("at least one run")))
}

/// Run the benchmark (inside the worker pool).
pub fn run(args: &BenchArgs) -> Result<()> {
    let threads = rayon::current_num_threads();
    // Every render goes through one session: the BVH, lights and trees are
    // made by the first request and kept.
    let mut session = Session::new(cornell_box());
    let params = |method, size, spp| RenderRequest {
        method: Some(method),
        settings: Settings {
            width: Some(size),
            height: Some(size),
            spp: Some(spp),
            error: Some(args.error),
            indirect: Some(args.indirect),
            ..Settings::default()
        },
        ..RenderRequest::default()
    };
    let setup = session.prepare(&params(Method::Lightcuts, args.size, 1))?;
    let (bvh_s, lights_s, tree_s) = (setup.times.bvh, setup.times.lights, setup.times.tree);
    let (n_lights, n_vpls) = (setup.lights.len(), setup.lights.vpl_count);
    eprintln!(
        "cornell box: {n_lights} lights ({n_vpls} VPLs), {threads} threads; bvh {bvh_s:.3} s, lights {lights_s:.3} s, tree {tree_s:.3} s"
    );

    let cancel = CancelToken::new();
    let mut go = |p: &RenderRequest| -> Result<RenderResult> { Ok(session.render(p, &|_, _, _| {}, &cancel)?) };
    let line = |name: &str, p: &RenderRequest, secs: f64, o: &RenderResult| {
        eprintln!(
            "{name:<28} {:>4}x{:<4} spp {:>2}: {secs:8.3} s  mean cut {:7.1}  shadow rays {:>12}  ({:.2} M rays/s)",
            p.settings.width.unwrap_or(0),
            p.settings.height.unwrap_or(0),
            p.settings.spp.unwrap_or(0),
            o.stats.cut_mean,
            o.stats.shadow_rays,
            o.stats.shadow_rays as f64 / secs / 1e6
        );
    };

    let p_lc = params(Method::Lightcuts, args.size, 1);
    let (lc_s, lc) = timed(args.repeat, || go(&p_lc))?;
    line("lightcuts", &p_lc, lc_s, &lc);
    let p_md = params(Method::Mdlc, args.size, 8);
    let (md_s, md) = timed(args.repeat, || go(&p_md))?;
    line("mdlc", &p_md, md_s, &md);

    // Speedup over brute force at a small size, same lights and gather points.
    let b = args.brute_size;
    let p_lc_small = params(Method::Lightcuts, b, 1);
    let (lc_small_s, lc_small) = timed(args.repeat, || go(&p_lc_small))?;
    line("lightcuts (small)", &p_lc_small, lc_small_s, &lc_small);
    let p_b1 = params(Method::Brute, b, 1);
    let (b1_s, b1) = timed(1, || go(&p_b1))?;
    line("brute", &p_b1, b1_s, &b1);
    let p_md_small = params(Method::Mdlc, b, args.brute_spp);
    let (md_small_s, md_small) = timed(args.repeat, || go(&p_md_small))?;
    line("mdlc (small)", &p_md_small, md_small_s, &md_small);
    let p_b8 = params(Method::Brute, b, args.brute_spp);
    let (b8_s, b8) = timed(1, || go(&p_b8))?;
    line("brute", &p_b8, b8_s, &b8);
    eprintln!(
        "speedup over brute force at {b}x{b}: lightcuts {:.1}x (1 spp), mdlc {:.1}x ({} spp)",
        b1_s / lc_small_s,
        b8_s / md_small_s,
        args.brute_spp
    );

    // The cost of watertight (robust) ray tests: the same render on a non-robust BVH.
    // Non-robust rays: the session builds another BVH (and lights over it).
    let p_lc_fast = RenderRequest {
        settings: Settings {
            fast_rays: true,
            ..p_lc_small.settings.clone()
        },
        ..p_lc_small.clone()
    };
    go(&p_lc_fast)?;
    let (lc_fast_s, lc_fast) = timed(args.repeat, || go(&p_lc_fast))?;
    line("lightcuts (non-robust rays)", &p_lc_small, lc_fast_s, &lc_fast);

    // Light tree build.
    let mut rng = Rng::new(7, 0, 0);
    let rand_lights: Vec<Light> = (0..args.tree_lights)
        .map(|_| {
            let p = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()) * 1000.0;
            let n = lightcuts::math::sample_uniform_sphere(lightcuts::math::Vec2::new(rng.next_f32(), rng.next_f32()));
            Light::oriented(p, n, Vec3::splat(rng.next_f32()), true)
        })
        .collect();
    let (tree_1m_s, tree_1m) = timed(args.repeat, || {
        Ok(LightTree::build(
            &rand_lights,
            LightKind::Oriented,
            &TreeParams::default(),
        ))
    })?;
    eprintln!(
        "light tree build: {} oriented lights in {tree_1m_s:.3} s ({} nodes)",
        args.tree_lights,
        tree_1m.nodes.len()
    );

    // The rays of a real render (lightcuts at the small size), traced alone.
    let render_params = session.resolve(&p_lc_small)?.render;
    let prepared = session.prepare(&p_lc_small)?;
    let accel = prepared.accel;
    let (_, rays) = render_recording_rays(prepared.scene, accel, prepared.lights, prepared.trees, &render_params)?;
    let (single_s, blocked1) = timed(args.repeat, || {
        Ok(rays
            .par_chunks(4096)
            .map(|c| c.iter().filter(|s| accel.occluded_segment(s)).count())
            .sum::<usize>())
    })?;
    let (stream_s, blocked2) = timed(args.repeat, || {
        Ok(rays
            .par_chunks(4096)
            .map_init(Vec::new, |out, c| {
                accel.occluded_batch(c, false, out);
                out.iter().filter(|&&b| b).count()
            })
            .sum::<usize>())
    })?;
    anyhow::ensure!(
        blocked1 == blocked2,
        "stream and single-ray tracing disagree ({blocked1} vs {blocked2})"
    );
    let single_rate = rays.len() as f64 / single_s;
    let stream_rate = rays.len() as f64 / stream_s;
    let lc_rate = lc_small.stats.shadow_rays as f64 / lc_small_s;
    let share_lc = (lc.stats.shadow_rays as f64 / single_rate) / lc_s;
    let share_md = (md.stats.shadow_rays as f64 / single_rate) / md_s;
    eprintln!(
        "shadow rays of the lightcuts render ({}): alone {:.2} M rays/s one by one, {:.2} M rays/s as an Embree stream; \
         in the render {:.2} M rays/s",
        rays.len(),
        single_rate / 1e6,
        stream_rate / 1e6,
        lc_rate / 1e6
    );
    eprintln!(
        "share of render time tracing shadow rays: lightcuts {:.1}%, mdlc {:.1}%",
        share_lc * 100.0,
        share_md * 100.0
    );

    let report = json!({
        "threads": threads,
        "lights": n_lights,
        "vpls": n_vpls,
        "setup_s": {"bvh": bvh_s, "lights": lights_s, "tree": tree_s},
        "lightcuts": {"size": args.size, "spp": 1, "render_s": lc_s, "cut_mean": lc.stats.cut_mean, "shadow_rays": lc.stats.shadow_rays},
        "mdlc": {"size": args.size, "spp": 8, "render_s": md_s, "cut_mean": md.stats.cut_mean, "shadow_rays": md.stats.shadow_rays},
        "brute_comparison": {
            "size": b,
            "lightcuts_s": lc_small_s, "brute_1spp_s": b1_s, "lightcuts_speedup": b1_s / lc_small_s,
            "mdlc_s": md_small_s, "brute_spp": args.brute_spp, "brute_s": b8_s, "mdlc_speedup": b8_s / md_small_s,
        },
        "tree_build": {"lights": args.tree_lights, "seconds": tree_1m_s},
        "lightcuts_non_robust_rays_s": lc_fast_s,
        "rays": {
            "count": rays.len(), "single_rays_per_s": single_rate, "stream_rays_per_s": stream_rate,
            "in_render_rays_per_s": lc_rate, "share_lightcuts": share_lc, "share_mdlc": share_md,
        },
    });
    println!("{}", serde_json::to_string_pretty(&report)?);
    if let Some(path) = &args.json {
        lightcuts::image::write_file_atomic(path, serde_json::to_string_pretty(&report)?.as_bytes())?;
    }
    Ok(())
}
