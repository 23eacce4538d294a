//! Log-sum-exp: `ln sum_k exp(v_k)`, computed as `m + ln sum_k exp(v_k - m)` with
//! `m = max_k v_k`, so that no term overflows and the largest is exactly `exp(0) = 1`.
//!
//! * [`log_sum_exp`] for one slice (the standard library's `exp` and `ln`: error a few ulp of the
//!   result); `-inf` for an empty slice or when every value is `-inf`.
//! * [`normalise_chunk`] for a chunk of samples at once (a mixture's E-step, GMR's weights):
//!   given `lp[k][i] = ln(pi_k N_k(x_i))`, it leaves `mx_i = max_k lp[k][i]`,
//!   `lp[k][i] <- exp(lp[k][i] - mx_i)` and `s_i = sum_k lp[k][i]`, so that
//!   `ln p(x_i) = mx_i + ln s_i` and the posteriors are `lp[k][i] / s_i`. The exponentials are
//!   [`crate::numeric::exp::exp_neg_g`] (relative error below `5e-16`, terms below `exp(-600)`
//!   flushed to 0), so `s_i` is in `[1, K]` to within `K * 5e-16`. A sample whose every `lp` is
//!   `-inf` (or NaN) gives `mx_i = -inf` and NaN in `lp` / `s`: the callers detect it and fall back
//!   to a scaled computation.

use super::exp::exp_neg_g;
use super::simd::{lanes, store, CHUNK, LANES};

/// Numerically stable `ln(sum(exp(v)))`; `-inf` for an empty slice or all `-inf`.
pub(crate) fn log_sum_exp(v: &[f64]) -> f64 {
    let m = v.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return m;
    }
    m + v.iter().map(|x| (x - m).exp()).sum::<f64>().ln()
}

/// Per sample of a chunk the maximum `mx` over the rows of `lp`, then `lp <- exp(lp - mx)` and
/// their sum `s` (see the module docs), over the first `nb` blocks of [`LANES`] samples. Fused
/// multiply-adds in the exponential when `F`.
#[inline(always)]
pub(crate) fn normalise_chunk<const F: bool>(
    nb: usize,
    lp: &mut [[f64; CHUNK]],
    mx: &mut [f64; CHUNK],
    s: &mut [f64; CHUNK],
) {
    let nb = nb.min(CHUNK / LANES);
    *mx = lp[0];
    for row in lp.iter().skip(1) {
        for b in 0..nb {
            let (v, m) = (lanes(row, b), lanes(mx, b));
            let mut o = [0.0; LANES];
            for t in 0..LANES {
                o[t] = if v[t] > m[t] { v[t] } else { m[t] };
            }
            store(mx, b, o);
        }
    }
    *s = [0.0; CHUNK];
    for row in lp.iter_mut() {
        for b in 0..nb {
            let (v, m, mut sb) = (lanes(row, b), lanes(mx, b), lanes(s, b));
            let mut e = [0.0; LANES];
            for t in 0..LANES {
                e[t] = exp_neg_g::<F>(v[t] - m[t]);
                sb[t] += e[t];
            }
            store(row, b, e);
            store(s, b, sb);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_sum_exp_is_stable() {
        let v = [1000.0, 1000.0];
        assert!((log_sum_exp(&v) - (1000.0 + 2f64.ln())).abs() < 1e-12);
        assert_eq!(log_sum_exp(&[]), f64::NEG_INFINITY);
        assert_eq!(log_sum_exp(&[f64::NEG_INFINITY; 3]), f64::NEG_INFINITY);
    }

    #[test]
    fn chunk_normalisation_matches_log_sum_exp() {
        let k = 5;
        let mut lp = vec![[0.0; CHUNK]; k];
        for (c, row) in lp.iter_mut().enumerate() {
            for (i, v) in row.iter_mut().enumerate() {
                *v = -(((i * 7 + c * 13) % 50) as f64) * 3.1 - if c == 2 { 700.0 } else { 0.0 };
            }
        }
        let orig = lp.clone();
        let (mut mx, mut s) = ([0.0; CHUNK], [0.0; CHUNK]);
        normalise_chunk::<false>(CHUNK / LANES, &mut lp, &mut mx, &mut s);
        for i in 0..CHUNK {
            let col: Vec<f64> = orig.iter().map(|r| r[i]).collect();
            let want = log_sum_exp(&col);
            assert!((mx[i] + s[i].ln() - want).abs() < 1e-13 * want.abs().max(1.0));
            let tot: f64 = lp.iter().map(|r| r[i] / s[i]).sum();
            assert!((tot - 1.0).abs() < 1e-15);
        }
    }
}
