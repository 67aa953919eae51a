//! Benchmarks of the core: building a large library, and computing one
//! decision from a loaded library (with the (spec, k) weights cached, and
//! with weights computed afresh as for a spec never seen before, or for an
//! episode's shifted spec), and a batch of 1000 decisions.
//!
//! Run with `cargo bench --bench core`.

use criterion::{criterion_group, criterion_main, BatchSize, Criterion};
use fechner::decision::{decide, decide_into, AtState, DecisionView};
use fechner::library::Library;
use fechner::maths::discount::{Discount, Order};
use fechner::offline::build::{build, BuildOptions};
use serde_json::{json, Value};
use std::hint::black_box;
use std::time::Duration;

/// An open 100×100 gridworld (no walls) with five reward cells.
fn open_grid() -> Value {
    let mut rows: Vec<Vec<u8>> = vec![vec![b'.'; 100]; 100];
    rows[0][0] = b'S';
    for (key, (r, c)) in [
        (b'A', (10, 10)),
        (b'B', (30, 70)),
        (b'C', (60, 20)),
        (b'D', (80, 90)),
        (b'E', (99, 99)),
    ] {
        rows[r][c] = key;
    }
    let map: Vec<String> = rows
        .into_iter()
        .map(|r| String::from_utf8(r).unwrap_or_default())
        .collect();
    json!({"name": "open100", "gridworld": {"map": map, "rewards": {"A": 1, "B": 2, "C": 3, "D": 4, "E": 5}}})
}

fn bench_build(c: &mut Criterion) {
    let mdp = open_grid();
    let opts = BuildOptions {
        horizon: 1024,
        gammas: 64,
        ..BuildOptions::default()
    };
    let mut group = c.benchmark_group("build");
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(30));
    group.bench_function("open100x100_5goals_64gammas_H1024", |b| {
        b.iter(|| build(black_box(&mdp), "open100", &opts, &|_, _| {}))
    });
    group.finish();
}

fn bench_decide(c: &mut Criterion) {
    let lib = Library::reference();
    let start = lib.resolve_state_text("0,0").unwrap_or(0);
    let spec = Discount::Horizon {
        steps: 40.0,
        deadline: None,
    };
    let k = Order::Post(fechner::maths::discount::PostK::saturating(30));
    let weights = lib.weights(&spec, k).unwrap_or_default();
    let mut group = c.benchmark_group("decide_fig5");
    group.bench_function("cached_weights", |b| {
        b.iter(|| {
            decide(
                &AtState::new(&lib, black_box(start)),
                k,
                black_box(&weights),
                None,
            )
        })
    });
    // The decision and its JSON as the service writes it.
    let mut out = Vec::with_capacity(1024);
    group.bench_function("cached_weights_with_json", |b| {
        b.iter(|| {
            out.clear();
            let at = AtState::new(&lib, black_box(start));
            let d = decide(&at, k, black_box(&weights), None);
            DecisionView::new(&at, &d, None).write_json(&mut out);
            out.len()
        })
    });
    let mut steps = 0u32;
    group.bench_function("new_horizon_weights_and_decide", |b| {
        b.iter_batched(
            || {
                steps = steps % 200 + 1;
                Discount::Horizon {
                    steps: f64::from(steps),
                    deadline: None,
                }
            },
            |spec| {
                let w = lib.weights(&spec, k).unwrap_or_default();
                decide(&AtState::new(&lib, start), k, &w, None)
            },
            BatchSize::SmallInput,
        )
    });
    group.bench_function("new_hyperbolic_weights_and_decide", |b| {
        b.iter_batched(
            || {
                steps = steps % 200 + 1;
                Discount::Hyperbolic {
                    rate: 0.01 * f64::from(steps),
                    power: 1.0,
                    deadline: None,
                }
            },
            |spec| {
                let w = lib.weights(&spec, k).unwrap_or_default();
                decide(&AtState::new(&lib, start), k, &w, None)
            },
            BatchSize::SmallInput,
        )
    });
    // An episode step: a 200-step horizon shifted to step t = 1..199 (a new
    // key per t), weights computed as on a cache miss, then the decision.
    let episode = Discount::Horizon {
        steps: 200.0,
        deadline: None,
    };
    let mut t = 0u64;
    group.bench_function("episode_step_shifted_weights_and_decide", |b| {
        b.iter(|| {
            t = t % 199 + 1;
            let spec = episode.shifted(black_box(t));
            let w = lib.weights(&spec, k).unwrap_or_default();
            decide(&AtState::new(&lib, start), k, &w, None)
        })
    });
    // A batch of 1000 decisions at cycling states with cached weights:
    // 1000 × 5 policy evaluations.
    let n = lib.n_states();
    group.throughput(criterion::Throughput::Elements(
        1000 * lib.policies().len() as u64,
    ));
    group.bench_function("batch_1000_cached_weights", |b| {
        b.iter(|| {
            let mut chosen = 0usize;
            for i in 0..1000 {
                let d = decide(&AtState::new(&lib, black_box(i % n)), k, &weights, None);
                chosen += d.chosen.unwrap_or(0);
            }
            chosen
        })
    });
    // The same batch with its answer written, as decide/batch does: one
    // decision buffer reused, every decision's JSON appended to one body.
    let mut body = Vec::with_capacity(1 << 20);
    group.bench_function("batch_1000_cached_weights_with_json", |b| {
        b.iter(|| {
            body.clear();
            let mut d = decide(&AtState::new(&lib, start), k, &weights, None);
            for i in 0..1000 {
                let at = AtState::new(&lib, black_box(i % n));
                decide_into(&at, k, &weights, None, &mut d);
                DecisionView::new(&at, &d, None).write_json(&mut body);
                body.push(b',');
            }
            body.len()
        })
    });
    group.finish();
}

criterion_group!(benches, bench_decide, bench_build);
criterion_main!(benches);
