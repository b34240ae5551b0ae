//! Issue 26 item 7: `estimate`'s `profile` (JSON) and `--profile out.csv`, the fitted rod's
//! internal force n(s), moment m(s) and surface bending stress, against independent references:
//!
//! - the closed form of a cantilever with a tip force F in small deflection: the bending
//!   moment M(s) = F (L − s) and the stress at the clamp σ = M c / I = 32 F L / (π d³);
//! - the free tip's statics: n(s) is the sum of the loads beyond s (the estimate's own point
//!   forces for Dirac, ∫ f over its distribution for Fourier), whatever the fit found.

use std::path::Path;
use std::process::Command;

use rodload::scenario::Scenario;
use rodload::truth;
use serde_json::Value;

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

const HEADER: &str = "s_m,x_m,y_m,z_m,n_x_n,n_y_n,n_z_n,m_x_nm,m_y_nm,m_z_nm,bending_moment_nm,bending_stress_pa";

/// Simulate `scenario` (TOML text) into `dir`'s points.csv; returns the rod file.
fn observed(tmp: &Scratch, scenario: &str) -> (std::path::PathBuf, std::path::PathBuf) {
    let rod = tmp.write("rod.toml", scenario);
    let gt = truth::solve(&Scenario::from_path(&rod).expect("scenario")).expect("solve");
    let mut text = String::from("x_m,y_m,z_m\n");
    for p in &gt.observation.points_m {
        text.push_str(&format!("{:e},{:e},{:e}\n", p.x, p.y, p.z));
    }
    (rod, tmp.write("points.csv", &text))
}

/// `rodload estimate --model MODEL --profile CSV --out JSON`; returns (JSON, CSV rows, stderr).
fn estimate(tmp: &Scratch, rod: &Path, points: &Path, model: &str) -> (Value, Vec<Vec<f64>>, String) {
    let (json, csv) = (tmp.path(&format!("{model}.json")), tmp.path(&format!("{model}_profile.csv")));
    let o = Command::new(env!("CARGO_BIN_EXE_rodload"))
        .args(["estimate", "--model", model, "--rod"])
        .arg(rod)
        .arg("--points")
        .arg(points)
        .arg("--profile")
        .arg(&csv)
        .arg("--out")
        .arg(&json)
        .output()
        .expect("run rodload");
    let stderr = String::from_utf8_lossy(&o.stderr).into_owned();
    assert!(o.status.success(), "{stderr}");
    let j: Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("JSON")).expect("JSON");
    let text = std::fs::read_to_string(&csv).expect("profile CSV");
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(HEADER));
    let rows: Vec<Vec<f64>> =
        lines.map(|l| l.split(',').map(|v| v.parse().expect("a number")).collect::<Vec<f64>>()).collect();
    assert!(rows.iter().all(|r| r.len() == 12));
    (j, rows, stderr)
}

fn v3(v: &Value) -> [f64; 3] {
    let a = v.as_array().expect("a 3-vector");
    [0, 1, 2].map(|i| a[i].as_f64().expect("a number"))
}

/// The JSON's `profile.rows` and the CSV hold the same table.
fn assert_json_matches_csv(j: &Value, rows: &[Vec<f64>]) {
    let json_rows = j["profile"]["rows"].as_array().expect("profile.rows");
    assert_eq!(json_rows.len(), rows.len());
    for (jr, r) in json_rows.iter().zip(rows) {
        let mut vals = vec![jr["s_m"].as_f64().expect("s_m")];
        vals.extend(v3(&jr["position_m"]));
        vals.extend(v3(&jr["force_n"]));
        vals.extend(v3(&jr["moment_nm"]));
        vals.push(jr["bending_moment_nm"].as_f64().expect("bending_moment_nm"));
        vals.push(jr["bending_stress_pa"].as_f64().expect("bending_stress_pa"));
        for (a, b) in vals.iter().zip(r) {
            assert!((a - b).abs() <= 1e-10 * (a.abs() + 1e-300), "JSON {a} vs CSV {b}");
        }
    }
}

#[test]
fn issue_26_profile_of_a_tip_force_is_the_cantilever_closed_form() {
    let tmp = Scratch::in_suite("profile", "tip_force_closed_form");
    // The paper's wire with 0.01 N at the tip: F L² / (E I) = 0.01, small deflection; seen
    // without noise, so that what is tested is the profile of a fit that found the load.
    let (l, d, f) = (0.2_f64, 1.4e-3_f64, 0.01_f64);
    let (rod, points) = observed(
        &tmp,
        &format!(
            "[rod]\nlength_m = {l}\ndiameter_m = {d}\nyoungs_modulus_pa = 207e9\nshear_modulus_pa = 79e9\n\
             [tip]\nforce_n = [{f}, 0.0, 0.0]\nframe = \"global\"\n[observation]\npoints = 41\nnoise_sd_m = 0.0\n"
        ),
    );
    let (j, rows, stderr) = estimate(&tmp, &rod, &points, "dirac");
    assert_json_matches_csv(&j, &rows);
    assert_eq!(rows.len(), 201);
    assert!(rows[0][0].abs() < 1e-15 && (rows[200][0] - l).abs() < 1e-15);
    let i = std::f64::consts::PI * d.powi(4) / 64.0;
    for r in &rows {
        let (s, m, sigma) = (r[0], r[10], r[11]);
        let closed = f * (l - s);
        // Noise-free points: the fit recovers the force (to 1e-5 of it); the small-deflection
        // closed form drops terms of order (F L²/E I)² = 1e-4.
        assert!((m - closed).abs() <= 1e-3 * f * l, "s = {s}: M = {m}, F (L - s) = {closed}");
        assert!((sigma - m * (d / 2.0) / i).abs() <= 1e-9 * (sigma + 1.0), "s = {s}: σ = {sigma}");
    }
    let clamp_stress = 32.0 * f * l / (std::f64::consts::PI * d.powi(3));
    let most = &j["profile"]["most_stressed"];
    assert!(most["s_m"].as_f64().expect("s_m") < 1e-12, "{most}");
    let sigma0 = most["bending_stress_pa"].as_f64().expect("stress");
    assert!((sigma0 - clamp_stress).abs() <= 1e-3 * clamp_stress, "{sigma0} vs {clamp_stress}");
    assert!(stderr.contains("most stressed at s = 0.0 mm (the clamp)"), "{stderr}");
}

#[test]
fn issue_26_profile_internal_force_is_the_sum_of_the_loads_beyond() {
    let tmp = Scratch::in_suite("profile", "conservation");
    // A nitinol wire with two opposing point loads (examples/nitinol's rod).
    let (rod, points) = observed(
        &tmp,
        "[rod]\nlength_m = 0.15\ndiameter_m = 0.5e-3\nyoungs_modulus_pa = 75e9\nshear_modulus_pa = 28.8e9\n\
         [[point_load]]\ns_m = 0.06\nforce_n = [0.006, 0, 0]\nframe = \"local\"\n\
         [[point_load]]\ns_m = 0.115\nforce_n = [-0.004, 0, 0]\nframe = \"local\"\n\
         [observation]\npoints = 76\nnoise_sd_m = 2e-5\n",
    );
    // Dirac: n(s) = Σ_{σ_k ≥ s} F_k exactly (n is constant between point forces; the sample at
    // a force is the left limit).
    let (j, rows, _) = estimate(&tmp, &rod, &points, "dirac");
    assert_json_matches_csv(&j, &rows);
    let loads: Vec<(f64, [f64; 3])> = j["loads"]
        .as_array()
        .expect("loads")
        .iter()
        .map(|l| (l["s_m"].as_f64().expect("s_m"), v3(&l["force_n"])))
        .collect();
    assert_eq!(loads.len(), 2, "{loads:?}");
    let scale: f64 = loads.iter().map(|(_, f)| f.iter().map(|x| x * x).sum::<f64>().sqrt()).sum();
    for r in &rows {
        let beyond = loads
            .iter()
            .filter(|(s, _)| *s >= r[0])
            .fold([0.0; 3], |a, (_, f)| [a[0] + f[0], a[1] + f[1], a[2] + f[2]]);
        for k in 0..3 {
            assert!(
                (r[4 + k] - beyond[k]).abs() <= 1e-9 * scale,
                "s = {}: n = {:?}, Σ beyond = {beyond:?}",
                r[0],
                &r[4..7]
            );
        }
    }
    // Fourier: n(s) = ∫_s^L f dt, by the trapezoid rule on the JSON's `distribution`.
    let (j, rows, _) = estimate(&tmp, &rod, &points, "fourier");
    assert_json_matches_csv(&j, &rows);
    let dist: Vec<(f64, [f64; 3])> = j["distribution"]
        .as_array()
        .expect("distribution")
        .iter()
        .map(|x| (x["s_m"].as_f64().expect("s_m"), v3(&x["f_n_per_m"])))
        .collect();
    let integral_beyond = |s: f64| {
        let mut acc = [0.0; 3];
        for w in dist.windows(2) {
            let ((a, fa), (b, fb)) = (w[0], w[1]);
            if b <= s {
                continue;
            }
            // The part of [a, b] beyond s, f linear in between.
            let lo = a.max(s);
            let f_lo: Vec<f64> = (0..3).map(|k| fa[k] + (fb[k] - fa[k]) * (lo - a) / (b - a)).collect();
            for k in 0..3 {
                acc[k] += 0.5 * (f_lo[k] + fb[k]) * (b - lo);
            }
        }
        acc
    };
    let total = integral_beyond(0.0);
    let total_n = total.iter().map(|x| x * x).sum::<f64>().sqrt();
    assert!(total_n > 1e-3, "the Fourier fit carries the loads: {total:?}");
    for r in rows.iter().step_by(5) {
        let beyond = integral_beyond(r[0]);
        for k in 0..3 {
            // The trapezoid rule on the distribution's samples against the integrator's RK4.
            assert!(
                (r[4 + k] - beyond[k]).abs() <= 0.02 * scale,
                "s = {}: n = {:?}, ∫ beyond = {beyond:?}",
                r[0],
                &r[4..7]
            );
        }
    }
}
