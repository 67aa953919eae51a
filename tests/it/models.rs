//! Model libraries (reference §5.7, §7.11): networks over observations read
//! with tract, held to onnxruntime's outputs, to the tabular library they
//! encode, and served over HTTP like libraries (decide, batch, episodes,
//! timelines, reload), with every refusal a 4xx that says what to fix.
//!
//! The networks are `tests/data/models/*.onnx`, made by
//! `tests/data/models/make.py`; the vectors of `tests/data/models/oracle/`
//! are onnxruntime's outputs for fixed inputs (not fechner's).

use crate::support::tolerance::ONNX_RELATIVE;
use crate::support::{data_file, spawn_state, test_config, TestApp};
use fechner::model::ModelLibrary;
use fechner::server::{load_set, AppState};
use serde_json::{json, Value};
use std::path::Path;

fn models_dir() -> std::path::PathBuf {
    data_file("models")
}

/// A server on `tests/data/models` (the model libraries and the tabular
/// `onehot-table`), reloading from a copy of it.
pub(crate) async fn spawn_models() -> TestApp {
    let dir = tempfile::tempdir().expect("a temporary directory");
    copy_dir(&models_dir(), dir.path());
    let set = load_set(dir.path()).expect("tests/data/models loads");
    let state = AppState::from_set(set, test_config(&dir));
    spawn_state(state, dir).await
}

fn copy_dir(from: &Path, to: &Path) {
    for entry in std::fs::read_dir(from).expect("read dir") {
        let path = entry.expect("entry").path();
        if path.is_file() {
            std::fs::copy(&path, to.join(path.file_name().expect("a name"))).expect("copy");
        }
    }
}

/// tract's outputs for the oracle inputs agree with onnxruntime's within
/// [`ONNX_RELATIVE`] (relative to max(|x|, 1)); the actions read from them
/// are onnxruntime's (largest score, or the index).
#[test]
fn tract_agrees_with_onnxruntime() {
    for name in ["mlp", "qheads", "onehot"] {
        let lib = ModelLibrary::load(&models_dir().join(format!("{name}.json")))
            .unwrap_or_else(|e| panic!("{e}"));
        let oracle: Value = serde_json::from_slice(
            &std::fs::read(models_dir().join(format!("oracle/{name}.json"))).expect("oracle"),
        )
        .expect("JSON");
        assert!(oracle["source"]
            .as_str()
            .unwrap_or("")
            .starts_with("onnxruntime"));
        let inputs: Vec<Vec<f32>> =
            serde_json::from_value(oracle["inputs"].clone()).expect("inputs");
        let flat: Vec<f32> = inputs.iter().flatten().copied().collect();
        let out = lib.run(&flat, inputs.len()).expect("the network runs");
        let outputs = oracle["outputs"].as_object().expect("outputs");
        let (values_name, values) = outputs.iter().next().expect("a values output");
        let want: Vec<f64> = serde_json::from_value(values["data"].clone()).expect("data");
        let per = want.len() / inputs.len();
        let mut worst = 0.0f64;
        for (i, _) in inputs.iter().enumerate() {
            let got = out.values(i);
            assert_eq!(got.len(), per, "{name}: {values_name} per observation");
            for (g, w) in got.iter().zip(&want[i * per..(i + 1) * per]) {
                let err = (f64::from(*g) - w).abs() / w.abs().max(1.0);
                worst = worst.max(err);
            }
        }
        eprintln!("{name}: tract vs onnxruntime, largest relative difference {worst:.1e}");
        assert!(
            worst <= ONNX_RELATIVE,
            "{name}: tract vs onnxruntime {worst:e}"
        );
        if let Some(actions) = outputs.get("actions") {
            let shape: Vec<usize> =
                serde_json::from_value(actions["shape"].clone()).expect("shape");
            let data: Vec<f64> = serde_json::from_value(actions["data"].clone()).expect("data");
            let p = lib.rows().len();
            for i in 0..inputs.len() {
                let at = lib.at(&out, i);
                for r in 0..p {
                    let want = if shape.len() == 3 {
                        let a = shape[2];
                        let s = &data[(i * p + r) * a..(i * p + r + 1) * a];
                        let best = s.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
                        s.iter().position(|&x| x == best)
                    } else {
                        let a = data[i * p + r];
                        (a >= 0.0).then_some(a as usize)
                    };
                    use fechner::decision::Describe;
                    let got = at
                        .action(r)
                        .and_then(fechner::maths::policy::Action::most_probable);
                    assert_eq!(got, want, "{name}: observation {i}, row {r}");
                }
            }
        }
    }
}

fn horizon(steps: u32) -> Value {
    json!({"kind": "horizon", "steps": steps})
}

/// Without its `state`/`index` key, a decision's JSON.
fn body_of(mut d: Value) -> Value {
    if let Some(o) = d.as_object_mut() {
        o.remove("state");
        o.remove("index");
    }
    d
}

/// The network linear in one-hot observations whose weights are
/// `onehot-table`'s samples decides as that library does, for every state
/// and every spec of a table, at several k: the same policy, action, values
/// and error bound; each batch runs the network once for all the states.
#[tokio::test]
async fn one_hot_network_decides_as_its_table() {
    let app = spawn_models().await;
    let table: Value = app.get("/v1/libraries/onehot-table").await.json();
    let n = table["states"].as_u64().expect("states") as usize;
    let specs = [
        horizon(1),
        horizon(3),
        horizon(8),
        horizon(20),
        horizon(60),
        json!({"kind": "hyperbolic", "rate": 0.05}),
        json!({"kind": "hyperbolic", "rate": 1.0, "deadline": 30}),
        json!({"kind": "exponential", "gamma": 0.9}),
        json!({"kind": "window", "from": 10, "to": 40}),
    ];
    let mut compared = 0;
    for spec in &specs {
        for k in [1, 3, 5] {
            let states: Vec<Value> = (0..n)
                .map(|s| json!({"state": s, "discount": spec, "k": k}))
                .collect();
            let observations: Vec<Value> = (0..n)
                .map(|s| {
                    let mut o = vec![0.0; n];
                    o[s] = 1.0;
                    json!({"observation": o, "discount": spec, "k": k})
                })
                .collect();
            let a = app
                .post(
                    "/v1/libraries/onehot-table/decide/batch",
                    &json!({"requests": states}),
                )
                .await
                .json();
            let b = app
                .post(
                    "/v1/libraries/onehot/decide/batch",
                    &json!({"requests": observations}),
                )
                .await
                .json();
            for s in 0..n {
                let (x, y) = (&a["results"][s], &b["results"][s]);
                assert!(
                    x.get("error").is_none() && y.get("error").is_none(),
                    "{x} {y}"
                );
                assert_eq!(
                    body_of(x.clone()),
                    body_of(y.clone()),
                    "state {s}, {spec}, k {k}"
                );
                assert!(y["error_bound"].as_f64().is_some());
                compared += 1;
            }
        }
    }
    assert_eq!(compared, n * specs.len() * 3);
    // One state through the lone decide, too.
    let mut o = vec![0.0; n];
    o[3] = 1.0;
    let lone = app
        .decide("onehot", json!({"observation": o, "discount": horizon(20)}))
        .await
        .json();
    let tab = app
        .decide("onehot-table", json!({"state": 3, "discount": horizon(20)}))
        .await
        .json();
    assert_eq!(body_of(lone.clone()), body_of(tab));
    assert_eq!(lone["k"], 5);
}

/// Decide, batch, episodes and timelines on a model library; refusals name
/// what to send.
#[tokio::test]
async fn requests_on_a_model_library() {
    let app = spawn_models().await;
    let obs: Vec<f64> = (0..8).map(|i| f64::from(i) * 0.1).collect();
    let d = app
        .decide(
            "mlp",
            json!({"observation": obs, "discount": horizon(20), "id": 7}),
        )
        .await;
    assert_eq!(d.status, 200, "{}", d.text);
    let d = d.json();
    assert_eq!(d["k"], 3);
    assert_eq!(d["id"], 7);
    assert!(d["index"].as_u64().is_some_and(|i| i < 4));
    assert!(d["error_bound"].as_f64().is_some());
    assert!(["left", "stay", "right"].contains(&d["action"].as_str().unwrap_or("")));
    assert_eq!(d["values"].as_array().map(Vec::len), Some(4));

    // A subset of rows.
    let sub = app
        .decide(
            "mlp",
            json!({"observation": obs, "discount": horizon(20), "policies": ["p1", "p3"]}),
        )
        .await
        .json();
    assert_eq!(sub["values"].as_array().map(Vec::len), Some(2));

    // A batch equals the lone decides, a bad item failing on its own.
    let items: Vec<Value> = (0..5)
        .map(|i| {
            let o: Vec<f64> = (0..8).map(|j| f64::from(i * 8 + j) * 0.05 - 1.0).collect();
            json!({"observation": o, "discount": horizon(5 + 10 * i as u32), "id": i})
        })
        .chain([json!({"observation": [1.0], "discount": horizon(5), "id": "short"})])
        .collect();
    let batch = app
        .post(
            "/v1/libraries/mlp/decide/batch",
            &json!({"requests": items}),
        )
        .await
        .json();
    for (i, item) in items.iter().enumerate() {
        let lone = app.decide("mlp", item.clone()).await;
        if i == 5 {
            let e = &batch["results"][i];
            assert_eq!(e["id"], "short");
            let detail = e["error"]["detail"].as_str().unwrap_or("");
            assert!(detail.contains("has 1 numbers, expected 8"), "{detail}");
            assert_eq!(lone.status, 422);
        } else {
            assert_eq!(batch["results"][i], lone.json(), "item {i}");
        }
    }

    // A batch of no valid item (or none at all) runs no network and fails no request.
    for requests in [
        json!([]),
        json!([{"observation": [1.0], "discount": horizon(5)}, 3]),
    ] {
        let r = app
            .post(
                "/v1/libraries/mlp/decide/batch",
                &json!({"requests": requests}),
            )
            .await;
        assert_eq!(r.status, 200, "{}", r.text);
        assert!(r.json()["results"]
            .as_array()
            .is_some_and(|a| a.iter().all(|x| x.get("error").is_some())));
    }

    // Q-heads: the chosen row is the action.
    let q = app
        .decide(
            "qheads",
            json!({"observation": [0.3, -0.2], "discount": horizon(10)}),
        )
        .await
        .json();
    assert_eq!(q["policy"], q["action"]);
    assert_eq!(q["values"][1]["action"], "wait");

    // An episode: each step decides as a decide with the spec shifted.
    let start = app
        .post(
            "/v1/libraries/mlp/episodes",
            &json!({"observation": obs, "discount": horizon(20)}),
        )
        .await;
    assert_eq!(start.status, 201, "{}", start.text);
    let ep = start.json()["episode"].as_str().expect("an id").to_string();
    let next: Vec<f64> = obs.iter().map(|x| x + 0.5).collect();
    let step = app
        .post(
            &format!("/v1/episodes/{ep}/step"),
            &json!({"observation": next}),
        )
        .await
        .json();
    assert_eq!(step["t"], 1);
    let plain = app
        .decide("mlp", json!({"observation": next, "discount": horizon(19)}))
        .await
        .json();
    assert_eq!(step["decision"], plain);
    let bad_step = app
        .post(&format!("/v1/episodes/{ep}/step"), &json!({"state": "0,0"}))
        .await
        .problem(422);
    assert!(
        bad_step["detail"]
            .as_str()
            .unwrap_or("")
            .contains("observation"),
        "{bad_step}"
    );
    // The refused step did not move the clock.
    let again = app
        .post(
            &format!("/v1/episodes/{ep}/step"),
            &json!({"observation": next}),
        )
        .await
        .json();
    assert_eq!(again["t"], 2);

    // Timelines at an observation.
    let t = app
        .post(
            "/v1/libraries/mlp/timeline",
            &json!({"observation": obs, "policy": "p2", "k": 3, "points": 16}),
        )
        .await;
    assert_eq!(t.status, 200, "{}", t.text);
    let t = t.json();
    assert_eq!(t["tau"].as_array().map(Vec::len), Some(16));
    assert_eq!(t["g"].as_array().map(Vec::len), Some(16));

    // Summaries.
    let s = app.get("/v1/libraries/mlp").await.json();
    assert_eq!(
        (
            s["observation_size"].clone(),
            s["heads"].clone(),
            s["timeline_source"].clone()
        ),
        (json!(8), json!("policies"), json!("network"))
    );
    let all = app.get("/v1/libraries").await.json();
    let ids: Vec<&str> = all["libraries"]
        .as_array()
        .expect("libraries")
        .iter()
        .filter_map(|l| l["id"].as_str())
        .collect();
    assert_eq!(ids, ["mlp", "onehot", "onehot-table", "qheads"]);
    assert_eq!(app.get("/readyz").await.json()["libraries"], 4);
}

/// What a model library refuses, and a tabular library refuses of it: 422s
/// whose detail says what to send.
#[tokio::test]
async fn refusals_say_what_to_send() {
    let app = spawn_models().await;
    let obs = json!([0.0, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7]);
    let cases = [
        (
            "/v1/libraries/mlp/decide",
            json!({"state": 0, "discount": horizon(5)}),
            "takes \"observation\"",
        ),
        (
            "/v1/libraries/mlp/decide",
            json!({"discount": horizon(5)}),
            "observation: required",
        ),
        (
            "/v1/libraries/mlp/decide",
            json!({"observation": [1, 2, 3], "discount": horizon(5)}),
            "observation: has 3 numbers, expected 8",
        ),
        (
            "/v1/libraries/mlp/decide",
            json!({"observation": [0, 0, 1e39, 0, 0, 0, 0, 0], "discount": horizon(5)}),
            "observation[2]: 1e39 is beyond the range of f32",
        ),
        (
            "/v1/libraries/mlp/decide",
            json!({"observation": [0, "1", 0, 0, 0, 0, 0, 0], "discount": horizon(5)}),
            "observation[1]: must be a number, got a string",
        ),
        (
            "/v1/libraries/mlp/decide",
            json!({"observation": [0, 0, 0, 0, 0, 0, 0, null], "discount": horizon(5)}),
            "observation[7]: must be a number, got null",
        ),
        (
            "/v1/libraries/mlp/decide",
            json!({"observation": obs, "discount": horizon(5), "k": "exact"}),
            "k: \"exact\"",
        ),
        (
            "/v1/libraries/mlp/decide",
            json!({"observation": obs, "discount": horizon(5), "k": 999}),
            "max_k",
        ),
        (
            "/v1/libraries/mlp/decide",
            json!({"observation": obs, "discount": horizon(5), "policies": ["nope"]}),
            "policies[0]: unknown row",
        ),
        (
            "/v1/libraries/mlp/decide",
            json!({"observation": obs, "discount": horizon(5), "colour": 1}),
            "colour: unknown field; accepted:",
        ),
        (
            "/v1/libraries/onehot-table/decide",
            json!({"observation": obs, "discount": horizon(5)}),
            "takes \"state\"",
        ),
        (
            "/v1/libraries/onehot-table/episodes",
            json!({"observation": obs, "discount": horizon(5)}),
            "takes \"state\"",
        ),
        (
            "/v1/libraries/onehot-table/timeline",
            json!({"observation": obs, "policy": "A"}),
            "GET /v1/libraries/onehot-table/timeline?state=",
        ),
        (
            "/v1/libraries/mlp/rollout",
            json!({"observation": obs, "discount": horizon(5)}),
            "environment",
        ),
        (
            "/v1/libraries/mlp/timeline",
            json!({"observation": obs, "policy": "p9"}),
            "policy: unknown row",
        ),
        (
            "/v1/libraries/mlp/timeline",
            json!({"observation": obs, "policy": "p0", "points": 1}),
            "points = 1 is out of range",
        ),
        (
            "/v1/libraries/mlp/episodes",
            json!({"observation": [1.0], "discount": horizon(5)}),
            "observation: has 1 numbers",
        ),
    ];
    for (path, body, want) in cases {
        let r = app.post(path, &body).await;
        let p = r.problem(422);
        let detail = p["detail"].as_str().unwrap_or("");
        assert!(
            detail.contains(want),
            "{path} {body}: {detail:?} lacks {want:?}"
        );
    }
    // The number that is not finite, sent as text.
    let text = r#"{"observation": [0, 0, 0, 1e999, 0, 0, 0, 0], "discount": {"kind": "horizon", "steps": 5}}"#;
    let p = app
        .post_text("/v1/libraries/mlp/decide", text)
        .await
        .problem(422);
    assert!(
        p["detail"]
            .as_str()
            .unwrap_or("")
            .contains("observation[3]: must be a finite number"),
        "{p}"
    );
    let g = app
        .get("/v1/libraries/mlp/timeline?state=0&policy=p0")
        .await
        .problem(422);
    assert!(g["detail"].as_str().unwrap_or("").contains("POST"), "{g}");
}

/// A manifest whose network does not match it, or gives non-finite outputs,
/// is refused with the manifest's name and the problem; so is a directory
/// reload, which keeps the set in service.
#[tokio::test]
async fn bad_manifests_are_refused() {
    let manifest: Value =
        serde_json::from_slice(&std::fs::read(models_dir().join("mlp.json")).expect("mlp.json"))
            .expect("JSON");
    let change = |key: &str, v: Value| {
        let mut m = manifest.clone();
        if v.is_null() {
            m.as_object_mut().expect("object").remove(key);
        } else {
            m[key] = v;
        }
        m
    };
    let gammas16: Vec<f64> = manifest["gammas"].as_array().expect("gammas")[..16]
        .iter()
        .filter_map(Value::as_f64)
        .collect();
    let cases = [
        (
            change("observation_size", json!(7)),
            "does not take input \"obs\" of shape [N, 7]",
        ),
        (
            {
                let mut m = change("gammas", json!(gammas16));
                m.as_object_mut().expect("object").remove("defaults");
                m
            },
            "expected f32 of shape [N, 4, 16] or [N, 64]",
        ),
        (
            change("policies", json!(["a", "b", "c"])),
            "expected f32 of shape [N, 3, 32]",
        ),
        (
            change("values", json!("nope")),
            "outputs [\"nope\", \"actions\"]",
        ),
        (
            change("input", json!("x")),
            "input: the network's input is \"obs\", not \"x\"",
        ),
        (change("onnx", json!("missing.onnx")), "missing.onnx"),
        (
            change("action_names", json!(["l", "r"])),
            "actions: output \"actions\"",
        ),
        (
            change("action_names", Value::Null),
            "action_names: required",
        ),
        (change("precision", json!(0)), "precision"),
        (change("heads", json!("states")), "heads"),
        (change("colour", json!("red")), "unknown field `colour`"),
        (change("defaults", json!({"k": 999})), "defaults.k"),
    ];
    for (m, want) in cases {
        let dir = tempfile::tempdir().expect("dir");
        std::fs::copy(models_dir().join("mlp.onnx"), dir.path().join("mlp.onnx")).expect("copy");
        std::fs::write(dir.path().join("mlp.json"), m.to_string()).expect("write");
        let err = load_set(dir.path()).expect_err("refused");
        assert!(err.source.ends_with("mlp.json"), "{err}");
        assert!(err.problem.contains(want), "{err} lacks {want:?}");
    }
    let err = load_set(&models_dir().join("bad")).expect_err("refused");
    assert!(err.source.ends_with("nonfinite.json"), "{err}");
    assert!(
        err.problem.contains("not finite on the probe input"),
        "{err}"
    );

    // Reload: a good directory brings model libraries in; a bad one is
    // refused whole and the set in service stays.
    let app = crate::support::spawn_app().await;
    copy_dir(&models_dir(), app.dir.path());
    let r = app.reload(Some(crate::support::ADMIN_TOKEN)).await;
    assert_eq!(r.status, 200, "{}", r.text);
    assert_eq!(
        r.json()["libraries"],
        json!(["mlp", "onehot", "onehot-table", "qheads"])
    );
    std::fs::write(
        app.dir.path().join("qheads.json"),
        change("observation_size", json!(5)).to_string(),
    )
    .expect("write");
    let p = app
        .reload(Some(crate::support::ADMIN_TOKEN))
        .await
        .problem(422);
    assert!(
        p["detail"].as_str().unwrap_or("").contains("qheads.json"),
        "{p}"
    );
    assert_eq!(app.get("/v1/libraries/mlp").await.status, 200);
}

/// An observation's numbers are read alike whatever else the body holds
/// (here: `"state": null`, taken as absent), to the decision's last digit:
/// integers, exponents, negative zero, numbers rounded on their way to f32;
/// and its errors name the index at fault.
#[tokio::test]
async fn plain_and_detailed_observation_bodies_decide_alike() {
    let app = spawn_models().await;
    let observations = [
        "[0.1, -0.2, 0.3, 0.05, -0.4, 0.25, 0.0, 0.6]",
        "[1, -2, 3, 0, -0, 7, 100, -100]",
        "[1e-7, -2.5E+1, 3.0e0, 1e-45, -1.17549435e-38, 0.333333333333333333333, 2, 1E2]",
        "[0.30000000000000004, 1.0000001, 16777217, -0.0, 5e-324, 1e-300, 3.4028234e38, -1]",
    ];
    for obs in observations {
        let plain = format!(
            r#"{{"observation": {obs}, "discount": {{"kind": "horizon", "steps": 20}}, "id": "x"}}"#
        );
        let detailed = format!(
            r#"{{"state": null, "observation": {obs}, "discount": {{"kind": "horizon", "steps": 20}}, "id": "x"}}"#
        );
        let (a, b) = (
            app.post_text("/v1/libraries/mlp/decide", &plain).await,
            app.post_text("/v1/libraries/mlp/decide", &detailed).await,
        );
        assert_eq!(a.status, 200, "{obs}: {}", a.text);
        assert_eq!(a.text, b.text, "{obs}");
    }
    for (obs, detail) in [
        (
            "[1, 2]",
            "observation: has 2 numbers, expected 8 (the library's observation_size)",
        ),
        (
            "[1, 2, 3, 4, 5, 6, 7, 1e39]",
            "observation[7]: 1e39 is beyond the range of f32, the network's input type",
        ),
        (
            "[1, 2, 3, 4, 5, 6, 7, 1e999]",
            "observation[7]: must be a finite number, got 1e999",
        ),
        (
            "[1, 2, 3, \"4\", 5, 6, 7, 8]",
            "observation[3]: must be a number, got a string",
        ),
    ] {
        let body =
            format!(r#"{{"observation": {obs}, "discount": {{"kind": "horizon", "steps": 20}}}}"#);
        let p = app
            .post_text("/v1/libraries/mlp/decide", &body)
            .await
            .problem(422);
        assert_eq!(p["detail"], detail, "{obs}");
    }
}
