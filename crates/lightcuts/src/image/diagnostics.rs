//! Diagnostic images: per-pixel values (the cut size of Lightcuts / MDLC,
//! Walter et al. 2005 Fig. 8-style "cut size" images) as a false-colour heat
//! map.
//!
//! The colour ramp is matplotlib's *viridis* (perceptually uniform, readable
//! in grey and by colour-blind viewers), sampled at nine stops and
//! interpolated linearly in sRGB: 0 is dark purple (#440154), the image's
//! maximum is yellow (#fde725), the scale in between is linear in the value.

use super::Image;
use crate::math::Vec3;

/// Viridis at t = 0, 1/8, …, 1, as 8-bit sRGB.
const VIRIDIS: [[u8; 3]; 9] = [
    [0x44, 0x01, 0x54],
    [0x47, 0x2d, 0x7b],
    [0x3b, 0x52, 0x8b],
    [0x2c, 0x72, 0x8e],
    [0x21, 0x91, 0x8c],
    [0x28, 0xae, 0x80],
    [0x5e, 0xc9, 0x62],
    [0xad, 0xdc, 0x30],
    [0xfd, 0xe7, 0x25],
];

/// The sRGB decoding function (encoded → linear), for `v` in \[0, 1\].
fn srgb_decode(v: f32) -> f32 {
    if v <= 0.040_45 {
        v / 12.92
    } else {
        ((v + 0.055) / 1.055).powf(2.4)
    }
}

/// The viridis colour at `t` in \[0, 1\] (clamped), as *linear* RGB, so that
/// writing it with [`super::write_png`] at exposure 0 shows the ramp's sRGB
/// colours.
pub(crate) fn viridis(t: f32) -> Vec3 {
    let t = if t.is_nan() { 0.0 } else { t.clamp(0.0, 1.0) };
    let x = t * (VIRIDIS.len() - 1) as f32;
    let i = (x as usize).min(VIRIDIS.len() - 2);
    let f = x - i as f32;
    let c = |k: usize| Vec3::from_array(VIRIDIS[k].map(|b| b as f32 / 255.0));
    let srgb = c(i) * (1.0 - f) + c(i + 1) * f;
    Vec3::new(srgb_decode(srgb.x), srgb_decode(srgb.y), srgb_decode(srgb.z))
}

/// A heat map of `values` (one per pixel, row-major, row 0 on top) as a
/// `width × height` linear-RGB image: viridis from 0 (dark purple) to the
/// largest finite value (yellow), linear in between. Negative and non-finite
/// values are drawn as 0; missing values (a slice shorter than
/// `width × height`) too. When every value is 0 the image is uniformly dark
/// purple.
pub fn false_colour(values: &[f32], width: u32, height: u32) -> Image {
    let n = width as usize * height as usize;
    let clean = |v: f32| if v.is_finite() && v > 0.0 { v } else { 0.0 };
    let max = values.iter().take(n).map(|&v| clean(v)).fold(0.0f32, f32::max);
    let scale = if max > 0.0 { 1.0 / max } else { 0.0 };
    let pixels = (0..n)
        .map(|i| viridis(values.get(i).map_or(0.0, |&v| clean(v) * scale)))
        .collect();
    Image { width, height, pixels }
}

#[cfg(test)]
mod tests {
    use super::super::srgb_encode;
    use super::*;

    fn as_srgb8(c: Vec3) -> [u8; 3] {
        c.to_array().map(|v| (srgb_encode(v) * 255.0 + 0.5) as u8)
    }

    #[test]
    fn ramp_ends_are_viridis_ends() {
        let im = false_colour(&[0.0, 5.0, 10.0, f32::NAN, -3.0, f32::INFINITY], 3, 2);
        assert_eq!((im.width, im.height, im.pixels.len()), (3, 2, 6));
        assert_eq!(as_srgb8(im.pixels[0]), VIRIDIS[0]);
        assert_eq!(as_srgb8(im.pixels[1]), VIRIDIS[4]);
        assert_eq!(as_srgb8(im.pixels[2]), VIRIDIS[8]);
        for i in 3..6 {
            assert_eq!(as_srgb8(im.pixels[i]), VIRIDIS[0], "pixel {i}");
        }
    }

    #[test]
    fn ramp_gets_brighter() {
        let mut last = -1.0;
        for k in 0..=100 {
            let c = viridis(k as f32 / 100.0);
            // Luminance (Rec. 709 weights on linear RGB) rises monotonically along viridis.
            let y = 0.2126 * c.x + 0.7152 * c.y + 0.0722 * c.z;
            assert!(y > last, "t = {k}%: {y} <= {last}");
            last = y;
        }
    }

    #[test]
    fn all_zero_and_short_input() {
        let im = false_colour(&[0.0; 2], 2, 2);
        assert_eq!(im.pixels.len(), 4);
        assert!(im.pixels.iter().all(|&p| as_srgb8(p) == VIRIDIS[0]));
    }
}
