//! `POINTS.csv` read into [`ObservedPoints`] (module docs of [`super`]).

use std::path::Path;

use nalgebra::Vector3;

use super::{ObservedPoints, PlaneAssumed};
use crate::error::EstimateError;

impl ObservedPoints {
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
}
