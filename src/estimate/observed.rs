//! Observed shape points read from `POINTS.csv` (`x_m,y_m,z_m`, ordered base to tip), checked.

use std::path::Path;

use nalgebra::Vector3;

use crate::error::EstimateError;

/// The data d_i of eq. (1) and the nominal arc lengths s_i* = i h, h = L/(N_p − 1).
#[derive(Debug, Clone, PartialEq)]
pub struct ObservedPoints {
    /// Points d_i \[m\].
    pub points_m: Vec<Vector3<f64>>,
}

/// The fewest points a fit accepts.
pub const MIN_POINTS: usize = 8;

impl ObservedPoints {
    /// Validated points for a rod of length `length_m`: enough of them, finite, distinct and
    /// ordered along the rod, and in metres.
    pub fn new(points_m: Vec<Vector3<f64>>, length_m: f64, source: &str) -> Result<Self, EstimateError> {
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
        if polyline > 20.0 * length_m {
            return Err(bad(format!(
                "the points span a path of {polyline:.4} m but the rod is {length_m} m long: \
                 are they in millimetres? Coordinates must be in metres"
            )));
        }
        if polyline > 3.0 * length_m {
            return Err(bad(format!(
                "the polyline through the points is {polyline:.4} m long, {:.1} times the rod length: \
                 the points are not ordered base to tip, or belong to another rod",
                polyline / length_m
            )));
        }
        // Ordered along the rod: no step may be much longer than the nominal spacing.
        let h = length_m / (points_m.len() - 1) as f64;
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
        Ok(Self { points_m })
    }

    /// Read `x_m,y_m,z_m` rows from a CSV file.
    pub fn from_csv(path: &Path, length_m: f64) -> Result<Self, EstimateError> {
        let source = path.display().to_string();
        let bad = |reason: String| EstimateError::BadPoints { origin: source.clone(), reason };
        let mut reader = csv::Reader::from_path(path).map_err(|e| bad(e.to_string()))?;
        let headers = reader.headers().map_err(|e| bad(e.to_string()))?.clone();
        let expected = ["x_m", "y_m", "z_m"];
        if headers.iter().take(3).ne(expected) {
            return Err(bad(format!(
                "header is `{}`; expected `x_m,y_m,z_m` (coordinates in metres)",
                headers.iter().collect::<Vec<_>>().join(",")
            )));
        }
        let mut points = Vec::new();
        for (i, rec) in reader.records().enumerate() {
            let rec = rec.map_err(|e| bad(format!("row {}: {e}", i + 1)))?;
            let mut v = [0.0; 3];
            for (c, slot) in v.iter_mut().enumerate() {
                let field = rec.get(c).ok_or_else(|| bad(format!("row {}: missing column {}", i + 1, expected[c])))?;
                *slot = field
                    .trim()
                    .parse::<f64>()
                    .map_err(|_| bad(format!("row {}: `{field}` in column {} is not a number", i + 1, expected[c])))?;
            }
            points.push(Vector3::from(v));
        }
        Self::new(points, length_m, &source)
    }

    /// Number of points N_p.
    pub fn len(&self) -> usize {
        self.points_m.len()
    }

    /// Always false: a validated set has at least [`MIN_POINTS`].
    pub fn is_empty(&self) -> bool {
        self.points_m.is_empty()
    }

    /// Nominal spacing h = L/(N_p − 1) \[m\].
    pub fn spacing_m(&self, length_m: f64) -> f64 {
        length_m / (self.len() - 1) as f64
    }

    /// Nominal arc lengths s_i* \[m\].
    pub fn nominal_s_m(&self, length_m: f64) -> Vec<f64> {
        let n = self.len();
        (0..n).map(|i| if i + 1 == n { length_m } else { i as f64 * self.spacing_m(length_m) }).collect()
    }
}
