//! The built-in Cornell box (placeholder: being written).
use super::Scene;
/// The built-in Cornell box.
pub fn cornell_box() -> Scene {
    todo!()
}
