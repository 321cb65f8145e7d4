//! Command-line flags (clap derive) and the library's render request they make.
//!
//! Precedence, lowest first: the built-in defaults, the scene file's `[render]`
//! table, the flags; the library resolves them ([`lightcuts::session::Resolved`]).
//! Every range is checked before any work is done: the flags by clap's value
//! parsers (a usage error), the scene file's values by the library right after
//! loading.

use anyhow::{bail, Result};
use clap::{Args, Parser, Subcommand, ValueEnum};
use lightcuts::hybrid::{Coherence, Footprint, HybridParams, Regions};
use lightcuts::method::{Method, PmdlcParams};
use lightcuts::session::{RenderRequest, Session, Settings, MAX_SIDE};
use std::path::PathBuf;
/// Largest accepted `--threads`.
pub const MAX_THREADS: usize = 1024;

/// `lightcuts`: a many-lights renderer (Lightcuts and Multidimensional Lightcuts on Embree).
#[derive(Debug, Parser)]
#[command(name = "lightcuts", version, about, long_about = None, propagate_version = true)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Render a scene file (or the built-in Cornell box) to an image.
    #[command(after_help = RENDER_AFTER_HELP)]
    Render(RenderArgs),
    /// Precomputed MDLC, stages (a)-(c): trace, light tree and per-pixel cuts of the scene's
    /// static part for its view, written to the cache DIR (`--cache`); then
    /// `lightcuts render SCENE --cache DIR --socket NAME=VARIANT ...` renders fillings of its
    /// sockets from it. Takes the flags of `render` that change what is cached (size, spp,
    /// indirect, error, max-cut, seed, area-samples, env-lights, specular-depth, clamp,
    /// fast-rays); -o, --method, --socket and --cut-image are not used.
    #[command(after_help = PRECOMPUTE_AFTER_HELP)]
    Precompute(RenderArgs),
    /// Benchmark the renderer on the built-in Cornell box (the README's performance figures).
    Bench(crate::bench::BenchArgs),
    /// Compare a render with a reference image (mean radiance ratio, relative RMSE, ...).
    Compare(crate::compare::CompareArgs),
    /// Lightcuts Studio: the interactive scene-design page on a local web server
    /// (prints `studio: http://127.0.0.1:PORT/` first).
    Studio(crate::studio::StudioArgs),
}

const RENDER_AFTER_HELP: &str = "\
Defaults marked \"scene\" come from the scene file: its [film] gives the image size and its \
[render] table (method, spp, indirect, error, max_cut, seed) overrides the built-in defaults; \
flags override both.

Errors print one line `lightcuts: error: ...` and exit with status 2; no output file is left \
behind by a failed run.";

const PRECOMPUTE_AFTER_HELP: &str = "\
The cache is the file DIR/precomputed.lcpc (the directory is created if needed), written \
atomically. A later `render --cache DIR` with another scene, camera, size or setting, or a \
cache from another version, truncated or corrupt, is refused with a message that says which, \
exit status 2. --stats FILE writes the precomputation's figures as JSON.";

/// The shading methods, as named on the command line and in scene files.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// Every light at every gather point, one shadow ray each (the reference).
    Brute,
    /// Lightcuts: one cut of the light tree per gather point.
    Lightcuts,
    /// Multidimensional lightcuts: one cut of (gather node, light node) pairs per pixel.
    Mdlc,
    /// Precomputed MDLC: render a filling of the sockets from `--cache` (implied by `--cache`).
    Pmdlc,
    /// Hybrid MDLC: regional cuts (`--regions`) refined per pixel, regional visibility
    /// traced coherently (`--visibility`).
    Hybrid,
}

impl MethodArg {
    /// The name used on the command line, in scene files and in statistics.
    pub fn name(self) -> &'static str {
        match self {
            MethodArg::Brute => "brute",
            MethodArg::Lightcuts => "lightcuts",
            MethodArg::Mdlc => "mdlc",
            MethodArg::Pmdlc => "pmdlc",
            MethodArg::Hybrid => "hybrid",
        }
    }
}

/// Flags of `lightcuts render`.
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// Scene file (TOML, pbrt-v4, glTF, OBJ, PLY) or a built-in scene: builtin:cornell-box (the
    /// default, 512x512) or builtin:cornell-sockets (the box with sockets `short` and `tall`).
    #[arg(value_name = "SCENE")]
    pub scene: Option<PathBuf>,

    /// Render even when the scene names textures, environment images or MTL libraries that are
    /// missing or unreadable (each is a warning, and the plain colour is used) [default: such a
    /// scene is an error naming the first file].
    #[arg(long)]
    pub allow_missing_assets: bool,

    /// Shading method [default: scene's [render] method, else mdlc].
    #[arg(short, long, value_enum, value_name = "METHOD")]
    pub method: Option<MethodArg>,

    /// Image width in pixels, 1 to 16384 [default: the scene's [film] width; built-in box 512].
    #[arg(long, value_name = "PIXELS", value_parser = parse_side)]
    pub width: Option<u32>,

    /// Image height in pixels, 1 to 16384 [default: the scene's [film] height; built-in box 512].
    #[arg(long, value_name = "PIXELS", value_parser = parse_side)]
    pub height: Option<u32>,

    /// Gather points (samples) per pixel, >= 1 [default: scene, else 8 for mdlc and brute, 1 for lightcuts].
    #[arg(long, value_name = "N", value_parser = parse_positive)]
    pub spp: Option<u32>,

    /// Number of indirect virtual point lights (VPLs) from the particle trace; 0 = direct light only
    /// [default: scene, else 20000].
    #[arg(long, value_name = "N")]
    pub indirect: Option<u32>,

    /// Relative error threshold of a cut, a fraction strictly between 0 and 1 (0.02 = 2%)
    /// [default: scene, else 0.02].
    #[arg(long, value_name = "FRACTION", value_parser = parse_error_ratio)]
    pub error: Option<f32>,

    /// Largest cut size (cut nodes per gather point, or node pairs per pixel for mdlc), >= 1
    /// [default: scene, else 1000].
    #[arg(long = "max-cut", value_name = "N", value_parser = parse_positive)]
    pub max_cut: Option<u32>,

    /// Random seed (lights, tree and pixel samples); the image depends only on it, not on --threads
    /// [default: scene, else 1].
    #[arg(long, value_name = "N")]
    pub seed: Option<u64>,

    /// Worker threads, 0 to 1024; 0 = one per core.
    #[arg(long, value_name = "N", default_value_t = 0, value_parser = parse_threads)]
    pub threads: usize,

    /// Memory the run may use, e.g. 8G, 512MiB (default: the machine's available memory). A
    /// run whose estimate exceeds it is refused before any large allocation.
    #[arg(long, value_name = "SIZE", value_parser = lightcuts::resources::parse_bytes)]
    pub memory_limit: Option<u64>,

    /// Output image; the format follows the extension: .exr (linear 32-bit float RGB plus a
    /// `cut_size` channel) or .png (8-bit sRGB).
    #[arg(short, long = "output", value_name = "FILE", default_value = "out.png")]
    pub output: PathBuf,

    /// Write run statistics (settings, light counts, stage times in seconds, cut sizes, shadow
    /// rays, peak memory in bytes) as JSON to FILE [default: none].
    #[arg(long, value_name = "FILE")]
    pub stats: Option<PathBuf>,

    /// Exposure for PNG output, in stops: pixel values are multiplied by 2^EXPOSURE before sRGB
    /// encoding; EXR output is never scaled.
    #[arg(long, value_name = "STOPS", default_value_t = 0.0, value_parser = parse_finite, allow_negative_numbers = true)]
    pub exposure: f32,

    /// Also write the cut size of each pixel as a false-colour image (viridis, 0 to the image's
    /// largest cut) to FILE, .png or .exr (EXR adds the raw `cut_size` channel) [default: none].
    #[arg(long = "cut-image", value_name = "FILE")]
    pub cut_image: Option<PathBuf>,

    /// Oriented point lights that all area lights together are sampled into, >= 1
    /// [default: 1024].
    #[arg(long = "area-samples", value_name = "N", value_parser = parse_positive)]
    pub area_samples: Option<u32>,

    /// Directional lights an environment map (pbrt `infinite` light) is importance-sampled
    /// into, >= 1 [default: 1024].
    #[arg(long = "env-lights", value_name = "N", value_parser = parse_positive)]
    pub env_lights: Option<u32>,

    /// Most specular bounces (mirrors, glass) a camera path follows before it must reach a
    /// surface that gathers light [default: 8].
    #[arg(long = "specular-depth", value_name = "N", value_parser = parse_u32)]
    pub specular_depth: Option<u32>,

    /// VPL clamping distance as a fraction of the scene's bounding-box diagonal: indirect
    /// geometric terms use max(d, F * diagonal); 0 turns clamping off [default: 0.05].
    #[arg(long, value_name = "F", value_parser = parse_non_negative)]
    pub clamp: Option<f32>,

    /// Turn off Embree's watertight (robust) triangle tests: about a third faster
    /// shadow rays, but a ray through a shared edge or vertex can slip between
    /// triangles [default: robust]
    #[arg(long)]
    pub fast_rays: bool,

    /// Leave out the VPL clamp's bias compensation (a short path-traced correction that
    /// puts back the light the clamp removes; not for pmdlc) [default: compensated]
    #[arg(long)]
    pub no_clamp_compensation: bool,

    /// No progress bar and no summary on stderr (errors are still printed).
    #[arg(short, long)]
    pub quiet: bool,

    /// Fill the scene's socket NAME with its variant VARIANT (repeatable); a socket
    /// not named gets its `empty` variant [default: all empty]
    #[arg(long = "socket", value_name = "NAME=VARIANT", value_parser = parse_socket)]
    pub sockets: Vec<(String, String)>,

    /// Set the diffuse reflectance of the materials named NAME to R,G,B (linear, 0 to 1;
    /// repeatable; for pbrt's coateddiffuse the base's reflectance under the coat), after
    /// loading; with --cache, a static material edit is re-shaded from the cache without
    /// re-precomputing (see the README) [default: none]
    #[arg(long = "kd", value_name = "NAME=R,G,B", value_parser = parse_kd)]
    pub kd: Vec<(String, [f32; 3])>,

    /// hybrid: regions across and down, NxM with 1 to 64 each, or `adaptive` (hierarchical:
    /// quadrants split while the region's cut does not fit them) [default: 32x32, at most the
    /// image size]
    #[arg(long, value_name = "NxM", value_parser = parse_regions)]
    pub regions: Option<Regions>,

    /// hybrid: how the regional lights' shadow rays are traced: coherent (a block of pixels'
    /// rays light by light, as Embree 16-wide packets) or incoherent (one ray at a time)
    /// [default: coherent]
    #[arg(long, value_enum, value_name = "MODE")]
    pub visibility: Option<VisibilityArg>,

    /// hybrid: where the regional pass of a grid samples each region: `pixel` (the region's
    /// central pixel, so the regional cut fits one pixel), `region` (gather points spread over
    /// the whole region, the reduced image's pixel) or `auto` (`pixel` for regions up to 192
    /// pixels a side, else `region`) [default: auto]
    #[arg(long = "regional-footprint", value_enum, value_name = "FOOTPRINT")]
    pub regional_footprint: Option<FootprintArg>,

    /// Precomputed MDLC cache directory: `precompute` writes it, `render` renders the
    /// scene's socket filling from it (method pmdlc) [default: none]
    #[arg(long, value_name = "DIR")]
    pub cache: Option<PathBuf>,

    /// pmdlc: share of a cached cut's precomputed value that socket content may shadow before
    /// the pixel is cut again from scratch, 0 to 1 [default: 0.1]
    #[arg(long = "recut-drop", value_name = "FRACTION", value_parser = parse_unit)]
    pub recut_drop: Option<f32>,

    /// pmdlc: pixels cut from scratch (those that see socket content) start from the regional
    /// cut of an NxM grid (Hybrid MDLC's seeding), or from the trees' roots with `none`
    /// [default: 16x16]
    #[arg(long = "socket-regions", value_name = "NxM|none", value_parser = parse_socket_regions)]
    pub socket_regions: Option<SocketRegions>,
}

/// `--socket-regions`: a grid, or `none` (from the trees' roots).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SocketRegions(pub Option<(u32, u32)>);

/// `NxM` or `none` of `--socket-regions`.
fn parse_socket_regions(s: &str) -> Result<SocketRegions, String> {
    if s.trim().eq_ignore_ascii_case("none") {
        return Ok(SocketRegions(None));
    }
    match parse_regions(s)? {
        Regions::Grid(x, y) => Ok(SocketRegions(Some((x, y)))),
        _ => Err("`adaptive` is not available here (NxM or none)".into()),
    }
}

/// `--regional-footprint` of the hybrid method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum FootprintArg {
    /// The region's central pixel, sampled as the image's pixels are.
    Pixel,
    /// Gather points spread over the whole region.
    Region,
    /// `pixel` for regions up to 192 pixels a side, else `region`.
    Auto,
}

/// `--visibility` of the hybrid method.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum VisibilityArg {
    /// A block of pixels' rays ordered light by light, as Embree 16-wide packets.
    Coherent,
    /// One shadow ray at a time, pixel by pixel.
    Incoherent,
}

/// `NxM` of `--regions`, or `adaptive`.
fn parse_regions(s: &str) -> Result<Regions, String> {
    if s.trim().eq_ignore_ascii_case("adaptive") {
        return Ok(Regions::Adaptive);
    }
    let (a, b) = s
        .split_once(['x', 'X'])
        .ok_or_else(|| format!("`{s}` is not NxM (e.g. 8x8)"))?;
    let (a, b) = (parse_u32(a)?, parse_u32(b)?);
    if !(1..=64).contains(&a) || !(1..=64).contains(&b) {
        return Err("regions must be 1 to 64 a side".into());
    }
    Ok(Regions::Grid(a, b))
}

/// `NAME=R,G,B` (or `NAME=V`) of `--kd`.
fn parse_kd(s: &str) -> Result<(String, [f32; 3]), String> {
    let Some((n, v)) = s.rsplit_once('=') else {
        return Err(format!("`{s}` is not NAME=R,G,B"));
    };
    let vals: Vec<f32> = v.split(',').map(parse_f32).collect::<Result<_, _>>()?;
    let rgb = match vals[..] {
        [g] => [g; 3],
        [r, g, b] => [r, g, b],
        _ => return Err(format!("`{v}` is not R,G,B or one value")),
    };
    if rgb.iter().any(|c| !(0.0..=1.0).contains(c)) {
        return Err(format!("`{v}`: reflectances must be between 0 and 1"));
    }
    if n.trim().is_empty() {
        return Err(format!("`{s}` has no material name"));
    }
    Ok((n.trim().to_string(), rgb))
}

fn parse_unit(s: &str) -> Result<f32, String> {
    match parse_f32(s)? {
        v if (0.0..=1.0).contains(&v) => Ok(v),
        _ => Err("must be between 0 and 1".into()),
    }
}

/// `NAME=VARIANT` of `--socket`.
fn parse_socket(s: &str) -> Result<(String, String), String> {
    match s.split_once('=') {
        Some((n, v)) if !n.trim().is_empty() && !v.trim().is_empty() => Ok((n.trim().into(), v.trim().into())),
        _ => Err(format!("`{s}` is not NAME=VARIANT")),
    }
}

fn parse_u32(s: &str) -> Result<u32, String> {
    s.trim()
        .parse::<u32>()
        .map_err(|_| format!("`{s}` is not a whole number"))
}

fn parse_positive(s: &str) -> Result<u32, String> {
    match parse_u32(s)? {
        0 => Err("must be at least 1".into()),
        v => Ok(v),
    }
}

fn parse_side(s: &str) -> Result<u32, String> {
    match parse_positive(s)? {
        v if v > MAX_SIDE => Err(format!("must be at most {MAX_SIDE}")),
        v => Ok(v),
    }
}

fn parse_threads(s: &str) -> Result<usize, String> {
    match parse_u32(s)? {
        v if v > MAX_THREADS as u32 => Err(format!("must be at most {MAX_THREADS}")),
        v => Ok(v as usize),
    }
}

fn parse_f32(s: &str) -> Result<f32, String> {
    match s.trim().parse::<f32>() {
        Ok(v) if v.is_finite() => Ok(v),
        _ => Err(format!("`{s}` is not a finite number")),
    }
}

fn parse_finite(s: &str) -> Result<f32, String> {
    parse_f32(s)
}

fn parse_non_negative(s: &str) -> Result<f32, String> {
    match parse_f32(s)? {
        v if v < 0.0 => Err("must not be negative".into()),
        v => Ok(v),
    }
}

fn parse_error_ratio(s: &str) -> Result<f32, String> {
    match parse_f32(s)? {
        v if v > 0.0 && v < 1.0 => Ok(v),
        _ => Err("must be strictly between 0 and 1 (e.g. 0.02 for 2%)".into()),
    }
}

impl RenderArgs {
    /// The settings the flags give (`None` where a flag is absent).
    pub fn settings(&self) -> Settings {
        Settings {
            width: self.width,
            height: self.height,
            spp: self.spp,
            indirect: self.indirect,
            error: self.error,
            max_cut: self.max_cut,
            seed: self.seed,
            area_samples: self.area_samples,
            clamp: self.clamp,
            env_lights: self.env_lights,
            specular_depth: self.specular_depth,
            fast_rays: self.fast_rays,
            no_clamp_compensation: self.no_clamp_compensation,
        }
    }

    /// The library's request for these flags over `session`'s scene: the
    /// method (`--cache` means pmdlc) with its own flags, the settings, the
    /// sockets and the `--kd` edits. Flags that do not apply to the method
    /// are refused.
    pub fn request(&self, session: &Session) -> Result<RenderRequest> {
        let method = match (&self.cache, self.method) {
            (Some(_), None | Some(MethodArg::Pmdlc)) => Some(MethodArg::Pmdlc),
            (Some(_), Some(m)) => bail!("--cache renders with method pmdlc, not {}", m.name()),
            (None, Some(MethodArg::Pmdlc)) => {
                bail!("method pmdlc needs the cache of `lightcuts precompute` (--cache DIR)")
            }
            (None, m) => m,
        };
        let mut request = RenderRequest {
            method: method.map(|m| m.name().parse()).transpose()?,
            settings: self.settings(),
            sockets: self.sockets.clone(),
            kd: self.kd.clone(),
            camera: None,
        };
        // The method the scene's [render] table gives when no flag names one.
        let resolved = session.resolve(&request)?.method;
        let name = resolved.name();
        if !matches!(resolved, Method::Hybrid(_))
            && (self.regions.is_some() || self.visibility.is_some() || self.regional_footprint.is_some())
        {
            bail!("--regions, --visibility and --regional-footprint apply to --method hybrid, not {name}");
        }
        if !matches!(resolved, Method::Pmdlc(_)) && (self.recut_drop.is_some() || self.socket_regions.is_some()) {
            bail!("--recut-drop and --socket-regions apply to rendering from a --cache (method pmdlc)");
        }
        request.method = Some(match resolved {
            Method::Hybrid(d) => Method::Hybrid(HybridParams {
                regions: self.regions.unwrap_or(d.regions),
                coherence: match self.visibility {
                    Some(VisibilityArg::Incoherent) => Coherence::Incoherent,
                    Some(VisibilityArg::Coherent) => Coherence::Coherent,
                    None => d.coherence,
                },
                footprint: match self.regional_footprint {
                    Some(FootprintArg::Region) => Footprint::Region,
                    Some(FootprintArg::Pixel) => Footprint::Pixel,
                    Some(FootprintArg::Auto) => Footprint::Auto,
                    None => d.footprint,
                },
            }),
            Method::Pmdlc(d) => Method::Pmdlc(PmdlcParams {
                recut_drop: self.recut_drop.unwrap_or(d.recut_drop),
                socket_regions: self.socket_regions.map_or(d.socket_regions, |s| s.0),
            }),
            m => m,
        });
        Ok(request)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<RenderArgs, clap::Error> {
        let mut v = vec!["lightcuts", "render"];
        v.extend_from_slice(args);
        Cli::try_parse_from(v).map(|c| match c.command {
            Command::Render(r) => r,
            _ => unreachable!("parsed `render`"),
        })
    }

    fn resolve(args: &[&str], scene: lightcuts::scene::Scene) -> Result<lightcuts::session::Resolved> {
        let session = Session::new(scene);
        let request = parse(args).unwrap().request(&session)?;
        Ok(session.resolve(&request)?)
    }

    #[test]
    fn defaults_then_scene_then_flags() {
        let mut scene = lightcuts::scene::cornell::cornell_box();
        let c = resolve(&[], scene.clone()).unwrap();
        assert_eq!(
            (c.method, c.render.width, c.render.height, c.render.spp),
            (Method::Mdlc, 512, 512, 8)
        );
        assert_eq!(
            (c.lights.indirect, c.render.error, c.render.max_cut, c.render.seed),
            (20_000, 0.02, 1000, 1)
        );
        assert_eq!((c.lights.area_samples, c.lights.clamp_distance), (1024, 0.05));

        scene.render.method = Some("Lightcuts".into());
        scene.render.seed = Some(4);
        scene.render.indirect = Some(10);
        let c = resolve(&[], scene.clone()).unwrap();
        assert_eq!(
            (c.method, c.render.spp, c.render.seed, c.lights.indirect),
            (Method::Lightcuts, 1, 4, 10)
        );

        let c = resolve(
            &["--method", "brute", "--seed", "3", "--width", "10", "--clamp", "0"],
            scene.clone(),
        )
        .unwrap();
        assert_eq!(
            (
                c.method,
                c.render.spp,
                c.render.seed,
                c.render.width,
                c.render.height,
                c.lights.clamp_distance
            ),
            (Method::Brute, 8, 3, 10, 512, 0.0)
        );
        assert_eq!(c.render.method, Method::Brute);
        assert_eq!((c.lights.seed, c.lights.indirect), (3, 10));

        // The hybrid's and pmdlc's own flags.
        let c = resolve(&["--method", "hybrid", "--regions", "adaptive"], scene.clone()).unwrap();
        assert!(matches!(c.method, Method::Hybrid(h) if h.regions == Regions::Adaptive));
        let e = resolve(&["--regions", "4x4"], scene).unwrap_err().to_string();
        assert!(e.contains("apply to --method hybrid, not lightcuts"), "{e}");
    }

    #[test]
    fn bad_scene_render_values_name_the_scene() {
        let base = lightcuts::scene::cornell::cornell_box();
        let cases: [fn(&mut lightcuts::scene::Scene); 4] = [
            |s| s.render.method = Some("path".into()),
            |s| s.render.spp = Some(0),
            |s| s.render.error = Some(1.5),
            |s| s.render.max_cut = Some(0),
        ];
        for (i, edit) in cases.iter().enumerate() {
            let mut scene = base.clone();
            edit(&mut scene);
            let name = scene.name.clone();
            let err = resolve(&[], scene).unwrap_err().to_string();
            assert!(err.contains(&name), "case {i}: {err}");
        }
        // A flag replaces a bad scene value.
        let mut scene = base.clone();
        scene.render.spp = Some(0);
        assert_eq!(resolve(&["--spp", "2"], scene).unwrap().render.spp, 2);
    }

    #[test]
    fn cli_definition_is_consistent() {
        use clap::CommandFactory;
        Cli::command().debug_assert();
    }

    #[test]
    fn flags_are_range_checked() {
        for bad in [
            &["--width", "0"][..],
            &["--height", "-3"],
            &["--width", "20000"],
            &["--spp", "0"],
            &["--error", "0"],
            &["--error", "1"],
            &["--error", "nan"],
            &["--max-cut", "0"],
            &["--clamp", "-1"],
            &["--exposure", "inf"],
            &["--method", "path"],
            &["--area-samples", "0"],
            &["--threads", "100000"],
        ] {
            let err = parse(bad).expect_err(&format!("{bad:?} accepted"));
            assert_eq!(err.exit_code(), 2, "{bad:?}");
        }
        let ok = parse(&["--width", "16", "--error", "0.5", "--exposure", "-2", "-o", "x.exr"]).unwrap();
        assert_eq!((ok.width, ok.error, ok.exposure), (Some(16), Some(0.5), -2.0));
    }
}
