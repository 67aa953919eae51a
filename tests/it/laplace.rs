//! Laplace-only libraries: inversion of known transforms against the closed
//! forms of Post-k, libraries built from exact samples against the exact
//! ones, the max_k refusals, irregular and extreme grids.

use crate::support::post;
use crate::support::tolerance::{
    LAPLACE_TIMELINE_TOL, LAPLACE_VALUE_TOL, TARGET_AGREEMENT, TARGET_VALUE_ERROR,
};
use fechner::library::Library;
use fechner::maths::discount::{Discount, Order, PostK};
use fechner::maths::evaluate::default_gammas;
use fechner::maths::inversion::{Inverter, DEFAULT_FIT, MAX_GRID, MIN_GRID};
use fechner::maths::rng::SplitMix64;
use fechner::maths::weights::{impulse_response, post_timeline, weights};
use fechner::offline::build::{build, BuildOptions};
use fechner::offline::fidelity::{fidelity, twin, FidelityOptions};
use serde_json::Value;

fn specs() -> Vec<Discount> {
    let mut out: Vec<Discount> = [1.0, 3.0, 10.0, 25.0, 40.0, 100.0]
        .iter()
        .map(|&steps| Discount::Horizon {
            steps,
            deadline: None,
        })
        .collect();
    out.extend([0.01, 0.2, 1.0].iter().map(|&rate| Discount::Hyperbolic {
        rate,
        power: 1.0,
        deadline: None,
    }));
    out.push(Discount::Exponential {
        gamma: 0.9,
        deadline: None,
    });
    out.push(Discount::Window {
        from: 10.0,
        to: Some(50.0),
        deadline: None,
    });
    out
}

/// Laplace samples `V_j = Σ_τ γ_j^{τ−1} g(τ)` of a timeline given on τ = 1..len.
fn samples(gammas: &[f64], g: &[f64]) -> Vec<f64> {
    gammas
        .iter()
        .map(|&gm| {
            g.iter()
                .enumerate()
                .map(|(i, &x)| x * gm.powi(i as i32))
                .sum()
        })
        .collect()
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Checks values and timeline points of `g` recovered from its samples on
/// `gammas` against the closed-form Post-k results.
fn check_timeline(gammas: &[f64], horizon: usize, g: &[f64], ks: &[u32], what: &str) {
    let inv = Inverter::new(gammas, horizon, DEFAULT_FIT).unwrap();
    let v = samples(gammas, g);
    let mass: f64 = g.iter().map(|x| x.abs()).sum();
    for &k in ks {
        for d in specs() {
            let f = weights(&d, post(k), horizon);
            let exact = dot(g, &f);
            let got = dot(&inv.fit(k, &f), &v);
            assert!(
                (got - exact).abs() <= LAPLACE_VALUE_TOL * mass,
                "{what}, k = {k}, {d:?}: {got} vs closed form {exact}"
            );
        }
        let taus: Vec<f64> = (0..24).map(|i| 1.3f64.powi(i)).collect();
        let exact: Vec<f64> = taus.iter().map(|&t| post_timeline(k, g, t)).collect();
        let peak = exact.iter().fold(0.0f64, |a, x| a.max(x.abs()));
        for (&t, &e) in taus.iter().zip(&exact) {
            let got = dot(&inv.fit_timeline(k, t), &v);
            assert!(
                (got - e).abs() <= LAPLACE_TIMELINE_TOL * peak,
                "{what}, k = {k}, τ* = {t}: {got} vs closed form {e}"
            );
        }
    }
}

/// An impulse at τ0 (W(σ) = e^{−στ0}) inverts to F_k(τ0) and Φ_k(τ0, ·).
#[test]
fn impulse_inverts_to_its_closed_form() {
    let h = 256;
    let gammas = default_gammas(64, h);
    for tau0 in [1usize, 4, 25, 100] {
        let mut g = vec![0.0; h];
        g[tau0 - 1] = 1.0;
        check_timeline(
            &gammas,
            h,
            &g,
            &[1, 3, 5, 10],
            &format!("impulse at {tau0}"),
        );
        // The timeline is the impulse response of paper eq. 9.
        let inv = Inverter::new(&gammas, h, DEFAULT_FIT).unwrap();
        let v = samples(&gammas, &g);
        let got = dot(&inv.fit_timeline(10, 20.0), &v);
        let want = impulse_response(10, tau0 as f64, 20.0);
        assert!((got - want).abs() < 1e-4, "{got} vs {want}");
    }
}

/// A sum of impulses of mixed sign inverts to the sum of their closed forms.
#[test]
fn sum_of_impulses_inverts() {
    let h = 256;
    let gammas = default_gammas(64, h);
    let mut g = vec![0.0; h];
    for (tau, a) in [(2usize, 1.0), (9, -0.5), (30, 2.0), (77, 1.5), (200, -1.0)] {
        g[tau - 1] = a;
    }
    check_timeline(&gammas, h, &g, &[1, 3, 5, 10], "sum of impulses");
}

/// A smooth timeline (a gamma bump with a slowly decaying tail) inverts.
#[test]
fn smooth_timeline_inverts() {
    let h = 1024;
    let gammas = default_gammas(64, h);
    let g: Vec<f64> = (1..=h)
        .map(|t| {
            let x = t as f64 / 20.0;
            x * (-x).exp() - 0.01 * (-(t as f64) / 80.0).exp()
        })
        .collect();
    check_timeline(&gammas, h, &g, &[3, 10], "smooth timeline");
}

fn read(path: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

/// Libraries built from exact samples meet the targets (k ≤ 10): fig5
/// and the slippery gridworld.
#[test]
fn laplace_only_libraries_meet_the_targets() {
    for path in ["policies/fig5.mdp.json", "tests/data/slippery.mdp.json"] {
        let opts = FidelityOptions {
            ks: vec![3, 5, 10],
            noise: vec![0.0],
            online_post: false,
            ..FidelityOptions::default()
        };
        let report = fidelity(&read(path), "x", &opts).unwrap();
        assert_eq!(report.rows.len(), 3);
        for row in &report.rows {
            assert!(
                row.value_error <= TARGET_VALUE_ERROR,
                "{path}: k = {}: {}",
                row.k,
                row.value_error
            );
            assert!(
                row.agreement >= TARGET_AGREEMENT,
                "{path}: k = {}: {}",
                row.k,
                row.agreement
            );
            assert!(row.max_k >= 10, "{path}: max_k {}", row.max_k);
        }
    }
}

fn fig5_laplace() -> (Library, Library) {
    let opts = BuildOptions {
        horizon: 256,
        ..BuildOptions::default()
    };
    let exact = build(&read("policies/fig5.mdp.json"), "fig5", &opts, &|_, _| {}).unwrap();
    let lap = twin(&exact, 0.0, 0).unwrap();
    (exact, lap)
}

/// The library API answers a Laplace-only library like an exact one:
/// decisions agree at the start for horizons (paper Fig. 5 at k = 10), the
/// timeline follows the exact Post-k timeline.
#[test]
fn library_api_serves_laplace_only() {
    let (exact, lap) = fig5_laplace();
    assert!(!lap.is_exact());
    let start = lap.state_by_label("0,0").unwrap();
    for steps in [3.0, 5.0, 12.0, 20.0, 30.0, 45.0] {
        let d = Discount::Horizon {
            steps,
            deadline: None,
        };
        let we = exact.weights(&d, post(10)).unwrap();
        let wl = lap.weights(&d, post(10)).unwrap();
        assert_eq!(wl.len(), lap.gammas().len());
        let de = crate::support::decide_at(&exact, start, post(10), &we, None);
        let dl = crate::support::decide_at(&lap, start, post(10), &wl, None);
        assert_eq!(de.chosen, dl.chosen, "horizon {steps}");
        for ((_, a), (_, b)) in de.values.iter().zip(&dl.values) {
            assert!((a - b).abs() < 1e-4, "horizon {steps}: {a} vs {b}");
        }
    }
    let taus: Vec<f64> = (0..16).map(|i| 256f64.powf(i as f64 / 15.0)).collect();
    let te = exact
        .post_timeline(start, 4, PostK::saturating(10), &taus)
        .unwrap();
    let tl = lap
        .post_timeline(start, 4, PostK::saturating(10), &taus)
        .unwrap();
    for (a, b) in te.iter().zip(&tl) {
        assert!((a - b).abs() < 1e-3, "{a} vs {b}");
    }
}

/// k above max_k is refused (value and timeline), as is "exact"; exact
/// libraries answer k up to 1000.
#[test]
fn max_k_refusals() {
    let (exact, lap) = fig5_laplace();
    assert_eq!(exact.max_k(), 1000);
    let max_k = lap.max_k();
    assert!((10..1000).contains(&max_k), "{max_k}");
    let d = Discount::Horizon {
        steps: 20.0,
        deadline: None,
    };
    assert!(lap.weights(&d, post(max_k)).is_ok());
    let e = lap.weights(&d, post(max_k + 1)).unwrap_err();
    assert_eq!(e.path, "k");
    assert!(e.message.contains("max_k"), "{e}");
    assert!(lap
        .post_timeline(0, 0, PostK::saturating(max_k + 1), &[5.0])
        .is_err());
    assert!(lap.check_order(Order::Exact).is_err());
    assert!(exact.weights(&d, post(1000)).is_ok());
    // Noisier samples answer fewer orders.
    let noisy = twin(&exact, 1e-4, 1).unwrap();
    assert!(noisy.max_k() < max_k, "{} vs {max_k}", noisy.max_k());
    assert!(noisy.weights(&d, post(30)).is_err());
}

/// An irregular grid (random σ, log-uniform over the default range) inverts
/// as well as the regular one.
#[test]
fn irregular_grid() {
    let h = 256;
    let mut rng = SplitMix64::new(7);
    let (lo, hi) = ((1.0 / (4.0 * h as f64)).ln(), 4f64.ln());
    let mut sigmas: Vec<f64> = (0..64)
        .map(|_| (lo + (hi - lo) * rng.next_f64()).exp())
        .collect();
    sigmas.sort_by(|a, b| b.total_cmp(a));
    sigmas.dedup();
    let gammas: Vec<f64> = sigmas.iter().map(|s| (-s).exp()).collect();
    let mut g = vec![0.0; h];
    for (tau, a) in [(3usize, 1.0), (17, 2.0), (60, -1.0)] {
        g[tau - 1] = a;
    }
    check_timeline(&gammas, h, &g, &[3, 10], "irregular grid");
    let inv = Inverter::new(&gammas, h, DEFAULT_FIT).unwrap();
    assert!(inv.max_k(1000) >= 10);
}

/// Grids of 8 and 512 factors are accepted (8 over the default range
/// answers no k within the target, and says so; 512 answers as many as 64);
/// 7 and 513 are refused. On every grid the error stays within the bound
/// the grid reports for itself.
#[test]
fn smallest_and_largest_grids() {
    let h = 1024;
    let small_grid = default_gammas(MIN_GRID, h);
    let small = Inverter::new(&small_grid, h, DEFAULT_FIT).unwrap();
    let large = Inverter::new(&default_gammas(MAX_GRID, h), h, DEFAULT_FIT).unwrap();
    let usual = Inverter::new(&default_gammas(64, h), h, DEFAULT_FIT).unwrap();
    let (ks, kl, ku) = (small.max_k(1000), large.max_k(1000), usual.max_k(1000));
    assert!(ks < ku, "8 factors: {ks}, 64: {ku}");
    assert!(kl >= ku, "512 factors: {kl}, 64: {ku}");
    let mut g = vec![0.0; h];
    g[24] = 1.0;
    check_timeline(&default_gammas(MAX_GRID, h), h, &g, &[3, 10], "512 factors");
    // The self-reported bound holds on the small grid.
    let v = samples(&small_grid, &g);
    for k in [1, 3, 10] {
        let bound = small.worst_bound(k);
        for steps in [2.0, 10.0, 25.0, 40.0, 300.0] {
            let d = Discount::Horizon {
                steps,
                deadline: None,
            };
            let f = weights(&d, post(k), h);
            let err = (dot(&small.fit(k, &f), &v) - f[24]).abs();
            assert!(err <= bound, "k = {k}, T = {steps}: {err} > {bound}");
        }
    }
    for m in [MIN_GRID - 1, MAX_GRID + 1] {
        let e = Inverter::new(&default_gammas(m, h), h, DEFAULT_FIT).unwrap_err();
        assert!(e.message.contains("discount factors"), "{e}");
    }
}

fn safetensors_bytes(lib: &Library) -> Vec<u8> {
    lib.to_safetensors().unwrap()
}

/// Exact and Laplace-only libraries, with a stochastic policy, round-trip
/// through safetensors, chosen by extension on load and on build's `-o`.
#[test]
fn safetensors_round_trip() {
    let (exact, lap) = fig5_laplace();
    let mut doc: Value = serde_json::to_value(&exact).unwrap();
    doc["policies"][1]["actions"][3] = serde_json::json!({"1": 0.25, "3": 0.75});
    let exact = Library::from_json_slice(doc.to_string().as_bytes(), "s.json").unwrap();
    let dir = tempfile::tempdir().unwrap();
    for lib in [exact, lap] {
        let path = dir.path().join("lib.safetensors");
        lib.save(&path).unwrap();
        let back = Library::load(&path).unwrap();
        assert_eq!(back, lib);
        assert_eq!(back.max_k(), lib.max_k());
    }
}

/// Broken safetensors files are refused with the file's name and the problem.
#[test]
fn safetensors_refuses_broken_files() {
    let (_, lap) = fig5_laplace();
    let good = safetensors_bytes(&lap);
    let header_len = u64::from_le_bytes(good[..8].try_into().unwrap()) as usize;
    let header: Value = serde_json::from_slice(&good[8..8 + header_len]).unwrap();
    let data = &good[8 + header_len..];
    let rebuild = |h: &Value| {
        let text = h.to_string().into_bytes();
        let mut out = (text.len() as u64).to_le_bytes().to_vec();
        out.extend_from_slice(&text);
        out.extend_from_slice(data);
        out
    };
    let mut overlap = header.clone();
    overlap["values"]["data_offsets"] = header["gammas"]["data_offsets"].clone();
    overlap["values"]["shape"] = serde_json::json!([1, 1, 64]);
    let mut out_of_range = header.clone();
    out_of_range["actions"]["data_offsets"][1] = serde_json::json!(data.len() + 8);
    let mut dtype = header.clone();
    dtype["gammas"]["dtype"] = serde_json::json!("F32");
    dtype["gammas"]["shape"] = serde_json::json!([128]);
    let mut shape = header.clone();
    shape["actions"]["shape"] = serde_json::json!([150, 5]);
    let mut short = good.clone();
    short.truncate(40);
    let cases: Vec<(Vec<u8>, &str)> = vec![
        (b"{}".to_vec(), "shorter than"),
        (short, "exceeds the file"),
        (
            rebuild(&Value::String("x".into())),
            "bad safetensors header",
        ),
        (rebuild(&overlap), "overlap"),
        (rebuild(&out_of_range), "outside the data"),
        (rebuild(&dtype), "dtype F32"),
        (rebuild(&shape), "shape [150, 5]"),
    ];
    for (bytes, needle) in cases {
        let e = Library::from_safetensors_slice(&bytes, "bad.safetensors").unwrap_err();
        assert_eq!(e.source, "bad.safetensors");
        assert!(e.problem.contains(needle), "{needle}: {e}");
    }
}

/// TD(0) over the whole grid converges on a small MDP within a seeded,
/// bounded run, and more episodes bring it closer.
#[test]
fn learning_converges_on_a_small_mdp() {
    use fechner::offline::fidelity::{compare_libraries, default_specs};
    use fechner::offline::learn::{learn_from_mdp, LearnOptions};
    let doc = serde_json::json!({"name": "demo", "gridworld": {"map": ["S....", ".#..A", "....B"],
        "rewards": {"A": 1.0, "B": 2.0}, "slip": 0.0, "step_reward": 0.0}});
    let exact = build(&doc, "demo", &BuildOptions::default(), &|_, _| {}).unwrap();
    let specs = default_specs();
    let run = |episodes| {
        let opts = LearnOptions {
            episodes,
            seed: 3,
            ..LearnOptions::default()
        };
        let lib = learn_from_mdp(&doc, "demo", &opts).unwrap();
        assert!(!lib.is_exact());
        // However coarse, a learnt library answers its own default k.
        assert!(lib.max_k() >= 1);
        let spec = Discount::Horizon {
            steps: 6.0,
            deadline: None,
        };
        let w = lib.weights(&spec, lib.default_k()).unwrap();
        assert!(
            crate::support::decide_at(&lib, 0, lib.default_k(), &w, None)
                .chosen
                .is_some()
        );
        compare_libraries(&exact, &lib, 1, &specs)
    };
    let (e_few, _) = run(50);
    let (e_many, agreement) = run(20_000);
    assert!(e_many < e_few, "{e_many} vs {e_few}");
    assert!(e_many < 0.02, "{e_many}");
    assert!(agreement >= 0.95, "{agreement}");
}

/// Logged transitions are learnt for the named policy; a bad line is
/// refused with its number.
#[test]
fn learning_from_logged_transitions() {
    use fechner::offline::learn::{learn_from_transitions, LearnError, LearnOptions};
    let doc = serde_json::json!({"name": "line", "actions": ["go"], "start": "0",
        "transitions": {"0": {"go": [[1.0, "1", 0.0, false]]}, "1": {"go": [[1.0, "2", 1.0, true]]}, "2": {}},
        "policies": {"p": {"0": "go", "1": "go"}}});
    let line = "{\"s\":\"0\",\"a\":\"go\",\"r\":0.0,\"s2\":\"1\",\"done\":false}\n{\"s\":\"1\",\"a\":\"go\",\"r\":1.0,\"s2\":2,\"done\":true}\n";
    let log = line.repeat(2000);
    let lib = learn_from_transitions(&doc, "line", &LearnOptions::default(), "p", &log).unwrap();
    // V_γ(0) = γ for a reward one step after the next.
    let v = lib.samples(0, 0);
    for (g, x) in lib.gammas().iter().zip(v.to_vec()) {
        assert!((x - g).abs() < 1e-2, "{g}: {x}");
    }
    let e = learn_from_transitions(&doc, "line", &LearnOptions::default(), "p", "{\"s\":\"9\"}")
        .unwrap_err();
    assert!(matches!(e, LearnError::Log(_)), "{e:?}");
    assert!(e.problem().path.starts_with("line 1"), "{e}");
}

/// A log is learnt for one policy: without `prob` a line the policy would
/// not take refuses the log (how many, and the first); with `prob` on every
/// line each update is weighted by π(a|s)/prob; each problem says whose it
/// is (the log's, with its line; the flag's; the MDP's).
#[test]
fn logged_transitions_of_another_policy() {
    use crate::support::logs::{log, small_mdp};
    use fechner::offline::learn::{learn_from_transitions, LearnError, LearnOptions};
    let doc = small_mdp();
    let opts = LearnOptions::default();
    let learn = |text: &str| learn_from_transitions(&doc, "small", &opts, "p", text);
    let log_error = |text: &str| match learn(text) {
        Err(LearnError::Log(e)) => e,
        other => panic!("expected a problem of the log, got {other:?}"),
    };

    // The policy's own transitions, with or without prob: ρ = 1, the same values.
    let own = log(&doc, "p", 2000, 1, false);
    let on = learn(&own).unwrap();
    let weighted = learn(&log(&doc, "p", 2000, 1, true)).unwrap();
    for s in 0..3 {
        assert_eq!(on.samples(s, 0).to_vec(), weighted.samples(s, 0).to_vec());
    }

    // Another policy's transitions without prob: refused, counted.
    let other = log(&doc, "uniform", 500, 2, false);
    let lines: Vec<Value> = other
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    let not_p = |v: &Value| {
        matches!(
            (v["s"].as_str().unwrap(), v["a"].as_str().unwrap()),
            ("a", "l") | ("b", "w") | ("c", "r")
        )
    };
    let count = lines.iter().filter(|v| not_p(v)).count();
    let first = lines.iter().position(not_p).unwrap();
    assert!(count > 0 && count < lines.len());
    let e = log_error(&other);
    assert_eq!(e.path, "");
    let v = &lines[first];
    let takes = match v["s"].as_str().unwrap() {
        "a" => "\"r\"",
        "b" => "\"l\" (0.25) or \"r\" (0.75)",
        _ => "\"l\"",
    };
    let want = format!(
        "{count} of 500 lines are not transitions of policy \"p\": the first, line {}, takes {} at state {}, where the policy takes {takes};",
        first + 1,
        v["a"],
        v["s"]
    );
    assert!(e.message.starts_with(&want), "{e}\nwant {want}");
    assert!(e.message.contains("\"prob\""), "{e}");
    // The same transitions with prob: learnt.
    learn(&log(&doc, "uniform", 500, 2, true)).unwrap();

    // Lines one by one.
    let line = |extra: &str| {
        format!("{{\"s\":\"b\",\"a\":\"l\",\"r\":0,\"s2\":\"a\",\"done\":false{extra}}}\n")
    };
    let e = log_error(&format!(
        "{}{}",
        line(""),
        line(", \"a\": \"w\"").replace("\"a\":\"l\",", "")
    ));
    assert!(e.message.starts_with("1 of 2 lines is not a transition of policy \"p\": the first, line 2, takes \"w\" at state \"b\""), "{e}");
    let e = log_error("{\"s\":\"end\",\"a\":0,\"r\":0,\"s2\":\"end\",\"done\":true}");
    assert!(
        e.message.contains("where the policy takes no action"),
        "{e}"
    );
    let with_prob = line(", \"prob\": 0.25");
    let e = log_error(&format!("{with_prob}{with_prob}\n\n{}", line("")));
    assert_eq!(e.path, "line 5"); // blank lines are skipped, and counted
    assert!(
        e.message.contains("has no \"prob\", but line 1 has one"),
        "{e}"
    );
    for bad in ["0", "1.5", "-0.1", "\"0.5\"", "null"] {
        let e = log_error(&line(&format!(", \"prob\": {bad}")));
        assert_eq!(e.path, "line 1.prob", "{bad}: {e}");
        assert!(e.message.contains("(0, 1]"), "{e}");
    }
    learn(&line(", \"prob\": 1")).unwrap();
    for bad in ["\"jump\"", "3", "-1", "1.5", "null"] {
        let e = log_error(&line("").replace("\"a\":\"l\"", &format!("\"a\":{bad}")));
        assert_eq!(e.path, "line 1.a", "{bad}: {e}");
        assert!(
            e.message
                .contains("expected one of l, r, w or an index 0..2"),
            "{e}"
        );
    }
    learn(&line("").replace("\"a\":\"l\"", "\"a\":0")).unwrap();
    let e = log_error(&line(", \"p\": 0.5"));
    assert_eq!(e.path, "line 1.p");
    let e = log_error(&format!("{}[1]", line("")));
    assert_eq!(e.path, "line 2");

    // The flag and the MDP.
    match learn_from_transitions(&doc, "small", &opts, "random", &own) {
        Err(LearnError::Option(e)) => {
            assert_eq!(e.path, "--policy");
            assert!(e.message.contains("expected one of p, uniform"), "{e}");
        }
        other => panic!("{other:?}"),
    }
    let mut bare = doc.clone();
    bare.as_object_mut().unwrap().remove("policies");
    match learn_from_transitions(&bare, "small", &opts, "p", &own) {
        Err(LearnError::Mdp(e)) => assert!(e.message.contains("--policy \"p\""), "{e}"),
        other => panic!("{other:?}"),
    }
    bare["transitions"]["a"]["l"][0][1] = serde_json::json!("ned");
    assert!(matches!(
        learn_from_transitions(&bare, "small", &opts, "p", &own),
        Err(LearnError::Mdp(_))
    ));
}

/// A Laplace-only library whose f32 values fill `bytes` bytes at least:
/// 8 policies × 64 γ, values drawn in (0, 1) from a fixed seed.
fn large_f32_library(bytes: usize) -> Library {
    use fechner::library::{Numbers, Parts};
    use fechner::maths::policy::{Action, Policy};
    let (p, m) = (8, 64);
    let n = bytes.div_ceil(p * m * 4);
    let mut rng = SplitMix64::new(11);
    let values: Vec<f32> = (0..p * n * m).map(|_| rng.next_f64() as f32).collect();
    Library::from_parts(Parts {
        name: "large".into(),
        description: String::new(),
        states: (0..n).map(|s| format!("s{s}")).collect(),
        actions: vec!["go".into()],
        policies: (0..p)
            .map(|i| Policy {
                name: format!("P{i}"),
                actions: vec![Action::Det(0); n],
            })
            .collect(),
        gammas: default_gammas(m, 256),
        values: Numbers::F32(values),
        timelines: None,
        model: None,
        default_k: Order::Post(PostK::new(10).unwrap()),
        horizon: 256,
        precision: Some(fechner::library::F32_PRECISION),
    })
    .unwrap()
}

/// A safetensors file of at least `MAP_BYTES` is read in place (mapped): the
/// same numbers and the same values at every spec as the same bytes copied
/// (from memory, or from the file with `Reading::Copy`).
/// A non-finite number in it is refused as in a copied file, and a file whose
/// data is not aligned for its dtype (a header padded by hand to an odd
/// length) is copied instead of mapped, with the same numbers.
#[test]
fn a_large_safetensors_file_is_mapped_with_the_same_decisions() {
    use fechner::library::{Numbers, Reading, MAP_BYTES};
    let lib = large_f32_library(MAP_BYTES as usize);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("large.safetensors");
    lib.save(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let copied = Library::from_safetensors_slice(&bytes, "large.safetensors").unwrap();
    assert!(matches!(copied.values(), Numbers::F32(_)));
    let mapped = Library::load(&path).unwrap();
    assert!(matches!(mapped.values(), Numbers::MappedF32(_)));
    assert_eq!(mapped, copied);
    let read = Library::load_with(&path, Reading::Copy).unwrap();
    assert!(matches!(read.values(), Numbers::F32(_)));
    assert_eq!(read, copied);
    assert_eq!(mapped, lib);
    let n = lib.n_states();
    for d in specs() {
        let w = mapped.weights(&d, mapped.default_k()).unwrap();
        assert_eq!(w, copied.weights(&d, copied.default_k()).unwrap());
        for s in [0, 1, n / 2, n - 1] {
            for pol in 0..lib.policies().len() {
                let (a, b) = (mapped.value(s, pol, &w), copied.value(s, pol, &w));
                assert_eq!(a.to_bits(), b.to_bits(), "{d:?} at s{s}, P{pol}");
            }
        }
    }

    // A NaN in the values, at the last state.
    let header_len = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: Value = serde_json::from_slice(&bytes[8..8 + header_len]).unwrap();
    let values_end = header["values"]["data_offsets"][1].as_u64().unwrap() as usize;
    let mut nan = bytes.clone();
    let at = 8 + header_len + values_end - 4;
    nan[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let bad = dir.path().join("nan.safetensors");
    std::fs::write(&bad, &nan).unwrap();
    let e = Library::load(&bad).unwrap_err();
    assert!(e.source.ends_with("nan.safetensors"), "{e}");
    assert!(
        e.problem.contains("\"values\": numbers must be finite"),
        "{e}"
    );

    // The header one byte longer: data at an odd offset.
    let mut odd = ((header_len + 1) as u64).to_le_bytes().to_vec();
    odd.extend_from_slice(&bytes[8..8 + header_len]);
    odd.push(b' ');
    odd.extend_from_slice(&bytes[8 + header_len..]);
    let unaligned = dir.path().join("odd.safetensors");
    std::fs::write(&unaligned, &odd).unwrap();
    let back = Library::load(&unaligned).unwrap();
    assert!(matches!(back.values(), Numbers::F32(_)));
    assert_eq!(back, lib);
}

/// Kibibytes of `field` (`RssFile`, `RssAnon`) in a process's status.
fn status_kib(pid: u32, field: &str) -> u64 {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    let line = status
        .lines()
        .find(|l| l.starts_with(&format!("{field}:")))
        .unwrap_or_else(|| panic!("no {field} in {status}"));
    line.split_whitespace().nth(1).unwrap().parse().unwrap()
}

/// `fechner serve` maps a large safetensors library (its values count as
/// file pages, not as the process's own memory) and with `--copy-libraries`
/// copies it (its own memory); both answer the same decisions.
#[tokio::test]
async fn serve_maps_a_large_library_unless_told_to_copy() {
    use crate::support::binary::Serve;
    use fechner::library::MAP_BYTES;
    let lib = large_f32_library(MAP_BYTES as usize);
    let dir = tempfile::tempdir().unwrap();
    lib.save(&dir.path().join("large.safetensors")).unwrap();
    let values_kib = MAP_BYTES / 1024;
    let body = serde_json::json!({"state": "s777", "discount": {"kind": "horizon", "steps": 40}});
    let client = reqwest::Client::new();
    let mut answers = Vec::new();
    for copy in [false, true] {
        let mut serve = Serve::new(dir.path());
        if copy {
            serve = serve.args(["--copy-libraries"]);
        }
        let server = serve.start();
        let answer: Value = client
            .post(format!("{}/v1/libraries/large/decide", server.base))
            .json(&body)
            .send()
            .await
            .unwrap()
            .json()
            .await
            .unwrap();
        let (file, anon) = (
            status_kib(server.pid(), "RssFile"),
            status_kib(server.pid(), "RssAnon"),
        );
        if copy {
            assert!(anon >= values_kib, "copied: RssAnon {anon} KiB");
        } else {
            assert!(file >= values_kib, "mapped: RssFile {file} KiB");
            assert!(anon < values_kib, "mapped: RssAnon {anon} KiB");
        }
        answers.push(answer);
    }
    assert_eq!(answers[0], answers[1]);
    assert_eq!(answers[0]["state"], "s777", "{}", answers[0]);
}
