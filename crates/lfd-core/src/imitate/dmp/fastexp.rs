//! `exp(-x)` for the DMP's basis activations and phase: a fast, vectorisable exponential.
//!
//! `x = k ln2 + r` with `|r| <= ln2 / 2` (Cody-Waite split of `ln 2`), then
//!
//! ```text
//! exp(-x) = 2^-k * sum_{j <= 13} (-r)^j / j!
//! ```
//!
//! (truncation error below `3e-18`, relative error a few ulp). It is the only exponential the
//! basis, the phase grid and the fit use, so replacing it by a shared kernel is a one-line change
//! of [`exp_neg`].

/// `exp(-x)` for `x >= 0` (NaN is not expected), branch-free and vectorisable: `x = k ln2 + r` with `|r| <= ln2 / 2`
/// (Cody-Waite split of ln 2), `exp(-r)` by its Taylor polynomial of degree 13 (truncation error
/// below `3e-18`), scaled by `2^-k` through the exponent bits. Relative error a few ulp;
/// arguments above 700 give 0 (the true value is below 1e-304).
#[inline(always)]
pub(super) fn exp_neg(x: f64) -> f64 {
    // ln 2 split into a high part with a short mantissa (so that k * LN2_HI is exact) and the rest.
    let ln2_hi = f64::from_bits(0x3fe6_2e42_fee0_0000);
    let ln2_lo = f64::from_bits(0x3dea_39ef_3579_3c76);
    const INV_LN2: f64 = std::f64::consts::LOG2_E;
    // Round-to-nearest by the 1.5 * 2^52 trick (no libm call, vectorisable); the integer k
    // is read from the low bits of the shifted sum.
    const MAGIC: f64 = 6_755_399_441_055_744.0;
    let big = x > 700.0;
    let x = if big { 700.0 } else { x };
    let shifted = x * INV_LN2 + MAGIC;
    let k = shifted - MAGIC;
    let k_int = shifted.to_bits().wrapping_sub(MAGIC.to_bits());
    let r = (x - k * ln2_hi) - k * ln2_lo; // |r| <= ~0.347
    let r = -r;
    // Horner form of sum_{j <= 13} r^j / j!
    let mut p = 1.0 / 6_227_020_800.0;
    p = p * r + 1.0 / 479_001_600.0;
    p = p * r + 1.0 / 39_916_800.0;
    p = p * r + 1.0 / 3_628_800.0;
    p = p * r + 1.0 / 362_880.0;
    p = p * r + 1.0 / 40_320.0;
    p = p * r + 1.0 / 5_040.0;
    p = p * r + 1.0 / 720.0;
    p = p * r + 1.0 / 120.0;
    p = p * r + 1.0 / 24.0;
    p = p * r + 1.0 / 6.0;
    p = p * r + 0.5;
    p = p * r + 1.0;
    p = p * r + 1.0;
    let scale = f64::from_bits(1023u64.wrapping_sub(k_int) << 52);
    if big {
        0.0
    } else {
        p * scale
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exp_neg_matches_std_exp() {
        assert_eq!(exp_neg(0.0), 1.0);
        let mut worst: f64 = 0.0;
        for i in 0..200_000 {
            let x = i as f64 * 700.0 / 200_000.0 + 1e-7 * (i % 7) as f64;
            let (a, b) = (exp_neg(x), (-x).exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 1e-15, "relative error {worst}");
        assert_eq!(exp_neg(800.0), 0.0);
    }
}
