//! The `lightcuts` command-line renderer: a thin front end over the library's
//! session — parse the flags, build a render request, render, write the
//! files — holding no algorithm code and no rendering policy.
//!
//! ```text
//! lightcuts render [SCENE] [--method brute|lightcuts|mdlc|hybrid] [--cache DIR] [-o out.exr] [--stats stats.json] ...
//! lightcuts precompute [SCENE] --cache DIR [render flags]
//! ```
//!
//! Exit status: 0 on success; 2 for any error, whether a bad flag (clap's
//! usage errors), a bad scene file or an unwritable output (one line
//! `lightcuts: error: <message chain>` on stderr); 101 for an internal error
//! (a bug: a panic is reported on one line too). Flags and output paths are
//! checked before any work, image and statistics files are written atomically,
//! and a failed run leaves none of its output files behind.

// The flags' doc comments are clap's help text, where `[film]` and `[render]`
// name the scene file's tables, not items.
#![allow(rustdoc::broken_intra_doc_links)]

mod args;
mod bench;
mod compare;
mod studio;

use anyhow::{bail, Context, Result};
use args::{Cli, Command, RenderArgs};
use clap::Parser;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use lightcuts::control::CancelToken;
use lightcuts::image::{check_writable, false_colour, write_file_atomic, write_image, ImageFormat};
use lightcuts::session::{peak_rss_bytes, RenderRequest, Session};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Instant;

/// Exit status of every reported error.
const EXIT_ERROR: u8 = 2;
/// Exit status of an internal error (a panic).
const EXIT_BUG: u8 = 101;

fn main() -> ExitCode {
    let start = Instant::now();
    std::panic::set_hook(Box::new(|info| {
        let msg = info
            .payload()
            .downcast_ref::<&str>()
            .map(|s| s.to_string())
            .or_else(|| info.payload().downcast_ref::<String>().cloned())
            .unwrap_or_else(|| "unknown panic".into());
        let at = info
            .location()
            .map(|l| format!(" at {}:{}", l.file(), l.line()))
            .unwrap_or_default();
        eprintln!("lightcuts: error: internal error: {}{at}", one_line(&msg));
    }));

    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => return clap_error(e),
    };
    match std::panic::catch_unwind(|| run(cli, start)) {
        Ok(Ok(())) => ExitCode::SUCCESS,
        Ok(Err(e)) => {
            eprintln!("lightcuts: error: {}", message_chain(&e));
            ExitCode::from(EXIT_ERROR)
        }
        // The hook has printed the message.
        Err(_) => ExitCode::from(EXIT_BUG),
    }
}

/// Report a clap error: help and version go to stdout as usual; usage errors
/// become one line on stderr and exit status 2.
fn clap_error(e: clap::Error) -> ExitCode {
    use clap::error::ErrorKind;
    match e.kind() {
        ErrorKind::DisplayHelp | ErrorKind::DisplayVersion => {
            let _ = e.print();
            ExitCode::SUCCESS
        }
        ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand | ErrorKind::MissingSubcommand => {
            eprintln!("lightcuts: error: a subcommand is required (try `lightcuts render --help`)");
            ExitCode::from(EXIT_ERROR)
        }
        _ => {
            let text = e.to_string();
            let first = text
                .lines()
                .map(str::trim)
                .find(|l| !l.is_empty())
                .unwrap_or("invalid arguments");
            let first = first.strip_prefix("error: ").unwrap_or(first);
            eprintln!("lightcuts: error: {first} (see `lightcuts render --help`)");
            ExitCode::from(EXIT_ERROR)
        }
    }
}

/// The error and its causes, `outer: inner: ...`, on one line. A cause whose
/// text its parent already shows (library errors print their I/O source
/// themselves) is not repeated.
fn message_chain(e: &anyhow::Error) -> String {
    let mut out = String::new();
    for cause in e.chain() {
        let text = one_line(&cause.to_string());
        if out.contains(&text) {
            continue;
        }
        if !out.is_empty() {
            out.push_str(": ");
        }
        out.push_str(&text);
    }
    out
}

/// A message on one line: line breaks (some parsers' messages have them) become spaces.
fn one_line(s: &str) -> String {
    s.split('\n')
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .collect::<Vec<_>>()
        .join(" ")
}

fn run(cli: Cli, start: Instant) -> Result<()> {
    let args = match cli.command {
        Command::Render(args) => args,
        Command::Bench(b) => {
            let pool = lightcuts::accel::thread_pool(b.threads).context("cannot start the worker threads")?;
            return pool.install(|| bench::run(&b));
        }
        Command::Compare(c) => return compare::run(&c),
        Command::Studio(s) => return studio::run(&s),
        Command::Precompute(args) => {
            let pool = lightcuts::accel::thread_pool(args.threads).context("cannot start the worker threads")?;
            let threads = pool.current_num_threads();
            return pool.install(|| precompute(&args, threads, start));
        }
    };
    check_outputs(&args)?;
    let pool = lightcuts::accel::thread_pool(args.threads).context("cannot start the worker threads")?;
    let threads = pool.current_num_threads();
    pool.install(|| render(&args, threads, start))
}

/// Every file this run will write, checked before any work: a supported image
/// extension, distinct names, and a directory that accepts a new file.
fn check_outputs(args: &RenderArgs) -> Result<()> {
    ImageFormat::from_path(&args.output).context("output image")?;
    if let Some(cut) = &args.cut_image {
        ImageFormat::from_path(cut).context("--cut-image")?;
    }
    let mut all: Vec<(&str, &Path)> = vec![("output image", &args.output)];
    all.extend(args.cut_image.as_deref().map(|p| ("--cut-image", p)));
    all.extend(args.stats.as_deref().map(|p| ("--stats", p)));
    for (i, (what, path)) in all.iter().enumerate() {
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

/// Files written so far by this run; removed again unless the run succeeds.
struct Written(Vec<PathBuf>);

impl Written {
    fn keep(mut self) {
        self.0.clear();
    }
}

impl Drop for Written {
    fn drop(&mut self) {
        for p in &self.0 {
            let _ = std::fs::remove_file(p);
        }
    }
}

fn seconds(t: Instant) -> f64 {
    t.elapsed().as_secs_f64()
}

/// The session over the scene named on the command line (a file, or a
/// built-in scene: `builtin:cornell-box`, the default, or
/// `builtin:cornell-sockets`), the loader's warnings printed.
fn open_session(args: &RenderArgs) -> Result<Session> {
    let spec = args
        .scene
        .clone()
        .unwrap_or_else(|| PathBuf::from("builtin:cornell-box"));
    let opts = lightcuts::session::LoadOptions {
        allow_missing_assets: args.allow_missing_assets,
    };
    let session = Session::load_with(&spec, &opts).map_err(|e| match e {
        lightcuts::Error::InvalidParam(msg) => anyhow::anyhow!(msg),
        e @ lightcuts::Error::MissingAssets { .. } => {
            anyhow::anyhow!("{e}; --allow-missing-assets renders without them")
        }
        e => anyhow::Error::new(e).context("cannot load the scene"),
    })?;
    if !args.quiet {
        for w in &session.scene().warnings {
            eprintln!("lightcuts: warning: {}", one_line(w));
        }
    }
    Ok(session)
}

/// Refuse a run whose memory estimate exceeds `--memory-limit` or else the
/// machine's available memory (no check where neither is known).
fn check_memory(args: &RenderArgs, session: &Session, request: &RenderRequest, threads: usize) -> Result<()> {
    use lightcuts::resources::{Estimate, Limit, LimitSource, Workload};
    let limit = match args.memory_limit {
        Some(bytes) => Some(Limit {
            bytes,
            source: LimitSource::User,
        }),
        None => Limit::available(),
    };
    let Some(limit) = limit else {
        return Ok(());
    };
    let config = session.resolve(request)?;
    let r = &config.render;
    let gathers = !matches!(config.method, lightcuts::Method::Brute | lightcuts::Method::Lightcuts);
    let mut w = Workload::new(
        session.scene(),
        r.width,
        r.height,
        r.spp,
        u64::from(config.lights.indirect),
        u64::from(config.lights.area_samples),
        u64::from(config.lights.environment_lights),
        gathers,
        threads,
    );
    if let Some(dir) = &args.cache {
        w.cache_bytes = std::fs::metadata(cache_file(dir)).map_or(0, |m| m.len());
    }
    Ok(Estimate::of(&w).check(limit)?)
}

/// The cache file inside a `--cache` directory.
fn cache_file(dir: &Path) -> PathBuf {
    dir.join("precomputed.lcpc")
}

/// A progress reporter for the library's named stages: one bar per stage on stderr.
struct StageBars {
    quiet: bool,
    current: std::sync::Mutex<Option<(String, ProgressBar)>>,
}

impl StageBars {
    fn new(quiet: bool) -> Self {
        StageBars {
            quiet,
            current: std::sync::Mutex::new(None),
        }
    }
    fn report(&self, stage: &str, done: u64, total: u64) {
        if self.quiet {
            return;
        }
        let Ok(mut cur) = self.current.lock() else {
            return;
        };
        if cur.as_ref().is_none_or(|(name, _)| name != stage) {
            if let Some((_, bar)) = cur.take() {
                bar.finish_and_clear();
            }
            let style = ProgressStyle::with_template("{elapsed_precise} {msg:>18} [{bar:40}] {pos}/{len}, eta {eta}")
                .unwrap_or_else(|_| ProgressStyle::default_bar())
                .progress_chars("=> ");
            let bar = ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr()).with_style(style);
            bar.set_message(stage.to_string());
            *cur = Some((stage.to_string(), bar));
        }
        if let Some((_, bar)) = cur.as_ref() {
            bar.set_length(total);
            bar.set_position(done);
        }
    }
    fn finish(&self) {
        if let Ok(mut cur) = self.current.lock() {
            if let Some((_, bar)) = cur.take() {
                bar.finish_and_clear();
            }
        }
    }
}

/// `lightcuts precompute`: stages (a)-(c) of Precomputed MDLC into the cache directory.
fn precompute(args: &RenderArgs, threads: usize, start: Instant) -> Result<()> {
    let Some(dir) = &args.cache else {
        bail!("precompute needs the cache directory to write: --cache DIR");
    };
    if let Some(path) = &args.stats {
        check_writable(path).context("--stats: cannot create a file there")?;
    }
    let t = Instant::now();
    let mut session = open_session(args)?;
    let load = seconds(t);
    let mut request = args.request(&session)?;
    // The static part is what is cached: no filling.
    request.sockets.clear();
    check_memory(args, &session, &request, threads)?;
    if dir.exists() && !dir.is_dir() {
        bail!("--cache: {} is not a directory", dir.display());
    }
    std::fs::create_dir_all(dir).with_context(|| format!("--cache: cannot create the directory {}", dir.display()))?;
    let file = cache_file(dir);
    check_writable(&file).context("--cache: cannot create the cache there")?;
    let bars = StageBars::new(args.quiet);
    let progress = |stage: &str, done: u64, total: u64| bars.report(stage, done, total);
    let res = session
        .precompute(&file, &request, &progress, &CancelToken::new())
        .context("precomputation failed");
    bars.finish();
    let (st, config) = res?;
    let scene = session.scene();
    let r = &config.render;
    let total = seconds(start);
    if let Some(path) = &args.stats {
        let report = serde_json::json!({
            "scene": scene.name,
            "method": "precompute",
            "width": r.width,
            "height": r.height,
            "spp": r.spp,
            "error": r.error,
            "max_cut": r.max_cut,
            "seed": r.seed,
            "indirect": config.lights.indirect,
            "threads": threads,
            "triangles": scene.mesh.len(),
            "sockets": scene.sockets.iter().map(|s| s.name.clone()).collect::<Vec<_>>(),
            "cache": file,
            "time_s": { "load": load, "total": total },
            "precompute": st,
            "peak_rss_bytes": peak_rss_bytes(),
        });
        let mut json = serde_json::to_string_pretty(&report).context("cannot encode the statistics")?;
        json.push('\n');
        if let Err(e) = write_file_atomic(path, json.as_bytes()) {
            let _ = std::fs::remove_file(&file);
            return Err(e).context("cannot write the statistics");
        }
    }
    if !args.quiet {
        eprintln!(
            "lightcuts: precomputed {}x{}, {} spp, {} sockets: {} static lights ({} VPLs, {} particles saved); \
             pixels {} colour-only, {} with {} unknown pairs, {} conditional (camera paths cross a socket box); mean static cut {:.1}; \
             particles {:.2} s, tree {:.2} s, cuts {:.2} s, write {:.2} s, total {:.2} s; cache {:.1} MiB, \
             peak memory {} -> {}",
            r.width,
            r.height,
            r.spp,
            scene.sockets.len(),
            st.static_lights,
            st.static_vpls,
            st.saved_particles,
            st.resolved_pixels,
            st.cut_pixels,
            st.unknown_nodes,
            st.socket_pixels,
            st.cut_mean,
            st.particle_seconds,
            st.tree_seconds,
            st.cuts_seconds,
            st.write_seconds,
            total,
            st.cache_bytes as f64 / 1048576.0,
            peak_rss_bytes().map_or("unknown".to_string(), |b| format!("{:.0} MiB", b as f64 / 1048576.0)),
            file.display()
        );
    }
    Ok(())
}

/// `lightcuts render`, inside the worker pool: a session, one request, the files.
fn render(args: &RenderArgs, threads: usize, start: Instant) -> Result<()> {
    let mut session = open_session(args)?;
    let request = args.request(&session)?;
    check_memory(args, &session, &request, threads)?;
    session.set_cache(args.cache.as_deref().map(cache_file));
    // One render: nothing to keep for a next one.
    session.keep_gather_points(false);
    let bars = StageBars::new(args.quiet);
    let progress = |stage: &str, done: u64, total: u64| bars.report(stage, done, total);
    let res = session.render(&request, &progress, &CancelToken::new());
    bars.finish();
    let out = res.with_context(|| match request.method {
        Some(lightcuts::Method::Pmdlc(_)) => "precomputed rendering failed",
        _ => "rendering failed",
    })?;

    // Write the outputs; a later failure removes the earlier ones.
    let t = Instant::now();
    let mut written = Written(Vec::new());
    let aovs: [(&str, &[f32]); 1] = [("cut_size", &out.cut_size)];
    write_image(&args.output, &out.image, args.exposure, &aovs).context("cannot write the image")?;
    written.0.push(args.output.clone());
    if let Some(path) = &args.cut_image {
        let heat = false_colour(&out.cut_size, out.image.width, out.image.height);
        write_image(path, &heat, 0.0, &aovs).context("cannot write the cut-size image")?;
        written.0.push(path.clone());
    }
    let mut report = out.report.clone();
    report.time_s.write = seconds(t);
    report.time_s.total = seconds(start);
    if let Some(path) = &args.stats {
        let mut json = serde_json::to_string_pretty(&report).context("cannot encode the statistics")?;
        json.push('\n');
        write_file_atomic(path, json.as_bytes()).context("cannot write the statistics")?;
    }
    written.keep();
    let (hybrid_stats, pmdlc) = (&out.hybrid, &out.pmdlc);
    let (rs, times, config) = (&out.stats, &report.time_s, &out.settings.render);

    if let (Some(h), false) = (hybrid_stats, args.quiet) {
        eprintln!(
            "lightcuts: hybrid {}x{} regions ({} in all), {:?} visibility: regional pass {:.2} s, gather points {:.2} s, \
             reconstruction {:.2} s (visibility {:.2} s, {:.1}% of the total, {:.3e} rays at {:.2} M rays/s), \
             refinement {:.2} s; {} unique regional lights, mean regional cut {:.1}, mean final cut {:.1}",
            h.regions.0,
            h.regions.1,
            h.region_count,
            h.visibility.unwrap_or(lightcuts::hybrid::Coherence::Coherent),
            h.regional_seconds,
            h.gather_seconds,
            h.reconstruction_seconds,
            h.visibility_seconds,
            100.0 * h.visibility_share,
            h.visibility_rays as f64,
            h.visibility_rays_per_second / 1e6,
            h.refinement_seconds,
            h.unique_lights,
            h.regional_cut_mean,
            h.final_cut_mean
        );
    }
    if let (Some(p), false) = (pmdlc, args.quiet) {
        if p.materials_edited > 0 {
            eprintln!(
                "lightcuts: warning: {} static material(s) changed since the precomputation: {} cached pixels \
                 re-shaded, {} cut again; light reflected off the edited materials onto other surfaces is still \
                 the precomputed one until `lightcuts precompute` runs again",
                p.materials_edited, p.reshaded_pixel_count, p.material_recut_pixel_count
            );
        }
        eprintln!(
            "lightcuts: pmdlc stages: load {:.2} s, dynamic lights {:.2} s ({} lights, {} VPLs; {} static VPLs \
             subtracted, {} saved paths unchanged), trees {:.2} s, \
             gather points {:.2} s, cut reconstruction {:.2} s, visibility resolution {:.2} s ({} unknown pairs, \
             {} blocked), dynamic refinement {:.2} s, socket pixels {:.2} s ({} socket + {} recut pixels; {} conditional \
             cuts kept); cache {:.1} MiB",
            p.load_seconds,
            p.dynamic_lights_seconds,
            p.dynamic_lights,
            p.dynamic_vpls,
            p.removed_vpls,
            p.unchanged_particles,
            p.trees_seconds,
            p.gather_points,
            p.cut_reconstruction,
            p.visibility_resolution,
            p.unknown_pairs,
            p.unknown_blocked,
            p.dynamic_refinement,
            p.socket_pixels,
            p.socket_pixel_count,
            p.recut_pixel_count,
            p.conditional_kept_count,
            p.cache_bytes as f64 / 1048576.0,
        );
    }

    if !args.quiet {
        eprintln!(
            "lightcuts: {}x{} {}, {} spp: {} lights ({} VPLs), mean cut {:.1} (max {}), {:.3e} shadow rays; \
             load {:.2} s, bvh {:.2} s, lights {:.2} s, tree {:.2} s, render {:.2} s, total {:.2} s, \
             peak memory {} -> {}",
            config.width,
            config.height,
            report.method,
            config.spp,
            report.lights.total,
            report.lights.vpl,
            rs.cut_mean,
            rs.cut_max,
            rs.shadow_rays as f64,
            times.load,
            times.bvh,
            times.lights,
            times.tree,
            times.render,
            times.total,
            peak_rss_bytes().map_or("unknown".to_string(), |b| format!("{:.0} MiB", b as f64 / 1048576.0)),
            args.output.display()
        );
    }
    Ok(())
}
