//! Rolling a fitted DMP out: where to, for how long, on which grid, and in batches.
//!
//! A rollout integrates the transformation system of [`super::formulation`] from a start
//! `(y0', v0)` to a goal `g'` over the duration `tau` on `n_steps` output samples of
//! `[0, t_end]`, with
//!
//! * semi-implicit Euler ([`Integrator::Euler`], the phase taken at the end of each sub-step,
//!   like pydmps and movement_primitives): `v += h a(t + h)`, then `y += h v`;
//! * classical RK4 ([`Integrator::Rk4`]);
//! * movement_primitives' RK4 step ([`Integrator::Rk4Mp`]), exactly, including its evaluation of
//!   the forcing term one step late (at `t_{k+1}`, `t_{k+1} + h/2`, `t_{k+1} + h` for the step
//!   from `t_k` to `t_{k+1}`); it exists for parity only.
//!
//! `euler` and `rk4` take at least `substeps` equal sub-steps per output step, more when the
//! output step is coarse, so that `h max(alpha_z, sqrt(alpha_z beta_z)) / tau <= 0.5`
//! (`h <= tau / 50` with the default gains); `rk4-mp` takes exactly `substeps`.
//!
//! The phase and the unscaled forcing `F(s)` are tabulated once per duration and grid (a
//! `Profile`); many rollouts sharing them run in parallel ([`Dmp::rollout_batch`]), integrated
//! as interleaved lanes ([`super::integrate`]). The goal correction (`reach_goal`) is described
//! there.

use rayon::prelude::*;

use super::basis::phase;
use super::integrate::goal_blend;
use super::{check_vec, Dmp, Integrator, Trajectory, CANCEL_STEPS};
use crate::error::check_positive;
use crate::{LfdError, Result};

/// Rollouts of a batch integrated together as interleaved lanes.
const CHUNK: usize = 8;

/// Largest number of integration sub-steps of one rollout (guards against absurd allocations).
pub(crate) const MAX_TOTAL_SUBSTEPS: usize = 100_000_000;

/// Where a rollout goes and for how long. `None` fields take the demonstration's values.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RolloutSpec {
    /// New start (default: the demonstrated start).
    pub start: Option<Vec<f64>>,
    /// New goal (default: the demonstrated goal).
    pub goal: Option<Vec<f64>>,
    /// Movement duration `tau` (default: the demonstration's, `(n_samples - 1) dt`).
    pub duration: Option<f64>,
    /// Number of output samples on `[0, t_end]` (default: the demonstration's sample spacing
    /// scaled by `duration / demo duration`, i.e. `n_samples` when `t_end == duration`).
    pub n_steps: Option<usize>,
    /// End of the integration (default: `duration`); later values let the system settle.
    pub t_end: Option<f64>,
    /// Initial velocity (default: zero, a movement from rest, unless `learnt_start_velocity`).
    pub start_velocity: Option<Vec<f64>>,
    /// Start with the demonstrated start velocity carried to the new start and goal
    /// ([`Dmp::transformed_start_velocity`]) instead of from rest; an error together with
    /// `start_velocity`.
    pub learnt_start_velocity: bool,
}

/// The time grid and forcing profile one rollout configuration needs, shared by every rollout
/// with the same duration and steps.
pub(super) struct Profile {
    pub(super) tau: f64,
    /// Output step and integration step.
    pub(super) substeps: usize,
    pub(super) n_steps: usize,
    pub(super) h: f64,
    /// Number of grid points per integration step in `s` and `f` (2 for RK4: half steps).
    pub(super) per: usize,
    /// Phase on the grid.
    pub(super) s: Vec<f64>,
    /// Unscaled forcing `F_d(s)` on the grid, row-major `(grid, dim)`.
    pub(super) f: Vec<f64>,
    /// The start compensation's profile `C(s)` on the grid (empty: no compensation).
    pub(super) c: Vec<f64>,
    pub(super) t_end: f64,
    /// The integration step that ends at `t = tau`, when the grid holds it.
    pub(super) tau_step: Option<usize>,
}

/// One rollout's start and goal.
pub(super) type Item<'a> = (&'a [f64], &'a [f64]);

impl Dmp {
    /// The grid and forcing profile of `spec`, with the start compensation's profile when
    /// `compensate`.
    pub(super) fn profile(
        &self,
        spec: &RolloutSpec,
        compensate: bool,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Profile> {
        let tau = match spec.duration {
            Some(t) => check_positive("duration", t)?,
            None => self.duration(),
        };
        let t_end = match spec.t_end {
            Some(t) => check_positive("t_end", t)?,
            None => tau,
        };
        let n_steps = match spec.n_steps {
            Some(n) if n < 2 => {
                return Err(LfdError::invalid(
                    "n_steps",
                    format!("must be at least 2, got {n}"),
                ))
            }
            Some(n) => n,
            None => {
                let steps = ((self.n_samples - 1) as f64 * t_end / tau).round();
                if !(steps.is_finite() && steps < MAX_TOTAL_SUBSTEPS as f64) {
                    return Err(LfdError::invalid(
                        "t_end",
                        "t_end / duration is too large for the default n_steps; give n_steps",
                    ));
                }
                (steps as usize).max(1) + 1
            }
        };
        let substeps = self.min_substeps(t_end / (n_steps - 1) as f64 / tau);
        let total = (n_steps - 1).checked_mul(substeps);
        let total = match total {
            Some(t) if t <= MAX_TOTAL_SUBSTEPS => t,
            _ => {
                return Err(LfdError::invalid(
                    "n_steps",
                    format!("(n_steps - 1) * substeps must be at most {MAX_TOTAL_SUBSTEPS}"),
                ))
            }
        };
        let h = t_end / (n_steps - 1) as f64 / substeps as f64;
        let (per, extra, _) = self.params.integrator.grid_layout();
        let grid = total * per + 1 + extra;
        let a_s = self.params.alpha_s;
        // The phase and forcing grid and the output (y, yd, ydd, t) are sized by n_steps:
        // reserve them up front so that a request too large fails with LfdError::Memory.
        let dim = self.dim();
        let need = crate::error::checked_len::<f64>("n_steps", grid, 1 + dim)?.checked_add(
            crate::error::checked_len::<f64>("n_steps", n_steps, 3 * dim + 1)?,
        );
        let need = need.ok_or_else(|| LfdError::Memory {
            what: "n_steps".into(),
            bytes: usize::MAX,
        })?;
        crate::error::check_alloc("n_steps", need.saturating_mul(8))?;
        let mut s: Vec<f64> = Vec::new();
        crate::error::try_reserve_for(&mut s, "n_steps (the phase grid)", grid)?;
        for j0 in (0..grid).step_by(16 * CANCEL_STEPS) {
            crate::error::poll(cancel)?;
            s.extend((j0..(j0 + 16 * CANCEL_STEPS).min(grid)).map(|j| {
                let t = j as f64 * h / per as f64;
                phase(a_s, t, tau)
            }));
        }
        let mut f = self.forcing_unchecked(&self.basis(), &s, cancel)?;
        let mut c = match compensate {
            true => {
                let k = self.compensation(cancel)?;
                self.compensation_profile(k, h / per as f64 / tau, grid)
            }
            false => Vec::new(),
        };
        if self.params.reach_goal {
            // Past tau the forcing is switched off smoothly (see "Reaching the goal").
            for j in 0..grid {
                let t = j as f64 * h / per as f64;
                if t > tau {
                    let gate = goal_blend(t, tau, self.params.alpha_z)[0];
                    f[j * dim..(j + 1) * dim]
                        .iter_mut()
                        .for_each(|v| *v *= gate);
                    if let Some(cj) = c.get_mut(j) {
                        *cj *= gate;
                    }
                }
            }
        }
        let k = (tau / h).round();
        let tau_step = if k >= 1.0 && k <= total as f64 && (k * h - tau).abs() <= 1e-9 * tau {
            Some(k as usize)
        } else {
            None
        };
        Ok(Profile {
            tau,
            substeps,
            n_steps,
            h,
            per,
            s,
            f,
            c,
            t_end,
            tau_step,
        })
    }

    /// Sub-steps per output step for an output step of `ratio * tau`: at least `substeps`, and
    /// for `euler` / `rk4` enough that `h |lambda|_max <= 0.5`, where
    /// `|lambda|_max = max(alpha_z, sqrt(alpha_z beta_z)) / tau` bounds the transformation
    /// system's eigenvalues (`h <= tau / 50` with the default gains). `rk4-mp` keeps
    /// movement_primitives' single step.
    fn min_substeps(&self, ratio: f64) -> usize {
        self.params.min_substeps(ratio)
    }
}

impl super::DmpParams {
    /// [`Dmp::min_substeps`] (the start compensation's gains integrate on the rollout's grid).
    pub(super) fn min_substeps(&self, ratio: f64) -> usize {
        let p = self;
        if p.integrator == Integrator::Rk4Mp {
            return p.substeps;
        }
        let lam = p.alpha_z.max((p.alpha_z * p.beta_z).sqrt());
        let need = (ratio * lam / 0.5 - 1e-9).ceil(); // tolerate rounding at exact multiples
        if need.is_finite() && need > p.substeps as f64 {
            // Huge values are caught by the MAX_TOTAL_SUBSTEPS check of the caller.
            need.min(MAX_TOTAL_SUBSTEPS as f64 + 1.0) as usize
        } else {
            p.substeps
        }
    }
}

impl Dmp {
    pub(super) fn resolve(
        &self,
        name: &str,
        v: &Option<Vec<f64>>,
        default: &[f64],
    ) -> Result<Vec<f64>> {
        match v {
            Some(v) => {
                check_vec(name, v, self.dim())?;
                Ok(v.clone())
            }
            None => Ok(default.to_vec()),
        }
    }

    pub(super) fn start_velocity_for(
        &self,
        spec: &RolloutSpec,
        st: &[f64],
        go: &[f64],
    ) -> Result<Vec<f64>> {
        match (&spec.start_velocity, spec.learnt_start_velocity) {
            (Some(_), true) => Err(LfdError::invalid(
                "start_velocity",
                "give either a start velocity or learnt_start_velocity, not both",
            )),
            (_, true) => Ok(self.frame_map(st, go).apply(&self.start_velocity)),
            (v, false) => self.resolve("start_velocity", v, &vec![0.0; self.dim()]),
        }
    }

    /// The start compensation's amplitude `tau_d v_ref - tau v0` of every (rollout, dimension)
    /// lane of the rollouts `items` of `spec` starting with the velocities `v0`
    /// ([`super::compensation`]): zero when it is off, and where the start velocity is the
    /// reference one up to round-off (`1e-12` relative: the task model's unit duration is
    /// `(n - 1) dt` only to an ulp).
    fn compensation_amplitudes(&self, spec: &RolloutSpec, items: &[Item], v0: &[f64]) -> Vec<f64> {
        let dim = self.dim();
        let mut cv = vec![0.0; items.len() * dim];
        if !self.compensates_start() {
            return cv;
        }
        let tau = spec.duration.unwrap_or(self.duration());
        for (b, (st, go)) in items.iter().enumerate() {
            let r = self.reference_phase_velocity(st, go);
            for d in 0..dim {
                let (a, v) = (r[d], tau * v0[b * dim + d]);
                if (a - v).abs() > 1e-12 * (a.abs() + v.abs()) {
                    cv[b * dim + d] = a - v;
                }
            }
        }
        cv
    }

    /// The profile of a probe rollout that ends exactly at `t = tau` (for the goal correction
    /// of rollouts whose grid does not hold `tau`), or `None` when the grid does.
    fn probe_profile(
        &self,
        p: &Profile,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Option<Profile>> {
        if !self.params.reach_goal || p.tau_step.is_some() {
            return Ok(None);
        }
        self.profile(
            &RolloutSpec {
                duration: Some(p.tau),
                ..RolloutSpec::default()
            },
            !p.c.is_empty(),
            cancel,
        )
        .map(Some)
    }

    /// Rolls the DMP out to a new start, goal and duration (see [`RolloutSpec`]). `euler` and
    /// `rk4` take at least `substeps` sub-steps per output step, more when needed for
    /// `h max(alpha_z, sqrt(alpha_z beta_z)) / tau <= 0.5`; `rk4-mp` takes exactly `substeps`.
    /// `cancel` is polled every [`CANCEL_STEPS`] output steps. The buffers a rollout needs
    /// (forcing grid and output) are checked up front: a `n_steps` too large to allocate fails
    /// with [`LfdError::Memory`] before any work.
    pub fn rollout(
        &self,
        spec: &RolloutSpec,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Trajectory> {
        let start = self.resolve("start", &spec.start, &self.start)?;
        let goal = self.resolve("goal", &spec.goal, &self.goal)?;
        let v0 = self.start_velocity_for(spec, &start, &goal)?;
        let cv = self.compensation_amplitudes(spec, &[(&start, &goal)], &v0);
        let prof = self.profile(spec, cv.iter().any(|c| *c != 0.0), cancel)?;
        let probe = self.probe_profile(&prof, cancel)?;
        self.integrate_chunk(
            &prof,
            self.params.reach_goal,
            probe.as_ref(),
            &[(&start, &goal)],
            (&v0, &cv),
            cancel,
        )
        .pop()
        .unwrap_or_else(|| Err(LfdError::invalid("start", "no rollout was made")))
    }

    /// The work of one rollout of `spec`, in integration updates: output steps times sub-steps
    /// times coordinates (the bindings use it to decide whether a call is long enough to watch
    /// for Ctrl-C).
    pub fn rollout_work(&self, spec: &RolloutSpec) -> usize {
        spec.n_steps
            .unwrap_or(self.n_samples)
            .saturating_mul(self.params.substeps().max(1))
            .saturating_mul(self.dim())
    }

    /// Rolls out one trajectory per row of `starts` / `goals` (row-major `(batch, dim)`), in
    /// parallel on `n_threads` threads (`None`: rayon's global pool). Every rollout shares the
    /// duration, steps and forcing profile; results are in input order and do not depend on the
    /// thread count. `spec.start` / `spec.goal` are ignored; `learnt_start_velocity` gives each
    /// rollout the learnt start velocity carried to its own start and goal. `cancel` is polled
    /// by every rollout every [`CANCEL_STEPS`] output steps.
    pub fn rollout_batch(
        &self,
        starts: &[f64],
        goals: &[f64],
        batch: usize,
        spec: &RolloutSpec,
        n_threads: Option<usize>,
        cancel: crate::error::Cancel<'_>,
    ) -> Result<Vec<Trajectory>> {
        let dim = self.dim();
        for (name, v) in [("starts", starts), ("goals", goals)] {
            if v.len() != batch * dim {
                return Err(LfdError::shape(
                    name,
                    format!("({batch}, {dim})"),
                    format!("{} values", v.len()),
                ));
            }
            crate::error::check_finite(name, v)?;
        }
        let mut v0 = Vec::with_capacity(batch * dim);
        for b in 0..batch {
            let r = b * dim..(b + 1) * dim;
            v0.extend(self.start_velocity_for(spec, &starts[r.clone()], &goals[r])?);
        }
        let items: Vec<(&[f64], &[f64])> = (0..batch)
            .map(|b| {
                (
                    &starts[b * dim..(b + 1) * dim],
                    &goals[b * dim..(b + 1) * dim],
                )
            })
            .collect();
        let cv = self.compensation_amplitudes(spec, &items, &v0);
        let prof = self.profile(spec, cv.iter().any(|c| *c != 0.0), cancel)?;
        let probe = self.probe_profile(&prof, cancel)?;
        let chunks: Vec<(usize, &[Item])> = items
            .chunks(CHUNK)
            .enumerate()
            .map(|(i, c)| (i * CHUNK, c))
            .collect();
        let out: Vec<Vec<Result<Trajectory>>> = crate::numeric::with_threads(n_threads, || {
            chunks
                .par_iter()
                .map(|&(first, c)| {
                    let lanes = first * dim..(first + c.len()) * dim;
                    self.integrate_chunk(
                        &prof,
                        self.params.reach_goal,
                        probe.as_ref(),
                        c,
                        (&v0[lanes.clone()], &cv[lanes]),
                        cancel,
                    )
                })
                .collect()
        })?;
        let out: Vec<Result<Trajectory>> = out.into_iter().flatten().collect();
        out.into_iter().collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dmp::test_path as path;
    use crate::dmp::*;

    #[test]
    fn batch_equals_single_rollouts_for_any_thread_count() {
        let (p, dt) = path(201);
        let m = Dmp::fit(
            &DmpParams::new(30).unwrap(),
            FitData::new(&p, 201, 2, dt),
            &crate::error::never,
        )
        .unwrap();
        let starts = [0.0, 0.0, 1.0, -1.0, 2.0, 0.5];
        let goals = [1.0, 1.0, 0.0, 0.0, -1.0, 3.0];
        let spec = RolloutSpec::default();
        let one = m
            .rollout_batch(&starts, &goals, 3, &spec, Some(1), &crate::error::never)
            .unwrap();
        let two = m
            .rollout_batch(&starts, &goals, 3, &spec, Some(2), &crate::error::never)
            .unwrap();
        assert_eq!(one, two);
        for b in 0..3 {
            let single = m
                .rollout(
                    &RolloutSpec {
                        start: Some(starts[2 * b..2 * b + 2].to_vec()),
                        goal: Some(goals[2 * b..2 * b + 2].to_vec()),
                        ..Default::default()
                    },
                    &crate::error::never,
                )
                .unwrap();
            assert_eq!(single, one[b]);
        }
    }

    #[test]
    fn bad_input_is_an_error_not_a_panic() {
        let (p, dt) = path(50);
        let params = DmpParams::new(10).unwrap();
        let mut bad = p.clone();
        bad[7] = f64::NAN;
        assert!(matches!(
            Dmp::fit(&params, FitData::new(&bad, 50, 2, dt), &crate::error::never),
            Err(LfdError::NonFinite { .. })
        ));
        assert!(Dmp::fit(
            &params,
            FitData::new(&p[..2], 1, 2, dt),
            &crate::error::never
        )
        .is_err());
        assert!(Dmp::fit(&params, FitData::new(&p, 50, 2, 0.0), &crate::error::never).is_err());
        let m = Dmp::fit(&params, FitData::new(&p, 50, 2, dt), &crate::error::never).unwrap();
        let e = m
            .rollout(
                &RolloutSpec {
                    goal: Some(vec![1.0]),
                    ..Default::default()
                },
                &crate::error::never,
            )
            .unwrap_err();
        assert!(e.to_string().contains("`goal`"));
        let e = m
            .rollout(
                &RolloutSpec {
                    duration: Some(-1.0),
                    ..Default::default()
                },
                &crate::error::never,
            )
            .unwrap_err();
        assert!(e.to_string().contains("`duration`"));
        // rk4 refines a coarse output step by itself ...
        let coarse = RolloutSpec {
            n_steps: Some(3),
            ..Default::default()
        };
        let fine = RolloutSpec {
            n_steps: Some(51), // h = tau / 50 without sub-steps, as the coarse grid's
            ..Default::default()
        };
        let (a, b) = (
            m.rollout(&coarse, &crate::error::never).unwrap(),
            m.rollout(&fine, &crate::error::never).unwrap(),
        );
        for d in 0..2 {
            assert!((a.y[2 * 2 + d] - b.y[50 * 2 + d]).abs() < 1e-12);
        }
        // ... rk4-mp does not: a far too coarse step diverges, a ConvergenceError, not inf/NaN.
        let mp = Dmp::fit(
            &params.clone().with_integrator(Integrator::Rk4Mp),
            FitData::new(&p, 50, 2, dt),
            &crate::error::never,
        )
        .unwrap();
        let e = mp
            .rollout(
                &RolloutSpec {
                    n_steps: Some(200),
                    t_end: Some(1e5),
                    ..Default::default()
                },
                &crate::error::never,
            )
            .unwrap_err();
        assert!(matches!(e, LfdError::Convergence { .. }));
    }
}
