//! The argmin side of one L-BFGS run of the IOC: the objective `scale F(theta)` it minimises
//! ([`LossFn`]: a one-point cache, as argmin asks for the cost and the gradient at the same
//! point, and the current start's best point kept, so that a failed line search can restart
//! from it) and the observer that records every iteration and asks the progress callback
//! whether to go on ([`Observer`]); [`FitState`] is what the two share over one fit.

use super::driver::{Progress, LOG_LIMIT};
use super::loss::{evaluate_data, Data, Prior};
use super::params::IocParams;
use super::report::Iteration;
use crate::error::LfdError;
use nalgebra::DVector;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;
/// Why the loss wrapper or the observer stopped argmin.
#[derive(Debug, Clone)]
pub(super) enum StopReason {
    Callback,
    Error(LfdError),
}

/// The last evaluation: theta's bits, loss, gradient.
pub(super) type Cache = Option<(Vec<u64>, f64, Vec<f64>)>;

/// State shared by the loss wrapper and the observer of one fit.
pub(super) struct FitState {
    pub(super) n_forward: AtomicUsize,
    /// Best evaluated point of the current start: (objective, theta).
    pub(super) best: Mutex<(f64, Vec<f64>)>,
    /// Last evaluation: theta bits, objective, gradient.
    pub(super) cache: Mutex<Cache>,
    pub(super) records: Mutex<Vec<Iteration>>,
    pub(super) callback: Mutex<Option<Progress>>,
    pub(super) stop: Mutex<Option<StopReason>>,
    /// Index of the current start.
    pub(super) start: AtomicUsize,
    /// Iterations of the current start before its latest restart.
    pub(super) iter_offset: AtomicUsize,
    pub(super) t0: Instant,
}

impl FitState {
    pub(super) fn new(init: &[f64], progress: Option<Progress>) -> Self {
        FitState {
            n_forward: AtomicUsize::new(0),
            best: Mutex::new((f64::INFINITY, init.to_vec())),
            cache: Mutex::new(None),
            records: Mutex::new(Vec::new()),
            callback: Mutex::new(progress),
            stop: Mutex::new(None),
            start: AtomicUsize::new(0),
            iter_offset: AtomicUsize::new(0),
            t0: Instant::now(),
        }
    }

    pub(super) fn begin_start(&self, s: usize, theta0: &[f64]) {
        self.start.store(s, Ordering::SeqCst);
        if let Ok(mut b) = self.best.lock() {
            *b = (f64::INFINITY, theta0.to_vec());
        }
        self.iter_offset.store(0, Ordering::SeqCst);
    }

    pub(super) fn best_loss(&self) -> f64 {
        self.best.lock().map(|b| b.0).unwrap_or(f64::INFINITY)
    }

    /// The best point of the current start, or `(inf, fallback)`.
    pub(super) fn best_or(&self, fallback: &[f64]) -> (f64, Vec<f64>) {
        self.best
            .lock()
            .map(|b| b.clone())
            .unwrap_or((f64::INFINITY, fallback.to_vec()))
    }

    pub(super) fn set_stop(&self, why: StopReason) {
        if let Ok(mut s) = self.stop.lock() {
            *s = Some(why);
        }
    }

    pub(super) fn take_stop(&self) -> Option<StopReason> {
        self.stop.lock().ok().and_then(|mut s| s.take())
    }

    /// The error a failed evaluation left (or a generic one).
    pub(super) fn take_error(&self) -> LfdError {
        match self.take_stop() {
            Some(StopReason::Error(e)) => e,
            _ => LfdError::Convergence {
                context: "IOC".into(),
                iterations: 0,
                reason: "the loss could not be evaluated at the start".into(),
            },
        }
    }
}

/// The objective `scale F(theta)` for argmin, with a one-point cache (argmin asks for the cost
/// and the gradient at the same point) and the current start's best point kept.
pub(super) struct LossFn<'a> {
    pub(super) data: &'a Data<'a>,
    pub(super) params: &'a IocParams,
    pub(super) prior: &'a Prior,
    pub(super) pool: Option<&'a rayon::ThreadPool>,
    pub(super) state: Arc<FitState>,
    pub(super) scale: f64,
}

impl LossFn<'_> {
    /// The unscaled `F(theta)` and its gradient.
    pub(super) fn eval(
        &self,
        theta: &DVector<f64>,
    ) -> std::result::Result<(f64, Vec<f64>), argmin::core::Error> {
        let key: Vec<u64> = theta.iter().map(|v| v.to_bits()).collect();
        if let Ok(cache) = self.state.cache.lock() {
            if let Some((k, l, g)) = cache.as_ref() {
                if *k == key {
                    return Ok((*l, g.clone()));
                }
            }
        }
        let result = if theta.iter().all(|v| v.abs() <= LOG_LIMIT) {
            evaluate_data(self.data, theta.as_slice(), self.params, self.pool)
        } else {
            Err(LfdError::Convergence {
                context: "IOC".into(),
                iterations: 0,
                reason: format!("a log-parameter of the trial point is beyond +-{LOG_LIMIT}"),
            })
        };
        let (mut ev, nf) = match result {
            Ok(v) => v,
            Err(e) => {
                let msg = e.to_string();
                self.state.set_stop(StopReason::Error(e));
                return Err(argmin::core::Error::msg(msg));
            }
        };
        self.state.n_forward.fetch_add(nf, Ordering::SeqCst);
        if self.prior.lambda > 0.0 {
            ev.loss += self.prior.value(theta.as_slice());
            self.prior.add_gradient(theta.iter(), &mut ev.gradient);
        }
        if let Ok(mut best) = self.state.best.lock() {
            if ev.loss < best.0 {
                *best = (ev.loss, theta.as_slice().to_vec());
            }
        }
        if let Ok(mut cache) = self.state.cache.lock() {
            *cache = Some((key, ev.loss, ev.gradient.clone()));
        }
        Ok((ev.loss, ev.gradient))
    }
}

impl argmin::core::CostFunction for LossFn<'_> {
    type Param = DVector<f64>;
    type Output = f64;
    fn cost(&self, theta: &DVector<f64>) -> std::result::Result<f64, argmin::core::Error> {
        Ok(self.eval(theta)?.0 * self.scale)
    }
}

impl argmin::core::Gradient for LossFn<'_> {
    type Param = DVector<f64>;
    type Gradient = DVector<f64>;
    fn gradient(
        &self,
        theta: &DVector<f64>,
    ) -> std::result::Result<DVector<f64>, argmin::core::Error> {
        let g = self.eval(theta)?.1;
        Ok(DVector::from_iterator(
            g.len(),
            g.into_iter().map(|v| v * self.scale),
        ))
    }
}

pub(super) type State = argmin::core::IterState<DVector<f64>, DVector<f64>, (), (), (), f64>;

/// Records every iteration and asks the progress callback whether to go on.
pub(super) struct Observer {
    pub(super) state: Arc<FitState>,
    pub(super) scale: f64,
}

impl argmin::core::observers::Observe<State> for Observer {
    fn observe_iter(
        &mut self,
        st: &State,
        _kv: &argmin::core::KV,
    ) -> std::result::Result<(), argmin::core::Error> {
        use argmin::core::State as _;
        let theta = st
            .get_param()
            .map(|p| p.as_slice().to_vec())
            .unwrap_or_default();
        let grad_norm = st
            .get_gradient()
            .map(|g| g.norm() / self.scale)
            .unwrap_or(f64::NAN);
        let rec = Iteration {
            start: self.state.start.load(Ordering::SeqCst),
            iteration: self.state.iter_offset.load(Ordering::SeqCst) + st.get_iter() as usize + 1,
            loss: st.get_cost() / self.scale,
            grad_norm,
            n_forward: self.state.n_forward.load(Ordering::SeqCst),
            elapsed: self.state.t0.elapsed().as_secs_f64(),
            theta,
        };
        let verdict = match self.state.callback.lock() {
            Ok(mut cb) => match cb.as_mut() {
                Some(f) => f(&rec),
                None => Ok(false),
            },
            Err(_) => Ok(false),
        };
        if let Ok(mut r) = self.state.records.lock() {
            r.push(rec);
        }
        let stop = match verdict {
            Ok(false) => return Ok(()),
            Ok(true) => StopReason::Callback,
            Err(e) => StopReason::Error(e),
        };
        self.state.set_stop(stop);
        Err(argmin::core::Error::msg("stopped"))
    }
}
