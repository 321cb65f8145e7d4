//! What a ray hit tells about the surface: position, geometric and shading
//! normals, texture coordinates and the BSDF there (texture looked up). Used
//! by the camera (gather points) and by the particle trace (VPLs).

use super::material::SurfaceBsdf;
use super::Scene;
use crate::accel::Hit;
use crate::math::{Vec2, Vec3};

/// A surface point.
#[derive(Clone, Copy, Debug)]
pub struct SurfacePoint {
    /// Position.
    pub position: Vec3,
    /// Unit geometric normal, on the front (CCW) side of the triangle.
    pub ng: Vec3,
    /// Unit shading normal (interpolated, or `ng`), on the same side as `ng`.
    pub ns: Vec3,
    /// Texture coordinates.
    pub uv: Vec2,
    /// Material index.
    pub material: u32,
}

impl SurfacePoint {
    /// The surface at a hit on `scene.mesh`.
    pub fn from_hit(scene: &Scene, hit: &Hit) -> SurfacePoint {
        let mesh = &scene.mesh;
        let t = hit.prim as usize;
        let [i0, i1, i2] = mesh.indices[t].map(|i| i as usize);
        let (b1, b2) = (hit.u, hit.v);
        let b0 = 1.0 - b1 - b2;
        let ng = mesh.cross(t).normalize_or_zero();
        let n = mesh.normals[i0] * b0 + mesh.normals[i1] * b1 + mesh.normals[i2] * b2;
        let mut ns = n.normalize_or_zero();
        if ns == Vec3::ZERO || !ns.is_finite() {
            ns = ng;
        } else if ns.dot(ng) < 0.0 {
            ns = -ns;
        }
        let uv = mesh.uvs[i0] * b0 + mesh.uvs[i1] * b1 + mesh.uvs[i2] * b2;
        // Interpolate the position from the vertices rather than origin + t·dir:
        // it stays on the triangle's plane to within a few ULPs of the vertex
        // coordinates, which is what the ray-origin offset assumes.
        let position = mesh.positions[i0] * b0 + mesh.positions[i1] * b1 + mesh.positions[i2] * b2;
        SurfacePoint {
            position,
            ng,
            ns,
            uv,
            material: mesh.material[t].0,
        }
    }

    /// The BSDF at this point (diffuse texture looked up).
    pub fn bsdf(&self, scene: &Scene) -> SurfaceBsdf {
        let m = &scene.materials[self.material as usize];
        let mut kd = m.diffuse;
        if let Some(tex) = m.diffuse_texture {
            kd *= scene.textures[tex.0 as usize].lookup(self.uv);
        }
        let mut ks = m.specular;
        if let Some(tex) = m.specular_texture {
            ks *= scene.textures[tex.0 as usize].lookup(self.uv);
        }
        SurfaceBsdf {
            kd,
            ks,
            exponent: m.exponent,
            kt: m.transmission,
        }
    }

    /// Radiance emitted towards `wo` (unit, pointing away from the surface).
    pub fn emitted(&self, scene: &Scene, wo: Vec3) -> Vec3 {
        let m = &scene.materials[self.material as usize];
        if !m.is_emissive() || (!m.two_sided && self.ng.dot(wo) <= 0.0) {
            Vec3::ZERO
        } else {
            m.emission
        }
    }
}
