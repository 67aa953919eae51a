//! Episodes (reference §7, paper Alg. 1): a spec fixed at the start and
//! shifted by one step per call, on the library the episode started on.

use crate::decision::Decision;
use crate::decision::{write_str, write_u64};
use crate::maths::discount::Discount;
use crate::server::decision::{decide_at, json_response, resolve_k, resolve_state, write_decision};
use crate::server::error::ApiError;
use crate::server::extract::{JsonBody, PathParam};
use crate::server::ids::random_id;
use crate::server::registry::LoadedLibrary;
use crate::server::state::AppState;
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::Value;
use std::sync::Arc;

/// `POST /v1/libraries/{id}/episodes`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartRequest {
    state: Value,
    discount: Value,
    #[serde(default)]
    k: Option<Value>,
}

/// `POST /v1/episodes/{id}/step`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StepRequest {
    state: Value,
}

/// `{"episode", "t", "decision"}`, written as decide writes its decision.
fn episode_body(episode: &str, t: u64, loaded: &LoadedLibrary, s: usize, d: &Decision) -> Vec<u8> {
    let mut out = Vec::with_capacity(512);
    out.extend_from_slice(b"{\"episode\":");
    write_str(&mut out, episode);
    out.extend_from_slice(b",\"t\":");
    write_u64(&mut out, t);
    out.extend_from_slice(b",\"decision\":");
    write_decision(loaded, s, d, None, &mut out);
    out.push(b'}');
    out
}

/// `POST /v1/libraries/{id}/episodes` → 201.
pub async fn start(
    State(state): State<AppState>,
    PathParam(id): PathParam<String>,
    JsonBody(req): JsonBody<StartRequest>,
) -> Result<Response, ApiError> {
    let loaded = state.library(&id)?;
    let lib = loaded.lib();
    let s = resolve_state(lib, &req.state)?;
    let discount = Discount::from_json(&req.discount, "discount")?;
    let k = resolve_k(lib, req.k.as_ref())?;
    let decision = decide_at(&state, &loaded, s, k, discount.clone(), None).await?;
    let episode = random_id();
    if !state
        .episodes()
        .start(episode.clone(), Arc::clone(&loaded), discount, k)
    {
        return Err(ApiError::EpisodesFull);
    }
    let body = episode_body(&episode, 0, &loaded, s, &decision);
    Ok((StatusCode::CREATED, json_response(body)).into_response())
}

/// `POST /v1/episodes/{id}/step`.
pub async fn step(
    State(state): State<AppState>,
    PathParam(id): PathParam<String>,
    JsonBody(req): JsonBody<StepRequest>,
) -> Result<Response, ApiError> {
    let episodes = state.episodes();
    let loaded = episodes
        .library_of(&id)
        .ok_or_else(|| ApiError::UnknownEpisode(id.clone()))?;
    // A bad state is refused before the clock moves, so a retry is harmless.
    let s = resolve_state(loaded.lib(), &req.state)?;
    let (t, discount, k) = episodes
        .advance(&id)
        .ok_or_else(|| ApiError::UnknownEpisode(id.clone()))?;
    let decision = decide_at(&state, &loaded, s, k, discount, None).await?;
    let body = episode_body(&id, t, &loaded, s, &decision);
    Ok(json_response(body))
}

/// `DELETE /v1/episodes/{id}` → 204.
pub async fn end(
    State(state): State<AppState>,
    PathParam(id): PathParam<String>,
) -> Result<StatusCode, ApiError> {
    if state.episodes().remove(&id) {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::UnknownEpisode(id))
    }
}
