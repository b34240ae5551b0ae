//! The tables of `rodload run`: `table1.csv` (single loads), `table2.csv` (double loads),
//! `loads.csv` (every load of every scenario) and `summary.md` (our averages next to the
//! paper's). An empty cell means missing, never 0.

use anyhow::Context;
use nalgebra::Vector3;
use std::fmt::Write as _;
use std::path::Path;

use crate::estimate::{FourierPenalty, LoadUncertainty};
use crate::metrics::{self, PointForce};
use crate::paper;
use crate::run::{CaseResult, FOURIER_ORDER};

/// The header of `table1.csv`.
const TABLE1_HEADER: &str = "rod_length_m,test,seed,rms_fourier_m,rms_dirac_m,location_truth_m,location_fourier_m,\
     location_dirac_m,magnitude_truth_n,magnitude_fourier_n,magnitude_dirac_n,terms_dirac,location_err_dirac_m,\
     magnitude_err_dirac_n,base_position_err_dirac_m,shape_err_dirac_m,converged_dirac,elapsed_dirac_s,\
     terms_fourier,variant_fourier,model_auto\n";

/// The header of `table2.csv`.
const TABLE2_HEADER: &str = "rod_length_m,test,seed,rms_fourier_m,rms_dirac_m,location1_truth_m,location2_truth_m,\
     location1_fourier_m,location2_fourier_m,location1_dirac_m,location2_dirac_m,base_force_truth_n,\
     base_force_fourier_n,base_force_dirac_n,terms_dirac,location1_err_dirac_m,location2_err_dirac_m,\
     base_force_err_dirac_n,magnitude1_err_dirac_n,magnitude2_err_dirac_n,base_position_err_dirac_m,\
     shape_err_dirac_m,converged_dirac,elapsed_dirac_s,terms_fourier,variant_fourier,model_auto\n";

fn cell(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.6e}")).unwrap_or_default()
}

/// `terms_fourier,variant_fourier,model_auto` of a table row.
fn fourier_auto_cells(r: &CaseResult) -> String {
    let c = &r.fourier.candidate;
    let variant = c.variant.map(crate::estimate::FourierVariant::name).unwrap_or_default();
    format!("{},{variant},{}", c.terms, r.auto_model())
}

/// The paper's table a result belongs to, with its test number: `table1_test<N>` with one true
/// load (Table I), `table2_test<N>` with two (Table II). Any other scenario, a user's
/// `table1_mine.toml` or a `table1_test3` without its load, is not one of the paper's cases:
/// it goes to the table of other scenarios and loads.csv.
pub fn paper_table(r: &CaseResult) -> Option<(usize, usize)> {
    let test_no = |prefix: &str| r.name.strip_prefix(prefix).and_then(|t| t.parse::<usize>().ok());
    match (test_no("table1_test"), test_no("table2_test"), r.truth.len()) {
        (Some(t), _, 1) => Some((1, t)),
        (_, Some(t), 2) => Some((2, t)),
        _ => None,
    }
}

fn in_table(r: &CaseResult, table: usize) -> bool {
    paper_table(r).is_some_and(|(k, _)| k == table)
}

/// "1 estimate", "3 estimates".
fn count(n: usize, what: &str) -> String {
    if n == 1 { format!("1 {what}") } else { format!("{n} {what}s") }
}

/// The estimated force matched to true load `i` (nearest in arc length), if any.
fn matched(r: &CaseResult, i: usize) -> Option<&PointForce> {
    r.score.location_err_m.get(i).copied().flatten()?;
    let t = r.truth.get(i)?.s_m;
    r.estimate.iter().min_by(|a, b| (a.s_m - t).abs().total_cmp(&(b.s_m - t).abs()))
}

/// Write `loads.csv` and `summary.md`, and the paper's `table1.csv` (single loads) and
/// `table2.csv` (double loads) when the results hold the paper's cases ([`paper_table`]).
/// Returns the names of the files written, in that order.
pub fn write_tables(out: &Path, results: &[CaseResult]) -> anyhow::Result<Vec<&'static str>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let mut t1 = String::from(TABLE1_HEADER);
    let mut t2 = String::from(TABLE2_HEADER);
    let (mut n1, mut n2) = (0, 0);
    for r in results {
        match paper_table(r) {
            Some((1, t)) => {
                table1_row(&mut t1, t, r);
                n1 += 1;
            }
            Some((_, t)) => {
                table2_row(&mut t2, t, r);
                n2 += 1;
            }
            None => {}
        }
    }
    let write = |name: &str, text: String| {
        let p = out.join(name);
        std::fs::write(&p, text).with_context(|| format!("writing {}", p.display()))
    };
    write("loads.csv", loads_table(results))?;
    write("summary.md", summary(results))?;
    let mut written = vec!["loads.csv", "summary.md"];
    if n1 > 0 {
        write("table1.csv", t1)?;
        written.push("table1.csv");
    }
    if n2 > 0 {
        write("table2.csv", t2)?;
        written.push("table2.csv");
    }
    Ok(written)
}

/// One row of `table1.csv`: test `t`, a single load.
fn table1_row(t1: &mut String, t: usize, r: &CaseResult) {
    let m = matched(r, 0);
    let _ = writeln!(
        t1,
        "{},{t},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.4},{}",
        r.length_m,
        r.seed,
        cell(Some(r.fourier.rms_m)),
        cell(Some(r.rms_m)),
        cell(Some(r.truth[0].s_m)),
        cell(r.fourier.peaks.first().map(|p| p.s_m)),
        cell(m.map(|f| f.s_m)),
        cell(Some(r.truth[0].force_n.norm())),
        cell(Some(r.fourier.resultant_n.norm())),
        cell(m.map(|f| f.force_n.norm())),
        r.estimate.len(),
        cell(r.score.location_err_m[0]),
        cell(r.score.magnitude_err_n[0]),
        cell(Some(r.base_position_err_m)),
        cell(Some(r.shape_err_m)),
        r.converged,
        r.elapsed_s,
        fourier_auto_cells(r)
    );
}

/// One row of `table2.csv`: test `t`, two loads (magnitudes as their resultant).
fn table2_row(t2: &mut String, t: usize, r: &CaseResult) {
    let total = |v: &[PointForce]| v.iter().map(|f| f.force_n).sum::<Vector3<f64>>().norm();
    let (m1, m2) = (matched(r, 0), matched(r, 1));
    let fp = &r.fourier.peaks;
    let _ = writeln!(
        t2,
        "{},{t},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:.4},{}",
        r.length_m,
        r.seed,
        cell(Some(r.fourier.rms_m)),
        cell(Some(r.rms_m)),
        cell(Some(r.truth[0].s_m)),
        cell(r.truth.get(1).map(|f| f.s_m)),
        cell(fp.first().map(|p| p.s_m)),
        cell(fp.get(1).map(|p| p.s_m)),
        cell(m1.map(|f| f.s_m)),
        cell(m2.map(|f| f.s_m)),
        cell(Some(total(&r.truth))),
        cell(Some(r.fourier.resultant_n.norm())),
        cell(Some(total(&r.estimate))),
        r.estimate.len(),
        cell(r.score.location_err_m[0]),
        cell(r.score.location_err_m.get(1).copied().flatten()),
        cell(Some(r.score.resultant_err_n)),
        cell(r.score.magnitude_err_n[0]),
        cell(r.score.magnitude_err_n.get(1).copied().flatten()),
        cell(Some(r.base_position_err_m)),
        cell(Some(r.shape_err_m)),
        r.converged,
        r.elapsed_s,
        fourier_auto_cells(r)
    );
}

/// The estimate nearest arc length `s` in `v`, with its 1-σ from `sd` (matched by arc length).
fn nearest<'a>(
    v: &'a [PointForce],
    sd: &'a [LoadUncertainty],
    s: f64,
) -> Option<(&'a PointForce, Option<&'a LoadUncertainty>)> {
    let f = v.iter().min_by(|a, b| (a.s_m - s).abs().total_cmp(&(b.s_m - s).abs()))?;
    let u = sd.iter().min_by(|a, b| (a.s_m - f.s_m).abs().total_cmp(&(b.s_m - f.s_m).abs()));
    Some((f, u.filter(|u| (u.s_m - f.s_m).abs() <= 1e-9)))
}

/// `loads.csv`, for any scenario: one row per (scenario, seed, model, true load) with the true
/// load, the estimate matched to it (nearest in arc length; empty when unmatched), their
/// errors and the estimate's 1-σ. A CSV writer quotes the names.
pub fn loads_table(results: &[CaseResult]) -> String {
    let mut w = csv::Writer::from_writer(Vec::new());
    let _ = w.write_record([
        "scenario",
        "seed",
        "model",
        "load",
        "location_truth_m",
        "magnitude_truth_n",
        "location_est_m",
        "location_sd_m",
        "magnitude_est_n",
        "magnitude_sd_n",
        "location_err_m",
        "magnitude_err_n",
        "loads_est",
        "rms_m",
        "converged",
    ]);
    for r in results {
        type ModelRow<'a> = (&'a str, &'a [PointForce], &'a metrics::Score, &'a [LoadUncertainty], f64, String);
        let models: [ModelRow; 2] = [
            ("dirac", &r.estimate, &r.score, &r.uncertainties, r.rms_m, r.converged.to_string()),
            ("fourier", &r.fourier.peaks, &r.fourier.score, &r.fourier.uncertainties, r.fourier.rms_m, String::new()),
        ];
        for (model, est, score, sd, rms, converged) in models {
            for (i, t) in r.truth.iter().enumerate() {
                let m = score.location_err_m.get(i).copied().flatten().and_then(|_| nearest(est, sd, t.s_m));
                let _ = w.write_record([
                    r.name.clone(),
                    r.seed.to_string(),
                    model.into(),
                    (i + 1).to_string(),
                    cell(Some(t.s_m)),
                    cell(Some(t.force_n.norm())),
                    cell(m.map(|(f, _)| f.s_m)),
                    cell(m.and_then(|(_, u)| u.and_then(|u| u.s_sd_m))),
                    cell(m.map(|(f, _)| f.force_n.norm())),
                    cell(m.and_then(|(_, u)| u.map(|u| u.magnitude_sd_n))),
                    cell(score.location_err_m.get(i).copied().flatten()),
                    cell(score.magnitude_err_n.get(i).copied().flatten()),
                    est.len().to_string(),
                    cell(Some(rms)),
                    converged.clone(),
                ]);
            }
        }
    }
    w.into_inner().ok().and_then(|b| String::from_utf8(b).ok()).unwrap_or_default()
}

fn mean(v: &[f64]) -> Option<f64> {
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// `summary.md`: our averages next to the paper's.
pub fn summary(results: &[CaseResult]) -> String {
    let mut s = String::from("# rodload run: estimated loads\n\n");
    summary_methods(&mut s, results);
    let paper_cases = results.iter().any(|r| paper_table(r).is_some());
    if paper_cases {
        summary_paper_table(&mut s, results);
    }
    for (label, table) in [("single (Table I)", 1), ("double (Table II)", 2)] {
        let rows: Vec<&CaseResult> = results.iter().filter(|r| in_table(r, table)).collect();
        if !rows.is_empty() {
            let d = rows.iter().filter(|r| r.auto_model() == "dirac").count();
            let _ = writeln!(s, "\n`--model auto` on the {label} cases: point forces {d} of {}.", rows.len());
        }
    }
    let others: Vec<&CaseResult> = results.iter().filter(|r| paper_table(r).is_none()).collect();
    if !others.is_empty() {
        summary_others_table(&mut s, &others);
    }
    summary_unmeasured(&mut s, results);
    if paper_cases {
        let _ = writeln!(
            s,
            "\nFor double loads the magnitude columns compare the resultant (= base force), as the paper does. \
             Paper values are its reported averages over its experiments."
        );
    }
    s
}

/// The paragraph on how the two models were fitted, with the number of runs and estimates.
fn summary_methods(s: &mut String, results: &[CaseResult]) {
    let runs = results.len();
    let scenarios = results.iter().map(|r| r.name.as_str()).collect::<std::collections::BTreeSet<_>>().len();
    let estimates = format!(
        "{}, {} (a run: one scenario with one noise draw), each fitted by both models: {}",
        count(scenarios, "scenario"),
        count(runs, "run"),
        count(2 * runs, "estimate")
    );
    let _ = writeln!(
        s,
        "Sliding Dirac deltas (D): sequential procedure, a force added while its F-test against the noise \
         estimated from fourth differences of the points is significant at 1% (docs/model-selection.md). \
         Fourier series (F): the order and penalty chosen by BIC (docs/model-selection.md) among the sparse \
         fit of order {FOURIER_ORDER} (sparsity penalty ρ = {}, roughness penalty τ = {}, refitted with \
         the lobes below {} σ pruned) and unpenalised smooth fits of order 1–{} with and without the \
         clamp prior; locations are the highest peaks of |f|, magnitudes the integral of f over the rod. \
         `--model auto` (A) takes the one of D and F with the lower BIC. Location errors are for loads \
         matched by arc length. {}.\n",
        FourierPenalty::DEFAULT.rho,
        FourierPenalty::DEFAULT.tau,
        FourierPenalty::DEFAULT.prune_z,
        crate::estimate::SMOOTH_ORDERS,
        estimates
    );
}

/// The table of the paper's cases: per model, mean errors next to the paper's averages.
fn summary_paper_table(s: &mut String, results: &[CaseResult]) {
    s.push_str(
        "| cases | model | estimates | mean location error [mm] (paper) | mean magnitude error [N] (paper) | \
         mean relative magnitude error | true number of loads found |\n|---|---|---|---|---|---|---|\n",
    );
    for (label, prefix, paper) in [
        ("single (Table I)", "table1_", &paper::PAPER_AVERAGES[0]),
        ("double (Table II)", "table2_", &paper::PAPER_AVERAGES[1]),
    ] {
        let rows: Vec<&CaseResult> =
            results.iter().filter(|r| in_table(r, if prefix == "table1_" { 1 } else { 2 })).collect();
        if rows.is_empty() {
            continue;
        }
        for (model, k) in [("F", 0), ("D", 1)] {
            let score = |r: &CaseResult| if k == 0 { r.fourier.score.clone() } else { r.score.clone() };
            let loc: Vec<f64> = rows.iter().flat_map(|r| score(r).location_err_m.into_iter().flatten()).collect();
            let (mag, rel): (Vec<f64>, Vec<f64>) = if prefix == "table1_" {
                (
                    rows.iter().filter_map(|r| score(r).magnitude_err_n[0]).collect(),
                    rows.iter().filter_map(|r| score(r).magnitude_rel[0]).collect(),
                )
            } else {
                (
                    rows.iter().map(|r| score(r).resultant_err_n).collect(),
                    rows.iter().map(|r| score(r).resultant_rel).collect(),
                )
            };
            let found = if k == 1 {
                let n = rows.iter().filter(|r| r.score.count_correct).count();
                format!("{n}/{} ({:.0}%)", rows.len(), 100.0 * n as f64 / rows.len() as f64)
            } else {
                "–".into()
            };
            let fmt = |v: Option<f64>, scale: f64, digits: usize| {
                v.map(|x| format!("{:.*}", digits, x * scale)).unwrap_or("–".into())
            };
            let _ = writeln!(
                s,
                "| {label} | {model} | {} | {} ({}) | {} ({:.2}) | {}% | {found} |",
                rows.len(),
                fmt(mean(&loc), 1e3, 2),
                paper.1[k],
                fmt(mean(&mag), 1.0, 3),
                paper.2[k],
                fmt(mean(&rel), 100.0, 2),
            );
        }
    }
}

/// The table of the other scenarios: per model, loads, errors, base force, adequacy and BIC.
fn summary_others_table(s: &mut String, others: &[&CaseResult]) {
    s.push_str(
        "\nOther scenarios (every load in loads.csv; the base force |n(0)| is the resultant of all loads, \
         distributed ones included; adequate: the fit explains the data, docs/model-selection.md):\n\n\
         | scenario | seed | model | loads true / estimated | mean location error [mm] | mean magnitude error [N] \
         | base force true [N] | estimated ± 1σ [N] | error | adequate | RMS [mm] | BIC | auto |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in others {
        let auto = r.auto_model();
        let fc = &r.fourier.candidate;
        let f_label =
            format!("F (N = {}{})", fc.terms, fc.variant.map(|v| format!(", {}", v.name())).unwrap_or_default());
        for (model, n, score, rms, bf, c) in [
            ("D".to_string(), r.estimate.len(), &r.score, r.rms_m, r.base_force, &r.candidate),
            (f_label, r.fourier.peaks.len(), &r.fourier.score, r.fourier.rms_m, r.fourier.base_force, fc),
        ] {
            let loc: Vec<f64> = score.location_err_m.iter().flatten().copied().collect();
            let mag: Vec<f64> = score.magnitude_err_n.iter().flatten().copied().collect();
            // No relative error of a zero base force (an unloaded scenario): "–".
            let rel = if r.base_force_true_n > 0.0 {
                format!("{:+.1}%", 100.0 * (bf.n / r.base_force_true_n - 1.0))
            } else {
                "–".into()
            };
            let _ = writeln!(
                s,
                "| {} | {} | {model} | {} / {n} | {} | {} | {:.3} | {:.3} ± {} | {rel} | {} | {:.4} | {:.1} | {} |",
                r.name.replace('|', "\\|"),
                r.seed,
                r.truth.len(),
                mean(&loc).map_or("–".into(), |x| format!("{:.2}", x * 1e3)),
                mean(&mag).map_or("–".into(), |x| format!("{x:.4}")),
                r.base_force_true_n,
                bf.n,
                bf.sd_n.map_or("–".into(), |x| format!("{x:.3}")),
                if bf.adequate { "yes" } else { "no" },
                rms * 1e3,
                c.score,
                if c.model == auto { "chosen" } else { "" }
            );
        }
    }
}

/// What the paper could not measure: shape and base position errors, per-load magnitude errors.
fn summary_unmeasured(s: &mut String, results: &[CaseResult]) {
    let shape: Vec<f64> = results.iter().map(|r| r.shape_err_m).collect();
    let base: Vec<f64> = results.iter().map(|r| r.base_position_err_m).collect();
    let per_load: Vec<f64> = results
        .iter()
        .filter(|r| in_table(r, 2))
        .flat_map(|r| r.score.magnitude_rel.iter().flatten().copied())
        .collect();
    let Some(shape) = mean(&shape) else { return };
    let base = mean(&base).unwrap_or(f64::NAN);
    let all = if results.len() == 1 { "the one run".to_string() } else { format!("all {} runs", results.len()) };
    let _ = write!(
        s,
        "\nWhat the paper could not measure (sliding Dirac, {all}): shape error against the noise-free truth \
         {:.3} mm RMS, base position error {:.3} mm",
        shape * 1e3,
        base * 1e3,
    );
    match mean(&per_load) {
        Some(x) => {
            let _ = writeln!(s, "; per-load magnitude error of the double loads (Table II) {:.2}%.", 100.0 * x);
        }
        None => s.push_str(".\n"),
    }
}
