//! Sockets as instances: the static part of a scene and each socket
//! variant's geometry are built once, each as its own Embree scene, and an
//! [`Accel`] for a filling of the sockets is a top-level scene instancing
//! them (identity transforms). Changing a socket's content builds that
//! variant's scene the first time it is used and a new top level, never the
//! static BVH again.
//!
//! Every part holds its opaque and its transparent (dielectric) triangles
//! apart: closest-hit rays trace all the parts, shadow rays the opaque ones.

use super::alpha::AlphaFilter;
use super::{build_quality, instance_scene, triangle_scene, Accel, AccelParams, InstancePrims};
use crate::error::{Error, Result};
use crate::math::Aabb;
use crate::scene::Scene;
use embree::sys;
use std::collections::HashMap;
use std::ops::Range;
use std::ptr;
use std::sync::Arc;

/// A committed scene of some triangles of a part and, for each primitive,
/// its triangle's index relative to the part's first triangle.
struct Piece {
    scene: sys::RTCScene,
    prims: Arc<[u32]>,
    /// Alpha-mask data of its geometry, if it has masked triangles.
    alpha: Option<Arc<AlphaFilter>>,
}

/// A part's opaque and transparent pieces (`None` when it has no such
/// triangles) and the box of its vertices.
struct Part {
    opaque: Option<Piece>,
    clear: Option<Piece>,
    bounds: Aabb,
}

impl Default for Part {
    fn default() -> Self {
        Part {
            opaque: None,
            clear: None,
            bounds: Aabb::EMPTY,
        }
    }
}

/// The bottom-level scenes of a scene with sockets: its static part's, and
/// those of the socket variants used so far (see the module doc).
pub struct AccelParts {
    device: sys::RTCDevice,
    params: AccelParams,
    /// Triangles and vertices of the static part.
    static_tris: usize,
    statics: Part,
    /// By (socket, variant).
    variants: HashMap<(usize, usize), Part>,
}

// SAFETY: the committed scenes are never modified after they are built, and
// only `&mut self` adds new ones.
unsafe impl Send for AccelParts {}
unsafe impl Sync for AccelParts {}

impl Drop for AccelParts {
    fn drop(&mut self) {
        // SAFETY: every handle was created by this value and is released once.
        unsafe {
            for part in std::iter::once(&self.statics).chain(self.variants.values()) {
                for p in [&part.opaque, &part.clear].into_iter().flatten() {
                    sys::rtcReleaseScene(p.scene);
                }
            }
            sys::rtcReleaseDevice(self.device);
        }
    }
}

impl AccelParts {
    /// Build the static part of `scene` (any filling of it: the triangles
    /// before the first socket's content).
    pub fn new(scene: &Scene, params: &AccelParams) -> Result<AccelParts> {
        super::set_flush_denormals();
        // SAFETY: plain FFI call.
        let device = super::new_device();
        if device.is_null() {
            return Err(Error::Accel("could not create an Embree device".into()));
        }
        let part = scene.static_part();
        let mut parts = AccelParts {
            device,
            params: *params,
            static_tris: part.triangles,
            statics: Part::default(),
            variants: HashMap::new(),
        };
        parts.statics = parts.build_part(scene, 0..part.triangles, 0..part.vertices)?;
        Ok(parts)
    }

    /// The settings the parts were built with.
    pub fn params(&self) -> AccelParams {
        self.params
    }

    fn error(&self, what: &str) -> Error {
        // SAFETY: valid device handle.
        let code = unsafe { sys::rtcGetDeviceError(self.device) };
        Error::Accel(format!("{what} ({code:?})"))
    }

    /// The pieces of triangles `tris` (vertices in `verts`) of `scene`.
    fn build_part(&self, scene: &Scene, tris: Range<usize>, verts: Range<usize>) -> Result<Part> {
        let mesh = &scene.mesh;
        let (mut opaque, mut clear) = (Vec::new(), Vec::new());
        for t in tris.clone() {
            let m = mesh.material[t].0 as usize;
            if scene
                .materials
                .get(m)
                .is_some_and(|m| m.is_transparent_to_shadow_rays())
            {
                clear.push(t as u32);
            } else {
                opaque.push(t as u32);
            }
        }
        let q = build_quality(&self.params);
        let mut part = Part {
            bounds: mesh.positions[verts.clone()]
                .iter()
                .fold(Aabb::EMPTY, |b, &p| b.grow(p)),
            ..Part::default()
        };
        for (list, slot) in [(opaque, &mut part.opaque), (clear, &mut part.clear)] {
            if list.is_empty() {
                continue;
            }
            let alpha = AlphaFilter::new(scene, &list).map(Arc::new);
            // SAFETY: valid device; the triangles' corners lie in `verts`;
            // the piece (and every Accel using its scene) holds `alpha`.
            let s = unsafe {
                triangle_scene(
                    self.device,
                    mesh,
                    &list,
                    verts.clone(),
                    q,
                    self.params.robust,
                    alpha.as_deref(),
                )
            }
            .map_err(|w| self.error(w))?;
            let base = tris.start as u32;
            *slot = Some(Piece {
                scene: s,
                prims: list.iter().map(|&t| t - base).collect::<Vec<u32>>().into(),
                alpha,
            });
        }
        Ok(part)
    }

    /// The accelerator of `scene`, a filling of the scene the parts were made
    /// for (the same static part): the variants not built yet are built, and
    /// a new top level instances every part.
    pub fn accel(&mut self, scene: &Scene) -> Result<Accel> {
        if scene.static_part().triangles != self.static_tris {
            return Err(Error::InvalidParam(
                "AccelParts::accel: the scene's static part is not the one the parts were built for".into(),
            ));
        }
        let mut placed = Vec::new();
        for (i, socket) in scene.sockets.iter().enumerate() {
            let Some(fill) = &socket.fill else { continue };
            let key = (i, fill.variant);
            if !self.variants.contains_key(&key) {
                let nv = socket.variants[fill.variant].mesh.positions.len();
                let part = self.build_part(
                    scene,
                    fill.triangles.clone(),
                    fill.vertices_start..fill.vertices_start + nv,
                )?;
                self.variants.insert(key, part);
            }
            placed.push((key, fill.triangles.start as u32));
        }
        // Instances: the static part (base 0), then each filled socket's.
        let mut all: Vec<(sys::RTCScene, InstancePrims)> = Vec::new();
        let mut transparent = false;
        let mut bounds = Aabb::EMPTY;
        let mut alpha = Vec::new();
        // The opaque pieces (shadow rays), with the socket each is the content of.
        let mut pieces = Vec::new();
        let parts = std::iter::once((&self.statics, 0u32, None))
            .chain(placed.iter().map(|(k, b)| (&self.variants[k], *b, Some(k.0))));
        for (part, base, socket) in parts {
            bounds = bounds.union(part.bounds);
            for (piece, is_opaque) in [(&part.opaque, true), (&part.clear, false)] {
                let Some(p) = piece else { continue };
                alpha.extend(p.alpha.clone());
                let inst = InstancePrims {
                    base,
                    prims: p.prims.clone(),
                };
                all.push((p.scene, inst));
                if is_opaque {
                    pieces.push((socket, p.scene));
                } else {
                    transparent = true;
                }
            }
        }
        let q = build_quality(&self.params);
        // SAFETY: plain FFI calls on valid handles of this device; each
        // handle an Accel keeps is retained for it and released by its Drop.
        unsafe {
            sys::rtcRetainDevice(self.device);
            let mut accel = Accel {
                device: self.device,
                scene: ptr::null_mut(),
                shadow: ptr::null_mut(),
                owned: Vec::new(),
                prim_map: None,
                transparent,
                bounds,
                alpha,
                emitters: crate::lights::direct::EmitterSampler::new(scene),
                content: ptr::null_mut(),
                pieces: None,
                params: self.params,
            };
            let scenes: Vec<sys::RTCScene> = all.iter().map(|(s, _)| *s).collect();
            for &s in &scenes {
                sys::rtcRetainScene(s);
                accel.owned.push(s);
            }
            accel.scene = instance_scene(self.device, &scenes, q, self.params.robust);
            accel.prim_map = Some(all.into_iter().map(|(_, m)| m).collect());
            // Shadow rays: the opaque pieces; for the content alone, the sockets'.
            let shadows: Vec<sys::RTCScene> = pieces.iter().map(|&(_, s)| s).collect();
            accel.shadow = top_level(self.device, &shadows, &self.params, &mut accel.owned);
            let content: Vec<sys::RTCScene> = (pieces.iter()).filter(|(s, _)| s.is_some()).map(|&(_, s)| s).collect();
            accel.content = top_level(self.device, &content, &self.params, &mut accel.owned);
            accel.pieces = Some(pieces);
            if sys::rtcGetDeviceError(self.device) != sys::RTCError::NONE {
                return Err(accel.device_error("building the top-level BVH failed"));
            }
            Ok(accel)
        }
    }
}

/// Shadow rays against part of a scene with sockets: its static part and
/// the content of at most one socket ([`Accel::partial_shadow`]). Precomputed
/// MDLC cuts a pixel that sees socket content over the static lights with
/// this, so that the cut depends on no other socket's content (the rays that
/// cross another socket's box are the cut's unknown pairs).
pub struct PartialShadow {
    device: sys::RTCDevice,
    scene: sys::RTCScene,
    /// Scenes released on drop (`scene` among them).
    owned: Vec<sys::RTCScene>,
    /// The alpha-mask data its pieces' filter functions read (the
    /// accelerator's, kept alive as long as the scenes).
    _alpha: Vec<Arc<AlphaFilter>>,
}

// SAFETY: committed scenes, never modified after they are built.
unsafe impl Send for PartialShadow {}
unsafe impl Sync for PartialShadow {}

impl Drop for PartialShadow {
    fn drop(&mut self) {
        // SAFETY: every handle was retained or created for this value.
        unsafe {
            for &s in &self.owned {
                sys::rtcReleaseScene(s);
            }
            sys::rtcReleaseDevice(self.device);
        }
    }
}

impl PartialShadow {
    /// True if the static part or the socket's content blocks `seg`
    /// (opaque triangles only, as [`Accel::occluded_segment`]).
    #[inline]
    pub fn occluded(&self, seg: &crate::ray::Segment) -> bool {
        // SAFETY: a committed scene of this value.
        unsafe { super::any_hit(self.scene, seg.origin, seg.dir, seg.tfar) }
    }
}

impl Accel {
    /// Shadow rays against the static part of `scene` (the scene this
    /// accelerator was built over) and the content of `socket` (none:
    /// the static part alone). An accelerator made by [`AccelParts`] instances
    /// the pieces it already has (microseconds); one built whole by
    /// [`Accel::build_with`] has no pieces, so parts of `scene` are built for it.
    pub fn partial_shadow(&self, scene: &Scene, socket: Option<usize>) -> Result<PartialShadow> {
        let Some(pieces) = &self.pieces else {
            return AccelParts::new(scene, &self.params)?
                .accel(scene)?
                .partial_shadow(scene, socket);
        };
        let chosen: Vec<sys::RTCScene> = (pieces.iter())
            .filter(|(s, _)| s.is_none() || *s == socket)
            .map(|&(_, piece)| piece)
            .collect();
        // SAFETY: plain FFI calls on this accelerator's device and pieces;
        // every handle `out` keeps is retained or created for it, and its
        // Drop releases them.
        unsafe {
            sys::rtcRetainDevice(self.device);
            let mut out = PartialShadow {
                device: self.device,
                scene: ptr::null_mut(),
                owned: Vec::new(),
                _alpha: self.alpha.clone(),
            };
            for &piece in &chosen {
                sys::rtcRetainScene(piece);
                out.owned.push(piece);
            }
            out.scene = top_level(self.device, &chosen, &self.params, &mut out.owned);
            if sys::rtcGetDeviceError(self.device) != sys::RTCError::NONE {
                return Err(self.device_error("building a partial shadow scene failed"));
            }
            Ok(out)
        }
    }
}

/// Committed scenes `pieces` of `device` as one scene: the piece itself when
/// there is one, else a new top level instancing them (pushed to `owned`).
///
/// # Safety
/// `pieces` must be committed scenes of `device`.
unsafe fn top_level(
    device: sys::RTCDevice,
    pieces: &[sys::RTCScene],
    params: &AccelParams,
    owned: &mut Vec<sys::RTCScene>,
) -> sys::RTCScene {
    match pieces {
        [one] => *one,
        _ => {
            // SAFETY: as the caller promises.
            let top = unsafe { instance_scene(device, pieces, build_quality(params), params.robust) };
            owned.push(top);
            top
        }
    }
}
