//! The policy library file, `fechner.library/v1` (contract §5): serde types,
//! load with validation, save; and the in-memory [`Library`] the server and
//! `fechner decide` answer from.

mod file;
mod flat;
pub mod jsontext;
mod safetensors;
mod view;

pub use flat::{Flat3, Nested};
pub use safetensors::F32_PRECISION;
pub use view::{write_str, write_u64, DecisionView, KJson};

use crate::maths::discount::{Discount, Order, MAX_K};
use crate::maths::inversion::{Inverter, DEFAULT_FIT};
use crate::maths::mdp::{Mdp, PROBABILITY_SUM_TOLERANCE};
use crate::maths::policy::{Action, Policy};
use crate::maths::InputError;
use serde::ser::{SerializeMap, Serializer};
use serde::Serialize;
use serde_json::{json, Map, Value};
use std::collections::HashMap;
use std::fmt;
use std::io::Write;
use std::path::Path;
use std::sync::Arc;

/// `defaults.k` when a file gives none.
pub const DEFAULT_K: Order = Order::Post(30);
/// Timeline range of a Laplace-only library when `defaults.horizon` is absent.
pub const DEFAULT_LAPLACE_HORIZON: usize = 1024;
/// Largest timeline range H a library may have.
pub const MAX_HORIZON: usize = 1 << 20;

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
    /// `defaults.precision`: the relative precision ε of `values` that a
    /// Laplace-only library states (`|V̂ − V| ≤ ε·M`); `None` assumes
    /// [`crate::maths::inversion::DEFAULT_PRECISION`].
    pub precision: Option<f64>,
    state_index: HashMap<String, usize>,
    /// The inversion of a Laplace-only library's grid, and its max_k.
    laplace: Option<Arc<Laplace>>,
}

/// What a Laplace-only library answers from.
#[derive(Debug, Clone, PartialEq)]
struct Laplace {
    inverter: Inverter,
    max_k: u32,
}

impl Laplace {
    fn new(gammas: &[f64], horizon: usize, precision: Option<f64>) -> Result<Laplace, InputError> {
        let mut options = DEFAULT_FIT;
        if let Some(p) = precision {
            options.precision = p;
        }
        let inverter = Inverter::new(gammas, horizon, options)?;
        // k = 1, the coarsest and most robust order, is always answered, even
        // where the grid or the stated precision meets the accuracy target at
        // no k: a learner's noisy estimates still decide well at k = 1 (README).
        let max_k = inverter.max_k(MAX_K).max(1);
        Ok(Laplace { inverter, max_k })
    }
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

    /// The largest `k` this library answers: 1000 for exact libraries; for a
    /// Laplace-only library the largest k whose answers its γ grid (and
    /// stated precision) keep within
    /// [`crate::maths::inversion::MAX_K_BOUND`]` · M`, worked out at load
    /// ([`Inverter::max_k`]); at least 1, since k = 1 is always answered
    /// (the fallback where no k meets the target).
    pub fn max_k(&self) -> u32 {
        self.laplace.as_ref().map_or(MAX_K, |l| l.max_k)
    }

    /// The inversion of a Laplace-only library's grid; `None` for an exact
    /// library.
    pub fn inverter(&self) -> Option<&Inverter> {
        self.laplace.as_ref().map(|l| &l.inverter)
    }

    /// The same library stating that its values are good to `precision`
    /// (relative to the reward mass); a Laplace-only library's inversion and
    /// max_k follow it.
    ///
    /// # Errors
    /// A precision outside (0, 1).
    pub fn with_precision(mut self, precision: Option<f64>) -> Result<Library, InputError> {
        if let Some(p) = precision {
            if !(p > 0.0 && p < 1.0) {
                return Err(InputError::new(
                    "defaults.precision",
                    format!("must be in (0, 1), got {p}"),
                ));
            }
        }
        self.precision = precision;
        if !self.is_exact() {
            self.laplace = Some(Arc::new(Laplace::new(
                &self.gammas,
                self.horizon,
                precision,
            )?));
        }
        Ok(self)
    }

    /// Loads and validates a library file. The encoding is chosen by the
    /// extension: `.safetensors`, else JSON.
    ///
    /// # Errors
    /// The file's name and the first problem.
    pub fn load(path: &Path) -> Result<Library, LibraryError> {
        let source = path.display().to_string();
        if is_safetensors(path) {
            return Library::from_safetensors_file(path, &source);
        }
        let bytes = std::fs::read(path).map_err(|e| LibraryError {
            source: source.clone(),
            problem: format!("cannot read: {e}"),
        })?;
        if is_safetensors(path) {
            Library::from_safetensors_slice(&bytes, &source)
        } else {
            Library::from_json_slice(&bytes, &source)
        }
    }

    /// Writes the library in the encoding `path`'s extension names
    /// (`.safetensors`, else JSON) to `w`.
    ///
    /// # Errors
    /// Those of the writer.
    pub fn write_for_path<W: Write>(&self, path: &Path, w: W) -> std::io::Result<()> {
        if is_safetensors(path) {
            self.write_safetensors(w)
        } else {
            self.write_json(w)
        }
    }

    /// Parses and validates a library from JSON bytes; `source` names it in errors.
    ///
    /// # Errors
    /// The source's name and the first problem.
    pub fn from_json_slice(bytes: &[u8], source: &str) -> Result<Library, LibraryError> {
        let fail = |problem: String| LibraryError {
            source: source.to_string(),
            problem,
        };
        let mut de = serde_json::Deserializer::from_slice(bytes);
        let raw: file::RawLibrary = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let path = e.path().to_string();
            let inner = e.into_inner();
            if path.is_empty() || path == "." {
                fail(format!("not a valid library document: {inner}"))
            } else {
                fail(format!("not a valid library document: {path}: {inner}"))
            }
        })?;
        de.end()
            .map_err(|e| fail(format!("not a valid library document: {e}")))?;
        Library::from_raw(raw).map_err(|e| fail(e.to_string()))
    }

    fn from_raw(raw: file::RawLibrary) -> Result<Library, InputError> {
        if raw.format != FORMAT {
            return Err(InputError::new(
                "format",
                format!("must be {FORMAT:?}, got {:?}", raw.format),
            ));
        }
        let n = raw.states.len();
        if n == 0 {
            return Err(InputError::new("states", "must list at least one state"));
        }
        let mut state_index = HashMap::with_capacity(n);
        for (i, label) in raw.states.iter().enumerate() {
            if state_index.insert(label.clone(), i).is_some() {
                return Err(InputError::new(
                    format!("states[{i}]"),
                    format!("duplicate state label {label:?}"),
                ));
            }
        }
        let n_actions = raw.actions.len();
        if n_actions == 0 {
            return Err(InputError::new("actions", "must list at least one action"));
        }
        for (i, a) in raw.actions.iter().enumerate() {
            if raw.actions[..i].contains(a) {
                return Err(InputError::new(
                    format!("actions[{i}]"),
                    format!("duplicate action name {a:?}"),
                ));
            }
        }
        if raw.policies.is_empty() {
            return Err(InputError::new("policies", "must list at least one policy"));
        }
        let mut policies = Vec::with_capacity(raw.policies.len());
        for (i, rp) in raw.policies.into_iter().enumerate() {
            if policies.iter().any(|p: &Policy| p.name == rp.name) {
                return Err(InputError::new(
                    format!("policies[{i}].name"),
                    format!("duplicate policy name {:?}", rp.name),
                ));
            }
            if rp.actions.len() != n {
                return Err(InputError::new(
                    format!("policies[{i}].actions"),
                    format!(
                        "has {} entries, expected one per state ({n})",
                        rp.actions.len()
                    ),
                ));
            }
            let actions = rp
                .actions
                .iter()
                .enumerate()
                .map(|(s, v)| parse_action(v, n_actions, &format!("policies[{i}].actions[{s}]")))
                .collect::<Result<Vec<_>, _>>()?;
            policies.push(Policy {
                name: rp.name,
                actions,
            });
        }
        let p = policies.len();
        let m = raw.gammas.len();
        if m == 0 {
            return Err(InputError::new(
                "gammas",
                "must list at least one discount factor",
            ));
        }
        for (j, &g) in raw.gammas.iter().enumerate() {
            if !(g > 0.0 && g < 1.0) {
                return Err(InputError::new(
                    format!("gammas[{j}]"),
                    format!("must be in (0, 1), got {g}"),
                ));
            }
            if j > 0 && g <= raw.gammas[j - 1] {
                return Err(InputError::new(
                    format!("gammas[{j}]"),
                    "discount factors must be strictly increasing",
                ));
            }
        }
        check_shape("values", &raw.values, [p, n, m], "[policy][state][gamma]")?;
        let timelines = match raw.timelines {
            None => None,
            Some(t) => {
                if t.horizon == 0 || t.horizon > MAX_HORIZON {
                    return Err(InputError::new(
                        "timelines.horizon",
                        format!("must be in 1..={MAX_HORIZON}, got {}", t.horizon),
                    ));
                }
                check_shape(
                    "timelines.g",
                    &t.g,
                    [p, n, t.horizon],
                    "[policy][state][tau]",
                )?;
                Some(Timelines {
                    horizon: t.horizon,
                    g: t.g.data,
                })
            }
        };
        let model = match raw.model {
            None => None,
            Some(document) => {
                let mdp = Mdp::from_json(&document)
                    .map_err(|e| InputError::new(join_path("model", &e.path), e.message))?;
                if mdp.states != raw.states {
                    return Err(InputError::new(
                        "model",
                        "the model's states differ from the library's states (labels and order must match)",
                    ));
                }
                if mdp.actions != raw.actions {
                    return Err(InputError::new(
                        "model",
                        "the model's actions differ from the library's actions",
                    ));
                }
                check_policies_fit_model(&policies, &mdp)?;
                Some(Model { document, mdp })
            }
        };
        let defaults = raw.defaults.unwrap_or(file::RawDefaults {
            k: None,
            horizon: None,
            precision: None,
        });
        let default_k = match &defaults.k {
            None => DEFAULT_K,
            Some(v) => Order::from_json(v, "defaults.k")?,
        };
        let horizon = match (&timelines, defaults.horizon) {
            (Some(t), Some(h)) if h != t.horizon => {
                return Err(InputError::new(
                    "defaults.horizon",
                    format!("is {h} but the timelines hold {} steps", t.horizon),
                ))
            }
            (Some(t), _) => t.horizon,
            (None, Some(h)) if h == 0 || h > MAX_HORIZON => {
                return Err(InputError::new(
                    "defaults.horizon",
                    format!("must be in 1..={MAX_HORIZON}, got {h}"),
                ))
            }
            (None, h) => h.unwrap_or(DEFAULT_LAPLACE_HORIZON),
        };
        if timelines.is_none() && default_k == Order::Exact {
            return Err(InputError::new(
                "defaults.k",
                "\"exact\" needs exact timelines; this library is Laplace-only",
            ));
        }
        if let Some(p) = defaults.precision {
            if !(p > 0.0 && p < 1.0) {
                return Err(InputError::new(
                    "defaults.precision",
                    format!("must be in (0, 1), got {p}"),
                ));
            }
        }
        let laplace = match timelines {
            Some(_) => None,
            None => Some(Arc::new(
                Laplace::new(&raw.gammas, horizon, defaults.precision)
                    .map_err(|e| InputError::new(e.path, e.message))?,
            )),
        };
        Ok(Library {
            name: raw.name.unwrap_or_default(),
            description: raw.description.unwrap_or_default(),
            states: raw.states,
            actions: raw.actions,
            policies,
            gammas: raw.gammas,
            values: raw.values.data,
            timelines,
            model,
            default_k,
            horizon,
            precision: defaults.precision,
            state_index,
            laplace,
        })
    }

    /// Assembles a library from parts, validating it exactly as a file is.
    ///
    /// # Errors
    /// The first problem, as for a file.
    #[allow(clippy::too_many_arguments)]
    pub fn from_parts(
        name: String,
        description: String,
        states: Vec<String>,
        actions: Vec<String>,
        policies: Vec<Policy>,
        gammas: Vec<f64>,
        values: Vec<f64>,
        timelines: Option<Timelines>,
        model: Option<Value>,
        default_k: Order,
        horizon: usize,
    ) -> Result<Library, InputError> {
        let (p, n, m) = (policies.len(), states.len(), gammas.len());
        let raw = file::RawLibrary {
            format: FORMAT.to_string(),
            name: Some(name),
            description: Some(description),
            actions,
            policies: policies
                .iter()
                .map(|p| file::RawPolicy {
                    name: p.name.clone(),
                    actions: p.actions.iter().map(action_json).collect(),
                })
                .collect(),
            values: Flat3 {
                dims: [p, n, m],
                data: values,
            },
            timelines: timelines.map(|t| file::RawTimelines {
                horizon: t.horizon,
                g: Flat3 {
                    dims: [p, n, t.horizon],
                    data: t.g,
                },
            }),
            states,
            gammas,
            model,
            defaults: Some(file::RawDefaults {
                k: Some(default_k.to_json()),
                horizon: Some(horizon),
                precision: None,
            }),
        };
        Library::from_raw(raw)
    }

    /// Writes the library as `fechner.library/v1` JSON.
    ///
    /// # Errors
    /// Those of the writer.
    pub fn write_json<W: Write>(&self, w: W) -> std::io::Result<()> {
        let mut ser = serde_json::Serializer::new(w);
        self.serialize(&mut ser).map_err(std::io::Error::other)
    }

    /// The reference library compiled into the binary (`policies/fig5.json`).
    pub fn reference() -> Library {
        match Library::from_json_slice(REFERENCE_JSON.as_bytes(), "built-in policies/fig5.json") {
            Ok(lib) => lib,
            // The file is checked by a test; reaching this is a build defect.
            Err(e) => panic!("the built-in reference library is invalid: {e}"),
        }
    }

    /// Resolves a request's `state`: a JSON string is a label, a JSON number a
    /// state index.
    ///
    /// # Errors
    /// An unknown label, an index out of range, or another JSON type.
    pub fn resolve_state(&self, v: &Value, path: &str) -> Result<usize, InputError> {
        match v {
            Value::String(s) => self
                .state_by_label(s)
                .ok_or_else(|| InputError::new(path, format!("unknown state {s:?}"))),
            Value::Number(num) => num
                .as_u64()
                .and_then(|i| usize::try_from(i).ok())
                .filter(|&i| i < self.n_states())
                .ok_or_else(|| {
                    InputError::new(
                        path,
                        format!(
                            "state index {num} is out of range: this library has {} states (0..={})",
                            self.n_states(),
                            self.n_states() - 1
                        ),
                    )
                }),
            _ => Err(InputError::new(
                path,
                "must be a state label (string) or a state index (integer)",
            )),
        }
    }

    /// A state given as text (CLI argument, query string): label first, then index.
    pub fn resolve_state_text(&self, text: &str) -> Option<usize> {
        self.state_by_label(text)
            .or_else(|| text.parse::<usize>().ok().filter(|&i| i < self.n_states()))
    }

    /// Checks that this library answers order `k`.
    ///
    /// # Errors
    /// `"exact"` on a Laplace-only library, or `k` above [`Library::max_k`].
    pub fn check_order(&self, k: Order) -> Result<(), InputError> {
        match k {
            Order::Exact if !self.is_exact() => Err(InputError::new(
                "k",
                "\"exact\" needs exact timelines; this library is Laplace-only: give an integer k",
            )),
            Order::Post(k) if k > self.max_k() => Err(InputError::new(
                "k",
                if self.is_exact() {
                    format!("k = {k} is above this library's max_k = {}", self.max_k())
                } else {
                    format!(
                        "k = {k} is above this library's max_k = {}: its {} discount factors do not resolve a finer timeline (give k <= {})",
                        self.max_k(),
                        self.gammas.len(),
                        self.max_k()
                    )
                },
            )),
            _ => Ok(()),
        }
    }

    /// The weight vector of `(discount, k)` on this library. It depends only
    /// on `(discount, k)`: cache it.
    ///
    /// - Exact library: `F_k(τ)`, τ = 1..=H, so that a value is `Σ_τ g(τ)·F_k(τ)`.
    /// - Laplace-only library: coefficients `c_j` over the γ grid with
    ///   `Σ_j c_j γ_j^{τ−1} ≈ F_k(τ)` on τ = 1..=H (the regularized fit of
    ///   [`crate::maths::inversion`]), so that a value is `Σ_j c_j V_γj(s)`
    ///   (that is `Σ_j (c_j/γ_j)·W_j` on the arrival-time transform).
    ///
    /// # Errors
    /// `k` not answered by this library (see [`Library::check_order`]).
    pub fn weights(&self, discount: &Discount, k: Order) -> Result<Vec<f64>, InputError> {
        self.check_order(k)?;
        let f = crate::maths::weights::weights(discount, k, self.horizon);
        match (&self.laplace, k) {
            (Some(l), Order::Post(k)) => Ok(l.inverter.fit(k, &f)),
            _ => Ok(f),
        }
    }

    /// The value of `policy` at `state` for weights from [`Library::weights`].
    /// Weights shorter than the row count as 0 past their end (so trailing
    /// zeros may be dropped).
    pub fn value(&self, state: usize, policy: usize, weights: &[f64]) -> f64 {
        let row = match self.exact_timeline(state, policy) {
            Some(g) => g,
            None => self.samples(state, policy),
        };
        dot(row, weights)
    }

    /// The Laplace samples `V_γj`, j = 1..m, of `policy` at `state`.
    pub fn samples(&self, state: usize, policy: usize) -> &[f64] {
        let m = self.gammas.len();
        let start = (policy * self.n_states() + state) * m;
        self.values.get(start..start + m).unwrap_or(&[])
    }

    /// The decision at `state` with weights from [`Library::weights`] for
    /// `k`, over `subset` (policy indices, in library order) or all policies.
    pub fn decide(
        &self,
        state: usize,
        k: Order,
        weights: &[f64],
        subset: Option<&[usize]>,
    ) -> Decision {
        let mut d = Decision {
            state,
            k,
            chosen: None,
            values: Vec::with_capacity(subset.map_or(self.policies.len(), <[usize]>::len)),
        };
        self.decide_into(state, k, weights, subset, &mut d);
        d
    }

    /// [`Library::decide`] into `out`, reusing its `values` buffer (a batch
    /// answers every item with one).
    pub fn decide_into(
        &self,
        state: usize,
        k: Order,
        weights: &[f64],
        subset: Option<&[usize]>,
        out: &mut Decision,
    ) {
        out.state = state;
        out.k = k;
        out.values.clear();
        match subset {
            Some(s) => out
                .values
                .extend(s.iter().map(|&p| (p, self.value(state, p, weights)))),
            None => out
                .values
                .extend((0..self.policies.len()).map(|p| (p, self.value(state, p, weights)))),
        }
        let acting = out
            .values
            .iter()
            .copied()
            .filter(|&(p, _)| self.policies[p].actions[state].acts());
        out.chosen = crate::maths::argmax_with_ties(acting);
    }

    /// The decision as the JSON object of contract §7.
    pub fn decision_json(&self, d: &Decision) -> Value {
        let mut bytes = Vec::with_capacity(256);
        DecisionView::new(self, d, None).write_json(&mut bytes);
        serde_json::from_slice(&bytes).unwrap_or(Value::Null)
    }

    /// Post-k timeline `g̃_k(τ*)` of `policy` at `state`, at each `tau_star`:
    /// from the exact timeline, or, for a Laplace-only library, `Σ_j c_j V_γj`
    /// with `c` the fit of `Φ_k(·, τ*)` over τ = 1..=H.
    ///
    /// # Errors
    /// `k` beyond what the library answers.
    pub fn post_timeline(
        &self,
        state: usize,
        policy: usize,
        k: u32,
        tau_star: &[f64],
    ) -> Result<Vec<f64>, InputError> {
        self.check_order(Order::Post(k))?;
        if let Some(g) = self.exact_timeline(state, policy) {
            return Ok(tau_star
                .iter()
                .map(|&t| crate::maths::weights::post_timeline(k, g, t))
                .collect());
        }
        let v = self.samples(state, policy);
        Ok(match &self.laplace {
            Some(l) => tau_star
                .iter()
                .map(|&t| {
                    let c = l.inverter.fit_timeline(k, t);
                    c.iter().zip(v).map(|(c, v)| c * v).sum()
                })
                .collect(),
            None => vec![0.0; tau_star.len()],
        })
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

/// `Σ a_i b_i` over the common length, in four interleaved partial sums so
/// that the compiler can keep them in vector registers (a plain `sum()` is one
/// dependent chain of additions). Term i always goes to partial sum i mod 4,
/// so trailing zero weights change no bit of the result: the server's
/// trimmed weights and `fechner decide`'s full ones give the same value.
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f64; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for i in 0..4 {
            acc[i] += x[i] * y[i];
        }
    }
    for (i, (x, y)) in ra.iter().zip(rb).enumerate() {
        acc[i] += x * y;
    }
    (acc[0] + acc[1]) + (acc[2] + acc[3])
}

#[cfg(test)]
mod dot_tests {
    use super::dot;

    /// Trailing zero weights leave every bit of the value as it was.
    #[test]
    fn trailing_zeros_change_nothing() {
        let g: Vec<f64> = (0..37).map(|i| 1.0 / f64::from(i + 3)).collect();
        let w: Vec<f64> = (0..37)
            .map(|i| {
                if i < 22 {
                    0.1 * f64::from(i) + 0.37
                } else {
                    0.0
                }
            })
            .collect();
        let full = dot(&g, &w);
        for len in 22..=37 {
            assert_eq!(dot(&g, &w[..len]).to_bits(), full.to_bits(), "len {len}");
        }
    }
}

/// Whether `path` names a safetensors file (by its extension).
pub fn is_safetensors(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("safetensors"))
}

/// The reference library's file, compiled in.
pub const REFERENCE_JSON: &str = include_str!("../../policies/fig5.json");

impl Serialize for Library {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.serialize_document(s, true)
    }
}

/// The library document without its arrays (`gammas`, `values`,
/// `timelines`), policies as `[{"name"}]`: the safetensors metadata.
pub(crate) struct MetadataView<'a>(pub &'a Library);

impl Serialize for MetadataView<'_> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.0.serialize_document(s, false)
    }
}

impl Library {
    /// The `fechner.library/v1` document; with `arrays` false, without its
    /// numeric arrays and with policies by name only (streamed either way:
    /// no intermediate `Value` of the arrays, which can be gigabytes).
    fn serialize_document<S: Serializer>(&self, s: S, arrays: bool) -> Result<S::Ok, S::Error> {
        let (p, n, m) = (self.policies.len(), self.n_states(), self.gammas.len());
        let mut map = s.serialize_map(None)?;
        map.serialize_entry("format", FORMAT)?;
        map.serialize_entry("name", &self.name)?;
        map.serialize_entry("description", &self.description)?;
        map.serialize_entry("states", &self.states)?;
        map.serialize_entry("actions", &self.actions)?;
        if !arrays {
            let policies: Vec<Value> = self
                .policies
                .iter()
                .map(|pol| json!({"name": pol.name}))
                .collect();
            map.serialize_entry("policies", &policies)?;
            if let Some(model) = &self.model {
                map.serialize_entry("model", &model.document)?;
            }
            map.serialize_entry("defaults", &self.defaults_json())?;
            return map.end();
        }
        let policies: Vec<Value> = self
            .policies
            .iter()
            .map(|pol| {
                json!({
                    "name": pol.name,
                    "actions": pol.actions.iter().map(action_json).collect::<Vec<_>>(),
                })
            })
            .collect();
        map.serialize_entry("policies", &policies)?;
        map.serialize_entry("gammas", &self.gammas)?;
        map.serialize_entry(
            "values",
            &Nested {
                dims: &[p, n, m],
                data: &self.values,
            },
        )?;
        if let Some(t) = &self.timelines {
            map.serialize_entry(
                "timelines",
                &TimelinesOut {
                    horizon: t.horizon,
                    g: Nested {
                        dims: &[p, n, t.horizon],
                        data: &t.g,
                    },
                },
            )?;
        }
        if let Some(model) = &self.model {
            map.serialize_entry("model", &model.document)?;
        }
        map.serialize_entry("defaults", &self.defaults_json())?;
        map.end()
    }

    fn defaults_json(&self) -> Map<String, Value> {
        let mut defaults = Map::new();
        defaults.insert("k".into(), self.default_k.to_json());
        if !self.is_exact() {
            defaults.insert("horizon".into(), json!(self.horizon));
        }
        if let Some(p) = self.precision {
            defaults.insert("precision".into(), json!(p));
        }
        defaults
    }
}

#[derive(Serialize)]
struct TimelinesOut<'a> {
    horizon: usize,
    g: Nested<'a>,
}

fn join_path(prefix: &str, path: &str) -> String {
    if path.is_empty() {
        prefix.to_string()
    } else if path.starts_with('[') {
        format!("{prefix}{path}")
    } else {
        format!("{prefix}.{path}")
    }
}

/// Every action a policy takes must be available in the model at that state.
fn check_policies_fit_model(policies: &[Policy], mdp: &Mdp) -> Result<(), InputError> {
    for (i, p) in policies.iter().enumerate() {
        for (s, a) in p.actions.iter().enumerate() {
            let taken: &[(usize, f64)] = match a {
                Action::None => &[],
                Action::Det(a) => &[(*a, 1.0)][..],
                Action::Stochastic(d) => d,
            };
            for &(a, _) in taken {
                if mdp.transitions[s][a].is_none() {
                    return Err(InputError::new(
                        format!("policies[{i}].actions[{s}]"),
                        format!(
                            "takes {:?} in state {:?}, where the model has no such action{}",
                            mdp.actions[a],
                            mdp.states[s],
                            if mdp.terminal[s] {
                                " (the state is terminal)"
                            } else {
                                ""
                            }
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

fn check_shape(
    field: &str,
    array: &Flat3,
    expected: [usize; 3],
    layout: &str,
) -> Result<(), InputError> {
    if array.dims != expected {
        return Err(InputError::new(
            field,
            format!(
                "has shape {:?}, expected {:?} ({layout})",
                array.dims, expected
            ),
        ));
    }
    Ok(())
}

/// A policy's action in one state as stored in a library file.
fn action_json(a: &Action) -> Value {
    match a {
        Action::None => Value::Null,
        Action::Det(i) => json!(i),
        Action::Stochastic(dist) => {
            let m: Map<String, Value> = dist
                .iter()
                .map(|&(i, p)| (i.to_string(), json!(p)))
                .collect();
            Value::Object(m)
        }
    }
}

fn parse_action(v: &Value, n_actions: usize, path: &str) -> Result<Action, InputError> {
    let index = |v: &Value, path: &str| -> Result<usize, InputError> {
        v.as_u64()
            .and_then(|i| usize::try_from(i).ok())
            .filter(|&i| i < n_actions)
            .ok_or_else(|| {
                InputError::new(
                    path,
                    format!("action index {v} is out of range 0..{n_actions}"),
                )
            })
    };
    match v {
        Value::Null => Ok(Action::None),
        Value::Number(_) => Ok(Action::Det(index(v, path)?)),
        Value::Object(o) => {
            let mut dist: Vec<(usize, f64)> = Vec::with_capacity(o.len());
            for (key, p) in o {
                let sub = format!("{path}[{key:?}]");
                let a = key
                    .parse::<usize>()
                    .ok()
                    .filter(|&i| i < n_actions)
                    .ok_or_else(|| {
                        InputError::new(
                            &sub,
                            format!("action index {key:?} is out of range 0..{n_actions}"),
                        )
                    })?;
                let p = p
                    .as_f64()
                    .filter(|p| p.is_finite() && *p >= 0.0 && *p <= 1.0 + PROBABILITY_SUM_TOLERANCE)
                    .ok_or_else(|| {
                        InputError::new(&sub, "probability must be a number in [0, 1]")
                    })?;
                if dist.iter().any(|&(b, _)| b == a) {
                    return Err(InputError::new(&sub, "action listed twice"));
                }
                if p > 0.0 {
                    dist.push((a, p));
                }
            }
            let total: f64 = dist.iter().map(|&(_, p)| p).sum();
            if (total - 1.0).abs() > PROBABILITY_SUM_TOLERANCE {
                return Err(InputError::new(
                    path,
                    format!(
                        "probabilities sum to {total}, not 1 (within {PROBABILITY_SUM_TOLERANCE})"
                    ),
                ));
            }
            dist.sort_by_key(|&(a, _)| a);
            Ok(match dist.as_slice() {
                [(a, _)] => Action::Det(*a),
                _ => Action::Stochastic(dist),
            })
        }
        _ => Err(InputError::new(
            path,
            "must be null, an action index, or an object {\"index\": probability}",
        )),
    }
}
