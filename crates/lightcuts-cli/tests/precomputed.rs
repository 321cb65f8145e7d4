//! End-to-end tests of Precomputed MDLC on the command line:
//! `lightcuts precompute SCENE --cache DIR` writes `DIR/precomputed.lcpc`, and
//! `lightcuts render SCENE --cache DIR --socket NAME=VARIANT ...` renders a
//! filling of the sockets from it (method pmdlc). A cache made for other
//! inputs, from another format version, truncated or corrupt is refused with
//! exit status 2 and one line naming the difference; socket content is not
//! part of the cache; the image does not depend on `--threads`.

mod common;

use common::Dir;
use std::path::Path;
use std::process::Output;

/// Small settings that keep every run well under a second.
const TINY: &[&str] = &[
    "--width",
    "32",
    "--height",
    "32",
    "--spp",
    "2",
    "--indirect",
    "2000",
    "-q",
];

/// The built-in box with the sockets `short` and `tall`.
const SOCKETS: &str = "builtin:cornell-sockets";

impl Dir {
    /// Run `lightcuts <args> <extra>` with [`TINY`] and require success.
    fn run_ok(&self, args: &[&str], extra: &[&str]) -> Output {
        let mut all = with_tiny(args);
        all.extend_from_slice(extra);
        let out = self.run(&all);
        assert!(
            out.status.success(),
            "lightcuts {all:?} failed: {:?}: {}",
            out.status,
            String::from_utf8_lossy(&out.stderr)
        );
        out
    }
    /// `lightcuts precompute SCENE --cache CACHE <TINY> <extra>`.
    fn precompute(&self, scene: &str, cache: &str, extra: &[&str]) -> Output {
        let mut args = vec!["precompute", scene, "--cache", cache];
        args.extend_from_slice(extra);
        self.run_ok(&args, &[])
    }
}

/// `args` followed by those [`TINY`] flags that `args` does not give itself
/// (clap refuses a flag given twice).
fn with_tiny<'a>(args: &[&'a str]) -> Vec<&'a str> {
    let mut all = args.to_vec();
    let mut i = 0;
    while i < TINY.len() {
        let n = if TINY.get(i + 1).is_some_and(|v| !v.starts_with('-')) {
            2
        } else {
            1
        };
        if !args.contains(&TINY[i]) {
            all.extend_from_slice(&TINY[i..i + n]);
        }
        i += n;
    }
    all
}

/// [`Dir::assert_fails`] of `lightcuts <args>` with [`TINY`].
fn assert_fails(dir: &Dir, args: &[&str], needles: &[&str]) -> String {
    dir.assert_fails(&with_tiny(args), needles)
}

fn read_json(path: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

fn pixels(path: &Path) -> Vec<f32> {
    let (img, _) = lightcuts::image::read_exr(path).unwrap();
    assert_eq!((img.width, img.height), (32, 32));
    img.pixels.iter().flat_map(|p| p.to_array()).collect()
}

// ------------------------------------------------------------- the TOML scene

/// A floor (y = 0, facing +y) and a back wall (z = `wall_z`, facing +z).
fn room_obj(wall_z: f32) -> String {
    format!(
        "v -1 0 {wall_z}\nv -1 0 1\nv 1 0 1\nv 1 0 {wall_z}\nv -1 2 {wall_z}\nv 1 2 {wall_z}\n\
         f 1 2 3\nf 1 3 4\nf 1 4 6\nf 1 6 5\n"
    )
}

/// The unit cube [0, 1]³.
const CUBE_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
f 1 4 3 2\nf 5 6 7 8\nf 1 5 8 4\nf 2 3 7 6\nf 1 2 6 5\nf 4 8 7 3\n";

/// What a variant of [`scene_toml`] changes.
struct Room<'a> {
    /// Camera position, z.
    camera_z: f32,
    /// The static mesh file.
    mesh: &'a str,
    /// Grey level of the static material.
    kd: f32,
    /// Grey level of the socket variant's material.
    variant_kd: f32,
}

const ROOM: Room = Room {
    camera_z: 3.0,
    mesh: "room.obj",
    kd: 0.7,
    variant_kd: 0.7,
};

/// A camera, a film, a floor and wall, a point light and a socket `box`
/// with the variant `cube` (a 0.5 cube on the floor).
fn scene_toml(r: &Room) -> String {
    format!(
        r#"
[camera]
position = [0.0, 1.0, {cz:.3}]
look_at = [0.0, 0.3, 0.0]
up = [0.0, 1.0, 0.0]
fov_y = 50.0

[film]
width = 32
height = 32

[[mesh]]
file = "{mesh}"
material = {{ kd = [{kd:.3}, {kd:.3}, {kd:.3}] }}

[[light]]
type = "point"
position = [0.0, 1.5, 0.5]
intensity = [4.0, 4.0, 4.0]

[[socket]]
name = "box"
min = [-0.4, 0.0, -0.4]
max = [0.4, 0.6, 0.4]
[[socket.variant]]
name = "cube"
[[socket.variant.mesh]]
file = "cube.obj"
transform = {{ scale = 0.5, translate = [-0.25, 0.0, -0.25] }}
material = {{ kd = {vkd:.3}, two_sided = true }}
"#,
        cz = r.camera_z,
        mesh = r.mesh,
        kd = r.kd,
        vkd = r.variant_kd,
    )
}

/// A directory with the meshes, `scene.toml` (= [`ROOM`]) and its cache in `cache/`.
fn room_with_cache() -> Dir {
    let d = Dir::new();
    d.write("room.obj", room_obj(-1.0));
    d.write("moved.obj", room_obj(-1.2));
    d.write("cube.obj", CUBE_OBJ);
    d.write("scene.toml", scene_toml(&ROOM));
    d.precompute("scene.toml", "cache", &[]);
    assert!(d.path("cache/precomputed.lcpc").is_file());
    d
}

// ---------------------------------------------------------------------- tests

#[test]
fn precompute_then_render_a_filling() {
    let d = Dir::new();
    d.precompute(SOCKETS, "cache", &["--stats", "pre.json"]);
    let cache = d.path("cache/precomputed.lcpc");
    assert!(cache.is_file());
    let pre = read_json(&d.path("pre.json"));
    assert!(pre["precompute"].is_object(), "{pre}");
    assert_eq!(pre["method"], "precompute", "{pre}");
    assert_eq!(pre["sockets"], serde_json::json!(["short", "tall"]), "{pre}");
    assert_eq!(
        d.files(),
        ["cache", "pre.json"],
        "precompute writes nothing but the cache and the stats"
    );

    d.run_ok(
        &[
            "render",
            SOCKETS,
            "--cache",
            "cache",
            "--socket",
            "short=lamp",
            "--socket",
            "tall=block",
            "-o",
            "out.exr",
            "--stats",
            "out.json",
        ],
        &[],
    );
    let px = pixels(&d.path("out.exr"));
    assert!(px.iter().all(|v| v.is_finite() && *v >= 0.0), "bad pixel");
    assert!(px.iter().any(|v| *v > 0.0), "all black");
    let st = read_json(&d.path("out.json"));
    assert_eq!(st["method"], "pmdlc", "{st}");
    assert_eq!(st["clamp_compensation"], false, "pmdlc never compensates: {st}");
    assert_eq!(
        st["sockets"],
        serde_json::json!({"short": "lamp", "tall": "block"}),
        "{st}"
    );
    let p = &st["pmdlc"];
    assert!(p.is_object(), "{st}");
    for key in [
        "cut_reconstruction",
        "visibility_resolution",
        "socket_pixels",
        "dynamic_refinement",
        "cache_bytes",
    ] {
        assert!(p[key].is_number(), "pmdlc.{key} missing: {p}");
    }
    assert_eq!(
        p["cache_bytes"].as_u64(),
        Some(std::fs::metadata(&cache).unwrap().len()),
        "{p}"
    );
}

#[test]
fn a_cache_for_other_settings_is_refused() {
    let d = Dir::new();
    d.precompute(SOCKETS, "cache", &[]);
    let render = |extra: &[&'static str]| {
        let mut a = vec![
            "render",
            SOCKETS,
            "--cache",
            "cache",
            "--socket",
            "short=block",
            "-o",
            "x.exr",
            "--stats",
            "x.json",
        ];
        a.extend_from_slice(extra);
        a
    };
    assert_fails(&d, &render(&["--error", "0.05"]), &["another epsilon", "precompute"]);
    // --width replaces TINY's.
    assert_fails(&d, &render(&["--width", "16"]), &["another image size", "16x32"]);
    // The same settings render.
    d.run_ok(&render(&[]), &[]);
    assert!(d.path("x.exr").is_file());
}

#[test]
fn a_cache_for_another_camera_or_scene_is_refused_a_material_edit_is_not() {
    let d = room_with_cache();
    let render_scene = |name: &str, toml: String| {
        d.write(name, toml);
        let args = [
            "render", name, "--cache", "cache", "--socket", "box=cube", "-o", "x.exr",
        ];
        args.map(str::to_string)
    };
    let cases = [
        ("camera.toml", Room { camera_z: 3.5, ..ROOM }, "another camera"),
        (
            "geometry.toml",
            Room {
                mesh: "moved.obj",
                ..ROOM
            },
            "another scene",
        ),
    ];
    for (name, room, needle) in cases {
        let args = render_scene(name, scene_toml(&room));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        assert_fails(&d, &args, &[needle, "re-run precompute"]);
    }
    // A static material edit is not refused: it is re-shaded from the cache.
    let args = render_scene("material.toml", scene_toml(&Room { kd: 0.4, ..ROOM }));
    let mut args: Vec<&str> = args.iter().map(String::as_str).collect();
    args.extend(["--stats", "m.json"]);
    d.run_ok(&args, &[]);
    let stats = std::fs::read_to_string(d.path("m.json")).unwrap();
    assert!(stats.contains("\"materials_edited\": 1"), "{stats}");
    // The scene it was made for renders.
    d.run_ok(
        &[
            "render",
            "scene.toml",
            "--cache",
            "cache",
            "--socket",
            "box=cube",
            "-o",
            "x.exr",
        ],
        &[],
    );
    assert!(d.path("x.exr").is_file());
}

#[test]
fn a_damaged_cache_is_refused() {
    let d = Dir::new();
    d.precompute(SOCKETS, "cache", &[]);
    let good = std::fs::read(d.path("cache/precomputed.lcpc")).unwrap();
    assert!(good.len() > 64, "cache of {} bytes", good.len());
    let damaged = |dir: &str, bytes: &[u8]| {
        std::fs::create_dir(d.path(dir)).unwrap();
        std::fs::write(d.path(dir).join("precomputed.lcpc"), bytes).unwrap();
    };
    let mut version = good.clone();
    version[8..12].copy_from_slice(&99u32.to_le_bytes());
    damaged("version", &version);
    damaged("truncated", &good[..good.len() / 2]);
    let mut flipped = good.clone();
    flipped[good.len() / 2] ^= 0xff;
    damaged("flipped", &flipped);

    let render = |cache: &'static str| {
        [
            "render",
            SOCKETS,
            "--cache",
            cache,
            "--socket",
            "tall=board",
            "-o",
            "x.exr",
            "--stats",
            "x.json",
        ]
    };
    assert_fails(&d, &render("version"), &["format version", "99", "precomputed.lcpc"]);
    assert_fails(&d, &render("truncated"), &["truncated", "precomputed.lcpc"]);
    assert_fails(&d, &render("flipped"), &["corrupt|CRC|checksum", "precomputed.lcpc"]);
    assert_fails(&d, &render("missing"), &["missing/precomputed.lcpc"]);
    assert!(!d.path("missing").exists(), "render created the cache directory");
    // The intact cache still renders.
    d.run_ok(&render("cache"), &[]);
}

#[test]
fn pmdlc_and_cache_go_together() {
    let d = Dir::new();
    d.precompute(SOCKETS, "cache", &[]);
    assert_fails(
        &d,
        &["render", SOCKETS, "--method", "pmdlc", "-o", "x.exr"],
        &["pmdlc", "--cache"],
    );
    assert_fails(
        &d,
        &["render", SOCKETS, "--method", "mdlc", "--cache", "cache", "-o", "x.exr"],
        &["--cache", "pmdlc", "mdlc"],
    );
    // --method pmdlc with --cache is the same as --cache alone.
    d.run_ok(
        &[
            "render", SOCKETS, "--method", "pmdlc", "--cache", "cache", "-o", "a.exr",
        ],
        &[],
    );
    d.run_ok(&["render", SOCKETS, "--cache", "cache", "-o", "b.exr"], &[]);
    assert_eq!(pixels(&d.path("a.exr")), pixels(&d.path("b.exr")));
}

#[test]
fn socket_content_is_not_part_of_the_cache() {
    let d = room_with_cache();
    d.write(
        "dark.toml",
        scene_toml(&Room {
            variant_kd: 0.1,
            ..ROOM
        }),
    );
    for (scene, out) in [("scene.toml", "light.exr"), ("dark.toml", "dark.exr")] {
        d.run_ok(
            &["render", scene, "--cache", "cache", "--socket", "box=cube", "-o", out],
            &[],
        );
    }
    let (light, dark) = (pixels(&d.path("light.exr")), pixels(&d.path("dark.exr")));
    assert!(dark.iter().all(|v| v.is_finite() && *v >= 0.0), "bad pixel");
    let sum = |v: &[f32]| v.iter().map(|&x| f64::from(x)).sum::<f64>();
    assert!(
        sum(&dark) < sum(&light),
        "the darker cube does not darken the image: {} vs {}",
        sum(&dark),
        sum(&light)
    );
}

#[test]
fn the_image_does_not_depend_on_threads() {
    let d = Dir::new();
    for t in ["1", "2"] {
        let cache = format!("cache{t}");
        let out = format!("out{t}.exr");
        d.precompute(SOCKETS, &cache, &["--threads", t]);
        d.run_ok(
            &[
                "render",
                SOCKETS,
                "--cache",
                &cache,
                "--socket",
                "short=lamp",
                "--socket",
                "tall=block",
                "--threads",
                t,
                "-o",
                &out,
            ],
            &[],
        );
    }
    let a = std::fs::read(d.path("out1.exr")).unwrap();
    let b = std::fs::read(d.path("out2.exr")).unwrap();
    assert!(a == b, "--threads 1 and 2 give different images");
}
