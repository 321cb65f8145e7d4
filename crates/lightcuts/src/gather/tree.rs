//! The per-pixel gather tree (algorithms.md §4): a binary tree over a pixel's
//! gather points, each node with the bound data of its points
//! ([`GatherBound`]: box, normal cone, mirror-direction cone, material
//! extremes) and its summed strength. Its members are contiguous in the
//! tree's point array, so a representative can be drawn for each (gather
//! node, light node) pair with probability proportional to strength
//! ([`GatherTree::sample_member`]); see `cut::refine` for why per pair.
//!
//! Built top-down: a node's points are split at the median of the widest axis
//! of the points' box in (position, c·normal) space, c = the box diagonal, so
//! that points facing different ways separate early. Layout as the light
//! tree: depth-first, left child at index + 1, `right` = right child,
//! `u32::MAX` for a leaf.

use super::GatherPoint;
use crate::cut::microfacet_bound::MicrofacetBound;
use crate::math::{slab_along, slab_union, Aabb, Cone, CosFrame, Vec3};
use crate::scene::material::SurfaceBsdf;

/// What a bound needs to know of a gather point or a cluster of them.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GatherBound {
    /// Box of the positions.
    pub bounds: Aabb,
    /// Cone of the shading normals.
    pub normal_cone: Cone,
    /// Cone of the mirror directions (glossy lobe axes).
    pub refl_cone: Cone,
    /// Per-channel largest diffuse reflectance.
    pub kd_max: Vec3,
    /// Per-channel largest glossy reflectance.
    pub ks_max: Vec3,
    /// Per-channel largest diffuse transmittance.
    pub kt_max: Vec3,
    /// Smallest Phong exponent among members with a glossy lobe.
    pub n_min: f32,
    /// Largest Phong exponent.
    pub n_max: f32,
    /// Frame about `normal_cone.axis` (precomputed for the cosine bounds).
    pub nframe: CosFrame,
    /// Frame about `refl_cone.axis`.
    pub rframe: CosFrame,
    /// Slab of the positions along `normal_cone.axis` (`a`): every member
    /// `x` has `slab[0] ≤ a·x ≤ slab[1]` (exact for a point, conservative for
    /// a union: [`crate::math::slab_union`]). Tighter than the box where the
    /// points lie on a surface not aligned with the axes.
    pub slab: [f32; 2],
    /// The microfacet lobes' bound data (`cut::microfacet_bound`).
    pub mf: MicrofacetBound,
}

impl GatherBound {
    /// The bound data of one gather point.
    pub fn point(position: Vec3, ns: Vec3, refl: Vec3, bsdf: &SurfaceBsdf) -> Self {
        let (normal_cone, refl_cone) = (Cone::direction(ns), Cone::direction(refl));
        GatherBound {
            bounds: Aabb::point(position),
            normal_cone,
            refl_cone,
            kd_max: bsdf.kd,
            ks_max: bsdf.ks,
            kt_max: bsdf.kt,
            n_min: bsdf.exponent,
            n_max: bsdf.exponent,
            nframe: CosFrame::new(normal_cone.axis),
            rframe: CosFrame::new(refl_cone.axis),
            slab: [normal_cone.axis.dot(position); 2],
            mf: MicrofacetBound::point(ns, refl, bsdf),
        }
    }
    /// The bound data of the union of two clusters.
    pub fn union(&self, o: &GatherBound) -> Self {
        let (n_min, n_max) = match (self.ks_max.max_element() > 0.0, o.ks_max.max_element() > 0.0) {
            (true, true) => (self.n_min.min(o.n_min), self.n_max.max(o.n_max)),
            (true, false) => (self.n_min, self.n_max),
            (false, true) => (o.n_min, o.n_max),
            (false, false) => (0.0, 0.0),
        };
        let normal_cone = self.normal_cone.union(o.normal_cone);
        let refl_cone = self.refl_cone.union(o.refl_cone);
        let a = normal_cone.axis;
        let slab = slab_union(
            slab_along(a, self.normal_cone.axis, self.slab, &self.bounds),
            slab_along(a, o.normal_cone.axis, o.slab, &o.bounds),
        );
        GatherBound {
            slab,
            bounds: self.bounds.union(o.bounds),
            normal_cone,
            refl_cone,
            kd_max: self.kd_max.max(o.kd_max),
            ks_max: self.ks_max.max(o.ks_max),
            kt_max: self.kt_max.max(o.kt_max),
            n_min,
            n_max,
            // A frame depends on its axis alone: the same axis, the same frame.
            nframe: if normal_cone.axis == self.normal_cone.axis {
                self.nframe
            } else {
                CosFrame::new(normal_cone.axis)
            },
            rframe: if refl_cone.axis == self.refl_cone.axis {
                self.rframe
            } else {
                CosFrame::new(refl_cone.axis)
            },
            mf: self.mf.union(&o.mf),
        }
    }
}

/// One cluster of gather points.
#[derive(Clone, Copy, Debug)]
pub struct GatherNode {
    /// Bound data of the members.
    pub bound: GatherBound,
    /// Summed strength.
    pub strength: f32,
    /// First member: index into `GatherTree::points` (members are contiguous).
    pub first: u32,
    /// Number of members.
    pub count: u32,
    /// Right child (`u32::MAX` for a leaf); the left child is the next node.
    pub right: u32,
}

impl GatherNode {
    /// True for a single gather point.
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.right == u32::MAX
    }
    /// True if point `p` (an index into `GatherTree::points`) is a member.
    #[inline]
    pub fn contains(&self, p: u32) -> bool {
        p >= self.first && p < self.first + self.count
    }
}

/// A gather tree; reusable buffers (build clears them).
#[derive(Clone, Debug, Default)]
pub struct GatherTree {
    /// Nodes, root first. Empty when there is no gather point.
    pub nodes: Vec<GatherNode>,
    /// The gather points, in leaf order: node `n`'s members are
    /// `points[n.first .. n.first + n.count]`.
    pub points: Vec<GatherPoint>,
    /// Prefix sums of the points' strengths (`points.len() + 1` entries).
    cum: Vec<f32>,
    order: Vec<u32>,
    scratch: Vec<GatherPoint>,
}

impl GatherTree {
    /// Rebuild over `points` (those that reflect light).
    pub fn build(&mut self, points: &[GatherPoint]) {
        self.nodes.clear();
        self.scratch.clear();
        self.scratch.extend(points.iter().copied().filter(|p| p.reflects()));
        self.order.clear();
        self.order.extend(0..self.scratch.len() as u32);
        self.points.clear();
        if self.scratch.is_empty() {
            self.finish();
            return;
        }
        let mut order = std::mem::take(&mut self.order);
        self.build_node(&mut order, 0);
        // Put the points in leaf order.
        self.points.extend(order.iter().map(|&i| self.scratch[i as usize]));
        self.order = order;
        self.finish();
    }

    /// A tree of one gather point (lightcuts).
    pub fn single(&mut self, point: &GatherPoint) {
        self.nodes.clear();
        self.points.clear();
        if point.reflects() {
            self.points.push(*point);
            self.nodes.push(leaf(point, 0));
        }
        self.finish();
    }

    fn finish(&mut self) {
        self.cum.clear();
        self.cum.push(0.0);
        let mut acc = 0.0;
        for p in &self.points {
            acc += p.strength;
            self.cum.push(acc);
        }
    }

    /// A member of node `n` drawn with probability proportional to strength,
    /// from a uniform number `u` in [0, 1).
    #[inline]
    pub fn sample_member(&self, n: &GatherNode, u: f32) -> u32 {
        if n.count == 1 {
            return n.first;
        }
        let (a, b) = (n.first as usize, (n.first + n.count) as usize);
        let u = self.cum[a] + u * (self.cum[b] - self.cum[a]);
        let cum = &self.cum[a + 1..b];
        // The prefix sums are sorted: the first one above `u` is found by
        // counting those at or below it (branch-free for a pixel's few points).
        let k = if cum.len() <= 16 {
            cum.iter().map(|&c| (c <= u) as usize).sum()
        } else {
            cum.partition_point(|&c| c <= u)
        };
        (a + k).min(b - 1) as u32
    }

    fn build_node(&mut self, idx: &mut [u32], first: u32) -> u32 {
        let me = self.nodes.len() as u32;
        if idx.len() == 1 {
            let p = self.scratch[idx[0] as usize];
            self.nodes.push(leaf(&p, first));
            return me;
        }
        // Split at the median of the widest axis in (position, c·normal) space.
        let mut lo = [f32::INFINITY; 6];
        let mut hi = [f32::NEG_INFINITY; 6];
        for &i in idx.iter() {
            let p = &self.scratch[i as usize];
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
        let points = &self.scratch;
        idx.select_nth_unstable_by(mid, |&a, &b| {
            key(&points[a as usize]).total_cmp(&key(&points[b as usize]))
        });
        // Reserve this node's slot; it is filled in once the children exist
        // (with any node's copy: a leaf's bound data would be made for nothing).
        let slot = match self.nodes.last() {
            Some(n) => *n,
            None => leaf(&self.scratch[idx[0] as usize], first),
        };
        self.nodes.push(slot);
        let (l, r) = idx.split_at_mut(mid);
        let left = self.build_node(l, first);
        let right = self.build_node(r, first + mid as u32);
        let (a, b) = (self.nodes[left as usize], self.nodes[right as usize]);
        self.nodes[me as usize] = GatherNode {
            bound: a.bound.union(&b.bound),
            strength: a.strength + b.strength,
            first,
            count: a.count + b.count,
            right,
        };
        me
    }
}

fn leaf(p: &GatherPoint, first: u32) -> GatherNode {
    GatherNode {
        bound: GatherBound::point(p.position, p.ns, p.refl, &p.bsdf),
        strength: p.strength,
        first,
        count: 1,
        right: u32::MAX,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Rng;

    /// Every node's slab along its normal cone's axis holds its members, and
    /// for points on one plane not aligned with the world axes (a rotated
    /// face) it stays thin where the box does not.
    #[test]
    fn slabs_hold_their_members_and_stay_thin_on_a_rotated_plane() {
        let mut rng = Rng::new(10, 0, 0);
        let mut tree = GatherTree::default();
        for round in 0..200 {
            let n = Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, rng.next_f32() - 0.5).normalize();
            let (t, b) = (n.any_orthonormal_vector(), n.cross(n.any_orthonormal_vector()));
            let planar = round % 2 == 0;
            let points: Vec<GatherPoint> = (0..(1 + round % 12))
                .map(|_| {
                    let (u, v, w) = (rng.next_f32(), rng.next_f32(), rng.next_f32());
                    let off = if planar { 0.0 } else { w - 0.5 };
                    let ns = if planar {
                        n
                    } else {
                        (n + Vec3::splat(w - 0.5)).normalize()
                    };
                    GatherPoint {
                        position: Vec3::splat(3.0) + t * u + b * v + n * off,
                        ng: ns,
                        ns,
                        wo: ns,
                        refl: ns,
                        bsdf: SurfaceBsdf::reflective(Vec3::splat(0.5), Vec3::ZERO, 0.0),
                        strength: 1.0,
                        emitted: Vec3::ZERO,
                    }
                })
                .collect();
            tree.build(&points);
            for node in &tree.nodes {
                let a = node.bound.normal_cone.axis;
                let s = node.bound.slab;
                for p in &tree.points[node.first as usize..(node.first + node.count) as usize] {
                    let d = a.dot(p.position);
                    assert!(s[0] <= d && d <= s[1], "{d} outside {s:?}");
                }
                if planar {
                    assert!(s[1] - s[0] < 1e-4, "slab {s:?} on a plane");
                }
            }
        }
    }

    /// The counting draw picks the member a binary search of the prefix sums picks.
    #[test]
    fn member_draws_match_a_binary_search() {
        let mut rng = Rng::new(9, 0, 0);
        let mut tree = GatherTree::default();
        for n in [1usize, 2, 3, 5, 8, 16, 17, 40] {
            let points: Vec<GatherPoint> = (0..n)
                .map(|_| GatherPoint {
                    position: Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32()),
                    ng: Vec3::Z,
                    ns: Vec3::Z,
                    wo: Vec3::Z,
                    refl: Vec3::Z,
                    bsdf: SurfaceBsdf::reflective(Vec3::splat(0.5), Vec3::ZERO, 0.0),
                    strength: rng.next_f32() + 0.01,
                    emitted: Vec3::ZERO,
                })
                .collect();
            tree.build(&points);
            for node in &tree.nodes {
                let (a, b) = (node.first as usize, (node.first + node.count) as usize);
                for _ in 0..200 {
                    let u = rng.next_f32();
                    let got = tree.sample_member(node, u);
                    let want = if node.count == 1 {
                        node.first
                    } else {
                        let v = tree.cum[a] + u * (tree.cum[b] - tree.cum[a]);
                        (a + tree.cum[a + 1..b].partition_point(|&c| c <= v)).min(b - 1) as u32
                    };
                    assert_eq!(got, want);
                    assert!(node.contains(got));
                }
            }
        }
    }
}
