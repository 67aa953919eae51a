//! Value heads on a γ grid: the inversion every answer from Laplace samples
//! alone goes through (a Laplace-only library, heads sent inline, a
//! network's output), with the order it supports and the error bound of
//! each answer (reference §2.8).
//!
//! A [`Grid`] is the factorisation of one `(γ grid, precision ε, H)`
//! ([`Inverter`], Tikhonov tuned per k, [`DEFAULT_FIT`]) and its `max_k`.
//! [`Grid::coefficients`] turns `(spec, k)` into `c` with
//! `Σ_j c_j γ_j^{τ−1} ≈ F_k(τ)` on τ = 1..H, so that for heads in the
//! ordinary convention `V_j = Σ_t γ_j^t r_t = Σ_τ γ_j^{τ−1} g(τ)` the value
//! under the spec is `Σ_j c_j V_j`, and its [`Coefficients::error_bound`]
//! `b` states how far that may be off: for every timeline g over τ = 1..H
//! and samples good to ε·Σ|g|, `|Σ_j c_j V̂_j − Σ_τ F_k(τ) g(τ)| ≤ b·Σ_τ|g(τ)|`.
//!
//! # Examples
//!
//! ```
//! use fechner::maths::discount::{Discount, Order};
//! use fechner::maths::heads::Grid;
//!
//! // 32 discount factors, σ = −ln γ log-spaced over [1/(4H), 4], H = 256.
//! let h = 256usize;
//! let mut gammas: Vec<f64> = (0..32)
//!     .map(|j| (-(4.0f64.ln() + ((0.25 / h as f64).ln() - 4.0f64.ln()) * j as f64 / 31.0).exp()).exp())
//!     .collect();
//! gammas.sort_by(f64::total_cmp);
//! let grid = Grid::new(&gammas, h, 1e-6)?;
//! let spec = Discount::from_json(&serde_json::json!({"kind": "horizon", "steps": 20}), "discount")?;
//! let c = grid.coefficients(&spec, 3)?;
//! // A reward of 1 collected at τ = 5 (four steps, then the reward): V_j = γ_j^4.
//! let v: f64 = gammas.iter().zip(&c.c).map(|(g, c)| c * g.powi(4)).sum();
//! let exact = fechner::maths::weights::weights(&spec, grid.order(3)?, h)[4];
//! assert!((v - exact).abs() <= c.error_bound);
//! # Ok::<(), fechner::maths::InputError>(())
//! ```

use super::discount::{Discount, Order, PostK, MAX_K};
use super::inversion::{Inverter, DEFAULT_FIT};
use super::InputError;

/// The largest `k` a request that gives none is answered with, on a grid
/// whose `max_k` is larger: heads sent inline and model libraries default
/// to `min(max_k, DEFAULT_K_CAP)`.
pub const DEFAULT_K_CAP: u32 = 10;

/// One γ grid's inversion over τ = 1..H for samples of precision ε, and the
/// largest order it answers. Valid by construction.
#[derive(Debug, Clone, PartialEq)]
pub struct Grid {
    inverter: Inverter,
    max_k: u32,
}

/// The coefficients of one `(spec, k)` on a grid, and their error bound.
#[derive(Debug, Clone, PartialEq)]
pub struct Coefficients {
    /// `c`: a value is `Σ_j c_j V_j`.
    pub c: Vec<f64>,
    /// `b`: `|Σ_j c_j V̂_j − Σ_τ F_k(τ) g(τ)| ≤ b · Σ_τ |g(τ)|` for every
    /// timeline over τ = 1..H and samples good to ε·Σ|g| (module docs).
    pub error_bound: f64,
}

impl Grid {
    /// The inversion of `gammas` (8 to 512 factors, strictly increasing in
    /// (0, 1)) over τ = 1..=`horizon` for samples of relative precision
    /// `precision` (in (0, 1)), and its `max_k` (at least 1: k = 1, the
    /// coarsest and most robust order, is always answered, even where no k
    /// meets the accuracy target; reference §5.4).
    ///
    /// # Errors
    /// A grid, horizon or precision the inversion refuses, naming the field.
    pub fn new(gammas: &[f64], horizon: usize, precision: f64) -> Result<Grid, InputError> {
        let mut options = DEFAULT_FIT;
        options.precision = precision;
        let inverter = Inverter::new(gammas, horizon, options)?;
        let max_k = inverter.max_k(MAX_K).max(1);
        Ok(Grid { inverter, max_k })
    }

    /// The factorisation.
    pub fn inverter(&self) -> &Inverter {
        &self.inverter
    }

    /// The grid.
    pub fn gammas(&self) -> &[f64] {
        self.inverter.gammas()
    }

    /// H.
    pub fn horizon(&self) -> usize {
        self.inverter.horizon()
    }

    /// ε, the stated relative precision of the samples.
    pub fn precision(&self) -> f64 {
        self.inverter.options().precision
    }

    /// The largest k whose error bound stays below
    /// [`super::inversion::MAX_K_BOUND`] on every test horizon (at least 1).
    pub fn max_k(&self) -> u32 {
        self.max_k
    }

    /// The order of a request that gives none: `min(max_k, 10)`.
    pub fn default_k(&self) -> u32 {
        self.max_k.min(DEFAULT_K_CAP)
    }

    /// `k` as an [`Order`], checked against `max_k`.
    ///
    /// # Errors
    /// `k` outside 1..=max_k, saying what to give.
    pub fn order(&self, k: u32) -> Result<Order, InputError> {
        if k == 0 || k > self.max_k {
            return Err(InputError::new(
                "k",
                format!(
                    "k = {k} is not answered on this grid: its {} discount factors at precision {} resolve k from 1 to max_k = {} (give k <= {})",
                    self.gammas().len(),
                    self.precision(),
                    self.max_k,
                    self.max_k
                ),
            ));
        }
        Ok(Order::Post(PostK::saturating(k)))
    }

    /// Checks a request's order: an integer from 1 to `max_k`.
    ///
    /// # Errors
    /// `"exact"` (samples have no exact timeline) or a k above `max_k`.
    pub fn check(&self, k: Order) -> Result<u32, InputError> {
        match k {
            Order::Exact => Err(InputError::new(
                "k",
                "\"exact\" needs exact timelines; value heads are Laplace samples: give an integer k",
            )),
            Order::Post(k) => self.order(k.get()).map(|_| k.get()),
        }
    }

    /// The coefficients of `(discount, k)` and their error bound.
    ///
    /// # Errors
    /// `k` outside 1..=max_k.
    pub fn coefficients(&self, discount: &Discount, k: u32) -> Result<Coefficients, InputError> {
        // Never stopped.
        Ok(self
            .coefficients_until(discount, k, &|| false)?
            .unwrap_or(Coefficients {
                c: Vec::new(),
                error_bound: 0.0,
            }))
    }

    /// [`Grid::coefficients`], giving up (`Ok(None)`) as soon as `stop` says
    /// they are no longer wanted (see [`super::weights::weights_until`]).
    ///
    /// # Errors
    /// `k` outside 1..=max_k.
    pub fn coefficients_until(
        &self,
        discount: &Discount,
        k: u32,
        stop: &dyn Fn() -> bool,
    ) -> Result<Option<Coefficients>, InputError> {
        let order = self.order(k)?;
        let Ok(f) = super::weights::weights_until(discount, order, self.horizon(), stop) else {
            return Ok(None);
        };
        let c = self.inverter.fit(k, &f);
        let error_bound = self.inverter.bound(&c, &f);
        Ok(Some(Coefficients { c, error_bound }))
    }

    /// The coefficients of one point of the Post-k timeline, `g̃_k(τ*) ≈
    /// Σ_j c_j V_j` (the fit of `Φ_k(·, τ*)`), and their error bound: the
    /// residual at every τ = 1..H plus ε·Σ|c_j|, so that the point is within
    /// `b·Σ_τ|g(τ)|` of `Σ_τ Φ_k(τ, τ*) g(τ)`.
    pub fn timeline_coefficients(&self, k: u32, tau_star: f64) -> Coefficients {
        let c = self.inverter.fit_timeline(k, tau_star);
        let target: Vec<f64> = (1..=self.horizon())
            .map(|t| super::weights::impulse_response(k, t as f64, tau_star))
            .collect();
        let error_bound = self.inverter.bound(&c, &target);
        Coefficients { c, error_bound }
    }
}
