//! The router: every route of reference §7 with its layers, and [`run`],
//! which serves it on a bound listener until a shutdown future resolves.

use super::error::ApiError;
use super::layers;
use super::routes::{self, admin, decide, episodes, heads, health, libraries, rollout, web};
use super::state::AppState;
use axum::extract::DefaultBodyLimit;
use axum::http::{Method, Uri};
use axum::middleware;
use axum::routing::{delete, get, post};
use axum::Router;
use std::future::Future;
use tower_http::request_id::{MakeRequestUuid, PropagateRequestIdLayer, SetRequestIdLayer};
use tower_http::trace::TraceLayer;

async fn not_found(uri: Uri) -> ApiError {
    ApiError::NoRoute(uri.path().to_string())
}

async fn method_not_allowed(method: Method) -> ApiError {
    ApiError::MethodNotAllowed(method.to_string())
}

/// The router of every endpoint of reference §7, with request ids, tracing,
/// metrics, the timeout, the concurrency limit and the body limits.
pub fn app(state: AppState) -> Router {
    let config = state.config().clone();
    Router::new()
        .route("/", get(web::index))
        .route("/healthz", get(health::healthz))
        .route("/readyz", get(health::readyz))
        .route("/metrics", get(routes::metrics::metrics))
        .route("/openapi.json", get(health::openapi))
        .route("/v1/libraries", get(libraries::list))
        .route("/v1/libraries/{id}", get(libraries::get))
        .route("/v1/libraries/{id}/decide", post(decide::decide))
        .route(
            "/v1/libraries/{id}/decide/batch",
            post(decide::batch).layer(DefaultBodyLimit::max(config.batch_body_limit)),
        )
        .route("/v1/libraries/{id}/model", get(libraries::model))
        .route(
            "/v1/libraries/{id}/timeline",
            get(libraries::timeline).post(libraries::timeline_at_observation),
        )
        .route("/v1/libraries/{id}/episodes", post(episodes::start))
        .route("/v1/libraries/{id}/rollout", post(rollout::rollout))
        .route("/v1/episodes/{id}/step", post(episodes::step))
        .route("/v1/episodes/{id}", delete(episodes::end))
        .route("/v1/weights", post(heads::weights))
        .route("/v1/decide", post(heads::decide))
        .route(
            "/v1/decide/batch",
            post(heads::batch).layer(DefaultBodyLimit::max(config.batch_body_limit)),
        )
        .route("/admin/reload", post(admin::reload))
        .route_layer(middleware::from_fn_with_state(
            state.clone(),
            layers::limit_concurrency,
        ))
        .route_layer(middleware::from_fn(layers::tag_route))
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(DefaultBodyLimit::max(config.body_limit))
        .layer(middleware::from_fn_with_state(
            state.clone(),
            layers::timeout,
        ))
        .layer(middleware::from_fn_with_state(state.clone(), layers::track))
        .layer(
            TraceLayer::new_for_http()
                .make_span_with(layers::request_span)
                .on_request(())
                .on_response(layers::log_response),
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
    let sweeper = tokio::spawn(sweep_episodes(state.clone()));
    let result = axum::serve(listener, app(state))
        .with_graceful_shutdown(shutdown)
        .await;
    sweeper.abort();
    result
}

/// Drops idle episodes every sweep interval, until aborted.
async fn sweep_episodes(state: AppState) {
    let mut tick = tokio::time::interval(state.episodes().sweep_interval());
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    loop {
        tick.tick().await;
        let dropped = state.episodes().sweep();
        if dropped > 0 {
            tracing::debug!(dropped, "idle episodes dropped");
        }
    }
}
