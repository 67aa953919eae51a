//! Learning while serving (reference §7.10): the transitions route through
//! the real binary, its refusals, versions in decisions and summaries, and
//! the log's promise: every acknowledged transition is applied exactly once,
//! across a `kill -9`, and the versions and decisions of a server that died
//! equal those of one that never did.

use crate::support::binary::{Serve, Server};
use fechner::maths::rng::SplitMix64;
use serde_json::{json, Value};
use std::path::Path;
use std::time::{Duration, Instant};

/// The learn token of these servers.
const TOKEN: &str = "learn-secret";

/// `fechner serve --learn` on the built-in fig5, with its data in `data`.
pub fn learning_server(data: &Path, extra: &[&str]) -> Server {
    Serve::builtin()
        .args(["--learn", "--learn-token", TOKEN, "--data-dir"])
        .args([data.as_os_str()])
        .args(["--publish-interval", "0"])
        .args(extra.iter().copied())
        .start()
}

/// A client that does not retry and gives up on a dead server quickly.
pub fn client() -> reqwest::Client {
    reqwest::Client::builder()
        .timeout(Duration::from_secs(20))
        .build()
        .expect("client")
}

/// Posts a batch: status and body (`None` when the server cannot be reached).
pub async fn post_batch(
    c: &reqwest::Client,
    base: &str,
    lib: &str,
    batch: &Value,
    key: Option<&str>,
) -> Option<(u16, Value)> {
    let mut req = c
        .post(format!("{base}/v1/libraries/{lib}/transitions"))
        .bearer_auth(TOKEN)
        .json(batch);
    if let Some(k) = key {
        req = req.header("idempotency-key", k);
    }
    let resp = req.send().await.ok()?;
    let status = resp.status().as_u16();
    let body = resp.json::<Value>().await.ok()?;
    Some((status, body))
}

/// `n` transitions of fig5 from a seeded generator: any non-terminal state,
/// any action, any next state, rewards in [−1, 1].
pub fn random_batch(rng: &mut SplitMix64, n: usize) -> Value {
    let lib = fechner::library::Library::reference();
    let model = lib.model().expect("fig5 has its model").mdp();
    let free: Vec<usize> = (0..lib.n_states())
        .filter(|&s| !model.terminal[s])
        .collect();
    let pick = |rng: &mut SplitMix64, k: usize| (rng.next_f64() * k as f64) as usize % k;
    let items: Vec<Value> = (0..n)
        .map(|_| {
            let s = free[pick(rng, free.len())];
            let a = pick(rng, 4);
            let s2 = pick(rng, lib.n_states());
            json!({
                "s": lib.states()[s], "a": a, "s2": s2,
                "r": (rng.next_f64() * 2.0 - 1.0),
                "done": rng.next_f64() < 0.1,
            })
        })
        .collect();
    json!({ "transitions": items })
}

/// GET a summary.
pub async fn summary(c: &reqwest::Client, base: &str, lib: &str) -> Value {
    c.get(format!("{base}/v1/libraries/{lib}"))
        .send()
        .await
        .expect("summary")
        .json()
        .await
        .expect("JSON")
}

/// Waits until the summary's `learning.transitions_applied` reaches `n`
/// and the version in service is that of `version_sequence` = the last
/// publish point at or before `n`.
pub async fn wait_applied(c: &reqwest::Client, base: &str, lib: &str, n: u64, every: u64) -> Value {
    let deadline = Instant::now() + Duration::from_secs(120);
    loop {
        let s = summary(c, base, lib).await;
        let applied = s["learning"]["transitions_applied"].as_u64().unwrap_or(0);
        let at = s["learning"]["version_sequence"].as_u64().unwrap_or(0);
        if applied >= n && at == n / every * every {
            return s;
        }
        assert!(Instant::now() < deadline, "not caught up to {n}: {s}");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
}

/// Decisions at a spread of (state, spec) pairs, as the server wrote them.
pub async fn decisions(c: &reqwest::Client, base: &str, lib: &str) -> Vec<String> {
    let mut out = Vec::new();
    for state in ["0,0", "3,4", "7,12", "10,3", "11,13"] {
        for (discount, k) in [
            (json!({"kind": "horizon", "steps": 20}), json!("exact")),
            (json!({"kind": "horizon", "steps": 45}), json!(30)),
            (json!({"kind": "hyperbolic", "rate": 0.1}), json!(10)),
        ] {
            let body = json!({"state": state, "discount": discount, "k": k});
            let text = c
                .post(format!("{base}/v1/libraries/{lib}/decide"))
                .json(&body)
                .send()
                .await
                .expect("decide")
                .text()
                .await
                .expect("text");
            out.push(text);
        }
    }
    out
}

/// The route needs `--learn`: without it, a 404 that says how to turn it on.
#[tokio::test]
async fn without_learn_the_route_says_how_to_enable_it() {
    let app = crate::support::spawn_app().await;
    let r = app
        .post(
            "/v1/libraries/demo/transitions",
            &json!({"transitions": [{"s": 0, "a": 0, "r": 0, "s2": 1, "done": false}]}),
        )
        .await;
    let p = r.problem(404);
    assert!(p["detail"].as_str().unwrap().contains("--learn"), "{p}");
    assert_eq!(p["type"], "https://fechner.dev/problems/learning-off");
}

/// Refusals: the token (401, before the body is read), unknown states and
/// actions, non-finite or out-of-bound rewards, a bad `prob`, past the batch
/// limit, an empty batch, unknown fields: 422 naming the item and field, and
/// nothing of the batch applied. A valid batch is acknowledged with its
/// sequence numbers, and its version shows in decisions and the summary.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn transitions_are_checked_whole_and_versions_follow() {
    let data = tempfile::tempdir().expect("tempdir");
    let server = learning_server(
        data.path(),
        &[
            "--publish-every",
            "3",
            "--learn-batch-limit",
            "4",
            "--reward-bound",
            "10",
            "--learn-body-limit",
            "2000",
        ],
    );
    let c = client();
    let base = &server.base;
    let before = summary(&c, base, "fig5").await;
    assert_eq!(before["version"], 0);
    assert_eq!(before["learning"]["transitions_applied"], 0);
    let good = json!({"s": "0,0", "a": "right", "r": 0.0, "s2": "0,1", "done": false});

    let wrong = c
        .post(format!("{base}/v1/libraries/fig5/transitions"))
        .bearer_auth("nope")
        .json(&json!({"transitions": [good]}))
        .send()
        .await
        .expect("POST");
    assert_eq!(wrong.status().as_u16(), 401);

    for (bad, path) in [
        (
            json!({"s": "9,9", "a": "up", "r": 0, "s2": "0,1", "done": false}),
            "transitions[1].s",
        ),
        (
            json!({"s": "0,0", "a": "jump", "r": 0, "s2": "0,1", "done": false}),
            "transitions[1].a",
        ),
        (
            json!({"s": "0,0", "a": 9, "r": 0, "s2": "0,1", "done": false}),
            "transitions[1].a",
        ),
        (
            json!({"s": "0,0", "a": "up", "r": 0, "s2": 150, "done": false}),
            "transitions[1].s2",
        ),
        (
            json!({"s": "0,0", "a": "up", "r": 11, "s2": "0,1", "done": false}),
            "transitions[1].r",
        ),
        (
            json!({"s": "0,0", "a": "up", "r": 0, "s2": "0,1", "done": false, "prob": 0}),
            "transitions[1].prob",
        ),
        (
            json!({"s": "1,3", "a": "up", "r": 0, "s2": "0,1", "done": false}),
            "transitions[1].a",
        ),
        (
            json!({"s": "0,0", "a": "up", "r": 0, "s2": "0,1", "done": false, "x": 1}),
            "transitions[1]",
        ),
        (
            json!({"s": "0,0", "a": "up", "r": 0, "s2": "0,1"}),
            "transitions[1]",
        ),
    ] {
        let r = post_batch(
            &c,
            base,
            "fig5",
            &json!({"transitions": [good, bad, good]}),
            None,
        )
        .await
        .expect("answer");
        assert_eq!(r.0, 422, "{bad}: {}", r.1);
        let detail = r.1["detail"].as_str().unwrap_or("");
        assert!(detail.starts_with(path), "{bad}: {detail}");
    }
    let r = post_batch(
        &c,
        base,
        "fig5",
        &json!({"transitions": vec![good.clone(); 5]}),
        None,
    )
    .await
    .expect("answer");
    assert_eq!(r.0, 422);
    assert!(
        r.1["detail"]
            .as_str()
            .unwrap()
            .contains("--learn-batch-limit"),
        "{}",
        r.1
    );
    let big = json!({"transitions": [good, good, good], "pad": "x".repeat(3000)});
    let r = post_batch(&c, base, "fig5", &big, None).await;
    assert_eq!(r.map(|r| r.0), Some(413), "past --learn-body-limit");
    let r = post_batch(&c, base, "fig5", &json!({"transitions": []}), None)
        .await
        .expect("answer");
    assert_eq!(r.0, 422);
    let r = c
        .post(format!("{base}/v1/libraries/fig5/transitions"))
        .bearer_auth(TOKEN)
        .header("content-type", "application/json")
        .body("{\"transitions\": [")
        .send()
        .await
        .expect("POST");
    assert_eq!(r.status().as_u16(), 400);
    // A non-finite reward cannot be written in JSON; one past f64 is refused.
    let r = c
        .post(format!("{base}/v1/libraries/fig5/transitions"))
        .bearer_auth(TOKEN)
        .header("content-type", "application/json")
        .body(r#"{"transitions": [{"s": 0, "a": 0, "r": 1e999, "s2": 1, "done": false}]}"#)
        .send()
        .await
        .expect("POST");
    assert!(r.status().is_client_error(), "{}", r.status());
    assert_eq!(
        summary(&c, base, "fig5").await["learning"]["last_sequence"],
        0,
        "a refused batch was stored"
    );

    let first = post_batch(
        &c,
        base,
        "fig5",
        &json!({"transitions": [good, good]}),
        Some("b-1"),
    )
    .await
    .expect("answer");
    assert_eq!(first, (200, json!({"accepted": 2, "sequence": 2})));
    let again = post_batch(
        &c,
        base,
        "fig5",
        &json!({"transitions": [good, good]}),
        Some("b-1"),
    )
    .await
    .expect("answer");
    assert_eq!(
        again, first,
        "a batch sent again with its key is not stored twice"
    );
    let second = post_batch(&c, base, "fig5", &json!({"transitions": [good]}), None)
        .await
        .expect("answer");
    assert_eq!(second, (200, json!({"accepted": 1, "sequence": 3})));
    let s = wait_applied(&c, base, "fig5", 3, 3).await;
    assert_eq!(s["version"], 1, "{s}");
    assert_eq!(s["learning"]["last_sequence"], 3);
    let d: Value = serde_json::from_str(&decisions(&c, base, "fig5").await[0]).expect("JSON");
    assert_eq!(d["version"], 1);
    let text = c
        .get(format!("{base}/metrics"))
        .send()
        .await
        .expect("metrics")
        .text()
        .await
        .expect("text");
    for line in [
        "fechner_learning_transitions_accepted_total{library=\"fig5\"} 3",
        "fechner_learning_transitions_applied_total{library=\"fig5\"} 3",
        "fechner_learning_version{library=\"fig5\"} 1",
        "fechner_learning_lag_transitions{library=\"fig5\"} 0",
    ] {
        assert!(text.lines().any(|l| l == line), "no {line:?} in\n{text}");
    }
}

/// A data directory that cannot be made answers 503 with a detail naming
/// it, and acknowledges nothing; decisions go on.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn an_unwritable_data_directory_answers_503() {
    let dir = tempfile::tempdir().expect("tempdir");
    let file = dir.path().join("not-a-directory");
    std::fs::write(&file, b"x").expect("write");
    let server = learning_server(&file.join("data"), &[]);
    let c = client();
    let batch = random_batch(&mut SplitMix64::new(1), 3);
    let (status, body) = post_batch(&c, &server.base, "fig5", &batch, None)
        .await
        .expect("answer");
    assert_eq!(status, 503, "{body}");
    assert!(
        body["detail"].as_str().unwrap().contains("not-a-directory"),
        "{body}"
    );
    let d = decisions(&c, &server.base, "fig5").await;
    assert!(d[0].contains("\"version\":0"), "{}", d[0]);
}

/// A data directory that fills up refuses the batches it cannot store (503)
/// and acknowledges only those it stored: after a restart on a larger disk
/// the log holds exactly the acknowledged transitions.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_full_data_directory_acknowledges_only_what_it_stored() {
    let dir = tempfile::tempdir().expect("tempdir");
    let mnt = dir.path().join("small");
    std::fs::create_dir(&mnt).expect("mkdir");
    let mounted = std::process::Command::new("mount")
        .args(["-t", "tmpfs", "-o", "size=3m", "tmpfs"])
        .arg(&mnt)
        .status()
        .is_ok_and(|s| s.success());
    if !mounted {
        eprintln!("SKIPPED a_full_data_directory_acknowledges_only_what_it_stored: cannot mount a small tmpfs here (needs root)");
        return;
    }
    struct Unmount<'a>(&'a Path);
    impl Drop for Unmount<'_> {
        fn drop(&mut self) {
            let _ = std::process::Command::new("umount").arg(self.0).status();
        }
    }
    let _unmount = Unmount(&mnt);
    let data = mnt.join("data");
    let mut server = learning_server(
        &data,
        &["--publish-every", "0", "--snapshot-every", "1000000000"],
    );
    let c = client();
    let mut rng = SplitMix64::new(7);
    let (mut acked, mut refused) = (0u64, 0);
    for i in 0..400 {
        let batch = random_batch(&mut rng, 500);
        let (status, body) = post_batch(&c, &server.base, "fig5", &batch, Some(&format!("f-{i}")))
            .await
            .expect("answer");
        match status {
            200 => {
                acked += 500;
                assert_eq!(body["sequence"], acked, "{body}");
            }
            503 => {
                refused += 1;
                assert!(body["detail"].as_str().unwrap().contains("log"), "{body}");
                if refused >= 3 {
                    break;
                }
            }
            other => panic!("{other}: {body}"),
        }
    }
    assert!(
        refused > 0 && acked > 0,
        "the disk never filled ({acked} acknowledged)"
    );
    let s = summary(&c, &server.base, "fig5").await;
    assert_eq!(s["learning"]["last_sequence"], acked, "{s}");
    server.signal("KILL");
    server.wait_exit(Duration::from_secs(20));
    // The same log on a disk with room: exactly what was acknowledged.
    let big = dir.path().join("big");
    let copied = std::process::Command::new("cp")
        .args(["-r"])
        .arg(&data)
        .arg(&big)
        .status()
        .expect("cp");
    assert!(copied.success());
    let server = learning_server(&big, &["--publish-every", "0"]);
    let s = summary(&c, &server.base, "fig5").await;
    assert_eq!(s["learning"]["transitions_applied"], acked, "{s}");
}

/// `kill -9` while four clients post: after a restart (snapshot, replay)
/// every acknowledged transition is in the log exactly once (batches resent
/// with their idempotency keys are not stored twice, those lost unacknowledged
/// are stored on resending), and the versions and decisions equal those of
/// a server fed the same transitions in the same order that never died.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn kill_9_loses_nothing_acknowledged() {
    const EVERY: u64 = 400;
    let flags = ["--publish-every", "400", "--snapshot-every", "1200"];
    let data = tempfile::tempdir().expect("tempdir");
    let mut server = learning_server(data.path(), &flags);
    let c = client();
    // Batches of 1..=60 transitions, keyed; each client sends its own in turn.
    let mut rng = SplitMix64::new(42);
    let batches: Vec<(String, Value)> = (0..160)
        .map(|i| {
            let n = 1 + (rng.next_f64() * 60.0) as usize;
            (format!("kill9-{i}"), random_batch(&mut rng, n))
        })
        .collect();
    type Ranges = std::sync::Mutex<Vec<Option<(u64, u64)>>>;
    let ranges: std::sync::Arc<Ranges> =
        std::sync::Arc::new(std::sync::Mutex::new(vec![None; batches.len()]));
    let batches = std::sync::Arc::new(batches);
    let base = std::sync::Arc::new(std::sync::Mutex::new(server.base.clone()));
    let killed = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let mut clients = Vec::new();
    for w in 0..4usize {
        let (batches, ranges, base, killed, c) = (
            batches.clone(),
            ranges.clone(),
            base.clone(),
            killed.clone(),
            c.clone(),
        );
        clients.push(tokio::spawn(async move {
            let mut i = w;
            while i < batches.len() {
                let (key, batch) = &batches[i];
                let url = base.lock().unwrap().clone();
                match post_batch(&c, &url, "fig5", batch, Some(key)).await {
                    Some((200, body)) => {
                        let last = body["sequence"].as_u64().unwrap();
                        let n = body["accepted"].as_u64().unwrap();
                        ranges.lock().unwrap()[i] = Some((last + 1 - n, last));
                        i += 4;
                    }
                    // The server is down (or refused): send it again.
                    _ => {
                        assert!(killed.load(std::sync::atomic::Ordering::Relaxed));
                        tokio::time::sleep(Duration::from_millis(50)).await;
                    }
                }
            }
        }));
    }
    // Kill once a third of the batches are acknowledged, clients still posting.
    let deadline = Instant::now() + Duration::from_secs(120);
    while ranges.lock().unwrap().iter().flatten().count() < batches.len() / 3 {
        assert!(Instant::now() < deadline, "too slow");
        tokio::time::sleep(Duration::from_millis(5)).await;
    }
    killed.store(true, std::sync::atomic::Ordering::Relaxed);
    server.signal("KILL");
    server.wait_exit(Duration::from_secs(20));
    let acked_before: Vec<(usize, (u64, u64))> = ranges
        .lock()
        .unwrap()
        .iter()
        .enumerate()
        .filter_map(|(i, r)| r.map(|r| (i, r)))
        .collect();
    let restarted = learning_server(data.path(), &flags);
    *base.lock().unwrap() = restarted.base.clone();
    for h in clients {
        h.await.expect("client");
    }
    // Resending acknowledged batches gives their first answer again.
    for &(i, (first, last)) in acked_before.iter().take(5) {
        let (status, body) = post_batch(
            &c,
            &restarted.base,
            "fig5",
            &batches[i].1,
            Some(&batches[i].0),
        )
        .await
        .expect("answer");
        assert_eq!(status, 200);
        assert_eq!(
            (
                body["sequence"].as_u64().unwrap(),
                body["accepted"].as_u64().unwrap()
            ),
            (last, last + 1 - first)
        );
    }
    // The ranges tile 1..=total: every batch once, nothing else.
    let mut all: Vec<(u64, u64, usize)> = ranges
        .lock()
        .unwrap()
        .iter()
        .enumerate()
        .map(|(i, r)| {
            let (a, b) = r.expect("every batch acknowledged");
            (a, b, i)
        })
        .collect();
    all.sort_unstable();
    let mut next = 1;
    for &(a, b, i) in &all {
        assert_eq!(a, next, "batch {i} is not where the one before ended");
        let n = batches[i].1["transitions"].as_array().unwrap().len() as u64;
        assert_eq!(b + 1 - a, n);
        next = b + 1;
    }
    let total = next - 1;
    let s = wait_applied(&c, &restarted.base, "fig5", total, EVERY).await;
    assert_eq!(s["learning"]["last_sequence"], total, "{s}");
    assert_eq!(s["version"], total / EVERY, "{s}");
    assert!(
        restarted.output().contains("learning: log recovered"),
        "{}",
        restarted.output()
    );

    // A server that never died, fed the same batches in sequence order.
    let fresh = tempfile::tempdir().expect("tempdir");
    let reference = learning_server(fresh.path(), &flags);
    for &(a, b, i) in &all {
        let (status, body) = post_batch(&c, &reference.base, "fig5", &batches[i].1, None)
            .await
            .expect("answer");
        assert_eq!(
            (status, body["sequence"].as_u64()),
            (200, Some(b)),
            "{a}..{b}"
        );
    }
    let r = wait_applied(&c, &reference.base, "fig5", total, EVERY).await;
    assert_eq!(r["version"], s["version"]);
    assert_eq!(
        decisions(&c, &reference.base, "fig5").await,
        decisions(&c, &restarted.base, "fig5").await,
        "the restarted server decides unlike one that never died"
    );
}

/// fig5 (the reference gridworld) with another slip, and a wall at `wall`.
fn fig5_world(slip: f64, wall: Option<(usize, usize)>) -> Value {
    let mut doc: Value =
        serde_json::from_str(include_str!("../../policies/fig5.mdp.json")).expect("JSON");
    doc["gridworld"]["slip"] = json!(slip);
    if let Some((r, c)) = wall {
        let mut row: Vec<char> = doc["gridworld"]["map"][r]
            .as_str()
            .unwrap()
            .chars()
            .collect();
        row[c] = '#';
        doc["gridworld"]["map"][r] = json!(row.into_iter().collect::<String>());
    }
    doc
}

/// The target of learning while serving: the fig5 library, built with slip
/// 0, served where the slip is 0.2 (and where a wall its model lacks
/// stands), fed 50·|S|·|A| transitions with s and a drawn uniformly, chooses
/// at k = exact and at k = 30 a policy whose exact value in the real world
/// is within 0.01·M of the best for at least 99% of (state, spec) pairs.
#[test]
fn a_library_adapts_to_the_world_it_serves() {
    use fechner::offline::online::{learning_curve, CurveSetup};
    let shipped = fig5_world(0.0, None);
    for (what, real) in [
        ("slip 0.2", fig5_world(0.2, None)),
        ("a wall at 8,6", fig5_world(0.0, Some((8, 6)))),
    ] {
        let curve =
            learning_curve(&shipped, &real, &[0.0, 50.0], &CurveSetup::default()).expect("curve");
        let (before, after) = (&curve[0], &curve[1]);
        eprintln!("{what}: before {before:?}, after {after:?}");
        assert!(
            after.within_exact >= 0.99 && after.within_30 >= 0.99,
            "{what}: {after:?}"
        );
        assert!(
            before.within_exact < 0.99 || before.within_30 < 0.99,
            "{what}: the shipped model was already right, {before:?}"
        );
    }
}

/// A Laplace-only library learns its values by TD over its γ grid,
/// off-policy, and states a precision that tightens with the counts, so
/// that its `max_k` rises as evidence accrues: on the two-state library of
/// the tests ("a" → "b", reward 1, then the end), the learnt values
/// approach V_γ(a) = 1 for the policy that takes the action, and the other
/// policy (stochastic, 0.75 on it) learns with weights π(a|s)/prob.
#[test]
fn a_laplace_library_learns_by_td_and_its_max_k_rises() {
    use fechner::learning::estimate::{Base, Settings};
    use fechner::learning::transition::Transition;
    let lib = crate::support::laplace_library();
    let base = Base::new(
        std::sync::Arc::new(lib),
        Settings {
            prior_weight: 0.0,
            pool_weight: 0.0,
        },
    )
    .expect("a Laplace-only library learns");
    assert!(base.derivations().is_none());
    let mut estimate = base.fresh();
    let step = Transition {
        s: 0,
        a: 1,
        r: 1.0,
        s2: 1,
        done: true,
        prob: Some(0.5),
    };
    let mut max_k = Vec::new();
    let mut precision = Vec::new();
    let mut fed = 0u64;
    for n in [100u64, 10_000, 1_000_000, 40_000_000] {
        while fed < n {
            base.apply(&mut estimate, &step);
            fed += 1;
        }
        let learnt = base.publish(&estimate).expect("publish");
        max_k.push(learnt.max_k());
        precision.push(learnt.precision().expect("stated"));
        for p in 0..2 {
            for v in learnt.samples(0, p).to_vec() {
                assert!((v - 1.0).abs() < 1e-9, "V(a) = {v} for policy {p}");
            }
        }
    }
    eprintln!("precision {precision:?}, max_k {max_k:?}");
    assert!(precision.windows(2).all(|w| w[1] < w[0]), "{precision:?}");
    assert!(max_k.windows(2).all(|w| w[1] >= w[0]), "{max_k:?}");
    assert!(max_k[3] > max_k[0], "max_k did not rise: {max_k:?}");
}

/// `fechner learn --library` runs the server's estimators offline: the
/// library it writes from a log of transitions decides as the server does
/// at the version made from the same transitions (version aside).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn offline_and_online_learning_agree() {
    let data = tempfile::tempdir().expect("tempdir");
    let server = learning_server(data.path(), &["--publish-every", "300"]);
    let c = client();
    let batch = random_batch(&mut SplitMix64::new(5), 300);
    let (status, _) = post_batch(&c, &server.base, "fig5", &batch, None)
        .await
        .expect("answer");
    assert_eq!(status, 200);
    wait_applied(&c, &server.base, "fig5", 300, 300).await;
    let log = data.path().join("log.jsonl");
    let lines: Vec<String> = batch["transitions"]
        .as_array()
        .unwrap()
        .iter()
        .map(Value::to_string)
        .collect();
    std::fs::write(&log, lines.join("\n")).expect("write");
    let out = data.path().join("learnt.json");
    let lib = std::path::PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("policies/fig5.json");
    let status = std::process::Command::new(env!("CARGO_BIN_EXE_fechner"))
        .arg("learn")
        .arg("--library")
        .arg(&lib)
        .arg("--transitions")
        .arg(&log)
        .arg("-o")
        .arg(&out)
        .status()
        .expect("fechner learn");
    assert!(status.success());
    for state in ["0,0", "3,4", "10,3"] {
        for (discount, k) in [
            (json!({"kind": "horizon", "steps": 20}), "exact"),
            (json!({"kind": "hyperbolic", "rate": 0.1}), "10"),
        ] {
            let offline = std::process::Command::new(env!("CARGO_BIN_EXE_fechner"))
                .arg("decide")
                .arg(&out)
                .arg(state)
                .arg("--discount")
                .arg(discount.to_string())
                .arg("--k")
                .arg(k)
                .output()
                .expect("fechner decide");
            let mut offline: Value = serde_json::from_slice(&offline.stdout).expect("JSON");
            let k: Value = if k == "exact" {
                json!("exact")
            } else {
                json!(10)
            };
            let mut online: Value = c
                .post(format!("{}/v1/libraries/fig5/decide", server.base))
                .json(&json!({"state": state, "discount": discount, "k": k}))
                .send()
                .await
                .expect("decide")
                .json()
                .await
                .expect("JSON");
            assert_eq!(online["version"], 1);
            offline.as_object_mut().unwrap().remove("version");
            online.as_object_mut().unwrap().remove("version");
            assert_eq!(offline, online, "{state} {discount} {k}");
        }
    }
}

/// `--publish-interval`: transitions that wait that long are published at a
/// marker the server writes into the log (so that replicas of one log
/// publish at the same point), and an episode keeps the version it started
/// with while new versions come.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn versions_by_time_and_episodes_keep_theirs() {
    let data = tempfile::tempdir().expect("tempdir");
    let server = Serve::builtin()
        .args(["--learn", "--learn-token", TOKEN, "--data-dir"])
        .args([data.path().as_os_str()])
        .args(["--publish-every", "0", "--publish-interval", "1"])
        .start();
    let c = client();
    let base = &server.base;
    let episode: Value = c
        .post(format!("{base}/v1/libraries/fig5/episodes"))
        .json(&json!({"state": "0,0", "discount": {"kind": "horizon", "steps": 30}}))
        .send()
        .await
        .expect("episode")
        .json()
        .await
        .expect("JSON");
    assert_eq!(episode["decision"]["version"], 0);
    let batch = random_batch(&mut SplitMix64::new(9), 50);
    let (status, _) = post_batch(&c, base, "fig5", &batch, None)
        .await
        .expect("answer");
    assert_eq!(status, 200);
    let deadline = Instant::now() + Duration::from_secs(30);
    loop {
        let s = summary(&c, base, "fig5").await;
        if s["version"] == 1 {
            assert_eq!(s["learning"]["version_sequence"], 50, "{s}");
            break;
        }
        assert!(Instant::now() < deadline, "no version by time: {s}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let id = episode["episode"].as_str().unwrap();
    let step: Value = c
        .post(format!("{base}/v1/episodes/{id}/step"))
        .json(&json!({"state": "0,1"}))
        .send()
        .await
        .expect("step")
        .json()
        .await
        .expect("JSON");
    assert_eq!(
        step["decision"]["version"], 0,
        "the episode changed version"
    );
    let d = decisions(&c, base, "fig5").await;
    assert!(d[0].contains("\"version\":1"), "{}", d[0]);
}
