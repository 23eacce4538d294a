//! `problem`: one MPC step's box-constrained problem.
//!
//! At step `t` (`t = 0 .. T-2`) the horizon is `H = min(Tp, T - 1 - t)` (cut to the samples
//! left) and the unknowns are `U = (u_t .. u_{t+H-1})` (`n = H m` values, command-major) in the
//! box `lo <= u_i <= hi` (the command bound and, with the lag, the walls `d_min`, `d_max`). The
//! offsets follow `D_k = A D_{k-1} + B u_{t+k-1}` from `D_0 = d_t`, and the cost is
//!
//! ```text
//! J(U) = sum_{k=1..H} c_{t+k}(D_k),   c_s(d) = -R(xN_s + N_s d) + w_s |d|^2
//! ```
//!
//! with `-R` from the reward's normal-coordinate form ([`crate::reward::NormalForm`], constants
//! computed once per plan) and the terminal term `w_s |d|^2` on the offsets of the last samples,
//! which brings the plan back to the nominal's end (the goal):
//!
//! ```text
//! w_s   = (TERMINAL_WEIGHT / l^2) 10^(-TERMINAL_DECADES tau_s / TERMINAL_SPAN)  if tau_s <= TERMINAL_SPAN, else 0
//! tau_s = (T - 1 - s) / (T - 1)        (the fraction of the path still to go)
//! ```
//!
//! with `TERMINAL_WEIGHT = 1e6`, `TERMINAL_DECADES = 12`, `TERMINAL_SPAN = 0.2` and `l` the
//! nominal path's extent (its largest coordinate range): `w_{T-1} = 1e6 / l^2` at the last
//! sample, ten times less every 1/60 of the path before it, `1e-6 / l^2` a fifth of the path
//! before the end and zero earlier. A plan whose offsets are back to zero before the last fifth
//! does not change at all. Why a ramp and not a term on the last sample alone: with unbounded
//! commands every offset is reachable in one step, so the optimum is chosen sample by sample,
//! and a term on `d_{T-1}` alone leaves the path where the obstacles put it until a jump in the
//! last sample (measured: up to 42 mm on `benches/goal_miss.py`'s reach). With the ramp, the
//! offset balances the reward's pull against `w_s`, `2 (Qn_s + w_s) d = N_s^T grad R_E`: it
//! falls in a logistic curve where `w_s` passes the reward's stiffness (Q's: `Q l^2 ~ 10`, about
//! 8% of the path before the end). Where the goal lies in an obstacle's response the balance can
//! have two branches and the return is abrupt (a fold, over a few samples); it happens all the
//! same.
//!
//! The end. At the last sample `2 w_{T-1} d = N^T grad_x R` (the last step's stationarity); an
//! obstacle term pulls by at most `sqrt(2 r) e^-1/2` (`r` its largest `R_inv` entry along the
//! normal), so the end misses the goal by `|d| <= 0.43 sqrt(r l^2) 1e-6 l`: about 1e-5 of the
//! extent for the paper's responses (`r l^2 ~ 700`), 4e-4 of it for a response as narrow as
//! `l / 1000`. The terminal term outweighs an obstacle's negative curvature at the goal (`2 r e`,
//! `e` its term there) while `r l^2 e < 1e6`: the goal is reached when it lies inside an
//! obstacle's learnt response (`e > 1/2`) too. The weights do not depend on the reward's
//! parameters, so the IOC's sensitivity ([`super::sensitivity`]) takes them in through the
//! stage Hessians `G_k` (which hold `2 w_s I`) and nothing else. The offsets are a block
//! lower-triangular linear map of the commands (`dD_k/du_i = A^{k-i} B`, `i < k`), so with the
//! stage gradients `gD_k` and Hessians `G_k`:
//!
//! ```text
//! gradient:  r_{H-1} = gD_{H-1},  r_i = gD_i + A^T r_{i+1},  grad_{u_i} J = B^T r_i     O(H m^2)
//! Hessian:   S_{H-1} = G_{H-1},   S_j = G_j + A^T S_{j+1} A,
//!            H_ij (i <= j) = B^T (A^T)^{j-i} S_j B                                       O(H^2 m^3)
//! ```

// Index loops over small fixed-size arrays mirror the formulas in the module docs.
#![allow(clippy::needless_range_loop)]
use super::params::{Checked, MpcParams};
use crate::error::{check_finite, LfdError, Result};
use crate::frame::Frame;
use crate::numeric::small::{mm, mtm, mtv, mv};
use crate::reward::{NormalForm, Obstacle, Reward};
use nalgebra::DMatrix;

/// Scratch buffers of a plan (allocated once, reused by every step).
#[derive(Debug, Clone)]
pub(crate) struct Work {
    pub(crate) dk: Vec<[f64; 2]>,
    pub(crate) gk: Vec<[f64; 2]>,
    pub(crate) hk: Vec<[f64; 4]>,
    pub(crate) sk: Vec<[f64; 4]>,
    pub(crate) g: Vec<f64>,
    pub(crate) h: Vec<f64>,
    pub(crate) hff: Vec<f64>,
    pub(crate) step: Vec<f64>,
    pub(crate) trial: Vec<f64>,
    pub(crate) rhs: Vec<f64>,
    pub(crate) free: Vec<usize>,
}

impl Work {
    pub(crate) fn new(n_max: usize, h_max: usize) -> Self {
        Work {
            dk: vec![[0.0; 2]; h_max],
            gk: vec![[0.0; 2]; h_max],
            hk: vec![[0.0; 4]; h_max],
            sk: vec![[0.0; 4]; h_max],
            g: vec![0.0; n_max],
            h: vec![0.0; n_max * n_max],
            hff: vec![0.0; n_max * n_max],
            step: vec![0.0; n_max],
            trial: vec![0.0; n_max],
            rhs: vec![0.0; n_max],
            free: Vec::with_capacity(n_max),
        }
    }
}

/// Whether `u` sits on the (finite) bound `b`, within `rel (1 + |b|)`.
#[inline]
pub(crate) fn at_bound(u: f64, b: f64, rel: f64) -> bool {
    b.is_finite() && (u - b).abs() <= rel * (1.0 + b.abs())
}

/// The terminal weight at the last sample, relative to the path's extent `l`:
/// `w_{T-1} = TERMINAL_WEIGHT / l^2` (see the module doc).
pub(crate) const TERMINAL_WEIGHT: f64 = 1e6;
/// The last fraction of the path's samples over which the terminal weight rises.
pub(crate) const TERMINAL_SPAN: f64 = 0.2;
/// Decades the terminal weight rises by over [`TERMINAL_SPAN`].
pub(crate) const TERMINAL_DECADES: f64 = 12.0;

/// The terminal weights `w_s` of a path of `t_len >= 2` samples and extent `extent > 0`:
/// `w_s = (TERMINAL_WEIGHT / l^2) 10^(-TERMINAL_DECADES tau_s / TERMINAL_SPAN)` with
/// `tau_s = (T - 1 - s) / (T - 1)` up to `TERMINAL_SPAN`, zero before.
fn terminal_weights(t_len: usize, extent: f64) -> Vec<f64> {
    let last = (t_len - 1) as f64;
    // w_{s-1} = w_s 10^(-TERMINAL_DECADES / (TERMINAL_SPAN (T - 1))): one power, not one per sample
    let ratio = 10f64.powf(-TERMINAL_DECADES / (TERMINAL_SPAN * last));
    let mut w = vec![0.0; t_len];
    let mut v = TERMINAL_WEIGHT / (extent * extent);
    for s in (0..t_len).rev() {
        if (last - s as f64) / last > TERMINAL_SPAN {
            break;
        }
        w[s] = v;
        v *= ratio;
    }
    w
}

/// A prepared planning problem: one nominal path, one environment, one reward.
#[derive(Debug, Clone)]
pub struct Planner {
    pub(crate) reward: Reward,
    pub(crate) frame: Frame,
    pub(crate) nominal: Vec<[f64; 3]>,
    pub(crate) p: usize,
    pub(crate) cfg: Checked,
    /// The reward along the path in normal coordinates.
    pub(crate) form: NormalForm<2>,
    /// The terminal weights `w_s` on the offsets, one per sample (zero before the span).
    pub(crate) terminal: Vec<f64>,
    /// The first sample with a positive terminal weight.
    pub(crate) span_start: usize,
}

/// The frame of `nominal` after checking it has the reward's dimension `p`.
fn framed(nominal: &DMatrix<f64>, p: usize) -> Result<Frame> {
    if nominal.ncols() != p {
        return Err(LfdError::shape(
            "nominal",
            format!("(T, {p}) like the reward's Q"),
            format!("({}, {})", nominal.nrows(), nominal.ncols()),
        ));
    }
    Frame::new(nominal)
}

impl Planner {
    /// Validates the inputs and precomputes the per-sample constants.
    ///
    /// # Errors
    /// `ValueError`-class errors naming `nominal` (shape, NaN, repeated points), `obstacles`
    /// (dimension, NaN, a class the reward has no `R_inv` for), `A`/`d_bounds` (incompatible
    /// with the path's dimension).
    pub fn new(
        nominal: &DMatrix<f64>,
        obstacles: &[Obstacle],
        reward: &Reward,
        params: &MpcParams,
    ) -> Result<Self> {
        let p = reward.dim();
        let frame = framed(nominal, p)?;
        let resolved = reward.resolve("obstacles", obstacles)?;
        let cfg = params.check(p - 1)?;
        Ok(Self::build(nominal, frame, &resolved, reward, cfg))
    }

    /// The same problem (reward, settings) along another nominal path of the same dimension,
    /// with no obstacle records (the online planner's new nominal,
    /// [`crate::online::OnlinePlanner::set_nominal_ahead`]).
    ///
    /// # Errors
    /// As [`Planner::new`] for `nominal` (shape, NaN, repeated points).
    pub(crate) fn along(&self, nominal: &DMatrix<f64>) -> Result<Self> {
        let p = self.p;
        let frame = framed(nominal, p)?;
        Ok(Self::build(
            nominal,
            frame,
            &[],
            &self.reward,
            self.cfg.clone(),
        ))
    }

    /// The per-sample constants of a checked problem (`frame` the nominal's).
    fn build(
        nominal: &DMatrix<f64>,
        frame: Frame,
        resolved: &[crate::reward::Resolved],
        reward: &Reward,
        cfg: Checked,
    ) -> Self {
        let p = reward.dim();
        let m = p - 1;
        let t_len = nominal.nrows();
        let pts: Vec<[f64; 3]> = (0..t_len)
            .map(|t| {
                let mut v = [0.0; 3];
                for (i, vi) in v.iter_mut().enumerate().take(p) {
                    *vi = nominal[(t, i)];
                }
                v
            })
            .collect();
        let basis: Vec<[[f64; 3]; 2]> = (0..t_len).map(|s| *frame.columns(s)).collect();
        let form = NormalForm::new(reward, &pts, basis, m, resolved);
        // The extent is positive: the frame refused a path of repeated points.
        let extent = (0..p)
            .map(|i| nominal.column(i).max() - nominal.column(i).min())
            .fold(0.0, f64::max);
        let terminal = terminal_weights(t_len, extent);
        Planner {
            reward: reward.clone(),
            frame,
            nominal: pts,
            p,
            cfg,
            form,
            span_start: terminal.iter().position(|&w| w > 0.0).unwrap_or(t_len),
            terminal,
        }
    }

    /// The terminal weight `w_s` on the offset at sample `s` (see the module doc).
    ///
    /// # Panics
    /// If `s >= T`.
    #[cfg(test)]
    pub(crate) fn terminal_weight(&self, s: usize) -> f64 {
        self.terminal[s]
    }

    /// Number of samples `T`.
    pub(crate) fn len(&self) -> usize {
        self.nominal.len()
    }

    /// The frame along the nominal path.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// Horizon of step `t`: `min(Tp, T - 1 - t)`.
    pub(crate) fn step_horizon(&self, t: usize) -> usize {
        self.cfg.horizon.min(self.len() - 1 - t)
    }

    /// Lower and upper bound of command component `i`.
    #[cfg(test)]
    pub(crate) fn command_bounds(&self, i: usize) -> (f64, f64) {
        (self.cfg.lo[i], self.cfg.hi[i])
    }

    /// Stage cost `c_s(d)` with its gradient and (optionally) Hessian (stride 2) in `d`, the
    /// terminal term `w_s |d|^2` included.
    #[inline]
    fn stage(&self, s: usize, d: &[f64; 2], g: &mut [f64; 2], h: Option<&mut [f64; 4]>) -> f64 {
        match h {
            None => {
                let f = self.form.cost(s, d, g, None);
                if s < self.span_start {
                    return f;
                }
                f + self.terminal_term(s, d, g, None)
            }
            Some(h) => {
                let mut hh = [[0.0; 2]; 2];
                let f = self.form.cost(s, d, g, Some(&mut hh));
                *h = [hh[0][0], hh[0][1], hh[1][0], hh[1][1]];
                if s < self.span_start {
                    return f;
                }
                f + self.terminal_term(s, d, g, Some(h))
            }
        }
    }

    /// `w_s |d|^2`, its gradient `2 w_s d` added to `g` and its Hessian `2 w_s I` to `h`.
    #[inline]
    fn terminal_term(
        &self,
        s: usize,
        d: &[f64; 2],
        g: &mut [f64; 2],
        h: Option<&mut [f64; 4]>,
    ) -> f64 {
        let w = self.terminal[s];
        let m = self.cfg.m;
        let mut f = 0.0;
        for i in 0..m {
            g[i] += 2.0 * w * d[i];
            f += w * d[i] * d[i];
        }
        if let Some(h) = h {
            for i in 0..m {
                h[i * 2 + i] += 2.0 * w;
            }
        }
        f
    }

    /// Cost of step `t` (`order` 0), plus its gradient in `ws.g` (1) and Hessian in `ws.h` (2).
    pub(crate) fn eval(
        &self,
        t: usize,
        h: usize,
        dt: &[f64; 2],
        u: &[f64],
        ws: &mut Work,
        order: u8,
    ) -> f64 {
        let m = self.cfg.m;
        let (a, b) = (&self.cfg.a, &self.cfg.b);
        let mut d = *dt;
        let mut f = 0.0;
        for k in 0..h {
            let ad = mv(a, &d, m);
            let mut uk = [0.0; 2];
            uk[..m].copy_from_slice(&u[k * m..k * m + m]);
            let bu = mv(b, &uk, m);
            for i in 0..m {
                d[i] = ad[i] + bu[i];
            }
            ws.dk[k] = d;
            let mut gk = [0.0; 2];
            if order >= 2 {
                let mut hk = [0.0; 4];
                f += self.stage(t + k + 1, &d, &mut gk, Some(&mut hk));
                ws.hk[k] = hk;
            } else {
                f += self.stage(t + k + 1, &d, &mut gk, None);
            }
            ws.gk[k] = gk;
        }
        if order == 0 {
            return f;
        }
        // gradient: r_{H-1} = gD_{H-1}, r_i = gD_i + A^T r_{i+1}, g_i = B^T r_i
        let n = h * m;
        let mut r = [0.0; 2];
        for i in (0..h).rev() {
            let ar = mtv(a, &r, m);
            for l in 0..m {
                r[l] = ws.gk[i][l] + ar[l];
            }
            let gi = mtv(b, &r, m);
            ws.g[i * m..i * m + m].copy_from_slice(&gi[..m]);
        }
        if order < 2 {
            return f;
        }
        // Hessian: S_{H-1} = G_{H-1}, S_j = G_j + A^T S_{j+1} A;
        // H_ij (i <= j) = B^T (A^T)^{j-i} S_j B.
        let mut s = [0.0; 4];
        for j in (0..h).rev() {
            let asa = mtm(a, &mm(&s, a, m), m);
            for l in 0..4 {
                s[l] = ws.hk[j][l] + asa[l];
            }
            ws.sk[j] = s;
        }
        for j in 0..h {
            let mut w = mm(&ws.sk[j], b, m); // (A^T)^{j-i} S_j B, starting at i = j
            for i in (0..=j).rev() {
                let blk = mtm(b, &w, m);
                for k in 0..m {
                    for l in 0..m {
                        let v = blk[k * 2 + l];
                        ws.h[(i * m + k) * n + (j * m + l)] = v;
                        ws.h[(j * m + l) * n + (i * m + k)] = v;
                    }
                }
                w = mtm(a, &w, m);
            }
        }
        f
    }

    /// Cost `J(U)` of step `t` from offset `d_t` (for checks; `u` has `H m` entries).
    #[cfg(test)]
    pub(crate) fn step_cost(&self, t: usize, d_t: &[f64], u: &[f64]) -> Result<f64> {
        let (h, dt) = self.check_step(t, d_t, u)?;
        let mut ws = Work::new(h * self.cfg.m, h);
        Ok(self.eval(t, h, &dt, u, &mut ws, 0))
    }

    /// Gradient of `J` in `U` at step `t`.
    #[cfg(test)]
    pub(crate) fn step_gradient(&self, t: usize, d_t: &[f64], u: &[f64]) -> Result<Vec<f64>> {
        let (h, dt) = self.check_step(t, d_t, u)?;
        let n = h * self.cfg.m;
        let mut ws = Work::new(n, h);
        self.eval(t, h, &dt, u, &mut ws, 1);
        Ok(ws.g[..n].to_vec())
    }

    /// Hessian of `J` in `U` at step `t` (`n x n`).
    #[cfg(test)]
    pub(crate) fn step_hessian(&self, t: usize, d_t: &[f64], u: &[f64]) -> Result<DMatrix<f64>> {
        let (h, dt) = self.check_step(t, d_t, u)?;
        let n = h * self.cfg.m;
        let mut ws = Work::new(n, h);
        self.eval(t, h, &dt, u, &mut ws, 2);
        Ok(DMatrix::from_row_slice(n, n, &ws.h[..n * n]))
    }

    pub(crate) fn check_step(&self, t: usize, d_t: &[f64], u: &[f64]) -> Result<(usize, [f64; 2])> {
        let m = self.cfg.m;
        if t + 1 >= self.len() {
            return Err(LfdError::invalid(
                "t",
                format!("steps run from 0 to T - 2 = {}", self.len() - 2),
            ));
        }
        let h = self.step_horizon(t);
        if d_t.len() != m {
            return Err(LfdError::shape(
                "d_t",
                format!("({m},)"),
                format!("({},)", d_t.len()),
            ));
        }
        if u.len() != h * m {
            return Err(LfdError::shape(
                "u",
                format!("({},) = horizon * m", h * m),
                format!("({},)", u.len()),
            ));
        }
        check_finite("d_t", d_t)?;
        check_finite("u", u)?;
        let mut dt = [0.0; 2];
        dt[..m].copy_from_slice(d_t);
        Ok((h, dt))
    }

    #[inline]
    pub(crate) fn bounds(&self, i: usize) -> (f64, f64) {
        let c = i % self.cfg.m;
        (self.cfg.lo[c], self.cfg.hi[c])
    }

    pub(crate) fn projected_gradient(&self, u: &[f64], g: &[f64]) -> f64 {
        let mut pg = 0.0f64;
        for i in 0..u.len() {
            let (lo, hi) = self.bounds(i);
            let v = (u[i] - (u[i] - g[i]).clamp(lo, hi)).abs();
            pg = pg.max(v);
        }
        pg
    }
}
