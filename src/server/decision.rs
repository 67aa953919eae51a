//! The decision path every route that decides shares (decide, batch,
//! episodes, rollout): resolve the request's state, order and policy subset
//! against a library, take the weights of `(spec, k)` from the cache, decide
//! over the source's rows, write the decision JSON.

use super::cache::{WeightKey, Weights};
use super::error::ApiError;
use super::registry::LoadedLibrary;
use super::state::AppState;
use crate::decision::{decide_into, AtState, Decision, DecisionView};
use crate::library::Library;
use crate::maths::discount::{Discount, Order};
use axum::body::Body;
use axum::http::{header, HeaderValue};
use axum::response::{IntoResponse, Response};
use serde_json::value::RawValue;
use serde_json::Value;
use std::sync::Arc;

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
            ApiError::invalid(format!("policies[{i}]"), format!("unknown policy {name:?}"))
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

/// The weights of `(discount, k)` on `loaded`, from the cache.
pub fn cached_weights(
    state: &AppState,
    loaded: &LoadedLibrary,
    k: Order,
    discount: Discount,
) -> Result<Arc<Weights>, ApiError> {
    let key = WeightKey {
        library: loaded.uid(),
        k,
        discount,
    };
    Ok(state.cache().get_or_compute(key, |d, k| {
        let (w, bound) = loaded.lib().weights_with_bound(d, k)?;
        Ok(Weights::new(without_trailing_zeros(w), bound))
    })?)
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

/// The decision at a resolved state, with cached weights, counted.
pub fn decide_at(
    state: &AppState,
    loaded: &LoadedLibrary,
    s: usize,
    k: Order,
    discount: Discount,
    subset: Option<&[usize]>,
) -> Result<Decision, ApiError> {
    let weights = cached_weights(state, loaded, k, discount)?;
    let mut d = Decision::with_capacity(k, loaded.lib().policies().len());
    decide_with(loaded, s, k, &weights, subset, &mut d);
    loaded.decisions().record(d.chosen);
    Ok(d)
}

/// Appends the decision JSON of `d`, made at state `s` of `loaded`, echoing `id`.
pub fn write_decision(
    loaded: &LoadedLibrary,
    s: usize,
    d: &Decision,
    id: Option<&RawValue>,
    out: &mut Vec<u8>,
) {
    DecisionView::new(&AtState::new(loaded.lib(), s), d, id).write_json(out);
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
