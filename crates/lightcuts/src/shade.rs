//! Evaluating one (gather point, light) pair: `M·G` and the shadow segment
//! for `V` (algorithms.md §1). Every method — brute force, lightcuts, MDLC —
//! calls these, so they agree on what a light contributes.

use crate::accel::{offset_ray_origin, Segment};
use crate::lights::{Light, LightKind};
use crate::math::Vec3;
use crate::scene::material::SurfaceBsdf;

/// `M·G` of light `l` at point `p` (shading normal `ns`, view direction `wo`),
/// per unit light intensity, as `(clamped, unclamped)`; the two differ only for
/// VPLs closer than the clamp distance (`clamp2` = its square).
#[inline]
pub fn eval_mg(
    p: Vec3,
    ns: Vec3,
    wo: Vec3,
    bsdf: &SurfaceBsdf,
    l: &Light,
    kind: LightKind,
    clamp2: f32,
) -> (Vec3, Vec3) {
    let (wi, g, gu) = match kind {
        LightKind::Directional => (l.position, 1.0, 1.0),
        LightKind::Omni | LightKind::Oriented => {
            let d = l.position - p;
            let d2 = d.length_squared();
            if d2 <= 0.0 {
                return (Vec3::ZERO, Vec3::ZERO);
            }
            let wi = d / d2.sqrt();
            if kind == LightKind::Omni {
                let g = l.spot_factor(-wi) / d2;
                (wi, g, g)
            } else {
                let cos_phi = -l.normal.dot(wi);
                if cos_phi <= 0.0 {
                    return (Vec3::ZERO, Vec3::ZERO);
                }
                let dc = if l.is_vpl { d2.max(clamp2) } else { d2 };
                (wi, cos_phi / dc, cos_phi / d2)
            }
        }
    };
    if g <= 0.0 {
        return (Vec3::ZERO, Vec3::ZERO);
    }
    let m = bsdf.eval_m(ns, wo, wi);
    (m * g, m * gu)
}

/// The shadow segment from a surface point (`p`, geometric normal `ng`) to light `l`.
#[inline]
pub fn shadow_segment(p: Vec3, ng: Vec3, l: &Light, kind: LightKind) -> Segment {
    match kind {
        LightKind::Directional => {
            let n = if ng.dot(l.position) >= 0.0 { ng } else { -ng };
            Segment {
                origin: offset_ray_origin(p, n),
                dir: l.position,
                tfar: f32::INFINITY,
            }
        }
        LightKind::Omni | LightKind::Oriented => {
            let to = if kind == LightKind::Oriented {
                offset_ray_origin(l.position, l.normal)
            } else {
                l.position
            };
            let n = if ng.dot(to - p) >= 0.0 { ng } else { -ng };
            let from = offset_ray_origin(p, n);
            Segment {
                origin: from,
                dir: to - from,
                tfar: 1.0 - 1e-5,
            }
        }
    }
}
