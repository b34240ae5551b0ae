//! The sweep grid: which models (with the statistical rules: the Dirac count rule, the Fourier
//! order `auto`, `--model auto`), Fourier orders, tolerances, noise levels, point counts,
//! truth engines, peg friction, rapier segment counts and seeds a sweep covers, from flags or a
//! `[sweep]` TOML table, expanded into cells.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::engine::EngineKind;
use crate::estimate::{CountRule, FourierPenalty};
use crate::observe::ObservationSpec;
use crate::scenario::Scenario;
use crate::trial::{Told, TrialModel};

/// Models a sweep runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum SweepModel {
    /// The Fourier series only.
    Fourier,
    /// The sequential sliding-Dirac procedure only.
    Dirac,
    /// Both.
    Both,
    /// `--model auto` only: point forces (F-test) or the Fourier family, the lower BIC.
    Auto,
    /// The Fourier series, the sequential procedure and `--model auto`.
    All,
}

impl SweepModel {
    /// Whether the sweep has Fourier cells.
    pub fn fourier(self) -> bool {
        matches!(self, Self::Fourier | Self::Both | Self::All)
    }

    /// Whether the sweep has sequential Dirac cells.
    pub fn dirac(self) -> bool {
        matches!(self, Self::Dirac | Self::Both | Self::All)
    }

    /// Whether the sweep has `--model auto` cells.
    pub fn auto(self) -> bool {
        matches!(self, Self::Auto | Self::All)
    }
}

/// A Fourier order of the sweep's `terms`: a number, or `auto` (`--terms auto`: the order and
/// penalty chosen by BIC, [`crate::estimate::FourierVariant`]). Written as the number or the
/// string `"auto"`, so a manifest of numbers only is what it was before `auto`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum FourierTerms {
    /// Exactly this order N.
    Order(usize),
    /// Chosen from the data.
    Auto,
}

impl FourierTerms {
    /// The fixed order, None for `auto`.
    pub fn order(self) -> Option<usize> {
        match self {
            Self::Order(n) => Some(n),
            Self::Auto => None,
        }
    }
}

impl From<usize> for FourierTerms {
    fn from(n: usize) -> Self {
        Self::Order(n)
    }
}

impl Serialize for FourierTerms {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Self::Order(n) => s.serialize_u64(*n as u64),
            Self::Auto => s.serialize_str("auto"),
        }
    }
}

impl<'de> Deserialize<'de> for FourierTerms {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = FourierTerms;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("a Fourier order (a whole number) or \"auto\"")
            }
            fn visit_u64<E: serde::de::Error>(self, n: u64) -> Result<FourierTerms, E> {
                usize::try_from(n)
                    .map(FourierTerms::Order)
                    .map_err(|_| E::custom(format!("Fourier order {n} is too large")))
            }
            fn visit_i64<E: serde::de::Error>(self, n: i64) -> Result<FourierTerms, E> {
                match u64::try_from(n) {
                    Ok(n) => self.visit_u64(n),
                    Err(_) => Err(E::custom(format!("invalid Fourier order {n}: a whole number ≥ 1, or \"auto\""))),
                }
            }
            fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<FourierTerms, E> {
                if s.eq_ignore_ascii_case("auto") {
                    Ok(FourierTerms::Auto)
                } else {
                    Err(E::custom(format!("invalid Fourier order {s:?}: a whole number, or \"auto\"")))
                }
            }
        }
        d.deserialize_any(V)
    }
}

/// How the sequential Dirac cells choose their number of forces (`dirac_rule`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "snake_case")]
pub enum DiracRule {
    /// The paper's rule: the first count whose RMS is under the tolerance (`tol_factor`,
    /// `tol_m`; default 1.3 × the noise estimate).
    Tolerance,
    /// The F-test of each added force at each false-alarm rate of the sweep's `alpha` (default
    /// [`crate::estimate::DEFAULT_ALPHA`], `rodload estimate --model dirac`'s default).
    Ftest,
}

/// Everything that defines a sweep's rows (the manifest stored next to them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SweepSpec {
    /// Scenario files or directories.
    #[serde(default)]
    pub scenarios: Vec<PathBuf>,
    /// Models.
    #[serde(default = "default_model")]
    pub model: SweepModel,
    /// Fourier orders N, and/or `auto` (the order and penalty chosen by BIC).
    #[serde(default = "default_terms")]
    pub terms: Vec<FourierTerms>,
    /// Sequential tolerances as multiples of the noise RMS estimated from the data.
    #[serde(default)]
    pub tol_factor: Vec<f64>,
    /// Sequential tolerances in metres (in addition to `tol_factor`).
    #[serde(default)]
    pub tol_m: Vec<f64>,
    /// Observation noise sd \[m\]; empty: each scenario's own.
    #[serde(default)]
    pub noise_m: Vec<f64>,
    /// Numbers of observed points; empty: each scenario's own.
    #[serde(default)]
    pub points: Vec<usize>,
    /// Scales of every tendon's tension (issue 28: the truth and the known actuation both);
    /// empty: each scenario's own.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tension_scale: Vec<f64>,
    /// Whether the estimator is told the observation's iid noise sd (`estimate
    /// --noise-sd-m`), a list: `[false, true]` compares both; empty: not told.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub noise_known: Vec<bool>,
    /// Whether the estimator is told the clamp's pose (`estimate --known-base`), a list;
    /// empty: each scenario's own (`[base] known`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub base_known: Vec<bool>,
    /// Whether the point forces are placed at the scenario's `[discs]` (`estimate
    /// --at-discs`), a list; empty: not (sliding forces). Point-force cells only.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub at_discs: Vec<bool>,
    /// Seeds 1..=seeds.
    #[serde(default = "default_seeds")]
    pub seeds: u64,
    /// Fourier roughness penalties τ (see `estimate::problem::roughness_weight`).
    #[serde(default = "default_tau")]
    pub fourier_tau: Vec<f64>,
    /// Fourier sparsity penalties ρ (see `estimate::problem::sparsity_weight`).
    #[serde(default = "default_rho")]
    pub fourier_sparsity: Vec<f64>,
    /// Fourier lobe-pruning significances z (see `estimate::fourier::fit_pruned`; with ρ = 0
    /// a cell has z = 0).
    #[serde(default = "default_prune_z")]
    pub fourier_prune_z: Vec<f64>,
    /// Most point forces the sequential procedure tries.
    #[serde(default = "default_max_forces")]
    pub max_forces: usize,
    /// Engines that make the truth (`cosserat`, `rapier`); empty: each scenario's own
    /// `[engine] kind`. (Not written to sweep.json when empty, so the manifests of sweeps
    /// from before this axis stay the same.)
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub engine: Vec<EngineKind>,
    /// Coulomb friction μ applied to every peg of the scenario; empty: each peg's own
    /// `friction`. The cosserat engine is frictionless: a cosserat cell with μ > 0 is left out.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub friction: Vec<f64>,
    /// Rigid segments of the rapier chain (`[engine] segments`); empty: each scenario's own.
    /// Applies to rapier truth only (a cosserat cell has none).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub segments: Vec<usize>,
    /// Count rules of the sequential Dirac cells (`tolerance`, `ftest`); empty: `tolerance`
    /// only. (Not written to sweep.json when empty, so older manifests stay the same.)
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub dirac_rule: Vec<DiracRule>,
    /// False-alarm rates α of the F-test, for the `ftest` Dirac cells and the `model = "auto"`
    /// cells (one cell per α); each in (0, 0.5]. Empty: the default
    /// [`crate::estimate::DEFAULT_ALPHA`] (1 %) only. (Not written to sweep.json when
    /// empty, so older manifests stay the same.)
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub alpha: Vec<f64>,
    /// Error-model axes (issue 24), each an `[observation]` key of the same name; empty: each
    /// scenario's own. (None is written to sweep.json when empty, so older manifests stay the
    /// same.) RMS per coordinate of the error correlated along the arc \[m\].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub correlated_sd_m: Vec<f64>,
    /// Its correlation length ℓ (arc length) \[m\].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub correlation_length_m: Vec<f64>,
    /// Exactly this many outliers.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outlier_count: Vec<usize>,
    /// Their displacement \[m\].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub outlier_size_m: Vec<f64>,
    /// Fraction of the arc not observed at the tip.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub missing_tip_fraction: Vec<f64>,
    /// Fraction of the arc not observed at the base.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub missing_base_fraction: Vec<f64>,
    /// Tip-end over base-end point spacing.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub density_ratio: Vec<f64>,
    /// Calibration scale error (0.01: the points 1 % too large about the base).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub scale_error_fraction: Vec<f64>,
    /// Misregistration: a rotation by this angle about `base_rotation_axis` through the base
    /// \[rad\] (replaces the scenario's `base_rotation_rad`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub base_rotation_rad: Vec<f64>,
    /// The axis of `base_rotation_rad` (default `y`, normal to the paper's bending plane).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_rotation_axis: Option<Axis>,
    /// Named combinations of error-model settings (`[[sweep.errors]]`), one cell each (crossed
    /// with the axes above, which must then set other keys). An entry may set `noise_sd_m`,
    /// the cell's noise (then the sweep has no `noise_m`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub errors: Vec<ErrorModel>,
    /// Camera axes (issue 25), for photographed scenarios (`[camera]`); each empty: the
    /// scenario's own. (None is written to sweep.json when empty.) Views: 0 (no camera: the
    /// scenario's `[observation]` noise on points, to compare on the same cases and seeds), 1
    /// (the first camera) or 2 (the first two; with one `[camera]`, a second is made by turning
    /// it 40° round the rod's base axis).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub camera_views: Vec<usize>,
    /// Resolution at the same field of view: the image size × this (0.5: 960×540 for 1080p).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub camera_resolution_scale: Vec<f64>,
    /// Optical blur σ \[px\].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub camera_blur_px: Vec<f64>,
    /// Sensor noise σ \[8-bit steps\].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub camera_noise_dn: Vec<f64>,
    /// JPEG quality of a round trip through JPEG (1-100).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub camera_jpeg_quality: Vec<u8>,
    /// Extraction methods.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub camera_method: Vec<CameraMethod>,
    /// Calibration error: the extractor is told fx, fy × (1 + e).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub camera_focal_error_fraction: Vec<f64>,
    /// Calibration error: the extractor is told the camera this much further from the rod,
    /// along its optical axis \[m\].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub camera_distance_error_m: Vec<f64>,
    /// Calibration error: the extractor is told the camera rolled by this about its optical
    /// axis \[rad\].
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub camera_roll_error_rad: Vec<f64>,
    /// Calibration error: added to the radial distortion k1 told to the extractor.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub camera_k1_error: Vec<f64>,
    /// Named combinations of camera settings (`[[sweep.cameras]]`), one cell each, crossed with
    /// the camera axes above (which must then set other keys).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cameras: Vec<CameraVariant>,
}

/// An extraction method of the sweep's camera axes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum CameraMethod {
    /// Sub-pixel centres across the local normal.
    Normal,
    /// The paper's sliding window.
    Window,
}

impl CameraMethod {
    fn name(self) -> &'static str {
        match self {
            Self::Normal => "normal",
            Self::Window => "window",
        }
    }

    fn method(self) -> crate::camera::Method {
        match self {
            Self::Normal => crate::camera::Method::Normal,
            Self::Window => crate::camera::Method::Window,
        }
    }
}

/// The camera of a cell: the settings it changes on a photographed scenario's cameras, each
/// `None` for the scenario's own. An entry of `[[sweep.cameras]]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraVariant {
    /// 0 (points, no camera), 1 or 2 views.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub views: Option<usize>,
    /// Image size × this, the field of view kept.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resolution_scale: Option<f64>,
    /// Blur σ \[px\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub blur_px: Option<f64>,
    /// Sensor noise σ \[8-bit steps\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_dn: Option<f64>,
    /// JPEG quality.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub jpeg_quality: Option<u8>,
    /// Extraction method.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub method: Option<CameraMethod>,
    /// fx, fy told × (1 + e).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub focal_error_fraction: Option<f64>,
    /// The camera told this much further along its optical axis \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distance_error_m: Option<f64>,
    /// The camera told rolled by this about its optical axis \[rad\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub roll_error_rad: Option<f64>,
    /// k1 told + this.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub k1_error: Option<f64>,
}

/// The angle a second view is turned round the rod's base axis when a scenario has one camera
/// and a cell asks for two views.
pub const SECOND_VIEW_ANGLE_RAD: f64 = 40.0 * std::f64::consts::PI / 180.0;

impl CameraVariant {
    /// Whether the cell changes nothing of the scenario's cameras.
    pub fn is_default(&self) -> bool {
        *self == Self::default()
    }

    /// Whether the cell observes through a camera (not `views = 0`).
    pub fn photographs(&self) -> bool {
        self.views != Some(0)
    }

    /// The id suffix: empty when nothing is set (the ids of sweeps without camera axes are what
    /// they were), else `;camera_key=value` for each key set.
    pub fn id(&self) -> String {
        let x = |k: &str, v: Option<f64>| v.map_or(String::new(), |v| format!(";camera_{k}={}", num(v)));
        [
            self.views.map_or(String::new(), |v| format!(";camera_views={v}")),
            x("resolution_scale", self.resolution_scale),
            x("blur_px", self.blur_px),
            x("noise_dn", self.noise_dn),
            self.jpeg_quality.map_or(String::new(), |q| format!(";camera_jpeg_quality={q}")),
            self.method.map_or(String::new(), |m| format!(";camera_method={}", m.name())),
            x("focal_error_fraction", self.focal_error_fraction),
            x("distance_error_m", self.distance_error_m),
            x("roll_error_rad", self.roll_error_rad),
            x("k1_error", self.k1_error),
        ]
        .concat()
    }

    /// The scenario as this cell observes it: its cameras changed (views 0: none, so noise on
    /// points). The scenario must have a camera unless nothing is set or views = 0.
    pub fn apply(&self, scenario: &Scenario) -> anyhow::Result<Scenario> {
        let mut sc = scenario.clone();
        if self.is_default() {
            return Ok(sc);
        }
        if !self.photographs() {
            sc.cameras.clear();
            return Ok(sc);
        }
        anyhow::ensure!(
            !sc.cameras.is_empty(),
            "the cell's camera settings ({}) need a photographed scenario, and {} ({}) has no [camera] table: use \
             the photographed cases (scenarios/paper/photographed/) or add a [camera] table",
            self.id().trim_start_matches(';'),
            sc.name,
            sc.path.display()
        );
        match self.views {
            Some(1) => sc.cameras.truncate(1),
            Some(2) if sc.cameras.len() == 1 => {
                let mut second = sc.cameras[0].clone();
                let axis = sc.base.rotation.column(2).into_owned();
                second.camera = second.camera.turned_about(&sc.base.position_m, &axis, SECOND_VIEW_ANGLE_RAD);
                second.method = crate::camera::Method::Normal;
                sc.cameras.push(second);
            }
            _ => {}
        }
        for c in &mut sc.cameras {
            if let Some(f) = self.resolution_scale {
                c.camera = c.camera.scaled(f);
            }
            if let Some(b) = self.blur_px {
                c.blur_px = b;
            }
            if let Some(n) = self.noise_dn {
                c.noise_dn = n;
            }
            if let Some(q) = self.jpeg_quality {
                c.jpeg_quality = Some(q);
            }
            if let Some(m) = self.method {
                c.method = m.method();
            }
            if let Some(e) = self.focal_error_fraction {
                c.error.focal_fraction = e;
            }
            if let Some(d) = self.distance_error_m {
                // Further back: the centre moves against the optical axis (R's third row).
                let axis: nalgebra::Vector3<f64> = c.camera.rotation.row(2).transpose();
                c.error.position_m = -axis * d;
            }
            if let Some(r) = self.roll_error_rad {
                c.error.rotation_rad = nalgebra::Vector3::new(0.0, 0.0, r);
            }
            if let Some(k) = self.k1_error {
                c.error.distortion[0] = k;
            }
        }
        anyhow::ensure!(
            !(sc.cameras.len() == 2 && sc.cameras.iter().any(|c| c.method == crate::camera::Method::Window)),
            "the cell {} asks for the window method with two views: two views are triangulated from the normal \
             method's centres",
            self.id().trim_start_matches(';')
        );
        for c in &sc.cameras {
            c.told().validate().map_err(|e| {
                anyhow::anyhow!("the cell {}: the camera told to the extractor is not valid: {e}", self.id())
            })?;
        }
        Ok(sc)
    }
}

/// A coordinate axis (of the misregistration rotation of the sweep).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Axis {
    /// x.
    X,
    /// y.
    Y,
    /// z.
    Z,
}

impl Axis {
    fn index(self) -> usize {
        match self {
            Self::X => 0,
            Self::Y => 1,
            Self::Z => 2,
        }
    }

    fn name(self) -> &'static str {
        ["x", "y", "z"][self.index()]
    }
}

/// The error model of a cell: the `[observation]` error-model keys it sets, each `None` for the
/// scenario's own. An entry of `[[sweep.errors]]` (which may also set `noise_sd_m`).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ErrorModel {
    /// iid noise sd \[m\] (in `[[sweep.errors]]` only: it becomes the cell's `noise_m`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub noise_sd_m: Option<f64>,
    /// `correlated_sd_m` \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub correlated_sd_m: Option<f64>,
    /// `correlation_length_m` \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub correlation_length_m: Option<f64>,
    /// `outlier_count`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outlier_count: Option<usize>,
    /// `outlier_size_m` \[m\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outlier_size_m: Option<f64>,
    /// `missing_tip_fraction`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub missing_tip_fraction: Option<f64>,
    /// `missing_base_fraction`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub missing_base_fraction: Option<f64>,
    /// `density_ratio`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub density_ratio: Option<f64>,
    /// `scale_error_fraction`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale_error_fraction: Option<f64>,
    /// A misregistration rotation by this angle about `base_rotation_axis` \[rad\].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_rotation_rad: Option<f64>,
    /// Its axis (default: the sweep's `base_rotation_axis`, else `y`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub base_rotation_axis: Option<Axis>,
}

impl ErrorModel {
    /// The id suffix: empty when nothing is set (so the ids of sweeps without these axes are
    /// what they were), else `;key=value` for each key that is set.
    pub fn id(&self) -> String {
        let x = |k: &str, v: Option<f64>| v.map_or(String::new(), |v| format!(";{k}={}", num(v)));
        let axis = self.base_rotation_axis.unwrap_or(Axis::Y);
        [
            x("correlated_sd_m", self.correlated_sd_m),
            x("correlation_length_m", self.correlation_length_m),
            self.outlier_count.map_or(String::new(), |k| format!(";outlier_count={k}")),
            x("outlier_size_m", self.outlier_size_m),
            x("missing_tip_fraction", self.missing_tip_fraction),
            x("missing_base_fraction", self.missing_base_fraction),
            x("density_ratio", self.density_ratio),
            x("scale_error_fraction", self.scale_error_fraction),
            x(&format!("base_rotation_{}_rad", axis.name()), self.base_rotation_rad),
        ]
        .concat()
    }

    /// Set the keys of this model in `spec` (not `noise_sd_m`: that is the cell's noise).
    pub fn apply(&self, spec: &mut ObservationSpec) {
        let set = |v: Option<f64>, into: &mut f64| {
            if let Some(v) = v {
                *into = v;
            }
        };
        set(self.correlated_sd_m, &mut spec.correlated_sd_m);
        set(self.correlation_length_m, &mut spec.correlation_length_m);
        set(self.outlier_size_m, &mut spec.outlier_size_m);
        set(self.missing_tip_fraction, &mut spec.missing_tip_fraction);
        set(self.missing_base_fraction, &mut spec.missing_base_fraction);
        set(self.density_ratio, &mut spec.density_ratio);
        set(self.scale_error_fraction, &mut spec.scale_error_fraction);
        if let Some(k) = self.outlier_count {
            spec.outlier_count = k;
        }
        if let Some(angle) = self.base_rotation_rad {
            let mut theta = nalgebra::Vector3::zeros();
            theta[self.base_rotation_axis.unwrap_or(Axis::Y).index()] = angle;
            spec.base_rotation_rad = theta;
        }
    }
}

fn default_model() -> SweepModel {
    SweepModel::Both
}
fn default_terms() -> Vec<FourierTerms> {
    vec![FourierTerms::Order(crate::run::FOURIER_ORDER)]
}
fn default_seeds() -> u64 {
    1
}
fn default_tau() -> Vec<f64> {
    vec![FourierPenalty::DEFAULT.tau]
}
fn default_rho() -> Vec<f64> {
    vec![FourierPenalty::DEFAULT.rho]
}
fn default_prune_z() -> Vec<f64> {
    vec![FourierPenalty::DEFAULT.prune_z]
}
fn default_max_forces() -> usize {
    6
}

/// The default sequential tolerance factor (see `estimate::dirac::default_tolerance_m`).
pub const DEFAULT_TOL_FACTOR: f64 = 1.3;

impl Default for SweepSpec {
    fn default() -> Self {
        Self {
            scenarios: Vec::new(),
            model: default_model(),
            terms: default_terms(),
            tol_factor: Vec::new(),
            tol_m: Vec::new(),
            noise_m: Vec::new(),
            points: Vec::new(),
            tension_scale: Vec::new(),
            noise_known: Vec::new(),
            base_known: Vec::new(),
            at_discs: Vec::new(),
            seeds: default_seeds(),
            fourier_tau: default_tau(),
            fourier_sparsity: default_rho(),
            fourier_prune_z: default_prune_z(),
            max_forces: default_max_forces(),
            engine: Vec::new(),
            friction: Vec::new(),
            segments: Vec::new(),
            dirac_rule: Vec::new(),
            alpha: Vec::new(),
            correlated_sd_m: Vec::new(),
            correlation_length_m: Vec::new(),
            outlier_count: Vec::new(),
            outlier_size_m: Vec::new(),
            missing_tip_fraction: Vec::new(),
            missing_base_fraction: Vec::new(),
            density_ratio: Vec::new(),
            scale_error_fraction: Vec::new(),
            base_rotation_rad: Vec::new(),
            base_rotation_axis: None,
            errors: Vec::new(),
            camera_views: Vec::new(),
            camera_resolution_scale: Vec::new(),
            camera_blur_px: Vec::new(),
            camera_noise_dn: Vec::new(),
            camera_jpeg_quality: Vec::new(),
            camera_method: Vec::new(),
            camera_focal_error_fraction: Vec::new(),
            camera_distance_error_m: Vec::new(),
            camera_roll_error_rad: Vec::new(),
            camera_k1_error: Vec::new(),
            cameras: Vec::new(),
        }
    }
}

/// A `[sweep]` TOML file.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct SweepFile {
    sweep: SweepSpec,
}

/// The sequential tolerance of a Dirac cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Tolerance {
    /// A multiple of the noise RMS estimated from the data.
    Factor(f64),
    /// Metres.
    Metres(f64),
}

/// How a cell's truth is made: the engine, the peg friction and the rapier segments, each
/// `None` for the scenario's own.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TruthVariant {
    /// The engine (None: the scenario's `[engine] kind`).
    pub engine: Option<EngineKind>,
    /// Coulomb μ of every peg (None: each peg's own).
    pub friction: Option<f64>,
    /// Rapier segments (None: the scenario's; always None for a cosserat cell).
    pub segments: Option<usize>,
    /// Every tendon's tension × this (None: the scenario's own).
    pub tension_scale: Option<f64>,
}

impl TruthVariant {
    /// The id suffix: empty for the scenario's own truth (so the ids of sweeps without these
    /// axes are what they were before them), else `;engine=…;friction=…;segments=…` for the
    /// parts that are set.
    pub fn id(&self) -> String {
        let mut s = String::new();
        if let Some(e) = self.engine {
            s += &format!(";engine={}", e.name());
        }
        if let Some(mu) = self.friction {
            s += &format!(";friction={}", num(mu));
        }
        if let Some(n) = self.segments {
            s += &format!(";segments={n}");
        }
        if let Some(k) = self.tension_scale {
            s += &format!(";tension_scale={}", num(k));
        }
        s
    }

    /// The scenario as this variant solves it.
    pub fn apply(&self, scenario: &Scenario) -> anyhow::Result<Scenario> {
        let mut sc = scenario.clone();
        if let Some(e) = self.engine {
            sc = sc.with_engine(e);
        }
        if let Some(mu) = self.friction {
            for p in &mut sc.pegs {
                p.friction = mu;
            }
        }
        if let Some(n) = self.segments {
            sc.engine.rapier.segments = n;
        }
        if let Some(k) = self.tension_scale {
            sc = sc.with_tension_scale(k)?;
        }
        Ok(sc)
    }
}

/// One cell of the grid: everything but the scenario and the seed.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Cell {
    /// The model and its settings.
    pub model: CellModel,
    /// Noise sd \[m\] (None: the scenario's own).
    pub noise_m: Option<f64>,
    /// Observed points (None: the scenario's own).
    pub points: Option<usize>,
    /// How the truth is made.
    pub truth: TruthVariant,
    /// The error model of the observation (nothing set: the scenario's own).
    pub observation: ErrorModel,
    /// The camera of a photographed scenario (nothing set: the scenario's own).
    pub camera: CameraVariant,
    /// What the estimator is told beyond the rod file (nothing: the scenario's own).
    pub told: Told,
}

/// The model of a cell.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CellModel {
    /// Fourier series of order N.
    Fourier {
        /// Order N.
        order: usize,
        /// Roughness τ and sparsity ρ.
        penalty: FourierPenalty,
    },
    /// Fourier series with the order and penalty chosen by BIC (`--terms auto`; the sparse
    /// candidate at the default order, lowered to what the points support).
    FourierAuto {
        /// Roughness τ and sparsity ρ of the sparse candidate.
        penalty: FourierPenalty,
    },
    /// Sequential sliding Dirac deltas with a tolerance.
    Dirac {
        /// The tolerance.
        tolerance: Tolerance,
    },
    /// Sequential sliding Dirac deltas, each added force kept by the F-test at the false-alarm
    /// rate `alpha`.
    DiracFTest {
        /// The F-test's false-alarm rate α.
        alpha: f64,
    },
    /// `--model auto`: the point forces (F-test at `alpha`) or the Fourier family (order
    /// chosen), the lower BIC.
    Auto {
        /// Roughness τ and sparsity ρ of the sparse Fourier candidate.
        penalty: FourierPenalty,
        /// The F-test's false-alarm rate α of the point-force candidate.
        alpha: f64,
    },
}

/// The id suffix of what the estimator is told: empty for nothing (the ids of sweeps without
/// these axes are what they were), else `;noise_known`, `;base_known=true|false` and
/// `;at_discs`.
fn told_id(t: &Told) -> String {
    let mut s = String::new();
    if t.noise {
        s += ";noise_known";
    }
    if let Some(b) = t.base {
        s += &format!(";base_known={b}");
    }
    if t.at_discs {
        s += ";at_discs";
    }
    s
}

fn num(x: f64) -> String {
    format!("{x:e}")
}

impl CellModel {
    /// The F-test's false-alarm rate of the cells that use it.
    pub fn alpha(&self) -> Option<f64> {
        match *self {
            Self::DiracFTest { alpha } | Self::Auto { alpha, .. } => Some(alpha),
            Self::Fourier { .. } | Self::FourierAuto { .. } | Self::Dirac { .. } => None,
        }
    }

    /// The count rule of the sequential procedure, for the cells that run it.
    pub fn dirac_rule(&self) -> Option<DiracRule> {
        match self {
            Self::Dirac { .. } => Some(DiracRule::Tolerance),
            Self::DiracFTest { .. } | Self::Auto { .. } => Some(DiracRule::Ftest),
            Self::Fourier { .. } | Self::FourierAuto { .. } => None,
        }
    }
}

impl Cell {
    /// Stable text id of the cell, used as its key in `rows.csv`, `summary.csv` and `regress`.
    pub fn id(&self) -> String {
        let pen = |p: FourierPenalty| format!("tau={};rho={};prune={}", num(p.tau), num(p.rho), num(p.prune_z));
        let model = match self.model {
            CellModel::Fourier { order, penalty } => format!("fourier;terms={order};{}", pen(penalty)),
            CellModel::FourierAuto { penalty } => format!("fourier;terms=auto;{}", pen(penalty)),
            CellModel::Dirac { tolerance: Tolerance::Factor(f) } => format!("dirac;tol_factor={}", num(f)),
            CellModel::Dirac { tolerance: Tolerance::Metres(t) } => format!("dirac;tol_m={}", num(t)),
            CellModel::DiracFTest { alpha } => format!("dirac;ftest_alpha={}", num(alpha)),
            CellModel::Auto { penalty, alpha } => format!("auto;ftest_alpha={};{}", num(alpha), pen(penalty)),
        };
        let noise = self.noise_m.map_or("scenario".into(), num);
        let points = self.points.map_or("scenario".into(), |p| p.to_string());
        format!(
            "{model};noise_m={noise};points={points}{}{}{}{}",
            self.observation.id(),
            self.camera.id(),
            self.truth.id(),
            told_id(&self.told)
        )
    }

    /// The trial model of the cell; `sparse_order`: the order of the sparse Fourier candidate
    /// of the automatic models (the default order the observation supports).
    pub fn trial_model(
        &self,
        spec: &SweepSpec,
        sparse_order: usize,
        noise_estimate_m: impl FnOnce() -> f64,
    ) -> TrialModel {
        let max_forces = spec.max_forces;
        match self.model {
            CellModel::Fourier { order, penalty } => TrialModel::Fourier { order, penalty },
            CellModel::FourierAuto { penalty } => TrialModel::FourierAuto { order: sparse_order, penalty },
            CellModel::Dirac { tolerance } => TrialModel::Dirac {
                rule: CountRule::Tolerance {
                    rms_m: match tolerance {
                        Tolerance::Factor(f) => f * noise_estimate_m(),
                        Tolerance::Metres(t) => t,
                    },
                },
                max_forces,
            },
            CellModel::DiracFTest { alpha } => TrialModel::Dirac { rule: CountRule::FTest { alpha }, max_forces },
            CellModel::Auto { penalty, alpha } => TrialModel::Auto { alpha, max_forces, order: sparse_order, penalty },
        }
    }
}

impl SweepSpec {
    /// Read a `[sweep]` table.
    pub fn from_toml(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
        let f: SweepFile =
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("invalid sweep file {}: {e}", path.display()))?;
        Ok(f.sweep)
    }

    /// Check the values; a clear message for each bad one.
    pub fn validate(&self) -> anyhow::Result<()> {
        let max = crate::rod::loads::MAX_FOURIER_ORDER;
        if let Some(k) = self.tension_scale.iter().find(|k| !(k.is_finite() && (0.0..=100.0).contains(*k))) {
            anyhow::bail!("invalid `tension_scale` {k}: a factor on every tendon's tension, in [0, 100]");
        }
        if self.noise_known.contains(&true) && !self.camera_views.iter().all(|&v| v == 0) {
            anyhow::bail!(
                "`noise_known` with photographed cells (`camera_views`): a photograph's error is not an iid noise \
                 the estimator could be told; drop one"
            );
        }
        if self.at_discs.contains(&true) && self.model != SweepModel::Dirac {
            anyhow::bail!(
                "`at_discs` places point forces at the discs: it needs `model = \"dirac\"` (the Fourier series and \
                 `auto` have no point forces to place)"
            );
        }
        if self.model.fourier() {
            anyhow::ensure!(
                !self.terms.is_empty(),
                "the sweep needs at least one Fourier order (`--terms`, e.g. `5,21` or `auto`)"
            );
            if let Some(n) = self.terms.iter().filter_map(|t| t.order()).find(|&n| n == 0 || n > max) {
                anyhow::bail!("invalid Fourier order {n} in `terms`: must lie in 1..={max} (or be \"auto\")");
            }
        }
        if self.model.dirac()
            && !self.dirac_rule.is_empty()
            && !self.dirac_rule.contains(&DiracRule::Tolerance)
            && let Some(x) = self.tol_factor.iter().chain(&self.tol_m).next()
        {
            anyhow::bail!(
                "a sequential tolerance ({x} in `tol_factor`/`tol_m`) is given, but `dirac_rule` lacks \"tolerance\": \
                 it would not be used; add \"tolerance\" to `dirac_rule` (`--dirac-rule tolerance,ftest`) or drop the \
                 tolerances"
            );
        }
        for &a in &self.alpha {
            crate::trial::check_alpha("`alpha` (`--alpha`)", a)?;
        }
        let ftest_cells = (self.model.dirac() && self.dirac_rule.contains(&DiracRule::Ftest)) || self.model.auto();
        if let Some(a) = self.alpha.first().filter(|_| !ftest_cells) {
            anyhow::bail!(
                "a false-alarm rate ({a} in `alpha`) is given, but no cell runs the F-test: it would not be used; add \
                 \"ftest\" to `dirac_rule` (`--dirac-rule ftest`) or `model = \"auto\"`, or drop `alpha`"
            );
        }
        for (name, v) in [("tol_factor", &self.tol_factor), ("tol_m", &self.tol_m), ("noise_m", &self.noise_m)] {
            if let Some(x) = v.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
                anyhow::bail!("invalid `{name}` value {x}: must be finite and ≥ 0");
            }
        }
        if let Some(x) = self.tol_factor.iter().chain(&self.tol_m).find(|x| **x <= 0.0) {
            anyhow::bail!("invalid tolerance {x}: must be > 0");
        }
        if let Some(t) = self.noise_m.iter().find(|&&x| x > 0.01) {
            anyhow::bail!("noise sd {t} m is over 10 mm: give `noise_m` in metres (e.g. 0.00008 for 0.08 mm)");
        }
        if let Some(p) = self.points.iter().find(|&&p| p < 10) {
            anyhow::bail!("invalid point count {p}: the fit needs at least 10 points");
        }
        if let Some(&p) = self.points.iter().find(|&&p| p > crate::limits::MAX_POINTS) {
            crate::limits::check_points("points", p)?;
        }
        anyhow::ensure!(self.seeds >= 1, "`seeds` must be at least 1");
        crate::limits::check_seeds("seeds", self.seeds)?;
        crate::limits::check_point_forces("max_forces", self.max_forces)?;
        if let Some(t) = self.fourier_tau.iter().find(|t| !(t.is_finite() && **t >= 0.0)) {
            anyhow::bail!("invalid `fourier_tau` {t}: must be finite and ≥ 0 (0 switches the penalty off)");
        }
        if let Some(t) = self.fourier_sparsity.iter().find(|t| !(t.is_finite() && **t >= 0.0)) {
            anyhow::bail!("invalid `fourier_sparsity` {t}: must be finite and ≥ 0 (0 switches the penalty off)");
        }
        if let Some(t) = self.fourier_prune_z.iter().find(|t| !(t.is_finite() && **t >= 0.0)) {
            anyhow::bail!("invalid `fourier_prune_z` {t}: must be finite and ≥ 0 (0 switches pruning off)");
        }
        if self.model.fourier() || self.model.auto() {
            anyhow::ensure!(!self.fourier_tau.is_empty(), "the sweep needs at least one `fourier_tau`");
            anyhow::ensure!(!self.fourier_sparsity.is_empty(), "the sweep needs at least one `fourier_sparsity`");
            anyhow::ensure!(!self.fourier_prune_z.is_empty(), "the sweep needs at least one `fourier_prune_z`");
        }
        anyhow::ensure!(self.max_forces >= 1, "`max_forces` must be at least 1");
        if let Some(e) = self.engine.iter().find(|e| !e.available()) {
            anyhow::bail!(
                "invalid `engine` {e}: this build has no rapier engine; rebuild with the default features (cargo \
                 feature `rapier`)"
            );
        }
        if let Some(mu) = self.friction.iter().find(|mu| !(mu.is_finite() && (0.0..=5.0).contains(*mu))) {
            anyhow::bail!("invalid `friction` {mu}: a Coulomb coefficient must lie in [0, 5]");
        }
        let max = crate::limits::MAX_SEGMENTS;
        if let Some(n) = self.segments.iter().find(|n| !(2..=max).contains(*n)) {
            anyhow::bail!(
                "invalid `segments` {n}: the rapier chain needs 2..={max} segments (its cost per step grows as N³: \
                 160 segments take 50 s for one Table I case)"
            );
        }
        if !self.engine.is_empty() && self.engine.iter().all(|e| *e == EngineKind::Cosserat) {
            if let Some(mu) = self.friction.iter().find(|mu| **mu > 0.0) {
                anyhow::bail!(
                    "`friction` {mu} with `engine` = cosserat only: the cosserat engine is frictionless; add \
                     rapier to `engine` (e.g. `--engine cosserat,rapier`)"
                );
            }
            anyhow::ensure!(
                self.segments.is_empty(),
                "`segments` with `engine` = cosserat only: segments apply to the rapier chain; add rapier to `engine`"
            );
        }
        self.validate_error_models()?;
        self.validate_cameras()
    }

    /// The error-model axes and `errors` entries: values of the right sign, each key set in one
    /// place. (Each cell's settings are checked against each scenario by `sweep` before it
    /// runs, [`ObservationSpec::check_error_models`].)
    fn validate_error_models(&self) -> anyhow::Result<()> {
        let finite = |name: &str, v: &[f64]| -> anyhow::Result<()> {
            if let Some(x) = v.iter().find(|x| !x.is_finite()) {
                anyhow::bail!("invalid `{name}` value {x}: must be finite");
            }
            Ok(())
        };
        for (name, v) in [
            ("correlated_sd_m", &self.correlated_sd_m),
            ("correlation_length_m", &self.correlation_length_m),
            ("outlier_size_m", &self.outlier_size_m),
            ("missing_tip_fraction", &self.missing_tip_fraction),
            ("missing_base_fraction", &self.missing_base_fraction),
        ] {
            finite(name, v)?;
            if let Some(x) = v.iter().find(|x| **x < 0.0) {
                anyhow::bail!("invalid `{name}` value {x}: must be ≥ 0");
            }
        }
        for (name, v) in [
            ("density_ratio", &self.density_ratio),
            ("scale_error_fraction", &self.scale_error_fraction),
            ("base_rotation_rad", &self.base_rotation_rad),
        ] {
            finite(name, v)?;
        }
        if let Some(x) = self.density_ratio.iter().find(|x| **x <= 0.0) {
            anyhow::bail!("invalid `density_ratio` value {x}: a ratio of spacings must be > 0");
        }
        for (i, e) in self.errors.iter().enumerate() {
            let set = |v: bool, axis: bool, key: &str| -> anyhow::Result<()> {
                anyhow::ensure!(
                    !(v && axis),
                    "`{key}` is set both in `errors[{i}]` and as a sweep axis: set it in one place"
                );
                Ok(())
            };
            set(e.noise_sd_m.is_some(), !self.noise_m.is_empty(), "noise_sd_m` / `noise_m")?;
            set(e.correlated_sd_m.is_some(), !self.correlated_sd_m.is_empty(), "correlated_sd_m")?;
            set(e.correlation_length_m.is_some(), !self.correlation_length_m.is_empty(), "correlation_length_m")?;
            set(e.outlier_count.is_some(), !self.outlier_count.is_empty(), "outlier_count")?;
            set(e.outlier_size_m.is_some(), !self.outlier_size_m.is_empty(), "outlier_size_m")?;
            set(e.missing_tip_fraction.is_some(), !self.missing_tip_fraction.is_empty(), "missing_tip_fraction")?;
            set(e.missing_base_fraction.is_some(), !self.missing_base_fraction.is_empty(), "missing_base_fraction")?;
            set(e.density_ratio.is_some(), !self.density_ratio.is_empty(), "density_ratio")?;
            set(e.scale_error_fraction.is_some(), !self.scale_error_fraction.is_empty(), "scale_error_fraction")?;
            set(e.base_rotation_rad.is_some(), !self.base_rotation_rad.is_empty(), "base_rotation_rad")?;
            if let Some(x) = e.noise_sd_m.filter(|x| !(x.is_finite() && (0.0..=0.01).contains(x))) {
                anyhow::bail!("invalid `errors[{i}].noise_sd_m` {x}: must lie in [0, 0.01] m (0.05 mm is 5e-5)");
            }
        }
        Ok(())
    }

    /// The error models in grid order: each `errors` entry (or the scenario's own), crossed
    /// with the axes `correlated_sd_m`, `correlation_length_m`, `outlier_count`,
    /// `outlier_size_m`, `missing_tip_fraction`, `missing_base_fraction`, `density_ratio`,
    /// `scale_error_fraction` and `base_rotation_rad`, in that order.
    pub fn error_models(&self) -> Vec<ErrorModel> {
        let mut out: Vec<ErrorModel> =
            if self.errors.is_empty() { vec![ErrorModel::default()] } else { self.errors.clone() };
        let axis = self.base_rotation_axis;
        for e in &mut out {
            if e.base_rotation_rad.is_some() {
                e.base_rotation_axis = e.base_rotation_axis.or(axis);
            }
        }
        fn cross<T: Copy>(out: Vec<ErrorModel>, values: &[T], set: impl Fn(&mut ErrorModel, T)) -> Vec<ErrorModel> {
            if values.is_empty() {
                return out;
            }
            let mut next = Vec::with_capacity(out.len() * values.len());
            for e in out {
                for &v in values {
                    let mut e = e;
                    set(&mut e, v);
                    next.push(e);
                }
            }
            next
        }
        out = cross(out, &self.correlated_sd_m, |e, v| e.correlated_sd_m = Some(v));
        out = cross(out, &self.correlation_length_m, |e, v| e.correlation_length_m = Some(v));
        out = cross(out, &self.outlier_count, |e, v| e.outlier_count = Some(v));
        out = cross(out, &self.outlier_size_m, |e, v| e.outlier_size_m = Some(v));
        out = cross(out, &self.missing_tip_fraction, |e, v| e.missing_tip_fraction = Some(v));
        out = cross(out, &self.missing_base_fraction, |e, v| e.missing_base_fraction = Some(v));
        out = cross(out, &self.density_ratio, |e, v| e.density_ratio = Some(v));
        out = cross(out, &self.scale_error_fraction, |e, v| e.scale_error_fraction = Some(v));
        out = cross(out, &self.base_rotation_rad, |e, v| {
            e.base_rotation_rad = Some(v);
            e.base_rotation_axis = Some(axis.unwrap_or(Axis::Y));
        });
        out
    }

    /// The camera variants in grid order: each `cameras` entry (or the scenario's own), crossed
    /// with the axes `camera_views`, `camera_resolution_scale`, `camera_blur_px`,
    /// `camera_noise_dn`, `camera_jpeg_quality`, `camera_method`,
    /// `camera_focal_error_fraction`, `camera_distance_error_m`, `camera_roll_error_rad` and
    /// `camera_k1_error`, in that order.
    pub fn camera_variants(&self) -> Vec<CameraVariant> {
        fn cross<T: Copy>(
            out: Vec<CameraVariant>,
            values: &[T],
            set: impl Fn(&mut CameraVariant, T),
        ) -> Vec<CameraVariant> {
            if values.is_empty() {
                return out;
            }
            let mut next = Vec::with_capacity(out.len() * values.len());
            for c in out {
                for &v in values {
                    let mut c = c;
                    set(&mut c, v);
                    next.push(c);
                }
            }
            next
        }
        let mut out = if self.cameras.is_empty() { vec![CameraVariant::default()] } else { self.cameras.clone() };
        out = cross(out, &self.camera_views, |c, v| c.views = Some(v));
        out = cross(out, &self.camera_resolution_scale, |c, v| c.resolution_scale = Some(v));
        out = cross(out, &self.camera_blur_px, |c, v| c.blur_px = Some(v));
        out = cross(out, &self.camera_noise_dn, |c, v| c.noise_dn = Some(v));
        out = cross(out, &self.camera_jpeg_quality, |c, v| c.jpeg_quality = Some(v));
        out = cross(out, &self.camera_method, |c, v| c.method = Some(v));
        out = cross(out, &self.camera_focal_error_fraction, |c, v| c.focal_error_fraction = Some(v));
        out = cross(out, &self.camera_distance_error_m, |c, v| c.distance_error_m = Some(v));
        out = cross(out, &self.camera_roll_error_rad, |c, v| c.roll_error_rad = Some(v));
        out = cross(out, &self.camera_k1_error, |c, v| c.k1_error = Some(v));
        // Without a camera the other camera settings mean nothing: one points cell.
        let mut seen = std::collections::HashSet::new();
        out.into_iter()
            .map(|c| if c.photographs() { c } else { CameraVariant { views: Some(0), ..Default::default() } })
            .filter(|c| seen.insert(c.id()))
            .collect()
    }

    /// The camera axes and `cameras` entries: values in range, each key set in one place.
    fn validate_cameras(&self) -> anyhow::Result<()> {
        let axes: [(&str, bool); 10] = [
            ("views", !self.camera_views.is_empty()),
            ("resolution_scale", !self.camera_resolution_scale.is_empty()),
            ("blur_px", !self.camera_blur_px.is_empty()),
            ("noise_dn", !self.camera_noise_dn.is_empty()),
            ("jpeg_quality", !self.camera_jpeg_quality.is_empty()),
            ("method", !self.camera_method.is_empty()),
            ("focal_error_fraction", !self.camera_focal_error_fraction.is_empty()),
            ("distance_error_m", !self.camera_distance_error_m.is_empty()),
            ("roll_error_rad", !self.camera_roll_error_rad.is_empty()),
            ("k1_error", !self.camera_k1_error.is_empty()),
        ];
        for (i, c) in self.cameras.iter().enumerate() {
            let set = [
                c.views.is_some(),
                c.resolution_scale.is_some(),
                c.blur_px.is_some(),
                c.noise_dn.is_some(),
                c.jpeg_quality.is_some(),
                c.method.is_some(),
                c.focal_error_fraction.is_some(),
                c.distance_error_m.is_some(),
                c.roll_error_rad.is_some(),
                c.k1_error.is_some(),
            ];
            for ((key, axis), entry) in axes.iter().zip(set) {
                anyhow::ensure!(
                    !(entry && *axis),
                    "`{key}` is set both in `cameras[{i}]` and as the sweep axis `camera_{key}`: set it in one place"
                );
            }
        }
        for c in self.camera_variants() {
            let id = c.id();
            let check = |name: &str, v: Option<f64>, lo: f64, hi: f64| -> anyhow::Result<()> {
                if let Some(x) = v.filter(|x| !(x.is_finite() && (lo..=hi).contains(x))) {
                    anyhow::bail!("invalid camera `{name}` {x} (cell {id}): must lie in [{lo}, {hi}]");
                }
                Ok(())
            };
            if let Some(v) = c.views.filter(|v| *v > 2) {
                anyhow::bail!("invalid `camera_views` {v}: 0 (points, no camera), 1 or 2");
            }
            check("resolution_scale", c.resolution_scale, 0.05, 4.0)?;
            check("blur_px", c.blur_px, 0.0, 50.0)?;
            check("noise_dn", c.noise_dn, 0.0, 50.0)?;
            check("focal_error_fraction", c.focal_error_fraction, -0.5, 0.5)?;
            check("distance_error_m", c.distance_error_m, -0.1, 0.1)?;
            check("roll_error_rad", c.roll_error_rad, -0.2, 0.2)?;
            check("k1_error", c.k1_error, -1.0, 1.0)?;
            if let Some(q) = c.jpeg_quality.filter(|q| !(1..=100).contains(q)) {
                anyhow::bail!("invalid `camera_jpeg_quality` {q}: must lie in 1-100");
            }
        }
        Ok(())
    }

    /// What the estimator is told, in grid order: `noise_known` × `base_known` × `at_discs`.
    pub fn told_variants(&self) -> Vec<Told> {
        let noise = if self.noise_known.is_empty() { vec![false] } else { self.noise_known.clone() };
        let base: Vec<Option<bool>> =
            if self.base_known.is_empty() { vec![None] } else { self.base_known.iter().map(|&b| Some(b)).collect() };
        let discs = if self.at_discs.is_empty() { vec![false] } else { self.at_discs.clone() };
        let mut out = Vec::new();
        for &noise in &noise {
            for &base in &base {
                out.extend(discs.iter().map(|&at_discs| Told { noise, base, at_discs }));
            }
        }
        out
    }

    /// The truth variants in grid order: engines × friction × segments. A cosserat variant has
    /// no segments and no μ > 0 (it is frictionless; such cells would only fail).
    pub fn truth_variants(&self) -> Vec<TruthVariant> {
        fn axis<T: Copy>(v: &[T]) -> Vec<Option<T>> {
            if v.is_empty() { vec![None] } else { v.iter().map(|&x| Some(x)).collect() }
        }
        let mut out: Vec<TruthVariant> = Vec::new();
        for engine in axis(&self.engine) {
            for friction in axis(&self.friction) {
                if engine == Some(EngineKind::Cosserat) && friction.is_some_and(|mu| mu > 0.0) {
                    continue;
                }
                for segments in axis(&self.segments) {
                    let segments = if engine == Some(EngineKind::Cosserat) { None } else { segments };
                    for tension_scale in axis(&self.tension_scale) {
                        let v = TruthVariant { engine, friction, segments, tension_scale };
                        if !out.iter().any(|o| o.id() == v.id()) {
                            out.push(v);
                        }
                    }
                }
            }
        }
        out
    }

    /// The F-test's false-alarm rates of the `ftest` and `auto` cells: `alpha`, or the default
    /// [`crate::estimate::DEFAULT_ALPHA`] when it is empty.
    pub fn alphas(&self) -> Vec<f64> {
        if self.alpha.is_empty() { vec![crate::estimate::DEFAULT_ALPHA] } else { self.alpha.clone() }
    }

    /// The same grid with `alpha = [DEFAULT_ALPHA]` written as the empty default, so that the
    /// manifest of a sweep that names the default α is that of one that leaves `alpha` out (and
    /// either resumes the other's directory).
    pub fn normalized(&self) -> Self {
        let default = self.alpha.len() == 1 && self.alpha[0].to_bits() == crate::estimate::DEFAULT_ALPHA.to_bits();
        Self { alpha: if default { Vec::new() } else { self.alpha.clone() }, ..self.clone() }
    }

    /// The Fourier penalties in grid order: sparsity × pruning × roughness.
    fn penalties(&self) -> Vec<FourierPenalty> {
        let mut out = Vec::new();
        for &rho in &self.fourier_sparsity {
            // Pruning acts on the sparsity weight: without it every z is the same cell.
            let mut zs: Vec<f64> = self.fourier_prune_z.iter().map(|&z| if rho > 0.0 { z } else { 0.0 }).collect();
            zs.dedup_by(|a, b| a.to_bits() == b.to_bits());
            for &prune_z in &zs {
                for &tau in &self.fourier_tau {
                    out.push(FourierPenalty { tau, rho, prune_z });
                }
            }
        }
        out
    }

    /// The cells in grid order: truth variants (engine × friction × segments) × models
    /// (Fourier roughness × orders with `auto` where it is listed, then Dirac tolerances, then
    /// the Dirac F-test per α, then `--model auto` per Fourier penalty and α) × noise × points
    /// × error models ([`Self::error_models`]).
    pub fn cells(&self) -> Vec<Cell> {
        let mut models = Vec::new();
        if self.model.fourier() {
            for penalty in self.penalties() {
                models.extend(self.terms.iter().map(|&t| match t {
                    FourierTerms::Order(order) => CellModel::Fourier { order, penalty },
                    FourierTerms::Auto => CellModel::FourierAuto { penalty },
                }));
            }
        }
        if self.model.dirac() {
            let rules = if self.dirac_rule.is_empty() { vec![DiracRule::Tolerance] } else { self.dirac_rule.clone() };
            if rules.contains(&DiracRule::Tolerance) {
                let mut tols: Vec<Tolerance> = self.tol_factor.iter().map(|&f| Tolerance::Factor(f)).collect();
                tols.extend(self.tol_m.iter().map(|&t| Tolerance::Metres(t)));
                if tols.is_empty() {
                    tols.push(Tolerance::Factor(DEFAULT_TOL_FACTOR));
                }
                models.extend(tols.into_iter().map(|tolerance| CellModel::Dirac { tolerance }));
            }
            if rules.contains(&DiracRule::Ftest) {
                models.extend(self.alphas().into_iter().map(|alpha| CellModel::DiracFTest { alpha }));
            }
        }
        if self.model.auto() {
            for penalty in self.penalties() {
                models.extend(self.alphas().into_iter().map(|alpha| CellModel::Auto { penalty, alpha }));
            }
        }
        let noises: Vec<Option<f64>> =
            if self.noise_m.is_empty() { vec![None] } else { self.noise_m.iter().map(|&x| Some(x)).collect() };
        let points: Vec<Option<usize>> =
            if self.points.is_empty() { vec![None] } else { self.points.iter().map(|&x| Some(x)).collect() };
        let errors = self.error_models();
        let cameras = self.camera_variants();
        let told = self.told_variants();
        let mut cells = Vec::new();
        for truth in self.truth_variants() {
            for &model in &models {
                for &noise_m in &noises {
                    for &p in &points {
                        for e in &errors {
                            for &camera in &cameras {
                                let noise_m = e.noise_sd_m.or(noise_m);
                                let observation = ErrorModel { noise_sd_m: None, ..*e };
                                for &told in &told {
                                    cells.push(Cell { model, noise_m, points: p, truth, observation, camera, told });
                                }
                            }
                        }
                    }
                }
            }
        }
        // A value listed twice (`--terms 5,5`) is one cell, run and counted once.
        let mut seen = std::collections::HashSet::new();
        cells.retain(|c| seen.insert(c.id()));
        cells
    }
}

/// Parse a list of integers: comma-separated items, each `a` or an inclusive range `a..b`.
pub fn parse_usize_list(text: &str) -> Result<Vec<usize>, String> {
    let mut out = Vec::new();
    for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        if let Some((a, b)) = item.split_once("..") {
            let b = b.trim_start_matches('=');
            let (a, b): (usize, usize) = (
                a.trim().parse().map_err(|_| format!("`{item}`: `{a}` is not a whole number"))?,
                b.trim().parse().map_err(|_| format!("`{item}`: `{b}` is not a whole number"))?,
            );
            if a > b {
                return Err(format!("`{item}`: the range is empty"));
            }
            // Counted before it is expanded: `1..4000000000` would allocate 32 GB.
            let max = crate::limits::MAX_SWEEP_ITEMS;
            let values = (b - a) as u128 + 1 + out.len() as u128;
            if values > max as u128 {
                return Err(format!(
                    "`{item}` has {} values, over the limit of {max} work items of a sweep: use a shorter range",
                    (b - a) as u128 + 1
                ));
            }
            out.extend(a..=b);
        } else {
            out.push(item.parse().map_err(|_| format!("`{item}` is not a whole number"))?);
        }
    }
    if out.is_empty() {
        return Err("the list is empty".into());
    }
    Ok(out)
}

/// Parse `--terms`: comma-separated items, each `auto`, a whole number or an inclusive range
/// `a..b` (e.g. `1..40`, `5,21,auto`).
pub fn parse_terms_list(text: &str) -> Result<Vec<FourierTerms>, String> {
    let mut out = Vec::new();
    for item in text.split(',').map(str::trim).filter(|s| !s.is_empty()) {
        if item.eq_ignore_ascii_case("auto") {
            out.push(FourierTerms::Auto);
        } else {
            let n = parse_usize_list(item).map_err(|e| format!("{e} (nor `auto`)"))?;
            out.extend(n.into_iter().map(FourierTerms::Order));
        }
    }
    if out.is_empty() {
        return Err("the list is empty".into());
    }
    Ok(out)
}

/// Parse a comma-separated list of numbers.
pub fn parse_f64_list(text: &str) -> Result<Vec<f64>, String> {
    let v: Result<Vec<f64>, String> = text
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty())
        .map(|s| s.parse::<f64>().map_err(|_| format!("`{s}` is not a number")))
        .collect();
    let v = v?;
    if v.is_empty() {
        return Err("the list is empty".into());
    }
    Ok(v)
}

/// `--shard K/M`: this process runs the work items with index ≡ K (mod M), K in 1..=M.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// K (1-based).
    pub index: usize,
    /// M.
    pub count: usize,
}

impl Shard {
    /// The shard of a Slurm job-array task (`--shard slurm`): K from `SLURM_ARRAY_TASK_ID`
    /// (counted from `SLURM_ARRAY_TASK_MIN`, in steps of `SLURM_ARRAY_TASK_STEP`, defaults 0
    /// and 1), M = `SLURM_ARRAY_TASK_COUNT`. So `--array=0-7` and `--array=1-8` both run
    /// shards 1/8 … 8/8. `var` reads a variable (the environment, or a test's map).
    pub fn from_slurm(var: impl Fn(&str) -> Option<String>) -> Result<Self, String> {
        let get = |name: &str, default: Option<usize>| -> Result<usize, String> {
            match var(name) {
                Some(v) => {
                    v.trim().parse().map_err(|_| format!("`--shard slurm`: {name} = `{v}` is not a whole number"))
                }
                None => default.ok_or_else(|| {
                    format!(
                        "`--shard slurm`: {name} is not set: run it as a Slurm job array (sbatch --array=1-M), or give \
                         --shard K/M"
                    )
                }),
            }
        };
        let id = get("SLURM_ARRAY_TASK_ID", None)?;
        let count = get("SLURM_ARRAY_TASK_COUNT", None)?;
        let min = get("SLURM_ARRAY_TASK_MIN", Some(0))?;
        let step = get("SLURM_ARRAY_TASK_STEP", Some(1))?.max(1);
        if id < min || (id - min) % step != 0 {
            return Err(format!(
                "`--shard slurm`: SLURM_ARRAY_TASK_ID = {id} is not in the array from SLURM_ARRAY_TASK_MIN = {min} in \
                 steps of {step}"
            ));
        }
        let k = (id - min) / step + 1;
        if count == 0 || k > count {
            return Err(format!(
                "`--shard slurm`: task {id} is number {k} of the array, but SLURM_ARRAY_TASK_COUNT = {count}: the \
                 array must be one range (--array=1-M or 0-(M-1))"
            ));
        }
        Ok(Self { index: k, count })
    }
}

impl std::str::FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s.trim().eq_ignore_ascii_case("slurm") {
            return Self::from_slurm(|k| std::env::var(k).ok());
        }
        let (k, m) = s.split_once('/').ok_or_else(|| format!("`{s}`: expected K/M, e.g. 2/8, or `slurm`"))?;
        let k: usize = k.trim().parse().map_err(|_| format!("`{s}`: K is not a whole number"))?;
        let m: usize = m.trim().parse().map_err(|_| format!("`{s}`: M is not a whole number"))?;
        if m == 0 || k == 0 || k > m {
            return Err(format!("`{s}`: need 1 ≤ K ≤ M"));
        }
        Ok(Self { index: k, count: m })
    }
}

impl Shard {
    /// Whether work item `i` (0-based, in grid order) belongs to this shard.
    pub fn owns(&self, i: usize) -> bool {
        i % self.count == self.index - 1
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn slurm_shards_count_from_the_array_start_in_its_steps() {
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| pairs.iter().find(|(n, _)| *n == k).map(|(_, v)| v.to_string())
        };
        // --array=0-14:2, task 4: the third of eight.
        let s = Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_STEP", "2"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
        ]))
        .unwrap();
        assert_eq!((s.index, s.count), (3, 8));
        // --array=1-8, task 8: the last.
        let s = Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "8"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
        ]))
        .unwrap();
        assert_eq!((s.index, s.count), (8, 8));
        let e = Shard::from_slurm(env(&[("SLURM_ARRAY_TASK_ID", "x"), ("SLURM_ARRAY_TASK_COUNT", "8")])).unwrap_err();
        assert!(e.contains("SLURM_ARRAY_TASK_ID = `x`"), "{e}");
        let e = Shard::from_slurm(env(&[
            ("SLURM_ARRAY_TASK_ID", "3"),
            ("SLURM_ARRAY_TASK_MIN", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "8"),
        ]))
        .unwrap_err();
        assert!(e.contains("not in the array"), "{e}");
    }

    #[test]
    fn lists_and_ranges_parse() {
        assert_eq!(parse_usize_list("1..4").unwrap(), vec![1, 2, 3, 4]);
        assert_eq!(parse_usize_list("5,21").unwrap(), vec![5, 21]);
        assert_eq!(parse_usize_list("1..=2, 9").unwrap(), vec![1, 2, 9]);
        assert!(parse_usize_list("4..1").is_err());
        assert!(parse_usize_list("a").is_err());
        assert_eq!(parse_f64_list("8e-5, 1e-4").unwrap(), vec![8e-5, 1e-4]);
        assert!(parse_f64_list("x").is_err());
    }

    #[test]
    fn shards_partition_the_items() {
        let shards: Vec<Shard> = (1..=3).map(|k| format!("{k}/3").parse().unwrap()).collect();
        for i in 0..20 {
            assert_eq!(shards.iter().filter(|s| s.owns(i)).count(), 1);
        }
        assert!("0/3".parse::<Shard>().is_err());
        assert!("4/3".parse::<Shard>().is_err());
    }

    #[test]
    fn cells_cover_the_grid() {
        let spec = SweepSpec {
            model: SweepModel::Both,
            terms: vec![5.into(), 21.into()],
            tol_factor: vec![1.0, 2.0],
            noise_m: vec![4e-5, 8e-5],
            ..Default::default()
        };
        let cells = spec.cells();
        assert_eq!(cells.len(), (2 + 2) * 2);
        let ids: std::collections::BTreeSet<String> = cells.iter().map(Cell::id).collect();
        assert_eq!(ids.len(), cells.len(), "ids are unique");
        // Without the truth axes the ids are those of sweeps from before them.
        assert!(ids.iter().all(|id| !id.contains("engine=") && !id.contains("friction=")));
        // Issue 16: engine × friction without cosserat μ > 0; segments only for rapier.
        let truth = SweepSpec {
            model: SweepModel::Dirac,
            engine: vec![EngineKind::Cosserat, EngineKind::Rapier],
            friction: vec![0.0, 0.3],
            segments: vec![10, 20],
            ..Default::default()
        };
        let ids: Vec<String> = truth.cells().iter().map(Cell::id).collect();
        assert_eq!(ids.len(), 1 + 2 * 2, "{ids:?}");
        assert!(ids[0].ends_with(";engine=cosserat;friction=0e0"), "{}", ids[0]);
        assert!(ids.iter().any(|i| i.ends_with(";engine=rapier;friction=3e-1;segments=20")));
        let bad = SweepSpec { engine: vec![EngineKind::Cosserat], friction: vec![0.1], ..Default::default() };
        assert!(bad.validate().unwrap_err().to_string().contains("frictionless"));
        // Issue 17: repeated values are one cell.
        let terms = [5, 5, 21, 5].map(FourierTerms::Order).to_vec();
        let twice = SweepSpec { model: SweepModel::Fourier, terms, ..Default::default() };
        assert_eq!(twice.cells().len(), 2);
    }

    #[test]
    fn error_models_expand_into_cells_and_leave_the_old_ids_alone() {
        // Issue 24: each error-model axis crosses the others; `errors` entries are cells of
        // their own, crossed with the axes; the ids of sweeps without them are unchanged.
        let plain = SweepSpec { model: SweepModel::Dirac, ..Default::default() };
        assert_eq!(plain.cells()[0].id(), "dirac;tol_factor=1.3e0;noise_m=scenario;points=scenario");
        let json = serde_json::to_string(&plain).unwrap();
        assert!(!json.contains("correlated") && !json.contains("errors") && !json.contains("rotation"), "{json}");
        let axes = SweepSpec {
            correlated_sd_m: vec![0.0, 3e-5],
            outlier_count: vec![0, 3],
            base_rotation_rad: vec![0.01],
            base_rotation_axis: Some(Axis::Z),
            ..plain.clone()
        };
        let ids: Vec<String> = axes.cells().iter().map(Cell::id).collect();
        assert_eq!(ids.len(), 4, "{ids:?}");
        assert!(ids[3].ends_with(";correlated_sd_m=3e-5;outlier_count=3;base_rotation_z_rad=1e-2"), "{}", ids[3]);
        let mut o = ObservationSpec::defaults_for(0.3, 1);
        axes.cells()[3].observation.apply(&mut o);
        assert_eq!((o.correlated_sd_m, o.outlier_count), (3e-5, 3));
        assert_eq!(o.base_rotation_rad, nalgebra::Vector3::new(0.0, 0.0, 0.01));
        let toml_text = r#"
            [sweep]
            model = "dirac"
            density_ratio = [1.0, 3.0]
            [[sweep.errors]]
            noise_sd_m = 1e-5
            correlated_sd_m = 3e-5
            correlation_length_m = 7e-3
            [[sweep.errors]]
            noise_sd_m = 5e-5
            missing_tip_fraction = 0.04
        "#;
        let spec: SweepSpec = toml::from_str::<SweepFile>(toml_text).unwrap().sweep;
        spec.validate().unwrap();
        let cells = spec.cells();
        assert_eq!(cells.len(), 4);
        assert_eq!(cells[0].noise_m, Some(1e-5), "an entry's noise is the cell's noise");
        assert!(cells[3].id().contains("noise_m=5e-5;points=scenario;missing_tip_fraction=4e-2;density_ratio=3e0"));
        let back: SweepSpec = serde_json::from_str(&serde_json::to_string(&spec).unwrap()).unwrap();
        assert_eq!(back, spec);
        // A key set both in an entry and as an axis is refused.
        let both = SweepSpec { noise_m: vec![8e-5], ..spec.clone() };
        assert!(both.validate().unwrap_err().to_string().contains("errors[0]"));
        let both = SweepSpec { missing_tip_fraction: vec![0.1], ..spec };
        assert!(both.validate().unwrap_err().to_string().contains("`missing_tip_fraction` is set both"));
        let bad = SweepSpec { density_ratio: vec![-1.0], ..plain };
        assert!(bad.validate().unwrap_err().to_string().contains("density_ratio"));
    }

    #[test]
    fn the_statistical_rules_expand_into_their_cells() {
        let spec = SweepSpec {
            model: SweepModel::All,
            terms: vec![5.into(), FourierTerms::Auto, 21.into()],
            dirac_rule: vec![DiracRule::Ftest, DiracRule::Tolerance],
            tol_factor: vec![1.0, 2.0],
            ..Default::default()
        };
        let ids: Vec<String> = spec.cells().iter().map(Cell::id).collect();
        let tail = ";noise_m=scenario;points=scenario";
        let pen = "tau=1e-4;rho=3e-2;prune=3e0";
        let want: Vec<String> = [
            format!("fourier;terms=5;{pen}"),
            format!("fourier;terms=auto;{pen}"),
            format!("fourier;terms=21;{pen}"),
            "dirac;tol_factor=1e0".into(),
            "dirac;tol_factor=2e0".into(),
            "dirac;ftest_alpha=1e-2".into(),
            format!("auto;ftest_alpha=1e-2;{pen}"),
        ]
        .iter()
        .map(|m| format!("{m}{tail}"))
        .collect();
        assert_eq!(ids, want);
        // The F-test alone; `auto` alone (one cell per Fourier penalty).
        let ftest = SweepSpec { model: SweepModel::Dirac, dirac_rule: vec![DiracRule::Ftest], ..Default::default() };
        assert_eq!(
            ftest.cells().iter().map(|c| c.model).collect::<Vec<_>>(),
            vec![CellModel::DiracFTest { alpha: 0.01 }]
        );
        let auto = SweepSpec { model: SweepModel::Auto, fourier_tau: vec![0.0, 1e-4], ..Default::default() };
        assert_eq!(auto.cells().len(), 2);
        assert!(auto.cells().iter().all(|c| matches!(c.model, CellModel::Auto { .. })));
        // A tolerance that no cell would use is refused.
        let unused = SweepSpec { tol_factor: vec![2.0], ..ftest };
        assert!(unused.validate().unwrap_err().to_string().contains("lacks \"tolerance\""));
        // Defaults: the manifest has no `dirac_rule` key, and `terms` stays a list of numbers.
        let json = serde_json::to_string(&SweepSpec::default()).unwrap();
        assert!(!json.contains("dirac_rule") && json.contains("\"terms\":[21]"), "{json}");
        let back: SweepSpec = serde_json::from_str(&serde_json::to_string(&spec).unwrap()).unwrap();
        assert_eq!(back, spec);
        assert_eq!(parse_terms_list("1..2,auto").unwrap(), vec![1.into(), 2.into(), FourierTerms::Auto]);
        assert!(parse_terms_list("5,automatic").unwrap_err().contains("automatic"));
    }

    /// Issue 28's axes: tension scale × what the estimator is told, with ids that say so (and
    /// none of it in the ids of sweeps without them); bad values refused by name.
    #[test]
    fn tendon_axes_cross_and_name_their_cells() {
        let plain = SweepSpec { model: SweepModel::Dirac, ..Default::default() };
        let axes = SweepSpec {
            tension_scale: vec![0.5, 2.0],
            noise_known: vec![false, true],
            base_known: vec![true],
            ..plain.clone()
        };
        assert_eq!(axes.cells().len(), 4 * plain.cells().len());
        let ids: Vec<String> = axes.cells().iter().map(Cell::id).collect();
        assert!(ids[0].ends_with(";tension_scale=5e-1;base_known=true"), "{}", ids[0]);
        assert!(ids.iter().any(|i| i.ends_with(";tension_scale=2e0;noise_known;base_known=true")), "{ids:?}");
        assert!(plain.cells().iter().all(|c| !c.id().contains("tension") && !c.id().contains("known")));
        let bad = SweepSpec { tension_scale: vec![-1.0], ..plain.clone() };
        assert!(bad.validate().unwrap_err().to_string().contains("tension_scale"));
        let photo = SweepSpec { noise_known: vec![true], camera_views: vec![1], ..plain.clone() };
        assert!(photo.validate().unwrap_err().to_string().contains("noise_known"));
        // `at_discs` (issue 28 part 4): one more factor of the told variants, `;at_discs` in the
        // ids of its cells only; point-force sweeps only; absent from the manifest when unset.
        let discs = SweepSpec { at_discs: vec![false, true], ..plain.clone() };
        assert_eq!(discs.cells().len(), 2 * plain.cells().len());
        let ids: Vec<String> = discs.cells().iter().map(Cell::id).collect();
        let plain_ids: Vec<String> = plain.cells().iter().map(Cell::id).collect();
        assert_eq!(ids.iter().filter(|i| i.ends_with(";at_discs")).count(), plain_ids.len());
        assert!(plain_ids.iter().all(|i| ids.contains(i) && !i.contains("at_discs")), "{ids:?}");
        assert!(!serde_json::to_string(&plain).unwrap().contains("at_discs"));
        let fourier = SweepSpec { model: SweepModel::Fourier, at_discs: vec![true], ..Default::default() };
        assert!(fourier.validate().unwrap_err().to_string().contains("at_discs"));
    }
}
