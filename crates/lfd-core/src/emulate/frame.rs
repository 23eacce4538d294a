//! `frame`: an orthonormal basis of the space normal to a sampled path.
//!
//! The MPC of the emulate tier lets the actor deviate from the nominal path `xN` only in the
//! normal space: `x_t = xN_t + N_t d_t`, with `N_t` a `p x m` matrix (`m = p - 1`) of orthonormal
//! columns orthogonal to the unit tangent `tau_t`.
//!
//! - Tangents: central differences `xN[t+1] - xN[t-1]` inside, one-sided differences at both
//!   ends, normalised. A tangent shorter than `1e-12 * (1 + extent of the path)` (repeated points:
//!   the normal is undefined) is rejected with [`LfdError::InvalidParameter`] naming `nominal`.
//! - `p = 2`: `N_t = [-tau_y, tau_x]`, the left normal.
//! - `p = 3`: a rotation-minimising (parallel-transport) frame computed by the double-reflection
//!   method of Wang, Jüttler, Zheng and Liu, "Computation of rotation minimizing frames", ACM
//!   Trans. Graph. 27(1), 2008. The first normal starts from the coordinate axis least aligned with
//!   `tau_0` (Gram-Schmidt against `tau_0`); the second column is `tau_t x n_t`. Such a frame does
//!   not twist about the tangent: its angular velocity has no tangential component.

// Index loops over small fixed-size arrays mirror the formulas in the module docs.
#![allow(clippy::needless_range_loop)]
use crate::error::{check_finite, LfdError, Result};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

/// Tangents and normal bases along a sampled path of `T` points in `p = 2` or `3` dimensions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    p: usize,
    /// Unit tangents, `T` of them (only the first `p` entries are used).
    tangents: Vec<[f64; 3]>,
    /// Normal columns per sample: `normals[t][k]` is column `k < m` of `N_t`.
    normals: Vec<[[f64; 3]; 2]>,
}

fn dot(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn sub(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn axpy(alpha: f64, x: &[f64; 3], y: &[f64; 3]) -> [f64; 3] {
    [
        y[0] + alpha * x[0],
        y[1] + alpha * x[1],
        y[2] + alpha * x[2],
    ]
}

fn cross(a: &[f64; 3], b: &[f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn normalised(a: &[f64; 3]) -> [f64; 3] {
    let n = dot(a, a).sqrt();
    [a[0] / n, a[1] / n, a[2] / n]
}

/// Reflection of `v` in the plane normal to `u` (`c = u . u > 0`).
fn reflect(u: &[f64; 3], c: f64, v: &[f64; 3]) -> [f64; 3] {
    axpy(-2.0 * dot(u, v) / c, u, v)
}

impl Frame {
    /// The frame of `path` (`T x p`, one point per row, `T >= 2`, `p = 2` or `3`).
    ///
    /// # Errors
    /// [`LfdError::Shape`] for a bad shape, [`LfdError::NonFinite`] for NaN/inf, and
    /// [`LfdError::InvalidParameter`] (named `nominal`) for repeated points where the tangent is
    /// undefined.
    pub fn new(path: &DMatrix<f64>) -> Result<Self> {
        let (t_len, p) = path.shape();
        if !(p == 2 || p == 3) || t_len < 2 {
            return Err(LfdError::shape(
                "nominal",
                "(T, p) with T >= 2 and p = 2 or 3",
                format!("({t_len}, {p})"),
            ));
        }
        check_finite("nominal", path.iter())?;
        let pts: Vec<[f64; 3]> = (0..t_len)
            .map(|t| {
                let mut v = [0.0; 3];
                for (k, vk) in v.iter_mut().enumerate().take(p) {
                    *vk = path[(t, k)];
                }
                v
            })
            .collect();
        let mut extent = 0.0f64;
        for k in 0..p {
            let col = path.column(k);
            extent = extent.max(col.max() - col.min());
        }
        let min_len = 1e-12 * (1.0 + extent);
        let mut tangents = Vec::with_capacity(t_len);
        for t in 0..t_len {
            let (a, b) = match t {
                0 => (1, 0),
                t if t == t_len - 1 => (t_len - 1, t_len - 2),
                t => (t + 1, t - 1),
            };
            let v = sub(&pts[a], &pts[b]);
            let len = dot(&v, &v).sqrt();
            if len < min_len {
                return Err(LfdError::invalid(
                    "nominal",
                    format!(
                        "the tangent at sample {t} is undefined (repeated points); remove \
                         duplicate samples or resample the path"
                    ),
                ));
            }
            tangents.push([v[0] / len, v[1] / len, v[2] / len]);
        }
        let normals = if p == 2 {
            tangents
                .iter()
                .map(|tau| [[-tau[1], tau[0], 0.0], [0.0; 3]])
                .collect()
        } else {
            rotation_minimising(&pts, &tangents)
        };
        Ok(Frame {
            p,
            tangents,
            normals,
        })
    }

    /// Spatial dimension `p`.
    pub fn dim(&self) -> usize {
        self.p
    }

    /// Dimension `m = p - 1` of the normal space.
    pub fn normal_dim(&self) -> usize {
        self.p - 1
    }

    /// Number of samples `T`.
    pub fn len(&self) -> usize {
        self.tangents.len()
    }

    /// Always false (a frame has at least two samples).
    pub fn is_empty(&self) -> bool {
        self.tangents.is_empty()
    }

    /// Unit tangent at sample `t` (`p` entries).
    #[cfg(test)]
    pub(crate) fn tangent(&self, t: usize) -> &[f64] {
        &self.tangents[t][..self.p]
    }

    /// Column `k < m` of the normal basis `N_t` (`p` entries).
    pub fn normal(&self, t: usize, k: usize) -> &[f64] {
        &self.normals[t][k][..self.p]
    }

    /// The normal columns of `N_t` as fixed arrays (internal fast path).
    pub(crate) fn columns(&self, t: usize) -> &[[f64; 3]; 2] {
        &self.normals[t]
    }
}

/// Double-reflection rotation-minimising frame (Wang et al. 2008, algorithm 1).
fn rotation_minimising(pts: &[[f64; 3]], tangents: &[[f64; 3]]) -> Vec<[[f64; 3]; 2]> {
    let tau0 = tangents[0];
    // The coordinate axis least aligned with tau_0, made orthogonal to it.
    let mut axis = 0;
    for k in 1..3 {
        if tau0[k].abs() < tau0[axis].abs() {
            axis = k;
        }
    }
    let mut e = [0.0; 3];
    e[axis] = 1.0;
    let mut r = normalised(&axpy(-dot(&e, &tau0), &tau0, &e));
    let mut out = Vec::with_capacity(pts.len());
    out.push([r, cross(&tau0, &r)]);
    for i in 0..pts.len() - 1 {
        let v1 = sub(&pts[i + 1], &pts[i]);
        let c1 = dot(&v1, &v1);
        let (r_l, t_l) = if c1 > 0.0 {
            (reflect(&v1, c1, &r), reflect(&v1, c1, &tangents[i]))
        } else {
            (r, tangents[i])
        };
        let v2 = sub(&tangents[i + 1], &t_l);
        let c2 = dot(&v2, &v2);
        let mut r_next = if c2 > 1e-300 {
            reflect(&v2, c2, &r_l)
        } else {
            r_l
        };
        // Remove the rounding drift: keep r exactly orthonormal to the tangent.
        let tau = tangents[i + 1];
        r_next = normalised(&axpy(-dot(&r_next, &tau), &tau, &r_next));
        out.push([r_next, cross(&tau, &r_next)]);
        r = r_next;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn helix(n: usize, a: f64, b: f64, turns: f64) -> (DMatrix<f64>, Vec<f64>) {
        let ts: Vec<f64> = (0..n)
            .map(|i| turns * 2.0 * std::f64::consts::PI * i as f64 / (n - 1) as f64)
            .collect();
        let m = DMatrix::from_fn(n, 3, |i, k| match k {
            0 => a * ts[i].cos(),
            1 => a * ts[i].sin(),
            _ => b * ts[i],
        });
        (m, ts)
    }

    #[test]
    fn normals_2d_are_left_normals() {
        let path = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 1.0, 0.0, 2.0, 1.0]);
        let f = Frame::new(&path).unwrap();
        assert_eq!(f.normal_dim(), 1);
        assert_eq!(f.normal(0, 0), &[-0.0, 1.0]);
        let s = 0.5f64.sqrt();
        let n2 = f.normal(2, 0);
        assert!((n2[0] + s).abs() < 1e-15 && (n2[1] - s).abs() < 1e-15);
        // central difference in the middle: (2, 1) / |(2, 1)|
        let t1 = f.tangent(1);
        assert!((t1[0] - 2.0 / 5f64.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn frame_3d_is_orthonormal() {
        let (path, _) = helix(200, 1.0, 0.3, 2.0);
        let f = Frame::new(&path).unwrap();
        for t in 0..f.len() {
            let tau = f.tangent(t);
            let n0 = f.normal(t, 0);
            let n1 = f.normal(t, 1);
            let d = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
            assert!(d(tau, n0).abs() < 1e-13);
            assert!(d(tau, n1).abs() < 1e-13);
            assert!(d(n0, n1).abs() < 1e-13);
            assert!((d(n0, n0) - 1.0).abs() < 1e-13);
            assert!((d(n1, n1) - 1.0).abs() < 1e-13);
        }
    }

    /// On a helix (a cos s, a sin s, b s) the rotation-minimising frame turns against the
    /// Frenet frame at minus the torsion: r(u) = cos(phi0 - tau u) N + sin(phi0 - tau u) B, u the
    /// arc length. The double-reflection frame matches this closed form; the Frenet frame itself
    /// (which twists) is far from it.
    #[test]
    fn helix_frame_does_not_twist() {
        let (a, b) = (1.0, 0.4);
        let n = 2001;
        let (path, ts) = helix(n, a, b, 2.0);
        let f = Frame::new(&path).unwrap();
        let c2 = a * a + b * b;
        let torsion = b / c2;
        let speed = c2.sqrt();
        let frenet = |s: f64| {
            // N = (-cos s, -sin s, 0), B = T x N with T = (-a sin s, a cos s, b)/speed
            let nn = [-s.cos(), -s.sin(), 0.0];
            let tt = [-a * s.sin() / speed, a * s.cos() / speed, b / speed];
            (nn, cross(&tt, &nn))
        };
        let r = |t: usize| {
            let v = f.normal(t, 0);
            [v[0], v[1], v[2]]
        };
        // phi0 from sample 1 (the start axis is arbitrary; the end tangents are one-sided
        // differences, first order only, so the comparison leaves out both ends).
        let (n1, b1) = frenet(ts[1]);
        let phi0 = dot(&r(1), &b1).atan2(dot(&r(1), &n1)) + torsion * speed * ts[1];
        let mut max_err = 0.0f64;
        let mut max_frenet_twist = 0.0f64;
        for t in (1..n - 1).step_by(50) {
            let (nn, bb) = frenet(ts[t]);
            let phi = phi0 - torsion * speed * ts[t];
            let expected = axpy(phi.sin(), &bb, &[phi.cos() * nn[0], phi.cos() * nn[1], 0.0]);
            let got = r(t);
            let err = dot(&sub(&got, &expected), &sub(&got, &expected)).sqrt();
            max_err = max_err.max(err);
            max_frenet_twist = max_frenet_twist.max((torsion * speed * ts[t]).abs());
        }
        // Tangents come from central differences (second order): the frame error is O(h^2).
        assert!(max_err < 2e-5, "frame deviates from the RMF by {max_err}");
        assert!(
            max_frenet_twist > 1.0,
            "the Frenet frame twists by {max_frenet_twist} rad"
        );
        // Discrete twist rate about the tangent, (r_{t+1} . s_t - s_{t+1} . r_t) / 2 per step:
        // O(h^3) for a rotation-minimising frame (the O(h^2) terms cancel), torsion * h for the
        // Frenet frame. Summed over the helix: ~0 here against 4.6 rad for Frenet.
        let mut total_twist = 0.0;
        for t in 0..n - 1 {
            let d = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(x, y)| x * y).sum::<f64>();
            total_twist += 0.5
                * (d(f.normal(t + 1, 0), f.normal(t, 1)) - d(f.normal(t + 1, 1), f.normal(t, 0)));
        }
        assert!(total_twist.abs() < 1e-4, "accumulated twist {total_twist}");
    }

    #[test]
    fn repeated_points_are_rejected() {
        let path = DMatrix::from_row_slice(3, 2, &[0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let e = Frame::new(&path).unwrap_err();
        assert!(e.to_string().contains("nominal"));
        // one repeated pair inside is fine where the central difference is defined
        let path = DMatrix::from_row_slice(4, 2, &[0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 2.0, 0.0]);
        assert!(Frame::new(&path).is_ok());
        let path = DMatrix::from_row_slice(2, 4, &[0.0; 8]);
        assert!(matches!(Frame::new(&path), Err(LfdError::Shape { .. })));
        let path = DMatrix::from_row_slice(2, 2, &[0.0, 0.0, f64::NAN, 1.0]);
        assert!(matches!(Frame::new(&path), Err(LfdError::NonFinite { .. })));
    }
}
