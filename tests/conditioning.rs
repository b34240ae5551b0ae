//! Conditioning and uncertainty of the fits (`estimate::conditioning`) against independent
//! references: the Monte-Carlo spread of the estimates over noise draws, the true noise level,
//! and the growth of the condition number with the Fourier order.

use std::path::Path;

use rodload::estimate::conditioning::FitUncertainty;
use rodload::estimate::dirac;
use rodload::estimate::problem::FourierPenalty;
use rodload::estimate::solver::LmOptions;
use rodload::metrics::PointForce;
use rodload::scenario::Scenario;
use rodload::trial::{self, TrialModel};
use rodload::truth;

fn paper(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("scenarios/paper/{name}.toml"));
    Scenario::from_path(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn sd(v: &[f64]) -> f64 {
    let m = v.iter().sum::<f64>() / v.len() as f64;
    (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (v.len() - 1) as f64).sqrt()
}

/// One point force fitted to 40 noise draws of a single-contact case: the spread of the
/// estimated location, magnitude and resultant over the draws against the mean Gauss–Newton
/// 1-σ prediction. With 40 draws the sample sd itself is uncertain by about ±11 % (1σ), so the
/// stated factor is 1.35 (about 3σ of the sampling error, plus the linearisation).
#[test]
fn covariance_matches_the_monte_carlo_spread() {
    let sc = paper("table1_test10");
    let gt = truth::solve(&sc).expect("solves");
    let truth_forces = trial::truth_forces(&gt);
    assert_eq!(truth_forces.len(), 1);
    let (mut loc, mut mag, mut res) = (Vec::new(), Vec::new(), Vec::new());
    let (mut loc_sd, mut mag_sd, mut res_sd, mut noise) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for seed in 1..=40 {
        let mut spec = sc.observation;
        spec.seed = seed;
        let obs = truth::observe(&sc, &gt, &spec).expect("observes");
        let problem = trial::fit_problem(&sc, &obs).expect("problem");
        let fit = dirac::fit_n(&problem, 1, 0.0, &LmOptions::default()).expect("fits");
        let u = FitUncertainty::dirac(&problem, &fit).expect("jacobian at the solution");
        let f: PointForce = PointForce { s_m: fit.forces[0].s_m, force_n: fit.forces[0].force_n };
        loc.push(f.s_m);
        mag.push(f.force_n.norm());
        res.push(fit.report.evaluation.z.fixed_rows::<3>(0).norm());
        loc_sd.push(u.loads[0].s_sd_m.expect("interior force"));
        mag_sd.push(u.loads[0].magnitude_sd_n);
        res_sd.push(u.resultant_sd_n.expect("dz/dg at the solution"));
        noise.push(u.conditioning.noise_sd_m);
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    for (name, values, predicted) in
        [("location", &loc, &loc_sd), ("magnitude", &mag, &mag_sd), ("resultant", &res, &res_sd)]
    {
        let ratio = sd(values) / mean(predicted);
        println!("{name}: Monte-Carlo sd {:.3e}, predicted {:.3e}, ratio {ratio:.3}", sd(values), mean(predicted));
        assert!((1.0 / 1.35..1.35).contains(&ratio), "{name}: Monte-Carlo / predicted sd = {ratio}");
    }
    // The noise estimate from the residuals against the true sd per coordinate.
    let n = mean(&noise) / sc.observation.noise_sd_m;
    println!("estimated noise sd / true: {n:.3}");
    assert!((0.9..1.1).contains(&n), "noise sd estimate / true = {n}");
}

/// The data Jacobian of the Fourier model loses conditioning as the order grows: each higher
/// harmonic's effect on the shape is smoothed by four integrations (eq. 3) into directions
/// already spanned. Strictly increasing on one case, from a well-posed N = 1.
#[test]
fn condition_number_grows_with_the_fourier_order() {
    let sc = paper("table1_test05");
    let gt = truth::solve(&sc).expect("solves");
    let mut last = 0.0;
    for order in 1..=6 {
        let model = TrialModel::Fourier { order, penalty: FourierPenalty::ROUGHNESS_ONLY };
        let t = trial::run(&sc, &gt, &gt.observation, &model).expect("fits");
        let c = t.conditioning.expect("conditioning");
        println!(
            "N = {order}: condition number {:.3e} (regularised {:.3e}), rank {}/{}",
            c.condition_number, c.condition_number_regularized, c.rank, c.parameters
        );
        assert!(c.condition_number > 1.5 * last, "N = {order}: {} after {last}", c.condition_number);
        assert!(c.condition_number < rodload::estimate::conditioning::MAX_CONDITION);
        // The penalty regularises: the penalised system is better conditioned.
        assert!(c.condition_number_regularized < c.condition_number);
        last = c.condition_number;
    }
}

/// Without the penalty the Fourier problem at N = 14 is numerically singular: the covariance
/// comes from the rank-truncated pseudo-inverse, and the effective number of parameters equals
/// the number of directions kept (each kept direction of an unpenalised fit counts fully).
#[test]
fn rank_deficient_fit_uses_the_truncated_pseudo_inverse() {
    let sc = paper("table1_test05");
    let gt = truth::solve(&sc).expect("solves");
    // No penalty at all (no roughness, sparsity or clamp prior).
    let problem = trial::fit_problem(&sc, &gt.observation).expect("problem");
    let none = rodload::estimate::problem::FourierWeights::NONE;
    let fit = rodload::estimate::fourier::fit(&problem, &none, 14, &LmOptions::default()).expect("fits");
    let u = FitUncertainty::fourier(&problem, &fit, 1).expect("jacobian");
    let c = &u.conditioning;
    println!(
        "rank {}/{}, edf {:.3}, condition {:.3e}",
        c.rank, c.parameters, c.effective_parameters, c.condition_number
    );
    assert!(c.rank < c.parameters, "expected a numerically rank-deficient problem");
    assert!((c.condition_number_regularized - rodload::estimate::conditioning::MAX_CONDITION).abs() < 1.0);
    assert!(c.effective_parameters < c.parameters as f64 && c.effective_parameters > 0.5 * c.rank as f64);
    let cov = &c.covariance;
    assert!(cov.iter().all(|x| x.is_finite()));
    assert!((cov - cov.transpose()).amax() <= 1e-9 * cov.amax());
    assert!((0..cov.nrows()).all(|i| cov[(i, i)] >= 0.0));
}

/// The conditioning numbers left out ([`Numbers::Skip`]: the Fourier family's candidates,
/// tracked frames) and filled in afterwards are those computed at once, and leaving them out
/// changes nothing else (the covariance bit for bit, the full-rank decision included): on the
/// rank-deficient unpenalised fit above and on the default sparse fit.
#[test]
fn skipped_condition_numbers_filled_in_are_the_computed_ones() {
    use rodload::estimate::conditioning::Numbers;
    use rodload::estimate::problem::FourierWeights;
    let sc = paper("table1_test05");
    let gt = truth::solve(&sc).expect("solves");
    let problem = trial::fit_problem(&sc, &gt.observation).expect("problem");
    for (weights, order) in [(FourierWeights::NONE, 14), (FourierWeights::of(&problem, FourierPenalty::DEFAULT), 21)] {
        let fit = rodload::estimate::fourier::fit(&problem, &weights, order, &LmOptions::default()).expect("fits");
        let full = FitUncertainty::fourier(&problem, &fit, 2).expect("jacobian");
        let mut lean = FitUncertainty::fourier_with(&problem, &fit, 2, Numbers::Skip).expect("jacobian");
        let (a, b) = (&full.conditioning, &mut lean.conditioning);
        assert!(!a.numbers_skipped() && b.numbers_skipped());
        assert!(b.singular_values.is_empty() && b.condition_number.is_nan());
        assert_eq!(a.covariance, b.covariance, "order {order}");
        assert_eq!(a.effective_parameters.to_bits(), b.effective_parameters.to_bits());
        assert_eq!(full.loads, lean.loads);
        assert_eq!(full.resultant_sd_n, lean.resultant_sd_n);
        b.fill_numbers(&problem, &fit.layout, &fit.weights, &fit.params, &fit.report.evaluation);
        assert_eq!(a.singular_values, b.singular_values);
        assert_eq!(a.condition_number.to_bits(), b.condition_number.to_bits());
        assert_eq!(a.condition_number_regularized.to_bits(), b.condition_number_regularized.to_bits());
        assert_eq!((a.rank, a.rank_tolerance.to_bits()), (b.rank, b.rank_tolerance.to_bits()));
    }
}
