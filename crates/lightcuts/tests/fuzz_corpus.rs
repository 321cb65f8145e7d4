//! Corpus replay: every file of the fuzz seeds (`fuzz/seeds/<target>/`), the
//! minimized corpora the fuzzer saved (`fuzz/corpus/<target>/`) and the
//! crashes it found (`fuzz/regressions/<target>/`) goes through its parser on
//! stable Rust. A parser may refuse a file; it must not panic (a panic fails
//! the test, naming the file). Seconds; part of `make test`.

use lightcuts::precomputed::cache::{CacheKey, CacheWriter, CutNode, FingerprintBuilder, PixelRecord, Visibility};
use lightcuts::scene::load::fuzzing::Target;
use std::path::{Path, PathBuf};

fn fuzz_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../fuzz")
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|p| p.is_file())
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

#[test]
fn every_saved_input_goes_through_its_parser_without_a_panic() {
    let scratch = tempfile::tempdir().unwrap();
    let mut total = 0;
    for t in Target::ALL {
        let mut n = 0;
        let mut accepted = 0;
        for kind in ["seeds", "corpus", "regressions"] {
            for f in files(&fuzz_dir().join(kind).join(t.name())) {
                let data = std::fs::read(&f).unwrap();
                let dir = scratch.path().join(format!("{}-{n}", t.name()));
                let start = std::time::Instant::now();
                let ok = std::panic::catch_unwind(|| t.run(&dir, &data))
                    .unwrap_or_else(|_| panic!("{} panicked on {}", t.name(), f.display()));
                // The fuzzer's limit is 10 s an input; these take milliseconds.
                let took = start.elapsed();
                assert!(took.as_secs() < 10, "{} took {took:?} on {}", t.name(), f.display());
                accepted += usize::from(ok);
                n += 1;
            }
        }
        println!("{}: {n} inputs, {accepted} accepted", t.name());
        assert!(n > 0, "no seeds for fuzz target {}", t.name());
        // The seeds are valid files: a parser that refuses all of them is
        // not being exercised by the replay.
        assert!(accepted > 0, "{} accepted none of its {n} inputs", t.name());
        total += n;
    }
    println!("{total} inputs replayed");
}

/// The seeds of the binary formats (cache, OpenEXR, JPEG), made with the
/// library and `image`: `cargo test --release -p lightcuts --test fuzz_corpus
/// -- --ignored` rewrites them.
#[test]
#[ignore]
fn write_binary_seeds() {
    let seeds = fuzz_dir().join("seeds");
    let cache_dir = seeds.join("cache");
    std::fs::create_dir_all(&cache_dir).unwrap();
    let key = CacheKey::new()
        .hashed(
            "scene",
            FingerprintBuilder::new().f32s("positions", &[0.0, 1.0]).finish(),
        )
        .value("film", "3x2");
    let mut w = CacheWriter::new(key, 3, 2, 2).unwrap();
    let node = |l, v| CutNode::new(l, 1, 2, v).unwrap();
    let tiles = [
        vec![
            PixelRecord::Recompute,
            PixelRecord::Resolved([1.0, 2.0, 3.0]),
            PixelRecord::Cut {
                base: [0.5, 0.5, 0.5],
                nodes: vec![node(3, Visibility::Visible), node(4, Visibility::Unknown)],
                capped: true,
            },
            PixelRecord::Conditional {
                points: 99,
                record: Box::new(PixelRecord::Resolved([0.0, 0.0, 1.0])),
            },
        ],
        vec![PixelRecord::Recompute, PixelRecord::Resolved([0.0; 3])],
    ];
    for (i, t) in tiles.iter().enumerate() {
        w.add_tile(i, t).unwrap();
    }
    w.add_blob("particles", vec![1, 2, 3, 4]).unwrap();
    w.write(&cache_dir.join("small.lcc")).unwrap();
    // The replay opens caches against an empty key: this one it accepts.
    let mut w = CacheWriter::new(CacheKey::new(), 3, 2, 2).unwrap();
    for (i, t) in tiles.iter().enumerate() {
        w.add_tile(i, t).unwrap();
    }
    w.add_blob("tree", vec![5; 9]).unwrap();
    w.write(&cache_dir.join("empty-key.lcc")).unwrap();

    let tex = seeds.join("texture");
    std::fs::create_dir_all(&tex).unwrap();
    let img = lightcuts::image::Image::new(2, 2);
    let exr = tex.join("tmp.exr");
    lightcuts::image::write_exr(&exr, &img, &[]).unwrap();
    let mut bytes = vec![4u8];
    bytes.extend(std::fs::read(&exr).unwrap());
    std::fs::write(tex.join("small.exr"), bytes).unwrap();
    std::fs::remove_file(exr).unwrap();
    let rgb = image::RgbImage::from_fn(4, 4, |x, y| image::Rgb([(x * 60) as u8, (y * 60) as u8, 128]));
    let mut jpg = Vec::new();
    image::DynamicImage::ImageRgb8(rgb)
        .write_to(&mut std::io::Cursor::new(&mut jpg), image::ImageFormat::Jpeg)
        .unwrap();
    let mut bytes = vec![1u8];
    bytes.extend(jpg);
    std::fs::write(tex.join("small.jpg"), bytes).unwrap();
}
