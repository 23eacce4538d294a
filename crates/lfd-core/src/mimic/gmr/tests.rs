//! Tests of GMR: the closed form of one Gaussian, thread independence, bad dimensions.

// The tests compare outputs entry by entry, as the kernels index them.
#![allow(clippy::needless_range_loop)]

use super::*;
use crate::gmm::{CovarianceType, GmmParams};
use nalgebra::DVector;

fn single(mu: &[f64], cov: DMatrix<f64>) -> GaussianMixture {
    let d = mu.len();
    GaussianMixture::new(
        DVector::from_element(1, 1.0),
        DMatrix::from_row_slice(1, d, mu),
        vec![cov],
        CovarianceType::Full,
    )
    .unwrap()
}

#[test]
fn single_gaussian_is_the_closed_form() {
    let a = DMatrix::from_row_slice(3, 3, &[2.0, 0.3, -0.1, 0.3, 1.0, 0.2, -0.1, 0.2, 0.5]);
    let cov = &a * a.transpose() + DMatrix::identity(3, 3) * 0.1;
    let mu = [0.5, -1.0, 2.0];
    let g = single(&mu, cov.clone());
    let x = DMatrix::from_row_slice(3, 1, &[0.0, 1.0, -2.0]);
    let r = regress(&g, &[0], &x).unwrap();
    let s11 = cov[(0, 0)];
    for i in 0..3 {
        for a in 0..2 {
            let m = mu[1 + a] + cov[(1 + a, 0)] / s11 * (x[(i, 0)] - mu[0]);
            assert!((r.mean[i * 2 + a] - m).abs() < 1e-13);
            for b in 0..2 {
                let c = cov[(1 + a, 1 + b)] - cov[(1 + a, 0)] * cov[(0, 1 + b)] / s11;
                assert!((r.cov[i * 4 + a * 2 + b] - c).abs() < 1e-13);
            }
        }
    }
    // two inputs
    let x2 = DMatrix::from_row_slice(2, 2, &[0.1, 0.2, -1.0, 3.0]);
    let r2 = regress(&g, &[2, 0], &x2).unwrap();
    assert_eq!(r2.d_out, 1);
    let s_ii = DMatrix::from_row_slice(2, 2, &[cov[(2, 2)], cov[(2, 0)], cov[(0, 2)], cov[(0, 0)]]);
    let s_oi = DMatrix::from_row_slice(1, 2, &[cov[(1, 2)], cov[(1, 0)]]);
    let gain = &s_oi * s_ii.clone().try_inverse().unwrap();
    for i in 0..2 {
        let dx = DVector::from_vec(vec![x2[(i, 0)] - mu[2], x2[(i, 1)] - mu[0]]);
        let m = mu[1] + (&gain * dx)[0];
        assert!((r2.mean[i] - m).abs() < 1e-12);
        let c = cov[(1, 1)] - (&gain * s_oi.transpose())[(0, 0)];
        assert!((r2.cov[i] - c).abs() < 1e-12);
    }
}

#[test]
fn threads_do_not_change_the_regression() {
    let mut rng = crate::numeric::SplitMix64::new(3);
    let x = DMatrix::from_fn(3000, 3, |i, j| {
        let t = (i % 500) as f64 / 499.0;
        [t, (4.0 * t).sin(), t * t][j] + 0.05 * rng.next_normal()
    });
    let g = GmmParams::new(6)
        .unwrap()
        .fit(&x, None, &crate::error::never)
        .unwrap()
        .mixture;
    let q = DMatrix::from_fn(20_000, 1, |i, _| i as f64 / 19_999.0);
    let gm = Gmr::new(&g, &[0]).unwrap();
    let one = crate::numeric::with_threads(Some(1), || gm.predict(&q))
        .unwrap()
        .unwrap();
    let two = crate::numeric::with_threads(Some(2), || gm.predict(&q))
        .unwrap()
        .unwrap();
    assert_eq!(one, two);
    // and the fixed-dimension kernel agrees with the generic one
    let mut mean = vec![0.0; 100 * 2];
    let mut cov = vec![0.0; 100 * 4];
    assert!(!gm.predict_chunk_dyn(&q, 0, 100, &mut mean, &mut cov));
    for i in 0..200 {
        assert!((mean[i] - one.mean[i]).abs() < 1e-12);
    }
    for i in 0..400 {
        assert!((cov[i] - one.cov[i]).abs() < 1e-12);
    }
}

#[test]
fn bad_dims_are_errors() {
    let g = single(&[0.0, 0.0], DMatrix::identity(2, 2));
    for dims in [vec![], vec![2], vec![0, 0], vec![0, 1]] {
        assert!(
            matches!(Gmr::new(&g, &dims), Err(LfdError::InvalidParameter { ref name, .. }) if name == "in_dims")
        );
    }
    let gm = Gmr::new(&g, &[1]).unwrap();
    assert!(matches!(
        gm.predict(&DMatrix::zeros(3, 2)),
        Err(LfdError::Shape { .. })
    ));
    assert!(matches!(
        gm.predict(&DMatrix::from_element(3, 1, f64::NAN)),
        Err(LfdError::NonFinite { .. })
    ));
}
