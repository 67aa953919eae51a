//! How well a library learns while serving, measured: a library built from
//! one MDP (the simulator) is fed transitions drawn from another (the real
//! world, on the same state labels or a subset of them), and at each point
//! of the curve its decisions are scored by their exact value under the
//! real MDP. The README's learning curves and `tests/it/learning.rs` use it.
//!
//! A (state, spec) pair is *within* when the policy the learnt library
//! chooses there has an exact value (under the real MDP, at the same order
//! k) within `tolerance · M` of the best of the learnt library's policies
//! there (the decision is right for the library it is); *strictly within*
//! when it is within `tolerance · M` of the best of those and of the
//! policies of the library built from the real MDP (the policies re-derived
//! on the estimate are as good as those derived on the truth, too).
//! M is that of `fechner fidelity`: the largest `Σ_{τ≤H} |g(τ)|` of the
//! library built from the real MDP. Transitions draw the state uniformly
//! among the real MDP's non-terminal states and the action uniformly among
//! those available there (seeded).

use super::build::{build, BuildOptions};
use crate::decision::{decide, AtState};
use crate::learning::estimate::{Base, Settings};
use crate::learning::transition::Transition;
use crate::library::Library;
use crate::maths::discount::{Discount, Order, PostK};
use crate::maths::evaluate::evaluate;
use crate::maths::mdp::Mdp;
use crate::maths::policy::{Action, Policy};
use crate::maths::rng::SplitMix64;
use crate::maths::weights::weights;
use crate::maths::InputError;
use serde_json::Value;
use std::sync::Arc;

/// One point of a learning curve.
#[derive(Debug, Clone, PartialEq)]
pub struct CurvePoint {
    /// Transitions fed, as a multiple of |S|·|A| (the library's).
    pub multiple: f64,
    /// Transitions fed.
    pub transitions: usize,
    /// Fraction of (state, spec) pairs within, at k = exact.
    pub within_exact: f64,
    /// Fraction within at k = 30.
    pub within_30: f64,
    /// Fractions strictly within, at k = exact and k = 30.
    pub strict: (f64, f64),
    /// The largest shortfall from the best of the learnt policies, / M, at
    /// k = exact and k = 30.
    pub worst: (f64, f64),
}

/// The pieces a curve needs.
#[derive(Debug, Clone)]
pub struct CurveSetup {
    /// The specs decisions are scored on (those of `fechner fidelity`).
    pub specs: Vec<Discount>,
    /// Within this fraction of M counts as right.
    pub tolerance: f64,
    /// How estimates are made.
    pub settings: Settings,
    /// The seed of the transitions.
    pub seed: u64,
}

impl Default for CurveSetup {
    fn default() -> Self {
        CurveSetup {
            specs: super::fidelity::default_specs(),
            tolerance: 0.01,
            settings: Settings::default(),
            seed: 0,
        }
    }
}

/// The learning curve of the library of `shipped` (an MDP document, built
/// with `fechner build`'s defaults) served where `real` holds, at each
/// multiple of |S|·|A| transitions.
///
/// # Errors
/// Either MDP is invalid, or their labels or actions do not fit.
pub fn learning_curve(
    shipped: &Value,
    real: &Value,
    multiples: &[f64],
    setup: &CurveSetup,
) -> Result<Vec<CurvePoint>, InputError> {
    let opts = BuildOptions::default();
    let lib = build(shipped, "shipped", &opts, &|_, _| {})?;
    let oracle = build(real, "real", &opts, &|_, _| {})?;
    let real_mdp = Mdp::from_json(real)?;
    if real_mdp.actions != lib.actions() {
        return Err(InputError::new("", "the two MDPs have different actions"));
    }
    // Real state t is library state to_lib[t].
    let to_lib: Vec<usize> = real_mdp
        .states
        .iter()
        .map(|l| {
            lib.state_by_label(l).ok_or_else(|| {
                InputError::new("", format!("real state {l:?} is not a library state"))
            })
        })
        .collect::<Result<_, _>>()?;
    let base = Base::new(Arc::new(lib.clone()), setup.settings)?;
    let mut estimate = base.fresh();
    let (n_lib, n_actions) = (lib.n_states(), lib.actions().len());
    let starts: Vec<usize> = (0..real_mdp.n_states())
        .filter(|&t| !real_mdp.terminal[t])
        .collect();
    if starts.is_empty() {
        return Err(InputError::new(
            "",
            "the real MDP has no non-terminal state",
        ));
    }
    let mut rng = SplitMix64::new(setup.seed);
    let mass = oracle_mass(&oracle);
    let h = lib.horizon();
    let orders = [Order::Exact, Order::Post(PostK::saturating(30))];
    let true_weights: Vec<Vec<Vec<f64>>> = orders
        .iter()
        .map(|&k| setup.specs.iter().map(|d| weights(d, k, h)).collect())
        .collect();
    let mut fed = 0usize;
    let mut out = Vec::with_capacity(multiples.len());
    for &multiple in multiples {
        let target = (multiple * (n_lib * n_actions) as f64).round() as usize;
        while fed < target {
            let t = starts[(rng.next_f64() * starts.len() as f64) as usize % starts.len()];
            let offered: Vec<usize> = (0..n_actions)
                .filter(|&a| real_mdp.transitions[t][a].is_some())
                .collect();
            let a = offered[(rng.next_f64() * offered.len() as f64) as usize % offered.len()];
            let Some((_, o)) = real_mdp.sample_step(t, &Action::Det(a), &mut rng) else {
                continue;
            };
            let tr = Transition {
                s: to_lib[t] as u32,
                a: a as u32,
                r: o.reward,
                s2: to_lib[o.next] as u32,
                done: o.done,
                prob: None,
            };
            base.apply(&mut estimate, &tr);
            fed += 1;
        }
        let learnt = base.publish(&estimate)?;
        // The learnt policies on the real MDP.
        let mapped: Vec<Policy> = learnt
            .policies()
            .iter()
            .map(|p| Policy {
                name: p.name.clone(),
                actions: to_lib.iter().map(|&s| p.actions[s].clone()).collect(),
            })
            .collect();
        let real_timelines: Vec<Vec<f64>> = mapped
            .iter()
            .map(|p| {
                evaluate(&real_mdp, p, lib.gammas(), h, true)
                    .timelines
                    .unwrap_or_default()
            })
            .collect();
        let mut within = [0usize; 2];
        let mut strict = [0usize; 2];
        let mut worst = [0.0f64; 2];
        let mut pairs = 0usize;
        for (ki, &k) in orders.iter().enumerate() {
            for (si, spec) in setup.specs.iter().enumerate() {
                let w_lib = learnt.weights(spec, k)?;
                let w_true = &true_weights[ki][si];
                for &t in &starts {
                    let s = to_lib[t];
                    let at = AtState::new(&learnt, s);
                    let Some(chosen) = decide(&at, k, &w_lib, None).chosen else {
                        continue;
                    };
                    let value = |g: &[f64]| -> f64 {
                        g.iter().zip(w_true).map(|(a, b)| a * b).sum::<f64>()
                    };
                    let learnt_value = |p: usize| value(&real_timelines[p][t * h..(t + 1) * h]);
                    let mut best = f64::NEG_INFINITY;
                    for (p, policy) in mapped.iter().enumerate() {
                        if policy.actions[t].acts() {
                            best = best.max(learnt_value(p));
                        }
                    }
                    let mut best_all = best;
                    for (p, policy) in oracle.policies().iter().enumerate() {
                        if policy.actions[t].acts() {
                            best_all = best_all.max(oracle.value(t, p, w_true));
                        }
                    }
                    let got = learnt_value(chosen);
                    if (best_all - got) / mass <= setup.tolerance {
                        strict[ki] += 1;
                    }
                    let short = (best - got) / mass;
                    worst[ki] = worst[ki].max(short);
                    if short <= setup.tolerance {
                        within[ki] += 1;
                    }
                    if ki == 0 {
                        pairs += 1;
                    }
                }
            }
        }
        let frac = |x: usize| {
            if pairs == 0 {
                1.0
            } else {
                x as f64 / pairs as f64
            }
        };
        out.push(CurvePoint {
            multiple,
            transitions: fed,
            within_exact: frac(within[0]),
            within_30: frac(within[1]),
            strict: (frac(strict[0]), frac(strict[1])),
            worst: (worst[0], worst[1]),
        });
    }
    Ok(out)
}

/// M of an exact library: the largest `Σ_τ |g(τ)|` over states and policies.
fn oracle_mass(lib: &Library) -> f64 {
    let (n, p) = (lib.n_states(), lib.policies().len());
    let m = (0..p)
        .flat_map(|pi| (0..n).map(move |s| (s, pi)))
        .filter_map(|(s, pi)| lib.exact_timeline(s, pi))
        .map(|g| g.to_vec().iter().map(|x| x.abs()).sum::<f64>())
        .fold(0.0f64, f64::max);
    if m > 0.0 {
        m
    } else {
        1.0
    }
}
