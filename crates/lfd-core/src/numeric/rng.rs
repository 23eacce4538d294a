//! The seedable pseudo-random generator behind every random choice of lfd (k-means++ seeding,
//! random responsibilities, mixture samples, IOC restarts).
//!
//! SplitMix64 (Steele, Lea and Flood 2014): the state advances by the odd constant
//! `0x9E3779B97F4A7C15` and each output is the state passed through a bijective mixing function
//! (xor-shifts and two multiplications). Period `2^64`; every 64-bit output occurs exactly once
//! per period. Deterministic across platforms (integer arithmetic only) and independent of the
//! number of threads (one generator is never shared between threads).
//!
//! * [`SplitMix64::next_f64`]: the top 53 bits as `k / 2^53`, uniform on `[0, 1)` exactly
//!   (every multiple of `2^-53`).
//! * [`SplitMix64::next_normal`]: one Box-Muller draw, `sqrt(-2 ln u1) cos(2 pi u2)` with
//!   `u1 = 1 - next_f64()` in `(0, 1]` (so `ln u1` is finite); `|z| <= sqrt(2 * 53 ln 2) = 8.57`.

/// A small, fast, seedable pseudo-random generator (SplitMix64). Deterministic across platforms.
#[derive(Debug, Clone)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A generator started from `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64 { state: seed }
    }

    /// The next 64 random bits.
    pub(crate) fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform number in `[0, 1)`.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// A standard normal number (Box-Muller).
    pub fn next_normal(&mut self) -> f64 {
        let u1 = 1.0 - self.next_f64();
        let u2 = self.next_f64();
        (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rng_is_deterministic_and_uniform() {
        let mut a = SplitMix64::new(7);
        let mut b = SplitMix64::new(7);
        let xs: Vec<f64> = (0..10_000).map(|_| a.next_f64()).collect();
        let ys: Vec<f64> = (0..10_000).map(|_| b.next_f64()).collect();
        assert_eq!(xs, ys);
        let mean = xs.iter().sum::<f64>() / xs.len() as f64;
        assert!((mean - 0.5).abs() < 0.01);
        assert!(xs.iter().all(|&x| (0.0..1.0).contains(&x)));
    }

    #[test]
    fn first_output_is_the_reference_value() {
        // SplitMix64 from seed 0: the reference implementation's first output.
        assert_eq!(SplitMix64::new(0).next_u64(), 0xE220_A839_7B1D_CDAF);
    }

    #[test]
    fn normals_have_unit_variance() {
        let mut r = SplitMix64::new(3);
        let z: Vec<f64> = (0..20_000).map(|_| r.next_normal()).collect();
        let m = z.iter().sum::<f64>() / z.len() as f64;
        let v = z.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / z.len() as f64;
        // 5 standard errors: sd(mean) = 0.007, sd(var) = 0.01
        assert!(m.abs() < 0.035 && (v - 1.0).abs() < 0.05, "{m} {v}");
    }
}
