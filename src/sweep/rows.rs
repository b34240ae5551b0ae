//! `rows.csv`: one row per (scenario, cell, seed), appended as each finishes, read back to
//! resume. Headers carry units; an empty field means missing, never 0.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::grid::{Cell, CellModel, DiracRule, Tolerance};
use crate::estimate::FourierVariant;
use crate::trial::{Fitted, Trial};

/// The `model` column: the cell's load model.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RowModel {
    /// Fourier series (a fixed order, or `terms = auto`).
    #[default]
    Fourier,
    /// Sequential sliding Dirac deltas.
    Dirac,
    /// `--model auto`: the point forces or the Fourier family, the lower BIC.
    Auto,
}

/// The `model_chosen` column: the model of the estimate a row scores.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ChosenModel {
    /// A Fourier series.
    Fourier,
    /// Point forces.
    Dirac,
}

/// The `variant_chosen` column: the Fourier family member of a Fourier estimate
/// ([`FourierVariant`], the JSON's `selection.candidates[].variant`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Variant {
    /// The sparse series with the cell's penalty (what a fixed order fits).
    Sparse,
    /// An unpenalised smooth series with the clamp prior.
    Smooth,
    /// An unpenalised smooth series without it.
    SmoothToClamp,
}

impl From<FourierVariant> for Variant {
    fn from(v: FourierVariant) -> Self {
        match v {
            FourierVariant::Sparse => Self::Sparse,
            FourierVariant::Smooth => Self::Smooth,
            FourierVariant::SmoothToClamp => Self::SmoothToClamp,
        }
    }
}

/// The `status` column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Status {
    /// The trial ran (its fit may still not have converged: `converged`).
    Ok,
    /// The trial failed (`reason`). The default: a row is ok only once its trial is in.
    #[default]
    Failed,
}

/// One finished (or failed) trial of a sweep.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Row {
    /// Scenario name.
    pub scenario: String,
    /// Cell id (see `Cell::id`).
    pub cell: String,
    /// `fourier`, `dirac` or `auto`.
    pub model: RowModel,
    /// Fourier order N.
    pub terms: Option<usize>,
    /// Fourier roughness τ.
    pub fourier_tau: Option<f64>,
    /// Fourier sparsity ρ.
    pub fourier_rho: Option<f64>,
    /// Fourier lobe-pruning significance z.
    pub fourier_prune_z: Option<f64>,
    /// Sequential tolerance as a multiple of the estimated noise.
    pub tol_factor: Option<f64>,
    /// Sequential tolerance given in metres.
    pub tol_m: Option<f64>,
    /// Noise sd of the observation \[m\].
    pub noise_m: Option<f64>,
    /// Observed points.
    pub points: Option<usize>,
    /// The engine that made the truth (`cosserat` or `rapier`; the cell's, else the
    /// scenario's own). Empty in a row read from a rows.csv of before this column.
    #[serde(default)]
    pub engine: String,
    /// Coulomb μ at the pegs: the cell's, else the largest of the scenario's pegs (empty
    /// without pegs).
    pub friction: Option<f64>,
    /// Rigid segments of the rapier chain (empty for cosserat truth).
    pub segments: Option<usize>,
    /// Observation seed.
    pub seed: u64,
    /// `ok` or `failed`.
    pub status: Status,
    /// Why it failed (empty when ok).
    pub reason: String,
    /// Converged (and reached the tolerance, Dirac).
    pub converged: Option<bool>,
    /// Solver termination.
    pub termination: String,
    /// True number of point loads.
    pub loads_true: Option<usize>,
    /// Estimated number of point forces (Dirac).
    pub loads_est: Option<usize>,
    /// 1 when the estimated count equals the true count (Dirac), else 0.
    pub count_correct: Option<f64>,
    /// RMS shape error of the fit \[m\].
    pub rms_m: Option<f64>,
    /// The estimate's adequacy test (`adequacy.consistent` of `rodload estimate`): 1 when the
    /// fit explains the data (χ² and runs tests), else 0.
    pub adequacy_consistent: Option<f64>,
    /// The adequacy test's χ² p-value (`adequacy.p_value`).
    pub adequacy_p_value: Option<f64>,
    /// The truth's largest tangential/normal force ratio over its contacts (0 for frictionless
    /// truth; empty without contacts).
    pub truth_tangential_ratio: Option<f64>,
    /// The sequential tolerance used \[m\].
    pub tolerance_used_m: Option<f64>,
    /// Mean location error over matched loads \[m\].
    pub location_err_m: Option<f64>,
    /// Largest location error \[m\].
    pub location_err_max_m: Option<f64>,
    /// Mean magnitude error over matched loads \[N\].
    pub magnitude_err_n: Option<f64>,
    /// Mean relative magnitude error.
    pub magnitude_rel: Option<f64>,
    /// Resultant (base force) magnitude error \[N\].
    pub resultant_err_n: Option<f64>,
    /// Resultant error relative to the true resultant.
    pub resultant_rel: Option<f64>,
    /// Base position error \[m\].
    pub base_position_err_m: Option<f64>,
    /// Shape error against the noise-free truth \[m\].
    pub shape_err_m: Option<f64>,
    /// Condition number of the column-scaled reduced Jacobian.
    pub condition_number: Option<f64>,
    /// Condition number with the Fourier penalty rows.
    pub condition_number_regularized: Option<f64>,
    /// Numerical rank.
    pub rank: Option<usize>,
    /// Number of global unknowns.
    pub parameters: Option<usize>,
    /// Effective number of parameters (hat-matrix trace).
    pub effective_parameters: Option<f64>,
    /// Generalised cross-validation score \[m²\].
    pub gcv_m2: Option<f64>,
    /// Noise sd estimated from the fit's residuals \[m\].
    pub noise_sd_est_m: Option<f64>,
    /// Mean predicted 1-σ location uncertainty \[m\].
    pub location_sd_m: Option<f64>,
    /// Mean predicted 1-σ magnitude uncertainty \[N\].
    pub magnitude_sd_n: Option<f64>,
    /// Predicted 1-σ of the resultant \[N\].
    pub resultant_sd_n: Option<f64>,
    /// Solver iterations.
    pub iterations: Option<usize>,
    /// Count rule of the sequential procedure: `tolerance` or `ftest` (empty for Fourier
    /// cells; `ftest` for `auto` cells).
    #[serde(default)]
    pub dirac_rule: Option<DiracRule>,
    /// False-alarm rate of the F-test (the `ftest` and `auto` cells).
    #[serde(default)]
    pub alpha: Option<f64>,
    /// `true` for the cells whose Fourier order is chosen from the data (`terms = "auto"`,
    /// `model = "auto"`; their `terms` is empty).
    #[serde(default)]
    pub terms_auto: Option<bool>,
    /// The model of the estimate, `dirac` or `fourier`: the cell's own, or what `auto` chose.
    #[serde(default)]
    pub model_chosen: Option<ChosenModel>,
    /// The size of the estimate: point forces (as `loads_est`), or the Fourier order N.
    #[serde(default)]
    pub terms_chosen: Option<usize>,
    /// The Fourier family member of a Fourier estimate (`sparse`, `smooth`, `smooth_to_clamp`).
    #[serde(default)]
    pub variant_chosen: Option<Variant>,
    /// Of a `--model auto` row whose truth is of one load class, 1 when the chosen model is that
    /// class ([`model_correct`]), else 0; empty for the other cells and for mixed truths.
    #[serde(default)]
    pub model_correct: Option<f64>,
    /// The observation's error model (issue 24; the cell's, else the scenario's own): RMS of the
    /// error correlated along the arc \[m\].
    #[serde(default)]
    pub correlated_sd_m: Option<f64>,
    /// Its correlation length \[m\].
    #[serde(default)]
    pub correlation_length_m: Option<f64>,
    /// Outliers of exactly `outlier_size_m`.
    #[serde(default)]
    pub outlier_count: Option<usize>,
    /// Their displacement \[m\].
    #[serde(default)]
    pub outlier_size_m: Option<f64>,
    /// Fraction of the arc not observed at the tip.
    #[serde(default)]
    pub missing_tip_fraction: Option<f64>,
    /// Fraction of the arc not observed at the base.
    #[serde(default)]
    pub missing_base_fraction: Option<f64>,
    /// Tip-end over base-end point spacing.
    #[serde(default)]
    pub density_ratio: Option<f64>,
    /// Calibration scale error.
    #[serde(default)]
    pub scale_error_fraction: Option<f64>,
    /// Angle of the misregistration rotation about the base \[rad\].
    #[serde(default)]
    pub base_rotation_rad: Option<f64>,
    /// Every tendon's tension × this (empty: the scenario's own).
    #[serde(default)]
    pub tension_scale: Option<f64>,
    /// Whether the estimator was told the iid noise sd (`--noise-sd-m`).
    #[serde(default)]
    pub noise_known: Option<bool>,
    /// Whether the estimator was told the clamp's pose (empty: the scenario's own).
    #[serde(default)]
    pub base_known: Option<bool>,
    /// The largest |σ_est − σ_true| / σ_s over the matched point forces (a 2σ coverage is
    /// the fraction of rows at most 2; point-force estimates with σ only).
    #[serde(default)]
    pub location_z_max: Option<f64>,
    /// The largest | |F_est| − |F_true,n| | / σ_F over the matched point forces, F_true,n the
    /// true force's part normal to the rod (what the model estimates, eq. 8).
    #[serde(default)]
    pub magnitude_z_max: Option<f64>,
    /// Whether the point forces were placed at the scenario's discs (`--at-discs`).
    #[serde(default)]
    pub at_discs: Option<bool>,
    /// Wall time of the estimate \[s\] (a timing column: varies run to run).
    pub elapsed_s: Option<f64>,
}

/// The largest location and magnitude errors in units of their σ over the matched point
/// forces of `t` (None where no matched force has that σ).
fn z_max(t: &Trial) -> (Option<f64>, Option<f64>) {
    let (mut zs, mut zf) = (None::<f64>, None::<f64>);
    for (k, m) in t.score.matched.iter().enumerate() {
        let (Some(e), Some(u)) = (*m, m.and_then(|e| t.uncertainties.get(e))) else { continue };
        let (truth, est) = (&t.truth[k], &t.estimate[e]);
        if let Some(sd) = u.s_sd_m.filter(|s| *s > 0.0) {
            let z = (est.s_m - truth.s_m).abs() / sd;
            zs = Some(zs.map_or(z, |x| x.max(z)));
        }
        if let Some(normal) = t.truth_normal_n.get(k).copied().flatten()
            && u.magnitude_sd_n > 0.0
        {
            let z = (est.force_n.norm() - normal).abs() / u.magnitude_sd_n;
            zf = Some(zf.map_or(z, |x| x.max(z)));
        }
    }
    (zs, zf)
}

fn mean(v: impl Iterator<Item = f64>) -> Option<f64> {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    (n > 0).then(|| s / n as f64)
}

impl Row {
    /// The identifying part of a row for `cell`.
    pub fn start(scenario: &str, cell: &Cell, seed: u64, noise_m: f64, points: usize) -> Self {
        let mut r = Row {
            scenario: scenario.into(),
            cell: cell.id(),
            seed,
            noise_m: Some(noise_m),
            points: Some(points),
            tension_scale: cell.truth.tension_scale,
            noise_known: Some(cell.told.noise),
            base_known: cell.told.base,
            at_discs: Some(cell.told.at_discs),
            ..Default::default()
        };
        let penalty = |r: &mut Row, p: crate::estimate::FourierPenalty| {
            r.fourier_tau = Some(p.tau);
            r.fourier_rho = Some(p.rho);
            r.fourier_prune_z = Some(p.prune_z);
        };
        match cell.model {
            CellModel::Fourier { order, penalty: p } => {
                penalty(&mut r, p);
                r.model = RowModel::Fourier;
                r.terms = Some(order);
            }
            CellModel::FourierAuto { penalty: p } => {
                penalty(&mut r, p);
                r.model = RowModel::Fourier;
                r.terms_auto = Some(true);
            }
            CellModel::Dirac { tolerance } => {
                r.model = RowModel::Dirac;
                match tolerance {
                    Tolerance::Factor(f) => r.tol_factor = Some(f),
                    Tolerance::Metres(t) => r.tol_m = Some(t),
                }
            }
            CellModel::DiracFTest { .. } => r.model = RowModel::Dirac,
            CellModel::Auto { penalty: p, .. } => {
                penalty(&mut r, p);
                r.model = RowModel::Auto;
                r.terms_auto = Some(true);
            }
        }
        r.dirac_rule = cell.model.dirac_rule();
        r.alpha = cell.model.alpha();
        r
    }

    /// Fill the results of a trial.
    pub fn with_trial(mut self, t: &Trial) -> Self {
        let s = &t.score;
        self.status = Status::Ok;
        self.converged = Some(t.converged);
        self.termination = format!("{:?}", t.termination);
        self.loads_true = Some(t.truth.len());
        // The count is scored where the estimate is point forces (a Dirac cell, or `auto`'s
        // choice of them).
        let point_forces = matches!(t.fitted, Fitted::Dirac(_));
        if point_forces {
            self.loads_est = Some(t.estimate.len());
            self.count_correct = Some(if s.count_correct { 1.0 } else { 0.0 });
        }
        self.model_chosen = Some(if point_forces { ChosenModel::Dirac } else { ChosenModel::Fourier });
        self.terms_chosen = Some(t.candidate.terms);
        self.variant_chosen = t.candidate.variant.map(Variant::from);
        self.rms_m = Some(t.rms_m);
        self.adequacy_consistent = Some(if t.adequacy.consistent { 1.0 } else { 0.0 });
        self.adequacy_p_value = Some(t.adequacy.p_value).filter(|p| p.is_finite());
        self.tolerance_used_m = t.tolerance_m;
        self.location_err_m = mean(s.location_err_m.iter().flatten().copied());
        self.location_err_max_m = s.location_err_m.iter().flatten().copied().reduce(f64::max);
        self.magnitude_err_n = mean(s.magnitude_err_n.iter().flatten().copied());
        self.magnitude_rel = mean(s.magnitude_rel.iter().flatten().copied());
        if t.true_resultant_n.norm() > 0.0 {
            self.resultant_err_n = Some(s.resultant_err_n);
            self.resultant_rel = Some(s.resultant_rel);
        }
        self.base_position_err_m = Some(t.base_position_err_m);
        self.shape_err_m = Some(t.shape_err_m).filter(|x| x.is_finite());
        if let Some(c) = &t.conditioning {
            let finite = |x: f64| Some(x).filter(|x| x.is_finite());
            self.condition_number = finite(c.condition_number);
            self.condition_number_regularized = finite(c.condition_number_regularized);
            self.rank = Some(c.rank);
            self.parameters = Some(c.parameters);
            self.effective_parameters = Some(c.effective_parameters);
            self.gcv_m2 = Some(c.gcv_m2);
            self.noise_sd_est_m = Some(c.noise_sd_m);
        }
        if point_forces {
            (self.location_z_max, self.magnitude_z_max) = z_max(t);
        }
        self.location_sd_m = mean(t.uncertainties.iter().filter_map(|u| u.s_sd_m));
        self.magnitude_sd_n = mean(t.uncertainties.iter().map(|u| u.magnitude_sd_n));
        self.resultant_sd_n = t.resultant_sd_n;
        self.iterations = Some(t.iterations);
        self.elapsed_s = Some(t.elapsed_s);
        self
    }

    /// A failed trial.
    pub fn failed(mut self, reason: String) -> Self {
        self.status = Status::Failed;
        self.reason = reason;
        self
    }

    /// Fill the rule and choice columns of a row read from a rows.csv of before them (empty
    /// `model_chosen` in an ok row): such a row's cell is a fixed Fourier order (the sparse
    /// series of that order) or the tolerance rule (its `loads_est` forces). Rows of this
    /// version are left as they are.
    pub fn fill_choice_columns(&mut self) {
        if self.model == RowModel::Dirac && self.dirac_rule.is_none() {
            self.dirac_rule = Some(DiracRule::Tolerance);
        }
        if self.status != Status::Ok || self.model_chosen.is_some() {
            return;
        }
        match self.model {
            RowModel::Fourier if self.terms.is_some() => {
                self.model_chosen = Some(ChosenModel::Fourier);
                self.terms_chosen = self.terms;
                self.variant_chosen = Some(Variant::Sparse);
            }
            RowModel::Dirac => {
                self.model_chosen = Some(ChosenModel::Dirac);
                self.terms_chosen = self.loads_est;
            }
            RowModel::Fourier | RowModel::Auto => {}
        }
    }

    /// Fill the error-model columns from the observation settings of the row.
    pub fn set_observation(&mut self, o: &crate::observe::ObservationSpec) {
        self.correlated_sd_m = Some(o.correlated_sd_m);
        self.correlation_length_m = Some(o.correlation_length_m);
        self.outlier_count = Some(o.outlier_count);
        self.outlier_size_m = Some(o.outlier_size_m);
        self.missing_tip_fraction = Some(o.missing_tip_fraction);
        self.missing_base_fraction = Some(o.missing_base_fraction);
        self.density_ratio = Some(o.density_ratio);
        self.scale_error_fraction = Some(o.scale_error_fraction);
        self.base_rotation_rad = Some(o.base_rotation_angle_rad());
    }

    /// The resume key.
    pub fn key(&self) -> (String, String, u64) {
        (self.scenario.clone(), self.cell.clone(), self.seed)
    }
}

/// Whether `--model auto` chose the class of the truth's unknown loads (the `model_correct`
/// column): for a row of an `auto` cell with a chosen model, 1.0 when the truth has point loads
/// only (point loads and peg contacts: `loads_true` > 0, no distributed load) and the choice is
/// point forces, or distributed loads only (`distributed_true` > 0 user distributed loads, no
/// point load or contact) and the choice is the Fourier series; 0.0 when the choice is the other
/// class. None for the other cells, for failed rows, and for truths of no class or of both
/// (point and distributed loads together: either model leaves part of the truth unmodelled, so
/// neither choice is wrong; an unloaded rod: neither is right). Gravity is a known load and does
/// not count.
pub fn model_correct(row: &Row, distributed_true: usize) -> Option<f64> {
    if row.model != RowModel::Auto {
        return None;
    }
    let chosen = row.model_chosen?;
    let points = row.loads_true?;
    let right = match (points > 0, distributed_true > 0) {
        (true, false) => ChosenModel::Dirac,
        (false, true) => ChosenModel::Fourier,
        (true, true) | (false, false) => return None,
    };
    Some(if chosen == right { 1.0 } else { 0.0 })
}

/// Columns added after the first rows.csv format (issue 16). A rows.csv that lacks only these
/// is read by name (they stay empty), so an older sweep resumes; `sweep` fills `engine`,
/// `friction` and `segments` of such rows from their scenario.
/// The rule and choice columns (`dirac_rule` … `variant_chosen`) came later still;
/// [`Row::fill_choice_columns`] fills them for such rows. `model_correct` came last (the
/// sweep fills it from the row's scenario, [`model_correct`]). The error-model columns
/// (`correlated_sd_m` … `base_rotation_rad`) came after that (issue 24); the sweep fills them
/// from the scenario (the cells of before them had no error-model axes). `tension_scale`,
/// `noise_known` and `base_known` came later (issue 28; empty in older rows: not set, not told),
/// `at_discs` last (issue 28 part 4).
pub const LATER_COLUMNS: &[&str] = &[
    "engine",
    "friction",
    "segments",
    "adequacy_consistent",
    "adequacy_p_value",
    "truth_tangential_ratio",
    "dirac_rule",
    "alpha",
    "terms_auto",
    "model_chosen",
    "terms_chosen",
    "variant_chosen",
    "model_correct",
    "correlated_sd_m",
    "correlation_length_m",
    "outlier_count",
    "outlier_size_m",
    "missing_tip_fraction",
    "missing_base_fraction",
    "density_ratio",
    "scale_error_fraction",
    "base_rotation_rad",
    "tension_scale",
    "noise_known",
    "base_known",
    "location_z_max",
    "magnitude_z_max",
    "at_discs",
];

/// The CSV header line of `rows.csv`.
pub fn header() -> anyhow::Result<String> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.serialize(Row::default())?;
    let bytes = w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
    let text = String::from_utf8(bytes)?;
    Ok(text.lines().next().unwrap_or_default().to_string())
}

/// Read the complete rows of a `rows.csv` (a file cut short by a kill ends in a partial line,
/// which is dropped). Errors on a file that is not a rows file.
pub fn read(path: &Path) -> anyhow::Result<Vec<Row>> {
    let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
    parse(&text, path)
}

fn parse(text: &str, path: &Path) -> anyhow::Result<Vec<Row>> {
    let expected = header()?;
    let mut lines = text.split_inclusive('\n');
    let head = lines.next().unwrap_or_default().trim_end();
    if head.is_empty() {
        return Ok(Vec::new());
    }
    // The same header, or an older one that lacks only columns added since (read by name).
    let names: Vec<&str> = head.split(',').collect();
    let known: Vec<&str> = expected.split(',').collect();
    let headers = if head == expected {
        None
    } else {
        let unknown: Vec<&str> = names.iter().copied().filter(|n| !known.contains(n)).collect();
        let lacking: Vec<&str> = known.iter().copied().filter(|k| !names.contains(k)).collect();
        let lacking_needed: Vec<&str> = lacking.iter().copied().filter(|k| !LATER_COLUMNS.contains(k)).collect();
        anyhow::ensure!(
            unknown.is_empty() && lacking_needed.is_empty(),
            "{} is not a rows.csv of this rodload version (its header {}{}); rerun into another --out, or remove \
             the directory to start over",
            path.display(),
            if unknown.is_empty() { String::new() } else { format!("has unknown columns {}", unknown.join(", ")) },
            if lacking_needed.is_empty() {
                String::new()
            } else {
                format!("{}lacks {}", if unknown.is_empty() { "" } else { " and " }, lacking_needed.join(", "))
            }
        );
        Some(csv::StringRecord::from(names))
    };
    let mut rows = Vec::new();
    for (n, line) in lines.enumerate() {
        if !line.ends_with('\n') {
            break; // the partial last line of an interrupted sweep
        }
        let mut r = csv::ReaderBuilder::new().has_headers(false).from_reader(line.as_bytes());
        let mut record = csv::StringRecord::new();
        match r.read_record(&mut record) {
            Ok(true) => {}
            Ok(false) => continue,
            Err(e) => anyhow::bail!("{} line {}: {e}", path.display(), n + 2),
        }
        let row: Row = record
            .deserialize(headers.as_ref())
            .map_err(|e| anyhow::anyhow!("{} line {}: {e}", path.display(), n + 2))?;
        rows.push(row);
    }
    Ok(rows)
}

/// Write `rows` (header first) to `path` atomically (temporary file, then rename).
pub fn write_all(path: &Path, rows: &[Row]) -> anyhow::Result<()> {
    let tmp = path.with_extension("csv.tmp");
    {
        let mut w = csv::Writer::from_path(&tmp).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", tmp.display()))?;
        let io = |e: &dyn std::fmt::Display| anyhow::anyhow!("cannot write {}: {e}", tmp.display());
        if rows.is_empty() {
            w.write_record(header()?.split(',')).map_err(|e| io(&e))?;
        }
        for r in rows {
            w.serialize(r).map_err(|e| io(&e))?;
        }
        w.flush().map_err(|e| io(&e))?;
    }
    std::fs::rename(&tmp, path).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    Ok(())
}

/// Appends rows to `rows.csv`, one flushed line each.
pub struct Appender {
    file: File,
    path: std::path::PathBuf,
}

impl Appender {
    /// Open `path` for appending (it must exist with its header).
    pub fn open(path: &Path) -> anyhow::Result<Self> {
        let file = OpenOptions::new()
            .append(true)
            .open(path)
            .map_err(|e| anyhow::anyhow!("cannot append to {}: {e}", path.display()))?;
        Ok(Self { file, path: path.to_path_buf() })
    }

    /// Append one row as one write of one complete line.
    pub fn append(&mut self, row: &Row) -> anyhow::Result<()> {
        let mut w = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
        w.serialize(row)?;
        let line = w.into_inner().map_err(|e| anyhow::anyhow!("{e}"))?;
        let io = |e: std::io::Error| anyhow::anyhow!("cannot append to {}: {e}", self.path.display());
        self.file.write_all(&line).map_err(io)?;
        self.file.flush().map_err(io)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_round_trip_and_partial_lines_are_dropped() {
        let row = Row {
            scenario: "a".into(),
            cell: "fourier;terms=5;noise_m=scenario;points=scenario".into(),
            model: RowModel::Fourier,
            terms: Some(5),
            seed: 3,
            status: Status::Failed,
            reason: "did not converge, twice".into(),
            rms_m: Some(1.5e-4),
            ..Default::default()
        };
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(&row).unwrap();
        w.serialize(&row).unwrap();
        let mut text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let full = text.clone();
        text.truncate(text.len() - 10);
        let p = Path::new("rows.csv");
        assert_eq!(parse(&full, p).unwrap(), vec![row.clone(), row.clone()]);
        assert_eq!(parse(&text, p).unwrap(), vec![row.clone()]);
        // Empty fields stay missing, not zero.
        assert_eq!(parse(&full, p).unwrap()[0].location_err_m, None);
    }

    #[test]
    fn a_rows_file_without_the_later_columns_is_read_by_name() {
        let row = Row {
            scenario: "a".into(),
            cell: "dirac;tol_factor=1.3e0;noise_m=scenario;points=scenario".into(),
            model: RowModel::Dirac,
            seed: 2,
            status: Status::Ok,
            location_err_m: Some(1e-3),
            ..Default::default()
        };
        // Write the row in the old format: drop the later columns from header and record.
        let mut w = csv::Writer::from_writer(Vec::new());
        w.serialize(&row).unwrap();
        let text = String::from_utf8(w.into_inner().unwrap()).unwrap();
        let mut lines = text.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        let rec: Vec<&str> = lines.next().unwrap().split(',').collect();
        let keep: Vec<usize> = (0..head.len()).filter(|&i| !LATER_COLUMNS.contains(&head[i])).collect();
        let old = |v: &[&str]| keep.iter().map(|&i| v[i]).collect::<Vec<_>>().join(",");
        let old_text = format!("{}\n{}\n", old(&head), old(&rec));
        let p = Path::new("rows.csv");
        assert_eq!(parse(&old_text, p).unwrap(), vec![row]);
        // A header with a column this version does not know is refused with a clear message.
        let e = parse(&format!("{},mystery\n", old(&head)), p).unwrap_err().to_string();
        assert!(e.contains("unknown columns mystery") && e.contains("another --out"), "{e}");
        let e = parse("scenario,cell\n", p).unwrap_err().to_string();
        assert!(e.contains("lacks model"), "{e}");
    }
}
