//! `summary.csv` (per cell and load count: count, mean, median, p05, p95 of each metric over
//! seeds and scenarios) and `choose_n.csv` (the Fourier order recommended by generalised
//! cross-validation), both computed from `rows.csv` alone.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::rows::Row;

/// One line of `summary.csv`. The cell columns repeat those of [`Row`] field by field: the csv
/// crate cannot serialise a `#[serde(flatten)]` struct.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SummaryRow {
    /// Cell id.
    pub cell: String,
    /// Model.
    pub model: String,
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
    pub loads: String,
    /// Metric (a `rows.csv` column, or `converged` / `failed` as fractions).
    pub metric: String,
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
}

/// The metrics summarised, with their value in a row.
type Metric = (&'static str, fn(&Row) -> Option<f64>);

/// Every summarised metric (timing columns are left out: they are not reproducible).
pub const METRICS: &[Metric] = &[
    ("rms_m", |r| r.rms_m),
    ("location_err_m", |r| r.location_err_m),
    ("location_err_max_m", |r| r.location_err_max_m),
    ("magnitude_err_n", |r| r.magnitude_err_n),
    ("magnitude_rel", |r| r.magnitude_rel),
    ("resultant_err_n", |r| r.resultant_err_n),
    ("resultant_rel", |r| r.resultant_rel),
    ("base_position_err_m", |r| r.base_position_err_m),
    ("shape_err_m", |r| r.shape_err_m),
    ("loads_est", |r| r.loads_est.map(|x| x as f64)),
    ("count_correct", |r| r.count_correct),
    ("condition_number", |r| r.condition_number),
    ("condition_number_regularized", |r| r.condition_number_regularized),
    ("rank", |r| r.rank.map(|x| x as f64)),
    ("effective_parameters", |r| r.effective_parameters),
    ("gcv_m2", |r| r.gcv_m2),
    ("noise_sd_est_m", |r| r.noise_sd_est_m),
    ("location_sd_m", |r| r.location_sd_m),
    ("magnitude_sd_n", |r| r.magnitude_sd_n),
    ("resultant_sd_n", |r| r.resultant_sd_n),
    ("iterations", |r| r.iterations.map(|x| x as f64)),
    ("converged", |r| (r.status == "ok").then(|| if r.converged == Some(true) { 1.0 } else { 0.0 })),
    ("failed", |r| Some(if r.status == "ok" { 0.0 } else { 1.0 })),
    ("adequacy_consistent", |r| r.adequacy_consistent),
    ("adequacy_p_value", |r| r.adequacy_p_value),
    ("truth_tangential_ratio", |r| r.truth_tangential_ratio),
];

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
        let mut groups: Vec<String> = vec!["all".into()];
        let mut counts: Vec<usize> = rs.iter().filter_map(|r| r.loads_true).collect();
        counts.sort_unstable();
        counts.dedup();
        groups.extend(counts.iter().map(|c| c.to_string()));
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
        for g in &groups {
            let members: Vec<&Row> = rs
                .iter()
                .copied()
                .filter(|r| g == "all" || r.loads_true.map(|c| c.to_string()).as_ref() == Some(g))
                .collect();
            for (name, f) in METRICS {
                let (count, mean, sd, median, p05, p95) = stats(members.iter().filter_map(|r| f(r)).collect());
                out.push(SummaryRow {
                    cell: cell.clone(),
                    model: first.model.clone(),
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
                    loads: g.clone(),
                    metric: (*name).into(),
                    count,
                    mean,
                    sd,
                    median,
                    p05,
                    p95,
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
    /// the order with the smallest mean GCV when that differs.
    pub recommended: String,
}

/// The Fourier-order curve and the order recommended by generalised cross-validation with the
/// one-standard-error rule (Breiman et al. 1984): the smallest N whose mean GCV over the sweep's
/// scenarios and seeds lies within one standard error of the smallest mean GCV. Per noise level
/// and point count. (The GCV curve of the penalised fit flattens as N grows, so its minimum
/// alone drifts to the largest N swept while buying nothing.)
pub fn choose_order(summary: &[SummaryRow]) -> Vec<OrderRow> {
    let get = |cell: &str, metric: &str, pick: fn(&SummaryRow) -> Option<f64>| {
        summary.iter().find(|s| s.cell == cell && s.loads == "all" && s.metric == metric).and_then(pick)
    };
    type Key = (Option<u64>, Option<u64>, Option<u64>, Option<u64>, Option<u64>);
    let mut groups: Vec<Key> = Vec::new();
    let key = |s: &SummaryRow| -> Key {
        let b = |x: Option<f64>| x.map(f64::to_bits);
        (b(s.noise_m), b(s.points), b(s.fourier_tau), b(s.fourier_rho), b(s.fourier_prune_z))
    };
    let mut out: Vec<OrderRow> = Vec::new();
    let fourier: Vec<&SummaryRow> =
        summary.iter().filter(|s| s.model == "fourier" && s.loads == "all" && s.metric == "gcv_m2").collect();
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
                    location_err_mean_m: get(&s.cell, "location_err_m", |x| x.mean),
                    magnitude_rel_mean: get(&s.cell, "magnitude_rel", |x| x.mean),
                    condition_number_median: get(&s.cell, "condition_number", |x| x.median),
                    recommended: String::new(),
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
                lines[b].recommended = "gcv_min".into();
            }
            lines[pick].recommended = "gcv_1se".into();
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
        if l.recommended == "gcv_1se" {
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
            model: "fourier".into(),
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
            loads: "all".into(),
            metric: "gcv_m2".into(),
            count: 100,
            mean: Some(gcv),
            sd: Some(3.0),
            median: None,
            p05: None,
            p95: None,
        };
        let s: Vec<SummaryRow> = [(1, 10.0), (2, 5.0), (3, 4.9), (4, 4.8)].iter().map(|&(n, g)| line(n, g)).collect();
        let lines = choose_order(&s);
        let pick: Vec<(usize, &str)> = lines.iter().map(|l| (l.terms, l.recommended.as_str())).collect();
        assert_eq!(pick, vec![(1, ""), (2, "gcv_1se"), (3, ""), (4, "gcv_min")]);
    }

    #[test]
    fn summary_groups_by_cell_and_load_count() {
        let row = |cell: &str, loads: usize, loc: f64| Row {
            scenario: "s".into(),
            cell: cell.into(),
            model: "dirac".into(),
            status: "ok".into(),
            loads_true: Some(loads),
            location_err_m: Some(loc),
            ..Default::default()
        };
        let rows = vec![row("a", 1, 1.0), row("a", 2, 3.0), row("b", 1, 5.0)];
        let s = summarise(&rows);
        let find = |cell: &str, loads: &str| {
            s.iter().find(|x| x.cell == cell && x.loads == loads && x.metric == "location_err_m").unwrap().mean
        };
        assert_eq!(find("a", "all"), Some(2.0));
        assert_eq!(find("a", "2"), Some(3.0));
        assert_eq!(find("b", "all"), Some(5.0));
        assert!(!s.iter().any(|x| x.cell == "b" && x.loads == "2"));
    }
}
