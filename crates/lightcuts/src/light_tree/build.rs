//! Light tree construction (algorithms.md §2): a binned top-down split on the
//! clustering metric of Walter et al. 2005,
//!
//! ```text
//! M(C) = I_C · (α_C² + c² · (1 − cos β_C)²)
//! ```
//!
//! with `I_C` the luminance of the cluster's summed intensity, `α_C` its box
//! diagonal, `β_C` the half-angle of its normal cone, and `c` the diagonal of
//! all the lights' box for oriented lights (0 for omni and directional lights,
//! whose cones are the whole sphere). A split costs `M(left) + M(right)`.
//!
//! # Algorithm
//!
//! Each node bins its lights into `bins` equal bins along each axis of its
//! lights' position box (of their directions, for directional lights) and, for
//! oriented lights, along each axis of the box of their normals too, so lights
//! facing different ways can be separated (bins are relative to the box, so the
//! `c`-scaling of the normal axes changes nothing in the binning; `c` enters
//! through the metric). The cheapest of the `(bins − 1) · axes` candidate
//! planes wins. While binning, a side's cone term is estimated from the box
//! of its normals: `1 − cos β ≈ β²/2 ≈ r²/2`, with `r` the box's half-diagonal
//! (cheap, no square root, and in tests as good as an exact bound). The final
//! node cones are exact unions of the children's cones ([`Cone::union`]).
//! Nodes of 3 or 4 lights try all their bipartitions instead of bins.
//! When no plane separates a node's lights (they all coincide), it is split
//! by an object median on its widest axis, or at its middle; from depth 64 on,
//! every split is such a median, which bounds the depth of the tree by
//! `64 + log2(n)` even for adversarial inputs (no deep recursion).
//!
//! The recursion runs in parallel with `rayon::join` on disjoint halves of the
//! node array (a subtree of `n` leaves occupies exactly `2n − 1` consecutive
//! nodes, so every node's index is known before recursing) and of a private
//! copy of the light records; it is sequential below 4,096 lights. Every
//! decision is made from a node's own lights, in a fixed order, so the tree is
//! bit-identical for any number of threads. The caller's light slice is never
//! reordered: leaves refer to lights by their index ([`LightId`]).
//!
//! # Representatives
//!
//! A leaf's representative is its light. An inner node keeps its left child's
//! representative with probability `I_L / (I_L + I_R)` (luminances; by light
//! count if both are 0), else the right child's, drawn from
//! `Rng::new(seed, stream of the kind, node index)`: the tree is a pure
//! function of the lights, the kind and the parameters.
//!
//! # Parameters ([`TreeParams`])
//!
//! | parameter | meaning | default |
//! |---|---|---|
//! | `bins` | candidate bins per axis (clamped to 2..=64) | 16 |
//! | `seed` | seed of the representative choice | 1 |
//!
//! ```
//! use lightcuts::light_tree::{LightTree, TreeParams};
//! use lightcuts::lights::{Light, LightKind};
//! use lightcuts::math::Vec3;
//! let lights: Vec<Light> = (0..100).map(|i| Light::omni(Vec3::new(i as f32, 0.0, 0.0), Vec3::ONE)).collect();
//! let tree = LightTree::build(&lights, LightKind::Omni, &TreeParams::default());
//! assert_eq!(tree.nodes.len(), 2 * 100 - 1);
//! tree.validate(&lights, LightKind::Omni).unwrap();
//! ```

use super::{LightNode, LightTree};
use crate::lights::{Light, LightId, LightKind};
use crate::math::{luminance, Aabb, Cone, Rng, Vec3};
use glam::{IVec3, Vec3A, Vec4};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// Largest number of bins per axis; `TreeParams::bins` is clamped to `2..=MAX_BINS`.
pub const MAX_BINS: u32 = 64;
/// Subtrees with fewer lights than this are built on the current thread.
const PARALLEL_MIN: usize = 4096;
/// Below this depth, splits are object medians (keeps the depth logarithmic).
const MAX_BINNED_DEPTH: u32 = 64;
/// RNG stream base of the representative choice; the kind's index is added.
const TREE_STREAM: u64 = 0x4C54_5245_0000_0000;

/// Settings of the light tree builder.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TreeParams {
    /// Candidate bins per axis of the binned split (clamped to `2..=64`). Default 16.
    pub bins: u32,
    /// Seed of the representatives' random choice. Default 1.
    pub seed: u64,
}

impl Default for TreeParams {
    fn default() -> Self {
        TreeParams { bins: 16, seed: 1 }
    }
}

impl LightTree {
    /// Build the tree over `lights`, all of kind `kind`: one leaf per light,
    /// `2n − 1` nodes in depth-first order (empty for no lights). A pure
    /// function of its arguments, whatever the number of threads.
    ///
    /// At most `2³¹ − 1` lights (the node indices are `u32`).
    pub fn build(lights: &[Light], kind: LightKind, params: &TreeParams) -> LightTree {
        if lights.is_empty() {
            return LightTree::default();
        }
        assert!(
            lights.len() <= (u32::MAX / 2) as usize,
            "too many lights for one light tree"
        );
        let oriented = kind == LightKind::Oriented;

        // Copy what the split needs into records the builder may reorder.
        let prims: Vec<Prim> = lights
            .par_iter()
            .enumerate()
            .map(|(i, l)| Prim::new(l, i as u32, oriented))
            .with_min_len(PARALLEL_MIN)
            .collect();
        let root = Agg::of_prims::<true>(&prims);
        let c = if oriented {
            (root.pmax - root.pmin).length()
        } else {
            0.0
        };
        let ctx = Ctx {
            oriented,
            c2: c * c,
            bins: params.bins.clamp(2, MAX_BINS) as usize,
            seed: params.seed,
            stream: TREE_STREAM + kind.index() as u64,
        };
        let mut nodes = Vec::new();
        nodes.par_extend((0..2 * lights.len() - 1).into_par_iter().map(|_| PLACEHOLDER));
        let mut prims = prims;
        let mut scratch = Scratch::new();
        if oriented {
            build_rec::<true>(&ctx, &mut nodes, 0, &mut prims, root, 0, &mut scratch);
        } else {
            build_rec::<false>(&ctx, &mut nodes, 0, &mut prims, root, 0, &mut scratch);
        }
        LightTree { nodes }
    }
}

const PLACEHOLDER: LightNode = LightNode {
    bounds: Aabb::EMPTY,
    cone: Cone::SPHERE,
    intensity: Vec3::ZERO,
    representative: LightId(u32::MAX),
    right: u32::MAX,
    count: 0,
};

/// What the builder needs of one light, kept together so the builder can
/// reorder these records and never touch the caller's slice again.
#[derive(Clone, Copy, Debug)]
struct Prim {
    /// Position (direction, for directional lights) in `xyz`, luminance of the intensity (at least 0) in `w`.
    pw: Vec4,
    /// The light's normal as given (oriented lights; zero otherwise) in `xyz`.
    nw: Vec4,
    /// The light's intensity.
    intensity: Vec3,
    /// Index into the caller's slice.
    id: u32,
}

impl Prim {
    fn new(l: &Light, id: u32, oriented: bool) -> Self {
        let n = if oriented { l.normal } else { Vec3::ZERO };
        Prim {
            pw: l.position.extend(luminance(l.intensity).max(0.0)),
            nw: n.extend(0.0),
            intensity: l.intensity,
            id,
        }
    }
    #[inline(always)]
    fn p(&self) -> Vec3A {
        Vec3A::from_vec4(self.pw)
    }
    #[inline(always)]
    fn n(&self) -> Vec3A {
        Vec3A::from_vec4(self.nw)
    }
}

/// Bounds and weight of a set of lights (one bin, one side of a split, one node).
#[derive(Clone, Copy, Debug)]
struct Agg {
    pmin: Vec3A,
    pmax: Vec3A,
    nmin: Vec3A,
    nmax: Vec3A,
    lum: f32,
    count: u32,
}

impl Agg {
    const EMPTY: Agg = Agg {
        pmin: Vec3A::INFINITY,
        pmax: Vec3A::NEG_INFINITY,
        nmin: Vec3A::INFINITY,
        nmax: Vec3A::NEG_INFINITY,
        lum: 0.0,
        count: 0,
    };

    #[inline(always)]
    fn add<const O: bool>(&mut self, q: &Prim) {
        let p = q.p();
        self.pmin = self.pmin.min(p);
        self.pmax = self.pmax.max(p);
        if O {
            let n = q.n();
            self.nmin = self.nmin.min(n);
            self.nmax = self.nmax.max(n);
        }
        self.lum += q.pw.w;
        self.count += 1;
    }

    #[inline(always)]
    fn merge<const O: bool>(&self, o: &Agg) -> Agg {
        Agg {
            pmin: self.pmin.min(o.pmin),
            pmax: self.pmax.max(o.pmax),
            nmin: if O { self.nmin.min(o.nmin) } else { self.nmin },
            nmax: if O { self.nmax.max(o.nmax) } else { self.nmax },
            lum: self.lum + o.lum,
            count: self.count + o.count,
        }
    }

    fn of_prims<const O: bool>(prims: &[Prim]) -> Agg {
        let mut a = Agg::EMPTY;
        for q in prims {
            a.add::<O>(q);
        }
        a
    }

    /// Split cost of this side: the metric with the cone estimated from the normal box.
    #[inline(always)]
    fn cost<const O: bool>(&self, by_count: bool, c2: f32) -> f32 {
        let weight = if by_count { self.count as f32 } else { self.lum };
        let mut m = (self.pmax - self.pmin).length_squared();
        if O {
            // 1 − cos β ≈ β²/2 ≈ r²/2, r the half-diagonal of the normals' box.
            let r2 = (0.5 * (self.nmax - self.nmin)).length_squared();
            let t = (0.5 * r2).min(2.0);
            m += c2 * t * t;
        }
        weight * m
    }
}

/// Per-thread bin storage, reused by every node that thread builds.
struct Scratch {
    bins: Vec<Agg>,
    suffix: Vec<Agg>,
}

impl Scratch {
    fn new() -> Self {
        let m = MAX_BINS as usize;
        Scratch {
            bins: vec![Agg::EMPTY; 6 * m],
            suffix: vec![Agg::EMPTY; m],
        }
    }
}

/// Inputs shared by the whole build.
struct Ctx {
    oriented: bool,
    c2: f32,
    bins: usize,
    seed: u64,
    stream: u64,
}

impl Ctx {
    fn leaf(&self, q: &Prim) -> LightNode {
        LightNode {
            bounds: Aabb::point(q.pw.truncate()),
            cone: if self.oriented {
                Cone::direction(q.nw.truncate())
            } else {
                Cone::SPHERE
            },
            intensity: q.intensity,
            representative: LightId(q.id),
            right: u32::MAX,
            count: 1,
        }
    }

    /// Merge two finished children into node `index` (whose right child is `right`).
    fn inner(&self, l: &LightNode, r: &LightNode, index: u32, right: u32) -> LightNode {
        // Keep a child's representative with probability proportional to its intensity.
        let (il, ir) = (luminance(l.intensity).max(0.0), luminance(r.intensity).max(0.0));
        let p_left = if il + ir > 0.0 {
            il / (il + ir)
        } else {
            l.count as f32 / (l.count + r.count) as f32
        };
        let mut rng = Rng::new(self.seed, self.stream, index as u64);
        let representative = if rng.next_f32() < p_left {
            l.representative
        } else {
            r.representative
        };
        LightNode {
            bounds: l.bounds.union(r.bounds),
            cone: if self.oriented {
                l.cone.union(r.cone)
            } else {
                Cone::SPHERE
            },
            intensity: l.intensity + r.intensity,
            representative,
            right,
            count: l.count + r.count,
        }
    }
}

/// A chosen plane: lights whose bin on `axis` is below `bin` go left.
struct Plane {
    axis: usize,
    bin: i32,
    origin: Vec3A,
    scale: Vec3A,
    left: Agg,
    right: Agg,
}

/// Bin indices of `v` on the three axes of a box starting at `origin`; `last` = bins − 1.
#[inline(always)]
fn bin_of(v: Vec3A, origin: Vec3A, scale: Vec3A, last: f32) -> IVec3 {
    ((v - origin) * scale).clamp(Vec3A::ZERO, Vec3A::splat(last)).as_ivec3()
}

/// Per-axis bin scale of a box: `bins / extent`, 0 on an axis without extent.
fn bin_scale(min: Vec3A, max: Vec3A, bins: usize) -> Vec3A {
    let e = max - min;
    let s = |e: f32| if e > 0.0 && e.is_finite() { bins as f32 / e } else { 0.0 };
    Vec3A::new(s(e.x), s(e.y), s(e.z))
}

/// The cheapest binned plane of a node, or `None` when no plane separates its lights.
#[inline(never)]
fn choose_split<const O: bool>(ctx: &Ctx, prims: &[Prim], agg: &Agg, scratch: &mut Scratch) -> Option<Plane> {
    let b = ctx.bins.min(prims.len());
    let m = MAX_BINS as usize;
    let lastf = (b - 1) as f32;
    let (po, ps) = (agg.pmin, bin_scale(agg.pmin, agg.pmax, b));
    let (no, ns) = if O {
        (agg.nmin, bin_scale(agg.nmin, agg.nmax, b))
    } else {
        (Vec3A::ZERO, Vec3A::ZERO)
    };
    let axes = if O { 6 } else { 3 };
    let active: [bool; 6] = [ps.x > 0.0, ps.y > 0.0, ps.z > 0.0, ns.x > 0.0, ns.y > 0.0, ns.z > 0.0];
    if !active[..axes].iter().any(|&a| a) {
        return None;
    }

    // Bin the lights along every axis in one pass.
    let bins = &mut scratch.bins;
    for a in 0..axes {
        bins[a * m..a * m + b].fill(Agg::EMPTY);
    }
    for q in prims {
        let k = bin_of(q.p(), po, ps, lastf);
        bins[k.x as usize].add::<O>(q);
        bins[m + k.y as usize].add::<O>(q);
        bins[2 * m + k.z as usize].add::<O>(q);
        if O {
            let k = bin_of(q.n(), no, ns, lastf);
            bins[3 * m + k.x as usize].add::<O>(q);
            bins[4 * m + k.y as usize].add::<O>(q);
            bins[5 * m + k.z as usize].add::<O>(q);
        }
    }

    // Sweep each axis: cost of every plane between two bins.
    let by_count = agg.lum <= 0.0 || !agg.lum.is_finite();
    let mut best: Option<(f32, usize, usize, Agg, Agg)> = None;
    for axis in (0..axes).filter(|&a| active[a]) {
        let row = &bins[axis * m..axis * m + b];
        let suffix = &mut scratch.suffix;
        suffix[b - 1] = row[b - 1];
        for k in (1..b - 1).rev() {
            suffix[k] = suffix[k + 1].merge::<O>(&row[k]);
        }
        let mut left = Agg::EMPTY;
        for s in 1..b {
            // An empty bin repeats the previous plane's sides.
            if row[s - 1].count == 0 {
                continue;
            }
            left = left.merge::<O>(&row[s - 1]);
            let right = &suffix[s];
            if right.count == 0 {
                break;
            }
            let cost = left.cost::<O>(by_count, ctx.c2) + right.cost::<O>(by_count, ctx.c2);
            if best.as_ref().map_or(cost.is_finite(), |bst| cost < bst.0) {
                best = Some((cost, axis, s, left, *right));
            }
        }
    }
    best.map(|(_, axis, s, left, right)| {
        let (origin, scale) = if axis < 3 { (po, ps) } else { (no, ns) };
        Plane {
            axis,
            bin: s as i32,
            origin,
            scale,
            left,
            right,
        }
    })
}

/// Reorder `prims` so the lights left of `plane` come first; returns their number.
fn partition(prims: &mut [Prim], plane: &Plane, bins: usize) -> usize {
    // The same arithmetic as `bin_of`, on the one axis: the sides match the bins exactly.
    let last = (bins - 1) as f32;
    let (a, origin, scale) = (
        plane.axis % 3,
        plane.origin[plane.axis % 3],
        plane.scale[plane.axis % 3],
    );
    let goes_left = |q: &Prim| {
        let v = if plane.axis < 3 { q.pw[a] } else { q.nw[a] };
        (((v - origin) * scale).clamp(0.0, last) as i32) < plane.bin
    };
    // Branch-free Lomuto: `prims[..left]` go left, `prims[left..i]` go right.
    let mut left = 0;
    for i in 0..prims.len() {
        let is_left = goes_left(&prims[i]);
        prims.swap(i, left);
        left += is_left as usize;
    }
    left
}

/// Split 3 or 4 lights exactly: the cheapest of all their `2^(n−1) − 1` bipartitions.
fn exact_split<const O: bool>(ctx: &Ctx, prims: &mut [Prim], agg: &Agg) -> (usize, Agg, Agg) {
    let n = prims.len();
    debug_assert!((3..=4).contains(&n));
    let by_count = agg.lum <= 0.0 || !agg.lum.is_finite();
    // Bit i − 1 of a mask set: light i goes left, with light 0.
    let goes_left = |mask: u32, i: usize| i == 0 || (mask >> (i - 1)) & 1 == 1;
    let mut best = (f32::INFINITY, 0, Agg::EMPTY, Agg::EMPTY);
    for mask in 0..(1u32 << (n - 1)) - 1 {
        let (mut left, mut right) = (Agg::EMPTY, Agg::EMPTY);
        for (i, q) in prims.iter().enumerate() {
            if goes_left(mask, i) {
                left.add::<O>(q);
            } else {
                right.add::<O>(q);
            }
        }
        let cost = left.cost::<O>(by_count, ctx.c2) + right.cost::<O>(by_count, ctx.c2);
        if mask == 0 || cost < best.0 {
            best = (cost, mask, left, right);
        }
    }
    let (_, mask, left, right) = best;
    let mut sorted = [prims[0]; 4];
    let order = (0..n)
        .filter(|&i| goes_left(mask, i))
        .chain((0..n).filter(|&i| !goes_left(mask, i)));
    for (k, i) in order.enumerate() {
        sorted[k] = prims[i];
    }
    prims.copy_from_slice(&sorted[..n]);
    (left.count as usize, left, right)
}

/// Split at the object median of the widest axis, or at the middle when all lights coincide.
fn median_split<const O: bool>(prims: &mut [Prim], agg: &Agg, c: f32) -> (usize, Agg, Agg) {
    let mid = prims.len() / 2;
    let pe = agg.pmax - agg.pmin;
    let ne = if O { (agg.nmax - agg.nmin) * c } else { Vec3A::ZERO };
    let extents = [pe.x, pe.y, pe.z, ne.x, ne.y, ne.z];
    let mut axis = None;
    for (a, &e) in extents.iter().enumerate() {
        if e > 0.0 && axis.is_none_or(|b: usize| e > extents[b]) {
            axis = Some(a);
        }
    }
    if let Some(a) = axis {
        let key = |q: &Prim| if a < 3 { q.pw[a] } else { q.nw[a - 3] };
        prims.select_nth_unstable_by(mid, |x, y| key(x).total_cmp(&key(y)));
    }
    let left = Agg::of_prims::<O>(&prims[..mid]);
    let right = Agg::of_prims::<O>(&prims[mid..]);
    (mid, left, right)
}

/// Build the subtree over `prims` (whose bounds are `agg`) into `nodes`
/// (exactly `2·len − 1` of them), whose first node has global index `base`.
fn build_rec<const O: bool>(
    ctx: &Ctx,
    nodes: &mut [LightNode],
    base: u32,
    prims: &mut [Prim],
    agg: Agg,
    depth: u32,
    scratch: &mut Scratch,
) {
    let n = prims.len();
    debug_assert_eq!(nodes.len(), 2 * n - 1);
    if n == 1 {
        nodes[0] = ctx.leaf(&prims[0]);
        return;
    }

    // Choose the split.
    let (mid, left, right) = if n == 2 {
        (1, Agg::of_prims::<O>(&prims[..1]), Agg::of_prims::<O>(&prims[1..]))
    } else if n <= 4 {
        exact_split::<O>(ctx, prims, &agg)
    } else if depth >= MAX_BINNED_DEPTH {
        median_split::<O>(prims, &agg, ctx.c2.sqrt())
    } else {
        match choose_split::<O>(ctx, prims, &agg, scratch) {
            Some(plane) => {
                let mid = partition(prims, &plane, ctx.bins.min(n));
                debug_assert_eq!(mid as u32, plane.left.count);
                (mid, plane.left, plane.right)
            }
            None => median_split::<O>(prims, &agg, ctx.c2.sqrt()),
        }
    };

    // Build both children: the left one right after this node, the right one after the left subtree.
    let (head, rest) = nodes.split_at_mut(1);
    let (left_nodes, right_nodes) = rest.split_at_mut(2 * mid - 1);
    let (left_prims, right_prims) = prims.split_at_mut(mid);
    let right_index = base + 2 * mid as u32;
    if n >= PARALLEL_MIN {
        rayon::join(
            || build_rec::<O>(ctx, left_nodes, base + 1, left_prims, left, depth + 1, scratch),
            || {
                build_rec::<O>(
                    ctx,
                    right_nodes,
                    right_index,
                    right_prims,
                    right,
                    depth + 1,
                    &mut Scratch::new(),
                )
            },
        );
    } else {
        build_rec::<O>(ctx, left_nodes, base + 1, left_prims, left, depth + 1, scratch);
        build_rec::<O>(ctx, right_nodes, right_index, right_prims, right, depth + 1, scratch);
    }
    head[0] = ctx.inner(&left_nodes[0], &right_nodes[0], base, right_index);
}

#[cfg(test)]
pub(super) mod tests {
    use super::*;
    use crate::math::{sample_uniform_sphere, Vec2};

    /// Fixed-seed random lights of `kind`: half uniform in a box, a quarter in
    /// tight clusters (oriented: with similar normals), some exact duplicates
    /// of earlier lights and some with zero intensity.
    pub(in crate::light_tree) fn random_lights(n: usize, kind: LightKind, seed: u64) -> Vec<Light> {
        let mut rng = Rng::new(seed, 77, n as u64);
        let mut u = move || rng.next_f32();
        let centres: Vec<(Vec3, Vec3)> = (0..8)
            .map(|_| {
                let c = Vec3::new(u(), u(), u()) * 20.0 - 10.0;
                (c, sample_uniform_sphere(Vec2::new(u(), u())))
            })
            .collect();
        let mut lights: Vec<Light> = Vec::with_capacity(n);
        for i in 0..n {
            let r = u();
            if r < 0.1 && i > 0 {
                // An exact duplicate (same position, for oriented lights half of the time the same normal).
                let j = ((u() * i as f32) as usize).min(i - 1);
                let mut l = lights[j];
                if kind == LightKind::Oriented && u() < 0.5 {
                    l.normal = sample_uniform_sphere(Vec2::new(u(), u()));
                }
                lights.push(l);
                continue;
            }
            let (mut p, mut nrm) = if r < 0.35 {
                let (c, d) = centres[((u() * 8.0) as usize).min(7)];
                let jitter = Vec3::new(u(), u(), u()) - 0.5;
                let nd = (d + 0.2 * (Vec3::new(u(), u(), u()) - 0.5)).normalize();
                (c + 0.05 * jitter, nd)
            } else {
                (
                    Vec3::new(u(), u(), u()) * 20.0 - 10.0,
                    sample_uniform_sphere(Vec2::new(u(), u())),
                )
            };
            if kind == LightKind::Directional {
                p = p.normalize_or(Vec3::Z);
                nrm = Vec3::Z;
            }
            let intensity = if u() < 0.05 {
                Vec3::ZERO
            } else {
                Vec3::new(u(), u(), u()) * 10.0
            };
            lights.push(match kind {
                LightKind::Omni => Light::omni(p, intensity),
                LightKind::Oriented => Light::oriented(p, nrm, intensity, u() < 0.5),
                LightKind::Directional => Light::directional(p, intensity),
            });
        }
        lights
    }

    /// The clustering metric `I · (α² + c² (1 − cos β)²)` of a node, with `c²` given
    /// (pass 0 for omni and directional lights).
    fn node_metric(node: &LightNode, c2: f32) -> f32 {
        let alpha2 = node.bounds.extent().length_squared();
        let t = 1.0 - node.cone.cos_half.clamp(-1.0, 1.0);
        luminance(node.intensity).max(0.0) * (alpha2 + c2 * t * t)
    }

    fn c2_of(lights: &[Light], kind: LightKind) -> f32 {
        if kind != LightKind::Oriented {
            return 0.0;
        }
        let b = lights.iter().fold(Aabb::EMPTY, |b, l| b.grow(l.position));
        b.diagonal().powi(2)
    }

    fn total_metric(tree: &LightTree, c2: f32) -> f64 {
        tree.nodes
            .iter()
            .filter(|n| !n.is_leaf())
            .map(|n| node_metric(n, c2) as f64)
            .sum()
    }

    fn depth(tree: &LightTree, i: usize) -> usize {
        let n = &tree.nodes[i];
        if n.is_leaf() {
            1
        } else {
            1 + depth(tree, i + 1).max(depth(tree, n.right as usize))
        }
    }

    /// Every field's bits, so equality means bit-identical.
    fn bits(tree: &LightTree) -> Vec<u32> {
        let mut out = Vec::with_capacity(tree.nodes.len() * 16);
        for n in &tree.nodes {
            let b = n.bounds;
            for v in [b.min, b.max, n.cone.axis, n.intensity] {
                out.extend(v.to_array().map(f32::to_bits));
            }
            out.extend([n.cone.cos_half.to_bits(), n.representative.0, n.right, n.count]);
        }
        out
    }

    #[test]
    fn empty_input_gives_empty_tree() {
        for kind in LightKind::ALL {
            let tree = LightTree::build(&[], kind, &TreeParams::default());
            assert!(tree.nodes.is_empty() && tree.root().is_none());
            tree.validate(&[], kind).unwrap();
        }
    }

    #[test]
    fn validate_passes_for_every_kind_and_size() {
        for kind in LightKind::ALL {
            for (k, n) in [1usize, 2, 3, 17, 1000, 100_000].into_iter().enumerate() {
                let lights = random_lights(n, kind, 10 + k as u64);
                let tree = LightTree::build(&lights, kind, &TreeParams::default());
                assert_eq!(tree.nodes.len(), 2 * n - 1);
                if let Err(e) = tree.validate(&lights, kind) {
                    panic!("{kind:?}, {n} lights: {e}");
                }
                let total: Vec3 = lights.iter().map(|l| l.intensity).sum();
                let root = tree.nodes[0].intensity;
                assert!(
                    (root - total).abs().max_element() <= 1e-4 * total.max_element(),
                    "{root} vs {total}"
                );
                // A metric-driven tree over random lights is far from a chain.
                assert!(
                    depth(&tree, 0) <= 4 * (n as f32).log2().ceil() as usize + 2,
                    "{kind:?} {n}: too deep"
                );
            }
        }
    }

    #[test]
    fn other_bin_counts_give_valid_trees() {
        for kind in LightKind::ALL {
            let lights = random_lights(5000, kind, 3);
            for bins in [0, 2, 5, 64, 1000] {
                let tree = LightTree::build(&lights, kind, &TreeParams { bins, seed: 1 });
                tree.validate(&lights, kind)
                    .unwrap_or_else(|e| panic!("{kind:?} bins {bins}: {e}"));
            }
        }
    }

    #[test]
    fn degenerate_inputs_give_valid_shallow_trees() {
        // All lights identical, and positions growing geometrically (a chain for a naive splitter).
        let same = vec![Light::oriented(Vec3::ONE, Vec3::Y, Vec3::ONE, false); 5000];
        let chain: Vec<Light> = (0..300)
            .map(|i| Light::omni(Vec3::new(1.3f32.powi(i), 0.0, 0.0), Vec3::ONE))
            .collect();
        let zero: Vec<Light> = random_lights(3000, LightKind::Omni, 5)
            .into_iter()
            .map(|l| Light {
                intensity: Vec3::ZERO,
                ..l
            })
            .collect();
        for (lights, kind) in [
            (&same, LightKind::Oriented),
            (&chain, LightKind::Omni),
            (&zero, LightKind::Omni),
        ] {
            let tree = LightTree::build(lights, kind, &TreeParams::default());
            tree.validate(lights, kind).unwrap();
            let d = depth(&tree, 0);
            assert!(
                d <= MAX_BINNED_DEPTH as usize + 2 + (lights.len() as f32).log2().ceil() as usize,
                "depth {d}"
            );
        }
        // Identical lights are split in the middle: a balanced tree.
        let tree = LightTree::build(&same, LightKind::Oriented, &TreeParams::default());
        assert_eq!(depth(&tree, 0), 14);
    }

    #[test]
    fn build_is_identical_for_any_thread_count() {
        let one = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
        let two = rayon::ThreadPoolBuilder::new().num_threads(2).build().unwrap();
        for kind in LightKind::ALL {
            let lights = random_lights(60_000, kind, 21);
            let params = TreeParams { bins: 12, seed: 9 };
            let a = one.install(|| LightTree::build(&lights, kind, &params));
            let b = two.install(|| LightTree::build(&lights, kind, &params));
            assert!(bits(&a) == bits(&b), "{kind:?}: trees differ between 1 and 2 threads");
        }
    }

    #[test]
    fn seed_changes_only_representatives() {
        let lights = random_lights(2000, LightKind::Oriented, 4);
        let a = LightTree::build(
            &lights,
            LightKind::Oriented,
            &TreeParams {
                seed: 1,
                ..Default::default()
            },
        );
        let b = LightTree::build(
            &lights,
            LightKind::Oriented,
            &TreeParams {
                seed: 2,
                ..Default::default()
            },
        );
        let again = LightTree::build(
            &lights,
            LightKind::Oriented,
            &TreeParams {
                seed: 1,
                ..Default::default()
            },
        );
        assert!(bits(&a) == bits(&again));
        let differ = a
            .nodes
            .iter()
            .zip(&b.nodes)
            .filter(|(x, y)| x.representative != y.representative)
            .count();
        assert!(differ > 100, "only {differ} representatives differ");
        for (x, y) in a.nodes.iter().zip(&b.nodes) {
            assert_eq!(
                (x.bounds, x.cone, x.right, x.count),
                (y.bounds, y.cone, y.right, y.count)
            );
        }
    }

    #[test]
    fn representative_is_chosen_in_proportion_to_intensity() {
        // Root of {I = 1, I = 3}: the brighter light represents it 3/4 of the time;
        // of three dark lights, each 1/3 of the time.
        let pair = [
            Light::omni(Vec3::ZERO, Vec3::ONE),
            Light::omni(Vec3::X, Vec3::splat(3.0)),
        ];
        let dark = [
            Light::omni(Vec3::ZERO, Vec3::ZERO),
            Light::omni(Vec3::X, Vec3::ZERO),
            Light::omni(Vec3::Y, Vec3::ZERO),
        ];
        let trials = 20_000;
        let mut bright = 0;
        let mut dark_counts = [0usize; 3];
        for seed in 0..trials {
            let params = TreeParams {
                seed,
                ..Default::default()
            };
            bright += (LightTree::build(&pair, LightKind::Omni, &params).nodes[0]
                .representative
                .0
                == 1) as usize;
            dark_counts[LightTree::build(&dark, LightKind::Omni, &params).nodes[0]
                .representative
                .0 as usize] += 1;
        }
        // 5 standard deviations.
        let f = bright as f64 / trials as f64;
        assert!(
            (f - 0.75).abs() < 5.0 * (0.75f64 * 0.25 / trials as f64).sqrt(),
            "bright light chosen {f}"
        );
        for c in dark_counts {
            let f = c as f64 / trials as f64;
            assert!(
                (f - 1.0 / 3.0).abs() < 5.0 * (2.0f64 / 9.0 / trials as f64).sqrt(),
                "dark light chosen {f}"
            );
        }
    }

    /// A reference tree built with the same node rules: random balanced splits,
    /// or (`spatial`) object-median splits on the widest axis of the positions.
    fn reference_tree(lights: &[Light], kind: LightKind, spatial: bool) -> LightTree {
        let ctx = Ctx {
            oriented: kind == LightKind::Oriented,
            c2: c2_of(lights, kind),
            bins: 16,
            seed: 1,
            stream: TREE_STREAM,
        };
        fn rec(
            ctx: &Ctx,
            lights: &[Light],
            nodes: &mut [LightNode],
            base: u32,
            ids: &mut [u32],
            rng: &mut Rng,
            spatial: bool,
        ) {
            if ids.len() == 1 {
                nodes[0] = ctx.leaf(&Prim::new(&lights[ids[0] as usize], ids[0], ctx.oriented));
                return;
            }
            let mid = ids.len() / 2;
            if spatial {
                let pos = |i: &u32| lights[*i as usize].position;
                let b = ids.iter().fold(Aabb::EMPTY, |b, i| b.grow(pos(i)));
                let e = b.extent();
                let axis = if e.x >= e.y && e.x >= e.z {
                    0
                } else if e.y >= e.z {
                    1
                } else {
                    2
                };
                ids.select_nth_unstable_by(mid, |x, y| pos(x)[axis].total_cmp(&pos(y)[axis]));
            } else {
                for i in (1..ids.len()).rev() {
                    ids.swap(i, rng.next_u32() as usize % (i + 1));
                }
            }
            let (head, rest) = nodes.split_at_mut(1);
            let (l, r) = rest.split_at_mut(2 * mid - 1);
            let (li, ri) = ids.split_at_mut(mid);
            rec(ctx, lights, l, base + 1, li, rng, spatial);
            rec(ctx, lights, r, base + 2 * mid as u32, ri, rng, spatial);
            head[0] = ctx.inner(&l[0], &r[0], base, base + 2 * mid as u32);
        }
        let mut nodes = Vec::new();
        nodes.par_extend((0..2 * lights.len() - 1).into_par_iter().map(|_| PLACEHOLDER));
        let mut ids: Vec<u32> = (0..lights.len() as u32).collect();
        rec(&ctx, lights, &mut nodes, 0, &mut ids, &mut Rng::new(5, 5, 5), spatial);
        LightTree { nodes }
    }

    #[test]
    fn metric_is_much_smaller_than_for_random_splits() {
        for kind in LightKind::ALL {
            let lights = random_lights(20_000, kind, 8);
            let built = LightTree::build(&lights, kind, &TreeParams::default());
            let random = reference_tree(&lights, kind, false);
            let median = reference_tree(&lights, kind, true);
            random.validate(&lights, kind).unwrap();
            median.validate(&lights, kind).unwrap();
            let c2 = c2_of(&lights, kind);
            let (mb, mr, mm) = (
                total_metric(&built, c2),
                total_metric(&random, c2),
                total_metric(&median, c2),
            );
            println!("{kind:?}: metric {mb:e}, random splits {mr:e}, spatial medians {mm:e}");
            assert!(mb < 0.5 * mr, "{kind:?}: metric {mb:e} vs {mr:e} for random splits");
            assert!(mb < mm, "{kind:?}: metric {mb:e} vs {mm:e} for spatial medians");
        }
    }

    #[test]
    fn oriented_split_separates_normals() {
        // Lights at one point, half facing +z and half -z: the root's children
        // must each face one way (tight cones), which only the normal axes can find.
        let lights: Vec<Light> = (0..64)
            .map(|i| {
                Light::oriented(
                    Vec3::ZERO,
                    if i % 2 == 0 { Vec3::Z } else { -Vec3::Z },
                    Vec3::ONE,
                    false,
                )
            })
            .collect();
        let tree = LightTree::build(&lights, LightKind::Oriented, &TreeParams::default());
        tree.validate(&lights, LightKind::Oriented).unwrap();
        let (l, r) = tree.children(tree.root().unwrap());
        for c in [l, r] {
            assert!(tree.node(c).cone.cos_half > 0.999, "{:?}", tree.node(c).cone);
        }
    }
}
