//! Inverse optimal control (issue 5): exact gradient, determinism, recovery, bad input, callback.

mod common;

use lfd_core::ioc::{evaluate, fit, Demo, GradientMode, IocParams, Termination};
use lfd_core::reward::Obstacle;
use lfd_core::LfdError;
use nalgebra::DMatrix;

fn rel_err(a: &[f64], b: &[f64]) -> f64 {
    let scale = b.iter().fold(0.0f64, |m, v| m.max(v.abs()));
    a.iter()
        .zip(b)
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

#[test]
fn exact_gradient_equals_central_differences_on_both_scenarios() {
    let cases = [
        (
            common::corridor(5, 11),
            common::corridor_truth(),
            common::corridor_mpc(),
        ),
        (
            common::sweep(5, 12),
            common::sweep_truth(),
            Default::default(),
        ),
    ];
    for ((nom, demos), truth, mpc) in cases {
        let params = IocParams::new(truth.classes().to_vec())
            .unwrap()
            .with_mpc(mpc);
        let fd = params.clone().with_gradient(GradientMode::FiniteDifference);
        let shifts = [0.25, -0.2, 0.3, -0.25, 0.2, -0.3];
        let theta: Vec<f64> = truth
            .theta()
            .iter()
            .zip(shifts.iter().cycle())
            .map(|(t, s)| t + s)
            .collect();
        let a = evaluate(&theta, &demos, std::slice::from_ref(&nom), &params).unwrap();
        let b = evaluate(&theta, &demos, std::slice::from_ref(&nom), &fd).unwrap();
        assert_eq!(a.loss, b.loss);
        let err = rel_err(&a.gradient, &b.gradient);
        assert!(
            err < 1e-4,
            "relative error {err}: {:?} vs {:?}",
            a.gradient,
            b.gradient
        );
    }
}

/// The loss gradient where every plan's last steps carry the terminal term and the obstacles
/// sit near the goal (their terms at the goal 0.25 to 0.92): exact (implicit differentiation)
/// against central differences, relative error below 1e-4 (the bound), with the
/// corridor's walls and without.
#[test]
fn exact_gradient_equals_central_differences_with_obstacles_near_the_goal() {
    let nom = common::curved(150);
    let truth = common::corridor_truth();
    let goal = [nom[(149, 0)], nom[(149, 1)]];
    let r = truth.r_inv(0);
    let layouts = [
        (-0.004, 0.003),
        (-0.012, -0.004),
        (-0.03, 0.006),
        (-0.05, -0.005),
    ];
    let mut terms = Vec::new();
    for mpc in [common::corridor_mpc(), Default::default()] {
        let demos: Vec<Demo> = layouts
            .iter()
            .map(|&(dx, dy)| {
                let obs = vec![Obstacle::new(vec![goal[0] + dx, goal[1] + dy], "marker")];
                terms.push((-(r[0] * dx * dx + r[1] * dy * dy)).exp());
                let p =
                    lfd_core::mpc::plan(&nom, &obs, &truth, &mpc, &lfd_core::error::never).unwrap();
                Demo::new(p.path, obs)
            })
            .collect();
        let params = IocParams::new(truth.classes().to_vec())
            .unwrap()
            .with_mpc(mpc);
        let fd = params.clone().with_gradient(GradientMode::FiniteDifference);
        let theta: Vec<f64> = truth
            .theta()
            .iter()
            .zip([0.25, -0.2, 0.3, -0.25])
            .map(|(t, s)| t + s)
            .collect();
        let a = evaluate(&theta, &demos, std::slice::from_ref(&nom), &params).unwrap();
        let b = evaluate(&theta, &demos, std::slice::from_ref(&nom), &fd).unwrap();
        assert_eq!(a.loss, b.loss);
        let err = rel_err(&a.gradient, &b.gradient);
        println!("relative error {err:.2e}");
        assert!(
            err < 1e-4,
            "relative error {err}: {:?} vs {:?}",
            a.gradient,
            b.gradient
        );
    }
    let (lo, hi) = terms
        .iter()
        .fold((1.0f64, 0.0f64), |(l, h), &v| (l.min(v), h.max(v)));
    assert!(lo < 0.5 && hi > 0.5, "terms at the goal {lo}..{hi}");
}

#[test]
fn evaluations_and_fits_do_not_depend_on_the_thread_count() {
    let (nom, demos) = common::corridor(6, 13);
    let truth = common::corridor_truth();
    let init: Vec<f64> = truth
        .theta()
        .iter()
        .zip([1.0, -1.0, 1.0, -1.0])
        .map(|(t, s)| t + s * 3f64.ln())
        .collect();
    let base = IocParams::new(vec!["marker".into()])
        .unwrap()
        .with_mpc(common::corridor_mpc())
        .with_init(Some(init))
        .unwrap()
        .with_max_iter(12)
        .unwrap();
    let one = base.clone().with_n_threads(Some(1)).unwrap();
    let two = base.clone().with_n_threads(Some(2)).unwrap();
    let e1 = evaluate(&truth.theta(), &demos, std::slice::from_ref(&nom), &one).unwrap();
    let e2 = evaluate(&truth.theta(), &demos, std::slice::from_ref(&nom), &two).unwrap();
    assert_eq!(e1, e2);
    let (_, r1) = fit(&demos, std::slice::from_ref(&nom), &one, None).unwrap();
    let (_, r2) = fit(&demos, std::slice::from_ref(&nom), &two, None).unwrap();
    for (a, b) in r1.theta.iter().zip(&r2.theta) {
        assert!((a - b).abs() <= 1e-9 * a.abs(), "{a} vs {b}");
    }
    assert_eq!(r1.n_forward, r2.n_forward);
}

#[test]
fn noise_free_demos_are_reproduced_from_a_start_off_by_a_factor_three() {
    let (nom, demos) = common::corridor(8, 14);
    let truth = common::corridor_truth();
    let init: Vec<f64> = truth
        .theta()
        .iter()
        .zip([1.0, 1.0, -1.0, 1.0])
        .map(|(t, s)| t + s * 3f64.ln())
        .collect();
    let params = IocParams::new(vec!["marker".into()])
        .unwrap()
        .with_mpc(common::corridor_mpc())
        .with_init(Some(init))
        .unwrap()
        .with_max_iter(200)
        .unwrap();
    // The data term's optimum: no prior.
    let (reward, report) = fit(
        &demos,
        std::slice::from_ref(&nom),
        &params.clone().with_prior_weight(0.0).unwrap(),
        None,
    )
    .unwrap();
    let n_coords: usize = demos.iter().map(|d| d.points.len()).sum();
    // mean squared residual below 1e-8 mm^2 (the issue asks for 0.01 mm^2)
    assert!(
        report.loss / (n_coords as f64) < 1e-14,
        "loss {}",
        report.loss
    );
    let true_vals: Vec<f64> = truth.theta().iter().map(|v| v.exp()).collect();
    let got: Vec<f64> = report.theta.iter().map(|v| v.exp()).collect();
    for k in 0..4 {
        if report.well_determined[k] {
            assert!(
                (got[k] / true_vals[k] - 1.0).abs() < 1e-3,
                "{}: {} vs {}",
                report.components[k],
                got[k],
                true_vals[k]
            );
        }
    }
    assert!(
        !report.well_determined[0],
        "Q_x should be flagged: {:?}",
        report.relative_sensitivity
    );
    assert!(report.well_determined[1] && report.well_determined[2] && report.well_determined[3]);
    assert!((reward.q()[1] - 200.0).abs() < 0.2);
    assert!(
        report.iterations.len() > 3 && report.termination == "converged",
        "{}",
        report.termination
    );
    assert_eq!(report.status, Termination::Converged);
    assert_eq!(report.prior_loss, 0.0);

    // With the default prior (centred on the start) the determined components move by < 1%
    // and Q_x, which these demos barely see, stays near its start.
    let (_, with_prior) = fit(&demos, std::slice::from_ref(&nom), &params, None).unwrap();
    for k in 1..4 {
        let a = with_prior.theta[k].exp();
        let b = report.theta[k].exp();
        assert!(
            (a / b - 1.0).abs() < 1e-2,
            "{}: {a} with the prior, {b} without",
            report.components[k]
        );
        assert!(
            !with_prior.prior_dominated[k],
            "{:?}",
            with_prior.prior_share
        );
    }
    // Q_x is the least determined: the prior's share of its curvature is the largest by far.
    let sh = &with_prior.prior_share;
    assert!(
        sh[0] > 100.0 * sh[1..].iter().cloned().fold(0.0, f64::max),
        "{sh:?}"
    );
    assert!(
        (with_prior.theta[0] - with_prior.prior_center[0]).abs() < 1.0,
        "Q_x {} left its start {}",
        with_prior.theta[0].exp(),
        with_prior.prior_center[0].exp()
    );
    assert!(with_prior.prior_loss > 0.0);
}

#[test]
fn a_single_demo_fit_ends_cleanly_with_finite_weights() {
    // One demo: the loss is nearly flat in several directions and long line-search steps reach
    // points where the weights overflow or a forward solve fails. Those trial points are failed
    // steps (restart from the best point), never the fit's error or its reported reason.
    for seed in [14, 15, 16] {
        let (nom, demos) = common::corridor(1, seed);
        let params = IocParams::new(vec!["marker".into()])
            .unwrap()
            .with_mpc(common::corridor_mpc());
        let (reward, report) = fit(&demos, std::slice::from_ref(&nom), &params, None).unwrap();
        for v in reward.theta() {
            assert!(
                v.exp() > 1e-6 && v.exp() < 1e9,
                "seed {seed}: {:?}",
                reward.theta()
            );
        }
        assert!(
            !report.termination.contains("NaN"),
            "seed {seed}: {}",
            report.termination
        );
    }
}

#[test]
fn a_callback_can_stop_and_abort_the_fit() {
    let (nom, demos) = common::corridor(4, 15);
    let params = IocParams::new(vec!["marker".into()])
        .unwrap()
        .with_mpc(common::corridor_mpc())
        .with_n_starts(3)
        .unwrap();
    let calls = std::sync::Arc::new(std::sync::Mutex::new(Vec::new()));
    let seen = calls.clone();
    let stop = Box::new(move |it: &lfd_core::ioc::Iteration| {
        seen.lock().unwrap().push(it.loss);
        Ok(it.iteration >= 2)
    });
    let (_, report) = fit(&demos, std::slice::from_ref(&nom), &params, Some(stop)).unwrap();
    assert_eq!(calls.lock().unwrap().len(), 2);
    assert_eq!(report.starts.len(), 1);
    assert_eq!(report.termination, "stopped by the callback");
    let abort = Box::new(|_: &lfd_core::ioc::Iteration| Err(LfdError::Interrupted));
    assert_eq!(
        fit(&demos, std::slice::from_ref(&nom), &params, Some(abort)).unwrap_err(),
        LfdError::Interrupted
    );
}

fn msg<T>(r: Result<T, LfdError>) -> String {
    r.map(|_| ()).unwrap_err().to_string()
}

#[test]
fn bad_input_is_rejected_clearly() {
    let (nom, demos) = common::corridor(3, 16);
    let noms = std::slice::from_ref(&nom);
    let params = IocParams::new(vec!["marker".into()]).unwrap();
    assert!(msg(fit(&[], noms, &params, None)).contains("`demos`"));
    let two = IocParams::new(vec!["marker".into(), "cup".into()]).unwrap();
    let m = msg(fit(&demos, noms, &two, None));
    assert!(
        m.contains("`classes`") && m.contains("cup") && m.contains("not identifiable"),
        "{m}"
    );
    let mut other = demos.clone();
    other.push(Demo::new(
        demos[0].points.clone(),
        vec![Obstacle::new(vec![0.1, 0.0], "cup")],
    ));
    assert!(msg(fit(&other, noms, &params, None)).contains("demos[3].obstacles"));
    let mut short = demos.clone();
    short.push(Demo::new(
        demos[0].points.rows(0, 100).into_owned(),
        demos[0].obstacles.clone(),
    ));
    assert!(msg(fit(&short, noms, &params, None)).contains("`demos[3]`"));
    let mut nan = demos.clone();
    nan[1].points[(7, 0)] = f64::NAN;
    assert!(msg(fit(&nan, noms, &params, None)).contains("`demos[1]`"));
    assert!(msg(fit(&demos, &[nom.clone(), nom.clone()], &params, None)).contains("`nominal`"));
    let bad_init = params.clone().with_init(Some(vec![0.0; 3])).unwrap();
    assert!(msg(fit(&demos, noms, &bad_init, None)).contains("`init`"));
    assert!(params.clone().with_init(Some(vec![f64::NAN; 4])).is_err());
    assert!(IocParams::new(vec!["a".into(), "a".into()]).is_err());
    assert!(params.clone().with_n_starts(0).is_err());
    assert!(params.clone().with_n_threads(Some(0)).is_err());
    assert!(msg(evaluate(&[0.0; 3], &demos, noms, &params)).contains("`theta`"));
    let nom3 = DMatrix::zeros(150, 4);
    assert!(msg(fit(&demos, &[nom3], &params, None)).contains("`nominal`"));
}
