//! Issue 28, part 4: a known sensor noise (`estimate --noise-sd-m`). With 10–20 points the
//! noise estimated from the points' fourth differences carries a handful of degrees of freedom
//! (and, at a tenth of the rod's spacing, the shape's own fourth differences), so the count
//! test and the adequacy test lose their power: a robot's shape 3× the noise away from an
//! unloaded fit passes as adequate. Told the noise, the tests are χ² tests.
//! The references: the noise the observation was drawn with, and the untold estimate where
//! the points are many enough to estimate the noise well.

use std::path::Path;
use std::process::Command;

use rodload::scenario::Scenario;
use rodload::truth;
use rodload_estimate::{Estimator, Model, ObservedPoints};

fn scenario(rel: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(rel);
    Scenario::from_path(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The scenario's observation at `seed`: its points with the noise estimated, the same told
/// the noise they were drawn with, and that noise's sd \[m\].
fn observed(sc: &Scenario, gt: &truth::GroundTruth, seed: u64) -> (ObservedPoints, ObservedPoints, f64) {
    let mut spec = sc.observation;
    spec.seed = seed;
    let obs = truth::observe(sc, gt, &spec).expect("observes");
    let l = sc.rod.length_m;
    let untold = ObservedPoints::new(obs.points_m, l, "points").expect("points");
    let told = untold.clone().with_noise_sd_m(spec.noise_sd_m, l, "points").expect("told");
    (untold, told, spec.noise_sd_m)
}

/// Where the noise estimate is good (134 points of a paper case, 0.08 mm), telling the true
/// noise changes nothing that matters: the same count, the loads within 0.25 σ, their σ within
/// the estimate's own scatter (the ratio of the told to the estimated σ within 25 %).
#[test]
fn a_known_noise_agrees_with_a_good_estimate() {
    let sc = scenario("paper/table1_test01.toml");
    let gt = truth::solve(&sc).expect("solves");
    let estimator = Estimator::from_setup(sc.fit_setup(false).expect("setup"));
    for seed in 1..=3u64 {
        let (untold, told, sd) = observed(&sc, &gt, seed);
        let a = estimator.estimate_observed(untold, &Model::dirac()).expect("estimates");
        let b = estimator.estimate_observed(told, &Model::dirac()).expect("estimates");
        assert_eq!(a.terms, b.terms, "seed {seed}: the count");
        assert!((b.noise_rms_m - sd * 2f64.sqrt()).abs() < 1e-15, "the told noise is reported");
        for (la, lb) in a.loads.iter().zip(&b.loads) {
            let (sa, sb) = (la.s_sd_m.expect("σ_s"), lb.s_sd_m.expect("σ_s"));
            let (fa, fb) = (la.magnitude_sd_n.expect("σ_F"), lb.magnitude_sd_n.expect("σ_F"));
            eprintln!("seed {seed}: σ_s {sa:.2e} -> {sb:.2e}, σ_F {fa:.2e} -> {fb:.2e}");
            assert!((la.s_m - lb.s_m).abs() < 0.25 * sa, "seed {seed}: s {} vs {}", la.s_m, lb.s_m);
            assert!((la.magnitude_n - lb.magnitude_n).abs() < 0.25 * fa, "seed {seed}");
            assert!((sb / sa - 1.0).abs() < 0.25 && (fb / fa - 1.0).abs() < 0.25, "seed {seed}: σ ratio");
        }
    }
}

/// The first trial (a slack tendon, two hung weights of 0.1 and 0.05 N, 11 points,
/// 1 mm): estimated from the 11 points, the noise is taken for about 1.7 mm with 2–3 degrees
/// of freedom, and on some seeds the unloaded fit, 3–3.5× the true noise away, is called
/// adequate: no force. Told the noise, every seed finds a load and leaves an RMS within 1.7×
/// the noise's (P(χ²₁₉ > 22 × 1.7²) < 1e-6 for a correct model).
#[test]
fn a_known_noise_finds_the_loads_few_points_hide() {
    let sc = scenario("tendon/slack_two_weights.toml");
    let gt = truth::solve(&sc).expect("solves");
    let estimator = Estimator::from_setup(sc.fit_setup(false).expect("setup"));
    let mut untold_none = 0;
    for seed in 1..=6u64 {
        let (untold, told, sd) = observed(&sc, &gt, seed);
        let noise = untold.noise();
        // At most 2 × 0.38 × 0.95 × 7 of the 7 fourth differences of 11 points (noise.rs).
        assert!(noise.dof <= 5.06, "seed {seed}: {} dof from 11 points", noise.dof);
        let a = estimator.estimate_observed(untold, &Model::dirac()).expect("estimates");
        let b = estimator.estimate_observed(told.clone(), &Model::dirac()).expect("estimates");
        let true_rms_m = sd * 2f64.sqrt();
        eprintln!(
            "seed {seed}: untold {} loads, RMS {:.2} mm (noise taken for {:.2} mm, {:.1} dof), adequate {}; told {} loads, RMS {:.2} mm",
            a.terms,
            a.rms_m * 1e3,
            noise.rms_m() * 1e3,
            noise.dof,
            a.adequacy.consistent,
            b.terms,
            b.rms_m * 1e3
        );
        if a.terms == 0 {
            // The miss is the test's lack of power, not a fit that explains the data.
            untold_none += 1;
            assert!(a.rms_m > 2.0 * true_rms_m && a.adequacy.consistent, "seed {seed}");
        }
        assert!(b.terms >= 1, "seed {seed}: told the noise, no load found");
        assert!(b.rms_m < 1.7 * true_rms_m, "seed {seed}: told, the fit is {} mm off", b.rms_m * 1e3);
    }
    assert!(untold_none >= 1, "the untold estimate found a load on every seed: the case no longer shows the gap");
}

fn rodload(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rodload")).args(args).output().expect("run rodload")
}

/// Bad values get a message that names the flag's unit, and a non-zero exit.
#[test]
fn a_bad_known_noise_is_refused() {
    let dir = std::env::temp_dir().join(format!("rodload-known-noise-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("temp dir");
    let rod = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/tendon/slack_two_weights.toml");
    let points = dir.join("points.csv");
    let sigma = dir.join("sigma.csv");
    let mut csv = String::from("x_m,y_m,z_m\n");
    let mut with_sigma = String::from("x_m,y_m,z_m,sigma_m\n");
    for i in 0..11 {
        let z = 0.027 * i as f64;
        csv += &format!("0,{:.6},{z}\n", 1e-4 * (i * i) as f64);
        with_sigma += &format!("0,{:.6},{z},0.001\n", 1e-4 * (i * i) as f64);
    }
    std::fs::write(&points, csv).expect("write");
    std::fs::write(&sigma, with_sigma).expect("write");
    let (rod, points, sigma) = (rod.to_str().unwrap(), points.to_str().unwrap(), sigma.to_str().unwrap());
    for (file, value, says) in [
        (points, "1.0", "millimetres"),
        (points, "-1e-3", "positive"),
        (points, "NaN", "positive"),
        (sigma, "1e-3", "sigma_m"),
    ] {
        let flag = format!("--noise-sd-m={value}");
        let o = rodload(&["estimate", "--rod", rod, "--points", file, "--model", "dirac", &flag]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{value}: accepted");
        assert!(err.contains(says), "{value}: {err}");
        assert!(!err.contains("panicked"), "{err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The sweep's `tension_scale` scales the truth's tendons and the estimator's known ones alike,
/// and its `noise_known` tells the trial's estimator the observation's noise.
#[test]
fn the_sweep_axes_reach_the_truth_and_the_estimator() {
    let sc = scenario("tendon/one_straight.toml");
    let tau = sc.tendons[0].tension_n;
    let scaled = sc.clone().with_tension_scale(2.0).expect("scales");
    assert_eq!(scaled.tendons[0].tension_n, 2.0 * tau);
    assert_eq!(scaled.loads.tendons()[0].tension_n, 2.0 * tau, "the truth's");
    assert_eq!(scaled.fit_setup(false).expect("setup").known.tendons()[0].tension_n, 2.0 * tau, "the known");
    assert_eq!(scaled.loads.point_loads().len(), sc.loads.point_loads().len(), "the discs' weights kept");
    let gt = truth::solve(&scaled).expect("solves");
    let told = rodload::trial::Told { noise: true, base: Some(true), at_discs: false };
    let model = rodload::trial::TrialModel::Dirac { rule: rodload::trial::DEFAULT_COUNT_RULE, max_forces: 6 };
    let t = rodload::trial::run_told(&scaled, &gt, &gt.observation, &model, told).expect("runs");
    assert_eq!(t.problem.observed.known_noise_sd_m(), Some(scaled.observation.noise_sd_m));
    assert!(t.problem.base_known);
    assert!(t.truth_normal_n[0].is_some_and(|n| n > 0.0 && n <= t.truth[0].force_n.norm()));
}
