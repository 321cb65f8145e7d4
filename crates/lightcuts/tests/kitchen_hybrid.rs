//! Hybrid MDLC on the Country Kitchen against MDLC with the same lights and
//! gather points, at reduced size. Needs `../shared/scenes`; skipped, saying
//! so, when it is absent. As in `kitchen_pmdlc.rs`, two cut-based estimates
//! of this scene differ by MDLC's own spread (two MDLC renders whose light
//! trees were built from different seeds), so the test holds Hybrid MDLC to
//! that spread. Run with `--nocapture` for the figures.

mod common;

use common::relative_error;
use lightcuts::accel::Accel;
use lightcuts::hybrid::{self, Coherence, Footprint, HybridParams, Regions};
use lightcuts::light_tree::{LightTrees, TreeParams};
use lightcuts::lights::{LightParams, LightSet};
use lightcuts::render::{render, Method, RenderParams};
use lightcuts::scene::load::load;
use std::path::PathBuf;

#[test]
fn hybrid_matches_mdlc_on_the_country_kitchen() {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    let file = root.join("../shared/scenes/country-kitchen/pbrt/scene-v4.pbrt");
    if !file.is_file() {
        println!("skipped: {} is absent (needs ../shared/scenes)", file.display());
        return;
    }
    let scene = load(&file).unwrap();
    let accel = Accel::build(&scene).unwrap();
    let lights = LightSet::generate(&scene, &accel, &LightParams::default()).unwrap();
    let trees = LightTrees::build(&lights, &TreeParams::default());
    let p = RenderParams {
        method: Method::Mdlc,
        width: 128,
        height: 72,
        spp: 8,
        error: 0.005,
        max_cut: 16_000,
        ..RenderParams::default()
    };
    let mdlc = render(&scene, &accel, &lights, &trees, &p, &|_| {}).unwrap();
    let trees7 = LightTrees::build(
        &lights,
        &TreeParams {
            seed: 7,
            ..TreeParams::default()
        },
    );
    let mdlc7 = render(&scene, &accel, &lights, &trees7, &p, &|_| {}).unwrap();
    let (s_mean, s_p99, _) = relative_error(&mdlc7, &mdlc);
    println!(
        "kitchen 128x72, eps 0.5%: MDLC (tree seed 7) vs MDLC mean {:.3}%, p99 {:.3}%",
        s_mean * 100.0,
        s_p99 * 100.0
    );
    for (regions, adaptive, footprint) in [
        ((4, 4), false, Footprint::Pixel),
        ((16, 16), false, Footprint::Pixel),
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
        let (out, st) = hybrid::render(&scene, &accel, &lights, &trees, &p, &h, &|_| {}).unwrap();
        let (mean, p99, _) = relative_error(&out, &mdlc);
        println!(
            "kitchen hybrid {regions:?} adaptive {adaptive} {footprint:?}: vs MDLC mean {:.3}%, p99 {:.3}%; cut {:.0} vs {:.0}; {} regions",
            mean * 100.0,
            p99 * 100.0,
            out.stats.cut_mean,
            mdlc.stats.cut_mean,
            st.region_count
        );
        assert!(
            mean <= 1.25 * s_mean + 0.002 && p99 <= 1.25 * s_p99 + 0.002,
            "{regions:?}: mean {mean}, p99 {p99}; MDLC spread {s_mean}, {s_p99}"
        );
    }
}
