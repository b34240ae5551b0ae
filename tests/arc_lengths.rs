//! Issue 24: points with their measured arc lengths (an `s_m` column). Points that begin past
//! the clamp (a missing base) cannot be placed by a fitted base: the rod beyond s_0 is a
//! cantilever clamped at s_0, so without `s_m` the loads come out s_0 too near the clamp. With
//! the arc lengths the sensor reports, the load is found where the truth has it (the forward
//! solver's `truth.json`), within issue 24's targets for a missing part (location ≤ 3 mm,
//! magnitude ≤ 3 %). Bad `s_m` columns are refused with a reason.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

const SCENARIO: &str = "scenarios/paper/table1_test10.toml";

/// One observed point: its position, and the arc length a sensor would report (the slot the
/// harness drew it at, `points_truth.csv`'s `nominal_s_m`).
struct Point {
    p: [f64; 3],
    nominal_s_m: f64,
}

/// Simulate the scenario: its points (with the default noise) and the true load (s, |F|).
fn simulate(tmp: &Scratch) -> (Vec<Point>, (f64, f64)) {
    let out = tmp.path("sim");
    let o = Command::new(env!("CARGO_BIN_EXE_rodload"))
        .arg("simulate")
        .arg(repo(SCENARIO))
        .arg("--out")
        .arg(&out)
        .arg("--no-plot")
        .output()
        .expect("run rodload");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rows = |name: &str| -> Vec<Vec<f64>> {
        let text = std::fs::read_to_string(out.join(name)).expect("csv");
        text.lines().skip(1).map(|l| l.split(',').map(|x| x.parse().expect("number")).collect()).collect()
    };
    let points = rows("points.csv");
    let truth = rows("points_truth.csv");
    let pts = points.iter().zip(&truth).map(|(p, t)| Point { p: [p[0], p[1], p[2]], nominal_s_m: t[0] }).collect();
    let j: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("truth.json")).expect("truth")).expect("json");
    let c = &j["contacts"][0];
    (pts, (c["s_m"].as_f64().expect("s_m"), c["magnitude_n"].as_f64().expect("magnitude_n")))
}

fn csv(points: &[&Point], with_s: bool, s_of: impl Fn(&Point) -> String) -> String {
    let mut s = String::from(if with_s { "x_m,y_m,z_m,s_m\n" } else { "x_m,y_m,z_m\n" });
    for q in points {
        s.push_str(&format!("{:e},{:e},{:e}", q.p[0], q.p[1], q.p[2]));
        if with_s {
            s.push(',');
            s.push_str(&s_of(q));
        }
        s.push('\n');
    }
    s
}

/// `rodload estimate --model dirac` (exit ok, JSON or Null, stderr).
fn estimate(tmp: &Scratch, points: &Path, name: &str, extra: &[&str]) -> (bool, Value, String) {
    let out = tmp.path(&format!("{name}.json"));
    let o = Command::new(env!("CARGO_BIN_EXE_rodload"))
        .args(["estimate", "--model", "dirac", "--rod"])
        .arg(repo(SCENARIO))
        .arg("--points")
        .arg(points)
        .arg("--out")
        .arg(&out)
        .args(extra)
        .output()
        .expect("run rodload");
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    let j = std::fs::read_to_string(&out).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or(Value::Null);
    (o.status.success(), j, stderr)
}

/// The estimate's loads as (s, |F|).
fn loads(j: &Value) -> Vec<(f64, f64)> {
    j["loads"]
        .as_array()
        .expect("loads")
        .iter()
        .map(|l| (l["s_m"].as_f64().expect("s_m"), l["magnitude_n"].as_f64().expect("magnitude_n")))
        .collect()
}

#[test]
fn issue_24_a_missing_base_is_placed_by_measured_arc_lengths() {
    let tmp = Scratch::in_suite("arc_lengths", "missing_base");
    let (pts, (s_true, f_true)) = simulate(&tmp);
    let s0 = 0.018;
    let kept: Vec<&Point> = pts.iter().filter(|q| q.nominal_s_m >= s0).collect();
    let s_of = |q: &Point| format!("{:e}", q.nominal_s_m);
    let with = tmp.write("with.csv", &csv(&kept, true, s_of));
    let without = tmp.write("without.csv", &csv(&kept, false, s_of));

    let (ok, j, err) = estimate(&tmp, &with, "with", &[]);
    assert!(ok, "{err}");
    let found = loads(&j);
    assert_eq!(found.len(), 1, "{err}");
    let (s, f) = found[0];
    assert!((s - s_true).abs() <= 3e-3, "at {s} m, true {s_true} m\n{err}");
    assert!((f - f_true).abs() <= 0.03 * f_true, "{f} N, true {f_true} N\n{err}");
    assert_eq!(j["observed"]["arc_lengths"], "measured");
    assert!((j["observed"]["first_s_m"].as_f64().expect("first_s_m") - kept[0].nominal_s_m).abs() < 1e-12);
    assert!(err.contains("s_m column places the points from 18."), "{err}");

    // The contrast: without the arc lengths the same points put the load about s_0 too near
    // the clamp (the information is in s_m, not in the shape).
    let (ok, j, err) = estimate(&tmp, &without, "without", &[]);
    assert!(ok, "{err}");
    let near = loads(&j).iter().map(|(s, _)| (s - s_true).abs()).fold(f64::INFINITY, f64::min);
    assert!(near > 0.5 * s0, "without s_m the nearest load is {near} m from the truth\n{err}");

    // With the clamp known, the first point 18 mm from it agrees with its s_m; without s_m the
    // same points are refused before the fit.
    let (ok, j, err) = estimate(&tmp, &with, "known", &["--known-base"]);
    assert!(ok, "{err}");
    let (s, f) = loads(&j)[0];
    assert!((s - s_true).abs() <= 3e-3 && (f - f_true).abs() <= 0.03 * f_true, "{s} m, {f} N\n{err}");
    let (ok, _, err) = estimate(&tmp, &without, "known_without", &["--known-base"]);
    assert!(!ok && err.contains("give each point's arc length in an `s_m` column"), "{err}");
}

#[test]
fn issue_24_measured_arc_lengths_cover_a_part_of_the_rod() {
    // Base and tip missing: 18 mm to 90 % of the rod.
    let tmp = Scratch::in_suite("arc_lengths", "middle");
    let (pts, (s_true, f_true)) = simulate(&tmp);
    let kept: Vec<&Point> = pts.iter().filter(|q| q.nominal_s_m >= 0.018 && q.nominal_s_m <= 0.18).collect();
    let path = tmp.write("middle.csv", &csv(&kept, true, |q| format!("{:e}", q.nominal_s_m)));
    let (ok, j, err) = estimate(&tmp, &path, "middle", &[]);
    assert!(ok, "{err}");
    let found = loads(&j);
    assert_eq!(found.len(), 1, "{err}");
    let (s, f) = found[0];
    assert!((s - s_true).abs() <= 3e-3 && (f - f_true).abs() <= 0.03 * f_true, "{s} m, {f} N\n{err}");
}

#[test]
fn issue_24_bad_arc_length_columns_are_refused() {
    let tmp = Scratch::in_suite("arc_lengths", "refused");
    let (pts, _) = simulate(&tmp);
    let all: Vec<&Point> = pts.iter().collect();
    let n = all.len();
    let nominal = |q: &Point| q.nominal_s_m;
    let index = |q: &Point| all.iter().position(|p| std::ptr::eq(*p, q)).expect("a point of the set");
    let cases: Vec<(&str, String, &str)> = vec![
        ("millimetres", csv(&all, true, |q| format!("{:e}", 1e3 * nominal(q))), "is it in millimetres?"),
        ("nan", csv(&all, true, |q| if index(q) == 5 { "NaN".into() } else { format!("{:e}", nominal(q)) }), "row 6"),
        (
            "decreasing",
            csv(&all, true, |q| format!("{:e}", if index(q) == 9 { nominal(q) - 0.01 } else { nominal(q) })),
            "it must increase from the clamp to the tip",
        ),
        ("half", csv(&all, true, |q| format!("{:e}", 0.5 * nominal(q))), "s_m must be each point's arc length"),
        (
            "past_the_tip",
            csv(&all, true, |q| format!("{:e}", nominal(q) + 0.02)),
            "arc lengths lie between 0 (the clamp) and the rod's length",
        ),
        ("too_little", csv(&all[..n / 5], true, |q| format!("{:e}", nominal(q))), "too little of the rod to fit"),
    ];
    for (name, text, expected) in cases {
        let path = tmp.write(&format!("{name}.csv"), &text);
        let (ok, _, stderr) = estimate(&tmp, &path, name, &[]);
        assert!(!ok, "{name}: accepted");
        assert!(stderr.contains(expected), "{name}: stderr lacks {expected:?}:\n{stderr}");
    }
}
