//! The rod model's errors: an invalid rod or load description ([`RodError`]) and a failed
//! integration or shooting solve ([`SolveError`]), each carrying the offending value.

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
    /// A tendon's routing table ([`crate::rod::route_table::RouteTable`]) is unusable.
    #[error("route table, row {row}: {reason}")]
    RouteTable {
        /// The offending row (0-based; 0 for the table as a whole).
        row: usize,
        /// What is wrong and the fix.
        reason: String,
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
