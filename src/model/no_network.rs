//! Without the `onnx` feature there is no network runtime: a model library
//! is refused on load, saying so.

use crate::maths::policy::Action;

/// What a policy-heads network's `actions` output holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionsOutput {
    /// `[N, p]` action indices.
    Indices,
    /// `[N, p, A]` scores.
    Scores(usize),
}

/// A network (never made in this build).
#[derive(Debug)]
pub struct Network(());

/// A network's outputs (never made in this build).
#[derive(Debug, Clone)]
pub struct Outputs(());

impl Outputs {
    /// How many observations.
    pub fn len(&self) -> usize {
        0
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        true
    }

    /// Observation i's heads.
    pub fn values(&self, _: usize) -> &[f32] {
        &[]
    }

    /// Observation i's policies' actions.
    pub fn actions(&self, _: usize, _: usize) -> &[Action] {
        &[]
    }
}

impl Network {
    /// Refuses: this build has no network runtime.
    ///
    /// # Errors
    /// Always.
    #[allow(clippy::too_many_arguments)]
    pub fn load(
        _: &std::path::Path,
        _: &str,
        _: usize,
        _: &str,
        _: Option<&str>,
        _: usize,
        _: usize,
        _: usize,
    ) -> Result<Network, String> {
        Err("this fechner was built without the onnx feature, so it runs no networks: build it with `--features onnx` (the default)".into())
    }

    /// The actions output.
    pub fn actions(&self) -> Option<ActionsOutput> {
        None
    }

    /// Never runs.
    ///
    /// # Errors
    /// Always.
    pub fn run(&self, _: &[f32], _: usize) -> Result<Outputs, String> {
        Err("no network runtime in this build".into())
    }
}
