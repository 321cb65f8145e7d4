//! The scene: plain data that every later stage reads. Triangles are held in
//! one world-space mesh (so a ray hit's primitive index names a triangle),
//! materials and textures are referred to by index, and the explicit lights of
//! the scene file (point, spot, directional) are kept as given; emissive
//! triangles are found from their materials' emission.
//!
//! Loading lives in [`load`]: the TOML scene format (documented there), OBJ+MTL
//! and PLY meshes, and the built-in Cornell box ([`cornell`]).

pub mod camera;
pub mod cornell;
pub mod environment;
pub mod load;
pub mod material;
pub mod microfacet;
pub mod socket;
pub mod surface;

pub use camera::{Camera, FovAxis};
pub use environment::{EnvMapping, Environment};
pub use material::{Material, MaterialId, Texture, TextureId};
pub use socket::{Socket, SocketFill, StaticPart, Variant};

use crate::math::{Aabb, Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// Image size in pixels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Film {
    /// Width in pixels (> 0).
    pub width: u32,
    /// Height in pixels (> 0).
    pub height: u32,
}

/// All triangles of the scene, in world space.
///
/// Invariants: `normals` and `uvs` have one entry per position; a zero normal
/// means "none, use the geometric normal"; `indices` and `material` have one
/// entry per triangle.
#[derive(Clone, Debug, Default)]
pub struct TriangleMesh {
    /// Vertex positions (world space).
    pub positions: Vec<Vec3>,
    /// Per-vertex shading normals (zero where the file gave none).
    pub normals: Vec<Vec3>,
    /// Per-vertex texture coordinates (zero where the file gave none).
    pub uvs: Vec<Vec2>,
    /// Vertex indices of each triangle, counter-clockwise seen from the front.
    pub indices: Vec<[u32; 3]>,
    /// Material of each triangle.
    pub material: Vec<MaterialId>,
}

impl TriangleMesh {
    /// Number of triangles.
    pub fn len(&self) -> usize {
        self.indices.len()
    }
    /// True when there are no triangles.
    pub fn is_empty(&self) -> bool {
        self.indices.is_empty()
    }
    /// The three corners of triangle `t`.
    pub fn corners(&self, t: usize) -> [Vec3; 3] {
        let [a, b, c] = self.indices[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }
    /// Unnormalised geometric normal (length = twice the area), CCW front.
    pub fn cross(&self, t: usize) -> Vec3 {
        let [a, b, c] = self.corners(t);
        (b - a).cross(c - a)
    }
    /// Area of triangle `t`.
    pub fn area(&self, t: usize) -> f32 {
        0.5 * self.cross(t).length()
    }
    /// Bounding box of all vertices.
    pub fn bounds(&self) -> Aabb {
        self.positions.iter().fold(Aabb::EMPTY, |b, &p| b.grow(p))
    }

    /// Append a flat-shaded triangle with its own three vertices, wound so that
    /// its counter-clockwise (front) normal points along `facing`.
    pub fn push_triangle_facing(&mut self, mut tri: [Vec3; 3], facing: Vec3, material: MaterialId) {
        let mut n = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize_or_zero();
        if n.dot(facing) < 0.0 {
            tri.swap(1, 2);
            n = -n;
        }
        let base = self.positions.len() as u32;
        for p in tri {
            self.positions.push(p);
            self.normals.push(n);
            self.uvs.push(Vec2::ZERO);
        }
        self.indices.push([base, base + 1, base + 2]);
        self.material.push(material);
    }

    /// Append the quad `q` as triangles `(q0, q1, q2)` and `(q0, q2, q3)`, both
    /// facing along `facing` (see [`TriangleMesh::push_triangle_facing`]).
    pub fn push_quad_facing(&mut self, q: [Vec3; 4], facing: Vec3, material: MaterialId) {
        self.push_triangle_facing([q[0], q[1], q[2]], facing, material);
        self.push_triangle_facing([q[0], q[2], q[3]], facing, material);
    }
}

/// A light given explicitly in the scene file (area lights come from emissive materials).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum SceneLight {
    /// Isotropic point light of radiant intensity `intensity` (W/sr per channel).
    Point {
        /// Position.
        position: Vec3,
        /// Radiant intensity, W/sr per linear RGB channel.
        intensity: Vec3,
    },
    /// Spot light: a point light limited to a cone about `direction`, with a
    /// smooth fall-off between the inner and outer cone angles.
    Spot {
        /// Position.
        position: Vec3,
        /// Unit axis of the cone (the way the light shines).
        direction: Vec3,
        /// Radiant intensity on the axis, W/sr per channel.
        intensity: Vec3,
        /// Cosine of the angle where the fall-off starts.
        cos_inner: f32,
        /// Cosine of the angle beyond which there is no light.
        cos_outer: f32,
    },
    /// Distant light (the sun): parallel light travelling along `direction`.
    Directional {
        /// Unit direction the light travels in (from the light into the scene).
        direction: Vec3,
        /// Irradiance on a surface facing the light, W/m² per channel.
        irradiance: Vec3,
    },
}

/// Render settings a scene file may give (`[render]`); command-line flags override them.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RenderDefaults {
    /// Method name (`brute`, `lightcuts`, `mdlc`).
    pub method: Option<String>,
    /// Gather points per pixel.
    pub spp: Option<u32>,
    /// Number of indirect VPLs.
    pub indirect: Option<u32>,
    /// Relative error threshold ε.
    pub error: Option<f32>,
    /// Maximum cut size.
    pub max_cut: Option<u32>,
    /// Random seed.
    pub seed: Option<u64>,
}

/// A loaded scene: plain data, index handles.
#[derive(Clone, Debug)]
pub struct Scene {
    /// Where it came from (a file path or `<built-in cornell box>`), used in messages.
    pub name: String,
    /// The camera.
    pub camera: Camera,
    /// Image size given by the scene (command line may override).
    pub film: Film,
    /// All triangles.
    pub mesh: TriangleMesh,
    /// Materials, indexed by [`MaterialId`].
    pub materials: Vec<Material>,
    /// Textures, indexed by [`TextureId`].
    pub textures: Vec<Texture>,
    /// Explicit lights.
    pub lights: Vec<SceneLight>,
    /// Environment light, seen by rays that leave the scene.
    pub environment: Option<Environment>,
    /// Render defaults from the file.
    pub render: RenderDefaults,
    /// Degenerate (zero-area) triangles that loading skipped.
    pub skipped_degenerate: usize,
    /// Problems loading recovered from (e.g. a missing texture), for the front end to print.
    pub warnings: Vec<String>,
    /// The warnings that are a missing or unreadable asset (a texture, an
    /// environment image, an MTL library), each also in `warnings`. Loading
    /// through [`load::load_with`] refuses a scene with any unless
    /// [`load::LoadOptions::allow_missing_assets`] is set.
    pub missing_assets: Vec<String>,
    /// Sockets (boxes whose content is chosen later, see [`socket`]); filled by [`Scene::with_variants`].
    pub sockets: Vec<Socket>,
}

impl Scene {
    /// A scene of the given parts, with no textures, no render defaults, no
    /// skipped triangles and no warnings (scenes built in code).
    pub fn new(
        name: impl Into<String>,
        camera: Camera,
        film: Film,
        mesh: TriangleMesh,
        materials: Vec<Material>,
        lights: Vec<SceneLight>,
    ) -> Scene {
        Scene {
            name: name.into(),
            camera,
            film,
            mesh,
            materials,
            textures: Vec::new(),
            lights,
            environment: None,
            render: RenderDefaults::default(),
            skipped_degenerate: 0,
            warnings: Vec::new(),
            missing_assets: Vec::new(),
            sockets: Vec::new(),
        }
    }

    /// Bounding box of the geometry, of point/spot light positions and of the
    /// socket boxes (grown by their tolerance), so that it is the same for
    /// every filling of the sockets: the VPL clamp distance and the particle
    /// sources of directional lights, which derive from it, do not change
    /// with socket content (Precomputed MDLC relies on that).
    pub fn bounds(&self) -> Aabb {
        let mut b = self.mesh.bounds();
        for s in &self.sockets {
            let t = Vec3::splat(s.tolerance());
            b = b.grow(s.bounds.min - t).grow(s.bounds.max + t);
        }
        for l in &self.lights {
            match *l {
                SceneLight::Point { position, .. } | SceneLight::Spot { position, .. } => b = b.grow(position),
                SceneLight::Directional { .. } => {}
            }
        }
        b
    }
    /// Set the diffuse reflectance of every material named `name` (a
    /// material edit: Precomputed MDLC re-shades a cache made before it), as
    /// [`Material::set_reflectance`] does: for a coated diffuse material the
    /// base's reflectance under the coat, as in pbrt's `coateddiffuse`.
    /// Returns how many materials changed; an unknown name, or a reflectance
    /// that is not finite or outside [0, 1], is [`crate::error::Error::InvalidParam`].
    pub fn set_diffuse(&mut self, name: &str, kd: Vec3) -> crate::error::Result<usize> {
        set_diffuse_of(&mut self.materials, name, kd)
    }
    /// True if the scene has any light: an explicit one or an emissive triangle.
    pub fn has_light(&self) -> bool {
        !self.lights.is_empty()
            || self.environment.is_some()
            || self
                .mesh
                .material
                .iter()
                .any(|m| self.materials[m.0 as usize].is_emissive())
    }
}

/// [`Scene::set_diffuse`] over a list of materials (the static part's, say).
pub fn set_diffuse_of(materials: &mut [Material], name: &str, kd: Vec3) -> crate::error::Result<usize> {
    if !kd.is_finite() || kd.min_element() < 0.0 || kd.max_element() > 1.0 {
        return Err(crate::error::Error::InvalidParam(format!(
            "material `{name}`: diffuse reflectance {kd} must be within [0, 1]"
        )));
    }
    let mut n = 0;
    for m in materials.iter_mut().filter(|m| m.name == name) {
        m.set_reflectance(kd);
        n += 1;
    }
    if n == 0 {
        let mut names: Vec<&str> = materials.iter().map(|m| m.name.as_str()).collect();
        names.sort_unstable();
        names.dedup();
        return Err(crate::error::Error::InvalidParam(format!(
            "no material named `{name}` (materials: {})",
            names.join(", ")
        )));
    }
    Ok(n)
}
