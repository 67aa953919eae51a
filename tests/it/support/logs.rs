//! Logs of transitions for `fechner learn --transitions`: a small MDP with
//! explicit policies, and seeded logs of any of them, with or without the
//! behaviour policy's probability of each action (`prob`).

use fechner::maths::mdp::Mdp;
use fechner::maths::rng::SplitMix64;
use serde_json::{json, Value};

/// Four states (`end` terminal), three actions (`w` only at `b`), rewards
/// that end the episode; policies `p` (the target: deterministic at `a` and
/// `c`, stochastic at `b`, where it never takes `w`) and `uniform` (a
/// behaviour policy that takes every available action).
pub fn small_mdp() -> Value {
    json!({
        "name": "small",
        "actions": ["l", "r", "w"],
        "transitions": {
            "a": {"l": [[1.0, "end", 0.5, true]], "r": [[0.8, "b", 0.0, false], [0.2, "a", 0.0, false]]},
            "b": {"l": [[1.0, "a", 0.0, false]], "r": [[0.5, "c", 0.0, false], [0.5, "end", 1.0, true]],
                  "w": [[1.0, "b", 0.1, false]]},
            "c": {"l": [[1.0, "end", 2.0, true]], "r": [[1.0, "b", 0.0, false]]},
            "end": {}
        },
        "policies": {
            "p": {"a": "r", "b": {"l": 0.25, "r": 0.75}, "c": "l", "end": null},
            "uniform": {"a": {"l": 0.5, "r": 0.5}, "b": {"l": 0.25, "r": 0.25, "w": 0.5},
                        "c": {"l": 0.5, "r": 0.5}}
        }
    })
}

/// `lines` transitions of the policy `behaviour` of `doc`, one JSON object a
/// line, from episodes that start at uniformly drawn non-terminal states
/// (seeded); with `prob`, each line carries the behaviour policy's
/// probability of its action.
pub fn log(doc: &Value, behaviour: &str, lines: usize, seed: u64, prob: bool) -> String {
    let mdp = Mdp::from_json(doc).expect("a valid MDP");
    let b = mdp
        .policies
        .iter()
        .find(|p| p.name == behaviour)
        .expect("the behaviour policy");
    let starts: Vec<usize> = (0..mdp.n_states()).filter(|&s| !mdp.terminal[s]).collect();
    let mut rng = SplitMix64::new(seed);
    let start = |rng: &mut SplitMix64| {
        starts[(rng.next_f64() * starts.len() as f64) as usize % starts.len()]
    };
    let mut out = String::new();
    let mut s = start(&mut rng);
    let mut written = 0;
    while written < lines {
        let Some((a, o)) = mdp.sample_step(s, &b.actions[s], &mut rng) else {
            s = start(&mut rng);
            continue;
        };
        let mut line = json!({
            "s": mdp.states[s], "a": mdp.actions[a], "r": o.reward,
            "s2": mdp.states[o.next], "done": o.done
        });
        if prob {
            line["prob"] = json!(b.actions[s].probability(a));
        }
        out.push_str(&line.to_string());
        out.push('\n');
        written += 1;
        s = if o.done || mdp.terminal[o.next] {
            start(&mut rng)
        } else {
            o.next
        };
    }
    out
}
