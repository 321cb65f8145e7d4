//! The library as a long-lived session: one loaded scene, kept prepared, and
//! one render call for every method.
//!
//! ```no_run
//! use lightcuts::session::{RenderRequest, Session};
//! use lightcuts::control::CancelToken;
//! let mut session = Session::load("builtin:cornell-sockets").unwrap();
//! let mut request = RenderRequest::new("mdlc".parse().unwrap());
//! request.settings.width = Some(128);
//! request.settings.height = Some(128);
//! request.sockets = vec![("short".into(), "lamp".into())];
//! let cancel = CancelToken::new();
//! let result = session.render(&request, &|stage, done, total| eprintln!("{stage} {done}/{total}"), &cancel).unwrap();
//! println!("{}", serde_json::to_string_pretty(&result.report).unwrap());
//! ```
//!
//! A [`RenderRequest`] describes the whole state of a render — method and
//! settings, socket filling, diffuse-colour edits, camera — not a change:
//! the session compares it with what it holds and redoes only the stages
//! the difference invalidates:
//!
//! | change from the previous render | stages run again ([`Stage`]) |
//! |---|---|
//! | a socket's variant | `Fill`, `Accel`, `Lights`, `Trees` (pmdlc: `Fill`, `Accel`, `DynamicLights`), `Pixels` |
//! | a diffuse colour (`kd`, of a static material or of socket content) | `Fill`, `Lights`, `Trees` (pmdlc: `Fill`, `DynamicLights`), `Pixels` |
//! | camera or image size | `Pixels` (pmdlc: the cache is for one view and size: `OpenCache`, `DynamicLights`, `Pixels`) |
//! | method, ε, max cut, spp, specular depth | `Pixels` (pmdlc: `DynamicLights`, `Pixels`) |
//! | light settings (indirect, seed, area samples, clamp, env lights) | `Lights`, `Trees`, `Pixels` |
//! | fast rays | `Accel`, `Lights`, `Trees`, `Pixels` |
//! | nothing | `Pixels` (pmdlc: `DynamicLights`, `Pixels`) |
//!
//! With results kept ([`Session::keep_results`], off by default; the
//! studio keeps eight), a request identical to one of the latest renders
//! runs nothing: it gets that render's result ([`RenderResult::reused`]).
//!
//! Precomputed MDLC's cache ([`Session::set_cache`]) is opened and checked
//! once, and its static trees built once, for as long as its view and
//! settings stay those of the requests. Each render's [`RenderResult::ran`]
//! lists the stages it ran.
//!
//! Every render takes a progress callback `(stage, done, total)` and a
//! [`CancelToken`]; a cancelled render returns [`Error::Cancelled`] and no
//! image.

mod plan;
mod preview;
mod report;
mod settings;

pub use crate::scene::load::LoadOptions;
pub use plan::{same_view, Pass, PassPlan, PassPlanner};
pub use preview::PreviewParams;
pub use report::{peak_rss_bytes, socket_choice, CutSize, LightCounts, Report, Times};
pub use settings::{Resolved, Settings, MAX_SIDE};

use crate::accel::{Accel, AccelParams, AccelParts};
use crate::control::{CancelToken, Control, Progress};
use crate::error::{Error, Result};
use crate::hybrid::HybridStats;
use crate::image::Image;
use crate::light_tree::{LightTrees, TreeParams};
use crate::lights::{LightParams, LightSet};
use crate::method::Method;
use crate::precomputed::{OpenCache, PmdlcStats, PrecomputeParams, PrecomputeStats};
use crate::render::{RenderOutput, RenderParams, RenderStats};
use crate::scene::{Camera, Film, Scene};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// A stage of the pipeline that a session keeps and may skip (see the module doc's table).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Stage {
    /// The scene with the request's socket filling and diffuse colours.
    Fill,
    /// The ray-tracing structure (Embree BVH) of the filled scene.
    Accel,
    /// Direct lights and the particle trace's VPLs of the filled scene.
    Lights,
    /// The light trees.
    Trees,
    /// Precomputed MDLC: opening and checking the cache, decoding the
    /// static lights and building their trees.
    OpenCache,
    /// Precomputed MDLC: the dynamic lights and trees of the filling.
    DynamicLights,
    /// Gather points and cuts of every pixel: the image.
    Pixels,
}

/// One render's whole state: what to render, not what changed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RenderRequest {
    /// The method and its own settings; `None` takes the scene's `[render]`
    /// method, else MDLC.
    pub method: Option<Method>,
    /// Size, samples, ε, ... (`None`s take the scene's values or the defaults).
    pub settings: Settings,
    /// `(socket, variant)` names; a socket not named holds its `empty` variant.
    pub sockets: Vec<(String, String)>,
    /// `(material, [r, g, b])`: diffuse reflectances (linear, 0 to 1) set on
    /// every material of that name, on top of the scene as loaded.
    pub kd: Vec<(String, [f32; 3])>,
    /// The camera; `None` keeps the scene's.
    pub camera: Option<Camera>,
}

impl RenderRequest {
    /// A request for `method` with everything else the scene's or default.
    pub fn new(method: Method) -> Self {
        RenderRequest {
            method: Some(method),
            ..Default::default()
        }
    }
}

/// Seconds of the stages one render ran (0 for those it skipped).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimes {
    /// [`Stage::Fill`].
    pub fill: f64,
    /// [`Stage::Accel`].
    pub bvh: f64,
    /// [`Stage::Lights`] (pmdlc: [`Stage::DynamicLights`]' lights).
    pub lights: f64,
    /// [`Stage::Trees`] (pmdlc: the dynamic trees, and the static ones when the cache was opened).
    pub tree: f64,
    /// [`Stage::Pixels`] (pmdlc: with the opening of the cache).
    pub render: f64,
    /// The whole call.
    pub total: f64,
}

/// What a render returns.
#[derive(Clone, Debug)]
pub struct RenderResult {
    /// The image: linear RGB, `image.pixels` row by row from the top.
    pub image: Image,
    /// The cut size of every pixel, in the image's order (the `cut_size` AOV).
    pub cut_size: Vec<f32>,
    /// The renderer's counters.
    pub stats: RenderStats,
    /// Hybrid MDLC's phases, for [`Method::Hybrid`].
    pub hybrid: Option<HybridStats>,
    /// Precomputed MDLC's stages, for [`Method::Pmdlc`].
    pub pmdlc: Option<PmdlcStats>,
    /// The stages this render ran, in order.
    pub ran: Vec<Stage>,
    /// Their times.
    pub times: StageTimes,
    /// The settings it rendered with.
    pub settings: Resolved,
    /// The statistics report: the object `lightcuts render --stats` writes as
    /// JSON (`time_s.write` is 0 and `time_s.total` the call's time: a front
    /// end that writes files sets them).
    pub report: Report,
    /// True when this is the kept result of an identical earlier request
    /// ([`Session::keep_results`]): nothing ran (`ran` is empty, `times`
    /// holds only this call's), and `report` and the counters are the
    /// earlier render's.
    pub reused: bool,
}

struct Filled {
    sockets: Vec<(String, String)>,
    kd: Vec<(String, [f32; 3])>,
    scene: Scene,
}

struct BuiltAccel {
    sockets: Vec<(String, String)>,
    params: AccelParams,
    accel: Accel,
}

struct BuiltLights {
    sockets: Vec<(String, String)>,
    kd: Vec<(String, [f32; 3])>,
    accel: AccelParams,
    params: LightParams,
    tree: TreeParams,
    lights: LightSet,
    trees: LightTrees,
}

struct OpenedCache {
    /// What the cache was checked against: the view and the settings it depends on.
    key: String,
    cache: OpenCache,
}

/// A loaded scene kept prepared between renders (see the module doc).
pub struct Session {
    scene: Scene,
    load_seconds: f64,
    renders: u64,
    filled: Option<Filled>,
    accel: Option<BuiltAccel>,
    /// The bottom-level BVHs of the static part and the socket variants.
    parts: Option<AccelParts>,
    lights: Option<BuiltLights>,
    cache_path: Option<PathBuf>,
    cache: Option<OpenedCache>,
    /// Keep the cache's unconditional gather points between pmdlc renders
    /// ([`Session::keep_gather_points`]).
    keep_points: bool,
    /// The latest results, oldest first, for requests made again
    /// ([`Session::keep_results`]).
    results: std::collections::VecDeque<KeptResult>,
    keep_results: usize,
}

/// A result kept for an identical later request: the request, its pixel
/// stride, and the result.
struct KeptResult {
    request: RenderRequest,
    stride: u32,
    result: RenderResult,
}

/// The scene named `spec`: a scene file (TOML, pbrt-v4, glTF, OBJ, PLY) or a
/// built-in scene, `builtin:cornell-box` or `builtin:cornell-sockets` (the
/// box with sockets `short` and `tall`).
pub fn load_scene(spec: &Path) -> Result<Scene> {
    load_scene_with(spec, &LoadOptions::default())
}

/// [`load_scene`] with loading options (e.g. going on without missing textures).
pub fn load_scene_with(spec: &Path, opts: &LoadOptions) -> Result<Scene> {
    match spec.to_str() {
        Some("builtin:cornell-box") => Ok(crate::scene::cornell::cornell_box()),
        Some("builtin:cornell-sockets") => Ok(crate::scene::cornell::cornell_box_with_sockets()),
        Some(s) if s.starts_with("builtin:") => Err(Error::InvalidParam(format!(
            "unknown built-in scene `{s}` (built-in: builtin:cornell-box, builtin:cornell-sockets)"
        ))),
        _ => crate::scene::load::load_with(spec, opts),
    }
}

fn sorted<T: Clone + PartialOrd>(v: &[(String, T)]) -> Vec<(String, T)> {
    let mut v = v.to_vec();
    v.sort_by(|a, b| a.0.cmp(&b.0));
    v
}

impl Session {
    /// A session over `scene` (as loaded: sockets unfilled, materials as the file gives them).
    pub fn new(scene: Scene) -> Session {
        Session {
            scene,
            load_seconds: 0.0,
            renders: 0,
            filled: None,
            accel: None,
            parts: None,
            lights: None,
            cache_path: None,
            cache: None,
            keep_points: true,
            results: std::collections::VecDeque::new(),
            keep_results: 0,
        }
    }

    /// Keep the results of the latest `n` renders (default 0: none) and
    /// answer a request identical to one of them (the same request, and for
    /// [`Session::render_pmdlc_strided`] the same stride) with its kept
    /// result instead of rendering again: the same image bit for bit, since
    /// a render is a function of its request and the scene, with
    /// [`RenderResult::reused`] set and nothing run. A designer who toggles
    /// between two variants gets the one seen before at once. Forgotten
    /// whenever the cache changes ([`Session::set_cache`], a cache opened
    /// again or precomputed over). A full result at 683×384 is about 4 MiB.
    pub fn keep_results(&mut self, n: usize) {
        self.keep_results = n;
        while self.results.len() > n {
            self.results.pop_front();
        }
    }

    /// Keep (`true`, the default) or do not keep, between Precomputed MDLC
    /// renders, the gather points of the pixels whose camera paths never
    /// enter a socket box (the same for every filling, so a later render
    /// skips finding them; about 150 bytes per gather point, ~300 MiB at
    /// 683×384 with 8 per pixel). A session that renders once (the command
    /// line) saves their memory and the time to store them.
    pub fn keep_gather_points(&mut self, keep: bool) {
        self.keep_points = keep;
        if let Some(c) = &mut self.cache {
            c.cache.keep_points(keep);
        }
    }

    /// Load the scene `spec` names ([`load_scene`]) into a new session.
    pub fn load(spec: impl AsRef<Path>) -> Result<Session> {
        Session::load_with(spec, &LoadOptions::default())
    }

    /// [`Session::load`] with loading options ([`LoadOptions`]).
    pub fn load_with(spec: impl AsRef<Path>, opts: &LoadOptions) -> Result<Session> {
        let t = Instant::now();
        let scene = load_scene_with(spec.as_ref(), opts)?;
        let mut s = Session::new(scene);
        s.load_seconds = t.elapsed().as_secs_f64();
        Ok(s)
    }

    /// The scene as loaded.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// Every socket's name with its variants' names (`empty` first).
    pub fn sockets(&self) -> Vec<(String, Vec<String>)> {
        self.scene
            .sockets
            .iter()
            .map(|s| (s.name.clone(), s.variants.iter().map(|v| v.name.clone()).collect()))
            .collect()
    }

    /// The scene's materials (static ones, then each variant's), by name
    /// with their diffuse reflectance as loaded, in the terms a `kd` edit
    /// takes ([`crate::scene::Material::reflectance`]: for a coated diffuse
    /// material the base's reflectance under the coat); a name appears once.
    pub fn materials(&self) -> Vec<(String, [f32; 3])> {
        let mut out: Vec<(String, [f32; 3])> = Vec::new();
        let all = self.scene.materials.iter().chain(
            self.scene
                .sockets
                .iter()
                .flat_map(|s| s.variants.iter().flat_map(|v| v.materials.iter())),
        );
        for m in all {
            if !out.iter().any(|(n, _)| n == &m.name) {
                out.push((m.name.clone(), m.reflectance().to_array()));
            }
        }
        out
    }

    /// Render [`Method::Pmdlc`] from the cache file at `path` (`None`: no
    /// cache). The cache is opened at the next pmdlc render and kept open.
    pub fn set_cache(&mut self, path: Option<PathBuf>) {
        if self.cache_path != path {
            self.cache = None;
        }
        // The file may have been written again under the same name.
        self.results.clear();
        self.cache_path = path;
    }

    /// The cache file pmdlc renders from, if any.
    pub fn cache_path(&self) -> Option<&Path> {
        self.cache_path.as_deref()
    }

    /// Settle the settings of `request` for this scene (defaults, the scene's
    /// `[render]` table, the request), without rendering.
    pub fn resolve(&self, request: &RenderRequest) -> Result<Resolved> {
        Resolved::resolve(&self.scene, request.method, &request.settings)
    }

    /// An error unless `name` is a material of the scene (static, or of any
    /// socket variant), listing the names.
    fn check_material_name(&self, name: &str) -> Result<()> {
        let mut names: Vec<String> = self.materials().into_iter().map(|(n, _)| n).collect();
        if names.iter().any(|n| n == name) {
            return Ok(());
        }
        names.sort_unstable();
        Err(Error::InvalidParam(format!(
            "no material named `{name}` (materials: {})",
            names.join(", ")
        )))
    }

    /// The filled scene of `request` (cached).
    fn fill(&mut self, request: &RenderRequest, ran: &mut Vec<Stage>, times: &mut StageTimes) -> Result<()> {
        let (sockets, kd) = (sorted(&request.sockets), request.kd.clone());
        if self.filled.as_ref().is_some_and(|f| f.sockets == sockets && f.kd == kd) {
            return Ok(());
        }
        let t = Instant::now();
        // Refill the scene held in place (no copy of the static part), or
        // start from a copy of the scene as loaded.
        let mut scene = match self.filled.take() {
            Some(f) => f.scene,
            None => self.scene.clone(),
        };
        if !self.scene.sockets.is_empty() || !sockets.is_empty() {
            scene.fill_sockets(&request.sockets)?;
        }
        // The static materials as loaded (the filling appended fresh copies of
        // the chosen variants' materials), then the request's edits: a name
        // may be a static material or a socket content's (a variant not
        // chosen now takes the edit when it is).
        let n = self.scene.materials.len();
        scene.materials[..n].clone_from_slice(&self.scene.materials);
        for (name, rgb) in &kd {
            self.check_material_name(name)?;
            let rgb = crate::math::Vec3::from_array(*rgb);
            if scene.materials.iter().any(|m| &m.name == name) {
                crate::scene::set_diffuse_of(&mut scene.materials, name, rgb)?;
            } else {
                // Only in a variant that is not chosen: check the value alone.
                let mut probe = [crate::scene::Material {
                    name: name.clone(),
                    ..Default::default()
                }];
                crate::scene::set_diffuse_of(&mut probe, name, rgb)?;
            }
        }
        self.filled = Some(Filled { sockets, kd, scene });
        ran.push(Stage::Fill);
        times.fill = t.elapsed().as_secs_f64();
        Ok(())
    }

    /// Stages up to the light trees for `request`, from what the session
    /// holds: the filled scene, its accelerator, lights and trees (for the
    /// methods other than pmdlc, which takes its lights from the cache).
    pub fn prepare(&mut self, request: &RenderRequest) -> Result<Prepared<'_>> {
        let settings = self.resolve(request)?;
        let mut ran = Vec::new();
        let mut times = StageTimes::default();
        self.prepare_impl(request, &settings, true, &Control::none(), &mut ran, &mut times)?;
        let f = self.filled.as_ref().expect("filled");
        let a = self.accel.as_ref().expect("accel");
        let l = self.lights.as_ref().expect("lights");
        Ok(Prepared {
            scene: &f.scene,
            accel: &a.accel,
            lights: &l.lights,
            trees: &l.trees,
            ran,
            times,
        })
    }

    fn prepare_impl(
        &mut self,
        request: &RenderRequest,
        settings: &Resolved,
        lights: bool,
        ctl: &Control,
        ran: &mut Vec<Stage>,
        times: &mut StageTimes,
    ) -> Result<()> {
        ctl.check()?;
        self.fill(request, ran, times)?;
        let filled = self.filled.as_mut().expect("filled");
        filled.scene.film = Film {
            width: settings.render.width,
            height: settings.render.height,
        };
        if let Some(c) = &request.camera {
            filled.scene.camera = *c;
        } else {
            filled.scene.camera = self.scene.camera;
        }
        let sockets = &filled.sockets;
        if !self
            .accel
            .as_ref()
            .is_some_and(|a| &a.sockets == sockets && a.params == settings.accel)
        {
            ctl.check()?;
            let t = Instant::now();
            self.accel = None;
            self.lights = None;
            // Sockets as instances: the static part's BVH is built once, each
            // variant's the first time it is used.
            let accel = if self.scene.sockets.is_empty() {
                Accel::build_with(&filled.scene, &settings.accel)?
            } else {
                if self.parts.as_ref().map(|p| p.params()) != Some(settings.accel) {
                    self.parts = None;
                    self.parts = Some(AccelParts::new(&filled.scene, &settings.accel)?);
                }
                self.parts.as_mut().expect("parts").accel(&filled.scene)?
            };
            self.accel = Some(BuiltAccel {
                sockets: sockets.clone(),
                params: settings.accel,
                accel,
            });
            ran.push(Stage::Accel);
            times.bvh = t.elapsed().as_secs_f64();
        }
        if !lights {
            return Ok(());
        }
        let accel = &self.accel.as_ref().expect("accel").accel;
        let fresh = self.lights.as_ref().is_some_and(|l| {
            &l.sockets == sockets
                && l.kd == filled.kd
                && l.accel == settings.accel
                && l.params == settings.lights
                && l.tree == settings.tree
        });
        if !fresh {
            ctl.check()?;
            self.lights = None;
            let t = Instant::now();
            ctl.report("lights", 0, 1);
            let set = LightSet::generate(&filled.scene, accel, &settings.lights)?;
            ctl.report("lights", 1, 1);
            times.lights = t.elapsed().as_secs_f64();
            ran.push(Stage::Lights);
            ctl.check()?;
            let t = Instant::now();
            ctl.report("trees", 0, 1);
            let trees = LightTrees::build(&set, &settings.tree);
            ctl.report("trees", 1, 1);
            times.tree = t.elapsed().as_secs_f64();
            ran.push(Stage::Trees);
            self.lights = Some(BuiltLights {
                sockets: sockets.clone(),
                kd: filled.kd.clone(),
                accel: settings.accel,
                params: settings.lights.clone(),
                tree: settings.tree.clone(),
                lights: set,
                trees,
            });
        }
        Ok(())
    }

    /// Render `request`: the image, its cut sizes, counters, stage times and
    /// the statistics report. `progress` gets `(stage, done, total)`
    /// (`"lights"`, `"trees"`, `"dynamic lights"`, `"regional"`, `"pixels"`);
    /// once `cancel` is cancelled the render stops and returns
    /// [`Error::Cancelled`]. What the session had prepared stays valid after
    /// an error or a cancellation.
    pub fn render(
        &mut self,
        request: &RenderRequest,
        progress: &Progress<'_>,
        cancel: &CancelToken,
    ) -> Result<RenderResult> {
        self.render_impl(request, 1, progress, cancel)
    }

    /// [`Session::render`] of a pmdlc `request` at every `stride`-th pixel
    /// of every `stride`-th row (`stride` ≥ 1;
    /// [`crate::precomputed::OpenCache::render_strided`]): an image
    /// `⌈width / stride⌉ × ⌈height / stride⌉` whose pixels are those of the
    /// full render at the same places, bit for bit. A preview from the cache
    /// (the studio's). Any other method is refused ([`Error::InvalidParam`]).
    pub fn render_pmdlc_strided(
        &mut self,
        request: &RenderRequest,
        stride: u32,
        progress: &Progress<'_>,
        cancel: &CancelToken,
    ) -> Result<RenderResult> {
        self.render_impl(request, stride, progress, cancel)
    }

    fn render_impl(
        &mut self,
        request: &RenderRequest,
        stride: u32,
        progress: &Progress<'_>,
        cancel: &CancelToken,
    ) -> Result<RenderResult> {
        let start = Instant::now();
        let ctl = Control::new(progress, cancel);
        ctl.check()?;
        if let Some(i) = self
            .results
            .iter()
            .position(|k| k.stride == stride && &k.request == request)
        {
            let kept = self.results.remove(i).expect("found");
            let mut res = kept.result.clone();
            self.results.push_back(kept);
            res.reused = true;
            res.report.reused = true;
            res.ran.clear();
            res.times = StageTimes {
                total: start.elapsed().as_secs_f64(),
                ..StageTimes::default()
            };
            return Ok(res);
        }
        let res = self.render_new(request, stride, ctl, start)?;
        if self.keep_results > 0 {
            if self.results.len() >= self.keep_results {
                self.results.pop_front();
            }
            self.results.push_back(KeptResult {
                request: request.clone(),
                stride,
                result: res.clone(),
            });
        }
        Ok(res)
    }

    /// [`Session::render_impl`] of a request not kept.
    fn render_new(
        &mut self,
        request: &RenderRequest,
        stride: u32,
        ctl: Control,
        start: Instant,
    ) -> Result<RenderResult> {
        let settings = self.resolve(request)?;
        let mut ran = Vec::new();
        let mut times = StageTimes::default();
        let pmdlc = matches!(settings.method, Method::Pmdlc(_));
        if stride != 1 && !pmdlc {
            return Err(Error::InvalidParam(format!(
                "a pixel stride ({stride}) is for method pmdlc only, not {}",
                settings.method.name()
            )));
        }
        self.prepare_impl(request, &settings, !pmdlc, &ctl, &mut ran, &mut times)?;
        ctl.check()?;
        let scene = &self.filled.as_ref().expect("filled").scene;
        let accel = &self.accel.as_ref().expect("accel").accel;
        let (out, lights, hybrid, pm) = match settings.method {
            Method::Brute | Method::Lightcuts | Method::Mdlc => {
                let l = self.lights.as_ref().expect("lights");
                let t = Instant::now();
                let out = crate::render::render_with(scene, accel, &l.lights, &l.trees, &settings.render, &ctl, None)?;
                times.render = t.elapsed().as_secs_f64();
                (out, crate::session::LightCounts::of(&l.lights), None, None)
            }
            Method::Hybrid(h) => {
                let l = self.lights.as_ref().expect("lights");
                let t = Instant::now();
                let (out, st) =
                    crate::hybrid::render_with(scene, accel, &l.lights, &l.trees, &settings.render, &h, &ctl)?;
                times.render = t.elapsed().as_secs_f64();
                (out, crate::session::LightCounts::of(&l.lights), Some(st), None)
            }
            Method::Pmdlc(_) => {
                let Some(path) = self.cache_path.clone() else {
                    return Err(Error::InvalidParam(
                        "method pmdlc needs the cache of a precomputation (Session::set_cache)".into(),
                    ));
                };
                let pp = settings.precompute_params();
                let key = cache_view_key(scene, &pp);
                let t = Instant::now();
                let mut opened_now = 0.0;
                if self.cache.as_ref().is_none_or(|c| c.key != key) {
                    self.cache = None;
                    self.results.clear();
                    let mut cache = OpenCache::open(scene, &path, &pp)?;
                    cache.keep_points(self.keep_points);
                    opened_now = cache.trees_seconds;
                    self.cache = Some(OpenedCache { key, cache });
                    ran.push(Stage::OpenCache);
                }
                let cache = &self.cache.as_ref().expect("opened").cache;
                let mut res = cache.render_strided(scene, accel, &pp, &ctl, stride)?;
                ran.push(Stage::DynamicLights);
                res.stats.trees_seconds += opened_now;
                times.lights = res.stats.dynamic_lights_seconds;
                times.tree = res.stats.trees_seconds;
                times.render = t.elapsed().as_secs_f64() - times.lights - times.tree;
                (
                    res.output,
                    crate::session::LightCounts::of(&res.lights),
                    None,
                    Some(res.stats),
                )
            }
        };
        ran.push(Stage::Pixels);
        times.total = start.elapsed().as_secs_f64();
        let load = times.fill + if self.renders == 0 { self.load_seconds } else { 0.0 };
        self.renders += 1;
        let report = self.report(&settings, &out, lights, &times, load, hybrid.clone(), pm.clone());
        Ok(RenderResult {
            image: out.image,
            cut_size: out.cut_size,
            stats: out.stats,
            hybrid,
            pmdlc: pm,
            ran,
            times,
            settings,
            report,
            reused: false,
        })
    }

    #[allow(clippy::too_many_arguments)]
    fn report(
        &self,
        settings: &Resolved,
        out: &RenderOutput,
        lights: LightCounts,
        times: &StageTimes,
        load: f64,
        hybrid: Option<HybridStats>,
        pmdlc: Option<PmdlcStats>,
    ) -> Report {
        let scene = &self.filled.as_ref().expect("filled").scene;
        let (r, l) = (&settings.render, &settings.lights);
        let rs = &out.stats;
        Report {
            scene: scene.name.clone(),
            method: settings.method.name().to_string(),
            width: r.width,
            height: r.height,
            spp: r.spp,
            error: r.error,
            max_cut: r.max_cut,
            seed: r.seed,
            indirect: l.indirect,
            area_samples: l.area_samples,
            clamp: l.clamp_distance,
            env_lights: l.environment_lights,
            specular_depth: r.specular_depth,
            clamp_compensation: r.clamp_compensation.enabled && !matches!(settings.method, Method::Pmdlc(_)),
            triangles: scene.mesh.len(),
            threads: rayon::current_num_threads(),
            lights,
            time_s: Times {
                load,
                bvh: times.bvh,
                lights: times.lights,
                tree: times.tree,
                render: times.render,
                write: 0.0,
                total: times.total,
            },
            cut_size: CutSize {
                mean: rs.cut_mean,
                max: rs.cut_max,
            },
            shadow_rays: rs.shadow_rays,
            peak_rss_bytes: peak_rss_bytes(),
            skipped_degenerate_triangles: scene.skipped_degenerate,
            warnings: scene.warnings.clone(),
            sockets: socket_choice(scene),
            render_stats: rs.clone(),
            pmdlc,
            hybrid,
            reused: false,
        }
    }

    /// Precomputed MDLC's stages (a)–(c) for `request`'s view, size and
    /// settings (its sockets are ignored: the static part is cached; its
    /// diffuse edits are applied), written atomically to the cache file
    /// `path`. `progress` gets `(stage, done, total)`.
    pub fn precompute(
        &mut self,
        path: &Path,
        request: &RenderRequest,
        progress: &Progress<'_>,
        cancel: &CancelToken,
    ) -> Result<(PrecomputeStats, Resolved)> {
        let settings = self.resolve(request)?;
        let ctl = Control::new(progress, cancel);
        ctl.check()?;
        let mut scene = self.scene.clone();
        for (name, rgb) in &request.kd {
            self.check_material_name(name)?;
            // Socket content's materials do not enter the precomputation.
            if scene.materials.iter().any(|m| &m.name == name) {
                scene.set_diffuse(name, crate::math::Vec3::from_array(*rgb))?;
            }
        }
        scene.film = Film {
            width: settings.render.width,
            height: settings.render.height,
        };
        if let Some(c) = &request.camera {
            scene.camera = *c;
        }
        if self.cache_path.as_deref() == Some(path) {
            self.cache = None;
            self.results.clear();
        }
        let counts = std::sync::Mutex::new(std::collections::HashMap::<String, u64>::new());
        let cumulative = |stage: &str, inc: u64, total: u64| {
            let done = counts.lock().map_or(inc, |mut m| {
                let d = m.entry(stage.to_string()).or_insert(0);
                *d += inc;
                *d
            });
            progress(stage, done, total);
        };
        let st = crate::precomputed::precompute(&scene, &settings.precompute_params(), path, &cumulative)?;
        Ok((st, settings))
    }
}

/// The scene, camera, size and settings an opened cache was checked for:
/// while they stay the same (the static part of a session's scene never
/// changes, diffuse edits are allowed) the cache stays open.
fn cache_view_key(scene: &Scene, p: &PrecomputeParams) -> String {
    let render = RenderParams {
        method: Method::Mdlc,
        ..p.render.clone()
    };
    format!(
        "{:?}",
        (&scene.camera, render, &p.lights, &p.tree, p.accel, p.tile_size)
    )
}

/// The prepared stages of a render ([`Session::prepare`]): for a caller that
/// drives the renderer's modules itself (benchmarks, tests).
pub struct Prepared<'a> {
    /// The filled scene (film and camera those of the request).
    pub scene: &'a Scene,
    /// Its ray-tracing structure.
    pub accel: &'a Accel,
    /// Its lights.
    pub lights: &'a LightSet,
    /// Their trees.
    pub trees: &'a LightTrees,
    /// The stages this call ran.
    pub ran: Vec<Stage>,
    /// Their times.
    pub times: StageTimes,
}
