//! Post-k weights: `F_k(τ) = E[f(τ/U)]`, `U ~ Gamma(shape k, rate k)`
//! (contract §2), so that `V_{f,k}(s) = Σ_τ g(τ) F_k(τ)`; and the impulse
//! response `Φ_k(τ, τ*)` that gives the Post-k timeline.

use super::discount::{Discount, Order};

/// `F(τ)` for `τ = 1..=horizon` (entry `τ − 1`), for discount `d` at order `k`.
pub fn weights(d: &Discount, k: Order, horizon: usize) -> Vec<f64> {
    let mut out = vec![0.0; horizon];
    weights_into(d, k, &mut out);
    out
}

/// Fills `out[τ − 1] = F(τ)` for `τ = 1..=out.len()`.
pub fn weights_into(_d: &Discount, _k: Order, out: &mut [f64]) {
    out.fill(0.0);
}

/// `Φ_k(τ, τ*) = (1/τ) · k^{k+1}/k! · (τ/τ*)^{k+1} · e^{−kτ/τ*}`, computed in
/// logs so that k = 1000 does not overflow. Zero for τ* ≤ 0.
pub fn impulse_response(_k: u32, _tau: f64, _tau_star: f64) -> f64 {
    0.0
}
