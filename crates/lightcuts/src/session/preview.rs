//! Previews: the quick first image an interactive front end shows for a
//! request before its final image (the paper's use: a designer edits the
//! room and sees an image at once, then the photoreal one).
//!
//! Two kinds, both chosen here so that every front end previews alike:
//!
//! * **From the cache** (the cache was made for the request's view):
//!   Precomputed MDLC at every [`PreviewParams::stride`]-th pixel of every
//!   such row ([`super::Session::render_pmdlc_strided`]), a sample of the
//!   final image, bit for bit.
//! * **Reduced** (any other case): the request at [`PreviewParams::size`],
//!   one gather point per pixel, a looser ε and a smaller largest cut, and
//!   without the VPL clamp's compensation, whose paths would outnumber the
//!   preview's shadow rays (3–4× the time on the kitchen; Precomputed MDLC
//!   leaves it out too). [`PreviewParams::settings`] makes those settings.
//!
//! | parameter | meaning | default |
//! |---|---|---|
//! | `pixels` | most pixels of a reduced preview (and at most half each side) | 12 000 |
//! | `cache_pixels` | most pixels of a preview from the cache | 6 000 |
//! | `error` | ε of a reduced preview | 0.1 |
//! | `max_cut` | largest cut of a reduced preview | 200 |

use super::Settings;
use serde::{Deserialize, Serialize};

/// How previews are made (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct PreviewParams {
    /// A reduced preview has at most about this many pixels. Default 12 000.
    pub pixels: u32,
    /// A preview from the cache has at most about this many pixels: each is a
    /// pixel of the final image (8 gather points, ε = 2%), so fewer suffice.
    /// Default 6 000.
    pub cache_pixels: u32,
    /// The reduced preview's relative error threshold ε. Default 0.1 (the
    /// final's default is 0.02).
    pub error: f32,
    /// The reduced preview's largest cut. Default 200.
    pub max_cut: u32,
}

impl Default for PreviewParams {
    fn default() -> Self {
        PreviewParams {
            pixels: 12_000,
            cache_pixels: 6_000,
            error: 0.1,
            max_cut: 200,
        }
    }
}

impl PreviewParams {
    /// The reduced preview's size for a final image of `width × height`: the
    /// same aspect, at most about [`PreviewParams::pixels`] pixels and at most
    /// half each side, at least 1 × 1.
    pub fn size(&self, width: u32, height: u32) -> (u32, u32) {
        let area = width as f64 * height as f64;
        let f = (area / self.pixels.max(1) as f64).sqrt().max(2.0);
        (
            ((width as f64 / f).round() as u32).max(1),
            ((height as f64 / f).round() as u32).max(1),
        )
    }

    /// The pixel stride of a preview from the cache for a final image of
    /// `width × height`: the smallest ≥ 2 that leaves at most about
    /// [`PreviewParams::cache_pixels`] pixels (683 × 384: 7, a 98 × 55 preview).
    pub fn stride(&self, width: u32, height: u32) -> u32 {
        let area = width as f64 * height as f64;
        ((area / self.cache_pixels.max(1) as f64).sqrt().ceil() as u32).max(2)
    }

    /// The settings of a reduced preview of a final image of `width × height`
    /// rendered with `final_settings`: those, at [`PreviewParams::size`], one
    /// gather point per pixel, ε [`PreviewParams::error`], cuts of at most
    /// [`PreviewParams::max_cut`], without the clamp's compensation.
    pub fn settings(&self, final_settings: &Settings, width: u32, height: u32) -> Settings {
        let (w, h) = self.size(width, height);
        Settings {
            width: Some(w),
            height: Some(h),
            spp: Some(1),
            error: Some(self.error),
            max_cut: Some(self.max_cut),
            no_clamp_compensation: true,
            ..final_settings.clone()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sizes_and_strides() {
        let p = PreviewParams::default();
        // The kitchen's 683 × 384: about 12 000 pixels, same aspect.
        let (w, h) = p.size(683, 384);
        assert!((w * h).abs_diff(12_000) < 300, "{w}x{h}");
        assert!(((w as f64 / h as f64) - 683.0 / 384.0).abs() < 0.03);
        // Small images: at most half each side, never 0.
        assert_eq!(p.size(32, 32), (16, 16));
        assert_eq!(p.size(1, 1), (1, 1));
        assert_eq!(p.stride(683, 384), 7);
        assert_eq!(p.stride(32, 32), 2, "at least 2");
        let strided = 683usize.div_ceil(7) * 384usize.div_ceil(7);
        assert!(strided <= 6_000, "{strided}");
    }

    #[test]
    fn reduced_settings_keep_the_rest() {
        let p = PreviewParams::default();
        let base = Settings {
            indirect: Some(5000),
            seed: Some(7),
            error: Some(0.01),
            ..Settings::default()
        };
        let s = p.settings(&base, 683, 384);
        assert_eq!(
            (s.width, s.height),
            (Some(p.size(683, 384).0), Some(p.size(683, 384).1))
        );
        assert_eq!((s.spp, s.error, s.max_cut), (Some(1), Some(0.1), Some(200)));
        assert!(s.no_clamp_compensation);
        assert_eq!(
            (s.indirect, s.seed),
            (Some(5000), Some(7)),
            "light settings are the final's"
        );
    }
}
