//! The transformation system's return from an offset start.
//!
//! A rollout whose forcing term is anchored at the start `y0` (the 2002 form's `g - y0`, the
//! 2013 form's `(g - y0) s`, the invariant form's frame) but whose state starts at
//! `y(0) = y0 + delta`, with the velocity of the rollout from `y0`, differs from that rollout by
//! `e(t) delta`: the transformation system is linear, so the difference solves its homogeneous
//! part
//!
//! ```text
//! tau^2 e'' + alpha_z tau e' + alpha_z beta_z e = 0,     e(0) = 1,  e'(0) = 0
//! ```
//!
//! with the characteristic roots `r = (-alpha_z +- sqrt(alpha_z^2 - 4 alpha_z beta_z)) / (2 tau)`:
//!
//! ```text
//! critically damped (beta_z = alpha_z / 4, the default):  e(t) = (1 + l t) exp(-l t),  l = alpha_z / (2 tau)
//! over-damped (two real roots r1 != r2):                  e(t) = (r2 exp(r1 t) - r1 exp(r2 t)) / (r2 - r1)
//! under-damped (roots -l +- i w):                          e(t) = exp(-l t) (cos(w t) + (l / w) sin(w t))
//! ```
//!
//! This is how a DMP treats a perturbed start (Ijspeert et al. 2013, section 2.1.2: the spring-
//! damper pulls the state back to the learnt movement): with the default gains the offset is
//! halved by `t = 0.135 tau` and below 1% by `t = 0.54 tau`. [`offset_response`] returns `e`
//! rescaled to end exactly at zero at `t = tau`, `(e(t) - e(tau)) / (1 - e(tau))`, so that a
//! rollout with the offset still ends at its goal (`e(tau) = 5.0e-5` with the default gains).

use super::DmpParams;

/// `e(t)` of the module docs (before the end correction), for the gains of `params`.
fn homogeneous(params: &DmpParams, t: f64, tau: f64) -> f64 {
    let (a, b) = (params.alpha_z(), params.beta_z());
    let l = a / (2.0 * tau);
    let disc = a * a - 4.0 * a * b; // times 1 / (4 tau^2): the roots' spread squared
    let scale = a * a;
    if disc.abs() <= 1e-12 * scale {
        (1.0 + l * t) * (-l * t).exp()
    } else if disc > 0.0 {
        let d = disc.sqrt() / (2.0 * tau);
        let (r1, r2) = (-l + d, -l - d);
        (r2 * (r1 * t).exp() - r1 * (r2 * t).exp()) / (r2 - r1)
    } else {
        let w = (-disc).sqrt() / (2.0 * tau);
        (-l * t).exp() * ((w * t).cos() + l / w * (w * t).sin())
    }
}

/// The weight `(e(t) - e(tau)) / (1 - e(tau))` of a start offset at time `t` of a rollout of
/// duration `tau` (module docs): 1 at `t = 0` with zero slope, 0 at `t = tau`.
pub(crate) fn offset_response(params: &DmpParams, t: f64, tau: f64) -> f64 {
    let end = homogeneous(params, tau, tau);
    if (1.0 - end).abs() < 1e-12 {
        // no damping to speak of: the offset falls linearly to zero instead
        return 1.0 - t / tau;
    }
    (homogeneous(params, t, tau) - end) / (1.0 - end)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Central second differences of `e` satisfy the homogeneous equation (1e-6 relative), for
    /// critically, over- and under-damped gains; `e(0) = 1`, `e'(0) = 0`.
    #[test]
    fn solves_the_homogeneous_system() {
        for (a, b) in [(25.0, 6.25), (25.0, 2.0), (25.0, 20.0), (10.0, 2.5)] {
            let p = DmpParams::default().with_gains(a, Some(b), None).unwrap();
            let tau = 0.8;
            let h = 1e-4;
            assert!((homogeneous(&p, 0.0, tau) - 1.0).abs() < 1e-15);
            let h0 = 1e-6;
            let slope0 = (homogeneous(&p, h0, tau) - homogeneous(&p, -h0, tau)) / (2.0 * h0);
            assert!(slope0.abs() < 1e-6, "{a} {b}: e'(0) = {slope0}");
            for k in 1..20 {
                let t = 0.05 * k as f64 * tau;
                let e = homogeneous(&p, t, tau);
                let ed = (homogeneous(&p, t + h, tau) - homogeneous(&p, t - h, tau)) / (2.0 * h);
                let edd =
                    (homogeneous(&p, t + h, tau) - 2.0 * e + homogeneous(&p, t - h, tau)) / (h * h);
                let r = tau * tau * edd + a * tau * ed + a * b * e;
                let size = (a * b * e.abs()).max(tau * tau * edd.abs()).max(1.0);
                assert!(r.abs() < 1e-5 * size, "{a} {b} t={t}: residual {r}");
            }
            assert!(offset_response(&p, tau, tau).abs() < 1e-15);
            assert!((offset_response(&p, 0.0, tau) - 1.0).abs() < 1e-15);
        }
    }

    /// The default gains: `(1 + 12.5 t) exp(-12.5 t)` over a unit duration.
    #[test]
    fn default_gains_closed_form() {
        let p = DmpParams::default();
        for t in [0.0f64, 0.1, 0.135, 0.3, 0.54] {
            let e = (1.0 + 12.5 * t) * (-12.5 * t).exp();
            assert!((homogeneous(&p, t, 1.0) - e).abs() < 1e-15);
        }
        assert!((homogeneous(&p, 0.135, 1.0) - 0.5).abs() < 0.005);
        assert!(homogeneous(&p, 0.54, 1.0) < 0.01);
    }
}
