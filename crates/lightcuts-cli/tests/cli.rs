//! End-to-end tests of the `lightcuts` binary (ripgrep style): each test
//! writes a tiny scene into a temporary directory, runs the real binary there
//! with small settings, and checks the files it writes, its exit status and
//! its one-line error messages.

mod common;

use common::Dir;
use lightcuts::image::read_exr;
use std::path::{Path, PathBuf};
use std::process::Output;

/// Small settings that keep every render well under a second.
const TINY: &[&str] = &[
    "--width",
    "16",
    "--height",
    "16",
    "--indirect",
    "200",
    "--spp",
    "2",
    "--quiet",
];

const OBJ_ROOM: &str = "\
# floor (y = 0, facing +y) and back wall (z = -1, facing +z)
v -1 0 -1
v -1 0 1
v 1 0 1
v 1 0 -1
v -1 2 -1
v 1 2 -1
f 1 2 3
f 1 3 4
f 1 4 6
f 1 6 5
";

const CAMERA_FILM: &str = "\
[camera]
position = [0.0, 1.0, 3.0]
look_at = [0.0, 0.5, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 50.0

[film]
width = 24
height = 20
";

const POINT_LIGHT: &str = "
[[light]]
type = \"point\"
position = [0.0, 1.5, 0.5]
intensity = [4.0, 4.0, 4.0]
";

/// A scene file: camera, film, one mesh file with a grey material, `extra` appended.
fn scene_toml(mesh: &str, extra: &str) -> String {
    format!("{CAMERA_FILM}\n[[mesh]]\nfile = \"{mesh}\"\nmaterial = {{ kd = [0.7, 0.7, 0.7] }}\n{extra}")
}

impl Dir {
    /// The default valid scene: a floor and a wall lit by a point light.
    fn lit_room(&self) -> PathBuf {
        self.write("room.obj", OBJ_ROOM);
        self.write("scene.toml", scene_toml("room.obj", POINT_LIGHT))
    }
    /// Run `lightcuts render <args> <TINY>` and require success.
    fn render_ok(&self, args: &[&str]) -> Output {
        let mut all = vec!["render"];
        all.extend_from_slice(args);
        all.extend_from_slice(TINY);
        let out = self.run(&all);
        assert!(
            out.status.success(),
            "lightcuts {all:?} failed: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        out
    }
}

/// Read an EXR and check it is a sane render of `w × h`; returns it and its cut sizes.
fn check_exr(path: &Path, w: u32, h: u32) -> (lightcuts::image::Image, Vec<f32>) {
    let (image, aovs) = read_exr(path).unwrap();
    assert_eq!((image.width, image.height), (w, h));
    assert_eq!(image.pixels.len(), (w * h) as usize);
    assert!(image.pixels.iter().all(|p| p.is_finite()), "non-finite pixel");
    assert!(image.pixels.iter().all(|p| p.min_element() >= 0.0), "negative pixel");
    assert!(image.pixels.iter().any(|p| p.max_element() > 0.0), "all black");
    let cut = aovs
        .into_iter()
        .find(|(n, _)| n == "cut_size")
        .map(|(_, v)| v)
        .expect("no cut_size channel");
    assert_eq!(cut.len(), (w * h) as usize);
    assert!(cut.iter().all(|c| c.is_finite() && *c >= 0.0));
    (image, cut)
}

fn bits(image: &lightcuts::image::Image) -> Vec<u32> {
    image
        .pixels
        .iter()
        .flat_map(|p| p.to_array().map(f32::to_bits))
        .collect()
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

// ---------------------------------------------------------------- outputs

#[test]
fn exr_output_has_size_and_cut_size_channel() {
    let d = Dir::new();
    d.lit_room();
    d.render_ok(&["scene.toml", "-o", "out.exr"]);
    check_exr(&d.path("out.exr"), 16, 16);
    assert_eq!(d.files(), ["out.exr", "room.obj", "scene.toml"]);
}

#[test]
fn film_size_comes_from_the_scene() {
    let d = Dir::new();
    d.lit_room();
    let out = d.run(&[
        "render",
        "scene.toml",
        "-o",
        "out.exr",
        "--indirect",
        "100",
        "--spp",
        "1",
        "--quiet",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    check_exr(&d.path("out.exr"), 24, 20);
}

#[test]
fn png_output_is_written() {
    let d = Dir::new();
    d.lit_room();
    d.render_ok(&["scene.toml", "-o", "out.png", "--exposure", "1"]);
    let png = image::open(d.path("out.png")).unwrap().to_rgb8();
    assert_eq!(png.dimensions(), (16, 16));
    assert!(png.pixels().any(|p| p.0 != [0, 0, 0]), "all black");
}

#[test]
fn default_output_is_out_png() {
    let d = Dir::new();
    d.lit_room();
    d.render_ok(&["scene.toml"]);
    assert!(d.path("out.png").is_file());
}

#[test]
fn each_method_renders() {
    let d = Dir::new();
    d.lit_room();
    let mut images = Vec::new();
    for method in ["brute", "lightcuts", "mdlc"] {
        let out = format!("{method}.exr");
        let stats = format!("{method}.json");
        d.render_ok(&["scene.toml", "--method", method, "-o", &out, "--stats", &stats]);
        let (image, cut) = check_exr(&d.path(&out), 16, 16);
        let s = read_json(&d.path(&stats));
        assert_eq!(s["method"], method);
        assert!(cut.iter().any(|&c| c > 0.0), "{method}: no cut sizes");
        images.push(image);
    }
    // All three shade the same lights: mean brightness within 25% of brute force.
    let mean = |im: &lightcuts::image::Image| im.pixels.iter().map(|p| p.element_sum() as f64).sum::<f64>();
    let reference = mean(&images[0]);
    for (im, m) in images.iter().zip(["brute", "lightcuts", "mdlc"]).skip(1) {
        let rel = (mean(im) - reference).abs() / reference;
        assert!(rel < 0.25, "{m}: mean differs from brute force by {:.1}%", rel * 100.0);
    }
}

#[test]
fn builtin_cornell_box_renders_without_a_scene() {
    let d = Dir::new();
    d.render_ok(&["-o", "box.exr", "--stats", "s.json"]);
    check_exr(&d.path("box.exr"), 16, 16);
    let s = read_json(&d.path("s.json"));
    assert!(s["lights"]["total"].as_u64().unwrap() > 0);
}

#[test]
fn cut_image_is_written() {
    let d = Dir::new();
    d.lit_room();
    d.render_ok(&["scene.toml", "-o", "out.exr", "--cut-image", "cuts.png"]);
    let png = image::open(d.path("cuts.png")).unwrap().to_rgb8();
    assert_eq!(png.dimensions(), (16, 16));
    d.render_ok(&["scene.toml", "-o", "out.exr", "--cut-image", "cuts.exr"]);
    let (heat, aovs) = read_exr(&d.path("cuts.exr")).unwrap();
    assert_eq!((heat.width, heat.height), (16, 16));
    assert!(aovs.iter().any(|(n, _)| n == "cut_size"));
}

#[test]
fn stats_json_has_every_key() {
    let d = Dir::new();
    d.lit_room();
    d.render_ok(&[
        "scene.toml",
        "-o",
        "out.exr",
        "--stats",
        "stats.json",
        "--seed",
        "7",
        "--error",
        "0.05",
    ]);
    let s = read_json(&d.path("stats.json"));
    for key in [
        "method",
        "width",
        "height",
        "spp",
        "lights",
        "time_s",
        "cut_size",
        "shadow_rays",
        "peak_rss_bytes",
        "threads",
        "seed",
        "error",
        "max_cut",
        "skipped_degenerate_triangles",
        "render_stats",
    ] {
        assert!(s.get(key).is_some(), "stats has no `{key}`: {s}");
    }
    for key in ["omni", "oriented", "directional", "total", "vpl", "particle_paths"] {
        assert!(s["lights"][key].is_u64(), "stats.lights has no `{key}`: {s}");
    }
    for key in ["load", "bvh", "lights", "tree", "render", "total"] {
        let t = s["time_s"][key]
            .as_f64()
            .unwrap_or_else(|| panic!("stats.time_s has no `{key}`"));
        assert!((0.0..600.0).contains(&t), "time_s.{key} = {t}");
    }
    assert!(s["time_s"]["total"].as_f64() >= s["time_s"]["render"].as_f64());
    assert!(s["cut_size"]["mean"].is_number() && s["cut_size"]["max"].is_u64());
    assert_eq!(s["method"], "mdlc");
    assert_eq!(s["clamp_compensation"], true, "the default compensates: {s}");
    d.render_ok(&[
        "scene.toml",
        "-o",
        "out.exr",
        "--stats",
        "stats.json",
        "--no-clamp-compensation",
    ]);
    assert_eq!(read_json(&d.path("stats.json"))["clamp_compensation"], false);
    assert_eq!(
        (s["width"].as_u64(), s["height"].as_u64(), s["spp"].as_u64()),
        (Some(16), Some(16), Some(2))
    );
    assert_eq!(s["seed"], 7);
    assert_eq!(s["max_cut"], 1000);
    assert!((s["error"].as_f64().unwrap() - 0.05).abs() < 1e-6);
    assert!(s["threads"].as_u64().unwrap() >= 1);
    assert!(s["shadow_rays"].as_u64().unwrap() > 0);
    assert!(s["peak_rss_bytes"].as_u64().unwrap() > 1_000_000);
    // A point light and VPLs from 200 requested indirect lights.
    let l = &s["lights"];
    assert_eq!(l["omni"], 1);
    assert!(l["vpl"].as_u64().unwrap() > 0);
    assert_eq!(
        l["total"].as_u64().unwrap(),
        l["omni"].as_u64().unwrap() + l["oriented"].as_u64().unwrap() + l["directional"].as_u64().unwrap()
    );
    assert!(s["render_stats"].is_object());
    assert_eq!(s["render_stats"]["shadow_rays"], s["shadow_rays"]);
}

#[test]
fn scene_render_table_is_a_default_that_flags_override() {
    let d = Dir::new();
    d.write("room.obj", OBJ_ROOM);
    let render = "\n[render]\nmethod = \"lightcuts\"\nspp = 3\nseed = 5\nmax_cut = 50\n";
    d.write("scene.toml", scene_toml("room.obj", &format!("{POINT_LIGHT}{render}")));
    let base = [
        "render",
        "scene.toml",
        "--width",
        "8",
        "--height",
        "8",
        "--indirect",
        "50",
        "--quiet",
    ];
    let run = |extra: &[&str]| {
        let mut args = base.to_vec();
        args.extend_from_slice(extra);
        let out = d.run(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        read_json(&d.path("s.json"))
    };
    let s = run(&["-o", "a.exr", "--stats", "s.json"]);
    assert_eq!(
        (s["method"].as_str(), s["spp"].as_u64(), s["seed"].as_u64()),
        (Some("lightcuts"), Some(3), Some(5))
    );
    assert_eq!(s["max_cut"], 50);
    let s = run(&["-o", "a.exr", "--stats", "s.json", "--method", "mdlc", "--seed", "9"]);
    // The scene's spp still applies; the method and seed come from the flags.
    assert_eq!(
        (s["method"].as_str(), s["spp"].as_u64(), s["seed"].as_u64()),
        (Some("mdlc"), Some(3), Some(9))
    );
}

#[test]
fn default_spp_depends_on_method() {
    let d = Dir::new();
    d.lit_room();
    let common = [
        "render",
        "scene.toml",
        "--width",
        "4",
        "--height",
        "4",
        "--indirect",
        "20",
        "--quiet",
    ];
    for (method, spp) in [("lightcuts", 1), ("mdlc", 8), ("brute", 8)] {
        let mut args = common.to_vec();
        args.extend_from_slice(&["--method", method, "-o", "o.exr", "--stats", "s.json"]);
        let out = d.run(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        assert_eq!(read_json(&d.path("s.json"))["spp"], spp, "{method}");
    }
}

#[test]
fn thread_count_does_not_change_the_image() {
    let d = Dir::new();
    d.lit_room();
    d.render_ok(&["scene.toml", "--threads", "1", "-o", "t1.exr"]);
    d.render_ok(&["scene.toml", "--threads", "2", "-o", "t2.exr"]);
    let (a, ca) = check_exr(&d.path("t1.exr"), 16, 16);
    let (b, cb) = check_exr(&d.path("t2.exr"), 16, 16);
    assert_eq!(bits(&a), bits(&b), "pixels differ between 1 and 2 threads");
    assert_eq!(
        ca.iter().map(|c| c.to_bits()).collect::<Vec<_>>(),
        cb.iter().map(|c| c.to_bits()).collect::<Vec<_>>()
    );
}

#[test]
fn thread_count_does_not_change_the_builtin_box() {
    let d = Dir::new();
    for method in ["mdlc", "lightcuts"] {
        let (a, b) = (format!("{method}1.exr"), format!("{method}2.exr"));
        d.render_ok(&["--method", method, "--threads", "1", "-o", &a]);
        d.render_ok(&["--method", method, "--threads", "2", "-o", &b]);
        let (ia, ca) = check_exr(&d.path(&a), 16, 16);
        let (ib, cb) = check_exr(&d.path(&b), 16, 16);
        assert_eq!(bits(&ia), bits(&ib), "{method}: pixels differ between 1 and 2 threads");
        assert_eq!(ca, cb, "{method}: cut sizes differ");
    }
}

#[test]
fn summary_is_printed_unless_quiet() {
    let d = Dir::new();
    d.lit_room();
    let out = d.run(&[
        "render",
        "scene.toml",
        "--width",
        "8",
        "--height",
        "8",
        "--indirect",
        "50",
        "--spp",
        "1",
    ]);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(
        stderr.contains("lights") && stderr.contains("mean cut") && stderr.contains("shadow rays"),
        "{stderr}"
    );
    let quiet = d.render_ok(&["scene.toml"]);
    assert!(quiet.stderr.is_empty(), "{}", String::from_utf8_lossy(&quiet.stderr));
}

#[test]
fn help_lists_every_flag() {
    let d = Dir::new();
    let out = d.run(&["render", "--help"]);
    assert!(out.status.success());
    let help = String::from_utf8_lossy(&out.stdout);
    for flag in [
        "SCENE",
        "--method",
        "--width",
        "--height",
        "--spp",
        "--indirect",
        "--error",
        "--max-cut",
        "--seed",
        "--threads",
        "--output",
        "--stats",
        "--exposure",
        "--cut-image",
        "--area-samples",
        "--clamp",
        "--fast-rays",
        "--quiet",
        "brute",
        "lightcuts",
        "mdlc",
    ] {
        assert!(help.contains(flag), "--help does not mention {flag}:\n{help}");
    }
    for unit in [
        "pixels",
        "seconds",
        "stops",
        "default: out.png",
        "0.02",
        "1000",
        "20000",
        "1024",
        "0.05",
    ] {
        assert!(help.contains(unit), "--help does not mention `{unit}`:\n{help}");
    }
    assert!(d.run(&["--help"]).status.success());
}

// ---------------------------------------------------------------- bad input

#[test]
fn missing_scene_file() {
    let d = Dir::new();
    d.assert_fails(&["render", "nothere.toml", "-o", "out.exr"], &["nothere.toml"]);
}

#[test]
fn malformed_toml_names_the_line() {
    let d = Dir::new();
    d.write("room.obj", OBJ_ROOM);
    // Line 3 is broken.
    let toml =
        scene_toml("room.obj", POINT_LIGHT).replacen("look_at = [0.0, 0.5, 0.0]", "look_at = [0.0, 0.5, 0.0] 7", 1);
    assert_eq!(toml.lines().nth(2), Some("look_at = [0.0, 0.5, 0.0] 7"));
    d.write("scene.toml", &toml);
    let msg = d.assert_fails(&["render", "scene.toml", "-o", "out.exr"], &["scene.toml"]);
    assert!(
        msg.contains(":3") || msg.contains("line 3"),
        "no line number in `{msg}`"
    );
}

#[test]
fn unknown_toml_key_is_named() {
    let d = Dir::new();
    d.write("room.obj", OBJ_ROOM);
    let toml = scene_toml("room.obj", POINT_LIGHT).replacen("fov_y = 50.0", "fov_y = 50.0\nfocal_blur = 2.0", 1);
    d.write("scene.toml", &toml);
    d.assert_fails(
        &["render", "scene.toml", "-o", "out.exr"],
        &["scene.toml", "focal_blur"],
    );
}

#[test]
fn malformed_obj() {
    let d = Dir::new();
    d.write("bad.obj", "v 0 0 0\nv 1 0 0\nv 0 zz 1\nf 1 2 3\n");
    d.write("scene.toml", scene_toml("bad.obj", POINT_LIGHT));
    d.assert_fails(&["render", "scene.toml", "-o", "out.exr"], &["bad.obj"]);
}

#[test]
fn obj_with_out_of_range_index() {
    let d = Dir::new();
    d.write("bad.obj", "v 0 0 0\nv 1 0 0\nv 0 1 1\nf 1 2 7\n");
    d.write("scene.toml", scene_toml("bad.obj", POINT_LIGHT));
    d.assert_fails(&["render", "scene.toml", "-o", "out.exr"], &["bad.obj"]);
}

#[test]
fn malformed_mtl() {
    let d = Dir::new();
    d.write("bad.mtl", "newmtl grey\nKd 0.5 oops 0.5\n");
    d.write("m.obj", format!("mtllib bad.mtl\nusemtl grey\n{OBJ_ROOM}"));
    // No material in the scene file: the MTL's is used.
    let toml = format!("{CAMERA_FILM}\n[[mesh]]\nfile = \"m.obj\"\n{POINT_LIGHT}");
    d.write("scene.toml", &toml);
    d.assert_fails(&["render", "scene.toml", "-o", "out.exr"], &["bad.mtl"]);
}

#[test]
fn ply_with_nan_vertex() {
    let d = Dir::new();
    let ply = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
               element face 1\nproperty list uchar int vertex_indices\nend_header\n\
               0 0 0\n1 0 0\n0 nan 1\n3 0 1 2\n";
    d.write("nan.ply", ply);
    d.write("scene.toml", scene_toml("nan.ply", POINT_LIGHT));
    d.assert_fails(&["render", "scene.toml", "-o", "out.exr"], &["nan.ply"]);
}

#[test]
fn binary_ply_with_nan_vertex() {
    // ASCII PLY readers may reject the word `nan` outright; a binary file carries a real NaN.
    let d = Dir::new();
    let mut ply = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\n\
                    property float z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n"
        .to_vec();
    for v in [[0.0f32, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, f32::NAN, 1.0]] {
        v.iter().for_each(|c| ply.extend_from_slice(&c.to_le_bytes()));
    }
    ply.push(3);
    [0i32, 1, 2]
        .iter()
        .for_each(|i| ply.extend_from_slice(&i.to_le_bytes()));
    std::fs::write(d.path("nanbin.ply"), ply).unwrap();
    d.write("scene.toml", scene_toml("nanbin.ply", POINT_LIGHT));
    let msg = d.assert_fails(&["render", "scene.toml", "-o", "out.exr"], &["nanbin.ply"]);
    assert!(msg.contains("vertex"), "{msg}");
}

#[test]
fn scene_without_light() {
    let d = Dir::new();
    d.write("room.obj", OBJ_ROOM);
    d.write("scene.toml", scene_toml("room.obj", ""));
    let msg = d.assert_fails(&["render", "scene.toml", "-o", "out.exr"], &["scene.toml"]);
    assert!(msg.contains("light"), "{msg}");
}

#[test]
fn bad_render_table_method() {
    let d = Dir::new();
    d.write("room.obj", OBJ_ROOM);
    d.write(
        "scene.toml",
        scene_toml(
            "room.obj",
            &format!("{POINT_LIGHT}\n[render]\nmethod = \"pathtrace\"\n"),
        ),
    );
    d.assert_fails(&["render", "scene.toml", "-o", "out.exr"], &["scene.toml", "pathtrace"]);
}

#[test]
fn zero_width() {
    let d = Dir::new();
    d.lit_room();
    d.assert_fails(&["render", "scene.toml", "--width", "0", "-o", "out.exr"], &["--width"]);
}

#[test]
fn zero_spp() {
    let d = Dir::new();
    d.lit_room();
    d.assert_fails(&["render", "scene.toml", "--spp", "0", "-o", "out.exr"], &["--spp"]);
}

#[test]
fn other_bad_flags() {
    let d = Dir::new();
    d.lit_room();
    for (flag, value) in [
        ("--error", "1.5"),
        ("--error", "0"),
        ("--max-cut", "0"),
        ("--height", "0"),
    ] {
        d.assert_fails(&["render", "scene.toml", flag, value, "-o", "out.exr"], &[flag]);
    }
    d.assert_fails(
        &["render", "scene.toml", "--method", "path", "-o", "out.exr"],
        &["--method"],
    );
    d.assert_fails(&["render", "scene.toml", "--no-such-flag"], &["--no-such-flag"]);
    d.assert_fails(&[], &["subcommand"]);
}

#[test]
fn output_in_missing_directory() {
    let d = Dir::new();
    d.lit_room();
    d.assert_fails(&["render", "scene.toml", "-o", "nodir/out.exr"], &["nodir/out.exr"]);
    d.assert_fails(&["render", "scene.toml", "--stats", "nodir/s.json"], &["nodir/s.json"]);
    d.assert_fails(
        &["render", "scene.toml", "--cut-image", "nodir/c.png"],
        &["nodir/c.png"],
    );
}

#[test]
fn unsupported_output_extension() {
    let d = Dir::new();
    d.lit_room();
    let msg = d.assert_fails(&["render", "scene.toml", "-o", "out.bmp"], &["out.bmp"]);
    assert!(msg.contains(".exr") && msg.contains(".png"), "{msg}");
    d.assert_fails(
        &["render", "scene.toml", "-o", "out.exr", "--cut-image", "cuts.jpg"],
        &["cuts.jpg"],
    );
}

#[test]
fn same_file_for_two_outputs() {
    let d = Dir::new();
    d.lit_room();
    d.assert_fails(
        &["render", "scene.toml", "-o", "x.exr", "--cut-image", "x.exr"],
        &["x.exr"],
    );
}
