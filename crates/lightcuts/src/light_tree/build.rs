//! Light tree builder (placeholder: being written).
use super::LightTree;
use crate::lights::{Light, LightKind};
use serde::{Deserialize, Serialize};
/// Builder settings.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TreeParams {
    /// Seed for representative choice.
    pub seed: u64,
}
impl LightTree {
    /// Build a tree.
    pub fn build(_lights: &[Light], _kind: LightKind, _params: &TreeParams) -> LightTree {
        todo!()
    }
}
