//! Criterion benchmarks of the MPC: one step, and a whole 200-step plan with 0, 2 and 10
//! obstacles, for the projected-Newton step solver (default) and argmin's L-BFGS.
//!
//! `cargo bench -p lfd-core --bench mpc`

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use lfd_core::mpc::{plan, MpcParams, Planner, StepSolver};
use lfd_core::reward::{Obstacle, Reward};
use nalgebra::DMatrix;
use std::hint::black_box;
use std::time::Duration;

/// A gently curved 20 cm path of `t_len` samples.
fn nominal(t_len: usize) -> DMatrix<f64> {
    DMatrix::from_fn(t_len, 2, |t, k| {
        let x = 0.2 * t as f64 / (t_len - 1) as f64;
        if k == 0 {
            x
        } else {
            0.01 * (x * 10.0).sin()
        }
    })
}

/// `n` markers spread along the path, alternating sides, 8 to 12 mm off it.
fn obstacles(n: usize) -> Vec<Obstacle> {
    (0..n)
        .map(|j| {
            let x = 0.03 + 0.14 * j as f64 / n.max(1) as f64;
            let side = if j % 2 == 0 { 1.0 } else { -1.0 };
            Obstacle::new(
                vec![
                    x,
                    0.01 * (x * 10.0).sin() + side * (0.008 + 0.004 * (j % 3) as f64 / 2.0),
                ],
                "marker",
            )
        })
        .collect()
}

fn reward() -> Reward {
    Reward::new(
        vec![200.0, 200.0],
        vec![("marker".into(), vec![475.8, 8576.3])],
    )
    .expect("valid reward")
}

fn bench(c: &mut Criterion) {
    let nom = nominal(200);
    let rw = reward();
    let mut g = c.benchmark_group("mpc_plan_200_steps");
    for solver in [StepSolver::ProjectedNewton, StepSolver::Lbfgs] {
        let params = MpcParams::default().with_solver(solver);
        for n in [0usize, 2, 10] {
            let obs = obstacles(n);
            g.bench_with_input(
                BenchmarkId::new(format!("{solver:?}"), format!("{n}_obstacles")),
                &obs,
                |b, obs| {
                    b.iter(|| {
                        plan(
                            black_box(&nom),
                            black_box(obs),
                            &rw,
                            &params,
                            &lfd_core::error::never,
                        )
                        .expect("plan")
                    })
                },
            );
        }
    }
    g.finish();

    // One step in the middle of the obstacle region, warm-started as in a plan.
    let mut g = c.benchmark_group("mpc_one_step");
    for solver in [StepSolver::ProjectedNewton, StepSolver::Lbfgs] {
        let params = MpcParams::default().with_solver(solver);
        for n in [2usize, 10] {
            let obs = obstacles(n);
            let pl = Planner::new(&nom, &obs, &rw, &params).expect("planner");
            let (p, steps) = pl.run_detailed().expect("plan");
            let t = 60;
            let d_t = [p.offsets[(t, 0)]];
            let prev = &steps[t - 1].commands;
            let mut warm: Vec<f64> = prev[1..].to_vec();
            warm.push(prev[prev.len() - 1]);
            g.bench_function(
                BenchmarkId::new(format!("{solver:?}"), format!("{n}_obstacles_warm")),
                |b| {
                    b.iter(|| {
                        pl.solve_step(t, black_box(&d_t), black_box(&warm))
                            .expect("step")
                    })
                },
            );
        }
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default()
        .sample_size(10)
        .warm_up_time(Duration::from_millis(300))
        .measurement_time(Duration::from_secs(1));
    targets = bench
}
criterion_main!(benches);
