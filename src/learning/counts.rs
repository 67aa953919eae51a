//! The count-based estimate of a library's model: for each (state, action)
//! the outcomes seen, as pseudo-counts that start from the shipped model
//! (weight `w` per state and action, spread over its outcomes by their
//! probabilities) and grow by one per transition logged there.
//!
//! With `c(o)` the pseudo-count of outcome `o = (next, done)` of (s, a) and
//! `R(o)` the sum of its rewards (the prior's `w·p·r` included):
//!
//! ```text
//! P̂(o | s, a) = c(o) / Σ_o' c(o'),      r̂(o) = R(o) / c(o)
//! ```
//!
//! the posterior mean of a Dirichlet prior of total weight `w` centred on
//! the model, with each outcome's reward its running mean. Outcomes keep a
//! fixed order (the model's, merged by `(next, done)`, then new ones as
//! first seen), and every sum is taken in log order: the estimate is a pure
//! function of the model, `w` and the transitions, bit for bit.
//!
//! **Gridworlds** share their dynamics across cells: taking action a, the
//! agent makes move m with a probability P(m | a) that is the same in every
//! cell (the slip), and the map says where each move leads. So a gridworld's
//! estimate has two levels. The moves are counted over all cells,
//! `C(a, m)`, starting from the shipped model's P(m | a) with weight w per
//! state (a transition adds 1 to the moves that lead from s to s', shared in
//! proportion to the current P̂(m | a) when several do, and nothing when no
//! move of the shipped map does: a wall the model lacks); and each (s, a)'s
//! own counts are then weighed against that pooled prediction q by Bayesian
//! model averaging: either the cell follows the pooled dynamics (model 1,
//! its counts multinomial with probabilities q), or it has its own (model 2,
//! a Dirichlet of concentration κ·q, plus [`NEW_OUTCOME_WEIGHT`] for each
//! outcome q does not have); with prior odds 1:1, the posterior weight of
//! model 1 is `π = L₁ / (L₁ + L₂)` (the marginal likelihoods of the cell's
//! counts), and
//!
//! ```text
//! P̂(o | s, a) = π · q(o) + (1 − π) · (κ·q(o) + n(o)) / (κ + N)
//! ```
//!
//! Where the map is right (π → 1) every transition of every cell sharpens
//! the estimate of each; where it is wrong (a wall it lacks, π → 0 after a
//! few transitions) the cell's own counts take over.

use super::transition::Transition;
use crate::maths::mdp::{Mdp, Outcome, GRID_ACTIONS};

/// One outcome of one (state, action): where it leads, whether it ends the
/// episode, its pseudo-count and its summed reward.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutcomeCount {
    /// Next state.
    pub next: u32,
    /// Whether the episode ends.
    pub done: bool,
    /// Pseudo-count: the prior's `w·p` plus one per transition seen.
    pub count: f64,
    /// Summed reward: the prior's `w·p·r` plus each transition's reward.
    pub reward_sum: f64,
}

/// Concentration model 2 gives an outcome the pooled prediction does not
/// have (a wall the shipped map lacks makes "stay" such an outcome).
pub const NEW_OUTCOME_WEIGHT: f64 = 0.5;

/// The pooled level of a gridworld's estimate.
#[derive(Debug, Clone, PartialEq)]
struct Pooled {
    /// `moves[a][m]`: pseudo-counts of move m when action a was taken.
    moves: [[f64; 4]; 4],
    /// For each state, where each move leads on the shipped map.
    target: Vec<[u32; 4]>,
    /// For each state, whether it is a reward cell (terminal; entering ends
    /// the episode) and the reward of entering it.
    entering: Vec<(bool, f64)>,
    /// κ: the concentration of a cell's own dynamics (model 2) around the
    /// pooled prediction.
    weight: f64,
}

impl Pooled {
    fn new(model: &Mdp, w: f64, lambda: f64) -> Option<Pooled> {
        let grid = model.grid.as_ref()?;
        if model.actions.len() != 4 || grid.cells.len() != model.n_states() {
            return None;
        }
        let index: std::collections::HashMap<(usize, usize), usize> = grid
            .cells
            .iter()
            .enumerate()
            .map(|(i, &rc)| (rc, i))
            .collect();
        let target = grid
            .cells
            .iter()
            .enumerate()
            .map(|(s, &(r, c))| {
                let mut t = [s as u32; 4];
                for (m, &(_, dr, dc)) in GRID_ACTIONS.iter().enumerate() {
                    let to = r
                        .checked_add_signed(dr)
                        .zip(c.checked_add_signed(dc))
                        .and_then(|rc| index.get(&rc));
                    if let Some(&i) = to {
                        t[m] = i as u32;
                    }
                }
                t
            })
            .collect();
        let reward_of = |k: char| grid.rewards.iter().find(|(x, _)| *x == k).map(|&(_, r)| r);
        let entering = grid
            .cell_key
            .iter()
            .map(|k| match k.and_then(reward_of) {
                Some(r) => (true, r),
                None => (false, grid.step_reward),
            })
            .collect();
        let free = model.terminal.iter().filter(|&&t| !t).count() as f64;
        let mut moves = [[0.0; 4]; 4];
        for (a, row) in moves.iter_mut().enumerate() {
            for (m, x) in row.iter_mut().enumerate() {
                let p = if m == a {
                    1.0 - grid.slip
                } else {
                    grid.slip / 3.0
                };
                *x = w * free * p;
            }
        }
        Some(Pooled {
            moves,
            target,
            entering,
            weight: lambda,
        })
    }

    /// P̂(m | a).
    fn probs(&self, a: usize) -> [f64; 4] {
        let row = self.moves[a];
        let total: f64 = row.iter().sum();
        if total > 0.0 {
            row.map(|x| x / total)
        } else {
            [0.25; 4]
        }
    }

    fn apply(&mut self, t: &Transition) {
        let (s, a) = (t.s as usize, t.a as usize);
        let (Some(target), true) = (self.target.get(s), a < 4) else {
            return;
        };
        let p = self.probs(a);
        let fits: Vec<usize> = (0..4).filter(|&m| target[m] == t.s2).collect();
        let mass: f64 = fits.iter().map(|&m| p[m]).sum();
        for &m in &fits {
            let share = if mass > 0.0 {
                p[m] / mass
            } else {
                1.0 / fits.len() as f64
            };
            self.moves[a][m] += share;
        }
    }

    /// The pooled prediction for (s, a): where each move leads, with
    /// pseudo-count κ·P̂(m | a), merged by destination.
    fn prior(&self, s: usize, a: usize) -> Vec<OutcomeCount> {
        let mut list: Vec<OutcomeCount> = Vec::with_capacity(4);
        let Some(target) = self.target.get(s) else {
            return list;
        };
        let p = self.probs(a.min(3));
        for m in 0..4 {
            let next = target[m];
            let (done, r) = self
                .entering
                .get(next as usize)
                .copied()
                .unwrap_or((false, 0.0));
            let c = self.weight * p[m];
            if c <= 0.0 {
                continue;
            }
            match list.iter_mut().find(|x| x.next == next && x.done == done) {
                Some(x) => {
                    x.count += c;
                    x.reward_sum += c * r;
                }
                None => list.push(OutcomeCount {
                    next,
                    done,
                    count: c,
                    reward_sum: c * r,
                }),
            }
        }
        list
    }
}

/// The estimate of every (state, action) the model offers.
#[derive(Debug, Clone, PartialEq)]
pub struct CountModel {
    n_actions: usize,
    /// The pooled level, for a gridworld with a pooling weight > 0.
    pooled: Option<Pooled>,
    /// `cells[s · A + a]`: `None` where the model does not offer `a` at `s`.
    cells: Vec<Option<Vec<OutcomeCount>>>,
    /// Transitions seen per (state, action).
    seen: Vec<u64>,
}

impl CountModel {
    /// The prior of `model` with weight `w` (> 0) per state and action; for
    /// a gridworld with `lambda` (κ) > 0, the two-level estimate (module doc).
    pub fn new(model: &Mdp, w: f64, lambda: f64) -> CountModel {
        let n_actions = model.actions.len();
        let pooled = if lambda > 0.0 {
            Pooled::new(model, w, lambda)
        } else {
            None
        };
        // With a pooled level, each (s, a) starts from it, not from the model.
        let w = if pooled.is_some() { 0.0 } else { w };
        let mut cells = Vec::with_capacity(model.n_states() * n_actions);
        for per_action in &model.transitions {
            for a in 0..n_actions {
                cells.push(per_action.get(a).and_then(Option::as_ref).map(|outcomes| {
                    let mut list: Vec<OutcomeCount> = Vec::with_capacity(outcomes.len());
                    for o in outcomes {
                        let next = u32::try_from(o.next).unwrap_or(u32::MAX);
                        let c = w * o.prob;
                        if c <= 0.0 {
                            continue;
                        }
                        match list.iter_mut().find(|x| x.next == next && x.done == o.done) {
                            Some(x) => {
                                x.count += c;
                                x.reward_sum += c * o.reward;
                            }
                            None => list.push(OutcomeCount {
                                next,
                                done: o.done,
                                count: c,
                                reward_sum: c * o.reward,
                            }),
                        }
                    }
                    list
                }));
            }
        }
        let seen = vec![0; cells.len()];
        CountModel {
            n_actions,
            pooled,
            cells,
            seen,
        }
    }

    /// Adds one transition. One the model does not offer (checked when the
    /// batch was taken) changes nothing.
    pub fn apply(&mut self, t: &Transition) {
        let i = t.s as usize * self.n_actions + t.a as usize;
        let Some(Some(list)) = self.cells.get_mut(i) else {
            return;
        };
        if let Some(p) = self.pooled.as_mut() {
            p.apply(t);
        }
        match list.iter_mut().find(|x| x.next == t.s2 && x.done == t.done) {
            Some(x) => {
                x.count += 1.0;
                x.reward_sum += t.r;
            }
            None => list.push(OutcomeCount {
                next: t.s2,
                done: t.done,
                count: 1.0,
                reward_sum: t.r,
            }),
        }
        if let Some(n) = self.seen.get_mut(i) {
            *n += 1;
        }
    }

    /// Transitions seen at (s, a).
    pub fn seen(&self, s: usize, a: usize) -> u64 {
        self.seen.get(s * self.n_actions + a).copied().unwrap_or(0)
    }

    /// The estimate as an MDP: `model` (the shipped one: states, actions,
    /// terminal states and grid layout) with each offered (s, a)'s outcomes
    /// replaced by the estimate's.
    pub fn to_mdp(&self, model: &Mdp) -> Mdp {
        let mut mdp = model.clone();
        for (s, per_action) in mdp.transitions.iter_mut().enumerate() {
            for (a, slot) in per_action.iter_mut().enumerate() {
                let Some(Some(own)) = self.cells.get(s * self.n_actions + a) else {
                    continue;
                };
                let merged;
                let list: &[OutcomeCount] = match &self.pooled {
                    None => own,
                    Some(p) => {
                        merged = averaged(p.prior(s, a), own, p.weight);
                        &merged
                    }
                };
                let total: f64 = list.iter().map(|x| x.count).sum();
                if total.is_nan() || total <= 0.0 {
                    continue;
                }
                *slot = Some(
                    list.iter()
                        .filter(|x| x.count > 0.0)
                        .map(|x| Outcome {
                            prob: x.count / total,
                            next: x.next as usize,
                            reward: x.reward_sum / x.count,
                            done: x.done,
                        })
                        .collect(),
                );
            }
        }
        mdp
    }

    /// The pooled estimate of P(move | action), for a gridworld: `[a][m]`.
    pub fn pooled_moves(&self) -> Option<[[f64; 4]; 4]> {
        self.pooled.as_ref().map(|p| {
            let mut out = [[0.0; 4]; 4];
            for (a, row) in out.iter_mut().enumerate() {
                *row = p.probs(a);
            }
            out
        })
    }

    /// The state as bytes (a snapshot): the cells in order.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&(self.n_actions as u64).to_le_bytes());
        match &self.pooled {
            None => out.push(0),
            Some(p) => {
                out.push(1);
                for row in &p.moves {
                    for x in row {
                        out.extend_from_slice(&x.to_le_bytes());
                    }
                }
            }
        }
        out.extend_from_slice(&(self.cells.len() as u64).to_le_bytes());
        for (cell, &seen) in self.cells.iter().zip(&self.seen) {
            match cell {
                None => out.extend_from_slice(&u64::MAX.to_le_bytes()),
                Some(list) => {
                    out.extend_from_slice(&(list.len() as u64).to_le_bytes());
                    out.extend_from_slice(&seen.to_le_bytes());
                    for x in list {
                        out.extend_from_slice(&x.next.to_le_bytes());
                        out.push(u8::from(x.done));
                        out.extend_from_slice(&x.count.to_le_bytes());
                        out.extend_from_slice(&x.reward_sum.to_le_bytes());
                    }
                }
            }
        }
    }

    /// Reads what [`CountModel::encode`] wrote, for a model of this shape
    /// and the settings it was made with.
    pub fn decode(
        r: &mut super::bytes::Reader<'_>,
        model: &Mdp,
        w: f64,
        lambda: f64,
    ) -> Option<CountModel> {
        let n_actions = usize::try_from(r.u64()?).ok()?;
        let mut pooled = if lambda > 0.0 {
            Pooled::new(model, w, lambda)
        } else {
            None
        };
        match (r.u8()?, pooled.as_mut()) {
            (0, None) => {}
            (1, Some(p)) => {
                for row in &mut p.moves {
                    for x in row.iter_mut() {
                        *x = r.f64()?;
                    }
                }
            }
            _ => return None,
        }
        let len = usize::try_from(r.u64()?).ok()?;
        if n_actions != model.actions.len() || len != model.n_states() * n_actions {
            return None;
        }
        let mut cells = Vec::with_capacity(len);
        let mut seen = Vec::with_capacity(len);
        for _ in 0..len {
            let k = r.u64()?;
            if k == u64::MAX {
                cells.push(None);
                seen.push(0);
                continue;
            }
            seen.push(r.u64()?);
            let k = usize::try_from(k).ok()?;
            let mut list = Vec::with_capacity(k.min(1 << 16));
            for _ in 0..k {
                let next = r.u32()?;
                if next as usize >= model.n_states() {
                    return None;
                }
                list.push(OutcomeCount {
                    next,
                    done: r.u8()? != 0,
                    count: r.f64()?,
                    reward_sum: r.f64()?,
                });
            }
            cells.push(Some(list));
        }
        Some(CountModel {
            n_actions,
            pooled,
            cells,
            seen,
        })
    }
}

/// One cell's outcomes by model averaging (module doc): `prior` is κ·q (its
/// counts sum to κ, its rewards the shipped ones), `own` the cell's counts.
/// The counts returned are in proportion to P̂; rewards are each outcome's
/// mean, the prior's included.
fn averaged(prior: Vec<OutcomeCount>, own: &[OutcomeCount], kappa: f64) -> Vec<OutcomeCount> {
    use crate::maths::special::ln_gamma;
    let n_total: f64 = own.iter().map(|x| x.count).sum();
    if n_total <= 0.0 || prior.is_empty() {
        return prior;
    }
    // The union of outcomes: the prior's, then new ones as first seen.
    let mut all: Vec<(OutcomeCount, f64, f64, f64)> = prior
        .iter()
        .map(|x| (*x, x.count / kappa, 0.0, 0.0))
        .collect(); // (outcome, q, n, observed reward sum)
    for x in own {
        match all
            .iter_mut()
            .find(|(y, ..)| y.next == x.next && y.done == x.done)
        {
            Some((_, _, n, r)) => {
                *n += x.count;
                *r += x.reward_sum;
            }
            None => all.push((
                OutcomeCount {
                    count: 0.0,
                    reward_sum: 0.0,
                    ..*x
                },
                0.0,
                x.count,
                x.reward_sum,
            )),
        }
    }
    // ln L1: multinomial with probabilities q (the coefficient cancels).
    let mut ln_l1 = 0.0;
    for &(_, q, n, _) in &all {
        if n > 0.0 {
            ln_l1 += if q > 0.0 {
                n * q.ln()
            } else {
                f64::NEG_INFINITY
            };
        }
    }
    // ln L2: Dirichlet-multinomial with concentrations κ·q (+ the new weight).
    let alpha: Vec<f64> = all
        .iter()
        .map(|&(_, q, _, _)| {
            if q > 0.0 {
                kappa * q
            } else {
                NEW_OUTCOME_WEIGHT
            }
        })
        .collect();
    let a_total: f64 = alpha.iter().sum();
    let mut ln_l2 = ln_gamma(a_total) - ln_gamma(a_total + n_total);
    for (&(_, _, n, _), &a) in all.iter().zip(&alpha) {
        if n > 0.0 {
            ln_l2 += ln_gamma(a + n) - ln_gamma(a);
        }
    }
    let pi = if ln_l1 == f64::NEG_INFINITY {
        0.0
    } else {
        1.0 / (1.0 + (ln_l2 - ln_l1).exp())
    };
    all.iter()
        .zip(&alpha)
        .map(|(&(o, q, n, r_obs), &a)| {
            let p = pi * q + (1.0 - pi) * (a + n) / (a_total + n_total);
            // Reward: the mean of the prior's (weight κ·q) and the observed.
            let w_prior = o.count;
            let r = if w_prior + n > 0.0 {
                (o.reward_sum + r_obs) / (w_prior + n)
            } else {
                0.0
            };
            OutcomeCount {
                count: p,
                reward_sum: p * r,
                ..o
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn prior_then_counts() {
        let mdp = Mdp::from_json(&json!({
            "actions": ["go"],
            "transitions": {"x": {"go": [[1.0, "y", 1.0, false]]}, "y": {}}
        }))
        .expect("valid");
        let mut c = CountModel::new(&mdp, 2.0, 5.0);
        let est = c.to_mdp(&mdp);
        assert_eq!(est.transitions[0][0], mdp.transitions[0][0]);
        // Two stays with reward 0: P(y) = 2/4, P(x) = 2/4.
        for _ in 0..2 {
            c.apply(&Transition {
                s: 0,
                a: 0,
                r: 0.0,
                s2: 0,
                done: false,
                prob: None,
            });
        }
        let est = c.to_mdp(&mdp);
        let o = est.transitions[0][0].clone().expect("offered");
        assert_eq!(o.len(), 2);
        assert_eq!((o[0].next, o[0].prob, o[0].reward), (1, 0.5, 1.0));
        assert_eq!((o[1].next, o[1].prob, o[1].reward), (0, 0.5, 0.0));
        assert_eq!(c.seen(0, 0), 2);
        let mut bytes = Vec::new();
        c.encode(&mut bytes);
        let back = CountModel::decode(
            &mut super::super::bytes::Reader::new(&bytes),
            &mdp,
            2.0,
            5.0,
        )
        .expect("back");
        assert_eq!(back, c);
    }
}
