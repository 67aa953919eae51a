//! The real `fechner` binary: `build` and `decide`, their output and every
//! error path (exit status 2 for bad input, 1 for anything else).

use crate::support::tolerance::DEMO_VALUE_TOL;
use serde_json::{json, Value};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const DEMO_MDP: &str = r#"{"name": "demo", "gridworld": {"map": ["S....", ".#..A", "....B"], "rewards": {"A": 1.0, "B": 2.0}, "slip": 0.0, "step_reward": 0.0}}"#;

fn fechner(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_fechner"))
        .args(args)
        .output()
        .expect("the binary runs")
}

fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).expect("write test file");
    p
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Runs `fechner decide LIBRARY ARGS…`, which must succeed, and parses the
/// decision JSON it prints alone on stdout.
fn decide_ok(lib: &Path, args: &[&str]) -> Value {
    let mut all = vec!["decide", lib.to_str().unwrap()];
    all.extend_from_slice(args);
    let o = fechner(&all);
    assert!(o.status.success(), "decide failed: {}", stderr(&o));
    serde_json::from_slice(&o.stdout).expect("stdout is the decision JSON alone")
}

fn build_demo(dir: &Path) -> PathBuf {
    let mdp = write(dir, "demo.mdp.json", DEMO_MDP);
    let out = dir.join("demo.json");
    let o = fechner(&[
        "build",
        mdp.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--horizon",
        "64",
    ]);
    assert!(o.status.success(), "build failed: {}", stderr(&o));
    out
}

/// `build` then `decide` reproduces the demo vectors' decisions at the start.
#[test]
fn build_and_decide_match_the_demo_vectors() {
    let dir = tempfile::tempdir().unwrap();
    let lib = build_demo(dir.path());
    let vectors: Value = serde_json::from_str(
        &std::fs::read_to_string(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/tests/data/demo-gridworld.json"
        ))
        .unwrap(),
    )
    .unwrap();
    let case = &vectors["cases"][0];
    for d in case["decisions"].as_array().unwrap() {
        let k = match &d["k"] {
            Value::String(s) => s.clone(),
            v => v.to_string(),
        };
        let discount = d["discount"].to_string();
        let got = decide_ok(
            &lib,
            &[
                d["state"].as_str().unwrap(),
                "--discount",
                &discount,
                "--k",
                &k,
            ],
        );
        assert_eq!(got["policy"], d["policy"], "{d}");
        assert_eq!(got["state"], d["state"]);
        for v in got["values"].as_array().unwrap() {
            let name = v["policy"].as_str().unwrap();
            let want = d["values"][name].as_f64().unwrap();
            let have = v["value"].as_f64().unwrap();
            assert!(
                (want - have).abs() <= DEMO_VALUE_TOL,
                "{name}: {have} vs {want} for {d}"
            );
        }
    }
}

/// `decide` takes a state index where no label matches, and the library's default k.
#[test]
fn decide_by_index_and_default_k() {
    let dir = tempfile::tempdir().unwrap();
    let lib = build_demo(dir.path());
    let got = decide_ok(
        &lib,
        &["0", "--discount", r#"{"kind":"horizon","steps":6}"#],
    );
    assert_eq!(got["state"], json!("0,0"));
    assert_eq!(got["k"], json!(30));
    assert_eq!(got["policy"], json!("B"));
    assert_eq!(got["action"], json!("down"));
}

/// The README's example decision is what `fechner decide fig5` (the built-in
/// library, found by its id as `serve` finds it) prints, byte for byte.
#[test]
fn readme_example_decision_is_current() {
    let readme =
        std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
    let shown = readme
        .lines()
        .skip_while(|l| !l.starts_with("$ api/examples/decide.sh"))
        .nth(1)
        .expect("the README shows decide.sh's answer");
    let o = fechner(&[
        "decide",
        "fig5",
        "0,0",
        "--discount",
        r#"{"kind":"horizon","steps":20}"#,
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(String::from_utf8_lossy(&o.stdout).trim_end(), shown);
}

/// A terminal state has no decision: policy and action are null.
#[test]
fn decide_in_a_terminal_state() {
    let dir = tempfile::tempdir().unwrap();
    let lib = build_demo(dir.path());
    let got = decide_ok(
        &lib,
        &[
            "1,4",
            "--discount",
            r#"{"kind":"horizon","steps":6}"#,
            "--k",
            "exact",
        ],
    );
    assert_eq!(got["policy"], Value::Null);
    assert_eq!(got["action"], Value::Null);
    assert_eq!(got["value"], Value::Null);
}

/// A Laplace-only build writes values and no timelines.
#[test]
fn build_without_timelines() {
    let dir = tempfile::tempdir().unwrap();
    let mdp = write(dir.path(), "demo.mdp.json", DEMO_MDP);
    let out = dir.path().join("lap.json");
    let o = fechner(&[
        "build",
        mdp.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--no-timelines",
        "--gammas",
        "16",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let doc: Value = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    assert!(doc.get("timelines").is_none());
    assert_eq!(doc["gammas"].as_array().unwrap().len(), 16);
    assert_eq!(doc["defaults"]["horizon"], json!(256));
}

/// Every input error of `build` exits with status 2 and names the problem.
#[test]
fn build_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let good = write(d, "good.json", DEMO_MDP);
    let ragged = write(
        d,
        "ragged.json",
        r#"{"gridworld": {"map": ["S..", ".."], "rewards": {}}}"#,
    );
    let unknown_char = write(
        d,
        "char.json",
        r#"{"gridworld": {"map": ["S.X"], "rewards": {}}}"#,
    );
    let no_cell = write(
        d,
        "nocell.json",
        r#"{"gridworld": {"map": ["S.A"], "rewards": {"A": 1, "B": 2}}}"#,
    );
    let bad_probs = write(
        d,
        "probs.json",
        r#"{"actions": ["go"], "transitions": {"0": {"go": [[0.5, "1", 1.0, true]]}, "1": {}}, "policies": {"p": {"0": "go"}}}"#,
    );
    let bad_policy = write(
        d,
        "policy.json",
        r#"{"actions": ["go"], "transitions": {"0": {"go": [[1.0, "1", 1.0, true]]}, "1": {}}, "policies": {"p": {"7": "go"}}}"#,
    );
    let no_policies = write(
        d,
        "nopol.json",
        r#"{"actions": ["go"], "transitions": {"0": {"go": [[1.0, "1", 1.0, true]]}, "1": {}}}"#,
    );
    let not_json = write(d, "bad.json", "{ not json");
    let out = d.join("out.json");
    let out = out.to_str().unwrap();
    let missing = d.join("missing.json");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["build", missing.to_str().unwrap(), "-o", out],
            "cannot read",
        ),
        (
            vec!["build", not_json.to_str().unwrap(), "-o", out],
            "not valid JSON",
        ),
        (vec!["build", ragged.to_str().unwrap(), "-o", out], "map"),
        (
            vec!["build", unknown_char.to_str().unwrap(), "-o", out],
            "map",
        ),
        (vec!["build", no_cell.to_str().unwrap(), "-o", out], "B"),
        (vec!["build", bad_probs.to_str().unwrap(), "-o", out], "sum"),
        (vec!["build", bad_policy.to_str().unwrap(), "-o", out], "7"),
        (
            vec!["build", no_policies.to_str().unwrap(), "-o", out],
            "--policies",
        ),
        (
            vec![
                "build",
                good.to_str().unwrap(),
                "-o",
                out,
                "--policies",
                "best",
            ],
            "--policies",
        ),
        (
            vec![
                "build",
                good.to_str().unwrap(),
                "-o",
                out,
                "--policies",
                "optimal:1.5",
            ],
            "(0, 1)",
        ),
        (
            vec![
                "build",
                good.to_str().unwrap(),
                "-o",
                out,
                "--policies",
                "explicit",
            ],
            "polic",
        ),
        (
            vec!["build", good.to_str().unwrap(), "-o", out, "--gammas", "0"],
            "--gammas",
        ),
        (
            vec!["build", good.to_str().unwrap(), "-o", out, "--horizon", "0"],
            "--horizon",
        ),
        (
            vec!["build", good.to_str().unwrap(), "-o", out, "--k", "0"],
            "--k",
        ),
        (
            vec![
                "build",
                good.to_str().unwrap(),
                "-o",
                out,
                "--k",
                "exact",
                "--no-timelines",
            ],
            "exact",
        ),
        (
            vec![
                "build",
                good.to_str().unwrap(),
                "-o",
                out,
                "--gammas",
                "many",
            ],
            "invalid value",
        ),
    ];
    for (args, needle) in cases {
        let o = fechner(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(needle),
            "{args:?}: stderr {:?} lacks {needle:?}",
            stderr(&o)
        );
        assert!(!stderr(&o).contains("panicked"), "{args:?}");
    }
}

/// A next state that no one declared, and a state a policy leaves without
/// an entry, stop a build with a message naming the file and what is at
/// fault; `null` says the policy takes no action there, and builds.
#[test]
fn undeclared_states_and_omitted_entries_are_refused() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let out = d.join("out.json");
    let out = out.to_str().unwrap();
    let mdp = |next: &str, b: &str| {
        format!(
            r#"{{"actions": ["left", "right"],
                "transitions": {{"a": {{"left": [[1.0, "a", 0.0, false]], "right": [[1.0, "b", 0.0, false]]}},
                                 "b": {{"right": [[1.0, {next}, 1.0, true]]}}, "end": {{}}}},
                "policies": {{"careful": {{"a": "right"{b}}}}}}}"#
        )
    };
    let typo = write(d, "typo.mdp.json", &mdp("\"s7\"", r#", "b": "right""#));
    let o = fechner(&["build", typo.to_str().unwrap(), "-o", out]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains(typo.to_str().unwrap())
            && e.contains(r#"transitions.b.right[0]"#)
            && e.contains(r#"next state "s7" is not a state"#),
        "{e}"
    );
    let omitted = write(d, "omitted.mdp.json", &mdp("\"end\"", ""));
    let o = fechner(&["build", omitted.to_str().unwrap(), "-o", out]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    let e = stderr(&o);
    assert!(
        e.contains(omitted.to_str().unwrap())
            && e.contains(r#"policy "careful" has no entry for state "b""#),
        "{e}"
    );
    let none = write(d, "none.mdp.json", &mdp("\"end\"", r#", "b": null"#));
    let o = fechner(&["build", none.to_str().unwrap(), "-o", out]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lib: Value = serde_json::from_slice(&std::fs::read(out).unwrap()).unwrap();
    assert_eq!(lib["policies"][0]["actions"], json!([1, null, null]));
    assert!(lib["values"][0][1]
        .as_array()
        .unwrap()
        .iter()
        .all(|v| v.as_f64() == Some(0.0)));
}

/// A file that cannot be written is not an input error: exit status 1.
#[test]
fn build_output_error_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let good = write(dir.path(), "good.json", DEMO_MDP);
    let out = dir.path().join("no/such/dir/out.json");
    let o = fechner(&["build", good.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("cannot create"));
}

/// An output whose extension names no encoding is refused (exit 2) before
/// anything is built or written, for `build` and `learn` alike.
#[test]
fn unknown_output_extension_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let good = write(dir.path(), "good.json", DEMO_MDP);
    for cmd in ["build", "learn"] {
        let out = dir.path().join(format!("{cmd}.txt"));
        let o = fechner(&[cmd, good.to_str().unwrap(), "-o", out.to_str().unwrap()]);
        assert_eq!(o.status.code(), Some(2), "{cmd}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(".json or .safetensors"),
            "{}",
            stderr(&o)
        );
        assert!(!out.exists(), "{cmd} wrote {}", out.display());
    }
}

/// Every input error of `decide` exits with status 2 and names the problem.
#[test]
fn decide_input_errors() {
    let dir = tempfile::tempdir().unwrap();
    let lib = build_demo(dir.path());
    let lib = lib.to_str().unwrap();
    let corrupt = write(
        dir.path(),
        "corrupt.json",
        r#"{"format": "fechner.library/v1", "states": []}"#,
    );
    let horizon = r#"{"kind":"horizon","steps":6}"#;
    let none = dir.path().join("none.json");
    let cases: Vec<(Vec<&str>, &str)> = vec![
        (
            vec!["decide", lib, "9,9", "--discount", horizon],
            "unknown state",
        ),
        (
            vec!["decide", lib, "99", "--discount", horizon],
            "unknown state",
        ),
        (vec!["decide", lib, "0,0", "--discount", "{"], "--discount"),
        (
            vec![
                "decide",
                lib,
                "0,0",
                "--discount",
                r#"{"kind":"exponential","gamma":1.5}"#,
            ],
            "gamma",
        ),
        (
            vec!["decide", lib, "0,0", "--discount", r#"{"kind":"sideways"}"#],
            "kind",
        ),
        (
            vec!["decide", lib, "0,0", "--discount", horizon, "--k", "1001"],
            "--k",
        ),
        (
            vec!["decide", lib, "0,0", "--discount", horizon, "--k", "2.5"],
            "--k",
        ),
        (
            vec![
                "decide",
                corrupt.to_str().unwrap(),
                "0,0",
                "--discount",
                horizon,
            ],
            "corrupt.json",
        ),
        (
            vec![
                "decide",
                none.to_str().unwrap(),
                "0,0",
                "--discount",
                horizon,
            ],
            "none.json",
        ),
        (vec!["decide", lib, "0,0"], "--discount"),
    ];
    for (args, needle) in cases {
        let o = fechner(&args);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {}", stderr(&o));
        assert!(
            stderr(&o).contains(needle),
            "{args:?}: stderr {:?} lacks {needle:?}",
            stderr(&o)
        );
        assert!(!stderr(&o).contains("panicked"), "{args:?}");
        assert!(o.stdout.is_empty(), "{args:?}: nothing on stdout");
    }
}

/// A build that takes longer than the progress threshold reports progress
/// on stderr (the threshold, 1 s by default, is lowered to 0 here so the test
/// does not depend on the machine's speed); a quick one stays quiet.
#[test]
fn slow_build_reports_progress() {
    let dir = tempfile::tempdir().unwrap();
    let mdp = write(dir.path(), "demo.mdp.json", DEMO_MDP);
    let out = dir.path().join("lib.json");
    let o = Command::new(env!("CARGO_BIN_EXE_fechner"))
        .args(["build", mdp.to_str().unwrap(), "-o", out.to_str().unwrap()])
        .env("FECHNER_PROGRESS_AFTER_MS", "0")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(
        stderr(&o).contains("evaluated 2/2 policies"),
        "progress on stderr: {:?}",
        stderr(&o)
    );
    let quiet = fechner(&["build", mdp.to_str().unwrap(), "-o", out.to_str().unwrap()]);
    assert!(quiet.status.success());
    assert!(stderr(&quiet).is_empty(), "{:?}", stderr(&quiet));
}

/// `fechner learn --transitions LOG --policy NAME`: each problem names what
/// is at fault (the flag, the MDP file, the log and its line); a log of
/// another policy is refused with how many lines are not the policy's,
/// unless every line gives `prob`, and then its off-policy estimates
/// converge to the on-policy ones.
#[test]
fn learn_from_logs() {
    use crate::support::logs::{log, small_mdp};
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let doc = small_mdp();
    let mdp = write(d, "small.mdp.json", &doc.to_string());
    let mut bare = doc.clone();
    bare.as_object_mut().unwrap().remove("policies");
    let bare = write(d, "bare.mdp.json", &bare.to_string());
    let out = d.join("learnt.json");
    let learn = |mdp: &Path, log: &Path, policy: &str| {
        fechner(&[
            "learn",
            mdp.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--transitions",
            log.to_str().unwrap(),
            "--policy",
            policy,
        ])
    };
    let refused = |o: &Output, needles: &[&str], not: &Path| {
        assert_eq!(o.status.code(), Some(2), "{}", stderr(o));
        let e = stderr(o);
        for needle in needles {
            assert!(e.contains(needle), "stderr {e:?} lacks {needle:?}");
        }
        assert!(!e.contains(not.to_str().unwrap()), "{e}");
    };
    let values = |o: &Output| -> Vec<Vec<f64>> {
        assert!(o.status.success(), "{}", stderr(o));
        let lib: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
        lib["values"][0].as_array().unwrap()[..3]
            .iter()
            .map(|row| {
                row.as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect()
            })
            .collect()
    };

    // The flag, the MDP file.
    let own = write(d, "own.jsonl", &log(&doc, "p", 1000, 1, false));
    refused(
        &learn(&mdp, &own, "random"),
        &[r#"--policy: unknown policy "random": expected one of p, uniform"#],
        &own,
    );
    refused(
        &learn(&bare, &own, "random"),
        &[bare.to_str().unwrap(), r#"--policy "random""#],
        &own,
    );
    // The log: another policy's transitions, a bad line.
    let text = log(&doc, "uniform", 1000, 2, false);
    let count = text
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap())
        .filter(|v| {
            matches!(
                (v["s"].as_str().unwrap(), v["a"].as_str().unwrap()),
                ("a", "l") | ("b", "w") | ("c", "r")
            )
        })
        .count();
    let other = write(d, "uniform.jsonl", &text);
    let counted = format!(
        "{}: {count} of 1000 lines are not transitions of policy \"p\": the first, line ",
        other.display()
    );
    refused(&learn(&mdp, &other, "p"), &[&counted], &mdp);
    let bad = write(
        d,
        "bad.jsonl",
        &format!("{}\n{{\"s\": \"a\"}}\n", text.lines().next().unwrap()),
    );
    refused(
        &learn(&mdp, &bad, "p"),
        &[&format!("{}: line 2.a: unknown action", bad.display())],
        &mdp,
    );
    // The same transitions with prob: learnt.
    let weighted = write(
        d,
        "uniform-prob.jsonl",
        &log(&doc, "uniform", 1000, 2, true),
    );
    values(&learn(&mdp, &weighted, "p"));

    // Off-policy converges to on-policy (and both to the exact values).
    let exact = d.join("exact.json");
    let o = fechner(&[
        "build",
        mdp.to_str().unwrap(),
        "-o",
        exact.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let lib: Value = serde_json::from_slice(&std::fs::read(&exact).unwrap()).unwrap();
    let exact: Vec<Vec<f64>> = serde_json::from_value(lib["values"][0].clone()).unwrap();
    let largest = |a: &[Vec<f64>], b: &[Vec<f64>]| {
        a.iter()
            .zip(b)
            .flat_map(|(x, y)| x.iter().zip(y).map(|(u, v)| (u - v).abs()))
            .fold(0.0, f64::max)
    };
    let scale = exact.iter().flatten().fold(0.0, |m: f64, v| m.max(v.abs()));
    let run = |lines: usize, seed: u64| {
        let on = write(d, "on.jsonl", &log(&doc, "p", lines, seed, false));
        let off = write(d, "off.jsonl", &log(&doc, "uniform", lines, seed, true));
        let on = values(&learn(&mdp, &on, "p"));
        let off = values(&learn(&mdp, &off, "p"));
        (largest(&off, &exact) / scale, largest(&off, &on) / scale)
    };
    // Measured: 1.8e-2 and 4.5e-2 of the scale at 2 000 lines, 4.9e-3 and
    // 6.4e-3 at 200 000 (TD(0)'s error falls about as n^−0.35).
    let (e_few, gap_few) = run(2_000, 3);
    let (e_many, gap_many) = run(200_000, 4);
    assert!(
        e_many < e_few && gap_many < gap_few / 2.0,
        "{e_many} vs {e_few}, {gap_many} vs {gap_few}"
    );
    assert!(e_many < 0.015 && gap_many < 0.02, "{e_many}, {gap_many}");
}
