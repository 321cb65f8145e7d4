//! Lightcuts (Walter et al. 2005; algorithms.md §3): conservative bounds of a
//! cluster's contribution ([`bound`]) and the refinement of a cut of the light
//! trees for one gather point ([`refine`]).

pub mod bound;
pub mod microfacet_bound;
pub mod refine;
pub mod wide_bound;

pub use refine::{CutParams, CutResult, RefineOrder};
