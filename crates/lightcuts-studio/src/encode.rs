//! PNG and EXR bytes of a rendered image, for the page and for downloads.
//! PNG: 8-bit sRGB as `lightcuts render -o x.png` writes it (exposure 0);
//! EXR: the linear image with its `cut_size` channel, through the library's writer.

use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};
use lightcuts::image::{srgb_encode, write_image, Image};

/// The 8-bit sRGB bytes (RGB, row-major from the top) of `image`.
pub fn srgb8(image: &Image) -> Vec<u8> {
    image
        .pixels
        .iter()
        .flat_map(|p| {
            p.to_array().map(|c| {
                let c = if c.is_nan() { 0.0 } else { c.clamp(0.0, 1.0) };
                (srgb_encode(c) * 255.0 + 0.5) as u8
            })
        })
        .collect()
}

/// `image` as PNG bytes (fast compression: the page asks for each render).
pub fn png(image: &Image) -> Result<Vec<u8>, String> {
    let mut out = Vec::new();
    PngEncoder::new_with_quality(&mut out, CompressionType::Fast, FilterType::Adaptive)
        .write_image(&srgb8(image), image.width, image.height, ExtendedColorType::Rgb8)
        .map_err(|e| format!("PNG: {e}"))?;
    Ok(out)
}

/// `image` with its cut-size AOV as OpenEXR bytes.
pub fn exr(image: &Image, cut_size: &[f32]) -> Result<Vec<u8>, String> {
    let dir = tempfile::tempdir().map_err(|e| format!("EXR: temporary directory: {e}"))?;
    let path = dir.path().join("image.exr");
    let aovs: Vec<(&str, &[f32])> = if cut_size.len() == image.pixels.len() {
        vec![("cut_size", cut_size)]
    } else {
        vec![]
    };
    write_image(&path, image, 0.0, &aovs).map_err(|e| e.to_string())?;
    std::fs::read(&path).map_err(|e| format!("EXR: {e}"))
}
