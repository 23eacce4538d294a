//! The number of mixture components of the nominal path, chosen by the Bayesian information
//! criterion (Schwarz 1978).
//!
//! The demos are stacked as by [`super::nominal::nominal_path`] (resampling to `T` samples, the
//! weights `w_i`: 1, 0 within `exclude_radius` of an obstacle of the point's demo, or
//! `1 - exp(-d_i^2 / r^2)` with soft exclusion). For each candidate `K` the nominal path's
//! mixture is fitted (the same settings and seed, only `K` changed) and scored on the points of
//! positive weight,
//!
//! ```text
//! BIC(K) = -2 sum_i w_i ln p_K(t_i, x_i) + n_K ln sum_i w_i,
//! n_K = (K - 1) + K (1 + p) + K (1 + p)(2 + p) / 2     (full covariances in dimension 1 + p).
//! ```
//!
//! The smallest BIC wins; ties go to the smaller `K`. Candidates below 1 or above the number of
//! points of positive weight are skipped (not errors); when none is left, the error names
//! `candidates`. The sums run in point order, serially, so the result does not depend on the
//! number of threads.

use nalgebra::{DMatrix, DVector};

use super::nominal::{fit_stacked, stack, NominalParams};
use crate::{LfdError, Result};

/// The result of [`select_n_components`].
#[derive(Debug, Clone, PartialEq)]
pub struct Selection {
    /// The chosen number of components (the smallest BIC; ties: the smaller `K`).
    pub n_components: usize,
    /// The candidates tried, in the order given (skipped ones left out).
    pub candidates: Vec<usize>,
    /// `BIC(K)` of every tried candidate, aligned with `candidates`.
    pub bic: Vec<f64>,
}

/// Chooses the number of components of the nominal path's mixture by BIC (see the module docs).
/// `demos`, `obstacles` and `params` as for [`super::nominal::nominal_path`]; `params`'s own
/// number of components is replaced by each candidate. `cancel` is polled between EM iterations.
pub fn select_n_components(
    demos: &[DMatrix<f64>],
    obstacles: &[Vec<DVector<f64>>],
    params: &NominalParams,
    candidates: &[usize],
    cancel: crate::error::Cancel<'_>,
) -> Result<Selection> {
    let st = stack(demos, obstacles, params, cancel)?;
    let keep: Vec<usize> = (0..st.n_points).filter(|&i| st.w[i] > 0.0).collect();
    let xs = crate::gmm::em::select_rows(&st.x, &keep, cancel)?;
    let ws: Vec<f64> = keep.iter().map(|&i| st.w[i]).collect();
    let wsum: f64 = ws.iter().sum();
    let (mut tried, mut bic) = (Vec::new(), Vec::new());
    for &k in candidates {
        if k < 1 || k > keep.len() {
            continue;
        }
        let gp = params.gmm().clone().with_n_components(k)?;
        let fit = fit_stacked(&st, &gp, cancel)?;
        let ll = crate::numeric::with_threads(gp.n_threads(), || fit.mixture.score_samples(&xs))??;
        let s: f64 = ll.iter().zip(&ws).map(|(l, w)| w * l).sum();
        tried.push(k);
        bic.push(-2.0 * s + fit.mixture.n_parameters() as f64 * wsum.ln());
    }
    if tried.is_empty() {
        return Err(LfdError::invalid(
            "candidates",
            format!(
                "no usable number of components in {candidates:?} (each must be in 1..={})",
                keep.len()
            ),
        ));
    }
    let mut best = 0;
    for i in 1..tried.len() {
        if bic[i] < bic[best] || (bic[i] == bic[best] && tried[i] < tried[best]) {
            best = i;
        }
    }
    Ok(Selection {
        n_components: tried[best],
        candidates: tried,
        bic,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::gmm;
    use crate::numeric::SplitMix64;

    fn demos() -> Vec<DMatrix<f64>> {
        let mut rng = SplitMix64::new(5);
        (0..4)
            .map(|_| {
                DMatrix::from_fn(60, 2, |i, j| {
                    let s = i as f64 / 59.0;
                    let v = if j == 0 { (6.0 * s).sin() } else { s * s };
                    v + 0.01 * rng.next_normal()
                })
            })
            .collect()
    }

    #[test]
    fn bic_is_the_formula_on_each_fitted_mixture() {
        let d = demos();
        let params = NominalParams::new(4).unwrap().with_seed(3);
        let sel = select_n_components(
            &d,
            &[],
            &params,
            &[0, 1, 3, 6, 10_000],
            &crate::error::never,
        )
        .unwrap();
        assert_eq!(sel.candidates, vec![1, 3, 6]);
        let st = stack(&d, &[], &params, &crate::error::never).unwrap();
        for (&k, &b) in sel.candidates.iter().zip(&sel.bic) {
            let np = super::super::nominal::nominal_path(
                &d,
                &[],
                &NominalParams::new(k).unwrap().with_seed(3),
                &crate::error::never,
            )
            .unwrap();
            let ll = np.mixture.score_samples(&st.x).unwrap();
            let n = st.n_points as f64;
            let p = (k - 1) + 3 * k + 6 * k;
            let want = -2.0 * ll.sum() + p as f64 * n.ln();
            assert!((b - want).abs() < 1e-9 * want.abs(), "K={k}: {b} vs {want}");
        }
        let i = (0..3)
            .min_by(|&a, &b| sel.bic[a].partial_cmp(&sel.bic[b]).unwrap())
            .unwrap();
        assert_eq!(sel.n_components, sel.candidates[i]);
        // a curve of this shape needs more than one component
        assert!(sel.n_components > 1);
    }

    #[test]
    fn weights_enter_the_likelihood_and_the_penalty() {
        let d = demos();
        let obs = vec![vec![DVector::from_vec(vec![0.0, 0.0])]; 4];
        let params = NominalParams::new(2)
            .unwrap()
            .with_exclude_radius(0.3)
            .unwrap()
            .with_soft_exclusion(true);
        let sel = select_n_components(&d, &obs, &params, &[2], &crate::error::never).unwrap();
        let st = stack(&d, &obs, &params, &crate::error::never).unwrap();
        let fit = gmm::fit(&st.x, Some(&st.w), params.gmm(), &crate::error::never).unwrap();
        let ll = fit.mixture.score_samples(&st.x).unwrap();
        let s: f64 = ll.iter().zip(&st.w).map(|(l, w)| w * l).sum();
        let wsum: f64 = st.w.iter().sum();
        let want = -2.0 * s + fit.mixture.n_parameters() as f64 * wsum.ln();
        assert!((sel.bic[0] - want).abs() < 1e-9 * want.abs());
        assert!(wsum < st.n_points as f64 - 1.0);
    }

    #[test]
    fn no_usable_candidate_is_an_error() {
        let e = select_n_components(
            &demos(),
            &[],
            &NominalParams::new(2).unwrap(),
            &[0],
            &crate::error::never,
        );
        assert!(
            matches!(e, Err(LfdError::InvalidParameter { ref name, .. }) if name == "candidates")
        );
        let given = crate::gmm::GmmParams::new(2)
            .unwrap()
            .with_weights_init(Some(DVector::from_vec(vec![0.5, 0.5])))
            .unwrap();
        let e = select_n_components(
            &demos(),
            &[],
            &NominalParams::new(2).unwrap().with_gmm(given),
            &[3],
            &crate::error::never,
        );
        assert!(
            matches!(e, Err(LfdError::InvalidParameter { ref name, .. }) if name == "n_components")
        );
    }
}
