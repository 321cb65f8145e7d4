//! Brute force (algorithms.md §7): every light at every gather point, one
//! shadow ray each. The reference the lightcuts variants are tested against.

use super::PixelResult;
use crate::cut::refine::CutContext;
use crate::gather::GatherPoint;
use crate::lights::LightKind;
use crate::math::Vec3;
use crate::shade::{eval_mg, shadow_segment};

/// Shade one pixel's gather points with every light.
pub(super) fn shade_pixel(ctx: &CutContext, points: &[GatherPoint]) -> PixelResult {
    let mut r = PixelResult::default();
    for gp in points.iter().filter(|p| p.reflects()) {
        let (mut sum, mut sum_u) = (Vec3::ZERO, Vec3::ZERO);
        for kind in LightKind::ALL {
            for l in ctx.lights.of(kind) {
                let (mg, mgu) = eval_mg(gp.position, gp.ns, gp.wo, &gp.bsdf, l, kind, ctx.clamp2);
                r.cut += 1;
                if mg == Vec3::ZERO {
                    continue;
                }
                r.rays += 1;
                if !ctx.occluded(&shadow_segment(gp.position, gp.ng, l, kind)) {
                    sum += mg * l.intensity;
                    sum_u += mgu * l.intensity;
                }
            }
        }
        r.radiance += sum * gp.strength;
        r.unclamped += sum_u * gp.strength;
    }
    r
}
