//! Criterion benchmarks of the mimic tier: EM iterations and GMR queries over sizes.
//!
//! `cargo bench -p lfd-core --bench gmm` (short: 10 samples per case).

use std::time::Duration;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use lfd_core::gmm::{GmmParams, InitCovariances};
use lfd_core::gmr::Gmr;
use lfd_core::numeric::SplitMix64;
use nalgebra::DMatrix;

/// `n` points (t, x, y) of 7 noisy demos of a planar curve, like the LASA data.
fn curve_data(n: usize) -> DMatrix<f64> {
    let mut rng = SplitMix64::new(1);
    let per = n.div_ceil(7);
    DMatrix::from_fn(n, 3, |i, j| {
        let t = (i % per) as f64 / (per - 1).max(1) as f64;
        match j {
            0 => t,
            1 => 30.0 * (3.0 * t).sin() + rng.next_normal(),
            _ => 20.0 * (2.0 * t).cos() - 10.0 * t + rng.next_normal(),
        }
    })
}

fn start(x: &DMatrix<f64>, k: usize) -> GmmParams {
    // a fixed start: one k-means-initialised M-step, then a fixed number of iterations
    let init = GmmParams::new(k)
        .unwrap()
        .with_max_iter(0)
        .fit(x, None, &lfd_core::error::never)
        .unwrap()
        .mixture;
    GmmParams::new(k)
        .unwrap()
        .with_tol(0.0)
        .unwrap()
        .with_max_iter(10)
        .with_weights_init(Some(init.weights().clone()))
        .unwrap()
        .with_means_init(Some(init.means().clone()))
        .unwrap()
        .with_covariances_init(Some(InitCovariances::Covariances(
            init.covariances().to_vec(),
        )))
        .unwrap()
}

fn bench_em(c: &mut Criterion) {
    let mut g = c.benchmark_group("gmm_em_10_iterations");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(300));
    for &n in &[1000usize, 7000, 28000] {
        let x = curve_data(n);
        for &k in &[4usize, 16] {
            let p = start(&x, k);
            g.throughput(Throughput::Elements((n * 10) as u64));
            g.bench_with_input(BenchmarkId::new(format!("K{k}"), n), &x, |b, x| {
                b.iter(|| p.fit(x, None, &lfd_core::error::never).unwrap())
            });
        }
    }
    g.finish();
}

fn bench_gmr(c: &mut Criterion) {
    let mut g = c.benchmark_group("gmr_predict_mean_and_cov");
    g.sample_size(10)
        .measurement_time(Duration::from_secs(2))
        .warm_up_time(Duration::from_millis(300));
    let x = curve_data(7000);
    for &k in &[4usize, 16] {
        let mix = GmmParams::new(k)
            .unwrap()
            .with_max_iter(20)
            .fit(&x, None, &lfd_core::error::never)
            .unwrap()
            .mixture;
        let gmr = Gmr::new(&mix, &[0]).unwrap();
        for &q in &[1000usize, 10000] {
            let t = DMatrix::from_fn(q, 1, |i, _| i as f64 / (q - 1) as f64);
            g.throughput(Throughput::Elements(q as u64));
            g.bench_with_input(BenchmarkId::new(format!("K{k}"), q), &t, |b, t| {
                b.iter(|| gmr.predict(t).unwrap())
            });
        }
    }
    g.finish();
}

criterion_group!(benches, bench_em, bench_gmr);
criterion_main!(benches);
