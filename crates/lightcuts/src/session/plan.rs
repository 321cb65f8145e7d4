//! The passes of an interactive change: an edit first shows a preview, then
//! its final image without another click (the paper's use: a designer swaps
//! the content of a socket and sees the room at once, then photoreal).
//! Which method and settings each pass uses is decided here, so that every
//! front end (the studio, scripts through the Python package) renders an
//! edit alike and none holds rendering policy of its own.
//!
//! | pass | a cache made for the request's view is open | otherwise |
//! |---|---|---|
//! | [`Pass::Preview`] | Precomputed MDLC at every [`PreviewParams::stride`]-th pixel (a sample of the final image, bit for bit) | [`PassPlanner::fallback`] with [`PreviewParams::settings`] (reduced) |
//! | [`Pass::Final`] | Precomputed MDLC | [`PassPlanner::fallback`], with a note saying why the cache was not used |
//!
//! A cache is for one view (`precomputed`): a camera that is not that view
//! ([`same_view`]) renders without it. When Precomputed MDLC fails although
//! the view matched (the cache belongs to another scene, size or version),
//! [`PassPlanner::instead`] is the plan to render the pass with instead.
//!
//! | parameter | meaning | default |
//! |---|---|---|
//! | `preview` | how previews are made ([`PreviewParams`]) | its defaults |
//! | `fallback` | the method of a view without a cache | hybrid MDLC, default grid |

use super::{PreviewParams, Settings};
use crate::hybrid::HybridParams;
use crate::method::{Method, PmdlcParams};
use crate::scene::Camera;
use serde::{Deserialize, Serialize};

/// A pass of an interactive change.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Pass {
    /// The quick first image.
    Preview,
    /// The final image.
    Final,
}

/// How one pass renders ([`PassPlanner::plan`]).
#[derive(Clone, Debug, PartialEq)]
pub struct PassPlan {
    /// The pass.
    pub pass: Pass,
    /// The method.
    pub method: Method,
    /// `Some(stride)`: Precomputed MDLC at every `stride`-th pixel of every
    /// `stride`-th row ([`super::Session::render_pmdlc_strided`]); `None`: a
    /// whole image ([`super::Session::render`]).
    pub stride: Option<u32>,
    /// The request's settings for this pass.
    pub settings: Settings,
    /// What the user should be told about the choice (the cache not used, and why).
    pub note: Option<String>,
}

/// Plans the passes of interactive changes (see the module doc).
#[derive(Clone, Debug, PartialEq)]
pub struct PassPlanner {
    /// How previews are made.
    pub preview: PreviewParams,
    /// The method of a view that has no cache. Default hybrid MDLC with its
    /// default grid (its regional cuts share work between neighbouring
    /// pixels; `docs/studio.md`).
    pub fallback: Method,
    /// Results an interactive session keeps for requests made again
    /// ([`super::Session::keep_results`]): default 8, the preview and the
    /// final of the latest four states (about 20 MiB at 683×384), so that
    /// toggling back to a state seen before shows it at once.
    pub kept_results: usize,
}

impl Default for PassPlanner {
    fn default() -> Self {
        PassPlanner {
            preview: PreviewParams::default(),
            fallback: Method::Hybrid(HybridParams::default()),
            kept_results: 8,
        }
    }
}

impl PassPlanner {
    /// The plan of `pass` for a request of `settings` and camera `view` with
    /// a final image of `width × height`, when the open cache was made for
    /// `cache_view` (`None`: no cache is open).
    pub fn plan(
        &self,
        pass: Pass,
        cache_view: Option<&Camera>,
        view: &Camera,
        settings: &Settings,
        width: u32,
        height: u32,
    ) -> PassPlan {
        match cache_view {
            Some(c) if same_view(c, view) => PassPlan {
                pass,
                method: Method::Pmdlc(PmdlcParams::default()),
                stride: (pass == Pass::Preview).then(|| self.preview.stride(width, height)),
                settings: settings.clone(),
                note: None,
            },
            Some(_) => self.fallback_plan(
                pass,
                settings,
                width,
                height,
                "the cache was made for another view",
                Some("precompute this view to use it"),
            ),
            None => self.fallback_plan(pass, settings, width, height, "no cache for this view", None),
        }
    }

    /// The plan to render `pass` with when Precomputed MDLC failed with
    /// `error` although the cache's view matched (it belongs to another
    /// scene, size or version): the fallback method, saying so.
    pub fn instead(&self, pass: Pass, settings: &Settings, width: u32, height: u32, error: &str) -> PassPlan {
        let why = format!("the cache could not be used ({error})");
        self.fallback_plan(pass, settings, width, height, &why, None)
    }

    fn fallback_plan(
        &self,
        pass: Pass,
        settings: &Settings,
        width: u32,
        height: u32,
        why: &str,
        hint: Option<&str>,
    ) -> PassPlan {
        let (settings, note) = match pass {
            Pass::Preview => (self.preview.settings(settings, width, height), None),
            Pass::Final => {
                let hint = hint.map(|h| format!(" ({h})")).unwrap_or_default();
                let note = format!("{why}: rendered with {}{hint}", self.fallback.name());
                (settings.clone(), Some(note))
            }
        };
        PassPlan {
            pass,
            method: self.fallback,
            stride: None,
            settings,
            note,
        }
    }
}

/// Two cameras give the same view: position, target, up direction and field
/// of view equal within float noise (a camera that went through JSON or a
/// page's controls), the rest exactly.
pub fn same_view(a: &Camera, b: &Camera) -> bool {
    use crate::math::Vec3;
    let close = |x: Vec3, y: Vec3| (x - y).length() <= 1e-5 * (1.0 + x.length().max(y.length()));
    close(a.position, b.position)
        && close(a.look_at, b.look_at)
        && close(a.up.normalize_or_zero(), b.up.normalize_or_zero())
        && (a.fov_y_deg - b.fov_y_deg).abs() < 1e-4
        && a.fov_axis == b.fov_axis
        && a.mirror_x == b.mirror_x
        && a.aperture_radius == b.aperture_radius
        && a.focus_distance == b.focus_distance
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    fn camera() -> Camera {
        crate::scene::cornell::cornell_box().camera
    }

    #[test]
    fn a_cache_for_the_view_previews_and_finishes_from_the_cache() {
        let p = PassPlanner::default();
        let (cam, s) = (camera(), Settings::default());
        let pre = p.plan(Pass::Preview, Some(&cam), &cam, &s, 683, 384);
        assert_eq!(pre.method.name(), "pmdlc");
        assert_eq!(pre.stride, Some(7));
        assert_eq!((pre.settings, pre.note), (s.clone(), None));
        let fin = p.plan(Pass::Final, Some(&cam), &cam, &s, 683, 384);
        assert_eq!((fin.method.name(), fin.stride, fin.note), ("pmdlc", None, None));
        assert_eq!(fin.settings, s);
        // Float noise of a round trip through JSON is the same view.
        let mut near = cam;
        near.position += Vec3::splat(1e-7);
        near.fov_y_deg += 1e-6;
        assert_eq!(
            p.plan(Pass::Final, Some(&cam), &near, &s, 683, 384).method.name(),
            "pmdlc"
        );
    }

    #[test]
    fn another_view_or_no_cache_renders_with_the_fallback_and_says_why() {
        let p = PassPlanner::default();
        let (cam, s) = (camera(), Settings::default());
        let mut moved = cam;
        moved.position.x += 0.1;
        for (cache, why) in [(Some(&cam), "another view"), (None, "no cache")] {
            let pre = p.plan(Pass::Preview, cache, &moved, &s, 683, 384);
            assert_eq!((pre.method.name(), pre.stride, &pre.note), ("hybrid", None, &None));
            assert_eq!(pre.settings, p.preview.settings(&s, 683, 384), "a reduced preview");
            assert_eq!(pre.settings.spp, Some(1));
            let fin = p.plan(Pass::Final, cache, &moved, &s, 683, 384);
            assert_eq!((fin.method.name(), fin.stride), ("hybrid", None));
            assert_eq!(fin.settings, s, "the final keeps the request's settings");
            let note = fin.note.unwrap();
            assert!(note.contains(why) && note.contains("rendered with hybrid"), "{note}");
        }
        // Another lens or field of view is another view too.
        let mut lens = cam;
        lens.aperture_radius = 0.01;
        assert!(!same_view(&cam, &lens));
        let mut fov = cam;
        fov.fov_y_deg += 0.5;
        assert!(!same_view(&cam, &fov));
        assert!(same_view(&cam, &cam));
    }

    #[test]
    fn a_cache_that_fails_is_replaced_by_the_fallback() {
        let p = PassPlanner {
            fallback: Method::Mdlc,
            ..PassPlanner::default()
        };
        let s = Settings::default();
        let fin = p.instead(Pass::Final, &s, 100, 100, "made for another scene");
        assert_eq!(fin.method.name(), "mdlc");
        let note = fin.note.unwrap();
        assert!(
            note.contains("made for another scene") && note.contains("rendered with mdlc"),
            "{note}"
        );
        let pre = p.instead(Pass::Preview, &s, 100, 100, "x");
        assert_eq!((pre.method.name(), pre.note), ("mdlc", None));
        assert_eq!(pre.settings.spp, Some(1));
    }
}
