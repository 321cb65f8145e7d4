//! Gather points (algorithms.md §4): the camera samples of a pixel, stratified
//! over the pixel (anti-aliasing) and over the lens (depth of field), each with
//! a strength `S`; a pixel's strengths sum to 1 (box filter one pixel wide).
//!
//! Samples: a Hammersley set of `K` points (film: (i+½)/K and the base-2
//! radical inverse; lens: radical inverses in bases 3 and 5), Cranley–Patterson
//! rotated by the pixel's own random offset, so every pixel is stratified and
//! the sample set depends only on (seed, pixel).
//!
//! Specular surfaces (mirrors, glass; `scene::material::Specular`) cannot be
//! bounded, so a camera path continues through them: at a mirror it reflects,
//! at a dielectric it reflects or refracts with the Fresnel probability, up to
//! `specular_depth` specular bounces; its throughput (the mirror's reflectance,
//! the glass's tint) multiplies the BSDF of the surface where it ends, so the
//! gather point and every bound see the attenuated reflectances. A path that
//! leaves the scene sees the environment light, if any. A path still on a
//! specular surface after `specular_depth` bounces is dropped (it adds nothing).
//! Glossy lobes at least as sharp as [`GLOSSY_FOLLOW_EXPONENT`] are followed
//! too, stochastically: see [`follow_specular`]. In [`points_for_pixel`] a
//! camera sample's first such lobe splits the path instead: the surface
//! gathers with its other terms and [`SHARP_LOBE_SAMPLES`] directions of the
//! lobe are followed as well, each ending in a gather point of the sample's
//! strength (a clear coat's reflections no longer come from one path in ten).
//! Where a followed lobe leaves a surface, points on the emitters are
//! sampled as well (next-event estimation), and the power heuristic weighs
//! them against the lobe's own directions meeting an emitter (multiple
//! importance sampling, docs/accuracy.md); at the split the emission the lobe
//! sees directly is estimated apart with many of both ([`lobe_emission`]), so
//! a glossy metal mirrors an area light smoothly instead of in a few of its
//! samples.

use crate::accel::{offset_ray_origin, segment_meets_box, Accel, Hit, Segment};
use crate::math::{luminance, radical_inverse, sample_phong_lobe, Aabb, Frame, Rng, Vec2, Vec3};
use crate::scene::material::Specular;
use crate::scene::material::SurfaceBsdf;
use crate::scene::microfacet::MicrofacetAt;
use crate::scene::surface::SurfacePoint;
use crate::scene::Scene;

/// Random-number stream of pixel sampling.
pub const STREAM_PIXEL: u64 = 3;

/// A camera sample that hit a surface: everything needed to shade it.
#[repr(C)]
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GatherPoint {
    /// Position.
    pub position: Vec3,
    /// Unit geometric normal, on the viewer's side.
    pub ng: Vec3,
    /// Unit shading normal, on the viewer's side.
    pub ns: Vec3,
    /// Unit direction towards the viewer.
    pub wo: Vec3,
    /// Mirror reflection of `wo` about `ns` (axis of the glossy lobe).
    pub refl: Vec3,
    /// The BSDF here.
    pub bsdf: SurfaceBsdf,
    /// Strength `S` (the sample's share of its pixel's filter weight).
    pub strength: f32,
    /// Radiance emitted towards the viewer (an area light seen directly).
    pub emitted: Vec3,
}

/// The light a pixel's camera paths saw directly: the points' emission,
/// weighted by strength.
pub fn emitted(points: &[GatherPoint]) -> Vec3 {
    points.iter().map(|p| p.emitted * p.strength).sum()
}

impl GatherPoint {
    /// True if the BSDF can reflect anything (points that cannot only add emission).
    pub fn reflects(&self) -> bool {
        self.bsdf.scatters()
    }
    /// A sample that only adds `emitted` (a camera path that left the scene and saw the environment).
    pub fn emission_only(emitted: Vec3, strength: f32) -> Self {
        GatherPoint {
            position: Vec3::ZERO,
            ng: Vec3::Z,
            ns: Vec3::Z,
            wo: Vec3::Z,
            refl: Vec3::Z,
            bsdf: SurfaceBsdf::reflective(Vec3::ZERO, Vec3::ZERO, 0.0),
            strength,
            emitted,
        }
    }
}

/// Where a path followed through specular surfaces ends.
#[derive(Clone, Copy, Debug)]
pub enum PathEnd {
    /// On a surface that gathers light: `wo` points back along the path;
    /// `bsdf` is the BSDF there with the path's throughput folded in (and
    /// without a sharp glossy lobe the path may have been continued through
    /// instead); `emitted` is the emission seen on the way, weighted.
    Surface {
        /// The surface.
        sp: SurfacePoint,
        /// Unit direction back along the path.
        wo: Vec3,
        /// The BSDF to gather with.
        bsdf: SurfaceBsdf,
        /// Emission seen along the path, this surface's included.
        emitted: Vec3,
    },
    /// The path left the scene; `radiance` is the environment's, already
    /// attenuated, plus any emission seen on the way.
    Escaped {
        /// Radiance arriving along the path.
        radiance: Vec3,
    },
}

/// Glossy lobes at least this sharp (Phong exponent) are not gathered but
/// followed by the camera path (see [`follow_specular`]). Their peaks are too
/// narrow for the bounds: a lobe of exponent `n` peaks at `(n+2)/(2π)`, so a
/// cluster whose mirror-direction cone is wider than the lobe must be refined
/// down to single lights, and VPLs reflected in it show as spots.
pub const GLOSSY_FOLLOW_EXPONENT: f32 = 100.0;

/// Version of the camera paths' sampling: what [`points_for_pixel`] draws
/// for a pixel and seed (which random numbers choose what, where a path
/// splits, how the emission a lobe sees is estimated). A Precomputed MDLC
/// cache's cuts index the gather points its precompute drew, and a render
/// from it draws them again, so the version is part of the cache's key
/// (`precomputed::cache_key`): bump it with any change to those points, or
/// a cache from an older build would be read against other points. 2: the
/// split's emission sampled apart ([`lobe_emission`]), next-event
/// estimation at chosen lobes. 3: its points of next-event estimation
/// take their shadow rays by roulette ([`NEE_ROULETTE`]), and a shadow ray
/// of next-event estimation through a socket box makes the pixel
/// conditional (before, a kept point could hold emission that content of
/// another filling hides); a conditional record's points hash leaves out
/// their emission.
pub const CAMERA_PATHS_VERSION: u32 = 3;

/// Directions a camera sample's first followed (sharp) glossy lobe is
/// sampled in: each is a further leg of the path and ends in its own gather
/// point (of the sample's strength, carrying its share of the lobe). Two
/// made Country Kitchen's HDR-FLIP (1/4 size) 0.168 against 0.170 with one
/// while the legs also carried the emission the lobe sees; since
/// [`lobe_emission`] estimates that apart, two are no better than one
/// (0.167 against 0.166) for 20% more gather points (docs/accuracy.md).
pub const SHARP_LOBE_SAMPLES: usize = 1;

/// Follow the ray `origin + t·dir` through at most `max_bounces` specular
/// bounces (the first hit counts as bounce 0). Mirrors and dielectrics are
/// followed always; a glossy lobe of exponent ≥ `glossy_follow` is followed
/// by sampling it, with probability `p_g = lum(ks)/lum(kd + ks + kt)` (at
/// least 0.1 when the surface also has a diffuse term), and otherwise the
/// path ends there and gathers with the other terms divided by `1 − p_g`:
/// together an unbiased estimate of the whole BSDF. `None` when the path
/// dies: a specular surface after `max_bounces`, a sampled direction below
/// the surface, or zero throughput.
pub fn follow_specular(
    scene: &Scene,
    accel: &Accel,
    origin: Vec3,
    dir: Vec3,
    max_bounces: u32,
    glossy_follow: f32,
    rng: &mut Rng,
) -> Option<PathEnd> {
    let start = Leg {
        origin,
        dir,
        throughput: Vec3::ONE,
        bounces: max_bounces,
        emitted: Vec3::ZERO,
        first: FirstEmission::Full,
    };
    follow_path(
        scene,
        accel,
        start,
        glossy_follow,
        rng,
        &[],
        &mut Watched::default(),
        &mut 0,
        None,
    )
}

/// A camera path's leg still to follow: from `origin` along `dir`, carrying
/// `throughput`, with at most `bounces` more specular bounces.
#[derive(Clone, Copy, Debug)]
struct Leg {
    origin: Vec3,
    dir: Vec3,
    throughput: Vec3,
    bounces: u32,
    /// Radiance already gathered for the path (the leg's share of the
    /// emission the split's lobe sees, [`lobe_emission`]), added to its
    /// end's emission.
    emitted: Vec3,
    /// How emission met by the leg's first segment counts.
    first: FirstEmission,
}

/// How a leg counts the emission (emitters, the environment) that its first
/// segment meets.
#[derive(Clone, Copy, Debug)]
enum FirstEmission {
    /// In full (a camera ray).
    Full,
    /// Weighted against one sample of next-event estimation: the leg's
    /// direction was drawn from a sharp lobe with this density.
    Weighed(f32),
    /// Not at all: [`lobe_emission`] estimated it for the split the leg leaves.
    Skip,
}

/// [`follow_specular`] from `leg`, also setting `*crossed` when a segment of
/// the path (up to its hit, or to infinity) meets one of `boxes` (Precomputed
/// MDLC's socket boxes: the path may see socket content). With `fork` given, the first
/// surface that has a followed (sharp) glossy lobe *splits* the path instead
/// of choosing between the lobe and the other terms: the path ends there
/// gathering with the other terms at full weight (no gather point when there
/// are none), and [`SHARP_LOBE_SAMPLES`] stratified directions of the lobe
/// are stored in `fork` as further legs to follow, each with a share of the
/// lobe and of the emission the lobe sees directly ([`lobe_emission`]); at
/// most one split per camera sample. Every part is then estimated by every sample:
/// with the choice, a near-mirror coat over a diffuse base (pbrt's
/// `coateddiffuse` at roughness 0.001) reflected the lights with about one
/// path of the pixel's eight, at ten times the weight, as speckles.
#[allow(clippy::too_many_arguments)]
fn follow_path(
    scene: &Scene,
    accel: &Accel,
    leg: Leg,
    glossy_follow: f32,
    rng: &mut Rng,
    boxes: &[Aabb],
    crossed: &mut Watched,
    touched: &mut u128,
    mut fork: Option<&mut [Option<Leg>; SHARP_LOBE_SAMPLES]>,
) -> Option<PathEnd> {
    let Leg {
        mut origin,
        mut dir,
        mut throughput,
        bounces: max_bounces,
        mut emitted,
        mut first,
    } = leg;
    if throughput.max_element() <= 0.0 {
        // Only next-event estimation's light is left (the lobe's sample fell below the surface).
        return escaped(emitted);
    }
    for bounce in 0..=max_bounces {
        let seen = std::mem::replace(&mut first, FirstEmission::Full);
        let hit = accel.intersect(origin, dir, 0.0, f32::INFINITY);
        watch(boxes, crossed, origin, dir, hit.as_ref());
        let Some(hit) = hit else {
            let mut radiance = emitted;
            if !matches!(seen, FirstEmission::Skip) {
                radiance += environment_radiance(scene, dir) * throughput;
            }
            return escaped(radiance);
        };
        let sp = SurfacePoint::from_hit(scene, &hit);
        *touched |= material_bit(sp.material);
        let wo = -dir;
        let kind = scene.materials[sp.material as usize].specular_kind;
        if kind != Specular::None {
            let b = sp.specular_bounce(kind, wo, rng.next_f32())?;
            throughput *= b.weight;
            origin = b.origin;
            dir = b.dir;
        } else {
            let e = sp.emitted(scene, wo);
            if e.max_element() > 0.0 {
                let w = match seen {
                    FirstEmission::Full => 1.0,
                    FirstEmission::Weighed(pdf) => lobe_hit_weight(accel, &sp, hit.prim, wo, origin, pdf),
                    FirstEmission::Skip => 0.0,
                };
                emitted += e * throughput * w;
            }
            let mut bsdf = sp.bsdf(scene);
            // A microfacet lobe as sharp as a Phong lobe of exponent `glossy_follow`
            // (the same peak, α = sqrt(2/(n+2))) is followed too.
            let follow_alpha = (2.0 / (glossy_follow + 2.0)).sqrt();
            let (ns, ng) = if sp.ng.dot(wo) < 0.0 {
                (-sp.ns, -sp.ng)
            } else {
                (sp.ns, sp.ng)
            };
            let sharp_mf = bsdf.mf.present() && bsdf.mf.alpha_max() <= follow_alpha;
            let sharp = sharp_mf || (bsdf.ks.max_element() > 0.0 && bsdf.exponent >= glossy_follow);
            let lobe_albedo = match (sharp, sharp_mf) {
                (false, _) => 0.0,
                (true, true) => luminance(bsdf.mf.albedo_hint(ns, wo)),
                (true, false) => luminance(bsdf.ks),
            };
            let p_g = if !sharp {
                0.0
            } else {
                let rest = luminance(bsdf.kd) + luminance(bsdf.kt) + if sharp_mf { luminance(bsdf.ks) } else { 0.0 };
                if rest <= 0.0 {
                    1.0
                } else {
                    (lobe_albedo / (rest + lobe_albedo)).clamp(0.1, 0.9)
                }
            };
            if let (true, Some(slots)) = (p_g > 0.0, fork.as_deref_mut()) {
                // Split: the lobe's directions become the further legs (each
                // with its share of the lobe), the emission the lobe sees
                // directly is estimated here (`lobe_emission`), the other
                // terms gather here at full weight.
                let lobe = LobeAt::leaving(&sp, ng, ns, wo, &bsdf, sharp_mf);
                let samples = emission_samples(lobe_albedo * luminance(throughput));
                let direct = lobe_emission(scene, accel, &lobe, samples, rng, boxes, crossed) * throughput;
                let k = slots.len() as f32;
                for (i, slot) in slots.iter_mut().enumerate() {
                    let sampled = lobe.sample(Vec2::new((i as f32 + rng.next_f32()) / k, rng.next_f32()));
                    if sampled.is_some() || direct.max_element() > 0.0 {
                        let (wi, weight) = sampled.unwrap_or((ns, Vec3::ZERO));
                        *slot = Some(Leg {
                            origin: lobe.from,
                            dir: wi,
                            throughput: throughput * weight / k,
                            bounces: max_bounces - bounce,
                            emitted: direct / k,
                            first: FirstEmission::Skip,
                        });
                    }
                }
                if p_g >= 1.0 {
                    // Nothing but the lobe: no gather point here.
                    return escaped(emitted);
                }
                if sharp_mf {
                    bsdf.mf = crate::scene::material::MicrofacetLobe::NONE;
                } else {
                    bsdf.ks = Vec3::ZERO;
                }
                bsdf.scale(throughput);
                return Some(PathEnd::Surface { sp, wo, bsdf, emitted });
            }
            if p_g > 0.0 && rng.next_f32() < p_g {
                let u_lobe = Vec2::new(rng.next_f32(), rng.next_f32());
                let lobe = LobeAt::leaving(&sp, ng, ns, wo, &bsdf, sharp_mf);
                let u = [rng.next_f32(), rng.next_f32(), rng.next_f32()];
                emitted += next_event(scene, accel, &lobe, u, None, boxes, crossed) * (throughput / p_g);
                let Some((wi, weight)) = lobe.sample(u_lobe) else {
                    return escaped(emitted);
                };
                first = FirstEmission::Weighed(lobe.eval(wi).1);
                throughput *= weight / p_g;
                origin = lobe.from;
                dir = wi;
            } else {
                if p_g > 0.0 {
                    let w = 1.0 / (1.0 - p_g);
                    if sharp_mf {
                        bsdf.mf = crate::scene::material::MicrofacetLobe::NONE;
                        bsdf.ks *= w;
                    } else {
                        bsdf.ks = Vec3::ZERO;
                        bsdf.mf.tint *= w;
                    }
                    bsdf.kd *= w;
                    bsdf.kt *= w;
                }
                bsdf.scale(throughput);
                return Some(PathEnd::Surface { sp, wo, bsdf, emitted });
            }
        }
        if throughput.max_element() <= 0.0 {
            return escaped(emitted);
        }
    }
    escaped(emitted)
}

/// A path that ends with no surface to gather at: its emitted light, if any.
fn escaped(radiance: Vec3) -> Option<PathEnd> {
    (radiance.max_element() > 0.0).then_some(PathEnd::Escaped { radiance })
}

/// Power-heuristic weight of a strategy of density `a` against one of density `b`.
#[inline]
fn power_heuristic(a: f32, b: f32) -> f32 {
    let (a2, b2) = (a * a, b * b);
    if a2 + b2 > 0.0 && (a2 + b2).is_finite() {
        a2 / (a2 + b2)
    } else if a.is_infinite() {
        1.0
    } else {
        0.0
    }
}

/// What watching a pixel's rays for `boxes` (Precomputed MDLC's socket
/// boxes) found: whether one met a box, and, when asked for, each ray that
/// did with its result.
#[derive(Clone, Debug, Default)]
pub struct Watched {
    /// A ray met one of the boxes.
    pub crossed: bool,
    /// `Some`: every ray that met a box, in order, with what it found.
    pub log: Option<Vec<RayRecord>>,
}

impl Watched {
    /// Watching that logs every ray meeting a box.
    pub fn recording() -> Watched {
        Watched {
            crossed: false,
            log: Some(Vec::new()),
        }
    }
}

/// A ray of a camera path (or of its next-event or lobe estimates) that met
/// a socket box, and what it found: the closest hit, or for a shadow ray
/// whether it was blocked. Content lies inside its box, so a ray that meets
/// no box finds the same for every filling, and a pixel whose recorded rays
/// all find again what they found ([`replay_holds`]) draws the same numbers
/// and ends in the same gather points, bit for bit.
#[derive(Clone, Copy, Debug)]
pub struct RayRecord {
    origin: Vec3,
    dir: Vec3,
    /// A shadow ray's length (`NaN` for a closest-hit ray).
    tfar: f32,
    /// Closest hit: the triangle (`u64::MAX`: none), as recorded or as
    /// [`RayRecord::rebase_hits`] named it; shadow ray: 1 if blocked.
    found: u64,
    /// The closest hit's `t`, `u` and `v` bits.
    at: [u32; 3],
}

impl RayRecord {
    /// The closest hit's triangle as [`RayRecord::rebase_hits`] named it (as
    /// recorded, the scene triangle), if it was one.
    pub fn hit(&self) -> Option<u64> {
        (self.tfar.is_nan() && self.found != u64::MAX).then_some(self.found)
    }

    /// Name each recorded closest hit's triangle `t` by `name(t)` instead
    /// (for [`replay_holds`] with the same naming): e.g. a socket content's
    /// triangle by its index within the content, which does not move when
    /// another socket's content changes size.
    pub fn rebase_hits(rays: &mut [RayRecord], name: impl Fn(u32) -> u64) {
        for r in rays.iter_mut() {
            if let Some(t) = r.hit() {
                r.found = name(t as u32);
            }
        }
    }
}

/// True if every ray of `rays` finds in `accel` what it found when recorded,
/// its hits named by `name` as [`RayRecord::rebase_hits`] named them
/// (`u64::from` for rays not renamed).
pub fn replay_holds(accel: &Accel, rays: &[RayRecord], name: impl Fn(u32) -> u64) -> bool {
    rays.iter().all(|r| {
        if r.tfar.is_nan() {
            let hit = accel.intersect(r.origin, r.dir, 0.0, f32::INFINITY);
            let (found, at) = hit_record(hit.as_ref());
            let found = if found == u64::MAX { found } else { name(found as u32) };
            (found, at) == (r.found, r.at)
        } else {
            accel.blocked(r.origin, r.dir, r.tfar) as u64 == r.found
        }
    })
}

fn hit_record(hit: Option<&Hit>) -> (u64, [u32; 3]) {
    match hit {
        Some(h) => (u64::from(h.prim), [h.t.to_bits(), h.u.to_bits(), h.v.to_bits()]),
        None => (u64::MAX, [0; 3]),
    }
}

/// Note a closest-hit ray from `origin` along `dir` that found `hit`: it
/// crossed `boxes` if its segment up to the hit (or to infinity) meets one.
fn watch(boxes: &[Aabb], w: &mut Watched, origin: Vec3, dir: Vec3, hit: Option<&Hit>) {
    let (found, at) = hit_record(hit);
    let tfar = hit.map_or(f32::INFINITY, |h| h.t);
    note(boxes, w, Segment { origin, dir, tfar }, f32::NAN, found, at);
}

/// Note a shadow ray, the segment `origin + t·dir`, `t` in `(0, tfar)`, that
/// was `blocked` or not.
fn watch_shadow(boxes: &[Aabb], w: &mut Watched, origin: Vec3, dir: Vec3, tfar: f32, blocked: bool) {
    note(boxes, w, Segment { origin, dir, tfar }, tfar, blocked as u64, [0; 3]);
}

/// The two above: `seg` (up to what the ray found) crossed `boxes` if it
/// meets one; then, when asked for, its [`RayRecord`] (`tfar` as recorded).
fn note(boxes: &[Aabb], w: &mut Watched, seg: Segment, tfar: f32, found: u64, at: [u32; 3]) {
    if boxes.is_empty() || (w.crossed && w.log.is_none()) || !boxes.iter().any(|b| segment_meets_box(&seg, b)) {
        return;
    }
    w.crossed = true;
    if let Some(log) = &mut w.log {
        log.push(RayRecord {
            origin: seg.origin,
            dir: seg.dir,
            tfar,
            found,
            at,
        });
    }
}

/// A followed sharp lobe where a camera path leaves a surface: the ray
/// origin `from` (offset from the surface), the normals on the side of
/// `wo`, the surface's BSDF and whether the lobe is its microfacet lobe
/// (else its Phong lobe).
struct LobeAt<'a> {
    from: Vec3,
    ng: Vec3,
    ns: Vec3,
    bsdf: &'a SurfaceBsdf,
    /// The lobe at `ns` and `wo`.
    lobe: Lobe,
}

/// A [`LobeAt`]'s lobe with what its samples and evaluations share.
enum Lobe {
    Microfacet(MicrofacetAt),
    /// The Phong lobe's axis (the mirror direction of `wo`) and the frame about it.
    Phong(Vec3, Frame),
}

impl<'a> LobeAt<'a> {
    /// The lobe of `bsdf` at `sp`, with normals `ng`, `ns` turned to `wo`.
    /// What its samples and evaluations share is made once here (the
    /// emission a lobe sees takes up to 32 of each).
    fn leaving(sp: &SurfacePoint, ng: Vec3, ns: Vec3, wo: Vec3, bsdf: &'a SurfaceBsdf, microfacet: bool) -> Self {
        let lobe = if microfacet {
            Lobe::Microfacet(bsdf.mf.at(ns, wo))
        } else {
            let r = (2.0 * ns.dot(wo) * ns - wo).normalize();
            Lobe::Phong(r, Frame::from_z(r))
        };
        LobeAt {
            from: offset_ray_origin(sp.position, ng),
            ng,
            ns,
            bsdf,
            lobe,
        }
    }

    /// A direction drawn from the lobe with its weight `f·cos θ / pdf`;
    /// `None` below the surface (by either normal).
    fn sample(&self, u: Vec2) -> Option<(Vec3, Vec3)> {
        let (bsdf, ns) = (self.bsdf, self.ns);
        let sampled = match &self.lobe {
            // Sample the visible normals: f·cos θ/pdf = F·G/G1.
            Lobe::Microfacet(at) => bsdf.mf.sample_at(at, u),
            // Sample the lobe about the mirror direction: pdf (n+1)/(2π)·cos^n α,
            // so f·cos θ/pdf = ks·(n+2)/(n+1)·cos θ.
            Lobe::Phong(_, frame) => {
                let wi = frame.to_world(sample_phong_lobe(u, bsdf.exponent));
                let cos_i = ns.dot(wi);
                (cos_i > 0.0).then(|| (wi, bsdf.ks * ((bsdf.exponent + 2.0) / (bsdf.exponent + 1.0) * cos_i)))
            }
        };
        sampled.filter(|(wi, _)| ns.dot(*wi) > 0.0 && wi.dot(self.ng) > 0.0)
    }

    /// `(f·cos θ, pdf)` of the lobe alone for light direction `wi`: its
    /// value and the solid-angle density with which [`LobeAt::sample`]
    /// draws `wi`.
    fn eval(&self, wi: Vec3) -> (Vec3, f32) {
        let (bsdf, ns) = (self.bsdf, self.ns);
        match &self.lobe {
            Lobe::Microfacet(at) => (bsdf.mf.eval_m_at(at, wi), bsdf.mf.pdf_at(at, wi)),
            &Lobe::Phong(r, _) => {
                let (cos_a, cos_i) = (r.dot(wi), ns.dot(wi));
                if cos_a <= 0.0 || cos_i <= 0.0 {
                    return (Vec3::ZERO, 0.0);
                }
                let lobe = cos_a.powf(bsdf.exponent) * (0.5 / std::f32::consts::PI);
                (
                    bsdf.ks * ((bsdf.exponent + 2.0) * lobe * cos_i),
                    (bsdf.exponent + 1.0) * lobe,
                )
            }
        }
    }
}

/// Most directions of a split's lobe that [`lobe_emission`] traces for the
/// emission the lobe sees directly, and as many points of next-event
/// estimation: for a lobe of albedo 1 (see [`emission_samples`]). One
/// closest-hit ray each, against the few hundred shadow rays of the legs'
/// gather points: Country Kitchen's steel splashback and hood (a GGX metal
/// of α 0.08) mirror a window crossed by glazing bars, and with only the two
/// legs' directions every pixel showed the window or a bar at random.
pub const LOBE_EMISSION_SAMPLES: usize = 16;

/// [`lobe_emission`]'s points of next-event estimation whose unoccluded
/// contribution (per unit throughput) is below this share of the brightest
/// emitter's radiance trace their shadow ray by Russian roulette, with
/// probability in proportion to the contribution (unbiased: a traced one
/// is divided by it). A sharp lobe's points mostly lie far outside it and
/// contribute next to nothing; a point in the lobe that sees a light is
/// always traced.
pub const NEE_ROULETTE: f32 = 0.01;

/// Fewest directions (and points) [`lobe_emission`] takes.
pub const MIN_LOBE_EMISSION_SAMPLES: usize = 1;

/// Directions and points [`lobe_emission`] takes for a lobe of albedo
/// `albedo` (the luminance of its reflectance at the view direction, times
/// the path's throughput): in proportion, from [`MIN_LOBE_EMISSION_SAMPLES`]
/// for a clear coat's few percent to [`LOBE_EMISSION_SAMPLES`] for a white
/// metal (Country Kitchen's steel: 9). A weak lobe's emission is a small
/// share of its pixel, and the rays are closest-hit rays across the scene:
/// 32 for every coat doubled the coffee maker's render stage for 0.002 of
/// HDR-FLIP, and even 2 per coat cost it 19% (docs/accuracy.md).
fn emission_samples(albedo: f32) -> usize {
    let n = (LOBE_EMISSION_SAMPLES as f32 * albedo.clamp(0.0, 1.0)).ceil() as usize;
    n.clamp(MIN_LOBE_EMISSION_SAMPLES, LOBE_EMISSION_SAMPLES)
}

/// Next-event estimation at a surface whose sharp lobe a camera path
/// follows: one point drawn on the scene's emitters ([`Accel::emitters`];
/// `u[0]` picks the emitter, `u[1..]` the point), `f·cos θ·L / pdf` of the
/// lobe towards it, weighted by the power heuristic against as many
/// directions drawn from the lobe (whose hits on an emitter get the
/// complementary weight, [`lobe_hit_weight`]). The point must be the first
/// surface seen from `lobe.from`: an emitter behind glass is reached by the
/// lobe's sampling alone (shadow rays pass through glass, a camera path
/// refracts). Without it a glossy metal that mirrors a window showed the
/// window in one pixel in three, at full strength (Country Kitchen's hood).
#[allow(clippy::too_many_arguments)]
fn next_event(
    scene: &Scene,
    accel: &Accel,
    lobe: &LobeAt,
    u: [f32; 3],
    roulette: Option<(f32, f32)>,
    boxes: &[Aabb],
    crossed: &mut Watched,
) -> Vec3 {
    let emitters = accel.emitters();
    if emitters.is_empty() {
        return Vec3::ZERO;
    }
    let Some(s) = emitters.sample(scene, u[0], Vec2::new(u[1], u[2])) else {
        return Vec3::ZERO;
    };
    let to = s.position - lobe.from;
    let d2 = to.length_squared();
    if !(d2 > 0.0 && d2.is_finite()) {
        return Vec3::ZERO;
    }
    let d = d2.sqrt();
    let wi = to / d;
    let cos_y = -s.normal.dot(wi);
    if cos_y <= 0.0 || lobe.ns.dot(wi) <= 0.0 || lobe.ng.dot(wi) <= 0.0 {
        return Vec3::ZERO;
    }
    let (f_cos, pdf_lobe) = lobe.eval(wi);
    if f_cos.max_element() <= 0.0 {
        return Vec3::ZERO;
    }
    let pdf_light = s.pdf_area * d2 / cos_y;
    if !(pdf_light > 0.0 && pdf_light.is_finite()) {
        return Vec3::ZERO;
    }
    let mut c = f_cos * s.radiance * (power_heuristic(pdf_light, pdf_lobe) / pdf_light);
    // Russian roulette on the shadow ray of a contribution below `tau`:
    // traced with probability `luminance / tau`, and then divided by it.
    if let Some((tau, u_rr)) = roulette {
        let l = luminance(c);
        if l < tau {
            let p = l / tau;
            if u_rr >= p {
                return Vec3::ZERO;
            }
            c /= p;
        }
    }
    // Any surface before the point (glass too) hides it: an any-hit query
    // up to just short of it, which the emitter's own triangle cannot meet.
    // Socket content could too: a ray through a socket box makes the
    // path's points depend on the filling, as the path's own rays do.
    let tfar = d * (1.0 - 1e-3);
    let blocked = accel.blocked(lobe.from, wi, tfar);
    watch_shadow(boxes, crossed, lobe.from, wi, tfar, blocked);
    if blocked {
        return Vec3::ZERO;
    }
    c
}

/// The weight of emission met by a direction a sharp lobe sampled with
/// density `pdf_lobe` from `from`, at `sp` (triangle `prim`, seen from `wo`):
/// the power heuristic against [`next_event`]'s density for that point.
fn lobe_hit_weight(accel: &Accel, sp: &SurfacePoint, prim: u32, wo: Vec3, from: Vec3, pdf_lobe: f32) -> f32 {
    let cos_y = sp.ng.dot(wo);
    let pdf_area = accel.emitters().pdf_area(prim, cos_y > 0.0);
    if pdf_area <= 0.0 || cos_y == 0.0 {
        return 1.0;
    }
    let pdf_light = pdf_area * (sp.position - from).length_squared() / cos_y.abs();
    power_heuristic(pdf_lobe, pdf_light)
}

/// The emission a split's sharp lobe sees directly (the first surface
/// along each direction, or the environment), per unit throughput:
/// `samples` stratified directions drawn from the lobe and as many
/// stratified points of next-event estimation, combined by the power
/// heuristic (equal counts, so the single-sample weights). The legs of the
/// split then count no emission on their first segment
/// ([`FirstEmission::Skip`]), only what they see through mirrors and glass
/// and the light their gather points gather. Rays that meet one of `boxes`
/// set `*crossed`, as the paths' own do.
fn lobe_emission(
    scene: &Scene,
    accel: &Accel,
    lobe: &LobeAt,
    samples: usize,
    rng: &mut Rng,
    boxes: &[Aabb],
    crossed: &mut Watched,
) -> Vec3 {
    let n = samples as f32;
    let mut sum = Vec3::ZERO;
    // A point whose unoccluded contribution is below this share of the
    // brightest emitter's radiance takes its shadow ray by roulette.
    let tau = NEE_ROULETTE * accel.emitters().max_luminance();
    for i in 0..samples {
        let u = [(i as f32 + rng.next_f32()) / n, rng.next_f32(), rng.next_f32()];
        let u_rr = rng.next_f32();
        sum += next_event(scene, accel, lobe, u, Some((tau, u_rr)), boxes, crossed);
    }
    for i in 0..samples {
        let Some((wi, weight)) = lobe.sample(Vec2::new((i as f32 + rng.next_f32()) / n, rng.next_f32())) else {
            continue;
        };
        let hit = accel.intersect(lobe.from, wi, 0.0, f32::INFINITY);
        watch(boxes, crossed, lobe.from, wi, hit.as_ref());
        let Some(hit) = hit else {
            sum += environment_radiance(scene, wi) * weight;
            continue;
        };
        // Most directions meet a surface that does not emit: skip it by its material.
        let m = &scene.materials[scene.mesh.material[hit.prim as usize].0 as usize];
        if !m.is_emissive() || m.specular_kind != Specular::None {
            continue;
        }
        let sp = SurfacePoint::from_hit(scene, &hit);
        let e = sp.emitted(scene, -wi);
        if e.max_element() > 0.0 {
            let pdf_lobe = lobe.eval(wi).1;
            sum += e * weight * lobe_hit_weight(accel, &sp, hit.prim, -wi, lobe.from, pdf_lobe);
        }
    }
    sum / n
}

/// How pixels are sampled.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelSampling {
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    /// Camera samples per pixel.
    pub spp: u32,
    /// Random seed.
    pub seed: u64,
    /// Most specular bounces a camera path follows before it must reach a surface that gathers.
    pub specular_depth: u32,
    /// Glossy lobes at least this sharp are followed, not gathered ([`GLOSSY_FOLLOW_EXPONENT`]).
    pub glossy_follow: f32,
}

/// The gather points of pixel `(x, y)`. Samples that miss the scene add
/// nothing (black background) but keep their share of the filter: every
/// returned point has strength `1/spp`.
pub fn points_for_pixel(
    scene: &Scene,
    accel: &Accel,
    pixel: (u32, u32),
    sampling: &PixelSampling,
    out: &mut Vec<GatherPoint>,
) {
    points_for_pixel_watching(scene, accel, pixel, sampling, out, &[]);
}

/// [`points_for_pixel`], returning true when a camera path of the pixel
/// meets one of `boxes` (see `follow_path`).
pub fn points_for_pixel_watching(
    scene: &Scene,
    accel: &Accel,
    pixel: (u32, u32),
    sampling: &PixelSampling,
    out: &mut Vec<GatherPoint>,
    boxes: &[Aabb],
) -> bool {
    let mut w = Watched::default();
    points_for_pixel_watched(scene, accel, pixel, sampling, out, boxes, &mut w);
    w.crossed
}

/// [`points_for_pixel`], returning the materials the pixel's camera paths
/// meet ([`material_bit`] of each surface a path segment hits, mirrors and
/// glass included; not the surfaces next-event and lobe estimates meet,
/// which they read only for emission and specular kind). A point depends on
/// a material's other values (its diffuse reflectance, say) only where its
/// path meets a surface of that material: with none of the returned bits
/// changed, the points are the same bit for bit.
pub fn points_for_pixel_touching(
    scene: &Scene,
    accel: &Accel,
    pixel: (u32, u32),
    sampling: &PixelSampling,
    out: &mut Vec<GatherPoint>,
) -> u128 {
    points_for_pixel_watched(scene, accel, pixel, sampling, out, &[], &mut Watched::default())
}

/// The bit of material `m` in [`points_for_pixel_touching`]'s set (materials
/// 128 apart share one).
#[inline]
pub fn material_bit(m: u32) -> u128 {
    1u128 << (m % 128)
}

/// [`points_for_pixel`], returning the materials its paths meet (as
/// [`points_for_pixel_touching`]), with its rays watched for `boxes` into
/// `crossed` ([`Watched`]: whether one met a box, and with a log, each that
/// did with what it found).
pub fn points_for_pixel_watched(
    scene: &Scene,
    accel: &Accel,
    (x, y): (u32, u32),
    sampling: &PixelSampling,
    out: &mut Vec<GatherPoint>,
    boxes: &[Aabb],
    crossed: &mut Watched,
) -> u128 {
    let mut touched = 0u128;
    let PixelSampling {
        width,
        height,
        spp,
        seed,
        ..
    } = *sampling;
    out.clear();
    let pixel = y as u64 * width as u64 + x as u64;
    let mut rng = Rng::new(seed, STREAM_PIXEL, pixel);
    let rot = [rng.next_f32(), rng.next_f32(), rng.next_f32(), rng.next_f32()];
    let strength = 1.0 / spp as f32;
    for i in 0..spp {
        let film = Vec2::new(
            ((i as f32 + 0.5) / spp as f32 + rot[0]).fract(),
            (radical_inverse(i, 2) + rot[1]).fract(),
        );
        let lens = Vec2::new(
            (radical_inverse(i, 3) + rot[2]).fract(),
            (radical_inverse(i, 5) + rot[3]).fract(),
        );
        let ray = scene
            .camera
            .generate_ray(Vec2::new(x as f32, y as f32) + film, width, height, lens);
        // The sample's path, split once at most (see `follow_path`): each
        // part ends in a gather point of the sample's full strength (the
        // lobe's legs carry their share in their throughput).
        let first = Leg {
            origin: ray.origin,
            dir: ray.dir,
            throughput: Vec3::ONE,
            bounces: sampling.specular_depth,
            emitted: Vec3::ZERO,
            first: FirstEmission::Full,
        };
        let mut second = [None; SHARP_LOBE_SAMPLES];
        let glossy = sampling.glossy_follow;
        let end = follow_path(
            scene,
            accel,
            first,
            glossy,
            &mut rng,
            boxes,
            crossed,
            &mut touched,
            Some(&mut second),
        );
        push_end(out, end, strength);
        for leg in second.into_iter().flatten() {
            let end = follow_path(scene, accel, leg, glossy, &mut rng, boxes, crossed, &mut touched, None);
            push_end(out, end, strength);
        }
    }
    touched
}

/// The gather point where a camera path ended, if any, of `strength`.
fn push_end(out: &mut Vec<GatherPoint>, end: Option<PathEnd>, strength: f32) {
    let (sp, wo, bsdf, emitted) = match end {
        None => return,
        Some(PathEnd::Surface { sp, wo, bsdf, emitted }) => (sp, wo, bsdf, emitted),
        Some(PathEnd::Escaped { radiance }) => {
            if radiance.max_element() > 0.0 {
                out.push(GatherPoint::emission_only(radiance, strength));
            }
            return;
        }
    };
    let (ng, ns) = if sp.ng.dot(wo) < 0.0 {
        (-sp.ng, -sp.ns)
    } else {
        (sp.ng, sp.ns)
    };
    let refl = (2.0 * ns.dot(wo) * ns - wo).normalize_or_zero();
    out.push(GatherPoint {
        position: sp.position,
        ng,
        ns,
        wo,
        refl,
        bsdf,
        strength,
        emitted,
    });
}

/// Radiance of the scene's environment light arriving from direction `dir` (zero without one).
fn environment_radiance(scene: &Scene, dir: Vec3) -> Vec3 {
    scene
        .environment
        .as_ref()
        .map_or(Vec3::ZERO, |e| e.radiance(&scene.textures, dir))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::cornell::cornell_box;

    /// The Cornell box, its accelerator, and a broad Phong lobe facing up
    /// from the middle of the floor (under the ceiling's light).
    fn floor_lobe(bsdf: &SurfaceBsdf) -> (Scene, Accel, LobeAt<'_>) {
        let scene = cornell_box();
        let accel = Accel::build(&scene).unwrap();
        let b = accel.bounds();
        let (c, e) = ((b.min + b.max) * 0.5, b.extent());
        let lobe = LobeAt {
            from: Vec3::new(c.x, b.min.y + 1e-3 * e.y, c.z),
            ng: Vec3::Y,
            ns: Vec3::Y,
            bsdf,
            lobe: Lobe::Phong(Vec3::Y, Frame::from_z(Vec3::Y)),
        };
        (scene, accel, lobe)
    }

    /// A shadow ray of next-event estimation that crosses a socket box
    /// marks the path as crossing it (its points may depend on the
    /// filling); one that passes elsewhere does not, and neither changes
    /// the estimate.
    #[test]
    fn next_event_rays_through_a_box_are_watched() {
        let bsdf = SurfaceBsdf::reflective(Vec3::ZERO, Vec3::ONE, 1.0);
        let (scene, accel, lobe) = floor_lobe(&bsdf);
        let b = accel.bounds();
        let (c, e) = ((b.min + b.max) * 0.5, b.extent());
        // Around the box's vertical axis at mid-height (the light is at the ceiling's middle).
        let middle = Aabb {
            min: c - e * Vec3::new(0.3, 0.05, 0.3),
            max: c + e * Vec3::new(0.3, 0.05, 0.3),
        };
        // A corner at the floor, on no floor-to-ceiling segment from the middle.
        let corner = Aabb {
            min: b.min,
            max: b.min + e * 0.1,
        };
        let mut lit = 0;
        let mut rng = Rng::new(3, 0, 0);
        for _ in 0..64 {
            let u = [rng.next_f32(), rng.next_f32(), rng.next_f32()];
            let plain = next_event(&scene, &accel, &lobe, u, None, &[], &mut Watched::default());
            let (mut in_middle, mut in_corner) = (Watched::default(), Watched::default());
            let a = next_event(&scene, &accel, &lobe, u, None, &[middle], &mut in_middle);
            let z = next_event(&scene, &accel, &lobe, u, None, &[corner], &mut in_corner);
            assert_eq!((a, z), (plain, plain));
            let in_middle = in_middle.crossed;
            assert!(!in_corner.crossed, "{u:?}");
            if plain.max_element() > 0.0 {
                lit += 1;
                assert!(in_middle, "{u:?}: the ray to the light crosses the middle box");
            }
        }
        assert!(lit > 32, "{lit} of 64 points lit");
    }

    /// Next-event estimation's roulette keeps the mean: the estimate of a
    /// point below the threshold is traced with probability in proportion
    /// to it and divided by it.
    #[test]
    fn next_event_roulette_keeps_the_mean() {
        let bsdf = SurfaceBsdf::reflective(Vec3::ZERO, Vec3::ONE, 1.0);
        let (scene, accel, lobe) = floor_lobe(&bsdf);
        // The first of some points that the light lights.
        let mut rng = Rng::new(5, 0, 0);
        let (u, plain) = (0..64)
            .map(|_| [rng.next_f32(), rng.next_f32(), rng.next_f32()])
            .map(|u| {
                (
                    u,
                    next_event(&scene, &accel, &lobe, u, None, &[], &mut Watched::default()),
                )
            })
            .find(|(_, v)| v.max_element() > 0.0)
            .expect("a lit point");
        let l = luminance(plain);
        // A threshold of 4 times the estimate: traced a quarter of the time, at 4 times the value.
        let n = 4000;
        let mut sum = Vec3::ZERO;
        let mut traced = 0;
        for i in 0..n {
            let u_rr = (i as f32 + 0.5) / n as f32;
            let v = next_event(
                &scene,
                &accel,
                &lobe,
                u,
                Some((4.0 * l, u_rr)),
                &[],
                &mut Watched::default(),
            );
            traced += (v.max_element() > 0.0) as u32;
            sum += v;
        }
        assert_eq!(traced, n / 4);
        let mean = sum / n as f32;
        assert!(
            (mean - plain).abs().max_element() <= 1e-4 * plain.max_element(),
            "{mean} vs {plain}"
        );
        // Above the threshold: always traced, unchanged.
        assert_eq!(
            next_event(
                &scene,
                &accel,
                &lobe,
                u,
                Some((0.5 * l, 0.999)),
                &[],
                &mut Watched::default()
            ),
            plain
        );
    }
}
