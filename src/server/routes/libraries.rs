//! `GET /v1/libraries`, `GET /v1/libraries/{id}`, the model and the timeline
//! routes.

use crate::decision::KJson;
use crate::learning::LearningSummary;
use crate::maths::discount::Order;
use crate::model::HeadsKind;
use crate::server::decision::check_k;
use crate::server::decision::json_response;
use crate::server::error::ApiError;
use crate::server::extract::{JsonBytes, PathParam, QueryParams};
use crate::server::observations;
use crate::server::registry::{LoadedLibrary, LoadedModel};
use crate::server::state::AppState;
use axum::extract::State;
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::{Deserialize, Serialize};

/// Fewest and most points of a Post-k timeline.
pub const TIMELINE_POINTS: std::ops::RangeInclusive<u32> = 2..=4096;
/// Points of a Post-k timeline when the query gives none.
pub const DEFAULT_TIMELINE_POINTS: u32 = 64;

/// A library summary (reference §7).
#[derive(Debug, Serialize)]
pub struct Summary<'a> {
    id: &'a str,
    name: &'a str,
    states: usize,
    policies: Vec<&'a str>,
    actions: &'a [String],
    gammas: usize,
    horizon: usize,
    timeline_source: &'static str,
    has_model: bool,
    default_k: KJson,
    max_k: u32,
    version: u64,
    learning: Option<LearningSummary>,
}

fn summary<'a>(state: &AppState, l: &'a LoadedLibrary) -> Summary<'a> {
    let lib = l.lib();
    let learning = state
        .learning()
        .and_then(|learning| learning.learner(l.id()).ok())
        .map(|learner| learner.summary());
    Summary {
        id: l.id(),
        name: lib.name(),
        states: lib.n_states(),
        policies: lib.policies().iter().map(|p| p.name.as_str()).collect(),
        actions: lib.actions(),
        gammas: lib.gammas().len(),
        horizon: lib.horizon(),
        timeline_source: if lib.is_exact() { "exact" } else { "laplace" },
        has_model: lib.model().is_some(),
        default_k: KJson(lib.default_k()),
        max_k: lib.max_k(),
        version: l.version(),
        learning,
    }
}

/// A model library summary (reference §7.1).
#[derive(Debug, Serialize)]
pub struct ModelSummary<'a> {
    id: &'a str,
    name: &'a str,
    observation_size: usize,
    heads: &'static str,
    policies: &'a [String],
    actions: &'a [String],
    gammas: usize,
    horizon: usize,
    precision: f64,
    timeline_source: &'static str,
    has_model: bool,
    default_k: u32,
    max_k: u32,
}

fn model_summary(l: &LoadedModel) -> ModelSummary<'_> {
    let m = l.model();
    ModelSummary {
        id: l.id(),
        name: m.name(),
        observation_size: m.observation_size(),
        heads: match m.kind() {
            HeadsKind::Policies => "policies",
            HeadsKind::Actions => "actions",
        },
        policies: m.rows(),
        actions: m.action_names(),
        gammas: m.grid().gammas().len(),
        horizon: m.grid().horizon(),
        precision: m.grid().precision(),
        timeline_source: "network",
        has_model: false,
        default_k: m.default_k(),
        max_k: m.grid().max_k(),
    }
}

/// A summary of either kind of library.
#[derive(Serialize)]
#[serde(untagged)]
enum AnySummary<'a> {
    Table(Summary<'a>),
    Model(ModelSummary<'a>),
}

#[derive(Serialize)]
struct List<'a> {
    libraries: Vec<AnySummary<'a>>,
}

/// `GET /v1/libraries`.
pub async fn list(State(state): State<AppState>) -> Result<Response, ApiError> {
    if !state.is_ready() {
        return Err(ApiError::NotReady);
    }
    let registry = state.registry();
    let mut libraries: Vec<(&str, AnySummary<'_>)> = registry
        .libraries()
        .iter()
        .map(|l| (l.id(), AnySummary::Table(summary(&state, l))))
        .chain(
            registry
                .models()
                .iter()
                .map(|l| (l.id(), AnySummary::Model(model_summary(l)))),
        )
        .collect();
    libraries.sort_by(|a, b| a.0.cmp(b.0));
    let libraries = libraries.into_iter().map(|(_, s)| s).collect();
    Ok(Json(List { libraries }).into_response())
}

/// `GET /v1/libraries/{id}`.
pub async fn get(
    State(state): State<AppState>,
    PathParam(id): PathParam,
) -> Result<Response, ApiError> {
    if let Some(model) = state.model(&id)? {
        return Ok(Json(model_summary(&model)).into_response());
    }
    let loaded = state.library(&id)?;
    Ok(Json(summary(&state, &loaded)).into_response())
}

/// `POST /v1/libraries/{id}/timeline`: a row's Post-k timeline at an
/// observation, on a model library (a tabular library's timeline is the
/// `GET` form, at a state).
pub async fn timeline_at_observation(
    State(state): State<AppState>,
    PathParam(id): PathParam,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    match state.model(&id)? {
        Some(model) => Ok(json_response(observations::timeline(
            &model,
            &bytes,
            TIMELINE_POINTS,
            DEFAULT_TIMELINE_POINTS,
        )?)),
        None => {
            state.library(&id)?;
            Err(ApiError::invalid(
                "observation",
                format!("library {id:?} is a tabular library: its timelines are read at a state, GET /v1/libraries/{id}/timeline?state=S&policy=P (POST with an observation is for model libraries)"),
            ))
        }
    }
}

/// The timeline query.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimelineQuery {
    state: String,
    policy: String,
    #[serde(default)]
    k: Option<String>,
    #[serde(default)]
    points: Option<u32>,
}

#[derive(Serialize)]
struct TimelineBody<'a> {
    state: &'a str,
    policy: &'a str,
    k: KJson,
    tau: Taus,
    g: Vec<f64>,
    /// Laplace-only libraries: every point is within this of the Post-k
    /// timeline, as a fraction of Σ|g| (reference §7.10).
    #[serde(skip_serializing_if = "Option::is_none")]
    error_bound: Option<f64>,
}

/// τ of a timeline: the integers 1..=H for the exact one, τ* for Post-k.
#[derive(Serialize)]
#[serde(untagged)]
enum Taus {
    Steps(Vec<usize>),
    Star(Vec<f64>),
}

/// `GET /v1/libraries/{id}/timeline?state=S&policy=P&k=K&points=N`.
pub async fn timeline(
    State(state): State<AppState>,
    PathParam(id): PathParam,
    QueryParams(q): QueryParams<TimelineQuery>,
) -> Result<Response, ApiError> {
    if state.model(&id)?.is_some() {
        return Err(ApiError::invalid(
            "state",
            format!("library {id:?} is a model library: POST /v1/libraries/{id}/timeline with {{\"observation\", \"policy\"}} (it has no states)"),
        ));
    }
    let loaded = state.library(&id)?;
    let lib = loaded.lib();
    let s = lib.resolve_state_text(&q.state).ok_or_else(|| {
        ApiError::invalid(
            "state",
            format!("unknown state {:?}: {}", q.state, lib.state_hint()),
        )
    })?;
    let p = lib.policy_by_name(&q.policy).ok_or_else(|| {
        ApiError::invalid(
            "policy",
            format!("unknown policy {:?}; {}", q.policy, lib.policy_hint()),
        )
    })?;
    let k = match &q.k {
        None => lib.default_k(),
        Some(text) => Order::parse(text).map_err(|e| ApiError::invalid("k", e.message))?,
    };
    let k = check_k(lib, k, "k")?;
    let (tau, g, error_bound) = match k {
        Order::Exact => {
            let g = lib
                .exact_timeline(s, p)
                .ok_or_else(|| ApiError::invalid("k", "this library has no exact timelines"))?
                .to_vec();
            (Taus::Steps((1..=g.len()).collect()), g, None)
        }
        Order::Post(k) => {
            let n = q.points.unwrap_or(DEFAULT_TIMELINE_POINTS);
            if !TIMELINE_POINTS.contains(&n) {
                return Err(ApiError::invalid(
                    "points",
                    format!(
                        "points = {n} is out of range: give {} to {}",
                        TIMELINE_POINTS.start(),
                        TIMELINE_POINTS.end()
                    ),
                ));
            }
            let h = lib.horizon() as f64;
            let last = f64::from(n - 1);
            let tau: Vec<f64> = (0..n).map(|i| h.powf(f64::from(i) / last)).collect();
            let g = lib.post_timeline(s, p, k, &tau)?;
            let bound = lib.grid().map(|grid| {
                tau.iter()
                    .map(|&t| grid.timeline_coefficients(k.get(), t).error_bound)
                    .fold(0.0f64, f64::max)
            });
            (Taus::Star(tau), g, bound)
        }
    };
    let body = TimelineBody {
        state: lib.states().get(s).map(String::as_str).unwrap_or(""),
        policy: &q.policy,
        k: KJson(k),
        tau,
        g,
        error_bound,
    };
    Ok(Json(body).into_response())
}

/// `GET /v1/libraries/{id}/model`: the MDP document the library was built
/// from, as stored in its file (a gridworld's map, rewards and slip, or a
/// general MDP's transitions).
///
/// # Errors
/// 503 before the libraries are loaded, 404 for an unknown id or a library
/// without a model.
pub async fn model(
    State(state): State<AppState>,
    PathParam(id): PathParam,
) -> Result<Response, ApiError> {
    let loaded = state.library(&id)?;
    match loaded.lib().model() {
        Some(model) => Ok(Json(model.document()).into_response()),
        None => Err(ApiError::NoModel(id)),
    }
}
