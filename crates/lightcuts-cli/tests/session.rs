//! Every method rendered through the library's session gives the image the
//! CLI writes for the same settings (EXR, bit for bit), and the same
//! statistics report but for times, memory and thread counts.

mod common;

use common::Dir;
use lightcuts::accel::thread_pool;
use lightcuts::control::CancelToken;
use lightcuts::image::read_exr;
use lightcuts::method::PmdlcParams;
use lightcuts::session::{RenderRequest, Session, Settings};
use lightcuts::Method;

/// The report without what differs between two runs of the same render.
fn comparable(mut v: serde_json::Value) -> serde_json::Value {
    let o = v.as_object_mut().unwrap();
    for k in ["time_s", "peak_rss_bytes", "threads"] {
        o.remove(k);
    }
    for (section, keys) in [
        ("hybrid", &["seconds", "share", "per_second"][..]),
        (
            "pmdlc",
            &[
                "seconds",
                "gather_points",
                "cut_reconstruction",
                "visibility_resolution",
                "dynamic_refinement",
                "socket_pixels",
            ][..],
        ),
    ] {
        if let Some(s) = o.get_mut(section).and_then(|s| s.as_object_mut()) {
            s.retain(|k, _| !keys.iter().any(|x| k.contains(x)));
        }
    }
    v
}

#[test]
fn every_method_through_the_session_matches_the_cli() {
    let d = Dir::new();
    let common = [
        "builtin:cornell-sockets",
        "--width",
        "20",
        "--height",
        "14",
        "--spp",
        "2",
        "--indirect",
        "300",
        "--seed",
        "5",
        "--threads",
        "2",
        "--socket",
        "short=lamp",
        "--kd",
        "white=0.4,0.5,0.6",
        "--quiet",
    ];
    let out = d.run(&[&["precompute"][..], &common, &["--cache", "cache"]].concat());
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));

    let mut session = Session::load("builtin:cornell-sockets").unwrap();
    session.set_cache(Some(d.path("cache").join("precomputed.lcpc")));
    let pool = thread_pool(2).unwrap();
    let cases: [(&str, &[&str], Method); 6] = [
        ("brute", &["--method", "brute"], Method::Brute),
        ("lightcuts", &["--method", "lightcuts"], Method::Lightcuts),
        ("mdlc", &["--method", "mdlc"], Method::Mdlc),
        (
            "hybrid",
            &["--method", "hybrid", "--regions", "3x2"],
            Method::Hybrid(lightcuts::hybrid::HybridParams {
                regions: lightcuts::hybrid::Regions::Grid(3, 2),
                ..Default::default()
            }),
        ),
        (
            "hybrid-adaptive",
            &["--method", "hybrid", "--regions", "adaptive"],
            Method::Hybrid(lightcuts::hybrid::HybridParams {
                regions: lightcuts::hybrid::Regions::Adaptive,
                ..Default::default()
            }),
        ),
        (
            "pmdlc",
            &["--cache", "cache", "--socket-regions", "2x2"],
            Method::Pmdlc(PmdlcParams {
                socket_regions: Some((2, 2)),
                ..PmdlcParams::default()
            }),
        ),
    ];
    for (name, flags, method) in cases {
        let (exr, json) = (format!("{name}.exr"), format!("{name}.json"));
        let args = [&["render"][..], &common, flags, &["-o", &exr, "--stats", &json]].concat();
        let out = d.run(&args);
        assert!(out.status.success(), "{name}: {}", String::from_utf8_lossy(&out.stderr));
        let (cli_image, aovs) = read_exr(&d.path(&exr)).unwrap();
        let cli_report: serde_json::Value = serde_json::from_slice(&std::fs::read(d.path(&json)).unwrap()).unwrap();

        let request = RenderRequest {
            method: Some(method),
            settings: Settings {
                width: Some(20),
                height: Some(14),
                spp: Some(2),
                indirect: Some(300),
                seed: Some(5),
                ..Settings::default()
            },
            sockets: vec![("short".into(), "lamp".into())],
            kd: vec![("white".into(), [0.4, 0.5, 0.6])],
            camera: None,
        };
        let r = pool
            .install(|| session.render(&request, &|_, _, _| {}, &CancelToken::new()))
            .unwrap();
        assert_eq!(
            r.image.pixels, cli_image.pixels,
            "{name}: the session's image differs from the CLI's"
        );
        let cut = aovs
            .iter()
            .find(|(n, _)| n == "cut_size")
            .map(|(_, v)| v.clone())
            .unwrap();
        assert_eq!(r.cut_size, cut, "{name}: cut sizes differ");
        // Through the JSON text, as the CLI's file is (f32 settings print as the CLI writes them).
        let lib_report: serde_json::Value = serde_json::from_str(&serde_json::to_string(&r.report).unwrap()).unwrap();
        assert_eq!(comparable(lib_report), comparable(cli_report), "{name}: reports differ");
    }
}
