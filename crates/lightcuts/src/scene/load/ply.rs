//! PLY meshes (ASCII, binary little and big endian), read with `ply-rs` one
//! element at a time so that every problem can be named: which element ran
//! out of data, which line (ASCII) or which face is wrong.
//!
//! | element | properties used |
//! |---|---|
//! | `vertex` | `x y z` (required), `nx ny nz`, `u v` / `s t` / `texture_u texture_v` / `texture_s texture_t` |
//! | `face` | `vertex_indices` or `vertex_index`: a list of any length (fan-triangulated) |
//!
//! Other elements and properties are read and ignored. `ply-rs` panics on a
//! header number too large for 64 bits, so the header is checked first; a
//! truncated payload, a count larger than the data, an index out of range or a
//! non-finite coordinate is an [`Error::Parse`] naming the file. PLY files
//! carry no material: the triangles get diffuse 0.5 grey unless the scene file
//! gives one.

use super::MeshData;
use crate::error::{Error, Result};
use crate::math::{Vec2, Vec3};
use crate::scene::Material;
use ply_rs::parser::Parser;
use ply_rs::ply::{DefaultElement, ElementDef, Encoding, Header, Property};
use std::io::{BufRead, Cursor};
use std::path::Path;

/// A property as a number, if it is a scalar.
fn scalar(e: &DefaultElement, key: &str) -> Option<f64> {
    Some(match e.get(key)? {
        Property::Char(v) => *v as f64,
        Property::UChar(v) => *v as f64,
        Property::Short(v) => *v as f64,
        Property::UShort(v) => *v as f64,
        Property::Int(v) => *v as f64,
        Property::UInt(v) => *v as f64,
        Property::Float(v) => *v as f64,
        Property::Double(v) => *v,
        _ => return None,
    })
}

/// A list property of integers.
fn int_list(e: &DefaultElement, key: &str) -> Option<Vec<i64>> {
    Some(match e.get(key)? {
        Property::ListChar(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListUChar(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListShort(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListUShort(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListInt(v) => v.iter().map(|&x| x as i64).collect(),
        Property::ListUInt(v) => v.iter().map(|&x| x as i64).collect(),
        _ => return None,
    })
}

/// Check the header text before `ply-rs` sees it: it must start with `ply`,
/// end with `end_header`, and hold no number too large for 64 bits.
/// Returns the number of header lines.
fn check_header(path: &Path, bytes: &[u8]) -> Result<usize> {
    if !bytes.starts_with(b"ply") {
        return Err(Error::parse(path, Some(1), "not a PLY file (it must start with `ply`)"));
    }
    let mut start = 0;
    let mut line = 0;
    while start < bytes.len() {
        line += 1;
        let end = bytes[start..]
            .iter()
            .position(|&b| b == b'\n')
            .map_or(bytes.len(), |i| start + i);
        let text = String::from_utf8_lossy(&bytes[start..end]);
        let text = text.trim();
        for run in text.split(|c: char| !c.is_ascii_digit()).filter(|r| !r.is_empty()) {
            if run.parse::<u64>().is_err() {
                return Err(Error::parse(
                    path,
                    Some(line),
                    format!("number {run} in the header is too large"),
                ));
            }
        }
        if text == "end_header" {
            return Ok(line);
        }
        start = end + 1;
    }
    Err(Error::parse(path, None, "truncated header: no `end_header` line"))
}

/// Read one element's entries. For ASCII files also returns each entry's line.
fn read_element(
    path: &Path,
    parser: &Parser<DefaultElement>,
    cur: &mut Cursor<&[u8]>,
    header: &Header,
    def: &ElementDef,
    line: &mut usize,
) -> Result<(Vec<DefaultElement>, Vec<usize>)> {
    let total = cur.get_ref().len();
    let mut out = Vec::with_capacity(def.count.min(total));
    let mut lines = Vec::new();
    let ends_early = |i: usize| {
        format!(
            "truncated or the header's counts disagree with the data: the header declares {} `{}` elements \
             but the data ends at element {i}",
            def.count, def.name
        )
    };
    for i in 0..def.count {
        let e = match header.encoding {
            Encoding::Ascii => {
                // Skip blank lines; a missing line means the counts are wrong.
                let mut s = String::new();
                loop {
                    s.clear();
                    let n = cur
                        .read_line(&mut s)
                        .map_err(|e| Error::parse(path, Some(*line + 1), e.to_string()))?;
                    if n == 0 {
                        return Err(Error::parse(path, Some(*line + 1), ends_early(i)));
                    }
                    *line += 1;
                    if !s.trim().is_empty() {
                        break;
                    }
                }
                lines.push(*line);
                parser.read_ascii_element(&s, def).map_err(|e| {
                    let msg = e.to_string().replace("\n\t", " ").replace('\n', " ");
                    Error::parse(path, Some(*line), format!("`{}` element {i}: {msg}", def.name))
                })?
            }
            Encoding::BinaryLittleEndian | Encoding::BinaryBigEndian => {
                let r = if header.encoding == Encoding::BinaryLittleEndian {
                    parser.read_little_endian_element(cur, def)
                } else {
                    parser.read_big_endian_element(cur, def)
                };
                r.map_err(|e| {
                    let eof = e.kind() == std::io::ErrorKind::UnexpectedEof
                        || cur.position() as usize >= total
                        || e.to_string().contains("Couldn't find a list element");
                    let msg = if eof {
                        ends_early(i)
                    } else {
                        format!("`{}` element {i}: {}", def.name, e.to_string().replace('\n', " "))
                    };
                    Error::parse(path, None, msg)
                })?
            }
        };
        out.push(e);
    }
    Ok((out, lines))
}

/// Load a PLY file. Every triangle gets material 0, a diffuse 0.5 grey.
pub(crate) fn load(path: &Path) -> Result<MeshData> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let mut line = check_header(path, &bytes)?;
    let parser = Parser::<DefaultElement>::new();
    let mut cur = Cursor::new(&bytes[..]);
    let header = parser.read_header(&mut cur).map_err(|e| {
        Error::parse(
            path,
            None,
            format!("malformed header: {}", e.to_string().replace('\n', " ")),
        )
    })?;

    // Read every element, in header order.
    let mut vertices = (Vec::new(), Vec::new());
    let mut faces = (Vec::new(), Vec::new());
    let mut have_vertex = false;
    for (name, def) in &header.elements {
        let r = read_element(path, &parser, &mut cur, &header, def, &mut line)?;
        match name.as_str() {
            "vertex" => {
                vertices = r;
                have_vertex = true;
            }
            "face" => faces = r,
            _ => {}
        }
    }
    let mut warnings = Vec::new();
    let rest = &bytes[cur.position() as usize..];
    if header.encoding == Encoding::Ascii {
        if let Some(extra) = String::from_utf8_lossy(rest).lines().position(|l| !l.trim().is_empty()) {
            return Err(Error::parse(
                path,
                Some(line + extra + 1),
                "data after the last element the header declares (the header's counts disagree with the data)",
            ));
        }
    } else if !rest.is_empty() {
        warnings.push(format!(
            "{}: {} bytes after the last element the header declares were ignored",
            path.display(),
            rest.len()
        ));
    }
    if !have_vertex {
        return Err(Error::parse(path, None, "no `vertex` element"));
    }

    // Vertices.
    let (verts, vlines) = vertices;
    let mut data = MeshData {
        warnings,
        ..MeshData::default()
    };
    let first = verts.first();
    let has = |k: &str| first.is_some_and(|e| scalar(e, k).is_some());
    let has_normals = has("nx") && has("ny") && has("nz");
    let uv_keys = [
        ("u", "v"),
        ("s", "t"),
        ("texture_u", "texture_v"),
        ("texture_s", "texture_t"),
    ];
    let uv_key = uv_keys.iter().find(|(u, v)| has(u) && has(v));
    for (i, e) in verts.iter().enumerate() {
        let at = vlines.get(i).copied();
        let get =
            |k: &str| scalar(e, k).ok_or_else(|| Error::parse(path, at, format!("vertex {i} has no number `{k}`")));
        let p = Vec3::new(get("x")? as f32, get("y")? as f32, get("z")? as f32);
        if !p.is_finite() {
            return Err(Error::parse(
                path,
                at,
                format!("vertex {i} has a coordinate that is NaN or infinite"),
            ));
        }
        data.positions.push(p);
        let n = if has_normals {
            Vec3::new(get("nx")? as f32, get("ny")? as f32, get("nz")? as f32)
        } else {
            Vec3::ZERO
        };
        data.normals.push(n);
        let uv = match uv_key {
            Some((u, v)) => Vec2::new(get(u)? as f32, get(v)? as f32),
            None => Vec2::ZERO,
        };
        data.uvs.push(uv);
    }

    // Faces, fan-triangulated.
    let (faces, flines) = faces;
    let nv = data.positions.len() as i64;
    for (f, e) in faces.iter().enumerate() {
        let at = flines.get(f).copied();
        let idx = int_list(e, "vertex_indices")
            .or_else(|| int_list(e, "vertex_index"))
            .ok_or_else(|| {
                Error::parse(
                    path,
                    at,
                    format!("face {f} has no integer list `vertex_indices` or `vertex_index`"),
                )
            })?;
        if let Some(&bad) = idx.iter().find(|&&i| i < 0 || i >= nv) {
            return Err(Error::parse(
                path,
                at,
                format!("face {f} refers to vertex {bad}, but there are only {nv} vertices"),
            ));
        }
        if idx.len() < 3 {
            data.skipped_degenerate += 1;
            continue;
        }
        for k in 1..idx.len() - 1 {
            data.indices.push([idx[0] as u32, idx[k] as u32, idx[k + 1] as u32]);
            data.material.push(0);
        }
    }
    data.materials.push(Material {
        name: "PLY default".into(),
        ..Material::default()
    });
    Ok(data)
}
