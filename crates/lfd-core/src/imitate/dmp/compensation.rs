//! Start compensation: a rollout started at another velocity than its weights were fitted for
//! catches up at the start of the movement.
//!
//! The weights of `"ls"` and `"lwr"` reproduce the demonstration when the rollout starts as the
//! demonstration does, with its start velocity `v0`. A rollout from rest then lags a demonstration that starts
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
//! h_c(u) = (tau_d v_ref - tau v) C(u),   C(u) = sum_{i < 6} k_i phi_i(u),
//! phi_i(u) = exp(-(u - i sigma)^2 / (2 sigma^2))  (0 beyond 8 sigma),   sigma = max(0.01, 2 / (n - 1))
//! k = argmin_k || S k - E ||^2
//! ```
//!
//! six Gaussian kicks in the first 5% of the movement ([`KERNELS`], [`width`]; `n` the
//! demonstrated samples, so that the integration step resolves them), with `S` the responses to
//! them, all of them the *discrete* responses of the default rollout's integrator, sub-steps and
//! goal correction (`y + sigma (g - y(tau))`) on the demonstration's samples in unit time, (the
//! step's matrices of `Step`). `k` depends on the hyper-parameters and the number of samples only, not on
//! the data, nor on the forcing's basis: the kicks act where the lag is made, whatever the number
//! of basis functions. `v_ref` is the start velocity the weights were fitted for carried to the
//! rollout's start and goal (the learnt start velocity of
//! [`RolloutSpec::learnt_start_velocity`](super::RolloutSpec)), so a
//! rollout of the demonstrated duration started at `v_ref` is unchanged (bit for bit) and one
//! started at any other velocity, from rest by default, follows it after the first 13% of the
//! movement, closely before (a rollout of another duration `tau` follows the demonstration's
//! time-scaled image, which starts at `tau_d v_ref / tau`): on the 30 LASA shapes with 100 basis
//! functions the rollout from rest is within 0.07x of movement_primitives' distance to the demo
//! mean, as close as the rollout started with the learnt velocity (docs/imitate.md). The cost is
//! one pass of the integrator with 7 lanes over the demonstration's samples and the kernels on
//! the first 13% of its grid, paid once per model at its first compensated rollout
//! ([`Dmp::compensation`]; a model rolled out only at its reference velocity never pays it), and
//! per rollout the kernels on the first 13% of its grid.
//!
//! The accelerations a rollout returns include `h_c`: a start from rest accelerates briskly to
//! the demonstrated velocity over the first few percent of the movement.

use super::integrate::goal_blend;
use super::{Dmp, DmpParams, Integrator};
use crate::Result;

/// One integration step of `ydd = (-alpha_z beta_z y - alpha_z tau yd + u) / tau^2` from `(y, v)`
/// with the inputs `u` at the step's grid points, with the same operations as the rollout's loop.
#[derive(Debug, Clone, Copy)]
pub(super) struct Step {
    pub(super) integrator: Integrator,
    pub(super) h: f64,
    pub(super) az: f64,
    pub(super) bz: f64,
    pub(super) tau: f64,
}

impl Step {
    fn apply(&self, y: f64, v: f64, u: [f64; 3]) -> (f64, f64) {
        let (az, bz, tau, h) = (self.az, self.bz, self.tau, self.h);
        let inv_tau2 = 1.0 / (tau * tau);
        let acc = |yy: f64, vv: f64, uu: f64| (az * (bz * (-yy) - tau * vv) + uu) * inv_tau2;
        match self.integrator {
            Integrator::Euler => {
                let vn = v + h * acc(y, v, u[1]);
                (y + h * vn, vn)
            }
            Integrator::Rk4 | Integrator::Rk4Mp => {
                let (hh, h6) = (0.5 * h, h / 6.0);
                let k0 = acc(y, v, u[0]);
                let c1 = v + hh * k0;
                let k1 = acc(y + hh * v, c1, u[1]);
                let c2 = v + hh * k1;
                let k2 = acc(y + hh * c1, c2, u[1]);
                let c3 = v + h * k2;
                let k3 = acc(y + h * c2, c3, u[2]);
                (
                    y + h * (v + h6 * (k0 + k1 + k2)),
                    v + h6 * (k0 + 2.0 * k1 + 2.0 * k2 + k3),
                )
            }
        }
    }

    /// The step as `x' = A x + sum_m b_m u_m`: `A` row-major 2 x 2, `b_m` as (y, v) pairs.
    fn linear(&self) -> ([f64; 4], [[f64; 2]; 3]) {
        let (a0, a1) = (
            self.apply(1.0, 0.0, [0.0; 3]),
            self.apply(0.0, 1.0, [0.0; 3]),
        );
        let mut b = [[0.0; 2]; 3];
        for (m, bm) in b.iter_mut().enumerate() {
            let mut u = [0.0; 3];
            u[m] = 1.0;
            let r = self.apply(0.0, 0.0, u);
            *bm = [r.0, r.1];
        }
        ([a0.0, a1.0, a0.1, a1.1], b)
    }
}

/// The number of Gaussian kicks.
pub(super) const KERNELS: usize = 6;

/// The kicks are zero beyond this many widths from their centres.
const CUTOFF: f64 = 8.0;

/// The kicks' width `sigma` (and spacing) in normalised time for a demonstration of `n` samples:
/// `max(0.01, 2 / (n - 1))`.
pub(super) fn width(n: usize) -> f64 {
    (2.0 / (n.max(2) - 1) as f64).max(0.01)
}

/// The end of the kicks' support in normalised time: `(KERNELS - 1 + CUTOFF) sigma`.
pub(super) fn support(sigma: f64) -> f64 {
    (KERNELS as f64 - 1.0 + CUTOFF) * sigma
}

/// The kicks `phi_i(u)` at the normalised time `u` (module docs).
pub(super) fn kernels(u: f64, sigma: f64) -> [f64; KERNELS] {
    let mut out = [0.0; KERNELS];
    for (i, o) in out.iter_mut().enumerate() {
        let d = (u - i as f64 * sigma) / sigma;
        if d.abs() <= CUTOFF {
            *o = (-0.5 * d * d).exp();
        }
    }
    out
}

/// The gains `k` (length [`KERNELS`]) of the compensation for a demonstration of `n` samples
/// (see the module docs).
#[allow(clippy::needless_range_loop)]
pub(super) fn gains(
    params: &DmpParams,
    n: usize,
    cancel: crate::error::Cancel<'_>,
) -> Result<Vec<f64>> {
    const M: usize = KERNELS;
    // The default rollout's grid in unit time: sub-steps, grid points per step and offset.
    let substeps = params.min_substeps(1.0 / (n - 1) as f64);
    let h = 1.0 / (n - 1) as f64 / substeps as f64;
    let (per, _, off) = params.integrator.grid_layout();
    let step = Step {
        integrator: params.integrator,
        h,
        az: params.alpha_z,
        bz: params.beta_z,
        tau: 1.0,
    };
    let (a, b) = step.linear();
    let sigma = width(n);
    let end = support(sigma);
    // Lanes 0..M: the kicks' responses; lane M: the response to a unit start velocity.
    const L: usize = M + 1;
    let mut resp = vec![[0.0; L]; n];
    let (mut y, mut v) = ([0.0; L], [0.0; L]);
    v[M] = 1.0;
    for k in 1..n {
        if k % 4096 == 0 {
            crate::error::poll(cancel)?;
        }
        for sub in 0..substeps {
            let j0 = ((k - 1) * substeps + sub) * per + off;
            let mut x = [[0.0; M]; 3];
            if j0 as f64 * h / per as f64 <= end {
                for q in 0..=per {
                    x[q] = kernels((j0 + q) as f64 * h / per as f64, sigma);
                }
            }
            for l in 0..L {
                let uu = match l < M {
                    true => [x[0][l], x[1][l], x[2][l]],
                    false => [0.0; 3],
                };
                let ru = b[0][0] * uu[0] + b[1][0] * uu[1] + b[2][0] * uu[2];
                let rv = b[0][1] * uu[0] + b[1][1] * uu[1] + b[2][1] * uu[2];
                (y[l], v[l]) = (
                    a[0] * y[l] + a[1] * v[l] + ru,
                    a[2] * y[l] + a[3] * v[l] + rv,
                );
            }
        }
        resp[k] = y;
    }
    // The goal correction y + sigma_g (g - y(tau)) of each (zero-goal) response, and the normal
    // equations of min || S k - E ||^2.
    let (mut g, mut e) = ([[0.0; M]; M], [0.0; M]);
    for (k, r) in resp.iter_mut().enumerate() {
        if params.reach_goal {
            let sg = goal_blend(k as f64 / (n - 1) as f64, 1.0, params.alpha_z)[0];
            for l in 0..L {
                r[l] -= sg * y[l];
            }
        }
        for i in 0..M {
            e[i] += r[i] * r[M];
            for j in 0..M {
                g[i][j] += r[i] * r[j];
            }
        }
    }
    let mut gram = nalgebra::DMatrix::from_fn(M, M, |i, j| g[i][j]);
    let rhs = nalgebra::DMatrix::from_fn(M, 1, |i, _| e[i]);
    // A ridge at round-off of the problem's scale: neighbouring kicks' responses are close.
    let tr: f64 = (0..M).map(|i| gram[(i, i)]).sum();
    for i in 0..M {
        gram[(i, i)] += 1e-12 * tr / M as f64 + f64::MIN_POSITIVE;
    }
    let k = super::fit::solve_gram(gram, rhs, "DMP start compensation", cancel)?;
    Ok(k.into_iter().next().unwrap_or_default())
}

impl Dmp {
    /// The start velocity the weights were fitted for, in phase time (`tau v`): the learnt
    /// start velocity carried to the start `st` and goal `go` as
    /// [`RolloutSpec::learnt_start_velocity`](super::RolloutSpec) does, times the demonstrated
    /// duration (so that rollouts of every duration follow the same path).
    pub(super) fn reference_phase_velocity(&self, st: &[f64], go: &[f64]) -> Vec<f64> {
        let tau = self.duration();
        let mut v = self.frame_map(st, go).apply(&self.start_velocity);
        v.iter_mut().for_each(|x| *x *= tau);
        v
    }

    /// Whether rollouts compensate their start velocity (module docs).
    pub(super) fn compensates_start(&self) -> bool {
        self.params.start_compensation
    }

    /// The gains `k` of the start compensation (empty when it is off), computed at the first
    /// call and kept with the model: they depend on the hyper-parameters and the number of
    /// samples only, and a model rolled out only at its reference velocity (the task model's)
    /// never needs them.
    pub fn compensation(&self, cancel: crate::error::Cancel<'_>) -> Result<&[f64]> {
        if !self.params.start_compensation {
            return Ok(&[]);
        }
        if let Some(k) = self.compensation.0.get() {
            return Ok(k);
        }
        let k = gains(&self.params, self.n_samples, cancel)?;
        Ok(self.compensation.0.get_or_init(|| k))
    }
}

impl Dmp {
    /// The compensation profile `C(u)` on a grid of normalised times `u_j = j du` (`len` points),
    /// zero past the kicks' support (module docs).
    pub(super) fn compensation_profile(&self, k: &[f64], du: f64, len: usize) -> Vec<f64> {
        let sigma = width(self.n_samples);
        let end = support(sigma);
        let mut c = vec![0.0; len];
        for (j, cj) in c.iter_mut().enumerate() {
            let u = j as f64 * du;
            if u > end {
                break;
            }
            let x = kernels(u, sigma);
            *cj = x.iter().zip(k).map(|(a, b)| a * b).sum();
        }
        c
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
    use super::{GainsCache, KERNELS};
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
    /// follows it (within 2% of the uncompensated lag; measured 0.007-0.012), for every form and
    /// integrator, at the
    /// demonstrated and at a new start and goal.
    #[test]
    fn rest_follows_the_reference_rollout() {
        let n = 400;
        let (p, dt) = moving_path(n, 2.5);
        for form in [
            Formulation::Pastor2013,
            Formulation::Ijspeert2002,
            Formulation::Plain,
            Formulation::Invariant,
            Formulation::Hybrid,
        ] {
            for integ in [Integrator::Rk4, Integrator::Euler, Integrator::Rk4Mp] {
                let on = DmpParams::new(60)
                    .unwrap()
                    .with_formulation(form)
                    .with_integrator(integ);
                let off = on.clone().with_start_compensation(false);
                let m = Dmp::fit(&on, FitData::new(&p, n, 2, dt), &crate::error::never).unwrap();
                let m0 = Dmp::fit(&off, FitData::new(&p, n, 2, dt), &crate::error::never).unwrap();
                assert_eq!(m.compensation(&crate::error::never).unwrap().len(), KERNELS);
                assert!(m0.compensation(&crate::error::never).unwrap().is_empty());
                for (st, go) in [
                    (&p[..2], &p[2 * n - 2..]),
                    (&[0.3, -0.2][..], &[2.0, 1.5][..]),
                ] {
                    let learnt = m
                        .rollout(&spec(st, go, true), &crate::error::never)
                        .unwrap();
                    assert_eq!(
                        learnt,
                        m0.rollout(&spec(st, go, true), &crate::error::never)
                            .unwrap()
                    );
                    let rest = m
                        .rollout(&spec(st, go, false), &crate::error::never)
                        .unwrap();
                    let lag = m0
                        .rollout(&spec(st, go, false), &crate::error::never)
                        .unwrap();
                    let (e, e0) = (rms(&rest.y, &learnt.y), rms(&lag.y, &learnt.y));
                    let case = (form, integ, st[0]);
                    assert!(e < 0.02 * e0 && e0 > 1e-2, "{case:?}: {e} vs {e0}");
                    assert_eq!((rest.y[0], rest.yd[0]), (st[0], 0.0));
                }
            }
        }
    }

    /// The gains are the least squares of the discrete responses (module docs): the difference
    /// between the compensated rollout from rest and the reference rollout is orthogonal to the
    /// response to every kick, measured as the change of the rollout from rest when the gains are
    /// set to that kick alone instead of zero.
    #[test]
    fn gains_are_the_least_squares_of_the_discrete_responses() {
        let n = 300;
        let (p, dt) = moving_path(n, 2.5);
        for (form, integ, reach) in [
            (Formulation::Plain, Integrator::Rk4, true),
            (Formulation::Pastor2013, Integrator::Euler, true),
            (Formulation::Invariant, Integrator::Rk4, false),
            (Formulation::Plain, Integrator::Rk4Mp, true),
        ] {
            let params = DmpParams::new(80)
                .unwrap()
                .with_formulation(form)
                .with_integrator(integ)
                .with_reach_goal(reach);
            let m = Dmp::fit(&params, FitData::new(&p, n, 2, dt), &crate::error::never).unwrap();
            let with = |k: Vec<f64>| {
                let mut q = m.clone();
                q.compensation = GainsCache(std::sync::OnceLock::from(k));
                q.rollout(&RolloutSpec::default(), &crate::error::never)
                    .unwrap()
                    .y
            };
            let rest = m
                .rollout(&RolloutSpec::default(), &crate::error::never)
                .unwrap()
                .y;
            let learnt = RolloutSpec {
                learnt_start_velocity: true,
                ..Default::default()
            };
            let r: Vec<f64> = {
                let b = m.rollout(&learnt, &crate::error::never).unwrap().y;
                rest.iter().zip(&b).map(|(x, y)| x - y).collect()
            };
            let rn = r.iter().map(|x| x * x).sum::<f64>().sqrt();
            let zero = with(vec![0.0; KERNELS]);
            for i in 0..KERNELS {
                let mut e = vec![0.0; KERNELS];
                e[i] = 1.0;
                let si: Vec<f64> = with(e).iter().zip(&zero).map(|(a, b)| a - b).collect();
                let sn = si.iter().map(|x| x * x).sum::<f64>().sqrt();
                let dot: f64 = si.iter().zip(&r).map(|(a, b)| a * b).sum();
                assert!(dot.abs() < 1e-7 * sn * rn, "{form} {integ:?} {i}: {dot}");
            }
            // and the compensation does reduce the lag (the residual is not the whole response)
            let lag: f64 = zero
                .iter()
                .zip(&m.rollout(&learnt, &crate::error::never).unwrap().y)
                .map(|(a, b)| (a - b).powi(2))
                .sum::<f64>()
                .sqrt();
            assert!(rn < 0.05 * lag, "{form} {integ:?}: {rn} vs {lag}");
        }
    }

    /// The task model's case: a DMP of a path sampled every `1 / (n - 1)` rolled out over
    /// `duration = 1` with the learnt start velocity is the uncompensated rollout bit for bit,
    /// also when `(n - 1) (1 / (n - 1))` is 1 only to an ulp (n = 50, 99), and computes no gains.
    #[test]
    fn the_task_models_rollouts_are_not_compensated() {
        for n in [50usize, 99, 100] {
            let dt = 1.0 / (n - 1) as f64;
            let (p, _) = moving_path(n, 1.0);
            let on = DmpParams::new(30).unwrap();
            let m = Dmp::fit(&on, FitData::new(&p, n, 2, dt), &crate::error::never).unwrap();
            let m0 = Dmp::fit(
                &on.clone().with_start_compensation(false),
                FitData::new(&p, n, 2, dt),
                &crate::error::never,
            )
            .unwrap();
            let spec = RolloutSpec {
                start: Some(vec![0.1, 0.2]),
                goal: Some(vec![1.5, 0.3]),
                duration: Some(1.0),
                n_steps: Some(n),
                learnt_start_velocity: true,
                ..Default::default()
            };
            assert_eq!(
                m.rollout(&spec, &crate::error::never).unwrap(),
                m0.rollout(&spec, &crate::error::never).unwrap(),
                "{n}"
            );
            assert!(m.compensation.0.get().is_none(), "{n}");
        }
    }

    /// Rollouts from rest of other durations trace the same path (the compensation acts in phase
    /// time), and batches equal single rollouts.
    #[test]
    fn durations_and_batches_agree() {
        let n = 301;
        let (p, dt) = moving_path(n, 1.5);
        let m = Dmp::fit(
            &DmpParams::new(50).unwrap(),
            FitData::new(&p, n, 2, dt),
            &crate::error::never,
        )
        .unwrap();
        let a = m
            .rollout(&RolloutSpec::default(), &crate::error::never)
            .unwrap();
        let slow = RolloutSpec {
            duration: Some(6.0),
            n_steps: Some(n),
            ..Default::default()
        };
        let b = m.rollout(&slow, &crate::error::never).unwrap();
        assert!(rms(&a.y, &b.y) < 1e-6, "{}", rms(&a.y, &b.y));
        let starts = [0.0, 0.0, 0.5, -0.5, p[0], p[1]];
        let goals = [1.0, 2.0, 2.0, 0.0, p[2 * n - 2], p[2 * n - 1]];
        let batch = m
            .rollout_batch(
                &starts,
                &goals,
                3,
                &RolloutSpec::default(),
                Some(2),
                &crate::error::never,
            )
            .unwrap();
        for (j, tr) in batch.iter().enumerate() {
            let single = m
                .rollout(
                    &spec(&starts[2 * j..2 * j + 2], &goals[2 * j..2 * j + 2], false),
                    &crate::error::never,
                )
                .unwrap();
            assert_eq!(&single, tr);
        }
    }

    /// A model file written before the compensation loads with it off and is written back
    /// unchanged; a fitted model's file keeps it on.
    #[test]
    fn files_say_whether_it_is_on() {
        let (p, dt) = moving_path(50, 1.0);
        let m = Dmp::fit(
            &DmpParams::new(12).unwrap(),
            FitData::new(&p, 50, 2, dt),
            &crate::error::never,
        )
        .unwrap();
        let s = m.to_json().unwrap();
        assert!(s.contains("\"start_compensation\":true"));
        let back = Dmp::from_json(&s).unwrap();
        assert!(back.compensates_start());
        assert_eq!(
            back.rollout(&RolloutSpec::default(), &crate::error::never)
                .unwrap(),
            m.rollout(&RolloutSpec::default(), &crate::error::never)
                .unwrap()
        );
        let old = Dmp::from_json(&s.replace(",\"start_compensation\":true", "")).unwrap();
        assert!(!old.compensates_start());
        assert_eq!(
            old.to_json().unwrap(),
            s.replace(",\"start_compensation\":true", "")
        );
    }
}
