//! Hybrid MDLC against MDLC from scratch with the same lights and gather
//! points, and its two visibility modes against each other. Run with
//! `--nocapture` for the figures.

mod common;

use common::{relative_error, run, setup};
use lightcuts::hybrid::{self, Coherence, Footprint, HybridParams, Regions};
use lightcuts::render::{Method, RenderParams};
use lightcuts::scene::cornell::cornell_box;

fn params(size: u32, error: f32, max_cut: u32) -> RenderParams {
    RenderParams {
        method: Method::Mdlc,
        width: size,
        height: size,
        spp: 8,
        error,
        max_cut,
        ..RenderParams::default()
    }
}

#[test]
fn hybrid_matches_mdlc_on_the_cornell_box() {
    let s = setup(cornell_box(), 20_000);
    let p = params(64, 0.005, 16_000);
    let mdlc = run(&s, &p);
    for (regions, adaptive, footprint) in [
        ((1, 1), false, Footprint::Pixel),
        ((4, 4), false, Footprint::Pixel),
        ((16, 16), false, Footprint::Pixel),
        ((4, 4), false, Footprint::Region),
        ((16, 16), false, Footprint::Region),
        ((1, 1), true, Footprint::Region),
    ] {
        let h = HybridParams {
            regions: if adaptive {
                Regions::Adaptive
            } else {
                Regions::Grid(regions.0, regions.1)
            },
            coherence: Coherence::Coherent,
            footprint,
        };
        let (out, st) = hybrid::render(&s.scene, &s.accel, &s.lights, &s.trees, &p, &h, &|_| {}).unwrap();
        let (mean, p99, _) = relative_error(&out, &mdlc);
        println!(
            "hybrid {regions:?} (adaptive {adaptive}, {footprint:?}) vs MDLC (64x64, 8 spp, eps 0.5%): mean {:.3}%, p99 {:.3}%; final cut {:.0} vs MDLC {:.0}; {st:?}",
            mean * 100.0,
            p99 * 100.0,
            out.stats.cut_mean,
            mdlc.stats.cut_mean
        );
        assert!(mean <= 0.01 && p99 <= 0.05, "{regions:?}: mean {mean}, p99 {p99}");
    }
}

#[test]
fn coherent_and_incoherent_visibility_give_the_same_image() {
    let s = setup(cornell_box(), 5000);
    let p = params(40, 0.02, 1000);
    let mut images = Vec::new();
    for coherence in [Coherence::Coherent, Coherence::Incoherent] {
        let h = HybridParams {
            regions: Regions::Grid(3, 2),
            coherence,
            ..HybridParams::default()
        };
        let (out, st) = hybrid::render(&s.scene, &s.accel, &s.lights, &s.trees, &p, &h, &|_| {}).unwrap();
        images.push((
            out.image.pixels,
            out.cut_size,
            st.visibility_rays,
            out.stats.shadow_rays,
        ));
    }
    assert!(images[0] == images[1], "coherent and incoherent visibility differ");
}

#[test]
fn hybrid_is_the_same_at_one_and_two_threads() {
    let s = setup(cornell_box(), 3000);
    let p = params(32, 0.02, 1000);
    let h = HybridParams::default();
    let mut images = Vec::new();
    for threads in [1, 2] {
        let pool = lightcuts::accel::thread_pool(threads).unwrap();
        let (out, _) = pool
            .install(|| hybrid::render(&s.scene, &s.accel, &s.lights, &s.trees, &p, &h, &|_| {}))
            .unwrap();
        images.push(out.image.pixels);
    }
    assert!(images[0] == images[1]);
}

/// Regions of one pixel, regional pass at the region's central pixel (the
/// default footprint): the regional pass renders each pixel as MDLC does —
/// the same gather points, random streams and refinement — and the pixel
/// phase keeps that result, so image and cuts are per-pixel MDLC's exactly.
#[test]
fn one_pixel_regions_give_the_per_pixel_cuts() {
    let s = setup(cornell_box(), 5000);
    let p = params(32, 0.005, 16_000);
    let mdlc = run(&s, &p);
    let h = HybridParams {
        regions: Regions::Grid(32, 32),
        ..HybridParams::default()
    };
    assert_eq!(h.footprint, Footprint::Auto);
    let (out, st) = hybrid::render(&s.scene, &s.accel, &s.lights, &s.trees, &p, &h, &|_| {}).unwrap();
    assert_eq!(st.region_count, 32 * 32);
    assert_eq!(st.central_pixel_regions, 32 * 32);
    assert_eq!(out.cut_size, mdlc.cut_size, "cut sizes differ from per-pixel MDLC");
    assert_eq!(out.image.pixels, mdlc.image.pixels, "image differs from per-pixel MDLC");
    assert_eq!(out.stats.shadow_rays, mdlc.stats.shadow_rays);
}

/// Regions of one pixel sampled over the region (`Footprint::Region`): each
/// regional cut is refined at a sample of its own pixel with a random stream
/// of its own, and the pixel's pairs are re-evaluated at its gather root, so
/// the final cut is not MDLC's own, but the image matches MDLC's and the cut
/// is about as large.
#[test]
fn one_pixel_regions_sampled_over_the_region_match_mdlc() {
    let s = setup(cornell_box(), 5000);
    let p = params(32, 0.005, 16_000);
    let mdlc = run(&s, &p);
    let h = HybridParams {
        regions: Regions::Grid(32, 32),
        footprint: Footprint::Region,
        ..HybridParams::default()
    };
    let (out, st) = hybrid::render(&s.scene, &s.accel, &s.lights, &s.trees, &p, &h, &|_| {}).unwrap();
    let (mean, p99, _) = relative_error(&out, &mdlc);
    let ratio = out.stats.cut_mean / mdlc.stats.cut_mean;
    println!(
        "1-pixel regions (footprint region) vs MDLC (32x32, eps 0.5%): mean {:.3}%, p99 {:.3}%, cut {:.0} vs {:.0}; regional cut {:.0}",
        mean * 100.0,
        p99 * 100.0,
        out.stats.cut_mean,
        mdlc.stats.cut_mean,
        st.regional_cut_mean
    );
    assert_eq!(st.region_count, 32 * 32);
    assert!(mean <= 0.01 && p99 <= 0.05, "mean {mean}, p99 {p99}");
    assert!((0.8..1.6).contains(&ratio), "cut ratio {ratio}");
}

/// The automatic footprint samples small regions at their central pixel and
/// regions longer than `AUTO_PIXEL_SIDE` over the whole region.
#[test]
fn auto_footprint_follows_the_region_size() {
    let s = setup(cornell_box(), 500);
    let side = hybrid::AUTO_PIXEL_SIDE;
    let mut p = params(8, 0.02, 1000);
    p.width = 2 * side + 2;
    p.height = 4;
    for (regions, expect) in [((1, 1), 0), ((2, 1), 0), ((3, 1), 3), ((8, 2), 16)] {
        let h = HybridParams {
            regions: Regions::Grid(regions.0, regions.1),
            ..HybridParams::default()
        };
        let (_, st) = hybrid::render(&s.scene, &s.accel, &s.lights, &s.trees, &p, &h, &|_| {}).unwrap();
        assert_eq!(
            st.central_pixel_regions, expect,
            "{regions:?} over {}x{}",
            p.width, p.height
        );
    }
}
