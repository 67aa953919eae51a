//! Answers from value heads sent inline, no library needed (reference §7.10):
//! `POST /v1/weights` (the coefficients themselves), `POST /v1/decide` (one
//! value matrix) and `POST /v1/decide/batch` (many, on one grid and spec).
//!
//! The grid is factorised once per `(gammas, precision, H)` ([`GridCache`]),
//! the coefficients of `(spec, k)` once per grid ([`WeightCache`], keyed by
//! the grid's uid), and a decision is the one decision path of
//! [`crate::decision`] over a [`Heads`] source.
//!
//! [`GridCache`]: super::grids::GridCache
//! [`WeightCache`]: super::cache::WeightCache

use super::batch::MAX_BATCH_ITEMS;
use super::cache::{WeightKey, Weights};
use super::decision::check_id;
use super::error::ApiError;
use super::extract::parse_json;
use super::grids::LoadedGrid;
use super::numbers::{read_matrix, read_vector};
use super::state::AppState;
use crate::decision::{decide_into, write_f64, write_u64, Decision, DecisionView, Heads};
use crate::library::{DEFAULT_LAPLACE_HORIZON, MAX_HORIZON};
use crate::maths::discount::{Discount, Order, PostK};
use crate::maths::InputError;
use serde::Deserialize;
use serde_json::value::RawValue;
use serde_json::Value;
use std::sync::Arc;

/// Largest H of heads sent inline (a library's may be up to
/// [`MAX_HORIZON`]): a new grid's factorisation and every new spec's
/// bound cost time in proportion to H.
pub const MAX_INLINE_HORIZON: usize = 65_536;

const _: () = assert!(MAX_INLINE_HORIZON <= MAX_HORIZON);

/// The body of the three routes; each refuses the fields it does not take.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeadsRequest<'a> {
    #[serde(default, borrow)]
    gammas: Option<&'a RawValue>,
    #[serde(default)]
    discount: Option<Value>,
    #[serde(default)]
    precision: Option<Value>,
    #[serde(default)]
    k: Option<Value>,
    #[serde(default)]
    horizon: Option<Value>,
    #[serde(default, borrow)]
    values: Option<&'a RawValue>,
    #[serde(default)]
    names: Option<Vec<String>>,
    #[serde(default, borrow)]
    id: Option<&'a RawValue>,
}

/// The grid, order and weights of a request.
pub struct Resolved {
    grid: Arc<LoadedGrid>,
    k: u32,
    weights: Arc<Weights>,
}

fn required<T>(v: Option<T>, path: &str, what: &str) -> Result<T, ApiError> {
    v.ok_or_else(|| ApiError::invalid(path, format!("required: {what}")))
}

/// `precision`: a number in (0, 1).
fn precision(v: Option<&Value>) -> Result<f64, ApiError> {
    let v = required(
        v,
        "precision",
        "the relative precision ε of the heads (|V̂_j − V_j| ≤ ε·Σ|g|, e.g. 1e-3 for a network's estimates); the error bound and max_k depend on it",
    )?;
    match v.as_f64() {
        Some(p) if p > 0.0 && p < 1.0 => Ok(p),
        _ => Err(ApiError::invalid(
            "precision",
            format!("must be a number in (0, 1), got {v}"),
        )),
    }
}

/// `horizon`: an integer 1..=MAX_INLINE_HORIZON, default the Laplace-only
/// library default.
fn horizon(v: Option<&Value>) -> Result<usize, ApiError> {
    let Some(v) = v.filter(|v| !v.is_null()) else {
        return Ok(DEFAULT_LAPLACE_HORIZON);
    };
    let h = v.as_u64().or_else(|| {
        v.as_f64()
            .filter(|x| x.fract() == 0.0 && *x >= 0.0)
            .map(|x| x as u64)
    });
    match h.and_then(|h| usize::try_from(h).ok()) {
        Some(h) if (1..=MAX_INLINE_HORIZON).contains(&h) => Ok(h),
        _ => Err(ApiError::invalid(
            "horizon",
            format!("must be an integer from 1 to {MAX_INLINE_HORIZON}, got {v}"),
        )),
    }
}

/// Refuses a field a route does not take.
fn refuse<T>(v: &Option<T>, field: &str, why: &str) -> Result<(), ApiError> {
    match v {
        Some(_) => Err(ApiError::invalid(field, why.to_string())),
        None => Ok(()),
    }
}

/// Resolves grid, spec and k, and takes the weights from the cache.
///
/// # Errors
/// 422 for a missing or invalid field, naming it.
pub fn resolve(state: &AppState, req: &HeadsRequest<'_>) -> Result<Resolved, ApiError> {
    let gammas_raw = required(
        req.gammas,
        "gammas",
        "the γ grid of the heads (8 to 512 factors, strictly increasing in (0, 1))",
    )?;
    let mut gammas = Vec::with_capacity(64);
    read_vector(gammas_raw.get(), "gammas", &mut gammas)?;
    let precision = precision(req.precision.as_ref())?;
    let horizon = horizon(req.horizon.as_ref())?;
    let discount = Discount::from_json(
        required(req.discount.as_ref(), "discount", "a discount spec")?,
        "discount",
    )?;
    let grid = state
        .grids()
        .get_or_build(&gammas, precision, horizon)
        .map_err(ApiError::from)?;
    let k = match req.k.as_ref().filter(|v| !v.is_null()) {
        None => grid.grid().default_k(),
        Some(v) => grid.grid().check(Order::from_json(v, "k")?)?,
    };
    let key = WeightKey {
        library: grid.uid(),
        k: Order::Post(PostK::saturating(k)),
        discount,
    };
    let g = grid.grid();
    let weights = state
        .cache()
        .get_or_compute(key, |d, _| -> Result<Weights, InputError> {
            let c = g.coefficients(d, k)?;
            Ok(Weights::new(c.c, Some(c.error_bound)))
        })?;
    Ok(Resolved { grid, k, weights })
}

/// `POST /v1/weights`: `{"coefficients", "k", "max_k", "error_bound"}`.
///
/// # Errors
/// 400 for a body that is not JSON, 422 for an invalid field.
pub fn weights_body(state: &AppState, body: &[u8]) -> Result<Vec<u8>, ApiError> {
    let req: HeadsRequest = parse_json(body)?;
    let no_values =
        "POST /v1/weights takes a grid and a spec only; send value rows to POST /v1/decide";
    refuse(&req.values, "values", no_values)?;
    refuse(&req.names, "names", no_values)?;
    refuse(&req.id, "id", no_values)?;
    let r = resolve(state, &req)?;
    let mut out = Vec::with_capacity(32 * r.weights.len() + 96);
    out.extend_from_slice(b"{\"coefficients\":[");
    for (i, c) in r.weights.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        write_f64(&mut out, *c);
    }
    out.extend_from_slice(b"],\"k\":");
    write_u64(&mut out, u64::from(r.k));
    out.extend_from_slice(b",\"max_k\":");
    write_u64(&mut out, u64::from(r.grid.grid().max_k()));
    out.extend_from_slice(b",\"error_bound\":");
    write_f64(&mut out, r.weights.error_bound().unwrap_or(0.0));
    out.push(b'}');
    Ok(out)
}

/// Row names: those sent (one per row), else `"0"`, `"1"`, ….
fn check_names(names: Option<&[String]>, rows: usize, path: &str) -> Result<(), ApiError> {
    match names {
        Some(n) if n.len() != rows => Err(ApiError::invalid(
            "names",
            format!(
                "{} names for {rows} rows of {path}: give one name per row (or leave names out)",
                n.len()
            ),
        )),
        _ => Ok(()),
    }
}

/// `"0"`, `"1"`, … up to at least `rows` names.
fn index_names(names: &mut Vec<String>, rows: usize) {
    while names.len() < rows {
        names.push(names.len().to_string());
    }
}

/// Decides among the `rows` rows in `flat` into `out` (JSON).
fn decide_rows(
    r: &Resolved,
    flat: &[f64],
    names: &[String],
    id: Option<&RawValue>,
    d: &mut Decision,
    out: &mut Vec<u8>,
) {
    let m = r.grid.grid().gammas().len();
    let heads = Heads::new(flat, m, names);
    let k = Order::Post(PostK::saturating(r.k));
    decide_into(&heads, k, &r.weights, None, d);
    d.error_bound = r.weights.error_bound();
    DecisionView::new(&heads, d, id).write_json(out);
}

/// `POST /v1/decide`: the decision among the rows of `values`.
///
/// # Errors
/// 400 for a body that is not JSON, 422 for an invalid field.
pub fn decide_body(state: &AppState, body: &[u8]) -> Result<Vec<u8>, ApiError> {
    let req: HeadsRequest = parse_json(body)?;
    if let Some(id) = req.id {
        check_id(id)?;
    }
    let values = required(
        req.values,
        "values",
        "one row of heads per policy or action, [[V_γ1, …, V_γm], …] in the ordinary convention V_γ = Σ_t γ^t r_t",
    )?;
    let r = resolve(state, &req)?;
    let m = r.grid.grid().gammas().len();
    let mut flat = Vec::with_capacity(4 * m);
    let rows = read_matrix(values.get(), "values", m, &mut flat)?;
    if rows == 0 {
        return Err(ApiError::invalid("values", "must hold at least one row"));
    }
    check_names(req.names.as_deref(), rows, "values")?;
    let mut default_names = Vec::new();
    let names = match &req.names {
        Some(n) => n.as_slice(),
        None => {
            index_names(&mut default_names, rows);
            &default_names
        }
    };
    let mut d = Decision::with_capacity(Order::Post(PostK::saturating(r.k)), rows);
    let mut out = Vec::with_capacity(96 * (rows + 1));
    decide_rows(&r, &flat, names, req.id, &mut d, &mut out);
    Ok(out)
}

/// `POST /v1/decide/batch` with heads: `{"results": [decision or {"error"}]}`,
/// one per matrix of `values`.
///
/// # Errors
/// 400 for a body that is not JSON, 422 for an invalid grid, spec, k or
/// precision, or more than [`MAX_BATCH_ITEMS`] matrices (a bad matrix fails
/// on its own).
pub fn batch_body(state: &AppState, body: &[u8]) -> Result<Vec<u8>, ApiError> {
    let req: HeadsRequest = parse_json(body)?;
    refuse(
        &req.id,
        "id",
        "a batch of value matrices takes no id: its results come in the order of values",
    )?;
    let values = required(
        req.values,
        "values",
        "the value matrices, one per decision: [[[V_γ1, …, V_γm] per row] per matrix]",
    )?;
    let matrices: Vec<&RawValue> = serde_json::from_str(values.get()).map_err(|_| {
        ApiError::invalid(
            "values",
            "must be an array of value matrices (one [[V_γ1, …, V_γm], …] per decision)",
        )
    })?;
    if matrices.len() > MAX_BATCH_ITEMS {
        return Err(ApiError::invalid(
            "values",
            format!(
                "{} matrices is more than the {MAX_BATCH_ITEMS} a batch may hold: split it",
                matrices.len()
            ),
        ));
    }
    let r = resolve(state, &req)?;
    let m = r.grid.grid().gammas().len();
    let mut flat = Vec::with_capacity(4 * m);
    let mut default_names = Vec::new();
    let mut d = Decision::with_capacity(Order::Post(PostK::saturating(r.k)), 4);
    let mut out = Vec::with_capacity(1024);
    out.extend_from_slice(b"{\"results\":[");
    for (i, matrix) in matrices.iter().enumerate() {
        if i > 0 {
            out.push(b',');
        }
        flat.clear();
        let path = format!("values[{i}]");
        let rows = read_matrix(matrix.get(), &path, m, &mut flat).and_then(|rows| {
            if rows == 0 {
                return Err(ApiError::invalid(&path, "must hold at least one row"));
            }
            check_names(req.names.as_deref(), rows, &path).map(|()| rows)
        });
        match rows {
            Ok(rows) => {
                let names = match &req.names {
                    Some(n) => n.as_slice(),
                    None => {
                        index_names(&mut default_names, rows);
                        &default_names[..rows]
                    }
                };
                decide_rows(&r, &flat, names, None, &mut d, &mut out);
            }
            Err(e) => {
                out.extend_from_slice(b"{\"error\":");
                let _infallible = serde_json::to_writer(&mut out, &e.problem());
                out.push(b'}');
            }
        }
        if i == 0 {
            let estimate = (out.len() + out.len() / 8).saturating_mul(matrices.len() - 1);
            out.reserve(estimate.min(32 << 20));
        }
    }
    out.extend_from_slice(b"]}");
    Ok(out)
}
