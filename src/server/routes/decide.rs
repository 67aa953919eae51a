//! `POST /v1/libraries/{id}/decide` and `…/decide/batch`.

use crate::maths::discount::Discount;
use crate::server::batch::run_batch;
use crate::server::decision::{
    check_id, decide_at, json_response, resolve_k, resolve_state, resolve_subset, write_decision,
};
use crate::server::error::ApiError;
use crate::server::extract::{JsonBytes, PathParam};
use crate::server::observations::{self, table_body};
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

/// `POST /v1/libraries/{id}/decide` (an observation on a model library).
pub async fn decide(
    State(state): State<AppState>,
    PathParam(id): PathParam<String>,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    if let Some(model) = state.model(&id)? {
        return Ok(json_response(observations::decide(&state, &model, &bytes)?));
    }
    let loaded = state.library(&id)?;
    let req: DecideRequest = table_body(&bytes, &id)?;
    if let Some(id) = &req.id {
        check_id(id)?;
    }
    let lib = loaded.lib();
    let s = resolve_state(lib, &req.state)?;
    let discount = Discount::from_json(&req.discount, "discount")?;
    let k = resolve_k(lib, req.k.as_ref())?;
    let subset = resolve_subset(lib, req.policies.as_deref())?;
    let decision = decide_at(&state, &loaded, s, k, discount, subset.as_deref())?;
    let mut body = Vec::with_capacity(128 * (decision.values.len() + 1));
    write_decision(&loaded, s, &decision, req.id.as_deref(), &mut body);
    Ok(json_response(body))
}

/// Batches with bodies at least this long are answered off the async
/// threads (about 64 items).
const BLOCKING_BATCH_BYTES: usize = 4096;

/// `POST /v1/libraries/{id}/decide/batch`.
pub async fn batch(
    State(state): State<AppState>,
    PathParam(id): PathParam<String>,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    if let Some(model) = state.model(&id)? {
        let body = if bytes.len() >= BLOCKING_BATCH_BYTES {
            let st = state.clone();
            tokio::task::spawn_blocking(move || observations::batch(&st, &model, &bytes))
                .await
                .map_err(|e| ApiError::Internal(format!("batch task failed: {e}")))??
        } else {
            observations::batch(&state, &model, &bytes)?
        };
        return Ok(json_response(body));
    }
    let loaded = state.library(&id)?;
    let body = if bytes.len() >= BLOCKING_BATCH_BYTES {
        let st = state.clone();
        tokio::task::spawn_blocking(move || run_batch(&st, &loaded, &bytes))
            .await
            .map_err(|e| ApiError::Internal(format!("batch task failed: {e}")))??
    } else {
        run_batch(&state, &loaded, &bytes)?
    };
    Ok(json_response(body))
}
