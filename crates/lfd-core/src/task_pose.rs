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

use crate::dmp::Formulation;
use crate::error::{LfdError, Result};
use crate::mimic::pose::PoseGmm;
use crate::numeric::quat::{self, Quat};
use crate::qdmp::{QDmp, QRolloutSpec, QTrajectory};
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
pub fn check_orientations(demos: &[Demo], orientations: &[DMatrix<f64>]) -> Result<Vec<Vec<f64>>> {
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
fn mean_orientation(demos: &[Demo], quats: &[Vec<f64>], t: usize) -> Vec<f64> {
    let times = unit_times(t);
    let w = vec![1.0; demos.len()];
    let mut out = Vec::with_capacity(4 * t);
    let mut at = vec![0.0; 4 * demos.len()];
    for &ti in &times {
        for (j, (d, q)) in demos.iter().zip(quats).enumerate() {
            let n = d.points.nrows();
            let u = ti * (n - 1) as f64;
            let k = (u.floor() as usize).min(n.saturating_sub(2));
            let get = |i: usize| -> Quat { [q[4 * i], q[4 * i + 1], q[4 * i + 2], q[4 * i + 3]] };
            let v = if n < 2 {
                get(0)
            } else {
                slerp(&get(k), &get(k + 1), u - k as f64)
            };
            at[4 * j..4 * j + 4].copy_from_slice(&v);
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
        Ok(PoseTier {
            nominal,
            nominal_cov: Some(nominal_cov),
            qdmp,
        })
    }

    /// Number of samples `T`.
    pub fn n_samples(&self) -> usize {
        self.nominal.nrows()
    }

    /// The nominal orientation carried by the quaternion DMP to `start` / `goal` (unit
    /// quaternions; default: the nominal's own), `n_steps` samples over the unit duration, then
    /// run in `duration` seconds (default 1): the same quaternions `q_j`, at the times
    /// `t_j = j D / (n - 1)` (as [`crate::trajectory::timed`] times the positions), with the
    /// DMP's angular velocities divided by `D` (`omega_D(t) = omega_1(t / D) / D`).
    pub fn rollout(
        &self,
        start: Option<Quat>,
        goal: Option<Quat>,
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
        let spec = QRolloutSpec {
            start,
            goal,
            duration: None,
            n_steps: Some(n_steps),
            substeps: None,
        };
        let mut tr = self.qdmp.rollout_with_cancel(&spec, cancel)?;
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
    pub fn validate(&self, t: usize) -> Result<()> {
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
