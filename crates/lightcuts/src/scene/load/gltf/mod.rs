//! glTF 2.0 input (`.gltf` with external or `data:` buffers, and binary `.glb`):
//! meshes under their node transforms, `pbrMetallicRoughness` materials mapped
//! onto our diffuse + one-glossy-lobe model, `KHR_lights_punctual` lights and
//! the first perspective camera.
//!
//! The JSON (and the GLB container) is parsed and validated by the `gltf`
//! crate; buffers, images and accessors are read here, so that a missing or
//! short buffer, or an accessor reaching past its data, is an error naming the
//! file, the buffer URI or the accessor (never a panic).
//!
//! * **Geometry.** The default scene's nodes (else scene 0's, else every root
//!   node), with their world transforms; each primitive of mode `TRIANGLES`,
//!   `TRIANGLE_STRIP` or `TRIANGLE_FAN` (strips and fans are converted; points
//!   and lines are skipped with a warning). `POSITION`, `NORMAL` (inverse
//!   transpose, renormalised), `TEXCOORD_0` (v flipped to our bottom-up
//!   convention); indices of any unsigned type, or none; any component type,
//!   normalised or not; sparse accessors. A transform with negative determinant
//!   reverses the winding. Skins and morph targets are ignored (bind pose /
//!   base shape, with a warning).
//! * **Materials.** With base colour `b` (factor × texture, sRGB decoded),
//!   metallic `m` and roughness `r`: `diffuse = b·(1 − m)`, glossy
//!   `specular = F0·(1 − m) + b·m` with `F0 = 0.04` (or `((ior − 1)/(ior + 1))²`
//!   with `KHR_materials_ior`), Phong exponent
//!   [`phong_exponent_from_alpha`]`(r²)`. The base-colour texture textures the
//!   diffuse term, and also the glossy term when `m ≥ 0.5` (for `m < 0.5` the
//!   glossy term uses the texture's mean colour). We have no per-texel
//!   roughness or metalness: a `metallicRoughnessTexture` is averaged over the
//!   image once (G = roughness, B = metallic, linear) and multiplies the
//!   factors. `emissiveFactor` × `KHR_materials_emissive_strength` is the
//!   emitted radiance (an emissive texture is averaged, with a warning);
//!   `doubleSided` makes an emitter two-sided. `KHR_materials_transmission`
//!   with `transmission · (1 − m) > 0.5` makes a smooth dielectric of index
//!   `ior` (default 1.5) tinted by the base colour. `alphaMode` `BLEND`/`MASK`
//!   is drawn opaque (one warning per file); normal and occlusion textures
//!   are ignored silently (normal maps are expected in most files). A
//!   primitive without a material gets glTF's default (base colour 1,
//!   metallic 1, roughness 1: a rough white metal). A missing or undecodable
//!   image is a warning: the factor alone is used.
//! * **Lights** (`KHR_lights_punctual`): point, spot (inner/outer cone
//!   angles) and directional, placed by their node; spot and directional
//!   lights shine along the node's −z. glTF gives candela (point, spot) and lux
//!   (directional); we take `intensity × colour` as W/sr and W/m² unchanged.
//!   Dividing by 683 lm/W would be the photometric conversion, but glTF files
//!   are authored for viewers that use the number as-is with exposure 1, so
//!   that makes typical files about 683× too dark. `range` is ignored
//!   (inverse-square fall-off everywhere).
//! * **Camera.** The first perspective camera met in a depth-first walk of the
//!   scene's nodes: it looks along its node's −z with +y up; `yfov` is the
//!   vertical field of view; `aspectRatio` gives a film of 720 rows
//!   (else 1280 × 720). A mirroring node transform mirrors the image. Without
//!   one, a default camera (fov 45°, 1280 × 720) frames the scene's bounding
//!   box from the +z side, slightly above, looking towards −z, with a
//!   warning.
//! * **No light at all** (no punctual light, no emissive material): a constant
//!   white environment is added, with a warning, so that a model renders as
//!   in a model viewer.
//!
//! A glTF named from a TOML scene (`[[mesh]] file = "x.gltf"`) gives its
//! triangles and materials to that scene under the `[[mesh]]` transform; its
//! punctual lights are kept (moved by the same transform); its cameras are
//! ignored with a warning (the scene file has its own `[camera]`); no
//! environment is added.

use super::texture::srgb_to_linear;
use super::{merge, MeshData};
use crate::error::{Error, Result};
use crate::math::{Vec2, Vec3};
use crate::scene::material::{dielectric_f0, phong_exponent_from_alpha, Specular};
use crate::scene::{
    Camera, EnvMapping, Environment, Film, FovAxis, Material, RenderDefaults, Scene, SceneLight, Texture, TextureId,
    TriangleMesh,
};
use ::gltf::accessor::{DataType, Dimensions};
use ::gltf::mesh::Mode;
use base64::Engine as _;
use glam::{Mat3, Mat4};
use std::collections::HashMap;
use std::path::{Path, PathBuf};
use std::rc::Rc;

/// What a glTF file holds, in its own world space (node transforms applied).
pub(crate) struct GltfData {
    /// Triangles, materials, textures and warnings.
    pub mesh: MeshData,
    /// Punctual lights.
    pub lights: Vec<SceneLight>,
    /// The first perspective camera and the film its aspect ratio implies.
    pub camera: Option<(Camera, Film)>,
    /// How many nodes carry a camera (perspective or not).
    pub cameras_seen: usize,
}

/// Load a `.gltf` or `.glb` file as a whole scene.
pub(crate) fn load(path: &Path) -> Result<Scene> {
    let data = read(path)?;
    let mut scene = Scene {
        name: path.display().to_string(),
        camera: default_camera(&TriangleMesh::default()),
        film: Film {
            width: 1280,
            height: 720,
        },
        mesh: TriangleMesh::default(),
        materials: Vec::new(),
        textures: Vec::new(),
        lights: data.lights,
        environment: None,
        render: RenderDefaults::default(),
        skipped_degenerate: 0,
        warnings: Vec::new(),
        sockets: Vec::new(),
    };
    merge(&mut scene, data.mesh, path)?;
    if scene.mesh.is_empty() && scene.lights.is_empty() {
        return Err(Error::InvalidScene {
            path: path.into(),
            msg: "the glTF file has no triangles and no light".into(),
        });
    }
    match data.camera {
        Some((camera, film)) => {
            scene.camera = camera;
            scene.film = film;
        }
        None => {
            scene.camera = default_camera(&scene.mesh);
            scene.warnings.push(format!(
                "{}: no perspective camera; using a default camera (fov 45°) framing the scene from +z",
                path.display()
            ));
        }
    }
    if !scene.has_light() {
        scene.environment = Some(Environment {
            texture: None,
            mapping: EnvMapping::Equirectangular,
            env_from_world: Mat3::IDENTITY,
            scale: Vec3::ONE,
        });
        scene.warnings.push(format!(
            "{}: no light (no KHR_lights_punctual light, no emissive material); \
             lighting it with a constant white environment",
            path.display()
        ));
    }
    let mut seen = std::collections::HashSet::new();
    scene.warnings.retain(|w| seen.insert(w.clone()));
    Ok(scene)
}

/// Read a glTF named by a TOML scene's `[[mesh]]`: its triangles and
/// materials, and its punctual lights (in the glTF's space; move them with
/// [`transform_lights`]). Cameras are ignored with a warning.
pub(crate) fn load_mesh(path: &Path) -> Result<(MeshData, Vec<SceneLight>)> {
    let mut data = read(path)?;
    if data.cameras_seen > 0 {
        data.mesh.warnings.push(format!(
            "{}: its camera is ignored (the scene file's [camera] is used)",
            path.display()
        ));
    }
    Ok((data.mesh, data.lights))
}

/// Move lights by the affine transform `m` (directions by its linear part, renormalised).
pub(crate) fn transform_lights(lights: &mut [SceneLight], m: Mat4) {
    let dir = |d: Vec3| m.transform_vector3(d).normalize_or_zero();
    for l in lights {
        match l {
            SceneLight::Point { position, .. } => *position = m.transform_point3(*position),
            SceneLight::Spot {
                position, direction, ..
            } => {
                *position = m.transform_point3(*position);
                *direction = dir(*direction);
            }
            SceneLight::Directional { direction, .. } => *direction = dir(*direction),
        }
    }
}

/// A camera (vertical fov 45°, for a 16:9 film) that sees the bounding box of
/// `mesh` from the +z side, a little above, looking at the box's centre
/// towards −z: as close as it can be with every corner of the box in view,
/// plus a 5% margin.
fn default_camera(mesh: &TriangleMesh) -> Camera {
    let b = mesh.bounds();
    let usable = !b.is_empty() && b.diagonal().is_finite() && b.diagonal() > 0.0;
    let center = if usable { b.center() } else { Vec3::ZERO };
    let fov_y_deg: f32 = 45.0;
    let tan_v = (0.5 * fov_y_deg.to_radians()).tan();
    let tan_h = tan_v * 16.0 / 9.0;
    // `back` points from the centre to the eye.
    let back = Vec3::new(0.0, 0.3, 1.0).normalize();
    let forward = -back;
    let right = forward.cross(Vec3::Y).normalize();
    let up = right.cross(forward);
    let mut distance: f32 = 1.0;
    if usable {
        distance = 0.0;
        for p in b.corners() {
            let d = p - center;
            // Depth of the corner in front of the eye is distance + d·forward.
            let need = (d.dot(up).abs() / tan_v).max(d.dot(right).abs() / tan_h) - d.dot(forward);
            distance = distance.max(need);
        }
        distance = (1.05 * distance).max(0.5 * b.diagonal());
    }
    Camera {
        position: center + back * distance,
        look_at: center,
        up: Vec3::Y,
        fov_y_deg,
        fov_axis: FovAxis::Vertical,
        mirror_x: false,
        aperture_radius: 0.0,
        focus_distance: None,
    }
}

/// Read the whole file: geometry in world space, materials, lights and the camera.
pub(crate) fn read(path: &Path) -> Result<GltfData> {
    let mut doc = open(path)?;
    let blob = doc.blob.take();
    let buffers = load_buffers(path, &doc, blob)?;
    let mut r = Reader {
        path,
        dir: path.parent().unwrap_or(Path::new("")).to_path_buf(),
        buffers,
        out: MeshData::default(),
        lights: Vec::new(),
        camera: None,
        cameras_seen: 0,
        materials: HashMap::new(),
        images: HashMap::new(),
        colour_textures: HashMap::new(),
        warned: Vec::new(),
    };

    // The nodes to draw: the default scene, else scene 0, else every root node.
    let roots: Vec<::gltf::Node> = match doc.default_scene().or_else(|| doc.scenes().next()) {
        Some(s) => s.nodes().collect(),
        None => {
            let mut is_child = vec![false; doc.nodes().len()];
            for n in doc.nodes() {
                for c in n.children() {
                    if let Some(x) = is_child.get_mut(c.index()) {
                        *x = true;
                    }
                }
            }
            doc.nodes().filter(|n| !is_child[n.index()]).collect()
        }
    };
    // Depth-first, parents before children, in file order.
    let node_count = doc.nodes().len();
    let mut stack: Vec<(::gltf::Node, Mat4, usize)> = roots.into_iter().rev().map(|n| (n, Mat4::IDENTITY, 0)).collect();
    while let Some((node, parent, depth)) = stack.pop() {
        if depth > node_count {
            return Err(Error::parse(
                path,
                None,
                format!("the node hierarchy has a cycle (through node {})", node.index()),
            ));
        }
        let world = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if !world.is_finite() {
            return Err(Error::parse(
                path,
                None,
                format!("node {} has a non-finite transform", node.index()),
            ));
        }
        r.node(&node, world)?;
        for c in node.children().collect::<Vec<_>>().into_iter().rev() {
            stack.push((c, world, depth + 1));
        }
    }
    if r.out.positions.is_empty() && doc.meshes().len() > 0 && doc.nodes().all(|n| n.mesh().is_none()) {
        r.warn(format!("{}: no node uses any of its meshes", path.display()));
    }
    Ok(GltfData {
        mesh: r.out,
        lights: r.lights,
        camera: r.camera,
        cameras_seen: r.cameras_seen,
    })
}

/// Read and parse the file (JSON or GLB), checking the container and the version.
fn open(path: &Path) -> Result<::gltf::Gltf> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let glb = bytes.starts_with(b"glTF");
    let json: &[u8] = if glb { glb_json_chunk(path, &bytes)? } else { &bytes };
    match ::gltf::Gltf::from_slice_without_validation(&bytes).and_then(validate) {
        Ok(doc) => {
            let asset = &doc.as_json().asset;
            check_version(path, &asset.version, asset.min_version.as_deref())?;
            Ok(doc)
        }
        Err(e) => {
            // A glTF 1.0 file does not parse as 2.0: say it is the version.
            if let Ok(v) = ::gltf::json::deserialize::from_slice::<::gltf::json::Value>(json) {
                if let Some(version) = v.pointer("/asset/version").and_then(|x| x.as_str()) {
                    check_version(path, version, None)?;
                }
            }
            Err(describe(path, glb, e))
        }
    }
}

/// The `gltf` crate's validation, less two rules this loader does not need:
/// `POSITION` accessors must have `min`/`max`, and primitives must have
/// `POSITION` (one without is skipped with a warning).
fn validate(doc: ::gltf::Gltf) -> std::result::Result<::gltf::Gltf, ::gltf::Error> {
    use ::gltf::json::validation::{Error as V, Validate};
    let root = doc.as_json();
    // The crate's POSITION check indexes the accessors unchecked: check the index first.
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            for (sem, acc) in &prim.attributes {
                if acc.value() >= root.accessors.len() {
                    let at = ::gltf::json::Path::new()
                        .field("meshes")
                        .index(m)
                        .field("primitives")
                        .index(p)
                        .field("attributes")
                        .key(&match sem {
                            ::gltf::json::validation::Checked::Valid(s) => s.to_string(),
                            ::gltf::json::validation::Checked::Invalid => "?".into(),
                        });
                    return Err(::gltf::Error::Validation(vec![(at, V::IndexOutOfBounds)]));
                }
            }
        }
    }
    let mut errors = Vec::new();
    root.validate(root, ::gltf::json::Path::new, &mut |at, e| {
        let s = at().as_str().to_string();
        let lenient = matches!(e, V::Missing)
            && (s.ends_with("[\"POSITION\"].min")
                || s.ends_with("[\"POSITION\"].max")
                || s.ends_with("[\"POSITION\"]"));
        if !lenient {
            errors.push((at(), e));
        }
    });
    if errors.is_empty() {
        Ok(doc)
    } else {
        Err(::gltf::Error::Validation(errors))
    }
}

/// The JSON chunk of a GLB file, after checking its header (so that the
/// `gltf` crate's parser only sees a well-formed container).
fn glb_json_chunk<'a>(path: &Path, b: &'a [u8]) -> Result<&'a [u8]> {
    let bad = |msg: String| Error::parse(path, None, format!("invalid GLB file: {msg}"));
    let u32_at = |at: usize| {
        b.get(at..at + 4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]) as usize)
    };
    let (Some(version), Some(length), Some(json_len)) = (u32_at(4), u32_at(8), u32_at(12)) else {
        return Err(bad(format!("{} bytes is too short for a GLB header", b.len())));
    };
    if version != 2 {
        return Err(bad(format!(
            "unsupported GLB container version {version} (only glTF 2.0 is supported)"
        )));
    }
    if length > b.len() {
        return Err(bad(format!(
            "the header says {length} bytes but the file has {} (truncated?)",
            b.len()
        )));
    }
    if b.get(16..20) != Some(b"JSON".as_slice()) {
        return Err(bad("the first chunk is not JSON".into()));
    }
    match 20usize.checked_add(json_len) {
        Some(end) if end <= length && length >= 20 => Ok(&b[20..end]),
        _ => Err(bad(format!(
            "the JSON chunk ({json_len} bytes) runs past the end of the file ({length} bytes)"
        ))),
    }
}

/// Only glTF 2.x is read.
fn check_version(path: &Path, version: &str, min_version: Option<&str>) -> Result<()> {
    let major_minor = |v: &str| {
        let mut it = v.split('.').map(|p| p.trim().parse::<u32>().ok());
        (it.next().flatten(), it.next().flatten())
    };
    let unsupported = |v: &str| {
        Error::parse(
            path,
            None,
            format!("unsupported glTF version {v} (only 2.0 is supported)"),
        )
    };
    if major_minor(version).0 != Some(2) {
        return Err(unsupported(version));
    }
    if let Some(min) = min_version {
        match major_minor(min) {
            (Some(2), Some(0)) | (Some(2), None) => {}
            _ => return Err(unsupported(&format!("{version} (minVersion {min})"))),
        }
    }
    Ok(())
}

/// A `gltf` crate error as ours.
fn describe(path: &Path, glb: bool, e: ::gltf::Error) -> Error {
    match e {
        ::gltf::Error::Io(e) => Error::io(path, e),
        ::gltf::Error::Deserialize(e) => {
            let what = if glb { "the GLB's JSON chunk" } else { "the JSON" };
            Error::parse(path, None, format!("invalid glTF: {what}: {e}"))
        }
        ::gltf::Error::Validation(errors) => {
            let list: Vec<String> = errors
                .iter()
                .take(3)
                .map(|(p, e)| {
                    let p = p.as_str();
                    if p.starts_with("extensionsRequired") {
                        format!("{p}: a required extension this loader does not support")
                    } else {
                        format!("{p}: {e}")
                    }
                })
                .collect();
            let more = errors.len().saturating_sub(3);
            let tail = if more > 0 {
                format!(" (and {more} more)")
            } else {
                String::new()
            };
            Error::parse(path, None, format!("invalid glTF: {}{tail}", list.join("; ")))
        }
        ::gltf::Error::Binary(e) => Error::parse(path, None, format!("invalid GLB file: {e}")),
        // Variants that only other features of the crate add (feature unification).
        #[allow(unreachable_patterns)]
        e => Error::parse(path, None, format!("invalid glTF: {e}")),
    }
}

/// Why a URI could not be read.
enum UriError {
    /// A file that could not be read.
    Io(PathBuf, std::io::Error),
    /// A malformed or unsupported URI.
    Bad(String),
}

/// The bytes a URI names: a `data:` URI or a file relative to `dir` (percent-decoded).
fn read_uri(dir: &Path, uri: &str) -> std::result::Result<Vec<u8>, UriError> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let Some((header, payload)) = rest.split_once(',') else {
            return Err(UriError::Bad("a data: URI without a comma".into()));
        };
        return if header.ends_with(";base64") {
            let engine = base64::engine::GeneralPurpose::new(
                &base64::alphabet::STANDARD,
                base64::engine::GeneralPurposeConfig::new()
                    .with_decode_padding_mode(base64::engine::DecodePaddingMode::Indifferent),
            );
            let clean: String = payload.chars().filter(|c| !c.is_ascii_whitespace()).collect();
            engine
                .decode(clean.as_bytes())
                .map_err(|e| UriError::Bad(format!("bad base64 in a data: URI: {e}")))
        } else {
            Ok(percent_decode(payload))
        };
    }
    let file = uri.strip_prefix("file://").unwrap_or(uri);
    if file.contains("://") {
        return Err(UriError::Bad(format!(
            "`{uri}`: only relative file paths and data: URIs are supported"
        )));
    }
    let decoded = String::from_utf8_lossy(&percent_decode(file)).into_owned();
    let p = dir.join(decoded);
    std::fs::read(&p).map_err(|e| UriError::Io(p, e))
}

/// Decode `%XX` escapes (invalid escapes are kept as written).
fn percent_decode(s: &str) -> Vec<u8> {
    let b = s.as_bytes();
    let hex = |c: u8| (c as char).to_digit(16).map(|d| d as u8);
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push(h * 16 + l);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    out
}

/// Every buffer's bytes (exactly `byteLength` of them).
fn load_buffers(path: &Path, doc: &::gltf::Gltf, blob: Option<Vec<u8>>) -> Result<Vec<Vec<u8>>> {
    let dir = path.parent().unwrap_or(Path::new(""));
    let mut out = Vec::new();
    for b in doc.buffers() {
        let i = b.index();
        let (mut data, name) = match b.source() {
            ::gltf::buffer::Source::Bin => {
                let data = blob.clone().ok_or_else(|| {
                    Error::parse(
                        path,
                        None,
                        format!("buffer {i} has no uri and the file has no GLB binary chunk"),
                    )
                })?;
                (data, "the GLB binary chunk".to_string())
            }
            ::gltf::buffer::Source::Uri(uri) => {
                let shown = if uri.starts_with("data:") {
                    "a data: URI".to_string()
                } else {
                    format!("`{uri}`")
                };
                let data = read_uri(dir, uri).map_err(|e| match e {
                    UriError::Io(file, e) => Error::io(
                        file,
                        std::io::Error::new(e.kind(), format!("buffer {i} (uri `{uri}`) of {}: {e}", path.display())),
                    ),
                    UriError::Bad(msg) => Error::parse(path, None, format!("buffer {i}: {msg}")),
                })?;
                (data, shown)
            }
        };
        if data.len() < b.length() {
            return Err(Error::parse(
                path,
                None,
                format!(
                    "buffer {i} ({name}) holds {} bytes, fewer than its byteLength {} (truncated?)",
                    data.len(),
                    b.length()
                ),
            ));
        }
        data.truncate(b.length());
        out.push(data);
    }
    Ok(out)
}

/// Bytes per component.
fn component_size(t: DataType) -> usize {
    match t {
        DataType::I8 | DataType::U8 => 1,
        DataType::I16 | DataType::U16 => 2,
        DataType::U32 | DataType::F32 => 4,
    }
}

/// One component (`b` holds exactly its bytes), normalised to [0, 1] / [−1, 1] if asked.
fn component(b: &[u8], t: DataType, normalized: bool) -> f64 {
    let (v, max) = match t {
        DataType::I8 => (b[0] as i8 as f64, 127.0),
        DataType::U8 => (b[0] as f64, 255.0),
        DataType::I16 => (i16::from_le_bytes([b[0], b[1]]) as f64, 32767.0),
        DataType::U16 => (u16::from_le_bytes([b[0], b[1]]) as f64, 65535.0),
        DataType::U32 => (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64, 4294967295.0),
        DataType::F32 => return f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64,
    };
    if normalized {
        (v / max).max(-1.0)
    } else {
        v
    }
}

/// Which decoded image a cache entry is (a file path, or an image index for embedded data).
#[derive(Clone, PartialEq, Eq, Hash)]
enum ImageKey {
    File(PathBuf),
    Embedded(usize),
}

/// State while walking the nodes.
struct Reader<'a> {
    path: &'a Path,
    dir: PathBuf,
    buffers: Vec<Vec<u8>>,
    out: MeshData,
    lights: Vec<SceneLight>,
    camera: Option<(Camera, Film)>,
    cameras_seen: usize,
    /// glTF material index (`None` = the default material) → index in `out.materials`.
    materials: HashMap<Option<usize>, u32>,
    /// Decoded images (`None`: failed, already warned about).
    images: HashMap<ImageKey, Option<Rc<image::RgbImage>>>,
    /// Images already made into colour (sRGB) textures → index in `out.textures`.
    colour_textures: HashMap<ImageKey, u32>,
    /// Warning topics given once per file.
    warned: Vec<&'static str>,
}

impl Reader<'_> {
    /// Add a warning unless the same text was given already.
    fn warn(&mut self, msg: String) {
        if !self.out.warnings.contains(&msg) {
            self.out.warnings.push(msg);
        }
    }
    /// Add a warning for `topic` only the first time.
    fn warn_once(&mut self, topic: &'static str, msg: String) {
        if !self.warned.contains(&topic) {
            self.warned.push(topic);
            self.warn(msg);
        }
    }
    fn err(&self, msg: String) -> Error {
        Error::parse(self.path, None, msg)
    }

    /// One node: its mesh, light and camera under world transform `world`.
    fn node(&mut self, node: &::gltf::Node, world: Mat4) -> Result<()> {
        if let Some(mesh) = node.mesh() {
            if node.skin().is_some() {
                let msg = format!(
                    "{}: skinning is ignored (meshes are drawn in their bind pose)",
                    self.path.display()
                );
                self.warn_once("skin", msg);
            }
            self.mesh(&mesh, world)?;
        }
        if let Some(light) = node.light() {
            self.light(&light, node.index(), world);
        }
        if let Some(camera) = node.camera() {
            self.cameras_seen += 1;
            if self.camera.is_none() {
                self.camera(&camera, node.index(), world);
            }
        }
        Ok(())
    }

    fn camera(&mut self, camera: &::gltf::Camera, node: usize, world: Mat4) {
        let p = match camera.projection() {
            ::gltf::camera::Projection::Perspective(p) => p,
            ::gltf::camera::Projection::Orthographic(_) => {
                let msg = format!(
                    "{}: orthographic camera {} (node {node}) is not supported; skipped",
                    self.path.display(),
                    camera.index()
                );
                self.warn(msg);
                return;
            }
        };
        let yfov = p.yfov();
        let position = world.transform_point3(Vec3::ZERO);
        let forward = world.transform_vector3(-Vec3::Z).normalize_or_zero();
        let up = world.transform_vector3(Vec3::Y);
        let aspect = p.aspect_ratio();
        let usable = yfov > 0.0
            && yfov < std::f32::consts::PI
            && position.is_finite()
            && forward != Vec3::ZERO
            && forward.cross(up).length() > 1e-6 * up.length()
            && aspect.is_none_or(|a| a.is_finite() && a > 0.0);
        if !usable {
            let msg = format!(
                "{}: camera {} (node {node}) has a degenerate transform, yfov or aspect ratio; skipped",
                self.path.display(),
                camera.index()
            );
            self.warn(msg);
            return;
        }
        let film = match aspect {
            Some(a) => Film {
                width: ((720.0 * a).round() as u32).clamp(1, 16384),
                height: 720,
            },
            None => Film {
                width: 1280,
                height: 720,
            },
        };
        let cam = Camera {
            position,
            look_at: position + forward,
            up,
            fov_y_deg: yfov.to_degrees(),
            fov_axis: FovAxis::Vertical,
            // A mirroring transform maps the camera's +x to −(forward × up).
            mirror_x: Mat3::from_mat4(world).determinant() < 0.0,
            aperture_radius: 0.0,
            focus_distance: None,
        };
        self.camera = Some((cam, film));
    }

    fn light(&mut self, light: &::gltf::khr_lights_punctual::Light, node: usize, world: Mat4) {
        use ::gltf::khr_lights_punctual::Kind;
        let power = Vec3::from(light.color()) * light.intensity();
        let position = world.transform_point3(Vec3::ZERO);
        let direction = world.transform_vector3(-Vec3::Z).normalize_or_zero();
        let skip = |r: &mut Self, why: &str| {
            let msg = format!(
                "{}: light {} (node {node}) {why}; skipped",
                r.path.display(),
                light.index()
            );
            r.warn(msg);
        };
        if !power.is_finite() || power.min_element() < 0.0 {
            return skip(self, "has a negative or non-finite intensity or colour");
        }
        let needs_direction = !matches!(light.kind(), Kind::Point);
        if !position.is_finite() || (needs_direction && (direction == Vec3::ZERO || !direction.is_finite())) {
            return skip(self, "has a degenerate transform");
        }
        let l = match light.kind() {
            Kind::Point => SceneLight::Point {
                position,
                intensity: power,
            },
            Kind::Directional => SceneLight::Directional {
                direction,
                irradiance: power,
            },
            Kind::Spot {
                inner_cone_angle,
                outer_cone_angle,
            } => {
                let outer = outer_cone_angle.clamp(1e-4, std::f32::consts::FRAC_PI_2);
                let inner = inner_cone_angle.clamp(0.0, outer);
                if !(outer_cone_angle.is_finite() && inner_cone_angle.is_finite()) {
                    return skip(self, "has non-finite cone angles");
                }
                SceneLight::Spot {
                    position,
                    direction,
                    intensity: power,
                    cos_inner: inner.cos(),
                    cos_outer: outer.cos(),
                }
            }
        };
        self.lights.push(l);
    }

    /// Append every triangle primitive of `mesh` under `world`.
    fn mesh(&mut self, mesh: &::gltf::Mesh, world: Mat4) -> Result<()> {
        let linear = Mat3::from_mat4(world);
        let normal_matrix = linear.inverse().transpose();
        let flip = linear.determinant() < 0.0;
        let mesh_name = match mesh.name() {
            Some(n) => format!("mesh {} `{n}`", mesh.index()),
            None => format!("mesh {}", mesh.index()),
        };
        for prim in mesh.primitives() {
            let what = format!("{mesh_name} primitive {}", prim.index());
            let mode = prim.mode();
            if !matches!(mode, Mode::Triangles | Mode::TriangleStrip | Mode::TriangleFan) {
                let msg = format!(
                    "{}: point and line primitives are skipped (first: {what}, mode {mode:?})",
                    self.path.display()
                );
                self.warn_once("mode", msg);
                continue;
            }
            if prim.morph_targets().len() > 0 {
                let msg = format!(
                    "{}: morph targets are ignored (the base shape is drawn)",
                    self.path.display()
                );
                self.warn_once("morph", msg);
            }
            let Some(pos_acc) = prim.get(&::gltf::Semantic::Positions) else {
                let msg = format!("{}: {what} has no POSITION; skipped", self.path.display());
                self.warn(msg);
                continue;
            };
            let positions = self.vectors::<3>(&pos_acc, &format!("POSITION of {what}"))?;
            let n = positions.len();
            let normals = match prim.get(&::gltf::Semantic::Normals) {
                Some(a) => Some(self.vectors::<3>(&a, &format!("NORMAL of {what}"))?),
                None => None,
            };
            let uvs = match prim.get(&::gltf::Semantic::TexCoords(0)) {
                Some(a) => Some(self.vectors::<2>(&a, &format!("TEXCOORD_0 of {what}"))?),
                None => None,
            };
            for (name, len) in [
                ("NORMAL", normals.as_ref().map(Vec::len)),
                ("TEXCOORD_0", uvs.as_ref().map(Vec::len)),
            ] {
                if let Some(len) = len.filter(|&l| l != n) {
                    return Err(self.err(format!("{what}: {name} has {len} entries but POSITION has {n}")));
                }
            }
            let indices: Vec<u32> = match prim.indices() {
                Some(a) => self.indices(&a, &format!("indices of {what}"), n)?,
                None => (0..n as u32).collect(),
            };
            let triangles = triangulate(mode, &indices);
            let material = self.material(prim.material())?;

            let base = self.out.positions.len();
            if base + n > u32::MAX as usize {
                return Err(self.err("too many vertices (more than 2^32)".into()));
            }
            let base = base as u32;
            self.out
                .positions
                .extend(positions.iter().map(|&p| world.transform_point3(Vec3::from(p))));
            match normals {
                Some(ns) => self
                    .out
                    .normals
                    .extend(ns.iter().map(|&v| (normal_matrix * Vec3::from(v)).normalize_or_zero())),
                None => self.out.normals.extend(std::iter::repeat_n(Vec3::ZERO, n)),
            }
            match uvs {
                Some(uv) => self.out.uvs.extend(uv.iter().map(|&[u, v]| Vec2::new(u, 1.0 - v))),
                None => self.out.uvs.extend(std::iter::repeat_n(Vec2::ZERO, n)),
            }
            for t in triangles {
                let [a, b, c] = t.map(|i| i + base);
                self.out.indices.push(if flip { [a, c, b] } else { [a, b, c] });
                self.out.material.push(material);
            }
        }
        Ok(())
    }

    /// The bytes of buffer view `view`, checked against its buffer.
    fn view_bytes(&self, view: &::gltf::buffer::View, what: &str) -> Result<&[u8]> {
        let b = view.buffer().index();
        let buf = self.buffers.get(b).map(Vec::as_slice).unwrap_or(&[]);
        let start = view.offset();
        let end = start.checked_add(view.length());
        end.and_then(|end| buf.get(start..end)).ok_or_else(|| {
            self.err(format!(
                "{what}: bufferView {} (bytes {start}..{}) lies outside buffer {b} ({} bytes)",
                view.index(),
                start.saturating_add(view.length()),
                buf.len()
            ))
        })
    }

    /// An accessor's elements as `count × dims` numbers (normalised integers
    /// mapped to [0, 1] / [−1, 1]), sparse substitutions applied.
    fn accessor(&self, acc: &::gltf::Accessor, what: &str) -> Result<(usize, Vec<f64>)> {
        let what = format!("accessor {} ({what})", acc.index());
        let dims = match acc.dimensions() {
            Dimensions::Scalar => 1,
            Dimensions::Vec2 => 2,
            Dimensions::Vec3 => 3,
            Dimensions::Vec4 => 4,
            d => return Err(self.err(format!("{what}: a {d:?} accessor is not vertex data"))),
        };
        let ty = acc.data_type();
        let cs = component_size(ty);
        let elem = cs * dims;
        let count = acc.count();
        let norm = acc.normalized();
        let beyond = |v: usize| {
            self.err(format!(
                "{what}: its {count} elements reach beyond the end of bufferView {v}"
            ))
        };
        let mut out = Vec::new();
        match acc.view() {
            Some(view) => {
                let bytes = self.view_bytes(&view, &what)?;
                let stride = view.stride().unwrap_or(elem);
                if stride < elem {
                    return Err(self.err(format!(
                        "{what}: bufferView {} has byteStride {stride}, less than the element size {elem}",
                        view.index()
                    )));
                }
                if count > 0 {
                    let needed = stride
                        .checked_mul(count - 1)
                        .and_then(|x| x.checked_add(elem))
                        .and_then(|x| x.checked_add(acc.offset()));
                    if needed.is_none_or(|x| x > bytes.len()) {
                        return Err(beyond(view.index()));
                    }
                }
                out.reserve(count * dims);
                for i in 0..count {
                    let at = acc.offset() + i * stride;
                    let e = bytes.get(at..at + elem).ok_or_else(|| beyond(view.index()))?;
                    out.extend(e.chunks_exact(cs).map(|c| component(c, ty, norm)));
                }
            }
            None => {
                if count > 1 << 22 {
                    return Err(self.err(format!("{what}: {count} elements without a bufferView is too many")));
                }
                out = vec![0.0; count * dims];
            }
        }
        if let Some(sparse) = acc.sparse() {
            let k = sparse.count();
            let idx = sparse.indices();
            let isz = match idx.index_type() {
                ::gltf::accessor::sparse::IndexType::U8 => 1,
                ::gltf::accessor::sparse::IndexType::U16 => 2,
                ::gltf::accessor::sparse::IndexType::U32 => 4,
            };
            let ity = match isz {
                1 => DataType::U8,
                2 => DataType::U16,
                _ => DataType::U32,
            };
            let iview = idx.view();
            let ibytes = self.view_bytes(&iview, &what)?;
            let ib = k
                .checked_mul(isz)
                .and_then(|n| n.checked_add(idx.offset()))
                .and_then(|end| ibytes.get(idx.offset()..end))
                .ok_or_else(|| beyond(iview.index()))?;
            let vals = sparse.values();
            let vview = vals.view();
            let vbytes = self.view_bytes(&vview, &what)?;
            let vb = k
                .checked_mul(elem)
                .and_then(|n| n.checked_add(vals.offset()))
                .and_then(|end| vbytes.get(vals.offset()..end))
                .ok_or_else(|| beyond(vview.index()))?;
            for (ic, vc) in ib.chunks_exact(isz).zip(vb.chunks_exact(elem)) {
                let i = component(ic, ity, false) as usize;
                if i >= count {
                    return Err(self.err(format!("{what}: sparse index {i} is not below the count {count}")));
                }
                for (j, c) in vc.chunks_exact(cs).enumerate() {
                    out[i * dims + j] = component(c, ty, norm);
                }
            }
        }
        Ok((dims, out))
    }

    /// A `VECn` float attribute.
    fn vectors<const N: usize>(&self, acc: &::gltf::Accessor, what: &str) -> Result<Vec<[f32; N]>> {
        let (dims, v) = self.accessor(acc, what)?;
        if dims != N {
            return Err(self.err(format!(
                "accessor {} ({what}) has {dims} components per element, not {N}",
                acc.index()
            )));
        }
        Ok(v.chunks_exact(N)
            .map(|c| std::array::from_fn(|i| c[i] as f32))
            .collect())
    }

    /// Vertex indices, each checked against the vertex count `n`.
    fn indices(&self, acc: &::gltf::Accessor, what: &str, n: usize) -> Result<Vec<u32>> {
        if !matches!(acc.data_type(), DataType::U8 | DataType::U16 | DataType::U32) || acc.normalized() {
            return Err(self.err(format!(
                "accessor {} ({what}) must hold unsigned integers, not {:?}",
                acc.index(),
                acc.data_type()
            )));
        }
        let (dims, v) = self.accessor(acc, what)?;
        if dims != 1 {
            return Err(self.err(format!("accessor {} ({what}) must be SCALAR", acc.index())));
        }
        v.into_iter()
            .map(|x| {
                let i = x as u32;
                if (i as usize) < n {
                    Ok(i)
                } else {
                    Err(self.err(format!(
                        "accessor {} ({what}): vertex index {i} is out of range (the primitive has {n} vertices)",
                        acc.index()
                    )))
                }
            })
            .collect()
    }

    /// Decode an image once (by file, or by index for embedded data); `None` after a warning.
    fn image(&mut self, img: &::gltf::Image) -> Option<(ImageKey, Rc<image::RgbImage>)> {
        let (key, bytes) = match img.source() {
            ::gltf::image::Source::Uri { uri, .. } if !uri.starts_with("data:") => {
                let file = uri.strip_prefix("file://").unwrap_or(uri);
                let p = self
                    .dir
                    .join(String::from_utf8_lossy(&percent_decode(file)).into_owned());
                let key = ImageKey::File(p);
                if let Some(hit) = self.images.get(&key) {
                    return hit.clone().map(|i| (key, i));
                }
                (key, read_uri(&self.dir, uri))
            }
            src => {
                let key = ImageKey::Embedded(img.index());
                if let Some(hit) = self.images.get(&key) {
                    return hit.clone().map(|i| (key, i));
                }
                let bytes = match src {
                    ::gltf::image::Source::Uri { uri, .. } => read_uri(&self.dir, uri),
                    ::gltf::image::Source::View { view, .. } => self
                        .view_bytes(&view, &format!("image {}", img.index()))
                        .map(<[u8]>::to_vec)
                        .map_err(|e| UriError::Bad(e.to_string())),
                };
                (key, bytes)
            }
        };
        let decoded = match bytes {
            Ok(b) => decode_image(&b),
            Err(UriError::Io(p, e)) => Err(format!("{}: {e}", p.display())),
            Err(UriError::Bad(m)) => Err(m),
        };
        let result = match decoded {
            Ok(i) => Some(Rc::new(i)),
            Err(e) => {
                let msg = format!(
                    "{}: image {} could not be read ({e}); using the material's factor alone",
                    self.path.display(),
                    img.index()
                );
                self.warn(msg);
                None
            }
        };
        self.images.insert(key.clone(), result.clone());
        result.map(|i| (key, i))
    }

    /// The sRGB colour texture of `info`, as an index into `out.textures` (made once per image).
    fn colour_texture(&mut self, info: &::gltf::texture::Info) -> Option<u32> {
        self.check_tex_coord(info.tex_coord());
        let (key, img) = self.image(&info.texture().source())?;
        if let Some(&t) = self.colour_textures.get(&key) {
            return Some(t);
        }
        let table: [f32; 256] = std::array::from_fn(|i| srgb_to_linear(i as u8));
        let texels = img
            .pixels()
            .map(|p| Vec3::new(table[p[0] as usize], table[p[1] as usize], table[p[2] as usize]))
            .collect();
        let path = match &key {
            ImageKey::File(p) => p.display().to_string(),
            ImageKey::Embedded(i) => format!("{} (image {i})", self.path.display()),
        };
        let t = self.out.textures.len() as u32;
        self.out.textures.push(Texture {
            path,
            width: img.width(),
            height: img.height(),
            texels,
        });
        self.colour_textures.insert(key, t);
        Some(t)
    }

    /// The mean of an image: linear values of the raw codes (`srgb = false`) or sRGB-decoded.
    fn image_mean(&mut self, info: &::gltf::texture::Info, srgb: bool) -> Option<Vec3> {
        self.check_tex_coord(info.tex_coord());
        let (_, img) = self.image(&info.texture().source())?;
        let table: [f64; 256] = std::array::from_fn(|i| {
            if srgb {
                srgb_to_linear(i as u8) as f64
            } else {
                i as f64 / 255.0
            }
        });
        let mut sum = [0.0f64; 3];
        for p in img.pixels() {
            for c in 0..3 {
                sum[c] += table[p[c] as usize];
            }
        }
        let n = (img.width() as f64 * img.height() as f64).max(1.0);
        Some(Vec3::new((sum[0] / n) as f32, (sum[1] / n) as f32, (sum[2] / n) as f32))
    }

    fn check_tex_coord(&mut self, set: u32) {
        if set != 0 {
            let msg = format!(
                "{}: a texture uses TEXCOORD_{set}; only TEXCOORD_0 is read, so it is used instead",
                self.path.display()
            );
            self.warn_once("texcoord", msg);
        }
    }

    /// The index in `out.materials` of a primitive's material (made once).
    fn material(&mut self, m: ::gltf::Material) -> Result<u32> {
        if let Some(&i) = self.materials.get(&m.index()) {
            return Ok(i);
        }
        let file = self
            .path
            .file_name()
            .map_or("glTF".into(), |f| f.to_string_lossy().into_owned());
        let name = match (m.index(), m.name()) {
            (_, Some(n)) => n.to_string(),
            (Some(i), None) => format!("{file} material {i}"),
            (None, None) => format!("{file} default material"),
        };
        if matches!(
            m.alpha_mode(),
            ::gltf::material::AlphaMode::Blend | ::gltf::material::AlphaMode::Mask
        ) {
            let msg = format!(
                "{}: alphaMode BLEND/MASK is drawn opaque (first: material `{name}`)",
                self.path.display()
            );
            self.warn_once("alpha", msg);
        }
        let pbr = m.pbr_metallic_roughness();
        let [r, g, b, _] = pbr.base_color_factor();
        let mut base = Vec3::new(r, g, b);
        let mut metallic = pbr.metallic_factor();
        let mut roughness = pbr.roughness_factor();
        if let Some(info) = pbr.metallic_roughness_texture() {
            if let Some(mean) = self.image_mean(&info, false) {
                roughness *= mean.y;
                metallic *= mean.z;
            }
        }
        let check = |v: f32| v.is_finite().then_some(v.clamp(0.0, 1.0));
        let (Some(metallic), Some(roughness)) = (check(metallic), check(roughness)) else {
            return Err(self.err(format!("material `{name}`: non-finite metallic or roughness")));
        };
        if !base.is_finite() {
            return Err(self.err(format!("material `{name}`: non-finite baseColorFactor")));
        }
        base = base.clamp(Vec3::ZERO, Vec3::ONE);
        let texture = pbr.base_color_texture().and_then(|info| self.colour_texture(&info));

        let ior = m.ior().filter(|x| x.is_finite() && *x >= 1.0);
        let f0 = ior.map_or(0.04, dielectric_f0);
        let mut material = Material {
            name,
            diffuse: base * (1.0 - metallic),
            diffuse_texture: texture.filter(|_| metallic < 1.0).map(TextureId),
            specular: Vec3::splat(f0 * (1.0 - metallic)) + base * metallic,
            specular_texture: None,
            exponent: phong_exponent_from_alpha(roughness * roughness),
            two_sided: m.double_sided(),
            ..Material::default()
        };
        if let Some(t) = texture {
            if metallic >= 0.5 {
                material.specular_texture = Some(TextureId(t));
            } else if metallic > 0.0 {
                let mean = texture_mean(&self.out.textures[t as usize]);
                material.specular = Vec3::splat(f0 * (1.0 - metallic)) + base * mean * metallic;
            }
        }

        // Emission.
        let strength = m.emissive_strength().unwrap_or(1.0);
        let mut emission = Vec3::from(m.emissive_factor()) * strength;
        if let Some(info) = m.emissive_texture() {
            let msg = format!(
                "{}: emissive textures are averaged over the image (first: material `{}`)",
                self.path.display(),
                material.name
            );
            self.warn_once("emissive", msg);
            if let Some(mean) = self.image_mean(&info, true) {
                emission *= mean;
            }
        }
        if !emission.is_finite() || emission.min_element() < 0.0 {
            return Err(self.err(format!(
                "material `{}`: emission must be finite and not negative",
                material.name
            )));
        }
        material.emission = emission;

        // Transmission: a smooth dielectric.
        let transmission = m.transmission().map_or(0.0, |t| t.transmission_factor());
        if transmission * (1.0 - metallic) > 0.5 {
            material.specular_kind = Specular::Dielectric {
                eta: ior.unwrap_or(1.5),
                tint: base,
            };
        }
        let i = self.out.materials.len() as u32;
        self.out.materials.push(material);
        self.materials.insert(m.index(), i);
        Ok(i)
    }
}

/// Mean texel of a texture.
fn texture_mean(t: &Texture) -> Vec3 {
    let sum = t.texels.iter().fold(glam::DVec3::ZERO, |s, &x| s + x.as_dvec3());
    (sum / t.texels.len().max(1) as f64).as_vec3()
}

/// Decode an image file's bytes (PNG, JPEG, TGA; format from the content).
fn decode_image(bytes: &[u8]) -> std::result::Result<image::RgbImage, String> {
    let img = image::ImageReader::new(std::io::Cursor::new(bytes))
        .with_guessed_format()
        .map_err(|e| e.to_string())?
        .decode()
        .map_err(|e| e.to_string())?
        .to_rgb8();
    if img.width() == 0 || img.height() == 0 {
        return Err("the image is empty".into());
    }
    Ok(img)
}

/// Triangles of a primitive's index list (strips and fans as the glTF spec orders them).
fn triangulate(mode: Mode, v: &[u32]) -> Vec<[u32; 3]> {
    let n = v.len();
    match mode {
        Mode::TriangleStrip => (0..n.saturating_sub(2))
            .map(|i| {
                if i % 2 == 0 {
                    [v[i], v[i + 1], v[i + 2]]
                } else {
                    [v[i], v[i + 2], v[i + 1]]
                }
            })
            .collect(),
        Mode::TriangleFan => (1..n.saturating_sub(1)).map(|i| [v[i], v[i + 1], v[0]]).collect(),
        _ => v.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect(),
    }
}

#[cfg(test)]
mod tests;
