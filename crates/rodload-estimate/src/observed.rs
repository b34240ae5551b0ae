//! Observed shape points read from `POINTS.csv` (`x_m,y_m,z_m`, ordered base to tip), checked.
//!
//! The CSV's header names its columns. Three coordinates, `x_m,y_m,z_m`, or two for points in
//! a coordinate plane that contains the rod's axis (+z at the nominal clamp): `x_m,z_m` (the
//! x–z plane, y = 0) or `y_m,z_m` (x = 0) ([`PlaneAssumed`]). An optional `sigma_m` column
//! gives each point's 1-σ noise per coordinate \[m\] ([`ObservedPoints::weights`]); an
//! optional `s_m` column, anywhere after the coordinates, each point's measured arc length
//! from the clamp \[m\] ([`ObservedPoints::with_arc_lengths`]). Other columns are ignored.

use std::path::Path;

use nalgebra::Vector3;

use crate::error::EstimateError;

/// The data d_i of eq. (1) and their nominal arc lengths s_i* = k_i h, h = S/(K − 1): the
/// points were taken at K even slots over the arc S they cover (S = L unless the tip is
/// missing, [`ObservedPoints::covered_m`]), point i at slot k_i (k_i = i unless outliers were
/// dropped, [`ObservedPoints::dropped`]).
#[derive(Debug, Clone, PartialEq)]
pub struct ObservedPoints {
    /// Points d_i \[m\].
    pub points_m: Vec<Vector3<f64>>,
    /// Slot k_i of each point.
    slot: Vec<usize>,
    /// Number of slots K (the rows read).
    slots: usize,
    /// The arc S covered when the tip is missing \[m\] (None: the whole rod).
    covered_m: Option<f64>,
    /// Each point's cumulative chord from the first as a fraction of the total, when the
    /// points are unevenly spaced ([`ObservedPoints::uneven`]); None: the even slots.
    chord_fraction: Option<Vec<f64>>,
    /// Rows (0-based, of the input) dropped as outliers.
    dropped: Vec<usize>,
    /// Per-point 1-σ noise \[m\] (the `sigma_m` column), of the kept points.
    sigma_m: Option<Vec<f64>>,
    /// Measured arc lengths from the clamp \[m\] (the `s_m` column), of the kept points: the
    /// nominal arc lengths, in place of the slots.
    given_s_m: Option<Vec<f64>>,
    /// The plane assumed for points given with two coordinates.
    plane: Option<PlaneAssumed>,
}

/// The plane of points read with two coordinate columns: the third coordinate is zero.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum PlaneAssumed {
    /// `x_m,z_m`: the x–z plane, y = 0.
    Xz,
    /// `y_m,z_m`: the y–z plane, x = 0.
    Yz,
}

impl PlaneAssumed {
    /// "the x–z plane (y = 0)".
    pub fn describe(self) -> &'static str {
        match self {
            PlaneAssumed::Xz => "the x–z plane (y = 0)",
            PlaneAssumed::Yz => "the y–z plane (x = 0)",
        }
    }

    /// `xz` or `yz` (the JSON's `observed.plane`).
    pub fn name(self) -> &'static str {
        match self {
            PlaneAssumed::Xz => "xz",
            PlaneAssumed::Yz => "yz",
        }
    }
}

/// The fewest points a fit accepts.
pub const MIN_POINTS: usize = 8;

/// The shortest arc span of the points accepted, as a fraction of the rod length: a shorter
/// span is more likely a wrong `length_m` than a missed tip. A span between this and a
/// quarter spacing short of L is a missing tip: the points' nominal arc lengths cover the
/// span, not L ([`ObservedPoints::covered_m`]).
pub const MIN_SPAN_FRACTION: f64 = 0.85;

/// False-alarm rate of the outlier test of [`ObservedPoints::new`], for the whole point set.
pub const OUTLIER_ALPHA: f64 = 0.01;

/// Most points the outlier test drops, as a fraction of them: beyond that the data are not
/// points with a few outliers.
pub const MAX_OUTLIER_FRACTION: f64 = 0.1;

/// The smallest noise sd the outlier test assumes, as a fraction of the arc the points span
/// (6 µm on 0.3 m: an outlier is then at least about 30 µm off, far beyond the micrometre by
/// which a point load's kink moves the cubic through a point's neighbours).
pub const OUTLIER_FLOOR: f64 = 2e-5;
/// The longest arc span of the points accepted, as a fraction of the rod length.
pub const MAX_SPAN_FRACTION: f64 = 1.1;

/// The shortest arc measured arc lengths may declare, as a fraction of the rod length
/// ([`ObservedPoints::with_arc_lengths`]).
pub const MIN_DECLARED_SPAN_FRACTION: f64 = 0.25;

/// How far the declared span s_last − s_first may differ from the points' own span
/// ([`arc_span_m`], short of the arc by at most 0.5 % for a U), as a fraction of it.
pub const DECLARED_SPAN_TOLERANCE: f64 = 0.1;

/// The smallest gap between consecutive values \[m\] (increasing values).
fn min_gap(s: &[f64]) -> f64 {
    s.windows(2).map(|w| w[1] - w[0]).fold(f64::INFINITY, f64::min)
}

/// Measured arc lengths checked against `n` points spanning `span_m` of arc on a rod of
/// `length_m` ([`ObservedPoints::with_arc_lengths`]); a value within half a spacing past an
/// end is taken as the end. The error is the reason, for [`EstimateError::BadPoints`].
fn check_arc_lengths(s: &[f64], n: usize, span_m: f64, length_m: f64) -> Result<Vec<f64>, String> {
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

impl ObservedPoints {
    /// Validated points for a rod of length `length_m`: enough of them, finite, distinct and
    /// ordered along the rod, and in metres.
    pub fn new(points_m: Vec<Vector3<f64>>, length_m: f64, source: &str) -> Result<Self, EstimateError> {
        Self::build(points_m, None, length_m, source)
    }

    /// Validated points with their measured arc lengths from the clamp s_i \[m\] (one per
    /// point, e.g. a camera's or a fibre's, or the disc positions of an EM-tracked robot): the
    /// fit places point i at s_i (within ± h/2, h the smallest gap), not on even slots over
    /// the rod. The points may then begin past the clamp (a missing base, which a fitted base
    /// cannot reveal: the rod beyond s_0 is a cantilever clamped at s_0, so the loads would be
    /// placed s_0 too near the clamp) and end before the tip; the declared span must agree
    /// with the points' own span (their chords), and cover at least
    /// [`MIN_DECLARED_SPAN_FRACTION`] of the rod. The arc lengths must be finite, increasing,
    /// from 0 to the rod's length (up to half a spacing beyond it, for rounding).
    pub fn with_arc_lengths(
        points_m: Vec<Vector3<f64>>,
        s_m: &[f64],
        length_m: f64,
        source: &str,
    ) -> Result<Self, EstimateError> {
        Self::build(points_m, Some(s_m), length_m, source)
    }

    fn build(
        points_m: Vec<Vector3<f64>>,
        given_s: Option<&[f64]>,
        length_m: f64,
        source: &str,
    ) -> Result<Self, EstimateError> {
        let bad = |reason: String| EstimateError::BadPoints { origin: source.to_string(), reason };
        if points_m.len() < MIN_POINTS {
            return Err(bad(format!("{} points; a fit needs at least {MIN_POINTS}", points_m.len())));
        }
        if let Some(i) = points_m.iter().position(|p| !p.iter().all(|c| c.is_finite())) {
            return Err(bad(format!("row {} is not finite (NaN or infinity)", i + 1)));
        }
        let gaps: Vec<f64> = points_m.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
        if let Some(i) = gaps.iter().position(|&g| g == 0.0) {
            return Err(bad(format!("rows {} and {} are the same point (duplicated)", i + 1, i + 2)));
        }
        let polyline: f64 = gaps.iter().sum();
        let span = arc_span_m(&points_m);
        if span > 20.0 * length_m {
            return Err(bad(format!(
                "the points span a path of {span:.4} m but the rod is {length_m} m long: \
                 are they in millimetres? Coordinates must be in metres"
            )));
        }
        // Out of order: the polyline zig-zags far beyond the smoothed arc span.
        if polyline > 3.0 * span.max(length_m) {
            return Err(bad(format!(
                "the polyline through the points is {polyline:.4} m long, {:.1} times the rod length: \
                 the points are not ordered base to tip, or belong to another rod",
                polyline / length_m
            )));
        }
        // Ordered along the rod: no step may be much longer than the nominal spacing.
        let h = span.max(length_m) / (points_m.len() - 1) as f64;
        if let Some(i) = gaps.iter().position(|&g| g > 6.0 * h) {
            return Err(bad(format!(
                "rows {} and {} are {:.3e} m apart, {:.1} times the nominal spacing {h:.3e} m: \
                 the points are not ordered base to tip",
                i + 1,
                i + 2,
                gaps[i],
                gaps[i] / h
            )));
        }
        let given_s = match given_s {
            Some(g) => Some(check_arc_lengths(g, points_m.len(), span, length_m).map_err(bad)?),
            None => None,
        };
        // The points must run from the clamp to the tip: the fit places point i at the nominal
        // arc length i L/(N_p − 1), and the sliding arc lengths absorb only ± h/2 per point.
        let ratio = if given_s.is_some() { 1.0 } else { span / length_m };
        if ratio < 0.02 {
            return Err(bad(format!(
                "the points span {span:.4} m of arc but the rod is {length_m} m long ({:.2}%): is `length_m` in \
                 millimetres? Lengths are in metres (e.g. length_m = {:.4} for a rod of {} mm)",
                100.0 * ratio,
                length_m / 1000.0,
                length_m
            )));
        }
        if !(MIN_SPAN_FRACTION..=MAX_SPAN_FRACTION).contains(&ratio) {
            let fix = if ratio > 1.0 {
                "the points are longer than the rod"
            } else {
                "the points must cover the whole rod, from the clamp to the tip"
            };
            return Err(bad(format!(
                "the points span {span:.4} m of arc but the rod is {length_m} m long ({:.0}% of it): check \
                 `length_m` ({fix}; a span within {:.0}–{:.0}% of the length is accepted)",
                100.0 * ratio,
                100.0 * MIN_SPAN_FRACTION,
                100.0 * MAX_SPAN_FRACTION
            )));
        }
        let n = points_m.len();
        let mut out = Self {
            points_m,
            slot: (0..n).collect(),
            slots: n,
            covered_m: None,
            chord_fraction: None,
            dropped: Vec::new(),
            sigma_m: None,
            given_s_m: None,
            plane: None,
        };
        out.drop_outliers();
        if let Some(g) = given_s {
            out.given_s_m = Some(out.slot.iter().map(|&k| g[k]).collect());
            return Ok(out);
        }
        // The kept points' span, scaled to the slots from the first to the last (a dropped end
        // point shortens the span, not the coverage).
        let (first, last) = (out.slot[0], out.slot[out.len() - 1]);
        let covered = covered_arc_m(&out.points_m) * (n - 1) as f64 / (last - first).max(1) as f64;
        if covered < length_m - 0.25 * length_m / (n - 1) as f64 {
            out.covered_m = Some(covered);
        }
        out.chord_fraction = out.uneven(length_m);
        Ok(out)
    }

    /// The points' cumulative chords as fractions of the total, if they place some point more
    /// than half a slot spacing from its even slot (the reach of its arc-length offset α, so
    /// that the fit could not find its place): an uneven density. The chords' noise (about σ
    /// along the rod per point, and a stretch of σ²/h per chord, which the fractions remove)
    /// is far below a spacing.
    fn uneven(&self, length_m: f64) -> Option<Vec<f64>> {
        let mut c = Vec::with_capacity(self.len());
        let mut total = 0.0;
        for (i, p) in self.points_m.iter().enumerate() {
            if i > 0 {
                total += (p - self.points_m[i - 1]).norm();
            }
            c.push(total);
        }
        if total <= 0.0 {
            return None;
        }
        c.iter_mut().for_each(|x| *x /= total);
        let end = self.covered_m.unwrap_or(length_m);
        let h = self.spacing_m(length_m);
        let even = self.nominal_s_m(length_m);
        let far = c.iter().zip(&even).any(|(f, e)| (f * end - e).abs() > 0.5 * h);
        far.then_some(c)
    }

    /// Whether the nominal arc lengths come from the points' chords (an uneven density)
    /// rather than even slots.
    pub fn is_uneven(&self) -> bool {
        self.chord_fraction.is_some()
    }

    /// The outlier test: each point against the cubic through its six nearest neighbours (by
    /// index), normal to the local tangent, with the noise of [`NoiseEstimate::from_points`]
    /// (trimmed, so the outliers barely move it). Under white noise the deviation e_i has
    /// per-component variance v_c (1 + c_i), c_i = x_0ᵀ(XᵀX)⁻¹x_0 the cubic's prediction
    /// variance at the point (0.5 in the interior), so Σ_c e_c²/(v_c (1 + c_i)) ~ χ²₂, and a
    /// point is an outlier above χ²₂'s quantile at [`OUTLIER_ALPHA`] / N_p (Bonferroni over the
    /// points). The worst is dropped and the test repeated, at most [`MAX_OUTLIER_FRACTION`]
    /// of the points; of the points above the threshold near the worst, the one whose removal
    /// lowers the statistics around it most (an outlier moves its neighbours' cubics too);
    /// never the first point (the clamp's). A smooth error is predicted by the neighbours' cubic, and a point
    /// load's kink moves the cubic by about h³ P/(E I) (a micrometre on the paper's wire), so
    /// neither is taken for an outlier.
    fn drop_outliers(&mut self) {
        let n = self.points_m.len();
        let max_drop = (MAX_OUTLIER_FRACTION * n as f64).floor() as usize;
        let noise = crate::selection::NoiseEstimate::from_points(&self.points_m);
        let scale = noise.var_m2[0].max(noise.var_m2[1]);
        if n < 2 * CUBIC_NEIGHBOURS {
            return;
        }
        // Floor each component at 1% of the other (noise confined to a plane), and at
        // (OUTLIER_FLOOR L)² (noise-free data: the rod's own curvature and kinks leave the
        // cubic by a micrometre or so).
        let floor = (OUTLIER_FLOOR * arc_span_m(&self.points_m)).powi(2);
        let var = noise.var_m2.map(|v| v.max(1e-2 * scale).max(floor));
        let threshold = -2.0 * (OUTLIER_ALPHA / n as f64).ln();
        let frames = crate::selection::normal_frames(&self.points_m);
        // The statistic of point j of a kept list of `len` points (`at(j)`: its index into the
        // input) against the cubic through its kept neighbours; only the few near j are read.
        let stat = |len: usize, at: &dyn Fn(usize) -> usize, j: usize| -> Option<f64> {
            let (e, c) = cubic_deviation(len, |i| self.points_m[at(i)], |i| self.slot[at(i)] as f64, j)?;
            Some((0..2).map(|k| e.dot(&frames[at(j)][k]).powi(2) / (var[k] * (1.0 + c))).sum())
        };
        // The clamp's point scores 0: it is never dropped. It registers the base (without it
        // a free base and a load by the clamp trade against each other).
        let score = |keep: &[usize], j: usize| {
            if keep[j] == 0 { 0.0 } else { stat(keep.len(), &|i| keep[i], j).unwrap_or(0.0) }
        };
        let mut keep: Vec<usize> = (0..n).collect();
        let mut stats: Vec<f64> = (0..n).map(|j| score(&keep, j)).collect();
        while self.dropped.len() < max_drop && keep.len() > 2 * CUBIC_NEIGHBOURS {
            let Some((j, &top)) = stats.iter().enumerate().max_by(|a, b| a.1.total_cmp(b.1)) else { break };
            if top <= threshold {
                break;
            }
            // An outlier also moves its neighbours' cubics, and near an end (where the cubic
            // extrapolates) a neighbour can score higher than the outlier itself. Of the
            // points above the threshold within a window of the worst, drop the one whose
            // removal leaves the smallest sum of the statistics of the window's other points.
            let lo = j.saturating_sub(CUBIC_NEIGHBOURS + 1);
            let hi = (j + CUBIC_NEIGHBOURS + 1).min(keep.len() - 1);
            let drop = (lo..=hi)
                .filter(|&k| stats[k] > threshold)
                .map(|k| {
                    // `keep` without its entry k, read in place.
                    let rest = |m: usize| if m < k { keep[m] } else { keep[m + 1] };
                    let sum: f64 =
                        (lo..hi).filter(|&m| rest(m) != 0).filter_map(|m| stat(keep.len() - 1, &rest, m)).sum();
                    (sum, k)
                })
                .min_by(|a, b| a.0.total_cmp(&b.0))
                .map_or(j, |(_, k)| k);
            self.dropped.push(keep[drop]);
            keep.remove(drop);
            // Only the statistics whose cubic read the removed point change: those within
            // CUBIC_NEIGHBOURS of it (the end windows included), recomputed with a margin.
            stats.remove(drop);
            let from = drop.saturating_sub(CUBIC_NEIGHBOURS + 2);
            let to = (drop + CUBIC_NEIGHBOURS + 2).min(keep.len());
            for (m, st) in stats.iter_mut().enumerate().take(to).skip(from) {
                *st = score(&keep, m);
            }
        }
        if self.dropped.is_empty() {
            return;
        }
        self.dropped.sort_unstable();
        self.points_m = keep.iter().map(|&i| self.points_m[i]).collect();
        self.slot = keep.iter().map(|&i| self.slot[i]).collect();
    }

    /// Rows (0-based, in the input's order) dropped as outliers by [`ObservedPoints::new`].
    pub fn dropped(&self) -> &[usize] {
        &self.dropped
    }

    /// The arc the points cover when it is short of the rod by more than a quarter of the
    /// nominal spacing (a missing tip) \[m\]; None when they cover the whole rod. Measured by
    /// [`covered_arc_m`].
    pub fn covered_m(&self) -> Option<f64> {
        self.covered_m
    }

    /// The per-point 1-σ noise \[m\] of the kept points (the `sigma_m` column), if given.
    pub fn sigma_m(&self) -> Option<&[f64]> {
        self.sigma_m.as_deref()
    }

    /// The measured arc lengths of the kept points \[m\] (the `s_m` column), if given.
    pub fn given_s_m(&self) -> Option<&[f64]> {
        self.given_s_m.as_deref()
    }

    /// The arc from the clamp the points reach, and where they begin \[m\]: (S, s_0) with
    /// S = L unless the tip is missing, s_0 = 0 unless measured arc lengths say otherwise.
    pub fn arc_range_m(&self, length_m: f64) -> (f64, f64) {
        match &self.given_s_m {
            Some(g) => (g[g.len() - 1], g[0]),
            None => (self.covered_m.unwrap_or(length_m), 0.0),
        }
    }

    /// The plane assumed for points read with two coordinates (None: three were given).
    pub fn plane_assumed(&self) -> Option<PlaneAssumed> {
        self.plane
    }

    /// The fit's residual weights w_i = σ_med / σ_i of the per-point 1-σ σ_i (None without
    /// them; σ_med: their median, the upper one of an even count): the fit minimises
    /// Σ w_i² |p_i − d_i|², the weighted least squares of noise N(0, σ_i² I). The σ_i are
    /// relative: a point at the median keeps weight 1, so the weighted residuals stay in
    /// metres at a typical point's noise, and the noise level is still estimated from the
    /// data (the points' robust, trimmed estimate, which the typical points dominate). Equal
    /// σ_i change nothing. The outlier test and the noise estimates do not use the σ_i.
    pub fn weights(&self) -> Option<Vec<f64>> {
        let sigma = self.sigma_m.as_ref()?;
        let mut sorted = sigma.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[sorted.len() / 2];
        Some(sigma.iter().map(|s| median / s).collect())
    }

    /// The same points with a 1-σ per input row (`sigma_all_m[r]` of row r, before outliers
    /// were dropped), each finite, positive and at most the rod's length (in metres).
    pub fn with_sigma_m(mut self, sigma_all_m: &[f64], length_m: f64, source: &str) -> Result<Self, EstimateError> {
        let bad = |reason: String| EstimateError::BadPoints { origin: source.to_string(), reason };
        if sigma_all_m.len() != self.slots {
            return Err(bad(format!("{} sigma_m values for {} points", sigma_all_m.len(), self.slots)));
        }
        if let Some((r, s)) = sigma_all_m.iter().enumerate().find(|(_, s)| !(s.is_finite() && **s > 0.0)) {
            return Err(bad(format!("row {}: sigma_m = {s} must be a positive, finite 1-σ in metres", r + 1)));
        }
        if let Some((r, s)) = sigma_all_m.iter().enumerate().find(|(_, s)| **s > 0.1 * length_m) {
            return Err(bad(format!(
                "row {}: sigma_m = {s} m is over a tenth of the rod's length ({length_m} m): is it in millimetres? \
                 sigma_m is each point's 1-σ noise in metres",
                r + 1
            )));
        }
        self.sigma_m = Some(self.slot.iter().map(|&k| sigma_all_m[k]).collect());
        Ok(self)
    }

    /// Read the points from a CSV file: `x_m,y_m,z_m`, or `x_m,z_m` / `y_m,z_m` for points in
    /// a plane (the third coordinate 0, [`PlaneAssumed`]), optionally followed by `sigma_m`,
    /// and optionally an `s_m` column (module doc).
    pub fn from_csv(path: &Path, length_m: f64) -> Result<Self, EstimateError> {
        let source = path.display().to_string();
        let bad = |reason: String| EstimateError::BadPoints { origin: source.clone(), reason };
        let mut reader = csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
        let headers = reader.headers().map_err(|e| bad(e.to_string()))?.clone();
        let names: Vec<&str> = headers.iter().map(str::trim).collect();
        // Coordinate columns (x, y, z; None: zero) and the plane they imply.
        let (cols, plane): ([Option<usize>; 3], Option<PlaneAssumed>) = match names.as_slice() {
            ["x_m", "y_m", "z_m", ..] => ([Some(0), Some(1), Some(2)], None),
            ["x_m", "z_m", ..] => ([Some(0), None, Some(1)], Some(PlaneAssumed::Xz)),
            ["y_m", "z_m", ..] => ([None, Some(0), Some(1)], Some(PlaneAssumed::Yz)),
            _ => {
                return Err(bad(format!(
                    "header is `{}`; expected `x_m,y_m,z_m` (coordinates in metres), or `x_m,z_m` / `y_m,z_m` for \
                     points in a plane through the rod's axis (z along the clamp), optionally followed by `sigma_m` and \
                     `s_m`",
                    names.join(",")
                )));
            }
        };
        let ncoord = cols.iter().flatten().count();
        let sigma_col = match names.get(ncoord) {
            Some(&"sigma_m") => Some(ncoord),
            _ => None,
        };
        if sigma_col.is_none()
            && let Some(k) = names.iter().position(|n| *n == "sigma_m")
        {
            return Err(bad(format!(
                "`sigma_m` is column {} of `{}`: it must follow the coordinates directly",
                k + 1,
                names.join(",")
            )));
        }
        let s_col = names.iter().enumerate().skip(ncoord).find(|(_, n)| **n == "s_m").map(|(k, _)| k);
        let name = |c: usize| names[c];
        let mut points = Vec::new();
        let mut sigma = Vec::new();
        let mut arc = Vec::new();
        for (i, rec) in reader.records().enumerate() {
            let rec = rec.map_err(|e| bad(format!("row {}: {e}", i + 1)))?;
            let number = |c: usize| -> Result<f64, EstimateError> {
                let field = rec.get(c).ok_or_else(|| bad(format!("row {}: missing column {}", i + 1, name(c))))?;
                field
                    .trim()
                    .parse::<f64>()
                    .map_err(|_| bad(format!("row {}: `{field}` in column {} is not a number", i + 1, name(c))))
            };
            let mut v = [0.0; 3];
            for (slot, col) in v.iter_mut().zip(cols) {
                if let Some(c) = col {
                    *slot = number(c)?;
                }
            }
            points.push(Vector3::from(v));
            if let Some(c) = sigma_col {
                sigma.push(number(c)?);
            }
            if let Some(c) = s_col {
                arc.push(number(c)?);
            }
            if points.len() > crate::limits::MAX_POINTS {
                let e = crate::limits::check_points("the number of points", points.len());
                return Err(bad(e.err().map(|e| e.to_string()).unwrap_or_default()));
            }
        }
        let mut out = Self::build(points, s_col.map(|_| arc.as_slice()), length_m, &source)?;
        out.plane = plane;
        if sigma_col.is_some() {
            out = out.with_sigma_m(&sigma, length_m, &source)?;
        }
        Ok(out)
    }

    /// Checks of the shape before a fit, each in O(N_p): an exactly straight (unbent,
    /// noise-free) rod, which carries no transverse load to estimate (skipped with
    /// `straight_ok`), and, for a rod that is straight at rest with a free tip
    /// (`free_straight_rod`), points given tip first.
    ///
    /// Tip first: a clamped rod with a free tip has m(L) = 0, and the moment at s is that of
    /// the loads beyond s, whose lever arms are at most L − s, so the rod bends least near the
    /// tip: over the bundled cases the last two joints of [`end_turns_rad`] turn by at most
    /// 0.07 rad, the first two by up to 0.56. A single load at the tip (curvature ∝ L − s)
    /// gives T = 5.7 T'. The check refuses T' > 1.5 T + margin, so it errs towards accepting:
    /// it misses reversed points whose clamp end barely bends (e.g. the paper's Fig. 5, whose
    /// three loads nearly cancel at the clamp).
    pub fn check_shape(
        &self,
        origin: &str,
        length_m: f64,
        free_straight_rod: bool,
        straight_ok: bool,
    ) -> Result<(), EstimateError> {
        let p = &self.points_m;
        let n = p.len();
        let bad = |reason: String| EstimateError::BadPoints { origin: origin.to_string(), reason };
        let (first, last) = (p[0], p[n - 1]);
        let axis = last - first;
        let deviation = if axis.norm() > 0.0 {
            let u = axis.normalize();
            p.iter().map(|q| (q - first - u * (q - first).dot(&u)).norm()).fold(0.0, f64::max)
        } else {
            f64::INFINITY
        };
        if !straight_ok && deviation <= 1e-9 * length_m {
            return Err(EstimateError::NoiseFreeStraight { origin: origin.to_string(), deviation_m: deviation });
        }
        if !free_straight_rod || n < 2 * TURN_CHORDS + 1 {
            return Ok(());
        }
        let (base_turn, tip_turn, margin) = end_turns_rad(p);
        if tip_turn > 1.5 * base_turn + margin {
            return Err(bad(format!(
                "the points look tip-first: reverse them. The rod turns by {tip_turn:.3} rad near the last points \
                 but {base_turn:.3} rad near the first, and a clamped rod with a free tip bends most \
                 near the clamp; the first row must be the point at the clamp"
            )));
        }
        Ok(())
    }

    /// Number of points N_p.
    pub fn len(&self) -> usize {
        self.points_m.len()
    }

    /// Always false: a validated set has at least [`MIN_POINTS`].
    pub fn is_empty(&self) -> bool {
        self.points_m.is_empty()
    }

    /// Nominal spacing h = S/(K − 1) of the K slots over the covered arc S \[m\] (S = L
    /// unless the tip is missing); for unevenly spaced points, or measured arc lengths, the
    /// smallest gap between their nominal arc lengths, so that the offsets ± h/2 keep them in
    /// order.
    pub fn spacing_m(&self, length_m: f64) -> f64 {
        if let Some(g) = &self.given_s_m {
            return min_gap(g);
        }
        let end = self.covered_m.unwrap_or(length_m);
        match self.chord_fraction.as_ref().filter(|c| c.len() == self.len()) {
            Some(c) => c.windows(2).map(|w| (w[1] - w[0]) * end).fold(f64::INFINITY, f64::min),
            None => end / (self.slot_count() - 1) as f64,
        }
    }

    /// Nominal arc lengths s_i* \[m\]: the measured ones when given
    /// ([`ObservedPoints::with_arc_lengths`]); else k_i h on the even slots (the last slot at S
    /// exactly), or the chord fractions times S for unevenly spaced points.
    pub fn nominal_s_m(&self, length_m: f64) -> Vec<f64> {
        if let Some(g) = &self.given_s_m {
            return g.clone();
        }
        let k = self.slot_count();
        let end = self.covered_m.unwrap_or(length_m);
        if let Some(c) = self.chord_fraction.as_ref().filter(|c| c.len() == self.len()) {
            return c.iter().map(|f| f * end).collect();
        }
        let h = self.spacing_m(length_m);
        (0..self.len()).map(|i| self.slot_of(i)).map(|j| if j + 1 == k { end } else { j as f64 * h }).collect()
    }

    /// The number of slots K: the rows read (the points, unless some were dropped).
    fn slot_count(&self) -> usize {
        if self.slot.len() == self.len() { self.slots } else { self.len() }
    }

    /// The slot of point i (i itself when the points were changed after [`ObservedPoints::new`]).
    fn slot_of(&self, i: usize) -> usize {
        if self.slot.len() == self.len() { self.slot[i] } else { i }
    }
}

/// Neighbours of each point in the outlier test's cubic.
const CUBIC_NEIGHBOURS: usize = 6;

/// The deviation of point j from the cubic (in the slot index) through its
/// [`CUBIC_NEIGHBOURS`] nearest neighbours, and the cubic's prediction variance factor c_j at
/// it (module doc of [`ObservedPoints::drop_outliers`]). None when the fit is singular.
/// `n` points, read through `pt` and `slot` by index (only the few around j are read).
fn cubic_deviation(
    n: usize,
    pt: impl Fn(usize) -> Vector3<f64>,
    slot: impl Fn(usize) -> f64,
    j: usize,
) -> Option<(Vector3<f64>, f64)> {
    let lo = j.saturating_sub(CUBIC_NEIGHBOURS / 2).min(n - CUBIC_NEIGHBOURS - 1);
    let mut xtx = nalgebra::Matrix4::<f64>::zeros();
    let mut xty = nalgebra::Matrix4x3::<f64>::zeros();
    let sj = slot(j);
    for i in (lo..=lo + CUBIC_NEIGHBOURS).filter(|&i| i != j) {
        let t = (slot(i) - sj) / CUBIC_NEIGHBOURS as f64;
        let x = nalgebra::Vector4::new(1.0, t, t * t, t * t * t);
        xtx += x * x.transpose();
        xty += x * pt(i).transpose();
    }
    let inv = xtx.try_inverse()?;
    let coef = inv * xty;
    let predicted = Vector3::new(coef[(0, 0)], coef[(0, 1)], coef[(0, 2)]);
    Some((pt(j) - predicted, inv[(0, 0)]))
}

/// The arc length through the points \[m\]: [`arc_span_m`]'s chords, each lengthened by the arc
/// of the circle that turns by the mean angle φ at its two ends, c (1 + φ²/24) (the chord of an
/// arc of curvature κ is short by κ²c³/24, φ ≈ κ c), so that a short span means a missing tip
/// and not a bent rod.
pub fn covered_arc_m(points_m: &[Vector3<f64>]) -> f64 {
    let n = points_m.len();
    if n < 2 {
        return 0.0;
    }
    let chords = (n - 1).min(20);
    let idx = |k: usize| (k * (n - 1) + chords / 2) / chords;
    let c: Vec<Vector3<f64>> = (0..chords).map(|k| points_m[idx(k + 1)] - points_m[idx(k)]).collect();
    let turn = |a: usize, b: usize| c[a].angle(&c[b]);
    (0..chords)
        .map(|k| {
            let ends: Vec<f64> = [k.checked_sub(1).map(|a| turn(a, k)), (k + 1 < chords).then(|| turn(k, k + 1))]
                .into_iter()
                .flatten()
                .collect();
            let phi = if ends.is_empty() { 0.0 } else { ends.iter().sum::<f64>() / ends.len() as f64 };
            c[k].norm() * (1.0 + phi * phi / 24.0)
        })
        .sum()
}

/// Chords of the turning test of [`ObservedPoints::check_shape`].
const TURN_CHORDS: usize = 10;

/// The turning of the rod at its two ends: the points are cut by index into 10 chords
/// (c ≈ L/10 each), and T sums the angles between consecutive chords at the two joints
/// nearest the first point (s ≈ 0.1 L and 0.2 L), T' at the two nearest the last (0.8 L,
/// 0.9 L). Returns (T, T', margin): a joint's angle has a noise floor of about 2.5 σ/c (σ
/// from [`noise_sd_m`]), so T' − 1.5 T of pure noise is about −2.5 ± 3 σ/c; the margin is
/// 8 σ/c.
pub fn end_turns_rad(p: &[Vector3<f64>]) -> (f64, f64, f64) {
    let j = joint_angles_rad(p);
    let Some(&c) = chord_lengths_m(p).iter().min_by(|a, b| a.total_cmp(b)) else { return (0.0, 0.0, 0.0) };
    let k = j.len();
    (j[0] + j[1], j[k - 2] + j[k - 1], 8.0 * noise_sd_m(p) / c)
}

/// The angles between consecutive chords of the turning test, base to tip \[rad\] (empty
/// under 21 points).
pub fn joint_angles_rad(p: &[Vector3<f64>]) -> Vec<f64> {
    let n = p.len();
    if n < 2 * TURN_CHORDS + 1 {
        return Vec::new();
    }
    let idx = |k: usize| (k * (n - 1) + TURN_CHORDS / 2) / TURN_CHORDS;
    let chord = |k: usize| p[idx(k + 1)] - p[idx(k)];
    (0..TURN_CHORDS - 1).map(|j| chord(j).angle(&chord(j + 1))).collect()
}

/// The chord lengths of the turning test \[m\].
fn chord_lengths_m(p: &[Vector3<f64>]) -> Vec<f64> {
    let n = p.len();
    if n < 2 * TURN_CHORDS + 1 {
        return Vec::new();
    }
    let idx = |k: usize| (k * (n - 1) + TURN_CHORDS / 2) / TURN_CHORDS;
    (0..TURN_CHORDS).map(|k| (p[idx(k + 1)] - p[idx(k)]).norm()).collect()
}

/// The noise sd per coordinate \[m\] from the fourth differences
/// Δ⁴p_i = p_{i−2} − 4 p_{i−1} + 6 p_i − 4 p_{i+1} + p_{i+2}, whose variance is 70 σ² per
/// coordinate for white noise; a smooth rod adds only h⁴ times the fourth derivative (at a
/// point load's kink, h³ times the jump of κ'). Only the part normal to the local chord
/// counts: the points' jitter along the rod (their unknown arc lengths) is not noise here.
pub fn noise_sd_m(p: &[Vector3<f64>]) -> f64 {
    let d4: Vec<f64> = p
        .windows(5)
        .map(|w| {
            let d = w[0] - w[1] * 4.0 + w[2] * 6.0 - w[3] * 4.0 + w[4];
            let t = (w[4] - w[0]).try_normalize(0.0).unwrap_or_else(Vector3::zeros);
            (d - t * t.dot(&d)).norm_squared()
        })
        .collect();
    if d4.is_empty() {
        return 0.0;
    }
    // Two coordinates normal to the rod: 70 σ² each.
    (d4.iter().sum::<f64>() / d4.len() as f64 / 140.0).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A quarter circle of radius 0.2/(π/2) sampled at 98 points: the span is the arc.
    #[test]
    fn arc_span_is_the_arc_length() {
        let l = 0.2;
        let r = l / std::f64::consts::FRAC_PI_2;
        let pts: Vec<Vector3<f64>> = (0..98)
            .map(|i| {
                let t = i as f64 / 97.0 * std::f64::consts::FRAC_PI_2;
                Vector3::new(r * (1.0 - t.cos()), 0.0, r * t.sin())
            })
            .collect();
        let span = arc_span_m(&pts);
        assert!((span - l).abs() < 2e-3 * l, "span {span}");
        // The circle correction: the chords' shortfall κ²c³/24 is gone to O(φ⁴).
        let covered = covered_arc_m(&pts);
        assert!((covered - l).abs() < 1e-5 * l, "covered {covered}");
    }

    /// `n` points on a quarter circle of arc 0.3 m at arc lengths `s(i)`, with white noise of sd
    /// `sd` per coordinate.
    fn arc_points(n: usize, sd: f64, seed: u64, s: impl Fn(usize) -> f64) -> Vec<Vector3<f64>> {
        use rand::SeedableRng;
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, sd).expect("sd");
        let r = 0.3 / std::f64::consts::FRAC_PI_2;
        (0..n)
            .map(|i| {
                let t = s(i) / r;
                let e = Vector3::new(noise.sample(&mut rng), noise.sample(&mut rng), noise.sample(&mut rng));
                Vector3::new(r * (1.0 - t.cos()), 0.0, r * t.sin()) + e
            })
            .collect()
    }

    /// Three outliers of 1 mm among 134 points with 0.05 mm noise are the rows dropped, and
    /// clean points lose none at the test's 1 % rate (at most 4 sets of 100: the binomial
    /// tail at 1e-3).
    #[test]
    fn outliers_are_dropped_and_clean_points_kept() {
        let h = 0.3 / 133.0;
        let mut p = arc_points(134, 5e-5, 1, |i| i as f64 * h);
        for (k, i) in [17usize, 60, 111].iter().enumerate() {
            p[*i] += Vector3::new([1e-3, -1e-3, 0.0][k], [0.0, 0.0, 1e-3][k], 0.0);
        }
        let o = ObservedPoints::new(p, 0.3, "test").expect("points");
        assert_eq!(o.dropped(), &[17, 60, 111]);
        assert_eq!(o.len(), 131);
        let nominal = o.nominal_s_m(0.3);
        assert!((nominal[17] - 18.0 * h).abs() < 1e-12, "the slots after a dropped point keep their place");
        let lost = (0..100)
            .filter(|&seed| {
                let clean = arc_points(134, 8e-5, 100 + seed, |i| i as f64 * h);
                !ObservedPoints::new(clean, 0.3, "test").expect("points").dropped().is_empty()
            })
            .count();
        assert!(lost <= 4, "{lost} of 100 clean sets lost a point");
    }

    /// The last 4 % missing: the nominal arc lengths cover the span; the whole rod: they
    /// cover L exactly, evenly.
    #[test]
    fn a_missing_tip_shortens_the_nominal_arc() {
        let h = 0.3 / 133.0;
        let full = ObservedPoints::new(arc_points(134, 5e-5, 2, |i| i as f64 * h), 0.3, "t").expect("points");
        assert_eq!(full.covered_m(), None);
        assert!(!full.is_uneven());
        assert!((full.nominal_s_m(0.3)[133] - 0.3).abs() < 1e-15);
        let part = ObservedPoints::new(arc_points(129, 5e-5, 2, |i| i as f64 * h), 0.3, "t").expect("points");
        let c = part.covered_m().expect("a missing tip");
        assert!((c - 128.0 * h).abs() < 5e-4 * 0.3, "covered {c} m for {}", 128.0 * h);
        assert!((part.spacing_m(0.3) - c / 128.0).abs() < 1e-15);
    }

    /// Spacing growing linearly to twice its first value: the nominal arc lengths come from the
    /// chords, each within a tenth of the mean spacing of the truth.
    #[test]
    fn uneven_points_take_their_arc_lengths_from_the_chords() {
        let n = 134;
        // Gaps a (1 + k/(n − 2)), k = 0 … n − 2, summing to L.
        let a = 0.3 / ((n - 1) as f64 * 1.5);
        let s = |i: usize| (0..i).map(|k| a * (1.0 + k as f64 / (n - 2) as f64)).sum::<f64>();
        let o = ObservedPoints::new(arc_points(n, 5e-5, 3, s), 0.3, "t").expect("points");
        assert!(o.is_uneven());
        let h = 0.3 / (n - 1) as f64;
        for (i, x) in o.nominal_s_m(0.3).iter().enumerate() {
            assert!((x - s(i)).abs() < 0.1 * h, "point {i}: {x} vs {}", s(i));
        }
        assert!(o.spacing_m(0.3) < 1.05 * a, "the smallest gap keeps the offsets in order");
    }
}
