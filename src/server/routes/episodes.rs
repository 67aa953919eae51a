//! Episodes (reference §7, paper Alg. 1): a spec fixed at the start and
//! shifted by one step per call, on the library the episode started on.

use crate::decision::Decision;
use crate::maths::discount::Discount;
use crate::server::decision::{
    self, decide_at, json_response, resolve_k, resolve_state, write_decision,
};
use crate::server::episode_table::Held;
use crate::server::error::ApiError;
use crate::server::extract::{JsonBytes, PathParam};
use crate::server::ids::random_id;
use crate::server::observations::{self, table_body};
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

/// `{"episode", "t", "decision"}` of a tabular library.
fn episode_body(episode: &str, t: u64, loaded: &LoadedLibrary, s: usize, d: &Decision) -> Vec<u8> {
    decision::episode_body(episode, t, |out| write_decision(loaded, s, d, None, out))
}

/// `POST /v1/libraries/{id}/episodes` → 201 (an observation on a model library).
pub async fn start(
    State(state): State<AppState>,
    PathParam(id): PathParam,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    if let Some(model) = state.model(&id)? {
        let first = observations::start_episode(&state, &model, &bytes)?;
        let episode = random_id();
        let k =
            crate::maths::discount::Order::Post(crate::maths::discount::PostK::saturating(first.k));
        if !state.episodes().start_on(
            episode.clone(),
            Held::Model(Arc::clone(&model)),
            first.discount.clone(),
            k,
        ) {
            return Err(ApiError::EpisodesFull);
        }
        return Ok((StatusCode::CREATED, json_response(first.body(&episode))).into_response());
    }
    let loaded = state.library(&id)?;
    let req: StartRequest = table_body(&bytes, &id)?;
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

/// `POST /v1/episodes/{id}/step` (an observation for an episode on a model library).
pub async fn step(
    State(state): State<AppState>,
    PathParam(id): PathParam,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    let episodes = state.episodes();
    let held = episodes
        .held_by(&id)
        .ok_or_else(|| ApiError::UnknownEpisode(id.clone()))?;
    let loaded = match held {
        Held::Table(loaded) => loaded,
        Held::Model(model) => {
            // A bad observation is refused before the clock moves.
            let obs = observations::step_observation(&model, &bytes)?;
            let (t, discount, k) = episodes
                .advance(&id)
                .ok_or_else(|| ApiError::UnknownEpisode(id.clone()))?;
            let body = observations::step_episode(&state, &model, &id, t, &obs, discount, k)?;
            return Ok(json_response(body));
        }
    };
    let req: StepRequest = table_body(&bytes, loaded.id())?;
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
    PathParam(id): PathParam,
) -> Result<StatusCode, ApiError> {
    if state.episodes().remove(&id) {
        Ok(StatusCode::NO_CONTENT)
    } else {
        Err(ApiError::UnknownEpisode(id))
    }
}
