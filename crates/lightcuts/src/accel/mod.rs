//! Rays: every ray query of the renderer goes through [`Accel`], a thin owner
//! of an Intel Embree 3 scene (through the `embree` crate's raw bindings).
//!
//! Three queries: [`Accel::intersect`] (closest hit), [`Accel::occluded`]
//! (a bounded shadow segment) and [`Accel::occluded_batch`] (many segments at
//! once: coherent batches, which the hybrid variant makes, as 16-wide packets
//! through `rtcOccluded16`; others through Embree's ray-stream API,
//! `rtcOccluded1M`).
//!
//! Robustness: segment end points are moved off their surfaces with
//! [`offset_ray_origin`] (Wächter & Binder, "A Fast and Robust Method for
//! Avoiding Self-Intersection", Ray Tracing Gems ch. 6): an offset of a few
//! hundred ULPs along the geometric normal, towards the side the ray leaves
//! by. It scales with the coordinates' magnitude, so it neither lets a surface
//! shadow itself (acne) nor moves a point through a nearby wall (leaks at corners).
//!
//! Embree wants flush-to-zero and denormals-are-zero on every tracing thread:
//! [`thread_pool`] makes rayon pools whose threads set both, and
//! [`set_flush_denormals`] sets them on the calling thread.

mod alpha;
mod instanced;

pub use crate::ray::{offset_ray_origin, Hit, Segment};
pub use instanced::{AccelParts, PartialShadow};

use crate::error::{Error, Result};
use crate::lights::direct::EmitterSampler;
use crate::math::{Aabb, Vec3};
use crate::scene::{Scene, TriangleMesh};
use alpha::AlphaFilter;
use embree::sys;
use std::ops::Range;
use std::ptr;
use std::sync::Arc;

#[repr(C, align(16))]
#[derive(Clone, Copy)]
struct AlignedRay(sys::RTCRay);

#[repr(C, align(16))]
struct AlignedRayHit(sys::RTCRayHit);

#[inline]
fn make_ray(origin: Vec3, dir: Vec3, tnear: f32, tfar: f32) -> sys::RTCRay {
    sys::RTCRay {
        org_x: origin.x,
        org_y: origin.y,
        org_z: origin.z,
        tnear,
        dir_x: dir.x,
        dir_y: dir.y,
        dir_z: dir.z,
        time: 0.0,
        tfar,
        mask: u32::MAX,
        id: 0,
        flags: 0,
    }
}

#[inline]
fn context(coherent: bool) -> sys::RTCIntersectContext {
    sys::RTCIntersectContext {
        flags: if coherent {
            sys::RTCIntersectContextFlags::COHERENT
        } else {
            sys::RTCIntersectContextFlags::INCOHERENT
        },
        filter: None,
        instID: [u32::MAX; 1],
    }
}

/// Build quality of the Embree BVH.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum BuildQuality {
    /// Fast build.
    Medium,
    /// Best tracing speed (SAH with spatial splits). The default.
    #[default]
    High,
}

/// Settings of the ray tracer.
///
/// | parameter | meaning | default |
/// |---|---|---|
/// | `quality` | BVH build quality | `High` |
/// | `robust` | Embree's `RTC_SCENE_FLAG_ROBUST`: watertight triangle tests, so no ray slips between the triangles of a closed mesh at a shared edge or vertex; costs about a third of the shadow-ray rate on the Cornell box | `true` |
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct AccelParams {
    /// BVH build quality.
    pub quality: BuildQuality,
    /// Watertight (robust) traversal.
    pub robust: bool,
}

impl Default for AccelParams {
    fn default() -> Self {
        AccelParams {
            quality: BuildQuality::High,
            robust: true,
        }
    }
}

/// An Embree device and committed scenes over all triangles of a [`Scene`].
///
/// Shadow rays pass through dielectric (glass) surfaces: a scene with any
/// such triangle gets two bottom-level scenes, the opaque triangles and the
/// transparent ones, and a top-level scene instancing both. Closest-hit rays
/// trace the top level (they see everything); occlusion rays trace the opaque
/// scene alone, with no instancing overhead. Without transparent triangles
/// there is one scene for both.
pub struct Accel {
    device: sys::RTCDevice,
    /// What closest-hit rays trace.
    scene: sys::RTCScene,
    /// What occlusion rays trace (equal to `scene` without transparent triangles).
    shadow: sys::RTCScene,
    /// Bottom-level scenes owned besides `scene` (released on drop).
    owned: Vec<sys::RTCScene>,
    /// With instancing: for each instance (by instance id), the scene
    /// triangle of each of its primitives.
    prim_map: Option<Vec<InstancePrims>>,
    /// Some triangles are transparent to shadow rays.
    transparent: bool,
    bounds: Aabb,
    /// Opacity data of the geometries with alpha-masked triangles, read by
    /// their filter functions (kept alive as long as the scenes).
    alpha: Vec<Arc<AlphaFilter>>,
    /// The emitting faces of the same triangles, for camera paths' next-event
    /// estimation (built with the accelerator so that it always describes the
    /// geometry the rays see).
    emitters: EmitterSampler,
    /// Shadow rays against the filled sockets' opaque content alone (an
    /// empty scene when no socket is filled; `shadow` itself for a scene
    /// without sockets): see [`Accel::occluded_by_content`].
    content: sys::RTCScene,
    /// Built from [`AccelParts`]: the opaque piece of each part (`None`: the
    /// static part; `Some(i)`: socket `i`'s content), for [`Accel::partial_shadow`].
    pieces: Option<Vec<(Option<usize>, sys::RTCScene)>>,
    /// The settings it was built with.
    params: AccelParams,
}

/// The scene triangles of an instance's primitives: `base + prims[primID]`.
#[derive(Clone)]
struct InstancePrims {
    base: u32,
    prims: Arc<[u32]>,
}

// SAFETY: a committed Embree scene may be queried from any number of threads
// at once; it is never modified after `build`.
unsafe impl Send for Accel {}
unsafe impl Sync for Accel {}

impl Drop for Accel {
    fn drop(&mut self) {
        // SAFETY: all handles were created by `build` and are released once.
        unsafe {
            sys::rtcReleaseScene(self.scene);
            for &s in &self.owned {
                sys::rtcReleaseScene(s);
            }
            sys::rtcReleaseDevice(self.device);
        }
    }
}

/// One `rtcOccluded1` query of `scene` over `t` in `(0, tfar)`.
///
/// # Safety
/// `scene` must be a committed Embree scene.
#[inline(always)]
unsafe fn any_hit(scene: sys::RTCScene, origin: Vec3, dir: Vec3, tfar: f32) -> bool {
    let mut r = AlignedRay(make_ray(origin, dir, 0.0, tfar));
    let mut ctx = context(false);
    // SAFETY: the ray is 16-byte aligned and lives for the call.
    unsafe { sys::rtcOccluded1(scene, &mut ctx, &mut r.0) };
    r.0.tfar < 0.0
}

/// A committed scene of one triangle geometry made of triangles `tris` of
/// `mesh`, whose corners all lie in the vertex range `vertices` (the
/// geometry holds those vertices alone); `alpha`, when given, is the
/// geometry's alpha-mask data (see [`alpha`]).
///
/// # Safety
/// `device` must be a valid Embree device, and `alpha` must outlive the
/// returned scene's use.
unsafe fn triangle_scene(
    device: sys::RTCDevice,
    mesh: &TriangleMesh,
    tris: &[u32],
    vertices: Range<usize>,
    q: sys::RTCBuildQuality,
    robust: bool,
    alpha: Option<&AlphaFilter>,
) -> std::result::Result<sys::RTCScene, &'static str> {
    let positions = &mesh.positions[vertices.clone()];
    let vbase = vertices.start as u32;
    let escene = sys::rtcNewScene(device);
    sys::rtcSetSceneBuildQuality(escene, q);
    // Watertight triangle tests: without ROBUST, rays through a shared
    // edge or vertex of a closed mesh can slip between its triangles
    // (tests/camera_and_rays.rs measures it).
    if robust {
        sys::rtcSetSceneFlags(escene, sys::RTCSceneFlags::ROBUST);
    }
    if !tris.is_empty() {
        let geom = sys::rtcNewGeometry(device, sys::RTCGeometryType::TRIANGLE);
        sys::rtcSetGeometryBuildQuality(geom, q);
        let vb = sys::rtcSetNewGeometryBuffer(
            geom,
            sys::RTCBufferType::VERTEX,
            0,
            sys::RTCFormat::FLOAT3,
            12,
            positions.len(),
        ) as *mut f32;
        let ib = sys::rtcSetNewGeometryBuffer(
            geom,
            sys::RTCBufferType::INDEX,
            0,
            sys::RTCFormat::UINT3,
            12,
            tris.len(),
        ) as *mut u32;
        if vb.is_null() || ib.is_null() {
            sys::rtcReleaseGeometry(geom);
            sys::rtcReleaseScene(escene);
            return Err("could not allocate geometry buffers");
        }
        let verts = std::slice::from_raw_parts_mut(vb, positions.len() * 3);
        for (dst, p) in verts.chunks_exact_mut(3).zip(positions) {
            dst.copy_from_slice(&p.to_array());
        }
        let idx = std::slice::from_raw_parts_mut(ib, tris.len() * 3);
        for (dst, &t) in idx.chunks_exact_mut(3).zip(tris) {
            dst.copy_from_slice(&mesh.indices[t as usize].map(|i| i - vbase));
        }
        if let Some(a) = alpha {
            a.attach(geom);
        }
        sys::rtcCommitGeometry(geom);
        sys::rtcAttachGeometry(escene, geom);
        sys::rtcReleaseGeometry(geom);
    }
    sys::rtcCommitScene(escene);
    Ok(escene)
}

/// A committed top-level scene instancing `children` (instance id = index)
/// with the identity transform.
///
/// # Safety
/// `device` must be a valid Embree device and `children` committed scenes of it.
unsafe fn instance_scene(
    device: sys::RTCDevice,
    children: &[sys::RTCScene],
    q: sys::RTCBuildQuality,
    robust: bool,
) -> sys::RTCScene {
    let top = sys::rtcNewScene(device);
    sys::rtcSetSceneBuildQuality(top, q);
    if robust {
        sys::rtcSetSceneFlags(top, sys::RTCSceneFlags::ROBUST);
    }
    let identity: [f32; 12] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    for (id, &child) in children.iter().enumerate() {
        let inst = sys::rtcNewGeometry(device, sys::RTCGeometryType::INSTANCE);
        sys::rtcSetGeometryInstancedScene(inst, child);
        sys::rtcSetGeometryTransform(
            inst,
            0,
            sys::RTCFormat::FLOAT3X4_COLUMN_MAJOR,
            identity.as_ptr() as *const std::ffi::c_void,
        );
        sys::rtcCommitGeometry(inst);
        sys::rtcAttachGeometryByID(top, inst, id as u32);
        sys::rtcReleaseGeometry(inst);
    }
    sys::rtcCommitScene(top);
    top
}

fn build_quality(params: &AccelParams) -> sys::RTCBuildQuality {
    match params.quality {
        BuildQuality::Medium => sys::RTCBuildQuality::MEDIUM,
        BuildQuality::High => sys::RTCBuildQuality::HIGH,
    }
}

/// Embree's configuration for every device: kernels of at most AVX2.
/// Embree otherwise picks the widest its CPU has, and its AVX-512 kernels
/// give other hits at the last bit (every pinned image changed on an AMD
/// EPYC with AVX-512) and, with Embree 3.13.5 there, a 16-wide packet query
/// that never returned (`tests/pinned_images.rs` through the session). The
/// same kernels everywhere keep a seed's image the same on every machine
/// with AVX2.
const DEVICE_CONFIG: &std::ffi::CStr = c"max_isa=avx2";

/// A new Embree device with [`DEVICE_CONFIG`] (null if Embree cannot make one).
pub(crate) fn new_device() -> sys::RTCDevice {
    // SAFETY: a NUL-terminated configuration string that outlives the call.
    unsafe { sys::rtcNewDevice(DEVICE_CONFIG.as_ptr()) }
}

impl Accel {
    /// Build the BVH over `scene.mesh` with the default settings (high quality, robust).
    pub fn build(scene: &Scene) -> Result<Accel> {
        Self::build_with(scene, &AccelParams::default())
    }

    /// Build the BVH with chosen settings.
    pub fn build_with(scene: &Scene, params: &AccelParams) -> Result<Accel> {
        set_flush_denormals();
        let mesh = &scene.mesh;
        let transparent: Vec<bool> = scene
            .materials
            .iter()
            .map(|m| m.is_transparent_to_shadow_rays())
            .collect();
        let (mut opaque, mut clear) = (Vec::new(), Vec::new());
        for (t, m) in mesh.material.iter().enumerate() {
            if transparent.get(m.0 as usize).copied().unwrap_or(false) {
                clear.push(t as u32);
            } else {
                opaque.push(t as u32);
            }
        }
        let q = build_quality(params);
        // SAFETY: plain FFI calls; buffers are written within the sizes Embree allocated.
        unsafe {
            let device = new_device();
            if device.is_null() {
                return Err(Error::Accel("could not create an Embree device".into()));
            }
            let mut accel = Accel {
                device,
                scene: ptr::null_mut(),
                shadow: ptr::null_mut(),
                owned: Vec::new(),
                prim_map: None,
                transparent: !clear.is_empty(),
                bounds: mesh.bounds(),
                alpha: Vec::new(),
                emitters: EmitterSampler::new(scene),
                content: ptr::null_mut(),
                pieces: None,
                params: *params,
            };
            let fail = |accel: &Accel, what: &str| accel.device_error(what);
            let all = 0..mesh.positions.len();
            let alpha_opaque = AlphaFilter::new(scene, &opaque).map(Arc::new);
            accel.alpha.extend(alpha_opaque.clone());
            if clear.is_empty() {
                let s = triangle_scene(device, mesh, &opaque, all, q, params.robust, alpha_opaque.as_deref())
                    .map_err(|w| fail(&accel, w))?;
                accel.scene = s;
                accel.shadow = s;
            } else {
                let so = triangle_scene(
                    device,
                    mesh,
                    &opaque,
                    all.clone(),
                    q,
                    params.robust,
                    alpha_opaque.as_deref(),
                )
                .map_err(|w| fail(&accel, w))?;
                accel.owned.push(so);
                let alpha_clear = AlphaFilter::new(scene, &clear).map(Arc::new);
                accel.alpha.extend(alpha_clear.clone());
                let st = triangle_scene(device, mesh, &clear, all, q, params.robust, alpha_clear.as_deref())
                    .map_err(|w| fail(&accel, w))?;
                accel.owned.push(st);
                accel.scene = instance_scene(device, &[so, st], q, params.robust);
                accel.shadow = so;
                accel.prim_map = Some(vec![
                    InstancePrims {
                        base: 0,
                        prims: opaque.into(),
                    },
                    InstancePrims {
                        base: 0,
                        prims: clear.into(),
                    },
                ]);
            }
            // The filled sockets' opaque triangles once more, alone.
            accel.content = if scene.sockets.is_empty() {
                accel.shadow
            } else {
                let fills = || scene.sockets.iter().filter_map(|s| s.fill.as_ref().map(|f| (s, f)));
                let content: Vec<u32> = fills()
                    .flat_map(|(_, f)| f.triangles.clone())
                    .filter(|&t| !transparent.get(mesh.material[t].0 as usize).copied().unwrap_or(false))
                    .map(|t| t as u32)
                    .collect();
                // The fills' vertices: each from its start, as many as its variant has.
                let verts = fills()
                    .map(|(s, f)| f.vertices_start..f.vertices_start + s.variants[f.variant].mesh.positions.len())
                    .reduce(|a, b| a.start.min(b.start)..a.end.max(b.end))
                    .unwrap_or(0..0);
                let alpha = AlphaFilter::new(scene, &content).map(Arc::new);
                accel.alpha.extend(alpha.clone());
                let sc = triangle_scene(device, mesh, &content, verts, q, params.robust, alpha.as_deref())
                    .map_err(|w| fail(&accel, w))?;
                accel.owned.push(sc);
                sc
            };
            if sys::rtcGetDeviceError(device) != sys::RTCError::NONE {
                return Err(accel.device_error("building the BVH failed"));
            }
            Ok(accel)
        }
    }

    /// The scene's emitting faces as a sampling distribution (see [`EmitterSampler`]).
    pub fn emitters(&self) -> &EmitterSampler {
        &self.emitters
    }
    /// True when some triangles are transparent to shadow rays (dielectrics).
    pub fn has_transparent(&self) -> bool {
        self.transparent
    }

    fn device_error(&self, what: &str) -> Error {
        // SAFETY: valid device handle.
        let code = unsafe { sys::rtcGetDeviceError(self.device) };
        Error::Accel(format!("{what} ({code:?})"))
    }

    /// Bounding box of the geometry.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    /// Closest hit along `origin + t·dir` for `t` in `(tnear, tfar)`.
    #[inline]
    pub fn intersect(&self, origin: Vec3, dir: Vec3, tnear: f32, tfar: f32) -> Option<Hit> {
        let mut rh = AlignedRayHit(sys::RTCRayHit {
            ray: make_ray(origin, dir, tnear, tfar),
            hit: sys::RTCHit {
                Ng_x: 0.0,
                Ng_y: 0.0,
                Ng_z: 0.0,
                u: 0.0,
                v: 0.0,
                primID: u32::MAX,
                geomID: u32::MAX,
                instID: [u32::MAX; 1],
            },
        });
        let mut ctx = context(false);
        // SAFETY: the ray-hit is 16-byte aligned and lives for the call.
        unsafe { sys::rtcIntersect1(self.scene, &mut ctx, &mut rh.0) };
        let h = &rh.0.hit;
        if h.geomID == u32::MAX {
            return None;
        }
        let prim = match &self.prim_map {
            None => h.primID,
            Some(maps) => {
                let m = maps.get(h.instID[0] as usize)?;
                m.base + *m.prims.get(h.primID as usize)?
            }
        };
        Some(Hit {
            t: rh.0.ray.tfar,
            prim,
            u: h.u,
            v: h.v,
        })
    }

    /// True if anything opaque blocks the segment `origin + t·dir`, `t` in `(0, tfar)`
    /// (dielectrics let shadow rays through).
    #[inline]
    pub fn occluded(&self, origin: Vec3, dir: Vec3, tfar: f32) -> bool {
        self.any_hit(self.shadow, origin, dir, tfar)
    }

    /// True if any surface at all, dielectrics included, lies on the segment
    /// `origin + t·dir`, `t` in `(0, tfar)`: the any-hit form of
    /// `intersect(origin, dir, 0, tfar).is_some()`, for rays that only ask
    /// whether a point is the first surface seen (a camera path's next event).
    #[inline]
    pub fn blocked(&self, origin: Vec3, dir: Vec3, tfar: f32) -> bool {
        self.any_hit(self.scene, origin, dir, tfar)
    }

    /// One `rtcOccluded1` query of `scene` (this accelerator's `scene` or
    /// `shadow`) over `t` in `(0, tfar)`.
    #[inline(always)]
    fn any_hit(&self, scene: sys::RTCScene, origin: Vec3, dir: Vec3, tfar: f32) -> bool {
        // SAFETY: `scene` is one of this accelerator's committed scenes.
        unsafe { any_hit(scene, origin, dir, tfar) }
    }

    /// True if anything blocks `seg`.
    #[inline]
    pub fn occluded_segment(&self, seg: &Segment) -> bool {
        self.occluded(seg.origin, seg.dir, seg.tfar)
    }

    /// True if the opaque content of a filled socket blocks `seg` (for a
    /// scene without sockets, anything opaque): Precomputed MDLC's unknown
    /// pairs, whose segments the static scene was found not to block, need
    /// to ask only that, of a BVH a small fraction of the scene's.
    #[inline]
    pub fn occluded_by_content(&self, seg: &Segment) -> bool {
        self.any_hit(self.content, seg.origin, seg.dir, seg.tfar)
    }

    /// Occlusion of many segments at once. `out[i]` is true when
    /// `segments[i]` is blocked. `coherent`: the segments are ordered for
    /// coherence (runs of 16 with nearby origins and directions), and go to
    /// Embree as 16-wide packets (`rtcOccluded16`); otherwise through its
    /// stream API (`rtcOccluded1M`, flagged incoherent). Packets traced 8–18%
    /// more rays per second than the coherent-flagged stream on the hybrid
    /// method's batches (Country Kitchen, Cornell box).
    pub fn occluded_batch(&self, segments: &[Segment], coherent: bool, out: &mut Vec<bool>) {
        out.clear();
        if segments.is_empty() {
            return;
        }
        if coherent {
            self.occluded_packets(segments, out);
            return;
        }
        let mut rays: Vec<AlignedRay> = segments
            .iter()
            .map(|s| AlignedRay(make_ray(s.origin, s.dir, 0.0, s.tfar)))
            .collect();
        let mut ctx = context(false);
        for chunk in rays.chunks_mut(u32::MAX as usize) {
            // SAFETY: the rays are contiguous, 16-byte aligned, with a stride of
            // size_of::<AlignedRay>() (48 bytes) and live for the call.
            unsafe {
                sys::rtcOccluded1M(
                    self.shadow,
                    &mut ctx,
                    chunk.as_mut_ptr() as *mut sys::RTCRay,
                    chunk.len() as u32,
                    std::mem::size_of::<AlignedRay>(),
                )
            };
        }
        out.extend(rays.iter().map(|r| r.0.tfar < 0.0));
    }
}

/// The valid mask of a 16-wide packet (`rtcOccluded16` wants it 64-byte aligned).
#[repr(C, align(64))]
struct Valid16([i32; 16]);

impl Accel {
    /// [`Accel::occluded_batch`] of coherent segments: packets of 16 consecutive segments.
    fn occluded_packets(&self, segments: &[Segment], out: &mut Vec<bool>) {
        let mut ctx = context(true);
        out.reserve(segments.len());
        for chunk in segments.chunks(16) {
            // SAFETY: RTCRay16 is plain old data, for which all zeros is a valid value.
            let mut r: sys::RTCRay16 = unsafe { std::mem::zeroed() };
            let mut valid = Valid16([0; 16]);
            for (i, sg) in chunk.iter().enumerate() {
                valid.0[i] = -1;
                r.org_x[i] = sg.origin.x;
                r.org_y[i] = sg.origin.y;
                r.org_z[i] = sg.origin.z;
                r.dir_x[i] = sg.dir.x;
                r.dir_y[i] = sg.dir.y;
                r.dir_z[i] = sg.dir.z;
                r.tfar[i] = sg.tfar;
                r.mask[i] = u32::MAX;
            }
            // SAFETY: the packet and its mask are aligned as Embree requires
            // (RTCRay16 is 64-byte aligned by its definition, the mask by
            // Valid16's) and live for the call; lanes past the chunk are invalid.
            unsafe { sys::rtcOccluded16(valid.0.as_ptr(), self.shadow, &mut ctx, &mut r) };
            out.extend(r.tfar[..chunk.len()].iter().map(|&t| t < 0.0));
        }
    }
}

/// Set flush-to-zero and denormals-are-zero on the calling thread (Embree's
/// performance recommendation; the `embree` crate does not do it).
pub fn set_flush_denormals() {
    #[cfg(target_arch = "x86_64")]
    // SAFETY: reads and writes this thread's MXCSR register only.
    unsafe {
        let mut csr: u32 = 0;
        std::arch::asm!("stmxcsr [{}]", in(reg) &mut csr, options(nostack));
        csr |= 0x8040; // FTZ (bit 15) | DAZ (bit 6)
        std::arch::asm!("ldmxcsr [{}]", in(reg) &csr, options(nostack));
    }
}

/// True if flush-to-zero and denormals-are-zero are both set on this thread.
pub fn flush_denormals_set() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        let mut csr: u32 = 0;
        // SAFETY: reads this thread's MXCSR register only.
        unsafe { std::arch::asm!("stmxcsr [{}]", in(reg) &mut csr, options(nostack)) };
        csr & 0x8040 == 0x8040
    }
    #[cfg(not(target_arch = "x86_64"))]
    true
}

/// A rayon pool of `threads` threads (0 = one per core) whose threads set
/// flush-to-zero / denormals-are-zero before tracing.
pub fn thread_pool(threads: usize) -> Result<rayon::ThreadPool> {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .start_handler(|_| set_flush_denormals())
        .build()
        .map_err(|e| Error::InvalidParam(format!("could not start {threads} threads: {e}")))
}

/// True if the segment `origin + t·dir`, `t ∈ [0, tfar]`, meets the box.
#[inline]
pub fn segment_meets_box(seg: &Segment, b: &Aabb) -> bool {
    let inv = seg.dir.recip();
    let t0 = (b.min - seg.origin) * inv;
    let t1 = (b.max - seg.origin) * inv;
    let (lo, hi) = (t0.min(t1), t0.max(t1));
    // NaN (a zero direction component with the origin on a slab plane) must not
    // hide a crossing: treat it as unconstrained.
    let pick = |a: f32, fallback: f32| if a.is_nan() { fallback } else { a };
    let tmin = pick(lo.x, f32::NEG_INFINITY)
        .max(pick(lo.y, f32::NEG_INFINITY))
        .max(pick(lo.z, f32::NEG_INFINITY))
        .max(0.0);
    let tmax = pick(hi.x, f32::INFINITY)
        .min(pick(hi.y, f32::INFINITY))
        .min(pick(hi.z, f32::INFINITY))
        .min(seg.tfar);
    tmin <= tmax
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Vec2;
    use crate::scene::{Camera, Film, Material, MaterialId, SceneLight, TriangleMesh};

    /// A unit square in the plane z = 0 facing +z, and one at z = 1 facing -z.
    fn two_planes() -> Scene {
        let mut mesh = TriangleMesh::default();
        for (z, flip) in [(0.0f32, false), (1.0, true)] {
            let b = mesh.positions.len() as u32;
            for (x, y) in [(0.0, 0.0), (1.0, 0.0), (1.0, 1.0), (0.0, 1.0)] {
                mesh.positions.push(Vec3::new(x, y, z));
                mesh.normals.push(Vec3::ZERO);
                mesh.uvs.push(Vec2::ZERO);
            }
            let (t1, t2) = if flip {
                ([b, b + 2, b + 1], [b, b + 3, b + 2])
            } else {
                ([b, b + 1, b + 2], [b, b + 2, b + 3])
            };
            mesh.indices.extend([t1, t2]);
            mesh.material.extend([MaterialId(0), MaterialId(0)]);
        }
        Scene::new(
            "test",
            Camera {
                position: Vec3::ZERO,
                look_at: Vec3::Z,
                up: Vec3::Y,
                fov_y_deg: 45.0,
                fov_axis: crate::scene::FovAxis::Vertical,
                mirror_x: false,
                aperture_radius: 0.0,
                focus_distance: None,
            },
            Film { width: 4, height: 4 },
            mesh,
            vec![Material::default()],
            vec![SceneLight::Point {
                position: Vec3::splat(0.5),
                intensity: Vec3::ONE,
            }],
        )
    }

    #[test]
    fn closest_hit_and_occlusion() {
        let s = two_planes();
        let a = Accel::build(&s).unwrap();
        let h = a
            .intersect(Vec3::new(0.3, 0.4, 0.5), Vec3::Z, 0.0, f32::INFINITY)
            .unwrap();
        assert!((h.t - 0.5).abs() < 1e-5);
        assert!(h.prim >= 2);
        assert!(a
            .intersect(Vec3::new(2.0, 0.4, 0.5), Vec3::Z, 0.0, f32::INFINITY)
            .is_none());
        assert!(a.occluded(Vec3::new(0.5, 0.5, -1.0), Vec3::Z, 1.5));
        assert!(!a.occluded(Vec3::new(0.5, 0.5, -1.0), Vec3::Z, 0.9));
    }

    #[test]
    fn blocked_is_a_closest_hit_within_the_segment_glass_included() {
        let mut s = two_planes();
        // The far plane (triangles 2 and 3) of glass: shadow rays pass it, `blocked` does not.
        s.materials.push(Material {
            specular_kind: crate::scene::material::Specular::Dielectric {
                eta: 1.5,
                tint: Vec3::ONE,
            },
            ..Material::default()
        });
        s.mesh.material[2] = MaterialId(1);
        s.mesh.material[3] = MaterialId(1);
        let a = Accel::build(&s).unwrap();
        assert!(a.has_transparent());
        let mut rng = crate::math::Rng::new(8, 0, 0);
        let (mut hits, mut glass) = (0, 0);
        for _ in 0..20_000 {
            let o = Vec3::new(
                rng.next_f32() * 2.0 - 0.5,
                rng.next_f32() * 2.0 - 0.5,
                rng.next_f32() * 2.0 - 1.0,
            );
            let d = crate::math::sample_uniform_sphere(crate::math::Vec2::new(rng.next_f32(), rng.next_f32()));
            let t = rng.next_f32() * 3.0;
            let b = a.blocked(o, d, t);
            assert_eq!(b, a.intersect(o, d, 0.0, t).is_some(), "{o} {d} {t}");
            hits += b as u32;
            glass += (b && !a.occluded(o, d, t)) as u32;
        }
        assert!(hits > 1000 && glass > 100, "{hits} blocked, {glass} only by glass");
    }

    #[test]
    fn offset_points_do_not_self_shadow() {
        let s = two_planes();
        let a = Accel::build(&s).unwrap();
        let mut rng = crate::math::Rng::new(3, 0, 0);
        for _ in 0..10_000 {
            let p = Vec3::new(rng.next_f32(), rng.next_f32(), 0.0);
            let q = Vec3::new(rng.next_f32(), rng.next_f32(), 1.0);
            let po = offset_ray_origin(p, Vec3::Z);
            let qo = offset_ray_origin(q, -Vec3::Z);
            assert!(!a.occluded_segment(&Segment::between(po, qo)), "{p} -> {q}");
        }
    }

    #[test]
    fn batch_matches_single_rays() {
        let s = two_planes();
        let a = Accel::build(&s).unwrap();
        let mut rng = crate::math::Rng::new(5, 0, 0);
        let segs: Vec<Segment> = (0..1000)
            .map(|_| {
                let o = Vec3::new(rng.next_f32() * 2.0 - 0.5, rng.next_f32() * 2.0 - 0.5, -0.5);
                Segment {
                    origin: o,
                    dir: Vec3::new(0.1, 0.0, 1.0),
                    tfar: rng.next_f32() * 2.0,
                }
            })
            .collect();
        let mut out = Vec::new();
        for coherent in [false, true] {
            a.occluded_batch(&segs, coherent, &mut out);
            for (s, &o) in segs.iter().zip(&out) {
                assert_eq!(o, a.occluded_segment(s));
            }
        }
    }

    /// A partial shadow scene answers as an accelerator built over exactly
    /// its triangles: the static part alone, or with one socket's content,
    /// whether the accelerator was built whole or from parts.
    #[test]
    fn partial_shadows_see_the_static_part_and_one_socket() {
        let base = crate::scene::cornell::cornell_box_with_sockets();
        let pick = |v: &[(&str, &str)]| -> Scene {
            let v: Vec<(String, String)> = v.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect();
            base.with_variants(&v).unwrap()
        };
        let both = pick(&[("short", "block"), ("tall", "block")]);
        let refs = [
            (None, Accel::build(&pick(&[])).unwrap()),
            (Some(0), Accel::build(&pick(&[("short", "block")])).unwrap()),
            (Some(1), Accel::build(&pick(&[("tall", "block")])).unwrap()),
        ];
        assert_eq!(both.sockets[0].name, "short");
        let whole = Accel::build(&both).unwrap();
        let mut parts = AccelParts::new(&both, &AccelParams::default()).unwrap();
        let instanced = parts.accel(&both).unwrap();
        let mut rng = crate::math::Rng::new(11, 0, 0);
        let segs: Vec<Segment> = (0..20_000)
            .map(|_| {
                let o = Vec3::new(rng.next_f32(), rng.next_f32() * 0.6, rng.next_f32()) * 556.0;
                let d = crate::math::sample_uniform_sphere(crate::math::Vec2::new(rng.next_f32(), rng.next_f32()));
                Segment {
                    origin: o,
                    dir: d,
                    tfar: rng.next_f32() * 600.0,
                }
            })
            .collect();
        for accel in [&whole, &instanced] {
            for (socket, reference) in &refs {
                let partial = accel.partial_shadow(&both, *socket).unwrap();
                let mut blocked = 0;
                for s in &segs {
                    let want = reference.occluded_segment(s);
                    assert_eq!(partial.occluded(s), want, "socket {socket:?}, {s:?}");
                    blocked += want as u32;
                }
                assert!(blocked > 2000, "socket {socket:?}: {blocked} blocked");
            }
            // The content's own: more blocked with it than without.
            let (p0, p1) = (
                accel.partial_shadow(&both, None).unwrap(),
                accel.partial_shadow(&both, Some(1)).unwrap(),
            );
            let extra = segs.iter().filter(|s| p1.occluded(s) && !p0.occluded(s)).count();
            assert!(extra > 200, "{extra} segments only the tall block blocks");
        }
    }

    #[test]
    fn pool_threads_flush_denormals() {
        let pool = thread_pool(2).unwrap();
        let all = pool.install(|| {
            use rayon::prelude::*;
            (0..64).into_par_iter().all(|_| flush_denormals_set())
        });
        assert!(all);
    }
}
