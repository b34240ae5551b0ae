//! The synthetic observation model (`rodload::observe`, `points.csv`, `points_truth.csv`)
//! against statistics and geometry computed here:
//!
//! - the empirical noise standard deviation matches the requested σ within three standard
//!   errors of the estimate (for ŝ = √(Σ e² / n) of n Gaussian draws, se(ŝ) ≈ σ / √(2n));
//! - the arc-length jitter is uniform on ±j h (sd j h / √3, se of the estimate (j h/√3) / √(5n));
//! - noise confined to a camera plane has no component along its normal, and is an isotropic
//!   2-D Gaussian of the same σ in the plane;
//! - with σ = 0 a base misregistration moves the points by exactly the rigid transform
//!   x ↦ R(θ)(x − p0) + p0 + Δ, R built here from elementary rotations (R = Rx Ry Rz);
//! - the same seed gives byte-identical files, other seeds give other points.
//!
//! The error models of issue 24, with bounds at a false-alarm rate of 1e-4:
//! - with their defaults, the points of before them bit for bit (fixtures from commit 84f99f1);
//! - correlated error: RMS σ_c and lag-1 autocorrelation exp(−h/ℓ) over 400 seeds (Bartlett's
//!   sd √((1 − ρ²)/N)); at uneven arc lengths the innovations whitened with exp(−Δs/ℓ) are iid
//!   N(0, 1); planar in a camera plane; each error model on its own random stream;
//! - counted outliers: exactly k, never the first point, exactly δ, normal to the tangent
//!   (within κ h), spread evenly (χ² test), both sides in a camera plane;
//! - a missing tip or base: the count of the whole rod's grid in the span, the span, the
//!   spacing; the density ratio of the spacings, linear; the scale about the base;
//! - bad values refused naming the key; the settings in points_truth.csv and truth.json.

use std::path::Path;
use std::process::Command;

use nalgebra::{Matrix3, Vector3};
use rodload::observe::{Observation, ObservationSpec, observe};

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

/// An analytic centreline (no solver involved): a circular arc of radius 0.25 m in the x-z
/// plane, leaving `base` along +z and bending towards +x.
fn arc(base: Vector3<f64>) -> impl FnOnce(&[f64]) -> Result<Vec<Vector3<f64>>, ()> {
    move |s: &[f64]| {
        let r = 0.25;
        Ok(s.iter().map(|&s| base + Vector3::new(r * (1.0 - (s / r).cos()), 0.0, r * (s / r).sin())).collect())
    }
}

fn observe_arc(spec: &ObservationSpec, length_m: f64, base: Vector3<f64>) -> Observation {
    observe(spec, length_m, &base, arc(base)).expect("observe the arc")
}

/// The paper's defaults on a 0.2 m rod with `points` points.
fn spec(seed: u64, points: usize) -> ObservationSpec {
    ObservationSpec { points, ..ObservationSpec::defaults_for(0.2, seed) }
}

fn euler_xyz(t: Vector3<f64>) -> Matrix3<f64> {
    let (a, b, g) = (t.x, t.y, t.z);
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, a.cos(), -a.sin(), 0.0, a.sin(), a.cos());
    let ry = Matrix3::new(b.cos(), 0.0, b.sin(), 0.0, 1.0, 0.0, -b.sin(), 0.0, b.cos());
    let rz = Matrix3::new(g.cos(), -g.sin(), 0.0, g.sin(), g.cos(), 0.0, 0.0, 0.0, 1.0);
    rx * ry * rz
}

/// √(mean of squares): the sd estimate about the known mean 0.
fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// |ŝ/σ − 1| within three standard errors 3 / √(2n) of a Gaussian sd estimate from n draws.
fn assert_sd(what: &str, draws: &[f64], sd: f64) -> f64 {
    let n = draws.len() as f64;
    let ratio = rms(draws) / sd;
    let bound = 3.0 / (2.0 * n).sqrt();
    println!("{what}: {} draws, sd ratio {ratio:.5} (bound 1 ± {bound:.5})", draws.len());
    assert!((ratio - 1.0).abs() < bound, "{what}: sd ratio {ratio} outside 1 ± {bound} (3 standard errors)");
    ratio
}

#[test]
fn noise_sd_matches_the_requested_one() {
    let sd = 0.08e-3;
    let n_points = 20_001;
    let o = observe_arc(&spec(11, n_points), 0.2, Vector3::zeros());
    assert_eq!(o.points_m.len(), n_points);
    assert!(o.outlier.iter().all(|&b| !b));
    let e: Vec<Vector3<f64>> = o.points_m.iter().zip(&o.clean_m).map(|(p, c)| p - c).collect();
    let all: Vec<f64> = e.iter().flat_map(|v| v.iter().copied()).collect();
    assert_sd("all coordinates", &all, sd);
    for (k, axis) in ["x", "y", "z"].iter().enumerate() {
        let c: Vec<f64> = e.iter().map(|v| v[k]).collect();
        assert_sd(&format!("{axis} coordinate"), &c, sd);
        // Zero mean within three standard errors σ/√N.
        let mean = c.iter().sum::<f64>() / c.len() as f64;
        assert!(mean.abs() < 3.0 * sd / (c.len() as f64).sqrt(), "{axis}: mean noise {mean:e} m");
    }
    // Gaussian shape: P(|e| < σ) = 0.6827 per coordinate, within three binomial standard errors.
    let inside = all.iter().filter(|x| x.abs() < sd).count() as f64 / all.len() as f64;
    let se = (0.6827 * 0.3173 / all.len() as f64).sqrt();
    println!("fraction within one sd: {inside:.4} (0.6827 ± {:.4})", 3.0 * se);
    assert!((inside - 0.6827).abs() < 3.0 * se, "fraction within 1 sd: {inside}");
    // Coordinates are independent: the x-z correlation is zero within 3/√N.
    let corr = e.iter().map(|v| v.x * v.z).sum::<f64>() / (e.len() as f64 * sd * sd);
    assert!(corr.abs() < 3.0 / (e.len() as f64).sqrt(), "x-z correlation {corr}");
    // The clean points are the curve at the true arc lengths.
    let truth = arc(Vector3::zeros())(&o.true_s_m).unwrap();
    let worst = truth.iter().zip(&o.clean_m).map(|(a, b)| (a - b).norm()).fold(0.0, f64::max);
    assert!(worst == 0.0, "clean points differ from the curve at s_i by {worst:e} m");
}

#[test]
fn arc_length_jitter_is_uniform_within_the_fraction() {
    let n_points = 20_001;
    let length_m = 0.2;
    let o = observe_arc(&spec(5, n_points), length_m, Vector3::zeros());
    let h = length_m / (n_points - 1) as f64;
    let a = 0.25 * h;
    for (i, (s, s0)) in o.true_s_m.iter().zip(&o.nominal_s_m).enumerate() {
        assert!((s0 - i as f64 * h).abs() < 1e-15, "nominal s[{i}] = {s0}");
        assert!((s - s0).abs() <= a * (1.0 + 1e-12), "s[{i}] jittered by {} > {a}", s - s0);
        assert!((0.0..=length_m).contains(s));
    }
    // The interior points (the end points are clamped onto the rod) are uniform on ±a.
    let d: Vec<f64> = o.true_s_m.iter().zip(&o.nominal_s_m).skip(1).take(n_points - 2).map(|(s, s0)| s - s0).collect();
    let n = d.len() as f64;
    let ratio = rms(&d) / (a / 3f64.sqrt());
    let bound = 3.0 / (5.0 * n).sqrt();
    println!("jitter: sd ratio {ratio:.5} (bound 1 ± {bound:.5})");
    assert!((ratio - 1.0).abs() < bound, "jitter sd ratio {ratio}");
}

#[test]
fn in_plane_noise_has_no_out_of_plane_component() {
    let sd = 0.08e-3;
    let normal = Vector3::new(1.0, 2.0, 2.0) / 3.0; // oblique on purpose
    let mut s = spec(8, 20_001);
    s.in_plane_normal = Some(normal);
    let base = Vector3::new(0.01, -0.02, 0.03);
    let o = observe_arc(&s, 0.2, base);
    let e: Vec<Vector3<f64>> = o.points_m.iter().zip(&o.clean_m).map(|(p, c)| p - c).collect();
    let worst = e.iter().map(|v| v.dot(&normal).abs()).fold(0.0, f64::max);
    println!("in-plane noise: worst normal component {worst:.1e} m");
    assert!(worst < 1e-16, "noise has a component {worst:e} m along the camera-plane normal");
    // In the plane: two independent N(0, σ²) components along any orthonormal in-plane pair.
    let u = normal.cross(&Vector3::x()).normalize();
    let w = normal.cross(&u);
    let in_plane: Vec<f64> = e.iter().flat_map(|v| [v.dot(&u), v.dot(&w)]).collect();
    assert_sd("in-plane noise", &in_plane, sd);
}

#[test]
fn misregistration_without_noise_is_the_rigid_transform() {
    let base = Vector3::new(0.02, -0.01, 0.005);
    let offset = Vector3::new(1.5e-3, -0.7e-3, 2.0e-3);
    let theta = Vector3::new(0.02, -0.03, 0.05);
    let mut s = spec(4, 98);
    s.noise_sd_m = 0.0;
    s.base_offset_m = offset;
    s.base_rotation_rad = theta;
    let o = observe_arc(&s, 0.2, base);
    let r = euler_xyz(theta);
    let worst = o
        .points_m
        .iter()
        .zip(&o.clean_m)
        .map(|(p, c)| (p - (r * (c - base) + base + offset)).norm())
        .fold(0.0, f64::max);
    println!("misregistration: worst difference from R (x − p0) + p0 + Δ: {worst:.1e} m");
    assert!(worst < 1e-15, "points differ from the rigid transform by {worst:e} m");
    // Rigid: distances between points are those of the clean points.
    let d = |v: &[Vector3<f64>], i: usize, j: usize| (v[i] - v[j]).norm();
    for (i, j) in [(0, 97), (10, 60), (3, 4)] {
        assert!((d(&o.points_m, i, j) - d(&o.clean_m, i, j)).abs() < 1e-15);
    }
    // The same seed without misregistration: the very same clean points and arc lengths.
    let plain = observe_arc(
        &ObservationSpec { base_offset_m: Vector3::zeros(), base_rotation_rad: Vector3::zeros(), ..s },
        0.2,
        base,
    );
    assert_eq!(plain.clean_m, o.clean_m);
    let worst = plain.points_m.iter().zip(&plain.clean_m).map(|(p, c)| (p - c).norm()).fold(0.0, f64::max);
    assert!(worst < 1e-16, "σ = 0 and no misregistration: points are {worst:e} m off the clean points");
}

#[test]
fn same_seed_same_points_other_seed_other_points() {
    let a = observe_arc(&spec(42, 98), 0.2, Vector3::zeros());
    let b = observe_arc(&spec(42, 98), 0.2, Vector3::zeros());
    assert_eq!(a, b, "the same seed must reproduce the observation exactly");
    let c = observe_arc(&spec(43, 98), 0.2, Vector3::zeros());
    // Interior arc lengths (the end points may both be clamped onto s = 0 or s = L).
    let interior = |o: &Observation| o.true_s_m[1..o.true_s_m.len() - 1].to_vec();
    assert!(interior(&a).iter().zip(&interior(&c)).all(|(x, y)| x != y), "another seed, the same arc lengths");
    let (ea, ec): (Vec<_>, Vec<_>) = (
        a.points_m.iter().zip(&a.clean_m).map(|(p, q)| p - q).collect(),
        c.points_m.iter().zip(&c.clean_m).map(|(p, q)| p - q).collect(),
    );
    assert!(ea.iter().zip(&ec).all(|(x, y)| x != y), "another seed, the same noise");
}

#[test]
fn outliers_have_the_requested_fraction_and_spread() {
    let (sd, sd_out, frac) = (0.08e-3, 2e-3, 0.1);
    let mut s = spec(9, 20_001);
    s.outlier_fraction = frac;
    s.outlier_sd_m = sd_out;
    let o = observe_arc(&s, 0.2, Vector3::zeros());
    let n = o.points_m.len() as f64;
    let count = o.outlier.iter().filter(|&&b| b).count() as f64;
    let bound = 3.0 * (frac * (1.0 - frac) / n).sqrt();
    println!("outliers: fraction {:.4} (0.1 ± {bound:.4})", count / n);
    assert!((count / n - frac).abs() < bound, "outlier fraction {}", count / n);
    let split = |want: bool| -> Vec<f64> {
        o.points_m
            .iter()
            .zip(&o.clean_m)
            .zip(&o.outlier)
            .filter(|(_, b)| **b == want)
            .flat_map(|((p, c), _)| (p - c).iter().copied().collect::<Vec<_>>())
            .collect()
    };
    assert_sd("inliers", &split(false), sd);
    // Outliers: the sum of two independent Gaussians.
    assert_sd("outliers", &split(true), (sd * sd + sd_out * sd_out).sqrt());
}

// ---------------------------------------------------------------------------------------------
// Through the command line: points.csv against points_truth.csv.

fn simulate(scenario: &Path, out: &Path, extra: &[&str]) {
    let o = Command::new(env!("CARGO_BIN_EXE_rodload"))
        .arg("simulate")
        .arg(scenario)
        .arg("--out")
        .arg(out)
        .arg("--no-plot")
        .args(extra)
        .output()
        .expect("run rodload");
    assert!(o.status.success(), "rodload simulate failed: {}", String::from_utf8_lossy(&o.stderr));
}

/// Rows of a CSV file as numbers, checking the header.
fn read_csv(path: &Path, header: &[&str]) -> Vec<Vec<f64>> {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let h: Vec<String> = r.headers().expect("header").iter().map(str::to_owned).collect();
    assert_eq!(h, header, "{} header", path.display());
    r.records().map(|rec| rec.expect("row").iter().map(|f| f.parse::<f64>().expect("number")).collect()).collect()
}

/// The true arc length and noise-free position behind each observed point.
type TruthRows = Vec<(f64, Vector3<f64>)>;

/// (observed points, truth behind each) from a `simulate` output directory.
fn read_points(out: &Path) -> (Vec<Vector3<f64>>, TruthRows) {
    let obs = read_csv(&out.join("points.csv"), &["x_m", "y_m", "z_m"]);
    let truth = read_csv(&out.join("points_truth.csv"), &["nominal_s_m", "s_m", "x_m", "y_m", "z_m", "outlier"]);
    assert_eq!(obs.len(), truth.len(), "points.csv and points_truth.csv have different lengths");
    assert!(truth.iter().all(|r| r[5] == 0.0), "no outliers were asked for");
    (
        obs.iter().map(|r| Vector3::new(r[0], r[1], r[2])).collect(),
        truth.iter().map(|r| (r[1], Vector3::new(r[2], r[3], r[4]))).collect(),
    )
}

const WIRE: &str = "[rod]
length_m = 0.2
diameter_m = 1.4e-3
youngs_modulus_pa = 207e9
shear_modulus_pa = 79e9

[[point_load]]
s_m = 0.12
force_n = [1.5, 0.0, 0.0]
frame = \"local\"
";

#[test]
fn cli_noise_sd_and_seeds() {
    let tmp = Scratch::in_suite("observation", "cli_noise_sd_and_seeds");
    let sd = 1e-4;
    let text = format!("{WIRE}\n[observation]\nseed = 7\npoints = 3001\nnoise_sd_m = {sd:e}\n");
    let path = tmp.write("scenario.toml", &text);
    let (a, b, c) = (tmp.path("a"), tmp.path("b"), tmp.path("c"));
    simulate(&path, &a, &[]);
    simulate(&path, &b, &[]);
    simulate(&path, &c, &["--seed", "8"]);
    let bytes = |d: &Path, f: &str| std::fs::read(d.join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    for f in ["points.csv", "points_truth.csv"] {
        assert!(bytes(&a, f) == bytes(&b, f), "{f} differs between two runs with the same seed");
        assert!(bytes(&a, f) != bytes(&c, f), "{f} is the same for seeds 7 and 8");
    }
    // --seed 7 on the command line is the file's seed 7.
    let d = tmp.path("d");
    simulate(&path, &d, &["--seed", "7"]);
    assert!(bytes(&a, "points.csv") == bytes(&d, "points.csv"), "--seed 7 differs from `seed = 7`");

    let (obs, truth) = read_points(&a);
    assert_eq!(obs.len(), 3001);
    let e: Vec<f64> =
        obs.iter().zip(&truth).flat_map(|(p, (_, q))| (p - q).iter().copied().collect::<Vec<_>>()).collect();
    assert_sd("points.csv − points_truth.csv", &e, sd);
    // Other seed: every point moved.
    let (obs_c, _) = read_points(&c);
    assert!(obs.iter().zip(&obs_c).all(|(x, y)| x != y), "seeds 7 and 8 share a point");
    // The truth points lie on the solved, inextensible rod: the polyline through them is as
    // long as the arc length it spans (3001 points on 0.2 m; chord error ~ h² κ² / 24).
    let chords: f64 = truth.windows(2).map(|w| (w[1].1 - w[0].1).norm()).sum();
    let span = truth.last().unwrap().0 - truth[0].0;
    assert!((chords - span).abs() < 1e-5 * span, "chord length {chords} m over arc length {span} m");
}

#[test]
fn cli_misregistration_is_rigid_and_in_plane_noise_is_planar() {
    let tmp = Scratch::in_suite("observation", "cli_misregistration");
    let base = "[base]\nposition_m = [0.01, 0.02, -0.03]\neuler_xyz_rad = [0.1, -0.2, 0.3]\n";
    let text = format!(
        "{WIRE}\n{base}\n[observation]\nseed = 3\nnoise_sd_m = 0.0\nbase_offset_m = [1e-3, -2e-3, 0.5e-3]\n\
         base_rotation_rad = [0.01, 0.02, -0.03]\n"
    );
    let path = tmp.write("rigid.toml", &text);
    let out = tmp.path("rigid");
    simulate(&path, &out, &[]);
    let (obs, truth) = read_points(&out);
    assert_eq!(obs.len(), 98, "the paper's 98 points on the 0.2 m wire");
    let (p0, delta) = (Vector3::new(0.01, 0.02, -0.03), Vector3::new(1e-3, -2e-3, 0.5e-3));
    let r = euler_xyz(Vector3::new(0.01, 0.02, -0.03));
    let worst = obs.iter().zip(&truth).map(|(p, (_, q))| (p - (r * (q - p0) + p0 + delta)).norm()).fold(0.0, f64::max);
    println!("CLI misregistration: worst difference from the rigid transform {worst:.1e} m (12-digit files)");
    assert!(worst < 1e-12, "points.csv differs from R (x − p0) + p0 + Δ by {worst:e} m");

    // In-plane noise through the file: no component along the normal (up to the 12 printed digits).
    let text = format!("{WIRE}\n[observation]\nseed = 3\npoints = 2000\nin_plane_normal = [0.0, 3.0, 4.0]\n");
    let path = tmp.write("plane.toml", &text);
    let out = tmp.path("plane");
    simulate(&path, &out, &[]);
    let (obs, truth) = read_points(&out);
    let n = Vector3::new(0.0, 0.6, 0.8);
    let worst = obs.iter().zip(&truth).map(|(p, (_, q))| (p - q).dot(&n).abs()).fold(0.0, f64::max);
    let in_plane: Vec<f64> = obs
        .iter()
        .zip(&truth)
        .flat_map(|(p, (_, q))| {
            let e = p - q;
            [e.x, e.dot(&Vector3::new(0.0, 0.8, -0.6))]
        })
        .collect();
    println!("CLI in-plane noise: worst normal component {worst:.1e} m");
    assert!(worst < 1e-12, "in-plane noise has a normal component of {worst:e} m");
    assert_sd("CLI in-plane noise", &in_plane, 0.08e-3);
}

// ---------------------------------------------------------------------------------------------
// Issue 24: the error models. Thresholds are bounds at a false-alarm rate of 1e-4 (two-sided,
// z = 3.89) from the sampling distribution of each statistic, or exact geometry.

/// z of a two-sided false-alarm rate of 1e-4 under a normal approximation.
const Z_1E4: f64 = 3.89;

/// The fixtures of tests/fixtures/observation_before_error_models: observations made by the
/// code of before the error models (commit 84f99f1), as f64 bit patterns.
fn fixture(name: &str) -> Vec<(u64, [u64; 3], bool)> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/observation_before_error_models").join(name);
    let text = std::fs::read_to_string(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    let hex = |s: &str| u64::from_str_radix(s, 16).expect("hex");
    text.lines()
        .filter(|l| !l.starts_with('#'))
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            (hex(f[0]), [hex(f[1]), hex(f[2]), hex(f[3])], f[4] == "1")
        })
        .collect()
}

fn bits_of(o: &Observation) -> Vec<(u64, [u64; 3], bool)> {
    (0..o.points_m.len())
        .map(|i| {
            let p = o.points_m[i];
            (o.true_s_m[i].to_bits(), [p.x.to_bits(), p.y.to_bits(), p.z.to_bits()], o.outlier[i])
        })
        .collect()
}

#[test]
fn defaults_reproduce_the_points_of_before_the_error_models_bit_for_bit() {
    for seed in 1..=3 {
        let o = observe_arc(&ObservationSpec::defaults_for(0.2, seed), 0.2, Vector3::zeros());
        assert!(bits_of(&o) == fixture(&format!("defaults_0.2m_seed{seed}.txt")), "seed {seed} moved a point");
    }
    // The old features together (camera plane, misregistration, random outliers).
    let mut s = ObservationSpec::defaults_for(0.3, 5);
    s.in_plane_normal = Some(Vector3::new(0.0, 0.6, 0.8));
    s.base_offset_m = Vector3::new(1e-3, -2e-3, 0.5e-3);
    s.base_rotation_rad = Vector3::new(0.01, 0.02, -0.03);
    s.outlier_fraction = 0.1;
    s.outlier_sd_m = 1.5e-3;
    let base = Vector3::new(0.01, -0.02, 0.03);
    let o = observe_arc(&s, 0.3, base);
    assert!(bits_of(&o) == fixture("plane_misregistered_outliers_0.3m_seed5.txt"), "the old features moved a point");
    // The error models' keys written out at their defaults change nothing.
    let zeros = ObservationSpec {
        correlated_sd_m: 0.0,
        correlation_length_m: 0.01,
        outlier_count: 0,
        outlier_size_m: 5e-3,
        missing_tip_fraction: 0.0,
        missing_base_fraction: 0.0,
        density_ratio: 1.0,
        scale_error_fraction: 0.0,
        ..s
    };
    assert!(bits_of(&observe_arc(&zeros, 0.3, base)) == bits_of(&o), "the error models' defaults moved a point");
    // Through the command line: points.csv of a paper case, byte for byte.
    let tmp = Scratch::in_suite("observation", "defaults_bit_for_bit");
    let out = tmp.path("t01");
    simulate(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper/table1_test01.toml"), &out, &[]);
    let want = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/observation_before_error_models/table1_test01_points.csv");
    assert!(
        std::fs::read(out.join("points.csv")).unwrap() == std::fs::read(want).unwrap(),
        "table1_test01 points.csv differs from the one of before the error models"
    );
}

/// The correlated part alone: σ = 0, no outliers, on the 0.3 m arc.
fn correlated_only(seed: u64, points: usize, sd: f64, ell: f64, jitter: f64) -> (Observation, Vec<Vector3<f64>>) {
    let s = ObservationSpec {
        noise_sd_m: 0.0,
        arc_jitter_fraction: jitter,
        correlated_sd_m: sd,
        correlation_length_m: ell,
        points,
        ..ObservationSpec::defaults_for(0.3, seed)
    };
    let o = observe_arc(&s, 0.3, Vector3::zeros());
    let c = o.points_m.iter().zip(&o.clean_m).map(|(p, q)| p - q).collect();
    (o, c)
}

#[test]
fn correlated_error_has_the_requested_rms_and_lag_one_correlation() {
    // The case: 0.03 mm RMS, ℓ = 4 spacings (9 mm) on 134 points of 0.3 m; no jitter,
    // so every lag is h and the correlation of neighbours is ρ = exp(−h/ℓ).
    let (sd, n, seeds) = (3e-5, 134, 400u64);
    let h = 0.3 / (n - 1) as f64;
    let ell = 4.0 * h;
    let rho = (-h / ell).exp();
    let (mut sq, mut pairs, mut pair_sq, mut first) = (0.0, 0.0, 0.0, Vec::new());
    let mut series = 0usize;
    for seed in 1..=seeds {
        let (_, c) = correlated_only(seed, n, sd, ell, 0.0);
        for k in 0..3 {
            let x: Vec<f64> = c.iter().map(|v| v[k]).collect();
            sq += x.iter().map(|v| v * v).sum::<f64>();
            pairs += x.windows(2).map(|w| w[0] * w[1]).sum::<f64>();
            pair_sq += x.windows(2).map(|w| (w[0] * w[0] + w[1] * w[1]) / 2.0).sum::<f64>();
            first.push(x[0]);
            series += 1;
        }
    }
    let count = (series * n) as f64;
    // RMS: Var(mean of c²)/σ⁴ = (2/N)(1 + ρ²)/(1 − ρ²) for an AR(1) series; ŝ/σ has half that sd.
    let ratio = (sq / count).sqrt() / sd;
    let bound = Z_1E4 * 0.5 * (2.0 / count * (1.0 + rho * rho) / (1.0 - rho * rho)).sqrt();
    println!("correlated RMS / σ = {ratio:.5} (1 ± {bound:.5}), {series} series of {n}");
    assert!((ratio - 1.0).abs() < bound, "correlated RMS ratio {ratio}");
    // Lag-1 autocorrelation: Bartlett's sd √((1 − ρ²)/N) over the N pairs.
    let r1 = pairs / pair_sq;
    let n_pairs = (series * (n - 1)) as f64;
    let bound = Z_1E4 * ((1.0 - rho * rho) / n_pairs).sqrt();
    println!("lag-1 autocorrelation {r1:.5}, exp(−h/ℓ) = {rho:.5} (± {bound:.5})");
    assert!((r1 - rho).abs() < bound, "lag-1 autocorrelation {r1}, want {rho}");
    // Stationary from the first point: the first value has the same σ (se σ/√(2m)).
    assert_sd("correlated error at the first point", &first, sd);
}

#[test]
fn correlated_error_is_exact_at_uneven_arc_lengths_and_planar_in_a_camera_plane() {
    // With jitter and an uneven density the lags differ point to point. Whitening with the
    // kernel's own ρ_i = exp(−Δs_i/ℓ) must leave iid N(0, 1) innovations:
    // w_i = (c_i − ρ_i c_{i−1}) / (σ √(1 − ρ_i²)).
    let (sd, ell) = (3e-5, 7e-3);
    let mut w = Vec::new();
    let mut w_pairs = (0.0, 0.0);
    for seed in 1..=100u64 {
        let s = ObservationSpec {
            noise_sd_m: 0.0,
            correlated_sd_m: sd,
            correlation_length_m: ell,
            density_ratio: 3.0,
            ..ObservationSpec::defaults_for(0.3, seed)
        };
        let o = observe_arc(&s, 0.3, Vector3::zeros());
        let c: Vec<Vector3<f64>> = o.points_m.iter().zip(&o.clean_m).map(|(p, q)| p - q).collect();
        for k in 0..3 {
            let mut prev: Option<f64> = None;
            for i in 1..c.len() {
                let rho = (-(o.true_s_m[i] - o.true_s_m[i - 1]) / ell).exp();
                let wi = (c[i][k] - rho * c[i - 1][k]) / (sd * (1.0 - rho * rho).sqrt());
                if let Some(p) = prev {
                    w_pairs.0 += p * wi;
                    w_pairs.1 += wi * wi;
                }
                prev = Some(wi);
                w.push(wi);
            }
        }
    }
    assert_sd("whitened innovations", &w, 1.0);
    let r1 = w_pairs.0 / w_pairs.1;
    let bound = Z_1E4 / (w.len() as f64).sqrt();
    println!("whitened lag-1 correlation {r1:.5} (0 ± {bound:.5})");
    assert!(r1.abs() < bound, "whitened innovations are correlated: {r1}");
    // In a camera plane: no normal component, and the in-plane RMS is σ_c.
    let normal = Vector3::new(0.0, 0.6, 0.8);
    let mut in_plane = Vec::new();
    for seed in 1..=100u64 {
        let s = ObservationSpec {
            noise_sd_m: 0.0,
            correlated_sd_m: sd,
            correlation_length_m: ell,
            in_plane_normal: Some(normal),
            ..ObservationSpec::defaults_for(0.3, seed)
        };
        let o = observe_arc(&s, 0.3, Vector3::zeros());
        for (p, q) in o.points_m.iter().zip(&o.clean_m) {
            let e = p - q;
            // Up to the rounding of coordinates of 0.3 m (an ulp is 5.6e-17 m).
            assert!(e.dot(&normal).abs() < 1e-16, "correlated error leaves the camera plane");
            in_plane.extend([e.x, e.dot(&Vector3::new(0.0, 0.8, -0.6))]);
        }
    }
    // Correlated draws: the sd of ŝ/σ grows by √((1 + ρ²)/(1 − ρ²)) (ρ at the mean spacing).
    let rho = (-(0.3 / 133.0) / ell).exp();
    let ratio = rms(&in_plane) / sd;
    let bound = Z_1E4 * 0.5 * (2.0 / in_plane.len() as f64 * (1.0 + rho * rho) / (1.0 - rho * rho)).sqrt();
    println!("in-plane correlated RMS / σ = {ratio:.5} (1 ± {bound:.5})");
    assert!((ratio - 1.0).abs() < bound, "in-plane correlated RMS ratio {ratio}");
}

#[test]
fn each_error_model_draws_from_its_own_stream() {
    // Turning the correlated error or the counted outliers on leaves the jitter, the iid noise
    // and each other's draws as they were: d(iid + c) − d(iid) = d(c alone) − clean.
    let plain = observe_arc(&ObservationSpec::defaults_for(0.3, 17), 0.3, Vector3::zeros());
    let corr = ObservationSpec { correlated_sd_m: 3e-5, correlation_length_m: 1e-2, ..plain.spec };
    let with_c = observe_arc(&corr, 0.3, Vector3::zeros());
    let (_, c) = correlated_only(17, 134, 3e-5, 1e-2, 0.25);
    assert_eq!(with_c.true_s_m, plain.true_s_m, "the correlated error moved the arc lengths");
    let worst = (0..c.len()).map(|i| (with_c.points_m[i] - plain.points_m[i] - c[i]).norm()).fold(0.0, f64::max);
    assert!(worst < 1e-18, "iid noise changed with the correlated error on: {worst:e} m");
    let k3 = ObservationSpec { outlier_count: 3, ..plain.spec };
    let k3c = ObservationSpec { outlier_count: 3, ..corr };
    let (a, b) = (observe_arc(&k3, 0.3, Vector3::zeros()), observe_arc(&k3c, 0.3, Vector3::zeros()));
    assert_eq!(a.outlier, b.outlier, "the correlated error moved the outliers");
    assert_eq!(observe_arc(&k3c, 0.3, Vector3::zeros()), b, "the same seed must reproduce the observation");
}

#[test]
fn counted_outliers_are_exactly_k_of_exactly_the_size_normal_to_the_tangent() {
    let (k, size) = (3, 1e-3);
    let r = 0.25; // the arc's radius: tangent t(s) = (sin(s/r), 0, cos(s/r)), curvature 1/r
    let h = 0.3 / 133.0;
    // The tangent is taken from the points' neighbours: its angle from t(s_i) is at most
    // κ |Δ₊ − Δ₋| / 2 ≤ κ h (|Δ₊ − Δ₋| ≤ 4 j h = h at j = 1/4; one-sided at the tip).
    let angle_bound = h / r;
    let mut hits = vec![0usize; 134];
    let mut signs = [0usize; 2];
    for seed in 1..=200u64 {
        for plane in [None, Some(Vector3::y())] {
            let s = ObservationSpec {
                noise_sd_m: 0.0,
                outlier_count: k,
                outlier_size_m: size,
                in_plane_normal: plane,
                ..ObservationSpec::defaults_for(0.3, seed)
            };
            let o = observe_arc(&s, 0.3, Vector3::zeros());
            let idx: Vec<usize> = (0..o.outlier.len()).filter(|&i| o.outlier[i]).collect();
            assert_eq!(idx.len(), k, "seed {seed}: {} outliers", idx.len());
            assert!(!o.outlier[0], "seed {seed}: the first point is an outlier");
            for (i, (p, q)) in o.points_m.iter().zip(&o.clean_m).enumerate() {
                let d = p - q;
                if !o.outlier[i] {
                    assert!(d.norm() == 0.0, "seed {seed}: inlier {i} moved by {:e} m", d.norm());
                    continue;
                }
                if plane.is_none() {
                    hits[i] += 1;
                }
                assert!((d.norm() - size).abs() < 1e-15, "seed {seed}: outlier {i} moved by {:e} m", d.norm());
                let t = Vector3::new((o.true_s_m[i] / r).sin(), 0.0, (o.true_s_m[i] / r).cos());
                let along = (d.dot(&t) / size).abs();
                assert!(along < angle_bound, "seed {seed}: outlier {i} has {along:.2e} of δ along the tangent");
                if plane.is_some() {
                    assert!(d.y == 0.0, "seed {seed}: an in-plane outlier leaves the camera plane");
                    // Normal to the rod in the plane: ±(ŷ × t) = ±(cos, 0, −sin).
                    signs[usize::from(d.dot(&Vector3::new(t.z, 0.0, -t.x)) > 0.0)] += 1;
                }
            }
        }
    }
    // Points are drawn evenly over 1..n: 200 × 3 picks over the 133 points after the first. A
    // χ² test of uniformity with 132 degrees of freedom, at its 1e-4 quantile (Wilson–Hilferty:
    // k (1 − 2/(9k) + z √(2/(9k)))³, one-sided z = 3.72).
    let (k_dof, picks): (f64, f64) = (132.0, 600.0);
    let mean = picks / 133.0;
    let chi2: f64 = hits[1..].iter().map(|&n| (n as f64 - mean).powi(2) / mean).sum();
    let q = 2.0 / (9.0 * k_dof);
    let bound = k_dof * (1.0 - q + 3.72 * q.sqrt()).powi(3);
    println!("counted outliers: χ² of the picks {chi2:.1} (bound {bound:.1}); in-plane signs {signs:?}");
    assert_eq!(hits[1..].iter().sum::<usize>(), 600);
    assert!(chi2 < bound, "outlier points are not spread evenly: χ² {chi2}, {hits:?}");
    // Both sides of the rod, each 300 ± 3.89 √150 of 600.
    assert!(signs.iter().all(|&n| (n as f64 - 300.0).abs() < Z_1E4 * 150f64.sqrt()), "sides {signs:?}");
}

#[test]
fn a_missing_tip_or_base_shortens_the_span_at_the_same_spacing() {
    let (l, n_p) = (0.3, 134);
    let h = l / (n_p - 1) as f64;
    for (a, b) in [(0.0, 0.04), (0.1, 0.0), (0.05, 0.2)] {
        for seed in 1..=20u64 {
            let s = ObservationSpec {
                missing_base_fraction: a,
                missing_tip_fraction: b,
                ..ObservationSpec::defaults_for(l, seed)
            };
            let o = observe_arc(&s, l, Vector3::zeros());
            // The nominal grid of the whole rod, i h, restricted to [a L, (1 − b) L] from a L.
            let want = (0..n_p).filter(|&i| a * l + i as f64 * h <= (1.0 - b) * l + 1e-12).count();
            assert_eq!(o.points_m.len(), want, "a = {a}, b = {b}");
            let (first, last) = (o.true_s_m[0], o.true_s_m[o.true_s_m.len() - 1]);
            assert!(first >= a * l && last <= (1.0 - b) * l, "a = {a}, b = {b}: span [{first}, {last}]");
            for (i, w) in o.nominal_s_m.windows(2).enumerate() {
                assert!((w[1] - w[0] - h).abs() < 1e-12, "a = {a}, b = {b}: nominal gap {i} is {}", w[1] - w[0]);
            }
            assert!(o.true_s_m.windows(2).all(|w| w[1] > w[0]));
        }
    }
    // The case: the last 4 % of 134 points: ⌊0.96 × 133⌋ + 1 = 128 points up to 288 mm.
    let s = ObservationSpec { missing_tip_fraction: 0.04, ..ObservationSpec::defaults_for(l, 1) };
    assert_eq!(s.observed_points(), 128);
}

#[test]
fn density_ratio_sets_the_ratio_of_the_spacings() {
    for r in [0.5, 3.0] {
        let s = ObservationSpec { density_ratio: r, arc_jitter_fraction: 0.0, ..ObservationSpec::defaults_for(0.3, 2) };
        let o = observe_arc(&s, 0.3, Vector3::zeros());
        assert_eq!(o.points_m.len(), 134, "the count stays");
        let gaps: Vec<f64> = o.true_s_m.windows(2).map(|w| w[1] - w[0]).collect();
        let (g0, g1) = (gaps[0], gaps[gaps.len() - 1]);
        println!("density ratio {r}: first gap {:.4} mm, last {:.4} mm", g0 * 1e3, g1 * 1e3);
        assert!((g1 / g0 - r).abs() < 1e-9 * r, "last/first spacing {} for r = {r}", g1 / g0);
        // Linear in between: constant second differences.
        let d2 = gaps.windows(2).map(|w| w[1] - w[0]).collect::<Vec<_>>();
        assert!(d2.iter().all(|d| (d - d2[0]).abs() < 1e-12), "the spacing is not linear");
        assert!(o.true_s_m[0] == 0.0 && (o.true_s_m[133] - 0.3).abs() < 1e-15, "the whole rod is covered");
        // With the default jitter the points stay ordered and on the rod.
        let j = observe_arc(&ObservationSpec { arc_jitter_fraction: 0.25, ..s }, 0.3, Vector3::zeros());
        assert!(j.true_s_m.windows(2).all(|w| w[1] > w[0]) && j.true_s_m.iter().all(|s| (0.0..=0.3).contains(s)));
    }
}

#[test]
fn scale_error_scales_about_the_base() {
    let base = Vector3::new(0.02, -0.01, 0.005);
    let (e, theta, offset) = (0.01, Vector3::new(0.0, 0.02, 0.0), Vector3::new(1e-3, 0.0, -1e-3));
    let s = ObservationSpec {
        noise_sd_m: 0.0,
        scale_error_fraction: e,
        base_rotation_rad: theta,
        base_offset_m: offset,
        ..ObservationSpec::defaults_for(0.2, 6)
    };
    let o = observe_arc(&s, 0.2, base);
    let rot = euler_xyz(theta);
    let worst = o
        .points_m
        .iter()
        .zip(&o.clean_m)
        .map(|(p, c)| (p - (rot * ((c - base) * (1.0 + e)) + base + offset)).norm())
        .fold(0.0, f64::max);
    assert!(worst < 1e-15, "points differ from R (1 + e)(x − p0) + p0 + Δ by {worst:e} m");
    // Distances between points grow by exactly 1 + e.
    let d = |v: &[Vector3<f64>], i: usize, j: usize| (v[i] - v[j]).norm();
    for (i, j) in [(0, 97), (10, 60)] {
        assert!((d(&o.points_m, i, j) / d(&o.clean_m, i, j) - (1.0 + e)).abs() < 1e-12);
    }
    assert!((s.base_rotation_angle_rad() - 0.02).abs() < 1e-15);
}

#[test]
fn bad_error_model_values_are_refused_naming_the_key() {
    let tmp = Scratch::in_suite("observation", "bad_error_models");
    let cases: &[(&str, &str)] = &[
        ("correlated_sd_m = 3e-5", "observation.correlation_length_m"),
        ("correlated_sd_m = 0.03\ncorrelation_length_m = 0.01", "observation.correlated_sd_m"),
        ("correlated_sd_m = -1e-5\ncorrelation_length_m = 0.01", "observation.correlated_sd_m"),
        ("outlier_count = 98", "observation.outlier_count"),
        ("outlier_count = 2\noutlier_size_m = 1.0", "observation.outlier_size_m"),
        ("outlier_count = -1", "outlier_count"),
        ("missing_tip_fraction = 1.2", "observation.missing_tip_fraction"),
        ("missing_tip_fraction = 0.5\nmissing_base_fraction = 0.49", "observation.missing_tip_fraction"),
        ("missing_base_fraction = nan", "observation.missing_base_fraction"),
        ("density_ratio = 0.0", "observation.density_ratio"),
        ("scale_error_fraction = 1.0", "observation.scale_error_fraction"),
    ];
    for (k, (line, key)) in cases.iter().enumerate() {
        let path = tmp.write(&format!("bad{k}.toml"), &format!("{WIRE}\n[observation]\n{line}\n"));
        let o = Command::new(env!("CARGO_BIN_EXE_rodload"))
            .args(["simulate", path.to_str().expect("utf-8"), "--no-plot", "--out"])
            .arg(tmp.path(&format!("out{k}")))
            .output()
            .expect("run rodload");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{line}: exit status; stderr:\n{stderr}");
        assert!(!stderr.contains("panicked"), "{line}: panicked:\n{stderr}");
        assert!(stderr.contains(key), "{line}: the message does not name {key}:\n{stderr}");
    }
}

#[test]
fn cli_error_models_reach_the_points_files_and_truth_json() {
    // Through `simulate`: 3 outliers of 1 mm flagged in points_truth.csv, the last 4 % of the
    // 0.2 m wire missing (⌊0.96 × 97⌋ + 1 = 94 points), every setting in truth.json.
    let tmp = Scratch::in_suite("observation", "cli_error_models");
    let text = format!(
        "{WIRE}\n[observation]\nseed = 4\nnoise_sd_m = 0.0\noutlier_count = 3\noutlier_size_m = 1e-3\n\
         missing_tip_fraction = 0.04\ncorrelated_sd_m = 0.0\ncorrelation_length_m = 0.01\n"
    );
    let path = tmp.write("errors.toml", &text);
    let out = tmp.path("errors");
    simulate(&path, &out, &[]);
    let obs = read_csv(&out.join("points.csv"), &["x_m", "y_m", "z_m"]);
    let truth = read_csv(&out.join("points_truth.csv"), &["nominal_s_m", "s_m", "x_m", "y_m", "z_m", "outlier"]);
    assert_eq!((obs.len(), truth.len()), (94, 94));
    assert!(truth.iter().all(|r| r[1] <= 0.96 * 0.2), "a point beyond the observed span");
    let flagged: Vec<usize> = (0..truth.len()).filter(|&i| truth[i][5] == 1.0).collect();
    assert_eq!(flagged.len(), 3, "{flagged:?}");
    for (i, (p, t)) in obs.iter().zip(&truth).enumerate() {
        let d = ((p[0] - t[2]).powi(2) + (p[1] - t[3]).powi(2) + (p[2] - t[4]).powi(2)).sqrt();
        let want = if flagged.contains(&i) { 1e-3 } else { 0.0 };
        assert!((d - want).abs() < 1e-12, "point {i}: moved {d:e} m, want {want:e} m (12-digit files)");
    }
    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("truth.json")).expect("truth.json")).expect("json");
    let o = &json["observation"];
    assert_eq!(o["outlier_count"], 3);
    assert_eq!(o["outliers"], 3);
    assert_eq!(o["points"], 98);
    assert_eq!(o["points_observed"], 94);
    assert_eq!(o["missing_tip_fraction"], 0.04);
    assert_eq!(o["outlier_size_m"], 1e-3);
    assert_eq!(o["density_ratio"], 1.0);
    assert_eq!(o["correlation_length_m"], 0.01);
}
