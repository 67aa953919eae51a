//! A model library's network, run with tract (`tract-onnx`, pure Rust):
//! read, typed and optimised once at load with a symbolic batch dimension
//! `N`, its input and outputs checked against the manifest, probed once for
//! finite outputs; then run on a batch of observations per request.

use crate::maths::policy::Action;
use tract_onnx::prelude::*;
use tract_onnx::tract_core::ops::change_axes::AxisOp;

/// What a policy-heads network's `actions` output holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ActionsOutput {
    /// `[N, p]`: each policy's action index (any integer or float type,
    /// read as an integer).
    Indices,
    /// `[N, p, A]`: a score per action; the largest is the action (the
    /// lowest index on a tie).
    Scores(usize),
}

/// Most idle run states a network keeps in each shard (one per thread that
/// ran it at once is what is ever needed).
const MAX_IDLE_STATES: usize = 4;

/// A checked, optimised network.
pub struct Network {
    plan: Arc<TypedRunnableModel>,
    /// Run states of the plan kept between runs: a state holds what every
    /// node needs to run (its slots, the constants, the matrix products'
    /// scratch space), which a fresh one allocates again on every request.
    /// Kept by the thread that ran them (see [`crate::shard`]): a worker
    /// takes back its own states, uncontended, and their buffers stay with
    /// the thread (and the allocator's arena) they were made on.
    idle: [std::sync::Mutex<Vec<TypedSimpleState>>; crate::shard::SHARDS],
    /// Whether a state may be kept: only where no node keeps a state of its
    /// own across runs (a recurrent or streaming op would carry one
    /// request's inputs into the next).
    reusable: bool,
    d: usize,
    p: usize,
    m: usize,
    n_actions: usize,
    actions: Option<ActionsOutput>,
}

impl std::fmt::Debug for Network {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Network")
            .field("observation_size", &self.d)
            .field("rows", &self.p)
            .field("heads", &self.m)
            .field("actions", &self.actions)
            .finish()
    }
}

/// The network's outputs for a batch of observations.
#[derive(Debug, Clone)]
pub struct Outputs {
    n: usize,
    row_len: usize,
    values: Vec<f32>,
    actions: Vec<Action>,
}

impl Outputs {
    /// How many observations.
    pub fn len(&self) -> usize {
        self.n
    }

    /// Whether there are none.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Observation i's heads: p rows of m, row after row.
    pub fn values(&self, i: usize) -> &[f32] {
        let start = i * self.row_len;
        self.values.get(start..start + self.row_len).unwrap_or(&[])
    }

    /// Observation i's policies' actions (empty without an actions output).
    pub fn actions(&self, i: usize, p: usize) -> &[Action] {
        self.actions.get(i * p..(i + 1) * p).unwrap_or(&[])
    }
}

/// The concrete size of a dimension, if it has one.
fn concrete(d: &TDim) -> Option<usize> {
    d.as_i64().and_then(|x| usize::try_from(x).ok())
}

fn shape_text(dims: &[TDim]) -> String {
    let parts: Vec<String> = dims.iter().map(ToString::to_string).collect();
    format!("[{}]", parts.join(", "))
}

impl Network {
    /// Reads the ONNX file at `path`, checks it against the manifest
    /// (`input` its one input, of `d` numbers per observation; `values` an
    /// output `[N, p, m]` or `[N, p·m]` of f32; `actions`, if named, an
    /// output `[N, p]` or `[N, p, n_actions]`), optimises it for any batch
    /// size and runs it once on a probe batch (zeros, ones), whose outputs
    /// must be finite.
    ///
    /// # Errors
    /// What does not match, or does not load, in words.
    #[allow(clippy::too_many_arguments)]
    pub fn load(
        path: &std::path::Path,
        input: &str,
        d: usize,
        values: &str,
        actions: Option<&str>,
        p: usize,
        m: usize,
        n_actions: usize,
    ) -> Result<Network, String> {
        let mut model = tract_onnx::onnx()
            .model_for_path(path)
            .map_err(|e| format!("not an ONNX network tract can read: {e:#}"))?;
        let inputs = model.input_outlets().map_err(|e| e.to_string())?.to_vec();
        if inputs.len() != 1 {
            return Err(format!(
                "the network has {} inputs; a model library's network takes one, the observations",
                inputs.len()
            ));
        }
        let in_name = model.node(inputs[0].node).name.clone();
        if in_name != input {
            return Err(format!(
                "input: the network's input is {in_name:?}, not {input:?}"
            ));
        }
        let n = model.sym("N");
        model
            .set_input_fact(
                0,
                InferenceFact::dt_shape(f32::datum_type(), [TDim::from(n.clone()), d.to_dim()]),
            )
            .map_err(|e| format!("input {input:?}: {e:#}"))?;
        let mut wanted = vec![values.to_string()];
        wanted.extend(actions.map(str::to_string));
        model
            .select_outputs_by_name(&wanted)
            .map_err(|e| format!("outputs {wanted:?}: not outputs of the network ({e})"))?;
        let typed = model.into_optimized().map_err(|e| {
            format!("the network does not take input {input:?} of shape [N, {d}] (f32): {e:#}")
        })?;
        let batch = TDim::from(n);
        let fact = |i: usize| {
            typed
                .output_fact(i)
                .map(|f| (f.datum_type, f.shape.dims().to_vec()))
                .map_err(|e| e.to_string())
        };
        let (dt, dims) = fact(0)?;
        let values_ok = match dims.as_slice() {
            [b, a] => *b == batch && concrete(a) == Some(p * m),
            [b, a, c] => *b == batch && concrete(a) == Some(p) && concrete(c) == Some(m),
            _ => false,
        };
        if !values_ok || dt != f32::datum_type() {
            return Err(format!(
                "values: output {values:?} is {dt:?} of shape {}, expected f32 of shape [N, {p}, {m}] or [N, {}] ({p} rows of {m} heads)",
                shape_text(&dims),
                p * m
            ));
        }
        let actions_kind = match actions {
            None => None,
            Some(name) => {
                let (dt, dims) = fact(1)?;
                match dims.as_slice() {
                    [b, a] if *b == batch && concrete(a) == Some(p) => Some(ActionsOutput::Indices),
                    [b, a, c]
                        if *b == batch
                            && concrete(a) == Some(p)
                            && concrete(c) == Some(n_actions)
                            && dt.is_float() =>
                    {
                        Some(ActionsOutput::Scores(n_actions))
                    }
                    _ => {
                        return Err(format!(
                            "actions: output {name:?} is {dt:?} of shape {}, expected [N, {p}] (action indices) or [N, {p}, {n_actions}] (float scores, one per action name)",
                            shape_text(&dims)
                        ))
                    }
                }
            }
        };
        let plan = without_trailing_reshapes(typed)
            .map_err(|e| format!("the network cannot be planned: {e:#}"))?
            .into_runnable()
            .map_err(|e| format!("the network cannot be planned: {e:#}"))?;
        let reusable = plan
            .spawn()
            .is_ok_and(|state| state.op_states.iter().all(Option::is_none));
        let network = Network {
            plan,
            idle: Default::default(),
            reusable,
            d,
            p,
            m,
            n_actions,
            actions: actions_kind,
        };
        let mut probe = vec![0.0f32; d];
        probe.resize(2 * d, 1.0f32);
        let out = network
            .run(&probe, 2)
            .map_err(|e| format!("the network fails on a probe input: {e}"))?;
        for (i, what) in ["all zeros", "all ones"].iter().enumerate() {
            if let Some(j) = out.values(i).iter().position(|v| !v.is_finite()) {
                return Err(format!(
                    "values: output {values:?} is not finite on the probe input {what} (head {}, row {}: {})",
                    j % m,
                    j / m,
                    out.values(i)[j]
                ));
            }
        }
        Ok(network)
    }

    /// The actions output, if the network has one.
    pub fn actions(&self) -> Option<ActionsOutput> {
        self.actions
    }

    /// Keeps a state that has run, for the next run, when states may be kept.
    fn keep(&self, state: TypedSimpleState) {
        if !self.reusable {
            return;
        }
        if let Ok(mut idle) = self.idle[crate::shard::slot()].lock() {
            if idle.len() < MAX_IDLE_STATES {
                idle.push(state);
            }
        }
    }

    /// Runs the network on `n` observations (`n · d` numbers).
    ///
    /// # Errors
    /// A wrong number of inputs, or a failure of the network.
    pub fn run(&self, observations: &[f32], n: usize) -> Result<Outputs, String> {
        if observations.len() != n * self.d {
            return Err(format!(
                "{} numbers for {n} observations of {}",
                observations.len(),
                self.d
            ));
        }
        let input = Tensor::from_shape(&[n, self.d], observations).map_err(|e| e.to_string())?;
        let kept = self.idle[crate::shard::slot()]
            .lock()
            .ok()
            .and_then(|mut idle| idle.pop());
        let mut state = match kept {
            Some(state) => state,
            None => self.plan.spawn().map_err(|e| format!("{e:#}"))?,
        };
        let out = state
            .run(tvec!(input.into_tvalue()))
            .map_err(|e| format!("{e:#}"))?;
        // A state whose run succeeded is reset for the next one (a failed
        // run's state is dropped).
        self.keep(state);
        let row_len = self.p * self.m;
        let values = plain::<f32>(out.first().ok_or("the network gave no output")?)?.to_vec();
        if values.len() != n * row_len {
            return Err(format!(
                "the network gave {} values for {n} observations of {row_len}",
                values.len()
            ));
        }
        let actions = match (self.actions, out.get(1)) {
            (None, _) | (_, None) => Vec::new(),
            (Some(ActionsOutput::Indices), Some(t)) => {
                let idx = t.cast_to::<i64>().map_err(|e| e.to_string())?;
                plain::<i64>(&idx)?
                    .iter()
                    .map(|&a| match usize::try_from(a) {
                        Ok(a) if a < self.n_actions => Action::Det(a),
                        _ => Action::None,
                    })
                    .collect()
            }
            (Some(ActionsOutput::Scores(a)), Some(t)) => {
                let scores = t.cast_to::<f32>().map_err(|e| e.to_string())?;
                plain::<f32>(&scores)?
                    .chunks_exact(a.max(1))
                    .map(|s| {
                        let mut best: Option<(usize, f32)> = None;
                        for (i, &x) in s.iter().enumerate() {
                            if x.is_finite() && best.is_none_or(|(_, b)| x > b) {
                                best = Some((i, x));
                            }
                        }
                        best.map_or(Action::None, |(i, _)| Action::Det(i))
                    })
                    .collect()
            }
        };
        Ok(Outputs {
            n,
            row_len,
            values,
            actions,
        })
    }
}

/// The model with each output that a reshape makes (an axis added or
/// removed, or a reshape: none of them moves a number) taken from before the
/// reshape. The outputs are read as their numbers in row-major order, which
/// a reshape does not change, and the reshape, with its shape arithmetic on
/// the symbolic batch, is then not run on every request. The shapes were
/// checked against the manifest before (see [`Network::load`]), and the
/// number of values is checked on every run.
fn without_trailing_reshapes(model: TypedModel) -> TractResult<TypedModel> {
    let sources = model.input_outlets()?.to_vec();
    let mut outputs = model.output_outlets()?.to_vec();
    for outlet in &mut outputs {
        loop {
            let node = model.node(outlet.node);
            let moves_nothing = matches!(
                node.op_as::<AxisOp>(),
                Some(AxisOp::Add(_) | AxisOp::Rm(_) | AxisOp::Reshape(..))
            );
            match node.inputs.as_slice() {
                [input] if moves_nothing && !sources.contains(input) => *outlet = *input,
                _ => break,
            }
        }
    }
    model.with_output_outlets(&outputs)
}

/// A tensor's numbers in row-major order: a slice of its storage (a tensor
/// is contiguous), not an iteration over a view of any rank.
fn plain<D: Datum>(t: &Tensor) -> Result<&[D], String> {
    t.try_as_plain_ram()
        .and_then(|view| view.as_slice::<D>())
        .map_err(|e| e.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;
    use tract_onnx::tract_core::ops::math::neg;

    /// A net `x → −x → reshape [N, 6] to [N, 2, 3] → add an axis`.
    fn reshaped() -> TractResult<TypedModel> {
        let mut model = TypedModel::default();
        let n = model.sym("N");
        let x = model.add_source("x", f32::fact([TDim::from(n.clone()), 6.to_dim()]))?;
        let y = model.wire_node("neg", neg(), &[x])?;
        let z = model.wire_node(
            "reshape",
            AxisOp::Reshape(1, tvec![6.to_dim()], tvec![2.to_dim(), 3.to_dim()]),
            &y,
        )?;
        let w = model.wire_node("add", AxisOp::Add(3), &z)?;
        model.with_output_outlets(&w)
    }

    /// The outputs are taken from before the reshapes (to the node before
    /// them, not past it), and give the same numbers in the same order.
    #[test]
    fn trailing_reshapes_are_not_run_and_change_no_number() -> TractResult<()> {
        let model = reshaped()?;
        let peeled = without_trailing_reshapes(model.clone())?;
        let out = peeled.output_outlets()?[0];
        assert_eq!(peeled.node(out.node).name, "neg");
        let input: Vec<f32> = (0..12).map(|i| i as f32 * 0.5 - 2.0).collect();
        let run = |m: TypedModel| -> TractResult<Vec<f32>> {
            let x = Tensor::from_shape(&[2, 6], &input)?;
            let out = m.into_runnable()?.run(tvec!(x.into_tvalue()))?;
            Ok(plain::<f32>(&out[0])
                .map(<[f32]>::to_vec)
                .unwrap_or_default())
        };
        let (want, got) = (run(model)?, run(peeled)?);
        assert_eq!(want.len(), 12);
        assert_eq!(
            want.iter().map(|v| v.to_bits()).collect::<Vec<_>>(),
            got.iter().map(|v| v.to_bits()).collect::<Vec<_>>()
        );
        // A transpose moves numbers: it stays.
        let mut moved = reshaped()?;
        let z = moved.output_outlets()?[0];
        let t = moved.wire_node("move", AxisOp::Move(1, 2), &[z])?;
        let kept = without_trailing_reshapes(moved.with_output_outlets(&t)?)?;
        let out = kept.output_outlets()?[0];
        assert_eq!(kept.node(out.node).name, "move");
        Ok(())
    }
}
