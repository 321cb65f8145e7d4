//! The light tree (algorithms.md §2): one binary tree per light kind over the
//! point lights. Each node holds its summed intensity, a box of its lights'
//! positions (of directions, for directional lights), a cone of its oriented
//! lights' normals, and a representative: one of its own lights, chosen when
//! two clusters merge with probability proportional to intensity, so that a
//! cluster's estimate is unbiased.
//!
//! Layout: a flat `Vec<LightNode>` in depth-first order; node 0 is the root,
//! a node's left child is the next node, its right child is `right`.

mod build;
mod validate;

pub use build::TreeParams;

use crate::lights::{LightId, LightKind};
use crate::math::{Aabb, Cone, Vec3};
use serde::{Deserialize, Serialize};

/// Index of a node within one [`LightTree`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct NodeId(pub u32);

/// One cluster of lights: 64 bytes, aligned to a cache line.
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct LightNode {
    /// Box of the members' positions (directional: of their unit directions).
    pub bounds: Aabb,
    /// Cone of the members' normals (oriented lights; the whole sphere otherwise).
    pub cone: Cone,
    /// Sum of the members' intensities.
    pub intensity: Vec3,
    /// The representative light (a member).
    pub representative: LightId,
    /// Right child; the left child is this node's index + 1. `u32::MAX` for a leaf.
    pub right: u32,
    /// Number of lights below (1 for a leaf).
    pub count: u32,
}

impl LightNode {
    /// True for a single light.
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.right == u32::MAX
    }
}

/// A light tree over the lights of one kind.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct LightTree {
    /// Nodes in depth-first order; node 0 is the root. Empty when there are no lights.
    pub nodes: Vec<LightNode>,
}

impl LightTree {
    /// The root, if the tree is not empty.
    pub fn root(&self) -> Option<NodeId> {
        (!self.nodes.is_empty()).then_some(NodeId(0))
    }
    /// Node `id`.
    #[inline]
    pub fn node(&self, id: NodeId) -> &LightNode {
        &self.nodes[id.0 as usize]
    }
    /// The two children of an inner node.
    #[inline]
    pub fn children(&self, id: NodeId) -> (NodeId, NodeId) {
        let n = &self.nodes[id.0 as usize];
        debug_assert!(!n.is_leaf());
        (NodeId(id.0 + 1), NodeId(n.right))
    }
}

/// The three trees, one per [`LightKind`], over the light arrays of a [`crate::lights::LightSet`].
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct LightTrees {
    /// Tree over `LightSet::omni`.
    pub omni: LightTree,
    /// Tree over `LightSet::oriented`.
    pub oriented: LightTree,
    /// Tree over `LightSet::directional`.
    pub directional: LightTree,
}

impl LightTrees {
    /// The tree of a kind.
    pub fn get(&self, kind: LightKind) -> &LightTree {
        match kind {
            LightKind::Omni => &self.omni,
            LightKind::Oriented => &self.oriented,
            LightKind::Directional => &self.directional,
        }
    }
    /// Build all three trees.
    pub fn build(lights: &crate::lights::LightSet, params: &TreeParams) -> Self {
        LightTrees {
            omni: LightTree::build(&lights.omni, LightKind::Omni, params),
            oriented: LightTree::build(&lights.oriented, LightKind::Oriented, params),
            directional: LightTree::build(&lights.directional, LightKind::Directional, params),
        }
    }

    /// The trees of `parts` side by side, over the light set of their lights
    /// one part after another (`LightSet::concat`): per kind, each part's
    /// nodes follow the previous parts', their child and representative
    /// indices shifted (the first part's keep theirs). Returns the trees and,
    /// per kind (in [`LightKind::ALL`] order), the parts' roots in order (the
    /// first part's at 0); a cut starts from all of them. Precomputed MDLC
    /// uses this to extend cached cuts of the static tree with the dynamic
    /// tree and the tree of the lights a filling removes.
    pub fn concat(parts: &[&LightTrees]) -> (LightTrees, [Vec<NodeId>; 3]) {
        let mut roots: [Vec<NodeId>; 3] = Default::default();
        let mut out = LightTrees::default();
        for (k, kind) in LightKind::ALL.into_iter().enumerate() {
            let mut nodes = Vec::with_capacity(parts.iter().map(|p| p.get(kind).nodes.len()).sum());
            let mut light_offset = 0;
            for part in parts {
                let t = part.get(kind);
                let node_offset = nodes.len() as u32;
                if !t.nodes.is_empty() {
                    roots[k].push(NodeId(node_offset));
                }
                nodes.extend(t.nodes.iter().map(|n| LightNode {
                    representative: LightId(n.representative.0 + light_offset),
                    right: if n.is_leaf() { u32::MAX } else { n.right + node_offset },
                    ..*n
                }));
                light_offset += t.nodes.iter().filter(|n| n.is_leaf()).count() as u32;
            }
            let t = LightTree { nodes };
            match kind {
                LightKind::Omni => out.omni = t,
                LightKind::Oriented => out.oriented = t,
                LightKind::Directional => out.directional = t,
            }
        }
        (out, roots)
    }
}
