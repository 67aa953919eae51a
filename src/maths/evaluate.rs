//! Exact timelines `g(τ)`, τ = 1..H, and Laplace samples `V_γ` of a policy on
//! an MDP (reference §2).

use super::mdp::Mdp;
use super::parallel::parallel_map;
use super::policy::{Action, Policy};

/// The default γ grid of `fechner build`: `m` factors `γ = e^{−σ}` with σ
/// log-spaced over `[1/(4H), 4]`, returned in increasing γ.
pub fn default_gammas(m: usize, horizon: usize) -> Vec<f64> {
    let lo = (1.0 / (4.0 * horizon as f64)).ln();
    let hi = 4.0f64.ln();
    let mut g: Vec<f64> = (0..m)
        .map(|j| {
            let t = if m == 1 {
                0.0
            } else {
                j as f64 / (m - 1) as f64
            };
            (-(hi + (lo - hi) * t).exp()).exp()
        })
        .collect();
    g.sort_by(f64::total_cmp);
    g
}

/// The evaluation of one policy.
#[derive(Debug, Clone, PartialEq)]
pub struct PolicyEvaluation {
    /// `g(τ)` for each state, row-major `[state][τ − 1]`, `n × H`, if asked for.
    pub timelines: Option<Vec<f64>>,
    /// `V_γ(s)` (ordinary convention, `Σ_{t≥0} γ^t r_t`), row-major `[state][j]`, `n × m`.
    pub values: Vec<f64>,
}

/// Terms of the series for `V_γ` stop once the rigorous bound on what is left
/// is below `VALUE_TAIL_RELATIVE · max(R_max, max|V|)`.
pub const VALUE_TAIL_RELATIVE: f64 = 1e-13;

/// A chain that never terminates is followed for at most
/// `TAIL_CAP_FACTOR · max_j 1/σ_j` steps (σ_j = −ln γ_j; there `γ^L ≤ e^{−200}`),
/// and never more than [`MAX_SERIES_STEPS`].
pub const TAIL_CAP_FACTOR: f64 = 200.0;

/// Hard cap on the steps of the series for `V_γ` (γ within about 1e-6 of 1).
pub const MAX_SERIES_STEPS: usize = 100_000_000;

/// How often (in steps) the powers `γ^τ` are recomputed from scratch rather
/// than by repeated multiplication, and `max|V|` refreshed.
const REFRESH_EVERY: usize = 32;

/// The Markov chain of a policy: `P_π` restricted to outcomes that continue
/// (`done = false`), as CSR, and the expected one-step reward `r_π`.
struct Chain {
    row_ptr: Vec<usize>,
    col: Vec<usize>,
    val: Vec<f64>,
    /// `r_π(s)`: 0 where the policy takes no action.
    reward: Vec<f64>,
    /// Whether the policy acts at each state (`alive(0)`).
    acts: Vec<bool>,
}

impl Chain {
    fn build(mdp: &Mdp, policy: &Policy) -> Chain {
        let n = mdp.n_states();
        let mut chain = Chain {
            row_ptr: Vec::with_capacity(n + 1),
            col: Vec::new(),
            val: Vec::new(),
            reward: vec![0.0; n],
            acts: vec![false; n],
        };
        chain.row_ptr.push(0);
        let mut entries: Vec<(usize, f64)> = Vec::new();
        for s in 0..n {
            let dist: Vec<(usize, f64)> = match policy.actions.get(s) {
                None | Some(Action::None) => Vec::new(),
                Some(Action::Det(a)) => vec![(*a, 1.0)],
                Some(Action::Stochastic(d)) => d.to_vec(),
            };
            entries.clear();
            let mut r = 0.0;
            for (a, pa) in dist {
                let Some(Some(outcomes)) = mdp.transitions.get(s).and_then(|t| t.get(a)) else {
                    continue;
                };
                chain.acts[s] = true;
                for o in outcomes {
                    let p = pa * o.prob;
                    r += p * o.reward;
                    if !o.done && o.next < n && p != 0.0 {
                        entries.push((o.next, p));
                    }
                }
            }
            chain.reward[s] = r;
            entries.sort_by_key(|&(j, _)| j);
            let mut last: Option<usize> = None;
            for &(j, p) in &entries {
                match (last, chain.val.last_mut()) {
                    (Some(l), Some(v)) if l == j => *v += p,
                    _ => {
                        chain.col.push(j);
                        chain.val.push(p);
                        last = Some(j);
                    }
                }
            }
            chain.row_ptr.push(chain.col.len());
        }
        chain
    }

    /// `(y, z) = (P x, P w)`.
    fn apply2(&self, x: &[f64], w: &[f64], y: &mut [f64], z: &mut [f64]) {
        for (s, (ys, zs)) in y.iter_mut().zip(z.iter_mut()).enumerate() {
            let (lo, hi) = (self.row_ptr[s], self.row_ptr[s + 1]);
            let mut a = 0.0;
            let mut b = 0.0;
            for (&j, &p) in self.col[lo..hi].iter().zip(&self.val[lo..hi]) {
                a += p * x[j];
                b += p * w[j];
            }
            *ys = a;
            *zs = b;
        }
    }
}

/// Evaluates `policy` on `mdp`: the exact timeline up to `horizon` (if
/// `with_timelines`) and `V_γ` for every γ of `gammas`.
///
/// `g(1) = r_π` and `g(τ + 1) = P_π g(τ)`, where `P_π` keeps only outcomes
/// that do not end the episode. `V_γ = Σ_{τ≥1} γ^{τ−1} g(τ)` is summed as a
/// series beyond the horizon for as long as needed: with `alive(t) =
/// P_π^t alive(0)` (`alive(0)` = 1 where the policy acts) and `R_max =
/// max|r_π|`, what is left after `L` terms is at most `R_max · max alive(L) ·
/// γ^L / (1 − γ)`; each γ stops once that is below
/// [`VALUE_TAIL_RELATIVE`]` · max(R_max, max|V|)`, and all stop as soon as
/// every path has ended. A chain that never ends is followed for at most
/// [`TAIL_CAP_FACTOR`]` · max_j 1/σ_j` steps (and [`MAX_SERIES_STEPS`]), which
/// is costly only for γ very near 1. γ outside (−1, 1) gives the partial sum
/// at that cap. Actions the MDP does not offer at a state are ignored.
pub fn evaluate(
    mdp: &Mdp,
    policy: &Policy,
    gammas: &[f64],
    horizon: usize,
    with_timelines: bool,
) -> PolicyEvaluation {
    let n = mdp.n_states();
    let m = gammas.len();
    let mut timelines = with_timelines.then(|| vec![0.0; n * horizon]);
    let mut values = vec![0.0; n * m];
    let chain = Chain::build(mdp, policy);
    let r_max = chain.reward.iter().fold(0.0f64, |a, r| a.max(r.abs()));
    if n == 0 || r_max <= 0.0 {
        // No reward anywhere: everything is zero.
        return PolicyEvaluation { timelines, values };
    }

    // Columns sorted by γ, so that the ones still running are a range.
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| gammas[a].total_cmp(&gammas[b]));
    let gs: Vec<f64> = order.iter().map(|&j| gammas[j]).collect();
    let mut active: Vec<bool> = vec![true; m];
    let (mut lo, mut hi) = (0usize, m);

    let series_cap = gs
        .iter()
        .map(|&g| -g.ln())
        .filter(|&sigma| sigma > 0.0 && sigma.is_finite())
        .map(|sigma| TAIL_CAP_FACTOR / sigma)
        .fold(1.0f64, f64::max);
    let series_cap = if series_cap < MAX_SERIES_STEPS as f64 {
        series_cap.ceil() as usize
    } else {
        MAX_SERIES_STEPS
    };
    let cap = series_cap.max(horizon).max(1);

    let mut acc = vec![0.0; n * m];
    let mut pw = vec![1.0; m];
    let mut g = chain.reward.clone();
    let mut alive: Vec<f64> = chain.acts.iter().map(|&a| f64::from(u8::from(a))).collect();
    let mut g_next = vec![0.0; n];
    let mut alive_next = vec![0.0; n];
    let mut max_abs_v = 0.0f64;

    let mut tau = 1usize;
    loop {
        // Term τ: γ^{τ−1} g(τ).
        if let Some(t) = timelines.as_mut() {
            if tau <= horizon {
                for (s, &gv) in g.iter().enumerate() {
                    t[s * horizon + tau - 1] = gv;
                }
            }
        }
        if lo < hi {
            let pw_run = &pw[lo..hi];
            for (s, &gv) in g.iter().enumerate() {
                if gv != 0.0 {
                    let row = &mut acc[s * m + lo..s * m + hi];
                    for (x, &p) in row.iter_mut().zip(pw_run) {
                        *x += p * gv;
                    }
                }
            }
        }
        if tau >= cap {
            break;
        }

        // alive(τ) = P alive(τ − 1), g(τ + 1) = P g(τ).
        chain.apply2(&g, &alive, &mut g_next, &mut alive_next);
        std::mem::swap(&mut g, &mut g_next);
        std::mem::swap(&mut alive, &mut alive_next);
        let alive_max = alive.iter().fold(0.0f64, |a, &x| a.max(x));
        if alive_max <= 0.0 {
            // Every path has ended: g is 0 from here on.
            break;
        }

        // γ^τ, and the bound on the rest of each series.
        if tau.is_multiple_of(REFRESH_EVERY) {
            for (p, &gm) in pw.iter_mut().zip(&gs).take(hi).skip(lo) {
                *p = gm.powf(tau as f64);
            }
            max_abs_v = acc.iter().fold(0.0f64, |a, &x| a.max(x.abs()));
        } else {
            for (p, &gm) in pw.iter_mut().zip(&gs).take(hi).skip(lo) {
                *p *= gm;
            }
        }
        let threshold = VALUE_TAIL_RELATIVE * r_max.max(max_abs_v);
        for jj in lo..hi {
            if active[jj] {
                let gm = gs[jj];
                let bound = if gm.abs() < 1.0 {
                    r_max * alive_max * pw[jj].abs() / (1.0 - gm)
                } else {
                    f64::INFINITY
                };
                if bound < threshold {
                    active[jj] = false;
                }
            }
        }
        while lo < hi && !active[lo] {
            lo += 1;
        }
        while hi > lo && !active[hi - 1] {
            hi -= 1;
        }

        tau += 1;
        if lo >= hi && !(with_timelines && tau <= horizon) {
            break;
        }
    }

    for s in 0..n {
        for (jj, &j) in order.iter().enumerate() {
            values[s * m + j] = acc[s * m + jj];
        }
    }
    PolicyEvaluation { timelines, values }
}

/// [`evaluate`] for each policy, in order, on up to the machine's parallelism
/// in threads.
pub fn evaluate_all(
    mdp: &Mdp,
    policies: &[Policy],
    gammas: &[f64],
    horizon: usize,
    with_timelines: bool,
) -> Vec<PolicyEvaluation> {
    parallel_map(policies, |p| {
        evaluate(mdp, p, gammas, horizon, with_timelines)
    })
}

/// The evaluations of a library's policies as its arrays: values
/// `[policy][state][j]` and, `with_timelines`, timelines `[policy][state][τ − 1]`.
pub fn stack(
    evaluations: Vec<PolicyEvaluation>,
    with_timelines: bool,
) -> (Vec<f64>, Option<Vec<f64>>) {
    let values_len = evaluations.iter().map(|e| e.values.len()).sum();
    let timelines_len = evaluations
        .iter()
        .filter_map(|e| e.timelines.as_ref().map(Vec::len))
        .sum();
    let mut values = Vec::with_capacity(values_len);
    let mut g = Vec::with_capacity(timelines_len);
    for e in evaluations {
        values.extend_from_slice(&e.values);
        if let Some(t) = e.timelines {
            g.extend_from_slice(&t);
        }
    }
    (values, with_timelines.then_some(g))
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn chain_merges_duplicate_outcomes_and_drops_done_ones() {
        let mdp = Mdp::from_json(&json!({
            "actions": ["a"],
            "transitions": {"x": {"a": [[0.25, "x", 1.0, false], [0.25, "x", 1.0, false], [0.5, "y", 2.0, true]]}, "y": {}}
        }))
        .expect("valid");
        let policy = Policy {
            name: "p".into(),
            actions: vec![Action::Det(0), Action::None],
        };
        let chain = Chain::build(&mdp, &policy);
        assert_eq!(chain.row_ptr, [0, 1, 1]);
        assert_eq!((chain.col.clone(), chain.val.clone()), (vec![0], vec![0.5]));
        assert_eq!(chain.reward, [1.5, 0.0]);
        assert_eq!(chain.acts, [true, false]);
        // V = 1.5 / (1 − γ/2), g(τ) = 1.5 · 2^(1−τ).
        let ev = evaluate(&mdp, &policy, &[0.0, 0.5, 0.9], 3, true);
        assert_eq!(ev.timelines, Some(vec![1.5, 0.75, 0.375, 0.0, 0.0, 0.0]));
        for (j, g) in [0.0f64, 0.5, 0.9].iter().enumerate() {
            let want = 1.5 / (1.0 - g / 2.0);
            assert!(
                (ev.values[j] - want).abs() < 1e-13 * want,
                "{} vs {want}",
                ev.values[j]
            );
        }
    }

    #[test]
    fn gammas_in_any_order() {
        let mdp = Mdp::from_json(&json!({
            "actions": ["a"],
            "transitions": {"x": {"a": [[1.0, "x", 1.0, false]]}}
        }))
        .expect("valid");
        let policy = Policy {
            name: "p".into(),
            actions: vec![Action::Det(0)],
        };
        let gammas = [0.9, 0.1, 0.5];
        let ev = evaluate(&mdp, &policy, &gammas, 0, false);
        for (j, g) in gammas.iter().enumerate() {
            let want = 1.0 / (1.0 - g);
            assert!(
                (ev.values[j] - want).abs() < 1e-12 * 10.0,
                "{} vs {want}",
                ev.values[j]
            );
        }
    }
}
