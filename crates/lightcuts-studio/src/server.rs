//! The HTTP server: the embedded page (served from memory: only the three
//! names below exist, so `/../` and encoded traversals are 404), the JSON API
//! under `/api/` and the server-sent events stream. Every error is a JSON
//! object `{"error": "..."}` with a 4xx status; request bodies are limited to
//! [`BODY_LIMIT`] bytes. A request whose `Host` header names neither an IP
//! address nor `localhost` is refused (421), so a web page whose domain an
//! attacker re-points at 127.0.0.1 (DNS rebinding) cannot drive the studio
//! from a browser. See `docs/studio.md` for the API.

use crate::request::{parse_json, BadRequest, PrecomputeBody, RenderBody};
use crate::worker::{JobState, Shared};
use axum::body::{Body, Bytes};
use axum::extract::rejection::{BytesRejection, QueryRejection};
use axum::extract::{DefaultBodyLimit, Query, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::response::sse::{Event, KeepAlive, Sse};
use axum::response::{IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use serde::Deserialize;
use serde_json::{json, Value};
use std::convert::Infallible;
use std::sync::Arc;

/// Largest accepted request body, bytes.
pub const BODY_LIMIT: usize = 64 * 1024;

const INDEX_HTML: &str = include_str!("../static/index.html");
const APP_JS: &str = include_str!("../static/app.js");
const STYLE_CSS: &str = include_str!("../static/style.css");

/// The router of a studio over `shared`.
pub fn router(shared: Arc<Shared>) -> Router {
    Router::new()
        .route("/", get(|| async { asset(INDEX_HTML, "text/html; charset=utf-8") }))
        .route(
            "/index.html",
            get(|| async { asset(INDEX_HTML, "text/html; charset=utf-8") }),
        )
        .route(
            "/app.js",
            get(|| async { asset(APP_JS, "text/javascript; charset=utf-8") }),
        )
        .route(
            "/style.css",
            get(|| async { asset(STYLE_CSS, "text/css; charset=utf-8") }),
        )
        .route("/api/scene", get(scene))
        .route("/api/render", get(job).post(render))
        .route("/api/image", get(image))
        .route("/api/events", get(events))
        .route(
            "/api/precompute",
            axum::routing::post(precompute).delete(cancel_precompute),
        )
        .route("/api/status", get(status))
        .fallback(|| async { error(StatusCode::NOT_FOUND, "not found") })
        .method_not_allowed_fallback(|| async { error(StatusCode::METHOD_NOT_ALLOWED, "method not allowed") })
        .layer(DefaultBodyLimit::max(BODY_LIMIT))
        .layer(axum::middleware::from_fn(check_host))
        .with_state(shared)
}

/// Whether a `Host` header value is an IP address or `localhost` (with or
/// without a port): the names that no other site's DNS can point here.
pub fn host_allowed(host: &str) -> bool {
    let name = if let Some(rest) = host.strip_prefix('[') {
        // [v6]:port
        match rest.split_once(']') {
            Some((v6, tail)) if tail.is_empty() || tail.starts_with(':') => {
                return v6.parse::<std::net::Ipv6Addr>().is_ok();
            }
            _ => return false,
        }
    } else {
        host.rsplit_once(':').map_or(host, |(h, port)| {
            if port.chars().all(|c| c.is_ascii_digit()) {
                h
            } else {
                host
            }
        })
    };
    let name = name.trim_end_matches('.').to_ascii_lowercase();
    name == "localhost" || name.ends_with(".localhost") || name.parse::<std::net::IpAddr>().is_ok()
}

/// Refuse requests for another host name (DNS rebinding): 421 with a JSON error.
async fn check_host(req: axum::extract::Request, next: axum::middleware::Next) -> Response {
    if let Some(h) = req.headers().get(header::HOST) {
        let ok = h.to_str().map(host_allowed).unwrap_or(false);
        if !ok {
            return error(
                StatusCode::MISDIRECTED_REQUEST,
                "the studio answers requests for localhost or an IP address only (Host header refused)",
            );
        }
    }
    next.run(req).await
}

fn asset(body: &'static str, kind: &'static str) -> Response {
    (
        [
            (header::CONTENT_TYPE, kind),
            (header::CACHE_CONTROL, "no-cache"),
            (header::X_CONTENT_TYPE_OPTIONS, "nosniff"),
            (
                header::CONTENT_SECURITY_POLICY,
                "default-src 'self'; img-src 'self' blob: data:; style-src 'self'; script-src 'self'",
            ),
        ],
        body,
    )
        .into_response()
}

/// A JSON error response.
pub fn error(status: StatusCode, message: impl Into<String>) -> Response {
    (status, Json(json!({"error": message.into()}))).into_response()
}

fn bad(e: BadRequest) -> Response {
    error(
        StatusCode::from_u16(e.status).unwrap_or(StatusCode::BAD_REQUEST),
        e.message,
    )
}

fn body_bytes(body: Result<Bytes, BytesRejection>) -> Result<Bytes, Response> {
    body.map_err(|e| error(e.status(), e.body_text()))
}

async fn scene(State(s): State<Arc<Shared>>) -> Response {
    let mut v = serde_json::to_value(&s.info).unwrap_or(Value::Null);
    if let Value::Object(m) = &mut v {
        m.insert("cache".into(), s.cache_json());
        let latest = s.lock().latest_id();
        m.insert("latest".into(), json!(latest));
    }
    Json(v).into_response()
}

async fn render(State(s): State<Arc<Shared>>, body: Result<Bytes, BytesRejection>) -> Response {
    let bytes = match body_bytes(body) {
        Ok(b) => b,
        Err(r) => return r,
    };
    let checked = match parse_json::<RenderBody>(&bytes).and_then(|b| b.check(&s.names, &s.camera)) {
        Ok(c) => c,
        Err(e) => return bad(e),
    };
    let id = s.submit(checked);
    (StatusCode::ACCEPTED, Json(json!({"id": id}))).into_response()
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct IdQuery {
    id: u64,
}

async fn job(State(s): State<Arc<Shared>>, q: Result<Query<IdQuery>, QueryRejection>) -> Response {
    let Ok(Query(q)) = q else {
        return error(StatusCode::BAD_REQUEST, "expected ?id=N");
    };
    match s.lock().job(q.id) {
        Some(j) => Json(j.to_json()).into_response(),
        None => error(
            StatusCode::NOT_FOUND,
            format!("no render {} (only the last few are kept)", q.id),
        ),
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ImageQuery {
    id: u64,
    #[serde(default)]
    format: Option<String>,
    #[serde(default)]
    pass: Option<String>,
}

async fn image(State(s): State<Arc<Shared>>, q: Result<Query<ImageQuery>, QueryRejection>) -> Response {
    let Ok(Query(q)) = q else {
        return error(
            StatusCode::BAD_REQUEST,
            "expected ?id=N[&format=png|exr][&pass=latest|preview|final]",
        );
    };
    let format = q.format.as_deref().unwrap_or("png");
    if format != "png" && format != "exr" {
        return error(
            StatusCode::BAD_REQUEST,
            format!("format `{format}`: expected png or exr"),
        );
    }
    let (rendered, state, evicted) = {
        let st = s.lock();
        let Some(j) = st.job(q.id) else {
            return error(
                StatusCode::NOT_FOUND,
                format!("no render {} (only the last few are kept)", q.id),
            );
        };
        let r = match q.pass.as_deref().unwrap_or("latest") {
            "latest" => j.latest().cloned(),
            "preview" => j.preview.clone(),
            "final" => j.final_.clone(),
            p => {
                return error(
                    StatusCode::BAD_REQUEST,
                    format!("pass `{p}`: expected latest, preview or final"),
                )
            }
        };
        (r, j.state.clone(), j.evicted)
    };
    let Some(r) = rendered else {
        if evicted {
            return error(
                StatusCode::GONE,
                format!("render {}'s images are no longer kept (only the last few are)", q.id),
            );
        }
        let why = match &state {
            JobState::Cancelled => "was cancelled by a newer request before this image was rendered".to_string(),
            JobState::Failed(e) => format!("failed: {e}"),
            _ => "is not ready yet (wait for its `image` event)".to_string(),
        };
        let status = match state {
            JobState::Cancelled | JobState::Failed(_) => StatusCode::GONE,
            _ => StatusCode::CONFLICT,
        };
        return error(status, format!("render {} {why}", q.id));
    };
    let pass = match r.pass {
        crate::worker::Pass::Preview => "preview",
        crate::worker::Pass::Final => "final",
    };
    let (bytes, kind, ext) = if format == "png" {
        (r.png.clone(), "image/png", "png")
    } else {
        let r2 = r.clone();
        match tokio::task::spawn_blocking(move || crate::encode::exr(&r2.image, &r2.cut_size)).await {
            Ok(Ok(b)) => (b, "image/x-exr", "exr"),
            Ok(Err(e)) => return error(StatusCode::INTERNAL_SERVER_ERROR, e),
            Err(e) => return error(StatusCode::INTERNAL_SERVER_ERROR, e.to_string()),
        }
    };
    let mut resp = Response::new(Body::from(bytes));
    let h = resp.headers_mut();
    h.insert(header::CONTENT_TYPE, HeaderValue::from_static(kind));
    h.insert(header::CACHE_CONTROL, HeaderValue::from_static("no-store"));
    if let Ok(v) = HeaderValue::from_str(&format!("attachment; filename=\"studio-{}-{pass}.{ext}\"", q.id)) {
        h.insert(header::CONTENT_DISPOSITION, v);
    }
    h.insert("x-studio-id", HeaderValue::from(q.id));
    h.insert("x-studio-pass", HeaderValue::from_static(pass));
    if let Ok(v) = HeaderValue::from_str(&r.method) {
        h.insert("x-studio-method", v);
    }
    resp
}

async fn events(State(s): State<Arc<Shared>>) -> Sse<impl futures_util::Stream<Item = Result<Event, Infallible>>> {
    let rx = s.events.subscribe();
    let latest = s.lock().latest_id();
    let hello = json!({"type": "hello", "latest": latest, "cache": s.cache_json()}).to_string();
    let first = futures_util::stream::once(async move { Ok(Event::default().data(hello)) });
    let rest = futures_util::stream::unfold(rx, |mut rx| async move {
        match rx.recv().await {
            Ok(msg) => Some((Ok(Event::default().data(&*msg)), rx)),
            Err(tokio::sync::broadcast::error::RecvError::Lagged(n)) => {
                let lag = json!({"type": "lagged", "missed": n}).to_string();
                Some((Ok(Event::default().data(lag)), rx))
            }
            Err(tokio::sync::broadcast::error::RecvError::Closed) => None,
        }
    });
    use futures_util::StreamExt;
    Sse::new(first.chain(rest)).keep_alive(KeepAlive::default())
}

async fn precompute(State(s): State<Arc<Shared>>, body: Result<Bytes, BytesRejection>) -> Response {
    let bytes = match body_bytes(body) {
        Ok(b) => b,
        Err(r) => return r,
    };
    let camera = match parse_json::<PrecomputeBody>(&bytes)
        .and_then(|b| b.camera.as_ref().map(|c| c.apply(&s.camera)).transpose())
    {
        Ok(c) => c,
        Err(e) => return bad(e),
    };
    match s.precompute(camera) {
        Ok(()) => (StatusCode::ACCEPTED, Json(json!({"started": true}))).into_response(),
        Err(e) => error(StatusCode::SERVICE_UNAVAILABLE, e),
    }
}

async fn cancel_precompute(State(s): State<Arc<Shared>>) -> Response {
    Json(json!({"cancelled": s.cancel_precompute()})).into_response()
}

async fn status(State(s): State<Arc<Shared>>) -> Response {
    let (latest, jobs) = {
        let st = s.lock();
        (st.latest_id(), st.jobs.iter().map(|j| j.to_json()).collect::<Vec<_>>())
    };
    Json(json!({
        "latest": latest,
        "jobs": jobs,
        "cache": s.cache_json(),
        "rss_bytes": rss_bytes(),
        "peak_rss_bytes": lightcuts::session::peak_rss_bytes(),
    }))
    .into_response()
}

/// The process's resident memory now, bytes (Linux; None elsewhere).
pub fn rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/statm").ok()?;
    let pages: u64 = s.split_whitespace().nth(1)?.parse().ok()?;
    Some(pages * 4096)
}

#[cfg(test)]
mod tests {
    use super::host_allowed;

    #[test]
    fn only_ip_addresses_and_localhost_are_hosts() {
        for h in [
            "localhost",
            "localhost:80",
            "a.localhost:1",
            "127.0.0.1",
            "127.0.0.1:5",
            "[::1]",
            "[::1]:9",
            "10.0.0.7:80",
            "localhost.",
        ] {
            assert!(host_allowed(h), "{h}");
        }
        for h in [
            "evil.example",
            "evil.example:80",
            "localhost.evil.example",
            "127.0.0.1.nip.io",
            "[::1",
            "[::1]x",
            "",
        ] {
            assert!(!host_allowed(h), "{h}");
        }
    }
}
