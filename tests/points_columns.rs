//! Issue 26 item 7: the points file's other layouts. Planar points (`x_m,z_m`, the rod's
//! bending plane, y = 0) and a per-point 1-σ column (`sigma_m`, the weights of the fit),
//! against references that do not depend on the new code: the same points written with three
//! coordinates, the unweighted fit, and the true load of examples/nitinol (8 mN at 100 mm,
//! examples/nitinol/sim.toml).

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

fn repo(p: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(p)
}

/// examples/nitinol/points.csv as numbers.
fn nitinol_points() -> Vec<[f64; 3]> {
    let text = std::fs::read_to_string(repo("examples/nitinol/points.csv")).expect("points");
    text.lines()
        .skip(1)
        .map(|l| {
            let v: Vec<f64> = l.split(',').map(|x| x.parse().expect("number")).collect();
            [v[0], v[1], v[2]]
        })
        .collect()
}

fn csv(header: &str, rows: impl Iterator<Item = String>) -> String {
    let mut s = format!("{header}\n");
    for r in rows {
        s.push_str(&r);
        s.push('\n');
    }
    s
}

/// `rodload estimate --model dirac` on the nitinol wire: (exit ok, JSON or Null, stderr).
fn estimate(tmp: &Scratch, points: &Path, name: &str) -> (bool, Value, String) {
    let out = tmp.path(&format!("{name}.json"));
    let o = Command::new(env!("CARGO_BIN_EXE_rodload"))
        .args(["estimate", "--model", "dirac", "--rod"])
        .arg(repo("examples/nitinol/wire.toml"))
        .arg("--points")
        .arg(points)
        .arg("--out")
        .arg(&out)
        .output()
        .expect("run rodload");
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(!stderr.contains("panicked"), "{stderr}");
    let j = std::fs::read_to_string(&out).ok().and_then(|t| serde_json::from_str(&t).ok()).unwrap_or(Value::Null);
    (o.status.success(), j, stderr)
}

/// The JSON without what may differ between equal fits: run times and the `observed` notes.
fn comparable(mut j: Value) -> Value {
    let o = j.as_object_mut().expect("object");
    o.remove("elapsed_s");
    o.remove("observed");
    for st in o.get_mut("stages").and_then(Value::as_array_mut).into_iter().flatten() {
        st.as_object_mut().expect("stage").remove("elapsed_s");
    }
    j
}

#[test]
fn issue_26_planar_points_are_the_xz_plane() {
    let tmp = Scratch::in_suite("points_columns", "planar");
    let pts = nitinol_points();
    let planar = tmp.write("planar.csv", &csv("x_m,z_m", pts.iter().map(|p| format!("{:e},{:e}", p[0], p[2]))));
    let flat = tmp.write("flat.csv", &csv("x_m,y_m,z_m", pts.iter().map(|p| format!("{:e},0,{:e}", p[0], p[2]))));
    let (ok_p, jp, err_p) = estimate(&tmp, &planar, "planar");
    let (ok_f, jf, err_f) = estimate(&tmp, &flat, "flat");
    assert!(ok_p && ok_f, "{err_p}\n{err_f}");
    assert_eq!(comparable(jp.clone()), comparable(jf.clone()), "x_m,z_m must read as y = 0");
    assert_eq!(jp["observed"]["plane"], "xz");
    assert!(jf["observed"]["plane"].is_null());
    assert!(err_p.contains("the points are taken in the x–z plane (y = 0)"), "{err_p}");
    assert!(!err_f.contains("plane (y = 0)"), "{err_f}");
    // Out of the plane the residuals are the model's rounding: not a run of one sign that
    // the adequacy test should flag (it did: runs p = 2.5e-16).
    assert_eq!(jp["adequacy"]["consistent"], true, "{}", jp["adequacy"]);
    assert!(!err_p.contains("does not explain"), "{err_p}");
    // The load is found in that plane.
    let f = &jp["loads"][0];
    assert!((f["s_m"].as_f64().expect("s_m") - 0.1).abs() < 5e-3, "{f}");
    assert!(f["force_n"][1].as_f64().expect("f_y").abs() < 1e-9, "{f}");
}

#[test]
fn issue_26_equal_sigma_is_the_unweighted_fit() {
    let tmp = Scratch::in_suite("points_columns", "equal_sigma");
    let pts = nitinol_points();
    let sigma = tmp.write(
        "sigma.csv",
        &csv("x_m,y_m,z_m,sigma_m", pts.iter().map(|p| format!("{:e},{:e},{:e},5e-5", p[0], p[1], p[2]))),
    );
    let (ok_w, jw, err_w) = estimate(&tmp, &sigma, "sigma");
    let (ok_u, ju, err_u) = estimate(&tmp, &repo("examples/nitinol/points.csv"), "plain");
    assert!(ok_w && ok_u, "{err_w}\n{err_u}");
    assert_eq!(comparable(jw.clone()), comparable(ju.clone()));
    assert_eq!(jw["observed"]["weighted"], true);
    assert_eq!(ju["observed"]["weighted"], false);
    assert!(err_w.contains("weighted by median(sigma_m)/sigma_m"), "{err_w}");
}

/// A smooth 0.4 mm bump over 13 points (no outlier test catches it: it is smooth) biases the
/// unweighted fit; with those points' sigma_m = 1 cm the weighted fit finds the true load.
#[test]
fn issue_26_sigma_m_downweights_points_known_to_be_poor() {
    let tmp = Scratch::in_suite("points_columns", "downweight");
    let rows: Vec<(f64, [f64; 3], f64)> = nitinol_points()
        .iter()
        .enumerate()
        .map(|(i, p)| {
            let bad = (48..=60).contains(&i);
            let bump = if bad { 4e-4 * (std::f64::consts::PI * (i as f64 - 48.0) / 12.0).sin() } else { 0.0 };
            (bump, *p, if bad { 1e-2 } else { 5e-5 })
        })
        .collect();
    let weighted = tmp.write(
        "weighted.csv",
        &csv("x_m,y_m,z_m,sigma_m", rows.iter().map(|(b, p, s)| format!("{:e},{:e},{:e},{s:e}", p[0] + b, p[1], p[2]))),
    );
    let plain = tmp.write(
        "plain.csv",
        &csv("x_m,y_m,z_m", rows.iter().map(|(b, p, _)| format!("{:e},{:e},{:e}", p[0] + b, p[1], p[2]))),
    );
    let (ok_w, jw, err_w) = estimate(&tmp, &weighted, "weighted");
    let (_, ju, _) = estimate(&tmp, &plain, "plain");
    assert!(ok_w, "{err_w}");
    let err = |j: &Value| {
        let loads = j["loads"].as_array().expect("loads");
        let f = &loads[0];
        let s = f["s_m"].as_f64().expect("s_m");
        let m = f["magnitude_n"].as_f64().expect("magnitude_n");
        (loads.len(), (s - 0.1).abs(), (m - 0.008).abs())
    };
    let (nw, ds_w, dm_w) = err(&jw);
    let (_, ds_u, dm_u) = err(&ju);
    assert_eq!(nw, 1, "{err_w}");
    // Within the example's own error (its unbumped fit: 99.6 mm, 7.99 mN).
    assert!(ds_w < 2e-3 && dm_w < 3e-4, "weighted: {ds_w} m, {dm_w} N\n{err_w}");
    assert!(ds_u > 2.0 * ds_w && dm_u > 2.0 * dm_w, "unweighted: {ds_u} m, {dm_u} N");
}

#[test]
fn issue_26_bad_point_columns_are_refused() {
    let tmp = Scratch::in_suite("points_columns", "refused");
    let pts = nitinol_points();
    let with_sigma = |f: &dyn Fn(usize) -> String| {
        csv(
            "x_m,y_m,z_m,sigma_m",
            pts.iter().enumerate().map(|(i, p)| format!("{:e},{:e},{:e},{}", p[0], p[1], p[2], f(i))),
        )
    };
    let cases: Vec<(&str, String, &str)> = vec![
        (
            "zero",
            with_sigma(&|i| if i == 3 { "0".into() } else { "5e-5".into() }),
            "row 4: sigma_m = 0 must be a positive",
        ),
        ("nan", with_sigma(&|i| if i == 7 { "NaN".into() } else { "5e-5".into() }), "row 8: sigma_m = NaN"),
        ("negative", with_sigma(&|_| "-5e-5".into()), "row 1: sigma_m = -0.00005 must be a positive"),
        ("millimetres", with_sigma(&|_| "0.05".into()), "is it in millimetres?"),
        ("text", with_sigma(&|i| if i == 2 { "big".into() } else { "5e-5".into() }), "row 3: `big` in column sigma_m"),
        (
            "misplaced",
            csv("sigma_m,x_m,y_m,z_m", pts.iter().map(|p| format!("5e-5,{:e},{:e},{:e}", p[0], p[1], p[2]))),
            "expected `x_m,y_m,z_m`",
        ),
        (
            "after_other",
            csv("x_m,y_m,z_m,id,sigma_m", pts.iter().map(|p| format!("{:e},{:e},{:e},1,5e-5", p[0], p[1], p[2]))),
            "it must follow the coordinates directly",
        ),
        ("xy", csv("x_m,y_m", pts.iter().map(|p| format!("{:e},{:e}", p[0], p[1]))), "`x_m,z_m` / `y_m,z_m`"),
        ("short_row", format!("x_m,z_m\n{}0.1\n", "0,0\n".repeat(3)), "row 4"),
    ];
    for (name, text, expected) in cases {
        let path = tmp.write(&format!("{name}.csv"), &text);
        let (ok, _, stderr) = estimate(&tmp, &path, name);
        assert!(!ok, "{name}: accepted");
        assert!(stderr.contains(expected), "{name}: stderr lacks {expected:?}:\n{stderr}");
    }
}
