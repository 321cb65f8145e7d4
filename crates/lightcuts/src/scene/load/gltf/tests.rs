//! Tests of the glTF loader. Each builds its glTF JSON with `serde_json` and a
//! small binary buffer in code and writes them into a temp dir.

use super::super::{load, shared_scenes};
use crate::error::Error;
use crate::math::{Vec2, Vec3};
use crate::scene::material::{Fresnel, MicrofacetLobe, Specular};
use crate::scene::{Scene, SceneLight, TextureId};
use base64::Engine as _;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};

/// Accessors and buffer views over one growing binary buffer.
#[derive(Default)]
struct Bin {
    bytes: Vec<u8>,
    views: Vec<Value>,
    accessors: Vec<Value>,
}

impl Bin {
    /// A view over `data` (4-byte aligned) and an accessor of `count` elements of `ty`.
    fn push(&mut self, data: &[u8], component: u32, ty: &str, count: usize, extra: Value) -> usize {
        while !self.bytes.len().is_multiple_of(4) {
            self.bytes.push(0);
        }
        self.views
            .push(json!({"buffer": 0, "byteOffset": self.bytes.len(), "byteLength": data.len()}));
        self.bytes.extend_from_slice(data);
        let mut acc =
            json!({"bufferView": self.views.len() - 1, "componentType": component, "count": count, "type": ty});
        if let (Some(a), Value::Object(e)) = (acc.as_object_mut(), extra) {
            a.extend(e);
        }
        self.accessors.push(acc);
        self.accessors.len() - 1
    }
    fn f32s(&mut self, v: &[f32], ty: &str, dims: usize) -> usize {
        let data: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.push(&data, 5126, ty, v.len() / dims, json!({}))
    }
    fn u8s(&mut self, v: &[u8]) -> usize {
        self.push(v, 5121, "SCALAR", v.len(), json!({}))
    }
    fn u16s(&mut self, v: &[u16]) -> usize {
        let data: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.push(&data, 5123, "SCALAR", v.len(), json!({}))
    }
    fn u32s(&mut self, v: &[u32]) -> usize {
        let data: Vec<u8> = v.iter().flat_map(|x| x.to_le_bytes()).collect();
        self.push(&data, 5125, "SCALAR", v.len(), json!({}))
    }
    /// The document: `rest` plus asset, buffers, views and accessors (buffer 0 at `uri`, or GLB's chunk).
    fn doc(&self, uri: Option<&str>, rest: Value) -> Value {
        let mut buffer = json!({"byteLength": self.bytes.len()});
        if let Some(u) = uri {
            buffer["uri"] = json!(u);
        }
        let mut d = json!({
            "asset": {"version": "2.0"},
            "buffers": [buffer],
            "bufferViews": self.views,
            "accessors": self.accessors,
        });
        if let (Some(o), Value::Object(r)) = (d.as_object_mut(), rest) {
            o.extend(r);
        }
        d
    }
    /// Write `name.gltf` with an external `name.bin`.
    fn write_gltf(&self, dir: &Path, name: &str, rest: Value) -> PathBuf {
        let bin = format!("{name}.bin");
        std::fs::write(dir.join(&bin), &self.bytes).unwrap();
        let p = dir.join(format!("{name}.gltf"));
        std::fs::write(&p, serde_json::to_vec_pretty(&self.doc(Some(&bin), rest)).unwrap()).unwrap();
        p
    }
    /// Write `name.gltf` with the buffer inline as a base64 data: URI.
    fn write_data_uri(&self, dir: &Path, name: &str, rest: Value) -> PathBuf {
        let b64 = base64::engine::general_purpose::STANDARD.encode(&self.bytes);
        let uri = format!("data:application/octet-stream;base64,{b64}");
        let p = dir.join(format!("{name}.gltf"));
        std::fs::write(&p, serde_json::to_vec(&self.doc(Some(&uri), rest)).unwrap()).unwrap();
        p
    }
    /// Write `name.glb` with the buffer as its binary chunk.
    fn write_glb(&self, dir: &Path, name: &str, rest: Value) -> PathBuf {
        let p = dir.join(format!("{name}.glb"));
        std::fs::write(
            &p,
            glb(&serde_json::to_vec(&self.doc(None, rest)).unwrap(), &self.bytes),
        )
        .unwrap();
        p
    }
}

/// A GLB container of `json` and `bin`.
fn glb(json: &[u8], bin: &[u8]) -> Vec<u8> {
    let mut j = json.to_vec();
    while !j.len().is_multiple_of(4) {
        j.push(b' ');
    }
    let mut b = bin.to_vec();
    while !b.len().is_multiple_of(4) {
        b.push(0);
    }
    let total = 12 + 8 + j.len() + 8 + b.len();
    let mut out = Vec::new();
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(j.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&j);
    out.extend_from_slice(&(b.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&b);
    out
}

/// One triangle (0,0,0), (1,0,0), (0,1,0) with +z normals, UVs and u8 indices:
/// the accessors (POSITION, NORMAL, TEXCOORD_0, indices).
fn triangle(bin: &mut Bin) -> Value {
    let pos = bin.f32s(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0], "VEC3", 3);
    let nor = bin.f32s(&[0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0], "VEC3", 3);
    let uv = bin.f32s(&[0.0, 0.0, 1.0, 0.0, 0.0, 0.25], "VEC2", 2);
    let idx = bin.u8s(&[0, 1, 2]);
    json!({"attributes": {"POSITION": pos, "NORMAL": nor, "TEXCOORD_0": uv}, "indices": idx})
}

fn close(a: Vec3, b: Vec3) -> bool {
    (a - b).length() < 1e-5 * (1.0 + b.length())
}

fn err_of(path: &Path) -> Error {
    match load(path) {
        Ok(_) => panic!("{} loaded but should not have", path.display()),
        Err(e) => e,
    }
}

fn has_warning(s: &Scene, part: &str) -> bool {
    s.warnings.iter().any(|w| w.contains(part))
}

#[test]
fn triangle_under_nested_node_transforms_is_in_world_space() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let prim = triangle(&mut bin);
    let h = std::f32::consts::FRAC_1_SQRT_2;
    // World = T(10, 0, 0) · R_y(90°) · S(2).
    let rest = json!({
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [
            {"translation": [10, 0, 0], "children": [1]},
            {"rotation": [0, h, 0, h], "scale": [2, 2, 2], "mesh": 0},
        ],
        "meshes": [{"primitives": [prim]}],
    });
    let s = load(&bin.write_gltf(dir.path(), "tri", rest)).unwrap();
    assert_eq!(s.mesh.len(), 1);
    let [a, b, c] = s.mesh.corners(0);
    assert!(close(a, Vec3::new(10.0, 0.0, 0.0)), "{a}");
    assert!(close(b, Vec3::new(10.0, 0.0, -2.0)), "{b}");
    assert!(close(c, Vec3::new(10.0, 2.0, 0.0)), "{c}");
    // The +z normal turns to +x, and the CCW front agrees with it.
    for n in &s.mesh.normals {
        assert!(close(*n, Vec3::X), "{n}");
    }
    assert!(s.mesh.cross(0).normalize().dot(Vec3::X) > 0.999);
    // glTF's v runs down the image; ours runs up.
    assert_eq!(s.mesh.uvs[0], Vec2::new(0.0, 1.0));
    assert_eq!(s.mesh.uvs[2], Vec2::new(0.0, 0.75));
    // No camera: a default one looking at the centre from +z; no light: a white environment.
    assert!(has_warning(&s, "default camera"), "{:?}", s.warnings);
    assert!(has_warning(&s, "constant white environment"), "{:?}", s.warnings);
    let env = s.environment.as_ref().expect("environment");
    assert_eq!(env.scale, Vec3::ONE);
    assert!(env.texture.is_none());
    let centre = s.mesh.bounds().center();
    assert!(close(s.camera.look_at, centre));
    assert!(s.camera.position.z > centre.z + 1.0 && s.camera.position.y > centre.y);
    assert_eq!((s.film.width, s.film.height), (1280, 720));
    // Every vertex is inside the default camera's image, and one is near its edge.
    let (mut inside, mut edge) = (true, false);
    for p in [a, b, c] {
        let fwd = (s.camera.look_at - s.camera.position).normalize();
        let right = fwd.cross(s.camera.up).normalize();
        let up = right.cross(fwd);
        let d = p - s.camera.position;
        let depth = d.dot(fwd);
        let tan_v = (0.5 * s.camera.fov_y_deg.to_radians()).tan();
        let (sx, sy) = (
            d.dot(right) / (depth * tan_v * 1280.0 / 720.0),
            d.dot(up) / (depth * tan_v),
        );
        inside &= sx.abs() <= 1.0 && sy.abs() <= 1.0;
        edge |= sx.abs().max(sy.abs()) > 0.8;
    }
    assert!(inside && edge, "the default camera frames the triangle");
}

#[test]
fn mirroring_transform_keeps_the_front_and_strips_fans_lines_convert_or_skip() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let tri = triangle(&mut bin);
    // A unit quad in z = 0 as a strip (0,1,2,3 zig-zag) and as a fan, no indices, facing +z.
    let strip = bin.f32s(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 1.0, 0.0], "VEC3", 3);
    let fan = bin.f32s(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 1.0, 0.0], "VEC3", 3);
    let rest = json!({
        "nodes": [{"mesh": 0, "scale": [-1, 1, 1]}, {"mesh": 1}],
        "meshes": [
            {"primitives": [tri]},
            {"primitives": [
                {"attributes": {"POSITION": strip}, "mode": 5},
                {"attributes": {"POSITION": fan}, "mode": 6},
                {"attributes": {"POSITION": fan}, "mode": 1},
            ]},
        ],
    });
    // No "scenes": every root node is drawn.
    let s = load(&bin.write_gltf(dir.path(), "modes", rest)).unwrap();
    assert_eq!(s.mesh.len(), 1 + 2 + 2);
    // The mirrored triangle: its winding is reversed so its front follows its (transformed) normal.
    let n = s.mesh.normals[s.mesh.indices[0][0] as usize];
    assert!(close(n, Vec3::Z));
    assert!(s.mesh.cross(0).dot(n) > 0.0);
    assert!(s.mesh.corners(0).iter().any(|p| close(*p, Vec3::new(-1.0, 0.0, 0.0))));
    // Strip and fan triangles all face +z and cover the unit square.
    for t in 1..5 {
        assert!(s.mesh.cross(t).normalize().dot(Vec3::Z) > 0.999, "triangle {t}");
    }
    let area: f32 = (1..5).map(|t| s.mesh.area(t)).sum();
    assert!((area - 2.0).abs() < 1e-5);
    assert!(
        has_warning(&s, "point and line primitives are skipped"),
        "{:?}",
        s.warnings
    );
}

/// A 2×1 PNG of the given pixels.
fn png(dir: &Path, name: &str, px: [[u8; 3]; 2]) {
    let mut img = image::RgbImage::new(2, 1);
    img.put_pixel(0, 0, image::Rgb(px[0]));
    img.put_pixel(1, 0, image::Rgb(px[1]));
    img.save(dir.join(name)).unwrap();
}

#[test]
fn materials_map_metallic_roughness_emission_and_transmission() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    png(d, "base.png", [[128, 128, 128], [255, 255, 255]]);
    // Roughness in G (mean 0.5), metalness in B (mean 0.2), linear.
    png(d, "mr.png", [[0, 255, 51], [0, 0, 51]]);
    let mut bin = Bin::default();
    let tri = triangle(&mut bin);
    let prim = |m: Option<usize>| {
        let mut p = tri.clone();
        if let Some(m) = m {
            p["material"] = json!(m);
        }
        p
    };
    let rest = json!({
        "extensionsUsed": ["KHR_materials_emissive_strength", "KHR_materials_transmission", "KHR_materials_ior"],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [prim(Some(0)), prim(Some(1)), prim(Some(2)), prim(Some(3)), prim(Some(4)), prim(Some(5)), prim(None)]}],
        "images": [{"uri": "base.png"}, {"uri": "mr.png"}, {"uri": "missing.png"}, {"uri": "base.png"}],
        "textures": [{"source": 0}, {"source": 1}, {"source": 2}, {"source": 3}],
        "materials": [
            {"name": "plastic", "alphaMode": "BLEND",
             "pbrMetallicRoughness": {"baseColorFactor": [0.8, 0.4, 0.2, 1], "metallicFactor": 0, "roughnessFactor": 0.5,
                                      "baseColorTexture": {"index": 0}}},
            {"name": "gold", "alphaMode": "MASK",
             "pbrMetallicRoughness": {"baseColorFactor": [0.9, 0.6, 0.3, 1], "metallicFactor": 1, "roughnessFactor": 0.2,
                                      "baseColorTexture": {"index": 3}}},
            {"name": "lamp", "doubleSided": true, "emissiveFactor": [1, 0.5, 0.25],
             "extensions": {"KHR_materials_emissive_strength": {"emissiveStrength": 4}},
             "pbrMetallicRoughness": {"baseColorFactor": [0, 0, 0, 1]}},
            {"name": "glass",
             "extensions": {"KHR_materials_transmission": {"transmissionFactor": 1}, "KHR_materials_ior": {"ior": 1.33}},
             "pbrMetallicRoughness": {"baseColorFactor": [1, 0.9, 0.8, 1], "metallicFactor": 0, "roughnessFactor": 0}},
            {"name": "packed",
             "pbrMetallicRoughness": {"baseColorFactor": [0.5, 0.5, 0.5, 1], "metallicRoughnessTexture": {"index": 1}}},
            {"name": "lost", "pbrMetallicRoughness": {"baseColorFactor": [0.3, 0.3, 0.3, 1], "metallicFactor": 0,
                                                      "baseColorTexture": {"index": 2}}},
        ],
    });
    let file = bin.write_gltf(d, "mats", rest);
    // Image 2 of material "lost" cannot be read: an error by default.
    let e = load(&file).unwrap_err();
    assert!(
        matches!(e, Error::MissingAssets { .. }) && e.to_string().contains("image 2"),
        "{e}"
    );
    let opts = crate::scene::load::LoadOptions {
        allow_missing_assets: true,
    };
    let s = crate::scene::load::load_with(&file, &opts).unwrap();
    let by_name = |n: &str| {
        s.materials
            .iter()
            .find(|m| m.name == n)
            .unwrap_or_else(|| panic!("no material {n}"))
    };

    let plastic = by_name("plastic");
    assert!(close(plastic.diffuse, Vec3::new(0.8, 0.4, 0.2)));
    // GGX of α = roughness² = 0.25 with Schlick's Fresnel of F0 0.04.
    assert_eq!(
        plastic.microfacet,
        MicrofacetLobe::new(0.25, 0.25, Fresnel::Schlick { f0: Vec3::splat(0.04) }, Vec3::ONE)
    );
    assert_eq!(plastic.specular, Vec3::ZERO);
    assert!(plastic.specular_texture.is_none());
    let tex = plastic.diffuse_texture.expect("base colour texture");
    // sRGB 128 decodes to about 0.2159 linear.
    assert!((s.textures[tex.0 as usize].texels[0].x - 0.21586).abs() < 1e-4);

    // A metal: no diffuse, glossy = base colour, textured by the same (shared) image.
    let gold = by_name("gold");
    assert_eq!(gold.diffuse, Vec3::ZERO);
    assert!(gold.diffuse_texture.is_none());
    assert!(matches!(gold.microfacet.fresnel, Fresnel::Schlick { f0 } if close(f0, Vec3::new(0.9, 0.6, 0.3))));
    assert_eq!(
        gold.specular_texture,
        Some(tex),
        "one texture for both uses of base.png"
    );
    assert!((gold.microfacet.alpha_x - 0.04).abs() < 1e-6);
    assert_eq!(
        s.textures.len(),
        1,
        "base.png is decoded once; missing.png adds nothing"
    );

    let lamp = by_name("lamp");
    assert!(close(lamp.emission, Vec3::new(4.0, 2.0, 1.0)));
    assert!(lamp.two_sided && lamp.is_emissive());

    let glass = by_name("glass");
    assert_eq!(
        glass.specular_kind,
        Specular::Dielectric {
            eta: 1.33,
            tint: Vec3::new(1.0, 0.9, 0.8)
        }
    );

    // metallic = 1 × mean(B) = 0.2, roughness = 1 × mean(G) = 0.5.
    let packed = by_name("packed");
    assert!(close(packed.diffuse, Vec3::splat(0.5 * 0.8)), "{}", packed.diffuse);
    assert!(
        matches!(packed.microfacet.fresnel, Fresnel::Schlick { f0 } if close(f0, Vec3::splat(0.04 * 0.8 + 0.5 * 0.2))),
        "{:?}",
        packed.microfacet
    );
    assert!((packed.microfacet.alpha_x - 0.25).abs() < 1e-5);

    // Missing image: the factor alone, with a warning.
    let lost = by_name("lost");
    assert!(lost.diffuse_texture.is_none());
    assert!(close(lost.diffuse, Vec3::splat(0.3)));
    assert!(has_warning(&s, "image 2 could not be read"), "{:?}", s.warnings);

    // The spec's default material: white, fully metallic, fully rough.
    let default = by_name("mats.gltf default material");
    assert_eq!(default.diffuse, Vec3::ZERO);
    assert_eq!(
        default.microfacet,
        MicrofacetLobe::new(1.0, 1.0, Fresnel::Schlick { f0: Vec3::ONE }, Vec3::ONE)
    );

    // BLEND and MASK give one warning; the emitter means no environment is added.
    assert_eq!(s.warnings.iter().filter(|w| w.contains("alphaMode")).count(), 1);
    assert!(s.environment.is_none());
    assert_eq!(s.mesh.material.len(), 7);
}

#[test]
fn punctual_lights_follow_their_nodes() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let tri = triangle(&mut bin);
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let rest = json!({
        "extensionsUsed": ["KHR_lights_punctual"],
        "extensions": {"KHR_lights_punctual": {"lights": [
            {"type": "point", "color": [1, 0.5, 0.25], "intensity": 10},
            {"type": "spot", "intensity": 3, "spot": {"innerConeAngle": 0.2, "outerConeAngle": 0.5}},
            {"type": "directional", "color": [0.5, 0.5, 0.5], "intensity": 2},
        ]}},
        "nodes": [
            {"mesh": 0},
            {"translation": [1, 2, 3], "extensions": {"KHR_lights_punctual": {"light": 0}}},
            // Rotated −90° about x: local −z points down (−y).
            {"translation": [0, 4, 0], "rotation": [-h, 0, 0, h], "extensions": {"KHR_lights_punctual": {"light": 1}}},
            {"extensions": {"KHR_lights_punctual": {"light": 2}}},
        ],
        "meshes": [{"primitives": [tri]}],
    });
    let s = load(&bin.write_gltf(dir.path(), "lights", rest)).unwrap();
    assert_eq!(s.lights.len(), 3);
    match s.lights[0] {
        SceneLight::Point { position, intensity } => {
            assert!(close(position, Vec3::new(1.0, 2.0, 3.0)));
            assert!(close(intensity, Vec3::new(10.0, 5.0, 2.5)));
        }
        l => panic!("expected a point light, got {l:?}"),
    }
    match s.lights[1] {
        SceneLight::Spot {
            position,
            direction,
            intensity,
            cos_inner,
            cos_outer,
        } => {
            assert!(close(position, Vec3::new(0.0, 4.0, 0.0)));
            assert!(close(direction, -Vec3::Y), "{direction}");
            assert!(close(intensity, Vec3::splat(3.0)));
            assert!((cos_inner - 0.2f32.cos()).abs() < 1e-6 && (cos_outer - 0.5f32.cos()).abs() < 1e-6);
        }
        l => panic!("expected a spot light, got {l:?}"),
    }
    match s.lights[2] {
        SceneLight::Directional { direction, irradiance } => {
            assert!(close(direction, -Vec3::Z));
            assert!(close(irradiance, Vec3::ONE));
        }
        l => panic!("expected a directional light, got {l:?}"),
    }
    assert!(s.environment.is_none());
    assert!(!has_warning(&s, "no light"));
}

#[test]
fn the_first_perspective_camera_is_used() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let tri = triangle(&mut bin);
    let h = std::f32::consts::FRAC_1_SQRT_2;
    let rest = json!({
        "cameras": [
            {"type": "orthographic", "orthographic": {"xmag": 1, "ymag": 1, "znear": 0.1, "zfar": 10}},
            {"type": "perspective", "perspective": {"yfov": 0.8, "aspectRatio": 2.0, "znear": 0.1}},
            {"type": "perspective", "perspective": {"yfov": 0.3, "znear": 0.1}},
        ],
        "scene": 0,
        "scenes": [{"nodes": [0, 1, 2, 3]}],
        "nodes": [
            {"mesh": 0},
            {"camera": 0},
            // Turned 90° about y: looks along −x.
            {"camera": 1, "translation": [5, 1, 0], "rotation": [0, h, 0, h]},
            {"camera": 2, "translation": [0, 0, 9]},
        ],
        "meshes": [{"primitives": [tri]}],
    });
    let s = load(&bin.write_gltf(dir.path(), "cam", rest)).unwrap();
    let c = s.camera;
    assert!(close(c.position, Vec3::new(5.0, 1.0, 0.0)));
    assert!(close((c.look_at - c.position).normalize(), -Vec3::X), "{}", c.look_at);
    assert!(close(c.up.normalize(), Vec3::Y));
    assert!((c.fov_y_deg - 0.8f32.to_degrees()).abs() < 1e-4);
    assert!(!c.mirror_x);
    assert_eq!((s.film.width, s.film.height), (1440, 720));
    assert!(has_warning(&s, "orthographic camera 0"), "{:?}", s.warnings);
    assert!(!has_warning(&s, "default camera"));
    // Camera +x (right) is forward × up: here −x × y = −z.
    assert!(close((c.look_at - c.position).cross(c.up).normalize(), -Vec3::Z));
}

/// A mesh with every feature the readers handle: u16 indices, a strided
/// interleaved view, and a sparse accessor.
fn sparse_doc(bin: &mut Bin) -> Value {
    // Interleaved position + normal, stride 24.
    let mut inter = Vec::new();
    for (p, n) in [
        ([0.0f32, 0.0, 0.0], [0.0f32, 0.0, 1.0]),
        ([1.0, 0.0, 0.0], [0.0, 0.0, 1.0]),
        ([7.0, 7.0, 7.0], [0.0, 0.0, 1.0]),
    ] {
        inter.extend(p.iter().chain(n.iter()).flat_map(|x| x.to_le_bytes()));
    }
    let pos = bin.push(&inter, 5126, "VEC3", 3, json!({}));
    let view = bin.accessors[pos]["bufferView"].as_u64().unwrap() as usize;
    bin.views[view]["byteStride"] = json!(24);
    bin.accessors
        .push(json!({"bufferView": view, "byteOffset": 12, "componentType": 5126, "count": 3, "type": "VEC3"}));
    let nor = bin.accessors.len() - 1;
    // Sparse: replace vertex 2 (7, 7, 7) by (0, 1, 0).
    let si = bin.u32s(&[2]);
    let si_view = bin.accessors[si]["bufferView"].clone();
    let sv = bin.f32s(&[0.0, 1.0, 0.0], "VEC3", 3);
    let sv_view = bin.accessors[sv]["bufferView"].clone();
    bin.accessors[pos]["sparse"] = json!({
        "count": 1,
        "indices": {"bufferView": si_view, "componentType": 5125},
        "values": {"bufferView": sv_view},
    });
    let idx = bin.u16s(&[0, 1, 2]);
    json!({
        "nodes": [{"mesh": 0, "translation": [0, 0, -1]}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": pos, "NORMAL": nor}, "indices": idx}]}],
    })
}

#[test]
fn glb_data_uri_and_external_buffer_load_the_same() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let rest = sparse_doc(&mut bin);
    let a = load(&bin.write_gltf(dir.path(), "ext", rest.clone())).unwrap();
    let b = load(&bin.write_glb(dir.path(), "bin", rest.clone())).unwrap();
    let c = load(&bin.write_data_uri(dir.path(), "inline", rest)).unwrap();
    assert_eq!(a.mesh.len(), 1);
    let want = [
        Vec3::new(0.0, 0.0, -1.0),
        Vec3::new(1.0, 0.0, -1.0),
        Vec3::new(0.0, 1.0, -1.0),
    ];
    for s in [&a, &b, &c] {
        let got = s.mesh.corners(0);
        for (g, w) in got.iter().zip(want) {
            assert!(close(*g, w), "{g} vs {w} in {}", s.name);
        }
        assert_eq!(s.mesh.normals, a.mesh.normals);
        assert!(close(s.mesh.normals[0], Vec3::Z));
        assert_eq!(s.mesh.indices, a.mesh.indices);
    }
    // A GLB whose header promises more bytes than the file has is an error, not a panic.
    let p = bin.write_glb(dir.path(), "cut", sparse_doc(&mut Bin::default()));
    let bytes = std::fs::read(&p).unwrap();
    std::fs::write(&p, &bytes[..bytes.len() - 8]).unwrap();
    let e = err_of(&p).to_string();
    assert!(e.contains("cut.glb") && e.contains("GLB"), "{e}");
    std::fs::write(&p, &bytes[..10]).unwrap();
    assert!(err_of(&p).to_string().contains("too short"));
}

#[test]
fn a_missing_buffer_is_an_io_error_naming_the_buffer() {
    let dir = tempfile::tempdir().unwrap();
    let mut bin = Bin::default();
    let tri = triangle(&mut bin);
    let doc = bin.doc(
        Some("gone%20away.bin"),
        json!({"nodes": [{"mesh": 0}], "meshes": [{"primitives": [tri]}]}),
    );
    let p = dir.path().join("m.gltf");
    std::fs::write(&p, serde_json::to_vec(&doc).unwrap()).unwrap();
    let e = err_of(&p);
    match &e {
        Error::Io { path, .. } => assert_eq!(path, &dir.path().join("gone away.bin")),
        other => panic!("expected an I/O error, got {other}"),
    }
    let msg = e.to_string();
    assert!(
        msg.contains("buffer 0") && msg.contains("gone%20away.bin") && msg.contains("m.gltf"),
        "{msg}"
    );
}

#[test]
fn short_buffers_and_out_of_range_accessors_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut bin = Bin::default();
    let tri = triangle(&mut bin);
    let rest = json!({"nodes": [{"mesh": 0}], "meshes": [{"primitives": [tri]}]});

    // The .bin file is shorter than the buffer's byteLength.
    let p = bin.write_gltf(d, "short", rest.clone());
    std::fs::write(d.join("short.bin"), &bin.bytes[..bin.bytes.len() - 5]).unwrap();
    let e = err_of(&p);
    assert!(matches!(e, Error::Parse { .. }));
    let msg = e.to_string();
    assert!(
        msg.contains("short.gltf") && msg.contains("buffer 0") && msg.contains("byteLength"),
        "{msg}"
    );

    // An accessor that claims more elements than its view holds.
    let mut big = bin.doc(Some("ok.bin"), rest.clone());
    big["accessors"][1]["count"] = json!(4);
    std::fs::write(d.join("ok.bin"), &bin.bytes).unwrap();
    std::fs::write(d.join("big.gltf"), serde_json::to_vec(&big).unwrap()).unwrap();
    let msg = err_of(&d.join("big.gltf")).to_string();
    assert!(
        msg.contains("big.gltf") && msg.contains("accessor 1") && msg.contains("NORMAL"),
        "{msg}"
    );

    // A view that lies outside its buffer.
    let mut outside = bin.doc(Some("ok.bin"), rest.clone());
    outside["bufferViews"][0]["byteOffset"] = json!(1000);
    std::fs::write(d.join("outside.gltf"), serde_json::to_vec(&outside).unwrap()).unwrap();
    let msg = err_of(&d.join("outside.gltf")).to_string();
    assert!(
        msg.contains("accessor 0") && msg.contains("bufferView 0") && msg.contains("outside buffer 0"),
        "{msg}"
    );

    // A vertex index past the vertices.
    let mut bad = Bin::default();
    let pos = bad.f32s(&[0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0], "VEC3", 3);
    let idx = bad.u8s(&[0, 1, 3]);
    let rest = json!({"nodes": [{"mesh": 0}], "meshes": [{"primitives": [{"attributes": {"POSITION": pos}, "indices": idx}]}]});
    let msg = err_of(&bad.write_gltf(d, "index", rest)).to_string();
    assert!(msg.contains("accessor 1") && msg.contains("vertex index 3"), "{msg}");
}

#[test]
fn bad_json_versions_and_required_extensions_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let write = |name: &str, text: &str| {
        let p = d.join(name);
        std::fs::write(&p, text).unwrap();
        p
    };
    let msg = err_of(&write("broken.gltf", "{\"asset\": {\"version\": \"2.0\"},,}")).to_string();
    assert!(
        msg.contains("broken.gltf") && msg.contains("invalid glTF") && msg.contains("line 1"),
        "{msg}"
    );
    let msg = err_of(&write(
        "old.gltf",
        "{\"asset\": {\"version\": \"1.0\"}, \"meshes\": {}}",
    ))
    .to_string();
    assert!(msg.contains("unsupported glTF version 1.0"), "{msg}");
    let msg = err_of(&write("future.gltf", "{\"asset\": {\"version\": \"3.0\"}}")).to_string();
    assert!(msg.contains("unsupported glTF version 3.0"), "{msg}");
    let msg = err_of(&write(
        "draco.gltf",
        "{\"asset\": {\"version\": \"2.0\"}, \"extensionsUsed\": [\"KHR_draco_mesh_compression\"], \
         \"extensionsRequired\": [\"KHR_draco_mesh_compression\"]}",
    ))
    .to_string();
    assert!(
        msg.contains("extensionsRequired") && msg.contains("KHR_draco_mesh_compression"),
        "{msg}"
    );
    // A valid file with nothing in it.
    let msg = err_of(&write("empty.gltf", "{\"asset\": {\"version\": \"2.0\"}}")).to_string();
    assert!(msg.contains("no triangles and no light"), "{msg}");
}

#[test]
fn a_gltf_mesh_in_a_toml_scene_takes_the_transform_and_keeps_its_lights() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    png(d, "base.png", [[200, 100, 50], [10, 20, 30]]);
    let mut bin = Bin::default();
    let mut tri = triangle(&mut bin);
    tri["material"] = json!(0);
    let rest = json!({
        "extensions": {"KHR_lights_punctual": {"lights": [{"type": "point", "intensity": 5}]}},
        "cameras": [{"type": "perspective", "perspective": {"yfov": 0.5, "znear": 0.1}}],
        "nodes": [{"mesh": 0}, {"translation": [0, 0, 1], "extensions": {"KHR_lights_punctual": {"light": 0}}}, {"camera": 0}],
        "meshes": [{"primitives": [tri]}],
        "images": [{"uri": "base.png"}],
        "textures": [{"source": 0}],
        "materials": [{"name": "metal", "pbrMetallicRoughness": {"baseColorTexture": {"index": 0}}}],
    });
    bin.write_gltf(d, "part", rest);
    let toml = "[camera]\nposition = [0, 0, 5]\nlook_at = [0, 0, 0]\nfov_y = 40\n\n\
                [[mesh]]\nfile = \"part.gltf\"\n\n\
                [[mesh]]\nfile = \"part.gltf\"\ntransform = { scale = 2, translate = [10, 0, 0] }\n";
    let p = d.join("scene.toml");
    std::fs::write(&p, toml).unwrap();
    let s = load(&p).unwrap();
    assert_eq!(s.mesh.len(), 2);
    assert!(close(s.mesh.corners(1)[1], Vec3::new(12.0, 0.0, 0.0)));
    // The glTF's light, once untransformed and once moved with its [[mesh]].
    let positions: Vec<Vec3> = s
        .lights
        .iter()
        .map(|l| match *l {
            SceneLight::Point { position, .. } => position,
            other => panic!("{other:?}"),
        })
        .collect();
    assert_eq!(positions.len(), 2);
    assert!(close(positions[0], Vec3::Z) && close(positions[1], Vec3::new(10.0, 0.0, 2.0)));
    // The scene file's camera wins, with a warning.
    assert_eq!(s.camera.fov_y_deg, 40.0);
    assert!(has_warning(&s, "camera is ignored"), "{:?}", s.warnings);
    assert!(s.environment.is_none());
    // Each copy's metal points at its own copy of the texture (indices remapped in the merge).
    assert_eq!(s.textures.len(), 2);
    for (k, tri_mat) in s.mesh.material.iter().enumerate() {
        let m = &s.materials[tri_mat.0 as usize];
        assert_eq!(m.specular_texture, Some(TextureId(k as u32)), "copy {k}");
    }
}

/// Triangle counts and sizes of `shared/scenes/polyhaven-furniture` (its SOURCE.md).
const POLYHAVEN: [(&str, usize, [f32; 3]); 7] = [
    ("painted_wooden_cabinet_1k.gltf", 2_227, [1.20, 1.18, 0.62]),
    ("painted_wooden_cabinet_02_1k.gltf", 966, [1.00, 2.57, 0.73]),
    ("painted_wooden_stool_1k.gltf", 676, [0.39, 0.58, 0.41]),
    ("sofa_03_1k.gltf", 8_004, [2.73, 1.12, 0.93]),
    ("wooden_bookshelf_worn_1k.gltf", 10_106, [1.37, 2.06, 0.58]),
    ("wooden_table_02_1k.gltf", 196, [1.13, 0.80, 0.71]),
    ("tea_set_01_1k.gltf", 40_296, [0.92, 0.17, 0.48]),
];

#[test]
fn polyhaven_furniture_loads_with_the_documented_counts_and_sizes() {
    let Some(dir) = shared_scenes()
        .map(|p| p.join("polyhaven-furniture"))
        .filter(|p| p.is_dir())
    else {
        eprintln!("skipping: shared/scenes/polyhaven-furniture not found");
        return;
    };
    for (file, triangles, size) in POLYHAVEN {
        let t0 = std::time::Instant::now();
        let s = load(&dir.join(file)).unwrap_or_else(|e| panic!("{file}: {e}"));
        let secs = t0.elapsed().as_secs_f64();
        eprintln!(
            "{file}: {} triangles (+{} degenerate), {} materials, {} textures, {:.2} s; warnings: {:?}",
            s.mesh.len(),
            s.skipped_degenerate,
            s.materials.len(),
            s.textures.len(),
            secs,
            s.warnings
        );
        assert_eq!(s.mesh.len() + s.skipped_degenerate, triangles, "{file}");
        let b = s.mesh.bounds();
        let e = b.extent();
        eprintln!("  size {:.3} x {:.3} x {:.3} m", e.x, e.y, e.z);
        for m in &s.materials {
            eprintln!(
                "  material `{}`: kd {:.3} ks {:.3} n {:.1}",
                m.name, m.diffuse, m.specular, m.exponent
            );
        }
        // SOURCE.md's sizes come from the accessors' min/max boxes moved by the
        // node transforms: never smaller than the vertices' box, and larger where a
        // part is rotated (the cabinet's door: 0.72 m of vertices, 0.73 m of boxes).
        for k in 0..3 {
            assert!(
                e[k] <= size[k] + 0.006 && e[k] >= size[k] - 0.012,
                "{file}: size {e} vs {size:?}"
            );
        }
        assert!(b.min.y.abs() < 0.01, "{file} stands on y = 0 (min y {})", b.min.y);
        // Textured wood and cloth: every material is diffuse-textured and not metallic.
        for m in &s.materials {
            assert!(
                m.diffuse_texture.is_some() && m.diffuse.max_element() > 0.5,
                "{file}: {m:?}"
            );
        }
        assert!(
            s.environment.is_some(),
            "{file} has no light: the white environment lights it"
        );
        assert!(has_warning(&s, "default camera"));
    }
}

#[test]
fn a_toml_scene_with_the_polyhaven_sofa() {
    let Some(dir) = shared_scenes()
        .map(|p| p.join("polyhaven-furniture"))
        .filter(|p| p.is_dir())
    else {
        eprintln!("skipping: shared/scenes/polyhaven-furniture not found");
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let sofa = dir.join("sofa_03_1k.gltf");
    let toml = format!(
        "[camera]\nposition = [0, 1.5, 4]\nlook_at = [0, 0.5, 0]\nfov_y = 40\n\n\
         [[mesh]]\nfile = {:?}\ntransform = {{ rotate = {{ axis = [0, 1, 0], degrees = 90 }}, translate = [1, 0, 0] }}\n\n\
         [[light]]\ntype = \"point\"\nposition = [0, 3, 2]\nintensity = 20\n",
        sofa.display().to_string()
    );
    let p = tmp.path().join("sofa.toml");
    std::fs::write(&p, toml).unwrap();
    let s = load(&p).unwrap();
    assert_eq!(s.mesh.len() + s.skipped_degenerate, 8_004);
    assert_eq!(s.lights.len(), 1);
    assert!(s.environment.is_none());
    // Turned 90° about y, the sofa's 2.73 m length runs along z.
    let e = s.mesh.bounds().extent();
    assert!((e.z - 2.73).abs() < 0.006 && (e.x - 0.93).abs() < 0.006, "{e}");
    assert!((s.mesh.bounds().center().x - 1.0).abs() < 0.05);
    assert_eq!(s.materials.len(), 2);
    assert!(has_warning(&s, "alphaMode"));
}

#[test]
fn corrupted_files_are_errors_never_panics() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    // An attribute index past the accessors (the gltf crate's own check would index with it).
    let mut bin = Bin::default();
    let tri = triangle(&mut bin);
    let mut doc = bin.doc(None, json!({"nodes": [{"mesh": 0}], "meshes": [{"primitives": [tri]}]}));
    doc["meshes"][0]["primitives"][0]["attributes"]["POSITION"] = json!(99);
    let p = d.join("index.glb");
    std::fs::write(&p, glb(&serde_json::to_vec(&doc).unwrap(), &bin.bytes)).unwrap();
    let msg = err_of(&p).to_string();
    assert!(msg.contains("POSITION"), "{msg}");

    // Every truncation and every single-byte change of a small GLB loads or fails cleanly.
    let mut bin = Bin::default();
    let rest = sparse_doc(&mut bin);
    let good = std::fs::read(bin.write_glb(d, "good", rest)).unwrap();
    let p = d.join("bad.glb");
    let (mut ok, mut failed) = (0, 0);
    for cut in 0..good.len() {
        std::fs::write(&p, &good[..cut]).unwrap();
        match load(&p) {
            Ok(_) => ok += 1,
            Err(_) => failed += 1,
        }
    }
    for at in 0..good.len() {
        for value in [0u8, b'9', 0xff] {
            let mut b = good.clone();
            b[at] = value;
            std::fs::write(&p, &b).unwrap();
            match load(&p) {
                Ok(_) => ok += 1,
                Err(_) => failed += 1,
            }
        }
    }
    eprintln!("corrupted GLBs: {ok} loaded, {failed} refused");
    assert!(failed > good.len(), "every truncation must fail");
}
