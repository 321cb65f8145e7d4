//! Resource limits: the memory estimate made before any large allocation is
//! within a factor of two of the peak resident memory `--stats` measures, on
//! the Cornell box and the kitchen (skipped with a message when
//! `../shared/scenes` is absent) at two sizes each; a request that does not fit
//! is refused with one line naming the flag and the estimate, exit 2.

mod common;

use common::Dir;
use lightcuts::lights::LightParams;
use lightcuts::resources::{Estimate, Workload};
use std::path::{Path, PathBuf};

const THREADS: usize = 2;
const SPP: u32 = 4;
const INDIRECT: u32 = 20_000;

fn shared_scenes() -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/scenes");
    p.is_dir().then_some(p)
}

/// Render `scene` at `w × h` with `--stats`; (estimate, measured peak) in bytes.
fn estimate_and_peak(scene_arg: &str, scene: &lightcuts::scene::Scene, w: u32, h: u32) -> (u64, u64) {
    let dir = Dir::new();
    let (ws, hs, spp, ind, thr) = (
        w.to_string(),
        h.to_string(),
        SPP.to_string(),
        INDIRECT.to_string(),
        THREADS.to_string(),
    );
    let out = dir.run(&[
        "render",
        scene_arg,
        "--width",
        &ws,
        "--height",
        &hs,
        "--spp",
        &spp,
        "--indirect",
        &ind,
        "--threads",
        &thr,
        "--quiet",
        "-o",
        "out.png",
        "--stats",
        "stats.json",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stats: serde_json::Value = serde_json::from_slice(&std::fs::read(dir.path("stats.json")).unwrap()).unwrap();
    let peak = stats["peak_rss_bytes"].as_u64().expect("peak_rss_bytes");
    let lp = LightParams::default();
    let est = Estimate::of(&Workload::new(
        scene,
        w,
        h,
        SPP,
        u64::from(INDIRECT),
        u64::from(lp.area_samples),
        u64::from(lp.environment_lights),
        true,
        THREADS,
    ));
    (est.total(), peak)
}

fn check(name: &str, scene_arg: &str, scene: &lightcuts::scene::Scene, sizes: [(u32, u32); 2]) {
    for (w, h) in sizes {
        let (est, peak) = estimate_and_peak(scene_arg, scene, w, h);
        let ratio = est as f64 / peak as f64;
        println!(
            "{name} {w}x{h}: estimate {:.1} MB, measured peak {:.1} MB, ratio {ratio:.2}",
            est as f64 / 1e6,
            peak as f64 / 1e6
        );
        assert!(
            (0.5..=2.0).contains(&ratio),
            "{name} {w}x{h}: estimate {est} vs peak {peak} (ratio {ratio:.2})"
        );
    }
}

#[test]
fn the_estimate_is_within_two_times_the_peak_on_the_cornell_box() {
    let scene = lightcuts::scene::cornell::cornell_box();
    check("cornell-box", "builtin:cornell-box", &scene, [(64, 48), (320, 240)]);
}

#[test]
fn the_estimate_is_within_two_times_the_peak_on_the_kitchen() {
    let Some(root) = shared_scenes() else {
        eprintln!("skipped: ../shared/scenes is absent (the kitchen is a shared scene)");
        return;
    };
    let path = root.join("country-kitchen/pbrt/scene-v4.pbrt");
    if !path.is_file() {
        eprintln!("skipped: {} is absent", path.display());
        return;
    }
    let scene = lightcuts::scene::load::load(&path).unwrap();
    check(
        "country-kitchen",
        path.to_str().unwrap(),
        &scene,
        [(64, 36), (320, 180)],
    );
}

/// [`Dir::assert_fails`] in a new, empty directory.
fn assert_refused(args: &[&str], needles: &[&str]) {
    Dir::new().assert_fails(args, needles);
}

#[test]
fn four_billion_vpls_are_refused_before_any_allocation() {
    assert_refused(
        &["render", "--indirect", "4000000000", "-o", "out.png"],
        &[
            "--indirect 4000000000 needs about",
            "for the lights",
            "available (--memory-limit overrides)",
        ],
    );
}

#[test]
fn a_huge_image_is_refused_and_memory_limit_overrides_both_ways() {
    assert_refused(
        &[
            "render",
            "--width",
            "16384",
            "--height",
            "16384",
            "--spp",
            "64",
            "--memory-limit",
            "4G",
            "-o",
            "out.png",
        ],
        &["needs about", "--memory-limit is 4.0 GB"],
    );
    // A small render under a limit too small for it.
    assert_refused(
        &[
            "render",
            "--width",
            "32",
            "--height",
            "24",
            "--memory-limit",
            "1MB",
            "-o",
            "out.png",
        ],
        &["--memory-limit is 1.0 MB"],
    );
    assert_refused(&["render", "--memory-limit", "lots", "-o", "out.png"], &["not a size"]);
    // And a limit that fits lets it run.
    let dir = Dir::new();
    let out = dir.run(&[
        "render",
        "--width",
        "16",
        "--height",
        "12",
        "--spp",
        "1",
        "--indirect",
        "100",
        "--memory-limit",
        "100G",
        "--quiet",
        "-o",
        "out.png",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}
