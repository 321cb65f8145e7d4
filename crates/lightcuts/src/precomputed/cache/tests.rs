//! Tests of the cache format: round trips, and refusal of every kind of bad file.

use super::*;
use rand_core::{RngCore, SeedableRng};

fn key(eps: f32, camera: u64) -> CacheKey {
    CacheKey::new()
        .hashed(
            "scene",
            FingerprintBuilder::new().f32s("positions", &[0.0, 1.0, 2.0]).finish(),
        )
        .hashed("camera", FingerprintBuilder::new().u64("camera", camera).finish())
        .value("film", "7x5")
        .f32("epsilon", eps)
}

fn random_records(rng: &mut rand_pcg::Pcg64, n: usize) -> Vec<PixelRecord> {
    let f = |rng: &mut rand_pcg::Pcg64| (rng.next_u32() as f32) / 1e6;
    (0..n)
        .map(|_| match rng.next_u32() % 4 {
            0 => PixelRecord::Recompute,
            3 => PixelRecord::Conditional {
                points: u64::from(rng.next_u32()) << 20,
                record: Box::new(PixelRecord::Resolved([f(rng), f(rng), f(rng)])),
            },
            1 => PixelRecord::Resolved([f(rng), f(rng), f(rng)]),
            _ => {
                let count = (rng.next_u32() % 20) as usize;
                let nodes = (0..count)
                    .map(|_| {
                        let vis = [Visibility::Visible, Visibility::Occluded, Visibility::Unknown]
                            [(rng.next_u32() % 3) as usize];
                        CutNode::new(
                            rng.next_u32(),
                            rng.next_u32() & MAX_GATHER_NODE,
                            rng.next_u32() & MAX_REPRESENTATIVE,
                            vis,
                        )
                        .unwrap()
                    })
                    .collect();
                PixelRecord::Cut {
                    base: [f(rng), f(rng), f(rng)],
                    nodes,
                    capped: rng.next_u32() & 1 == 1,
                }
            }
        })
        .collect()
}

/// A 7×5 image in tiles of 3 (3×2 tiles, partial edges), tiles added in
/// reverse order, plus two blobs. Returns the file's path and the records.
fn write_sample(dir: &Path) -> (PathBuf, Vec<Vec<PixelRecord>>) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let mut w = CacheWriter::new(key(0.01, 1), 7, 5, 3).unwrap();
    let grid = w.grid();
    assert_eq!(grid.count(), 6);
    let tiles: Vec<_> = (0..6).map(|i| random_records(&mut rng, grid.pixels(i))).collect();
    for i in (0..6).rev() {
        w.add_tile(i, &tiles[i]).unwrap();
    }
    w.add_blob("particles", (0..=255u8).cycle().take(1000).collect())
        .unwrap();
    w.add_blob("empty", Vec::new()).unwrap();
    let path = dir.join("cache.lcp");
    let len = w.write(&path).unwrap();
    assert_eq!(len, std::fs::metadata(&path).unwrap().len());
    (path, tiles)
}

fn open_err(path: &Path, key: &CacheKey) -> String {
    match CacheReader::open(path, key) {
        Ok(_) => panic!("cache at {} was accepted", path.display()),
        Err(e @ (Error::Cache { .. } | Error::CacheFile { .. })) => e.to_string(),
        Err(e) => panic!("expected a cache error, got {e}"),
    }
}

#[test]
fn round_trip() {
    let dir = tempfile::tempdir().unwrap();
    let (path, tiles) = write_sample(dir.path());
    let r = CacheReader::open(&path, &key(0.01, 1)).unwrap();
    assert_eq!(r.tile_count(), 6);
    assert_eq!(r.grid().rect(5), (6, 3, 7, 5));
    for i in [3, 0, 5, 1, 4, 2] {
        assert_eq!(r.read_tile(i).unwrap(), tiles[i], "tile {i}");
    }
    let p = r.blob("particles").unwrap().unwrap();
    assert_eq!(p.len(), 1000);
    assert_eq!(p[300], (300 % 256) as u8);
    assert_eq!(r.blob("empty").unwrap(), Some(Vec::new()));
    assert_eq!(r.blob("tree").unwrap(), None);
    assert_eq!(r.blob_names().collect::<Vec<_>>(), ["particles", "empty"]);
    assert!(r.read_tile(6).is_err());
}

#[test]
fn missing_tile_refused() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = CacheWriter::new(key(0.01, 1), 4, 4, 2).unwrap();
    w.add_tile(0, &vec![PixelRecord::Recompute; 4]).unwrap();
    assert!(w.add_tile(1, &vec![PixelRecord::Recompute; 3]).is_err());
    assert!(w.add_tile(4, &vec![PixelRecord::Recompute; 4]).is_err());
    let path = dir.path().join("c");
    assert!(w.write(&path).unwrap_err().to_string().contains("tile 1"));
    assert!(!path.exists());
    assert!(w.add_blob("x", vec![]).is_ok() && w.add_blob("x", vec![]).is_err());
}

#[test]
fn failed_write_leaves_no_file() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = CacheWriter::new(key(0.01, 1), 1, 1, 8).unwrap();
    w.add_tile(0, &[PixelRecord::Resolved([1.0, 2.0, 3.0])]).unwrap();
    // The target is a non-empty directory: the rename fails.
    let target = dir.path().join("busy");
    std::fs::create_dir(&target).unwrap();
    std::fs::write(target.join("keep"), b"x").unwrap();
    assert!(w.write(&target).is_err());
    let names: Vec<_> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(names, ["busy"], "temporary file left behind");
    // An existing cache is replaced whole or not at all.
    let path = dir.path().join("c");
    w.write(&path).unwrap();
    assert!(w.write(&dir.path().join("no/such/dir/c")).is_err());
    assert!(CacheReader::open(&path, &key(0.01, 1)).is_ok());
}

#[test]
fn refuses_other_inputs_naming_the_part() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = write_sample(dir.path());
    let msg = open_err(&path, &key(0.02, 1));
    assert!(msg.contains("another epsilon (0.01 vs 0.02"), "{msg}");
    let msg = open_err(&path, &key(0.01, 2));
    assert!(msg.contains("another camera"), "{msg}");
    let mut k = key(0.01, 1);
    k.parts[0].hash[0] ^= 1;
    let msg = open_err(&path, &k);
    assert!(msg.contains("another scene"), "{msg}");
    let mut k = key(0.01, 1);
    k.parts[2] = KeyPart {
        name: "film".into(),
        hash: FingerprintBuilder::new().str("film", "8x5").finish(),
        display: "8x5".into(),
    };
    let msg = open_err(&path, &k);
    assert!(msg.contains("another film (7x5 vs 8x5"), "{msg}");
    let msg = open_err(&path, &key(0.01, 1).value("seed", 3));
    assert!(msg.contains("no `seed`"), "{msg}");
    let mut k = key(0.01, 1);
    k.parts.pop();
    let msg = open_err(&path, &k);
    assert!(msg.contains("`epsilon`"), "{msg}");
}

#[test]
fn refuses_wrong_magic_and_version() {
    let dir = tempfile::tempdir().unwrap();
    let (path, _) = write_sample(dir.path());
    let good = std::fs::read(&path).unwrap();
    let mut bad = good.clone();
    bad[0] = b'X';
    std::fs::write(&path, &bad).unwrap();
    assert!(open_err(&path, &key(0.01, 1)).contains("magic"));
    let mut bad = good.clone();
    bad[8..12].copy_from_slice(&0u32.to_le_bytes());
    std::fs::write(&path, &bad).unwrap();
    let msg = open_err(&path, &key(0.01, 1));
    assert!(
        msg.contains(&format!("format version 0, this build reads {FORMAT_VERSION}")),
        "{msg}"
    );
}

#[test]
fn refuses_truncated_at_every_offset() {
    let dir = tempfile::tempdir().unwrap();
    let (path, tiles) = write_sample(dir.path());
    let good = std::fs::read(&path).unwrap();
    let cut = dir.path().join("cut");
    for len in 0..good.len() {
        std::fs::write(&cut, &good[..len]).unwrap();
        let msg = open_err(&cut, &key(0.01, 1));
        assert!(msg.contains("truncated"), "at {len}: {msg}");
    }
    // Extra bytes are refused too.
    let mut long = good.clone();
    long.push(0);
    std::fs::write(&cut, &long).unwrap();
    assert!(open_err(&cut, &key(0.01, 1)).contains("corrupt"));
    // A file shortened after it was opened: reading a tile says truncated.
    std::fs::write(&cut, &good).unwrap();
    let r = CacheReader::open(&cut, &key(0.01, 1)).unwrap();
    std::fs::write(&cut, &good[..good.len() - 1100]).unwrap();
    let last = tiles.len() - 1;
    let msg = r.read_tile(last).unwrap_err().to_string();
    assert!(msg.contains("truncated"), "{msg}");
}

#[test]
fn detects_every_flipped_byte() {
    let dir = tempfile::tempdir().unwrap();
    let (path, tiles) = write_sample(dir.path());
    let good = std::fs::read(&path).unwrap();
    let bad_path = dir.path().join("bad");
    let k = key(0.01, 1);
    for at in 0..good.len() {
        let mut bad = good.clone();
        bad[at] ^= 0x10;
        std::fs::write(&bad_path, &bad).unwrap();
        let found = match CacheReader::open(&bad_path, &k) {
            Err(Error::Cache { .. } | Error::CacheFile { .. }) => true,
            Err(e) => panic!("byte {at}: unexpected error {e}"),
            Ok(r) => {
                let mut any = false;
                for (i, tile) in tiles.iter().enumerate() {
                    match r.read_tile(i) {
                        Ok(t) => assert_eq!(&t, tile, "byte {at} changed tile {i} silently"),
                        Err(e) => {
                            assert!(e.to_string().contains(&format!("corrupt cache: tile {i}")), "{e}");
                            any = true;
                        }
                    }
                }
                match r.blob("particles") {
                    Ok(b) => assert_eq!(b, Some(good[good.len() - 1000..].to_vec()), "byte {at}"),
                    Err(_) => any = true,
                }
                any |= r.blob("empty").is_err();
                any
            }
        };
        assert!(found, "flipped byte {at} went unnoticed");
    }
}

#[test]
fn corrupt_tile_structure_is_an_error_not_a_panic() {
    // A tile whose CRC matches but whose records claim too many nodes.
    let dir = tempfile::tempdir().unwrap();
    let mut w = CacheWriter::new(key(0.01, 1), 1, 1, 1).unwrap();
    w.tiles[0] = Some(
        [u32::MAX - 2]
            .iter()
            .flat_map(|v| v.to_le_bytes())
            .chain([0u8; 12])
            .collect(),
    );
    let path = dir.path().join("c");
    w.write(&path).unwrap();
    let r = CacheReader::open(&path, &key(0.01, 1)).unwrap();
    assert!(r.read_tile(0).unwrap_err().to_string().contains("malformed"));
    // Visibility value 3 is refused.
    assert!(CutNode::from_bytes([0, 0, 0, 0, 0, 0, 0, 0xC0]).is_none());
}

#[test]
fn node_packing_and_limits() {
    let n = CutNode::new(u32::MAX, MAX_GATHER_NODE, MAX_REPRESENTATIVE, Visibility::Unknown).unwrap();
    assert_eq!((n.light, n.gather(), n.representative()), (u32::MAX, 32767, 32767));
    assert_eq!(n.visibility(), Visibility::Unknown);
    let m = CutNode::new(5, 1, 2, Visibility::Occluded).unwrap();
    assert_eq!(
        (m.gather(), m.representative(), m.visibility()),
        (1, 2, Visibility::Occluded)
    );
    assert_eq!(CutNode::from_bytes(m.to_bytes()), Some(m));
    assert_eq!(std::mem::size_of::<CutNode>(), 8);
    assert!(CutNode::new(0, MAX_GATHER_NODE + 1, 0, Visibility::Visible).is_err());
    assert!(CutNode::new(0, 0, MAX_REPRESENTATIVE + 1, Visibility::Visible).is_err());
    let cut = PixelRecord::Cut {
        base: [0.0; 3],
        nodes: vec![m; 10],
        capped: true,
    };
    assert_eq!(cut.encoded_len(), 16 + 80);
}

#[test]
fn fingerprint_is_stable_and_canonical() {
    // Labels and boundaries matter: these encode differently.
    let a = FingerprintBuilder::new().bytes("a", b"bc").finish();
    let b = FingerprintBuilder::new().bytes("ab", b"c").finish();
    let c = FingerprintBuilder::new().bytes("a", b"b").bytes("", b"c").finish();
    assert!(a != b && a != c && b != c);
    assert_eq!(a, FingerprintBuilder::new().bytes("a", b"bc").finish());
    assert_ne!(
        FingerprintBuilder::new().f32("x", 0.0).finish(),
        FingerprintBuilder::new().f32("x", -0.0).finish()
    );
    assert_ne!(key(0.01, 1).fingerprint(), key(0.01, 2).fingerprint());
}

/// A cache's key names the camera paths' sampling version: a cache whose
/// precompute drew its gather points with another version is refused,
/// naming it, rather than read against the points this build draws.
#[test]
fn a_cache_from_other_camera_path_sampling_is_refused() {
    use crate::gather::point::CAMERA_PATHS_VERSION;
    let scene = crate::scene::cornell::cornell_box();
    let params = crate::precomputed::PrecomputeParams::default();
    let now = crate::precomputed::cache_key(&scene, &params);
    let at = now
        .parts
        .iter()
        .position(|p| p.name == "camera path sampling")
        .expect("the key names the camera paths' sampling");
    assert_eq!(now.parts[at].display, CAMERA_PATHS_VERSION.to_string());
    let mut old = now.clone();
    let before = CAMERA_PATHS_VERSION - 1;
    old.parts[at] = KeyPart {
        name: "camera path sampling".into(),
        hash: FingerprintBuilder::new()
            .str("camera path sampling", &before.to_string())
            .finish(),
        display: before.to_string(),
    };
    let dir = tempfile::tempdir().unwrap();
    let mut w = CacheWriter::new(old, 1, 1, 8).unwrap();
    w.add_tile(0, &[PixelRecord::Resolved([1.0, 2.0, 3.0])]).unwrap();
    let path = dir.path().join("c");
    w.write(&path).unwrap();
    let msg = open_err(&path, &now);
    assert!(
        msg.contains(&format!(
            "another camera path sampling ({before} vs {CAMERA_PATHS_VERSION}"
        )),
        "{msg}"
    );
}
