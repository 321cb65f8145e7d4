//! Wavefront OBJ meshes and their MTL materials, read with `tobj`
//! (triangulated, one index per vertex).
//!
//! MTL keys used: `Kd` (diffuse), `map_Kd` (diffuse texture, relative to the
//! MTL file; multiplies `Kd`, which defaults to 1 when a texture is given),
//! `Ks`/`Ns` (one normalised-Phong glossy lobe), `Ke` (emitted radiance: the
//! triangles become an area light). Other keys are ignored.
//!
//! `tobj` reports errors without a line, so the line is found here: parse
//! errors are raised while a line is read, and the reader counts the lines it
//! has handed out; index errors are only found when a group ends, so the file
//! is scanned again for the first face whose index is out of range.
//!
//! A missing MTL file or texture, or a `usemtl` of an undefined material, is a
//! warning: the triangles get the default material (or the plain `Kd`).

use super::texture::{self, Resolved};
use super::MeshData;
use crate::error::{Error, Result};
use crate::math::{Vec2, Vec3};
use crate::scene::{Material, Texture, TextureId};
use std::cell::RefCell;
use std::collections::{HashMap, HashSet};
use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};

/// A reader over a byte slice that knows how many lines it has handed out.
struct LineReader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> LineReader<'a> {
    fn new(data: &'a [u8]) -> Self {
        LineReader { data, pos: 0 }
    }
    /// 1-based number of the line read last.
    fn line(&self) -> usize {
        let read = &self.data[..self.pos];
        let n = read.iter().filter(|&&b| b == b'\n').count();
        if read.last().is_some_and(|&b| b != b'\n') {
            n + 1
        } else {
            n.max(1)
        }
    }
}

impl Read for LineReader<'_> {
    fn read(&mut self, buf: &mut [u8]) -> std::io::Result<usize> {
        let n = buf.len().min(self.data.len() - self.pos);
        buf[..n].copy_from_slice(&self.data[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

impl BufRead for LineReader<'_> {
    fn fill_buf(&mut self) -> std::io::Result<&[u8]> {
        Ok(&self.data[self.pos..])
    }
    fn consume(&mut self, amt: usize) {
        self.pos = (self.pos + amt).min(self.data.len());
    }
}

/// What the MTL loader callback found.
#[derive(Default)]
struct MtlState {
    /// Each library read, with the number of materials it held, in order.
    libs: Vec<(PathBuf, usize)>,
    /// The first MTL parse error.
    error: Option<Error>,
    warnings: Vec<String>,
    /// The warnings that are a missing or unreadable MTL library.
    missing: Vec<String>,
}

/// Plain-words description of a `tobj` error.
fn describe(e: &tobj::LoadError) -> String {
    use tobj::LoadError::*;
    match e {
        PositionParseError => "malformed vertex position (a `v` line needs 3 numbers, optionally w or r g b)".into(),
        ScalingByZeroError => "vertex with w = 0".into(),
        ColorParseError => "malformed colour (a colour needs 3 numbers)".into(),
        NormalParseError => "malformed normal (a `vn` line needs 3 numbers)".into(),
        TexcoordParseError => "malformed texture coordinate (a `vt` line needs 2 or 3 numbers)".into(),
        FaceParseError => "malformed face (an `f` line needs vertex indices v, v/vt, v//vn or v/vt/vn, not 0)".into(),
        MaterialParseError => "malformed material statement".into(),
        InvalidObjectName => "missing name (`o`, `g` or `newmtl` with no name)".into(),
        InvalidPolygon => "face with no vertices".into(),
        other => other.to_string(),
    }
}

/// Load `path`. With `with_materials` false the MTL files are not read (the
/// scene file overrides the material) and every triangle gets material 0.
pub(crate) fn load(path: &Path, with_materials: bool) -> Result<MeshData> {
    let bytes = super::input::read(path).map_err(|e| Error::io(path, e))?;
    let text = String::from_utf8_lossy(&bytes);
    let dir = path.parent().unwrap_or(Path::new("")).to_path_buf();
    let state = RefCell::new(MtlState::default());
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ignore_points: true,
        ignore_lines: true,
    };
    // tobj's index arithmetic overflows (a panic in debug builds) on indices
    // far out of range, so those are found before it sees them.
    if let Some((line, msg)) = first_bad_face_index(&text, true) {
        return Err(Error::parse(path, Some(line), msg));
    }
    let mut reader = LineReader::new(text.as_bytes());
    let result = tobj::load_obj_buf(&mut reader, &opts, |lib| {
        if !with_materials {
            return Ok(Default::default());
        }
        let mut st = state.borrow_mut();
        let mtl_path = dir.join(lib);
        let bytes = match super::input::read(&mtl_path) {
            Ok(b) => b,
            Err(e) => {
                let problem = format!(
                    "{}: material library {} could not be read ({e})",
                    path.display(),
                    mtl_path.display()
                );
                st.warnings
                    .push(format!("{problem}; its materials get the default grey"));
                st.missing.push(problem);
                return Err(tobj::LoadError::OpenFileFailed);
            }
        };
        let text = String::from_utf8_lossy(&bytes);
        if let Some((line, msg)) = check_mtl_colours(&text) {
            if st.error.is_none() {
                st.error = Some(Error::parse(&mtl_path, Some(line), msg));
            }
            return Err(tobj::LoadError::MaterialParseError);
        }
        let mut r = LineReader::new(text.as_bytes());
        match tobj::load_mtl_buf(&mut r) {
            Ok(m) => {
                st.libs.push((mtl_path, m.0.len()));
                Ok(m)
            }
            Err(e) => {
                if st.error.is_none() {
                    st.error = Some(Error::parse(&mtl_path, Some(r.line()), describe(&e)));
                }
                Err(e)
            }
        }
    });
    let read_line = reader.line();
    let mut st = state.into_inner();
    if let Some(e) = st.error.take() {
        return Err(e);
    }
    let (models, materials) = match result {
        Ok(r) => r,
        Err(e) => return Err(obj_error(path, &text, &e, read_line)),
    };
    let materials = materials.unwrap_or_default();
    let mut data = MeshData {
        warnings: std::mem::take(&mut st.warnings),
        missing_assets: std::mem::take(&mut st.missing),
        ..MeshData::default()
    };

    // Convert the materials, each with the MTL file it came from.
    let mut lib_of = Vec::with_capacity(materials.len());
    for (p, n) in &st.libs {
        lib_of.extend(std::iter::repeat_n(p.clone(), *n));
    }
    let mut cache: HashMap<PathBuf, Option<TextureId>> = HashMap::new();
    for (i, m) in materials.iter().enumerate() {
        let mtl = lib_of.get(i).cloned().unwrap_or_else(|| path.to_path_buf());
        let mat = convert_material(
            m,
            &mtl,
            &mut data.textures,
            &mut cache,
            &mut data.warnings,
            &mut data.missing_assets,
        )?;
        data.materials.push(mat);
    }
    if with_materials {
        warn_unknown_usemtl(path, &text, &materials, &mut data.warnings);
    }

    // Append the models' vertices and triangles.
    let mut default_id = None;
    for model in &models {
        let m = &model.mesh;
        let base = data.positions.len();
        let nv = m.positions.len() / 3;
        for v in 0..nv {
            data.positions.push(Vec3::new(
                m.positions[3 * v],
                m.positions[3 * v + 1],
                m.positions[3 * v + 2],
            ));
            let n = m
                .normals
                .get(3 * v..3 * v + 3)
                .map_or(Vec3::ZERO, |n| Vec3::new(n[0], n[1], n[2]));
            data.normals.push(n);
            let uv = m
                .texcoords
                .get(2 * v..2 * v + 2)
                .map_or(Vec2::ZERO, |t| Vec2::new(t[0], t[1]));
            data.uvs.push(uv);
        }
        let mat = match m.material_id {
            Some(id) if id < data.materials.len() && with_materials => id as u32,
            _ if !with_materials => 0,
            _ => *default_id.get_or_insert_with(|| {
                data.materials.push(Material::default());
                data.materials.len() as u32 - 1
            }),
        };
        for t in m.indices.chunks_exact(3) {
            let tri = [t[0] as usize + base, t[1] as usize + base, t[2] as usize + base];
            if tri.iter().any(|&i| i >= data.positions.len()) {
                return Err(Error::parse(path, None, "face index out of range"));
            }
            data.indices.push(tri.map(|i| i as u32));
            data.material.push(mat);
        }
    }

    // Non-finite positions are an error that names the `v` line.
    if let Some(k) = data.positions.iter().position(|p| !p.is_finite()) {
        let (line, which) = first_bad_vertex_line(&text).map_or((None, format!("a vertex ({k})")), |(l, n)| {
            (Some(l), format!("vertex {n}"))
        });
        return Err(Error::parse(
            path,
            line,
            format!("{which} has a coordinate that is NaN or infinite"),
        ));
    }
    Ok(data)
}

/// An MTL material as a scene material; textures are loaded into `textures`.
fn convert_material(
    m: &tobj::Material,
    mtl: &Path,
    textures: &mut Vec<Texture>,
    cache: &mut HashMap<PathBuf, Option<TextureId>>,
    warnings: &mut Vec<String>,
    missing: &mut Vec<String>,
) -> Result<Material> {
    let rgb = |c: [f32; 3]| Vec3::from(c);
    let emission = match m.emissive {
        Some(c) => rgb(c),
        None => match m.unknown_param.get("Ke") {
            Some(s) => parse3(s).ok_or_else(|| {
                Error::parse(
                    mtl,
                    None,
                    format!("material `{}`: malformed `Ke {s}` (needs 3 numbers)", m.name),
                )
            })?,
            None => Vec3::ZERO,
        },
    };
    let mut diffuse_texture = None;
    if let Some(name) = &m.diffuse_texture {
        let dir = mtl.parent().unwrap_or(Path::new(""));
        let found = match texture::resolve(dir, name) {
            Resolved::Found(p) => Some(p),
            Resolved::Substitute(p) => {
                warnings.push(format!(
                    "{}: material `{}`: texture {} not found, using {} instead",
                    mtl.display(),
                    m.name,
                    dir.join(name).display(),
                    p.display()
                ));
                Some(p)
            }
            Resolved::Missing(p) => {
                let problem = format!(
                    "{}: material `{}`: texture {} not found",
                    mtl.display(),
                    m.name,
                    p.display()
                );
                warnings.push(format!("{problem}, using the plain Kd"));
                missing.push(problem);
                None
            }
        };
        if let Some(p) = found {
            diffuse_texture = match cache.get(&p) {
                Some(id) => *id,
                None => {
                    let id = match texture::load(&p) {
                        Ok(t) => {
                            textures.push(t);
                            Some(TextureId(textures.len() as u32 - 1))
                        }
                        Err(e) => {
                            let problem = format!(
                                "{}: material `{}`: texture {} could not be read ({e})",
                                mtl.display(),
                                m.name,
                                p.display()
                            );
                            warnings.push(format!("{problem}, using the plain Kd"));
                            missing.push(problem);
                            None
                        }
                    };
                    cache.insert(p, id);
                    id
                }
            };
        }
    }
    let default_kd = if diffuse_texture.is_some() {
        Vec3::ONE
    } else {
        Material::default().diffuse
    };
    let mat = Material {
        name: m.name.clone(),
        diffuse: m.diffuse.map_or(default_kd, rgb),
        diffuse_texture,
        specular: m.specular.map_or(Vec3::ZERO, rgb),
        exponent: m.shininess.unwrap_or(0.0),
        emission,
        two_sided: false,
        ..Material::default()
    };
    let values = [mat.diffuse, mat.specular, mat.emission, Vec3::splat(mat.exponent)];
    if values.iter().any(|v| !v.is_finite() || v.min_element() < 0.0) {
        return Err(Error::parse(
            mtl,
            None,
            format!(
                "material `{}`: Kd, Ks, Ns and Ke must be finite and not negative",
                m.name
            ),
        ));
    }
    Ok(mat)
}

/// Three whitespace-separated numbers.
fn parse3(s: &str) -> Option<Vec3> {
    let v: Vec<f32> = s
        .split_whitespace()
        .map(str::parse)
        .collect::<std::result::Result<_, _>>()
        .ok()?;
    (v.len() == 3).then(|| Vec3::new(v[0], v[1], v[2]))
}

/// Warn once for each `usemtl` name that no MTL file defined.
fn warn_unknown_usemtl(path: &Path, text: &str, materials: &[tobj::Material], warnings: &mut Vec<String>) {
    let known: HashSet<&str> = materials.iter().map(|m| m.name.as_str()).collect();
    let mut told = HashSet::new();
    for (i, line) in text.lines().enumerate() {
        let t = line.trim();
        if let Some(name) = t.strip_prefix("usemtl ").map(str::trim) {
            if !known.contains(name) && told.insert(name.to_string()) {
                warnings.push(format!(
                    "{}:{}: material `{name}` is not defined in any MTL file; using the default grey",
                    path.display(),
                    i + 1
                ));
            }
        }
    }
}

/// A `tobj` error on the OBJ file as [`Error::Parse`], with the line found.
fn obj_error(path: &Path, text: &str, e: &tobj::LoadError, read_line: usize) -> Error {
    use tobj::LoadError::*;
    match e {
        FaceVertexOutOfBounds | FaceTexCoordOutOfBounds | FaceNormalOutOfBounds | FaceColorOutOfBounds => {
            match first_bad_face_index(text, false) {
                Some((line, msg)) => Error::parse(path, Some(line), msg),
                None => Error::parse(path, None, describe(e)),
            }
        }
        InvalidPolygon => {
            let line = text.lines().position(|l| l.trim() == "f").map(|i| i + 1);
            Error::parse(path, line, describe(e))
        }
        _ => Error::parse(path, Some(read_line), describe(e)),
    }
}

/// The first `f` line with an index out of range (or 0), and what is wrong
/// with it. With `ahead`, positive indices may refer to anything in the file;
/// without, only to what precedes the face (tobj's rule within a group).
fn first_bad_face_index(text: &str, ahead: bool) -> Option<(usize, String)> {
    const KINDS: [(&str, &str, &str); 3] = [
        ("v", "vertex", "vertices"),
        ("vt", "texture coordinate", "texture coordinates"),
        ("vn", "normal", "normals"),
    ];
    let kind_of = |line: &str| {
        KINDS
            .iter()
            .position(|(s, _, _)| line.split_whitespace().next() == Some(*s))
    };
    let mut totals = [0i64; 3];
    for line in text.lines() {
        if let Some(k) = kind_of(line) {
            totals[k] += 1;
        }
    }
    let mut so_far = [0i64; 3];
    for (i, line) in text.lines().enumerate() {
        if let Some(k) = kind_of(line) {
            so_far[k] += 1;
            continue;
        }
        let mut words = line.split_whitespace();
        if words.next() != Some("f") {
            continue;
        }
        for w in words {
            for (k, part) in w.split('/').enumerate().take(3) {
                let Ok(idx) = part.parse::<i64>() else { continue };
                let limit = if ahead { totals[k] } else { so_far[k] };
                let (_, name, names) = KINDS[k];
                let msg = if idx == 0 {
                    format!("face refers to {name} 0 (OBJ indices start at 1, or count back from -1)")
                } else if idx > 0 && idx > limit {
                    format!("face refers to {name} {idx}, but there are only {limit} {names}")
                } else if idx < 0 && so_far[k] + idx < 0 {
                    format!("face refers to {name} {idx}, but only {} {names} precede it", so_far[k])
                } else {
                    continue;
                };
                return Some((i + 1, msg));
            }
        }
    }
    None
}

/// The first colour statement (`Ka`, `Kd`, `Ks`, `Ke`) without 3 numbers:
/// tobj panics on those instead of returning an error.
fn check_mtl_colours(text: &str) -> Option<(usize, String)> {
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        let Some(key @ ("Ka" | "Kd" | "Ks" | "Ke")) = words.next() else {
            continue;
        };
        let numbers = words.take(3).take_while(|w| w.parse::<f32>().is_ok()).count();
        if numbers < 3 {
            return Some((i + 1, format!("`{key}` needs 3 numbers")));
        }
    }
    None
}

/// The first `v` line with a NaN or infinite number: (line, 1-based vertex number).
fn first_bad_vertex_line(text: &str) -> Option<(usize, usize)> {
    let mut n = 0;
    for (i, line) in text.lines().enumerate() {
        let mut words = line.split_whitespace();
        if words.next() != Some("v") {
            continue;
        }
        n += 1;
        if words.take(3).any(|w| w.parse::<f32>().is_ok_and(|x| !x.is_finite())) {
            return Some((i + 1, n));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn line_reader_counts_lines_handed_out() {
        let mut r = LineReader::new(b"a\nb\nc");
        let mut s = String::new();
        r.read_line(&mut s).unwrap();
        assert_eq!(r.line(), 1);
        r.read_line(&mut s).unwrap();
        assert_eq!(r.line(), 2);
        r.read_line(&mut s).unwrap();
        assert_eq!(r.line(), 3);
    }

    #[test]
    fn bad_face_index_is_found() {
        let text = "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n";
        let (line, msg) = first_bad_face_index(text, true).unwrap();
        assert_eq!(line, 5);
        assert!(msg.contains("vertex 4"), "{msg}");
        assert!(first_bad_face_index("v 0 0 0\nv 1 0 0\nv 0 1 0\nf -3 -2 -1\n", true).is_none());
        assert_eq!(first_bad_face_index("v 0 0 0\nf -2 1 1\n", true).map(|x| x.0), Some(2));
        assert_eq!(first_bad_face_index("f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n", true), None);
        assert_eq!(
            first_bad_face_index("f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n", false).map(|x| x.0),
            Some(1)
        );
        assert!(first_bad_face_index("v 0 0 0\nf 1 1 0\n", true)
            .unwrap()
            .1
            .contains("vertex 0"));
    }
}
