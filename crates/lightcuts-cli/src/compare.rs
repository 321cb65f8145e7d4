//! `lightcuts compare REFERENCE.exr TEST.exr`: how far a render is from a
//! reference image (for example a scene's path-traced `TungstenRender.exr`).
//!
//! Both files are read with [`lightcuts::image::read_exr`] (any single-part
//! EXR with `R`, `G`, `B` channels, half or float, any compression the exr
//! crate decodes, PIZ included). With `--downsample N` the reference is first
//! box-filtered over N×N blocks, so that a render at 1/N of the reference's
//! size can be compared. The images must then have the same size.
//!
//! Figures (luminance is Rec. 709 / linear sRGB: Y = 0.2126 R + 0.7152 G + 0.0722 B):
//!
//! | figure | definition |
//! |---|---|
//! | mean luminance | mean of Y over the pixels, of each image |
//! | mean radiance ratio | mean Y of the test / mean Y of the reference |
//! | channel mean ratios | mean R, G, B of the test / the same of the reference |
//! | relative RMSE | RMS of (Y_test − Y_ref) over the pixels / mean Y of the reference |
//! | within 10% / 25% | share of pixels with \|Y_test − Y_ref\| ≤ t · max(Y_ref, 1% of the reference's mean Y) |
//!
//! A pixel with a non-finite value in either image is left out of every
//! figure (the counts are reported). HDR-FLIP is not computed here: the
//! `scripts/compare-references` script runs NVIDIA's own implementation
//! (`flip-evaluator`) on the same pair, using `--reference-out` for the
//! (down-sampled) reference.

use anyhow::{bail, Context, Result};
use clap::Args;
use lightcuts::image::{check_writable, read_exr, write_exr, write_file_atomic, write_image, Image, ImageFormat};
use lightcuts::math::Vec3;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Rec. 709 (linear sRGB) luminance weights.
const LUMINANCE: [f64; 3] = [0.2126, 0.7152, 0.0722];
/// Pixels darker than this fraction of the reference's mean luminance are judged
/// (for "within t") against this floor instead of their own value.
const RELATIVE_FLOOR: f64 = 0.01;

/// `lightcuts compare` flags.
#[derive(Debug, Args)]
#[command(after_help = COMPARE_AFTER_HELP)]
pub struct CompareArgs {
    /// Reference image (OpenEXR, linear RGB), e.g. a scene's path-traced TungstenRender.exr.
    #[arg(value_name = "REFERENCE")]
    pub reference: PathBuf,

    /// Image to judge (OpenEXR, linear RGB), as large as the reference (after --downsample).
    #[arg(value_name = "TEST")]
    pub test: PathBuf,

    /// Box-filter the reference over N x N pixel blocks before comparing, for a test image
    /// rendered at 1/N of the reference's width and height (which N must divide).
    #[arg(long, value_name = "N", default_value_t = 1, value_parser = parse_downsample)]
    pub downsample: u32,

    /// Also write the figures as JSON to FILE.
    #[arg(long, value_name = "FILE")]
    pub json: Option<PathBuf>,

    /// Write a false-colour image of the signed relative luminance difference to FILE (.png, or
    /// .exr with the raw value in a `relative_difference` channel): white where the images agree,
    /// red where the test is brighter, blue where it is darker, full colour at --diff-range;
    /// black where a pixel is not finite.
    #[arg(long, value_name = "FILE")]
    pub diff: Option<PathBuf>,

    /// Relative difference shown in full colour by --diff, a fraction > 0 (0.5 = 50%).
    #[arg(long = "diff-range", value_name = "FRACTION", default_value_t = 0.5, value_parser = parse_range)]
    pub diff_range: f32,

    /// Write the reference as compared (after --downsample) to FILE (.exr, 32-bit float RGB),
    /// e.g. as the reference of an HDR-FLIP run.
    #[arg(long = "reference-out", value_name = "FILE")]
    pub reference_out: Option<PathBuf>,
}

const COMPARE_AFTER_HELP: &str = "\
Luminance is Rec. 709: Y = 0.2126 R + 0.7152 G + 0.0722 B. Mean radiance ratio = mean Y of TEST / \
mean Y of REFERENCE; relative RMSE = RMS of the per-pixel Y difference / mean Y of REFERENCE; \
\"within 10%\" counts pixels with |Y_test - Y_ref| <= 0.1 * max(Y_ref, 1% of REFERENCE's mean Y). \
Pixels not finite in either image are left out. HDR-FLIP is not computed here: \
scripts/compare-references runs NVIDIA's flip-evaluator on the pair (with --reference-out).";

fn parse_downsample(s: &str) -> Result<u32, String> {
    match s.trim().parse::<u32>() {
        Ok(v) if (1..=1024).contains(&v) => Ok(v),
        _ => Err(format!("`{s}` is not a whole number from 1 to 1024")),
    }
}

fn parse_range(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("`{s}` is not a number greater than 0")),
    }
}

/// The figures of one comparison (also the `--json` document).
#[derive(Clone, Debug, Serialize)]
pub struct Comparison {
    /// The reference file.
    pub reference: String,
    /// The test file.
    pub test: String,
    /// Size of the reference file, `[width, height]`.
    pub reference_size: [u32; 2],
    /// The box filter applied to the reference (1 = none).
    pub downsample: u32,
    /// Size of the compared images, `[width, height]`.
    pub size: [u32; 2],
    /// Pixels compared (finite in both images).
    pub pixels: usize,
    /// Pixels left out because one of the images has a non-finite value there.
    pub nonfinite_pixels: NonFinite,
    /// Mean luminance of each image.
    pub mean_luminance: Pair,
    /// Mean luminance of the test / that of the reference (`null` for a black reference).
    pub mean_radiance_ratio: Option<f64>,
    /// Per-channel mean of the test / that of the reference, `[R, G, B]`.
    pub channel_mean_ratio: [Option<f64>; 3],
    /// RMS luminance difference / mean luminance of the reference.
    pub relative_rmse: Option<f64>,
    /// Share of pixels whose luminance is within 10% of the reference's.
    pub within_10_percent: f64,
    /// Share of pixels whose luminance is within 25% of the reference's.
    pub within_25_percent: f64,
}

/// A figure of the reference and of the test.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct Pair {
    /// Of the reference.
    pub reference: f64,
    /// Of the test.
    pub test: f64,
}

/// Counts of pixels with a non-finite component.
#[derive(Clone, Copy, Debug, Serialize)]
pub struct NonFinite {
    /// In the reference (after the box filter).
    pub reference: usize,
    /// In the test.
    pub test: usize,
}

/// Run `lightcuts compare`.
pub fn run(args: &CompareArgs) -> Result<()> {
    check_outputs(args)?;
    let (reference_file, _) = read_exr(&args.reference).context("cannot read the reference")?;
    let (test, _) = read_exr(&args.test).context("cannot read the test image")?;
    let reference = downsample(&reference_file, args.downsample).with_context(|| {
        format!(
            "--downsample {}: reference {}",
            args.downsample,
            args.reference.display()
        )
    })?;
    if (reference.width, reference.height) != (test.width, test.height) {
        let filtered = if args.downsample > 1 {
            format!(
                " ({}x{} box-filtered by {})",
                reference_file.width, reference_file.height, args.downsample
            )
        } else {
            String::new()
        };
        bail!(
            "the images differ in size: reference {} is {}x{}{filtered}, test {} is {}x{}",
            args.reference.display(),
            reference.width,
            reference.height,
            args.test.display(),
            test.width,
            test.height
        );
    }

    let mut c = compare(&reference, &test)?;
    c.reference = args.reference.display().to_string();
    c.test = args.test.display().to_string();
    c.reference_size = [reference_file.width, reference_file.height];
    c.downsample = args.downsample;

    // Outputs; a failure removes the ones already written.
    let mut written = Written(Vec::new());
    if let Some(path) = &args.reference_out {
        write_exr(path, &reference, &[]).context("--reference-out")?;
        written.0.push(path.clone());
    }
    if let Some(path) = &args.diff {
        let (image, relative) = difference_image(&reference, &test, args.diff_range);
        write_image(path, &image, 0.0, &[("relative_difference", &relative)]).context("--diff")?;
        written.0.push(path.clone());
    }
    if let Some(path) = &args.json {
        let mut json = serde_json::to_string_pretty(&c).context("cannot encode the figures")?;
        json.push('\n');
        write_file_atomic(path, json.as_bytes()).context("--json")?;
        written.0.push(path.clone());
    }
    written.0.clear();
    print!("{}", report(&c));
    Ok(())
}

/// Files written so far; removed again unless the run succeeds.
struct Written(Vec<PathBuf>);

impl Drop for Written {
    fn drop(&mut self) {
        for p in &self.0 {
            let _ = std::fs::remove_file(p);
        }
    }
}

/// Every output file, checked before any work: the right extension, distinct
/// from the others and from the inputs, in a directory that accepts a new file.
fn check_outputs(args: &CompareArgs) -> Result<()> {
    if let Some(path) = &args.reference_out {
        if ImageFormat::from_path(path).context("--reference-out")? != ImageFormat::Exr {
            bail!("--reference-out: {} must be an .exr file", path.display());
        }
    }
    if let Some(path) = &args.diff {
        ImageFormat::from_path(path).context("--diff")?;
    }
    let mut all: Vec<(&str, &Path)> = vec![("REFERENCE", &args.reference), ("TEST", &args.test)];
    all.extend(args.reference_out.as_deref().map(|p| ("--reference-out", p)));
    all.extend(args.diff.as_deref().map(|p| ("--diff", p)));
    all.extend(args.json.as_deref().map(|p| ("--json", p)));
    for (i, (what, path)) in all.iter().enumerate().skip(2) {
        if let Some((other, _)) = all[..i].iter().find(|(_, p)| p == path) {
            bail!("{}: given both as {other} and as {what}", path.display());
        }
        if path.is_dir() {
            bail!("{what}: {} is a directory", path.display());
        }
        check_writable(path).with_context(|| format!("{what}: cannot create a file there"))?;
    }
    Ok(())
}

/// `image` box-filtered over `n × n` blocks (`n` must divide both sides).
pub fn downsample(image: &Image, n: u32) -> Result<Image> {
    if n == 1 {
        return Ok(image.clone());
    }
    if n == 0 || !image.width.is_multiple_of(n) || !image.height.is_multiple_of(n) {
        bail!("{}x{} is not divisible into {n}x{n} blocks", image.width, image.height);
    }
    let (w, h) = (image.width / n, image.height / n);
    let scale = 1.0 / (n as f64 * n as f64);
    let pixels = (0..h)
        .flat_map(|y| (0..w).map(move |x| (x, y)))
        .map(|(x, y)| {
            let mut sum = [0.0f64; 3];
            for dy in 0..n {
                for dx in 0..n {
                    let p = image.get(x * n + dx, y * n + dy);
                    for (s, v) in sum.iter_mut().zip(p.to_array()) {
                        *s += v as f64;
                    }
                }
            }
            Vec3::new(
                (sum[0] * scale) as f32,
                (sum[1] * scale) as f32,
                (sum[2] * scale) as f32,
            )
        })
        .collect();
    Ok(Image {
        width: w,
        height: h,
        pixels,
    })
}

/// Rec. 709 luminance of a pixel.
fn luminance(p: Vec3) -> f64 {
    LUMINANCE[0] * p.x as f64 + LUMINANCE[1] * p.y as f64 + LUMINANCE[2] * p.z as f64
}

/// `a / b`, or `None` when `b` is not positive.
fn ratio(a: f64, b: f64) -> Option<f64> {
    (b > 0.0).then(|| a / b)
}

/// The figures of `test` against `reference` (same size); the file fields are left empty.
pub fn compare(reference: &Image, test: &Image) -> Result<Comparison> {
    if (reference.width, reference.height) != (test.width, test.height) || reference.pixels.len() != test.pixels.len() {
        bail!("the images differ in size");
    }
    let nonfinite_pixels = NonFinite {
        reference: reference.pixels.iter().filter(|p| !p.is_finite()).count(),
        test: test.pixels.iter().filter(|p| !p.is_finite()).count(),
    };
    let pairs: Vec<(Vec3, Vec3)> = reference
        .pixels
        .iter()
        .zip(&test.pixels)
        .filter(|(r, t)| r.is_finite() && t.is_finite())
        .map(|(&r, &t)| (r, t))
        .collect();
    if pairs.is_empty() {
        bail!("no pixel is finite in both images");
    }
    let n = pairs.len() as f64;

    let mut channel = [[0.0f64; 3]; 2];
    let (mut y_ref, mut y_test, mut squared) = (0.0f64, 0.0f64, 0.0f64);
    for (r, t) in &pairs {
        for k in 0..3 {
            channel[0][k] += r[k] as f64;
            channel[1][k] += t[k] as f64;
        }
        let (yr, yt) = (luminance(*r), luminance(*t));
        y_ref += yr;
        y_test += yt;
        squared += (yt - yr) * (yt - yr);
    }
    let (mean_ref, mean_test) = (y_ref / n, y_test / n);
    let floor = RELATIVE_FLOOR * mean_ref.max(0.0);
    let within = |tolerance: f64| {
        let hits = pairs
            .iter()
            .filter(|(r, t)| {
                let yr = luminance(*r);
                (luminance(*t) - yr).abs() <= tolerance * yr.max(floor)
            })
            .count();
        hits as f64 / n
    };
    Ok(Comparison {
        reference: String::new(),
        test: String::new(),
        reference_size: [reference.width, reference.height],
        downsample: 1,
        size: [reference.width, reference.height],
        pixels: pairs.len(),
        nonfinite_pixels,
        mean_luminance: Pair {
            reference: mean_ref,
            test: mean_test,
        },
        mean_radiance_ratio: ratio(mean_test, mean_ref),
        channel_mean_ratio: [0, 1, 2].map(|k| ratio(channel[1][k], channel[0][k])),
        relative_rmse: ratio((squared / n).sqrt(), mean_ref),
        within_10_percent: within(0.10),
        within_25_percent: within(0.25),
    })
}

/// The false-colour difference image and the raw signed relative differences
/// (`(Y_test − Y_ref) / max(Y_ref, floor)`; NaN where a pixel is not finite).
fn difference_image(reference: &Image, test: &Image, range: f32) -> (Image, Vec<f32>) {
    let finite: Vec<(Vec3, Vec3)> = reference
        .pixels
        .iter()
        .zip(&test.pixels)
        .filter(|(r, t)| r.is_finite() && t.is_finite())
        .map(|(&r, &t)| (r, t))
        .collect();
    let mean_ref = finite.iter().map(|(r, _)| luminance(*r)).sum::<f64>() / finite.len().max(1) as f64;
    let floor = (RELATIVE_FLOOR * mean_ref).max(f64::MIN_POSITIVE);
    // Linear-RGB end points of a diverging map (Moreland's cool-warm ends), white in the middle.
    let (warm, cool) = (Vec3::new(0.71, 0.016, 0.15), Vec3::new(0.23, 0.299, 0.754));
    let mut relative = Vec::with_capacity(reference.len());
    let pixels = reference
        .pixels
        .iter()
        .zip(&test.pixels)
        .map(|(&r, &t)| {
            if !(r.is_finite() && t.is_finite()) {
                relative.push(f32::NAN);
                return Vec3::ZERO;
            }
            let yr = luminance(r);
            let d = (luminance(t) - yr) / yr.max(floor);
            relative.push(d as f32);
            let s = (d / range as f64).clamp(-1.0, 1.0) as f32;
            let end = if s >= 0.0 { warm } else { cool };
            Vec3::ONE.lerp(end, s.abs())
        })
        .collect();
    let image = Image {
        width: reference.width,
        height: reference.height,
        pixels,
    };
    (image, relative)
}

/// The figures as text, one per line.
fn report(c: &Comparison) -> String {
    let num = |v: Option<f64>| v.map_or("n/a".to_string(), |v| format!("{v:.4}"));
    let [w, h] = c.size;
    let [rw, rh] = c.reference_size;
    let filtered = if c.downsample > 1 {
        format!(", box-filtered {0}x{0} to {w}x{h}", c.downsample)
    } else {
        String::new()
    };
    let mut s = String::new();
    s += &format!("reference            {} ({rw}x{rh}{filtered})\n", c.reference);
    s += &format!("test                 {} ({w}x{h})\n", c.test);
    s += &format!(
        "pixels compared      {} (non-finite: {} in the reference, {} in the test)\n",
        c.pixels, c.nonfinite_pixels.reference, c.nonfinite_pixels.test
    );
    s += &format!(
        "mean luminance       reference {:.6}, test {:.6}\n",
        c.mean_luminance.reference, c.mean_luminance.test
    );
    s += &format!(
        "mean radiance ratio  {} (test / reference)\n",
        num(c.mean_radiance_ratio)
    );
    let [r, g, b] = c.channel_mean_ratio.map(num);
    s += &format!("channel mean ratios  R {r}, G {g}, B {b}\n");
    s += &format!(
        "relative RMSE        {} (RMS luminance difference / reference mean)\n",
        num(c.relative_rmse)
    );
    s += &format!(
        "pixels within 10%    {:.2}%\npixels within 25%    {:.2}%\n",
        100.0 * c.within_10_percent,
        100.0 * c.within_25_percent
    );
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    fn image(width: u32, height: u32, f: impl Fn(u32, u32) -> Vec3) -> Image {
        let pixels = (0..height)
            .flat_map(|y| (0..width).map(move |x| (x, y)))
            .map(|(x, y)| f(x, y))
            .collect();
        Image { width, height, pixels }
    }

    #[test]
    fn box_filter_averages_blocks() {
        let im = image(4, 2, |x, y| Vec3::new(x as f32, y as f32, (x + 4 * y) as f32));
        let d = downsample(&im, 2).unwrap();
        assert_eq!((d.width, d.height), (2, 1));
        assert_eq!(d.pixels, vec![Vec3::new(0.5, 0.5, 2.5), Vec3::new(2.5, 0.5, 4.5)]);
        assert_eq!(downsample(&im, 1).unwrap(), im);
        assert!(downsample(&im, 3).is_err());
    }

    #[test]
    fn figures_of_a_known_pair() {
        // Reference: grey 1 on the left half, 2 on the right; test: left +5%, right -20%.
        let reference = image(4, 1, |x, _| Vec3::splat(if x < 2 { 1.0 } else { 2.0 }));
        let test = image(4, 1, |x, _| Vec3::splat(if x < 2 { 1.05 } else { 1.6 }));
        let c = compare(&reference, &test).unwrap();
        assert_eq!(c.pixels, 4);
        assert!((c.mean_luminance.reference - 1.5).abs() < 1e-6);
        assert!((c.mean_luminance.test - 1.325).abs() < 1e-6);
        assert!((c.mean_radiance_ratio.unwrap() - 1.325 / 1.5).abs() < 1e-6);
        for r in c.channel_mean_ratio {
            assert!((r.unwrap() - 1.325 / 1.5).abs() < 1e-6);
        }
        let rmse = ((2.0 * 0.05f64.powi(2) + 2.0 * 0.4f64.powi(2)) / 4.0).sqrt();
        assert!((c.relative_rmse.unwrap() - rmse / 1.5).abs() < 1e-6);
        assert_eq!((c.within_10_percent, c.within_25_percent), (0.5, 1.0));
    }

    #[test]
    fn channels_are_separate_and_luminance_weighted() {
        let reference = image(2, 2, |_, _| Vec3::new(1.0, 1.0, 1.0));
        let test = image(2, 2, |_, _| Vec3::new(2.0, 1.0, 0.5));
        let c = compare(&reference, &test).unwrap();
        let [r, g, b] = c.channel_mean_ratio.map(Option::unwrap);
        assert!((r - 2.0).abs() < 1e-9 && (g - 1.0).abs() < 1e-9 && (b - 0.5).abs() < 1e-9);
        let y = 0.2126 * 2.0 + 0.7152 + 0.0722 * 0.5;
        assert!((c.mean_radiance_ratio.unwrap() - y).abs() < 1e-6);
    }

    #[test]
    fn dark_pixels_use_the_floor_and_non_finite_ones_are_left_out() {
        // A black reference pixel is judged against the floor: 1% of the mean reference luminance
        // over the finite pixels (here 0.75, so the floor is 0.0075).
        let reference = image(3, 1, |x, _| match x {
            0 => Vec3::ZERO,
            1 => Vec3::splat(1.5),
            _ => Vec3::splat(f32::NAN),
        });
        let test = image(3, 1, |x, _| match x {
            0 => Vec3::splat(0.0005),
            _ => Vec3::splat(1.5),
        });
        let c = compare(&reference, &test).unwrap();
        assert_eq!(c.pixels, 2);
        assert_eq!((c.nonfinite_pixels.reference, c.nonfinite_pixels.test), (1, 0));
        // |0.0005 - 0| <= 0.1 * 0.0075, but |0.001 - 0| is not.
        assert_eq!(c.within_10_percent, 1.0);
        let test = image(3, 1, |x, _| Vec3::splat(if x == 0 { 0.001 } else { 1.5 }));
        assert_eq!(compare(&reference, &test).unwrap().within_10_percent, 0.5);
        // All black reference: ratios are undefined, not infinite.
        let black = image(2, 1, |_, _| Vec3::ZERO);
        let c = compare(&black, &image(2, 1, |_, _| Vec3::ONE)).unwrap();
        assert!(c.mean_radiance_ratio.is_none() && c.relative_rmse.is_none());
        assert_eq!(c.within_25_percent, 0.0);
        // Nothing finite in common, or different sizes: an error.
        let nan = image(2, 1, |_, _| Vec3::splat(f32::INFINITY));
        assert!(compare(&black, &nan).is_err());
        assert!(compare(&black, &image(1, 2, |_, _| Vec3::ONE)).is_err());
    }

    #[test]
    fn difference_image_colours() {
        let reference = image(4, 1, |_, _| Vec3::ONE);
        let test = image(4, 1, |x, _| match x {
            0 => Vec3::ONE,
            1 => Vec3::splat(2.0),
            2 => Vec3::splat(0.75),
            _ => Vec3::splat(f32::NAN),
        });
        let (im, rel) = difference_image(&reference, &test, 0.5);
        assert_eq!(im.pixels[0], Vec3::ONE);
        assert!((im.pixels[1] - Vec3::new(0.71, 0.016, 0.15)).abs().max_element() < 1e-6);
        assert!(
            (im.pixels[2] - Vec3::ONE.lerp(Vec3::new(0.23, 0.299, 0.754), 0.5))
                .abs()
                .max_element()
                < 1e-6
        );
        assert_eq!(im.pixels[3], Vec3::ZERO);
        assert!((rel[1] - 1.0).abs() < 1e-6 && (rel[2] + 0.25).abs() < 1e-6 && rel[3].is_nan());
    }
}
