//! The render thread and the background precomputation.
//!
//! One thread owns the [`Session`] and renders one job at a time: the
//! preview pass, then, for `quality: "final"`, the final pass, each with the
//! method and settings the library's [`PassPlanner`] gives (from the cache
//! when it was made for the request's view — a strided sample of the final
//! image, then the whole — else a reduced hybrid MDLC preview and a hybrid
//! MDLC final with a note saying why). A new job replaces the pending one and cancels
//! the running one: the latest request wins, and a cancelled render leaves
//! the session's prepared stages valid.
//!
//! "Precompute this view" runs on its own thread over a second session made
//! from the same scene (the library's session renders and precomputes
//! through `&mut self`, so one session cannot do both at once); renders go on
//! meanwhile, and once the cache file is written atomically the render
//! thread reopens it for the next job.

use crate::encode;
use crate::request::{CameraSpec, Checked, Names, Quality};
use crate::{Config, StudioError};
use lightcuts::control::CancelToken;
use lightcuts::image::Image;
use lightcuts::method::Method;
use lightcuts::scene::{Camera, Scene};
use lightcuts::session::{PassPlan, PassPlanner, RenderRequest, Session, Settings};
use serde::Serialize;
use serde_json::{json, Value};
use std::collections::VecDeque;
use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::Instant;

/// Jobs whose records (state) are kept; older ids answer 404.
pub const KEPT_JOBS: usize = 256;
/// Jobs whose images are kept; older ones answer 410.
pub const KEPT_IMAGES: usize = 8;
/// Nice value of the render threads: the HTTP threads answer first.
pub const RENDER_NICE: i32 = 10;
/// Shortest interval between two progress events of one stage, milliseconds.
const PROGRESS_MS: u64 = 50;

/// A render pass (the library's plan of an interactive change).
pub use lightcuts::session::Pass;

/// One finished pass of a job.
#[derive(Debug)]
pub struct Rendered {
    /// Which pass.
    pub pass: Pass,
    /// The method's name (`hybrid`, `pmdlc`, ...).
    pub method: String,
    /// The image (linear).
    pub image: Image,
    /// Cut size per pixel.
    pub cut_size: Vec<f32>,
    /// The image as PNG.
    pub png: Vec<u8>,
    /// Seconds from the request to this image.
    pub seconds: f64,
    /// The render's statistics report (the JSON of `lightcuts render --stats`)
    /// with the stages it ran.
    pub stats: Value,
}

/// A job's state.
#[derive(Clone, Debug, PartialEq, Serialize)]
#[serde(rename_all = "lowercase", tag = "state", content = "detail")]
pub enum JobState {
    /// Waiting for the render thread.
    Queued,
    /// Rendering this pass.
    Running(Pass),
    /// Every pass it asked for is done.
    Done,
    /// A newer request replaced it before it finished.
    Cancelled,
    /// Rendering failed.
    Failed(String),
}

/// What is kept of one job.
#[derive(Debug)]
pub struct JobRecord {
    /// Its id.
    pub id: u64,
    /// The quality it asked for.
    pub quality: Quality,
    /// Its state.
    pub state: JobState,
    /// Why the final pass did not use the cache, when it did not.
    pub note: Option<String>,
    /// The preview pass's image.
    pub preview: Option<Arc<Rendered>>,
    /// The final pass's image.
    pub final_: Option<Arc<Rendered>>,
    /// Its images were dropped to make room for newer ones.
    pub evicted: bool,
}

impl JobRecord {
    /// The newest image of this job.
    pub fn latest(&self) -> Option<&Arc<Rendered>> {
        self.final_.as_ref().or(self.preview.as_ref())
    }

    /// The record as the API shows it.
    pub fn to_json(&self) -> Value {
        let pass = |r: &Option<Arc<Rendered>>| {
            r.as_ref().map(|r| {
                json!({
                    "method": r.method, "width": r.image.width, "height": r.image.height,
                    "seconds": r.seconds, "stats": r.stats,
                })
            })
        };
        let (state, detail) = match &self.state {
            JobState::Queued => ("queued", Value::Null),
            JobState::Running(p) => ("running", json!(p)),
            JobState::Done => ("done", Value::Null),
            JobState::Cancelled => ("cancelled", Value::Null),
            JobState::Failed(e) => ("failed", json!(e)),
        };
        json!({
            "id": self.id, "quality": self.quality, "state": state, "detail": detail,
            "note": self.note, "preview": pass(&self.preview), "final": pass(&self.final_),
        })
    }
}

struct Job {
    id: u64,
    checked: Checked,
    cancel: CancelToken,
    start: Instant,
}

/// What the studio knows about its cache.
#[derive(Debug)]
pub struct CacheState {
    /// The cache file.
    pub path: PathBuf,
    /// The camera the cache is believed to be for (None: no usable cache).
    pub camera: Option<Camera>,
    /// The render thread must reopen the file before its next job.
    pub reload: bool,
    /// The running precomputation's number and token.
    pub precomputing: Option<(u64, CancelToken)>,
    /// Precomputations started so far.
    pub generation: u64,
    /// The last precomputation's error.
    pub error: Option<String>,
}

/// Mutable state under one lock.
pub struct State {
    next_id: u64,
    pending: Option<Job>,
    running: Option<(u64, CancelToken)>,
    /// The kept jobs, oldest first.
    pub jobs: VecDeque<JobRecord>,
    /// The cache.
    pub cache: CacheState,
    shutdown: bool,
}

impl State {
    /// The record of job `id`, if kept.
    pub fn job(&self, id: u64) -> Option<&JobRecord> {
        self.jobs.iter().find(|j| j.id == id)
    }
    fn job_mut(&mut self, id: u64) -> Option<&mut JobRecord> {
        self.jobs.iter_mut().find(|j| j.id == id)
    }
    /// The id of the newest request.
    pub fn latest_id(&self) -> Option<u64> {
        self.jobs.back().map(|j| j.id)
    }
}

/// The scene as the API describes it (fixed for the studio's life).
#[derive(Debug, Serialize)]
pub struct SceneInfo {
    /// The scene's name.
    pub name: String,
    /// Final image size.
    pub width: u32,
    /// Final image size.
    pub height: u32,
    /// Preview image size.
    pub preview: (u32, u32),
    /// The scene's camera.
    pub camera: CameraSpec,
    /// Sockets with variants and the box each covers on the image.
    pub sockets: Vec<Value>,
    /// Materials with their kd.
    pub materials: Vec<Value>,
}

/// What the server and the threads share.
pub struct Shared {
    /// The scene's description.
    pub info: SceneInfo,
    /// The names requests are checked against.
    pub names: Names,
    /// The scene's camera.
    pub camera: Camera,
    /// JSON events for `/api/events`.
    pub events: tokio::sync::broadcast::Sender<Arc<str>>,
    state: Mutex<State>,
    wake: Condvar,
    pool: Arc<rayon::ThreadPool>,
    scene: Arc<Scene>,
    settings: Settings,
    /// Which method and settings each pass of a change uses.
    planner: PassPlanner,
    _tempdir: Option<tempfile::TempDir>,
}

impl Shared {
    /// Load the scene of `config`, start the render thread.
    pub fn start(config: Config) -> Result<Arc<Shared>, StudioError> {
        let mut session = Session::load_with(&config.scene, &config.load)?;
        let scene = Arc::new(session.scene().clone());
        let settings = Settings {
            width: config.size.map(|s| s.0),
            height: config.size.map(|s| s.1),
            indirect: config.indirect,
            ..Default::default()
        };
        let planner = PassPlanner::default();
        session.keep_results(planner.kept_results);
        let resolved = session.resolve(&RenderRequest {
            method: Some(planner.fallback),
            settings: settings.clone(),
            ..Default::default()
        })?;
        let (width, height) = (resolved.render.width, resolved.render.height);
        let threads = config
            .threads
            .unwrap_or_else(|| std::thread::available_parallelism().map_or(2, |n| n.get()));
        let pool = Arc::new(lightcuts::accel::thread_pool(threads)?);
        // Renders yield to the HTTP threads (Linux: a thread's nice value is its own).
        #[cfg(target_os = "linux")]
        pool.broadcast(|_| {
            // SAFETY: setpriority on the calling thread's id only changes its scheduling priority.
            unsafe {
                libc::setpriority(libc::PRIO_PROCESS, libc::gettid() as libc::id_t, RENDER_NICE);
            }
        });
        let (tempdir, dir) = match &config.cache_dir {
            Some(d) => (None, d.clone()),
            None => {
                let t = tempfile::tempdir()?;
                let p = t.path().to_path_buf();
                (Some(t), p)
            }
        };
        let path = dir.join("precomputed.lcpc");
        let cache_camera = path.is_file().then_some(scene.camera);
        let camera = scene.camera;
        // Every material takes kd edits, static ones and socket content's
        // (the session edits every material of a name, in whatever variant).
        let all: Vec<String> = session.materials().into_iter().map(|m| m.0).collect();
        let names = Names {
            sockets: session.sockets(),
            editable: all.clone(),
            all,
        };
        let info = SceneInfo {
            name: scene.name.clone(),
            width,
            height,
            preview: planner.preview.size(width, height),
            camera: CameraSpec::of(&camera),
            sockets: scene
                .sockets
                .iter()
                .map(|s| {
                    json!({
                        "name": s.name,
                        "variants": s.variants.iter().map(|v| v.name.clone()).collect::<Vec<_>>(),
                        "screen_box": screen_box(&camera, width, height, s.bounds.min, s.bounds.max),
                    })
                })
                .collect(),
            materials: session
                .materials()
                .into_iter()
                .map(|(n, kd)| {
                    let content = !scene.materials.iter().any(|m| m.name == n);
                    json!({"name": n, "kd": kd, "editable": names.editable.contains(&n), "socket_content": content})
                })
                .collect(),
        };
        let (events, _) = tokio::sync::broadcast::channel(512);
        let shared = Arc::new(Shared {
            info,
            names,
            camera,
            events,
            state: Mutex::new(State {
                next_id: 1,
                pending: None,
                running: None,
                jobs: VecDeque::new(),
                cache: CacheState {
                    path: path.clone(),
                    camera: cache_camera,
                    reload: false,
                    precomputing: None,
                    generation: 0,
                    error: None,
                },
                shutdown: false,
            }),
            wake: Condvar::new(),
            pool,
            scene,
            settings,
            planner,
            _tempdir: tempdir,
        });
        let mut session = session;
        if cache_camera.is_some() {
            session.set_cache(Some(path));
        }
        let s = shared.clone();
        std::thread::Builder::new()
            .name("studio-render".into())
            .spawn(move || s.render_loop(session))?;
        Ok(shared)
    }

    /// The state, whatever a panicking thread left (it holds plain data).
    pub fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Send an event to every `/api/events` client.
    pub fn emit(&self, v: Value) {
        let _ = self.events.send(Arc::from(v.to_string()));
    }

    /// Stop the render thread and any precomputation.
    pub fn shutdown(&self) {
        let mut st = self.lock();
        st.shutdown = true;
        if let Some((_, c)) = &st.running {
            c.cancel();
        }
        if let Some((_, c)) = &st.cache.precomputing {
            c.cancel();
        }
        self.wake.notify_all();
    }

    /// Queue a render of `checked`; cancels the running render and replaces
    /// a pending one. Returns the new job's id.
    pub fn submit(&self, checked: Checked) -> u64 {
        let mut st = self.lock();
        let id = st.next_id;
        st.next_id += 1;
        if let Some(old) = st.pending.take() {
            if let Some(r) = st.job_mut(old.id) {
                r.state = JobState::Cancelled;
            }
            self.emit(json!({"type": "cancelled", "id": old.id}));
        }
        if let Some((_, c)) = &st.running {
            c.cancel();
        }
        st.jobs.push_back(JobRecord {
            id,
            quality: checked.quality,
            state: JobState::Queued,
            note: None,
            preview: None,
            final_: None,
            evicted: false,
        });
        while st.jobs.len() > KEPT_JOBS {
            st.jobs.pop_front();
        }
        let n = st.jobs.len();
        for old in st.jobs.iter_mut().take(n.saturating_sub(KEPT_IMAGES)) {
            old.preview = None;
            old.final_ = None;
            old.evicted = true;
        }
        st.pending = Some(Job {
            id,
            checked,
            cancel: CancelToken::new(),
            start: Instant::now(),
        });
        self.emit(json!({"type": "queued", "id": id}));
        self.wake.notify_all();
        id
    }

    /// The cache as the API shows it.
    pub fn cache_json(&self) -> Value {
        let st = self.lock();
        let c = &st.cache;
        json!({
            "loaded": c.camera.is_some(),
            "camera": c.camera.as_ref().map(CameraSpec::of),
            "precomputing": c.precomputing.is_some(),
            "error": c.error,
        })
    }

    fn render_loop(self: Arc<Self>, mut session: Session) {
        loop {
            let job = {
                let mut st = self.lock();
                loop {
                    if st.shutdown {
                        return;
                    }
                    if let Some(job) = st.pending.take() {
                        st.running = Some((job.id, job.cancel.clone()));
                        if st.cache.reload {
                            st.cache.reload = false;
                            session.set_cache(None);
                            if st.cache.camera.is_some() {
                                session.set_cache(Some(st.cache.path.clone()));
                            }
                        }
                        break job;
                    }
                    st = self.wake.wait(st).unwrap_or_else(|e| e.into_inner());
                }
            };
            let state = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.run_job(&mut session, &job)))
                .unwrap_or_else(|_| JobState::Failed("internal error: the render panicked".into()));
            let mut st = self.lock();
            st.running = None;
            if let Some(r) = st.job_mut(job.id) {
                r.state = state.clone();
            }
            drop(st);
            match state {
                JobState::Done => self.emit(json!({"type": "done", "id": job.id})),
                JobState::Cancelled => self.emit(json!({"type": "cancelled", "id": job.id})),
                JobState::Failed(e) => self.emit(json!({"type": "error", "id": job.id, "error": e})),
                _ => {}
            }
        }
    }

    fn set_state(&self, id: u64, state: JobState) {
        if let Some(r) = self.lock().job_mut(id) {
            r.state = state;
        }
    }

    fn run_job(&self, session: &mut Session, job: &Job) -> JobState {
        let passes: &[Pass] = match job.checked.quality {
            Quality::Preview => &[Pass::Preview],
            Quality::Final => &[Pass::Preview, Pass::Final],
        };
        for &pass in passes {
            if job.cancel.is_cancelled() {
                return JobState::Cancelled;
            }
            self.set_state(job.id, JobState::Running(pass));
            self.emit(json!({"type": "pass", "id": job.id, "pass": pass}));
            let plan = self.plan(pass, &job.checked);
            let mut note = plan.note.clone();
            let mut r = self.render_pass(session, job, &plan);
            if let (Err(e), Method::Pmdlc(_)) = (&r, plan.method) {
                if !matches!(e, lightcuts::Error::Cancelled) {
                    // The cache does not fit after all (another scene, size or
                    // version): the planner's fallback, and no cache from now on.
                    let instead =
                        self.planner
                            .instead(pass, &self.settings, self.info.width, self.info.height, &e.to_string());
                    if pass == Pass::Final {
                        self.lock().cache.camera = None;
                        session.set_cache(None);
                        note = instead.note.clone();
                    }
                    r = self.render_pass(session, job, &instead);
                }
            }
            if pass == Pass::Final {
                if let Some(r) = self.lock().job_mut(job.id) {
                    r.note = note.clone();
                }
            }
            match r {
                Ok(rendered) => {
                    let rendered = Arc::new(rendered);
                    let ev = json!({
                        "type": "image", "id": job.id, "pass": pass, "method": rendered.method,
                        "width": rendered.image.width, "height": rendered.image.height,
                        "seconds": rendered.seconds, "note": note, "stats": rendered.stats,
                    });
                    if let Some(rec) = self.lock().job_mut(job.id).filter(|r| !r.evicted) {
                        match pass {
                            Pass::Preview => rec.preview = Some(rendered),
                            Pass::Final => rec.final_ = Some(rendered),
                        }
                    }
                    self.emit(ev);
                }
                Err(lightcuts::Error::Cancelled) => return JobState::Cancelled,
                Err(e) => return JobState::Failed(e.to_string()),
            }
        }
        JobState::Done
    }

    /// The library's plan of `pass` for `checked` (method, settings, stride, note).
    fn plan(&self, pass: Pass, checked: &Checked) -> PassPlan {
        let st = self.lock();
        let view = checked.camera.as_ref().unwrap_or(&self.camera);
        self.planner.plan(
            pass,
            st.cache.camera.as_ref(),
            view,
            &self.settings,
            self.info.width,
            self.info.height,
        )
    }

    fn render_pass(&self, session: &mut Session, job: &Job, plan: &PassPlan) -> lightcuts::Result<Rendered> {
        let pass = plan.pass;
        let req = RenderRequest {
            method: Some(plan.method),
            settings: plan.settings.clone(),
            sockets: job.checked.sockets.clone(),
            kd: job.checked.kd.clone(),
            camera: job.checked.camera,
        };
        let throttle = Throttle::default();
        let progress = |stage: &str, done: u64, total: u64| {
            if throttle.due(done >= total) {
                self.emit(json!({
                    "type": "progress", "id": job.id, "pass": pass,
                    "stage": stage, "done": done, "total": total,
                }));
            }
        };
        let r = if let Some(stride) = plan.stride {
            self.pool
                .install(|| session.render_pmdlc_strided(&req, stride, &progress, &job.cancel))?
        } else {
            self.pool.install(|| session.render(&req, &progress, &job.cancel))?
        };
        let png = encode::png(&r.image).map_err(lightcuts::Error::InvalidParam)?;
        let mut stats = serde_json::to_value(&r.report).unwrap_or(Value::Null);
        if let Value::Object(m) = &mut stats {
            m.insert("ran".into(), json!(r.ran));
            m.insert("reused".into(), json!(r.reused));
            m.insert("stage_times".into(), json!(r.times));
        }
        Ok(Rendered {
            pass,
            method: r.settings.method.name().to_string(),
            image: r.image,
            cut_size: r.cut_size,
            png,
            seconds: job.start.elapsed().as_secs_f64(),
            stats,
        })
    }

    /// Start precomputing the cache for `camera` (None: the scene's) in the
    /// background; an earlier precomputation still running is cancelled.
    pub fn precompute(self: &Arc<Self>, camera: Option<Camera>) -> Result<(), String> {
        let cancel = CancelToken::new();
        let (path, generation) = {
            let mut st = self.lock();
            st.cache.generation += 1;
            let generation = st.cache.generation;
            if let Some((_, old)) = st.cache.precomputing.replace((generation, cancel.clone())) {
                old.cancel();
            }
            st.cache.error = None;
            (st.cache.path.clone(), generation)
        };
        let s = self.clone();
        std::thread::Builder::new()
            .name("studio-precompute".into())
            .spawn(move || s.precompute_thread(path, camera, cancel, generation))
            .map_err(|e| format!("could not start the precomputation: {e}"))?;
        Ok(())
    }

    /// Cancel a running precomputation; false if none ran.
    pub fn cancel_precompute(&self) -> bool {
        let st = self.lock();
        st.cache.precomputing.as_ref().map(|(_, c)| c.cancel()).is_some()
    }

    fn precompute_thread(&self, path: PathBuf, camera: Option<Camera>, cancel: CancelToken, generation: u64) {
        self.emit(json!({"type": "precompute", "stage": "start", "done": 0, "total": 1}));
        let start = Instant::now();
        let mut session = Session::new((*self.scene).clone());
        let req = RenderRequest {
            method: Some("pmdlc".parse().expect("pmdlc")),
            settings: self.settings.clone(),
            camera,
            ..Default::default()
        };
        let throttle = Throttle::default();
        let progress = |stage: &str, done: u64, total: u64| {
            if throttle.due(done >= total) {
                self.emit(json!({"type": "precompute", "stage": stage, "done": done, "total": total}));
            }
        };
        // The library writes the file atomically (temporary file, rename): a
        // render that has the old cache open keeps reading the old file.
        let r = std::fs::create_dir_all(path.parent().unwrap_or(std::path::Path::new(".")))
            .map_err(|e| lightcuts::Error::io(&path, e))
            .and_then(|_| {
                self.pool
                    .install(|| session.precompute(&path, &req, &progress, &cancel))
            });
        drop(session);
        let mut st = self.lock();
        let mine = st.cache.precomputing.as_ref().is_some_and(|(g, _)| *g == generation);
        if mine {
            st.cache.precomputing = None;
        }
        match r {
            Ok(_) if !mine => {}
            Ok(_) => {
                st.cache.camera = Some(camera.unwrap_or(self.camera));
                st.cache.reload = true;
                drop(st);
                self.emit(json!({"type": "precompute_done", "seconds": start.elapsed().as_secs_f64()}));
            }
            Err(lightcuts::Error::Cancelled) => {
                drop(st);
                self.emit(json!({"type": "precompute_cancelled"}));
            }
            Err(e) => {
                st.cache.error = Some(e.to_string());
                drop(st);
                self.emit(json!({"type": "precompute_error", "error": e.to_string()}));
            }
        }
    }
}

/// Rate limit of progress events: the last stage's events at most every
/// [`PROGRESS_MS`], and always the one that completes it.
#[derive(Default)]
struct Throttle {
    last: AtomicU64,
    origin: std::sync::OnceLock<Instant>,
}

impl Throttle {
    fn due(&self, complete: bool) -> bool {
        let origin = *self.origin.get_or_init(Instant::now);
        let now = origin.elapsed().as_millis() as u64 + PROGRESS_MS;
        let last = self.last.load(Ordering::Relaxed);
        if complete || now >= last + PROGRESS_MS {
            self.last.store(now, Ordering::Relaxed);
            true
        } else {
            false
        }
    }
}

/// The box `[x0, y0, x1, y1]` in pixels (top-left origin) that the axis-aligned
/// box `min`–`max` covers on a `width × height` image from `camera`, clamped
/// to the image; None when it is behind the camera or off the image.
pub fn screen_box(
    camera: &Camera,
    width: u32,
    height: u32,
    min: lightcuts::math::Vec3,
    max: lightcuts::math::Vec3,
) -> Option<[f32; 4]> {
    use lightcuts::math::Vec3;
    let forward = (camera.look_at - camera.position).normalize();
    let mut right = forward.cross(camera.up).normalize();
    let up = right.cross(forward);
    if camera.mirror_x {
        right = -right;
    }
    let aspect = width as f32 / height as f32;
    let mut tan_half = (camera.fov_y_deg.to_radians() * 0.5).tan();
    if camera.fov_axis == lightcuts::scene::FovAxis::Shorter && width < height {
        tan_half /= aspect;
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for i in 0..8 {
        let p = Vec3::new(
            if i & 1 == 0 { min.x } else { max.x },
            if i & 2 == 0 { min.y } else { max.y },
            if i & 4 == 0 { min.z } else { max.z },
        );
        let d = p - camera.position;
        let z = d.dot(forward);
        if z <= 1e-6 {
            return None;
        }
        let sx = d.dot(right) / (z * tan_half * aspect);
        let sy = d.dot(up) / (z * tan_half);
        let px = (sx + 1.0) * 0.5 * width as f32;
        let py = (1.0 - sy) * 0.5 * height as f32;
        x0 = x0.min(px);
        x1 = x1.max(px);
        y0 = y0.min(py);
        y1 = y1.max(py);
    }
    let (w, h) = (width as f32, height as f32);
    let b = [x0.clamp(0.0, w), y0.clamp(0.0, h), x1.clamp(0.0, w), y1.clamp(0.0, h)];
    (b[2] > b[0] && b[3] > b[1]).then_some(b)
}
