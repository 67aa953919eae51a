//! TD(0) estimates of `V_γ` for a whole γ grid at once: what `fechner learn`
//! runs. One transition `(s, r, s', done)` updates every γ_j:
//!
//! ```text
//! V_j(s) ← V_j(s) + α_n(s) · (r + γ_j·[not done]·V_j(s') − V_j(s)),   α_n = n^{−0.7}
//! ```
//!
//! with n the number of updates of s so far. Transitions come from episodes
//! sampled on an MDP with the library's policies (seeded; each episode
//! starts at a uniformly drawn state where the policy acts, so every state
//! is learnt), or from logged transitions `{"s","a","r","s2","done"}` of one
//! policy (JSON lines; `s` and `s2` are labels or indices). The result is a
//! Laplace-only library; its `defaults.precision` is the heuristic
//! `1/√(fewest updates of a state the policy acts in)`, which sets its
//! max_k.

use crate::learning::td::{stated_precision, TdGrid, MAX_PRECISION};
use crate::library::{Library, Numbers, Parts, MAX_HORIZON};
use crate::maths::discount::{Order, PostK};
use crate::maths::evaluate::default_gammas;
use crate::maths::mdp::Mdp;
use crate::maths::policy::{Policy, PolicySpec};
use crate::maths::rng::SplitMix64;
use crate::maths::InputError;
use serde_json::Value;

/// How to learn.
#[derive(Debug, Clone, PartialEq)]
pub struct LearnOptions {
    /// Which policies (as for `build`); `None` takes the MDP's default.
    pub policies: Option<PolicySpec>,
    /// Episodes per policy.
    pub episodes: usize,
    /// Longest episode.
    pub max_steps: usize,
    /// Number of discount factors (σ log-spaced over [1/(4H), 4]).
    pub gammas: usize,
    /// The library's timeline range H.
    pub horizon: usize,
    /// The seed of the sampling.
    pub seed: u64,
}

impl Default for LearnOptions {
    fn default() -> Self {
        LearnOptions {
            policies: None,
            episodes: 1000,
            max_steps: 1000,
            gammas: super::build::DEFAULT_GAMMAS,
            horizon: super::build::DEFAULT_HORIZON,
            seed: 0,
        }
    }
}

/// One logged transition.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition {
    /// State index.
    pub s: usize,
    /// Reward.
    pub r: f64,
    /// Next state index.
    pub s2: usize,
    /// Whether the episode ended with it.
    pub done: bool,
}

/// The TD(0) learner of one policy over a γ grid: the estimator of learning
/// while serving ([`TdGrid`]), from zero values with no prior weight.
struct Learner<'a> {
    gammas: &'a [f64],
    td: TdGrid,
}

impl Learner<'_> {
    fn update(&mut self, t: Transition) {
        self.td
            .update(self.gammas, t.s, t.r, t.s2, !t.done, 0.0, 1.0);
    }
}

/// Learns a Laplace-only library from episodes sampled on the MDP `doc`.
///
/// # Errors
/// An invalid MDP, an unusable policy set, or out-of-range options.
pub fn learn_from_mdp(doc: &Value, name: &str, opts: &LearnOptions) -> Result<Library, InputError> {
    let (mdp, policies, gammas) = setup(doc, opts)?;
    let n = mdp.n_states();
    let mut rng = SplitMix64::new(opts.seed);
    let mut values = Vec::with_capacity(policies.len() * n * gammas.len());
    let mut fewest = u64::MAX;
    for policy in &policies {
        let starts: Vec<usize> = (0..n).filter(|&s| policy.actions[s].acts()).collect();
        let mut learner = Learner {
            gammas: &gammas,
            td: TdGrid::zeros(n, gammas.len()),
        };
        if !starts.is_empty() {
            for _ in 0..opts.episodes {
                let mut s = starts[(rng.next_f64() * starts.len() as f64) as usize % starts.len()];
                for _ in 0..opts.max_steps {
                    let Some(t) = step(&mdp, policy, s, &mut rng) else {
                        break;
                    };
                    learner.update(t);
                    if t.done {
                        break;
                    }
                    s = t.s2;
                }
            }
        }
        fewest = fewest.min(
            starts
                .iter()
                .map(|&s| learner.td.visits[s])
                .min()
                .unwrap_or(u64::MAX),
        );
        values.extend_from_slice(&learner.td.v);
    }
    finish(doc, name, &mdp, policies, gammas, values, fewest, opts)
}

/// Learns the values of one policy (by name) from logged transitions, one
/// JSON object `{"s","a","r","s2","done"}` a line (`a` is not needed by
/// TD(0) and is ignored), on the states of the MDP `doc`; the other
/// policies of the library keep zero values.
///
/// # Errors
/// An invalid MDP or options, an unknown policy, or a bad line (its number
/// and what is wrong).
pub fn learn_from_transitions(
    doc: &Value,
    name: &str,
    opts: &LearnOptions,
    policy: &str,
    lines: &str,
) -> Result<Library, InputError> {
    let (mdp, policies, gammas) = setup(doc, opts)?;
    let n = mdp.n_states();
    let target = policies
        .iter()
        .position(|p| p.name == policy)
        .ok_or_else(|| InputError::new("--policy", format!("unknown policy {policy:?}")))?;
    let mut learner = Learner {
        gammas: &gammas,
        td: TdGrid::zeros(n, gammas.len()),
    };
    for (i, line) in lines.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        let path = format!("line {}", i + 1);
        let v: Value = serde_json::from_str(line)
            .map_err(|e| InputError::new(&path, format!("not valid JSON: {e}")))?;
        let state = |key: &str| -> Result<usize, InputError> {
            match v.get(key) {
                Some(Value::String(s)) => mdp.state_index(s),
                Some(Value::Number(x)) => x
                    .as_u64()
                    .and_then(|x| usize::try_from(x).ok())
                    .filter(|&x| x < n),
                _ => None,
            }
            .ok_or_else(|| {
                InputError::new(
                    format!("{path}.{key}"),
                    "must be a known state label or index",
                )
            })
        };
        let r = v
            .get("r")
            .and_then(Value::as_f64)
            .filter(|r| r.is_finite())
            .ok_or_else(|| InputError::new(format!("{path}.r"), "must be a finite number"))?;
        let done = v
            .get("done")
            .and_then(Value::as_bool)
            .ok_or_else(|| InputError::new(format!("{path}.done"), "must be true or false"))?;
        let (s, s2) = (state("s")?, state("s2")?);
        learner.update(Transition {
            s,
            r,
            s2,
            done: done || mdp.terminal[s2],
        });
    }
    let fewest = (0..n)
        .filter(|&s| policies[target].actions[s].acts())
        .map(|s| learner.td.visits[s])
        .min()
        .unwrap_or(u64::MAX);
    let m = gammas.len();
    let mut values = vec![0.0; policies.len() * n * m];
    values[target * n * m..(target + 1) * n * m].copy_from_slice(&learner.td.v);
    finish(doc, name, &mdp, policies, gammas, values, fewest, opts)
}

fn setup(doc: &Value, opts: &LearnOptions) -> Result<(Mdp, Vec<Policy>, Vec<f64>), InputError> {
    if opts.horizon == 0 || opts.horizon > MAX_HORIZON {
        return Err(InputError::new("--horizon", "out of range"));
    }
    let (mdp, policies) = super::build::model_and_policies(doc, opts.policies.as_ref())?;
    Ok((mdp, policies, default_gammas(opts.gammas, opts.horizon)))
}

/// One sampled transition of `policy` from `s`; `None` where it takes no
/// action or the MDP offers none.
fn step(mdp: &Mdp, policy: &Policy, s: usize, rng: &mut SplitMix64) -> Option<Transition> {
    let (_, o) = mdp.sample_step(s, &policy.actions[s], rng)?;
    let ends = o.done || mdp.terminal[o.next] || !policy.actions[o.next].acts();
    Some(Transition {
        s,
        r: o.reward,
        s2: o.next,
        done: ends,
    })
}

#[allow(clippy::too_many_arguments)]
fn finish(
    doc: &Value,
    name: &str,
    mdp: &Mdp,
    policies: Vec<Policy>,
    gammas: Vec<f64>,
    values: Vec<f64>,
    fewest: u64,
    opts: &LearnOptions,
) -> Result<Library, InputError> {
    let name = if mdp.name.is_empty() { name } else { &mdp.name };
    let precision = if fewest == u64::MAX {
        MAX_PRECISION
    } else {
        stated_precision(fewest as f64)
    };
    let lib = Library::from_parts(Parts {
        name: name.to_string(),
        description: format!(
            "values learnt by TD(0) over {} discount factors",
            gammas.len()
        ),
        states: mdp.states.clone(),
        actions: mdp.actions.clone(),
        policies,
        gammas,
        values: Numbers::F64(values),
        timelines: None,
        model: Some(doc.clone()),
        default_k: Order::Post(PostK::saturating(1)),
        horizon: opts.horizon,
        precision: Some(precision),
    })?;
    // Estimates this coarse answer few orders: default to one the library answers.
    let k = PostK::saturating(LEARNT_DEFAULT_K.min(lib.max_k()));
    lib.with_default_k(Order::Post(k))
}

/// Default k of a learnt library (lowered to its max_k where that is smaller).
pub const LEARNT_DEFAULT_K: u32 = 3;
