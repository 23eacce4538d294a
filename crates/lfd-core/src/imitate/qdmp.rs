//! `qdmp`: the quaternion (orientation) DMP of Ude, Nemec, Petric and Morimoto (ICRA 2014), the
//! rotation part of a Cartesian DMP, as movement_primitives' `CartesianDMP` uses it.
//!
//! The orientation `q(t)` (a unit quaternion, see [`crate::numeric::quat`]) with angular velocity
//! `omega` (world frame) follows
//!
//! ```text
//! canonical system   tau ds/dt = -alpha_s s                        (the position DMP's phase)
//! transformation     tau^2 domega/dt = alpha_z (beta_z log(g q*) - tau omega) - c s + F(s)
//!                    dq/dt = 1/2 (0, omega) q
//! forcing            F(s) = s sum_i psi_i(s) w_i / sum_i psi_i(s)   (3 rows of weights)
//! ```
//!
//! with `log(g q*)` the rotation vector from `q` to the goal `g`, `c = 0` for the `"plain"`
//! formulation (Ude et al.; movement_primitives without smooth scaling) and
//! `c = alpha_z beta_z log(g q0*)` for `"2013"` (movement_primitives' `smooth_scaling`). The
//! phase, basis, centres, widths and the regression are the position DMP's
//! ([`crate::dmp`], the same [`DmpParams`]), so a pose DMP built from one `DmpParams` moves
//! position and orientation on one phase, in step.
//!
//! **Fit.** From `q_k` at `t_k = k dt` (`tau = (n - 1) dt`), with `omega` by the quaternion
//! finite differences of pytransform3d's `quaternion_gradient`
//! (`omega_0 = log(q_1 q_0*) / dt`, `omega_k = log(q_{k+1} q_{k-1}*) / (2 dt)`,
//! `omega_{n-1} = log(q_{n-1} q_{n-2}*) / dt`) and `domega` by `numpy.gradient` of `omega`
//! (both zero at the last sample with `rest_at_end`), the target forcing is
//!
//! ```text
//! f_k = tau^2 domega_k - alpha_z (beta_z log(g q_k*) - tau omega_k)  (+ alpha_z beta_z log(g q0*) s_k for 2013)
//! ```
//!
//! It is the position DMP's target for the tangent coordinates `p_k = -log(g q_k*)` (whose goal
//! is 0 and `g_p - p_k = log(g q_k*)`) with the velocities and accelerations given, so the
//! weights are learnt by [`Dmp::fit`] itself (LWR or least squares).
//!
//! **Rollout.** The geometric Euler step of Ude et al. on `m` equal sub-steps `h` per output step
//! (the phase at the end of each sub-step, as movement_primitives'
//! `dmp_step_quaternion`): `omega += h domega`, then `q <- exp(h omega) q`, renormalised, so
//! every sample is a unit quaternion to round-off. With `m` such that `h = 1 ms` this is
//! movement_primitives' integration with `int_dt = 0.001`.
//!
//! **Reaching the goal** (`reach_goal`). As for positions ([`crate::dmp::integrate`]): with
//! `e = log(g q(tau)*)` the end error, the rollout returned is `exp(sigma(t) e) q(t)` (and
//! `omega + sigma'(t) e`, first order in `e`) with the same blend `sigma` (0 on the first half,
//! 1 at `tau`), so it ends at `g` to round-off.
//!
//! **Equivariance.** Rotating the demonstration and the new start and goal by a fixed rotation
//! `r` (`q_k -> r q_k`) rotates every rotation vector above by `R(r)`; the regression is linear
//! and per coordinate, so the weights rotate too and the rollout is `r q(t)` (tested). A fixed
//! change of the tool frame (`q_k -> q_k r`) leaves every `log(a b*)` unchanged, and the rollout
//! is `q(t) r`.

use serde::{Deserialize, Serialize};

use crate::dmp::integrate::goal_blend;
use crate::dmp::{Dmp, DmpParams, FitData, Formulation, CANCEL_STEPS, MAX_TOTAL_SUBSTEPS};
use crate::numeric::quat::{self, Quat};
use crate::{LfdError, Result};

/// A fitted quaternion DMP. Serialisable (serde).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct QDmp {
    /// The forcing weights (3 rows) and the shared phase / basis settings, learnt on the
    /// tangent coordinates (see the module docs).
    forcing: Dmp,
    /// Demonstrated start orientation.
    start: Quat,
    /// Demonstrated goal orientation.
    goal: Quat,
}

/// Where an orientation rollout goes and for how long. `None` fields take the demonstration's
/// values.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct QRolloutSpec {
    /// New start orientation (a unit quaternion).
    pub start: Option<Quat>,
    /// New goal orientation (a unit quaternion).
    pub goal: Option<Quat>,
    /// Movement duration `tau` (default: the demonstration's).
    pub duration: Option<f64>,
    /// Output samples on `[0, tau]` (default: `n_samples`, as for positions).
    pub n_steps: Option<usize>,
    /// Euler sub-steps per output step (default: at least the params' `substeps`, more when the
    /// output step is coarse, `h max(alpha_z, sqrt(alpha_z beta_z)) / tau <= 0.5`).
    pub substeps: Option<usize>,
}

/// A rolled-out orientation path.
#[derive(Debug, Clone, PartialEq)]
pub struct QTrajectory {
    /// Number of samples.
    pub n_steps: usize,
    /// Sample times `t_k = k tau / (n_steps - 1)`.
    pub t: Vec<f64>,
    /// Unit quaternions, `q[4 k + i]`, sign-continuous.
    pub q: Vec<f64>,
    /// Angular velocities (world frame), `omega[3 k + i]`.
    pub omega: Vec<f64>,
}

/// `numpy.gradient`'s stencil at sample `k` of `n` sampled at `dt`: the samples `(a, b)` and the
/// divisor of `(x_a - x_b) / div` (central inside, one-sided at the two ends).
fn stencil(k: usize, n: usize, dt: f64) -> (usize, usize, f64) {
    if k == 0 {
        (1, 0, dt)
    } else if k == n - 1 {
        (n - 1, n - 2, dt)
    } else {
        (k + 1, k - 1, 2.0 * dt)
    }
}

/// `numpy.gradient` of rows of 3 sampled at `dt`.
fn gradient3(x: &[[f64; 3]], dt: f64) -> Vec<[f64; 3]> {
    let n = x.len();
    (0..n)
        .map(|k| {
            let (a, b, div) = stencil(k, n, dt);
            [
                (x[a][0] - x[b][0]) / div,
                (x[a][1] - x[b][1]) / div,
                (x[a][2] - x[b][2]) / div,
            ]
        })
        .collect()
}

fn check_formulation(params: &DmpParams) -> Result<()> {
    match params.formulation() {
        Formulation::Plain | Formulation::Pastor2013 => Ok(()),
        f => Err(LfdError::invalid(
            "formulation",
            format!(
                "the quaternion DMP supports \"plain\" (Ude et al. 2014) and \"2013\" (with the \
                 goal-shift term), got {:?}",
                f.to_string()
            ),
        )),
    }
}

/// `q` checked as a unit quaternion (finite, norm within the tolerance) and normalised.
pub(crate) fn quat_arg(name: &str, q: &Quat) -> Result<Quat> {
    let mut v = q.to_vec();
    quat::check_unit_rows(name, &mut v)?;
    Ok([v[0], v[1], v[2], v[3]])
}

impl QDmp {
    /// Learns a quaternion DMP from `orientations` (row-major `(n, 4)`, unit quaternions
    /// `(w, x, y, z)`, `n >= 2`) sampled every `dt`. The samples are checked (finite, norm within
    /// [`quat::UNIT_TOL`] of 1), normalised and made sign-continuous first.
    pub fn fit(params: &DmpParams, orientations: &[f64], dt: f64) -> Result<QDmp> {
        params.validate()?;
        check_formulation(params)?;
        let mut q = orientations.to_vec();
        quat::check_unit_rows("orientations", &mut q)?;
        let n = q.len() / 4;
        if n < 2 {
            return Err(LfdError::invalid(
                "orientations",
                format!("needs at least 2 samples, got {n}"),
            ));
        }
        if !(dt.is_finite() && dt > 0.0) {
            return Err(LfdError::invalid(
                "dt",
                format!("must be a finite number > 0, got {dt}"),
            ));
        }
        quat::make_continuous(&mut q);
        let at = |k: usize| -> Quat { [q[4 * k], q[4 * k + 1], q[4 * k + 2], q[4 * k + 3]] };
        let (start, goal) = (at(0), at(n - 1));
        // Angular velocities (pytransform3d's quaternion_gradient) and accelerations.
        let mut omega: Vec<[f64; 3]> = (0..n)
            .map(|k| {
                let (a, b, div) = stencil(k, n, dt);
                let r = quat::difference(&at(a), &at(b));
                [r[0] / div, r[1] / div, r[2] / div]
            })
            .collect();
        if params.rest_at_end() {
            omega[n - 1] = [0.0; 3];
        }
        let mut domega = gradient3(&omega, dt);
        if params.rest_at_end() {
            domega[n - 1] = [0.0; 3];
        }
        // Tangent coordinates p_k = -log(g q_k*): goal 0, g_p - p_k = log(g q_k*).
        let mut p = Vec::with_capacity(3 * n);
        for k in 0..n {
            let r = if k == n - 1 {
                [0.0; 3]
            } else {
                quat::difference(&goal, &at(k))
            };
            p.extend(r.iter().map(|v| -v));
        }
        let vel: Vec<f64> = omega.iter().flatten().copied().collect();
        let acc: Vec<f64> = domega.iter().flatten().copied().collect();
        let forcing = Dmp::fit(
            params,
            FitData {
                path: &p,
                n,
                dim: 3,
                dt,
                velocities: Some(&vel),
                accelerations: Some(&acc),
            },
            &crate::error::never,
        )?;
        Ok(QDmp {
            forcing,
            start,
            goal,
        })
    }

    /// The hyper-parameters (shared with the position DMP).
    pub(crate) fn params(&self) -> &DmpParams {
        self.forcing.params()
    }
    /// Forcing weights, 3 rows of `n_basis`.
    pub fn weights(&self) -> &[Vec<f64>] {
        self.forcing.weights()
    }
    /// Demonstrated start orientation.
    pub fn start(&self) -> Quat {
        self.start
    }
    /// Demonstrated goal orientation.
    pub fn goal(&self) -> Quat {
        self.goal
    }
    /// Number of demonstrated samples.
    pub fn n_samples(&self) -> usize {
        self.forcing.n_samples()
    }
    /// Sample spacing of the demonstration.
    pub fn dt(&self) -> f64 {
        self.forcing.dt()
    }
    /// The demonstration's duration.
    pub fn duration(&self) -> f64 {
        self.forcing.duration()
    }

    /// Checks a deserialised model.
    pub fn validate(&self) -> Result<()> {
        self.forcing.validate()?;
        check_formulation(self.params()).map_err(|e| LfdError::Format(e.to_string()))?;
        if self.forcing.dim() != 3 {
            return Err(LfdError::Format(
                "quaternion DMP: the forcing must have 3 rows".into(),
            ));
        }
        for (name, q) in [
            ("start_orientation", &self.start),
            ("goal_orientation", &self.goal),
        ] {
            quat_arg(name, q).map_err(|e| LfdError::Format(format!("quaternion DMP: {e}")))?;
        }
        Ok(())
    }

    /// The work of a rollout in sub-steps (for the bindings' choice of a Ctrl-C watcher).
    pub fn rollout_work(&self, spec: &QRolloutSpec) -> usize {
        spec.n_steps
            .unwrap_or(self.n_samples())
            .saturating_mul(spec.substeps.unwrap_or(self.params().substeps()).max(1))
    }

    /// Rolls out to a new start / goal orientation and duration (see [`QRolloutSpec`]),
    /// polling `cancel` every [`CANCEL_STEPS`] output steps.
    pub fn rollout(
        &self,
        spec: &QRolloutSpec,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<QTrajectory> {
        let p = self.params();
        let y0 = match &spec.start {
            Some(q) => quat_arg("start_orientation", q)?,
            None => self.start,
        };
        let g = match &spec.goal {
            Some(q) => quat_arg("goal_orientation", q)?,
            None => self.goal,
        };
        let tau = match spec.duration {
            Some(t) if t.is_finite() && t > 0.0 => t,
            Some(t) => {
                return Err(LfdError::invalid(
                    "duration",
                    format!("must be a finite number > 0, got {t}"),
                ))
            }
            None => self.duration(),
        };
        let n_steps = match spec.n_steps {
            Some(n) if n < 2 => {
                return Err(LfdError::invalid(
                    "n_steps",
                    format!("must be at least 2, got {n}"),
                ))
            }
            Some(n) => n,
            None => self.n_samples(),
        };
        let substeps = match spec.substeps {
            Some(0) => {
                return Err(LfdError::invalid("substeps", "must be at least 1, got 0"));
            }
            Some(m) => m,
            None => {
                let lam = p.alpha_z().max((p.alpha_z() * p.beta_z()).sqrt());
                let need = (lam / 0.5 / (n_steps - 1) as f64 - 1e-9).ceil();
                if need.is_finite() && need > p.substeps() as f64 {
                    need.min(MAX_TOTAL_SUBSTEPS as f64 + 1.0) as usize
                } else {
                    p.substeps()
                }
            }
        };
        let total = match (n_steps - 1).checked_mul(substeps) {
            Some(t) if t <= MAX_TOTAL_SUBSTEPS => t,
            _ => {
                return Err(LfdError::invalid(
                    "n_steps",
                    format!("(n_steps - 1) * substeps must be at most {MAX_TOTAL_SUBSTEPS}"),
                ))
            }
        };
        crate::error::check_alloc("n_steps", total.saturating_mul(4 * 8))?;
        let h = tau / total as f64;
        let a_s = p.alpha_s();
        // The phase at the end of every sub-step and the forcing there.
        let s: Vec<f64> = (1..=total)
            .map(|j| (-a_s * (j as f64 * h) / tau).exp())
            .collect();
        let f = self.forcing.forcing(&s)?;
        let (az, bz) = (p.alpha_z(), p.beta_z());
        let shift = match p.formulation() {
            Formulation::Pastor2013 => {
                let r = quat::difference(&g, &y0);
                [az * bz * r[0], az * bz * r[1], az * bz * r[2]]
            }
            _ => [0.0; 3],
        };
        let mut q = Vec::with_capacity(4 * n_steps);
        let mut omega = Vec::with_capacity(3 * n_steps);
        let mut y = y0;
        let mut w = [0.0f64; 3];
        q.extend_from_slice(&y);
        omega.extend_from_slice(&w);
        let tau2 = tau * tau;
        for k in 1..n_steps {
            if k.is_multiple_of(CANCEL_STEPS) {
                crate::error::poll(cancel)?;
            }
            for j in (k - 1) * substeps..k * substeps {
                let r = quat::difference(&g, &y);
                let sj = s[j];
                let fj = &f[3 * j..3 * j + 3];
                for i in 0..3 {
                    let a = (az * (bz * r[i] - tau * w[i]) - shift[i] * sj + fj[i]) / tau2;
                    w[i] += h * a;
                }
                y = quat::normalize(&quat::mul(&quat::exp(&[h * w[0], h * w[1], h * w[2]]), &y));
            }
            q.extend_from_slice(&y);
            omega.extend_from_slice(&w);
        }
        let t: Vec<f64> = (0..n_steps)
            .map(|k| k as f64 * tau / (n_steps - 1) as f64)
            .collect();
        if p.reach_goal() {
            let e = quat::difference(&g, &y);
            for k in 0..n_steps {
                let [sg, sd, _] = goal_blend(t[k], tau, az);
                if sg == 0.0 && sd == 0.0 {
                    continue;
                }
                let qk = [q[4 * k], q[4 * k + 1], q[4 * k + 2], q[4 * k + 3]];
                let c = quat::normalize(&quat::mul(
                    &quat::exp(&[sg * e[0], sg * e[1], sg * e[2]]),
                    &qk,
                ));
                q[4 * k..4 * k + 4].copy_from_slice(&c);
                for i in 0..3 {
                    omega[3 * k + i] += sd * e[i];
                }
            }
        }
        quat::make_continuous(&mut q);
        Ok(QTrajectory {
            n_steps,
            t,
            q,
            omega,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numeric::quat::{angle, exp, mul, norm};

    /// A smooth orientation path from rest: `exp(r(t)) q0` with `r(t)` a smooth curve, `n` samples.
    pub(crate) fn test_orientations(n: usize, q0: Quat) -> (Vec<f64>, f64) {
        let dt = 1.0 / (n - 1) as f64;
        let mut q = Vec::with_capacity(4 * n);
        for k in 0..n {
            let t = k as f64 * dt;
            let b = t * t * (3.0 - 2.0 * t);
            let r = [
                1.2 * b,
                0.6 * (std::f64::consts::PI * t).sin().powi(2),
                -0.8 * b + 0.3 * t * t,
            ];
            q.extend_from_slice(&mul(&exp(&r), &q0));
        }
        (q, dt)
    }

    fn row(q: &[f64], k: usize) -> Quat {
        [q[4 * k], q[4 * k + 1], q[4 * k + 2], q[4 * k + 3]]
    }

    #[test]
    fn reproduces_the_demo_reaches_new_goals_with_unit_samples() {
        let q0 = quat::normalize(&[0.9, 0.1, -0.3, 0.2]);
        let (q, dt) = test_orientations(301, q0);
        let params = DmpParams::new(30).unwrap();
        let m = QDmp::fit(&params, &q, dt).unwrap();
        let tr = m
            .rollout(&QRolloutSpec::default(), &crate::error::never)
            .unwrap();
        assert_eq!(tr.n_steps, 301);
        let err = (0..301)
            .map(|k| angle(&row(&tr.q, k), &row(&q, k)))
            .fold(0.0, f64::max);
        assert!(err < 0.02, "{err}");
        let g = quat::normalize(&[0.2, 0.7, 0.1, -0.4]);
        let s = quat::normalize(&[0.5, -0.5, 0.5, 0.5]);
        // Without the goal correction the DMP stops short of a far new goal (its phase is still
        // 0.01 at tau); with it the goal is reached to round-off.
        for (reach, lo, hi) in [(true, 0.0, 1e-12), (false, 1e-3, 0.2)] {
            let m = QDmp::fit(&params.clone().with_reach_goal(reach), &q, dt).unwrap();
            let tr = m
                .rollout(
                    &QRolloutSpec {
                        start: Some(s),
                        goal: Some(g),
                        duration: Some(2.0),
                        ..Default::default()
                    },
                    &crate::error::never,
                )
                .unwrap();
            assert_eq!(tr.n_steps, 301);
            assert!(angle(&row(&tr.q, 0), &s) < 1e-15);
            let e = angle(&row(&tr.q, tr.n_steps - 1), &g);
            assert!(lo <= e && e < hi, "reach_goal {reach}: {e}");
            for k in 0..tr.n_steps {
                assert!((norm(&row(&tr.q, k)) - 1.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn rotating_the_demo_rotates_the_rollout() {
        let q0 = quat::normalize(&[0.3, 0.1, 0.9, 0.2]);
        let (q, dt) = test_orientations(200, q0);
        let r = quat::normalize(&[0.4, -0.7, 0.2, 0.5]);
        let (s, g) = (
            quat::normalize(&[1.0, 0.2, 0.0, 0.1]),
            quat::normalize(&[0.1, 0.3, -0.9, 0.2]),
        );
        let rot = |v: &[f64], left: bool| -> Vec<f64> {
            (0..v.len() / 4)
                .flat_map(|k| {
                    if left {
                        mul(&r, &row(v, k))
                    } else {
                        mul(&row(v, k), &r)
                    }
                })
                .collect()
        };
        for f in [Formulation::Plain, Formulation::Pastor2013] {
            let params = DmpParams::new(20).unwrap().with_formulation(f);
            let spec = QRolloutSpec {
                start: Some(s),
                goal: Some(g),
                ..Default::default()
            };
            let base = QDmp::fit(&params, &q, dt)
                .unwrap()
                .rollout(&spec, &crate::error::never)
                .unwrap();
            for left in [true, false] {
                let m = QDmp::fit(&params, &rot(&q, left), dt).unwrap();
                let (s2, g2) = if left {
                    (mul(&r, &s), mul(&r, &g))
                } else {
                    (mul(&s, &r), mul(&g, &r))
                };
                let tr = m
                    .rollout(
                        &QRolloutSpec {
                            start: Some(s2),
                            goal: Some(g2),
                            ..Default::default()
                        },
                        &crate::error::never,
                    )
                    .unwrap();
                let want = rot(&base.q, left);
                let err = (0..tr.n_steps)
                    .map(|k| angle(&row(&tr.q, k), &row(&want, k)))
                    .fold(0.0, f64::max);
                assert!(err < 1e-9, "{f:?} left {left}: {err}");
            }
        }
    }

    #[test]
    fn sign_flips_in_the_input_do_not_change_the_model() {
        let (q, dt) = test_orientations(100, quat::IDENTITY);
        let mut flipped = q.clone();
        for k in (3..100).step_by(7) {
            flipped[4 * k..4 * k + 4].iter_mut().for_each(|v| *v = -*v);
        }
        let p = DmpParams::new(15).unwrap();
        assert_eq!(
            QDmp::fit(&p, &q, dt).unwrap(),
            QDmp::fit(&p, &flipped, dt).unwrap()
        );
    }

    #[test]
    fn bad_input_names_the_argument() {
        let (q, dt) = test_orientations(50, quat::IDENTITY);
        let p = DmpParams::new(10).unwrap();
        let mut bad = q.clone();
        bad[8] = 2.0;
        let e = QDmp::fit(&p, &bad, dt).unwrap_err();
        assert!(e.to_string().contains("`orientations`"), "{e}");
        bad[8] = f64::NAN;
        assert!(QDmp::fit(&p, &bad, dt).is_err());
        assert!(QDmp::fit(&p, &q[..198], dt).is_err());
        assert!(QDmp::fit(&p, &q, 0.0).is_err());
        let e = QDmp::fit(
            &p.clone().with_formulation(Formulation::Ijspeert2002),
            &q,
            dt,
        )
        .unwrap_err();
        assert!(e.to_string().contains("`formulation`"));
        let m = QDmp::fit(&p, &q, dt).unwrap();
        let e = m
            .rollout(
                &QRolloutSpec {
                    goal: Some([1.0, 1.0, 0.0, 0.0]),
                    ..Default::default()
                },
                &crate::error::never,
            )
            .unwrap_err();
        assert!(e.to_string().contains("`goal_orientation`"));
        let json = serde_json::to_string(&m).unwrap();
        let back: QDmp = serde_json::from_str(&json).unwrap();
        back.validate().unwrap();
        assert_eq!(back, m);
    }
}
