//! The request pipeline: one service around every route's handlers, in
//! place of a stack of middleware around a router, each of which would box
//! its service and its future and read the request again. Its future is a
//! plain struct around the handler's. The path is matched once (see
//! [`App::new`] and [`super::route`]): that match gives both the route the
//! request is counted under and the handler that answers it.
//!
//! For every request, in one future: the request id (`x-request-id`, the
//! client's or a new one), a declared body above the route's limit (413 at
//! once, the body then read and discarded up to a bound), the route (404
//! for a path of none, 405 with `Allow` for a method it does not answer),
//! the concurrency limit (503 and `Retry-After` at once when
//! [`Config::max_concurrent_requests`] are in flight; probes and documents
//! bypass it), the timeout (503; the handler's future is dropped, which
//! stops its work: see `cancel`), then on
//! the way out the id on the response, the counters and histogram by route
//! and status ([`RouteTable`]) and the request's log line ([`request_log`]).
//!
//! [`Config::max_concurrent_requests`]: super::Config::max_concurrent_requests
//! [`RouteTable`]: super::route_stats::RouteTable

use super::error::{ApiError, ErrorKind};
use super::extract::Routed;
use super::metrics::UNMATCHED;
use super::request_log::{self, Logged};
use super::route::{HandlerFuture, Methods, Route};
use super::state::AppState;
use axum::extract::Request;
use axum::http::{HeaderMap, HeaderName, HeaderValue, Method};
use axum::response::{IntoResponse, Response};
use std::convert::Infallible;
use std::future::Future;
use std::hash::{BuildHasher, Hasher};
use std::pin::Pin;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, OnceLock};
use std::task::{Context, Poll};
use std::time::Instant;
use tower::Service;

/// The request id header.
pub static X_REQUEST_ID: HeaderName = HeaderName::from_static("x-request-id");

/// A new request id, its digits also left in `id`: 16 hex digits drawn once
/// per process from its randomly keyed hasher, then 16 of a counter. Unique
/// within the process and, by the random half, across restarts and
/// replicas; made without a system call. Each thread takes the counter's
/// values in blocks of [`ID_BLOCK`]: one shared atomic per block, not per id.
fn fresh_id(id: &mut [u8; 32]) -> HeaderValue {
    static PREFIX: OnceLock<[u8; 16]> = OnceLock::new();
    static NEXT: AtomicU64 = AtomicU64::new(0);
    thread_local! {
        /// The next id of this thread's block, and the block's end.
        static BLOCK: std::cell::Cell<(u64, u64)> = const { std::cell::Cell::new((0, 0)) };
    }
    let prefix = PREFIX.get_or_init(|| {
        let mut h = std::collections::hash_map::RandomState::new().build_hasher();
        h.write_u64(u64::from(std::process::id()));
        hex16(h.finish())
    });
    id[..16].copy_from_slice(prefix);
    let (mut next, mut end) = BLOCK.get();
    if next == end {
        next = NEXT.fetch_add(ID_BLOCK, Ordering::Relaxed);
        end = next.saturating_add(ID_BLOCK);
    }
    BLOCK.set((next + 1, end));
    id[16..].copy_from_slice(&hex16(next));
    // Hex digits are always a valid header value.
    HeaderValue::from_bytes(id).unwrap_or_else(|_| HeaderValue::from_static("0"))
}

/// Request ids a thread takes at once (see [`fresh_id`]).
const ID_BLOCK: u64 = 256;

/// `n` in 16 hex digits, a byte (two digits) at a time.
fn hex16(n: u64) -> [u8; 16] {
    const PAIRS: [[u8; 2]; 256] = {
        const DIGITS: &[u8; 16] = b"0123456789abcdef";
        let mut t = [[0u8; 2]; 256];
        let mut i = 0;
        while i < 256 {
            t[i] = [DIGITS[i >> 4], DIGITS[i & 0xf]];
            i += 1;
        }
        t
    };
    let mut out = [0u8; 16];
    for (pair, byte) in out.chunks_exact_mut(2).zip(n.to_be_bytes()) {
        pair.copy_from_slice(&PAIRS[usize::from(byte)]);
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

/// Whether a `Content-Length` of `length` declares more than `limit`.
fn declares_more_than(length: Option<&HeaderValue>, limit: usize) -> bool {
    length
        .and_then(|v| v.to_str().ok())
        .and_then(|v| v.trim().parse::<u64>().ok())
        .is_some_and(|n| n > limit as u64)
}

/// The request headers the pipeline reads (each the first value of its name).
#[derive(Debug, Default)]
struct Heads<'a> {
    id: Option<&'a HeaderValue>,
    length: Option<&'a HeaderValue>,
    origin: Option<&'a HeaderValue>,
    preflight: bool,
}

/// Most headers read in one pass over them; past it, each is looked up.
const SCANNED_HEADERS: usize = 12;

impl<'a> Heads<'a> {
    /// Found in one pass over a request's few headers, in place of a hashed
    /// lookup of each name (a hash of `x-request-id` costs more than the
    /// pass over the handful of headers of most requests).
    fn of(headers: &'a HeaderMap) -> Heads<'a> {
        use axum::http::header::{ACCESS_CONTROL_REQUEST_METHOD, CONTENT_LENGTH, ORIGIN};
        if headers.len() > SCANNED_HEADERS {
            return Heads {
                id: headers.get(&X_REQUEST_ID),
                length: headers.get(CONTENT_LENGTH),
                origin: headers.get(ORIGIN),
                preflight: headers.contains_key(ACCESS_CONTROL_REQUEST_METHOD),
            };
        }
        let mut h = Heads::default();
        for (name, value) in headers {
            if *name == CONTENT_LENGTH {
                h.length.get_or_insert(value);
            } else if *name == X_REQUEST_ID {
                h.id.get_or_insert(value);
            } else if *name == ORIGIN {
                h.origin.get_or_insert(value);
            } else if *name == ACCESS_CONTROL_REQUEST_METHOD {
                h.preflight = true;
            }
        }
        h
    }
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

/// A route as the pipeline counts and calls it.
#[derive(Debug, Clone, Copy)]
struct RouteInfo {
    /// Its index in the metrics' route table.
    index: usize,
    /// Whether the concurrency limit applies to it.
    limited: bool,
    /// Whether its name needs no escaping in the log line.
    plain: bool,
    /// Its handlers (none for a path no route matches).
    methods: Methods,
}

/// A path as matched: its route, and where the route's parameter lies in it.
#[derive(Debug, Clone, Copy)]
struct Matched {
    info: RouteInfo,
    param: Option<(usize, usize)>,
}

/// Paths a thread matched last, with their routes (see [`App::route_of`]).
const CACHED_PATHS: usize = 4;

/// Longest path kept in that cache.
const CACHED_PATH_BYTES: usize = 48;

#[derive(Debug, Clone, Copy)]
struct CachedPath {
    /// The [`Shared::id`] of the app that matched it.
    app: u64,
    len: usize,
    path: [u8; CACHED_PATH_BYTES],
    matched: Matched,
}

/// What every request's pipeline reads: the state, and the routes in their
/// matcher (`matchit`, the one axum's router uses).
#[derive(Debug)]
struct Shared {
    state: AppState,
    routes: matchit::Router<RouteInfo>,
    unmatched: RouteInfo,
    /// This app's number in the process, for the cache of matched paths.
    id: u64,
}

/// The service: the pipeline around every route's handlers (see the
/// module's documentation). Cheap to clone: a reference count.
#[derive(Clone)]
pub struct App {
    shared: Arc<Shared>,
}

impl std::fmt::Debug for App {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("App").finish_non_exhaustive()
    }
}

impl App {
    /// `routes` in the pipeline of `state`'s settings and counters. A
    /// template that conflicts with an earlier one (a programming error:
    /// the service's templates do not) is left out, its paths answered 404.
    pub fn new(routes: &[Route], state: AppState) -> App {
        static APPS: AtomicU64 = AtomicU64::new(0);
        let table = state.metrics().routes();
        // Plain: the name the table logs under the index, checked once.
        let info = |name: &str, limited: bool, methods: Methods| {
            let index = table.index(name);
            RouteInfo {
                index,
                limited,
                plain: request_log::plain(table.name(index)),
                methods,
            }
        };
        let unmatched = info(UNMATCHED, false, Methods::default());
        let mut matcher = matchit::Router::new();
        for route in routes {
            let template = route.template;
            let info = info(template, !bypasses_limit(template), route.methods);
            let _ = matcher.insert(template, info);
        }
        App {
            shared: Arc::new(Shared {
                state,
                routes: matcher,
                unmatched,
                id: APPS.fetch_add(1, Ordering::Relaxed),
            }),
        }
    }

    /// The route of `path`, and where its parameter lies in it. The last
    /// few paths a thread matched are kept with their matches: most
    /// requests go to a few paths, and comparing a path costs less than
    /// matching it again (a route with a parameter costs a few hundred
    /// instructions to match).
    fn route_of(&self, path: &str) -> Matched {
        thread_local! {
            static PATHS: std::cell::RefCell<([Option<CachedPath>; CACHED_PATHS], usize)> =
                const { std::cell::RefCell::new(([None; CACHED_PATHS], 0)) };
        }
        let shared = &*self.shared;
        let bytes = path.as_bytes();
        let cacheable = bytes.len() <= CACHED_PATH_BYTES;
        if cacheable {
            let hit = PATHS.with_borrow(|(paths, _)| {
                paths.iter().flatten().find_map(|c| {
                    (c.app == shared.id && c.path.get(..c.len) == Some(bytes)).then_some(c.matched)
                })
            });
            if let Some(matched) = hit {
                return matched;
            }
        }
        let matched = match shared.routes.at(path) {
            Ok(m) => Matched {
                info: *m.value,
                // The place of the one parameter (the service's templates
                // have at most one), found from where its text lies.
                param: m.params.iter().next().and_then(|(_, value)| {
                    let start = (value.as_ptr() as usize).checked_sub(path.as_ptr() as usize)?;
                    let end = start + value.len();
                    (path.get(start..end) == Some(value)).then_some((start, end))
                }),
            },
            Err(_) => Matched {
                info: shared.unmatched,
                param: None,
            },
        };
        if cacheable {
            PATHS.with_borrow_mut(|(paths, next)| {
                let mut entry = CachedPath {
                    app: shared.id,
                    len: bytes.len(),
                    path: [0; CACHED_PATH_BYTES],
                    matched,
                };
                entry.path[..bytes.len()].copy_from_slice(bytes);
                paths[*next % CACHED_PATHS] = Some(entry);
                *next = (*next + 1) % CACHED_PATHS;
            });
        }
        matched
    }
}

impl Service<Request> for App {
    type Response = Response;
    type Error = Infallible;
    type Future = Answer;

    fn poll_ready(&mut self, _: &mut Context<'_>) -> Poll<Result<(), Infallible>> {
        Poll::Ready(Ok(()))
    }

    fn call(&mut self, req: Request) -> Answer {
        let start = Instant::now();
        let Matched { info: route, param } = self.route_of(req.uri().path());
        let shared = &self.shared;
        let config = shared.state.config();
        let heads = Heads::of(req.headers());
        let id = heads.id.cloned();
        let method = req.method().clone();
        let cors = if config.cors_origins.is_empty() {
            None
        } else {
            allowed_origin(&config.cors_origins, heads.origin)
        };
        let (preflight_asked, too_large) = (
            heads.preflight,
            declares_more_than(heads.length, config.body_limit_for(req.uri().path())),
        );
        let mut ctx = Ctx {
            shared: Arc::clone(shared),
            start,
            route,
            method,
            id,
            cors,
            permit: false,
        };
        let stage = if ctx.cors.is_some() && ctx.method == Method::OPTIONS && preflight_asked {
            Stage::Now(ctx.cors.clone().map(preflight))
        } else if too_large {
            let limit = config.body_limit_for(req.uri().path());
            tokio::spawn(discard(req.into_body()));
            Stage::Now(Some(ApiError::PayloadTooLarge(limit).into_response()))
        } else if let Some(endpoint) = route.methods.of(&ctx.method) {
            if route.limited && !shared.state.permits().take() {
                Stage::Now(Some(ApiError::Overloaded.into_response()))
            } else {
                ctx.permit = route.limited;
                let state = Routed {
                    app: shared.state.clone(),
                    param,
                };
                Stage::Running {
                    work: endpoint(req, state),
                    timer: None,
                }
            }
        } else if route.index == shared.unmatched.index {
            Stage::Now(Some(
                ApiError::NoRoute(req.uri().path().to_string()).into_response(),
            ))
        } else {
            let mut resp = ApiError::MethodNotAllowed(ctx.method.to_string()).into_response();
            resp.headers_mut().insert(
                axum::http::header::ALLOW,
                HeaderValue::from_static(route.methods.allow()),
            );
            Stage::Now(Some(resp))
        };
        Answer {
            stage,
            ctx: Some(ctx),
        }
    }
}

/// The answer to a `HEAD`: the `GET` handler's, its body dropped and its
/// length kept in `Content-Length`.
fn head_only(resp: &mut Response) {
    use axum::body::HttpBody as _;
    use axum::http::header::CONTENT_LENGTH;
    if !resp.headers().contains_key(CONTENT_LENGTH) {
        if let Some(length) = resp.body().size_hint().exact() {
            resp.headers_mut()
                .insert(CONTENT_LENGTH, HeaderValue::from(length));
        }
    }
    *resp.body_mut() = axum::body::Body::empty();
}

/// The response future of [`App`]: the handler's future, its timeout, and
/// on the way out [`Ctx::finish`]. A plain struct around the handler's
/// future, not another boxed `async` block.
pub struct Answer {
    stage: Stage,
    /// `None` once answered.
    ctx: Option<Ctx>,
}

enum Stage {
    /// Answered without a handler (a preflight, a refused body or load, no
    /// route or no handler of the method).
    Now(Option<Response>),
    /// The handler's future, and the timer of its deadline once it has had
    /// to wait.
    Running {
        work: HandlerFuture,
        timer: Option<Pin<Box<tokio::time::Sleep>>>,
    },
}

/// One request as the pipeline keeps it while it is answered.
struct Ctx {
    shared: Arc<Shared>,
    start: Instant,
    route: RouteInfo,
    method: Method,
    /// The client's request id, if it sent one.
    id: Option<HeaderValue>,
    cors: Option<HeaderValue>,
    /// Whether this request holds one of the concurrency limit's permits.
    permit: bool,
}

impl Drop for Ctx {
    /// A request dropped unanswered (its client went away) returns its permit.
    fn drop(&mut self) {
        if self.permit {
            self.shared.state.permits().give_back();
        }
    }
}

impl Future for Answer {
    type Output = Result<Response, Infallible>;

    fn poll(mut self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Self::Output> {
        let this = &mut *self;
        let Some(ctx) = &this.ctx else {
            // Polled again after its answer: nothing more to give.
            return Poll::Pending;
        };
        let resp = match &mut this.stage {
            Stage::Now(resp) => resp
                .take()
                .unwrap_or_else(|| ApiError::MethodNotAllowed("OPTIONS".into()).into_response()),
            Stage::Running { work, timer } => match work.as_mut().poll(cx) {
                Poll::Ready(resp) => resp,
                // Most requests are answered on their first poll; only those
                // that wait make an entry in the runtime's timer wheel (an
                // insertion and a removal under its lock). The deadline is
                // the same either way: it was fixed when the request arrived.
                Poll::Pending => {
                    let timer = timer.get_or_insert_with(|| {
                        let deadline = tokio::time::Instant::from_std(ctx.start)
                            + ctx.shared.state.config().request_timeout;
                        Box::pin(tokio::time::sleep_until(deadline))
                    });
                    match timer.as_mut().poll(cx) {
                        Poll::Pending => return Poll::Pending,
                        Poll::Ready(()) => {
                            // Dropping the handler's future stops its work.
                            this.stage = Stage::Now(None);
                            ApiError::Timeout.into_response()
                        }
                    }
                }
            },
        };
        match this.ctx.take() {
            Some(ctx) => Poll::Ready(Ok(ctx.finish(resp))),
            None => Poll::Pending,
        }
    }
}

impl Ctx {
    /// The permit back, the id and CORS headers on `resp`, the counters and
    /// the log line.
    fn finish(mut self, mut resp: Response) -> Response {
        if std::mem::take(&mut self.permit) {
            self.shared.state.permits().give_back();
        }
        if self.method == Method::HEAD {
            head_only(&mut resp);
        }
        let status = resp.status().as_u16();
        let error = resp.extensions().get::<ErrorKind>().map(|e| e.0);
        let h = resp.headers_mut();
        if let Some(allow) = self.cors.take() {
            h.insert(axum::http::header::ACCESS_CONTROL_ALLOW_ORIGIN, allow);
            h.insert(
                axum::http::header::ACCESS_CONTROL_EXPOSE_HEADERS,
                HeaderValue::from_static("x-request-id, retry-after"),
            );
            h.append(axum::http::header::VARY, HeaderValue::from_static("origin"));
        }
        let mut digits = [0u8; 32];
        let (id, fresh) = match self.id.take() {
            Some(id) => (id, false),
            None => (fresh_id(&mut digits), true),
        };
        // One lookup: a handler's own id, if it set one, stays (and is logged).
        let logged = match h.entry(&X_REQUEST_ID) {
            axum::http::header::Entry::Occupied(e) => {
                Logged::Text(e.into_mut().to_str().unwrap_or(""))
            }
            axum::http::header::Entry::Vacant(e) => {
                let id = e.insert(id);
                if fresh {
                    // Hex digits: logged as they are, without a check per byte.
                    Logged::Plain(&digits)
                } else {
                    Logged::Text(id.to_str().unwrap_or(""))
                }
            }
        };
        let elapsed = self.start.elapsed();
        let metrics = self.shared.state.metrics();
        metrics.record(
            self.route.index,
            status,
            u64::try_from(elapsed.as_nanos()).unwrap_or(u64::MAX),
            error,
        );
        request_log::answered(
            logged,
            self.method.as_str(),
            match metrics.routes().name(self.route.index) {
                name if self.route.plain => Logged::Plain(name.as_bytes()),
                name => Logged::Text(name),
            },
            status,
            elapsed,
        );
        resp
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Ids are 32 hex digits, one process prefix, a counter after it.
    #[test]
    fn request_ids_share_a_prefix_and_differ() {
        let a = fresh_id(&mut [0; 32]);
        let mut digits = [0; 32];
        let b = fresh_id(&mut digits);
        assert_eq!(b.as_bytes(), digits);
        let (a, b) = (a.to_str().unwrap_or(""), b.to_str().unwrap_or(""));
        assert_eq!(a.len(), 32);
        assert!(a.bytes().all(|c| c.is_ascii_hexdigit()));
        assert_eq!(a[..16], b[..16]);
        assert_ne!(a, b);
    }

    /// Ids of several threads, past a block each, never repeat.
    #[test]
    fn request_ids_are_unique_across_threads() {
        let threads: Vec<_> = (0..3)
            .map(|_| {
                std::thread::spawn(|| {
                    (0..2 * ID_BLOCK + 5)
                        .map(|_| fresh_id(&mut [0; 32]).as_bytes().to_vec())
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        let mut all = std::collections::HashSet::new();
        for t in threads {
            for id in t.join().unwrap_or_default() {
                assert_eq!(id.len(), 32);
                assert!(all.insert(id));
            }
        }
        assert_eq!(all.len() as u64, 3 * (2 * ID_BLOCK + 5));
    }

    /// The cache of matched paths answers as the matcher does, for each app
    /// apart (the same path, two apps of different routes).
    #[test]
    fn cached_routes_are_the_matchers() {
        let state = AppState::new(vec![], super::super::Config::default());
        let app = super::super::app(state.clone());
        let other = App::new(
            &[
                Route::new("/v1/libraries/{id}/decide").post(crate::server::route::endpoint!(
                    crate::server::routes::decide::decide
                )),
            ],
            state,
        );
        let name =
            |a: &App, r: RouteInfo| a.shared.state.metrics().routes().name(r.index).to_string();
        for path in [
            "/healthz",
            "/v1/libraries/fig5/decide",
            "/v1/libraries/fig5/decide/batch",
            "/v1/libraries//decide",
            "/v1/episodes/abc",
            "/nope",
            "/healthz/",
            "/",
            "/v1/libraries/a-very-long-library-name-past-the-cache-of-paths/decide",
        ] {
            for a in [&app, &other, &app, &other] {
                let (want, want_param) = match a.shared.routes.at(path) {
                    Ok(m) => (*m.value, m.params.get("id")),
                    Err(_) => (a.shared.unmatched, None),
                };
                let Matched { info: got, param } = a.route_of(path);
                assert_eq!(
                    (got.index, got.limited),
                    (want.index, want.limited),
                    "{path}"
                );
                assert!(got.plain);
                assert_eq!(name(a, got), name(a, want));
                assert_eq!(
                    param.and_then(|(s, e)| path.get(s..e)),
                    want_param,
                    "{path}"
                );
            }
        }
        let param = |path: &str| {
            app.route_of(path)
                .param
                .and_then(|(s, e)| path.get(s..e).map(str::to_string))
        };
        assert_eq!(param("/v1/libraries/fig5/decide").as_deref(), Some("fig5"));
        assert_eq!(param("/v1/episodes/e%20f/step").as_deref(), Some("e%20f"));
        assert_eq!(param("/healthz"), None);
        let name_of = |a: &App, path: &str| name(a, a.route_of(path).info);
        assert_eq!(
            name_of(&app, "/v1/libraries/x/decide"),
            "/v1/libraries/{id}/decide"
        );
        assert_eq!(name_of(&app, "/healthz"), "/healthz");
        assert_eq!(name_of(&other, "/healthz"), UNMATCHED);
        assert!(app.route_of("/v1/decide").info.limited);
        assert!(!app.route_of("/metrics").info.limited);
    }
}
