//! Precomputed MDLC against from-scratch MDLC (and brute force) on the
//! built-in Cornell box with two sockets under the light (the paper's §3
//! test), with the same lights: the static set of the cache followed by the
//! dynamic set of the filling (`precomputed::filled_lights`).
//!
//! Run with `--nocapture` to see the figures.

use lightcuts::accel::{thread_pool, Accel};
use lightcuts::light_tree::LightTrees;
use lightcuts::math::luminance;
use lightcuts::precomputed::{self, PrecomputeParams};
use lightcuts::render::{render, Method, RenderOutput, RenderParams};
use lightcuts::scene::cornell::cornell_box_with_sockets;
use lightcuts::scene::Scene;

fn params(size: u32, spp: u32, error: f32, max_cut: u32, indirect: u32) -> PrecomputeParams {
    let d = PrecomputeParams::default();
    PrecomputeParams {
        render: RenderParams {
            width: size,
            height: size,
            spp,
            error,
            max_cut,
            ..RenderParams::default()
        },
        lights: lightcuts::lights::LightParams {
            indirect,
            ..d.lights.clone()
        },
        tile_size: 16,
        ..d
    }
}

/// (mean, 99th percentile) of the relative luminance error over pixels brighter than 1% of the mean.
fn relative_error(test: &RenderOutput, reference: &RenderOutput) -> (f64, f64) {
    let lum: Vec<f64> = reference.image.pixels.iter().map(|&p| luminance(p) as f64).collect();
    let mean = lum.iter().sum::<f64>() / lum.len() as f64;
    let mut errs: Vec<f64> = test
        .image
        .pixels
        .iter()
        .zip(&lum)
        .filter(|(_, &r)| r > 0.01 * mean)
        .map(|(&t, &r)| (luminance(t) as f64 - r).abs() / r)
        .collect();
    errs.sort_by(f64::total_cmp);
    let m = errs.iter().sum::<f64>() / errs.len() as f64;
    let p99 = errs[((errs.len() as f64 * 0.99) as usize).min(errs.len() - 1)];
    (m, p99)
}

fn filled(scene: &Scene, choice: &[(&str, &str)]) -> Scene {
    let c: Vec<(String, String)> = choice.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect();
    scene.with_variants(&c).unwrap()
}

/// From-scratch `method` on the filled scene with Precomputed MDLC's lights.
fn scratch(scene: &Scene, accel: &Accel, p: &PrecomputeParams, method: Method) -> RenderOutput {
    let lights = precomputed::filled_lights(scene, accel, p).unwrap();
    let trees = LightTrees::build(&lights, &p.tree);
    let rp = RenderParams {
        method,
        ..p.render.clone()
    };
    render(scene, accel, &lights, &trees, &rp, &|_| {}).unwrap()
}

const VARIANTS: [(&str, &[(&str, &str)]); 4] = [
    ("empty", &[]),
    ("two blocks", &[("short", "block"), ("tall", "block")]),
    ("boards", &[("short", "board"), ("tall", "board")]),
    ("lamp + block", &[("short", "lamp"), ("tall", "block")]),
];

#[test]
fn pmdlc_matches_mdlc_on_the_cornell_box_with_sockets() {
    let base = cornell_box_with_sockets();
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("c.lcpc");
    let p = params(64, 8, 0.005, 16_000, 20_000);
    let pre = precomputed::precompute(&base, &p, &cache, &|_, _, _| {}).unwrap();
    println!("precompute: {pre:?}");
    for (name, choice) in VARIANTS {
        let scene = filled(&base, choice);
        let accel = Accel::build(&scene).unwrap();
        let out = precomputed::render(&scene, &accel, &cache, &p, &|_, _, _| {}).unwrap();
        let reference = scratch(&scene, &accel, &p, Method::Mdlc);
        let (mean, p99) = relative_error(&out.output, &reference);
        println!(
            "{name}: pmdlc vs MDLC (64x64, 8 spp, eps 0.5%): mean rel. error {:.3}%, p99 {:.3}%; {:?}",
            mean * 100.0,
            p99 * 100.0,
            out.stats
        );
        assert!(mean <= 0.01 && p99 <= 0.05, "{name}: mean {mean}, p99 {p99}");
    }
}

#[test]
fn pmdlc_and_mdlc_match_brute_force_at_small_size() {
    let base = cornell_box_with_sockets();
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("c.lcpc");
    let p = params(24, 4, 0.005, 16_000, 3000);
    precomputed::precompute(&base, &p, &cache, &|_, _, _| {}).unwrap();
    for (name, choice) in [VARIANTS[1], VARIANTS[3]] {
        let scene = filled(&base, choice);
        let accel = Accel::build(&scene).unwrap();
        let out = precomputed::render(&scene, &accel, &cache, &p, &|_, _, _| {}).unwrap();
        let brute = scratch(&scene, &accel, &p, Method::Brute);
        let mdlc = scratch(&scene, &accel, &p, Method::Mdlc);
        let (pm, pp) = relative_error(&out.output, &brute);
        let (mm, mp) = relative_error(&mdlc, &brute);
        println!(
            "{name} (24x24, 4 spp, eps 0.5%) vs brute: pmdlc mean {:.3}% p99 {:.3}%, MDLC mean {:.3}% p99 {:.3}%",
            pm * 100.0,
            pp * 100.0,
            mm * 100.0,
            mp * 100.0
        );
        assert!(pm <= 0.01 && pp <= 0.05, "{name}: pmdlc vs brute mean {pm}, p99 {pp}");
    }
}

#[test]
fn precompute_then_render_is_the_same_at_one_and_two_threads() {
    let base = cornell_box_with_sockets();
    let dir = tempfile::tempdir().unwrap();
    let p = params(32, 4, 0.02, 1000, 2000);
    let scene = filled(&base, &[("short", "lamp"), ("tall", "block")]);
    let mut images = Vec::new();
    for threads in [1, 2] {
        let cache = dir.path().join(format!("c{threads}.lcpc"));
        let pool = thread_pool(threads).unwrap();
        let img = pool.install(|| {
            precomputed::precompute(&base, &p, &cache, &|_, _, _| {}).unwrap();
            let accel = Accel::build(&scene).unwrap();
            precomputed::render(&scene, &accel, &cache, &p, &|_, _, _| {}).unwrap()
        });
        images.push((std::fs::read(&cache).unwrap(), img.output.image.pixels));
    }
    assert!(images[0].0 == images[1].0, "the caches differ between 1 and 2 threads");
    assert!(images[0].1 == images[1].1, "the images differ between 1 and 2 threads");
}
