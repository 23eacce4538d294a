//! The task model from Rust: fit, reproduce, and the JSON model format round trip.

mod common;

use lfd_core::io;
use lfd_core::reward::Obstacle;
use lfd_core::task::{Demo, ScoreFrom, StartRule, TaskModel, TaskParams};
use lfd_core::LfdError;

fn demos() -> Vec<Demo> {
    common::wiggly_demos(4, 80)
}

fn fitted() -> TaskModel {
    let params = TaskParams::default().with_max_iter(5).unwrap();
    TaskModel::fit(&demos(), None, &params, None).unwrap()
}

#[test]
fn json_round_trip_reproduces_bit_for_bit() {
    let m = fitted();
    let obs = vec![Obstacle::new(vec![0.1, 0.012], "marker")];
    let goal = [m.goal()[0] + 0.01, m.goal()[1] - 0.01];
    let a = m
        .reproduce(None, Some(&goal), &obs, &lfd_core::error::never)
        .unwrap();
    let s = io::to_json(&m).unwrap();
    let back = io::from_json(&s, None).unwrap();
    assert_eq!(back, m);
    let b = back
        .reproduce(None, Some(&goal), &obs, &lfd_core::error::never)
        .unwrap();
    assert_eq!(a.path, b.path);
    // Writing again gives the same text.
    assert_eq!(io::to_json(&back).unwrap(), s);
}

#[test]
fn file_round_trip_and_class_check() {
    let m = fitted();
    let dir = std::env::temp_dir().join(format!("lfd-task-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("model.json");
    io::save(&m, &path).unwrap();
    assert_eq!(io::load(&path, Some(&["marker".to_string()])).unwrap(), m);
    let err = io::load(&path, Some(&["cup".to_string()])).unwrap_err();
    assert!(
        matches!(err, LfdError::Format(ref s) if s.contains("classes")),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn foreign_and_corrupted_files_are_refused() {
    let m = fitted();
    let s = io::to_json(&m).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&s).unwrap();
    assert_eq!(v["version"], serde_json::json!(io::MODEL_VERSION));
    v["version"] = serde_json::json!(3);
    let e = io::from_json(&v.to_string(), None).unwrap_err();
    assert!(e.to_string().contains("version 3"), "{e}");
    v["version"] = serde_json::json!(1);
    v["format"] = serde_json::json!("other");
    assert!(io::from_json(&v.to_string(), None).is_err());
    v["format"] = serde_json::json!("lfd-task-model");
    v["nominal_cov"] = serde_json::json!([]);
    let e = io::from_json(&v.to_string(), None).unwrap_err();
    assert!(e.to_string().contains("nominal_cov"), "{e}");
    assert!(io::from_json(&s[..s.len() / 2], None).is_err());
}

#[test]
fn reproduce_refuses_unknown_classes_and_bad_points() {
    let m = fitted();
    let e = m
        .reproduce(
            None,
            None,
            &[Obstacle::new(vec![0.1, 0.0], "cup")],
            &lfd_core::error::never,
        )
        .unwrap_err();
    assert!(e.to_string().contains("cup"), "{e}");
    assert!(m
        .reproduce(Some(&[0.0, 0.0, 0.0]), None, &[], &lfd_core::error::never)
        .is_err());
    assert!(m.nominal_for(None, Some(&[f64::NAN, 0.0])).is_err());
    assert!(TaskModel::fit(&[], None, &TaskParams::default(), None).is_err());
}

#[test]
fn batch_equals_single_reproductions() {
    let m = fitted();
    let envs = vec![
        vec![Obstacle::new(vec![0.08, 0.01], "marker")],
        vec![],
        vec![
            Obstacle::new(vec![0.05, 0.0], "marker"),
            Obstacle::new(vec![0.15, 0.02], "marker"),
        ],
    ];
    let starts = vec![m.start(); 3];
    let goals = vec![m.goal(), vec![0.21, 0.01], vec![0.19, -0.01]];
    for threads in [Some(1), Some(2)] {
        let batch = m
            .reproduce_batch(&starts, &goals, &envs, threads, &lfd_core::error::never)
            .unwrap();
        for i in 0..3 {
            let one = m
                .reproduce(
                    Some(&starts[i]),
                    Some(&goals[i]),
                    &envs[i],
                    &lfd_core::error::never,
                )
                .unwrap();
            assert_eq!(batch[i].path, one.path);
        }
    }
}

/// A model file of format version 1 written by the lfd before the redesign (issue 11):
/// `tests/data/task_model_v1.json` of the repository (with its Python section).
const V1_FILE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/data/task_model_v1.json"
);

#[test]
fn a_version_1_model_file_loads_through_the_params_checks() {
    let path = std::path::Path::new(V1_FILE);
    let m = io::load(path, Some(&["marker".to_string()])).unwrap();
    let p = &m.params;
    assert_eq!(p.n_components(), 3);
    assert_eq!(p.exclude_radius(), 0.01);
    assert!(!p.soft_exclusion());
    assert_eq!(p.refine_rounds(), 0); // written before the refinement: fitted without it
    assert_eq!(p.n_samples(), None);
    assert_eq!(p.mpc().horizon(), 6);
    assert_eq!(p.nominal().gmm().n_components(), 3);
    assert_eq!(m.mixture.n_components(), 3);
    // Written again (without the Python section) and read back: the same model.
    let back = io::from_json(&io::to_json(&m).unwrap(), None).unwrap();
    assert_eq!(back, m);
    // Its params go through the same setters as a builder's: a refused value is a format error.
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    v["params"]["exclude_radius"] = serde_json::json!(-1.0);
    let e = io::from_json(&v.to_string(), None).unwrap_err();
    assert!(e.to_string().contains("exclude_radius"), "{e}");
    v["params"]["exclude_radius"] = serde_json::json!(0.01);
    v["params"]["n_components"] = serde_json::json!(0);
    assert!(io::from_json(&v.to_string(), None).is_err());
    v["params"]["n_components"] = serde_json::json!(3);
    v["params"]["refine_rounds"] = serde_json::json!(11);
    let e = io::from_json(&v.to_string(), None).unwrap_err();
    assert!(e.to_string().contains("refine_rounds"), "{e}");
}

fn rms(a: &nalgebra::DMatrix<f64>, b: &nalgebra::DMatrix<f64>) -> f64 {
    ((a - b).norm_squared() / a.nrows() as f64).sqrt()
}

/// One refinement round is the documented step: the refined nominal is the mean of the demos
/// with the detours of the first model's plans taken out, and the reward is the IOC fitted
/// around it from the first reward. The mixture and the covariances stay the GMR's.
#[test]
fn a_refinement_round_is_the_documented_mean_and_refit() {
    let (_, demos) = common::sweep(6, 3);
    let base = TaskParams::default().with_max_iter(30).unwrap();
    let m0 = TaskModel::fit(
        &demos,
        None,
        &base.clone().with_refine_rounds(0).unwrap(),
        None,
    )
    .unwrap();
    let m1 = TaskModel::fit(
        &demos,
        None,
        &base.clone().with_refine_rounds(1).unwrap(),
        None,
    )
    .unwrap();
    let envs: Vec<Vec<Obstacle>> = demos.iter().map(|d| d.obstacles.clone()).collect();
    let plans = lfd_core::mpc::plan_batch(
        std::slice::from_ref(&m0.nominal),
        &envs,
        &m0.reward,
        base.mpc(),
        None,
        &lfd_core::error::never,
    )
    .unwrap();
    let step = |a: &nalgebra::DMatrix<f64>| {
        let d = a - &m0.nominal;
        (1..d.nrows())
            .map(|t| (d.row(t) - d.row(t - 1)).norm())
            .fold(0.0, f64::max)
    };
    let mut want = nalgebra::DMatrix::zeros(m0.nominal.nrows(), 2);
    let mut kept = 0;
    for (d, p) in demos.iter().zip(&plans) {
        // a plan that jumps (4 times the demo's largest step) predicts no detour: left out
        if step(&p.path) <= 4.0 * step(&d.points) {
            want += &d.points - (&p.path - &m0.nominal);
            kept += 1;
        }
    }
    assert!(kept >= demos.len() - 1, "{kept}");
    want /= kept as f64;
    assert!(
        rms(&m1.nominal, &want) < 1e-15,
        "{}",
        rms(&m1.nominal, &want)
    );
    let classes = vec!["cup".to_string(), "marker".to_string()];
    let ioc = base
        .ioc(classes)
        .unwrap()
        .with_init(Some(m0.reward.theta()))
        .unwrap();
    let (reward, _) = lfd_core::ioc::fit(&demos, std::slice::from_ref(&want), &ioc, None).unwrap();
    assert_eq!(m1.reward, reward);
    assert_eq!(
        (&m1.mixture, &m1.nominal_cov),
        (&m0.mixture, &m0.nominal_cov)
    );
    assert_eq!(
        m1.dmp.start(),
        m1.nominal.row(0).iter().cloned().collect::<Vec<_>>()
    );
}

/// The demos come from the true reward around a known nominal (no noise): their detours pull the
/// GMR nominal off it; the refinement takes them out.
#[test]
fn refinement_brings_the_nominal_back_to_the_true_one() {
    for seed in [3, 4] {
        let (truth, demos) = common::sweep(6, seed);
        let base = TaskParams::default().with_max_iter(30).unwrap();
        let m0 = TaskModel::fit(
            &demos,
            None,
            &base.clone().with_refine_rounds(0).unwrap(),
            None,
        )
        .unwrap();
        let m2 = TaskModel::fit(&demos, None, &base, None).unwrap();
        let (e0, e2) = (rms(&m0.nominal, &truth), rms(&m2.nominal, &truth));
        eprintln!("seed {seed}: GMR {e0:.3e} refined {e2:.3e}");
        assert!(e2 < 0.4 * e0, "seed {seed}: {e2} vs {e0}"); // measured 0.28 and 0.34
    }
}

#[test]
fn refine_rounds_are_checked() {
    let e = TaskParams::default().with_refine_rounds(11).unwrap_err();
    assert!(e.to_string().contains("`refine_rounds`"), "{e}");
    assert_eq!(TaskParams::default().refine_rounds(), 2);
}

/// Demos without obstacles fit: no class, `Q = I / l^2` (not determined by such demos: the fit
/// ends at its start with a zero gradient), the refined nominal the demos' pointwise mean (their
/// detours are zero), reproductions the DMP-carried nominal, and an obstacle of any class refused.
#[test]
fn demos_without_obstacles_fit_to_their_mean() {
    let demos: Vec<Demo> = demos()
        .into_iter()
        .map(|d| Demo::new(d.points, vec![]))
        .collect();
    let m = TaskModel::fit(&demos, None, &TaskParams::default(), None).unwrap();
    let m0 = TaskModel::fit(
        &demos,
        None,
        &TaskParams::default().with_refine_rounds(0).unwrap(),
        None,
    )
    .unwrap();
    assert!(m.reward.classes().is_empty());
    assert_eq!(m.report.status, lfd_core::ioc::Termination::ZeroGradient);
    // Q is one over the GMR nominal's squared extent (the refits start from it and stay)
    let l = (0..2)
        .map(|c| m0.nominal.column(c).max() - m0.nominal.column(c).min())
        .fold(0.0, f64::max);
    for (q, q0) in m.reward.q().iter().zip(m0.reward.q()) {
        assert!((q0 * l * l - 1.0).abs() < 1e-12, "{q0} {l}");
        assert_eq!(q, q0);
    }
    let mut mean = nalgebra::DMatrix::zeros(m.nominal.nrows(), 2);
    for d in &demos {
        mean += &d.points;
    }
    mean /= demos.len() as f64;
    assert!(rms(&m.nominal, &mean) < 1e-15, "{}", rms(&m.nominal, &mean));
    // with a GMR nominal (no refinement) the plan is that nominal exactly
    let plan = m0
        .reproduce(None, None, &[], &lfd_core::error::never)
        .unwrap();
    assert!(rms(&plan.path, &m0.nominal) < 1e-15);
    let goal = vec![0.21, 0.004];
    let plan = m
        .reproduce(None, Some(&goal), &[], &lfd_core::error::never)
        .unwrap();
    let carried = m.nominal_for(None, Some(&goal)).unwrap();
    assert!(rms(&plan.path, &carried) < 1e-15);
    let s = m
        .score(&demos, None, ScoreFrom::Nominal, &lfd_core::error::never)
        .unwrap();
    assert!(s.pr.iter().all(|p| p.is_nan()));
    assert!(s.mse_r.iter().zip(&s.mse_av).all(|(r, a)| r == a));
    let e = m
        .reproduce(
            None,
            None,
            &[Obstacle::new(vec![0.1, 0.0], "marker")],
            &lfd_core::error::never,
        )
        .unwrap_err();
    assert!(e.to_string().contains("no response to class"), "{e}");
}

/// Obstacles in some demos only: the classes come from those demos; the others still shape the
/// nominal.
#[test]
fn obstacles_in_some_demos_only() {
    let mut demos = demos();
    for d in demos.iter_mut().skip(2) {
        d.obstacles.clear();
    }
    let params = TaskParams::default().with_max_iter(5).unwrap();
    let m = TaskModel::fit(&demos, None, &params, None).unwrap();
    assert_eq!(m.reward.classes(), ["marker".to_string()]);
    let s = m
        .score(&demos, None, ScoreFrom::Nominal, &lfd_core::error::never)
        .unwrap();
    assert!(s.pr[..2].iter().all(|p| p.is_finite()));
    assert!(s.pr[2..].iter().all(|p| p.is_nan()));
}

/// Demos that differ by noise only keep the prior form and start rule; demos whose start
/// offsets persist along the motion (decaying linearly to a common goal, as handwriting does)
/// are conditioned on: the demos explain a new start, not the DMP rule.
#[test]
fn the_demos_choose_the_form_and_the_start_rule() {
    let persistent: Vec<Demo> = (0..6)
        .map(|i| {
            let off = [0.01 * (i as f64 - 2.5), 0.004 * ((i * 7 % 5) as f64 - 2.0)];
            let pts = nalgebra::DMatrix::from_fn(100, 2, |k, c| {
                let s = k as f64 / 99.0;
                let base = if c == 0 {
                    0.2 * s
                } else {
                    0.03 * (std::f64::consts::PI * s).sin()
                };
                base + off[c] * (1.0 - s)
            });
            Demo::new(pts, vec![])
        })
        .collect();
    let noisy: Vec<Demo> = demos()
        .into_iter()
        .map(|d| Demo::new(d.points, vec![]))
        .collect();
    // Noise only: the prior form and rule stay, and the demos explain little of a new start.
    let m = TaskModel::fit(&noisy, None, &TaskParams::default(), None).unwrap();
    assert_eq!(
        (m.dmp.params().formulation(), m.start_rule),
        (lfd_core::dmp::Formulation::Hybrid, StartRule::Perturbation)
    );
    let back = io::from_json(&io::to_json(&m).unwrap(), None).unwrap();
    assert_eq!(back.start_rule, m.start_rule);
    assert_eq!(back.conditioning, m.conditioning);
    // Offsets that persist along the motion are what the demos know: a left-out demo is
    // reproduced from its own start and goal to within 5e-4 of the extent (0.2; measured 1.2e-4,
    // the smoothing's), far below the DMP rule alone (the same model without its conditioning).
    let m = TaskModel::fit(&persistent[1..], None, &TaskParams::default(), None).unwrap();
    let c = m.conditioning.as_ref().unwrap();
    assert!(c.shrinkage() <= 0.05, "{}", c.shrinkage());
    let d = &persistent[0].points;
    let (s, g): (Vec<f64>, Vec<f64>) = (
        d.row(0).iter().cloned().collect(),
        d.row(99).iter().cloned().collect(),
    );
    let rms = |p: &nalgebra::DMatrix<f64>| ((p - d).norm_squared() / 100.0).sqrt();
    let conditioned = rms(&m.nominal_for(Some(&s), Some(&g)).unwrap());
    let rule_only = TaskModel {
        conditioning: None,
        ..m.clone()
    };
    let dmp_only = rms(&rule_only.nominal_for(Some(&s), Some(&g)).unwrap());
    assert!(conditioned < 1e-4, "{conditioned}");
    assert!(dmp_only > 10.0 * conditioned, "{dmp_only} vs {conditioned}");
    // a DMP given keeps its form; fewer than 3 demos keep the prior
    let given = TaskParams::default()
        .with_dmp(Some(
            lfd_core::dmp::DmpParams::default()
                .with_formulation(lfd_core::dmp::Formulation::Ijspeert2002),
        ))
        .unwrap();
    let m = TaskModel::fit(&persistent, None, &given, None).unwrap();
    assert_eq!(
        m.dmp.params().formulation(),
        lfd_core::dmp::Formulation::Ijspeert2002
    );
    let m = TaskModel::fit(&persistent[..2], None, &TaskParams::default(), None).unwrap();
    assert_eq!(m.start_rule, StartRule::Perturbation);
    assert_eq!(
        m.dmp.params().formulation(),
        lfd_core::dmp::Formulation::Hybrid
    );
}
