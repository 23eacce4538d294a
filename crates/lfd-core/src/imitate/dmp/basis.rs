//! The phase and the Gaussian basis that carries the learnt forcing term.
//!
//! ```text
//! canonical system   tau * ds/dt = -alpha_s * s,  s(0) = 1,  so  s(t) = exp(-alpha_s t / tau)
//! basis              psi_i(s) = exp(-h_i (s - c_i)^2)
//! forcing            F(s) = s * sum_i psi_i(s) w_i / sum_i psi_i(s)
//! ```
//!
//! The phase is integrated in closed form. Centres `c_i = exp(-alpha_s i / (n - 1))` are the
//! phases of `n_basis` equally spaced times in `[0, tau]`; widths follow from `overlap` (each
//! Gaussian has the value `overlap` at its neighbour's centre:
//! `h_i = -ln(overlap) / (c_{i+1} - c_i)^2`, the last copying its neighbour's) unless given.
//! The normalised activations are evaluated stably for any widths (exponents shifted by their
//! minimum) and truncated where they fall below `exp(-40)` of the largest.

use super::{Dmp, DmpParams, CANCEL_STEPS};
use crate::numeric::exp_neg;
use crate::{LfdError, Result};

/// Basis activations whose exponent exceeds the smallest one by more than this contribute less
/// than `exp(-40) ~ 4e-18` relative to the largest and are skipped.
pub(super) const EXP_CUTOFF: f64 = 40.0;

/// The phase `s(t) = exp(-alpha_s t / tau)`.
#[inline(always)]
pub(super) fn phase(alpha_s: f64, t: f64, tau: f64) -> f64 {
    exp_neg(-(alpha_s * t / tau))
}

impl Dmp {
    /// The phase `s(t) = exp(-alpha_s t / tau)` at the times `t`, `tau` the `duration` (default:
    /// the demonstration's). `t` must be finite and `duration` finite and > 0; an error naming `t`
    /// when `-alpha_s t / tau` overflows (a negative `t` with a tiny duration).
    pub fn phase(&self, t: &[f64], duration: Option<f64>) -> Result<Vec<f64>> {
        let tau = match duration {
            Some(d) => crate::error::check_positive("duration", d)?,
            None => self.duration(),
        };
        crate::error::check_finite("t", t)?;
        let s: Vec<f64> = t
            .iter()
            .map(|&t| phase(self.params.alpha_s, t, tau))
            .collect();
        match t.iter().zip(&s).find(|(_, s)| !s.is_finite()) {
            Some((t, _)) => Err(LfdError::invalid(
                "t` / `duration",
                format!(
                    "the phase exp(-alpha_s t / duration) overflows at t = {t:?}, duration = \
                     {tau:?} (give t >= 0 or a longer duration)"
                ),
            )),
            None => Ok(s),
        }
    }
}

impl DmpParams {
    /// Basis centres `c_i = exp(-alpha_s i / (n - 1))` (`[1]` for one basis function).
    pub fn centers(&self) -> Vec<f64> {
        let n = self.n_basis;
        if n == 1 {
            return vec![1.0];
        }
        (0..n)
            .map(|i| (-self.alpha_s * i as f64 / (n - 1) as f64).exp())
            .collect()
    }

    /// Basis widths: the explicit ones, or from `overlap` (1 for a single basis function, whose
    /// normalised activation is 1 whatever its width).
    pub fn basis_widths(&self) -> Vec<f64> {
        if let Some(w) = &self.widths {
            return w.clone();
        }
        let c = self.centers();
        let n = c.len();
        if n == 1 {
            return vec![1.0];
        }
        let lo = -self.overlap.ln();
        let mut h: Vec<f64> = (0..n - 1).map(|i| lo / (c[i + 1] - c[i]).powi(2)).collect();
        h.push(h[n - 2]);
        h
    }
}

/// Gaussian basis functions in phase, evaluated normalised and truncated (see [`EXP_CUTOFF`]).
#[derive(Debug, Clone)]
pub(super) struct Basis {
    pub(super) c: Vec<f64>,
    pub(super) h: Vec<f64>,
}

impl Basis {
    /// Writes `psi_i(s) / sum_j psi_j(s)` into `out[lo..hi]` and returns that index range, which
    /// holds every non-negligible activation (the rest of `out` is left as it was: callers read
    /// only `lo..hi`). Stable for any widths: the
    /// exponents are shifted by their minimum (log-sum-exp).
    #[allow(clippy::needless_range_loop)]
    pub(super) fn normalised(&self, s: f64, e: &mut [f64], out: &mut [f64]) -> (usize, usize) {
        let n = self.c.len();
        // Exponents (a vectorisable loop), then their minimum.
        for ((ei, &c), &h) in e.iter_mut().zip(&self.c).zip(&self.h) {
            let d = s - c;
            *ei = h * d * d;
        }
        let emin = e[..n].iter().cloned().fold(f64::INFINITY, f64::min);
        if !emin.is_finite() {
            // s so far from every centre that every exponent overflows: the nearest basis
            // function (in h_i (s - c_i)^2, compared without squaring) takes all the weight.
            let near = (0..n)
                .map(|i| (i, self.h[i].sqrt() * (s - self.c[i]).abs()))
                .fold((0, f64::INFINITY), |a, b| if b.1 < a.1 { b } else { a })
                .0;
            out[near] = 1.0;
            return (near, near + 1);
        }
        // The contiguous index range holding every activation within the cut-off.
        let lim = emin + EXP_CUTOFF;
        let lo = e[..n].iter().position(|&v| v <= lim).unwrap_or(0);
        let hi = n - e[..n].iter().rev().position(|&v| v <= lim).unwrap_or(0);
        // Inside the range a few activations may still lie beyond the cut-off (explicit
        // widths): they are set to zero like those outside it. No reduction in this loop, so
        // that it vectorises.
        for (o, &ei) in out[lo..hi].iter_mut().zip(&e[lo..hi]) {
            let x = ei - emin;
            *o = if x <= EXP_CUTOFF { exp_neg(-x) } else { 0.0 };
        }
        let sum: f64 = out[lo..hi].iter().sum();
        let inv = 1.0 / sum;
        for v in &mut out[lo..hi] {
            *v *= inv;
        }
        (lo, hi)
    }
}

impl Dmp {
    pub(super) fn basis(&self) -> Basis {
        Basis {
            c: self.params.centers(),
            h: self.params.basis_widths(),
        }
    }

    /// Unscaled forcing `F_d(s) = s sum_i psi_i(s) w_di / sum_i psi_i(s)` at each phase in `s`,
    /// row-major `(len, dim)`.
    pub fn forcing(&self, s: &[f64]) -> Result<Vec<f64>> {
        crate::error::check_finite("s", s)?;
        let f = self.forcing_unchecked(&self.basis(), s, &crate::error::never)?;
        if f.iter().any(|v| !v.is_finite()) {
            return Err(LfdError::invalid(
                "s",
                "the forcing term overflows at this phase (|s| is far outside the movement's \
                 phase range (0, 1])",
            ));
        }
        Ok(f)
    }

    pub(super) fn forcing_unchecked(
        &self,
        basis: &Basis,
        s: &[f64],
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Vec<f64>> {
        let nb = basis.c.len();
        let dim = self.dim();
        let mut e = vec![0.0; nb];
        let mut psi = vec![0.0; nb];
        let len = crate::error::checked_len::<f64>("s", s.len(), dim)?;
        let mut out = crate::error::try_zeros("n_steps (the forcing grid)", len)?;
        for (j, &sj) in s.iter().enumerate() {
            if j.is_multiple_of(CANCEL_STEPS) {
                crate::error::poll(cancel)?;
            }
            let (lo, hi) = basis.normalised(sj, &mut e, &mut psi);
            for d in 0..dim {
                let w = &self.weights[d];
                let mut acc = 0.0;
                for i in lo..hi {
                    acc += psi[i] * w[i];
                }
                out[j * dim + d] = sj * acc;
            }
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn basis_matches_the_overlap_definition() {
        let p = DmpParams::new(5).unwrap().with_overlap(0.8).unwrap();
        let (c, h) = (p.centers(), p.basis_widths());
        assert!((c[0] - 1.0).abs() < 1e-15 && (c[4] - 0.01).abs() < 1e-15);
        for i in 0..4 {
            let v = (-h[i] * (c[i + 1] - c[i]).powi(2)).exp();
            assert!((v - 0.8).abs() < 1e-12);
        }
        assert_eq!(h[4], h[3]);
        // Normalised activations sum to one, even far outside the centres with huge widths.
        let b = Basis {
            c: c.clone(),
            h: vec![1e12; 5],
        };
        let (mut e, mut out) = (vec![0.0; 5], vec![0.0; 5]);
        for s in [1.0, 0.5, 0.0, -3.0] {
            let (lo, hi) = b.normalised(s, &mut e, &mut out);
            assert!(lo < hi);
            assert!((out[lo..hi].iter().sum::<f64>() - 1.0).abs() < 1e-12);
        }
    }
}
