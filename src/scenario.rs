//! Scenario files (TOML) → a validated [`Scenario`]. The only reader of `scenarios/`.
//!
//! Keys are SI with unit suffixes. Unknown keys are errors (serde `deny_unknown_fields`), and
//! every impossible value is reported with its key, its value and how to fix it.
//!
//! ```toml
//! name = "tip_load"                      # optional; defaults to the file stem
//! [rod]
//! length_m = 0.2
//! diameter_m = 1.4e-3                    # or width_m and height_m (local x and y extents)
//! youngs_modulus_pa = 207e9
//! shear_modulus_pa = 79e9
//! density_kg_m3 = 7850                   # optional; needed for [gravity]
//! precurvature_rad_per_m = [0, 0, 0]     # optional: stress-free curvature u* (local frame)
//! [base]                                 # optional: default origin, identity, rod along +z
//! position_m = [0, 0, 0]
//! euler_xyz_rad = [0, 0, 0]              # R0 = Rx Ry Rz
//! known = false                          # true: `estimate` takes this pose as exact (a calibrated fixture)
//! [gravity]                              # optional: uniform dead load ρ A g
//! acceleration_m_s2 = [0, -9.81, 0]
//! enabled = true                         # optional; false keeps it for `simulate --gravity`
//! [[point_load]]                         # any number
//! s_m = 0.067
//! force_n = [4.17, 0, 0]
//! moment_nm = [0, 0, 0]                  # optional
//! frame = "local"                        # "local" (follower, R(s)) or "global" (dead); default global
//! [[distributed_load]]                   # any number; linear from start to end
//! start_m = 0.0                          # optional, default 0
//! end_m = 0.2                            # optional, default L
//! force_n_per_m = [0, 1, 0]
//! force_end_n_per_m = [0, 1, 0]          # optional, default = force_n_per_m (uniform)
//! frame = "global"
//! [tip]                                  # optional known tip wrench (eq. 5); default free tip
//! force_n = [0, 0, 0]
//! moment_nm = [0, 0, 0]
//! frame = "global"
//! [[peg]]                               # any number: rigid cylinders pressed onto the rod
//! center_m = [0.004, 0, 0.067]
//! axis = [0, 1, 0]                       # optional, default +y (normal to the x-z bending plane)
//! radius_m = 3e-3                        # optional, default 3 mm
//! half_length_m = 0.02                   # optional, default 20 mm
//! approach = [1, 0, 0]                   # optional: direction the peg moves while pressing
//!                                        # (= the direction it pushes); default: from the peg
//!                                        # centre towards the straight rod
//! friction = 0.0                         # optional Coulomb μ ≥ 0 (rapier engine only; the
//!                                        # cosserat engine refuses μ > 0)
//! [[tendon]]                             # any number (≤ 16): known actuation (docs/tendons.md)
//! offset_m = 0.008                       # distance from the backbone centreline
//! angle_deg = 85.4                       # position in the cross-section, from the material x axis
//! angle_rate_deg_per_m = 0.0             # helix (optional, default 0)
//! tension_n = 3.8                        # at the base end
//! end_s_m = 0.27                         # where it terminates (optional, default L)
//! friction = 0.0                         # capstan μ ≥ 0 (optional, default 0): the tension falls along
//!                                        #   the path as the tendon wraps (docs/tendons.md, T10)
//! # or, in place of offset_m, angle_deg and angle_rate_deg_per_m, a tabulated routing r(s):
//! # route = [[0.0, 0.008, 0.0], [0.1, 0.007, 0.002], ...]   # rows [s_m, x_m, y_m], material frame
//! # route_file = "route.csv"             # or the rows in a CSV (header s_m,x_m,y_m), relative
//! #                                      #   to this file; C² cubic spline between the rows
//! [discs]                                # optional: point masses at s_k = k L / count, k = 1 … count,
//! count = 10                             #   their weights known dead loads while gravity acts
//! mass_kg = 0.002                        #   (needs [gravity])
//! [engine]                               # optional; which physics engine makes the truth
//! kind = "cosserat"                      # "cosserat" (default) or "rapier" (docs/engines.md)
//! segments = 40                          # rapier: rigid segments (≥ 2)
//! time_step_s = 1e-3                     # rapier: time step
//! press_steps = 200                      # rapier: steps the pegs take to reach their centres
//! max_steps = 4000                       # rapier: give up after this many steps
//! velocity_tolerance_m_s = 1e-5          # rapier: settled when no link moves faster …
//! tolerance = 1e-3                       # rapier: … and the relative moment imbalance is below
//! damping_time_s = 5e-3                  # rapier: joint damper d = k × damping_time_s
//! contact_iterations = 8                 # rapier: contact solver sweeps per step
//! [observation]                          # optional; all keys optional
//! seed = 1
//! points = 98                            # default 98 (0.2 m), 134 (0.3 m), else 2.26 mm spacing
//! noise_sd_m = 8e-5                      # isotropic Gaussian, per coordinate
//! arc_jitter_fraction = 0.25             # true arc lengths uniform within ±fraction × h
//! in_plane_normal = [0, 1, 0]            # confine noise to the camera plane
//! base_offset_m = [0, 0, 0]              # misregistration of the observed points
//! base_rotation_rad = [0, 0, 0]          #   (rotation about the base, XYZ Euler)
//! outlier_fraction = 0.0
//! outlier_sd_m = 2e-3
//! correlated_sd_m = 0.0                  # error correlated along the arc: RMS per coordinate,
//! correlation_length_m = 1e-2            #   exp(−|Δs|/ℓ) kernel (ℓ needed when the RMS > 0)
//! outlier_count = 0                      # exactly k outliers (never the first point) …
//! outlier_size_m = 1e-3                  #   … each moved this far, normal to the tangent
//! missing_tip_fraction = 0.0             # fraction of the arc not observed at the tip
//! missing_base_fraction = 0.0            #   … and at the base (same spacing, fewer points)
//! density_ratio = 1.0                    # tip-end spacing / base-end spacing (linear ramp)
//! scale_error_fraction = 0.0             # calibration: points scaled by 1 + e about the base
//! [solver]                               # optional
//! method = "rk4"                         # "rk4" (steps) or "dopri5" (tolerance)
//! steps = 400                            # RK4 steps (tip error ~1e-12 m on the paper cases)
//! tolerance = 1e-10
//! output_points = 401                    # rows of shape.csv (≥ 2)
//! [camera]                               # optional (issue 25): the observation is a photograph
//! file = "../cameras/paper_1080p.toml"   #   of the truth, extracted (render::CameraSetup has
//! method = "normal"                      #   every key: blur, noise, JPEG, calibration error);
//!                                        #   [[camera]] twice for two views
//! ```

use std::path::{Path, PathBuf};

use nalgebra::Vector3;
use serde::Deserialize;

use crate::contact::Peg;
use crate::engine::{EngineKind, EngineSettings, RapierSettings};
use crate::error::{RodError, ScenarioError};
use crate::math::so3;
use crate::observe::ObservationSpec;
use crate::rod::{
    BasePose, DistributedLoad, Frame, LoadSet, Material, Method, PointLoad, Rod, Section, ShootingOptions, Tendon,
    TipWrench,
};

mod motion;
pub use motion::{MAX_FRAMES, Motion};

/// Standard gravity [m/s²], for display and defaults only.
pub const STANDARD_GRAVITY_M_S2: f64 = 9.80665;

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct File {
    name: Option<String>,
    description: Option<String>,
    rod: RodTable,
    base: Option<BaseTable>,
    gravity: Option<GravityTable>,
    #[serde(default)]
    point_load: Vec<PointLoadTable>,
    #[serde(default)]
    distributed_load: Vec<DistributedLoadTable>,
    tip: Option<TipTable>,
    #[serde(default)]
    peg: Vec<PegTable>,
    /// `[[tendon]]`: tendons, known actuation (issue 28, docs/tendons.md).
    #[serde(default)]
    tendon: Vec<TendonTable>,
    /// `[discs]`: equally spaced point masses under gravity (issue 28).
    discs: Option<DiscsTable>,
    observation: Option<ObservationTable>,
    solver: Option<SolverTable>,
    engine: Option<EngineTable>,
    /// `[camera]` or `[[camera]]`: parsed by `render::camera_setups` (issue 25).
    camera: Option<toml::Value>,
    /// `[motion]`: parsed by [`motion::Motion`] (issue 29).
    motion: Option<toml::Value>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct EngineTable {
    kind: Option<EngineKind>,
    segments: Option<usize>,
    time_step_s: Option<f64>,
    press_steps: Option<usize>,
    max_steps: Option<usize>,
    velocity_tolerance_m_s: Option<f64>,
    tolerance: Option<f64>,
    damping_time_s: Option<f64>,
    contact_iterations: Option<usize>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PegTable {
    center_m: [f64; 3],
    axis: Option<[f64; 3]>,
    radius_m: Option<f64>,
    half_length_m: Option<f64>,
    approach: Option<[f64; 3]>,
    friction: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct ObservationTable {
    seed: Option<u64>,
    points: Option<usize>,
    noise_sd_m: Option<f64>,
    arc_jitter_fraction: Option<f64>,
    in_plane_normal: Option<[f64; 3]>,
    base_offset_m: Option<[f64; 3]>,
    base_rotation_rad: Option<[f64; 3]>,
    outlier_fraction: Option<f64>,
    outlier_sd_m: Option<f64>,
    correlated_sd_m: Option<f64>,
    correlation_length_m: Option<f64>,
    outlier_count: Option<usize>,
    outlier_size_m: Option<f64>,
    missing_tip_fraction: Option<f64>,
    missing_base_fraction: Option<f64>,
    density_ratio: Option<f64>,
    scale_error_fraction: Option<f64>,
}

impl ObservationTable {
    /// The first key set that models noise on points (all but `seed` and `points`).
    fn noise_key(&self) -> Option<&'static str> {
        [
            ("noise_sd_m", self.noise_sd_m.is_some()),
            ("arc_jitter_fraction", self.arc_jitter_fraction.is_some()),
            ("in_plane_normal", self.in_plane_normal.is_some()),
            ("base_offset_m", self.base_offset_m.is_some()),
            ("base_rotation_rad", self.base_rotation_rad.is_some()),
            ("outlier_fraction", self.outlier_fraction.is_some()),
            ("outlier_sd_m", self.outlier_sd_m.is_some()),
            ("correlated_sd_m", self.correlated_sd_m.is_some()),
            ("correlation_length_m", self.correlation_length_m.is_some()),
            ("outlier_count", self.outlier_count.is_some()),
            ("outlier_size_m", self.outlier_size_m.is_some()),
            ("missing_tip_fraction", self.missing_tip_fraction.is_some()),
            ("missing_base_fraction", self.missing_base_fraction.is_some()),
            ("density_ratio", self.density_ratio.is_some()),
            ("scale_error_fraction", self.scale_error_fraction.is_some()),
        ]
        .into_iter()
        .find_map(|(k, set)| set.then_some(k))
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RodTable {
    length_m: f64,
    diameter_m: Option<f64>,
    width_m: Option<f64>,
    height_m: Option<f64>,
    youngs_modulus_pa: f64,
    shear_modulus_pa: f64,
    density_kg_m3: Option<f64>,
    precurvature_rad_per_m: Option<[f64; 3]>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct BaseTable {
    position_m: Option<[f64; 3]>,
    euler_xyz_rad: Option<[f64; 3]>,
    known: Option<bool>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct GravityTable {
    acceleration_m_s2: [f64; 3],
    enabled: Option<bool>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TendonTable {
    offset_m: Option<f64>,
    angle_deg: Option<f64>,
    angle_rate_deg_per_m: Option<f64>,
    tension_n: f64,
    end_s_m: Option<f64>,
    friction: Option<f64>,
    /// A tabulated routing: rows [s_m, x_m, y_m] (material frame), in place of the helix.
    route: Option<Vec<[f64; 3]>>,
    /// The same from a CSV file (header `s_m,x_m,y_m`), relative to the scenario file.
    route_file: Option<String>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DiscsTable {
    count: usize,
    mass_kg: f64,
}

/// `[discs]`: `count` point masses of `mass_kg` each at s_k = k L / count (k = 1 … count), their
/// weights known dead point loads while gravity acts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Discs {
    /// Number of discs.
    pub count: usize,
    /// Mass of each \[kg\].
    pub mass_kg: f64,
}

impl Discs {
    /// The discs' arc lengths s_k = k L / count \[m\].
    pub fn arc_lengths_m(&self, length_m: f64) -> Vec<f64> {
        (1..=self.count).map(|k| length_m * k as f64 / self.count as f64).collect()
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct PointLoadTable {
    s_m: f64,
    force_n: Option<[f64; 3]>,
    moment_nm: Option<[f64; 3]>,
    frame: Option<Frame>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct DistributedLoadTable {
    start_m: Option<f64>,
    end_m: Option<f64>,
    force_n_per_m: [f64; 3],
    force_end_n_per_m: Option<[f64; 3]>,
    frame: Option<Frame>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct TipTable {
    force_n: Option<[f64; 3]>,
    moment_nm: Option<[f64; 3]>,
    frame: Option<Frame>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SolverTable {
    method: Option<MethodName>,
    steps: Option<usize>,
    tolerance: Option<f64>,
    output_points: Option<usize>,
}

#[derive(Debug, Deserialize, Clone, Copy, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
enum MethodName {
    Rk4,
    Dopri5,
}

/// Numerical settings of the forward solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolverSettings {
    /// Integrator.
    pub method: Method,
    /// Shooting options built for `method`.
    pub shooting: ShootingOptions,
    /// Number of evenly spaced rows in shape.csv (s = 0 … L).
    pub output_points: usize,
}

/// A validated scenario: the rod, its clamp, the known loads, solver settings.
#[derive(Debug, Clone)]
pub struct Scenario {
    /// Name (the `name` key, or the file stem).
    pub name: String,
    /// Free-text description.
    pub description: Option<String>,
    /// Where it was read from.
    pub path: PathBuf,
    /// The rod.
    pub rod: Rod,
    /// The clamped base pose.
    pub base: BasePose,
    /// Base Euler angles as given \[rad\].
    pub base_euler_xyz_rad: Vector3<f64>,
    /// `[base] known = true`: the estimator takes this pose as exact instead of fitting it
    /// (a calibrated fixture; default false).
    pub base_known: bool,
    /// Gravity acceleration from `[gravity]`, if given [m/s²].
    pub gravity_m_s2: Option<Vector3<f64>>,
    /// Whether gravity acts (`[gravity] enabled`, or `simulate --gravity`).
    pub gravity_enabled: bool,
    /// All known loads (gravity included as a distributed dead load when enabled).
    pub loads: LoadSet,
    /// The loads without gravity.
    loads_without_gravity: LoadSet,
    /// Number of user loads before gravity was appended to the distributed list.
    pub user_distributed_loads: usize,
    /// Rigid pegs pressed onto the rod (truth only: the estimators never see them).
    pub pegs: Vec<Peg>,
    /// The observation model.
    pub observation: ObservationSpec,
    /// `[motion]`: the scenario as a sequence of frames ([`Scenario::at_frame`]).
    pub motion: Option<Motion>,
    /// Solver settings.
    pub solver: SolverSettings,
    /// Which engine makes the truth, and its settings (`[engine]`).
    pub engine: EngineSettings,
    /// `[[tendon]]`: the tendons (also in [`Scenario::loads`]; known to the estimator).
    pub tendons: Vec<Tendon>,
    /// `[discs]`: point masses whose weights are known loads while gravity acts (appended to
    /// the point loads of [`Scenario::loads`] after the file's, [`Scenario::disc_loads`] of them).
    pub discs: Option<Discs>,
    /// How many of [`Scenario::loads`]' point loads are disc weights (the last ones).
    pub disc_loads: usize,
    /// The cameras that photograph the truth (`[camera]`, or `[[camera]]` for two views):
    /// when set, the observation is photograph → extract instead of noise on points
    /// ([`crate::render::observe_photographed`]); empty: noise on points.
    pub cameras: Vec<crate::render::CameraSetup>,
}

/// The rows of a `route_file`: CSV with the header `s_m,x_m,y_m`, one row a line (blank lines
/// skipped), the path relative to the scenario file's directory.
fn read_route_file(ck: &Checker, key: &str, file: &str) -> Result<Vec<[f64; 3]>, ScenarioError> {
    let path = ck.path.parent().unwrap_or(Path::new("")).join(file);
    let text = std::fs::read_to_string(&path)
        .map_err(|e| ck.invalid(key, file, format!("cannot read {}: {e}", path.display())))?;
    let mut lines = text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty());
    let header: Vec<&str> = lines.next().map(|(_, l)| l.split(',').map(str::trim).collect()).unwrap_or_default();
    if header != ["s_m", "x_m", "y_m"] {
        return Err(ck.invalid(key, file, "the first line must be the header s_m,x_m,y_m (metres, material frame)"));
    }
    let mut rows = Vec::new();
    for (n, line) in lines {
        let v: Vec<f64> =
            line.split(',').map(|c| c.trim().parse::<f64>()).collect::<Result<_, _>>().map_err(|_| {
                ck.invalid(key, file, format!("line {}: {line:?} is not three numbers s_m,x_m,y_m", n + 1))
            })?;
        let [s, x, y] = v[..] else {
            return Err(ck.invalid(key, file, format!("line {}: {line:?} is not three numbers s_m,x_m,y_m", n + 1)));
        };
        rows.push([s, x, y]);
    }
    Ok(rows)
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

struct Checker<'a> {
    path: &'a Path,
}

impl Checker<'_> {
    fn invalid(
        &self,
        key: impl Into<String>,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> ScenarioError {
        ScenarioError::Invalid {
            path: self.path.to_path_buf(),
            key: key.into(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }

    fn finite3(&self, key: String, a: [f64; 3]) -> Result<Vector3<f64>, ScenarioError> {
        if a.iter().all(|c| c.is_finite()) {
            Ok(v3(a))
        } else {
            Err(self.invalid(key, format!("{a:?}"), "every component must be a finite number"))
        }
    }

    /// A point in the world: finite, within [`crate::limits::MAX_COORDINATE_M`] of the origin.
    fn coordinate(&self, key: String, a: [f64; 3]) -> Result<Vector3<f64>, ScenarioError> {
        let v = self.finite3(key.clone(), a)?;
        let max = crate::limits::MAX_COORDINATE_M;
        if v.iter().any(|c| c.abs() > max) {
            return Err(self.invalid(
                key,
                format!("{a:?}"),
                format!("a coordinate beyond ±{max} m: keys are in metres (90 mm is 0.09)"),
            ));
        }
        Ok(v)
    }

    /// Euler angles: finite and within ±2π (a larger angle is degrees written as radians).
    fn angles(&self, key: String, a: [f64; 3]) -> Result<Vector3<f64>, ScenarioError> {
        let v = self.finite3(key.clone(), a)?;
        if v.iter().any(|c| c.abs() > std::f64::consts::TAU + 1e-9) {
            return Err(self.invalid(
                key,
                format!("{a:?}"),
                "an angle beyond ±2π: angles are in radians (90° is 1.5708)",
            ));
        }
        Ok(v)
    }

    fn positive(&self, key: &str, v: f64) -> Result<f64, ScenarioError> {
        if v.is_finite() && v > 0.0 { Ok(v) } else { Err(self.invalid(key, v, "must be a finite positive number")) }
    }

    fn in_rod(&self, key: String, s: f64, length_m: f64) -> Result<f64, ScenarioError> {
        if s.is_finite() && (0.0..=length_m).contains(&s) {
            Ok(s)
        } else {
            Err(self.invalid(key, s, format!("arc length must lie on the rod, in [0, {length_m}] m")))
        }
    }
}

impl Scenario {
    /// What the estimator may know of this scenario: its rod, nominal base (exact with
    /// `[base] known`) and known loads — gravity when the file enables it, the tip wrench when
    /// `known_tip` — never its pegs, other loads or observation settings.
    pub fn fit_setup(&self, known_tip: bool) -> Result<crate::estimate::FitSetup, crate::error::SolveError> {
        let l = self.rod.length_m;
        let mut distributed = Vec::new();
        if self.gravity_enabled
            && let (Some(g), Some(mu)) = (self.gravity_m_s2, self.rod.mass_per_length_kg_m())
        {
            distributed.push(DistributedLoad::uniform(0.0, l, mu * g, Frame::Global));
        }
        let tip = if known_tip { *self.loads.tip() } else { TipWrench::default() };
        // The tendons and the discs' weights are known actuation and known loads (issue 28).
        let discs = match (self.gravity_enabled, self.gravity_m_s2, self.discs) {
            (true, Some(g), Some(d)) => self.disc_weights(&d, &g),
            _ => vec![],
        };
        Ok(crate::estimate::FitSetup {
            rod: self.rod.clone(),
            base_position_m: self.base.position_m,
            base_euler_xyz_rad: self.base_euler_xyz_rad,
            base_known: self.base_known,
            known: LoadSet::new(l, discs, distributed, tip)?.with_tendons(l, self.tendons.clone())?,
        })
    }

    /// Read and validate a scenario file.
    pub fn from_path(path: &Path) -> Result<Self, ScenarioError> {
        let bytes = std::fs::read(path).map_err(|source| ScenarioError::Io { path: path.to_path_buf(), source })?;
        let text = String::from_utf8(bytes).map_err(|e| {
            let at = e.utf8_error().valid_up_to();
            let line = 1 + e.as_bytes()[..at].iter().filter(|&&b| b == b'\n').count();
            ScenarioError::Parse {
                path: path.to_path_buf(),
                message: format!(
                    "invalid UTF-8 at byte {at} (line {line}): a scenario is TOML text in UTF-8; re-save the file as UTF-8"
                ),
            }
        })?;
        Self::from_toml_str(&text, path)
    }

    /// Parse and validate scenario text; `path` is used for messages and the default name.
    pub fn from_toml_str(text: &str, path: &Path) -> Result<Self, ScenarioError> {
        let file: File = toml::from_str(text).map_err(|e| ScenarioError::Parse {
            path: path.to_path_buf(),
            message: e.to_string().trim_end().to_string(),
        })?;
        let ck = Checker { path };
        let rod = Self::rod(&ck, &file.rod)?;
        let length_m = rod.length_m;
        let (position, euler) = match &file.base {
            Some(b) => (
                ck.coordinate("base.position_m".into(), b.position_m.unwrap_or([0.0; 3]))?,
                ck.angles("base.euler_xyz_rad".into(), b.euler_xyz_rad.unwrap_or([0.0; 3]))?,
            ),
            None => (Vector3::zeros(), Vector3::zeros()),
        };
        let base = BasePose { position_m: position, rotation: so3::euler_xyz_to_matrix(&euler) };
        let points = Self::point_loads(&ck, &file.point_load, length_m)?;
        let distributed = Self::distributed_loads(&ck, &file.distributed_load, length_m)?;
        let user_distributed_loads = distributed.len();
        let (gravity_m_s2, gravity_enabled) = match &file.gravity {
            Some(gt) => {
                let g = ck.finite3("gravity.acceleration_m_s2".into(), gt.acceleration_m_s2)?;
                if rod.mass_per_length_kg_m().is_none() {
                    return Err(ck.invalid("rod.density_kg_m3", "(missing)", RodError::MissingDensity.to_string()));
                }
                (Some(g), gt.enabled.unwrap_or(true))
            }
            None => (None, false),
        };
        let tip = match &file.tip {
            Some(t) => TipWrench {
                force_n: ck.finite3("tip.force_n".into(), t.force_n.unwrap_or([0.0; 3]))?,
                moment_nm: ck.finite3("tip.moment_nm".into(), t.moment_nm.unwrap_or([0.0; 3]))?,
                frame: t.frame.unwrap_or_default(),
            },
            None => TipWrench::default(),
        };
        let tendons = Self::tendons(&ck, &file.tendon, length_m)?;
        let discs = Self::discs(&ck, file.discs.as_ref(), file.gravity.is_some())?;
        if !tendons.is_empty() && file.engine.as_ref().and_then(|e| e.kind).is_some_and(|k| k != EngineKind::Cosserat) {
            return Err(ck.invalid("tendon", "(with [engine] kind)", "only the Cosserat engine models tendons"));
        }
        let loads_without_gravity = LoadSet::new(length_m, points, distributed, tip)
            .and_then(|l| l.with_tendons(length_m, tendons.clone()))
            .map_err(|err| ck.invalid("loads", "", err.to_string()))?;
        let pegs = file.peg.iter().enumerate().map(|(i, p)| Self::peg(&ck, i, p)).collect::<Result<Vec<_>, _>>()?;
        for (i, p) in pegs.iter().enumerate() {
            Self::peg_in_reach(&ck, i, p, length_m, &position)?;
        }
        let observation = Self::observation(&ck, length_m, file.observation.as_ref())?;
        let cameras = match &file.camera {
            Some(v) => crate::render::camera_setups(v, path)?,
            None => Vec::new(),
        };
        if !cameras.is_empty()
            && let Some(key) = file.observation.as_ref().and_then(ObservationTable::noise_key)
        {
            return Err(ck.invalid(
                format!("observation.{key}"),
                "(set)",
                "a photographed scenario ([camera]) is observed through its camera, whose errors replace the noise \
                 on points: drop the key, or the [camera] table (only `seed` and `points` apply)",
            ));
        }

        let solver = Self::solver_settings(&ck, &rod, file.solver.as_ref())?;
        let engine = Self::engine_settings(&ck, file.engine.as_ref())?;
        let name = file.name.clone().unwrap_or_else(|| {
            path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "scenario".into())
        });
        let mut sc = Scenario {
            name,
            description: file.description.clone(),
            path: path.to_path_buf(),
            rod,
            base,
            base_euler_xyz_rad: euler,
            base_known: file.base.as_ref().and_then(|b| b.known).unwrap_or(false),
            gravity_m_s2,
            gravity_enabled: false,
            loads: loads_without_gravity.clone(),
            loads_without_gravity,
            user_distributed_loads,
            pegs,
            observation,
            solver,
            engine,
            cameras,
            tendons,
            discs,
            disc_loads: 0,
            motion: None,
        }
        .with_gravity(gravity_enabled);
        if let Some(v) = &file.motion {
            sc.motion = Some(Motion::parse(&ck, v, &sc)?);
        }
        Ok(sc)
    }

    /// `[rod]`: the section, the material and the precurvature, checked.
    fn rod(ck: &Checker, r: &RodTable) -> Result<Rod, ScenarioError> {
        let length_m = ck.positive("rod.length_m", r.length_m)?;
        let section = Self::section(ck, r, length_m)?;
        let e = ck.positive("rod.youngs_modulus_pa", r.youngs_modulus_pa)?;
        let g = ck.positive("rod.shear_modulus_pa", r.shear_modulus_pa)?;
        for (key, v) in [("rod.youngs_modulus_pa", e), ("rod.shear_modulus_pa", g)] {
            if v < 1e3 {
                return Err(ck.invalid(key, v, "below 1 kPa: moduli are in pascals (207 GPa is 207e9)"));
            }
        }
        let density = match r.density_kg_m3 {
            Some(rho) => Some(ck.positive("rod.density_kg_m3", rho)?),
            None => None,
        };
        let precurvature = match r.precurvature_rad_per_m {
            Some(u) => ck.finite3("rod.precurvature_rad_per_m".into(), u)?,
            None => Vector3::zeros(),
        };
        Rod::new(
            length_m,
            section,
            Material { youngs_modulus_pa: e, shear_modulus_pa: g, density_kg_m3: density },
            precurvature,
        )
        .map_err(|err| ck.invalid("rod", "", err.to_string()))
    }

    /// The rod's section: a diameter, or a width and a height (not both), slender against
    /// `length_m`.
    fn section(ck: &Checker, r: &RodTable, length_m: f64) -> Result<Section, ScenarioError> {
        let section = match (r.diameter_m, r.width_m, r.height_m) {
            (Some(d), None, None) => Section::Circle { diameter_m: ck.positive("rod.diameter_m", d)? },
            (None, Some(w), Some(h)) => Section::Rectangle {
                width_m: ck.positive("rod.width_m", w)?,
                height_m: ck.positive("rod.height_m", h)?,
            },
            (None, None, None) => {
                return Err(ck.invalid("rod", "(no section)", "give `diameter_m`, or both `width_m` and `height_m`"));
            }
            (None, Some(w), None) => {
                return Err(ck.invalid("rod.height_m", "(missing)", format!("`width_m` = {w} needs `height_m` too")));
            }
            (None, None, Some(h)) => {
                return Err(ck.invalid("rod.width_m", "(missing)", format!("`height_m` = {h} needs `width_m` too")));
            }
            (Some(d), w, h) => {
                let given: Vec<String> = [("width_m", w), ("height_m", h)]
                    .iter()
                    .filter_map(|(k, v)| v.map(|v| format!("{k} = {v}")))
                    .collect();
                return Err(ck.invalid(
                    "rod.diameter_m",
                    d,
                    format!("a circular section cannot also have {}: keep one section", given.join(" and ")),
                ));
            }
        };
        let (size_key, size) = match section {
            Section::Circle { diameter_m } => ("rod.diameter_m", diameter_m),
            Section::Rectangle { width_m, height_m } if width_m >= height_m => ("rod.width_m", width_m),
            Section::Rectangle { height_m, .. } => ("rod.height_m", height_m),
        };
        if size > 0.2 * length_m {
            return Err(ck.invalid(
                size_key,
                size,
                format!(
                    "the section is more than a fifth of the length ({length_m} m): not a slender rod. \
                     All keys are in metres (1.4 mm is 1.4e-3)"
                ),
            ));
        }
        Ok(section)
    }

    /// `[[tendon]]`: each checked (offset, angle, rate, tension, termination, friction μ ≥ 0).
    fn tendons(ck: &Checker, tables: &[TendonTable], length_m: f64) -> Result<Vec<Tendon>, ScenarioError> {
        let max = crate::rod::tendon::MAX_TENDONS;
        if tables.len() > max {
            return Err(ck.invalid("tendon", tables.len(), format!("at most {max} tendons")));
        }
        let mut out = Vec::with_capacity(tables.len());
        for (i, t) in tables.iter().enumerate() {
            let key = |k: &str| format!("tendon[{i}].{k}");
            if !(t.tension_n.is_finite() && t.tension_n >= 0.0) {
                return Err(ck.invalid(key("tension_n"), t.tension_n, "must be a finite tension ≥ 0 [N]"));
            }
            let end_s_m = t.end_s_m.unwrap_or(length_m);
            if !(end_s_m.is_finite() && end_s_m > 0.0 && end_s_m <= length_m) {
                return Err(ck.invalid(key("end_s_m"), end_s_m, format!("must lie in (0, {length_m}] m")));
            }
            let friction = t.friction.unwrap_or(0.0);
            if !(friction.is_finite() && friction >= 0.0) {
                return Err(ck.invalid(key("friction"), friction, "must be a finite capstan coefficient ≥ 0"));
            }
            out.push(Self::tendon_routing(ck, i, t, length_m, end_s_m)?.with_friction(friction));
        }
        Ok(out)
    }

    /// A tendon's routing: the helix of `offset_m`, `angle_deg`, `angle_rate_deg_per_m`, or a
    /// table (`route` or `route_file`), which excludes those keys.
    fn tendon_routing(
        ck: &Checker,
        i: usize,
        t: &TendonTable,
        length_m: f64,
        end_s_m: f64,
    ) -> Result<Tendon, ScenarioError> {
        let key = |k: &str| format!("tendon[{i}].{k}");
        let rows = match (&t.route, &t.route_file) {
            (Some(_), Some(f)) => {
                return Err(ck.invalid(
                    key("route_file"),
                    f,
                    "give the table either inline (`route`) or in a file, not both",
                ));
            }
            (Some(rows), None) => Some((key("route"), rows.clone())),
            (None, Some(f)) => Some((key("route_file"), read_route_file(ck, &key("route_file"), f)?)),
            (None, None) => None,
        };
        if let Some((table_key, rows)) = rows {
            for (k, v) in
                [("offset_m", t.offset_m), ("angle_deg", t.angle_deg), ("angle_rate_deg_per_m", t.angle_rate_deg_per_m)]
            {
                if let Some(v) = v {
                    return Err(ck.invalid(
                        key(k),
                        v,
                        format!("a route table ({table_key}) gives the routing: drop offset_m, angle_deg and angle_rate_deg_per_m"),
                    ));
                }
            }
            let table = crate::rod::RouteTable::new(rows)
                .and_then(|tab| tab.check(end_s_m, length_m).map(|()| tab))
                .map_err(|e| ck.invalid(table_key, "(table)", e.to_string()))?;
            return Ok(Tendon::tabulated(table, t.tension_n, end_s_m));
        }
        let missing = |k: &str| {
            ck.invalid(key(k), "(missing)", "give offset_m and angle_deg (a helix), or a table: route or route_file")
        };
        let offset_m = t.offset_m.ok_or_else(|| missing("offset_m"))?;
        let angle_deg = t.angle_deg.ok_or_else(|| missing("angle_deg"))?;
        if !(offset_m.is_finite() && offset_m > 0.0) {
            return Err(ck.invalid(key("offset_m"), offset_m, "must be a finite positive distance [m]"));
        }
        if offset_m > 0.2 * length_m {
            return Err(ck.invalid(
                key("offset_m"),
                offset_m,
                format!("more than a fifth of the rod's length ({length_m} m): offsets are in metres (8 mm is 0.008)"),
            ));
        }
        if !(angle_deg.is_finite() && angle_deg.abs() <= 720.0) {
            return Err(ck.invalid(key("angle_deg"), angle_deg, "must be a finite angle in degrees, within ±720"));
        }
        let rate = t.angle_rate_deg_per_m.unwrap_or(0.0);
        if !rate.is_finite() || rate.abs() * length_m > 36_000.0 {
            return Err(ck.invalid(
                key("angle_rate_deg_per_m"),
                rate,
                "must be finite, at most 100 turns over the rod (degrees per metre)",
            ));
        }
        Ok(Tendon::helix(offset_m, angle_deg.to_radians(), rate.to_radians(), t.tension_n, end_s_m))
    }

    /// `[discs]`: a count of at most 1000, a finite positive mass, and a `[gravity]` table.
    fn discs(ck: &Checker, t: Option<&DiscsTable>, gravity: bool) -> Result<Option<Discs>, ScenarioError> {
        let Some(t) = t else { return Ok(None) };
        if !(1..=1000).contains(&t.count) {
            return Err(ck.invalid("discs.count", t.count, "must lie in [1, 1000]"));
        }
        if !(t.mass_kg.is_finite() && t.mass_kg > 0.0) {
            return Err(ck.invalid("discs.mass_kg", t.mass_kg, "must be a finite positive mass [kg]"));
        }
        if t.mass_kg > 10.0 {
            return Err(ck.invalid(
                "discs.mass_kg",
                t.mass_kg,
                "above 10 kg per disc: masses are in kilograms (2 g is 0.002)",
            ));
        }
        if !gravity {
            return Err(ck.invalid("discs", "(no [gravity])", "disc weights need a [gravity] table"));
        }
        Ok(Some(Discs { count: t.count, mass_kg: t.mass_kg }))
    }

    /// `[[point_load]]`: each in the rod, with a force and/or a moment.
    fn point_loads(ck: &Checker, tables: &[PointLoadTable], length_m: f64) -> Result<Vec<PointLoad>, ScenarioError> {
        let mut points = Vec::with_capacity(tables.len());
        for (i, pl) in tables.iter().enumerate() {
            let s_m = ck.in_rod(format!("point_load[{i}].s_m"), pl.s_m, length_m)?;
            let force_n = ck.finite3(format!("point_load[{i}].force_n"), pl.force_n.unwrap_or([0.0; 3]))?;
            let moment_nm = ck.finite3(format!("point_load[{i}].moment_nm"), pl.moment_nm.unwrap_or([0.0; 3]))?;
            if pl.force_n.is_none() && pl.moment_nm.is_none() {
                return Err(ck.invalid(format!("point_load[{i}]"), "no force", "give `force_n` and/or `moment_nm`"));
            }
            points.push(PointLoad { s_m, force_n, moment_nm, frame: pl.frame.unwrap_or_default() });
        }
        Ok(points)
    }

    /// `[[distributed_load]]`: each on an interval of the rod, linear from start to end.
    fn distributed_loads(
        ck: &Checker,
        tables: &[DistributedLoadTable],
        length_m: f64,
    ) -> Result<Vec<DistributedLoad>, ScenarioError> {
        let mut distributed = Vec::with_capacity(tables.len());
        for (i, d) in tables.iter().enumerate() {
            let start_m = ck.in_rod(format!("distributed_load[{i}].start_m"), d.start_m.unwrap_or(0.0), length_m)?;
            let end_m = ck.in_rod(format!("distributed_load[{i}].end_m"), d.end_m.unwrap_or(length_m), length_m)?;
            if end_m <= start_m {
                return Err(ck.invalid(
                    format!("distributed_load[{i}].end_m"),
                    end_m,
                    format!("must be larger than start_m = {start_m} m"),
                ));
            }
            let f0 = ck.finite3(format!("distributed_load[{i}].force_n_per_m"), d.force_n_per_m)?;
            let f1 = match d.force_end_n_per_m {
                Some(a) => ck.finite3(format!("distributed_load[{i}].force_end_n_per_m"), a)?,
                None => f0,
            };
            distributed.push(DistributedLoad {
                start_m,
                end_m,
                force_start_n_per_m: f0,
                force_end_n_per_m: f1,
                frame: d.frame.unwrap_or_default(),
            });
        }
        Ok(distributed)
    }

    /// The same scenario with every tendon's tension × `scale` (the sweep's `tension_scale`,
    /// issue 28): the truth and the estimator's known actuation both.
    pub fn with_tension_scale(mut self, scale: f64) -> Result<Self, RodError> {
        let l = self.rod.length_m;
        for t in &mut self.tendons {
            t.tension_n *= scale;
        }
        self.loads_without_gravity = self.loads_without_gravity.with_tendons(l, self.tendons.clone())?;
        let gravity = self.gravity_enabled;
        Ok(self.with_gravity(gravity))
    }

    /// The same scenario with gravity on or off (no effect without a `[gravity]` table).
    pub fn with_gravity(mut self, enabled: bool) -> Self {
        self.gravity_enabled = enabled && self.gravity_m_s2.is_some();
        self.loads = match (self.gravity_enabled, self.gravity_m_s2, self.rod.mass_per_length_kg_m()) {
            (true, Some(g), Some(mu)) => self
                .loads_without_gravity
                .clone()
                .with_gravity(self.rod.length_m, mu * g)
                .unwrap_or_else(|_| self.loads_without_gravity.clone()),
            _ => self.loads_without_gravity.clone(),
        };
        self.disc_loads = 0;
        if let (true, Some(g), Some(d)) = (self.gravity_enabled, self.gravity_m_s2, self.discs) {
            let discs = self.disc_weights(&d, &g);
            let mut points = self.loads.point_loads().to_vec();
            points.extend(discs.iter().copied());
            let l = self.rod.length_m;
            if let Ok(loads) = LoadSet::new(l, points, self.loads.distributed_loads().to_vec(), *self.loads.tip())
                .and_then(|s| s.with_tendons(l, self.tendons.clone()))
            {
                self.loads = loads;
                self.disc_loads = discs.len();
            }
        }
        self
    }

    /// The discs' weights m g as dead point loads.
    fn disc_weights(&self, d: &Discs, g: &Vector3<f64>) -> Vec<PointLoad> {
        d.arc_lengths_m(self.rod.length_m)
            .into_iter()
            .map(|s_m| PointLoad { s_m, force_n: d.mass_kg * g, moment_nm: Vector3::zeros(), frame: Frame::Global })
            .collect()
    }

    /// The same scenario solved by another engine (`--engine`).
    pub fn with_engine(mut self, kind: EngineKind) -> Self {
        self.engine.kind = kind;
        self
    }

    fn engine_settings(ck: &Checker, t: Option<&EngineTable>) -> Result<EngineSettings, ScenarioError> {
        let Some(t) = t else { return Ok(EngineSettings::default()) };
        let d = RapierSettings::DEFAULT;
        let kind = t.kind.unwrap_or_default();
        if !kind.available() {
            return Err(ck.invalid(
                "engine.kind",
                kind,
                "this build has no rapier engine: rebuild with the default features (cargo feature `rapier`)",
            ));
        }
        let segments = t.segments.unwrap_or(d.segments);
        let max_segments = crate::limits::MAX_SEGMENTS;
        if !(2..=max_segments).contains(&segments) {
            return Err(ck.invalid(
                "engine.segments",
                segments,
                format!(
                    "must lie in [2, {max_segments}]: a step costs O(N³) (160 segments: 50 s for one Table I case; \
                     the default 40: 0.8 s)"
                ),
            ));
        }
        let time_step_s = ck.positive("engine.time_step_s", t.time_step_s.unwrap_or(d.time_step_s))?;
        if time_step_s > 0.1 {
            return Err(ck.invalid(
                "engine.time_step_s",
                time_step_s,
                "is above 0.1 s: the step is in seconds (1 ms is 1e-3)",
            ));
        }
        let max_steps = t.max_steps.unwrap_or(d.max_steps);
        let press_steps = t.press_steps.unwrap_or(d.press_steps);
        for (key, n) in [("engine.max_steps", max_steps), ("engine.press_steps", press_steps)] {
            if n > crate::limits::MAX_ENGINE_STEPS {
                return Err(ck.invalid(
                    key,
                    n,
                    format!(
                        "over the limit of {}: 100 000 steps of the default chain take 5.5 min (the default \
                         max_steps 4000 is ample: the paper's cases settle in about 250)",
                        crate::limits::MAX_ENGINE_STEPS
                    ),
                ));
            }
        }
        if max_steps <= press_steps {
            return Err(ck.invalid(
                "engine.max_steps",
                max_steps,
                format!("must exceed engine.press_steps = {press_steps} (the chain settles after the pressing)"),
            ));
        }
        let velocity_tolerance_m_s =
            ck.positive("engine.velocity_tolerance_m_s", t.velocity_tolerance_m_s.unwrap_or(d.velocity_tolerance_m_s))?;
        let tolerance = ck.positive("engine.tolerance", t.tolerance.unwrap_or(d.tolerance))?;
        if tolerance >= 1.0 {
            return Err(ck.invalid("engine.tolerance", tolerance, "a relative imbalance must lie in (0, 1)"));
        }
        let damping_time_s = ck.positive("engine.damping_time_s", t.damping_time_s.unwrap_or(d.damping_time_s))?;
        let contact_iterations = t.contact_iterations.unwrap_or(d.contact_iterations);
        if contact_iterations == 0 {
            return Err(ck.invalid("engine.contact_iterations", contact_iterations, "need at least one sweep"));
        }
        Ok(EngineSettings {
            kind,
            rapier: RapierSettings {
                segments,
                time_step_s,
                press_steps,
                max_steps,
                velocity_tolerance_m_s,
                tolerance,
                damping_time_s,
                contact_iterations,
            },
        })
    }

    fn peg(ck: &Checker, i: usize, t: &PegTable) -> Result<Peg, ScenarioError> {
        let key = |k: &str| format!("peg[{i}].{k}");
        let center_m = ck.coordinate(key("center_m"), t.center_m)?;
        let axis = ck.finite3(key("axis"), t.axis.unwrap_or([0.0, 1.0, 0.0]))?;
        let Some(axis) = axis.try_normalize(1e-12) else {
            return Err(ck.invalid(
                key("axis"),
                format!("{:?}", t.axis.unwrap_or_default()),
                "the axis must be a non-zero vector",
            ));
        };
        let radius_m = ck.positive(&key("radius_m"), t.radius_m.unwrap_or(3e-3))?;
        let half_length_m = ck.positive(&key("half_length_m"), t.half_length_m.unwrap_or(0.02))?;
        let approach = match t.approach {
            Some(a) => {
                let a = ck.finite3(key("approach"), a)?;
                let perp = a - axis * axis.dot(&a);
                if perp.norm() < 1e-9 * a.norm().max(1e-300) || a.norm() == 0.0 {
                    return Err(ck.invalid(
                        key("approach"),
                        format!("{:?}", t.approach.unwrap_or_default()),
                        "must be a non-zero direction not parallel to the peg axis",
                    ));
                }
                Some(perp.normalize())
            }
            None => None,
        };
        let friction = match t.friction {
            Some(mu) if !(mu.is_finite() && (0.0..=5.0).contains(&mu)) => {
                return Err(ck.invalid(key("friction"), mu, "a Coulomb coefficient must lie in [0, 5]"));
            }
            Some(mu) => mu,
            None => 0.0,
        };
        Ok(Peg { center_m, axis, radius_m, half_length_m, approach, friction })
    }

    /// The units check of a peg: no larger than ten rod lengths, and within the rod's reach (a
    /// rod of length L clamped at `base_m` reaches no point farther than L from it), so that a
    /// peg written in millimetres is refused rather than silently touching nothing.
    fn peg_in_reach(
        ck: &Checker,
        i: usize,
        p: &Peg,
        length_m: f64,
        base_m: &Vector3<f64>,
    ) -> Result<(), ScenarioError> {
        let key = |k: &str| format!("peg[{i}].{k}");
        for (k, v) in [("radius_m", p.radius_m), ("half_length_m", p.half_length_m)] {
            if v > 10.0 * length_m {
                return Err(ck.invalid(
                    key(k),
                    v,
                    format!("more than ten times the rod's length ({length_m} m): keys are in metres (3 mm is 3e-3)"),
                ));
            }
        }
        let along = (base_m - p.center_m).dot(&p.axis).clamp(-p.half_length_m, p.half_length_m);
        let surface_m = (base_m - (p.center_m + p.axis * along)).norm() - p.radius_m;
        if surface_m > length_m {
            return Err(ck.invalid(
                key("center_m"),
                format!("{:?}", [p.center_m.x, p.center_m.y, p.center_m.z]),
                format!(
                    "the peg's surface is {surface_m:.4} m from the clamp, out of reach of the {length_m} m rod, so it \
                     could never touch it: keys are in metres (90 mm is 0.09)"
                ),
            ));
        }
        Ok(())
    }

    fn observation(
        ck: &Checker,
        length_m: f64,
        t: Option<&ObservationTable>,
    ) -> Result<ObservationSpec, ScenarioError> {
        let mut spec = ObservationSpec::defaults_for(length_m, 1);
        let Some(t) = t else { return Ok(spec) };
        if let Some(seed) = t.seed {
            spec.seed = seed;
        }
        if let Some(n) = t.points {
            if n < 3 {
                return Err(ck.invalid("observation.points", n, "need at least 3 points"));
            }
            if n > crate::limits::MAX_POINTS {
                let limit = crate::limits::MAX_POINTS;
                return Err(ck.invalid("observation.points", n, format!("over the limit of {limit}: a fit's Jacobian holds 3 rows of up to 264 numbers per point (20 000 points: 127 MB)")));
            }
            spec.points = n;
        }
        if let Some(sd) = t.noise_sd_m {
            if !(sd.is_finite() && sd >= 0.0) {
                return Err(ck.invalid("observation.noise_sd_m", sd, "must be finite and ≥ 0"));
            }
            if sd > 0.05 * length_m {
                return Err(ck.invalid(
                    "observation.noise_sd_m",
                    sd,
                    "is more than 5% of the rod length: keys are in metres (0.08 mm is 8e-5)",
                ));
            }
            spec.noise_sd_m = sd;
        }
        if let Some(j) = t.arc_jitter_fraction {
            if !(0.0..0.5).contains(&j) {
                return Err(ck.invalid(
                    "observation.arc_jitter_fraction",
                    j,
                    "must lie in [0, 0.5) so the points stay ordered",
                ));
            }
            spec.arc_jitter_fraction = j;
        }
        if let Some(n) = t.in_plane_normal {
            let v = ck.finite3("observation.in_plane_normal".into(), n)?;
            if v.norm() == 0.0 {
                return Err(ck.invalid("observation.in_plane_normal", format!("{n:?}"), "must be a non-zero vector"));
            }
            spec.in_plane_normal = Some(v.normalize());
        }
        if let Some(o) = t.base_offset_m {
            spec.base_offset_m = ck.finite3("observation.base_offset_m".into(), o)?;
        }
        if let Some(r) = t.base_rotation_rad {
            spec.base_rotation_rad = ck.angles("observation.base_rotation_rad".into(), r)?;
        }
        if let Some(f) = t.outlier_fraction {
            if !(0.0..=1.0).contains(&f) {
                return Err(ck.invalid("observation.outlier_fraction", f, "must lie in [0, 1]"));
            }
            spec.outlier_fraction = f;
        }
        if let Some(sd) = t.outlier_sd_m {
            if !(sd.is_finite() && sd >= 0.0) {
                return Err(ck.invalid("observation.outlier_sd_m", sd, "must be finite and ≥ 0"));
            }
            spec.outlier_sd_m = sd;
        }
        let set = |v: Option<f64>, into: &mut f64| {
            if let Some(v) = v {
                *into = v;
            }
        };
        set(t.correlated_sd_m, &mut spec.correlated_sd_m);
        set(t.correlation_length_m, &mut spec.correlation_length_m);
        set(t.outlier_size_m, &mut spec.outlier_size_m);
        set(t.missing_tip_fraction, &mut spec.missing_tip_fraction);
        set(t.missing_base_fraction, &mut spec.missing_base_fraction);
        set(t.density_ratio, &mut spec.density_ratio);
        set(t.scale_error_fraction, &mut spec.scale_error_fraction);
        if let Some(k) = t.outlier_count {
            spec.outlier_count = k;
        }
        spec.check_error_models(length_m).map_err(|e| ck.invalid(format!("observation.{}", e.key), e.value, e.rule))?;
        Ok(spec)
    }

    fn solver_settings(ck: &Checker, rod: &Rod, t: Option<&SolverTable>) -> Result<SolverSettings, ScenarioError> {
        let method_name = t.and_then(|t| t.method).unwrap_or(MethodName::Rk4);
        let steps = t.and_then(|t| t.steps).unwrap_or(400);
        if steps == 0 {
            return Err(ck.invalid("solver.steps", steps, "need at least one step"));
        }
        if steps > crate::limits::MAX_STEPS {
            return Err(ck.invalid(
                "solver.steps",
                steps,
                format!(
                    "over the limit of {}: a solve's time is linear in the steps, and the default 400 puts the \
                     tip error near 1e-12 m",
                    crate::limits::MAX_STEPS
                ),
            ));
        }
        let tolerance = t.and_then(|t| t.tolerance).unwrap_or(1e-10);
        if !(tolerance.is_finite() && tolerance > 0.0 && tolerance < 1e-2) {
            return Err(ck.invalid("solver.tolerance", tolerance, "must lie in (0, 1e-2)"));
        }
        let output_points = t.and_then(|t| t.output_points).unwrap_or(401);
        if output_points < 2 {
            return Err(ck.invalid("solver.output_points", output_points, "need at least 2 (s = 0 and s = L)"));
        }
        if output_points > crate::limits::MAX_OUTPUT_POINTS {
            return Err(ck.invalid(
                "solver.output_points",
                output_points,
                format!(
                    "over the limit of {}: shape.csv would hold over 28 MB; the default 401 rows resolve any shape",
                    crate::limits::MAX_OUTPUT_POINTS
                ),
            ));
        }
        let mut shooting = ShootingOptions::new(rod);
        let method = match method_name {
            MethodName::Rk4 => Method::rk4_steps(rod.length_m, steps),
            MethodName::Dopri5 => {
                // An adaptive step sequence makes c(z) piecewise smooth at the tolerance level,
                // so Newton stops at 10 × tolerance rather than at round-off.
                shooting.tolerance = shooting.tolerance.max(10.0 * tolerance);
                Method::dopri5(rod.length_m, tolerance)
            }
        };
        shooting.method = method;
        Ok(SolverSettings { method, shooting, output_points })
    }

    /// Evenly spaced output arc lengths, first 0, last L exactly.
    pub fn output_arc_lengths(&self) -> Vec<f64> {
        let n = self.solver.output_points;
        let l = self.rod.length_m;
        (0..n).map(|i| if i + 1 == n { l } else { l * i as f64 / (n - 1) as f64 }).collect()
    }
}
