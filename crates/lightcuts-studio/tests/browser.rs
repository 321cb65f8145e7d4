//! End to end in a real browser: Debian's headless `chromium` driven through
//! `chromedriver` (package chromium-driver, installed by `make setup`) with
//! fantoccini, against a studio on port 0 (built-in Cornell box with
//! sockets at 64x64). The page loads and shows an image; picking another
//! variant of a socket changes the displayed image, most inside the
//! socket's box; changing the red wall's colour to blue turns the left of
//! the image blue; the progress bar shows a running render and completes.
//!
//! The browser is required: without chromium and chromedriver this test
//! fails with a message saying what to install. Set
//! `LIGHTCUTS_SKIP_BROWSER=1` to skip it on purpose outside `make test`.

mod common;

use fantoccini::{Client, ClientBuilder, Locator};
use serde_json::{json, Value};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

fn find(names: &[&str]) -> Option<String> {
    let path = std::env::var("PATH").unwrap_or_default();
    for n in names {
        for dir in path.split(':').chain(["/usr/bin", "/usr/lib/chromium"]) {
            let p = std::path::Path::new(dir).join(n);
            if p.is_file() {
                return Some(p.to_string_lossy().into_owned());
            }
        }
    }
    None
}

struct Driver(Child);
impl Drop for Driver {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

async fn browser() -> Option<(Driver, Client)> {
    if std::env::var_os("LIGHTCUTS_SKIP_BROWSER").is_some() {
        eprintln!("browser test skipped: LIGHTCUTS_SKIP_BROWSER is set");
        return None;
    }
    let missing = "needs Debian's chromium and chromium-driver (`make setup`, or apt-get install chromium chromium-driver); set LIGHTCUTS_SKIP_BROWSER=1 to skip";
    let driver = find(&["chromedriver"]).unwrap_or_else(|| panic!("chromedriver not found: this test {missing}"));
    let chromium =
        find(&["chromium", "chromium-browser"]).unwrap_or_else(|| panic!("chromium not found: this test {missing}"));
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let child = Command::new(&driver)
        .arg(format!("--port={port}"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot start {driver}: {e}"));
    let driver_guard = Driver(child);
    let t = Instant::now();
    while tokio::net::TcpStream::connect(("127.0.0.1", port)).await.is_err() {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "chromedriver did not listen on {port}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let mut caps = serde_json::Map::new();
    caps.insert(
        "goog:chromeOptions".into(),
        json!({
            "binary": chromium,
            "args": ["--headless=new", "--no-sandbox", "--disable-gpu", "--disable-dev-shm-usage",
                     "--window-size=1280,800", "--force-device-scale-factor=1"],
        }),
    );
    let client = ClientBuilder::new(hyper_util::client::legacy::connect::HttpConnector::new())
        .capabilities(caps)
        .connect(&format!("http://127.0.0.1:{port}"))
        .await
        .expect("connect to chromedriver");
    Some((driver_guard, client))
}

/// The displayed image's pixels once it is a final image of a render newer than `after`.
async fn final_image(c: &Client, after: u64) -> (u64, u32, u32, Vec<u8>) {
    final_image_within(c, after, 90).await
}

async fn final_image_within(c: &Client, after: u64, seconds: u64) -> (u64, u32, u32, Vec<u8>) {
    let t = Instant::now();
    loop {
        let v = c
            .execute(
                r#"const img = document.getElementById('view');
                   if (!img.dataset.id || img.dataset.pass !== 'final' || !img.complete) return null;
                   if (Number(img.dataset.id) !== window.studio.latest) return null;
                   const cv = document.createElement('canvas');
                   cv.width = img.naturalWidth; cv.height = img.naturalHeight;
                   const g = cv.getContext('2d'); g.drawImage(img, 0, 0);
                   return {id: Number(img.dataset.id), w: cv.width, h: cv.height,
                           data: Array.from(g.getImageData(0, 0, cv.width, cv.height).data)};"#,
                vec![],
            )
            .await
            .unwrap();
        if let Some(id) = v["id"].as_u64().filter(|&id| id > after) {
            let data: Vec<u8> = v["data"]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_u64().unwrap() as u8)
                .collect();
            return (
                id,
                v["w"].as_u64().unwrap() as u32,
                v["h"].as_u64().unwrap() as u32,
                data,
            );
        }
        assert!(
            t.elapsed() < Duration::from_secs(seconds),
            "no final image after render {after}"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Mean of `f(rgba)` over the pixels with `inside(x, y)`.
fn mean(w: u32, h: u32, data: &[u8], inside: impl Fn(u32, u32) -> bool, f: impl Fn(&[u8]) -> f64) -> f64 {
    let (mut s, mut n) = (0.0f64, 0.0f64);
    for y in 0..h {
        for x in 0..w {
            if inside(x, y) {
                let i = ((y * w + x) * 4) as usize;
                s += f(&data[i..i + 4]);
                n += 1.0;
            }
        }
    }
    s / n.max(1.0)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn page_sockets_colours_and_progress() {
    let server = common::start(64, 64).await;
    let Some((_driver, c)) = browser().await else { return };
    let result = run(&server, &c).await;
    let _ = c.close().await;
    result.unwrap();
}

async fn run(server: &common::Server, c: &Client) -> Result<(), fantoccini::error::CmdError> {
    c.goto(&server.url("/")).await?;
    assert_eq!(c.title().await?, "Lightcuts Studio");
    let (id0, w, h, before) = final_image(c, 0).await;
    assert_eq!((w, h), (64, 64));

    // another variant of the `short` socket: the image changes, most inside its box
    let (_, scene) = server.get_json("/api/scene").await;
    let b: Vec<f64> = scene["sockets"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["name"] == "short")
        .unwrap()["screen_box"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let select = c.find(Locator::Id("socket-short")).await?;
    select.select_by_value("block").await?;
    let (id1, _, _, after) = final_image(c, id0).await;
    let diff: Vec<u8> = before
        .chunks(4)
        .zip(after.chunks(4))
        .flat_map(|(a, b)| {
            let d = (0..3)
                .map(|i| (a[i] as i32 - b[i] as i32).unsigned_abs())
                .sum::<u32>()
                .min(255) as u8;
            [d, d, d, 255]
        })
        .collect();
    let in_box = |x: u32, y: u32| {
        let (x, y) = (x as f64 + 0.5, y as f64 + 0.5);
        x >= b[0] && x <= b[2] && y >= b[1] && y <= b[3]
    };
    let inside = mean(w, h, &diff, in_box, |p| p[0] as f64);
    let outside = mean(w, h, &diff, |x, y| !in_box(x, y), |p| p[0] as f64);
    eprintln!("socket change: mean |diff| {inside:.1} inside the box, {outside:.1} outside");
    assert!(
        inside > 20.0,
        "the socket's pixels changed little: mean |diff| {inside:.1}"
    );
    assert!(
        inside > 3.0 * outside,
        "the change is not concentrated in the socket: inside {inside:.1}, outside {outside:.1}"
    );

    // the red (left) wall turned blue
    let left_wall = |x: u32, y: u32| x >= 1 && x < w / 8 && y > h / 5 && y < 4 * h / 5;
    let blue_minus_red = |p: &[u8]| p[2] as f64 - p[0] as f64;
    let red_before = mean(w, h, &after, left_wall, blue_minus_red);
    assert!(red_before < -40.0, "the left wall is red at first: {red_before:.1}");
    c.execute(
        r#"const i = document.getElementById('kd-red'); i.value = '#1030e0';
           i.dispatchEvent(new Event('input', {bubbles: true}));"#,
        vec![],
    )
    .await?;
    let (id2, _, _, blue) = final_image(c, id1).await;
    let blue_after = mean(w, h, &blue, left_wall, blue_minus_red);
    eprintln!("left wall blue - red: {red_before:.1} before, {blue_after:.1} after");
    assert!(
        blue_after > 40.0,
        "the left wall is blue after the edit: {blue_after:.1}"
    );
    let (_, rec) = server.get_json(&format!("/api/render?id={id2}")).await;
    assert_eq!(rec["state"], "done");

    // the progress bar showed the render running, then completed
    let trace = c.execute("return window.studio.trace;", vec![]).await?;
    let mine: Vec<&Value> = trace.as_array().unwrap().iter().filter(|t| t["id"] == id2).collect();
    let running = mine
        .iter()
        .position(|t| t["state"] == "running" && t["value"].as_f64() < Some(1.0));
    let done = mine
        .iter()
        .rposition(|t| t["state"] == "done" && t["value"].as_f64() == Some(1.0));
    assert!(
        running.is_some() && done > running,
        "progress for render {id2}: {mine:?}"
    );
    let bar = c.find(Locator::Id("render-progress")).await?;
    assert_eq!(bar.attr("data-state").await?.as_deref(), Some("done"));
    let text = c.find(Locator::Id("stats")).await?.text().await?;
    assert!(text.contains("Method") && text.contains("hybrid"), "statistics: {text}");
    Ok(())
}

/// The README's screenshot: `LIGHTCUTS_STUDIO_URL=http://127.0.0.1:PORT/ LIGHTCUTS_SCREENSHOT=docs/studio.png
/// cargo test --release -p lightcuts-studio --test browser -- --ignored screenshot` against a running
/// studio: waits for a final image, pins it, picks another variant of the first socket, waits for
/// that final image, puts the A/B slider at the middle and saves a 1280x800 screenshot.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
#[ignore = "needs a running studio (LIGHTCUTS_STUDIO_URL) and LIGHTCUTS_SCREENSHOT"]
async fn screenshot() {
    let url = std::env::var("LIGHTCUTS_STUDIO_URL").expect("LIGHTCUTS_STUDIO_URL");
    let out = std::env::var("LIGHTCUTS_SCREENSHOT").expect("LIGHTCUTS_SCREENSHOT");
    let Some((_driver, c)) = browser().await else { return };
    c.goto(&url).await.unwrap();
    let (id0, ..) = final_image_within(&c, 0, 900).await;
    c.find(Locator::Id("pin")).await.unwrap().click().await.unwrap();
    let first = c.find(Locator::Css("#sockets select")).await.unwrap();
    let socket = first.attr("data-socket").await.unwrap().unwrap();
    let variant = c
        .execute(
            "const s = document.querySelector('#sockets select'); \
             const o = Array.from(s.options).map(o => o.value).filter(v => v !== s.value && v !== 'empty'); \
             return o.includes('teapot') ? 'teapot' : o[0];",
            vec![],
        )
        .await
        .unwrap();
    eprintln!("socket {socket} -> {variant}");
    first.select_by_value(variant.as_str().unwrap()).await.unwrap();
    final_image_within(&c, id0, 900).await;
    let png = c.screenshot().await.unwrap();
    std::fs::write(&out, png).unwrap();
    let _ = c.close().await;
}
