//! Lightcuts Studio: the interactive scene-design front end the paper's
//! renderer was written for, as a web server over one [`lightcuts::session::Session`].
//!
//! A designer keeps a room open in the browser, swaps the content of its
//! sockets, edits the diffuse colours of its materials and moves the camera;
//! every change renders a quick preview first and then refines to the final
//! image (Precomputed MDLC when a cache fits the view, else hybrid MDLC).
//! The latest request wins: a change that arrives while a render runs
//! cancels that render through its [`lightcuts::control::CancelToken`].
//!
//! - [`server`]: the HTTP server (axum on tokio): the embedded page, the JSON
//!   API under `/api/` and the server-sent events, documented in `docs/studio.md`.
//! - [`worker`]: the render thread that owns the session, and the background
//!   precomputation of a cache for the current view.
//! - [`request`]: the API's request bodies, checked against the scene's names.
//! - [`encode`]: PNG and EXR bytes of a rendered image.
//!
//! ```no_run
//! let studio = lightcuts_studio::Studio::load(lightcuts_studio::Config::new("builtin:cornell-sockets")).unwrap();
//! let runtime = tokio::runtime::Runtime::new().unwrap();
//! runtime.block_on(async {
//!     let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
//!     println!("studio: http://{}/", listener.local_addr().unwrap());
//!     studio.serve(listener).await.unwrap();
//! });
//! ```

pub mod encode;
pub mod request;
pub mod server;
pub mod worker;

use std::path::PathBuf;
use std::sync::Arc;

/// Errors of starting a studio.
#[derive(Debug, thiserror::Error)]
pub enum StudioError {
    /// The scene, the cache or a setting is unusable.
    #[error(transparent)]
    Lightcuts(#[from] lightcuts::Error),
    /// The server could not listen or serve.
    #[error("{0}")]
    Io(#[from] std::io::Error),
}

/// How a studio is set up.
#[derive(Clone, Debug)]
pub struct Config {
    /// The scene: a file or `builtin:cornell-sockets` ([`lightcuts::session::load_scene`]).
    pub scene: PathBuf,
    /// The cache directory: `DIR/precomputed.lcpc` is rendered from when it
    /// exists and fits the view, and "precompute this view" writes it. `None`:
    /// a temporary directory, removed when the studio stops.
    pub cache_dir: Option<PathBuf>,
    /// Image size instead of the scene's film (tests use tiny sizes).
    pub size: Option<(u32, u32)>,
    /// Indirect VPLs instead of the scene's or the default (tests use few).
    pub indirect: Option<u32>,
    /// Render threads; `None`: one per core.
    pub threads: Option<usize>,
    /// How the scene is loaded (default: missing textures are an error).
    pub load: lightcuts::session::LoadOptions,
}

impl Config {
    /// The scene `scene` with everything else default.
    pub fn new(scene: impl Into<PathBuf>) -> Config {
        Config {
            scene: scene.into(),
            cache_dir: None,
            size: None,
            indirect: None,
            threads: None,
            load: Default::default(),
        }
    }
}

/// A loaded studio: the session on its render thread, ready to serve.
pub struct Studio {
    shared: Arc<worker::Shared>,
}

impl Studio {
    /// Load the scene of `config` and start the render thread.
    pub fn load(config: Config) -> Result<Studio, StudioError> {
        Ok(Studio {
            shared: worker::Shared::start(config)?,
        })
    }

    /// Serve the page and the API on `listener` until the process ends.
    pub async fn serve(self, listener: tokio::net::TcpListener) -> Result<(), StudioError> {
        let app = server::router(self.shared.clone());
        axum::serve(listener, app).await?;
        Ok(())
    }

    /// Serve on `listener` until `shutdown` resolves, then stop the render thread.
    pub async fn serve_until(
        self,
        listener: tokio::net::TcpListener,
        shutdown: impl std::future::Future<Output = ()> + Send + 'static,
    ) -> Result<(), StudioError> {
        let app = server::router(self.shared.clone());
        let r = axum::serve(listener, app).with_graceful_shutdown(shutdown).await;
        self.shared.shutdown();
        r?;
        Ok(())
    }
}

/// Run a studio for `config` on `bind` (port 0: any free port), printing
/// `studio: http://ADDR:PORT/` as the first line on stdout; blocks until the
/// process is interrupted (Ctrl-C).
pub fn run_blocking(config: Config, bind: std::net::SocketAddr) -> Result<(), StudioError> {
    let studio = Studio::load(config)?;
    let runtime = tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()?;
    runtime.block_on(async move {
        let listener = tokio::net::TcpListener::bind(bind).await?;
        let addr = listener.local_addr()?;
        {
            use std::io::Write;
            let mut out = std::io::stdout().lock();
            writeln!(out, "studio: http://{addr}/")?;
            out.flush()?;
        }
        studio
            .serve_until(listener, async {
                let _ = tokio::signal::ctrl_c().await;
            })
            .await
    })
}
