//! # lightcuts
//!
//! Lightcuts and Multidimensional Lightcuts (Walter et al. 2005, 2006) on
//! Intel Embree, following Condon, Walter & Bala, "Precomputed & Hybrid
//! Variants of Lightcuts". The pipeline, one module a stage:
//!
//! ```text
//! scene (load) → accel (rays) → lights (direct + particle trace → VPLs)
//!   → light_tree → cut (bounds, refinement) → gather (MDLC)
//!   → render | regional → hybrid | precomputed → image
//! ```
//!
//! Module docs cite `algorithms.md §N`: the sections of this repository's
//! `docs/algorithms.md`.
//!
//! The entry point for every front end is [`session::Session`]: one loaded
//! scene kept prepared, one render call for the five [`Method`]s.
//!
//! ```no_run
//! use lightcuts::control::CancelToken;
//! use lightcuts::session::{RenderRequest, Session};
//! let mut session = Session::load("builtin:cornell-box").unwrap();
//! let request = RenderRequest::new(lightcuts::Method::Mdlc);
//! let out = session.render(&request, &|_, _, _| {}, &CancelToken::new()).unwrap();
//! lightcuts::image::write_exr("out.exr".as_ref(), &out.image, &[("cut_size", &out.cut_size)]).unwrap();
//! ```
#![warn(missing_docs)]

pub mod accel;
pub mod compensation;
pub mod control;
pub mod cut;
pub mod error;
pub mod gather;
pub mod hybrid;
pub mod image;
pub mod light_tree;
pub mod lights;
pub mod math;
pub mod method;
pub mod precomputed;
pub mod ray;
pub mod regional;
pub mod render;
pub mod resources;
pub mod scene;
pub mod session;
pub mod shade;
pub mod streams;

pub use error::{Error, Result};
pub use method::Method;
