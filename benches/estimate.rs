//! Estimator speed on simulated paper cases (default noise, seed 1): the sequential sliding-
//! Dirac procedure up to the true number of loads, a fixed single-force fit, and the Fourier
//! fit of order 21 with the main job's penalties.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use rodload::estimate::problem::{FitProblem, FourierPenalty, FourierWeights};
use rodload::estimate::{dirac, fourier, observed::ObservedPoints, solver::LmOptions};
use rodload::rod::{LoadSet, Method};
use rodload::scenario::Scenario;

fn problem(file: &str) -> FitProblem {
    let rel = if file.contains('/') { file.to_string() } else { format!("paper/{file}") };
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("scenarios/{rel}.toml"));
    let sc = Scenario::from_path(&path).expect("bundled scenario");
    let gt = rodload::truth::solve(&sc).expect("simulates");
    let l = sc.rod.length_m;
    FitProblem {
        rod: sc.rod.clone(),
        base: sc.base,
        base_euler_xyz_rad: sc.base_euler_xyz_rad,
        known: LoadSet::none(),
        observed: ObservedPoints::new(gt.observation.points_m.clone(), l, &rel).expect("valid points"),
        method: Method::rk4_steps(l, 100),
        keep_out_m: 0.05 * l,
        base_known: false,
        fit_tension: false,
        direction: None,
        max_force_n: None,
    }
}

fn estimate(c: &mut Criterion) {
    let mut group = c.benchmark_group("dirac");
    let opts = LmOptions::default();
    for (label, file) in [
        ("sequential_single_0.3m_134pts_table1_test10", "table1_test10"),
        ("sequential_single_0.2m_98pts_table1_test01", "table1_test01"),
        ("sequential_double_0.3m_134pts_table2_test6", "table2_test6"),
    ] {
        let p = problem(file);
        let tol = dirac::default_tolerance_m(&p.observed);
        group.bench_function(label, |b| b.iter(|| dirac::sequential(black_box(&p), tol, 6, &opts).expect("fits")));
    }
    // The statistical default (F-test at α = 1%, issue 15) on the same cases and on stress
    // cases with 3 and 4 loads, and with the clamp's pose known.
    for (label, file) in [
        ("ftest_single_0.3m_134pts_table1_test10", "paper/table1_test10"),
        ("ftest_single_0.2m_98pts_table1_test01", "paper/table1_test01"),
        ("ftest_double_0.3m_134pts_table2_test6", "paper/table2_test6"),
        ("ftest_triple_0.3m_134pts_stress02", "stress/stress02_triple"),
        ("ftest_quad_0.3m_134pts_stress05", "stress/stress05_quad"),
    ] {
        let p = problem(file);
        let rule = dirac::CountRule::FTest { alpha: rodload::estimate::selection::DEFAULT_ALPHA };
        group.bench_function(label, |b| b.iter(|| dirac::select(black_box(&p), rule, 6, &opts).expect("fits")));
    }
    let mut known = problem("paper/table1_test10");
    known.base_known = true;
    group.bench_function("ftest_single_known_base_table1_test10", |b| {
        let rule = dirac::CountRule::FTest { alpha: rodload::estimate::selection::DEFAULT_ALPHA };
        b.iter(|| dirac::select(black_box(&known), rule, 6, &opts).expect("fits"))
    });
    // The same single-force fit with the exact Jacobian and with forward finite differences
    // (stops at the noise level, so both do the same work apart from the derivatives).
    let p = problem("table1_test10");
    let good = dirac::default_tolerance_m(&p.observed);
    group.bench_function("one_force_exact_jacobian", |b| {
        b.iter(|| dirac::fit_n(black_box(&p), 1, good, &opts).expect("fits"))
    });
    let fd = LmOptions { finite_differences: true, ..opts };
    group.bench_function("one_force_finite_differences", |b| {
        b.iter(|| dirac::fit_n(black_box(&p), 1, good, &fd).expect("fits"))
    });
    group.finish();
}

/// The Fourier fit of order 21 on table1_test10 (0.3 m, 134 points) with the roughness-only
/// weights (clamp prior, τ = 0.003), exact Jacobian against forward finite differences, and with
/// the default (sparse) weights of `rodload run`, without and with the lobe pruning (the default).
fn fourier_fit(c: &mut Criterion) {
    let mut group = c.benchmark_group("fourier");
    let p = problem("table1_test10");
    let rough = FourierWeights::of(&p, FourierPenalty::ROUGHNESS_ONLY);
    let order = rodload::run::FOURIER_ORDER;
    let opts = LmOptions::default();
    group.bench_function("order21_0.3m_134pts_table1_test10_exact_jacobian", |b| {
        b.iter(|| fourier::fit(black_box(&p), &rough, order, &opts).expect("fits"))
    });
    let fd = LmOptions { finite_differences: true, ..opts };
    group.bench_function("order21_0.3m_134pts_table1_test10_finite_differences", |b| {
        b.iter(|| fourier::fit(black_box(&p), &rough, order, &fd).expect("fits"))
    });
    let sparse = FourierWeights::of(&p, FourierPenalty::DEFAULT);
    group.bench_function("order21_0.3m_134pts_table1_test10_sparse_unpruned", |b| {
        b.iter(|| fourier::fit(black_box(&p), &sparse, order, &opts).expect("fits"))
    });
    let z = FourierPenalty::DEFAULT.prune_z;
    group.bench_function("order21_0.3m_134pts_table1_test10_default_pruned", |b| {
        b.iter(|| rodload::estimate::prune::fit_pruned(black_box(&p), &sparse, order, &opts, z).expect("fits"))
    });
    group.finish();
}

/// The automatic choices by BIC (issue 15): `--terms auto` (the Fourier family) and
/// `--model auto` (the sequential point forces and the family), through the estimate pipeline.
fn auto(c: &mut Criterion) {
    use rodload::estimate::pipeline::{self, DiracCount, FourierOrder, Model};
    let mut group = c.benchmark_group("auto");
    let opts = LmOptions::default();
    let order = rodload::run::FOURIER_ORDER;
    let penalty = FourierPenalty::DEFAULT;
    let dirac = DiracCount::Select {
        rule: dirac::CountRule::FTest { alpha: rodload::estimate::selection::DEFAULT_ALPHA },
        max_forces: 6,
    };
    let terms_auto = Model::Fourier(FourierOrder::Auto(order), penalty);
    let model_auto = Model::Auto { dirac, fourier: FourierOrder::Auto(order), penalty };
    for (label, file, request) in [
        ("terms_auto_single_table1_test10", "paper/table1_test10", terms_auto),
        ("model_auto_single_table1_test10", "paper/table1_test10", model_auto),
        ("model_auto_single_table1_test01", "paper/table1_test01", model_auto),
        ("model_auto_double_table2_test6", "paper/table2_test6", model_auto),
        ("model_auto_ramp_stress11", "stress/stress11_ramp", model_auto),
    ] {
        let p = problem(file);
        group
            .bench_function(label, |b| b.iter(|| pipeline::estimate(black_box(&p), &request, &opts, 8).expect("fits")));
    }
    group.finish();
}

/// Issue 28's target (an 11-point estimate with one tendon in ≤ 20 ms): the default point-force
/// estimate of `scenarios/tendon/one_straight.toml` (11 points, 1 mm, the tendon and the discs'
/// weight known), with the step count chosen (`Steps::Auto`, the default) and at the former
/// fixed 100 steps.
fn tendon(c: &mut Criterion) {
    use rodload::estimate::steps::{self, Steps};
    use rodload::estimate::{Estimator, Model, REPORTED_PEAKS};
    let mut group = c.benchmark_group("tendon");
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/tendon/one_straight.toml");
    let sc = Scenario::from_path(&path).expect("bundled scenario");
    let gt = rodload::truth::solve(&sc).expect("simulates");
    let observed =
        ObservedPoints::new(gt.observation.points_m.clone(), sc.rod.length_m, "one_straight").expect("points");
    let problem = Estimator::from_setup(sc.fit_setup(false).expect("setup")).problem(observed).expect("problem");
    let opts = LmOptions::default();
    for (label, rule) in
        [("one_straight_11pts_auto_steps", Steps::Auto), ("one_straight_11pts_100_steps", Steps::Fixed(100))]
    {
        group.bench_function(label, |b| {
            b.iter(|| steps::estimate(black_box(&problem), &Model::dirac(), &opts, REPORTED_PEAKS, rule).expect("fits"))
        });
    }
    // `--fit-tension` (docs/tendons.md, T13): the same points with the tension scale fitted.
    let fitted = Estimator::from_setup(sc.fit_setup(false).expect("setup"))
        .fit_tension(true)
        .problem(ObservedPoints::new(gt.observation.points_m.clone(), sc.rod.length_m, "one_straight").expect("points"))
        .expect("problem");
    group.bench_function("one_straight_11pts_auto_steps_fit_tension", |b| {
        b.iter(|| {
            steps::estimate(black_box(&fitted), &Model::dirac(), &opts, REPORTED_PEAKS, Steps::Auto).expect("fits")
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(5));
    targets = estimate, fourier_fit, auto, tendon
}
criterion_main!(benches);
