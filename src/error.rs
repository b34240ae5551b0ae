//! One error enum per stage, each carrying the offending value, and the crate [`Error`]. The
//! library crates' errors live with them (rodload-rod: [`RodError`], [`SolveError`];
//! rodload-contact: [`ContactError`]; rodload-estimate: [`EstimateError`]) and are re-exported
//! here under their old paths.

use std::path::PathBuf;

pub use rodload_contact::error::ContactError;
pub use rodload_estimate::error::EstimateError;
pub use rodload_rod::error::{RodError, SolveError};

/// Invalid scenario file.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    /// The file cannot be read.
    #[error("cannot read scenario {path}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// TOML syntax, an unknown key or a wrong type.
    #[error("{path}: {message}")]
    Parse {
        /// File.
        path: PathBuf,
        /// Parser message (names the key and position).
        message: String,
    },
    /// A value that parses but makes no physical sense.
    #[error("{path}: invalid `{key}` = {value}: {reason}")]
    Invalid {
        /// File.
        path: PathBuf,
        /// Key, with its table (e.g. `point_load[1].s_m`).
        key: String,
        /// Offending value as written.
        value: String,
        /// What is wrong and how to fix it.
        reason: String,
    },
}

/// Failure while writing results.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// File system error.
    #[error("cannot write {path}")]
    Io {
        /// File.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// CSV encoding error.
    #[error("cannot write CSV {path}")]
    Csv {
        /// File.
        path: PathBuf,
        /// Cause.
        source: csv::Error,
    },
    /// Drawing a figure failed.
    #[error("cannot draw {path}: {message}")]
    Plot {
        /// File.
        path: PathBuf,
        /// Cause.
        message: String,
    },
    /// JSON encoding error.
    #[error("cannot write JSON {path}")]
    Json {
        /// File.
        path: PathBuf,
        /// Cause.
        source: serde_json::Error,
    },
}

/// Any rodload error.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// See [`RodError`].
    #[error(transparent)]
    Rod(#[from] RodError),
    /// See [`SolveError`].
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// See [`ContactError`].
    #[error(transparent)]
    Contact(#[from] ContactError),
    /// See [`EstimateError`].
    #[error(transparent)]
    Estimate(#[from] EstimateError),
    /// See [`ScenarioError`].
    #[error(transparent)]
    Scenario(#[from] ScenarioError),
    /// See [`OutputError`].
    #[error(transparent)]
    Output(#[from] OutputError),
}
