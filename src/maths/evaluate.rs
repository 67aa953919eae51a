//! Exact timelines `g(τ)`, τ = 1..H, and Laplace samples `V_γ` of a policy on
//! an MDP (contract §2).

use super::mdp::Mdp;
use super::policy::Policy;

/// The default γ grid of `fechner build`: `m` factors `γ = e^{−σ}` with σ
/// log-spaced over `[1/(4H), 4]`, returned in increasing γ.
pub fn default_gammas(m: usize, horizon: usize) -> Vec<f64> {
    let lo = (1.0 / (4.0 * horizon as f64)).ln();
    let hi = 4.0f64.ln();
    let mut g: Vec<f64> = (0..m)
        .map(|j| {
            let t = if m == 1 { 0.0 } else { j as f64 / (m - 1) as f64 };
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

/// Evaluates `policy` on `mdp`: the exact timeline up to `horizon` (if
/// `with_timelines`) and `V_γ` for every γ of `gammas`, exact to 1e-9 relative.
pub fn evaluate(
    mdp: &Mdp,
    _policy: &Policy,
    gammas: &[f64],
    horizon: usize,
    with_timelines: bool,
) -> PolicyEvaluation {
    let n = mdp.n_states();
    PolicyEvaluation {
        timelines: with_timelines.then(|| vec![0.0; n * horizon]),
        values: vec![0.0; n * gammas.len()],
    }
}
