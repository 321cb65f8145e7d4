//! Progress and cancellation of the long operations (renders, precomputation).
//!
//! One convention for every driver: a progress callback gets
//! `(stage, done, total)`, `done` counting the stage's units finished so far
//! (pixels for `"pixels"`, regions for `"regional"`, one unit for a stage
//! that does not count: `"lights"`, `"trees"`, ...), and a [`CancelToken`]
//! that any thread may set. A cancelled operation stops within a few pixels
//! of work per thread and returns [`Error::Cancelled`], never a partial
//! image.

use crate::error::{Error, Result};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;

/// A progress callback: `(stage, done, total)` (see the module doc). Called
/// from worker threads.
pub type Progress<'a> = dyn Fn(&str, u64, u64) + Sync + 'a;

/// A flag that cancels an operation: clone it, hand one clone to the render,
/// and call [`CancelToken::cancel`] on another (from any thread).
#[derive(Clone, Debug, Default)]
pub struct CancelToken(Arc<AtomicBool>);

impl CancelToken {
    /// A token not (yet) cancelled.
    pub fn new() -> Self {
        Self::default()
    }
    /// Ask every operation holding this token to stop.
    pub fn cancel(&self) {
        self.0.store(true, Ordering::Relaxed);
    }
    /// True once [`CancelToken::cancel`] was called.
    pub fn is_cancelled(&self) -> bool {
        self.0.load(Ordering::Relaxed)
    }
}

/// A never-cancelled flag for operations run without a token.
static NEVER: AtomicBool = AtomicBool::new(false);

fn no_progress(_: &str, _: u64, _: u64) {}

/// The progress callback and cancellation flag of one operation.
#[derive(Clone, Copy)]
pub struct Control<'a> {
    progress: &'a Progress<'a>,
    cancelled: &'a AtomicBool,
}

impl<'a> Control<'a> {
    /// Report to `progress`, stop when `cancel` is cancelled.
    pub fn new(progress: &'a Progress<'a>, cancel: &'a CancelToken) -> Self {
        Control {
            progress,
            cancelled: &cancel.0,
        }
    }
    /// Report to `progress`; never cancelled.
    pub fn progress_only(progress: &'a Progress<'a>) -> Self {
        Control {
            progress,
            cancelled: &NEVER,
        }
    }
    /// Neither progress nor cancellation.
    pub fn none() -> Control<'static> {
        Control {
            progress: &no_progress,
            cancelled: &NEVER,
        }
    }
    /// True once the operation was cancelled.
    #[inline]
    pub fn cancelled(&self) -> bool {
        self.cancelled.load(Ordering::Relaxed)
    }
    /// [`Error::Cancelled`] once the operation was cancelled.
    pub fn check(&self) -> Result<()> {
        if self.cancelled() {
            Err(Error::Cancelled)
        } else {
            Ok(())
        }
    }
    /// Report `(stage, done, total)` as it is.
    pub fn report(&self, stage: &str, done: u64, total: u64) {
        (self.progress)(stage, done, total);
    }
    /// A counter of `total` units of `stage`, reported at 0 now.
    pub fn stage(&self, stage: &'a str, total: u64) -> StageCounter<'a> {
        self.report(stage, 0, total);
        StageCounter {
            ctl: *self,
            stage,
            total,
            done: AtomicU64::new(0),
        }
    }
}

/// Units of one stage finished so far, reported on every [`StageCounter::add`].
pub struct StageCounter<'a> {
    ctl: Control<'a>,
    stage: &'a str,
    total: u64,
    done: AtomicU64,
}

impl StageCounter<'_> {
    /// `n` more units done.
    pub fn add(&self, n: u64) {
        let done = self.done.fetch_add(n, Ordering::Relaxed) + n;
        self.ctl.report(self.stage, done.min(self.total), self.total);
    }
}
