//! Integration tests of the sweep's statistical-rule axes (issue 15's rules in the grid) and of
//! its typed row columns (issue 18 item 3), run as the binary:
//!
//! - `--model all --terms 5,auto --dirac-rule tolerance,ftest` expands into the cells it names,
//!   and its rows and summary carry the rule and choice columns with their CSV text;
//! - the F-test cells (and `--model auto`) choose the true count on a paper single and double
//!   load;
//! - a sweep directory written before these columns (`tests/fixtures/sweep_before_rules`, by
//!   the version before them) resumes: its manifest is unchanged, its rows are kept and their
//!   new columns filled, the missing item is run, and `regress` reads its summary;
//! - bad values of the new keys and flags are refused with a message.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

const SUITE: &str = "sweep_rules";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn scenario(name: &str) -> PathBuf {
    root().join("scenarios").join("paper").join(name)
}

fn rodload() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rodload"));
    c.current_dir(root());
    c
}

fn run(args: &[OsString]) -> Output {
    rodload().args(args).output().expect("run rodload")
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn run_ok(args: &[OsString]) -> Output {
    let o = run(args);
    let shown = args.iter().map(|a| a.to_string_lossy().into_owned()).collect::<Vec<_>>().join(" ");
    assert!(o.status.success(), "rodload {shown} failed ({}):\n{}", o.status, text(&o.stderr));
    assert!(!text(&o.stderr).contains("panicked"), "rodload {shown} panicked:\n{}", text(&o.stderr));
    o
}

fn sweep_args(scenarios: &[PathBuf], flags: &[&str], out: &Path) -> Vec<OsString> {
    let mut a: Vec<OsString> = vec!["sweep".into()];
    a.extend(scenarios.iter().map(|p| p.as_os_str().to_owned()));
    a.extend(flags.iter().map(OsString::from));
    a.push("--out".into());
    a.push(out.as_os_str().to_owned());
    a
}

/// The number just before `marker` on stderr (e.g. "12 resumed from").
fn number_before(text: &str, marker: &str) -> usize {
    let at = text.find(marker).unwrap_or_else(|| panic!("stderr does not contain {marker:?}:\n{text}"));
    let word = text[..at].split_whitespace().last().unwrap_or_default();
    word.parse().unwrap_or_else(|e| panic!("{word:?} before {marker:?} is not a count ({e}):\n{text}"))
}

/// A CSV file as (header, records of text fields).
struct Table {
    header: Vec<String>,
    records: Vec<Vec<String>>,
}

impl Table {
    fn read(path: &Path) -> Self {
        let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("open {}: {e}", path.display()));
        let header = r.headers().expect("header").iter().map(str::to_owned).collect();
        let records =
            r.records().map(|rec| rec.expect("a record").iter().map(str::to_owned).collect::<Vec<_>>()).collect();
        Table { header, records }
    }

    fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("no column {name} in {:?}", self.header))
    }

    fn get<'a>(&self, rec: &'a [String], name: &str) -> &'a str {
        &rec[self.col(name)]
    }

    /// The records whose `cell` starts with `prefix`.
    fn cells_starting(&self, prefix: &str) -> Vec<&Vec<String>> {
        self.records.iter().filter(|r| self.get(r, "cell").starts_with(prefix)).collect()
    }
}

const TAIL: &str = ";noise_m=scenario;points=scenario";
const PENALTY: &str = "tau=1e-4;rho=3e-2;prune=3e0";

#[test]
fn the_rule_axes_expand_and_the_ftest_finds_the_true_count() {
    let tmp = Scratch::in_suite(SUITE, "axes");
    let out = tmp.path("out");
    let scenarios = [scenario("table1_test01.toml"), scenario("table2_test2.toml")];
    let flags =
        ["--model", "all", "--terms", "5,auto", "--dirac-rule", "tolerance,ftest", "--seeds", "2", "--jobs", "2"];
    run_ok(&sweep_args(&scenarios, &flags, &out));
    let rows = Table::read(&out.join("rows.csv"));
    // The cells, in grid order, and every (scenario, cell, seed) once.
    let mut cells: Vec<String> = Vec::new();
    for r in &rows.records {
        let c = rows.get(r, "cell").to_string();
        if !cells.contains(&c) {
            cells.push(c);
        }
    }
    let want: Vec<String> = [
        format!("fourier;terms=5;{PENALTY}"),
        format!("fourier;terms=auto;{PENALTY}"),
        "dirac;tol_factor=1.3e0".into(),
        "dirac;ftest_alpha=1e-2".into(),
        format!("auto;ftest_alpha=1e-2;{PENALTY}"),
    ]
    .iter()
    .map(|m| format!("{m}{TAIL}"))
    .collect();
    assert_eq!(cells, want);
    assert_eq!(rows.records.len(), 2 * 5 * 2);
    // The new columns sit before the timing column, which stays last.
    assert_eq!(rows.header.last().map(String::as_str), Some("elapsed_s"));
    for r in &rows.records {
        assert_eq!(rows.get(r, "status"), "ok", "{r:?}");
    }
    // Each cell kind's setting and choice columns, as text.
    let cols = ["model", "terms", "dirac_rule", "alpha", "terms_auto", "model_chosen", "variant_chosen"];
    let settings = |prefix: &str| -> Vec<Vec<String>> {
        let mut v: Vec<Vec<String>> = rows
            .cells_starting(prefix)
            .iter()
            .map(|r| cols.iter().map(|c| rows.get(r, c).to_string()).collect())
            .collect();
        v.dedup();
        v
    };
    let s = |v: &[&str]| vec![v.iter().map(|x| x.to_string()).collect::<Vec<_>>()];
    assert_eq!(settings("fourier;terms=5;"), s(&["fourier", "5", "", "", "", "fourier", "sparse"]));
    // On point loads `--terms auto` keeps the sparse series (at the default order 21).
    assert_eq!(settings("fourier;terms=auto;"), s(&["fourier", "", "", "", "true", "fourier", "sparse"]));
    assert_eq!(settings("dirac;tol_factor"), s(&["dirac", "", "tolerance", "", "", "dirac", ""]));
    assert_eq!(settings("dirac;ftest"), s(&["dirac", "", "ftest", "0.01", "", "dirac", ""]));
    // `--model auto` picks the point forces on the paper's point loads.
    assert_eq!(settings("auto;"), s(&["auto", "", "ftest", "0.01", "true", "dirac", ""]));
    for r in rows.cells_starting("fourier;terms=auto;") {
        assert_eq!(rows.get(r, "terms_chosen"), "21", "{r:?}");
    }
    // The F-test (alone, and inside `--model auto`) finds one force on the single load and two
    // on the double load, at every seed.
    for prefix in ["dirac;ftest", "auto;"] {
        for r in rows.cells_starting(prefix) {
            let (scen, truth) = (rows.get(r, "scenario"), rows.get(r, "loads_true"));
            assert_eq!(truth, if scen == "table1_test01" { "1" } else { "2" }, "{r:?}");
            assert_eq!(rows.get(r, "loads_est"), truth, "{prefix} on {scen}: {r:?}");
            assert_eq!(rows.get(r, "terms_chosen"), truth, "{r:?}");
            assert_eq!(rows.get(r, "count_correct"), "1.0", "{r:?}");
        }
    }

    // The summary: the load groups and metric names as before, the new columns per group.
    let sum = Table::read(&out.join("summary.csv"));
    let old_cols = "cell,model,terms,fourier_tau,fourier_rho,fourier_prune_z,tol_factor,tol_m,noise_m,points,engine,\
                    friction,segments,loads,metric,count,mean,sd,median,p05,p95";
    assert!(sum.header.join(",").starts_with(old_cols), "summary.csv keeps its columns in order: {:?}", sum.header);
    let mut groups: Vec<&str> = sum.records.iter().map(|r| sum.get(r, "loads")).collect();
    groups.sort_unstable();
    groups.dedup();
    assert_eq!(groups, ["1", "2", "all"]);
    assert!(sum.records.iter().any(|r| sum.get(r, "metric") == "condition_number_regularized"));
    assert!(sum.records.iter().any(|r| sum.get(r, "metric") == "adequacy_p_value"));
    let line = |cell_prefix: &str, loads: &str| {
        sum.records
            .iter()
            .find(|r| {
                sum.get(r, "cell").starts_with(cell_prefix)
                    && sum.get(r, "loads") == loads
                    && sum.get(r, "metric") == "count_correct"
            })
            .unwrap_or_else(|| panic!("no count_correct line of {cell_prefix} / {loads}"))
    };
    let ft = line("dirac;ftest", "2");
    assert_eq!((sum.get(ft, "mean"), sum.get(ft, "count")), ("1.0", "2"));
    assert_eq!((sum.get(ft, "dirac_rule"), sum.get(ft, "alpha")), ("ftest", "0.01"));
    assert_eq!((sum.get(ft, "chose_dirac"), sum.get(ft, "terms_chosen")), ("1.0", "2.0"));
    let auto = line("auto;", "all");
    assert_eq!(
        (sum.get(auto, "model"), sum.get(auto, "terms_auto"), sum.get(auto, "chose_dirac")),
        ("auto", "true", "1.0")
    );
    let fa = line("fourier;terms=auto;", "all");
    assert_eq!(
        (sum.get(fa, "chose_dirac"), sum.get(fa, "chose_sparse"), sum.get(fa, "terms_chosen")),
        ("0.0", "1.0", "21.0")
    );
    assert_eq!(sum.get(fa, "terms"), "", "an auto order has no fixed `terms`");
}

/// Copy the fixture sweep directory (written before the rule columns) into `dst`.
fn copy_fixture(dst: &Path) {
    std::fs::create_dir_all(dst).expect("create the copy");
    for f in ["sweep.json", "rows.csv", "summary.csv"] {
        std::fs::copy(root().join("tests/fixtures/sweep_before_rules").join(f), dst.join(f)).expect("copy fixture");
    }
}

#[test]
fn a_sweep_from_before_the_rule_columns_resumes() {
    let tmp = Scratch::in_suite(SUITE, "old_resume");
    let dir = tmp.path("old");
    copy_fixture(&dir);
    let fixture = root().join("tests/fixtures/sweep_before_rules");
    let manifest = std::fs::read(fixture.join("sweep.json")).expect("fixture manifest");
    // The fixture's arguments (the scenario path relative to the repository, as given then).
    let flags = ["--model", "both", "--terms", "5", "--seeds", "2", "--jobs", "1"];
    let args = sweep_args(&[PathBuf::from("scenarios/paper/table1_test05.toml")], &flags, &dir);
    // Its last row lost, as an interruption would leave it.
    let old = std::fs::read_to_string(dir.join("rows.csv")).expect("rows.csv");
    let lines: Vec<&str> = old.split_inclusive('\n').collect();
    assert_eq!(lines.len(), 1 + 4, "fixture: header + 4 rows");
    assert!(!lines[0].contains("model_chosen"), "the fixture predates the choice columns");
    std::fs::write(dir.join("rows.csv"), lines[..4].concat()).expect("cut rows.csv");

    let o = run_ok(&args);
    let err = text(&o.stderr);
    assert_eq!(number_before(&err, " resumed from"), 3, "{err}");
    assert_eq!(number_before(&err, " run now"), 1, "{err}");
    assert_eq!(
        std::fs::read(dir.join("sweep.json")).expect("manifest"),
        manifest,
        "sweep.json of a default sweep unchanged"
    );

    // The old rows are kept field by field; their new columns are filled from their cells.
    let before = Table::read(&fixture.join("rows.csv"));
    let after = Table::read(&dir.join("rows.csv"));
    assert_eq!(after.records.len(), 4);
    for (i, b) in before.records.iter().take(3).enumerate() {
        let a = &after.records[i];
        for (h, v) in before.header.iter().zip(b) {
            assert_eq!(after.get(a, h), v, "row {i}, column {h}: the resumed value changed");
        }
    }
    for a in &after.records {
        let fourier = after.get(a, "model") == "fourier";
        let want = if fourier {
            ["", "fourier", after.get(a, "terms"), "sparse"]
        } else {
            ["tolerance", "dirac", after.get(a, "loads_est"), ""]
        };
        let got = ["dirac_rule", "model_chosen", "terms_chosen", "variant_chosen"].map(|c| after.get(a, c));
        assert_eq!(got, want, "{a:?}");
    }
    // The old summary still serves as a baseline of the gate.
    let old_summary = fixture.join("summary.csv");
    let mut regress: Vec<OsString> = vec!["regress".into(), "--baseline".into(), old_summary.clone().into()];
    regress.extend(["--current".into(), old_summary.into()]);
    let o = run_ok(&regress);
    assert!(text(&o.stdout).contains("0 regressed"), "{}", text(&o.stdout));
}

#[test]
fn bad_rule_values_are_refused() {
    let tmp = Scratch::in_suite(SUITE, "bad");
    let sc = [scenario("table1_test01.toml")];
    let cases: [(&[&str], &str); 4] = [
        (&["--dirac-rule", "ftst"], "ftst"),
        (&["--terms", "5,automatic"], "automatic"),
        (&["--model", "dirac", "--dirac-rule", "ftest", "--tol-factor", "2"], "lacks \"tolerance\""),
        (&["--model", "everything"], "everything"),
    ];
    for (i, (flags, needle)) in cases.iter().enumerate() {
        let out = tmp.path(&format!("bad{i}"));
        let o = run(&sweep_args(&sc, flags, &out));
        let err = text(&o.stderr);
        assert!(!o.status.success(), "{flags:?} was accepted");
        assert!(err.contains(needle) && !err.contains("panicked"), "{flags:?}: {err}");
        assert!(!out.exists(), "{flags:?} created --out");
    }
    let files: [(&str, &str); 3] =
        [("dirac_rule = [\"sometimes\"]", "sometimes"), ("terms = [5, \"many\"]", "many"), ("terms = [5, -3]", "-3")];
    for (i, (line, needle)) in files.iter().enumerate() {
        let cfg = tmp.write(&format!("bad{i}.toml"), &format!("[sweep]\n{line}\n"));
        let mut args = sweep_args(&sc, &[], &tmp.path(&format!("badfile{i}")));
        args.extend(["--config".into(), cfg.into_os_string()]);
        let o = run(&args);
        let err = text(&o.stderr);
        assert!(!o.status.success(), "{line} was accepted");
        assert!(
            err.contains("invalid sweep file") && err.contains(needle) && !err.contains("panicked"),
            "{line}: {err}"
        );
    }
}
