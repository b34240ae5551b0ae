//! The fitted rod's internal loads along its length: the internal force n(s), the internal
//! moment m(s) and the largest bending stress over the cross-section's surface, for the JSON's
//! `profile` and `estimate --profile out.csv`. "Where is my wire most stressed?"
//!
//! The rod is integrated once more from the fitted clamp with the fitted base wrench
//! (n(0), m(0) of the evaluation) under the fitted loads plus the known ones, on the fit's own
//! integrator, and sampled at [`PROFILE_INTERVALS`] + 1 equally spaced arc lengths from the
//! clamp to the tip. n and m are global-frame resultants of the material beyond s acting on
//! the part before it (the state of the Cosserat equations, `rod::state`); at a point force the
//! sample is the left limit (n jumps by −F there; m is continuous). The bending moment is the
//! part of m normal to the rod's axis, (m·d₁, m·d₂) in the material frame, and the stress its
//! beam-theory surface peak ([`crate::rod::Section::bending_stress_pa`]: M c / I for a circle).
//! Axial force and torsion are in n and m, not in the stress column.
//!
//! CSV (`--profile`): `s_m,x_m,y_m,z_m,n_x_n,n_y_n,n_z_n,m_x_nm,m_y_nm,m_z_nm,bending_moment_nm,bending_stress_pa`.

use std::path::Path;

use nalgebra::Vector3;
use serde::Serialize;

use super::{V3, arr};
use crate::error::{OutputError, SolveError};
use crate::estimate::ParamLayout;
use crate::estimate::{Evaluation, FitParams, FitProblem};

/// The profile samples the rod at this many equal intervals (so L/200 apart: 1 mm on the
/// paper's 0.2 m wire).
pub const PROFILE_INTERVALS: usize = 200;

/// The CSV header of `--profile`.
pub const PROFILE_HEADER: [&str; 12] = [
    "s_m",
    "x_m",
    "y_m",
    "z_m",
    "n_x_n",
    "n_y_n",
    "n_z_n",
    "m_x_nm",
    "m_y_nm",
    "m_z_nm",
    "bending_moment_nm",
    "bending_stress_pa",
];

/// One sample of the profile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ProfileRow {
    /// Arc length from the clamp \[m\].
    pub s_m: f64,
    /// Centreline position, global \[m\].
    #[serde(serialize_with = "ser_v3")]
    pub position_m: Vector3<f64>,
    /// Internal force n(s), global \[N\].
    #[serde(serialize_with = "ser_v3")]
    pub force_n: Vector3<f64>,
    /// Internal moment m(s), global \[N·m\].
    #[serde(serialize_with = "ser_v3")]
    pub moment_nm: Vector3<f64>,
    /// |m normal to the axis| \[N·m\].
    pub bending_moment_nm: f64,
    /// The largest bending stress over the surface \[Pa\].
    pub bending_stress_pa: f64,
}

fn ser_v3<S: serde::Serializer>(v: &Vector3<f64>, s: S) -> Result<S::Ok, S::Error> {
    let a: V3 = arr(v);
    a.serialize(s)
}

/// n(s), m(s) and the bending stress of a fitted rod.
#[derive(Debug, Clone, PartialEq)]
pub struct Profile {
    /// The samples, clamp to tip.
    pub rows: Vec<ProfileRow>,
}

/// `profile` of an estimate's JSON.
#[derive(Serialize)]
pub(super) struct ProfileJson<'a> {
    /// What the rows hold.
    about: &'static str,
    /// The sample with the largest bending stress.
    most_stressed: Option<&'a ProfileRow>,
    rows: &'a [ProfileRow],
}

impl Profile {
    /// The profile of the fit (`layout`, `params`) whose evaluation is `ev` (its base wrench).
    pub fn of_fit(
        problem: &FitProblem,
        layout: &ParamLayout,
        params: &FitParams,
        ev: &Evaluation,
    ) -> Result<Self, SolveError> {
        let rod = &problem.rod;
        let l = rod.length_m;
        let loads = problem.loads(layout, &params.globals)?;
        let y0 = problem.initial_state(layout, &params.globals, &ev.z);
        let s: Vec<f64> = (0..=PROFILE_INTERVALS).map(|k| l * k as f64 / PROFILE_INTERVALS as f64).collect();
        let states = crate::rod::shooting::sample(rod, &loads, problem.method, &y0, &s)?;
        let rows = states
            .iter()
            .map(|st| {
                let local = st.r.transpose() * st.m_nm;
                ProfileRow {
                    s_m: st.s_m,
                    position_m: st.p_m,
                    force_n: st.n_n,
                    moment_nm: st.m_nm,
                    bending_moment_nm: local.x.hypot(local.y),
                    bending_stress_pa: rod.section.bending_stress_pa(local.x, local.y),
                }
            })
            .collect();
        Ok(Self { rows })
    }

    /// The sample with the largest bending stress (the first of equals).
    pub fn most_stressed(&self) -> Option<&ProfileRow> {
        self.rows.iter().fold(None, |best: Option<&ProfileRow>, r| match best {
            Some(b) if b.bending_stress_pa >= r.bending_stress_pa => Some(b),
            _ => Some(r),
        })
    }

    /// The stderr line of the most stressed point, e.g. "  most stressed at s = 0.0 mm (the
    /// clamp): bending stress 412.3 MPa (moment 0.0442 N m)".
    pub fn most_stressed_note(&self, length_m: f64) -> String {
        let Some(r) = self.most_stressed() else { return String::new() };
        let at = if r.s_m <= 1e-9 * length_m { " (the clamp)" } else { "" };
        format!(
            "  most stressed at s = {:.1} mm{at}: bending stress {:.1} MPa at the surface (bending moment {:.3e} N m)\n",
            1e3 * r.s_m,
            1e-6 * r.bending_stress_pa,
            r.bending_moment_nm
        )
    }

    pub(super) fn json(&self) -> ProfileJson<'_> {
        ProfileJson {
            about: "the fitted rod clamp to tip, every L/200: internal force n(s) [N] and moment m(s) [N m], global \
                    frame (the part beyond s acting on the part before it; left limits at point forces), the \
                    bending moment normal to the axis and the largest bending stress over the surface (beam theory, \
                    M c / I for a circle) [Pa]",
            most_stressed: self.most_stressed(),
            rows: &self.rows,
        }
    }

    /// Write the profile as CSV ([`PROFILE_HEADER`]).
    pub fn write_csv(&self, path: &Path) -> Result<(), OutputError> {
        let csv_err = |source| OutputError::Csv { path: path.to_path_buf(), source };
        let mut w = csv::Writer::from_path(path).map_err(csv_err)?;
        w.write_record(PROFILE_HEADER).map_err(csv_err)?;
        for r in &self.rows {
            let row: Vec<String> = [r.s_m]
                .iter()
                .chain(r.position_m.iter())
                .chain(r.force_n.iter())
                .chain(r.moment_nm.iter())
                .chain([r.bending_moment_nm, r.bending_stress_pa].iter())
                .map(|v| format!("{v:.12e}"))
                .collect();
            w.write_record(&row).map_err(csv_err)?;
        }
        w.flush().map_err(|source| OutputError::Io { path: path.to_path_buf(), source })
    }
}
