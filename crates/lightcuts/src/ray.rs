//! Rays and what they return, for the scene (surface points from hits, ray
//! origins offset off their surfaces) and the ray tracer ([`crate::accel`])
//! alike: the types below both, so that neither depends on the other for them.

use crate::math::Vec3;

/// A closest-hit result.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Distance along the ray (in units of the direction's length).
    pub t: f32,
    /// Triangle index into `Scene::mesh`.
    pub prim: u32,
    /// Barycentric coordinate of vertex 1.
    pub u: f32,
    /// Barycentric coordinate of vertex 2.
    pub v: f32,
}

/// A shadow segment for [`crate::accel::Accel::occluded_batch`]: from `origin` to `origin + dir·tfar`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// Start point (already offset from its surface).
    pub origin: Vec3,
    /// Direction (need not be unit length).
    pub dir: Vec3,
    /// End parameter along `dir`.
    pub tfar: f32,
}

impl Segment {
    /// The segment between two points, shortened by a relative epsilon at the far end.
    #[inline]
    pub fn between(from: Vec3, to: Vec3) -> Segment {
        Segment {
            origin: from,
            dir: to - from,
            tfar: 1.0 - 1e-4,
        }
    }
}

/// Move `p` off its surface along the geometric normal `n` (unit, pointing to
/// the side the ray leaves by): Wächter & Binder's integer-ULP offset.
#[inline]
pub fn offset_ray_origin(p: Vec3, n: Vec3) -> Vec3 {
    const ORIGIN: f32 = 1.0 / 32.0;
    const FLOAT_SCALE: f32 = 1.0 / 65536.0;
    const INT_SCALE: f32 = 256.0;
    let off = |p: f32, n: f32| -> f32 {
        if p.abs() < ORIGIN {
            return p + FLOAT_SCALE * n;
        }
        let of_i = (INT_SCALE * n) as i32;
        let bits = p.to_bits() as i32;
        f32::from_bits((if p < 0.0 { bits - of_i } else { bits + of_i }) as u32)
    };
    Vec3::new(off(p.x, n.x), off(p.y, n.y), off(p.z, n.z))
}
