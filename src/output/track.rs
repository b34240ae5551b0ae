//! The files of `rodload track`: `track.csv` (one row per frame and load; a frame without
//! loads has one row with `load` empty) and one JSON object per frame (`track.jsonl`, and
//! stdout for a live pipe); and the sequence `simulate` writes of a scenario with
//! `[motion]`: `frames.csv` (`frame,x_m,y_m,z_m`, [`crate::frames`]) and `frames_truth.csv`
//! (`frame,load,s_m,force_x_n,force_y_n,force_z_n`, the true loads by arc length). The only
//! code that knows their layout.

use std::io::Write;
use std::path::Path;

use nalgebra::Vector3;
use serde::Serialize;

use super::{V3, arr};
use crate::estimate::{Adequacy, TrackedFrame};

/// `track.csv`'s header.
/// The `smoothed_*` columns hold the load's smoothed estimate ([`TrackedFrame::smoothed`]),
/// empty without smoothing.
pub const TRACK_CSV_HEADER: &str = "frame,start,model,terms,load,s_m,s_sd_m,force_x_n,force_y_n,force_z_n,magnitude_n,magnitude_sd_n,rms_m,noise_rms_m,adequate,converged,iterations,elapsed_s,smoothed_s_m,smoothed_s_sd_m,smoothed_force_x_n,smoothed_force_y_n,smoothed_force_z_n,smoothed_magnitude_n,smoothed_magnitude_sd_n";

/// How a frame was started: `warm`, or `cold_<reason>` ([`crate::estimate::ColdReason::name`]).
pub fn start_name(f: &TrackedFrame) -> String {
    match f.cold {
        None => "warm".into(),
        Some(r) => format!("cold_{}", r.name()),
    }
}

fn opt(x: Option<f64>) -> String {
    x.map(|v| format!("{v:e}")).unwrap_or_default()
}

/// The rows of `track.csv` of frame number `frame` (estimated in `elapsed_s`).
pub fn track_csv_rows(frame: u64, f: &TrackedFrame, elapsed_s: f64) -> Vec<String> {
    let e = &f.estimate;
    let head = format!("{frame},{},{},{}", start_name(f), e.model, e.terms);
    let tail = format!(
        "{:e},{:e},{},{},{},{:e}",
        e.rms_m, e.noise_rms_m, e.adequacy.consistent, e.converged, f.iterations, elapsed_s
    );
    if e.loads.is_empty() {
        return vec![format!("{head},,,,,,,,,{tail},,,,,,,")];
    }
    let smoothed = f.smoothed.as_deref().filter(|s| s.len() == e.loads.len());
    e.loads
        .iter()
        .enumerate()
        .map(|(k, l)| {
            let sm = smoothed.map_or_else(|| ",,,,,,".to_string(), |s| load_columns(&s[k]));
            format!("{head},{k},{},{tail},{sm}", load_columns(l))
        })
        .collect()
}

/// A load's seven columns `s_m … magnitude_sd_n`.
fn load_columns(l: &crate::estimate::Load) -> String {
    format!(
        "{:e},{},{:e},{:e},{:e},{:e},{}",
        l.s_m,
        opt(l.s_sd_m),
        l.force_n.x,
        l.force_n.y,
        l.force_n.z,
        l.magnitude_n,
        opt(l.magnitude_sd_n)
    )
}

#[derive(Serialize)]
struct LoadJson {
    s_m: f64,
    s_sd_m: Option<f64>,
    force_n: V3,
    magnitude_n: f64,
    magnitude_sd_n: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    lobe_m: Option<[f64; 2]>,
}

#[derive(Serialize)]
struct BaseJson {
    position_m: V3,
    rotation: [V3; 3],
    force_n: V3,
    moment_nm: V3,
    force_sd_n: Option<f64>,
}

#[derive(Serialize)]
struct FrameJson<'a> {
    frame: u64,
    start: String,
    model: &'a str,
    terms: usize,
    loads: Vec<LoadJson>,
    base: BaseJson,
    rms_m: f64,
    noise_rms_m: f64,
    adequacy: &'a Adequacy,
    converged: bool,
    dropped_points: &'a [usize],
    covered_arc_m: Option<f64>,
    iterations: usize,
    elapsed_s: f64,
    /// With smoothing only.
    #[serde(skip_serializing_if = "Option::is_none")]
    smoothed: Option<Vec<LoadJson>>,
}

impl LoadJson {
    fn of(l: &crate::estimate::Load) -> Self {
        Self {
            s_m: l.s_m,
            s_sd_m: l.s_sd_m,
            force_n: arr(&l.force_n),
            magnitude_n: l.magnitude_n,
            magnitude_sd_n: l.magnitude_sd_n,
            lobe_m: l.lobe_m.map(|(a, b)| [a, b]),
        }
    }
}

/// The JSON object of frame number `frame` (one line).
pub fn track_json_line(frame: u64, f: &TrackedFrame, elapsed_s: f64) -> Result<String, serde_json::Error> {
    let e = &f.estimate;
    let r = &e.base.rotation;
    serde_json::to_string(&FrameJson {
        frame,
        start: start_name(f),
        model: e.model,
        terms: e.terms,
        loads: e.loads.iter().map(LoadJson::of).collect(),
        base: BaseJson {
            position_m: arr(&e.base.position_m),
            rotation: [0, 1, 2].map(|i| [r[(i, 0)], r[(i, 1)], r[(i, 2)]]),
            force_n: arr(&e.base_wrench.force_n),
            moment_nm: arr(&e.base_wrench.moment_nm),
            force_sd_n: e.base_force_sd_n,
        },
        rms_m: e.rms_m,
        noise_rms_m: e.noise_rms_m,
        adequacy: &e.adequacy,
        converged: e.converged,
        dropped_points: &e.dropped_points,
        covered_arc_m: e.covered_arc_m,
        iterations: f.iterations,
        elapsed_s,
        smoothed: f.smoothed.as_ref().map(|s| s.iter().map(LoadJson::of).collect()),
    })
}

/// `frames_truth.csv`'s header.
pub const FRAMES_TRUTH_HEADER: &str = "frame,load,s_m,force_x_n,force_y_n,force_z_n";

/// The writer of a simulated sequence: `frames.csv` and `frames_truth.csv`, flushed per frame.
pub struct SequenceWriter {
    frames: std::io::BufWriter<std::fs::File>,
    truth: std::io::BufWriter<std::fs::File>,
}

impl SequenceWriter {
    /// Create both files in `dir`.
    pub fn create(dir: &Path) -> Result<Self, crate::error::OutputError> {
        let open = |name: &str, header: &str| {
            let path = dir.join(name);
            let io = |source| crate::error::OutputError::Io { path: path.clone(), source };
            let mut w = std::io::BufWriter::new(std::fs::File::create(&path).map_err(io)?);
            writeln!(w, "{header}").map_err(io)?;
            Ok(w)
        };
        Ok(Self {
            frames: open("frames.csv", crate::frames::HEADER)?,
            truth: open("frames_truth.csv", FRAMES_TRUTH_HEADER)?,
        })
    }

    /// Frame `frame`'s observed points and true loads (s \[m\], F \[N\]).
    pub fn frame(
        &mut self,
        frame: usize,
        points_m: &[Vector3<f64>],
        loads: &[(f64, Vector3<f64>)],
    ) -> std::io::Result<()> {
        for p in points_m {
            writeln!(self.frames, "{frame},{:e},{:e},{:e}", p.x, p.y, p.z)?;
        }
        for (k, (s, f)) in loads.iter().enumerate() {
            writeln!(self.truth, "{frame},{k},{s:e},{:e},{:e},{:e}", f.x, f.y, f.z)?;
        }
        self.frames.flush()?;
        self.truth.flush()
    }
}
