//! Benchmarks of the pieces behind value heads and model libraries: the
//! network of a model library per observation (batch 1 and 256; the MLP of
//! `tests/data/models`, observation 8 → 64 → 64 → 4·32), the inverse
//! weights of one spec on a grid already factorised, and a new grid's
//! factorisation with its max_k (what `POST /v1/weights` pays for a grid it
//! has not seen).
//!
//! Run with `cargo bench --bench heads`.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use fechner::maths::discount::Discount;
use fechner::maths::heads::Grid;
use fechner::model::ModelLibrary;
use std::hint::black_box;
use std::path::PathBuf;
use std::time::Duration;

fn default_grid(m: usize, h: usize) -> Vec<f64> {
    let (hi, lo) = (4.0f64.ln(), (0.25 / h as f64).ln());
    let mut g: Vec<f64> = (0..m)
        .map(|j| (-(hi + (lo - hi) * j as f64 / (m - 1) as f64).exp()).exp())
        .collect();
    g.sort_by(f64::total_cmp);
    g
}

fn bench_network(c: &mut Criterion) {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("tests/data/models/mlp.json");
    let Ok(lib) = ModelLibrary::load(&path) else {
        eprintln!("tests/data/models/mlp.json does not load: skipping the network benchmarks");
        return;
    };
    let mut group = c.benchmark_group("network_mlp_8_64_64_128");
    for n in [1usize, 256] {
        let obs: Vec<f32> = (0..n * 8).map(|i| ((i as f32) * 0.37).sin()).collect();
        group.throughput(Throughput::Elements(n as u64));
        group.bench_function(format!("batch_{n}"), |b| {
            b.iter(|| lib.run(black_box(&obs), n).map(|o| o.len()))
        });
    }
    group.finish();
}

fn bench_weights(c: &mut Criterion) {
    let gammas = default_grid(64, 1024);
    let Ok(grid) = Grid::new(&gammas, 1024, 1e-6) else {
        return;
    };
    let mut group = c.benchmark_group("inverse_weights");
    let mut steps = 1.0;
    group.bench_function("new_horizon_spec_grid64_H1024_k10", |b| {
        b.iter(|| {
            steps = if steps > 1000.0 { 1.0 } else { steps + 1.0 };
            let spec = Discount::Horizon {
                steps,
                deadline: None,
            };
            grid.coefficients(black_box(&spec), 10)
                .map(|c| c.error_bound)
        })
    });
    group
        .sample_size(10)
        .measurement_time(Duration::from_secs(20));
    let mut scale = 1.0;
    group.bench_function("new_grid64_H1024_factorisation_only", |b| {
        b.iter(|| {
            scale *= 1.000_001;
            let g: Vec<f64> = gammas.iter().map(|x| x.powf(scale)).collect();
            let mut options = fechner::maths::inversion::DEFAULT_FIT;
            options.precision = 1e-6;
            fechner::maths::inversion::Inverter::new(black_box(&g), 1024, options)
                .map(|i| i.nodes().len())
        })
    });
    group.bench_function("new_grid64_H1024_factorisation_and_max_k", |b| {
        b.iter(|| {
            scale *= 1.000_001;
            let g: Vec<f64> = gammas.iter().map(|x| x.powf(scale)).collect();
            Grid::new(black_box(&g), 1024, 1e-6).map(|g| g.max_k())
        })
    });
    group.finish();
}

criterion_group!(benches, bench_network, bench_weights);
criterion_main!(benches);
