//! Start compensation: a rollout started at another velocity than its weights were fitted for
//! catches up within the first basis functions.
//!
//! The weights of `"ls"` and `"lwr"` reproduce the demonstration when the rollout starts as the
//! demonstration does, with its start velocity `v0` (`"rollout-learnt"` likewise; `"rollout"` is
//! matched to a start from rest). A rollout from rest then lags a demonstration that starts
//! moving (most LASA demos do), by the homogeneous response of the transformation system to the
//! missing velocity, which decays only at the system's own rate `alpha_z / (2 tau)`.
//!
//! In normalised time `u = t / tau` the transformation system of every dimension is the same
//! linear system, whatever the duration and the formulation:
//!
//! ```text
//! Y'' = alpha_z (beta_z (g - Y) - Y') + h(s(u)),   Y(u) = y(tau u),   Y'(0) = tau v
//! ```
//!
//! so a start velocity `v` instead of the reference changes the rollout by
//! `(tau v - tau_d v_ref) E(u)`, `E` the response to a unit `Y'(0)` from the zero state and
//! `tau_d` the demonstrated duration. The compensation adds to `h` the forcing
//!
//! ```text
//! h_c(s) = (tau_d v_ref - tau v) C(s),   C(s) = sum_{i < m} k_i x_i(s),   x_i(s) = s psi_i(s) / sum_j psi_j(s)
//! k = argmin_k || S_m k - E ||^2
//! ```
//!
//! with `S_m` the responses to the first `m` features (the basis functions centred in the first
//! [`WINDOW`] of the movement, at most [`MAX_FUNCTIONS`]), all of them the *discrete* responses
//! of the default rollout's integrator, sub-steps and goal correction (`y + sigma (g - y(tau))`)
//! on the demonstration's samples in unit time, as in [`super::matched`]. `k` depends on the
//! hyper-parameters and the number of samples only, not on the data. `v_ref` is the reference
//! start velocity of the regression carried to the rollout's start and goal (the learnt start
//! velocity of [`RolloutSpec::learnt_start_velocity`](super::RolloutSpec), or zero for
//! `"rollout"`), so a rollout of the demonstrated duration started at `v_ref` is unchanged (bit
//! for bit) and one started at any other velocity, from rest by default, follows it after the
//! first basis functions (a rollout of another duration `tau` follows the demonstration's
//! time-scaled image, which starts at `tau_d v_ref / tau`): on the
//! 30 LASA shapes with 100 basis functions the rollout from rest is within 0.07x of
//! movement_primitives' distance to the demo mean (median 0.024x), as close as the rollout
//! started with the learnt velocity (docs/imitate.md). The cost is one pass of the integrator
//! with `m + 1` lanes and the first `m` features on the rollout's grid (they vanish, truncated,
//! after the start when there are many basis functions), `O(n m^2)` for the normal equations:
//! 0.2 ms for 1000 samples, paid once per model at its first compensated rollout
//! ([`Dmp::compensation`]; a model rolled out only at its reference velocity never pays it).
//!
//! The accelerations a rollout returns include `h_c`: a start from rest accelerates briskly to
//! the demonstrated velocity over the first few percent of the movement.

use super::basis::Basis;
use super::integrate::goal_blend;
use super::matched::{grid, Step};
use super::{Dmp, DmpParams, ForcingRegression};
use crate::Result;

/// The compensating basis functions are those centred in the first `WINDOW` of the movement.
pub const WINDOW: f64 = 0.05;

/// At most this many basis functions compensate.
pub const MAX_FUNCTIONS: usize = 16;

/// The number `m` of compensating basis functions: those with centres `c_i >= exp(-WINDOW
/// alpha_s)` (at least one, at most [`MAX_FUNCTIONS`]).
pub(super) fn n_functions(params: &DmpParams, basis: &Basis) -> usize {
    let c_min = (-WINDOW * params.alpha_s).exp();
    let m = basis.c.iter().filter(|&&c| c >= c_min).count();
    m.clamp(1, MAX_FUNCTIONS.min(basis.c.len()))
}

/// The compensating features `x_i(s)`, `i < m`, at each phase of `s` (row-major `(len, m)`),
/// zero from the first phase where all of them are truncated (they stay so, the phase falls).
pub(super) fn features(basis: &Basis, m: usize, s: &[f64]) -> Vec<f64> {
    let nb = basis.c.len();
    let (mut e, mut psi) = (vec![0.0; nb], vec![0.0; nb]);
    let mut out = vec![0.0; s.len() * m];
    for (j, &sj) in s.iter().enumerate() {
        let (lo, hi) = basis.normalised(sj, &mut e, &mut psi);
        if lo >= m && sj < basis.c[m - 1] {
            break;
        }
        for i in lo..hi.min(m) {
            out[j * m + i] = sj * psi[i];
        }
    }
    out
}

/// The gains `k` (length `m`) of the compensation for a demonstration of `n` samples (see the
/// module docs).
#[allow(clippy::needless_range_loop)]
pub(super) fn gains(
    params: &DmpParams,
    basis: &Basis,
    n: usize,
    cancel: crate::error::Cancel<'_>,
) -> Result<Vec<f64>> {
    let m = n_functions(params, basis);
    let (gr, h) = grid(params, n, 1.0);
    let step = Step {
        integrator: params.integrator,
        h,
        az: params.alpha_z,
        bz: params.beta_z,
        tau: 1.0,
    };
    let (a, b) = step.linear();
    let x = features(basis, m, &gr.s);
    // Lanes 0..m: the features' responses; lane m: the response to a unit start velocity.
    let lanes = m + 1;
    let mut resp = nalgebra::DMatrix::<f64>::zeros(n, lanes);
    let (mut y, mut v) = (vec![0.0; lanes], vec![0.0; lanes]);
    v[m] = 1.0;
    for k in 1..n {
        if k % 4096 == 0 {
            crate::error::poll(cancel)?;
        }
        for sub in 0..gr.substeps {
            let j0 = ((k - 1) * gr.substeps + sub) * gr.per + gr.off;
            for l in 0..lanes {
                let mut uu = [0.0; 3];
                if l < m {
                    for q in 0..=gr.per {
                        uu[q] = x[(j0 + q) * m + l];
                    }
                }
                let ru = b[0][0] * uu[0] + b[1][0] * uu[1] + b[2][0] * uu[2];
                let rv = b[0][1] * uu[0] + b[1][1] * uu[1] + b[2][1] * uu[2];
                (y[l], v[l]) = (
                    a[0] * y[l] + a[1] * v[l] + ru,
                    a[2] * y[l] + a[3] * v[l] + rv,
                );
            }
        }
        for l in 0..lanes {
            resp[(k, l)] = y[l];
        }
    }
    if params.reach_goal {
        // The goal correction y + sigma (g - y(tau)) of each (zero-goal) response.
        for k in 0..n {
            let sigma = goal_blend(k as f64 / (n - 1) as f64, 1.0, params.alpha_z)[0];
            for l in 0..lanes {
                resp[(k, l)] -= sigma * y[l];
            }
        }
    }
    let s_m = resp.columns(0, m);
    let mut gram = s_m.transpose() * s_m;
    let rhs = s_m.transpose() * resp.columns(m, 1);
    // A ridge at round-off of the problem's scale: the responses of neighbouring narrow basis
    // functions are nearly collinear.
    let tr: f64 = (0..m).map(|i| gram[(i, i)]).sum();
    for i in 0..m {
        gram[(i, i)] += 1e-12 * tr / m as f64 + f64::MIN_POSITIVE;
    }
    let k = super::fit::solve_gram(gram, rhs, "DMP start compensation", cancel)?;
    Ok(k.into_iter().next().unwrap_or_default())
}

impl Dmp {
    /// The start velocity the weights were fitted for, in phase time (`tau v`): the learnt
    /// start velocity carried to the start `st` and goal `go` as
    /// [`RolloutSpec::learnt_start_velocity`](super::RolloutSpec) does, times the demonstrated
    /// duration (so that rollouts of every duration follow the same path), or zero for the
    /// `"rollout"` regression (matched to a start from rest).
    pub(super) fn reference_phase_velocity(&self, st: &[f64], go: &[f64]) -> Vec<f64> {
        match self.params.regression {
            ForcingRegression::Rollout => vec![0.0; self.dim()],
            _ => {
                let tau = self.duration();
                let mut v = self.frame_map(st, go).apply(&self.start_velocity);
                v.iter_mut().for_each(|x| *x *= tau);
                v
            }
        }
    }

    /// Whether rollouts compensate their start velocity (module docs).
    pub fn compensates_start(&self) -> bool {
        self.params.start_compensation
    }

    /// The gains `k` of the start compensation (empty when it is off), computed at the first
    /// call and kept with the model: they depend on the hyper-parameters and the number of
    /// samples only, and a model rolled out only at its reference velocity (the task model's)
    /// never needs them.
    pub fn compensation(&self) -> Result<&[f64]> {
        self.compensation_with_cancel(&crate::error::never)
    }

    pub(super) fn compensation_with_cancel(
        &self,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<&[f64]> {
        if !self.params.start_compensation {
            return Ok(&[]);
        }
        if let Some(k) = self.compensation.0.get() {
            return Ok(k);
        }
        let k = gains(&self.params, &self.basis(), self.n_samples, cancel)?;
        Ok(self.compensation.0.get_or_init(|| k))
    }
}

/// The lazily computed gains of a model: a cache, equal whatever it holds (two models are equal
/// when their data are).
#[derive(Debug, Clone, Default)]
pub(crate) struct GainsCache(std::sync::OnceLock<Vec<f64>>);

impl PartialEq for GainsCache {
    fn eq(&self, _: &Self) -> bool {
        true
    }
}

#[cfg(test)]
mod tests {
    use crate::dmp::*;

    /// A 2-D path over `tau` that starts and ends moving.
    fn moving_path(n: usize, tau: f64) -> (Vec<f64>, f64) {
        let dt = tau / (n - 1) as f64;
        let mut p = Vec::with_capacity(2 * n);
        for k in 0..n {
            let t = k as f64 / (n - 1) as f64;
            p.push((3.0 * t).sin() + 0.5 * t);
            p.push(t * t + (5.0 * t).cos() - 0.2 * (9.0 * t).sin());
        }
        (p, dt)
    }

    fn rms(a: &[f64], b: &[f64]) -> f64 {
        let n = a.len() / 2;
        (a.iter().zip(b).map(|(x, y)| (x - y).powi(2)).sum::<f64>() / n as f64).sqrt()
    }

    fn spec(start: &[f64], goal: &[f64], learnt: bool) -> RolloutSpec {
        RolloutSpec {
            start: Some(start.to_vec()),
            goal: Some(goal.to_vec()),
            learnt_start_velocity: learnt,
            ..Default::default()
        }
    }

    /// A rollout at the reference velocity is the uncompensated one bit for bit; one from rest
    /// follows it (within 4% of the uncompensated lag: the span of the first three basis
    /// functions; measured 0.022-0.030), for every form and integrator, at the demonstrated and
    /// at a new start and goal.
    #[test]
    fn rest_follows_the_reference_rollout() {
        let n = 400;
        let (p, dt) = moving_path(n, 2.5);
        for form in [
            Formulation::Pastor2013,
            Formulation::Ijspeert2002,
            Formulation::Plain,
            Formulation::Invariant,
        ] {
            for integ in [Integrator::Rk4, Integrator::Euler, Integrator::Rk4Mp] {
                let on = DmpParams::new(60)
                    .unwrap()
                    .with_formulation(form)
                    .with_integrator(integ);
                let off = on.clone().with_start_compensation(false);
                let m = Dmp::fit(&on, &p, n, 2, dt, None, None).unwrap();
                let m0 = Dmp::fit(&off, &p, n, 2, dt, None, None).unwrap();
                assert_eq!(m.compensation().unwrap().len(), 3); // centres at 0, 1/59, 2/59 <= 0.05
                assert!(m0.compensation().unwrap().is_empty());
                for (st, go) in [
                    (&p[..2], &p[2 * n - 2..]),
                    (&[0.3, -0.2][..], &[2.0, 1.5][..]),
                ] {
                    let learnt = m.rollout(&spec(st, go, true)).unwrap();
                    assert_eq!(learnt, m0.rollout(&spec(st, go, true)).unwrap());
                    let rest = m.rollout(&spec(st, go, false)).unwrap();
                    let lag = m0.rollout(&spec(st, go, false)).unwrap();
                    let (e, e0) = (rms(&rest.y, &learnt.y), rms(&lag.y, &learnt.y));
                    let case = (form, integ, st[0]);
                    assert!(e < 0.04 * e0 && e0 > 1e-2, "{case:?}: {e} vs {e0}");
                    assert_eq!((rest.y[0], rest.yd[0]), (st[0], 0.0));
                }
            }
        }
    }

    /// The gains are the least squares of the discrete responses (module docs): the difference
    /// between the compensated rollout from rest and the reference rollout is orthogonal to the
    /// response to every compensating feature, measured as the change of an uncompensated rollout
    /// when that feature's weight moves by one (`plain` form: the forcing is `F` itself).
    #[test]
    fn gains_are_the_least_squares_of_the_discrete_responses() {
        let n = 300;
        let (p, dt) = moving_path(n, 2.5);
        for (integ, reach) in [
            (Integrator::Rk4, true),
            (Integrator::Euler, true),
            (Integrator::Rk4, false),
        ] {
            let params = DmpParams::new(80)
                .unwrap()
                .with_formulation(Formulation::Plain)
                .with_integrator(integ)
                .with_reach_goal(reach);
            let m = Dmp::fit(&params, &p, n, 2, dt, None, None).unwrap();
            let k = m.compensation().unwrap().to_vec();
            assert_eq!(k.len(), 4);
            let d = RolloutSpec::default();
            let learnt = RolloutSpec {
                learnt_start_velocity: true,
                ..Default::default()
            };
            let r: Vec<f64> = {
                let (a, b) = (m.rollout(&d).unwrap().y, m.rollout(&learnt).unwrap().y);
                a.iter().zip(&b).map(|(x, y)| x - y).collect()
            };
            let base = m.rollout(&learnt).unwrap().y;
            let rn = r.iter().map(|x| x * x).sum::<f64>().sqrt();
            for i in 0..k.len() {
                let mut q = m.clone();
                q.weights[0][i] += 1.0;
                let si: Vec<f64> = q.rollout(&learnt).unwrap().y;
                let (mut dot, mut sn) = (0.0, 0.0);
                for j in 0..n {
                    let s = si[2 * j] - base[2 * j];
                    dot += s * r[2 * j];
                    sn += s * s;
                }
                assert!(dot.abs() < 1e-7 * sn.sqrt() * rn, "{integ:?} {i}: {dot}");
            }
        }
    }

    /// Rollouts from rest of other durations trace the same path (the compensation acts in phase
    /// time), and batches equal single rollouts.
    #[test]
    fn durations_and_batches_agree() {
        let n = 301;
        let (p, dt) = moving_path(n, 1.5);
        let m = Dmp::fit(&DmpParams::new(50).unwrap(), &p, n, 2, dt, None, None).unwrap();
        let a = m.rollout(&RolloutSpec::default()).unwrap();
        let slow = RolloutSpec {
            duration: Some(6.0),
            n_steps: Some(n),
            ..Default::default()
        };
        let b = m.rollout(&slow).unwrap();
        assert!(rms(&a.y, &b.y) < 1e-6, "{}", rms(&a.y, &b.y));
        let starts = [0.0, 0.0, 0.5, -0.5, p[0], p[1]];
        let goals = [1.0, 2.0, 2.0, 0.0, p[2 * n - 2], p[2 * n - 1]];
        let batch = m
            .rollout_batch(&starts, &goals, 3, &RolloutSpec::default(), Some(2))
            .unwrap();
        for (j, tr) in batch.iter().enumerate() {
            let single = m
                .rollout(&spec(
                    &starts[2 * j..2 * j + 2],
                    &goals[2 * j..2 * j + 2],
                    false,
                ))
                .unwrap();
            assert_eq!(&single, tr);
        }
    }

    /// A model file written before the compensation loads with it off and is written back
    /// unchanged; a fitted model's file keeps it on.
    #[test]
    fn files_say_whether_it_is_on() {
        let (p, dt) = moving_path(50, 1.0);
        let m = Dmp::fit(&DmpParams::new(12).unwrap(), &p, 50, 2, dt, None, None).unwrap();
        let s = m.to_json().unwrap();
        assert!(s.contains("\"start_compensation\":true"));
        let back = Dmp::from_json(&s).unwrap();
        assert!(back.compensates_start());
        assert_eq!(
            back.rollout(&RolloutSpec::default()).unwrap(),
            m.rollout(&RolloutSpec::default()).unwrap()
        );
        let old = Dmp::from_json(&s.replace(",\"start_compensation\":true", "")).unwrap();
        assert!(!old.compensates_start());
        assert_eq!(
            old.to_json().unwrap(),
            s.replace(",\"start_compensation\":true", "")
        );
    }
}
