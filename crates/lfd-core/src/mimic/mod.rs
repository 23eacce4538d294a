//! The mimic tier (paper Sec. III): a Gaussian mixture over the `(t, x)` points of all
//! demonstrations and Gaussian mixture regression on `t` for the noise-free nominal path.
//!
//! * [`kmeans`]: weighted k-means (k-means++ seeding, Lloyd iterations), the mixture's
//!   initialisation.
//! * [`gmm`]: the mixture's settings ([`gmm::GmmParams`]), the model ([`gmm::GaussianMixture`]),
//!   its kernels and the EM fit.
//! * [`gmr`]: conditioning a mixture on some of its dimensions ([`gmr::Gmr`],
//!   [`gmr::Conditional`]).
//! * [`nominal`]: the nominal path of a set of demos (resampling, exclusion near obstacles, fit,
//!   GMR).
//! * [`select`]: the number of components of the nominal path by BIC.
//! * [`pose`]: a Riemannian mixture over `(t, x, q)` (orientations on `S^3`) and its regression,
//!   the nominal pose path.
//! * `input`: the checks of the points and weights that k-means and the mixture share.

pub(crate) mod condition;
pub mod gmm;
pub mod gmr;
mod input;
pub mod kmeans;
pub mod nominal;
pub mod pose;
pub mod select;
