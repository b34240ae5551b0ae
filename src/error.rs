//! One error enum per stage, each carrying the offending value, and the crate [`Error`]. The
//! library crates' errors live with them (rodload-rod: [`RodError`], [`SolveError`];
//! rodload-contact: [`ContactError`]; rodload-estimate: [`EstimateError`]) and are re-exported
//! here under their old paths.

use std::path::PathBuf;

pub use rodload_contact::error::ContactError;
pub use rodload_estimate::EstimateError;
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

/// The flag that sets an estimator parameter, where the CLI has one.
fn flag_of(parameter: &str) -> Option<&'static str> {
    Some(match parameter {
        "steps" => "--steps",
        "keep_out_m" => "--keep-out-m",
        "roughness_tau" => "--roughness-tau",
        "sparsity" => "--sparsity",
        "prune_z" => "--prune-z",
        "alpha" => "--alpha",
        "max_forces" => "--max-terms",
        "tolerance rms_m" => "--tol-m",
        "max_iterations" => "--max-iterations",
        "smooth_location_m" => "--smooth-location-m",
        "smooth_force_n" => "--smooth-force-n",
        _ => return None,
    })
}

/// An estimator error in the CLI's words: its parameters named by their flags.
pub fn cli_text(e: &EstimateError) -> String {
    match e {
        EstimateError::BadOption { name, value, reason } => match flag_of(name) {
            Some(flag) => format!("invalid `{flag}` = {value}: {reason}"),
            None => e.to_string(),
        },
        EstimateError::TooLarge { name, value, max, reason } => {
            format!("invalid `{name}` = {value}: {reason}: use --{name} {max} or fewer, or more points")
        }
        EstimateError::NoiseFreeStraight { origin, deviation_m } => format!(
            "{origin}: the points lie on a straight line (largest deviation {deviation_m:.1e} m): the rod is unbent and \
             the data noise-free, so there is no transverse load to estimate (the loads are zero); with synthetic \
             noise-free data pass a tolerance, e.g. `--tol-m 1e-6` (Dirac)"
        ),
        _ => e.to_string(),
    }
}

/// An error as the CLI prints it: its chain joined by ": " (anyhow's `{:#}`), with the
/// estimator's errors in the CLI's words ([`cli_text`]).
pub fn cli_message(e: &anyhow::Error) -> String {
    let text = |c: &(dyn std::error::Error + 'static)| {
        c.downcast_ref::<EstimateError>().map_or_else(|| c.to_string(), cli_text)
    };
    e.chain().map(text).collect::<Vec<_>>().join(": ")
}

/// An estimator error with its parameter named `name` (a flag or a sweep key) instead.
pub fn named(e: EstimateError, name: &str) -> anyhow::Error {
    match e {
        EstimateError::BadOption { value, reason, .. } => anyhow::anyhow!("invalid {name} = {value}: {reason}"),
        e => e.into(),
    }
}
