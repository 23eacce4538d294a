//! The reward in normal coordinates: the one implementation of eq. (5)'s value and derivatives.
//!
//! Along a sampled nominal path, a point `x = xN_s + N_s d` is given by its offset `d` (`k`
//! values) in a basis `N_s` (`p x k`, orthonormal columns). The MPC uses the normal space of the
//! path (`k = m = p - 1`, [`crate::frame`]); a single point uses the whole space (`N = I`,
//! `k = p`, `d = x - xN`). With `w_js = xN_s - O_j`, the stage cost `c_s(d) = -R(xN_s + N_s d)` is
//!
//! ```text
//! c_s(d)        = d^T Qn_s d + sum_j e_j,   e_j = exp(-(a_js + 2 b_js^T d + d^T C_js d))
//! grad_d c_s    = 2 Qn_s d - sum_j e_j g_j,  g_j = 2 (b_js + C_js d)
//! hess_d c_s    = 2 Qn_s + sum_j e_j (g_j g_j^T - 2 C_js)
//! Qn_s = N_s^T Q N_s,  a_js = w^T Rinv w,  b_js = N_s^T Rinv w,  C_js = N_s^T Rinv N_s
//! ```
//!
//! (`Rinv = Rinv_{c(j)}`), computed once per path. With `delta_j = w_js + N_s d = x - O_j`, the
//! derivatives in the log-parameters `theta` are
//!
//! ```text
//! dc/dlog q_i             = q_i (N d)_i^2
//! dc/dlog r_{c,i}         = -sum_{j in c} e_j r_{c,i} delta_{j,i}^2
//! d grad_d c / dlog q_i   = 2 q_i (N d)_i N[i, :]^T
//! d grad_d c / dlog r_c,i = sum_{j in c} 2 e_j r_{c,i} delta_{j,i} (delta_{j,i} N^T Rinv delta_j - N[i, :]^T)
//! ```
//!
//! Pruning: in the normal space (`k < p`) an obstacle whose exponent stays above 80 on the whole
//! normal line (`a - b^T C^-1 b > 80`, a contribution below `1e-34`) is dropped for that sample;
//! in the whole space (`k = p`) the minimum exponent is 0 (at `x = O_j`) and nothing is dropped.

// Index loops over small fixed-size arrays mirror the formulas in the module docs.
#![allow(clippy::needless_range_loop)]
use super::{Resolved, Reward};

/// Obstacles whose exponent exceeds this on the whole normal line are dropped for that sample.
const PRUNE_EXPONENT: f64 = 80.0;

/// Per-sample constants: `Qn_s` and the range of its obstacle records.
#[derive(Debug, Clone, Copy)]
struct Stage<const K: usize> {
    qn: [[f64; K]; K],
    start: usize,
    end: usize,
}

/// One obstacle's constants at one sample.
#[derive(Debug, Clone, Copy)]
struct ObsConst<const K: usize> {
    a: f64,
    b: [f64; K],
    c: [[f64; K]; K],
    /// `w = xN_s - O_j`.
    w: [f64; 3],
    class: usize,
}

/// How [`NormalForm::set_window`] predicts the obstacles over a horizon: per obstacle a
/// displacement per sample `step[j]` (constant velocity; empty: they stand still), or, when
/// `traj_steps = K > 0`, the positions `traj[(k - 1) n + j]` at the next `K` samples.
#[derive(Clone, Copy)]
pub(crate) struct Prediction<'a> {
    pub step: &'a [[f64; 3]],
    pub traj: &'a [[f64; 3]],
    pub traj_steps: usize,
}

/// The reward along a path in offsets of dimension `k <= K` (see the module doc).
#[derive(Debug, Clone)]
pub(crate) struct NormalForm<const K: usize> {
    k: usize,
    p: usize,
    q: [f64; 3],
    r_inv: Vec<[f64; 3]>,
    n_theta: usize,
    /// Columns of `N_s`, `k` of them per sample.
    basis: Vec<[[f64; 3]; K]>,
    stages: Vec<Stage<K>>,
    obs: Vec<ObsConst<K>>,
}

#[inline]
fn mv<const K: usize>(a: &[[f64; K]; K], x: &[f64; K], k: usize) -> [f64; K] {
    let mut y = [0.0; K];
    for i in 0..k {
        for j in 0..k {
            y[i] += a[i][j] * x[j];
        }
    }
    y
}

impl<const K: usize> NormalForm<K> {
    /// The constants of `reward` at the points `nominal` with bases `basis` (`k` columns each)
    /// around the resolved obstacles.
    pub(crate) fn new(
        reward: &Reward,
        nominal: &[[f64; 3]],
        basis: Vec<[[f64; 3]; K]>,
        k: usize,
        obstacles: &[Resolved],
    ) -> Self {
        let p = reward.dim();
        debug_assert!(k <= K && k <= p && basis.len() == nominal.len());
        let mut q = [0.0; 3];
        q[..p].copy_from_slice(reward.q());
        let r_inv: Vec<[f64; 3]> = (0..reward.classes().len())
            .map(|c| {
                let mut r = [0.0; 3];
                r[..p].copy_from_slice(reward.r_inv(c));
                r
            })
            .collect();
        let mut stages = Vec::with_capacity(nominal.len());
        let mut obs = Vec::new();
        for (xn, n) in nominal.iter().zip(&basis) {
            let mut qn = [[0.0; K]; K];
            for a in 0..k {
                for l in 0..k {
                    qn[a][l] = (0..p).map(|i| q[i] * n[a][i] * n[l][i]).sum();
                }
            }
            let start = obs.len();
            for o in obstacles {
                if let Some(c) = obs_const(p, k, &r_inv[o.class], xn, n, &o.pos, o.class) {
                    obs.push(c);
                }
            }
            stages.push(Stage {
                qn,
                start,
                end: obs.len(),
            });
        }
        NormalForm {
            k,
            p,
            q,
            r_inv,
            n_theta: reward.n_theta(),
            basis,
            stages,
            obs,
        }
    }

    /// Room for `n` obstacle records without reallocating (the online planner's window).
    pub(crate) fn reserve_obstacles(&mut self, n: usize) {
        self.obs.reserve(n.saturating_sub(self.obs.len()));
    }

    /// Drops every obstacle record of samples `clear` and rebuilds those of samples
    /// `s0 + 1 ..= s0 + h` for the obstacles at `obstacles[j].pos + k step[j]` at sample
    /// `s0 + k` (constant-velocity prediction; `step` empty: the obstacles do not move), or at
    /// `traj[(min(k, K) - 1) n + j]` when `K = traj_steps > 0` (a predicted trajectory), with the
    /// constants and pruning of [`NormalForm::new`]. It does not allocate once
    /// [`NormalForm::reserve_obstacles`] made room for `h` times the obstacles.
    pub(crate) fn set_window(
        &mut self,
        nominal: &[[f64; 3]],
        clear: std::ops::Range<usize>,
        s0: usize,
        h: usize,
        obstacles: &[Resolved],
        prediction: Prediction<'_>,
    ) {
        let Prediction {
            step,
            traj,
            traj_steps,
        } = prediction;
        for st in &mut self.stages[clear] {
            st.start = 0;
            st.end = 0;
        }
        self.obs.clear();
        let (p, k) = (self.p, self.k);
        for kk in 1..=h {
            let s = s0 + kk;
            let start = self.obs.len();
            for (j, o) in obstacles.iter().enumerate() {
                let mut pos = o.pos;
                if traj_steps > 0 {
                    pos = traj[(kk.min(traj_steps) - 1) * obstacles.len() + j];
                } else if let Some(v) = step.get(j) {
                    for i in 0..p {
                        pos[i] += kk as f64 * v[i];
                    }
                }
                let r = &self.r_inv[o.class];
                if let Some(c) = obs_const(p, k, r, &nominal[s], &self.basis[s], &pos, o.class) {
                    self.obs.push(c);
                }
            }
            let end = self.obs.len();
            let st = &mut self.stages[s];
            st.start = start;
            st.end = end;
        }
    }

    /// Stage cost `c_s(d)`, with its gradient in `g` and (optionally) its Hessian in `h`.
    /// Inlined into the planner's step evaluation (its hottest loop; measured: a call per
    /// stage costs about 7% of a plan without obstacles).
    #[inline(always)]
    pub(crate) fn cost(
        &self,
        s: usize,
        d: &[f64; K],
        g: &mut [f64; K],
        h: Option<&mut [[f64; K]; K]>,
    ) -> f64 {
        let k = self.k;
        let st = &self.stages[s];
        let qd = mv(&st.qn, d, k);
        let mut f = 0.0;
        for i in 0..k {
            f += d[i] * qd[i];
            g[i] = 2.0 * qd[i];
        }
        let mut hh = [[0.0; K]; K];
        let want_h = h.is_some();
        if want_h {
            for i in 0..k {
                for j in 0..k {
                    hh[i][j] = 2.0 * st.qn[i][j];
                }
            }
        }
        for o in &self.obs[st.start..st.end] {
            let cd = mv(&o.c, d, k);
            let mut ex = o.a;
            let mut de = [0.0; K];
            for i in 0..k {
                ex += 2.0 * o.b[i] * d[i] + d[i] * cd[i];
                de[i] = 2.0 * (o.b[i] + cd[i]);
            }
            let e = (-ex).exp();
            f += e;
            for i in 0..k {
                g[i] -= e * de[i];
            }
            if want_h {
                for i in 0..k {
                    for j in 0..k {
                        hh[i][j] += e * (de[i] * de[j] - 2.0 * o.c[i][j]);
                    }
                }
            }
        }
        if let Some(h) = h {
            *h = hh;
        }
        f
    }

    /// `N_s d` (`p` entries in a `[f64; 3]`).
    #[inline]
    fn position(&self, s: usize, d: &[f64; K]) -> [f64; 3] {
        let cols = &self.basis[s];
        let mut nd = [0.0; 3];
        for (i, v) in nd.iter_mut().enumerate().take(self.p) {
            *v = (0..self.k).map(|l| cols[l][i] * d[l]).sum();
        }
        nd
    }

    /// `dc_s/dtheta` at offset `d` (`n_theta` values into `out`).
    pub(crate) fn theta_gradient(&self, s: usize, d: &[f64; K], out: &mut [f64]) {
        let p = self.p;
        out.iter_mut().for_each(|v| *v = 0.0);
        let nd = self.position(s, d);
        for i in 0..p {
            out[i] = self.q[i] * nd[i] * nd[i];
        }
        let st = &self.stages[s];
        for o in &self.obs[st.start..st.end] {
            let r = &self.r_inv[o.class];
            let (delta, rd, e) = bump(p, &o.w, &nd, r);
            let base = p * (1 + o.class);
            for i in 0..p {
                out[base + i] -= e * rd[i] * delta[i];
            }
        }
    }

    /// `d grad_d c_s / dtheta` at offset `d` (`k x n_theta`, row-major into `out`).
    pub(crate) fn mixed(&self, s: usize, d: &[f64; K], out: &mut [f64]) {
        let m = self.k;
        let p = self.p;
        let nt = self.n_theta;
        out.iter_mut().for_each(|v| *v = 0.0);
        let cols = &self.basis[s];
        let q = &self.q;
        let nd = self.position(s, d);
        for i in 0..p {
            // column log q_i: 2 q_i (N d)_i N[i, :]^T
            for l in 0..m {
                out[l * nt + i] += 2.0 * q[i] * nd[i] * cols[l][i];
            }
        }
        let st = &self.stages[s];
        for o in &self.obs[st.start..st.end] {
            let r = &self.r_inv[o.class];
            let (delta, rd, e) = bump(p, &o.w, &nd, r);
            // N^T Rinv delta
            let mut nrd = [0.0; K];
            for (l, v) in nrd.iter_mut().enumerate().take(m) {
                *v = (0..p).map(|i| cols[l][i] * rd[i]).sum();
            }
            let base = p * (1 + o.class);
            for i in 0..p {
                // 2 e r_i delta_i (delta_i N^T Rinv delta - N[i, :]^T)
                let s2 = 2.0 * e * rd[i];
                for l in 0..m {
                    out[l * nt + base + i] += s2 * (delta[i] * nrd[l] - cols[l][i]);
                }
            }
        }
    }
}

/// One obstacle's constants at one sample (`xn`, basis `n`), or `None` when it is pruned
/// (its exponent exceeds [`PRUNE_EXPONENT`] on the whole normal line).
#[inline]
fn obs_const<const K: usize>(
    p: usize,
    k: usize,
    r: &[f64; 3],
    xn: &[f64; 3],
    n: &[[f64; 3]; K],
    pos: &[f64; 3],
    class: usize,
) -> Option<ObsConst<K>> {
    let mut w = [0.0; 3];
    let mut a = 0.0;
    for i in 0..p {
        w[i] = xn[i] - pos[i];
        a += r[i] * w[i] * w[i];
    }
    let mut b = [0.0; K];
    let mut c = [[0.0; K]; K];
    for e in 0..k {
        b[e] = (0..p).map(|i| n[e][i] * r[i] * w[i]).sum();
        for l in 0..k {
            c[e][l] = (0..p).map(|i| r[i] * n[e][i] * n[l][i]).sum();
        }
    }
    let min_exponent = match k {
        _ if k == p => 0.0,
        1 => a - b[0] * b[0] / c[0][0],
        _ => {
            let det = c[0][0] * c[1][1] - c[0][1] * c[1][0];
            a - (c[1][1] * b[0] * b[0] - 2.0 * c[0][1] * b[0] * b[1] + c[0][0] * b[1] * b[1]) / det
        }
    };
    (min_exponent <= PRUNE_EXPONENT).then_some(ObsConst { a, b, c, w, class })
}

/// `delta = w + N d`, `Rinv delta` and `e = exp(-delta^T Rinv delta)` of one obstacle.
#[inline]
fn bump(p: usize, w: &[f64; 3], nd: &[f64; 3], r: &[f64; 3]) -> ([f64; 3], [f64; 3], f64) {
    let mut delta = [0.0; 3];
    let mut rd = [0.0; 3];
    let mut ex = 0.0;
    for i in 0..p {
        delta[i] = w[i] + nd[i];
        rd[i] = r[i] * delta[i];
        ex += delta[i] * rd[i];
    }
    (delta, rd, (-ex).exp())
}

/// The whole-space form at one point: `N = I` (`k = p`), one stage at `nominal`.
pub(crate) fn at_point(reward: &Reward, nominal: &[f64], obstacles: &[Resolved]) -> NormalForm<3> {
    let p = reward.dim();
    let mut xn = [0.0; 3];
    xn[..p].copy_from_slice(nominal);
    let mut eye = [[0.0; 3]; 3];
    for i in 0..p {
        eye[i][i] = 1.0;
    }
    NormalForm::new(reward, &[xn], vec![eye], p, obstacles)
}
