//! Inversion of Laplace samples: values and Post-k timelines of a
//! Laplace-only library from its `V_γ` on its own γ grid (reference §2, §5).
//!
//! # The fit (the default method)
//!
//! Every answer of a library is a linear functional of the exact timeline,
//! `Σ_{τ=1}^{H} g(τ)·w(τ)`: `w = F_k` for a value (reference §2), `w =
//! Φ_k(·, τ*)` for one point of the Post-k timeline. The samples only give
//! `V_j = Σ_τ γ_j^{τ−1} g(τ)`, so we look for coefficients `c` with
//!
//! ```text
//! Σ_j c_j γ_j^{τ−1} ≈ w(τ),  τ = 1..H      ⇒      Σ_τ g(τ) w(τ) ≈ Σ_j c_j V_j.
//! ```
//!
//! (`c_j γ_j^{τ−1} = (c_j/γ_j)·e^{−σ_j τ}`: the same fit on the arrival-time
//! transform `W_j = γ_j V_j` with its `γ_j` folded into `c`.) With
//! `M = Σ|g|` the error of the answer is at most
//!
//! ```text
//! M · ( max_τ |Σ_j c_j γ_j^{τ−1} − w(τ)|  +  ε · Σ_j |c_j| )
//! ```
//!
//! for samples of relative precision ε (as `|V_j| ≤ M`): a fit residual and a
//! noise gain. The exponentials are nearly collinear, so the plain
//! least-squares fit has an enormous `Σ|c_j|`; the fit is regularized to
//! trade one term for the other.
//!
//! The fit is a weighted least-squares problem on the nodes `τ = 1..128`
//! and then geometrically spaced nodes (ratio about 1 + 1/128) up to H, each
//! weighted by the span of τ it stands for ([`Weighting::Uniform`]: the
//! discrete L² norm over 1..H) or that span divided by τ
//! ([`Weighting::LogTime`]: every octave of time counts the same). It is
//! solved once per grid by an SVD of the weighted design matrix, kept as a
//! regularized pseudo-inverse `P` (m × nodes); a fit is then `c = P·w`.
//!
//! Choices, measured with `cargo run --release --example inversion_sweep`
//! and `fechner fidelity` (README, "Laplace-only libraries"):
//!
//! - Tikhonov rather than truncated SVD: for the same noise gain it leaves a
//!   smaller residual (the filter `s²/(s² + λ²)` is smooth where truncation
//!   is all or nothing).
//! - Uniform rather than log-time weighting: its largest residual is a
//!   little smaller at every k (the weighting matters far less than λ).
//! - λ is not one constant: the best α (λ = α·s_max) moves from 1e-13 for
//!   exact samples to 1e-3 for samples good to 1e-3, and grows with k. So
//!   [`Regularization::Auto`] picks it per k, from the sample precision, by
//!   minimising the bound above over the same horizon specs that decide
//!   `max_k`.
//!
//! # Online Post (the paper's baseline, eq. 6)
//!
//! `g̃_k(τ*) ≈ (−1)^k/k! · (k/τ*)^{k+1} · W^{(k)}(σ = k/τ*)`, the k-th
//! derivative taken by finite differences on the grid: `k!` times the divided
//! difference of W on the k + 1 grid points nearest to `k/τ*`
//! ([`online_post_timeline`]). Values sum `f(τ*) g̃_k(τ*)` over
//! `τ* = 1..H` as in the paper ([`online_post_weights`]). It needs `k < m`
//! and amplifies noise (and rounding) by the divided differences: it is
//! kept for comparison only.

use super::discount::MAX_K;
use super::special::poisson_cdf_pair;
use super::weights::impulse_response;
use super::InputError;
use nalgebra::{DMatrix, DVector};
use std::fmt;
use std::sync::OnceLock;

/// Fewest discount factors a Laplace-only library may have.
pub const MIN_GRID: usize = 8;
/// Most discount factors a Laplace-only library may have.
pub const MAX_GRID: usize = 512;

/// Every τ up to this is a node of the fit; beyond it nodes are spaced
/// geometrically with ratio about `1 + 1/DENSE_NODES`.
pub const DENSE_NODES: usize = 128;

/// Regularization of the least-squares fit, relative to the largest
/// singular value `s_max` of the weighted design matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Regularization {
    /// Tikhonov with the α that minimises the error bound of the module docs
    /// for the grid's sample precision, chosen per k over the horizon specs
    /// of [`Inverter::max_k`] from `α ∈ {10⁻², 10⁻³, …, 10⁻¹³}`.
    Auto,
    /// Tikhonov: minimise `‖r‖² + (α·s_max)²·‖c‖²`.
    Tikhonov(f64),
    /// Truncated SVD: singular values below `ρ·s_max` are dropped.
    Truncated(f64),
}

/// How the nodes of the fit are weighted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Weighting {
    /// Each node by the span of τ it stands for: the L² norm over τ = 1..H.
    Uniform,
    /// That span divided by τ: the L² norm over ln τ.
    LogTime,
}

/// How the fit is made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FitOptions {
    /// The regularization.
    pub regularization: Regularization,
    /// The weighting of the nodes.
    pub weighting: Weighting,
    /// Relative precision ε of the samples: `|V̂_j − V_j| ≤ ε·M`.
    pub precision: f64,
}

/// Relative precision assumed for samples when a library states none:
/// exact evaluations are good to about 1e-13, and the margin covers samples
/// written in f32 (6e-8) only loosely, which is why a library may state its
/// own (`defaults.precision`).
pub const DEFAULT_PRECISION: f64 = 1e-10;

/// The fit every Laplace-only library uses, chosen by measurement (module
/// docs and README): Tikhonov tuned per k, uniform weighting.
pub const DEFAULT_FIT: FitOptions = FitOptions {
    regularization: Regularization::Auto,
    weighting: Weighting::Uniform,
    precision: DEFAULT_PRECISION,
};

/// Largest value error, as a fraction of the reward mass M, that `max_k`
/// admits: a k is answered when the bound of the module docs stays below
/// this for every test spec (see [`Inverter::max_k`]).
pub const MAX_K_BOUND: f64 = 5e-3;

/// The α values [`Regularization::Auto`] chooses from.
const AUTO_ALPHAS: [f64; 12] = [
    1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7, 1e-8, 1e-9, 1e-10, 1e-11, 1e-12, 1e-13,
];

/// The inversion of one γ grid over τ = 1..H: the SVD of the weighted
/// design matrix, from which every fit is two small products. Built once
/// per library; valid by construction.
#[derive(Clone)]
pub struct Inverter {
    gammas: Vec<f64>,
    horizon: usize,
    nodes: Vec<usize>,
    /// `design[(i, j)] = γ_j^{τ_i − 1}` (unweighted), for residuals.
    design: DMatrix<f64>,
    /// `Uᵀ·diag(w)`: r × nodes.
    ut_w: DMatrix<f64>,
    /// Singular values, r.
    s: Vec<f64>,
    s_max: f64,
    /// `V`: m × r.
    v: DMatrix<f64>,
    options: FitOptions,
    /// α chosen by [`Regularization::Auto`] for each k, and the worst bound
    /// over the test horizons at that α, filled on first use.
    auto_alpha: Vec<OnceLock<(f64, f64)>>,
}

impl PartialEq for Inverter {
    fn eq(&self, other: &Inverter) -> bool {
        // Everything else follows from these.
        self.gammas == other.gammas
            && self.horizon == other.horizon
            && self.options == other.options
    }
}

impl fmt::Debug for Inverter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Inverter")
            .field("gammas", &self.gammas.len())
            .field("horizon", &self.horizon)
            .field("nodes", &self.nodes.len())
            .field("options", &self.options)
            .finish()
    }
}

/// The nodes of the fit over τ = 1..H: every τ up to [`DENSE_NODES`], then
/// geometric; H is always the last node.
pub fn fit_nodes(horizon: usize) -> Vec<usize> {
    let mut nodes: Vec<usize> = (1..=horizon.min(DENSE_NODES)).collect();
    let mut t = horizon.min(DENSE_NODES);
    while t < horizon {
        t = (t + t.div_ceil(DENSE_NODES)).min(horizon);
        nodes.push(t);
    }
    nodes
}

impl Inverter {
    /// The inversion of `gammas` (strictly increasing in (0, 1), between
    /// [`MIN_GRID`] and [`MAX_GRID`] factors) over τ = 1..=`horizon`.
    ///
    /// # Errors
    /// A grid of the wrong size or not strictly increasing in (0, 1), a zero
    /// horizon, a precision outside (0, 1) or a regularization parameter
    /// that is not finite and positive.
    pub fn new(
        gammas: &[f64],
        horizon: usize,
        options: FitOptions,
    ) -> Result<Inverter, InputError> {
        let m = gammas.len();
        if !(MIN_GRID..=MAX_GRID).contains(&m) {
            return Err(InputError::new(
                "gammas",
                format!(
                    "a Laplace-only library needs {MIN_GRID} to {MAX_GRID} discount factors, got {m}"
                ),
            ));
        }
        for (j, &g) in gammas.iter().enumerate() {
            if !(g > 0.0 && g < 1.0) || (j > 0 && g <= gammas[j - 1]) {
                return Err(InputError::new(
                    format!("gammas[{j}]"),
                    "discount factors must be strictly increasing in (0, 1)",
                ));
            }
        }
        if horizon == 0 {
            return Err(InputError::new("horizon", "must be at least 1"));
        }
        if !(options.precision > 0.0 && options.precision < 1.0) {
            return Err(InputError::new("precision", "must be in (0, 1)"));
        }
        match options.regularization {
            Regularization::Tikhonov(a) | Regularization::Truncated(a)
                if !(a.is_finite() && a > 0.0) =>
            {
                return Err(InputError::new(
                    "regularization",
                    "must be finite and positive",
                ));
            }
            _ => {}
        }
        let nodes = fit_nodes(horizon);
        let row_weight = node_weights(&nodes, options.weighting);
        let ln_gammas: Vec<f64> = gammas.iter().map(|g| g.ln()).collect();
        let design = DMatrix::from_fn(nodes.len(), m, |i, j| {
            (ln_gammas[j] * (nodes[i] - 1) as f64).exp()
        });
        let mut b = design.clone();
        for (i, w) in row_weight.iter().enumerate() {
            b.row_mut(i).scale_mut(*w);
        }
        let svd = b.svd(true, true);
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            return Err(InputError::new("gammas", "the fit's decomposition failed"));
        };
        let s: Vec<f64> = svd.singular_values.iter().copied().collect();
        let s_max = s.iter().fold(0.0f64, |a, &x| a.max(x));
        let mut ut_w = u.transpose();
        for (i, w) in row_weight.iter().enumerate() {
            ut_w.column_mut(i).scale_mut(*w);
        }
        Ok(Inverter {
            gammas: gammas.to_vec(),
            horizon,
            nodes,
            design,
            ut_w,
            s,
            s_max,
            v: v_t.transpose(),
            options,
            auto_alpha: (0..=MAX_K as usize).map(|_| OnceLock::new()).collect(),
        })
    }

    /// The grid.
    pub fn gammas(&self) -> &[f64] {
        &self.gammas
    }

    /// H: the fit covers τ = 1..=H.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The nodes τ of the fit, increasing, ending at H.
    pub fn nodes(&self) -> &[usize] {
        &self.nodes
    }

    /// How the fit is made.
    pub fn options(&self) -> FitOptions {
        self.options
    }

    /// Coefficients `c` on the samples `V_j` for a target given at the
    /// nodes (`at_nodes[i] = w(nodes[i])`), with the library's
    /// regularization at order k (k matters only for
    /// [`Regularization::Auto`]).
    pub fn fit_at_nodes(&self, k: u32, at_nodes: &[f64]) -> Vec<f64> {
        let reg = match self.options.regularization {
            Regularization::Auto => Regularization::Tikhonov(self.auto_alpha(k)),
            r => r,
        };
        self.fit_with(reg, at_nodes)
    }

    /// [`Inverter::fit_at_nodes`] with an explicit (non-`Auto`) regularization.
    pub fn fit_with(&self, reg: Regularization, at_nodes: &[f64]) -> Vec<f64> {
        let n = self.nodes.len().min(at_nodes.len());
        let at = DVector::from_column_slice(&at_nodes[..n]);
        self.filtered(reg, self.ut_w.columns(0, n) * at)
    }

    /// `V · diag(filter) · y` for the projection `y = Uᵀ·diag(w)·target`.
    fn filtered(&self, reg: Regularization, mut y: DVector<f64>) -> Vec<f64> {
        for (q, yq) in y.iter_mut().enumerate() {
            let x = self.s[q];
            *yq *= match reg {
                Regularization::Tikhonov(a) => {
                    let lambda = a * self.s_max;
                    x / (x * x + lambda * lambda)
                }
                Regularization::Truncated(rho) => {
                    if x > rho * self.s_max {
                        1.0 / x
                    } else {
                        0.0
                    }
                }
                Regularization::Auto => {
                    let lambda = 1e-10 * self.s_max;
                    x / (x * x + lambda * lambda)
                }
            };
        }
        (&self.v * y).iter().copied().collect()
    }

    /// The α of [`Regularization::Auto`] at order k.
    pub fn auto_alpha(&self, k: u32) -> f64 {
        self.auto_choice(k).0
    }

    /// `(α, worst bound at α)` of [`Regularization::Auto`] at order k: the α
    /// of [`AUTO_ALPHAS`] whose worst bound over the test horizons is
    /// smallest (the first on a tie). One sweep: each horizon's target and
    /// its projection on the singular vectors are computed once, and every
    /// α's coefficients and residuals by two matrix products (the numbers of
    /// [`Inverter::worst_bound_with`] up to the order of the sums).
    fn auto_choice(&self, k: u32) -> (f64, f64) {
        let sweep = || {
            self.sweep(k, None)
                .unwrap_or((AUTO_ALPHAS[0], f64::INFINITY))
        };
        match self.auto_slot(k) {
            Some(cell) => *cell.get_or_init(sweep),
            None => sweep(),
        }
    }

    fn auto_slot(&self, k: u32) -> Option<&OnceLock<(f64, f64)>> {
        self.auto_alpha
            .get(k as usize)
            .or_else(|| self.auto_alpha.last())
    }

    /// Whether order k passes [`Inverter::max_k`]'s test: the worst bound
    /// over the test horizons, at the α of [`Regularization::Auto`], is at
    /// most [`MAX_K_BOUND`]. The sweep stops as soon as every α is past the
    /// bound (the answer is then no, whatever the remaining horizons give),
    /// which is most of the orders a search for max_k tries.
    fn passes(&self, k: u32) -> bool {
        if self.options.regularization != Regularization::Auto {
            return self.worst_bound(k) <= MAX_K_BOUND;
        }
        let slot = self.auto_slot(k);
        if let Some(&(_, worst)) = slot.and_then(OnceLock::get) {
            return worst <= MAX_K_BOUND;
        }
        match self.sweep(k, Some(MAX_K_BOUND)) {
            None => false,
            Some(choice) => {
                let choice = slot.map_or(choice, |cell| *cell.get_or_init(|| choice));
                choice.1 <= MAX_K_BOUND
            }
        }
    }

    /// The sweep of [`Inverter::auto_choice`]; `None` as soon as every α's
    /// worst bound is above `give_up_above`.
    fn sweep(&self, k: u32, give_up_above: Option<f64>) -> Option<(f64, f64)> {
        // The Tikhonov filter of every candidate α on every singular value.
        let filter = DMatrix::from_fn(self.s.len(), AUTO_ALPHAS.len(), |q, a| {
            let (x, lambda) = (self.s[q], AUTO_ALPHAS[a] * self.s_max);
            x / (x * x + lambda * lambda)
        });
        let mut worst = [0.0f64; AUTO_ALPHAS.len()];
        for at in horizon_targets(self.horizon, k).iter() {
            let n = self.nodes.len().min(at.len());
            let projected = self.ut_w.columns(0, n) * DVector::from_column_slice(&at[..n]);
            // Every α's coefficients and fit at once (matrix products
            // rather than one matrix-vector product per α).
            let mut y = filter.clone();
            for (q, mut row) in y.row_iter_mut().enumerate() {
                row *= projected[q];
            }
            let c = &self.v * y;
            let fitted = &self.design * &c;
            for (a, w) in worst.iter_mut().enumerate() {
                let residual = fitted
                    .column(a)
                    .iter()
                    .zip(at.iter())
                    .map(|(f, w)| (f - w).abs())
                    .fold(0.0f64, f64::max);
                let gain: f64 = c.column(a).iter().map(|x| x.abs()).sum();
                *w = w.max(residual + self.options.precision * gain);
            }
            if give_up_above.is_some_and(|limit| worst.iter().all(|&w| w > limit)) {
                return None;
            }
        }
        let mut best = (f64::INFINITY, AUTO_ALPHAS[0]);
        for (&bound, &a) in worst.iter().zip(&AUTO_ALPHAS) {
            if bound < best.0 {
                best = (bound, a);
            }
        }
        Some((best.1, best.0))
    }

    /// Coefficients for a weight vector over τ = 1..=H (`weights[τ − 1]`,
    /// e.g. from [`super::weights::weights`]) at order k; missing entries
    /// count as 0.
    pub fn fit(&self, k: u32, weights: &[f64]) -> Vec<f64> {
        let at: Vec<f64> = self
            .nodes
            .iter()
            .map(|&t| weights.get(t - 1).copied().unwrap_or(0.0))
            .collect();
        self.fit_at_nodes(k, &at)
    }

    /// Coefficients for the Post-k timeline at `tau_star`: the fit of
    /// `Φ_k(·, τ*)`, so that `Σ_j c_j V_j ≈ g̃_k(τ*)`.
    pub fn fit_timeline(&self, k: u32, tau_star: f64) -> Vec<f64> {
        let at: Vec<f64> = self
            .nodes
            .iter()
            .map(|&t| impulse_response(k, t as f64, tau_star))
            .collect();
        self.fit_at_nodes(k, &at)
    }

    /// `Σ_j c_j γ_j^{τ−1}`: what coefficients `c` weigh the reward arriving
    /// at τ by.
    pub fn reconstruct(&self, c: &[f64], tau: usize) -> f64 {
        let e = tau.saturating_sub(1) as f64;
        self.gammas
            .iter()
            .zip(c)
            .map(|(g, c)| c * (g.ln() * e).exp())
            .sum()
    }

    /// The bound of the module docs for coefficients `c` fitted to a target
    /// given at the nodes: `max_i |Σ_j c_j γ_j^{τ_i−1} − w(τ_i)| + ε·Σ|c_j|`,
    /// ε the grid's sample precision.
    pub fn error_bound(&self, c: &[f64], at_nodes: &[f64]) -> f64 {
        self.residual(c, at_nodes) + self.options.precision * c.iter().map(|x| x.abs()).sum::<f64>()
    }

    /// The error bound of an answer `Σ_j c_j V̂_j` as a fraction of the
    /// reward mass: `max_{τ=1..H} |Σ_j c_j γ_j^{τ−1} − w(τ)| + ε·Σ_j |c_j|`,
    /// with `weights[τ − 1] = w(τ)` over every τ = 1..=H (missing entries
    /// count as 0) and ε the grid's sample precision.
    ///
    /// For any timeline g over τ = 1..H and samples with
    /// `|V̂_j − V_j| ≤ ε·Σ|g|`, `V_j = Σ_τ γ_j^{τ−1} g(τ)`:
    /// `|Σ_j c_j V̂_j − Σ_τ w(τ) g(τ)| ≤ bound · Σ_τ |g(τ)|`, since the
    /// error is `Σ_τ g(τ)·(fit(τ) − w(τ)) + Σ_j c_j (V̂_j − V_j)`. Unlike
    /// [`Inverter::error_bound`] it takes the residual at every τ, not only
    /// at the nodes, so it holds for every timeline (m·H products).
    pub fn bound(&self, c: &[f64], weights: &[f64]) -> f64 {
        let mut powers = vec![1.0f64; self.gammas.len()];
        let mut worst = 0.0f64;
        for tau in 0..self.horizon {
            let fitted = super::rows::dot(&powers, c);
            let target = weights.get(tau).copied().unwrap_or(0.0);
            worst = worst.max((fitted - target).abs());
            for (p, g) in powers.iter_mut().zip(&self.gammas) {
                *p *= g;
            }
        }
        worst + self.options.precision * c.iter().map(|x| x.abs()).sum::<f64>()
    }

    /// `max_i |Σ_j c_j γ_j^{τ_i−1} − w(τ_i)|` over the nodes.
    pub fn residual(&self, c: &[f64], at_nodes: &[f64]) -> f64 {
        let fitted = &self.design * DVector::from_column_slice(c);
        fitted
            .iter()
            .zip(at_nodes)
            .map(|(f, w)| (f - w).abs())
            .fold(0.0f64, f64::max)
    }

    /// The largest k (up to `cap`) whose answers stay within
    /// [`MAX_K_BOUND`]` · M` on this grid: for every horizon spec
    /// `T = 1, 1.25, 1.25², … ≤ H` the bound of the module docs is below
    /// `MAX_K_BOUND`. Horizons are the hardest targets (a step, as sharp as
    /// k makes it); the smooth exponential and hyperbolic weights fit at
    /// least as well, which the fidelity command checks. 0 when even k = 1
    /// does not.
    ///
    /// The bound grows with k, so the search is by bisection.
    pub fn max_k(&self, cap: u32) -> u32 {
        let passes = |k: u32| self.passes(k);
        if cap == 0 || !passes(1) {
            return 0;
        }
        if passes(cap) {
            return cap;
        }
        let (mut lo, mut hi) = (1u32, cap);
        while hi - lo > 1 {
            let mid = lo + (hi - lo) / 2;
            if passes(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        lo
    }

    /// The largest bound of the module docs over the horizon specs of
    /// [`Inverter::max_k`], at order k, with the library's regularization.
    pub fn worst_bound(&self, k: u32) -> f64 {
        match self.options.regularization {
            Regularization::Auto => self.auto_choice(k).1,
            r => self.worst_bound_with(k, r),
        }
    }

    fn worst_bound_with(&self, k: u32, reg: Regularization) -> f64 {
        horizon_targets(self.horizon, k)
            .iter()
            .map(|at| {
                let c = self.fit_with(reg, at);
                self.error_bound(&c, at)
            })
            .fold(0.0f64, f64::max)
    }
}

/// Most `(H, k)` pairs whose test targets [`horizon_targets`] keeps.
const TARGET_CACHE_ENTRIES: usize = 512;

/// The test targets of [`Inverter::max_k`] over τ = 1..H at order k: for
/// every horizon of [`test_horizons`], Lemma 1's weights at the fit's nodes.
/// They depend on (H, k) alone, not on the grid, and are what a new grid's
/// `max_k` spends most of its time on (Poisson tails at every node), so
/// they are computed once per (H, k) and kept (at most
/// 512 pairs, `TARGET_CACHE_ENTRIES`; the cache is emptied when full).
pub fn horizon_targets(horizon: usize, k: u32) -> std::sync::Arc<Vec<Vec<f64>>> {
    use std::collections::HashMap;
    use std::sync::{Arc, Mutex};
    type Targets = Mutex<HashMap<(usize, u32), Arc<Vec<Vec<f64>>>>>;
    static CACHE: OnceLock<Targets> = OnceLock::new();
    let cache = CACHE.get_or_init(|| Mutex::new(HashMap::new()));
    if let Some(t) = cache
        .lock()
        .ok()
        .and_then(|c| c.get(&(horizon, k)).cloned())
    {
        return t;
    }
    let nodes = fit_nodes(horizon);
    let targets: Arc<Vec<Vec<f64>>> = Arc::new(
        test_horizons(horizon)
            .into_iter()
            .map(|t| horizon_weights_at(&nodes, k, t))
            .collect(),
    );
    if let Ok(mut c) = cache.lock() {
        if c.len() >= TARGET_CACHE_ENTRIES {
            c.clear();
        }
        c.insert((horizon, k), Arc::clone(&targets));
    }
    targets
}

/// The horizons `T = 1.25^i ≤ H` that [`Inverter::max_k`] tests.
pub fn test_horizons(horizon: usize) -> Vec<f64> {
    let mut out = Vec::new();
    let mut t = 1.0f64;
    while t <= horizon as f64 {
        out.push(t);
        t *= 1.25;
    }
    out
}

/// `F_k(τ) = P[Poisson(kτ/T) ≤ k − 1]` (horizon T, paper Lemma 1) at `nodes`.
pub fn horizon_weights_at(nodes: &[usize], k: u32, t: f64) -> Vec<f64> {
    let k = k.max(1);
    nodes
        .iter()
        .map(|&tau| poisson_cdf_pair(u64::from(k) - 1, f64::from(k) * tau as f64 / t).0)
        .collect()
}

/// Node weights: the span of τ a node stands for (half the gaps to its
/// neighbours; the first and last add the half step beyond), divided by τ
/// for [`Weighting::LogTime`]; returned as square roots (row scalings).
fn node_weights(nodes: &[usize], weighting: Weighting) -> Vec<f64> {
    let n = nodes.len();
    (0..n)
        .map(|i| {
            let left = if i == 0 {
                0.5
            } else {
                (nodes[i] - nodes[i - 1]) as f64 / 2.0
            };
            let right = if i + 1 == n {
                0.5
            } else {
                (nodes[i + 1] - nodes[i]) as f64 / 2.0
            };
            let span = left + right;
            match weighting {
                Weighting::Uniform => span.sqrt(),
                Weighting::LogTime => (span / nodes[i] as f64).sqrt(),
            }
        })
        .collect()
}

/// Online Post (paper eq. 6): coefficients `c` on the samples `V_j` with
/// `Σ_j c_j V_j ≈ g̃_k(τ*)`, the k-th σ-derivative of `W = γV` at `k/τ*`
/// taken as `k!` times the divided difference on the k + 1 grid points
/// nearest to `k/τ*`. `None` when the grid has fewer than k + 1 points,
/// `k = 0` or `τ* ≤ 0`.
pub fn online_post_timeline(gammas: &[f64], k: u32, tau_star: f64) -> Option<Vec<f64>> {
    let m = gammas.len();
    let kk = usize::try_from(k).ok()?;
    if k == 0 || kk + 1 > m || !(tau_star > 0.0 && tau_star.is_finite()) {
        return None;
    }
    // σ increasing.
    let mut sigma: Vec<(f64, usize)> = gammas
        .iter()
        .enumerate()
        .map(|(j, g)| (-g.ln(), j))
        .collect();
    sigma.sort_by(|a, b| a.0.total_cmp(&b.0));
    let s0 = f64::from(k) / tau_star;
    // The window of k + 1 consecutive points whose farthest point is nearest.
    let mut best = 0usize;
    let mut best_reach = f64::INFINITY;
    for start in 0..=(m - kk - 1) {
        let reach = (s0 - sigma[start].0)
            .abs()
            .max((sigma[start + kk].0 - s0).abs());
        if reach < best_reach {
            best_reach = reach;
            best = start;
        }
    }
    let window = &sigma[best..=best + kk];
    // (−1)^k (k/τ*)^{k+1} · Σ_i W_i / Π_{l≠i}(σ_i − σ_l), W_i = γ_i V_i.
    let ln_front = f64::from(k + 1) * s0.ln();
    let mut c = vec![0.0; m];
    for (i, &(si, j)) in window.iter().enumerate() {
        let mut ln_den = 0.0;
        let mut negative = k % 2 == 1;
        for (l, &(sl, _)) in window.iter().enumerate() {
            if l != i {
                let d = si - sl;
                ln_den += d.abs().ln();
                if d < 0.0 {
                    negative = !negative;
                }
            }
        }
        let mag = (ln_front - ln_den - si).exp();
        c[j] = if negative { -mag } else { mag };
    }
    Some(c)
}

/// Online Post values: `Σ_{τ*=1}^{H} f(τ*) g̃_k(τ*)` with g̃ from
/// [`online_post_timeline`] and `f_exact[τ* − 1] = f(τ*)` (the weights of
/// `k = "exact"`), as coefficients on the samples. `None` as for the
/// timeline.
pub fn online_post_weights(gammas: &[f64], k: u32, f_exact: &[f64]) -> Option<Vec<f64>> {
    let mut c = vec![0.0; gammas.len()];
    for (i, &f) in f_exact.iter().enumerate() {
        if f != 0.0 {
            let d = online_post_timeline(gammas, k, (i + 1) as f64)?;
            for (cj, dj) in c.iter_mut().zip(d) {
                *cj += f * dj;
            }
        }
    }
    if f_exact.iter().all(|&f| f == 0.0) && online_post_timeline(gammas, k, 1.0).is_none() {
        return None;
    }
    Some(c)
}
