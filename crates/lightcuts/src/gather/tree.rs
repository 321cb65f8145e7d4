//! The per-pixel gather tree (algorithms.md §4): a binary tree over a pixel's
//! gather points, each node with the bound data of its points
//! ([`GatherBound`]: box, normal cone, mirror-direction cone, material
//! extremes), its summed strength and a representative point chosen with
//! probability proportional to strength.
//!
//! Built top-down: a node's points are split at the median of the widest axis
//! of the points' box in (position, c·normal) space, c = the box diagonal, so
//! that points facing different ways separate early. Layout as the light
//! tree: depth-first, left child at index + 1, `right` = right child,
//! `u32::MAX` for a leaf.

use super::GatherPoint;
use crate::cut::bound::GatherBound;
use crate::math::Rng;

/// One cluster of gather points.
#[derive(Clone, Copy, Debug)]
pub struct GatherNode {
    /// Bound data of the members.
    pub bound: GatherBound,
    /// Summed strength.
    pub strength: f32,
    /// Representative: index into `GatherTree::points`.
    pub rep: u32,
    /// Right child (`u32::MAX` for a leaf); the left child is the next node.
    pub right: u32,
}

impl GatherNode {
    /// True for a single gather point.
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.right == u32::MAX
    }
}

/// A gather tree; reusable buffers (build clears them).
#[derive(Clone, Debug, Default)]
pub struct GatherTree {
    /// Nodes, root first. Empty when there is no gather point.
    pub nodes: Vec<GatherNode>,
    /// The gather points the nodes refer to.
    pub points: Vec<GatherPoint>,
    order: Vec<u32>,
}

impl GatherTree {
    /// Rebuild over `points` (those that reflect light); `rng` picks representatives.
    pub fn build(&mut self, points: &[GatherPoint], rng: &mut Rng) {
        self.nodes.clear();
        self.points.clear();
        self.points.extend(points.iter().copied().filter(|p| p.reflects()));
        self.order.clear();
        self.order.extend(0..self.points.len() as u32);
        if self.points.is_empty() {
            return;
        }
        let mut order = std::mem::take(&mut self.order);
        self.build_node(&mut order, rng);
        self.order = order;
    }

    /// A tree of one gather point (lightcuts).
    pub fn single(&mut self, point: &GatherPoint) {
        self.nodes.clear();
        self.points.clear();
        if !point.reflects() {
            return;
        }
        self.points.push(*point);
        self.nodes.push(leaf(point, 0));
    }

    fn build_node(&mut self, idx: &mut [u32], rng: &mut Rng) -> u32 {
        let me = self.nodes.len() as u32;
        if idx.len() == 1 {
            let p = self.points[idx[0] as usize];
            self.nodes.push(leaf(&p, idx[0]));
            return me;
        }
        // Split at the median of the widest axis in (position, c·normal) space.
        let mut lo = [f32::INFINITY; 6];
        let mut hi = [f32::NEG_INFINITY; 6];
        for &i in idx.iter() {
            let p = &self.points[i as usize];
            for (k, v) in p.position.to_array().into_iter().chain(p.ns.to_array()).enumerate() {
                lo[k] = lo[k].min(v);
                hi[k] = hi[k].max(v);
            }
        }
        let diag = ((0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f32>()).sqrt();
        let c = diag.max(1e-12);
        let ext = |k: usize| if k < 3 { hi[k] - lo[k] } else { (hi[k] - lo[k]) * c };
        let axis = (0..6).max_by(|&a, &b| ext(a).total_cmp(&ext(b))).unwrap_or(0);
        let key = |p: &GatherPoint| if axis < 3 { p.position[axis] } else { p.ns[axis - 3] };
        let mid = idx.len() / 2;
        let points = &self.points;
        idx.select_nth_unstable_by(mid, |&a, &b| key(&points[a as usize]).total_cmp(&key(&points[b as usize])));
        self.nodes.push(leaf(&self.points[idx[0] as usize], idx[0])); // placeholder, overwritten below
        let (l, r) = idx.split_at_mut(mid);
        let left = self.build_node(l, rng);
        let right = self.build_node(r, rng);
        let (a, b) = (self.nodes[left as usize], self.nodes[right as usize]);
        let total = a.strength + b.strength;
        let rep = if rng.next_f32() * total < a.strength { a.rep } else { b.rep };
        self.nodes[me as usize] = GatherNode { bound: a.bound.union(&b.bound), strength: total, rep, right };
        me
    }
}

fn leaf(p: &GatherPoint, index: u32) -> GatherNode {
    GatherNode {
        bound: GatherBound::point(p.position, p.ns, p.refl, &p.bsdf),
        strength: p.strength,
        rep: index,
        right: u32::MAX,
    }
}
