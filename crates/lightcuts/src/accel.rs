//! Rays (placeholder: being written).
use crate::error::Result;
use crate::scene::Scene;
/// The ray tracer.
pub struct Accel {}
impl Accel {
    /// Build.
    pub fn build(_scene: &Scene) -> Result<Accel> {
        todo!()
    }
}
