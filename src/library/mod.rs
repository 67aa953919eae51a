//! The policy library file, `fechner.library/v1` (reference §5): load with
//! validation, save; and the in-memory [`Library`] the server and `fechner
//! decide` answer from.
//!
//! A [`Library`] is valid by construction: every way of making one (a JSON
//! file, a safetensors file, [`Library::from_parts`]) goes through the same
//! checks, its fields are private, and the few changes allowed afterwards
//! ([`Library::with_precision`], [`Library::with_default_k`]) check again.

mod file;
mod flat;
mod mapped;
mod numbers;
mod safetensors;

pub use mapped::Mapped;
pub use numbers::Numbers;
pub use safetensors::{F32_PRECISION, MAP_BYTES};

use crate::maths::discount::{Discount, Order, PostK, MAX_K};
use crate::maths::heads::Grid;
use crate::maths::inversion::{Inverter, DEFAULT_PRECISION};
use crate::maths::mdp::{Mdp, PROBABILITY_SUM_TOLERANCE};
use crate::maths::policy::{Action, Policy};
use crate::maths::rows::Row;
use crate::maths::InputError;
use flat::Nested;
use serde::ser::{SerializeMap, Serializer};
use serde::Serialize;
use serde_json::{json, Map, Value};
use std::fmt;
use std::io::Write;
use std::path::Path;
use std::sync::Arc;

/// `defaults.k` when a file gives none.
pub const DEFAULT_K: Order = Order::Post(PostK::saturating(30));
/// Timeline range of a Laplace-only library when `defaults.horizon` is absent.
pub const DEFAULT_LAPLACE_HORIZON: usize = 1024;
/// Largest timeline range H a library may have.
pub const MAX_HORIZON: usize = 1 << 20;

/// The format tag of library files.
pub const FORMAT: &str = "fechner.library/v1";

/// The model a library was built from, enabling rollouts.
#[derive(Debug, Clone, PartialEq)]
pub struct Model {
    document: Value,
    mdp: Mdp,
}

impl Model {
    /// The MDP document as stored in the file (order preserved).
    pub fn document(&self) -> &Value {
        &self.document
    }

    /// The parsed, validated MDP; its states and actions are the library's.
    pub fn mdp(&self) -> &Mdp {
        &self.mdp
    }
}

/// Everything a library is made of, before validation: the argument of
/// [`Library::from_parts`].
#[derive(Debug, Clone, PartialEq)]
pub struct Parts {
    /// The library's name.
    pub name: String,
    /// A description (may be empty).
    pub description: String,
    /// State labels, distinct.
    pub states: Vec<String>,
    /// Action names, distinct.
    pub actions: Vec<String>,
    /// The policies, in library order, with distinct names.
    pub policies: Vec<Policy>,
    /// The γ grid, strictly increasing in (0, 1).
    pub gammas: Vec<f64>,
    /// `values[((p · n) + s) · m + j] = V_γj(s)` under policy p (ordinary convention).
    pub values: Numbers,
    /// Exact timelines `g[((p · n) + s) · H + τ − 1]`, τ = 1..=H, H = `horizon`;
    /// `None` for a Laplace-only library.
    pub timelines: Option<Numbers>,
    /// The MDP document the library was built from (enables rollouts).
    pub model: Option<Value>,
    /// `defaults.k`.
    pub default_k: Order,
    /// H: the exact timelines' length, or a Laplace-only library's timeline range.
    pub horizon: usize,
    /// `defaults.precision`: the relative precision ε of `values`.
    pub precision: Option<f64>,
}

/// Weights over a library's rows with, for a Laplace-only library, the
/// bound on their error per unit of `Σ_τ |g(τ)|` (`None`: exact weights).
pub type BoundedWeights = (Vec<f64>, Option<f64>);

/// How a safetensors library file is read (reference §5.5).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum Reading {
    /// A file of at least [`MAP_BYTES`] is mapped read-only and its values
    /// and timelines are read in place; a smaller one is copied.
    #[default]
    MapLarge,
    /// Every file is copied into memory (for files that may be rewritten in
    /// place while served, or file systems where mapping is unwise).
    Copy,
}

/// A validated policy library in memory. Once it exists it is valid.
#[derive(Debug, Clone, PartialEq)]
pub struct Library {
    name: String,
    description: String,
    states: Vec<String>,
    actions: Vec<String>,
    policies: Vec<Policy>,
    gammas: Vec<f64>,
    values: Numbers,
    timelines: Option<Numbers>,
    model: Option<Model>,
    default_k: Order,
    horizon: usize,
    precision: Option<f64>,
    state_index: StateIndex,
    /// The inversion of a Laplace-only library's grid, and its max_k.
    laplace: Option<Arc<Laplace>>,
}

/// Where each state label is, without a copy of the labels: a table of
/// indices into the library's `states`, found by the label's hash.
#[derive(Debug, Clone)]
struct StateIndex {
    table: hashbrown::HashTable<u32>,
}

/// The index's hasher: fixed, as the labels come from the file.
fn label_hash(label: &str) -> u64 {
    use std::hash::BuildHasher;
    foldhash::fast::FixedState::with_seed(0x5eed).hash_one(label)
}

impl StateIndex {
    /// The index of `states`.
    ///
    /// # Errors
    /// A label given twice, or more states than fit in 32 bits.
    fn new(states: &[String]) -> Result<StateIndex, InputError> {
        let mut table = hashbrown::HashTable::with_capacity(states.len());
        for (i, label) in states.iter().enumerate() {
            let idx =
                u32::try_from(i).map_err(|_| InputError::new("states", "more than 2^32 states"))?;
            let hash = label_hash(label);
            match table.entry(
                hash,
                |&j: &u32| states[j as usize] == *label,
                |&j: &u32| label_hash(&states[j as usize]),
            ) {
                hashbrown::hash_table::Entry::Occupied(_) => {
                    return Err(InputError::new(
                        format!("states[{i}]"),
                        format!("duplicate state label {label:?}"),
                    ))
                }
                hashbrown::hash_table::Entry::Vacant(v) => {
                    v.insert(idx);
                }
            }
        }
        Ok(StateIndex { table })
    }

    /// The index of `label` among `states` (the labels it was made from).
    fn find(&self, states: &[String], label: &str) -> Option<usize> {
        self.table
            .find(label_hash(label), |&j| states[j as usize] == label)
            .map(|&j| j as usize)
    }
}

// The index follows from the labels, which the library compares.
impl PartialEq for StateIndex {
    fn eq(&self, _: &StateIndex) -> bool {
        true
    }
}

/// What a Laplace-only library answers from: its grid's inversion and max_k,
/// the same [`Grid`] heads sent inline and model libraries answer from.
type Laplace = Grid;

/// The grid of a Laplace-only library: its stated precision, else
/// [`DEFAULT_PRECISION`].
pub(crate) fn laplace_grid(
    gammas: &[f64],
    horizon: usize,
    precision: Option<f64>,
) -> Result<Laplace, InputError> {
    Grid::new(gammas, horizon, precision.unwrap_or(DEFAULT_PRECISION))
}

/// Why a library file was refused: the file and the first problem.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LibraryError {
    /// The file (or source) name.
    pub source: String,
    /// The first problem found.
    pub problem: String,
}

impl LibraryError {
    /// A problem of `source`.
    pub fn new(source: impl Into<String>, problem: impl Into<String>) -> Self {
        LibraryError {
            source: source.into(),
            problem: problem.into(),
        }
    }
}

impl fmt::Display for LibraryError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.source, self.problem)
    }
}

impl std::error::Error for LibraryError {}

impl Library {
    /// The library's `name`.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The library's `description` (may be empty).
    pub fn description(&self) -> &str {
        &self.description
    }

    /// State labels, in state order.
    pub fn states(&self) -> &[String] {
        &self.states
    }

    /// Action names, in action order.
    pub fn actions(&self) -> &[String] {
        &self.actions
    }

    /// The policies, in library order.
    pub fn policies(&self) -> &[Policy] {
        &self.policies
    }

    /// The γ grid, strictly increasing in (0, 1).
    pub fn gammas(&self) -> &[f64] {
        &self.gammas
    }

    /// The Laplace samples, `[policy][state][γ]` flattened.
    pub fn values(&self) -> &Numbers {
        &self.values
    }

    /// The exact timelines, `[policy][state][τ − 1]` flattened; `None` for a
    /// Laplace-only library.
    pub fn timelines(&self) -> Option<&Numbers> {
        self.timelines.as_ref()
    }

    /// The model, if the file has one.
    pub fn model(&self) -> Option<&Model> {
        self.model.as_ref()
    }

    /// `defaults.k`: the order of requests that give none.
    pub fn default_k(&self) -> Order {
        self.default_k
    }

    /// Timeline range H: the exact timelines' horizon, or `defaults.horizon`.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// `defaults.precision`: the relative precision ε of `values` that a
    /// Laplace-only library states (`|V̂ − V| ≤ ε·M`); `None` assumes
    /// [`crate::maths::inversion::DEFAULT_PRECISION`].
    pub fn precision(&self) -> Option<f64> {
        self.precision
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.states.len()
    }

    /// Index of a state label.
    pub fn state_by_label(&self, label: &str) -> Option<usize> {
        self.state_index.find(&self.states, label)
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
        self.laplace.as_ref().map_or(MAX_K, |l| l.max_k())
    }

    /// The inversion of a Laplace-only library's grid; `None` for an exact
    /// library.
    pub fn inverter(&self) -> Option<&Inverter> {
        self.laplace.as_ref().map(|l| l.inverter())
    }

    /// The same library stating that its values are good to `precision`
    /// (relative to the reward mass); a Laplace-only library's inversion and
    /// max_k follow it.
    ///
    /// # Errors
    /// A precision outside (0, 1).
    pub fn with_precision(mut self, precision: Option<f64>) -> Result<Library, InputError> {
        check_precision(precision)?;
        self.precision = precision;
        if !self.is_exact() {
            self.laplace = Some(Arc::new(laplace_grid(
                &self.gammas,
                self.horizon,
                precision,
            )?));
        }
        Ok(self)
    }

    /// The same library with `defaults.k` set to `k`.
    ///
    /// # Errors
    /// A `k` the library does not answer (see [`Library::check_order`]).
    pub fn with_default_k(mut self, k: Order) -> Result<Library, InputError> {
        self.check_order(k)
            .map_err(|e| InputError::new("defaults.k", e.message))?;
        self.default_k = k;
        Ok(self)
    }

    /// Loads and validates a library file. The encoding is chosen by the
    /// extension: `.safetensors`, else JSON. A large safetensors file is
    /// mapped ([`Reading::MapLarge`]).
    ///
    /// # Errors
    /// The file's name and the first problem.
    pub fn load(path: &Path) -> Result<Library, LibraryError> {
        Library::load_with(path, Reading::default())
    }

    /// [`Library::load`], reading a safetensors file as `reading` says.
    ///
    /// # Errors
    /// The file's name and the first problem.
    pub fn load_with(path: &Path, reading: Reading) -> Result<Library, LibraryError> {
        let source = path.display().to_string();
        if is_safetensors(path) {
            return safetensors::read_file(path, &source, reading);
        }
        let bytes = std::fs::read(path)
            .map_err(|e| LibraryError::new(&source, format!("cannot read: {e}")))?;
        Library::from_json_slice(&bytes, &source)
    }

    /// Parses and validates a library from safetensors bytes; `source` names
    /// it in errors.
    ///
    /// # Errors
    /// The source's name and the first problem.
    pub fn from_safetensors_slice(bytes: &[u8], source: &str) -> Result<Library, LibraryError> {
        safetensors::read_slice(bytes, source)
    }

    /// Writes the library in the encoding `path`'s extension names
    /// (`.safetensors`, else JSON) to `path`.
    ///
    /// # Errors
    /// Those of creating or writing the file.
    pub fn save(&self, path: &Path) -> std::io::Result<()> {
        if is_safetensors(path) {
            return safetensors::write_file(self, path);
        }
        let file = std::fs::File::create(path)?;
        let mut w = std::io::BufWriter::with_capacity(1 << 20, file);
        self.write_json(&mut w)?;
        w.flush()
    }

    /// The library as safetensors bytes (values and timelines in their
    /// stored precision).
    ///
    /// # Errors
    /// A library the safetensors writer refuses (it has none today).
    pub fn to_safetensors(&self) -> std::io::Result<Vec<u8>> {
        safetensors::write_bytes(self)
    }

    /// Parses and validates a library from JSON bytes; `source` names it in errors.
    ///
    /// # Errors
    /// The source's name and the first problem.
    pub fn from_json_slice(bytes: &[u8], source: &str) -> Result<Library, LibraryError> {
        let fail = |problem: String| LibraryError::new(source, problem);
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
        raw.into_library().map_err(|e| fail(e.to_string()))
    }

    /// Assembles a library from parts, validating it exactly as a file is.
    ///
    /// # Errors
    /// The first problem, as for a file, with the JSON path of the field.
    pub fn from_parts(parts: Parts) -> Result<Library, InputError> {
        let finite = [
            ("values", Some(&parts.values)),
            ("timelines.g", parts.timelines.as_ref()),
        ];
        for (field, numbers) in finite {
            if numbers.is_some_and(|n| !n.all_finite()) {
                return Err(InputError::new(field, "numbers must be finite"));
            }
        }
        let n_actions = parts.actions.len();
        for (i, p) in parts.policies.iter().enumerate() {
            for (s, a) in p.actions.iter().enumerate() {
                check_action(a, n_actions, &format!("policies[{i}].actions[{s}]"))?;
            }
        }
        Library::from_checked_parts(parts)
    }

    /// [`Library::from_parts`] for parts whose numbers are known finite and
    /// whose actions are known in range (the file readers check both as they
    /// read).
    fn from_checked_parts(parts: Parts) -> Result<Library, InputError> {
        Library::from_checked_parts_with(parts, None)
    }

    /// [`Library::from_checked_parts`] with a Laplace-only library's
    /// inversion already worked out (a reader may do it while it reads).
    fn from_checked_parts_with(
        parts: Parts,
        laplace: Option<Result<Laplace, InputError>>,
    ) -> Result<Library, InputError> {
        let Parts {
            name,
            description,
            states,
            actions,
            policies,
            gammas,
            values,
            timelines,
            model,
            default_k,
            horizon,
            precision,
        } = parts;
        let n = states.len();
        if n == 0 {
            return Err(InputError::new("states", "must list at least one state"));
        }
        let state_index = StateIndex::new(&states)?;
        if actions.is_empty() {
            return Err(InputError::new("actions", "must list at least one action"));
        }
        for (i, a) in actions.iter().enumerate() {
            if actions[..i].contains(a) {
                return Err(InputError::new(
                    format!("actions[{i}]"),
                    format!("duplicate action name {a:?}"),
                ));
            }
        }
        if policies.is_empty() {
            return Err(InputError::new("policies", "must list at least one policy"));
        }
        for (i, pol) in policies.iter().enumerate() {
            check_policy(i, &pol.name, pol.actions.len(), n, &policies[..i])?;
        }
        let (p, m) = (policies.len(), gammas.len());
        if m == 0 {
            return Err(InputError::new(
                "gammas",
                "must list at least one discount factor",
            ));
        }
        for (j, &g) in gammas.iter().enumerate() {
            if !(g > 0.0 && g < 1.0) {
                return Err(InputError::new(
                    format!("gammas[{j}]"),
                    format!("must be in (0, 1), got {g}"),
                ));
            }
            if j > 0 && g <= gammas[j - 1] {
                return Err(InputError::new(
                    format!("gammas[{j}]"),
                    "discount factors must be strictly increasing",
                ));
            }
        }
        if horizon == 0 || horizon > MAX_HORIZON {
            let field = if timelines.is_some() {
                "timelines.horizon"
            } else {
                "defaults.horizon"
            };
            return Err(InputError::new(
                field,
                format!("must be in 1..={MAX_HORIZON}, got {horizon}"),
            ));
        }
        check_len("values", &values, [p, n, m], "[policy][state][gamma]")?;
        if let Some(t) = &timelines {
            check_len("timelines.g", t, [p, n, horizon], "[policy][state][tau]")?;
        }
        let model = match model {
            None => None,
            Some(document) => {
                let mdp = Mdp::from_json(&document)
                    .map_err(|e| InputError::new(join_path("model", &e.path), e.message))?;
                if mdp.states != states {
                    return Err(InputError::new(
                        "model",
                        "the model's states differ from the library's states (labels and order must match)",
                    ));
                }
                if mdp.actions != actions {
                    return Err(InputError::new(
                        "model",
                        "the model's actions differ from the library's actions",
                    ));
                }
                check_policies_fit_model(&policies, &mdp)?;
                Some(Model { document, mdp })
            }
        };
        if timelines.is_none() && default_k == Order::Exact {
            return Err(InputError::new(
                "defaults.k",
                "\"exact\" needs exact timelines; this library is Laplace-only",
            ));
        }
        check_precision(precision)?;
        let laplace = match (&timelines, laplace) {
            (Some(_), _) => None,
            (None, Some(pre)) => Some(Arc::new(pre?)),
            (None, None) => Some(Arc::new(laplace_grid(&gammas, horizon, precision)?)),
        };
        // A default k above a Laplace-only library's max_k is kept: requests
        // that rely on it are refused with the library's max_k in the detail.
        Ok(Library {
            name,
            description,
            states,
            actions,
            policies,
            gammas,
            values,
            timelines,
            model,
            default_k,
            horizon,
            precision,
            state_index,
            laplace,
        })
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

    /// How to name a state in an error: a label such as `"0,0"` or an index
    /// below n.
    pub fn state_hint(&self) -> String {
        match self.states.first() {
            Some(first) => format!(
                "give a label such as {first:?} or an index below {}",
                self.n_states()
            ),
            None => "this library has no states".to_string(),
        }
    }

    /// What to say after an unknown policy's name: the library's policies
    /// (the first 12 of them, and how many more).
    pub fn policy_hint(&self) -> String {
        const SHOWN: usize = 12;
        let names: Vec<&str> = self
            .policies
            .iter()
            .take(SHOWN)
            .map(|p| p.name.as_str())
            .collect();
        match self.policies.len() {
            0 => "this library has no policies".to_string(),
            n if n > SHOWN => format!(
                "accepted: {}, and {} more (GET /v1/libraries/{{id}} lists them)",
                names.join(", "),
                n - SHOWN
            ),
            _ => format!("accepted: {}", names.join(", ")),
        }
    }

    /// Resolves a request's `state`: a JSON string is a label, a JSON number a
    /// state index.
    ///
    /// # Errors
    /// An unknown label, an index out of range, or another JSON type.
    pub fn resolve_state(&self, v: &Value, path: &str) -> Result<usize, InputError> {
        match v {
            Value::String(s) => self.state_by_label(s).ok_or_else(|| {
                InputError::new(path, format!("unknown state {s:?}: {}", self.state_hint()))
            }),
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
            Order::Post(k) if k.get() > self.max_k() => Err(InputError::new(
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
        // Never stopped.
        Ok(self
            .weights_until(discount, k, &|| false)?
            .unwrap_or_default())
    }

    /// [`Library::weights`], giving up (`Ok(None)`) as soon as `stop` says
    /// the weights are no longer wanted (see
    /// [`crate::maths::weights::weights_until`]).
    ///
    /// # Errors
    /// `k` not answered by this library (see [`Library::check_order`]).
    pub fn weights_until(
        &self,
        discount: &Discount,
        k: Order,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<Vec<f64>>, InputError> {
        self.check_order(k)?;
        Ok(self
            .weights_with_bound_until(discount, k, stop)?
            .map(|(w, _)| w))
    }

    /// The work the weights of `(discount, k)` are on this library (see
    /// [`crate::maths::weights::cost`]): a server computes costly ones off
    /// its async threads.
    pub fn weights_cost(&self, discount: &Discount, k: Order) -> usize {
        crate::maths::weights::cost(discount, k, self.horizon)
    }

    /// [`Library::weights`] and the error bound of the values they give: for
    /// a Laplace-only library `b` with `|value − Σ_τ F_k(τ) g(τ)| ≤ b·Σ_τ|g(τ)|`
    /// for samples good to its precision ([`crate::maths::heads`]); `None`
    /// for an exact library, whose values are the sums themselves.
    ///
    /// # Errors
    /// As [`Library::weights`].
    pub fn weights_with_bound(
        &self,
        discount: &Discount,
        k: Order,
    ) -> Result<BoundedWeights, InputError> {
        // Never stopped.
        Ok(self
            .weights_with_bound_until(discount, k, &|| false)?
            .unwrap_or_default())
    }

    /// [`Library::weights_with_bound`], giving up (`Ok(None)`) as soon as
    /// `stop` says the weights are no longer wanted (see
    /// [`crate::maths::weights::weights_until`]).
    ///
    /// # Errors
    /// `k` not answered by this library (see [`Library::check_order`]).
    pub fn weights_with_bound_until(
        &self,
        discount: &Discount,
        k: Order,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<BoundedWeights>, InputError> {
        self.check_order(k)?;
        match (&self.laplace, k) {
            (Some(l), Order::Post(k)) => Ok(l
                .coefficients_until(discount, k.get(), stop)?
                .map(|c| (c.c, Some(c.error_bound)))),
            _ => Ok(
                crate::maths::weights::weights_until(discount, k, self.horizon, stop)
                    .ok()
                    .map(|w| (w, None)),
            ),
        }
    }

    /// The grid a Laplace-only library answers from; `None` for an exact
    /// library.
    pub fn grid(&self) -> Option<&Grid> {
        self.laplace.as_deref()
    }

    /// The row a value of `policy` at `state` is read from: its exact
    /// timeline, or for a Laplace-only library its Laplace samples.
    pub fn row(&self, state: usize, policy: usize) -> Row<'_> {
        match self.exact_timeline(state, policy) {
            Some(g) => g,
            None => self.samples(state, policy),
        }
    }

    /// The value of `policy` at `state` for weights from [`Library::weights`].
    /// Weights shorter than the row count as 0 past their end (so trailing
    /// zeros may be dropped).
    pub fn value(&self, state: usize, policy: usize, weights: &[f64]) -> f64 {
        self.row(state, policy).dot(weights)
    }

    /// The Laplace samples `V_γj`, j = 1..m, of `policy` at `state`.
    pub fn samples(&self, state: usize, policy: usize) -> Row<'_> {
        let m = self.gammas.len();
        self.values.row((policy * self.n_states() + state) * m, m)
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
        k: PostK,
        tau_star: &[f64],
    ) -> Result<Vec<f64>, InputError> {
        self.check_order(Order::Post(k))?;
        if let Some(g) = self.exact_timeline(state, policy) {
            let g = g.to_vec();
            return Ok(tau_star
                .iter()
                .map(|&t| crate::maths::weights::post_timeline(k.get(), &g, t))
                .collect());
        }
        let v = self.samples(state, policy);
        Ok(match &self.laplace {
            Some(l) => tau_star
                .iter()
                .map(|&t| v.dot(&l.inverter().fit_timeline(k.get(), t)))
                .collect(),
            None => vec![0.0; tau_star.len()],
        })
    }

    /// The exact timeline `g(τ)`, τ = 1..=H, of `policy` at `state`; `None` for
    /// a Laplace-only library.
    pub fn exact_timeline(&self, state: usize, policy: usize) -> Option<Row<'_>> {
        let t = self.timelines.as_ref()?;
        let h = self.horizon;
        Some(t.row((policy * self.n_states() + state) * h, h))
    }
}

/// Policy `i`, named `name` with `len` entries, among `earlier` ones, for
/// `n` states: its name must be new and its entries one per state.
fn check_policy(
    i: usize,
    name: &str,
    len: usize,
    n: usize,
    earlier: &[Policy],
) -> Result<(), InputError> {
    if earlier.iter().any(|q| q.name == name) {
        return Err(InputError::new(
            format!("policies[{i}].name"),
            format!("duplicate policy name {name:?}"),
        ));
    }
    if len != n {
        return Err(InputError::new(
            format!("policies[{i}].actions"),
            format!("has {len} entries, expected one per state ({n})"),
        ));
    }
    Ok(())
}

fn check_precision(precision: Option<f64>) -> Result<(), InputError> {
    match precision {
        Some(p) if !(p > 0.0 && p < 1.0) => Err(InputError::new(
            "defaults.precision",
            format!("must be in (0, 1), got {p}"),
        )),
        _ => Ok(()),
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
                data: self.values.as_row(),
            },
        )?;
        if let Some(t) = &self.timelines {
            map.serialize_entry(
                "timelines",
                &TimelinesOut {
                    horizon: self.horizon,
                    g: Nested {
                        dims: &[p, n, self.horizon],
                        data: t.as_row(),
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

fn check_len(
    field: &str,
    numbers: &Numbers,
    dims: [usize; 3],
    layout: &str,
) -> Result<(), InputError> {
    let expected = dims.iter().try_fold(1usize, |a, &d| a.checked_mul(d));
    if expected != Some(numbers.len()) {
        return Err(InputError::new(
            field,
            format!(
                "holds {} numbers, expected {dims:?} ({layout})",
                numbers.len()
            ),
        ));
    }
    Ok(())
}

/// Checks a policy's action at one state against the number of actions.
fn check_action(a: &Action, n_actions: usize, path: &str) -> Result<(), InputError> {
    let in_range = match a {
        Action::None => true,
        Action::Det(i) => *i < n_actions,
        Action::Stochastic(d) => d.iter().all(|&(i, _)| i < n_actions),
    };
    if in_range {
        Ok(())
    } else {
        Err(InputError::new(
            path,
            format!("action index out of range 0..{n_actions}"),
        ))
    }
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

/// A policy's action in one state from a library file: `null`, an index, or
/// `{"index": probability}`.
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
            distribution(dist, path)
        }
        _ => Err(InputError::new(
            path,
            "must be null, an action index, or an object {\"index\": probability}",
        )),
    }
}

/// A distribution over distinct actions whose probabilities sum to 1, as an
/// [`Action`]: one action left is deterministic.
fn distribution(mut dist: Vec<(usize, f64)>, path: &str) -> Result<Action, InputError> {
    let total: f64 = dist.iter().map(|&(_, p)| p).sum();
    if (total - 1.0).abs() > PROBABILITY_SUM_TOLERANCE {
        return Err(InputError::new(
            path,
            format!("probabilities sum to {total}, not 1 (within {PROBABILITY_SUM_TOLERANCE})"),
        ));
    }
    dist.sort_by_key(|&(a, _)| a);
    Ok(match dist.as_slice() {
        [(a, _)] => Action::Det(*a),
        _ => Action::stochastic(dist),
    })
}
