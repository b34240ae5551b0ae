//! The estimator's budget guard on its input, [`MAX_POINTS`] (the app's `limits` re-exports it
//! with the others and the table of their costs).

/// Most observed points (rows of a points CSV, `[observation] points`, sweep `points`).
pub const MAX_POINTS: usize = 20_000;

/// A size refused up front: the flag, the value, the limit and its reason.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("`{what}` = {value} exceeds the limit of {limit}: {reason}")]
pub struct LimitError {
    /// The flag or key that asked for the size.
    pub what: String,
    /// The size asked for.
    pub value: usize,
    /// The limit.
    pub limit: usize,
    /// Why the limit is there.
    pub reason: &'static str,
}

/// The number of observed points.
///
/// ```
/// use rodload_estimate::limits::{MAX_POINTS, check_points};
///
/// assert!(check_points("points", MAX_POINTS).is_ok());
/// let e = check_points("points", 30_000).unwrap_err().to_string();
/// assert!(e.starts_with("`points` = 30000 exceeds the limit of 20000"), "{e}");
/// ```
pub fn check_points(what: &str, n: usize) -> Result<(), LimitError> {
    if n > MAX_POINTS {
        return Err(LimitError {
            what: what.to_string(),
            value: n,
            limit: MAX_POINTS,
            reason: "the fit's Jacobian needs 3 rows of up to 264 numbers per point (20 000 points: 127 MB); \
                     subsample the points evenly along the rod",
        });
    }
    Ok(())
}
