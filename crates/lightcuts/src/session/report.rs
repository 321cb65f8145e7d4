//! The statistics report of a render, as `lightcuts render --stats` writes it as JSON: the settings of a run, its light counts, the
//! wall time of each stage, cut sizes, shadow rays and peak memory.
//!
//! | key | meaning |
//! |---|---|
//! | `method`, `width`, `height`, `spp`, `error`, `max_cut`, `seed`, `indirect`, `area_samples`, `clamp`, `env_lights`, `specular_depth` | the resolved settings |
//! | `clamp_compensation` | whether the VPL clamp's energy was put back ([`crate::compensation`]): the setting, false for `pmdlc`, which never compensates |
//! | `triangles` | triangles of the loaded scene |
//! | `threads` | worker threads of the pool the render ran in |
//! | `lights` | `omni`, `oriented`, `directional`, `total`, `vpl`, `particle_paths` |
//! | `time_s` | seconds: `load`, `bvh`, `lights`, `tree`, `render`, `write` (images; set by the front end that writes them), `total` (whole run; the front end sets it, the session gives the render's wall time) |
//! | `cut_size` | `mean`, `max` over pixels |
//! | `shadow_rays` | shadow rays traced by the render |
//! | `peak_rss_bytes` | peak resident memory (VmHWM of /proc/self/status), `null` where unknown |
//! | `skipped_degenerate_triangles` | zero-area triangles the loader dropped |
//! | `warnings` | problems the loader recovered from (missing textures or MTL files) |
//! | `sockets` | the variant each socket of the scene was filled with, `{name: variant}` |
//! | `render_stats` | the renderer's whole `RenderStats` |
//! | `hybrid` | method `hybrid` only: `HybridStats` (`regions`, `visibility`, `regional_seconds`, `gather_seconds`, `reconstruction_seconds`, `visibility_seconds`, `refinement_seconds`, `total_seconds`, `visibility_share`, `unique_lights`, `regional_cut_mean`, `final_cut_mean`, `visibility_rays`, `visibility_rays_per_second`) |
//! | `pmdlc` | method `pmdlc` only: `PmdlcStats`, seconds per stage (`load_seconds`, `dynamic_lights_seconds`, `trees_seconds`, `gather_points`, `cut_reconstruction`, `visibility_resolution`, `dynamic_refinement`, `socket_pixels`, `pixels_seconds`), pixel and pair counts, `cache_bytes` |

use crate::lights::LightSet;
use crate::render::RenderStats;
use serde::{Deserialize, Serialize};

/// Number of lights of each kind.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightCounts {
    /// Omni (point and spot) lights.
    pub omni: usize,
    /// Oriented lights (area-light samples and VPLs).
    pub oriented: usize,
    /// Directional lights.
    pub directional: usize,
    /// All lights.
    pub total: usize,
    /// Indirect VPLs (among `oriented`).
    pub vpl: usize,
    /// Particle paths traced to make the VPLs.
    pub particle_paths: u64,
}

impl LightCounts {
    /// The counts of a light set.
    pub fn of(lights: &LightSet) -> Self {
        LightCounts {
            omni: lights.omni.len(),
            oriented: lights.oriented.len(),
            directional: lights.directional.len(),
            total: lights.len(),
            vpl: lights.vpl_count,
            particle_paths: lights.particle_paths,
        }
    }
}

/// Wall time of each stage, in seconds.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Times {
    /// Loading (or building) the scene.
    pub load: f64,
    /// Building the ray-tracing acceleration structure.
    pub bvh: f64,
    /// Generating the lights (direct lights and the particle trace).
    pub lights: f64,
    /// Building the light trees.
    pub tree: f64,
    /// Rendering.
    pub render: f64,
    /// Writing the image files.
    pub write: f64,
    /// The whole run, from start to the stats being written.
    pub total: f64,
}

/// Cut size over the pixels.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CutSize {
    /// Mean cut size per pixel.
    pub mean: f64,
    /// Largest cut size of any pixel.
    pub max: u64,
}

/// The whole report (the JSON object of `--stats`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// The scene (file path or built-in name).
    pub scene: String,
    /// Method name (`brute`, `lightcuts`, `mdlc`, `hybrid`, `pmdlc`).
    pub method: String,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Gather points per pixel.
    pub spp: u32,
    /// Relative error threshold.
    pub error: f32,
    /// Maximum cut size.
    pub max_cut: u32,
    /// Random seed.
    pub seed: u64,
    /// Indirect VPLs asked for.
    pub indirect: u32,
    /// Oriented lights for area lights.
    pub area_samples: u32,
    /// VPL clamp, fraction of the scene diagonal.
    pub clamp: f32,
    /// Directional lights an environment map was sampled into.
    pub env_lights: u32,
    /// Specular bounces of camera paths.
    pub specular_depth: u32,
    /// Whether the render put the VPL clamp's energy back (the setting;
    /// always false for Precomputed MDLC, which does not compensate).
    pub clamp_compensation: bool,
    /// Triangles in the scene.
    pub triangles: usize,
    /// Worker threads used.
    pub threads: usize,
    /// Light counts.
    pub lights: LightCounts,
    /// Stage times in seconds.
    pub time_s: Times,
    /// Cut sizes.
    pub cut_size: CutSize,
    /// Shadow rays traced.
    pub shadow_rays: u64,
    /// Peak resident set size of the process in bytes, if known.
    pub peak_rss_bytes: Option<u64>,
    /// Zero-area triangles skipped when loading.
    pub skipped_degenerate_triangles: usize,
    /// Problems the loader recovered from (missing textures or MTL files).
    pub warnings: Vec<String>,
    /// The variant each socket was filled with, by socket name.
    pub sockets: std::collections::BTreeMap<String, String>,
    /// The renderer's own counters.
    pub render_stats: RenderStats,
    /// Precomputed MDLC's stages (the paper's Table 2), for method `pmdlc`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub pmdlc: Option<crate::precomputed::PmdlcStats>,
    /// Hybrid MDLC's phases (the paper's Table 4), for method `hybrid`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hybrid: Option<crate::hybrid::HybridStats>,
    /// True (and only then written) when the result is a kept one of an
    /// identical earlier request ([`super::Session::keep_results`]): the
    /// figures are that render's.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub reused: bool,
}

/// Socket name → the name of the variant it is filled with (`empty` when unfilled).
pub fn socket_choice(scene: &crate::scene::Scene) -> std::collections::BTreeMap<String, String> {
    scene
        .sockets
        .iter()
        .map(|s| {
            let v = s.fill.as_ref().map_or(0, |f| f.variant);
            (s.name.clone(), s.variants[v].name.clone())
        })
        .collect()
}

/// Peak resident set size of this process in bytes (`VmHWM` of
/// `/proc/self/status`); `None` where that file does not exist (not Linux).
pub fn peak_rss_bytes() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    parse_vm_hwm(&status)
}

fn parse_vm_hwm(status: &str) -> Option<u64> {
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let mut parts = line["VmHWM:".len()..].split_whitespace();
    let value: u64 = parts.next()?.parse().ok()?;
    let unit = match parts.next() {
        Some("kB") | Some("KB") => 1024,
        Some("mB") | Some("MB") => 1024 * 1024,
        None | Some("B") => 1,
        Some(_) => return None,
    };
    Some(value * unit)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vm_hwm_is_parsed() {
        let s = "Name:\tx\nVmPeak:\t  9000 kB\nVmHWM:\t    1234 kB\nVmRSS:\t 1000 kB\n";
        assert_eq!(parse_vm_hwm(s), Some(1234 * 1024));
        assert_eq!(parse_vm_hwm("Name: x\n"), None);
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn own_peak_rss_is_plausible() {
        let b = peak_rss_bytes().unwrap();
        assert!(b > 100_000 && b < 1 << 40, "{b}");
    }
}
