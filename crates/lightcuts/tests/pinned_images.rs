//! Every method's output at a small size, hashed and pinned: refactoring
//! must keep images bit-identical.
//!
//! The pinned values are those of revision 0d32ca6 (before the session
//! refactor). **When an engine change alters images on purpose** (new bounds,
//! a new refinement order), run
//! `cargo test --release -p lightcuts --test pinned_images -- --nocapture`,
//! check the change is intended (the other tests compare the images with
//! brute force), and paste the printed table over [`PINNED`], saying so in
//! the commit message.

use lightcuts::accel::{thread_pool, Accel};
use lightcuts::control::CancelToken;
use lightcuts::hybrid::{Coherence, Footprint, HybridParams, Regions};
use lightcuts::light_tree::{LightTrees, TreeParams};
use lightcuts::lights::{LightParams, LightSet};
use lightcuts::method::PmdlcParams;
use lightcuts::precomputed::{self, PrecomputeParams};
use lightcuts::render::{Method, RenderOutput, RenderParams};
use lightcuts::scene::cornell::cornell_box_with_sockets;
use lightcuts::scene::Scene;
use lightcuts::session::{RenderRequest, Session, Settings};

/// THE PINNED TABLE: (case, hash of image + cut sizes + counters). Update
/// only for an intended image change (see the module doc).
const PINNED: &[(&str, &str)] = &[
    // Two changes of issue 10 and 14 changed these on purpose. The cut
    // engine's second pass (`Cone::union` of nearly equal directions is a
    // narrow cone, signed and slab-capped cosine bounds, exact bounds of
    // pairs of <= 8 members) changed every case but brute force; the clamp's
    // bias compensation (`compensation`, on by default) the first six (the
    // uncompensated renders are PINNED_UNCOMPENSATED below; Precomputed MDLC
    // does not compensate). Before both (main 3510a34): brute
    // 46b56266dee5051c, lightcuts be5ce74ad04cda42, mdlc 0e83bcbbb811c811,
    // hybrid-4x3 5ff73128038a67c6, hybrid-4x3-incoherent-region
    // fda4755eeb08324d, hybrid-adaptive 30c36a76a539efe7, pmdlc-empty
    // ee303747ba42b869, pmdlc-filled aa27d3f293a8e92c, pmdlc-kd
    // 6a08a76de358e409 (with the socket content edited too: 254fbad5fa7d10f3).
    // The compensation's cheaper defaults (roulette by the weight, 12 paths,
    // hit points' cuts of at most 60 nodes with the area-light samples
    // clamped) changed the first six again; with the first compensation
    // (f8b003c) they were brute c78a7a2a1b1d6e1e, lightcuts 81283e4b644d2730,
    // mdlc 7c527f8f03fbc6e2, hybrid-4x3 b33de11ecbf3ae24,
    // hybrid-4x3-incoherent-region 696260cf779b15a1, hybrid-adaptive
    // fec9b9c3646b3020.
    // The cut engine's wide steps (issue 10: a pair far above the threshold
    // refined to its light node's grandchildren at once) changed every case
    // but brute force; before them (e1d5058): lightcuts 612fc156cf76adf3,
    // mdlc 9006fd2c5c683794, hybrid-4x3 e8718c499396249f,
    // hybrid-4x3-incoherent-region c7bac64fbd4ea13e, hybrid-adaptive
    // a9737ec360b8b938, pmdlc-empty bcbd500eca292888, pmdlc-filled
    // be103faf2c4f6bd1, pmdlc-kd 66f408c9067701ce.
    // Removing the exact bounds of pairs of <= 8 members (issue 10: they
    // shrank cuts by under 1% and cost more than the rays they saved)
    // changed every case but brute force; before (d8f2a61): lightcuts 76531011c2c02c06, mdlc
    // fe16b49adb1fea4a, hybrid-4x3 d0bdd65e7a24dc2f, hybrid-4x3-incoherent-region 0805592c333ee984,
    // hybrid-adaptive b3f09ad6aa929bee, pmdlc-empty aa018773eb5891a4, pmdlc-filled d35f8966c64c98c1,
    // pmdlc-kd ad6383223792495d.
    // Stratifying the first bounce of the compensation's paths over each
    // pixel (issue 10/14: the same cost, 8-15% less noise) changed the first
    // six; before (82940ca): brute 1c1aabc3dba7706a, lightcuts e81f4ea7be07a3fb,
    // mdlc e9d385e8832385c2, hybrid-4x3 816b6df23a403a46,
    // hybrid-4x3-incoherent-region bed10594c3cf9618, hybrid-adaptive aafbb541a0ba67d6.
    // Lighting a pixel's compensation hits with one joint cut (issue 10:
    // `CompensationParams::joint`, 44% fewer instructions in the correction)
    // changed the five compensated cuts' cases; before (4b51219): lightcuts
    // dd79c23cf7f2b952, mdlc fa43ee37ecc97084, hybrid-4x3 28e1abdb879664f7,
    // hybrid-4x3-incoherent-region fcef0b01edadb63f, hybrid-adaptive 17d51ca4f44b7977.
    // Keeping the saved particles' empty continuations as static lights and
    // subtracting those a filling changes (issue 10/12: Precomputed MDLC's
    // dynamic lights 1,586 -> 92 + 48 on the kitchen) changed the three
    // pmdlc cases; before (f976be2): pmdlc-empty a61edd56fcdb4cbd,
    // pmdlc-filled eb0e256bb5d5b7dc, pmdlc-kd 0dba9a151773ce32.
    // Bounding the dynamic refinement's sparse clusters member by member
    // (issue 10/12: `CutContext::bound_members_from`, kitchen shadow rays
    // 17.7 M -> 12.5 M) changed the three pmdlc cases; before (c817fad):
    // pmdlc-empty 2f06d617427f85a1, pmdlc-filled c4071ba6a540f948, pmdlc-kd
    // 2874720079f1b3ee. (The first committed version, db9b7d8, whose
    // children inherited a rescaled member bound, gave 7c3ef6a2e31e27da,
    // 2dd9748462c4c75c, 61112dd1d1bce37a; children now inherit only the
    // cluster bound, and only trees of <= 1,024 lights take member bounds.)
    // Socket pixels cut in two parts (issue 12: a static cut against the
    // static scene and their own socket's content, kept while another socket
    // changes, then the dynamic trees on top) changed pmdlc-filled and
    // pmdlc-kd; before (2204a9f): pmdlc-filled 20eb888c83a8b5fc, pmdlc-kd
    // bf3853fdc6e73669.
    // The bucket queue in place of the heap (`RefineOrder::Buckets`: the
    // largest bound first to within a factor of two) changed every case but
    // brute force; before (81c926c): lightcuts 959329d38e25a90a, mdlc
    // 886eb647aba99e84, hybrid-4x3 99f0f34ad1fc3cde, hybrid-4x3-incoherent-region
    // 9eb16c837b424371, hybrid-adaptive 27539ce67237df38, pmdlc-empty
    // 1f3c0c0901f8a2fb, pmdlc-filled ada8eb76671a4797, pmdlc-kd 25a8f0c16d6832cf.
    ("brute", "38fb6e83b3c75f76"),
    ("lightcuts", "b360e63b09bc50e1"),
    ("mdlc", "3dd45f40b83b8579"),
    ("hybrid-4x3", "42acec996d1bd954"),
    ("hybrid-4x3-incoherent-region", "1d87665ccb784db4"),
    ("hybrid-adaptive", "1d1bedf296223be9"),
    ("pmdlc-empty", "99d7da68c36d1853"),
    ("pmdlc-filled", "9b25e5b930b7ecbc"),
    // The kd edit of "white", static and socket content alike (since socket
    // content's materials take edits; before, only the static white took it).
    // At 0d32ca6
    // this case was 09c021cb50f6e149; lightcuts 3a1b4b995ad96e0c, mdlc
    // 9a8a9109a5fc1026, hybrid-4x3 09e2d3004624db01. The cut engine's lazy
    // bounds (issue 10: a pair keeps the smaller of its own and its parent's
    // bound, both true bounds) changed those four; the session refactor and
    // every other case kept 0d32ca6's bits.
    ("pmdlc-kd", "52b80977626e9425"),
];

/// FNV-1a, 64 bits, over the image's pixel bits, the cut sizes and the ray
/// and cut counters.
fn hash(out: &RenderOutput) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    eat(&out.image.width.to_le_bytes());
    eat(&out.image.height.to_le_bytes());
    for p in &out.image.pixels {
        for c in p.to_array() {
            eat(&c.to_bits().to_le_bytes());
        }
    }
    for c in &out.cut_size {
        eat(&c.to_bits().to_le_bytes());
    }
    eat(&out.stats.shadow_rays.to_le_bytes());
    eat(&out.stats.gather_points.to_le_bytes());
    eat(&out.stats.cut_max.to_le_bytes());
    format!("{h:016x}")
}

const FILLING: [(&str, &str); 2] = [("short", "lamp"), ("tall", "block")];

fn filling() -> Vec<(String, String)> {
    FILLING.iter().map(|(a, b)| (a.to_string(), b.to_string())).collect()
}

fn render_params(method: Method) -> RenderParams {
    RenderParams {
        method,
        width: 24,
        height: 18,
        spp: if method == Method::Lightcuts { 1 } else { 4 },
        error: 0.02,
        max_cut: 1000,
        seed: 3,
        ..RenderParams::default()
    }
}

fn light_params() -> LightParams {
    LightParams {
        indirect: 400,
        seed: 3,
        ..LightParams::default()
    }
}

/// The filled box with its accel, lights and trees.
fn filled() -> (Scene, Accel, LightSet, LightTrees) {
    let scene = cornell_box_with_sockets().with_variants(&filling()).unwrap();
    let accel = Accel::build(&scene).unwrap();
    let lights = LightSet::generate(&scene, &accel, &light_params()).unwrap();
    let trees = LightTrees::build(
        &lights,
        &TreeParams {
            seed: 3,
            ..TreeParams::default()
        },
    );
    (scene, accel, lights, trees)
}

fn hybrid_4x3() -> HybridParams {
    HybridParams {
        regions: Regions::Grid(4, 3),
        ..Default::default()
    }
}

fn hybrid_incoherent() -> HybridParams {
    HybridParams {
        regions: Regions::Grid(4, 3),
        coherence: Coherence::Incoherent,
        footprint: Footprint::Region,
    }
}

fn hybrid_adaptive() -> HybridParams {
    HybridParams {
        regions: Regions::Adaptive,
        ..Default::default()
    }
}

/// Every case's output, in the order of the table.
fn outputs() -> Vec<(&'static str, RenderOutput)> {
    let (scene, accel, lights, trees) = filled();
    let mut out = Vec::new();
    for (name, m) in [
        ("brute", Method::Brute),
        ("lightcuts", Method::Lightcuts),
        ("mdlc", Method::Mdlc),
    ] {
        let o = lightcuts::render::render(&scene, &accel, &lights, &trees, &render_params(m), &|_| {}).unwrap();
        out.push((name, o));
    }
    let p = render_params(Method::Mdlc);
    for (name, h) in [
        ("hybrid-4x3", hybrid_4x3()),
        ("hybrid-4x3-incoherent-region", hybrid_incoherent()),
        ("hybrid-adaptive", hybrid_adaptive()),
    ] {
        let (o, _) = lightcuts::hybrid::render(&scene, &accel, &lights, &trees, &p, &h, &|_| {}).unwrap();
        out.push((name, o));
    }
    // Precomputed MDLC: the cache of the empty box, then two fillings and a kd edit.
    let pp = PrecomputeParams {
        render: p.clone(),
        lights: light_params(),
        tree: TreeParams {
            seed: 3,
            ..TreeParams::default()
        },
        tile_size: 8,
        socket_regions: Some((4, 4)),
        ..PrecomputeParams::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("c.lcpc");
    let base = cornell_box_with_sockets();
    precomputed::precompute(&base, &pp, &cache, &|_, _, _| {}).unwrap();
    let empty = base.with_variants(&[]).unwrap();
    // The edit after the filling, as the session (and so the CLI's --kd)
    // makes it: every material of the name, the static one and the chosen
    // variants' (the blocks are white too).
    let mut edited = base.with_variants(&filling()).unwrap();
    edited
        .set_diffuse("white", lightcuts::math::Vec3::new(0.5, 0.6, 0.7))
        .unwrap();
    for (name, s) in [("pmdlc-empty", &empty), ("pmdlc-filled", &scene), ("pmdlc-kd", &edited)] {
        let a = Accel::build(s).unwrap();
        let o = precomputed::render(s, &a, &cache, &pp, &|_, _, _| {}).unwrap();
        out.push((name, o.output));
    }
    out
}

/// The same cases through the session: one session, every method in turn
/// (the pmdlc cache of its own precomputation).
fn session_outputs() -> Vec<(&'static str, String)> {
    let mut session = Session::new(cornell_box_with_sockets());
    let settings = Settings {
        width: Some(24),
        height: Some(18),
        spp: Some(4),
        indirect: Some(400),
        seed: Some(3),
        ..Settings::default()
    };
    let request = |m: Method, spp: u32| RenderRequest {
        method: Some(m),
        settings: Settings {
            spp: Some(spp),
            ..settings.clone()
        },
        sockets: filling(),
        ..RenderRequest::default()
    };
    let pmdlc = Method::Pmdlc(PmdlcParams {
        socket_regions: Some((4, 4)),
        ..PmdlcParams::default()
    });
    let cases = [
        ("brute", request(Method::Brute, 4)),
        ("lightcuts", request(Method::Lightcuts, 1)),
        ("mdlc", request(Method::Mdlc, 4)),
        ("hybrid-4x3", request(Method::Hybrid(hybrid_4x3()), 4)),
        (
            "hybrid-4x3-incoherent-region",
            request(Method::Hybrid(hybrid_incoherent()), 4),
        ),
        ("hybrid-adaptive", request(Method::Hybrid(hybrid_adaptive()), 4)),
        (
            "pmdlc-empty",
            RenderRequest {
                sockets: Vec::new(),
                ..request(pmdlc, 4)
            },
        ),
        ("pmdlc-filled", request(pmdlc, 4)),
        (
            "pmdlc-kd",
            RenderRequest {
                kd: vec![("white".into(), [0.5, 0.6, 0.7])],
                ..request(pmdlc, 4)
            },
        ),
    ];
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("c.lcpc");
    let cancel = CancelToken::new();
    session
        .precompute(&cache, &request(Method::Mdlc, 4), &|_, _, _| {}, &cancel)
        .unwrap();
    session.set_cache(Some(cache));
    cases
        .iter()
        .map(|(name, req)| {
            let r = session.render(req, &|_, _, _| {}, &cancel).unwrap();
            let out = RenderOutput {
                image: r.image,
                cut_size: r.cut_size,
                stats: r.stats,
            };
            (*name, hash(&out))
        })
        .collect()
}

#[test]
fn every_method_renders_the_pinned_image_through_the_session() {
    let pool = thread_pool(2).unwrap();
    let got = pool.install(session_outputs);
    let want: Vec<(&str, String)> = PINNED.iter().map(|(n, h)| (*n, h.to_string())).collect();
    assert_eq!(got, want, "images changed: see the module doc before updating PINNED");
}

#[test]
fn every_method_renders_the_pinned_image() {
    let pool = thread_pool(2).unwrap();
    let got: Vec<(&str, String)> = pool.install(outputs).iter().map(|(n, o)| (*n, hash(o))).collect();
    println!("const PINNED: &[(&str, &str)] = &[");
    for (n, h) in &got {
        println!("    (\"{n}\", \"{h}\"),");
    }
    println!("];");
    let want: Vec<(&str, String)> = PINNED.iter().map(|(n, h)| (*n, h.to_string())).collect();
    assert_eq!(got, want, "images changed: see the module doc before updating PINNED");
}

/// The first six cases with the clamp's compensation off: the cut engine's
/// images alone, so its changes stay checkable apart from the compensation.
const PINNED_UNCOMPENSATED: &[(&str, &str)] = &[
    // Before the exact small-pair bounds went (d8f2a61): lightcuts c1624f34184b52cc, mdlc
    // 23f45d71850556a9, hybrid-4x3 ea4ba28d0999a482, hybrid-4x3-incoherent-region ca60a8e7c8090f99,
    // hybrid-adaptive a1a8dd34da51ab8c.
    // The bucket queue (`RefineOrder::Buckets`) changed the five; before (81c926c):
    // lightcuts 0dc376175211e4fc, mdlc 4e703db7976e961c, hybrid-4x3 8e80950331edb99a,
    // hybrid-4x3-incoherent-region b544a210238714a7, hybrid-adaptive f2bcdedc06555a62.
    ("brute", "46b56266dee5051c"),
    ("lightcuts", "7ee640d5f583f469"),
    ("mdlc", "7fd3a4a96023154b"),
    ("hybrid-4x3", "0a172fd2e3bba100"),
    ("hybrid-4x3-incoherent-region", "250fa283ef320a3a"),
    ("hybrid-adaptive", "bbe9d7086883e395"),
];

#[test]
fn uncompensated_renders_keep_the_pinned_image() {
    let pool = thread_pool(2).unwrap();
    let (scene, accel, lights, trees) = filled();
    let off = |m| RenderParams {
        clamp_compensation: lightcuts::compensation::CompensationParams {
            enabled: false,
            ..Default::default()
        },
        ..render_params(m)
    };
    let got: Vec<(&str, String)> = pool.install(|| {
        let mut got = Vec::new();
        for (name, m) in [
            ("brute", Method::Brute),
            ("lightcuts", Method::Lightcuts),
            ("mdlc", Method::Mdlc),
        ] {
            let o = lightcuts::render::render(&scene, &accel, &lights, &trees, &off(m), &|_| {}).unwrap();
            got.push((name, hash(&o)));
        }
        for (name, h) in [
            ("hybrid-4x3", hybrid_4x3()),
            ("hybrid-4x3-incoherent-region", hybrid_incoherent()),
            ("hybrid-adaptive", hybrid_adaptive()),
        ] {
            let (o, _) =
                lightcuts::hybrid::render(&scene, &accel, &lights, &trees, &off(Method::Mdlc), &h, &|_| {}).unwrap();
            got.push((name, hash(&o)));
        }
        got
    });
    let want: Vec<(&str, String)> = PINNED_UNCOMPENSATED.iter().map(|(n, h)| (*n, h.to_string())).collect();
    assert_eq!(got, want, "uncompensated images changed: see the module doc");
}
