//! `POST /v1/weights`, `POST /v1/decide` and `POST /v1/decide/batch`: value
//! heads sent inline, no library needed (reference §7.10).

use crate::server::decision::json_response;
use crate::server::error::ApiError;
use crate::server::extract::JsonBytes;
use crate::server::heads::{batch_body, decide_body, weights_body};
use crate::server::state::AppState;
use axum::extract::State;
use axum::response::Response;

/// Bodies at least this long are answered off the async threads.
const BLOCKING_BYTES: usize = 64 * 1024;

/// `POST /v1/weights`.
pub async fn weights(
    State(state): State<AppState>,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    Ok(json_response(weights_body(&state, &bytes)?))
}

/// `POST /v1/decide`.
pub async fn decide(
    State(state): State<AppState>,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    Ok(json_response(decide_body(&state, &bytes)?))
}

/// `POST /v1/decide/batch`.
pub async fn batch(
    State(state): State<AppState>,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    let body = if bytes.len() >= BLOCKING_BYTES {
        let st = state.clone();
        tokio::task::spawn_blocking(move || batch_body(&st, &bytes))
            .await
            .map_err(|e| ApiError::Internal(format!("batch task failed: {e}")))??
    } else {
        batch_body(&state, &bytes)?
    };
    Ok(json_response(body))
}
