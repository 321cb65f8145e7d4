//! Scene files: the TOML scene format, which names OBJ+MTL and PLY meshes,
//! explicit lights, the camera, the film and render defaults.
//!
//! [`load`] reads a `.toml` file (or a glTF or pbrt-v4 file, see below; any
//! other extension is an error) and returns a [`Scene`] whose triangles are
//! all in one world-space mesh. The format
//! (version 1) is below and in `docs/scene-format.md`; every table rejects
//! keys it does not know, naming the key and its line.
//!
//! ```toml
//! [camera]
//! position = [278, 273, -800]
//! look_at = [278, 273, 0]
//! fov_y = 39.3076
//!
//! [film]
//! width = 512
//! height = 512
//!
//! [[mesh]]
//! file = "cornell-box.obj"
//!
//! [[mesh]]
//! file = "bunny.ply"
//! transform = { scale = 100, rotate = { axis = [0, 1, 0], degrees = 30 }, translate = [180, 0, 170] }
//! material = { kd = [0.8, 0.8, 0.8] }
//!
//! [[light]]
//! type = "point"
//! position = [278, 500, 279]
//! intensity = [1e5, 1e5, 1e5]
//! ```
//!
//! | key | meaning | default |
//! |---|---|---|
//! | `version` | format version (only `1`) | `1` |
//! | `base` | a whole pbrt-v4 (`.pbrt`) or glTF (`.gltf`, `.glb`) scene to start from: its camera, film, lights, environment and triangles (static geometry); `[camera]`/`[film]` then override | none |
//! | `[camera]` | the camera (optional with `base`) | required without `base` |
//! | `[camera]` `position`, `look_at` | eye and target point, scene units | required |
//! | `[camera]` `up` | up vector | `[0, 1, 0]` |
//! | `[camera]` `fov_y` | vertical field of view, degrees, in (0, 180) | required |
//! | `[camera]` `aperture_radius` | thin-lens radius, scene units (0 = pinhole) | `0` |
//! | `[camera]` `focus_distance` | distance of the plane in focus (> 0) | distance to `look_at` |
//! | `[film]` `width`, `height` | image size in pixels, positive integers | the base's film, else `512`, `512` (when `[film]` is absent) |
//! | `[[mesh]]` `file` | OBJ (with its MTL files), PLY or glTF 2.0 (`.gltf`, `.glb`), relative to the scene file | required |
//! | `[[mesh]]` `transform` | `translate = [x,y,z]`, `rotate = { axis = [..], degrees = .. }`, `scale` (number or `[x,y,z]`), or `matrix` (16 numbers, row-major 4×4, last row `0 0 0 1`); applied scale, then rotate, then translate | identity |
//! | `[[mesh]]` `material` | overrides the material of all the mesh's triangles: `kd`, `ks`, `ns`, `ke` (number or `[r,g,b]`), `two_sided` | the file's (PLY: diffuse 0.5 grey) |
//! | `[[light]]` `type` | `"point"`, `"spot"` or `"directional"` | required |
//! | point | `position`, `intensity` (W/sr, number or RGB) | required |
//! | spot | `position`, `look_at` or `direction`, `intensity` (on the axis, W/sr), `cone_angle` (outer half-angle, degrees, in (0, 180]), `falloff_start` (inner half-angle, degrees) | `falloff_start` = `cone_angle` |
//! | directional | `direction` (the way the light travels), `irradiance` (W/m², number or RGB) | required |
//! | `[[light]]` `scale` | multiplies `intensity` / `irradiance` | `1` |
//! | `[render]` | `method`, `spp`, `indirect`, `error`, `max_cut`, `seed` ([`RenderDefaults`]) | unset |
//! | `[[socket]]` `name`, `min`, `max` | a socket: unique non-empty name, finite box with min < max ([`super::socket`]) | required |
//! | `[[socket]]` `tolerance` | the socket's inside-test tolerance, scene units, > 0 ([`Socket::abs_tolerance`]) | 1e-4 × the box diagonal |
//! | `[[socket]]` `take_static` | the static triangles wholly inside the box become this variant ([`Scene::take_static`]); crossing ones stay errors | none |
//! | `[[socket.variant]]` `name` | a variant of the socket, unique in it; `"empty"` is reserved (always there, the default) | required |
//! | `[[socket.variant.mesh]]` | the variant's meshes, with exactly the keys of `[[mesh]]` | none |
//!
//! Normals are transformed with the inverse transpose of the transform; a
//! transform with negative determinant (a mirror) reverses each triangle's
//! winding so that fronts stay fronts. After loading, degenerate triangles
//! (zero area or non-finite normal) are skipped and counted in
//! [`Scene::skipped_degenerate`]; a NaN or infinite vertex is an error naming
//! the file and vertex; a scene with no light at all (no `[[light]]` and no
//! emissive triangle) is [`Error::InvalidScene`]. Problems recovered from
//! are listed in [`Scene::warnings`]; missing or unreadable textures,
//! environment images and MTL files are [`Error::MissingAssets`] unless
//! [`LoadOptions::allow_missing_assets`] (then warnings, also listed in
//! [`Scene::missing_assets`]).
//! `[render] method` is not checked here: the front end parses it.
//!
//! **Sockets** ([`Scene::sockets`], see [`super::socket`]): each variant is
//! loaded like `[[mesh]]` tables (glTF lights kept) into the socket, not into
//! the scene's mesh. Errors ([`Error::Parse`] with the line): a variant
//! vertex or point/spot light outside its box by more than 1e-4 × the box
//! diagonal (naming the socket, variant and mesh file); a static triangle
//! crossing a box's interior (touching its boundary is allowed; naming the
//! socket and mesh file); overlapping boxes; duplicate or empty names, a
//! variant named `empty`, a box with min ≥ max or non-finite corners. A scene
//! whose only light is inside a variant loads.
//!
//! **glTF 2.0** (`.gltf` with `.bin`/`data:` buffers, `.glb`; the `gltf`
//! submodule documents the mapping): [`load`] reads one as a whole scene (its
//! first perspective camera or a default one framing the model, its
//! `KHR_lights_punctual` lights, or a constant white environment when it has
//! no light at all). A `[[mesh]]` may name one too: its triangles and
//! materials join the scene under the `[[mesh]]` transform, its punctual
//! lights are kept (moved by the same transform), its cameras are ignored
//! with a warning.
//!
//! **pbrt-v4** (`.pbrt`; the `pbrt` submodule lists the supported subset):
//! [`load`] reads one as a whole scene: its camera and film, shapes (PLY and
//! inline meshes, tessellated disks and spheres), materials and textures,
//! area, point, spot and distant lights, and its `infinite` light as
//! [`Scene::environment`]. A `[[mesh]]` may name one too: its triangles and
//! materials join the scene under the `[[mesh]]` transform (area lights stay
//! emissive); its camera and other lights are ignored, with a warning.

#[doc(hidden)]
pub mod fuzzing;
mod gltf;
pub(crate) mod input;
mod obj;
mod pbrt;
mod ply;
mod scene_file;
mod sockets;
mod texture;

use self::scene_file::{
    line_of, toml_error, CameraDesc, LightDesc, MaterialDesc, MeshDesc, SceneFile, SocketDesc, TransformDesc,
};
use self::sockets::{check_sockets, load_socket};
use super::{
    Camera, Film, Material, MaterialId, RenderDefaults, Scene, SceneLight, Socket, Texture, TextureId, TriangleMesh,
    Variant,
};
use crate::error::{Error, Result};
use crate::math::{Vec2, Vec3};
use glam::{Mat3, Mat4, Quat};
use std::path::Path;
use toml::Spanned;

/// One mesh file as read, in its own (object) space, before merging.
#[derive(Debug, Default)]
pub(crate) struct MeshData {
    pub positions: Vec<Vec3>,
    pub normals: Vec<Vec3>,
    pub uvs: Vec<Vec2>,
    pub indices: Vec<[u32; 3]>,
    /// Index into `materials` for each triangle.
    pub material: Vec<u32>,
    /// Materials; `diffuse_texture` indexes `textures`.
    pub materials: Vec<Material>,
    pub textures: Vec<Texture>,
    pub warnings: Vec<String>,
    /// The warnings that are missing or unreadable assets (see [`Scene::missing_assets`]).
    pub missing_assets: Vec<String>,
    /// Faces with fewer than 3 vertices dropped while reading.
    pub skipped_degenerate: usize,
}

/// How loading treats what a scene file names but cannot be had.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LoadOptions {
    /// Go on when a texture, environment image or MTL library is missing or
    /// unreadable (including one refused for its size): the material keeps
    /// its plain colour (pbrt: a constant 0.5 or the constant colour), the
    /// environment a constant, and each problem is a warning in
    /// [`Scene::warnings`] and [`Scene::missing_assets`]. Default `false`:
    /// such a scene is [`Error::MissingAssets`], naming the first file, as
    /// pbrt-v4 and Mitsuba refuse it.
    pub allow_missing_assets: bool,
}

/// Load a scene file with the default [`LoadOptions`] (missing assets are an
/// error): see [`load_with`].
pub fn load(path: &Path) -> Result<Scene> {
    load_with(path, &LoadOptions::default())
}

/// Load a scene file: a TOML scene (`.toml`), a glTF 2.0 file (`.gltf`,
/// `.glb`) or a pbrt-v4 file (`.pbrt`); OBJ and PLY meshes are named from a
/// scene file. Missing or unreadable assets are an error unless `opts` allow them.
pub fn load_with(path: &Path, opts: &LoadOptions) -> Result<Scene> {
    let scene = load_any(path)?;
    if !opts.allow_missing_assets {
        if let Some(first) = scene.missing_assets.first() {
            return Err(Error::MissingAssets {
                path: path.into(),
                first: first.clone(),
                more: scene.missing_assets.len() - 1,
            });
        }
    }
    Ok(scene)
}

fn load_any(path: &Path) -> Result<Scene> {
    let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
    if matches!(ext.as_deref(), Some("gltf" | "glb")) {
        return gltf::load(path);
    }
    if ext.as_deref() == Some("pbrt") {
        return pbrt::load(path);
    }
    if ext.as_deref() != Some("toml") {
        let got = ext.map_or("no extension".to_string(), |e| format!("extension `.{e}`"));
        return Err(Error::parse(
            path,
            None,
            format!(
                "unsupported scene file ({got}): scenes are TOML files (.toml, see docs/scene-format.md) \
                 pbrt-v4 files (.pbrt) or glTF 2.0 files (.gltf, .glb); OBJ and PLY meshes are loaded through a scene file's [[mesh]] table"
            ),
        ));
    }
    let src = input::read_to_string(path).map_err(|e| Error::io(path, e))?;
    load_toml_str(path, &src)
}

/// Load a scene from TOML text `src`; `path` names it in messages and is the
/// base of relative mesh paths.
pub fn load_toml_str(path: &Path, src: &str) -> Result<Scene> {
    let file: SceneFile = toml::from_str(src).map_err(|e| toml_error(path, src, &e))?;
    let at = |span: std::ops::Range<usize>| Some(line_of(src, span.start));
    let err = |span: std::ops::Range<usize>, msg: String| Error::parse(path, at(span), msg);

    // Version and camera.
    if let Some(v) = &file.version {
        if *v.get_ref() != 1 {
            return Err(err(
                v.span(),
                format!("unsupported scene format version {} (only 1 exists)", v.get_ref()),
            ));
        }
    }
    // The base scene, if any: its camera, film, lights, environment and meshes.
    let base = path.parent().unwrap_or(Path::new(""));
    let base_scene = match &file.base {
        None => None,
        Some(b) => {
            let file_path = base.join(b.get_ref());
            let ext = file_path
                .extension()
                .and_then(|e| e.to_str())
                .map(str::to_ascii_lowercase);
            let loaded = match ext.as_deref() {
                Some("pbrt") => pbrt::load(&file_path)?,
                Some("gltf" | "glb") => gltf::load(&file_path)?,
                _ => {
                    return Err(err(
                        b.span(),
                        format!(
                            "`base` {}: unsupported format (a base scene is a pbrt-v4 .pbrt or glTF .gltf/.glb file)",
                            file_path.display()
                        ),
                    ))
                }
            };
            Some((loaded, file_path, line_of(src, b.span().start)))
        }
    };

    let camera = match (&file.camera, &base_scene) {
        (Some(c), _) => build_camera(c, &err)?,
        (None, Some((b, _, _))) => b.camera,
        (None, None) => {
            return Err(Error::parse(
                path,
                None,
                "missing table [camera] (give a [camera], or a `base` scene whose camera is used)",
            ))
        }
    };

    // Film.
    let film = match (&file.film, &base_scene) {
        (None, Some((b, _, _))) => b.film,
        (None, None) => Film {
            width: 512,
            height: 512,
        },
        (Some(f), _) => {
            let dim = |v: &Spanned<i64>, key: &str| -> Result<u32> {
                u32::try_from(*v.get_ref()).ok().filter(|&x| x > 0).ok_or_else(|| {
                    err(
                        v.span(),
                        format!("[film] `{key}` must be a positive integer, not {}", v.get_ref()),
                    )
                })
            };
            Film {
                width: dim(&f.width, "width")?,
                height: dim(&f.height, "height")?,
            }
        }
    };

    // Render defaults.
    let render = match file.render {
        None => RenderDefaults::default(),
        Some(r) => RenderDefaults {
            method: r.method,
            spp: r.spp,
            indirect: r.indirect,
            error: r.error,
            max_cut: r.max_cut,
            seed: r.seed,
        },
    };

    let mut scene = Scene {
        name: path.display().to_string(),
        camera,
        film,
        mesh: TriangleMesh::default(),
        materials: Vec::new(),
        textures: Vec::new(),
        lights: Vec::new(),
        environment: None,
        render,
        skipped_degenerate: 0,
        warnings: Vec::new(),
        missing_assets: Vec::new(),
        sockets: Vec::new(),
    };
    let mut static_meshes = Vec::new();
    if let Some((b, file_path, line)) = base_scene {
        static_meshes.push((file_path, 0..b.mesh.len(), line, "`base`"));
        scene.mesh = b.mesh;
        scene.materials = b.materials;
        scene.textures = b.textures;
        scene.lights = b.lights;
        scene.environment = b.environment;
        scene.skipped_degenerate = b.skipped_degenerate;
        scene.warnings = b.warnings;
        scene.missing_assets = b.missing_assets;
    }

    // Meshes.
    for m in &file.meshes {
        let first = scene.mesh.len();
        load_mesh_entry(&mut scene, m, base, path, src, "[[mesh]]")?;
        static_meshes.push((
            base.join(m.get_ref().file.get_ref()),
            first..scene.mesh.len(),
            line_of(src, m.span().start),
            "[[mesh]]",
        ));
    }

    // Lights.
    for l in &file.lights {
        let light = build_light(l.get_ref()).map_err(|msg| err(l.span(), msg))?;
        scene.lights.push(light);
    }

    // Sockets.
    for desc in &file.sockets {
        load_socket(&mut scene, desc, base, path, src)?;
    }
    check_sockets(&scene, &file.sockets, &static_meshes, path, src)?;
    for (i, desc) in file.sockets.iter().enumerate() {
        if let Some(name) = &desc.get_ref().take_static {
            let n = scene
                .take_static(i, name.get_ref())
                .map_err(|e| err(name.span(), format!("[[socket]] `take_static`: {e}")))?;
            if n == 0 {
                return Err(err(
                    name.span(),
                    format!(
                        "socket `{}`: `take_static = \"{}\"`: no static triangle lies wholly inside the box",
                        scene.sockets[i].name,
                        name.get_ref()
                    ),
                ));
            }
        }
    }
    let socket_light = scene.sockets.iter().any(|s| s.variants.iter().any(Variant::has_light));
    let socket_content = scene.sockets.iter().any(|s| s.variants.len() > 1);

    // A scene must be able to show something.
    if scene.mesh.is_empty() && scene.lights.is_empty() && !socket_content {
        return Err(Error::InvalidScene {
            path: path.into(),
            msg: "the scene has no triangles and no light".into(),
        });
    }
    if !scene.has_light() && !socket_light {
        return Err(Error::InvalidScene {
            path: path.into(),
            msg: "the scene has no light (add a [[light]] or give a material an emission `Ke`/`ke`)".into(),
        });
    }
    Ok(scene)
}

/// Load one `[[mesh]]`-style table (`table` names it in messages) and merge
/// it into `scene`, with its glTF lights; `path` and `src` are the scene file.
fn load_mesh_entry(
    scene: &mut Scene,
    entry: &Spanned<MeshDesc>,
    base: &Path,
    path: &Path,
    src: &str,
    table: &str,
) -> Result<()> {
    let err = |span: std::ops::Range<usize>, msg: String| Error::parse(path, Some(line_of(src, span.start)), msg);
    let span = entry.span();
    let m = entry.get_ref();
    let file_path = base.join(m.file.get_ref());
    let kind = file_path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    let mut gltf_lights = Vec::new();
    let mut data = match kind.as_deref() {
        Some("obj") => obj::load(&file_path, m.material.is_none())?,
        Some("pbrt") => pbrt::load_mesh(&file_path)?,
        Some("gltf" | "glb") => {
            let (d, lights) = gltf::load_mesh(&file_path)?;
            gltf_lights = lights;
            d
        }
        Some("ply") => {
            let d = ply::load(&file_path)?;
            if m.material.is_none() {
                scene.warnings.push(format!(
                    "{}: a PLY file has no material and the {table} gives none; using diffuse 0.5 grey",
                    file_path.display()
                ));
            }
            d
        }
        _ => {
            return Err(err(
                m.file.span(),
                format!(
                    "mesh file {}: unsupported format (use .obj, .ply, .gltf, .glb or .pbrt)",
                    file_path.display()
                ),
            ))
        }
    };
    if let Some(mat) = &m.material {
        let material = override_material(mat.get_ref(), &file_path)
            .map_err(|msg| err(mat.span(), format!("{table} material: {msg}")))?;
        data.materials = vec![material];
        data.textures.clear();
        data.material.iter_mut().for_each(|x| *x = 0);
    }
    if let Some(t) = &m.transform {
        let matrix = transform_matrix(t.get_ref()).map_err(|msg| err(t.span(), format!("{table} transform: {msg}")))?;
        apply_transform(&mut data, matrix);
        gltf::transform_lights(&mut gltf_lights, matrix);
    }
    merge(scene, data, &file_path).map_err(|e| match e {
        Error::Parse { path, line: None, msg } if path == file_path => Error::parse(
            path,
            None,
            format!(
                "{msg} (after the transform of the {table} at line {})",
                line_of(src, span.start)
            ),
        ),
        e => e,
    })?;
    scene.lights.extend(gltf_lights);
    Ok(())
}

/// `[camera]` as a [`Camera`], checked.
fn build_camera(c: &CameraDesc, err: &dyn Fn(std::ops::Range<usize>, String) -> Error) -> Result<Camera> {
    let position = Vec3::from(*c.position.get_ref());
    let look_at = Vec3::from(*c.look_at.get_ref());
    let up = c.up.as_ref().map_or(Vec3::Y, |u| Vec3::from(*u.get_ref()));
    for (v, span, key) in [
        (position, c.position.span(), "position"),
        (look_at, c.look_at.span(), "look_at"),
    ] {
        if !v.is_finite() {
            return Err(err(span, format!("[camera] `{key}` must be finite")));
        }
    }
    let forward = look_at - position;
    if forward.length_squared() == 0.0 {
        return Err(err(
            c.look_at.span(),
            "[camera] `look_at` must differ from `position`".into(),
        ));
    }
    if !up.is_finite() || forward.normalize().cross(up).length() <= 1e-6 * up.length() {
        let span = c.up.as_ref().map_or(c.look_at.span(), |u| u.span());
        return Err(err(
            span,
            "[camera] `up` must be finite and not parallel to the view direction".into(),
        ));
    }
    let fov = *c.fov_y.get_ref();
    if !(fov > 0.0 && fov < 180.0) {
        return Err(err(
            c.fov_y.span(),
            format!("[camera] `fov_y` must be in (0, 180) degrees, not {fov}"),
        ));
    }
    let aperture_radius = c.aperture_radius.as_ref().map_or(0.0, |a| *a.get_ref());
    if let Some(a) = &c.aperture_radius {
        if !(aperture_radius >= 0.0 && aperture_radius.is_finite()) {
            return Err(err(
                a.span(),
                format!("[camera] `aperture_radius` must be ≥ 0, not {aperture_radius}"),
            ));
        }
    }
    let focus_distance = match &c.focus_distance {
        None => None,
        Some(f) => {
            let d = *f.get_ref();
            if !(d > 0.0 && d.is_finite()) {
                return Err(err(f.span(), format!("[camera] `focus_distance` must be > 0, not {d}")));
            }
            Some(d)
        }
    };
    Ok(Camera {
        position,
        look_at,
        up,
        fov_y_deg: fov,
        fov_axis: crate::scene::FovAxis::Vertical,
        mirror_x: false,
        aperture_radius,
        focus_distance,
    })
}

/// A `material` table as a [`Material`]; the error is a message.
fn override_material(m: &MaterialDesc, file: &Path) -> std::result::Result<Material, String> {
    let rgb = |v: Option<scene_file::Rgb>, key: &str, default: Vec3| -> std::result::Result<Vec3, String> {
        let c = v.map_or(default, |v| Vec3::from(v.0));
        if !c.is_finite() || c.min_element() < 0.0 {
            return Err(format!("`{key}` must be finite and not negative"));
        }
        Ok(c)
    };
    let exponent = m.ns.unwrap_or(0.0);
    if !(exponent >= 0.0 && exponent.is_finite()) {
        return Err("`ns` must be finite and not negative".into());
    }
    let name = file
        .file_name()
        .map_or("mesh".into(), |f| f.to_string_lossy().into_owned());
    Ok(Material {
        name: format!("{name} (scene override)"),
        diffuse: rgb(m.kd, "kd", Material::default().diffuse)?,
        diffuse_texture: None,
        specular: rgb(m.ks, "ks", Vec3::ZERO)?,
        exponent,
        emission: rgb(m.ke, "ke", Vec3::ZERO)?,
        two_sided: m.two_sided.unwrap_or(false),
        ..Material::default()
    })
}

/// The `world_from_object` matrix of a `transform` table: translate · rotate · scale, or `matrix`.
fn transform_matrix(t: &TransformDesc) -> std::result::Result<Mat4, String> {
    let m = if let Some(values) = &t.matrix {
        if t.translate.is_some() || t.rotate.is_some() || t.scale.is_some() {
            return Err("give either `matrix` or `translate`/`rotate`/`scale`, not both".into());
        }
        let arr: [f32; 16] = values
            .as_slice()
            .try_into()
            .map_err(|_| format!("`matrix` needs 16 numbers, not {}", values.len()))?;
        let m = Mat4::from_cols_array(&arr).transpose();
        if m.row(3) != glam::Vec4::new(0.0, 0.0, 0.0, 1.0) {
            return Err("`matrix` must be affine (its last row 0 0 0 1)".into());
        }
        m
    } else {
        let scale = Vec3::from(t.scale.map_or([1.0; 3], |s| s.0));
        let rotation = match &t.rotate {
            None => Quat::IDENTITY,
            Some(r) => {
                let axis = Vec3::from(r.axis);
                if !axis.is_finite() || axis.length_squared() == 0.0 || !r.degrees.is_finite() {
                    return Err("`rotate` needs a non-zero finite `axis` and finite `degrees`".into());
                }
                Quat::from_axis_angle(axis.normalize(), r.degrees.to_radians())
            }
        };
        let translate = Vec3::from(t.translate.unwrap_or([0.0; 3]));
        Mat4::from_scale_rotation_translation(scale, rotation, translate)
    };
    let det = Mat3::from_mat4(m).determinant();
    if !m.is_finite() || !det.is_finite() || det == 0.0 {
        return Err(format!(
            "the transform must be finite and invertible (determinant {det})"
        ));
    }
    Ok(m)
}

/// Transform positions and normals; a mirror reverses the winding.
fn apply_transform(data: &mut MeshData, m: Mat4) {
    let linear = Mat3::from_mat4(m);
    let normal_matrix = linear.inverse().transpose();
    for p in &mut data.positions {
        *p = m.transform_point3(*p);
    }
    for n in &mut data.normals {
        *n = normal_matrix * *n;
    }
    if linear.determinant() < 0.0 {
        for t in &mut data.indices {
            t.swap(1, 2);
        }
    }
}

/// Append a mesh to the scene: check its vertices, drop degenerate triangles
/// and unused vertices, remap material and texture indices.
fn merge(scene: &mut Scene, data: MeshData, file: &Path) -> Result<()> {
    if let Some(i) = data.positions.iter().position(|p| !p.is_finite()) {
        return Err(Error::parse(file, None, format!("vertex {i} is NaN or infinite")));
    }
    scene.warnings.extend(data.warnings);
    scene.missing_assets.extend(data.missing_assets);
    scene.skipped_degenerate += data.skipped_degenerate;
    let mat_base = scene.materials.len() as u32;
    let tex_base = scene.textures.len() as u32;
    for mut m in data.materials {
        for tex in m.texture_refs_mut() {
            *tex = tex.map(|t| TextureId(t.0 + tex_base));
        }
        scene.materials.push(m);
    }
    scene.textures.extend(data.textures);

    let mesh = &mut scene.mesh;
    let mut remap = vec![u32::MAX; data.positions.len()];
    for (t, tri) in data.indices.iter().enumerate() {
        let Some(corners) = tri
            .iter()
            .map(|&i| data.positions.get(i as usize).copied())
            .collect::<Option<Vec<_>>>()
        else {
            return Err(Error::parse(
                file,
                None,
                format!("triangle {t} refers to a vertex that does not exist"),
            ));
        };
        let cross = (corners[1] - corners[0]).cross(corners[2] - corners[0]);
        if !cross.is_finite() || cross.length_squared() == 0.0 || !cross.normalize().is_finite() {
            scene.skipped_degenerate += 1;
            continue;
        }
        let mut out = [0u32; 3];
        for (o, &i) in out.iter_mut().zip(tri) {
            let i = i as usize;
            if remap[i] == u32::MAX {
                if mesh.positions.len() >= u32::MAX as usize {
                    return Err(Error::parse(file, None, "too many vertices (more than 2^32)"));
                }
                remap[i] = mesh.positions.len() as u32;
                mesh.positions.push(data.positions[i]);
                let n = data.normals.get(i).copied().unwrap_or(Vec3::ZERO).normalize_or_zero();
                mesh.normals.push(n);
                let uv = data
                    .uvs
                    .get(i)
                    .copied()
                    .filter(|uv| uv.is_finite())
                    .unwrap_or(Vec2::ZERO);
                mesh.uvs.push(uv);
            }
            *o = remap[i];
        }
        mesh.indices.push(out);
        let local = data.material.get(t).copied().unwrap_or(0);
        mesh.material.push(MaterialId(mat_base + local));
    }
    Ok(())
}

/// A `[[light]]` table as a [`SceneLight`]; the error is a message.
fn build_light(l: &LightDesc) -> std::result::Result<SceneLight, String> {
    let kind = l.kind.get_ref().as_str();
    let present = [
        ("position", l.position.is_some()),
        ("look_at", l.look_at.is_some()),
        ("direction", l.direction.is_some()),
        ("intensity", l.intensity.is_some()),
        ("irradiance", l.irradiance.is_some()),
        ("scale", l.scale.is_some()),
        ("cone_angle", l.cone_angle.is_some()),
        ("falloff_start", l.falloff_start.is_some()),
    ];
    let allowed: &[&str] = match kind {
        "point" => &["position", "intensity", "scale"],
        "spot" => &[
            "position",
            "look_at",
            "direction",
            "intensity",
            "scale",
            "cone_angle",
            "falloff_start",
        ],
        "directional" => &["direction", "irradiance", "scale"],
        other => {
            return Err(format!(
                "unknown light type `{other}` (expected \"point\", \"spot\" or \"directional\")"
            ))
        }
    };
    if let Some((key, _)) = present.iter().find(|(k, p)| *p && !allowed.contains(k)) {
        return Err(format!("key `{key}` is not used by a {kind} light"));
    }
    let need = |v: Option<[f32; 3]>, key: &str| -> std::result::Result<Vec3, String> {
        let v = Vec3::from(v.ok_or_else(|| format!("a {kind} light needs `{key}`"))?);
        if !v.is_finite() {
            return Err(format!("{kind} light: `{key}` must be finite"));
        }
        Ok(v)
    };
    let scale = l.scale.unwrap_or(1.0);
    if !(scale >= 0.0 && scale.is_finite()) {
        return Err(format!("{kind} light: `scale` must be finite and not negative"));
    }
    let power = |v: Option<scene_file::Rgb>, key: &str| -> std::result::Result<Vec3, String> {
        let v = Vec3::from(v.ok_or_else(|| format!("a {kind} light needs `{key}`"))?.0) * scale;
        if !v.is_finite() || v.min_element() < 0.0 {
            return Err(format!("{kind} light: `{key}` must be finite and not negative"));
        }
        Ok(v)
    };
    let unit = |v: Vec3, key: &str| -> std::result::Result<Vec3, String> {
        let n = v.normalize_or_zero();
        if n == Vec3::ZERO {
            return Err(format!("{kind} light: `{key}` must not be zero"));
        }
        Ok(n)
    };
    Ok(match kind {
        "point" => SceneLight::Point {
            position: need(l.position, "position")?,
            intensity: power(l.intensity, "intensity")?,
        },
        "spot" => {
            let position = need(l.position, "position")?;
            let direction = match (l.look_at, l.direction) {
                (Some(_), Some(_)) => return Err("a spot light takes `look_at` or `direction`, not both".into()),
                (Some(t), None) => unit(Vec3::from(t) - position, "look_at - position")?,
                (None, Some(d)) => unit(need(Some(d), "direction")?, "direction")?,
                (None, None) => return Err("a spot light needs `look_at` or `direction`".into()),
            };
            let outer = l.cone_angle.ok_or("a spot light needs `cone_angle`")?;
            if !(outer > 0.0 && outer <= 180.0) {
                return Err(format!(
                    "spot light: `cone_angle` must be in (0, 180] degrees, not {outer}"
                ));
            }
            let inner = l.falloff_start.unwrap_or(outer);
            if !(inner >= 0.0 && inner <= outer) {
                return Err(format!(
                    "spot light: `falloff_start` must be in [0, cone_angle = {outer}], not {inner}"
                ));
            }
            SceneLight::Spot {
                position,
                direction,
                intensity: power(l.intensity, "intensity")?,
                cos_inner: inner.to_radians().cos(),
                cos_outer: outer.to_radians().cos(),
            }
        }
        _ => SceneLight::Directional {
            direction: unit(need(l.direction, "direction")?, "direction")?,
            irradiance: power(l.irradiance, "irradiance")?,
        },
    })
}

/// Where the shared scenes live, for tests that use them.
#[cfg(test)]
fn shared_scenes() -> Option<std::path::PathBuf> {
    let p = std::path::PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../../../shared/scenes"));
    p.is_dir().then_some(p)
}

#[cfg(test)]
mod tests;
