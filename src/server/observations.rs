//! The decision path of model libraries (reference §5.7, §7.11): requests
//! carry an `observation` in place of a `state`; the network runs on it (once
//! for a whole batch), and the decision is the one decision path of
//! [`crate::decision`] over the network's heads at that observation
//! ([`crate::model::AtObservation`]), with weights from the grid of its heads,
//! cached per (model library, spec, k) as a library's are.
//!
//! Also here: reading a tabular route's body so that an `observation` sent to
//! a tabular library is refused with a detail that says what it takes.

use super::batch::{write_item_error, BatchRequest, ItemId, MAX_ITEM_DEPTH};
use super::cache::{TextKey, WeightKey, Weights};
use super::decision::check_id;
use super::error::ApiError;
use super::extract::parse_json;
use super::numbers::read_observation;
use super::registry::LoadedModel;
use super::state::AppState;
use crate::decision::{decide_into, nesting_depth, Decision, DecisionView};
use crate::decision::{write_f64, write_str, KJson};
use crate::maths::discount::{Discount, Order, PostK};
use crate::maths::InputError;
use crate::model::{ModelLibrary, Outputs};
use serde::de::IgnoredAny;
use serde::Deserialize;
use serde_json::value::RawValue;
use serde_json::Value;
use std::sync::Arc;

/// Most items of one batch (as for tabular batches).
use super::batch::MAX_BATCH_ITEMS;

#[derive(Deserialize)]
struct Fields {
    #[serde(default)]
    observation: Option<IgnoredAny>,
    #[serde(default)]
    state: Option<IgnoredAny>,
}

/// Which of `observation` and `state` an object body has (`None` for a
/// body that is not a JSON object: a derived struct would read an array).
fn fields(bytes: &[u8]) -> Option<Fields> {
    if !bytes.trim_ascii_start().starts_with(b"{") {
        return None;
    }
    serde_json::from_slice::<Fields>(bytes).ok()
}

/// A tabular route's body: as [`parse_json`], but a body with an
/// `observation` is refused with a detail that says the library takes a
/// state.
///
/// # Errors
/// 400 for a body that is not JSON; 422 for the wrong shape.
pub fn table_body<'a, T: Deserialize<'a>>(bytes: &'a [u8], id: &str) -> Result<T, ApiError> {
    parse_json(bytes).map_err(|e| match (&e, fields(bytes)) {
        (ApiError::Invalid(_), Some(f)) if f.observation.is_some() => ApiError::invalid(
            "observation",
            format!("library {id:?} is a tabular library: it takes \"state\" (a state label or index), not \"observation\" (model libraries take observations)"),
        ),
        _ => e,
    })
}

/// The 422 for a `state` sent to a model library.
fn takes_observations(model: &LoadedModel) -> ApiError {
    ApiError::invalid(
        "state",
        format!(
            "library {:?} is a model library: it takes \"observation\" ({} numbers, the network's input), not \"state\"",
            model.id(),
            model.model().observation_size()
        ),
    )
}

/// A decide request on a model library, fields kept as text until used.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObservationRequest<'a> {
    #[serde(default, borrow)]
    observation: Option<&'a RawValue>,
    #[serde(default, borrow)]
    state: Option<&'a RawValue>,
    #[serde(default, borrow)]
    discount: Option<&'a RawValue>,
    #[serde(default, borrow)]
    k: Option<&'a RawValue>,
    #[serde(default)]
    policies: Option<Vec<String>>,
    #[serde(default, borrow)]
    id: Option<&'a RawValue>,
}

/// Parses a request on a model library: 422 for `state`.
fn model_body<'a, T: Deserialize<'a>>(bytes: &'a [u8], model: &LoadedModel) -> Result<T, ApiError> {
    parse_json(bytes).map_err(|e| match (&e, fields(bytes)) {
        (ApiError::Invalid(_), Some(f)) if f.state.is_some() && f.observation.is_none() => {
            takes_observations(model)
        }
        _ => e,
    })
}

/// The observation of a request, appended to `out`.
fn observation(
    model: &LoadedModel,
    raw: Option<&RawValue>,
    path: &str,
    state: Option<&RawValue>,
    scratch: &mut Vec<f64>,
    out: &mut Vec<f32>,
) -> Result<(), ApiError> {
    let Some(raw) = raw else {
        if state.is_some() {
            return Err(takes_observations(model));
        }
        return Err(ApiError::invalid(
            path,
            format!(
                "required: the observation, {} numbers (the network's input)",
                model.model().observation_size()
            ),
        ));
    };
    if state.is_some() {
        return Err(ApiError::invalid(
            "state",
            "a model library takes \"observation\" alone: leave \"state\" out",
        ));
    }
    read_observation(
        raw.get(),
        path,
        model.model().observation_size(),
        scratch,
        out,
    )
}

/// The order of a request (`None`: the library's default).
fn order(lib: &ModelLibrary, k: Option<&Value>) -> Result<u32, ApiError> {
    match k.filter(|v| !v.is_null()) {
        None => Ok(lib.default_k()),
        Some(v) => Ok(lib.grid().check(Order::from_json(v, "k")?)?),
    }
}

/// The weights of `(discount, k)` on a model library, from the cache.
pub fn model_weights(
    state: &AppState,
    model: &LoadedModel,
    k: u32,
    discount: Discount,
) -> Result<Arc<Weights>, ApiError> {
    let key = WeightKey {
        library: model.uid(),
        k: Order::Post(PostK::saturating(k)),
        discount,
    };
    let grid = model.model().grid();
    Ok(state
        .cache()
        .get_or_compute(key, |d, _| -> Result<Weights, InputError> {
            let c = grid.coefficients(d, k)?;
            Ok(Weights::new(c.c, Some(c.error_bound)))
        })?)
}

/// The order and weights of a request's `discount` and `k`, looked up by
/// their text first (a spec sent before, as sent, needs no parse), else
/// parsed, computed and kept under both keys.
fn spec_weights(
    state: &AppState,
    model: &LoadedModel,
    discount: Option<&RawValue>,
    k: Option<&RawValue>,
) -> Result<(u32, Arc<Weights>), ApiError> {
    let make = || -> Result<(Order, Arc<Weights>), ApiError> {
        let parsed = parse_spec(discount)?;
        let order = order(model.model(), parse_k(k)?.as_ref())?;
        let weights = model_weights(state, model, order, parsed)?;
        Ok((Order::Post(PostK::saturating(order)), weights))
    };
    // A missing spec has no text: it is refused by `parse_spec`.
    let (order, weights) = match discount {
        Some(d) => {
            let key = TextKey::new(model.uid(), d.get(), k.map(RawValue::get));
            state.cache().by_text(key, make)?
        }
        None => make()?,
    };
    // A model library answers Post orders only.
    Ok((
        order.post_k().unwrap_or_else(|| model.model().default_k()),
        weights,
    ))
}

/// A request's row subset (`policies`) as indices in row order.
fn subset(lib: &ModelLibrary, names: Option<&[String]>) -> Result<Option<Vec<usize>>, ApiError> {
    let Some(names) = names else {
        return Ok(None);
    };
    if names.is_empty() {
        return Err(ApiError::invalid(
            "policies",
            "must name at least one row (or be left out)",
        ));
    }
    let mut idx = Vec::with_capacity(names.len());
    for (i, name) in names.iter().enumerate() {
        let p = lib.row_by_name(name).ok_or_else(|| {
            ApiError::invalid(
                format!("policies[{i}]"),
                format!(
                    "unknown row {name:?} (the library's rows are {:?})",
                    lib.rows()
                ),
            )
        })?;
        if idx.contains(&p) {
            return Err(ApiError::invalid(
                format!("policies[{i}]"),
                format!("{name:?} is listed twice"),
            ));
        }
        idx.push(p);
    }
    idx.sort_unstable();
    Ok(Some(idx))
}

/// The network's outputs for the observations of `obs` (`n` of them); its
/// own failure (which a checked network does not have) is a 500.
fn run(model: &LoadedModel, obs: &[f32], n: usize) -> Result<Outputs, ApiError> {
    model
        .model()
        .run(obs, n)
        .map_err(|e| ApiError::Internal(format!("network of {:?}: {e}", model.id())))
}

/// Decides at observation `i` of `outputs` into `d`; 422 where the network's
/// heads are not finite there.
#[allow(clippy::too_many_arguments)]
fn decide_at(
    model: &LoadedModel,
    outputs: &Outputs,
    i: usize,
    k: u32,
    weights: &Weights,
    subset: Option<&[usize]>,
    path: &str,
    d: &mut Decision,
) -> Result<(), ApiError> {
    let at = model.model().at(outputs, i);
    if !at.is_finite() {
        return Err(ApiError::invalid(
            path,
            "the network's heads are not finite at this observation: it lies too far from those the network can answer for",
        ));
    }
    decide_into(&at, Order::Post(PostK::saturating(k)), weights, subset, d);
    d.error_bound = weights.error_bound();
    Ok(())
}

fn write(
    model: &LoadedModel,
    outputs: &Outputs,
    i: usize,
    d: &Decision,
    id: Option<&RawValue>,
    out: &mut Vec<u8>,
) {
    DecisionView::new(&model.model().at(outputs, i), d, id)
        .with_version(model.version())
        .write_json(out);
}

fn parse_spec(raw: Option<&RawValue>) -> Result<Discount, ApiError> {
    let raw = raw.ok_or_else(|| ApiError::invalid("discount", "required: a discount spec"))?;
    let v: Value = serde_json::from_str(raw.get())
        .map_err(|e| ApiError::invalid("discount", e.to_string()))?;
    Ok(Discount::from_json(&v, "discount")?)
}

fn parse_k(raw: Option<&RawValue>) -> Result<Option<Value>, ApiError> {
    raw.map(|k| serde_json::from_str(k.get()).map_err(|e| ApiError::invalid("k", e.to_string())))
        .transpose()
}

/// `POST /v1/libraries/{id}/decide` on a model library.
///
/// # Errors
/// 400 for a body that is not JSON; 422 for a bad field (an observation of
/// the wrong length or with a number that is not finite names the index).
pub fn decide(state: &AppState, model: &LoadedModel, bytes: &[u8]) -> Result<Vec<u8>, ApiError> {
    let req: ObservationRequest = model_body(bytes, model)?;
    if let Some(id) = req.id {
        check_id(id)?;
    }
    let lib = model.model();
    let (mut scratch, mut obs) = (Vec::new(), Vec::with_capacity(lib.observation_size()));
    observation(
        model,
        req.observation,
        "observation",
        req.state,
        &mut scratch,
        &mut obs,
    )?;
    let (k, weights) = spec_weights(state, model, req.discount, req.k)?;
    let rows = subset(lib, req.policies.as_deref())?;
    let outputs = run(model, &obs, 1)?;
    let mut d = Decision::with_capacity(Order::Post(PostK::saturating(k)), lib.rows().len());
    decide_at(
        model,
        &outputs,
        0,
        k,
        &weights,
        rows.as_deref(),
        "observation",
        &mut d,
    )?;
    model.decisions().record(d.chosen);
    let mut out = Vec::with_capacity(96 * (d.values.len() + 1));
    write(model, &outputs, 0, &d, req.id, &mut out);
    Ok(out)
}

/// The spec a batch answered last, as sent, with its order and weights.
struct LastSpec<'a> {
    discount: Option<&'a str>,
    k: Option<&'a str>,
    order: u32,
    weights: Arc<Weights>,
}

/// A valid batch item: its row in the batch given to the network, its
/// order, weights and row subset.
type Ready = (usize, u32, Arc<Weights>, Option<Vec<usize>>);

/// One batch item, parsed and resolved, before the network has run.
struct Item<'a> {
    id: Option<&'a RawValue>,
    ready: Result<Ready, ApiError>,
}

/// `POST /v1/libraries/{id}/decide/batch` on a model library: every item
/// parsed and checked, the network run once on all the observations of the
/// items that are valid, then every item answered in order.
///
/// # Errors
/// 400 for a body that is not JSON; 422 for a body that is not
/// `{"requests": [...]}` or more than [`MAX_BATCH_ITEMS`] requests.
pub fn batch(state: &AppState, model: &LoadedModel, bytes: &[u8]) -> Result<Vec<u8>, ApiError> {
    let req: BatchRequest = parse_json(bytes)?;
    let n = req.requests.len();
    if n > MAX_BATCH_ITEMS {
        return Err(ApiError::invalid(
            "requests",
            format!("{n} requests is more than the {MAX_BATCH_ITEMS} a batch may hold: split it"),
        ));
    }
    let lib = model.model();
    let d_obs = lib.observation_size();
    let mut obs: Vec<f32> = Vec::with_capacity(n * d_obs);
    let mut scratch = Vec::with_capacity(d_obs);
    let mut last: Option<LastSpec<'_>> = None;
    let mut items: Vec<Item<'_>> = Vec::with_capacity(n);
    for (i, raw) in req.requests.iter().enumerate() {
        let text = raw.get();
        let path = || format!("requests[{i}]");
        if !text.starts_with('{') {
            items.push(Item {
                id: None,
                ready: Err(ApiError::invalid(
                    path(),
                    "must be a decide request: an object {\"observation\", \"discount\", …}",
                )),
            });
            continue;
        }
        if nesting_depth(text) > MAX_ITEM_DEPTH {
            items.push(Item {
                id: None,
                ready: Err(ApiError::invalid(
                    path(),
                    format!("is nested more than {MAX_ITEM_DEPTH} levels deep"),
                )),
            });
            continue;
        }
        let parsed: Result<ObservationRequest<'_>, ApiError> = model_body(text.as_bytes(), model)
            .map_err(|e| match e {
                ApiError::Invalid(ie) if ie.path.is_empty() => {
                    ApiError::invalid(path(), ie.message)
                }
                other => other,
            });
        let item = match parsed {
            Err(e) => {
                let id = serde_json::from_str::<ItemId<'_>>(text)
                    .ok()
                    .and_then(|x| x.id)
                    .filter(|id| check_id(id).is_ok());
                Item { id, ready: Err(e) }
            }
            Ok(r) => {
                let ready = (|| {
                    if let Some(id) = r.id {
                        check_id(id)?;
                    }
                    let before = obs.len();
                    let checked = observation(
                        model,
                        r.observation,
                        "observation",
                        r.state,
                        &mut scratch,
                        &mut obs,
                    );
                    if let Err(e) = checked {
                        obs.truncate(before);
                        return Err(e);
                    }
                    let row = before / d_obs;
                    let (dtext, ktext) = (r.discount.map(RawValue::get), r.k.map(RawValue::get));
                    let spec = match &mut last {
                        Some(l) if l.discount == dtext && l.k == ktext => l,
                        slot => {
                            let discount = parse_spec(r.discount);
                            let k = parse_k(r.k).and_then(|k| order(lib, k.as_ref()));
                            let (discount, k) = match (discount, k) {
                                (Ok(d), Ok(k)) => (d, k),
                                (Err(e), _) | (_, Err(e)) => {
                                    obs.truncate(before);
                                    return Err(e);
                                }
                            };
                            let weights = model_weights(state, model, k, discount)?;
                            slot.insert(LastSpec {
                                discount: dtext,
                                k: ktext,
                                order: k,
                                weights,
                            })
                        }
                    };
                    let rows = subset(lib, r.policies.as_deref());
                    match rows {
                        Ok(rows) => Ok((row, spec.order, Arc::clone(&spec.weights), rows)),
                        Err(e) => {
                            obs.truncate(before);
                            Err(e)
                        }
                    }
                })();
                Item { id: r.id, ready }
            }
        };
        items.push(item);
    }
    let rows = obs.len() / d_obs.max(1);
    // Nothing to run when no item is valid (an empty batch included).
    let outputs = if rows > 0 {
        Some(run(model, &obs, rows)?)
    } else {
        None
    };
    let mut d = Decision::with_capacity(
        Order::Post(PostK::saturating(lib.default_k())),
        lib.rows().len(),
    );
    let mut chosen = vec![0u64; lib.rows().len() + 1];
    let mut out = Vec::with_capacity(1024);
    out.extend_from_slice(b"{\"results\":[");
    for (i, item) in items.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        let answered = item
            .ready
            .as_ref()
            .map_err(Clone::clone)
            .and_then(|(row, k, w, sub)| {
                let outputs = outputs.as_ref().ok_or_else(|| {
                    ApiError::Internal("a valid item without a network run".into())
                })?;
                decide_at(
                    model,
                    outputs,
                    *row,
                    *k,
                    w,
                    sub.as_deref(),
                    "observation",
                    &mut d,
                )
                .map(|()| *row)
            });
        match answered {
            Ok(row) => {
                if let Some(outputs) = &outputs {
                    write(model, outputs, row, &d, item.id, &mut out);
                }
                let slot = d.chosen.unwrap_or(lib.rows().len()).min(chosen.len() - 1);
                chosen[slot] += 1;
            }
            Err(e) => {
                let e = match e {
                    ApiError::Invalid(ie) if !ie.path.starts_with("requests[") => {
                        ApiError::invalid(format!("requests[{i}].{}", ie.path), ie.message)
                    }
                    other => other,
                };
                write_item_error(&mut out, &e.problem(), item.id);
            }
        }
        if i == 0 {
            let estimate = (out.len() + out.len() / 8).saturating_mul(n - 1);
            out.reserve(estimate.min(32 << 20));
        }
    }
    out.extend_from_slice(b"]}");
    model.decisions().record_counts(&chosen);
    Ok(out)
}

/// `POST /v1/libraries/{id}/episodes` on a model library.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StartRequest<'a> {
    #[serde(default, borrow)]
    observation: Option<&'a RawValue>,
    #[serde(default, borrow)]
    state: Option<&'a RawValue>,
    #[serde(default, borrow)]
    discount: Option<&'a RawValue>,
    #[serde(default, borrow)]
    k: Option<&'a RawValue>,
}

/// `POST /v1/episodes/{id}/step` on a model library.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StepRequest<'a> {
    #[serde(default, borrow)]
    observation: Option<&'a RawValue>,
    #[serde(default, borrow)]
    state: Option<&'a RawValue>,
}

/// `{"episode", "t", "decision"}` of a model library.
fn episode_body(
    episode: &str,
    t: u64,
    model: &LoadedModel,
    outputs: &Outputs,
    d: &Decision,
) -> Vec<u8> {
    super::decision::episode_body(episode, t, |out| write(model, outputs, 0, d, None, out))
}

/// The first step of an episode on a model library, checked and decided:
/// its spec and order, and its answer once the episode has an id.
pub struct EpisodeStart<'m> {
    /// The spec as given (t = 0).
    pub discount: Discount,
    /// The order.
    pub k: u32,
    model: &'m LoadedModel,
    outputs: Outputs,
    decision: Decision,
}

impl EpisodeStart<'_> {
    /// `{"episode", "t": 0, "decision"}` for the episode `id`.
    pub fn body(&self, id: &str) -> Vec<u8> {
        episode_body(id, 0, self.model, &self.outputs, &self.decision)
    }
}

/// Checks and decides the first step of an episode on a model library.
///
/// # Errors
/// As [`decide`].
pub fn start_episode<'m>(
    state: &AppState,
    model: &'m LoadedModel,
    bytes: &[u8],
) -> Result<EpisodeStart<'m>, ApiError> {
    let req: StartRequest = model_body(bytes, model)?;
    let lib = model.model();
    let obs = lone_observation(model, req.observation, req.state)?;
    let discount = parse_spec(req.discount)?;
    let k = order(lib, parse_k(req.k)?.as_ref())?;
    let (outputs, d) = decide_observation(state, model, k, discount.clone(), &obs)?;
    Ok(EpisodeStart {
        discount,
        k,
        model,
        outputs,
        decision: d,
    })
}

/// The observation of a step, checked before the episode's clock moves.
///
/// # Errors
/// As [`decide`].
pub fn step_observation(model: &LoadedModel, bytes: &[u8]) -> Result<Vec<f32>, ApiError> {
    let req: StepRequest = model_body(bytes, model)?;
    lone_observation(model, req.observation, req.state)
}

/// The decision of step `t` of an episode at `obs` under the shifted spec.
///
/// # Errors
/// As [`decide`].
pub fn step_episode(
    state: &AppState,
    model: &LoadedModel,
    episode: &str,
    t: u64,
    obs: &[f32],
    discount: Discount,
    k: Order,
) -> Result<Vec<u8>, ApiError> {
    let lib = model.model();
    let k = match k {
        Order::Post(k) => k.get(),
        Order::Exact => lib.default_k(),
    };
    let (outputs, d) = decide_observation(state, model, k, discount, obs)?;
    Ok(episode_body(episode, t, model, &outputs, &d))
}

/// The observation of a lone request (not a batch item), checked.
fn lone_observation(
    model: &LoadedModel,
    raw: Option<&RawValue>,
    state: Option<&RawValue>,
) -> Result<Vec<f32>, ApiError> {
    let (mut scratch, mut obs) = (Vec::new(), Vec::new());
    observation(model, raw, "observation", state, &mut scratch, &mut obs)?;
    Ok(obs)
}

/// The network run on one observation and the decision on its heads,
/// counted.
fn decide_observation(
    state: &AppState,
    model: &LoadedModel,
    k: u32,
    discount: Discount,
    obs: &[f32],
) -> Result<(Outputs, Decision), ApiError> {
    let weights = model_weights(state, model, k, discount)?;
    let outputs = run(model, obs, 1)?;
    let rows = model.model().rows().len();
    let mut d = Decision::with_capacity(Order::Post(PostK::saturating(k)), rows);
    decide_at(model, &outputs, 0, k, &weights, None, "observation", &mut d)?;
    model.decisions().record(d.chosen);
    Ok((outputs, d))
}

/// `POST /v1/libraries/{id}/timeline` on a model library.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TimelineRequest<'a> {
    #[serde(default, borrow)]
    observation: Option<&'a RawValue>,
    #[serde(default, borrow)]
    state: Option<&'a RawValue>,
    #[serde(default)]
    policy: Option<String>,
    #[serde(default)]
    k: Option<Value>,
    #[serde(default)]
    points: Option<Value>,
}

/// `POST /v1/libraries/{id}/timeline`: a row's Post-k timeline at an
/// observation, `{"policy", "k", "tau", "g"}` (τ*_i = H^{i/(N−1)}).
///
/// # Errors
/// As [`decide`]; 422 for an unknown row or `points` outside 2..=4096.
pub fn timeline(
    model: &LoadedModel,
    bytes: &[u8],
    points: std::ops::RangeInclusive<u32>,
    default_points: u32,
) -> Result<Vec<u8>, ApiError> {
    let req: TimelineRequest = model_body(bytes, model)?;
    let lib = model.model();
    let obs = lone_observation(model, req.observation, req.state)?;
    let name = req.policy.ok_or_else(|| {
        ApiError::invalid(
            "policy",
            format!("required: a row of the library, one of {:?}", lib.rows()),
        )
    })?;
    let row = lib.row_by_name(&name).ok_or_else(|| {
        ApiError::invalid(
            "policy",
            format!(
                "unknown row {name:?} (the library's rows are {:?})",
                lib.rows()
            ),
        )
    })?;
    let k = order(lib, req.k.as_ref())?;
    let n = match req.points.as_ref().filter(|v| !v.is_null()) {
        None => default_points,
        Some(v) => v
            .as_u64()
            .and_then(|n| u32::try_from(n).ok())
            .filter(|n| points.contains(n))
            .ok_or_else(|| {
                ApiError::invalid(
                    "points",
                    format!(
                        "points = {v} is out of range: give {} to {}",
                        points.start(),
                        points.end()
                    ),
                )
            })?,
    };
    let outputs = run(model, &obs, 1)?;
    let at = lib.at(&outputs, 0);
    if !at.is_finite() {
        return Err(ApiError::invalid(
            "observation",
            "the network's heads are not finite at this observation",
        ));
    }
    let heads = at.heads(row);
    let h = lib.grid().horizon() as f64;
    let last = f64::from(n.saturating_sub(1).max(1));
    let mut out = Vec::with_capacity(64 * n as usize);
    out.extend_from_slice(b"{\"policy\":");
    write_str(&mut out, &name);
    out.extend_from_slice(b",\"k\":");
    let _infallible = serde_json::to_writer(&mut out, &KJson(Order::Post(PostK::saturating(k))));
    let taus: Vec<f64> = (0..n).map(|i| h.powf(f64::from(i) / last)).collect();
    out.extend_from_slice(b",\"tau\":[");
    for (i, t) in taus.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        write_f64(&mut out, *t);
    }
    out.extend_from_slice(b"],\"g\":[");
    let mut bound = 0.0f64;
    for (i, &t) in taus.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        let c = lib.grid().timeline_coefficients(k, t);
        bound = bound.max(c.error_bound);
        write_f64(&mut out, crate::maths::rows::dot(heads, &c.c));
    }
    out.extend_from_slice(b"],\"error_bound\":");
    write_f64(&mut out, bound);
    out.push(b'}');
    Ok(out)
}
