//! Choosing among candidates, whatever their numbers come from, and the
//! decision JSON of reference §7.
//!
//! A decision compares candidate rows (one per policy; for Q-heads, one per
//! action) by one dot product each with the weights of `(spec, k)`, and
//! picks the largest among those that act (ties as reference §4). The rows
//! are a [`Rows`] source resolved before the decision: a tabular library at
//! a state ([`AtState`]: exact timelines or Laplace samples), and any other
//! source of per-candidate samples (heads sent inline, a network's output)
//! implements the same trait, so there is one decision path. What the JSON
//! says about the candidates (names, actions) comes from [`Describe`].
//!
//! # Examples
//!
//! ```
//! use fechner::decision::{decide, AtState};
//! use fechner::library::Library;
//! use fechner::maths::discount::{Discount, Order};
//!
//! let lib = Library::reference();
//! let spec = Discount::from_json(&serde_json::json!({"kind": "horizon", "steps": 10}), "discount")?;
//! let k = Order::Exact;
//! let weights = lib.weights(&spec, k)?;
//! let start = lib.state_by_label("0,0").expect("a state of fig5");
//! let d = decide(&AtState::new(&lib, start), k, &weights, None);
//! // Within 10 steps only the reward of 2 (10 steps away) is reachable: policy B.
//! assert_eq!(d.chosen.map(|p| lib.policies()[p].name.as_str()), Some("B"));
//! assert!((d.values[1].1 - 2.0).abs() < 1e-9);
//! # Ok::<(), fechner::maths::InputError>(())
//! ```

mod heads;
mod jsontext;
mod view;

pub use heads::Heads;
pub(crate) use jsontext::{compact_json, nesting_depth};
pub use view::{write_f64, write_str, write_u64, DecisionView, KJson};

use crate::library::Library;
use crate::maths::discount::Order;
use crate::maths::policy::Action;
use crate::maths::rows::Row;

/// The values of the candidates considered, and the one chosen.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The order used.
    pub k: Order,
    /// The chosen candidate (an index into the source's rows): the largest
    /// value among those that act, ties to the lowest index; `None` where
    /// none acts (a terminal state).
    pub chosen: Option<usize>,
    /// `(candidate index, value)` in source order (only the subset, if given).
    pub values: Vec<(usize, f64)>,
    /// For values from Laplace samples alone (a Laplace-only library, heads
    /// sent inline, a network): `b` with `|value − Σ_τ F_k(τ) g(τ)| ≤ b·Σ_τ|g(τ)|`
    /// ([`crate::maths::heads`]); `None` for exact timelines.
    pub error_bound: Option<f64>,
}

impl Decision {
    /// An empty decision with room for `candidates` values.
    pub fn with_capacity(k: Order, candidates: usize) -> Decision {
        Decision {
            k,
            chosen: None,
            values: Vec::with_capacity(candidates),
            error_bound: None,
        }
    }

    /// The chosen candidate's value.
    pub fn chosen_value(&self) -> Option<f64> {
        let p = self.chosen?;
        self.values.iter().find(|(q, _)| *q == p).map(|&(_, v)| v)
    }
}

/// Where a decision's numbers come from: one row per candidate, read against
/// the weights of `(spec, k)` (timelines against `F_k`, samples against
/// inversion coefficients), and whether each candidate acts.
pub trait Rows {
    /// How many candidates.
    fn count(&self) -> usize;
    /// Candidate `i`'s row.
    fn row(&self, i: usize) -> Row<'_>;
    /// Whether candidate `i` acts (may be chosen).
    fn acts(&self, i: usize) -> bool;
}

/// The decision over `rows` with `weights`, into `out` (its buffer reused:
/// a batch answers every item with one), over `subset` (candidate indices,
/// in order) or every candidate.
pub fn decide_into(
    rows: &impl Rows,
    k: Order,
    weights: &[f64],
    subset: Option<&[usize]>,
    out: &mut Decision,
) {
    out.k = k;
    out.values.clear();
    match subset {
        Some(s) => out
            .values
            .extend(s.iter().map(|&p| (p, rows.row(p).dot(weights)))),
        None => out
            .values
            .extend((0..rows.count()).map(|p| (p, rows.row(p).dot(weights)))),
    }
    let acting = out.values.iter().copied().filter(|&(p, _)| rows.acts(p));
    out.chosen = crate::maths::argmax_with_ties(acting);
}

/// [`decide_into`] into a new decision.
pub fn decide(rows: &impl Rows, k: Order, weights: &[f64], subset: Option<&[usize]>) -> Decision {
    let mut d = Decision::with_capacity(k, subset.map_or(rows.count(), <[usize]>::len));
    decide_into(rows, k, weights, subset, &mut d);
    d
}

/// What the decision JSON says about a source's candidates.
pub trait Describe {
    /// The subject's label (`"state"`).
    fn subject(&self) -> &str;
    /// Candidate `i`'s name (`"policy"`).
    fn name(&self, i: usize) -> &str;
    /// What candidate `i` does here (`None`: nothing is known of its action).
    fn action(&self, i: usize) -> Option<&Action>;
    /// The name of action `a`.
    fn action_name(&self, a: usize) -> Option<&str>;
    /// Whether the candidates are read at a subject the JSON names
    /// (`"state"`). Sources without one (heads sent inline, a network's
    /// output for an observation) write the chosen row's `"index"` instead.
    fn has_subject(&self) -> bool {
        true
    }
}

/// A tabular library at one state: its policies' rows and actions there.
#[derive(Debug, Clone, Copy)]
pub struct AtState<'a> {
    lib: &'a Library,
    state: usize,
}

impl<'a> AtState<'a> {
    /// `lib` at `state` (an index below `lib.n_states()`).
    pub fn new(lib: &'a Library, state: usize) -> Self {
        AtState { lib, state }
    }

    /// The library.
    pub fn library(&self) -> &'a Library {
        self.lib
    }

    /// The state index.
    pub fn state(&self) -> usize {
        self.state
    }
}

impl Rows for AtState<'_> {
    fn count(&self) -> usize {
        self.lib.policies().len()
    }

    fn row(&self, i: usize) -> Row<'_> {
        self.lib.row(self.state, i)
    }

    fn acts(&self, i: usize) -> bool {
        self.action(i).is_some_and(Action::acts)
    }
}

impl Describe for AtState<'_> {
    fn subject(&self) -> &str {
        self.lib
            .states()
            .get(self.state)
            .map(String::as_str)
            .unwrap_or("")
    }

    fn name(&self, i: usize) -> &str {
        self.lib
            .policies()
            .get(i)
            .map(|p| p.name.as_str())
            .unwrap_or("")
    }

    fn action(&self, i: usize) -> Option<&Action> {
        self.lib.policies().get(i)?.actions.get(self.state)
    }

    fn action_name(&self, a: usize) -> Option<&str> {
        self.lib.actions().get(a).map(String::as_str)
    }
}

/// The decision as a JSON value (for `fechner decide` and tests; the service
/// writes [`DecisionView`]'s bytes directly).
pub fn to_json(about: &impl Describe, d: &Decision) -> serde_json::Value {
    let mut bytes = Vec::with_capacity(256);
    DecisionView::new(about, d, None).write_json(&mut bytes);
    serde_json::from_slice(&bytes).unwrap_or(serde_json::Value::Null)
}
