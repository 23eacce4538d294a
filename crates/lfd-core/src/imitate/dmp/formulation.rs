//! The five transformation systems and the exact images of a learnt rollout.
//!
//! For every dimension `d` (coupled only through the shared phase), with the forcing `F(s)` of
//! [`super::basis`]:
//!
//! ```text
//! tau * dz/dt = alpha_z * (beta_z * (g - y) - z) + h(s),   tau * dy/dt = z
//! ```
//!
//! with `h(s)` chosen by the [`Formulation`]:
//!
//! * [`Formulation::Ijspeert2002`] (`"2002"`, the paper's): `h(s) = F(s) * (g - y0)`;
//! * [`Formulation::Pastor2013`] (`"2013"`, Pastor et al. 2009 / Ijspeert et al. 2013 with the
//!   goal-shift term): `h(s) = F(s) - alpha_z * beta_z * (g - y0) * s`, well behaved when the goal
//!   moves close to the start;
//! * [`Formulation::Plain`] (`"plain"`, movement_primitives' default): `h(s) = F(s)`;
//! * [`Formulation::Invariant`] (`"invariant"`): `h(s) = A F(s)` with the similarity `A = s R`
//!   ([`similarity`]) that maps the demonstrated start-to-goal vector `g - y0` to the new one
//!   `g' - y0'`: `s = |g' - y0'| / |g - y0|` and `R` the minimal rotation between the two
//!   directions (the rotation in the plane they span; in 2-D simply the rotation, in 3-D the one
//!   about `(g - y0) x (g' - y0')`; in 1-D `A = (g' - y0') / (g - y0)`, the 2002 form). The
//!   forcing is learnt unscaled (as `plain`). Unlike the 2002 form it does not depend on each
//!   coordinate's amplitude, so start and goal level in a coordinate are harmless. A demo with
//!   `|g - y0| <= 1e-6` times its extent has `A = I` (all of `degenerate()` set).
//!
//! **Images of the learnt rollout.** The transformation system is linear, so with
//! `y = y0' + A u`: for `A = D = diag((g' - y0') / (g - y0))` (2002, 1 in degenerate dimensions),
//! `A = s R` (invariant) or the hybrid `A` (any `A` with `A (g - y0) = g' - y0'`), a rollout to `(y0', g')` started with velocity `A v0` is exactly
//! `y0' + A (y - y0)` where `y` is the rollout to `(y0, g)` started with `v0`. The learnt start
//! velocity carried so ([`Dmp::transformed_start_velocity`], `RolloutSpec::learnt_start_velocity`)
//! makes every rollout start as the demonstration does; `2013` and `plain` keep `v0` unchanged
//! (they commute with translations of start and goal, and have no other exact image).
//!
//! **The 2002 form when `g == y0`**: a dimension whose demonstrated amplitude `|g - y0|` is at most
//! `1e-6` times the path's extent (its largest per-dimension range) is *degenerate*: its forcing is
//! learnt and applied unscaled (factor 1 instead of `g - y0`), so the demonstrated excursion is
//! reproduced as is in that dimension (translated with the start) instead of dividing by zero.
//! A new goal equal to the new start in a non-degenerate dimension gives a zero forcing term
//! there (the dimension moves straight to its goal), as the 2002 definition says.
//!
//! **Heuristic constants** (private; issue 25). `DEGENERATE_AMPLITUDE = 1e-6`: the relative
//! amplitude below which `g - y0` is round-off of a closed path, not a movement to scale by (the
//! 2002 division would amplify it by up to 1e6; a LASA demo's smallest real amplitude is ~1e-2 of
//! its extent, so any threshold between would do). `HYBRID_RHO = (1/4, 1/2)`: the hybrid form's
//! weight of the 2002 scaling rises from 0 at `rho_d = 1/4` to 1 at `rho_d = 1/2`; the values
//! were chosen on `benches/accuracy.py` (issue 14: the 2002 scaling where the amplitude spans at
//! least half the coordinate's range, the similarity where it is under a quarter, smooth in
//! between so that no demo set sits on a switch); the task model's form choice
//! (`choose_generalisation`) picks the hybrid form on those numbers.

use super::{Dmp, Formulation};
use crate::Result;

/// A 2002 dimension is degenerate when `|g - y0| <= DEGENERATE_AMPLITUDE * extent`.
pub(super) const DEGENERATE_AMPLITUDE: f64 = 1e-6;

/// The linear map carrying a demonstration to a new start and goal (see `Dmp::frame_map`).
pub(super) enum FrameMap {
    Identity,
    Diag(Vec<f64>),
    /// Row-major `dim x dim`.
    Full(Vec<f64>),
}

impl FrameMap {
    pub(super) fn apply(&self, x: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; x.len()];
        self.apply_into(x, &mut out);
        out
    }

    pub(super) fn apply_into(&self, x: &[f64], out: &mut [f64]) {
        let dim = x.len();
        match self {
            FrameMap::Identity => out.copy_from_slice(x),
            FrameMap::Diag(k) => {
                for d in 0..dim {
                    out[d] = k[d] * x[d];
                }
            }
            FrameMap::Full(m) => {
                for d in 0..dim {
                    out[d] = (0..dim).map(|e| m[d * dim + e] * x[e]).sum();
                }
            }
        }
    }
}

/// The similarity `A = s R` (row-major) with `A u = w`: `s = |w| / |u|` and `R` the minimal
/// rotation taking the direction of `u` to that of `w` (the rotation in the plane they span,
/// the identity on its orthogonal complement; for opposite directions a half turn in the plane of
/// `u` and the coordinate axis least aligned with it). In 1-D, `A = w / u`. `u` must be non-zero.
pub(super) fn similarity(u: &[f64], w: &[f64]) -> Vec<f64> {
    let dim = u.len();
    if dim == 1 {
        return vec![w[0] / u[0]];
    }
    let norm = |x: &[f64]| x.iter().map(|v| v * v).sum::<f64>().sqrt();
    let (nu, nw) = (norm(u), norm(w));
    let scale = nw / nu;
    let mut m = vec![0.0; dim * dim];
    for d in 0..dim {
        m[d * dim + d] = scale;
    }
    if nw == 0.0 {
        return m;
    }
    let a: Vec<f64> = u.iter().map(|v| v / nu).collect();
    let b: Vec<f64> = w.iter().map(|v| v / nw).collect();
    let c: f64 = a.iter().zip(&b).map(|(x, y)| x * y).sum();
    let mut q: Vec<f64> = b.iter().zip(&a).map(|(y, x)| y - c * x).collect();
    let nq = norm(&q);
    let (cos, sin) = if nq > 1e-12 {
        q.iter_mut().for_each(|v| *v /= nq);
        (c, nq)
    } else if c > 0.0 {
        return m;
    } else {
        // Opposite directions: a half turn in the plane of `a` and the least aligned axis.
        let k = (0..dim)
            .min_by(|&i, &j| a[i].abs().total_cmp(&a[j].abs()))
            .unwrap_or(0);
        q = (0..dim).map(|i| f64::from(i == k) - a[k] * a[i]).collect();
        let nq = norm(&q);
        q.iter_mut().for_each(|v| *v /= nq);
        (-1.0, 0.0)
    };
    // R = I + (cos - 1)(a a^T + q q^T) + sin (q a^T - a q^T)
    for i in 0..dim {
        for j in 0..dim {
            let r = (cos - 1.0) * (a[i] * a[j] + q[i] * q[j]) + sin * (q[i] * a[j] - a[i] * q[j]);
            m[i * dim + j] += scale * r;
        }
    }
    m
}

/// Zero and full weight of a coordinate's 2002 scaling in the hybrid form: `rho_d = |g - y0|_d /
/// range_d` of `1/4` and `1/2` (see the module docs).
const HYBRID_RHO: (f64, f64) = (0.25, 0.5);

/// The hybrid form's weight of each coordinate's 2002 scaling, from the demonstrated amplitude
/// `span_d = (g - y0)_d` and the coordinate's range along the path: `smoothstep((rho - 1/4) /
/// (1/4))` with `rho = |span| / range`, and 0 where `|span| <= min_span` (a coordinate that does
/// not move, up to [`DEGENERATE_AMPLITUDE`] of the path's extent, is never scaled).
pub(super) fn hybrid_weights(span: &[f64], range: &[f64], min_span: f64) -> Vec<f64> {
    let (lo, hi) = HYBRID_RHO;
    span.iter()
        .zip(range)
        .map(|(&a, &r)| {
            let rho = if a.abs() > min_span && r > 0.0 {
                a.abs() / r
            } else {
                0.0
            };
            let x = ((rho - lo) / (hi - lo)).clamp(0.0, 1.0);
            x * x * (3.0 - 2.0 * x)
        })
        .collect()
}

/// The hybrid map (row-major): row `d` is `w_d (w / u)_d e_d^T + (1 - w_d)` times the row of
/// [`similarity`]`(u, w)`, so that `A u = w`. `u` must be non-zero, and non-zero in every
/// coordinate of positive weight.
pub(super) fn hybrid(u: &[f64], w: &[f64], weights: &[f64]) -> Vec<f64> {
    let dim = u.len();
    let mut m = similarity(u, w);
    for (d, &om) in weights.iter().enumerate() {
        if om > 0.0 {
            for e in 0..dim {
                m[d * dim + e] *= 1.0 - om;
            }
            m[d * dim + d] += om * w[d] / u[d];
        }
    }
    m
}

impl Dmp {
    /// The map `A` that carries the demonstration to a new `start` and `goal`: a rollout there
    /// from the start velocity `A v0` is `start + A (y - y0)` for the learnt rollout `y`
    /// (exactly, up to rounding, for the `2002` and `invariant` forms; see the module docs).
    pub(super) fn frame_map(&self, start: &[f64], goal: &[f64]) -> FrameMap {
        let dim = self.dim();
        match self.params.formulation {
            Formulation::Pastor2013 | Formulation::Plain => FrameMap::Identity,
            Formulation::Ijspeert2002 => FrameMap::Diag(
                (0..dim)
                    .map(|d| {
                        if self.degenerate[d] {
                            1.0
                        } else {
                            (goal[d] - start[d]) / (self.goal[d] - self.start[d])
                        }
                    })
                    .collect(),
            ),
            Formulation::Invariant | Formulation::Hybrid => {
                if self.degenerate.iter().all(|&b| b) {
                    return FrameMap::Identity;
                }
                let u: Vec<f64> = (0..dim).map(|d| self.goal[d] - self.start[d]).collect();
                let w: Vec<f64> = (0..dim).map(|d| goal[d] - start[d]).collect();
                FrameMap::Full(match self.params.formulation {
                    Formulation::Hybrid => hybrid(&u, &w, &self.scale_weights),
                    _ => similarity(&u, &w),
                })
            }
        }
    }

    /// The demonstrated start velocity carried to a new `start` and `goal` (default: the
    /// demonstrated ones): `D v0` for the 2002 form (`D = diag((g' - y0') / (g - y0))`, 1 in
    /// degenerate dimensions), `s R v0` for the invariant form, `A v0` for the hybrid, `v0` itself for `2013` and `plain`
    /// (which move with a translation of start and goal but have no other exact image).
    pub fn transformed_start_velocity(
        &self,
        start: Option<&[f64]>,
        goal: Option<&[f64]>,
    ) -> Result<Vec<f64>> {
        let st = self.resolve("start", &start.map(|v| v.to_vec()), &self.start)?;
        let go = self.resolve("goal", &goal.map(|v| v.to_vec()), &self.goal)?;
        Ok(self.frame_map(&st, &go).apply(&self.start_velocity))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::dmp::{DmpParams, FitData, RolloutSpec};

    #[test]
    fn hybrid_weights_are_the_smoothstep_of_the_amplitude_over_the_range() {
        let w = hybrid_weights(
            &[1.0, -0.25, 0.375, 0.5, 2.0, 1e-9, 0.0],
            &[1.0, 1.0, 1.0, 1.0, 3.0, 1e-9, 0.0],
            1e-6,
        );
        // rho = 1, 0.25, 0.375, 0.5, 0.67: 1, 0, 1/2, 1, 1; a span at or below min_span: 0.
        assert_eq!(w, vec![1.0, 0.0, 0.5, 1.0, 1.0, 0.0, 0.0]);
        let x: f64 = (0.3 - 0.25) / 0.25;
        let w = hybrid_weights(&[0.3], &[1.0], 0.0);
        assert!((w[0] - x * x * (3.0 - 2.0 * x)).abs() < 1e-15);
    }

    #[test]
    fn hybrid_map_takes_u_to_w_and_ends_in_the_2002_and_invariant_maps() {
        let (u, w) = ([0.4, 0.1, -0.3], [0.1, 0.5, -0.2]);
        let apply = |m: &[f64]| -> Vec<f64> {
            (0..3)
                .map(|i| (0..3).map(|j| m[i * 3 + j] * u[j]).sum())
                .collect()
        };
        for weights in [[0.0; 3], [1.0; 3], [0.3, 1.0, 0.0]] {
            let m = hybrid(&u, &w, &weights);
            for (a, b) in apply(&m).iter().zip(&w) {
                assert!((a - b).abs() < 1e-15, "{weights:?}");
            }
        }
        assert_eq!(hybrid(&u, &w, &[0.0; 3]), similarity(&u, &w));
        let diag = hybrid(&u, &w, &[1.0; 3]);
        for i in 0..3 {
            for j in 0..3 {
                let want = if i == j { w[i] / u[i] } else { 0.0 };
                assert!((diag[i * 3 + j] - want).abs() < 1e-15);
            }
        }
        // A row of weight 0.3: 0.7 times the similarity's row plus 0.3 D_0 on the diagonal.
        let (m, sim) = (hybrid(&u, &w, &[0.3, 1.0, 0.0]), similarity(&u, &w));
        for j in 0..3 {
            let want = 0.7 * sim[j] + if j == 0 { 0.3 * w[0] / u[0] } else { 0.0 };
            assert!((m[j] - want).abs() < 1e-15);
            assert_eq!(m[6 + j], sim[6 + j]);
        }
    }

    /// A hybrid rollout to a new start and goal, started from the carried start velocity, is the
    /// image `y0' + A (y - y0)` of the learnt one; a monotone coordinate scales as in the 2002
    /// form and a level one (start and goal equal) follows the similarity.
    #[test]
    fn hybrid_rollout_is_the_image_of_the_learnt_one() {
        let n = 200;
        let mut p = Vec::with_capacity(2 * n);
        for k in 0..n {
            let t = k as f64 / (n - 1) as f64;
            p.push(t * t * (3.0 - 2.0 * t)); // monotone: weight 1
            p.push(0.2 * (std::f64::consts::PI * t).sin()); // level: weight 0
        }
        let params = DmpParams::new(40)
            .unwrap()
            .with_formulation(Formulation::Hybrid);
        let m = Dmp::fit(
            &params,
            FitData::new(&p, n, 2, 1.0 / (n - 1) as f64),
            &crate::error::never,
        )
        .unwrap();
        assert_eq!(&m.scale_weights, &[1.0, 0.0]);
        let spec = |st: &[f64], go: &[f64]| RolloutSpec {
            start: Some(st.to_vec()),
            goal: Some(go.to_vec()),
            learnt_start_velocity: true,
            ..Default::default()
        };
        let y = m
            .rollout(&spec(&p[..2], &p[2 * n - 2..]), &crate::error::never)
            .unwrap()
            .y;
        let (st, go) = ([0.1, -0.3], [1.4, 0.2]);
        let a = hybrid(&[1.0, p[2 * n - 1] - p[1]], &[1.3, 0.5], &m.scale_weights);
        assert_eq!(a[1], 0.0); // the monotone coordinate's row is the 2002 scaling alone
        assert!((a[0] - 1.3).abs() < 1e-12);
        let y2 = m.rollout(&spec(&st, &go), &crate::error::never).unwrap().y;
        for k in 0..n {
            let u = [y[2 * k] - p[0], y[2 * k + 1] - p[1]];
            for d in 0..2 {
                let want = st[d] + a[2 * d] * u[0] + a[2 * d + 1] * u[1];
                assert!((y2[2 * k + d] - want).abs() < 1e-10, "{k} {d}");
            }
        }
        // The file form keeps the weights; other forms write none.
        let back = Dmp::from_json(&m.to_json().unwrap()).unwrap();
        assert_eq!(back, m);
        let plain = Dmp::fit(
            &DmpParams::new(40).unwrap(),
            FitData::new(&p, n, 2, 0.005),
            &crate::error::never,
        )
        .unwrap();
        assert!(!plain.to_json().unwrap().contains("scale_weights"));
        let bad = m
            .to_json()
            .unwrap()
            .replace("\"scale_weights\":[1.0,0.0]", "\"scale_weights\":[1.5,0.0]");
        assert!(Dmp::from_json(&bad).is_err());
    }
}
