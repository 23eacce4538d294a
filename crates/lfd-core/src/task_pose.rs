//! `task_pose`: the orientation part of a [`crate::task::TaskModel`] fitted on demos with
//! orientations (full pose, docs/pose.md).
//!
//! With demos `d = 1..D` of `T_d` positions `x_d` and unit quaternions `q_d` (`w, x, y, z`),
//! [`PoseTier::fit`] runs
//! 1. **mimic**: a Riemannian mixture over `(t, x, q)` with `t = k / (T_d - 1)` on `[0, 1]`
//!    ([`PoseGmm::fit`], the task's `n_components`, at most 100 EM iterations, tolerance `1e-6`,
//!    `reg_covar = 1e-6`), regressed at the nominal path's `T` times `t_i = i / (T - 1)`
//!    ([`PoseGmm::regress`]): the nominal orientation `qN` (`T x 4`) and its covariance in the
//!    tangent space at `qN_i` (rotation vectors, rad^2, `T` matrices `3 x 3`);
//!    with the refinement (`refine_rounds > 0`, the default), `qN` is instead the demos' mean
//!    orientation at those times (each demo by slerp at equal normalised time, the Karcher mean
//!    of the demos): the positions' refined nominal is the demos' mean less their detours, and an
//!    orientation has no detour to take out (on the dVRK trials the GMR's K = 5 components lose
//!    to the mean: docs/real-data.md);
//! 2. **imitate**: a quaternion DMP ([`QDmp::fit`]) of `qN` at `dt = 1 / (T - 1)` (unit
//!    duration, the phase of the position DMP) with the task's DMP settings, in the `"2013"` form
//!    when those use `"2002"` or `"invariant"` (per-coordinate amplitudes and the start-goal
//!    frame have no quaternion counterpart).
//!
//! The obstacle exclusion of the position nominal is not applied: an obstacle is a point to keep
//! the tool's position away from, and says nothing about how it is held; leaving the orientation
//! samples near obstacles out would drop exactly the samples where the demonstrator turned the
//! tool to pass it.
//!
//! **Emulate**: the MPC plans positions only; planned point `i` lies on the normal line at
//! nominal point `i`, so its progress along the nominal is `i` and its orientation is sample `i`
//! of [`PoseTier::rollout`], the DMP-carried nominal orientation (in step with the position).

use nalgebra::DMatrix;

use crate::condition::{bracket, clamped_spline, Conditioning, Observation};
use crate::dmp::Formulation;
use crate::error::{LfdError, Result};
use crate::numeric::quat::{self, Quat};
use crate::pose::PoseGmm;
use crate::qdmp::{quat_arg, QDmp, QRolloutSpec, QTrajectory};
use crate::task::{Demo, TaskParams};

/// EM iterations, tolerance and covariance regularisation of the pose mixture.
const POSE_MAX_ITER: usize = 100;
const POSE_TOL: f64 = 1e-6;
const POSE_REG_COVAR: f64 = 1e-6;

/// The orientation tier of a task model.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseTier {
    /// The nominal orientation, `T x 4` unit quaternions, sign-continuous.
    pub nominal: DMatrix<f64>,
    /// Its covariance at each sample, `3 x 3` in the tangent space (None in files of older lfds,
    /// which did not keep it).
    pub nominal_cov: Option<Vec<DMatrix<f64>>>,
    /// The quaternion DMP learnt from `nominal`.
    pub qdmp: QDmp,
    /// The demos' orientation deviations from `nominal` in its tangent space,
    /// `log(qN(t)^-1 q_i(t))`, on which a new start, goal and via orientations condition it
    /// ([`crate::condition`]; None in files of older lfds).
    pub conditioning: Option<Conditioning>,
}

/// `q(t) = c(t) exp(r(t))` of a rotation vector `r` in the body frame of `c`.
fn compose(c: &Quat, r: &[f64]) -> Quat {
    quat::normalize(&quat::mul(c, &quat::exp(&[r[0], r[1], r[2]])))
}

/// The body-frame rotation vector from `a` to `b`, `log(a^-1 b)`.
fn body_log(a: &Quat, b: &Quat) -> Vec<f64> {
    quat::log(&quat::mul(&quat::conj(a), b)).to_vec()
}

/// Row `k` of a `n x 4` matrix as a quaternion.
fn quat_row(m: &DMatrix<f64>, k: usize) -> Quat {
    [m[(k, 0)], m[(k, 1)], m[(k, 2)], m[(k, 3)]]
}

/// The quaternion at normalised time `u` of `q` (`n x 4`) by slerp between its neighbours.
fn quat_at(q: &DMatrix<f64>, u: f64) -> Quat {
    let (k0, k1, f) = bracket(u, q.nrows());
    slerp(&quat_row(q, k0), &quat_row(q, k1), f)
}

/// Takes the orientations of `tr` through `via` with clamped splines of the body-frame residuals
/// (start, goal and their angular velocities unchanged), repeated as the positions' are.
fn through_via_orientations(tr: &mut QTrajectory, via: &[(f64, Quat)]) {
    if via.is_empty() {
        return;
    }
    let n = tr.n_steps;
    for _ in 0..4 {
        let q = DMatrix::from_row_slice(n, 4, &tr.q);
        let res: Vec<Vec<f64>> = via
            .iter()
            .map(|(u, qv)| body_log(&quat_at(&q, *u), qv))
            .collect();
        let splines: Vec<Vec<f64>> = (0..3)
            .map(|j| {
                let knots: Vec<(f64, f64)> =
                    via.iter().zip(&res).map(|((u, _), r)| (*u, r[j])).collect();
                clamped_spline(&knots, n)
            })
            .collect();
        for (k, ((a, b), c)) in splines[0]
            .iter()
            .zip(&splines[1])
            .zip(&splines[2])
            .enumerate()
        {
            let qk = quat_row(&q, k);
            let r = [*a, *b, *c];
            tr.q[4 * k..4 * k + 4].copy_from_slice(&compose(&qk, &r));
        }
    }
}

/// The angular velocities (world frame) of `tr`'s quaternions over its unit duration by finite
/// differences: central inside, one-sided at the ends.
fn refresh_omega(tr: &mut QTrajectory) {
    let n = tr.n_steps;
    if n < 2 {
        return;
    }
    let dt = 1.0 / (n - 1) as f64;
    let get = |k: usize| -> Quat {
        [
            tr.q[4 * k],
            tr.q[4 * k + 1],
            tr.q[4 * k + 2],
            tr.q[4 * k + 3],
        ]
    };
    let mut omega = vec![0.0; 3 * n];
    for k in 0..n {
        let (a, b, div) = if k == 0 {
            (1, 0, dt)
        } else if k == n - 1 {
            (n - 1, n - 2, dt)
        } else {
            (k + 1, k - 1, 2.0 * dt)
        };
        let r = quat::difference(&get(a), &get(b));
        for j in 0..3 {
            omega[3 * k + j] = r[j] / div;
        }
    }
    tr.omega = omega;
}

/// `numpy.linspace(0, 1, n)`: `i * (1 / (n - 1))`, the last exactly 1.
fn unit_times(n: usize) -> Vec<f64> {
    let step = 1.0 / (n - 1) as f64;
    (0..n)
        .map(|i| if i == n - 1 { 1.0 } else { i as f64 * step })
        .collect()
}

/// Row-major values of a matrix.
fn row_major(m: &DMatrix<f64>) -> Vec<f64> {
    m.transpose().as_slice().to_vec()
}

/// Checks the demos' orientations (one `T_d x 4` matrix per demo, finite unit quaternions) and
/// returns them row-major, normalised and sign-continuous per demo.
pub(crate) fn check_orientations(
    demos: &[Demo],
    orientations: &[DMatrix<f64>],
) -> Result<Vec<Vec<f64>>> {
    if orientations.len() != demos.len() {
        return Err(LfdError::invalid(
            "orientations",
            format!(
                "give one per demo ({}), got {}",
                demos.len(),
                orientations.len()
            ),
        ));
    }
    demos
        .iter()
        .zip(orientations)
        .enumerate()
        .map(|(i, (d, q))| {
            let name = format!("orientations[{i}]");
            if q.ncols() != 4 || q.nrows() != d.points.nrows() {
                return Err(LfdError::shape(
                    &name,
                    format!("({}, 4): one unit quaternion per point", d.points.nrows()),
                    format!("({}, {})", q.nrows(), q.ncols()),
                ));
            }
            let mut v = row_major(q);
            quat::check_unit_rows(&name, &mut v)?;
            quat::make_continuous(&mut v);
            Ok(v)
        })
        .collect()
}

/// The unit quaternion a fraction `f` of the way from `a` to `b` along the shortest rotation.
fn slerp(a: &Quat, b: &Quat, f: f64) -> Quat {
    let r = quat::log(&quat::mul(&quat::conj(a), b));
    quat::normalize(&quat::mul(a, &quat::exp(&[f * r[0], f * r[1], f * r[2]])))
}

/// The demos' mean orientation at the nominal's `t` times `t_i = i / (T - 1)`: each demo's
/// quaternions (row-major, sign-continuous) at `t_i` by slerp between its neighbouring samples
/// at equal normalised time, then their Karcher mean (equal weights), sign-continuous; row-major.
/// Demo `q` (row-major, sign-continuous, `n` samples) at normalised time `ti` by slerp.
fn demo_at(q: &[f64], n: usize, ti: f64) -> Quat {
    let get = |i: usize| -> Quat { [q[4 * i], q[4 * i + 1], q[4 * i + 2], q[4 * i + 3]] };
    if n < 2 {
        return get(0);
    }
    let u = ti * (n - 1) as f64;
    let k = (u.floor() as usize).min(n - 2);
    slerp(&get(k), &get(k + 1), u - k as f64)
}

fn mean_orientation(demos: &[Demo], quats: &[Vec<f64>], t: usize) -> Vec<f64> {
    let times = unit_times(t);
    let w = vec![1.0; demos.len()];
    let mut out = Vec::with_capacity(4 * t);
    let mut at = vec![0.0; 4 * demos.len()];
    for &ti in &times {
        for (j, (d, q)) in demos.iter().zip(quats).enumerate() {
            at[4 * j..4 * j + 4].copy_from_slice(&demo_at(q, d.points.nrows(), ti));
        }
        out.extend(quat::karcher_mean(&at, &w));
    }
    quat::make_continuous(&mut out);
    out
}

impl PoseTier {
    /// Fits the orientation tier (see the module docs) for a nominal path of `t` samples;
    /// `orientations` as [`check_orientations`] takes them.
    pub fn fit(
        demos: &[Demo],
        orientations: &[DMatrix<f64>],
        params: &TaskParams,
        t: usize,
    ) -> Result<PoseTier> {
        let quats = check_orientations(demos, orientations)?;
        if t < 2 {
            return Err(LfdError::invalid(
                "n_samples",
                format!("must be at least 2, got {t}"),
            ));
        }
        let p = demos[0].points.ncols();
        let (mut ts, mut xs, mut qs) = (Vec::new(), Vec::new(), Vec::new());
        for (d, q) in demos.iter().zip(&quats) {
            ts.extend(unit_times(d.points.nrows()));
            xs.extend(row_major(&d.points));
            qs.extend_from_slice(q);
        }
        let gmm = PoseGmm::fit(
            &ts,
            &xs,
            p,
            &qs,
            params.n_components(),
            POSE_MAX_ITER,
            POSE_TOL,
            POSE_REG_COVAR,
        )?;
        let path = gmm.regress(&unit_times(t))?;
        // With the refinement (positions: the demos' mean less their detours), the orientation's
        // nominal is the demos' mean orientation too (no detour in orientation to take out).
        let q = if params.refine_rounds() > 0 {
            mean_orientation(demos, &quats, t)
        } else {
            path.q.clone()
        };
        let nominal = DMatrix::from_row_slice(t, 4, &q);
        let nominal_cov = path
            .r_cov
            .chunks_exact(9)
            .map(|c| DMatrix::from_row_slice(3, 3, c))
            .collect();
        let mut dmp = params.dmp().cloned().unwrap_or_default();
        if !matches!(
            dmp.formulation(),
            Formulation::Plain | Formulation::Pastor2013
        ) {
            dmp = dmp.with_formulation(Formulation::Pastor2013);
        }
        let qdmp = QDmp::fit(&dmp, &q, 1.0 / (t - 1) as f64)?;
        let mut tier = PoseTier {
            nominal,
            nominal_cov: Some(nominal_cov),
            qdmp,
            conditioning: None,
        };
        // The demos' deviations in the nominal's tangent space, conditioned as the positions'
        // (the shrinkage by leave-one-demo-out, the quaternion DMP carrying the residual).
        let times = unit_times(t);
        let deviations: Vec<DMatrix<f64>> = demos
            .iter()
            .zip(&quats)
            .map(|(d, q)| {
                DMatrix::from_fn(t, 3, |k, j| {
                    let qi = demo_at(q, d.points.nrows(), times[k]);
                    body_log(&quat_row(&tier.nominal, k), &qi)[j]
                })
            })
            .collect();
        let (q0, q1) = (quat_row(&tier.nominal, 0), quat_row(&tier.nominal, t - 1));
        let (c, _) = Conditioning::fit(&deviations, |_, r0, r1| {
            let tr = tier.rollout_carried(
                Some(compose(&q0, r0)),
                Some(compose(&q1, r1)),
                t,
                &crate::error::never,
            )?;
            Ok(DMatrix::from_fn(t, 3, |k, j| {
                let qk = [
                    tr.q[4 * k],
                    tr.q[4 * k + 1],
                    tr.q[4 * k + 2],
                    tr.q[4 * k + 3],
                ];
                body_log(&quat_row(&tier.nominal, k), &qk)[j]
            }))
        })?;
        tier.conditioning = Some(c);
        Ok(tier)
    }

    /// Number of samples `T`.
    pub(crate) fn n_samples(&self) -> usize {
        self.nominal.nrows()
    }

    /// The quaternion DMP's rollout of the nominal orientation to `start` / `goal`.
    fn rollout_carried(
        &self,
        start: Option<Quat>,
        goal: Option<Quat>,
        n_steps: usize,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<QTrajectory> {
        let spec = QRolloutSpec {
            start,
            goal,
            duration: None,
            n_steps: Some(n_steps),
            substeps: None,
        };
        self.qdmp.rollout(&spec, cancel)
    }

    /// [`PoseTier::rollout`] conditioned on `start`, `goal` and the via orientations `via`
    /// (`(time, unit quaternion)`, times strictly inside `(0, 1)` and increasing, checked by the
    /// caller), as the positions are ([`crate::task::TaskModel::nominal_through`]): with
    /// `o = log(qN^-1 q)` at the observed times, the deviation the demos explain `D_s`
    /// ([`crate::condition`]), the DMP carrying the nominal to `q_s exp(-D_s(0))`,
    /// `q_g exp(-D_s(1))`, and `q(t) = c(t) exp(D_s(t))`, then a clamped spline of the via
    /// residuals `log(q(t_k)^-1 q_k)` (body frame). The angular velocities are then the finite
    /// differences of the quaternions (`numpy.gradient`'s stencil, world frame).
    pub(crate) fn rollout_through(
        &self,
        start: Option<Quat>,
        goal: Option<Quat>,
        via: &[(f64, Quat)],
        n_steps: usize,
        duration: Option<f64>,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<QTrajectory> {
        if let Some(d) = duration {
            if !(d.is_finite() && d > 0.0) {
                return Err(LfdError::invalid(
                    "duration",
                    format!("must be finite and > 0, got {d}"),
                ));
            }
        }
        let unit = |name: &str, q: Option<Quat>| q.map(|q| quat_arg(name, &q)).transpose();
        let (start, goal) = (
            unit("start_orientation", start)?,
            unit("goal_orientation", goal)?,
        );
        let t = self.n_samples();
        let (q0, q1) = (quat_row(&self.nominal, 0), quat_row(&self.nominal, t - 1));
        let (s, g) = (start.unwrap_or(q0), goal.unwrap_or(q1));
        let mut tr = match &self.conditioning {
            Some(c) if start.is_some() || goal.is_some() || !via.is_empty() => {
                let mut obs = vec![
                    Observation {
                        time: 0.0,
                        value: body_log(&q0, &s),
                    },
                    Observation {
                        time: 1.0,
                        value: body_log(&q1, &g),
                    },
                ];
                obs.extend(via.iter().map(|(u, q)| Observation {
                    time: *u,
                    value: body_log(&quat_at(&self.nominal, *u), q),
                }));
                let dev = c.condition(&obs)?.deviation;
                let at = |k: usize, n: usize| -> Vec<f64> {
                    let (k0, k1, f) = bracket(k as f64 / (n - 1) as f64, t);
                    (0..3)
                        .map(|j| (1.0 - f) * dev[(k0, j)] + f * dev[(k1, j)])
                        .collect()
                };
                let neg = |v: Vec<f64>| -> Vec<f64> { v.iter().map(|x| -x).collect() };
                let c0 = compose(&s, &neg(at(0, 2)));
                let c1 = compose(&g, &neg(at(1, 2)));
                let mut tr = self.rollout_carried(Some(c0), Some(c1), n_steps, cancel)?;
                for k in 0..tr.n_steps {
                    let qk = [
                        tr.q[4 * k],
                        tr.q[4 * k + 1],
                        tr.q[4 * k + 2],
                        tr.q[4 * k + 3],
                    ];
                    tr.q[4 * k..4 * k + 4].copy_from_slice(&compose(&qk, &at(k, tr.n_steps)));
                }
                through_via_orientations(&mut tr, via);
                tr.q[0..4].copy_from_slice(&s);
                refresh_omega(&mut tr);
                tr
            }
            _ => {
                let mut tr = self.rollout_carried(start, goal, n_steps, cancel)?;
                if !via.is_empty() {
                    through_via_orientations(&mut tr, via);
                    refresh_omega(&mut tr);
                }
                tr
            }
        };
        if let Some(d) = duration {
            let dt = d / (tr.n_steps - 1) as f64;
            tr.t = (0..tr.n_steps).map(|j| j as f64 * dt).collect();
            tr.t[tr.n_steps - 1] = d;
            tr.omega.iter_mut().for_each(|w| *w /= d);
        }
        Ok(tr)
    }

    /// The work of [`PoseTier::rollout`] in sub-steps (for the bindings' choice of a watcher).
    pub fn rollout_work(&self, n_steps: usize) -> usize {
        self.qdmp.rollout_work(&QRolloutSpec {
            n_steps: Some(n_steps),
            ..QRolloutSpec::default()
        })
    }

    /// Checks a tier read from a file for a model of `t` samples ([`LfdError::Format`]): `T x 4`
    /// unit quaternions, `T` covariances `3 x 3` if any (checked by the caller), a valid
    /// quaternion DMP of `T` samples.
    pub(crate) fn validate(&self, t: usize) -> Result<()> {
        let bad = |m: String| Err(LfdError::Format(format!("`pose`: {m}")));
        if self.nominal.nrows() != t || self.nominal.ncols() != 4 {
            return bad(format!(
                "`nominal` must be {t} x 4 (one unit quaternion per nominal sample), got {} x {}",
                self.nominal.nrows(),
                self.nominal.ncols()
            ));
        }
        let mut v = row_major(&self.nominal);
        if let Err(e) = quat::check_unit_rows("nominal", &mut v) {
            return bad(e.to_string());
        }
        if let Some(c) = &self.nominal_cov {
            if c.len() != t || c.iter().any(|m| m.shape() != (3, 3)) {
                return bad(format!("`nominal_cov` must hold {t} matrices 3 x 3"));
            }
        }
        if let Err(e) = self.qdmp.validate() {
            return bad(format!("`qdmp`: {e}"));
        }
        if self.qdmp.n_samples() != t {
            return bad(format!(
                "`qdmp` was learnt from {} samples, the nominal has {t}",
                self.qdmp.n_samples()
            ));
        }
        Ok(())
    }
}
