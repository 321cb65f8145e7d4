//! Multidimensional lightcuts (Walter et al. 2006; algorithms.md §4): gather
//! points per pixel ([`point`]), a per-pixel gather tree over them ([`tree`]),
//!; the refinement of a cut of (gather node, light node) pairs is in
//! `cut::refine`.

pub mod point;
pub mod tree;

pub use point::GatherPoint;
pub use tree::{GatherNode, GatherTree};
