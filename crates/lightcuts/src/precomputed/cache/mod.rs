//! The on-disk cache of Precomputed MDLC: a fingerprinted header, per-pixel cut
//! records grouped in tiles (each readable alone through an offset index), and
//! named byte blobs for the other stages (saved particles, the static tree).
//!
//! Everything is little-endian. Strings are UTF-8 with their length in front.
//!
//! | offset | size | field |
//! |-------:|-----:|-------|
//! | 0 | 8 | magic `b"LCPMDLC\0"` |
//! | 8 | 4 | format version, u32 ([`FORMAT_VERSION`]) |
//! | 12 | 4 | reserved, 0 |
//! | 16 | 8 | total file length, u64 |
//! | 24 | 8 | header length H (from offset 0, CRC included), u64 |
//! | 32 | 32 | fingerprint: SHA-256 of the version and every part (see [`CacheKey::fingerprint`]) |
//! | 64 | 4×3 | image width, height, tile size, u32 each |
//! | 76 | 4×3 | part count P, tile count T, blob count B, u32 each |
//! | 88 | … | P parts: name (u16 length + bytes), hash (32 bytes), display (u32 length + bytes) |
//! | … | 20·T | tile index: data offset u64, data length u64, CRC-32 of the data u32 |
//! | … | … | B blobs: name (u16 length + bytes), offset u64, length u64, CRC-32 u32 |
//! | H−4 | 4 | CRC-32 of bytes 0 … H−4 |
//! | H | … | tile data in tile order, then blob data; the file ends with the last |
//!
//! Tile `i` covers the `i`-th tile of the image in row-major tile order
//! ([`TileGrid`]); its data holds one record per pixel, row-major inside the tile:
//!
//! | record | bytes | layout |
//! |--------|------:|--------|
//! | [`PixelRecord::Recompute`] | 4 | u32 `0xFFFF_FFFE` |
//! | [`PixelRecord::Resolved`] | 16 | u32 `0xFFFF_FFFF`, rgb f32×3 |
//! | [`PixelRecord::Cut`] with n nodes | 16 + 8n | u32 n (bit 30 set when the cut reached the cut size cap), base rgb f32×3, n × [`CutNode`] (u32 light, u32 packed) |
//! | [`PixelRecord::Conditional`] | 12 + inner | u32 `0xFFFF_FFFD`, u64 hash of the gather points, then a `Resolved` or `Cut` record |
//!
//! A [`CutNode`] is 8 bytes: the light-tree node (32 bits; Precomputed MDLC
//! stores the light kind in its top 2 bits, 0 omni, 1 oriented, 2 directional,
//! and the node index in the low 30), then one u32
//! holding the gather-tree node index in bits 0–14, the representative index in
//! bits 15–29 and the [`Visibility`] in bits 30–31. Hence the limits
//! [`MAX_GATHER_NODE`] and [`MAX_REPRESENTATIVE`] (32,767 each), checked when a
//! node is made.
//!
//! [`CacheReader::open`] refuses a file whose magic, version, total length
//! (truncated), header CRC (corrupt) or any fingerprint part differs from what
//! the caller expects, naming the part; each tile and blob is checked against
//! its CRC when read.

use std::fs::File;
use std::io::{BufWriter, Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Mutex;

use sha2::{Digest, Sha256};

use crate::error::{Error, Result};

mod read;
mod write;
pub use read::CacheReader;
pub use write::CacheWriter;

/// The first 8 bytes of every cache file.
pub const MAGIC: [u8; 8] = *b"LCPMDLC\0";
/// The format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 3;
/// Largest gather-tree node index a [`CutNode`] can hold (15 bits).
pub const MAX_GATHER_NODE: u32 = (1 << 15) - 1;
/// Largest representative index a [`CutNode`] can hold (15 bits).
pub const MAX_REPRESENTATIVE: u32 = (1 << 15) - 1;

const PREFIX_LEN: usize = 88;
const TILE_ENTRY_LEN: usize = 20;
const TAG_RESOLVED: u32 = 0xFFFF_FFFF;
const TAG_RECOMPUTE: u32 = 0xFFFF_FFFE;
const TAG_CONDITIONAL: u32 = 0xFFFF_FFFD;
/// Largest node count of one cut (the next values are record tags).
const MAX_CUT_NODES: usize = (CUT_CAPPED - 1) as usize;
/// Bit of a `Cut` record's node count that says the cut reached the cut size cap.
const CUT_CAPPED: u32 = 1 << 30;

/// Whether the reader checks checksums and the fingerprint. Fuzz builds
/// (`--cfg fuzzing`) skip them, so that the fuzzer reaches the parsing behind
/// them; every other build checks.
const CHECKSUMS: bool = !cfg!(fuzzing);

/// Why a cache file was refused ([`Error::CacheFile`] carries it with the path).
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum CacheError {
    /// The magic bytes are not [`MAGIC`].
    #[error("not a lightcuts precomputation cache (wrong magic bytes)")]
    NotACache,
    /// Another format version.
    #[error("cache has format version {found}, this build reads {FORMAT_VERSION}; re-run precompute")]
    Version {
        /// The version in the file.
        found: u32,
    },
    /// Too short for the fixed part of the header.
    #[error("truncated cache: {len} bytes, too short for a header; re-run precompute")]
    TooShort {
        /// The bytes there are.
        len: usize,
    },
    /// Shorter than its header says.
    #[error("truncated cache: the file has {have} bytes, its header says {want}; re-run precompute")]
    Truncated {
        /// The file's length.
        have: u64,
        /// The length in the header.
        want: u64,
    },
    /// Longer than its header says.
    #[error("corrupt cache: the file has {have} bytes, its header says {want}")]
    TooLong {
        /// The file's length.
        have: u64,
        /// The length in the header.
        want: u64,
    },
    /// A header length that cannot be.
    #[error("corrupt cache: header length {header_len} of {total} bytes")]
    HeaderLength {
        /// The header length in the file.
        header_len: u64,
        /// The total length in the file.
        total: u64,
    },
    /// The header fails its CRC.
    #[error("corrupt cache: header checksum mismatch")]
    HeaderChecksum,
    /// The header's fields do not parse.
    #[error("corrupt cache: malformed header")]
    MalformedHeader,
    /// The stored fingerprint is not that of the stored parts.
    #[error("corrupt cache: fingerprint does not match its parts")]
    Fingerprint,
    /// A part the caller expects is not recorded.
    #[error("the cache records no `{part}`; re-run precompute")]
    MissingPart {
        /// The part's name.
        part: String,
    },
    /// A part differs: the cache was made for other inputs.
    #[error("the cache was made for another {part} ({cached} vs {now} now); re-run precompute")]
    OtherInputs {
        /// The part's name.
        part: String,
        /// What the cache records, for people.
        cached: String,
        /// What the caller has now.
        now: String,
    },
    /// The cache records a part this build does not know.
    #[error("the cache depends on `{part}` ({display}), which this build does not know; re-run precompute")]
    UnknownPart {
        /// The part's name.
        part: String,
        /// Its recorded value, for people.
        display: String,
    },
    /// An impossible image or tile size.
    #[error("corrupt cache: {0}")]
    Grid(String),
    /// A tile count that is not the image's.
    #[error("corrupt cache: {tiles} tiles for a {width}x{height} image in tiles of {tile_size}")]
    TileCount {
        /// The tile count in the header.
        tiles: u32,
        /// Image width.
        width: u32,
        /// Image height.
        height: u32,
        /// Tile edge.
        tile_size: u32,
    },
    /// A tile or blob outside the file's data.
    #[error("corrupt cache: section at {offset} of {len} bytes")]
    Section {
        /// Its offset.
        offset: u64,
        /// Its length.
        len: u64,
    },
    /// A tile or blob ends past the end of the file.
    #[error("truncated cache: {what} ends past the end of the file")]
    SectionTruncated {
        /// Which tile or blob.
        what: String,
    },
    /// A tile or blob fails its CRC.
    #[error("corrupt cache: {what} fails its checksum; re-run precompute")]
    Checksum {
        /// Which tile or blob.
        what: String,
    },
    /// A tile's records do not parse.
    #[error("corrupt cache: {what} is malformed")]
    Malformed {
        /// Which tile.
        what: String,
    },
}

// ---------------------------------------------------------------------------
// Fingerprints

/// Builds a stable SHA-256 hash of a canonical encoding of labelled values.
///
/// Each field is encoded as its label (u32 length + bytes), a type tag, the
/// element count (u64) and the values little-endian, so two different field
/// sequences never encode alike. `f32`s are hashed by their bit patterns.
#[derive(Clone, Default)]
pub struct FingerprintBuilder {
    hasher: Sha256,
}

impl FingerprintBuilder {
    /// An empty builder.
    pub fn new() -> Self {
        Self::default()
    }
    fn field(mut self, label: &str, tag: u8, count: usize, data: &[u8]) -> Self {
        self.hasher.update((label.len() as u32).to_le_bytes());
        self.hasher.update(label.as_bytes());
        self.hasher.update([tag]);
        self.hasher.update((count as u64).to_le_bytes());
        self.hasher.update(data);
        self
    }
    /// Add raw bytes.
    pub fn bytes(self, label: &str, v: &[u8]) -> Self {
        self.field(label, 1, v.len(), v)
    }
    /// Add a string.
    pub fn str(self, label: &str, v: &str) -> Self {
        self.field(label, 2, v.len(), v.as_bytes())
    }
    /// Add a slice of `f32` (by bit pattern).
    pub fn f32s(mut self, label: &str, v: &[f32]) -> Self {
        self = self.field(label, 3, v.len(), &[]);
        for x in v {
            self.hasher.update(x.to_bits().to_le_bytes());
        }
        self
    }
    /// Add one `f32` (by bit pattern).
    pub fn f32(self, label: &str, v: f32) -> Self {
        self.field(label, 4, 1, &v.to_bits().to_le_bytes())
    }
    /// Add a slice of `u32`.
    pub fn u32s(mut self, label: &str, v: &[u32]) -> Self {
        self = self.field(label, 5, v.len(), &[]);
        for x in v {
            self.hasher.update(x.to_le_bytes());
        }
        self
    }
    /// Add one `u64`.
    pub fn u64(self, label: &str, v: u64) -> Self {
        self.field(label, 6, 1, &v.to_le_bytes())
    }
    /// Add another hash (e.g. a part computed elsewhere).
    pub fn hash(self, label: &str, v: &[u8; 32]) -> Self {
        self.field(label, 7, 32, v)
    }
    /// The SHA-256 of everything added.
    pub fn finish(self) -> [u8; 32] {
        self.hasher.finalize().into()
    }
}

/// One named input of a cache: its hash and a short human-readable value for
/// messages (`"0.01"`, `"683x384"`, or a hash prefix for geometry).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct KeyPart {
    /// What the part is (`"camera"`, `"epsilon"`, …), used in refusals.
    pub name: String,
    /// Its hash.
    pub hash: [u8; 32],
    /// How to show it to a user.
    pub display: String,
}

/// Everything a cache depends on, as a list of named parts. The header stores
/// every part, so a refusal can say which one differs.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CacheKey {
    /// The parts, in the order they are compared.
    pub parts: Vec<KeyPart>,
}

/// The first 8 bytes of a hash in hex, for messages.
pub fn short_hex(hash: &[u8; 32]) -> String {
    hash[..8].iter().map(|b| format!("{b:02x}")).collect()
}

impl CacheKey {
    /// An empty key.
    pub fn new() -> Self {
        Self::default()
    }
    /// Add a part with its hash and display text.
    pub fn part(mut self, name: &str, hash: [u8; 32], display: impl Into<String>) -> Self {
        self.parts.push(KeyPart {
            name: name.to_string(),
            hash,
            display: display.into(),
        });
        self
    }
    /// Add a part given only by its hash (shown as a hash prefix), e.g. scene geometry.
    pub fn hashed(self, name: &str, hash: [u8; 32]) -> Self {
        let display = short_hex(&hash);
        self.part(name, hash, display)
    }
    /// Add a scalar part shown as its value, e.g. `epsilon`.
    pub fn value(self, name: &str, value: impl std::fmt::Display) -> Self {
        let display = value.to_string();
        let hash = FingerprintBuilder::new().str(name, &display).finish();
        self.part(name, hash, display)
    }
    /// Add an `f32` part, hashed by bit pattern and shown as its value.
    pub fn f32(self, name: &str, value: f32) -> Self {
        let hash = FingerprintBuilder::new().f32(name, value).finish();
        self.part(name, hash, format!("{value}"))
    }
    /// The whole-cache fingerprint: SHA-256 of the format version and every
    /// part's name and hash.
    pub fn fingerprint(&self) -> [u8; 32] {
        let mut b = FingerprintBuilder::new().u64("format_version", u64::from(FORMAT_VERSION));
        for p in &self.parts {
            b = b.str("part", &p.name).hash("hash", &p.hash);
        }
        b.finish()
    }
}

// ---------------------------------------------------------------------------
// Records

/// What a cached shadow ray found.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Visibility {
    /// The light is visible.
    Visible,
    /// The light is blocked by static geometry.
    Occluded,
    /// The ray crosses a socket box: resolved at render time.
    Unknown,
}

/// One node of a cached cut, packed in 8 bytes (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CutNode {
    /// Light-tree node index.
    pub light: u32,
    packed: u32,
}

impl CutNode {
    /// A node; refuses a gather index above [`MAX_GATHER_NODE`] or a
    /// representative above [`MAX_REPRESENTATIVE`].
    pub fn new(light: u32, gather: u32, representative: u32, visibility: Visibility) -> Result<Self> {
        if gather > MAX_GATHER_NODE {
            return Err(Error::InvalidParam(format!(
                "cut node: gather node index {gather} exceeds the cache format's limit {MAX_GATHER_NODE}"
            )));
        }
        if representative > MAX_REPRESENTATIVE {
            return Err(Error::InvalidParam(format!(
                "cut node: representative index {representative} exceeds the cache format's limit {MAX_REPRESENTATIVE}"
            )));
        }
        let flag = match visibility {
            Visibility::Visible => 0u32,
            Visibility::Occluded => 1,
            Visibility::Unknown => 2,
        };
        Ok(CutNode {
            light,
            packed: gather | (representative << 15) | (flag << 30),
        })
    }
    /// Gather-tree node index.
    pub fn gather(self) -> u32 {
        self.packed & MAX_GATHER_NODE
    }
    /// Representative index.
    pub fn representative(self) -> u32 {
        (self.packed >> 15) & MAX_REPRESENTATIVE
    }
    /// The visibility flag.
    pub fn visibility(self) -> Visibility {
        match self.packed >> 30 {
            0 => Visibility::Visible,
            1 => Visibility::Occluded,
            _ => Visibility::Unknown,
        }
    }
    /// The two little-endian words as stored.
    pub fn to_bytes(self) -> [u8; 8] {
        let mut out = [0; 8];
        out[..4].copy_from_slice(&self.light.to_le_bytes());
        out[4..].copy_from_slice(&self.packed.to_le_bytes());
        out
    }
    /// Decode; `None` for the unused visibility value 3.
    pub fn from_bytes(b: [u8; 8]) -> Option<Self> {
        let light = u32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        let packed = u32::from_le_bytes([b[4], b[5], b[6], b[7]]);
        (packed >> 30 != 3).then_some(CutNode { light, packed })
    }
}

/// What the cache holds for one pixel.
#[derive(Debug, Clone, PartialEq)]
pub enum PixelRecord {
    /// Nothing left to resolve: the final colour.
    Resolved([f32; 3]),
    /// A cut: the colour summed from its resolved nodes, and the nodes to
    /// refine or resolve at render time.
    Cut {
        /// Colour of the resolved part of the cut.
        base: [f32; 3],
        /// The nodes.
        nodes: Vec<CutNode>,
        /// The cut reached the cut size cap (its bounds did not all meet the
        /// threshold): a render does not cut it again when content shadows it.
        capped: bool,
    },
    /// Nothing cached (the pixel sees socket content): cut from scratch.
    Recompute,
    /// A pixel whose camera paths cross a socket box: its cut (`record`, a
    /// `Resolved` or `Cut` record) holds if the paths miss the content, i.e.
    /// if the gather points of the filled scene hash to `points`.
    Conditional {
        /// Hash of the gather points of the static scene.
        points: u64,
        /// The cut, valid when the gather points are the same.
        record: Box<PixelRecord>,
    },
}

impl PixelRecord {
    /// Bytes this record takes in a tile.
    pub fn encoded_len(&self) -> usize {
        match self {
            PixelRecord::Recompute => 4,
            PixelRecord::Resolved(_) => 16,
            PixelRecord::Cut { nodes, .. } => 16 + 8 * nodes.len(),
            PixelRecord::Conditional { record, .. } => 12 + record.encoded_len(),
        }
    }
    fn encode(&self, out: &mut Vec<u8>) -> Result<()> {
        let rgb = |out: &mut Vec<u8>, c: &[f32; 3]| c.iter().for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
        match self {
            PixelRecord::Recompute => out.extend_from_slice(&TAG_RECOMPUTE.to_le_bytes()),
            PixelRecord::Resolved(c) => {
                out.extend_from_slice(&TAG_RESOLVED.to_le_bytes());
                rgb(out, c);
            }
            PixelRecord::Cut { base, nodes, capped } => {
                if nodes.len() > MAX_CUT_NODES {
                    return Err(Error::InvalidParam(format!(
                        "a cut of {} nodes is too large",
                        nodes.len()
                    )));
                }
                let flag = if *capped { CUT_CAPPED } else { 0 };
                out.extend_from_slice(&(nodes.len() as u32 | flag).to_le_bytes());
                rgb(out, base);
                for n in nodes {
                    out.extend_from_slice(&n.to_bytes());
                }
            }
            PixelRecord::Conditional { points, record } => {
                if matches!(**record, PixelRecord::Recompute | PixelRecord::Conditional { .. }) {
                    return Err(Error::InvalidParam(
                        "a conditional record holds a Resolved or Cut record".into(),
                    ));
                }
                out.extend_from_slice(&TAG_CONDITIONAL.to_le_bytes());
                out.extend_from_slice(&points.to_le_bytes());
                record.encode(out)?;
            }
        }
        Ok(())
    }
}

/// The image divided into square tiles, row-major.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TileGrid {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Tile edge in pixels.
    pub tile_size: u32,
}

impl TileGrid {
    /// Tiles across.
    pub fn tiles_x(&self) -> u64 {
        u64::from(self.width).div_ceil(u64::from(self.tile_size.max(1)))
    }
    /// Tiles down.
    pub fn tiles_y(&self) -> u64 {
        u64::from(self.height).div_ceil(u64::from(self.tile_size.max(1)))
    }
    /// Number of tiles.
    pub fn count(&self) -> u64 {
        self.tiles_x() * self.tiles_y()
    }
    /// Tile `i`'s pixel rectangle `(x0, y0, x1, y1)`, end exclusive.
    pub fn rect(&self, i: usize) -> (u32, u32, u32, u32) {
        let tx = self.tiles_x().max(1);
        let ts = u64::from(self.tile_size);
        let (x0, y0) = ((i as u64 % tx) * ts, (i as u64 / tx) * ts);
        let x1 = (x0 + ts).min(u64::from(self.width));
        let y1 = (y0 + ts).min(u64::from(self.height));
        (x0 as u32, y0 as u32, x1 as u32, y1 as u32)
    }
    /// Number of pixels in tile `i`.
    pub fn pixels(&self, i: usize) -> usize {
        let (x0, y0, x1, y1) = self.rect(i);
        (x1 - x0) as usize * (y1 - y0) as usize
    }
    fn check(&self) -> std::result::Result<(), String> {
        if self.width == 0 || self.height == 0 || self.tile_size == 0 {
            return Err(format!(
                "empty image or tile ({}x{}, tile {})",
                self.width, self.height, self.tile_size
            ));
        }
        if self.count() > u64::from(u32::MAX) {
            return Err(format!("too many tiles ({})", self.count()));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests;
