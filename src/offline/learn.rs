//! TD(0) estimates of `V_γ` for a whole γ grid at once: what `fechner learn`
//! runs. One transition `(s, a, r, s', done)` updates every γ_j:
//!
//! ```text
//! V_j(s) ← V_j(s) + min(1, α_n(s)·ρ) · (r + γ_j·[not done]·V_j(s') − V_j(s)),   α_n = n^{−0.7}
//! ```
//!
//! with n the number of updates of s so far and ρ the importance ratio of
//! the transition (1 on-policy). Transitions come from episodes sampled on an
//! MDP with the library's policies (seeded; each episode starts at a
//! uniformly drawn state where the policy acts, so every state is learnt),
//! or from a log of transitions `{"s","a","r","s2","done","prob"?}` (JSON
//! lines; `s` and `s2` are labels or indices, `a` an action name or index).
//! A log is learnt for one policy: without `prob` every line must be a
//! transition of that policy; with `prob` (the behaviour policy's
//! probability of `a`) on every line, off-policy, with ρ = π(a|s)/prob. The
//! result is a Laplace-only library; its `defaults.precision` is the
//! heuristic `1/√(fewest effective updates of a state the policy acts in)`,
//! which sets its max_k.

use crate::learning::td::{stated_precision, TdGrid, MAX_PRECISION};
use crate::library::{Library, Numbers, Parts, MAX_HORIZON};
use crate::maths::discount::{Order, PostK};
use crate::maths::evaluate::default_gammas;
use crate::maths::inversion::{MAX_GRID, MIN_GRID};
use crate::maths::mdp::Mdp;
use crate::maths::planning::{default_spec, make_policies};
use crate::maths::policy::{Action, Policy, PolicySpec};
use crate::maths::rng::SplitMix64;
use crate::maths::InputError;
use serde_json::Value;
use std::collections::HashMap;
use std::fmt;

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

/// Why learning is refused, by what is at fault, so that the caller can
/// name the right file or flag.
#[derive(Debug, Clone, PartialEq)]
pub enum LearnError {
    /// The MDP document, or a policy set it cannot give (`--policies`).
    Mdp(InputError),
    /// An option: `--policy`, `--gammas`, `--horizon` (the path names it).
    Option(InputError),
    /// The log of transitions: one line (the path starts with `line N`), or
    /// the log as a whole (no path).
    Log(InputError),
}

impl LearnError {
    /// The problem, whoever is at fault.
    pub fn problem(&self) -> &InputError {
        match self {
            LearnError::Mdp(e) | LearnError::Option(e) | LearnError::Log(e) => e,
        }
    }
}

impl fmt::Display for LearnError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        self.problem().fmt(f)
    }
}

impl std::error::Error for LearnError {}

/// One transition, as TD(0) uses it.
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
    /// The shared TD(0) estimate over the grid (`serve --learn` uses it too).
    td: TdGrid,
    /// Σρ and Σρ² of each state's updates.
    weight: Vec<(f64, f64)>,
}

impl<'a> Learner<'a> {
    fn new(gammas: &'a [f64], n: usize) -> Self {
        Learner {
            gammas,
            td: TdGrid::zeros(n, gammas.len()),
            weight: vec![(0.0, 0.0); n],
        }
    }

    /// One update, weighted by the importance ratio `rho` (1 on-policy; 0
    /// teaches nothing but counts as a visit of `t.s`). The step is capped
    /// at 1: α·ρ > 1 only in a state's first few updates (while n^0.7 < ρ),
    /// so the cap changes nothing in the limit.
    fn update(&mut self, t: Transition, rho: f64) {
        let w = &mut self.weight[t.s];
        w.0 += rho;
        w.1 += rho * rho;
        self.td
            .update(self.gammas, t.s, t.r, t.s2, !t.done, 0.0, rho);
    }

    /// The effective number of updates of `s`, (Σρ)²/Σρ²: the number of
    /// updates on-policy, fewer where the weights are uneven.
    fn effective(&self, s: usize) -> f64 {
        let (w, w2) = self.weight[s];
        if w2 > 0.0 {
            w * w / w2
        } else {
            0.0
        }
    }

    /// The fewest effective updates of a state where `policy` acts (`None`
    /// where it acts nowhere).
    fn fewest(&self, policy: &Policy) -> Option<f64> {
        policy
            .actions
            .iter()
            .enumerate()
            .filter(|(_, a)| a.acts())
            .map(|(s, _)| self.effective(s))
            .reduce(f64::min)
    }
}

/// Learns a Laplace-only library from episodes sampled on the MDP `doc`.
///
/// # Errors
/// An invalid MDP, an unusable policy set, or out-of-range options.
pub fn learn_from_mdp(doc: &Value, name: &str, opts: &LearnOptions) -> Result<Library, LearnError> {
    check_options(opts)?;
    let mdp = Mdp::from_json(doc).map_err(LearnError::Mdp)?;
    let spec = match &opts.policies {
        Some(s) => s.clone(),
        None => default_spec(&mdp).map_err(LearnError::Mdp)?,
    };
    let policies = policy_set(&mdp, &spec)?;
    let gammas = default_gammas(opts.gammas, opts.horizon);
    let n = mdp.n_states();
    let mut rng = SplitMix64::new(opts.seed);
    let mut values = Vec::with_capacity(policies.len() * n * gammas.len());
    let mut fewest: Option<f64> = None;
    for policy in &policies {
        let starts: Vec<usize> = (0..n).filter(|&s| policy.actions[s].acts()).collect();
        let mut learner = Learner::new(&gammas, n);
        if !starts.is_empty() {
            for _ in 0..opts.episodes {
                let mut s = starts[(rng.next_f64() * starts.len() as f64) as usize % starts.len()];
                for _ in 0..opts.max_steps {
                    let Some(t) = step(&mdp, policy, s, &mut rng) else {
                        break;
                    };
                    learner.update(t, 1.0);
                    if t.done {
                        break;
                    }
                    s = t.s2;
                }
            }
        }
        if let Some(f) = learner.fewest(policy) {
            fewest = Some(fewest.map_or(f, |g: f64| g.min(f)));
        }
        values.extend_from_slice(&learner.td.v);
    }
    finish(doc, name, &mdp, policies, gammas, values, fewest, opts)
}

/// One parsed line of a log.
struct Logged {
    /// Its line number, from 1.
    line: usize,
    s: usize,
    a: usize,
    r: f64,
    s2: usize,
    done: bool,
    /// The behaviour policy's probability of `a`, where the line gives it.
    prob: Option<f64>,
}

/// The fields of a logged line.
const LINE_FIELDS: [&str; 6] = ["s", "a", "r", "s2", "done", "prob"];

/// The index of each state label and of each action name of an MDP.
struct Names<'a> {
    mdp: &'a Mdp,
    states: HashMap<&'a str, usize>,
    actions: HashMap<&'a str, usize>,
}

impl<'a> Names<'a> {
    fn new(mdp: &'a Mdp) -> Self {
        let index = |names: &'a [String]| {
            names
                .iter()
                .enumerate()
                .map(|(i, s)| (s.as_str(), i))
                .collect()
        };
        Names {
            mdp,
            states: index(&mdp.states),
            actions: index(&mdp.actions),
        }
    }
}

/// Parses line `line` (numbered from 1) of a log.
fn parse_line(names: &Names<'_>, line: usize, text: &str) -> Result<Logged, InputError> {
    let mdp = names.mdp;
    let path = format!("line {line}");
    let v: Value = serde_json::from_str(text)
        .map_err(|e| InputError::new(&path, format!("not valid JSON: {e}")))?;
    let obj = v.as_object().ok_or_else(|| {
        InputError::new(
            &path,
            "expected an object {\"s\", \"a\", \"r\", \"s2\", \"done\", \"prob\"?}",
        )
    })?;
    if let Some(key) = obj.keys().find(|k| !LINE_FIELDS.contains(&k.as_str())) {
        return Err(InputError::new(
            format!("{path}.{key}"),
            format!(
                "unknown field {key:?}: expected one of {}",
                LINE_FIELDS.join(", ")
            ),
        ));
    }
    let n = mdp.n_states();
    let state = |key: &str| -> Result<usize, InputError> {
        let value = obj.get(key);
        match value {
            Some(Value::String(s)) => names.states.get(s.as_str()).copied(),
            Some(Value::Number(x)) => x
                .as_u64()
                .and_then(|x| usize::try_from(x).ok())
                .filter(|&x| x < n),
            _ => None,
        }
        .ok_or_else(|| {
            let got = value.map_or_else(|| "nothing".to_string(), Value::to_string);
            InputError::new(
                format!("{path}.{key}"),
                format!(
                    "must be a state label or an index 0..{}, got {got}",
                    n.saturating_sub(1)
                ),
            )
        })
    };
    let s = state("s")?;
    let n_actions = mdp.actions.len();
    let a = match obj.get("a") {
        Some(Value::String(name)) => names.actions.get(name.as_str()).copied(),
        Some(Value::Number(x)) => x
            .as_u64()
            .and_then(|x| usize::try_from(x).ok())
            .filter(|&x| x < n_actions),
        _ => None,
    }
    .ok_or_else(|| {
        let got = obj
            .get("a")
            .map_or_else(|| "nothing".to_string(), Value::to_string);
        InputError::new(
            format!("{path}.a"),
            format!(
                "unknown action {got}: expected one of {} or an index 0..{}",
                mdp.actions.join(", "),
                n_actions.saturating_sub(1)
            ),
        )
    })?;
    let r = obj
        .get("r")
        .and_then(Value::as_f64)
        .filter(|r| r.is_finite())
        .ok_or_else(|| InputError::new(format!("{path}.r"), "must be a finite number"))?;
    let s2 = state("s2")?;
    let done = obj
        .get("done")
        .and_then(Value::as_bool)
        .ok_or_else(|| InputError::new(format!("{path}.done"), "must be true or false"))?;
    let prob = match obj.get("prob") {
        None => None,
        Some(p) => Some(p.as_f64().filter(|&p| p > 0.0 && p <= 1.0).ok_or_else(|| {
            InputError::new(
                format!("{path}.prob"),
                format!("must be the behaviour policy's probability of a, in (0, 1], got {p}"),
            )
        })?),
    };
    Ok(Logged {
        line,
        s,
        a,
        r,
        s2,
        done,
        prob,
    })
}

/// What `action` takes, in words: `"go"`, `"go" (0.5) or "risk" (0.5)`,
/// `no action`.
fn describe(action: &Action, names: &[String]) -> String {
    let name = |a: usize| {
        names
            .get(a)
            .map_or_else(|| a.to_string(), |n| format!("{n:?}"))
    };
    match action {
        Action::None => "no action".to_string(),
        Action::Det(a) => name(*a),
        Action::Stochastic(dist) => dist
            .iter()
            .map(|&(a, p)| format!("{} ({p})", name(a)))
            .collect::<Vec<_>>()
            .join(" or "),
    }
}

/// Learns the values of one policy (by name) from a log of transitions, one
/// JSON object `{"s","a","r","s2","done","prob"?}` a line (blank lines are
/// skipped), on the states of the MDP `doc`; the other policies of the
/// library keep zero values.
///
/// Without `prob`, every line must be a transition of the policy (an action
/// it takes at `s`: its own if deterministic, one of positive probability
/// if stochastic); a log with any other is refused, with how many and the
/// first. With `prob` (the behaviour policy's probability of `a`, in
/// (0, 1]) on every line, it learns off-policy: each update is weighted by
/// ρ = π(a|s)/prob, and transitions the policy would not take (ρ = 0) teach
/// nothing.
///
/// # Errors
/// [`LearnError::Mdp`]: an invalid MDP, or no policy set for it;
/// [`LearnError::Option`]: an unknown policy (the error lists those there
/// are), or out-of-range options; [`LearnError::Log`]: a bad line (its
/// number and what is wrong), `prob` on some lines only, or, without
/// `prob`, transitions that are not the policy's.
pub fn learn_from_transitions(
    doc: &Value,
    name: &str,
    opts: &LearnOptions,
    policy: &str,
    lines: &str,
) -> Result<Library, LearnError> {
    check_options(opts)?;
    let mdp = Mdp::from_json(doc).map_err(LearnError::Mdp)?;
    let spec = match &opts.policies {
        Some(s) => s.clone(),
        None => default_spec(&mdp).map_err(|_| {
            LearnError::Mdp(InputError::new(
                "",
                format!(
                    "the file has no policies for --policy {policy:?} to name: add a \"policies\" field, or make a set with --policies (optimal:0.9 makes optimal@0.9)"
                ),
            ))
        })?,
    };
    let policies = policy_set(&mdp, &spec)?;
    let target = policies
        .iter()
        .position(|p| p.name == policy)
        .ok_or_else(|| {
            let names: Vec<&str> = policies.iter().map(|p| p.name.as_str()).collect();
            LearnError::Option(InputError::new(
                "--policy",
                format!(
                    "unknown policy {policy:?}: expected one of {}",
                    names.join(", ")
                ),
            ))
        })?;
    let pi = &policies[target];

    let names = Names::new(&mdp);
    let mut log = Vec::new();
    for (i, text) in lines.lines().enumerate() {
        if !text.trim().is_empty() {
            log.push(parse_line(&names, i + 1, text).map_err(LearnError::Log)?);
        }
    }
    let off_policy = log.iter().any(|t| t.prob.is_some());
    if let (Some(has), Some(lacks)) = (
        log.iter().find(|t| t.prob.is_some()),
        log.iter().find(|t| t.prob.is_none()),
    ) {
        return Err(LearnError::Log(InputError::new(
            format!("line {}", lacks.line),
            format!(
                "has no \"prob\", but line {} has one: give every line the behaviour policy's probability of its action, or none (to learn on-policy)",
                has.line
            ),
        )));
    }
    let ratio = |t: &Logged| pi.actions[t.s].probability(t.a);
    if !off_policy {
        let mismatched = log.iter().filter(|t| ratio(t) == 0.0).count();
        if let Some(first) = log.iter().find(|t| ratio(t) == 0.0) {
            return Err(LearnError::Log(InputError::new(
                "",
                format!(
                    "{mismatched} of {} lines {} of policy {policy:?}: the first, line {}, takes {:?} at state {:?}, where the policy takes {}; give every line \"prob\", the behaviour policy's probability of its action, to learn off-policy",
                    log.len(),
                    if mismatched == 1 { "is not a transition" } else { "are not transitions" },
                    first.line,
                    mdp.actions[first.a],
                    mdp.states[first.s],
                    describe(&pi.actions[first.s], &mdp.actions),
                ),
            )));
        }
    }

    let gammas = default_gammas(opts.gammas, opts.horizon);
    let n = mdp.n_states();
    let mut learner = Learner::new(&gammas, n);
    for t in &log {
        let rho = match t.prob {
            Some(b) => ratio(t) / b,
            None => 1.0,
        };
        let transition = Transition {
            s: t.s,
            r: t.r,
            s2: t.s2,
            done: t.done || mdp.terminal[t.s2],
        };
        learner.update(transition, rho);
    }
    let fewest = learner.fewest(pi);
    let m = gammas.len();
    let mut values = vec![0.0; policies.len() * n * m];
    values[target * n * m..(target + 1) * n * m].copy_from_slice(&learner.td.v);
    finish(doc, name, &mdp, policies, gammas, values, fewest, opts)
}

/// The options that do not depend on the MDP.
fn check_options(opts: &LearnOptions) -> Result<(), LearnError> {
    if opts.horizon == 0 || opts.horizon > MAX_HORIZON {
        return Err(LearnError::Option(InputError::new(
            "--horizon",
            format!("must be in 1..={MAX_HORIZON}, got {}", opts.horizon),
        )));
    }
    if !(MIN_GRID..=MAX_GRID).contains(&opts.gammas) {
        return Err(LearnError::Option(InputError::new(
            "--gammas",
            format!(
                "a learnt library is Laplace-only: it needs {MIN_GRID} to {MAX_GRID} discount factors, got {}",
                opts.gammas
            ),
        )));
    }
    Ok(())
}

/// The policies `spec` makes of `mdp`, at least one.
fn policy_set(mdp: &Mdp, spec: &PolicySpec) -> Result<Vec<Policy>, LearnError> {
    let policies = make_policies(mdp, spec).map_err(LearnError::Mdp)?;
    if policies.is_empty() {
        return Err(LearnError::Mdp(InputError::new(
            "--policies",
            "the policy set is empty",
        )));
    }
    Ok(policies)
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
    fewest: Option<f64>,
    opts: &LearnOptions,
) -> Result<Library, LearnError> {
    let name = if mdp.name.is_empty() { name } else { &mdp.name };
    // An effective count is 0 (nothing learnt) or at least 1.
    let precision = match fewest {
        Some(f) if f >= 1.0 => stated_precision(f),
        _ => MAX_PRECISION,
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
    })
    .map_err(LearnError::Mdp)?;
    // Estimates this coarse answer few orders: default to one the library answers.
    let k = PostK::saturating(LEARNT_DEFAULT_K.min(lib.max_k()));
    lib.with_default_k(Order::Post(k)).map_err(LearnError::Mdp)
}

/// Default k of a learnt library (lowered to its max_k where that is smaller).
pub const LEARNT_DEFAULT_K: u32 = 3;
