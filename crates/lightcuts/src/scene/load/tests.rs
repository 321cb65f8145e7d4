//! Tests of scene loading. Each writes its small scene, mesh, material and
//! texture files into a temp dir.

use super::*;
use std::fs;
use tempfile::TempDir;

const CAMERA: &str = "[camera]\nposition = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n";
const LIGHT: &str = "[[light]]\ntype = \"point\"\nposition = [0, 2, 2]\nintensity = [10, 10, 10]\n";

/// A unit right triangle in the z = 0 plane, CCW seen from +z.
const TRI_OBJ: &str = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n";

fn write(dir: &TempDir, name: &str, text: impl AsRef<[u8]>) -> std::path::PathBuf {
    let p = dir.path().join(name);
    fs::write(&p, text).unwrap();
    p
}

/// A scene file `scene.toml` with the camera, a point light and `body`.
fn scene_with(dir: &TempDir, body: &str) -> std::path::PathBuf {
    write(dir, "scene.toml", format!("{CAMERA}\n{LIGHT}\n{body}"))
}

fn load_err(path: &Path) -> String {
    match load(path) {
        Ok(_) => panic!("{} loaded but should not have", path.display()),
        Err(e) => e.to_string(),
    }
}

fn parse_line(e: &Error) -> Option<usize> {
    match e {
        Error::Parse { line, .. } => *line,
        _ => None,
    }
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).length() < 1e-5 * (1.0 + b.length())
}

#[test]
fn obj_mtl_with_texture_and_every_material_key() {
    let dir = tempfile::tempdir().unwrap();
    // A 2×1 texture: orange (255, 128, 0) and black.
    let mut img = image::RgbImage::new(2, 1);
    img.put_pixel(0, 0, image::Rgb([255, 128, 0]));
    img.put_pixel(1, 0, image::Rgb([0, 0, 0]));
    img.save(dir.path().join("tex.png")).unwrap();
    write(
        &dir,
        "m.mtl",
        "newmtl wood\nKd 0.5 0.25 1\nmap_Kd tex.png\nKs 0.1 0.2 0.3\nNs 20\n\n\
         newmtl lamp\nKd 0 0 0\nKe 4 5 6\n",
    );
    write(
        &dir,
        "m.obj",
        "mtllib m.mtl\nv 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\n\
         usemtl wood\nf 1/1/1 2/2/1 3/3/1 4/4/1\nusemtl lamp\nf 1/1/1 3/3/1 4/4/1\n",
    );
    let p = write(&dir, "scene.toml", format!("{CAMERA}\n[[mesh]]\nfile = \"m.obj\"\n"));
    let s = load(&p).unwrap();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.mesh.len(), 3, "quad triangulated + one triangle");
    assert_eq!(s.materials.len(), 2);
    let wood = &s.materials[0];
    assert_eq!(wood.name, "wood");
    assert_eq!(wood.diffuse, Vec3::new(0.5, 0.25, 1.0));
    assert_eq!(wood.specular, Vec3::new(0.1, 0.2, 0.3));
    assert_eq!(wood.exponent, 20.0);
    assert!(!wood.is_emissive());
    let lamp = &s.materials[1];
    assert_eq!(lamp.emission, Vec3::new(4.0, 5.0, 6.0));
    assert!(
        lamp.is_emissive() && s.has_light(),
        "Ke makes an emitter, so no [[light]] is needed"
    );
    assert_eq!(s.mesh.material, vec![MaterialId(0), MaterialId(0), MaterialId(1)]);
    // The texture, decoded from sRGB to linear.
    assert_eq!(wood.diffuse_texture, Some(TextureId(0)));
    let t = &s.textures[0];
    assert_eq!((t.width, t.height), (2, 1));
    assert!((t.texels[0].x - 1.0).abs() < 1e-6 && (t.texels[0].y - 0.21586).abs() < 1e-4);
    assert_eq!(t.texels[0].z, 0.0);
    assert_eq!(t.texels[1], Vec3::ZERO);
    // Normals and uvs came through, fronts face +z.
    for tri in 0..s.mesh.len() {
        assert!(s.mesh.cross(tri).z > 0.0);
        for &i in &s.mesh.indices[tri] {
            assert_eq!(s.mesh.normals[i as usize], Vec3::Z);
        }
    }
    let uv_of = |p: Vec3| s.mesh.uvs[s.mesh.positions.iter().position(|&q| q == p).unwrap()];
    assert_eq!(uv_of(Vec3::new(1.0, 1.0, 0.0)), Vec2::new(1.0, 1.0));
    assert_eq!(s.name, p.display().to_string());
    assert_eq!(
        s.film,
        Film {
            width: 512,
            height: 512
        },
        "default film"
    );
}

const ALLOW_MISSING: LoadOptions = LoadOptions {
    allow_missing_assets: true,
};

/// The error a scene with missing assets gets by default: the first asset's
/// file, and how many more.
fn missing_assets_error(path: &Path) -> (String, usize) {
    match load(path) {
        Err(Error::MissingAssets { first, more, path: p }) => {
            assert_eq!(p, path);
            (first, more)
        }
        other => panic!("expected MissingAssets, got {other:?}"),
    }
}

#[test]
fn missing_texture_warns_and_a_same_stem_image_is_used() {
    let dir = tempfile::tempdir().unwrap();
    image::RgbImage::from_pixel(1, 1, image::Rgb([255, 255, 255]))
        .save(dir.path().join("b.png"))
        .unwrap();
    write(
        &dir,
        "m.mtl",
        "newmtl a\nKd 0.3 0.3 0.3\nmap_Kd gone.png\nnewmtl b\nKd 0.4 0.4 0.4\nmap_Kd b.tga\n",
    );
    write(
        &dir,
        "m.obj",
        format!("mtllib m.mtl\n{TRI_OBJ}usemtl a\nf 1 2 3\nusemtl b\nf 1 2 3\n"),
    );
    let scene = scene_with(&dir, "[[mesh]]\nfile = \"m.obj\"\n");
    // By default the missing texture is an error naming it (the substitute is not).
    let (first, more) = missing_assets_error(&scene);
    assert!(
        first.contains("gone.png") && first.contains("m.mtl") && more == 0,
        "{first}"
    );
    let s = load_with(&scene, &ALLOW_MISSING).unwrap();
    assert_eq!(s.missing_assets, vec![first]);
    assert_eq!(s.materials[0].diffuse_texture, None);
    assert_eq!(s.materials[0].diffuse, Vec3::splat(0.3), "plain Kd");
    assert_eq!(s.materials[1].diffuse_texture, Some(TextureId(0)), "b.tga → b.png");
    assert_eq!(s.warnings.len(), 2, "{:?}", s.warnings);
    assert!(
        s.warnings[0].contains("gone.png") && s.warnings[0].contains("m.mtl"),
        "{}",
        s.warnings[0]
    );
    assert!(s.warnings[1].contains("b.png"), "{}", s.warnings[1]);
}

#[test]
fn missing_mtl_and_unknown_usemtl_are_warnings() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir, "m.obj", format!("mtllib nothere.mtl\nusemtl ghost\n{TRI_OBJ}"));
    let scene = scene_with(&dir, "[[mesh]]\nfile = \"m.obj\"\n");
    let (first, _) = missing_assets_error(&scene);
    assert!(first.contains("nothere.mtl"), "{first}");
    let s = load_with(&scene, &ALLOW_MISSING).unwrap();
    assert_eq!(s.mesh.len(), 1);
    assert_eq!(s.materials[s.mesh.material[0].0 as usize], Material::default());
    assert!(s.warnings.iter().any(|w| w.contains("nothere.mtl")), "{:?}", s.warnings);
    assert!(s.warnings.iter().any(|w| w.contains("ghost")), "{:?}", s.warnings);
}

#[test]
fn material_override_replaces_every_material() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir, "m.mtl", "newmtl a\nKd 0.3 0.3 0.3\n");
    write(&dir, "m.obj", format!("mtllib m.mtl\nusemtl a\n{TRI_OBJ}"));
    let body = "[[mesh]]\nfile = \"m.obj\"\nmaterial = { kd = [0.1, 0.2, 0.3], ks = 0.25, ns = 8, ke = [1, 2, 3], two_sided = true }\n";
    let s = load(&scene_with(&dir, body)).unwrap();
    assert_eq!(s.materials.len(), 1);
    let m = &s.materials[0];
    assert_eq!(m.diffuse, Vec3::new(0.1, 0.2, 0.3));
    assert_eq!(m.specular, Vec3::splat(0.25));
    assert_eq!(m.exponent, 8.0);
    assert_eq!(m.emission, Vec3::new(1.0, 2.0, 3.0));
    assert!(m.two_sided);
    assert_eq!(s.mesh.material, vec![MaterialId(0)]);
}

#[test]
fn meshes_merge_with_material_indices_remapped() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir, "a.mtl", "newmtl a0\nKd 0.1 0.1 0.1\nnewmtl a1\nKd 0.2 0.2 0.2\n");
    write(&dir, "a.obj", format!("mtllib a.mtl\nusemtl a1\n{TRI_OBJ}"));
    write(&dir, "b.mtl", "newmtl b0\nKd 0.3 0.3 0.3\nnewmtl b1\nKd 0.4 0.4 0.4\n");
    write(&dir, "b.obj", format!("mtllib b.mtl\nusemtl b1\n{TRI_OBJ}"));
    let body = "[[mesh]]\nfile = \"a.obj\"\n[[mesh]]\nfile = \"b.obj\"\ntransform = { translate = [0, 0, 1] }\n";
    let s = load(&scene_with(&dir, body)).unwrap();
    assert_eq!(s.mesh.len(), 2);
    assert_eq!(s.mesh.positions.len(), 6);
    assert_eq!(s.materials.len(), 4);
    assert_eq!(s.materials[s.mesh.material[0].0 as usize].name, "a1");
    assert_eq!(s.materials[s.mesh.material[1].0 as usize].name, "b1");
    assert_eq!(s.mesh.corners(1)[0], Vec3::new(0.0, 0.0, 1.0));
}

/// Load `TRI_OBJ` under `transform` (a TOML inline table).
fn transformed(transform: &str) -> Scene {
    let dir = tempfile::tempdir().unwrap();
    write(&dir, "t.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//1\n");
    load(&scene_with(
        &dir,
        &format!("[[mesh]]\nfile = \"t.obj\"\ntransform = {transform}\n"),
    ))
    .unwrap()
}

#[test]
fn transforms_apply_scale_then_rotate_then_translate() {
    let s = transformed("{ translate = [10, 0, 0] }");
    assert_eq!(
        s.mesh.corners(0),
        [
            Vec3::new(10.0, 0.0, 0.0),
            Vec3::new(11.0, 0.0, 0.0),
            Vec3::new(10.0, 1.0, 0.0)
        ]
    );

    // Rotating +90° about z maps x to y.
    let s = transformed("{ rotate = { axis = [0, 0, 2], degrees = 90 } }");
    assert!(close(s.mesh.corners(0)[1], Vec3::Y));
    assert!(close(s.mesh.corners(0)[2], -Vec3::X));

    // Scale 2 along x, then rotate 90° about z, then translate: (1,0,0) → (2,0,0) → (0,2,0) → (0,2,5).
    let s = transformed("{ scale = [2, 1, 1], rotate = { axis = [0, 0, 1], degrees = 90 }, translate = [0, 0, 5] }");
    assert!(
        close(s.mesh.corners(0)[1], Vec3::new(0.0, 2.0, 5.0)),
        "{:?}",
        s.mesh.corners(0)
    );
    let m = transformed("{ matrix = [0, -1, 0, 0,  2, 0, 0, 0,  0, 0, 1, 5,  0, 0, 0, 1] }");
    for k in 0..3 {
        assert!(
            close(m.mesh.corners(0)[k], s.mesh.corners(0)[k]),
            "row-major matrix equals the same TRS"
        );
    }

    // Uniform scale as a number.
    let s = transformed("{ scale = 3 }");
    assert_eq!(s.mesh.corners(0)[2], Vec3::new(0.0, 3.0, 0.0));
}

#[test]
fn normals_use_the_inverse_transpose() {
    // A triangle in the plane x + y = 1 with its true normal; a non-uniform
    // scale must keep the shading normal perpendicular to the surface.
    let dir = tempfile::tempdir().unwrap();
    write(
        &dir,
        "t.obj",
        "v 1 0 0\nv 0 1 0\nv 1 0 1\nvn 0.7071 0.7071 0\nf 1//1 2//1 3//1\n",
    );
    let s = load(&scene_with(
        &dir,
        "[[mesh]]\nfile = \"t.obj\"\ntransform = { scale = [4, 1, 1] }\n",
    ))
    .unwrap();
    let geometric = s.mesh.cross(0).normalize();
    let shading = s.mesh.normals[s.mesh.indices[0][0] as usize];
    assert!((shading.length() - 1.0).abs() < 1e-5);
    assert!(
        shading.dot(geometric) > 0.9999,
        "shading {shading} geometric {geometric}"
    );
}

#[test]
fn negative_scale_keeps_the_ccw_front() {
    for t in ["{ scale = [-1, 1, 1] }", "{ scale = [1, 1, -2] }", "{ scale = -1 }"] {
        let s = transformed(t);
        let geometric = s.mesh.cross(0).normalize();
        let shading = s.mesh.normals[s.mesh.indices[0][0] as usize];
        assert!(
            geometric.dot(shading) > 0.9999,
            "{t}: geometric {geometric} shading {shading}"
        );
    }
    // Mirroring in x keeps the normal +z (the front still faces the camera at +z).
    let s = transformed("{ scale = [-1, 1, 1] }");
    assert!(s.mesh.cross(0).z > 0.0);
    // Mirroring in z (the triangle's own plane) turns its front to -z, and the normal with it.
    let s = transformed("{ scale = [1, 1, -1] }");
    assert!(s.mesh.cross(0).z < 0.0 && s.mesh.normals[0].z < 0.0);
}

#[test]
fn bad_transforms_are_errors_with_the_line() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir, "t.obj", TRI_OBJ);
    for (t, want) in [
        ("{ scale = 0 }", "invertible"),
        ("{ matrix = [1, 0, 0] }", "16 numbers"),
        ("{ matrix = [1,0,0,0, 0,1,0,0, 0,0,1,0, 0,0,0,1], scale = 2 }", "either"),
        ("{ rotate = { axis = [0, 0, 0], degrees = 10 } }", "axis"),
    ] {
        let p = scene_with(&dir, &format!("[[mesh]]\nfile = \"t.obj\"\ntransform = {t}\n"));
        let e = load(&p).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("scene.toml") && msg.contains(want), "{t}: {msg}");
        assert_eq!(parse_line(&e), Some(13), "{t}: {msg}");
    }
}

const PLY_ASCII: &str = "ply
format ascii 1.0
comment a quad and a triangle
element vertex 5
property float x
property float y
property float z
property float nx
property float ny
property float nz
property float s
property float t
element face 2
property list uchar int vertex_indices
end_header
0 0 0 0 0 1 0 0
1 0 0 0 0 1 1 0
1 1 0 0 0 1 1 1
0 1 0 0 0 1 0 1
2 2 0 0 0 1 0.5 0.5
4 0 1 2 3
3 1 4 2
";

/// The same data as `PLY_ASCII`, binary, in the given byte order (`u` and `v`
/// names, `vertex_index`, an int list count, doubles for z).
fn ply_binary(big_endian: bool) -> Vec<u8> {
    let order = if big_endian {
        "binary_big_endian"
    } else {
        "binary_little_endian"
    };
    let mut out = format!(
        "ply\nformat {order} 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty double z\n\
         property float nx\nproperty float ny\nproperty float nz\nproperty float u\nproperty float v\n\
         element face 2\nproperty list int uint vertex_index\nend_header\n"
    )
    .into_bytes();
    let f = |out: &mut Vec<u8>, x: f32| out.extend(if big_endian { x.to_be_bytes() } else { x.to_le_bytes() });
    let d = |out: &mut Vec<u8>, x: f64| out.extend(if big_endian { x.to_be_bytes() } else { x.to_le_bytes() });
    let i = |out: &mut Vec<u8>, x: u32| out.extend(if big_endian { x.to_be_bytes() } else { x.to_le_bytes() });
    let verts = [
        [0., 0., 0., 0.],
        [1., 0., 1., 0.],
        [1., 1., 1., 1.],
        [0., 1., 0., 1.],
        [2., 2., 0.5, 0.5],
    ];
    for [x, y, u, v] in verts {
        f(&mut out, x);
        f(&mut out, y);
        d(&mut out, 0.0);
        for n in [0.0, 0.0, 1.0] {
            f(&mut out, n);
        }
        f(&mut out, u);
        f(&mut out, v);
    }
    for face in [&[0u32, 1, 2, 3][..], &[1, 4, 2]] {
        i(&mut out, face.len() as u32);
        for &k in face {
            i(&mut out, k);
        }
    }
    out
}

fn check_ply_scene(s: &Scene) {
    assert_eq!(s.mesh.len(), 3, "quad fan-triangulated + triangle");
    assert_eq!(s.mesh.positions.len(), 5);
    for t in 0..3 {
        assert!(s.mesh.cross(t).z > 0.0);
    }
    assert_eq!(s.mesh.indices[0], [0, 1, 2]);
    assert_eq!(s.mesh.indices[1], [0, 2, 3]);
    assert!(s.mesh.normals.iter().all(|&n| n == Vec3::Z));
    assert_eq!(s.mesh.uvs[2], Vec2::new(1.0, 1.0));
    assert_eq!(s.mesh.uvs[4], Vec2::new(0.5, 0.5));
    assert_eq!(s.mesh.positions[4], Vec3::new(2.0, 2.0, 0.0));
}

#[test]
fn ply_ascii_and_binary_with_normals_uvs_and_a_quad() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir, "a.ply", PLY_ASCII);
    write(&dir, "le.ply", ply_binary(false));
    write(&dir, "be.ply", ply_binary(true));
    for f in ["a.ply", "le.ply", "be.ply"] {
        let body = format!("[[mesh]]\nfile = \"{f}\"\nmaterial = {{ kd = 0.7 }}\n");
        let s = load(&scene_with(&dir, &body)).unwrap();
        check_ply_scene(&s);
        assert_eq!(s.materials[0].diffuse, Vec3::splat(0.7));
        assert!(s.warnings.is_empty(), "{f}: {:?}", s.warnings);
    }
    // Without a material: the default grey, with a warning.
    let s = load(&scene_with(&dir, "[[mesh]]\nfile = \"a.ply\"\n")).unwrap();
    assert_eq!(s.materials[0].diffuse, Vec3::splat(0.5));
    assert_eq!(s.warnings.len(), 1);
}

#[test]
fn truncated_binary_ply_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let full = ply_binary(false);
    // Cut in the middle of the faces, in the vertices, and right after the header.
    let header_len = full.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    for cut in [full.len() - 3, header_len + 30, header_len] {
        write(&dir, "t.ply", &full[..cut]);
        let msg = load_err(&scene_with(&dir, "[[mesh]]\nfile = \"t.ply\"\n"));
        assert!(msg.contains("t.ply") && msg.contains("truncated"), "cut {cut}: {msg}");
    }
    // A header cut short.
    write(&dir, "t.ply", &full[..40]);
    let msg = load_err(&scene_with(&dir, "[[mesh]]\nfile = \"t.ply\"\n"));
    assert!(msg.contains("t.ply") && msg.contains("end_header"), "{msg}");
    // A count too large for ply-rs's grammar must not panic.
    write(
        &dir,
        "t.ply",
        "ply\nformat ascii 1.0\nelement vertex 99999999999999999999999\nend_header\n",
    );
    let msg = load_err(&scene_with(&dir, "[[mesh]]\nfile = \"t.ply\"\n"));
    assert!(msg.contains("t.ply:3") && msg.contains("too large"), "{msg}");
}

#[test]
fn ply_counts_that_disagree_with_the_data_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    // ASCII: three faces declared, two present.
    write(&dir, "f.ply", PLY_ASCII.replace("element face 2", "element face 3"));
    let e = load(&scene_with(&dir, "[[mesh]]\nfile = \"f.ply\"\n")).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("f.ply") && msg.contains("ends after 2 of the 3 `face`"),
        "{msg}"
    );
    // Binary: the same.
    let mut bin = ply_binary(true);
    let at = bin.windows(14).position(|w| w == b"element face 2").unwrap();
    bin[at + 13] = b'3';
    write(&dir, "fb.ply", bin);
    let msg = load_err(&scene_with(&dir, "[[mesh]]\nfile = \"fb.ply\"\n"));
    assert!(
        msg.contains("fb.ply") && msg.contains("ends after 2 of the 3 `face`"),
        "{msg}"
    );
    // ASCII: fewer faces declared than present.
    write(&dir, "g.ply", PLY_ASCII.replace("element face 2", "element face 1"));
    let e = load(&scene_with(&dir, "[[mesh]]\nfile = \"g.ply\"\n")).unwrap_err();
    assert!(
        e.to_string().contains("g.ply") && e.to_string().contains("after the last element"),
        "{e}"
    );
    assert_eq!(parse_line(&e), Some(22));
    // Index out of range, with its line.
    write(&dir, "i.ply", PLY_ASCII.replace("3 1 4 2", "3 1 9 2"));
    let e = load(&scene_with(&dir, "[[mesh]]\nfile = \"i.ply\"\n")).unwrap_err();
    assert!(
        e.to_string().contains("i.ply") && e.to_string().contains("vertex 9"),
        "{e}"
    );
    assert_eq!(parse_line(&e), Some(22));
}

#[test]
fn missing_files_are_io_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let e = load(&dir.path().join("nope.toml")).unwrap_err();
    assert!(
        matches!(e, Error::Io { .. }) && e.to_string().contains("nope.toml"),
        "{e}"
    );
    let e = load(&scene_with(&dir, "[[mesh]]\nfile = \"gone.obj\"\n")).unwrap_err();
    assert!(
        matches!(e, Error::Io { .. }) && e.to_string().contains("gone.obj"),
        "{e}"
    );
    let e = load(&scene_with(&dir, "[[mesh]]\nfile = \"gone.ply\"\n")).unwrap_err();
    assert!(
        matches!(e, Error::Io { .. }) && e.to_string().contains("gone.ply"),
        "{e}"
    );
}

#[test]
fn malformed_toml_gives_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(&dir, "bad.toml", format!("{CAMERA}\n[film]\nwidth = = 3\n"));
    let e = load(&p).unwrap_err();
    assert!(matches!(e, Error::Parse { .. }));
    assert!(e.to_string().starts_with(&format!("{}:7:", p.display())), "{e}");
}

#[test]
fn unknown_keys_are_named_with_their_table_and_line() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        &dir,
        "s.toml",
        "[camera]\nposition = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov = 40\n",
    );
    let e = load(&p).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains("s.toml:4:") && msg.contains("unknown key `fov` in [camera]"),
        "{msg}"
    );
    write(&dir, "t.obj", TRI_OBJ);
    let e = load(&scene_with(
        &dir,
        "[[mesh]]\nfile = \"t.obj\"\ntransform = { rotate = { axis = [0, 1, 0], deg = 3 } }\n",
    ))
    .unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("unknown key `deg` in [[mesh]] transform.rotate"), "{msg}");
    assert_eq!(parse_line(&e), Some(13));
    let e = load(&scene_with(&dir, "[render]\nspp = 4\nthreads = 3\n")).unwrap_err();
    assert!(e.to_string().contains("unknown key `threads` in [render]"), "{e}");
    let e = load(&scene_with(&dir, "colour = 3\n")).unwrap_err();
    assert!(e.to_string().contains("unknown key `colour`"), "{e}");
    let e = load(&scene_with(
        &dir,
        "[[light]]\ntype = \"point\"\nposition = [0, 0, 0]\npower = 3\n",
    ))
    .unwrap_err();
    assert!(e.to_string().contains("unknown key `power` in [[light]]"), "{e}");
}

#[test]
fn missing_camera_key_is_named() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        &dir,
        "s.toml",
        format!("[camera]\nposition = [0, 0, 5]\nfov_y = 40\n{LIGHT}"),
    );
    let msg = load_err(&p);
    assert!(msg.contains("s.toml") && msg.contains("`look_at`"), "{msg}");
    let p = write(&dir, "s.toml", LIGHT);
    assert!(load_err(&p).contains("[camera]"));
}

#[test]
fn malformed_obj_gives_the_line() {
    let dir = tempfile::tempdir().unwrap();
    for (obj, line, want) in [
        ("v 0 0 0\nv 1 0 0\nv 0 x 0\nf 1 2 3\n", 3, "vertex position"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\n# ok\nf 1 2 3\nvn 0 1\n", 6, "normal"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 0\n", 4, "face"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 7\n", 5, "vertex 7"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nvn 0 0 1\nf 1//1 2//1 3//2\n", 5, "normal 2"),
        // Far out of range: tobj's index arithmetic would overflow.
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 -9\n", 4, "vertex -9"),
        (
            "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9223372036854775807\n",
            4,
            "vertex 9223372036854775807",
        ),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 99999999999999999999\n", 4, "face"),
    ] {
        write(&dir, "bad.obj", obj);
        let e = load(&scene_with(&dir, "[[mesh]]\nfile = \"bad.obj\"\n")).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("bad.obj") && msg.contains(want), "{obj:?}: {msg}");
        assert_eq!(parse_line(&e), Some(line), "{obj:?}: {msg}");
    }
}

#[test]
fn malformed_mtl_gives_the_mtl_file_and_line() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir, "bad.mtl", "newmtl a\nKd 0.5 0.5 0.5\nKs 1 2\n");
    write(&dir, "m.obj", format!("mtllib bad.mtl\nusemtl a\n{TRI_OBJ}"));
    let e = load(&scene_with(&dir, "[[mesh]]\nfile = \"m.obj\"\n")).unwrap_err();
    assert!(e.to_string().contains("bad.mtl:3"), "{e}");
    write(&dir, "neg.mtl", "newmtl a\nKd -1 0.5 0.5\n");
    write(&dir, "m.obj", format!("mtllib neg.mtl\nusemtl a\n{TRI_OBJ}"));
    let e = load(&scene_with(&dir, "[[mesh]]\nfile = \"m.obj\"\n")).unwrap_err();
    assert!(
        e.to_string().contains("neg.mtl") && e.to_string().contains("negative"),
        "{e}"
    );
}

#[test]
fn nan_vertex_is_an_error_naming_file_and_vertex() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir, "n.obj", "v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n");
    let e = load(&scene_with(&dir, "[[mesh]]\nfile = \"n.obj\"\n")).unwrap_err();
    assert!(
        e.to_string().contains("n.obj:3") && e.to_string().contains("vertex 3"),
        "{e}"
    );
    write(&dir, "n.obj", "v 0 0 0\nv 1 0 0\nv 0 inf 0\nf 1 2 3\n");
    assert!(load_err(&scene_with(&dir, "[[mesh]]\nfile = \"n.obj\"\n")).contains("n.obj:3"));
    // PLY: binary NaN and an ASCII number that overflows f32.
    let mut bin = ply_binary(false);
    let header_len = bin.windows(11).position(|w| w == b"end_header\n").unwrap() + 11;
    bin[header_len..header_len + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    write(&dir, "n.ply", bin);
    let msg = load_err(&scene_with(&dir, "[[mesh]]\nfile = \"n.ply\"\n"));
    assert!(msg.contains("n.ply") && msg.contains("vertex 0"), "{msg}");
    write(
        &dir,
        "n.ply",
        PLY_ASCII.replace("1 1 0 0 0 1 1 1", "1 1e39 0 0 0 1 1 1"),
    );
    let e = load(&scene_with(&dir, "[[mesh]]\nfile = \"n.ply\"\n")).unwrap_err();
    assert!(e.to_string().contains("vertex 2"), "{e}");
    assert_eq!(parse_line(&e), Some(18));
    // A transform that overflows.
    write(&dir, "t.obj", "v 0 0 0\nv 1 0 0\nv 0 3e38 0\nf 1 2 3\n");
    let msg = load_err(&scene_with(
        &dir,
        "[[mesh]]\nfile = \"t.obj\"\ntransform = { scale = 10 }\n",
    ));
    assert!(msg.contains("t.obj") && msg.contains("vertex 2"), "{msg}");
}

#[test]
fn degenerate_triangles_are_skipped_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    // A good triangle, one with two equal corners, one with collinear corners.
    write(
        &dir,
        "d.obj",
        "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 2 0 0\nf 1 2 3\nf 1 2 2\nf 1 2 4\n",
    );
    let s = load(&scene_with(&dir, "[[mesh]]\nfile = \"d.obj\"\n")).unwrap();
    assert_eq!(s.mesh.len(), 1);
    assert_eq!(s.skipped_degenerate, 2);
    assert_eq!(s.mesh.positions.len(), 3, "unused vertices are dropped");
    assert_eq!(s.mesh.positions.len(), s.mesh.normals.len());
    assert_eq!(s.mesh.positions.len(), s.mesh.uvs.len());
    // PLY faces with fewer than three vertices count too.
    write(&dir, "d.ply", PLY_ASCII.replace("3 1 4 2", "2 1 4"));
    let s = load(&scene_with(
        &dir,
        "[[mesh]]\nfile = \"d.ply\"\nmaterial = { kd = 0.5 }\n",
    ))
    .unwrap();
    assert_eq!((s.mesh.len(), s.skipped_degenerate), (2, 1));
}

#[test]
fn a_scene_without_light_is_invalid() {
    let dir = tempfile::tempdir().unwrap();
    write(&dir, "t.obj", TRI_OBJ);
    let p = write(&dir, "dark.toml", format!("{CAMERA}[[mesh]]\nfile = \"t.obj\"\n"));
    let e = load(&p).unwrap_err();
    assert!(matches!(e, Error::InvalidScene { .. }), "{e}");
    assert!(
        e.to_string().contains("dark.toml") && e.to_string().contains("the scene has no light"),
        "{e}"
    );
    let p = write(&dir, "empty.toml", CAMERA);
    let e = load(&p).unwrap_err();
    assert!(
        matches!(e, Error::InvalidScene { .. }) && e.to_string().contains("no triangles and no light"),
        "{e}"
    );
    // A light alone is a valid (if black) scene.
    let p = write(&dir, "lit.toml", format!("{CAMERA}{LIGHT}"));
    assert!(load(&p).unwrap().mesh.is_empty());
}

#[test]
fn film_size_must_be_positive() {
    let dir = tempfile::tempdir().unwrap();
    for (film, key) in [("width = 0\nheight = 4", "width"), ("width = 4\nheight = -2", "height")] {
        let p = scene_with(&dir, &format!("[film]\n{film}\n"));
        let e = load(&p).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("scene.toml") && msg.contains(&format!("`{key}`")), "{msg}");
        assert!(parse_line(&e).is_some(), "{msg}");
    }
    let s = load(&scene_with(&dir, "[film]\nwidth = 64\nheight = 32\n")).unwrap();
    assert_eq!(s.film, Film { width: 64, height: 32 });
}

#[test]
fn unsupported_extension_is_an_error_saying_what_is_supported() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(&dir, "box.obj", TRI_OBJ);
    let msg = load_err(&p);
    assert!(msg.contains("box.obj") && msg.contains(".toml"), "{msg}");
    let p = write(&dir, "scene.json", "{}");
    assert!(load_err(&p).contains("scene.json"));
    let msg = load_err(&scene_with(&dir, "[[mesh]]\nfile = \"box.stl\"\n"));
    assert!(msg.contains("box.stl") && msg.contains(".gltf"), "{msg}");
}

#[test]
fn camera_lights_and_render_defaults_are_read() {
    let dir = tempfile::tempdir().unwrap();
    let p = write(
        &dir,
        "s.toml",
        "version = 1\n[camera]\nposition = [1, 2, 3]\nlook_at = [1, 2, 0]\nup = [0, 1, 1]\nfov_y = 30\n\
         aperture_radius = 0.1\nfocus_distance = 2.5\n\
         [[light]]\ntype = \"point\"\nposition = [0, 1, 0]\nintensity = 2\nscale = 3\n\
         [[light]]\ntype = \"spot\"\nposition = [0, 5, 0]\nlook_at = [0, 0, 0]\nintensity = [1, 2, 3]\n\
         cone_angle = 60\nfalloff_start = 45\n\
         [[light]]\ntype = \"spot\"\nposition = [0, 5, 0]\ndirection = [1, 0, 0]\nintensity = 1\ncone_angle = 30\n\
         [[light]]\ntype = \"directional\"\ndirection = [0, -2, 0]\nirradiance = [4, 5, 6]\n\
         [render]\nmethod = \"lightcuts\"\nspp = 4\nindirect = 1000\nerror = 0.01\nmax_cut = 500\nseed = 7\n",
    );
    let s = load(&p).unwrap();
    let c = s.camera;
    assert_eq!(
        (c.position, c.look_at, c.up),
        (
            Vec3::new(1.0, 2.0, 3.0),
            Vec3::new(1.0, 2.0, 0.0),
            Vec3::new(0.0, 1.0, 1.0)
        )
    );
    assert_eq!(
        (c.fov_y_deg, c.aperture_radius, c.focus_distance),
        (30.0, 0.1, Some(2.5))
    );
    assert_eq!(
        s.lights[0],
        SceneLight::Point {
            position: Vec3::Y,
            intensity: Vec3::splat(6.0)
        }
    );
    match s.lights[1] {
        SceneLight::Spot {
            position,
            direction,
            intensity,
            cos_inner,
            cos_outer,
        } => {
            assert_eq!(position, Vec3::new(0.0, 5.0, 0.0));
            assert!(close(direction, -Vec3::Y));
            assert_eq!(intensity, Vec3::new(1.0, 2.0, 3.0));
            assert!((cos_outer - 0.5).abs() < 1e-6 && (cos_inner - 45f32.to_radians().cos()).abs() < 1e-6);
        }
        l => panic!("{l:?}"),
    }
    match s.lights[2] {
        SceneLight::Spot {
            direction,
            cos_inner,
            cos_outer,
            ..
        } => {
            assert_eq!(direction, Vec3::X);
            assert_eq!(cos_inner, cos_outer, "falloff_start defaults to cone_angle");
        }
        l => panic!("{l:?}"),
    }
    assert_eq!(
        s.lights[3],
        SceneLight::Directional {
            direction: -Vec3::Y,
            irradiance: Vec3::new(4.0, 5.0, 6.0)
        }
    );
    let r = &s.render;
    assert_eq!(r.method.as_deref(), Some("lightcuts"));
    assert_eq!(
        (r.spp, r.indirect, r.error, r.max_cut, r.seed),
        (Some(4), Some(1000), Some(0.01), Some(500), Some(7))
    );
    assert_eq!(s.camera.focus_distance, Some(2.5));
}

#[test]
fn bad_lights_and_cameras_are_errors_with_the_line() {
    let dir = tempfile::tempdir().unwrap();
    for (body, want) in [
        ("[[light]]\ntype = \"area\"\n", "unknown light type `area`"),
        ("[[light]]\ntype = \"point\"\nposition = [0, 0, 0]\nirradiance = 1\n", "`irradiance` is not used by a point"),
        ("[[light]]\ntype = \"point\"\nintensity = 1\n", "needs `position`"),
        ("[[light]]\ntype = \"spot\"\nposition = [0, 0, 0]\nintensity = 1\ncone_angle = 30\n", "`look_at` or `direction`"),
        (
            "[[light]]\ntype = \"spot\"\nposition = [0, 0, 0]\ndirection = [0, 1, 0]\nintensity = 1\ncone_angle = 30\nfalloff_start = 40\n",
            "falloff_start",
        ),
        ("[[light]]\ntype = \"directional\"\ndirection = [0, 0, 0]\nirradiance = 1\n", "must not be zero"),
        ("[[light]]\ntype = \"point\"\nposition = [0, 0, 0]\nintensity = -1\n", "not negative"),
    ] {
        let e = load(&scene_with(&dir, body)).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("scene.toml") && msg.contains(want), "{body}: {msg}");
        assert_eq!(parse_line(&e), Some(11), "{body}: {msg}");
    }
    for (cam, want) in [
        ("position = [0, 0, 0]\nlook_at = [0, 0, 0]\nfov_y = 40", "look_at"),
        ("position = [0, 0, 1]\nlook_at = [0, 0, 0]\nfov_y = 180", "fov_y"),
        (
            "position = [0, 0, 1]\nlook_at = [0, 0, 0]\nup = [0, 0, 2]\nfov_y = 40",
            "up",
        ),
        (
            "position = [0, 0, 1]\nlook_at = [0, 0, 0]\nfov_y = 40\naperture_radius = -1",
            "aperture_radius",
        ),
    ] {
        let p = write(&dir, "cam.toml", format!("[camera]\n{cam}\n{LIGHT}"));
        let msg = load_err(&p);
        assert!(msg.contains("cam.toml:") && msg.contains(want), "{cam}: {msg}");
    }
    let p = write(&dir, "v.toml", format!("version = 2\n{CAMERA}{LIGHT}"));
    assert!(load_err(&p).contains("v.toml:1: unsupported scene format version 2"));
}

#[test]
fn cornell_box_toml_matches_the_built_in_box() {
    if shared_scenes().is_none() {
        println!("skipped: shared/scenes is absent");
        return;
    }
    let path = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scenes/cornell-box.toml"));
    let s = load(path).unwrap();
    let b = crate::scene::cornell::cornell_box();
    assert!(s.warnings.is_empty(), "{:?}", s.warnings);
    assert_eq!(s.skipped_degenerate, 0);
    assert_eq!(s.mesh.len(), b.mesh.len());
    assert_eq!(s.mesh.indices, b.mesh.indices);
    assert_eq!(s.mesh.material, b.mesh.material);
    assert_eq!(s.mesh.positions, b.mesh.positions);
    for (n, m) in s.mesh.normals.iter().zip(&b.mesh.normals) {
        assert!((*n - *m).length() < 1e-5, "{n} vs {m}");
    }
    assert_eq!(s.materials, b.materials);
    assert_eq!(s.lights, b.lights);
    assert_eq!(s.film, b.film);
    let (c, d) = (s.camera, b.camera);
    assert_eq!(
        (c.position, c.look_at, c.up, c.aperture_radius),
        (d.position, d.look_at, d.up, d.aperture_radius)
    );
    assert_eq!(c.focus_distance, d.focus_distance);
    assert!(
        (c.fov_y_deg - d.fov_y_deg).abs() < 1e-5,
        "{} vs {}",
        c.fov_y_deg,
        d.fov_y_deg
    );
    let area: f32 = (0..s.mesh.len())
        .filter(|&t| s.materials[s.mesh.material[t].0 as usize].is_emissive())
        .map(|t| s.mesh.area(t))
        .sum();
    assert!((area - 13650.0).abs() < 0.05);
}

#[test]
fn merged_meshes_renumber_their_bump_normal_and_alpha_maps() {
    let dir = tempfile::tempdir().unwrap();
    let img = |name: &str, c: u8| {
        let mut i = image::RgbImage::new(2, 1);
        i.put_pixel(0, 0, image::Rgb([c, c, c]));
        i.save(dir.path().join(name)).unwrap();
    };
    img("colour.png", 10);
    img("bump.png", 20);
    img("normal.png", 30);
    img("mask.png", 40);
    let tri = "\"point3 P\" [0 0 0  1 0 0  0 1 0] \"point2 uv\" [0 0 1 0 0 1]";
    write(
        &dir,
        "a.pbrt",
        format!(
            "WorldBegin\nTexture \"c\" \"spectrum\" \"imagemap\" \"string filename\" \"colour.png\"\n\
             Material \"diffuse\" \"texture reflectance\" \"c\"\nShape \"trianglemesh\" {tri}\n"
        ),
    );
    write(
        &dir,
        "b.pbrt",
        format!(
            "WorldBegin\nTexture \"b\" \"float\" \"imagemap\" \"string filename\" \"bump.png\"\n\
             Texture \"m\" \"float\" \"imagemap\" \"string filename\" \"mask.png\"\n\
             Material \"diffuse\" \"texture displacement\" \"b\"\nShape \"trianglemesh\" {tri} \"texture alpha\" \"m\"\n\
             Material \"diffuse\" \"string normalmap\" \"normal.png\"\nShape \"trianglemesh\" {tri}\n"
        ),
    );
    let s = load(&scene_with(
        &dir,
        "[[mesh]]\nfile = \"a.pbrt\"\n[[mesh]]\nfile = \"b.pbrt\"\n",
    ))
    .unwrap();
    let path_of = |id: Option<TextureId>| s.textures[id.expect("a texture").0 as usize].path.clone();
    let bumpy = s.materials.iter().find(|m| m.maps.displacement.is_some()).unwrap();
    assert!(path_of(bumpy.maps.displacement).ends_with("bump.png"));
    assert!(path_of(bumpy.maps.alpha_texture).ends_with("mask.png"));
    let mapped = s.materials.iter().find(|m| m.maps.normal_map.is_some()).unwrap();
    assert!(path_of(mapped.maps.normal_map).ends_with("normal.png"));
}
