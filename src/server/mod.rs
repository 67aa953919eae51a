//! The HTTP/JSON decision service (contract §7).
//!
//! [`app`] builds the router over an [`AppState`]; [`run`] serves it on an
//! already bound listener until a shutdown future resolves; [`serve_command`]
//! is `fechner serve`: settings, logging, loading, binding, signals.
//!
//! One module per resource: [`health`] (`/healthz`, `/readyz`, `/openapi.json`),
//! [`web`] (the page at `/`), [`libraries`] (summaries, models, timelines),
//! [`decide`] (decisions, batches), [`episodes`], [`rollout`], [`admin`]
//! (reload), [`metrics`]. Shared pieces:
//! [`state`] (settings, registry), [`cache`] (weights), [`error`] (the one
//! error type), [`extract`] (extractors that answer in that type), [`rng`].

pub mod admin;
pub mod cache;
pub mod decide;
pub mod episodes;
pub mod error;
pub mod extract;
pub mod health;
pub mod libraries;
pub mod metrics;
pub mod rng;
pub mod rollout;
pub mod state;
pub mod web;

pub use error::ApiError;
pub use state::{AppState, Config};

use axum::extract::{DefaultBodyLimit, MatchedPath, Request, State};
use axum::http::{Method, Uri};
use axum::middleware::{self, Next};
use axum::response::{IntoResponse, Response};
use axum::routing::{delete, get, post};
use axum::Router;
use std::future::Future;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;
use std::time::Duration;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::TraceLayer;

/// How `fechner serve` writes its log.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum LogFormat {
    /// Human-readable lines.
    Text,
    /// One JSON object per line.
    Json,
}

/// `fechner serve`: settings from flags or the environment.
#[derive(Debug, Clone, clap::Args)]
pub struct ServeArgs {
    /// Directory of library files (*.json, *.safetensors; id = file stem); the built-in reference library if it does not exist.
    #[arg(long, env = "FECHNER_POLICIES", default_value = "./policies")]
    pub policies: PathBuf,
    /// Address to listen on (port 0 picks a free port).
    #[arg(long, env = "FECHNER_ADDR", default_value = "127.0.0.1:8080")]
    pub addr: String,
    /// Bearer token for POST /admin/reload; the admin routes answer 404 without one.
    #[arg(long, env = "FECHNER_ADMIN_TOKEN", hide_env_values = true)]
    pub admin_token: Option<String>,
    /// Log format; the level follows RUST_LOG (default info).
    #[arg(long, env = "FECHNER_LOG_FORMAT", value_enum, default_value_t = LogFormat::Text)]
    pub log_format: LogFormat,
    /// Most live episodes; more are refused with 503.
    #[arg(long, env = "FECHNER_MAX_EPISODES", default_value_t = 100_000)]
    pub max_episodes: usize,
    /// Seconds an episode may sit unused before it is dropped.
    #[arg(long, env = "FECHNER_EPISODE_IDLE_TIMEOUT", default_value_t = 600)]
    pub episode_idle_timeout: u64,
    /// Most weight vectors (one per library, spec and k) kept in the cache.
    #[arg(long, env = "FECHNER_WEIGHT_CACHE_ENTRIES", default_value_t = 4096)]
    pub weight_cache_entries: usize,
    /// Seconds a request may take before it is answered with 503.
    #[arg(long, env = "FECHNER_REQUEST_TIMEOUT", default_value_t = 10)]
    pub request_timeout: u64,
    /// Largest request body in bytes (every route but decide/batch).
    #[arg(long, env = "FECHNER_BODY_LIMIT", default_value_t = 1 << 20)]
    pub body_limit: usize,
    /// Largest decide/batch request body in bytes.
    #[arg(long, env = "FECHNER_BATCH_BODY_LIMIT", default_value_t = 16 << 20)]
    pub batch_body_limit: usize,
    /// Most requests in flight on the /v1 and /admin routes (at least 1); past it 503 with Retry-After.
    #[arg(
        long,
        env = "FECHNER_MAX_CONCURRENT_REQUESTS",
        default_value_t = state::DEFAULT_MAX_CONCURRENT_REQUESTS,
        value_parser = clap::builder::RangedU64ValueParser::<usize>::new().range(1..)
    )]
    pub max_concurrent_requests: usize,
    /// Seconds requests in flight may take to finish after SIGTERM or Ctrl-C; then the process exits anyway.
    #[arg(long, env = "FECHNER_SHUTDOWN_GRACE", default_value_t = 10)]
    pub shutdown_grace: u64,
}

impl ServeArgs {
    /// The service settings these arguments give.
    pub fn config(&self) -> Config {
        Config {
            policies_dir: self.policies.clone(),
            admin_token: self.admin_token.clone().filter(|t| !t.is_empty()),
            max_episodes: self.max_episodes,
            episode_idle_timeout: Duration::from_secs(self.episode_idle_timeout),
            weight_cache_entries: self.weight_cache_entries,
            request_timeout: Duration::from_secs(self.request_timeout),
            body_limit: self.body_limit,
            batch_body_limit: self.batch_body_limit,
            max_concurrent_requests: self.max_concurrent_requests,
        }
    }
}

async fn not_found(uri: Uri) -> ApiError {
    ApiError::NoRoute(uri.path().to_string())
}

async fn method_not_allowed(method: Method) -> ApiError {
    ApiError::MethodNotAllowed(method.to_string())
}

async fn timeout(State(state): State<AppState>, req: Request, next: Next) -> Response {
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
async fn limit_concurrency(State(state): State<AppState>, req: Request, next: Next) -> Response {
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
fn request_span(req: &Request) -> tracing::Span {
    let route = req
        .extensions()
        .get::<MatchedPath>()
        .map_or(metrics::UNMATCHED, MatchedPath::as_str);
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
fn log_response(resp: &Response, latency: Duration, span: &tracing::Span) {
    span.record("status", resp.status().as_u16());
    span.record("latency_ms", latency.as_secs_f64() * 1e3);
    tracing::info!(target: REQUEST_LOG_TARGET, "answered");
}

/// The router of every endpoint of contract §7, with request ids, tracing,
/// metrics, the timeout, the concurrency limit and the body limits.
pub fn app(state: AppState) -> Router {
    let config = state.config().clone();
    Router::new()
        .route("/", get(web::index))
        .route("/healthz", get(health::healthz))
        .route("/readyz", get(health::readyz))
        .route("/metrics", get(metrics::metrics))
        .route("/openapi.json", get(health::openapi))
        .route("/v1/libraries", get(libraries::list))
        .route("/v1/libraries/{id}", get(libraries::get))
        .route("/v1/libraries/{id}/decide", post(decide::decide))
        .route(
            "/v1/libraries/{id}/decide/batch",
            post(decide::batch).layer(DefaultBodyLimit::max(config.batch_body_limit)),
        )
        .route("/v1/libraries/{id}/model", get(libraries::model))
        .route("/v1/libraries/{id}/timeline", get(libraries::timeline))
        .route("/v1/libraries/{id}/episodes", post(episodes::start))
        .route("/v1/libraries/{id}/rollout", post(rollout::rollout))
        .route("/v1/episodes/{id}/step", post(episodes::step))
        .route("/v1/episodes/{id}", delete(episodes::end))
        .route("/admin/reload", post(admin::reload))
        .route_layer(middleware::from_fn_with_state(
            state.clone(),
            limit_concurrency,
        ))
        .route_layer(middleware::from_fn(metrics::tag_route))
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(config.body_limit))
        .layer(middleware::from_fn_with_state(state.clone(), timeout))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            metrics::track,
        ))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(request_span)
                .on_request(())
                .on_response(log_response),
        )
        .layer(PropagateRequestIdLayer::x_request_id())
        .layer(SetRequestIdLayer::x_request_id(MakeRequestUuid))
        .with_state(state)
}

/// Serves [`app`] on `listener` until `shutdown` resolves, then finishes the
/// requests in flight. Also runs the sweeper of idle episodes.
///
/// # Errors
/// An I/O error of the listener.
pub async fn run(
    listener: tokio::net::TcpListener,
    state: AppState,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> std::io::Result<()> {
    let sweeper = tokio::spawn(episodes::sweeper(state.clone()));
    let result = axum::serve(listener, app(state))
        .with_graceful_shutdown(shutdown)
        .await;
    sweeper.abort();
    result
}

fn init_tracing(format: LogFormat) {
    use tracing_subscriber::EnvFilter;
    let filter = EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info"));
    // Colours only for a terminal: a file or a log collector gets plain text.
    let ansi = std::io::IsTerminal::is_terminal(&std::io::stderr());
    // A log line that cannot be written is dropped. With internal errors
    // logged, the subscriber reports the failure with `eprintln!`, which
    // panics when stderr itself is gone (a closed pipe): every request,
    // logging its line, would then fail.
    let builder = tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_ansi(ansi)
        .log_internal_errors(false)
        .with_writer(std::io::stderr);
    // An error here means a subscriber is already installed; keep that one.
    let _ = match format {
        LogFormat::Text => builder.try_init(),
        LogFormat::Json => builder.json().try_init(),
    };
}

/// Resolves on Ctrl-C or SIGTERM.
async fn shutdown_signal() {
    let ctrl_c = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    #[cfg(unix)]
    let term = async {
        match tokio::signal::unix::signal(tokio::signal::unix::SignalKind::terminate()) {
            Ok(mut s) => {
                s.recv().await;
            }
            Err(_) => std::future::pending::<()>().await,
        }
    };
    #[cfg(not(unix))]
    let term = std::future::pending::<()>();
    tokio::select! {
        () = ctrl_c => {}
        () = term => {}
    }
    tracing::info!("shutting down");
}

/// Reloads the libraries on every SIGHUP.
#[cfg(unix)]
fn spawn_sighup_reload(state: AppState) {
    use tokio::signal::unix::{signal, SignalKind};
    let Ok(mut hup) = signal(SignalKind::hangup()) else {
        tracing::warn!("cannot listen for SIGHUP; reload with POST /admin/reload");
        return;
    };
    tokio::spawn(async move {
        while hup.recv().await.is_some() {
            // Logged and counted inside; the old set keeps serving on failure.
            let _ = state.reload_from(metrics::ReloadTrigger::Signal).await;
        }
    });
}

fn log_loaded(id: &str, lib: &crate::library::Library) {
    tracing::info!(
        library = id,
        name = %lib.name,
        states = lib.n_states(),
        policies = lib.policies.len(),
        timelines = if lib.is_exact() { "exact" } else { "laplace" },
        "library loaded"
    );
}

async fn serve(args: ServeArgs) -> ExitCode {
    let config = args.config();
    let dir = config.policies_dir.clone();
    let libraries = match tokio::task::spawn_blocking(move || state::load_libraries(&dir)).await {
        Ok(Ok(libs)) => libs,
        Ok(Err(e)) => {
            tracing::error!("{e}");
            return ExitCode::FAILURE;
        }
        Err(e) => {
            tracing::error!("loading the libraries failed: {e}");
            return ExitCode::FAILURE;
        }
    };
    if !config.policies_dir.exists() {
        tracing::info!(
            dir = %config.policies_dir.display(),
            "library directory not found: serving the built-in reference library"
        );
    }
    for (id, lib) in &libraries {
        log_loaded(id, lib);
    }
    let state = AppState::new(libraries, config);
    let listener = match tokio::net::TcpListener::bind(&args.addr).await {
        Ok(l) => l,
        Err(e) => {
            tracing::error!("cannot listen on {}: {e}", args.addr);
            return ExitCode::FAILURE;
        }
    };
    match listener.local_addr() {
        Ok(addr) => tracing::info!("listening on {addr}"),
        Err(_) => tracing::info!("listening on {}", args.addr),
    }
    #[cfg(unix)]
    spawn_sighup_reload(state.clone());
    match serve_until_stopped(listener, state, Duration::from_secs(args.shutdown_grace)).await {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            tracing::error!("serving failed: {e}");
            ExitCode::FAILURE
        }
    }
}

/// [`run`] until SIGTERM or Ctrl-C, then at most `grace` more for the
/// requests in flight: a stuck client cannot hold the process up forever.
async fn serve_until_stopped(
    listener: tokio::net::TcpListener,
    state: AppState,
    grace: Duration,
) -> std::io::Result<()> {
    let (stopping_tx, stopping_rx) = tokio::sync::oneshot::channel::<()>();
    let signal = async move {
        shutdown_signal().await;
        let _ = stopping_tx.send(());
    };
    let deadline = async move {
        if stopping_rx.await.is_ok() {
            tokio::time::sleep(grace).await;
        } else {
            std::future::pending::<()>().await;
        }
    };
    tokio::select! {
        result = run(listener, state, signal) => result,
        () = deadline => {
            tracing::warn!(
                grace_seconds = grace.as_secs_f64(),
                "requests still in flight after the shutdown grace period; exiting anyway"
            );
            Ok(())
        }
    }
}

/// `fechner serve`: loads the libraries, listens, and serves until SIGTERM
/// or Ctrl-C. Exit status 0 after a clean shutdown, 1 when the libraries do
/// not load or the address cannot be bound.
pub fn serve_command(args: ServeArgs) -> ExitCode {
    init_tracing(args.log_format);
    match tokio::runtime::Builder::new_multi_thread()
        .enable_all()
        .build()
    {
        Ok(rt) => {
            let code = rt.block_on(serve(args));
            // Blocking work abandoned after the grace period must not hold
            // the exit up.
            rt.shutdown_timeout(Duration::from_millis(100));
            code
        }
        Err(e) => {
            eprintln!("error: cannot start the runtime: {e}");
            ExitCode::FAILURE
        }
    }
}
