//! `rodload regress`: compare a sweep's `summary.csv` with a committed baseline, per metric,
//! cell, load group and statistic, within absolute and relative tolerances.
//!
//! A value is worse by d = current − baseline (metrics where lower is better) or
//! baseline − current (higher is better); it regresses when d > abs + rel·|baseline|. A baseline
//! value with no current value is a regression too (a missing cell is never ignored).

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

/// A tolerances file.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Tolerances {
    /// Statistics compared (of count, mean, sd, median, p05, p95).
    #[serde(default = "default_stats")]
    pub stats: Vec<String>,
    /// Metrics compared and their tolerances; metrics not listed are not compared.
    pub metric: BTreeMap<String, Tolerance>,
}

fn default_stats() -> Vec<String> {
    vec!["mean".into(), "p95".into()]
}

impl Default for Tolerances {
    /// Built-in: accuracy metrics may worsen by 5% (plus a small absolute floor), success rates
    /// may not drop, failures may not rise.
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
        Self { stats: default_stats(), metric }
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
        for (name, tol) in &t.metric {
            anyhow::ensure!(
                tol.abs >= 0.0 && tol.rel >= 0.0 && tol.abs.is_finite() && tol.rel.is_finite(),
                "invalid tolerance of `{name}` in {}: abs and rel must be finite and ≥ 0",
                path.display()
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
    /// Metric.
    pub metric: Metric,
    /// Cell id.
    pub cell: String,
    /// Load group.
    pub loads: LoadGroup,
    /// Statistic.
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
                metric: b.metric,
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
                    metric: c.metric,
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
                c.metric,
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

/// `rodload regress`: returns (passed, report text).
pub fn run(baseline: &Path, current: &Path, tolerances: Option<&Path>) -> anyhow::Result<(bool, String)> {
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
        !cmp.is_empty(),
        "nothing compared: no metric of {tol_name} ({}) is in the baseline {}",
        tol.metric.keys().cloned().collect::<Vec<_>>().join(", "),
        baseline.display()
    );
    Ok((passes(&cmp), report(&cmp)))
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
        assert!(c.iter().any(|x| x.verdict == Verdict::Missing && x.metric == Metric::CountCorrect));
    }
}
