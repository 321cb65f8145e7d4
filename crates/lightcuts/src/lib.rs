//! # lightcuts
//!
//! Lightcuts and Multidimensional Lightcuts (Walter et al. 2005, 2006) on
//! Intel Embree, following Condon, Walter & Bala, "Precomputed & Hybrid
//! Variants of Lightcuts". The pipeline, one module a stage:
//!
//! ```text
//! scene (load) → accel (rays) → lights (direct + particle trace → VPLs)
//!   → light_tree → cut (bounds, refinement) → gather (MDLC) → render → image
//! ```
//!
//! ```no_run
//! use lightcuts::{accel::Accel, lights::{LightParams, LightSet}, light_tree::{LightTrees, TreeParams}};
//! use lightcuts::render::{render, RenderParams};
//! let scene = lightcuts::scene::cornell::cornell_box();
//! let accel = Accel::build(&scene).unwrap();
//! let lights = LightSet::generate(&scene, &accel, &LightParams::default()).unwrap();
//! let trees = LightTrees::build(&lights, &TreeParams::default());
//! let out = render(&scene, &accel, &lights, &trees, &RenderParams::default(), &|_| {}).unwrap();
//! lightcuts::image::write_exr("out.exr".as_ref(), &out.image, &[]).unwrap();
//! ```
#![warn(missing_docs)]

pub mod accel;
pub mod cut;
pub mod error;
pub mod gather;
pub mod hybrid;
pub mod image;
pub mod light_tree;
pub mod lights;
pub mod math;
pub mod precomputed;
pub mod render;
pub mod resources;
pub mod scene;
pub mod shade;

pub use error::{Error, Result};
