//! The router: every route of reference §7 with its layers, and [`run`],
//! which serves it on a bound listener until a shutdown future resolves.

use super::error::ApiError;
use super::layers;
use super::routes::{
    self, admin, decide, episodes, heads, health, libraries, rollout, transitions, web,
};
use super::state::AppState;
use axum::http::{Method, Uri};
use axum::routing::{delete, get, post, MethodRouter};
use axum::Router;
use axum::ServiceExt as _;
use std::future::Future;

async fn not_found(uri: Uri) -> ApiError {
    ApiError::NoRoute(uri.path().to_string())
}

async fn method_not_allowed(method: Method) -> ApiError {
    ApiError::MethodNotAllowed(method.to_string())
}

/// Every route of reference §7: its template and its handlers. The
/// pipeline counts requests by these same templates.
fn routes() -> Vec<(&'static str, MethodRouter<AppState>)> {
    vec![
        ("/", get(web::index)),
        ("/healthz", get(health::healthz)),
        ("/readyz", get(health::readyz)),
        ("/metrics", get(routes::metrics::metrics)),
        ("/openapi.json", get(health::openapi)),
        ("/v1/libraries", get(libraries::list)),
        ("/v1/libraries/{id}", get(libraries::get)),
        ("/v1/libraries/{id}/decide", post(decide::decide)),
        ("/v1/libraries/{id}/decide/batch", post(decide::batch)),
        ("/v1/libraries/{id}/model", get(libraries::model)),
        (
            "/v1/libraries/{id}/timeline",
            get(libraries::timeline).post(libraries::timeline_at_observation),
        ),
        ("/v1/libraries/{id}/episodes", post(episodes::start)),
        ("/v1/libraries/{id}/rollout", post(rollout::rollout)),
        (
            "/v1/libraries/{id}/transitions",
            post(transitions::transitions),
        ),
        ("/v1/episodes/{id}/step", post(episodes::step)),
        ("/v1/episodes/{id}", delete(episodes::end)),
        ("/v1/weights", post(heads::weights)),
        ("/v1/decide", post(heads::decide)),
        ("/v1/decide/batch", post(heads::batch)),
        ("/admin/reload", post(admin::reload)),
    ]
}

/// The service of every endpoint of reference §7: the router inside the
/// pipeline of request ids, metrics, the log line, the timeout, the
/// concurrency limit and the body limits ([`layers::App`]).
pub fn app(state: AppState) -> layers::App {
    let routes = routes();
    let templates: Vec<&'static str> = routes.iter().map(|(t, _)| *t).collect();
    let router = routes
        .into_iter()
        .fold(Router::new(), |r, (template, handlers)| {
            r.route(template, handlers)
        })
        .fallback(not_found)
        .method_not_allowed_fallback(method_not_allowed)
        .with_state(state.clone());
    layers::App::new(router, state, &templates)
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
    let result = axum::serve(listener, app(state).into_make_service())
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
