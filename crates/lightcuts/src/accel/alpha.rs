//! Alpha masks (a pbrt-v4 shape's `alpha`): hits on a triangle whose material
//! has an alpha mask are accepted or rejected by Embree filter functions
//! (`rtcSetGeometryIntersectFilterFunction` and its occlusion twin), so a
//! masked hit is skipped by every query the same way — closest-hit rays
//! (camera paths, particle paths) continue past it, shadow rays are not
//! blocked by it. A geometry without masked triangles gets no filter and pays
//! nothing. The decision is [`crate::scene::material::alpha_skips`]: the
//! opacity at the hit's texture coordinates against a hash of the ray.

use crate::math::{Vec2, Vec3};
use crate::scene::material::{alpha_at, alpha_skips, SurfaceMaps};
use crate::scene::{Scene, Texture, TextureId};
use embree::sys;
use std::collections::HashMap;

/// One masked triangle: its corners' texture coordinates and its maps.
struct MaskedTri {
    uv: [Vec2; 3],
    maps: SurfaceMaps,
}

/// The opacity data of one Embree geometry, read by its filter functions
/// through the geometry's user pointer; it must outlive the geometry's scene
/// (the [`super::Accel`] that traces it holds it).
pub(crate) struct AlphaFilter {
    /// Per primitive of the geometry: 1 + index into `tris`, 0 when opaque.
    slot: Vec<u32>,
    tris: Vec<MaskedTri>,
    /// Copies of the alpha textures, indexed by the `maps`' renumbered ids.
    textures: Vec<Texture>,
}

impl AlphaFilter {
    /// The filter data of a geometry made of triangles `tris` of `scene`,
    /// `None` when none of them is masked.
    pub(crate) fn new(scene: &Scene, tris: &[u32]) -> Option<AlphaFilter> {
        let masked = |t: u32| {
            let m = scene.mesh.material[t as usize].0 as usize;
            scene.materials.get(m).is_some_and(|m| m.is_alpha_masked())
        };
        if !tris.iter().any(|&t| masked(t)) {
            return None;
        }
        let mut f = AlphaFilter {
            slot: Vec::with_capacity(tris.len()),
            tris: Vec::new(),
            textures: Vec::new(),
        };
        let mut renumber: HashMap<u32, u32> = HashMap::new();
        for &t in tris {
            if !masked(t) {
                f.slot.push(0);
                continue;
            }
            let mut maps = scene.materials[scene.mesh.material[t as usize].0 as usize].maps.clone();
            maps.alpha_texture = maps.alpha_texture.and_then(|id| {
                let tex = scene.textures.get(id.0 as usize)?;
                let n = *renumber.entry(id.0).or_insert_with(|| {
                    f.textures.push(tex.clone());
                    f.textures.len() as u32 - 1
                });
                Some(TextureId(n))
            });
            let uv = scene.mesh.indices[t as usize].map(|i| scene.mesh.uvs[i as usize]);
            f.tris.push(MaskedTri { uv, maps });
            f.slot.push(f.tris.len() as u32);
        }
        Some(f)
    }

    /// Whether primitive `prim`'s hit at barycentrics (`u`, `v`) by the ray
    /// (`origin`, `dir`) is skipped.
    fn skips(&self, prim: u32, u: f32, v: f32, origin: Vec3, dir: Vec3) -> bool {
        let Some(&s) = self.slot.get(prim as usize) else {
            return false;
        };
        if s == 0 {
            return false;
        }
        let tri = &self.tris[s as usize - 1];
        let uv = tri.uv[0] * (1.0 - u - v) + tri.uv[1] * u + tri.uv[2] * v;
        alpha_skips(alpha_at(&tri.maps, &self.textures, uv), origin, dir)
    }

    /// Set the filter functions and user pointer of `geom` to this data.
    ///
    /// # Safety
    /// `geom` must be a valid, uncommitted geometry, and `self` must live (and
    /// not move) as long as any scene holding it is traced.
    pub(crate) unsafe fn attach(&self, geom: sys::RTCGeometry) {
        sys::rtcSetGeometryUserData(geom, self as *const AlphaFilter as *mut std::ffi::c_void);
        sys::rtcSetGeometryIntersectFilterFunction(geom, Some(filter));
        sys::rtcSetGeometryOccludedFilterFunction(geom, Some(filter));
    }
}

/// The filter function: clears `valid` for the lanes whose hit is masked out.
/// Embree passes rays and hits in structure-of-arrays layout of width `N`
/// (`RTCRayN`: org_x, org_y, org_z, tnear, dir_x, dir_y, dir_z, ...; `RTCHitN`:
/// Ng_x, Ng_y, Ng_z, u, v, primID, ...), 4 bytes per value.
unsafe extern "C" fn filter(args: *const sys::RTCFilterFunctionNArguments) {
    let a = &*args;
    let f = &*(a.geometryUserPtr as *const AlphaFilter);
    let n = a.N as usize;
    let ray = a.ray as *const f32;
    let hit = a.hit as *const f32;
    let ray_at = |field: usize, i: usize| *ray.add(field * n + i);
    let hit_u32 = |field: usize, i: usize| *(hit as *const u32).add(field * n + i);
    for i in 0..n {
        let valid = a.valid.add(i);
        if *valid == 0 {
            continue;
        }
        let origin = Vec3::new(ray_at(0, i), ray_at(1, i), ray_at(2, i));
        let dir = Vec3::new(ray_at(4, i), ray_at(5, i), ray_at(6, i));
        let (u, v) = (*hit.add(3 * n + i), *hit.add(4 * n + i));
        if f.skips(hit_u32(5, i), u, v, origin, dir) {
            *valid = 0;
        }
    }
}
