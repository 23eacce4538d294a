//! Synthetic emulate-tier cases shared by the integration tests (a corridor-like pick and place
//! and a two-class sweep), built on the MPC with a known reward.

#![allow(dead_code)]

use lfd_core::ioc::Demo;
use lfd_core::mpc::{plan, MpcParams};
use lfd_core::numeric::SplitMix64;
use lfd_core::reward::{Obstacle, Reward};
use nalgebra::DMatrix;

/// A gently curved path about 20 cm long along x.
pub fn curved(t_len: usize) -> DMatrix<f64> {
    DMatrix::from_fn(t_len, 2, |t, k| {
        let x = 0.2 * t as f64 / (t_len - 1) as f64;
        if k == 0 {
            x
        } else {
            0.01 * (x * 10.0).sin()
        }
    })
}

/// The corridor's ground truth (the values the paper learnt).
pub fn corridor_truth() -> Reward {
    Reward::new(
        vec![200.0, 200.0],
        vec![("marker".into(), vec![475.8, 8576.3])],
    )
    .expect("valid")
}

/// Corridor walls at +-3 cm.
pub fn corridor_mpc() -> MpcParams {
    MpcParams::default()
        .with_d_bounds(Some((vec![-0.03], vec![0.03])))
        .expect("valid")
}

/// True if the offsets jump by more than `jump` in one step (a side switch).
fn jumps(offsets: &DMatrix<f64>, jump: f64) -> bool {
    (1..offsets.nrows())
        .any(|t| (0..offsets.ncols()).any(|k| (offsets[(t, k)] - offsets[(t - 1, k)]).abs() > jump))
}

/// `n` noise-free corridor demos: one marker each, near the path, layouts at a side switch
/// rejected. Returns the nominal and the demos.
pub fn corridor(n: usize, seed: u64) -> (DMatrix<f64>, Vec<Demo>) {
    let nom = curved(150);
    let truth = corridor_truth();
    let mpc = corridor_mpc();
    let mut rng = SplitMix64::new(seed);
    let mut demos = Vec::new();
    while demos.len() < n {
        let x = 0.06 + 0.08 * rng.next_f64();
        let side = if rng.next_f64() < 0.5 { -1.0 } else { 1.0 };
        let y = 0.01 * (x * 10.0).sin() + side * (0.004 + 0.012 * rng.next_f64());
        let obs = vec![Obstacle::new(vec![x, y], "marker")];
        let p = plan(&nom, &obs, &truth, &mpc, &lfd_core::error::never).expect("plan");
        if jumps(&p.offsets, 0.003) {
            continue;
        }
        demos.push(Demo::new(p.path, obs));
    }
    (nom, demos)
}

/// A two-class sweep-like case: `marker` (keep far) and `cup` (may pass closer), one or two
/// obstacles per demo.
pub fn sweep_truth() -> Reward {
    Reward::new(
        vec![150.0, 250.0],
        vec![
            ("marker".into(), vec![600.0, 6000.0]),
            ("cup".into(), vec![2500.0, 20000.0]),
        ],
    )
    .expect("valid")
}

pub fn sweep(n: usize, seed: u64) -> (DMatrix<f64>, Vec<Demo>) {
    let t_len = 140;
    let nom = DMatrix::from_fn(t_len, 2, |t, k| {
        let s = t as f64 / (t_len - 1) as f64;
        if k == 0 {
            0.25 * s
        } else {
            0.04 * s * s
        }
    });
    let truth = sweep_truth();
    let mpc = MpcParams::default();
    let mut rng = SplitMix64::new(seed);
    let mut demos = Vec::new();
    while demos.len() < n {
        let k = 1 + (rng.next_f64() * 2.0) as usize;
        let mut obs = Vec::new();
        for j in 0..k {
            let s = 0.25 + 0.5 * rng.next_f64();
            let side = if rng.next_f64() < 0.5 { -1.0 } else { 1.0 };
            let class = if (demos.len() + j) % 2 == 0 {
                "marker"
            } else {
                "cup"
            };
            obs.push(Obstacle::new(
                vec![
                    0.25 * s,
                    0.04 * s * s + side * (0.004 + 0.01 * rng.next_f64()),
                ],
                class,
            ));
        }
        let p = plan(&nom, &obs, &truth, &mpc, &lfd_core::error::never).expect("plan");
        if jumps(&p.offsets, 0.003) {
            continue;
        }
        demos.push(Demo::new(p.path, obs));
    }
    (nom, demos)
}

/// `n` wiggly demos of `t` samples along a 20 cm arc (a deterministic wiggle per demo stands
/// in for noise), each with one marker on the x axis.
pub fn wiggly_demos(n: usize, t: usize) -> Vec<Demo> {
    (0..n)
        .map(|i| {
            let pts = DMatrix::from_fn(t, 2, |k, c| {
                let s = k as f64 / (t - 1) as f64;
                let wiggle = 4e-4 * ((7.0 * s + i as f64) * 3.1).sin();
                if c == 0 {
                    0.2 * s
                } else {
                    0.015 * (std::f64::consts::PI * s).sin() + wiggle
                }
            });
            Demo::new(
                pts,
                vec![Obstacle::new(vec![0.05 + 0.03 * i as f64, 0.0], "marker")],
            )
        })
        .collect()
}
