//! Gaussian mixture regression (GMR): a mixture conditioned on some of its dimensions.
//!
//! **GMR** (Calinon's GMM/GMR, the paper's reference [3]; Sung 2004): split every component of a
//! fitted [`GaussianMixture`] into input dimensions `I` and output dimensions `O`,
//!
//! ```text
//! mu_k = [mu_I; mu_O],   Sigma_k = [[S_II, S_IO], [S_OI, S_OO]].
//! ```
//!
//! Given an input `x`, the conditional distribution of the output is the mixture
//! `sum_k h_k(x) N(m_k(x), S_k)` with
//!
//! ```text
//! h_k(x) = pi_k N(x; mu_I, S_II) / sum_l pi_l N(x; mu_I,l, S_II,l)   (in log space)
//! m_k(x) = mu_O + S_OI S_II^{-1} (x - mu_I)
//! S_k    = S_OO - S_OI S_II^{-1} S_IO.
//! ```
//!
//! [`Gmr::predict`] returns its mean `m(x) = sum_k h_k m_k` and covariance
//! `C(x) = sum_k h_k (S_k + (m_k - m)(m_k - m)^T)` (the law of total covariance) for a batch of
//! inputs. With `S_II = L L^T` and `B = L^{-1} S_IO`, the gain is `S_OI S_II^{-1} = B^T L^{-1}` and
//! `S_k = S_OO - B^T B`, symmetric by construction.
//!
//! The nominal path of the mimic tier, built on this, lives in [`crate::nominal`].
//!
//! Files: this one (the types, `Gmr::new`, `Gmr::predict` and the far-query fallback),
//! `kernels.rs` (the chunk kernels: `h_k` in log space, the means and covariances, with
//! AVX-512 / AVX2 variants chosen at run time), `tests.rs`.

use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::gmm::GaussianMixture;
use crate::numeric::{cholesky_checked, CHUNK};
use crate::{LfdError, Result};

mod kernels;
#[cfg(test)]
mod tests;

/// The conditional mean and covariance of a batch of `n` GMR queries.
#[derive(Debug, Clone, PartialEq)]
pub struct Conditional {
    /// Number of queries.
    pub n: usize,
    /// Output dimension `d_out`.
    pub d_out: usize,
    /// Means, row-major `(n, d_out)`.
    pub mean: Vec<f64>,
    /// Covariances, row-major `(n, d_out, d_out)`.
    pub cov: Vec<f64>,
}

impl Conditional {
    /// The means as an `n x d_out` matrix.
    pub(crate) fn mean_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.n, self.d_out, &self.mean)
    }
    /// The covariance of query `i`.
    pub(crate) fn cov_matrix(&self, i: usize) -> DMatrix<f64> {
        let o = self.d_out;
        DMatrix::from_row_slice(o, o, &self.cov[i * o * o..(i + 1) * o * o])
    }
}

/// A mixture prepared for regression on a fixed set of input dimensions.
#[derive(Debug, Clone, PartialEq)]
pub struct Gmr {
    in_dims: Vec<usize>,
    out_dims: Vec<usize>,
    k: usize,
    /// `ln pi_k + ln det L^{-1} - d_in / 2 ln 2 pi` per component.
    lnorm: Vec<f64>,
    /// Input means, `K x d_in`.
    mu_in: Vec<f64>,
    /// `L^{-1}` of `S_II`, `K x d_in x d_in` (lower triangular, row-major).
    m_in: Vec<f64>,
    /// Output means, `K x d_out`.
    mu_out: Vec<f64>,
    /// Gains `S_OI S_II^{-1}`, `K x d_out x d_in`.
    gain: Vec<f64>,
    /// Conditional covariances `S_k`, `K x d_out x d_out`.
    ccov: Vec<f64>,
}

/// Queries per parallel chunk.
const QCHUNK: usize = CHUNK;
/// Query-component pairs below which a batch runs on the caller's thread.
const PAR_MIN_WORK: usize = 32_768;

impl Gmr {
    /// Prepares `mixture` for conditioning on `in_dims` (distinct indices below `d`, at least one
    /// dimension left as output). Fails with [`LfdError::InvalidParameter`] naming `in_dims`.
    pub fn new(mixture: &GaussianMixture, in_dims: &[usize]) -> Result<Self> {
        let d = mixture.dim();
        if in_dims.is_empty() {
            return Err(LfdError::invalid(
                "in_dims",
                "give at least one input dimension",
            ));
        }
        for (a, &i) in in_dims.iter().enumerate() {
            if i >= d {
                return Err(LfdError::invalid(
                    "in_dims",
                    format!("dimension {i} is out of range for a mixture of dimension {d}"),
                ));
            }
            if in_dims[..a].contains(&i) {
                return Err(LfdError::invalid(
                    "in_dims",
                    format!("dimension {i} is repeated"),
                ));
            }
        }
        let out_dims: Vec<usize> = (0..d).filter(|j| !in_dims.contains(j)).collect();
        if out_dims.is_empty() {
            return Err(LfdError::invalid(
                "in_dims",
                "every dimension is an input; leave at least one output dimension",
            ));
        }
        let (di, dout, k) = (in_dims.len(), out_dims.len(), mixture.n_components());
        let mut g = Gmr {
            in_dims: in_dims.to_vec(),
            out_dims: out_dims.clone(),
            k,
            lnorm: vec![0.0; k],
            mu_in: vec![0.0; k * di],
            m_in: vec![0.0; k * di * di],
            mu_out: vec![0.0; k * dout],
            gain: vec![0.0; k * dout * di],
            ccov: vec![0.0; k * dout * dout],
        };
        for c in 0..k {
            let cov = &mixture.covariances()[c];
            let s_ii = DMatrix::from_fn(di, di, |a, b| cov[(in_dims[a], in_dims[b])]);
            let s_io = DMatrix::from_fn(di, dout, |a, b| cov[(in_dims[a], out_dims[b])]);
            let s_oo = DMatrix::from_fn(dout, dout, |a, b| cov[(out_dims[a], out_dims[b])]);
            let l = cholesky_checked(&s_ii)
                .map_err(|r| LfdError::linalg(format!("GMR, input block of component {c}"), r))?;
            let m = l
                .solve_lower_triangular(&DMatrix::identity(di, di))
                .ok_or_else(|| {
                    LfdError::linalg(
                        format!("GMR, input block of component {c}"),
                        "singular factor",
                    )
                })?;
            let b = &m * &s_io; // di x dout
            let gain = b.transpose() * &m; // dout x di
            let s = &s_oo - b.transpose() * &b;
            let mut logdet = 0.0;
            for a in 0..di {
                logdet += m[(a, a)].ln();
                g.mu_in[c * di + a] = mixture.means()[(c, in_dims[a])];
                for bb in 0..=a {
                    g.m_in[c * di * di + a * di + bb] = m[(a, bb)];
                }
            }
            g.lnorm[c] =
                mixture.weights()[c].ln() + logdet - 0.5 * di as f64 * 1.837_877_066_409_345_3;
            for a in 0..dout {
                g.mu_out[c * dout + a] = mixture.means()[(c, out_dims[a])];
                for bb in 0..di {
                    g.gain[c * dout * di + a * di + bb] = gain[(a, bb)];
                }
                for bb in 0..dout {
                    // symmetrise against rounding
                    g.ccov[c * dout * dout + a * dout + bb] = 0.5 * (s[(a, bb)] + s[(bb, a)]);
                }
            }
        }
        Ok(g)
    }

    /// Input dimensions.
    pub fn in_dims(&self) -> &[usize] {
        &self.in_dims
    }

    /// Conditional mean and covariance for every row of `x_in` (`n x d_in`), computed in
    /// parallel over fixed chunks of queries (the result does not depend on the threads).
    pub fn predict(&self, x_in: &DMatrix<f64>) -> Result<Conditional> {
        let di = self.in_dims.len();
        if x_in.ncols() != di {
            return Err(LfdError::shape(
                "X_in",
                format!("(n, {di})"),
                format!("({}, {})", x_in.nrows(), x_in.ncols()),
            ));
        }
        crate::error::check_finite("X_in", x_in.iter())?;
        let n = x_in.nrows();
        let dout = self.out_dims.len();
        let mut mean = vec![0.0; n * dout];
        let mut cov = vec![0.0; n * dout * dout];
        let (sm, sc) = (QCHUNK * dout, QCHUNK * dout * dout);
        // Each chunk reports whether any of its outputs is non-finite (checked in the kernels'
        // registers, so the common all-finite case costs no extra pass over the outputs).
        let one = |(ch, (m, c)): (usize, (&mut [f64], &mut [f64]))| {
            self.predict_chunk(x_in, ch * QCHUNK, ((ch + 1) * QCHUNK).min(n), m, c)
        };
        let bad: Vec<bool> = if n * self.k < PAR_MIN_WORK || rayon::current_num_threads() == 1 {
            // small batches or one thread: stay on the caller's thread (same chunks, same
            // results; a hand-off to the pool costs more than it saves below ~20 us of work)
            mean.chunks_mut(sm)
                .zip(cov.chunks_mut(sc))
                .enumerate()
                .map(one)
                .collect()
        } else {
            mean.par_chunks_mut(sm)
                .zip(cov.par_chunks_mut(sc))
                .enumerate()
                .map(one)
                .collect()
        };
        for (ch, _) in bad.iter().enumerate().filter(|(_, &b)| b) {
            for i in ch * QCHUNK..((ch + 1) * QCHUNK).min(n) {
                let (mr, cr) = (
                    &mut mean[i * dout..(i + 1) * dout],
                    &mut cov[i * dout * dout..(i + 1) * dout * dout],
                );
                if mr.iter().chain(cr.iter()).any(|v| !v.is_finite()) {
                    self.far_row(x_in, i, mr, cr)?;
                }
            }
        }
        Ok(Conditional {
            n,
            d_out: dout,
            mean,
            cov,
        })
    }

    /// The regression at a query so far from every component that all responsibilities
    /// underflow (`0 / 0`): the component(s) nearest in Mahalanobis distance, compared through
    /// `ln` of the distance computed with scaling, take all the weight (shared equally between
    /// exact ties). Fails naming `X_in` if even that overflows.
    fn far_row(&self, x: &DMatrix<f64>, i: usize, mean: &mut [f64], cov: &mut [f64]) -> Result<()> {
        let (k, di, dout) = (self.k, self.in_dims.len(), self.out_dims.len());
        let ln_dist: Vec<f64> = (0..k)
            .map(|c| {
                if self.lnorm[c] == f64::NEG_INFINITY {
                    return f64::INFINITY;
                }
                let y: Vec<f64> = (0..di)
                    .map(|a| {
                        (0..=a)
                            .map(|b| {
                                self.m_in[c * di * di + a * di + b]
                                    * (x[(i, b)] - self.mu_in[c * di + b])
                            })
                            .sum::<f64>()
                    })
                    .collect();
                let big = y.iter().fold(0.0f64, |a, v| a.max(v.abs()));
                if !big.is_finite() {
                    return f64::INFINITY;
                }
                if big == 0.0 {
                    return f64::NEG_INFINITY;
                }
                let s: f64 = y.iter().map(|v| (v / big) * (v / big)).sum();
                2.0 * big.ln() + s.ln()
            })
            .collect();
        let best = ln_dist.iter().cloned().fold(f64::INFINITY, f64::min);
        let near: Vec<usize> = (0..k).filter(|&c| ln_dist[c] == best).collect();
        let h = 1.0 / near.len() as f64;
        let comp_mean = |c: usize, a: usize| -> f64 {
            let mut v = self.mu_out[c * dout + a];
            for b in 0..di {
                v += self.gain[c * dout * di + a * di + b] * (x[(i, b)] - self.mu_in[c * di + b]);
            }
            v
        };
        for (a, m) in mean.iter_mut().enumerate() {
            *m = near.iter().map(|&c| h * comp_mean(c, a)).sum();
        }
        for a in 0..dout {
            for b in 0..dout {
                cov[a * dout + b] = near
                    .iter()
                    .map(|&c| {
                        let (ea, eb) = (comp_mean(c, a) - mean[a], comp_mean(c, b) - mean[b]);
                        h * (self.ccov[c * dout * dout + a * dout + b] + ea * eb)
                    })
                    .sum();
            }
        }
        if best == f64::INFINITY || mean.iter().chain(cov.iter()).any(|v| !v.is_finite()) {
            return Err(LfdError::invalid(
                "X_in",
                format!(
                    "query {i} is too far from every component for double precision (its \
                     regression overflows)"
                ),
            ));
        }
        Ok(())
    }
}

/// Conditions `mixture` on `in_dims` at every row of `x_in`; see [`Gmr`].
pub fn regress(
    mixture: &GaussianMixture,
    in_dims: &[usize],
    x_in: &DMatrix<f64>,
) -> Result<Conditional> {
    Gmr::new(mixture, in_dims)?.predict(x_in)
}
