//! Conservative bounds of a cluster's contribution (algorithms.md §3, §4):
//! for every member pair (gather point x, light y) of a (gather cluster,
//! light cluster) pair, `M(x, y)·G(x, y) ≤ bound`, visibility bounded by 1.
//!
//! * Directions from gather points to lights lie in the Minkowski difference
//!   `D = B_light − B_gather` of the two boxes (for directional lights: in the
//!   box of directions). The largest cosine between an axis `a` and any vector
//!   of a box is bounded in a frame whose z is `a`: with the box's local extent
//!   (exact by interval arithmetic), `cos ≤ z_max / sqrt(r²_min + z_max²)`.
//! * A cone of axes (normals, mirror directions, light normals) of half-angle β
//!   widens that angle by β: `cos ≤ cos(max(0, θ_min − β))`.
//! * Diffuse: `M ≤ kd_max/π · cos_ub(n)`. Glossy lobe (normalised Phong):
//!   `M ≤ ks_max·(n_max+2)/(2π) · cos_ub(r)^{n_min} · cos_ub(n)`. Diffuse
//!   transmission: `M ≤ kt_max/π · cos_ub(−n)`; a direction is either above or
//!   below the surface, so the bound is the larger of the reflection and
//!   transmission bounds, not their sum.
//! * `G`: `1/d²_min` (omni; a spot factor is at most 1), `cos_ub(φ)/d²_min`
//!   (oriented, φ at the light against the light-normal cone; for a cluster of
//!   VPLs only, `d²_min` is raised to the clamp distance²), `1` (directional).
//!
//! Every bound is checked against the exact `M·G` of random members in this
//! module's tests (≥ 100,000 cases per light kind and material).

pub use crate::gather::tree::GatherBound;
use crate::lights::LightKind;
pub use crate::math::CosFrame;
use crate::math::{slab_along, Aabb, Cone, Vec3};
use std::f32::consts::FRAC_1_PI;

/// Largest `dot(axis, v/|v|)` over the vectors `v` of box `b`, clamped to [0, 1]
/// (0 when no vector of the box makes an angle under 90° with the axis).
#[inline]
pub fn max_cos_in_box(axis: Vec3, b: &Aabb) -> f32 {
    max_cos_in_frame(&CosFrame::new(axis), b)
}

/// [`max_cos_in_box`] with the axis's frame already made.
#[inline(always)]
pub fn max_cos_in_frame(f: &CosFrame, b: &Aabb) -> f32 {
    f.max_cos_in_box(b)
}

/// Widen a cosine bound by a cone of axes: `cos(max(0, θ − β))` with
/// `cos θ = c` (`c` in [−1, 1]: a negative `c` from
/// [`CosFrame::max_cos_signed_in_box`] can stay negative after widening),
/// clamped to [0, 1]. Computed as `c·cos β + sin θ·sin β` (no inverse
/// trigonometry) with the sines taken as `sqrt((1 − c)(1 + c))`, which keeps
/// their relative error at a few ulps even near `c = 1`, plus an absolute
/// margin of 1e-4 for the float error of the cosines themselves.
#[inline]
pub fn widen_by_cone(c: f32, cone: &Cone) -> f32 {
    let cb = cone.cos_half;
    if cb >= 1.0 || c >= 1.0 {
        return c.max(0.0);
    }
    if c >= cb {
        return 1.0;
    }
    let sb = ((1.0 - cb) * (1.0 + cb)).max(0.0).sqrt();
    let s = ((1.0 - c) * (1.0 + c)).max(0.0).sqrt();
    (c * cb + s * sb + 1e-4).clamp(0.0, 1.0)
}

/// [`CosFrame::max_cos_signed_in_box`] widened by `cone` ([`widen_by_cone`]):
/// a bound in [0, 1] of the cosine between any axis of the cone and any vector of `b`.
#[inline(always)]
pub fn max_cos_in_cone(f: &CosFrame, cone: &Cone, b: &Aabb) -> f32 {
    widen_by_cone(f.max_cos_signed_in_box(b), cone)
}

/// Upper bound of `M` for lights in direction box `dirs` (vectors from gather points to lights).
#[inline]
pub fn bound_material(g: &GatherBound, dirs: &Aabb) -> Vec3 {
    bound_material_capped(g, dirs, f32::INFINITY, f32::INFINITY)
}

/// [`bound_material`] for directions `v` of `dirs` known to have
/// `a·v ≤ front` and `−a·v ≤ back` along the gather normal cone's axis `a`
/// (from slabs: [`bound_pair`]); infinite caps give [`bound_material`].
#[inline]
pub fn bound_material_capped(g: &GatherBound, dirs: &Aabb, front: f32, back: f32) -> Vec3 {
    let zback = back;
    let back = if g.kt_max.max_element() > 0.0 {
        let below = Aabb {
            min: -dirs.max,
            max: -dirs.min,
        };
        let cos_b = widen_by_cone(g.nframe.max_cos_signed_in_box_capped(&below, zback), &g.normal_cone);
        g.kt_max * (FRAC_1_PI * cos_b)
    } else {
        Vec3::ZERO
    };
    let cos_n = widen_by_cone(g.nframe.max_cos_signed_in_box_capped(dirs, front), &g.normal_cone);
    if cos_n <= 0.0 {
        return back;
    }
    let mut m = g.kd_max * (FRAC_1_PI * cos_n);
    if g.ks_max.max_element() > 0.0 {
        let cos_r = max_cos_in_cone(&g.rframe, &g.refl_cone, dirs);
        if cos_r > 0.0 {
            let lobe = (g.n_max + 2.0) * (0.5 * FRAC_1_PI) * cos_r.powf(g.n_min);
            m += g.ks_max * (lobe * cos_n);
        }
    }
    m += super::microfacet_bound::bound_microfacet(g, dirs);
    m.max(back)
}

/// Upper bound of `M·G` (RGB, per unit light intensity) over all member pairs
/// of gather cluster `g` and a light cluster of `kind` with box `lb` and normal
/// cone `lcone` (`lframe`: the frame about its axis; `lslab`: the lights'
/// slab along that axis, see [`crate::cut::refine::CutNode::slab`]). `clamp2`
/// is the squared VPL clamp distance when every light of the cluster is a
/// VPL, else 0.
///
/// The cosines' numerators are capped by slabs as well as boxes: along the
/// gather axis `a`, `a·(y − x) ≤ max a·y − g.slab[0]`, with `max a·y` over
/// the lights from their box and slab ([`slab_along`]); along the light axis
/// `b`, `b·(x − y) ≤ max b·x − lslab[0]` likewise. For clusters on one
/// surface not aligned with the world axes (a rotated box's face: its boxes
/// stick out of the plane, its slabs do not), this is what tells that lights
/// behind a surface, or on it, give nothing.
#[allow(clippy::too_many_arguments)]
#[inline]
pub fn bound_pair(
    g: &GatherBound,
    kind: LightKind,
    lb: &Aabb,
    lcone: &Cone,
    lframe: &CosFrame,
    lslab: [f32; 2],
    clamp2: f32,
) -> Vec3 {
    match kind {
        LightKind::Directional => bound_material(g, lb),
        LightKind::Omni | LightKind::Oriented => {
            let dirs = lb.minus(&g.bounds);
            let (a, b) = (g.normal_cone.axis, lcone.axis);
            let ly = slab_along(a, b, lslab, lb);
            let m = bound_material_capped(g, &dirs, ly[1] - g.slab[0], g.slab[1] - ly[0]);
            if m == Vec3::ZERO {
                return Vec3::ZERO;
            }
            let mut geo = 1.0;
            if kind == LightKind::Oriented {
                // Directions from the lights to the gather points: −D.
                // A cone of half-angle ≥ 90° admits every direction within 90° of its axis: no bound.
                if lcone.cos_half > 0.0 {
                    let back = g.bounds.minus(lb);
                    let gx = slab_along(b, a, g.slab, &g.bounds);
                    geo = widen_by_cone(lframe.max_cos_signed_in_box_capped(&back, gx[1] - lslab[0]), lcone);
                }
                if geo <= 0.0 {
                    return Vec3::ZERO;
                }
            }
            let d2 = lb.distance_squared_box(&g.bounds).max(clamp2);
            if d2 <= 0.0 {
                return Vec3::INFINITY;
            }
            m * (geo / d2)
        }
    }
}

/// The bounding sphere of a gather cluster's box (centre, radius) for
/// [`point_bounds`]: the radius is the box's half-diagonal with a
/// margin for the float error of the centre.
#[inline]
pub fn gather_sphere(g: &GatherBound) -> (Vec3, f32) {
    let c = g.bounds.center();
    let r = 0.5 * g.bounds.extent().length();
    (c, r * (1.0 + 1e-5) + 1e-6 * c.abs().max_element())
}

/// `cos(max(0, θ − δ))` from `cos θ = c` and the cosine `cd` and sine `sd`
/// of `δ` (`sd < 0`: δ beyond π, and the result is 1), plus an absolute
/// margin of 1e-4 for the float error of the cosines, clamped to [0, 1].
#[inline(always)]
pub fn cos_less(c: f32, cd: f32, sd: f32) -> f32 {
    if c >= cd || sd < 0.0 {
        return 1.0;
    }
    let s = ((1.0 - c) * (1.0 + c)).max(0.0).sqrt();
    (c * cd + s * sd + 1e-4).clamp(0.0, 1.0)
}

/// Bound factors of `M·G` (per unit intensity) of one point light of `kind`
/// (omni or oriented, at `p` with unit normal `normal`; `clamp2` its
/// squared clamp distance, 0 if it is not a VPL) over gather cluster `g`,
/// whose members reflect and transmit diffusely only (no glossy or
/// microfacet lobe: [`crate::cut::wide_bound::wide_applies`]), from the
/// cluster's bounding sphere `(c, r)` ([`gather_sphere`]) instead of its
/// box: `(front, back)` with `M·G ≤ max(kd_max · front, kt_max · back) / π`
/// channel by channel, or `None` when the light lies in the sphere (bound
/// it with [`bound_pair`]). Cheaper than [`bound_pair`] for a light that is
/// a point; what bounding a small light cluster member by member
/// (`cut::refine`) sums, four lights at a time
/// ([`crate::cut::wide_bound::point_bounds4`], the same arithmetic).
///
/// Seen from the light, at distance `d` from the centre, the sphere spans a
/// cone of half-angle `α` (`sin α = r/d`) about the direction `u` to the
/// centre, and every direction between a member and the light lies in it.
/// So the light's cosine is at most the cosine of its normal's angle to
/// `−u` less `α`; a gather normal's cosine, at most that of the normal
/// cone's axis' angle to `u` less `α` and the cone's half-angle `β`
/// ([`cos_less`] with `δ = α + β`; below the surface, to `−u`); the distance
/// at least `d − r` (raised to the clamp distance for a VPL; a spot factor
/// is at most 1).
#[inline]
pub fn point_bounds(
    g: &GatherBound,
    (c, r): (Vec3, f32),
    kind: LightKind,
    p: Vec3,
    normal: Vec3,
    clamp2: f32,
) -> Option<(f32, f32)> {
    let v = p - c;
    let d = (v.x * v.x + v.y * v.y + v.z * v.z).sqrt();
    let dmin = (d - r) * (1.0 - 1e-5);
    if dmin.is_nan() || dmin <= 0.0 {
        return None;
    }
    let u = Vec3::new(v.x / d, v.y / d, v.z / d);
    let sa = (r / d).min(1.0);
    let ca = ((1.0 - sa) * (1.0 + sa)).max(0.0).sqrt();
    let cos_l = if kind == LightKind::Oriented {
        let ct = 0.0 - (normal.x * u.x + normal.y * u.y + normal.z * u.z);
        cos_less(ct, ca, sa)
    } else {
        1.0
    };
    let a = g.normal_cone.axis;
    let cb = g.normal_cone.cos_half;
    let sb = ((1.0 - cb) * (1.0 + cb)).max(0.0).sqrt();
    let (cd, sd) = (cb * ca - sb * sa, sb * ca + cb * sa);
    let cg = a.x * u.x + a.y * u.y + a.z * u.z;
    let gfac = cos_l / (dmin * dmin).max(clamp2);
    Some((cos_less(cg, cd, sd) * gfac, cos_less(0.0 - cg, cd, sd) * gfac))
}

/// The `M·G` bound of [`point_bounds`]' factors for cluster `g`.
#[inline(always)]
pub fn point_bound_value(g: &GatherBound, (front, back): (f32, f32)) -> Vec3 {
    let m = g.kd_max * (FRAC_1_PI * front);
    if g.kt_max.max_element() > 0.0 {
        m.max(g.kt_max * (FRAC_1_PI * back))
    } else {
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lights::Light;
    use crate::math::{sample_uniform_sphere, Rng, Vec2};
    use crate::scene::material::SurfaceBsdf;
    use crate::shade::eval_mg;

    fn rand_dir(rng: &mut Rng) -> Vec3 {
        sample_uniform_sphere(Vec2::new(rng.next_f32(), rng.next_f32()))
    }
    fn rand_in(rng: &mut Rng, c: Vec3, r: f32) -> Vec3 {
        c + Vec3::new(rng.next_f32() - 0.5, rng.next_f32() - 0.5, rng.next_f32() - 0.5) * (2.0 * r)
    }

    #[derive(Clone, Copy, Debug)]
    enum Mat {
        Diffuse,
        Glossy,
        Both,
        Translucent,
    }

    fn rand_bsdf(rng: &mut Rng, m: Mat) -> SurfaceBsdf {
        let kd = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let ks = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
        let n = [1.0, 5.0, 20.0, 100.0, 1000.0][(rng.next_u32() % 5) as usize] * (0.5 + rng.next_f32());
        match m {
            Mat::Diffuse => SurfaceBsdf::reflective(kd, Vec3::ZERO, 0.0),
            Mat::Glossy => SurfaceBsdf::reflective(Vec3::ZERO, ks, n),
            Mat::Both => SurfaceBsdf::reflective(kd * 0.5, ks * 0.5, n),
            Mat::Translucent => SurfaceBsdf {
                kt: ks * 0.5,
                ..SurfaceBsdf::reflective(kd * 0.5, Vec3::ZERO, 0.0)
            },
        }
    }

    /// Random gather cluster (1–4 points near a centre) and random light
    /// cluster (1–6 lights); the bound must cover every member pair.
    fn check(kind: LightKind, mat: Mat, cases: usize, seed: u64, max_gather: u32) {
        let mut rng = Rng::new(seed, kind as u64, mat as u64);
        let mut worst = 0.0f32;
        let (mut sphere_cases, mut sphere_worst) = (0u64, 0.0f32);
        let (sphere_cases, sphere_worst) = (&mut sphere_cases, &mut sphere_worst);
        for case in 0..cases {
            // Only clusters of VPLs (oriented) are clamped.
            let clamp2 = if kind == LightKind::Oriented && rng.next_f32() < 0.3 {
                rng.next_f32() * 0.05
            } else {
                0.0
            };
            // Gather points.
            let gc = rand_in(&mut rng, Vec3::ZERO, 1.0);
            let gr = if max_gather == 1 || rng.next_f32() < 0.3 {
                0.0
            } else {
                rng.next_f32() * 0.3
            };
            let ng = 1 + rng.next_u32() % max_gather;
            let base_n = rand_dir(&mut rng);
            let mut gps = Vec::new();
            let mut gb: Option<GatherBound> = None;
            for _ in 0..ng {
                let p = rand_in(&mut rng, gc, gr);
                let n = (base_n + rand_dir(&mut rng) * (rng.next_f32() * 0.5)).normalize();
                let mut wo = rand_dir(&mut rng);
                if wo.dot(n) < 0.0 {
                    wo = -wo;
                }
                let refl = (2.0 * n.dot(wo) * n - wo).normalize();
                let b = rand_bsdf(&mut rng, mat);
                let one = GatherBound::point(p, n, refl, &b);
                gb = Some(match gb {
                    None => one,
                    Some(g) => g.union(&one),
                });
                gps.push((p, n, wo, b));
            }
            let gb = gb.unwrap();
            // Lights.
            let lc = rand_in(&mut rng, Vec3::ZERO, 2.0);
            let lr = rng.next_f32() * [0.0, 0.1, 0.5, 2.0][(rng.next_u32() % 4) as usize];
            let nl = 1 + rng.next_u32() % 6;
            let base_ln = rand_dir(&mut rng);
            let spread = rng.next_f32();
            let mut lb = Aabb::EMPTY;
            let mut cone: Option<Cone> = None;
            let mut lights = Vec::new();
            for _ in 0..nl {
                let l = match kind {
                    LightKind::Omni => Light::omni(rand_in(&mut rng, lc, lr), Vec3::ONE),
                    LightKind::Oriented => {
                        let n = (base_ln + rand_dir(&mut rng) * spread).normalize();
                        Light::oriented(rand_in(&mut rng, lc, lr), n, Vec3::ONE, clamp2 > 0.0)
                    }
                    LightKind::Directional => {
                        let d = (base_ln + rand_dir(&mut rng) * spread * 0.5).normalize();
                        Light::directional(d, Vec3::ONE)
                    }
                };
                lb = lb.grow(l.position);
                let c = if kind == LightKind::Oriented {
                    Cone::direction(l.normal)
                } else {
                    Cone::SPHERE
                };
                cone = Some(match cone {
                    None => c,
                    Some(k) => k.union(c),
                });
                lights.push(l);
            }
            let cone = cone.unwrap();
            let lslab = lights.iter().fold([f32::INFINITY, f32::NEG_INFINITY], |s, l| {
                let t = cone.axis.dot(l.position);
                [s[0].min(t), s[1].max(t)]
            });
            let bound = bound_pair(&gb, kind, &lb, &cone, &CosFrame::new(cone.axis), lslab, clamp2);
            // Point lights against a diffuse cluster: the sphere bound, light by light.
            if kind != LightKind::Directional && matches!(mat, Mat::Diffuse | Mat::Translucent) {
                let sphere = gather_sphere(&gb);
                for l in &lights {
                    let c = if l.is_vpl { clamp2 } else { 0.0 };
                    let Some(f) = point_bounds(&gb, sphere, kind, l.position, l.normal, c) else {
                        continue;
                    };
                    let sb = point_bound_value(&gb, f);
                    *sphere_cases += 1;
                    for &(p, n, wo, b) in &gps {
                        let exact = eval_mg(p, n, wo, &b, l, kind, clamp2).0;
                        assert!(
                            exact.cmple(sb * (1.0 + 1e-4) + Vec3::splat(1e-7)).all(),
                            "case {case} {kind:?} {mat:?}: exact {exact} > sphere bound {sb}\n gather {p} n {n} {b:?}\n light {l:?}\n gb {gb:?}"
                        );
                        if sb.max_element() > 0.0 {
                            *sphere_worst = sphere_worst.max(exact.max_element() / sb.max_element());
                        }
                    }
                }
            }
            for &(p, n, wo, b) in &gps {
                for l in &lights {
                    let exact = eval_mg(p, n, wo, &b, l, kind, clamp2).0;
                    let ok = exact.cmple(bound * (1.0 + 1e-4) + Vec3::splat(1e-7)).all();
                    if !ok {
                        let dirs = lb.minus(&gb.bounds);
                        let back = gb.bounds.minus(&lb);
                        let c = cone;
                        let wi = (l.position - p).normalize();
                        eprintln!("cos_n exact {} bound {} | cos_phi exact {} bound {} (maxcos {}, cone {:?} contains {}) | d2 exact {} bound {}",
                            n.dot(wi), widen_by_cone(max_cos_in_box(gb.normal_cone.axis, &dirs), &gb.normal_cone),
                            -l.normal.dot(wi), widen_by_cone(max_cos_in_box(c.axis, &back), &c), max_cos_in_box(c.axis, &back), c, c.contains(l.normal),
                            (l.position - p).length_squared(), lb.distance_squared_box(&gb.bounds));
                    }
                    assert!(
                        ok,
                        "case {case} {kind:?} {mat:?}: exact {exact} > bound {bound}\n gather {p} n {n} wo {wo} {b:?}\n light {l:?}\n gb {gb:?} lb {lb:?}"
                    );
                    if bound.max_element() > 0.0 && bound.is_finite() {
                        worst = worst.max(exact.max_element() / bound.max_element());
                    }
                }
            }
        }
        // The bound must also be reasonably tight somewhere (the test can fail both ways).
        assert!(
            worst > 0.5,
            "{kind:?} {mat:?}: bound never within 2x of exact (worst ratio {worst})"
        );
        if kind != LightKind::Directional && matches!(mat, Mat::Diffuse | Mat::Translucent) {
            assert!(
                *sphere_cases > cases as u64 / 2 && *sphere_worst > 0.5,
                "{kind:?} {mat:?}: {sphere_cases} sphere cases, worst ratio {sphere_worst}"
            );
        }
    }

    #[test]
    fn bound_is_conservative_for_random_lightcuts_points() {
        for kind in LightKind::ALL {
            for mat in [Mat::Diffuse, Mat::Glossy, Mat::Both, Mat::Translucent] {
                check(kind, mat, 100_000, 11, 1);
            }
        }
    }

    #[test]
    fn bound_is_conservative_for_random_gather_clusters() {
        for kind in LightKind::ALL {
            for mat in [Mat::Diffuse, Mat::Glossy, Mat::Both, Mat::Translucent] {
                check(kind, mat, 100_000, 12, 4);
            }
        }
    }

    /// The signed bound covers the signed cosine of every vector of the box,
    /// is never far above the box corners' largest cosine when the box lies
    /// behind the plane (so the test can fail both ways), and widened by a
    /// cone covers every axis of the cone.
    #[test]
    fn signed_max_cos_covers_boxes_behind_and_in_front() {
        let mut rng = Rng::new(98, 0, 0);
        let (mut behind, mut zero_after_widening) = (0, 0);
        for _ in 0..50_000 {
            let a = rand_dir(&mut rng);
            let c = rand_in(&mut rng, Vec3::ZERO, 2.0);
            let r = rng.next_f32();
            let b = Aabb::point(rand_in(&mut rng, c, r)).grow(rand_in(&mut rng, c, r));
            let f = CosFrame::new(a);
            let bound = f.max_cos_signed_in_box(&b);
            assert!((-1.0..=1.0).contains(&bound));
            let cone = Cone {
                axis: a,
                cos_half: 1.0 - rng.next_f32() * rng.next_f32(),
            };
            let widened = max_cos_in_cone(&f, &cone, &b);
            let mut best = -1.0f32;
            for k in 0..16 {
                let t = if k < 8 {
                    // The corners, where a behind-the-plane box's largest cosine often is.
                    Vec3::new((k & 1) as f32, ((k >> 1) & 1) as f32, ((k >> 2) & 1) as f32)
                } else {
                    Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32())
                };
                let v = (b.min + (b.max - b.min) * t).normalize();
                let cos = a.dot(v);
                best = best.max(cos);
                assert!(cos <= bound + 1e-5, "{cos} > {bound}");
                // Any axis of the cone: rotate a towards v by up to the half-angle.
                let beta = cone.cos_half.clamp(-1.0, 1.0).acos() * rng.next_f32();
                let perp = (v - a * a.dot(v)).normalize_or_zero();
                let axis = (a * beta.cos() + perp * beta.sin()).normalize();
                assert!(
                    axis.dot(v) <= widened + 1e-5,
                    "cone axis cos {} > {widened}",
                    axis.dot(v)
                );
            }
            if bound < 0.0 {
                behind += 1;
                assert!(bound <= best * 0.5 || bound - best < 0.5, "{bound} far above {best}");
                if widened == 0.0 {
                    zero_after_widening += 1;
                }
            }
        }
        assert!(
            behind > 5_000 && zero_after_widening > 1_000,
            "{behind} {zero_after_widening}"
        );
    }

    #[test]
    fn max_cos_matches_brute_force_on_boxes() {
        let mut rng = Rng::new(99, 0, 0);
        for _ in 0..20_000 {
            let a = rand_dir(&mut rng);
            let c = rand_in(&mut rng, Vec3::ZERO, 2.0);
            let r = rng.next_f32();
            let b = Aabb::point(rand_in(&mut rng, c, r)).grow(rand_in(&mut rng, c, r));
            let bound = max_cos_in_box(a, &b);
            for _ in 0..8 {
                let t = Vec3::new(rng.next_f32(), rng.next_f32(), rng.next_f32());
                let p = b.min + (b.max - b.min) * t;
                let cos = a.dot(p.normalize()).max(0.0);
                assert!(cos <= bound + 1e-5, "{cos} > {bound}");
            }
        }
    }
}
