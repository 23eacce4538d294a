//! Criterion benchmark of the online planner: one control tick (one MPC step around obstacles
//! predicted at constant velocity, horizon 10) along a 200-sample, 20 cm path with 0, 2 and 10
//! moving markers (conveyors crossing the path and markers moving along it). Before criterion
//! runs, a plain loop of 20 000 ticks per case prints the per-tick median, p99 and max (the
//! issue's targets are on the median and p99).
//!
//! `cargo bench -p lfd-core --bench online`

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use lfd_core::mpc::MpcParams;
use lfd_core::online::OnlinePlanner;
use lfd_core::reward::Reward;
use nalgebra::DMatrix;
use std::hint::black_box;
use std::time::{Duration, Instant};

const T: usize = 200;
const DT: f64 = 0.01;

/// A gently curved 20 cm path (the mpc bench's).
fn nominal() -> DMatrix<f64> {
    DMatrix::from_fn(T, 2, |t, k| {
        let x = 0.2 * t as f64 / (T - 1) as f64;
        if k == 0 {
            x
        } else {
            0.01 * (x * 10.0).sin()
        }
    })
}

/// Positions and velocities of `n` markers at every sample (`T x n x 2` each): every third on
/// a conveyor moving along the path at 2 cm/s, the others crossing it at 1 cm/s, 8 to 15 mm
/// off the path at the start.
fn movers(n: usize) -> (Vec<f64>, Vec<f64>) {
    let mut pos = vec![0.0; T * n * 2];
    let mut vel = vec![0.0; T * n * 2];
    for t in 0..T {
        let time = t as f64 * DT;
        for j in 0..n {
            let x0 = 0.03 + 0.14 * j as f64 / n.max(1) as f64;
            let side = if j % 2 == 0 { 1.0 } else { -1.0 };
            let v = if j % 3 == 0 {
                [0.02, 0.0]
            } else {
                [0.0, -side * 0.01]
            };
            let y0 = 0.01 * (x0 * 10.0).sin() + side * (0.008 + 0.007 * (j % 3) as f64 / 2.0);
            let k = (t * n + j) * 2;
            pos[k] = x0 + v[0] * time;
            pos[k + 1] = y0 + v[1] * time;
            vel[k] = v[0];
            vel[k + 1] = v[1];
        }
    }
    (pos, vel)
}

fn reward() -> Reward {
    Reward::new(
        vec![200.0, 200.0],
        vec![("marker".into(), vec![475.8, 8576.3])],
    )
    .expect("valid reward")
}

/// One tick at the planner's current sample (reset at the end of the path).
#[inline]
fn tick(op: &mut OnlinePlanner, n: usize, pos: &[f64], vel: &[f64]) -> [f64; 3] {
    if op.done() {
        op.reset();
    }
    let t = op.sample();
    let r = t * n * 2..(t + 1) * n * 2;
    let s = op
        .step(&pos[r.clone()], None, Some(&vel[r]), None)
        .expect("tick");
    s.position
}

fn percentiles(n: usize, op: &mut OnlinePlanner, pos: &[f64], vel: &[f64]) {
    let mut times = Vec::with_capacity(20_000);
    for _ in 0..2_000 {
        black_box(tick(op, n, pos, vel));
    }
    for _ in 0..20_000 {
        let t0 = Instant::now();
        black_box(tick(op, n, pos, vel));
        times.push(t0.elapsed().as_secs_f64() * 1e6);
    }
    times.sort_by(|a, b| a.partial_cmp(b).unwrap());
    let q = |f: f64| times[((times.len() - 1) as f64 * f).round() as usize];
    println!(
        "online tick, {n:2} moving obstacles: median {:.2} us, p99 {:.2} us, max {:.2} us \
         (20000 ticks)",
        q(0.5),
        q(0.99),
        times[times.len() - 1]
    );
}

fn bench(c: &mut Criterion) {
    let nom = nominal();
    let rw = reward();
    let params = MpcParams::default();
    let mut g = c.benchmark_group("online_tick");
    for n in [0usize, 2, 10] {
        let (pos, vel) = movers(n);
        let mut op = OnlinePlanner::new(&nom, &rw, &params, n, DT).expect("planner");
        percentiles(n, &mut op, &pos, &vel);
        op.reset();
        g.bench_function(BenchmarkId::from_parameter(format!("{n}_moving")), |b| {
            b.iter(|| tick(&mut op, n, black_box(&pos), black_box(&vel)))
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(2));
    targets = bench
}
criterion_main!(benches);
