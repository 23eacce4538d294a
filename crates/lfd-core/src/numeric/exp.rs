//! Vectorisable elementary functions of the hand-vectorised kernels.
//!
//! * [`exp_neg`]: `exp(x)` for `-600 <= x <= 0`, and exactly 0 below -600 (and for NaN and
//!   `-inf`). Cody-Waite reduction `x = n ln 2 + r`, `|r| <= ln 2 / 2` (`ln 2` split into a high
//!   part with a short mantissa and the rest), the degree-13 Taylor polynomial of `exp(r)` by
//!   Estrin's scheme (truncation error below `3e-18`), and `2^n` from the exponent bits.
//!   **Relative error below `5e-16`** on `[-600, 0]` (tested on a grid of 170 000 points).
//!   The cut-off flushes values below `1e-260`, which keeps the arithmetic away from slow
//!   subnormal numbers; where it is used (responsibilities, activations) such terms are
//!   negligible.
//! * [`ln_pos`]: `ln(s)` for finite normal `s > 0`: `s = 2^e m` with `m` in `[sqrt(1/2), sqrt(2))`,
//!   `ln m = 2 atanh(z) = 2 (z + z^3/3 + ... + z^21/21)`, `z = (m - 1)/(m + 1)`, `|z| <= 0.172`
//!   (truncation error below `1e-17`). **Relative error below `4e-16`** (absolute below `2e-16`
//!   near `s = 1`). Zero, subnormal, infinite or NaN input gives a meaningless finite value: the
//!   callers only pass sums of exponentials that include `exp(0) = 1`.
//! * [`madd`]: `a b + c`, fused (one rounding) when the const parameter `F` is true. Kernels
//!   compiled with the FMA target feature instantiate `F = true`; the baseline kernels `false`.
//!
//! Every function is branch-free on its fast path (selects, not jumps) and `#[inline(always)]`, so
//! that the compiler vectorises the loops that call it.

/// `a * b + c`, fused (one rounding) when `F` (only in kernels compiled with FMA enabled).
#[inline(always)]
pub(crate) fn madd<const F: bool>(a: f64, b: f64, c: f64) -> f64 {
    if F {
        a.mul_add(b, c)
    } else {
        a * b + c
    }
}

/// `exp(x)` for `x <= 0` with unfused arithmetic; see the module docs (relative error below
/// `5e-16`, exactly 0 below -600).
#[inline(always)]
pub(crate) fn exp_neg(x: f64) -> f64 {
    exp_neg_g::<false>(x)
}

/// [`exp_neg`] with fused multiply-adds when `F`.
#[inline(always)]
pub(crate) fn exp_neg_g<const F: bool>(x: f64) -> f64 {
    const LOG2E: f64 = std::f64::consts::LOG2_E;
    const LN2HI: f64 = 6.931_471_803_691_238e-1;
    const LN2LO: f64 = 1.908_214_929_270_587_7e-10;
    const SHIFT: f64 = 6_755_399_441_055_744.0; // 1.5 * 2^52: rounds to an integer
    const CUT: f64 = -600.0;
    let tiny = x.is_nan() || x < CUT; // also true for -inf
    let x = if tiny { CUT } else { x };
    let t = x * LOG2E + SHIFT;
    let n = t - SHIFT;
    let r = (x - n * LN2HI) - n * LN2LO;
    // degree-13 Taylor polynomial by Estrin's scheme (short dependency chains)
    let r2 = r * r;
    let r4 = r2 * r2;
    let r8 = r4 * r4;
    let q0 = madd::<F>(r, 1.0, 1.0);
    let q1 = madd::<F>(r, 1.0 / 6.0, 0.5);
    let q2 = madd::<F>(r, 1.0 / 120.0, 1.0 / 24.0);
    let q3 = madd::<F>(r, 1.0 / 5_040.0, 1.0 / 720.0);
    let q4 = madd::<F>(r, 1.0 / 362_880.0, 1.0 / 40_320.0);
    let q5 = madd::<F>(r, 1.0 / 39_916_800.0, 1.0 / 3_628_800.0);
    let q6 = madd::<F>(r, 1.0 / 6_227_020_800.0, 1.0 / 479_001_600.0);
    let s0 = madd::<F>(q1, r2, q0);
    let s1 = madd::<F>(q3, r2, q2);
    let s2 = madd::<F>(q5, r2, q4);
    let t0 = madd::<F>(s1, r4, s0);
    let t1 = madd::<F>(q6, r4, s2);
    let p = madd::<F>(t1, r8, t0);
    let ni = t.to_bits().wrapping_sub(SHIFT.to_bits());
    let v = p * f64::from_bits(ni.wrapping_add(1023) << 52);
    if tiny {
        0.0
    } else {
        v
    }
}

#[cfg(test)]
/// `ln(s)` for finite normal `s > 0` with unfused arithmetic; see the module docs (relative
/// error below `4e-16`).
#[inline(always)]
pub(crate) fn ln_pos(s: f64) -> f64 {
    ln_pos_g::<false>(s)
}

/// [`ln_pos`] with fused multiply-adds when `F`.
#[inline(always)]
pub(crate) fn ln_pos_g<const F: bool>(s: f64) -> f64 {
    const MANT: u64 = (1u64 << 52) - 1;
    const ONE: u64 = 1023u64 << 52;
    const LN2HI: f64 = 6.931_471_803_691_238e-1;
    const LN2LO: f64 = 1.908_214_929_270_587_7e-10;
    let bits = s.to_bits();
    let mut m = f64::from_bits((bits & MANT) | ONE);
    // exponent as f64 without an int-to-float conversion: 2^52 + e_biased, minus 2^52 + 1023
    let mut e =
        f64::from_bits((bits >> 52) | 0x4330_0000_0000_0000) - (4_503_599_627_370_496.0 + 1023.0);
    let big = m > std::f64::consts::SQRT_2;
    m = if big { m * 0.5 } else { m };
    e = if big { e + 1.0 } else { e };
    let z = (m - 1.0) / (m + 1.0);
    let z2 = z * z;
    let mut p = 1.0 / 21.0;
    p = madd::<F>(p, z2, 1.0 / 19.0);
    p = madd::<F>(p, z2, 1.0 / 17.0);
    p = madd::<F>(p, z2, 1.0 / 15.0);
    p = madd::<F>(p, z2, 1.0 / 13.0);
    p = madd::<F>(p, z2, 1.0 / 11.0);
    p = madd::<F>(p, z2, 1.0 / 9.0);
    p = madd::<F>(p, z2, 1.0 / 7.0);
    p = madd::<F>(p, z2, 1.0 / 5.0);
    p = madd::<F>(p, z2, 1.0 / 3.0);
    let lnm = 2.0 * z + 2.0 * z * z2 * p;
    e * LN2HI + (lnm + e * LN2LO)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_and_ln_are_accurate() {
        let mut worst: f64 = 0.0;
        for i in 0..170_000 {
            let x = -(i as f64) * 0.003_5;
            let (a, b) = (x.exp(), exp_neg(x));
            worst = worst.max(((a - b) / a).abs());
            let c = exp_neg_g::<true>(x);
            worst = worst.max(((a - c) / a).abs());
        }
        assert!(worst < 5e-16, "exp rel error {worst:e}");
        assert_eq!(exp_neg(-600.5), 0.0);
        assert_eq!(exp_neg(f64::NEG_INFINITY), 0.0);
        assert_eq!(exp_neg(f64::NAN), 0.0);
        assert_eq!(exp_neg(0.0), 1.0);
        let mut worst: f64 = 0.0;
        for i in 1..200_000 {
            let s = 1.0 + i as f64 * 1e-4 * (1.0 + (i % 7) as f64);
            let (a, b) = (s.ln(), ln_pos(s));
            worst = worst.max((a - b).abs() / a.abs().max(1.0));
            let c = ln_pos_g::<true>(s);
            worst = worst.max((a - c).abs() / a.abs().max(1.0));
        }
        assert!(worst < 4e-16, "ln error {worst:e}");
        assert!((ln_pos(1.0)).abs() < 1e-300);
        assert!((ln_pos(0.3) - 0.3f64.ln()).abs() < 1e-16);
    }

    #[test]
    fn madd_is_fused_only_when_asked() {
        // (1 + 2^-30)^2 - 1 - 2^-29 = 2^-60: lost without fusion, kept with it.
        let a = 1.0 + 2f64.powi(-30);
        let c = -(1.0 + 2f64.powi(-29));
        assert_eq!(madd::<false>(a, a, c), 0.0);
        assert_eq!(madd::<true>(a, a, c), 2f64.powi(-60));
    }
}
