//! Making the policies a [`PolicySpec`] names for an MDP (reference §4):
//! value iteration for `goals` and `optimal:γ,…`, the file's own for
//! `explicit`.

use super::mdp::{Mdp, Outcome};
use super::parallel::parallel_map;
use super::policy::{Action, Policy, PolicySpec};
use super::{argmax_with_ties, InputError};

/// Discount factor of the goal policies' value iteration (§4).
pub const GOAL_GAMMA: f64 = 0.99;

/// Value iteration stops once the largest change of a sweep is below this
/// (for `optimal`, below `max(VI_TOLERANCE, 4·ε·max|V|)`).
pub const VI_TOLERANCE: f64 = 1e-12;

/// Most sweeps of the goal policies' value iteration (it needs about
/// `ln(1e-12)/ln(0.99) ≈ 2750`).
const GOAL_MAX_SWEEPS: usize = 1_000_000;

/// Most sweeps of the `optimal` value iteration for one γ:
/// `min(OPTIMAL_MAX_SWEEPS, 100/(1 − γ) + 1000)`.
const OPTIMAL_MAX_SWEEPS: usize = 10_000_000;

/// Which policies `spec` names, made for `mdp`, in order.
///
/// - [`PolicySpec::Goals`] (gridworlds only): one policy per reward key, in
///   sorted key order, named by the key: the greedy policy of value iteration
///   (Jacobi sweeps from V = 0 until the largest change is below 1e-12) for
///   "reward 1 on entering a cell with that key, 0 elsewhere, every reward
///   cell terminal, γ = 0.99" on the gridworld's dynamics (slip included).
///   Where every action has value 0 (the key cannot be reached) the policy
///   takes no action.
/// - [`PolicySpec::Optimal`]: for each γ, the greedy policy of value iteration
///   on the MDP's own rewards (a `done` outcome pays its reward and ends the
///   episode), to a largest change below `max(1e-12, 4·ε·max|V|)`, with an
///   action at every non-terminal state.
/// - [`PolicySpec::Explicit`]: the file's `policies`.
///
/// Greedy actions follow the tie rule of §4 ([`argmax_with_ties`]).
///
/// # Errors
/// `goals` on a general MDP or a gridworld without reward cells, `explicit`
/// on an MDP file without policies.
pub fn make_policies(mdp: &Mdp, spec: &PolicySpec) -> Result<Vec<Policy>, InputError> {
    match spec {
        PolicySpec::Goals => {
            let Some(grid) = &mdp.grid else {
                return Err(InputError::new(
                    "--policies",
                    "goals needs a gridworld: use optimal:γ,… or explicit for a general MDP",
                ));
            };
            if grid.rewards.is_empty() {
                return Err(InputError::new(
                    "--policies",
                    "goals needs reward cells: the gridworld has none",
                ));
            }
            let keys: Vec<char> = grid.rewards.iter().map(|&(k, _)| k).collect();
            Ok(parallel_map(&keys, |&key| {
                let model = QModel::build(mdp, GOAL_GAMMA, |o| {
                    let into = grid.cell_key.get(o.next).copied().flatten();
                    (f64::from(u8::from(into == Some(key))), into.is_none())
                });
                let v = model.iterate(GOAL_MAX_SWEEPS, |_| VI_TOLERANCE);
                Policy {
                    name: key.to_string(),
                    actions: model.greedy(&v, true),
                }
            }))
        }
        PolicySpec::Optimal(list) => Ok(parallel_map(list, |(name, gamma)| {
            let model = QModel::build(mdp, *gamma, |o| (o.reward, !o.done));
            let cap = optimal_cap(*gamma);
            let v = model.iterate(cap, |max_abs| {
                VI_TOLERANCE.max(4.0 * f64::EPSILON * max_abs)
            });
            Policy {
                name: name.clone(),
                actions: model.greedy(&v, false),
            }
        })),
        PolicySpec::Explicit => {
            if mdp.policies.is_empty() {
                return Err(InputError::new(
                    "--policies",
                    "the MDP file has no policies: pass --policies goals (gridworlds) or optimal:γ,…",
                ));
            }
            Ok(mdp.policies.clone())
        }
    }
}

/// The policies `fechner build` makes when `--policies` is not given: the
/// file's own `policies` where it has them, else `goals` for a gridworld.
///
/// # Errors
/// A general MDP without `policies`.
pub fn default_spec(mdp: &Mdp) -> Result<PolicySpec, InputError> {
    if !mdp.policies.is_empty() {
        Ok(PolicySpec::Explicit)
    } else if mdp.grid.is_some() {
        Ok(PolicySpec::Goals)
    } else {
        Err(InputError::new(
            "--policies",
            "a general MDP without policies needs --policies (optimal:γ,… or explicit with a policies field)",
        ))
    }
}

fn optimal_cap(gamma: f64) -> usize {
    let by_gamma = 100.0 / (1.0 - gamma) + 1000.0;
    if by_gamma.is_finite() && by_gamma > 0.0 && by_gamma < OPTIMAL_MAX_SWEEPS as f64 {
        by_gamma.ceil() as usize
    } else {
        OPTIMAL_MAX_SWEEPS
    }
}

/// The Bellman backups of one MDP for one reward and one γ:
/// `Q(s, a) = c(s, a) + Σ coef · V(next)`, with `c = Σ p·r` and
/// `coef = γ·p` for the outcomes that continue.
struct QModel {
    /// For each state, its range of (state, action) rows; `n + 1` entries.
    state_ptr: Vec<usize>,
    /// The action of each row.
    row_action: Vec<usize>,
    /// The expected immediate reward of each row.
    row_const: Vec<f64>,
    /// For each row, its range of continuation terms; `rows + 1` entries.
    row_ptr: Vec<usize>,
    next: Vec<usize>,
    coef: Vec<f64>,
}

impl QModel {
    /// `reward_cont(o)` gives the outcome's reward and whether it continues.
    fn build(mdp: &Mdp, gamma: f64, reward_cont: impl Fn(&Outcome) -> (f64, bool)) -> QModel {
        let n = mdp.n_states();
        let mut m = QModel {
            state_ptr: Vec::with_capacity(n + 1),
            row_action: Vec::new(),
            row_const: Vec::new(),
            row_ptr: vec![0],
            next: Vec::new(),
            coef: Vec::new(),
        };
        m.state_ptr.push(0);
        for (s, per_action) in mdp.transitions.iter().enumerate().take(n) {
            if !mdp.terminal.get(s).copied().unwrap_or(true) {
                for (a, outcomes) in per_action.iter().enumerate() {
                    let Some(outcomes) = outcomes else { continue };
                    let mut c = 0.0;
                    for o in outcomes {
                        let (r, cont) = reward_cont(o);
                        c += o.prob * r;
                        if cont && o.next < n {
                            m.next.push(o.next);
                            m.coef.push(gamma * o.prob);
                        }
                    }
                    m.row_action.push(a);
                    m.row_const.push(c);
                    m.row_ptr.push(m.next.len());
                }
            }
            m.state_ptr.push(m.row_action.len());
        }
        while m.state_ptr.len() < n + 1 {
            m.state_ptr.push(m.row_action.len());
        }
        m
    }

    fn n(&self) -> usize {
        self.state_ptr.len() - 1
    }

    #[inline]
    fn q(&self, row: usize, v: &[f64]) -> f64 {
        let (lo, hi) = (self.row_ptr[row], self.row_ptr[row + 1]);
        let mut q = self.row_const[row];
        for (&j, &c) in self.next[lo..hi].iter().zip(&self.coef[lo..hi]) {
            q += c * v[j];
        }
        q
    }

    /// Jacobi value iteration from V = 0 until the largest change of a sweep
    /// is below `tol(max|V|)`, or `cap` sweeps.
    fn iterate(&self, cap: usize, tol: impl Fn(f64) -> f64) -> Vec<f64> {
        let n = self.n();
        let mut v = vec![0.0; n];
        let mut w = vec![0.0; n];
        for _ in 0..cap {
            let mut change = 0.0f64;
            let mut max_abs = 0.0f64;
            for s in 0..n {
                let (lo, hi) = (self.state_ptr[s], self.state_ptr[s + 1]);
                let new = if lo == hi {
                    0.0
                } else {
                    (lo..hi)
                        .map(|row| self.q(row, &v))
                        .fold(f64::NEG_INFINITY, f64::max)
                };
                change = change.max((new - v[s]).abs());
                max_abs = max_abs.max(new.abs());
                w[s] = new;
            }
            std::mem::swap(&mut v, &mut w);
            // A NaN change (overflowing values) also ends the iteration.
            if change.is_nan() || change < tol(max_abs) {
                break;
            }
        }
        v
    }

    /// The greedy policy of `v`; with `none_if_zero`, no action where every
    /// action's value is 0 or less.
    fn greedy(&self, v: &[f64], none_if_zero: bool) -> Vec<Action> {
        (0..self.n())
            .map(|s| {
                let (lo, hi) = (self.state_ptr[s], self.state_ptr[s + 1]);
                let qs: Vec<(usize, f64)> = (lo..hi)
                    .map(|row| (self.row_action[row], self.q(row, v)))
                    .collect();
                if none_if_zero && qs.iter().all(|&(_, q)| q <= 0.0) {
                    return Action::None;
                }
                match argmax_with_ties(qs.iter().copied()) {
                    Some(a) => Action::Det(a),
                    None => Action::None,
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn caps() {
        assert_eq!(optimal_cap(0.5), 1200);
        assert_eq!(optimal_cap(0.99), 11_000);
        assert_eq!(optimal_cap(1.0 - 1e-12), OPTIMAL_MAX_SWEEPS);
        assert_eq!(optimal_cap(f64::NAN), OPTIMAL_MAX_SWEEPS);
    }

    #[test]
    fn goal_values_are_powers_of_gamma() {
        let mdp = Mdp::from_json(&json!({"gridworld": {"map": ["S..A"], "rewards": {"A": 1}}}))
            .expect("valid");
        let model = QModel::build(&mdp, GOAL_GAMMA, |o| {
            (if o.done { 1.0 } else { 0.0 }, !o.done)
        });
        let v = model.iterate(GOAL_MAX_SWEEPS, |_| VI_TOLERANCE);
        // d steps away: γ^(d − 1), exactly, after d sweeps.
        assert_eq!(v, [0.99 * 0.99, 0.99, 1.0, 0.0]);
        let greedy = model.greedy(&v, true);
        assert_eq!(
            greedy[..3],
            [Action::Det(3), Action::Det(3), Action::Det(3)]
        );
    }

    #[test]
    fn optimal_depends_on_gamma() {
        // "now" pays 1 at once; "later" pays 3 two steps on.
        let mdp = Mdp::from_json(&json!({
            "actions": ["now", "later"],
            "transitions": {
                "s": {"now": [[1.0, "end", 1.0, true]], "later": [[1.0, "m", 0.0, false]]},
                "m": {"now": [[1.0, "n", 0.0, false]]},
                "n": {"now": [[1.0, "end", 3.0, true]]},
                "end": {}
            }
        }))
        .expect("valid");
        let spec = PolicySpec::parse("optimal:0.5,0.9").expect("spec");
        let p = make_policies(&mdp, &spec).expect("optimal");
        assert_eq!(p[0].actions[0], Action::Det(0));
        assert_eq!(p[1].actions[0], Action::Det(1));
        assert_eq!(p[1].name, "optimal@0.9");
    }
}
