//! Precomputed Multidimensional Lightcuts (Condon, Walter & Bala): per-pixel
//! cuts computed once, stored on disk, and resolved cheaply afterwards.
//! [`cache`] is the on-disk container for those cuts and the other stages' data.

pub mod cache;
pub mod particles;
