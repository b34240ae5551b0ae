//! `rodload regress`: compare a sweep's `summary.csv` with a committed baseline, per metric,
//! cell, load group and statistic, within absolute and relative tolerances.
//!
//! A value is worse by d = current − baseline (metrics where lower is better) or
//! baseline − current (higher is better); it regresses when d > abs + rel·|baseline|. A baseline
//! value with no current value is a regression too (a missing cell is never ignored).
//!
//! The automatic choices are gated too: the choice columns of each cell and load group
//! (`chose_dirac`, `terms_chosen`, `chose_sparse`: what `--terms auto`, `--model auto` and the
//! count rules picked, [`Choice`]) regress when they change, either way, by more than
//! abs + rel·|baseline| (`[choice.NAME]` in the tolerances file): a choice has no better
//! direction, a change of what the rules pick on the gate's sweep is to be looked at (and
//! re-baselined on purpose). Whether the choice is right is the metric `model_correct`.

use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::Path;

use serde::Deserialize;

use crate::sweep::summary::{self, LoadGroup, Metric, SummaryRow};

/// Which direction is better.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Better {
    /// Errors, failure rates.
    Lower,
    /// Success rates.
    Higher,
}

/// The tolerance of one metric.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tolerance {
    /// Allowed worsening, in the metric's unit.
    #[serde(default)]
    pub abs: f64,
    /// Allowed worsening relative to |baseline|.
    #[serde(default)]
    pub rel: f64,
    /// Direction (default: lower is better).
    #[serde(default = "lower")]
    pub better: Better,
}

fn lower() -> Better {
    Better::Lower
}

/// The tolerance of one choice column: a change either way by more than abs + rel·|baseline|
/// regresses.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ChoiceTolerance {
    /// Allowed change, in the column's unit (a fraction of the group's rows, or a mean size).
    #[serde(default)]
    pub abs: f64,
    /// Allowed change relative to |baseline|.
    #[serde(default)]
    pub rel: f64,
}

/// A choice column of `summary.csv`: per cell and load group, what the rules chose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Choice {
    /// `chose_dirac`: the fraction of estimates that are point forces.
    ChoseDirac,
    /// `terms_chosen`: the mean size of the estimates (point forces, or the Fourier order).
    TermsChosen,
    /// `chose_sparse`: the fraction of Fourier estimates that are the sparse series.
    ChoseSparse,
}

impl Choice {
    /// Every choice column, in the order of `summary.csv`.
    pub const ALL: [Choice; 3] = [Choice::ChoseDirac, Choice::TermsChosen, Choice::ChoseSparse];

    /// The column name (and the `[choice.NAME]` of a tolerances file).
    pub fn name(self) -> &'static str {
        match self {
            Self::ChoseDirac => "chose_dirac",
            Self::TermsChosen => "terms_chosen",
            Self::ChoseSparse => "chose_sparse",
        }
    }

    /// Its value on a summary line (None: empty).
    pub fn value(self, s: &SummaryRow) -> Option<f64> {
        match self {
            Self::ChoseDirac => s.chose_dirac,
            Self::TermsChosen => s.terms_chosen,
            Self::ChoseSparse => s.chose_sparse,
        }
    }
}

/// What a comparison is of: a summarised metric's statistic, or a choice column.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Quantity {
    /// A metric (its statistic in [`Comparison::stat`]).
    Metric(Metric),
    /// A choice column (its [`Comparison::stat`] is `value`).
    Choice(Choice),
}

impl std::fmt::Display for Quantity {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        match self {
            Self::Metric(m) => f.pad(m.name()),
            Self::Choice(c) => f.pad(c.name()),
        }
    }
}

/// The smallest change of a choice column is one row of its group (1/18 of the largest group
/// of the CI sweep, for a fraction; 1/18 of a force or an order, for a mean size): the built-in
/// tolerance fails any change and absorbs only the rounding of a mean.
pub const CHOICE_ABS: f64 = 1e-9;

/// A tolerances file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tolerances {
    /// Statistics compared (of count, mean, sd, median, p05, p95).
    #[serde(default = "default_stats")]
    pub stats: Vec<String>,
    /// Metrics compared and their tolerances; metrics not listed are not compared.
    pub metric: BTreeMap<String, Tolerance>,
    /// Choice columns compared and their tolerances (`[choice.chose_dirac]`, …); columns not
    /// listed are not compared. (Optional: a file without it gates no choice, as before.)
    #[serde(default)]
    pub choice: BTreeMap<String, ChoiceTolerance>,
}

fn default_stats() -> Vec<String> {
    vec!["mean".into(), "p95".into()]
}

impl Default for Tolerances {
    /// Built-in: accuracy metrics may worsen by 5% (plus a small absolute floor), success rates
    /// (and `model_correct`) may not drop, failures may not rise, choices may not change.
    fn default() -> Self {
        let t = |abs: f64, rel: f64, better: Better| Tolerance { abs, rel, better };
        let mut metric = BTreeMap::new();
        for m in ["rms_m", "location_err_m", "location_err_max_m", "base_position_err_m", "shape_err_m"] {
            metric.insert(m.into(), t(1e-6, 0.05, Better::Lower));
        }
        for m in ["magnitude_err_n", "resultant_err_n"] {
            metric.insert(m.into(), t(1e-4, 0.05, Better::Lower));
        }
        for m in ["magnitude_rel", "resultant_rel"] {
            metric.insert(m.into(), t(1e-4, 0.05, Better::Lower));
        }
        metric.insert("count_correct".into(), t(0.0, 0.0, Better::Higher));
        metric.insert("converged".into(), t(0.0, 0.0, Better::Higher));
        metric.insert("failed".into(), t(0.0, 0.0, Better::Lower));
        metric.insert("model_correct".into(), t(0.0, 0.0, Better::Higher));
        let choice =
            Choice::ALL.iter().map(|c| (c.name().into(), ChoiceTolerance { abs: CHOICE_ABS, rel: 0.0 })).collect();
        Self { stats: default_stats(), metric, choice }
    }
}

impl Tolerances {
    /// Read a tolerances TOML file.
    pub fn from_toml(path: &Path) -> anyhow::Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| anyhow::anyhow!("cannot read {}: {e}", path.display()))?;
        let t: Self =
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("invalid tolerances file {}: {e}", path.display()))?;
        anyhow::ensure!(
            !t.stats.is_empty(),
            "`stats = []` in {}: the gate would compare nothing; list some of count, mean, sd, median, p05, p95 \
             (default: mean and p95)",
            path.display()
        );
        anyhow::ensure!(
            !t.metric.is_empty(),
            "no `[metric.NAME]` table in {}: the gate would compare nothing",
            path.display()
        );
        for s in &t.stats {
            anyhow::ensure!(
                ["count", "mean", "sd", "median", "p05", "p95"].contains(&s.as_str()),
                "invalid statistic `{s}` in {}: use count, mean, sd, median, p05 or p95",
                path.display()
            );
        }
        let limits =
            t.metric.iter().map(|(n, x)| (n, x.abs, x.rel)).chain(t.choice.iter().map(|(n, x)| (n, x.abs, x.rel)));
        for (name, abs, rel) in limits {
            anyhow::ensure!(
                abs >= 0.0 && rel >= 0.0 && abs.is_finite() && rel.is_finite(),
                "invalid tolerance of `{name}` in {}: abs and rel must be finite and ≥ 0",
                path.display()
            );
        }
        if let Some(bad) = t.choice.keys().find(|n| Choice::ALL.iter().all(|c| c.name() != n.as_str())) {
            anyhow::bail!(
                "`[choice.{bad}]` in {} names no choice column: use {}",
                path.display(),
                Choice::ALL.map(Choice::name).join(", ")
            );
        }
        Ok(t)
    }
}

/// The verdict on one compared value.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verdict {
    /// Better or equal.
    Improved,
    /// Worse, but within tolerance.
    Within,
    /// Worse beyond tolerance.
    Regressed,
    /// In the baseline, absent from the current summary.
    Missing,
    /// Absent from the baseline (new cell or metric): reported, not failed.
    New,
}

/// One compared value.
#[derive(Debug, Clone, PartialEq)]
pub struct Comparison {
    /// The metric or choice column.
    pub quantity: Quantity,
    /// Cell id.
    pub cell: String,
    /// Load group.
    pub loads: LoadGroup,
    /// Statistic (`value` for a choice column).
    pub stat: String,
    /// Baseline value.
    pub baseline: Option<f64>,
    /// Current value.
    pub current: Option<f64>,
    /// Allowed worsening.
    pub allowed: f64,
    /// Verdict.
    pub verdict: Verdict,
}

fn stat(s: &SummaryRow, name: &str) -> Option<f64> {
    match name {
        "count" => Some(s.count as f64),
        "mean" => s.mean,
        "sd" => s.sd,
        "median" => s.median,
        "p05" => s.p05,
        "p95" => s.p95,
        _ => None,
    }
}

/// Compare `current` with `baseline`.
pub fn compare(baseline: &[SummaryRow], current: &[SummaryRow], tol: &Tolerances) -> Vec<Comparison> {
    let key = |s: &SummaryRow| (s.cell.clone(), s.loads, s.metric);
    let cur: HashMap<_, &SummaryRow> = current.iter().map(|s| (key(s), s)).collect();
    let base: HashMap<_, &SummaryRow> = baseline.iter().map(|s| (key(s), s)).collect();
    let mut out = Vec::new();
    for b in baseline {
        let Some(t) = tol.metric.get(b.metric.name()) else { continue };
        for st in &tol.stats {
            let Some(bv) = stat(b, st) else { continue };
            let cv = cur.get(&key(b)).and_then(|c| stat(c, st));
            let allowed = t.abs + t.rel * bv.abs();
            let verdict = match cv {
                None => Verdict::Missing,
                Some(cv) => {
                    let worse = match t.better {
                        Better::Lower => cv - bv,
                        Better::Higher => bv - cv,
                    };
                    if worse <= 0.0 {
                        Verdict::Improved
                    } else if worse <= allowed {
                        Verdict::Within
                    } else {
                        Verdict::Regressed
                    }
                }
            };
            out.push(Comparison {
                quantity: Quantity::Metric(b.metric),
                cell: b.cell.clone(),
                loads: b.loads,
                stat: st.clone(),
                baseline: Some(bv),
                current: cv,
                allowed,
                verdict,
            });
        }
    }
    for c in current {
        if !tol.metric.contains_key(c.metric.name()) || base.contains_key(&key(c)) {
            continue;
        }
        for st in &tol.stats {
            if let Some(cv) = stat(c, st) {
                out.push(Comparison {
                    quantity: Quantity::Metric(c.metric),
                    cell: c.cell.clone(),
                    loads: c.loads,
                    stat: st.clone(),
                    baseline: None,
                    current: Some(cv),
                    allowed: 0.0,
                    verdict: Verdict::New,
                });
            }
        }
    }
    out.extend(compare_choices(baseline, current, tol));
    out
}

/// The first line of each (cell, load group), in file order: it carries the group's choice
/// columns (every metric line of a group repeats them).
fn groups(rows: &[SummaryRow]) -> Vec<((String, LoadGroup), &SummaryRow)> {
    let mut seen = std::collections::HashSet::new();
    rows.iter().filter(|s| seen.insert((s.cell.clone(), s.loads))).map(|s| ((s.cell.clone(), s.loads), s)).collect()
}

/// Compare the choice columns listed in `tol.choice`, per cell and load group: a change either
/// way beyond abs + rel·|baseline| regresses, a baseline value without a current one is missing.
fn compare_choices(baseline: &[SummaryRow], current: &[SummaryRow], tol: &Tolerances) -> Vec<Comparison> {
    let listed: Vec<(Choice, &ChoiceTolerance)> =
        Choice::ALL.iter().filter_map(|&c| tol.choice.get(c.name()).map(|t| (c, t))).collect();
    let base = groups(baseline);
    let cur: HashMap<(String, LoadGroup), &SummaryRow> = groups(current).into_iter().collect();
    let mut out = Vec::new();
    let comparison = |key: &(String, LoadGroup), choice, baseline, current, allowed, verdict| Comparison {
        quantity: Quantity::Choice(choice),
        cell: key.0.clone(),
        loads: key.1,
        stat: "value".into(),
        baseline,
        current,
        allowed,
        verdict,
    };
    for (key, b) in &base {
        for &(choice, t) in &listed {
            let Some(bv) = choice.value(b) else { continue };
            let cv = cur.get(key).and_then(|c| choice.value(c));
            let allowed = t.abs + t.rel * bv.abs();
            let verdict = match cv.map(|cv| (cv - bv).abs()) {
                None => Verdict::Missing,
                Some(d) if d <= 0.0 => Verdict::Improved,
                Some(d) if d <= allowed => Verdict::Within,
                Some(_) => Verdict::Regressed,
            };
            out.push(comparison(key, choice, Some(bv), cv, allowed, verdict));
        }
    }
    let in_base: std::collections::HashSet<&(String, LoadGroup)> = base.iter().map(|(k, _)| k).collect();
    for (key, c) in groups(current).iter().filter(|(k, _)| !in_base.contains(k)) {
        for &(choice, _) in &listed {
            if let Some(cv) = choice.value(c) {
                out.push(comparison(key, choice, None, Some(cv), 0.0, Verdict::New));
            }
        }
    }
    out
}

fn fmt(v: Option<f64>) -> String {
    v.map_or("–".into(), |x| format!("{x:.4e}"))
}

/// The report: a table of what got worse (and what is missing or new), then the counts.
pub fn report(comparisons: &[Comparison]) -> String {
    let mut s = String::new();
    let shown: Vec<&Comparison> =
        comparisons.iter().filter(|c| !matches!(c.verdict, Verdict::Improved | Verdict::Within)).collect();
    if !shown.is_empty() {
        let _ =
            writeln!(s, "verdict    metric                 stat  loads cell | baseline → current (change, allowed)");
        for c in &shown {
            let change = match (c.baseline, c.current) {
                (Some(b), Some(v)) => {
                    let rel =
                        if b.abs() > 0.0 { format!(" = {:+.1}%", 100.0 * (v - b) / b.abs()) } else { String::new() };
                    format!("{:+.3e}{rel}", v - b)
                }
                _ => "–".into(),
            };
            let _ = writeln!(
                s,
                "{:<10} {:<22} {:<5} {:<5} {} | {} → {} ({change}, allowed {:.3e})",
                match c.verdict {
                    Verdict::Regressed => "REGRESSED",
                    Verdict::Missing => "MISSING",
                    Verdict::New => "new",
                    _ => "",
                },
                c.quantity,
                c.stat,
                c.loads,
                c.cell,
                fmt(c.baseline),
                fmt(c.current),
                c.allowed
            );
        }
    }
    let count = |v: Verdict| comparisons.iter().filter(|c| c.verdict == v).count();
    let _ = writeln!(
        s,
        "{} compared: {} improved or equal, {} worse within tolerance, {} regressed, {} missing, {} new",
        comparisons.len(),
        count(Verdict::Improved),
        count(Verdict::Within),
        count(Verdict::Regressed),
        count(Verdict::Missing),
        count(Verdict::New)
    );
    s
}

/// Whether the comparisons pass the gate.
pub fn passes(comparisons: &[Comparison]) -> bool {
    !comparisons.iter().any(|c| matches!(c.verdict, Verdict::Regressed | Verdict::Missing))
}

/// Why the comparisons fail the gate, in words (None when they pass): values that regressed,
/// baseline values with no current one (naming up to three of their cells), or no cell in
/// common at all (a summary of another sweep).
pub fn failure(comparisons: &[Comparison]) -> Option<String> {
    let count = |v: Verdict| comparisons.iter().filter(|c| c.verdict == v).count();
    let (regressed, missing, new) = (count(Verdict::Regressed), count(Verdict::Missing), count(Verdict::New));
    if regressed == 0 && missing == 0 {
        return None;
    }
    let mut cells: Vec<&str> = Vec::new();
    for c in comparisons.iter().filter(|c| c.verdict == Verdict::Missing) {
        if !cells.contains(&c.cell.as_str()) {
            cells.push(&c.cell);
        }
    }
    let shown = cells.iter().take(3).map(|c| format!("`{c}`")).collect::<Vec<_>>().join(", ");
    let more = if cells.len() > 3 { format!(" and {} more", cells.len() - 3) } else { String::new() };
    Some(if regressed == 0 && missing + new == comparisons.len() {
        format!(
            "nothing in common: none of the baseline's {missing} values has a current value ({new} current values are \
             not in the baseline): the current summary comes from another sweep or configuration; compare summaries \
             of the same sweep config"
        )
    } else if regressed == 0 {
        format!(
            "nothing regressed, but {missing} baseline values have no current value (cells {shown}{more}): the current \
             sweep lacks cells the baseline has"
        )
    } else if missing > 0 {
        format!(
            "accuracy regressed: {regressed} values, and {missing} baseline values have no current value (cells {shown}{more})"
        )
    } else {
        format!("accuracy regressed: {regressed} values")
    })
}

/// Read a summary for the gate: a file (not a directory) with at least one row.
fn read_summary(role: &str, path: &Path) -> anyhow::Result<Vec<SummaryRow>> {
    anyhow::ensure!(
        !path.is_dir(),
        "the {role} summary {} is a directory: pass its summary.csv (e.g. {})",
        path.display(),
        path.join("summary.csv").display()
    );
    anyhow::ensure!(path.exists(), "the {role} summary {} does not exist", path.display());
    let rows = summary::read(path)?;
    anyhow::ensure!(
        !rows.is_empty(),
        "the {role} summary {} has no rows: the gate would check nothing (did the sweep run?)",
        path.display()
    );
    Ok(rows)
}

/// `rodload regress`: returns why the gate fails ([`failure`]; None when it passes) and the report text.
pub fn run(baseline: &Path, current: &Path, tolerances: Option<&Path>) -> anyhow::Result<(Option<String>, String)> {
    let tol_path = tolerances.map(Path::to_path_buf).or_else(|| {
        let p = baseline.parent().unwrap_or(Path::new(".")).join("tolerances.toml");
        p.exists().then_some(p)
    });
    let tol = match &tol_path {
        Some(p) => Tolerances::from_toml(p)?,
        None => Tolerances::default(),
    };
    let b = read_summary("baseline", baseline)?;
    let c = read_summary("current", current)?;
    // A tolerance for a metric the baseline lacks (a misspelling such as `rms_mm`) checks nothing.
    let known: std::collections::BTreeSet<&str> = b.iter().map(|r| r.metric.name()).collect();
    let tol_name = tol_path.as_ref().map_or("the built-in tolerances".to_string(), |p| p.display().to_string());
    let misspelt = tol_path.as_ref().and_then(|_| tol.metric.keys().find(|m| !known.contains(m.as_str())));
    if let Some(bad) = misspelt {
        anyhow::bail!(
            "`[metric.{bad}]` in {tol_name} names no metric of the baseline {}: the gate would not check it. \
             Known metrics: {}",
            baseline.display(),
            known.iter().copied().collect::<Vec<_>>().join(", ")
        );
    }
    let cmp = compare(&b, &c, &tol);
    anyhow::ensure!(
        cmp.iter().any(|c| matches!(c.quantity, Quantity::Metric(_))),
        "nothing compared: no metric of {tol_name} ({}) is in the baseline {}",
        tol.metric.keys().cloned().collect::<Vec<_>>().join(", "),
        baseline.display()
    );
    Ok((failure(&cmp), report(&cmp)))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(cell: &str, metric: Metric, mean: f64) -> SummaryRow {
        SummaryRow {
            cell: cell.into(),
            model: crate::sweep::rows::RowModel::Dirac,
            terms: None,
            fourier_tau: None,
            fourier_rho: None,
            fourier_prune_z: None,
            tol_factor: None,
            tol_m: None,
            noise_m: None,
            points: None,
            engine: String::new(),
            friction: None,
            segments: None,
            loads: LoadGroup::All,
            metric,
            count: 3,
            mean: Some(mean),
            sd: None,
            median: Some(mean),
            p05: Some(mean),
            p95: Some(mean),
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
        }
    }

    #[test]
    fn direction_and_tolerance_decide() {
        let tol = Tolerances::default();
        let base = [row("a", Metric::LocationErrM, 1e-3), row("a", Metric::CountCorrect, 0.9)];
        let better = [row("a", Metric::LocationErrM, 0.9e-3), row("a", Metric::CountCorrect, 1.0)];
        assert!(passes(&compare(&base, &better, &tol)));
        let within = [row("a", Metric::LocationErrM, 1.04e-3), row("a", Metric::CountCorrect, 0.9)];
        assert!(passes(&compare(&base, &within, &tol)));
        let worse = [row("a", Metric::LocationErrM, 1.2e-3), row("a", Metric::CountCorrect, 0.9)];
        assert!(!passes(&compare(&base, &worse, &tol)));
        let fewer = [row("a", Metric::LocationErrM, 1e-3), row("a", Metric::CountCorrect, 0.8)];
        assert!(!passes(&compare(&base, &fewer, &tol)));
        let missing = [row("a", Metric::LocationErrM, 1e-3)];
        let c = compare(&base, &missing, &tol);
        assert!(!passes(&c));
        assert!(
            c.iter().any(|x| x.verdict == Verdict::Missing && x.quantity == Quantity::Metric(Metric::CountCorrect))
        );
    }

    /// The failure says what happened (issue 26): a regression, cells missing with nothing
    /// regressed, or a summary of another sweep with no cell in common.
    #[test]
    fn failure_says_what_happened() {
        let tol = Tolerances::default();
        let base = [row("a", Metric::LocationErrM, 1e-3), row("b", Metric::LocationErrM, 1e-3)];
        assert_eq!(failure(&compare(&base, &base, &tol)), None);
        let worse = [row("a", Metric::LocationErrM, 2e-3), row("b", Metric::LocationErrM, 1e-3)];
        let w = failure(&compare(&base, &worse, &tol)).expect("fails");
        assert!(w.starts_with("accuracy regressed: ") && !w.contains("no current value"), "{w}");
        let fewer = [row("a", Metric::LocationErrM, 1e-3)];
        let f = failure(&compare(&base, &fewer, &tol)).expect("fails");
        assert!(f.starts_with("nothing regressed") && f.contains("`b`") && !f.contains("`a`"), "{f}");
        let other = [row("x", Metric::LocationErrM, 1e-3)];
        let o = failure(&compare(&base, &other, &tol)).expect("fails");
        assert!(o.starts_with("nothing in common") && o.contains("another sweep"), "{o}");
    }

    /// A group of two metric lines with the choice columns `chose_dirac`, `terms_chosen`.
    fn group(cell: &str, chose_dirac: Option<f64>, terms: Option<f64>) -> Vec<SummaryRow> {
        [Metric::LocationErrM, Metric::CountCorrect]
            .map(|m| SummaryRow { chose_dirac, terms_chosen: terms, ..row(cell, m, 0.5) })
            .to_vec()
    }

    fn choice_verdicts(c: &[Comparison], choice: Choice) -> Vec<Verdict> {
        c.iter().filter(|x| x.quantity == Quantity::Choice(choice)).map(|x| x.verdict).collect()
    }

    #[test]
    fn a_changed_choice_fails_either_way() {
        let tol = Tolerances::default();
        let base = group("auto", Some(0.5), Some(1.5));
        // The same choices: each compared once per group (not once per metric line), equal.
        let same = compare(&base, &base, &tol);
        assert!(passes(&same));
        assert_eq!(choice_verdicts(&same, Choice::ChoseDirac), vec![Verdict::Improved]);
        assert_eq!(choice_verdicts(&same, Choice::TermsChosen), vec![Verdict::Improved]);
        // An empty column (chose_sparse of a Dirac cell) is not compared.
        assert!(choice_verdicts(&same, Choice::ChoseSparse).is_empty());
        // One row of 18 choosing otherwise, up or down, fails; so does a choice that vanished.
        for cur in [
            group("auto", Some(0.5 + 1.0 / 18.0), Some(1.5)),
            group("auto", Some(0.5 - 1.0 / 18.0), Some(1.5)),
            group("auto", Some(0.5), Some(1.5 + 1.0 / 18.0)),
            group("auto", None, Some(1.5)),
        ] {
            let c = compare(&base, &cur, &tol);
            assert!(!passes(&c), "{cur:?}");
        }
        // A tolerances file without `[choice]` gates no choice (the format before them).
        let old: Tolerances = toml::from_str("[metric.location_err_m]\nabs = 1e-5\n").unwrap();
        assert!(old.choice.is_empty());
        let c = compare(&base, &group("auto", Some(1.0), Some(3.0)), &old);
        assert!(passes(&c) && c.iter().all(|x| matches!(x.quantity, Quantity::Metric(_))));
        // A tolerance admits a change within it, either way.
        let loose: Tolerances = toml::from_str(
            "[metric.location_err_m]\nabs = 1e-5\n[choice.chose_dirac]\nabs = 0.1\n[choice.terms_chosen]\nrel = 0.1\n",
        )
        .unwrap();
        let c = compare(&base, &group("auto", Some(0.45), Some(1.6)), &loose);
        assert!(passes(&c));
        assert_eq!(choice_verdicts(&c, Choice::ChoseDirac), vec![Verdict::Within]);
        assert!(!passes(&compare(&base, &group("auto", Some(0.5), Some(1.7)), &loose)));
        // A new cell is reported, not failed.
        let mut more = base.clone();
        more.extend(group("new", Some(1.0), Some(2.0)));
        let c = compare(&base, &more, &tol);
        assert!(passes(&c));
        assert_eq!(choice_verdicts(&c, Choice::ChoseDirac), vec![Verdict::Improved, Verdict::New]);
    }
}
