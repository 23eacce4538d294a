//! The integration loop of a rollout, and the correction that makes it reach its goal.
//!
//! Several rollouts are integrated at once: their (rollout, dimension) pairs are interleaved
//! lanes of one loop, each lane
//!
//! ```text
//! ydd = (alpha_z (beta_z (g - y) - tau yd) + k F(s) - c s) / tau^2
//! ```
//!
//! with the lane's forcing scale `k` and goal-shift coefficient `c` of its formulation
//! (`k = g' - y0'` for 2002, `c = alpha_z beta_z (g' - y0')` for 2013; the invariant form uses the
//! forcing vector `A F(s)` instead of `k F(s)`), plus the start compensation
//! `(tau_d v_ref - tau v0) C(s)` of [`super::compensation`] on the steps where `C` is not zero
//! (the other steps take the same operations as without it).
//!
//! **Reaching the goal** (`reach_goal`, default on). Integrated for the duration `tau`, a DMP stops
//! short of its goal (its phase is still `0.01` and the learnt forcing is not exact). With
//! `e = g - y(tau)` the end error of the integration, the rollout returned is
//! `y(t) + sigma(t) e` (and `sigma' e`, `sigma'' e` added to the velocity and acceleration), with
//! `sigma = 0` on the first half of the movement, the quintic `10 x^3 - 15 x^4 + 6 x^5` of
//! `x = (t - tau/2) / (tau/2)` on the second half, and past `tau`
//! `(1 + a x + a^2 x^2 / 2) exp(-a x)`, `x = (t - tau) / tau`, `a = alpha_z / 2` (C2 at `tau/2`
//! and `tau`). The forcing term is switched off past `tau` with the same factor, so the system
//! settles at `g` with its own critically damped rate. The rollout is therefore at `g` at
//! `t = tau` to round-off; the shape changes by at most `|e|` (a few 1e-4 of the extent), the first
//! half not at all. `e` is transformed like the path (`A e`), so the images of
//! [`super::formulation`] stay exact. When the output grid does not hold `t = tau` a probe
//! rollout on the default grid gives `e`.

use super::formulation::FrameMap;
use super::rollout::Profile;
use super::{Dmp, Formulation, Integrator, Trajectory, CANCEL_STEPS};
use crate::{LfdError, Result};

/// Weights `(sigma, sigma', sigma'')` of the end error blended into a rollout at time `t`:
/// 0 in the first half of the movement, then the quintic `sigma = 10 x^3 - 15 x^4 + 6 x^5`,
/// `x = (t - tau / 2) / (tau / 2)`, up to `tau` (0 with zero slope and curvature at `tau / 2`,
/// 1 with zero slope and curvature at `tau`), then
/// `(1 + a x + a^2 x^2 / 2) exp(-a x)`, `x = (t - tau) / tau`, `a = alpha_z / 2` (1 with zero
/// slope and curvature at `tau`, decaying at the transformation system's own rate).
pub(crate) fn goal_blend(t: f64, tau: f64, alpha_z: f64) -> [f64; 3] {
    if t <= 0.5 * tau {
        [0.0; 3]
    } else if t <= tau {
        let w = 0.5 * tau;
        let x = (t - w) / w;
        let x2 = x * x;
        [
            x2 * x * (10.0 + x * (-15.0 + 6.0 * x)),
            30.0 * x2 * (1.0 + x * (-2.0 + x)) / w,
            60.0 * x * (1.0 + x * (-3.0 + 2.0 * x)) / (w * w),
        ]
    } else {
        let a = 0.5 * alpha_z;
        let x = (t - tau) / tau;
        let e = (-a * x).exp();
        [
            (1.0 + a * x + 0.5 * a * a * x * x) * e,
            -0.5 * a * a * a * x * x * e / tau,
            a * a * a * x * (0.5 * a * x - 1.0) * e / (tau * tau),
        ]
    }
}

impl Dmp {
    /// Integrates several rollouts at once: their (rollout, dimension) pairs are interleaved
    /// lanes of one loop, which hides the latency of each lane's dependent chain. Every lane does
    /// the same operations in the same order whatever its neighbours, so results do not depend
    /// on how rollouts are grouped. `v0` holds one start velocity per item and `cv` the start
    /// compensation's amplitude per lane (zero without it; used where the profile holds `C`).
    /// With `reach_goal` (the model's setting, or `false` for the probe rollout itself), the end
    /// error at `t = tau` (from this grid, or from the `probe` rollout when the grid does not hold
    /// `tau`) is blended out (see the module docs).
    #[allow(clippy::needless_range_loop)]
    pub(super) fn integrate_chunk(
        &self,
        p: &Profile,
        reach_goal: bool,
        probe: Option<&Profile>,
        items: &[(&[f64], &[f64])],
        (v0, cv): (&[f64], &[f64]),
        cancel: crate::error::Cancel<'_>,
    ) -> Vec<Result<Trajectory>> {
        let dim = self.dim();
        let nl = items.len() * dim;
        let n = p.n_steps;
        let (az, bz, tau) = (self.params.alpha_z, self.params.beta_z, p.tau);
        let inv_tau2 = 1.0 / (tau * tau);
        // Per lane: goal, forcing scale k and goal-shift coefficient, h(s) = k F(s) - shift s,
        // and the lane's column in the forcing profile (of width `fw`).
        let mut g = vec![0.0; nl];
        let mut kf = vec![0.0; nl];
        let mut sh = vec![0.0; nl];
        let mut fl = vec![0usize; nl];
        let mut y = vec![0.0; nl];
        let mut v = vec![0.0; nl];
        let invariant = self.params.formulation.full_map();
        // The invariant and hybrid forms' forcing is `A F(s)`, a profile of its own per rollout.
        let (fprof, fw): (std::borrow::Cow<[f64]>, usize) = if invariant {
            let grid = p.s.len();
            let maps: Vec<FrameMap> = items
                .iter()
                .map(|(st, go)| self.frame_map(st, go))
                .collect();
            let mut ft = vec![0.0; grid * nl];
            for j in 0..grid {
                let src = &p.f[j * dim..(j + 1) * dim];
                for (b, m) in maps.iter().enumerate() {
                    m.apply_into(src, &mut ft[j * nl + b * dim..j * nl + (b + 1) * dim]);
                }
            }
            (std::borrow::Cow::Owned(ft), nl)
        } else {
            (std::borrow::Cow::Borrowed(&p.f[..]), dim)
        };
        for (b, (st, go)) in items.iter().enumerate() {
            for d in 0..dim {
                let l = b * dim + d;
                g[l] = go[d];
                kf[l] = match self.params.formulation {
                    Formulation::Ijspeert2002 if !self.degenerate[d] => go[d] - st[d],
                    _ => 1.0,
                };
                sh[l] = match self.params.formulation {
                    Formulation::Pastor2013 => az * bz * (go[d] - st[d]),
                    _ => 0.0,
                };
                fl[l] = if invariant { l } else { d };
                y[l] = st[d];
                v[l] = v0[l];
            }
        }
        // The profile C(s) is zero from grid point `jc` on: steps that read only later points
        // take the system without it (the same operations as without the compensation).
        let jc = p.c.iter().rposition(|&c| c != 0.0).map_or(0, |j| j + 1);
        let cprof = |j: usize| p.c.get(j).copied().unwrap_or(0.0);
        let acc = |l: usize, yy: f64, vv: f64, f: &[f64], s: f64, _: f64| -> f64 {
            (az * (bz * (g[l] - yy) - tau * vv) + kf[l] * f[fl[l]] - sh[l] * s) * inv_tau2
        };
        let acc_c = |l: usize, yy: f64, vv: f64, f: &[f64], s: f64, c: f64| -> f64 {
            (az * (bz * (g[l] - yy) - tau * vv) + kf[l] * f[fl[l]] - sh[l] * s + cv[l] * c)
                * inv_tau2
        };
        let frow = |j: usize| &fprof[j * fw..(j + 1) * fw];
        let buffers = || -> Result<Vec<Vec<f64>>> {
            (0..items.len())
                .map(|_| crate::error::try_zeros("n_steps (the rollout)", n * dim))
                .collect()
        };
        let (mut out_y, mut out_yd, mut out_ydd) = match (buffers(), buffers(), buffers()) {
            (Ok(a), Ok(b), Ok(c)) => (a, b, c),
            (Err(e), _, _) | (_, Err(e), _) | (_, _, Err(e)) => return vec![Err(e)],
        };
        let record = |out: usize,
                      y: &[f64],
                      v: &[f64],
                      oy: &mut [Vec<f64>],
                      oyd: &mut [Vec<f64>],
                      oydd: &mut [Vec<f64>]| {
            let j = out * p.substeps * p.per;
            let (f, s, c) = (frow(j), p.s[j], cprof(j));
            for b in 0..oy.len() {
                let o = out * dim;
                for d in 0..dim {
                    let l = b * dim + d;
                    oy[b][o + d] = y[l];
                    oyd[b][o + d] = v[l];
                    oydd[b][o + d] = match j < jc {
                        true => acc_c(l, y[l], v[l], f, s, c),
                        false => acc(l, y[l], v[l], f, s, c),
                    };
                }
            }
        };
        record(0, &y, &v, &mut out_y, &mut out_yd, &mut out_ydd);
        let capture = if reach_goal { p.tau_step } else { None };
        let mut y_tau = Vec::new();
        let h = p.h;
        let hh = 0.5 * h;
        let h6 = h / 6.0;
        let (_, _, off) = self.params.integrator.grid_layout();
        for out in 1..n {
            if out.is_multiple_of(CANCEL_STEPS) && cancel() {
                return vec![Err(LfdError::Interrupted)];
            }
            for m in 0..p.substeps {
                let step = (out - 1) * p.substeps + m;
                // One sub-step of every lane with the acceleration `$acc`.
                macro_rules! sub_step {
                    ($acc:ident) => {
                        match self.params.integrator {
                            Integrator::Euler => {
                                let (f, s, c) = (frow(step + 1), p.s[step + 1], cprof(step + 1));
                                for l in 0..nl {
                                    let a = $acc(l, y[l], v[l], f, s, c);
                                    v[l] += h * a;
                                    y[l] += h * v[l];
                                }
                            }
                            Integrator::Rk4 | Integrator::Rk4Mp => {
                                let j = 2 * step + off;
                                let (f0, s0, q0) = (frow(j), p.s[j], cprof(j));
                                let (f1, s1, q1) = (frow(j + 1), p.s[j + 1], cprof(j + 1));
                                let (f2, s2, q2) = (frow(j + 2), p.s[j + 2], cprof(j + 2));
                                for l in 0..nl {
                                    let (yy, vv) = (y[l], v[l]);
                                    let k0 = $acc(l, yy, vv, f0, s0, q0);
                                    let c1 = vv + hh * k0;
                                    let k1 = $acc(l, yy + hh * vv, c1, f1, s1, q1);
                                    let c2 = vv + hh * k1;
                                    let k2 = $acc(l, yy + hh * c1, c2, f1, s1, q1);
                                    let c3 = vv + h * k2;
                                    let k3 = $acc(l, yy + h * c2, c3, f2, s2, q2);
                                    y[l] = yy + h * (vv + h6 * (k0 + k1 + k2));
                                    v[l] = vv + h6 * (k0 + 2.0 * k1 + 2.0 * k2 + k3);
                                }
                            }
                        }
                    };
                }
                let first = match self.params.integrator {
                    Integrator::Euler => step + 1,
                    _ => 2 * step + off,
                };
                if first < jc {
                    sub_step!(acc_c);
                } else {
                    sub_step!(acc);
                }
                if capture == Some(step + 1) {
                    y_tau = y.clone();
                }
            }
            record(out, &y, &v, &mut out_y, &mut out_yd, &mut out_ydd);
        }
        let t: Vec<f64> = (0..n)
            .map(|k| k as f64 * p.t_end / (n - 1) as f64)
            .collect();
        if reach_goal {
            if y_tau.is_empty() {
                // tau is not on this grid (or beyond its end): a probe rollout ends exactly there.
                if let Some(pp) = probe {
                    let probe_items =
                        self.integrate_chunk(pp, false, None, items, (v0, cv), cancel);
                    for r in probe_items.iter() {
                        match r {
                            Ok(tr) => y_tau.extend_from_slice(&tr.y[(tr.n_steps - 1) * dim..]),
                            Err(_) => y_tau.extend(std::iter::repeat_n(f64::NAN, dim)),
                        }
                    }
                }
            }
            if y_tau.len() == nl {
                let blend: Vec<[f64; 3]> = t.iter().map(|&tk| goal_blend(tk, tau, az)).collect();
                for b in 0..items.len() {
                    for d in 0..dim {
                        let e = g[b * dim + d] - y_tau[b * dim + d];
                        for (k, w) in blend.iter().enumerate() {
                            let o = k * dim + d;
                            out_y[b][o] += w[0] * e;
                            out_yd[b][o] += w[1] * e;
                            out_ydd[b][o] += w[2] * e;
                        }
                    }
                }
            }
        }
        out_y
            .into_iter()
            .zip(out_yd)
            .zip(out_ydd)
            .map(|((y, yd), ydd)| {
                if y.iter().chain(&yd).chain(&ydd).any(|v| !v.is_finite()) {
                    return Err(LfdError::Convergence {
                        context: "DMP rollout".into(),
                        iterations: (n - 1) * p.substeps,
                        reason: "the integration diverged (non-finite state): the step is too \
                                 large for the duration; increase n_steps or substeps"
                            .into(),
                    });
                }
                Ok(Trajectory {
                    n_steps: n,
                    dim,
                    t: t.clone(),
                    y,
                    yd,
                    ydd,
                })
            })
            .collect()
    }
}
