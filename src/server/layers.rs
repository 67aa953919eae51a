//! The request pipeline: one layer around every route and the fallback, in
//! place of a stack of middleware, each of which would box its service and
//! its future and read the request again.
//!
//! For every request, in one future: the request id (`x-request-id`, the
//! client's or a new one), a declared body above the route's limit (413 at
//! once, the body then read and discarded up to a bound), the concurrency
//! limit (503 and `Retry-After` at once when
//! [`Config::max_concurrent_requests`] are in flight; probes and documents
//! bypass it), the timeout (503; the handler's future is dropped, which
//! stops its work: see `cancel`), then on
//! the way out the id on the response, the counters and histogram by route
//! and status ([`RouteTable`]) and the request's log line ([`request_log`]).
//!
//! [`Config::max_concurrent_requests`]: super::Config::max_concurrent_requests
//! [`RouteTable`]: super::route_stats::RouteTable

use super::error::{ApiError, ErrorKind};
use super::metrics::UNMATCHED;
use super::request_log;
use super::state::AppState;
use axum::extract::{MatchedPath, Request};
use axum::http::{HeaderName, HeaderValue, Method};
use axum::response::{IntoResponse, Response};
use std::convert::Infallible;
use std::future::Future;
use std::hash::{BuildHasher, Hasher};
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::OnceLock;
use std::task::{Context, Poll};
use std::time::Instant;
use tower::{Layer, Service};

/// The request id header.
pub static X_REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// A new request id: 16 hex digits drawn once per process from its randomly
/// keyed hasher, then 16 of a counter. Unique within the process and, by the
/// random half, across restarts and replicas; made without a system call.
pub fn new_request_id() -> HeaderValue {
    static PREFIX: OnceLock<[u8; 16]> = OnceLock::new();
    static NEXT: AtomicU64 = AtomicU64::new(0);
    let prefix = PREFIX.get_or_init(|| {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u64(u64::from(std::process::id()));
        hex16(h.finish())
    });
    let mut id = [0u8; 32];
    id[..16].copy_from_slice(prefix);
    id[16..].copy_from_slice(&hex16(NEXT.fetch_add(1, Ordering::Relaxed)));
    // Hex digits are always a valid header value.
    HeaderValue::from_bytes(&id).unwrap_or_else(|_| HeaderValue::from_static("0"))
}

fn hex16(n: u64) -> [u8; 16] {
    const DIGITS: &[u8; 16] = b"0123456789abcdef";
    let mut out = [0u8; 16];
    for (i, d) in out.iter_mut().enumerate() {
        *d = DIGITS[((n >> (60 - 4 * i)) & 0xf) as usize];
    }
    out
}

/// Most bytes of a refused body read and thrown away before its connection
/// is closed (a lingering close, as nginx's): a client that writes its whole
/// body before it reads (Python's urllib) then reads the 413 instead of
/// meeting a reset connection.
const LINGER_BYTES: usize = 64 << 20;
/// Longest a refused body is read for.
const LINGER_TIME: std::time::Duration = std::time::Duration::from_secs(5);

/// Whether `req` declares a `Content-Length` above `limit`.
fn declares_more_than(req: &Request, limit: usize) -> bool {
    req.headers()
        .get(axum::http::header::CONTENT_LENGTH)
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok())
        .is_some_and(|n| n > limit as u64)
}

/// Reads and drops a refused body, up to [`LINGER_BYTES`] or [`LINGER_TIME`].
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

/// The `Access-Control-Allow-Origin` a request from `origin` gets, if the
/// service lets pages from there call it.
fn allowed_origin(origins: &[String], origin: Option<&HeaderValue>) -> Option<HeaderValue> {
    if origins.is_empty() {
        return None;
    }
    let origin = origin?.to_str().ok()?;
    if origins.iter().any(|o| o == "*") {
        return Some(HeaderValue::from_static("*"));
    }
    origins
        .iter()
        .any(|o| o.eq_ignore_ascii_case(origin))
        .then(|| HeaderValue::from_str(origin).ok())
        .flatten()
}

/// The answer to a CORS preflight (`OPTIONS` with
/// `Access-Control-Request-Method`) from an allowed origin: 204 with what
/// the API takes.
fn preflight(allow: HeaderValue) -> Response {
    use axum::http::header;
    let mut resp = axum::http::StatusCode::NO_CONTENT.into_response();
    let h = resp.headers_mut();
    h.insert(header::ACCESS_CONTROL_ALLOW_ORIGIN, allow);
    h.insert(
        header::ACCESS_CONTROL_ALLOW_METHODS,
        HeaderValue::from_static("GET, POST, DELETE, OPTIONS"),
    );
    h.insert(
        header::ACCESS_CONTROL_ALLOW_HEADERS,
        HeaderValue::from_static("content-type, authorization, x-request-id"),
    );
    h.insert(
        header::ACCESS_CONTROL_MAX_AGE,
        HeaderValue::from_static("600"),
    );
    h.insert(header::VARY, HeaderValue::from_static("origin"));
    resp
}

/// Routes that are never refused for load: probes and documents, which a
/// loaded service must still answer.
fn bypasses_limit(route: &str) -> bool {
    matches!(route, "/healthz" | "/readyz" | "/metrics" | "/openapi.json")
}

/// The layer: [`Router::layer`](axum::Router::layer) it once, after the
/// routes and fallbacks.
#[derive(Debug, Clone)]
pub struct Pipeline {
    state: AppState,
    unmatched: usize,
}

impl Pipeline {
    /// The pipeline of `state`'s settings and counters.
    pub fn new(state: &AppState) -> Pipeline {
        let unmatched = state.metrics().routes().index(UNMATCHED);
        Pipeline {
            state: state.clone(),
            unmatched,
        }
    }
}

impl<S> Layer<S> for Pipeline {
    type Service = PipelineService<S>;

    fn layer(&self, inner: S) -> Self::Service {
        PipelineService {
            inner,
            state: self.state.clone(),
            unmatched: self.unmatched,
        }
    }
}

/// [`Pipeline`] around one route.
#[derive(Debug, Clone)]
pub struct PipelineService<S> {
    inner: S,
    state: AppState,
    unmatched: usize,
}

impl<S> Service<Request> for PipelineService<S>
where
    S: Service<Request, Response = Response, Error = Infallible> + Send + 'static,
    S::Future: Send + 'static,
{
    type Response = Response;
    type Error = Infallible;
    type Future = Pin<Box<dyn Future<Output = Result<Response, Infallible>> + Send>>;

    fn poll_ready(&mut self, cx: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        self.inner.poll_ready(cx)
    }

    fn call(&mut self, req: Request) -> Self::Future {
        let start = Instant::now();
        let (route, limited) = match req.extensions().get::<MatchedPath>() {
            Some(p) => (
                self.state.metrics().routes().index(p.as_str()),
                !bypasses_limit(p.as_str()),
            ),
            None => (self.unmatched, false),
        };
        let id = req.headers().get(&X_REQUEST_ID).cloned();
        let method = req.method().clone();
        let state = self.state.clone();
        let limit = state.config().body_limit_for(req.uri().path());
        let cors = allowed_origin(
            &state.config().cors_origins,
            req.headers().get(axum::http::header::ORIGIN),
        );
        let is_preflight = cors.is_some()
            && method == Method::OPTIONS
            && req
                .headers()
                .contains_key(axum::http::header::ACCESS_CONTROL_REQUEST_METHOD);
        let inner = if is_preflight {
            None
        } else if declares_more_than(&req, limit) {
            tokio::spawn(discard(req.into_body()));
            None
        } else {
            Some(self.inner.call(req))
        };
        Box::pin(async move {
            let permit = limited.then(|| state.permits().try_acquire());
            let mut resp = match (inner, &permit) {
                (None, _) if is_preflight => match cors.clone() {
                    Some(allow) => preflight(allow),
                    None => ApiError::MethodNotAllowed("OPTIONS".into()).into_response(),
                },
                (None, _) => ApiError::PayloadTooLarge(limit).into_response(),
                (_, Some(None)) => ApiError::Overloaded.into_response(),
                (Some(inner), _) => {
                    let deadline =
                        tokio::time::Instant::from_std(start) + state.config().request_timeout;
                    match within(deadline, inner).await {
                        Some(Ok(resp)) => resp,
                        Some(Err(never)) => match never {},
                        None => ApiError::Timeout.into_response(),
                    }
                }
            };
            drop(permit);
            let id = match id {
                Some(id) => id,
                None => new_request_id(),
            };
            // One lookup: a handler's own id, if it set one, stays.
            resp.headers_mut()
                .entry(&X_REQUEST_ID)
                .or_insert_with(|| id.clone());
            if let Some(allow) = cors {
                let h = resp.headers_mut();
                h.insert(axum::http::header::ACCESS_CONTROL_ALLOW_ORIGIN, allow);
                h.insert(
                    axum::http::header::ACCESS_CONTROL_EXPOSE_HEADERS,
                    HeaderValue::from_static("x-request-id, retry-after"),
                );
                h.append(axum::http::header::VARY, HeaderValue::from_static("origin"));
            }
            finish(&state, &resp, start, route, &method, &id);
            Ok(resp)
        })
    }
}

/// `work`'s output, or `None` once `deadline` has passed (the future is
/// then dropped, which stops its work). Polled once before any timer is
/// made: most requests are answered on their first poll, and they need no
/// entry in the runtime's timer wheel (an insertion and a removal under its
/// lock, and a clock read, on every request). The deadline is the same
/// either way: it was fixed when the request arrived.
async fn within<F: Future>(deadline: tokio::time::Instant, work: F) -> Option<F::Output> {
    let mut work = std::pin::pin!(work);
    let first = std::future::poll_fn(|cx| Poll::Ready(work.as_mut().poll(cx))).await;
    match first {
        Poll::Ready(out) => Some(out),
        Poll::Pending => tokio::time::timeout_at(deadline, work).await.ok(),
    }
}

/// Counts the response and logs its line.
fn finish(
    state: &AppState,
    resp: &Response,
    start: Instant,
    route: usize,
    method: &Method,
    id: &HeaderValue,
) {
    let elapsed = start.elapsed();
    let status = resp.status().as_u16();
    let error = resp.extensions().get::<ErrorKind>().map(|e| e.0);
    let metrics = state.metrics();
    metrics.record(
        route,
        status,
        u64::try_from(elapsed.as_nanos()).unwrap_or(u64::MAX),
        error,
    );
    request_log::answered(
        id.to_str().unwrap_or(""),
        method.as_str(),
        metrics.routes().name(route),
        status,
        elapsed,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ids are 32 hex digits, one process prefix, a counter after it.
    #[test]
    fn request_ids_share_a_prefix_and_differ() {
        let a = new_request_id();
        let b = new_request_id();
        let (a, b) = (a.to_str().unwrap_or(""), b.to_str().unwrap_or(""));
        assert_eq!(a.len(), 32);
        assert!(a.bytes().all(|c| c.is_ascii_hexdigit()));
        assert_eq!(a[..16], b[..16]);
        assert_ne!(a, b);
    }
}
