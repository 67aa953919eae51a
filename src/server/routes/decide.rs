//! `POST /v1/libraries/{id}/decide` and `…/decide/batch`.

use crate::server::batch::run_batch;
use crate::server::cancel::Cancel;
use crate::server::decision::{
    check_id, decide_counted, json_response, resolve_raw_state, resolve_subset, spec_weights,
    write_decision, DecideRequest,
};
use crate::server::error::ApiError;
use crate::server::extract::{JsonBytes, PathParam};
use crate::server::observations::{self, table_body};
use crate::server::state::AppState;
use axum::extract::State;
use axum::response::Response;

/// `POST /v1/libraries/{id}/decide` (an observation on a model library).
pub async fn decide(
    State(state): State<AppState>,
    PathParam(id): PathParam,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    if let Some(model) = state.model(&id)? {
        return Ok(json_response(observations::decide(&state, &model, &bytes)?));
    }
    let loaded = state.library(&id)?;
    let req: DecideRequest<'_> = table_body(&bytes, &id)?;
    if let Some(id) = req.id {
        check_id(id)?;
    }
    let lib = loaded.lib();
    let s = resolve_raw_state(lib, req.state)?;
    let (k, weights) = spec_weights(&state, &loaded, req.discount, req.k).await?;
    let subset = resolve_subset(lib, req.policies.as_deref())?;
    let decision = decide_counted(&loaded, s, k, &weights, subset.as_deref());
    let mut body = Vec::with_capacity(128 * (decision.values.len() + 1));
    write_decision(&loaded, s, &decision, req.id, &mut body);
    Ok(json_response(body))
}

/// `POST /v1/libraries/{id}/decide/batch`, answered off the async threads
/// and stopped, between items, when the request's future is dropped (its
/// timeout fired or its client went away).
pub async fn batch(
    State(state): State<AppState>,
    PathParam(id): PathParam,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    if let Some(model) = state.model(&id)? {
        let st = state.clone();
        let body = tokio::task::spawn_blocking(move || observations::batch(&st, &model, &bytes))
            .await
            .map_err(|e| ApiError::Internal(format!("batch task failed: {e}")))??;
        return Ok(json_response(body));
    }
    let loaded = state.library(&id)?;
    let (cancel, _stops_when_dropped) = Cancel::new();
    let st = state.clone();
    let body = tokio::task::spawn_blocking(move || run_batch(&st, &loaded, &bytes, &cancel))
        .await
        .map_err(|e| ApiError::Internal(format!("batch task failed: {e}")))??;
    Ok(json_response(body))
}
