//! Tests of the fit, the kernels and the mixture's serialisation.

use nalgebra::DMatrix;

use super::kernels::estep;
use super::*;
use crate::numeric::SplitMix64;
use crate::LfdError;

fn data(seed: u64, n: usize, d: usize) -> DMatrix<f64> {
    let mut rng = SplitMix64::new(seed);
    DMatrix::from_fn(n, d, |i, j| {
        let c = (i % 3) as f64 * 4.0;
        c + (j as f64 + 1.0) * rng.next_normal() + if j == 0 { 0.5 * c } else { 0.0 }
    })
}

#[test]
fn one_component_is_the_weighted_sample_gaussian() {
    let x = data(1, 500, 3);
    let w: Vec<f64> = (0..500).map(|i| 0.5 + (i % 5) as f64).collect();
    let p = GmmParams::new(1).unwrap().with_reg_covar(1e-3).unwrap();
    let f = p.fit(&x, Some(&w), &crate::error::never).unwrap();
    let ws: f64 = w.iter().sum();
    let nn = ws + 10.0 * f64::EPSILON;
    let mean: Vec<f64> = (0..3)
        .map(|j| (0..500).map(|i| w[i] * x[(i, j)]).sum::<f64>() / nn)
        .collect();
    for j in 0..3 {
        assert!((f.mixture.means()[(0, j)] - mean[j]).abs() < 1e-12);
        for l in 0..3 {
            let c: f64 = (0..500)
                .map(|i| w[i] * (x[(i, j)] - mean[j]) * (x[(i, l)] - mean[l]))
                .sum::<f64>()
                / nn
                + if j == l { 1e-3 } else { 0.0 };
            assert!((f.mixture.covariances()[0][(j, l)] - c).abs() < 1e-11 * c.abs().max(1.0));
        }
    }
    assert!((f.mixture.weights()[0] - 1.0).abs() < 1e-15);
    // the second iteration's lower bound is the weighted mean log-density of the fit
    let ll = f.mixture.score(&x, Some(&w)).unwrap();
    assert!((f.lower_bounds[1] - ll).abs() < 1e-12 * ll.abs());
}

#[test]
fn fixed_and_generic_kernels_agree() {
    for d in [1, 2, 3, 5] {
        let x = data(2, 700, d);
        let f = GmmParams::new(3)
            .unwrap()
            .with_max_iter(3)
            .fit(&x, None, &crate::error::never)
            .unwrap();
        let g = &f.mixture;
        let (ll1, s1) = estep(&g.prepared, &x, None, false, &crate::error::never);
        let (ll2, s2) = estep(&g.prepared, &x, None, true, &crate::error::never);
        assert!((ll1 - ll2).abs() < 1e-10 * ll1.abs(), "d={d}");
        for (a, b) in s1.iter().zip(&s2) {
            assert!((a - b).abs() < 1e-9 * a.abs().max(1.0), "d={d}: {a} vs {b}");
        }
    }
}

#[test]
fn threads_do_not_change_the_result() {
    let x = data(3, 3000, 3);
    let p = GmmParams::new(4)
        .unwrap()
        .with_tol(0.0)
        .unwrap()
        .with_max_iter(20);
    let a = p
        .clone()
        .with_n_threads(Some(1))
        .unwrap()
        .fit(&x, None, &crate::error::never)
        .unwrap();
    let b = p
        .with_n_threads(Some(2))
        .unwrap()
        .fit(&x, None, &crate::error::never)
        .unwrap();
    assert_eq!(a, b);
}

#[test]
fn likelihood_never_decreases_and_resp_sum_to_one() {
    let x = data(4, 2000, 2);
    let f = GmmParams::new(5)
        .unwrap()
        .with_tol(0.0)
        .unwrap()
        .with_max_iter(60)
        .with_init(InitMethod::Random)
        .fit(&x, None, &crate::error::never)
        .unwrap();
    for w in f.lower_bounds.windows(2) {
        assert!(w[1] >= w[0] - 1e-12 * w[0].abs(), "{} then {}", w[0], w[1]);
    }
    let r = f.mixture.predict_proba(&x).unwrap();
    for i in 0..r.nrows() {
        assert!((r.row(i).sum() - 1.0).abs() < 1e-13);
    }
    let ss = f.mixture.score_samples(&x).unwrap();
    let wl = f.mixture.weighted_log_prob(&x).unwrap();
    for i in 0..x.nrows() {
        let row: Vec<f64> = wl.row(i).iter().cloned().collect();
        assert!((ss[i] - crate::numeric::log_sum_exp(&row)).abs() < 1e-12);
    }
}

#[test]
fn zero_weights_equal_removal() {
    let x = data(5, 900, 3);
    let mut w = vec![1.0; 900];
    for i in (0..900).step_by(7) {
        w[i] = 0.0;
    }
    let keep: Vec<usize> = (0..900).filter(|&i| w[i] > 0.0).collect();
    let xs = DMatrix::from_fn(keep.len(), 3, |i, j| x[(keep[i], j)]);
    let p = GmmParams::new(3).unwrap().with_seed(11);
    assert_eq!(
        p.fit(&x, Some(&w), &crate::error::never).unwrap(),
        p.fit(&xs, None, &crate::error::never).unwrap()
    );
}

#[test]
fn serde_round_trip() {
    let x = data(6, 400, 2);
    let f = GmmParams::new(2)
        .unwrap()
        .fit(&x, None, &crate::error::never)
        .unwrap();
    let s = serde_json::to_string(&f.mixture).unwrap();
    let g: GaussianMixture = serde_json::from_str(&s).unwrap();
    assert_eq!(g, f.mixture);
    let bad = s.replace("\"full\"", "\"spherical\"");
    assert!(serde_json::from_str::<GaussianMixture>(&bad).is_err());
}

#[test]
fn bad_inputs_are_errors() {
    let mut x = data(7, 50, 2);
    let p = GmmParams::new(2).unwrap();
    assert!(matches!(
        p.fit(&x, Some(&[1.0; 3]), &crate::error::never),
        Err(LfdError::Shape { .. })
    ));
    let mut w = vec![1.0; 50];
    w[3] = -1.0;
    assert!(
        matches!(p.fit(&x, Some(&w), &crate::error::never), Err(LfdError::InvalidParameter { ref name, .. }) if name == "sample_weight")
    );
    assert!(
        matches!(p.fit(&x, Some(&[0.0; 50]), &crate::error::never), Err(LfdError::InvalidParameter { ref name, .. }) if name == "sample_weight")
    );
    let mut w = vec![0.0; 50];
    w[0] = 1.0;
    assert!(
        matches!(p.fit(&x, Some(&w), &crate::error::never), Err(LfdError::InvalidParameter { ref name, .. }) if name == "n_components")
    );
    assert!(GmmParams::new(0).is_err());
    assert!(GmmParams::new(1).unwrap().with_reg_covar(-1.0).is_err());
    // collinear data without regularisation
    let xl = DMatrix::from_fn(40, 2, |i, j| (i as f64) * (j as f64 + 1.0));
    let p0 = GmmParams::new(1).unwrap().with_reg_covar(0.0).unwrap();
    assert!(matches!(
        p0.fit(&xl, None, &crate::error::never),
        Err(LfdError::LinAlg { .. })
    ));
    // all points equal
    let xe = DMatrix::from_element(30, 2, 0.5);
    assert!(
        matches!(p.fit(&xe, None, &crate::error::never), Err(LfdError::InvalidParameter { ref name, .. }) if name == "n_components")
    );
    x[(1, 1)] = f64::INFINITY;
    assert!(matches!(
        p.fit(&x, None, &crate::error::never),
        Err(LfdError::NonFinite { .. })
    ));
}
