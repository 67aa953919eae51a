//! `GET /`: a page that shows a library and its decisions in a browser.
//!
//! One HTML file with its styles and script inline, compiled into the binary:
//! it needs no network beyond this service and talks to it only through the
//! public API (`/v1/libraries`, `…/model`, `…/decide/batch`, `…/timeline`,
//! `…/rollout`).

use axum::http::header;
use axum::response::{IntoResponse, Response};

/// The page (`web/index.html`).
pub const INDEX_HTML: &str = include_str!("../../../web/index.html");

/// `GET /`.
pub async fn index() -> Response {
    (
        [
            (header::CONTENT_TYPE, "text/html; charset=utf-8"),
            (header::CACHE_CONTROL, "no-cache"),
        ],
        INDEX_HTML,
    )
        .into_response()
}
