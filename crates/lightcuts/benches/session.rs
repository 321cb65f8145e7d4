//! Session benchmarks on the Country Kitchen with sockets (skipped with a
//! message when `../shared/scenes` is absent):
//!
//! 1. a socket change's cost before shading starts — filling the scene and
//!    its BVH — from an open session (sockets as instances, refilled in
//!    place), against what every change cost before (a copy of the scene by
//!    `with_variants` and a whole `Accel::build_with`), measured in the same run;
//! 2. a pmdlc render from an open session (cache open, static trees built)
//!    against a fresh session (load, BVH, cache opening, render);
//! 3. cancellation: the time from `CancelToken::cancel` to the render's
//!    return (`Error::Cancelled`), cancelled at several moments of MDLC,
//!    hybrid and pmdlc renders.
//!
//! `cargo bench -p lightcuts --bench session -- [SCENE] [WIDTH HEIGHT] [THREADS]`
//! (default the kitchen, 342x192, 2 threads). Medians of every change.

use lightcuts::accel::{thread_pool, Accel, AccelParams};
use lightcuts::control::CancelToken;
use lightcuts::session::{RenderRequest, Session, Settings};
use lightcuts::Method;
use std::path::PathBuf;
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).filter(|a| !a.starts_with("--")).collect();
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    let scene = args
        .first()
        .map(PathBuf::from)
        .unwrap_or_else(|| root.join("scenes/country-kitchen-sockets.toml"));
    let (w, h): (u32, u32) = match (args.get(1), args.get(2)) {
        (Some(a), Some(b)) => (a.parse().unwrap(), b.parse().unwrap()),
        _ => (342, 192),
    };
    let threads: usize = args.get(3).map_or(2, |t| t.parse().unwrap());
    if !root.join("../shared/scenes/country-kitchen").exists() && args.is_empty() {
        eprintln!("session bench: ../shared/scenes/country-kitchen is absent; skipped");
        return;
    }
    let pool = thread_pool(threads).unwrap();
    pool.install(|| run(&scene, w, h, threads));
}

fn run(scene: &std::path::Path, w: u32, h: u32, threads: usize) {
    let cancel = CancelToken::new();
    let none = |_: &str, _: u64, _: u64| {};
    let t = Instant::now();
    let mut s = Session::load(scene).unwrap();
    let load_s = t.elapsed().as_secs_f64();
    let sockets = s.sockets();
    eprintln!(
        "{}: loaded in {load_s:.2} s, {} static triangles, sockets {:?}; {w}x{h}, {threads} threads",
        scene.display(),
        s.scene().mesh.len(),
        sockets
    );
    // Fillings to cycle through: every variant of the first socket, with the second one's `original` if any.
    let (first, variants) = sockets[0].clone();
    let mut fillings: Vec<Vec<(String, String)>> = variants.iter().map(|v| vec![(first.clone(), v.clone())]).collect();
    if let Some((second, vs)) = sockets.get(1) {
        for f in &mut fillings {
            f.push((second.clone(), vs.get(1).cloned().unwrap_or_else(|| "empty".into())));
        }
    }
    let settings = Settings {
        width: Some(w),
        height: Some(h),
        spp: Some(8),
        ..Settings::default()
    };

    // What a socket change cost before: a copy of the filled scene and a whole BVH.
    let mut old = Vec::new();
    for f in fillings.iter().chain(fillings.iter()) {
        let t = Instant::now();
        let filled = s.scene().with_variants(f).unwrap();
        let accel = Accel::build_with(&filled, &AccelParams::default()).unwrap();
        old.push(t.elapsed().as_secs_f64());
        drop((accel, filled));
    }

    // The cache of the view.
    let dir = tempfile::tempdir().unwrap();
    let cache = dir.path().join("precomputed.lcpc");
    let base = RenderRequest {
        method: Some(Method::Mdlc),
        settings: settings.clone(),
        ..RenderRequest::default()
    };
    let t = Instant::now();
    s.precompute(&cache, &base, &none, &cancel).unwrap();
    eprintln!("precompute {:.2} s", t.elapsed().as_secs_f64());
    s.set_cache(Some(cache.clone()));
    let pmdlc = |sockets: &[(String, String)]| RenderRequest {
        method: Some("pmdlc".parse().unwrap()),
        settings: settings.clone(),
        sockets: sockets.to_vec(),
        ..RenderRequest::default()
    };

    // Socket changes from the open session (each variant's BVH is built the first time).
    let mut first_use = Vec::new();
    let mut again = Vec::new();
    let mut renders = Vec::new();
    for (round, f) in fillings.iter().chain(fillings.iter()).enumerate() {
        let r = s.render(&pmdlc(f), &none, &cancel).unwrap();
        let before_shading = r.times.fill + r.times.bvh;
        if round < fillings.len() {
            first_use.push(before_shading);
        } else {
            again.push(before_shading);
            renders.push(r.times.total);
        }
        eprintln!(
            "  {f:?}: fill {:.1} ms, bvh {:.1} ms, then dynamic lights {:.2} s, pixels {:.2} s; total {:.2} s; ran {:?}",
            r.times.fill * 1e3,
            r.times.bvh * 1e3,
            r.times.lights,
            r.times.render,
            r.times.total,
            r.ran
        );
    }
    println!(
        "socket change before shading (fill + BVH), median: old way (with_variants + Accel::build_with) {:.1} ms; \
         session, variant seen before {:.1} ms; session, variant's first use {:.1} ms",
        median(old) * 1e3,
        median(again.clone()) * 1e3,
        median(first_use) * 1e3
    );

    // A pmdlc render from the open session against a fresh session (load, BVH, cache).
    let f = &fillings[fillings.len().min(2) - 1];
    let mut open = Vec::new();
    let mut fresh = Vec::new();
    for _ in 0..3 {
        let t = Instant::now();
        s.render(&pmdlc(&fillings[0]), &none, &cancel).unwrap();
        s.render(&pmdlc(f), &none, &cancel).unwrap();
        open.push(t.elapsed().as_secs_f64() / 2.0);
        let t = Instant::now();
        let mut fs = Session::load(scene).unwrap();
        fs.set_cache(Some(cache.clone()));
        fs.render(&pmdlc(f), &none, &cancel).unwrap();
        fresh.push(t.elapsed().as_secs_f64());
    }
    println!(
        "pmdlc render, median of 3: from the open session {:.2} s (socket change included); fresh session (load + BVH + cache + render) {:.2} s; ratio {:.2}x",
        median(open.clone()),
        median(fresh.clone()),
        median(fresh) / median(open)
    );

    // Cancellation latency.
    let mut lat = Vec::new();
    for (name, req, delays) in [
        (
            "mdlc",
            RenderRequest {
                method: Some(Method::Mdlc),
                ..pmdlc(f)
            },
            [0.05, 0.5, 1.5],
        ),
        (
            "hybrid",
            RenderRequest {
                method: Some("hybrid".parse().unwrap()),
                ..pmdlc(f)
            },
            [0.05, 0.5, 1.5],
        ),
        ("pmdlc", pmdlc(&fillings[0]), [0.05, 0.3, 1.0]),
    ] {
        for d in delays {
            // Prepare what the request needs first, so that the cancel lands in the render proper.
            s.render(&req, &none, &cancel).unwrap();
            let token = CancelToken::new();
            let when = std::sync::Mutex::new(None::<Instant>);
            let r = std::thread::scope(|sc| {
                sc.spawn(|| {
                    std::thread::sleep(std::time::Duration::from_secs_f64(d));
                    *when.lock().unwrap() = Some(Instant::now());
                    token.cancel();
                });
                s.render(&req, &none, &token)
            });
            let done = Instant::now();
            let at = when.lock().unwrap().take();
            match (r, at) {
                (Err(lightcuts::Error::Cancelled), Some(at)) => {
                    let ms = (done - at).as_secs_f64() * 1e3;
                    lat.push(ms);
                    println!("cancel {name} after {d:.2} s: returned Cancelled {ms:.1} ms after cancel()");
                }
                (Ok(_), _) => println!("cancel {name} after {d:.2} s: the render had finished first"),
                (r, _) => println!("cancel {name} after {d:.2} s: {:?}", r.err()),
            }
        }
    }
    if !lat.is_empty() {
        println!(
            "cancellation latency: median {:.1} ms, max {:.1} ms over {} cancelled renders",
            median(lat.clone()),
            lat.iter().cloned().fold(0.0, f64::max),
            lat.len()
        );
    }
}
