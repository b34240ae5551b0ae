//! The F-test's false-alarm rate α as a sweep axis (issue 15), run as the binary:
//!
//! - `--alpha 0.01,0.05` makes one `ftest` Dirac cell and one `--model auto` cell per α, with
//!   the α in the cell id and in the `alpha` column of rows.csv and summary.csv;
//! - on the same data (scenario and seed) the larger α never selects fewer point forces, and on
//!   a marginal case (two loads 40 mm apart) it finds the second load that α = 1 % misses;
//! - naming the default α resumes a sweep that left `alpha` out (the same manifest);
//! - bad values are refused with a message, before anything is written.
//!
//! Monotonicity in α is not a theorem of the implementation
//! (`crates/rodload-estimate/src/dirac/sequential.rs`): each single decision is monotone (for
//! the same pair of fits, p < α, the Wald band α/100 and z_{α/2} all admit more as α grows), but
//! the fits compared depend on the path. A larger α screens fewer counts and fits more starts,
//! so its k-force fit can differ from the smaller α's; its look-ahead starts from a different
//! selected count (α = 1 % may skip from 1 to 3 forces where 5 % stops at 2 and then finds no
//! significant third); and the removal refits move the count tested against. So the test asserts
//! the property on this grid, where it holds, as a regression check (it also held on all 96
//! (scenario, seed) pairs of `scenarios/paper` and `scenarios/stress` at α = 1, 5 and 20 %, two
//! seeds, when the axis was added), not as a law.

use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

const SUITE: &str = "sweep_alpha";
const TAIL: &str = ";noise_m=scenario;points=scenario";
const PENALTY: &str = "tau=1e-4;rho=3e-2;prune=3e0";

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn text(b: &[u8]) -> String {
    String::from_utf8_lossy(b).into_owned()
}

fn run(args: &[OsString]) -> Output {
    let o = Command::new(env!("CARGO_BIN_EXE_rodload")).current_dir(root()).args(args).output().expect("run rodload");
    assert!(!text(&o.stderr).contains("panicked"), "rodload panicked:\n{}", text(&o.stderr));
    o
}

fn run_ok(args: &[OsString]) -> Output {
    let o = run(args);
    assert!(o.status.success(), "rodload {args:?} failed ({}):\n{}", o.status, text(&o.stderr));
    o
}

fn sweep_args(scenarios: &[&str], flags: &[&str], out: &Path) -> Vec<OsString> {
    let mut a: Vec<OsString> = vec!["sweep".into()];
    a.extend(scenarios.iter().map(|s| root().join("scenarios").join(s).into_os_string()));
    a.extend(flags.iter().map(OsString::from));
    a.push("--out".into());
    a.push(out.as_os_str().to_owned());
    a
}

/// A CSV file as records of (column → text).
fn records(path: &Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("open {}: {e}", path.display()));
    let header: Vec<String> = r.headers().expect("header").iter().map(str::to_owned).collect();
    r.records()
        .map(|rec| header.iter().cloned().zip(rec.expect("record").iter().map(str::to_owned)).collect())
        .collect()
}

#[test]
fn two_alphas_make_distinct_cells_and_the_larger_never_selects_fewer_forces() {
    let tmp = Scratch::in_suite(SUITE, "two");
    let out = tmp.path("out");
    let scenarios = ["paper/table1_test01.toml", "stress/stress22_double_close.toml"];
    let flags = ["--model", "all", "--terms", "5", "--dirac-rule", "ftest", "--alpha", "0.01,0.05", "--seeds", "2"];
    run_ok(&sweep_args(&scenarios, &[&flags[..], &["--jobs", "2"]].concat(), &out));
    let rows = records(&out.join("rows.csv"));
    assert_eq!(rows.len(), 2 * 5 * 2, "2 scenarios × 5 cells × 2 seeds");
    let mut cells: Vec<&str> = Vec::new();
    for r in &rows {
        assert_eq!(r["status"], "ok", "{r:?}");
        if !cells.contains(&r["cell"].as_str()) {
            cells.push(&r["cell"]);
        }
    }
    let want: Vec<String> = [
        format!("fourier;terms=5;{PENALTY}"),
        "dirac;ftest_alpha=1e-2".into(),
        "dirac;ftest_alpha=5e-2".into(),
        format!("auto;ftest_alpha=1e-2;{PENALTY}"),
        format!("auto;ftest_alpha=5e-2;{PENALTY}"),
    ]
    .iter()
    .map(|m| format!("{m}{TAIL}"))
    .collect();
    assert_eq!(cells, want);
    // The α of each row: its cell's, as text; none for the Fourier cell.
    for r in &rows {
        let want = ["1e-2", "5e-2"].iter().zip(["0.01", "0.05"]).find(|(id, _)| r["cell"].contains(&format!("={id}")));
        assert_eq!(r["alpha"], want.map_or("", |w| w.1), "{r:?}");
        assert_eq!(r["dirac_rule"], if want.is_some() { "ftest" } else { "" }, "{r:?}");
    }
    // The same data (scenario, seed) at both α: never fewer forces at 5 % than at 1 %, in the
    // Dirac cells and in the `auto` cells where both chose point forces.
    let forces = |kind: &str, alpha: &str, scenario: &str, seed: &str| -> Option<usize> {
        let r = rows
            .iter()
            .find(|r| {
                r["cell"].starts_with(&format!("{kind};ftest_alpha={alpha}"))
                    && r["scenario"] == scenario
                    && r["seed"] == seed
            })
            .unwrap_or_else(|| panic!("no row {kind} {alpha} {scenario} {seed}"));
        (r["model_chosen"] == "dirac").then(|| r["terms_chosen"].parse().expect("a count"))
    };
    let mut differ = 0;
    for kind in ["dirac", "auto"] {
        for scenario in ["table1_test01", "stress22_double_close"] {
            for seed in ["1", "2"] {
                let (low, high) = (forces(kind, "1e-2", scenario, seed), forces(kind, "5e-2", scenario, seed));
                if let (Some(low), Some(high)) = (low, high) {
                    assert!(high >= low, "{kind} {scenario} seed {seed}: {high} forces at α = 5 % < {low} at 1 %");
                    differ += usize::from(high != low);
                }
            }
        }
    }
    // The single load: one force at both α (no spurious force at 5 % here). The close pair at
    // seed 1 is marginal: α = 1 % keeps one force, α = 5 % the true two.
    for alpha in ["1e-2", "5e-2"] {
        for seed in ["1", "2"] {
            assert_eq!(forces("dirac", alpha, "table1_test01", seed), Some(1), "α {alpha} seed {seed}");
        }
    }
    assert_eq!(
        (forces("dirac", "1e-2", "stress22_double_close", "1"), forces("dirac", "5e-2", "stress22_double_close", "1")),
        (Some(1), Some(2)),
        "the α axis reaches the estimator: the marginal second load is kept at 5 % only"
    );
    assert!(differ >= 1);
    // The summary carries each cell's α.
    let summary = records(&out.join("summary.csv"));
    for (prefix, alpha) in [("dirac;ftest_alpha=5e-2", "0.05"), ("auto;ftest_alpha=1e-2", "0.01"), ("fourier", "")] {
        let lines: Vec<_> = summary.iter().filter(|s| s["cell"].starts_with(prefix)).collect();
        assert!(!lines.is_empty() && lines.iter().all(|s| s["alpha"] == alpha), "{prefix}");
    }
    // `model_correct` (point loads only here): the `auto` rows' choice of point forces is right.
    for r in &rows {
        let want = if r["model"] == "auto" { if r["model_chosen"] == "dirac" { "1.0" } else { "0.0" } } else { "" };
        assert_eq!(r["model_correct"], want, "{r:?}");
    }
}

#[test]
fn naming_the_default_alpha_resumes_a_sweep_without_it() {
    let tmp = Scratch::in_suite(SUITE, "resume");
    let out = tmp.path("out");
    let sc = ["paper/table1_test01.toml"];
    run_ok(&sweep_args(&sc, &["--model", "dirac", "--dirac-rule", "ftest"], &out));
    let manifest = std::fs::read_to_string(out.join("sweep.json")).expect("manifest");
    assert!(!manifest.contains("\"alpha\":"), "the default α is not written: {manifest}");
    let o = run_ok(&sweep_args(&sc, &["--model", "dirac", "--dirac-rule", "ftest", "--alpha", "0.01"], &out));
    assert!(text(&o.stderr).contains("1 resumed"), "{}", text(&o.stderr));
    assert_eq!(std::fs::read_to_string(out.join("sweep.json")).expect("manifest"), manifest);
    // Another α is another sweep: refused in the same directory.
    let o = run(&sweep_args(&sc, &["--model", "dirac", "--dirac-rule", "ftest", "--alpha", "0.05"], &out));
    assert!(!o.status.success() && text(&o.stderr).contains("other arguments"), "{}", text(&o.stderr));
}

#[test]
fn bad_alphas_are_refused() {
    let tmp = Scratch::in_suite(SUITE, "bad");
    let sc = ["paper/table1_test01.toml"];
    let ftest = ["--model", "dirac", "--dirac-rule", "ftest"];
    let cases: [(&[&str], &str); 7] = [
        (&["--alpha", "0"], "(0, 0.5]"),
        (&["--alpha", "0.6"], "(0, 0.5]"),
        (&["--alpha", "-0.01"], "(0, 0.5]"),
        (&["--alpha", "NaN"], "NaN"),
        (&["--alpha", "0.01,inf"], "inf"),
        (&["--alpha", "one"], "`one` is not a number"),
        (&["--alpha", ""], "empty"),
    ];
    for (i, (flags, needle)) in cases.iter().enumerate() {
        let out = tmp.path(&format!("bad{i}"));
        let o = run(&sweep_args(&sc, &[&ftest[..], flags].concat(), &out));
        let err = text(&o.stderr);
        assert!(!o.status.success(), "{flags:?} was accepted");
        assert!(err.contains(needle), "{flags:?}: {err}");
        assert!(!out.exists(), "{flags:?} created --out");
    }
    // An α no cell would use (no F-test cell) is refused, as an unused tolerance is.
    let out = tmp.path("unused");
    let o = run(&sweep_args(&sc, &["--model", "both", "--alpha", "0.05"], &out));
    assert!(!o.status.success() && text(&o.stderr).contains("no cell runs the F-test"), "{}", text(&o.stderr));
    // The same in a `[sweep]` file.
    for (i, (line, needle)) in
        [("alpha = [0.7]", "(0, 0.5]"), ("alpha = [\"high\"]", "invalid sweep file")].iter().enumerate()
    {
        let cfg = tmp.write(&format!("bad{i}.toml"), &format!("[sweep]\nmodel = \"auto\"\n{line}\n"));
        let mut args = sweep_args(&sc, &[], &tmp.path(&format!("badfile{i}")));
        args.extend(["--config".into(), cfg.into_os_string()]);
        let o = run(&args);
        assert!(!o.status.success() && text(&o.stderr).contains(needle), "{line}: {}", text(&o.stderr));
    }
    // `estimate --alpha` is checked by the same rule, on a real observation.
    let sim = tmp.path("sim");
    let scenario = root().join("scenarios/paper/table1_test01.toml");
    run_ok(&["simulate".into(), scenario.clone().into(), "--out".into(), sim.clone().into(), "--no-plot".into()]);
    let estimate = |alpha: &str| {
        run(&[
            "estimate".into(),
            "--rod".into(),
            scenario.clone().into(),
            "--points".into(),
            sim.join("points.csv").into(),
            "--model".into(),
            "dirac".into(),
            "--alpha".into(),
            alpha.into(),
            "--out".into(),
            tmp.path(&format!("est{alpha}")).into(),
        ])
    };
    for alpha in ["0.9", "0", "NaN"] {
        let o = estimate(alpha);
        assert!(!o.status.success(), "estimate --alpha {alpha} was accepted");
        assert!(text(&o.stderr).contains("(0, 0.5]"), "{alpha}: {}", text(&o.stderr));
    }
}
