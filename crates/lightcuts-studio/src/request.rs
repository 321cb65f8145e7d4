//! The API's request bodies and their checks: every socket, variant and
//! material is named (never a file path) and must exist in the scene; every
//! number must be finite and in range. A failed check is a [`BadRequest`]
//! (HTTP 4xx with a JSON error).

use lightcuts::math::Vec3;
use lightcuts::scene::Camera;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// A request the client got wrong: HTTP status and message.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct BadRequest {
    /// The HTTP status (400, 404, 409, 413, 422, ...).
    pub status: u16,
    /// What was wrong, for a person.
    pub message: String,
}

impl BadRequest {
    /// A 400 with `message`.
    pub fn new(message: impl Into<String>) -> BadRequest {
        BadRequest {
            status: 400,
            message: message.into(),
        }
    }
    /// A 422: well-formed JSON whose values the scene does not have or allow.
    pub fn unprocessable(message: impl Into<String>) -> BadRequest {
        BadRequest {
            status: 422,
            message: message.into(),
        }
    }
}

/// Preview only, or preview then final.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Quality {
    /// The quick pass only (hybrid at a reduced size).
    Preview,
    /// The quick pass, then the final image (pmdlc when the cache fits, else hybrid).
    #[default]
    Final,
}

/// A camera as the page sends it: position, target, up and vertical field of view.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraSpec {
    /// Eye position.
    pub position: [f32; 3],
    /// The point looked at.
    pub look_at: [f32; 3],
    /// Up vector (default: the scene camera's).
    #[serde(default)]
    pub up: Option<[f32; 3]>,
    /// Field of view in degrees, 1 to 170.
    pub fov: f32,
}

impl CameraSpec {
    /// The spec of `camera`.
    pub fn of(camera: &Camera) -> CameraSpec {
        CameraSpec {
            position: camera.position.to_array(),
            look_at: camera.look_at.to_array(),
            up: Some(camera.up.to_array()),
            fov: camera.fov_y_deg,
        }
    }

    /// The scene camera `base` moved to this spec, after checking it.
    pub fn apply(&self, base: &Camera) -> Result<Camera, BadRequest> {
        let finite = |v: &[f32; 3]| v.iter().all(|c| c.is_finite() && c.abs() < 1e7);
        if !finite(&self.position) || !finite(&self.look_at) || !self.up.as_ref().is_none_or(finite) {
            return Err(BadRequest::unprocessable(
                "camera: coordinates must be finite numbers below 1e7",
            ));
        }
        if !(self.fov.is_finite() && (1.0..=170.0).contains(&self.fov)) {
            return Err(BadRequest::unprocessable("camera: fov must be within [1, 170] degrees"));
        }
        let position = Vec3::from_array(self.position);
        let look_at = Vec3::from_array(self.look_at);
        let up = self.up.map(Vec3::from_array).unwrap_or(base.up);
        let forward = look_at - position;
        if forward.length() < 1e-6 {
            return Err(BadRequest::unprocessable("camera: position and look_at must differ"));
        }
        if forward.normalize().cross(up.normalize_or_zero()).length() < 1e-4 {
            return Err(BadRequest::unprocessable(
                "camera: up must not be parallel to the view direction",
            ));
        }
        let mut c = *base;
        c.position = position;
        c.look_at = look_at;
        c.up = up;
        c.fov_y_deg = self.fov;
        if c.focus_distance.is_some() {
            c.focus_distance = Some(forward.length());
        }
        Ok(c)
    }
}

/// `POST /api/render`'s body.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderBody {
    /// Socket name → variant name; sockets not named are empty.
    #[serde(default)]
    pub sockets: BTreeMap<String, String>,
    /// Material name → linear diffuse reflectance, each channel in [0, 1].
    #[serde(default)]
    pub kd: BTreeMap<String, [f32; 3]>,
    /// `"preview"` or `"final"` (default).
    #[serde(default)]
    pub quality: Quality,
    /// The camera; absent or null: the scene's.
    #[serde(default)]
    pub camera: Option<CameraSpec>,
}

/// `POST /api/precompute`'s body.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PrecomputeBody {
    /// The view to precompute; absent or null: the scene's.
    #[serde(default)]
    pub camera: Option<CameraSpec>,
}

/// The names a scene offers, to check requests against.
#[derive(Clone, Debug, Serialize)]
pub struct Names {
    /// Socket → its variants (`empty` first).
    pub sockets: Vec<(String, Vec<String>)>,
    /// Materials whose diffuse colour may be edited (all of them: static and socket content's).
    pub editable: Vec<String>,
    /// Every material name (static, then socket content's).
    pub all: Vec<String>,
}

/// A checked render request.
#[derive(Clone, Debug, PartialEq)]
pub struct Checked {
    /// `(socket, variant)`, sorted by socket.
    pub sockets: Vec<(String, String)>,
    /// `(material, kd)`, sorted by material.
    pub kd: Vec<(String, [f32; 3])>,
    /// Preview only or preview then final.
    pub quality: Quality,
    /// The camera (None: the scene's).
    pub camera: Option<Camera>,
}

/// Parse a JSON body of type `T`, as a [`BadRequest`] when malformed.
pub fn parse_json<T: serde::de::DeserializeOwned>(bytes: &[u8]) -> Result<T, BadRequest> {
    if bytes.iter().all(|b| b.is_ascii_whitespace()) {
        return serde_json::from_slice(b"{}").map_err(|e| BadRequest::new(format!("empty body: {e}")));
    }
    serde_json::from_slice(bytes).map_err(|e| {
        if e.is_data() {
            BadRequest::unprocessable(format!("invalid request: {e}"))
        } else {
            BadRequest::new(format!("malformed JSON: {e}"))
        }
    })
}

impl RenderBody {
    /// Check every name and value against `names`; `base` is the scene camera.
    pub fn check(&self, names: &Names, base: &Camera) -> Result<Checked, BadRequest> {
        if self.sockets.len() > 256 || self.kd.len() > 4096 {
            return Err(BadRequest::unprocessable(
                "too many sockets or materials in one request",
            ));
        }
        let mut sockets = Vec::new();
        for (s, v) in &self.sockets {
            let Some((_, variants)) = names.sockets.iter().find(|(n, _)| n == s) else {
                let known: Vec<&str> = names.sockets.iter().map(|(n, _)| n.as_str()).collect();
                return Err(BadRequest::unprocessable(format!(
                    "no socket named `{s}` (sockets: {})",
                    known.join(", ")
                )));
            };
            if !variants.iter().any(|x| x == v) {
                return Err(BadRequest::unprocessable(format!(
                    "socket `{s}` has no variant `{v}` (variants: {})",
                    variants.join(", ")
                )));
            }
            if v != "empty" {
                sockets.push((s.clone(), v.clone()));
            }
        }
        let mut kd = Vec::new();
        for (m, rgb) in &self.kd {
            if !names.editable.iter().any(|x| x == m) {
                let msg = if names.all.iter().any(|x| x == m) {
                    format!("material `{m}` cannot be edited")
                } else {
                    format!("no material named `{m}`")
                };
                return Err(BadRequest::unprocessable(msg));
            }
            if !rgb.iter().all(|c| c.is_finite() && (0.0..=1.0).contains(c)) {
                return Err(BadRequest::unprocessable(format!(
                    "material `{m}`: kd {rgb:?} must have channels within [0, 1]"
                )));
            }
            kd.push((m.clone(), *rgb));
        }
        let camera = self.camera.as_ref().map(|c| c.apply(base)).transpose()?;
        Ok(Checked {
            sockets,
            kd,
            quality: self.quality,
            camera,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names() -> Names {
        Names {
            sockets: vec![("short".into(), vec!["empty".into(), "lamp".into()])],
            editable: vec!["red".into()],
            all: vec!["red".into(), "lamp".into()],
        }
    }

    fn check(json: &str) -> Result<Checked, BadRequest> {
        let base = lightcuts::scene::cornell::cornell_box().camera;
        parse_json::<RenderBody>(json.as_bytes())?.check(&names(), &base)
    }

    #[test]
    fn names_and_values_are_checked() {
        let ok = check(r#"{"sockets":{"short":"lamp"},"kd":{"red":[0,0,1]},"quality":"preview"}"#).unwrap();
        assert_eq!(ok.sockets, vec![("short".to_string(), "lamp".to_string())]);
        assert_eq!(ok.quality, Quality::Preview);
        assert_eq!(check(r#"{"sockets":{"short":"empty"}}"#).unwrap().sockets, vec![]);
        for (body, status) in [
            ("{", 400),
            ("[1,2]", 422),
            (r#"{"sockets":{"nope":"lamp"}}"#, 422),
            (r#"{"sockets":{"short":"../../etc/passwd"}}"#, 422),
            (r#"{"kd":{"red":[0,0,2]}}"#, 422),
            (r#"{"kd":{"lamp":[0,0,1]}}"#, 422),
            (r#"{"kd":{"blue":[0,0,1]}}"#, 422),
            (r#"{"quality":"best"}"#, 422),
            (r#"{"path":"/etc"}"#, 422),
            (r#"{"camera":{"position":[0,0,0],"look_at":[0,0,0],"fov":40}}"#, 422),
            (r#"{"camera":{"position":[0,0,0],"look_at":[0,0,1],"fov":400}}"#, 422),
        ] {
            assert_eq!(check(body).unwrap_err().status, status, "{body}");
        }
        assert!(check("").is_ok());
    }
}
