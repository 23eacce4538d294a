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
//! The nominal path of the mimic tier, built on this, lives in [`crate::mimic::nominal`].

// The kernels index several fixed-size arrays with the same loop counters, SIMD-style.
#![allow(clippy::needless_range_loop)]

use nalgebra::DMatrix;
use rayon::prelude::*;

use crate::gmm::GaussianMixture;
use crate::numeric::exp::exp_neg;
#[cfg(target_arch = "x86_64")]
use crate::numeric::simd::has_avx2_fma;
#[cfg(all(target_arch = "x86_64", lfd_avx512))]
use crate::numeric::simd::has_avx512;
use crate::numeric::{cholesky_checked, lanes, madd, normalise_chunk, store, Lanes, CHUNK, LANES};
use crate::{LfdError, Result};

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
    pub fn mean_matrix(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.n, self.d_out, &self.mean)
    }
    /// The covariance of query `i`.
    pub fn cov_matrix(&self, i: usize) -> DMatrix<f64> {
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
    /// Output dimensions (the others, in increasing order).
    pub fn out_dims(&self) -> &[usize] {
        &self.out_dims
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

    /// Rows `c0..c1` into `mean` (`m x d_out`) and `cov` (`m x d_out x d_out`), row-major.
    fn predict_chunk(
        &self,
        x: &DMatrix<f64>,
        c0: usize,
        c1: usize,
        mean: &mut [f64],
        cov: &mut [f64],
    ) -> bool {
        #[cfg(target_arch = "x86_64")]
        {
            #[cfg(lfd_avx512)]
            if has_avx512() {
                // SAFETY: the CPU supports AVX-512F and FMA (checked at run time); the function
                // performs only ordinary safe operations, compiled with wider vectors.
                return unsafe { self.predict_chunk_avx512(x, c0, c1, mean, cov) };
            }
            if has_avx2_fma() {
                // SAFETY: as above, for AVX2 and FMA.
                return unsafe { self.predict_chunk_avx2(x, c0, c1, mean, cov) };
            }
        }
        self.predict_chunk_impl::<false>(x, c0, c1, mean, cov)
    }

    #[cfg(all(target_arch = "x86_64", lfd_avx512))]
    #[target_feature(enable = "avx512f,fma")]
    unsafe fn predict_chunk_avx512(
        &self,
        x: &DMatrix<f64>,
        c0: usize,
        c1: usize,
        mean: &mut [f64],
        cov: &mut [f64],
    ) -> bool {
        self.predict_chunk_impl::<true>(x, c0, c1, mean, cov)
    }

    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    unsafe fn predict_chunk_avx2(
        &self,
        x: &DMatrix<f64>,
        c0: usize,
        c1: usize,
        mean: &mut [f64],
        cov: &mut [f64],
    ) -> bool {
        self.predict_chunk_impl::<true>(x, c0, c1, mean, cov)
    }

    #[inline(always)]
    fn predict_chunk_impl<const F: bool>(
        &self,
        x: &DMatrix<f64>,
        c0: usize,
        c1: usize,
        mean: &mut [f64],
        cov: &mut [f64],
    ) -> bool {
        macro_rules! fixed {
            ($($i:literal, $o:literal);*) => {
                match (self.in_dims.len(), self.out_dims.len()) {
                    $(($i, $o) => self.predict_chunk_fixed::<$i, $o, F>(x, c0, c1, mean, cov),)*
                    _ => self.predict_chunk_dyn(x, c0, c1, mean, cov),
                }
            };
        }
        fixed!(1, 1; 1, 2; 1, 3; 2, 1; 2, 2; 2, 3; 3, 1; 3, 2; 3, 3)
    }

    /// `m_k(x)` for a block of lanes (fixed dimensions).
    #[inline(always)]
    fn comp_mean_lanes<const DI: usize, const DO: usize, const F: bool>(
        &self,
        c: usize,
        xv: &[Lanes; DI],
    ) -> [Lanes; DO] {
        let mut mk = [[0.0; LANES]; DO];
        for (a, ma) in mk.iter_mut().enumerate() {
            let mu_o = self.mu_out[c * DO + a];
            for v in ma.iter_mut() {
                *v = mu_o;
            }
            for (bb, xb) in xv.iter().enumerate() {
                let (g, mu) = (
                    self.gain[c * DO * DI + a * DI + bb],
                    self.mu_in[c * DI + bb],
                );
                for t in 0..LANES {
                    ma[t] = madd::<F>(g, xb[t] - mu, ma[t]);
                }
            }
        }
        mk
    }

    /// One chunk for fixed small dimensions: blocks of `LANES` queries held in registers through
    /// all components.
    #[inline(always)]
    fn predict_chunk_fixed<const DI: usize, const DO: usize, const F: bool>(
        &self,
        x: &DMatrix<f64>,
        c0: usize,
        c1: usize,
        mean_out: &mut [f64],
        cov_out: &mut [f64],
    ) -> bool {
        let k = self.k;
        let n = x.nrows();
        let data = x.as_slice();
        let m = c1 - c0;
        let mp = m.div_ceil(LANES) * LANES;
        let nb = (mp / LANES).min(QCHUNK / LANES);
        let mut xb = [[0.0; QCHUNK]; DI];
        for (a, row) in xb.iter_mut().enumerate() {
            let col = &data[a * n + c0..a * n + c1];
            row[..m].copy_from_slice(col);
            let first = col[0];
            row[m..mp].fill(first);
        }
        let mut lp = vec![[0.0; QCHUNK]; k];
        for (c, row) in lp.iter_mut().enumerate() {
            let ln = self.lnorm[c];
            for b in 0..nb {
                let mut q = [0.0; LANES];
                for a in 0..DI {
                    let mut y = [0.0; LANES];
                    for (bb, xr) in xb.iter().enumerate().take(a + 1) {
                        let (mab, mu) = (
                            self.m_in[c * DI * DI + a * DI + bb],
                            self.mu_in[c * DI + bb],
                        );
                        let xv = lanes(xr, b);
                        for t in 0..LANES {
                            y[t] = madd::<F>(mab, xv[t] - mu, y[t]);
                        }
                    }
                    for t in 0..LANES {
                        q[t] = madd::<F>(y[t], y[t], q[t]);
                    }
                }
                let mut o = [0.0; LANES];
                for t in 0..LANES {
                    o[t] = madd::<F>(-0.5, q[t], ln);
                }
                store(row, b, o);
            }
        }
        let mut mx = [0.0; QCHUNK];
        let mut s = [0.0; QCHUNK];
        normalise_chunk::<F>(nb, &mut lp, &mut mx, &mut s);
        let mut poison = [0.0; LANES];
        for b in 0..nb {
            let sb = lanes(&s, b);
            let mut inv = [0.0; LANES];
            for t in 0..LANES {
                inv[t] = 1.0 / sb[t];
            }
            let mut xv = [[0.0; LANES]; DI];
            for a in 0..DI {
                xv[a] = lanes(&xb[a], b);
            }
            // one pass over the components, around the first component's mean m_0 (which keeps
            // the cancellation in sum h e e^T - ebar ebar^T small): e_k = m_k - m_0,
            // mean = m_0 + sum_k h_k e_k, cov = sum_k h_k (S_k + e_k e_k^T) - ebar ebar^T.
            let m0 = self.comp_mean_lanes::<DI, DO, F>(0, &xv);
            let mut ebar = [[0.0; LANES]; DO];
            let mut cv = [[[0.0; LANES]; DO]; DO];
            for (c, row) in lp.iter().enumerate() {
                let e = lanes(row, b);
                let mut h = [0.0; LANES];
                for t in 0..LANES {
                    h[t] = e[t] * inv[t];
                }
                let mut mk = self.comp_mean_lanes::<DI, DO, F>(c, &xv);
                for a in 0..DO {
                    for t in 0..LANES {
                        mk[a][t] -= m0[a][t];
                        ebar[a][t] = madd::<F>(h[t], mk[a][t], ebar[a][t]);
                    }
                }
                for a in 0..DO {
                    for bb in 0..=a {
                        let sab = self.ccov[c * DO * DO + a * DO + bb];
                        for t in 0..LANES {
                            cv[a][bb][t] =
                                madd::<F>(h[t], madd::<F>(mk[a][t], mk[bb][t], sab), cv[a][bb][t]);
                        }
                    }
                }
            }
            let mut mv = [[0.0; LANES]; DO];
            let mut cvv = [[[0.0; LANES]; DO]; DO];
            for a in 0..DO {
                for t in 0..LANES {
                    mv[a][t] = m0[a][t] + ebar[a][t];
                    poison[t] = madd::<F>(mv[a][t], 0.0, poison[t]);
                }
                for bb in 0..=a {
                    for t in 0..LANES {
                        cvv[a][bb][t] = cv[a][bb][t] - ebar[a][t] * ebar[bb][t];
                        poison[t] = madd::<F>(cvv[a][bb][t], 0.0, poison[t]);
                    }
                }
            }
            let lim = (m - b * LANES).min(LANES);
            for t in 0..lim {
                let i = b * LANES + t;
                for a in 0..DO {
                    mean_out[i * DO + a] = mv[a][t];
                    for bb in 0..=a {
                        let v = cvv[a][bb][t];
                        cov_out[i * DO * DO + a * DO + bb] = v;
                        cov_out[i * DO * DO + bb * DO + a] = v;
                    }
                }
            }
        }
        // `v * 0 + ...` stays 0 for finite `v` and becomes NaN for an infinite or NaN one (the
        // padding lanes repeat the chunk's first query, so they add no false alarm).
        poison.iter().any(|p| p.is_nan())
    }

    /// One chunk of queries for any dimensions, structure-of-arrays: every inner loop runs over
    /// the queries of the chunk (contiguous), so that it vectorises.
    fn predict_chunk_dyn(
        &self,
        x: &DMatrix<f64>,
        c0: usize,
        c1: usize,
        mean_out: &mut [f64],
        cov_out: &mut [f64],
    ) -> bool {
        let (k, di, dout) = (self.k, self.in_dims.len(), self.out_dims.len());
        let n = x.nrows();
        let data = x.as_slice();
        let m = c1 - c0;
        let xs: Vec<&[f64]> = (0..di).map(|a| &data[a * n + c0..a * n + c1]).collect();
        // log h_k (unnormalised), then h_k, per component
        let mut lp = vec![[0.0; QCHUNK]; k];
        let mut y = [0.0; QCHUNK];
        let mut q = [0.0; QCHUNK];
        for (c, row) in lp.iter_mut().enumerate() {
            let row = &mut row[..m];
            q[..m].fill(0.0);
            for a in 0..di {
                y[..m].fill(0.0);
                for (b, xb) in xs.iter().enumerate().take(a + 1) {
                    let (mab, mu) = (self.m_in[c * di * di + a * di + b], self.mu_in[c * di + b]);
                    for (yi, xi) in y[..m].iter_mut().zip(xb.iter()) {
                        *yi += mab * (xi - mu);
                    }
                }
                for (qi, yi) in q[..m].iter_mut().zip(&y[..m]) {
                    *qi += yi * yi;
                }
            }
            let ln = self.lnorm[c];
            for (o, qi) in row.iter_mut().zip(&q[..m]) {
                *o = ln - 0.5 * qi;
            }
        }
        let mut mx = [f64::NEG_INFINITY; QCHUNK];
        for row in &lp {
            for (v, l) in mx[..m].iter_mut().zip(&row[..m]) {
                *v = if *l > *v { *l } else { *v };
            }
        }
        let mut s = [0.0; QCHUNK];
        for row in lp.iter_mut() {
            for ((l, v), si) in row[..m].iter_mut().zip(&mx[..m]).zip(s[..m].iter_mut()) {
                let e = exp_neg(*l - *v);
                *l = e;
                *si += e;
            }
        }
        for si in s[..m].iter_mut() {
            *si = 1.0 / *si;
        }
        for row in lp.iter_mut() {
            for (l, si) in row[..m].iter_mut().zip(&s[..m]) {
                *l *= si;
            }
        }
        // component means m_k (kept) and their mixture m = sum_k h_k m_k
        let mut mean = vec![[0.0; QCHUNK]; dout];
        let mut mk = vec![[0.0; QCHUNK]; k * dout];
        for (c, h) in lp.iter().enumerate() {
            for (a, ma) in mean.iter_mut().enumerate() {
                let v = &mut mk[c * dout + a];
                self.comp_mean(&xs, m, c, a, v);
                for ((o, hi), vi) in ma[..m].iter_mut().zip(&h[..m]).zip(&v[..m]) {
                    *o += hi * vi;
                }
            }
        }
        // covariances sum_k h_k (S_k + e_k e_k^T), e_k = m_k - m (lower triangle)
        let mut cov = vec![[0.0; QCHUNK]; dout * dout];
        for (c, h) in lp.iter().enumerate() {
            for a in 0..dout {
                for (v, mv) in mk[c * dout + a][..m].iter_mut().zip(&mean[a][..m]) {
                    *v -= mv;
                }
            }
            for a in 0..dout {
                for b in 0..=a {
                    let sab = self.ccov[c * dout * dout + a * dout + b];
                    let (ea, eb) = (&mk[c * dout + a], &mk[c * dout + b]);
                    for (((o, hi), va), vb) in cov[a * dout + b][..m]
                        .iter_mut()
                        .zip(&h[..m])
                        .zip(&ea[..m])
                        .zip(&eb[..m])
                    {
                        *o += hi * (sab + va * vb);
                    }
                }
            }
        }
        let mut poison = 0.0;
        for i in 0..m {
            for a in 0..dout {
                mean_out[i * dout + a] = mean[a][i];
                poison += mean[a][i] * 0.0;
                for b in 0..=a {
                    let v = cov[a * dout + b][i];
                    poison += v * 0.0;
                    cov_out[i * dout * dout + a * dout + b] = v;
                    cov_out[i * dout * dout + b * dout + a] = v;
                }
            }
        }
        poison.is_nan()
    }

    /// Component `c`'s conditional mean `m_k(x) = mu_O + G (x - mu_I)`, output dimension `a`.
    #[inline(always)]
    fn comp_mean(&self, xs: &[&[f64]], m: usize, c: usize, a: usize, out: &mut [f64; QCHUNK]) {
        let (di, dout) = (self.in_dims.len(), self.out_dims.len());
        out[..m].fill(self.mu_out[c * dout + a]);
        for (b, xb) in xs.iter().enumerate() {
            let (g, mu) = (
                self.gain[c * dout * di + a * di + b],
                self.mu_in[c * di + b],
            );
            for (o, xi) in out[..m].iter_mut().zip(xb.iter()) {
                *o += g * (xi - mu);
            }
        }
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

#[cfg(test)]
mod tests {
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
        let s_ii =
            DMatrix::from_row_slice(2, 2, &[cov[(2, 2)], cov[(2, 0)], cov[(0, 2)], cov[(0, 0)]]);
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
        let g = GmmParams::new(6).unwrap().fit(&x, None).unwrap().mixture;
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
}
