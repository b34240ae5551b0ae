//! `rodload regress` gates the automatic choices (issue 15): the choice columns of the committed
//! CI baseline (`results/baseline/summary.csv`, with `results/baseline/tolerances.toml`), run as
//! the binary:
//!
//! - the baseline against itself passes, with every choice column of every group compared once;
//! - the baseline with one group's choice doctored (as if `--model auto` had chosen otherwise on
//!   one trial of 18, or `--terms auto` another order on one trial) fails, naming that column
//!   and group, and only it;
//! - a tolerances file of the format before the choices (no `[choice]` table) still works and
//!   gates no choice; a misspelt choice is refused.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

const SUITE: &str = "regress_choices";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn baseline() -> PathBuf {
    root().join("results/baseline/summary.csv")
}

fn tolerances() -> PathBuf {
    root().join("results/baseline/tolerances.toml")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn regress(current: &Path, tolerances: &Path) -> Output {
    let args: Vec<OsString> = vec![
        "regress".into(),
        "--baseline".into(),
        baseline().into(),
        "--current".into(),
        current.into(),
        "--tolerances".into(),
        tolerances.into(),
    ];
    let o = Command::new(env!("CARGO_BIN_EXE_rodload")).args(&args).output().expect("run rodload");
    assert!(!text(&o.stderr).contains("panicked"), "{}", text(&o.stderr));
    o
}

/// The number just before `marker` in `text` (e.g. "3 regressed").
fn number_before(text: &str, marker: &str) -> usize {
    let at = text.find(marker).unwrap_or_else(|| panic!("no {marker:?} in:\n{text}"));
    let word = text[..at].split_whitespace().last().unwrap_or_default();
    word.parse().unwrap_or_else(|e| panic!("{word:?} before {marker:?} ({e}):\n{text}"))
}

/// The baseline with `column` of every line of (`cell_prefix`, `loads`) replaced by
/// `f(old value)`, written to `path`; returns the old and new values.
fn doctor(path: &Path, cell_prefix: &str, loads: &str, column: &str, f: impl Fn(f64) -> f64) -> (f64, f64) {
    let mut r = csv::Reader::from_path(baseline()).expect("baseline");
    let header = r.headers().expect("header").clone();
    let col = |name: &str| header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name}"));
    let (c_cell, c_loads, c_col) = (col("cell"), col("loads"), col(column));
    let mut w = csv::Writer::from_path(path).expect("write the doctored summary");
    w.write_record(&header).expect("header");
    let mut changed = None;
    for rec in r.records() {
        let rec = rec.expect("a record");
        let mut fields: Vec<String> = rec.iter().map(str::to_owned).collect();
        if fields[c_cell].starts_with(cell_prefix) && fields[c_loads] == loads {
            let old: f64 = fields[c_col].parse().unwrap_or_else(|e| panic!("{column} = {:?}: {e}", fields[c_col]));
            let new = f(old);
            fields[c_col] = new.to_string();
            changed = Some((old, new));
        }
        w.write_record(&fields).expect("record");
    }
    w.flush().expect("flush");
    changed.unwrap_or_else(|| panic!("no line of {cell_prefix} / {loads} in the baseline"))
}

#[test]
fn the_baseline_passes_against_itself_with_its_choices_compared() {
    let o = regress(&baseline(), &tolerances());
    let out = text(&o.stdout);
    assert!(o.status.success(), "{out}\n{}", text(&o.stderr));
    assert_eq!(number_before(&out, " regressed"), 0, "{out}");
    assert_eq!(number_before(&out, " missing"), 0, "{out}");
    // Independent count of the compared choices: per (cell, load group) of the file, each
    // non-empty choice column once.
    let mut r = csv::Reader::from_path(baseline()).expect("baseline");
    let header = r.headers().expect("header").clone();
    let col = |name: &str| header.iter().position(|h| h == name).expect("column");
    let mut seen = std::collections::HashSet::new();
    let mut choices = 0;
    for rec in r.records() {
        let rec = rec.expect("record");
        if seen.insert((rec[col("cell")].to_string(), rec[col("loads")].to_string())) {
            choices +=
                ["chose_dirac", "terms_chosen", "chose_sparse"].iter().filter(|c| !rec[col(c)].is_empty()).count();
        }
    }
    assert!(choices > 50, "the baseline has choice columns ({choices})");
    // The same run without the `[choice]` tables compares exactly `choices` fewer values.
    let tmp = Scratch::in_suite(SUITE, "self");
    let old_format = tmp.write("old_tolerances.toml", &metrics_only(&tolerances()));
    let o2 = regress(&baseline(), &old_format);
    assert!(o2.status.success(), "{}", text(&o2.stdout));
    let all = number_before(&out, " compared");
    let metrics = number_before(&text(&o2.stdout), " compared");
    assert_eq!(all - metrics, choices, "{out}");
}

/// The tolerances file without its `[choice.*]` tables (the format before them).
fn metrics_only(path: &Path) -> String {
    let text = std::fs::read_to_string(path).expect("tolerances");
    let mut out = String::new();
    let mut skipping = false;
    for line in text.lines() {
        if line.starts_with('[') {
            skipping = line.starts_with("[choice.");
        }
        if !skipping {
            out.push_str(line);
            out.push('\n');
        }
    }
    assert!(!out.contains("[choice"), "{out}");
    out
}

#[test]
fn a_changed_choice_fails_the_gate() {
    let tmp = Scratch::in_suite(SUITE, "doctored");
    // `--model auto` choosing the Fourier series on one trial of the 18 of its cell.
    let auto = tmp.path("auto.csv");
    let (old, new) = doctor(&auto, "auto;ftest_alpha=1e-2;", "all", "chose_dirac", |x| x - 1.0 / 18.0);
    assert!(old > new, "{old} → {new}");
    // `--terms auto` choosing another order on one of 3 trials of a single load: up, so no
    // metric could call it better.
    let terms = tmp.path("terms.csv");
    doctor(&terms, "fourier;terms=auto;", "1", "terms_chosen", |x| x + 1.0 / 3.0);
    for (file, column, cell, loads) in
        [(&auto, "chose_dirac", "auto;ftest_alpha=1e-2;", "all"), (&terms, "terms_chosen", "fourier;terms=auto;", "1")]
    {
        let o = regress(file, &tolerances());
        let out = text(&o.stdout);
        assert!(!o.status.success(), "a changed {column} passed:\n{out}");
        assert!(text(&o.stderr).contains("accuracy regressed"), "{}", text(&o.stderr));
        assert_eq!(number_before(&out, " regressed"), 1, "only the doctored value: {out}");
        let line = out.lines().find(|l| l.starts_with("REGRESSED")).expect("a REGRESSED line");
        assert!(line.contains(column) && line.contains(cell), "{line}");
        assert!(line.split_whitespace().nth(3) == Some(loads), "load group {loads}: {line}");
        // Without the choice tables the same file passes: the metrics did not change.
        let old_format = tmp.write("old_tolerances.toml", &metrics_only(&tolerances()));
        let o = regress(file, &old_format);
        assert!(o.status.success(), "{}", text(&o.stdout));
    }
}

#[test]
fn a_misspelt_choice_is_refused() {
    let tmp = Scratch::in_suite(SUITE, "misspelt");
    let bad = tmp.write(
        "bad.toml",
        &format!("{}[choice.chose_fourier]\nabs = 0.0\n", std::fs::read_to_string(tolerances()).expect("tol")),
    );
    let o = regress(&baseline(), &bad);
    let err = text(&o.stderr);
    assert!(!o.status.success(), "accepted: {}", text(&o.stdout));
    assert!(err.contains("chose_fourier") && err.contains("chose_dirac, terms_chosen, chose_sparse"), "{err}");
    let negative = tmp.write("neg.toml", "[metric.rms_m]\nabs = 1e-7\n[choice.chose_dirac]\nabs = -1\n");
    let o = regress(&baseline(), &negative);
    assert!(!o.status.success() && text(&o.stderr).contains("finite and ≥ 0"), "{}", text(&o.stderr));
}
