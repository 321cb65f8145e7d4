//! `lightcuts render --method hybrid`: statistics, both visibility modes and
//! adaptive regions through the binary, and bad `--regions`.

mod common;

use common::Dir;

const SMALL: [&str; 8] = ["--width", "24", "--height", "24", "--spp", "2", "--indirect", "1000"];

#[test]
fn hybrid_renders_with_its_statistics_in_both_modes() {
    let d = Dir::new();
    let mut images = Vec::new();
    for (regions, vis) in [("4x3", "coherent"), ("4x3", "incoherent"), ("adaptive", "coherent")] {
        let mut args = vec![
            "render",
            "--method",
            "hybrid",
            "--regions",
            regions,
            "--visibility",
            vis,
            "-o",
            "h.exr",
            "--stats",
            "h.json",
            "-q",
        ];
        args.extend(SMALL);
        let out = d.run(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let stats: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(d.path("h.json")).unwrap()).unwrap();
        assert_eq!(stats["method"], "hybrid");
        let h = &stats["hybrid"];
        for key in [
            "regional_seconds",
            "reconstruction_seconds",
            "visibility_seconds",
            "refinement_seconds",
            "total_seconds",
            "visibility_share",
            "unique_lights",
            "regional_cut_mean",
            "final_cut_mean",
        ] {
            assert!(h[key].is_number(), "{key} missing: {h}");
        }
        if regions == "adaptive" {
            assert!(h["region_count"].as_u64().unwrap() >= 4, "{h}");
        } else {
            assert_eq!(h["region_count"], 12);
        }
        images.push(std::fs::read(d.path("h.exr")).unwrap());
    }
    assert!(
        images[0] == images[1],
        "coherent and incoherent visibility give different images"
    );
}

#[test]
fn bad_regions_are_usage_errors() {
    let d = Dir::new();
    for bad in ["0x4", "65x1", "4", "axb"] {
        let mut args = vec!["render", "--method", "hybrid", "--regions", bad, "-o", "h.png"];
        args.extend(SMALL);
        let out = d.run(&args);
        assert_eq!(out.status.code(), Some(2), "--regions {bad}");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(
            err.starts_with("lightcuts: error:") && err.contains("--regions"),
            "{err}"
        );
        assert!(!d.path("h.png").exists());
    }
    // More regions than pixels.
    let out = d.run(&[
        "render",
        "--method",
        "hybrid",
        "--regions",
        "8x8",
        "--width",
        "4",
        "--height",
        "4",
        "-o",
        "h.png",
    ]);
    assert_eq!(out.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&out.stderr).contains("regions 8x8"));
    assert!(!d.path("h.png").exists());
}
