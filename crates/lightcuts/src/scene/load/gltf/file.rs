//! Reading the file: the `.gltf` JSON or the `.glb` container, the version
//! check, the spec validation and the buffers (`.bin` files beside it and
//! `data:` URIs), with messages that name the file and the problem.

use super::*;

/// Read and parse the file (JSON or GLB), checking the container and the version.
pub(super) fn open(path: &Path) -> Result<::gltf::Gltf> {
    let bytes = super::super::input::read(path).map_err(|e| Error::io(path, e))?;
    let glb = bytes.starts_with(b"glTF");
    let json: &[u8] = if glb { glb_json_chunk(path, &bytes)? } else { &bytes };
    match ::gltf::Gltf::from_slice_without_validation(&bytes).and_then(validate) {
        Ok(doc) => {
            let asset = &doc.as_json().asset;
            check_version(path, &asset.version, asset.min_version.as_deref())?;
            Ok(doc)
        }
        Err(e) => {
            // A glTF 1.0 file does not parse as 2.0: say it is the version.
            if let Ok(v) = ::gltf::json::deserialize::from_slice::<::gltf::json::Value>(json) {
                if let Some(version) = v.pointer("/asset/version").and_then(|x| x.as_str()) {
                    check_version(path, version, None)?;
                }
            }
            Err(describe(path, glb, e))
        }
    }
}

/// The `gltf` crate's validation, less two rules this loader does not need:
/// `POSITION` accessors must have `min`/`max`, and primitives must have
/// `POSITION` (one without is skipped with a warning).
pub(super) fn validate(doc: ::gltf::Gltf) -> std::result::Result<::gltf::Gltf, ::gltf::Error> {
    use ::gltf::json::validation::{Error as V, Validate};
    let root = doc.as_json();
    // The crate's POSITION check indexes the accessors unchecked: check the index first.
    for (m, mesh) in root.meshes.iter().enumerate() {
        for (p, prim) in mesh.primitives.iter().enumerate() {
            for (sem, acc) in &prim.attributes {
                if acc.value() >= root.accessors.len() {
                    let at = ::gltf::json::Path::new()
                        .field("meshes")
                        .index(m)
                        .field("primitives")
                        .index(p)
                        .field("attributes")
                        .key(&match sem {
                            ::gltf::json::validation::Checked::Valid(s) => s.to_string(),
                            ::gltf::json::validation::Checked::Invalid => "?".into(),
                        });
                    return Err(::gltf::Error::Validation(vec![(at, V::IndexOutOfBounds)]));
                }
            }
        }
    }
    let mut errors = Vec::new();
    root.validate(root, ::gltf::json::Path::new, &mut |at, e| {
        let s = at().as_str().to_string();
        let lenient = matches!(e, V::Missing)
            && (s.ends_with("[\"POSITION\"].min")
                || s.ends_with("[\"POSITION\"].max")
                || s.ends_with("[\"POSITION\"]"));
        if !lenient {
            errors.push((at(), e));
        }
    });
    if errors.is_empty() {
        Ok(doc)
    } else {
        Err(::gltf::Error::Validation(errors))
    }
}

/// The JSON chunk of a GLB file, after checking its header (so that the
/// `gltf` crate's parser only sees a well-formed container).
pub(super) fn glb_json_chunk<'a>(path: &Path, b: &'a [u8]) -> Result<&'a [u8]> {
    let bad = |msg: String| Error::parse(path, None, format!("invalid GLB file: {msg}"));
    let u32_at = |at: usize| {
        b.get(at..at + 4)
            .map(|s| u32::from_le_bytes([s[0], s[1], s[2], s[3]]) as usize)
    };
    let (Some(version), Some(length), Some(json_len)) = (u32_at(4), u32_at(8), u32_at(12)) else {
        return Err(bad(format!("{} bytes is too short for a GLB header", b.len())));
    };
    if version != 2 {
        return Err(bad(format!(
            "unsupported GLB container version {version} (only glTF 2.0 is supported)"
        )));
    }
    if length > b.len() {
        return Err(bad(format!(
            "the header says {length} bytes but the file has {} (truncated?)",
            b.len()
        )));
    }
    if b.get(16..20) != Some(b"JSON".as_slice()) {
        return Err(bad("the first chunk is not JSON".into()));
    }
    match 20usize.checked_add(json_len) {
        Some(end) if end <= length && length >= 20 => Ok(&b[20..end]),
        _ => Err(bad(format!(
            "the JSON chunk ({json_len} bytes) runs past the end of the file ({length} bytes)"
        ))),
    }
}

/// Only glTF 2.x is read.
pub(super) fn check_version(path: &Path, version: &str, min_version: Option<&str>) -> Result<()> {
    let major_minor = |v: &str| {
        let mut it = v.split('.').map(|p| p.trim().parse::<u32>().ok());
        (it.next().flatten(), it.next().flatten())
    };
    let unsupported = |v: &str| {
        Error::parse(
            path,
            None,
            format!("unsupported glTF version {v} (only 2.0 is supported)"),
        )
    };
    if major_minor(version).0 != Some(2) {
        return Err(unsupported(version));
    }
    if let Some(min) = min_version {
        match major_minor(min) {
            (Some(2), Some(0)) | (Some(2), None) => {}
            _ => return Err(unsupported(&format!("{version} (minVersion {min})"))),
        }
    }
    Ok(())
}

/// A `gltf` crate error as ours.
pub(super) fn describe(path: &Path, glb: bool, e: ::gltf::Error) -> Error {
    match e {
        ::gltf::Error::Io(e) => Error::io(path, e),
        ::gltf::Error::Deserialize(e) => {
            let what = if glb { "the GLB's JSON chunk" } else { "the JSON" };
            Error::parse(path, None, format!("invalid glTF: {what}: {e}"))
        }
        ::gltf::Error::Validation(errors) => {
            let list: Vec<String> = errors
                .iter()
                .take(3)
                .map(|(p, e)| {
                    let p = p.as_str();
                    if p.starts_with("extensionsRequired") {
                        format!("{p}: a required extension this loader does not support")
                    } else {
                        format!("{p}: {e}")
                    }
                })
                .collect();
            let more = errors.len().saturating_sub(3);
            let tail = if more > 0 {
                format!(" (and {more} more)")
            } else {
                String::new()
            };
            Error::parse(path, None, format!("invalid glTF: {}{tail}", list.join("; ")))
        }
        ::gltf::Error::Binary(e) => Error::parse(path, None, format!("invalid GLB file: {e}")),
        // Variants that only other features of the crate add (feature unification).
        #[allow(unreachable_patterns)]
        e => Error::parse(path, None, format!("invalid glTF: {e}")),
    }
}

/// Why a URI could not be read.
pub(super) enum UriError {
    /// A file that could not be read.
    Io(PathBuf, std::io::Error),
    /// A malformed or unsupported URI.
    Bad(String),
}

/// The bytes a URI names: a `data:` URI or a file relative to `dir` (percent-decoded).
pub(super) fn read_uri(dir: &Path, uri: &str) -> std::result::Result<Vec<u8>, UriError> {
    if let Some(rest) = uri.strip_prefix("data:") {
        let Some((header, payload)) = rest.split_once(',') else {
            return Err(UriError::Bad("a data: URI without a comma".into()));
        };
        return if header.ends_with(";base64") {
            let engine = base64::engine::GeneralPurpose::new(
                &base64::alphabet::STANDARD,
                base64::engine::GeneralPurposeConfig::new()
                    .with_decode_padding_mode(base64::engine::DecodePaddingMode::Indifferent),
            );
            let clean: String = payload.chars().filter(|c| !c.is_ascii_whitespace()).collect();
            engine
                .decode(clean.as_bytes())
                .map_err(|e| UriError::Bad(format!("bad base64 in a data: URI: {e}")))
        } else {
            Ok(percent_decode(payload))
        };
    }
    let file = uri.strip_prefix("file://").unwrap_or(uri);
    if file.contains("://") {
        return Err(UriError::Bad(format!(
            "`{uri}`: only relative file paths and data: URIs are supported"
        )));
    }
    let decoded = String::from_utf8_lossy(&percent_decode(file)).into_owned();
    if !stays_inside(Path::new(&decoded)) {
        return Err(UriError::Bad(format!(
            "`{uri}` points outside the glTF file's folder; buffers and images must lie in it or below it"
        )));
    }
    let p = dir.join(decoded);
    super::super::input::read(&p).map_err(|e| UriError::Io(p, e))
}

/// Whether relative path `p` stays in its base folder: not absolute, and no
/// `..` that climbs above the start. (A glTF file names its buffers and images
/// relative to itself; one from elsewhere must not make the loader read any
/// file of the machine, e.g. `../../etc/passwd`. Symbolic links inside the
/// folder are followed: the folder's owner put them there.)
pub(super) fn stays_inside(p: &Path) -> bool {
    use std::path::Component;
    let mut depth = 0usize;
    for c in p.components() {
        match c {
            Component::Normal(_) => depth += 1,
            Component::CurDir => {}
            Component::ParentDir => match depth.checked_sub(1) {
                Some(d) => depth = d,
                None => return false,
            },
            Component::RootDir | Component::Prefix(_) => return false,
        }
    }
    true
}

/// Decode `%XX` escapes (invalid escapes are kept as written).
pub(super) fn percent_decode(s: &str) -> Vec<u8> {
    let b = s.as_bytes();
    let hex = |c: u8| (c as char).to_digit(16).map(|d| d as u8);
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        if b[i] == b'%' && i + 2 < b.len() {
            if let (Some(h), Some(l)) = (hex(b[i + 1]), hex(b[i + 2])) {
                out.push(h * 16 + l);
                i += 3;
                continue;
            }
        }
        out.push(b[i]);
        i += 1;
    }
    out
}

/// Every buffer's bytes (exactly `byteLength` of them).
pub(super) fn load_buffers(path: &Path, doc: &::gltf::Gltf, blob: Option<Vec<u8>>) -> Result<Vec<Vec<u8>>> {
    let dir = path.parent().unwrap_or(Path::new(""));
    let mut out = Vec::new();
    for b in doc.buffers() {
        let i = b.index();
        let (mut data, name) = match b.source() {
            ::gltf::buffer::Source::Bin => {
                let data = blob.clone().ok_or_else(|| {
                    Error::parse(
                        path,
                        None,
                        format!("buffer {i} has no uri and the file has no GLB binary chunk"),
                    )
                })?;
                (data, "the GLB binary chunk".to_string())
            }
            ::gltf::buffer::Source::Uri(uri) => {
                let shown = if uri.starts_with("data:") {
                    "a data: URI".to_string()
                } else {
                    format!("`{uri}`")
                };
                let data = read_uri(dir, uri).map_err(|e| match e {
                    UriError::Io(file, e) => Error::io(
                        file,
                        std::io::Error::new(e.kind(), format!("buffer {i} (uri `{uri}`) of {}: {e}", path.display())),
                    ),
                    UriError::Bad(msg) => Error::parse(path, None, format!("buffer {i}: {msg}")),
                })?;
                (data, shown)
            }
        };
        if data.len() < b.length() {
            return Err(Error::parse(
                path,
                None,
                format!(
                    "buffer {i} ({name}) holds {} bytes, fewer than its byteLength {} (truncated?)",
                    data.len(),
                    b.length()
                ),
            ));
        }
        data.truncate(b.length());
        out.push(data);
    }
    Ok(out)
}
