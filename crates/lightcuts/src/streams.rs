//! The one table of random-number streams. Every generator of the library is
//! `Rng::new(seed, stream, index)` (`math::Rng`) with one of these streams and
//! an index that names the item (pixel, path, face, node): two uses that
//! shared a stream and an index would draw the same numbers, silently
//! correlating them, and a stream picked by thread or by order of work would
//! break the same-image-at-any-thread-count guarantee. The values are fixed
//! (changing one changes images); a test checks they are distinct.
//!
//! | stream | value | used by |
//! |---|---|---|
//! | [`AREA`] | 1 | area-light sampling, index = emitting face (socket emitters: + [`SOCKET_AREA_INDEX_BASE`]) |
//! | [`PARTICLE`] | 2 | particle paths (VPLs), index = path |
//! | [`PIXEL`] | 3 | camera samples of a pixel (`gather::point::STREAM_PIXEL`) |
//! | [`GATHER_TREE`] | 4 | gather representatives and refinement draws of a pixel's cut |
//! | [`ENVIRONMENT`] | 5 | environment-map importance sampling |
//! | [`PMDLC`] | 9 | Precomputed MDLC's render-time refinement of a pixel |
//! | [`CLAMP_COMPENSATION`] | 12 | the VPL clamp's bias compensation of a pixel (`compensation`), index = pixel |
//! | [`COMPENSATION_JOINT_CUT`] | 13 | gather representatives of the compensation's joint cut of a pixel's hits (`compensation`), index = pixel |
//! | [`REGIONAL_SEED`] | 11 | xor-ed into the seed of the regional pass's samples (hybrid, pmdlc seeding) |
//! | [`LIGHT_TREE_BASE`] | `0x4C54_5245 << 32` + light kind | representative choice of the light trees (`light_tree::build`) |

/// Area-light sampling; the index is the emitting face.
pub const AREA: u64 = 1;
/// Particle paths; the index is the path.
pub const PARTICLE: u64 = 2;
/// Camera samples of a pixel; the index is the pixel.
pub const PIXEL: u64 = 3;
/// A pixel's gather representatives and refinement draws; the index is the pixel.
pub const GATHER_TREE: u64 = 4;
/// Environment-map sampling.
pub const ENVIRONMENT: u64 = 5;
/// Precomputed MDLC's render-time refinement; the index is the pixel.
pub const PMDLC: u64 = 9;
/// The VPL clamp's bias compensation (`compensation`); the index is the pixel.
pub const CLAMP_COMPENSATION: u64 = 12;
/// Gather representatives of the compensation's joint cut; the index is the pixel.
pub const COMPENSATION_JOINT_CUT: u64 = 13;
/// Xor-ed into the seed of the regional pass's samples (not a stream of its own).
pub const REGIONAL_SEED: u64 = 11;
/// The light trees' representative choice: this plus the light kind's index.
pub const LIGHT_TREE_BASE: u64 = 0x4C54_5245_0000_0000;
/// Added to the face index of socket emitters' area-light samples (stream [`AREA`]).
pub const SOCKET_AREA_INDEX_BASE: u64 = 1 << 40;

// The pixel stream is defined by the gather module; it must be the table's.
const _: () = assert!(crate::gather::point::STREAM_PIXEL == PIXEL);

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn streams_are_distinct() {
        let mut all = vec![
            AREA,
            PARTICLE,
            PIXEL,
            GATHER_TREE,
            ENVIRONMENT,
            PMDLC,
            CLAMP_COMPENSATION,
            COMPENSATION_JOINT_CUT,
        ];
        all.extend((0..3).map(|k| LIGHT_TREE_BASE + k));
        let n = all.len();
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), n, "two uses share a stream");
    }
}
