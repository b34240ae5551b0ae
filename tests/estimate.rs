//! The sliding-Dirac estimator against independent references.
//!
//! - Noise-free data from the forward contact solver: the known peg contacts (arc length and
//!   force of the contact solve) and the known misregistration of the observation (points
//!   rotated by R_mis about the base point, then shifted by Δ) are what the fit must recover.
//! - The exact Jacobian of the reduced fit problem against central differences of its
//!   residuals, block by block.
//! - The constraints of eq. (5) at the solution, and the fit's independence of everything in a
//!   scenario file but [rod] and [base] (pegs, observation settings), through the CLI.
//! - The noisy default observation, scored with `metrics`.

use std::path::{Path, PathBuf};
use std::process::Command;

use nalgebra::{DVector, Matrix3, Vector3};
use rodload::estimate::dirac::{self, DiracFit};
use rodload::estimate::layout::{self, ModelKind, ParamLayout};
use rodload::estimate::observed::ObservedPoints;
use rodload::estimate::problem::{FitParams, FitProblem, FourierPenalty, FourierWeights};
use rodload::estimate::solver::LmOptions;
use rodload::math::so3;
use rodload::metrics::{self, PointForce};
use rodload::rod::shooting::{self, ShootingOptions};
use rodload::rod::{LoadSet, Method};
use rodload::scenario::Scenario;
use rodload::truth::{self, GroundTruth};

#[path = "support/scratch.rs"]
mod scratch;
use scratch::Scratch;

fn scenario_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(name)
}

fn paper(name: &str) -> Scenario {
    let path = scenario_path(&format!("paper/{name}.toml"));
    Scenario::from_path(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The misregistration of the noise-free tests: a few mm and a few degrees. The roll about the
/// rod axis stays 0: it is the held gauge θz of the fit.
const OFFSET_M: [f64; 3] = [2e-3, -1e-3, 0.5e-3];
const ROTATION_RAD: [f64; 3] = [0.03, -0.02, 0.0];

/// Solve `scenario` with noise-free observation, misregistered by `offset`, `rotation`.
fn noise_free(mut scenario: Scenario, offset: [f64; 3], rotation: [f64; 3]) -> (Scenario, GroundTruth) {
    scenario.observation.noise_sd_m = 0.0;
    scenario.observation.base_offset_m = Vector3::from(offset);
    scenario.observation.base_rotation_rad = Vector3::from(rotation);
    let gt = truth::solve(&scenario).unwrap_or_else(|e| panic!("{}: {e}", scenario.name));
    (scenario, gt)
}

/// The exact-recovery tests need the first observed point at the clamp and the last at the
/// tip. The fit pins its first point to s = 0 (the slide gauge α_1 = 0), so a first point
/// jittered to s_0 > 0 moves the fitted clamp to p(s_0) and every load by −s_0 (a true ambiguity
/// of points without a clamp). The last point is pinned to s = L as well (see
/// `last_point_jittered_off_the_tip_is_fitted`). The observation's seed 1 draws both at the
/// ends (the jitter is clamped to [0, L], so each end lands there with probability 1/2).
fn assert_ends_observed(gt: &GroundTruth, length_m: f64) {
    let s = &gt.observation.true_s_m;
    assert!(
        s[0] == 0.0 && s[s.len() - 1] == length_m,
        "observation seed {}: first point at s = {:e} m, last at L − {:e} m; the exact-recovery tests need \
         the ends observed",
        gt.observation.spec.seed,
        s[0],
        length_m - s[s.len() - 1]
    );
}

/// What the estimator is given: the rod, the nominal base, no known loads, the points.
fn fit_problem(scenario: &Scenario, points: &[Vector3<f64>]) -> FitProblem {
    let l = scenario.rod.length_m;
    FitProblem {
        rod: scenario.rod.clone(),
        base: scenario.base,
        base_euler_xyz_rad: scenario.base_euler_xyz_rad,
        known: LoadSet::none(),
        observed: ObservedPoints::new(points.to_vec(), l, "test").expect("valid points"),
        method: Method::rk4_steps(l, 100),
        keep_out_m: 0.01,
        base_known: false,
        fit_tension: false,
        direction: None,
        max_force_n: None,
    }
}

/// The true loads: the solved peg contacts (global frame of the simulation, before the
/// misregistration), ordered by arc length.
fn true_loads(gt: &GroundTruth) -> Vec<PointForce> {
    assert!(gt.loads.point_loads().is_empty(), "the paper cases load the rod through pegs only");
    let mut v: Vec<PointForce> = gt.contacts.iter().map(|c| PointForce { s_m: c.s_m, force_n: c.force_n }).collect();
    v.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
    v
}

/// The rotation angle of Rᵀ Q [rad], from its skew part (|vee((D − Dᵀ)/2)| = sin θ), which
/// resolves small angles to 1e-16 where the trace formula stops at 1e-8.
fn rotation_angle(r: &Matrix3<f64>, q: &Matrix3<f64>) -> f64 {
    let d = r.transpose() * q;
    let w = Vector3::new(d[(2, 1)] - d[(1, 2)], d[(0, 2)] - d[(2, 0)], d[(1, 0)] - d[(0, 1)]) * 0.5;
    assert!(d.trace() > 1.0, "rotations differ by more than 90°");
    w.norm().asin()
}

/// The load scale of the constraint test: Σ|F| plus E I / L² (as `rodload estimate` uses).
fn load_scale_n(problem: &FitProblem, fit: &DiracFit) -> f64 {
    fit.forces.iter().map(|f| f.force_n.norm()).sum::<f64>() + problem.rod.force_scale_n()
}

/// Check a noise-free fit: every load to 0.1 mm and 0.1 %, its direction, the registration and
/// the constraints. Loads in the data frame are R_mis F_true.
fn check_noise_free(name: &str, scenario: &Scenario, gt: &GroundTruth, problem: &FitProblem, fit: &DiracFit) {
    let truth = true_loads(gt);
    let r_mis = so3::euler_xyz_to_matrix(&gt.observation.spec.base_rotation_rad);
    assert_eq!(fit.forces.len(), truth.len(), "{name}: number of forces");
    println!(
        "{name}: rms {:.3e} m, {:?} after {} iterations ({} evaluations), |c| = {:.2e} N",
        fit.rms_m(),
        fit.report.termination,
        fit.report.iterations,
        fit.report.evaluations,
        fit.report.evaluation.constraint_n
    );
    for (k, (t, e)) in truth.iter().zip(&fit.forces).enumerate() {
        let ds = (e.s_m - t.s_m).abs();
        let mag_rel = (e.force_n.norm() - t.force_n.norm()).abs() / t.force_n.norm();
        let expected = r_mis * t.force_n;
        let dir_err = (e.force_n.normalize() - expected.normalize()).norm();
        println!(
            "  load {k}: s {:.4} mm (true {:.4} mm, error {:.2e} m), |F| {:.5} N (true {:.5} N, error {:.2e} rel), \
             direction error {dir_err:.2e} rad",
            e.s_m * 1e3,
            t.s_m * 1e3,
            ds,
            e.force_n.norm(),
            t.force_n.norm(),
            mag_rel
        );
        assert!(ds < 1e-4, "{name}: load {k} at {} m, true {} m: error {ds:e} m > 0.1 mm", e.s_m, t.s_m);
        assert!(
            mag_rel < 1e-3,
            "{name}: load {k} |F| {} N, true {} N: error {mag_rel:e} > 0.1 %",
            e.force_n.norm(),
            t.force_n.norm()
        );
        assert!(dir_err < 1e-3, "{name}: load {k} force {:?} N, expected R_mis F_true = {expected:?} N", e.force_n);
        // The local components carry no axial part (eq. 8) and give the same magnitude.
        assert!(e.local_n.z == 0.0 && (e.local_n.norm() - e.force_n.norm()).abs() < 1e-12 * e.force_n.norm());
    }
    // Registration: the points were rotated about the base point, then shifted by Δ, so the
    // observed rod is clamped at p0 + Δ with orientation R_mis R0.
    let base = problem.base_pose(&fit.layout, &fit.params.globals);
    let p_expected = scenario.base.position_m + gt.observation.spec.base_offset_m;
    let r_expected = r_mis * scenario.base.rotation;
    let dp = (base.position_m - p_expected).norm();
    let dr = rotation_angle(&base.rotation, &r_expected);
    println!("  base position error {dp:.2e} m, rotation error {dr:.2e} rad");
    assert!(dp < 1e-6, "{name}: fitted base at {:?} m, expected {p_expected:?} m (error {dp:e} m)", base.position_m);
    assert!(dr < 1e-6, "{name}: fitted base rotation off R_mis R0 by {dr:e} rad");
    // The constraints of eq. (5) hold at the solution: the reported residual, and statics that
    // follow from them independently of it (free tip: the clamp reaction n0 is the sum of the
    // point forces, m0 the sum of their moments about the clamp).
    let scale = load_scale_n(problem, fit);
    let ev = &fit.report.evaluation;
    let c = ev.constraint_n;
    println!("  constraint residual {c:.2e} N (load scale {scale:.3} N)");
    assert!(c < 1e-8 * scale, "{name}: constraint residual {c:e} N ≥ 1e-8 × {scale} N");
    let loads = problem.loads(&fit.layout, &fit.params.globals).expect("loads");
    let sol =
        shooting::solve_cantilever(&problem.rod, &base, &loads, &ShootingOptions::new(&problem.rod)).expect("solve");
    let at: Vec<f64> = fit.forces.iter().map(|f| f.s_m).collect();
    let states =
        shooting::sample(&problem.rod, &loads, problem.method, &sol.initial_state(&base), &at).expect("sample");
    let total: Vector3<f64> = fit.forces.iter().map(|f| f.force_n).sum();
    let moment: Vector3<f64> =
        fit.forces.iter().zip(&states).map(|(f, st)| (st.p_m - base.position_m).cross(&f.force_n)).sum();
    let (n0, m0) = (Vector3::new(ev.z[0], ev.z[1], ev.z[2]), Vector3::new(ev.z[3], ev.z[4], ev.z[5]));
    let (dn, dm) = ((n0 - total).norm() / total.norm(), (m0 - moment).norm() / moment.norm());
    println!("  statics: n0 vs ΣF {dn:.2e}, m0 vs Σ(p − p0)×F {dm:.2e} (relative)");
    assert!(dn < 1e-8, "{name}: base force {n0:?} N vs sum of the forces {total:?} N");
    assert!(dm < 1e-7, "{name}: base moment {m0:?} N·m vs moment of the forces {moment:?} N·m");
    assert!(fit.report.termination.converged(), "{name}: {:?}", fit.report.termination);
    assert!(fit.report.converged(scale), "{name}: not converged by the estimator's own test");
}

#[test]
fn noise_free_single_load_and_registration_are_recovered() {
    let (scenario, gt) = noise_free(paper("table1_test01"), OFFSET_M, ROTATION_RAD);
    assert_eq!(gt.contacts.len(), 1);
    assert_ends_observed(&gt, scenario.rod.length_m);
    let problem = fit_problem(&scenario, &gt.observation.points_m);
    let fit = dirac::fit_n(&problem, 1, 0.0, &LmOptions::default()).expect("fit");
    check_noise_free("table1_test01", &scenario, &gt, &problem, &fit);
}

#[test]
fn noise_free_two_loads_are_recovered() {
    let (scenario, gt) = noise_free(paper("table2_test2"), OFFSET_M, ROTATION_RAD);
    assert_eq!(gt.contacts.len(), 2);
    assert_ends_observed(&gt, scenario.rod.length_m);
    let problem = fit_problem(&scenario, &gt.observation.points_m);
    let fit = dirac::fit_n(&problem, 2, 0.0, &LmOptions::default()).expect("fit");
    check_noise_free("table2_test2", &scenario, &gt, &problem, &fit);
}

#[test]
fn sequential_on_noise_free_data_picks_the_true_number_of_loads() {
    for (name, n_true) in [("table1_test01", 1), ("table2_test2", 2)] {
        let (scenario, gt) = noise_free(paper(name), OFFSET_M, ROTATION_RAD);
        assert_eq!(gt.contacts.len(), n_true);
        assert_ends_observed(&gt, scenario.rod.length_m);
        let problem = fit_problem(&scenario, &gt.observation.points_m);
        let tol = 1e-7;
        let seq = dirac::sequential(&problem, tol, 4, &LmOptions::default()).expect("sequential");
        println!("{name}: RMS by N = {:?} m", seq.rms_by_terms_m);
        assert!(seq.reached, "{name}: tolerance {tol} m not reached: RMS by N = {:?}", seq.rms_by_terms_m);
        assert_eq!(seq.fit.forces.len(), n_true, "{name}: RMS by N = {:?} m", seq.rms_by_terms_m);
        assert_eq!(seq.rms_by_terms_m.len(), n_true);
        // Fewer forces cannot explain noise-free data: every earlier N was far above the
        // tolerance, so the count is not an accident of its value.
        for (k, rms) in seq.rms_by_terms_m[..n_true - 1].iter().enumerate() {
            assert!(*rms > 100.0 * tol, "{name}: {} forces already fit to {rms:e} m", k + 1);
        }
    }
}

/// Regression: the last point (nominal s = L, α = 0 at every start) must be able to move
/// inwards. When it had ds/dα = 0 at s = L, noise-free data whose last point the jitter put
/// inside the rod (seed 7: 0.22 mm before the tip) fit only to 1.6e-5 m RMS instead of 1e-11 m.
#[test]
fn last_point_jittered_off_the_tip_is_fitted() {
    let mut scenario = paper("table1_test01");
    scenario.observation.seed = 7;
    let (scenario, gt) = noise_free(scenario, [0.0; 3], [0.0; 3]);
    let l = scenario.rod.length_m;
    let s = &gt.observation.true_s_m;
    assert!(s[0] == 0.0 && s[s.len() - 1] < l - 1e-4, "seed 7: first point at the clamp, last inside the rod");
    let problem = fit_problem(&scenario, &gt.observation.points_m);
    let fit = dirac::fit_n(&problem, 1, 0.0, &LmOptions::default()).expect("fit");
    let truth = true_loads(&gt);
    let ev = &fit.report.evaluation;
    let np = problem.observed.len();
    let (ds, dm) = (
        (fit.forces[0].s_m - truth[0].s_m).abs(),
        (fit.forces[0].force_n.norm() - truth[0].force_n.norm()).abs() / truth[0].force_n.norm(),
    );
    println!(
        "seed 7: rms {:.2e} m, last residual {:.2e} m, location error {ds:.2e} m, magnitude error {dm:.2e}",
        fit.rms_m(),
        ev.residuals[np - 1].norm()
    );
    assert!(ev.d_alpha[np - 1].norm() > 0.0, "the last point's offset has no effect (ds/dα = 0 at s = L)");
    assert!(fit.rms_m() < 1e-9, "noise-free data fit only to {:e} m RMS", fit.rms_m());
    assert!(ds < 1e-6 && dm < 1e-6, "location error {ds:e} m, magnitude error {dm:e}");
}

// ---------------------------------------------------------------------------------------------
// The exact Jacobian.

#[test]
fn jacobian_matches_central_differences_for_every_block() {
    // Data: any points along the rod; the Jacobian does not depend on them.
    let (scenario, gt) = noise_free(paper("table2_test2"), [0.0; 3], [0.0; 3]);
    let mut problem = fit_problem(&scenario, &gt.observation.points_m);
    // A tilted, rolled nominal base, so every term of δR0 = hat(ω) R0 is exercised.
    problem.base_euler_xyz_rad = Vector3::new(0.1, -0.2, 0.3);
    problem.base.rotation = so3::euler_xyz_to_matrix(&problem.base_euler_xyz_rad);
    let np = problem.observed.len();
    let l = problem.rod.length_m;
    let lay = ParamLayout::fitted_base(np, ModelKind::Dirac { forces: 2 });
    let mut g = DVector::zeros(lay.globals_len());
    g.rows_mut(lay.p0().start, 3).copy_from(&Vector3::new(1.5e-3, -2e-3, 0.7e-3));
    g[lay.theta().start] = 0.12;
    g[lay.theta().start + 1] = -0.17;
    g[lay.cx().start] = 3.1;
    g[lay.cx().start + 1] = -1.2;
    g[lay.cy().start] = 0.6;
    g[lay.cy().start + 1] = 0.9;
    // Generic arc lengths. (Not 0.083 and 0.151: their gap is exactly 34 RK4 steps of L/100,
    // and the step count ⌈gap / h⌉ of the shooting integration flips there, a jump of the
    // residuals by 7e-13 m that central differences would read as a slope.)
    g[lay.beta().start] = layout::beta_of_sigma(0.0833, problem.keep_out_m, l);
    g[lay.beta().start + 1] = layout::beta_of_sigma(0.1517, problem.keep_out_m, l);
    // α_0 = 0 (the held gauge); the others generic, the last one inside the rod (s < L).
    let mut alpha = DVector::from_fn(np, |i, _| if i == 0 { 0.0 } else { 0.7 * (1.7 * i as f64).sin() });
    alpha[np - 1] = -0.5;
    let params = FitParams { globals: g.clone(), alpha: alpha.clone() };
    let ev = problem.evaluate(&lay, &params, None, true).expect("evaluate");
    let jac = ev.jacobian.as_ref().expect("jacobian requested");
    assert_eq!(jac.shape(), (3 * np, lay.globals_len()));
    // Not a solution: the residuals are millimetres.
    assert!(ev.rms_m() > 1e-4, "rms {} m", ev.rms_m());
    let flat = |r: &[Vector3<f64>]| DVector::from_iterator(3 * r.len(), r.iter().flat_map(|v| v.iter().copied()));
    let residuals_at = |p: &FitParams| flat(&problem.evaluate(&lay, p, Some(ev.z), false).expect("evaluate").residuals);

    let blocks = [("p0", lay.p0()), ("theta", lay.theta()), ("c_x", lay.cx()), ("c_y", lay.cy()), ("beta", lay.beta())];
    // ∂z/∂globals of the solved base wrench (implicit function theorem) against central
    // differences of the shooting solution.
    let dz = ev.dz_dglobals.as_ref().expect("requested with the jacobian");
    let z_at = |p: &FitParams| problem.evaluate(&lay, p, Some(ev.z), false).expect("evaluate").z;
    let mut worst_dz: f64 = 0.0;
    for j in 0..lay.globals_len() {
        let h = 1e-6 * (1.0 + g[j].abs());
        let (mut plus, mut minus) = (params.clone(), params.clone());
        plus.globals[j] += h;
        minus.globals[j] -= h;
        let fd = (z_at(&plus) - z_at(&minus)) / (2.0 * h);
        let col = dz.column(j).into_owned();
        worst_dz = worst_dz.max((col - fd).norm() / (fd.norm() + 1e-6 * ev.z.norm()));
    }
    println!("dz/dglobals: worst column relative error {worst_dz:.2e}");
    assert!(worst_dz < 1e-6, "dz/dglobals: relative error {worst_dz:e} against central differences");
    for (name, range) in blocks {
        let mut worst: f64 = 0.0;
        for j in range {
            let h = 1e-6 * (1.0 + g[j].abs());
            let (mut plus, mut minus) = (params.clone(), params.clone());
            plus.globals[j] += h;
            minus.globals[j] -= h;
            let fd = (residuals_at(&plus) - residuals_at(&minus)) / (2.0 * h);
            let col = jac.column(j).into_owned();
            let rel = (&col - &fd).norm() / fd.norm();
            assert!(fd.norm() > 0.0, "column {j} ({name}) has no effect");
            worst = worst.max(rel);
        }
        println!("jacobian block {name}: worst column relative error {worst:.2e}");
        assert!(worst < 1e-6, "jacobian block {name}: relative error {worst:e} against central differences");
    }

    // ∂r_i/∂α_i: each offset moves its own point only.
    let mut worst: f64 = 0.0;
    let mut worst_cross: f64 = 0.0;
    for i in lay.free_alpha() {
        let h = 1e-6;
        let (mut plus, mut minus) = (params.clone(), params.clone());
        plus.alpha[i] += h;
        minus.alpha[i] -= h;
        let fd = (residuals_at(&plus) - residuals_at(&minus)) / (2.0 * h);
        let own = fd.fixed_rows::<3>(3 * i).into_owned();
        let rel = (ev.d_alpha[i] - own).norm() / own.norm();
        worst = worst.max(rel);
        let mut others = fd.clone();
        others.fixed_rows_mut::<3>(3 * i).fill(0.0);
        worst_cross = worst_cross.max(others.amax() / own.norm());
    }
    println!("d_alpha: worst relative error {worst:.2e}; largest effect on other points {worst_cross:.2e} (relative)");
    assert!(worst < 1e-6, "d_alpha: relative error {worst:e} against central differences");
    assert!(worst_cross < 1e-6, "an offset α_i moves other points: {worst_cross:e} relative");
    // The held gauge: α_0 is not a free offset of the fit.
    assert!(!lay.free_alpha().contains(&0));
}

/// A relinearisation at a point whose shooting is solved (`Evaluation::solved_at`), which
/// takes its base wrench without the check integration, is the same evaluation, bit for bit,
/// as one that solves the shooting from that wrench; elsewhere (other parameters, another
/// integration) the key does not match and it solves as usual.
#[test]
fn linearising_at_a_solved_point_is_the_same_as_solving_there() {
    let (scenario, gt) = noise_free(paper("table1_test01"), [0.0; 3], [0.0; 3]);
    let problem = fit_problem(&scenario, &gt.observation.points_m);
    let np = problem.observed.len();
    let lay = ParamLayout::fitted_base(np, ModelKind::Dirac { forces: 1 });
    let mut g = DVector::zeros(lay.globals_len());
    g[lay.cx().start] = 1.5;
    g[lay.cy().start] = -0.4;
    g[lay.beta().start] = layout::beta_of_sigma(0.11, problem.keep_out_m, problem.rod.length_m);
    let params = FitParams { globals: g, alpha: DVector::zeros(np) };
    let trial = problem.evaluate(&lay, &params, None, false).expect("evaluates");
    assert!(trial.solved_at.is_some(), "a converged shooting records where it is solved");
    let skipped = problem.linearise_near(&lay, &params, &trial).expect("linearises");
    let solved = problem.evaluate(&lay, &params, Some(trial.z), true).expect("linearises");
    assert_eq!(skipped.z, solved.z);
    assert_eq!(skipped.residuals, solved.residuals);
    assert_eq!(skipped.jacobian, solved.jacobian);
    assert_eq!(skipped.solved_at, solved.solved_at);
    // Elsewhere the key does not match: the shooting is solved from the wrench as a guess.
    let mut moved = params.clone();
    moved.globals[lay.cx().start] += 0.1;
    let near = problem.linearise_near(&lay, &moved, &trial).expect("linearises");
    let fresh = problem.evaluate(&lay, &moved, Some(trial.z), true).expect("linearises");
    assert_eq!(near.z, fresh.z);
    assert_ne!(near.z, trial.z);
    let mut finer = problem.clone();
    finer.method = problem.method.refined(2);
    let other = finer.linearise_near(&lay, &params, &trial).expect("linearises");
    assert_eq!(other.z, finer.evaluate(&lay, &params, Some(trial.z), true).expect("linearises").z);
}

// ---------------------------------------------------------------------------------------------
// The fit never reads truth: same answer from the full scenario and from [rod] + [base] only.

/// The `[name]` table of a TOML text, verbatim (header to the next table header).
fn toml_table(text: &str, name: &str) -> Option<String> {
    let header = format!("[{name}]");
    let mut lines = text.lines().skip_while(|l| l.trim() != header);
    let first = lines.next()?;
    let body: Vec<&str> = lines.take_while(|l| !l.trim_start().starts_with('[')).collect();
    Some(format!("{first}\n{}\n", body.join("\n")))
}

fn write_points(path: &Path, points: &[Vector3<f64>]) {
    let mut text = String::from("x_m,y_m,z_m\n");
    for p in points {
        text.push_str(&format!("{:e},{:e},{:e}\n", p.x, p.y, p.z));
    }
    std::fs::write(path, text).expect("write points");
}

fn estimate_json(rod: &Path, points: &Path, out: &Path) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_rodload"))
        .args(["estimate", "--model", "dirac", "--terms", "1", "--rod"])
        .arg(rod)
        .arg("--points")
        .arg(points)
        .arg("--out")
        .arg(out)
        .output()
        .expect("run rodload");
    assert!(
        o.status.success(),
        "rodload estimate --rod {} failed:\n{}",
        rod.display(),
        String::from_utf8_lossy(&o.stderr)
    );
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out).expect("read JSON")).expect("estimate output is JSON");
    v.as_object_mut().expect("JSON object").remove("elapsed_s").expect("elapsed_s present");
    v
}

#[test]
fn fit_reads_only_rod_and_base() {
    let tmp = Scratch::in_suite("estimate", "fit_reads_only_rod_and_base");
    let full = scenario_path("paper/table1_test01.toml");
    let text = std::fs::read_to_string(&full).expect("read scenario");
    assert!(text.contains("[[peg]]") && text.contains("[observation]"));
    let rod = toml_table(&text, "rod").expect("[rod] table");
    let base = toml_table(&text, "base")
        .unwrap_or_else(|| "[base]\nposition_m = [0.0, 0.0, 0.0]\neuler_xyz_rad = [0.0, 0.0, 0.0]\n".into());
    let rod_only = tmp.path("rod_only.toml");
    std::fs::write(&rod_only, format!("{rod}\n{base}")).expect("write rod file");
    // Its rod is the same rod.
    let (a, b) = (Scenario::from_path(&full).unwrap(), Scenario::from_path(&rod_only).unwrap());
    assert!(b.pegs.is_empty() && !a.pegs.is_empty());
    assert_eq!(format!("{:?}", a.rod), format!("{:?}", b.rod));

    let gt = truth::solve(&a).expect("solve");
    let points = tmp.path("points.csv");
    write_points(&points, &gt.observation.points_m);
    let from_full = estimate_json(&full, &points, &tmp.path("full.json"));
    let from_rod = estimate_json(&rod_only, &points, &tmp.path("rod.json"));
    assert_eq!(from_full, from_rod, "the estimate depends on more than [rod] and [base]");
    // And it is an estimate of the right load.
    let s = from_full["loads"][0]["s_m"].as_f64().expect("loads[0].s_m");
    assert!((s - gt.contacts[0].s_m).abs() < 5e-3, "estimated at {s} m, true {} m", gt.contacts[0].s_m);
}

// ---------------------------------------------------------------------------------------------
// The noisy default observation.

#[test]
fn sequential_on_default_noise_finds_one_load() {
    let scenario = paper("table1_test01");
    assert!((scenario.observation.noise_sd_m - 8e-5).abs() < 1e-18, "default noise 0.08 mm");
    let gt = truth::solve(&scenario).expect("solve");
    let problem = fit_problem(&scenario, &gt.observation.points_m);
    let tol = dirac::default_tolerance_m(&problem.observed);
    let seq = dirac::sequential(&problem, tol, 4, &LmOptions::default()).expect("sequential");
    let est: Vec<PointForce> = seq.fit.forces.iter().map(|f| PointForce { s_m: f.s_m, force_n: f.force_n }).collect();
    let truth = true_loads(&gt);
    let score = metrics::score_point_forces(&truth, &est);
    let ds = score.location_err_m[0].expect("matched");
    let dm = score.magnitude_rel[0].expect("matched");
    println!(
        "default noise: tolerance {tol:.3e} m (noise RMS {:.3e} m), RMS by N {:?} m; s {:.3} mm (true {:.3} mm), \
         location error {:.3} mm, |F| {:.4} N (true {:.4} N), magnitude error {:.3} %, resultant error {:.3} %",
        rodload::estimate::selection::noise_rms_m(&problem.observed.points_m),
        seq.rms_by_terms_m,
        est[0].s_m * 1e3,
        truth[0].s_m * 1e3,
        ds * 1e3,
        est[0].force_n.norm(),
        truth[0].force_n.norm(),
        dm * 100.0,
        score.resultant_rel * 100.0
    );
    assert!(seq.reached, "tolerance not reached: {:?}", seq.rms_by_terms_m);
    assert!(score.count_correct, "found {} loads, true 1", est.len());
    assert!(ds < 2e-3, "location error {ds} m");
    assert!(dm < 0.03, "magnitude error {dm}");
}

// ---------------------------------------------------------------------------------------------
// The Fourier model.

/// Noise-free shape of the 0.2 m wire under a smooth follower load that is itself a Fourier
/// series of order 2, observed with a misregistered base: the order-2 fit (no roughness
/// penalty) recovers every coefficient and the registration.
#[test]
fn fourier_recovers_a_smooth_distributed_load_and_the_registration() {
    use rodload::estimate::fourier;
    use rodload::rod::FourierSeries;
    let scenario = paper("table1_test01");
    let rod = scenario.rod.clone();
    let l = rod.length_m;
    // f_x = 8 + 6 sin(πs/L) − 4 cos(2πs/L) N/m, f_y = 1.5 sin(2πs/L) N/m (a few newtons in all).
    let order = 2;
    let mut coefficients = vec![0.0; FourierSeries::len_for(order)];
    let series = FourierSeries { order, length_m: l, coefficients: coefficients.clone() };
    coefficients[series.coefficient_index(0, 0)] = 8.0;
    coefficients[series.coefficient_index(0, 1)] = 6.0;
    coefficients[series.coefficient_index(0, 4)] = -4.0;
    coefficients[series.coefficient_index(1, 2)] = 1.5;
    let truth_loads =
        LoadSet::none().with_series(FourierSeries { order, length_m: l, coefficients: coefficients.clone() }).unwrap();
    let base = scenario.base;
    let mut opts = ShootingOptions::new(&rod);
    opts.method = Method::rk4_steps(l, 100);
    let sol = rodload::rod::solve_cantilever(&rod, &base, &truth_loads, &opts).unwrap();
    let y0 = sol.initial_state(&base);
    // Observation: noise-free, jittered arc lengths, misregistered.
    let mut spec = scenario.observation;
    spec.noise_sd_m = 0.0;
    spec.base_offset_m = Vector3::from(OFFSET_M);
    spec.base_rotation_rad = Vector3::from(ROTATION_RAD);
    let obs = rodload::observe::observe(&spec, l, &base.position_m, |s| {
        shooting::sample(&rod, &truth_loads, opts.method, &y0, s).map(|v| v.iter().map(|x| x.p_m).collect())
    })
    .unwrap();
    assert!(obs.true_s_m[0] == 0.0 && obs.true_s_m[obs.true_s_m.len() - 1] == l, "the gauge needs points at both ends");
    let problem = FitProblem {
        rod: rod.clone(),
        base,
        base_euler_xyz_rad: scenario.base_euler_xyz_rad,
        known: LoadSet::none(),
        observed: ObservedPoints::new(obs.points_m.clone(), l, "test").unwrap(),
        method: Method::rk4_steps(l, 100),
        keep_out_m: 0.0,
        base_known: false,
        fit_tension: false,
        direction: None,
        max_force_n: None,
    };
    let fit = fourier::fit(&problem, &FourierWeights::NONE, order, &LmOptions::default()).unwrap();
    let got = fit.params.globals.rows(fit.layout.model().start, fit.layout.model_len()).into_owned();
    let want = DVector::from_vec(coefficients);
    let err = (&got - &want).amax();
    println!("fourier: rms {:.2e} m, worst coefficient error {err:.2e} N/m, {:?}", fit.rms_m(), fit.report.termination);
    assert!(fit.rms_m() < 1e-9, "noise-free data must fit: rms {:e}", fit.rms_m());
    assert!(err < 1e-4, "coefficients off by {err:e} N/m (largest 8 N/m)");
    // The resultant ∫f ds (trapezoid on 401 samples) equals the true base force, seen in the
    // misregistered frame of the data.
    let r_mis = so3::euler_xyz_to_matrix(&Vector3::from(ROTATION_RAD));
    let rel = (fit.resultant_n - r_mis * sol.base_force_n).norm() / sol.base_force_n.norm();
    println!(
        "resultant: {:.4} N vs {:.4} N, relative difference {rel:.1e}",
        fit.resultant_n.norm(),
        sol.base_force_n.norm()
    );
    assert!(rel < 1e-4);
    let fitted = problem.base_pose(&fit.layout, &fit.params.globals);
    assert!((fitted.position_m - (base.position_m + Vector3::from(OFFSET_M))).norm() < 1e-8);
}

/// The Fourier coefficient columns of the exact Jacobian against central differences.
#[test]
fn fourier_jacobian_matches_central_differences() {
    let scenario = paper("table1_test01");
    let (scenario, gt) = noise_free(scenario, [0.0; 3], [0.0; 3]);
    let problem = fit_problem(&scenario, &gt.observation.points_m);
    let lay = ParamLayout::fitted_base(problem.observed.len(), ModelKind::Fourier { order: 3 });
    let mut g = DVector::zeros(lay.globals_len());
    g[lay.theta().start] = 0.05;
    for (i, j) in lay.model().enumerate() {
        g[j] = 3.0 * ((i as f64) * 1.3).sin();
    }
    let params = FitParams { globals: g.clone(), alpha: DVector::zeros(problem.observed.len()) };
    let ev = problem.evaluate(&lay, &params, None, true).unwrap();
    let jac = ev.jacobian.as_ref().unwrap();
    let flat = |v: &[Vector3<f64>]| DVector::from_iterator(3 * v.len(), v.iter().flat_map(|x| x.iter().copied()));
    let mut worst: f64 = 0.0;
    for j in lay.model() {
        let h = 1e-5;
        let (mut gp, mut gm) = (g.clone(), g.clone());
        gp[j] += h;
        gm[j] -= h;
        let rp = flat(
            &problem
                .evaluate(&lay, &FitParams { globals: gp, alpha: params.alpha.clone() }, Some(ev.z), false)
                .unwrap()
                .residuals,
        );
        let rm = flat(
            &problem
                .evaluate(&lay, &FitParams { globals: gm, alpha: params.alpha.clone() }, Some(ev.z), false)
                .unwrap()
                .residuals,
        );
        let fd = (rp - rm) / (2.0 * h);
        worst = worst.max((&fd - jac.column(j)).norm() / jac.column(j).norm());
    }
    println!("fourier jacobian: worst column relative error {worst:.2e}");
    assert!(worst < 1e-6);
}

/// A second method: the same fit with a forward-difference Jacobian converges to the same
/// optimum as with the exact one.
#[test]
fn finite_difference_fit_agrees_with_exact_fit() {
    let (scenario, gt) = noise_free(paper("table1_test05"), [0.0; 3], [0.0; 3]);
    let problem = fit_problem(&scenario, &gt.observation.points_m);
    let exact = dirac::fit_n(&problem, 1, 0.0, &LmOptions::default()).unwrap();
    let fd = dirac::fit_n(&problem, 1, 0.0, &LmOptions { finite_differences: true, ..LmOptions::default() }).unwrap();
    let (a, b) = (exact.forces[0], fd.forces[0]);
    println!(
        "exact: {:.6} mm {:.6} N; finite differences: {:.6} mm {:.6} N",
        a.s_m * 1e3,
        a.force_n.norm(),
        b.s_m * 1e3,
        b.force_n.norm()
    );
    assert!((a.s_m - b.s_m).abs() < 1e-5);
    assert!((a.force_n - b.force_n).norm() < 1e-4 * a.force_n.norm());
}

/// The Fourier fit with roughness only (the fast setting) on default noise: few iterations,
/// a stationary point of the penalised cost, and the tip conditions |c| ≤ 1e-8 of the load scale
/// on the discretisation the residuals use (the flag the CLI reports).
#[test]
fn fourier_on_default_noise_converges_fast_and_honestly() {
    fourier_converges(FourierPenalty::ROUGHNESS_ONLY, 15);
}

/// The same for the default (sparse) penalty, whose smoothed L1 term takes more iterations.
#[test]
fn sparse_fourier_on_default_noise_converges_honestly() {
    fourier_converges(FourierPenalty::DEFAULT, 30);
}

fn fourier_converges(penalty: FourierPenalty, max_iterations: usize) {
    use rodload::estimate::fourier;
    for (name, order) in [("table1_test05", 5), ("table1_test05", 21), ("table1_test10", 21), ("table1_test10", 40)] {
        let scenario = paper(name);
        let gt = truth::solve(&scenario).expect("solve");
        let l = scenario.rod.length_m;
        let observed = ObservedPoints::new(gt.observation.points_m.clone(), l, name).unwrap();
        let p = FitProblem::new(scenario.fit_setup(false).unwrap(), observed, 100, 0.05 * l);
        let weights = FourierWeights::of(&p, penalty);
        let fit = fourier::fit(&p, &weights, order, &LmOptions::default()).unwrap();
        let ev = &fit.report.evaluation;
        let scale = fit.resultant_n.norm() + p.rod.force_scale_n();
        // Gradient of the penalised cost in the globals, relative to ‖J‖‖r‖.
        let jac = ev.jacobian.as_ref().unwrap();
        let r = DVector::from_iterator(3 * ev.residuals.len(), ev.residuals.iter().flat_map(|v| v.iter().copied()));
        let mut g = jac.transpose() * &r;
        if let Some((pen, w)) = p.penalty_rows(&fit.layout, &weights, &fit.params.globals) {
            g += w.transpose() * pen;
        }
        let grad = g.amax() / (jac.amax() * r.norm());
        println!(
            "{name} N = {order}: {:?}, {} iterations, |c| {:.2e} N (scale {scale:.2} N), gradient {grad:.1e}, rms {:.4} mm",
            fit.report.termination,
            fit.report.iterations,
            ev.constraint_n,
            fit.rms_m() * 1e3
        );
        assert!(fit.report.termination.converged());
        assert!(ev.constraint_n <= 1e-8 * scale, "|c| = {:e} N", ev.constraint_n);
        assert!(fit.report.iterations <= max_iterations, "{} iterations", fit.report.iterations);
        assert!(grad < 1e-4, "not stationary: relative gradient {grad:e}");
        // The tip conditions on the residuals' own discretisation, recomputed independently.
        let again = p.evaluate(&fit.layout, &fit.params, Some(ev.z), false).unwrap();
        assert!(again.constraint_n <= 1e-8 * scale);
    }
}

/// The fit problem of a paper case's default noisy points, RK4 with 100 steps, the keep-out
/// `keep_out_fraction` of the rod.
fn penalty_problem(name: &str, keep_out_fraction: f64) -> FitProblem {
    let scenario = paper(name);
    let gt = truth::solve(&scenario).expect("solve");
    let l = scenario.rod.length_m;
    let observed = ObservedPoints::new(gt.observation.points_m.clone(), l, "t").unwrap();
    FitProblem::new(scenario.fit_setup(false).unwrap(), observed, 100, keep_out_fraction * l)
}

/// Globals with the Fourier load f_x = 2 sin(πs/L) − 1 + 0.5 cos(3πs/L), f_y = 0.2 sin(2πs/L),
/// whose magnitude passes through zero.
fn crossing_load(layout: &ParamLayout, order: usize, l: f64) -> DVector<f64> {
    let series = rodload::rod::FourierSeries { order, length_m: l, coefficients: vec![0.0; 4 * order + 2] };
    let at = |dir: usize, b: usize| layout.model().start + series.coefficient_index(dir, b);
    let mut g = DVector::zeros(layout.globals_len());
    g[at(0, 0)] = -1.0;
    g[at(0, 1)] = 2.0;
    g[at(0, order + 3)] = 0.5;
    g[at(1, 2)] = 0.2;
    g
}

/// (f(g + h e_j) − f(g − h e_j)) / 2h with h = 1e-6.
fn central_difference(g: &DVector<f64>, j: usize, f: impl Fn(&DVector<f64>) -> DVector<f64>) -> DVector<f64> {
    let h = 1e-6;
    let (mut gp, mut gm) = (g.clone(), g.clone());
    gp[j] += h;
    gm[j] -= h;
    (f(&gp) - f(&gm)) / (2.0 * h)
}

/// The sparsity rows of the Fourier penalty: for a constant load |p|² = λ L ψ(|f|) exactly
/// (the closed form of λ ∫ ψ(|f|) ds; trapezoid weights sum to L), and their Jacobian W = ∂p/∂g
/// matches central differences at a load whose magnitude passes through zero.
#[test]
fn sparsity_penalty_value_and_jacobian() {
    use rodload::estimate::problem::sparsity_psi;
    use rodload::rod::FourierSeries;
    // No keep-out: no clamp rows; no roughness: its rows are zero.
    let p = penalty_problem("table1_test05", 0.0);
    let l = p.rod.length_m;
    let (lambda, eps) = (2.5e-9, 0.3);
    let mut w8 = FourierWeights { sparsity: lambda, sparsity_epsilon_n_per_m: eps, ..FourierWeights::NONE };
    let order = 7;
    let layout = ParamLayout::fitted_base(p.observed.len(), ModelKind::Fourier { order });
    let series = FourierSeries { order, length_m: l, coefficients: vec![0.0; 4 * order + 2] };
    let at = |dir: usize, b: usize| layout.model().start + series.coefficient_index(dir, b);
    let mut g = DVector::zeros(layout.globals_len());
    g[at(0, 0)] = 3.0;
    g[at(1, 0)] = -4.0;
    let (pen, _) = p.penalty_rows(&layout, &w8, &g).expect("rows");
    let closed = lambda * l * sparsity_psi(5.0, eps);
    assert!((pen.norm_squared() - closed).abs() < 1e-12 * closed, "{} vs {closed}", pen.norm_squared());
    // Per-sample multipliers (the pruning's): all 2 doubles the value; 2 on the first half of
    // the samples only multiplies it by (2 · half + rest) / all in trapezoid weights.
    let samples = rodload::estimate::problem::sparsity_samples_s_m(order, l);
    w8.sparsity_sample_weights = vec![2.0; samples.len()];
    let (pen2, _) = p.penalty_rows(&layout, &w8, &g).expect("rows");
    assert!((pen2.norm_squared() - 2.0 * closed).abs() < 1e-12 * closed);
    let n = samples.len();
    w8.sparsity_sample_weights = (0..n).map(|j| if j < n / 2 { 2.0 } else { 1.0 }).collect();
    let (pen3, _) = p.penalty_rows(&layout, &w8, &g).expect("rows");
    let trap = |j: usize| if j == 0 || j + 1 == n { 0.5 } else { 1.0 };
    let total: f64 = (0..n).map(trap).sum();
    let weighted: f64 = (0..n).map(|j| trap(j) * w8.sparsity_sample_weights[j]).sum();
    assert!((pen3.norm_squared() - closed * weighted / total).abs() < 1e-12 * closed);
    w8.sparsity_sample_weights.clear();
    let g = crossing_load(&layout, order, l);
    let (_, w) = p.penalty_rows(&layout, &w8, &g).expect("rows");
    let mut worst: f64 = 0.0;
    for j in 0..layout.globals_len() {
        let d = central_difference(&g, j, |x| p.penalty_rows(&layout, &w8, x).unwrap().0);
        worst = worst.max((d - w.column(j)).amax() / w.amax());
    }
    println!("sparsity rows: worst relative Jacobian error {worst:.2e}");
    assert!(worst < 1e-7, "{worst:e}");
}

/// The penalty's cost and gradient without its rows (`PenaltyModel::cost_gradient`, what the
/// held model's minimiser evaluates) against the rows: |p|² and 2 Wᵀp, and the gradient against
/// central differences of the cost, with all three penalties on (clamp prior, roughness,
/// sparsity with pruning multipliers) at a load that crosses zero; and the rows alone
/// (`PenaltyModel::values`, for the solver's trials) bit for bit.
#[test]
fn penalty_cost_gradient_matches_its_rows() {
    use rodload::rod::FourierSeries;
    let p = penalty_problem("table1_test10", 0.05);
    let l = p.rod.length_m;
    let mut w8 = FourierWeights::of(&p, FourierPenalty::DEFAULT);
    let order = 9;
    let n = rodload::estimate::problem::sparsity_samples_s_m(order, l).len();
    w8.sparsity_sample_weights = (0..n).map(|j| if j % 3 == 0 { 10.0 } else { 1.0 }).collect();
    assert!(w8.roughness > 0.0 && w8.clamp > 0.0 && w8.sparsity > 0.0);
    let layout = ParamLayout::fitted_base(p.observed.len(), ModelKind::Fourier { order });
    let series = FourierSeries { order, length_m: l, coefficients: vec![0.0; 4 * order + 2] };
    let at = |dir: usize, b: usize| layout.model().start + series.coefficient_index(dir, b);
    let mut g = crossing_load(&layout, order, l);
    g[at(1, order + 1)] = -0.7;
    g[0] = 0.01; // a base pose column, which the penalty does not see
    let model = p.penalty_model(&layout, &w8).expect("penalties");
    let (pen, w) = model.rows(&g);
    // The rows without their Jacobian are the same values.
    let bits = |v: &DVector<f64>| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&model.values(&g)), bits(&pen));
    let (cost, grad) = model.cost_gradient(&g);
    assert!((cost - pen.norm_squared()).abs() <= 1e-13 * cost, "{cost} vs {}", pen.norm_squared());
    let from_rows = 2.0 * w.tr_mul(&pen);
    assert!((&grad - &from_rows).amax() <= 1e-12 * from_rows.amax(), "{grad} vs {from_rows}");
    assert!(grad[0] == 0.0 && grad.amax() > 0.0);
    let mut worst: f64 = 0.0;
    for j in 0..layout.globals_len() {
        let d = central_difference(&g, j, |x| DVector::from_element(1, model.cost_gradient(x).0))[0];
        worst = worst.max((d - grad[j]).abs() / grad.amax());
    }
    println!("penalty gradient: worst relative error against central differences {worst:.2e}");
    assert!(worst < 1e-7, "{worst:e}");
}

/// The default Fourier model (sparse, lobes below 3 σ pruned) against the same without pruning
/// and the roughness-only setting (second estimators) on the paper's 18 single loads with
/// default noise (seed 1): the default's mean peak location error is under the issue's 5 mm
/// and its mean magnitude error under the issue's 5% and below the unpruned one's; the
/// unpruned sparse fit beats roughness only on both.
#[test]
fn pruned_and_sparse_fourier_beat_roughness_only_on_point_loads() {
    use rodload::trial::{self, TrialModel};
    let order = rodload::run::FOURIER_ORDER;
    let unpruned = FourierPenalty { prune_z: 0.0, ..FourierPenalty::DEFAULT };
    let settings = [FourierPenalty::DEFAULT, unpruned, FourierPenalty::ROUGHNESS_ONLY];
    let (mut loc, mut mag) = ([0.0; 3], [0.0; 3]);
    let cases = 18;
    for k in 1..=cases {
        let scenario = paper(&format!("table1_test{k:02}"));
        let gt = truth::solve(&scenario).expect("solve");
        for (i, penalty) in settings.into_iter().enumerate() {
            let model = TrialModel::Fourier { order, penalty };
            let t = trial::run(&scenario, &gt, &gt.observation, &model).expect("fits");
            assert!(t.converged, "test {k} {penalty:?}: not converged");
            loc[i] += t.score.location_err_m[0].expect("matched") / cases as f64;
            mag[i] += t.score.magnitude_rel[0].expect("matched") / cases as f64;
        }
    }
    println!(
        "mean location error: pruned {:.2} mm, sparse {:.2} mm, roughness only {:.2} mm; magnitude {:.2}%, {:.2}%, \
         {:.2}%",
        loc[0] * 1e3,
        loc[1] * 1e3,
        loc[2] * 1e3,
        mag[0] * 100.0,
        mag[1] * 100.0,
        mag[2] * 100.0
    );
    assert!(loc[0] < 5e-3, "pruned location {:.2} mm", loc[0] * 1e3);
    assert!(mag[0] < 0.05 && mag[0] < mag[1], "pruned magnitude {:.2}%", mag[0] * 100.0);
    assert!(loc[1] < loc[2] && mag[1] < mag[2]);
}

/// A paper case's default noisy points with the default (sparse) Fourier penalty of order
/// [`rodload::run::FOURIER_ORDER`], as the pipeline fits them: the problem, the noise level σ̂
/// [m], the layout and the start (zero load, the nominal base pose).
fn sparse_fourier_start(name: &str) -> (FitProblem, FourierWeights, f64, ParamLayout, FitParams) {
    let scenario = paper(name);
    let gt = truth::solve(&scenario).expect("solve");
    let l = scenario.rod.length_m;
    let observed = ObservedPoints::new(gt.observation.points_m.clone(), l, name).expect("valid points");
    let problem = FitProblem::new(
        scenario.fit_setup(false).expect("setup"),
        observed,
        rodload::trial::FIT_STEPS,
        rodload::trial::KEEP_OUT_FRACTION * l,
    );
    let weights = FourierWeights::of(&problem, FourierPenalty::DEFAULT);
    let noise = rodload::estimate::selection::noise_rms_m(&problem.observed.points_m);
    let order = rodload::run::FOURIER_ORDER;
    let layout = ParamLayout::fitted_base(problem.observed.len(), ModelKind::Fourier { order });
    let mut start = FitParams { globals: DVector::zeros(layout.globals_len()), alpha: DVector::zeros(layout.points) };
    start.globals.rows_mut(layout.p0().start, 3).copy_from(&problem.base.position_m);
    start.globals[layout.theta().start] = problem.base_euler_xyz_rad.x;
    start.globals[layout.theta().start + 1] = problem.base_euler_xyz_rad.y;
    (problem, weights, noise, layout, start)
}

/// `LmOptions::defer_last_step` stops at the point of the last Jacobian with its converged
/// step left over, and `solver::take_last_step` then ends the solve exactly (the same bits) as
/// the solve without the option: the deferred report's evaluation is that of its own
/// parameters with their Jacobian (checked against a fresh evaluation), and the step left over
/// lowers the penalised cost by less than the stopping tolerance. A solve with other penalty
/// weights resumed from that report (`solver::resume`, reusing its factors of the data rows)
/// ends as one started afresh from its evaluation, bit for bit.
#[test]
fn deferred_last_step_completes_to_the_same_solve() {
    use rodload::estimate::{fourier, solver};
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for name in ["table1_test10", "table2_test4"] {
        let (problem, weights, _, layout, start) = sparse_fourier_start(name);
        let tolerance = fourier::sparse_cost_tolerance(problem.observed.len());
        let opts = LmOptions {
            cost_tolerance: tolerance,
            acceleration: solver::Acceleration::HeldModel,
            ..LmOptions::default()
        };
        let mut plain = start.clone();
        let whole = solver::solve(&problem, &layout, &weights, &mut plain, &opts).expect("fits");
        let deferring = LmOptions { defer_last_step: true, ..opts };
        let mut params = start.clone();
        let mut report = solver::solve(&problem, &layout, &weights, &mut params, &deferring).expect("fits");
        assert!(report.termination.converged(), "{name}: {:?}", report.termination);
        assert!(whole.last_step.is_none());
        let (next, next_ev) = report.last_step.clone().expect("a step left over");
        // The evaluation belongs to the parameters returned, Jacobian included.
        let ev = &report.evaluation;
        let fresh = problem.evaluate(&layout, &params, Some(ev.z), true).expect("evaluates");
        let (j, jf) = (ev.jacobian.as_ref().expect("Jacobian"), fresh.jacobian.as_ref().expect("Jacobian"));
        assert!((j - jf).amax() <= 1e-9 * jf.amax(), "{name}: Jacobian of another point");
        let cost = |ev: &rodload::estimate::problem::Evaluation, p: &FitParams| {
            ev.sum_squares()
                + problem.penalty_rows(&layout, &weights, &p.globals).map_or(0.0, |(r, _)| r.norm_squared())
        };
        let (here, there) = (cost(ev, &params), cost(&next_ev, &next));
        println!(
            "{name}: the step left over lowers the cost by {:.2e} (tolerance {tolerance:.2e})",
            (here - there) / here
        );
        assert!(there < here && (here - there) / here < tolerance, "{name}: {here} → {there}");
        // Heavier sparsity on the second half of the rod, resumed and afresh.
        let samples =
            rodload::estimate::problem::sparsity_samples_s_m(rodload::run::FOURIER_ORDER, problem.rod.length_m);
        let heavier = FourierWeights {
            sparsity_sample_weights: samples
                .iter()
                .map(|&s| if s > 0.5 * problem.rod.length_m { 10.0 } else { 1.0 })
                .collect(),
            ..weights.clone()
        };
        let (mut resumed, mut afresh) = (params.clone(), params.clone());
        let a = solver::resume(&problem, &layout, &heavier, &mut resumed, report.clone(), &opts).expect("fits");
        let b = solver::solve_from(&problem, &layout, &heavier, &mut afresh, report.evaluation.clone(), &opts)
            .expect("fits");
        assert_eq!(bits(resumed.globals.as_slice()), bits(afresh.globals.as_slice()), "{name}: resumed globals");
        assert_eq!(bits(resumed.alpha.as_slice()), bits(afresh.alpha.as_slice()), "{name}: resumed offsets");
        assert_eq!((a.iterations, a.evaluations), (b.iterations, b.evaluations), "{name}: resumed counts");
        assert!(bits(resumed.globals.as_slice()) != bits(params.globals.as_slice()), "{name}: the weights matter");
        solver::take_last_step(&problem, &layout, &mut params, &mut report, &opts).expect("evaluates");
        assert!(report.last_step.is_none());
        assert_eq!(report.termination, whole.termination, "{name}: termination");
        assert_eq!(bits(params.globals.as_slice()), bits(plain.globals.as_slice()), "{name}: globals");
        assert_eq!(bits(params.alpha.as_slice()), bits(plain.alpha.as_slice()), "{name}: offsets");
        let (a, b) = (&report.evaluation, &whole.evaluation);
        assert_eq!(bits(a.jacobian.as_ref().expect("J").as_slice()), bits(b.jacobian.as_ref().expect("J").as_slice()));
        assert_eq!(bits(a.z.as_slice()), bits(b.z.as_slice()), "{name}: base wrench");
        assert_eq!((report.iterations, report.evaluations), (whole.iterations, whole.evaluations), "{name}: counts");
        // Resumed from the completed report: its factors (of the Jacobian before the step) must
        // not be reused for the Jacobian after it.
        let (mut resumed, mut afresh) = (params.clone(), params.clone());
        let a = solver::resume(&problem, &layout, &heavier, &mut resumed, report.clone(), &opts).expect("fits");
        let b = solver::solve_from(&problem, &layout, &heavier, &mut afresh, report.evaluation.clone(), &opts)
            .expect("fits");
        assert_eq!(bits(resumed.globals.as_slice()), bits(afresh.globals.as_slice()), "{name}: resumed after the step");
        assert_eq!(
            (a.iterations, a.evaluations),
            (b.iterations, b.evaluations),
            "{name}: resumed counts after the step"
        );
    }
}

/// `fourier::fit_pruned` when it prunes nothing (z → 0: no lobe is that insignificant) is the
/// plain sparse fit, bit for bit, counts and termination included: its first fit's deferred
/// step is taken as the plain fit takes it.
#[test]
fn pruned_fit_without_pruning_is_the_plain_fit() {
    use rodload::estimate::fourier;
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    for name in ["table1_test10", "table1_test16", "table2_test4"] {
        let (problem, weights, _, _, _) = sparse_fourier_start(name);
        let order = rodload::run::FOURIER_ORDER;
        let plain = fourier::fit(&problem, &weights, order, &LmOptions::default()).expect("fits");
        let pruned = rodload::estimate::prune::fit_pruned(&problem, &weights, order, &LmOptions::default(), 1e-12)
            .expect("fits");
        assert_eq!(pruned.pruned_lobes, 0, "{name}");
        assert_eq!(bits(pruned.params.globals.as_slice()), bits(plain.params.globals.as_slice()), "{name}: globals");
        assert_eq!(bits(pruned.params.alpha.as_slice()), bits(plain.params.alpha.as_slice()), "{name}: offsets");
        let (a, b) = (&pruned.report, &plain.report);
        assert_eq!(
            (a.termination, a.iterations, a.evaluations),
            (b.termination, b.iterations, b.evaluations),
            "{name}"
        );
        assert!(a.last_step.is_none() && a.evaluation.jacobian.is_some(), "{name}: a finished fit");
        assert_eq!(bits(pruned.resultant_n.as_slice()), bits(plain.resultant_n.as_slice()), "{name}: resultant");
    }
}

/// Holding the Jacobian over the tail of a sparse Fourier fit (`Acceleration::HoldJacobian`),
/// and minimising the held model (`Acceleration::HeldModel`, the Fourier default), reach
/// the optimum of the same fit relinearised at every step: the penalised cost within 0.2 χ²
/// units σ̂² (each fit stops once a step gains less than 0.05), the highest peak of |f| within
/// its own 1-σ location and the resultant |n0| within its own 1-σ (the penalised cost is flat
/// along both: on table1_test03 0.5 σ of |n0| for 0.004 χ² units, on table1_test16's 0.11 N
/// load 1.1 mm of the peak, 0.5 σ, for 0.008 units), with fewer evaluations.
#[test]
fn held_jacobian_reaches_the_optimum_of_fresh_linearisations() {
    use rodload::estimate::{fourier, solver};
    let order = rodload::run::FOURIER_ORDER;
    for name in ["table1_test03", "table1_test10", "table1_test16", "table2_test4"] {
        let (problem, weights, noise, layout, start) = sparse_fourier_start(name);
        let l = problem.rod.length_m;
        let tolerance = fourier::sparse_cost_tolerance(problem.observed.len());
        let outcome = |reuse: bool, solve_held_model: bool| {
            let opts = LmOptions {
                cost_tolerance: tolerance,
                acceleration: match (reuse, solve_held_model) {
                    (false, _) => solver::Acceleration::None,
                    (true, false) => solver::Acceleration::HoldJacobian,
                    (true, true) => solver::Acceleration::HeldModel,
                },
                ..LmOptions::default()
            };
            let mut params = start.clone();
            let report = solver::solve(&problem, &layout, &weights, &mut params, &opts).expect("fits");
            assert!(report.termination.converged(), "{name}: {:?}", report.termination);
            assert!(report.evaluation.jacobian.is_some(), "{name}: the report carries the final Jacobian");
            let ev = &report.evaluation;
            let penalty =
                problem.penalty_rows(&layout, &weights, &params.globals).map_or(0.0, |(p, _)| p.norm_squared());
            let series = rodload::rod::FourierSeries {
                order,
                length_m: l,
                coefficients: params.globals.rows(layout.model().start, layout.model_len()).iter().copied().collect(),
            };
            // The highest sample of |f| on a 0.5 mm grid, refined by the parabola through it
            // and its neighbours.
            let m = |s: f64| {
                let (fx, fy) = series.value(s);
                fx.hypot(fy)
            };
            let step = l / 600.0;
            let top = (0..=600).max_by(|&a, &b| m(step * a as f64).total_cmp(&m(step * b as f64))).expect("samples");
            let peak_s = if top == 0 || top == 600 {
                step * top as f64
            } else {
                let (a, b, c) = (m(step * (top - 1) as f64), m(step * top as f64), m(step * (top + 1) as f64));
                step * (top as f64 + 0.5 * (a - c) / (a - 2.0 * b + c))
            };
            let c = rodload::estimate::conditioning::analyse(&problem, &layout, &weights, &params, ev)
                .expect("conditioning");
            let sd = rodload::estimate::conditioning::resultant_sd_n(&c, ev).expect("sd");
            let cost = ev.sum_squares() + penalty;
            let (n0, evaluations) = (ev.z.fixed_rows::<3>(0).norm(), report.evaluations);
            let fit = fourier::FourierFit::from_solution(&problem, weights.clone(), layout, params, report)
                .expect("describes");
            let s_sd = rodload::estimate::conditioning::fourier_peaks(|g| c.sd(g), &fit, 1)[0].s_sd_m.expect("sd");
            (cost, peak_s, n0, evaluations, sd, s_sd)
        };
        let fresh = outcome(false, false);
        for (label, held) in [("held", outcome(true, false)), ("held model", outcome(true, true))] {
            let chi2 = (held.0 - fresh.0) / (noise * noise);
            println!(
                "{name}, {label}: cost difference {chi2:.3} χ² units, peak {:.2} / {:.2} mm (1-σ {:.2} mm), |n0| {:.5} \
                 / {:.5} N (1-σ {:.4} N), evaluations {} / {}",
                fresh.1 * 1e3,
                held.1 * 1e3,
                fresh.5 * 1e3,
                fresh.2,
                held.2,
                fresh.4,
                fresh.3,
                held.3
            );
            assert!(chi2.abs() < 0.2, "{name}, {label}: cost differs by {chi2} χ² units");
            assert!((held.1 - fresh.1).abs() < fresh.5, "{name}, {label}: peaks {} and {} m", fresh.1, held.1);
            assert!((held.2 - fresh.2).abs() < fresh.4, "{name}, {label}: resultants {} and {} N", fresh.2, held.2);
            assert!(held.3 < fresh.3, "{name}, {label}: {} evaluations against {} fresh", held.3, fresh.3);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Issue 26 item 5: Fourier on an unloaded rod.

/// An unloaded nitinol wire (examples/nitinol's rod, no load) seen with 1 µm noise: the truth
/// is no load at all. Fourier at a fixed order with the clamp known listed noise-level lobes
/// as loads, some with `magnitude_sd_n: null` (5 µN at N = 21; 560, 329 and 94 µN at N = 8,
/// the last without a 1-σ). Every load must carry its 1-σ and be significant against it, and
/// on this rod there are none.
#[test]
fn issue_26_fourier_on_an_unloaded_rod_reports_no_load() {
    let tmp = Scratch::in_suite("estimate", "issue_26_fourier_on_an_unloaded_rod_reports_no_load");
    let rod = tmp.write(
        "wire.toml",
        "[rod]\nlength_m = 0.15\ndiameter_m = 0.5e-3\nyoungs_modulus_pa = 75e9\nshear_modulus_pa = 28.8e9\n\
         [observation]\npoints = 76\nnoise_sd_m = 1e-6\n",
    );
    let gt = truth::solve(&Scenario::from_path(&rod).expect("rod")).expect("solve");
    assert!(gt.contacts.is_empty());
    let points = tmp.path("points.csv");
    write_points(&points, &gt.observation.points_m);
    for terms in ["8", "21"] {
        let out = tmp.path(&format!("n{terms}.json"));
        let o = Command::new(env!("CARGO_BIN_EXE_rodload"))
            .args(["estimate", "--model", "fourier", "--known-base", "--terms", terms, "--rod"])
            .arg(&rod)
            .arg("--points")
            .arg(&points)
            .arg("--out")
            .arg(&out)
            .output()
            .expect("run rodload");
        let stderr = String::from_utf8_lossy(&o.stderr);
        assert!(o.status.success(), "N = {terms}: {stderr}");
        let j: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&out).expect("read")).expect("JSON");
        // Every lobe now has its 1-σ, so none can pass the test by lacking one.
        for lobe in j["lobes"].as_array().expect("lobes") {
            assert!(lobe["magnitude_sd_n"].as_f64().is_some_and(f64::is_finite), "N = {terms}: {lobe}");
        }
        let loads = j["loads"].as_array().expect("loads");
        assert!(loads.is_empty(), "N = {terms}: an unloaded rod, yet loads {loads:?}\n{stderr}");
        assert!(stderr.contains(&format!("Fourier N = {terms}: 0 loads")), "{stderr}");
    }
}
