//! The reference library `policies/fig5.json`: it is exactly what `fechner
//! build` makes of `policies/fig5.mdp.json`, it is the library compiled into
//! the binary, and it reproduces the paper's Fig. 5 claim.

use crate::support::post;
use fechner::library::Library;
use fechner::maths::discount::{Discount, Order};
use fechner::offline::build::{build, BuildOptions};

fn manifest(path: &str) -> std::path::PathBuf {
    std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(path)
}

/// Rewards of fig5 by key and their shortest distance from the start
/// (breadth-first search on the map, by hand: see the MDP's description).
const GOALS: [(f64, usize); 5] = [(1.0, 4), (2.0, 10), (3.0, 16), (4.0, 27), (5.0, 37)];

/// The committed library is a fresh build of the committed MDP with default options.
#[test]
fn committed_library_is_a_fresh_build() {
    let text = std::fs::read_to_string(manifest("policies/fig5.mdp.json")).unwrap();
    let mdp: serde_json::Value = serde_json::from_str(&text).unwrap();
    let fresh = build(&mdp, "fig5", &BuildOptions::default(), &|_, _| {}).unwrap();
    let committed = Library::load(&manifest("policies/fig5.json")).unwrap();
    assert_eq!(
        fresh, committed,
        "rebuild policies/fig5.json: fechner build policies/fig5.mdp.json -o policies/fig5.json"
    );
    assert_eq!(Library::reference(), committed);
}

/// Algorithm 1 offline on the library's own model: at every step the horizon
/// shrinks by one and the policy is re-selected. Returns the total reward.
fn run_alg1(lib: &Library, steps: u32, k: Order) -> f64 {
    let mdp = lib.model().unwrap().mdp();
    let spec = Discount::Horizon {
        steps: f64::from(steps),
        deadline: None,
    };
    let mut s = mdp.start.unwrap();
    let mut total = 0.0;
    for t in 0..u64::from(steps) {
        if mdp.terminal[s] {
            break;
        }
        let w = lib.weights(&spec.shifted(t), k).unwrap();
        let d = crate::support::decide_at(lib, s, k, &w, None);
        let Some(p) = d.chosen else { break };
        let a = lib.policies()[p].actions[s].most_probable().unwrap();
        let outcomes = mdp.transitions[s][a].as_ref().unwrap();
        assert_eq!(outcomes.len(), 1, "fig5 is deterministic");
        total += outcomes[0].reward;
        if outcomes[0].done {
            break;
        }
        s = outcomes[0].next;
    }
    total
}

fn best_reachable(steps: u32) -> f64 {
    GOALS
        .iter()
        .filter(|&&(_, d)| d <= steps as usize)
        .map(|&(r, _)| r)
        .fold(0.0, f64::max)
}

/// Paper Fig. 5: with k = "exact", re-selecting every step with the remaining
/// horizon reaches the largest reward reachable within T, for T = 1..60.
#[test]
fn fig5_exact_reaches_the_best_reward_for_every_horizon() {
    let lib = Library::reference();
    for steps in 1..=60 {
        assert_eq!(
            run_alg1(&lib, steps, Order::Exact),
            best_reachable(steps),
            "T = {steps}"
        );
    }
}

/// With k = 30 the timeline is blurred; the fraction of T in 1..60 for which
/// the agent still reaches the best reward is reported (README: 52 of 60).
#[test]
fn fig5_k30_fraction() {
    let lib = Library::reference();
    let hits = (1..=60u32)
        .filter(|&t| run_alg1(&lib, t, post(30)) == best_reachable(t))
        .count();
    eprintln!("fig5, k = 30: best reward reached for {hits} of 60 horizons");
    assert!(hits >= 50, "only {hits} of 60");
}
