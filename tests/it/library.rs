//! The `fechner.library/v1` format: written libraries read back identically,
//! and invalid files are refused with the file's name and the first problem.

use crate::support::post;
use fechner::library::Library;
use fechner::maths::discount::{Discount, Order};
use fechner::offline::build::{build, BuildOptions};
use serde_json::{json, Value};

fn demo_mdp() -> Value {
    json!({"name": "demo", "gridworld": {"map": ["S....", ".#..A", "....B"], "rewards": {"A": 1.0, "B": 2.0}, "slip": 0.2, "step_reward": -0.05}})
}

fn demo_library() -> Library {
    let opts = BuildOptions {
        horizon: 64,
        gammas: 8,
        ..BuildOptions::default()
    };
    build(&demo_mdp(), "demo", &opts, &|_, _| {}).expect("demo builds")
}

fn to_value(lib: &Library) -> Value {
    let mut bytes = Vec::new();
    lib.write_json(&mut bytes).unwrap();
    serde_json::from_slice(&bytes).unwrap()
}

/// A library written and read back is the same library.
#[test]
fn write_then_read_is_identity() {
    let lib = demo_library();
    let mut bytes = Vec::new();
    lib.write_json(&mut bytes).unwrap();
    let back = Library::from_json_slice(&bytes, "demo.json").unwrap();
    assert_eq!(lib, back);
    let doc: Value = serde_json::from_slice(&bytes).unwrap();
    assert_eq!(doc["format"], json!("fechner.library/v1"));
    assert_eq!(doc["timelines"]["horizon"], json!(64));
    assert_eq!(doc["model"], demo_mdp());
    assert_eq!(doc["policies"][0]["name"], json!("A"));
}

/// A Laplace-only library (values, no timelines) loads and keeps its horizon.
#[test]
fn laplace_only_library_loads() {
    let mut doc = to_value(&demo_library());
    doc.as_object_mut().unwrap().remove("timelines");
    doc["defaults"] = json!({"k": 10, "horizon": 500});
    let lib = Library::from_json_slice(doc.to_string().as_bytes(), "lap.json").unwrap();
    assert!(!lib.is_exact());
    assert_eq!(lib.horizon(), 500);
    assert_eq!(lib.default_k(), post(10));
    let exact = lib.check_order(Order::Exact).unwrap_err();
    assert!(exact.message.contains("Laplace-only"), "{exact}");
}

/// Stochastic policies are stored as `{"index": probability}` and read back.
#[test]
fn stochastic_policy_actions_round_trip() {
    let mut doc = to_value(&demo_library());
    doc["policies"][0]["actions"][0] = json!({"1": 0.25, "3": 0.75});
    let lib = Library::from_json_slice(doc.to_string().as_bytes(), "s.json").unwrap();
    let again = to_value(&lib);
    assert_eq!(
        again["policies"][0]["actions"][0],
        json!({"1": 0.25, "3": 0.75})
    );
    let d = crate::support::decide_at(
        &lib,
        0,
        post(30),
        &lib.weights(
            &Discount::Horizon {
                steps: 10.0,
                deadline: None,
            },
            post(30),
        )
        .unwrap(),
        None,
    );
    let j = crate::support::decision_json(&lib, 0, &d);
    assert_eq!(j["values"][0]["action"], json!("right"));
    assert_eq!(
        j["values"][0]["action_probs"],
        json!({"down": 0.25, "right": 0.75})
    );
}

/// Every kind of invalid file is refused, naming the file and the problem.
#[test]
fn invalid_files_are_refused() {
    let good = to_value(&demo_library());
    let edit = |f: &dyn Fn(&mut Value)| {
        let mut d = good.clone();
        f(&mut d);
        d.to_string()
    };
    let cases: Vec<(String, &str)> = vec![
        ("{ not json".into(), "not a valid library document"),
        (
            edit(&|d| d["format"] = json!("fechner.library/v0")),
            "format",
        ),
        (
            edit(&|d| d["states"][1] = json!("0,0")),
            "duplicate state label",
        ),
        (edit(&|d| d["actions"][1] = json!("up")), "duplicate action"),
        (
            edit(&|d| d["policies"][1]["name"] = json!("A")),
            "duplicate policy name",
        ),
        (
            edit(&|d| d["policies"][0]["actions"][0] = json!(4)),
            "out of range",
        ),
        (
            edit(&|d| d["policies"][0]["actions"][0] = json!(-1)),
            "out of range",
        ),
        (
            edit(&|d| d["policies"][0]["actions"][0] = json!({"0": 0.5, "1": 0.4})),
            "sum",
        ),
        (
            edit(&|d| d["policies"][0]["actions"][0] = json!("up")),
            "policies[0].actions[0]",
        ),
        (
            edit(&|d| {
                d["policies"][0]["actions"].as_array_mut().unwrap().pop();
            }),
            "one per state",
        ),
        (edit(&|d| d["gammas"][0] = json!(1.0)), "gammas[0]"),
        (
            edit(&|d| d["gammas"][1] = json!(0.0001)),
            "strictly increasing",
        ),
        (
            edit(&|d| {
                d["values"][0][0].as_array_mut().unwrap().pop();
            }),
            "ragged",
        ),
        (
            edit(&|d| {
                d["values"].as_array_mut().unwrap().pop();
            }),
            "values",
        ),
        (edit(&|d| d["values"][0][0][0] = json!("x")), "values"),
        (edit(&|d| d["values"][0][0][0] = json!(null)), "values"),
        (
            edit(&|d| d["timelines"]["horizon"] = json!(63)),
            "timelines.g",
        ),
        (
            edit(&|d| d["timelines"]["horizon"] = json!(0)),
            "timelines.horizon",
        ),
        (
            edit(&|d| d["model"]["gridworld"]["map"][0] = json!("S...")),
            "model",
        ),
        (
            edit(&|d| d["model"]["gridworld"]["map"][0] = json!("S..A.")),
            "the state is terminal",
        ),
        (edit(&|d| d["defaults"]["k"] = json!(0)), "defaults.k"),
        (edit(&|d| d["defaults"]["k"] = json!(1001)), "defaults.k"),
        (edit(&|d| d["extra"] = json!(1)), "unknown field"),
        (
            edit(&|d| {
                d.as_object_mut().unwrap().remove("values");
            }),
            "values",
        ),
        ("1e999".into(), "not a valid library document"),
    ];
    for (text, needle) in cases {
        let Err(err) = Library::from_json_slice(text.as_bytes(), "bad-lib.json") else {
            panic!("accepted a file that should fail with {needle:?}");
        };
        let msg = err.to_string();
        assert!(msg.starts_with("bad-lib.json: "), "{msg}");
        assert!(msg.contains(needle), "{msg:?} lacks {needle:?}");
    }
}

/// Decision values are the weighted sums of the exact timeline.
#[test]
fn decision_values_are_weighted_sums() {
    let lib = demo_library();
    let spec = Discount::Hyperbolic {
        rate: 0.3,
        power: 1.0,
        deadline: None,
    };
    for k in [post(1), post(30), Order::Exact] {
        let w = lib.weights(&spec, k).unwrap();
        assert_eq!(w.len(), lib.horizon());
        for s in 0..lib.n_states() {
            let d = crate::support::decide_at(&lib, s, k, &w, None);
            for &(p, v) in &d.values {
                let g = lib.exact_timeline(s, p).unwrap();
                // The order of summation is the library's choice: equal to
                // rounding, not bit for bit.
                let g = g.to_vec();
                let want: f64 = g.iter().zip(&w).map(|(g, w)| g * w).sum();
                let scale: f64 = g.iter().zip(&w).map(|(g, w)| (g * w).abs()).sum();
                assert!((v - want).abs() <= 1e-14 * scale, "{v} vs {want}");
            }
        }
    }
}

/// The decision of reference §7 built as a `json!` value in the reference's
/// key order and written by serde_json's generic path, with the echoed id
/// (given already compacted) appended as raw text: the oracle of
/// `DecisionView::write_json`.
fn decision_oracle(
    lib: &Library,
    state: usize,
    d: &fechner::decision::Decision,
    id: Option<&str>,
) -> String {
    use fechner::maths::policy::Action;
    let action = |p: usize| match &lib.policies()[p].actions[state] {
        Action::None => Value::Null,
        a => json!(lib.actions()[a.most_probable().unwrap()]),
    };
    let values: Vec<Value> = d
        .values
        .iter()
        .map(|&(p, v)| {
            let mut entry =
                json!({"policy": lib.policies()[p].name, "value": v, "action": action(p)});
            if let Action::Stochastic(dist) = &lib.policies()[p].actions[state] {
                let probs: serde_json::Map<String, Value> = dist
                    .iter()
                    .map(|&(a, q)| (lib.actions()[a].clone(), json!(q)))
                    .collect();
                entry["action_probs"] = Value::Object(probs);
            }
            entry
        })
        .collect();
    let chosen = d.chosen;
    let doc = json!({
        "state": lib.states()[state],
        "policy": chosen.map(|p| lib.policies()[p].name.clone()),
        "action": chosen.map_or(Value::Null, action),
        "value": chosen.and_then(|p| d.values.iter().find(|(q, _)| *q == p)).map(|&(_, v)| v),
        "k": d.k.to_json(),
        "values": values,
    });
    let text = serde_json::to_string(&doc).unwrap();
    match id {
        None => text,
        Some(id) => format!("{},\"id\":{id}}}", &text[..text.len() - 1]),
    }
}

/// `DecisionView::write_json`, the service's writer, gives exactly the
/// bytes of [`decision_oracle`]: every state, deterministic, stochastic and
/// absent actions, subsets, names that need escaping, non-finite values and
/// echoed ids.
#[test]
fn decision_writer_matches_serde() {
    use fechner::decision::{AtState, Decision, DecisionView};
    use serde_json::value::RawValue;
    let mut doc = to_value(&demo_library());
    doc.as_object_mut().unwrap().remove("model");
    doc["states"][1] = json!("a\"b\\c\né\u{1}\u{7f}\u{2028}");
    doc["actions"][2] = json!("left\t→");
    doc["policies"][1]["name"] = json!("Ä \"quoted\"");
    doc["policies"][0]["actions"][0] = json!({"1": 0.25, "3": 0.75});
    doc["policies"][0]["actions"][1] = json!({"0": 0.5, "2": 0.5});
    let lib = Library::from_json_slice(doc.to_string().as_bytes(), "w.json").unwrap();
    // (as sent, as echoed)
    let ids: Vec<Option<(Box<RawValue>, &str)>> = [
        None,
        Some(("7", "7")),
        Some(("\"x\\u00e9\\n\"", "\"x\\u00e9\\n\"")),
        Some((
            "{ \"a\" : [1, 2.5e3 , null, \"b c\"] }",
            "{\"a\":[1,2.5e3,null,\"b c\"]}",
        )),
        Some((
            "123456789012345678901234567890",
            "123456789012345678901234567890",
        )),
    ]
    .into_iter()
    .map(|t| t.map(|(sent, echoed)| (RawValue::from_string(sent.to_string()).unwrap(), echoed)))
    .collect();
    let specs = [
        (
            Discount::Horizon {
                steps: 6.0,
                deadline: None,
            },
            Order::Exact,
        ),
        (
            Discount::Hyperbolic {
                rate: 0.3,
                power: 1.0,
                deadline: None,
            },
            post(5),
        ),
    ];
    let subsets: [Option<&[usize]>; 3] = [None, Some(&[1]), Some(&[0, 1])];
    let check = |s: usize, d: &Decision, id: Option<&(Box<RawValue>, &str)>| {
        let at = AtState::new(&lib, s);
        let view = DecisionView::new(&at, d, id.map(|(raw, _)| &**raw));
        let mut fast = Vec::new();
        view.write_json(&mut fast);
        let oracle = decision_oracle(&lib, s, d, id.map(|&(_, echoed)| echoed));
        assert_eq!(String::from_utf8_lossy(&fast), oracle);
        serde_json::from_slice::<Value>(&fast).expect("valid JSON");
    };
    let mut checked = 0;
    for (discount, k) in &specs {
        let w = lib.weights(discount, *k).unwrap();
        for s in 0..lib.n_states() {
            for subset in subsets {
                for id in &ids {
                    check(
                        s,
                        &crate::support::decide_at(&lib, s, *k, &w, subset),
                        id.as_ref(),
                    );
                    checked += 1;
                }
            }
        }
    }
    for values in [
        vec![(0, f64::NAN), (1, f64::INFINITY)],
        vec![(0, -0.0), (1, -5e-324)],
        vec![(0, 1e300), (1, f64::NEG_INFINITY)],
    ] {
        for chosen in [None, Some(0), Some(1)] {
            let d = Decision {
                k: post(1000),
                chosen,
                values: values.clone(),
                error_bound: None,
            };
            check(1, &d, None);
            checked += 1;
        }
    }
    assert!(checked > 100, "{checked}");
}
