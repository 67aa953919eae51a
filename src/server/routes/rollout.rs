//! `POST /v1/libraries/{id}/rollout`: Algorithm 1 run inside the service on
//! the library's model, re-selecting the policy at every step under the
//! shifted spec.

use crate::maths::discount::{Discount, Order};
use crate::maths::rng::SplitMix64;
use crate::server::cancel::Cancel;
use crate::server::decision::{cached_weights, decide_counted, resolve_k, resolve_state};
use crate::server::error::ApiError;
use crate::server::extract::{JsonBytes, PathParam};
use crate::server::observations::table_body;
use crate::server::registry::LoadedLibrary;
use crate::server::state::AppState;
use axum::extract::State;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};
use serde_json::Value;
use std::sync::Arc;

/// Most steps of one rollout.
pub const MAX_ROLLOUT_STEPS: u64 = 100_000;

/// `{"state", "discount", "k"?, "max_steps"?, "seed"?}`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RolloutRequest {
    state: Value,
    discount: Value,
    #[serde(default)]
    k: Option<Value>,
    #[serde(default)]
    max_steps: Option<u64>,
    #[serde(default)]
    seed: Option<u64>,
}

#[derive(Debug, Serialize)]
struct Step<'a> {
    t: u64,
    state: &'a str,
    policy: &'a str,
    action: &'a str,
    reward: f64,
}

#[derive(Debug, Serialize)]
struct RolloutBody<'a> {
    steps: Vec<Step<'a>>,
    total_reward: f64,
    terminated: bool,
    final_state: &'a str,
}

/// The default number of steps: where the spec ends, else the library's horizon.
fn default_steps(discount: &Discount, horizon: usize) -> u64 {
    match discount.natural_end() {
        Some(end) if end.is_finite() && end >= 0.0 => (end.ceil() as u64).min(MAX_ROLLOUT_STEPS),
        _ => (horizon as u64).min(MAX_ROLLOUT_STEPS),
    }
}

/// `POST /v1/libraries/{id}/rollout`.
pub async fn rollout(
    State(state): State<AppState>,
    PathParam(id): PathParam,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    if state.model(&id)?.is_some() {
        return Err(ApiError::invalid(
            "",
            format!("library {id:?} is a model library: its network answers for observations of an environment the server does not have, so it cannot run rollouts; step an episode (POST /v1/libraries/{id}/episodes, then POST /v1/episodes/{{episode}}/step) with the observations your environment gives"),
        ));
    }
    let loaded = state.library(&id)?;
    let req: RolloutRequest = table_body(&bytes, &id)?;
    let lib = loaded.lib();
    if lib.model().is_none() {
        return Err(ApiError::invalid(
            "",
            format!("library {id:?} has no model, so it cannot run rollouts: build it from an MDP file to include one"),
        ));
    }
    let start = resolve_state(lib, &req.state)?;
    let discount = Discount::from_json(&req.discount, "discount")?;
    let k = resolve_k(lib, req.k.as_ref())?;
    let max_steps = match req.max_steps {
        Some(n) if n > MAX_ROLLOUT_STEPS => {
            return Err(ApiError::invalid(
                "max_steps",
                format!("max_steps = {n} is more than {MAX_ROLLOUT_STEPS}"),
            ))
        }
        Some(n) => n,
        None => default_steps(&discount, lib.horizon()),
    };
    let seed = req.seed.unwrap_or(0);
    let st = state.clone();
    let (cancel, _stops_when_dropped) = Cancel::new();
    let run_spec = Run {
        start,
        discount,
        k,
        max_steps,
        seed,
    };
    tokio::task::spawn_blocking(move || run(&st, &loaded, run_spec, &cancel))
        .await
        .map_err(|e| ApiError::Internal(format!("rollout task failed: {e}")))?
}

/// What one rollout runs.
struct Run {
    start: usize,
    discount: Discount,
    k: Order,
    max_steps: u64,
    seed: u64,
}

/// Runs a rollout, stopping between steps once `cancel` says so.
fn run(
    state: &AppState,
    loaded: &Arc<LoadedLibrary>,
    spec: Run,
    cancel: &Cancel,
) -> Result<Response, ApiError> {
    let Run {
        start,
        discount,
        k,
        max_steps,
        seed,
    } = spec;
    let lib = loaded.lib();
    let Some(model) = lib.model() else {
        return Err(ApiError::invalid("", "this library has no model"));
    };
    let mdp = model.mdp();
    let label = |s: usize| lib.states().get(s).map(String::as_str).unwrap_or("");
    let mut rng = SplitMix64::new(seed);
    let mut s = start;
    let mut steps = Vec::new();
    let mut total = 0.0;
    let mut terminated = false;
    let mut t = 0u64;
    while t < max_steps {
        if mdp.terminal.get(s).copied().unwrap_or(true) {
            terminated = true;
            break;
        }
        if cancel.is_cancelled() {
            return Err(ApiError::Timeout);
        }
        let weights = cached_weights(state, loaded, k, discount.shifted(t), cancel)?;
        let decision = decide_counted(loaded, s, k, &weights, None);
        let Some(policy) = decision.chosen.and_then(|p| lib.policies().get(p)) else {
            break;
        };
        let Some(action) = policy.actions.get(s) else {
            break;
        };
        let Some((a, o)) = mdp.sample_step(s, action, &mut rng) else {
            break;
        };
        steps.push(Step {
            t,
            state: label(s),
            policy: &policy.name,
            action: lib.actions().get(a).map(String::as_str).unwrap_or(""),
            reward: o.reward,
        });
        total += o.reward;
        s = o.next;
        t += 1;
        if o.done {
            terminated = true;
            break;
        }
    }
    // A terminal state reached on the last allowed step still ends the episode.
    terminated = terminated || mdp.terminal.get(s).copied().unwrap_or(false);
    let body = RolloutBody {
        steps,
        total_reward: total,
        terminated,
        final_state: label(s),
    };
    Ok(Json(body).into_response())
}
