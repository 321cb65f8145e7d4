//! The perspective camera, with an optional thin lens for depth of field
//! (gather points sample the lens, algorithms.md §4).
//!
//! Convention: right-handed, `right = forward × up`, so with the Cornell box's
//! camera (looking along +z, +y up) world +x is the image's left; image row 0
//! is the top.

use crate::math::{sample_uniform_disk, Vec2, Vec3};
use serde::{Deserialize, Serialize};

/// A pinhole or thin-lens perspective camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    /// Eye position (centre of the lens).
    pub position: Vec3,
    /// A point the camera looks at.
    pub look_at: Vec3,
    /// Up vector (need not be orthogonal to the view direction).
    pub up: Vec3,
    /// Field of view in degrees, of the image axis that `fov_axis` names.
    pub fov_y_deg: f32,
    /// Which image axis `fov_y_deg` spans (pbrt: the shorter one, so that a
    /// changed image size keeps that axis's field of view).
    #[serde(default)]
    pub fov_axis: FovAxis,
    /// Mirror the image left–right: `right = up × forward` instead of
    /// `forward × up` (a camera transform from a left-handed system such as pbrt's).
    #[serde(default)]
    pub mirror_x: bool,
    /// Lens radius in scene units; 0 is a pinhole.
    pub aperture_radius: f32,
    /// Distance to the plane in focus; `None` focuses at `look_at`.
    pub focus_distance: Option<f32>,
}

/// The image axis a camera's field of view spans.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum FovAxis {
    /// The vertical axis (the TOML format's `fov_y`).
    #[default]
    Vertical,
    /// The shorter axis of the image (pbrt's `fov`).
    Shorter,
}

/// A primary ray.
#[derive(Clone, Copy, Debug)]
pub struct CameraRay {
    /// Origin (on the lens).
    pub origin: Vec3,
    /// Unit direction.
    pub dir: Vec3,
}

impl Camera {
    /// The ray through film position `film` (pixels, (0,0) = top-left corner of
    /// the image, x right, y down) for an image of `width × height`, through
    /// lens sample `lens` in the unit square.
    pub fn generate_ray(&self, film: Vec2, width: u32, height: u32, lens: Vec2) -> CameraRay {
        let forward = (self.look_at - self.position).normalize();
        let mut right = forward.cross(self.up).normalize();
        let up = right.cross(forward);
        if self.mirror_x {
            right = -right;
        }
        let aspect = width as f32 / height as f32;
        let mut tan_half = (self.fov_y_deg.to_radians() * 0.5).tan();
        if self.fov_axis == FovAxis::Shorter && width < height {
            tan_half /= aspect;
        }
        let sx = (2.0 * film.x / width as f32 - 1.0) * tan_half * aspect;
        let sy = (1.0 - 2.0 * film.y / height as f32) * tan_half;
        let dir = (forward + right * sx + up * sy).normalize();
        if self.aperture_radius <= 0.0 {
            return CameraRay {
                origin: self.position,
                dir,
            };
        }
        let focus = self
            .focus_distance
            .unwrap_or_else(|| (self.look_at - self.position).dot(forward));
        // Point in focus along this ray: distance focus along `forward`.
        let p_focus = self.position + dir * (focus / dir.dot(forward));
        let d = sample_uniform_disk(lens) * self.aperture_radius;
        let origin = self.position + right * d.x + up * d.y;
        CameraRay {
            origin,
            dir: (p_focus - origin).normalize(),
        }
    }
}
