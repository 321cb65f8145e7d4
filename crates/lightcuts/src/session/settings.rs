//! Render settings and their resolution, with every default in one place.
//!
//! Precedence, lowest first: the built-in defaults (the table below), the
//! scene file's `[render]` table (method, spp, indirect, error, max_cut,
//! seed) and `[film]` (size), the request's [`Settings`].
//!
//! | setting | default |
//! |---|---|
//! | method | `mdlc` |
//! | `width`, `height` | the scene's film |
//! | `spp` | 1 for lightcuts, 8 otherwise ([`Method::default_spp`]) |
//! | `indirect` | 20 000 VPLs |
//! | `error` | 0.02 |
//! | `max_cut` | 1000 |
//! | `seed` | 1 |
//! | `area_samples` | 1024 ([`LightParams`]) |
//! | `clamp` | 0.05 of the scene diagonal ([`LightParams`]) |
//! | `env_lights` | 1024 ([`LightParams`]) |
//! | `specular_depth` | 8 ([`RenderParams`]) |
//! | `fast_rays` | false (robust rays) |
//! | `no_clamp_compensation` | false: the VPL clamp's energy is put back ([`crate::compensation`]; not by Precomputed MDLC) |

use crate::accel::AccelParams;
use crate::error::{Error, Result};
use crate::light_tree::TreeParams;
use crate::lights::LightParams;
use crate::method::Method;
use crate::precomputed::PrecomputeParams;
use crate::render::RenderParams;
use crate::scene::Scene;
use serde::{Deserialize, Serialize};

/// Largest accepted image side, in pixels (keeps memory use bounded).
pub const MAX_SIDE: u32 = 16_384;

/// The settings a request may give; `None` takes the scene's value or the
/// default (see the module doc).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Settings {
    /// Image width in pixels, 1 to [`MAX_SIDE`].
    pub width: Option<u32>,
    /// Image height in pixels, 1 to [`MAX_SIDE`].
    pub height: Option<u32>,
    /// Gather points per pixel, ≥ 1.
    pub spp: Option<u32>,
    /// Indirect VPLs of the particle trace; 0 = direct light only.
    pub indirect: Option<u32>,
    /// Relative error threshold ε of a cut, in (0, 1).
    pub error: Option<f32>,
    /// Largest cut size, ≥ 1.
    pub max_cut: Option<u32>,
    /// Random seed (lights, trees, pixel samples).
    pub seed: Option<u64>,
    /// Oriented lights all area lights are sampled into, ≥ 1.
    pub area_samples: Option<u32>,
    /// VPL clamping distance, a fraction of the scene's diagonal, ≥ 0.
    pub clamp: Option<f32>,
    /// Directional lights an environment map is sampled into, ≥ 1.
    pub env_lights: Option<u32>,
    /// Most specular bounces of a camera path.
    pub specular_depth: Option<u32>,
    /// Embree's non-watertight triangle tests (faster, may leak at shared edges).
    pub fast_rays: bool,
    /// Leave out the VPL clamp's bias compensation (`compensation`): the
    /// clamp's energy stays lost. Default false (compensated).
    #[serde(default)]
    pub no_clamp_compensation: bool,
}

/// Every setting of one render, resolved and checked.
#[derive(Clone, Debug, PartialEq)]
pub struct Resolved {
    /// The method with its own settings.
    pub method: Method,
    /// Size, samples, ε, max cut, seed, specular depth (`render.method` is `method`).
    pub render: RenderParams,
    /// Light generation.
    pub lights: LightParams,
    /// Light trees.
    pub tree: TreeParams,
    /// Ray tracing.
    pub accel: AccelParams,
}

impl Resolved {
    /// Combine the defaults, `scene`'s `[render]` table and film, and the
    /// request's `method` and `settings`; check the ranges. A bad value from
    /// the scene file is [`Error::InvalidScene`] naming the scene; a bad value
    /// of the request is [`Error::InvalidParam`].
    pub fn resolve(scene: &Scene, method: Option<Method>, settings: &Settings) -> Result<Resolved> {
        let file = &scene.name;
        let r = &scene.render;
        let bad_scene = |msg: String| Error::InvalidScene { path: file.into(), msg };
        // Method first: the default spp depends on it.
        let scene_method = match r.method.as_deref() {
            None => None,
            Some(name) => match name.trim().parse::<Method>() {
                Ok(m) => Some(m),
                Err(_) => {
                    return Err(bad_scene(format!(
                        "[render] method `{name}` is not one of brute, lightcuts, mdlc, hybrid"
                    )))
                }
            },
        };
        // A scene file cannot ask for pmdlc: that needs a cache.
        let method = method
            .or(scene_method.filter(|m| !matches!(m, Method::Pmdlc(_))))
            .unwrap_or(Method::Mdlc);
        let light_defaults = LightParams::default();
        let render_defaults = RenderParams::default();
        // (value, came from the scene file)
        let pick = |req: Option<u32>, scn: Option<u32>, default: u32| match (req, scn) {
            (Some(v), _) => (v, false),
            (None, Some(v)) => (v, true),
            (None, None) => (default, false),
        };
        let width = settings.width.unwrap_or(scene.film.width);
        let height = settings.height.unwrap_or(scene.film.height);
        let from_film = settings.width.is_none() || settings.height.is_none();
        let (spp, spp_scene) = pick(settings.spp, r.spp, method.default_spp());
        let (max_cut, max_cut_scene) = pick(settings.max_cut, r.max_cut, 1000);
        let indirect = settings.indirect.or(r.indirect).unwrap_or(20_000);
        let (error, error_scene) = match (settings.error, r.error) {
            (Some(v), _) => (v, false),
            (None, Some(v)) => (v, true),
            (None, None) => (0.02, false),
        };
        let seed = settings.seed.or(r.seed).unwrap_or(1);

        let fail = |scene_value: bool, msg: String| {
            if scene_value {
                bad_scene(msg)
            } else {
                Error::InvalidParam(msg)
            }
        };
        if !(1..=MAX_SIDE).contains(&width) || !(1..=MAX_SIDE).contains(&height) {
            return Err(fail(
                from_film,
                format!("image size {width}x{height} must be between 1 and {MAX_SIDE} pixels a side"),
            ));
        }
        if spp == 0 {
            return Err(fail(
                spp_scene,
                format!("{}spp must be at least 1", if spp_scene { "[render] " } else { "" }),
            ));
        }
        if !(error > 0.0 && error < 1.0) {
            return Err(fail(
                error_scene,
                format!(
                    "{}error {error} must be strictly between 0 and 1",
                    if error_scene { "[render] " } else { "" }
                ),
            ));
        }
        if max_cut == 0 {
            return Err(fail(
                max_cut_scene,
                format!(
                    "{}max_cut must be at least 1",
                    if max_cut_scene { "[render] " } else { "" }
                ),
            ));
        }
        let area_samples = settings.area_samples.unwrap_or(light_defaults.area_samples);
        let env_lights = settings.env_lights.unwrap_or(light_defaults.environment_lights);
        let clamp = settings.clamp.unwrap_or(light_defaults.clamp_distance);
        if area_samples == 0 || env_lights == 0 {
            return Err(Error::InvalidParam(
                "area samples and environment lights must be at least 1".into(),
            ));
        }
        if !(clamp >= 0.0 && clamp.is_finite()) {
            return Err(Error::InvalidParam(format!(
                "clamp {clamp} must be a finite number >= 0"
            )));
        }
        if let Method::Pmdlc(p) = &method {
            if !(0.0..=1.0).contains(&p.recut_drop) {
                return Err(Error::InvalidParam(format!(
                    "recut drop {} must be between 0 and 1",
                    p.recut_drop
                )));
            }
        }
        Ok(Resolved {
            method,
            render: RenderParams {
                method,
                width,
                height,
                spp,
                error,
                max_cut,
                seed,
                specular_depth: settings.specular_depth.unwrap_or(render_defaults.specular_depth),
                clamp_compensation: crate::compensation::CompensationParams {
                    enabled: !settings.no_clamp_compensation,
                    ..render_defaults.clamp_compensation
                },
                ..render_defaults
            },
            lights: LightParams {
                indirect,
                area_samples,
                clamp_distance: clamp,
                environment_lights: env_lights,
                seed,
                ..light_defaults
            },
            #[allow(clippy::needless_update)]
            tree: TreeParams {
                seed,
                ..TreeParams::default()
            },
            accel: AccelParams {
                robust: !settings.fast_rays,
                ..AccelParams::default()
            },
        })
    }

    /// The settings of Precomputed MDLC (the cache's key and the render-time
    /// settings of a [`Method::Pmdlc`]).
    pub fn precompute_params(&self) -> PrecomputeParams {
        let defaults = PrecomputeParams::default();
        let (recut_drop, socket_regions) = match self.method {
            Method::Pmdlc(p) => (p.recut_drop, p.socket_regions),
            _ => (defaults.recut_drop, defaults.socket_regions),
        };
        PrecomputeParams {
            render: self.render.clone(),
            lights: self.lights.clone(),
            tree: self.tree.clone(),
            accel: self.accel,
            recut_drop,
            socket_regions,
            ..defaults
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::cornell::cornell_box;

    #[test]
    fn defaults_then_scene_then_request() {
        let mut scene = cornell_box();
        let c = Resolved::resolve(&scene, None, &Settings::default()).unwrap();
        assert_eq!(c.method, Method::Mdlc);
        assert_eq!((c.render.width, c.render.height, c.render.spp), (512, 512, 8));
        assert_eq!(
            (c.lights.indirect, c.render.error, c.render.max_cut, c.render.seed),
            (20_000, 0.02, 1000, 1)
        );
        scene.render.method = Some("Lightcuts".into());
        scene.render.seed = Some(4);
        let c = Resolved::resolve(&scene, None, &Settings::default()).unwrap();
        assert_eq!(
            (c.method, c.render.spp, c.render.seed, c.tree.seed),
            (Method::Lightcuts, 1, 4, 4)
        );
        let s = Settings {
            seed: Some(3),
            width: Some(10),
            ..Settings::default()
        };
        let c = Resolved::resolve(&scene, Some(Method::Brute), &s).unwrap();
        assert_eq!(
            (c.method, c.render.spp, c.lights.seed, c.render.width),
            (Method::Brute, 8, 3, 10)
        );
        scene.render.spp = Some(0);
        let e = Resolved::resolve(&scene, None, &Settings::default())
            .unwrap_err()
            .to_string();
        assert!(e.contains(&scene.name) && e.contains("[render] spp"), "{e}");
        let e = Resolved::resolve(
            &cornell_box(),
            None,
            &Settings {
                error: Some(1.5),
                ..Settings::default()
            },
        );
        assert!(matches!(e, Err(Error::InvalidParam(_))));
    }
}
