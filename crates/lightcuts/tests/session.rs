//! One session, many renders: each gives the image a fresh session gives for
//! the same request, and runs only the stages the invalidation table of
//! `lightcuts::session` names; cancellation returns `Error::Cancelled` and no
//! image.

use lightcuts::accel::thread_pool;
use lightcuts::control::CancelToken;
use lightcuts::method::PmdlcParams;
use lightcuts::scene::cornell::cornell_box_with_sockets;
use lightcuts::session::{RenderRequest, RenderResult, Session, Settings, Stage};
use lightcuts::{Error, Method};

fn base_request() -> RenderRequest {
    RenderRequest {
        method: Some(Method::Mdlc),
        settings: Settings {
            width: Some(20),
            height: Some(16),
            spp: Some(2),
            indirect: Some(300),
            ..Settings::default()
        },
        sockets: vec![("short".into(), "block".into())],
        ..RenderRequest::default()
    }
}

fn render(s: &mut Session, r: &RenderRequest) -> RenderResult {
    s.render(r, &|_, _, _| {}, &CancelToken::new()).unwrap()
}

/// The request's image from a session that never rendered anything else
/// and keeps no gather points (as the command line: so the long-lived
/// sessions compared with it show that keeping them changes nothing).
fn fresh(r: &RenderRequest, cache: Option<&std::path::Path>) -> RenderResult {
    let mut s = Session::new(cornell_box_with_sockets());
    s.set_cache(cache.map(Into::into));
    s.keep_gather_points(false);
    render(&mut s, r)
}

use Stage::*;

#[test]
fn rerenders_match_fresh_sessions_and_rerun_only_what_changed() {
    let pool = thread_pool(2).unwrap();
    pool.install(|| {
        let mut s = Session::new(cornell_box_with_sockets());
        let base = base_request();
        let mut camera = s.scene().camera;
        camera.position.x += 0.05;
        let mut lamp = base.clone();
        lamp.sockets = vec![("short".into(), "lamp".into()), ("tall".into(), "board".into())];
        let steps: Vec<(&str, RenderRequest, &[Stage])> = vec![
            ("first", base.clone(), &[Fill, Accel, Lights, Trees, Pixels]),
            ("same again", base.clone(), &[Pixels]),
            (
                "camera",
                RenderRequest {
                    camera: Some(camera),
                    ..base.clone()
                },
                &[Pixels],
            ),
            (
                "size",
                RenderRequest {
                    settings: Settings {
                        width: Some(12),
                        height: Some(10),
                        ..base.settings.clone()
                    },
                    ..base.clone()
                },
                &[Pixels],
            ),
            (
                "epsilon and method",
                RenderRequest {
                    method: Some(Method::Lightcuts),
                    settings: Settings {
                        error: Some(0.05),
                        ..base.settings.clone()
                    },
                    ..base.clone()
                },
                &[Pixels],
            ),
            ("sockets", lamp.clone(), &[Fill, Accel, Lights, Trees, Pixels]),
            ("sockets back", base.clone(), &[Fill, Accel, Lights, Trees, Pixels]),
            (
                "kd",
                RenderRequest {
                    kd: vec![("white".into(), [0.3, 0.6, 0.2])],
                    ..base.clone()
                },
                &[Fill, Lights, Trees, Pixels],
            ),
            (
                "light settings",
                RenderRequest {
                    settings: Settings {
                        indirect: Some(200),
                        ..base.settings.clone()
                    },
                    ..base.clone()
                },
                &[Fill, Lights, Trees, Pixels],
            ),
            (
                "hybrid",
                RenderRequest {
                    method: Some("hybrid".parse().unwrap()),
                    settings: Settings {
                        indirect: Some(200),
                        ..base.settings.clone()
                    },
                    ..base.clone()
                },
                &[Pixels],
            ),
        ];
        for (name, req, want) in steps {
            let got = render(&mut s, &req);
            assert_eq!(got.ran, want, "{name}: stages run");
            let f = fresh(&req, None);
            assert_eq!(
                got.image.pixels, f.image.pixels,
                "{name}: image differs from a fresh session's"
            );
            assert_eq!(got.cut_size, f.cut_size, "{name}: cut sizes differ");
            assert_eq!(got.stats, f.stats, "{name}: counters differ");
        }
    });
}

#[test]
fn pmdlc_opens_its_cache_once_and_matches_fresh_sessions() {
    let pool = thread_pool(2).unwrap();
    pool.install(|| {
        let dir = tempfile::tempdir().unwrap();
        let cache = dir.path().join("c.lcpc");
        let mut s = Session::new(cornell_box_with_sockets());
        let mut base = base_request();
        s.precompute(&cache, &base, &|_, _, _| {}, &CancelToken::new()).unwrap();
        s.set_cache(Some(cache.clone()));
        base.method = Some(Method::Pmdlc(PmdlcParams::default()));
        let mut lamp = base.clone();
        lamp.sockets = vec![("short".into(), "lamp".into())];
        let mut edited = base.clone();
        edited.kd = vec![("white".into(), [0.5, 0.5, 0.4])];
        let mut camera = s.scene().camera;
        camera.position.x += 0.05;
        let moved = RenderRequest {
            camera: Some(camera),
            ..base.clone()
        };
        let steps: Vec<(&str, RenderRequest, &[Stage])> = vec![
            ("first", base.clone(), &[Fill, Accel, OpenCache, DynamicLights, Pixels]),
            ("socket", lamp.clone(), &[Fill, Accel, DynamicLights, Pixels]),
            ("socket back", base.clone(), &[Fill, Accel, DynamicLights, Pixels]),
            ("kd", edited, &[Fill, DynamicLights, Pixels]),
            (
                "mdlc",
                RenderRequest {
                    method: Some(Method::Mdlc),
                    ..base.clone()
                },
                &[Fill, Lights, Trees, Pixels],
            ),
            ("pmdlc again", base.clone(), &[DynamicLights, Pixels]),
        ];
        for (name, req, want) in steps {
            let got = render(&mut s, &req);
            assert_eq!(got.ran, want, "{name}: stages run");
            let f = fresh(&req, Some(&cache));
            assert_eq!(
                got.image.pixels, f.image.pixels,
                "{name}: image differs from a fresh session's"
            );
            // Shadow rays aside: a socket pixel's static cut kept from an
            // earlier render is not traced again.
            let rays = |r: &RenderResult| lightcuts::render::RenderStats {
                shadow_rays: 0,
                ..r.stats.clone()
            };
            assert_eq!(rays(&got), rays(&f), "{name}: counters differ");
            assert!(got.stats.shadow_rays <= f.stats.shadow_rays, "{name}: shadow rays");
        }
        // Another view than the cache's is refused, and the session goes on.
        let e = s.render(&moved, &|_, _, _| {}, &CancelToken::new()).err().unwrap();
        assert!(matches!(e, Error::Cache { .. } | Error::CacheFile { .. }), "{e}");
        assert_eq!(render(&mut s, &base).ran, [OpenCache, DynamicLights, Pixels]);
    });
}

#[test]
fn a_cancelled_render_returns_cancelled_and_no_image() {
    let pool = thread_pool(2).unwrap();
    pool.install(|| {
        let mut s = Session::new(cornell_box_with_sockets());
        let req = base_request();
        let cancel = CancelToken::new();
        cancel.cancel();
        assert!(matches!(s.render(&req, &|_, _, _| {}, &cancel), Err(Error::Cancelled)));
        // Cancelled from the progress callback, half-way through the pixels.
        for method in ["brute", "lightcuts", "mdlc", "hybrid"] {
            let cancel = CancelToken::new();
            let c = cancel.clone();
            let progress = move |stage: &str, done: u64, total: u64| {
                if stage == "pixels" && done * 2 >= total {
                    c.cancel();
                }
            };
            let r = RenderRequest {
                method: Some(method.parse().unwrap()),
                ..req.clone()
            };
            let e = s.render(&r, &progress, &cancel).err();
            assert!(matches!(e, Some(Error::Cancelled)), "{method}: {e:?}");
            // The session is still good.
            let again = render(&mut s, &r);
            assert_eq!(again.image.pixels, fresh(&r, None).image.pixels, "{method}");
        }
    });
}

#[test]
fn progress_counts_up_to_the_total() {
    let mut s = Session::new(cornell_box_with_sockets());
    let last = std::sync::Mutex::new(std::collections::BTreeMap::<String, (u64, u64)>::new());
    let progress = |stage: &str, done: u64, total: u64| {
        let mut m = last.lock().unwrap();
        let e = m.entry(stage.to_string()).or_insert((0, total));
        assert!(done <= total, "{stage}: {done} > {total}");
        e.0 = e.0.max(done);
    };
    for method in ["mdlc", "hybrid"] {
        let r = RenderRequest {
            method: Some(method.parse().unwrap()),
            ..base_request()
        };
        s.render(&r, &progress, &CancelToken::new()).unwrap();
        let m = last.lock().unwrap();
        assert_eq!(m.get("pixels"), Some(&(20 * 16, 20 * 16)), "{method}: {m:?}");
    }
}

#[test]
fn bad_requests_are_errors_naming_the_problem() {
    let mut s = Session::new(cornell_box_with_sockets());
    let bad_socket = RenderRequest {
        sockets: vec![("nope".into(), "block".into())],
        ..base_request()
    };
    let e = s
        .render(&bad_socket, &|_, _, _| {}, &CancelToken::new())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("nope"), "{e}");
    let bad_kd = RenderRequest {
        kd: vec![("nope".into(), [0.5; 3])],
        ..base_request()
    };
    let e = s
        .render(&bad_kd, &|_, _, _| {}, &CancelToken::new())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("nope"), "{e}");
    let pmdlc = RenderRequest::new(Method::Pmdlc(PmdlcParams::default()));
    let e = s
        .render(&pmdlc, &|_, _, _| {}, &CancelToken::new())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("cache"), "{e}");
    // The session still renders.
    render(&mut s, &base_request());
}

/// A socket content's material takes a kd edit like a static one: where its
/// variant is chosen the image changes (most inside the socket's box, which
/// the blocks' white of a fresh fill shows), where it is not the image is
/// that of no edit; both with MDLC and with Precomputed MDLC from a cache.
#[test]
fn socket_content_materials_take_kd_edits() {
    let pool = thread_pool(2).unwrap();
    pool.install(|| {
        let dir = tempfile::tempdir().unwrap();
        let cache = dir.path().join("c.lcpc");
        let mut s = Session::new(cornell_box_with_sockets());
        assert!(s.materials().iter().any(|(n, _)| n == "lamp"), "lamp is listed");
        let mut lamp = base_request();
        lamp.sockets = vec![("short".into(), "lamp".into())];
        s.precompute(&cache, &lamp, &|_, _, _| {}, &CancelToken::new()).unwrap();
        s.set_cache(Some(cache.clone()));
        for method in [Method::Mdlc, Method::Pmdlc(PmdlcParams::default())] {
            let mut lamp = lamp.clone();
            lamp.method = Some(method);
            let plain = render(&mut s, &lamp);
            let mut dark = lamp.clone();
            dark.kd = vec![("lamp".into(), [0.0, 0.0, 0.0])];
            let edited = render(&mut s, &dark);
            assert_eq!(
                edited.image.pixels,
                fresh(&dark, Some(&cache)).image.pixels,
                "{method:?}"
            );
            let lum = |im: &lightcuts::image::Image| im.pixels.iter().map(|p| p.x + p.y + p.z).sum::<f32>();
            assert!(
                lum(&edited.image) < lum(&plain.image),
                "{method:?}: a black lamp body reflects nothing: {} vs {}",
                lum(&edited.image),
                lum(&plain.image)
            );
            // The lamp not chosen: the edit changes nothing.
            let mut block = dark.clone();
            block.sockets = vec![("short".into(), "block".into())];
            let mut unedited = block.clone();
            unedited.kd.clear();
            if matches!(method, Method::Mdlc) {
                assert_eq!(
                    render(&mut s, &block).image.pixels,
                    render(&mut s, &unedited).image.pixels
                );
            }
        }
    });
}

#[test]
fn a_strided_pmdlc_render_is_a_sample_of_the_full_render() {
    let pool = thread_pool(2).unwrap();
    pool.install(|| {
        let dir = tempfile::tempdir().unwrap();
        let cache = dir.path().join("c.lcpc");
        let mut s = Session::new(cornell_box_with_sockets());
        let mut base = base_request();
        s.precompute(&cache, &base, &|_, _, _| {}, &CancelToken::new()).unwrap();
        s.set_cache(Some(cache.clone()));
        base.method = Some(Method::Pmdlc(PmdlcParams::default()));
        let mut lamp = base.clone();
        lamp.sockets = vec![("short".into(), "lamp".into())];
        let mut edited = base.clone();
        edited.kd = vec![("white".into(), [0.5, 0.5, 0.4])];
        for (name, req) in [("block", &base), ("lamp", &lamp), ("kd", &edited)] {
            for stride in [1, 2, 3, 7] {
                let part = s
                    .render_pmdlc_strided(req, stride, &|_, _, _| {}, &CancelToken::new())
                    .unwrap();
                let full = render(&mut s, req);
                let (w, h) = (full.image.width, full.image.height);
                assert_eq!(
                    (part.image.width, part.image.height),
                    (w.div_ceil(stride), h.div_ceil(stride)),
                    "{name} stride {stride}: size"
                );
                for j in 0..part.image.height {
                    for i in 0..part.image.width {
                        let (p, f) = (
                            (j * part.image.width + i) as usize,
                            (j * stride * w + i * stride) as usize,
                        );
                        assert_eq!(
                            part.image.pixels[p], full.image.pixels[f],
                            "{name} stride {stride}: pixel ({i}, {j}) differs from the full render's"
                        );
                        assert_eq!(part.cut_size[p], full.cut_size[f], "{name} stride {stride}: cut size");
                    }
                }
            }
        }
        // Only pmdlc takes a stride, and it is at least 1.
        let mdlc = RenderRequest {
            method: Some(Method::Mdlc),
            ..base.clone()
        };
        let e = s
            .render_pmdlc_strided(&mdlc, 2, &|_, _, _| {}, &CancelToken::new())
            .err()
            .unwrap();
        assert!(matches!(e, Error::InvalidParam(_)), "{e}");
        let e = s
            .render_pmdlc_strided(&base, 0, &|_, _, _| {}, &CancelToken::new())
            .err()
            .unwrap();
        assert!(matches!(e, Error::InvalidParam(_)), "{e}");
    });
}

/// A coated material (pbrt-v4's `coateddiffuse`) lists and takes the base's
/// reflectance under the coat, as the scene's author wrote it: the session
/// reports the authored value, sending it back changes nothing, and an edit
/// renders the image of a scene authored with the new reflectance.
#[test]
fn a_coated_material_takes_its_reflectance_under_the_coat() {
    use lightcuts::math::Vec3;
    use lightcuts::scene::material::{coated_diffuse_factor, Fresnel, MicrofacetLobe};
    let coated = |rho: f32| {
        let mut scene = cornell_box_with_sockets();
        let content = scene
            .sockets
            .iter_mut()
            .flat_map(|s| s.variants.iter_mut())
            .flat_map(|v| v.materials.iter_mut());
        for m in scene.materials.iter_mut().chain(content).filter(|m| m.name == "white") {
            m.diffuse = Vec3::splat(rho * coated_diffuse_factor(1.5, rho));
            m.microfacet = MicrofacetLobe::new(0.2, 0.2, Fresnel::Dielectric { eta: 1.5 }, Vec3::ONE);
        }
        scene
    };
    let pool = thread_pool(2).unwrap();
    pool.install(|| {
        let mut s = Session::new(coated(0.5));
        let white = s.materials().into_iter().find(|(n, _)| n == "white").unwrap().1;
        for c in white {
            assert!(
                (c - 0.5).abs() < 1e-6,
                "the authored reflectance, not the darkened term: {white:?}"
            );
        }
        let plain = render(&mut s, &base_request());
        let mut same = base_request();
        same.kd = vec![("white".into(), white)];
        assert_eq!(
            render(&mut s, &same).image.pixels,
            plain.image.pixels,
            "the reported value changes nothing"
        );
        let mut edit = base_request();
        edit.kd = vec![("white".into(), [0.3, 0.3, 0.3])];
        let edited = render(&mut s, &edit);
        let authored = render(&mut Session::new(coated(0.3)), &base_request());
        assert_eq!(edited.image.pixels, authored.image.pixels, "as if authored with 0.3");
        assert_ne!(edited.image.pixels, plain.image.pixels);
    });
}

/// With results kept, a request made again is answered with the earlier
/// result (the same image and counters, nothing run), the oldest kept
/// result goes first, and a change of cache forgets them.
#[test]
fn a_request_made_again_gets_the_kept_result() {
    let pool = thread_pool(2).unwrap();
    pool.install(|| {
        let mut s = Session::new(cornell_box_with_sockets());
        s.keep_results(2);
        let a = base_request();
        let mut b = a.clone();
        b.sockets = vec![("short".into(), "lamp".into())];
        let mut c = a.clone();
        c.kd = vec![("white".into(), [0.4, 0.5, 0.6])];
        let first = render(&mut s, &a);
        assert!(!first.reused);
        let second = render(&mut s, &b);
        let again = render(&mut s, &a);
        assert!(again.reused, "kept");
        assert!(again.ran.is_empty(), "nothing ran: {:?}", again.ran);
        assert_eq!(again.image.pixels, first.image.pixels);
        assert_eq!(again.cut_size, first.cut_size);
        assert_eq!(again.stats, first.stats);
        assert_eq!(again.image.pixels, fresh(&a, None).image.pixels);
        // Two kept: a, then b; c pushes out the least recently used, b.
        render(&mut s, &c);
        let b_again = render(&mut s, &b);
        assert!(!b_again.reused, "b was the oldest and went");
        assert_eq!(b_again.image.pixels, second.image.pixels);
        assert!(render(&mut s, &b).reused);
        // Another cache (or the same file written again) forgets them all.
        s.set_cache(None);
        assert!(!render(&mut s, &b).reused);
        // Not kept at all by default.
        let mut plain = Session::new(cornell_box_with_sockets());
        render(&mut plain, &a);
        assert!(!render(&mut plain, &a).reused);
    });
}
