//! One error enum per stage, each carrying the offending value, and the crate [`Error`].

use std::path::PathBuf;

/// Invalid rod or load description.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum RodError {
    /// A dimension or modulus that must be positive is not.
    #[error("`{name}` must be a finite positive number, got {value}")]
    NotPositive {
        /// Key name.
        name: &'static str,
        /// Offending value.
        value: f64,
    },
    /// A value is NaN or infinite.
    #[error("`{name}` must be finite (no NaN or infinity)")]
    NotFinite {
        /// Key name.
        name: &'static str,
    },
    /// An arc length outside the rod.
    #[error("`{name}` = {value} m lies outside the rod [0, {length_m}] m")]
    OutsideRod {
        /// Key name.
        name: &'static str,
        /// Offending arc length \[m\].
        value: f64,
        /// Rod length \[m\].
        length_m: f64,
    },
    /// A distributed load with `end_m <= start_m`.
    #[error("distributed load interval is empty: start_m = {start_m} m, end_m = {end_m} m (need start_m < end_m)")]
    EmptyInterval {
        /// Start \[m\].
        start_m: f64,
        /// End \[m\].
        end_m: f64,
    },
    /// Two contact loads at the same arc length.
    #[error("two contacts at the same arc length s = {s_m} m")]
    CoincidentContacts {
        /// Arc length \[m\].
        s_m: f64,
    },
    /// Gravity requested for a rod without density.
    #[error("gravity needs the rod density: add `density_kg_m3` to [rod]")]
    MissingDensity,
}

/// Failure of a forward integration or a shooting solve.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum SolveError {
    /// An output arc length outside the integration interval.
    #[error("requested output s = {s_m} m lies outside [{start_m}, {end_m}] m")]
    OutputOutsideRod {
        /// Requested arc length \[m\].
        s_m: f64,
        /// Interval start \[m\].
        start_m: f64,
        /// Interval end \[m\].
        end_m: f64,
    },
    /// Output arc lengths must be ascending.
    #[error(
        "requested output arc lengths must be ascending: entry {index} (s = {s_m} m) is smaller than the one before"
    )]
    OutputsNotSorted {
        /// Index of the first out-of-order entry.
        index: usize,
        /// Its value \[m\].
        s_m: f64,
    },
    /// A non-positive or NaN step.
    #[error("integration step must be positive, got {step_m} m")]
    BadStep {
        /// Step \[m\].
        step_m: f64,
    },
    /// The adaptive step fell below the resolution of f64.
    #[error("adaptive step fell to {step_m:e} m at s = {s_m} m: the rod equations are too stiff or singular there")]
    StepTooSmall {
        /// Arc length \[m\].
        s_m: f64,
        /// Step \[m\].
        step_m: f64,
    },
    /// Too many adaptive steps.
    #[error("more than {steps} adaptive steps (reached s = {s_m} m): loosen the tolerance")]
    TooManySteps {
        /// Arc length reached \[m\].
        s_m: f64,
        /// Step limit.
        steps: usize,
    },
    /// The state became NaN or infinite.
    #[error("the rod state became NaN or infinite near s = {s_m} m (loads far too large for the rod?)")]
    NonFinite {
        /// Arc length \[m\].
        s_m: f64,
    },
    /// The loads are too large for load continuation to reach in its allowed levels.
    #[error(
        "loads too large: bending load parameter beta = sum |F| s^2 / (E I) = {beta:.3e} exceeds {limit:.0} \
         (beta = P L^2 / (E I) for a tip load; beyond a few hundred the rod folds onto itself). \
         Check the load units (newtons) and the rod's stiffness"
    )]
    LoadTooLarge {
        /// The bending load parameter β.
        beta: f64,
        /// Largest β the continuation can reach.
        limit: f64,
    },
    /// The loads built during a solve are invalid.
    #[error(transparent)]
    Loads(#[from] RodError),
    /// Shooting did not meet the tip conditions.
    #[error(
        "shooting did not converge: tip residual {residual_n:e} N after {iterations} Newton iterations, \
         load continuation reached {load_factor:.4} of the full load (the loads add up to {load_size_n:.3e} N \
         against the rod's bending scale E I / L^2 = {force_scale_n:.3e} N; loads hundreds of times larger \
         fold the rod onto itself)"
    )]
    NotConverged {
        /// Newton iterations in total.
        iterations: usize,
        /// Norm of the last tip residual (forces and moments / L) \[N\].
        residual_n: f64,
        /// Largest load factor λ solved.
        load_factor: f64,
        /// Sum of load magnitudes \[N\] (moments divided by L).
        load_size_n: f64,
        /// E I / L² \[N\].
        force_scale_n: f64,
    },
}

/// Failure of the peg-contact equilibrium.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum ContactError {
    /// A peg touches or intersects the clamped base of the rod.
    #[error("peg[{peg}] intersects the clamp at the rod base (gap {gap_m:.3e} m): move it away from the base")]
    IntersectsClamp {
        /// Peg index.
        peg: usize,
        /// Signed gap to the base cross-section \[m\].
        gap_m: f64,
    },
    /// Two pegs overlap.
    #[error("peg[{a}] and peg[{b}] overlap (gap {gap_m:.3e} m): pegs are rigid and cannot intersect")]
    Overlap {
        /// First peg.
        a: usize,
        /// Second peg.
        b: usize,
        /// Signed gap \[m\].
        gap_m: f64,
    },
    /// A geometrically impossible peg.
    #[error("peg[{peg}]: {reason}")]
    BadPeg {
        /// Peg index.
        peg: usize,
        /// What is wrong.
        reason: String,
    },
    /// No equilibrium was found.
    #[error(
        "no contact equilibrium found: {reason} (pressing reached {progress:.3} of the way to the final peg positions)"
    )]
    NoEquilibrium {
        /// Fraction of the peg travel reached.
        progress: f64,
        /// Why.
        reason: String,
    },
    /// The forward solve failed.
    #[error(transparent)]
    Solve(#[from] SolveError),
    /// A peg has friction, and the Cosserat engine is frictionless.
    #[error(
        "peg[{peg}].friction = {friction}: the cosserat engine is frictionless and never ignores friction; \
         use `[engine] kind = \"rapier\"` (or `--engine rapier`), or set friction = 0"
    )]
    FrictionUnsupported {
        /// Peg index.
        peg: usize,
        /// Its Coulomb coefficient.
        friction: f64,
    },
    /// The engine cannot run (not built in, or refused the model).
    #[error("engine: {reason}")]
    Engine {
        /// Why.
        reason: String,
    },
    /// The rapier chain did not settle within its step budget.
    #[error(
        "the rapier chain did not settle in {steps} steps (largest link speed {max_speed_m_s:.3e} m/s, relative \
         moment imbalance {residual:.3e} > tolerance {tolerance:.1e}): raise `[engine] max_steps` or `tolerance`"
    )]
    NotSettled {
        /// Steps taken.
        steps: usize,
        /// Largest link speed at the end \[m/s\].
        max_speed_m_s: f64,
        /// Relative moment imbalance at the end.
        residual: f64,
        /// The tolerance asked for.
        tolerance: f64,
    },
}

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
