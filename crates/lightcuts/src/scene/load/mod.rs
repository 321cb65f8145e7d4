//! Scene loading (placeholder: being written).
use super::Scene;
use crate::error::Result;
use std::path::Path;
/// Load a scene file.
pub fn load(_path: &Path) -> Result<Scene> {
    todo!()
}
