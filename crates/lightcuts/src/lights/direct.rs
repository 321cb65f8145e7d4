//! Direct lights (placeholder: being written).
use super::{LightParams, LightSet};
use crate::scene::Scene;
/// Direct lights of a scene.
pub fn generate(_scene: &Scene, _params: &LightParams) -> LightSet {
    todo!()
}
