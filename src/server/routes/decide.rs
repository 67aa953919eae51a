//! `POST /v1/libraries/{id}/decide` and `…/decide/batch`.

use crate::maths::discount::Discount;
use crate::server::batch::run_batch;
use crate::server::cancel::Cancel;
use crate::server::decision::{
    check_id, decide_at, json_response, resolve_k, resolve_state, resolve_subset, write_decision,
};
use crate::server::error::ApiError;
use crate::server::extract::{JsonBody, JsonBytes, PathParam};
use crate::server::state::AppState;
use axum::extract::State;
use axum::response::Response;
use serde::Deserialize;
use serde_json::value::RawValue;
use serde_json::Value;

/// A decide request (reference §7).
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DecideRequest {
    state: Value,
    discount: Value,
    #[serde(default)]
    k: Option<Value>,
    #[serde(default)]
    policies: Option<Vec<String>>,
    #[serde(default)]
    id: Option<Box<RawValue>>,
}

/// `POST /v1/libraries/{id}/decide`.
pub async fn decide(
    State(state): State<AppState>,
    PathParam(id): PathParam<String>,
    JsonBody(req): JsonBody<DecideRequest>,
) -> Result<Response, ApiError> {
    let loaded = state.library(&id)?;
    if let Some(id) = &req.id {
        check_id(id)?;
    }
    let lib = loaded.lib();
    let s = resolve_state(lib, &req.state)?;
    let discount = Discount::from_json(&req.discount, "discount")?;
    let k = resolve_k(lib, req.k.as_ref())?;
    let subset = resolve_subset(lib, req.policies.as_deref())?;
    let decision = decide_at(&state, &loaded, s, k, discount, subset.as_deref()).await?;
    let mut body = Vec::with_capacity(128 * (decision.values.len() + 1));
    write_decision(&loaded, s, &decision, req.id.as_deref(), &mut body);
    Ok(json_response(body))
}

/// `POST /v1/libraries/{id}/decide/batch`, answered off the async threads
/// and stopped, between items, when the request's future is dropped (its
/// timeout fired or its client went away).
pub async fn batch(
    State(state): State<AppState>,
    PathParam(id): PathParam<String>,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    let loaded = state.library(&id)?;
    let (cancel, _stops_when_dropped) = Cancel::new();
    let st = state.clone();
    let body = tokio::task::spawn_blocking(move || run_batch(&st, &loaded, &bytes, &cancel))
        .await
        .map_err(|e| ApiError::Internal(format!("batch task failed: {e}")))??;
    Ok(json_response(body))
}
