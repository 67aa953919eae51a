//! The routes: every route of reference §7 in its pipeline, and [`run`],
//! which serves it on a bound listener until a shutdown future resolves.

use super::layers;
use super::route::{endpoint, Route};
use super::routes::{
    self, admin, decide, episodes, heads, health, libraries, rollout, transitions, web,
};
use super::state::AppState;
use axum::ServiceExt as _;
use std::future::Future;

/// Every route of reference §7: its template and its handlers. The
/// pipeline counts requests by these same templates.
fn routes() -> Vec<Route> {
    vec![
        Route::new("/").get(endpoint!(web::index)),
        Route::new("/healthz").get(endpoint!(health::healthz)),
        Route::new("/readyz").get(endpoint!(health::readyz)),
        Route::new("/metrics").get(endpoint!(routes::metrics::metrics)),
        Route::new("/openapi.json").get(endpoint!(health::openapi)),
        Route::new("/v1/libraries").get(endpoint!(libraries::list)),
        Route::new("/v1/libraries/{id}").get(endpoint!(libraries::get)),
        Route::new("/v1/libraries/{id}/decide").post(endpoint!(decide::decide)),
        Route::new("/v1/libraries/{id}/decide/batch").post(endpoint!(decide::batch)),
        Route::new("/v1/libraries/{id}/model").get(endpoint!(libraries::model)),
        Route::new("/v1/libraries/{id}/timeline")
            .get(endpoint!(libraries::timeline))
            .post(endpoint!(libraries::timeline_at_observation)),
        Route::new("/v1/libraries/{id}/episodes").post(endpoint!(episodes::start)),
        Route::new("/v1/libraries/{id}/rollout").post(endpoint!(rollout::rollout)),
        Route::new("/v1/libraries/{id}/transitions").post(endpoint!(transitions::transitions)),
        Route::new("/v1/episodes/{id}/step").post(endpoint!(episodes::step)),
        Route::new("/v1/episodes/{id}").delete(endpoint!(episodes::end)),
        Route::new("/v1/weights").post(endpoint!(heads::weights)),
        Route::new("/v1/decide").post(endpoint!(heads::decide)),
        Route::new("/v1/decide/batch").post(endpoint!(heads::batch)),
        Route::new("/admin/reload").post(endpoint!(admin::reload)),
    ]
}

/// The service of every endpoint of reference §7: its routes inside the
/// pipeline of request ids, metrics, the log line, the timeout, the
/// concurrency limit and the body limits ([`layers::App`]).
pub fn app(state: AppState) -> layers::App {
    layers::App::new(&routes(), state)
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
