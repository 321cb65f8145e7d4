//! A studio on port 0 over the built-in Cornell box with sockets, at a tiny size.
#![allow(dead_code)]

use lightcuts_studio::{Config, Studio};
use serde_json::Value;
use std::net::SocketAddr;
use std::time::{Duration, Instant};

/// A running studio and its address; stops when dropped.
pub struct Server {
    pub addr: SocketAddr,
    pub http: reqwest::Client,
    stop: Option<tokio::sync::oneshot::Sender<()>>,
}

impl Drop for Server {
    fn drop(&mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
    }
}

/// Start a studio on the built-in Cornell box with sockets at `w × h`, few VPLs.
pub async fn start(w: u32, h: u32) -> Server {
    start_with(w, h, None).await
}

/// [`start`] with the cache folder `cache_dir` (None: a temporary one).
pub async fn start_with(w: u32, h: u32, cache_dir: Option<std::path::PathBuf>) -> Server {
    let mut config = Config::new("builtin:cornell-sockets");
    config.size = Some((w, h));
    config.cache_dir = cache_dir;
    config.indirect = Some(300);
    config.threads = Some(2);
    let studio = Studio::load(config).expect("studio loads");
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    tokio::spawn(async move {
        studio
            .serve_until(listener, async {
                let _ = rx.await;
            })
            .await
            .unwrap();
    });
    Server {
        addr,
        // No pooled connections: a connection the server closed (after a 413,
        // say) is never reused for the next request.
        http: reqwest::Client::builder().pool_max_idle_per_host(0).build().unwrap(),
        stop: Some(tx),
    }
}

impl Server {
    pub fn url(&self, path: &str) -> String {
        format!("http://{}{}", self.addr, path)
    }

    pub async fn get_json(&self, path: &str) -> (u16, Value) {
        let r = self.http.get(self.url(path)).send().await.unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap())
    }

    pub async fn post(&self, path: &str, body: &str) -> (u16, Value) {
        let r = self
            .http
            .post(self.url(path))
            .header("content-type", "application/json")
            .body(body.to_string())
            .send()
            .await
            .unwrap();
        let status = r.status().as_u16();
        (status, r.json().await.unwrap())
    }

    /// POST a render and return its id.
    pub async fn render(&self, body: &str) -> u64 {
        let (status, v) = self.post("/api/render", body).await;
        assert_eq!(status, 202, "{v}");
        v["id"].as_u64().unwrap()
    }

    /// Wait until render `id` is no longer queued or running; its record.
    pub async fn wait(&self, id: u64) -> Value {
        let t = Instant::now();
        loop {
            let (status, v) = self.get_json(&format!("/api/render?id={id}")).await;
            assert_eq!(status, 200, "{v}");
            let state = v["state"].as_str().unwrap().to_string();
            if state != "queued" && state != "running" {
                return v;
            }
            assert!(
                t.elapsed() < Duration::from_secs(120),
                "render {id} did not finish: {v}"
            );
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    }

    /// The PNG of render `id`'s `pass`, decoded, with the response's id header.
    pub async fn image(&self, id: u64, pass: &str) -> (image::RgbImage, u64) {
        let r = self
            .http
            .get(self.url(&format!("/api/image?id={id}&pass={pass}&format=png")))
            .send()
            .await
            .unwrap();
        assert_eq!(r.status().as_u16(), 200);
        let hid: u64 = r.headers()["x-studio-id"].to_str().unwrap().parse().unwrap();
        let bytes = r.bytes().await.unwrap();
        (image::load_from_memory(&bytes).unwrap().to_rgb8(), hid)
    }
}
