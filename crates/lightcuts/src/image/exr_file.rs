//! OpenEXR output and input: linear float RGB plus arbitrary extra float
//! channels (AOVs), one layer, scan lines in increasing order, ZIP
//! compression (lossless, so a file read back is bit-identical to the image
//! written, and the same image always gives the same bytes).

use super::{check_sizes, write_atomic, Image};
use crate::error::{Error, Result};
use crate::math::Vec3;
use ::exr::prelude::{
    read, AnyChannel, AnyChannels, Encoding, FlatSamples, Layer, LayerAttributes, ReadChannels, ReadLayers, SmallVec,
    Text, WritableImage,
};
use std::io::{BufReader, BufWriter, Write};

/// Extra channels of an image file: `(name, one value per pixel)`.
pub type NamedChannels = Vec<(String, Vec<f32>)>;
use std::path::Path;

/// Write `image` to `path` as an OpenEXR file with 32-bit float channels `R`,
/// `G`, `B` (linear, unscaled) and one 32-bit float channel per entry of
/// `aovs` (name, one value per pixel in the image's row-major order).
///
/// Fails with [`Error::Image`] (naming the file) when the sizes disagree or an
/// AOV name is empty, not ASCII-like, or repeats a channel; with
/// [`Error::Io`] when the file cannot be written. The write is atomic.
pub fn write_exr(path: &Path, image: &Image, aovs: &[(&str, &[f32])]) -> Result<()> {
    check_sizes(path, image, aovs)?;
    let bad = |msg: String| Error::Image { path: path.into(), msg };

    // Collect the channels: colour first, then the AOVs (exr sorts them by name).
    let plane = |f: fn(Vec3) -> f32| FlatSamples::F32(image.pixels.iter().map(|&p| f(p)).collect());
    let mut channels: Vec<AnyChannel<FlatSamples>> = vec![
        AnyChannel::new("R", plane(|p| p.x)),
        AnyChannel::new("G", plane(|p| p.y)),
        AnyChannel::new("B", plane(|p| p.z)),
    ];
    for (name, values) in aovs {
        let text = Text::new_or_none(name)
            .filter(|_| !name.is_empty() && name.len() < 256)
            .ok_or_else(|| bad(format!("`{name}` cannot be an EXR channel name")))?;
        if channels.iter().any(|c| c.name == text) {
            return Err(bad(format!("channel `{name}` given twice")));
        }
        let mut channel = AnyChannel::new(text, FlatSamples::F32(values.to_vec()));
        // An AOV is data, not colour: lossy codecs must not treat it perceptually.
        channel.quantize_linearly = true;
        channels.push(channel);
    }

    let size = (image.width as usize, image.height as usize);
    let encoding = Encoding::SMALL_LOSSLESS;
    let layer = Layer::new(
        size,
        LayerAttributes::default(),
        encoding,
        AnyChannels::sort(SmallVec::from_vec(channels)),
    );
    let exr_image = ::exr::prelude::Image::from_layer(layer);

    write_atomic(path, |file| {
        let mut out = BufWriter::new(file);
        exr_image
            .write()
            .to_buffered(&mut out)
            .map_err(|e| exr_error(path, e))?;
        out.flush().map_err(|e| Error::io(path, e))
    })
}

/// Read an OpenEXR file written by [`write_exr`] (or any single-part EXR with
/// `R`, `G`, `B` channels): the colour as an [`Image`], and every other
/// channel as `(name, values)` in the file's (alphabetical) channel order.
/// Channels of any sample type are converted to `f32`.
pub fn read_exr(path: &Path) -> Result<(Image, NamedChannels)> {
    let file = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
    let exr_image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .from_buffered(BufReader::new(file))
        .map_err(|e| exr_error(path, e))?;
    let layer = exr_image.layer_data;
    let (width, height) = (layer.size.0, layer.size.1);
    let n = width * height;

    let mut rgb: [Option<Vec<f32>>; 3] = [None, None, None];
    let mut aovs = Vec::new();
    for channel in layer.channel_data.list {
        let values: Vec<f32> = channel.sample_data.values_as_f32().collect();
        if values.len() != n {
            return Err(Error::Image {
                path: path.into(),
                msg: format!("channel `{}` is subsampled; not supported", channel.name),
            });
        }
        let name = channel.name.to_string();
        match name.as_str() {
            "R" => rgb[0] = Some(values),
            "G" => rgb[1] = Some(values),
            "B" => rgb[2] = Some(values),
            _ => aovs.push((name, values)),
        }
    }
    let [Some(r), Some(g), Some(b)] = rgb else {
        return Err(Error::Image {
            path: path.into(),
            msg: "the file has no R, G and B channels".into(),
        });
    };
    let pixels = (0..n).map(|i| Vec3::new(r[i], g[i], b[i])).collect();
    let (width, height) = (dim(path, width)?, dim(path, height)?);
    Ok((Image { width, height, pixels }, aovs))
}

fn dim(path: &Path, v: usize) -> Result<u32> {
    u32::try_from(v).map_err(|_| Error::Image {
        path: path.into(),
        msg: format!("image dimension {v} too large"),
    })
}

/// An exr crate error as ours: I/O errors keep their kind, the rest become [`Error::Image`].
fn exr_error(path: &Path, e: ::exr::error::Error) -> Error {
    match e {
        ::exr::error::Error::Io(io) => Error::io(path, io),
        other => Error::Image {
            path: path.into(),
            msg: format!("OpenEXR: {other}"),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_image(width: u32, height: u32) -> Image {
        let pixels = (0..width * height)
            .map(|i| {
                let f = i as f32;
                Vec3::new(f * 0.25, 1.0 / (f + 1.0), -f + 1e-7 * f * f)
            })
            .collect();
        Image { width, height, pixels }
    }

    #[test]
    fn exr_round_trip_with_aov() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("rt.exr");
        let image = test_image(7, 5);
        let cut: Vec<f32> = (0..35).map(|i| (i * 3 % 11) as f32).collect();
        let alpha: Vec<f32> = (0..35).map(|i| i as f32 / 34.0).collect();
        write_exr(&path, &image, &[("cut_size", &cut), ("alpha", &alpha)]).unwrap();

        let (back, aovs) = read_exr(&path).unwrap();
        assert_eq!((back.width, back.height), (7, 5));
        // Bit-identical: compare the bits, not the values.
        let bits = |im: &Image| {
            im.pixels
                .iter()
                .flat_map(|p| p.to_array().map(f32::to_bits))
                .collect::<Vec<_>>()
        };
        assert_eq!(bits(&back), bits(&image));
        let names: Vec<&str> = aovs.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(names, ["alpha", "cut_size"]);
        assert_eq!(aovs[1].1, cut);
        assert_eq!(aovs[0].1, alpha);
        // Only the output file is left in the directory.
        assert_eq!(std::fs::read_dir(dir.path()).unwrap().count(), 1);
    }

    #[test]
    fn exr_bytes_are_deterministic() {
        let dir = tempfile::tempdir().unwrap();
        let image = test_image(40, 33);
        let (a, b) = (dir.path().join("a.exr"), dir.path().join("b.exr"));
        write_exr(&a, &image, &[]).unwrap();
        write_exr(&b, &image, &[]).unwrap();
        assert_eq!(std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    }

    #[test]
    fn bad_aov_names_are_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("x.exr");
        let image = test_image(2, 2);
        let v = [0.0f32; 4];
        for name in ["", "G", "caf\u{e9}\u{1F600}"] {
            let err = write_exr(&path, &image, &[(name, &v)]).unwrap_err().to_string();
            assert!(err.contains("x.exr"), "{err}");
        }
        assert!(!path.exists());
    }

    #[test]
    fn reading_a_missing_or_bad_file_fails() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("none.exr");
        assert!(matches!(read_exr(&path), Err(Error::Io { .. })));
        std::fs::write(&path, b"not an exr").unwrap();
        let err = read_exr(&path).unwrap_err().to_string();
        assert!(err.contains("none.exr"), "{err}");
    }
}
