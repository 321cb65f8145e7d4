//! What a ray hit tells about the surface: position, geometric and shading
//! normals, texture coordinates and the BSDF there (texture looked up). Used
//! by the camera (gather points) and by the particle trace (VPLs).

use super::material::{fresnel_dielectric, Specular, SurfaceBsdf};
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
        let material = &scene.materials[mesh.material[t].0 as usize];
        if material.maps.perturbs_normal() {
            let has_normals = mesh.normals[i0] != Vec3::ZERO;
            if let Some(n) = perturbed_normal(scene, &material.maps, t, position, uv, ns, ng, has_normals) {
                ns = n;
            }
        }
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
            coat_eta: m.coat_eta().filter(|_| kd.max_element() > 0.0).unwrap_or(0.0),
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

/// `∂p/∂u` and `∂p/∂v` of triangle `t` from its corners' texture
/// coordinates (pbrt-v4's triangle), `None` where the uv mapping is degenerate.
fn triangle_dpduv(mesh: &super::TriangleMesh, t: usize) -> Option<(Vec3, Vec3)> {
    let [i0, i1, i2] = mesh.indices[t].map(|i| i as usize);
    let (duv02, duv12) = (mesh.uvs[i0] - mesh.uvs[i2], mesh.uvs[i1] - mesh.uvs[i2]);
    let (dp02, dp12) = (
        mesh.positions[i0] - mesh.positions[i2],
        mesh.positions[i1] - mesh.positions[i2],
    );
    let det = duv02.x * duv12.y - duv02.y * duv12.x;
    if det.is_nan() || det.abs() < 1e-9 {
        return None;
    }
    let inv = 1.0 / det;
    let dpdu = (dp02 * duv12.y - dp12 * duv02.y) * inv;
    let dpdv = (dp12 * duv02.x - dp02 * duv12.x) * inv;
    let ok = dpdu.is_finite() && dpdv.is_finite() && dpdu.cross(dpdv).length_squared() > 0.0;
    ok.then_some((dpdu, dpdv))
}

/// The shading normal after the bump or normal map of `maps` at `uv` on
/// triangle `t` (shading normal `ns`, geometric `ng`), following pbrt-v4's
/// `BumpMap` and `NormalMap`: the shading tangents are `∂p/∂u` made
/// perpendicular to `ns` (when the mesh has normals) and `ns × ∂p/∂u`; a bump
/// map adds `(d(u + Δu) − d(u))/Δu · ns` to `∂p/∂u` (likewise for v) and the
/// normal is their cross product; a normal map's texel `2c − 1` is read in the
/// frame (tangent, ns × tangent, ns). The result faces `ng`'s side. pbrt's
/// `Δu` is the pixel footprint in uv, from ray differentials or, for rays
/// without them, from the camera (`Camera::Approximate_dp_dxy`); a gather
/// point or particle hit has none, so every hit takes the camera's
/// approximation: the footprint of one pixel of the scene's film at the
/// point's distance from the camera, `Δu = distance · pixel angle / |∂p/∂u|`
/// (likewise v) — the same for camera and particle hits, so gather points,
/// the cut's bounds and particle scattering see one normal. The `d·∂n/∂u`
/// term is left out (the displacement is tiny beside the curvature radius of
/// the meshes that use it). `None` where the uv mapping is degenerate.
#[allow(clippy::too_many_arguments)]
fn perturbed_normal(
    scene: &Scene,
    maps: &super::material::SurfaceMaps,
    t: usize,
    position: Vec3,
    uv: Vec2,
    ns: Vec3,
    ng: Vec3,
    has_normals: bool,
) -> Option<Vec3> {
    let (dpdu, dpdv) = triangle_dpduv(&scene.mesh, t)?;
    // pbrt's shading tangents.
    let (mut sdpdu, mut sdpdv) = (dpdu, dpdv);
    if has_normals {
        let ts = ns.cross(dpdu);
        if ts.length_squared() > 0.0 {
            sdpdu = ts.cross(ns);
            sdpdv = ts;
        }
    }
    let n = if let Some(tex) = maps.normal_map.and_then(|i| scene.textures.get(i.0 as usize)) {
        let c = tex.lookup(uv) * 2.0 - Vec3::ONE;
        let local = c.normalize_or_zero();
        let x = sdpdu.normalize_or_zero();
        let y = ns.cross(x);
        x * local.x + y * local.y + ns * local.z
    } else {
        let tex = maps.displacement.and_then(|i| scene.textures.get(i.0 as usize))?;
        let s = maps.displacement_scale;
        let footprint = pixel_footprint(scene, position);
        let step = |len: f32| {
            let d = footprint / len;
            if d.is_finite() && d > 0.0 {
                d
            } else {
                0.0005 // pbrt-v4's fallback
            }
        };
        let (du, dv) = (step(dpdu.length()), step(dpdv.length()));
        let d = tex.lookup_float(uv) * s;
        let d_u = tex.lookup_float(uv + Vec2::new(du, 0.0)) * s;
        let d_v = tex.lookup_float(uv + Vec2::new(0.0, dv)) * s;
        let bdpdu = sdpdu + ns * ((d_u - d) / du);
        let bdpdv = sdpdv + ns * ((d_v - d) / dv);
        bdpdu.cross(bdpdv)
    };
    let n = n.normalize_or_zero();
    if n == Vec3::ZERO || !n.is_finite() {
        return None;
    }
    Some(if n.dot(ng) < 0.0 { -n } else { n })
}

/// The width of one pixel of the scene's film at `p`'s distance from the
/// camera (world units), the footprint a bump map differentiates over.
fn pixel_footprint(scene: &Scene, p: Vec3) -> f32 {
    let cam = &scene.camera;
    let film = scene.film;
    let axis = match cam.fov_axis {
        super::FovAxis::Vertical => film.height,
        super::FovAxis::Shorter => film.width.min(film.height),
    }
    .max(1) as f32;
    let pixel_angle = 2.0 * (0.5 * cam.fov_y_deg.to_radians()).tan() / axis;
    (p - cam.position).length() * pixel_angle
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
