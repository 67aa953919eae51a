//! The paper's figures 1–6 and S1, recomputed from this crate's own
//! mathematics and drawn as SVG (what `fechner figures OUTDIR` writes).
//!
//! Every number comes from the code the service answers with: Lemma 1–3
//! values are [`weights`] of horizon and window specs, impulse responses are
//! [`impulse_response`], Fig. 5 runs Algorithm 1 on the reference library
//! (`policies/fig5.json`) through [`Library::weights`] and
//! [`decide`], and Fig. S1 inverts Laplace samples with the
//! library's own [`Inverter`] and [`online_post_timeline`].

pub mod plot;

use crate::decision::{decide, AtState};
use crate::library::Library;
use crate::maths::discount::{Discount, Order, PostK};
use crate::maths::evaluate::default_gammas;
use crate::maths::inversion::{online_post_timeline, Inverter, DEFAULT_FIT};
use crate::maths::policy::Action;
use crate::maths::weights::{impulse_response, post_timeline, weights};
use plot::{Anchor, Axis, Canvas, Corner, Entry, Panel, Stroke, PALETTE};
use std::path::{Path, PathBuf};

/// One figure: its file name and SVG text.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Figure {
    /// File name, e.g. `fig1.svg`.
    pub file: &'static str,
    /// The SVG document.
    pub svg: String,
}

/// Every figure, in paper order.
///
/// # Errors
/// A failure of the computations behind a figure (not expected: the inputs
/// are fixed), as a message.
pub fn all() -> Result<Vec<Figure>, String> {
    Ok(vec![
        Figure {
            file: "fig1.svg",
            svg: fig1(),
        },
        Figure {
            file: "fig2.svg",
            svg: fig2(),
        },
        Figure {
            file: "fig3.svg",
            svg: fig3(),
        },
        Figure {
            file: "fig4.svg",
            svg: fig4(),
        },
        Figure {
            file: "fig5.svg",
            svg: fig5()?,
        },
        Figure {
            file: "fig6.svg",
            svg: fig6(),
        },
        Figure {
            file: "figS1.svg",
            svg: fig_s1()?,
        },
    ])
}

/// Writes every figure into `dir` (created if missing); returns the paths.
///
/// # Errors
/// The directory or a file cannot be written, or a figure fails.
pub fn write_all(dir: &Path) -> std::io::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir)?;
    let figures = all().map_err(std::io::Error::other)?;
    let mut paths = Vec::with_capacity(figures.len());
    for f in figures {
        let p = dir.join(f.file);
        std::fs::write(&p, f.svg)?;
        paths.push(p);
    }
    Ok(paths)
}

/// `F(τ)` of one spec for a single arrival time τ (an integer ≥ 1).
fn weight_at(d: &Discount, k: Order, tau: usize) -> f64 {
    weights(d, k, tau).last().copied().unwrap_or(0.0)
}

/// Lemma 1: `∫_0^m Φ_k(τ, τ*) dτ*`, the value of a unit reward τ steps away
/// under a horizon m (0 for m ≤ 0).
fn lemma1(k: u32, tau: usize, m: f64) -> f64 {
    if m <= 0.0 {
        return 0.0;
    }
    let d = Discount::Horizon {
        steps: m,
        deadline: None,
    };
    weight_at(&d, Order::Post(PostK::saturating(k)), tau)
}

/// `n + 1` points evenly spaced over `[lo, hi]`.
fn linspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..=n)
        .map(|i| lo + (hi - lo) * i as f64 / n as f64)
        .collect()
}

/// `n + 1` points geometrically spaced over `[lo, hi]` (both > 0).
fn geomspace(lo: f64, hi: f64, n: usize) -> Vec<f64> {
    (0..=n)
        .map(|i| (lo.ln() + (hi.ln() - lo.ln()) * i as f64 / n as f64).exp())
        .collect()
}

/// Fig. 1: value as the Post-k timeline is integrated up to τ*,
/// `r·∫_0^{τ*} Φ_k(10, t) dt`: (a) rewards of several sizes at k = 10,
/// (b) several k for a unit reward; the reward is 10 steps away.
fn fig1() -> String {
    let mut c = Canvas::new(900.0, 390.0);
    let xs = linspace(0.0, 60.0, 240);
    let tau = 10;
    let a = Panel::new(
        75.0,
        45.0,
        330.0,
        270.0,
        Axis::linear(0.0, 60.0, "τ* (steps into the future)"),
        Axis::linear(0.0, 4.5, "value ∫₀^τ* g̃ₖ"),
    );
    a.frame(&mut c, "(a) reward size, k = 10, reward at τ = 10");
    let mut entries = Vec::new();
    for (i, r) in [4.0, 3.0, 2.0, 1.0].iter().enumerate() {
        let color = PALETTE[i];
        let pts: Vec<(f64, f64)> = xs.iter().map(|&x| (x, r * lemma1(10, tau, x))).collect();
        a.hline(&mut c, *r, Stroke::dashed("#999999", 1.0));
        a.line(&mut c, &pts, Stroke::solid(color, 2.0));
        entries.push(Entry::line(
            format!("reward {r}"),
            Stroke::solid(color, 2.0),
        ));
    }
    a.vline(&mut c, tau as f64, Stroke::dashed("#666666", 1.0));
    a.legend(&mut c, &entries, Corner::BottomRight);

    let b = Panel::new(
        540.0,
        45.0,
        330.0,
        270.0,
        Axis::linear(0.0, 60.0, "τ* (steps into the future)"),
        Axis::linear(0.0, 1.1, "value ∫₀^τ* g̃ₖ"),
    );
    b.frame(&mut c, "(b) order k, reward 1 at τ = 10");
    b.hline(&mut c, 1.0, Stroke::dashed("#999999", 1.0));
    b.vline(&mut c, tau as f64, Stroke::dashed("#666666", 1.0));
    let mut entries = Vec::new();
    for (i, k) in [1u32, 3, 10, 30, 100].iter().enumerate() {
        let color = PALETTE[i];
        let pts: Vec<(f64, f64)> = xs.iter().map(|&x| (x, lemma1(*k, tau, x))).collect();
        b.line(&mut c, &pts, Stroke::solid(color, 2.0));
        entries.push(Entry::line(format!("k = {k}"), Stroke::solid(color, 2.0)));
    }
    b.legend(&mut c, &entries, Corner::BottomRight);
    c.text(
        450.0,
        375.0,
        "Fig. 1. Value of a reward 10 steps away as the log-compressed timeline is integrated (Lemma 1).",
        12.0,
        Anchor::Middle,
        0.0,
    );
    c.finish()
}

/// Fig. 2: Lemma 1 as a heatmap over the deadline m and the distance τ,
/// k = 30, unit terminal reward.
fn fig2() -> String {
    let n = 60usize;
    let k = 30;
    let mut c = Canvas::new(600.0, 500.0);
    let panel = Panel::new(
        75.0,
        40.0,
        390.0,
        390.0,
        Axis::linear(0.5, n as f64 + 0.5, "deadline m (steps)")
            .with_ticks(&[1.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0]),
        Axis::linear(0.5, n as f64 + 0.5, "distance to the reward τ (steps)")
            .with_ticks(&[1.0, 10.0, 20.0, 30.0, 40.0, 50.0, 60.0]),
    );
    let ms: Vec<f64> = (1..=n).map(|m| m as f64).collect();
    let taus = ms.clone();
    // Row τ, column m; one weight vector per deadline gives a whole column.
    let mut values = vec![vec![0.0; n]; n];
    for (col, &m) in ms.iter().enumerate() {
        let d = Discount::Horizon {
            steps: m,
            deadline: None,
        };
        let w = weights(&d, Order::Post(PostK::saturating(k)), n);
        for (row, v) in w.iter().enumerate() {
            values[row][col] = *v;
        }
    }
    plot::heatmap(&mut c, &panel, &ms, &taus, &values);
    panel.line(
        &mut c,
        &[(1.0, 1.0), (n as f64, n as f64)],
        Stroke::dashed("#ffffff", 1.5),
    );
    panel.label(&mut c, 49.0, 44.0, "τ = m", Anchor::Start);
    panel.frame(&mut c, "Value ∫₀^m g̃ₖ of a unit reward, k = 30");
    plot::colorbar(&mut c, 490.0, 40.0, 18.0, 390.0, "value");
    c.text(
        300.0,
        488.0,
        "Fig. 2. Lemma 1: a reward is worth ≈1 when it is well inside the deadline, ≈0 beyond it.",
        12.0,
        Anchor::Middle,
        0.0,
    );
    c.finish()
}

/// Fig. 3: impulse responses `Φ_k(25, τ*)` at 50 log-spaced τ* in 1..50.
fn fig3() -> String {
    let tau = 25.0;
    let ks = [3u32, 10, 30, 80];
    let ts = geomspace(1.0, 50.0, 49);
    let peak = ks
        .iter()
        .map(|&k| impulse_response(k, tau, tau * f64::from(k) / f64::from(k + 1)))
        .fold(0.0f64, f64::max);
    let mut c = Canvas::new(620.0, 430.0);
    let panel = Panel::new(
        75.0,
        40.0,
        500.0,
        300.0,
        Axis::linear(0.0, 50.0, "τ* (steps into the future)"),
        Axis::linear(
            0.0,
            (peak * 1.1 * 50.0).ceil() / 50.0,
            "expected reward g̃ₖ(τ*)",
        ),
    );
    panel.frame(
        &mut c,
        "Impulse response Φₖ(25, τ*): a unit reward 25 steps away",
    );
    panel.vline(&mut c, tau, Stroke::dashed("#666666", 1.0));
    let mut entries = Vec::new();
    for (i, &k) in ks.iter().enumerate() {
        let color = PALETTE[i];
        let pts: Vec<(f64, f64)> = ts
            .iter()
            .map(|&t| (t, impulse_response(k, tau, t)))
            .collect();
        panel.line(&mut c, &pts, Stroke::solid(color, 1.8));
        for &(x, y) in &pts {
            panel.marker(&mut c, x, y, 2.6, color);
        }
        let tp = tau * f64::from(k) / f64::from(k + 1);
        entries.push(Entry::line(
            format!(
                "k = {k}, peak at {tp:.2}, CV = {:.2}",
                1.0 / f64::from(k + 1).sqrt()
            ),
            Stroke::solid(color, 2.0),
        ));
    }
    panel.legend(&mut c, &entries, Corner::TopLeft);
    c.text(
        320.0,
        395.0,
        "Fig. 3. Larger k: narrower peaks nearer the reward (peak at τk/(k+1)); 50 log-spaced τ* in 1..50.",
        12.0,
        Anchor::Middle,
        0.0,
    );
    c.finish()
}

/// Fig. 4: the three integral bounds of Lemmas 1–3 for a unit reward 25
/// steps away, k = 10, m = 20, n = 35: shaded areas under `Φ_k(25, ·)`.
fn fig4() -> String {
    let (k, tau, m, n) = (10u32, 25usize, 20.0, 35.0);
    let xmax = 100.0;
    let xs = linspace(0.0, xmax, 400);
    let curve: Vec<(f64, f64)> = xs
        .iter()
        .map(|&x| (x, impulse_response(k, tau as f64, x)))
        .collect();
    let ymax = curve.iter().map(|p| p.1).fold(0.0f64, f64::max) * 1.15;
    let bounds: [(&str, f64, Option<f64>, Discount); 3] = [
        (
            "(a) 0 to m",
            0.0,
            Some(m),
            Discount::Horizon {
                steps: m,
                deadline: None,
            },
        ),
        (
            "(b) m to n",
            m,
            Some(n),
            Discount::Window {
                from: m,
                to: Some(n),
                deadline: None,
            },
        ),
        (
            "(c) m to ∞",
            m,
            None,
            Discount::Window {
                from: m,
                to: None,
                deadline: None,
            },
        ),
    ];
    let mut c = Canvas::new(1000.0, 370.0);
    for (i, (name, lo, hi, spec)) in bounds.iter().enumerate() {
        let left = 75.0 + 320.0 * i as f64;
        let panel = Panel::new(
            left,
            45.0,
            260.0,
            240.0,
            Axis::linear(0.0, xmax, "τ* (steps into the future)"),
            Axis::linear(0.0, ymax, "g̃ₖ(τ*)").with_ticks(&[0.0, 0.02, 0.04, 0.06]),
        );
        let area = weight_at(spec, Order::Post(PostK::saturating(k)), tau);
        panel.frame(&mut c, &format!("{name}: area {area:.4}"));
        let hi = hi.unwrap_or(xmax);
        let shaded: Vec<(f64, f64)> = curve
            .iter()
            .copied()
            .filter(|&(x, _)| x >= *lo && x <= hi)
            .collect();
        panel.area(&mut c, &shaded, 0.0, PALETTE[i], 0.35);
        panel.line(&mut c, &curve, Stroke::solid("#333333", 1.8));
        panel.vline(&mut c, m, Stroke::dashed("#666666", 1.0));
        panel.label(&mut c, m + 1.0, ymax * 0.93, "m", Anchor::Start);
        if i == 1 {
            panel.vline(&mut c, n, Stroke::dashed("#666666", 1.0));
            panel.label(&mut c, n + 1.0, ymax * 0.93, "n", Anchor::Start);
        }
    }
    c.text(
        500.0,
        355.0,
        "Fig. 4. Unit reward 25 steps away, k = 10, m = 20, n = 35: the shaded areas are the values of Lemmas 1, 2 and 3.",
        12.0,
        Anchor::Middle,
        0.0,
    );
    c.finish()
}

/// One path of Algorithm 1: the states visited and the reward collected.
struct Route {
    horizon: usize,
    cells: Vec<(usize, usize)>,
    reward: f64,
    policies: Vec<String>,
}

/// Algorithm 1 on the reference library with a horizon spec shifted at every
/// step (the remaining horizon), `k = "exact"`, on its deterministic model.
fn algorithm1(lib: &Library, horizon: usize) -> Result<Route, String> {
    let model = lib.model().ok_or("the reference library has no model")?;
    let mdp = model.mdp();
    let grid = mdp
        .grid
        .as_ref()
        .ok_or("the reference model is not a gridworld")?;
    let mut s = mdp.start.ok_or("the reference model has no start")?;
    let base = Discount::Horizon {
        steps: horizon as f64,
        deadline: None,
    };
    let mut path = Route {
        horizon,
        cells: vec![grid.cells[s]],
        reward: 0.0,
        policies: Vec::new(),
    };
    for t in 0..horizon {
        if mdp.terminal[s] {
            break;
        }
        let w = lib
            .weights(&base.shifted(t as u64), Order::Exact)
            .map_err(|e| e.to_string())?;
        let d = decide(&AtState::new(lib, s), Order::Exact, &w, None);
        let Some(p) = d.chosen else { break };
        let a = match &lib.policies()[p].actions[s] {
            Action::Det(a) => *a,
            other => other.most_probable().ok_or("no action")?,
        };
        let outcomes = mdp.transitions[s][a]
            .as_ref()
            .ok_or("action not available")?;
        // The model has no slip: take the most probable outcome.
        let o = outcomes
            .iter()
            .max_by(|x, y| x.prob.total_cmp(&y.prob))
            .ok_or("an action without outcomes")?;
        if path.policies.last() != Some(&lib.policies()[p].name) {
            path.policies.push(lib.policies()[p].name.clone());
        }
        path.reward += o.reward;
        s = o.next;
        path.cells.push(grid.cells[s]);
    }
    Ok(path)
}

/// Fig. 5: paths chosen by Algorithm 1 on `policies/fig5` for several
/// horizons T, one colour per T.
fn fig5() -> Result<String, String> {
    let lib = Library::reference();
    let model = lib.model().ok_or("the reference library has no model")?;
    let grid = model
        .mdp()
        .grid
        .as_ref()
        .ok_or("the reference model is not a gridworld")?;
    let horizons = [5usize, 12, 20, 30, 40];
    let paths: Vec<Route> = horizons
        .iter()
        .map(|&t| algorithm1(&lib, t))
        .collect::<Result<_, _>>()?;
    let size = 44.0;
    let (left, top) = (30.0, 45.0);
    let mut c = Canvas::new(
        left + size * grid.cols as f64 + 300.0,
        top + size * grid.rows as f64 + 55.0,
    );
    c.title(
        left,
        top - 15.0,
        "Paths of Algorithm 1 on fig5 (horizon T shrinking each step, k = exact)",
        13.0,
        Anchor::Start,
    );
    let rewards = grid.rewards.clone();
    plot::grid_cells(&mut c, left, top, size, &grid.map, &|_, _, ch| {
        if ch == 'S' {
            Some(("#eeeeee".to_string(), "S".to_string()))
        } else {
            rewards
                .iter()
                .find(|(key, _)| *key == ch)
                .map(|(key, r)| ("#ffe9a8".to_string(), format!("{key} {r}")))
        }
    });
    let centre = |(r, col): (usize, usize), shift: f64| {
        (
            left + size * (col as f64 + 0.5) + shift,
            top + size * (r as f64 + 0.5) + shift,
        )
    };
    let mut entries = Vec::new();
    for (i, p) in paths.iter().enumerate() {
        let color = PALETTE[i];
        let shift = (i as f64 - 2.0) * 3.5;
        let pts: Vec<(f64, f64)> = p.cells.iter().map(|&cell| centre(cell, shift)).collect();
        c.polyline(&pts, Stroke::solid(color, 3.0));
        if let Some(&(x, y)) = pts.last() {
            c.circle(x, y, 4.5, color, Some("#ffffff"));
        }
        entries.push(Entry::line(
            format!(
                "T = {}: {} steps, reward {} ({})",
                p.horizon,
                p.cells.len() - 1,
                p.reward,
                p.policies.join("→")
            ),
            Stroke::solid(color, 3.0),
        ));
    }
    let legend = Panel::new(
        left + size * grid.cols as f64 + 10.0,
        top,
        285.0,
        size * grid.rows as f64,
        Axis::linear(0.0, 1.0, ""),
        Axis::linear(0.0, 1.0, ""),
    );
    legend.legend(&mut c, &entries, Corner::TopLeft);
    c.text(
        left,
        top + size * grid.rows as f64 + 30.0,
        "Fig. 5. With a longer horizon the agent goes for larger, farther rewards (A..E = 1..5 at 4, 10, 16, 27, 37 steps).",
        12.0,
        Anchor::Start,
        0.0,
    );
    Ok(c.finish())
}

/// Fig. 6: values of a near, small reward (1 at τ = 5) and a far, large one
/// (1.5 at τ = 25) as functions of the horizon T, for k = 3 and k = 80.
fn fig6() -> String {
    let near = (1.0, 5usize);
    let far = (1.5, 25usize);
    let at = 28.0;
    let ts = linspace(0.0, 80.0, 320);
    let mut c = Canvas::new(900.0, 400.0);
    for (i, &k) in [3u32, 80].iter().enumerate() {
        let panel = Panel::new(
            75.0 + 465.0 * i as f64,
            45.0,
            330.0,
            270.0,
            Axis::linear(0.0, 80.0, "horizon T (steps)"),
            Axis::linear(0.0, 1.6, "value ∫₀^T g̃ₖ"),
        );
        let value = |r: (f64, usize), t: f64| r.0 * lemma1(k, r.1, t);
        let vn = value(near, at);
        let vf = value(far, at);
        let preferred = if vf > vn { "far" } else { "near" };
        panel.frame(
            &mut c,
            &format!(
                "({}) k = {k}: at T = {at} the {preferred} reward wins",
                ["a", "b"][i]
            ),
        );
        panel.vline(&mut c, at, Stroke::dashed("#666666", 1.0));
        let pn: Vec<(f64, f64)> = ts.iter().map(|&t| (t, value(near, t))).collect();
        let pf: Vec<(f64, f64)> = ts.iter().map(|&t| (t, value(far, t))).collect();
        panel.line(&mut c, &pn, Stroke::solid(PALETTE[0], 2.0));
        panel.line(&mut c, &pf, Stroke::solid(PALETTE[3], 2.0));
        panel.marker(&mut c, at, vn, 4.0, PALETTE[0]);
        panel.marker(&mut c, at, vf, 4.0, PALETTE[3]);
        // First horizon from which the far reward is worth more.
        // First horizon from which the far reward is worth more.
        let ahead = ts
            .iter()
            .copied()
            .find(|&t| t > 0.0 && value(far, t) > value(near, t));
        if let Some(t) = ahead {
            panel.vline(&mut c, t, Stroke::dashed(PALETTE[3], 1.0));
        }
        panel.legend(
            &mut c,
            &[
                Entry::line(
                    format!("near: 1 at τ = 5 ({vn:.3} at T = {at})"),
                    Stroke::solid(PALETTE[0], 2.0),
                ),
                Entry::line(
                    format!("far: 1.5 at τ = 25 ({vf:.3} at T = {at})"),
                    Stroke::solid(PALETTE[3], 2.0),
                ),
                Entry::line(
                    ahead.map_or("far never ahead".to_string(), |t| {
                        format!("far ahead from T ≈ {t:.1}")
                    }),
                    Stroke::dashed(PALETTE[3], 1.0),
                ),
            ],
            Corner::BottomRight,
        );
    }
    c.text(
        450.0,
        385.0,
        "Fig. 6. The order k alone changes which reward the horizon-T value prefers: k = 3 blurs the far reward past T.",
        12.0,
        Anchor::Middle,
        0.0,
    );
    c.finish()
}

/// The time-varying timeline of Fig. S1: a sum of bumps of growing width,
/// `g(τ)` for τ = 1..=H.
fn bumps(horizon: usize) -> Vec<f64> {
    let bump = |t: f64, centre: f64, width: f64, height: f64| {
        height * (-0.5 * ((t - centre) / width).powi(2)).exp()
    };
    (1..=horizon)
        .map(|t| {
            let t = t as f64;
            bump(t, 4.0, 1.0, 0.8)
                + bump(t, 12.0, 2.0, 0.5)
                + bump(t, 30.0, 5.0, 0.7)
                + bump(t, 80.0, 12.0, 0.4)
        })
        .collect()
}

/// Colour of the exact offline Post timeline in Fig. S1 (red, as in the paper).
const OFFLINE: &str = "#e8847c";
/// Colour of the stable inversion in Fig. S1 (orange, drawn dashed over it).
const STABLE: &str = "#b35900";

/// Fig. S1: online Post, the stable inversion and the exact offline Post of
/// a time-varying timeline, from its Laplace samples on the default γ grid.
fn fig_s1() -> Result<String, String> {
    let horizon = 256usize;
    let g = bumps(horizon);
    let gammas = default_gammas(64, horizon);
    // V_j = Σ_τ γ_j^{τ−1} g(τ): the ordinary-convention samples.
    let samples: Vec<f64> = gammas
        .iter()
        .map(|&gm| {
            g.iter()
                .enumerate()
                .map(|(i, x)| x * (gm.ln() * i as f64).exp())
                .sum()
        })
        .collect();
    let inverter = Inverter::new(&gammas, horizon, DEFAULT_FIT).map_err(|e| e.to_string())?;
    let dot = |c: &[f64]| c.iter().zip(&samples).map(|(c, v)| c * v).sum::<f64>();
    let ts = geomspace(1.0, horizon as f64, 160);
    let ymax = 1.4;
    let mut c = Canvas::new(900.0, 410.0);
    for (i, &k) in [3u32, 10].iter().enumerate() {
        let panel = Panel::new(
            75.0 + 465.0 * i as f64,
            45.0,
            330.0,
            270.0,
            Axis::log(1.0, horizon as f64, "τ* (steps into the future, log scale)"),
            Axis::linear(-0.2, ymax, "expected reward"),
        );
        panel.frame(&mut c, &format!("({}) k = {k}", ["a", "b"][i]));
        let clip = panel.clip(&mut c);
        c.begin_clip(&clip);
        panel.hline(&mut c, 0.0, Stroke::solid("#bbbbbb", 1.0));
        let input: Vec<(f64, f64)> = g
            .iter()
            .enumerate()
            .map(|(t, x)| ((t + 1) as f64, *x))
            .collect();
        let offline: Vec<(f64, f64)> = ts.iter().map(|&t| (t, post_timeline(k, &g, t))).collect();
        let stable: Vec<(f64, f64)> = ts
            .iter()
            .map(|&t| (t, dot(&inverter.fit_timeline(k, t))))
            .collect();
        let online: Vec<(f64, f64)> = ts
            .iter()
            .filter_map(|&t| online_post_timeline(&gammas, k, t).map(|cf| (t, dot(&cf))))
            // Clamp wild values so that the clipped line still shows them.
            .map(|(t, v)| (t, v.clamp(-10.0, 10.0)))
            .collect();
        panel.line(&mut c, &input, Stroke::solid(PALETTE[0], 1.5));
        panel.line(&mut c, &online, Stroke::solid(PALETTE[2], 1.5));
        panel.line(&mut c, &offline, Stroke::solid(OFFLINE, 4.0));
        panel.line(&mut c, &stable, Stroke::dashed(STABLE, 2.0));
        c.end_clip();
        panel.legend(
            &mut c,
            &[
                Entry::line("input g(τ)", Stroke::solid(PALETTE[0], 1.5)),
                Entry::line("offline Post (exact)", Stroke::solid(OFFLINE, 4.0)),
                Entry::line("stable inversion", Stroke::dashed(STABLE, 2.0)),
                Entry::line("online Post (eq. 6)", Stroke::solid(PALETTE[2], 1.5)),
            ],
            Corner::TopLeft,
        );
    }
    c.text(
        450.0,
        395.0,
        "Fig. S1. From 64 Laplace samples of a time-varying timeline: the stable inversion follows the exact Post-k timeline; online Post does not.",
        12.0,
        Anchor::Middle,
        0.0,
    );
    Ok(c.finish())
}
