//! Model libraries, `fechner.model/v1` (reference §5.7): a network over
//! continuous observations with one value head per γ, per policy or per
//! action (Q-heads), served like a library.
//!
//! A model library is a manifest `NAME.json` next to its network
//! `NAME.onnx`. The manifest names the network's input and outputs, the
//! rows (policies or actions), the γ grid of the heads and their precision;
//! the network is checked and optimised once at load with a symbolic batch
//! dimension (`network`, tract), and refused, with the manifest's name and
//! the problem, where its shapes do not match the manifest or it gives
//! non-finite outputs on a probe input. Answers come from the network's
//! heads for an observation through the grid's inversion
//! ([`crate::maths::heads::Grid`]), the same as a Laplace-only library's;
//! [`AtObservation`] is the network's output at one observation as a
//! decision source ([`crate::decision::Rows`]).

#[cfg(feature = "onnx")]
mod network;
#[cfg(not(feature = "onnx"))]
#[path = "no_network.rs"]
mod network;

pub use network::{ActionsOutput, Network, Outputs};

use crate::decision::{Describe, Rows};
use crate::library::{LibraryError, DEFAULT_LAPLACE_HORIZON, MAX_HORIZON};
use crate::maths::heads::Grid;
use crate::maths::policy::Action;
use crate::maths::rows::Row;
use serde::Deserialize;
use std::path::Path;

/// The format tag of model library manifests.
pub const FORMAT: &str = "fechner.model/v1";

/// Largest `observation_size` a manifest may state.
pub const MAX_OBSERVATION_SIZE: usize = 1 << 16;

/// What a network's rows of heads are.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum HeadsKind {
    /// One row per policy; an optional `actions` output gives each policy's
    /// action at the observation.
    Policies,
    /// One row per action (Q-heads): the chosen row is the action.
    Actions,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Defaults {
    #[serde(default)]
    k: Option<u32>,
}

/// The manifest as written.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    format: String,
    #[serde(default)]
    name: Option<String>,
    #[serde(default)]
    description: Option<String>,
    onnx: String,
    input: String,
    observation_size: usize,
    values: String,
    heads: HeadsKind,
    #[serde(default)]
    actions: Option<String>,
    #[serde(default)]
    policies: Option<Vec<String>>,
    #[serde(default)]
    action_names: Option<Vec<String>>,
    gammas: Vec<f64>,
    precision: f64,
    #[serde(default)]
    horizon: Option<usize>,
    #[serde(default)]
    defaults: Option<Defaults>,
}

#[derive(Deserialize)]
struct FormatOnly {
    #[serde(default)]
    format: Option<String>,
}

/// Whether the JSON document `bytes` says it is a model library manifest
/// (`"format": "fechner.model/v1"`); anything else is read as a library file.
pub fn is_manifest(bytes: &[u8]) -> bool {
    serde_json::from_slice::<FormatOnly>(bytes)
        .ok()
        .and_then(|f| f.format)
        .is_some_and(|f| f == FORMAT)
}

/// A validated model library: its rows, the grid of its heads, its network.
#[derive(Debug)]
pub struct ModelLibrary {
    name: String,
    description: String,
    kind: HeadsKind,
    rows: Vec<String>,
    action_names: Vec<String>,
    /// For Q-heads, row i's action is action i.
    row_actions: Vec<Action>,
    observation_size: usize,
    grid: Grid,
    default_k: u32,
    network: Network,
}

fn distinct(names: &[String], field: &str) -> Result<(), String> {
    if names.is_empty() {
        return Err(format!("{field}: must name at least one"));
    }
    for (i, n) in names.iter().enumerate() {
        if names[..i].contains(n) {
            return Err(format!("{field}[{i}]: duplicate name {n:?}"));
        }
    }
    Ok(())
}

impl ModelLibrary {
    /// Loads the manifest at `path` and its network, checking both.
    ///
    /// # Errors
    /// The manifest's name and the first problem (a field, the network's
    /// shapes, a non-finite output on the probe input).
    pub fn load(path: &Path) -> Result<ModelLibrary, LibraryError> {
        let source = path.display().to_string();
        let bytes = std::fs::read(path)
            .map_err(|e| LibraryError::new(&source, format!("cannot read: {e}")))?;
        ModelLibrary::from_slice(&bytes, path)
    }

    /// The manifest `bytes`, read from `path` (its network's path is
    /// relative to it), checked with its network.
    ///
    /// # Errors
    /// As [`ModelLibrary::load`].
    pub fn from_slice(bytes: &[u8], path: &Path) -> Result<ModelLibrary, LibraryError> {
        ModelLibrary::from_manifest(bytes, path)
            .map_err(|p| LibraryError::new(path.display().to_string(), p))
    }

    fn from_manifest(bytes: &[u8], path: &Path) -> Result<ModelLibrary, String> {
        let mut de = serde_json::Deserializer::from_slice(bytes);
        let m: Manifest = serde_path_to_error::deserialize(&mut de).map_err(|e| {
            let at = e.path().to_string();
            let inner = e.into_inner();
            if at.is_empty() || at == "." {
                format!("not a valid model library manifest: {inner}")
            } else {
                format!("not a valid model library manifest: {at}: {inner}")
            }
        })?;
        if m.format != FORMAT {
            return Err(format!("format: must be {FORMAT:?}, got {:?}", m.format));
        }
        if !(1..=MAX_OBSERVATION_SIZE).contains(&m.observation_size) {
            return Err(format!(
                "observation_size: must be from 1 to {MAX_OBSERVATION_SIZE}, got {}",
                m.observation_size
            ));
        }
        let (rows, action_names) = match m.heads {
            HeadsKind::Policies => {
                let policies = m
                    .policies
                    .ok_or("policies: required with heads \"policies\" (one name per row)")?;
                distinct(&policies, "policies")?;
                let names = match (&m.actions, m.action_names) {
                    (Some(_), Some(a)) => {
                        distinct(&a, "action_names")?;
                        a
                    }
                    (Some(_), None) => {
                        return Err("action_names: required with an actions output (one name per action index)".into())
                    }
                    (None, Some(_)) => {
                        return Err("action_names: names the actions of the actions output; this manifest names none (give actions, or leave action_names out)".into())
                    }
                    (None, None) => Vec::new(),
                };
                (policies, names)
            }
            HeadsKind::Actions => {
                if m.policies.is_some() {
                    return Err("policies: heads \"actions\" has one row per action, named by action_names; leave policies out".into());
                }
                if m.actions.is_some() {
                    return Err("actions: with heads \"actions\" each row is its own action; leave the actions output out".into());
                }
                let names = m
                    .action_names
                    .ok_or("action_names: required with heads \"actions\" (one name per row)")?;
                distinct(&names, "action_names")?;
                (names.clone(), names)
            }
        };
        let horizon = m.horizon.unwrap_or(DEFAULT_LAPLACE_HORIZON);
        if !(1..=MAX_HORIZON).contains(&horizon) {
            return Err(format!(
                "horizon: must be from 1 to {MAX_HORIZON}, got {horizon}"
            ));
        }
        let grid = Grid::new(&m.gammas, horizon, m.precision).map_err(|e| e.to_string())?;
        let default_k = match m.defaults.and_then(|d| d.k) {
            Some(k) => {
                grid.order(k)
                    .map_err(|e| format!("defaults.k: {}", e.message))?;
                k
            }
            None => grid.default_k(),
        };
        let onnx = path
            .parent()
            .unwrap_or_else(|| Path::new("."))
            .join(&m.onnx);
        let network = Network::load(
            &onnx,
            &m.input,
            m.observation_size,
            &m.values,
            m.actions.as_deref(),
            rows.len(),
            m.gammas.len(),
            action_names.len(),
        )
        .map_err(|e| format!("{}: {e}", m.onnx))?;
        let row_actions = match m.heads {
            HeadsKind::Actions => (0..rows.len()).map(Action::Det).collect(),
            HeadsKind::Policies => Vec::new(),
        };
        let name = m.name.unwrap_or_else(|| {
            path.file_stem()
                .and_then(|s| s.to_str())
                .unwrap_or("")
                .to_string()
        });
        Ok(ModelLibrary {
            name,
            description: m.description.unwrap_or_default(),
            kind: m.heads,
            rows,
            action_names,
            row_actions,
            observation_size: m.observation_size,
            grid,
            default_k,
            network,
        })
    }

    /// The manifest's `name` (else the file stem).
    pub fn name(&self) -> &str {
        &self.name
    }

    /// The manifest's `description`.
    pub fn description(&self) -> &str {
        &self.description
    }

    /// What the rows are.
    pub fn kind(&self) -> HeadsKind {
        self.kind
    }

    /// The rows' names: policies, or actions for Q-heads.
    pub fn rows(&self) -> &[String] {
        &self.rows
    }

    /// Index of a row by name.
    pub fn row_by_name(&self, name: &str) -> Option<usize> {
        self.rows.iter().position(|r| r == name)
    }

    /// Action names (those of the actions output, or the rows for Q-heads).
    pub fn action_names(&self) -> &[String] {
        &self.action_names
    }

    /// d, the length of an observation.
    pub fn observation_size(&self) -> usize {
        self.observation_size
    }

    /// The grid of the heads, its inversion and max_k.
    pub fn grid(&self) -> &Grid {
        &self.grid
    }

    /// The order of a request that gives none.
    pub fn default_k(&self) -> u32 {
        self.default_k
    }

    /// The network.
    pub fn network(&self) -> &Network {
        &self.network
    }

    /// The network's outputs for `n` observations (`n · d` numbers, one
    /// observation after another).
    ///
    /// # Errors
    /// A failure of the network itself (a checked network does not fail on
    /// inputs of its shape).
    pub fn run(&self, observations: &[f32], n: usize) -> Result<Outputs, String> {
        self.network.run(observations, n)
    }

    /// Observation `i` of `outputs` as a decision source.
    pub fn at<'a>(&'a self, outputs: &'a Outputs, i: usize) -> AtObservation<'a> {
        let p = self.rows.len();
        let actions = match self.kind {
            HeadsKind::Actions => &self.row_actions[..],
            HeadsKind::Policies => outputs.actions(i, p),
        };
        AtObservation {
            lib: self,
            values: outputs.values(i),
            m: self.grid.gammas().len(),
            actions,
        }
    }
}

/// A model library's rows at one observation: the network's heads there,
/// and each row's action.
#[derive(Debug, Clone, Copy)]
pub struct AtObservation<'a> {
    lib: &'a ModelLibrary,
    values: &'a [f32],
    m: usize,
    actions: &'a [Action],
}

impl AtObservation<'_> {
    /// Whether every head is finite (a network may overflow on an input far
    /// from those it was trained on).
    pub fn is_finite(&self) -> bool {
        self.values.iter().all(|v| v.is_finite())
    }

    /// Row `i`'s heads.
    pub fn heads(&self, i: usize) -> &[f32] {
        let start = i * self.m;
        self.values.get(start..start + self.m).unwrap_or(&[])
    }
}

impl Rows for AtObservation<'_> {
    fn count(&self) -> usize {
        self.lib.rows.len()
    }

    fn row(&self, i: usize) -> Row<'_> {
        Row::F32(self.heads(i))
    }

    /// Every row acts, but a policy that the network's actions output says
    /// takes no action here (an index outside `action_names`, such as −1):
    /// like a library's policy where it takes none (reference §2.7), it is
    /// never chosen.
    fn acts(&self, i: usize) -> bool {
        self.actions.is_empty() || self.actions.get(i).is_some_and(Action::acts)
    }
}

impl Describe for AtObservation<'_> {
    fn subject(&self) -> &str {
        ""
    }

    fn name(&self, i: usize) -> &str {
        self.lib.rows.get(i).map(String::as_str).unwrap_or("")
    }

    fn action(&self, i: usize) -> Option<&Action> {
        self.actions.get(i)
    }

    fn action_name(&self, a: usize) -> Option<&str> {
        self.lib.action_names.get(a).map(String::as_str)
    }

    fn has_subject(&self) -> bool {
        false
    }
}
