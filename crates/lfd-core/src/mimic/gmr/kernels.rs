//! The GMR chunk kernels: for a chunk of at most `QCHUNK` queries, `ln h_k(x)` of every
//! component (`ln pi_k + ln det L^{-1} - d_in/2 ln 2 pi - |L^{-1}(x - mu_I)|^2 / 2`, normalised
//! by log-sum-exp), the conditional means `m_k(x) = mu_O + G_k (x - mu_I)` and their mixture
//! `m(x) = sum_k h_k m_k`, and the covariance `C(x) = sum_k h_k (S_k + (m_k - m)(m_k - m)^T)`.
//! Fixed-size variants for `d_in, d_out <= 3` work on lanes of queries; the AVX-512 / AVX2
//! builds of the same code are chosen at run time (`numeric::simd`). Each chunk reports whether
//! an output is non-finite, for [`super::Gmr::predict`]'s far-query fallback.

// The kernels index several fixed-size arrays with the same loop counters, SIMD-style.
#![allow(clippy::needless_range_loop)]

use nalgebra::DMatrix;

use super::{Gmr, QCHUNK};
use crate::numeric::exp::exp_neg;
#[cfg(target_arch = "x86_64")]
use crate::numeric::simd::has_avx2_fma;
#[cfg(all(target_arch = "x86_64", lfd_avx512))]
use crate::numeric::simd::has_avx512;
use crate::numeric::{lanes, madd, normalise_chunk, store, Lanes, LANES};

impl Gmr {
    /// Rows `c0..c1` into `mean` (`m x d_out`) and `cov` (`m x d_out x d_out`), row-major.
    pub(super) fn predict_chunk(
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
    pub(super) fn predict_chunk_dyn(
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
