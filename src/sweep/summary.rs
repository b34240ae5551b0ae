//! `summary.csv` (per cell and load count: count, mean, median, p05, p95 of each metric over
//! seeds and scenarios) and `choose_n.csv` (the Fourier order recommended by generalised
//! cross-validation), both computed from `rows.csv` alone.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::grid::DiracRule;
use super::rows::{ChosenModel, Row, RowModel, Status, Variant};

/// The `loads` column: every row of a cell, or those with this many true point loads.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum LoadGroup {
    /// `all`.
    All,
    /// The rows whose truth has this many point loads (contacts and point loads).
    Count(usize),
}

impl LoadGroup {
    /// Whether `row` belongs to the group.
    pub fn holds(self, row: &Row) -> bool {
        match self {
            Self::All => true,
            Self::Count(n) => row.loads_true == Some(n),
        }
    }
}

impl std::fmt::Display for LoadGroup {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Self::All => f.pad("all"),
            Self::Count(n) => f.pad(&n.to_string()),
        }
    }
}

impl std::str::FromStr for LoadGroup {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s == "all" {
            return Ok(Self::All);
        }
        s.parse().map(Self::Count).map_err(|_| format!("invalid load group `{s}`: `all` or a number of loads"))
    }
}

impl Serialize for LoadGroup {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for LoadGroup {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = LoadGroup;
            fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                f.write_str("`all` or a number of loads")
            }
            fn visit_u64<E: serde::de::Error>(self, n: u64) -> Result<LoadGroup, E> {
                usize::try_from(n).map(LoadGroup::Count).map_err(E::custom)
            }
            fn visit_str<E: serde::de::Error>(self, s: &str) -> Result<LoadGroup, E> {
                s.parse().map_err(E::custom)
            }
        }
        d.deserialize_str(V)
    }
}

/// The summarised metrics: the enum, its CSV names and each one's value in a row.
macro_rules! metrics {
    ($($(#[$doc:meta])* $variant:ident = $name:literal => $value:expr,)*) => {
        /// The `metric` column: a summarised metric (a `rows.csv` column, or `converged` /
        /// `failed` as fractions). Timing columns are left out: they are not reproducible.
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
        pub enum Metric {
            $($(#[$doc])* #[serde(rename = $name)] $variant,)*
        }

        impl Metric {
            /// Every metric, in the order of `summary.csv`.
            pub const ALL: &[Metric] = &[$(Metric::$variant,)*];

            /// The name in `summary.csv` (and in a tolerances file's `[metric.NAME]`).
            pub fn name(self) -> &'static str {
                match self {
                    $(Metric::$variant => $name,)*
                }
            }

            /// Its value in `row` (None: missing).
            pub fn value(self, row: &Row) -> Option<f64> {
                let f: fn(&Row) -> Option<f64> = match self {
                    $(Metric::$variant => $value,)*
                };
                f(row)
            }
        }
    };
}

metrics! {
    /// RMS shape error of the fit.
    RmsM = "rms_m" => |r| r.rms_m,
    /// Mean location error.
    LocationErrM = "location_err_m" => |r| r.location_err_m,
    /// Largest location error.
    LocationErrMaxM = "location_err_max_m" => |r| r.location_err_max_m,
    /// Mean magnitude error.
    MagnitudeErrN = "magnitude_err_n" => |r| r.magnitude_err_n,
    /// Mean relative magnitude error.
    MagnitudeRel = "magnitude_rel" => |r| r.magnitude_rel,
    /// Resultant error.
    ResultantErrN = "resultant_err_n" => |r| r.resultant_err_n,
    /// Relative resultant error.
    ResultantRel = "resultant_rel" => |r| r.resultant_rel,
    /// Base position error.
    BasePositionErrM = "base_position_err_m" => |r| r.base_position_err_m,
    /// Shape error against the noise-free truth.
    ShapeErrM = "shape_err_m" => |r| r.shape_err_m,
    /// Estimated number of point forces.
    LoadsEst = "loads_est" => |r| r.loads_est.map(|x| x as f64),
    /// 1 when the count is right.
    CountCorrect = "count_correct" => |r| r.count_correct,
    /// Condition number.
    ConditionNumber = "condition_number" => |r| r.condition_number,
    /// Condition number with the penalty rows.
    ConditionNumberRegularized = "condition_number_regularized" => |r| r.condition_number_regularized,
    /// Numerical rank.
    Rank = "rank" => |r| r.rank.map(|x| x as f64),
    /// Effective number of parameters.
    EffectiveParameters = "effective_parameters" => |r| r.effective_parameters,
    /// GCV score.
    GcvM2 = "gcv_m2" => |r| r.gcv_m2,
    /// Noise sd estimated from the residuals.
    NoiseSdEstM = "noise_sd_est_m" => |r| r.noise_sd_est_m,
    /// Predicted 1-σ location uncertainty.
    LocationSdM = "location_sd_m" => |r| r.location_sd_m,
    /// Predicted 1-σ magnitude uncertainty.
    MagnitudeSdN = "magnitude_sd_n" => |r| r.magnitude_sd_n,
    /// Predicted 1-σ of the resultant.
    ResultantSdN = "resultant_sd_n" => |r| r.resultant_sd_n,
    /// Solver iterations.
    Iterations = "iterations" => |r| r.iterations.map(|x| x as f64),
    /// Fraction of the ok rows that converged.
    Converged = "converged" => |r| (r.status == Status::Ok).then(|| if r.converged == Some(true) { 1.0 } else { 0.0 }),
    /// Fraction of failed rows.
    Failed = "failed" => |r| Some(if r.status == Status::Ok { 0.0 } else { 1.0 }),
    /// Fraction of fits the adequacy test accepts.
    AdequacyConsistent = "adequacy_consistent" => |r| r.adequacy_consistent,
    /// The adequacy test's p-value.
    AdequacyPValue = "adequacy_p_value" => |r| r.adequacy_p_value,
    /// The truth's largest tangential/normal force ratio.
    TruthTangentialRatio = "truth_tangential_ratio" => |r| r.truth_tangential_ratio,
    /// Fraction of the `--model auto` trials that chose the truth's load class
    /// ([`super::rows::model_correct`]). New metrics come after it, so that a summary gains
    /// their lines after those of the metrics before them.
    ModelCorrect = "model_correct" => |r| r.model_correct,
    /// The 2σ coverage of the point forces' locations: the fraction of rows whose every
    /// matched force lies within 2 σ_s of the truth (`location_z_max` ≤ 2; issue 28).
    LocationWithin2Sd = "location_within_2sd" => |r| r.location_z_max.map(|z| if z <= 2.0 { 1.0 } else { 0.0 }),
    /// The same for the magnitudes, against the true forces' normal parts (`magnitude_z_max`).
    MagnitudeWithin2Sd = "magnitude_within_2sd" => |r| r.magnitude_z_max.map(|z| if z <= 2.0 { 1.0 } else { 0.0 }),
}

impl std::fmt::Display for Metric {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        f.pad(self.name())
    }
}

/// One line of `summary.csv`. The cell columns repeat those of [`Row`] field by field: the csv
/// crate cannot serialise a `#[serde(flatten)]` struct.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryRow {
    /// Cell id.
    pub cell: String,
    /// Model.
    pub model: RowModel,
    /// Fourier order.
    pub terms: Option<usize>,
    /// Fourier roughness τ.
    pub fourier_tau: Option<f64>,
    /// Fourier sparsity ρ.
    pub fourier_rho: Option<f64>,
    /// Fourier lobe-pruning significance z.
    pub fourier_prune_z: Option<f64>,
    /// Tolerance factor.
    pub tol_factor: Option<f64>,
    /// Tolerance \[m\].
    pub tol_m: Option<f64>,
    /// Noise sd \[m\] (mean over the rows: scenarios may differ when the cell uses their own).
    pub noise_m: Option<f64>,
    /// Observed points (mean over the rows).
    pub points: Option<f64>,
    /// The truth's engine: the common `engine` of the rows, `mixed` when they differ (empty
    /// in a summary of before this column).
    #[serde(default)]
    pub engine: String,
    /// Peg friction μ (mean over the rows with pegs).
    pub friction: Option<f64>,
    /// Rapier segments (mean over the rows; empty for cosserat truth).
    pub segments: Option<f64>,
    /// `all`, or the true number of point loads.
    pub loads: LoadGroup,
    /// Metric (a `rows.csv` column, or `converged` / `failed` as fractions).
    pub metric: Metric,
    /// Rows with a value.
    pub count: usize,
    /// Mean.
    pub mean: Option<f64>,
    /// Sample standard deviation.
    pub sd: Option<f64>,
    /// Median.
    pub median: Option<f64>,
    /// 5th percentile.
    pub p05: Option<f64>,
    /// 95th percentile.
    pub p95: Option<f64>,
    /// Count rule of the sequential procedure (`tolerance`, `ftest`; empty for Fourier cells).
    #[serde(default)]
    pub dirac_rule: Option<DiracRule>,
    /// False-alarm rate of the F-test (`ftest` and `auto` cells).
    #[serde(default)]
    pub alpha: Option<f64>,
    /// `true` for the cells whose Fourier order is chosen from the data.
    #[serde(default)]
    pub terms_auto: Option<bool>,
    /// Of the group's ok rows, the fraction whose estimate is point forces (`model_chosen` =
    /// `dirac`): 1 for Dirac cells, 0 for Fourier cells, `auto`'s choice in between.
    #[serde(default)]
    pub chose_dirac: Option<f64>,
    /// The mean size of the group's estimates (`terms_chosen`: point forces, or the Fourier
    /// order).
    #[serde(default)]
    pub terms_chosen: Option<f64>,
    /// Of the group's Fourier estimates, the fraction that are the sparse series
    /// (`variant_chosen` = `sparse`; the rest are smooth series).
    #[serde(default)]
    pub chose_sparse: Option<f64>,
    /// The error model of the rows (issue 24; each the common value, else the mean; empty in
    /// a summary of before these columns): `correlated_sd_m` \[m\].
    #[serde(default)]
    pub correlated_sd_m: Option<f64>,
    /// `correlation_length_m` \[m\].
    #[serde(default)]
    pub correlation_length_m: Option<f64>,
    /// `outlier_count`.
    #[serde(default)]
    pub outlier_count: Option<f64>,
    /// `outlier_size_m` \[m\].
    #[serde(default)]
    pub outlier_size_m: Option<f64>,
    /// `missing_tip_fraction`.
    #[serde(default)]
    pub missing_tip_fraction: Option<f64>,
    /// `missing_base_fraction`.
    #[serde(default)]
    pub missing_base_fraction: Option<f64>,
    /// `density_ratio`.
    #[serde(default)]
    pub density_ratio: Option<f64>,
    /// `scale_error_fraction`.
    #[serde(default)]
    pub scale_error_fraction: Option<f64>,
    /// `base_rotation_rad` (the angle) \[rad\].
    #[serde(default)]
    pub base_rotation_rad: Option<f64>,
}

/// Every summarised metric (timing columns are left out: they are not reproducible).
pub const METRICS: &[Metric] = Metric::ALL;

/// Quantile by linear interpolation between order statistics (`sorted` ascending).
pub fn quantile(sorted: &[f64], q: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let x = q * (sorted.len() - 1) as f64;
    let (i, f) = (x.floor() as usize, x - x.floor());
    let hi = sorted[(i + 1).min(sorted.len() - 1)];
    Some(sorted[i] + f * (hi - sorted[i]))
}

/// count, mean, sd, median, p05, p95.
type Stats = (usize, Option<f64>, Option<f64>, Option<f64>, Option<f64>, Option<f64>);

fn stats(mut v: Vec<f64>) -> Stats {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let mean = (n > 0).then(|| v.iter().sum::<f64>() / n as f64);
    let sd = mean.filter(|_| n > 1).map(|m| (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt());
    (n, mean, sd, quantile(&v, 0.5), quantile(&v, 0.05), quantile(&v, 0.95))
}

/// Summaries of `rows` (in the given row order: cells keep their first appearance).
pub fn summarise(rows: &[Row]) -> Vec<SummaryRow> {
    let mut order: Vec<String> = Vec::new();
    let mut by_cell: BTreeMap<String, Vec<&Row>> = BTreeMap::new();
    for r in rows {
        if !by_cell.contains_key(&r.cell) {
            order.push(r.cell.clone());
        }
        by_cell.entry(r.cell.clone()).or_default().push(r);
    }
    let mut out = Vec::new();
    for cell in order {
        let rs = &by_cell[&cell];
        let mut groups: Vec<LoadGroup> = vec![LoadGroup::All];
        let mut counts: Vec<usize> = rs.iter().filter_map(|r| r.loads_true).collect();
        counts.sort_unstable();
        counts.dedup();
        groups.extend(counts.iter().map(|&c| LoadGroup::Count(c)));
        let first = rs[0];
        // The cell's setting: the common value of its rows, else their mean.
        let avg = |f: &dyn Fn(&Row) -> Option<f64>| {
            let v: Vec<f64> = rs.iter().filter_map(|r| f(r)).collect();
            match v.first() {
                Some(&x) if v.iter().all(|y| y.to_bits() == x.to_bits()) => Some(x),
                _ => stats(v).1,
            }
        };
        let engine = match rs.first().map(|r| &r.engine) {
            Some(e) if rs.iter().all(|r| &r.engine == e) => e.clone(),
            _ => "mixed".into(),
        };
        let friction = avg(&|r| r.friction);
        let segments = avg(&|r| r.segments.map(|n| n as f64));
        let errors = [
            avg(&|r| r.correlated_sd_m),
            avg(&|r| r.correlation_length_m),
            avg(&|r| r.outlier_count.map(|n| n as f64)),
            avg(&|r| r.outlier_size_m),
            avg(&|r| r.missing_tip_fraction),
            avg(&|r| r.missing_base_fraction),
            avg(&|r| r.density_ratio),
            avg(&|r| r.scale_error_fraction),
            avg(&|r| r.base_rotation_rad),
        ];
        for &g in &groups {
            let members: Vec<&Row> = rs.iter().copied().filter(|r| g.holds(r)).collect();
            // What the rules chose, over the group's rows that have an estimate.
            let fraction = |v: Vec<bool>| stats(v.into_iter().map(|b| if b { 1.0 } else { 0.0 }).collect()).1;
            let chose_dirac =
                fraction(members.iter().filter_map(|r| r.model_chosen).map(|m| m == ChosenModel::Dirac).collect());
            let terms_chosen = stats(members.iter().filter_map(|r| r.terms_chosen).map(|n| n as f64).collect()).1;
            let chose_sparse =
                fraction(members.iter().filter_map(|r| r.variant_chosen).map(|v| v == Variant::Sparse).collect());
            for &metric in METRICS {
                let (count, mean, sd, median, p05, p95) =
                    stats(members.iter().filter_map(|r| metric.value(r)).collect());
                out.push(SummaryRow {
                    cell: cell.clone(),
                    model: first.model,
                    terms: first.terms,
                    fourier_tau: first.fourier_tau,
                    fourier_rho: first.fourier_rho,
                    fourier_prune_z: first.fourier_prune_z,
                    tol_factor: first.tol_factor,
                    tol_m: first.tol_m,
                    noise_m: avg(&|r| r.noise_m),
                    points: avg(&|r| r.points.map(|p| p as f64)),
                    engine: engine.clone(),
                    friction,
                    segments,
                    loads: g,
                    metric,
                    count,
                    mean,
                    sd,
                    median,
                    p05,
                    p95,
                    dirac_rule: first.dirac_rule,
                    alpha: first.alpha,
                    terms_auto: first.terms_auto,
                    chose_dirac,
                    terms_chosen,
                    chose_sparse,
                    correlated_sd_m: errors[0],
                    correlation_length_m: errors[1],
                    outlier_count: errors[2],
                    outlier_size_m: errors[3],
                    missing_tip_fraction: errors[4],
                    missing_base_fraction: errors[5],
                    density_ratio: errors[6],
                    scale_error_fraction: errors[7],
                    base_rotation_rad: errors[8],
                });
            }
        }
    }
    out
}

/// Write a summary CSV.
pub fn write(path: &Path, summary: &[SummaryRow]) -> anyhow::Result<()> {
    let mut w = csv::Writer::from_path(path).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    let io = |e: &dyn std::fmt::Display| anyhow::anyhow!("cannot write {}: {e}", path.display());
    for s in summary {
        w.serialize(s).map_err(|e| io(&e))?;
    }
    w.flush().map_err(|e| io(&e))?;
    Ok(())
}

/// Read a summary CSV.
pub fn read(path: &Path) -> anyhow::Result<Vec<SummaryRow>> {
    let mut r = csv::Reader::from_path(path).map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
    let mut out = Vec::new();
    for (i, row) in r.deserialize().enumerate() {
        out.push(row.map_err(|e| anyhow::anyhow!("{} line {}: {e}", path.display(), i + 2))?);
    }
    Ok(out)
}

/// One Fourier order's line of `choose_n.csv`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct OrderRow {
    /// Noise sd \[m\].
    pub noise_m: Option<f64>,
    /// Observed points.
    pub points: Option<f64>,
    /// Fourier roughness τ.
    pub fourier_tau: Option<f64>,
    /// Fourier sparsity ρ.
    pub fourier_rho: Option<f64>,
    /// Fourier lobe-pruning significance z.
    pub fourier_prune_z: Option<f64>,
    /// Fourier order N.
    pub terms: usize,
    /// Mean GCV score over scenarios and seeds \[m²\].
    pub gcv_mean_m2: Option<f64>,
    /// Standard error of that mean \[m²\].
    pub gcv_se_m2: Option<f64>,
    /// Mean location error \[m\] (against the truth; not used by the criterion).
    pub location_err_mean_m: Option<f64>,
    /// Mean relative magnitude error (against the truth).
    pub magnitude_rel_mean: Option<f64>,
    /// Median condition number.
    pub condition_number_median: Option<f64>,
    /// On the recommended order's line: `gcv_1se` (the rule of [`choose_order`]); `gcv_min` on
    /// the order with the smallest mean GCV when that differs; else empty.
    pub recommended: Option<Recommendation>,
}

/// The `recommended` column of `choose_n.csv`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Recommendation {
    /// The smallest order within one standard error of the smallest mean GCV.
    #[serde(rename = "gcv_1se")]
    Gcv1se,
    /// The order with the smallest mean GCV (when it differs from `gcv_1se`).
    GcvMin,
}

/// The Fourier-order curve and the order recommended by generalised cross-validation with the
/// one-standard-error rule (Breiman et al. 1984): the smallest N whose mean GCV over the sweep's
/// scenarios and seeds lies within one standard error of the smallest mean GCV. Per noise level
/// and point count. (The GCV curve of the penalised fit flattens as N grows, so its minimum
/// alone drifts to the largest N swept while buying nothing.)
pub fn choose_order(summary: &[SummaryRow]) -> Vec<OrderRow> {
    let get = |cell: &str, metric: Metric, pick: fn(&SummaryRow) -> Option<f64>| {
        summary.iter().find(|s| s.cell == cell && s.loads == LoadGroup::All && s.metric == metric).and_then(pick)
    };
    type Key = (Option<u64>, Option<u64>, Option<u64>, Option<u64>, Option<u64>);
    let mut groups: Vec<Key> = Vec::new();
    let key = |s: &SummaryRow| -> Key {
        let b = |x: Option<f64>| x.map(f64::to_bits);
        (b(s.noise_m), b(s.points), b(s.fourier_tau), b(s.fourier_rho), b(s.fourier_prune_z))
    };
    let mut out: Vec<OrderRow> = Vec::new();
    let fourier: Vec<&SummaryRow> = summary
        .iter()
        .filter(|s| s.model == RowModel::Fourier && s.loads == LoadGroup::All && s.metric == Metric::GcvM2)
        .collect();
    for s in &fourier {
        if !groups.contains(&key(s)) {
            groups.push(key(s));
        }
    }
    for g in groups {
        let mut lines: Vec<OrderRow> = fourier
            .iter()
            .filter(|s| key(s) == g)
            .filter_map(|s| {
                Some(OrderRow {
                    noise_m: s.noise_m,
                    points: s.points,
                    fourier_tau: s.fourier_tau,
                    fourier_rho: s.fourier_rho,
                    fourier_prune_z: s.fourier_prune_z,
                    terms: s.terms?,
                    gcv_mean_m2: s.mean,
                    gcv_se_m2: s.sd.map(|sd| sd / (s.count as f64).sqrt()),
                    location_err_mean_m: get(&s.cell, Metric::LocationErrM, |x| x.mean),
                    magnitude_rel_mean: get(&s.cell, Metric::MagnitudeRel, |x| x.mean),
                    condition_number_median: get(&s.cell, Metric::ConditionNumber, |x| x.median),
                    recommended: None,
                })
            })
            .collect();
        lines.sort_by_key(|l| l.terms);
        if lines.len() < 2 {
            out.extend(lines);
            continue; // one order: nothing to choose
        }
        let best = (0..lines.len()).filter(|&i| lines[i].gcv_mean_m2.is_some()).min_by(|&a, &b| {
            lines[a].gcv_mean_m2.unwrap_or(f64::INFINITY).total_cmp(&lines[b].gcv_mean_m2.unwrap_or(f64::INFINITY))
        });
        if let Some(b) = best {
            let limit = lines[b].gcv_mean_m2.unwrap_or(f64::INFINITY) + lines[b].gcv_se_m2.unwrap_or(0.0);
            let pick = (0..lines.len()).find(|&i| lines[i].gcv_mean_m2.is_some_and(|g| g <= limit)).unwrap_or(b);
            if pick != b {
                lines[b].recommended = Some(Recommendation::GcvMin);
            }
            lines[pick].recommended = Some(Recommendation::Gcv1se);
        }
        out.extend(lines);
    }
    out
}

/// Write `choose_n.csv`; returns a one-line-per-group text of the recommendations.
pub fn write_choose_order(path: &Path, lines: &[OrderRow]) -> anyhow::Result<String> {
    let mut w = csv::Writer::from_path(path).map_err(|e| anyhow::anyhow!("cannot write {}: {e}", path.display()))?;
    let mut text = String::new();
    let io = |e: &dyn std::fmt::Display| anyhow::anyhow!("cannot write {}: {e}", path.display());
    for l in lines {
        w.serialize(l).map_err(|e| io(&e))?;
        if l.recommended == Some(Recommendation::Gcv1se) {
            let _ = writeln!(
                text,
                "recommended Fourier order (GCV, one-standard-error rule): N = {} (τ = {}, ρ = {}, noise {} mm, {} \
                 points; mean location error {} mm)",
                l.terms,
                l.fourier_tau.map_or("–".into(), |t| t.to_string()),
                l.fourier_rho.map_or("–".into(), |t| t.to_string()),
                l.noise_m.map_or("–".into(), |x| format!("{:.3}", x * 1e3)),
                l.points.map_or("–".into(), |x| format!("{x:.0}")),
                l.location_err_mean_m.map_or("–".into(), |x| format!("{:.2}", x * 1e3)),
            );
        }
    }
    w.flush().map_err(|e| io(&e))?;
    Ok(text)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_enums_keep_the_csv_text() {
        // The metric names and their order, as summary.csv had them as strings (the last two
        // appended by issue 28).
        let names = "rms_m location_err_m location_err_max_m magnitude_err_n magnitude_rel resultant_err_n \
                     resultant_rel base_position_err_m shape_err_m loads_est count_correct condition_number \
                     condition_number_regularized rank effective_parameters gcv_m2 noise_sd_est_m location_sd_m \
                     magnitude_sd_n resultant_sd_n iterations converged failed adequacy_consistent \
                     adequacy_p_value truth_tangential_ratio model_correct location_within_2sd \
                     magnitude_within_2sd";
        assert_eq!(
            Metric::ALL.iter().map(|m| m.name()).collect::<Vec<_>>(),
            names.split_whitespace().collect::<Vec<_>>()
        );
        // Each enum writes its former string and reads it back.
        fn text<T: Serialize>(v: &T) -> String {
            let mut w = csv::WriterBuilder::new().has_headers(false).from_writer(Vec::new());
            w.serialize(v).unwrap();
            String::from_utf8(w.into_inner().unwrap()).unwrap().trim_end().to_string()
        }
        fn back<T: serde::de::DeserializeOwned>(s: &str) -> T {
            let mut r = csv::ReaderBuilder::new().has_headers(false).from_reader(s.as_bytes());
            r.deserialize().next().unwrap().unwrap()
        }
        for &m in Metric::ALL {
            assert_eq!(text(&(m,)), m.name());
            assert_eq!(back::<(Metric,)>(m.name()).0, m);
        }
        for (g, s) in [(LoadGroup::All, "all"), (LoadGroup::Count(0), "0"), (LoadGroup::Count(12), "12")] {
            assert_eq!((text(&(g,)), back::<(LoadGroup,)>(s).0), (s.to_string(), g));
        }
        assert!(
            csv::ReaderBuilder::new()
                .has_headers(false)
                .from_reader("some".as_bytes())
                .deserialize::<(LoadGroup,)>()
                .next()
                .unwrap()
                .is_err()
        );
        for (m, s) in [(RowModel::Fourier, "fourier"), (RowModel::Dirac, "dirac"), (RowModel::Auto, "auto")] {
            assert_eq!((text(&(m,)), back::<(RowModel,)>(s).0), (s.to_string(), m));
        }
        for (st, s) in [(Status::Ok, "ok"), (Status::Failed, "failed")] {
            assert_eq!((text(&(st,)), back::<(Status,)>(s).0), (s.to_string(), st));
        }
        for (r, s) in [(Recommendation::Gcv1se, "gcv_1se"), (Recommendation::GcvMin, "gcv_min")] {
            assert_eq!((text(&(r,)), back::<(Recommendation,)>(s).0), (s.to_string(), r));
        }
        for (r, s) in [(DiracRule::Tolerance, "tolerance"), (DiracRule::Ftest, "ftest")] {
            assert_eq!((text(&(r,)), back::<(DiracRule,)>(s).0), (s.to_string(), r));
        }
        for (v, s) in
            [(Variant::Sparse, "sparse"), (Variant::Smooth, "smooth"), (Variant::SmoothToClamp, "smooth_to_clamp")]
        {
            assert_eq!((text(&(v,)), back::<(Variant,)>(s).0), (s.to_string(), v));
        }
        assert_eq!(text(&(Some(ChosenModel::Dirac), None::<ChosenModel>)), "dirac,");
    }

    #[test]
    fn quantiles_interpolate() {
        let v = [1.0, 2.0, 3.0, 4.0, 5.0];
        assert_eq!(quantile(&v, 0.5), Some(3.0));
        assert!((quantile(&v, 0.95).unwrap() - 4.8).abs() < 1e-12);
        assert_eq!(quantile(&[], 0.5), None);
    }

    #[test]
    fn one_standard_error_rule_picks_the_smallest_order_near_the_minimum() {
        // Mean GCV 10, 5, 4.9, 4.8 with standard error 0.3 (sd 3 over 100 rows): N = 2 is
        // within one standard error of the minimum at N = 4.
        let line = |n: usize, gcv: f64| SummaryRow {
            cell: format!("fourier;terms={n}"),
            model: RowModel::Fourier,
            terms: Some(n),
            fourier_tau: Some(0.003),
            fourier_rho: Some(0.0),
            fourier_prune_z: Some(0.0),
            tol_factor: None,
            tol_m: None,
            noise_m: Some(8e-5),
            points: Some(98.0),
            engine: "cosserat".into(),
            friction: None,
            segments: None,
            loads: LoadGroup::All,
            metric: Metric::GcvM2,
            count: 100,
            mean: Some(gcv),
            sd: Some(3.0),
            median: None,
            p05: None,
            p95: None,
            dirac_rule: None,
            alpha: None,
            terms_auto: None,
            chose_dirac: None,
            terms_chosen: None,
            chose_sparse: None,
            correlated_sd_m: None,
            correlation_length_m: None,
            outlier_count: None,
            outlier_size_m: None,
            missing_tip_fraction: None,
            missing_base_fraction: None,
            density_ratio: None,
            scale_error_fraction: None,
            base_rotation_rad: None,
        };
        let s: Vec<SummaryRow> = [(1, 10.0), (2, 5.0), (3, 4.9), (4, 4.8)].iter().map(|&(n, g)| line(n, g)).collect();
        let lines = choose_order(&s);
        let pick: Vec<(usize, Option<Recommendation>)> = lines.iter().map(|l| (l.terms, l.recommended)).collect();
        let (one, min) = (Some(Recommendation::Gcv1se), Some(Recommendation::GcvMin));
        assert_eq!(pick, vec![(1, None), (2, one), (3, None), (4, min)]);
    }

    #[test]
    fn summary_groups_by_cell_and_load_count() {
        let row = |cell: &str, loads: usize, loc: f64| Row {
            scenario: "s".into(),
            cell: cell.into(),
            model: RowModel::Dirac,
            status: Status::Ok,
            loads_true: Some(loads),
            location_err_m: Some(loc),
            ..Default::default()
        };
        let rows = vec![row("a", 1, 1.0), row("a", 2, 3.0), row("b", 1, 5.0)];
        let s = summarise(&rows);
        let find = |cell: &str, loads: LoadGroup| {
            s.iter().find(|x| x.cell == cell && x.loads == loads && x.metric == Metric::LocationErrM).unwrap().mean
        };
        assert_eq!(find("a", LoadGroup::All), Some(2.0));
        assert_eq!(find("a", LoadGroup::Count(2)), Some(3.0));
        assert_eq!(find("b", LoadGroup::All), Some(5.0));
        assert!(!s.iter().any(|x| x.cell == "b" && x.loads == LoadGroup::Count(2)));
    }
}
