//! The online planner (issue 12): the static case is `plan`, moving obstacles are avoided by
//! replanning where a plan made once is not, bad input is refused naming the argument.

#![allow(clippy::needless_range_loop)]

use lfd_core::mpc::{plan, MpcParams};
use lfd_core::online::OnlinePlanner;
use lfd_core::reward::{Obstacle, Reward};
use lfd_core::LfdError;
use nalgebra::DMatrix;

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

/// A helix-like 3-D path.
fn curved3(t_len: usize) -> DMatrix<f64> {
    DMatrix::from_fn(t_len, 3, |t, k| {
        let s = t as f64 / (t_len - 1) as f64;
        match k {
            0 => 0.2 * s,
            1 => 0.02 * (3.0 * s).sin(),
            _ => 0.01 * (2.0 * s).cos(),
        }
    })
}

fn marker(p: usize) -> Reward {
    let (q, r) = if p == 2 {
        (vec![200.0, 200.0], vec![475.8, 8576.3])
    } else {
        (vec![200.0; 3], vec![475.8, 8576.3, 8576.3])
    };
    Reward::new(q, vec![("marker".into(), r.clone()), ("box".into(), r)]).unwrap()
}

fn flat(obs: &[Obstacle]) -> Vec<f64> {
    obs.iter().flat_map(|o| o.position.clone()).collect()
}

/// Ticks through the whole path with the obstacles standing still: `plan`'s path within 1e-9
/// (in fact bit for bit: the same operations in the same order), for 2-D and 3-D paths, the
/// lag and user dynamics, walls and command bounds, and obstacle classes.
#[test]
fn static_obstacles_give_the_plan() {
    let cases: Vec<(DMatrix<f64>, Vec<Obstacle>, MpcParams)> = vec![
        (
            curved(120),
            vec![
                Obstacle::new(vec![0.06, 0.012], "marker"),
                Obstacle::new(vec![0.13, -0.004], "box"),
            ],
            MpcParams::default(),
        ),
        (
            curved(80),
            vec![Obstacle::new(vec![0.1, 0.006], "marker")],
            MpcParams::default()
                .with_horizon(25)
                .unwrap()
                .with_d_bounds(Some((vec![-0.004], vec![0.02])))
                .unwrap()
                .with_u_max(Some(0.01))
                .unwrap(),
        ),
        (
            curved(60),
            vec![Obstacle::new(vec![0.1, 0.004], "marker")],
            MpcParams::default()
                .with_linear(
                    &DMatrix::from_row_slice(1, 1, &[0.3]),
                    &DMatrix::from_row_slice(1, 1, &[0.9]),
                )
                .unwrap(),
        ),
        (
            curved3(90),
            vec![
                Obstacle::new(vec![0.07, 0.02, 0.012], "marker"),
                Obstacle::new(vec![0.14, 0.0, 0.0], "box"),
            ],
            MpcParams::default().with_horizon(15).unwrap(),
        ),
    ];
    for (nom, obs, params) in cases {
        let p = nom.ncols();
        let rw = marker(p);
        let reference = plan(&nom, &obs, &rw, &params, &lfd_core::error::never).unwrap();
        let pos = flat(&obs);
        let classes: Vec<usize> = obs
            .iter()
            .map(|o| rw.classes().iter().position(|c| *c == o.class).unwrap())
            .collect();
        let mut op = OnlinePlanner::new(&nom, &rw, &params, 4, 0.01).unwrap();
        // two runs: reset() starts afresh
        for _ in 0..2 {
            let mut path = vec![op.position()];
            let mut ticks = 0;
            while !op.done() {
                let s = op.step(&pos, Some(&classes), None, None).unwrap();
                assert!(s.advanced);
                assert_eq!(s.sample, ticks + 1);
                assert_eq!(s.converged, reference.converged[ticks]);
                assert_eq!(s.iterations, reference.iterations[ticks]);
                path.push(s.position);
                ticks += 1;
            }
            assert_eq!(ticks, nom.nrows() - 1);
            for (t, x) in path.iter().enumerate() {
                for i in 0..p {
                    let e = (x[i] - reference.path[(t, i)]).abs();
                    assert!(
                        e <= 1e-9,
                        "t {t} i {i}: {} vs {}",
                        x[i],
                        reference.path[(t, i)]
                    );
                }
            }
            // once done, a tick holds at the goal
            let s = op.step(&pos, Some(&classes), None, None).unwrap();
            assert!(!s.advanced);
            assert_eq!(s.sample, nom.nrows() - 1);
            op.reset();
            assert_eq!(op.sample(), 0);
        }
    }
}

/// Zero velocities predict obstacles that stand still: the same path as no velocities, bit for
/// bit; an actor on its command (`actual` = the last command) never slows the phase.
#[test]
fn zero_velocity_and_an_actor_on_command_change_nothing() {
    let nom = curved(100);
    let rw = marker(2);
    let params = MpcParams::default();
    let pos = [0.08, 0.013, 0.12, 0.0];
    let zero = [0.0; 4];
    let mut a = OnlinePlanner::new(&nom, &rw, &params, 2, 0.01).unwrap();
    let mut b = a.clone();
    while !a.done() {
        let cmd = b.position();
        let sa = a.step(&pos, None, None, None).unwrap();
        let sb = b.step(&pos, None, Some(&zero), Some(&cmd[..2])).unwrap();
        assert_eq!(sa, sb);
    }
    assert!(b.done());
}

/// A marker on a conveyor crosses the path where the actor passes. Planned once around its
/// position at t = 0 (far off the path) the path runs through it; replanned every tick with its
/// position and velocity the actor keeps at least the clearance it learnt to keep from a marker
/// standing at the crossing point (80 % of it: the marker moves while the actor dodges).
#[test]
fn replanning_keeps_clearance_around_a_moving_marker() {
    let t_len = 201;
    let duration = 2.0;
    let dt = duration / (t_len - 1) as f64;
    let nom = DMatrix::from_fn(t_len, 2, |t, k| {
        if k == 0 {
            0.2 * t as f64 / (t_len - 1) as f64
        } else {
            0.0
        }
    });
    let rw = marker(2);
    let params = MpcParams::default().with_horizon(20).unwrap();
    // the conveyor: from 6 cm below the path at x = 10 cm, upwards at 6 cm/s, on the path at
    // t = 1 s when the actor is there
    let o0 = [0.1, -0.06];
    let v = [0.0, 0.06];
    let at = |time: f64| [o0[0] + v[0] * time, o0[1] + v[1] * time];
    let dist = |x: &[f64], o: &[f64; 2]| ((x[0] - o[0]).powi(2) + (x[1] - o[1]).powi(2)).sqrt();

    // the learnt clearance: the static plan around a marker at the crossing point (1 mm off
    // the path, to break the symmetry)
    let crossing = [0.1, 0.001];
    let st = plan(
        &nom,
        &[Obstacle::new(crossing.to_vec(), "marker")],
        &rw,
        &params,
        &lfd_core::error::never,
    )
    .unwrap();
    let learnt = (0..t_len)
        .map(|t| dist(&[st.path[(t, 0)], st.path[(t, 1)]], &crossing))
        .fold(f64::INFINITY, f64::min);
    assert!(learnt > 0.005, "learnt clearance {learnt}");

    // plan once around the marker at t = 0
    let once = plan(
        &nom,
        &[Obstacle::new(o0.to_vec(), "marker")],
        &rw,
        &params,
        &lfd_core::error::never,
    )
    .unwrap();
    let once_clear = (0..t_len)
        .map(|t| dist(&[once.path[(t, 0)], once.path[(t, 1)]], &at(t as f64 * dt)))
        .fold(f64::INFINITY, f64::min);

    // replan every tick
    let mut op = OnlinePlanner::new(&nom, &rw, &params, 1, dt).unwrap();
    let mut online_clear = f64::INFINITY;
    let mut tick = 0;
    while !op.done() {
        let o = at(tick as f64 * dt);
        let s = op.step(&o, None, Some(&v), None).unwrap();
        tick += 1;
        online_clear = online_clear.min(dist(&s.position[..2], &at(tick as f64 * dt)));
    }
    println!("learnt {learnt:.4} once {once_clear:.4} online {online_clear:.4}");
    assert!(
        once_clear < 0.2 * learnt,
        "plan-once clearance {once_clear}"
    );
    assert!(
        online_clear >= 0.8 * learnt,
        "online {online_clear} vs learnt {learnt}"
    );
}

/// Phase stopping: an actor held back (measured position stuck at the start) slows the phase
/// by `1 / (1 + alpha_err |e|^2)`, and with gain 0 the phase runs on.
#[test]
fn phase_stops_when_the_actor_falls_behind() {
    let nom = curved(50);
    let rw = marker(2);
    let params = MpcParams::default();
    let start = [nom[(0, 0)], nom[(0, 1)]];
    let mut op = OnlinePlanner::new(&nom, &rw, &params, 0, 0.01).unwrap();
    let mut advanced = 0;
    for _ in 0..20 {
        let x = op.position();
        let e2 = (start[0] - x[0]).powi(2) + (start[1] - x[1]).powi(2);
        let before = op.phase();
        let s = op.step(&[], None, None, Some(&start)).unwrap();
        let expect = before + 1.0 / (1.0 + 1e4 * e2);
        assert!((op.phase() - expect).abs() <= 1e-12);
        advanced += s.advanced as usize;
    }
    assert!(advanced < 20 && advanced > 0, "advanced {advanced}");
    let mut free = OnlinePlanner::new(&nom, &rw, &params, 0, 0.01)
        .unwrap()
        .with_phase_gain(0.0)
        .unwrap();
    for t in 1..=20 {
        let s = free.step(&[], None, None, Some(&start)).unwrap();
        assert!(s.advanced);
        assert_eq!(s.sample, t);
    }
}

fn name_of(e: LfdError) -> String {
    match e {
        LfdError::InvalidParameter { name, .. } => name,
        LfdError::Shape { name, .. } => name,
        LfdError::NonFinite { name, .. } => name,
        e => panic!("unexpected error {e:?}"),
    }
}

/// Bad input is refused naming the argument, and leaves the state as it was.
#[test]
fn bad_input_names_the_argument() {
    let nom = curved(40);
    let rw = marker(2);
    let params = MpcParams::default();
    assert_eq!(
        name_of(OnlinePlanner::new(&nom, &rw, &params, 2, 0.0).unwrap_err()),
        "dt"
    );
    assert_eq!(
        name_of(OnlinePlanner::new(&nom, &rw, &params, 10_000, 0.01).unwrap_err()),
        "max_obstacles"
    );
    let mut op = OnlinePlanner::new(&nom, &rw, &params, 2, 0.01).unwrap();
    let good = [0.1, 0.01];
    let cases: Vec<(&str, LfdError)> = vec![
        (
            "obstacles",
            op.step(&[0.1, 0.01, 0.2], None, None, None).unwrap_err(),
        ),
        (
            "obstacles",
            op.step(&[0.1, 0.0, 0.1, 0.0, 0.1, 0.0], None, None, None)
                .unwrap_err(),
        ),
        (
            "obstacles",
            op.step(&[f64::NAN, 0.0], None, None, None).unwrap_err(),
        ),
        (
            "classes",
            op.step(&good, Some(&[2]), None, None).unwrap_err(),
        ),
        (
            "classes",
            op.step(&good, Some(&[0, 0]), None, None).unwrap_err(),
        ),
        (
            "velocities",
            op.step(&good, None, Some(&[0.0]), None).unwrap_err(),
        ),
        (
            "velocities",
            op.step(&good, None, Some(&[0.0, f64::INFINITY]), None)
                .unwrap_err(),
        ),
        (
            "actual",
            op.step(&good, None, None, Some(&[0.0])).unwrap_err(),
        ),
        (
            "actual",
            op.step(&good, None, None, Some(&[0.0, f64::NAN]))
                .unwrap_err(),
        ),
    ];
    for (want, e) in cases {
        assert_eq!(name_of(e), want);
    }
    assert_eq!(op.sample(), 0);
    assert_eq!(op.phase(), 0.0);
    assert!(op.step(&good, None, None, None).unwrap().advanced);
}

/// A predicted trajectory that is the constant-velocity prediction gives the same ticks as the
/// velocities (within 1e-12: the same positions, computed in the same order), a one-step
/// trajectory of the positions now is the obstacles standing still, and a trajectory that
/// knows the marker turns back is avoided differently from the straight-line guess.
#[test]
fn predicted_trajectory_is_the_prediction() {
    let t_len = 201;
    let dt = 0.01;
    let nom = curved(t_len);
    let rw = marker(2);
    let params = MpcParams::default().with_horizon(15).unwrap();
    let o0 = [0.1, -0.05, 0.15, 0.04];
    let v = [0.0, 0.05, 0.02, -0.03];
    let h = 15;
    let mut by_vel = OnlinePlanner::new(&nom, &rw, &params, 2, dt).unwrap();
    let mut by_traj = by_vel.clone();
    let mut still = by_vel.clone();
    let mut still_traj = by_vel.clone();
    let mut turned = by_vel.clone();
    let mut traj = vec![0.0; h * 4];
    let mut turn = vec![0.0; h * 4];
    let mut tick = 0;
    let mut differs = 0.0_f64;
    while !by_vel.done() {
        let time = tick as f64 * dt;
        let pos: Vec<f64> = (0..4).map(|i| o0[i] + v[i] * time).collect();
        for k in 1..=h {
            for i in 0..4 {
                traj[(k - 1) * 4 + i] = pos[i] + k as f64 * (dt * v[i]);
                // the first marker turns back after 5 samples
                let kk = if i < 2 && k > 5 { 10 - k.min(10) } else { k };
                turn[(k - 1) * 4 + i] = pos[i] + kk as f64 * (dt * v[i]);
            }
        }
        let a = by_vel.step(&pos, None, Some(&v), None).unwrap();
        let b = by_traj
            .step_with_trajectory(&pos, None, &traj, None)
            .unwrap();
        for i in 0..2 {
            assert!(
                (a.position[i] - b.position[i]).abs() <= 1e-12,
                "tick {tick}"
            );
        }
        let c = still.step(&pos, None, None, None).unwrap();
        let d = still_traj
            .step_with_trajectory(&pos, None, &pos, None)
            .unwrap();
        assert_eq!(c, d);
        let e = turned
            .step_with_trajectory(&pos, None, &turn, None)
            .unwrap();
        differs = differs.max((e.position[1] - b.position[1]).abs());
        tick += 1;
    }
    assert!(
        differs > 1e-6,
        "the turning prediction changed nothing: {differs}"
    );
    // bad trajectories name the argument and change nothing
    let mut op = OnlinePlanner::new(&nom, &rw, &params, 2, dt).unwrap();
    let good = [0.1, 0.01];
    for bad in [&[][..], &[0.1][..], &[0.1, f64::NAN][..]] {
        let e = op.step_with_trajectory(&good, None, bad, None).unwrap_err();
        assert_eq!(name_of(e), "trajectory");
    }
    assert_eq!(op.sample(), 0);
    assert!(
        op.step_with_trajectory(&good, None, &[0.1, 0.01, 0.1, 0.02], None)
            .unwrap()
            .advanced
    );
}

/// The last ticks end at the goal: a marker that moves onto the goal while the actor arrives
/// (2-D, velocities; 3-D, a predicted trajectory), and one standing next to the goal (inside its
/// response) with phase stopping holding the actor back on the way. The last commanded position
/// is within 1e-4 of the extent of the nominal's end (the target is 1e-3), and the marker did
/// move the actor in the last fifth of the path (by more than 2 mm).
#[test]
fn the_last_ticks_end_at_the_goal() {
    let dt = 0.01;
    for p in [2usize, 3] {
        let t_len = 150;
        let nom = if p == 2 {
            curved(t_len)
        } else {
            curved3(t_len)
        };
        let rw = marker(p);
        let params = MpcParams::default();
        let goal: Vec<f64> = (0..p).map(|k| nom[(t_len - 1, k)]).collect();
        let extent = (0..p)
            .map(|k| nom.column(k).max() - nom.column(k).min())
            .fold(0.0, f64::max);
        // the marker reaches 3 mm beside the goal at the last sample, from 3 cm beside it
        let side: Vec<f64> = (0..p).map(|k| if k == 1 { 1.0 } else { 0.0 }).collect();
        let at = |time: f64| -> Vec<f64> {
            let left = ((t_len - 1) as f64 * dt - time).max(0.0);
            let off = 0.003 + 0.03 * left / ((t_len - 1) as f64 * dt);
            (0..p).map(|k| goal[k] + off * side[k]).collect()
        };
        let v: Vec<f64> = (0..p)
            .map(|k| -0.03 * side[k] / ((t_len - 1) as f64 * dt))
            .collect();
        let mut op = OnlinePlanner::new(&nom, &rw, &params, 1, dt).unwrap();
        let mut moved = 0.0f64;
        let mut tick = 0;
        let mut last = [0.0; 3];
        while !op.done() {
            let now = at(tick as f64 * dt);
            let s = if p == 2 {
                op.step(&now, None, Some(&v), None).unwrap()
            } else {
                let traj: Vec<f64> = (1..=10).flat_map(|k| at((tick + k) as f64 * dt)).collect();
                op.step_with_trajectory(&now, None, &traj, None).unwrap()
            };
            if s.sample * 5 >= 4 * (t_len - 1) {
                moved = moved.max(s.offset[..p - 1].iter().fold(0.0, |m, d| m.max(d.abs())));
            }
            last = s.position;
            tick += 1;
        }
        let miss = (0..p)
            .map(|k| (last[k] - goal[k]).powi(2))
            .sum::<f64>()
            .sqrt();
        assert!(miss < 1e-4 * extent, "{p}-D moving: miss {miss}");
        assert!(
            moved > 2e-3,
            "{p}-D moving: the marker moved the actor by {moved}"
        );

        // standing next to the goal, the actor held back for a while half way
        let o = at(f64::INFINITY);
        let mut op = OnlinePlanner::new(&nom, &rw, &params, 1, dt).unwrap();
        let mut ticks = 0;
        while !op.done() {
            let cmd = op.position();
            let actual: Vec<f64> = if (70..75).contains(&op.sample()) {
                (0..p).map(|k| cmd[k] - 0.005 * side[k]).collect()
            } else {
                cmd[..p].to_vec()
            };
            op.step(&o, None, None, Some(&actual)).unwrap();
            ticks += 1;
        }
        assert!(ticks > t_len - 1, "phase stopping held the actor back");
        let x = op.position();
        let miss = (0..p).map(|k| (x[k] - goal[k]).powi(2)).sum::<f64>().sqrt();
        assert!(miss < 1e-4 * extent, "{p}-D standing: miss {miss}");
        // and it is plan's end
        let want = plan(
            &nom,
            &[Obstacle::new(o.clone(), "marker")],
            &rw,
            &params,
            &lfd_core::error::never,
        )
        .unwrap();
        for k in 0..p {
            assert!((x[k] - want.path[(t_len - 1, k)]).abs() <= 1e-12);
        }
    }
}
