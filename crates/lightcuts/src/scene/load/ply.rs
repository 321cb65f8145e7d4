//! PLY meshes (ASCII, binary little and big endian), read with `ply-rs-bw`:
//! its header parser, then its typed element readers one entry at a time into
//! the fixed structs [`VertexRec`] and [`FaceRec`] (no hash maps, no
//! allocation per vertex; a face's index list is filled in place), so that
//! every problem can be named: which element ran out of data, which line
//! (ASCII) or which face is wrong. [`load_many`] reads many files in parallel.
//! The Country Kitchen's 295 binary files (1.44 M triangles) parse in about
//! 0.15 s on one core (`ply-rs` with its hash-map elements took 3.2 s).
//!
//! | element | properties used |
//! |---|---|
//! | `vertex` | `x y z` (required), `nx ny nz`, `u v` / `s t` / `texture_u texture_v` / `texture_s texture_t` (the first pair present), any scalar type |
//! | `face` | `vertex_indices` or `vertex_index`: an integer list of any length (fan-triangulated) |
//!
//! Other elements and properties are read past and ignored. Problems are an
//! [`Error::Parse`] naming the file (and the line, for ASCII and the header):
//! a file that is not PLY, a malformed header or one that declares an element
//! or property twice, a `vertex` element without `x y z`, a `face` element
//! without an integer index list, a payload that ends before the header's
//! counts ("the data ends after N of the M `face` elements"), a vertex index
//! out of range, a NaN or infinite coordinate. Data after the last declared
//! element is an error in an ASCII file (its counts disagree with its lines)
//! but only a warning in a binary one (some exporters pad files; the declared
//! elements were all read). Faces with fewer than three vertices are dropped
//! and counted. PLY files carry no material: the triangles get diffuse 0.5 grey
//! unless the scene file gives one.

use super::MeshData;
use crate::error::{Error, Result};
use crate::math::{Vec2, Vec3};
use crate::scene::Material;
use ply_rs_bw::parser::{ParseError, Parser, Reader};
use ply_rs_bw::ply::{
    BeginList, ElementDef, Encoding, Header, Property, PropertyAccess, PropertyAccessResult, PropertyType, ScalarType,
};
use rayon::prelude::*;
use std::io::{Cursor, ErrorKind};
use std::path::{Path, PathBuf};

/// Number of vertex slots: `x y z nx ny nz u v s t texture_u texture_v texture_s texture_t`.
const SLOTS: usize = 14;

/// Slots of the texture-coordinate name pairs, in order of preference.
const UV_PAIRS: [(usize, usize); 4] = [(6, 7), (8, 9), (10, 11), (12, 13)];

/// The vertex slot a property name fills.
fn slot_of(name: &str) -> Option<usize> {
    Some(match name {
        "x" => 0,
        "y" => 1,
        "z" => 2,
        "nx" => 3,
        "ny" => 4,
        "nz" => 5,
        "u" => 6,
        "v" => 7,
        "s" => 8,
        "t" => 9,
        "texture_u" => 10,
        "texture_v" => 11,
        "texture_s" => 12,
        "texture_t" => 13,
        _ => return None,
    })
}

/// Whether a face property name is the vertex index list.
fn is_index_list(name: &str) -> bool {
    name == "vertex_indices" || name == "vertex_index"
}

/// Whether a PLY scalar type is an integer type.
fn is_int(t: &ScalarType) -> bool {
    !matches!(t, ScalarType::Float | ScalarType::Double)
}

/// The mesh being built, with the checks every encoding shares.
struct Sink<'p> {
    path: &'p Path,
    data: MeshData,
    /// Vertex count the header declares (indices are checked against it).
    nv: usize,
    has_normals: bool,
    uv: Option<(usize, usize)>,
}

impl Sink<'_> {
    /// Add vertex `i` from its slots.
    #[inline]
    fn vertex(&mut self, i: usize, s: &[f64; SLOTS], line: Option<usize>) -> Result<()> {
        let p = Vec3::new(s[0] as f32, s[1] as f32, s[2] as f32);
        if !p.is_finite() {
            return Err(Error::parse(
                self.path,
                line,
                format!("vertex {i} has a coordinate that is NaN or infinite"),
            ));
        }
        self.data.positions.push(p);
        self.data.normals.push(if self.has_normals {
            Vec3::new(s[3] as f32, s[4] as f32, s[5] as f32)
        } else {
            Vec3::ZERO
        });
        self.data.uvs.push(match self.uv {
            Some((u, v)) => Vec2::new(s[u] as f32, s[v] as f32),
            None => Vec2::ZERO,
        });
        Ok(())
    }

    /// Add face `f` (its vertex indices), fan-triangulated.
    #[inline]
    fn face(&mut self, f: usize, idx: &[i64], line: Option<usize>) -> Result<()> {
        if let Some(&bad) = idx.iter().find(|&&i| i < 0 || i as u64 >= self.nv as u64) {
            return Err(Error::parse(
                self.path,
                line,
                format!(
                    "face {f} refers to vertex {bad}, but there are only {} vertices",
                    self.nv
                ),
            ));
        }
        if idx.len() < 3 {
            self.data.skipped_degenerate += 1;
            return Ok(());
        }
        for k in 1..idx.len() - 1 {
            self.data
                .indices
                .push([idx[0] as u32, idx[k] as u32, idx[k + 1] as u32]);
            self.data.material.push(0);
        }
        Ok(())
    }
}

/// The message for a payload that ends inside element `i` of `def`.
fn ends_early(def: &ElementDef, i: usize) -> String {
    format!(
        "truncated, or the header's counts disagree with the data: the data ends after {i} of the {} `{}` \
         elements the header declares",
        def.count, def.name
    )
}

/// A `ply-rs-bw` error as one line without its own `Line N:` prefix.
fn crate_message(e: &ParseError) -> String {
    let s = e.to_string().replace("\n\t", " ").replace('\n', " ");
    match s.strip_prefix("Line ").and_then(|r| r.split_once(": ")) {
        Some((n, rest)) if n.bytes().all(|b| b.is_ascii_digit()) => rest.to_string(),
        _ => s,
    }
}

/// Parse the header; returns it, the payload's byte offset and the number of header lines.
fn read_header(path: &Path, bytes: &[u8]) -> Result<(Header, usize, usize)> {
    if !bytes.starts_with(b"ply") || !bytes.get(3).is_some_and(u8::is_ascii_whitespace) {
        return Err(Error::parse(
            path,
            Some(1),
            "not a PLY file (the first line must be `ply`)",
        ));
    }
    // The header's text, for checks the crate does not make.
    let end = bytes
        .windows(10)
        .position(|w| w == b"end_header")
        .ok_or_else(|| Error::parse(path, None, "truncated header: no `end_header` line"))?;
    let text = String::from_utf8_lossy(&bytes[..end]);
    let (mut elements, mut properties) = (0, 0);
    for (n, l) in text.lines().enumerate() {
        let mut words = l.split_whitespace();
        match words.next() {
            Some("element") => {
                elements += 1;
                if let Some(c) = words.nth(1) {
                    if c.bytes().all(|b| b.is_ascii_digit()) && c.parse::<u64>().is_err() {
                        return Err(Error::parse(
                            path,
                            Some(n + 1),
                            format!("element count {c} is too large"),
                        ));
                    }
                }
            }
            Some("property") => properties += 1,
            _ => {}
        }
    }

    let parser = Parser::<Skip>::new();
    let mut reader = Reader::new(Cursor::new(bytes));
    let header = parser
        .read_header(&mut reader)
        .map_err(|e| Error::parse(path, e.line(), format!("malformed header: {}", crate_message(&e))))?;
    let declared: usize = header.elements.values().map(|e| e.properties.len()).sum();
    if header.elements.len() != elements || declared != properties {
        return Err(Error::parse(
            path,
            None,
            "malformed header: an element, or a property of one element, is declared twice",
        ));
    }
    let lines = reader.line().saturating_sub(1);
    let offset = reader.get_ref().position() as usize;
    Ok((header, offset, lines))
}

/// Load a PLY file. Every triangle gets material 0, a diffuse 0.5 grey.
pub(crate) fn load(path: &Path) -> Result<MeshData> {
    let bytes = super::input::read(path).map_err(|e| Error::io(path, e))?;
    parse(path, &bytes)
}

/// Load many PLY files in parallel (rayon); the results are in the order of `paths`.
pub(crate) fn load_many(paths: &[PathBuf]) -> Vec<Result<MeshData>> {
    paths.par_iter().map(|p| load(p)).collect()
}

/// Vertex property names by slot (see [`slot_of`]).
const SLOT_NAMES: [&str; SLOTS] = [
    "x",
    "y",
    "z",
    "nx",
    "ny",
    "nz",
    "u",
    "v",
    "s",
    "t",
    "texture_u",
    "texture_v",
    "texture_s",
    "texture_t",
];

/// Parse the bytes of a PLY file; `path` names it in messages.
fn parse(path: &Path, bytes: &[u8]) -> Result<MeshData> {
    let (header, offset, header_lines) = read_header(path, bytes)?;
    let Some(vdef) = header.elements.get("vertex") else {
        return Err(Error::parse(path, None, "no `vertex` element"));
    };
    if vdef.count > u32::MAX as usize {
        return Err(Error::parse(
            path,
            None,
            format!("{} vertices: more than 2^32 cannot be indexed", vdef.count),
        ));
    }
    let has = |k: &str| matches!(vdef.properties.get(k), Some(p) if matches!(p.data_type, PropertyType::Scalar(_)));
    if vdef.count > 0 {
        if let Some(k) = ["x", "y", "z"].into_iter().find(|k| !has(k)) {
            return Err(Error::parse(
                path,
                None,
                format!("the `vertex` element has no number property `{k}`"),
            ));
        }
    }
    if let Some(f) = header.elements.get("face") {
        let index = f.properties.values().find(|p| is_index_list(&p.name));
        let ok = matches!(index.map(|p| &p.data_type), Some(PropertyType::List(c, e)) if is_int(c) && is_int(e));
        if !ok && f.count > 0 {
            return Err(Error::parse(
                path,
                None,
                "the `face` element has no integer list `vertex_indices` or `vertex_index`",
            ));
        }
    }
    let mut sink = Sink {
        path,
        data: MeshData::default(),
        nv: vdef.count,
        has_normals: has("nx") && has("ny") && has("nz"),
        uv: UV_PAIRS
            .into_iter()
            .find(|&(u, v)| has(SLOT_NAMES[u]) && has(SLOT_NAMES[v])),
    };

    let payload = bytes.get(offset..).unwrap_or_default();
    match header.encoding {
        Encoding::Ascii => read_ascii(&header, payload, header_lines, &mut sink)?,
        Encoding::BinaryLittleEndian => read_binary::<false>(&header, payload, &mut sink)?,
        Encoding::BinaryBigEndian => read_binary::<true>(&header, payload, &mut sink)?,
    }
    sink.data.materials.push(Material {
        name: "PLY default".into(),
        ..Material::default()
    });
    Ok(sink.data)
}

/// Read one binary entry of `def` with the crate's typed reader.
fn binary_entry<E: PropertyAccess, const BE: bool>(
    parser: &Parser<E>,
    cur: &mut Cursor<&[u8]>,
    def: &ElementDef,
) -> std::result::Result<E, ParseError> {
    if BE {
        parser.read_big_endian_element(cur, def)
    } else {
        parser.read_little_endian_element(cur, def)
    }
}

/// Read a binary payload (`BE`: big endian), entry by entry, with the crate's
/// typed element readers.
fn read_binary<const BE: bool>(header: &Header, payload: &[u8], sink: &mut Sink) -> Result<()> {
    let path = sink.path;
    let mut cur = Cursor::new(payload);
    let (vertices, faces, other) = (
        Parser::<VertexRec>::new(),
        Parser::<FaceRec>::new(),
        Parser::<Skip>::new(),
    );
    let mut idx = Vec::with_capacity(16);
    for def in header.elements.values() {
        if def.properties.is_empty() {
            continue; // entries of no bytes (`vertex` and `face` were checked to have properties)
        }
        // Reserve no more than the bytes left could hold (a header may lie).
        let left = payload.len().saturating_sub(cur.position() as usize);
        let n = def.count.min(left / def.properties.len().max(1));
        match def.name.as_str() {
            "vertex" => {
                sink.data.positions.reserve(n);
                sink.data.normals.reserve(n);
                sink.data.uvs.reserve(n);
            }
            "face" => {
                sink.data.indices.reserve(n);
                sink.data.material.reserve(n);
            }
            _ => {}
        }
        for i in 0..def.count {
            let bad = |e: ParseError| {
                let msg = if e.kind() == ErrorKind::UnexpectedEof {
                    ends_early(def, i)
                } else {
                    format!("`{}` element {i}: {}", def.name, crate_message(&e))
                };
                Error::parse(path, None, msg)
            };
            match def.name.as_str() {
                "vertex" => {
                    let v = binary_entry::<_, BE>(&vertices, &mut cur, def).map_err(bad)?;
                    sink.vertex(i, &v.slots, None)?;
                }
                "face" => {
                    let f = binary_entry::<_, BE>(&faces, &mut cur, def).map_err(bad)?;
                    f.indices(&mut idx);
                    sink.face(i, &idx, None)?;
                }
                _ => {
                    binary_entry::<_, BE>(&other, &mut cur, def).map_err(bad)?;
                }
            }
        }
    }
    let rest = payload.len().saturating_sub(cur.position() as usize);
    if rest > 0 {
        sink.data.warnings.push(format!(
            "{}: {rest} bytes after the last element the header declares were ignored",
            path.display()
        ));
    }
    Ok(())
}

/// Read an ASCII payload, one element entry per (non-blank) line, with the
/// crate's typed element readers.
fn read_ascii(header: &Header, payload: &[u8], header_lines: usize, sink: &mut Sink) -> Result<()> {
    let path = sink.path;
    let last = header_lines + payload.split(|&b| b == b'\n').count();
    let mut lines = payload
        .split(|&b| b == b'\n')
        .enumerate()
        .map(|(i, l)| (header_lines + 1 + i, l));
    let mut next_line = |def: &ElementDef, i: usize| -> Result<(usize, &str)> {
        for (n, l) in lines.by_ref() {
            if l.iter().all(u8::is_ascii_whitespace) {
                continue;
            }
            let s = std::str::from_utf8(l).map_err(|_| Error::parse(path, Some(n), "the line is not text"))?;
            return Ok((n, s));
        }
        Err(Error::parse(path, Some(last), ends_early(def, i)))
    };
    let (vertices, faces, other) = (
        Parser::<VertexRec>::new(),
        Parser::<FaceRec>::new(),
        Parser::<Skip>::new(),
    );
    let mut idx = Vec::with_capacity(16);
    for def in header.elements.values() {
        if def.properties.is_empty() {
            continue; // entries with no properties are blank lines, which are skipped
        }
        let bad = |n: usize, i: usize, e: ParseError| {
            Error::parse(
                path,
                Some(n),
                format!("`{}` element {i}: {}", def.name, crate_message(&e)),
            )
        };
        for i in 0..def.count {
            let (n, line) = next_line(def, i)?;
            match def.name.as_str() {
                "vertex" => {
                    let v = vertices.read_ascii_element(line, def).map_err(|e| bad(n, i, e))?;
                    sink.vertex(i, &v.slots, Some(n))?;
                }
                "face" => {
                    let f = faces.read_ascii_element(line, def).map_err(|e| bad(n, i, e))?;
                    f.indices(&mut idx);
                    sink.face(i, &idx, Some(n))?;
                }
                _ => {
                    other.read_ascii_element(line, def).map_err(|e| bad(n, i, e))?;
                }
            }
        }
    }
    let extra = lines.find(|(_, l)| !l.iter().all(u8::is_ascii_whitespace));
    if let Some((n, _)) = extra {
        return Err(Error::parse(
            path,
            Some(n),
            "data after the last element the header declares (the header's counts disagree with the data)",
        ));
    }
    Ok(())
}

/// One `vertex` entry as the crate reads it: the slots it fills.
struct VertexRec {
    slots: [f64; SLOTS],
}

impl PropertyAccess for VertexRec {
    fn new() -> Self {
        VertexRec { slots: [0.0; SLOTS] }
    }
    fn set_float(&mut self, name: &str, x: f32) -> PropertyAccessResult {
        match slot_of(name) {
            Some(s) => {
                self.slots[s] = x as f64;
                PropertyAccessResult::Set
            }
            None => PropertyAccessResult::Ignored,
        }
    }
    fn set_property(&mut self, name: &str, p: Property) -> PropertyAccessResult {
        let x = match p {
            Property::Char(v) => v as f64,
            Property::UChar(v) => v as f64,
            Property::Short(v) => v as f64,
            Property::UShort(v) => v as f64,
            Property::Int(v) => v as f64,
            Property::UInt(v) => v as f64,
            Property::Float(v) => v as f64,
            Property::Double(v) => v,
            _ => return PropertyAccessResult::Ignored,
        };
        match slot_of(name) {
            Some(s) => {
                self.slots[s] = x;
                PropertyAccessResult::Set
            }
            None => PropertyAccessResult::Ignored,
        }
    }
}

/// One `face` entry as the crate reads it: its vertex indices. `int` and
/// `uint` lists (the usual ones) are filled in place; others are converted.
struct FaceRec {
    ints: Vec<i32>,
    uints: Vec<u32>,
    others: Vec<i64>,
}

impl FaceRec {
    /// The vertex indices, into `out` (cleared first).
    fn indices(&self, out: &mut Vec<i64>) {
        out.clear();
        out.extend(self.ints.iter().map(|&k| k as i64));
        out.extend(self.uints.iter().map(|&k| k as i64));
        out.extend(&self.others);
    }
}

impl PropertyAccess for FaceRec {
    fn new() -> Self {
        FaceRec {
            ints: Vec::new(),
            uints: Vec::new(),
            others: Vec::new(),
        }
    }
    fn begin_list_int(&mut self, name: &str, _: usize) -> BeginList<'_, i32> {
        if is_index_list(name) {
            BeginList::Fill(&mut self.ints)
        } else {
            BeginList::UseSetter
        }
    }
    fn begin_list_uint(&mut self, name: &str, _: usize) -> BeginList<'_, u32> {
        if is_index_list(name) {
            BeginList::Fill(&mut self.uints)
        } else {
            BeginList::UseSetter
        }
    }
    fn set_property(&mut self, name: &str, p: Property) -> PropertyAccessResult {
        if !is_index_list(name) {
            return PropertyAccessResult::Ignored;
        }
        self.others = match p {
            Property::ListChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUChar(v) => v.into_iter().map(i64::from).collect(),
            Property::ListShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUShort(v) => v.into_iter().map(i64::from).collect(),
            Property::ListInt(v) => v.into_iter().map(i64::from).collect(),
            Property::ListUInt(v) => v.into_iter().map(i64::from).collect(),
            _ => return PropertyAccessResult::UnsupportedType,
        };
        PropertyAccessResult::Set
    }
}

/// An entry of an element the loader does not use.
struct Skip;

impl PropertyAccess for Skip {
    fn new() -> Self {
        Skip
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A number to write in a binary test file.
    #[derive(Clone, Copy)]
    enum N {
        I8(i8),
        U8(u8),
        I16(i16),
        U16(u16),
        I32(i32),
        U32(u32),
        F(f32),
        D(f64),
    }

    /// `header` (without `ply`/`format`/`end_header` lines) then `vals`, in binary.
    fn binary(header: &str, vals: &[N], big_endian: bool) -> Vec<u8> {
        let order = if big_endian { "big" } else { "little" };
        let mut out = format!("ply\nformat binary_{order}_endian 1.0\n{header}end_header\n").into_bytes();
        macro_rules! put {
            ($v:expr) => {
                out.extend(if big_endian {
                    $v.to_be_bytes()
                } else {
                    $v.to_le_bytes()
                })
            };
        }
        for v in vals {
            match *v {
                N::I8(x) => put!(x),
                N::U8(x) => put!(x),
                N::I16(x) => put!(x),
                N::U16(x) => put!(x),
                N::I32(x) => put!(x),
                N::U32(x) => put!(x),
                N::F(x) => put!(x),
                N::D(x) => put!(x),
            }
        }
        out
    }

    /// A small binary file with every kind of property: a double coordinate,
    /// an ignored uchar and list in the vertices, a quad and a triangle with an
    /// ignored scalar after the index list, and an extra element with a list.
    fn mixed(big_endian: bool) -> Vec<u8> {
        let header = "comment mixed types\nelement vertex 4\nproperty float x\nproperty double y\nproperty float z\n\
                      property uchar red\nproperty list uchar float extra\nproperty float texture_u\n\
                      property float texture_v\nelement face 2\nproperty list uchar uint vertex_indices\n\
                      property short flags\nelement edge 1\nproperty int a\nproperty list ushort int more\n";
        let mut v = Vec::new();
        for (i, (x, y)) in [(0.0f32, 0.0f64), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)]
            .into_iter()
            .enumerate()
        {
            v.extend([N::F(x), N::D(y), N::F(0.0), N::U8(200), N::U8(i as u8)]);
            v.extend((0..i).map(|k| N::F(k as f32)));
            v.extend([N::F(x * 0.5), N::F(y as f32 * 0.25)]);
        }
        v.extend([N::U8(4), N::U32(0), N::U32(1), N::U32(2), N::U32(3), N::I16(-7)]);
        v.extend([N::U8(3), N::U32(0), N::U32(2), N::U32(3), N::I16(1)]);
        v.extend([N::I32(5), N::U16(2), N::I32(1), N::I32(2)]);
        binary(header, &v, big_endian)
    }

    fn parse_ok(name: &str, bytes: &[u8]) -> MeshData {
        parse(Path::new(name), bytes).unwrap_or_else(|e| panic!("{name}: {e}"))
    }

    fn parse_err(name: &str, bytes: &[u8]) -> String {
        match parse(Path::new(name), bytes) {
            Ok(_) => panic!("{name}: parsed"),
            Err(e) => {
                let msg = e.to_string();
                assert!(matches!(e, Error::Parse { .. }) && msg.contains(name), "{msg}");
                msg
            }
        }
    }

    #[test]
    fn slot_names_and_slot_of_agree() {
        for (i, name) in SLOT_NAMES.iter().enumerate() {
            assert_eq!(slot_of(name), Some(i), "{name}");
        }
        assert_eq!(slot_of("w"), None);
    }

    #[test]
    fn mixed_types_in_both_byte_orders() {
        for be in [false, true] {
            let d = parse_ok("m.ply", &mixed(be));
            assert_eq!(d.positions.len(), 4);
            assert_eq!(d.positions[2], Vec3::new(1.0, 1.0, 0.0));
            assert_eq!(d.uvs[2], Vec2::new(0.5, 0.25));
            assert!(d.normals.iter().all(|&n| n == Vec3::ZERO), "no normals: zero");
            assert_eq!(d.indices, vec![[0, 1, 2], [0, 2, 3], [0, 2, 3]]);
            assert_eq!(d.material, vec![0; 3]);
            assert_eq!(d.materials.len(), 1);
            assert!(d.warnings.is_empty(), "{:?}", d.warnings);
        }
    }

    #[test]
    fn index_list_types_uv_names_and_ngons() {
        // (list declaration, writer of one index, uv names)
        type Put = fn(u32) -> N;
        let cases: [(&str, Put, &str, &str); 5] = [
            ("uchar int", |k| N::I32(k as i32), "u", "v"),
            ("int uint", |k| N::U32(k), "s", "t"),
            ("ushort ushort", |k| N::U16(k as u16), "texture_s", "texture_t"),
            ("char short", |k| N::I16(k as i16), "texture_u", "texture_v"),
            ("uint uchar", |k| N::U8(k as u8), "u", "v"),
        ];
        for (list, put, u, v) in cases {
            let count_ty = list.split(' ').next().unwrap_or_default();
            let count = |n: u32| match count_ty {
                "uchar" => N::U8(n as u8),
                "char" => N::I8(n as i8),
                "ushort" => N::U16(n as u16),
                "int" => N::I32(n as i32),
                _ => N::U32(n),
            };
            let header = format!(
                "element vertex 5\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\n\
                 property float ny\nproperty float nz\nproperty float {u}\nproperty float {v}\n\
                 element face 1\nproperty list {list} vertex_indices\n"
            );
            let mut vals = Vec::new();
            for k in 0..5 {
                let a = k as f32 * std::f32::consts::TAU / 5.0;
                vals.extend([N::F(a.cos()), N::F(a.sin()), N::F(0.0), N::F(0.0), N::F(0.0), N::F(1.0)]);
                vals.extend([N::F(k as f32 / 8.0), N::F(1.0 - k as f32 / 8.0)]);
            }
            vals.push(count(5));
            vals.extend((0..5).map(put));
            for be in [false, true] {
                let d = parse_ok("p.ply", &binary(&header, &vals, be));
                assert_eq!(d.indices, vec![[0, 1, 2], [0, 2, 3], [0, 3, 4]], "{list}");
                assert_eq!(d.normals[3], Vec3::Z);
                assert_eq!(d.uvs[4], Vec2::new(0.5, 0.5), "{u} {v}");
            }
        }
    }

    #[test]
    fn truncated_at_every_byte_is_an_error_not_a_panic() {
        for be in [false, true] {
            let full = mixed(be);
            let header_end = full.windows(11).position(|w| w == b"end_header\n").unwrap_or(0) + 11;
            for cut in 0..full.len() {
                let msg = parse_err("cut.ply", &full[..cut]);
                if cut >= header_end {
                    assert!(
                        msg.contains("truncated") && msg.contains("ends after"),
                        "cut {cut}: {msg}"
                    );
                }
            }
        }
        // The element reached is named with how many of its entries were read.
        let full = mixed(false);
        let msg = parse_err("cut.ply", &full[..full.len() - 5]);
        assert!(msg.contains("ends after 0 of the 1 `edge`"), "{msg}");
        let msg = parse_err("cut.ply", &full[..full.len() - 20]);
        assert!(msg.contains("ends after 1 of the 2 `face`"), "{msg}");
    }

    #[test]
    fn corrupted_bytes_never_panic() {
        // Deterministic byte flips anywhere in the file, one to four at a time.
        let mut state = 0x9e37_79b9_7f4a_7c15_u64;
        let mut next = || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            state
        };
        let (mut ok, mut err) = (0, 0);
        for be in [false, true] {
            let full = mixed(be);
            for _ in 0..3000 {
                let mut b = full.clone();
                for _ in 0..1 + next() % 4 {
                    let at = (next() % b.len() as u64) as usize;
                    b[at] = next() as u8;
                }
                match parse(Path::new("f.ply"), &b) {
                    Ok(_) => ok += 1,
                    Err(e) => {
                        assert!(e.to_string().contains("f.ply"), "{e}");
                        err += 1;
                    }
                }
            }
        }
        assert!(ok > 0 && err > 0, "ok {ok}, err {err}");
    }

    #[test]
    fn bad_content_is_a_parse_error_naming_the_file() {
        let tri = |x0: f32| {
            vec![
                N::F(x0),
                N::F(0.0),
                N::F(0.0),
                N::F(1.0),
                N::F(0.0),
                N::F(0.0),
                N::F(0.0),
                N::F(1.0),
                N::F(0.0),
                N::U8(3),
                N::I32(0),
                N::I32(1),
                N::I32(2),
            ]
        };
        let xyz = "element vertex 3\nproperty float x\nproperty float y\nproperty float z\n";
        let face = "element face 1\nproperty list uchar int vertex_indices\n";
        let good = binary(&format!("{xyz}{face}"), &tri(0.0), false);
        assert_eq!(parse_ok("g.ply", &good).indices, vec![[0, 1, 2]]);

        let msg = parse_err("nan.ply", &binary(&format!("{xyz}{face}"), &tri(f32::NAN), false));
        assert!(msg.contains("vertex 0") && msg.contains("NaN"), "{msg}");
        let msg = parse_err("inf.ply", &binary(&format!("{xyz}{face}"), &tri(f32::INFINITY), true));
        assert!(msg.contains("vertex 0"), "{msg}");
        // A double too large for f32.
        let dbl = "element vertex 3\nproperty double x\nproperty float y\nproperty float z\n";
        let mut v = tri(0.0);
        v[0] = N::D(1e300);
        let msg = parse_err("big.ply", &binary(&format!("{dbl}{face}"), &v, false));
        assert!(msg.contains("vertex 0"), "{msg}");

        let mut v = tri(0.0);
        v[11] = N::I32(3);
        let msg = parse_err("idx.ply", &binary(&format!("{xyz}{face}"), &v, false));
        assert!(
            msg.contains("face 0 refers to vertex 3") && msg.contains("only 3"),
            "{msg}"
        );
        v[11] = N::I32(-1);
        let msg = parse_err("neg.ply", &binary(&format!("{xyz}{face}"), &v, false));
        assert!(msg.contains("vertex -1"), "{msg}");

        let noz = "element vertex 3\nproperty float x\nproperty float y\nproperty float w\n";
        let msg = parse_err("noz.ply", &binary(&format!("{noz}{face}"), &tri(0.0), false));
        assert!(msg.contains("no number property `z`"), "{msg}");
        let msg = parse_err("nov.ply", &binary(face, &[N::U8(0)], false));
        assert!(msg.contains("no `vertex` element"), "{msg}");
        let floats = "element face 1\nproperty list uchar float vertex_indices\n";
        let msg = parse_err("fl.ply", &binary(&format!("{xyz}{floats}"), &tri(0.0), false));
        assert!(msg.contains("integer list"), "{msg}");
        let twice = "element vertex 3\nproperty float x\nproperty float y\nproperty float z\nproperty float z\n";
        let msg = parse_err("dup.ply", &binary(&format!("{twice}{face}"), &tri(0.0), false));
        assert!(msg.contains("declared twice"), "{msg}");

        // Not PLY at all, a header the crate rejects, a header without an end.
        let msg = parse_err("obj.ply", b"v 0 0 0\nv 1 0 0\n");
        assert!(msg.contains("obj.ply:1") && msg.contains("not a PLY file"), "{msg}");
        let msg = parse_err(
            "h.ply",
            b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float\nend_header\n",
        );
        assert!(msg.contains("h.ply:4") && msg.contains("malformed header"), "{msg}");
        let msg = parse_err("e.ply", b"ply\nformat ascii 1.0\nelement vertex 0\n");
        assert!(msg.contains("end_header"), "{msg}");

        // Huge counts: an element of no properties costs nothing, one with
        // properties ends at the data (nothing is allocated for the count; the
        // face's 13 bytes hold a fourth vertex).
        let empty = binary(
            &format!("{xyz}element marker 1000000000000000000\n{face}"),
            &tri(0.0),
            false,
        );
        assert_eq!(parse_ok("empty.ply", &empty).indices.len(), 1);
        let huge = binary(
            &format!("{}{face}", xyz.replace(" 3\n", " 4000000000\n")),
            &tri(0.0),
            true,
        );
        let msg = parse_err("huge.ply", &huge);
        assert!(msg.contains("ends after 4 of the 4000000000 `vertex`"), "{msg}");
        let over = binary(
            &format!("{}{face}", xyz.replace(" 3\n", " 4294967297\n")),
            &tri(0.0),
            true,
        );
        let msg = parse_err("over.ply", &over);
        assert!(msg.contains("more than 2^32"), "{msg}");

        // Trailing bytes after a binary file's last element: a warning.
        let mut padded = good.clone();
        padded.extend([0u8; 7]);
        let d = parse_ok("pad.ply", &padded);
        assert_eq!(d.indices.len(), 1);
        assert!(
            d.warnings.len() == 1 && d.warnings[0].contains("pad.ply") && d.warnings[0].contains("7 bytes"),
            "{:?}",
            d.warnings
        );
        // A header that declares more faces than there are: an error.
        let more = binary(
            &format!("{xyz}element face 2\nproperty list uchar int vertex_indices\n"),
            &tri(0.0),
            false,
        );
        let msg = parse_err("more.ply", &more);
        assert!(msg.contains("ends after 1 of the 2 `face`"), "{msg}");
    }

    #[test]
    fn ascii_reports_lines() {
        let text = "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                    element face 2\nproperty list uchar int vertex_index\nend_header\n0 0 0\n1 0 0\n\n0 1 0\n\
                    3 0 1 2\n4 0 1 2 1\n";
        let d = parse_ok("a.ply", text.as_bytes());
        assert_eq!(d.indices, vec![[0, 1, 2], [0, 1, 2], [0, 2, 1]]);
        // Blank lines are skipped but counted.
        let msg = parse_err("a.ply", text.replace("0 1 0", "0 x 0").as_bytes());
        assert!(msg.contains("a.ply:13") && msg.contains("`vertex` element 2"), "{msg}");
        let msg = parse_err("a.ply", text.replace("4 0 1 2 1", "4 0 1 2 7").as_bytes());
        assert!(
            msg.contains("a.ply:15") && msg.contains("face 1 refers to vertex 7"),
            "{msg}"
        );
        let msg = parse_err("a.ply", text.replace("4 0 1 2 1\n", "").as_bytes());
        assert!(msg.contains("ends after 1 of the 2 `face`"), "{msg}");
        let msg = parse_err("a.ply", format!("{text}\n1 2 3\n").as_bytes());
        assert!(
            msg.contains("a.ply:17") && msg.contains("after the last element"),
            "{msg}"
        );
        // Windows line ends.
        let d = parse_ok("crlf.ply", text.replace('\n', "\r\n").as_bytes());
        assert_eq!(d.indices.len(), 3);
    }

    #[test]
    fn load_many_keeps_the_order_and_the_errors() {
        let dir = tempfile::tempdir().unwrap();
        let xyz = "element vertex 3\nproperty float x\nproperty float y\nproperty float z\n";
        let face = "element face 1\nproperty list uchar int vertex_indices\n";
        let mut paths = Vec::new();
        for k in 0..12 {
            let p = dir.path().join(format!("m{k}.ply"));
            let mut v = vec![N::F(k as f32)];
            v.extend([0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0].map(N::F));
            v.extend([N::U8(3), N::I32(0), N::I32(1), N::I32(2)]);
            let mut bytes = binary(&format!("{xyz}{face}"), &v, k % 2 == 1);
            if k == 5 {
                bytes.truncate(bytes.len() - 2);
            }
            std::fs::write(&p, bytes).unwrap();
            paths.push(p);
        }
        paths.push(dir.path().join("missing.ply"));
        let r = load_many(&paths);
        assert_eq!(r.len(), 13);
        for (k, r) in r.iter().enumerate() {
            match (k, r) {
                (5, Err(e)) => assert!(e.to_string().contains("m5.ply"), "{e}"),
                (12, Err(e)) => assert!(matches!(e, Error::Io { .. }) && e.to_string().contains("missing.ply")),
                (_, Ok(d)) => assert_eq!(d.positions[0].x, k as f32),
                (_, r) => panic!("{k}: {:?}", r.as_ref().err()),
            }
        }
    }

    /// The kitchen's PLY files, if the shared scenes are here.
    fn kitchen() -> Option<Vec<PathBuf>> {
        let Some(root) = super::super::shared_scenes() else {
            eprintln!("skipping: no shared scenes folder");
            return None;
        };
        let dir = root.join("country-kitchen/pbrt/models");
        let Ok(entries) = std::fs::read_dir(&dir) else {
            eprintln!("skipping: no {}", dir.display());
            return None;
        };
        let mut paths: Vec<_> = entries
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.extension().is_some_and(|e| e == "ply"))
            .collect();
        paths.sort();
        Some(paths)
    }

    #[test]
    fn country_kitchen_loads() {
        let Some(paths) = kitchen() else { return };
        let meshes: Vec<MeshData> = load_many(&paths)
            .into_iter()
            .map(|r| r.unwrap_or_else(|e| panic!("{e}")))
            .collect();
        // Figures from the scene's SOURCE.md.
        assert_eq!(meshes.len(), 295);
        assert_eq!(meshes.iter().map(|m| m.indices.len()).sum::<usize>(), 1_443_509);
        let with_normals = meshes
            .iter()
            .filter(|m| m.normals.iter().any(|&n| n != Vec3::ZERO))
            .count();
        assert_eq!(with_normals, 183);
        for m in &meshes {
            assert!(m.warnings.is_empty() && m.skipped_degenerate == 0);
            assert!(m
                .positions
                .iter()
                .all(|p| p.x > -3.2 && p.x < 3.8 && p.y > -0.03 && p.y < 3.4));
            assert!(m.uvs.iter().all(|uv| uv.is_finite()));
            assert!(m.normals.iter().all(|n| n.is_finite()));
        }
    }

    /// `cargo test --release -p lightcuts --lib scene::load::ply -- --ignored --nocapture`
    #[test]
    #[ignore]
    fn country_kitchen_timing() {
        let Some(paths) = kitchen() else { return };
        let bytes: Vec<Vec<u8>> = paths.iter().map(|p| std::fs::read(p).unwrap_or_default()).collect();
        for round in 0..3 {
            let t = std::time::Instant::now();
            let tris: usize = paths
                .iter()
                .zip(&bytes)
                .map(|(p, b)| parse(p, b).map_or(0, |m| m.indices.len()))
                .sum();
            let parse_s = t.elapsed().as_secs_f64();
            let t = std::time::Instant::now();
            let n: usize = paths.iter().map(|p| load(p).map_or(0, |m| m.indices.len())).sum();
            let load_s = t.elapsed().as_secs_f64();
            let t = std::time::Instant::now();
            let m: usize = load_many(&paths)
                .iter()
                .map(|r| r.as_ref().map_or(0, |m| m.indices.len()))
                .sum();
            let many_s = t.elapsed().as_secs_f64();
            assert!(tris == n && n == m);
            eprintln!(
                "round {round}: {} files, {tris} triangles: parse (in memory) {parse_s:.3} s, load {load_s:.3} s, \
                 load_many ({} threads) {many_s:.3} s",
                paths.len(),
                rayon::current_num_threads()
            );
        }
    }
}
