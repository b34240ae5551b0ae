//! Issue 28, item 3: `--fit-tension`, a common scale κ of the tendons' tensions fitted with the
//! loads (T13 of docs/tendons.md), against independent references:
//!
//! - the tangent column of φ = ln κ (the stage system's response, the terminations and the
//!   kinks) against central differences of the tip state in φ, and the fit's Jacobian column
//!   (folded with the tip conditions) against central differences of the residuals;
//! - the estimator on `scenarios/tendon/one_straight.toml`: noise-free points of the fit's own
//!   model give κ to 1e-6 from a command 20 % low; noisy seeds with the binomial rule below; the
//!   refusals; and the study of docs/tendons.md (ignored: 30 seeds, two scenarios).

use nalgebra::{Const, Dyn, OMatrix, Vector3};

#[path = "support/tendon_robot.rs"]
mod tendon_robot;
use rodload::math::so3;
use rodload::rod::equations::{PointColumns, RodOde};
use rodload::rod::integrate::{self, DynTangent, Method};
use rodload::rod::state::{self, Block, TDIM};
use rodload::rod::{self, BasePose, Frame, LoadSet, PointLoad, Tendon, TipWrench};
use tendon_robot::{backbone, point};

/// Two frictionless tendons (a helix to the tip, a straight one ending at 0.6 L: a termination),
/// their tensions scaled by κ.
fn robot(kappa: f64) -> Vec<Tendon> {
    let l = backbone().length_m;
    vec![Tendon::helix(0.008, 1.49, 3.0, 2.5 * kappa, l), Tendon::straight(0.006, 3.6, 1.2 * kappa, 0.6 * l)]
}

/// The tip state of an integration from the base state `y0` (400 RK4 steps).
fn tip_state(ode: &RodOde, y0: &state::Y) -> state::Y {
    let mut y = *y0;
    let l = ode.length_m;
    integrate::integrate(ode, Method::rk4_steps(l, 400), &mut y, 0.0, l, &[], |_, _, _| {}).expect("integrates");
    y
}

/// The φ = ln κ column of the many-column tangent (the fit's: wrench, a sliding point load's σ
/// and force, κ) against central differences of the tip state in φ, with and without point
/// loads (kinks, T7) and the termination at 0.6 L (T4). Returns the relative error of the κ
/// column and the worst of the others.
fn kappa_column_error(with_points: bool, kappa: f64) -> (f64, f64) {
    let rod = backbone();
    let l = rod.length_m;
    let base =
        BasePose { position_m: Vector3::zeros(), rotation: so3::euler_xyz_to_matrix(&Vector3::new(0.1, 0.3, -0.2)) };
    let y0 = base.initial_state(&Vector3::new(0.1, -0.2, -3.5), &Vector3::new(0.004, -0.01, 0.002));
    let loads_at = |k: f64| {
        let mut points = vec![PointLoad {
            s_m: 0.13,
            force_n: Vector3::new(0.04, -0.03, 0.02),
            moment_nm: Vector3::zeros(),
            frame: Frame::Global,
        }];
        if with_points {
            points.push(point(0.6 * l, [0.0, 0.03, 0.0], Frame::Local));
            points.push(point(0.2, [-0.02, 0.0, 0.04], Frame::Global));
        }
        LoadSet::new(l, points, vec![], TipWrench::default())
            .expect("loads")
            .with_tendons(l, robot(k))
            .expect("tendons")
    };
    let loads = loads_at(kappa);
    let mut columns = vec![PointColumns { sigma: Some(6), force: [Some(7), Some(8), Some(9)], along: None }];
    columns.resize(loads.point_loads().len(), PointColumns::default());
    let mut ode = RodOde::new(&rod, &loads);
    ode.point_columns = &columns;
    ode.tension_column = Some(10);
    let mut d0 = OMatrix::<f64, Const<TDIM>, Dyn>::zeros(11);
    for c in 0..6 {
        d0[(Block::N.row() + c, c)] = 1.0;
    }
    let mut t = DynTangent { y: y0, d: d0 };
    rod::tangents::integrate_tangents(&ode, Method::rk4_steps(l, 400), &mut t, 0.0, l, &[], |_, _, _, _| {})
        .expect("tangents");
    let r_tip = so3::quat_to_matrix(&state::q(&t.y));
    let h: f64 = 1e-6;
    let (lp, lm) = (loads_at(kappa * h.exp()), loads_at(kappa * (-h).exp()));
    let fd = tendon_robot::state_difference(
        &tip_state(&RodOde::new(&rod, &lp), &y0),
        &tip_state(&RodOde::new(&rod, &lm), &y0),
        &r_tip,
        h,
    );
    let exact = t.d.column(10).into_owned();
    let kappa_err = (fd - exact).norm() / exact.norm();
    // The other columns must not see the κ column: the same tangent without it.
    let mut plain = RodOde::new(&rod, &loads);
    plain.point_columns = &columns;
    let mut d1 = OMatrix::<f64, Const<TDIM>, Dyn>::zeros(10);
    for c in 0..6 {
        d1[(Block::N.row() + c, c)] = 1.0;
    }
    let mut t1 = DynTangent { y: y0, d: d1 };
    rod::tangents::integrate_tangents(&plain, Method::rk4_steps(l, 400), &mut t1, 0.0, l, &[], |_, _, _, _| {})
        .expect("tangents");
    let mut others: f64 = 0.0;
    for j in 0..10 {
        others = others.max((t1.d.column(j) - t.d.column(j)).norm());
    }
    (kappa_err, others)
}

/// The κ column (T13) against central differences: the stage system's response diag(K) M⁻¹
/// (f_T, l_T), the termination's δF = F and the kinks' δP = P. The other columns are unchanged
/// bit for bit by the extra column.
#[test]
fn tension_scale_column_matches_central_differences() {
    for (with_points, kappa) in [(false, 1.0), (true, 1.0), (true, 0.8)] {
        let (err, others) = kappa_column_error(with_points, kappa);
        eprintln!("κ column, point loads {with_points}, κ = {kappa}: relative error {err:.2e}");
        assert!(err < 1e-5, "κ column: {err:e}");
        assert_eq!(others, 0.0, "the other columns changed by {others:e}");
    }
}

use std::path::Path;

use rodload::estimate::layout;
use rodload::estimate::observed::ObservedPoints;
use rodload::estimate::problem::FitParams;
use rodload::estimate::solver::LmOptions;
use rodload::scenario::Scenario;
use rodload::trial::{normal_parts, truth_forces};
use rodload::truth;
use rodload_estimate::{Estimator, Model, problem::FitSetup};

fn scenario(rel: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(rel);
    Scenario::from_path(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The fit setup of `sc` with every tendon's tension multiplied by `command_scale`: what the
/// estimator is told when the actuator's command is off.
fn told(sc: &Scenario, command_scale: f64) -> FitSetup {
    let mut setup = sc.fit_setup(false).expect("setup");
    let l = sc.rod.length_m;
    let mut tendons = setup.known.tendons().to_vec();
    tendons.iter_mut().for_each(|t| t.tension_n *= command_scale);
    let k = &setup.known;
    setup.known = rodload::rod::LoadSet::new(l, k.point_loads().to_vec(), k.distributed_loads().to_vec(), *k.tip())
        .expect("loads")
        .with_tendons(l, tendons)
        .expect("tendons");
    setup
}

/// Noise-free points of the fit's own model (one normal force at 0.17 m, the tension 1.25 × the
/// command): the fit from κ = 1 recovers κ to 1e-6 relative.
#[test]
fn noise_free_points_give_the_tension_scale() {
    let sc = scenario("tendon/one_straight.toml");
    let gt = truth::solve(&sc).expect("solves");
    let obs = truth::observe(&sc, &gt, &sc.observation).expect("observes");
    let l = sc.rod.length_m;
    let est = Estimator::from_setup(told(&sc, 0.8)).fit_tension(true);
    let seed_problem = est.problem(ObservedPoints::new(obs.points_m.clone(), l, "t").expect("points")).expect("ok");
    let lay = seed_problem.layout(layout::ModelKind::Dirac { forces: 1 });
    let mut g = nalgebra::DVector::zeros(lay.globals_len());
    seed_problem.set_base_start(&lay, &mut g);
    g[lay.cx().start] = 0.02;
    g[lay.cy().start] = 0.13;
    g[lay.beta().start] = layout::beta_of_sigma(0.17, seed_problem.keep_out_m, l);
    let kappa_true: f64 = 1.25;
    g[lay.tension_scale().expect("fitted")] = kappa_true.ln();
    let params = FitParams { globals: g, alpha: nalgebra::DVector::zeros(obs.points_m.len()) };
    let ev = seed_problem.evaluate(&lay, &params, None, false).expect("evaluates");
    let problem = est.problem(ObservedPoints::new(ev.model_points.clone(), l, "model").expect("points")).expect("ok");
    let fit = rodload::estimate::dirac::fit_n(&problem, 1, 0.0, &LmOptions::default()).expect("fits");
    let kappa = problem.tension_scale(&fit.layout, &fit.params.globals);
    eprintln!("noise-free: κ = {kappa:.9} (true {kappa_true}), RMS {:.2e} m", fit.rms_m());
    assert!((kappa / kappa_true - 1.0).abs() < 1e-6, "κ {kappa}");
}

/// What a seeds study measures ([`study`]): κ's coverage and bias, its correlations, and the one
/// external force's errors with and without `--fit-tension`.
#[derive(Debug, Default)]
struct Study {
    seeds: usize,
    /// Seeds whose κ lies within 2σ of the truth.
    covered: usize,
    /// Mean κ/κ_true − 1.
    bias: f64,
    /// Mean correlations of κ with the nearest force's magnitude, location, and the base force.
    corr: [f64; 3],
    /// Mean |Δs| \[m\] and |ΔF| \[N\] of the force nearest the true one, with and without the flag.
    with: [f64; 2],
    without: [f64; 2],
}

/// The force nearest `s_true` of `loads`: its |Δs| and |ΔF| against the true normal part `f_true`
/// (a missing force counts as L and `f_true`).
fn nearest(loads: &[rodload_estimate::Load], s_true: f64, f_true: f64, l: f64) -> (f64, f64, Option<usize>) {
    let k = (0..loads.len()).min_by(|&a, &c| (loads[a].s_m - s_true).abs().total_cmp(&(loads[c].s_m - s_true).abs()));
    k.map_or((l, f_true, None), |k| ((loads[k].s_m - s_true).abs(), (loads[k].magnitude_n - f_true).abs(), Some(k)))
}

/// `seeds` of the scenario `rel` (one external force), the estimator told `command_scale` × the
/// true tensions: with `--fit-tension` against without.
fn study(rel: &str, command_scale: f64, seeds: std::ops::RangeInclusive<u64>) -> Study {
    let sc = scenario(rel);
    let gt = truth::solve(&sc).expect("solves");
    let truth_loads = truth_forces(&gt);
    let (s_true, f_true) = (truth_loads[0].s_m, normal_parts(&sc, &gt, &truth_loads)[0].expect("sampled"));
    let (kappa_true, l) = (1.0 / command_scale, sc.rod.length_m);
    let mut st = Study::default();
    for seed in seeds {
        let mut spec = sc.observation;
        spec.seed = seed;
        let obs = truth::observe(&sc, &gt, &spec).expect("observes");
        let with = Estimator::from_setup(told(&sc, command_scale)).fit_tension(true);
        let e = with.estimate(&obs.points_m, &Model::dirac()).expect("estimates");
        let ts = e.tension_scale.as_ref().expect("fitted");
        let sd = ts.sd.expect("σ");
        let b = Estimator::from_setup(told(&sc, command_scale)).estimate(&obs.points_m, &Model::dirac()).expect("ok");
        let (ds, df, k) = nearest(&e.loads, s_true, f_true, l);
        let (bs, bf, _) = nearest(&b.loads, s_true, f_true, l);
        st.seeds += 1;
        st.covered += usize::from((ts.value - kappa_true).abs() <= 2.0 * sd);
        st.bias += ts.value / kappa_true - 1.0;
        if let Some(c) = k.and_then(|k| ts.loads.get(k)) {
            st.corr[0] += c.magnitude;
            st.corr[1] += c.location;
        }
        st.corr[2] += ts.base_force.unwrap_or(f64::NAN);
        st.with[0] += ds;
        st.with[1] += df;
        st.without[0] += bs;
        st.without[1] += bf;
        eprintln!(
            "{rel}, command × {command_scale}, seed {seed}: κ = {:.3} ± {sd:.3} (true {kappa_true:.3}); with: {} forces, Δs {:.1} mm, ΔF {:.3} N; without: {} forces, Δs {:.1} mm, ΔF {:.3} N",
            ts.value,
            e.terms,
            1e3 * ds,
            df,
            b.terms,
            1e3 * bs,
            bf
        );
    }
    let n = st.seeds as f64;
    st.bias /= n;
    st.corr.iter_mut().for_each(|c| *c /= n);
    st.with.iter_mut().chain(st.without.iter_mut()).for_each(|x| *x /= n);
    eprintln!("{rel}, command × {command_scale}: {st:?}");
    st
}

/// The command 20 % low (the estimator told 1.2 N of the true 1.5 N): κ within 2σ of 1.25 on at
/// least 8 of 10 seeds. Rule: were the 2σ interval's coverage the nominal 95.4 %, 7 or fewer of
/// 10 would happen with probability 1.0 % (binomial), the test's false-alarm rate. Without the
/// flag the wrong command biases the force: its mean location error is larger than with it.
#[test]
fn tension_scale_recovered_with_the_command_off() {
    let st = study("tendon/one_straight.toml", 0.8, 1..=10);
    assert!(st.covered >= 8, "{st:?}");
    assert!(st.without[0] > st.with[0], "{st:?}");
}

/// The command right: κ within 2σ of 1 on at least 8 of 10 seeds (the rule above).
#[test]
fn tension_scale_is_one_with_the_command_right() {
    let st = study("tendon/one_straight.toml", 1.0, 1..=10);
    assert!(st.covered >= 8, "{st:?}");
}

/// The study of docs/tendons.md: 30 seeds of `one_straight.toml` and `two_tendons.toml`, the
/// command off by −20 %, 0 and +20 % (`cargo test --release --test fit_tension -- --ignored
/// --nocapture`; about a minute).
#[test]
#[ignore = "the study of docs/tendons.md"]
fn tension_scale_study() {
    for rel in ["tendon/one_straight.toml", "tendon/two_tendons.toml"] {
        for scale in [0.8, 1.0, 1.2] {
            let st = study(rel, scale, 1..=30);
            println!(
                "| {rel} | {:+.0} % | {:+.3} | {}/{} | {:.2} | {:.2} | {:.2} | {:.1} / {:.1} | {:.3} / {:.3} |",
                100.0 * (scale - 1.0),
                st.bias,
                st.covered,
                st.seeds,
                st.corr[0],
                st.corr[1],
                st.corr[2],
                1e3 * st.with[0],
                1e3 * st.without[0],
                st.with[1],
                st.without[1]
            );
        }
    }
}

/// Bad use is refused with the flag's name: no tendon in the rod file, friction, `--at-discs`.
#[test]
fn fit_tension_refused_where_it_cannot_apply() {
    let sc = scenario("tendon/one_straight.toml");
    let gt = truth::solve(&sc).expect("solves");
    let obs = truth::observe(&sc, &gt, &sc.observation).expect("observes");
    let plain = Estimator::new(sc.rod.clone()).fit_tension(true);
    let msg = plain.estimate(&obs.points_m, &Model::dirac()).expect_err("no tendons").to_string();
    assert!(msg.contains("--fit-tension") && msg.contains("[[tendon]]"), "{msg}");
    let fr = scenario("tendon/one_straight_friction.toml");
    let msg = Estimator::from_setup(fr.fit_setup(false).expect("setup"))
        .fit_tension(true)
        .estimate(&obs.points_m, &Model::dirac())
        .expect_err("friction")
        .to_string();
    assert!(msg.contains("--fit-tension") && msg.contains("friction"), "{msg}");
    let o = rodload::api::EstimateOptions { fit_tension: true, at_discs: true, ..Default::default() };
    let observed = ObservedPoints::new(obs.points_m.clone(), sc.rod.length_m, "t").expect("points");
    let msg = rodload::api::problem(&sc, observed, "t", &o).expect_err("at discs").to_string();
    assert!(msg.contains("--fit-tension") && msg.contains("--at-discs"), "{msg}");
    // The library refuses the pair too, not only the CLI and the API.
    let problem = Estimator::from_setup(sc.fit_setup(false).expect("setup"))
        .fit_tension(true)
        .problem(ObservedPoints::new(obs.points_m.clone(), sc.rod.length_m, "t").expect("points"))
        .expect("problem");
    let discs: Vec<f64> = (1..=10).map(|i| sc.rod.length_m * i as f64 / 10.0).collect();
    let prior = rodload_estimate::dirac::discs::DiscPrior::new(&problem, &discs).expect("prior");
    let outcome =
        rodload_estimate::pipeline::Outcome::at_discs(&problem, &Model::dirac(), &prior, &LmOptions::default());
    let Err(err) = outcome else { panic!("fit_tension with forces at discs must be refused") };
    let msg = err.to_string();
    assert!(msg.contains("fit_tension") && msg.contains("discs"), "{msg}");
}

/// The fit's Jacobian column of φ (the tangent column folded with the shooting's tip conditions,
/// `TangentColumns::folded`) against central differences of the residuals and of the solved base
/// wrench z in φ (step 1e-4: truncation ~1e-8, the shooting's tolerance over 2h below it), on
/// `one_straight.toml`'s points with one force. Asserted 1e-5 relative; the other columns are
/// printed for comparison (the forward differences of `evaluate_finite_differences`, step 1e-7,
/// are 2e-5–2e-4 off for every column but p0's: the shooting's tolerance over h).
#[test]
fn fit_jacobian_column_matches_central_differences() {
    jacobian_against_central_differences(None);
}

/// The same with the force along a known direction (`--direction`, a directed force's columns
/// a and σ): every column, the φ column's included, within 1e-5 of central differences.
#[test]
fn fit_jacobian_with_a_known_direction_matches_central_differences() {
    let worst = jacobian_against_central_differences(Some(nalgebra::Vector3::new(0.0, 1.0, 0.0)));
    assert!(worst < 1e-5, "{worst:e}");
}

/// The check of [`fit_jacobian_column_matches_central_differences`] (the φ column asserted),
/// the force sliding or along `direction`; returns the worst relative error of the other columns.
fn jacobian_against_central_differences(direction: Option<nalgebra::Vector3<f64>>) -> f64 {
    let sc = scenario("tendon/one_straight.toml");
    let gt = truth::solve(&sc).expect("solves");
    let obs = truth::observe(&sc, &gt, &sc.observation).expect("observes");
    let l = sc.rod.length_m;
    let mut est = Estimator::from_setup(told(&sc, 0.8)).fit_tension(true);
    if let Some(d) = direction {
        est = est.direction(d).expect("a direction");
    }
    let problem = est.problem(ObservedPoints::new(obs.points_m.clone(), l, "t").expect("points")).expect("ok");
    let lay = problem.layout(layout::ModelKind::Dirac { forces: 1 });
    let mut g = nalgebra::DVector::zeros(lay.globals_len());
    problem.set_base_start(&lay, &mut g);
    if lay.directed() {
        g[lay.magnitude().start] = 0.12;
    } else {
        g[lay.cx().start] = 0.03;
        g[lay.cy().start] = 0.12;
    }
    g[lay.beta().start] = layout::beta_of_sigma(0.17, problem.keep_out_m, l);
    let jt = lay.tension_scale().expect("fitted");
    g[jt] = 0.2;
    let params = FitParams { globals: g, alpha: nalgebra::DVector::zeros(obs.points_m.len()) };
    let exact = problem.evaluate(&lay, &params, None, true).expect("evaluates");
    let (je, ze) = (exact.jacobian.as_ref().expect("J"), exact.dz_dglobals.as_ref().expect("dz"));
    let central = |j: usize| {
        let h = 1e-4 * (1.0 + params.globals[j].abs());
        let at = |sign: f64| {
            let mut p = params.clone();
            p.globals[j] += sign * h;
            problem.evaluate(&lay, &p, Some(exact.z), false).expect("evaluates")
        };
        let (a, b) = (at(1.0), at(-1.0));
        let dr = nalgebra::DVector::from_iterator(
            3 * a.residuals.len(),
            a.residuals
                .iter()
                .zip(&b.residuals)
                .flat_map(|(x, y)| ((x - y) / (2.0 * h)).iter().copied().collect::<Vec<_>>()),
        );
        (dr, (a.z - b.z) / (2.0 * h))
    };
    let mut worst_other: f64 = 0.0;
    for j in 0..lay.globals_len() {
        let (dr, dz) = central(j);
        let err = (je.column(j) - &dr).norm() / je.column(j).norm();
        let zerr = (ze.column(j) - dz).norm() / ze.column(j).norm().max(1e-300);
        eprintln!("column {j}{}: ∂r {err:.2e}, ∂z {zerr:.2e}", if j == jt { " (φ)" } else { "" });
        if j == jt {
            assert!(err < 1e-5 && zerr < 1e-5, "φ: {err:e} {zerr:e}");
        } else {
            worst_other = worst_other.max(err);
        }
    }
    eprintln!("worst other column: {worst_other:.2e}");
    worst_other
}
