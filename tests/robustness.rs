//! Issue 24: the default estimate (sliding Dirac, the F-test at 1 %) on data that break its
//! own assumption of iid noise on evenly spread points: smooth (correlated) error, outliers, a
//! missing tip, an uneven density, a large deflection, and a known base in another frame.
//! The observations come from the harness's error models (src/observe.rs); the seeds (301–)
//! are disjoint from those the estimator was developed on (1, 101–102 of a separate
//! generator). Each check is against the truth of the forward solve.

use std::path::Path;

use rodload::observe::ObservationSpec;
use rodload::scenario::Scenario;
use rodload::trial::{self, Trial, TrialModel};
use rodload::truth;

fn scenario(dir: &str, name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(dir).join(format!("{name}.toml"));
    Scenario::from_path(&path).expect("scenario")
}

/// The default estimate of `name` observed with `tweak` applied to its observation settings.
fn estimate(dir: &str, name: &str, seed: u64, tweak: impl Fn(&mut ObservationSpec)) -> Trial {
    let mut sc = scenario(dir, name);
    sc.observation.seed = seed;
    tweak(&mut sc.observation);
    let gt = truth::solve(&sc).expect("forward solve");
    let model = TrialModel::Dirac { rule: trial::DEFAULT_COUNT_RULE, max_forces: 6 };
    trial::run(&sc, &gt, &gt.observation, &model).expect("estimate")
}

/// The smooth error: 0.03 mm RMS with a correlation of 4 point spacings, plus 0.01 mm
/// iid.
fn smooth(o: &mut ObservationSpec, spacing_m: f64) {
    o.noise_sd_m = 1e-5;
    o.correlated_sd_m = 3e-5;
    o.correlation_length_m = 4.0 * spacing_m;
}

/// Count right, and the largest location error \[m\], relative magnitude error, and the largest
/// estimated load over the largest true one.
fn score(t: &Trial) -> (bool, f64, f64, f64) {
    let right = t.estimate.len() == t.truth.len();
    let big = t.truth.iter().map(|f| f.force_n.norm()).fold(0.0, f64::max);
    let ratio = t.estimate.iter().map(|f| f.force_n.norm()).fold(0.0, f64::max) / big;
    if !right {
        return (false, f64::INFINITY, f64::INFINITY, ratio);
    }
    let (mut loc, mut mag) = (0.0f64, 0.0f64);
    for (e, g) in t.estimate.iter().zip(&t.truth) {
        loc = loc.max((e.s_m - g.s_m).abs());
        mag = mag.max((e.force_n.norm() - g.force_n.norm()).abs() / g.force_n.norm());
    }
    (right, loc, mag, ratio)
}

/// Smooth error: before issue 24 the count test added 2–6 forces on every paper case, with
/// loads of 7–13 N by the clamp. Now each added force is tested against the residuals'
/// correlated noise. Singles and a double; at most one count wrong of the six (the target is
/// 17/18 and 5/6), no load above 3 × the largest true one, locations within 3 mm.
#[test]
fn smooth_error_keeps_the_count() {
    let cases = [
        ("table1_test02", 0.2 / 97.0),
        ("table1_test06", 0.2 / 97.0),
        ("table1_test11", 0.3 / 133.0),
        ("table1_test15", 0.3 / 133.0),
        ("table2_test2", 0.2 / 97.0),
        ("table2_test4", 0.3 / 133.0),
    ];
    let mut wrong = 0;
    for (name, h) in cases {
        let t = estimate("paper", name, 301, |o| smooth(o, h));
        let (right, loc, mag, ratio) = score(&t);
        println!(
            "{name}: {} forces (true {}), location {:.2} mm, magnitude {:.2} %, max load / true {ratio:.2}",
            t.estimate.len(),
            t.truth.len(),
            loc * 1e3,
            mag * 100.0
        );
        assert!(ratio < 3.0, "{name}: a load {ratio:.1} × the largest true one");
        if right {
            assert!(loc < 3e-3, "{name}: location error {loc} m");
        } else {
            wrong += 1;
        }
    }
    assert!(wrong <= 1, "{wrong} of 6 counts wrong under smooth error");
}

/// Three outliers of 1 mm: each is dropped before the fit (at most one good point with them,
/// the test's false-alarm rate is 1 %), and the count and location stay right.
#[test]
fn outliers_are_dropped_and_reported() {
    for name in ["table1_test04", "table2_test6"] {
        let t = estimate("paper", name, 302, |o| {
            o.noise_sd_m = 5e-5;
            o.outlier_count = 3;
            o.outlier_size_m = 1e-3;
        });
        let mut sc = scenario("paper", name);
        sc.observation.seed = 302;
        sc.observation.noise_sd_m = 5e-5;
        sc.observation.outlier_count = 3;
        sc.observation.outlier_size_m = 1e-3;
        let gt = truth::solve(&sc).expect("forward solve");
        let injected: Vec<usize> = (0..gt.observation.outlier.len()).filter(|&i| gt.observation.outlier[i]).collect();
        let dropped = t.problem.observed.dropped();
        println!("{name}: outliers at rows {injected:?}, dropped {dropped:?}");
        assert_eq!(injected.len(), 3);
        assert!(injected.iter().all(|i| dropped.contains(i)), "{name}: dropped {dropped:?}, outliers {injected:?}");
        assert!(dropped.len() <= 4, "{name}: {} dropped", dropped.len());
        let (right, loc, _, _) = score(&t);
        assert!(right && loc < 1.5e-3, "{name}: count right {right}, location error {loc} m");
    }
}

/// The last 4 % of the arc missing: the points' nominal arc lengths cover what they span
/// (before issue 24 they were spread over the whole rod, and the magnitude was 22 % off).
#[test]
fn a_missing_tip_costs_only_its_information() {
    for name in ["table1_test08", "table1_test12"] {
        let t = estimate("paper", name, 303, |o| {
            o.noise_sd_m = 5e-5;
            o.missing_tip_fraction = 0.04;
        });
        let covered = t.problem.observed.covered_m().expect("a missing tip is seen");
        let l = t.problem.rod.length_m;
        assert!((covered - 0.96 * l).abs() < 0.01 * l, "{name}: covered {covered} m of {l}");
        let (right, loc, mag, _) = score(&t);
        println!("{name}: location {:.2} mm, magnitude {:.2} %", loc * 1e3, mag * 100.0);
        assert!(right && mag < 0.03, "{name}: count right {right}, magnitude error {mag}");
    }
}

/// Points denser at the tip (spacing ratio 2): their nominal arc lengths come from their
/// chords (before, 861 N at 20 mm for 4.17 N at 67 mm on Table I test 1).
#[test]
fn an_uneven_density_takes_its_arc_lengths_from_the_chords() {
    for name in ["table1_test01", "table2_test5"] {
        let t = estimate("paper", name, 304, |o| {
            o.noise_sd_m = 5e-5;
            o.density_ratio = 2.0;
        });
        assert!(t.problem.observed.is_uneven(), "{name}: the uneven spacing is not seen");
        let (right, loc, mag, _) = score(&t);
        println!("{name}: location {:.2} mm, magnitude {:.2} %", loc * 1e3, mag * 100.0);
        assert!(right && loc < 3e-3 && mag < 0.05, "{name}: count right {right}, location {loc} m, magnitude {mag}");
    }
}

/// The large deflection (0.25 m × 1 mm steel, 3 N at 200 mm): one load within 2 % and
/// 2 mm (before: two loads of 4.5 and 7.5 N, as the one-force search ended worse than the
/// unloaded fit).
#[test]
fn a_large_deflection_finds_its_one_load() {
    let t = estimate("stress", "stress23_large_deflection", 305, |_| {});
    let (right, loc, mag, _) = score(&t);
    println!("stress23: {} forces, location {:.2} mm, magnitude {:.2} %", t.estimate.len(), loc * 1e3, mag * 100.0);
    assert!(right && loc < 2e-3 && mag < 0.02, "count right {right}, location {loc} m, magnitude {mag}");
}

/// A known base that the points contradict (they are 54 mm off the clamp) is refused before
/// any fit, with the fix named.
#[test]
fn a_contradicted_known_base_is_refused() {
    let mut sc = scenario("paper", "table1_test01");
    sc.observation.seed = 306;
    let gt = truth::solve(&sc).expect("forward solve");
    let mut obs = gt.observation.clone();
    for p in &mut obs.points_m {
        p.x += 0.05;
        p.z += 0.02;
    }
    let mut problem = trial::fit_problem(&sc, &obs).expect("problem");
    assert!(problem.check_known_base().is_ok(), "a fitted base is not checked");
    problem.base_known = true;
    let e = problem.check_known_base().expect_err("refused").to_string();
    assert!(e.contains("another frame") && e.contains("Fit the base"), "{e}");
    let mut ok = trial::fit_problem(&sc, &gt.observation).expect("problem");
    ok.base_known = true;
    assert!(ok.check_known_base().is_ok(), "the right frame is accepted");
}

/// ±2σ coverage of the location and the base force (resultant) under the smooth error,
/// with the sandwich covariance (conditioning::CorrelatedSandwich): singles and a double, 12
/// seeds each. The target is 85–98 %; the assertion is the binomial rule at a 1e-3
/// false-alarm rate for a true coverage of 90 % over these draws.
#[test]
fn smooth_error_sigma_covers() {
    let cases = [
        ("table1_test03", 0.2 / 97.0),
        ("table1_test10", 0.3 / 133.0),
        ("table1_test16", 0.3 / 133.0),
        ("table2_test6", 0.3 / 133.0),
    ];
    let (mut loc_in, mut loc_n, mut res_in, mut res_n) = (0usize, 0usize, 0usize, 0usize);
    for (name, h) in cases {
        for seed in 0..12 {
            let t = estimate("paper", name, 400 + seed, |o| smooth(o, h));
            if t.estimate.len() != t.truth.len() || t.uncertainties.len() != t.estimate.len() {
                continue;
            }
            for (u, g) in t.uncertainties.iter().zip(&t.truth) {
                if let Some(sd) = u.s_sd_m {
                    loc_n += 1;
                    loc_in += usize::from((u.s_m - g.s_m).abs() <= 2.0 * sd);
                }
            }
            if let Some(sd) = t.resultant_sd_n {
                res_n += 1;
                let err = t.resultant_n.norm() - t.true_resultant_n.norm();
                res_in += usize::from(err.abs() <= 2.0 * sd);
            }
        }
    }
    let pct = |a: usize, n: usize| 100.0 * a as f64 / n.max(1) as f64;
    println!(
        "coverage: location {loc_in}/{loc_n} ({:.1} %), resultant {res_in}/{res_n} ({:.1} %)",
        pct(loc_in, loc_n),
        pct(res_in, res_n)
    );
    // Binomial(n, 0.9): P(X < 0.9 n − 3.1 √(0.09 n)) ≈ 1e-3.
    let floor = |n: usize| 0.9 * n as f64 - 3.1 * (0.09 * n as f64).sqrt();
    assert!(loc_in as f64 >= floor(loc_n), "location coverage {loc_in}/{loc_n}");
    assert!(res_in as f64 >= floor(res_n), "resultant coverage {res_in}/{res_n}");
}

/// Points from photographs by the paper's sliding window (render → extract, the photographed
/// Table I scenarios with `method = "window"`): its first centroid lies half a window past the
/// clamp, and its error is smooth along the rod. The extraction's arc lengths are told to the
/// estimator (so the loads are placed from the clamp, not from the first point: 2.1 mm of
/// location error and 4.1 % of magnitude before), and a force the shape does not determine in
/// a fit that does not explain the data is not counted (the Wald guard of the sequential
/// procedure). The cases and seeds are those the count went wrong on before the guard, at
/// held-out seeds (4, 6; development was on seeds 1–3): issue 24's targets for photographs,
/// every count right here, mean location ≤ 2.5 mm, mean magnitude ≤ 2.5 %.
#[test]
fn window_photographs_keep_the_count() {
    let cases =
        [("table1_test03", 4), ("table1_test03", 6), ("table1_test08", 4), ("table1_test14", 4), ("table1_test17", 6)];
    let (mut loc_sum, mut mag_sum) = (0.0, 0.0);
    for (name, seed) in cases {
        let mut sc = scenario("paper/photographed", name);
        sc.observation.seed = seed;
        for c in &mut sc.cameras {
            c.method = rodload::camera::Method::Window;
        }
        let gt = truth::solve(&sc).expect("forward solve");
        let obs = rodload::render::observe_scenario(&sc, &gt, &sc.observation).expect("photograph");
        let model = TrialModel::Dirac { rule: trial::DEFAULT_COUNT_RULE, max_forces: 6 };
        let t = trial::run(&sc, &gt, &obs, &model).expect("estimate");
        let (right, loc, mag, ratio) = score(&t);
        println!(
            "{name} seed {seed}: {} forces, location {:.2} mm, magnitude {:.2} %",
            t.estimate.len(),
            loc * 1e3,
            mag * 100.0
        );
        assert!(right, "{name} seed {seed}: {} forces", t.estimate.len());
        assert!(ratio < 3.0, "{name}: a load {ratio:.1} × the largest true one");
        loc_sum += loc;
        mag_sum += mag;
    }
    let n = cases.len() as f64;
    assert!(loc_sum / n <= 2.5e-3, "mean location error {:.2} mm", loc_sum / n * 1e3);
    assert!(mag_sum / n <= 0.025, "mean magnitude error {:.2} %", mag_sum / n * 100.0);
}
