//! Behaviour of the receding-horizon MPC (issue 4, must-show 2-5) and of its path derivatives.

use crate::mpc::{plan, plan_batch, MpcParams, Plan, Planner, StepSolver};
use crate::numeric::SplitMix64;
use crate::reward::{Obstacle, Reward};
use crate::LfdError;
use nalgebra::DMatrix;

fn straight(t_len: usize, length: f64) -> DMatrix<f64> {
    DMatrix::from_fn(t_len, 2, |t, k| {
        if k == 0 {
            length * t as f64 / (t_len - 1) as f64
        } else {
            0.0
        }
    })
}

/// A gently curved 2-D path about 20 cm long along x.
fn curved(t_len: usize) -> DMatrix<f64> {
    DMatrix::from_fn(t_len, 2, |t, k| {
        let x = 0.2 * t as f64 / (t_len - 1) as f64;
        if k == 0 {
            x
        } else {
            0.01 * (x * 10.0).sin()
        }
    })
}

fn reward_scaled(f: f64) -> Reward {
    Reward::new(
        vec![200.0, 200.0],
        vec![("marker".into(), vec![475.8 * f, 8576.3 * f])],
    )
    .unwrap()
}

fn marker(x: f64, y: f64) -> Obstacle {
    Obstacle::new(vec![x, y], "marker")
}

fn column(m: &DMatrix<f64>, k: usize) -> Vec<f64> {
    m.column(k).iter().cloned().collect()
}

fn min_distance(path: &DMatrix<f64>, o: &[f64]) -> f64 {
    (0..path.nrows())
        .map(|t| {
            (0..o.len())
                .map(|i| (path[(t, i)] - o[i]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn an_obstacle_deflects_the_path_smoothly_to_the_free_side_and_it_returns() {
    // 40 cm path, 300 samples; the marker's response reaches about 10 cm along x, so the path
    // starts and ends outside it.
    let nom = straight(300, 0.4);
    let obs = [marker(0.2, 0.004)];
    let p = plan(
        &nom,
        &obs,
        &reward_scaled(1.0),
        &MpcParams::default(),
        &crate::error::never,
    )
    .unwrap();
    let d = column(&p.offsets, 0);
    let dmin = d.iter().cloned().fold(f64::INFINITY, f64::min);
    let dmax = d.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    // away from the obstacle (which is on the + side): never on the + side, a clear deflection
    assert!(dmax <= 1e-15, "went to the obstacle's side: {dmax}");
    assert!(dmin < -0.015, "deflection only {dmin}");
    // smooth: bounded change per step, one single dip (decreasing then increasing)
    let max_step = d
        .windows(2)
        .map(|w| (w[1] - w[0]).abs())
        .fold(0.0, f64::max);
    assert!(
        max_step < 0.05 * dmin.abs(),
        "max change per step {max_step}"
    );
    let argmin = d.iter().position(|&v| v == dmin).unwrap();
    assert!(d[..=argmin].windows(2).all(|w| w[1] <= w[0] + 1e-15));
    assert!(d[argmin..].windows(2).all(|w| w[1] >= w[0] - 1e-15));
    // returns to the nominal after the obstacle
    assert!(d[299].abs() < 1e-6, "end offset {}", d[299]);
    assert!(p.converged.iter().all(|&c| c));
    // the planned path keeps a larger distance than the nominal
    assert!(min_distance(&p.path, &[0.2, 0.004]) > 0.015);
    // mirrored obstacle, mirrored path
    let q = plan(
        &nom,
        &[marker(0.2, -0.004)],
        &reward_scaled(1.0),
        &MpcParams::default(),
        &crate::error::never,
    )
    .unwrap();
    assert!((&q.offsets + &p.offsets).amax() < 1e-12);
}

#[test]
fn bounds_are_never_crossed() {
    let nom = curved(150);
    let obs = [marker(0.07, 0.01)];
    let params = MpcParams::default()
        .with_d_bounds(Some((vec![-0.008], vec![0.02])))
        .unwrap()
        .with_u_max(Some(0.012))
        .unwrap();
    let p = plan(
        &nom,
        &obs,
        &reward_scaled(1.0),
        &params,
        &crate::error::never,
    )
    .unwrap();
    let d = column(&p.offsets, 0);
    let u = column(&p.commands, 0);
    let dmin = d.iter().cloned().fold(f64::INFINITY, f64::min);
    assert!(dmin >= -0.008, "crossed the wall: {dmin}");
    assert!(dmin < -0.008 + 1e-6, "the wall is active: {dmin}");
    assert!(u.iter().all(|&v| (-0.012..=0.012).contains(&v)));
    assert!(p.converged.iter().all(|&c| c));
    // without the wall the path goes further
    let free = plan(
        &nom,
        &obs,
        &reward_scaled(1.0),
        &MpcParams::default(),
        &crate::error::never,
    )
    .unwrap();
    assert!(free.offsets.min() < -0.012);
}

#[test]
fn narrower_obstacle_responses_give_smaller_clearance() {
    let nom = straight(150, 0.2);
    let o = [0.07, 0.002];
    let mut last_dev = f64::INFINITY;
    let mut last_dist = f64::INFINITY;
    for f in [0.5, 1.0, 2.0, 4.0, 8.0, 16.0] {
        let p = plan(
            &nom,
            &[marker(o[0], o[1])],
            &reward_scaled(f),
            &MpcParams::default(),
            &crate::error::never,
        )
        .unwrap();
        let dev = p.offsets.amax();
        let dist = min_distance(&p.path, &o);
        assert!(dev < last_dev, "R_inv x{f}: deviation {dev} >= {last_dev}");
        assert!(
            dist < last_dist,
            "R_inv x{f}: clearance {dist} >= {last_dist}"
        );
        last_dev = dev;
        last_dist = dist;
    }
}

/// Every step of several plans ends at a strict local optimum: projected gradient below `tol`,
/// reduced Hessian positive definite, and no point of a fine brute-force neighbourhood grid is
/// better.
#[test]
fn each_step_is_a_box_constrained_optimum() {
    let cases: Vec<(DMatrix<f64>, Vec<Obstacle>, MpcParams)> = vec![
        (
            curved(120),
            vec![marker(0.06, 0.012), marker(0.14, -0.008)],
            MpcParams::default(),
        ),
        (
            curved(120),
            vec![marker(0.06, 0.012), marker(0.1, -0.002)],
            MpcParams::default()
                .with_d_bounds(Some((vec![-0.006], vec![0.01])))
                .unwrap()
                .with_horizon(6)
                .unwrap(),
        ),
        (
            straight(100, 0.2),
            vec![marker(0.1, 0.003)],
            MpcParams::default()
                .with_u_max(Some(0.008))
                .unwrap()
                .with_lag(0.2)
                .unwrap(),
        ),
    ];
    let rw = reward_scaled(1.0);
    let mut active_seen = 0;
    for (nom, obs, params) in &cases {
        let pl = Planner::new(nom, obs, &rw, params).unwrap();
        let (p, steps) = pl.run_detailed().unwrap();
        for (t, s) in steps.iter().enumerate() {
            let dt = [p.offsets[(t, 0)]];
            let g = pl.step_gradient(t, &dt, &s.commands).unwrap();
            let (lo, hi) = pl.command_bounds(0);
            let pg = s
                .commands
                .iter()
                .zip(&g)
                .map(|(u, g)| (u - (u - g).clamp(lo, hi)).abs())
                .fold(0.0, f64::max);
            assert!(pg < params.tol(), "step {t}: projected gradient {pg}");
            assert!(s.converged);
            let free: Vec<usize> = (0..s.commands.len())
                .filter(|&i| s.commands[i] > lo + 1e-12 && s.commands[i] < hi - 1e-12)
                .collect();
            active_seen += s.commands.len() - free.len();
            let h = pl.step_hessian(t, &dt, &s.commands).unwrap();
            let hff = DMatrix::from_fn(free.len(), free.len(), |a, b| h[(free[a], free[b])]);
            if !free.is_empty() {
                assert!(hff.cholesky().is_some(), "step {t}: reduced Hessian not PD");
            }
            // brute force: coordinate grids of +-0.5 mm around the solution (clipped)
            if t % 7 == 0 {
                for i in 0..s.commands.len() {
                    for k in -50..=50 {
                        let mut u = s.commands.clone();
                        u[i] = (u[i] + 1e-5 * k as f64).clamp(lo, hi);
                        let c = pl.step_cost(t, &dt, &u).unwrap();
                        assert!(
                            c >= s.cost - 1e-12,
                            "step {t}: grid point better by {}",
                            s.cost - c
                        );
                    }
                }
            }
        }
    }
    assert!(
        active_seen > 20,
        "the cases must exercise active bounds ({active_seen})"
    );
}

/// Random small 1-D problems (horizon 1 and 2) against a brute-force search over a fine grid of
/// the whole box.
#[test]
fn random_small_steps_match_a_brute_force_grid() {
    let mut rng = SplitMix64::new(42);
    let nom = curved(12);
    let mut unimodal = 0;
    let mut n_cases = 0;
    for case in 0..60 {
        let horizon = 1 + case % 2;
        let q = 50.0 + 450.0 * rng.next_f64();
        let r = [
            300.0 + 3000.0 * rng.next_f64(),
            1000.0 + 20000.0 * rng.next_f64(),
        ];
        let rw = Reward::new(vec![q, q], vec![("marker".into(), r.to_vec())]).unwrap();
        let t = 5;
        let ox = nom[(t + 1, 0)] + 0.01 * (rng.next_f64() - 0.5);
        let oy = nom[(t + 1, 1)] + 0.03 * (rng.next_f64() - 0.5);
        let u_max = 0.005 + 0.03 * rng.next_f64();
        let params = MpcParams::default()
            .with_horizon(horizon)
            .unwrap()
            .with_lag(0.8 * rng.next_f64())
            .unwrap()
            .with_u_max(Some(u_max))
            .unwrap();
        let pl = Planner::new(&nom, &[marker(ox, oy)], &rw, &params).unwrap();
        let dt = [u_max * (2.0 * rng.next_f64() - 1.0)];
        let (lo, hi) = pl.command_bounds(0);
        let sol = pl.solve_step(t, &dt, &vec![0.0; horizon]).unwrap();
        assert!(sol.converged);
        n_cases += 1;
        if horizon == 1 {
            let n = 20_001;
            let grid: Vec<f64> = (0..n)
                .map(|i| lo + (hi - lo) * i as f64 / (n - 1) as f64)
                .collect();
            let costs: Vec<f64> = grid
                .iter()
                .map(|&u| pl.step_cost(t, &dt, &[u]).unwrap())
                .collect();
            let (imin, cmin) =
                costs.iter().enumerate().fold(
                    (0, f64::INFINITY),
                    |a, (i, &c)| if c < a.1 { (i, c) } else { a },
                );
            // local minima of the grid (including the ends)
            let n_local = (0..n)
                .filter(|&i| {
                    (i == 0 || costs[i] < costs[i - 1]) && (i == n - 1 || costs[i] < costs[i + 1])
                })
                .count();
            // the solver is never worse than the grid points around it
            let near = grid
                .iter()
                .zip(&costs)
                .filter(|(u, _)| (*u - sol.commands[0]).abs() <= 5e-4)
                .map(|(_, c)| *c)
                .fold(f64::INFINITY, f64::min);
            assert!(
                sol.cost <= near + 1e-12,
                "case {case}: {} vs nearby grid {near}",
                sol.cost
            );
            if n_local == 1 {
                unimodal += 1;
                assert!(
                    sol.cost <= cmin + 1e-12,
                    "case {case}: {} vs grid {cmin}",
                    sol.cost
                );
                assert!((sol.commands[0] - grid[imin]).abs() <= 2.0 * (hi - lo) / (n - 1) as f64);
            }
            // started at the grid's best point, the solver refines it
            let from_best = pl.solve_step(t, &dt, &[grid[imin]]).unwrap();
            assert!(from_best.cost <= cmin + 1e-12);
        } else {
            let n = 401;
            let mut cmin = f64::INFINITY;
            let mut best = [0.0; 2];
            for i in 0..n {
                for j in 0..n {
                    let u = [
                        lo + (hi - lo) * i as f64 / (n - 1) as f64,
                        lo + (hi - lo) * j as f64 / (n - 1) as f64,
                    ];
                    let c = pl.step_cost(t, &dt, &u).unwrap();
                    if c < cmin {
                        cmin = c;
                        best = u;
                    }
                }
            }
            let from_best = pl.solve_step(t, &dt, &best).unwrap();
            assert!(from_best.converged && from_best.cost <= cmin + 1e-12);
            // a 2-D neighbourhood grid around the default-start solution
            for i in -20..=20 {
                for j in -20..=20 {
                    let u = [
                        (sol.commands[0] + 2.5e-5 * i as f64).clamp(lo, hi),
                        (sol.commands[1] + 2.5e-5 * j as f64).clamp(lo, hi),
                    ];
                    assert!(pl.step_cost(t, &dt, &u).unwrap() >= sol.cost - 1e-12);
                }
            }
            if (sol.cost - from_best.cost).abs() < 1e-10 {
                unimodal += 1;
            }
        }
    }
    // most random cases have a single optimum in the box, where the solver found the global one
    assert!(
        unimodal * 2 > n_cases,
        "only {unimodal} of {n_cases} cases matched globally"
    );
}

#[test]
fn three_d_plan_on_a_straight_path_equals_the_2d_plan_in_its_plane() {
    let t_len = 120;
    let nom3 = DMatrix::from_fn(t_len, 3, |t, k| {
        if k == 0 {
            0.2 * t as f64 / (t_len - 1) as f64
        } else {
            0.0
        }
    });
    let nom2 = straight(t_len, 0.2);
    let rw3 = Reward::new(
        vec![150.0, 300.0, 200.0],
        vec![("marker".into(), vec![475.8, 2000.0, 8576.3])],
    )
    .unwrap();
    let rw2 = Reward::new(
        vec![150.0, 200.0],
        vec![("marker".into(), vec![475.8, 8576.3])],
    )
    .unwrap();
    // the frame of a path along x starts from the y axis: N = [y, z]
    let p3 = plan(
        &nom3,
        &[Obstacle::new(vec![0.08, 0.0, 0.003], "marker")],
        &rw3,
        &MpcParams::default(),
        &crate::error::never,
    )
    .unwrap();
    let p2 = plan(
        &nom2,
        &[marker(0.08, 0.003)],
        &rw2,
        &MpcParams::default(),
        &crate::error::never,
    )
    .unwrap();
    assert_eq!(p3.offsets.ncols(), 2);
    for t in 0..t_len {
        assert!(p3.offsets[(t, 0)].abs() < 1e-12);
        assert!((p3.offsets[(t, 1)] - p2.offsets[(t, 0)]).abs() < 1e-12);
        assert!((p3.path[(t, 2)] - p2.path[(t, 1)]).abs() < 1e-12);
    }
    assert!(p2.offsets.min() < -0.01);
}

#[test]
fn three_d_plan_around_a_helix_avoids_an_obstacle() {
    let t_len = 200;
    let nom = DMatrix::from_fn(t_len, 3, |t, k| {
        let s = 3.0 * t as f64 / (t_len - 1) as f64;
        match k {
            0 => 0.05 * s.cos(),
            1 => 0.05 * s.sin(),
            _ => 0.02 * s,
        }
    });
    let t_obs = 100;
    let o: Vec<f64> = (0..3)
        .map(|k| nom[(t_obs, k)] * if k < 2 { 1.05 } else { 1.0 })
        .collect();
    let rw = Reward::new(
        vec![200.0, 200.0, 200.0],
        vec![("cup".into(), vec![3000.0, 3000.0, 3000.0])],
    )
    .unwrap();
    let obs = [Obstacle::new(o.clone(), "cup")];
    let p = plan(&nom, &obs, &rw, &MpcParams::default(), &crate::error::never).unwrap();
    assert!(p.converged.iter().all(|&c| c));
    let before = min_distance(&nom, &o);
    let after = min_distance(&p.path, &o);
    assert!(after > before + 0.005, "clearance {before} -> {after}");
    // the offset is radial (inwards), i.e. it points away from the obstacle
    let x = p.path.row(t_obs);
    let r_path = (x[0] * x[0] + x[1] * x[1]).sqrt();
    assert!(r_path < 0.05 - 0.003);
    // every offset sample lies in the normal plane: x - xN orthogonal to the tangent
    let pl = Planner::new(&nom, &obs, &rw, &MpcParams::default()).unwrap();
    for t in 0..t_len {
        let tau = pl.frame().tangent(t);
        let dot: f64 = (0..3)
            .map(|k| (p.path[(t, k)] - nom[(t, k)]) * tau[k])
            .sum();
        assert!(dot.abs() < 1e-14);
    }
}

#[test]
fn newton_and_argmin_lbfgs_give_the_same_plan() {
    let nom = curved(150);
    let obs = [marker(0.06, 0.015), marker(0.15, -0.01)];
    let rw = reward_scaled(1.0);
    for params in [
        MpcParams::default(),
        MpcParams::default()
            .with_d_bounds(Some((vec![-0.005], vec![0.005])))
            .unwrap(),
    ] {
        let a = plan(&nom, &obs, &rw, &params, &crate::error::never).unwrap();
        let b = plan(
            &nom,
            &obs,
            &rw,
            &params.clone().with_solver(StepSolver::Lbfgs),
            &crate::error::never,
        )
        .unwrap();
        assert!(b.converged.iter().all(|&c| c));
        let diff = (&a.path - &b.path).amax();
        assert!(diff < 1e-9, "paths differ by {diff}");
    }
}

#[test]
fn user_dynamics_are_followed() {
    let nom = straight(80, 0.2);
    let obs = [marker(0.08, 0.003)];
    let a = DMatrix::from_row_slice(1, 1, &[0.3]);
    let b = DMatrix::from_row_slice(1, 1, &[0.6]);
    let params = MpcParams::default()
        .with_linear(&a, &b)
        .unwrap()
        .with_u_max(Some(0.02))
        .unwrap();
    let p = plan(
        &nom,
        &obs,
        &reward_scaled(1.0),
        &params,
        &crate::error::never,
    )
    .unwrap();
    for t in 0..79 {
        let expected = 0.3 * p.offsets[(t, 0)] + 0.6 * p.commands[(t, 0)];
        assert!((p.offsets[(t + 1, 0)] - expected).abs() < 1e-15);
    }
    assert!(p.commands.amax() <= 0.02);
    assert!(p.offsets.min() < -0.005);
}

#[test]
fn batch_plans_are_the_serial_plans_in_order() {
    let nom = curved(100);
    let envs: Vec<Vec<Obstacle>> = (0..6)
        .map(|i| {
            vec![marker(
                0.03 + 0.025 * i as f64,
                0.01 * (i as f64 - 2.5) / 2.5,
            )]
        })
        .collect();
    let rw = reward_scaled(1.0);
    let params = MpcParams::default();
    let one = plan_batch(
        std::slice::from_ref(&nom),
        &envs,
        &rw,
        &params,
        Some(1),
        &crate::error::never,
    )
    .unwrap();
    let two = plan_batch(
        std::slice::from_ref(&nom),
        &envs,
        &rw,
        &params,
        Some(2),
        &crate::error::never,
    )
    .unwrap();
    for (i, env) in envs.iter().enumerate() {
        let serial = plan(&nom, env, &rw, &params, &crate::error::never).unwrap();
        assert_eq!(one[i], serial);
        assert_eq!(two[i], serial);
    }
    let e = plan_batch(
        &[nom.clone(), nom.clone()],
        &envs,
        &rw,
        &params,
        None,
        &crate::error::never,
    )
    .unwrap_err();
    assert!(e.to_string().contains("nominal"));
    let mut bad = envs.clone();
    bad[3] = vec![Obstacle::new(vec![0.1, 0.0], "cup")];
    let e = plan_batch(&[nom], &bad, &rw, &params, Some(2), &crate::error::never).unwrap_err();
    assert!(e.to_string().contains("environments[3]"), "{e}");
}

#[test]
fn bad_input_is_rejected_with_the_argument_named() {
    let nom = straight(20, 0.2);
    let rw = reward_scaled(1.0);
    let p = MpcParams::default();
    let name = |e: LfdError| e.to_string();
    assert!(name(
        plan(
            &nom,
            &[Obstacle::new(vec![0.1, 0.0], "cup")],
            &rw,
            &p,
            &crate::error::never
        )
        .unwrap_err()
    )
    .contains("`obstacles`"));
    assert!(name(
        plan(
            &nom,
            &[Obstacle::new(vec![0.1, 0.0, 0.0], "marker")],
            &rw,
            &p,
            &crate::error::never
        )
        .unwrap_err()
    )
    .contains("obstacles[0]"));
    assert!(name(
        plan(
            &nom,
            &[marker(f64::NAN, 0.0)],
            &rw,
            &p,
            &crate::error::never
        )
        .unwrap_err()
    )
    .contains("`obstacles`"));
    assert!(name(MpcParams::default().with_horizon(0).unwrap_err()).contains("`horizon`"));
    assert!(name(MpcParams::default().with_lag(1.0).unwrap_err()).contains("`lag`"));
    assert!(name(MpcParams::default().with_lag(-0.1).unwrap_err()).contains("`lag`"));
    assert!(name(MpcParams::default().with_lag(f64::NAN).unwrap_err()).contains("`lag`"));
    assert!(name(MpcParams::default().with_u_max(Some(0.0)).unwrap_err()).contains("`u_max`"));
    assert!(name(MpcParams::default().with_u_max(Some(f64::NAN)).unwrap_err()).contains("`u_max`"));
    assert!(name(MpcParams::default().with_tol(0.0).unwrap_err()).contains("`tol`"));
    assert!(name(MpcParams::default().with_max_iter(0).unwrap_err()).contains("`max_iter`"));
    let one = |v: f64| DMatrix::from_row_slice(1, 1, &[v]);
    assert!(name(
        MpcParams::default()
            .with_linear(&one(1.0), &one(1.0))
            .unwrap_err()
    )
    .contains("`A`"));
    assert!(name(
        MpcParams::default()
            .with_linear(&one(-1.2), &one(1.0))
            .unwrap_err()
    )
    .contains("`A`"));
    let rot = DMatrix::from_row_slice(2, 2, &[0.0, -1.0, 1.0, 0.0]); // |eig| = 1
    assert!(name(
        MpcParams::default()
            .with_linear(&rot, &DMatrix::identity(2, 2))
            .unwrap_err()
    )
    .contains("`A`"));
    assert!(name(
        MpcParams::default()
            .with_linear(&one(0.5), &one(0.0))
            .unwrap_err()
    )
    .contains("`B`"));
    assert!(name(
        MpcParams::default()
            .with_linear(&one(0.5), &DMatrix::identity(2, 2))
            .unwrap_err()
    )
    .contains("`B`"));
    // user A of the wrong size for the path, and offset bounds with user dynamics
    let p2 = MpcParams::default()
        .with_linear(
            &(DMatrix::<f64>::identity(2, 2) * 0.5),
            &DMatrix::identity(2, 2),
        )
        .unwrap();
    assert!(name(plan(&nom, &[], &rw, &p2, &crate::error::never).unwrap_err()).contains("`A`"));
    let p1 = MpcParams::default()
        .with_linear(&one(0.5), &one(0.5))
        .unwrap()
        .with_d_bounds(Some((vec![-0.01], vec![0.01])))
        .unwrap();
    assert!(
        name(plan(&nom, &[], &rw, &p1, &crate::error::never).unwrap_err()).contains("`d_bounds`")
    );
    assert!(name(
        MpcParams::default()
            .with_d_bounds(Some((vec![0.01], vec![0.02])))
            .unwrap_err()
    )
    .contains("`d_bounds`"));
    // repeated points: the tangent is undefined
    let mut rep = straight(20, 0.2);
    for k in 0..2 {
        rep[(1, k)] = rep[(0, k)];
    }
    assert!(
        name(plan(&rep, &[], &rw, &p, &crate::error::never).unwrap_err()).contains("`nominal`")
    );
    // dimension mismatch of nominal and reward
    let nom3 = DMatrix::zeros(20, 3);
    assert!(
        name(plan(&nom3, &[], &rw, &p, &crate::error::never).unwrap_err()).contains("`nominal`")
    );
    let mut nan = straight(20, 0.2);
    nan[(3, 1)] = f64::INFINITY;
    assert!(
        name(plan(&nan, &[], &rw, &p, &crate::error::never).unwrap_err()).contains("`nominal`")
    );
}

/// Largest error of dx/dtheta (implicit differentiation) against central differences of the
/// closed-loop path, relative to the largest derivative of each component.
fn path_derivative_error(
    nom: &DMatrix<f64>,
    obs: &[Obstacle],
    rw: &Reward,
    params: &MpcParams,
) -> (f64, Plan) {
    let (p, sens) = Planner::new(nom, obs, rw, params)
        .unwrap()
        .run_with_sensitivity()
        .unwrap();
    let theta = rw.theta();
    let classes = rw.classes().to_vec();
    let dim = nom.ncols();
    let h = 1e-5;
    let mut max_rel = 0.0f64;
    for k in 0..theta.len() {
        let path_at = |delta: f64| {
            let mut th = theta.clone();
            th[k] += delta;
            let r = Reward::from_theta(&th, &classes, dim).unwrap();
            plan(nom, obs, &r, params, &crate::error::never)
                .unwrap()
                .path
        };
        let fd = (path_at(h) - path_at(-h)) / (2.0 * h);
        let col_scale = fd.amax();
        assert!(col_scale > 1e-6, "component {k} has no effect");
        for t in 0..nom.nrows() {
            let d = sens.at(t);
            for i in 0..dim {
                max_rel = max_rel.max((d[(i, k)] - fd[(t, i)]).abs() / col_scale);
            }
        }
    }
    (max_rel, p)
}

#[test]
fn path_derivatives_match_central_differences() {
    let nom = curved(100);
    let rw = Reward::new(
        vec![200.0, 150.0],
        vec![
            ("marker".into(), vec![475.8, 8576.3]),
            ("cup".into(), vec![2000.0, 3000.0]),
        ],
    )
    .unwrap();
    let obs = [
        marker(0.06, 0.014),
        Obstacle::new(vec![0.13, -0.012], "cup"),
    ];
    let tight = MpcParams::default().with_tol(1e-12).unwrap();
    // walls active
    let walls = tight
        .clone()
        .with_d_bounds(Some((vec![-0.006], vec![0.05])))
        .unwrap();
    let (err, p) = path_derivative_error(&nom, &obs, &rw, &walls);
    assert!(
        p.offsets.min() <= -0.006 + 1e-12,
        "the wall should be active"
    );
    assert!(err < 1e-5, "walls: max relative error {err}");
    // unbounded
    let (err, _) = path_derivative_error(&nom, &obs, &rw, &tight);
    assert!(err < 1e-5, "unbounded: max relative error {err}");
    // 3-D, unbounded, around a helix
    let t_len = 120;
    let helix = DMatrix::from_fn(t_len, 3, |t, k| {
        let s = 2.0 * t as f64 / (t_len - 1) as f64;
        match k {
            0 => 0.06 * s.cos(),
            1 => 0.06 * s.sin(),
            _ => 0.03 * s,
        }
    });
    let rw3 = Reward::new(
        vec![200.0, 150.0, 250.0],
        vec![("cup".into(), vec![3000.0, 2000.0, 4000.0])],
    )
    .unwrap();
    let o: Vec<f64> = (0..3)
        .map(|k| helix[(50, k)] * if k < 2 { 0.92 } else { 1.0 })
        .collect();
    let (err, p) = path_derivative_error(&helix, &[Obstacle::new(o, "cup")], &rw3, &tight);
    assert!(p.offsets.amax() > 0.003);
    assert!(err < 1e-5, "3-D: max relative error {err}");
}

/// An obstacle exactly on a straight path: the gradient is zero by symmetry, the planner leaves
/// the saddle along the negative-curvature direction, to the + side (the documented tie-break).
/// Slightly off the path, the side is the free one, and it is stable under tiny perturbations.
#[test]
fn obstacle_on_the_path_picks_a_side_deterministically() {
    let nom = straight(300, 0.4);
    let rw = reward_scaled(1.0);
    let params = MpcParams::default();
    let on = plan(
        &nom,
        &[marker(0.2, 0.0)],
        &rw,
        &params,
        &crate::error::never,
    )
    .unwrap();
    assert!(on.offsets.max() > 0.015 && on.offsets.min() > -1e-12);
    assert!(on.converged.iter().all(|&c| c));
    for eps in [1e-6, 1e-4] {
        let up = plan(
            &nom,
            &[marker(0.2, eps)],
            &rw,
            &params,
            &crate::error::never,
        )
        .unwrap();
        let down = plan(
            &nom,
            &[marker(0.2, -eps)],
            &rw,
            &params,
            &crate::error::never,
        )
        .unwrap();
        assert!(
            up.offsets.max() < 1e-12 && up.offsets.min() < -0.015,
            "eps {eps}"
        );
        assert!((&up.offsets + &down.offsets).amax() < 1e-9);
        // a tiny change of the reward keeps the side
        let rw2 = Reward::new(
            vec![200.0 * (1.0 + 1e-6), 200.0],
            vec![("marker".into(), vec![475.8, 8576.3])],
        )
        .unwrap();
        let up2 = plan(
            &nom,
            &[marker(0.2, eps)],
            &rw2,
            &params,
            &crate::error::never,
        )
        .unwrap();
        assert!((&up2.offsets - &up.offsets).amax() < 1e-6);
    }
}

/// Regression: with a tolerance below the cost's rounding, the Newton step's "flat" branch
/// copied a full-length scratch buffer into a shortened horizon near the end of the path
/// (`copy_from_slice` length mismatch, a panic). 2-D (the reported case) and 3-D.
#[test]
fn a_tiny_tolerance_near_the_end_of_the_path_plans_without_panicking() {
    let t_len = 25;
    let nom = DMatrix::from_fn(t_len, 2, |t, k| {
        let s = t as f64 / (t_len - 1) as f64;
        if k == 0 {
            0.26 * s
        } else {
            0.006 * (std::f64::consts::PI * s).sin()
        }
    });
    let o = [nom[(12, 0)], nom[(12, 1)] + 0.003];
    let params = MpcParams::default()
        .with_horizon(10)
        .unwrap()
        .with_tol(1e-16)
        .unwrap();
    for solver in [StepSolver::ProjectedNewton, StepSolver::Lbfgs] {
        let p = plan(
            &nom,
            &[marker(o[0], o[1])],
            &reward_scaled(1.0),
            &params.clone().with_solver(solver),
            &crate::error::never,
        )
        .unwrap();
        assert_eq!(p.path.nrows(), t_len);
        assert!(p.path.iter().all(|v| v.is_finite()));
    }
    // 3-D: a path along x with a small bump in y and z, the obstacle next to it.
    let nom3 = DMatrix::from_fn(t_len, 3, |t, k| {
        let s = t as f64 / (t_len - 1) as f64;
        match k {
            0 => 0.26 * s,
            1 => 0.006 * (std::f64::consts::PI * s).sin(),
            _ => 0.004 * (std::f64::consts::PI * s).sin(),
        }
    });
    let rw3 = Reward::new(
        vec![200.0, 200.0, 200.0],
        vec![("marker".into(), vec![475.8, 8576.3, 8576.3])],
    )
    .unwrap();
    for t_obs in [12, 20, 23] {
        let o3 = Obstacle::new(
            vec![nom3[(t_obs, 0)], nom3[(t_obs, 1)] + 0.003, nom3[(t_obs, 2)]],
            "marker",
        );
        let p = plan(&nom3, &[o3], &rw3, &params, &crate::error::never).unwrap();
        assert!(p.path.iter().all(|v| v.is_finite()));
    }
}

/// The obstacle term `exp(-(x - O)^T R_inv (x - O))` of one obstacle at `x`.
fn term_at(rw: &Reward, x: &[f64], o: &Obstacle) -> f64 {
    let r = rw.r_inv(rw.class_index(&o.class).unwrap());
    (0..x.len())
        .map(|i| -r[i] * (x[i] - o.position[i]).powi(2))
        .sum::<f64>()
        .exp()
}

/// The largest coordinate range of a path.
fn extent(path: &DMatrix<f64>) -> f64 {
    (0..path.ncols())
        .map(|i| path.column(i).max() - path.column(i).min())
        .fold(0.0, f64::max)
}

/// The goal is reached around obstacles near it, inside their response too (term at the goal
/// above 1/2): 2-D without and with walls, 3-D, and a command bound. The end is within 1e-4 of the
/// extent of the nominal's end (the target is 1e-3; the module doc's bound is about 1e-5 here) and
/// it is the last step's stationary point, `2 w_{T-1} d_{T-1} = N^T grad_x R(x_{T-1})`, with the
/// public reward's gradient (not the planner's), to 1e-9; the obstacle did move the path near the
/// end (more than 3 mm in the terminal span), so the end is the terminal term's work.
#[test]
fn plans_end_at_the_goal_around_obstacles_near_it() {
    let rw2 = reward_scaled(1.0);
    let rw3 = Reward::new(
        vec![200.0, 150.0, 250.0],
        vec![("marker".into(), vec![500.0, 700.0, 600.0])],
    )
    .unwrap();
    let nom2 = curved(120);
    let t3 = 120;
    let nom3 = DMatrix::from_fn(t3, 3, |t, k| {
        let s = 2.0 * t as f64 / (t3 - 1) as f64;
        match k {
            0 => 0.1 * s,
            1 => 0.04 * s.sin(),
            _ => 0.03 * s,
        }
    });
    let end2 = [nom2[(119, 0)], nom2[(119, 1)]];
    let end3: Vec<f64> = (0..3).map(|k| nom3[(t3 - 1, k)]).collect();
    let tight = MpcParams::default().with_tol(1e-12).unwrap();
    // (name, nominal, reward, obstacle, settings, goal inside the obstacle's response)
    type Case = (
        &'static str,
        DMatrix<f64>,
        Reward,
        Obstacle,
        MpcParams,
        bool,
    );
    let cases: Vec<Case> = vec![
        (
            "2-D, 4 mm before the goal",
            nom2.clone(),
            rw2.clone(),
            marker(end2[0] - 0.004, end2[1] + 0.002),
            tight.clone(),
            true,
        ),
        (
            "2-D, 5 cm before the goal",
            nom2.clone(),
            rw2.clone(),
            marker(end2[0] - 0.05, end2[1] - 0.006),
            tight.clone(),
            false,
        ),
        (
            "2-D, walls",
            nom2.clone(),
            rw2.clone(),
            marker(end2[0] - 0.004, end2[1] + 0.002),
            tight
                .clone()
                .with_d_bounds(Some((vec![-0.012], vec![0.012])))
                .unwrap(),
            true,
        ),
        (
            "2-D, command bound",
            nom2.clone(),
            rw2.clone(),
            marker(end2[0] - 0.004, end2[1] + 0.002),
            tight.clone().with_u_max(Some(0.01)).unwrap(),
            true,
        ),
        (
            "3-D, 3 mm from the goal",
            nom3.clone(),
            rw3.clone(),
            Obstacle::new(
                vec![end3[0] - 0.002, end3[1] + 0.002, end3[2] - 0.001],
                "marker",
            ),
            tight.clone(),
            true,
        ),
    ];
    for (name, nom, rw, obs, params, inside) in cases {
        let t_len = nom.nrows();
        let p = nom.ncols();
        let goal: Vec<f64> = (0..p).map(|k| nom[(t_len - 1, k)]).collect();
        assert_eq!(term_at(&rw, &goal, &obs) > 0.5, inside, "{name}");
        let pl = Planner::new(&nom, std::slice::from_ref(&obs), &rw, &params).unwrap();
        let plan = pl.run(&crate::error::never).unwrap();
        assert!(plan.converged.iter().all(|&c| c), "{name}");
        let x: Vec<f64> = (0..p).map(|k| plan.path[(t_len - 1, k)]).collect();
        let miss = (0..p).map(|k| (x[k] - goal[k]).powi(2)).sum::<f64>().sqrt();
        println!(
            "{name}: miss {:.2e} of the extent, term at the goal {:.3}",
            miss / extent(&nom),
            term_at(&rw, &goal, &obs)
        );
        // the bounds are active where given
        if name.ends_with("walls") {
            assert!(plan.offsets.amax() >= 0.012 - 1e-9, "{name}");
        }
        if name.ends_with("bound") {
            assert!(plan.commands.amax() >= 0.01 - 1e-9, "{name}");
        }
        assert!(miss < 1e-4 * extent(&nom), "{name}: miss {miss}");
        let span = (0.8 * (t_len - 1) as f64).ceil() as usize;
        let moved = (span..t_len)
            .map(|t| {
                (0..p - 1)
                    .map(|l| plan.offsets[(t, l)].abs())
                    .fold(0.0, f64::max)
            })
            .fold(0.0, f64::max);
        assert!(
            moved > 3e-3,
            "{name}: the obstacle moved the path by {moved} only"
        );
        // stationarity of the last step: the public reward's gradient along the normal
        let grad = rw.gradient(&x, &goal, std::slice::from_ref(&obs)).unwrap();
        let w = pl.terminal_weight(t_len - 1);
        for l in 0..p - 1 {
            let n = pl.frame().normal(t_len - 1, l);
            let pull: f64 = (0..p).map(|i| n[i] * grad[i]).sum();
            let d = plan.offsets[(t_len - 1, l)];
            assert!(
                (2.0 * w * d - pull).abs() <= 1e-9 * (1.0 + pull.abs()),
                "{name}: 2 w d = {} vs N^T grad R = {pull}",
                2.0 * w * d
            );
        }
    }
}

/// `dx/dtheta` with the terminal term in the steps whose horizon reaches the end: an obstacle
/// near the goal (inside its response, 2-D without and with active walls; 3-D), against central
/// differences of the closed-loop path, every sample, relative error below 1e-5.
#[test]
fn path_derivatives_match_central_differences_near_the_goal() {
    let nom = curved(100);
    let end = [nom[(99, 0)], nom[(99, 1)]];
    let rw = Reward::new(
        vec![200.0, 150.0],
        vec![("marker".into(), vec![475.8, 8576.3])],
    )
    .unwrap();
    let obs = [marker(end[0] - 0.01, end[1] + 0.003)];
    assert!(term_at(&rw, &end, &obs[0]) > 0.5);
    let tight = MpcParams::default().with_tol(1e-12).unwrap();
    let (err, p) = path_derivative_error(&nom, &obs, &rw, &tight);
    assert!(p.offsets.amax() > 0.005, "deflection {}", p.offsets.amax());
    println!("unbounded: max relative error {err:.2e}");
    assert!(err < 1e-5, "unbounded: max relative error {err}");
    let walls = tight
        .clone()
        .with_d_bounds(Some((vec![-0.006], vec![0.05])))
        .unwrap();
    let (err, p) = path_derivative_error(&nom, &obs, &rw, &walls);
    assert!(
        p.offsets.min() <= -0.006 + 1e-12,
        "the wall should be active"
    );
    println!("walls: max relative error {err:.2e}");
    assert!(err < 1e-5, "walls: max relative error {err}");
    // 3-D: a rising arc, the obstacle 4 mm from its end
    let t_len = 120;
    let arc = DMatrix::from_fn(t_len, 3, |t, k| {
        let s = 2.0 * t as f64 / (t_len - 1) as f64;
        match k {
            0 => 0.1 * s,
            1 => 0.04 * s.sin(),
            _ => 0.03 * s,
        }
    });
    let rw3 = Reward::new(
        vec![200.0, 150.0, 250.0],
        vec![("cup".into(), vec![3000.0, 2000.0, 4000.0])],
    )
    .unwrap();
    let goal: Vec<f64> = (0..3).map(|k| arc[(t_len - 1, k)]).collect();
    let o = Obstacle::new(vec![goal[0] - 0.006, goal[1] + 0.003, goal[2]], "cup");
    assert!(term_at(&rw3, &goal, &o) > 0.5);
    let (err, p) = path_derivative_error(&arc, &[o], &rw3, &tight);
    assert!(p.offsets.amax() > 0.003);
    println!("3-D: max relative error {err:.2e}");
    assert!(err < 1e-5, "3-D: max relative error {err}");
}
