//! Issue 10 (never crash, never hang, never lie), Rust side: model files validated through the
//! builders, cancellation hooks, allocation failures as errors, finite results far from the
//! data, thread and horizon caps.

mod common;

use lfd_core::dmp::{Dmp, DmpParams, FitData, ForcingRegression, RolloutSpec};
use lfd_core::error::never;
use lfd_core::gmm::{CovarianceType, GaussianMixture, GmmParams};
use lfd_core::gmr;
use lfd_core::io;
use lfd_core::mpc::{self, MpcParams, MAX_HORIZON};
use lfd_core::nominal::{self, NominalParams};
use lfd_core::numeric::MAX_THREADS;
use lfd_core::reward::{Obstacle, Reward};
use lfd_core::task::{Demo, TaskModel, TaskParams};
use lfd_core::LfdError;
use nalgebra::{DMatrix, DVector};
use std::sync::atomic::{AtomicUsize, Ordering};

fn demos() -> Vec<Demo> {
    common::wiggly_demos(3, 40)
}

fn model_json() -> String {
    // a DMP given, so that the file's `params.dmp` holds settings to corrupt
    let params = TaskParams::default()
        .with_max_iter(2)
        .unwrap()
        .with_dmp(Some(lfd_core::dmp::DmpParams::default()))
        .unwrap();
    let m = TaskModel::fit(&demos(), None, &params, None).unwrap();
    io::to_json(&m).unwrap()
}

/// The model file with `f` applied to its JSON value.
fn edited(s: &str, f: impl FnOnce(&mut serde_json::Value)) -> String {
    let mut v: serde_json::Value = serde_json::from_str(s).unwrap();
    f(&mut v);
    v.to_string()
}

fn format_error_naming(s: &str, field: &str) {
    match io::from_json(s, None) {
        Err(LfdError::Format(m)) => assert!(m.contains(field), "{field} not named in: {m}"),
        other => panic!("expected a format error naming {field}, got {other:?}"),
    }
}

/// One edit of a model file's JSON.
type Edit = dyn Fn(&mut serde_json::Value);

#[test]
fn model_files_are_validated_through_the_builders() {
    let s = model_json();
    assert!(io::from_json(&s, None).is_ok());
    let cases: Vec<(&str, Box<Edit>)> = vec![
        (
            "horizon",
            Box::new(|v| v["params"]["mpc"]["horizon"] = 0.into()),
        ),
        (
            "horizon",
            Box::new(|v| v["params"]["mpc"]["horizon"] = (MAX_HORIZON + 1).into()),
        ),
        (
            "tol",
            Box::new(|v| v["params"]["mpc"]["tol"] = (-1.0).into()),
        ),
        (
            "d_bounds",
            Box::new(|v| v["params"]["mpc"]["d_bounds"] = serde_json::json!([[0.02], [-0.02]])),
        ),
        (
            "lag",
            Box::new(|v| v["params"]["mpc"]["dynamics"] = serde_json::json!({"Lag": 1.0})),
        ),
        (
            "dynamics",
            Box::new(|v| {
                v["params"]["mpc"]["dynamics"] =
                    serde_json::json!({"Linear": {"k": 2, "a": [0.5], "b": [1.0]}})
            }),
        ),
        (
            "max_iter",
            Box::new(|v| v["params"]["mpc"]["max_iter"] = 0.into()),
        ),
        ("max_iter", Box::new(|v| v["params"]["max_iter"] = 0.into())),
        ("n_starts", Box::new(|v| v["params"]["n_starts"] = 0.into())),
        (
            "n_components",
            Box::new(|v| v["params"]["n_components"] = 0.into()),
        ),
        (
            "n_samples",
            Box::new(|v| v["params"]["n_samples"] = 2.into()),
        ),
        (
            "exclude_radius",
            Box::new(|v| v["params"]["exclude_radius"] = (-1.0).into()),
        ),
        (
            "n_threads",
            Box::new(|v| v["params"]["n_threads"] = 0.into()),
        ),
        (
            "n_threads",
            Box::new(|v| v["params"]["n_threads"] = (MAX_THREADS + 1).into()),
        ),
        (
            "n_basis",
            Box::new(|v| v["params"]["dmp"]["n_basis"] = 0.into()),
        ),
        (
            "nominal_cov",
            Box::new(|v| {
                v["nominal_cov"][3] = serde_json::json!([[1e-4, 0.0], [0.0, -1e-4]]);
            }),
        ),
        (
            "nominal_cov",
            Box::new(|v| {
                v["nominal_cov"][3] = serde_json::json!([[1e-4, 5e-5], [0.0, 1e-4]]);
            }),
        ),
    ];
    for (field, f) in cases {
        format_error_naming(&edited(&s, f), field);
    }
    // A valid edit through the same path is accepted and used.
    let ok = edited(&s, |v| v["params"]["mpc"]["horizon"] = 3.into());
    assert_eq!(io::from_json(&ok, None).unwrap().params.mpc().horizon(), 3);
}

#[test]
fn thread_counts_are_capped() {
    let e = GmmParams::new(2)
        .unwrap()
        .with_n_threads(Some(10_000))
        .unwrap_err();
    assert!(e.to_string().contains("n_threads") && e.to_string().contains("256"));
    assert!(GmmParams::new(2)
        .unwrap()
        .with_n_threads(Some(MAX_THREADS))
        .is_ok());
    let x = DMatrix::from_fn(20, 2, |i, j| (i * 7 + j * 3) as f64 % 5.0);
    let m = GaussianMixture::new(
        DVector::from_vec(vec![1.0]),
        DMatrix::from_row_slice(1, 2, &[0.0, 0.0]),
        vec![DMatrix::identity(2, 2)],
        CovarianceType::Full,
    )
    .unwrap();
    let r = lfd_core::numeric::with_threads(Some(MAX_THREADS + 1), || m.score_samples(&x));
    assert!(matches!(r, Err(LfdError::InvalidParameter { .. })));
}

#[test]
fn horizon_is_capped_by_the_builder() {
    let e = MpcParams::default().with_horizon(10_000).unwrap_err();
    assert!(e.to_string().contains("horizon") && e.to_string().contains("1000"));
    assert!(MpcParams::default().with_horizon(MAX_HORIZON).is_ok());
}

fn mixture_2d() -> GaussianMixture {
    GaussianMixture::new(
        DVector::from_vec(vec![0.5, 0.5]),
        DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 3.0, 1.0]),
        vec![
            DMatrix::from_row_slice(2, 2, &[1.0, 0.2, 0.2, 0.5]),
            DMatrix::from_row_slice(2, 2, &[0.7, -0.1, -0.1, 0.9]),
        ],
        CovarianceType::Full,
    )
    .unwrap()
}

#[test]
fn predict_proba_far_from_the_mixture_is_finite_and_picks_the_nearest() {
    let g = mixture_2d();
    // Near the data the ordinary path is untouched.
    let near = g
        .predict_proba(&DMatrix::from_row_slice(1, 2, &[1.0, 0.5]))
        .unwrap();
    assert!((near.row(0).sum() - 1.0).abs() < 1e-12);
    for x in [[1e155, 0.0], [-1e155, 3e154], [0.0, 1e200], [1e300, -1e300]] {
        let p = g.predict_proba(&DMatrix::from_row_slice(1, 2, &x)).unwrap();
        assert!(p.iter().all(|v| v.is_finite()), "{x:?}: {p}");
        assert_eq!(p.row(0).sum(), 1.0);
        // The component with the smaller Mahalanobis distance takes it all: compare with the
        // distances computed at a scale where they do not overflow (they scale as |x|^2).
        let s = 1e-150 / x[0].abs().max(x[1].abs()) * 1e150;
        let xs = [x[0] * s, x[1] * s];
        let maha = |c: usize| {
            let cov = &g.covariances()[c];
            let mu = g.means().row(c);
            let d = DVector::from_vec(vec![xs[0] - mu[0] * s, xs[1] - mu[1] * s]);
            (d.transpose() * cov.clone().try_inverse().unwrap() * &d)[0]
        };
        let nearest = if maha(0) < maha(1) { 0 } else { 1 };
        assert_eq!(p[(0, nearest)], 1.0, "{x:?}");
    }
}

#[test]
fn log_likelihoods_below_the_float_range_are_errors_naming_the_row() {
    let g = mixture_2d();
    let near = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, -0.3, 0.2]);
    assert!(g
        .score_samples(&near)
        .unwrap()
        .iter()
        .all(|v| v.is_finite()));
    // Row 1's squared Mahalanobis distance (~1e310) overflows: ln p is below -1.8e308.
    let far = DMatrix::from_row_slice(2, 2, &[1.0, 0.5, 1e155, 0.0]);
    for e in [
        g.score_samples(&far).unwrap_err(),
        g.score(&far, None).unwrap_err(),
        g.bic(&far).unwrap_err(),
    ] {
        assert!(
            matches!(&e, LfdError::InvalidParameter { name, .. } if name == "X"),
            "{e:?}"
        );
    }
    assert!(g
        .score_samples(&far)
        .unwrap_err()
        .to_string()
        .contains("row 1"));
    // Finite log-likelihoods whose mean leaves the float range: the criterion is refused too.
    let many = DMatrix::from_fn(400, 2, |_, j| if j == 0 { 6e153 } else { 0.0 });
    let ll = g.score_samples(&many).unwrap();
    assert!(ll.iter().all(|v| v.is_finite()));
    assert!(g.bic(&many).is_err());
}

#[test]
fn rewards_that_overflow_far_from_the_nominal_are_errors_naming_x() {
    let reward = Reward::new(
        vec![200.0, 200.0],
        vec![("marker".into(), vec![475.8, 8576.3])],
    )
    .unwrap();
    let obs = [Obstacle::new(vec![0.0, 0.0], "marker")];
    let (near, nom) = ([0.1, 0.01], [0.0, 0.0]);
    assert!(reward.value(&near, &nom, &obs).unwrap().is_finite());
    // 200 * (1e200)^2 overflows: value and theta-gradient would be -inf.
    let far = [1e200, 0.0];
    let errors = [
        reward.value(&far, &nom, &obs).map(|_| ()),
        reward.theta_gradient(&far, &nom, &obs).map(|_| ()),
    ];
    for e in errors {
        let e = e.unwrap_err();
        assert!(
            matches!(&e, LfdError::InvalidParameter { name, .. } if name == "x"),
            "{e:?}"
        );
    }
    // The gradient (linear in x) is still finite there and is returned.
    let g = reward.gradient(&far, &nom, &obs).unwrap();
    assert_eq!(g[0], -2.0 * 200.0 * 1e200);
}

#[test]
fn regression_far_from_the_mixture_is_finite_or_an_error() {
    let g = mixture_2d();
    let r = gmr::regress(&g, &[0], &DMatrix::from_row_slice(1, 1, &[1e155])).unwrap();
    assert!(r.mean.iter().chain(&r.cov).all(|v| v.is_finite()));
    // The first component (input variance 1 against 0.7) is the nearer one in Mahalanobis
    // distance: its conditional mean 0.2 x and variance 0.5 - 0.2^2.
    assert!((r.mean[0] - 0.2 * 1e155).abs() <= 1e-12 * 0.2e155);
    assert!((r.cov[0] - (0.5 - 0.04)).abs() < 1e-12);
    // An input so far that the conditional mean overflows is refused, naming it.
    let steep = GaussianMixture::new(
        DVector::from_vec(vec![1.0]),
        DMatrix::from_row_slice(1, 2, &[0.0, 0.0]),
        vec![DMatrix::from_row_slice(2, 2, &[1.0, 5.0, 5.0, 26.0])],
        CovarianceType::Full,
    )
    .unwrap();
    let e = gmr::regress(&steep, &[0], &DMatrix::from_row_slice(1, 1, &[1e308])).unwrap_err();
    assert!(e.to_string().contains("X_in"), "{e}");
}

#[test]
fn precisions_that_overflow_are_refused() {
    let e = GaussianMixture::new(
        DVector::from_vec(vec![1.0]),
        DMatrix::from_row_slice(1, 1, &[0.0]),
        vec![DMatrix::from_row_slice(1, 1, &[5e-324])],
        CovarianceType::Diag,
    )
    .unwrap_err();
    assert!(matches!(e, LfdError::LinAlg { .. }), "{e:?}");
}

fn smooth_path(n: usize) -> Vec<f64> {
    (0..n)
        .flat_map(|k| {
            let t = k as f64 / (n - 1) as f64;
            [t * t * (3.0 - 2.0 * t), (std::f64::consts::PI * t).sin()]
        })
        .collect()
}

#[test]
fn forcing_far_outside_the_phase_range_is_finite_or_an_error() {
    let n = 200;
    let dmp = Dmp::fit(
        &DmpParams::default(),
        FitData::new(&smooth_path(n), n, 2, 0.01),
        &never,
    )
    .unwrap();
    let w = dmp.weights();
    // The nearest basis function in h_i (s - c_i)^2 takes all the weight: F(s) = s w_i.
    let (c, h) = (dmp.params().centers(), dmp.params().basis_widths());
    let nearest = |s: f64| {
        (0..c.len())
            .min_by(|&a, &b| {
                let da = h[a].sqrt() * (s - c[a]).abs();
                let db = h[b].sqrt() * (s - c[b]).abs();
                da.partial_cmp(&db).unwrap()
            })
            .unwrap()
    };
    let f = dmp.forcing(&[1e150, -1e150]).unwrap();
    assert!(f.iter().all(|v| v.is_finite()));
    assert_eq!(f[0], 1e150 * w[0][nearest(1e150)]);
    assert_eq!(f[3], -1e150 * w[1][nearest(-1e150)]);
    // The reproducer: finite (and the same rule).
    assert_eq!(
        dmp.forcing(&[1e300]).unwrap()[0],
        1e300 * w[0][nearest(1e300)]
    );
    // At the top of the double range the product may overflow: then an error naming `s`.
    for s in [1.7e308, -1.7e308] {
        match dmp.forcing(&[s]) {
            Ok(f) => assert!(f.iter().all(|v| v.is_finite())),
            Err(e) => assert!(e.to_string().contains("`s`"), "{e}"),
        }
    }
}

#[test]
fn huge_requests_fail_with_memory_errors_not_aborts() {
    let n = 1000;
    let path = smooth_path(n);
    let p = DmpParams::default()
        .with_n_basis(100_000)
        .unwrap()
        .with_regression(ForcingRegression::LeastSquares);
    match Dmp::fit(&p, FitData::new(&path, n, 2, 0.001), &never) {
        Err(LfdError::Memory { what, bytes }) => {
            assert!(what.contains("n_basis"), "{what}");
            assert!(bytes >= 80_000_000_000);
        }
        other => panic!("expected a memory error, got {other:?}"),
    }
    let g = mixture_2d();
    match g.sample_rows(1 << 62, 0, &never) {
        Err(LfdError::Memory { what, .. }) => assert!(what.contains("n_samples")),
        other => panic!("expected a memory error, got {:?}", other.map(|_| ())),
    }
    let dmp = Dmp::fit(
        &DmpParams::default(),
        FitData::new(&path, n, 2, 0.001),
        &never,
    )
    .unwrap();
    let spec = RolloutSpec {
        n_steps: Some(usize::MAX / 2),
        ..RolloutSpec::default()
    };
    assert!(matches!(
        dmp.rollout(&spec, &never),
        Err(LfdError::InvalidParameter { .. })
    ));
}

/// A hook that cancels at its `n`-th poll, counting polls.
struct CancelAt {
    n: usize,
    polls: AtomicUsize,
}

impl CancelAt {
    fn new(n: usize) -> Self {
        CancelAt {
            n,
            polls: AtomicUsize::new(0),
        }
    }
    fn hook(&self) -> impl Fn() -> bool + Sync + '_ {
        move || self.polls.fetch_add(1, Ordering::Relaxed) + 1 >= self.n
    }
}

#[test]
fn long_calls_stop_at_the_cancel_hook() {
    // EM: polled once per iteration.
    let x = DMatrix::from_fn(300, 2, |i, j| ((i * 31 + j * 17) % 97) as f64 / 97.0);
    let p = GmmParams::new(3)
        .unwrap()
        .with_max_iter(1000)
        .with_tol(0.0)
        .unwrap();
    let c = CancelAt::new(5);
    let r = p.fit(&x, None, &c.hook());
    assert_eq!(r.err(), Some(LfdError::Interrupted));
    // Polled before each iteration and inside the E-step: it stops at the first poll after the
    // hook turned true (the E-step's chunk poll is confirmed by the one after it).
    let polls = c.polls.load(Ordering::Relaxed);
    assert!((5..=6).contains(&polls), "{polls}");
    // Without cancelling, the same fit with the hook equals the plain one.
    let p = GmmParams::new(3).unwrap().with_max_iter(20);
    let a = p.fit(&x, None, &lfd_core::error::never).unwrap();
    let b = p.fit(&x, None, &never).unwrap();
    assert_eq!(a.mixture, b.mixture);

    // Sampling: polled every SAMPLE_BLOCK samples; the hook does not change the draw.
    let g = mixture_2d();
    let n = 3 * lfd_core::gmm::SAMPLE_BLOCK;
    let c = CancelAt::new(2);
    assert_eq!(
        g.sample_rows(n, 1, &c.hook()).err(),
        Some(LfdError::Interrupted)
    );
    let (xs, labels) = g.sample(1000, 7).unwrap();
    let (flat, labels2) = g.sample_rows(1000, 7, &never).unwrap();
    assert_eq!(labels, labels2);
    assert_eq!(DMatrix::from_row_slice(1000, 2, &flat), xs);

    // Rollout: polled every CANCEL_STEPS output steps.
    let m = 200;
    let dmp = Dmp::fit(
        &DmpParams::default(),
        FitData::new(&smooth_path(m), m, 2, 0.01),
        &never,
    )
    .unwrap();
    let spec = RolloutSpec {
        n_steps: Some(10 * lfd_core::dmp::CANCEL_STEPS),
        ..RolloutSpec::default()
    };
    let c = CancelAt::new(3);
    assert_eq!(
        dmp.rollout(&spec, &c.hook()).err(),
        Some(LfdError::Interrupted)
    );
    assert_eq!(c.polls.load(Ordering::Relaxed), 3);

    // k-means++ seeding (seconds on millions of points): polled before every candidate's pass.
    let c = CancelAt::new(3);
    let mut rng = lfd_core::numeric::SplitMix64::new(0);
    let r = lfd_core::kmeans::kmeans_plusplus(&x, None, 3, &mut rng, &c.hook());
    assert_eq!(r.err(), Some(LfdError::Interrupted));
    assert_eq!(c.polls.load(Ordering::Relaxed), 3);
    let mut r1 = lfd_core::numeric::SplitMix64::new(0);
    let mut r2 = lfd_core::numeric::SplitMix64::new(0);
    assert_eq!(
        lfd_core::kmeans::kmeans_plusplus(&x, None, 3, &mut r1, &lfd_core::error::never).unwrap(),
        lfd_core::kmeans::kmeans_plusplus(&x, None, 3, &mut r2, &never).unwrap()
    );

    // Nominal path: through the EM.
    let pts: Vec<DMatrix<f64>> = demos().into_iter().map(|d| d.points).collect();
    let np = NominalParams::new(2).unwrap().with_gmm(
        GmmParams::new(2)
            .unwrap()
            .with_max_iter(500)
            .with_tol(0.0)
            .unwrap(),
    );
    let c = CancelAt::new(4);
    let r = nominal::nominal_path(&pts, &[], &np, &c.hook());
    assert_eq!(r.err(), Some(LfdError::Interrupted));

    // MPC: polled once per step, also by every plan of a batch.
    let nom = pts[0].clone();
    let reward = Reward::new(
        vec![200.0, 200.0],
        vec![("marker".into(), vec![475.8, 8576.3])],
    )
    .unwrap();
    let env = vec![Obstacle::new(vec![0.1, 0.012], "marker")];
    let c = CancelAt::new(7);
    let r = mpc::plan(&nom, &env, &reward, &MpcParams::default(), &c.hook());
    assert_eq!(r.err(), Some(LfdError::Interrupted));
    assert_eq!(c.polls.load(Ordering::Relaxed), 7);
    // Inside a step too (before every Newton iteration): a 2-sample nominal has one step, whose
    // poll is the first; the second is in its solver.
    let two = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, 0.1, 0.0]);
    let c = CancelAt::new(2);
    let r = mpc::plan(&two, &env, &reward, &MpcParams::default(), &c.hook());
    assert_eq!(r.err(), Some(LfdError::Interrupted));
    let envs = vec![env.clone(); 4];
    let c = CancelAt::new(10);
    let r = mpc::plan_batch(
        std::slice::from_ref(&nom),
        &envs,
        &reward,
        &MpcParams::default(),
        Some(2),
        &c.hook(),
    );
    assert_eq!(r.err(), Some(LfdError::Interrupted));
    let a = mpc::plan(
        &nom,
        &env,
        &reward,
        &MpcParams::default(),
        &lfd_core::error::never,
    )
    .unwrap();
    let b = mpc::plan(&nom, &env, &reward, &MpcParams::default(), &never).unwrap();
    assert_eq!(a, b);
}

#[test]
fn passes_over_all_points_poll_every_block_of_rows() {
    // Stacking, the checks, the k-means assignments and updates, the initial responsibilities
    // and M-step each pass over all points: every one polls every POLL_ROWS rows, so that
    // millions of points answer Ctrl-C within milliseconds (20 demos of 200 000 points used to
    // take 0.7 s to answer, in stacking and k-means). One EM and one Lloyd iteration here: those
    // passes are most of the polls. They polled a fixed few times per pass before.
    let block = lfd_core::error::POLL_ROWS;
    let n = 4 * block;
    let demo = DMatrix::from_fn(n, 2, |i, j| ((i * 31 + j * 17) % 997) as f64 / 997.0);
    let gmm = GmmParams::new(2)
        .unwrap()
        .with_max_iter(1)
        .with_kmeans_max_iter(1)
        .unwrap();
    let np = NominalParams::new(2).unwrap().with_gmm(gmm.clone());
    let c = CancelAt::new(usize::MAX);
    let r = nominal::nominal_path(std::slice::from_ref(&demo), &[], &np, &c.hook());
    let polls = c.polls.load(Ordering::Relaxed);
    assert!(polls >= 10 * (n / block), "{polls}");
    // the hook does not change the result
    assert_eq!(
        r.unwrap(),
        nominal::nominal_path(
            std::slice::from_ref(&demo),
            &[],
            &np,
            &lfd_core::error::never
        )
        .unwrap()
    );
    // and every poll stops the call, in stacking (poll 2) as in k-means (poll 20)
    for at in [1, 2, 8, 20] {
        let c = CancelAt::new(at);
        let r = nominal::nominal_path(std::slice::from_ref(&demo), &[], &np, &c.hook());
        assert_eq!(r.err(), Some(LfdError::Interrupted));
        assert_eq!(c.polls.load(Ordering::Relaxed), at);
    }
    // a fit on the points directly: the same passes
    let x = DMatrix::from_fn(n, 3, |i, j| ((i * 7 + j * 13) % 101) as f64 / 101.0);
    let c = CancelAt::new(usize::MAX);
    gmm.fit(&x, None, &c.hook()).unwrap();
    let polls = c.polls.load(Ordering::Relaxed);
    assert!(polls >= 8 * (n / block), "{polls}");
    // weights of 0 leave points out: the copy of the others polls too
    let w: Vec<f64> = (0..n).map(|i| (i % 2) as f64).collect();
    let c = CancelAt::new(usize::MAX);
    gmm.fit(&x, Some(&w), &c.hook()).unwrap();
    assert!(c.polls.load(Ordering::Relaxed) >= polls / 2 + 3 * (n / block) / 2);
}

#[test]
fn work_estimates_grow_with_the_request() {
    // The bindings run calls below ~5 ms of estimated work (50 000 units) without the Ctrl-C
    // watcher: a small fit, sample or nominal path must be estimated small, a large one large.
    let gmm = GmmParams::new(2).unwrap();
    assert!(gmm.fit_work(50, 2) < 50_000);
    assert!(gmm.fit_work(200_000, 3) > 10_000_000); // ~1 s at most
    assert_eq!(gmm.fit_work(usize::MAX, 3), usize::MAX);
    let g = mixture_2d();
    assert!(g.sample_work(1000) < 50_000);
    assert!(g.sample_work(10_000_000) > 1_000_000);
    let np = NominalParams::new(4).unwrap();
    assert!(np.work(&[30, 40, 50], 2) < 50_000);
    assert!(np.work(&[200_000; 20], 2) > 100_000_000);
    assert!(
        np.clone()
            .with_n_samples(Some(10_000))
            .unwrap()
            .work(&[30], 2)
            > np.work(&[30], 2)
    );
}

#[test]
fn reproduce_batch_checks_every_start_and_goal() {
    let params = TaskParams::default().with_max_iter(2).unwrap();
    let m = TaskModel::fit(&demos(), None, &params, None).unwrap();
    let envs = vec![vec![]];
    let e = m
        .reproduce_batch(
            &[vec![f64::INFINITY, 0.0]],
            &[m.goal()],
            &envs,
            None,
            &lfd_core::error::never,
        )
        .unwrap_err();
    assert!(e.to_string().contains("starts[0]"), "{e}");
    let e = m
        .reproduce_batch(
            &[m.start()],
            &[vec![0.0]],
            &envs,
            None,
            &lfd_core::error::never,
        )
        .unwrap_err();
    assert!(e.to_string().contains("goals[0]"), "{e}");
}
