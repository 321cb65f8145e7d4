//! Where a pbrt-v4 directive is ([`Loc`], for messages) and the warnings a
//! load collects ([`Warnings`], each distinct message once); shared by the
//! builder and the material conversion.

use crate::error::Error;
use std::collections::HashSet;
use std::fmt;
use std::path::PathBuf;
use std::sync::Arc;

/// A place in a scene file.
#[derive(Clone, Debug)]
pub(crate) struct Loc {
    /// The file.
    pub file: Arc<PathBuf>,
    /// 1-based line.
    pub line: usize,
}

impl Loc {
    /// An [`Error::Parse`] at this place.
    pub fn err(&self, msg: impl Into<String>) -> Error {
        Error::parse(self.file.as_path(), Some(self.line), msg)
    }
}

impl fmt::Display for Loc {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}:{}", self.file.display(), self.line)
    }
}

/// Warnings, each distinct message (or key) once.
#[derive(Debug, Default)]
pub(crate) struct Warnings {
    /// The messages in order.
    pub list: Vec<String>,
    /// The messages that are a missing or unreadable asset (also in `list`).
    pub assets: Vec<String>,
    seen: HashSet<String>,
}

impl Warnings {
    /// Add `msg` unless it was added before.
    pub fn push(&mut self, msg: String) {
        if self.seen.insert(msg.clone()) {
            self.list.push(msg);
        }
    }
    /// Add a missing or unreadable asset: `problem` (for the error when
    /// missing assets are refused) and, as the warning, `problem; fallback`.
    pub fn asset(&mut self, problem: String, fallback: impl std::fmt::Display) {
        let msg = format!("{problem}; {fallback}");
        if self.seen.insert(msg.clone()) {
            self.assets.push(problem);
            self.list.push(msg);
        }
    }
    /// Add `msg` unless a warning with the same `key` was added before.
    pub fn once(&mut self, key: impl Into<String>, msg: String) {
        if self.seen.insert(format!("\u{0}{}", key.into())) {
            self.list.push(msg);
        }
    }
}
