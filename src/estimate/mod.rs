//! Load estimation from an observed shape (paper §II): the fit problem, its solver, and the
//! sliding-Dirac estimator with the sequential procedure, and the Fourier-series estimator. Never reads a scenario's pegs or
//! true loads.
/// Singular values, condition number, covariance and uncertainties of a fit.
pub mod conditioning;
/// Sliding point forces and the sequential procedure.
pub mod dirac;
/// Truncated Fourier series.
pub mod fourier;
pub mod layout;
pub mod observed;
pub mod problem;
/// Noise, the force-count test and the adequacy test.
pub mod selection;
pub mod solver;
