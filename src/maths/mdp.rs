//! MDPs (contract §4): the gridworld form and the general, gymnasium-shaped
//! form, parsed from JSON into one validated model.

use super::policy::Policy;
use super::InputError;
use serde_json::Value;

/// Tolerance on the probabilities of one (state, action), and of a stochastic
/// policy's distribution: they must sum to 1 within this.
pub const PROBABILITY_SUM_TOLERANCE: f64 = 1e-6;

/// One possible result of taking an action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// Probability of this outcome (> 0 after parsing is not required; ≥ 0).
    pub prob: f64,
    /// Index of the next state.
    pub next: usize,
    /// Reward of the transition.
    pub reward: f64,
    /// Whether the episode ends after this transition.
    pub done: bool,
}

/// The layout of a gridworld, kept for goal policies and pictures.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    /// The map rows as given.
    pub map: Vec<String>,
    /// Rows and columns.
    pub rows: usize,
    /// Columns.
    pub cols: usize,
    /// Reward keys in sorted order, with their rewards.
    pub rewards: Vec<(char, f64)>,
    /// Slip probability in [0, 1).
    pub slip: f64,
    /// Reward of every transition not into a reward cell.
    pub step_reward: f64,
    /// For each state (in state order), its (row, col).
    pub cells: Vec<(usize, usize)>,
    /// For each state, the reward key of its cell, if it is a reward cell.
    pub cell_key: Vec<Option<char>>,
}

/// A validated MDP: states, actions, and for each (state, action) the list of
/// outcomes, or nothing where the action is not available.
#[derive(Debug, Clone, PartialEq)]
pub struct Mdp {
    /// The file's `name` (may be empty).
    pub name: String,
    /// State labels, in the order of §4.
    pub states: Vec<String>,
    /// Action names, in order.
    pub actions: Vec<String>,
    /// Start state, if the file names one (`S` in a gridworld, `start` in a general MDP).
    pub start: Option<usize>,
    /// `transitions[s][a]`: the outcomes, `None` where `a` is not available at `s`.
    /// Terminal states have no available action.
    pub transitions: Vec<Vec<Option<Vec<Outcome>>>>,
    /// Whether each state is terminal.
    pub terminal: Vec<bool>,
    /// The gridworld layout, for the gridworld form.
    pub grid: Option<Grid>,
    /// The file's explicit `policies`, validated, in file order (empty if none).
    pub policies: Vec<Policy>,
}

impl Mdp {
    /// Parses and validates an MDP document (either form).
    ///
    /// # Errors
    /// The first problem found, with the JSON path of the field at fault.
    pub fn from_json(_doc: &Value) -> Result<Mdp, InputError> {
        Err(InputError::new("", "not yet implemented"))
    }

    /// Index of the state with this label.
    pub fn state_index(&self, label: &str) -> Option<usize> {
        self.states.iter().position(|s| s == label)
    }

    /// Number of states.
    pub fn n_states(&self) -> usize {
        self.states.len()
    }
}
