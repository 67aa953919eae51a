//! The router: every route of reference §7 with its layers, and [`run`],
//! which serves it on a bound listener until a shutdown future resolves.

use super::error::ApiError;
use super::layers;
use super::routes::{
    self, admin, decide, episodes, heads, health, libraries, rollout, transitions, web,
};
use super::state::AppState;
use axum::http::{Method, Uri};
use axum::routing::{delete, get, post};
use axum::Router;
use std::future::Future;

async fn not_found(uri: Uri) -> ApiError {
    ApiError::NoRoute(uri.path().to_string())
}

async fn method_not_allowed(method: Method) -> ApiError {
    ApiError::MethodNotAllowed(method.to_string())
}

/// The router of every endpoint of reference §7, with request ids, tracing,
/// metrics, the timeout, the concurrency limit and the body limits.
pub fn app(state: AppState) -> Router {
    Router::new()
        .route("/", get(web::index))
        .route("/healthz", get(health::healthz))
        .route("/readyz", get(health::readyz))
        .route("/metrics", get(routes::metrics::metrics))
        .route("/openapi.json", get(health::openapi))
        .route("/v1/libraries", get(libraries::list))
        .route("/v1/libraries/{id}", get(libraries::get))
        .route("/v1/libraries/{id}/decide", post(decide::decide))
        .route("/v1/libraries/{id}/decide/batch", post(decide::batch))
        .route("/v1/libraries/{id}/model", get(libraries::model))
        .route(
            "/v1/libraries/{id}/timeline",
            get(libraries::timeline).post(libraries::timeline_at_observation),
        )
        .route("/v1/libraries/{id}/episodes", post(episodes::start))
        .route("/v1/libraries/{id}/rollout", post(rollout::rollout))
        .route(
            "/v1/libraries/{id}/transitions",
            post(transitions::transitions),
        )
        .route("/v1/episodes/{id}/step", post(episodes::step))
        .route("/v1/episodes/{id}", delete(episodes::end))
        .route("/v1/weights", post(heads::weights))
        .route("/v1/decide", post(heads::decide))
        .route("/v1/decide/batch", post(heads::batch))
        .route("/admin/reload", post(admin::reload))
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .layer(layers::Pipeline::new(&state))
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
