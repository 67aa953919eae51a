//! The layers around every handler: request ids, the per-request span and
//! log line, metrics by route and status, the timeout and the concurrency
//! limit.

use super::error::{ApiError, ErrorKind};
use super::metrics::UNMATCHED;
use super::state::AppState;
use axum::extract::{MatchedPath, Request, State};
use axum::middleware::Next;
use axum::response::{IntoResponse, Response};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// Most bytes of a refused body read and thrown away before its connection
/// is closed (a lingering close, as nginx's): a client that writes its whole
/// body before it reads (Python's urllib) then reads the 413 instead of
/// meeting a reset connection.
const LINGER_BYTES: usize = 64 << 20;
/// Longest a refused body is read for.
const LINGER_TIME: Duration = Duration::from_secs(5);

/// Answers 413 at once, before any of the body is read, when the declared
/// `Content-Length` is above the route's body limit; the body is then read
/// and discarded, up to a bound, while the answer goes out.
pub async fn refuse_declared_oversize(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Response {
    let limit = state.config().body_limit_for(req.uri().path());
    let declared = req
        .headers()
        .get(axum::http::header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok());
    match declared {
        Some(n) if n > limit as u64 => {
            let body = req.into_body();
            tokio::spawn(discard(body));
            ApiError::PayloadTooLarge(limit).into_response()
        }
        _ => next.run(req).await,
    }
}

/// Reads and drops a body, up to [`LINGER_BYTES`] or [`LINGER_TIME`].
async fn discard(body: axum::body::Body) {
    use http_body_util::BodyExt;
    let mut body = body;
    let mut read = 0usize;
    let _ = tokio::time::timeout(LINGER_TIME, async {
        while let Some(Ok(frame)) = body.frame().await {
            read += frame.data_ref().map_or(0, |d| d.len());
            if read > LINGER_BYTES {
                break;
            }
        }
    })
    .await;
}

/// Answers 503 when the request takes longer than the configured timeout.
pub async fn timeout(State(state): State<AppState>, req: Request, next: Next) -> Response {
    match tokio::time::timeout(state.config().request_timeout, next.run(req)).await {
        Ok(resp) => resp,
        Err(_) => ApiError::Timeout.into_response(),
    }
}

/// Routes that are never refused for load: probes and documents, which a
/// loaded service must still answer.
fn bypasses_limit(path: &str) -> bool {
    matches!(path, "/healthz" | "/readyz" | "/metrics" | "/openapi.json")
}

/// Refuses a request at once (503, `Retry-After`) when
/// [`Config::max_concurrent_requests`] are in flight, rather than queueing
/// it: a client learns at once that it should back off.
pub async fn limit_concurrency(
    State(state): State<AppState>,
    req: Request,
    next: Next,
) -> Response {
    if bypasses_limit(req.uri().path()) {
        return next.run(req).await;
    }
    match Arc::clone(state.in_flight()).try_acquire_owned() {
        Ok(permit) => {
            let resp = next.run(req).await;
            drop(permit);
            resp
        }
        Err(_) => ApiError::Overloaded.into_response(),
    }
}

/// Target of the per-request span and log line: `RUST_LOG=info,fechner::request=warn`
/// keeps the other logs and drops these.
pub const REQUEST_LOG_TARGET: &str = "fechner::request";

/// The span of one request: its id (`x-request-id`, set by the outer layer
/// before this one runs), method and route; status and latency are recorded
/// when the response is ready.
pub fn request_span(req: &Request) -> tracing::Span {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or(UNMATCHED, MatchedPath::as_str);
    let request_id = req
        .headers()
        .get("x-request-id")
        .and_then(|v| v.to_str().ok())
        .unwrap_or("");
    tracing::info_span!(
        target: REQUEST_LOG_TARGET,
        "request",
        request_id,
        method = %req.method(),
        route,
        status = tracing::field::Empty,
        latency_ms = tracing::field::Empty,
    )
}

/// Records status and latency on the request's span, then logs one line
/// inside it (the span's fields carry the request id, route, status, latency).
pub fn log_response(resp: &Response, latency: Duration, span: &tracing::Span) {
    span.record("status", resp.status().as_u16());
    span.record("latency_ms", latency.as_secs_f64() * 1e3);
    tracing::info!(target: REQUEST_LOG_TARGET, "answered");
}

/// The route a response came from, copied out of the request by a route layer.
#[derive(Debug, Clone)]
pub struct RouteLabel(pub MatchedPath);

/// Route layer: tags the response with its route.
pub async fn tag_route(req: Request, next: Next) -> Response {
    let route = req.extensions().get::<MatchedPath>().cloned();
    let mut resp = next.run(req).await;
    if let Some(r) = route {
        resp.extensions_mut().insert(RouteLabel(r));
    }
    resp
}

/// Outer layer: times every request and counts it by route and status.
pub async fn track(State(state): State<AppState>, req: Request, next: Next) -> Response {
    let start = Instant::now();
    let resp = next.run(req).await;
    let seconds = start.elapsed().as_secs_f64();
    let route = resp
        .extensions()
        .get::<RouteLabel>()
        .map_or(UNMATCHED, |r| r.0.as_str());
    let error = resp.extensions().get::<ErrorKind>().map(|e| e.0);
    state
        .metrics()
        .record(route, resp.status().as_u16(), seconds, error);
    resp
}
