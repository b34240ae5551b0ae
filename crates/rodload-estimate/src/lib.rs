//! Load estimation from an observed shape (paper §II): the fit problem, its solver, and the
//! sliding-Dirac estimator with the sequential procedure, and the Fourier-series estimator. Never reads a scenario's pegs or
//! true loads.
#![warn(missing_docs)]
#![deny(clippy::float_cmp)]

// The single crate's paths `crate::rod::…`, `crate::math::…`, `crate::estimate::…`, kept.
use crate as estimate;
use rodload_rod::{math, rod};

pub mod error;
pub mod limits;
/// Fourier order of the main job (the paper's choice).
pub const FOURIER_ORDER: usize = 21;

/// The automatic choices by BIC: the Fourier order and penalty, and the load model.
pub mod auto;
/// Singular values, condition number, covariance and uncertainties of a fit.
pub mod conditioning;
/// Sliding point forces and the sequential procedure.
pub mod dirac;
/// Truncated Fourier series.
pub mod fourier;
pub mod layout;
pub mod observed;
/// One estimate from a fit problem: the pipeline `estimate`, `run` and `sweep` share.
pub mod pipeline;
pub mod problem;
/// Noise, the force-count test and the adequacy test.
pub mod selection;
pub mod solver;
