//! The data layout of the hand-vectorised kernels and the run-time choice of their instruction set.
//!
//! **Layout.** A kernel works on a *chunk* of [`CHUNK`] samples at a time, stored
//! structure-of-arrays (one `[f64; CHUNK]` row per dimension or component), and inside a chunk on
//! *blocks* of [`LANES`] consecutive samples ([`Lanes`]): plain fixed-size loops over a block
//! compile to vector instructions (two AVX-512 or four AVX2 registers). A chunk of `m < CHUNK`
//! samples is padded to a multiple of `LANES`; the padding is computed and discarded. Sums over
//! the lanes of a block ([`sum_lanes`]) use a fixed pairwise order, so results do not depend on
//! how the compiler schedules them.
//!
//! **Dispatch.** The CPU's features are detected once, at run time
//! (`is_x86_feature_detected!`), never at build time: one binary runs on every x86-64 machine.
//! The kernels that profit are compiled three times (`#[target_feature(enable = "avx512f,fma")]`,
//! `"avx2,fma"` and the baseline) and call sites choose with [`has_avx512`] / [`has_avx2_fma`].
//! The AVX-512 variants exist only on compilers where that target feature is stable
//! (`cfg(lfd_avx512)`, set by the build script from the compiler's version, not the CPU's). The
//! environment variable `LFD_SIMD` (`none`, `avx2`, `avx512`) caps the level, which lets one
//! machine run and compare every code path. Fused variants differ from the baseline by rounding
//! only (a few ulp per operation).

/// Samples per chunk of the blocked kernels (fixed, so that results do not depend on threads).
pub(crate) const CHUNK: usize = 128;
/// Samples per block (one vector operation's worth of `f64`, twice over for AVX-512).
pub(crate) const LANES: usize = 8;

/// One block of [`LANES`] samples.
pub type Lanes = [f64; LANES];

/// Sum of the lanes in a fixed (pairwise) order.
#[inline(always)]
pub(crate) fn sum_lanes(a: &Lanes) -> f64 {
    let mut v = *a;
    let mut w = LANES;
    while w > 1 {
        w /= 2;
        for t in 0..w {
            v[t] += v[t + w];
        }
    }
    v[0]
}

/// Lanes `LANES b .. LANES (b + 1)` of a chunk row.
#[inline(always)]
pub(crate) fn lanes(a: &[f64; CHUNK], b: usize) -> Lanes {
    let i = b * LANES;
    let mut v = [0.0; LANES];
    v.copy_from_slice(&a[i..i + LANES]);
    v
}

/// Writes block `b` of a chunk row.
#[inline(always)]
pub(crate) fn store(a: &mut [f64; CHUNK], b: usize, v: Lanes) {
    let i = b * LANES;
    a[i..i + LANES].copy_from_slice(&v);
}

/// The widest kernels to use: 0 baseline, 1 AVX2 + FMA, 2 AVX-512F + FMA. Detected once from
/// the CPU, and capped by the environment variable `LFD_SIMD` (`none`, `avx2`, `avx512`).
#[cfg(target_arch = "x86_64")]
fn simd_level() -> u8 {
    use std::sync::OnceLock;
    static LEVEL: OnceLock<u8> = OnceLock::new();
    *LEVEL.get_or_init(|| {
        let fma = std::is_x86_feature_detected!("fma");
        let cpu = if cfg!(lfd_avx512) && fma && std::is_x86_feature_detected!("avx512f") {
            2
        } else if fma && std::is_x86_feature_detected!("avx2") {
            1
        } else {
            0
        };
        let cap = match std::env::var("LFD_SIMD").as_deref() {
            Ok("none") => 0,
            Ok("avx2") => 1,
            _ => 2,
        };
        cpu.min(cap)
    })
}

/// The kernels in use: `"avx512"`, `"avx2"` (with FMA) or `"baseline"`.
pub fn simd_kernels() -> &'static str {
    #[cfg(target_arch = "x86_64")]
    {
        match simd_level() {
            2 => "avx512",
            1 => "avx2",
            _ => "baseline",
        }
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        "baseline"
    }
}

/// Whether the AVX-512F + FMA kernels are to be used (detected at run time, capped by
/// `LFD_SIMD`).
#[cfg(all(target_arch = "x86_64", lfd_avx512))]
pub(crate) fn has_avx512() -> bool {
    simd_level() >= 2
}

/// Whether the AVX2 + FMA kernels (or wider) are to be used (detected at run time, capped by
/// `LFD_SIMD`).
#[cfg(target_arch = "x86_64")]
pub(crate) fn has_avx2_fma() -> bool {
    simd_level() >= 1
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn blocks_round_trip_and_sum_in_a_fixed_order() {
        let mut row = [0.0; CHUNK];
        for b in 0..CHUNK / LANES {
            let v: Lanes = std::array::from_fn(|t| (b * LANES + t) as f64);
            store(&mut row, b, v);
            assert_eq!(lanes(&row, b), v);
        }
        assert!(row.iter().enumerate().all(|(i, &v)| v == i as f64));
        // pairwise: ((a0 + a4) + (a2 + a6)) + ((a1 + a5) + (a3 + a7))
        let a = [1e16, 1.0, -1e16, 1.0, 1.0, 1.0, 1.0, 1.0];
        let want = ((a[0] + a[4]) + (a[2] + a[6])) + ((a[1] + a[5]) + (a[3] + a[7]));
        assert_eq!(sum_lanes(&a), want);
        assert!(["avx512", "avx2", "baseline"].contains(&simd_kernels()));
    }
}
