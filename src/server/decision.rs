//! The decision path every route that decides shares (decide, batch,
//! episodes, rollout): resolve the request's state, order and policy subset
//! against a library, take the weights of `(spec, k)` from the cache, decide
//! over the source's rows, write the decision JSON.

use super::cache::{TextKey, WeightKey, Weights};
use super::cancel::Cancel;
use super::error::ApiError;
use super::registry::LoadedLibrary;
use super::state::AppState;
use crate::decision::{decide_into, write_str, write_u64, AtState, Decision, DecisionView};
use crate::library::Library;
use crate::maths::discount::{Discount, Order};
use axum::body::Body;
use axum::http::{header, HeaderValue};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::value::RawValue;
use serde_json::Value;
use std::sync::Arc;

/// A decide request (reference §7), its fields kept as the client's text
/// until used (borrowed from the body): a state is read from its text, and a
/// spec sent before is answered from the text index of the cache without
/// being parsed. Batch items are the same.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DecideRequest<'a> {
    /// A state label (string) or index (number).
    #[serde(borrow)]
    pub state: &'a RawValue,
    /// The discount spec.
    #[serde(borrow)]
    pub discount: &'a RawValue,
    /// The order, or the library's default.
    #[serde(default, borrow)]
    pub k: Option<&'a RawValue>,
    /// A policy subset.
    #[serde(default)]
    pub policies: Option<Vec<String>>,
    /// Echoed in the decision.
    #[serde(default, borrow)]
    pub id: Option<&'a RawValue>,
}

/// Parses a value that is already known to be valid JSON text.
fn reparse(raw: &RawValue, path: &str) -> Result<Value, ApiError> {
    serde_json::from_str(raw.get()).map_err(|e| ApiError::invalid(path, e.to_string()))
}

/// A request's `state` from its text: indices and labels without escapes
/// are read directly; anything else (and every error) goes through
/// [`resolve_state`].
pub fn resolve_raw_state(lib: &Library, raw: &RawValue) -> Result<usize, ApiError> {
    let text = raw.get();
    let quick = match text.as_bytes() {
        [b'0'..=b'9', ..] => text.parse::<usize>().ok().filter(|&s| s < lib.n_states()),
        [b'"', label @ .., b'"'] if !label.contains(&b'\\') => std::str::from_utf8(label)
            .ok()
            .and_then(|l| lib.state_by_label(l)),
        _ => None,
    };
    match quick {
        Some(s) => Ok(s),
        None => resolve_state(lib, &reparse(raw, "state")?),
    }
}

/// A request's `(discount, k)` as sent, parsed and checked on `lib`: the
/// order and the spec.
fn parse_spec(
    lib: &Library,
    discount: &RawValue,
    k: Option<&RawValue>,
) -> Result<(Order, Discount), ApiError> {
    let parsed = Discount::from_json(&reparse(discount, "discount")?, "discount")?;
    let k_value = k.map(|k| reparse(k, "k")).transpose()?;
    Ok((resolve_k(lib, k_value.as_ref())?, parsed))
}

/// The order and weights of a request's `(discount, k)` as sent: from the
/// cache's text index when this text was seen on this library, else parsed,
/// checked and weighted (see [`weights_for`]).
pub async fn spec_weights(
    state: &AppState,
    loaded: &Arc<LoadedLibrary>,
    discount: &RawValue,
    k: Option<&RawValue>,
) -> Result<(Order, Arc<Weights>), ApiError> {
    let key = TextKey::new(loaded.uid(), discount.get(), k.map(RawValue::get));
    if let Some(hit) = state.cache().get_text(&key) {
        return Ok(hit);
    }
    let (order, parsed) = parse_spec(loaded.lib(), discount, k)?;
    let weights = weights_for(state, loaded, order, parsed).await?;
    state.cache().insert_text(key, order, Arc::clone(&weights));
    Ok((order, weights))
}

/// [`spec_weights`] for work already off the async threads, stopped by `cancel`.
pub fn spec_weights_blocking(
    state: &AppState,
    loaded: &LoadedLibrary,
    discount: &RawValue,
    k: Option<&RawValue>,
    cancel: &Cancel,
) -> Result<(Order, Arc<Weights>), ApiError> {
    let key = TextKey::new(loaded.uid(), discount.get(), k.map(RawValue::get));
    state.cache().by_text(key, || {
        let (order, parsed) = parse_spec(loaded.lib(), discount, k)?;
        Ok((order, cached_weights(state, loaded, order, parsed, cancel)?))
    })
}

/// A request's `state`, as 422 if unknown.
pub fn resolve_state(lib: &Library, v: &Value) -> Result<usize, ApiError> {
    Ok(lib.resolve_state(v, "state")?)
}

/// Checks that `lib` answers order `k`; `path` names the field in the error.
pub fn check_k(lib: &Library, k: Order, path: &str) -> Result<Order, ApiError> {
    lib.check_order(k)
        .map(|()| k)
        .map_err(|e| ApiError::invalid(path, e.message))
}

/// A request's `k`, or the library's default.
pub fn resolve_k(lib: &Library, k: Option<&Value>) -> Result<Order, ApiError> {
    let k = match k {
        None => lib.default_k(),
        Some(v) => Order::from_json(v, "k")?,
    };
    check_k(lib, k, "k")
}

/// A request's policy subset as indices in library order.
pub fn resolve_subset(
    lib: &Library,
    names: Option<&[String]>,
) -> Result<Option<Vec<usize>>, ApiError> {
    let Some(names) = names else {
        return Ok(None);
    };
    if names.is_empty() {
        return Err(ApiError::invalid(
            "policies",
            "must name at least one policy (or be left out)",
        ));
    }
    let mut idx = Vec::with_capacity(names.len());
    for (i, name) in names.iter().enumerate() {
        let p = lib.policy_by_name(name).ok_or_else(|| {
            ApiError::invalid(
                format!("policies[{i}]"),
                format!("unknown policy {name:?}; {}", lib.policy_hint()),
            )
        })?;
        if idx.contains(&p) {
            return Err(ApiError::invalid(
                format!("policies[{i}]"),
                format!("policy {name:?} is listed twice"),
            ));
        }
        idx.push(p);
    }
    idx.sort_unstable();
    Ok(Some(idx))
}

/// Weights costing more than this (see [`Library::weights_cost`]: about a
/// microsecond each, so a few milliseconds) are computed off the async
/// threads, where a timeout or a client going away can stop them.
const INLINE_WEIGHT_COST: usize = 4096;

/// The weights of `(discount, k)` on `loaded`, from the cache or computed
/// here, giving up when `cancel` says so (then the request's own timeout
/// answers it). For work already off the async threads.
pub fn cached_weights(
    state: &AppState,
    loaded: &LoadedLibrary,
    k: Order,
    discount: Discount,
    cancel: &Cancel,
) -> Result<Arc<Weights>, ApiError> {
    let key = WeightKey {
        library: loaded.uid(),
        k,
        discount,
    };
    if let Some(w) = state.cache().get(&key) {
        return Ok(w);
    }
    let (w, bound) = loaded
        .lib()
        .weights_with_bound_until(&key.discount, k, &|| cancel.is_cancelled())?
        .ok_or(ApiError::Timeout)?;
    let weights = Arc::new(Weights::new(without_trailing_zeros(w), bound));
    state.cache().insert(key, Arc::clone(&weights));
    Ok(weights)
}

/// [`cached_weights`] for an async handler: costly weights are computed on
/// a blocking thread, stopped when the handler's future is dropped.
pub async fn weights_for(
    state: &AppState,
    loaded: &Arc<LoadedLibrary>,
    k: Order,
    discount: Discount,
) -> Result<Arc<Weights>, ApiError> {
    if loaded.lib().weights_cost(&discount, k) <= INLINE_WEIGHT_COST {
        return cached_weights(state, loaded, k, discount, &Cancel::never());
    }
    let (cancel, _stops_when_dropped) = Cancel::new();
    let (st, lib) = (state.clone(), Arc::clone(loaded));
    tokio::task::spawn_blocking(move || cached_weights(&st, &lib, k, discount, &cancel))
        .await
        .map_err(|e| ApiError::Internal(format!("weights task failed: {e}")))?
}

/// Weights with their trailing zeros dropped: a value is a dot product over
/// the weights' length (see [`Library::value`]), so a horizon of T steps
/// reads about 4T of the H timeline entries (past that its weights are
/// exactly 0), not all of them.
fn without_trailing_zeros(mut w: Vec<f64>) -> Vec<f64> {
    let len = w.iter().rposition(|&x| x != 0.0).map_or(0, |i| i + 1);
    w.truncate(len);
    w
}

/// The decision at a resolved state with weights already at hand, into
/// `out`; not counted (a batch counts its decisions once).
pub fn decide_with(
    loaded: &LoadedLibrary,
    s: usize,
    k: Order,
    weights: &Weights,
    subset: Option<&[usize]>,
    out: &mut Decision,
) {
    decide_into(&AtState::new(loaded.lib(), s), k, weights, subset, out);
    out.error_bound = weights.error_bound();
}

/// The decision at a resolved state, with weights from [`weights_for`], counted.
pub async fn decide_at(
    state: &AppState,
    loaded: &Arc<LoadedLibrary>,
    s: usize,
    k: Order,
    discount: Discount,
    subset: Option<&[usize]>,
) -> Result<Decision, ApiError> {
    let weights = weights_for(state, loaded, k, discount).await?;
    Ok(decide_counted(loaded, s, k, &weights, subset))
}

/// The decision at a resolved state with these weights, counted.
pub fn decide_counted(
    loaded: &LoadedLibrary,
    s: usize,
    k: Order,
    weights: &Weights,
    subset: Option<&[usize]>,
) -> Decision {
    let mut d = Decision::with_capacity(k, loaded.lib().policies().len());
    decide_with(loaded, s, k, weights, subset, &mut d);
    loaded.decisions().record(d.chosen);
    d
}

/// `{"episode", "t", "decision"}`, the decision written by `decision`
/// (as decide writes it).
pub fn episode_body(episode: &str, t: u64, decision: impl FnOnce(&mut Vec<u8>)) -> Vec<u8> {
    let mut out = Vec::with_capacity(512);
    out.extend_from_slice(b"{\"episode\":");
    write_str(&mut out, episode);
    out.extend_from_slice(b",\"t\":");
    write_u64(&mut out, t);
    out.extend_from_slice(b",\"decision\":");
    decision(&mut out);
    out.push(b'}');
    out
}

/// Appends the decision JSON of `d`, made at state `s` of `loaded`, echoing
/// `id`, with the version of `loaded`.
pub fn write_decision(
    loaded: &LoadedLibrary,
    s: usize,
    d: &Decision,
    id: Option<&RawValue>,
    out: &mut Vec<u8>,
) {
    DecisionView::new(&AtState::new(loaded.lib(), s), d, id)
        .with_version(loaded.version())
        .write_json(out);
}

/// Checks an `id` before it is echoed: its text must read back in any JSON
/// parser, and raw text lets through escapes that don't decode (a lone
/// surrogate, `"\ud800"`), which a full parse refuses. Only text with an
/// escape needs that parse.
pub fn check_id(id: &RawValue) -> Result<(), ApiError> {
    if id.get().contains('\\') {
        serde_json::from_str::<Value>(id.get())
            .map_err(|e| ApiError::invalid("id", e.to_string()))?;
    }
    Ok(())
}

/// A JSON body already written.
pub fn json_response(body: Vec<u8>) -> Response {
    let mut resp = Body::from(body).into_response();
    resp.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    resp
}
