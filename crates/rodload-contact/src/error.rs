//! The contact equilibrium's error, [`ContactError`], and the rod model's errors it wraps
//! (re-exported so that `crate::error::SolveError` reads as it did in the single crate).

pub use rodload_rod::error::{RodError, SolveError};

/// Failure of the peg-contact equilibrium.
///
/// A peg at the clamp is refused before any solve:
///
/// ```
/// use nalgebra::Vector3;
/// use rodload_contact::{ContactError, ContactOptions, Peg, solve_contact};
/// use rodload_rod::rod::{BasePose, LoadSet, Method, Rod, TipWrench};
///
/// let rod = Rod::spring_steel_wire(0.2);
/// let loads = LoadSet::new(rod.length_m, vec![], vec![], TipWrench::default())?;
/// let peg = Peg {
///     center_m: Vector3::new(2e-3, 0.0, 0.0),
///     axis: Vector3::y(),
///     radius_m: 3e-3,
///     half_length_m: 0.02,
///     approach: Some(Vector3::x()),
///     friction: 0.0,
/// };
/// let opts = ContactOptions::new(&rod, Method::rk4_steps(rod.length_m, 100));
/// let err = solve_contact(&rod, &BasePose::default(), &loads, &[peg], &opts).unwrap_err();
/// assert!(matches!(err, ContactError::IntersectsClamp { peg: 0, .. }), "{err}");
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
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
