//! End-to-end tests of the `lightcuts` binary on pbrt-v4 and glTF input: a
//! small pbrt scene with a PLY mesh renders at its own camera and film size
//! (and keeps its field of view when the size is overridden), and every kind
//! of bad input the formats allow exits with status 2 and one line naming the
//! file and the problem, leaving no output behind.

mod common;

use common::Dir;

const TINY: &[&str] = &["--indirect", "300", "--spp", "2", "--quiet"];

/// A binary little-endian PLY quad (two triangles) over x, z in [-1, 1] at y = 0.
fn floor_ply() -> Vec<u8> {
    let mut b = b"ply\nformat binary_little_endian 1.0\nelement vertex 4\nproperty float x\nproperty float y\n\
property float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n"
        .to_vec();
    for v in [
        [-1.0f32, 0.0, -1.0],
        [1.0, 0.0, -1.0],
        [1.0, 0.0, 1.0],
        [-1.0, 0.0, 1.0],
    ] {
        v.iter().for_each(|c| b.extend_from_slice(&c.to_le_bytes()));
    }
    for f in [[0i32, 2, 1], [0, 3, 2]] {
        b.push(3);
        f.iter().for_each(|i| b.extend_from_slice(&i.to_le_bytes()));
    }
    b
}

/// A pbrt-v4 scene: camera looking down at the PLY floor, a diffuse and a
/// glass material, an emissive quad above; `extra` goes inside the world.
fn pbrt_scene(extra: &str) -> String {
    format!(
        r#"# a test scene
LookAt 0 3 -3  0 0 0  0 1 0
Camera "perspective" "float fov" [ 40 ]
Film "rgb" "integer xresolution" [ 40 ] "integer yresolution" [ 24 ] "string filename" "x.exr"
Sampler "sobol" "integer pixelsamples" 16
WorldBegin
MakeNamedMaterial "Floor" "string type" "diffuse" "rgb reflectance" [ 0.6 0.5 0.4 ]
MakeNamedMaterial "Glass" "string type" "dielectric" "float eta" 1.5
AttributeBegin
  NamedMaterial "Floor"
  Shape "plymesh" "string filename" "floor.ply"
AttributeEnd
AttributeBegin
  AreaLightSource "diffuse" "rgb L" [ 4 4 4 ]
  Material "diffuse" "rgb reflectance" [ 0 0 0 ]
  Shape "trianglemesh" "point3 P" [ -0.3 1 -0.3  0.3 1 -0.3  0.3 1 0.3  -0.3 1 0.3 ]
    "integer indices" [ 0 1 2 0 2 3 ]
AttributeEnd
{extra}
"#
    )
}

#[test]
fn a_pbrt_scene_renders_at_its_own_camera_and_film() {
    let d = Dir::new();
    d.write("floor.ply", floor_ply());
    d.write("scene.pbrt", pbrt_scene(""));
    let mut args = vec!["render", "scene.pbrt", "-o", "out.exr"];
    args.extend_from_slice(TINY);
    let out = d.run(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (img, _) = lightcuts::image::read_exr(&d.path("out.exr")).unwrap();
    assert_eq!((img.width, img.height), (40, 24));
    // The floor under the light is lit and seen: the image centre is bright.
    let c = img.pixels[12 * 40 + 20];
    // The floor is lit at all only if the quad emits downwards (pbrt's
    // orientation of the listed vertices, which face -y).
    assert!(c.x > 0.01 && c.is_finite(), "centre pixel {c}");
}

#[test]
fn overriding_the_size_keeps_the_shorter_axis_field_of_view() {
    let d = Dir::new();
    d.write("floor.ply", floor_ply());
    d.write("scene.pbrt", pbrt_scene(""));
    for (w, h) in [("40", "24"), ("24", "40")] {
        let mut args = vec!["render", "scene.pbrt", "--width", w, "--height", h, "-o", "o.exr"];
        args.extend_from_slice(TINY);
        let out = d.run(&args);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        let (img, _) = lightcuts::image::read_exr(&d.path("o.exr")).unwrap();
        assert_eq!(img.width.to_string(), w);
        // The lit floor fills the same share of the shorter axis either way:
        // count the lit pixels across the middle of the shorter axis.
        let (iw, ih) = (img.width as usize, img.height as usize);
        let lit_short = if iw > ih {
            (0..ih).filter(|&y| img.pixels[y * iw + iw / 2].x > 1e-4).count()
        } else {
            (0..iw).filter(|&x| img.pixels[(ih / 2) * iw + x].x > 1e-4).count()
        };
        assert!(
            lit_short > 4,
            "{w}x{h}: only {lit_short} lit pixels across the shorter axis"
        );
        std::fs::remove_file(d.path("o.exr")).unwrap();
    }
}

#[test]
fn truncated_binary_ply_is_an_error() {
    let d = Dir::new();
    let ply = floor_ply();
    d.write("floor.ply", &ply[..ply.len() - 7]);
    d.write("scene.pbrt", pbrt_scene(""));
    d.assert_fails(&["render", "scene.pbrt", "-o", "out.exr"], &["floor.ply"]);
}

#[test]
fn ply_whose_counts_disagree_with_its_data_is_an_error() {
    let d = Dir::new();
    let mut bytes = floor_ply();
    // Claim 5 faces where the data holds 2.
    let at = bytes.windows(14).position(|w| w == b"element face 2").unwrap();
    bytes[at + 13] = b'5';
    d.write("floor.ply", bytes);
    d.write("scene.pbrt", pbrt_scene(""));
    d.assert_fails(&["render", "scene.pbrt", "-o", "out.exr"], &["floor.ply"]);
}

#[test]
fn unknown_shape_is_an_error_naming_file_and_line() {
    let d = Dir::new();
    d.write("floor.ply", floor_ply());
    d.write("scene.pbrt", pbrt_scene("Shape \"teacup\" \"float radius\" 1"));
    let msg = d.assert_fails(&["render", "scene.pbrt", "-o", "out.exr"], &["scene.pbrt", "teacup"]);
    assert!(msg.contains(":19") || msg.contains("line 19"), "{msg}");
}

#[test]
fn unknown_material_is_an_error() {
    let d = Dir::new();
    d.write("floor.ply", floor_ply());
    d.write(
        "scene.pbrt",
        pbrt_scene(
            "Material \"velvetish\" \"rgb reflectance\" [ 1 1 1 ]\nShape \"plymesh\" \"string filename\" \"floor.ply\"",
        ),
    );
    d.assert_fails(&["render", "scene.pbrt", "-o", "out.exr"], &["scene.pbrt", "velvetish"]);
}

#[test]
fn unterminated_attribute_begin_is_an_error() {
    let d = Dir::new();
    d.write("floor.ply", floor_ply());
    d.write("scene.pbrt", pbrt_scene("AttributeBegin\n  Translate 0 1 0\n"));
    d.assert_fails(
        &["render", "scene.pbrt", "-o", "out.exr"],
        &["scene.pbrt", "AttributeBegin"],
    );
}

#[test]
fn pbrt_syntax_error_names_the_line() {
    let d = Dir::new();
    d.write("floor.ply", floor_ply());
    d.write("scene.pbrt", pbrt_scene("Translate 0 \"one\" 0"));
    d.assert_fails(&["render", "scene.pbrt", "-o", "out.exr"], &["scene.pbrt", "19"]);
}

#[test]
fn missing_ply_is_an_error() {
    let d = Dir::new();
    d.write("scene.pbrt", pbrt_scene(""));
    d.assert_fails(&["render", "scene.pbrt", "-o", "out.exr"], &["floor.ply"]);
}

/// A glTF file with one triangle whose buffer file is absent.
#[test]
fn gltf_with_a_missing_buffer_is_an_error() {
    let d = Dir::new();
    let json = r#"{
  "asset": { "version": "2.0" },
  "buffers": [ { "uri": "gone.bin", "byteLength": 36 } ],
  "bufferViews": [ { "buffer": 0, "byteOffset": 0, "byteLength": 36 } ],
  "accessors": [ { "bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                   "min": [0, 0, 0], "max": [1, 1, 0] } ],
  "meshes": [ { "primitives": [ { "attributes": { "POSITION": 0 } } ] } ],
  "nodes": [ { "mesh": 0 } ],
  "scenes": [ { "nodes": [0] } ],
  "scene": 0
}"#;
    d.write("tri.gltf", json);
    d.assert_fails(&["render", "tri.gltf", "-o", "out.exr"], &["tri.gltf", "gone.bin"]);
}

#[test]
fn a_gltf_model_renders_under_the_default_sky() {
    let d = Dir::new();
    let mut bin = Vec::new();
    for v in [[-1.0f32, 0.0, -1.0], [1.0, 0.0, -1.0], [0.0, 0.0, 1.0]] {
        v.iter().for_each(|c| bin.extend_from_slice(&c.to_le_bytes()));
    }
    d.write("tri.bin", &bin);
    let json = r#"{
  "asset": { "version": "2.0" },
  "buffers": [ { "uri": "tri.bin", "byteLength": 36 } ],
  "bufferViews": [ { "buffer": 0, "byteOffset": 0, "byteLength": 36 } ],
  "accessors": [ { "bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3",
                   "min": [-1, 0, -1], "max": [1, 0, 1] } ],
  "materials": [ { "pbrMetallicRoughness": { "baseColorFactor": [0.8, 0.8, 0.8, 1], "metallicFactor": 0 },
                   "doubleSided": true } ],
  "meshes": [ { "primitives": [ { "attributes": { "POSITION": 0 }, "material": 0 } ] } ],
  "nodes": [ { "mesh": 0 } ],
  "scenes": [ { "nodes": [0] } ],
  "scene": 0
}"#;
    d.write("tri.gltf", json);
    let mut args = vec!["render", "tri.gltf", "--width", "24", "--height", "16", "-o", "out.exr"];
    args.extend_from_slice(TINY);
    let out = d.run(&args);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let (img, _) = lightcuts::image::read_exr(&d.path("out.exr")).unwrap();
    assert!(img.pixels.iter().all(|p| p.is_finite()));
    assert!(img.pixels.iter().any(|p| p.x > 0.05), "nothing is lit");
}
