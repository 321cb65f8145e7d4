//! pbrt-v4 scene files (a subset): the camera, film, shapes, materials,
//! textures and lights of a `.pbrt` file become a [`Scene`] with every
//! triangle in one world-space mesh.
//!
//! [`load`] reads a whole scene; [`load_mesh`] only its triangles and
//! materials (area lights stay emissive), for a TOML `[[mesh]]`.
//!
//! | directive | support |
//! |---|---|
//! | `Camera "perspective"` | `fov` (of the shorter image axis), `lensradius`/`focaldistance` (thin lens); the CTM at `Camera` is camera-from-world |
//! | `Film` | `xresolution`, `yresolution` (default 1280 × 720); `filename` ignored |
//! | transforms | `Identity`, `Translate`, `Scale`, `Rotate`, `LookAt`, `Transform`, `ConcatTransform` (column-major as written, `CTM = CTM · T`), `CoordinateSystem`/`CoordSysTransform`, `ReverseOrientation`, `ActiveTransform` (start time only) |
//! | blocks | `WorldBegin`, `AttributeBegin/End`, `TransformBegin/End`, `ObjectBegin/End`/`ObjectInstance` (no area lights inside, as in pbrt-v4), `Include`/`Import` (relative to the main file's directory, then the including file's; cycles are errors) |
//! | shapes | `trianglemesh` (`P`, `indices`, `N`, `uv`), `plymesh` (`filename`), `bilinearmesh` (two triangles per patch), `disk` (`radius`, `height`, `innerradius`, `phimax`; 64 segments), `sphere` (`radius`, `zmin`, `zmax`, `phimax`; 64 × 32) |
//! | materials | `diffuse`, `coateddiffuse`, `conductor`, `dielectric`, `thindielectric`, `diffusetransmission`, `coatedconductor`, `mix` (one of its two), `interface` (shapes skipped); `measured`, `hair`, `subsurface` as diffuse with a warning |
//! | textures | `imagemap` (`filename`, `scale`, `invert`, `uscale`/`vscale`/`udelta`/`vdelta`), `checkerboard` (constant `tex1`/`tex2`), `constant`, `scale` |
//! | lights | `AreaLightSource "diffuse"` (`L`, `scale`, `twosided`), `LightSource` `distant`, `point`, `spot`, `infinite` (image or constant); `goniometric`/`projection` skipped with a warning |
//! | ignored | `Integrator`, `Sampler`, `PixelFilter`, `Accelerator`, `Option`, `ColorSpace` (warns unless srgb), `MakeNamedMedium`/`MediumInterface`, `Attribute` (warning) |
//!
//! Unsupported parameters of known directives are warnings (each once);
//! unknown directives, shapes, materials and lights, syntax errors, type
//! mismatches and unbalanced blocks are [`Error::Parse`] errors naming the file
//! (the included file for an error inside an `Include`) and the line.
//! Material mapping: see `scene::material`; roughness α is √roughness unless
//! `remaproughness false`, `uroughness`/`vroughness` are averaged, and
//! a conductor with α < 10⁻³ is a mirror.

mod build;
mod diag;
mod images;
mod lexer;
mod materials;
mod parser;
mod shapes;
mod spectrum;

use super::MeshData;
use crate::error::{Error, Result};
use crate::scene::{Environment, RenderDefaults, Scene, TextureId, TriangleMesh};
use std::path::Path;

/// Load the pbrt-v4 scene `path` (and the files it includes).
pub(crate) fn load(path: &Path) -> Result<Scene> {
    let out = build::build(path, build::Mode::Scene)?;
    let mut scene = Scene {
        name: path.display().to_string(),
        camera: out.camera,
        film: out.film,
        mesh: TriangleMesh::default(),
        materials: Vec::new(),
        textures: Vec::new(),
        lights: out.lights,
        environment: None,
        render: RenderDefaults::default(),
        skipped_degenerate: 0,
        warnings: Vec::new(),
        missing_assets: Vec::new(),
        sockets: Vec::new(),
    };
    super::merge(&mut scene, out.data, path)?;
    if let Some(env) = out.environment {
        let texture = env.texture.map(|t| {
            scene.textures.push(t);
            TextureId((scene.textures.len() - 1) as u32)
        });
        scene.environment = Some(Environment {
            texture,
            mapping: env.mapping,
            env_from_world: env.env_from_world,
            scale: env.scale,
        });
    }
    if scene.mesh.is_empty() && scene.lights.is_empty() && scene.environment.is_none() {
        return Err(Error::InvalidScene {
            path: path.into(),
            msg: "the scene has no shapes and no light".into(),
        });
    }
    if !scene.has_light() {
        return Err(Error::InvalidScene {
            path: path.into(),
            msg: "the scene has no light (no AreaLightSource, LightSource or emissive shape)".into(),
        });
    }
    Ok(scene)
}

/// The triangles and materials of the pbrt-v4 file `path`, in its world space,
/// as a mesh for a TOML scene; its camera and non-area lights are ignored (with
/// a warning when it has lights).
pub(crate) fn load_mesh(path: &Path) -> Result<MeshData> {
    Ok(build::build(path, build::Mode::Mesh)?.data)
}

/// Tokenize all of `src` (a fuzzing entry point: must not panic).
pub(crate) fn fuzz_lex(src: &str) -> usize {
    let mut lex = lexer::Lexer::new(src);
    let mut n = 0;
    while let Ok(Some(_)) = lex.next_token() {
        n += 1;
    }
    n
}

/// Parse all of `src` into directives, stopping at the first error (a fuzzing
/// entry point: must not panic).
pub(crate) fn fuzz_parse(src: &str, file: &Path) -> usize {
    let mut p = parser::Parser::new(src, std::sync::Arc::new(file.to_path_buf()));
    let mut n = 0;
    while let Ok(Some(_)) = p.next_directive() {
        n += 1;
    }
    n
}

#[cfg(test)]
mod tests;
