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

use super::transition::Transition;
use crate::maths::mdp::{Mdp, Outcome};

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

/// The estimate of every (state, action) the model offers.
#[derive(Debug, Clone, PartialEq)]
pub struct CountModel {
    n_actions: usize,
    /// `cells[s · A + a]`: `None` where the model does not offer `a` at `s`.
    cells: Vec<Option<Vec<OutcomeCount>>>,
    /// Transitions seen per (state, action).
    seen: Vec<u64>,
}

impl CountModel {
    /// The prior of `model` with weight `w` (> 0) per state and action.
    pub fn new(model: &Mdp, w: f64) -> CountModel {
        let n_actions = model.actions.len();
        let mut cells = Vec::with_capacity(model.n_states() * n_actions);
        for per_action in &model.transitions {
            for a in 0..n_actions {
                cells.push(per_action.get(a).and_then(Option::as_ref).map(|outcomes| {
                    let mut list: Vec<OutcomeCount> = Vec::with_capacity(outcomes.len());
                    for o in outcomes {
                        let next = u32::try_from(o.next).unwrap_or(u32::MAX);
                        let c = w * o.prob;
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
                let Some(Some(list)) = self.cells.get(s * self.n_actions + a) else {
                    continue;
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

    /// The state as bytes (a snapshot): the cells in order.
    pub fn encode(&self, out: &mut Vec<u8>) {
        out.extend_from_slice(&(self.n_actions as u64).to_le_bytes());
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

    /// Reads what [`CountModel::encode`] wrote, for a model of this shape.
    pub fn decode(r: &mut super::bytes::Reader<'_>, model: &Mdp) -> Option<CountModel> {
        let n_actions = usize::try_from(r.u64()?).ok()?;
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
            cells,
            seen,
        })
    }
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
        let mut c = CountModel::new(&mdp, 2.0);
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
        let back =
            CountModel::decode(&mut super::super::bytes::Reader::new(&bytes), &mdp).expect("back");
        assert_eq!(back, c);
    }
}
