//! Criterion benchmarks of the imitate tier: fit and rollout of a 1000-sample 2-D path with 10,
//! 50 and 100 basis functions, and a batch of 1000 rollouts.
//! Run briefly: `cargo bench -p lfd-core --bench dmp`.

use std::hint::black_box;
use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use lfd_core::dmp::{Dmp, DmpParams, FitData, RolloutSpec};

fn path(n: usize) -> (Vec<f64>, f64) {
    let dt = 1.0 / (n - 1) as f64;
    let mut p = Vec::with_capacity(2 * n);
    for k in 0..n {
        let t = k as f64 * dt;
        p.push((3.0 * t).sin());
        p.push(t * t + (5.0 * t).cos());
    }
    (p, dt)
}

fn bench(c: &mut Criterion) {
    let n = 1000;
    let (p, dt) = path(n);
    let mut g = c.benchmark_group("dmp");
    g.sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    for nb in [10usize, 50, 100] {
        let params = DmpParams::default()
            .with_n_basis(nb)
            .expect("valid n_basis");
        g.bench_with_input(BenchmarkId::new("fit", nb), &nb, |b, _| {
            b.iter(|| {
                Dmp::fit(
                    &params,
                    FitData::new(black_box(&p), n, 2, dt),
                    &lfd_core::error::never,
                )
            })
        });
        let m =
            Dmp::fit(&params, FitData::new(&p, n, 2, dt), &lfd_core::error::never).expect("fit");
        let spec = RolloutSpec::default();
        g.bench_with_input(BenchmarkId::new("rollout", nb), &nb, |b, _| {
            b.iter(|| m.rollout(black_box(&spec), &lfd_core::error::never))
        });
    }
    let m = Dmp::fit(
        &DmpParams::default().with_n_basis(50).expect("valid"),
        FitData::new(&p, n, 2, dt),
        &lfd_core::error::never,
    )
    .expect("fit");
    let batch = 1000;
    let starts: Vec<f64> = (0..batch * 2).map(|i| (i as f64 * 0.37).sin()).collect();
    let goals: Vec<f64> = starts.iter().map(|s| s + 1.0).collect();
    let spec = RolloutSpec::default();
    g.bench_function("rollout_batch_1000/50", |b| {
        b.iter(|| {
            m.rollout_batch(
                black_box(&starts),
                &goals,
                batch,
                &spec,
                None,
                &lfd_core::error::never,
            )
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
