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
    let excess = ((node.intensity - sum).abs() - INTENSITY_TOL * scale).max_element();
    if excess > 1e-30 || excess.is_nan() {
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

#[cfg(test)]
mod tests {
    use super::super::build::tests::random_lights;
    use super::*;
    use crate::light_tree::TreeParams;
    use crate::lights::LightId;

    fn tree(kind: LightKind) -> (Vec<Light>, LightTree) {
        let lights = random_lights(500, kind, 99);
        let tree = LightTree::build(&lights, kind, &TreeParams::default());
        tree.validate(&lights, kind).unwrap();
        (lights, tree)
    }

    /// Apply `corrupt` to a fresh valid tree and expect `validate` to name the problem.
    fn rejects(kind: LightKind, what: &str, corrupt: impl Fn(&mut LightTree)) {
        let (lights, mut t) = tree(kind);
        corrupt(&mut t);
        match t.validate(&lights, kind) {
            Ok(()) => panic!("{what}: not detected"),
            Err(e) => println!("{what}: {e}"),
        }
    }

    fn first_inner_below_root(t: &LightTree) -> usize {
        (1..t.nodes.len()).find(|&i| !t.nodes[i].is_leaf()).unwrap()
    }

    fn first_leaf(t: &LightTree) -> usize {
        t.nodes.iter().position(|n| n.is_leaf()).unwrap()
    }

    #[test]
    fn validate_rejects_broken_trees() {
        for kind in LightKind::ALL {
            rejects(kind, "missing node", |t| {
                t.nodes.pop();
            });
            rejects(kind, "leaf intensity", |t| {
                let i = first_leaf(t);
                t.nodes[i].intensity += Vec3::splat(0.5);
            });
            rejects(kind, "leaf box", |t| {
                let i = first_leaf(t);
                t.nodes[i].bounds.max += Vec3::X;
            });
            rejects(kind, "inner intensity", |t| {
                let i = first_inner_below_root(t);
                t.nodes[i].intensity *= 1.01;
            });
            rejects(kind, "inner box", |t| {
                let i = first_inner_below_root(t);
                let b = &mut t.nodes[i].bounds;
                b.max = b.min + 0.9 * (b.max - b.min);
            });
            rejects(kind, "count", |t| t.nodes[0].count += 1);
            rejects(kind, "right pointer", |t| t.nodes[0].right += 1);
            rejects(kind, "representative outside its subtree", |t| {
                let right = t.nodes[0].right as usize;
                t.nodes[1].representative = t.nodes[right].representative;
            });
            rejects(kind, "light in two leaves", |t| {
                let leaves: Vec<usize> = (0..t.nodes.len()).filter(|&i| t.nodes[i].is_leaf()).collect();
                let rep = t.nodes[leaves[0]].representative;
                t.nodes[leaves[1]].representative = rep;
            });
            rejects(kind, "light out of range", |t| {
                let i = first_leaf(t);
                t.nodes[i].representative = LightId(10_000);
            });
        }
        rejects(LightKind::Oriented, "leaf cone", |t| {
            let i = first_leaf(t);
            t.nodes[i].cone.axis = -t.nodes[i].cone.axis;
        });
        rejects(LightKind::Oriented, "inner cone", |t| {
            let i = first_inner_below_root(t);
            t.nodes[i].cone.cos_half = 1.0;
        });
        rejects(LightKind::Omni, "omni cone", |t| {
            let i = first_leaf(t);
            t.nodes[i].cone = Cone::direction(Vec3::Z);
        });
    }

    #[test]
    fn validate_accepts_empty_and_rejects_nodes_without_lights() {
        assert!(LightTree::default().validate(&[], LightKind::Omni).is_ok());
        let (_, t) = tree(LightKind::Omni);
        assert!(t.validate(&[], LightKind::Omni).is_err());
    }

    #[test]
    fn cone_containment() {
        let z = Cone {
            axis: Vec3::Z,
            cos_half: 0.5f32.cos(),
        };
        let tilted = Cone {
            axis: Vec3::new(0.3f32.sin(), 0.0, 0.3f32.cos()),
            cos_half: 0.19f32.cos(),
        };
        assert!(cone_contains(&z, &tilted));
        assert!(!cone_contains(&tilted, &z));
        assert!(cone_contains(&Cone::SPHERE, &z));
        assert!(!cone_contains(&z, &Cone::SPHERE));
        let too_wide = Cone {
            cos_half: 0.21f32.cos(),
            ..tilted
        };
        assert!(!cone_contains(&z, &too_wide));
    }
}
