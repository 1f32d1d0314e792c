//! The daemon's read-only web page (axum): `[web] listen` (default `127.0.0.1:8470`).
//!
//! Routes, all GET (any other method is refused with 405, nothing on the page starts, stops or
//! edits anything):
//! - `/` dashboard: instruments, queue, next runs per campaign in the config's zone, each
//!   running run's points, ETA, retries and (active runs) round and uncertainties, refreshed
//!   every second by polling `/api/status`;
//! - `/runs?sample=&campaign=&state=&since=` the archive's runs, with a sample's Q0/S1/RL ± u
//!   history; `/runs/{campaign}/{run}` a run's page; `/runs/{campaign}/{run}/files/{path}` one
//!   of its files;
//! - `/metrics` Prometheus text; `/api/status`, `/api/runs?…`, `/api/runs/{campaign}/{run}`
//!   JSON.
//!
//! Downloads: only a file the archive lists for that run (its `outputs`, which never hold
//! `..` or an absolute path), read from the run's directory after checking that the resolved
//! path (symbolic links followed) is still inside it; anything else is 404, whatever the URL
//! spells. With a token configured (required off loopback, see [`crate::config::WebConfig`])
//! every request must carry it: `Authorization: Bearer TOKEN`, `?token=TOKEN` (which sets a
//! cookie for the page's own links) or that cookie; else 401.
//!
//! Each request's file and database work runs on tokio's blocking pool, off the daemon's
//! runtime threads.

pub mod data;
pub mod pages;

use std::sync::Arc;

use axum::extract::{Path as UrlPath, Query, Request, State};
use axum::http::{header, HeaderValue, StatusCode};
use axum::middleware::Next;
use axum::response::{Html, IntoResponse, Response};
use axum::routing::get;
use axum::{Json, Router};
use serde::Deserialize;
use tokio_util::sync::CancellationToken;

use crate::config::Config;
pub use data::{Queue, QueueSource, QueuedJob, RunningJob};

/// What the handlers share.
pub struct Web {
    /// The config the daemon runs.
    pub cfg: Config,
    /// The daemon's queue.
    pub queue: QueueSource,
}

type Shared = Arc<Web>;

/// The router for `web` (without binding: the tests serve it on a port of their own).
pub fn router(web: Web) -> Router {
    let token = web.cfg.web.token.clone();
    let shared = Arc::new(web);
    Router::new()
        .route("/", get(dashboard))
        .route("/api/status", get(api_status))
        .route("/api/runs", get(api_runs))
        .route("/api/runs/{campaign}/{run}", get(api_run))
        .route("/runs", get(runs_page))
        .route("/runs/{campaign}/{run}", get(run_page))
        .route("/runs/{campaign}/{run}/files/{*path}", get(file))
        .route("/metrics", get(metrics))
        .fallback(|| async { not_found() })
        .layer(axum::middleware::from_fn(
            move |req: Request, next: Next| {
                let token = token.clone();
                async move { authorise(token.as_deref(), req, next).await }
            },
        ))
        .with_state(shared)
}

/// Serves the page on `cfg.web` until `stop` is cancelled. Returns the bound address once
/// listening (an error if the address cannot be bound: the daemon logs it and runs on).
pub async fn serve(
    cfg: Config,
    queue: QueueSource,
    stop: CancellationToken,
) -> std::io::Result<(std::net::SocketAddr, tokio::task::JoinHandle<()>)> {
    let addr = cfg
        .web
        .addr
        .ok_or_else(|| std::io::Error::other("web.listen not checked"))?;
    let listener = tokio::net::TcpListener::bind(addr).await?;
    let bound = listener.local_addr()?;
    let app = router(Web { cfg, queue });
    let task = tokio::spawn(async move {
        let served = axum::serve(listener, app)
            .with_graceful_shutdown(async move { stop.cancelled().await })
            .await;
        if let Err(e) = served {
            tracing::error!("web page stopped: {e}");
        }
    });
    Ok((bound, task))
}

async fn authorise(token: Option<&str>, req: Request, next: Next) -> Response {
    let Some(token) = token else {
        return next.run(req).await;
    };
    let bearer = req
        .headers()
        .get(header::AUTHORIZATION)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.strip_prefix("Bearer "))
        == Some(token);
    let cookie = req
        .headers()
        .get(header::COOKIE)
        .and_then(|v| v.to_str().ok())
        .is_some_and(|c| {
            c.split(';')
                .any(|kv| kv.trim().strip_prefix("gonio_token=") == Some(token))
        });
    let query = req.uri().query().is_some_and(|q| {
        q.split('&')
            .any(|kv| kv.strip_prefix("token=") == Some(token))
    });
    if !(bearer || cookie || query) {
        return (StatusCode::UNAUTHORIZED, "a token is required\n").into_response();
    }
    let mut resp = next.run(req).await;
    if query && !cookie {
        if let Ok(v) = HeaderValue::from_str(&format!(
            "gonio_token={token}; HttpOnly; SameSite=Strict; Path=/"
        )) {
            resp.headers_mut().insert(header::SET_COOKIE, v);
        }
    }
    resp
}

fn not_found() -> Response {
    (StatusCode::NOT_FOUND, "not found\n").into_response()
}

fn internal(e: String) -> Response {
    tracing::warn!("web: {e}");
    (StatusCode::INTERNAL_SERVER_ERROR, format!("{e}\n")).into_response()
}

/// Runs `f` on the blocking pool.
async fn blocking<T: Send + 'static>(
    f: impl FnOnce() -> T + Send + 'static,
) -> Result<T, Response> {
    tokio::task::spawn_blocking(f)
        .await
        .map_err(|e| internal(format!("handler failed: {e}")))
}

async fn dashboard() -> Html<String> {
    Html(pages::dashboard())
}

async fn api_status(State(w): State<Shared>) -> Response {
    match blocking(move || data::status(&w.cfg, &(w.queue)())).await {
        Ok(s) => Json(s).into_response(),
        Err(r) => r,
    }
}

/// `?sample=&campaign=&state=&since=` (`since`: a date or a timestamp).
#[derive(Deserialize, Default)]
struct RunsQuery {
    sample: Option<String>,
    campaign: Option<String>,
    state: Option<String>,
    since: Option<String>,
}

fn filter_of(q: RunsQuery) -> Result<crate::archive::query::Filter, Response> {
    let nonempty = |s: Option<String>| s.filter(|s| !s.trim().is_empty());
    let since = nonempty(q.since)
        .map(|s| crate::archive::query::parse_since(&s))
        .transpose()
        .map_err(|e| (StatusCode::BAD_REQUEST, format!("{e}\n")).into_response())?;
    Ok(crate::archive::query::Filter {
        sample: nonempty(q.sample),
        campaign: nonempty(q.campaign),
        state: nonempty(q.state),
        since,
    })
}

fn list(
    cfg: &Config,
    f: &crate::archive::query::Filter,
) -> Result<Vec<crate::archive::RunEntry>, Response> {
    data::list(cfg, f).map_err(internal)
}

async fn api_runs(State(w): State<Shared>, Query(q): Query<RunsQuery>) -> Response {
    let f = match filter_of(q) {
        Ok(f) => f,
        Err(r) => return r,
    };
    match blocking(move || list(&w.cfg, &f)).await {
        Ok(Ok(v)) => Json(v).into_response(),
        Ok(Err(r)) | Err(r) => r,
    }
}

async fn runs_page(State(w): State<Shared>, Query(q): Query<RunsQuery>) -> Response {
    let f = match filter_of(q) {
        Ok(f) => f,
        Err(r) => return r,
    };
    match blocking(move || list(&w.cfg, &f).map(|v| pages::runs(&v, &f))).await {
        Ok(Ok(html)) => Html(html).into_response(),
        Ok(Err(r)) | Err(r) => r,
    }
}

fn entry(cfg: &Config, campaign: &str, run: &str) -> Result<crate::archive::RunEntry, Response> {
    match data::find(cfg, campaign, run) {
        Ok(Some(e)) => Ok(e),
        Ok(None) => Err(not_found()),
        Err(e) => Err(internal(e)),
    }
}

async fn api_run(State(w): State<Shared>, UrlPath((c, r)): UrlPath<(String, String)>) -> Response {
    match blocking(move || entry(&w.cfg, &c, &r)).await {
        Ok(Ok(e)) => Json(e).into_response(),
        Ok(Err(r)) | Err(r) => r,
    }
}

async fn run_page(State(w): State<Shared>, UrlPath((c, r)): UrlPath<(String, String)>) -> Response {
    let made = blocking(move || {
        let e = entry(&w.cfg, &c, &r)?;
        let rt = crate::archive::query::read_rtable(&e.dir.join(crate::rundir::files::RTABLE))
            .ok()
            .map(|t| crate::road::RTable {
                beta: t.beta,
                tan_gamma: t.tan_gamma,
                r: t.r,
            });
        Ok::<_, Response>(pages::run(&e, rt.as_ref()))
    })
    .await;
    match made {
        Ok(Ok(html)) => Html(html).into_response(),
        Ok(Err(r)) | Err(r) => r,
    }
}

/// The content type of a run's file, by its extension.
fn content_type(path: &str) -> &'static str {
    match path.rsplit('.').next() {
        Some("png") => "image/png",
        Some("html") => "text/html; charset=utf-8",
        Some("json") => "application/json",
        Some("xml") => "application/xml",
        Some("md") => "text/markdown; charset=utf-8",
        Some("txt" | "tsv" | "bsdf" | "rtb") => "text/plain; charset=utf-8",
        _ => "application/octet-stream",
    }
}

async fn file(
    State(w): State<Shared>,
    UrlPath((c, r, path)): UrlPath<(String, String, String)>,
) -> Response {
    let read = blocking(move || {
        let e = entry(&w.cfg, &c, &r)?;
        if !e.outputs.contains(&path) {
            return Err(not_found());
        }
        let dir = std::fs::canonicalize(&e.dir).map_err(|_| not_found())?;
        let full = std::fs::canonicalize(dir.join(&path)).map_err(|_| not_found())?;
        if !full.starts_with(&dir) {
            return Err(not_found());
        }
        let bytes = std::fs::read(&full).map_err(|_| not_found())?;
        Ok((content_type(&path), bytes))
    })
    .await;
    match read {
        Ok(Ok((ct, bytes))) => ([(header::CONTENT_TYPE, ct)], bytes).into_response(),
        Ok(Err(r)) | Err(r) => r,
    }
}

async fn metrics(State(w): State<Shared>) -> Response {
    match blocking(move || data::metrics(&w.cfg, &(w.queue)())).await {
        Ok(Ok(text)) => (
            [(
                header::CONTENT_TYPE,
                "text/plain; version=0.0.4; charset=utf-8",
            )],
            text,
        )
            .into_response(),
        Ok(Err(e)) => internal(e),
        Err(r) => r,
    }
}
