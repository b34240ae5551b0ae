//! Model selection, adequacy and the known base pose (issue 15), against independent
//! references: the true number of loads of forward-model scenarios, the best of many random
//! starts, and the true load of a scenario whose clamp is known.

use std::path::Path;

use rand::{RngExt, SeedableRng};
use rodload::estimate::dirac::{self, CountRule, ForceGuess};
use rodload::estimate::problem::FitProblem;
use rodload::estimate::selection::DEFAULT_ALPHA;
use rodload::estimate::solver::LmOptions;
use rodload::metrics;
use rodload::scenario::Scenario;
use rodload::trial;
use rodload::truth::{self, GroundTruth};

fn scenario(rel: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(rel);
    Scenario::from_path(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The fit problem of one noise draw of `sc` (the trial's: keep-out 5% of L, RK4 100 steps).
fn problem(sc: &Scenario, gt: &GroundTruth, seed: u64) -> FitProblem {
    let mut spec = sc.observation;
    spec.seed = seed;
    let obs = truth::observe(sc, gt, &spec).expect("observes");
    trial::fit_problem(sc, &obs).expect("problem")
}

fn select(p: &FitProblem) -> dirac::Sequential {
    dirac::select(p, CountRule::FTest { alpha: DEFAULT_ALPHA }, 6, &LmOptions::default()).expect("selects")
}

/// Issue 15 target: single loads ≥ 95% right (no spurious forces), double loads 100%, on the
/// paper's 24 cases with 2 noise draws each. Every selected fit is also adequate.
#[test]
fn issue_15_f_test_counts_the_paper_loads() {
    let mut single = (0, 0);
    for t in 1..=18 {
        let sc = scenario(&format!("paper/table1_test{t:02}.toml"));
        let gt = truth::solve(&sc).expect("solves");
        for seed in 1..=2 {
            let seq = select(&problem(&sc, &gt, seed));
            single.1 += 1;
            single.0 += usize::from(seq.fit.forces.len() == 1);
            assert!(seq.reached, "test {t} seed {seed}: the rule did not finish");
        }
    }
    assert!(single.0 as f64 >= 0.95 * single.1 as f64, "single loads right {} of {}", single.0, single.1);
    for t in 1..=6 {
        let sc = scenario(&format!("paper/table2_test{t}.toml"));
        let gt = truth::solve(&sc).expect("solves");
        for seed in 1..=2 {
            let p = problem(&sc, &gt, seed);
            let seq = select(&p);
            let counts: Vec<usize> = seq.stages.iter().map(|s| s.terms).collect();
            assert_eq!(seq.fit.forces.len(), 2, "double {t} seed {seed}: stages {counts:?}");
            let a = seq.fit.report.evaluation.adequacy(&p.observed.noise(), seq.fit.layout.globals_len() as f64);
            assert!(a.consistent, "double {t} seed {seed}: {a:?}");
            // The JSON contract: one selected stage, the stage before it significant.
            assert_eq!(seq.stages.iter().filter(|s| s.selected).count(), 1);
            let sel = seq.stages.iter().position(|s| s.selected).expect("selected");
            assert!(seq.stages[sel].p_value.expect("tested") < DEFAULT_ALPHA);
        }
    }
}

/// The adequacy test rejects a fit with too few forces (one force on a double load leaves a
/// residual many times the noise) and accepts the fit at the true count.
#[test]
fn issue_15_adequacy_rejects_too_few_forces() {
    let sc = scenario("paper/table2_test4.toml");
    let gt = truth::solve(&sc).expect("solves");
    let p = problem(&sc, &gt, 1);
    let opts = LmOptions::default();
    let adequacy = |n: usize| {
        let fit = dirac::fit_n(&p, n, 0.0, &opts).expect("fits");
        fit.report.evaluation.adequacy(&p.observed.noise(), fit.layout.globals_len() as f64)
    };
    let one = adequacy(1);
    assert!(!one.consistent && one.rms_over_noise > 1.5, "one force on a double: {one:?}");
    let two = adequacy(2);
    assert!(two.consistent, "two forces on a double: {two:?}");
}

/// At the true count, the fit reaches the least-squares optimum: its RMS is within 0.5% of the
/// best of 16 random starts (locations uniform on [keep-out, L], zero magnitudes).
#[test]
fn issue_15_fit_at_the_true_count_is_the_best_of_random_starts() {
    let opts = LmOptions::default();
    for (rel, n) in
        [("paper/table2_test3.toml", 2), ("paper/table1_test05.toml", 1), ("stress/stress02_triple.toml", 3)]
    {
        let sc = scenario(rel);
        let gt = truth::solve(&sc).expect("solves");
        let p = problem(&sc, &gt, 1);
        let fit = dirac::fit_n(&p, n, 0.0, &opts).expect("fits");
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(15);
        let l = sc.rod.length_m;
        let starts: Vec<Vec<ForceGuess>> =
            (0..16).map(|_| (0..n).map(|_| (rng.random_range(p.keep_out_m..l), 0.0, 0.0)).collect()).collect();
        let best = dirac::fit_from_starts(&p, n, &starts, &opts).expect("random starts fit");
        println!("{rel}: fit {:.4e} m, best of random starts {:.4e} m", fit.rms_m(), best.rms_m());
        assert!(fit.rms_m() <= 1.005 * best.rms_m(), "{rel}: {:.4e} vs {:.4e}", fit.rms_m(), best.rms_m());
    }
}

/// Issue 15 target: with the clamp's pose known (the paper's calibrated fixture), single loads
/// within 0.5 mm and 0.6% (mean over cases; the Cramér–Rao bound is 0.37 mm and 0.38%), on the
/// paper's 18 single-load cases, two noise draws each; double-load resultants within 0.7%.
#[test]
fn issue_15_known_base_reaches_the_bound_on_single_loads() {
    let (mut loc, mut mag, mut n) = (0.0, 0.0, 0.0);
    for (t, seed) in (1..=18).flat_map(|t| (1..=2).map(move |s| (t, s))) {
        let mut sc = scenario(&format!("paper/table1_test{t:02}.toml"));
        sc.base_known = true;
        let gt = truth::solve(&sc).expect("solves");
        let p = problem(&sc, &gt, seed);
        assert!(p.base_known);
        let seq = select(&p);
        let est: Vec<metrics::PointForce> =
            seq.fit.forces.iter().map(|f| metrics::PointForce { s_m: f.s_m, force_n: f.force_n }).collect();
        let truth = trial::truth_forces(&gt);
        assert_eq!(est.len(), 1, "test {t}: {} forces", est.len());
        loc += (est[0].s_m - truth[0].s_m).abs();
        mag += (est[0].force_n.norm() - truth[0].force_n.norm()).abs() / truth[0].force_n.norm();
        n += 1.0;
    }
    let (loc, mag) = (loc / n, mag / n);
    println!("known base: mean location error {:.3} mm, magnitude {:.2}%", loc * 1e3, mag * 100.0);
    assert!(loc <= 0.5e-3 && mag <= 0.006, "location {loc:.2e} m, magnitude {mag:.4}");
    // Double loads: the resultant within 0.7% (the bound: 0.38%).
    let (mut res, mut m) = (0.0, 0.0);
    for (t, seed) in (1..=6).flat_map(|t| (1..=2).map(move |s| (t, s))) {
        let mut sc = scenario(&format!("paper/table2_test{t}.toml"));
        sc.base_known = true;
        let gt = truth::solve(&sc).expect("solves");
        let seq = select(&problem(&sc, &gt, seed));
        let total: nalgebra::Vector3<f64> = seq.fit.forces.iter().map(|f| f.force_n).sum();
        let true_total: nalgebra::Vector3<f64> = trial::truth_forces(&gt).iter().map(|f| f.force_n).sum();
        res += (total - true_total).norm() / true_total.norm();
        m += 1.0;
    }
    println!("known base: double-load resultant error {:.2}%", 100.0 * res / m);
    assert!(res / m <= 0.007, "resultant {:.4}", res / m);
}

/// Issue 15: the reported 1-σ uncertainties cover. Over 40 noise draws of two stress cases at
/// their true count, |error| ≤ 2σ must hold in 90–98% of the draws (the normal value is 95.4%;
/// the band is the issue's target) for the location and magnitude of every load
/// and for the resultant, pooled per quantity over the loads.
#[test]
fn issue_15_uncertainties_cover_at_the_optimum() {
    use rodload::estimate::conditioning::FitUncertainty;
    let opts = LmOptions::default();
    let (mut inside, mut total) = ([0usize; 3], [0usize; 3]);
    for rel in ["stress/stress17_3d_double.toml", "stress/stress20_noise025.toml"] {
        let sc = scenario(rel);
        let gt = truth::solve(&sc).expect("solves");
        let truth = trial::truth_forces(&gt);
        let true_total: nalgebra::Vector3<f64> = truth.iter().map(|f| f.force_n).sum();
        for seed in 1..=40 {
            let p = problem(&sc, &gt, seed);
            let fit = dirac::fit_n(&p, truth.len(), 0.0, &opts).expect("fits");
            let u = FitUncertainty::dirac(&p, &fit).expect("uncertainty");
            for (k, (f, t)) in fit.forces.iter().zip(&truth).enumerate() {
                let ul = &u.loads[k];
                if let Some(sd) = ul.s_sd_m {
                    total[0] += 1;
                    inside[0] += usize::from((f.s_m - t.s_m).abs() <= 2.0 * sd);
                }
                total[1] += 1;
                inside[1] += usize::from((f.force_n.norm() - t.force_n.norm()).abs() <= 2.0 * ul.magnitude_sd_n);
            }
            let n0 = fit.report.evaluation.z.fixed_rows::<3>(0).norm();
            total[2] += 1;
            inside[2] += usize::from((n0 - true_total.norm()).abs() <= 2.0 * u.resultant_sd_n.expect("sd"));
        }
    }
    for (name, (i, t)) in ["location", "magnitude", "resultant"].iter().zip(inside.iter().zip(&total)) {
        let frac = *i as f64 / *t as f64;
        println!("{name}: |error| <= 2 sd in {i} of {t} ({:.1}%)", 100.0 * frac);
        assert!((0.90..=0.98).contains(&frac), "{name}: {:.1}%", 100.0 * frac);
    }
}

/// Issue 15/17: fewer points than unknowns is a clear error, never a panic (it was an index out
/// of bounds in the solver below 45 points at N = 21); the default order is lowered to what the
/// points support, and that fit explains the data.
#[test]
fn issue_15_few_points_lower_the_order_or_refuse() {
    use rodload::estimate::fourier;
    let sc = scenario("stress/stress19_30points.toml");
    let gt = truth::solve(&sc).expect("solves");
    let p = problem(&sc, &gt, 1);
    assert_eq!(p.observed.len(), 30);
    let opts = LmOptions::default();
    let err = fourier::fit(&p, &rodload::estimate::problem::FourierWeights::NONE, 21, &opts)
        .expect_err("21 needs 91 unknowns");
    assert!(err.to_string().contains("use 11 or fewer"), "{err}");
    assert!(rodload::error::cli_text(&err).contains("use --terms 11 or fewer"), "{err}");
    let n = fourier::default_order(&p);
    assert_eq!(n, 11, "N ≤ (0.9 × 60 − 7) / 4");
    let fit = fourier::fit(&p, &rodload::estimate::problem::FourierWeights::NONE, n, &opts).expect("fits");
    let a = fit.report.evaluation.adequacy(&p.observed.noise(), fit.layout.globals_len() as f64);
    assert!(a.consistent, "{a:?}");
    let err = dirac::fit_n(&p, 17, 0.0, &opts).expect_err("17 forces need 56 unknowns");
    assert!(err.to_string().contains("use 16 or fewer"), "{err}");
    assert!(rodload::error::cli_text(&err).contains("use --terms 16 or fewer"), "{err}");
}

/// Issue 15 regression: on Table I test 3, noise seed 4, the F-test alone accepted a second force
/// of 20 ± 29 N next to the clamp (the RSS fell from 102.8 to 99.4 µm², p = 0.008), and the
/// resultant was 17 N off. The Wald condition (every force distinguishable from zero at α)
/// keeps the single load.
#[test]
fn issue_15_no_meaningless_force_next_to_the_clamp() {
    for (t, seed) in [(3, 4), (4, 4)] {
        let sc = scenario(&format!("paper/table1_test{t:02}.toml"));
        let gt = truth::solve(&sc).expect("solves");
        let seq = select(&problem(&sc, &gt, seed));
        assert_eq!(seq.fit.forces.len(), 1, "test {t} seed {seed}: {:?}", seq.stages);
    }
}

/// Issue 17 item 3: points in another rigid frame (the rod along +x, shifted, while the rod file
/// puts the clamp at the origin along +z) give the same loads: the fitted base starts from the
/// data when they contradict the rod file.
#[test]
fn issue_17_any_rigid_frame_gives_the_same_loads() {
    use nalgebra::{Rotation3, Vector3};
    let sc = scenario("paper/table1_test10.toml");
    let gt = truth::solve(&sc).expect("solves");
    let p = problem(&sc, &gt, 1);
    let rot = Rotation3::from_axis_angle(&Vector3::y_axis(), std::f64::consts::FRAC_PI_2)
        * Rotation3::from_axis_angle(&Vector3::z_axis(), 0.7);
    let shift = Vector3::new(0.05, -0.02, 0.01);
    let mut q = p.clone();
    let moved: Vec<Vector3<f64>> = p.observed.points_m.iter().map(|x| rot * x + shift).collect();
    q.observed = rodload::estimate::observed::ObservedPoints::new(moved, sc.rod.length_m, "moved").expect("points");
    let (a, b) = (select(&p), select(&q));
    assert!(b.fit.report.termination.converged(), "{:?}", b.fit.report.termination);
    assert_eq!(a.fit.forces.len(), b.fit.forces.len());
    for (fa, fb) in a.fit.forces.iter().zip(&b.fit.forces) {
        assert!((fa.s_m - fb.s_m).abs() < 1e-6, "{} vs {}", fa.s_m, fb.s_m);
        assert!((fa.force_n.norm() - fb.force_n.norm()).abs() < 1e-6 * fa.force_n.norm());
    }
}

/// Issue 18's rule: the estimator (crates/rodload-estimate) takes a `FitSetup` built by the app
/// and never names the scenario, the truth, the contact solver, the observation model or the
/// trials. The crate graph makes the compiler check it (tests/architecture.rs guards the graph);
/// this reads the source for the names as well.
#[test]
fn estimator_does_not_see_the_truth() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("crates/rodload-estimate/src");
    let forbidden = [
        "crate::scenario",
        "crate::truth",
        "crate::contact",
        "crate::observe",
        "crate::trial",
        "crate::engine",
        "rodload_contact",
        "rodload::",
    ];
    let mut checked = 0;
    for entry in std::fs::read_dir(&dir).expect("crates/rodload-estimate/src") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|x| x == "rs") {
            let text = std::fs::read_to_string(&path).expect("source");
            for f in forbidden {
                assert!(!text.contains(f), "{} names {f}", path.display());
            }
            checked += 1;
        }
    }
    assert!(checked >= 8, "only {checked} files read");
}

/// The F-test's false-alarm rate, the location search included: on a single load, a second
/// force is added in at most α = 1 % of noise draws. Over 100 draws of Table I test 10 the
/// count of spurious forces is Binomial(100, ≤ 0.01); the test fails at 6 or more
/// (P = 5e-4 at the nominal rate). Measured: 0 of 200 (tests 10 and 3, 100 draws each).
#[test]
fn f_test_false_alarm_rate_is_at_most_alpha() {
    let sc = scenario("paper/table1_test10.toml");
    let gt = truth::solve(&sc).expect("solves");
    let spurious = (1001..=1100).filter(|&seed| select(&problem(&sc, &gt, seed)).fit.forces.len() > 1).count();
    assert!(spurious < 6, "{spurious} of 100 noise draws gained a spurious force at alpha = 1%");
}
