//! Small geometric building blocks shared by every stage: axis-aligned boxes,
//! direction cones, orthonormal frames, the seeded random number generator and
//! the sampling warps.
//!
//! Boxes and cones are the cluster bounds of the light tree (algorithms.md §2)
//! and of the gather tree (§4); the frames are what the cosine bounds of §3 are
//! computed in.

use glam::Vec3A;
pub use glam::{Vec2, Vec3};
use rand_core::{RngCore, SeedableRng};
use serde::{Deserialize, Serialize};

/// An axis-aligned box. The empty box has `min = +inf`, `max = -inf`.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Aabb {
    /// Smallest corner.
    pub min: Vec3,
    /// Largest corner.
    pub max: Vec3,
}

impl Default for Aabb {
    fn default() -> Self {
        Self::EMPTY
    }
}

impl Aabb {
    /// The empty box (union identity).
    pub const EMPTY: Aabb = Aabb {
        min: Vec3::splat(f32::INFINITY),
        max: Vec3::splat(f32::NEG_INFINITY),
    };

    /// The box holding one point.
    pub fn point(p: Vec3) -> Self {
        Aabb { min: p, max: p }
    }
    /// The smallest box holding `self` and `p`.
    pub fn grow(self, p: Vec3) -> Self {
        Aabb {
            min: self.min.min(p),
            max: self.max.max(p),
        }
    }
    /// The smallest box holding both boxes.
    pub fn union(self, o: Aabb) -> Self {
        Aabb {
            min: self.min.min(o.min),
            max: self.max.max(o.max),
        }
    }
    /// True for the empty box.
    pub fn is_empty(&self) -> bool {
        self.min.x > self.max.x
    }
    /// Edge lengths (zero for the empty box).
    pub fn extent(&self) -> Vec3 {
        if self.is_empty() {
            Vec3::ZERO
        } else {
            self.max - self.min
        }
    }
    /// Length of the diagonal.
    pub fn diagonal(&self) -> f32 {
        self.extent().length()
    }
    /// Centre point.
    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }
    /// True if `p` is inside or on the boundary, with a relative tolerance.
    pub fn contains_point(&self, p: Vec3, tol: f32) -> bool {
        let t = Vec3::splat(tol) * (1.0 + self.min.abs().max(self.max.abs()));
        p.cmpge(self.min - t).all() && p.cmple(self.max + t).all()
    }
    /// True if `o` lies inside `self` (with a relative tolerance).
    pub fn contains_box(&self, o: &Aabb, tol: f32) -> bool {
        o.is_empty() || (self.contains_point(o.min, tol) && self.contains_point(o.max, tol))
    }
    /// Squared distance from `p` to the nearest point of the box (0 inside).
    pub fn distance_squared(&self, p: Vec3) -> f32 {
        let d = (self.min - p).max(p - self.max).max(Vec3::ZERO);
        d.length_squared()
    }
    /// Squared distance between the nearest points of two boxes (0 if they overlap).
    pub fn distance_squared_box(&self, o: &Aabb) -> f32 {
        let d = (self.min - o.max).max(o.min - self.max).max(Vec3::ZERO);
        d.length_squared()
    }
    /// The box of all differences `a - b` with `a` in `self`, `b` in `o`
    /// (the Minkowski difference): every direction from a point of `o` to a
    /// point of `self` lies in it.
    pub fn minus(&self, o: &Aabb) -> Aabb {
        Aabb {
            min: self.min - o.max,
            max: self.max - o.min,
        }
    }
    /// The eight corners.
    pub fn corners(&self) -> [Vec3; 8] {
        let (a, b) = (self.min, self.max);
        [
            Vec3::new(a.x, a.y, a.z),
            Vec3::new(b.x, a.y, a.z),
            Vec3::new(a.x, b.y, a.z),
            Vec3::new(b.x, b.y, a.z),
            Vec3::new(a.x, a.y, b.z),
            Vec3::new(b.x, a.y, b.z),
            Vec3::new(a.x, b.y, b.z),
            Vec3::new(b.x, b.y, b.z),
        ]
    }
}

/// A cone of directions: every direction `d` in it has `dot(d, axis) >= cos_half`.
/// `cos_half = -1` is the whole sphere.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Cone {
    /// Unit axis.
    pub axis: Vec3,
    /// Cosine of the half-angle, in [-1, 1].
    pub cos_half: f32,
}

impl Cone {
    /// The cone holding exactly one direction.
    pub fn direction(d: Vec3) -> Self {
        Cone {
            axis: d.normalize_or_zero(),
            cos_half: 1.0,
        }
    }
    /// The cone holding every direction.
    pub const SPHERE: Cone = Cone {
        axis: Vec3::Z,
        cos_half: -1.0,
    };

    /// Half-angle in radians.
    pub fn half_angle(&self) -> f32 {
        self.cos_half.clamp(-1.0, 1.0).acos()
    }

    /// The smallest cone (about a bisecting axis) holding both cones
    /// (pbrt-v4's `Union(DirectionCone, DirectionCone)`).
    pub fn union(self, o: Cone) -> Cone {
        if self.cos_half <= -1.0 || o.cos_half <= -1.0 {
            return Cone::SPHERE;
        }
        // Equal cones (a flat surface's normals): what the general case
        // gives too (the axes' angle is atan2(0, 1) = 0), without its
        // trigonometry.
        if self == o {
            return self;
        }
        let (ta, tb) = (self.half_angle(), o.half_angle());
        // atan2 keeps small angles precise (acos of a dot product does not).
        let td = self.axis.cross(o.axis).length().atan2(self.axis.dot(o.axis));
        // One cone inside the other.
        if (td + tb).min(std::f32::consts::PI) <= ta {
            return self;
        }
        if (td + ta).min(std::f32::consts::PI) <= tb {
            return o;
        }
        let t = (ta + td + tb) / 2.0;
        if t >= std::f32::consts::PI {
            return Cone::SPHERE;
        }
        // Rotate self.axis towards o.axis by (t - ta).
        let rot = t - ta;
        let w = o.axis - self.axis * self.axis.dot(o.axis);
        if w.length_squared() < 1e-12 {
            // Axes (nearly) opposite: no cone narrower than the sphere is sure.
            if self.axis.dot(o.axis) <= 0.0 {
                return Cone::SPHERE;
            }
            // Axes (nearly) the same, too close to rotate one towards the
            // other in f32 (two normals of one flat surface): every direction
            // of `o` is within `tb + td` of this axis. (This used to return
            // the sphere, which made a pixel's gather cluster on a flat but
            // rotated face bound as if it faced every way.)
            return Cone {
                axis: self.axis,
                cos_half: (ta.max(tb) + td + 1e-3).min(std::f32::consts::PI).cos(),
            };
        }
        let w = w.normalize();
        let axis = (self.axis * rot.cos() + w * rot.sin()).normalize();
        // Pad by a milliradian: acos near 0 is imprecise (~3e-4 rad in f32), and
        // the padding keeps every member inside (cos_half < 1 strictly).
        let cos_half = (t + 1e-3).cos();
        Cone { axis, cos_half }
    }
    /// True if `d` (unit) lies in the cone, with a small angular tolerance.
    pub fn contains(&self, d: Vec3) -> bool {
        self.cos_half <= -1.0 || d.dot(self.axis) >= self.cos_half - 1e-4
    }
}

/// A right-handed orthonormal frame whose `z` is a given unit vector.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// First tangent.
    pub x: Vec3,
    /// Second tangent.
    pub y: Vec3,
    /// The given axis.
    pub z: Vec3,
}

impl Frame {
    /// Frame around unit `n` (Duff et al. 2017, branchless ONB).
    pub fn from_z(n: Vec3) -> Self {
        let sign = 1.0f32.copysign(n.z);
        let a = -1.0 / (sign + n.z);
        let b = n.x * n.y * a;
        let x = Vec3::new(1.0 + sign * n.x * n.x * a, sign * b, -sign * n.x);
        let y = Vec3::new(b, sign + n.y * n.y * a, -n.y);
        Frame { x, y, z: n }
    }
    /// World vector → local coordinates.
    pub fn to_local(&self, v: Vec3) -> Vec3 {
        Vec3::new(v.dot(self.x), v.dot(self.y), v.dot(self.z))
    }
    /// Local coordinates → world vector.
    pub fn to_world(&self, v: Vec3) -> Vec3 {
        self.x * v.x + self.y * v.y + self.z * v.z
    }
}

/// Rec. 709 luminance of linear RGB.
#[inline]
pub fn luminance(c: Vec3) -> f32 {
    0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z
}

/// The renderer's random number generator: PCG32, seeded per pixel / per path
/// from `(seed, stream, index)` so results never depend on thread scheduling.
/// Its whole state can be cloned or serialized, so a random sequence can be
/// saved and continued later (the precomputed particle trace does).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Rng(rand_pcg::Pcg32);

impl Rng {
    /// A generator for item `index` of stream `stream` under the global `seed`.
    pub fn new(seed: u64, stream: u64, index: u64) -> Self {
        let mut s = [0u8; 16];
        let a = splitmix(seed ^ splitmix(stream.wrapping_add(0x9E37_79B9)));
        let b = splitmix(a ^ index.wrapping_mul(0xD1B5_4A32_D192_ED03));
        s[..8].copy_from_slice(&a.to_le_bytes());
        s[8..].copy_from_slice(&b.to_le_bytes());
        Rng(rand_pcg::Pcg32::from_seed(s))
    }
    /// Uniform in [0, 1).
    #[inline]
    pub fn next_f32(&mut self) -> f32 {
        (self.0.next_u32() >> 8) as f32 * (1.0 / 16_777_216.0)
    }
    /// Uniform 32-bit integer.
    #[inline]
    pub fn next_u32(&mut self) -> u32 {
        self.0.next_u32()
    }
}

fn splitmix(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Radical inverse of `i` in `base` (van der Corput), in [0, 1). Base 2 is a
/// bit reversal (exact: every value is a binary fraction of at most 24 bits
/// for `i < 2^24`).
pub fn radical_inverse(mut i: u32, base: u32) -> f32 {
    if base == 2 {
        return (i.reverse_bits() >> 8) as f32 * (1.0 / 16_777_216.0);
    }
    let inv = 1.0 / base as f32;
    let (mut f, mut r) = (inv, 0.0f32);
    while i > 0 {
        r += (i % base) as f32 * f;
        i /= base;
        f *= inv;
    }
    r.min(1.0 - f32::EPSILON)
}

/// Cosine-weighted direction in the local frame (z up); pdf = cos θ / π.
pub fn sample_cosine_hemisphere(u: Vec2) -> Vec3 {
    let r = u.x.sqrt();
    let phi = 2.0 * std::f32::consts::PI * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), (1.0 - u.x).max(0.0).sqrt())
}

/// Direction of the normalised Phong lobe `cos^n α` about +z in the local
/// frame (`exponent` = n); pdf = (n + 1)/(2π) · cos^n α.
pub fn sample_phong_lobe(u: Vec2, exponent: f32) -> Vec3 {
    let cos_a = u.x.powf(1.0 / (exponent + 1.0));
    let sin_a = (1.0 - cos_a * cos_a).max(0.0).sqrt();
    let phi = 2.0 * std::f32::consts::PI * u.y;
    Vec3::new(sin_a * phi.cos(), sin_a * phi.sin(), cos_a)
}

/// Uniform direction on the unit sphere; pdf = 1 / 4π.
pub fn sample_uniform_sphere(u: Vec2) -> Vec3 {
    let z = 1.0 - 2.0 * u.x;
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * std::f32::consts::PI * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Uniform direction in the cone about +z with cosine `cos_max`; pdf = 1 / (2π(1 - cos_max)).
pub fn sample_uniform_cone(u: Vec2, cos_max: f32) -> Vec3 {
    let z = 1.0 - u.x * (1.0 - cos_max);
    let r = (1.0 - z * z).max(0.0).sqrt();
    let phi = 2.0 * std::f32::consts::PI * u.y;
    Vec3::new(r * phi.cos(), r * phi.sin(), z)
}

/// Uniform point on the unit disk (concentric mapping).
pub fn sample_uniform_disk(u: Vec2) -> Vec2 {
    let o = 2.0 * u - Vec2::ONE;
    if o == Vec2::ZERO {
        return Vec2::ZERO;
    }
    let (r, theta) = if o.x.abs() > o.y.abs() {
        (o.x, std::f32::consts::FRAC_PI_4 * (o.y / o.x))
    } else {
        (
            o.y,
            std::f32::consts::FRAC_PI_2 - std::f32::consts::FRAC_PI_4 * (o.x / o.y),
        )
    };
    Vec2::new(r * theta.cos(), r * theta.sin())
}

/// Uniform barycentrics (b1, b2) on a triangle from a unit-square sample.
pub fn sample_uniform_triangle(u: Vec2) -> (f32, f32) {
    let su = u.x.sqrt();
    (1.0 - su, u.y * su)
}

/// Largest `w·y` over the points `y` of box `b` (a linear function's
/// maximum over a box is at a corner: per axis the larger end).
#[inline(always)]
pub fn corner_max(w: Vec3, b: &Aabb) -> f32 {
    (w * b.min).max(w * b.max).element_sum()
}

/// Smallest `w·y` over the points `y` of box `b`.
#[inline(always)]
pub fn corner_min(w: Vec3, b: &Aabb) -> f32 {
    (w * b.min).min(w * b.max).element_sum()
}

/// A slab `[lo, hi]` along unit-or-not axis `w` holding every point of a
/// cluster known to lie in box `b` and in slab `slab` along `axis`: the box's
/// own extent along `w`, intersected with `slab + extent of (w − axis)·y
/// over the box` (since `w·y = axis·y + (w − axis)·y`). Exact when `w` is
/// `axis`; widened by a relative hair (1e-6 of the magnitudes) so float
/// error never makes it too thin.
#[inline(always)]
pub fn slab_along(w: Vec3, axis: Vec3, slab: [f32; 2], b: &Aabb) -> [f32; 2] {
    let dw = w - axis;
    let lo = corner_min(w, b).max(slab[0] + corner_min(dw, b));
    let hi = corner_max(w, b).min(slab[1] + corner_max(dw, b));
    let e = 1e-6 * (lo.abs().max(hi.abs()) + (w * b.min).abs().max((w * b.max).abs()).element_sum());
    [lo - e, hi + e]
}

/// The slab holding two slabs along the same axis.
#[inline(always)]
pub fn slab_union(a: [f32; 2], b: [f32; 2]) -> [f32; 2] {
    [a[0].min(b[0]), a[1].max(b[1])]
}

/// A frame about an axis, stored by columns in SIMD registers: what
/// [`CosFrame::max_cos_in_box`] needs to take a box's extent in the frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CosFrame {
    /// `cols[i]` = (x_i, y_i, z_i): component `i` of the frame's three axes.
    cols: [Vec3A; 3],
}

impl CosFrame {
    /// The frame whose z is unit `axis`.
    pub fn new(axis: Vec3) -> Self {
        let f = Frame::from_z(axis);
        let col = |i: usize| Vec3A::new(f.x[i], f.y[i], f.z[i]);
        CosFrame {
            cols: [col(0), col(1), col(2)],
        }
    }
    /// The nine numbers of the frame, column after column (36 bytes, for
    /// storing it where space is short; [`CosFrame::unpack`] reverses it).
    pub fn pack(&self) -> [f32; 9] {
        let c = self.cols.map(|c| c.to_array());
        [
            c[0][0], c[0][1], c[0][2], c[1][0], c[1][1], c[1][2], c[2][0], c[2][1], c[2][2],
        ]
    }
    /// The frame [`CosFrame::pack`] stored.
    #[inline(always)]
    pub fn unpack(p: &[f32; 9]) -> Self {
        CosFrame {
            cols: [
                Vec3A::new(p[0], p[1], p[2]),
                Vec3A::new(p[3], p[4], p[5]),
                Vec3A::new(p[6], p[7], p[8]),
            ],
        }
    }
    /// The three columns: `cols()[i]` = (x_i, y_i, z_i), component `i` of
    /// the frame's x, y and z axes (what [`CosFrame::pack`] lists).
    #[inline(always)]
    pub fn cols(&self) -> &[Vec3A; 3] {
        &self.cols
    }
    /// The frame's z axis.
    #[inline(always)]
    pub fn axis(&self) -> Vec3 {
        Vec3::new(self.cols[0].z, self.cols[1].z, self.cols[2].z)
    }
    /// Largest `dot(axis, v/|v|)` over the vectors `v` of box `b`, clamped
    /// to [0, 1] (0 when no vector of the box is within 90° of the axis).
    #[inline(always)]
    pub fn max_cos_in_box(&self, b: &Aabb) -> f32 {
        // Exact extent of the box in the frame (interval arithmetic on the three
        // linear coordinate functions, all three at once).
        let (mut lo, mut hi) = (Vec3A::ZERO, Vec3A::ZERO);
        for i in 0..3 {
            let a = self.cols[i] * b.min[i];
            let c = self.cols[i] * b.max[i];
            lo += a.min(c);
            hi += a.max(c);
        }
        let zmax = hi.z;
        if zmax <= 0.0 {
            return 0.0;
        }
        // Distance of the box from the z axis, in x and y.
        let d = lo.max(Vec3A::ZERO) - hi.min(Vec3A::ZERO);
        let r2 = d.x * d.x + d.y * d.y;
        if r2 <= 0.0 {
            return 1.0;
        }
        // Round up by a hair so float error never makes the bound too small.
        (zmax / (r2 + zmax * zmax).sqrt() * (1.0 + 1e-5)).min(1.0)
    }
    /// Largest `dot(axis, v/|v|)` over the vectors `v` of box `b`, in
    /// [−1, 1]: as [`CosFrame::max_cos_in_box`] where it is positive, and
    /// where the whole box lies behind the plane through the origin normal to
    /// the axis (`z_max < 0`), the negative `z_max / sqrt(r²_max + z_max²)`
    /// (for `z < 0`, `z/|v|` grows with `z` and with the distance `r` from
    /// the axis), so that widening it by a cone ([`crate::cut::bound::widen_by_cone`])
    /// can still come out at zero. A box holding the origin gives 1.
    #[inline(always)]
    pub fn max_cos_signed_in_box(&self, b: &Aabb) -> f32 {
        self.max_cos_signed_in_box_capped(b, f32::INFINITY)
    }
    /// [`CosFrame::max_cos_signed_in_box`] over the vectors of `b` whose
    /// component along the axis is at most `zcap` (a bound known from
    /// elsewhere, e.g. slabs): the bound is monotone in `z_max`, so it takes
    /// `min(z_max, zcap)`.
    #[inline(always)]
    pub fn max_cos_signed_in_box_capped(&self, b: &Aabb, zcap: f32) -> f32 {
        let (mut lo, mut hi) = (Vec3A::ZERO, Vec3A::ZERO);
        for i in 0..3 {
            let a = self.cols[i] * b.min[i];
            let c = self.cols[i] * b.max[i];
            lo += a.min(c);
            hi += a.max(c);
        }
        let zmax = hi.z.min(zcap);
        if zmax < 0.0 {
            let f = lo.abs().max(hi.abs());
            let r2 = f.x * f.x + f.y * f.y;
            // Round towards zero (up) by a hair.
            return (zmax / (r2 + zmax * zmax).sqrt() * (1.0 - 1e-5)).max(-1.0);
        }
        if zmax == 0.0 {
            return 0.0;
        }
        let d = lo.max(Vec3A::ZERO) - hi.min(Vec3A::ZERO);
        let r2 = d.x * d.x + d.y * d.y;
        if r2 <= 0.0 {
            return 1.0;
        }
        (zmax / (r2 + zmax * zmax).sqrt() * (1.0 + 1e-5)).min(1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two directions a float's rounding apart (normals of one flat face
    /// computed at different points) unite into a narrow cone holding both,
    /// not the sphere.
    #[test]
    fn cone_union_of_nearly_equal_directions_is_narrow() {
        let mut rng = Rng::new(4, 5, 6);
        for _ in 0..10_000 {
            let a = sample_uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()));
            let e = 1e-7 * (rng.next_f32() * 20.0);
            let b = (a + Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, rng.next_f32() - 0.5) * e).normalize();
            let u = Cone::direction(a).union(Cone::direction(b));
            assert!(u.cos_half > 0.999, "{a} {b} -> {u:?}");
            assert!(u.contains(a) && u.contains(b));
            assert!(
                a.dot(u.axis) >= u.cos_half - 1e-6 && b.dot(u.axis) >= u.cos_half - 1e-6,
                "{a} {b} -> {u:?}"
            );
            let wide = Cone { axis: b, cos_half: 0.9 };
            let w = Cone::direction(a).union(wide);
            assert!(w.cos_half <= 0.9 && w.cos_half > 0.89, "{w:?}");
        }
    }

    #[test]
    fn cone_union_contains_both() {
        let mut rng = Rng::new(1, 2, 3);
        for _ in 0..10_000 {
            let a = sample_uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()));
            let b = sample_uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()));
            let ca = Cone {
                axis: a,
                cos_half: rng.next_f32() * 2.0 - 1.0,
            };
            let cb = Cone {
                axis: b,
                cos_half: rng.next_f32() * 2.0 - 1.0,
            };
            let u = ca.union(cb);
            // Boundary directions of both cones must be inside the union.
            for c in [ca, cb] {
                let f = Frame::from_z(c.axis);
                let s = c.cos_half.clamp(-1.0, 1.0);
                let r = (1.0 - s * s).sqrt();
                for k in 0..8 {
                    let phi = k as f32 * 0.785;
                    let d = f.to_world(Vec3::new(r * phi.cos(), r * phi.sin(), s));
                    assert!(u.contains(d), "{ca:?} {cb:?} -> {u:?} misses {d:?}");
                }
            }
        }
    }

    #[test]
    fn frame_is_orthonormal() {
        let mut rng = Rng::new(7, 0, 0);
        for _ in 0..1000 {
            let n = sample_uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()));
            let f = Frame::from_z(n);
            assert!(f.x.dot(f.y).abs() < 1e-5 && f.x.dot(f.z).abs() < 1e-5);
            assert!((f.x.cross(f.y) - f.z).length() < 1e-4);
        }
    }
}
