//! MDP file to policy library: what `fechner build` runs.
//!
//! Data flows one way: MDP document → [`Mdp`] → policies → exact timelines and
//! Laplace samples ([`evaluate`]) → [`Library`].

use crate::library::{Library, Numbers, Parts, DEFAULT_K, MAX_HORIZON};
use crate::maths::discount::Order;
use crate::maths::evaluate::{default_gammas, evaluate, stack, PolicyEvaluation};
use crate::maths::mdp::Mdp;
use crate::maths::parallel::parallel_map;
use crate::maths::planning::{default_spec, make_policies};
use crate::maths::policy::{Policy, PolicySpec};
use crate::maths::InputError;
use serde_json::Value;
use std::sync::atomic::{AtomicUsize, Ordering};

/// Default number of discount factors (`--gammas`).
pub const DEFAULT_GAMMAS: usize = 64;
/// Default timeline horizon H (`--horizon`).
pub const DEFAULT_HORIZON: usize = 256;
/// Most discount factors a build may use.
pub const MAX_GAMMAS: usize = 512;

/// How to build a library.
#[derive(Debug, Clone, PartialEq)]
pub struct BuildOptions {
    /// Which policies; `None` takes the MDP's default (goals for a gridworld,
    /// the file's own policies otherwise).
    pub policies: Option<PolicySpec>,
    /// Number of discount factors, σ = −ln γ log-spaced over [1/(4H), 4].
    pub gammas: usize,
    /// Timeline horizon H.
    pub horizon: usize,
    /// The library's default k.
    pub k: Order,
    /// Whether to store exact timelines (`false`: a Laplace-only library).
    pub timelines: bool,
}

impl Default for BuildOptions {
    fn default() -> Self {
        BuildOptions {
            policies: None,
            gammas: DEFAULT_GAMMAS,
            horizon: DEFAULT_HORIZON,
            k: DEFAULT_K,
            timelines: true,
        }
    }
}

/// Builds a library from an MDP document. `progress(done, total)` is called
/// after each policy is evaluated. `name` is used where the MDP has none.
///
/// # Errors
/// An invalid MDP, an unusable policy set, or out-of-range options.
pub fn build(
    doc: &Value,
    name: &str,
    opts: &BuildOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Library, InputError> {
    if opts.gammas == 0 || opts.gammas > MAX_GAMMAS {
        return Err(InputError::new(
            "--gammas",
            format!("must be in 1..={MAX_GAMMAS}, got {}", opts.gammas),
        ));
    }
    if opts.horizon == 0 || opts.horizon > MAX_HORIZON {
        return Err(InputError::new(
            "--horizon",
            format!("must be in 1..={MAX_HORIZON}, got {}", opts.horizon),
        ));
    }
    if !opts.timelines && opts.k == Order::Exact {
        return Err(InputError::new(
            "--k",
            "\"exact\" needs exact timelines: drop --no-timelines or give an integer k",
        ));
    }
    let (mdp, policies) = model_and_policies(doc, opts.policies.as_ref())?;
    let gammas = default_gammas(opts.gammas, opts.horizon);
    let evaluations = evaluate_all(&mdp, &policies, &gammas, opts, progress);

    let h = opts.horizon;
    let (values, timelines) = stack(evaluations, opts.timelines);
    let name = if mdp.name.is_empty() {
        name.to_string()
    } else {
        mdp.name.clone()
    };
    let description = doc
        .get("description")
        .and_then(Value::as_str)
        .unwrap_or_default()
        .to_string();
    Library::from_parts(Parts {
        name,
        description,
        states: mdp.states.clone(),
        actions: mdp.actions.clone(),
        policies,
        gammas,
        values: Numbers::F64(values),
        timelines: timelines.map(Numbers::F64),
        model: Some(doc.clone()),
        default_k: opts.k,
        horizon: h,
        precision: None,
    })
}

/// The validated MDP of `doc` and the policies `spec` names (the MDP's
/// default set where `None`): the start of every build.
///
/// # Errors
/// An invalid MDP, or a policy set it cannot give.
pub fn model_and_policies(
    doc: &Value,
    spec: Option<&PolicySpec>,
) -> Result<(Mdp, Vec<Policy>), InputError> {
    let mdp = Mdp::from_json(doc)?;
    let spec = match spec {
        Some(s) => s.clone(),
        None => default_spec(&mdp)?,
    };
    let policies = make_policies(&mdp, &spec)?;
    if policies.is_empty() {
        return Err(InputError::new("--policies", "the policy set is empty"));
    }
    Ok((mdp, policies))
}

/// Evaluates every policy on the machine's cores, reporting each as it is done.
fn evaluate_all(
    mdp: &Mdp,
    policies: &[Policy],
    gammas: &[f64],
    opts: &BuildOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Vec<PolicyEvaluation> {
    let done = AtomicUsize::new(0);
    parallel_map(policies, |policy| {
        let e = evaluate(mdp, policy, gammas, opts.horizon, opts.timelines);
        progress(done.fetch_add(1, Ordering::Relaxed) + 1, policies.len());
        e
    })
}
