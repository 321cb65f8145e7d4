//! The five shading methods and their own settings: one [`Method`] for every
//! front end (the session, the CLI, the studio, Python). The render drivers
//! are `render` (brute force, lightcuts, MDLC), `hybrid` and `precomputed`;
//! [`crate::session::Session::render`] picks the driver from the method.
//!
//! | method | name | what | paper |
//! |---|---|---|---|
//! | [`Method::Brute`] | `brute` | every light at every gather point | the reference |
//! | [`Method::Lightcuts`] | `lightcuts` | one cut of the light tree per gather point | Walter et al. 2005 |
//! | [`Method::Mdlc`] | `mdlc` | one cut of (gather node, light node) pairs per pixel | Walter et al. 2006 |
//! | [`Method::Hybrid`] | `hybrid` | regional cuts refined per pixel, coherent visibility | Condon et al. §4 |
//! | [`Method::Pmdlc`] | `pmdlc` | per-pixel cuts of the static scene from a cache, sockets filled later | Condon et al. §3 |

use crate::error::{Error, Result};
use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// How pixels are shaded, with the settings only that method has.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub enum Method {
    /// Every light at every gather point, one shadow ray each (the reference).
    Brute,
    /// Lightcuts: one cut per gather point.
    Lightcuts,
    /// Multidimensional lightcuts: one cut of (gather node, light node) pairs per pixel.
    Mdlc,
    /// Hybrid MDLC: regional cuts refined per pixel ([`crate::hybrid`]).
    Hybrid(HybridParams),
    /// Precomputed MDLC: a filling of the sockets rendered from a cache
    /// ([`crate::precomputed`]); needs the session's cache.
    Pmdlc(PmdlcParams),
}

impl Method {
    /// Every method's name, as the CLI, scene files and statistics spell it.
    pub const NAMES: [&'static str; 5] = ["brute", "lightcuts", "mdlc", "hybrid", "pmdlc"];

    /// The method's name (one of [`Method::NAMES`]).
    pub fn name(&self) -> &'static str {
        match self {
            Method::Brute => "brute",
            Method::Lightcuts => "lightcuts",
            Method::Mdlc => "mdlc",
            Method::Hybrid(_) => "hybrid",
            Method::Pmdlc(_) => "pmdlc",
        }
    }

    /// Gather points per pixel when none is asked for: 1 for lightcuts (one
    /// cut per gather point), 8 for the others.
    pub fn default_spp(&self) -> u32 {
        match self {
            Method::Lightcuts => 1,
            _ => 8,
        }
    }
}

impl fmt::Display for Method {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Method {
    type Err = Error;
    /// A method by name (any case), with its default settings.
    fn from_str(s: &str) -> Result<Self> {
        match s.trim().to_ascii_lowercase().as_str() {
            "brute" => Ok(Method::Brute),
            "lightcuts" => Ok(Method::Lightcuts),
            "mdlc" => Ok(Method::Mdlc),
            "hybrid" => Ok(Method::Hybrid(HybridParams::default())),
            "pmdlc" => Ok(Method::Pmdlc(PmdlcParams::default())),
            _ => Err(Error::InvalidParam(format!(
                "unknown method `{s}` (expected one of {})",
                Method::NAMES.join(", ")
            ))),
        }
    }
}

/// Where the regional pass of a grid takes a region's gather points.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Footprint {
    /// The region's central pixel, sampled as the pixel phase samples every
    /// pixel: the regional cut is one pixel's cut, which is what it seeds.
    Pixel,
    /// The reduced image's pixel: gather points spread over the whole
    /// region. Its cut is the common refinement of what every part of the
    /// region needed, bounded over region-sized gather clusters, and holds
    /// more lights than most of the region's pixels need (Country Kitchen,
    /// 16×16 regions: 460 seeds where half the pixels need ≈ 305 pairs).
    Region,
    /// `Pixel` for regions whose longer side is at most
    /// [`crate::hybrid::AUTO_PIXEL_SIDE`] pixels, `Region` for larger ones: one pixel's cut
    /// stops fitting a region that is a large part of the image (Cornell box
    /// 512², one region: its central pixel's cut had 998 lights, at the cut
    /// cap, and left every pixel no room to refine — 2.7% error, 0.77× MDLC;
    /// with `Region` 0.5% and 1.06×).
    Auto,
}

/// How the regional lights' shadow rays are traced (both give the same answers).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Coherence {
    /// A block's segments ordered light by light (pixels in Morton order), as Embree 16-wide packets.
    Coherent,
    /// One ray at a time, pixel by pixel (the paper's implementation).
    Incoherent,
}

/// The regions of Hybrid MDLC.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum Regions {
    /// The default grid: [`Regions::DEFAULT_GRID`], at most one region per
    /// pixel on small images.
    Auto,
    /// `across × down` equal parts of the image (the last row and column
    /// take the remainder), 1 to 64 each and at most the image size.
    Grid(u32, u32),
    /// Hierarchical regions: start from the whole image and split a region
    /// into quadrants while the cuts of its quadrants (each seeded with the
    /// region's cut and refined at the quadrant's own sample) grow by more
    /// than [`crate::hybrid::ADAPTIVE_GROWTH`] over it, down to
    /// [`crate::hybrid::ADAPTIVE_MIN_SIDE`] pixels a side.
    Adaptive,
}

/// Settings of Hybrid MDLC.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct HybridParams {
    /// The regions. Default [`Regions::Auto`].
    pub regions: Regions,
    /// How the regional lights' shadow rays are traced. Default coherent.
    pub coherence: Coherence,
    /// Where a grid's regional pass samples each region (hierarchical
    /// regions always sample the whole region: their split test compares a
    /// region's cut with its quadrants'). Default [`Footprint::Auto`].
    pub footprint: Footprint,
}

impl Regions {
    /// The grid of [`Regions::Auto`] on large images: 32 × 32, the fastest
    /// grid but one on both benchmark scenes (64 × 64 gains 1–3% more for a
    /// regional pass four times as long).
    pub const DEFAULT_GRID: (u32, u32) = (32, 32);

    /// The grid on a `width × height` image (`None` for hierarchical regions).
    pub fn grid(&self, width: u32, height: u32) -> Option<(u32, u32)> {
        match *self {
            Regions::Auto => Some((Self::DEFAULT_GRID.0.min(width), Self::DEFAULT_GRID.1.min(height))),
            Regions::Grid(x, y) => Some((x, y)),
            Regions::Adaptive => None,
        }
    }
}

impl Default for HybridParams {
    fn default() -> Self {
        HybridParams {
            regions: Regions::Auto,
            coherence: Coherence::Coherent,
            footprint: Footprint::Auto,
        }
    }
}

/// The render-time settings of Precomputed MDLC (those the cache does not depend on).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PmdlcParams {
    /// Share of a cached cut's precomputed total that socket content may
    /// block before the pixel is cut again from scratch (see
    /// [`crate::precomputed`]). Default 0.1.
    pub recut_drop: f32,
    /// Pixels cut from scratch at render time (socket and recut pixels) start
    /// from the regional cut of a grid of this many regions over the image
    /// (Hybrid MDLC's seeding, over the static and dynamic trees); `None`
    /// cuts them from the trees' roots. Default `Some((16, 16))`.
    pub socket_regions: Option<(u32, u32)>,
}

impl Default for PmdlcParams {
    fn default() -> Self {
        PmdlcParams {
            recut_drop: 0.1,
            socket_regions: Some((16, 16)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for name in Method::NAMES {
            let m: Method = name.parse().unwrap();
            assert_eq!(m.name(), name);
            assert_eq!(m.to_string(), name);
        }
        assert!("path".parse::<Method>().is_err());
        assert_eq!("MDLC".parse::<Method>().unwrap(), Method::Mdlc);
    }
}
