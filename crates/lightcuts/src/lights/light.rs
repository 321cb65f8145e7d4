//! The point lights every illumination becomes (algorithms.md §1): omni
//! (point and spot), oriented (area-light samples and VPLs, cosine emission)
//! and directional (sun, environment samples).
//!
//! Contribution of light `i` at `x`: `L_i(x) = M_i(x) · G_i(x) · V_i(x) · I_i`, with
//! `G = 1/d²` (omni, times the spot factor), `max(0, cos φ)/d²` (oriented, φ at
//! the light), or `1` (directional).

use crate::math::Vec3;
use serde::{Deserialize, Serialize};

/// Index of a light within its kind's light array.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct LightId(pub u32);

/// The three kinds of point light; each gets its own light tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum LightKind {
    /// Isotropic (or spot) point light; G = 1/d².
    Omni,
    /// Cosine emitter about a normal; G = max(0, cos φ)/d².
    Oriented,
    /// Light from a direction; G = 1.
    Directional,
}

impl LightKind {
    /// All kinds, in the order trees are stored.
    pub const ALL: [LightKind; 3] = [LightKind::Omni, LightKind::Oriented, LightKind::Directional];

    /// Position in [`LightKind::ALL`]: 0 omni, 1 oriented, 2 directional.
    #[inline]
    pub fn index(self) -> usize {
        match self {
            LightKind::Omni => 0,
            LightKind::Oriented => 1,
            LightKind::Directional => 2,
        }
    }

    /// The kind at position `i` of [`LightKind::ALL`] (2 and above: directional).
    #[inline]
    pub fn from_index(i: usize) -> LightKind {
        match i {
            0 => LightKind::Omni,
            1 => LightKind::Oriented,
            _ => LightKind::Directional,
        }
    }
}

/// One point light. Plain `Copy` data (32-byte aligned layout is not needed here).
///
/// * Omni: `position`; `normal` is the spot axis when `cos_outer > -1`.
/// * Oriented: `position` on the emitting surface, unit `normal` it emits about.
/// * Directional: `position` is the unit direction *towards* the light; `normal` unused.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Light {
    /// Position (omni, oriented) or unit direction towards the light (directional).
    pub position: Vec3,
    /// Emission normal (oriented) or spot axis (omni spot).
    pub normal: Vec3,
    /// RGB intensity `I`: W/sr (omni, oriented: on the normal) or W/m² irradiance (directional).
    pub intensity: Vec3,
    /// Spot: cosine of the outer cone angle; `-2` for a plain point light.
    pub cos_outer: f32,
    /// Spot: cosine of the inner cone angle.
    pub cos_inner: f32,
    /// True for an indirect light (VPL): its geometric term is clamped (see `LightParams::clamp_distance`).
    pub is_vpl: bool,
}

impl Light {
    /// A plain omni light.
    pub fn omni(position: Vec3, intensity: Vec3) -> Self {
        Light {
            position,
            normal: Vec3::Z,
            intensity,
            cos_outer: -2.0,
            cos_inner: -2.0,
            is_vpl: false,
        }
    }
    /// A spot light: an omni light limited to the cone of cosine `cos_outer`
    /// about unit `direction`, fading from `cos_inner` (clamped to `≥ cos_outer`).
    pub fn spot(position: Vec3, direction: Vec3, intensity: Vec3, cos_inner: f32, cos_outer: f32) -> Self {
        Light {
            position,
            normal: direction.normalize(),
            intensity,
            cos_outer,
            cos_inner: cos_inner.max(cos_outer),
            is_vpl: false,
        }
    }
    /// An oriented (cosine) light.
    pub fn oriented(position: Vec3, normal: Vec3, intensity: Vec3, is_vpl: bool) -> Self {
        Light {
            position,
            normal,
            intensity,
            cos_outer: -2.0,
            cos_inner: -2.0,
            is_vpl,
        }
    }
    /// A directional light; `towards_light` is the unit direction to the light.
    pub fn directional(towards_light: Vec3, intensity: Vec3) -> Self {
        Light {
            position: towards_light,
            normal: Vec3::Z,
            intensity,
            cos_outer: -2.0,
            cos_inner: -2.0,
            is_vpl: false,
        }
    }
    /// Spot fall-off factor for unit direction `d` from the light (1 for a plain omni light).
    #[inline]
    pub fn spot_factor(&self, d: Vec3) -> f32 {
        if self.cos_outer < -1.0 {
            return 1.0;
        }
        let c = self.normal.dot(d);
        if c <= self.cos_outer {
            0.0
        } else if c >= self.cos_inner {
            1.0
        } else {
            let t = (c - self.cos_outer) / (self.cos_inner - self.cos_outer).max(1e-8);
            t * t * (3.0 - 2.0 * t)
        }
    }
}
