//! `reward`: the learnt reward of the emulate tier, the paper's eq. (5).
//!
//! ```text
//! R(x; theta, E) = -(x - xN)^T Q (x - xN) - sum_j exp(-(x - O_j)^T Rinv_{c(j)} (x - O_j))
//! ```
//!
//! `xN` is the nominal point, `O_j` the obstacles of environment `E`, `c(j)` the class of obstacle
//! `j`; `Q` and every `Rinv_c` are diagonal with positive entries (stored as their diagonals).
//! The parameter vector of inverse optimal control is
//! `theta = log([diag Q, diag Rinv_{c_1}, ..., diag Rinv_{c_K}])` (`p (1 + K)` values, classes in
//! the order given).
//!
//! Everything here is analytic: value, gradient and Hessian in `x`, the gradient in `theta` and
//! the mixed derivative `d(grad_x R)/d theta`. With `u = x - xN`, `delta_j = x - O_j`,
//! `e_j = exp(-delta_j^T Rinv delta_j)`:
//!
//! ```text
//! grad_x R   = -2 Q u + 2 sum_j e_j Rinv delta_j
//! hess_x R   = -2 Q + sum_j e_j (2 Rinv - 4 Rinv delta_j delta_j^T Rinv)
//! dR/dlog q_i      = -q_i u_i^2
//! dR/dlog r_{c,i}  =  sum_{j in c} e_j r_{c,i} delta_{j,i}^2
//! d grad_x R / dlog q_i     = -2 q_i u_i e_i
//! d grad_x R / dlog r_{c,i} =  sum_{j in c} 2 e_j r_{c,i} delta_{j,i} (e_i - delta_{j,i} Rinv delta_j)
//! ```
//! (`e_i` the i-th unit vector).
//!
//! One implementation serves every caller: these are evaluated by the reward's normal-coordinate
//! form ([`normal`], with the whole space as the basis, `N = I`, `d = x - xN`), the same code the
//! MPC evaluates along the nominal path's normal space.
//!
//! Theta packing lives here only: [`Reward::theta`] packs, [`Reward::from_theta`] (known `p`) and
//! [`Reward::unpack_theta`] (`p` inferred from the length) unpack.

// Index loops over small fixed-size arrays mirror the formulas in the module docs.
#![allow(clippy::needless_range_loop)]
use crate::error::{check_finite, LfdError, Result};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

mod normal;
pub(crate) use normal::{NormalForm, Prediction};

pub use crate::data::Obstacle;

/// An obstacle with its class resolved to an index into [`Reward::classes`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Resolved {
    pub pos: [f64; 3],
    pub class: usize,
}

/// The reward of eq. (5): diagonal `Q` and one diagonal `Rinv` per obstacle class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Reward {
    q: Vec<f64>,
    classes: Vec<String>,
    r_inv: Vec<Vec<f64>>,
}

fn check_positive(name: &str, v: &[f64]) -> Result<()> {
    check_finite(name, v)?;
    if let Some(x) = v.iter().find(|&&x| x <= 0.0) {
        return Err(LfdError::invalid(
            name,
            format!("entries must be positive, got {x}"),
        ));
    }
    Ok(())
}

/// The diagonal of a weight given as its diagonal `(p,)` or as a diagonal `(p, p)` matrix
/// (`values` in row-major order, `shape` the array's shape); [`Reward::new`] checks the entries.
///
/// # Errors
/// `Shape` for any other shape, `InvalidParameter` for a non-zero (or NaN) off-diagonal entry;
/// both named `name`.
pub fn diagonal(name: &str, shape: &[usize], values: &[f64]) -> Result<Vec<f64>> {
    let expected = "(p,) or a diagonal (p, p) matrix";
    match *shape {
        [n] if values.len() == n => Ok(values.to_vec()),
        [n, m] if n == m && values.len() == n * n => {
            let off = (0..n).any(|i| (0..n).any(|j| i != j && values[i * n + j] != 0.0));
            if off {
                return Err(LfdError::invalid(
                    name,
                    "must be diagonal (lfd's Q and R_inv are diagonal)",
                ));
            }
            Ok((0..n).map(|i| values[i * n + i]).collect())
        }
        _ => {
            let dims: Vec<String> = shape.iter().map(|d| d.to_string()).collect();
            let got = match dims.len() {
                1 => format!("({},)", dims[0]),
                _ => format!("({})", dims.join(", ")),
            };
            Err(LfdError::shape(name, expected, got))
        }
    }
}

/// The numbers of an evaluation's result (for the finiteness check of the public evaluations).
trait Values {
    fn values(&self) -> &[f64];
}

impl Values for f64 {
    fn values(&self) -> &[f64] {
        std::slice::from_ref(self)
    }
}

impl Values for DVector<f64> {
    fn values(&self) -> &[f64] {
        self.as_slice()
    }
}

impl Values for DMatrix<f64> {
    fn values(&self) -> &[f64] {
        self.as_slice()
    }
}

impl Reward {
    /// A reward with diagonal `q` (`p = 2` or `3` entries) and `(class, diag Rinv_c)` pairs.
    ///
    /// # Errors
    /// `InvalidParameter` for non-positive or non-finite entries, an empty or repeated class
    /// name, or a diagonal of the wrong length (named `Q` or `R_inv[<class>]`).
    pub fn new(q: Vec<f64>, classes: Vec<(String, Vec<f64>)>) -> Result<Self> {
        let p = q.len();
        if !(p == 2 || p == 3) {
            return Err(LfdError::shape("Q", "(2,) or (3,)", format!("({p},)")));
        }
        check_positive("Q", &q)?;
        let mut names = Vec::with_capacity(classes.len());
        let mut r_inv = Vec::with_capacity(classes.len());
        for (name, r) in classes {
            let arg = format!("R_inv[{name:?}]");
            if name.is_empty() {
                return Err(LfdError::invalid("R_inv", "class names must be non-empty"));
            }
            if names.contains(&name) {
                return Err(LfdError::invalid(
                    "R_inv",
                    format!("class {name:?} given twice"),
                ));
            }
            if r.len() != p {
                return Err(LfdError::shape(
                    arg,
                    format!("({p},)"),
                    format!("({},)", r.len()),
                ));
            }
            check_positive(&arg, &r)?;
            names.push(name);
            r_inv.push(r);
        }
        Ok(Reward {
            q,
            classes: names,
            r_inv,
        })
    }

    /// The reward of `theta = log([diag Q, diag Rinv_c ...])` for `classes` in that order.
    pub fn from_theta(theta: &[f64], classes: &[String], p: usize) -> Result<Self> {
        if !(p == 2 || p == 3) {
            return Err(LfdError::invalid("p", format!("must be 2 or 3, got {p}")));
        }
        let n = p * (1 + classes.len());
        if theta.len() != n {
            return Err(LfdError::shape(
                "theta",
                format!("({n},) = p * (1 + number of classes)"),
                format!("({},)", theta.len()),
            ));
        }
        check_finite("theta", theta)?;
        let ex: Vec<f64> = theta.iter().map(|t| t.exp()).collect();
        let q = ex[..p].to_vec();
        let cl = classes
            .iter()
            .enumerate()
            .map(|(c, name)| (name.clone(), ex[p * (c + 1)..p * (c + 2)].to_vec()))
            .collect();
        Reward::new(q, cl).map_err(|e| match e {
            LfdError::InvalidParameter { reason, .. } => LfdError::invalid("theta", reason),
            e => e,
        })
    }

    /// The reward of log-parameters `theta` for `classes` (in that order), with `p` inferred
    /// from `theta`'s length `p (1 + K)`, `p = 2` or `3`.
    ///
    /// # Errors
    /// `Shape` (named `theta`) if the length is not `2 (1 + K)` or `3 (1 + K)`; `NonFinite` for
    /// NaN or infinite entries.
    pub fn unpack_theta(theta: &[f64], classes: &[String]) -> Result<Self> {
        let per = 1 + classes.len();
        let p = theta.len() / per;
        if theta.len() != p * per || !(p == 2 || p == 3) {
            return Err(LfdError::shape(
                "theta",
                format!("(p (1 + {}),) with p = 2 or 3", classes.len()),
                format!("({},)", theta.len()),
            ));
        }
        Self::from_theta(theta, classes, p)
    }

    /// Spatial dimension `p`.
    pub fn dim(&self) -> usize {
        self.q.len()
    }

    /// Diagonal of `Q`.
    pub fn q(&self) -> &[f64] {
        &self.q
    }

    /// Class names in order.
    pub fn classes(&self) -> &[String] {
        &self.classes
    }

    /// Diagonal of `Rinv` of class number `c`.
    pub fn r_inv(&self, c: usize) -> &[f64] {
        &self.r_inv[c]
    }

    /// Index of a class by name.
    pub(crate) fn class_index(&self, name: &str) -> Option<usize> {
        self.classes.iter().position(|c| c == name)
    }

    /// Number of parameters `p (1 + K)`.
    pub(crate) fn n_theta(&self) -> usize {
        self.dim() * (1 + self.classes.len())
    }

    /// `theta = log([diag Q, diag Rinv_c ...])`.
    pub fn theta(&self) -> Vec<f64> {
        self.q
            .iter()
            .chain(self.r_inv.iter().flatten())
            .map(|v| v.ln())
            .collect()
    }

    /// Checks the obstacles against the reward (dimension, finiteness, known class) and
    /// resolves their classes. `name` is the argument named in errors.
    pub(crate) fn resolve(&self, name: &str, obstacles: &[Obstacle]) -> Result<Vec<Resolved>> {
        let p = self.dim();
        obstacles
            .iter()
            .enumerate()
            .map(|(j, o)| {
                if o.position.len() != p {
                    return Err(LfdError::shape(
                        format!("{name}[{j}].position"),
                        format!("({p},)"),
                        format!("({},)", o.position.len()),
                    ));
                }
                check_finite(name, &o.position)?;
                let class = self.class_index(&o.class).ok_or_else(|| {
                    LfdError::invalid(
                        name,
                        format!(
                            "obstacle {j} has class {:?}, for which the reward has no R_inv \
                             (classes: {:?})",
                            o.class, self.classes
                        ),
                    )
                })?;
                let mut pos = [0.0; 3];
                pos[..p].copy_from_slice(&o.position);
                Ok(Resolved { pos, class })
            })
            .collect()
    }

    fn check_point(&self, name: &str, x: &[f64]) -> Result<()> {
        let p = self.dim();
        if x.len() != p {
            return Err(LfdError::shape(
                name,
                format!("({p},)"),
                format!("({},)", x.len()),
            ));
        }
        check_finite(name, x)
    }

    /// The public evaluations take finite input; a point so far from the nominal point that
    /// `q_i u_i^2` overflows has no finite reward, and that is an error naming `x`, not an
    /// infinity returned.
    fn finite(values: &[f64]) -> Result<()> {
        if values.iter().all(|v| v.is_finite()) {
            Ok(())
        } else {
            Err(LfdError::invalid(
                "x",
                "is so far from `nominal_point` (or an obstacle) that the reward or its \
                 derivatives overflow the float range",
            ))
        }
    }

    /// The public evaluations' one path: check `x` and `nominal` (named), resolve the
    /// obstacles' classes, evaluate with `eval`, and refuse a result that is not finite.
    fn evaluate<T: Values>(
        &self,
        x: &[f64],
        nominal: &[f64],
        obstacles: &[Obstacle],
        eval: impl FnOnce(&Self, &[f64], &[f64], &[Resolved]) -> T,
    ) -> Result<T> {
        self.check_point("x", x)?;
        self.check_point("nominal_point", nominal)?;
        let obs = self.resolve("obstacles", obstacles)?;
        let v = eval(self, x, nominal, &obs);
        Self::finite(v.values())?;
        Ok(v)
    }

    /// `R(x)` at a point `x` with nominal point `nominal`.
    pub fn value(&self, x: &[f64], nominal: &[f64], obstacles: &[Obstacle]) -> Result<f64> {
        self.evaluate(x, nominal, obstacles, Self::value_resolved)
    }

    /// `grad_x R` (`p` entries).
    pub fn gradient(
        &self,
        x: &[f64],
        nominal: &[f64],
        obstacles: &[Obstacle],
    ) -> Result<DVector<f64>> {
        self.evaluate(x, nominal, obstacles, Self::gradient_resolved)
    }

    /// `hess_x R` (`p x p`).
    pub fn hessian(
        &self,
        x: &[f64],
        nominal: &[f64],
        obstacles: &[Obstacle],
    ) -> Result<DMatrix<f64>> {
        self.evaluate(x, nominal, obstacles, Self::hessian_resolved)
    }

    /// `dR/dtheta` (`n_theta` entries, theta the log-parameters).
    pub fn theta_gradient(
        &self,
        x: &[f64],
        nominal: &[f64],
        obstacles: &[Obstacle],
    ) -> Result<DVector<f64>> {
        self.evaluate(x, nominal, obstacles, Self::theta_gradient_resolved)
    }

    /// The mixed derivative `d(grad_x R)/dtheta` (`p x n_theta`).
    pub fn mixed(
        &self,
        x: &[f64],
        nominal: &[f64],
        obstacles: &[Obstacle],
    ) -> Result<DMatrix<f64>> {
        self.evaluate(x, nominal, obstacles, Self::mixed_resolved)
    }

    /// The whole-space normal form at `nominal` (`N = I`) and the offset `d = x - xN`.
    fn at_point(&self, x: &[f64], nominal: &[f64], obs: &[Resolved]) -> (NormalForm<3>, [f64; 3]) {
        let mut d = [0.0; 3];
        for i in 0..self.dim() {
            d[i] = x[i] - nominal[i];
        }
        (normal::at_point(self, nominal, obs), d)
    }

    fn value_resolved(&self, x: &[f64], nominal: &[f64], obs: &[Resolved]) -> f64 {
        let (form, d) = self.at_point(x, nominal, obs);
        -form.cost(0, &d, &mut [0.0; 3], None)
    }

    fn gradient_resolved(&self, x: &[f64], nominal: &[f64], obs: &[Resolved]) -> DVector<f64> {
        let (form, d) = self.at_point(x, nominal, obs);
        let mut g = [0.0; 3];
        form.cost(0, &d, &mut g, None);
        DVector::from_fn(self.dim(), |i, _| -g[i])
    }

    fn hessian_resolved(&self, x: &[f64], nominal: &[f64], obs: &[Resolved]) -> DMatrix<f64> {
        let (form, d) = self.at_point(x, nominal, obs);
        let mut h = [[0.0; 3]; 3];
        form.cost(0, &d, &mut [0.0; 3], Some(&mut h));
        let p = self.dim();
        DMatrix::from_fn(p, p, |i, k| -h[i][k])
    }

    fn theta_gradient_resolved(
        &self,
        x: &[f64],
        nominal: &[f64],
        obs: &[Resolved],
    ) -> DVector<f64> {
        let (form, d) = self.at_point(x, nominal, obs);
        let mut g = vec![0.0; self.n_theta()];
        form.theta_gradient(0, &d, &mut g);
        DVector::from_iterator(g.len(), g.into_iter().map(|v| -v))
    }

    fn mixed_resolved(&self, x: &[f64], nominal: &[f64], obs: &[Resolved]) -> DMatrix<f64> {
        let (form, d) = self.at_point(x, nominal, obs);
        let (p, nt) = (self.dim(), self.n_theta());
        let mut m = vec![0.0; p * nt];
        form.mixed(0, &d, &mut m);
        DMatrix::from_fn(p, nt, |i, k| -m[i * nt + k])
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn diagonal_of_a_vector_or_a_diagonal_matrix() {
        assert_eq!(diagonal("Q", &[2], &[1.0, 2.0]).unwrap(), vec![1.0, 2.0]);
        let m = [1.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 3.0];
        assert_eq!(diagonal("Q", &[3, 3], &m).unwrap(), vec![1.0, 2.0, 3.0]);
        let named = |e: LfdError, text: &str| {
            let msg = e.to_string();
            assert!(msg.contains("`Q`") && msg.contains(text), "{msg}");
        };
        named(
            diagonal("Q", &[2, 2], &[1.0, 2.0, 0.0, 1.0]).unwrap_err(),
            "must be diagonal",
        );
        named(
            diagonal("Q", &[2, 2], &[1.0, f64::NAN, 0.0, 1.0]).unwrap_err(),
            "must be diagonal",
        );
        named(diagonal("Q", &[2, 3], &[0.0; 6]).unwrap_err(), "(2, 3)");
        named(
            diagonal("Q", &[1, 2, 2], &[0.0; 4]).unwrap_err(),
            "(1, 2, 2)",
        );
        // the entries are Reward::new's to check
        assert_eq!(diagonal("Q", &[2], &[-1.0, f64::NAN]).unwrap()[0], -1.0);
    }

    fn reward(p: usize) -> Reward {
        let q = vec![200.0, 150.0, 120.0][..p].to_vec();
        Reward::new(
            q,
            vec![
                ("marker".into(), vec![475.8, 8576.3, 1000.0][..p].to_vec()),
                ("cup".into(), vec![3000.0, 900.0, 2000.0][..p].to_vec()),
            ],
        )
        .unwrap()
    }

    fn obstacles(p: usize, pos: &[f64]) -> Vec<Obstacle> {
        vec![
            Obstacle::new(pos[..p].to_vec(), "marker"),
            Obstacle::new(pos[3..3 + p].to_vec(), "cup"),
            Obstacle::new(pos[6..6 + p].to_vec(), "marker"),
        ]
    }

    #[test]
    fn value_matches_the_formula() {
        let r = reward(2);
        let x = [0.01, 0.02];
        let xn = [0.0, 0.0];
        let obs = vec![Obstacle::new(vec![0.0, 0.03], "marker")];
        let expected = -(200.0 * 1e-4 + 150.0 * 4e-4) - f64::exp(-(475.8 * 1e-4 + 8576.3 * 1e-4));
        let v = r.value(&x, &xn, &obs).unwrap();
        assert!((v - expected).abs() < 1e-14);
    }

    #[test]
    fn theta_round_trips() {
        let r = reward(3);
        let th = r.theta();
        assert_eq!(th.len(), 9);
        let r2 = Reward::from_theta(&th, r.classes(), 3).unwrap();
        for (a, b) in r.q().iter().zip(r2.q()) {
            assert!((a - b).abs() < 1e-12 * a);
        }
        assert!(Reward::from_theta(&th[..8], r.classes(), 3).is_err());
        // p inferred from the length: 9 = 3 (1 + 2)
        assert_eq!(Reward::unpack_theta(&th, r.classes()).unwrap(), r2);
        let e = Reward::unpack_theta(&th[..8], r.classes()).unwrap_err();
        assert!(e.to_string().contains("`theta`"), "{e}");
        let e = Reward::unpack_theta(&th[..3], r.classes()).unwrap_err();
        assert!(e.to_string().contains("`theta`"), "{e}");
    }

    #[test]
    fn bad_parameters_are_named() {
        let e = Reward::new(vec![1.0, -1.0], vec![]).unwrap_err();
        assert!(e.to_string().contains("`Q`"), "{e}");
        let e = Reward::new(vec![1.0, f64::NAN], vec![]).unwrap_err();
        assert!(e.to_string().contains("`Q`"), "{e}");
        let e = Reward::new(vec![1.0, 1.0], vec![("cup".into(), vec![1.0, 0.0])]).unwrap_err();
        assert!(e.to_string().contains("R_inv[\"cup\"]"), "{e}");
        let e = Reward::new(vec![1.0, 1.0], vec![("cup".into(), vec![1.0])]).unwrap_err();
        assert!(e.to_string().contains("R_inv[\"cup\"]"), "{e}");
        let r = reward(2);
        let e = r
            .value(
                &[0.0, 0.0],
                &[0.0, 0.0],
                &[Obstacle::new(vec![0.0, 0.0], "box")],
            )
            .unwrap_err();
        assert!(e.to_string().contains("`obstacles`") && e.to_string().contains("box"));
        assert!(r.value(&[0.0], &[0.0, 0.0], &[]).is_err());
    }

    /// Central differences of `f` at `x` with step `h`.
    fn central(f: &dyn Fn(&[f64]) -> f64, x: &[f64], h: f64) -> Vec<f64> {
        (0..x.len())
            .map(|i| {
                let mut a = x.to_vec();
                let mut b = x.to_vec();
                a[i] += h;
                b[i] -= h;
                (f(&a) - f(&b)) / (2.0 * h)
            })
            .collect()
    }

    fn close(a: f64, b: f64, rel: f64, abs: f64) -> bool {
        (a - b).abs() <= abs + rel * a.abs().max(b.abs())
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(200))]

        /// Gradient and Hessian in x against central differences: step 1e-6 (m), tolerance
        /// 1e-6 relative + 1e-6 absolute (the values are O(1) to O(1e3)).
        #[test]
        fn x_derivatives_match_central_differences(
            p in 2usize..=3,
            x in proptest::collection::vec(-0.05f64..0.05, 3),
            xn in proptest::collection::vec(-0.05f64..0.05, 3),
            pos in proptest::collection::vec(-0.05f64..0.05, 9),
        ) {
            let r = reward(p);
            let obs = obstacles(p, &pos);
            let xn = &xn[..p];
            let x = &x[..p];
            let f = |y: &[f64]| r.value(y, xn, &obs).unwrap();
            let g = r.gradient(x, xn, &obs).unwrap();
            let fd = central(&f, x, 1e-6);
            for i in 0..p {
                prop_assert!(close(g[i], fd[i], 1e-6, 1e-6), "grad {i}: {} vs {}", g[i], fd[i]);
            }
            let h = r.hessian(x, xn, &obs).unwrap();
            for k in 0..p {
                let gk = |y: &[f64]| r.gradient(y, xn, &obs).unwrap()[k];
                let fd = central(&gk, x, 1e-6);
                for i in 0..p {
                    prop_assert!(close(h[(k, i)], fd[i], 1e-6, 1e-4),
                        "hess ({k},{i}): {} vs {}", h[(k, i)], fd[i]);
                }
            }
        }

        /// Derivatives in theta (log-parameters) and the mixed derivative d(grad_x R)/dtheta,
        /// against central differences in theta: step 1e-6, tolerance 1e-6 relative + 1e-7
        /// absolute (value derivatives) / 1e-5 absolute (gradient derivatives).
        #[test]
        fn theta_derivatives_match_central_differences(
            p in 2usize..=3,
            x in proptest::collection::vec(-0.05f64..0.05, 3),
            xn in proptest::collection::vec(-0.05f64..0.05, 3),
            pos in proptest::collection::vec(-0.05f64..0.05, 9),
        ) {
            let r = reward(p);
            let classes = r.classes().to_vec();
            let obs = obstacles(p, &pos);
            let xn = &xn[..p];
            let x = &x[..p];
            let th = r.theta();
            let at = |t: &[f64]| Reward::from_theta(t, &classes, p).unwrap();
            let f = |t: &[f64]| at(t).value(x, xn, &obs).unwrap();
            let g = r.theta_gradient(x, xn, &obs).unwrap();
            let fd = central(&f, &th, 1e-6);
            for i in 0..th.len() {
                prop_assert!(close(g[i], fd[i], 1e-6, 1e-7), "dtheta {i}: {} vs {}", g[i], fd[i]);
            }
            let m = r.mixed(x, xn, &obs).unwrap();
            for k in 0..p {
                let gk = |t: &[f64]| at(t).gradient(x, xn, &obs).unwrap()[k];
                let fd = central(&gk, &th, 1e-6);
                for i in 0..th.len() {
                    prop_assert!(close(m[(k, i)], fd[i], 1e-6, 1e-5),
                        "mixed ({k},{i}): {} vs {}", m[(k, i)], fd[i]);
                }
            }
        }
    }
}
