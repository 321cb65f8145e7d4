//! The lightcuts variants against brute force on the built-in Cornell box,
//! with the same lights (algorithms.md §7): mean relative luminance error ≤ 1%
//! and 99th percentile ≤ 5% over pixels brighter than 1% of the image mean.

use lightcuts::accel::Accel;
use lightcuts::light_tree::{LightTrees, TreeParams};
use lightcuts::lights::{LightParams, LightSet};
use lightcuts::math::luminance;
use lightcuts::render::{render, Method, RenderOutput, RenderParams};
use lightcuts::scene::cornell::cornell_box;
use lightcuts::scene::Scene;

struct Setup {
    scene: Scene,
    accel: Accel,
    lights: LightSet,
    trees: LightTrees,
}

fn setup(indirect: u32) -> Setup {
    let scene = cornell_box();
    let accel = Accel::build(&scene).unwrap();
    let params = LightParams { indirect, ..LightParams::default() };
    let lights = LightSet::generate(&scene, &accel, &params).unwrap();
    let trees = LightTrees::build(&lights, &TreeParams::default());
    Setup { scene, accel, lights, trees }
}

fn run(s: &Setup, method: Method, size: u32, spp: u32) -> RenderOutput {
    let error = std::env::var("ERR").ok().and_then(|v| v.parse().ok()).unwrap_or(0.02);
    let p = RenderParams { method, width: size, height: size, spp, error, ..RenderParams::default() };
    render(&s.scene, &s.accel, &s.lights, &s.trees, &p, &|_| {}).unwrap()
}

/// (mean, 99th percentile) of the relative luminance error over pixels brighter than 1% of the mean.
fn relative_error(test: &RenderOutput, reference: &RenderOutput) -> (f64, f64, usize) {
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
    (m, p99, errs.len())
}

#[test]
fn lightcuts_matches_brute_force_on_cornell_box() {
    let s = setup(4000);
    let brute = run(&s, Method::Brute, 64, 1);
    let lc = run(&s, Method::Lightcuts, 64, 1);
    let (mean, p99, n) = relative_error(&lc, &brute);
    println!(
        "lightcuts vs brute (64x64, 1 gather point, {} lights): mean rel. error {:.3}%, p99 {:.3}% over {n} pixels; \
         mean cut {:.1}, shadow rays {} vs {}",
        s.lights.len(),
        mean * 100.0,
        p99 * 100.0,
        lc.stats.cut_mean,
        lc.stats.shadow_rays,
        brute.stats.shadow_rays
    );
    assert!(n > 3000, "too few lit pixels: {n}");
    assert!(mean <= 0.01, "mean relative error {mean}");
    assert!(p99 <= 0.05, "99th percentile {p99}");
    assert!(lc.stats.shadow_rays * 10 < brute.stats.shadow_rays);
}

#[test]
fn mdlc_matches_brute_force_on_cornell_box() {
    let s = setup(4000);
    let brute = run(&s, Method::Brute, 64, 8);
    let md = run(&s, Method::Mdlc, 64, 8);
    let (mean, p99, n) = relative_error(&md, &brute);
    println!(
        "mdlc vs brute (64x64, 8 gather points, {} lights): mean rel. error {:.3}%, p99 {:.3}% over {n} pixels; \
         mean cut {:.1} pairs, shadow rays {} vs {}",
        s.lights.len(),
        mean * 100.0,
        p99 * 100.0,
        md.stats.cut_mean,
        md.stats.shadow_rays,
        brute.stats.shadow_rays
    );
    assert!(n > 3000, "too few lit pixels: {n}");
    assert!(mean <= 0.01, "mean relative error {mean}");
    assert!(p99 <= 0.05, "99th percentile {p99}");
    assert!(md.stats.shadow_rays * 10 < brute.stats.shadow_rays);
}

#[test]
#[ignore]
fn debug_mdlc() {
    let ind: u32 = std::env::var("IND").ok().and_then(|v| v.parse().ok()).unwrap_or(4000);
    let s = setup(ind);
    for spp in [1, 8] {
        let brute = run(&s, Method::Brute, 64, spp);
        let md = run(&s, Method::Mdlc, 64, spp);
        let (mean, p99, _) = relative_error(&md, &brute);
        let signed: f64 = md.image.pixels.iter().zip(&brute.image.pixels).map(|(a, b)| (luminance(*a) - luminance(*b)) as f64).sum::<f64>()
            / brute.image.pixels.iter().map(|b| luminance(*b) as f64).sum::<f64>();
        let lc = run(&s, Method::Lightcuts, 64, spp);
        let (lm, lp, _) = relative_error(&lc, &brute);
        println!("spp {spp}: mean {mean} p99 {p99} signed total {signed}; lightcuts mean {lm} p99 {lp}");
        let mut worst: Vec<(f32, usize)> = md.image.pixels.iter().zip(&brute.image.pixels).enumerate()
            .map(|(i, (a, b))| ((luminance(*a) - luminance(*b)).abs() / luminance(*b).max(1e-6), i)).collect();
        worst.sort_by(|a, b| b.0.total_cmp(&a.0));
        for &(e, i) in &worst[..5] {
            println!("  px {} {}: err {e} md {} brute {} cut {}", i % 64, i / 64, md.image.pixels[i], brute.image.pixels[i], md.cut_size[i]);
        }
    }
}

#[test]
#[ignore]
fn debug_mdlc_exact() {
    let s = setup(200);
    for spp in [1, 2] {
        let brute = run(&s, Method::Brute, 16, spp);
        let p = RenderParams { method: Method::Mdlc, width: 16, height: 16, spp, error: 1e-7, max_cut: 1_000_000, ..RenderParams::default() };
        let md = render(&s.scene, &s.accel, &s.lights, &s.trees, &p, &|_| {}).unwrap();
        let (mean, p99, _) = relative_error(&md, &brute);
        println!("exact spp {spp}: mean {mean} p99 {p99} cut {}", md.stats.cut_mean);
    }
}
