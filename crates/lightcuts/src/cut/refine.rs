//! Cut refinement (algorithms.md §3–4). A cut is a set of (gather node, light
//! node) pairs covering every (gather point, light) pair exactly once; it
//! starts from (gather root, each light tree's root). Repeatedly the pair of
//! largest error bound (to within a factor of two: a bucket queue by the
//! bound's float exponent, [`RefineOrder::Buckets`]; exactly, off a
//! max-heap, with [`RefineOrder::Heap`]) is taken and one of its nodes is
//! replaced by its two children — the gather node when it is the larger box
//! (and not a leaf), else the light node — until every bound is at most
//! `ε ×` the current total estimate or the cut holds `max_cut` pairs.
//! (The bucket queue: Cornell box MDLC 512² refinement 1.00–1.01× the
//! heap's, the Country Kitchen's 1.026×, cuts 0.1% larger; threshold
//! worklists without order, first or last in first out, refined 2.5% and
//! 9.5% more pairs on the Cornell box, as the total has not settled when
//! they refine, and were dropped; docs/performance-history.md, twelfth pass.)
//!
//! A pair's estimate is `S_G · I_L ⊙ (M·G·V)(g_rep, l_rep)`; one child keeps
//! its parent's representatives, so a refinement step costs one new shadow
//! ray. Pairs of two leaves are exact and never refined. With a gather tree of
//! a single point this is exactly Lightcuts (Walter et al. 2005).
//!
//! Wide steps: a pair whose bound is more than [`WIDE_FACTOR`] × the
//! threshold, refined on its light side, goes straight to its light node's
//! up to four grandchildren (two binary levels, as a step of a 4-wide light
//! tree), one of which keeps the representative (three new shadow rays at
//! most); the four are bounded at once in one SSE pass
//! ([`super::wide_bound`]). Near the threshold steps stay binary, and so do
//! pairs the SSE pass does not cover (directional lights; glossy or
//! microfacet gather clusters).
//!
//! Member bounds (`CutParams::members`, for the trees of
//! [`CutContext::bound_members_from`]; Precomputed MDLC's dynamic
//! refinement): a pair whose cluster bound is above the threshold is bounded
//! again by the sum of its lights' own bounds against the gather root
//! ([`super::bound::point_bounds`], made per cut in chunks of lights as
//! pairs first need them, eight at a time). For a few lights spread over a
//! room a cluster's box spans metres and its bound is many times this sum.
//! Such a bound is a weighted mean of its members', not a maximum, so the
//! children of such a pair do not inherit it (a subset's mean can be
//! larger): they inherit only the pair's cluster bound (`Entry::imax`), and
//! are bounded member by member again when they come off the heap. Only
//! trees of at most [`MEMBER_TREE_MAX`] lights, and clusters wide as seen
//! from the gather root, are bounded so.
//!
//! Gather representatives belong to the *pair*, not to the gather node: a new
//! pair draws its gather point from its gather node in proportion to strength
//! (the child that holds the parent's point keeps it). With one representative
//! per gather node, every light cluster of a pixel would be judged from the
//! same gather point, so their errors — mostly visibility, which no bound sees
//! — would all have the same sign: a pixel straddling a shadow edge came out
//! as its representative's side of the edge (up to 2× off at 2 samples per
//! pixel). Drawing per pair keeps each estimate unbiased and lets the errors
//! of a cut's pairs cancel, as they do in lightcuts. The draws of one cut use
//! a golden-ratio sequence `u_k = frac(u_0 + k·0.618…)` (random `u_0`), so
//! the pairs of a cut use the gather points evenly (stratified), not iid.
//!
//! | parameter | meaning | default |
//! |---|---|---|
//! | `error` | relative threshold ε (Weber's law) | 0.02 |
//! | `max_cut` | largest cut, in pairs | 1000 |
//! | `order` | how the next pair is picked ([`RefineOrder`]) | `Buckets` |

use super::bound::bound_pair;
use super::bound::CosFrame;
use super::bound::{gather_sphere, point_bound_value};
use super::wide_bound::{bound_pair4, wide_applies};
use super::wide_bound::{point_bounds8, PointLanes};
pub use crate::accel::segment_meets_box;
use crate::accel::{Accel, PartialShadow, Segment};
use crate::gather::tree::GatherTree;
use crate::gather::GatherPoint;
use crate::light_tree::{LightTree, LightTrees, NodeId};
use crate::lights::{Light, LightKind, LightSet};
use crate::math::{luminance, slab_along, slab_union, Aabb, Cone, Rng, Vec3};
use crate::shade::{eval_mg, shadow_segment};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::sync::Mutex;

/// Cut settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct CutParams {
    /// Relative error threshold ε. Default 0.02.
    pub error: f32,
    /// Maximum cut size in pairs. Default 1000.
    pub max_cut: u32,
    /// Refine a light node of a pair whose bound is well above the
    /// threshold ([`WIDE_FACTOR`]) two levels at a time, to its up to four
    /// grandchildren bounded in one SIMD pass, as a 4-wide light tree would
    /// (`Refiner::refine_light_wide`); false: always one level (the binary
    /// tree). Default true.
    #[serde(default = "yes")]
    pub wide: bool,
    /// Bound small clusters of the nodes from [`CutContext::members_from`]
    /// on member by member ([`CutContext::bound_members_from`]) where their
    /// cluster bound is above the threshold. Default false (and nothing to
    /// do while the context names no such nodes).
    #[serde(default)]
    pub members: bool,
    /// How the loop picks the next pair to refine ([`RefineOrder`]).
    #[serde(default)]
    pub order: RefineOrder,
}

fn yes() -> bool {
    true
}

/// How a refinement picks the pairs it refines. Every order stops at the
/// same criterion: no pair of the cut has a bound above the threshold
/// `ε × total` of the final total (or the cut reached `max_cut`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub enum RefineOrder {
    /// The pair of largest bound first, off a 4-ary max-heap (`MaxHeap`).
    Heap,
    /// A bucket queue in place of the heap: pairs kept in buckets of bounds
    /// within a factor of two (by the bound's float exponent), the next pair
    /// taken off the highest bucket that is not empty (last in first out
    /// within it), found from a bit mask of the buckets in use; the largest
    /// bound first to within a factor of two, each step O(1). A pair of a
    /// bucket that straddles the threshold and whose bound is at or below
    /// it is set aside, and the set-aside pairs are checked again against
    /// the current threshold once every bucket left lies below it. The default.
    #[default]
    Buckets,
}

impl Default for CutParams {
    fn default() -> Self {
        CutParams {
            error: 0.02,
            max_cut: 1000,
            wide: true,
            members: false,
            order: RefineOrder::default(),
        }
    }
}

/// A light-tree node as refinement reads it, in two cache lines: the first
/// holds what a refinement step needs of a child (its representative light's
/// position, normal, spot cone and VPL flag, so that evaluating it loads
/// nothing else; its summed intensity; its right child; its clamp), the
/// second what bounding it needs (box, normal cone and the frame about the
/// cone's axis).
#[repr(C, align(64))]
#[derive(Clone, Copy, Debug)]
pub struct CutNode {
    /// The representative's position (directional: its direction).
    pub position: Vec3,
    /// The representative's normal (spot axis).
    pub normal: Vec3,
    /// Sum of the members' intensities.
    pub intensity: Vec3,
    /// The representative's spot cone ([`Light::cos_outer`]).
    pub cos_outer: f32,
    /// [`Light::cos_inner`].
    pub cos_inner: f32,
    /// Right child (`u32::MAX` for a leaf); the left child is the next node.
    pub right: u32,
    /// The representative's index.
    pub rep: u32,
    /// True if the representative is a VPL.
    pub is_vpl: bool,
    /// True if every light below is a VPL of an oriented tree: the node is
    /// bounded with the VPL clamp ([`CutNode::clamp2`]).
    pub clamped: bool,
    /// Number of lights below (1 for a leaf), saturated at 255; the subtree
    /// is the `2·count − 1` nodes from this one on (depth-first layout).
    pub count: u8,
    /// Box of the members' positions (directional: of their directions).
    pub bounds: Aabb,
    /// Cosine of the half-angle of the members' normal cone.
    pub cos_half: f32,
    /// The frame about the normal cone's axis ([`CosFrame::pack`]).
    pub frame: [f32; 9],
    /// Slab of the members' positions along the normal cone's axis `b`:
    /// `slab[0] ≤ b·y ≤ slab[1]` for every member `y` ([`crate::math::slab_along`]).
    pub slab: [f32; 2],
}

const _: () = assert!(std::mem::size_of::<CutNode>() == 128);

impl CutNode {
    /// True for a single light.
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.right == u32::MAX
    }
    /// Squared clamp distance for bounding the node: the VPL clamp `clamp2`
    /// if every light below is a VPL ([`CutNode::clamped`]), else 0.
    #[inline(always)]
    pub fn clamp2(&self, clamp2: f32) -> f32 {
        if self.clamped {
            clamp2
        } else {
            0.0
        }
    }
    /// The representative light, for evaluating `M·G` and the shadow ray;
    /// its intensity is not kept (zero): estimates scale by the node's.
    #[inline(always)]
    pub fn light(&self) -> Light {
        Light {
            position: self.position,
            normal: self.normal,
            intensity: Vec3::ZERO,
            cos_outer: self.cos_outer,
            cos_inner: self.cos_inner,
            is_vpl: self.is_vpl,
        }
    }
}

/// The lights and trees a cut is refined over, with per-node clamp data.
pub struct CutContext<'a> {
    /// Ray queries.
    pub accel: &'a Accel,
    /// The lights.
    pub lights: &'a LightSet,
    /// Their trees.
    pub trees: &'a LightTrees,
    /// Squared VPL clamp distance.
    pub clamp2: f32,
    /// Per light kind (in [`LightKind::ALL`] order), the nodes of its tree as
    /// refinement reads them (same indices as the tree's).
    pub nodes: std::borrow::Cow<'a, [Vec<CutNode>; 3]>,
    /// When set, every shadow segment traced is also appended here (for benchmarks).
    pub record: Option<&'a Mutex<Vec<Segment>>>,
    /// Per light kind (in [`LightKind::ALL`] order), the roots a cut starts
    /// from: each tree's root, or several for concatenated trees
    /// ([`LightTrees::concat`]).
    pub roots: std::borrow::Cow<'a, [Vec<NodeId>; 3]>,
    /// Boxes whose content is unknown (precomputation's sockets): a shadow ray
    /// that is not occluded but crosses one has [`PairVisibility::Unknown`]
    /// visibility; its estimate counts it as visible. Empty: every unoccluded
    /// ray is visible.
    pub unknown_boxes: Vec<Aabb>,
    /// When set, shadow rays ask this instead of `accel` (the static part of
    /// a scene with sockets and one socket's content: see
    /// [`CutContext::with_partial_shadow`]).
    pub shadow: Option<&'a PartialShadow>,
    /// Per light kind, the first node of the trees whose small clusters are
    /// bounded member by member ([`CutContext::bound_members_from`]);
    /// `u32::MAX` (the default): none.
    pub members_from: [u32; 3],
    /// The leaves of those nodes in structure-of-arrays form, per kind.
    pub member_leaves: [MemberLeaves; 3],
}

/// The lights (leaves) of a tree's nodes from [`CutContext::members_from`]
/// on, in leaf order (depth-first, so a subtree's leaves are contiguous), in
/// structure-of-arrays form for [`point_bounds8`]: what bounding a cluster
/// member by member reads.
#[derive(Clone, Debug, Default)]
pub struct MemberLeaves {
    /// Per node from `members_from` on: its first leaf (in leaf order).
    first: Vec<u32>,
    /// Per leaf: its node.
    node: Vec<u32>,
    /// Per node from `members_from` on: in a tree (one of the context's
    /// roots) of at most [`MEMBER_TREE_MAX`] lights.
    eligible: Vec<bool>,
    /// Positions by axis, padded by 7 (eight can be read from any leaf).
    p: [Vec<f32>; 3],
    /// Normals by axis, padded by 7.
    n: [Vec<f32>; 3],
    /// Squared clamp distances (0: not a VPL), padded by 7.
    clamp2: Vec<f32>,
    /// `|I|` per leaf.
    intensity: Vec<Vec3>,
}

/// `|I_l| ⊙ bound(G₀, l)` of the member leaves ([`MemberLeaves`]) against
/// the gather root `G₀`, made chunk by chunk as the current refinement
/// needs them.
#[derive(Clone, Debug, Default)]
struct MemberValues {
    /// Per chunk of [`MEMBER_CHUNK`] leaves, the refinement that made its values.
    stamps: Vec<u64>,
    /// The values in leaf order (infinite for a light with no bound).
    vals: Vec<Vec3>,
}

/// Member bounds apply to the trees of at most this many lights: a cut
/// bounds every light of the clusters it sums once (a few nanoseconds each),
/// which pays for a sparse tree of a few hundred lights and not for a dense
/// one (the kitchen's lamp: 2,401 lights of its own, whose member bounds made
/// the dynamic refinement 1.35× slower).
pub const MEMBER_TREE_MAX: usize = 1024;

/// A light cluster is bounded member by member only if its box's diagonal
/// is more than this times its distance from the gather root's box.
const MEMBER_SPREAD: f32 = 0.5;

/// Leaves whose member values are made together (when a pair first needs one of them).
const MEMBER_CHUNK: usize = 16;

impl MemberLeaves {
    fn new(nodes: &[CutNode], from: usize, clamp2: f32) -> Self {
        let mut m = MemberLeaves::default();
        for (i, c) in nodes.iter().enumerate().skip(from) {
            m.first.push(m.node.len() as u32);
            m.eligible.push(false);
            if c.is_leaf() {
                m.node.push(i as u32);
                for k in 0..3 {
                    m.p[k].push(c.position[k]);
                    m.n[k].push(c.normal[k]);
                }
                m.clamp2.push(c.clamp2(clamp2));
                m.intensity.push(c.intensity.abs());
            }
        }
        for _ in 0..7 {
            for k in 0..3 {
                m.p[k].push(0.0);
                m.n[k].push(0.0);
            }
            m.clamp2.push(0.0);
        }
        m
    }

    fn lanes(&self) -> PointLanes<'_> {
        PointLanes {
            p: [&self.p[0], &self.p[1], &self.p[2]],
            n: [&self.n[0], &self.n[1], &self.n[2]],
            clamp2: &self.clamp2,
        }
    }
}

/// What a pair's representative shadow ray found.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum PairVisibility {
    /// Unoccluded (or not traced: the pair's `M·G` is zero).
    #[default]
    Visible,
    /// Blocked.
    Occluded,
    /// Not blocked by what the accelerator holds, but the segment crosses one
    /// of [`CutContext::unknown_boxes`].
    Unknown,
}

/// One pair of a finished cut ([`CutScratch::live_pairs`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CutPair {
    /// Light kind (which tree).
    pub kind: LightKind,
    /// Light-tree node.
    pub light: u32,
    /// Gather-tree node.
    pub gather: u32,
    /// The pair's gather representative (index into `GatherTree::points`).
    pub grep: u32,
    /// What its shadow ray found.
    pub visibility: PairVisibility,
    /// Its estimate `S_G · I_L ⊙ M·G·V` (an `Unknown` pair counted as visible).
    pub estimate: Vec3,
}

impl<'a> CutContext<'a> {
    /// Set up refinement over `trees` (computes the per-node clamp data).
    pub fn new(accel: &'a Accel, lights: &'a LightSet, trees: &'a LightTrees) -> Self {
        let clamp2 = lights.clamp_distance * lights.clamp_distance;
        let nodes = LightKind::ALL.map(|kind| {
            let (tree, ls) = (trees.get(kind), lights.of(kind));
            // Which nodes have only VPLs below (children follow their parent).
            let mut all_vpl = vec![false; tree.nodes.len()];
            for i in (0..tree.nodes.len()).rev() {
                let n = &tree.nodes[i];
                all_vpl[i] = if n.is_leaf() {
                    ls[n.representative.0 as usize].is_vpl
                } else {
                    all_vpl[i + 1] && all_vpl[n.right as usize]
                };
            }
            // Slabs along each node's cone axis, children before parents.
            let mut slab = vec![[0.0f32; 2]; tree.nodes.len()];
            for i in (0..tree.nodes.len()).rev() {
                let n = &tree.nodes[i];
                let b = n.cone.axis;
                slab[i] = if n.is_leaf() {
                    [b.dot(ls[n.representative.0 as usize].position); 2]
                } else {
                    let (l, r) = (&tree.nodes[i + 1], &tree.nodes[n.right as usize]);
                    slab_union(
                        slab_along(b, l.cone.axis, slab[i + 1], &l.bounds),
                        slab_along(b, r.cone.axis, slab[n.right as usize], &r.bounds),
                    )
                };
            }
            // One node per light and inner node (42 k for the built-in box's
            // 21 k lights): built in parallel, as a render starts with this.
            tree.nodes
                .par_iter()
                .zip(&all_vpl)
                .zip(&slab)
                .with_min_len(4096)
                .map(|((n, &v), &slab)| {
                    let l = &ls[n.representative.0 as usize];
                    CutNode {
                        position: l.position,
                        normal: l.normal,
                        intensity: n.intensity,
                        cos_outer: l.cos_outer,
                        cos_inner: l.cos_inner,
                        right: n.right,
                        rep: n.representative.0,
                        is_vpl: l.is_vpl,
                        clamped: v && kind == LightKind::Oriented,
                        count: n.count.min(255) as u8,
                        bounds: n.bounds,
                        cos_half: n.cone.cos_half,
                        frame: CosFrame::new(n.cone.axis).pack(),
                        slab,
                    }
                })
                .collect()
        });
        let roots = LightKind::ALL.map(|k| trees.get(k).root().into_iter().collect());
        CutContext {
            accel,
            lights,
            trees,
            clamp2,
            nodes: std::borrow::Cow::Owned(nodes),
            record: None,
            roots: std::borrow::Cow::Owned(roots),
            unknown_boxes: Vec::new(),
            shadow: None,
            members_from: [u32::MAX; 3],
            member_leaves: Default::default(),
        }
    }

    /// `M·G` (clamped) of light `index` of `kind` at gather point `gp`, and
    /// the shadow segment of the pair.
    #[inline]
    pub fn eval_pair(&self, kind: LightKind, gp: &GatherPoint, index: u32) -> (Vec3, Segment) {
        let light = &self.lights.of(kind)[index as usize];
        let (mg, _) = eval_mg(gp.position, gp.ns, gp.wo, &gp.bsdf, light, kind, self.clamp2);
        (mg, shadow_segment(gp.position, gp.ng, light, kind))
    }

    /// The shadow segment of light `index` of `kind` at gather point `gp`
    /// ([`CutContext::eval_pair`]'s, without the `M·G`).
    #[inline]
    pub fn pair_segment(&self, kind: LightKind, gp: &GatherPoint, index: u32) -> Segment {
        shadow_segment(gp.position, gp.ng, &self.lights.of(kind)[index as usize], kind)
    }

    /// `M·G` of light `index` of `kind` at gather point `gp`, clamped and
    /// unclamped, and the pair's shadow segment — `None` when `M·G` is zero
    /// (no ray needed).
    #[inline]
    pub fn eval_at(&self, kind: LightKind, gp: &GatherPoint, index: u32) -> (Vec3, Vec3, Option<Segment>) {
        let light = &self.lights.of(kind)[index as usize];
        let (mg, mgu) = eval_mg(gp.position, gp.ns, gp.wo, &gp.bsdf, light, kind, self.clamp2);
        let seg = (mg != Vec3::ZERO).then(|| shadow_segment(gp.position, gp.ng, light, kind));
        (mg, mgu, seg)
    }

    /// Node `id` of the tree of `kind`, as refinement reads it.
    #[inline(always)]
    pub fn node(&self, kind: LightKind, id: u32) -> &CutNode {
        &self.nodes[kind as usize][id as usize]
    }

    /// The light tree of `kind`.
    #[inline]
    pub fn light_tree(&self, kind: LightKind) -> &LightTree {
        self.trees.get(kind)
    }

    /// Make every light below node `from[k]` of each kind's tree count
    /// negatively (nodes `from[k]..` of kind `k`, a subtree of their own):
    /// their estimates are subtracted from a cut's total, and their bounds
    /// (of the magnitude, `|I|`) still decide the refinement. Precomputed
    /// MDLC takes the lights a filling removes from the static set off this way.
    pub fn subtract_from(&mut self, from: [usize; 3]) {
        for (nodes, from) in self.nodes.to_mut().iter_mut().zip(from) {
            for n in nodes.iter_mut().skip(from) {
                n.intensity = -n.intensity;
            }
        }
    }

    /// Let refinements with [`CutParams::members`] bound the pairs of the
    /// clusters of the nodes from `from` on (per kind; e.g. the nodes of
    /// concatenated trees after the first) member by member: a pair whose
    /// light node has at most [`MEMBER_BOUND_MAX`] lights and whose cluster
    /// bound is still above the threshold is bounded again by
    /// `Σ_l |I_l| ⊙ bound(G₀, l)`, the sum of its lights' own bounds, each a
    /// point against the gather root's bounding sphere
    /// ([`crate::cut::bound::point_bounds`]), and keeps the smaller of the
    /// two. For sparse trees — Precomputed MDLC's few dynamic and removed
    /// lights, spread over the whole scene — a cluster's box spans lights
    /// metres apart and its bound is many times its members' sum (on the
    /// kitchen, a pixel whose 347 dynamic and removed lights' bounds sum to
    /// 1.3× the threshold took a cut of 50 of their pairs). Each light's
    /// bound costs a few nanoseconds, once per cut, so they suit small trees
    /// only: of the trees that start at `from` (the context's roots), those
    /// of at most [`MEMBER_TREE_MAX`] lights.
    pub fn bound_members_from(&mut self, from: [usize; 3]) {
        self.members_from = from.map(|f| f.min(u32::MAX as usize) as u32);
        self.member_leaves = std::array::from_fn(|k| {
            let from = from[k].min(self.nodes[k].len());
            let mut m = MemberLeaves::new(&self.nodes[k], from, self.clamp2);
            // Only the trees (from their roots) of at most MEMBER_TREE_MAX lights.
            let tree = &self.trees.get(LightKind::ALL[k]).nodes;
            for &root in &self.roots[k] {
                let r = root.0 as usize;
                if r < from || r >= tree.len() || tree[r].count as usize > MEMBER_TREE_MAX {
                    continue;
                }
                let end = (r + 2 * tree[r].count as usize - 1).min(tree.len());
                for e in &mut m.eligible[r - from..end - from] {
                    *e = true;
                }
            }
            m
        });
    }

    /// Trace a shadow segment: true if it is blocked.
    #[inline]
    pub fn occluded(&self, seg: &Segment) -> bool {
        self.note(seg);
        match self.shadow {
            Some(s) => s.occluded(seg),
            None => self.accel.occluded_segment(seg),
        }
    }

    /// This context (the same lights, trees and node data, borrowed) with
    /// shadow rays against `shadow` alone and `unknown` as its unknown boxes,
    /// refining from `roots` (borrowed), without member bounds: a cut over the static
    /// lights that depends on the static scene and one socket's content
    /// only, the rays that cross the other sockets' boxes left
    /// [`PairVisibility::Unknown`] (Precomputed MDLC's socket pixels).
    pub fn with_partial_shadow<'b>(
        &'b self,
        shadow: Option<&'b PartialShadow>,
        unknown: Vec<Aabb>,
        roots: &'b [Vec<NodeId>; 3],
    ) -> CutContext<'b> {
        CutContext {
            accel: self.accel,
            lights: self.lights,
            trees: self.trees,
            clamp2: self.clamp2,
            nodes: std::borrow::Cow::Borrowed(&*self.nodes),
            record: self.record,
            roots: std::borrow::Cow::Borrowed(roots),
            unknown_boxes: unknown,
            shadow,
            members_from: [u32::MAX; 3],
            member_leaves: Default::default(),
        }
    }

    /// [`CutContext::occluded`] for a segment the static scene is known not
    /// to block: only socket content is asked ([`Accel::occluded_by_content`]).
    pub fn occluded_by_content(&self, seg: &Segment) -> bool {
        self.note(seg);
        self.accel.occluded_by_content(seg)
    }

    /// Add a traced segment to `record`, when one is kept.
    fn note(&self, seg: &Segment) {
        if let Some(rec) = self.record {
            if let Ok(mut v) = rec.lock() {
                v.push(*seg);
            }
        }
    }
}

/// The outcome of refining one cut.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CutResult {
    /// Estimated reflected radiance (the sum of the cut's estimates).
    pub radiance: Vec3,
    /// The same without the VPL clamp (for reporting the energy the clamp removes).
    pub radiance_unclamped: Vec3,
    /// Pairs in the final cut.
    pub cut_size: u32,
    /// Shadow rays traced.
    pub shadow_rays: u32,
}

#[derive(Clone, Copy, Debug)]
struct Entry {
    kind: LightKind,
    light: u32,
    gather: u32,
    /// The gather representative of this pair (index into the tree's points).
    grep: u32,
    /// `M·G·V` of the representatives, per unit intensity and strength.
    mgv: Vec3,
    mgv_u: Vec3,
    vis: PairVisibility,
    /// Replaced by its children (not in the final cut).
    refined: bool,
    /// True when `bmg` is this pair's own bound (made when it was first
    /// taken off the heap), false while it is still its parent's.
    bounded: bool,
    /// True once the pair was bounded member by member.
    summed: bool,
    /// The part of `bmg` that bounds `M·G` over every member (the lazy and
    /// cluster bounds, not the member-by-member one): what children inherit.
    imax: Vec3,
    /// An upper bound of `M·G` over the pair's members, per unit intensity
    /// and strength (see [`Refiner::push`]): `bmg ⊙ I_L·S_G` bounds the
    /// pair's contribution.
    bmg: Vec3,
}

/// A pair is refined two light levels at once ([`CutParams::wide`]) when
/// its bound is more than `WIDE_FACTOR ×` the threshold `ε × total`: a
/// child's bound is about half its parent's, so the children of such a pair
/// would most likely be refined in turn. Nearer the threshold a step is
/// binary, so the final cut does not pay rays for grandchildren it does not
/// need. (Always wide, factor 0: 32% more shadow rays on the Cornell box
/// and a slower render; factor 2: 7% more rays, lower errors, the fastest
/// of 0, 2, 4 and 8 by `ab`.)
pub const WIDE_FACTOR: f32 = 2.0;

/// The largest light cluster bounded member by member
/// ([`CutContext::bound_members_from`]): every cluster whose light count
/// [`CutNode::count`] knows (it saturates at 255). On the kitchen's dynamic
/// refinement (teapot + the original microwave) 32 gave 13.3 M shadow rays
/// and no gain, 254 11.3 M and 16% off the stage.
pub const MEMBER_BOUND_MAX: u32 = 254;

/// A heap key: the bound's bits (non-negative floats order as their bits) above the entry index.
#[inline]
fn key(bound: f32, idx: usize) -> u64 {
    ((bound.to_bits() as u64) << 32) | idx as u64
}

/// A key's bound and entry index ([`key`]).
#[inline(always)]
fn unkey(k: u64) -> (f32, usize) {
    (f32::from_bits((k >> 32) as u32), k as u32 as usize)
}

/// A pair taken off the heap or the buckets, once [`Refiner::settle`] has
/// seen it.
enum Taken {
    /// Its bound was its own already: refine it (bound, entry index).
    Ready(f32, usize),
    /// Bounded now (its own bound, or its member bound): it may no longer be
    /// the largest.
    Bounded(f32, usize),
    /// Bounded to nothing (zero or NaN): it leaves the queue.
    Gone,
}

/// Ask the CPU to start loading `x` into the cache.
#[inline(always)]
fn prefetch<T>(x: &T) {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: prefetching is a hint; it never faults, whatever the address.
    unsafe {
        std::arch::x86_64::_mm_prefetch(x as *const T as *const i8, std::arch::x86_64::_MM_HINT_T0)
    };
}

/// A 4-ary max-heap of keys ([`key`]): half the depth of a binary heap, and
/// a node's four children share one cache line. Keys are distinct (they hold
/// the entry index), so the order pairs come off is the same as any max-heap's.
#[derive(Default)]
struct MaxHeap {
    v: Vec<u64>,
}

impl MaxHeap {
    #[inline]
    fn clear(&mut self) {
        self.v.clear();
    }
    #[inline]
    fn peek(&self) -> Option<&u64> {
        self.v.first()
    }
    #[inline]
    fn push(&mut self, k: u64) {
        let v = &mut self.v;
        let mut i = v.len();
        v.push(k);
        while i > 0 {
            let p = (i - 1) / 4;
            if v[p] >= k {
                break;
            }
            v[i] = v[p];
            i = p;
        }
        v[i] = k;
    }
    #[inline]
    fn pop(&mut self) -> Option<u64> {
        let v = &mut self.v;
        let last = v.pop()?;
        let Some(&top) = v.first() else {
            return Some(last);
        };
        let n = v.len();
        let mut i = 0;
        loop {
            let c = 4 * i + 1;
            if c >= n {
                break;
            }
            let (mut m, mut mv) = (c, v[c]);
            if c + 3 < n {
                // A full group: the largest of four by a tournament, as selects.
                let (x1, x2, x3) = (v[c + 1], v[c + 2], v[c + 3]);
                let (i01, v01) = if x1 > mv { (c + 1, x1) } else { (c, mv) };
                let (i23, v23) = if x3 > x2 { (c + 3, x3) } else { (c + 2, x2) };
                (m, mv) = if v23 > v01 { (i23, v23) } else { (i01, v01) };
            } else {
                for (j, &x) in v.iter().enumerate().take(n).skip(c + 1) {
                    if x > mv {
                        (m, mv) = (j, x);
                    }
                }
            }
            if mv <= last {
                break;
            }
            v[i] = mv;
            i = m;
        }
        v[i] = last;
        Some(top)
    }
}

/// A bucket queue of keys ([`key`], [`RefineOrder::Buckets`]): one bucket
/// per float exponent of the bound (bounds within a factor of two), a bit
/// per bucket that holds keys.
struct Buckets {
    /// Per key pushed: the key and the slot of the next key of its bucket
    /// ([`NO_SLOT`]: none), each bucket a list from its last key pushed.
    slots: Vec<(u64, u32)>,
    /// Per bucket, its last key's slot (while its bit is set).
    head: [u32; 256],
    /// A bit per bucket that holds keys.
    bits: [u64; 4],
    /// The highest bucket that holds keys ([`NO_SLOT`]: none).
    top: u32,
}

/// No slot or bucket ([`Buckets`]).
const NO_SLOT: u32 = u32::MAX;

impl Default for Buckets {
    fn default() -> Self {
        Buckets {
            slots: Vec::new(),
            head: [NO_SLOT; 256],
            bits: [0; 4],
            top: NO_SLOT,
        }
    }
}

impl Buckets {
    /// The bucket of a key: its bound's biased exponent (bounds are positive).
    #[inline(always)]
    fn of(k: u64) -> usize {
        ((k >> 55) & 0xff) as usize
    }
    /// The smallest bound above every bound of bucket `j` (infinite for the last two).
    #[inline(always)]
    fn upper(j: usize) -> f32 {
        if j >= 254 {
            f32::INFINITY
        } else {
            f32::from_bits(((j as u32) + 1) << 23)
        }
    }
    #[inline]
    fn clear(&mut self) {
        self.slots.clear();
        self.bits = [0; 4];
        self.top = NO_SLOT;
    }
    #[inline(always)]
    fn push(&mut self, k: u64) {
        let j = Self::of(k);
        let (w, bit) = (j / 64, 1u64 << (j % 64));
        let next = if self.bits[w] & bit != 0 { self.head[j] } else { NO_SLOT };
        self.head[j] = self.slots.len() as u32;
        self.slots.push((k, next));
        self.bits[w] |= bit;
        if self.top == NO_SLOT || j as u32 > self.top {
            self.top = j as u32;
        }
    }
    /// The highest bucket that holds keys.
    #[inline(always)]
    fn top(&self) -> Option<usize> {
        (self.top != NO_SLOT).then_some(self.top as usize)
    }
    /// The key taken next from the highest bucket.
    #[inline(always)]
    fn peek(&self) -> Option<&u64> {
        self.top().map(|j| &self.slots[self.head[j] as usize].0)
    }
    /// Take the last key of bucket `j` (the highest, [`Buckets::top`]).
    #[inline(always)]
    fn pop(&mut self, j: usize) -> u64 {
        let (k, next) = self.slots[self.head[j] as usize];
        if next != NO_SLOT {
            self.head[j] = next;
        } else {
            self.bits[j / 64] &= !(1 << (j % 64));
            self.top = (0..=j / 64).rev().find(|&w| self.bits[w] != 0).map_or(NO_SLOT, |w| {
                (w * 64 + 63 - self.bits[w].leading_zeros() as usize) as u32
            });
        }
        k
    }
}

/// Stratified uniform numbers for the gather draws of one cut (a
/// golden-ratio sequence from a random start; see the module doc).
#[derive(Clone, Copy, Debug)]
pub struct GoldenSequence(f32);

impl GoldenSequence {
    /// A sequence starting at a number drawn from `rng`.
    pub fn new(rng: &mut Rng) -> Self {
        GoldenSequence(rng.next_f32())
    }
    /// The next number in [0, 1).
    #[inline]
    pub fn next_u(&mut self) -> f32 {
        // `fract` of a number in [0, 2), without the call to `truncf` that
        // `fract` is on a baseline x86-64 target; the same value.
        let x = self.0 + 0.618_034;
        self.0 = if x >= 1.0 { x - 1.0 } else { x };
        self.0
    }
}

/// A pair that starts a cut with its evaluation already done (Hybrid MDLC:
/// a regional light at the pixel's gather root, its shadow ray traced in a
/// batch): [`refine_seeded`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SeedPair {
    /// Light kind.
    pub kind: LightKind,
    /// Light-tree node.
    pub light: u32,
    /// Gather representative (index into `GatherTree::points`), drawn from the
    /// gather root with the cut's [`GoldenSequence`].
    pub grep: u32,
    /// `M·G` of the representatives, clamped and unclamped (zero if occluded).
    pub mgv: Vec3,
    /// Unclamped.
    pub mgv_u: Vec3,
    /// False if its shadow ray was blocked.
    pub visible: bool,
}

enum Start<'s> {
    Roots(&'s [Vec<NodeId>; 3]),
    Seeds(&'s [SeedPair]),
}

/// Reusable buffers of [`refine`] (one per thread).
#[derive(Default)]
pub struct CutScratch {
    entries: Vec<Entry>,
    heap: MaxHeap,
    /// A bucket-queue refinement's pairs set aside, their bounds at most the
    /// threshold when they were.
    aside: Vec<u64>,
    /// A bucket-queue refinement's pairs ([`RefineOrder::Buckets`]).
    buckets: Buckets,
    /// Per kind, the member lights' `|I_l| ⊙ bound(G₀, l)` against the
    /// gather root, once the current refinement needed them.
    members: [MemberValues; 3],
    /// Counts refinements (what a member value's stamp names).
    generation: u64,
}

impl CutScratch {
    /// The pairs of the cut the last [`refine`] or [`refine_from`] left (in
    /// the order they were made).
    pub fn live_pairs<'s>(&'s self, ctx: &'s CutContext, gt: &'s GatherTree) -> impl Iterator<Item = CutPair> + 's {
        self.entries.iter().filter(|e| !e.refined).map(move |e| {
            let scale = ctx.node(e.kind, e.light).intensity * gt.nodes[e.gather as usize].strength;
            CutPair {
                kind: e.kind,
                light: e.light,
                gather: e.gather,
                grep: e.grep,
                visibility: e.vis,
                estimate: e.mgv * scale,
            }
        })
    }
}

/// Refine a cut of `(gather tree, light trees)` pairs; see the module doc.
/// `rng` draws the pairs' gather representatives (unused for single-point trees).
pub fn refine(
    ctx: &CutContext,
    gt: &GatherTree,
    params: &CutParams,
    scratch: &mut CutScratch,
    rng: &mut Rng,
) -> CutResult {
    refine_from(ctx, gt, params, scratch, rng, Vec3::ZERO, &ctx.roots)
}

/// [`refine`] over the trees' nodes `roots` (per kind, [`LightKind::ALL`]
/// order) on top of `base`: radiance already known from other lights, which
/// counts in the total that the relative threshold is taken of but is not
/// refined (Precomputed MDLC's cached static value, refined against the
/// dynamic tree only). The result's radiance includes `base`; its cut size and
/// the `max_cut` budget count only the new pairs.
pub fn refine_from(
    ctx: &CutContext,
    gt: &GatherTree,
    params: &CutParams,
    scratch: &mut CutScratch,
    rng: &mut Rng,
    base: Vec3,
    roots: &[Vec<NodeId>; 3],
) -> CutResult {
    let mut draws = GoldenSequence::new(rng);
    refine_impl(ctx, gt, params, scratch, &mut draws, base, Start::Roots(roots))
}

/// Refine a cut that starts from `seeds` (pairs of the gather root and light
/// nodes forming a cut of the light trees, evaluated by the caller), drawing
/// further gather representatives from `draws` (the sequence the seeds' were
/// drawn from). Shadow rays of the seeds are not counted in the result.
pub fn refine_seeded(
    ctx: &CutContext,
    gt: &GatherTree,
    params: &CutParams,
    scratch: &mut CutScratch,
    draws: &mut GoldenSequence,
    seeds: &[SeedPair],
) -> CutResult {
    refine_impl(ctx, gt, params, scratch, draws, Vec3::ZERO, Start::Seeds(seeds))
}

fn refine_impl(
    ctx: &CutContext,
    gt: &GatherTree,
    params: &CutParams,
    scratch: &mut CutScratch,
    draws: &mut GoldenSequence,
    base: Vec3,
    start: Start,
) -> CutResult {
    let res = CutResult {
        radiance: base,
        radiance_unclamped: base,
        ..CutResult::default()
    };
    if gt.nodes.is_empty() {
        scratch.entries.clear();
        return res;
    }
    scratch.generation += 1;
    let CutScratch {
        entries,
        heap,
        aside,
        buckets,
        members,
        generation,
    } = scratch;
    entries.clear();
    heap.clear();
    aside.clear();
    buckets.clear();
    let mut r = Refiner {
        ctx,
        gt,
        entries,
        heap,
        aside,
        buckets,
        bucketed: params.order == RefineOrder::Buckets,
        members,
        generation: *generation,
        res,
        live: 0,
        max_cut: params.max_cut,
        wide: params.wide,
        members_on: params.members,
    };

    let roots = match start {
        Start::Roots(roots) => roots,
        Start::Seeds(seeds) => {
            // The seeds all pair the gather root with a light node: runs of
            // up to four of one kind are bounded in one SIMD pass (the same
            // values as one scalar bound each, `wide_bound`'s test).
            let groot = &gt.nodes[0].bound;
            for run in seeds.chunk_by(|a, b| a.kind == b.kind) {
                let kind = run[0].kind;
                for group in run.chunks(4) {
                    let nodes = std::array::from_fn(|j| ctx.node(kind, group[j.min(group.len() - 1)].light));
                    let bounds = bound_pair4(groot, kind, nodes, group.len(), ctx.clamp2);
                    for (s, own) in group.iter().zip(bounds) {
                        let (mgv, mgv_u, vis) = if s.visible {
                            (s.mgv, s.mgv_u, PairVisibility::Visible)
                        } else {
                            (Vec3::ZERO, Vec3::ZERO, PairVisibility::Occluded)
                        };
                        r.push_with(kind, s.light, 0, s.grep, (mgv, mgv_u, vis), None, Some(own));
                        r.live += 1;
                    }
                }
            }
            &[Vec::new(), Vec::new(), Vec::new()]
        }
    };
    // Start from (gather root, each light root).
    for (kind, kind_roots) in LightKind::ALL.into_iter().zip(roots) {
        for &root in kind_roots {
            let grep = gt.sample_member(&gt.nodes[0], draws.next_u());
            let outcome = r.eval(kind, grep, &ctx.node(kind, root.0).light());
            r.push(kind, root.0, 0, grep, outcome, None);
            r.live += 1;
        }
    }

    loop {
        let t = params.error * luminance(r.res.radiance);
        let taken = if r.bucketed {
            r.take_bucketed(t)
        } else {
            r.take_bounded(t)
        };
        let Some((b, idx)) = taken else {
            break;
        };
        if b <= t || r.live >= params.max_cut {
            break;
        }
        r.prefetch_top();
        let wide = b > WIDE_FACTOR * t;
        r.live += r.refine_entry(idx, draws, wide) - 1;
    }
    let mut res = r.res;
    let live = r.live;
    // Float error of the running sums must not leave a negative channel.
    res.radiance = res.radiance.max(Vec3::ZERO);
    res.radiance_unclamped = res.radiance_unclamped.max(Vec3::ZERO);
    res.cut_size = live;
    res
}

/// The state of one refinement: the cut's pairs, the heap of their bounds and
/// the running totals.
struct Refiner<'r, 'a> {
    ctx: &'r CutContext<'a>,
    gt: &'r GatherTree,
    entries: &'r mut Vec<Entry>,
    heap: &'r mut MaxHeap,
    /// Pairs of a bucket-queue refinement set aside ([`Refiner::take_bucketed`]).
    aside: &'r mut Vec<u64>,
    buckets: &'r mut Buckets,
    /// New pairs go into the buckets ([`RefineOrder::Buckets`]), else on the heap.
    bucketed: bool,
    members: &'r mut [MemberValues; 3],
    generation: u64,
    res: CutResult,
    live: u32,
    max_cut: u32,
    wide: bool,
    members_on: bool,
}

impl Refiner<'_, '_> {
    /// `M·G·V` of gather point `g` and light `l` of `kind` (one shadow ray
    /// when `M·G` is not zero).
    #[inline(always)]
    fn eval(&mut self, kind: LightKind, g: u32, light: &Light) -> (Vec3, Vec3, PairVisibility) {
        let ctx = self.ctx;
        let gp = &self.gt.points[g as usize];
        let (mg, mgu) = eval_mg(gp.position, gp.ns, gp.wo, &gp.bsdf, light, kind, ctx.clamp2);
        if mg == Vec3::ZERO {
            return (Vec3::ZERO, Vec3::ZERO, PairVisibility::Visible);
        };
        let seg = shadow_segment(gp.position, gp.ng, light, kind);
        self.res.shadow_rays += 1;
        if ctx.occluded(&seg) {
            (Vec3::ZERO, Vec3::ZERO, PairVisibility::Occluded)
        } else if ctx.unknown_boxes.iter().any(|b| segment_meets_box(&seg, b)) {
            (mg, mgu, PairVisibility::Unknown)
        } else {
            (mg, mgu, PairVisibility::Visible)
        }
    }

    /// The pair's own bound (per unit intensity and strength): of `M·G`
    /// over its members from the clusters' bound data.
    #[inline(always)]
    fn own_bound(&self, kind: LightKind, light: u32, gather: u32) -> Vec3 {
        let ctx = self.ctx;
        let gn = &self.gt.nodes[gather as usize];
        let ln = ctx.node(kind, light);
        let lframe = CosFrame::unpack(&ln.frame);
        let cone = Cone {
            axis: lframe.axis(),
            cos_half: ln.cos_half,
        };
        bound_pair(
            &gn.bound,
            kind,
            &ln.bounds,
            &cone,
            &lframe,
            ln.slab,
            ln.clamp2(ctx.clamp2),
        )
    }

    /// The scale of a pair's `M·G`: `I_L ⊙ S_G`.
    #[inline(always)]
    fn scale(&self, kind: LightKind, light: u32, gather: u32) -> Vec3 {
        self.ctx.node(kind, light).intensity * self.gt.nodes[gather as usize].strength
    }

    /// Add a pair to the cut: its estimate joins the total, its bound the heap.
    ///
    /// Lazy bounds: a child of a refined pair (`parent_bmg` = the parent's
    /// bound of `M·G`) goes on the heap under its parent's bound, scaled by
    /// its own `I_L ⊙ S_G`, and is bounded itself only when it comes off the
    /// heap ([`Refiner::take_bounded`]); pairs refinement stops before never
    /// are. The parent's bound is a true bound for the child: the child's
    /// (gather point, light) pairs are among the parent's, each with
    /// `M·G ≤ bmg_parent`, so the child's contribution
    /// `Σ S·I ⊙ M·G·V ≤ bmg_parent ⊙ S_G·I_L`. Once bounded, a pair keeps the
    /// smaller of the two bounds (channel by channel): both hold, so their
    /// minimum does, and it never exceeds the parent's.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn push(
        &mut self,
        kind: LightKind,
        light: u32,
        gather: u32,
        grep: u32,
        outcome: (Vec3, Vec3, PairVisibility),
        parent_bmg: Option<Vec3>,
    ) {
        self.push_with(kind, light, gather, grep, outcome, parent_bmg, None)
    }

    /// [`Refiner::push`] with the pair's own bound already known (`own`,
    /// the minimum of its own and its parent's, as [`Refiner::take_bounded`]
    /// would make it): it goes on the heap under it, bounded.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn push_with(
        &mut self,
        kind: LightKind,
        light: u32,
        gather: u32,
        grep: u32,
        (mgv, mgv_u, vis): (Vec3, Vec3, PairVisibility),
        parent_bmg: Option<Vec3>,
        own: Option<Vec3>,
    ) {
        let ctx = self.ctx;
        let gn = &self.gt.nodes[gather as usize];
        let ln = ctx.node(kind, light);
        let scale = ln.intensity * gn.strength;
        self.res.radiance += mgv * scale;
        self.res.radiance_unclamped += mgv_u * scale;
        let exact = gn.is_leaf() && ln.is_leaf();
        let (bmg, bounded) = match (parent_bmg, own) {
            _ if exact => (Vec3::ZERO, true),
            (_, Some(o)) => (o, true),
            (Some(p), None) => (p, false),
            (None, None) => (self.own_bound(kind, light, gather), true),
        };
        if !exact {
            let b = luminance(bmg * scale.abs());
            if b > 0.0 {
                let k = key(b, self.entries.len());
                if self.bucketed {
                    self.buckets.push(k);
                } else {
                    self.heap.push(k);
                }
            }
        }
        self.entries.push(Entry {
            kind,
            light,
            gather,
            grep,
            mgv,
            mgv_u,
            vis,
            refined: false,
            bounded,
            summed: false,
            imax: bmg,
            bmg,
        });
    }

    /// Take the pair of largest bound off the heap, bounding lazily pushed
    /// pairs on the way (each goes back under its own bound unless that is
    /// still the largest): its bound and index, or `None` when the heap is
    /// empty.
    #[inline(always)]
    fn take_bounded(&mut self, t: f32) -> Option<(f32, usize)> {
        loop {
            let k = self.heap.pop()?;
            let (b, idx) = match self.settle(k, t) {
                Taken::Ready(b, idx) => return Some((b, idx)),
                Taken::Bounded(b, idx) => (b, idx),
                Taken::Gone => continue,
            };
            let k = key(b, idx);
            match self.heap.peek() {
                Some(&top) if top > k => self.heap.push(k),
                _ => return Some((b, idx)),
            }
        }
    }

    /// Pair `k` taken off the heap or the buckets: bounded lazily (its own
    /// bound if it still had its parent's, then, still above `t`, its
    /// member bound where [`Refiner::members_apply`]) unless its bound is
    /// final already.
    #[inline(always)]
    fn settle(&mut self, k: u64, t: f32) -> Taken {
        let (mut b, idx) = unkey(k);
        let e = self.entries[idx];
        let members = !e.summed && b > t && self.members_apply(e.kind, e.light);
        if e.bounded && !members {
            return Taken::Ready(b, idx);
        }
        let (mut bmg, mut imax) = (e.bmg, e.imax);
        if !e.bounded {
            bmg = self.own_bound(e.kind, e.light, e.gather).min(bmg);
            imax = bmg;
            b = luminance(bmg * self.scale(e.kind, e.light, e.gather).abs());
        }
        // Still above the threshold: bound a small cluster member by member
        // (`b` only fell, so `members` still answers all but the threshold).
        if members && b > t {
            bmg = self.member_bound(e.kind, e.light).min(bmg);
            b = luminance(bmg * self.scale(e.kind, e.light, e.gather).abs());
            self.entries[idx].summed = true;
        }
        let ent = &mut self.entries[idx];
        ent.bmg = bmg;
        ent.imax = imax;
        ent.bounded = true;
        if b.is_nan() || b <= 0.0 {
            return Taken::Gone;
        }
        Taken::Bounded(b, idx)
    }

    /// Take the next pair to refine off the buckets ([`RefineOrder::Buckets`]):
    /// its bound and index, or `None` when no pair of the cut has a bound
    /// above `t`. Lazily pushed pairs are bounded as [`Refiner::take_bounded`]
    /// does, and go back into their (lower) bucket if a higher one holds pairs.
    #[inline(always)]
    fn take_bucketed(&mut self, t: f32) -> Option<(f32, usize)> {
        loop {
            // Every pair left in the buckets is below the top one's upper edge.
            let top = match self.buckets.top() {
                Some(j) if Buckets::upper(j) > t => j,
                _ => {
                    if self.recheck_into_buckets(t) {
                        continue;
                    }
                    return None;
                }
            };
            let k = self.buckets.pop(top);
            if unkey(k).0 <= t {
                self.aside.push(k);
                continue;
            }
            let (b, idx) = match self.settle(k, t) {
                Taken::Ready(b, idx) => return Some((b, idx)),
                Taken::Bounded(b, idx) => (b, idx),
                Taken::Gone => continue,
            };
            let k = key(b, idx);
            if b <= t {
                self.aside.push(k);
                continue;
            }
            match self.buckets.top() {
                Some(j) if j > Buckets::of(k) => self.buckets.push(k),
                _ => return Some((b, idx)),
            }
        }
    }

    /// Every bucket left lies below `t`: move the set-aside pairs whose
    /// bounds are above it back into the buckets; false if none is.
    #[cold]
    fn recheck_into_buckets(&mut self, t: f32) -> bool {
        let buckets = &mut *self.buckets;
        let mut moved = false;
        self.aside.retain(|&k| {
            let up = unkey(k).0 > t;
            if up {
                buckets.push(k);
                moved = true;
            }
            !up
        });
        moved
    }

    /// True if light node `light` of `kind` is bounded member by member
    /// ([`CutContext::bound_members_from`], [`CutParams::members`]): a
    /// cluster of the member range of at most [`MEMBER_BOUND_MAX`] lights,
    /// with a gather root that reflects and transmits diffusely only
    /// ([`point_bounds8`] needs that).
    #[inline(always)]
    fn members_apply(&self, kind: LightKind, light: u32) -> bool {
        self.members_on
            && light >= self.ctx.members_from[kind as usize]
            && self.ctx.member_leaves[kind as usize].eligible[(light - self.ctx.members_from[kind as usize]) as usize]
            && wide_applies(&self.gt.nodes[0].bound, kind)
            && {
                let ln = self.ctx.node(kind, light);
                !ln.is_leaf() && (ln.count as u32) <= MEMBER_BOUND_MAX && {
                    // Only a cluster that looks wide from the gather root:
                    // for a compact one the cluster bound is near its members'.
                    let d2 = ln.bounds.distance_squared_box(&self.gt.nodes[0].bound.bounds);
                    let e = ln.bounds.extent().length_squared();
                    e > MEMBER_SPREAD * MEMBER_SPREAD * d2
                }
            }
    }

    /// The bound of a pair of light node `light` member by member, per unit
    /// intensity and strength, for any gather node `G`: `Σ_l |I_l| ⊙
    /// bound(G₀, l) ⊘ |I_L|` over the lights `l` below `light` (its
    /// subtree's leaves), `G₀` the gather root. A true bound: the pair's
    /// contribution is at most `Σ_l |I_l| ⊙ Σ_{g ∈ G} S_g M·G(g, l)`, and each
    /// light's inner sum is at most `S_G · bound(G₀, l)` since `G ⊆ G₀`;
    /// `|I_L| = Σ_l |I_l|` channel by channel (the lights of one tree have
    /// one sign). A channel without intensity has no contribution and
    /// bounds to zero.
    fn member_bound(&mut self, kind: LightKind, light: u32) -> Vec3 {
        let sum = self.member_sum(kind, light);
        let total = self.ctx.node(kind, light).intensity.abs();
        // Rounding of the two sums (fewer than 255 terms each): a margin of 1e-4.
        let per = |s: f32, t: f32| if t > 0.0 { s / t * (1.0 + 1e-4) } else { 0.0 };
        Vec3::new(per(sum.x, total.x), per(sum.y, total.y), per(sum.z, total.z))
    }

    /// `Σ_l |I_l| ⊙ bound(G₀, l)` over the lights `l` below `light` (fewer
    /// than 255), with `G₀` the gather tree's root: a bound over the root
    /// bounds every gather node too (its members are among the root's). The
    /// values of the leaves are made once per refinement, in chunks of
    /// [`MEMBER_CHUNK`] as pairs first need them, eight lights at a time
    /// ([`point_bounds8`]; a light inside the root's sphere is bounded by
    /// cosines of 1 and its clamp distance, or not at all), and a node's sum
    /// is that of its contiguous range of leaves.
    fn member_sum(&mut self, kind: LightKind, light: u32) -> Vec3 {
        let ctx = self.ctx;
        let leaves = &ctx.member_leaves[kind as usize];
        let n = leaves.node.len();
        let mv = &mut self.members[kind as usize];
        let chunks = n.div_ceil(MEMBER_CHUNK);
        if mv.stamps.len() != chunks {
            mv.stamps.clear();
            mv.stamps.resize(chunks, 0);
            mv.vals.clear();
            mv.vals.resize(chunks * MEMBER_CHUNK, Vec3::ZERO);
        }
        let first = leaves.first[(light - ctx.members_from[kind as usize]) as usize] as usize;
        let range = first..first + ctx.node(kind, light).count as usize;
        let g = &self.gt.nodes[0].bound;
        let mut sphere = None;
        for c in range.start / MEMBER_CHUNK..range.end.div_ceil(MEMBER_CHUNK) {
            if mv.stamps[c] == self.generation {
                continue;
            }
            mv.stamps[c] = self.generation;
            let sphere = *sphere.get_or_insert_with(|| gather_sphere(g));
            let lanes = leaves.lanes();
            let end = ((c + 1) * MEMBER_CHUNK).min(n);
            // Eight lights at a time (AVX, or two SSE passes; the same bits).
            for j in (c * MEMBER_CHUNK..end).step_by(8) {
                let (front, back, ok) = point_bounds8(g, sphere, kind, lanes, j);
                for k in 0..8.min(end - j) {
                    mv.vals[j + k] = if ok[k] {
                        point_bound_value(g, (front[k], back[k])) * leaves.intensity[j + k]
                    } else if leaves.clamp2[j + k] > 0.0 {
                        let f = 1.0 / leaves.clamp2[j + k];
                        point_bound_value(g, (f, f)) * leaves.intensity[j + k]
                    } else {
                        Vec3::INFINITY
                    };
                }
            }
        }
        mv.vals[range].iter().fold(Vec3::ZERO, |a, &v| a + v)
    }

    /// Start loading the node data of the pair now on top of the heap (most
    /// often the next one refined or bounded) while this step's rays are traced.
    #[inline(always)]
    fn prefetch_top(&self) {
        let next = if self.bucketed {
            self.buckets.peek()
        } else {
            self.heap.peek()
        };
        if let Some(&k) = next {
            let e = &self.entries[unkey(k).1];
            let n = self.ctx.node(e.kind, e.light);
            prefetch(n);
            prefetch(&n.bounds);
        }
    }

    /// Replace light node `light` of pair (`light`, `gather`) by its up to
    /// four grandchildren (a child that is a leaf stands for itself): two
    /// binary levels in one step, as in a 4-wide light tree. The child that
    /// holds the parent's representative keeps its `M·G·V`; each other costs
    /// one evaluation. All of them are bounded at once, in one SIMD pass
    /// ([`bound_pair4`]), each bound the minimum of its
    /// own and the parent's `parent_bmg` (both hold). Only for pairs the
    /// SIMD pass covers ([`wide_applies`]: omni and oriented lights, diffuse
    /// gather clusters); the others take binary steps (scalar bounds of four
    /// children each, or lazy bounds of four, were not measured to pay).
    /// Returns the number of pairs that replace the parent.
    #[allow(clippy::too_many_arguments)]
    #[inline(always)]
    fn refine_light_wide(
        &mut self,
        kind: LightKind,
        light: u32,
        gather: u32,
        grep: u32,
        parent: (Vec3, Vec3, PairVisibility),
        parent_bmg: Vec3,
        draws: &mut GoldenSequence,
    ) -> u32 {
        let ctx = self.ctx;
        let gt = self.gt;
        let gn = &gt.nodes[gather as usize];
        let ln = ctx.node(kind, light);
        let mut kids = [light; 4];
        let mut nk = 0;
        for child in [light + 1, ln.right] {
            let cn = ctx.node(kind, child);
            if cn.is_leaf() {
                kids[nk] = child;
                nk += 1;
            } else {
                prefetch(ctx.node(kind, cn.right));
                kids[nk] = child + 1;
                kids[nk + 1] = cn.right;
                nk += 2;
            }
        }
        let nodes = kids.map(|k| ctx.node(kind, k));
        // Representatives (in child order: the draws are the same at any thread count).
        let mut reps = [(grep, parent); 4];
        for (j, cn) in nodes.iter().enumerate().take(nk) {
            if cn.rep != ln.rep {
                let g = gt.sample_member(gn, draws.next_u());
                reps[j] = (g, self.eval(kind, g, &cn.light()));
            }
        }
        // Bounds: the wide pass over the children that need one.
        let mut lanes = [nodes[0]; 4];
        let mut lane_of = [usize::MAX; 4];
        let mut nl = 0;
        for (j, cn) in nodes.iter().enumerate().take(nk) {
            let exact = gn.is_leaf() && cn.is_leaf();
            if !exact {
                lanes[nl] = cn;
                lane_of[j] = nl;
                nl += 1;
            }
        }
        let wide = if nl > 0 {
            bound_pair4(&gn.bound, kind, lanes, nl, ctx.clamp2)
        } else {
            [Vec3::ZERO; 4]
        };
        for j in 0..nk {
            let own = if lane_of[j] != usize::MAX {
                wide[lane_of[j]]
            } else {
                Vec3::ZERO // an exact pair: `push_with` ignores it
            };
            let (g, outcome) = reps[j];
            self.push_with(kind, kids[j], gather, g, outcome, None, Some(own.min(parent_bmg)));
        }
        nk as u32
    }

    /// Replace pair `idx` by its two children.
    #[inline(always)]
    fn refine_entry(&mut self, idx: usize, draws: &mut GoldenSequence, wide: bool) -> u32 {
        let ctx = self.ctx;
        let gt = self.gt;
        let e = &mut self.entries[idx];
        e.refined = true;
        let (kind, light, gather, grep) = (e.kind, e.light, e.gather, e.grep);
        let (mgv, mgv_u, vis) = (e.mgv, e.mgv_u, e.vis);
        let ln = ctx.node(kind, light);
        let gn = &gt.nodes[gather as usize];
        // Children inherit the parent's bound of `M·G` lazily.
        // (Not a member-by-member bound: it is a weighted mean of its
        // members' bounds, which a subset of them can exceed.)
        let pbmg = e.imax;
        let bmg = Some(pbmg);
        // Refine the gather node when it is the larger box (the paper's rule);
        // directional light clusters are boxes of directions, so refine those first.
        let refine_gather = !gn.is_leaf()
            && (ln.is_leaf()
                || (kind != LightKind::Directional
                    && gn.bound.bounds.extent().length_squared() > ln.bounds.extent().length_squared()));
        // Take the parent's estimate out of the total.
        let scale = ln.intensity * gn.strength;
        self.res.radiance -= mgv * scale;
        self.res.radiance_unclamped -= mgv_u * scale;
        // The two children; the one holding the parent's representatives
        // reuses its M·G·V, the other costs one evaluation (one shadow ray).
        if refine_gather {
            for child in [gather + 1, gn.right] {
                let cn = &gt.nodes[child as usize];
                if cn.contains(grep) {
                    self.push(kind, light, child, grep, (mgv, mgv_u, vis), bmg);
                } else {
                    let g = gt.sample_member(cn, draws.next_u());
                    let outcome = self.eval(kind, g, &ln.light());
                    self.push(kind, light, child, g, outcome, bmg);
                }
            }
        } else {
            let (l, r) = (light + 1, ln.right);
            // The right child is far from its parent in memory: start loading
            // it while the left child's representative is evaluated.
            prefetch(ctx.node(kind, r));
            if wide && self.wide && self.live + 3 <= self.max_cut && wide_applies(&gn.bound, kind) {
                return self.refine_light_wide(kind, light, gather, grep, (mgv, mgv_u, vis), pbmg, draws);
            }
            for child in [l, r] {
                let cn = ctx.node(kind, child);
                if cn.rep == ln.rep {
                    self.push(kind, child, gather, grep, (mgv, mgv_u, vis), bmg);
                } else {
                    let g = gt.sample_member(gn, draws.next_u());
                    let outcome = self.eval(kind, g, &cn.light());
                    self.push(kind, child, gather, g, outcome, bmg);
                }
            }
        }
        2
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::gather::point::{points_for_pixel, PixelSampling, GLOSSY_FOLLOW_EXPONENT};
    use crate::light_tree::TreeParams;
    use crate::lights::LightParams;
    use crate::scene::cornell::cornell_box;
    use crate::shade::eval_mg;

    /// The lights below node `id` of `tree` (indices into the light array).
    fn members(tree: &LightTree, id: u32, out: &mut Vec<u32>) {
        let n = tree.node(NodeId(id));
        if n.is_leaf() {
            out.push(n.representative.0);
        } else {
            members(tree, id + 1, out);
            members(tree, n.right, out);
        }
    }

    #[test]
    fn max_heap_pops_as_binary_heap() {
        let mut rng = Rng::new(5, 0, 0);
        let mut ours = MaxHeap::default();
        let mut std_heap = std::collections::BinaryHeap::new();
        for round in 0..200 {
            ours.clear();
            std_heap.clear();
            for i in 0..(round * 7 % 300) {
                let k = key(rng.next_f32() * 10.0, i);
                ours.push(k);
                std_heap.push(k);
                if rng.next_u32().is_multiple_of(3) {
                    assert_eq!(ours.pop(), std_heap.pop());
                }
                assert_eq!(ours.peek(), std_heap.peek());
            }
            while let Some(k) = std_heap.pop() {
                assert_eq!(ours.pop(), Some(k));
            }
            assert_eq!(ours.pop(), None);
        }
    }

    /// Measurement (ignored; run with `--ignored --nocapture`): the pixels
    /// of a scene (`LC_TIME_SCENE`, a scene file, else the built-in box) at
    /// `LC_TIME_SIZE` (`WxH`, default 512x512), every `LC_TIME_STEP`-th
    /// pixel of every `LC_TIME_STEP`-th row (default 2), `LC_TIME_SPP`
    /// gather points (default 8), each pixel's cut refined once by every
    /// order of `LC_TIME_ORDERS` (default all) on one thread, the orders
    /// rotated from pixel to pixel; prints each order's refinement time
    /// (against the first's), mean cut and shadow rays.
    #[test]
    #[ignore]
    fn time_refine_orders() {
        let var = |k: &str| std::env::var(k).ok().filter(|v| !v.is_empty());
        let scene = match var("LC_TIME_SCENE") {
            Some(p) => crate::scene::load::load(std::path::Path::new(&p)).unwrap(),
            None => cornell_box(),
        };
        let accel = Accel::build(&scene).unwrap();
        let lights = LightSet::generate(&scene, &accel, &LightParams::default()).unwrap();
        let trees = LightTrees::build(&lights, &TreeParams::default());
        let ctx = CutContext::new(&accel, &lights, &trees);
        let (w, h) = var("LC_TIME_SIZE")
            .and_then(|s| s.split_once('x').map(|(a, b)| (a.parse().unwrap(), b.parse().unwrap())))
            .unwrap_or((512u32, 512u32));
        let step: u32 = var("LC_TIME_STEP").map_or(2, |s| s.parse().unwrap());
        let spp = var("LC_TIME_SPP").map_or(8, |s| s.parse().unwrap());
        let orders: Vec<RefineOrder> = var("LC_TIME_ORDERS").map_or(ORDERS.to_vec(), |s| {
            s.split(',')
                .map(|o| match o {
                    "heap" => RefineOrder::Heap,
                    "buckets" => RefineOrder::Buckets,
                    _ => panic!("order {o}"),
                })
                .collect()
        });
        let sampling = PixelSampling {
            width: w,
            height: h,
            spp,
            seed: 1,
            specular_depth: 8,
            glossy_follow: GLOSSY_FOLLOW_EXPONENT,
        };
        let (mut points, mut gt, mut scratch) = (Vec::new(), GatherTree::default(), CutScratch::default());
        let n = orders.len();
        let (mut time, mut cut, mut rays, mut capped) = (vec![0f64; n], vec![0u64; n], vec![0u64; n], vec![0u64; n]);
        let mut pixels = 0u64;
        for y in (0..h).step_by(step as usize) {
            for x in (0..w).step_by(step as usize) {
                points_for_pixel(&scene, &accel, (x, y), &sampling, &mut points);
                gt.build(&points);
                for j in 0..n {
                    let o = (j + pixels as usize) % n;
                    let params = CutParams {
                        order: orders[o],
                        ..CutParams::default()
                    };
                    let mut rng = Rng::new(1, 0, (y * w + x) as u64);
                    let t0 = std::time::Instant::now();
                    let r = refine(&ctx, &gt, &params, &mut scratch, &mut rng);
                    time[o] += t0.elapsed().as_secs_f64();
                    cut[o] += r.cut_size as u64;
                    rays[o] += r.shadow_rays as u64;
                    capped[o] += (r.cut_size >= params.max_cut) as u64;
                }
                pixels += 1;
            }
        }
        for o in 0..n {
            println!(
                "{:?}: refine {:.3} s (first/this {:.4}), mean cut {:.2}, capped {}, shadow rays {}",
                orders[o],
                time[o],
                time[0] / time[o],
                cut[o] as f64 / pixels as f64,
                capped[o],
                rays[o]
            );
        }
    }

    #[test]
    fn golden_sequence_matches_fract() {
        let mut rng = Rng::new(3, 0, 0);
        let mut g = GoldenSequence::new(&mut rng);
        let mut x = g.0;
        for _ in 0..100_000 {
            x = (x + 0.618_034).fract();
            assert_eq!(g.next_u(), x);
        }
    }

    /// The Cornell box with its lights and trees (also `cut::wide_bound`'s tests).
    pub(crate) struct Fixture {
        pub(crate) scene: crate::scene::Scene,
        pub(crate) accel: Accel,
        pub(crate) lights: LightSet,
        pub(crate) trees: LightTrees,
    }

    fn fixture() -> Fixture {
        fixture_with(400)
    }

    /// [`Fixture`] with `indirect` VPLs and 64 area-light samples.
    pub(crate) fn fixture_with(indirect: u32) -> Fixture {
        let scene = cornell_box();
        let accel = Accel::build(&scene).unwrap();
        let params = LightParams {
            indirect,
            area_samples: 64,
            ..LightParams::default()
        };
        let lights = LightSet::generate(&scene, &accel, &params).unwrap();
        let trees = LightTrees::build(&lights, &TreeParams::default());
        Fixture {
            scene,
            accel,
            lights,
            trees,
        }
    }

    /// Every field of a [`CutNode`] is its tree node's (or its
    /// representative's), and bounding through it gives exactly the bound of
    /// the tree node with a frame made from its cone's axis.
    #[test]
    fn cut_nodes_mirror_the_light_trees() {
        let f = fixture();
        let ctx = CutContext::new(&f.accel, &f.lights, &f.trees);
        let mut checked = 0;
        for kind in LightKind::ALL {
            let tree = f.trees.get(kind);
            let ls = f.lights.of(kind);
            assert_eq!(ctx.nodes[kind as usize].len(), tree.nodes.len());
            for (i, n) in tree.nodes.iter().enumerate() {
                let c = ctx.node(kind, i as u32);
                let l = &ls[n.representative.0 as usize];
                assert_eq!(
                    (c.rep, c.right, c.intensity, c.bounds),
                    (n.representative.0, n.right, n.intensity, n.bounds)
                );
                assert_eq!((c.position, c.normal, c.is_vpl), (l.position, l.normal, l.is_vpl));
                assert_eq!(
                    (c.cos_outer, c.cos_inner, c.cos_half),
                    (l.cos_outer, l.cos_inner, n.cone.cos_half)
                );
                let frame = CosFrame::unpack(&c.frame);
                assert_eq!(frame, CosFrame::new(n.cone.axis));
                assert_eq!(frame.axis(), n.cone.axis);
                let mut m = Vec::new();
                members(tree, i as u32, &mut m);
                let all_vpl = m.iter().all(|&j| ls[j as usize].is_vpl);
                let clamp2 = if all_vpl && kind == LightKind::Oriented {
                    ctx.clamp2
                } else {
                    0.0
                };
                assert_eq!(c.clamp2(ctx.clamp2), clamp2);
                assert_eq!(c.count as u32, n.count.min(255));
                for &j in &m {
                    let b = ls[j as usize].position.dot(n.cone.axis);
                    assert!(c.slab[0] <= b && b <= c.slab[1], "node {i}: {b} outside {:?}", c.slab);
                }
                checked += 1;
            }
        }
        assert!(checked > 500, "{checked} nodes");
    }

    /// End to end, with lazy bounds: after refining real pixels' cuts, every
    /// pair the refinement bounded — under its own bound or still under its
    /// parent's, or by the wide pass of a two-level step — has a bound
    /// `bmg ⊙ I_L·S_G` at least the exact `Σ S·I ⊙ M·G` over all its
    /// (gather point, light) members; with binary and with wide steps.
    #[test]
    fn every_pair_bound_covers_its_members() {
        for order in ORDERS {
            for wide in [false, true] {
                pair_bounds_cover_members(wide, false, order);
            }
        }
    }

    /// The refinement orders.
    const ORDERS: [RefineOrder; 2] = [RefineOrder::Heap, RefineOrder::Buckets];

    /// The same with every cluster of the trees bounded member by member
    /// where it can be ([`CutContext::bound_members_from`]): those bounds,
    /// taken against the gather root for every gather node, cover their
    /// pairs' members too, and they shrink the cuts.
    #[test]
    fn member_bounds_cover_their_members() {
        for order in ORDERS {
            let (plain, _) = pair_bounds_cover_members(true, false, order);
            let (members, summed) = pair_bounds_cover_members(true, true, order);
            assert!(summed > 1000, "{order:?}: {summed} pairs bounded member by member");
            assert!(
                members < plain,
                "{order:?}: cuts of {members} pairs with member bounds, {plain} without"
            );
        }
    }

    /// Returns the cuts' total size and how many pairs were bounded member by member.
    fn pair_bounds_cover_members(wide: bool, by_member: bool, order: RefineOrder) -> (u64, u64) {
        let f = fixture();
        let mut ctx = CutContext::new(&f.accel, &f.lights, &f.trees);
        if by_member {
            ctx.bound_members_from([0; 3]);
        }
        let sampling = PixelSampling {
            width: 24,
            height: 24,
            spp: 8,
            seed: 7,
            specular_depth: 8,
            glossy_follow: GLOSSY_FOLLOW_EXPONENT,
        };
        let params = CutParams {
            error: 0.02,
            max_cut: 300,
            wide,
            members: by_member,
            order,
        };
        let (mut points, mut gt, mut scratch) = (Vec::new(), GatherTree::default(), CutScratch::default());
        let (mut lazy, mut own, mut lights) = (0, 0, Vec::new());
        let (mut total, mut summed) = (0u64, 0u64);
        for y in 0..24 {
            for x in 0..24 {
                points_for_pixel(&f.scene, &f.accel, (x, y), &sampling, &mut points);
                gt.build(&points);
                let mut rng = Rng::new(7, 0, (y * 24 + x) as u64);
                total += refine(&ctx, &gt, &params, &mut scratch, &mut rng).cut_size as u64;
                for e in &scratch.entries {
                    summed += e.summed as u64;
                    let gn = &gt.nodes[e.gather as usize];
                    let ln = ctx.node(e.kind, e.light);
                    if gn.is_leaf() && ln.is_leaf() {
                        continue;
                    }
                    lights.clear();
                    members(f.trees.get(e.kind), e.light, &mut lights);
                    let mut exact = Vec3::ZERO;
                    for gp in &gt.points[gn.first as usize..(gn.first + gn.count) as usize] {
                        for &l in &lights {
                            let light = &f.lights.of(e.kind)[l as usize];
                            let mg = eval_mg(gp.position, gp.ns, gp.wo, &gp.bsdf, light, e.kind, ctx.clamp2).0;
                            exact += mg * light.intensity * gp.strength;
                        }
                    }
                    let bound = e.bmg * ln.intensity * gn.strength;
                    assert!(
                        exact.cmple(bound * (1.0 + 1e-4) + Vec3::splat(1e-9)).all(),
                        "pixel ({x}, {y}) pair {e:?}: exact {exact} > bound {bound}"
                    );
                    if e.bounded {
                        own += 1;
                    } else {
                        lazy += 1;
                    }
                }
            }
        }
        assert!(
            own > 1000 && lazy > 1000,
            "{order:?} wide {wide}: own {own}, lazy {lazy}"
        );
        (total, summed)
    }

    /// A finished cut, binary or wide, covers every (gather point, light)
    /// pair exactly once, holds at most `max_cut` pairs, and its radiance is
    /// the sum of its pairs' estimates; lightcuts (one gather point) and MDLC
    /// (8), with ε small enough that many cuts reach the cap; a cut below
    /// the cap leaves no pair whose bound is above `ε ×` its total. With
    /// every refinement order.
    #[test]
    fn cuts_partition_the_pairs_within_the_cap() {
        for order in ORDERS {
            cuts_partition_with(order);
        }
    }

    fn cuts_partition_with(order: RefineOrder) {
        let f = fixture();
        let ctx = CutContext::new(&f.accel, &f.lights, &f.trees);
        let n_lights: usize = LightKind::ALL.iter().map(|&k| f.lights.of(k).len()).sum();
        let (mut points, mut gt, mut scratch) = (Vec::new(), GatherTree::default(), CutScratch::default());
        let mut lights = Vec::new();
        let mut capped = 0;
        for (spp, wide, error) in [
            (1, false, 0.02),
            (1, true, 0.02),
            (8, true, 0.02),
            (8, true, 0.002),
            (1, true, 0.002),
        ] {
            let sampling = PixelSampling {
                width: 12,
                height: 12,
                spp,
                seed: 3,
                specular_depth: 8,
                glossy_follow: GLOSSY_FOLLOW_EXPONENT,
            };
            let params = CutParams {
                error,
                max_cut: 200,
                wide,
                members: false,
                order,
            };
            for y in 0..12 {
                for x in 0..12 {
                    points_for_pixel(&f.scene, &f.accel, (x, y), &sampling, &mut points);
                    gt.build(&points);
                    let mut rng = Rng::new(3, 0, (y * 12 + x) as u64);
                    let res = refine(&ctx, &gt, &params, &mut scratch, &mut rng);
                    if gt.points.is_empty() {
                        continue;
                    }
                    assert!(res.cut_size <= params.max_cut, "cut {}", res.cut_size);
                    capped += (res.cut_size + 3 > params.max_cut) as u32;
                    if res.cut_size < params.max_cut {
                        // Stopped by the threshold: every pair is within it.
                        let t = params.error * luminance(res.radiance);
                        for e in scratch.entries.iter().filter(|e| !e.refined) {
                            let scale = ctx.node(e.kind, e.light).intensity * gt.nodes[e.gather as usize].strength;
                            let b = luminance(e.bmg * scale.abs());
                            assert!(
                                b <= t * (1.0 + 1e-5) + 1e-12,
                                "{order:?} pixel ({x}, {y}): a pair of bound {b} above the threshold {t}"
                            );
                        }
                    }
                    // Covered count per (gather point, light of a kind).
                    let mut cover = vec![0u32; gt.points.len() * n_lights];
                    let offset = |k: LightKind| {
                        LightKind::ALL
                            .iter()
                            .take_while(|&&j| j != k)
                            .map(|&j| f.lights.of(j).len())
                            .sum::<usize>()
                    };
                    let mut sum = Vec3::ZERO;
                    let mut live = 0;
                    for p in scratch.live_pairs(&ctx, &gt) {
                        live += 1;
                        sum += p.estimate;
                        let gn = &gt.nodes[p.gather as usize];
                        lights.clear();
                        members(f.trees.get(p.kind), p.light, &mut lights);
                        for g in gn.first..gn.first + gn.count {
                            for &l in &lights {
                                cover[g as usize * n_lights + offset(p.kind) + l as usize] += 1;
                            }
                        }
                    }
                    assert_eq!(live, res.cut_size);
                    assert!(
                        cover.iter().all(|&c| c == 1),
                        "pixel ({x}, {y}): a pair is not covered exactly once"
                    );
                    let tol = Vec3::splat(1e-3 * luminance(sum).max(1e-6));
                    assert!(
                        (sum.max(Vec3::ZERO) - res.radiance).abs().cmple(tol).all(),
                        "{sum} vs {}",
                        res.radiance
                    );
                }
            }
        }
        assert!(capped > 20, "{order:?}: {capped} cuts at the cap");
    }
}
