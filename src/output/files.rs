//! The CSV result files: `shape.csv`, `points.csv`, `points_truth.csv`.

use std::path::Path;

use crate::error::OutputError;
use crate::math::so3;
use crate::observe::Observation;
use crate::rod::RodState;

/// Write the sampled shape as CSV.
pub fn write_shape_csv(path: &Path, shape: &[RodState]) -> Result<(), OutputError> {
    let csv_err = |source| OutputError::Csv { path: path.to_path_buf(), source };
    let mut w = csv::Writer::from_path(path).map_err(csv_err)?;
    w.write_record([
        "s_m", "x_m", "y_m", "z_m", "nx_n", "ny_n", "nz_n", "mx_nm", "my_nm", "mz_nm", "qw", "qx", "qy", "qz",
    ])
    .map_err(csv_err)?;
    for st in shape {
        let q = so3::matrix_to_quat(&st.r);
        let row: Vec<String> = [st.s_m]
            .iter()
            .chain(st.p_m.iter())
            .chain(st.n_n.iter())
            .chain(st.m_nm.iter())
            .chain(q.iter())
            .map(|v| format!("{v:.12e}"))
            .collect();
        w.write_record(&row).map_err(csv_err)?;
    }
    w.flush().map_err(|source| OutputError::Io { path: path.to_path_buf(), source })
}

/// `points.csv`: the observed points, `x_m,y_m,z_m`, ordered base to tip, and `s_m` when the
/// sensor measured their arc lengths (a photographed scenario's extraction).
pub fn write_points_csv(path: &Path, obs: &Observation) -> Result<(), OutputError> {
    match &obs.measured_s_m {
        Some(s) => write_points_with_arc_csv(path, &obs.points_m, s),
        None => write_xyz_csv(path, &obs.points_m),
    }
}

/// `points_truth.csv`: what lies behind each observed point (for scoring only):
/// `nominal_s_m,s_m,x_m,y_m,z_m,outlier` with the noise-free position at the true arc length.
pub fn write_points_truth_csv(path: &Path, obs: &Observation) -> Result<(), OutputError> {
    let csv_err = |source| OutputError::Csv { path: path.to_path_buf(), source };
    let mut w = csv::Writer::from_path(path).map_err(csv_err)?;
    w.write_record(["nominal_s_m", "s_m", "x_m", "y_m", "z_m", "outlier"]).map_err(csv_err)?;
    for i in 0..obs.points_m.len() {
        let p = &obs.clean_m[i];
        let row = [obs.nominal_s_m[i], obs.true_s_m[i], p.x, p.y, p.z].map(|v| format!("{v:.12e}"));
        w.write_record(row.iter().map(String::as_str).chain([if obs.outlier[i] { "1" } else { "0" }]))
            .map_err(csv_err)?;
    }
    w.flush().map_err(|source| OutputError::Io { path: path.to_path_buf(), source })
}

/// `points.csv` from positions alone (`x_m,y_m,z_m`): the true centreline `rodload render
/// --truth-out` drew.
pub fn write_xyz_csv(path: &Path, points_m: &[nalgebra::Vector3<f64>]) -> Result<(), OutputError> {
    write_number_rows(path, &["x_m", "y_m", "z_m"], points_m.iter().map(|p| p.as_slice().to_vec()))
}

/// `x_m,y_m,z_m,s_m`: the points `rodload extract` found, with each one's arc length from the
/// clamp as measured along the extracted curve (which `estimate` reads).
pub fn write_points_with_arc_csv(
    path: &Path,
    points_m: &[nalgebra::Vector3<f64>],
    s_m: &[f64],
) -> Result<(), OutputError> {
    let rows = points_m.iter().zip(s_m).map(|(p, s)| vec![p.x, p.y, p.z, *s]);
    write_number_rows(path, &["x_m", "y_m", "z_m", "s_m"], rows)
}

/// A CSV of `header` and rows of numbers (`{:.12e}`).
fn write_number_rows(path: &Path, header: &[&str], rows: impl Iterator<Item = Vec<f64>>) -> Result<(), OutputError> {
    let csv_err = |source| OutputError::Csv { path: path.to_path_buf(), source };
    let mut w = csv::Writer::from_path(path).map_err(csv_err)?;
    w.write_record(header).map_err(csv_err)?;
    for row in rows {
        w.write_record(row.iter().map(|v| format!("{v:.12e}"))).map_err(csv_err)?;
    }
    w.flush().map_err(|source| OutputError::Io { path: path.to_path_buf(), source })
}
