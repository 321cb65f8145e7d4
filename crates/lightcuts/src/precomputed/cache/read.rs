//! The cache reader: the header validated on open (magic, version, length,
//! checksum, fingerprint, every part against the caller's key), tiles and
//! blobs read on demand and checked against their checksums.

use super::*;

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
        let fail = |e: CacheError| Error::CacheFile {
            path: path.into(),
            source: e,
        };
        crate::scene::load::input::check_regular(path).map_err(|e| Error::io(path, e))?;
        let mut file = File::open(path).map_err(|e| Error::io(path, e))?;
        let file_len = file.metadata().map_err(|e| Error::io(path, e))?.len();
        let mut prefix = Vec::with_capacity(PREFIX_LEN);
        (&mut file)
            .take(PREFIX_LEN as u64)
            .read_to_end(&mut prefix)
            .map_err(|e| Error::io(path, e))?;
        let n = prefix.len().min(MAGIC.len());
        if prefix[..n] != MAGIC[..n] {
            return Err(fail(CacheError::NotACache));
        }
        if prefix.len() < 12 {
            return Err(fail(CacheError::TooShort { len: prefix.len() }));
        }
        let mut c = Cursor { data: &prefix, pos: 8 };
        let version = c.u32().unwrap_or(0);
        if version != FORMAT_VERSION {
            return Err(fail(CacheError::Version { found: version }));
        }
        let (Some(_), Some(total), Some(header_len)) = (c.u32(), c.u64(), c.u64()) else {
            return Err(fail(CacheError::TooShort { len: prefix.len() }));
        };
        if file_len < total {
            return Err(fail(CacheError::Truncated {
                have: file_len,
                want: total,
            }));
        }
        if file_len > total {
            return Err(fail(CacheError::TooLong {
                have: file_len,
                want: total,
            }));
        }
        if header_len < PREFIX_LEN as u64 + 4 || header_len > total {
            return Err(fail(CacheError::HeaderLength { header_len, total }));
        }
        let mut header = vec![0u8; header_len as usize];
        file.seek(SeekFrom::Start(0))
            .and_then(|_| file.read_exact(&mut header))
            .map_err(|e| Error::io(path, e))?;
        let body = header_len as usize - 4;
        let stored_crc = u32::from_le_bytes([header[body], header[body + 1], header[body + 2], header[body + 3]]);
        if CHECKSUMS && crc32fast::hash(&header[..body]) != stored_crc {
            return Err(fail(CacheError::HeaderChecksum));
        }
        let corrupt = || fail(CacheError::MalformedHeader);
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
        if CHECKSUMS && stored.fingerprint() != fingerprint {
            return Err(fail(CacheError::Fingerprint));
        }
        let differing = if CHECKSUMS {
            compare_keys(&stored, expected, allowed).map_err(fail)?
        } else {
            Vec::new()
        };
        let grid = TileGrid {
            width,
            height,
            tile_size,
        };
        grid.check().map_err(|m| fail(CacheError::Grid(m)))?;
        if u64::from(n_tiles) != grid.count() {
            return Err(fail(CacheError::TileCount {
                tiles: n_tiles,
                width,
                height,
                tile_size,
            }));
        }
        let extent = |c: &mut Cursor| -> Result<Extent> {
            let (offset, len, crc) = (
                c.u64().ok_or_else(corrupt)?,
                c.u64().ok_or_else(corrupt)?,
                c.u32().ok_or_else(corrupt)?,
            );
            match offset.checked_add(len) {
                Some(end) if offset >= header_len && end <= total => Ok(Extent { offset, len, crc }),
                _ => Err(fail(CacheError::Section { offset, len })),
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
                    std::io::ErrorKind::UnexpectedEof => Error::CacheFile {
                        path: self.path.clone(),
                        source: CacheError::SectionTruncated { what: what.into() },
                    },
                    _ => Error::io(&self.path, err),
                })?;
        }
        if CHECKSUMS && crc32fast::hash(&buf) != e.crc {
            return Err(Error::CacheFile {
                path: self.path.clone(),
                source: CacheError::Checksum { what: what.into() },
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
        let corrupt = || Error::CacheFile {
            path: self.path.clone(),
            source: CacheError::Malformed { what: what.clone() },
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
                tag => {
                    let (count, capped) = (tag & !CUT_CAPPED, tag & CUT_CAPPED != 0);
                    if count as usize > MAX_CUT_NODES {
                        return Err(corrupt());
                    }
                    let base = c.f32x3().ok_or_else(corrupt)?;
                    let bytes = c.take((count as usize).checked_mul(8).ok_or_else(corrupt)?);
                    let bytes = bytes.ok_or_else(corrupt)?;
                    let nodes = bytes
                        .chunks_exact(8)
                        .map(|b| b.try_into().ok().and_then(CutNode::from_bytes))
                        .collect::<Option<Vec<_>>>()
                        .ok_or_else(corrupt)?;
                    PixelRecord::Cut { base, nodes, capped }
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
pub(super) fn compare_keys(
    stored: &CacheKey,
    expected: &CacheKey,
    allowed: &[&str],
) -> std::result::Result<Vec<String>, CacheError> {
    let mut differing = Vec::new();
    for want in &expected.parts {
        match stored.parts.iter().find(|p| p.name == want.name) {
            None => {
                return Err(CacheError::MissingPart {
                    part: want.name.clone(),
                })
            }
            Some(have) if have.hash != want.hash && allowed.contains(&want.name.as_str()) => {
                differing.push(want.name.clone());
            }
            Some(have) if have.hash != want.hash => {
                return Err(CacheError::OtherInputs {
                    part: want.name.clone(),
                    cached: have.display.clone(),
                    now: want.display.clone(),
                })
            }
            Some(_) => {}
        }
    }
    if let Some(extra) = stored
        .parts
        .iter()
        .find(|p| !expected.parts.iter().any(|w| w.name == p.name))
    {
        return Err(CacheError::UnknownPart {
            part: extra.name.clone(),
            display: extra.display.clone(),
        });
    }
    Ok(differing)
}
