//! Episodes (contract §7, paper Alg. 1): a spec fixed at the start and
//! shifted by one step per call, on the library the episode started on.

use super::decide::{decide_prepared, json_response, prepare_k, resolve_state};
use super::error::ApiError;
use super::extract::{JsonBody, PathParam};
use super::libraries::library;
use super::rng::random_id;
use super::state::{AppState, LoadedLibrary};
use crate::library::{write_str, write_u64, DecisionView};
use crate::maths::discount::{Discount, Order};
use axum::extract::State;
use axum::http::StatusCode;
use axum::response::{IntoResponse, Response};
use dashmap::DashMap;
use serde::Deserialize;
use serde_json::Value;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

#[derive(Debug)]
struct Episode {
    library: Arc<LoadedLibrary>,
    discount: Discount,
    k: Order,
    t: u64,
    last_used: Instant,
}

/// The live episodes, bounded in number and dropped when idle.
#[derive(Debug)]
pub struct Episodes {
    map: DashMap<String, Episode>,
    live: AtomicUsize,
    capacity: usize,
    idle_timeout: Duration,
}

impl Episodes {
    /// At most `capacity` live episodes, each dropped after `idle_timeout` unused.
    pub fn new(capacity: usize, idle_timeout: Duration) -> Self {
        Episodes {
            map: DashMap::new(),
            live: AtomicUsize::new(0),
            capacity,
            idle_timeout,
        }
    }

    /// Live episodes.
    pub fn live(&self) -> usize {
        self.live.load(Ordering::Relaxed)
    }

    fn reserve(&self) -> bool {
        self.live
            .fetch_update(Ordering::AcqRel, Ordering::Acquire, |n| {
                (n < self.capacity).then_some(n + 1)
            })
            .is_ok()
    }

    fn remove(&self, id: &str) -> bool {
        let removed = self.map.remove(id).is_some();
        if removed {
            self.live.fetch_sub(1, Ordering::AcqRel);
        }
        removed
    }

    /// Drops every episode idle for longer than the timeout; returns how many.
    pub fn sweep(&self) -> usize {
        let now = Instant::now();
        let mut dropped = 0;
        self.map.retain(|_, e| {
            let keep = now.duration_since(e.last_used) <= self.idle_timeout;
            dropped += usize::from(!keep);
            keep
        });
        self.live.fetch_sub(dropped, Ordering::AcqRel);
        dropped
    }

    /// How often the sweeper runs.
    pub fn sweep_interval(&self) -> Duration {
        (self.idle_timeout / 4).clamp(Duration::from_millis(50), Duration::from_secs(30))
    }

    /// The library instances episodes hold.
    pub fn library_uids(&self) -> Vec<u64> {
        let mut uids: Vec<u64> = self.map.iter().map(|e| e.library.uid).collect();
        uids.sort_unstable();
        uids.dedup();
        uids
    }

    fn library_of(&self, id: &str) -> Option<Arc<LoadedLibrary>> {
        let e = self.map.get(id)?;
        if e.last_used.elapsed() > self.idle_timeout {
            drop(e);
            self.remove(id);
            return None;
        }
        Some(Arc::clone(&e.library))
    }

    /// Moves the episode one step on: its new `t` and spec.
    fn advance(&self, id: &str) -> Option<(u64, Discount, Order)> {
        let mut e = self.map.get_mut(id)?;
        e.t = e.t.saturating_add(1);
        e.last_used = Instant::now();
        Some((e.t, e.discount.shifted(e.t), e.k))
    }
}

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
fn episode_body(episode: &str, t: u64, decision: &DecisionView<'_>) -> Vec<u8> {
    let mut out = Vec::with_capacity(512);
    out.extend_from_slice(b"{\"episode\":");
    write_str(&mut out, episode);
    out.extend_from_slice(b",\"t\":");
    write_u64(&mut out, t);
    out.extend_from_slice(b",\"decision\":");
    decision.write_json(&mut out);
    out.push(b'}');
    out
}

/// `POST /v1/libraries/{id}/episodes` → 201.
pub async fn start(
    State(state): State<AppState>,
    PathParam(id): PathParam<String>,
    JsonBody(req): JsonBody<StartRequest>,
) -> Result<Response, ApiError> {
    let loaded = library(&state, &id)?;
    let lib = &loaded.lib;
    let s = resolve_state(lib, &req.state)?;
    let discount = Discount::from_json(&req.discount, "discount")?;
    let k = prepare_k(lib, req.k.as_ref())?;
    let decision = decide_prepared(&state, &loaded, s, k, discount.clone(), None)?;
    let episodes = state.episodes();
    if !episodes.reserve() {
        return Err(ApiError::EpisodesFull);
    }
    let episode = random_id();
    episodes.map.insert(
        episode.clone(),
        Episode {
            library: Arc::clone(&loaded),
            discount,
            k,
            t: 0,
            last_used: Instant::now(),
        },
    );
    let body = episode_body(&episode, 0, &DecisionView::new(lib, &decision, None));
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
    let s = resolve_state(&loaded.lib, &req.state)?;
    let (t, discount, k) = episodes
        .advance(&id)
        .ok_or_else(|| ApiError::UnknownEpisode(id.clone()))?;
    let decision = decide_prepared(&state, &loaded, s, k, discount, None)?;
    let body = episode_body(&id, t, &DecisionView::new(&loaded.lib, &decision, None));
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

/// Drops idle episodes every [`Episodes::sweep_interval`], until the state is dropped.
pub async fn sweeper(state: AppState) {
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
