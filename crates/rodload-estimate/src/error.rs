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
    /// A model with more unknowns than the points support.
    #[error("invalid `{name}` = {value}: {reason}: use {max} or fewer, or more points")]
    TooLarge {
        /// Parameter name.
        name: &'static str,
        /// Value as given.
        value: usize,
        /// The most the points support.
        max: usize,
        /// The unknowns against what the points support.
        reason: String,
    },
    /// Noise-free points of an unbent rod: there is no transverse load to estimate, and the
    /// F-test cannot tell a force from nothing.
    #[error(
        "{origin}: the points lie on a straight line (largest deviation {deviation_m:.1e} m): the rod is unbent and \
         the data noise-free, so there is no transverse load to estimate (the loads are zero); with synthetic \
         noise-free data choose the count by a tolerance, e.g. 1e-6 m (Dirac)"
    )]
    NoiseFreeStraight {
        /// Where the points came from.
        origin: String,
        /// Their largest deviation from the chord \[m\].
        deviation_m: f64,
    },
    /// No start of `forces` point forces was tried: the search found no place for one more
    /// (few, noisy points). The sequential procedure then keeps the count below.
    #[error("invalid `terms` = {forces}: no start to fit from")]
    NoStart {
        /// The number of point forces asked for.
        forces: usize,
    },
    /// The forward model failed at the initial guess.
    #[error(transparent)]
    Solve(#[from] SolveError),
}
