//! The TOML scene file as serde types (every table `deny_unknown_fields`),
//! and the translation of `toml` errors into [`Error::Parse`] with a line
//! number and the table the offending key is in.
//!
//! The format itself is documented in the parent module ([`super`]) and in
//! `docs/scene-format.md`; the structs here follow it key for key.

use crate::error::Error;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use serde::Deserialize;
use std::fmt;
use std::path::Path;
use toml::Spanned;

/// The whole file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SceneFile {
    /// Format version; only 1 exists.
    pub version: Option<Spanned<i64>>,
    /// `base = "scene.pbrt"`: a whole scene (pbrt-v4 or glTF) the file starts from.
    pub base: Option<Spanned<String>>,
    /// `[camera]`; required without `base`, else it overrides the base's camera.
    pub camera: Option<CameraDesc>,
    /// `[film]`.
    pub film: Option<FilmDesc>,
    /// `[[mesh]]`.
    #[serde(default, rename = "mesh")]
    pub meshes: Vec<Spanned<MeshDesc>>,
    /// `[[light]]`.
    #[serde(default, rename = "light")]
    pub lights: Vec<Spanned<LightDesc>>,
    /// `[render]`.
    pub render: Option<RenderDesc>,
    /// `[[socket]]`.
    #[serde(default, rename = "socket")]
    pub sockets: Vec<Spanned<SocketDesc>>,
}

/// One `[[socket]]`: a named box and its variants.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct SocketDesc {
    pub name: Spanned<String>,
    pub min: Spanned<[f32; 3]>,
    pub max: Spanned<[f32; 3]>,
    /// `tolerance`: the absolute tolerance of the inside tests (default 1e-4 × the box diagonal).
    pub tolerance: Option<Spanned<f32>>,
    /// `take_static = "name"`: the static triangles wholly inside the box become this variant.
    pub take_static: Option<Spanned<String>>,
    /// `[[socket.variant]]`.
    #[serde(default, rename = "variant")]
    pub variants: Vec<Spanned<VariantDesc>>,
}

/// One `[[socket.variant]]`: a name and its meshes.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct VariantDesc {
    pub name: Spanned<String>,
    /// `[[socket.variant.mesh]]`, with the keys of `[[mesh]]`.
    #[serde(default, rename = "mesh")]
    pub meshes: Vec<Spanned<MeshDesc>>,
}

/// `[camera]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct CameraDesc {
    pub position: Spanned<[f32; 3]>,
    pub look_at: Spanned<[f32; 3]>,
    pub up: Option<Spanned<[f32; 3]>>,
    pub fov_y: Spanned<f32>,
    pub aperture_radius: Option<Spanned<f32>>,
    pub focus_distance: Option<Spanned<f32>>,
}

/// `[film]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct FilmDesc {
    pub width: Spanned<i64>,
    pub height: Spanned<i64>,
}

/// One `[[mesh]]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MeshDesc {
    pub file: Spanned<String>,
    pub transform: Option<Spanned<TransformDesc>>,
    pub material: Option<Spanned<MaterialDesc>>,
}

/// A mesh's `transform` table.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct TransformDesc {
    pub translate: Option<[f32; 3]>,
    pub rotate: Option<RotateDesc>,
    pub scale: Option<Rgb>,
    pub matrix: Option<Vec<f32>>,
}

/// `rotate = { axis = [..], degrees = .. }`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RotateDesc {
    pub axis: [f32; 3],
    pub degrees: f32,
}

/// A mesh's `material` override.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct MaterialDesc {
    pub kd: Option<Rgb>,
    pub ks: Option<Rgb>,
    pub ns: Option<f32>,
    pub ke: Option<Rgb>,
    pub two_sided: Option<bool>,
}

/// One `[[light]]`; which keys a type needs is checked after parsing.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct LightDesc {
    #[serde(rename = "type")]
    pub kind: Spanned<String>,
    pub position: Option<[f32; 3]>,
    pub look_at: Option<[f32; 3]>,
    pub direction: Option<[f32; 3]>,
    pub intensity: Option<Rgb>,
    pub irradiance: Option<Rgb>,
    pub scale: Option<f32>,
    pub cone_angle: Option<f32>,
    pub falloff_start: Option<f32>,
}

/// `[render]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct RenderDesc {
    pub method: Option<String>,
    pub spp: Option<u32>,
    pub indirect: Option<u32>,
    pub error: Option<f32>,
    pub max_cut: Option<u32>,
    pub seed: Option<u64>,
}

/// Three numbers, or one number meaning all three (`kd = 0.5`, `scale = 2`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Rgb(pub [f32; 3]);

impl<'de> Deserialize<'de> for Rgb {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl<'de> Visitor<'de> for V {
            type Value = Rgb;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a number or an array of 3 numbers")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Rgb, E> {
                Ok(Rgb([v as f32; 3]))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Rgb, E> {
                Ok(Rgb([v as f32; 3]))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Rgb, E> {
                Ok(Rgb([v as f32; 3]))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Rgb, A::Error> {
                let mut out = [0.0f32; 3];
                for (i, o) in out.iter_mut().enumerate() {
                    *o = seq.next_element()?.ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                if seq.next_element::<f32>()?.is_some() {
                    return Err(de::Error::invalid_length(4, &self));
                }
                Ok(Rgb(out))
            }
        }
        d.deserialize_any(V)
    }
}

/// 1-based line of byte offset `offset` in `src`.
pub(crate) fn line_of(src: &str, offset: usize) -> usize {
    let end = offset.min(src.len());
    src.as_bytes()[..end].iter().filter(|&&b| b == b'\n').count() + 1
}

/// The table header (`[camera]`, `[[mesh]]`) in force at 1-based line `line`,
/// or `top level`.
fn section_at(src: &str, line: usize) -> String {
    let mut section = "the top level".to_string();
    for l in src.lines().take(line) {
        let t = l.split('#').next().unwrap_or("").trim();
        if t.starts_with('[') && t.ends_with(']') {
            let inner = t.trim_matches(|c| c == '[' || c == ']').trim();
            let ok = inner
                .chars()
                .next()
                .is_some_and(|c| c.is_ascii_alphabetic() || c == '_' || c == '"')
                && inner.chars().all(|c| c.is_ascii_alphanumeric() || "_-.\" ".contains(c));
            if ok {
                section = t.to_string();
            }
        }
    }
    section
}

/// The inline tables (`transform = { rotate = {`) open at byte `offset` on its line.
fn inline_path(src: &str, offset: usize) -> Vec<String> {
    let offset = offset.min(src.len());
    let start = src[..offset].rfind('\n').map_or(0, |i| i + 1);
    let mut stack: Vec<String> = Vec::new();
    let prefix = &src[start..offset];
    for (i, c) in prefix.char_indices() {
        match c {
            '{' => {
                let before = prefix[..i].trim_end().trim_end_matches('=').trim_end();
                let key = before
                    .rsplit(|c: char| !(c.is_ascii_alphanumeric() || c == '_' || c == '-'))
                    .next();
                stack.push(key.unwrap_or("").to_string());
            }
            '}' => {
                stack.pop();
            }
            _ => {}
        }
    }
    stack.into_iter().filter(|k| !k.is_empty()).collect()
}

/// "in [camera]" or "in [[mesh]] transform.rotate" for byte `offset`.
pub(crate) fn where_at(src: &str, offset: usize) -> String {
    let section = section_at(src, line_of(src, offset));
    let path = inline_path(src, offset);
    if path.is_empty() {
        format!("in {section}")
    } else {
        format!("in {section} {}", path.join("."))
    }
}

/// A `toml` deserialisation error as [`Error::Parse`]: the file, the line from
/// the error's span, and the message with serde's "field" wording turned into
/// the scene format's "key" and the table named.
pub(crate) fn toml_error(path: &Path, src: &str, e: &toml::de::Error) -> Error {
    let span = e.span();
    let line = span.as_ref().map(|s| line_of(src, s.start));
    let msg = e.message().trim().to_string();
    let at = span.as_ref().map(|s| where_at(src, s.start)).unwrap_or_default();
    let msg = if let Some(rest) = msg.strip_prefix("unknown field `") {
        let (key, tail) = rest.split_once('`').unwrap_or((rest, ""));
        let expected = tail.trim_start_matches(',').trim();
        let expected = expected.strip_prefix("expected ").unwrap_or(expected);
        if expected.is_empty() || expected.starts_with("there are no fields") {
            format!("unknown key `{key}` {at}")
        } else {
            format!("unknown key `{key}` {at} (expected {expected})")
        }
    } else if let Some(rest) = msg.strip_prefix("missing field `") {
        let key = rest.split('`').next().unwrap_or(rest);
        match key {
            "camera" => "missing table [camera]".to_string(),
            _ => format!("missing key `{key}` {at}"),
        }
    } else if at.is_empty() || msg.contains('\n') {
        msg
    } else {
        format!("{msg} ({at})")
    };
    Error::parse(path, line, msg)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rgb_takes_a_number_or_three() {
        #[derive(Deserialize)]
        struct T {
            a: Rgb,
            b: Rgb,
        }
        let t: T = toml::from_str("a = 2\nb = [1, 0.5, 0.25]").unwrap();
        assert_eq!(t.a, Rgb([2.0; 3]));
        assert_eq!(t.b, Rgb([1.0, 0.5, 0.25]));
        assert!(toml::from_str::<T>("a = [1, 2]\nb = 1").is_err());
        assert!(toml::from_str::<T>("a = [1, 2, 3, 4]\nb = 1").is_err());
    }

    #[test]
    fn sections_and_inline_paths_are_found() {
        let src = "a = 1\n[camera]\nx = 2\n[[mesh]]\ntransform = { rotate = { axi = 1 } }\n";
        assert_eq!(section_at(src, 1), "the top level");
        assert_eq!(section_at(src, 3), "[camera]");
        let off = src.find("axi").unwrap();
        assert_eq!(where_at(src, off), "in [[mesh]] transform.rotate");
        assert_eq!(line_of(src, off), 5);
    }
}
