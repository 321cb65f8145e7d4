//! Environment light (pbrt-v4 `LightSource "infinite"`): radiance arriving
//! from infinitely far away, from an image or a constant, seen by camera rays
//! that leave the scene and importance-sampled into directional lights
//! (`lights::direct`, following the original Lightcuts paper's treatment of
//! environment maps, Walter et al. 2005 §4).
//!
//! **Look-up** ([`Environment::radiance`]): a world direction is rotated into
//! the map's frame (`env_from_world`) and mapped to a texel, whose value times
//! `scale` is the radiance. The look-up is *nearest texel*, as pbrt-v4's
//! `ImageInfiniteLight` does, so the radiance is piecewise constant over the
//! texels and the directional lights below reproduce exactly what camera rays
//! see. Negative and non-finite texels count as zero.
//!
//! | mapping | texel of direction `d = (x, y, z)` (map frame) | texel solid angle |
//! |---|---|---|
//! | [`EnvMapping::EqualAreaOctahedral`] | `(u, v)` = pbrt-v4's `EqualAreaSphereToSquare(d)` (Clarberg 2008), column `u·W`, row `v·H` (row 0 at the top of the image) | `4π/(W·H)` |
//! | [`EnvMapping::Equirectangular`] | `u = φ/2π` with `φ = atan2(y, x) ∈ [0, 2π)`, `v = θ/π` with `θ = acos z`, row 0 at the top (pbrt-v3) | `(2π/W)·(cos θ₀ − cos θ₁)` |
//!
//! So in an equal-area image the centre is `+z`, the middle of the right edge
//! `+x`, the middle of the bottom edge `+y` and the four corners `−z`.
//!
//! **Sampling** ([`Environment::sample_directions`]): a deterministic,
//! stratified quadrature of the map by `count` directional lights, each holding
//! exactly the power (`∫ L dω` over its region, per channel) of one region of a
//! k-d partition of the texel grid, in the spirit of structured importance
//! sampling (Agarwal et al. 2003) and of Lloyd-relaxed point sets (Kollig &
//! Keller 2003):
//!
//! 1. A region with `n` lights allotted is trimmed to the bounding box of its
//!    lit texels and cut across its angularly longer side where the sides'
//!    *costs* `(P·√Ω)^⅔` (power `P`, lit solid angle `Ω`) divide as
//!    `⌊n/2⌋ : ⌈n/2⌉`; the lights are shared out in proportion to the costs.
//!    The cost gives every light about the same power × angular radius, which
//!    is the error a light makes on a plane whose horizon crosses it: bright
//!    compact regions (the sun) get more lights than their area and fewer than
//!    their power would, dark regions none.
//! 2. A region left with one light gets it at the power-weighted mean of its
//!    texels' directions.
//! 3. A single texel left with `n > 1` lights gets `n` equal shares at a
//!    Cranley–Patterson-rotated Hammersley set within the texel (the only use
//!    of the seed besides the constant case).
//!
//! So the lights' sum is the map's `∫ L dω` exactly (per channel), a plane
//! sees `Σᵢ max(0, n·ωᵢ)·Eᵢ` within about a percent of `∫ L max(0, n·ω) dω` at
//! 1,024 lights (the error comes from the regions its horizon crosses and
//! shrinks as `count` grows), and exactly `count` lights come out of any map
//! with light. A constant environment gives a randomly rotated spherical
//! Fibonacci set with equal shares `L·4π/count`. The result depends only on
//! the map, `count` and the seed (random stream [`STREAM_ENV`]), never on threads.
//!
//! ```
//! use lightcuts::scene::{EnvMapping, Environment, Texture, TextureId};
//! use glam::{Mat3, Vec3};
//! let sky = Texture { path: "sky".into(), width: 2, height: 1, texels: vec![Vec3::ONE, Vec3::ZERO] };
//! let env = Environment {
//!     texture: Some(TextureId(0)),
//!     mapping: EnvMapping::Equirectangular,
//!     env_from_world: Mat3::IDENTITY,
//!     scale: Vec3::splat(2.0),
//! };
//! let textures = [sky];
//! assert_eq!(env.radiance(&textures, Vec3::Y), Vec3::splat(2.0)); // φ = 90°: the lit half
//! let lights = env.sample_directions(&textures, 64, 1);
//! assert_eq!(lights.len(), 64);
//! let sum: Vec3 = lights.iter().map(|l| l.1).sum();
//! assert!((sum - env.radiance_integral(&textures)).length() < 1e-3); // 2·2π per channel
//! ```

use super::{Texture, TextureId};
use crate::math::{luminance, radical_inverse, Rng, Vec2, Vec3};
use glam::{DVec3, Mat3, Quat};
use serde::{Deserialize, Serialize};
use std::f32::consts::{FRAC_2_PI, FRAC_PI_4, PI};

/// Random-number stream of environment sampling (`Rng::new(seed, STREAM_ENV, region)`).
pub const STREAM_ENV: u64 = crate::streams::ENVIRONMENT;

/// How an environment image maps directions to texels.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum EnvMapping {
    /// pbrt-v4's equal-area octahedral square (Clarberg 2008), for square images.
    EqualAreaOctahedral,
    /// Latitude–longitude (equirectangular), for 2:1 images: `u` is the azimuth
    /// about +z from +x, `v = 0` at +z (pbrt-v3's `infinite` convention).
    Equirectangular,
}

/// An environment light.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Environment {
    /// Image of the radiance (linear RGB), or `None` for a constant.
    pub texture: Option<TextureId>,
    /// How the image is laid out.
    pub mapping: EnvMapping,
    /// Rotation from world directions into the map's own frame (the inverse of
    /// pbrt's light-to-world transform).
    pub env_from_world: Mat3,
    /// Radiance scale per channel (the constant radiance when there is no image).
    pub scale: Vec3,
}

impl Environment {
    /// Radiance (W·sr⁻¹·m⁻² per channel) arriving from the unit world direction
    /// `dir_world` (pointing away from the scene, towards the sky): `scale` times
    /// the nearest texel of the map, or `scale` without a map. A texture id
    /// outside `textures` (or an image without texels) counts as no map.
    pub fn radiance(&self, textures: &[Texture], dir_world: Vec3) -> Vec3 {
        let Some(map) = self.map(textures) else {
            return clean(self.scale);
        };
        let d = (self.env_from_world * dir_world).normalize_or_zero();
        if d == Vec3::ZERO {
            return Vec3::ZERO;
        }
        map.radiance(map.texel_of(d))
    }

    /// `∫ L(ω) dω` over the whole sphere (W/m² per channel): the sum of the
    /// irradiances of the directional lights that stand in for the map.
    pub fn radiance_integral(&self, textures: &[Texture]) -> Vec3 {
        let Some(map) = self.map(textures) else {
            return clean(self.scale) * (4.0 * PI);
        };
        let mut sum = DVec3::ZERO;
        for y in 0..map.height {
            let omega = map.solid_angle(y);
            let mut row = DVec3::ZERO;
            for x in 0..map.width {
                row += map.radiance(map.index(x, y)).as_dvec3();
            }
            sum += row * omega;
        }
        sum.as_vec3()
    }

    /// `count` directional lights `(towards_light_world, irradiance)` standing
    /// in for the environment (see the module documentation):
    /// `towards_light_world` is a unit world direction, `irradiance` (W/m² per
    /// channel) what the light delivers to a surface facing it; together they
    /// carry [`Environment::radiance_integral`]. Empty when `count` is 0 or the
    /// environment is black. Deterministic for a seed.
    pub fn sample_directions(&self, textures: &[Texture], count: u32, seed: u64) -> Vec<(Vec3, Vec3)> {
        if count == 0 {
            return Vec::new();
        }
        let samples = match self.map(textures) {
            None => constant_samples(clean(self.scale), count, seed),
            Some(map) => map.samples(count, seed),
        };
        let world_from_env = self.world_from_env();
        samples
            .into_iter()
            .filter_map(|(d, e)| {
                let w = (world_from_env * d).normalize_or_zero();
                (w != Vec3::ZERO).then_some((w, e))
            })
            .collect()
    }

    /// The inverse of `env_from_world` (the identity if it is singular).
    fn world_from_env(&self) -> Mat3 {
        let inv = self.env_from_world.inverse();
        if inv.is_finite() {
            inv
        } else {
            Mat3::IDENTITY
        }
    }

    /// The texels, when there is a usable image.
    fn map<'a>(&self, textures: &'a [Texture]) -> Option<TexelMap<'a>> {
        let t = textures.get(self.texture?.0 as usize)?;
        let n = t.width as usize * t.height as usize;
        if n == 0 || t.texels.len() < n {
            return None;
        }
        Some(TexelMap {
            mapping: self.mapping,
            width: t.width,
            height: t.height,
            texels: &t.texels[..n],
            scale: self.scale,
        })
    }
}

/// pbrt-v4's `EqualAreaSquareToSphere` (Clarberg 2008): the point `p` of the
/// unit square to a unit direction; equal areas of the square map to equal
/// solid angles. The centre is `+z`, the corners `−z`, `(1, ½)` is `+x`, `(½, 1)` is `+y`.
pub fn equal_area_square_to_sphere(p: Vec2) -> Vec3 {
    let (u, v) = (2.0 * p.x - 1.0, 2.0 * p.y - 1.0);
    let (up, vp) = (u.abs(), v.abs());
    // Signed distance from the diagonal |u| + |v| = 1 (the equator).
    let signed_distance = 1.0 - (up + vp);
    let r = 1.0 - signed_distance.abs();
    let phi = if r == 0.0 { 1.0 } else { (vp - up) / r + 1.0 } * FRAC_PI_4;
    let z = (1.0 - r * r).copysign(signed_distance);
    let s = r * (2.0 - r * r).max(0.0).sqrt();
    Vec3::new(phi.cos().copysign(u) * s, phi.sin().copysign(v) * s, z)
}

/// pbrt-v4's `EqualAreaSphereToSquare`, the inverse of
/// [`equal_area_square_to_sphere`], for a unit direction `d` (with an exact
/// arc tangent instead of pbrt's polynomial).
pub fn equal_area_sphere_to_square(d: Vec3) -> Vec2 {
    let (x, y, z) = (d.x.abs(), d.y.abs(), d.z.abs());
    // r = sqrt(1 − |z|), written without the cancellation near the poles.
    let r = ((x * x + y * y) / (1.0 + z)).sqrt();
    let a = x.max(y);
    let b = if a == 0.0 { 0.0 } else { x.min(y) / a };
    let mut phi = b.atan() * FRAC_2_PI;
    if x < y {
        phi = 1.0 - phi;
    }
    let mut v = phi * r;
    let mut u = r - v;
    if d.z < 0.0 {
        std::mem::swap(&mut u, &mut v);
        u = 1.0 - u;
        v = 1.0 - v;
    }
    Vec2::new(0.5 * (u.copysign(d.x) + 1.0), 0.5 * (v.copysign(d.y) + 1.0))
}

/// Per channel: negative and non-finite values become zero.
fn clean(c: Vec3) -> Vec3 {
    let f = |v: f32| if v.is_finite() { v.max(0.0) } else { 0.0 };
    Vec3::new(f(c.x), f(c.y), f(c.z))
}

/// A borrowed view of an environment image with its mapping.
struct TexelMap<'a> {
    mapping: EnvMapping,
    width: u32,
    height: u32,
    /// Exactly `width · height` texels, row 0 at the top.
    texels: &'a [Vec3],
    scale: Vec3,
}

/// A half-open rectangle of texels `[x0, x1) × [y0, y1)`.
#[derive(Clone, Copy, Debug)]
struct Rect {
    x0: u32,
    y0: u32,
    x1: u32,
    y1: u32,
}

/// Lights a region deserves, up to a constant: `(P·√Ω)^⅔` for power `P` and
/// solid angle `Ω`, which makes every light's power times angular radius (the
/// error it makes on a plane whose horizon crosses it) about the same.
fn cost(power: f64, omega: f64) -> f64 {
    (power * power * omega.max(0.0)).max(0.0).cbrt()
}

/// Per line (row or column) of a region: power, lit solid angle and lit texels.
#[derive(Default)]
struct Marginal {
    power: Vec<f64>,
    omega: Vec<f64>,
    lit: Vec<u32>,
}

impl Marginal {
    fn reset(&mut self, len: usize) {
        for v in [&mut self.power, &mut self.omega] {
            v.clear();
            v.resize(len, 0.0);
        }
        self.lit.clear();
        self.lit.resize(len, 0);
    }
    fn add(&mut self, i: usize, power: f64, omega: f64) {
        self.power[i] += power;
        self.omega[i] += omega;
        self.lit[i] += 1;
    }
    /// `[first, last + 1)` of the lines holding a lit texel.
    fn lit_range(&self) -> Option<(usize, usize)> {
        Some((
            self.lit.iter().position(|&c| c > 0)?,
            self.lit.iter().rposition(|&c| c > 0)? + 1,
        ))
    }
    fn slice(&self, a: usize, b: usize) -> (&[f64], &[f64], &[u32]) {
        (&self.power[a..b], &self.omega[a..b], &self.lit[a..b])
    }
}

impl TexelMap<'_> {
    fn index(&self, x: u32, y: u32) -> usize {
        y as usize * self.width as usize + x as usize
    }

    /// Radiance of texel `i` (scaled, clean).
    fn radiance(&self, i: usize) -> Vec3 {
        clean(self.texels[i] * self.scale)
    }

    /// The texel holding unit map-frame direction `d`.
    fn texel_of(&self, d: Vec3) -> usize {
        let uv = match self.mapping {
            EnvMapping::EqualAreaOctahedral => equal_area_sphere_to_square(d),
            EnvMapping::Equirectangular => {
                let mut phi = d.y.atan2(d.x);
                if phi < 0.0 {
                    phi += 2.0 * PI;
                }
                Vec2::new(phi / (2.0 * PI), d.z.clamp(-1.0, 1.0).acos() / PI)
            }
        };
        let to_texel = |t: f32, n: u32| {
            let i = (t * n as f32).floor();
            if i.is_finite() {
                (i.max(0.0) as u32).min(n - 1)
            } else {
                0
            }
        };
        self.index(to_texel(uv.x, self.width), to_texel(uv.y, self.height))
    }

    /// Solid angle (sr) of a texel of row `y`.
    fn solid_angle(&self, y: u32) -> f64 {
        let (w, h) = (self.width as f64, self.height as f64);
        match self.mapping {
            EnvMapping::EqualAreaOctahedral => 4.0 * std::f64::consts::PI / (w * h),
            EnvMapping::Equirectangular => {
                let t0 = std::f64::consts::PI * y as f64 / h;
                let t1 = std::f64::consts::PI * (y + 1) as f64 / h;
                2.0 * std::f64::consts::PI / w * (t0.cos() - t1.cos())
            }
        }
    }

    /// The map-frame direction at `u ∈ [0, 1)²` within texel `(x, y)`,
    /// uniform in solid angle over the texel.
    fn direction(&self, x: u32, y: u32, u: Vec2) -> Vec3 {
        let (w, h) = (self.width as f32, self.height as f32);
        match self.mapping {
            EnvMapping::EqualAreaOctahedral => {
                equal_area_square_to_sphere(Vec2::new((x as f32 + u.x) / w, (y as f32 + u.y) / h))
            }
            EnvMapping::Equirectangular => {
                let phi = 2.0 * PI * (x as f32 + u.x) / w;
                let (c0, c1) = ((PI * y as f32 / h).cos(), (PI * (y + 1) as f32 / h).cos());
                let z = c0 + (c1 - c0) * u.y;
                let r = (1.0 - z * z).max(0.0).sqrt();
                Vec3::new(r * phi.cos(), r * phi.sin(), z)
            }
        }
    }

    /// Angular extents (across x, across y) of a rectangle, in radians.
    fn extents(&self, r: Rect) -> (f64, f64) {
        let (w, h) = (self.width as f64, self.height as f64);
        let (nx, ny) = ((r.x1 - r.x0) as f64, (r.y1 - r.y0) as f64);
        match self.mapping {
            EnvMapping::EqualAreaOctahedral => (nx / w, ny / h),
            EnvMapping::Equirectangular => {
                let pi = std::f64::consts::PI;
                let (t0, t1) = (pi * r.y0 as f64 / h, pi * r.y1 as f64 / h);
                let widest = if t0 <= 0.5 * pi && t1 >= 0.5 * pi {
                    1.0
                } else {
                    t0.sin().max(t1.sin())
                };
                (nx * 2.0 * pi / w * widest, ny * pi / h)
            }
        }
    }

    /// The k-d partition of the map into `count` regions, one light each (see the module documentation).
    fn samples(&self, count: u32, seed: u64) -> Vec<(Vec3, Vec3)> {
        let weight: Vec<f64> = (0..self.texels.len())
            .map(|i| luminance(self.radiance(i)) as f64 * self.solid_angle((i / self.width as usize) as u32))
            .collect();
        let full = Rect {
            x0: 0,
            y0: 0,
            x1: self.width,
            y1: self.height,
        };
        let mut out = Vec::with_capacity(count as usize);
        let mut stack = vec![(full, count)];
        let (mut rows, mut cols) = (Marginal::default(), Marginal::default());
        while let Some((r, n)) = stack.pop() {
            // Power and lit solid angle of the region's rows and columns.
            rows.reset((r.y1 - r.y0) as usize);
            cols.reset((r.x1 - r.x0) as usize);
            for y in r.y0..r.y1 {
                let (j, omega) = ((y - r.y0) as usize, self.solid_angle(y));
                let line = &weight[self.index(r.x0, y)..self.index(r.x1 - 1, y) + 1];
                for (i, &wt) in line.iter().enumerate() {
                    if wt > 0.0 {
                        rows.add(j, wt, omega);
                        cols.add(i, wt, omega);
                    }
                }
            }
            // Trim to the bounding box of the lit texels.
            let (Some((ry0, ry1)), Some((cx0, cx1))) = (rows.lit_range(), cols.lit_range()) else {
                continue;
            };
            let rect = Rect {
                x0: r.x0 + cx0 as u32,
                y0: r.y0 + ry0 as u32,
                x1: r.x0 + cx1 as u32,
                y1: r.y0 + ry1 as u32,
            };
            let (rows, cols) = (rows.slice(ry0, ry1), cols.slice(cx0, cx1));
            let (total, lit) = (rows.0.iter().sum::<f64>(), rows.2.iter().sum::<u32>());
            if n == 1 {
                out.push(self.leaf(&weight, rect));
                continue;
            }
            if lit == 1 {
                // One texel: `n` stratified directions within it, equal shares.
                let (x, y) = (rect.x0, rect.y0);
                let mut rng = Rng::new(seed, STREAM_ENV, out.len() as u64);
                let shift = Vec2::new(rng.next_f32(), rng.next_f32());
                let e = self.radiance(self.index(x, y)) * (self.solid_angle(y) / n as f64) as f32;
                for k in 0..n {
                    let u = (Vec2::new((k as f32 + 0.5) / n as f32, radical_inverse(k, 2)) + shift).fract();
                    out.push((self.direction(x, y, u), e));
                }
                continue;
            }
            let (nx, ny) = (rect.x1 - rect.x0, rect.y1 - rect.y0);
            let split_x = if nx == 1 {
                false
            } else if ny == 1 {
                true
            } else {
                let (ex, ey) = self.extents(rect);
                ex >= ey
            };
            // Split where the sides' costs divide as ⌊n/2⌋ : ⌈n/2⌉. Both end lines
            // are lit, so every split leaves light on both sides.
            let (power, omega, _) = if split_x { cols } else { rows };
            let total_omega: f64 = omega.iter().sum();
            let target = (n / 2) as f64 / n as f64;
            let (mut wl, mut ol, mut best) = (0.0f64, 0.0f64, (f64::INFINITY, 1usize, 0.5f64));
            for k in 1..power.len() {
                wl += power[k - 1];
                ol += omega[k - 1];
                let cl = cost(wl, ol);
                let frac = cl / (cl + cost(total - wl, total_omega - ol));
                if (frac - target).abs() < best.0 {
                    best = ((frac - target).abs(), k, frac);
                }
                if frac > target {
                    break;
                }
            }
            let (_, k, frac) = best;
            let n_left = ((n as f64 * frac).round() as u32).clamp(1, n - 1);
            let (a, b) = if split_x {
                let m = rect.x0 + k as u32;
                (Rect { x1: m, ..rect }, Rect { x0: m, ..rect })
            } else {
                let m = rect.y0 + k as u32;
                (Rect { y1: m, ..rect }, Rect { y0: m, ..rect })
            };
            // Depth first, the lower side first.
            stack.push((b, n - n_left));
            stack.push((a, n_left));
        }
        out
    }

    /// One light for region `r`: its RGB power, at the power-weighted mean of
    /// its texels' directions (at its brightest texel should they cancel out).
    fn leaf(&self, weight: &[f64], r: Rect) -> (Vec3, Vec3) {
        let (mut mean, mut power, mut brightest) = (DVec3::ZERO, DVec3::ZERO, (0.0, Vec3::Z));
        for y in r.y0..r.y1 {
            let omega = self.solid_angle(y);
            for x in r.x0..r.x1 {
                let i = self.index(x, y);
                if weight[i] > 0.0 {
                    let d = self.direction(x, y, Vec2::splat(0.5));
                    mean += d.as_dvec3() * weight[i];
                    power += self.radiance(i).as_dvec3() * omega;
                    if weight[i] > brightest.0 {
                        brightest = (weight[i], d);
                    }
                }
            }
        }
        let d = mean.normalize_or_zero().as_vec3();
        (if d == Vec3::ZERO { brightest.1 } else { d }, power.as_vec3())
    }
}

/// `count` lights of a constant radiance `l`: a spherical Fibonacci set under
/// a random rotation, each carrying `l·4π/count`.
fn constant_samples(l: Vec3, count: u32, seed: u64) -> Vec<(Vec3, Vec3)> {
    if luminance(l) <= 0.0 {
        return Vec::new();
    }
    let mut rng = Rng::new(seed, STREAM_ENV, 0);
    let (u1, u2, u3) = (rng.next_f32(), 2.0 * PI * rng.next_f32(), 2.0 * PI * rng.next_f32());
    // Uniformly distributed rotation (Shoemake 1992).
    let (a, b) = ((1.0 - u1).sqrt(), u1.sqrt());
    let rot = Mat3::from_quat(Quat::from_xyzw(a * u2.sin(), a * u2.cos(), b * u3.sin(), b * u3.cos()).normalize());
    let share = l * (4.0 * PI / count as f32);
    let golden = (5f64.sqrt() - 1.0) / 2.0;
    (0..count)
        .map(|i| {
            let z = 1.0 - (2 * i + 1) as f64 / count as f64;
            let phi = 2.0 * std::f64::consts::PI * (i as f64 * golden).fract();
            let r = (1.0 - z * z).max(0.0).sqrt();
            let d = Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32);
            (rot * d, share)
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::sample_uniform_sphere;

    /// A texture of `w × h` texels, texel `(x, y)` (row 0 at the top) = `f(x, y)`.
    fn texture(w: u32, h: u32, f: impl Fn(u32, u32) -> Vec3) -> Texture {
        Texture {
            path: "synthetic".into(),
            width: w,
            height: h,
            texels: (0..h)
                .flat_map(|y| (0..w).map(move |x| (x, y)))
                .map(|(x, y)| f(x, y))
                .collect(),
        }
    }

    fn env(mapping: EnvMapping, env_from_world: Mat3) -> Environment {
        Environment {
            texture: Some(TextureId(0)),
            mapping,
            env_from_world,
            scale: Vec3::ONE,
        }
    }

    /// Map-frame direction of the centre of texel `(x, y)`, computed from the conventions directly.
    fn texel_centre(mapping: EnvMapping, w: u32, h: u32, x: u32, y: u32) -> Vec3 {
        let (u, v) = ((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
        match mapping {
            EnvMapping::EqualAreaOctahedral => equal_area_square_to_sphere(Vec2::new(u, v)),
            EnvMapping::Equirectangular => {
                let (phi, theta) = (2.0 * PI * u, PI * v);
                Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos())
            }
        }
    }

    /// A sky: blue gradient above the horizon, a bright small sun, dim brown ground.
    fn sky(d: Vec3) -> Vec3 {
        let sun = Vec3::new(0.3, -0.5, 0.6).normalize();
        if d.dot(sun) > (5.0f32).to_radians().cos() {
            Vec3::new(900.0, 800.0, 600.0)
        } else if d.z > 0.0 {
            Vec3::new(0.3, 0.5, 1.0) * (0.3 + d.z) + Vec3::splat(2.0 * (d.x * 4.0).sin().max(0.0))
        } else {
            Vec3::new(0.12, 0.08, 0.05)
        }
    }

    fn sky_texture(mapping: EnvMapping) -> Texture {
        let (w, h) = match mapping {
            EnvMapping::EqualAreaOctahedral => (64, 64),
            EnvMapping::Equirectangular => (128, 64),
        };
        texture(w, h, |x, y| sky(texel_centre(mapping, w, h, x, y)))
    }

    fn rotation() -> Mat3 {
        Mat3::from_rotation_x(0.4) * Mat3::from_rotation_z(1.1)
    }

    /// `∫ f(ω) L(ω) dω` by brute force: a fine grid over the sphere, equal solid
    /// angle per cell, radiance from [`Environment::radiance`] (nearest texel, so
    /// the grid resolves the texels' edges to a fraction of a texel).
    fn quadrature(e: &Environment, textures: &[Texture], f: impl Fn(Vec3) -> f32) -> Vec3 {
        let (nphi, nz) = (1024usize, 1024usize);
        let mut sum = DVec3::ZERO;
        for j in 0..nz {
            let z = 1.0 - 2.0 * (j as f32 + 0.5) / nz as f32;
            let r = (1.0 - z * z).sqrt();
            for i in 0..nphi {
                let phi = 2.0 * PI * (i as f32 + 0.5) / nphi as f32;
                let d = Vec3::new(r * phi.cos(), r * phi.sin(), z);
                sum += (e.radiance(textures, d) * f(d)).as_dvec3();
            }
        }
        (sum * (4.0 * std::f64::consts::PI / (nphi * nz) as f64)).as_vec3()
    }

    fn irradiance(lights: &[(Vec3, Vec3)], n: Vec3) -> Vec3 {
        lights.iter().fold(Vec3::ZERO, |s, &(d, e)| s + e * n.dot(d).max(0.0))
    }

    fn test_normals() -> Vec<Vec3> {
        let mut rng = Rng::new(3, 3, 3);
        let mut ns = vec![Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z];
        ns.extend((0..14).map(|_| sample_uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()))));
        ns
    }

    #[test]
    fn equal_area_mapping_follows_pbrt_and_round_trips() {
        // pbrt-v4's layout: centre +z, right edge +x, top edge (v = 1) +y, corners −z.
        let at = |u: f32, v: f32| equal_area_square_to_sphere(Vec2::new(u, v));
        assert!((at(0.5, 0.5) - Vec3::Z).length() < 1e-6);
        assert!((at(1.0, 0.5) - Vec3::X).length() < 1e-6);
        assert!((at(0.0, 0.5) + Vec3::X).length() < 1e-6);
        assert!((at(0.5, 1.0) - Vec3::Y).length() < 1e-6);
        assert!((at(0.5, 0.0) + Vec3::Y).length() < 1e-6);
        for c in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
            assert!((at(c.0, c.1) + Vec3::Z).length() < 1e-6);
        }
        let mut rng = Rng::new(1, 0, 0);
        let mut worst = (0.0f32, 0.0f32);
        for _ in 0..100_000 {
            let d = sample_uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()));
            let p = equal_area_sphere_to_square(d);
            assert!((0.0..=1.0).contains(&p.x) && (0.0..=1.0).contains(&p.y), "{d} -> {p}");
            let back = equal_area_square_to_sphere(p);
            worst.0 = worst.0.max((back - d).length());
            let q = Vec2::new(rng.next_f32(), rng.next_f32());
            let s = equal_area_square_to_sphere(q);
            assert!((s.length() - 1.0).abs() < 1e-5);
            worst.1 = worst.1.max((equal_area_sphere_to_square(s) - q).length());
        }
        assert!(worst.0 < 1e-5 && worst.1 < 1e-5, "round-trip errors {worst:?}");
    }

    #[test]
    fn equal_area_mapping_is_equal_area() {
        // Jittered-grid samples of the square must land uniformly on the sphere.
        let n = 512;
        let mut rng = Rng::new(2, 0, 0);
        let bins = 16;
        let (mut mean, mut hz, mut hx) = (DVec3::ZERO, vec![0u32; bins], vec![0u32; bins]);
        for j in 0..n {
            for i in 0..n {
                let p = Vec2::new(
                    (i as f32 + rng.next_f32()) / n as f32,
                    (j as f32 + rng.next_f32()) / n as f32,
                );
                let d = equal_area_square_to_sphere(p);
                mean += d.as_dvec3();
                let bin = |t: f32| (((t + 1.0) * 0.5 * bins as f32) as usize).min(bins - 1);
                hz[bin(d.z)] += 1;
                hx[bin(d.x)] += 1;
            }
        }
        let total = (n * n) as f64;
        assert!((mean / total).length() < 1e-4, "mean {}", mean / total);
        let expect = total / bins as f64;
        for h in [&hz, &hx] {
            for &c in h.iter() {
                assert!((c as f64 - expect).abs() < 0.01 * expect, "histogram {h:?}");
            }
        }
    }

    #[test]
    fn bright_texel_is_found_in_its_direction_for_both_mappings() {
        let rot = Mat3::from_rotation_x(-0.5 * PI); // world +z → map +y
        let bright = Vec3::new(100.0, 50.0, 25.0);
        // (mapping, size, bright texel, where it is in the map frame)
        let cases = [
            // Bottom-centre of an equal-area image (v = 1) is +y.
            (EnvMapping::EqualAreaOctahedral, (32, 32), (16, 31), Vec3::Y),
            // The centre is +z, the middle of the right edge +x.
            (EnvMapping::EqualAreaOctahedral, (32, 32), (16, 16), Vec3::Z),
            (EnvMapping::EqualAreaOctahedral, (32, 32), (31, 16), Vec3::X),
            // Equirectangular: row 0 is +z, φ = 90° (a quarter across) is +y.
            (EnvMapping::Equirectangular, (64, 32), (3, 0), Vec3::Z),
            (EnvMapping::Equirectangular, (64, 32), (16, 16), Vec3::Y),
            (EnvMapping::Equirectangular, (64, 32), (0, 16), Vec3::X),
            (EnvMapping::Equirectangular, (64, 32), (32, 16), -Vec3::X),
        ];
        for (mapping, (w, h), (bx, by), towards) in cases {
            let textures = [texture(
                w,
                h,
                |x, y| if (x, y) == (bx, by) { bright } else { Vec3::ZERO },
            )];
            let centre = texel_centre(mapping, w, h, bx, by);
            assert!(
                centre.dot(towards) > 0.98,
                "{mapping:?} texel {bx},{by} centre {centre}"
            );
            for m in [Mat3::IDENTITY, rot] {
                let e = env(mapping, m);
                let world = m.inverse() * centre;
                assert_eq!(e.radiance(&textures, world), bright, "{mapping:?} {m}");
                assert_eq!(e.radiance(&textures, -world), Vec3::ZERO);
                // One texel lit: all the lights lie in it and share its power.
                let lights = e.sample_directions(&textures, 256, 7);
                assert_eq!(lights.len(), 256, "{mapping:?}");
                let power = e.radiance_integral(&textures);
                let sum: Vec3 = lights.iter().map(|l| l.1).sum();
                assert!(
                    (sum - power).abs().max_element() < 1e-4 * power.max_element(),
                    "{sum} vs {power}"
                );
                let mut mean = Vec3::ZERO;
                for &(d, _) in &lights {
                    assert_eq!(
                        e.radiance(&textures, d),
                        bright,
                        "{mapping:?}: light at {d} outside the texel"
                    );
                    mean += d;
                }
                assert!(
                    mean.normalize().dot(world) > 0.999,
                    "{mapping:?}: lights around {mean}, texel at {world}"
                );
            }
            // World +z sees map +y through `rot`.
            if towards == Vec3::Y {
                assert_eq!(env(mapping, rot).radiance(&textures, Vec3::Z), bright);
            }
        }
    }

    #[test]
    fn lights_reproduce_plane_irradiance_and_power() {
        for mapping in [EnvMapping::EqualAreaOctahedral, EnvMapping::Equirectangular] {
            let textures = [sky_texture(mapping)];
            let e = env(mapping, rotation());
            let total = quadrature(&e, &textures, |_| 1.0);
            let integral = e.radiance_integral(&textures);
            let rel = |a: Vec3, b: Vec3| ((a - b).abs() / b.max(Vec3::splat(1e-6))).max_element();
            assert!(
                rel(integral, total) < 2e-3,
                "{mapping:?}: texel sum {integral} vs quadrature {total}"
            );

            let lights = e.sample_directions(&textures, 1024, 1);
            assert_eq!(lights.len(), 1024);
            assert!(lights.iter().all(|(d, _)| (d.length() - 1.0).abs() < 1e-5));
            // The lights carry the map's power exactly, per channel.
            let sum: Vec3 = lights.iter().map(|l| l.1).sum();
            assert!(rel(sum, integral) < 1e-4, "{mapping:?}: lights {sum} vs map {integral}");

            let mut worst = 0.0f32;
            for n in test_normals() {
                let exact = quadrature(&e, &textures, |d| n.dot(d).max(0.0));
                let est = irradiance(&lights, n);
                let err = rel(est, exact);
                worst = worst.max(err);
                assert!(err < 0.03, "{mapping:?} n = {n}: lights {est} vs exact {exact}");
            }
            eprintln!(
                "{mapping:?}: worst plane irradiance error {:.3}% of 20 planes",
                100.0 * worst
            );
        }
    }

    #[test]
    fn plane_error_shrinks_with_more_lights() {
        let textures = [sky_texture(EnvMapping::EqualAreaOctahedral)];
        let e = env(EnvMapping::EqualAreaOctahedral, rotation());
        let normals = test_normals();
        let exact: Vec<Vec3> = normals
            .iter()
            .map(|&n| quadrature(&e, &textures, |d| n.dot(d).max(0.0)))
            .collect();
        let worst = |count: u32| {
            let lights = e.sample_directions(&textures, count, 1);
            normals
                .iter()
                .zip(&exact)
                .map(|(&n, &x)| ((irradiance(&lights, n) - x).abs() / x).max_element())
                .fold(0.0f32, f32::max)
        };
        let errs: Vec<f32> = [64, 256, 1024, 4096].into_iter().map(worst).collect();
        eprintln!("worst plane error at 64, 256, 1024, 4096 lights: {errs:?}");
        assert!(
            errs[3] < 0.01 && errs[3] < errs[0] / 4.0 && errs[2] < errs[0] / 2.0,
            "{errs:?}"
        );
    }

    #[test]
    fn constant_environment_gives_pi_l_on_every_plane() {
        let l = Vec3::new(1.0, 2.0, 3.0);
        let e = Environment {
            texture: None,
            mapping: EnvMapping::EqualAreaOctahedral,
            env_from_world: rotation(),
            scale: l,
        };
        assert_eq!(e.radiance(&[], Vec3::X), l);
        assert!((e.radiance_integral(&[]) - 4.0 * PI * l).length() < 1e-4);
        let lights = e.sample_directions(&[], 1024, 5);
        assert_eq!(lights.len(), 1024);
        let sum = lights.iter().fold(Vec3::ZERO, |s, x| s + x.1);
        assert!((sum - 4.0 * PI * l).length() < 1e-3 * (4.0 * PI * l).length());
        for n in test_normals() {
            let est = irradiance(&lights, n);
            assert!(
                ((est - PI * l).abs() / (PI * l)).max_element() < 0.005,
                "n = {n}: {est} vs {}",
                PI * l
            );
        }
    }

    #[test]
    fn deterministic_for_a_seed_and_empty_when_black() {
        let textures = [sky_texture(EnvMapping::Equirectangular)];
        let e = env(EnvMapping::Equirectangular, rotation());
        let a = e.sample_directions(&textures, 300, 11);
        assert_eq!(a, e.sample_directions(&textures, 300, 11));
        assert_ne!(a, e.sample_directions(&textures, 300, 12));
        assert!(e.sample_directions(&textures, 0, 11).is_empty());
        let black = [texture(16, 16, |_, _| Vec3::ZERO)];
        assert!(env(EnvMapping::EqualAreaOctahedral, Mat3::IDENTITY)
            .sample_directions(&black, 64, 1)
            .is_empty());
        // Negative and non-finite texels count as black.
        let bad = [texture(8, 8, |x, _| {
            if x == 0 {
                Vec3::splat(-1.0)
            } else {
                Vec3::splat(f32::NAN)
            }
        })];
        let eb = env(EnvMapping::EqualAreaOctahedral, Mat3::IDENTITY);
        assert!(eb.sample_directions(&bad, 64, 1).is_empty());
        assert_eq!(eb.radiance(&bad, Vec3::Z), Vec3::ZERO);
        let none = Environment {
            texture: None,
            scale: Vec3::ZERO,
            ..e.clone()
        };
        assert!(none.sample_directions(&[], 64, 1).is_empty());
        // One light for a whole uniform map still carries all of it.
        let grey = [texture(8, 8, |_, _| Vec3::ONE)];
        let one = eb.sample_directions(&grey, 1, 1);
        assert_eq!(one.len(), 1);
        assert!((one[0].0.length() - 1.0).abs() < 1e-5 && (one[0].1 - Vec3::splat(4.0 * PI)).length() < 1e-4);
    }

    /// The breakfast room's sky (pbrt-v4 equal-area `Skydome.pfm`): under the
    /// scene's light transform its brightest texels and most of its power lie
    /// above the horizon (+y is up in that scene).
    #[test]
    fn breakfast_room_skydome_is_above_the_horizon() {
        let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/scenes/breakfast-room/pbrt");
        if !dir.join("textures/Skydome.pfm").is_file() {
            eprintln!("skipping: {} is absent", dir.display());
            return;
        }
        // Its copy lacks the picture textures: those are allowed to be missing here.
        let opts = crate::scene::load::LoadOptions {
            allow_missing_assets: true,
        };
        let scene = crate::scene::load::load_with(&dir.join("scene-v4.pbrt"), &opts).expect("the breakfast room loads");
        let loaded = scene.environment.clone().expect("the scene has an infinite light");
        let id = loaded.texture.expect("Skydome.pfm was read");
        let t = &scene.textures[id.0 as usize];
        assert_eq!(
            (t.width, t.height, loaded.mapping),
            (512, 512, EnvMapping::EqualAreaOctahedral)
        );
        // `Rotate -7 0 0 1` then `ConcatTransform [...]` (pbrt's numbers are column-major).
        let concat = Mat3::from_cols(
            Vec3::new(-1.0, 0.0, 8.74228e-8),
            Vec3::new(-8.74228e-8, 0.0, -1.0),
            Vec3::new(0.0, 1.0, 0.0),
        );
        let world_from_light = Mat3::from_rotation_z((-7.0f32).to_radians()) * concat;
        let e = Environment {
            env_from_world: world_from_light.inverse(),
            ..loaded.clone()
        };
        let diff = (e.env_from_world - loaded.env_from_world).to_cols_array();
        assert!(
            diff.iter().all(|d| d.abs() < 1e-5),
            "loader's env_from_world {}",
            loaded.env_from_world
        );

        let textures = &scene.textures;
        let map = e.map(textures).expect("a usable image");
        let mut texels: Vec<(f32, Vec3)> = (0..512u32 * 512)
            .map(|i| {
                let d = map.direction(i % 512, i / 512, Vec2::splat(0.5));
                (luminance(map.radiance(i as usize)), world_from_light * d)
            })
            .collect();
        texels.sort_by(|a, b| b.0.total_cmp(&a.0));
        let top = &texels[..262];
        let up = top.iter().filter(|t| t.1.y > 0.0).count();
        let power: f32 = texels.iter().map(|t| t.0).sum();
        let above: f32 = texels.iter().filter(|t| t.1.y > 0.0).map(|t| t.0).sum();
        let mean = texels.iter().map(|t| t.1 * t.0).sum::<Vec3>() / power;
        eprintln!(
            "Skydome: brightest texel L = {} towards {}; the brightest 0.1%: {up}/262 above the horizon; \
             {:.1}% of the power above the horizon, power-weighted mean direction {mean}; luminance of ∫L dω = {}",
            texels[0].0,
            texels[0].1,
            100.0 * above / power,
            luminance(e.radiance_integral(textures))
        );
        let start = std::time::Instant::now();
        let lights = e.sample_directions(textures, 1024, 1);
        let elapsed = start.elapsed();
        let sum: f32 = lights.iter().map(|l| luminance(l.1)).sum();
        let lit_up: f32 = lights.iter().filter(|l| l.0.y > 0.0).map(|l| luminance(l.1)).sum();
        eprintln!(
            "1024 lights ({:.1} ms): {:.1}% of their power above the horizon; irradiance of an upward plane {}",
            elapsed.as_secs_f64() * 1e3,
            100.0 * lit_up / sum,
            irradiance(&lights, Vec3::Y)
        );
        for n in [Vec3::X, -Vec3::X, Vec3::Y, -Vec3::Y, Vec3::Z, -Vec3::Z] {
            let exact = quadrature(&e, textures, |d| n.dot(d).max(0.0));
            let est = irradiance(&lights, n);
            let err = ((est - exact).abs() / exact.max(Vec3::splat(1e-3))).max_element();
            eprintln!("  plane {n}: lights {est}, exact {exact} ({:.2}%)", 100.0 * err);
            // 2%, or 0.2% of all the sky's light for the plane facing down (a sliver of sky).
            let tol = exact * 0.02 + e.radiance_integral(textures) * 0.002;
            assert!(
                (est - exact).abs().cmple(tol).all(),
                "plane {n}: lights {est} vs exact {exact}"
            );
        }
        assert!(
            texels[0].1.y > 0.0 && up == top.len(),
            "the brightest texels lie below the horizon"
        );
        assert!(above > 0.85 * power && lit_up > 0.85 * sum && mean.y > 0.3, "{mean}");
    }
}
