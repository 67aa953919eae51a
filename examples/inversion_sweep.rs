//! Fit residuals and noise gains of the inversion for several regularizations
//! and weightings on the default γ grid: the measurement behind
//! `maths::inversion::DEFAULT_FIT`.
//!
//!     cargo run --release --example inversion_sweep [-- M H]

use fechner::maths::evaluate::default_gammas;
use fechner::maths::inversion::{
    horizon_weights_at, test_horizons, FitOptions, Inverter, Regularization, Weighting,
};

fn main() {
    let args: Vec<usize> = std::env::args()
        .skip(1)
        .filter_map(|a| a.parse().ok())
        .collect();
    let m = args.first().copied().unwrap_or(64);
    let h = args.get(1).copied().unwrap_or(256);
    let gammas = default_gammas(m, h);
    let ks = [1u32, 3, 5, 10, 20, 30, 50];
    println!("grid m = {m}, H = {h}: worst over horizons T ≤ H of max residual | Σ|c|");
    print!("{:<26}", "fit");
    for k in ks {
        print!(" | k={k:<18}");
    }
    println!();
    let regs = [
        Regularization::Tikhonov(1e-6),
        Regularization::Tikhonov(1e-8),
        Regularization::Tikhonov(1e-9),
        Regularization::Tikhonov(1e-10),
        Regularization::Tikhonov(1e-12),
        Regularization::Truncated(1e-8),
        Regularization::Truncated(1e-10),
        Regularization::Truncated(1e-12),
        Regularization::Truncated(1e-14),
    ];
    for weighting in [Weighting::Uniform, Weighting::LogTime] {
        for reg in regs {
            let opts = FitOptions {
                regularization: reg,
                weighting,
                precision: 1e-10,
            };
            let Ok(inv) = Inverter::new(&gammas, h, opts) else {
                continue;
            };
            print!("{:<26}", format!("{reg:?} {weighting:?}"));
            for k in ks {
                let mut res = 0.0f64;
                let mut gain = 0.0f64;
                for t in test_horizons(h) {
                    let at = horizon_weights_at(inv.nodes(), k, t);
                    let c = inv.fit_at_nodes(k, &at);
                    res = res.max(inv.residual(&c, &at));
                    gain = gain.max(c.iter().map(|x| x.abs()).sum());
                }
                print!(" | {res:.1e} {gain:.1e}        ");
            }
            println!();
        }
    }
    println!("\nAuto (Tikhonov, α per k), uniform: worst bound (residual + ε·Σ|c|) | α");
    for precision in [1e-13, 1e-10, 1e-7, 1e-4, 1e-3] {
        let opts = FitOptions {
            regularization: Regularization::Auto,
            weighting: Weighting::Uniform,
            precision,
        };
        let Ok(inv) = Inverter::new(&gammas, h, opts) else {
            continue;
        };
        print!("{:<26}", format!("ε = {precision:.0e}"));
        for k in ks {
            print!(
                " | {:.1e} {:.0e}        ",
                inv.worst_bound(k),
                inv.auto_alpha(k)
            );
        }
        println!(" max_k = {}", inv.max_k(1000));
    }
}
