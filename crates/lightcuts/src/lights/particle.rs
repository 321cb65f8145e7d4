//! Particle trace (placeholder: being written).
use super::{Light, LightParams};
use crate::accel::Accel;
use crate::scene::Scene;
/// VPLs and the number of paths.
pub fn trace(_scene: &Scene, _accel: &Accel, _params: &LightParams) -> (Vec<Light>, u64) {
    todo!()
}
