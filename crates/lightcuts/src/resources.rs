//! Resource limits: an estimate of the peak memory a render will need, made
//! from the settings and the loaded scene's statistics before any large
//! allocation, and the check of that estimate against the machine's
//! available memory (Linux `/proc/meminfo` `MemAvailable`) or a limit the
//! user gives.
//!
//! The estimate adds up what the pipeline holds at its peak: the scene
//! (triangles, normals, uvs, materials, texels), Embree's BVH, the lights and
//! their trees (and the particle trace's own buffers), the image and its AOV,
//! the gather points and trees of the pixels in flight (MDLC, hybrid), the
//! cache of Precomputed MDLC, plus the process's fixed footprint (code,
//! Embree, thread stacks). Per-item sizes are the library's own
//! `size_of`s where a type exists, otherwise measured byte counts; the test
//! `resources` checks the total against the peak resident memory `--stats`
//! reports, within a factor of two, on the Cornell box and the kitchen at two
//! sizes each.

use crate::light_tree::LightNode;
use crate::lights::Light;
use crate::math::Vec3;
use crate::scene::Scene;
use std::fmt;

/// What an estimate is made for: the render settings and the scene's size.
#[derive(Clone, Debug, PartialEq)]
pub struct Workload {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Gather points per pixel (MDLC, hybrid, pmdlc; samples per pixel otherwise).
    pub spp: u32,
    /// Indirect VPLs (`--indirect`).
    pub indirect: u64,
    /// Oriented lights sampled on area lights (0 when the scene has none).
    pub area_samples: u64,
    /// Directional lights sampled on the environment (0 when it has none).
    pub env_lights: u64,
    /// Point, spot and directional lights of the scene itself.
    pub scene_lights: u64,
    /// Whether gather points and trees are built (MDLC, hybrid, pmdlc).
    pub gathers: bool,
    /// Worker threads.
    pub threads: usize,
    /// Triangles of the scene (static and every socket variant).
    pub triangles: u64,
    /// Texels of all textures and the environment map.
    pub texels: u64,
    /// Bytes of a Precomputed MDLC cache to be read (its file size), if any.
    pub cache_bytes: u64,
}

impl Workload {
    /// The workload of rendering `scene` with these settings; the scene
    /// gives its triangles, textures, lights and whether it has area
    /// lights and an environment.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        scene: &Scene,
        width: u32,
        height: u32,
        spp: u32,
        indirect: u64,
        area_samples: u64,
        env_lights: u64,
        gathers: bool,
        threads: usize,
    ) -> Self {
        let has_area = scene
            .mesh
            .material
            .iter()
            .any(|m| scene.materials.get(m.0 as usize).is_some_and(|mat| mat.is_emissive()));
        let socket_triangles: usize = scene
            .sockets
            .iter()
            .flat_map(|s| s.variants.iter())
            .map(|v| v.mesh.len())
            .sum();
        Workload {
            width,
            height,
            spp,
            indirect,
            area_samples: if has_area { area_samples } else { 0 },
            env_lights: if scene.environment.is_some() { env_lights } else { 0 },
            scene_lights: scene.lights.len() as u64,
            gathers,
            threads: threads.max(1),
            triangles: (scene.mesh.len() + socket_triangles) as u64,
            texels: scene.textures.iter().map(|t| t.texels.len() as u64).sum(),
            cache_bytes: 0,
        }
    }
}

/// A part of the estimate.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Part {
    /// Code, Embree, thread stacks and allocator slack: the process at rest.
    Base,
    /// Triangles, normals, uvs, materials and texels.
    Scene,
    /// Embree's BVH.
    Bvh,
    /// The lights, their trees and the particle trace.
    Lights,
    /// The image and its AOV.
    Image,
    /// Gather points and gather trees of the pixels in flight.
    GatherPoints,
    /// A Precomputed MDLC cache.
    Cache,
}

impl Part {
    /// The part in words, as the refusal names it.
    pub fn describe(self) -> &'static str {
        match self {
            Part::Base => "the program itself",
            Part::Scene => "the scene",
            Part::Bvh => "the ray-tracing structure",
            Part::Lights => "the lights",
            Part::Image => "the image",
            Part::GatherPoints => "the gather points",
            Part::Cache => "the cache",
        }
    }
}

/// Bytes per part; [`Estimate::total`] is their sum.
#[derive(Clone, Debug, PartialEq)]
pub struct Estimate {
    /// The parts, each once.
    pub parts: Vec<(Part, u64)>,
    /// The workload it is for.
    pub workload: Workload,
}

/// The process's footprint before the scene: code, Embree, allocator arenas.
const BASE_BYTES: u64 = 12 << 20;
/// Stack and thread-local buffers per worker thread.
const PER_THREAD_BYTES: u64 = 1 << 20;
/// Scene bytes per triangle: three indices, a material id, and per vertex
/// (about one vertex per triangle in closed meshes, up to three in
/// unindexed ones) a position, a normal and a uv; loaders hold a second copy
/// while merging.
const SCENE_BYTES_PER_TRIANGLE: u64 = 2 * (12 + 4 + 2 * (12 + 12 + 8));
/// Embree BVH bytes per triangle (robust build, with its build-time peak).
const BVH_BYTES_PER_TRIANGLE: u64 = 160;
/// Light-tree build scratch per light (sort keys, indices, ranges).
const TREE_BUILD_BYTES_PER_LIGHT: u64 = 64;
/// Bytes per gather point with its share of the gather tree.
const GATHER_BYTES_PER_POINT: u64 = 256;
/// Pixels each worker has in flight (a row of blocks' worth).
const PIXELS_IN_FLIGHT_PER_THREAD: u64 = 1024;

impl Estimate {
    /// The estimate for `w`.
    pub fn of(w: &Workload) -> Self {
        let sat = |a: u64, b: u64| a.saturating_mul(b);
        let pixels = sat(u64::from(w.width), u64::from(w.height));
        let lights = w
            .indirect
            .saturating_add(w.area_samples)
            .saturating_add(w.env_lights)
            .saturating_add(w.scene_lights);
        let light_bytes = std::mem::size_of::<Light>() as u64
            // A tree of n leaves has 2n - 1 nodes.
            + 2 * std::mem::size_of::<LightNode>() as u64
            + TREE_BUILD_BYTES_PER_LIGHT;
        let texel_bytes = std::mem::size_of::<Vec3>() as u64;
        // Image (RGB f32), its clamp-free twin, the cut-size AOV, and the
        // 8-bit or half-float copy the writer encodes.
        let image_bytes = 12 + 12 + 4 + 8;
        let gather = if w.gathers {
            let in_flight = sat(w.threads as u64, PIXELS_IN_FLIGHT_PER_THREAD).min(pixels);
            sat(sat(in_flight, u64::from(w.spp.max(1))), GATHER_BYTES_PER_POINT)
        } else {
            0
        };
        let parts = vec![
            (
                Part::Base,
                BASE_BYTES.saturating_add(sat(w.threads as u64, PER_THREAD_BYTES)),
            ),
            (
                Part::Scene,
                sat(w.triangles, SCENE_BYTES_PER_TRIANGLE).saturating_add(sat(w.texels, texel_bytes)),
            ),
            (Part::Bvh, sat(w.triangles, BVH_BYTES_PER_TRIANGLE)),
            (Part::Lights, sat(lights, light_bytes)),
            (Part::Image, sat(pixels, image_bytes)),
            (Part::GatherPoints, gather),
            (Part::Cache, w.cache_bytes),
        ];
        Estimate {
            parts,
            workload: w.clone(),
        }
    }

    /// All parts together.
    pub fn total(&self) -> u64 {
        self.parts.iter().fold(0u64, |s, (_, b)| s.saturating_add(*b))
    }

    /// The largest part.
    pub fn largest(&self) -> (Part, u64) {
        self.parts
            .iter()
            .copied()
            .max_by_key(|&(_, b)| b)
            .unwrap_or((Part::Base, 0))
    }

    /// Check the estimate against `limit`; a [`ResourceError`] naming the
    /// largest part and the setting that drives it when it does not fit.
    pub fn check(&self, limit: Limit) -> Result<(), ResourceError> {
        if self.total() <= limit.bytes {
            return Ok(());
        }
        let (part, bytes) = self.largest();
        let w = &self.workload;
        let cause = match part {
            Part::Lights if w.indirect >= w.area_samples.max(w.env_lights) => format!("--indirect {}", w.indirect),
            Part::Lights if w.area_samples >= w.env_lights => format!("--area-samples {}", w.area_samples),
            Part::Lights => format!("--env-lights {}", w.env_lights),
            Part::Image => format!("--width {} --height {}", w.width, w.height),
            Part::GatherPoints => format!("--spp {} with {} threads", w.spp, w.threads),
            Part::Scene | Part::Bvh => format!("the scene ({} triangles, {} texels)", w.triangles, w.texels),
            Part::Cache => "the cache".to_string(),
            Part::Base => format!("{} threads", w.threads),
        };
        Err(ResourceError::TooLarge {
            cause,
            part,
            part_bytes: bytes,
            total_bytes: self.total(),
            limit,
        })
    }
}

/// Where a memory limit comes from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LimitSource {
    /// `MemAvailable` of `/proc/meminfo`.
    Available,
    /// Given by the user (`--memory-limit`).
    User,
}

/// A memory limit in bytes.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Limit {
    /// Bytes.
    pub bytes: u64,
    /// Where it comes from.
    pub source: LimitSource,
}

impl Limit {
    /// The machine's available memory, `None` where it cannot be read (not Linux).
    pub fn available() -> Option<Limit> {
        let text = std::fs::read_to_string("/proc/meminfo").ok()?;
        mem_available(&text).map(|bytes| Limit {
            bytes,
            source: LimitSource::Available,
        })
    }
}

/// `MemAvailable` of a `/proc/meminfo` text, in bytes.
pub fn mem_available(meminfo: &str) -> Option<u64> {
    let line = meminfo.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let mut words = line.split_whitespace().skip(1);
    let n: u64 = words.next()?.parse().ok()?;
    let unit = match words.next() {
        Some("kB") | None => 1024,
        Some(_) => return None,
    };
    n.checked_mul(unit)
}

/// A size as people read it: `1.1 TB`, `190 GB`, `230 MB`, `900 kB` (powers of 1000).
pub struct Bytes(pub u64);

impl fmt::Display for Bytes {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let b = self.0 as f64;
        let (v, unit) = if b >= 1e12 {
            (b / 1e12, "TB")
        } else if b >= 1e9 {
            (b / 1e9, "GB")
        } else if b >= 1e6 {
            (b / 1e6, "MB")
        } else {
            (b / 1e3, "kB")
        };
        if v >= 10.0 {
            write!(f, "{v:.0} {unit}")
        } else {
            write!(f, "{v:.1} {unit}")
        }
    }
}

/// Parse a size: a number with an optional unit `k`, `M`, `G`, `T` (powers
/// of 1000) or `KiB`, `MiB`, `GiB`, `TiB` (powers of 1024), an optional
/// trailing `B`; e.g. `8G`, `512MiB`, `2.5GB`, `1000000`.
pub fn parse_bytes(s: &str) -> Result<u64, String> {
    let t = s.trim();
    let split = t.find(|c: char| !(c.is_ascii_digit() || c == '.')).unwrap_or(t.len());
    let (num, unit) = t.split_at(split);
    let v: f64 = num
        .parse()
        .map_err(|_| format!("`{s}` is not a size (e.g. 8G, 512MiB, 2.5GB)"))?;
    let mult: f64 = match unit.trim() {
        "" | "B" => 1.0,
        "k" | "K" | "kB" | "KB" => 1e3,
        "M" | "MB" => 1e6,
        "G" | "GB" => 1e9,
        "T" | "TB" => 1e12,
        "KiB" => 1024.0,
        "MiB" => 1024.0 * 1024.0,
        "GiB" => 1024.0 * 1024.0 * 1024.0,
        "TiB" => 1024.0f64.powi(4),
        other => {
            return Err(format!(
                "`{s}`: unknown unit `{other}` (use k, M, G, T or KiB, MiB, GiB, TiB)"
            ))
        }
    };
    let bytes = v * mult;
    if !bytes.is_finite() || !(1.0..1.8e19).contains(&bytes) {
        return Err(format!("`{s}` is not a size between 1 byte and 18 EB"));
    }
    Ok(bytes as u64)
}

/// A request that does not fit.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ResourceError {
    /// The estimate exceeds the limit.
    #[error(
        "{cause} needs about {} for {} (about {} in all); {}",
        Bytes(*part_bytes),
        part.describe(),
        Bytes(*total_bytes),
        limit_text(limit)
    )]
    TooLarge {
        /// The setting (flag and value) or input that drives the largest part.
        cause: String,
        /// The largest part.
        part: Part,
        /// Its bytes.
        part_bytes: u64,
        /// The whole estimate.
        total_bytes: u64,
        /// The limit it exceeds.
        limit: Limit,
    },
}

fn limit_text(limit: &Limit) -> String {
    match limit.source {
        LimitSource::Available => format!(
            "this machine has {} available (--memory-limit overrides)",
            Bytes(limit.bytes)
        ),
        LimitSource::User => format!("--memory-limit is {}", Bytes(limit.bytes)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::cornell::cornell_box;

    fn cornell(indirect: u64, w: u32, h: u32) -> Estimate {
        Estimate::of(&Workload::new(&cornell_box(), w, h, 4, indirect, 1024, 1024, true, 2))
    }

    #[test]
    fn four_billion_vpls_are_refused_naming_the_flag_and_the_size() {
        let e = cornell(4_000_000_000, 64, 48);
        assert_eq!(e.largest().0, Part::Lights);
        let limit = Limit {
            bytes: 23_000_000_000,
            source: LimitSource::Available,
        };
        let msg = e.check(limit).unwrap_err().to_string();
        assert!(msg.starts_with("--indirect 4000000000 needs about "), "{msg}");
        assert!(msg.contains("for the lights"), "{msg}");
        assert!(
            msg.contains("this machine has 23 GB available (--memory-limit overrides)"),
            "{msg}"
        );
        // 48-byte lights alone are 192 GB.
        assert!(e.largest().1 >= 192_000_000_000, "{}", e.largest().1);
        assert!(cornell(20_000, 64, 48).check(limit).is_ok());
    }

    #[test]
    fn a_huge_image_is_refused_naming_its_size() {
        let e = cornell(1000, 1 << 20, 1 << 20);
        let limit = Limit {
            bytes: 1 << 40,
            source: LimitSource::User,
        };
        let msg = e.check(limit).unwrap_err().to_string();
        assert!(msg.starts_with("--width 1048576 --height 1048576 needs about"), "{msg}");
        assert!(msg.ends_with("--memory-limit is 1.1 TB"), "{msg}");
    }

    #[test]
    fn the_estimate_grows_with_every_input_and_saturates() {
        let base = cornell(1000, 64, 48).total();
        assert!(cornell(100_000, 64, 48).total() > base);
        assert!(cornell(1000, 640, 480).total() > base);
        let huge = Estimate::of(&Workload {
            indirect: u64::MAX,
            width: u32::MAX,
            height: u32::MAX,
            spp: u32::MAX,
            threads: usize::MAX,
            ..cornell(1, 1, 1).workload
        });
        assert_eq!(huge.total(), u64::MAX);
    }

    #[test]
    fn meminfo_and_sizes_parse() {
        let text = "MemTotal:       24000000 kB\nMemFree: 1 kB\nMemAvailable:   23000000 kB\n";
        assert_eq!(mem_available(text), Some(23_000_000 * 1024));
        assert_eq!(mem_available("MemFree: 1 kB\n"), None);
        assert_eq!(parse_bytes("8G"), Ok(8_000_000_000));
        assert_eq!(parse_bytes("512MiB"), Ok(512 << 20));
        assert_eq!(parse_bytes("2.5GB"), Ok(2_500_000_000));
        assert_eq!(parse_bytes("1000"), Ok(1000));
        assert!(parse_bytes("lots").is_err());
        assert!(parse_bytes("5 parsecs").is_err());
        assert!(parse_bytes("0").is_err());
        assert_eq!(Bytes(192_000_000_000).to_string(), "192 GB");
        assert_eq!(Bytes(1_500_000_000).to_string(), "1.5 GB");
    }
}
