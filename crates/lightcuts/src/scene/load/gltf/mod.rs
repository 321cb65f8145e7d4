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
//! Buffer and image URIs are relative paths (percent-decoded) or `data:`
//! URIs. A URI that leaves the glTF file's folder (absolute, or climbing
//! above it with `..`, e.g. `../../etc/passwd`) is **refused**: an error for
//! a buffer, a warning and no texture for an image. Special files (FIFOs,
//! devices) are refused too.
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
//!   metallic `m` and roughness `r`: `diffuse = b·(1 − m)`, a GGX lobe
//!   (`scene::microfacet`) of `α = r²` with Schlick's Fresnel of
//!   `F0·(1 − m) + b·m`, `F0 = 0.04` (or `((ior − 1)/(ior + 1))²`
//!   with `KHR_materials_ior`). The base-colour texture textures the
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
use crate::scene::material::{dielectric_f0, Fresnel, MicrofacetLobe, Specular};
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
        missing_assets: Vec::new(),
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

mod file;
mod geometry;
mod materials;
use self::file::*;

#[cfg(test)]
mod tests;
