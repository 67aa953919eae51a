//! Post-k weights: `F_k(τ) = E[f(τ/U)]`, `U ~ Gamma(shape k, rate k)`
//! (reference §2), so that `V_{f,k}(s) = Σ_τ g(τ) F_k(τ)`; and the impulse
//! response `Φ_k(τ, τ*)` that gives the Post-k timeline.
//!
//! Methods, with `T* = τ/U` the distorted arrival time and
//! `S(b) = P[T* > b] = P[U < τ/b] = P[Poisson(kτ/b) ≥ k]`:
//!
//! - horizon T (after a deadline D: `min(T, D)`): `F = 1 − S(T) =
//!   P[Poisson(kτ/T) ≤ k − 1]` (paper Lemma 1); T = 0 gives 0.
//! - window (a, b] (b cut at D): `F = S(a) − S(b)` (Lemmas 2 and 3); 0 when
//!   b ≤ a.
//! - piecewise: on each linear piece `f = α + βτ*` over `(lo, hi]`,
//!   `E[f(T*); T* ∈ (lo, hi]] = α (S(lo) − S(hi)) + β (M(lo) − M(hi))` with
//!   `M(b) = E[T*; T* > b] = τ·E[U⁻¹; U < τ/b] = τ·k/(k−1)·P[Gamma(k−1, rate
//!   k) < τ/b]` for k ≥ 2, and for k = 1 (where `E[U⁻¹]` diverges)
//!   `M(lo) − M(hi) = τ (E₁(τ/hi) − E₁(τ/lo))`. The first value is held on
//!   `(0, x₀]`, the last on `(x_last, ∞)`; parts at τ* < 0 (after shifting)
//!   are dropped and everything is cut at the deadline. Tail probabilities
//!   are shared between neighbouring pieces, set to 0 or 1 where a Chernoff
//!   bound puts them within e^{−42} of it, and a steep, narrow piece (where
//!   the closed form would cancel) is integrated directly against
//!   `Φ_k(τ, ·)`, the density of T*, by Gauss–Legendre.
//! - exponential and hyperbolic: quadrature in `v = ln u` of
//!   `exp(L(v))`, `L(v) = ln p_V(v) + ln f(τe^{−v})`, where
//!   `p_V(v) = √(k/2π)·e^{−δ(k)}·e^{−k(e^v − 1 − v)}` is the density of
//!   `ln U` (δ = Stirling's error; this form has no large cancelling terms
//!   at k = 1000). L is strictly concave for both shapes, so its mode is
//!   found by safeguarded Newton and the integrand decreases monotonically on
//!   either side; composite 10-point Gauss–Legendre panels, each about two
//!   local standard deviations `1/√(−L'')` wide, are laid outward from the
//!   mode until L has fallen 40 below its peak. With a deadline D the domain
//!   is `v ≥ ln(τ/D)` and that point is a panel edge.
//! - mixture: `Σ w·F_term`.
//! - `k = "exact"` (U ≡ 1): `F(τ) = f(τ)·[τ ≤ D]`.

use super::discount::{Discount, Order, MAX_K};
use super::special::{exp_integral_e1, ln_poisson_pmf, poisson_cdf_pair, stirling_error};
use std::f64::consts::PI;
use std::sync::OnceLock;

/// `F(τ)` for `τ = 1..=horizon` (entry `τ − 1`), for discount `d` at order `k`.
///
/// # Examples
///
/// The horizon spec has the closed form of the paper's Lemma 1,
/// `F_k(τ) = P[Poisson(kτ/T) ≤ k − 1]`; at k = 30, T = 40 the paper gives
/// F(25) = 0.98994919, F(40) = 0.47571699 and F(100) = 1.1612e-9:
///
/// ```
/// use fechner::maths::discount::{Discount, Order};
/// use fechner::maths::weights::weights;
///
/// let horizon = Discount::Horizon { steps: 40.0, deadline: None };
/// let f = weights(&horizon, Order::post(30)?, 100);
/// assert!((f[24] - 0.98994919).abs() < 5e-9);
/// assert!((f[39] - 0.47571699).abs() < 5e-9);
/// assert!((f[99] - 1.1612e-9).abs() < 5e-14);
/// // k = "exact" is the undistorted indicator of τ ≤ T.
/// let exact = weights(&horizon, Order::Exact, 100);
/// assert_eq!((exact[39], exact[40]), (1.0, 0.0));
/// # Ok::<(), fechner::maths::InputError>(())
/// ```
pub fn weights(d: &Discount, k: Order, horizon: usize) -> Vec<f64> {
    let mut out = vec![0.0; horizon];
    weights_into(d, k, &mut out);
    out
}

/// Fills `out[τ − 1] = F(τ)` for `τ = 1..=out.len()`.
///
/// Any spec, including shifted ones (negative window ends or piecewise
/// points), gives finite values in `[0, max f]` up to rounding.
pub fn weights_into(d: &Discount, k: Order, out: &mut [f64]) {
    // Never stopped: the computation runs to its end.
    let _complete = weights_into_until(d, k, out, &|| false);
}

/// Asked for weights that were no longer wanted: `stop` answered `true`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Stopped;

/// [`weights`], asking `stop` every few τ of the costly kinds (quadrature:
/// exponential and hyperbolic shapes, and mixtures of them) whether the
/// result is still wanted, and giving up if not: a request past its deadline
/// or whose client went away stops within one check's work (64 τ of one
/// quadrature, well under a millisecond).
///
/// # Errors
/// [`Stopped`] when `stop` said so.
pub fn weights_until(
    d: &Discount,
    k: Order,
    horizon: usize,
    stop: &dyn Fn() -> bool,
) -> Result<Vec<f64>, Stopped> {
    let mut out = vec![0.0; horizon];
    weights_into_until(d, k, &mut out, stop)?;
    Ok(out)
}

/// τ between two questions to `stop`.
const STOP_EVERY: usize = 64;

fn weights_into_until(
    d: &Discount,
    k: Order,
    out: &mut [f64],
    stop: &dyn Fn() -> bool,
) -> Result<(), Stopped> {
    match k {
        Order::Exact => {
            for (i, o) in out.iter_mut().enumerate() {
                *o = exact_value(d, (i + 1) as f64);
            }
            Ok(())
        }
        Order::Post(k) => post_into(d, k.get(), out, stop),
    }
}

/// How much work the weights of `d` at `k` over `horizon` are, in units of
/// one quadrature at one τ (about a microsecond); the closed forms count
/// an eighth of that per τ.
pub fn cost(d: &Discount, k: Order, horizon: usize) -> usize {
    fn quadratures(d: &Discount) -> usize {
        match d {
            Discount::Exponential { .. } | Discount::Hyperbolic { .. } => 1,
            Discount::Mixture { terms } => terms.iter().map(|(_, t)| quadratures(t)).sum(),
            _ => 0,
        }
    }
    match k {
        Order::Exact => horizon / 8,
        Order::Post(_) => horizon.saturating_mul(quadratures(d)).max(horizon / 8),
    }
}

/// `Φ_k(τ, τ*) = (1/τ) · k^{k+1}/k! · (τ/τ*)^{k+1} · e^{−kτ/τ*}`, computed in
/// logs so that k = 1000 does not overflow. Zero for τ* ≤ 0.
///
/// Written as `Φ = (k/τ*)·P[Poisson(ku) = k]`, `u = τ/τ*`, with the Poisson
/// probability in Loader's form `exp(−δ(k) − bd0(k, ku))/√(2πk)`.
pub fn impulse_response(k: u32, tau: f64, tau_star: f64) -> f64 {
    ImpulseKernel::new(k, tau_star).map_or(0.0, |kern| kern.at(tau))
}

/// `g̃_k(τ*) = Σ_{τ=1}^{H} g[τ − 1]·Φ_k(τ, τ*)`, `H = g.len()`: the Post-k
/// timeline of an exact timeline `g` at `τ*` (0 for τ* ≤ 0 or k = 0).
pub fn post_timeline(k: u32, g: &[f64], tau_star: f64) -> f64 {
    let Some(kern) = ImpulseKernel::new(k, tau_star) else {
        return 0.0;
    };
    g.iter()
        .enumerate()
        .filter(|(_, &gi)| gi != 0.0)
        .map(|(i, &gi)| gi * kern.at((i + 1) as f64))
        .sum()
}

/// `Φ_k(·, τ*)` with its τ-independent parts precomputed.
struct ImpulseKernel {
    k: f64,
    /// `k/τ*`.
    rate: f64,
    /// `ln(k/τ*) − δ(k) − ½ ln(2πk)`.
    ln_front: f64,
}

impl ImpulseKernel {
    fn new(k: u32, tau_star: f64) -> Option<ImpulseKernel> {
        if k == 0 || tau_star.is_nan() || tau_star <= 0.0 {
            return None;
        }
        let kf = f64::from(k);
        let rate = kf / tau_star;
        Some(ImpulseKernel {
            k: kf,
            rate,
            ln_front: rate.ln() - stirling_error(u64::from(k)) - 0.5 * (2.0 * PI * kf).ln(),
        })
    }

    fn at(&self, tau: f64) -> f64 {
        if tau.is_nan() || tau <= 0.0 || tau.is_infinite() {
            return 0.0;
        }
        (self.ln_front - super::special::bd0(self.k, self.rate * tau)).exp()
    }
}

/// `f(τ)·[τ ≤ D]`: the weight on the undistorted timeline.
fn exact_value(d: &Discount, tau: f64) -> f64 {
    let within = |dl: &Option<f64>| dl.is_none_or(|dl| tau <= dl);
    match d {
        Discount::Exponential { gamma, deadline } => {
            if within(deadline) {
                gamma.powf(tau)
            } else {
                0.0
            }
        }
        Discount::Hyperbolic {
            rate,
            power,
            deadline,
        } => {
            if within(deadline) {
                (-power * (rate * tau).ln_1p()).exp()
            } else {
                0.0
            }
        }
        Discount::Horizon { steps, deadline } => {
            if tau <= *steps && within(deadline) {
                1.0
            } else {
                0.0
            }
        }
        Discount::Window { from, to, deadline } => {
            let below_end = to.is_none_or(|b| tau <= b);
            if tau > *from && below_end && within(deadline) {
                1.0
            } else {
                0.0
            }
        }
        Discount::Piecewise { points, deadline } => {
            if within(deadline) {
                piecewise_value(points, tau)
            } else {
                0.0
            }
        }
        Discount::Mixture { terms } => terms.iter().map(|(w, t)| w * exact_value(t, tau)).sum(),
    }
}

/// The piecewise-linear `f(τ*)`: first value held before the first point,
/// last value after the last, linear in between.
fn piecewise_value(points: &[(f64, f64)], x: f64) -> f64 {
    let (Some(&(x0, f0)), Some(&(xl, fl))) = (points.first(), points.last()) else {
        return 0.0;
    };
    if x <= x0 {
        return f0;
    }
    if x >= xl {
        return fl;
    }
    // First index whose τ* is ≥ x; 1 ≤ i < len here.
    let i = points.partition_point(|&(xi, _)| xi < x);
    let (xa, fa) = points[i - 1];
    let (xb, fb) = points[i];
    // The fraction first: (fb − fa)·(x − xa) alone may overflow.
    fa + (fb - fa) * ((x - xa) / (xb - xa))
}

/// Fills `out` with `F_k` for integer `k ≥ 1`, unless `stop` says to give up.
fn post_into(
    d: &Discount,
    k: u32,
    out: &mut [f64],
    stop: &dyn Fn() -> bool,
) -> Result<(), Stopped> {
    match d {
        Discount::Horizon { steps, deadline } => {
            let end = deadline.map_or(*steps, |dl| steps.min(dl));
            window_into(0.0, end, k, out);
        }
        Discount::Window { from, to, deadline } => {
            let end = match (to, deadline) {
                (Some(b), Some(dl)) => b.min(*dl),
                (Some(b), None) => *b,
                (None, Some(dl)) => *dl,
                (None, None) => f64::INFINITY,
            };
            window_into(*from, end, k, out);
        }
        Discount::Piecewise { points, deadline } => {
            piecewise_into(points, deadline.unwrap_or(f64::INFINITY), k, out);
        }
        Discount::Exponential { gamma, deadline } => {
            let sigma = -gamma.ln();
            quadrature_into(Shape::Exponential { sigma }, *deadline, k, out, stop)?;
        }
        Discount::Hyperbolic {
            rate,
            power,
            deadline,
        } => {
            quadrature_into(
                Shape::Hyperbolic {
                    rate: *rate,
                    power: *power,
                },
                *deadline,
                k,
                out,
                stop,
            )?;
        }
        Discount::Mixture { terms } => {
            out.fill(0.0);
            let mut scratch = vec![0.0; out.len()];
            for (w, term) in terms {
                if *w == 0.0 {
                    continue;
                }
                post_into(term, k, &mut scratch, stop)?;
                for (o, s) in out.iter_mut().zip(&scratch) {
                    *o += w * s;
                }
            }
        }
    }
    Ok(())
}

/// `S(b) = P[T* > b] = P[Poisson(kτ/b) ≥ k]` and its complement, as
/// `(P[T* ≤ b], P[T* > b])`; `b ≤ 0` gives `(0, 1)`, `b = ∞` gives `(1, 0)`.
fn tail_pair(k: u32, tau: f64, b: f64) -> (f64, f64) {
    if b <= 0.0 {
        return (0.0, 1.0);
    }
    poisson_cdf_pair(u64::from(k) - 1, f64::from(k) * tau / b)
}

/// [`tail_pair`] that skips the Poisson sum where `x = kτ/b` lies outside
/// `(x_lo, x_hi)` of [`saturation_bounds`]: there the pair is within e^{−42}
/// of `(1, 0)` (x ≤ x_lo) or `(0, 1)` (x ≥ x_hi). One τ at a time: the
/// oracle that [`tail_pairs`], which the weights use, is held to bit for bit.
#[cfg(test)]
fn saturated_tail_pair(k: u32, tau: f64, b: f64, (x_lo, x_hi): (f64, f64)) -> (f64, f64) {
    if b <= 0.0 {
        return (0.0, 1.0);
    }
    let x = f64::from(k) * tau / b;
    if x <= x_lo {
        (1.0, 0.0)
    } else if x >= x_hi {
        (0.0, 1.0)
    } else if let Some(below) = poisson_cdf_horner(k - 1, x) {
        (below, 1.0 - below)
    } else {
        poisson_cdf_pair(u64::from(k) - 1, x)
    }
}

/// Largest n for which [`poisson_cdf_horner`] answers: 1/n! stays a normal
/// f64 and `Σ xⁱ/i!` ≤ eˣ cannot overflow for the x it is used at.
const HORNER_MAX_N: u32 = 160;

/// `1/i!` for i = 0..=[`HORNER_MAX_N`].
fn inverse_factorials() -> &'static [f64] {
    static INV_FACTORIAL: OnceLock<Vec<f64>> = OnceLock::new();
    INV_FACTORIAL.get_or_init(|| {
        let mut t = Vec::with_capacity(HORNER_MAX_N as usize + 1);
        let mut f = 1.0f64;
        for i in 0..=HORNER_MAX_N {
            if i > 0 {
                f /= f64::from(i);
            }
            t.push(f);
        }
        t
    })
}

/// Whether [`poisson_cdf_horner`] answers at `x`.
fn horner_domain(x: f64) -> bool {
    x > 0.0 && x <= 600.0
}

/// `P[Poisson(x) ≤ n] = e^{−x} Σ_{i≤n} xⁱ/i!` by Horner's rule on a table of
/// 1/i!: n + 1 multiply-adds and one exp, against a tail sum whose every
/// term needs a division. (Plain `a·x + c`, not `mul_add`: without FMA in
/// the target's baseline, `mul_add` is a call into a software fma, which
/// made it the most expensive part of new weights.) All terms are positive,
/// so the result has a relative error of a few n·ε, about 1e-14 absolute at
/// worst: the accuracy the window weights need (differences of values near
/// 1). `None` for n above [`HORNER_MAX_N`] or x outside (0, 600].
fn poisson_cdf_horner(n: u32, x: f64) -> Option<f64> {
    if n > HORNER_MAX_N || !horner_domain(x) {
        return None;
    }
    let coeffs = inverse_factorials().get(..=n as usize)?;
    let sum = coeffs.iter().rev().fold(0.0f64, |acc, &c| acc * x + c);
    Some((sum * (-x).exp()).clamp(0.0, 1.0))
}

/// Points [`poisson_cdf_horner_lanes`] takes at once.
const LANES: usize = 8;

/// [`poisson_cdf_horner`] at [`LANES`] points at once, with `coeffs` its
/// table up to n ≤ [`HORNER_MAX_N`]: independent chains of multiply-adds
/// keep the FPU busy where one chain waits on each step's latency. Each
/// lane does exactly the scalar operations, so the results are the same
/// bits. Lanes outside the domain are computed at x = 1 and must be
/// discarded by the caller.
fn poisson_cdf_horner_lanes(coeffs: &[f64], xs: [f64; LANES]) -> [f64; LANES] {
    let xs = xs.map(|x| if horner_domain(x) { x } else { 1.0 });
    let mut acc = [0.0f64; LANES];
    for &c in coeffs.iter().rev() {
        for (a, &x) in acc.iter_mut().zip(&xs) {
            *a = *a * x + c;
        }
    }
    let mut out = [0.0; LANES];
    for ((o, a), x) in out.iter_mut().zip(acc).zip(xs) {
        *o = (a * (-x).exp()).clamp(0.0, 1.0);
    }
    out
}

/// `(P[T* ≤ b], P[T* > b])` for τ = 1..=n, as `saturated_tail_pair` gives
/// them one by one: saturated where `kτ/b` is outside `(x_lo, x_hi)`, the
/// Horner sum [`LANES`] τ at a time where it applies, the tail sums elsewhere.
fn tail_pairs(k: u32, b: f64, (x_lo, x_hi): (f64, f64), n: usize) -> Vec<(f64, f64)> {
    if b <= 0.0 {
        return vec![(0.0, 1.0); n];
    }
    let kf = f64::from(k);
    let mut pairs = vec![(0.0, 1.0); n];
    let mut pending: Vec<(usize, f64)> = Vec::new();
    for (i, p) in pairs.iter_mut().enumerate() {
        let x = kf * ((i + 1) as f64) / b;
        if x <= x_lo {
            *p = (1.0, 0.0);
        } else if x >= x_hi {
            *p = (0.0, 1.0);
        } else {
            pending.push((i, x));
        }
    }
    let exact = |x: f64| match poisson_cdf_horner(k - 1, x) {
        Some(below) => (below, 1.0 - below),
        None => poisson_cdf_pair(u64::from(k) - 1, x),
    };
    let coeffs = (k - 1 <= HORNER_MAX_N)
        .then(|| inverse_factorials().get(..k as usize))
        .flatten();
    let mut chunks = pending.chunks_exact(LANES);
    if let Some(coeffs) = coeffs {
        for chunk in chunks.by_ref() {
            let mut xs = [1.0; LANES];
            for (x, &(_, cx)) in xs.iter_mut().zip(chunk) {
                *x = cx;
            }
            let below = poisson_cdf_horner_lanes(coeffs, xs);
            for (&(i, x), b) in chunk.iter().zip(below) {
                if let Some(p) = pairs.get_mut(i) {
                    *p = if horner_domain(x) {
                        (b, 1.0 - b)
                    } else {
                        exact(x)
                    };
                }
            }
        }
    }
    // What the lanes did not take: the remainder, or all of it for k > 161.
    let rest = if coeffs.is_some() {
        chunks.remainder()
    } else {
        &pending[..]
    };
    for &(i, x) in rest {
        if let Some(p) = pairs.get_mut(i) {
            *p = exact(x);
        }
    }
    pairs
}

/// `F = P[a < T* ≤ b]` for every τ; zero when `b ≤ max(a, 0)`.
///
/// `P[T* ≤ b]` falls with τ, and once `kτ/b` passes x_hi of
/// [`saturation_bounds`] it is below e^{−42}, and so is F, from there to H:
/// the rest is 0 without evaluating it. Where `kτ/b` (and `kτ/a`) are below
/// x_lo, the Poisson sums are skipped too. A horizon T ≪ H, or T ≫ H, costs
/// far less than H tail sums.
fn window_into(a: f64, b: f64, k: u32, out: &mut [f64]) {
    let a = a.max(0.0);
    if b.is_nan() || b <= a {
        out.fill(0.0);
        return;
    }
    let bounds = saturation_bounds_cached(k);
    let kf = f64::from(k);
    // τ from `active + 1` on have kτ/b ≥ x_hi: F is 0 there.
    let active = if b.is_finite() {
        (0..out.len())
            .position(|i| kf * ((i + 1) as f64) / b >= bounds.1)
            .unwrap_or(out.len())
    } else {
        out.len()
    };
    let at_b = tail_pairs(k, b, bounds, active);
    let at_a = tail_pairs(k, a, bounds, active);
    for ((o, &(below_b, above_b)), &(below_a, above_a)) in out.iter_mut().zip(&at_b).zip(&at_a) {
        // P[T* ≤ b] − P[T* ≤ a] = P[T* > a] − P[T* > b]; take the pair of
        // smaller magnitude for the better absolute accuracy.
        let v = if below_b <= 0.5 {
            below_b - below_a
        } else {
            above_a - above_b
        };
        *o = v.clamp(0.0, 1.0);
    }
    if let Some(rest) = out.get_mut(active..) {
        rest.fill(0.0);
    }
}

/// One linear piece `f = f_lo + β (τ* − lo)` on `(nodes[lo], nodes[hi]]`.
struct Piece {
    lo: usize,
    hi: usize,
    f_lo: f64,
    beta: f64,
}

/// A sloped piece is integrated directly, `∫ f(τ*) Φ_k(τ, τ*) dτ*` by
/// Gauss–Legendre, when the closed form would lose digits to cancellation
/// and the piece is narrow enough for the rule. The closed form's rounding
/// error is about `2e-16·|β|·(τ·k/(k−1) + hi)` (differences of tail
/// probabilities of absolute accuracy ~1e-16, scaled by the first moment);
/// the direct route is taken when that factor `|β|·(τ·k/(k−1) + hi)`
/// exceeds `CANCELLATION_RISK`...
const CANCELLATION_RISK: f64 = 1e3;
/// ...and the piece's width times the largest log-slope of `Φ_k(τ, ·)` on
/// it, `(k + 1)/lo + kτ/lo²`, is at most this (the integrand is then a line
/// times a function that changes by at most e^4: the 16-point rule is exact
/// to rounding).
const NARROW_PIECE: f64 = 4.0;

/// Piecewise weights: the pieces of reference §3 cut to `(0, end]`, each
/// integrated in closed form (see the module notes), narrow ones directly.
fn piecewise_into(points: &[(f64, f64)], end: f64, k: u32, out: &mut [f64]) {
    out.fill(0.0);
    let (Some(&(x0, f0)), Some(&(xl, fl))) = (points.first(), points.last()) else {
        return;
    };
    // (lo, hi, f(lo), β) in τ*, before cutting; f = f(lo) + β(τ* − lo).
    let mut raw: Vec<(f64, f64, f64, f64)> = Vec::with_capacity(points.len() + 1);
    raw.push((f64::NEG_INFINITY, x0, f0, 0.0));
    for w in points.windows(2) {
        let ((xa, fa), (xb, fb)) = (w[0], w[1]);
        let beta = (fb - fa) / (xb - xa);
        if beta.is_finite() {
            raw.push((xa, xb, fa, beta));
        } else {
            // A jump across a gap too small for f64 slopes: its mean value
            // is exact to within max f times the (vanishing) mass there.
            raw.push((xa, xb, 0.5 * fa + 0.5 * fb, 0.0));
        }
    }
    raw.push((xl, f64::INFINITY, fl, 0.0));

    let mut nodes: Vec<f64> = Vec::with_capacity(raw.len() + 1);
    let mut pieces: Vec<Piece> = Vec::with_capacity(raw.len());
    let node_index = |x: f64, nodes: &mut Vec<f64>| -> usize {
        if nodes.last() != Some(&x) {
            nodes.push(x);
        }
        nodes.len() - 1
    };
    for (lo, hi, f_at, beta) in raw {
        let cut_lo = lo.max(0.0);
        let cut_hi = hi.min(end);
        if cut_hi.is_nan() || cut_hi <= cut_lo {
            continue;
        }
        // The value at the cut lower end (the line moved along if τ* < 0
        // was cut away).
        let f_lo = if beta == 0.0 {
            f_at
        } else {
            f_at + beta * (cut_lo - lo)
        };
        if f_lo == 0.0 && beta == 0.0 {
            continue;
        }
        let lo_i = node_index(cut_lo, &mut nodes);
        let hi_i = node_index(cut_hi, &mut nodes);
        pieces.push(Piece {
            lo: lo_i,
            hi: hi_i,
            f_lo,
            beta,
        });
    }
    if pieces.is_empty() {
        return;
    }
    let need_moment = pieces.iter().any(|p| p.beta != 0.0);
    let kf = f64::from(k);
    let (gl_x, gl_w) = gauss_legendre();
    // Per node b: P[T* ≤ b], P[T* > b], and for the first moment either
    // the (k − 2) Poisson pair at kτ/b (k ≥ 2) or E₁(τ/b) (k = 1).
    let mut below = vec![0.0; nodes.len()];
    let mut above = vec![0.0; nodes.len()];
    let mut m_below = vec![0.0; nodes.len()];
    let mut m_above = vec![0.0; nodes.len()];
    let (x_lo, x_hi) = saturation_bounds(k);
    for (i, o) in out.iter_mut().enumerate() {
        let tau = (i + 1) as f64;
        // Nodes with kτ/b above x_hi (b small) have T* > b almost surely,
        // those with kτ/b below x_lo (b large) T* ≤ b; only those between
        // need the Poisson sums.
        let b_first = kf * tau / x_hi;
        let b_last = if x_lo > 0.0 {
            kf * tau / x_lo
        } else {
            f64::INFINITY
        };
        for (j, &b) in nodes.iter().enumerate() {
            if b < b_first || b > b_last {
                let saturated = if b < b_first { (0.0, 1.0) } else { (1.0, 0.0) };
                (below[j], above[j]) = saturated;
                if need_moment {
                    (m_below[j], m_above[j]) = if k == 1 {
                        // E₁(τ/b) < e^{−42} when τ/b > 42 (b < b_first).
                        moment_pair(k, tau, if b < b_first { 0.0 } else { b }, 0.0, 0.0)
                    } else {
                        saturated
                    };
                }
                continue;
            }
            let (p, q) = tail_pair(k, tau, b);
            below[j] = p;
            above[j] = q;
            if need_moment {
                let (mp, mq) = moment_pair(k, tau, b, p, q);
                m_below[j] = mp;
                m_above[j] = mq;
            }
        }
        let mut total = 0.0;
        for p in &pieces {
            let (lo, hi) = (nodes[p.lo], nodes[p.hi]);
            let moment_scale = if k == 1 { tau } else { tau * kf / (kf - 1.0) };
            if p.beta.abs() * (moment_scale + hi) > CANCELLATION_RISK && lo > 0.0 && hi.is_finite()
            {
                let slope = (kf + 1.0) / lo + kf * tau / (lo * lo);
                if (hi - lo) * slope <= NARROW_PIECE {
                    let half = 0.5 * (hi - lo);
                    let mid = 0.5 * (hi + lo);
                    let mut s = 0.0;
                    for (t, w) in gl_x.iter().zip(gl_w) {
                        let x = mid + half * t;
                        s += w * (p.f_lo + p.beta * (x - lo)) * impulse_response(k, tau, x);
                    }
                    total += s * half;
                    continue;
                }
            }
            // P[lo < T* ≤ hi], from whichever tail pair is smaller.
            let mass = if below[p.hi] <= 0.5 {
                below[p.hi] - below[p.lo]
            } else {
                above[p.lo] - above[p.hi]
            };
            total += p.f_lo * mass;
            if p.beta != 0.0 {
                // E[T*; lo < T* ≤ hi] − lo·P[lo < T* ≤ hi].
                let first = if k == 1 {
                    tau * (m_below[p.hi] - m_below[p.lo])
                } else {
                    let c = tau * kf / (kf - 1.0);
                    if m_below[p.hi] <= 0.5 {
                        c * (m_below[p.hi] - m_below[p.lo])
                    } else {
                        c * (m_above[p.lo] - m_above[p.hi])
                    }
                };
                total += p.beta * (first - lo * mass);
            }
        }
        *o = total.max(0.0);
    }
}

/// Log-size of a negligible tail: e^{−42} ≈ 6e-19.
const NEGLIGIBLE_LOG: f64 = 42.0;

/// `(x_lo, x_hi)` for `N ~ Poisson(x)`, n = k − 1: for x ≥ x_hi,
/// `P[N ≤ n] ≤ e^{−42}`; for x ≤ x_lo, `P[N ≥ n] ≤ e^{−42}` (so both
/// `P[N > n]` and `P[N = n]` are negligible). By the Chernoff bounds
/// `P[N ≤ a] ≤ e^{−bd0(a, x)}` (x > a) and `P[N ≥ a] ≤ e^{−bd0(a, x)}`
/// (x < a), solved for `bd0(n, x) = 42` by bisection. x_lo = 0 when there is
/// no such x (n = 0).
fn saturation_bounds(k: u32) -> (f64, f64) {
    saturation_bounds_cached(k)
}

/// [`saturation_bounds`], worked out once per k up to [`MAX_K`] (a bisection
/// of 400 `bd0` evaluations, too dear to repeat per request).
fn saturation_bounds_cached(k: u32) -> (f64, f64) {
    const CACHED: usize = MAX_K as usize + 1;
    static TABLE: [OnceLock<(f64, f64)>; CACHED] = [const { OnceLock::new() }; CACHED];
    match TABLE.get(k as usize) {
        Some(cell) => *cell.get_or_init(|| compute_saturation_bounds(k)),
        None => compute_saturation_bounds(k),
    }
}

fn compute_saturation_bounds(k: u32) -> (f64, f64) {
    let n = f64::from(k) - 1.0;
    let solve = |mut inside: f64, mut outside: f64| {
        for _ in 0..200 {
            let mid = 0.5 * (inside + outside);
            if super::special::bd0(n, mid) >= NEGLIGIBLE_LOG {
                outside = mid;
            } else {
                inside = mid;
            }
        }
        outside
    };
    // Above n: bd0 grows without bound; n + 42 + 20√(n + 1) is past it.
    let x_hi = solve(
        n.max(1e-300),
        n + NEGLIGIBLE_LOG + 20.0 * (n + 1.0).sqrt() + 1.0,
    );
    let x_lo = if n == 0.0 || super::special::bd0(n, 0.0) < NEGLIGIBLE_LOG {
        0.0
    } else {
        solve(n, 0.0)
    };
    (x_lo, x_hi)
}

/// For the first moment of `T*` over pieces ending at node b:
/// k ≥ 2: `(P[G ≥ τ/b], P[G < τ/b])` with `G ~ Gamma(k − 1, rate k)`, i.e.
/// the (k − 2) Poisson pair at x = kτ/b, so that
/// `E[T*; T* > b] = τ·k/(k−1)·P[G < τ/b]`. It is obtained from the (k − 1)
/// pair `(below, above)` at the same x by
/// `P[N ≤ k − 2] = P[N ≤ k − 1] − P[N = k − 1]` (absolute accuracy is what
/// the differences need). b ≤ 0 gives `(0, 1)`, b = ∞ gives `(1, 0)`.
/// k = 1: `(E₁(τ/b), 0)`, with `E[T*; lo < T* ≤ hi] = τ (E₁(τ/hi) −
/// E₁(τ/lo))`; b ≤ 0 gives E₁(∞) = 0 and b = ∞ (never the end of a sloped
/// piece) gives +∞.
fn moment_pair(k: u32, tau: f64, b: f64, below: f64, above: f64) -> (f64, f64) {
    if k == 1 {
        if b <= 0.0 {
            return (0.0, 0.0);
        }
        return (exp_integral_e1(tau / b), 0.0);
    }
    if b <= 0.0 {
        return (0.0, 1.0);
    }
    if b.is_infinite() {
        return (1.0, 0.0);
    }
    let pmf = ln_poisson_pmf(u64::from(k) - 1, f64::from(k) * tau / b).exp();
    ((below - pmf).max(0.0), (above + pmf).min(1.0))
}

/// The smooth discount shapes integrated by quadrature.
#[derive(Clone, Copy)]
enum Shape {
    /// `f = e^{−σ τ*}`.
    Exponential { sigma: f64 },
    /// `f = (1 + rate·τ*)^{−power}`.
    Hyperbolic { rate: f64, power: f64 },
}

/// Gauss–Legendre points per panel.
const GL_POINTS: usize = 16;
/// Panel width in local standard deviations `1/√(−L'')`.
const PANEL_SDS: f64 = 5.0;
/// Widest panel in v.
const PANEL_MAX: f64 = 4.0;
/// Nodes and panels are laid until the log-integrand is this far below its
/// peak (e^{−38} ≈ 3e-17; the tail beyond, log-concave, is smaller still).
const LOG_CUTOFF: f64 = 38.0;
/// Guard on the number of panels or nodes on each side of the mode.
const MAX_STEPS: usize = 100_000;

/// Trapezoid step, in standard deviations `1/√(−L''(mode))`, for order k.
///
/// The trapezoid rule on ℝ converges geometrically in the width of the strip
/// around the real axis where the integrand stays analytic and bounded; for
/// the density of ln U that strip narrows like 1/√k while the standard
/// deviation does too, except for small k where |Im v| < π/2 caps it, hence
/// the finer steps there. The steps below are one notch finer than the
/// coarsest that kept the error under 1e-15 against 20-point Gauss–Legendre
/// panels half a standard deviation wide (over exponential σ from 1e-3 to
/// 0.7, hyperbolic rates 0.01 to 1 and powers 0.3 to 2.5, τ from 1 to 10⁴);
/// the unit test `quadrature_matches_a_fine_reference` holds them to it over
/// a wider range.
fn trapezoid_step(k: u32) -> f64 {
    match k {
        0..=1 => 0.17,
        2 => 0.25,
        3..=4 => 0.3,
        5..=9 => 0.4,
        10..=29 => 0.45,
        30..=99 => 0.55,
        _ => 0.6,
    }
}

/// Nodes and weights of `GL_POINTS`-point Gauss–Legendre quadrature on
/// [−1, 1], by Newton's method on the Legendre recurrence.
fn gauss_legendre() -> &'static (Vec<f64>, Vec<f64>) {
    static RULE: OnceLock<(Vec<f64>, Vec<f64>)> = OnceLock::new();
    RULE.get_or_init(|| gauss_legendre_rule(GL_POINTS))
}

/// The `n`-point Gauss–Legendre rule on [−1, 1]: nodes (the roots of P_n,
/// by Newton's method on the three-term recurrence from the first guesses
/// `cos(π(i + ¾)/(n + ½))`) and weights `2/((1 − x²) P_n'(x)²)`.
fn gauss_legendre_rule(n: usize) -> (Vec<f64>, Vec<f64>) {
    {
        let mut x = vec![0.0; n];
        let mut w = vec![0.0; n];
        for i in 0..n {
            // Chebyshev-like first guess for the i-th root.
            let mut z = (PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
            let mut dp = 1.0;
            for _ in 0..100 {
                let (mut p0, mut p1) = (1.0_f64, z);
                for j in 2..=n {
                    let jf = j as f64;
                    let p2 = ((2.0 * jf - 1.0) * z * p1 - (jf - 1.0) * p0) / jf;
                    p0 = p1;
                    p1 = p2;
                }
                // p1 = P_n(z), p0 = P_{n−1}(z).
                dp = n as f64 * (z * p1 - p0) / (z * z - 1.0);
                let dz = p1 / dp;
                z -= dz;
                if dz.abs() < 1e-16 {
                    break;
                }
            }
            x[i] = z;
            w[i] = 2.0 / ((1.0 - z * z) * dp * dp);
        }
        (x, w)
    }
}

/// `L(v)` and its first two derivatives for one τ.
struct LogIntegrand {
    k: f64,
    ln_c: f64,
    shape: Shape,
    tau: f64,
}

impl LogIntegrand {
    /// `(e^v − 1, e^v)`, each to full relative precision.
    fn exps(v: f64) -> (f64, f64) {
        if v < -0.5 {
            let ev = v.exp();
            (ev - 1.0, ev)
        } else {
            let em = v.exp_m1();
            (em, em + 1.0)
        }
    }

    /// `(L, L', L'')` at v (`L = −∞` where `e^v` underflows).
    fn eval(&self, v: f64) -> (f64, f64, f64) {
        let (em, ev) = Self::exps(v);
        if ev == 0.0 {
            return (f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
        }
        let base = self.ln_c - self.k * (em - v);
        let d1 = -self.k * em;
        let d2 = -self.k * ev;
        match self.shape {
            Shape::Exponential { sigma } => {
                let a = sigma * self.tau / ev;
                (base - a, d1 + a, d2 - a)
            }
            Shape::Hyperbolic { rate, power } => {
                let q = rate * self.tau / ev;
                if q.is_infinite() {
                    return (f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
                }
                let r = q / (1.0 + q);
                (
                    base - power * q.ln_1p(),
                    d1 + power * r,
                    d2 - power * r / (1.0 + q),
                )
            }
        }
    }

    /// `L(v)` alone.
    fn value(&self, v: f64) -> f64 {
        let (em, ev) = Self::exps(v);
        if ev == 0.0 {
            return f64::NEG_INFINITY;
        }
        let base = self.ln_c - self.k * (em - v);
        match self.shape {
            Shape::Exponential { sigma } => base - sigma * self.tau / ev,
            Shape::Hyperbolic { rate, power } => base - power * (rate * self.tau / ev).ln_1p(),
        }
    }

    /// A v where `L' < 0`: the mode lies left of it.
    fn right_bracket(&self) -> f64 {
        match self.shape {
            Shape::Exponential { sigma } => (sigma * self.tau / self.k).ln_1p(),
            Shape::Hyperbolic { power, .. } => (power / self.k).ln_1p(),
        }
    }
}

/// `F_k` of an exponential or hyperbolic shape, by quadrature in v = ln u.
fn quadrature_into(
    shape: Shape,
    deadline: Option<f64>,
    k: u32,
    out: &mut [f64],
    stop: &dyn Fn() -> bool,
) -> Result<(), Stopped> {
    if let Some(dl) = deadline {
        if dl.is_nan() || dl <= 0.0 {
            out.fill(0.0);
            return Ok(());
        }
    }
    let kf = f64::from(k);
    let ln_c = 0.5 * (kf / (2.0 * PI)).ln() - stirling_error(u64::from(k));
    let (nodes, gl_weights) = gauss_legendre();
    let layout = Layout::for_order(k);
    let mut previous_mode = 0.0;
    for (i, o) in out.iter_mut().enumerate() {
        if i % STOP_EVERY == 0 && stop() {
            return Err(Stopped);
        }
        let tau = (i + 1) as f64;
        let li = LogIntegrand {
            k: kf,
            ln_c,
            shape,
            tau,
        };
        // T* = τ e^{−v} ≤ D  ⟺  v ≥ ln(τ/D).
        let lower = deadline.map(|dl| (tau / dl).ln());
        let (value, vm) = integrate(&li, lower, previous_mode, nodes, gl_weights, layout);
        previous_mode = vm;
        *o = value.max(0.0);
    }
    Ok(())
}

/// Newton steps below this (in v) end the search for the mode: the
/// quadrature only needs a point near the peak (its nodes are laid from
/// there and its step comes from the curvature), not the peak itself.
const MODE_TOL: f64 = 1e-6;

/// The mode of the strictly concave L on `[lower, ∞)`, by Newton's method
/// safeguarded with bisection, starting from `guess` (the previous τ's
/// mode) when it lies inside the bracket.
fn mode(li: &LogIntegrand, lower: Option<f64>, guess: f64) -> f64 {
    let mut a = lower.map_or(0.0, |l| l.max(0.0));
    let mut b = li.right_bracket();
    if a >= b || li.eval(a).1 <= 0.0 {
        return a;
    }
    let mut x = if guess > a && guess < b { guess } else { a };
    for _ in 0..200 {
        let (_, d1, d2) = li.eval(x);
        if d1 > 0.0 {
            a = x;
        } else {
            b = x;
        }
        let newton = x - d1 / d2;
        let next = if newton > a && newton < b && newton.is_finite() {
            newton
        } else {
            0.5 * (a + b)
        };
        if (next - x).abs() <= MODE_TOL || b - a <= MODE_TOL {
            return next;
        }
        x = next;
    }
    x
}

/// How the quadrature lays its nodes.
#[derive(Clone, Copy)]
struct Layout {
    /// Panel width in local standard deviations (Gauss–Legendre).
    sds: f64,
    /// Trapezoid step in standard deviations at the mode, or `None` for
    /// Gauss–Legendre panels throughout.
    trapezoid: Option<f64>,
    /// Stop where L has fallen this far below its peak.
    cutoff: f64,
}

impl Layout {
    /// The production layout for order k.
    fn for_order(k: u32) -> Layout {
        Layout {
            sds: PANEL_SDS,
            trapezoid: Some(trapezoid_step(k)),
            cutoff: LOG_CUTOFF,
        }
    }
}

/// `∫_{lower}^{∞} exp(L(v)) dv` (lower = −∞ when `None`), and the mode
/// it found (searched from `guess`).
///
/// When the lower limit is immaterial (absent, or where L is already below
/// the cutoff) and the layout allows it, the trapezoid rule with a step of
/// `layout.trapezoid` standard deviations, centred on the mode (spectrally
/// accurate for this smooth, rapidly decaying integrand). Otherwise
/// composite Gauss–Legendre panels laid outward from the mode, the lower
/// limit being a panel edge: each panel is `layout.sds` local standard
/// deviations `1/√(−L'')` wide, measured at its inner edge and at its
/// tentative outer edge, whichever is narrower, and the outer edge's
/// evaluation is reused as the next panel's inner edge.
fn integrate(
    li: &LogIntegrand,
    lower: Option<f64>,
    guess: f64,
    nodes: &[f64],
    weights: &[f64],
    layout: Layout,
) -> (f64, f64) {
    let vm = mode(li, lower, guess);
    let (peak, _, curv) = li.eval(vm);
    if peak.is_nan() || peak < -800.0 {
        return (0.0, vm);
    }
    let stop = peak - layout.cutoff;
    let bound_matters = lower.is_some_and(|lo| li.value(lo) >= stop);
    if let (Some(step), false) = (layout.trapezoid, bound_matters) {
        let h = step / (-curv).sqrt();
        if h.is_finite() && h > 0.0 {
            return (trapezoid(li, vm, h, stop, lower), vm);
        }
    }
    (
        gauss_legendre_panels(li, vm, curv, lower, nodes, weights, layout, stop),
        vm,
    )
}

/// `h Σ_j exp(L(v_m + jh))` over the nodes with L ≥ `stop` (and ≥ `lower`).
fn trapezoid(li: &LogIntegrand, vm: f64, h: f64, stop: f64, lower: Option<f64>) -> f64 {
    let mut total = li.value(vm).exp();
    for direction in [1.0, -1.0] {
        for j in 1..MAX_STEPS {
            let v = vm + direction * h * j as f64;
            if lower.is_some_and(|lo| v < lo) {
                break;
            }
            let l = li.value(v);
            total += l.exp();
            if l.is_nan() || l < stop {
                break;
            }
        }
    }
    total * h
}

/// Composite Gauss–Legendre panels from the mode `vm` outward (see
/// [`integrate`]).
#[allow(clippy::too_many_arguments)]
fn gauss_legendre_panels(
    li: &LogIntegrand,
    vm: f64,
    curv: f64,
    lower: Option<f64>,
    nodes: &[f64],
    weights: &[f64],
    layout: Layout,
    stop: f64,
) -> f64 {
    let panel = |x0: f64, x1: f64| -> f64 {
        let half = 0.5 * (x1 - x0);
        let mid = 0.5 * (x1 + x0);
        let mut s = 0.0;
        for (t, w) in nodes.iter().zip(weights) {
            s += w * li.value(mid + half * t).exp();
        }
        s * half
    };
    let width = |c: f64| {
        if c > 0.0 && c.is_finite() {
            (layout.sds / c.sqrt()).min(PANEL_MAX)
        } else {
            PANEL_MAX
        }
    };
    let mut total = 0.0;
    for direction in [1.0, -1.0] {
        let mut e = vm;
        let mut c = -curv;
        for _ in 0..MAX_STEPS {
            if direction < 0.0 && lower.is_some_and(|lo| e <= lo) {
                break;
            }
            let mut far = e + direction * width(c);
            if direction < 0.0 {
                if let Some(lo) = lower {
                    far = far.max(lo);
                }
            }
            let mut at_far = li.eval(far);
            let narrower = width(-at_far.2);
            if narrower < (far - e).abs() {
                far = e + direction * narrower;
                at_far = li.eval(far);
            }
            total += if direction > 0.0 {
                panel(e, far)
            } else {
                panel(far, e)
            };

            e = far;
            c = -at_far.2;
            if at_far.0.is_nan() || at_far.0 < stop {
                break;
            }
        }
    }
    total
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gauss_legendre_rule_is_exact_for_polynomials() {
        // An n-point rule integrates x^j exactly on [−1, 1] for j < 2n.
        let (x, w) = gauss_legendre();
        assert_eq!(x.len(), GL_POINTS);
        for j in 0..(2 * GL_POINTS as i32) {
            let got: f64 = x.iter().zip(w).map(|(xi, wi)| wi * xi.powi(j)).sum();
            let want = if j % 2 == 0 {
                2.0 / (j as f64 + 1.0)
            } else {
                0.0
            };
            assert!((got - want).abs() < 1e-14, "j = {j}: {got} vs {want}");
        }
    }

    #[test]
    fn density_of_ln_u_integrates_to_one() {
        // With f ≡ 1 (an exponential shape with σ → 0) the quadrature must
        // return the total mass of the Gamma(k, k) density: 1.
        for k in [1u32, 2, 3, 7, 30, 100, 1000] {
            let kf = f64::from(k);
            let li = LogIntegrand {
                k: kf,
                ln_c: 0.5 * (kf / (2.0 * PI)).ln() - stirling_error(u64::from(k)),
                shape: Shape::Exponential { sigma: 0.0 },
                tau: 1.0,
            };
            let (x, w) = gauss_legendre();
            let total = integrate(&li, None, 0.0, x, w, Layout::for_order(k)).0;
            assert!((total - 1.0).abs() < 1e-14, "k = {k}: {total}");
        }
    }

    /// Agreement of the production layouts with the fine reference.
    const LAYOUT_TOL: f64 = 2e-15;

    #[test]
    fn quadrature_matches_a_fine_reference() {
        // Reference: 20-point Gauss–Legendre panels half a (local) standard
        // deviation wide, cut off 50 below the peak; its own error is at
        // rounding level (the GL error bound for these widths is < 1e-30).
        let (rx, rw) = gauss_legendre_rule(20);
        let reference = Layout {
            sds: 0.5,
            trapezoid: None,
            cutoff: 50.0,
        };
        let (x, w) = gauss_legendre();
        let shapes = [
            Shape::Exponential { sigma: 20.0 },
            Shape::Exponential { sigma: 0.69 },
            Shape::Exponential { sigma: 0.05 },
            Shape::Exponential { sigma: 1e-4 },
            Shape::Hyperbolic {
                rate: 0.2,
                power: 1.0,
            },
            Shape::Hyperbolic {
                rate: 1.0,
                power: 2.5,
            },
            Shape::Hyperbolic {
                rate: 0.01,
                power: 0.3,
            },
            Shape::Hyperbolic {
                rate: 50.0,
                power: 8.0,
            },
            Shape::Hyperbolic {
                rate: 1e-5,
                power: 0.05,
            },
        ];
        let mut worst = 0.0_f64;
        for shape in shapes {
            for k in [1u32, 2, 3, 4, 5, 9, 10, 29, 30, 99, 100, 300, 1000] {
                let kf = f64::from(k);
                let ln_c = 0.5 * (kf / (2.0 * PI)).ln() - stirling_error(u64::from(k));
                for tau in [1.0, 2.0, 7.0, 25.0, 120.0, 1024.0, 1e5] {
                    let li = LogIntegrand {
                        k: kf,
                        ln_c,
                        shape,
                        tau,
                    };
                    for lower in [
                        None,
                        Some((tau / 3.0f64).ln()),
                        Some((tau / (1.1 * tau)).ln()),
                        Some(-3.0),
                    ] {
                        let want = integrate(&li, lower, 0.0, &rx, &rw, reference).0;
                        let got = integrate(&li, lower, 0.0, x, w, Layout::for_order(k)).0;
                        worst = worst.max((got - want).abs());
                        assert!(
                            (got - want).abs() <= LAYOUT_TOL,
                            "k={k} τ={tau} lower={lower:?}: {got} vs {want}"
                        );
                    }
                }
            }
        }
        println!("largest quadrature difference: {worst:e}");
    }

    /// The batched pairs are the one-at-a-time pairs, bit for bit: every
    /// branch (saturated both ways, the lanes, their remainder, k past the
    /// Horner table, x past its domain, b ≤ 0 and b = ∞).
    #[test]
    fn tail_pairs_match_one_at_a_time() {
        for k in [1u32, 2, 3, 7, 30, 31, 100, 161, 162, 400, 1000] {
            let bounds = saturation_bounds_cached(k);
            for b in [
                -1.0,
                0.0,
                0.3,
                1.0,
                2.5,
                7.0,
                40.0,
                99.5,
                256.0,
                1e4,
                f64::INFINITY,
            ] {
                for n in [0usize, 1, 3, 5, 255, 256] {
                    let got = tail_pairs(k, b, bounds, n);
                    assert_eq!(got.len(), n);
                    for (i, &(lo, hi)) in got.iter().enumerate() {
                        let (want_lo, want_hi) = saturated_tail_pair(k, (i + 1) as f64, b, bounds);
                        assert_eq!(
                            (lo.to_bits(), hi.to_bits()),
                            (want_lo.to_bits(), want_hi.to_bits()),
                            "k = {k}, b = {b}, τ = {}",
                            i + 1
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn horner_poisson_cdf_matches_the_tail_sums() {
        for n in [0u32, 1, 2, 5, 29, 30, 99, 160] {
            for i in 1..=400 {
                let x = f64::from(i) * 0.75;
                let want = super::super::special::poisson_cdf(u64::from(n), x);
                let got = poisson_cdf_horner(n, x).unwrap_or(f64::NAN);
                assert!(
                    (got - want).abs() <= 1e-13,
                    "n = {n}, x = {x}: {got} vs {want}"
                );
            }
        }
        assert_eq!(poisson_cdf_horner(HORNER_MAX_N + 1, 1.0), None);
        assert_eq!(poisson_cdf_horner(3, 601.0), None);
    }

    #[test]
    fn piecewise_value_interpolates() {
        let pts = [(0.0, 1.0), (10.0, 1.0), (20.0, 0.0)];
        assert_eq!(piecewise_value(&pts, -3.0), 1.0);
        assert_eq!(piecewise_value(&pts, 10.0), 1.0);
        assert!((piecewise_value(&pts, 15.0) - 0.5).abs() < 1e-15);
        assert_eq!(piecewise_value(&pts, 25.0), 0.0);
    }
}
