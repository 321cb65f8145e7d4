//! The cache writer: tiles and blobs collected in memory, then the header,
//! index and data written in one atomic file.

use super::*;

/// Collects tiles (in any order) and blobs, then writes the cache atomically.
pub struct CacheWriter {
    key: CacheKey,
    grid: TileGrid,
    pub(super) tiles: Vec<Option<Vec<u8>>>,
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

pub(super) fn put32(out: &mut Vec<u8>, v: u32) {
    out.extend_from_slice(&v.to_le_bytes());
}
pub(super) fn put64(out: &mut Vec<u8>, v: u64) {
    out.extend_from_slice(&v.to_le_bytes());
}
