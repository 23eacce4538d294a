//! `limits`: speed and acceleration limits in the user's units (length / s, length / s^2), for a
//! timed reproduction and for the online planner's commands.
//!
//! The MPC's command box bounds the offset change *per sample*; how fast that is depends on the
//! duration and the control period. [`Limits`] states what the robot can do per second:
//! `|xd| <= v_max`, `|xdd| <= a_max` (Euclidean norms over the `p` coordinates).
//!
//! ## Peaks of a path
//! A path `x_j` of `T` equally spaced samples run in `D` seconds has the velocities and
//! accelerations of [`crate::trajectory::timed`] (second-order finite differences); its peaks
//!
//! ```text
//! v_path(D) = max_j |xd_j|,   a_path(D) = max_j |xdd_j|,   v_path(D) = v_path(1) / D,   a_path(D) = a_path(1) / D^2
//! ```
//!
//! (the stencils are linear in `1/dt` and `1/dt^2`, so the scaling is exact). A path of two
//! samples has `v = |x_1 - x_0| / D`, `a = 0`.
//!
//! ## Defaults from the demos ([`demo_peaks`], [`DEFAULT_MARGIN`])
//! A task model learns over a unit duration (`t` in `[0, 1]`), so the demos' peaks are stored per
//! unit duration, `v_1 = max_d v_path,d(1)`, `a_1 = max_d a_path,d(1)` (each demo's own samples,
//! taken as equally spaced over the unit duration), and the default limits of a motion run in `D`
//! seconds are
//!
//! ```text
//! v_max(D) = m v_1 / D,   a_max(D) = m a_1 / D^2,   m = DEFAULT_MARGIN = 1.5
//! ```
//!
//! i.e. the demonstrator's own largest speed and acceleration, had the demos taken `D` seconds,
//! with a 50 % margin: reproductions to new starts and goals and detours around new obstacles may
//! be somewhat faster than any demo, but not the several-fold jumps of an MPC that switches sides
//! of an obstacle within one tick.
//!
//! ## A timed path within the limits ([`limited_duration`])
//! The geometry stays; a uniform time scaling `t -> t D' / D` changes the peaks to
//! `v_path(D) D / D'` and `a_path(D) (D / D')^2`, so the smallest duration meeting both is
//!
//! ```text
//! D' = max(D, D v_path(D) / v_max, D sqrt(a_path(D) / a_max))
//! ```
//!
//! ## The online command's rate limiter ([`RateLimiter`])
//! At control period `dt`, with `S = v_max dt` (the longest step per tick) and `h = a_max dt^2`
//! (the largest change of step between ticks), the limiter turns the MPC's commands `r_t` into
//! commands `y_t` with `|y_{t+1} - y_t| <= S` and `|(y_{t+1} - y_t) - (y_t - y_{t-1})| <= h`,
//! starting at `y_0 = r_0`. With `w = y_t - y_{t-1}`, the reference's step `f = r_{t+1} - r_t`
//! and the lag `g = r_t - y_t`:
//!
//! ```text
//! c  = g min(1, sigma(|g|) / |g|),    sigma(e) = h (sqrt(1 + 8 e / h) - 1) / 2
//! s* = f + c                                              (catch up in one tick if allowed)
//! s1 = w + (s* - w) min(1, h / |s* - w|)                  (acceleration)
//! s  = w + lambda (s1 - w),  the largest lambda in [0, 1] with |s| <= S   (speed)
//! y_{t+1} = y_t + s          (= r_{t+1} exactly when no limit acted: then it follows the MPC)
//! ```
//!
//! At the first tick `w` is the reference's own first step `f` (scaled to `|w| <= S`): the actor
//! starts with the path's start velocity, as the timed trajectory of the same path does (a DMP
//! carries the demos' start velocity; a path that starts at rest starts at rest).
//! `sigma(e)` is the step from which braking by `h` per tick stops within `e` (`n h` with
//! `n (n + 1) / 2 h = e`): following it, the step decreases by exactly `h` per tick, so when the
//! reference stops (the path's end) the command brakes onto it instead of overshooting it and
//! oscillating (an overshoot of at most `h / 8` for one tick when `n` is not an integer). Both
//! limits are convex balls containing `w`, so `s` meets both. The limiter has settled when
//! `y = r` and `|w| <= h`: holding the reference from there is a step change within the limit
//! (the actor stops at the next tick).

// Index loops over the `p` used entries of fixed-size arrays mirror the formulas above.
#![allow(clippy::needless_range_loop)]
use crate::error::{check_positive, LfdError, Result};
use crate::trajectory::timed;
use nalgebra::DMatrix;

/// The default margin `m` over the demos' peaks (see the module doc).
pub const DEFAULT_MARGIN: f64 = 1.5;

/// Speed and acceleration limits: `|xd| <= max_speed`, `|xdd| <= max_accel`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    max_speed: f64,
    max_accel: f64,
}

impl Limits {
    /// Limits of `max_speed` (length / s) and `max_accel` (length / s^2), both finite and `> 0`.
    ///
    /// # Errors
    /// [`LfdError::InvalidParameter`] naming `max_speed` or `max_accel`.
    pub fn new(max_speed: f64, max_accel: f64) -> Result<Self> {
        Ok(Limits {
            max_speed: check_positive("max_speed", max_speed)?,
            max_accel: check_positive("max_accel", max_accel)?,
        })
    }

    /// The largest speed.
    pub fn max_speed(&self) -> f64 {
        self.max_speed
    }

    /// The largest acceleration.
    pub fn max_accel(&self) -> f64 {
        self.max_accel
    }

    /// Limits given per unit duration, for a motion run in `duration` seconds:
    /// `(max_speed / D, max_accel / D^2)`.
    ///
    /// # Errors
    /// `InvalidParameter` naming `duration` (not finite and `> 0`), or the limits when the
    /// scaling overflows or underflows.
    pub fn at_duration(&self, duration: f64) -> Result<Self> {
        let d = check_positive("duration", duration)?;
        Limits::new(self.max_speed / d, self.max_accel / (d * d))
    }
}

/// The peaks `(v_path(D), a_path(D))` of a path of `T >= 2` equally spaced samples run in
/// `duration` seconds (see the module doc).
///
/// # Errors
/// As [`timed`]; a shape error for fewer than 2 samples; `NonFinite` for NaN in `x`.
pub fn peaks(x: &DMatrix<f64>, duration: f64) -> Result<(f64, f64)> {
    let d = check_positive("duration", duration)?;
    crate::error::check_finite("x", x.iter())?;
    let norm_max = |m: &DMatrix<f64>| {
        m.row_iter()
            .map(|r| r.iter().map(|v| v * v).sum::<f64>().sqrt())
            .fold(0.0, f64::max)
    };
    match x.nrows() {
        0 | 1 => Err(LfdError::shape(
            "x",
            "a (T >= 2, p) path",
            format!("({}, {})", x.nrows(), x.ncols()),
        )),
        2 => {
            let step = (x.row(1) - x.row(0)).norm();
            Ok((step / d, 0.0))
        }
        _ => {
            let tr = timed(x, d)?;
            Ok((norm_max(&tr.xd), norm_max(&tr.xdd)))
        }
    }
}

/// The demos' peaks per unit duration, `(v_1, a_1)`: the largest of [`peaks`]`(x_d, 1)` over the
/// demos (each one's samples equally spaced over the unit duration).
///
/// # Errors
/// `InvalidParameter` naming `demos` when there is none, or when every demo stands still (no
/// positive speed or acceleration to derive a limit from); as [`peaks`] for a demo.
pub fn demo_peaks(demos: &[DMatrix<f64>]) -> Result<(f64, f64)> {
    if demos.is_empty() {
        return Err(LfdError::invalid("demos", "no demo to take the peaks of"));
    }
    let (mut v, mut a) = (0.0f64, 0.0f64);
    for x in demos {
        let (vd, ad) = peaks(x, 1.0)?;
        v = v.max(vd);
        a = a.max(ad);
    }
    if !(v > 0.0 && a > 0.0 && v.is_finite() && a.is_finite()) {
        return Err(LfdError::invalid(
            "demos",
            format!("their peak speed ({v}) and acceleration ({a}) per unit duration must be > 0"),
        ));
    }
    Ok((v, a))
}

/// The smallest duration `D' >= duration` at which `x` (`T >= 2` samples) meets `limits`, by a
/// uniform time scaling (see the module doc).
///
/// # Errors
/// As [`peaks`].
pub fn limited_duration(x: &DMatrix<f64>, duration: f64, limits: &Limits) -> Result<f64> {
    let (v, a) = peaks(x, duration)?;
    let by_speed = duration * v / limits.max_speed;
    let by_accel = duration * (a / limits.max_accel).sqrt();
    Ok(duration.max(by_speed).max(by_accel))
}

/// A rate limiter on the online planner's commands (see the module doc): the commanded step
/// per tick stays within `v_max dt`, its change within `a_max dt^2`.
#[derive(Debug, Clone, PartialEq)]
pub struct RateLimiter {
    step_max: f64,
    change_max: f64,
    p: usize,
    /// The limited command `y_t`.
    y: [f64; 3],
    /// The last step `w = y_t - y_{t-1}`.
    w: [f64; 3],
    /// The last reference `r_t`.
    r: [f64; 3],
    /// No tick since the start: `w` is then the reference's first step.
    fresh: bool,
}

fn norm(v: &[f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

impl RateLimiter {
    /// A limiter for `p` (1 to 3) coordinates at control period `dt`, at `start`.
    ///
    /// # Errors
    /// `InvalidParameter` naming `dt` (not finite and `> 0`) or `limits` (`v_max dt` or
    /// `a_max dt^2` not a positive finite number), `p` outside 1 to 3.
    pub fn new(limits: &Limits, dt: f64, p: usize, start: [f64; 3]) -> Result<Self> {
        let dt = check_positive("dt", dt)?;
        if !(1..=3).contains(&p) {
            return Err(LfdError::invalid("p", format!("must be 1 to 3, got {p}")));
        }
        let step_max = limits.max_speed * dt;
        let change_max = limits.max_accel * dt * dt;
        if !(step_max > 0.0 && step_max.is_finite() && change_max > 0.0 && change_max.is_finite()) {
            return Err(LfdError::invalid(
                "limits",
                format!(
                    "v_max dt = {step_max} and a_max dt^2 = {change_max} must be finite and > 0"
                ),
            ));
        }
        let mut out = RateLimiter {
            step_max,
            change_max,
            p,
            y: [0.0; 3],
            w: [0.0; 3],
            r: [0.0; 3],
            fresh: true,
        };
        out.reset(start);
        Ok(out)
    }

    /// Back to `start` (the reference there too), before the first tick.
    pub fn reset(&mut self, start: [f64; 3]) {
        let mut s = [0.0; 3];
        s[..self.p].copy_from_slice(&start[..self.p]);
        self.y = s;
        self.r = s;
        self.w = [0.0; 3];
        self.fresh = true;
    }

    /// The limited command `y_t`.
    pub fn position(&self) -> [f64; 3] {
        self.y
    }

    /// The longest step per tick, `v_max dt`.
    pub fn step_max(&self) -> f64 {
        self.step_max
    }

    /// The largest change of step per tick, `a_max dt^2`.
    pub fn change_max(&self) -> f64 {
        self.change_max
    }

    /// Whether the command is on the reference and can stop there at the next tick (its last
    /// step within `a_max dt^2`: holding the reference is then a step change within the limit).
    pub fn settled(&self) -> bool {
        self.y == self.r && norm(&self.w) <= self.change_max
    }

    /// One tick: the limited command towards the reference `r_next` (`r_{t+1}`).
    pub fn follow(&mut self, r_next: &[f64; 3]) -> [f64; 3] {
        let (p, h, smax) = (self.p, self.change_max, self.step_max);
        let mut f = [0.0; 3];
        let mut g = [0.0; 3];
        for i in 0..p {
            f[i] = r_next[i] - self.r[i];
            g[i] = self.r[i] - self.y[i];
        }
        if self.fresh {
            self.fresh = false;
            let k = (smax / norm(&f)).min(1.0);
            for i in 0..p {
                self.w[i] = f[i] * k;
            }
        }
        let mut exact = true;
        let gn = norm(&g);
        let sigma = 0.5 * h * ((1.0 + 8.0 * gn / h).sqrt() - 1.0);
        let cs = if gn > sigma {
            exact = false;
            sigma / gn
        } else {
            1.0
        };
        let mut s = [0.0; 3];
        for i in 0..p {
            s[i] = f[i] + cs * g[i];
        }
        // acceleration: s within h of w
        let mut dw = [0.0; 3];
        for i in 0..p {
            dw[i] = s[i] - self.w[i];
        }
        let dn = norm(&dw);
        if dn > h {
            exact = false;
            let k = h / dn;
            for i in 0..p {
                dw[i] *= k;
                s[i] = self.w[i] + dw[i];
            }
        }
        // speed: the farthest point of the segment w -> s within smax of 0
        if norm(&s) > smax {
            exact = false;
            let a: f64 = dw.iter().map(|v| v * v).sum();
            let b: f64 = 2.0 * (0..3).map(|i| self.w[i] * dw[i]).sum::<f64>();
            let c: f64 = self.w.iter().map(|v| v * v).sum::<f64>() - smax * smax;
            let disc = (b * b - 4.0 * a * c).max(0.0);
            let lambda = if a > 0.0 {
                ((-b + disc.sqrt()) / (2.0 * a)).clamp(0.0, 1.0)
            } else {
                0.0
            };
            for i in 0..p {
                s[i] = self.w[i] + lambda * dw[i];
            }
            let sn = norm(&s);
            if sn > smax {
                // rounding only (|w| <= smax up to rounding)
                let k = smax / sn;
                s.iter_mut().for_each(|v| *v *= k);
            }
        }
        let mut y = [0.0; 3];
        for i in 0..p {
            y[i] = if exact { r_next[i] } else { self.y[i] + s[i] };
            self.w[i] = y[i] - self.y[i];
        }
        self.y = y;
        self.r[..p].copy_from_slice(&r_next[..p]);
        y
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::numeric::rng::SplitMix64;

    #[test]
    fn limits_are_checked_and_scale_with_the_duration() {
        assert!(Limits::new(0.0, 1.0).is_err());
        assert!(Limits::new(1.0, -1.0).is_err());
        assert!(Limits::new(f64::NAN, 1.0).is_err());
        assert!(Limits::new(1.0, f64::INFINITY).is_err());
        let l = Limits::new(0.4, 2.0).unwrap().at_duration(2.0).unwrap();
        assert_eq!((l.max_speed(), l.max_accel()), (0.2, 0.5));
        assert!(Limits::new(1.0, 1.0).unwrap().at_duration(0.0).is_err());
    }

    #[test]
    fn the_stretched_duration_meets_both_limits() {
        let n = 101;
        let x = DMatrix::from_fn(n, 2, |j, k| {
            let s = j as f64 / (n - 1) as f64;
            if k == 0 {
                0.2 * s
            } else {
                0.03 * (std::f64::consts::PI * s).sin()
            }
        });
        let (v, a) = peaks(&x, 1.0).unwrap();
        let (v2, a2) = peaks(&x, 2.0).unwrap();
        assert!((v2 - v / 2.0).abs() < 1e-15 && (a2 - a / 4.0).abs() < 1e-14);
        for lim in [
            Limits::new(v / 3.0, 1e9).unwrap(),
            Limits::new(1e9, a / 10.0).unwrap(),
            Limits::new(v * 2.0, a * 2.0).unwrap(),
        ] {
            let d = limited_duration(&x, 1.0, &lim).unwrap();
            let (vd, ad) = peaks(&x, d).unwrap();
            assert!(d >= 1.0);
            assert!(vd <= lim.max_speed() * (1.0 + 1e-12) && ad <= lim.max_accel() * (1.0 + 1e-12));
        }
        assert!(demo_peaks(&[]).is_err());
        assert!(demo_peaks(&[DMatrix::zeros(5, 2)]).is_err());
    }

    #[test]
    fn the_limiter_stays_within_its_limits_and_settles_on_a_jumping_reference() {
        let mut rng = SplitMix64::new(3);
        for case in 0..200 {
            let lim = Limits::new(0.2 + rng.next_f64(), 1.0 + 5.0 * rng.next_f64()).unwrap();
            let dt = 0.001 + 0.02 * rng.next_f64();
            let mut rl = RateLimiter::new(&lim, dt, 2, [0.0; 3]).unwrap();
            let (smax, h) = (rl.step_max(), rl.change_max());
            let mut prev = [0.0; 3];
            let mut y0 = rl.position();
            let mut r = [0.0; 3];
            let n_moving = 20 + (rng.next_f64() * 50.0) as usize;
            let mut ticks = 0;
            while ticks < n_moving || !rl.settled() {
                if ticks < n_moving {
                    // a reference that moves and jumps (an MPC switching sides)
                    r[0] += 0.5 * smax * rng.next_f64();
                    if rng.next_f64() < 0.1 {
                        r[1] = 0.04 * (rng.next_f64() - 0.5);
                    }
                }
                let y = rl.follow(&r);
                let s = [y[0] - y0[0], y[1] - y0[1], 0.0];
                let ds = [s[0] - prev[0], s[1] - prev[1], 0.0];
                assert!(
                    norm(&s) <= smax * (1.0 + 1e-12),
                    "case {case} tick {ticks}: step"
                );
                assert!(
                    ticks == 0 || norm(&ds) <= h * (1.0 + 1e-9) + 1e-15,
                    "case {case} tick {ticks}: change"
                );
                prev = s;
                y0 = y;
                ticks += 1;
                assert!(ticks < 100_000, "case {case}: not settled");
            }
            assert_eq!(&rl.position()[..2], &r[..2]);
        }
    }

    #[test]
    fn a_reference_within_the_limits_is_followed_exactly() {
        let lim = Limits::new(1.0, 10.0).unwrap();
        let mut rl = RateLimiter::new(&lim, 0.01, 2, [0.0; 3]).unwrap();
        for j in 1..50 {
            let t = j as f64 * 0.01;
            let r = [0.5 * t * t, 0.1 * t * t, 0.0];
            assert_eq!(rl.follow(&r), r);
        }
    }
}
