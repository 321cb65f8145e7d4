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
//! | [`PixelRecord::Cut`] with n nodes | 16 + 8n | u32 n, base rgb f32×3, n × [`CutNode`] (u32 light, u32 packed) |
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

/// The first 8 bytes of every cache file.
pub const MAGIC: [u8; 8] = *b"LCPMDLC\0";
/// The format version this build writes and reads.
pub const FORMAT_VERSION: u32 = 2;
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
const MAX_CUT_NODES: usize = 0xFFFF_FFFC;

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
            PixelRecord::Cut { base, nodes } => {
                if nodes.len() > MAX_CUT_NODES {
                    return Err(Error::InvalidParam(format!(
                        "a cut of {} nodes is too large",
                        nodes.len()
                    )));
                }
                out.extend_from_slice(&(nodes.len() as u32).to_le_bytes());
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

// ---------------------------------------------------------------------------
// Writer

/// Collects tiles (in any order) and blobs, then writes the cache atomically.
pub struct CacheWriter {
    key: CacheKey,
    grid: TileGrid,
    tiles: Vec<Option<Vec<u8>>>,
    blobs: Vec<(String, Vec<u8>)>,
}

impl CacheWriter {
    /// A writer for an image of `width × height` in tiles of `tile_size`.
    pub fn new(key: CacheKey, width: u32, height: u32, tile_size: u32) -> Result<Self> {
        let grid = TileGrid {
            width,
            height,
            tile_size,
        };
        grid.check().map_err(|m| Error::InvalidParam(format!("cache: {m}")))?;
        for p in &key.parts {
            if p.name.len() > usize::from(u16::MAX) || p.display.len() > u32::MAX as usize {
                return Err(Error::InvalidParam(format!("cache key part `{}` is too long", p.name)));
            }
        }
        Ok(CacheWriter {
            key,
            grid,
            tiles: vec![None; grid.count() as usize],
            blobs: Vec::new(),
        })
    }
    /// The tile layout.
    pub fn grid(&self) -> TileGrid {
        self.grid
    }
    /// Store tile `i`'s records, one per pixel, row-major within the tile.
    pub fn add_tile(&mut self, i: usize, records: &[PixelRecord]) -> Result<()> {
        if i >= self.tiles.len() {
            return Err(Error::InvalidParam(format!("cache: tile {i} of {}", self.tiles.len())));
        }
        if records.len() != self.grid.pixels(i) {
            return Err(Error::InvalidParam(format!(
                "cache: tile {i} has {} records, expected {}",
                records.len(),
                self.grid.pixels(i)
            )));
        }
        let mut out = Vec::with_capacity(records.iter().map(PixelRecord::encoded_len).sum());
        for r in records {
            r.encode(&mut out)?;
        }
        self.tiles[i] = Some(out);
        Ok(())
    }
    /// Store a named blob for another stage.
    pub fn add_blob(&mut self, name: &str, bytes: Vec<u8>) -> Result<()> {
        if name.len() > usize::from(u16::MAX) {
            return Err(Error::InvalidParam("cache: blob name too long".into()));
        }
        if self.blobs.iter().any(|(n, _)| n == name) {
            return Err(Error::InvalidParam(format!("cache: blob `{name}` added twice")));
        }
        self.blobs.push((name.to_string(), bytes));
        Ok(())
    }
    /// Write everything to `path` atomically (a temporary file in the same
    /// directory, renamed at the end). Returns the file size. Every tile must
    /// have been added.
    pub fn write(&self, path: &Path) -> Result<u64> {
        let mut tiles = Vec::with_capacity(self.tiles.len());
        for (i, t) in self.tiles.iter().enumerate() {
            match t {
                Some(t) => tiles.push(t.as_slice()),
                None => return Err(Error::InvalidParam(format!("cache: tile {i} was never added"))),
            }
        }
        let header_len = PREFIX_LEN
            + self
                .key
                .parts
                .iter()
                .map(|p| 2 + p.name.len() + 32 + 4 + p.display.len())
                .sum::<usize>()
            + TILE_ENTRY_LEN * tiles.len()
            + self.blobs.iter().map(|(n, _)| 2 + n.len() + 20).sum::<usize>()
            + 4;
        let mut h = Vec::with_capacity(header_len);
        h.extend_from_slice(&MAGIC);
        put32(&mut h, FORMAT_VERSION);
        put32(&mut h, 0);
        let total = header_len as u64
            + tiles.iter().map(|t| t.len() as u64).sum::<u64>()
            + self.blobs.iter().map(|(_, b)| b.len() as u64).sum::<u64>();
        put64(&mut h, total);
        put64(&mut h, header_len as u64);
        h.extend_from_slice(&self.key.fingerprint());
        for v in [self.grid.width, self.grid.height, self.grid.tile_size] {
            put32(&mut h, v);
        }
        for v in [self.key.parts.len(), tiles.len(), self.blobs.len()] {
            put32(&mut h, v as u32);
        }
        for p in &self.key.parts {
            h.extend_from_slice(&(p.name.len() as u16).to_le_bytes());
            h.extend_from_slice(p.name.as_bytes());
            h.extend_from_slice(&p.hash);
            put32(&mut h, p.display.len() as u32);
            h.extend_from_slice(p.display.as_bytes());
        }
        let mut offset = header_len as u64;
        for t in &tiles {
            put64(&mut h, offset);
            put64(&mut h, t.len() as u64);
            put32(&mut h, crc32fast::hash(t));
            offset += t.len() as u64;
        }
        for (name, b) in &self.blobs {
            h.extend_from_slice(&(name.len() as u16).to_le_bytes());
            h.extend_from_slice(name.as_bytes());
            put64(&mut h, offset);
            put64(&mut h, b.len() as u64);
            put32(&mut h, crc32fast::hash(b));
            offset += b.len() as u64;
        }
        let crc = crc32fast::hash(&h);
        put32(&mut h, crc);
        debug_assert_eq!(h.len(), header_len);
        debug_assert_eq!(offset, total);
        crate::image::write_atomic(path, |f| {
            let mut w = BufWriter::with_capacity(1 << 20, f);
            let io = |e| Error::io(path, e);
            w.write_all(&h).map_err(io)?;
            for t in &tiles {
                w.write_all(t).map_err(io)?;
            }
            for (_, b) in &self.blobs {
                w.write_all(b).map_err(io)?;
            }
            w.flush().map_err(io)
        })?;
        Ok(total)
    }
}

fn put32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}
fn put64(out: &mut Vec<u8>, v: u64) {
    out.extend_from_slice(&v.to_le_bytes());
}

// ---------------------------------------------------------------------------
// Reader

/// A byte-slice cursor whose reads fail (never panic) past the end.
struct Cursor<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Cursor<'a> {
    fn take(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n).filter(|&e| e <= self.data.len())?;
        let s = &self.data[self.pos..end];
        self.pos = end;
        Some(s)
    }
    fn u16(&mut self) -> Option<u16> {
        self.take(2).map(|b| u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self) -> Option<u32> {
        self.take(4).map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self) -> Option<u64> {
        self.take(8).and_then(|b| b.try_into().ok()).map(u64::from_le_bytes)
    }
    fn f32x3(&mut self) -> Option<[f32; 3]> {
        let b = self.take(12)?;
        let f = |i: usize| f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        Some([f(0), f(4), f(8)])
    }
    fn hash(&mut self) -> Option<[u8; 32]> {
        self.take(32).and_then(|b| b.try_into().ok())
    }
    fn string(&mut self, n: usize) -> Option<String> {
        self.take(n).and_then(|b| String::from_utf8(b.to_vec()).ok())
    }
}

/// Where a tile or blob lies in the file.
#[derive(Debug, Clone, Copy)]
struct Extent {
    offset: u64,
    len: u64,
    crc: u32,
}

/// An open, validated cache; tiles and blobs are read on demand.
pub struct CacheReader {
    path: PathBuf,
    file: Mutex<File>,
    grid: TileGrid,
    file_len: u64,
    tiles: Vec<Extent>,
    blobs: Vec<(String, Extent)>,
}

impl std::fmt::Debug for CacheReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CacheReader")
            .field("path", &self.path)
            .field("grid", &self.grid)
            .field("file_len", &self.file_len)
            .finish_non_exhaustive()
    }
}

impl CacheReader {
    /// Open `path` and check it was made by this format version for exactly
    /// the inputs in `expected`; otherwise an [`Error::Cache`] saying which
    /// part differs, or that the file is truncated or corrupt.
    pub fn open(path: &Path, expected: &CacheKey) -> Result<Self> {
        Self::open_allowing(path, expected, &[]).map(|(r, _)| r)
    }

    /// [`CacheReader::open`], except that the parts named in `allowed` may
    /// differ; returns the names of those that do (Precomputed MDLC re-shades
    /// a cache whose static materials changed).
    pub fn open_allowing(path: &Path, expected: &CacheKey, allowed: &[&str]) -> Result<(Self, Vec<String>)> {
        let fail = |msg: String| Error::Cache { path: path.into(), msg };
        let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
        let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        let mut prefix = Vec::with_capacity(PREFIX_LEN);
        (&mut file)
            .take(PREFIX_LEN as u64)
            .read_to_end(&mut prefix)
            .map_err(|e| Error::io(path, e))?;
        let n = prefix.len().min(MAGIC.len());
        if prefix[..n] != MAGIC[..n] {
            return Err(fail("not a lightcuts precomputation cache (wrong magic bytes)".into()));
        }
        let truncated = |have: u64, want: u64| {
            fail(format!(
                "truncated cache: the file has {have} bytes, its header says {want}; re-run precompute"
            ))
        };
        if prefix.len() < 12 {
            return Err(fail(format!(
                "truncated cache: {} bytes, too short for a header; re-run precompute",
                prefix.len()
            )));
        }
        let mut c = Cursor { data: &prefix, pos: 8 };
        let version = c.u32().unwrap_or(0);
        if version != FORMAT_VERSION {
            return Err(fail(format!(
                "cache has format version {version}, this build reads {FORMAT_VERSION}; re-run precompute"
            )));
        }
        let (Some(_), Some(total), Some(header_len)) = (c.u32(), c.u64(), c.u64()) else {
            return Err(fail(format!(
                "truncated cache: {} bytes, too short for a header; re-run precompute",
                prefix.len()
            )));
        };
        if file_len < total {
            return Err(truncated(file_len, total));
        }
        if file_len > total {
            return Err(fail(format!(
                "corrupt cache: the file has {file_len} bytes, its header says {total}"
            )));
        }
        if header_len < PREFIX_LEN as u64 + 4 || header_len > total {
            return Err(fail(format!(
                "corrupt cache: header length {header_len} of {total} bytes"
            )));
        }
        let mut header = vec![0u8; header_len as usize];
        file.seek(SeekFrom::Start(0))
            .and_then(|_| file.read_exact(&mut header))
            .map_err(|e| Error::io(path, e))?;
        let body = header_len as usize - 4;
        let stored_crc = u32::from_le_bytes([header[body], header[body + 1], header[body + 2], header[body + 3]]);
        if crc32fast::hash(&header[..body]) != stored_crc {
            return Err(fail("corrupt cache: header checksum mismatch".into()));
        }
        let corrupt = || fail("corrupt cache: malformed header".into());
        let mut c = Cursor {
            data: &header[..body],
            pos: 32,
        };
        let fingerprint = c.hash().ok_or_else(corrupt)?;
        let mut dims = [0u32; 6];
        for d in &mut dims {
            *d = c.u32().ok_or_else(corrupt)?;
        }
        let [width, height, tile_size, n_parts, n_tiles, n_blobs] = dims;
        let mut parts = Vec::new();
        for _ in 0..n_parts {
            let len = usize::from(c.u16().ok_or_else(corrupt)?);
            let name = c.string(len).ok_or_else(corrupt)?;
            let hash = c.hash().ok_or_else(corrupt)?;
            let len = c.u32().ok_or_else(corrupt)? as usize;
            let display = c.string(len).ok_or_else(corrupt)?;
            parts.push(KeyPart { name, hash, display });
        }
        let stored = CacheKey { parts };
        if stored.fingerprint() != fingerprint {
            return Err(fail("corrupt cache: fingerprint does not match its parts".into()));
        }
        let differing = compare_keys(&stored, expected, allowed).map_err(fail)?;
        let grid = TileGrid {
            width,
            height,
            tile_size,
        };
        grid.check().map_err(|m| fail(format!("corrupt cache: {m}")))?;
        if u64::from(n_tiles) != grid.count() {
            return Err(fail(format!(
                "corrupt cache: {n_tiles} tiles for a {width}x{height} image in tiles of {tile_size}"
            )));
        }
        let extent = |c: &mut Cursor| -> Result<Extent> {
            let (offset, len, crc) = (
                c.u64().ok_or_else(corrupt)?,
                c.u64().ok_or_else(corrupt)?,
                c.u32().ok_or_else(corrupt)?,
            );
            match offset.checked_add(len) {
                Some(end) if offset >= header_len && end <= total => Ok(Extent { offset, len, crc }),
                _ => Err(fail(format!("corrupt cache: section at {offset} of {len} bytes"))),
            }
        };
        // Each entry is at least TILE_ENTRY_LEN bytes of the header already read.
        if n_tiles as usize > header.len() / TILE_ENTRY_LEN {
            return Err(corrupt());
        }
        let mut tiles = Vec::with_capacity(n_tiles as usize);
        for _ in 0..n_tiles {
            tiles.push(extent(&mut c)?);
        }
        let mut blobs = Vec::new();
        for _ in 0..n_blobs {
            let len = usize::from(c.u16().ok_or_else(corrupt)?);
            let name = c.string(len).ok_or_else(corrupt)?;
            blobs.push((name, extent(&mut c)?));
        }
        if c.pos != body {
            return Err(corrupt());
        }
        Ok((
            CacheReader {
                path: path.into(),
                file: Mutex::new(file),
                grid,
                file_len,
                tiles,
                blobs,
            },
            differing,
        ))
    }

    /// The tile layout.
    pub fn grid(&self) -> TileGrid {
        self.grid
    }
    /// Number of tiles.
    pub fn tile_count(&self) -> usize {
        self.tiles.len()
    }
    /// Size of the file in bytes.
    pub fn file_len(&self) -> u64 {
        self.file_len
    }
    /// The names of the stored blobs.
    pub fn blob_names(&self) -> impl Iterator<Item = &str> {
        self.blobs.iter().map(|(n, _)| n.as_str())
    }

    fn read_extent(&self, e: Extent, what: &str) -> Result<Vec<u8>> {
        let mut buf = vec![0u8; e.len as usize];
        {
            let mut f = self.file.lock().unwrap_or_else(|p| p.into_inner());
            f.seek(SeekFrom::Start(e.offset))
                .and_then(|_| f.read_exact(&mut buf))
                .map_err(|err| match err.kind() {
                    std::io::ErrorKind::UnexpectedEof => Error::Cache {
                        path: self.path.clone(),
                        msg: format!("truncated cache: {what} ends past the end of the file"),
                    },
                    _ => Error::io(&self.path, err),
                })?;
        }
        if crc32fast::hash(&buf) != e.crc {
            return Err(Error::Cache {
                path: self.path.clone(),
                msg: format!("corrupt cache: {what} fails its checksum; re-run precompute"),
            });
        }
        Ok(buf)
    }

    /// Tile `i`'s pixel records, row-major within the tile ([`TileGrid::rect`]).
    pub fn read_tile(&self, i: usize) -> Result<Vec<PixelRecord>> {
        let Some(&e) = self.tiles.get(i) else {
            return Err(Error::InvalidParam(format!("cache: tile {i} of {}", self.tiles.len())));
        };
        let what = format!("tile {i}");
        let data = self.read_extent(e, &what)?;
        let corrupt = || Error::Cache {
            path: self.path.clone(),
            msg: format!("corrupt cache: {what} is malformed"),
        };
        let n = self.grid.pixels(i);
        if n > data.len() / 4 {
            return Err(corrupt());
        }
        let mut c = Cursor { data: &data, pos: 0 };
        let mut out = Vec::with_capacity(n);
        for _ in 0..n {
            let mut tag = c.u32().ok_or_else(corrupt)?;
            let mut conditional = None;
            if tag == TAG_CONDITIONAL {
                conditional = Some(c.u64().ok_or_else(corrupt)?);
                tag = c.u32().ok_or_else(corrupt)?;
                if tag == TAG_RECOMPUTE || tag == TAG_CONDITIONAL {
                    return Err(corrupt());
                }
            }
            let record = match tag {
                TAG_RECOMPUTE => PixelRecord::Recompute,
                TAG_RESOLVED => PixelRecord::Resolved(c.f32x3().ok_or_else(corrupt)?),
                count => {
                    let base = c.f32x3().ok_or_else(corrupt)?;
                    let bytes = c.take((count as usize).checked_mul(8).ok_or_else(corrupt)?);
                    let bytes = bytes.ok_or_else(corrupt)?;
                    let nodes = bytes
                        .chunks_exact(8)
                        .map(|b| b.try_into().ok().and_then(CutNode::from_bytes))
                        .collect::<Option<Vec<_>>>()
                        .ok_or_else(corrupt)?;
                    PixelRecord::Cut { base, nodes }
                }
            };
            out.push(match conditional {
                Some(points) => PixelRecord::Conditional {
                    points,
                    record: Box::new(record),
                },
                None => record,
            });
        }
        if c.pos != data.len() {
            return Err(corrupt());
        }
        Ok(out)
    }

    /// The blob stored under `name`, or `None` if there is none.
    pub fn blob(&self, name: &str) -> Result<Option<Vec<u8>>> {
        match self.blobs.iter().find(|(n, _)| n == name) {
            Some(&(_, e)) => self.read_extent(e, &format!("blob `{name}`")).map(Some),
            None => Ok(None),
        }
    }
}

/// Compare the parts stored in a cache with those expected, naming the first
/// that differs; parts named in `allowed` may differ and are returned.
fn compare_keys(stored: &CacheKey, expected: &CacheKey, allowed: &[&str]) -> std::result::Result<Vec<String>, String> {
    let mut differing = Vec::new();
    for want in &expected.parts {
        match stored.parts.iter().find(|p| p.name == want.name) {
            None => return Err(format!("the cache records no `{}`; re-run precompute", want.name)),
            Some(have) if have.hash != want.hash && allowed.contains(&want.name.as_str()) => {
                differing.push(want.name.clone());
            }
            Some(have) if have.hash != want.hash => {
                return Err(format!(
                    "the cache was made for another {} ({} vs {} now); re-run precompute",
                    want.name, have.display, want.display
                ))
            }
            Some(_) => {}
        }
    }
    if let Some(extra) = stored
        .parts
        .iter()
        .find(|p| !expected.parts.iter().any(|w| w.name == p.name))
    {
        return Err(format!(
            "the cache depends on `{}` ({}), which this build does not know; re-run precompute",
            extra.name, extra.display
        ));
    }
    Ok(differing)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand_core::{RngCore, SeedableRng};

    fn key(eps: f32, camera: u64) -> CacheKey {
        CacheKey::new()
            .hashed(
                "scene",
                FingerprintBuilder::new().f32s("positions", &[0.0, 1.0, 2.0]).finish(),
            )
            .hashed("camera", FingerprintBuilder::new().u64("camera", camera).finish())
            .value("film", "7x5")
            .f32("epsilon", eps)
    }

    fn random_records(rng: &mut rand_pcg::Pcg64, n: usize) -> Vec<PixelRecord> {
        let f = |rng: &mut rand_pcg::Pcg64| (rng.next_u32() as f32) / 1e6;
        (0..n)
            .map(|_| match rng.next_u32() % 4 {
                0 => PixelRecord::Recompute,
                3 => PixelRecord::Conditional {
                    points: u64::from(rng.next_u32()) << 20,
                    record: Box::new(PixelRecord::Resolved([f(rng), f(rng), f(rng)])),
                },
                1 => PixelRecord::Resolved([f(rng), f(rng), f(rng)]),
                _ => {
                    let count = (rng.next_u32() % 20) as usize;
                    let nodes = (0..count)
                        .map(|_| {
                            let vis = [Visibility::Visible, Visibility::Occluded, Visibility::Unknown]
                                [(rng.next_u32() % 3) as usize];
                            CutNode::new(
                                rng.next_u32(),
                                rng.next_u32() & MAX_GATHER_NODE,
                                rng.next_u32() & MAX_REPRESENTATIVE,
                                vis,
                            )
                            .unwrap()
                        })
                        .collect();
                    PixelRecord::Cut {
                        base: [f(rng), f(rng), f(rng)],
                        nodes,
                    }
                }
            })
            .collect()
    }

    /// A 7×5 image in tiles of 3 (3×2 tiles, partial edges), tiles added in
    /// reverse order, plus two blobs. Returns the file's path and the records.
    fn write_sample(dir: &Path) -> (PathBuf, Vec<Vec<PixelRecord>>) {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
        let mut w = CacheWriter::new(key(0.01, 1), 7, 5, 3).unwrap();
        let grid = w.grid();
        assert_eq!(grid.count(), 6);
        let tiles: Vec<_> = (0..6).map(|i| random_records(&mut rng, grid.pixels(i))).collect();
        for i in (0..6).rev() {
            w.add_tile(i, &tiles[i]).unwrap();
        }
        w.add_blob("particles", (0..=255u8).cycle().take(1000).collect())
            .unwrap();
        w.add_blob("empty", Vec::new()).unwrap();
        let path = dir.join("cache.lcp");
        let len = w.write(&path).unwrap();
        assert_eq!(len, std::fs::metadata(&path).unwrap().len());
        (path, tiles)
    }

    fn open_err(path: &Path, key: &CacheKey) -> String {
        match CacheReader::open(path, key) {
            Ok(_) => panic!("cache at {} was accepted", path.display()),
            Err(e @ Error::Cache { .. }) => e.to_string(),
            Err(e) => panic!("expected a cache error, got {e}"),
        }
    }

    #[test]
    fn round_trip() {
        let dir = tempfile::tempdir().unwrap();
        let (path, tiles) = write_sample(dir.path());
        let r = CacheReader::open(&path, &key(0.01, 1)).unwrap();
        assert_eq!(r.tile_count(), 6);
        assert_eq!(r.grid().rect(5), (6, 3, 7, 5));
        for i in [3, 0, 5, 1, 4, 2] {
            assert_eq!(r.read_tile(i).unwrap(), tiles[i], "tile {i}");
        }
        let p = r.blob("particles").unwrap().unwrap();
        assert_eq!(p.len(), 1000);
        assert_eq!(p[300], (300 % 256) as u8);
        assert_eq!(r.blob("empty").unwrap(), Some(Vec::new()));
        assert_eq!(r.blob("tree").unwrap(), None);
        assert_eq!(r.blob_names().collect::<Vec<_>>(), ["particles", "empty"]);
        assert!(r.read_tile(6).is_err());
    }

    #[test]
    fn missing_tile_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = CacheWriter::new(key(0.01, 1), 4, 4, 2).unwrap();
        w.add_tile(0, &vec![PixelRecord::Recompute; 4]).unwrap();
        assert!(w.add_tile(1, &vec![PixelRecord::Recompute; 3]).is_err());
        assert!(w.add_tile(4, &vec![PixelRecord::Recompute; 4]).is_err());
        let path = dir.path().join("c");
        assert!(w.write(&path).unwrap_err().to_string().contains("tile 1"));
        assert!(!path.exists());
        assert!(w.add_blob("x", vec![]).is_ok() && w.add_blob("x", vec![]).is_err());
    }

    #[test]
    fn failed_write_leaves_no_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut w = CacheWriter::new(key(0.01, 1), 1, 1, 8).unwrap();
        w.add_tile(0, &[PixelRecord::Resolved([1.0, 2.0, 3.0])]).unwrap();
        // The target is a non-empty directory: the rename fails.
        let target = dir.path().join("busy");
        std::fs::create_dir(&target).unwrap();
        std::fs::write(target.join("keep"), b"x").unwrap();
        assert!(w.write(&target).is_err());
        let names: Vec<_> = std::fs::read_dir(dir.path())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["busy"], "temporary file left behind");
        // An existing cache is replaced whole or not at all.
        let path = dir.path().join("c");
        w.write(&path).unwrap();
        assert!(w.write(&dir.path().join("no/such/dir/c")).is_err());
        assert!(CacheReader::open(&path, &key(0.01, 1)).is_ok());
    }

    #[test]
    fn refuses_other_inputs_naming_the_part() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = write_sample(dir.path());
        let msg = open_err(&path, &key(0.02, 1));
        assert!(msg.contains("another epsilon (0.01 vs 0.02"), "{msg}");
        let msg = open_err(&path, &key(0.01, 2));
        assert!(msg.contains("another camera"), "{msg}");
        let mut k = key(0.01, 1);
        k.parts[0].hash[0] ^= 1;
        let msg = open_err(&path, &k);
        assert!(msg.contains("another scene"), "{msg}");
        let mut k = key(0.01, 1);
        k.parts[2] = KeyPart {
            name: "film".into(),
            hash: FingerprintBuilder::new().str("film", "8x5").finish(),
            display: "8x5".into(),
        };
        let msg = open_err(&path, &k);
        assert!(msg.contains("another film (7x5 vs 8x5"), "{msg}");
        let msg = open_err(&path, &key(0.01, 1).value("seed", 3));
        assert!(msg.contains("no `seed`"), "{msg}");
        let mut k = key(0.01, 1);
        k.parts.pop();
        let msg = open_err(&path, &k);
        assert!(msg.contains("`epsilon`"), "{msg}");
    }

    #[test]
    fn refuses_wrong_magic_and_version() {
        let dir = tempfile::tempdir().unwrap();
        let (path, _) = write_sample(dir.path());
        let good = std::fs::read(&path).unwrap();
        let mut bad = good.clone();
        bad[0] = b'X';
        std::fs::write(&path, &bad).unwrap();
        assert!(open_err(&path, &key(0.01, 1)).contains("magic"));
        let mut bad = good.clone();
        bad[8..12].copy_from_slice(&0u32.to_le_bytes());
        std::fs::write(&path, &bad).unwrap();
        let msg = open_err(&path, &key(0.01, 1));
        assert!(
            msg.contains(&format!("format version 0, this build reads {FORMAT_VERSION}")),
            "{msg}"
        );
    }

    #[test]
    fn refuses_truncated_at_every_offset() {
        let dir = tempfile::tempdir().unwrap();
        let (path, tiles) = write_sample(dir.path());
        let good = std::fs::read(&path).unwrap();
        let cut = dir.path().join("cut");
        for len in 0..good.len() {
            std::fs::write(&cut, &good[..len]).unwrap();
            let msg = open_err(&cut, &key(0.01, 1));
            assert!(msg.contains("truncated"), "at {len}: {msg}");
        }
        // Extra bytes are refused too.
        let mut long = good.clone();
        long.push(0);
        std::fs::write(&cut, &long).unwrap();
        assert!(open_err(&cut, &key(0.01, 1)).contains("corrupt"));
        // A file shortened after it was opened: reading a tile says truncated.
        std::fs::write(&cut, &good).unwrap();
        let r = CacheReader::open(&cut, &key(0.01, 1)).unwrap();
        std::fs::write(&cut, &good[..good.len() - 1100]).unwrap();
        let last = tiles.len() - 1;
        let msg = r.read_tile(last).unwrap_err().to_string();
        assert!(msg.contains("truncated"), "{msg}");
    }

    #[test]
    fn detects_every_flipped_byte() {
        let dir = tempfile::tempdir().unwrap();
        let (path, tiles) = write_sample(dir.path());
        let good = std::fs::read(&path).unwrap();
        let bad_path = dir.path().join("bad");
        let k = key(0.01, 1);
        for at in 0..good.len() {
            let mut bad = good.clone();
            bad[at] ^= 0x10;
            std::fs::write(&bad_path, &bad).unwrap();
            let found = match CacheReader::open(&bad_path, &k) {
                Err(Error::Cache { .. }) => true,
                Err(e) => panic!("byte {at}: unexpected error {e}"),
                Ok(r) => {
                    let mut any = false;
                    for (i, tile) in tiles.iter().enumerate() {
                        match r.read_tile(i) {
                            Ok(t) => assert_eq!(&t, tile, "byte {at} changed tile {i} silently"),
                            Err(e) => {
                                assert!(e.to_string().contains(&format!("corrupt cache: tile {i}")), "{e}");
                                any = true;
                            }
                        }
                    }
                    match r.blob("particles") {
                        Ok(b) => assert_eq!(b, Some(good[good.len() - 1000..].to_vec()), "byte {at}"),
                        Err(_) => any = true,
                    }
                    any |= r.blob("empty").is_err();
                    any
                }
            };
            assert!(found, "flipped byte {at} went unnoticed");
        }
    }

    #[test]
    fn corrupt_tile_structure_is_an_error_not_a_panic() {
        // A tile whose CRC matches but whose records claim too many nodes.
        let dir = tempfile::tempdir().unwrap();
        let mut w = CacheWriter::new(key(0.01, 1), 1, 1, 1).unwrap();
        w.tiles[0] = Some(
            [u32::MAX - 2]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .chain([0u8; 12])
                .collect(),
        );
        let path = dir.path().join("c");
        w.write(&path).unwrap();
        let r = CacheReader::open(&path, &key(0.01, 1)).unwrap();
        assert!(r.read_tile(0).unwrap_err().to_string().contains("malformed"));
        // Visibility value 3 is refused.
        assert!(CutNode::from_bytes([0, 0, 0, 0, 0, 0, 0, 0xC0]).is_none());
    }

    #[test]
    fn node_packing_and_limits() {
        let n = CutNode::new(u32::MAX, MAX_GATHER_NODE, MAX_REPRESENTATIVE, Visibility::Unknown).unwrap();
        assert_eq!((n.light, n.gather(), n.representative()), (u32::MAX, 32767, 32767));
        assert_eq!(n.visibility(), Visibility::Unknown);
        let m = CutNode::new(5, 1, 2, Visibility::Occluded).unwrap();
        assert_eq!(
            (m.gather(), m.representative(), m.visibility()),
            (1, 2, Visibility::Occluded)
        );
        assert_eq!(CutNode::from_bytes(m.to_bytes()), Some(m));
        assert_eq!(std::mem::size_of::<CutNode>(), 8);
        assert!(CutNode::new(0, MAX_GATHER_NODE + 1, 0, Visibility::Visible).is_err());
        assert!(CutNode::new(0, 0, MAX_REPRESENTATIVE + 1, Visibility::Visible).is_err());
        let cut = PixelRecord::Cut {
            base: [0.0; 3],
            nodes: vec![m; 10],
        };
        assert_eq!(cut.encoded_len(), 16 + 80);
    }

    #[test]
    fn fingerprint_is_stable_and_canonical() {
        // Labels and boundaries matter: these encode differently.
        let a = FingerprintBuilder::new().bytes("a", b"bc").finish();
        let b = FingerprintBuilder::new().bytes("ab", b"c").finish();
        let c = FingerprintBuilder::new().bytes("a", b"b").bytes("", b"c").finish();
        assert!(a != b && a != c && b != c);
        assert_eq!(a, FingerprintBuilder::new().bytes("a", b"bc").finish());
        assert_ne!(
            FingerprintBuilder::new().f32("x", 0.0).finish(),
            FingerprintBuilder::new().f32("x", -0.0).finish()
        );
        assert_ne!(key(0.01, 1).fingerprint(), key(0.01, 2).fingerprint());
    }
}
