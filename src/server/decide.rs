//! `POST /v1/libraries/{id}/decide` and `…/decide/batch`, and the decision
//! JSON of contract §7 that episodes share.

use super::cache::WeightKey;
use super::error::{ApiError, Problem};
use super::extract::{parse_json, JsonBody, JsonBytes, PathParam};
use super::libraries::library;
use super::state::{AppState, LoadedLibrary};
use crate::library::jsontext::{compact_json, nesting_depth};
use crate::library::{Decision, DecisionView, Library};
use crate::maths::discount::{Discount, Order};
use axum::body::Body;
use axum::extract::State;
use axum::http::{header, HeaderValue};
use axum::response::{IntoResponse, Response};
use serde::Deserialize;
use serde_json::value::RawValue;
use serde_json::Value;
use std::sync::Arc;

/// Most requests in one batch.
pub const MAX_BATCH_ITEMS: usize = 10_000;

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
    id: Option<Box<RawValue>>,
}

/// `{"requests": [...]}`, borrowing from the body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BatchRequest<'a> {
    // Items stay unparsed text until their turn: one parse each, straight
    // into a request, with no intermediate `Value` tree for the whole batch.
    #[serde(borrow)]
    requests: Vec<&'a RawValue>,
}

/// A batch item: a decide request whose fields stay text until used, so
/// that an item repeating the previous item's spec (the common case) costs
/// neither its parse nor a cache lookup.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BatchItemRequest<'a> {
    #[serde(borrow)]
    state: &'a RawValue,
    #[serde(borrow)]
    discount: &'a RawValue,
    #[serde(default, borrow)]
    k: Option<&'a RawValue>,
    #[serde(default)]
    policies: Option<Vec<String>>,
    #[serde(default, borrow)]
    id: Option<&'a RawValue>,
}

/// A batch item's `id`, read on its own when the item is not a valid request.
#[derive(Deserialize)]
struct ItemId<'a> {
    #[serde(default, borrow)]
    id: Option<&'a RawValue>,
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
    if let Some(id) = &req.id {
        check_id(id)?;
    }
    let decision = decide_request(&state, &loaded, &req)?;
    let mut body = Vec::with_capacity(128 * (decision.values.len() + 1));
    DecisionView::new(&loaded.lib, &decision, req.id.as_deref()).write_json(&mut body);
    Ok(json_response(body))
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

/// Batches with bodies at least this long are answered off the async
/// threads (about 64 items).
const BLOCKING_BATCH_BYTES: usize = 4096;

/// `POST /v1/libraries/{id}/decide/batch`.
pub async fn batch(
    State(state): State<AppState>,
    PathParam(id): PathParam<String>,
    JsonBytes(bytes): JsonBytes,
) -> Result<Response, ApiError> {
    let loaded = library(&state, &id)?;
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

/// Deepest nesting of one batch item. The response wraps an echoed `id` in
/// three more levels, and must stay readable by a JSON parser with the usual
/// limit of 128 (the limit a whole batch body had when it was parsed as one).
const MAX_ITEM_DEPTH: usize = 120;

/// Checks an `id` before it is echoed: its text must read back in any JSON
/// parser, and raw text lets through escapes that don't decode (a lone
/// surrogate, `"\ud800"`), which a full parse refuses. Only text with an
/// escape needs that parse.
fn check_id(id: &RawValue) -> Result<(), ApiError> {
    if id.get().contains('\\') {
        serde_json::from_str::<Value>(id.get())
            .map_err(|e| ApiError::invalid("id", e.to_string()))?;
    }
    Ok(())
}

/// Parses a value that is already known to be valid JSON text.
fn reparse(raw: &RawValue, path: &str) -> Result<Value, ApiError> {
    serde_json::from_str(raw.get()).map_err(|e| ApiError::invalid(path, e.to_string()))
}

/// A batch item's `state`: indices and labels without escapes are read from
/// the text; anything else (and every error) goes through [`resolve_state`].
fn resolve_raw_state(lib: &Library, raw: &RawValue) -> Result<usize, ApiError> {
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

/// The `(discount, k)` a batch answered last, as sent, with its order and
/// weights: batches mostly repeat one spec.
struct LastSpec<'a> {
    discount: &'a str,
    k: Option<&'a str>,
    order: Order,
    weights: Arc<[f64]>,
}

/// What answering a batch reuses from item to item.
struct BatchScratch<'a> {
    last: Option<LastSpec<'a>>,
    decision: Decision,
    /// Decisions per chosen policy, then those where none acted: counted
    /// here, added to the metrics once per batch.
    chosen: Vec<u64>,
}

/// Answers a parsed batch item into `scratch.decision`.
fn decide_batch_item<'a>(
    state: &AppState,
    loaded: &LoadedLibrary,
    req: &BatchItemRequest<'a>,
    scratch: &mut BatchScratch<'a>,
) -> Result<(), ApiError> {
    let lib = &loaded.lib;
    let s = resolve_raw_state(lib, req.state)?;
    let (discount, k) = (req.discount.get(), req.k.map(RawValue::get));
    let last = match &mut scratch.last {
        Some(l) if l.discount == discount && l.k == k => l,
        slot => {
            let parsed = Discount::from_json(&reparse(req.discount, "discount")?, "discount")?;
            let k_value = req.k.map(|k| reparse(k, "k")).transpose()?;
            let order = prepare_k(lib, k_value.as_ref())?;
            let weights = cached_weights(state, loaded, order, parsed)?;
            slot.insert(LastSpec {
                discount,
                k,
                order,
                weights,
            })
        }
    };
    let subset = prepare_subset(lib, req.policies.as_deref())?;
    lib.decide_into(
        s,
        last.order,
        &last.weights,
        subset.as_deref(),
        &mut scratch.decision,
    );
    let slot = scratch
        .decision
        .chosen
        .unwrap_or(lib.policies.len())
        .min(scratch.chosen.len() - 1);
    scratch.chosen[slot] += 1;
    Ok(())
}

/// Appends `{"error": problem, "id"?}`.
fn write_item_error(out: &mut Vec<u8>, problem: &Problem, id: Option<&RawValue>) {
    out.extend_from_slice(b"{\"error\":");
    // Writing a problem (strings and a number) into a Vec cannot fail.
    let _infallible = serde_json::to_writer(&mut *out, problem);
    if let Some(id) = id {
        out.extend_from_slice(b",\"id\":");
        out.extend_from_slice(compact_json(id.get()).as_bytes());
    }
    out.push(b'}');
}

/// Answers batch item `i`, from its JSON text, into `out`: the decision, or
/// its own problem.
fn batch_item<'a>(
    state: &AppState,
    loaded: &LoadedLibrary,
    i: usize,
    text: &'a str,
    scratch: &mut BatchScratch<'a>,
    out: &mut Vec<u8>,
) {
    let failed = |out: &mut Vec<u8>, id: Option<&RawValue>, detail: String| {
        let problem = ApiError::invalid(format!("requests[{i}]"), detail).problem();
        write_item_error(out, &problem, id);
    };
    if !text.starts_with('{') {
        return failed(
            out,
            None,
            "must be a decide request: an object {\"state\", \"discount\", …}".into(),
        );
    }
    if nesting_depth(text) > MAX_ITEM_DEPTH {
        return failed(
            out,
            None,
            format!("is nested more than {MAX_ITEM_DEPTH} levels deep"),
        );
    }
    match serde_json::from_str::<BatchItemRequest<'a>>(text) {
        Err(e) => {
            let id = serde_json::from_str::<ItemId<'a>>(text)
                .ok()
                .and_then(|x| x.id)
                .filter(|id| check_id(id).is_ok());
            failed(out, id, e.to_string());
        }
        Ok(req) => {
            if let Some(Err(e)) = req.id.map(check_id) {
                return write_item_error(out, &e.problem(), None);
            }
            match decide_batch_item(state, loaded, &req, scratch) {
                Ok(()) => {
                    DecisionView::new(&loaded.lib, &scratch.decision, req.id).write_json(out);
                }
                Err(e) => write_item_error(out, &e.problem(), req.id),
            }
        }
    }
}

/// Most bytes a batch's answer reserves before it is written (it grows past
/// that as needed).
const MAX_BATCH_RESERVE: usize = 32 << 20;

/// Parses and answers a whole batch body.
fn run_batch(
    state: &AppState,
    loaded: &Arc<LoadedLibrary>,
    body: &[u8],
) -> Result<Vec<u8>, ApiError> {
    let req: BatchRequest = parse_json(body)?;
    let n = req.requests.len();
    if n > MAX_BATCH_ITEMS {
        return Err(ApiError::invalid(
            "requests",
            format!("{n} requests is more than the {MAX_BATCH_ITEMS} a batch may hold: split it"),
        ));
    }
    let lib = &loaded.lib;
    let mut scratch = BatchScratch {
        last: None,
        decision: Decision {
            state: 0,
            k: lib.default_k,
            chosen: None,
            values: Vec::with_capacity(lib.policies.len()),
        },
        chosen: vec![0; lib.policies.len() + 1],
    };
    let mut out = Vec::with_capacity(1024);
    out.extend_from_slice(b"{\"results\":[");
    for (i, raw) in req.requests.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        batch_item(state, loaded, i, raw.get(), &mut scratch, &mut out);
        if i == 0 {
            // Room for the rest at the first item's size, plus a margin, but
            // never more than MAX_BATCH_RESERVE up front: a first item with
            // a large id must not ask for 10 000 copies of itself.
            let estimate = (out.len() + out.len() / 8).saturating_mul(n - 1);
            out.reserve(estimate.min(MAX_BATCH_RESERVE));
        }
    }
    out.extend_from_slice(b"]}");
    loaded.decisions.record_counts(&scratch.chosen);
    Ok(out)
}
