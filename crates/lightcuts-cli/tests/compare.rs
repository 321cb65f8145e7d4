//! End-to-end tests of `lightcuts compare`: images made in code are written
//! as EXR files into a temporary directory, the real binary compares them,
//! and its printed figures, `--json`, `--diff` and `--reference-out` files and
//! error messages are checked. One test reads the scenes' path-traced
//! references (PIZ-compressed half-float EXRs) when ../shared/scenes is there.

use lightcuts::image::{read_exr, write_exr, Image};
use lightcuts::math::Vec3;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn lightcuts(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lightcuts"))
        .args(args)
        .current_dir(dir)
        .output()
        .unwrap()
}

fn ok(dir: &Path, args: &[&str]) -> String {
    let out = lightcuts(dir, args);
    assert!(
        out.status.success(),
        "lightcuts {args:?} failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Run a command that must fail: exit status 2 and one line `lightcuts: error: ...`
/// naming every one of `needles`. Returns the message.
fn fails(dir: &Path, args: &[&str], needles: &[&str]) -> String {
    let out = lightcuts(dir, args);
    let stderr = String::from_utf8_lossy(&out.stderr).trim_end().to_string();
    assert_eq!(out.status.code(), Some(2), "lightcuts {args:?}: {stderr}");
    assert_eq!(stderr.lines().count(), 1, "not one line: {stderr}");
    assert!(stderr.starts_with("lightcuts: error: "), "{stderr}");
    assert!(!stderr.contains("internal error"), "{stderr}");
    for n in needles {
        assert!(stderr.contains(n), "`{stderr}` does not name `{n}`");
    }
    stderr
}

fn image(width: u32, height: u32, f: impl Fn(u32, u32) -> Vec3) -> Image {
    let pixels = (0..height)
        .flat_map(|y| (0..width).map(move |x| (x, y)))
        .map(|(x, y)| f(x, y))
        .collect();
    Image { width, height, pixels }
}

/// A smooth, coloured test pattern.
fn pattern(width: u32, height: u32) -> Image {
    image(width, height, |x, y| {
        let (u, v) = (x as f32 / width as f32, y as f32 / height as f32);
        Vec3::new(0.2 + u, 0.5 + 0.5 * v, 0.1 + u * v) * 2.0
    })
}

fn write(dir: &Path, name: &str, im: &Image) -> PathBuf {
    let p = dir.join(name);
    write_exr(&p, im, &[]).unwrap();
    p
}

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn num(v: &serde_json::Value) -> f64 {
    v.as_f64().unwrap_or_else(|| panic!("{v} is not a number"))
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn identical_images_agree_exactly() {
    let d = tempfile::tempdir().unwrap();
    write(d.path(), "ref.exr", &pattern(24, 16));
    write(d.path(), "test.exr", &pattern(24, 16));
    let text = ok(d.path(), &["compare", "ref.exr", "test.exr", "--json", "c.json"]);
    assert!(text.contains("mean radiance ratio  1.0000"), "{text}");
    let c = json(&d.path().join("c.json"));
    assert_eq!(c["size"], serde_json::json!([24, 16]));
    assert_eq!(c["pixels"], 24 * 16);
    assert_eq!(num(&c["mean_radiance_ratio"]), 1.0);
    assert_eq!(num(&c["relative_rmse"]), 0.0);
    assert_eq!(num(&c["within_10_percent"]), 1.0);
    for k in 0..3 {
        assert_eq!(num(&c["channel_mean_ratio"][k]), 1.0);
    }
}

#[test]
fn a_scaled_image_gives_the_scale() {
    let d = tempfile::tempdir().unwrap();
    let reference = pattern(20, 10);
    let mut test = reference.clone();
    // Blue is off by more: the per-channel ratios must see it, luminance only by its weight.
    test.pixels.iter_mut().for_each(|p| *p *= Vec3::new(0.8, 0.8, 0.4));
    write(d.path(), "ref.exr", &reference);
    write(d.path(), "test.exr", &test);
    ok(d.path(), &["compare", "ref.exr", "test.exr", "--json", "c.json"]);
    let c = json(&d.path().join("c.json"));
    let close = |v: &serde_json::Value, want: f64| {
        let got = num(v);
        assert!((got - want).abs() < 1e-5, "{got} vs {want}");
    };
    close(&c["channel_mean_ratio"][0], 0.8);
    close(&c["channel_mean_ratio"][1], 0.8);
    close(&c["channel_mean_ratio"][2], 0.4);
    let lum = |p: Vec3| 0.2126 * p.x as f64 + 0.7152 * p.y as f64 + 0.0722 * p.z as f64;
    let mean = |im: &Image| im.pixels.iter().map(|&p| lum(p)).sum::<f64>() / im.len() as f64;
    close(&c["mean_luminance"]["reference"], mean(&reference));
    close(&c["mean_radiance_ratio"], mean(&test) / mean(&reference));
    // Every pixel is at least 20% darker: none is within 10%.
    let within = |t: f64| {
        let n = reference
            .pixels
            .iter()
            .zip(&test.pixels)
            .filter(|(&r, &s)| (lum(s) - lum(r)).abs() <= t * lum(r))
            .count();
        n as f64 / reference.len() as f64
    };
    assert_eq!(num(&c["within_10_percent"]), 0.0);
    close(&c["within_25_percent"], within(0.25));
    let rmse = (reference
        .pixels
        .iter()
        .zip(&test.pixels)
        .map(|(&r, &s)| (lum(s) - lum(r)).powi(2))
        .sum::<f64>()
        / reference.len() as f64)
        .sqrt();
    close(&c["relative_rmse"], rmse / mean(&reference));
}

#[test]
fn sizes_must_match() {
    let d = tempfile::tempdir().unwrap();
    write(d.path(), "ref.exr", &pattern(24, 16));
    write(d.path(), "test.exr", &pattern(16, 24));
    let before = files(d.path());
    let msg = fails(
        d.path(),
        &["compare", "ref.exr", "test.exr", "--json", "c.json", "--diff", "d.png"],
        &["ref.exr", "24x16", "test.exr", "16x24"],
    );
    assert!(msg.contains("size"), "{msg}");
    assert_eq!(files(d.path()), before, "files left behind");
    // --downsample must divide the reference.
    fails(
        d.path(),
        &["compare", "ref.exr", "test.exr", "--downsample", "5"],
        &["--downsample 5", "ref.exr", "24x16"],
    );
    fails(
        d.path(),
        &["compare", "ref.exr", "test.exr", "--downsample", "0"],
        &["0"],
    );
}

#[test]
fn unreadable_inputs_and_bad_outputs_are_errors() {
    let d = tempfile::tempdir().unwrap();
    write(d.path(), "ref.exr", &pattern(8, 8));
    std::fs::write(d.path().join("junk.exr"), b"not an exr").unwrap();
    fails(d.path(), &["compare", "ref.exr", "missing.exr"], &["missing.exr"]);
    fails(d.path(), &["compare", "junk.exr", "ref.exr"], &["junk.exr"]);
    fails(
        d.path(),
        &["compare", "ref.exr", "ref.exr", "--diff", "d.jpg"],
        &["--diff", "d.jpg"],
    );
    fails(
        d.path(),
        &["compare", "ref.exr", "ref.exr", "--reference-out", "r.png"],
        &["--reference-out", "r.png"],
    );
    fails(
        d.path(),
        &["compare", "ref.exr", "ref.exr", "--json", "ref.exr"],
        &["ref.exr", "--json"],
    );
    fails(
        d.path(),
        &["compare", "ref.exr", "ref.exr", "--json", "no-such-dir/c.json"],
        &["--json", "c.json"],
    );
    assert_eq!(files(d.path()), ["junk.exr", "ref.exr"]);
}

#[test]
fn downsample_box_filters_the_reference() {
    let d = tempfile::tempdir().unwrap();
    // Each 3x3 block of the reference averages to the test's pixel, but no reference pixel equals it.
    let test = pattern(10, 6);
    let reference = image(30, 18, |x, y| {
        let p = test.get(x / 3, y / 3);
        let offset = (x % 3) as f32 - 1.0 + ((y % 3) as f32 - 1.0) * 0.5;
        p * (1.0 + 0.3 * offset)
    });
    write(d.path(), "ref.exr", &reference);
    write(d.path(), "test.exr", &test);
    let text = ok(
        d.path(),
        &[
            "compare",
            "ref.exr",
            "test.exr",
            "--downsample",
            "3",
            "--json",
            "c.json",
            "--reference-out",
            "ref-small.exr",
        ],
    );
    assert!(text.contains("30x18, box-filtered 3x3 to 10x6"), "{text}");
    let c = json(&d.path().join("c.json"));
    assert_eq!(c["reference_size"], serde_json::json!([30, 18]));
    assert_eq!(c["downsample"], 3);
    assert!((num(&c["mean_radiance_ratio"]) - 1.0).abs() < 1e-6, "{c}");
    assert!(num(&c["relative_rmse"]) < 1e-6, "{c}");
    let (small, _) = read_exr(&d.path().join("ref-small.exr")).unwrap();
    assert_eq!((small.width, small.height), (10, 6));
    for (a, b) in small.pixels.iter().zip(&test.pixels) {
        assert!((*a - *b).abs().max_element() < 1e-5, "{a} vs {b}");
    }
    // Without the filter the sizes differ.
    fails(d.path(), &["compare", "ref.exr", "test.exr"], &["30x18", "10x6"]);
}

#[test]
fn diff_image_shows_where_and_which_way() {
    let d = tempfile::tempdir().unwrap();
    let reference = image(6, 2, |_, _| Vec3::ONE);
    // Left third equal, middle brighter, right third darker.
    let test = image(6, 2, |x, _| Vec3::splat([1.0, 1.0, 2.0, 2.0, 0.5, 0.5][x as usize]));
    write(d.path(), "ref.exr", &reference);
    write(d.path(), "test.exr", &test);
    ok(d.path(), &["compare", "ref.exr", "test.exr", "--diff", "d.png"]);
    let png = image::open(d.path().join("d.png")).unwrap().to_rgb8();
    assert_eq!(png.dimensions(), (6, 2));
    assert_eq!(png.get_pixel(0, 1).0, [255, 255, 255]);
    let [r, g, b] = png.get_pixel(2, 0).0;
    assert!(r > 150 && g < 80 && b < 120, "brighter is red: {r} {g} {b}");
    let [r, g, b] = png.get_pixel(5, 1).0;
    assert!(b > 200 && r < 150, "darker is blue: {r} {g} {b}");
    // The EXR form keeps the signed relative differences.
    ok(d.path(), &["compare", "ref.exr", "test.exr", "--diff", "d.exr"]);
    let (_, aovs) = read_exr(&d.path().join("d.exr")).unwrap();
    let rel = &aovs.iter().find(|(n, _)| n == "relative_difference").unwrap().1;
    assert_eq!(rel[..6], [0.0, 0.0, 1.0, 1.0, -0.5, -0.5]);
}

/// A floor and a back wall lit by a point light (no emitter in view, so the
/// image is smooth and the mean does not hinge on a few very bright pixels).
const ROOM_OBJ: &str =
    "v -1 0 -1\nv -1 0 1\nv 1 0 1\nv 1 0 -1\nv -1 2 -1\nv 1 2 -1\nf 1 2 3\nf 1 3 4\nf 1 4 6\nf 1 6 5\n";
const ROOM_TOML: &str = "\
[camera]
position = [0.0, 1.0, 3.0]
look_at = [0.0, 0.5, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 50.0

[[mesh]]
file = \"room.obj\"
material = { kd = [0.7, 0.6, 0.5] }

[[light]]
type = \"point\"
position = [0.0, 1.5, 0.5]
intensity = [4.0, 4.0, 4.0]
";

#[test]
fn renders_at_two_sizes_agree() {
    let d = tempfile::tempdir().unwrap();
    std::fs::write(d.path().join("room.obj"), ROOM_OBJ).unwrap();
    std::fs::write(d.path().join("room.toml"), ROOM_TOML).unwrap();
    let render = |out: &str, side: &str, spp: &str| {
        let args = [
            "render",
            "room.toml",
            "-o",
            out,
            "--width",
            side,
            "--height",
            side,
            "--spp",
            spp,
            "--indirect",
            "500",
            "--quiet",
        ];
        ok(d.path(), &args);
    };
    // The same gather points per small pixel: 4 big pixels at 2 each, or one small at 8.
    render("big.exr", "48", "2");
    render("small.exr", "24", "8");
    ok(
        d.path(),
        &[
            "compare",
            "big.exr",
            "small.exr",
            "--downsample",
            "2",
            "--json",
            "c.json",
        ],
    );
    let c = json(&d.path().join("c.json"));
    let ratio = num(&c["mean_radiance_ratio"]);
    assert!((ratio - 1.0).abs() < 0.03, "mean radiance ratio {ratio}");
    assert!(num(&c["within_25_percent"]) > 0.9, "{c}");
    // A brighter copy is seen as brighter, by exactly its factor.
    let (mut im, _) = read_exr(&d.path().join("small.exr")).unwrap();
    im.pixels.iter_mut().for_each(|p| *p *= 1.5);
    write(d.path(), "bright.exr", &im);
    ok(
        d.path(),
        &[
            "compare",
            "big.exr",
            "bright.exr",
            "--downsample",
            "2",
            "--json",
            "c.json",
        ],
    );
    let bright = num(&json(&d.path().join("c.json"))["mean_radiance_ratio"]);
    assert!((bright / ratio - 1.5).abs() < 1e-4, "{bright} vs {ratio}");
}

/// The scenes' path-traced references: RGB half floats, PIZ-compressed.
#[test]
fn path_traced_references_are_read() {
    let scenes = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/scenes");
    if !scenes.is_dir() {
        eprintln!("skipping: {} not found", scenes.display());
        return;
    }
    let sizes = [
        ("country-kitchen", 1280, 720),
        ("breakfast-room", 1280, 720),
        ("modern-hall", 1024, 1024),
        ("veach-ajar", 1280, 720),
        ("coffee-maker", 800, 1000),
    ];
    let d = tempfile::tempdir().unwrap();
    let mut seen = 0;
    for (name, w, h) in sizes {
        let path = scenes.join(name).join("pbrt/TungstenRender.exr");
        if !path.is_file() {
            eprintln!("skipping {name}: {} not found", path.display());
            continue;
        }
        seen += 1;
        let (im, _) = read_exr(&path).unwrap();
        assert_eq!((im.width, im.height), (w, h), "{name}");
        assert!(
            im.pixels.iter().all(|p| p.is_finite() && p.min_element() >= 0.0),
            "{name}"
        );
        // A half-float image of a lit room: most pixels are lit, none absurdly bright.
        let lit = im.pixels.iter().filter(|p| p.max_element() > 1e-3).count();
        assert!(lit * 2 > im.len(), "{name}: {lit} lit pixels");
        assert!(im.pixels.iter().all(|p| p.max_element() < 65_504.0), "{name}");

        // Compared with itself, box-filtered: the mean luminance is kept.
        let (sw, sh) = (w / 4, h / 4);
        let small = box_filter(&im, 4);
        let test = write(d.path(), "small.exr", &small);
        let p = path.to_str().unwrap();
        let t = test.to_str().unwrap();
        ok(d.path(), &["compare", p, t, "--downsample", "4", "--json", "c.json"]);
        let c = json(&d.path().join("c.json"));
        assert_eq!(c["size"], serde_json::json!([sw, sh]), "{name}");
        assert!((num(&c["mean_radiance_ratio"]) - 1.0).abs() < 1e-6, "{name}: {c}");
        assert!(num(&c["relative_rmse"]) < 1e-6, "{name}: {c}");
    }
    if seen == 0 {
        eprintln!("skipping: no TungstenRender.exr under {}", scenes.display());
    }
}

/// A box filter written independently of the binary's, for the test above.
fn box_filter(im: &Image, n: u32) -> Image {
    image(im.width / n, im.height / n, |x, y| {
        let mut sum = Vec3::ZERO;
        for dy in 0..n {
            for dx in 0..n {
                sum += im.get(x * n + dx, y * n + dy);
            }
        }
        sum / (n * n) as f32
    })
}
