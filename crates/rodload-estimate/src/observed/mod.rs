//! Observed shape points read from `POINTS.csv` (`x_m,y_m,z_m`, ordered base to tip), checked.
//!
//! The CSV's header names its columns. Three coordinates, `x_m,y_m,z_m`, or two for points in
//! a coordinate plane that contains the rod's axis (+z at the nominal clamp): `x_m,z_m` (the
//! x–z plane, y = 0) or `y_m,z_m` (x = 0) ([`PlaneAssumed`]). An optional `sigma_m` column
//! gives each point's 1-σ noise per coordinate \[m\] ([`ObservedPoints::weights`]); an
//! optional `s_m` column, anywhere after the coordinates, each point's measured arc length
//! from the clamp \[m\] ([`ObservedPoints::with_arc_lengths`]). Other columns are ignored.

mod checks;
mod csv;
mod outliers;
mod shape;

use nalgebra::Vector3;

use crate::error::EstimateError;
use crate::noise::NoiseEstimate;

use self::checks::{check_arc_lengths, check_points, check_span, min_gap};

pub use self::checks::arc_span_m;
pub use self::shape::{covered_arc_m, end_turns_rad, joint_angles_rad};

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
    /// A known noise per coordinate (1-σ) \[m\] ([`ObservedPoints::with_noise_sd_m`]).
    known_noise_sd_m: Option<f64>,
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

    /// [`ObservedPoints::new`] or [`ObservedPoints::with_arc_lengths`]: the points checked
    /// ([`check_points`], [`check_span`]), the outliers dropped, then the coverage and the
    /// spacing measured.
    fn build(
        points_m: Vec<Vector3<f64>>,
        given_s: Option<&[f64]>,
        length_m: f64,
        source: &str,
    ) -> Result<Self, EstimateError> {
        let bad = |reason: String| EstimateError::BadPoints { origin: source.to_string(), reason };
        let span = check_points(&points_m, length_m).map_err(bad)?;
        let given_s = match given_s {
            Some(g) => Some(check_arc_lengths(g, points_m.len(), span, length_m).map_err(bad)?),
            None => None,
        };
        check_span(span, length_m, given_s.is_some()).map_err(bad)?;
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
            known_noise_sd_m: None,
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
        let (a, b) = self.chord_range_m(length_m);
        let h = self.spacing_m(length_m);
        let even = self.nominal_s_m(length_m);
        let far = c.iter().zip(&even).any(|(f, e)| (a + f * (b - a) - e).abs() > 0.5 * h);
        far.then_some(c)
    }

    /// The even-slot arc lengths of the first and the last kept point \[m\]: the range the
    /// chord fractions of an uneven density are laid on. (0, S) unless an end point was
    /// dropped as an outlier: a dropped tip leaves the last kept point at its own slot, short
    /// of S, not stretched to it.
    fn chord_range_m(&self, length_m: f64) -> (f64, f64) {
        let end = self.covered_m.unwrap_or(length_m);
        let k = self.slot_count();
        let h = end / (k - 1) as f64;
        let at = |j: usize| if j + 1 == k { end } else { j as f64 * h };
        (at(self.slot_of(0)), at(self.slot_of(self.len() - 1)))
    }

    /// Whether the nominal arc lengths come from the points' chords (an uneven density)
    /// rather than even slots.
    pub fn is_uneven(&self) -> bool {
        self.chord_fraction.is_some()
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
        if self.known_noise_sd_m.is_some() {
            return Err(bad("a `sigma_m` column and a known noise: give one".to_string()));
        }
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

    /// The same points with a known noise: each coordinate's 1-σ `sd_m` \[m\] (a sensor's
    /// specification), which the count test, the adequacy test and the loads' σ then use in
    /// place of the estimate from the points ([`ObservedPoints::noise`]). Refused with a
    /// `sigma_m` column (whose σ_i are relative weights).
    pub fn with_noise_sd_m(mut self, sd_m: f64, length_m: f64, source: &str) -> Result<Self, EstimateError> {
        let bad = |reason: String| EstimateError::BadPoints { origin: source.to_string(), reason };
        if !(sd_m.is_finite() && sd_m > 0.0) {
            return Err(bad(format!("a known noise of {sd_m} m: it must be a positive, finite 1-σ in metres")));
        }
        if sd_m > 0.1 * length_m {
            return Err(bad(format!(
                "a known noise of {sd_m} m is over a tenth of the rod's length ({length_m} m): is it in millimetres? \
                 It is each coordinate's 1-σ in metres"
            )));
        }
        if self.sigma_m.is_some() {
            return Err(bad(
                "the points have a `sigma_m` column and a known noise: give one (the column's σ are relative weights)"
                    .to_string(),
            ));
        }
        self.known_noise_sd_m = Some(sd_m);
        Ok(self)
    }

    /// The known noise per coordinate \[m\], if given ([`ObservedPoints::with_noise_sd_m`]).
    pub fn known_noise_sd_m(&self) -> Option<f64> {
        self.known_noise_sd_m
    }

    /// The noise of the points: the known one ([`NoiseEstimate::known`]; planar when the points
    /// were read in a plane or lie in one, their out-of-plane estimate zero) or else the
    /// estimate from their fourth differences ([`NoiseEstimate::from_points`]).
    pub fn noise(&self) -> NoiseEstimate {
        let estimate = NoiseEstimate::from_points(&self.points_m);
        match self.known_noise_sd_m {
            Some(sd) => {
                let planar = self.plane.is_some() || estimate.var_m2[0] <= 1e-12 * estimate.var_m2[1];
                NoiseEstimate::known(sd, planar, self.len())
            }
            None => estimate,
        }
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
            Some(c) => {
                let (a, b) = self.chord_range_m(length_m);
                c.windows(2).map(|w| (w[1] - w[0]) * (b - a)).fold(f64::INFINITY, f64::min)
            }
            None => end / (self.slot_count() - 1) as f64,
        }
    }

    /// Nominal arc lengths s_i* \[m\]: the measured ones when given
    /// ([`ObservedPoints::with_arc_lengths`]); else k_i h on the even slots (the last slot at S
    /// exactly), or for unevenly spaced points the chord fractions laid on the kept points'
    /// range of slots (0 to S unless an end point was dropped: `chord_range_m`).
    pub fn nominal_s_m(&self, length_m: f64) -> Vec<f64> {
        if let Some(g) = &self.given_s_m {
            return g.clone();
        }
        let k = self.slot_count();
        let end = self.covered_m.unwrap_or(length_m);
        if let Some(c) = self.chord_fraction.as_ref().filter(|c| c.len() == self.len()) {
            let (a, b) = self.chord_range_m(length_m);
            return c.iter().map(|f| a + f * (b - a)).collect();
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

#[cfg(test)]
mod tests {
    use super::*;

    /// Few noisy points (21 of a 0.3 m arc, 3 mm per normal component): their chords are 7 %
    /// longer than the arc (10 % on a robot of 0.27 m: refused); less the noise's expected
    /// lengthening (checks::noise_stretch_m) the span is the arc within 1.5 % on average
    /// over 40 draws (the noise estimate's scatter: about 12 dof per draw), and every draw is accepted.
    #[test]
    fn the_span_check_allows_for_the_noise_of_few_points() {
        let (mut raw, mut corrected) = (0.0, 0.0);
        for seed in 0..40 {
            let pts = crate::noise::tests::noisy_arc(21, [3e-3, 3e-3], seed);
            raw += arc_span_m(&pts) / 40.0;
            let span = checks::check_points(&pts, 0.3).expect("accepted");
            corrected += span / 40.0;
            assert!(checks::check_span(span, 0.3, false).is_ok(), "seed {seed}: {span}");
        }
        assert!(raw > 1.05 * 0.3, "raw {raw}");
        assert!((corrected - 0.3).abs() < 0.015 * 0.3, "corrected {corrected}");
    }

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

    /// An outlier at the tip is dropped and the kept points keep their places: evenly spaced,
    /// the last kept point at its own slot (132 h), not stretched to L (the points are then
    /// even, not taken for an uneven density); unevenly spaced, the chords are laid on the
    /// kept points' range, each within a tenth of a spacing of the truth.
    #[test]
    fn a_dropped_tip_leaves_the_kept_points_at_their_slots() {
        let n = 134;
        let h = 0.3 / (n - 1) as f64;
        let mut even = arc_points(n, 5e-5, 4, |i| i as f64 * h);
        even[n - 1] += Vector3::new(0.0, 0.0, 2e-3);
        let o = ObservedPoints::new(even, 0.3, "t").expect("points");
        assert_eq!(o.dropped(), &[n - 1]);
        assert!(!o.is_uneven(), "a dropped tip is not an uneven density");
        let nominal = o.nominal_s_m(0.3);
        assert!((nominal[n - 2] - (n - 2) as f64 * h).abs() < 1e-12, "{} vs {}", nominal[n - 2], (n - 2) as f64 * h);
        let a = 0.3 / ((n - 1) as f64 * 1.5);
        let s = |i: usize| (0..i).map(|k| a * (1.0 + k as f64 / (n - 2) as f64)).sum::<f64>();
        let mut uneven = arc_points(n, 5e-5, 5, s);
        uneven[n - 1] += Vector3::new(0.0, 0.0, 2e-3);
        let o = ObservedPoints::new(uneven, 0.3, "t").expect("points");
        assert_eq!(o.dropped(), &[n - 1]);
        assert!(o.is_uneven());
        for (i, x) in o.nominal_s_m(0.3).iter().enumerate() {
            assert!((x - s(i)).abs() < 0.1 * h, "point {i}: {x} vs {}", s(i));
        }
    }
}
