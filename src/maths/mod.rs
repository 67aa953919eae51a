//! The mathematics of the method: pure functions and validated types, no I/O.
//!
//! - [`special`]: log-gamma, Poisson tails, the exponential integral.
//! - [`discount`]: discount specs (reference §3), validated and shiftable; the Post order.
//! - [`weights`]: Post-k weights `F_k(τ) = E[f(τ/U)]`, `U ~ Gamma(k, k)`.
//! - [`mdp`]: MDPs, gridworld and general form, parsed and validated; the step sampler.
//! - [`policy`]: policies and the sets a library is built with (`goals`, `optimal:γ,…`, `explicit`).
//! - [`planning`]: making those policies (value iteration).
//! - [`evaluate`]: exact timelines `g(τ)` and Laplace samples `V_γ`.
//! - [`inversion`]: values and timelines from Laplace samples alone (fit, online Post).
//! - [`heads`]: value heads on a γ grid: coefficients of (spec, k) and their error bound.
//! - [`rows`]: rows of `f32` or `f64` numbers and their dot products with weights.
//! - [`rng`]: the seeded generator of rollouts, learning and noise.

pub mod discount;
pub mod evaluate;
pub mod heads;
pub mod inversion;
pub mod mdp;
pub(crate) mod parallel;
pub mod planning;
pub mod policy;
pub mod rng;
pub mod rows;
pub mod special;
pub mod weights;

/// Tie tolerance of §4: values within `TIE_RELATIVE · (1 + |largest|)` of the
/// largest are tied, and the lowest index wins.
pub const TIE_RELATIVE: f64 = 1e-9;

/// Index of the largest value among `candidates` (index, value) with the tie
/// rule of §4: values within `TIE_RELATIVE · (1 + |largest|)` of the largest
/// are tied and the lowest index wins. `None` when there are no candidates.
pub fn argmax_with_ties(candidates: impl Iterator<Item = (usize, f64)> + Clone) -> Option<usize> {
    let largest = candidates
        .clone()
        .map(|(_, v)| v)
        .fold(f64::NEG_INFINITY, f64::max);
    if largest == f64::NEG_INFINITY {
        return None;
    }
    let slack = TIE_RELATIVE * (1.0 + largest.abs());
    candidates
        .filter(|&(_, v)| v >= largest - slack)
        .map(|(i, _)| i)
        .min()
}

/// Why an input (a discount spec, a `k`, an MDP file, a policy) was refused:
/// where, as a JSON path such as `discount.terms[1].discount.rate` or
/// `transitions["3"].left[0]`, and what to fix.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct InputError {
    /// JSON path of the offending field (may be empty for the whole document).
    pub path: String,
    /// What is wrong and what would be accepted; short and lowercase.
    pub message: String,
}

impl InputError {
    /// An error at `path` saying `message`.
    pub fn new(path: impl Into<String>, message: impl Into<String>) -> Self {
        InputError {
            path: path.into(),
            message: message.into(),
        }
    }
}

impl InputError {
    /// The same error with `prefix` put before its path (`prefix.path`, or
    /// `prefix[0]` for a path that starts with an index).
    pub fn under(self, prefix: &str) -> InputError {
        let path = if self.path.is_empty() {
            prefix.to_string()
        } else if self.path.starts_with('[') {
            format!("{prefix}{}", self.path)
        } else {
            format!("{prefix}.{}", self.path)
        };
        InputError { path, ..self }
    }
}

impl std::fmt::Display for InputError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.path.is_empty() {
            write!(f, "{}", self.message)
        } else {
            write!(f, "{}: {}", self.path, self.message)
        }
    }
}

impl std::error::Error for InputError {}

/// The path of element `i` of the array at `base`: `base[i]`.
pub(crate) fn index_path(base: &str, i: usize) -> String {
    format!("{base}[{i}]")
}

/// What kind of JSON value `v` is, as error messages name it ("an object").
pub(crate) fn json_kind(v: &serde_json::Value) -> &'static str {
    use serde_json::Value;
    match v {
        Value::Null => "null",
        Value::Bool(_) => "a boolean",
        Value::Number(_) => "a number",
        Value::String(_) => "a string",
        Value::Array(_) => "an array",
        Value::Object(_) => "an object",
    }
}
