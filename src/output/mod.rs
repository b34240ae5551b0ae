//! Writers of result files: `shape.csv`, `truth.json`, `points.csv`, `points_truth.csv`, and
//! the JSON of an estimate. The only code that knows their layout.
//!
//! `shape.csv`: `s_m,x_m,y_m,z_m,nx_n,ny_n,nz_n,mx_nm,my_nm,mz_nm,qw,qx,qy,qz`, one row per
//! output arc length; n and m are global-frame internal force and moment (left limits at
//! point loads), `q` is the material frame R(s) as a unit quaternion (scalar first).
//!
//! - `files`: the CSV files (`shape.csv`, `points.csv`, `points_truth.csv`);
//! - `truth`: `truth.json`;
//! - `estimate`: a sliding-Dirac estimate's JSON and the parts every estimate's JSON shares;
//! - `fourier`: a Fourier estimate's JSON;
//! - `lobes`: which loads an estimate reports (significant lobes, summary lines);
//! - `track`: `rodload track`'s `track.csv` and JSON lines;
//! - `profile`: the fitted rod's n(s), m(s) and bending stress (`profile`, `--profile`).
//!
//! The pictures (`shape.png`, the estimate panels) are built in `report::pictures`, re-exported
//! here under their former paths.

use nalgebra::Vector3;
use serde::Serialize;

mod estimate;
mod files;
mod fourier;
mod lobes;
mod profile;
mod track;
mod truth;

pub use crate::report::pictures::{fitted_picture, shape_picture};
pub use estimate::{EstimateSummary, at_bound, estimate_json};
pub use files::{write_points_csv, write_points_truth_csv, write_points_with_arc_csv, write_shape_csv, write_xyz_csv};
pub use fourier::{FourierSummary, fourier_json};
pub use lobes::{
    SIGNIFICANT_FRACTION, SIGNIFICANT_Z, dirac_load_lines, fourier_load_lines, lobe_s_sd_m, lobe_sd_n,
    significant_lobes,
};
pub use profile::{PROFILE_HEADER, PROFILE_INTERVALS, Profile, ProfileRow};
pub use track::{FRAMES_TRUTH_HEADER, SequenceWriter, TRACK_CSV_HEADER, start_name, track_csv_rows, track_json_line};
pub use truth::{truth_json, write_truth_json};

type V3 = [f64; 3];

fn arr(v: &Vector3<f64>) -> V3 {
    [v.x, v.y, v.z]
}

/// A force and its magnitude (`resultant` of `truth.json` and of an estimate).
#[derive(Serialize)]
struct ForceJson {
    force_n: V3,
    magnitude_n: f64,
}
