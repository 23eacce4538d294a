//! The blocked, vectorised kernels of the mixture: log-densities and the E-step of one chunk.
//!
//! With the per-component factors of [`Prepared`] (means, `M_k = L_k^{-1}` row-major lower
//! triangular, `c_k = ln pi_k + ln det M_k - d/2 ln 2 pi`):
//!
//! ```text
//! lp_ik = c_k - ||M_k (x_i - mu_k)||^2 / 2                       (pass 1)
//! mx_i = max_k lp_ik,  e_ik = exp(lp_ik - mx_i),  s_i = sum_k e_ik (passes 2-3, log-sum-exp)
//! ln p(x_i) = mx_i + ln s_i,  r_ik = e_ik / s_i
//! R_k = sum_i w_i r_ik,  S1_k = sum_i w_i r_ik (x_i - mu_k),
//! S2_k = sum_i w_i r_ik (x_i - mu_k)(x_i - mu_k)^T (upper triangle)
//! ```
//!
//! The statistics are accumulated around the current means (as accurate as a two-pass
//! computation); [`super::em`] turns them into the M-step. Samples are processed in chunks of
//! [`CHUNK`] and blocks of [`LANES`] ([`crate::numeric::simd`]); dimensions up to 8 have
//! specialised unrolled kernels, compiled also with AVX2/AVX-512 and FMA and chosen at run time,
//! larger ones a generic kernel with the same arithmetic (results agree to rounding, `1e-10`
//! relative in the tests). The exponentials and logarithms are [`crate::numeric::exp`]'s
//! (relative errors below `5e-16` and `4e-16`).

// The kernels index several fixed-size arrays with the same loop counters, SIMD-style.
#![allow(clippy::needless_range_loop)]

use nalgebra::{DMatrix, DVector};

use crate::numeric::exp::ln_pos_g;
#[cfg(target_arch = "x86_64")]
use crate::numeric::simd::has_avx2_fma;
#[cfg(all(target_arch = "x86_64", lfd_avx512))]
use crate::numeric::simd::has_avx512;
use crate::numeric::{
    cholesky_checked, lanes, madd, normalise_chunk, per_chunk, store, sum_lanes, Lanes, CHUNK,
    LANES,
};
use crate::{LfdError, Result};

/// Largest dimension with a specialised (unrolled) kernel; larger ones use a generic kernel.
const MAX_FIXED_DIM: usize = 8;
const MAX_STATS: usize = 1 + MAX_FIXED_DIM + MAX_FIXED_DIM * (MAX_FIXED_DIM + 1) / 2;
const LN_2PI: f64 = 1.837_877_066_409_345_3;

/// Per-component quantities used by every density evaluation: the means, the inverse
/// `M_k = L_k^{-1}` of the Cholesky factor of `Sigma_k` (lower triangular, row-major) and
/// `c_k = ln pi_k + ln det M_k - d/2 ln 2 pi`, so that
/// `ln pi_k N(x; mu_k, Sigma_k) = c_k - ||M_k (x - mu_k)||^2 / 2`.
#[derive(Debug, Clone, PartialEq)]
pub(super) struct Prepared {
    pub(super) d: usize,
    pub(super) k: usize,
    pub(super) mu: Vec<f64>,
    pub(super) prec: Vec<f64>,
    pub(super) cst: Vec<f64>,
}

pub(super) fn prepare(
    weights: &DVector<f64>,
    means: &DMatrix<f64>,
    covs: &[DMatrix<f64>],
    context: &dyn Fn(usize) -> String,
    advice: &str,
) -> Result<Prepared> {
    let (k, d) = means.shape();
    let mut mu = vec![0.0; k * d];
    let mut prec = vec![0.0; k * d * d];
    let mut cst = vec![0.0; k];
    for c in 0..k {
        let l = cholesky_checked(&covs[c])
            .map_err(|r| LfdError::linalg(context(c), format!("{r}; {advice}")))?;
        let m = l
            .solve_lower_triangular(&DMatrix::identity(d, d))
            .ok_or_else(|| {
                LfdError::linalg(context(c), format!("singular Cholesky factor; {advice}"))
            })?;
        let mmax = m.amax();
        if !(mmax * mmax * d as f64).is_finite() {
            return Err(LfdError::linalg(
                context(c),
                format!(
                    "the precision (inverse covariance) overflows: the covariance is too close \
                     to singular for double precision; {advice}"
                ),
            ));
        }
        let mut logdet = 0.0;
        for j in 0..d {
            mu[c * d + j] = means[(c, j)];
            logdet += m[(j, j)].ln();
            for l2 in 0..=j {
                prec[c * d * d + j * d + l2] = m[(j, l2)];
            }
        }
        cst[c] = weights[c].ln() + logdet - 0.5 * d as f64 * LN_2PI;
    }
    Ok(Prepared {
        d,
        k,
        mu,
        prec,
        cst,
    })
}

/// Copies rows `c0..c1` of the column-major `x` into `buf` (one row of `CHUNK` per dimension),
/// padding up to a multiple of `LANES` with the first row. Returns the number of blocks of
/// `LANES` samples.
#[inline(always)]
pub(super) fn load_chunk<const D: usize>(
    x: &DMatrix<f64>,
    c0: usize,
    c1: usize,
    buf: &mut [[f64; CHUNK]; D],
) -> usize {
    let n = x.nrows();
    let data = x.as_slice();
    let m = c1 - c0;
    let mp = m.div_ceil(LANES) * LANES;
    for (j, b) in buf.iter_mut().enumerate() {
        let col = &data[j * n + c0..j * n + c1];
        b[..m].copy_from_slice(col);
        let first = col[0];
        for v in b[m..mp].iter_mut() {
            *v = first;
        }
    }
    (mp / LANES).min(CHUNK / LANES)
}

#[inline(always)]
pub(super) fn comp<const D: usize>(p: &Prepared, c: usize) -> ([f64; D], [[f64; D]; D]) {
    let mut mu = [0.0; D];
    let mut m = [[0.0; D]; D];
    for j in 0..D {
        mu[j] = p.mu[c * D + j];
        for l in 0..=j {
            m[j][l] = p.prec[c * D * D + j * D + l];
        }
    }
    (mu, m)
}

/// `x - mu` for a block of lanes, per dimension.
#[inline(always)]
pub(super) fn centred<const D: usize>(
    xb: &[[f64; CHUNK]; D],
    b: usize,
    mu: &[f64; D],
) -> [Lanes; D] {
    let mut dx = [[0.0; LANES]; D];
    for j in 0..D {
        let xj = lanes(&xb[j], b);
        for t in 0..LANES {
            dx[j][t] = xj[t] - mu[j];
        }
    }
    dx
}

/// Pass 1 (fixed `D`): `lp[c][i] = c_k - ||M_k (x_i - mu_k)||^2 / 2`.
#[inline(always)]
pub(super) fn log_prob_fixed<const D: usize, const F: bool>(
    p: &Prepared,
    xb: &[[f64; CHUNK]; D],
    nb: usize,
    lp: &mut [[f64; CHUNK]],
) {
    for (c, out) in lp.iter_mut().enumerate().take(p.k) {
        let (mu, m) = comp::<D>(p, c);
        let cst = p.cst[c];
        for b in 0..nb {
            let dx = centred::<D>(xb, b, &mu);
            let mut q = [0.0; LANES];
            for j in 0..D {
                let mut y = [0.0; LANES];
                for l in 0..=j {
                    for t in 0..LANES {
                        y[t] = madd::<F>(m[j][l], dx[l][t], y[t]);
                    }
                }
                for t in 0..LANES {
                    q[t] = madd::<F>(y[t], y[t], q[t]);
                }
            }
            let mut o = [0.0; LANES];
            for t in 0..LANES {
                o[t] = cst - 0.5 * q[t];
            }
            store(out, b, o);
        }
    }
}

/// Pass 1 for any dimension (rows read from `x` directly). Returns the number of blocks.
pub(super) fn log_prob_dyn(
    p: &Prepared,
    x: &DMatrix<f64>,
    c0: usize,
    c1: usize,
    lp: &mut [[f64; CHUNK]],
) -> usize {
    let (n, d) = (x.nrows(), p.d);
    let data = x.as_slice();
    let m = c1 - c0;
    let mp = m.div_ceil(LANES) * LANES;
    let mut dx = vec![0.0; d];
    for (c, out) in lp.iter_mut().enumerate().take(p.k) {
        for (i, o) in out.iter_mut().enumerate().take(mp) {
            let row = c0 + if i < m { i } else { 0 };
            for j in 0..d {
                dx[j] = data[j * n + row] - p.mu[c * d + j];
            }
            let mut q = 0.0;
            for j in 0..d {
                let mut y = 0.0;
                for (l, dxl) in dx.iter().enumerate().take(j + 1) {
                    y += p.prec[c * d * d + j * d + l] * dxl;
                }
                q += y * y;
            }
            *o = p.cst[c] - 0.5 * q;
        }
    }
    mp / LANES
}

macro_rules! dispatch_dim {
    ($d:expr, $fixed:ident, $dynamic:expr, ($($arg:expr),*)) => {
        match $d {
            1 => $fixed::<1>($($arg),*),
            2 => $fixed::<2>($($arg),*),
            3 => $fixed::<3>($($arg),*),
            4 => $fixed::<4>($($arg),*),
            5 => $fixed::<5>($($arg),*),
            6 => $fixed::<6>($($arg),*),
            7 => $fixed::<7>($($arg),*),
            8 => $fixed::<8>($($arg),*),
            _ => $dynamic,
        }
    };
}

pub(super) fn log_prob_chunk_fixed<const D: usize>(
    p: &Prepared,
    x: &DMatrix<f64>,
    c0: usize,
    c1: usize,
    lp: &mut [[f64; CHUNK]],
) -> usize {
    let mut xb = [[0.0; CHUNK]; D];
    let nb = load_chunk::<D>(x, c0, c1, &mut xb);
    log_prob_fixed::<D, false>(p, &xb, nb, lp);
    nb
}

/// Weighted log-probabilities of rows `c0..c1` into `lp` (one row of `CHUNK` per component);
/// returns the number of blocks of `LANES` samples.
pub(super) fn log_prob_chunk(
    p: &Prepared,
    x: &DMatrix<f64>,
    c0: usize,
    c1: usize,
    lp: &mut [[f64; CHUNK]],
) -> usize {
    dispatch_dim!(
        p.d,
        log_prob_chunk_fixed,
        log_prob_dyn(p, x, c0, c1, lp),
        (p, x, c0, c1, lp)
    )
}

/// Number of statistics per component: `R`, `S1` (d) and the upper triangle of `S2`.
pub(super) const fn n_stats(d: usize) -> usize {
    1 + d + d * (d + 1) / 2
}

/// `inv_i = w_i / s_i` (0 for the padding) and `sum_i w_i (mx_i + ln s_i)`.
#[inline(always)]
pub(super) fn weights_and_ll<const F: bool>(
    w: Option<&[f64]>,
    c0: usize,
    c1: usize,
    nb: usize,
    mx: &[f64; CHUNK],
    s: &[f64; CHUNK],
    inv: &mut [f64; CHUNK],
) -> f64 {
    let m = c1 - c0;
    let mut wb = [0.0; CHUNK];
    match w {
        Some(w) => wb[..m].copy_from_slice(&w[c0..c1]),
        None => wb[..m].fill(1.0),
    }
    let mut ll = [0.0; LANES];
    for b in 0..nb.min(CHUNK / LANES) {
        let (sb, mb, wv) = (lanes(s, b), lanes(mx, b), lanes(&wb, b));
        let mut o = [0.0; LANES];
        for t in 0..LANES {
            o[t] = wv[t] / sb[t];
            ll[t] = madd::<F>(wv[t], mb[t] + ln_pos_g::<F>(sb[t]), ll[t]);
        }
        store(inv, b, o);
    }
    sum_lanes(&ll)
}

/// The E-step of one chunk and its sufficient statistics around the current means:
/// `[sum w ln p, then per component R, S1 (d), S2 (upper triangle)]`.
#[inline(always)]
pub(super) fn estep_chunk_fixed_impl<const D: usize, const F: bool>(
    p: &Prepared,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    c0: usize,
    c1: usize,
) -> Vec<f64> {
    let k = p.k;
    let ns = n_stats(D);
    let mut xb = [[0.0; CHUNK]; D];
    let nb = load_chunk::<D>(x, c0, c1, &mut xb);
    let mut lp = vec![[0.0; CHUNK]; k];
    log_prob_fixed::<D, F>(p, &xb, nb, &mut lp);
    let mut mx = [0.0; CHUNK];
    let mut s = [0.0; CHUNK];
    normalise_chunk::<F>(nb, &mut lp, &mut mx, &mut s);
    let mut inv = [0.0; CHUNK];
    let mut out = vec![0.0; 1 + k * ns];
    out[0] = weights_and_ll::<F>(w, c0, c1, nb, &mx, &s, &mut inv);

    for (c, e) in lp.iter().enumerate() {
        let (mu, _) = comp::<D>(p, c);
        let mut acc = [[0.0; LANES]; MAX_STATS];
        for b in 0..nb {
            let (eb, ib) = (lanes(e, b), lanes(&inv, b));
            let mut r = [0.0; LANES];
            for t in 0..LANES {
                r[t] = eb[t] * ib[t];
            }
            let dx = centred::<D>(&xb, b, &mu);
            for t in 0..LANES {
                acc[0][t] += r[t];
            }
            for j in 0..D {
                for t in 0..LANES {
                    acc[1 + j][t] = madd::<F>(r[t], dx[j][t], acc[1 + j][t]);
                }
            }
            let mut st = 1 + D;
            for j in 0..D {
                let mut rdj = [0.0; LANES];
                for t in 0..LANES {
                    rdj[t] = r[t] * dx[j][t];
                }
                for dxl in dx.iter().skip(j) {
                    for t in 0..LANES {
                        acc[st][t] = madd::<F>(rdj[t], dxl[t], acc[st][t]);
                    }
                    st += 1;
                }
            }
        }
        let o = &mut out[1 + c * ns..1 + (c + 1) * ns];
        for (t, ot) in o.iter_mut().enumerate() {
            let a = &acc[t];
            *ot = sum_lanes(a);
        }
    }
    out
}

pub(super) fn estep_chunk_fixed<const D: usize>(
    p: &Prepared,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    c0: usize,
    c1: usize,
) -> Vec<f64> {
    #[cfg(target_arch = "x86_64")]
    {
        #[cfg(lfd_avx512)]
        if has_avx512() {
            // SAFETY: as below, for AVX-512F.
            return unsafe { estep_chunk_avx512::<D>(p, x, w, c0, c1) };
        }
        if has_avx2_fma() {
            // SAFETY: the CPU supports AVX2 and FMA (checked at run time). The function performs
            // only ordinary safe operations, compiled with wider vectors and fused multiply-adds.
            return unsafe { estep_chunk_avx2::<D>(p, x, w, c0, c1) };
        }
    }
    estep_chunk_fixed_impl::<D, false>(p, x, w, c0, c1)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
pub(super) unsafe fn estep_chunk_avx2<const D: usize>(
    p: &Prepared,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    c0: usize,
    c1: usize,
) -> Vec<f64> {
    estep_chunk_fixed_impl::<D, true>(p, x, w, c0, c1)
}

#[cfg(all(target_arch = "x86_64", lfd_avx512))]
#[target_feature(enable = "avx512f,fma")]
pub(super) unsafe fn estep_chunk_avx512<const D: usize>(
    p: &Prepared,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    c0: usize,
    c1: usize,
) -> Vec<f64> {
    estep_chunk_fixed_impl::<D, true>(p, x, w, c0, c1)
}

/// The E-step of one chunk for any dimension (straightforward loops, the same arithmetic).
pub(super) fn estep_chunk_dyn(
    p: &Prepared,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    c0: usize,
    c1: usize,
) -> Vec<f64> {
    let (k, d, n) = (p.k, p.d, x.nrows());
    let ns = n_stats(d);
    let data = x.as_slice();
    let m = c1 - c0;
    let mut lp = vec![[0.0; CHUNK]; k];
    let nb = log_prob_dyn(p, x, c0, c1, &mut lp);
    let mut mx = [0.0; CHUNK];
    let mut s = [0.0; CHUNK];
    normalise_chunk::<false>(nb, &mut lp, &mut mx, &mut s);
    let mut inv = [0.0; CHUNK];
    let mut out = vec![0.0; 1 + k * ns];
    out[0] = weights_and_ll::<false>(w, c0, c1, nb, &mx, &s, &mut inv);
    let mut dx = vec![0.0; d];
    for (c, e) in lp.iter().enumerate() {
        let mut acc = vec![[0.0; LANES]; ns];
        for i in 0..nb * LANES {
            let row = c0 + if i < m { i } else { 0 };
            let r = e[i] * inv[i];
            for j in 0..d {
                dx[j] = data[j * n + row] - p.mu[c * d + j];
            }
            let lane = i % LANES;
            acc[0][lane] += r;
            for j in 0..d {
                acc[1 + j][lane] += r * dx[j];
            }
            let mut t = 1 + d;
            for j in 0..d {
                let rdj = r * dx[j];
                for dxl in &dx[j..] {
                    acc[t][lane] += rdj * dxl;
                    t += 1;
                }
            }
        }
        for t in 0..ns {
            let a = &acc[t];
            out[1 + c * ns + t] = sum_lanes(a);
        }
    }
    out
}

/// The E-step over all samples: `(sum_i w_i ln p(x_i), statistics per component)`, reduced in
/// chunk order. `force_dyn` selects the generic kernel (for tests).
pub(super) fn estep(
    p: &Prepared,
    x: &DMatrix<f64>,
    w: Option<&[f64]>,
    force_dyn: bool,
    cancel: crate::error::Cancel<'_>,
) -> (f64, Vec<f64>) {
    let n = x.nrows();
    let chunks = per_chunk(n, |c0, c1| {
        // One poll per ESTEP_POLL chunks; a cancelled E-step returns partial statistics, which
        // the caller discards (it polls again right after).
        if (c0 / CHUNK).is_multiple_of(ESTEP_POLL) && cancel() {
            return Vec::new();
        }
        if force_dyn {
            estep_chunk_dyn(p, x, w, c0, c1)
        } else {
            dispatch_dim!(
                p.d,
                estep_chunk_fixed,
                estep_chunk_dyn(p, x, w, c0, c1),
                (p, x, w, c0, c1)
            )
        }
    });
    let mut tot = vec![0.0; 1 + p.k * n_stats(p.d)];
    for ch in &chunks {
        for (t, v) in tot.iter_mut().zip(ch) {
            *t += v;
        }
    }
    let ll = tot[0];
    tot.remove(0);
    (ll, tot)
}

/// The E-step polls its cancellation hook once every this many chunks of [`CHUNK`] samples.
pub(super) const ESTEP_POLL: usize = 64;
