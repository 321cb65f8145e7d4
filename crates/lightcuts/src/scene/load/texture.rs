//! Textures: image files decoded to linear RGB, and the look-up of a texture
//! file named in a material.
//!
//! | format | read with | values |
//! |---|---|---|
//! | PNG, JPEG, TGA | the `image` crate | 8-bit (and 16-bit PNG) sRGB codes, decoded with the sRGB curve |
//! | PFM (`PF` colour, `Pf` grey) | this module | 32-bit floats, linear; a negative scale means little endian, its magnitude multiplies the values (as pbrt does); rows are stored bottom to top |
//! | OpenEXR | the `exr` crate | linear; the first layer with `R G B` channels, else a `Y` channel (grey) |
//!
//! The format is told by the file's first bytes, not its extension. Texels
//! are stored row 0 at the top whatever the file's row order (TGA files may
//! run either way; the `image` crate honours the origin bit). Float texels
//! must be finite (a NaN or infinity is an error); negative ones are clamped
//! to 0. [`load`]'s error is a message meant to follow the file's name, as
//! every caller writes it.
//!
//! A texture path is relative to the file that names it. When the file is
//! missing, an image with the same stem and another supported extension beside
//! it is used instead (exporters often convert `.tga` to `.png` without
//! editing the MTL); the caller reports this as a warning. Paths written with
//! backslashes are tried with slashes too.

use crate::math::Vec3;
use crate::scene::Texture;
use std::io::Cursor;
use std::path::{Path, PathBuf};

/// Image file extensions the loader can decode.
pub(crate) const EXTENSIONS: [&str; 6] = ["png", "jpg", "jpeg", "tga", "pfm", "exr"];

/// Where a texture named in an MTL file was found.
#[derive(Debug, PartialEq)]
pub(crate) enum Resolved {
    /// The named file exists.
    Found(PathBuf),
    /// The named file is missing; this same-stem image beside it exists.
    Substitute(PathBuf),
    /// Nothing usable.
    Missing(PathBuf),
}

/// Find the texture `name` (as written after `map_Kd`) relative to directory `dir`.
///
/// MTL texture statements may carry options (`map_Kd -bm 1 wood.png`), so when
/// the whole string does not name a file its last word is tried as well.
pub(crate) fn resolve(dir: &Path, name: &str) -> Resolved {
    let mut candidates = vec![name.to_string()];
    if let Some(last) = name.split_whitespace().last() {
        if last != name {
            candidates.push(last.to_string());
        }
    }
    for c in candidates.clone() {
        if c.contains('\\') {
            candidates.push(c.replace('\\', "/"));
        }
    }
    let paths: Vec<PathBuf> = candidates.iter().map(|c| dir.join(c)).collect();
    if let Some(p) = paths.iter().find(|p| p.is_file()) {
        return Resolved::Found(p.clone());
    }
    for p in &paths {
        if let Some(s) = same_stem(p) {
            return Resolved::Substitute(s);
        }
    }
    Resolved::Missing(paths.last().cloned().unwrap_or_else(|| dir.join(name)))
}

/// An existing image beside `path` with the same stem and another supported extension.
fn same_stem(path: &Path) -> Option<PathBuf> {
    let stem = path.file_stem()?.to_str()?;
    let dir = path.parent()?;
    let mut found: Vec<PathBuf> = std::fs::read_dir(if dir.as_os_str().is_empty() {
        Path::new(".")
    } else {
        dir
    })
    .ok()?
    .filter_map(|e| e.ok().map(|e| e.path()))
    .filter(|p| {
        p.is_file()
            && p.file_stem().and_then(|s| s.to_str()) == Some(stem)
            && p.extension()
                .and_then(|e| e.to_str())
                .is_some_and(|e| EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
    })
    .collect();
    found.sort();
    found.into_iter().next()
}

/// Decode an 8-bit sRGB code to linear (IEC 61966-2-1 decoding curve).
pub(crate) fn srgb_to_linear(code: u8) -> f32 {
    let c = code as f64 / 255.0;
    let l = if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    };
    l as f32
}

/// Decode an sRGB value in [0, 1] to linear.
fn srgb_to_linear_f(c: f32) -> f32 {
    if c <= 0.04045 {
        c / 12.92
    } else {
        ((c + 0.055) / 1.055).powf(2.4)
    }
}

/// The linear values of all 256 codes.
fn srgb_table() -> [f32; 256] {
    std::array::from_fn(|i| srgb_to_linear(i as u8))
}

/// The most texels a float image may have (2^28, 3 GiB as `Vec3`): a header
/// that claims more is taken as corrupt before anything is allocated.
const MAX_TEXELS: u64 = 1 << 28;

/// Most texels an OpenEXR file may claim per byte of the file (see [`exr`]).
const EXR_TEXELS_PER_BYTE: u64 = 4096;

/// Read an image file (format from its content) into a linear-RGB texture.
/// The error says what is wrong, without the file's name (callers put it in
/// front).
pub(crate) fn load(path: &Path) -> Result<Texture, String> {
    load_encoded(path, true)
}

/// [`load`], with 8- and 16-bit codes taken as linear (`code / max`) when
/// `srgb` is false: pbrt-v4's `linear` encoding, its default for float
/// textures of non-PNG files and for normal maps.
pub(crate) fn load_encoded(path: &Path, srgb: bool) -> Result<Texture, String> {
    let bytes = super::input::read(path).map_err(|e| e.to_string())?;
    let (width, height, texels) = if is_pfm(&bytes) {
        pfm(&bytes)?
    } else if bytes.starts_with(&EXR_MAGIC) {
        exr(&bytes)?
    } else {
        srgb_image(&bytes, path, srgb)?
    };
    if width == 0 || height == 0 {
        return Err("the image is empty".into());
    }
    Ok(Texture {
        path: path.display().to_string(),
        width,
        height,
        texels,
    })
}

/// Width, height and texels (row 0 at the top).
type Decoded = (u32, u32, Vec<Vec3>);

/// An 8- or 16-bit image through the `image` crate, sRGB-decoded (a float one,
/// which the enabled formats do not produce, as it is). The format
/// is told by the content, or by `path`'s extension where the content has no
/// signature (TGA).
fn srgb_image(bytes: &[u8], path: &Path, srgb: bool) -> Result<Decoded, String> {
    let mut reader = image::ImageReader::new(Cursor::new(bytes));
    if let Ok(format) = image::ImageFormat::from_path(path) {
        reader.set_format(format);
    }
    let reader = reader.with_guessed_format().map_err(|e| e.to_string())?;
    let Some(format) = reader.format() else {
        return Err("not an image format this renderer reads (PNG, JPEG, TGA, PFM, OpenEXR)".into());
    };
    // The size from the header first (`imagesize` reads it without decoding,
    // even from a file cut short after its header), so that a file claiming
    // billions of texels is refused before anything is allocated for it.
    let header = imagesize::blob_size(bytes)
        .ok()
        .map(|s| (s.width as u64, s.height as u64));
    let header = header.or_else(|| {
        let mut r = image::ImageReader::new(Cursor::new(bytes));
        r.set_format(format);
        r.into_dimensions().ok().map(|(w, h)| (u64::from(w), u64::from(h)))
    });
    if let Some((w, h)) = header {
        if w.saturating_mul(h) > MAX_TEXELS {
            return Err(format!(
                "the image is {w}×{h} texels, more than the {MAX_TEXELS} a texture may have"
            ));
        }
    }
    let img = reader.decode().map_err(|e| e.to_string())?;
    let (width, height) = (img.width(), img.height());
    let color = img.color();
    let texels = if matches!(color, image::ColorType::Rgb32F | image::ColorType::Rgba32F) {
        // Float data is linear already.
        img.into_rgb32f()
            .pixels()
            .map(|p| Vec3::new(p[0], p[1], p[2]).max(Vec3::ZERO))
            .collect()
    } else if !srgb {
        img.into_rgb32f()
            .pixels()
            .map(|p| Vec3::new(p[0], p[1], p[2]).clamp(Vec3::ZERO, Vec3::ONE))
            .collect()
    } else if color.bytes_per_pixel() == color.channel_count() {
        let table = srgb_table();
        img.into_rgb8()
            .pixels()
            .map(|p| Vec3::new(table[p[0] as usize], table[p[1] as usize], table[p[2] as usize]))
            .collect()
    } else {
        img.into_rgb32f()
            .pixels()
            .map(|p| Vec3::new(srgb_to_linear_f(p[0]), srgb_to_linear_f(p[1]), srgb_to_linear_f(p[2])))
            .collect()
    };
    Ok((width, height, texels))
}

/// Whether `bytes` start like a PFM file (`PF` or `Pf` and whitespace).
fn is_pfm(bytes: &[u8]) -> bool {
    matches!(bytes, [b'P', b'F' | b'f', w, ..] if w.is_ascii_whitespace())
}

/// A float texel checked: finite, negatives clamped to 0.
fn float_texel(c: Vec3, x: usize, y: usize) -> Result<Vec3, String> {
    if !c.is_finite() {
        return Err(format!("texel ({x}, {y}) is NaN or infinite"));
    }
    Ok(c.max(Vec3::ZERO))
}

/// A Portable Float Map.
fn pfm(bytes: &[u8]) -> Result<Decoded, String> {
    // Header: four whitespace-separated words, then one whitespace byte.
    let mut pos = 0;
    let mut word = || -> Result<&str, String> {
        while bytes.get(pos).is_some_and(u8::is_ascii_whitespace) {
            pos += 1;
        }
        let start = pos;
        while bytes.get(pos).is_some_and(|b| !b.is_ascii_whitespace()) {
            pos += 1;
        }
        if start == pos || pos >= bytes.len() {
            return Err("truncated PFM header".into());
        }
        std::str::from_utf8(&bytes[start..pos]).map_err(|_| "malformed PFM header".to_string())
    };
    let channels = if word()? == "PF" { 3 } else { 1 };
    let dim = |w: &str, what: &str| -> Result<u32, String> {
        w.parse::<u32>()
            .ok()
            .filter(|&d| d > 0)
            .ok_or_else(|| format!("PFM {what} `{w}` is not a positive integer"))
    };
    let width = dim(word()?, "width")?;
    let height = dim(word()?, "height")?;
    let scale_word = word()?;
    let scale: f32 = scale_word
        .parse()
        .ok()
        .filter(|s: &f32| s.is_finite() && *s != 0.0)
        .ok_or_else(|| format!("PFM scale `{scale_word}` is not a finite non-zero number"))?;
    // One whitespace byte ends the header (`\r\n` counts as one).
    if bytes.get(pos) == Some(&b'\r') && bytes.get(pos + 1) == Some(&b'\n') {
        pos += 1;
    }
    pos += 1;

    let (w, h) = (width as usize, height as usize);
    let texels = width as u64 * height as u64;
    if texels > MAX_TEXELS {
        return Err(format!("PFM image {width}×{height} is too large"));
    }
    let need = texels as usize * channels * 4;
    let data = bytes.get(pos..).unwrap_or_default();
    if data.len() < need {
        return Err(format!(
            "truncated PFM: {width}×{height}×{channels} floats need {need} bytes of pixel data, the file has {}",
            data.len()
        ));
    }
    let little = scale < 0.0;
    let k = scale.abs();
    let mut floats = data[..need].chunks_exact(4).map(|b| {
        let a = [b[0], b[1], b[2], b[3]];
        k * if little {
            f32::from_le_bytes(a)
        } else {
            f32::from_be_bytes(a)
        }
    });
    let mut out = vec![Vec3::ZERO; w * h];
    // File rows run bottom to top.
    for row in (0..h).rev() {
        for x in 0..w {
            let c = if channels == 3 {
                let r = floats.next().unwrap_or(f32::NAN);
                let g = floats.next().unwrap_or(f32::NAN);
                Vec3::new(r, g, floats.next().unwrap_or(f32::NAN))
            } else {
                Vec3::splat(floats.next().unwrap_or(f32::NAN))
            };
            out[row * w + x] = float_texel(c, x, row)?;
        }
    }
    Ok((width, height, out))
}

/// The first four bytes of an OpenEXR file.
const EXR_MAGIC: [u8; 4] = [0x76, 0x2f, 0x31, 0x01];

/// An OpenEXR image: the first layer with `R G B` channels, else with `Y`.
fn exr(bytes: &[u8]) -> Result<Decoded, String> {
    use ::exr::prelude::traits::*;
    let meta = ::exr::meta::MetaData::read_from_buffered(Cursor::new(bytes), false).map_err(|e| e.to_string())?;
    let has = |h: &::exr::meta::header::Header, c: &str| h.channels.list.iter().any(|d| d.name.eq(c));
    let rgb = meta.headers.iter().any(|h| has(h, "R") && has(h, "G") && has(h, "B"));
    let grey = meta.headers.iter().find(|h| has(h, "Y"));
    let header = if rgb {
        meta.headers.iter().find(|h| has(h, "R") && has(h, "G") && has(h, "B"))
    } else {
        grey
    };
    let Some(header) = header else {
        let names: Vec<String> = meta
            .headers
            .iter()
            .flat_map(|h| h.channels.list.iter().map(|c| c.name.to_string()))
            .collect();
        return Err(format!(
            "OpenEXR image has no `R G B` or `Y` channels (it has {})",
            names.join(", ")
        ));
    };
    let (w, h) = (header.layer_size.width(), header.layer_size.height());
    if (w as u64).saturating_mul(h as u64) > MAX_TEXELS {
        return Err(format!("OpenEXR image {w}×{h} is too large"));
    }
    // Compressed data may claim far more texels than its bytes could hold:
    // the decoder would allocate and fill them all (a 455-byte file the
    // fuzzer found claimed over 100 million). Real images compress a few
    // times, a constant one perhaps a thousand; more is refused.
    let most = (bytes.len() as u64).saturating_mul(EXR_TEXELS_PER_BYTE).max(1 << 20);
    if (w as u64).saturating_mul(h as u64) > most {
        return Err(format!(
            "OpenEXR image {w}×{h} cannot be held in a file of {} bytes (corrupt header)",
            bytes.len()
        ));
    }
    let (width, height) = (
        u32::try_from(w).map_err(|_| "OpenEXR image too wide")?,
        u32::try_from(h).map_err(|_| "OpenEXR image too tall")?,
    );
    let texels: Vec<Vec3> = if rgb {
        let image = read()
            .no_deep_data()
            .largest_resolution_level()
            .rgb_channels(
                |size, _| (size.width(), vec![Vec3::ZERO; size.area()]),
                |(w, px): &mut (usize, Vec<Vec3>), at, (r, g, b): (f32, f32, f32)| {
                    if let Some(t) = px.get_mut(at.y() * *w + at.x()) {
                        *t = Vec3::new(r, g, b);
                    }
                },
            )
            .first_valid_layer()
            .all_attributes()
            .from_buffered(Cursor::new(bytes))
            .map_err(|e| e.to_string())?;
        image.layer_data.channel_data.pixels.1
    } else {
        let image = read()
            .no_deep_data()
            .largest_resolution_level()
            .specific_channels()
            .required("Y")
            .collect_pixels(
                |size, _| (size.width(), vec![Vec3::ZERO; size.area()]),
                |(w, px): &mut (usize, Vec<Vec3>), at, (y,): (f32,)| {
                    if let Some(t) = px.get_mut(at.y() * *w + at.x()) {
                        *t = Vec3::splat(y);
                    }
                },
            )
            .first_valid_layer()
            .all_attributes()
            .from_buffered(Cursor::new(bytes))
            .map_err(|e| e.to_string())?;
        image.layer_data.channel_data.pixels.1
    };
    if texels.len() != w * h {
        return Err("OpenEXR layer size disagrees with its header".into());
    }
    let texels = texels
        .into_iter()
        .enumerate()
        .map(|(i, c)| float_texel(c, i % w.max(1), i / w.max(1)))
        .collect::<Result<_, _>>()?;
    Ok((width, height, texels))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn srgb_decoding_hits_the_curve() {
        assert_eq!(srgb_to_linear(0), 0.0);
        assert!((srgb_to_linear(255) - 1.0).abs() < 1e-6);
        // sRGB 0.5 (code 128 ≈ 0.50196) is about 0.2158 linear.
        assert!((srgb_to_linear(128) - 0.21586).abs() < 1e-4);
        // Monotone.
        assert!((1..=255u8).all(|c| srgb_to_linear(c) > srgb_to_linear(c - 1)));
    }

    #[test]
    fn resolve_finds_the_file_a_substitute_or_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(d.join("wood.png"), b"x").unwrap();
        assert_eq!(resolve(d, "wood.png"), Resolved::Found(d.join("wood.png")));
        assert_eq!(resolve(d, "-bm 1 wood.png"), Resolved::Found(d.join("wood.png")));
        assert_eq!(resolve(d, "wood.tga"), Resolved::Substitute(d.join("wood.png")));
        assert_eq!(resolve(d, "stone.png"), Resolved::Missing(d.join("stone.png")));
        std::fs::write(d.join("sky.exr"), b"x").unwrap();
        assert_eq!(resolve(d, "sky.pfm"), Resolved::Substitute(d.join("sky.exr")));
    }

    /// A PFM file of `w × h` texels given row 0 at the top, written bottom row first.
    fn pfm_bytes(w: usize, h: usize, grey: bool, scale: f32, texels: &[Vec3]) -> Vec<u8> {
        let tag = if grey { "Pf" } else { "PF" };
        let mut out = format!("{tag}\n{w} {h}\n{scale}\n").into_bytes();
        for row in (0..h).rev() {
            for c in &texels[row * w..(row + 1) * w] {
                let values: &[f32] = if grey { &[c.x] } else { &[c.x, c.y, c.z] };
                for &v in values {
                    let v = v / scale.abs();
                    out.extend(if scale < 0.0 { v.to_le_bytes() } else { v.to_be_bytes() });
                }
            }
        }
        out
    }

    /// Distinct texels: `(x, y)` at the top-left origin becomes `(x + 1, y + 1, x·y) / 8`.
    fn pattern(w: usize, h: usize) -> Vec<Vec3> {
        (0..w * h)
            .map(|i| {
                let (x, y) = ((i % w) as f32, (i / w) as f32);
                Vec3::new(x + 1.0, y + 1.0, x * y) / 8.0
            })
            .collect()
    }

    #[test]
    fn pfm_round_trips_in_both_byte_orders_colour_and_grey() {
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (5, 3);
        let colour = pattern(w, h);
        let grey: Vec<Vec3> = colour.iter().map(|c| Vec3::splat(c.x + c.y)).collect();
        for (scale, is_grey) in [
            (-1.0, false),
            (1.0, false),
            (-1.0, true),
            (1.0, true),
            (-2.0, false),
            (4.0, true),
        ] {
            let want = if is_grey { &grey } else { &colour };
            let p = dir.path().join("t.pfm");
            std::fs::write(&p, pfm_bytes(w, h, is_grey, scale, want)).unwrap();
            let t = load(&p).unwrap_or_else(|e| panic!("scale {scale}: {e}"));
            assert_eq!((t.width, t.height), (w as u32, h as u32));
            assert_eq!(&t.texels, want, "scale {scale}, grey {is_grey}");
            assert_eq!(t.path, p.display().to_string());
        }
        // `\r\n` after the scale, and negative texels clamped to 0.
        let mut odd = colour.clone();
        odd[3] = Vec3::new(-1.0, 0.5, -0.0);
        let bytes = pfm_bytes(w, h, false, -1.0, &odd);
        let at = bytes.windows(3).position(|w| w == b"-1\n").unwrap() + 2;
        let mut crlf = bytes[..at].to_vec();
        crlf.push(b'\r');
        crlf.extend(&bytes[at..]);
        std::fs::write(dir.path().join("c.pfm"), crlf).unwrap();
        let t = load(&dir.path().join("c.pfm")).unwrap();
        assert_eq!(t.texels[3], Vec3::new(0.0, 0.5, 0.0));
        assert_eq!(t.texels[4], colour[4]);
    }

    #[test]
    fn bad_pfm_files_are_errors() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("b.pfm");
        let full = pfm_bytes(4, 2, false, -1.0, &pattern(4, 2));
        for cut in 0..full.len() {
            std::fs::write(&p, &full[..cut]).unwrap();
            let e = load(&p).err().unwrap_or_else(|| panic!("cut {cut} loaded"));
            assert!(cut < 3 || e.contains("PFM"), "cut {cut}: {e}");
        }
        std::fs::write(&p, &full[..full.len() - 1]).unwrap();
        let e = load(&p).unwrap_err();
        assert!(
            e.contains("truncated") && e.contains("96 bytes") && e.contains("95"),
            "{e}"
        );
        let mut nan = pattern(4, 2);
        nan[5].y = f32::NAN;
        for (bytes, want) in [
            (pfm_bytes(4, 2, false, -1.0, &nan), "texel (1, 1) is NaN"),
            (b"PF\n0 2\n-1\n".to_vec(), "width `0`"),
            (b"PF\n4 -2\n-1\n".to_vec(), "height `-2`"),
            (b"PF\n4 2\n0\n".to_vec(), "scale `0`"),
            (b"PF\n4 2\nnan\n".to_vec(), "scale `nan`"),
            (b"PF\n99999 99999\n-1\n".to_vec(), "too large"),
        ] {
            std::fs::write(&p, bytes).unwrap();
            let e = load(&p).unwrap_err();
            assert!(e.contains(want), "{want}: {e}");
        }
    }

    #[test]
    fn exr_rgb_and_grey_read_back() {
        use ::exr::prelude::{
            AnyChannel, AnyChannels, Encoding, FlatSamples, Image, Layer, LayerAttributes, SmallVec, WritableImage,
        };
        let dir = tempfile::tempdir().unwrap();
        let (w, h) = (6, 4);
        let want = pattern(w, h);
        let write = |name: &str, channels: Vec<AnyChannel<FlatSamples>>| {
            let layer = Layer::new(
                (w, h),
                LayerAttributes::default(),
                Encoding::SMALL_LOSSLESS,
                AnyChannels::sort(SmallVec::from_vec(channels)),
            );
            let p = dir.path().join(name);
            Image::from_layer(layer).write().to_file(&p).unwrap();
            p
        };
        let plane = |f: fn(&Vec3) -> f32| FlatSamples::F32(want.iter().map(f).collect());
        let rgb = write(
            "rgb.exr",
            vec![
                AnyChannel::new("R", plane(|c| c.x)),
                AnyChannel::new("G", plane(|c| c.y)),
                AnyChannel::new("B", plane(|c| c.z)),
                AnyChannel::new("A", plane(|_| 0.25)),
            ],
        );
        let t = load(&rgb).unwrap();
        assert_eq!((t.width, t.height), (w as u32, h as u32));
        assert_eq!(t.texels, want);

        let grey = write("y.exr", vec![AnyChannel::new("Y", plane(|c| c.x))]);
        let t = load(&grey).unwrap();
        assert!(t.texels.iter().zip(&want).all(|(t, c)| *t == Vec3::splat(c.x)));

        let other = write("z.exr", vec![AnyChannel::new("Z", plane(|c| c.x))]);
        let e = load(&other).unwrap_err();
        assert!(e.contains("no `R G B` or `Y`") && e.contains('Z'), "{e}");

        // Cut short anywhere: an error, never a panic.
        let full = std::fs::read(&rgb).unwrap();
        let p = dir.path().join("cut.exr");
        for cut in (4..full.len()).step_by(7) {
            std::fs::write(&p, &full[..cut]).unwrap();
            assert!(load(&p).is_err(), "cut {cut} loaded");
        }
    }

    /// An uncompressed 24-bit TGA of 2×2 texels, `top_left` origin or bottom-left;
    /// `rows` are given top first.
    fn tga(top_left: bool, rows: [[[u8; 3]; 2]; 2]) -> Vec<u8> {
        let mut out = vec![0u8, 0, 2, 0, 0, 0, 0, 0, 0, 0, 0, 0, 2, 0, 2, 0, 24];
        out.push(if top_left { 0x20 } else { 0 });
        let order: Vec<usize> = if top_left { vec![0, 1] } else { vec![1, 0] };
        for r in order {
            for [red, green, blue] in rows[r] {
                out.extend([blue, green, red]);
            }
        }
        out
    }

    #[test]
    fn tga_rows_come_out_top_first_for_either_origin() {
        let dir = tempfile::tempdir().unwrap();
        let rows = [[[255, 0, 0], [0, 255, 0]], [[0, 0, 255], [255, 255, 255]]];
        for top_left in [true, false] {
            let p = dir.path().join("t.tga");
            std::fs::write(&p, tga(top_left, rows)).unwrap();
            let t = load(&p).unwrap();
            assert_eq!((t.width, t.height), (2, 2));
            assert_eq!(
                t.texels,
                vec![Vec3::X, Vec3::Y, Vec3::Z, Vec3::ONE],
                "top_left {top_left}"
            );
        }
    }

    #[test]
    fn sixteen_bit_png_is_srgb_decoded_and_garbage_is_an_error() {
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("16.png");
        let img =
            image::ImageBuffer::<image::Rgb<u16>, _>::from_raw(2, 1, vec![0u16, 32896, 65535, 65535, 0, 0]).unwrap();
        img.save(&p).unwrap();
        let t = load(&p).unwrap();
        assert_eq!(t.texels[0].x, 0.0);
        assert!((t.texels[0].y - srgb_to_linear(128)).abs() < 1e-5, "{:?}", t.texels[0]);
        assert!((t.texels[0].z - 1.0).abs() < 1e-6 && (t.texels[1].x - 1.0).abs() < 1e-6);
        std::fs::write(&p, b"not an image at all").unwrap();
        let e = load(&p).unwrap_err();
        assert!(e.to_lowercase().contains("png"), "{e}");
        let q = dir.path().join("data.bin");
        std::fs::write(&q, b"not an image at all").unwrap();
        let e = load(&q).unwrap_err();
        assert!(e.contains("not an image format"), "{e}");
        let e = load(&dir.path().join("gone.png")).unwrap_err();
        assert!(!e.is_empty());
    }

    #[test]
    fn country_kitchen_tga_matches_its_raw_bytes() {
        let Some(root) = super::super::shared_scenes() else {
            eprintln!("skipping: no shared scenes folder");
            return;
        };
        let p = root.join("country-kitchen/pbrt/textures/Tea-Towel.tga");
        let Ok(raw) = std::fs::read(&p) else {
            eprintln!("skipping: no {}", p.display());
            return;
        };
        // Uncompressed true colour, 24 bits, top-left origin (descriptor bit 5).
        assert_eq!((raw[2], raw[16], raw[17] & 0x30), (2, 24, 0x20));
        let w = u16::from_le_bytes([raw[12], raw[13]]) as usize;
        let h = u16::from_le_bytes([raw[14], raw[15]]) as usize;
        let start = 18 + raw[0] as usize;
        let t = load(&p).unwrap();
        assert_eq!((t.width as usize, t.height as usize), (w, h));
        for (x, y) in [(0, 0), (w - 1, 0), (0, h - 1), (w / 2, h / 3), (w - 1, h - 1)] {
            let b = &raw[start + (y * w + x) * 3..][..3];
            let want = Vec3::new(srgb_to_linear(b[2]), srgb_to_linear(b[1]), srgb_to_linear(b[0]));
            assert_eq!(t.texels[y * w + x], want, "({x}, {y})");
        }
    }

    #[test]
    fn tungsten_reference_exr_loads_like_its_png() {
        let Some(root) = super::super::shared_scenes() else {
            eprintln!("skipping: no shared scenes folder");
            return;
        };
        let dir = root.join("country-kitchen/pbrt");
        if !dir.join("TungstenRender.exr").is_file() {
            eprintln!("skipping: no {}", dir.display());
            return;
        }
        // A PIZ-compressed HDR render and its 8-bit PNG: same size, and the
        // same picture (the PNG is the EXR tone-mapped, so compare the order
        // of brightness of two regions rather than values).
        let exr = load(&dir.join("TungstenRender.exr")).unwrap();
        let png = load(&dir.join("TungstenRender.png")).unwrap();
        assert_eq!((exr.width, exr.height), (png.width, png.height));
        assert!(exr.texels.iter().all(|c| c.is_finite() && c.min_element() >= 0.0));
        let mean = |t: &Texture, top: bool| {
            let h = t.height as usize / 2;
            let rows = if top { 0..h } else { h..2 * h };
            let row_len = t.width as usize;
            t.texels[rows.start * row_len..rows.end * row_len]
                .iter()
                .map(|c| c.x + c.y + c.z)
                .sum::<f32>()
        };
        assert_eq!(
            mean(&exr, true) > mean(&exr, false),
            mean(&png, true) > mean(&png, false)
        );
    }

    #[test]
    fn breakfast_room_skydome_pfm_loads() {
        let Some(root) = super::super::shared_scenes() else {
            eprintln!("skipping: no shared scenes folder");
            return;
        };
        let p = root.join("breakfast-room/pbrt/textures/Skydome.pfm");
        let Ok(raw) = std::fs::read(&p) else {
            eprintln!("skipping: no {}", p.display());
            return;
        };
        let t = load(&p).unwrap();
        assert_eq!((t.width, t.height), (512, 512));
        assert!(t.texels.iter().all(|c| c.is_finite() && c.min_element() >= 0.0));
        assert!(t.texels.iter().any(|c| c.min_element() > 0.0));
        // The file's first texel is the bottom-left one (little endian: scale -1).
        let data = &raw[raw.len() - 512 * 512 * 12..];
        let f = |i: usize| f32::from_le_bytes([data[4 * i], data[4 * i + 1], data[4 * i + 2], data[4 * i + 3]]);
        assert_eq!(t.texels[511 * 512], Vec3::new(f(0), f(1), f(2)));
        let last = 512 * 512 * 3 - 3;
        assert_eq!(t.texels[511], Vec3::new(f(last), f(last + 1), f(last + 2)));
    }
}
