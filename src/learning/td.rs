//! TD(0) over a whole γ grid at once, for every policy of a library: the
//! estimator of Laplace-only libraries online and of `fechner learn`.
//!
//! A transition `(s, a, r, s', done)` updates each policy π that takes `a`
//! at `s` (off-policy: the others learn nothing from it), every γ_j at once:
//!
//! ```text
//! V_j(s) ← V_j(s) + min(1, α·ρ) · (r + γ_j·[continues]·V_j(s') − V_j(s)),
//! α = (n₀ + n)^{−0.7},   ρ = π(a|s) / prob
//! ```
//!
//! with n the updates of (π, s) so far (this one included), n₀ the prior
//! weight of the values it started from (0 for `fechner learn`, which
//! starts from zero), ρ = 1 for a deterministic π (and for a stochastic one
//! when the transition carries no `prob`: it is then taken as drawn from π),
//! and `continues` false when the transition ends the episode or π takes no
//! action at s'. The stated precision of the values is
//! [`stated_precision`] of the fewest updates of a state π acts in.

use super::transition::{policy_prob, Transition};
use crate::maths::policy::Policy;

/// Exponent of the step size `α = (n₀ + n)^{−STEP_EXPONENT}`.
pub const STEP_EXPONENT: f64 = 0.7;
/// Stated precision is kept within `[MIN_PRECISION, MAX_PRECISION]`.
pub const MIN_PRECISION: f64 = 1e-9;
/// The coarsest stated precision (few or no updates).
pub const MAX_PRECISION: f64 = 0.5;

/// The precision a library of TD estimates states: `1/√n` for `n` the
/// fewest updates (prior weight included) of a state a policy acts in,
/// within [`MIN_PRECISION`], [`MAX_PRECISION`] (`MAX_PRECISION` for none).
pub fn stated_precision(fewest: f64) -> f64 {
    if fewest.is_finite() && fewest > 0.0 {
        (1.0 / fewest.sqrt()).clamp(MIN_PRECISION, MAX_PRECISION)
    } else {
        MAX_PRECISION
    }
}

/// The TD(0) estimate of one policy over a γ grid: `v[s · m + j]` and the
/// updates per state.
#[derive(Debug, Clone, PartialEq)]
pub struct TdGrid {
    /// `V_γj(s)` at `v[s · m + j]`.
    pub v: Vec<f64>,
    /// Updates of each state.
    pub visits: Vec<u64>,
}

impl TdGrid {
    /// Zero values for `n` states and `m` factors.
    pub fn zeros(n: usize, m: usize) -> TdGrid {
        TdGrid {
            v: vec![0.0; n * m],
            visits: vec![0; n],
        }
    }

    /// One update of state `s` with reward `r`, next state `s2` (its value
    /// counts only if `continues`), prior weight `n0` and importance weight
    /// `rho`.
    #[allow(clippy::too_many_arguments)]
    pub fn update(
        &mut self,
        gammas: &[f64],
        s: usize,
        r: f64,
        s2: usize,
        continues: bool,
        n0: f64,
        rho: f64,
    ) {
        let m = gammas.len();
        let Some(n) = self.visits.get_mut(s) else {
            return;
        };
        *n += 1;
        let alpha = ((n0 + *n as f64).powf(-STEP_EXPONENT) * rho).min(1.0);
        if s2 * m + m > self.v.len() || s * m + m > self.v.len() {
            return;
        }
        for (j, &g) in gammas.iter().enumerate() {
            let next = if continues { self.v[s2 * m + j] } else { 0.0 };
            let x = &mut self.v[s * m + j];
            *x += alpha * (r + g * next - *x);
        }
    }
}

/// The TD estimate of every policy of a Laplace-only library.
#[derive(Debug, Clone, PartialEq)]
pub struct TdEstimate {
    gammas: Vec<f64>,
    n0: f64,
    /// One grid per policy.
    grids: Vec<TdGrid>,
}

impl TdEstimate {
    /// Starts from `values` (`[policy][state][γ]`, the shipped library's),
    /// which count as `n0` updates of every state.
    pub fn new(gammas: Vec<f64>, values: &[f64], p: usize, n: usize, n0: f64) -> TdEstimate {
        let m = gammas.len();
        let grids = (0..p)
            .map(|i| TdGrid {
                v: values
                    .get(i * n * m..(i + 1) * n * m)
                    .map_or_else(|| vec![0.0; n * m], <[f64]>::to_vec),
                visits: vec![0; n],
            })
            .collect();
        TdEstimate { gammas, n0, grids }
    }

    /// Applies one transition to every policy that takes its action.
    pub fn apply(&mut self, policies: &[Policy], t: &Transition) {
        let (s, a, s2) = (t.s as usize, t.a as usize, t.s2 as usize);
        for (policy, grid) in policies.iter().zip(self.grids.iter_mut()) {
            let Some(here) = policy.actions.get(s) else {
                continue;
            };
            let pi = policy_prob(here, a);
            if pi <= 0.0 {
                continue;
            }
            let rho = match (here, t.prob) {
                (crate::maths::policy::Action::Stochastic(_), Some(b)) if b > 0.0 => pi / b,
                _ => 1.0,
            };
            let continues = !t.done && policy.actions.get(s2).is_some_and(|x| x.acts());
            grid.update(&self.gammas, s, t.r, s2, continues, self.n0, rho);
        }
    }

    /// The values, `[policy][state][γ]` flattened.
    pub fn values(&self) -> Vec<f64> {
        self.grids
            .iter()
            .flat_map(|g| g.v.iter().copied())
            .collect()
    }

    /// The precision the values state: [`stated_precision`] of the fewest
    /// updates (prior weight included) of a state a policy acts in.
    pub fn precision(&self, policies: &[Policy]) -> f64 {
        let fewest = policies
            .iter()
            .zip(&self.grids)
            .flat_map(|(p, g)| {
                p.actions
                    .iter()
                    .zip(&g.visits)
                    .filter(|(a, _)| a.acts())
                    .map(|(_, &n)| n)
            })
            .min();
        match fewest {
            Some(n) => stated_precision(self.n0 + n as f64),
            None => MAX_PRECISION,
        }
    }

    /// The state as bytes (a snapshot).
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&(self.grids.len() as u64).to_le_bytes());
        for g in &self.grids {
            out.extend_from_slice(&(g.visits.len() as u64).to_le_bytes());
            for x in &g.v {
                out.extend_from_slice(&x.to_le_bytes());
            }
            for n in &g.visits {
                out.extend_from_slice(&n.to_le_bytes());
            }
        }
    }

    /// Reads what [`TdEstimate::encode`] wrote, for `p` policies, `n` states.
    pub fn decode(
        r: &mut super::bytes::Reader<'_>,
        gammas: Vec<f64>,
        p: usize,
        n: usize,
        n0: f64,
    ) -> Option<TdEstimate> {
        if usize::try_from(r.u64()?).ok()? != p {
            return None;
        }
        let m = gammas.len();
        let mut grids = Vec::with_capacity(p);
        for _ in 0..p {
            if usize::try_from(r.u64()?).ok()? != n {
                return None;
            }
            let v = r.f64s(n * m)?;
            let visits = r.u64s(n)?;
            grids.push(TdGrid { v, visits });
        }
        Some(TdEstimate { gammas, n0, grids })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::maths::policy::Action;

    #[test]
    fn precision_heuristic() {
        assert_eq!(stated_precision(0.0), MAX_PRECISION);
        assert_eq!(stated_precision(4.0), 0.5);
        assert_eq!(stated_precision(1e4), 0.01);
        assert_eq!(stated_precision(1e30), MIN_PRECISION);
    }

    #[test]
    fn off_policy_updates_only_policies_taking_the_action() {
        let policies = vec![
            Policy {
                name: "left".into(),
                actions: vec![Action::Det(0), Action::None],
            },
            Policy {
                name: "mixed".into(),
                actions: vec![Action::stochastic(vec![(0, 0.25), (1, 0.75)]), Action::None],
            },
        ];
        let mut td = TdEstimate::new(vec![0.5, 0.9], &[0.0; 8], 2, 2, 0.0);
        td.apply(
            &policies,
            &Transition {
                s: 0,
                a: 1,
                r: 1.0,
                s2: 1,
                done: false,
                prob: Some(0.5),
            },
        );
        let v = td.values();
        // "left" does not take action 1; "mixed" does, with ρ = 0.75 / 0.5,
        // and the step min(1, 1 · 1.5) = 1.
        assert_eq!(&v[..4], &[0.0; 4]);
        assert_eq!(&v[4..6], &[1.0, 1.0]);
        assert_eq!(td.precision(&policies), MAX_PRECISION);
    }
}
