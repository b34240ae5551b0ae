//! The fit's step count (`--steps auto`, `crates/rodload-estimate/src/steps.rs`): the coarsest
//! RK4 count whose discretisation error ‖δ‖₂ is at most 1 % of the noise σ, measured by step
//! splitting. The references: a far finer integration (64 × the steps) of the same fit, and the
//! estimate fitted with that fine integration throughout.

use std::path::Path;

use rodload::scenario::Scenario;
use rodload::truth;
use rodload_estimate::rod::Method;
use rodload_estimate::steps::{self, Steps};
use rodload_estimate::{Estimator, Model, ObservedPoints, REPORTED_PEAKS, pipeline};

fn scenario(rel: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(rel);
    Scenario::from_path(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The scenario's points at `seed` with observation noise `noise_sd_m` \[m\].
fn points(sc: &Scenario, gt: &truth::GroundTruth, seed: u64, noise_sd_m: f64) -> ObservedPoints {
    let mut spec = sc.observation;
    spec.seed = seed;
    spec.noise_sd_m = noise_sd_m;
    let obs = truth::observe(sc, gt, &spec).expect("observes");
    ObservedPoints::new(obs.points_m, sc.rod.length_m, "points").expect("points")
}

/// The step-splitting estimate of the error is the error: at the 25 steps of the 11-point
/// tendon case it agrees with ‖r(h) − r(h/64)‖₂ at the same parameters to 10 %.
#[test]
fn the_error_estimate_agrees_with_a_far_finer_integration() {
    let sc = scenario("tendon/one_straight.toml");
    let gt = truth::solve(&sc).expect("solves");
    let estimator = Estimator::from_setup(sc.fit_setup(false).expect("setup")).steps(25).expect("steps");
    let problem = estimator.problem(points(&sc, &gt, 1, sc.observation.noise_sd_m)).expect("problem");
    let outcome = pipeline::estimate(&problem, &Model::dirac(), &Default::default(), REPORTED_PEAKS).expect("fits");
    let estimated = steps::discretisation_error_m(&problem, &outcome.estimate).expect("the finer integration");
    let (layout, params, ev) = outcome.estimate.solution();
    let mut fine = problem.clone();
    fine.method = Method::rk4_steps(sc.rod.length_m, 25).refined(64);
    let reference = fine.evaluate(layout, params, Some(ev.z), false).expect("evaluates");
    let actual: f64 =
        ev.residuals.iter().zip(&reference.residuals).map(|(a, b)| (a - b).norm_squared()).sum::<f64>().sqrt();
    eprintln!("estimated {estimated:.3e} m, actual {actual:.3e} m");
    assert!(actual > 0.0 && (estimated / actual - 1.0).abs() < 0.1, "estimated {estimated:e} vs actual {actual:e}");
}

/// With 11 points and 1 mm of noise, `auto` stays at its 25 steps (the error is ~1 % of its
/// bound), and its loads equal those of a fit integrated 16 times finer to 1 % of their σ,
/// as the rule promises.
#[test]
fn auto_steps_cost_nothing_in_accuracy_on_a_robots_points() {
    let sc = scenario("tendon/one_straight.toml");
    let gt = truth::solve(&sc).expect("solves");
    let setup = sc.fit_setup(false).expect("setup");
    for seed in 1..=3u64 {
        let observed = points(&sc, &gt, seed, sc.observation.noise_sd_m);
        let auto =
            Estimator::from_setup(setup.clone()).estimate_observed(observed.clone(), &Model::dirac()).expect("fits");
        let fine = Estimator::from_setup(setup.clone())
            .steps(400)
            .expect("steps")
            .estimate_observed(observed, &Model::dirac());
        let fine = fine.expect("fits");
        let i = auto.integration.expect("reported");
        assert_eq!((i.rule, i.steps, i.split, i.refits), ("auto", 25, 1, 0), "seed {seed}");
        assert!(i.within_bound && i.discretisation_error_m.is_some_and(|e| e < 0.1 * i.bound_m), "seed {seed}: {i:?}");
        assert_eq!(auto.loads.len(), fine.loads.len(), "seed {seed}: the count");
        for (a, b) in auto.loads.iter().zip(&fine.loads) {
            let (ss, fs) = (b.s_sd_m.expect("σ_s"), b.magnitude_sd_n.expect("σ_F"));
            assert!((a.s_m - b.s_m).abs() < 0.01 * ss, "seed {seed}: s {} vs {} (σ {ss})", a.s_m, b.s_m);
            assert!((a.magnitude_n - b.magnitude_n).abs() < 0.01 * fs, "seed {seed}: F (σ {fs})");
        }
    }
}

/// A precise sensor (1 µm, told with `noise_sd_m`) asks for ‖δ‖₂ ≤ 10 nm, and 25 steps are then
/// too coarse: `auto` splits the steps by the O(h⁴) law and ends within the bound.
#[test]
fn auto_refines_where_the_bound_fails() {
    let sc = scenario("tendon/one_straight.toml");
    let gt = truth::solve(&sc).expect("solves");
    let estimator = Estimator::from_setup(sc.fit_setup(false).expect("setup"));
    let precise = || points(&sc, &gt, 1, 1e-6).with_noise_sd_m(1e-6, sc.rod.length_m, "points").expect("told");
    let est = estimator.estimate_observed(precise(), &Model::dirac()).expect("fits");
    let i = est.integration.expect("reported");
    eprintln!("{i:?}");
    assert!(i.refits >= 1 && i.split >= 2, "{i:?}");
    assert!(i.within_bound && i.discretisation_error_m.is_some_and(|e| e <= i.bound_m), "{i:?}");
    // A fixed count is reported as such, with its error, and never refined.
    let fixed = estimator.step_rule(Steps::Fixed(25)).expect("steps");
    let est = fixed.estimate_observed(precise(), &Model::dirac()).expect("fits");
    let i = est.integration.expect("reported");
    assert_eq!((i.rule, i.steps, i.split, i.refits, i.within_bound), ("fixed", 25, 1, 0, false), "{i:?}");
}
