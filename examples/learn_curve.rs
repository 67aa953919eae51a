//! Decisions of libraries learnt by TD(0) against the exact library, as the
//! number of episodes grows: the table in the README.
//!
//!     cargo run --release --example learn_curve [-- MDP.json]

use fechner::offline::build::{build, BuildOptions};
use fechner::offline::fidelity::{compare_libraries, default_specs};
use fechner::offline::learn::{learn_from_mdp, LearnOptions};

fn main() {
    let path = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "tests/data/slippery.mdp.json".into());
    let Ok(text) = std::fs::read_to_string(&path) else {
        eprintln!("cannot read {path}");
        return;
    };
    let Ok(doc) = serde_json::from_str(&text) else {
        eprintln!("{path}: not JSON");
        return;
    };
    let exact = match build(&doc, "mdp", &BuildOptions::default(), &|_, _| {}) {
        Ok(l) => l,
        Err(e) => {
            eprintln!("{path}: {e}");
            return;
        }
    };
    let specs = default_specs();
    println!("| episodes per policy | precision | max_k | k = 1: error / M, agreement | k = 3: error / M, agreement |");
    println!("|---:|---:|---:|---:|---:|");
    for episodes in [10, 100, 1_000, 10_000, 100_000] {
        let opts = LearnOptions {
            episodes,
            seed: 1,
            ..LearnOptions::default()
        };
        let lib = match learn_from_mdp(&doc, "mdp", &opts) {
            Ok(l) => l,
            Err(e) => {
                eprintln!("{e}");
                return;
            }
        };
        let (e1, a1) = compare_libraries(&exact, &lib, 1, &specs);
        let (e3, a3) = compare_libraries(&exact, &lib, 3, &specs);
        println!(
            "| {episodes} | {:.1e} | {} | {e1:.2e}, {:.1}% | {e3:.2e}, {:.1}% |",
            lib.precision().unwrap_or(0.0),
            lib.max_k(),
            100.0 * a1,
            100.0 * a3
        );
    }
}
