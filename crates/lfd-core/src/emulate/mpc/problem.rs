//! `problem`: one MPC step's box-constrained problem.
//!
//! At step `t` (`t = 0 .. T-2`) the horizon is `H = min(Tp, T - 1 - t)` (cut to the samples
//! left) and the unknowns are `U = (u_t .. u_{t+H-1})` (`n = H m` values, command-major) in the
//! box `lo <= u_i <= hi` (the command bound and, with the lag, the walls `d_min`, `d_max`). The
//! offsets follow `D_k = A D_{k-1} + B u_{t+k-1}` from `D_0 = d_t`, and the cost is
//!
//! ```text
//! J(U) = sum_{k=1..H} c_{t+k}(D_k),   c_s(d) = -R(xN_s + N_s d)
//! ```
//!
//! with the stage cost `c_s` of the reward's normal-coordinate form
//! ([`crate::reward::NormalForm`], constants computed once per plan). The offsets are a block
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
        if nominal.ncols() != p {
            return Err(LfdError::shape(
                "nominal",
                format!("(T, {p}) like the reward's Q"),
                format!("({}, {})", nominal.nrows(), nominal.ncols()),
            ));
        }
        let frame = Frame::new(nominal)?;
        let resolved = reward.resolve("obstacles", obstacles)?;
        let m = p - 1;
        let cfg = params.check(m)?;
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
        let form = NormalForm::new(reward, &pts, basis, m, &resolved);
        Ok(Planner {
            reward: reward.clone(),
            frame,
            nominal: pts,
            p,
            cfg,
            form,
        })
    }

    /// Number of samples `T`.
    pub fn len(&self) -> usize {
        self.nominal.len()
    }

    /// Always false.
    pub fn is_empty(&self) -> bool {
        self.nominal.is_empty()
    }

    /// Normal dimension `m`.
    pub fn normal_dim(&self) -> usize {
        self.cfg.m
    }

    /// The frame along the nominal path.
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// Horizon of step `t`: `min(Tp, T - 1 - t)`.
    pub fn step_horizon(&self, t: usize) -> usize {
        self.cfg.horizon.min(self.len() - 1 - t)
    }

    /// Lower and upper bound of command component `i`.
    pub fn command_bounds(&self, i: usize) -> (f64, f64) {
        (self.cfg.lo[i], self.cfg.hi[i])
    }

    /// Stage cost `c_s(d)` with its gradient and (optionally) Hessian (stride 2) in `d`.
    #[inline]
    fn stage(&self, s: usize, d: &[f64; 2], g: &mut [f64; 2], h: Option<&mut [f64; 4]>) -> f64 {
        match h {
            None => self.form.cost(s, d, g, None),
            Some(h) => {
                let mut hh = [[0.0; 2]; 2];
                let f = self.form.cost(s, d, g, Some(&mut hh));
                *h = [hh[0][0], hh[0][1], hh[1][0], hh[1][1]];
                f
            }
        }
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
    pub fn step_cost(&self, t: usize, d_t: &[f64], u: &[f64]) -> Result<f64> {
        let (h, dt) = self.check_step(t, d_t, u)?;
        let mut ws = Work::new(h * self.cfg.m, h);
        Ok(self.eval(t, h, &dt, u, &mut ws, 0))
    }

    /// Gradient of `J` in `U` at step `t`.
    pub fn step_gradient(&self, t: usize, d_t: &[f64], u: &[f64]) -> Result<Vec<f64>> {
        let (h, dt) = self.check_step(t, d_t, u)?;
        let n = h * self.cfg.m;
        let mut ws = Work::new(n, h);
        self.eval(t, h, &dt, u, &mut ws, 1);
        Ok(ws.g[..n].to_vec())
    }

    /// Hessian of `J` in `U` at step `t` (`n x n`).
    pub fn step_hessian(&self, t: usize, d_t: &[f64], u: &[f64]) -> Result<DMatrix<f64>> {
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
