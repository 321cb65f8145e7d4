//! Light tree validation (obvhs-style `validate()`): checks every invariant of
//! algorithms.md §2 that the cut code relies on, in `O(n)`.
//!
//! * the layout: `2n − 1` nodes, node 0 the root, a node's left child right
//!   after it, its left subtree exactly `2·count − 1` nodes long, every node
//!   reached once;
//! * each light in exactly one leaf, and a leaf's box, cone and intensity equal
//!   its light's;
//! * an inner node's count and intensity are the sums of its children's
//!   (intensity up to a relative tolerance), its box contains theirs, its cone
//!   contains theirs (`angle(axes) + child half-angle ≤ half-angle + 10⁻³` or
//!   the whole sphere);
//! * a node's representative is a light of its own subtree.
//!
//! Tests call it after every build; it returns the first violation found.

use super::{LightNode, LightTree};
use crate::lights::{Light, LightKind};
use crate::math::{Aabb, Cone, Vec3};

/// Relative tolerance of the intensity sums.
const INTENSITY_TOL: f32 = 1e-4;
/// Relative tolerance of box containment.
const BOX_TOL: f32 = 1e-5;
/// Angular tolerance of cone containment, in radians.
const CONE_TOL: f32 = 1e-3;

impl LightTree {
    /// Check that this is a well-formed tree over `lights` of kind `kind`
    /// (see the module doc); the error names the first broken invariant and its node.
    pub fn validate(&self, lights: &[Light], kind: LightKind) -> Result<(), String> {
        let n = lights.len();
        let nodes = &self.nodes;
        if n == 0 {
            return if nodes.is_empty() {
                Ok(())
            } else {
                Err(format!("{} nodes for no lights", nodes.len()))
            };
        }
        if nodes.len() != 2 * n - 1 {
            return Err(format!("{} nodes for {n} lights (expected {})", nodes.len(), 2 * n - 1));
        }

        // Leaves: each light exactly once, fields equal to the light's.
        let mut leaf_of = vec![u32::MAX; n];
        for (i, node) in nodes.iter().enumerate() {
            if !node.is_leaf() {
                continue;
            }
            let id = node.representative.0 as usize;
            let light = lights
                .get(id)
                .ok_or_else(|| format!("leaf {i}: light {id} out of range"))?;
            if leaf_of[id] != u32::MAX {
                return Err(format!("light {id} is in leaves {} and {i}", leaf_of[id]));
            }
            leaf_of[id] = i as u32;
            check_leaf(i, node, light, kind)?;
        }
        if let Some(id) = leaf_of.iter().position(|&l| l == u32::MAX) {
            return Err(format!("light {id} is in no leaf"));
        }

        // Structure, from the root: every subtree is a contiguous run of 2·count − 1 nodes.
        let mut visited = 0usize;
        let mut stack = vec![(0u32, nodes.len() as u32)];
        while let Some((i, end)) = stack.pop() {
            visited += 1;
            let node = &nodes[i as usize];
            let span = 2 * node.count as u64 - 1;
            if node.count == 0 || i as u64 + span != end as u64 {
                return Err(format!(
                    "node {i}: count {} does not match its span {}",
                    node.count,
                    end - i
                ));
            }
            if node.is_leaf() {
                if node.count != 1 {
                    return Err(format!("leaf {i}: count {}", node.count));
                }
                continue;
            }
            let (l, r) = (i + 1, node.right);
            if r <= l || r >= end {
                return Err(format!("node {i}: right child {r} outside ({l}, {end})"));
            }
            check_inner(i, node, &nodes[l as usize], &nodes[r as usize])?;
            let rep = leaf_of.get(node.representative.0 as usize).copied().unwrap_or(u32::MAX);
            if rep < i || rep >= end {
                return Err(format!(
                    "node {i}: representative {} is not below it",
                    node.representative.0
                ));
            }
            stack.push((r, end));
            stack.push((l, r));
        }
        if visited != nodes.len() {
            return Err(format!("{visited} of {} nodes reachable", nodes.len()));
        }
        Ok(())
    }
}

fn check_leaf(i: usize, node: &LightNode, light: &Light, kind: LightKind) -> Result<(), String> {
    if node.count != 1 {
        return Err(format!("leaf {i}: count {}", node.count));
    }
    if node.bounds != Aabb::point(light.position) {
        return Err(format!(
            "leaf {i}: box {:?} is not its light's position {}",
            node.bounds, light.position
        ));
    }
    if node.intensity != light.intensity {
        return Err(format!(
            "leaf {i}: intensity {} is not its light's {}",
            node.intensity, light.intensity
        ));
    }
    let cone = if kind == LightKind::Oriented {
        Cone::direction(light.normal)
    } else {
        Cone::SPHERE
    };
    if node.cone != cone {
        return Err(format!("leaf {i}: cone {:?}, expected {cone:?}", node.cone));
    }
    Ok(())
}

fn check_inner(i: u32, node: &LightNode, l: &LightNode, r: &LightNode) -> Result<(), String> {
    if node.count != l.count + r.count {
        return Err(format!("node {i}: count {} ≠ {} + {}", node.count, l.count, r.count));
    }
    let sum = l.intensity + r.intensity;
    let scale = l.intensity.abs() + r.intensity.abs();
    if !(((node.intensity - sum).abs() - INTENSITY_TOL * scale).max_element() <= 1e-30) {
        return Err(format!(
            "node {i}: intensity {} ≠ sum of its children's {sum}",
            node.intensity
        ));
    }
    for (side, child) in [("left", l), ("right", r)] {
        if !node.bounds.contains_box(&child.bounds, BOX_TOL) {
            return Err(format!(
                "node {i}: box {:?} misses its {side} child's {:?}",
                node.bounds, child.bounds
            ));
        }
        if !cone_contains(&node.cone, &child.cone) {
            return Err(format!(
                "node {i}: cone {:?} misses its {side} child's {:?}",
                node.cone, child.cone
            ));
        }
    }
    Ok(())
}

/// True if cone `outer` holds cone `inner`, up to `CONE_TOL`.
fn cone_contains(outer: &Cone, inner: &Cone) -> bool {
    if outer.cos_half <= -1.0 {
        return true;
    }
    if inner.cos_half <= -1.0 {
        return false;
    }
    angle(outer.axis, inner.axis) + inner.half_angle() <= outer.half_angle() + CONE_TOL
}

/// Angle between two vectors, accurate also for nearly parallel ones.
fn angle(a: Vec3, b: Vec3) -> f32 {
    a.cross(b).length().atan2(a.dot(b))
}
