//! `lightcuts._lightcuts`: the native half of the Python package (issue 13).
//!
//! A thin front end over [`lightcuts::session::Session`]: requests arrive as
//! the session's own serde types (JSON built by the Python half,
//! `python/lightcuts/__init__.py`, which holds the keyword API, numpy arrays
//! and docstrings), pixels leave as little-endian `f32` bytes. No rendering
//! policy lives here.
//!
//! Every long call runs on a helper thread with the GIL released while the
//! calling thread polls, every 50 ms, for Python signals (Ctrl-C cancels the
//! call through the session's [`CancelToken`] and raises `KeyboardInterrupt`)
//! and forwards progress to the Python callback.

use lightcuts::control::CancelToken;
use lightcuts::precomputed::partial::{self, TileWorker};
use lightcuts::precomputed::PrecomputeParams;
use lightcuts::scene::Scene;
use lightcuts::session::{RenderRequest, Session};
use lightcuts::Error;
use pyo3::create_exception;
use pyo3::exceptions::PyException;
use pyo3::prelude::*;
use pyo3::types::PyBytes;
use std::path::{Path, PathBuf};
use std::sync::{mpsc, Mutex};
use std::time::Duration;

create_exception!(
    _lightcuts,
    LightcutsError,
    PyException,
    "Base of every error the renderer raises."
);
create_exception!(
    _lightcuts,
    SceneError,
    LightcutsError,
    "A scene file is malformed or cannot be rendered."
);
create_exception!(
    _lightcuts,
    CacheError,
    LightcutsError,
    "A precomputation cache is missing, corrupt or made for other inputs."
);
create_exception!(
    _lightcuts,
    ParameterError,
    LightcutsError,
    "A setting, socket, variant or material is unknown or out of range."
);
create_exception!(
    _lightcuts,
    RenderIOError,
    LightcutsError,
    "A file could not be read or written."
);
create_exception!(
    _lightcuts,
    ImageError,
    LightcutsError,
    "An image could not be encoded or written."
);
create_exception!(
    _lightcuts,
    Cancelled,
    LightcutsError,
    "The call was cancelled (no partial result)."
);

fn to_py(e: Error) -> PyErr {
    let msg = e.to_string();
    match e {
        Error::Parse { .. } | Error::InvalidScene { .. } | Error::MissingAssets { .. } => SceneError::new_err(msg),
        Error::Cache { .. } | Error::CacheFile { .. } => CacheError::new_err(msg),
        Error::InvalidParam(_) => ParameterError::new_err(msg),
        Error::Io { .. } => RenderIOError::new_err(msg),
        Error::Image { .. } => ImageError::new_err(msg),
        Error::Cancelled => Cancelled::new_err(msg),
        _ => LightcutsError::new_err(msg),
    }
}

fn bad_json(what: &str, e: serde_json::Error) -> PyErr {
    ParameterError::new_err(format!("invalid {what}: {e}"))
}

/// Run `f` on a helper thread with the GIL released; poll signals and
/// forward progress (`callback(stage, done, total)`) meanwhile.
fn run<T: Send>(
    py: Python<'_>,
    callback: Option<&Bound<'_, PyAny>>,
    threads: Option<usize>,
    f: impl FnOnce(&(dyn Fn(&str, u64, u64) + Sync), &CancelToken) -> lightcuts::Result<T> + Send,
) -> PyResult<T> {
    let pool = match threads {
        Some(n) => Some(lightcuts::accel::thread_pool(n).map_err(to_py)?),
        None => None,
    };
    let cancel = CancelToken::new();
    // latest (done, total) of each stage not yet forwarded
    let pending: Mutex<Vec<(String, u64, u64)>> = Mutex::new(Vec::new());
    let want_progress = callback.is_some();
    let progress = |stage: &str, done: u64, total: u64| {
        if want_progress {
            if let Ok(mut p) = pending.lock() {
                match p.iter_mut().find(|e| e.0 == stage) {
                    Some(e) => (e.1, e.2) = (done, total),
                    None => p.push((stage.to_string(), done, total)),
                }
            }
        }
    };
    let (tx, rx) = mpsc::channel::<()>();
    let rx = Mutex::new(rx);
    std::thread::scope(|scope| {
        let (cancel_ref, progress_ref, pool_ref) = (&cancel, &progress, &pool);
        let worker = scope.spawn(move || {
            let out = match pool_ref {
                Some(p) => p.install(|| f(progress_ref, cancel_ref)),
                None => f(progress_ref, cancel_ref),
            };
            let _ = tx.send(());
            out
        });
        let mut raised: Option<PyErr> = None;
        loop {
            let finished = py.allow_threads(|| {
                rx.lock()
                    .map(|r| r.recv_timeout(Duration::from_millis(50)).is_ok())
                    .unwrap_or(true)
            });
            if raised.is_none() {
                if let Err(e) = py.check_signals() {
                    cancel.cancel();
                    raised = Some(e);
                }
            }
            if let (Some(cb), None) = (callback, &raised) {
                let events = std::mem::take(&mut *pending.lock().unwrap_or_else(|p| p.into_inner()));
                for (stage, done, total) in events {
                    if let Err(e) = cb.call1((stage, done, total)) {
                        cancel.cancel();
                        raised = Some(e);
                        break;
                    }
                }
            }
            if finished || worker.is_finished() {
                break;
            }
        }
        let out = py.allow_threads(|| worker.join());
        let out = match out {
            Ok(r) => r,
            Err(_) => return Err(LightcutsError::new_err("internal error: the render thread panicked")),
        };
        match (raised, out) {
            (Some(e), _) => Err(e),
            (None, r) => r.map_err(to_py),
        }
    })
}

fn request(
    method: Option<&str>,
    settings: &str,
    sockets: Vec<(String, String)>,
    kd: Vec<(String, [f32; 3])>,
) -> PyResult<RenderRequest> {
    let method = match method {
        Some(m) => Some(m.parse().map_err(to_py)?),
        None => None,
    };
    Ok(RenderRequest {
        method,
        settings: serde_json::from_str(settings).map_err(|e| bad_json("settings", e))?,
        sockets,
        kd,
        camera: None,
    })
}

fn f32_bytes<'py>(py: Python<'py>, v: impl Iterator<Item = f32>) -> Bound<'py, PyBytes> {
    let bytes: Vec<u8> = v.flat_map(f32::to_le_bytes).collect();
    PyBytes::new(py, &bytes)
}

fn f32s(b: &[u8], what: &str) -> PyResult<Vec<f32>> {
    if b.len() % 4 != 0 {
        return Err(ParameterError::new_err(format!("{what}: not a buffer of float32")));
    }
    Ok(b.chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect())
}

/// One loaded scene kept prepared between renders (native half of `lightcuts.Session`).
#[pyclass(module = "lightcuts._lightcuts")]
struct NativeSession {
    session: Session,
    /// The tile worker of the last `precompute_tiles` call and what it was built for.
    worker: Option<(String, TileWorker)>,
}

impl NativeSession {
    fn input(
        &self,
        method: Option<&str>,
        settings: &str,
        kd: Vec<(String, [f32; 3])>,
    ) -> PyResult<(Scene, PrecomputeParams)> {
        let req = request(method, settings, Vec::new(), kd)?;
        partial::session_input(&self.session, &req).map_err(to_py)
    }
}

#[pymethods]
impl NativeSession {
    #[new]
    #[pyo3(signature = (spec, allow_missing_assets = false))]
    fn new(py: Python<'_>, spec: PathBuf, allow_missing_assets: bool) -> PyResult<Self> {
        let opts = lightcuts::session::LoadOptions { allow_missing_assets };
        let session = run(py, None, None, |_, _| Session::load_with(&spec, &opts))?;
        Ok(NativeSession { session, worker: None })
    }

    /// `[(socket, [variant, ...]), ...]`, `empty` first.
    fn sockets(&self) -> Vec<(String, Vec<String>)> {
        self.session.sockets()
    }

    /// `[(material, (r, g, b)), ...]`: each material's diffuse reflectance in the terms
    /// a `kd` edit takes (for pbrt's coateddiffuse, the base's under the coat).
    fn materials(&self) -> Vec<(String, [f32; 3])> {
        self.session.materials()
    }

    /// The scene's name.
    fn scene_name(&self) -> String {
        self.session.scene().name.clone()
    }

    /// The scene's default film size.
    fn film(&self) -> (u32, u32) {
        let f = &self.session.scene().film;
        (f.width, f.height)
    }

    #[pyo3(signature = (path=None))]
    fn set_cache(&mut self, path: Option<PathBuf>) {
        self.session.set_cache(path);
    }

    fn cache_path(&self) -> Option<PathBuf> {
        self.session.cache_path().map(Path::to_path_buf)
    }

    /// The resolved settings of a request, as the `--stats` report's settings would say (JSON).
    #[pyo3(signature = (method, settings))]
    fn resolve(&self, method: Option<&str>, settings: &str) -> PyResult<String> {
        let req = request(method, settings, Vec::new(), Vec::new())?;
        let r = self.session.resolve(&req).map_err(to_py)?;
        Ok(format!(
            "{{\"method\": {:?}, \"width\": {}, \"height\": {}}}",
            r.method.name(),
            r.render.width,
            r.render.height
        ))
    }

    /// Keep the latest `n` results for identical later requests (`Session::keep_results`).
    fn keep_results(&mut self, n: usize) {
        self.session.keep_results(n)
    }

    /// Render; returns `(rgb bytes, cut_size bytes, width, height, report JSON, ran stages)`.
    #[pyo3(signature = (method, settings, sockets, kd, progress=None, threads=None))]
    #[allow(clippy::too_many_arguments, clippy::type_complexity)]
    fn render<'py>(
        &mut self,
        py: Python<'py>,
        method: Option<&str>,
        settings: &str,
        sockets: Vec<(String, String)>,
        kd: Vec<(String, [f32; 3])>,
        progress: Option<Bound<'py, PyAny>>,
        threads: Option<usize>,
    ) -> PyResult<(Bound<'py, PyBytes>, Bound<'py, PyBytes>, u32, u32, String, Vec<String>)> {
        let req = request(method, settings, sockets, kd)?;
        let session = &mut self.session;
        let r = run(py, progress.as_ref(), threads, |p, c| session.render(&req, p, c))?;
        let report = serde_json::to_string(&r.report).map_err(|e| LightcutsError::new_err(e.to_string()))?;
        let rgb = f32_bytes(py, r.image.pixels.iter().flat_map(|p| p.to_array()));
        let cut = f32_bytes(py, r.cut_size.iter().copied());
        let ran = r.ran.iter().map(|s| format!("{s:?}")).collect();
        Ok((rgb, cut, r.image.width, r.image.height, report, ran))
    }

    /// Precompute into the cache file `path`; returns the stats as JSON.
    #[pyo3(signature = (path, method, settings, kd, progress=None, threads=None))]
    #[allow(clippy::too_many_arguments)]
    fn precompute(
        &mut self,
        py: Python<'_>,
        path: PathBuf,
        method: Option<&str>,
        settings: &str,
        kd: Vec<(String, [f32; 3])>,
        progress: Option<Bound<'_, PyAny>>,
        threads: Option<usize>,
    ) -> PyResult<String> {
        let req = request(method, settings, Vec::new(), kd)?;
        let session = &mut self.session;
        let (st, _) = run(py, progress.as_ref(), threads, |p, c| {
            session.precompute(&path, &req, p, c)
        })?;
        serde_json::to_string(&st).map_err(|e| LightcutsError::new_err(e.to_string()))
    }

    /// Number of cache tiles of a precomputation.
    #[pyo3(signature = (method, settings, kd))]
    fn tile_count(&self, method: Option<&str>, settings: &str, kd: Vec<(String, [f32; 3])>) -> PyResult<u64> {
        let (_, params) = self.input(method, settings, kd)?;
        Ok(partial::tile_grid(&params).count())
    }

    /// Distributed precompute, stages (a)-(b): the shared bytes.
    #[pyo3(signature = (method, settings, kd, threads=None))]
    fn precompute_prepare<'py>(
        &self,
        py: Python<'py>,
        method: Option<&str>,
        settings: &str,
        kd: Vec<(String, [f32; 3])>,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyBytes>> {
        let (scene, params) = self.input(method, settings, kd)?;
        let b = run(py, None, threads, |_, _| partial::prepare(&scene, &params))?;
        Ok(PyBytes::new(py, &b))
    }

    /// Distributed precompute, stage (c) over tiles `start..end`: encoded records.
    #[pyo3(signature = (shared, start, end, method, settings, kd, threads=None))]
    #[allow(clippy::too_many_arguments)]
    fn precompute_tiles<'py>(
        &mut self,
        py: Python<'py>,
        shared: &[u8],
        start: usize,
        end: usize,
        method: Option<&str>,
        settings: &str,
        kd: Vec<(String, [f32; 3])>,
        threads: Option<usize>,
    ) -> PyResult<Bound<'py, PyBytes>> {
        let (scene, params) = self.input(method, settings, kd.clone())?;
        let key = format!("{method:?} {settings} {kd:?} {:?}", lightcuts_hash(shared));
        if self.worker.as_ref().is_none_or(|(k, _)| *k != key) {
            self.worker = None;
            let w = run(py, None, threads, |_, _| TileWorker::new(&scene, &params, shared))?;
            self.worker = Some((key, w));
        }
        let worker = &self.worker.as_ref().expect("worker").1;
        let b = run(py, None, threads, |_, c| worker.compute(start..end, c))?;
        Ok(PyBytes::new(py, &b))
    }

    /// Distributed precompute: merge tile results into the cache file `path`; returns the stats as JSON.
    #[pyo3(signature = (path, shared, parts, method, settings, kd))]
    #[allow(clippy::too_many_arguments)]
    fn precompute_merge(
        &self,
        py: Python<'_>,
        path: PathBuf,
        shared: &[u8],
        parts: Vec<Vec<u8>>,
        method: Option<&str>,
        settings: &str,
        kd: Vec<(String, [f32; 3])>,
    ) -> PyResult<String> {
        let (scene, params) = self.input(method, settings, kd)?;
        let parts: Vec<&[u8]> = parts.iter().map(Vec::as_slice).collect();
        let st = run(py, None, None, |_, _| {
            partial::merge(&scene, &params, shared, &parts, &path)
        })?;
        serde_json::to_string(&st).map_err(|e| LightcutsError::new_err(e.to_string()))
    }
}

/// FNV-1a of the shared bytes (to know whether a cached tile worker is still the right one).
fn lightcuts_hash(b: &[u8]) -> u64 {
    b.iter().fold(0xcbf2_9ce4_8422_2325u64, |h, &x| {
        (h ^ u64::from(x)).wrapping_mul(0x0100_0000_01b3)
    })
}

/// Write an image (`.exr` with a `cut_size` layer, or `.png` tone-mapped by `exposure` stops), atomically.
#[pyfunction]
#[pyo3(signature = (path, width, height, rgb, cut_size=None, exposure=0.0))]
fn write_image(
    py: Python<'_>,
    path: PathBuf,
    width: u32,
    height: u32,
    rgb: &[u8],
    cut_size: Option<&[u8]>,
    exposure: f32,
) -> PyResult<()> {
    let rgb = f32s(rgb, "rgb")?;
    let n = width as usize * height as usize;
    if rgb.len() != 3 * n {
        return Err(ParameterError::new_err(format!(
            "rgb holds {} values, expected {} for {width}x{height}",
            rgb.len(),
            3 * n
        )));
    }
    let cut = match cut_size {
        Some(c) => {
            let c = f32s(c, "cut_size")?;
            if c.len() != n {
                return Err(ParameterError::new_err(format!(
                    "cut_size holds {} values, expected {n}",
                    c.len()
                )));
            }
            Some(c)
        }
        None => None,
    };
    let image = lightcuts::image::Image {
        width,
        height,
        pixels: rgb
            .chunks_exact(3)
            .map(|c| lightcuts::math::Vec3::new(c[0], c[1], c[2]))
            .collect(),
    };
    py.allow_threads(|| {
        let aovs: Vec<(&str, &[f32])> = cut.as_deref().map(|c| ("cut_size", c)).into_iter().collect();
        lightcuts::image::write_image(&path, &image, exposure, &aovs)
    })
    .map_err(to_py)
}

#[pymodule]
fn _lightcuts(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<NativeSession>()?;
    m.add_function(wrap_pyfunction!(write_image, m)?)?;
    let py = m.py();
    m.add("LightcutsError", py.get_type::<LightcutsError>())?;
    m.add("SceneError", py.get_type::<SceneError>())?;
    m.add("CacheError", py.get_type::<CacheError>())?;
    m.add("ParameterError", py.get_type::<ParameterError>())?;
    m.add("RenderIOError", py.get_type::<RenderIOError>())?;
    m.add("ImageError", py.get_type::<ImageError>())?;
    m.add("Cancelled", py.get_type::<Cancelled>())?;
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    Ok(())
}
