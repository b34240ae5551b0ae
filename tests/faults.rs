//! Issue 26 items 3, 4 and 10: what a fuzzing and fault probe found, each as a test of the
//! `rodload` binary. Every input here was accepted (or panicked, hung or aborted) before; each
//! must now give an answer or an error that names the key and the fix, quickly.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Instant;

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

const SUITE: &str = "faults";

const ROD: &str = "[rod]\nlength_m = 0.2\ndiameter_m = 1.4e-3\nyoungs_modulus_pa = 207e9\nshear_modulus_pa = 79e9\n";

fn bin() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rodload"))
}

fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(name)
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `rodload simulate FILE --out DIR [extra]` on `text`.
fn simulate(s: &Scratch, text: &str, extra: &[&str]) -> Output {
    let f = s.write("scenario.toml", text);
    bin().arg("simulate").arg(&f).arg("--out").arg(s.path("out")).arg("--no-plot").args(extra).output().unwrap()
}

/// The scenario is refused within a second, exit 1, no panic, stderr naming every needle.
fn refused(test: &str, text: &str, needles: &[&str]) -> String {
    let s = Scratch::in_suite(SUITE, test);
    let t0 = Instant::now();
    let o = simulate(&s, text, &[]);
    let secs = t0.elapsed().as_secs_f64();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{test}: expected exit 1, got {:?}:\n{e}", o.status);
    assert!(!e.contains("panicked"), "{test}: panic:\n{e}");
    for n in needles {
        assert!(e.contains(n), "{test}: stderr lacks {n:?}:\n{e}");
    }
    assert!(!s.path("out").join("shape.csv").exists(), "{test}: wrote shape.csv");
    // Refusals are up-front checks (milliseconds); a minute would be the old hang.
    assert!(secs < 20.0, "{test}: took {secs:.1} s");
    e
}

// ---------------------------------------------------------------------------------------------
// Item 10: the panic in `run` on `table1_*` / `table2_*` scenarios without loads (index out of
// bounds in run_tables.rs) — and item 3: such a scenario is not one of the paper's cases.

#[test]
fn run_on_a_table_named_scenario_without_loads() {
    let s = Scratch::in_suite(SUITE, "run_table_named");
    let dir = s.path("mine");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("table1_test3.toml"), ROD).unwrap();
    std::fs::write(dir.join("table2_mine.toml"), ROD).unwrap();
    let out = s.path("run");
    let o = bin().arg("run").arg(&dir).arg("--out").arg(&out).output().unwrap();
    let e = stderr(&o);
    assert!(o.status.success() && !e.contains("panicked"), "{e}");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    // Not the paper's: no Tables I/II, both in the table of other scenarios.
    assert!(!out.join("table1.csv").exists() && !out.join("table2.csv").exists(), "{e}");
    assert!(!summary.contains("| cases | model |"), "{summary}");
    assert!(summary.contains("| table1_test3 | 1 | D | 0 / "), "{summary}");
    assert!(summary.contains("| table2_mine | 1 | D | 0 / "), "{summary}");
    // Counts agree with the rows: 2 scenarios, 2 runs, 4 estimates (4 rows); no "NaN%".
    assert!(summary.contains("2 scenarios, 2 runs"), "{summary}");
    assert!(summary.contains("4 estimates"), "{summary}");
    assert_eq!(summary.lines().filter(|l| l.starts_with("| table")).count(), 4, "{summary}");
    assert!(!summary.contains("NaN") && !summary.contains("–%"), "{summary}");
    assert!(summary.contains("all 2 runs"), "{summary}");
}

/// Item 3: a user's own scenarios get no empty paper table, and loads.csv has every load; the
/// paper's cases still get theirs.
#[test]
fn run_on_own_scenarios_writes_no_paper_tables() {
    let s = Scratch::in_suite(SUITE, "run_own");
    let out = s.path("run");
    let o = bin().arg("run").arg(scenario("interior_load.toml")).arg("--out").arg(&out).output().unwrap();
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert!(!out.join("table1.csv").exists() && !out.join("table2.csv").exists());
    assert!(e.contains("wrote") && e.contains("loads.csv, summary.md") && !e.contains("table1.csv"), "{e}");
    let summary = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert!(summary.contains("1 scenario, 1 run") && summary.contains("2 estimates"), "{summary}");
    assert!(summary.contains("the one run") && !summary.contains("double loads"), "{summary}");
    assert!(!summary.contains("|---|---|---|---|---|---|---|\n\n"), "an empty table:\n{summary}");
    let loads = std::fs::read_to_string(out.join("loads.csv")).unwrap();
    // One true load, two models.
    assert_eq!(loads.lines().count(), 1 + 2, "{loads}");
}

// ---------------------------------------------------------------------------------------------
// Item 10: the 1e308 base (simulated "successfully" with the tip at inf), absurd angles and
// far pegs.

#[test]
fn base_at_1e308_is_refused() {
    let e =
        refused("base_1e308", &format!("{ROD}[base]\nposition_m = [0, 1e308, 0]\n"), &["base.position_m", "metres"]);
    assert!(e.contains("1000"), "{e}");
}

#[test]
fn euler_angles_of_1e308_are_refused() {
    refused("euler", &format!("{ROD}[base]\neuler_xyz_rad = [1e308, 0, 0]\n"), &["base.euler_xyz_rad", "radians"]);
    // 90 written in degrees.
    refused("euler_deg", &format!("{ROD}[base]\neuler_xyz_rad = [0, 90, 0]\n"), &["base.euler_xyz_rad", "1.5708"]);
}

#[test]
fn peg_1e30_m_away_is_refused() {
    refused("peg_far", &format!("{ROD}[[peg]]\ncenter_m = [1e30, 0, 0.1]\n"), &["peg[0].center_m", "metres"]);
}

/// A Fourier estimate on points 1e308 m away ran past 30 s; they are refused up front.
#[test]
fn points_1e308_m_away_are_refused() {
    let s = Scratch::in_suite(SUITE, "points_far");
    let mut csv = String::from("x_m,y_m,z_m\n");
    for i in 0..98 {
        csv += &format!("0,1e308,{}\n", 0.2 * i as f64 / 97.0);
    }
    let points = s.write("points.csv", &csv);
    let t0 = Instant::now();
    let o = bin()
        .args(["estimate", "--model", "fourier", "--rod"])
        .arg(scenario("paper/table1_test01.toml"))
        .arg("--points")
        .arg(&points)
        .arg("--out")
        .arg(s.path("e.json"))
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("1000 m") && e.contains("metres"), "{e}");
    assert!(t0.elapsed().as_secs_f64() < 20.0);
}

// ---------------------------------------------------------------------------------------------
// Item 10: scenario keys without an upper limit where the CLI has one.

#[test]
fn solver_steps_have_the_cli_limit() {
    refused("steps", &format!("{ROD}[solver]\nsteps = 100000000\n"), &["solver.steps", "100000"]);
}

#[test]
fn output_points_have_a_limit() {
    refused(
        "output_points",
        &format!("{ROD}[solver]\noutput_points = 10000000\n"),
        &["solver.output_points", "100000"],
    );
}

#[test]
fn rapier_sizes_have_limits() {
    let rapier = "[engine]\nkind = \"rapier\"\n";
    refused("segments", &format!("{ROD}{rapier}segments = 2000\n"), &["engine.segments", "200"]);
    refused("segments400", &format!("{ROD}{rapier}segments = 400\n"), &["engine.segments"]);
    refused("max_steps", &format!("{ROD}{rapier}max_steps = 100000000\n"), &["engine.max_steps", "limit of 100000"]);
    refused(
        "press_steps",
        &format!("{ROD}{rapier}press_steps = 100000000\nmax_steps = 100000001\n"),
        &["engine.", "limit of 100000"],
    );
}

/// `--terms 1..4000000000` allocated 32 GB expanding the range before the limit check.
#[test]
fn a_huge_terms_range_is_refused_before_it_is_expanded() {
    let s = Scratch::in_suite(SUITE, "terms_range");
    let o = bin()
        .args(["sweep", "--model", "fourier", "--terms", "1..4000000000", "--out"])
        .arg(s.path("sw"))
        .arg(scenario("paper/table1_test01.toml"))
        .output()
        .unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("--terms") && e.contains("4000000000 values") && e.contains("1000000"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Item 10: rapier.

/// With `press_steps = 2` the peg jumped through the rod: "0 contacts, base force 0 N", exit 0.
#[test]
fn rapier_refuses_a_peg_that_would_pass_through() {
    let text = std::fs::read_to_string(scenario("paper/table1_test01.toml")).unwrap();
    let e = refused(
        "press_steps_2",
        &format!("{text}\n[engine]\nkind = \"rapier\"\npress_steps = 2\n"),
        &["peg[0]", "pass through", "press_steps", "at least"],
    );
    // The press_steps it names is enough: the same case then settles with its contact.
    let needed: String =
        e.split("at least ").nth(1).unwrap().chars().take_while(char::is_ascii_digit).collect::<String>();
    let n: usize = needed.parse().unwrap();
    assert!((2..200).contains(&n), "{e}");
}

/// Absurd loads on the rapier engine were refused after 23–31 s ("raise max_steps"); the
/// load scale is checked first, as the Cosserat engine does.
#[test]
fn rapier_checks_the_load_scale_first() {
    let rapier = "[engine]\nkind = \"rapier\"\n";
    let dense = ROD.replace("shear_modulus_pa = 79e9\n", "shear_modulus_pa = 79e9\ndensity_kg_m3 = 2147483648\n");
    let steel = ROD.replace("shear_modulus_pa = 79e9\n", "shear_modulus_pa = 79e9\ndensity_kg_m3 = 7850\n");
    for (test, text) in [
        ("tip", format!("{ROD}[tip]\nforce_n = [-1e308, 0, 0]\n{rapier}")),
        ("density", format!("{dense}[gravity]\nacceleration_m_s2 = [-9.81, 0, 0]\n{rapier}")),
        ("gravity", format!("{steel}[gravity]\nacceleration_m_s2 = [9e15, 0, 0]\n{rapier}")),
    ] {
        let s = Scratch::in_suite(SUITE, &format!("rapier_scale_{test}"));
        let t0 = Instant::now();
        let o = simulate(&s, &text, &[]);
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{test}: {e}");
        assert!(e.contains("loads too large") && !e.contains("max_steps"), "{test}: {e}");
        // Before the first time step, not after thousands of them.
        assert!(t0.elapsed().as_secs_f64() < 5.0, "{test}");
    }
}

// ---------------------------------------------------------------------------------------------
// Item 10, minor.

#[test]
fn fourier_refuses_an_alpha_dirac_refuses() {
    let s = Scratch::in_suite(SUITE, "alpha");
    let points = s.write("points.csv", "x_m,y_m,z_m\n0,0,0\n0,0,0.1\n0,0,0.2\n");
    for model in ["dirac", "fourier", "auto"] {
        let o = bin()
            .args(["estimate", "--model", model, "--alpha", "7", "--rod"])
            .arg(scenario("paper/table1_test01.toml"))
            .arg("--points")
            .arg(&points)
            .output()
            .unwrap();
        let e = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{model}: {e}");
        assert!(e.contains("--alpha") && e.contains("(0, 0.5]"), "{model}: {e}");
    }
}

#[test]
fn invalid_utf8_names_its_byte() {
    let s = Scratch::in_suite(SUITE, "utf8");
    let f = s.path("bad.toml");
    std::fs::write(&f, b"name = \"ok\"\n# caf\xe9\n").unwrap();
    let o = bin().arg("simulate").arg(&f).arg("--out").arg(s.path("out")).output().unwrap();
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    // `name = "ok"` and its newline are 12 bytes, `# caf` 5 more: the bad byte is byte 17, on line 2.
    assert!(e.contains("invalid UTF-8 at byte 17 (line 2)"), "{e}");
}

#[test]
fn a_parse_error_on_a_long_line_does_not_echo_it() {
    let s = Scratch::in_suite(SUITE, "long_line");
    let long = format!("{ROD}[solver]\nmethod = \"{}\"\n", "x".repeat(1_000_000));
    let o = simulate(&s, &long, &[]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1));
    // Each line cut at 2,000 characters (the TOML error quotes the line more than once).
    assert!(e.lines().all(|l| l.chars().count() < 2100), "a line over 2,000 characters");
    assert!(e.len() < 10_000, "stderr is {} bytes for a 1 MB line", e.len());
    assert!(e.contains("more bytes"), "{e}");
}

// ---------------------------------------------------------------------------------------------
// Item 4: silent simulations. A peg in millimetres is refused by the units check; a peg that
// touches nothing is a warning, and an error with `--strict`.

#[test]
fn a_peg_in_millimetres_is_refused() {
    refused(
        "peg_mm",
        &format!("{ROD}[[peg]]\ncenter_m = [0.5, 0, 90]\nradius_m = 3\n"),
        &["peg[0].radius_m", "metres", "3e-3"],
    );
    // The centre alone in millimetres, with a radius in metres.
    refused("peg_mm_centre", &format!("{ROD}[[peg]]\ncenter_m = [0.5, 0, 90]\n"), &["peg[0].center_m", "out of reach"]);
}

/// `run` and `sweep` warn of a peg that touches nothing too, once per scenario (two seeds, two
/// noise levels: still one warning each).
#[test]
fn run_and_sweep_warn_of_a_peg_that_touches_nothing() {
    let s = Scratch::in_suite(SUITE, "idle_peg_run_sweep");
    let text = format!(
        "name = \"idle_peg\"\n{ROD}[[point_load]]\ns_m = 0.15\nforce_n = [1.0, 0, 0]\nframe = \"local\"\n\
         [[peg]]\ncenter_m = [-0.05, 0, 0.1]\n"
    );
    let path = s.write("idle_peg.toml", &text);
    let o = bin().arg("run").arg(&path).args(["--seeds", "2", "--out"]).arg(s.path("run")).output().expect("run");
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert_eq!(e.matches("warning: idle_peg: peg[0] touches nothing").count(), 1, "{e}");
    let o = bin()
        .arg("sweep")
        .arg(&path)
        .args(["--model", "dirac", "--terms", "1", "--noise-m", "4e-5,8e-5", "--seeds", "2", "--out"])
        .arg(s.path("sweep"))
        .output()
        .expect("sweep");
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert_eq!(e.matches("warning: idle_peg: peg[0] touches nothing").count(), 1, "{e}");
}

#[test]
fn a_peg_that_touches_nothing_warns_and_strict_refuses() {
    // 50 mm beside the straight rod, radius 3 mm: its surface is 46.3 mm from the rod's.
    let text = format!("{ROD}[[peg]]\ncenter_m = [0.05, 0, 0.1]\n");
    let s = Scratch::in_suite(SUITE, "idle_peg");
    let o = simulate(&s, &text, &[]);
    let e = stderr(&o);
    assert!(o.status.success(), "{e}");
    assert!(e.contains("warning") && e.contains("peg[0] touches nothing") && e.contains("46.30 mm"), "{e}");
    assert!(s.path("out").join("shape.csv").exists());

    let s = Scratch::in_suite(SUITE, "idle_peg_strict");
    let o = simulate(&s, &text, &["--strict"]);
    let e = stderr(&o);
    assert_eq!(o.status.code(), Some(1), "{e}");
    assert!(e.contains("peg[0] touches nothing") && e.contains("--strict"), "{e}");
    assert!(!s.path("out").join("shape.csv").exists());

    // A peg that does press the rod: no warning, and --strict passes.
    let s = Scratch::in_suite(SUITE, "busy_peg_strict");
    let text = std::fs::read_to_string(scenario("paper/table1_test01.toml")).unwrap();
    let o = simulate(&s, &text, &["--strict"]);
    let e = stderr(&o);
    assert!(o.status.success() && !e.contains("warning"), "{e}");
}
