//! Weighted k-means: k-means++ seeding followed by Lloyd iterations.
//!
//! This is the first half of the mimic tier's "k-means initialisation" of the Gaussian mixture
//! (Ghalamzan et al. 2015, Sec. III: "K = 4 components initialized by k-means clustering"): the
//! hard labels found here are turned into initial weights, means and covariances by one M-step
//! in [`crate::gmm`].
//!
//! * **Seeding** (Arthur and Vassilvitskii 2007, greedy variant): the first centre is a point drawn
//!   with probability proportional to its sample weight `w_i`; every further centre is the best of
//!   `2 + floor(ln K)` candidates drawn with probability proportional to `w_i D_i^2` (`D_i` the
//!   distance to the nearest centre chosen so far), "best" meaning the lowest potential
//!   `sum_i w_i D_i^2` once the candidate is added.
//! * **Lloyd iterations**: assign each point to its nearest centre, move each centre to the
//!   weighted mean of its points; stop when the squared centre shift summed over the centres is at
//!   most `tol * mean_j Var_w(x_j)` (scikit-learn's convention) or when no label changes. A
//!   cluster that loses all its weight is moved to the positive-weight point farthest from its
//!   centre.
//!
//! Points with weight 0 are assigned a label but never chosen as centres and never move one.
//! Every random choice comes from a [`SplitMix64`] seeded by [`KMeansParams::seed`].

use nalgebra::DMatrix;

use crate::mimic::input::{check_points, check_weights};
use crate::numeric::SplitMix64;
use crate::{LfdError, Result};

/// Validated k-means parameters.
///
/// Defaults (set in [`KMeansParams::new`]): `max_iter = 300`, `tol = 1e-4`, `seed = 0`.
#[derive(Debug, Clone, PartialEq)]
pub struct KMeansParams {
    n_clusters: usize,
    max_iter: usize,
    tol: f64,
    seed: u64,
}

impl KMeansParams {
    /// Parameters for `n_clusters >= 1` clusters with the defaults above.
    pub fn new(n_clusters: usize) -> Result<Self> {
        crate::error::check_at_least("n_clusters", n_clusters, 1)?;
        Ok(KMeansParams {
            n_clusters,
            max_iter: 300,
            tol: 1e-4,
            seed: 0,
        })
    }

    /// Maximum number of Lloyd iterations (at least 1).
    pub fn with_max_iter(mut self, max_iter: usize) -> Result<Self> {
        crate::error::check_at_least("max_iter", max_iter, 1)?;
        self.max_iter = max_iter;
        Ok(self)
    }

    /// Relative tolerance on the squared centre shift (finite, `>= 0`).
    pub fn with_tol(mut self, tol: f64) -> Result<Self> {
        crate::error::check_non_negative("tol", tol)?;
        self.tol = tol;
        Ok(self)
    }

    /// Seed of the random generator used by the seeding.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }
}

/// The result of [`kmeans`].
#[derive(Debug, Clone, PartialEq)]
pub struct KMeans {
    /// Cluster centres, `(K, d)`.
    pub centers: DMatrix<f64>,
    /// Label of every point (index of its nearest centre), length `n`.
    pub labels: Vec<usize>,
    /// `sum_i w_i ||x_i - c_{label_i}||^2`.
    pub inertia: f64,
    /// Lloyd iterations performed.
    pub n_iter: usize,
    /// Whether the stopping criterion was met before `max_iter`.
    pub converged: bool,
}

#[inline]
fn sq_dist_to(x: &DMatrix<f64>, i: usize, c: &[f64]) -> f64 {
    let n = x.nrows();
    let data = x.as_slice();
    let mut s = 0.0;
    for (j, cj) in c.iter().enumerate() {
        let dv = data[j * n + i] - cj;
        s += dv * dv;
    }
    s
}

fn row(x: &DMatrix<f64>, i: usize) -> Vec<f64> {
    (0..x.ncols()).map(|j| x[(i, j)]).collect()
}

/// Index `i` with `cum[i-1] <= u < cum[i]` for a non-decreasing cumulative sum (the last index
/// with positive mass if rounding puts `u` past the end).
fn draw_index(cum: &[f64], u: f64) -> usize {
    let idx = cum.partition_point(|&c| c <= u);
    if idx < cum.len() {
        return idx;
    }
    // u at or past the total because of rounding: the last point with positive mass
    let total = cum[cum.len() - 1];
    cum.partition_point(|&c| c < total).min(cum.len() - 1)
}

/// Checks `x` and the weights (polling `cancel` between blocks of values) and returns the
/// weights (1 by default).
fn check_inputs(
    x: &DMatrix<f64>,
    weights: Option<&[f64]>,
    k: usize,
    cancel: crate::error::Cancel<'_>,
) -> Result<Vec<f64>> {
    check_points(x, cancel)?;
    let n = x.nrows();
    let w = check_weights(n, weights, cancel)?.unwrap_or_else(|| vec![1.0; n]);
    let n_pos = w.iter().filter(|&&v| v > 0.0).count();
    if n_pos < k {
        return Err(LfdError::invalid(
            "n_clusters",
            format!("{k} clusters need at least {k} points with positive weight, got {n_pos}"),
        ));
    }
    Ok(w)
}

/// k-means++ seeding: indices of the `k` chosen points (in the order chosen).
///
/// `cancel` is polled before every candidate's pass over the points (`k (2 + ln k)` passes in
/// all: seconds for millions of points). Fails with [`LfdError::InvalidParameter`] (naming
/// `n_clusters`) when the points of positive weight have fewer than `k` distinct positions.
pub fn kmeans_plusplus(
    x: &DMatrix<f64>,
    weights: Option<&[f64]>,
    k: usize,
    rng: &mut SplitMix64,
    cancel: crate::error::Cancel<'_>,
) -> Result<Vec<usize>> {
    if k < 1 {
        return Err(LfdError::invalid("n_clusters", "must be at least 1"));
    }
    let w = check_inputs(x, weights, k, cancel)?;
    let n = x.nrows();
    let n_trials = 2 + (k as f64).ln().floor() as usize;
    let mut cum = vec![0.0; n];
    let cumulate = |cum: &mut [f64], mass: &dyn Fn(usize) -> f64| {
        let mut acc = 0.0;
        for (i, c) in cum.iter_mut().enumerate() {
            acc += mass(i);
            *c = acc;
        }
        acc
    };
    cumulate(&mut cum, &|i| w[i]);
    crate::error::poll(cancel)?;
    let first = draw_index(&cum, rng.next_f64() * cum[n - 1]);

    let mut chosen = vec![first];
    let c0 = row(x, first);
    let mut d2: Vec<f64> = (0..n).map(|i| sq_dist_to(x, i, &c0)).collect();
    crate::error::poll(cancel)?;
    let mut cand_d2 = vec![0.0; n];
    let mut best_d2 = vec![0.0; n];
    while chosen.len() < k {
        let total = cumulate(&mut cum, &|i| w[i] * d2[i]);
        if total.is_nan() || total <= 0.0 {
            return Err(LfdError::invalid(
                "n_clusters",
                format!(
                    "the points with positive weight have only {} distinct positions, fewer than the {k} \
                     clusters (degenerate data); lower n_clusters/n_components",
                    chosen.len()
                ),
            ));
        }
        let mut best: Option<(usize, f64)> = None;
        for _ in 0..n_trials {
            crate::error::poll(cancel)?;
            let cand = draw_index(&cum, rng.next_f64() * total);
            let c = row(x, cand);
            let mut pot = 0.0;
            for i in 0..n {
                if i % crate::error::POLL_ROWS == 0 {
                    crate::error::poll(cancel)?;
                }
                let v = d2[i].min(sq_dist_to(x, i, &c));
                cand_d2[i] = v;
                pot += w[i] * v;
            }
            let better = match best {
                None => true,
                Some((_, p)) => pot < p,
            };
            if better {
                best = Some((cand, pot));
                std::mem::swap(&mut best_d2, &mut cand_d2);
            }
        }
        let (idx, _) = best.expect("n_trials >= 2");
        chosen.push(idx);
        std::mem::swap(&mut d2, &mut best_d2);
    }
    Ok(chosen)
}

/// Assigns every point to its nearest centre (`labels`, squared distance in `d2`), polling
/// `cancel` every [`crate::error::POLL_ROWS`] points; whether a label changed.
fn assign(
    x: &DMatrix<f64>,
    centers: &DMatrix<f64>,
    labels: &mut [usize],
    d2: &mut [f64],
    cancel: crate::error::Cancel<'_>,
) -> Result<bool> {
    let (n, d) = x.shape();
    let k = centers.nrows();
    let data = x.as_slice();
    let cdata = centers.as_slice();
    let mut changed = false;
    for i in 0..n {
        if i % crate::error::POLL_ROWS == 0 {
            crate::error::poll(cancel)?;
        }
        let mut best = (0usize, f64::INFINITY);
        for c in 0..k {
            let mut s = 0.0;
            for j in 0..d {
                let dv = data[j * n + i] - cdata[j * k + c];
                s += dv * dv;
            }
            if s < best.1 {
                best = (c, s);
            }
        }
        if labels[i] != best.0 {
            changed = true;
            labels[i] = best.0;
        }
        d2[i] = best.1;
    }
    Ok(changed)
}

/// Weighted k-means (k-means++ seeding, then Lloyd iterations), see the module docs.
///
/// `x` is `(n, d)`, one point per row; `weights` (length `n`, finite, `>= 0`, not all 0) default
/// to 1; `cancel` is polled in the seeding (see [`kmeans_plusplus`]) and before every Lloyd
/// iteration. Fails on non-finite input, bad shapes, or fewer distinct positive-weight points
/// than clusters.
pub fn kmeans(
    x: &DMatrix<f64>,
    weights: Option<&[f64]>,
    params: &KMeansParams,
    cancel: crate::error::Cancel<'_>,
) -> Result<KMeans> {
    let k = params.n_clusters;
    let w = check_inputs(x, weights, k, cancel)?;
    let (n, d) = x.shape();

    let mut rng = SplitMix64::new(params.seed);
    let seeds = kmeans_plusplus(x, Some(&w), k, &mut rng, cancel)?;

    let mut centers = DMatrix::from_fn(k, d, |c, j| x[(seeds[c], j)]);

    // tolerance relative to the mean weighted variance of the features
    let wsum: f64 = w.iter().sum();
    let mut mean_var = 0.0;
    for j in 0..d {
        crate::error::poll(cancel)?;
        let col = x.column(j);
        let m = col.iter().zip(&w).map(|(v, wi)| v * wi).sum::<f64>() / wsum;
        mean_var += col
            .iter()
            .zip(&w)
            .map(|(v, wi)| wi * (v - m) * (v - m))
            .sum::<f64>()
            / wsum;
    }
    let tol = params.tol * mean_var / d as f64;
    crate::error::poll(cancel)?;

    let mut labels = vec![usize::MAX; n];
    let mut d2 = vec![0.0; n];
    let mut converged = false;
    let mut n_iter = 0;
    for it in 1..=params.max_iter {
        crate::error::poll(cancel)?;
        n_iter = it;
        let changed = assign(x, &centers, &mut labels, &mut d2, cancel)?;

        if !changed && it > 1 {
            converged = true;
            break;
        }
        // weighted means of the clusters
        let mut sums = DMatrix::<f64>::zeros(k, d);
        let mut mass = vec![0.0; k];
        for i in 0..n {
            if i % crate::error::POLL_ROWS == 0 {
                crate::error::poll(cancel)?;
            }
            let c = labels[i];
            mass[c] += w[i];
            for j in 0..d {
                sums[(c, j)] += w[i] * x[(i, j)];
            }
        }
        let mut new_centers = centers.clone();
        let mut taken: Vec<usize> = Vec::new();
        for c in 0..k {
            if mass[c] > 0.0 {
                for j in 0..d {
                    new_centers[(c, j)] = sums[(c, j)] / mass[c];
                }
            } else {
                // empty cluster: move it to the positive-weight point farthest from its centre
                let far = (0..n)
                    .filter(|&i| w[i] > 0.0 && !taken.contains(&i))
                    .max_by(|&a, &b| d2[a].total_cmp(&d2[b]).then(b.cmp(&a)));
                if let Some(i) = far {
                    taken.push(i);
                    for j in 0..d {
                        new_centers[(c, j)] = x[(i, j)];
                    }
                }
            }
        }
        let shift: f64 = (&new_centers - &centers).iter().map(|v| v * v).sum();

        centers = new_centers;
        if shift <= tol {
            converged = true;
            break;
        }
    }
    assign(x, &centers, &mut labels, &mut d2, cancel)?;
    let inertia = d2.iter().zip(&w).map(|(v, wi)| v * wi).sum();

    Ok(KMeans {
        centers,
        labels,
        inertia,
        n_iter,
        converged,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn blobs(seed: u64, per: usize, centres: &[[f64; 2]], sd: f64) -> DMatrix<f64> {
        let mut rng = SplitMix64::new(seed);
        let n = per * centres.len();
        let mut x = DMatrix::zeros(n, 2);
        for (c, ctr) in centres.iter().enumerate() {
            for r in 0..per {
                let i = c * per + r;
                x[(i, 0)] = ctr[0] + sd * rng.next_normal();
                x[(i, 1)] = ctr[1] + sd * rng.next_normal();
            }
        }
        x
    }

    #[test]
    fn finds_separated_blobs() {
        let centres = [[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]];
        let x = blobs(1, 50, &centres, 0.5);
        let km = kmeans(
            &x,
            None,
            &KMeansParams::new(3).unwrap(),
            &crate::error::never,
        )
        .unwrap();
        assert!(km.converged);
        // every blob is one cluster
        for c in 0..3 {
            let l = km.labels[c * 50];
            assert!(km.labels[c * 50..(c + 1) * 50].iter().all(|&v| v == l));
        }
        // centres are the blob means
        for c in 0..3 {
            let l = km.labels[c * 50];
            for j in 0..2 {
                let m: f64 = (0..50).map(|r| x[(c * 50 + r, j)]).sum::<f64>() / 50.0;
                assert!((km.centers[(l, j)] - m).abs() < 1e-12);
            }
        }
        let inertia: f64 = (0..x.nrows())
            .map(|i| {
                let l = km.labels[i];
                (0..2)
                    .map(|j| (x[(i, j)] - km.centers[(l, j)]).powi(2))
                    .sum::<f64>()
            })
            .sum();
        assert!((km.inertia - inertia).abs() < 1e-9 * inertia);
    }

    #[test]
    fn zero_weight_points_never_become_centres() {
        let centres = [[0.0, 0.0], [10.0, 0.0]];
        let mut x = blobs(2, 40, &centres, 0.5);
        // one far outlier with weight 0
        x = x.insert_row(80, 0.0);
        x[(80, 0)] = 1000.0;
        x[(80, 1)] = 1000.0;
        let mut w = vec![1.0; 81];
        w[80] = 0.0;
        for seed in 0..20 {
            let km = kmeans(
                &x,
                Some(&w),
                &KMeansParams::new(2).unwrap().with_seed(seed),
                &crate::error::never,
            )
            .unwrap();
            assert!(km.centers.iter().all(|v| v.abs() < 20.0));
        }
    }

    #[test]
    fn deterministic_given_seed() {
        let x = blobs(
            3,
            30,
            &[[0.0, 0.0], [3.0, 0.0], [0.0, 3.0], [3.0, 3.0]],
            1.0,
        );
        let p = KMeansParams::new(4).unwrap().with_seed(42);
        assert_eq!(
            kmeans(&x, None, &p, &crate::error::never).unwrap(),
            kmeans(&x, None, &p, &crate::error::never).unwrap()
        );
    }

    #[test]
    fn degenerate_and_bad_inputs() {
        let x = DMatrix::from_element(10, 2, 1.0);
        let e = kmeans(
            &x,
            None,
            &KMeansParams::new(2).unwrap(),
            &crate::error::never,
        )
        .unwrap_err();
        assert!(matches!(e, LfdError::InvalidParameter { ref name, .. } if name == "n_clusters"));
        let mut x = blobs(4, 5, &[[0.0, 0.0]], 1.0);
        let e = kmeans(
            &x,
            None,
            &KMeansParams::new(6).unwrap(),
            &crate::error::never,
        )
        .unwrap_err();
        assert!(matches!(e, LfdError::InvalidParameter { ref name, .. } if name == "n_clusters"));
        let e = kmeans(
            &x,
            Some(&[0.0; 5]),
            &KMeansParams::new(1).unwrap(),
            &crate::error::never,
        )
        .unwrap_err();
        assert!(
            matches!(e, LfdError::InvalidParameter { ref name, .. } if name == "sample_weight")
        );
        x[(0, 0)] = f64::NAN;
        assert!(matches!(
            kmeans(
                &x,
                None,
                &KMeansParams::new(1).unwrap(),
                &crate::error::never
            ),
            Err(LfdError::NonFinite { .. })
        ));
        assert!(KMeansParams::new(0).is_err());
        assert!(KMeansParams::new(1).unwrap().with_tol(-1.0).is_err());
    }
}
