//! `emulate`: the third tier, the paper's sections III-A and IV (forward half).
//!
//! - [`reward`]: the learnt reward of eq. (5),
//!   `R(x) = -(x - xN)^T Q (x - xN) - sum_j exp(-(x - O_j)^T Rinv_{c(j)} (x - O_j))`, its
//!   log-parameters `theta`, and its normal-coordinate form (the one implementation of its value
//!   and derivatives, used by the public evaluations and by the planner).
//! - [`frame`]: the normal bases `N_t` along the nominal path (`x_t = xN_t + N_t d_t`).
//! - [`mpc`]: the receding-horizon planner of eq. (7), maximising `sum_k R(x_{t+k})` over the
//!   next commands at each step, and the path's derivative in `theta` that inverse optimal
//!   control differentiates through.
//! - [`ioc`]: inverse optimal control: the reward's `theta` fitted so that the MPC reproduces
//!   the demonstrations (loss, gradient by implicit differentiation, driver, report).
//! - [`online`]: the planner stepped one control tick at a time around obstacles that move
//!   (constant-velocity prediction, phase stopping, no allocation per tick).

pub mod frame;
pub mod ioc;
pub mod mpc;
pub mod online;
pub mod reward;
