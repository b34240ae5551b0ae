//! The estimator's error, [`EstimateError`], and the rod model's errors it wraps (re-exported so
//! that `crate::error::SolveError` reads as it did in the single crate).

pub use rodload_rod::error::{RodError, SolveError};

/// Failure of a load estimate.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum EstimateError {
    /// The observed points are unusable.
    #[error("{origin}: {reason}")]
    BadPoints {
        /// Where they came from.
        origin: String,
        /// What is wrong.
        reason: String,
    },
    /// An estimator setting is invalid.
    #[error("invalid `{name}` = {value}: {reason}")]
    BadOption {
        /// Option name.
        name: &'static str,
        /// Value as given.
        value: String,
        /// What is wrong.
        reason: String,
    },
    /// The forward model failed at the initial guess.
    #[error(transparent)]
    Solve(#[from] SolveError),
}
