//! Load estimation from an observed shape (paper §II): the fit problem, its solver, and the
//! sliding-Dirac estimator with the sequential procedure, and the Fourier-series estimator. Never reads a scenario's pegs or
//! true loads.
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
