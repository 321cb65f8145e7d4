//! Diffuse textures (`map_Kd`): 8-bit sRGB images (PNG, JPEG, TGA) read with
//! the `image` crate and decoded to linear RGB, and the look-up of a texture
//! file named in an MTL file.
//!
//! A texture path is relative to the MTL file that names it. When the file is
//! missing, an image with the same stem and another supported extension beside
//! it is used instead (exporters often convert `.tga` to `.png` without
//! editing the MTL); the caller reports this as a warning. Paths written with
//! backslashes are tried with slashes too.

use crate::math::Vec3;
use crate::scene::Texture;
use std::path::{Path, PathBuf};

/// Image file extensions the loader can decode.
pub(crate) const EXTENSIONS: [&str; 4] = ["png", "jpg", "jpeg", "tga"];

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

/// The linear values of all 256 codes.
fn srgb_table() -> [f32; 256] {
    std::array::from_fn(|i| srgb_to_linear(i as u8))
}

/// Read an image file (format from its content) into a linear-RGB texture.
/// The error is a message for a warning or an error naming the file.
pub(crate) fn load(path: &Path) -> Result<Texture, String> {
    let reader = image::ImageReader::open(path).map_err(|e| e.to_string())?;
    let reader = reader.with_guessed_format().map_err(|e| e.to_string())?;
    let img = reader.decode().map_err(|e| e.to_string())?.to_rgb8();
    let (width, height) = img.dimensions();
    if width == 0 || height == 0 {
        return Err("the image is empty".into());
    }
    let table = srgb_table();
    let texels = img
        .pixels()
        .map(|p| Vec3::new(table[p[0] as usize], table[p[1] as usize], table[p[2] as usize]))
        .collect();
    Ok(Texture {
        path: path.display().to_string(),
        width,
        height,
        texels,
    })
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
    }
}
