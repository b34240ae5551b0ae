//! Integration tests of `rodload sweep`, `merge`, `plot` and `regress`, run as the binary.
//!
//! - a sweep killed (SIGKILL) mid-way and rerun gives the rows of an uninterrupted sweep, apart
//!   from the timing column `elapsed_s`; so does a `rows.csv` cut in the middle of a line;
//! - two fresh sweeps with the same arguments agree (rows apart from `elapsed_s`, summary and
//!   `choose_n.csv` byte for byte);
//! - `--shard 1/2` and `--shard 2/2` partition the grid and `merge` of the two gives the unsharded
//!   rows and summary; a rerun into a directory with other arguments is refused and leaves it
//!   untouched;
//! - `regress` passes on equal and improved summaries, fails on a worse or missing cell, honours a
//!   tolerances file and rejects a malformed one;
//! - `plot` redraws the order plots from a summary;
//! - bad arguments exit non-zero with a message, without a panic and without creating `--out`.

use std::collections::HashSet;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

const SUITE: &str = "sweep";

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join("paper").join(name)
}

/// The two scenarios most tests sweep over: one peg contact, and two.
fn two_scenarios() -> Vec<PathBuf> {
    vec![scenario("table1_test05.toml"), scenario("table2_test2.toml")]
}

fn rodload() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rodload"))
}

/// `sweep SCENARIOS... FLAGS... --out OUT`.
fn sweep_args(scenarios: &[PathBuf], flags: &[&str], out: &Path) -> Vec<OsString> {
    let mut a: Vec<OsString> = vec!["sweep".into()];
    a.extend(scenarios.iter().map(|p| p.as_os_str().to_owned()));
    a.extend(flags.iter().map(OsString::from));
    a.push("--out".into());
    a.push(out.as_os_str().to_owned());
    a
}

fn run(args: &[OsString]) -> Output {
    rodload().args(args).output().expect("run rodload")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn describe(args: &[OsString]) -> String {
    args.iter().map(|a| a.to_string_lossy().into_owned()).collect::<Vec<_>>().join(" ")
}

fn run_ok(args: &[OsString]) -> Output {
    let o = run(args);
    assert!(
        o.status.success(),
        "rodload {} failed ({}):\nstdout:\n{}\nstderr:\n{}",
        describe(args),
        o.status,
        stdout(&o),
        stderr(&o)
    );
    assert_no_panic(&o, args);
    o
}

fn assert_no_panic(o: &Output, args: &[OsString]) {
    let err = stderr(o);
    assert!(!err.contains("panicked"), "rodload {} panicked:\n{err}", describe(args));
}

/// A failed run: non-zero exit, no panic, every needle on stderr. Returns stderr.
fn run_err(args: &[OsString], needles: &[&str]) -> String {
    let o = run(args);
    let err = stderr(&o);
    assert!(!o.status.success(), "rodload {} should have failed, but succeeded:\n{err}", describe(args));
    assert!(o.status.code().is_some(), "rodload {} was killed by a signal ({})", describe(args), o.status);
    assert_no_panic(&o, args);
    assert!(err.contains("error"), "rodload {}: no error message on stderr:\n{err}", describe(args));
    for n in needles {
        assert!(err.contains(n), "rodload {}: stderr does not mention {n:?}:\n{err}", describe(args));
    }
    err
}

fn read_bytes(p: &Path) -> Vec<u8> {
    std::fs::read(p).unwrap_or_else(|e| panic!("read {}: {e}", p.display()))
}

/// `rows.csv` as text fields: the header and the records, each without the (last) `elapsed_s`
/// column, which is checked to hold a non-negative number.
struct Rows {
    header: Vec<String>,
    records: Vec<Vec<String>>,
}

impl Rows {
    fn read(path: &Path) -> Self {
        let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("open {}: {e}", path.display()));
        let mut header: Vec<String> = r.headers().expect("rows.csv header").iter().map(str::to_owned).collect();
        assert_eq!(header.last().map(String::as_str), Some("elapsed_s"), "elapsed_s is the last column");
        header.pop();
        let mut records = Vec::new();
        for (i, rec) in r.records().enumerate() {
            let rec = rec.unwrap_or_else(|e| panic!("{} row {i}: {e}", path.display()));
            assert_eq!(rec.len(), header.len() + 1, "{} row {i} has {} fields", path.display(), rec.len());
            let mut fields: Vec<String> = rec.iter().map(str::to_owned).collect();
            let elapsed = fields.pop().expect("a last field");
            if !elapsed.is_empty() {
                let t: f64 = elapsed.parse().unwrap_or_else(|e| panic!("row {i}: elapsed_s {elapsed:?}: {e}"));
                assert!(t.is_finite() && t >= 0.0, "row {i}: elapsed_s = {t}");
            }
            records.push(fields);
        }
        Rows { header, records }
    }

    fn col(&self, name: &str) -> usize {
        self.header.iter().position(|h| h == name).unwrap_or_else(|| panic!("rows.csv has no column {name}"))
    }

    /// (scenario, cell, seed) of every row, in file order.
    fn keys(&self) -> Vec<(String, String, String)> {
        let (s, c, k) = (self.col("scenario"), self.col("cell"), self.col("seed"));
        self.records.iter().map(|r| (r[s].clone(), r[c].clone(), r[k].clone())).collect()
    }

    /// The keys, checked to be distinct.
    fn unique_keys(&self, what: &str) -> HashSet<(String, String, String)> {
        let keys = self.keys();
        let set: HashSet<_> = keys.iter().cloned().collect();
        assert_eq!(set.len(), keys.len(), "{what}: rows.csv has duplicate (scenario, cell, seed) keys");
        set
    }
}

/// Assert two rows.csv files agree in every field but `elapsed_s`, naming the first difference.
fn assert_same_rows(actual: &Path, expected: &Path, what: &str) {
    let (a, e) = (Rows::read(actual), Rows::read(expected));
    assert_eq!(a.header, e.header, "{what}: headers differ");
    for (i, (ra, re)) in a.records.iter().zip(&e.records).enumerate() {
        if ra != re {
            let diff: Vec<String> = a
                .header
                .iter()
                .zip(ra.iter().zip(re))
                .filter(|(_, (x, y))| x != y)
                .map(|(h, (x, y))| format!("{h}: {x:?} vs {y:?}"))
                .collect();
            panic!("{what}: row {i} differs ({} vs {}): {}", actual.display(), expected.display(), diff.join("; "));
        }
    }
    assert_eq!(a.records.len(), e.records.len(), "{what}: row counts differ");
}

fn assert_same_bytes(actual: &Path, expected: &Path, what: &str) {
    let (a, e) = (read_bytes(actual), read_bytes(expected));
    if a != e {
        let (ta, te) = (String::from_utf8_lossy(&a), String::from_utf8_lossy(&e));
        let line = ta.lines().zip(te.lines()).position(|(x, y)| x != y);
        let shown = line.map_or_else(
            || format!("lengths {} vs {} bytes", a.len(), e.len()),
            |n| {
                format!(
                    "line {}:\n  {}\n  {}",
                    n + 1,
                    ta.lines().nth(n).unwrap_or_default(),
                    te.lines().nth(n).unwrap_or_default()
                )
            },
        );
        panic!("{what}: {} and {} differ at {shown}", actual.display(), expected.display());
    }
}

/// Complete data lines (ending in a newline) of a rows.csv being written; 0 if absent.
fn complete_rows(path: &Path) -> usize {
    std::fs::read(path).map(|b| b.iter().filter(|&&c| c == b'\n').count().saturating_sub(1)).unwrap_or(0)
}

/// The number just before `marker` on stderr (e.g. "12 resumed from").
fn number_before(text: &str, marker: &str) -> usize {
    let at = text.find(marker).unwrap_or_else(|| panic!("stderr does not contain {marker:?}:\n{text}"));
    let word = text[..at].split_whitespace().last().unwrap_or_default();
    word.parse().unwrap_or_else(|e| panic!("{word:?} before {marker:?} is not a count ({e}):\n{text}"))
}

/// Every (scenario, cell, seed) of a grid, from the scenarios' names and the cell ids.
fn grid_keys(scenarios: &[&str], cells: &[String], seeds: u64) -> HashSet<(String, String, String)> {
    let mut out = HashSet::new();
    for s in scenarios {
        for c in cells {
            for k in 1..=seeds {
                out.insert((s.to_string(), c.clone(), k.to_string()));
            }
        }
    }
    out
}

fn fourier_cell(n: usize) -> String {
    format!("fourier;terms={n};tau=1e-4;rho=3e-2;prune=3e0;noise_m=scenario;points=scenario")
}

const FOURIER_GRID: [&str; 8] = ["--model", "fourier", "--terms", "2..7", "--seeds", "3", "--jobs", "1"];
const FOURIER_GRID_ITEMS: usize = 2 * 6 * 3;

#[test]
fn resume_after_kill_gives_the_uninterrupted_rows() {
    let tmp = Scratch::in_suite(SUITE, "resume_kill");
    let scenarios = two_scenarios();
    let (a, b) = (tmp.path("a"), tmp.path("b"));
    let total = FOURIER_GRID_ITEMS;

    let oa = run_ok(&sweep_args(&scenarios, &FOURIER_GRID, &a));
    assert_eq!(number_before(&stderr(&oa), " resumed from"), 0, "a fresh sweep resumes nothing");

    // B: the same sweep, killed once about a third of its rows are written.
    let args_b = sweep_args(&scenarios, &FOURIER_GRID, &b);
    let rows_b = b.join("rows.csv");
    let mut child =
        rodload().args(&args_b).stdout(Stdio::null()).stderr(Stdio::null()).spawn().expect("spawn rodload sweep");
    let deadline = Instant::now() + Duration::from_secs(120);
    let at_kill = loop {
        let n = complete_rows(&rows_b);
        if n >= total / 3 {
            break n;
        }
        if let Some(status) = child.try_wait().expect("try_wait") {
            panic!("the sweep ended ({status}) with {n} of {total} rows before it could be killed: enlarge the grid");
        }
        if Instant::now() > deadline {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the sweep wrote only {n} of {total} rows in 120 s");
        }
        std::thread::sleep(Duration::from_millis(2));
    };
    assert!(
        child.try_wait().expect("try_wait").is_none(),
        "the sweep finished before it could be killed ({at_kill} rows seen): enlarge the grid"
    );
    child.kill().expect("kill the sweep");
    let status = child.wait().expect("wait for the killed sweep");
    assert!(!status.success(), "the killed sweep reports success");
    #[cfg(unix)]
    {
        use std::os::unix::process::ExitStatusExt;
        assert_eq!(status.signal(), Some(9), "the sweep was not ended by SIGKILL: {status}");
    }
    let after_kill = complete_rows(&rows_b);
    assert!(
        after_kill >= at_kill && after_kill < total,
        "killed mid-way: {after_kill} complete rows of {total} (at least {at_kill} seen before the kill)"
    );

    // Resume B.
    let ob = run_ok(&args_b);
    let err = stderr(&ob);
    assert_eq!(number_before(&err, " resumed from"), after_kill, "resumed rows = complete rows at the kill:\n{err}");
    assert_eq!(number_before(&err, " run now"), total - after_kill, "the rest is run:\n{err}");
    assert_eq!(number_before(&err, " trials in this shard"), total, "{err}");

    let rb = Rows::read(&rows_b);
    let keys = rb.unique_keys("resumed sweep");
    assert_eq!(rb.records.len(), total, "resumed sweep: one row per item");
    let cells: Vec<String> = (2..=7).map(fourier_cell).collect();
    assert_eq!(keys, grid_keys(&["table1_test05", "table2_test2"], &cells, 3), "resumed sweep covers the grid");
    assert_same_rows(&rows_b, &a.join("rows.csv"), "killed + resumed vs uninterrupted");
    assert_same_bytes(&b.join("summary.csv"), &a.join("summary.csv"), "summary.csv, killed + resumed vs uninterrupted");

    // A third run finds everything done and changes nothing.
    let before = read_bytes(&rows_b);
    let oc = run_ok(&args_b);
    assert_eq!(number_before(&stderr(&oc), " resumed from"), total, "{}", stderr(&oc));
    assert_eq!(number_before(&stderr(&oc), " run now"), 0, "{}", stderr(&oc));
    assert_eq!(read_bytes(&rows_b), before, "a rerun of a finished sweep rewrote rows.csv differently");
}

#[test]
fn resume_drops_a_partial_last_line() {
    let tmp = Scratch::in_suite(SUITE, "resume_partial");
    let scenarios = vec![scenario("table1_test05.toml")];
    let flags = ["--model", "fourier", "--terms", "2..4", "--seeds", "2", "--jobs", "2"];
    let (full, cut) = (tmp.path("full"), tmp.path("cut"));
    run_ok(&sweep_args(&scenarios, &flags, &full));
    let args = sweep_args(&scenarios, &flags, &cut);
    run_ok(&args);
    // Keep the header, three complete rows and half of the fourth, as a kill mid-write leaves it.
    let text = String::from_utf8(read_bytes(&cut.join("rows.csv"))).expect("rows.csv is UTF-8");
    let lines: Vec<&str> = text.split_inclusive('\n').collect();
    assert_eq!(lines.len(), 1 + 6, "header + 6 rows");
    let mut chopped: String = lines[..4].concat();
    chopped.push_str(&lines[4][..lines[4].len() / 2]);
    std::fs::write(cut.join("rows.csv"), chopped).expect("write the cut rows.csv");
    let o = run_ok(&args);
    assert_eq!(number_before(&stderr(&o), " resumed from"), 3, "{}", stderr(&o));
    assert_eq!(number_before(&stderr(&o), " run now"), 3, "{}", stderr(&o));
    let rows = Rows::read(&cut.join("rows.csv"));
    rows.unique_keys("resumed after a partial line");
    assert_same_rows(&cut.join("rows.csv"), &full.join("rows.csv"), "resumed after a partial line vs uninterrupted");
    assert_same_bytes(&cut.join("summary.csv"), &full.join("summary.csv"), "summary.csv after a partial line");
}

/// Both models, two Fourier orders and two tolerance factors (two scenarios: 4 cells each).
fn both_grid(seeds: &str) -> Vec<&str> {
    vec!["--model", "both", "--terms", "3,6", "--tol-factor", "1.3,2", "--seeds", seeds, "--jobs", "2"]
}

#[test]
fn same_arguments_give_the_same_rows_and_summary() {
    let tmp = Scratch::in_suite(SUITE, "determinism");
    let scenarios = two_scenarios();
    let flags = both_grid("2");
    let (one, two) = (tmp.path("one"), tmp.path("two"));
    run_ok(&sweep_args(&scenarios, &flags, &one));
    run_ok(&sweep_args(&scenarios, &flags, &two));
    let rows = Rows::read(&one.join("rows.csv"));
    assert_eq!(rows.records.len(), 2 * 4 * 2, "2 scenarios x (2 orders + 2 tolerances) x 2 seeds");
    let model = rows.col("model");
    let models: HashSet<&str> = rows.records.iter().map(|r| r[model].as_str()).collect();
    assert_eq!(models, HashSet::from(["fourier", "dirac"]), "--model both runs both");
    let cells: Vec<String> = [fourier_cell(3), fourier_cell(6)]
        .into_iter()
        .chain(["1.3e0", "2e0"].map(|f| format!("dirac;tol_factor={f};noise_m=scenario;points=scenario")))
        .collect();
    assert_eq!(rows.unique_keys("first run"), grid_keys(&["table1_test05", "table2_test2"], &cells, 2));
    // Grid order: scenario, then cell, then seed.
    let expected_order: Vec<(String, String, String)> = ["table1_test05", "table2_test2"]
        .iter()
        .flat_map(|s| cells.iter().flat_map(move |c| (1..=2).map(move |k| (s.to_string(), c.clone(), k.to_string()))))
        .collect();
    assert_eq!(rows.keys(), expected_order, "rows.csv is in grid order");
    assert_same_rows(&two.join("rows.csv"), &one.join("rows.csv"), "two fresh runs");
    assert_same_bytes(&two.join("summary.csv"), &one.join("summary.csv"), "summary.csv of two fresh runs");
    assert_same_bytes(&two.join("choose_n.csv"), &one.join("choose_n.csv"), "choose_n.csv of two fresh runs");
}

#[test]
fn shards_merge_into_the_unsharded_sweep() {
    let tmp = Scratch::in_suite(SUITE, "shards");
    let scenarios = two_scenarios();
    let flags = both_grid("3");
    let (whole, s1, s2, merged) = (tmp.path("whole"), tmp.path("s1"), tmp.path("s2"), tmp.path("merged"));
    run_ok(&sweep_args(&scenarios, &flags, &whole));
    let shard = |k: &'static str| -> Vec<&str> { flags.iter().copied().chain(["--shard", k]).collect() };
    let o1 = run_ok(&sweep_args(&scenarios, &shard("1/2"), &s1));
    let o2 = run_ok(&sweep_args(&scenarios, &shard("2/2"), &s2));
    let total = 2 * 4 * 3;
    for o in [&o1, &o2] {
        assert_eq!(number_before(&stderr(o), " trials in this shard"), total / 2, "{}", stderr(o));
    }
    let (k1, k2) = (
        Rows::read(&s1.join("rows.csv")).unique_keys("shard 1"),
        Rows::read(&s2.join("rows.csv")).unique_keys("shard 2"),
    );
    let kw = Rows::read(&whole.join("rows.csv")).unique_keys("unsharded");
    assert_eq!(kw.len(), total);
    assert!(k1.is_disjoint(&k2), "the shards overlap: {:?}", k1.intersection(&k2).collect::<Vec<_>>());
    assert_eq!(k1.union(&k2).cloned().collect::<HashSet<_>>(), kw, "the shards together cover the grid");

    let mut args: Vec<OsString> = vec!["merge".into(), s1.clone().into(), s2.clone().into(), "--out".into()];
    args.push(merged.clone().into());
    let om = run_ok(&args);
    let err = stderr(&om);
    assert!(err.contains(&format!("merged {total} rows")), "{err}");
    assert!(!err.contains("warning"), "a complete merge warns: {err}");
    assert!(err.contains("(0 duplicates dropped)"), "{err}");
    assert_same_rows(&merged.join("rows.csv"), &whole.join("rows.csv"), "merged shards vs unsharded");
    assert_same_bytes(&merged.join("summary.csv"), &whole.join("summary.csv"), "summary.csv, merged vs unsharded");
    assert_same_bytes(&merged.join("choose_n.csv"), &whole.join("choose_n.csv"), "choose_n.csv, merged vs unsharded");

    // A rerun into a used directory with other arguments is refused and changes nothing.
    let refused = [
        (sweep_args(&scenarios[..1], &["--model", "fourier", "--terms", "4", "--jobs", "2"], &whole), &whole),
        // the whole grid into a shard's directory
        (sweep_args(&scenarios, &flags, &s1), &s1),
        // the other shard into a shard's directory
        (sweep_args(&scenarios, &shard("2/2"), &s1), &s1),
    ];
    for (args, dir) in &refused {
        let files = ["rows.csv", "sweep.json", "summary.csv"].map(|f| read_bytes(&dir.join(f)));
        run_err(args, &["other arguments"]);
        let after = ["rows.csv", "sweep.json", "summary.csv"].map(|f| read_bytes(&dir.join(f)));
        assert!(files == after, "the refused rerun {} changed {}", describe(args), dir.display());
    }
}

/// A copy of a summary.csv, each record passed through `edit` (None drops it), written with the
/// csv crate. Returns the new file.
fn edit_summary(
    src: &Path,
    dst: &Path,
    mut edit: impl FnMut(&csv::StringRecord, csv::StringRecord) -> Option<csv::StringRecord>,
) -> PathBuf {
    let mut r = csv::Reader::from_path(src).expect("open summary.csv");
    let header = r.headers().expect("summary header").clone();
    let mut w = csv::Writer::from_path(dst).expect("create the edited summary");
    w.write_record(&header).expect("write header");
    for rec in r.records() {
        let rec = rec.expect("summary record");
        if let Some(rec) = edit(&header, rec) {
            w.write_record(&rec).expect("write record");
        }
    }
    w.flush().expect("flush");
    dst.to_path_buf()
}

fn field<'a>(header: &csv::StringRecord, rec: &'a csv::StringRecord, name: &str) -> &'a str {
    let i = header.iter().position(|h| h == name).unwrap_or_else(|| panic!("summary.csv has no column {name}"));
    &rec[i]
}

/// `rec` with column `name` set to `value`.
fn with_field(header: &csv::StringRecord, rec: &csv::StringRecord, name: &str, value: &str) -> csv::StringRecord {
    let i = header.iter().position(|h| h == name).unwrap_or_else(|| panic!("summary.csv has no column {name}"));
    rec.iter().enumerate().map(|(j, f)| if j == i { value } else { f }).collect()
}

/// `summary` with the `location_err_m` mean (loads = all) of `cell` multiplied by `factor`.
fn scale_location_mean(summary: &Path, dst: &Path, cell: &str, factor: f64) -> PathBuf {
    let mut changed = 0;
    let out = edit_summary(summary, dst, |h, rec| {
        if field(h, &rec, "cell") == cell
            && field(h, &rec, "loads") == "all"
            && field(h, &rec, "metric") == "location_err_m"
        {
            let mean: f64 = field(h, &rec, "mean").parse().expect("a mean");
            changed += 1;
            return Some(with_field(h, &rec, "mean", &(mean * factor).to_string()));
        }
        Some(rec)
    });
    assert_eq!(changed, 1, "one location_err_m mean of {cell} changed");
    out
}

fn regress(baseline: &Path, current: &Path, tolerances: Option<&Path>) -> (Vec<OsString>, Output) {
    let mut args: Vec<OsString> = vec!["regress".into(), "--baseline".into(), baseline.into()];
    args.extend(["--current".into(), current.into()]);
    if let Some(t) = tolerances {
        args.extend(["--tolerances".into(), t.into()]);
    }
    let o = run(&args);
    assert_no_panic(&o, &args);
    (args, o)
}

fn assert_regress_passes(baseline: &Path, current: &Path, tolerances: Option<&Path>, what: &str) -> String {
    let (args, o) = regress(baseline, current, tolerances);
    assert_eq!(
        o.status.code(),
        Some(0),
        "{what}: rodload {} should pass:\nstdout:\n{}\nstderr:\n{}",
        describe(&args),
        stdout(&o),
        stderr(&o)
    );
    let out = stdout(&o);
    assert!(out.contains(" 0 regressed, 0 missing"), "{what}: {out}");
    out
}

fn assert_regress_fails(baseline: &Path, current: &Path, tolerances: Option<&Path>, what: &str) -> String {
    let (args, o) = regress(baseline, current, tolerances);
    assert_eq!(
        o.status.code(),
        Some(1),
        "{what}: rodload {} should exit 1:\nstdout:\n{}\nstderr:\n{}",
        describe(&args),
        stdout(&o),
        stderr(&o)
    );
    stdout(&o)
}

#[test]
fn regress_flags_worse_and_missing_cells() {
    let tmp = Scratch::in_suite(SUITE, "regress");
    let sweep_dir = tmp.path("sweep");
    let flags = ["--model", "fourier", "--terms", "3,5", "--seeds", "2", "--jobs", "2"];
    run_ok(&sweep_args(&[scenario("table1_test05.toml")], &flags, &sweep_dir));
    // The baseline in a directory of its own (no tolerances.toml next to it).
    std::fs::create_dir_all(tmp.path("base")).expect("mkdir base");
    let base = tmp.path("base").join("summary.csv");
    std::fs::copy(sweep_dir.join("summary.csv"), &base).expect("copy the baseline");

    // The cell whose location error is edited: the first with a positive mean.
    let mut cell = None;
    edit_summary(&base, &tmp.path("scan.csv"), |h, rec| {
        let mean: Option<f64> = field(h, &rec, "mean").parse().ok();
        if cell.is_none()
            && field(h, &rec, "metric") == "location_err_m"
            && field(h, &rec, "loads") == "all"
            && mean.is_some_and(|m| m > 1e-5)
        {
            cell = Some(field(h, &rec, "cell").to_owned());
        }
        Some(rec)
    });
    let cell = cell.expect("a cell with a positive location_err_m mean");

    // (a) equal
    assert_regress_passes(&base, &base, None, "current = baseline");
    // (b) improved by half
    let better = scale_location_mean(&base, &tmp.path("better.csv"), &cell, 0.5);
    assert_regress_passes(&base, &better, None, "location error halved");
    // (c) worse by half
    let worse = scale_location_mean(&base, &tmp.path("worse.csv"), &cell, 1.5);
    let out = assert_regress_fails(&base, &worse, None, "location error 50% worse");
    let line = out
        .lines()
        .find(|l| l.starts_with("REGRESSED"))
        .unwrap_or_else(|| panic!("no REGRESSED line in the report:\n{out}"));
    assert!(line.contains("location_err_m") && line.contains(&cell) && line.contains("mean"), "{line}");
    assert!(out.contains(" 1 regressed, 0 missing"), "only the edited mean regressed:\n{out}");
    // (d) a cell missing
    let missing =
        edit_summary(&base, &tmp.path("missing.csv"), |h, rec| (field(h, &rec, "cell") != cell).then_some(rec));
    let out = assert_regress_fails(&base, &missing, None, "a cell removed");
    let line = out
        .lines()
        .find(|l| l.starts_with("MISSING"))
        .unwrap_or_else(|| panic!("no MISSING line in the report:\n{out}"));
    assert!(line.contains(&cell), "{line}");
    assert!(!out.contains("REGRESSED"), "a missing cell is not a regression of another:\n{out}");

    // (e) a tolerances file: rel = 1.0 lets the 50% worsening pass, rel = 0.4 does not.
    let tol = |rel: &str| {
        format!("stats = [\"mean\"]\n[metric.location_err_m]\nabs = 1e-6\nrel = {rel}\nbetter = \"lower\"\n")
    };
    let loose = tmp.write("loose.toml", &tol("1.0"));
    assert_regress_passes(&base, &worse, Some(&loose), "rel = 1.0");
    let tight = tmp.write("tight.toml", &tol("0.4"));
    let out = assert_regress_fails(&base, &worse, Some(&tight), "rel = 0.4");
    assert!(out.contains("REGRESSED") && out.contains("location_err_m"), "{out}");

    // (f) bad tolerances files
    let bad = [
        ("syntax.toml", "stats = [\"mean\"\n[metric.location_err_m\nrel = 0.1\n", "invalid tolerances file"),
        ("unknown_key.toml", "[metric.location_err_m]\nrelative = 0.1\n", "relative"),
        ("negative.toml", "[metric.location_err_m]\nrel = -0.1\n", "location_err_m"),
        ("direction.toml", "[metric.location_err_m]\nbetter = \"sideways\"\n", "sideways"),
        ("stat.toml", "stats = [\"max\"]\n[metric.location_err_m]\nrel = 0.1\n", "max"),
    ];
    for (name, text, needle) in bad {
        let p = tmp.write(name, text);
        let (args, o) = regress(&base, &base, Some(&p));
        let err = stderr(&o);
        assert!(
            !o.status.success(),
            "{name}: rodload {} accepted a bad tolerances file:\n{}",
            describe(&args),
            stdout(&o)
        );
        assert!(err.contains("error") && err.contains(needle), "{name}: stderr does not mention {needle:?}:\n{err}");
        assert!(err.contains(name), "{name}: the message does not name the file:\n{err}");
    }
    // A missing baseline file.
    let (_, o) = regress(&tmp.path("nonexistent.csv"), &base, None);
    assert!(!o.status.success(), "a missing baseline passes");
    assert!(stderr(&o).contains("nonexistent.csv"), "{}", stderr(&o));

    // (g) issue 17: the gate fails when it would check nothing, and says which metric or file.
    let misspelt = tmp.write("misspelt.toml", "[metric.rms_mm]\nrel = 0.1\n");
    let no_stats = tmp.write("no_stats.toml", "stats = []\n[metric.location_err_m]\nrel = 0.1\n");
    let header = std::fs::read_to_string(&base).expect("read").lines().next().expect("header").to_owned();
    let empty = tmp.write("empty.csv", &format!("{header}\n"));
    let blank = tmp.write("blank.csv", "");
    for (what, current, tolerances, needles) in [
        (
            "misspelt metric",
            base.clone(),
            Some(misspelt),
            &["`[metric.rms_mm]`", "misspelt.toml", "location_err_m"][..],
        ),
        ("stats = []", base.clone(), Some(no_stats), &["`stats = []`", "no_stats.toml"][..]),
        ("current has no rows", empty, None, &["empty.csv", "no rows"][..]),
        ("current is an empty file", blank, None, &["blank.csv"][..]),
        ("current is a directory", tmp.path("base"), None, &["is a directory", "summary.csv"][..]),
    ] {
        let (args, o) = regress(&base, &current, tolerances.as_deref());
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{what}: rodload {} should exit 1:\n{err}", describe(&args));
        for needle in needles {
            assert!(err.contains(needle), "{what}: stderr lacks {needle:?}:\n{err}");
        }
    }
}

#[test]
fn plot_redraws_the_order_plots() {
    let tmp = Scratch::in_suite(SUITE, "plot");
    let dir = tmp.path("sweep");
    let flags = ["--model", "fourier", "--terms", "2..5", "--seeds", "1", "--jobs", "2"];
    run_ok(&sweep_args(&[scenario("table1_test05.toml")], &flags, &dir));
    let plots = tmp.path("plots");
    let args: Vec<OsString> = vec!["plot".into(), dir.join("summary.csv").into(), "--out".into(), plots.clone().into()];
    run_ok(&args);
    for name in ["location_error_vs_terms", "condition_vs_terms"] {
        let png = read_bytes(&plots.join(format!("{name}.png")));
        assert!(png.len() > 1000, "{name}.png has only {} bytes", png.len());
        assert!(png.starts_with(b"\x89PNG\r\n\x1a\n"), "{name}.png is not a PNG");
        let svg = String::from_utf8(read_bytes(&plots.join(format!("{name}.svg")))).expect("SVG is UTF-8");
        assert!(svg.contains("<svg"), "{name}.svg has no <svg element");
        assert!(svg.len() > 1000, "{name}.svg has only {} bytes", svg.len());
    }
}

#[test]
fn bad_sweep_arguments_are_refused() {
    let tmp = Scratch::in_suite(SUITE, "bad_input");
    let sc = vec![scenario("table1_test05.toml")];
    let bad_toml = tmp.write("bad.toml", "[sweep\nterms = [3]\n");
    let unknown_key = tmp.write("unknown.toml", "[sweep]\nterm = [3]\n");
    let bad_path = bad_toml.to_string_lossy().into_owned();
    let unknown_path = unknown_key.to_string_lossy().into_owned();
    let missing = vec![tmp.path("no_such_scenario.toml")];
    // Each refused sweep exits non-zero with the needles on stderr and leaves no `--out`.
    let refuse = |name: &str, scenarios: &[PathBuf], flags: &[&str], needles: &[&str]| {
        let out = tmp.path(name);
        let mut f = flags.to_vec();
        f.extend(["--model", "fourier", "--jobs", "1"]);
        let err = run_err(&sweep_args(scenarios, &f, &out), needles);
        assert!(!out.exists(), "{name}: the refused sweep created {}:\n{err}", out.display());
    };
    refuse("terms_zero", &sc, &["--terms", "0"], &["Fourier order 0"]);
    refuse("terms_empty_range", &sc, &["--terms", "5..2"], &["5..2", "empty"]);
    refuse("terms_garbage", &sc, &["--terms", "five"], &["five"]);
    refuse("noise_in_metres", &sc, &["--noise-m", "8"], &["metres"]);
    refuse("negative_sparsity", &sc, &["--fourier-sparsity", "0.03,-1"], &["fourier_sparsity", "-1"]);
    refuse("sparsity_garbage", &sc, &["--fourier-sparsity", "lots"], &["fourier-sparsity", "lots"]);
    refuse("negative_prune_z", &sc, &["--fourier-prune-z", "3,-3"], &["fourier_prune_z", "-3"]);
    refuse("shard_past_count", &sc, &["--shard", "3/2"], &["3/2"]);
    refuse("missing_scenario", &missing, &[], &["no_such_scenario.toml"]);
    refuse("malformed_config", &sc, &["--config", &bad_path], &["bad.toml"]);
    refuse("unknown_config_key", &sc, &["--config", &unknown_path], &["term"]);
}

/// Issue 17: a second sweep into a directory is refused while the first runs; the lock a
/// killed (kill -9) sweep leaves behind does not block the next one.
#[test]
fn issue_17_a_sweep_locks_its_directory() {
    let tmp = Scratch::in_suite(SUITE, "issue_17_lock");
    let out = tmp.path("sweep");
    let flags = ["--model", "fourier", "--terms", "1..40", "--seeds", "20", "--jobs", "1"];
    let args = sweep_args(&[scenario("table1_test05.toml")], &flags, &out);
    let mut first = rodload().args(&args).stderr(std::process::Stdio::null()).spawn().expect("spawn a sweep");
    let lock = out.join("sweep.lock");
    let t0 = std::time::Instant::now();
    while !lock.exists() && t0.elapsed().as_secs() < 20 {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    assert!(lock.exists(), "the running sweep made no {}", lock.display());
    let err = run_err(&args, &["another sweep", &format!("process {}", first.id()), "sweep.lock"]);
    assert!(!err.contains("taking it over"), "{err}");
    first.kill().expect("kill -9 the first sweep");
    first.wait().expect("reap it");
    assert!(lock.exists(), "kill -9 left no stale lock (the test proves nothing)");
    // The next sweep takes the stale lock over (here it then stops at the manifest check,
    // since its grid differs from the killed one's).
    let mut other = flags.to_vec();
    other[3] = "1..2";
    let err = run_err(&sweep_args(&[scenario("table1_test05.toml")], &other, &out), &["other arguments"]);
    assert!(err.contains("taking it over"), "{err}");
    assert!(!lock.exists(), "the lock outlived its sweep");
}

/// Issue 17: `--terms 5,5` is one cell, run and counted once; a line break in a scenario
/// name is refused (it would break the keys of rows.csv).
#[test]
fn issue_17_repeated_values_and_control_characters() {
    let tmp = Scratch::in_suite(SUITE, "issue_17_repeats");
    let out = tmp.path("sweep");
    let flags = ["--model", "fourier", "--terms", "3,3", "--seeds", "1", "--jobs", "1"];
    let o = run_ok(&sweep_args(&[scenario("table1_test05.toml")], &flags, &out));
    assert!(stderr(&o).contains("1 trials in this shard"), "{}", stderr(&o));
    let rows = std::fs::read_to_string(out.join("rows.csv")).expect("rows.csv");
    assert_eq!(rows.lines().count(), 2, "header and one row:\n{rows}");
    let text = std::fs::read_to_string(scenario("table1_test05.toml")).expect("read");
    let text = match text.lines().find(|l| l.starts_with("name =")) {
        Some(line) => text.replace(line, "name = \"two\\nlines\""),
        None => format!("name = \"two\\nlines\"\n{text}"),
    };
    let bad = tmp.write("newline.toml", &text);
    let out2 = tmp.path("sweep2");
    run_err(&sweep_args(&[bad], &flags, &out2), &["line break", "newline.toml"]);
}

/// Issue 17: a write error (here a full disk: summary.csv is /dev/full) names the file.
#[test]
fn issue_17_a_full_disk_names_the_file() {
    if !Path::new("/dev/full").exists() {
        return;
    }
    let tmp = Scratch::in_suite(SUITE, "issue_17_full_disk");
    let out = tmp.path("sweep");
    std::fs::create_dir_all(&out).expect("mkdir");
    std::os::unix::fs::symlink("/dev/full", out.join("summary.csv")).expect("symlink");
    let flags = ["--model", "fourier", "--terms", "3", "--seeds", "1", "--jobs", "1"];
    run_err(&sweep_args(&[scenario("table1_test05.toml")], &flags, &out), &["summary.csv", "No space left on device"]);
}

/// Issue 24: error-model cells record their settings in rows.csv and summary.csv and resume;
/// a cell that does not fit a scenario (more outliers than points) is refused before the run.
#[test]
fn error_model_cells_record_their_settings_and_misfits_are_refused() {
    let tmp = Scratch::in_suite(SUITE, "error_models");
    let config = tmp.write(
        "errors.toml",
        "[sweep]\nmodel = \"dirac\"\ndirac_rule = [\"ftest\"]\noutlier_count = [0, 2]\n\
         [[sweep.errors]]\nnoise_sd_m = 5e-5\nmissing_tip_fraction = 0.04\n",
    );
    let cfg = config.to_string_lossy().into_owned();
    let sc = vec![scenario("table1_test05.toml")];
    let out = tmp.path("sweep");
    run_ok(&sweep_args(&sc, &["--config", &cfg, "--jobs", "2"], &out));
    let mut r = csv::Reader::from_path(out.join("rows.csv")).expect("rows.csv");
    let header = r.headers().expect("header").clone();
    let rows: Vec<csv::StringRecord> = r.records().map(|x| x.expect("row")).collect();
    assert_eq!(rows.len(), 2);
    for (rec, k) in rows.iter().zip(["0", "2"]) {
        assert_eq!(field(&header, rec, "status"), "ok", "{rec:?}");
        assert_eq!(field(&header, rec, "outlier_count"), k);
        assert_eq!(field(&header, rec, "missing_tip_fraction"), "0.04");
        assert_eq!(field(&header, rec, "noise_m"), "0.00005");
        assert_eq!(field(&header, rec, "density_ratio"), "1.0");
        assert!(field(&header, rec, "cell").ends_with(&format!(";outlier_count={k};missing_tip_fraction=4e-2")));
    }
    let summary = std::fs::read_to_string(out.join("summary.csv")).expect("summary.csv");
    assert!(summary.lines().next().is_some_and(|h| h.ends_with(",scale_error_fraction,base_rotation_rad")));
    // A rerun resumes every row.
    let again = run_ok(&sweep_args(&sc, &["--config", &cfg, "--jobs", "2"], &out));
    assert!(stderr(&again).contains("2 resumed"), "{}", stderr(&again));
    // 98 points cannot hold 200 outliers: refused, naming the key, the cell and the scenario.
    let misfit = tmp.write("misfit.toml", "[sweep]\nmodel = \"dirac\"\noutlier_count = [200]\n");
    let misfit = misfit.to_string_lossy().into_owned();
    let out = tmp.path("misfit");
    run_err(&sweep_args(&sc, &["--config", &misfit], &out), &["outlier_count", "table1_test05", "observed points"]);
    assert!(!out.exists(), "the refused sweep created its directory");
}
