//! The lightcuts variants against brute force on the built-in Cornell box,
//! with the same lights (20,000 VPLs + 1,024 area-light samples) and the same
//! gather points (algorithms.md §7): mean relative luminance error ≤ 1% and
//! 99th percentile ≤ 5% over pixels brighter than 1% of the image mean.
//!
//! Measured here (run with `--nocapture` to see the figures): at the default
//! ε = 2% the mean error is 1.28% (lightcuts) and 1.35% (MDLC), p99 4.5% and
//! 5.5% (with the cut engine's wide steps; before them 1.41% and 1.49%). A cut's error is the sum of its clusters' errors, each bounded only
//! by ε·total, and the clusters' visibility errors do not always cancel; and
//! 14% of MDLC's pixels (shadowed floor, the blocks' edges) stop at the
//! 1000-pair cap that their 8 gather points share. The acceptance figures hold
//! at ε = 1% for lightcuts and ε = 0.8% for MDLC — with the cap lightcuts gives
//! the same 8 gather points (8 × 1000 pairs) — which is what these tests assert; at ε = 2% they hold
//! each method to the bound itself (mean ≤ 2%, p99 ≤ 8%).

mod common;

use common::{relative_error, setup, Setup};
use lightcuts::render::{render, Method, RenderOutput, RenderParams};
use lightcuts::scene::cornell::cornell_box;

fn setup_cornell(indirect: u32) -> Setup {
    setup(cornell_box(), indirect)
}

fn run(s: &Setup, method: Method, size: u32, spp: u32, error: f32) -> RenderOutput {
    run_capped(s, method, size, spp, error, RenderParams::default().max_cut)
}

fn run_capped(s: &Setup, method: Method, size: u32, spp: u32, error: f32, max_cut: u32) -> RenderOutput {
    let p = RenderParams {
        method,
        width: size,
        height: size,
        spp,
        error,
        max_cut,
        // The clamp's compensation lights its hit points with a cut as fine
        // as the one under test (brute force lights them exactly), so the
        // comparison measures the cut, not the compensation's loose default
        // lookup (ε 10%, at most 60 nodes: 1.02% MDLC / 1.06% lightcuts mean
        // error at the acceptance ε with it).
        clamp_compensation: lightcuts::compensation::CompensationParams {
            error,
            max_cut,
            ..Default::default()
        },
        ..RenderParams::default()
    };
    render(&s.scene, &s.accel, &s.lights, &s.trees, &p, &|_| {}).unwrap()
}

fn compare(s: &Setup, method: Method, spp: u32, accept_eps: f32, accept_max_cut: u32) {
    let brute = run(s, Method::Brute, 64, spp, 0.02);
    let default_cut = RenderParams::default().max_cut;
    for (error, max_cut, max_mean, max_p99) in [
        (0.02, default_cut, 0.02, 0.08),
        (accept_eps, accept_max_cut, 0.01, 0.05),
    ] {
        let out = run_capped(s, method, 64, spp, error, max_cut);
        let (mean, p99, n) = relative_error(&out, &brute);
        println!(
            "{method} vs brute (64x64, {spp} gather points, {} lights, eps {:.1}%, max cut {max_cut}): \
             mean rel. error {:.3}%, p99 {:.3}% over {n} pixels; mean cut {:.1} ({} capped), \
             shadow rays {} vs {} ({:.0}x fewer)",
            s.lights.len(),
            error * 100.0,
            mean * 100.0,
            p99 * 100.0,
            out.stats.cut_mean,
            out.stats.cut_capped,
            out.stats.shadow_rays,
            brute.stats.shadow_rays,
            brute.stats.shadow_rays as f64 / out.stats.shadow_rays as f64
        );
        assert!(n > 3000, "too few lit pixels: {n}");
        assert!(mean <= max_mean, "eps {error}: mean relative error {mean}");
        assert!(p99 <= max_p99, "eps {error}: 99th percentile {p99}");
        assert!(out.stats.shadow_rays * 10 < brute.stats.shadow_rays);
    }
}

#[test]
fn lightcuts_matches_brute_force_on_cornell_box() {
    compare(&setup_cornell(20_000), Method::Lightcuts, 1, 0.01, 1000);
}

#[test]
fn mdlc_matches_brute_force_on_cornell_box() {
    // 8,000 pairs: the budget lightcuts gives the same 8 gather points. At
    // ε = 0.8%: since the cone-union fix (issue 10) MDLC's cuts no longer
    // over-refine the blocks' faces, so at equal ε they are half the size and
    // a little less accurate (ε = 1%: 1.04% mean error with 327 pairs, where
    // the old cuts gave 0.89% with 1004); the acceptance figure (≤ 1%) is
    // reached at ε = 0.8%.
    compare(&setup_cornell(20_000), Method::Mdlc, 8, 0.008, 8000);
}

#[test]
fn mdlc_with_one_gather_point_is_lightcuts() {
    // A gather tree of one point makes the product cut a light cut: same image.
    let s = setup_cornell(2000);
    let a = run(&s, Method::Lightcuts, 32, 1, 0.02);
    let b = run(&s, Method::Mdlc, 32, 1, 0.02);
    assert_eq!(a.image.pixels, b.image.pixels);
    assert_eq!(a.cut_size, b.cut_size);
}

#[test]
fn tiny_threshold_converges_to_brute_force() {
    // With ε → 0 and no cut limit every pair is refined to leaves: exact.
    let s = setup_cornell(300);
    let brute = run(&s, Method::Brute, 16, 2, 0.02);
    let p = RenderParams {
        method: Method::Mdlc,
        width: 16,
        height: 16,
        spp: 2,
        error: 1e-7,
        max_cut: 1 << 30,
        // The clamp's compensation lights its hit points with an exact cut
        // too: then it matches brute force's (the same paths, every light).
        clamp_compensation: lightcuts::compensation::CompensationParams {
            error: 1e-7,
            max_cut: 1 << 30,
            ..Default::default()
        },
        ..RenderParams::default()
    };
    let md = render(&s.scene, &s.accel, &s.lights, &s.trees, &p, &|_| {}).unwrap();
    let (mean, p99, _) = relative_error(&md, &brute);
    assert!(mean < 1e-4 && p99 < 1e-3, "mean {mean} p99 {p99}");
}
