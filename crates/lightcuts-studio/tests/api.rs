//! The studio's JSON API against a server on port 0 (built-in Cornell box
//! with sockets at 48x48): scene, render, image, events, precompute, errors.

mod common;

use serde_json::Value;
use std::time::{Duration, Instant};
use tokio::io::{AsyncReadExt, AsyncWriteExt};

/// A raw HTTP/1.1 request (no client-side normalisation of the path); status code.
async fn raw(addr: std::net::SocketAddr, request: &str) -> (u16, String) {
    let mut s = tokio::net::TcpStream::connect(addr).await.unwrap();
    s.write_all(request.as_bytes()).await.unwrap();
    let mut out = Vec::new();
    let _ = tokio::time::timeout(Duration::from_secs(10), s.read_to_end(&mut out)).await;
    let text = String::from_utf8_lossy(&out).to_string();
    let code = text.split_whitespace().nth(1).and_then(|c| c.parse().ok()).unwrap_or(0);
    (code, text)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn scene_render_image_and_events() {
    let s = common::start(48, 48).await;
    let (status, scene) = s.get_json("/api/scene").await;
    assert_eq!(status, 200);
    assert_eq!(
        (scene["width"].as_u64(), scene["height"].as_u64()),
        (Some(48), Some(48))
    );
    let sockets = scene["sockets"].as_array().unwrap();
    let names: Vec<&str> = sockets.iter().map(|s| s["name"].as_str().unwrap()).collect();
    assert!(names.contains(&"short") && names.contains(&"tall"), "{names:?}");
    for so in sockets {
        assert_eq!(so["variants"][0], "empty");
        let b = so["screen_box"].as_array().expect("socket box on screen");
        assert!(b[2].as_f64() > b[0].as_f64() && b[3].as_f64() > b[1].as_f64());
    }
    let red = scene["materials"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "red")
        .unwrap();
    assert_eq!(red["editable"], true);
    assert_eq!(red["socket_content"], false);
    let lamp = scene["materials"]
        .as_array()
        .unwrap()
        .iter()
        .find(|m| m["name"] == "lamp")
        .expect("the lamp variant's material is listed");
    assert_eq!(
        (&lamp["editable"], &lamp["socket_content"]),
        (&true.into(), &true.into())
    );
    assert_eq!(scene["cache"]["loaded"], false);

    // the events stream opens with a hello
    let mut ev = s.http.get(s.url("/api/events")).send().await.unwrap();
    assert_eq!(ev.headers()["content-type"], "text/event-stream");
    let first = ev.chunk().await.unwrap().unwrap();
    assert!(String::from_utf8_lossy(&first).contains("\"hello\""));

    // A socket content's material takes an edit.
    let id = s
        .render(r#"{"sockets":{"short":"lamp"},"kd":{"lamp":[0.1,0.2,0.3]},"quality":"preview"}"#)
        .await;
    assert_eq!(s.wait(id).await["state"], "done");

    let id = s.render(r#"{"sockets":{"short":"lamp"},"quality":"final"}"#).await;
    let rec = s.wait(id).await;
    assert_eq!(rec["state"], "done", "{rec}");
    assert_eq!(rec["final"]["method"], "hybrid");
    assert!(rec["note"].as_str().unwrap().contains("no cache"), "{rec}");
    let (w, h) = (
        rec["preview"]["width"].as_u64().unwrap(),
        rec["preview"]["height"].as_u64().unwrap(),
    );
    assert!(w < 48 && h < 48, "preview is reduced: {w}x{h}");
    let (preview, hid) = s.image(id, "preview").await;
    assert_eq!((preview.width() as u64, preview.height() as u64, hid), (w, h, id));
    let (fin, hid) = s.image(id, "final").await;
    assert_eq!((fin.width(), fin.height(), hid), (48, 48, id));
    assert!(fin.pixels().any(|p| p.0 != [0, 0, 0]), "the final image is not black");
    let stats = &rec["final"]["stats"];
    assert_eq!(stats["method"], "hybrid");
    assert!(stats["shadow_rays"].as_u64().unwrap() > 0);
    assert!(stats["ran"].as_array().unwrap().iter().any(|s| s == "Pixels"));

    let exr = s
        .http
        .get(s.url(&format!("/api/image?id={id}&format=exr")))
        .send()
        .await
        .unwrap();
    assert_eq!(exr.status().as_u16(), 200);
    assert_eq!(exr.headers()["content-type"], "image/x-exr");
    assert_eq!(&exr.bytes().await.unwrap()[..4], &[0x76, 0x2f, 0x31, 0x01]);

    // the events stream saw the render's progress and images
    let mut seen = String::new();
    let t = Instant::now();
    while !seen.contains(&format!("\"type\":\"done\",\"id\":{id}"))
        && !seen.contains(&format!("\"id\":{id},\"type\":\"done\""))
    {
        assert!(t.elapsed() < Duration::from_secs(20), "no done event: {seen}");
        match tokio::time::timeout(Duration::from_secs(5), ev.chunk()).await {
            Ok(Ok(Some(c))) => seen.push_str(&String::from_utf8_lossy(&c)),
            _ => break,
        }
    }
    let events: Vec<Value> = seen
        .lines()
        .filter_map(|l| l.strip_prefix("data: "))
        .filter_map(|d| serde_json::from_str(d).ok())
        .collect();
    let kinds: Vec<&str> = events
        .iter()
        .filter(|e| e["id"] == id)
        .filter_map(|e| e["type"].as_str())
        .collect();
    for k in ["queued", "pass", "progress", "image", "done"] {
        assert!(kinds.contains(&k), "no {k} event for {id}: {kinds:?}");
    }
    // a client that goes away mid-stream costs nothing
    drop(ev);
    assert_eq!(s.get_json("/api/scene").await.0, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn latest_request_wins() {
    let s = common::start(48, 48).await;
    let variants = ["block", "empty", "board", "block", "board"];
    let mut ids = Vec::new();
    for v in variants {
        ids.push(s.render(&format!(r#"{{"sockets":{{"tall":"{v}"}}}}"#)).await);
    }
    let last = *ids.last().unwrap();
    assert_eq!(s.wait(last).await["state"], "done");
    let mut cancelled = 0;
    for &id in &ids[..ids.len() - 1] {
        let rec = s.wait(id).await;
        if rec["state"] == "cancelled" {
            cancelled += 1;
            if rec["final"].is_null() {
                let r = s
                    .http
                    .get(s.url(&format!("/api/image?id={id}&pass=final")))
                    .send()
                    .await
                    .unwrap();
                assert_eq!(r.status().as_u16(), 410);
            }
        }
    }
    assert!(
        cancelled >= 3,
        "newer requests cancel older ones: {cancelled} of 4 cancelled"
    );
    let (_, hid) = s.image(last, "final").await;
    assert_eq!(hid, last);
    let (status, st) = s.get_json("/api/status").await;
    assert_eq!(status, 200);
    assert_eq!(st["latest"], last);
    assert!(st["rss_bytes"].as_u64().unwrap() > 0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn precompute_then_pmdlc_and_another_view_falls_back() {
    let s = common::start(32, 32).await;
    let (status, v) = s.post("/api/precompute", "{}").await;
    assert_eq!(status, 202, "{v}");
    let t = Instant::now();
    loop {
        let (_, scene) = s.get_json("/api/scene").await;
        let c = &scene["cache"];
        if c["loaded"] == true && c["precomputing"] == false {
            break;
        }
        assert!(c["error"].is_null(), "{c}");
        assert!(t.elapsed() < Duration::from_secs(120), "precompute did not finish: {c}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let id = s
        .render(r#"{"sockets":{"short":"lamp"},"kd":{"red":[0.1,0.1,0.8]}}"#)
        .await;
    let rec = s.wait(id).await;
    assert_eq!(rec["state"], "done", "{rec}");
    assert_eq!(rec["final"]["method"], "pmdlc", "{rec}");
    assert!(rec["note"].is_null(), "{rec}");
    assert!(rec["final"]["stats"]["pmdlc"].is_object());
    // The preview came from the cache too: every other pixel of every other
    // row of the final image (32x32: stride 2), exactly.
    assert_eq!(rec["preview"]["method"], "pmdlc", "{rec}");
    let stride = lightcuts::session::PreviewParams::default().stride(32, 32);
    let (preview, _) = s.image(id, "preview").await;
    let (fin, _) = s.image(id, "final").await;
    assert_eq!(preview.dimensions(), (32u32.div_ceil(stride), 32u32.div_ceil(stride)));
    for (i, j, p) in preview.enumerate_pixels() {
        assert_eq!(p, fin.get_pixel(i * stride, j * stride), "preview pixel ({i}, {j})");
    }

    let (_, scene) = s.get_json("/api/scene").await;
    let mut cam = scene["camera"].clone();
    cam["fov"] = Value::from(cam["fov"].as_f64().unwrap() + 5.0);
    let id = s
        .render(&serde_json::json!({"sockets": {"short": "lamp"}, "camera": cam}).to_string())
        .await;
    let rec = s.wait(id).await;
    assert_eq!(rec["state"], "done", "{rec}");
    assert_eq!(rec["final"]["method"], "hybrid");
    assert_eq!(rec["preview"]["method"], "hybrid", "{rec}");
    assert!(rec["note"].as_str().unwrap().contains("another view"), "{rec}");
}

/// A cache file that is not a cache (here: truncated garbage) is found at
/// start, fails when the first render opens it, and that render and the
/// next ones render with the planner's fallback instead, the first saying why.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_cache_that_cannot_be_used_falls_back_and_says_why() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("precomputed.lcpc"), b"not a cache").unwrap();
    let s = common::start_with(32, 32, Some(dir.path().to_path_buf())).await;
    let (_, scene) = s.get_json("/api/scene").await;
    assert_eq!(scene["cache"]["loaded"], true, "{scene}");
    let id = s.render(r#"{"sockets":{"short":"lamp"}}"#).await;
    let rec = s.wait(id).await;
    assert_eq!(rec["state"], "done", "{rec}");
    assert_eq!(rec["preview"]["method"], "hybrid", "{rec}");
    assert_eq!(rec["final"]["method"], "hybrid", "{rec}");
    let note = rec["note"].as_str().unwrap();
    assert!(
        note.contains("could not be used") && note.contains("rendered with hybrid"),
        "{note}"
    );
    let (_, scene) = s.get_json("/api/scene").await;
    assert_eq!(scene["cache"]["loaded"], false, "{scene}");
    let id = s.render(r#"{"sockets":{"short":"empty"}}"#).await;
    let rec = s.wait(id).await;
    assert_eq!(rec["final"]["method"], "hybrid", "{rec}");
    assert!(rec["note"].as_str().unwrap().contains("no cache"), "{rec}");
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_requests_get_json_errors() {
    let s = common::start(16, 16).await;
    for (body, want) in [
        ("{", 400),
        ("not json", 400),
        (r#"{"sockets":{"nope":"lamp"}}"#, 422),
        (r#"{"sockets":{"short":"/etc/passwd"}}"#, 422),
        (r#"{"kd":{"red":[0.5,0.5,1.5]}}"#, 422),
        (r#"{"kd":{"red":[0.5,0.5]}}"#, 422),
        (r#"{"kd":{"no-such":[0.5,0.5,0.5]}}"#, 422),
        (r#"{"quality":"ultra"}"#, 422),
        (r#"{"scene":"/etc/passwd"}"#, 422),
        (r#"{"camera":{"position":[1,2,3],"look_at":[1,2,3],"fov":40}}"#, 422),
        (r#"{"camera":{"position":[1,2,3],"look_at":[1,2,4],"fov":0}}"#, 422),
    ] {
        let (status, v) = s.post("/api/render", body).await;
        assert_eq!(status, want, "{body}: {v}");
        assert!(v["error"].as_str().is_some_and(|e| !e.is_empty()), "{body}: {v}");
    }
    let big = format!(r#"{{"sockets":{{"short":"{}"}}}}"#, "x".repeat(200_000));
    let (status, v) = s.post("/api/render", &big).await;
    assert_eq!(status, 413, "{v}");
    assert!(v["error"].is_string());
    for path in [
        "/api/image?id=999",
        "/api/render?id=999",
        "/api/nothing",
        "/nothing.html",
    ] {
        let (status, v) = s.get_json(path).await;
        assert_eq!(status, 404, "{path}: {v}");
        assert!(v["error"].is_string());
    }
    for path in ["/api/image?id=abc", "/api/image?id=1&format=gif", "/api/render"] {
        assert_eq!(s.get_json(path).await.0, 400, "{path}");
    }
    assert_eq!(s.post("/api/scene", "{}").await.0, 405);
    for path in [
        "/../Cargo.toml",
        "/%2e%2e/Cargo.toml",
        "/%2e%2e%2fCargo.toml",
        "/static/../app.js",
        "/..%2f..%2fetc%2fpasswd",
        "//etc/passwd",
        "/app.js/../../Cargo.toml",
    ] {
        let (code, text) = raw(
            s.addr,
            &format!("GET {path} HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n"),
        )
        .await;
        assert_eq!(code, 404, "{path}: {text}");
    }
    let (code, text) = raw(
        s.addr,
        "GET /app.js HTTP/1.1\r\nHost: localhost\r\nConnection: close\r\n\r\n",
    )
    .await;
    assert_eq!(code, 200);
    assert!(text.contains("text/javascript"));
    // DNS rebinding: a page of another domain re-pointed at 127.0.0.1 sends its own Host.
    for (host, want) in [
        ("evil.example", 421),
        ("evil.example:8080", 421),
        ("127.0.0.1.evil.example", 421),
        ("127.0.0.1:8080", 200),
        ("[::1]:8080", 200),
        ("LOCALHOST", 200),
    ] {
        for path in ["/", "/api/scene"] {
            let (code, text) = raw(
                s.addr,
                &format!("GET {path} HTTP/1.1\r\nHost: {host}\r\nConnection: close\r\n\r\n"),
            )
            .await;
            assert_eq!(code, want, "Host {host} {path}: {text}");
        }
    }
    // a client that sends half a request and goes away costs nothing
    {
        let mut c = tokio::net::TcpStream::connect(s.addr).await.unwrap();
        c.write_all(b"POST /api/render HTTP/1.1\r\nHost: localhost\r\nContent-Length: 100\r\n\r\n{\"so")
            .await
            .unwrap();
    }
    assert_eq!(s.get_json("/api/scene").await.0, 200);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_state_seen_before_comes_back_at_once() {
    let s = common::start(48, 48).await;
    let a = s.render(r#"{"sockets":{"tall":"block"}}"#).await;
    assert_eq!(s.wait(a).await["state"], "done");
    let first = s.wait(a).await;
    assert_eq!(first["final"]["stats"]["reused"], false, "{first}");
    let b = s.render(r#"{"sockets":{"tall":"board"}}"#).await;
    assert_eq!(s.wait(b).await["state"], "done");
    let again = s.render(r#"{"sockets":{"tall":"block"}}"#).await;
    let rec = s.wait(again).await;
    assert_eq!(rec["state"], "done");
    for pass in ["preview", "final"] {
        assert_eq!(rec[pass]["stats"]["reused"], true, "{pass}: {rec}");
        assert_eq!(rec[pass]["stats"]["ran"], serde_json::json!([]), "{pass}: nothing ran");
    }
    let (img_a, _) = s.image(a, "final").await;
    let (img_again, hid) = s.image(again, "final").await;
    assert_eq!(hid, again);
    assert_eq!(img_a, img_again, "the same image");
    let (img_b, _) = s.image(b, "final").await;
    assert_ne!(img_a, img_b);
}
