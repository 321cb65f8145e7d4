//! Render drivers (placeholder: being written).

use crate::accel::Accel;
use crate::error::Result;
use crate::image::Image;
use crate::light_tree::LightTrees;
use crate::lights::LightSet;
use crate::scene::Scene;
use serde::{Deserialize, Serialize};

/// How pixels are shaded.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Method {
    /// Every light at every gather point, one shadow ray each (the reference).
    Brute,
    /// Lightcuts: one cut per gather point.
    Lightcuts,
    /// Multidimensional lightcuts: one cut of (gather node, light node) pairs per pixel.
    Mdlc,
}

/// Render settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RenderParams {
    /// Method. Default MDLC.
    pub method: Method,
    /// Image width in pixels. Default 512.
    pub width: u32,
    /// Image height in pixels. Default 512.
    pub height: u32,
    /// Gather points per pixel. Default 8.
    pub spp: u32,
    /// Relative error threshold ε. Default 0.02.
    pub error: f32,
    /// Maximum cut size. Default 1000.
    pub max_cut: u32,
    /// Random seed. Default 1.
    pub seed: u64,
}

impl Default for RenderParams {
    fn default() -> Self {
        RenderParams { method: Method::Mdlc, width: 512, height: 512, spp: 8, error: 0.02, max_cut: 1000, seed: 1 }
    }
}

/// Counters of one render.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RenderStats {
    /// Shadow rays traced.
    pub shadow_rays: u64,
    /// Mean cut size per pixel (pairs for MDLC, summed over gather points for lightcuts).
    pub cut_mean: f64,
    /// Largest cut size of any pixel.
    pub cut_max: u64,
}

/// What a render returns.
#[derive(Clone, Debug)]
pub struct RenderOutput {
    /// The image.
    pub image: Image,
    /// Cut size per pixel.
    pub cut_size: Vec<f32>,
    /// Counters.
    pub stats: RenderStats,
}

/// Render an image. `progress` is called with the number of rows just finished.
pub fn render(
    _scene: &Scene,
    _accel: &Accel,
    _lights: &LightSet,
    _trees: &LightTrees,
    _params: &RenderParams,
    _progress: &(dyn Fn(u64) + Sync),
) -> Result<RenderOutput> {
    todo!()
}
