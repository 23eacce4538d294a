//! Unit quaternions `q = (w, x, y, z)` (scalar first, as pytransform3d and movement_primitives
//! store them) for orientations: product, conjugate, the log / exp maps between the sphere `S^3`
//! and its tangent space, sign continuity along a path and the weighted (Karcher) mean.
//!
//! ```text
//! product      (a b)_w = a_w b_w - a_v . b_v,   (a b)_v = a_w b_v + b_w a_v + a_v x b_v
//! conjugate    q* = (w, -x, -y, -z)             (the inverse of a unit quaternion)
//! log map      log(q) = theta u  with  q = (cos(theta/2), sin(theta/2) u),  theta in [0, pi]
//!              (q and -q are the same rotation: log takes the representative with w >= 0, so the
//!              rotation vector theta u is the shortest rotation; theta = 2 atan2(|q_v|, |w|))
//! exp map      exp(r) = (cos(|r|/2), sin(|r|/2) r / |r|),  exp(0) = (1, 0, 0, 0)
//! difference   log(g q*): the rotation vector that takes q to g (left, i.e. world frame)
//! ```
//!
//! The maps use the rotation vector (angle times axis, `2 log` of the quaternion in Lie-algebra
//! terms) as Ude et al. 2014 and pytransform3d's `compact_axis_angle_from_quaternion` do; for
//! small angles the series `theta / |q_v| = 2 / w (1 - |q_v|^2 / (3 w^2))` and
//! `sin(theta/2) / theta = 1/2 - theta^2 / 48` replace the quotients.
//!
//! **Sign continuity.** A path of orientations read from a sensor may jump between `q` and `-q`
//! (the same rotation); [`make_continuous`] flips every sample whose dot product with the
//! previous (already flipped) one is negative, so that neighbours lie on the same hemisphere.
//!
//! **Karcher mean.** The weighted mean of `q_i` with weights `w_i` (summing to 1) minimises
//! `sum_i w_i |log(q_i m*)|^2`; it is the fixed point of
//! `m <- exp(sum_i w_i log(q_i m*)) m`, iterated from the sample of largest weight until the
//! step is below `1e-15` rad ([`karcher_mean`]).

use crate::{LfdError, Result};

/// A quaternion `(w, x, y, z)`.
pub type Quat = [f64; 4];

/// The identity rotation.
pub(crate) const IDENTITY: Quat = [1.0, 0.0, 0.0, 0.0];

/// Inputs whose norm differs from 1 by more than this are refused as not unit quaternions
/// ([`check_unit_rows`]); those within it are normalised.
pub(crate) const UNIT_TOL: f64 = 1e-6;

/// The Hamilton product `a b` (rotation `b` first, then `a`).
#[inline]
pub(crate) fn mul(a: &Quat, b: &Quat) -> Quat {
    [
        a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3],
        a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2],
        a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1],
        a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0],
    ]
}

/// The conjugate `(w, -x, -y, -z)`.
#[inline]
pub(crate) fn conj(q: &Quat) -> Quat {
    [q[0], -q[1], -q[2], -q[3]]
}

/// The Euclidean norm.
#[inline]
pub fn norm(q: &Quat) -> f64 {
    (q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3]).sqrt()
}

/// `q / |q|`.
#[inline]
pub(crate) fn normalize(q: &Quat) -> Quat {
    let n = norm(q);
    [q[0] / n, q[1] / n, q[2] / n, q[3] / n]
}

/// The dot product of two quaternions (`cos` of half the angle between unit ones, up to sign).
#[inline]
pub fn dot(a: &Quat, b: &Quat) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]
}

/// The log map: the rotation vector `theta u` (`theta in [0, pi]`) of the unit quaternion `q`.
#[inline]
pub(crate) fn log(q: &Quat) -> [f64; 3] {
    // The representative with w >= 0 gives the shortest rotation.
    let s = if q[0] < 0.0 { -1.0 } else { 1.0 };
    let (w, v) = (s * q[0], [s * q[1], s * q[2], s * q[3]]);
    let pn = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    let k = if pn < 1e-8 * w {
        // theta / |v| = 2 atan(|v| / w) / |v| to second order.
        let r = pn / w;
        2.0 / w * (1.0 - r * r / 3.0)
    } else {
        2.0 * pn.atan2(w) / pn
    };
    [k * v[0], k * v[1], k * v[2]]
}

/// The exp map: the unit quaternion of the rotation vector `r`.
#[inline]
pub fn exp(r: &[f64; 3]) -> Quat {
    let th = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
    let (c, k) = if th < 1e-6 {
        let t2 = th * th;
        (1.0 - t2 / 8.0, 0.5 - t2 / 48.0)
    } else {
        let h = 0.5 * th;
        (h.cos(), h.sin() / th)
    };
    [c, k * r[0], k * r[1], k * r[2]]
}

/// The rotation vector from `q` to `g` in the world frame, `log(g q*)`.
#[inline]
pub fn difference(g: &Quat, q: &Quat) -> [f64; 3] {
    log(&mul(g, &conj(q)))
}

/// The angle in `[0, pi]` between the rotations `a` and `b`.
#[inline]
pub fn angle(a: &Quat, b: &Quat) -> f64 {
    let r = difference(a, b);
    (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt()
}

#[cfg(test)]
/// Rotates the vector `v` by the unit quaternion `q` (`q (0, v) q*`).
pub(crate) fn rotate(q: &Quat, v: &[f64; 3]) -> [f64; 3] {
    let p = mul(&mul(q, &[0.0, v[0], v[1], v[2]]), &conj(q));
    [p[1], p[2], p[3]]
}

/// Flips the sign of every row (of 4) of `q` whose dot product with the previous row is negative,
/// so that neighbours lie on the same hemisphere (same rotations, a continuous path).
pub fn make_continuous(q: &mut [f64]) {
    for k in 1..q.len() / 4 {
        let (prev, cur) = q.split_at_mut(4 * k);
        let p = &prev[4 * (k - 1)..];
        let d: f64 = (0..4).map(|i| p[i] * cur[i]).sum();
        if d < 0.0 {
            cur[..4].iter_mut().for_each(|v| *v = -*v);
        }
    }
}

/// Checks that `q` (row-major, rows of 4) holds finite unit quaternions (norm within
/// [`UNIT_TOL`] of 1), naming `name` in the error, and normalises each row.
pub fn check_unit_rows(name: &str, q: &mut [f64]) -> Result<()> {
    if !q.len().is_multiple_of(4) {
        return Err(LfdError::shape(
            name,
            "(n, 4) quaternions (w, x, y, z)",
            format!("{} values", q.len()),
        ));
    }
    crate::error::check_finite(name, &*q)?;
    for (k, row) in q.chunks_exact_mut(4).enumerate() {
        let r: Quat = [row[0], row[1], row[2], row[3]];
        let n = norm(&r);
        if (n - 1.0).abs() > UNIT_TOL {
            return Err(LfdError::invalid(
                name,
                format!("row {k} is not a unit quaternion (norm {n}, allowed 1 +- {UNIT_TOL:e})"),
            ));
        }
        row.iter_mut().for_each(|v| *v /= n);
    }
    Ok(())
}

/// The weighted Karcher mean of the unit quaternions `q` (rows of 4) with weights `w >= 0`
/// (normalised here; at least one positive): see the module docs. At most 100 iterations.
pub(crate) fn karcher_mean(q: &[f64], w: &[f64]) -> Quat {
    let n = w.len();
    let total: f64 = w.iter().sum();
    let at = |i: usize| -> Quat { [q[4 * i], q[4 * i + 1], q[4 * i + 2], q[4 * i + 3]] };
    let best = (0..n).fold(0, |b, i| if w[i] > w[b] { i } else { b });
    let mut m = at(best);
    for _ in 0..100 {
        let mut r = [0.0; 3];
        for (i, &wi) in w.iter().enumerate() {
            if wi == 0.0 {
                continue;
            }
            let d = difference(&at(i), &m);
            for (rj, dj) in r.iter_mut().zip(d) {
                *rj += wi / total * dj;
            }
        }
        m = normalize(&mul(&exp(&r), &m));
        if (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt() < 1e-15 {
            break;
        }
    }
    if m[0] < 0.0 {
        m = [-m[0], -m[1], -m[2], -m[3]];
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numeric::SplitMix64;

    fn random_quat(rng: &mut SplitMix64) -> Quat {
        // Gaussian-free: uniform in the cube, rejected outside the ball, then normalised.
        loop {
            let q = [
                2.0 * rng.next_f64() - 1.0,
                2.0 * rng.next_f64() - 1.0,
                2.0 * rng.next_f64() - 1.0,
                2.0 * rng.next_f64() - 1.0,
            ];
            let n = norm(&q);
            if n > 0.1 && n < 1.0 {
                return normalize(&q);
            }
        }
    }

    #[test]
    fn products_are_unit_and_conjugate_inverts() {
        let mut rng = SplitMix64::new(3);
        for _ in 0..1000 {
            let (a, b) = (random_quat(&mut rng), random_quat(&mut rng));
            assert!((norm(&mul(&a, &b)) - 1.0).abs() < 1e-12);
            let e = mul(&a, &conj(&a));
            assert!((e[0] - 1.0).abs() < 1e-15 && e[1..].iter().all(|v| v.abs() < 1e-15));
            // Associativity.
            let c = random_quat(&mut rng);
            let (l, r) = (mul(&mul(&a, &b), &c), mul(&a, &mul(&b, &c)));
            assert!((0..4).all(|i| (l[i] - r[i]).abs() < 1e-15));
        }
        // i j = k.
        assert_eq!(
            mul(&[0.0, 1.0, 0.0, 0.0], &[0.0, 0.0, 1.0, 0.0]),
            [0.0, 0.0, 0.0, 1.0]
        );
    }

    #[test]
    fn log_and_exp_are_inverse() {
        let mut rng = SplitMix64::new(7);
        for _ in 0..1000 {
            let q = random_quat(&mut rng);
            let r = log(&q);
            let th = (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt();
            assert!(th <= std::f64::consts::PI + 1e-15);
            let back = exp(&r);
            assert!((norm(&back) - 1.0).abs() < 1e-12);
            // Same rotation (q or -q).
            let s = dot(&back, &q).signum();
            assert!((0..4).all(|i| (s * back[i] - q[i]).abs() < 1e-12), "{q:?}");
        }
        // Small angles (the series) and a known rotation.
        for th in [0.0, 1e-12, 1e-9, 1e-7, 1e-5, 1e-3] {
            let r = [th, -0.5 * th, 0.25 * th];
            let q = exp(&r);
            assert!((norm(&q) - 1.0).abs() < 1e-15);
            let back = log(&q);
            assert!((0..3).all(|i| (back[i] - r[i]).abs() <= 1e-15 * (1.0 + th)));
        }
        let q = exp(&[0.0, 0.0, std::f64::consts::FRAC_PI_2]);
        let v = rotate(&q, &[1.0, 0.0, 0.0]);
        assert!((v[0]).abs() < 1e-15 && (v[1] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn continuity_flips_to_the_previous_hemisphere() {
        let mut rng = SplitMix64::new(11);
        let base = random_quat(&mut rng);
        let mut path = Vec::new();
        let mut flipped = Vec::new();
        for k in 0..50 {
            let q = mul(&exp(&[0.05 * k as f64, 0.02, -0.01 * k as f64]), &base);
            path.extend_from_slice(&q);
            let s = if rng.next_f64() < 0.5 { -1.0 } else { 1.0 };
            flipped.extend(q.iter().map(|v| s * v));
        }
        let first_sign = flipped[0].signum() * path[0].signum();
        make_continuous(&mut flipped);
        for k in 1..50 {
            let (a, b) = (&flipped[4 * (k - 1)..4 * k], &flipped[4 * k..4 * k + 4]);
            assert!(a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>() > 0.0);
        }
        // Only signs changed: every sample equals the original times the first sample's sign.
        assert!(flipped
            .iter()
            .zip(&path)
            .all(|(f, p)| (f - first_sign * p).abs() == 0.0));
    }

    #[test]
    fn unit_check_names_the_argument() {
        let mut q = vec![1.0, 0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0];
        let e = check_unit_rows("orientations", &mut q).unwrap_err();
        assert!(e.to_string().contains("`orientations`") && e.to_string().contains("row 1"));
        let mut q = vec![1.0, f64::NAN, 0.0, 0.0];
        assert!(check_unit_rows("orientations", &mut q).is_err());
        let mut q = vec![1.0, 0.0, 0.0];
        assert!(check_unit_rows("orientations", &mut q).is_err());
        let mut q = vec![1.0 + 1e-9, 0.0, 0.0, 0.0];
        check_unit_rows("orientations", &mut q).unwrap();
        assert_eq!(q[0], 1.0);
    }

    #[test]
    fn karcher_mean_of_a_symmetric_set_is_its_centre() {
        let mut rng = SplitMix64::new(5);
        let c = random_quat(&mut rng);
        let mut q = Vec::new();
        for r in [
            [0.3, 0.0, 0.0],
            [-0.3, 0.0, 0.0],
            [0.0, 0.2, 0.1],
            [0.0, -0.2, -0.1],
        ] {
            q.extend_from_slice(&mul(&exp(&r), &c));
        }
        let m = karcher_mean(&q, &[1.0, 1.0, 2.0, 2.0]);
        assert!(angle(&m, &c) < 1e-13);
        // One sample: itself.
        let m = karcher_mean(&q[..4], &[3.0]);
        assert!(angle(&m, &c) < 1e-13 || angle(&m, &q[..4].try_into().unwrap()) < 1e-13);
    }
}
