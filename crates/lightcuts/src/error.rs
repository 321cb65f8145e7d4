//! Library errors: one `thiserror` enum for everything that can go wrong with
//! input (scene files, textures, parameters) or output (image files).
//!
//! Every variant names the file it is about where there is one, so a front end
//! can print a single line that tells the user what to fix.

use std::path::PathBuf;

/// Everything the library can fail with.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// A scene, mesh or material file is malformed.
    #[error("{path}{}: {msg}", line.map(|l| format!(":{l}")).unwrap_or_default())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number, where the format has lines.
        line: Option<usize>,
        /// What was wrong.
        msg: String,
    },
    /// A scene is well-formed but cannot be rendered (no light, bad values).
    #[error("{path}: {msg}")]
    InvalidScene {
        /// The scene file (or `<built-in>`).
        path: PathBuf,
        /// What was wrong.
        msg: String,
    },
    /// A render or light parameter is out of range.
    #[error("invalid parameter: {0}")]
    InvalidParam(String),
    /// The ray tracer (Embree) failed.
    #[error("embree: {0}")]
    Accel(String),
    /// A precomputation cache is missing, corrupt, truncated, or was made for
    /// other inputs (scene, camera, settings, format version).
    #[error("{path}: {msg}")]
    Cache {
        /// The cache file.
        path: PathBuf,
        /// What was wrong, naming the part that differs.
        msg: String,
    },
    /// The operation was cancelled through its [`crate::control::CancelToken`]
    /// (no partial result is returned).
    #[error("cancelled")]
    Cancelled,
    /// A precomputation cache file was refused by the reader: the path and
    /// the typed reason.
    #[error("{path}: {source}")]
    CacheFile {
        /// The cache file.
        path: PathBuf,
        /// What is wrong with it.
        source: crate::precomputed::cache::CacheError,
    },
    /// A scene names assets (textures, environment images, MTL libraries)
    /// that are missing or unreadable, and loading was not told to go on
    /// without them ([`crate::scene::load::LoadOptions::allow_missing_assets`]).
    #[error("{first}{}", if *more > 0 { format!(" (and {more} more missing or unreadable assets)") } else { String::new() })]
    MissingAssets {
        /// The scene file.
        path: PathBuf,
        /// The first problem, naming the asset's file and where the scene uses it.
        first: String,
        /// How many more there are.
        more: usize,
    },
    /// An image could not be encoded or written.
    #[error("{path}: {msg}")]
    Image {
        /// The output file.
        path: PathBuf,
        /// What went wrong.
        msg: String,
    },
}

/// The library's result type.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// An I/O error on `path`.
    pub fn io(path: impl Into<PathBuf>, source: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            source,
        }
    }
    /// A parse error in `path` at an optional 1-based `line`.
    pub fn parse(path: impl Into<PathBuf>, line: Option<usize>, msg: impl Into<String>) -> Self {
        Error::Parse {
            path: path.into(),
            line,
            msg: msg.into(),
        }
    }
}
