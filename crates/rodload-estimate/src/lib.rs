#![doc = include_str!("../README.md")]
//!
//! # Modules
//!
//! The front door is [`Estimator`] ([`estimator`]). Beneath it, in the order data flow:
//! [`observed`] (the points, checked, outliers dropped), [`problem`] (the fit problem of
//! eq. 1), [`solver`] (Levenberg–Marquardt), [`dirac`] and [`fourier`] (the two load models),
//! [`selection`] (noise, the count test, adequacy), [`conditioning`] (σ of the loads),
//! [`auto`] (choices by BIC), [`loads`] (what is reported), [`pipeline`] (one estimate),
//! [`tracker`] (a sequence of frames, each started from the last).
//! The estimator never sees a scenario's pegs or true loads.
#![warn(missing_docs)]
#![deny(clippy::float_cmp)]

// The single crate's paths `crate::rod::…`, `crate::math::…`, `crate::estimate::…`, kept.
use crate as estimate;
use rodload_rod::math;
/// The rod model ([`rodload_rod::rod`]): the rod, its loads, the forward solve.
pub use rodload_rod::rod;

pub mod error;
pub mod estimator;
pub mod limits;
pub mod loads;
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
/// Pruning of a sparse Fourier fit's insignificant lobes.
pub mod prune;
/// Noise, the force-count test and the adequacy test.
pub mod selection;
pub mod solver;
pub mod tracker;

pub use error::EstimateError;
pub use estimator::{Estimate, Estimator};
pub use loads::Load;
pub use pipeline::{DiracCount, FourierOrder, Model};
pub use problem::FourierPenalty;
pub use rodload_rod::rod::{BasePose, BaseWrench};
pub use tracker::{ColdReason, TrackOptions, TrackedFrame, Tracker};
