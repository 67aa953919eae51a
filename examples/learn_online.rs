//! Learning curves of libraries that learn while serving: the fig5
//! gridworld library (built with slip 0) fed transitions of worlds that
//! differ from its model, scored by the exact value of its decisions in
//! those worlds; the tables of the README.
//!
//!     cargo run --release --example learn_online [-- W:κ …]
//!
//! each argument a prior weight and a pooling weight (default 1:0.25).

use fechner::learning::estimate::Settings;
use fechner::offline::online::{learning_curve, CurveSetup};
use serde_json::Value;

fn world(slip: f64, wall: Option<(usize, usize)>) -> Value {
    let mut doc: Value = serde_json::from_str(include_str!("../policies/fig5.mdp.json"))
        .expect("policies/fig5.mdp.json is JSON");
    doc["gridworld"]["slip"] = slip.into();
    if let Some((r, c)) = wall {
        let row = doc["gridworld"]["map"][r]
            .as_str()
            .expect("row")
            .to_string();
        let mut chars: Vec<char> = row.chars().collect();
        chars[c] = '#';
        doc["gridworld"]["map"][r] = chars.into_iter().collect::<String>().into();
    }
    doc
}

fn main() {
    let weights: Vec<(f64, f64)> = std::env::args()
        .skip(1)
        .filter_map(|a| {
            let (w, l) = a.split_once(':')?;
            Some((w.parse().ok()?, l.parse().ok()?))
        })
        .collect();
    let weights = if weights.is_empty() {
        vec![(1.0, 0.25)]
    } else {
        weights
    };
    let shipped = world(0.0, None);
    let multiples = [1.0, 2.0, 5.0, 10.0, 20.0, 50.0];
    for (title, real) in [
        ("true slip 0.2", world(0.2, None)),
        (
            "a wall the model lacks (at 8,6), slip 0",
            world(0.0, Some((8, 6))),
        ),
        (
            "a wall the model lacks (at 8,6), slip 0.2",
            world(0.2, Some((8, 6))),
        ),
    ] {
        for &(w, lambda) in &weights {
            let setup = CurveSetup {
                settings: Settings {
                    prior_weight: w,
                    pool_weight: lambda,
                },
                ..CurveSetup::default()
            };
            println!("\n**{title}**, prior weight w = {w}, pooling weight κ = {lambda}:\n");
            println!("| transitions / (\\|S\\|·\\|A\\|) | transitions | within 0.01·M, k = exact | k = 30 | strictly within, exact, 30 | worst shortfall / M, exact, 30 |");
            println!("|---:|---:|---:|---:|---:|---:|");
            match learning_curve(&shipped, &real, &multiples, &setup) {
                Ok(points) => {
                    for p in points {
                        println!(
                            "| {} | {} | {:.1}% | {:.1}% | {:.1}%, {:.1}% | {:.3}, {:.3} |",
                            p.multiple,
                            p.transitions,
                            100.0 * p.within_exact,
                            100.0 * p.within_30,
                            100.0 * p.strict.0,
                            100.0 * p.strict.1,
                            p.worst.0,
                            p.worst.1
                        );
                    }
                }
                Err(e) => eprintln!("{e}"),
            }
        }
    }
}
