#![doc = include_str!("../README.md")]
//!
//! # Modules
//!
//! The front door is [`Estimator`] ([`estimator`]). Beneath it, in the order data flow:
//! [`observed`] (the points, checked, outliers dropped), [`problem`] (the fit problem of
//! eq. 1), [`solver`] (its Levenberg–Marquardt solves, on [`least_squares`], a solver for any
//! [`least_squares::LeastSquares`] problem), [`dirac`] and [`fourier`] (the two load models),
//! [`selection`] (noise, the count test, adequacy), [`conditioning`] (σ of the loads),
//! [`auto`] (choices by BIC), [`loads`] (what is reported), [`pipeline`] (one estimate),
//! [`tracker`] (a sequence of frames, each started from the last).
//! The estimator never sees a scenario's pegs or true loads.
//!
//! The root re-exports what a client needs: the front door ([`Estimator`], [`Model`],
//! [`Estimate`], [`Tracker`]) and, for a client that reports an estimate in full (the rodload
//! CLI's JSON and its harness do), the problem ([`FitSetup`], [`FitProblem`], [`ObservedPoints`]),
//! one estimate's whole [`Outcome`] ([`Outcome::of`]) and the parts it carries: the fits
//! ([`DiracFit`], [`Sequential`], [`FourierFit`], [`FourierCandidate`]), their scores and
//! choices ([`Candidate`], [`Selection`], [`Adequacy`], [`CountRule`]), uncertainties
//! ([`FitUncertainty`], [`LoadUncertainty`], [`Conditioning`]) and the solver's report
//! ([`FitReport`], [`Termination`], [`LmOptions`]). The modules stay public for what is beneath.
#![warn(missing_docs)]
#![deny(clippy::float_cmp)]

// The single crate's paths `crate::rod::…`, `crate::math::…`, `crate::estimate::…`, kept.
use crate as estimate;
use rodload_rod::math;
/// The rod model ([`rodload_rod::rod`]): the rod, its loads, the forward solve.
pub use rodload_rod::rod;

pub mod ahead;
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
pub mod least_squares;
/// The noise of the observed points (fourth differences).
pub mod noise;
pub mod observed;
/// One estimate from a fit problem: the pipeline `estimate`, `run` and `sweep` share.
pub mod pipeline;
pub mod problem;
/// Pruning of a sparse Fourier fit's insignificant lobes.
pub mod prune;
/// Noise, the force-count test and the adequacy test.
pub mod selection;
pub mod solver;
pub mod steps;
pub mod tracker;

// The front door.
pub use error::EstimateError;
pub use estimator::{Estimate, Estimator, REPORTED_PEAKS};
pub use loads::Load;
pub use pipeline::{DiracCount, FourierOrder, Model};
pub use problem::FourierPenalty;
pub use rodload_rod::rod::{BasePose, BaseWrench};
pub use tracker::{ColdReason, DEFAULT_WARM_ITERATIONS, Motion, Smoothing, TrackOptions, TrackedFrame, Tracker};

// An estimate in full, for a client that reports more than [`Estimate`] holds (the CLI's JSON,
// the harness's scoring): the problem, one estimate's outcome and the parts it carries.
pub use auto::{Candidate, FourierCandidate, FourierVariant, SMOOTH_ORDERS, Selection, prefers_fourier};
pub use conditioning::{Conditioning, FitUncertainty, LoadUncertainty};
pub use dirac::{CountRule, DiracFit, Probe, Sequential, Stage, default_tolerance_m, probe};
pub use fourier::{FourierFit, default_order as default_fourier_order, default_order_for as default_fourier_order_for};
pub use layout::{BaseParams, ParamLayout, s_of_alpha};
pub use limits::{LimitError, MAX_POINTS, check_points};
pub use loads::{
    SIGNIFICANT_FRACTION, SIGNIFICANT_Z, dirac_loads, fourier_loads, lobe_s_sd_m, lobe_sd_n, significant_lobes,
};
pub use observed::ObservedPoints;
pub use pipeline::{DiracEstimate, FittedModel, Outcome};
pub use problem::{Evaluation, FitParams, FitProblem, FitSetup};
pub use selection::{Adequacy, CorrelatedNoise, DEFAULT_ALPHA, noise_rms_m, z_two_sided};
pub use solver::{FitReport, LmOptions, Termination};
pub use steps::{StepReport, Steps};
