//! `POST /v1/libraries/{id}/decide` and `…/decide/batch`, and the decision
//! JSON of contract §7 that episodes share.

use super::cache::WeightKey;
use super::error::{ApiError, Problem};
use super::extract::{JsonBody, PathParam};
use super::libraries::library;
use super::state::{AppState, LoadedLibrary};
use crate::library::{Decision, DecisionView, Library};
use crate::maths::discount::{Discount, Order};
use axum::body::Body;
use axum::extract::State;
use axum::http::{header, HeaderValue};
use axum::response::{IntoResponse, Response};
use axum::Json;
use serde::ser::{SerializeMap, SerializeSeq};
use serde::{Deserialize, Serialize, Serializer};
use serde_json::value::RawValue;
use serde_json::Value;
use std::sync::Arc;

/// Most requests in one batch.
pub const MAX_BATCH_ITEMS: usize = 10_000;

/// Batches at least this long are answered off the async threads.
const BLOCKING_BATCH_ITEMS: usize = 64;

/// A decide request (contract §7).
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
    id: Option<Value>,
}

/// `{"requests": [...]}`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BatchRequest {
    // Items stay unparsed text until their turn: one parse each, straight
    // into a request, with no intermediate `Value` tree for the whole batch.
    requests: Vec<Box<RawValue>>,
}

/// A batch item's `id`, read on its own when the item is not a valid request.
#[derive(Deserialize)]
struct ItemId {
    #[serde(default)]
    id: Option<Value>,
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
pub fn prepare_k(lib: &Library, k: Option<&Value>) -> Result<Order, ApiError> {
    let k = match k {
        None => lib.default_k,
        Some(v) => Order::from_json(v, "k")?,
    };
    check_k(lib, k, "k")
}

/// A request's policy subset as indices in library order.
fn prepare_subset(lib: &Library, names: Option<&[String]>) -> Result<Option<Vec<usize>>, ApiError> {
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
fn cached_weights(
    state: &AppState,
    loaded: &LoadedLibrary,
    k: Order,
    discount: Discount,
) -> Result<Arc<[f64]>, ApiError> {
    let key = WeightKey {
        library: loaded.uid,
        k,
        discount,
    };
    Ok(state.cache().get_or_compute(key, |d, k| {
        loaded.lib.weights(d, k).map(without_trailing_zeros)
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

/// The decision at a resolved state, with cached weights.
pub fn decide_prepared(
    state: &AppState,
    loaded: &LoadedLibrary,
    s: usize,
    k: Order,
    discount: Discount,
    subset: Option<&[usize]>,
) -> Result<Decision, ApiError> {
    let weights = cached_weights(state, loaded, k, discount)?;
    let decision = loaded.lib.decide(s, k, &weights, subset);
    loaded.decisions.record(decision.chosen);
    Ok(decision)
}

/// The last `(discount, k)` of a batch that was answered, as sent, with its
/// order and weights: batches mostly repeat one spec, and an item whose
/// `discount` and `k` equal the previous item's needs neither their parse
/// nor a cache lookup.
struct LastSpec {
    discount: Value,
    k: Option<Value>,
    order: Order,
    weights: Arc<[f64]>,
}

/// [`decide_request`] for a batch item, reusing `last` when the item's spec
/// is the same JSON.
fn decide_batch_item(
    state: &AppState,
    loaded: &LoadedLibrary,
    req: DecideRequest,
    last: &mut Option<LastSpec>,
) -> Result<Decision, ApiError> {
    let lib = &loaded.lib;
    let s = resolve_state(lib, &req.state)?;
    let (order, weights) = match last {
        Some(l) if l.discount == req.discount && l.k == req.k => (l.order, Arc::clone(&l.weights)),
        _ => {
            let discount = Discount::from_json(&req.discount, "discount")?;
            let order = prepare_k(lib, req.k.as_ref())?;
            let weights = cached_weights(state, loaded, order, discount)?;
            *last = Some(LastSpec {
                discount: req.discount,
                k: req.k,
                order,
                weights: Arc::clone(&weights),
            });
            (order, weights)
        }
    };
    let subset = prepare_subset(lib, req.policies.as_deref())?;
    let decision = lib.decide(s, order, &weights, subset.as_deref());
    loaded.decisions.record(decision.chosen);
    Ok(decision)
}

/// Validates and answers one decide request.
fn decide_request(
    state: &AppState,
    loaded: &LoadedLibrary,
    req: &DecideRequest,
) -> Result<Decision, ApiError> {
    let lib = &loaded.lib;
    let s = resolve_state(lib, &req.state)?;
    let discount = Discount::from_json(&req.discount, "discount")?;
    let k = prepare_k(lib, req.k.as_ref())?;
    let subset = prepare_subset(lib, req.policies.as_deref())?;
    decide_prepared(state, loaded, s, k, discount, subset.as_deref())
}

/// `POST /v1/libraries/{id}/decide`.
pub async fn decide(
    State(state): State<AppState>,
    PathParam(id): PathParam<String>,
    JsonBody(req): JsonBody<DecideRequest>,
) -> Result<Response, ApiError> {
    let loaded = library(&state, &id)?;
    let decision = decide_request(&state, &loaded, &req)?;
    Ok(Json(DecisionView::new(&loaded.lib, &decision, req.id.as_ref())).into_response())
}

/// `POST /v1/libraries/{id}/decide/batch`.
pub async fn batch(
    State(state): State<AppState>,
    PathParam(id): PathParam<String>,
    JsonBody(req): JsonBody<BatchRequest>,
) -> Result<Response, ApiError> {
    let loaded = library(&state, &id)?;
    let n = req.requests.len();
    if n > MAX_BATCH_ITEMS {
        return Err(ApiError::invalid(
            "requests",
            format!("{n} requests is more than the {MAX_BATCH_ITEMS} a batch may hold: split it"),
        ));
    }
    let body = if n >= BLOCKING_BATCH_ITEMS {
        let st = state.clone();
        tokio::task::spawn_blocking(move || run_batch(&st, &loaded, req.requests))
            .await
            .map_err(|e| ApiError::Internal(format!("batch task failed: {e}")))??
    } else {
        run_batch(&state, &loaded, req.requests)?
    };
    let mut resp = Body::from(body).into_response();
    resp.headers_mut().insert(
        header::CONTENT_TYPE,
        HeaderValue::from_static("application/json"),
    );
    Ok(resp)
}

enum Outcome {
    Decided(Decision),
    Failed(Problem),
}

struct BatchItem {
    id: Option<Value>,
    outcome: Outcome,
}

/// Deepest nesting of one batch item. The response wraps an echoed `id` in
/// three more levels, and must stay readable by a JSON parser with the usual
/// limit of 128 (the limit a whole batch body had when it was parsed as one).
const MAX_ITEM_DEPTH: usize = 120;

/// How deeply arrays and objects nest in `text`, valid JSON (strings skipped).
fn nesting_depth(text: &str) -> usize {
    let (mut depth, mut deepest) = (0usize, 0usize);
    let (mut in_string, mut escaped) = (false, false);
    for b in text.bytes() {
        if in_string {
            match b {
                _ if escaped => escaped = false,
                b'\\' => escaped = true,
                b'"' => in_string = false,
                _ => {}
            }
            continue;
        }
        match b {
            b'"' => in_string = true,
            b'[' | b'{' => {
                depth += 1;
                deepest = deepest.max(depth);
            }
            b']' | b'}' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    deepest
}

/// One batch item, from its JSON text: the decision, or its own problem.
fn batch_item(
    state: &AppState,
    loaded: &LoadedLibrary,
    i: usize,
    text: &str,
    last: &mut Option<LastSpec>,
) -> BatchItem {
    let failed = |id: Option<Value>, detail: String| BatchItem {
        id,
        outcome: Outcome::Failed(ApiError::invalid(format!("requests[{i}]"), detail).problem()),
    };
    if !text.starts_with('{') {
        return failed(
            None,
            "must be a decide request: an object {\"state\", \"discount\", …}".into(),
        );
    }
    if nesting_depth(text) > MAX_ITEM_DEPTH {
        return failed(
            None,
            format!("is nested more than {MAX_ITEM_DEPTH} levels deep"),
        );
    }
    match serde_json::from_str::<DecideRequest>(text) {
        Err(e) => {
            let id = serde_json::from_str::<ItemId>(text)
                .ok()
                .and_then(|x| x.id)
                .filter(|v| !v.is_null());
            failed(id, e.to_string())
        }
        Ok(mut req) => {
            let id = req.id.take().filter(|v| !v.is_null());
            let outcome = match decide_batch_item(state, loaded, req, last) {
                Ok(d) => Outcome::Decided(d),
                Err(e) => Outcome::Failed(e.problem()),
            };
            BatchItem { id, outcome }
        }
    }
}

fn run_batch(
    state: &AppState,
    loaded: &Arc<LoadedLibrary>,
    requests: Vec<Box<RawValue>>,
) -> Result<Vec<u8>, ApiError> {
    let mut last = None;
    let items: Vec<BatchItem> = requests
        .into_iter()
        .enumerate()
        .map(|(i, raw)| batch_item(state, loaded, i, raw.get(), &mut last))
        .collect();
    let body = BatchBody {
        lib: &loaded.lib,
        items: &items,
    };
    serde_json::to_vec(&body).map_err(|e| ApiError::Internal(format!("cannot encode a batch: {e}")))
}

struct BatchBody<'a> {
    lib: &'a Library,
    items: &'a [BatchItem],
}

impl Serialize for BatchBody<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        struct Results<'a>(&'a BatchBody<'a>);
        impl Serialize for Results<'_> {
            fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
                let mut seq = s.serialize_seq(Some(self.0.items.len()))?;
                for item in self.0.items {
                    match &item.outcome {
                        Outcome::Decided(d) => seq.serialize_element(&DecisionView::new(
                            self.0.lib,
                            d,
                            item.id.as_ref(),
                        ))?,
                        Outcome::Failed(p) => seq.serialize_element(&ItemError {
                            error: p,
                            id: item.id.as_ref(),
                        })?,
                    }
                }
                seq.end()
            }
        }
        let mut map = s.serialize_map(Some(1))?;
        map.serialize_entry("results", &Results(self))?;
        map.end()
    }
}

#[derive(Serialize)]
struct ItemError<'a> {
    error: &'a Problem,
    #[serde(skip_serializing_if = "Option::is_none")]
    id: Option<&'a Value>,
}
