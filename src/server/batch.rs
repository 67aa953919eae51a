//! `POST /v1/libraries/{id}/decide/batch` answered: items parsed one by one
//! straight from their text, a spec repeated from the previous item reused
//! without parsing it or looking it up, one decision buffer for all, and each
//! item's failure answered in its place.

use super::cache::Weights;
use super::cancel::Cancel;
use super::decision::{
    check_id, decide_with, resolve_raw_state, resolve_subset, spec_weights_blocking,
    write_decision, DecideRequest,
};
use super::error::{ApiError, Problem};
use super::extract::{parse_json, parse_json_at};
use super::registry::LoadedLibrary;
use super::state::AppState;
use crate::decision::{compact_json, nesting_depth, Decision};
use crate::maths::discount::Order;
use serde::Deserialize;
use serde_json::value::RawValue;
use std::sync::Arc;

/// Most requests in one batch.
pub const MAX_BATCH_ITEMS: usize = 10_000;

/// `{"requests": [...]}`, borrowing from the body.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct BatchRequest<'a> {
    // Items stay unparsed text until their turn: one parse each, straight
    // into a request, with no intermediate `Value` tree for the whole batch.
    #[serde(borrow)]
    pub(super) requests: Vec<&'a RawValue>,
}

/// A batch item's `id`, read on its own when the item is not a valid request.
#[derive(Deserialize)]
pub(super) struct ItemId<'a> {
    #[serde(default, borrow)]
    pub(super) id: Option<&'a RawValue>,
}

/// Deepest nesting of one batch item. The response wraps an echoed `id` in
/// three more levels, and must stay readable by a JSON parser with the usual
/// limit of 128 (the limit a whole batch body had when it was parsed as one).
pub(super) const MAX_ITEM_DEPTH: usize = 120;

/// The `(discount, k)` a batch answered last, as sent, with its order and
/// weights: batches mostly repeat one spec.
struct LastSpec<'a> {
    discount: &'a str,
    k: Option<&'a str>,
    order: Order,
    weights: Arc<Weights>,
}

/// What answering a batch reuses from item to item.
struct BatchScratch<'a> {
    /// Whether the batch is still wanted.
    cancel: &'a Cancel,
    last: Option<LastSpec<'a>>,
    decision: Decision,
    /// The state `decision` was made at.
    state: usize,
    /// Decisions per chosen policy, then those where none acted: counted
    /// here, added to the metrics once per batch.
    chosen: Vec<u64>,
}

/// Answers a parsed batch item into `scratch.decision`.
fn decide_batch_item<'a>(
    state: &AppState,
    loaded: &LoadedLibrary,
    req: &DecideRequest<'a>,
    scratch: &mut BatchScratch<'a>,
) -> Result<(), ApiError> {
    let lib = loaded.lib();
    let s = resolve_raw_state(lib, req.state)?;
    let (discount, k) = (req.discount.get(), req.k.map(RawValue::get));
    let last = match &mut scratch.last {
        Some(l) if l.discount == discount && l.k == k => l,
        slot => {
            let (order, weights) =
                spec_weights_blocking(state, loaded, req.discount, req.k, scratch.cancel)?;
            slot.insert(LastSpec {
                discount,
                k,
                order,
                weights,
            })
        }
    };
    let subset = resolve_subset(lib, req.policies.as_deref())?;
    decide_with(
        loaded,
        s,
        last.order,
        &last.weights,
        subset.as_deref(),
        &mut scratch.decision,
    );
    scratch.state = s;
    let slot = scratch
        .decision
        .chosen
        .unwrap_or(lib.policies().len())
        .min(scratch.chosen.len() - 1);
    scratch.chosen[slot] += 1;
    Ok(())
}

/// Appends `{"error": problem, "id"?}`.
pub(super) fn write_item_error(out: &mut Vec<u8>, problem: &Problem, id: Option<&RawValue>) {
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
    match serde_json::from_str::<DecideRequest<'a>>(text) {
        Err(e) => {
            let id = serde_json::from_str::<ItemId<'a>>(text)
                .ok()
                .and_then(|x| x.id)
                .filter(|id| check_id(id).is_ok());
            // The path-aware parse, only on the way to an error: its words.
            let base = format!("requests[{i}]");
            let problem = match parse_json_at::<DecideRequest<'_>>(text.as_bytes(), &base) {
                Err(shaped) => shaped,
                Ok(_) => ApiError::invalid(base, e.to_string()),
            };
            write_item_error(out, &problem.problem(), id);
        }
        Ok(req) => {
            if let Some(Err(e)) = req.id.map(check_id) {
                return write_item_error(out, &e.problem(), None);
            }
            match decide_batch_item(state, loaded, &req, scratch) {
                Ok(()) => write_decision(loaded, scratch.state, &scratch.decision, req.id, out),
                Err(e) => write_item_error(out, &e.problem(), req.id),
            }
        }
    }
}

/// Most bytes a batch's answer reserves before it is written (it grows past
/// that as needed).
const MAX_BATCH_RESERVE: usize = 32 << 20;

/// Parses and answers a whole batch body.
pub fn run_batch(
    state: &AppState,
    loaded: &Arc<LoadedLibrary>,
    body: &[u8],
    cancel: &Cancel,
) -> Result<Vec<u8>, ApiError> {
    let req: BatchRequest = parse_json(body)?;
    let n = req.requests.len();
    if n > MAX_BATCH_ITEMS {
        return Err(ApiError::invalid(
            "requests",
            format!("{n} requests is more than the {MAX_BATCH_ITEMS} a batch may hold: split it"),
        ));
    }
    let lib = loaded.lib();
    let mut scratch = BatchScratch {
        cancel,
        last: None,
        decision: Decision::with_capacity(lib.default_k(), lib.policies().len()),
        state: 0,
        chosen: vec![0; lib.policies().len() + 1],
    };
    let mut out = Vec::with_capacity(1024);
    out.extend_from_slice(b"{\"results\":[");
    for (i, raw) in req.requests.iter().enumerate() {
        if cancel.is_cancelled() {
            return Err(ApiError::Timeout);
        }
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
    loaded.decisions().record_counts(&scratch.chosen);
    Ok(out)
}
