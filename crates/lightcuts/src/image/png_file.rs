//! PNG output: 8-bit sRGB for viewing. Linear values are scaled by
//! 2^exposure, clamped to \[0, 1\] (NaN counts as 0), encoded with the sRGB
//! transfer function (IEC 61966-2-1) and rounded to the nearest 8-bit code.

use super::{check_sizes, write_atomic, Image};
use crate::error::{Error, Result};
use ::image::codecs::png::PngEncoder;
use ::image::{ExtendedColorType, ImageEncoder};
use std::io::{BufWriter, Write};
use std::path::Path;

/// The sRGB transfer function (linear → encoded), for `v` in \[0, 1\].
pub fn srgb_encode(v: f32) -> f32 {
    if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    }
}

/// One linear channel value as an 8-bit sRGB code, after multiplying by `scale`.
fn to_u8(v: f32, scale: f32) -> u8 {
    let v = v * scale;
    let v = if v.is_nan() { 0.0 } else { v.clamp(0.0, 1.0) };
    (srgb_encode(v) * 255.0 + 0.5) as u8
}

/// Write `image` to `path` as an 8-bit sRGB PNG, each linear value multiplied
/// by 2^`exposure` first. Atomic; errors name the file.
pub fn write_png(path: &Path, image: &Image, exposure: f32) -> Result<()> {
    check_sizes(path, image, &[])?;
    if !exposure.is_finite() {
        return Err(Error::Image {
            path: path.into(),
            msg: format!("exposure {exposure} is not finite"),
        });
    }
    let scale = exposure.exp2();
    let bytes: Vec<u8> = image
        .pixels
        .iter()
        .flat_map(|p| p.to_array().map(|c| to_u8(c, scale)))
        .collect();
    write_atomic(path, |file| {
        let mut out = BufWriter::new(file);
        PngEncoder::new(&mut out)
            .write_image(&bytes, image.width, image.height, ExtendedColorType::Rgb8)
            .map_err(|e| Error::Image {
                path: path.into(),
                msg: format!("PNG: {e}"),
            })?;
        out.flush().map_err(|e| Error::io(path, e))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec3;

    #[test]
    fn srgb_transfer_known_values() {
        assert_eq!(srgb_encode(0.0), 0.0);
        assert!((srgb_encode(1.0) - 1.0).abs() < 1e-6);
        // Linear 0.214041 is sRGB 0.5 (the usual "middle grey" pair); 0.0031308 is the knee.
        assert!((srgb_encode(0.214_041_14) - 0.5).abs() < 1e-5);
        assert!((srgb_encode(0.003_130_8) - 0.040_449_94).abs() < 1e-6);
        assert!((srgb_encode(0.18) - 0.461_356).abs() < 1e-5);
    }

    #[test]
    fn png_encodes_known_values() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("k.png");
        let pixels = vec![
            Vec3::new(0.0, 1.0, 0.2158),    // 0, 255, 128 (sRGB 0.50196 = 128/255)
            Vec3::new(2.0, -1.0, f32::NAN), // clamped: 255, 0, 0
            Vec3::new(0.18, 0.001, 0.25),   // 118 (0.4614·255), 3 (12.92·0.001·255 = 3.29), 137
            Vec3::new(0.05, 0.1, 0.25),     // with exposure 1 below: 0.1, 0.2, 0.5
        ];
        let image = Image {
            width: 2,
            height: 2,
            pixels,
        };
        write_png(&path, &image, 0.0).unwrap();
        let png = ::image::open(&path).unwrap().to_rgb8();
        assert_eq!(png.dimensions(), (2, 2));
        assert_eq!(png.get_pixel(0, 0).0, [0, 255, 128]);
        assert_eq!(png.get_pixel(1, 0).0, [255, 0, 0]);
        assert_eq!(png.get_pixel(0, 1).0, [118, 3, 137]);
        // Row 0 is the top: pixel 3 is at (1, 1).
        assert_eq!(
            png.get_pixel(1, 1).0,
            [to_u8(0.05, 1.0), to_u8(0.1, 1.0), to_u8(0.25, 1.0)]
        );

        // Exposure +1 doubles the linear value before encoding.
        write_png(&path, &image, 1.0).unwrap();
        let png = ::image::open(&path).unwrap().to_rgb8();
        assert_eq!(
            png.get_pixel(1, 1).0,
            [to_u8(0.1, 1.0), to_u8(0.2, 1.0), to_u8(0.5, 1.0)]
        );
        assert_eq!(png.get_pixel(0, 0).0, [0, 255, to_u8(0.4316, 1.0)]);
    }

    #[test]
    fn non_finite_exposure_is_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.png");
        assert!(write_png(&path, &Image::new(1, 1), f32::NAN).is_err());
        assert!(!path.exists());
    }
}
