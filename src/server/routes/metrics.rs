//! `GET /metrics`: the counters as Prometheus text (format 0.0.4).

use crate::server::state::AppState;
use axum::extract::State;
use axum::http::{header, HeaderValue};
use axum::response::IntoResponse;

/// `GET /metrics`.
pub async fn metrics(State(state): State<AppState>) -> impl IntoResponse {
    (
        [(
            header::CONTENT_TYPE,
            HeaderValue::from_static("text/plain; version=0.0.4; charset=utf-8"),
        )],
        {
            let mut text = state.render_metrics();
            if let Some(learning) = state.learning() {
                text.push_str(&crate::server::learning_metrics::render(learning));
            }
            text
        },
    )
}
