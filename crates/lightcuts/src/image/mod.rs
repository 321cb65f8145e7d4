//! Images: the film the renderer fills, and writing it out.
//! (placeholder: being written)

use crate::error::Result;
use crate::math::Vec3;
use std::path::Path;

/// A linear-RGB image, row-major, row 0 at the top.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height` pixels.
    pub pixels: Vec<Vec3>,
}

/// Write a linear float EXR with extra single-channel AOVs.
pub fn write_exr(_path: &Path, _image: &Image, _aovs: &[(&str, &[f32])]) -> Result<()> {
    todo!()
}
