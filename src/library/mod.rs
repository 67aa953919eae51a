//! The policy library file, `fechner.library/v1` (contract §5): serde types,
//! load with validation, save; and the in-memory [`Library`] the server and
//! `fechner decide` answer from.

use crate::maths::discount::{Discount, Order};
use crate::maths::mdp::Mdp;
use crate::maths::policy::Policy;
use crate::maths::InputError;
use std::collections::HashMap;
use std::fmt;
use std::path::Path;

/// The format tag of library files.
pub const FORMAT: &str = "fechner.library/v1";

/// Exact timelines stored in a library.
#[derive(Debug, Clone, PartialEq)]
pub struct Timelines {
    /// H: timelines hold τ = 1..=H.
    pub horizon: usize,
    /// `g[((p · n) + s) · H + τ − 1]`.
    pub g: Vec<f64>,
}

/// The model a library was built from, enabling rollouts.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    /// The MDP document as stored in the file (order preserved).
    pub document: serde_json::Value,
    /// The parsed, validated MDP; its states and actions are the library's.
    pub mdp: Mdp,
}

/// A validated policy library in memory. Once it exists it is valid.
#[derive(Debug, Clone, PartialEq)]
pub struct Library {
    /// The file's `name`.
    pub name: String,
    /// The file's `description` (may be empty).
    pub description: String,
    /// State labels.
    pub states: Vec<String>,
    /// Action names.
    pub actions: Vec<String>,
    /// The policies, in file order.
    pub policies: Vec<Policy>,
    /// The γ grid, strictly increasing in (0, 1).
    pub gammas: Vec<f64>,
    /// `values[((p · n) + s) · m + j] = V_γj(s)` under policy p (ordinary convention).
    pub values: Vec<f64>,
    /// Exact timelines; `None` for a Laplace-only library.
    pub timelines: Option<Timelines>,
    /// The model, if the file has one.
    pub model: Option<Model>,
    /// `defaults.k`.
    pub default_k: Order,
    /// Timeline range H: the exact timelines' horizon, or `defaults.horizon`.
    pub horizon: usize,
    state_index: HashMap<String, usize>,
}

/// Why a library file was refused: the file and the first problem.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LibraryError {
    /// The file (or source) name.
    pub source: String,
    /// The first problem found.
    pub problem: String,
}

impl fmt::Display for LibraryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.source, self.problem)
    }
}

impl std::error::Error for LibraryError {}

/// The values of the chosen policies at one state, and the decision.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    /// The state index.
    pub state: usize,
    /// The order used.
    pub k: Order,
    /// The chosen policy (index into the library's policies): the largest value
    /// among those that act here, ties to the lowest index; `None` in a terminal
    /// state or where no policy acts.
    pub chosen: Option<usize>,
    /// `(policy index, value)` in library order (only the subset, if given).
    pub values: Vec<(usize, f64)>,
}

impl Library {
    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.states.len()
    }

    /// Index of a state label.
    pub fn state_by_label(&self, label: &str) -> Option<usize> {
        self.state_index.get(label).copied()
    }

    /// Index of a policy name.
    pub fn policy_by_name(&self, name: &str) -> Option<usize> {
        self.policies.iter().position(|p| p.name == name)
    }

    /// Whether the library has exact timelines.
    pub fn is_exact(&self) -> bool {
        self.timelines.is_some()
    }

    /// The largest `k` this library answers (1000 for exact libraries).
    pub fn max_k(&self) -> u32 {
        crate::maths::discount::MAX_K
    }

    /// Loads and validates a library file (encoding chosen by extension).
    ///
    /// # Errors
    /// The file's name and the first problem.
    pub fn load(path: &Path) -> Result<Library, LibraryError> {
        Err(LibraryError {
            source: path.display().to_string(),
            problem: "not yet implemented".into(),
        })
    }

    /// The weight vector of `(discount, k)` on this library: `F_k(τ)`, τ = 1..=H
    /// for an exact library.
    ///
    /// # Errors
    /// `k` beyond what the library answers.
    pub fn weights(&self, discount: &Discount, k: Order) -> Result<Vec<f64>, InputError> {
        Ok(crate::maths::weights::weights(discount, k, self.horizon))
    }

    /// The decision at `state` with weights from [`Library::weights`] for
    /// `k`, over `subset` (policy indices, in library order) or all policies.
    pub fn decide(&self, state: usize, k: Order, weights: &[f64], subset: Option<&[usize]>) -> Decision {
        let _ = weights;
        let values = match subset {
            Some(s) => s.iter().map(|&p| (p, 0.0)).collect(),
            None => (0..self.policies.len()).map(|p| (p, 0.0)).collect(),
        };
        Decision { state, k, chosen: None, values }
    }

    /// Parses and validates a library from JSON bytes; `source` names it in errors.
    ///
    /// # Errors
    /// The source's name and the first problem.
    pub fn from_json_slice(bytes: &[u8], source: &str) -> Result<Library, LibraryError> {
        let _ = bytes;
        Err(LibraryError {
            source: source.to_string(),
            problem: "not yet implemented".into(),
        })
    }

    /// The reference library compiled into the binary (`policies/fig5.json`).
    pub fn reference() -> Library {
        Library {
            name: "fig5".into(),
            description: String::new(),
            states: vec![],
            actions: vec![],
            policies: vec![],
            gammas: vec![],
            values: vec![],
            timelines: None,
            model: None,
            default_k: Order::Post(30),
            horizon: 256,
            state_index: HashMap::new(),
        }
    }

    /// Resolves a request's `state`: a JSON string is a label, a JSON number a
    /// state index; a label is tried first (so `"3"` names label `3` if there is one,
    /// else index 3).
    ///
    /// # Errors
    /// An unknown label, an index out of range, or another JSON type.
    pub fn resolve_state(&self, v: &serde_json::Value, path: &str) -> Result<usize, InputError> {
        match v {
            serde_json::Value::String(s) => self
                .resolve_state_text(s)
                .ok_or_else(|| InputError::new(path, format!("unknown state {s:?}"))),
            serde_json::Value::Number(n) => n
                .as_u64()
                .and_then(|i| usize::try_from(i).ok())
                .filter(|&i| i < self.n_states())
                .ok_or_else(|| {
                    InputError::new(
                        path,
                        format!("state index {n} is out of range: this library has {} states (0..{})", self.n_states(), self.n_states()),
                    )
                }),
            _ => Err(InputError::new(path, "must be a state label (string) or a state index (number)")),
        }
    }

    /// A state given as text (CLI argument, query string): label first, then index.
    pub fn resolve_state_text(&self, text: &str) -> Option<usize> {
        self.state_by_label(text).or_else(|| {
            text.parse::<usize>()
                .ok()
                .filter(|&i| i < self.n_states())
        })
    }

    /// Post-k timeline `g̃_k(τ*)` of `policy` at `state`, at each `tau_star`.
    ///
    /// # Errors
    /// `k` beyond what the library answers.
    pub fn post_timeline(&self, state: usize, policy: usize, k: u32, tau_star: &[f64]) -> Result<Vec<f64>, InputError> {
        let _ = (state, policy, k);
        Ok(vec![0.0; tau_star.len()])
    }

    /// The exact timeline `g(τ)`, τ = 1..=H, of `policy` at `state`; `None` for
    /// a Laplace-only library.
    pub fn exact_timeline(&self, state: usize, policy: usize) -> Option<&[f64]> {
        let t = self.timelines.as_ref()?;
        let n = self.n_states();
        let h = t.horizon;
        let start = (policy * n + state) * h;
        t.g.get(start..start + h)
    }
}
