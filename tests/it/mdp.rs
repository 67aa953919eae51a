//! MDP parsing, policies and exact evaluation (reference §2 and §4), checked
//! against the demo gridworld vectors and against slow, obviously correct
//! dense computations.

use crate::support::tolerance::EVALUATION_TOL;
use fechner::maths::evaluate::{default_gammas, evaluate, evaluate_all};
use fechner::maths::mdp::Mdp;
use fechner::maths::planning::{default_spec, make_policies};
use fechner::maths::policy::{Action, Policy, PolicySpec};
use nalgebra::{DMatrix, DVector};
use serde_json::{json, Value};

fn parse(doc: &Value) -> Mdp {
    match Mdp::from_json(doc) {
        Ok(m) => m,
        Err(e) => panic!("{e}"),
    }
}

fn assert_close(what: &str, got: f64, want: f64, scale: f64) {
    let tol = EVALUATION_TOL * scale.max(1.0);
    assert!(
        (got - want).abs() <= tol,
        "{what}: got {got}, want {want} (difference {:e}, tolerance {tol:e})",
        (got - want).abs()
    );
}

/// Dense `P_π` (continuing outcomes only) and `r_π`, straight from the model.
fn dense_chain(mdp: &Mdp, policy: &Policy) -> (DMatrix<f64>, DVector<f64>) {
    let n = mdp.n_states();
    let mut p = DMatrix::zeros(n, n);
    let mut r = DVector::zeros(n);
    for s in 0..n {
        let dist = match &policy.actions[s] {
            Action::None => vec![],
            Action::Det(a) => vec![(*a, 1.0)],
            Action::Stochastic(d) => d.to_vec(),
        };
        for (a, pa) in dist {
            let outcomes = mdp.transitions[s][a].as_ref().expect("available action");
            for o in outcomes {
                r[s] += pa * o.prob * o.reward;
                if !o.done {
                    p[(s, o.next)] += pa * o.prob;
                }
            }
        }
    }
    (p, r)
}

/// `g(τ)`, τ = 1..H, by dense matrix powers: row-major `[s][τ − 1]`.
fn oracle_timelines(mdp: &Mdp, policy: &Policy, horizon: usize) -> Vec<f64> {
    let n = mdp.n_states();
    let (p, r) = dense_chain(mdp, policy);
    let mut out = vec![0.0; n * horizon];
    let mut power = DMatrix::<f64>::identity(n, n);
    for tau in 1..=horizon {
        let g = &power * &r;
        for s in 0..n {
            out[s * horizon + tau - 1] = g[s];
        }
        power = &p * power;
    }
    out
}

/// `V_γ` by solving `(I − γP) V = r`: row-major `[s][j]`.
fn oracle_values(mdp: &Mdp, policy: &Policy, gammas: &[f64]) -> Vec<f64> {
    let n = mdp.n_states();
    let (p, r) = dense_chain(mdp, policy);
    let m = gammas.len();
    let mut out = vec![0.0; n * m];
    for (j, &g) in gammas.iter().enumerate() {
        let a = DMatrix::<f64>::identity(n, n) - p.scale(g);
        let v = a.lu().solve(&r).expect("non-singular");
        for s in 0..n {
            out[s * m + j] = v[s];
        }
    }
    out
}

/// Checks `evaluate` against both oracles.
fn check_against_oracles(mdp: &Mdp, policy: &Policy, gammas: &[f64], horizon: usize) {
    let ev = evaluate(mdp, policy, gammas, horizon, true);
    let tl = ev.timelines.as_ref().expect("timelines asked for");
    let want_tl = oracle_timelines(mdp, policy, horizon);
    let scale_g = want_tl.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    for (i, (&got, &want)) in tl.iter().zip(&want_tl).enumerate() {
        let (s, tau) = (i / horizon, i % horizon + 1);
        assert_close(&format!("{} g_{s}({tau})", policy.name), got, want, scale_g);
    }
    let want_v = oracle_values(mdp, policy, gammas);
    let scale_v = want_v.iter().fold(0.0f64, |a, x| a.max(x.abs()));
    let m = gammas.len();
    for (i, (&got, &want)) in ev.values.iter().zip(&want_v).enumerate() {
        let (s, j) = (i / m, i % m);
        assert_close(
            &format!("{} V_{}({s})", policy.name, gammas[j]),
            got,
            want,
            scale_v,
        );
    }
}

fn action_names(mdp: &Mdp, policy: &Policy) -> Vec<Option<String>> {
    policy
        .actions
        .iter()
        .map(|a| match a {
            Action::None => None,
            Action::Det(i) => Some(mdp.actions[*i].clone()),
            Action::Stochastic(_) => panic!("goal policies are deterministic"),
        })
        .collect()
}

#[test]
fn demo_gridworld_vectors() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/data/demo-gridworld.json"
    ))
    .expect("test data");
    let data: Value = serde_json::from_str(&text).expect("json");
    let cases = data["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 2);
    for case in cases {
        let mdp = parse(&case["mdp"]);
        let states: Vec<String> = serde_json::from_value(case["states"].clone()).expect("states");
        assert_eq!(mdp.states, states);
        assert_eq!(mdp.start, Some(0));
        let policies = make_policies(&mdp, &PolicySpec::Goals).expect("goals");
        assert_eq!(default_spec(&mdp), Ok(PolicySpec::Goals));
        let names: Vec<&str> = policies.iter().map(|p| p.name.as_str()).collect();
        assert_eq!(names, ["A", "B"]);
        for p in &policies {
            let want: Vec<Option<String>> =
                serde_json::from_value(case["policies"][&p.name].clone()).expect("policy");
            assert_eq!(action_names(&mdp, p), want, "policy {}", p.name);
        }
        let horizon = case["horizon"].as_u64().expect("horizon") as usize;
        let gammas: Vec<f64> =
            serde_json::from_value(case["laplace_samples"]["gammas"].clone()).expect("gammas");
        let evals = evaluate_all(&mdp, &policies, &gammas, horizon, true);
        for (p, ev) in policies.iter().zip(&evals) {
            let want_g: Vec<f64> =
                serde_json::from_value(case["timeline_from_start"][&p.name].clone())
                    .expect("timeline");
            assert_eq!(want_g.len(), horizon);
            let tl = ev.timelines.as_ref().expect("timelines");
            let start = mdp.start.expect("start");
            for tau in 1..=horizon {
                assert_close(
                    &format!("{} g({tau})", p.name),
                    tl[start * horizon + tau - 1],
                    want_g[tau - 1],
                    1.0,
                );
            }
            let want_v: Vec<Vec<f64>> =
                serde_json::from_value(case["laplace_samples"]["values"][&p.name].clone())
                    .expect("values");
            assert_eq!(want_v.len(), mdp.n_states());
            for (s, row) in want_v.iter().enumerate() {
                for (j, &want) in row.iter().enumerate() {
                    assert_close(
                        &format!("{} V_{}({})", p.name, gammas[j], mdp.states[s]),
                        ev.values[s * gammas.len() + j],
                        want,
                        2.0,
                    );
                }
            }
            // Also against the oracles.
            check_against_oracles(&mdp, p, &gammas, horizon);
        }
    }
}

fn stochastic_grid() -> Mdp {
    parse(&json!({
        "name": "stochastic",
        "description": "walls, two keys, three reward cells, slip and a step cost",
        "gridworld": {
            "map": ["S...#.", ".#.A..", "...#B.", "A....#"],
            "rewards": {"A": 1.0, "B": 3.5},
            "slip": 0.3,
            "step_reward": -0.1
        }
    }))
}

#[test]
fn stochastic_gridworld_against_oracles() {
    let mdp = stochastic_grid();
    let mut gammas = default_gammas(12, 64);
    gammas.push(0.999);
    let mut policies = make_policies(&mdp, &PolicySpec::Goals).expect("goals");
    policies.extend(
        make_policies(&mdp, &PolicySpec::parse("optimal:0.5,0.95").expect("spec")).expect("opt"),
    );
    assert_eq!(policies.len(), 4);
    for p in &policies {
        check_against_oracles(&mdp, p, &gammas, 80);
    }
}

fn general_doc() -> Value {
    json!({
        "name": "general",
        "actions": ["stay", "go", "risk"],
        "start": "a",
        "transitions": {
            "a": {
                "stay": [[1.0, "a", 0.1, false]],
                "go": [[0.7, "b", 0.0, false], [0.3, "a", -0.2, false]],
                "risk": [[0.5, "win", 5.0, true], [0.25, "lose", -3.0, true], [0.25, "a", 0.0, false]]
            },
            "b": {
                "go": [[0.5, "c", 1.0, false], [0.5, "c", 1.0, false]],
                "stay": [[0.9, "b", 0.0, false], [0.1, "a", 0.5, false]]
            },
            "c": {
                "go": [[0.6, "a", 2.0, false], [0.4, "win", 1.0, true]],
                "risk": [[1.0, "c", 0.0, true]]
            },
            "win": {},
            "lose": {}
        },
        "policies": {
            "mixed": {
                "a": {"stay": 0.2, "go": 0.5, "risk": 0.3},
                "b": {"go": 0.5, "stay": 0.5},
                "c": {"go": 0.75, "risk": 0.25}
            },
            "partial": {"a": "go", "b": {"go": 1.0, "stay": 0.0}, "c": null}
        }
    })
}

#[test]
fn general_mdp_with_stochastic_policy_against_oracles() {
    let mdp = parse(&general_doc());
    assert_eq!(mdp.states, ["a", "b", "c", "win", "lose"]);
    assert_eq!(mdp.terminal, [false, false, false, true, true]);
    assert_eq!(mdp.start, Some(0));
    // Duplicate outcomes are kept.
    assert_eq!(mdp.transitions[1][1].as_ref().map(Vec::len), Some(2));
    assert_eq!(mdp.transitions[1][2], None);
    assert_eq!(default_spec(&mdp), Ok(PolicySpec::Explicit));
    let policies = make_policies(&mdp, &PolicySpec::Explicit).expect("explicit");
    assert_eq!(policies[0].name, "mixed");
    assert_eq!(
        policies[0].actions[0],
        Action::stochastic(vec![(0, 0.2), (1, 0.5), (2, 0.3)])
    );
    assert_eq!(
        policies[0].actions[2],
        Action::stochastic(vec![(1, 0.75), (2, 0.25)])
    );
    // A single action of probability 1 (zeros dropped) is deterministic; a
    // null entry takes no action.
    assert_eq!(
        policies[1].actions,
        [
            Action::Det(1),
            Action::Det(1),
            Action::None,
            Action::None,
            Action::None
        ]
    );
    // A state the policy omits (no entry, not even null) is an error that
    // names the policy and the state.
    let mut omitted = general_doc();
    omitted["policies"]["partial"]
        .as_object_mut()
        .map(|o| o.remove("c"));
    let e = Mdp::from_json(&omitted).expect_err("omitted state");
    assert_eq!(e.path, "policies.partial");
    assert!(
        e.message.contains("policy \"partial\"") && e.message.contains("state \"c\""),
        "{e}"
    );
    let gammas = [0.3, 0.9, 0.99, 0.999, 1.0 - 1.0 / 4096.0];
    for p in &policies {
        check_against_oracles(&mdp, p, &gammas, 60);
    }
    let optimal =
        make_policies(&mdp, &PolicySpec::parse("optimal:0.5,0.99").expect("spec")).expect("opt");
    for p in &optimal {
        assert!(p.actions[..3].iter().all(Action::acts));
        check_against_oracles(&mdp, p, &gammas, 60);
    }
}

#[test]
fn values_match_the_exact_timeline() {
    let mdp = stochastic_grid();
    let policies = make_policies(&mdp, &PolicySpec::Goals).expect("goals");
    let gammas = default_gammas(16, 256);
    let horizon = 5000;
    for p in &policies {
        let ev = evaluate(&mdp, p, &gammas, horizon, true);
        let tl = ev.timelines.as_ref().expect("timelines");
        // By then every path has ended (to far below the tolerance).
        for s in 0..mdp.n_states() {
            assert!(tl[s * horizon + horizon - 1].abs() < 1e-30);
        }
        let m = gammas.len();
        for s in 0..mdp.n_states() {
            for (j, &g) in gammas.iter().enumerate() {
                let mut sum = 0.0;
                let mut w = 1.0;
                for tau in 1..=horizon {
                    sum += w * tl[s * horizon + tau - 1];
                    w *= g;
                }
                assert_close("V from g", ev.values[s * m + j], sum, 4.0);
            }
        }
    }
}

#[test]
fn non_terminating_chains_have_closed_form_values() {
    let mdp = parse(&json!({
        "actions": ["next"],
        "transitions": {
            "x": {"next": [[1.0, "y", 1.0, false]]},
            "y": {"next": [[1.0, "x", 0.0, false]]},
            "z": {"next": [[1.0, "z", 0.5, false]]}
        },
        "policies": {"loop": {"x": "next", "y": "next", "z": "next"}}
    }));
    let policy = &mdp.policies[0];
    let mut gammas = default_gammas(64, 1024);
    gammas.extend([0.1, 0.5, 0.999]);
    let ev = evaluate(&mdp, policy, &gammas, 16, true);
    let m = gammas.len();
    for (j, &g) in gammas.iter().enumerate() {
        let vx = 1.0 / (1.0 - g * g);
        let vz = 0.5 / (1.0 - g);
        let scale = vx.max(vz);
        assert_close(&format!("V_{g}(x)"), ev.values[j], vx, scale * 0.01);
        assert_close(&format!("V_{g}(y)"), ev.values[m + j], g * vx, scale * 0.01);
        assert_close(&format!("V_{g}(z)"), ev.values[2 * m + j], vz, scale * 0.01);
    }
    let tl = ev.timelines.expect("timelines");
    assert_eq!(&tl[..4], &[1.0, 0.0, 1.0, 0.0]);
    assert_eq!(&tl[16..20], &[0.0, 1.0, 0.0, 1.0]);
    assert_eq!(&tl[32..34], &[0.5, 0.5]);
}

#[test]
fn numeric_next_states_and_unlisted_next_states() {
    let mut doc = json!({
        "actions": ["a", "b"],
        "start": 0,
        "transitions": {
            "0": {"a": [[0.5, 1, 0.0, false], [0.5, "7", 1.0, false]], "b": [[1.0, 3, 2.0, true]]},
            "1": {"a": [[1.0, 0, 0.0, false]]},
            "2": {"a": [[1.0, 2, 0.0, true]], "b": [[1.0, "2", 0.0, true]]},
            "9": {}
        }
    });
    // A next state that is not a key of transitions is an error naming it
    // and its outcome (the first one met: "7", in action "a").
    let e = Mdp::from_json(&doc).expect_err("unlisted next state");
    assert_eq!(e.path, "transitions[\"0\"].a[1]");
    assert!(e.message.contains("\"7\""), "{e}");
    doc["transitions"]["7"] = json!({});
    let e = Mdp::from_json(&doc).expect_err("unlisted next state");
    assert_eq!(e.path, "transitions[\"0\"].b[0]");
    assert!(e.message.contains("\"3\""), "{e}");
    doc["transitions"]["3"] = json!({});
    let mdp = parse(&doc);
    // States are the keys of transitions, in file order.
    assert_eq!(mdp.states, ["0", "1", "2", "9", "7", "3"]);
    assert_eq!(mdp.start, Some(0));
    // "2" only loops to itself with reward 0 and done; "9", "7" and "3"
    // have no actions.
    assert_eq!(mdp.terminal, [false, false, true, true, true, true]);
    assert!(mdp.transitions[2].iter().all(Option::is_none));
    assert!(mdp.transitions[4].iter().all(Option::is_none));
    let o = mdp.transitions[0][0].as_ref().expect("a at 0");
    assert_eq!((o[0].next, o[1].next), (1, 4));
    assert_eq!(mdp.transitions[0][1].as_ref().expect("b at 0")[0].next, 5);
    // A general MDP without policies needs --policies.
    assert!(default_spec(&mdp).is_err());
    assert!(make_policies(&mdp, &PolicySpec::Explicit)
        .expect_err("no policies")
        .message
        .contains("--policies"));
    assert!(make_policies(&mdp, &PolicySpec::Goals).is_err());
    // An optimal policy acts at every non-terminal state, and nowhere else.
    let opt = make_policies(&mdp, &PolicySpec::parse("optimal:0.9").expect("spec")).expect("opt");
    assert_eq!(opt[0].name, "optimal@0.9");
    assert_eq!(
        opt[0].actions,
        [
            Action::Det(1),
            Action::Det(0),
            Action::None,
            Action::None,
            Action::None,
            Action::None
        ]
    );
}

#[test]
fn ties_go_to_the_lowest_action() {
    // From "0,0" down-then-right and right-then-down tie: down (index 1) wins.
    let mdp = parse(&json!({"gridworld": {"map": ["S.", ".A"], "rewards": {"A": 1}}}));
    let p = &make_policies(&mdp, &PolicySpec::Goals).expect("goals")[0];
    assert_eq!(
        action_names(&mdp, p),
        [
            Some("down".into()),
            Some("down".into()),
            Some("right".into()),
            None
        ]
    );
    // Optimal: identical actions tie exactly; a margin below the tie
    // tolerance is a tie; a larger one is not.
    let mdp = parse(&json!({
        "actions": ["p", "q", "r"],
        "transitions": {
            "s": {"p": [[1.0, "t", 1.0, true]], "q": [[1.0, "t", 1.0, true]], "r": [[1.0, "t", 1.0, true]]},
            "u": {"p": [[1.0, "t", 1.0, true]], "q": [[1.0, "t", 1.0 + 1e-12, true]]},
            "v": {"p": [[1.0, "t", 1.0, true]], "r": [[1.0, "t", 1.0 + 1e-6, true]]},
            "t": {}
        }
    }));
    let p = &make_policies(&mdp, &PolicySpec::parse("optimal:0.9").expect("spec")).expect("opt")[0];
    assert_eq!(
        p.actions[..3],
        [Action::Det(0), Action::Det(0), Action::Det(2)]
    );
}

#[test]
fn goal_policies_avoid_other_rewards_and_skip_unreachable_cells() {
    // "B" is walled off from the start: policy B acts only next to it.
    let mdp = parse(&json!({"gridworld": {
        "map": ["S.A#.", "...#B"],
        "rewards": {"A": 1, "B": 5}
    }}));
    let policies = make_policies(&mdp, &PolicySpec::Goals).expect("goals");
    let b = &policies[1];
    let acting: Vec<&str> = mdp
        .states
        .iter()
        .zip(&b.actions)
        .filter(|(_, a)| a.acts())
        .map(|(s, _)| s.as_str())
        .collect();
    assert_eq!(acting, ["0,4"]);
    let ev = evaluate(&mdp, b, &[0.9], 8, true);
    assert_eq!(ev.values[0], 0.0);
    // A goal behind the other key is not reached through it.
    let mdp = parse(&json!({"gridworld": {"map": ["SAB"], "rewards": {"A": 1, "B": 1}}}));
    let b = &make_policies(&mdp, &PolicySpec::Goals).expect("goals")[1];
    assert_eq!(b.actions[0], Action::None);
}

#[test]
fn explicit_policies_in_a_gridworld() {
    let mdp = parse(&json!({
        "gridworld": {"map": ["S.A"], "rewards": {"A": 1}},
        "policies": {"east": {"0,0": "right", "0,1": {"right": 0.5, "left": 0.5}, "0,2": "up"}}
    }));
    assert_eq!(default_spec(&mdp), Ok(PolicySpec::Explicit));
    let p = &mdp.policies[0];
    // The entry for the terminal "0,2" is ignored.
    assert_eq!(
        p.actions,
        [
            Action::Det(3),
            Action::stochastic(vec![(2, 0.5), (3, 0.5)]),
            Action::None
        ]
    );
    check_against_oracles(&mdp, p, &[0.5, 0.9, 0.999], 30);
    // null: no action there; an omitted "row,col" is an error naming it.
    let mdp = parse(&json!({
        "gridworld": {"map": ["S.A"], "rewards": {"A": 1}},
        "policies": {"east": {"0,0": "right", "0,1": null}}
    }));
    assert_eq!(
        mdp.policies[0].actions,
        [Action::Det(3), Action::None, Action::None]
    );
    let e = Mdp::from_json(&json!({
        "gridworld": {"map": ["S.A"], "rewards": {"A": 1}},
        "policies": {"east": {"0,0": "right"}}
    }))
    .expect_err("omitted state");
    assert_eq!(e.path, "policies.east");
    assert!(
        e.message.contains("\"east\"") && e.message.contains("\"0,1\""),
        "{e}"
    );
}

#[test]
fn validation_errors_name_the_field() {
    let grid = || json!({"gridworld": {"map": ["S..", ".#A"], "rewards": {"A": 1.0}}, "name": "g"});
    let general = general_doc;
    type Edit = fn(&mut Value);
    let cases: Vec<(&str, Value, Edit, &str)> = vec![
        (
            "ragged map",
            grid(),
            |d| d["gridworld"]["map"][1] = json!(".#"),
            "gridworld.map[1]",
        ),
        (
            "unknown character",
            grid(),
            |d| d["gridworld"]["map"][0] = json!("S.x"),
            "gridworld.map[0]",
        ),
        (
            "two starts",
            grid(),
            |d| d["gridworld"]["map"][1] = json!("S#A"),
            "gridworld.map[1]",
        ),
        (
            "long reward key",
            grid(),
            |d| d["gridworld"]["rewards"]["AB"] = json!(1),
            "gridworld.rewards.AB",
        ),
        (
            "reward key .",
            grid(),
            |d| d["gridworld"]["rewards"]["."] = json!(1),
            "gridworld.rewards[\".\"]",
        ),
        (
            "reward key #",
            grid(),
            |d| d["gridworld"]["rewards"]["#"] = json!(1),
            "gridworld.rewards[\"#\"]",
        ),
        (
            "reward key S",
            grid(),
            |d| d["gridworld"]["rewards"]["S"] = json!(1),
            "gridworld.rewards.S",
        ),
        (
            "reward key without cell",
            grid(),
            |d| d["gridworld"]["rewards"]["B"] = json!(2),
            "gridworld.rewards.B",
        ),
        (
            "reward not a number",
            grid(),
            |d| d["gridworld"]["rewards"]["A"] = json!(null),
            "gridworld.rewards.A",
        ),
        (
            "slip 1",
            grid(),
            |d| d["gridworld"]["slip"] = json!(1.0),
            "gridworld.slip",
        ),
        (
            "negative slip",
            grid(),
            |d| d["gridworld"]["slip"] = json!(-0.1),
            "gridworld.slip",
        ),
        (
            "step reward a string",
            grid(),
            |d| d["gridworld"]["step_reward"] = json!("1"),
            "gridworld.step_reward",
        ),
        (
            "empty map",
            grid(),
            |d| d["gridworld"]["map"] = json!([]),
            "gridworld.map",
        ),
        (
            "empty row",
            grid(),
            |d| d["gridworld"]["map"] = json!([""]),
            "gridworld.map[0]",
        ),
        (
            "row not a string",
            grid(),
            |d| d["gridworld"]["map"][0] = json!(3),
            "gridworld.map[0]",
        ),
        (
            "map not an array",
            grid(),
            |d| d["gridworld"]["map"] = json!("S.A"),
            "gridworld.map",
        ),
        (
            "all walls",
            grid(),
            |d| {
                d["gridworld"]["map"] = json!(["##"]);
                d["gridworld"]["rewards"] = json!({});
            },
            "gridworld.map",
        ),
        (
            "missing rewards",
            grid(),
            |d| {
                d["gridworld"].as_object_mut().map(|o| o.remove("rewards"));
            },
            "gridworld.rewards",
        ),
        (
            "unknown gridworld field",
            grid(),
            |d| d["gridworld"]["walls"] = json!(1),
            "gridworld.walls",
        ),
        (
            "unknown top-level field",
            grid(),
            |d| d["transitions"] = json!({}),
            "transitions",
        ),
        (
            "name not a string",
            grid(),
            |d| d["name"] = json!(1),
            "name",
        ),
        (
            "description not a string",
            grid(),
            |d| d["description"] = json!([]),
            "description",
        ),
        (
            "grid policy unknown state",
            grid(),
            |d| d["policies"] = json!({"p": {"9,9": "up"}}),
            "policies.p[\"9,9\"]",
        ),
        (
            "grid policy unknown action",
            grid(),
            |d| d["policies"] = json!({"p": {"0,0": "north"}}),
            "policies.p[\"0,0\"]",
        ),
        (
            "grid policy omits a state",
            grid(),
            |d| d["policies"] = json!({"p": {"0,0": "right", "0,1": "right", "0,2": null}}),
            "policies.p",
        ),
        (
            "probabilities not summing to 1",
            general(),
            |d| d["transitions"]["a"]["go"][0][0] = json!(0.6),
            "transitions.a.go",
        ),
        (
            "negative probability",
            general(),
            |d| {
                d["transitions"]["a"]["go"] = json!([[1.5, "b", 0, false], [-0.5, "a", 0, false]]);
            },
            "transitions.a.go[1][0]",
        ),
        (
            "empty outcome list",
            general(),
            |d| d["transitions"]["b"]["go"] = json!([]),
            "transitions.b.go",
        ),
        (
            "unknown start",
            general(),
            |d| d["start"] = json!("nowhere"),
            "start",
        ),
        (
            "unknown action in transitions",
            general(),
            |d| d["transitions"]["c"]["jump"] = json!([[1.0, "c", 0, true]]),
            "transitions.c.jump",
        ),
        (
            "duplicate action names",
            general(),
            |d| d["actions"] = json!(["stay", "go", "stay"]),
            "actions[2]",
        ),
        (
            "empty actions",
            general(),
            |d| d["actions"] = json!([]),
            "actions",
        ),
        (
            "action not a string",
            general(),
            |d| d["actions"][1] = json!(2),
            "actions[1]",
        ),
        (
            "missing actions",
            general(),
            |d| {
                d.as_object_mut().map(|o| o.remove("actions"));
            },
            "actions",
        ),
        (
            "outcome of three",
            general(),
            |d| d["transitions"]["a"]["stay"][0] = json!([1.0, "a", 0.1]),
            "transitions.a.stay[0]",
        ),
        (
            "outcome not an array",
            general(),
            |d| d["transitions"]["a"]["stay"][0] = json!({"p": 1}),
            "transitions.a.stay[0]",
        ),
        (
            "done not a boolean",
            general(),
            |d| d["transitions"]["a"]["stay"][0][3] = json!(0),
            "transitions.a.stay[0][3]",
        ),
        (
            "reward a string",
            general(),
            |d| d["transitions"]["a"]["stay"][0][2] = json!("1"),
            "transitions.a.stay[0][2]",
        ),
        (
            "fractional next state",
            general(),
            |d| d["transitions"]["a"]["stay"][0][1] = json!(1.5),
            "transitions.a.stay[0][1]",
        ),
        (
            "next state not a state",
            general(),
            |d| d["transitions"]["a"]["stay"][0][1] = json!("s7"),
            "transitions.a.stay[0]",
        ),
        (
            "numeric next state not a state",
            general(),
            |d| d["transitions"]["b"]["go"][1][1] = json!(4),
            "transitions.b.go[1]",
        ),
        (
            "next state null",
            general(),
            |d| d["transitions"]["a"]["stay"][0][1] = json!(null),
            "transitions.a.stay[0][1]",
        ),
        (
            "empty transitions",
            general(),
            |d| d["transitions"] = json!({}),
            "transitions",
        ),
        (
            "transitions an array",
            general(),
            |d| d["transitions"] = json!([]),
            "transitions",
        ),
        (
            "state not an object",
            general(),
            |d| d["transitions"]["b"] = json!([]),
            "transitions.b",
        ),
        (
            "numeric state label path",
            general(),
            |d| d["transitions"]["3"] = json!({"go": 1}),
            "transitions[\"3\"].go",
        ),
        (
            "unknown top-level field",
            general(),
            |d| d["gamma"] = json!(0.9),
            "gamma",
        ),
        (
            "policies not an object",
            general(),
            |d| d["policies"] = json!(["mixed"]),
            "policies",
        ),
        (
            "policy not an object",
            general(),
            |d| d["policies"]["mixed"] = json!("go"),
            "policies.mixed",
        ),
        (
            "policy unknown state",
            general(),
            |d| d["policies"]["mixed"]["7"] = json!("go"),
            "policies.mixed[\"7\"]",
        ),
        (
            "policy unknown action",
            general(),
            |d| d["policies"]["mixed"]["b"] = json!("fly"),
            "policies.mixed.b",
        ),
        (
            "policy unknown action in distribution",
            general(),
            |d| d["policies"]["mixed"]["b"] = json!({"fly": 1.0}),
            "policies.mixed.b.fly",
        ),
        (
            "policy action not available",
            general(),
            |d| d["policies"]["mixed"]["b"] = json!("risk"),
            "policies.mixed.b",
        ),
        (
            "policy action not available in distribution",
            general(),
            |d| {
                d["policies"]["mixed"]["b"] = json!({"go": 0.5, "risk": 0.5});
            },
            "policies.mixed.b.risk",
        ),
        (
            "policy probabilities not summing to 1",
            general(),
            |d| {
                d["policies"]["mixed"]["b"] = json!({"go": 0.5, "stay": 0.3});
            },
            "policies.mixed.b",
        ),
        (
            "policy negative probability",
            general(),
            |d| {
                d["policies"]["mixed"]["b"] = json!({"go": 1.5, "stay": -0.5});
            },
            "policies.mixed.b.stay",
        ),
        (
            "policy omits a state",
            general(),
            |d| {
                d["policies"]["mixed"]
                    .as_object_mut()
                    .map(|o| o.remove("b"));
            },
            "policies.mixed",
        ),
        (
            "policy entry a number",
            general(),
            |d| d["policies"]["mixed"]["b"] = json!(1),
            "policies.mixed.b",
        ),
        (
            "policy empty distribution",
            general(),
            |d| d["policies"]["mixed"]["b"] = json!({}),
            "policies.mixed.b",
        ),
    ];
    for (what, mut doc, edit, path) in cases {
        edit(&mut doc);
        match Mdp::from_json(&doc) {
            Ok(_) => panic!("{what}: accepted"),
            Err(e) => {
                assert!(
                    e.path.contains(path),
                    "{what}: error at {:?} ({}), expected a path containing {path:?}",
                    e.path,
                    e.message
                );
                assert!(!e.message.is_empty(), "{what}: empty message");
            }
        }
    }
    // Not an object at all.
    let e = Mdp::from_json(&json!([1, 2])).expect_err("array");
    assert!(e.message.contains("object"), "{e}");
    // The base documents themselves are fine, and a terminal entry in an
    // explicit policy is ignored, even with an action not offered there.
    parse(&grid());
    let mut doc = general_doc();
    doc["policies"]["mixed"]["win"] = json!("go");
    let mdp = parse(&doc);
    assert_eq!(mdp.policies[0].actions[3], Action::None);
}

#[test]
fn gridworld_dynamics() {
    let mdp = parse(&json!({"gridworld": {
        "map": ["S#", ".A"], "rewards": {"A": 2.5}, "slip": 0.3, "step_reward": -1
    }}));
    assert_eq!(mdp.states, ["0,0", "1,0", "1,1"]);
    assert_eq!(mdp.actions, ["up", "down", "left", "right"]);
    assert_eq!(mdp.terminal, [false, false, true]);
    // From "1,0", "right" enters A with 0.7; the other moves stay in place
    // (up goes to "0,0").
    let o = mdp.transitions[1][3].as_ref().expect("right");
    assert_eq!(o.len(), 4);
    let into_a: f64 = o.iter().filter(|x| x.next == 2).map(|x| x.prob).sum();
    assert!((into_a - 0.7).abs() < 1e-15);
    assert!(o.iter().all(|x| (x.next == 2) == x.done));
    assert!(o
        .iter()
        .all(|x| x.reward == if x.done { 2.5 } else { -1.0 }));
    let up: Vec<usize> = o.iter().map(|x| x.next).collect();
    assert_eq!(up, [0, 1, 1, 2]);
    // Without slip, one outcome per action.
    let mdp = parse(&json!({"gridworld": {"map": ["SA"], "rewards": {"A": 1}}}));
    assert_eq!(mdp.transitions[0][3].as_ref().map(Vec::len), Some(1));
    assert_eq!(mdp.transitions[0][0].as_ref().map(|o| o[0].next), Some(0));
}

#[test]
fn no_policy_no_reward_and_empty_inputs() {
    let mdp = stochastic_grid();
    let none = Policy {
        name: "idle".into(),
        actions: vec![Action::None; mdp.n_states()],
    };
    let ev = evaluate(&mdp, &none, &[0.5, 0.9], 10, true);
    assert!(ev.values.iter().all(|&v| v == 0.0));
    assert!(ev
        .timelines
        .as_ref()
        .is_some_and(|t| t.iter().all(|&g| g == 0.0)));
    let ev = evaluate(&mdp, &none, &[], 0, false);
    assert!(ev.values.is_empty() && ev.timelines.is_none());
    // A policy naming actions the model does not have is not a panic.
    let odd = Policy {
        name: "odd".into(),
        actions: vec![Action::Det(17); mdp.n_states()],
    };
    let ev = evaluate(&mdp, &odd, &[0.5], 4, true);
    assert!(ev.values.iter().all(|&v| v == 0.0));
}

/// `cargo test --release --test mdp -- --ignored --nocapture`
#[test]
#[ignore]
fn benchmark_open_100x100() {
    for (slip, step) in [(0.0, 0.0), (0.1, 0.0), (0.2, -0.01)] {
        let mut map = vec![".".repeat(100); 100];
        let put = |map: &mut Vec<String>, r: usize, c: usize, ch: char| {
            let mut row: Vec<char> = map[r].chars().collect();
            row[c] = ch;
            map[r] = row.into_iter().collect();
        };
        put(&mut map, 50, 50, 'S');
        put(&mut map, 3, 4, 'A');
        put(&mut map, 97, 10, 'B');
        put(&mut map, 10, 90, 'C');
        put(&mut map, 95, 95, 'D');
        put(&mut map, 60, 20, 'E');
        let doc = json!({"gridworld": {"map": map,
            "rewards": {"A": 1, "B": 2, "C": 3, "D": 4, "E": 0.5},
            "slip": slip, "step_reward": step}});
        let t0 = std::time::Instant::now();
        let mdp = parse(&doc);
        let policies = make_policies(&mdp, &PolicySpec::Goals).expect("goals");
        let t1 = std::time::Instant::now();
        let gammas = default_gammas(64, 1024);
        let evals = evaluate_all(&mdp, &policies, &gammas, 1024, true);
        let t2 = std::time::Instant::now();
        println!(
            "100x100 slip {slip} step reward {step}: {} policies, parse+VI {:.3} s, evaluation {:.3} s, total {:.3} s",
            policies.len(),
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64(),
            (t2 - t0).as_secs_f64()
        );
        assert_eq!(evals.len(), 5);
        assert!((t2 - t0).as_secs_f64() < 10.0);
    }
}
