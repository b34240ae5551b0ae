//! The checks of raw points and of measured arc lengths before a set is accepted.

use nalgebra::Vector3;

use super::{DECLARED_SPAN_TOLERANCE, MAX_SPAN_FRACTION, MIN_DECLARED_SPAN_FRACTION, MIN_POINTS, MIN_SPAN_FRACTION};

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

/// The raw points of a rod of `length_m`: enough of them, finite, distinct, in metres and
/// ordered base to tip; their arc span [`arc_span_m`] \[m\]. The error is the reason, for
/// [`crate::error::EstimateError::BadPoints`].
pub(super) fn check_points(points_m: &[Vector3<f64>], length_m: f64) -> Result<f64, String> {
    if points_m.len() < MIN_POINTS {
        return Err(format!("{} points; a fit needs at least {MIN_POINTS}", points_m.len()));
    }
    if let Some(i) = points_m.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
        return Err(format!("row {} is not finite (NaN or infinity)", i + 1));
    }
    let gaps: Vec<f64> = points_m.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
    if let Some(i) = gaps.iter().position(|&g| g == 0.0) {
        return Err(format!("rows {} and {} are the same point (duplicated)", i + 1, i + 2));
    }
    let polyline: f64 = gaps.iter().sum();
    let span = arc_span_m(points_m);
    if span > 20.0 * length_m {
        return Err(format!(
            "the points span a path of {span:.4} m but the rod is {length_m} m long: \
             are they in millimetres? Coordinates must be in metres"
        ));
    }
    // Out of order: the polyline zig-zags far beyond the smoothed arc span.
    if polyline > 3.0 * span.max(length_m) {
        return Err(format!(
            "the polyline through the points is {polyline:.4} m long, {:.1} times the rod length: \
             the points are not ordered base to tip, or belong to another rod",
            polyline / length_m
        ));
    }
    // Ordered along the rod: no step may be much longer than the nominal spacing.
    let h = span.max(length_m) / (points_m.len() - 1) as f64;
    if let Some(i) = gaps.iter().position(|&g| g > 6.0 * h) {
        return Err(format!(
            "rows {} and {} are {:.3e} m apart, {:.1} times the nominal spacing {h:.3e} m: \
             the points are not ordered base to tip",
            i + 1,
            i + 2,
            gaps[i],
            gaps[i] / h
        ));
    }
    Ok(span - noise_stretch_m(points_m, span))
}

/// How much the points' noise lengthens [`arc_span_m`]'s `span` \[m\]: a chord of length c
/// between two points whose noise has per-normal-component variances v_1, v_2 (the difference of
/// two such noises has 2 v_c per component, δ_⊥ normal to the chord) is longer by
/// E|δ_⊥|²/(2c) = (v_1 + v_2)/c, so the K chords of length span/K by (v_1 + v_2) K²/span, with
/// v_c of [`crate::noise::NoiseEstimate::from_points`]. Negligible for dense, precise points
/// (134 points at 0.08 mm: 2e-5 m), it is 10 % of the rod for 21 points at 3 mm, which the
/// span's range ([`MIN_SPAN_FRACTION`]..=[`MAX_SPAN_FRACTION`]) would refuse. At most half the
/// span; 0 when the estimate is not finite (coordinates near overflow, refused later by name).
fn noise_stretch_m(points_m: &[Vector3<f64>], span: f64) -> f64 {
    let chords = (points_m.len() - 1).min(20) as f64;
    let v = crate::noise::NoiseEstimate::from_points(points_m).var_m2;
    let stretch = (v[0] + v[1]) * chords * chords / span.max(f64::MIN_POSITIVE);
    if stretch.is_finite() { stretch.min(0.5 * span) } else { 0.0 }
}

/// The points' arc `span` \[m\] against the rod's length: they must run from the clamp to the
/// tip (unless their arc lengths were `measured`, which place them).
pub(super) fn check_span(span: f64, length_m: f64, measured: bool) -> Result<(), String> {
    // The points must run from the clamp to the tip: the fit places point i at the nominal
    // arc length i L/(N_p − 1), and the sliding arc lengths absorb only ± h/2 per point.
    let ratio = if measured { 1.0 } else { span / length_m };
    if ratio < 0.02 {
        return Err(format!(
            "the points span {span:.4} m of arc but the rod is {length_m} m long ({:.2}%): is `length_m` in \
             millimetres? Lengths are in metres (e.g. length_m = {:.4} for a rod of {} mm)",
            100.0 * ratio,
            length_m / 1000.0,
            length_m
        ));
    }
    if !(MIN_SPAN_FRACTION..=MAX_SPAN_FRACTION).contains(&ratio) {
        let fix = if ratio > 1.0 {
            "the points are longer than the rod"
        } else {
            "the points must cover the whole rod, from the clamp to the tip"
        };
        return Err(format!(
            "the points span {span:.4} m of arc but the rod is {length_m} m long ({:.0}% of it): check \
             `length_m` ({fix}; a span within {:.0}–{:.0}% of the length is accepted)",
            100.0 * ratio,
            100.0 * MIN_SPAN_FRACTION,
            100.0 * MAX_SPAN_FRACTION
        ));
    }
    Ok(())
}
