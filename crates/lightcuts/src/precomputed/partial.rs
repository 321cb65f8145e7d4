//! Precomputed MDLC split for scale-out (issue 13): stages (a)–(b) of
//! [`super::precompute()`] run once ([`prepare`]), stage (c) runs over any
//! range of tiles anywhere ([`TileWorker::compute`], from the shared stages'
//! bytes), and [`merge`] writes the tiles into one cache that is
//! byte-identical to the single-process one.
//!
//! Why the split is exact: the static lights travel as the very bytes the
//! cache stores ([`StaticLights`]' blob: VPLs, saved particles, path count,
//! rebuilt with [`StaticLights::from_parts`] as a pmdlc render rebuilds
//! them), the static light tree is built from them deterministically, and
//! every pixel's cut draws from its own random stream (seed, pixel), so a
//! tile's records do not depend on which process computed it or on which
//! other tiles it computed. The tests compare the merged file with
//! [`super::precompute()`]'s byte for byte.

use super::cache::{CacheWriter, CutNode, PixelRecord, TileGrid};
use super::lights::StaticLights;
use super::particles::socket_boxes;
use super::{
    cache_key, decode_static, encode_materials, encode_static, points_hash, PrecomputeParams, PrecomputeStats,
    MATERIALS_BLOB, STATIC_BLOB,
};
use crate::accel::Accel;
use crate::control::CancelToken;
use crate::cut::refine::{refine, CutContext, CutScratch};
use crate::error::{Error, Result};
use crate::gather::point::points_for_pixel_watching;
use crate::gather::{GatherPoint, GatherTree};
use crate::light_tree::LightTrees;
use crate::math::{Rng, Vec3};
use crate::render::STREAM_GATHER_TREE;
use crate::scene::{Film, Scene};
use crate::session::{RenderRequest, Session};
use rayon::prelude::*;
use std::ops::Range;
use std::path::Path;
use std::time::Instant;

/// First bytes of a [`TileWorker::compute`] result.
const PART_MAGIC: &[u8; 8] = b"LCPTILE1";

/// The scene and settings [`Session::precompute`] precomputes for `request`
/// (the scene as loaded with the request's diffuse edits, film and camera;
/// the resolved settings' precompute parameters).
pub fn session_input(session: &Session, request: &RenderRequest) -> Result<(Scene, PrecomputeParams)> {
    let settings = session.resolve(request)?;
    let mut scene = session.scene().clone();
    for (name, rgb) in &request.kd {
        scene.set_diffuse(name, Vec3::from_array(*rgb))?;
    }
    scene.film = Film {
        width: settings.render.width,
        height: settings.render.height,
    };
    if let Some(c) = &request.camera {
        scene.camera = *c;
    }
    Ok((scene, settings.precompute_params()))
}

/// The tile layout of the cache of `params`.
pub fn tile_grid(params: &PrecomputeParams) -> TileGrid {
    TileGrid {
        width: params.render.width,
        height: params.render.height,
        tile_size: params.tile_size,
    }
}

/// Stages (a)–(b) shared by every tile: the static particle trace of
/// `scene`'s static part, as the bytes the cache stores (its static-lights
/// section). Deterministic from the seed.
pub fn prepare(scene: &Scene, params: &PrecomputeParams) -> Result<Vec<u8>> {
    params.render.validate()?;
    let scene = scene.with_variants(&[])?;
    let accel = Accel::build_with(&scene, &params.accel)?;
    let st = StaticLights::trace(&scene, &accel, &params.lights)?;
    encode_static(&st)
}

fn static_lights(scene: &Scene, params: &PrecomputeParams, shared: &[u8]) -> Result<StaticLights> {
    decode_static(shared)
        .and_then(|blob| blob.lights(scene, &params.lights))
        .map_err(Error::InvalidParam)
}

/// Stage (c) over ranges of tiles: the static scene, its accelerator, the
/// static lights and their tree, built once per process from [`prepare`]'s bytes.
pub struct TileWorker {
    scene: Scene,
    accel: Accel,
    st: StaticLights,
    trees: LightTrees,
    params: PrecomputeParams,
    grid: TileGrid,
}

impl TileWorker {
    /// A worker for `scene` (as given to [`prepare`]) and `params`, from the shared stages' bytes.
    pub fn new(scene: &Scene, params: &PrecomputeParams, shared: &[u8]) -> Result<TileWorker> {
        params.render.validate()?;
        let scene = scene.with_variants(&[])?;
        let accel = Accel::build_with(&scene, &params.accel)?;
        let st = static_lights(&scene, params, shared)?;
        let trees = LightTrees::build(&st.set, &params.tree);
        Ok(TileWorker {
            scene,
            accel,
            st,
            trees,
            params: params.clone(),
            grid: tile_grid(params),
        })
    }

    /// The tile layout.
    pub fn grid(&self) -> TileGrid {
        self.grid
    }

    /// The records of tiles `tiles` (in the current rayon pool), encoded for
    /// [`merge`]. Stops with [`Error::Cancelled`] once `cancel` is cancelled.
    pub fn compute(&self, tiles: Range<usize>, cancel: &CancelToken) -> Result<Vec<u8>> {
        let count = self.grid.count() as usize;
        if tiles.start > tiles.end || tiles.end > count {
            return Err(Error::InvalidParam(format!(
                "precompute: tiles {}..{} of {count}",
                tiles.start, tiles.end
            )));
        }
        let mut ctx = CutContext::new(&self.accel, &self.st.set, &self.trees);
        ctx.unknown_boxes = socket_boxes(&self.scene);
        let r = &self.params.render;
        let cut_params = r.cut_params();
        let sampling = r.sampling();
        let (scene, grid, ctx) = (&self.scene, self.grid, &ctx);
        type TileOut = (Vec<PixelRecord>, [u64; 6]);
        let out: Vec<Result<TileOut>> = tiles
            .clone()
            .into_par_iter()
            .map_init(
                || (Vec::<GatherPoint>::new(), GatherTree::default(), CutScratch::default()),
                |(points, gt, scratch), i| {
                    if cancel.is_cancelled() {
                        return Err(Error::Cancelled);
                    }
                    let (x0, y0, x1, y1) = grid.rect(i);
                    let mut records = Vec::with_capacity(grid.pixels(i));
                    // resolved, cut, socket, unknown nodes, cut pairs, rays
                    let mut c = [0u64; 6];
                    for y in y0..y1 {
                        for x in x0..x1 {
                            let crossed = points_for_pixel_watching(
                                scene,
                                &self.accel,
                                (x, y),
                                &sampling,
                                points,
                                &ctx.unknown_boxes,
                            );
                            let conditional = crossed.then(|| points_hash(points));
                            let pixel = y as u64 * r.width as u64 + x as u64;
                            let mut rng = Rng::new(r.seed, STREAM_GATHER_TREE, pixel);
                            gt.build(points);
                            let res = refine(ctx, gt, &cut_params, scratch, &mut rng);
                            c[4] += res.cut_size as u64;
                            c[5] += res.shadow_rays as u64;
                            records.push(super::precompute::pixel_record(
                                scratch.live_pairs(ctx, gt),
                                conditional,
                                res.cut_size >= cut_params.max_cut,
                                &mut c,
                            )?);
                        }
                    }
                    Ok((records, c))
                },
            )
            .collect();
        let mut bytes = PART_MAGIC.to_vec();
        put_u64(&mut bytes, tiles.start as u64);
        put_u64(&mut bytes, tiles.end as u64);
        for o in out {
            let (records, c) = o?;
            c.iter().for_each(|&x| put_u64(&mut bytes, x));
            put_u64(&mut bytes, records.len() as u64);
            for rec in &records {
                encode(rec, &mut bytes);
            }
        }
        Ok(bytes)
    }
}

fn put_u64(out: &mut Vec<u8>, x: u64) {
    out.extend_from_slice(&x.to_le_bytes());
}

fn put_rgb(out: &mut Vec<u8>, c: &[f32; 3]) {
    c.iter().for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
}

fn encode(r: &PixelRecord, out: &mut Vec<u8>) {
    match r {
        PixelRecord::Recompute => out.push(0),
        PixelRecord::Resolved(c) => {
            out.push(1);
            put_rgb(out, c);
        }
        PixelRecord::Cut { base, nodes, capped } => {
            out.push(if *capped { 4 } else { 2 });
            put_rgb(out, base);
            put_u64(out, nodes.len() as u64);
            nodes.iter().for_each(|n| out.extend_from_slice(&n.to_bytes()));
        }
        PixelRecord::Conditional { points, record } => {
            out.push(3);
            put_u64(out, *points);
            encode(record, out);
        }
    }
}

struct Reader<'a> {
    data: &'a [u8],
    pos: usize,
}

impl Reader<'_> {
    fn take(&mut self, n: usize) -> Option<&[u8]> {
        let s = self.data.get(self.pos..self.pos.checked_add(n)?)?;
        self.pos += n;
        Some(s)
    }
    fn u8(&mut self) -> Option<u8> {
        self.take(1).map(|b| b[0])
    }
    fn u64(&mut self) -> Option<u64> {
        self.take(8).map(|b| u64::from_le_bytes(b.try_into().expect("8 bytes")))
    }
    fn rgb(&mut self) -> Option<[f32; 3]> {
        let b = self.take(12)?;
        let f = |i: usize| f32::from_le_bytes(b[i..i + 4].try_into().expect("4 bytes"));
        Some([f(0), f(4), f(8)])
    }
    fn record(&mut self, nested: bool) -> Option<PixelRecord> {
        Some(match self.u8()? {
            0 if !nested => PixelRecord::Recompute,
            1 => PixelRecord::Resolved(self.rgb()?),
            tag @ (2 | 4) => {
                let capped = tag == 4;
                let base = self.rgb()?;
                let n = usize::try_from(self.u64()?).ok()?;
                let bytes = self.take(n.checked_mul(8)?)?;
                let nodes = bytes
                    .chunks_exact(8)
                    .map(|b| b.try_into().ok().and_then(CutNode::from_bytes))
                    .collect::<Option<Vec<_>>>()?;
                PixelRecord::Cut { base, nodes, capped }
            }
            3 if !nested => PixelRecord::Conditional {
                points: self.u64()?,
                record: Box::new(self.record(true)?),
            },
            _ => return None,
        })
    }
}

/// Write the tiles of `parts` (results of [`TileWorker::compute`], in any
/// order, together covering every tile once) with the shared stages' bytes
/// into the cache file `path`, atomically: the same bytes
/// [`super::precompute()`] writes for `scene` and `params`. The stats count
/// the records; their times are the merge's only.
pub fn merge(
    scene: &Scene,
    params: &PrecomputeParams,
    shared: &[u8],
    parts: &[&[u8]],
    path: &Path,
) -> Result<PrecomputeStats> {
    params.render.validate()?;
    let key = cache_key(scene, params);
    let stat = scene.with_variants(&[])?;
    let st = static_lights(&stat, params, shared)?;
    let r = &params.render;
    let mut writer = CacheWriter::new(key, r.width, r.height, params.tile_size)?;
    let grid = writer.grid();
    let mut seen = vec![false; grid.count() as usize];
    let mut stats = PrecomputeStats {
        static_lights: st.set.len(),
        static_vpls: st.set.vpl_count,
        saved_particles: st.saved.len(),
        particle_paths: st.paths,
        ..Default::default()
    };
    let mut cut_pairs = 0u64;
    let bad = |msg: String| Error::InvalidParam(format!("precompute merge: {msg}"));
    for (k, part) in parts.iter().enumerate() {
        let mut rd = Reader { data: part, pos: 0 };
        if rd.take(8) != Some(PART_MAGIC.as_slice()) {
            return Err(bad(format!("part {k} is not a tile result")));
        }
        let (start, end) = match (rd.u64(), rd.u64()) {
            (Some(s), Some(e)) if s <= e && e <= grid.count() => (s as usize, e as usize),
            _ => return Err(bad(format!("part {k} has a bad tile range"))),
        };
        for (j, done) in seen[start..end].iter_mut().enumerate() {
            let i = start + j;
            if std::mem::replace(done, true) {
                return Err(bad(format!("tile {i} given twice")));
            }
            let mut c = [0u64; 6];
            for x in &mut c {
                *x = rd.u64().ok_or_else(|| bad(format!("part {k} is truncated")))?;
            }
            let n = rd.u64().ok_or_else(|| bad(format!("part {k} is truncated")))?;
            let records = (0..n)
                .map(|_| rd.record(false))
                .collect::<Option<Vec<_>>>()
                .ok_or_else(|| bad(format!("part {k} is malformed at tile {i}")))?;
            writer.add_tile(i, &records)?;
            stats.resolved_pixels += c[0];
            stats.cut_pixels += c[1];
            stats.socket_pixels += c[2];
            stats.unknown_nodes += c[3];
            cut_pairs += c[4];
            stats.shadow_rays += c[5];
        }
        if rd.pos != part.len() {
            return Err(bad(format!("part {k} has trailing bytes")));
        }
    }
    if let Some(i) = seen.iter().position(|s| !s) {
        return Err(bad(format!("tile {i} is missing")));
    }
    let cached = stats.resolved_pixels + stats.cut_pixels;
    stats.cut_mean = if cached > 0 {
        cut_pairs as f64 / cached as f64
    } else {
        0.0
    };
    let t = Instant::now();
    writer.add_blob(STATIC_BLOB, shared.to_vec())?;
    writer.add_blob(MATERIALS_BLOB, encode_materials(&stat)?)?;
    stats.cache_bytes = writer.write(path)?;
    stats.write_seconds = t.elapsed().as_secs_f64();
    Ok(stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::control::CancelToken;

    fn settings() -> RenderRequest {
        let mut req = RenderRequest::new("mdlc".parse().unwrap());
        req.settings.width = Some(40);
        req.settings.height = Some(30);
        req.settings.spp = Some(2);
        req.settings.indirect = Some(2000);
        req
    }

    #[test]
    fn merged_tiles_are_the_single_process_cache() {
        let mut s = Session::load("builtin:cornell-sockets").unwrap();
        let req = settings();
        let dir = tempfile::tempdir().unwrap();
        let single = dir.path().join("single.lcpc");
        s.precompute(&single, &req, &|_, _, _| {}, &CancelToken::new()).unwrap();
        let (scene, mut params) = session_input(&s, &req).unwrap();
        params.tile_size = 16; // the session's default (32) would give two tiles only
        let single16 = dir.path().join("single16.lcpc");
        super::super::precompute(&scene, &params, &single16, &|_, _, _| {}).unwrap();
        let (_, default_params) = session_input(&s, &req).unwrap();
        for (params, reference) in [(default_params, &single), (params, &single16)] {
            let shared = prepare(&scene, &params).unwrap();
            let n = tile_grid(&params).count() as usize;
            // two workers, the second taking the first and last tiles
            let w1 = TileWorker::new(&scene, &params, &shared).unwrap();
            let w2 = TileWorker::new(&scene, &params, &shared).unwrap();
            let cancel = CancelToken::new();
            let mid = n / 2;
            let a = w1.compute(1..mid, &cancel).unwrap();
            let b = w2.compute(mid..n, &cancel).unwrap();
            let c = w2.compute(0..1, &cancel).unwrap();
            let merged = dir.path().join("merged.lcpc");
            let st = merge(&scene, &params, &shared, &[&b, &c, &a], &merged).unwrap();
            assert_eq!(std::fs::read(&merged).unwrap(), std::fs::read(reference).unwrap());
            assert!(st.cache_bytes > 0);
            // a missing or doubled tile is refused
            assert!(merge(&scene, &params, &shared, &[&a, &b], &merged)
                .unwrap_err()
                .to_string()
                .contains("tile 0 is missing"));
            assert!(merge(&scene, &params, &shared, &[&a, &b, &c, &c], &merged)
                .unwrap_err()
                .to_string()
                .contains("given twice"));
        }
    }

    #[test]
    fn cancelled_tiles_stop() {
        let s = Session::load("builtin:cornell-sockets").unwrap();
        let (scene, params) = session_input(&s, &settings()).unwrap();
        let shared = prepare(&scene, &params).unwrap();
        let w = TileWorker::new(&scene, &params, &shared).unwrap();
        let cancel = CancelToken::new();
        cancel.cancel();
        assert!(matches!(w.compute(0..1, &cancel), Err(Error::Cancelled)));
        assert!(w.compute(0..99, &CancelToken::new()).is_err());
    }
}
