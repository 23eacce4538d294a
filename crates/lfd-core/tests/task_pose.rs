//! The task model's orientation tier (full pose) from Rust: fit, reproduce, and format version 2.

mod common;

use lfd_core::io;
use lfd_core::numeric::quat;
use lfd_core::reward::Obstacle;
use lfd_core::task::{Demo, TaskModel, TaskParams};
use lfd_core::LfdError;
use nalgebra::DMatrix;

/// A turn of `angle(s) = 0.8 (3 s^2 - 2 s^3) + 0.02 sin(5 s + i)` about z, with the sign of
/// every other sample flipped (the fit makes them continuous).
fn orientations(demos: &[Demo]) -> Vec<DMatrix<f64>> {
    demos
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let t = d.points.nrows();
            DMatrix::from_fn(t, 4, |k, c| {
                let s = k as f64 / (t - 1) as f64;
                let a = 0.8 * s * s * (3.0 - 2.0 * s) + 0.02 * (5.0 * s + i as f64).sin();
                let sign = if k % 2 == 0 { 1.0 } else { -1.0 };
                sign * match c {
                    0 => (a / 2.0).cos(),
                    3 => (a / 2.0).sin(),
                    _ => 0.0,
                }
            })
        })
        .collect()
}

fn fitted() -> (Vec<Demo>, TaskModel) {
    let demos = common::wiggly_demos(3, 60);
    let q = orientations(&demos);
    let params = TaskParams::default()
        .with_n_components(3)
        .unwrap()
        .with_max_iter(3)
        .unwrap();
    let m = TaskModel::fit(&demos, Some(&q), &params, None).unwrap();
    (demos, m)
}

fn row(m: &DMatrix<f64>, i: usize) -> [f64; 4] {
    [m[(i, 0)], m[(i, 1)], m[(i, 2)], m[(i, 3)]]
}

#[test]
fn the_pose_tier_follows_the_demos_and_reaches_a_new_goal_orientation() {
    let (demos, m) = fitted();
    let pose = m.pose.as_ref().expect("a pose tier");
    let t = m.n_samples();
    assert_eq!(pose.nominal.shape(), (t, 4));
    assert_eq!(pose.nominal_cov.as_ref().unwrap().len(), t);
    // the nominal turns as the demos do: within 0.02 rad (their spread) of the mean turn
    for i in 0..t {
        let s = i as f64 / (t - 1) as f64;
        let a = 0.8 * s * s * (3.0 - 2.0 * s);
        let want = [(a / 2.0).cos(), 0.0, 0.0, (a / 2.0).sin()];
        assert!(quat::angle(&row(&pose.nominal, i), &want) < 0.03, "{i}");
    }
    // positions are fitted as without orientations
    let plain = TaskModel::fit(&demos, None, &m.params, None).unwrap();
    assert_eq!(plain.nominal, m.nominal);
    assert_eq!(plain.reward, m.reward);
    assert!(plain.pose.is_none());
    // a new goal orientation: reached within 1e-3 rad, every sample unit within 1e-12
    let goal = quat::exp(&[0.0, 0.3, 1.2]);
    let q = m
        .reproduce_orientations(None, Some(goal), &lfd_core::error::never)
        .unwrap();
    assert_eq!(q.nrows(), t);
    assert!(quat::angle(&row(&q, t - 1), &goal) < 1e-3);
    for i in 0..t {
        assert!((quat::norm(&row(&q, i)) - 1.0).abs() < 1e-12);
        if i > 0 {
            assert!(quat::dot(&row(&q, i), &row(&q, i - 1)) > 0.0, "continuous");
        }
    }
    let e = plain
        .reproduce_orientations(None, None, &lfd_core::error::never)
        .unwrap_err();
    assert!(e.to_string().contains("without orientations"), "{e}");
}

#[test]
fn bad_orientations_are_refused_before_the_fit() {
    let demos = common::wiggly_demos(2, 30);
    let params = TaskParams::default().with_max_iter(1).unwrap();
    let mut q = orientations(&demos);
    let fit = |q: &[DMatrix<f64>]| TaskModel::fit(&demos, Some(q), &params, None);
    let e = fit(&q[..1]).unwrap_err();
    assert!(e.to_string().contains("one per demo"), "{e}");
    q[1][(3, 0)] = 2.0;
    let e = fit(&q).unwrap_err();
    assert!(
        matches!(e, LfdError::InvalidParameter { ref name, .. } if name == "orientations[1]"),
        "{e}"
    );
    q[1][(3, 0)] = f64::NAN;
    assert!(fit(&q).is_err());
    let short = vec![q[0].clone(), q[0].rows(0, 10).into_owned()];
    let e = fit(&short).unwrap_err();
    assert!(e.to_string().contains("orientations[1]"), "{e}");
}

#[test]
fn version_2_round_trip_is_bit_for_bit_and_version_1_still_loads() {
    let (_, m) = fitted();
    let s = io::to_json(&m).unwrap();
    let v: serde_json::Value = serde_json::from_str(&s).unwrap();
    assert_eq!(v["version"], serde_json::json!(2));
    assert!(v["pose"]["qdmp"].is_object());
    let back = io::from_json(&s, None).unwrap();
    assert_eq!(back, m);
    assert_eq!(io::to_json(&back).unwrap(), s);
    let goal = quat::exp(&[0.1, 0.0, 1.0]);
    let never = &lfd_core::error::never;
    assert_eq!(
        back.reproduce_orientations(None, Some(goal), never)
            .unwrap(),
        m.reproduce_orientations(None, Some(goal), never).unwrap()
    );
    let obs = vec![Obstacle::new(vec![0.1, 0.01], "marker")];
    assert_eq!(
        back.reproduce(None, None, &obs, &lfd_core::error::never)
            .unwrap()
            .path,
        m.reproduce(None, None, &obs, &lfd_core::error::never)
            .unwrap()
            .path
    );

    // a version 2 file without pose, and a version 1 file (never a pose), load
    let mut no_pose = v.clone();
    no_pose.as_object_mut().unwrap().remove("pose");
    let b = io::from_json(&no_pose.to_string(), None).unwrap();
    assert!(b.pose.is_none() && b.nominal == m.nominal);
    no_pose["version"] = serde_json::json!(1);
    assert!(io::from_json(&no_pose.to_string(), None)
        .unwrap()
        .pose
        .is_none());
    // ... but a version 1 file cannot hold a pose section
    let mut v1 = v.clone();
    v1["version"] = serde_json::json!(1);
    let e = io::from_json(&v1.to_string(), None).unwrap_err();
    assert!(e.to_string().contains("version 2"), "{e}");
}

#[test]
fn corrupted_pose_sections_are_refused() {
    let (_, m) = fitted();
    let v: serde_json::Value = serde_json::from_str(&io::to_json(&m).unwrap()).unwrap();
    let refused = |edit: &dyn Fn(&mut serde_json::Value), want: &str| {
        let mut w = v.clone();
        edit(&mut w);
        let e = io::from_json(&w.to_string(), None).unwrap_err();
        assert!(matches!(e, LfdError::Format(_)), "{e}");
        assert!(e.to_string().contains(want), "{want}: {e}");
    };
    refused(
        &|w| w["pose"]["nominal"][3] = serde_json::json!([2.0, 0.0, 0.0, 0.0]),
        "unit",
    );
    refused(
        &|w| w["pose"]["nominal"][3] = serde_json::json!([1.0, 0.0, 0.0]),
        "4 values",
    );
    refused(
        &|w| {
            w["pose"]["nominal"].as_array_mut().unwrap().pop();
        },
        "x 4",
    );
    refused(
        &|w| w["pose"]["nominal_cov"][0][0][1] = serde_json::json!(5.0),
        "symmetric",
    );
    refused(
        &|w| w["pose"]["nominal_cov"] = serde_json::json!([]),
        "nominal_cov",
    );
    refused(
        &|w| w["pose"]["qdmp"]["goal"] = serde_json::json!([0.0, 0.0, 0.0, 0.0]),
        "qdmp",
    );
    refused(&|w| w["pose"]["extra"] = serde_json::json!(1), "extra");
    // without covariances (files of older lfds) it loads
    let mut w = v.clone();
    w["pose"].as_object_mut().unwrap().remove("nominal_cov");
    let b = io::from_json(&w.to_string(), None).unwrap();
    assert!(b.pose.unwrap().nominal_cov.is_none());
}

#[test]
fn a_duration_keeps_the_quaternions_and_scales_the_angular_velocities() {
    let (_, m) = fitted();
    let goal = Some(quat::exp(&[0.0, 0.2, 1.1]));
    let never = &lfd_core::error::never;
    let unit = m
        .reproduce_orientation_path(None, goal, &[], None, never)
        .unwrap();
    let d = 2.5;
    let slow = m
        .reproduce_orientation_path(None, goal, &[], Some(d), never)
        .unwrap();
    assert_eq!(slow.q, unit.q);
    assert_eq!(
        DMatrix::from_row_slice(unit.n_steps, 4, &unit.q),
        m.reproduce_orientations(None, goal, never).unwrap()
    );
    let n = slow.n_steps;
    assert_eq!(slow.t[0], 0.0);
    assert_eq!(slow.t[n - 1], d);
    for (a, b) in slow.omega.iter().zip(&unit.omega) {
        assert!((a * d - b).abs() <= 1e-15 * b.abs().max(1.0), "{a} {b}");
    }
    // the angular velocity is the rate of the quaternions (the conditioned orientations' finite
    // differences, numpy.gradient's stencil): log(q_k+1 q_k-1*) / 2h inside, to round-off, and
    // the mean of the two neighbouring steps' rates log(q_k+1 q_k*) / h within 0.5% of the
    // largest |omega|
    let q = |k: usize| {
        [
            slow.q[4 * k],
            slow.q[4 * k + 1],
            slow.q[4 * k + 2],
            slow.q[4 * k + 3],
        ]
    };
    let top = slow.omega.iter().fold(0.0f64, |a, b| a.max(b.abs()));
    assert!(top > 0.1, "{top}");
    for k in 1..n - 1 {
        let h = slow.t[k + 1] - slow.t[k];
        let central = quat::difference(&q(k + 1), &q(k - 1));
        let (a, b) = (
            quat::difference(&q(k), &q(k - 1)),
            quat::difference(&q(k + 1), &q(k)),
        );
        for i in 0..3 {
            let w = slow.omega[3 * k + i];
            assert!((central[i] / (2.0 * h) - w).abs() < 1e-12 * top, "{k} {i}");
            let mean = 0.5 * (a[i] + b[i]) / h;
            assert!((mean - w).abs() < 5e-3 * top, "{k} {i}: {mean} {w}");
        }
    }
    let e = m
        .reproduce_orientation_path(None, None, &[], Some(0.0), never)
        .unwrap_err();
    assert!(e.to_string().contains("duration"), "{e}");
}
