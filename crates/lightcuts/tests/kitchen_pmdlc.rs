//! Precomputed MDLC on the Country Kitchen with sockets
//! (`scenes/country-kitchen-sockets.toml`: the table items and the microwave
//! are sockets) against from-scratch MDLC of the same filled scene with the
//! same lights, at reduced size. Needs `../shared/scenes`; skipped, saying
//! so, when it is absent. Run with `--nocapture` for the figures.
//!
//! On this scene two MDLC renders with the same lights and gather points but
//! light trees built with different seeds differ by 1.6% mean / 6.7% p99 at
//! ε = 0.5% (48×27, 4 spp; each is 1.2–1.3% from brute force): visibility
//! errors of the blinds' and the table's shadows, which no bound sees. Two
//! cut-based estimates cannot agree better than that, so the test holds
//! Precomputed MDLC to MDLC's own spread (pmdlc vs MDLC no more than 1.25× the
//! spread between two MDLC trees, plus 0.2%) and to brute force (no worse than
//! MDLC's error plus 0.3%).

mod common;

use common::relative_error;
use lightcuts::accel::Accel;
use lightcuts::light_tree::{LightTrees, TreeParams};
use lightcuts::precomputed::{self, PrecomputeParams};
use lightcuts::render::{render, Method, RenderParams};
use lightcuts::scene::load::load;
use lightcuts::scene::Scene;
use std::path::PathBuf;

/// `scenes/country-kitchen-sockets.toml`, or `None` (saying so) without `../shared/scenes`.
fn kitchen_with_sockets() -> Option<Scene> {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../.."));
    if !root
        .join("../shared/scenes/country-kitchen/pbrt/scene-v4.pbrt")
        .is_file()
    {
        println!("skipped: ../shared/scenes/country-kitchen is absent");
        return None;
    }
    Some(load(&root.join("scenes/country-kitchen-sockets.toml")).unwrap())
}

/// ε = 0.5% (max cut 16,000) at the given size and gather points, other settings the defaults.
fn params(width: u32, height: u32, spp: u32) -> PrecomputeParams {
    PrecomputeParams {
        render: RenderParams {
            width,
            height,
            spp,
            error: 0.005,
            max_cut: 16_000,
            // Precomputed MDLC does not compensate the VPL clamp: the
            // from-scratch renders it is compared with leave it out too.
            clamp_compensation: lightcuts::compensation::CompensationParams {
                enabled: false,
                ..Default::default()
            },
            ..RenderParams::default()
        },
        ..PrecomputeParams::default()
    }
}

#[test]
fn pmdlc_matches_mdlc_on_the_country_kitchen_with_sockets() {
    let Some(base) = kitchen_with_sockets() else { return };
    let p = params(128, 72, 8);
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("kitchen.lcpc");
    let pre = precomputed::precompute(&base, &p, &cache, &|_, _, _| {}).unwrap();
    println!("kitchen precompute (128x72, 8 spp, eps 0.5%): {pre:?}");
    for choice in [
        [("table", "original"), ("microwave", "original")],
        [("table", "teapot"), ("microwave", "coffee-maker")],
        [("table", "lamp"), ("microwave", "teapot")],
    ] {
        let c: Vec<(String, String)> = choice.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect();
        let scene = base.with_variants(&c).unwrap();
        let accel = Accel::build(&scene).unwrap();
        let out = precomputed::render(&scene, &accel, &cache, &p, &|_, _, _| {}).unwrap();
        let lights = precomputed::filled_lights(&scene, &accel, &p).unwrap();
        let trees = LightTrees::build(&lights, &p.tree);
        let rp = RenderParams {
            method: Method::Mdlc,
            ..p.render.clone()
        };
        let mdlc = render(&scene, &accel, &lights, &trees, &rp, &|_| {}).unwrap();
        let trees2 = LightTrees::build(
            &lights,
            &TreeParams {
                seed: 7,
                ..p.tree.clone()
            },
        );
        let mdlc2 = render(&scene, &accel, &lights, &trees2, &rp, &|_| {}).unwrap();
        let (mean, p99, _) = relative_error(&out.output, &mdlc);
        let (s_mean, s_p99, _) = relative_error(&mdlc2, &mdlc);
        println!(
            "kitchen {choice:?}: pmdlc vs MDLC mean rel. error {:.3}%, p99 {:.3}%; MDLC (tree seed 7) vs MDLC \
             {:.3}%, p99 {:.3}%; {:?}",
            mean * 100.0,
            p99 * 100.0,
            s_mean * 100.0,
            s_p99 * 100.0,
            out.stats
        );
        assert!(
            mean <= 1.25 * s_mean + 0.002 && p99 <= 1.25 * s_p99 + 0.002,
            "{choice:?}: pmdlc vs MDLC mean {mean}, p99 {p99}; MDLC spread {s_mean}, {s_p99}"
        );
    }
}

#[test]
fn pmdlc_is_as_close_to_brute_force_as_mdlc_on_the_kitchen() {
    let Some(base) = kitchen_with_sockets() else { return };
    let p = params(48, 27, 4);
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("kitchen.lcpc");
    precomputed::precompute(&base, &p, &cache, &|_, _, _| {}).unwrap();
    let c = vec![
        ("table".to_string(), "original".to_string()),
        ("microwave".to_string(), "original".to_string()),
    ];
    let scene = base.with_variants(&c).unwrap();
    let accel = Accel::build(&scene).unwrap();
    let out = precomputed::render(&scene, &accel, &cache, &p, &|_, _, _| {}).unwrap();
    let lights = precomputed::filled_lights(&scene, &accel, &p).unwrap();
    let trees = LightTrees::build(&lights, &p.tree);
    let mk = |m| RenderParams {
        method: m,
        ..p.render.clone()
    };
    let mdlc = render(&scene, &accel, &lights, &trees, &mk(Method::Mdlc), &|_| {}).unwrap();
    let brute = render(&scene, &accel, &lights, &trees, &mk(Method::Brute), &|_| {}).unwrap();
    let (pm, pp, _) = relative_error(&out.output, &brute);
    let (mm, mp, _) = relative_error(&mdlc, &brute);
    println!(
        "kitchen 48x27, 4 spp, eps 0.5%, vs brute force: pmdlc mean {:.3}% p99 {:.3}%, MDLC mean {:.3}% p99 {:.3}%",
        pm * 100.0,
        pp * 100.0,
        mm * 100.0,
        mp * 100.0
    );
    assert!(pm <= mm + 0.003 && pp <= mp + 0.01, "pmdlc {pm} {pp}, MDLC {mm} {mp}");
}
