//! The checks of raw points and of measured arc lengths before a set is accepted.

use nalgebra::Vector3;

use super::{DECLARED_SPAN_TOLERANCE, MIN_DECLARED_SPAN_FRACTION};

/// The smallest gap between consecutive values \[m\] (increasing values).
pub(super) fn min_gap(s: &[f64]) -> f64 {
    s.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min)
}

/// Measured arc lengths checked against `n` points spanning `span_m` of arc on a rod of
/// `length_m` ([`ObservedPoints::with_arc_lengths`]); a value within half a spacing past an
/// end is taken as the end. The error is the reason, for [`EstimateError::BadPoints`].
pub(super) fn check_arc_lengths(s: &[f64], n: usize, span_m: f64, length_m: f64) -> Result<Vec<f64>, String> {
    if s.len() != n {
        return Err(format!("{} s_m values for {n} points", s.len()));
    }
    if let Some((r, v)) = s.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(format!("row {}: s_m = {v} is not finite", r + 1));
    }
    let last = s[n - 1];
    if last > 2.0 * length_m {
        return Err(format!(
            "s_m reaches {last} on a rod of {length_m} m: is it in millimetres? s_m is each point's arc length \
             from the clamp in metres"
        ));
    }
    if let Some(i) = s.windows(2).position(|w| w[1] <= w[0]) {
        return Err(format!(
            "rows {} and {}: s_m goes from {} to {} m; it must increase from the clamp to the tip",
            i + 1,
            i + 2,
            s[i],
            s[i + 1]
        ));
    }
    let half = 0.5 * min_gap(s);
    if s[0] < -half || last > length_m + half {
        return Err(format!(
            "s_m runs from {} to {last} m: arc lengths lie between 0 (the clamp) and the rod's length {length_m} m",
            s[0]
        ));
    }
    let declared = last - s[0];
    if declared < MIN_DECLARED_SPAN_FRACTION * length_m {
        return Err(format!(
            "s_m spans {declared:.4} m, under {:.0}% of the rod's {length_m} m: too little of the rod to fit",
            100.0 * MIN_DECLARED_SPAN_FRACTION
        ));
    }
    if (span_m - declared).abs() > DECLARED_SPAN_TOLERANCE * declared {
        return Err(format!(
            "the points span {span_m:.4} m of arc but their s_m {declared:.4} m (from {:.4} to {last:.4} m): s_m \
             must be each point's arc length from the clamp, in metres",
            s[0]
        ));
    }
    Ok(s.iter().map(|v| v.clamp(0.0, length_m)).collect())
}

/// Arc length spanned by the points \[m\]: the sum of the chords through about 20 of them,
/// evenly spaced by index. Unlike the polyline through all points, it is not inflated by
/// noise when the points are dense (each chord is many noise sd long), and it is short of the
/// arc by only κ²c²/24 (c the chord; 0.5% for a U of 0.2 m).
pub fn arc_span_m(points_m: &[Vector3<f64>]) -> f64 {
    let n = points_m.len();
    if n < 2 {
        return 0.0;
    }
    let chords = (n - 1).min(20);
    let idx = |k: usize| (k * (n - 1) + chords / 2) / chords;
    (0..chords).map(|k| (points_m[idx(k + 1)] - points_m[idx(k)]).norm()).sum()
}
