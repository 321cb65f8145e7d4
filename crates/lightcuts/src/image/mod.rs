//! Images: the film the renderer fills, and writing it out.
//!
//! An [`Image`] is linear RGB in `f32`, row-major with row 0 at the top. It is
//! written as
//!
//! | format | function | contents |
//! |---|---|---|
//! | OpenEXR (`.exr`) | [`write_exr`] | linear `R`, `G`, `B` as 32-bit float, plus one 32-bit float channel per AOV (e.g. `cut_size`), ZIP (lossless) |
//! | PNG (`.png`) | [`write_png`] | 8-bit sRGB: each channel scaled by 2^exposure, clamped to \[0, 1\], sRGB transfer function |
//!
//! [`write_image`] picks the format from the file's extension, and
//! [`ImageFormat::from_path`] lets a front end reject an unsupported name
//! before any rendering is done; [`check_writable`] checks that the file's
//! directory accepts new files. [`read_exr`] reads an EXR back (tests, tools).
//! [`false_colour`] turns a per-pixel cut size into a heat map (diagnostics).
//!
//! Every write is atomic: the file is written to a temporary file in the same
//! directory and renamed over the target only once it is complete, so a
//! failure (bad data, full disk, unwritable directory) leaves no file behind
//! and never a truncated one. Errors name the file.
//!
//! ```no_run
//! use lightcuts::image::{write_image, Image};
//! let image = Image::new(4, 2);
//! let cut_size = vec![1.0f32; 8];
//! write_image("out.exr".as_ref(), &image, 0.0, &[("cut_size", &cut_size)]).unwrap();
//! ```

mod diagnostics;
mod exr_file;
mod png_file;

pub use self::diagnostics::false_colour;
pub use self::exr_file::{read_exr, write_exr, NamedChannels};
pub use self::png_file::{srgb_encode, write_png};

use crate::error::{Error, Result};
use crate::math::Vec3;
use std::fs::File;
use std::path::Path;

/// A linear-RGB image, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height` pixels.
    pub pixels: Vec<Vec3>,
}

impl Image {
    /// A black image of `width × height` pixels.
    pub fn new(width: u32, height: u32) -> Self {
        Image {
            width,
            height,
            pixels: vec![Vec3::ZERO; width as usize * height as usize],
        }
    }
    /// Number of pixels, `width × height`.
    pub fn len(&self) -> usize {
        self.width as usize * self.height as usize
    }
    /// True when the image has no pixel.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// Pixel at column `x`, row `y` (row 0 at the top).
    pub fn get(&self, x: u32, y: u32) -> Vec3 {
        self.pixels[y as usize * self.width as usize + x as usize]
    }
}

/// The output formats, chosen by file extension.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ImageFormat {
    /// OpenEXR, linear float (`.exr`).
    Exr,
    /// PNG, 8-bit sRGB (`.png`).
    Png,
}

/// The extensions [`ImageFormat::from_path`] accepts, for messages.
pub const SUPPORTED_EXTENSIONS: &str = ".exr, .png";

impl ImageFormat {
    /// The format of `path` from its extension (case-insensitive); an
    /// [`Error::Image`] naming the file and the supported extensions otherwise.
    pub fn from_path(path: &Path) -> Result<Self> {
        let ext = path.extension().and_then(|e| e.to_str()).map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("exr") => Ok(ImageFormat::Exr),
            Some("png") => Ok(ImageFormat::Png),
            _ => Err(Error::Image {
                path: path.into(),
                msg: format!("unsupported image file extension (supported: {SUPPORTED_EXTENSIONS})"),
            }),
        }
    }
}

/// Write `image` to `path` in the format its extension names: EXR (with the
/// AOVs as extra channels; `exposure` is not applied) or PNG (`exposure`
/// applied; AOVs are not stored).
pub fn write_image(path: &Path, image: &Image, exposure: f32, aovs: &[(&str, &[f32])]) -> Result<()> {
    match ImageFormat::from_path(path)? {
        ImageFormat::Exr => write_exr(path, image, aovs),
        ImageFormat::Png => write_png(path, image, exposure),
    }
}

/// Check that a new file can be created next to `path` (in its directory) by
/// creating and removing a temporary file there. Used by front ends to fail
/// before a long render rather than after it.
pub fn check_writable(path: &Path) -> Result<()> {
    let tmp = temp_file_for(path)?;
    tmp.close().map_err(|e| Error::io(path, e))
}

/// The directory `path` will be written in (`.` for a bare file name).
fn parent_dir(path: &Path) -> &Path {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    }
}

/// A new temporary file in the directory of `path`, readable like a normal
/// file once renamed (mode 0666 minus the umask on Unix).
fn temp_file_for(path: &Path) -> Result<tempfile::NamedTempFile> {
    let mut builder = tempfile::Builder::new();
    builder.prefix(".lightcuts-").suffix(".tmp");
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    builder
        .tempfile_in(parent_dir(path))
        .map_err(|e| Error::io(path, without_temp_path(e)))
}

/// tempfile's errors end in ` at path "<random temporary name>"`; the user
/// needs only the operating system's reason (the caller names the real file).
fn without_temp_path(e: std::io::Error) -> std::io::Error {
    let text = e.to_string();
    match text.rfind(" at path ") {
        Some(i) => std::io::Error::new(e.kind(), text[..i].to_string()),
        None => e,
    }
}

/// Write a file atomically: `fill` writes the whole contents into a temporary
/// file in the same directory, which is then renamed to `path`. On any error
/// the temporary file is removed and `path` is left as it was.
pub(crate) fn write_atomic(path: &Path, fill: impl FnOnce(&mut File) -> Result<()>) -> Result<()> {
    let mut tmp = temp_file_for(path)?;
    fill(tmp.as_file_mut())?;
    tmp.as_file().sync_all().map_err(|e| Error::io(path, e))?;
    tmp.persist(path).map_err(|e| Error::io(path, e.error))?;
    Ok(())
}

/// Write `bytes` to `path` atomically (for small side files such as statistics).
pub fn write_file_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    use std::io::Write;
    write_atomic(path, |f| f.write_all(bytes).map_err(|e| Error::io(path, e)))
}

/// Check that `image` holds `width × height` pixels and each AOV as many values.
fn check_sizes(path: &Path, image: &Image, aovs: &[(&str, &[f32])]) -> Result<()> {
    let bad = |msg: String| Err(Error::Image { path: path.into(), msg });
    if image.width == 0 || image.height == 0 {
        return bad(format!(
            "cannot write an empty image ({}x{})",
            image.width, image.height
        ));
    }
    if image.pixels.len() != image.len() {
        return bad(format!(
            "image has {} pixels, expected {}x{} = {}",
            image.pixels.len(),
            image.width,
            image.height,
            image.len()
        ));
    }
    for (name, values) in aovs {
        if values.len() != image.len() {
            return bad(format!(
                "channel `{name}` has {} values, expected {}",
                values.len(),
                image.len()
            ));
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names_in(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn format_from_extension() {
        assert_eq!(ImageFormat::from_path(Path::new("a/b.exr")).unwrap(), ImageFormat::Exr);
        assert_eq!(ImageFormat::from_path(Path::new("b.PNG")).unwrap(), ImageFormat::Png);
        for bad in ["x.jpg", "x", "x.exr.bak", ".png"] {
            assert!(ImageFormat::from_path(Path::new(bad)).is_err(), "{bad}");
        }
    }

    #[test]
    fn unknown_extension_is_an_error_naming_the_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.tiff");
        let err = write_image(&path, &Image::new(2, 2), 0.0, &[]).unwrap_err().to_string();
        assert!(err.contains("out.tiff"), "{err}");
        assert!(err.contains(".exr") && err.contains(".png"), "{err}");
        assert!(names_in(dir.path()).is_empty());
    }

    #[test]
    fn unwritable_directory_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let missing = dir.path().join("no-such-dir");
        for name in ["out.exr", "out.png"] {
            let path = missing.join(name);
            let err = write_image(&path, &Image::new(2, 2), 0.0, &[]).unwrap_err().to_string();
            assert!(err.contains(name), "{err}");
            assert!(!err.contains(".lightcuts-"), "temporary name in `{err}`");
            assert!(check_writable(&path).is_err());
        }
        assert!(names_in(dir.path()).is_empty());
    }

    #[cfg(unix)]
    #[test]
    fn read_only_directory_leaves_nothing() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let ro = dir.path().join("ro");
        std::fs::create_dir(&ro).unwrap();
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o555)).unwrap();
        // Root ignores directory permissions; only check when the directory really is read-only.
        if File::create(ro.join("probe")).is_ok() {
            eprintln!("skipping: running with permissions that ignore a read-only directory");
            return;
        }
        let path = ro.join("out.png");
        assert!(check_writable(&path).is_err());
        assert!(write_png(&path, &Image::new(2, 2), 0.0).is_err());
        assert!(names_in(&ro).is_empty());
        std::fs::set_permissions(&ro, std::fs::Permissions::from_mode(0o755)).unwrap();
    }

    #[test]
    fn bad_sizes_leave_nothing() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.exr");
        let mut image = Image::new(3, 2);
        image.pixels.pop();
        assert!(write_exr(&path, &image, &[]).is_err());
        let image = Image::new(3, 2);
        let short = vec![0.0f32; 5];
        let err = write_exr(&path, &image, &[("cut_size", &short)])
            .unwrap_err()
            .to_string();
        assert!(err.contains("cut_size") && err.contains("out.exr"), "{err}");
        assert!(write_png(&dir.path().join("e.png"), &Image::new(0, 4), 0.0).is_err());
        assert!(names_in(dir.path()).is_empty());
    }

    #[test]
    fn check_writable_leaves_nothing() {
        let dir = tempfile::tempdir().unwrap();
        check_writable(&dir.path().join("out.exr")).unwrap();
        assert!(names_in(dir.path()).is_empty());
    }

    #[test]
    fn atomic_write_replaces_existing_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("stats.json");
        write_file_atomic(&path, b"old").unwrap();
        write_file_atomic(&path, b"new").unwrap();
        assert_eq!(std::fs::read(&path).unwrap(), b"new");
        assert_eq!(names_in(dir.path()), vec!["stats.json".to_string()]);
    }
}
