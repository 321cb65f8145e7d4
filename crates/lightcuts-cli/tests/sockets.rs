//! End-to-end tests of `lightcuts render --socket NAME=VARIANT`: a small
//! Cornell-like box with two sockets under its light renders differently
//! with the empty and the "blocks" variants, the stats report the choice, and
//! a bad choice exits with status 2 and one line listing the valid names.

mod common;

use common::Dir;

const TINY: &[&str] = &["--indirect", "300", "--spp", "2", "--seed", "7", "--quiet"];

/// A unit Cornell-like box (walls facing in, an emitting quad under the ceiling).
const ROOM_OBJ: &str = "mtllib room.mtl\n\
v 0 0 0\nv 0 0 1\nv 1 0 1\nv 1 0 0\n\
v 0 1 0\nv 1 1 0\nv 1 1 1\nv 0 1 1\n\
v 0.4 0.999 0.4\nv 0.6 0.999 0.4\nv 0.6 0.999 0.6\nv 0.4 0.999 0.6\n\
usemtl white\nf 1 2 3 4\nf 5 6 7 8\nf 2 8 7 3\n\
usemtl red\nf 1 5 8 2\n\
usemtl green\nf 4 3 7 6\n\
usemtl light\nf 9 10 11 12\n";
const ROOM_MTL: &str = "newmtl white\nKd 0.7 0.7 0.7\nnewmtl red\nKd 0.7 0.1 0.1\nnewmtl green\nKd 0.1 0.7 0.1\n\
newmtl light\nKd 0 0 0\nKe 30 30 30\n";
/// The unit cube [0, 1]³.
const CUBE_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\n\
f 1 4 3 2\nf 5 6 7 8\nf 1 5 8 4\nf 2 3 7 6\nf 1 2 6 5\nf 4 8 7 3\n";

const SCENE: &str = r#"
[camera]
position = [0.5, 0.5, -1.4]
look_at = [0.5, 0.5, 0.5]
fov_y = 40

[film]
width = 32
height = 32

[[mesh]]
file = "room.obj"

[[socket]]
name = "left"
min = [0.15, 0, 0.3]
max = [0.45, 0.6, 0.6]
[[socket.variant]]
name = "blocks"
[[socket.variant.mesh]]
file = "cube.obj"
transform = { scale = [0.25, 0.55, 0.25], translate = [0.17, 0, 0.32] }
material = { kd = 0.7, two_sided = true }

[[socket]]
name = "right"
min = [0.55, 0, 0.4]
max = [0.85, 0.3, 0.7]
[[socket.variant]]
name = "blocks"
[[socket.variant.mesh]]
file = "cube.obj"
transform = { scale = 0.25, translate = [0.57, 0, 0.42] }
material = { kd = 0.7, two_sided = true }
"#;

fn room() -> Dir {
    let d = Dir::new();
    d.write("room.obj", ROOM_OBJ);
    d.write("room.mtl", ROOM_MTL);
    d.write("cube.obj", CUBE_OBJ);
    d.write("scene.toml", SCENE);
    d
}

/// Render with `extra` flags; the image and the stats JSON.
fn render(d: &Dir, out: &str, extra: &[&str]) -> (lightcuts::image::Image, serde_json::Value) {
    let stats = format!("{out}.json");
    let mut args = vec!["render", "scene.toml", "-o", out, "--stats", &stats];
    args.extend_from_slice(TINY);
    args.extend_from_slice(extra);
    let o = d.run(&args);
    assert!(o.status.success(), "{args:?}: {}", String::from_utf8_lossy(&o.stderr));
    let (img, _) = lightcuts::image::read_exr(&d.path(out)).unwrap();
    let json = serde_json::from_str(&std::fs::read_to_string(d.path(&stats)).unwrap()).unwrap();
    (img, json)
}

fn mean(img: &lightcuts::image::Image) -> f64 {
    img.pixels.iter().map(|p| (p.x + p.y + p.z) as f64).sum::<f64>() / img.pixels.len() as f64
}

#[test]
fn blocks_in_the_sockets_change_the_image() {
    let d = room();
    let (empty, es) = render(&d, "empty.exr", &[]);
    let (blocks, bs) = render(
        &d,
        "blocks.exr",
        &["--socket", "left=blocks", "--socket", "right=blocks"],
    );
    let (half, hs) = render(&d, "half.exr", &["--socket", "right=blocks", "--socket", "left=empty"]);
    assert_eq!(es["sockets"], serde_json::json!({"left": "empty", "right": "empty"}));
    assert_eq!(bs["sockets"], serde_json::json!({"left": "blocks", "right": "blocks"}));
    assert_eq!(hs["sockets"], serde_json::json!({"left": "empty", "right": "blocks"}));
    let tris = |s: &serde_json::Value| s["triangles"].as_u64().unwrap();
    assert_eq!(tris(&bs), tris(&es) + 24);
    assert_eq!(tris(&hs), tris(&es) + 12);
    assert!(mean(&empty) > 0.0 && mean(&empty).is_finite());
    // Every image differs from the others by more than noise would at one seed.
    for (a, b, what) in [
        (&empty, &blocks, "empty/blocks"),
        (&empty, &half, "empty/half"),
        (&half, &blocks, "half/blocks"),
    ] {
        let diff: f64 = a
            .pixels
            .iter()
            .zip(&b.pixels)
            .map(|(p, q)| ((p.x - q.x).abs() + (p.y - q.y).abs() + (p.z - q.z).abs()) as f64)
            .sum::<f64>()
            / a.pixels.len() as f64;
        assert!(
            diff > 0.01 * mean(&empty),
            "{what}: mean difference {diff} of mean {}",
            mean(&empty)
        );
    }
    // The same choice renders the same image.
    let (again, _) = render(
        &d,
        "again.exr",
        &["--socket", "left=blocks", "--socket", "right=blocks"],
    );
    assert_eq!(again.pixels, blocks.pixels);
}

#[test]
fn a_bad_socket_choice_exits_2_listing_the_names() {
    let d = room();
    fn with(s: &str) -> Vec<&str> {
        let out = ["-o", "x.exr"];
        let mut a = vec!["render", "scene.toml", "--socket", s];
        a.extend_from_slice(&out);
        a.extend_from_slice(TINY);
        a
    }
    d.assert_fails(&with("left=chair"), &["`chair`", "`left`", "empty, blocks"]);
    d.assert_fails(&with("middle=blocks"), &["`middle`", "left, right"]);
    d.assert_fails(&with("left"), &["NAME=VARIANT"]);
    let mut twice = with("left=blocks");
    twice.extend_from_slice(&["--socket", "left=empty"]);
    d.assert_fails(&twice, &["`left`", "more than once"]);
    // A scene without sockets.
    d.assert_fails(
        &["render", "--socket", "left=blocks", "-o", "x.exr", "--quiet"],
        &["no sockets"],
    );
    let help = d.run(&["render", "--help"]);
    let text = String::from_utf8_lossy(&help.stdout);
    assert!(text.contains("--socket <NAME=VARIANT>"), "{text}");
}
