//! Environment light (pbrt-v4 `LightSource "infinite"`): radiance arriving
//! from infinitely far away, from an image or a constant, seen by camera rays
//! that leave the scene and importance-sampled into directional lights
//! (`lights::direct`, following the original Lightcuts paper's treatment of
//! environment maps).

use super::TextureId;
use crate::math::Vec3;
use glam::Mat3;
use serde::{Deserialize, Serialize};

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
