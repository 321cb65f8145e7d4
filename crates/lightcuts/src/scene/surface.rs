//! What a ray hit tells about the surface: position, geometric and shading
//! normals, texture coordinates and the BSDF there (texture looked up). Used
//! by the camera (gather points) and by the particle trace (VPLs).

use super::material::{fresnel_dielectric, Fresnel, Specular, SurfaceBsdf};
use super::Scene;
use crate::math::{Vec2, Vec3};
use crate::ray::{offset_ray_origin, Hit};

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
        let mut mf = m.microfacet;
        if let Some(tex) = m.specular_texture {
            let t = scene.textures[tex.0 as usize].lookup(self.uv);
            ks *= t;
            mf.tint *= t;
        }
        SurfaceBsdf {
            kd,
            ks,
            exponent: m.exponent,
            kt: m.transmission,
            mf,
            // A dielectric-Fresnel lobe over a diffuse term is a coat (pbrt's coateddiffuse).
            coat_eta: match m.microfacet.fresnel {
                Fresnel::Dielectric { eta } if m.microfacet.present() && kd.max_element() > 0.0 => eta,
                _ => 0.0,
            },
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

/// A bounce off a specular surface: the new ray and the weight it carries.
#[derive(Clone, Copy, Debug)]
pub struct SpecularBounce {
    /// Origin of the continued ray (offset off the surface).
    pub origin: Vec3,
    /// Unit direction of the continued ray.
    pub dir: Vec3,
    /// Factor the path's throughput is multiplied by.
    pub weight: Vec3,
}

impl SurfacePoint {
    /// Continue a path that arrived from direction `wo` (unit, pointing back
    /// along the path) at this specular surface of kind `kind`: a mirror
    /// reflects; a dielectric reflects with the Fresnel probability (chosen
    /// by `u` in [0, 1)) and otherwise refracts. `None` for a non-specular
    /// kind, or when the new direction falls on the wrong side of the
    /// geometric surface (shading-normal artefacts).
    pub fn specular_bounce(&self, kind: Specular, wo: Vec3, u: f32) -> Option<SpecularBounce> {
        match kind {
            Specular::None => None,
            Specular::Mirror { reflectance } => {
                let ns = if self.ns.dot(wo) < 0.0 { -self.ns } else { self.ns };
                let ng = if self.ng.dot(wo) < 0.0 { -self.ng } else { self.ng };
                let dir = (2.0 * ns.dot(wo) * ns - wo).normalize();
                (dir.dot(ng) > 0.0).then(|| SpecularBounce {
                    origin: offset_ray_origin(self.position, ng),
                    dir,
                    weight: reflectance,
                })
            }
            Specular::Dielectric { eta, tint } => {
                // Entering when arriving on the front (the side the normal points to).
                let entering = self.ng.dot(wo) > 0.0;
                let (ns, ng, eta_rel) = if entering {
                    (self.ns, self.ng, eta)
                } else {
                    (-self.ns, -self.ng, 1.0 / eta)
                };
                let cos_i = ns.dot(wo).clamp(0.0, 1.0);
                if u < fresnel_dielectric(cos_i, eta_rel) {
                    let dir = (2.0 * cos_i * ns - wo).normalize();
                    (dir.dot(ng) > 0.0).then(|| SpecularBounce {
                        origin: offset_ray_origin(self.position, ng),
                        dir,
                        weight: Vec3::ONE,
                    })
                } else {
                    let sin2_t = (1.0 - cos_i * cos_i) / (eta_rel * eta_rel);
                    let cos_t = (1.0 - sin2_t).max(0.0).sqrt();
                    let dir = (-wo / eta_rel + (cos_i / eta_rel - cos_t) * ns).normalize();
                    (dir.dot(ng) < 0.0).then(|| SpecularBounce {
                        origin: offset_ray_origin(self.position, -ng),
                        dir,
                        weight: tint,
                    })
                }
            }
        }
    }
}
