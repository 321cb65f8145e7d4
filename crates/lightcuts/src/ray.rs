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
///
/// On x86-64 the three axes go through one SSE2 pass (every x86-64 CPU has
/// SSE2); it gives the scalar form's bits for every input
/// ([`offset_ray_origin_scalar`], tested). A shadow ray offsets both ends, so
/// this runs twice per ray.
#[inline]
pub fn offset_ray_origin(p: Vec3, n: Vec3) -> Vec3 {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: SSE2 is part of the x86-64 baseline.
    unsafe {
        offset_sse2(p, n)
    }
    #[cfg(not(target_arch = "x86_64"))]
    offset_ray_origin_scalar(p, n)
}

const ORIGIN: f32 = 1.0 / 32.0;
const FLOAT_SCALE: f32 = 1.0 / 65536.0;
const INT_SCALE: f32 = 256.0;

/// [`offset_ray_origin`] lane by lane: per axis, `p + n/65536` near the
/// origin, else `p` moved by `⌊256·n⌋` units in the last place, away from
/// zero when `n` points away from it (Rust's saturating `as` for the count).
#[cfg(target_arch = "x86_64")]
#[inline]
unsafe fn offset_sse2(p: Vec3, n: Vec3) -> Vec3 {
    use std::arch::x86_64::*;
    let pv = _mm_set_ps(0.0, p.z, p.y, p.x);
    let nv = _mm_set_ps(0.0, n.z, n.y, n.x);
    let abs = _mm_andnot_ps(_mm_set1_ps(-0.0), pv);
    let small = _mm_cmplt_ps(abs, _mm_set1_ps(ORIGIN));
    let near = _mm_add_ps(pv, _mm_mul_ps(_mm_set1_ps(FLOAT_SCALE), nv));
    // `(256·n) as i32`: truncation, NaN to 0, saturated at both ends.
    let scaled = _mm_mul_ps(_mm_set1_ps(INT_SCALE), nv);
    let mut count = _mm_cvttps_epi32(scaled);
    let nan = _mm_castps_si128(_mm_cmpunord_ps(scaled, scaled));
    count = _mm_andnot_si128(nan, count);
    let high = _mm_castps_si128(_mm_cmpge_ps(scaled, _mm_set1_ps(2_147_483_648.0)));
    count = _mm_or_si128(
        _mm_and_si128(high, _mm_set1_epi32(i32::MAX)),
        _mm_andnot_si128(high, count),
    );
    // bits ± count (wrapping), minus where p < 0: bits + (count ^ m) − m.
    let neg = _mm_castps_si128(_mm_cmplt_ps(pv, _mm_setzero_ps()));
    let step = _mm_sub_epi32(_mm_xor_si128(count, neg), neg);
    let far = _mm_castsi128_ps(_mm_add_epi32(_mm_castps_si128(pv), step));
    let r = _mm_or_ps(_mm_and_ps(small, near), _mm_andnot_ps(small, far));
    let mut out = [0.0f32; 4];
    _mm_storeu_ps(out.as_mut_ptr(), r);
    Vec3::new(out[0], out[1], out[2])
}

/// The scalar form of [`offset_ray_origin`] (its reference).
#[inline]
pub fn offset_ray_origin_scalar(p: Vec3, n: Vec3) -> Vec3 {
    let off = |p: f32, n: f32| -> f32 {
        if p.abs() < ORIGIN {
            return p + FLOAT_SCALE * n;
        }
        let of_i = (INT_SCALE * n) as i32;
        let bits = p.to_bits() as i32;
        f32::from_bits(
            (if p < 0.0 {
                bits.wrapping_sub(of_i)
            } else {
                bits.wrapping_add(of_i)
            }) as u32,
        )
    };
    Vec3::new(off(p.x, n.x), off(p.y, n.y), off(p.z, n.z))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Rng;

    /// The SSE2 form gives the scalar form's bits (NaN for NaN): random points at every
    /// scale (both sides of the near-origin switch), random normals, and the
    /// edge cases (±0, NaN, infinities, huge normals that saturate the count).
    #[test]
    fn sse_offset_is_the_scalar_offset_bit_for_bit() {
        let mut rng = Rng::new(5, 0, 0);
        let special = [
            0.0,
            -0.0,
            ORIGIN,
            -ORIGIN,
            ORIGIN * 0.999,
            1e-30,
            -1e30,
            f32::NAN,
            f32::INFINITY,
            f32::NEG_INFINITY,
            f32::MAX,
            f32::MIN_POSITIVE,
        ];
        let normals = [1.0, -1.0, 0.0, -0.0, 1e10, -1e10, f32::NAN, 0.5, 8.4e6, -8.4e6];
        let check = |p: Vec3, n: Vec3| {
            let (a, b) = (offset_ray_origin(p, n), offset_ray_origin_scalar(p, n));
            // Bits, except that a NaN is any NaN (its payload is the CPU's choice).
            let bits = |v: Vec3| v.to_array().map(|x| if x.is_nan() { u32::MAX } else { x.to_bits() });
            assert_eq!(bits(a), bits(b), "p {p} n {n}: {a} vs {b}");
        };
        for _ in 0..200_000 {
            let scale = 10f32.powf(rng.next_f32() * 8.0 - 4.0);
            let mut c = || (rng.next_f32() * 2.0 - 1.0) * scale;
            let p = Vec3::new(c(), c(), c());
            let n = Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, rng.next_f32() - 0.5).normalize_or_zero();
            check(p, n);
        }
        for &x in &special {
            for &m in &normals {
                check(Vec3::new(x, -x, 0.3), Vec3::new(m, -m, 0.0));
            }
        }
    }
}
