//! `[motion]`: a scenario that moves, as a sequence of frames (`rodload simulate` writes
//! `frames.csv` and `frames_truth.csv`; `rodload track` estimates them). Each frame is the
//! scenario with its moving pegs and point loads placed by linear interpolation in the frame
//! number, from their own values at frame 0 to the `to_*` values at the last frame, and
//! present only from `from_frame` to `until_frame` (inclusive). Frame f is observed with the
//! seed `[observation] seed + f` (fresh noise per frame).
//!
//! ```toml
//! [motion]
//! frames = 30
//! [[motion.peg]]
//! peg = 0                      # index into [[peg]], from 0
//! to_center_m = [0.03, 0, 0.14]
//! from_frame = 0               # optional, default 0
//! until_frame = 29             # optional, default the last frame
//! [[motion.point_load]]
//! point_load = 0               # index into [[point_load]]
//! to_s_m = 0.15                # optional: moves along the rod
//! to_force_n = [0, 1.0, 0]     # optional: turns or grows
//! ```

use nalgebra::Vector3;
use serde::Deserialize;

use super::{Checker, Scenario, ScenarioError};
use crate::rod::LoadSet;

/// Most frames of a sequence.
pub const MAX_FRAMES: usize = 10_000;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct MotionTable {
    frames: usize,
    #[serde(default)]
    peg: Vec<PegMotionTable>,
    #[serde(default)]
    point_load: Vec<LoadMotionTable>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PegMotionTable {
    peg: usize,
    to_center_m: Option<[f64; 3]>,
    from_frame: Option<usize>,
    until_frame: Option<usize>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct LoadMotionTable {
    point_load: usize,
    to_s_m: Option<f64>,
    to_force_n: Option<[f64; 3]>,
    from_frame: Option<usize>,
    until_frame: Option<usize>,
}

/// The frames in which a peg or a load is present, and its value at the last frame.
#[derive(Debug, Clone, PartialEq)]
struct Track<T> {
    index: usize,
    to: T,
    frames: (usize, usize),
}

/// A checked `[motion]` table.
#[derive(Debug, Clone, PartialEq)]
pub struct Motion {
    /// Frames of the sequence.
    pub frames: usize,
    pegs: Vec<Track<Vector3<f64>>>,
    loads: Vec<Track<(f64, Vector3<f64>)>>,
}

impl Motion {
    /// Check `value` against the scenario it moves.
    pub(super) fn parse(ck: &Checker, value: &toml::Value, sc: &Scenario) -> Result<Self, ScenarioError> {
        let t: MotionTable = value.clone().try_into().map_err(|e: toml::de::Error| ScenarioError::Parse {
            path: ck.path.to_path_buf(),
            message: format!("[motion]: {}", e.to_string().trim_end()),
        })?;
        if !(2..=MAX_FRAMES).contains(&t.frames) {
            return Err(ck.invalid("motion.frames", t.frames, format!("must lie in 2..={MAX_FRAMES}")));
        }
        let last = t.frames - 1;
        let span = |name: String, from: Option<usize>, until: Option<usize>| {
            let (a, b) = (from.unwrap_or(0), until.unwrap_or(last));
            if a > b || b > last {
                return Err(ck.invalid(name, format!("{a}..={b}"), format!("from_frame ≤ until_frame ≤ {last}")));
            }
            Ok((a, b))
        };
        let mut pegs = Vec::new();
        for (i, p) in t.peg.iter().enumerate() {
            let Some(peg) = sc.pegs.get(p.peg) else {
                let n = sc.pegs.len();
                return Err(ck.invalid(format!("motion.peg[{i}].peg"), p.peg, format!("the scenario has {n} pegs")));
            };
            let to = match p.to_center_m {
                Some(c) => ck.coordinate(format!("motion.peg[{i}].to_center_m"), c)?,
                None => peg.center_m,
            };
            pegs.push(Track {
                index: p.peg,
                to,
                frames: span(format!("motion.peg[{i}]"), p.from_frame, p.until_frame)?,
            });
        }
        let points = sc.loads_without_gravity.point_loads();
        let mut loads = Vec::new();
        for (i, m) in t.point_load.iter().enumerate() {
            let Some(pl) = points.get(m.point_load) else {
                let n = points.len();
                let name = format!("motion.point_load[{i}].point_load");
                return Err(ck.invalid(name, m.point_load, format!("the scenario has {n} point loads")));
            };
            let s = match m.to_s_m {
                Some(s) => ck.in_rod(format!("motion.point_load[{i}].to_s_m"), s, sc.rod.length_m)?,
                None => pl.s_m,
            };
            let f = match m.to_force_n {
                Some(f) => ck.finite3(format!("motion.point_load[{i}].to_force_n"), f)?,
                None => pl.force_n,
            };
            let frames = span(format!("motion.point_load[{i}]"), m.from_frame, m.until_frame)?;
            loads.push(Track { index: m.point_load, to: (s, f), frames });
        }
        Ok(Self { frames: t.frames, pegs, loads })
    }
}

impl Scenario {
    /// Frame `f` of a moving scenario (module doc); the scenario itself without `[motion]`.
    pub fn at_frame(&self, f: usize) -> Result<Scenario, ScenarioError> {
        let Some(m) = &self.motion else { return Ok(self.clone()) };
        let t = f as f64 / (m.frames - 1) as f64;
        let present = |frames: (usize, usize)| (frames.0..=frames.1).contains(&f);
        let mut sc = self.clone();
        sc.motion = None;
        sc.observation.seed = self.observation.seed.wrapping_add(f as u64);
        sc.name = format!("{}@{f}", self.name);
        let mut keep = vec![true; self.pegs.len()];
        for p in &m.pegs {
            keep[p.index] = present(p.frames);
            let c0 = self.pegs[p.index].center_m;
            sc.pegs[p.index].center_m = c0 + (p.to - c0) * t;
        }
        let mut k = 0;
        sc.pegs.retain(|_| {
            k += 1;
            keep[k - 1]
        });
        let base = &self.loads_without_gravity;
        let mut points = base.point_loads().to_vec();
        let mut keep = vec![true; points.len()];
        for l in &m.loads {
            keep[l.index] = present(l.frames);
            let p = &mut points[l.index];
            p.s_m += (l.to.0 - p.s_m) * t;
            p.force_n += (l.to.1 - p.force_n) * t;
        }
        let points = points.into_iter().zip(keep).filter_map(|(p, k)| k.then_some(p)).collect();
        let loads = LoadSet::new(self.rod.length_m, points, base.distributed_loads().to_vec(), *base.tip())
            .and_then(|l| l.with_tendons(self.rod.length_m, base.tendons().to_vec()))
            .map_err(|e| ScenarioError::Parse { path: self.path.clone(), message: format!("frame {f}: {e}") })?;
        sc.loads_without_gravity = loads;
        Ok(sc.with_gravity(self.gravity_enabled))
    }
}
