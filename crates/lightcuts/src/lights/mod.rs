//! All illumination becomes point lights (algorithms.md §1): area lights are
//! stratified into oriented lights ([`direct`]), explicit point/spot and
//! directional lights are copied, and a particle trace ([`particle`]) leaves
//! indirect VPLs at diffuse hits.
//!
//! The light set is a pure function of the scene, the parameters and the seed,
//! so every method (brute force, lightcuts, MDLC) shades exactly the same lights.
//!
//! | parameter | meaning | default |
//! |---|---|---|
//! | `indirect` | number of indirect VPLs to create | 20,000 |
//! | `area_samples` | oriented lights for all area lights together, split in proportion to power | 1,024 |
//! | `clamp_distance` | VPL geometric terms use `max(d, clamp_distance·scene diagonal)`; 0 turns the clamp off | 0.05 |
//! | `max_depth` | longest particle path, in bounces | 32 |
//! | `seed` | random seed | 1 |

pub mod direct;
mod light;
pub mod particle;

pub use light::{Light, LightId, LightKind};

use crate::accel::Accel;
use crate::error::{Error, Result};
use crate::scene::Scene;
use serde::{Deserialize, Serialize};

/// Settings of light generation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightParams {
    /// Number of indirect VPLs (0 for direct light only). Default 20,000.
    pub indirect: u32,
    /// Total number of oriented lights that area lights are stratified into. Default 1,024.
    pub area_samples: u32,
    /// VPL clamp as a fraction of the scene diagonal (0 = off). Default 0.05 (5% of the diagonal: removes the bright splotches of VPLs near corners; the Cornell box loses 0.7% of its luminance, which `crate::compensation` puts back; `RenderStats::clamp_removed_fraction` reports what is still missing).
    pub clamp_distance: f32,
    /// Maximum particle path length in bounces. Default 32.
    pub max_depth: u32,
    /// Directional lights an environment light is importance-sampled into. Default 1,024.
    pub environment_lights: u32,
    /// Random seed. Default 1.
    pub seed: u64,
}

impl Default for LightParams {
    fn default() -> Self {
        LightParams {
            indirect: 20_000,
            area_samples: 1024,
            clamp_distance: 0.05,
            max_depth: 32,
            environment_lights: 1024,
            seed: 1,
        }
    }
}

/// The point lights of a scene, by kind.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct LightSet {
    /// Omni (point and spot) lights.
    pub omni: Vec<Light>,
    /// Oriented lights: area-light samples first, then VPLs.
    pub oriented: Vec<Light>,
    /// Directional lights.
    pub directional: Vec<Light>,
    /// Number of VPLs among `oriented`.
    pub vpl_count: usize,
    /// Number of particle paths traced to make them.
    pub particle_paths: u64,
    /// Clamp distance in scene units (already multiplied by the diagonal); 0 = off.
    pub clamp_distance: f32,
}

impl LightSet {
    /// The lights of one kind.
    pub fn of(&self, kind: LightKind) -> &[Light] {
        match kind {
            LightKind::Omni => &self.omni,
            LightKind::Oriented => &self.oriented,
            LightKind::Directional => &self.directional,
        }
    }
    /// Total number of lights.
    pub fn len(&self) -> usize {
        self.omni.len() + self.oriented.len() + self.directional.len()
    }
    /// `first`'s lights followed by `second`'s, per kind (the light set of
    /// [`crate::light_tree::LightTrees::concat`]); the clamp distance and
    /// particle path count are `first`'s.
    pub fn concat(first: &LightSet, second: &LightSet) -> LightSet {
        let cat = |a: &[Light], b: &[Light]| a.iter().chain(b).copied().collect::<Vec<_>>();
        LightSet {
            omni: cat(&first.omni, &second.omni),
            oriented: cat(&first.oriented, &second.oriented),
            directional: cat(&first.directional, &second.directional),
            vpl_count: first.vpl_count + second.vpl_count,
            particle_paths: first.particle_paths,
            clamp_distance: first.clamp_distance,
        }
    }
    /// True when there is no light at all.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Make every point light of `scene`: direct lights, then VPLs from a particle trace.
    pub fn generate(scene: &Scene, accel: &Accel, params: &LightParams) -> Result<Self> {
        if !scene.has_light() {
            return Err(Error::InvalidScene {
                path: scene.name.clone().into(),
                msg: "the scene has no light".into(),
            });
        }
        let mut set = direct::generate(scene, params);
        let diag = scene.bounds().diagonal();
        set.clamp_distance = params.clamp_distance * diag;
        if params.indirect > 0 {
            let (vpls, paths) = particle::trace(scene, accel, params);
            set.vpl_count = vpls.len();
            set.particle_paths = paths;
            set.oriented.extend(vpls);
        }
        Ok(set)
    }
}
