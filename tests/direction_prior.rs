//! Issue 28 item 4: point forces along a known world direction (`estimate --direction`):
//! F_k = a_k d, 2 unknowns per force. References: central differences of the forward solution
//! (the magnitude's and the location's tangent columns, and the fit's Jacobian), a noise-free
//! shape of two hung weights (the directed model holds exactly), the sliding fit over seeds
//! (a stated rule) and the CLI's refusals.

use std::path::Path;
use std::process::Command;

use nalgebra::{Const, DVector, Dyn, OMatrix, Vector3};
#[path = "support/tendon_robot.rs"]
mod tendon_robot;
use rodload::math::so3;
use rodload::rod::equations::{PointColumns, RodOde};
use rodload::rod::integrate::{self, DynTangent};
use rodload::rod::state::{self, TDIM};
use rodload::rod::{self, BasePose, DistributedLoad, Frame, LoadSet, Method, PointLoad, Rod, TipWrench};
use rodload::scenario::Scenario;
use rodload::truth;
use rodload_estimate::layout::ModelKind;
use rodload_estimate::pipeline::{DiracCount, dirac};
use rodload_estimate::{FitParams, FitProblem, LmOptions};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// `scenarios/tendon/NAME.toml` observed at 11 points with `noise_m` of noise.
fn tendon(name: &str, noise_m: f64) -> Scenario {
    let path = root().join(format!("scenarios/tendon/{name}.toml"));
    let text = std::fs::read_to_string(&path).expect("reads");
    let head = text.split("[observation]").next().expect("has an observation");
    let text = format!("{head}[observation]\nseed = 1\npoints = 11\nnoise_sd_m = {noise_m:e}\n");
    Scenario::from_toml_str(&text, &path).expect("parses")
}

/// The fit problem of `sc`'s observation at `seed` (as a sweep's trial sees it), with every
/// point force along `direction` (unit) if given.
fn problem(sc: &Scenario, gt: &truth::GroundTruth, seed: u64, direction: Option<Vector3<f64>>) -> FitProblem {
    let mut spec = sc.observation;
    spec.seed = seed;
    let obs = truth::observe(sc, gt, &spec).expect("observes");
    let mut p = rodload::trial::fit_problem(sc, &obs).expect("problem");
    p.direction = direction.map(|d| d.normalize());
    p
}

/// The budget of unknowns (`layout::max_forces`: at most 0.9 × 2 N_p = 19 globals on 11 points,
/// 5 of them the base's) counts three per sliding force (c_x, c_y, β) and two per directed one
/// (a, β): 14 / 3 = 4 and 14 / 2 = 7 forces. The refusal names the limit before any fit.
#[test]
fn the_budget_counts_two_unknowns_a_directed_force() {
    let sc = tendon("one_straight", 1e-3);
    let gt = truth::solve(&sc).expect("solves");
    for (direction, max) in [(None, 4), (Some(Vector3::new(0.0, 1.0, 0.0)), 7)] {
        let p = problem(&sc, &gt, 1, direction);
        assert_eq!(p.unknowns_per_force(), if direction.is_some() { 2 } else { 3 });
        let Err(err) = dirac(&p, DiracCount::Fixed(max + 1), &LmOptions::default()) else {
            panic!("{} forces are over the budget", max + 1)
        };
        let msg = err.to_string();
        assert!(msg.contains(&format!("({max} forces)")), "{msg}");
    }
}

/// The tip state of `ode` from `y0` (RK4, 400 steps).
fn tip_state(ode: &RodOde, y0: &state::Y) -> state::Y {
    let mut y = *y0;
    let l = ode.length_m;
    integrate::integrate(ode, Method::rk4_steps(l, 400), &mut y, 0.0, l, &[], |_, _, _| {}).expect("integrates");
    y
}

/// The rod-level columns of a directed force F = a d (world frame, with an axial part at σ):
/// ∂y(L)/∂a (the jump δn = −d δa) and ∂y(L)/∂σ (y'(σ⁻) − y'(σ⁺) across the jump), integrated
/// with the state, against central differences of the tip state, under gravity and a second,
/// local point force (whose jump rotates with the rod), for two directions.
#[test]
fn directed_force_columns_match_central_differences() {
    let rod = Rod::spring_steel_wire(0.2);
    let l = rod.length_m;
    let base =
        BasePose { position_m: Vector3::zeros(), rotation: so3::euler_xyz_to_matrix(&Vector3::new(1.2, 0.3, -0.2)) };
    let y0 = base.initial_state(&Vector3::new(0.3, -0.2, -0.5), &Vector3::new(0.01, -0.02, 0.004));
    for d in [Vector3::new(0.0, 0.0, -1.0), Vector3::new(0.3, -0.5, 0.8).normalize()] {
        let loads_at = |sigma: f64, a: f64| {
            let directed = PointLoad { s_m: sigma, force_n: a * d, moment_nm: Vector3::zeros(), frame: Frame::Global };
            let local = PointLoad {
                s_m: 0.07,
                force_n: Vector3::new(0.4, -0.2, 0.0),
                moment_nm: Vector3::zeros(),
                frame: Frame::Local,
            };
            let gravity = DistributedLoad::uniform(0.0, l, Vector3::new(0.0, 0.0, -0.05), Frame::Global);
            LoadSet::new(l, vec![local, directed], vec![gravity], TipWrench::default()).expect("loads")
        };
        let (sigma, a) = (0.131, 0.7);
        let loads = loads_at(sigma, a);
        let columns = [PointColumns::default(), PointColumns { sigma: Some(0), force: [None; 3], along: Some((1, d)) }];
        let mut ode = RodOde::new(&rod, &loads);
        ode.point_columns = &columns;
        let mut t = DynTangent { y: y0, d: OMatrix::<f64, Const<TDIM>, Dyn>::zeros(2) };
        rod::tangents::integrate_tangents(&ode, Method::rk4_steps(l, 400), &mut t, 0.0, l, &[], |_, _, _, _| {})
            .expect("tangents");
        let h = 1e-6;
        for (j, (plus, minus)) in
            [(loads_at(sigma + h, a), loads_at(sigma - h, a)), (loads_at(sigma, a + h), loads_at(sigma, a - h))]
                .iter()
                .enumerate()
        {
            let fd = tendon_robot::state_difference(
                &tip_state(&RodOde::new(&rod, plus), &y0),
                &tip_state(&RodOde::new(&rod, minus), &y0),
                &so3::quat_to_matrix(&state::q(&t.y)),
                h,
            );
            let exact = t.d.column(j).into_owned();
            let rel = (fd - exact).norm() / exact.norm();
            eprintln!("d = {d:?}: column {} relative error {rel:.2e}", ["σ", "a"][j]);
            assert!(exact.norm() > 0.0 && rel < 1e-6, "column {j}: {rel:e}");
        }
        // The magnitude's column is the unit force's: it moves n by −d at the jump, with an
        // axial part (d·R e_z ≠ 0 here), which the local model of eq. (8) does not have.
        let ez = so3::quat_to_matrix(&state::q(&t.y)) * Vector3::z();
        assert!(d.dot(&ez).abs() > 0.05, "the direction has an axial part at the tip");
    }
}

/// The fit's Jacobian of a directed layout (a, β per force) against central differences of the
/// residuals, and ∂z/∂globals against those of the solved base wrench.
#[test]
fn directed_fit_jacobian_matches_central_differences() {
    let sc = tendon("slack_two_weights", 1e-3);
    let gt = truth::solve(&sc).expect("solves");
    let p = problem(&sc, &gt, 1, Some(Vector3::new(0.0, 0.0, -1.0)));
    let lay = p.layout(ModelKind::Dirac { forces: 2 });
    assert_eq!(lay.model, ModelKind::Directed { forces: 2 });
    assert_eq!((lay.magnitude().len(), lay.beta().len(), lay.cx().len(), lay.globals_len()), (2, 2, 0, 9));
    let l = p.rod.length_m;
    let mut g = DVector::zeros(lay.globals_len());
    p.set_base_start(&lay, &mut g);
    g[lay.theta().start] += 0.02;
    g[lay.magnitude().start] = 0.08;
    g[lay.magnitude().start + 1] = 0.07;
    g[lay.beta().start] = rodload_estimate::layout::beta_of_sigma(0.0917, p.keep_out_m, l);
    g[lay.beta().start + 1] = rodload_estimate::layout::beta_of_sigma(0.2083, p.keep_out_m, l);
    let np = p.observed.len();
    let alpha = DVector::from_fn(np, |i, _| if i == 0 { 0.0 } else { 0.3 * (1.3 * i as f64).sin() });
    let params = FitParams { globals: g.clone(), alpha };
    let ev = p.evaluate(&lay, &params, None, true).expect("evaluates");
    let jac = ev.jacobian.as_ref().expect("requested");
    let dz = ev.dz_dglobals.as_ref().expect("requested");
    let flat = |r: &[Vector3<f64>]| DVector::from_iterator(3 * r.len(), r.iter().flat_map(|v| v.iter().copied()));
    let at = |q: &FitParams| p.evaluate(&lay, q, Some(ev.z), false).expect("evaluates");
    for j in lay.magnitude().chain(lay.beta()) {
        let h = 1e-6 * (1.0 + g[j].abs());
        let (mut plus, mut minus) = (params.clone(), params.clone());
        plus.globals[j] += h;
        minus.globals[j] -= h;
        let (ep, em) = (at(&plus), at(&minus));
        let fd = (flat(&ep.residuals) - flat(&em.residuals)) / (2.0 * h);
        let rel = (jac.column(j) - &fd).norm() / fd.norm();
        let fdz = (ep.z - em.z) / (2.0 * h);
        let rel_z = (dz.column(j) - fdz).norm() / (fdz.norm() + 1e-6 * ev.z.norm());
        eprintln!("global {j}: jacobian column {rel:.2e}, dz column {rel_z:.2e}");
        assert!(fd.norm() > 0.0 && rel < 1e-6 && rel_z < 1e-6, "column {j}: {rel:e}, {rel_z:e}");
    }
}

/// Noise-free points of the two hung weights (0.1 N at 0.1 m, 0.05 N at 0.22 m, straight down,
/// the ten discs' weights and the rod's known), the clamp known: two directed forces along
/// (0, 0, −1) recover both to 1e-6 of their magnitude and their locations to 1e-6 of L (the
/// model holds exactly; the fit's RK4 against the simulation's own).
#[test]
fn noise_free_hung_weights_are_recovered_along_the_true_direction() {
    let sc = tendon("slack_two_weights", 0.0);
    let gt = truth::solve(&sc).expect("solves");
    let mut p = problem(&sc, &gt, 1, Some(Vector3::new(0.0, 0.0, -2.0)));
    p.base_known = true;
    let d = dirac(&p, DiracCount::Fixed(2), &LmOptions::default()).expect("fits");
    let f = &d.seq.fit.forces;
    let truth = [(0.1, Vector3::new(0.0, 0.0, -0.1)), (0.22, Vector3::new(0.0, 0.0, -0.05))];
    for (e, (s, force)) in f.iter().zip(truth) {
        let rel = (e.force_n - force).norm() / force.norm();
        eprintln!("s {:.9} m, F {:?} N: relative error {rel:.2e}", e.s_m, e.force_n);
        assert!(rel < 1e-6 && (e.s_m - s).abs() < 1e-6 * p.rod.length_m, "{e:?}");
        // The force's axial part is in the material frame's third component.
        assert!(e.local_n.z.abs() > 0.1 * force.norm(), "{:?}", e.local_n);
    }
}

fn rodload() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rodload"))
}

/// Bad `--direction` values and unsupported combinations are refused, each message naming
/// `--direction`; `track` has no such flag.
#[test]
fn bad_directions_and_combinations_are_refused() {
    let rod = root().join("scenarios/tendon/slack_two_weights.toml");
    // Refused before the points are read (the flags' checks come first).
    let points = root().join("examples/nitinol/points.csv");
    let cases: [(&[&str], &str); 7] = [
        (&["--model", "dirac", "--direction", "0,0,0"], "zero vector"),
        (&["--model", "dirac", "--direction", "0,nan,1"], "finite"),
        (&["--model", "dirac", "--direction", "0,1"], "three components"),
        (&["--model", "dirac", "--direction", "0,x,1"], "not a number"),
        (&["--model", "fourier", "--direction", "0,0,-1"], "--model dirac"),
        (&["--model", "auto", "--direction", "0,0,-1"], "--model dirac"),
        (&["--model", "dirac", "--at-discs", "--direction", "0,0,-1"], "--at-discs"),
    ];
    for (args, needle) in cases {
        let out = rodload()
            .args(["estimate", "--rod"])
            .arg(&rod)
            .arg("--points")
            .arg(&points)
            .args(args)
            .arg("--quiet")
            .output()
            .expect("runs");
        let err = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success(), "{args:?} accepted");
        assert!(err.contains("--direction") && err.contains(needle), "{args:?}: {err}");
    }
    let out = rodload().args(["track", "--direction", "0,0,-1"]).output().expect("runs");
    assert!(!out.status.success() && String::from_utf8_lossy(&out.stderr).contains("--direction"));
}

/// The true loads of `gt` (point loads, not the discs'), by arc length: (σ \[m\], F \[N\]).
fn true_forces(gt: &truth::GroundTruth) -> Vec<(f64, Vector3<f64>)> {
    gt.loads.point_loads().iter().map(|p| (p.s_m, p.force_n)).collect()
}

/// The stderr summary names both priors: the direction told (normalised) and how many forces
/// sit on the bound, by the JSON's own `at_bound`; without them neither line is printed.
#[test]
fn the_summary_names_the_priors() {
    let scratch = std::env::temp_dir().join(format!("rodload_direction_summary_{}", std::process::id()));
    let rod = root().join("scenarios/tendon/slack_two_weights.toml");
    let sim = rodload().arg("simulate").arg(&rod).arg("--out").arg(&scratch).arg("--no-plot").output().expect("runs");
    assert!(sim.status.success(), "{}", String::from_utf8_lossy(&sim.stderr));
    let json = scratch.join("est.json");
    let run = |extra: &[&str]| {
        let out = rodload()
            .args(["estimate", "--rod"])
            .arg(&rod)
            .arg("--points")
            .arg(scratch.join("points.csv"))
            .args(["--model", "dirac", "--out"])
            .arg(&json)
            .args(extra)
            .output()
            .expect("runs");
        assert!(out.status.code().is_some_and(|c| c <= 1), "{}", String::from_utf8_lossy(&out.stderr));
        String::from_utf8_lossy(&out.stderr).into_owned()
    };
    let err = run(&["--direction", "0,0,-2", "--max-force-n", "0.06"]);
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&json).expect("reads")).expect("JSON");
    let loads = v["loads"].as_array().expect("loads");
    let at = loads.iter().filter(|l| l["at_bound"] == true).count();
    assert!(err.contains("prior: every force along (0.000, 0.000, -1.000) (--direction)"), "{err}");
    assert!(err.contains(&format!("{at} of {} forces at the bound", loads.len())), "{err}");
    let plain = run(&[]);
    assert!(!plain.contains("--direction") && !plain.contains("--max-force-n"), "{plain}");
    let _ = std::fs::remove_dir_all(&scratch);
}

/// The fewest of `n` draws that a 2σ interval (coverage 95.45 %) may cover before the binomial
/// tail P(X < k) exceeds `alpha` (a false alarm of the coverage test at rate `alpha`).
fn binomial_floor(n: usize, alpha: f64) -> usize {
    let p: f64 = 0.9545;
    let ln_choose = |k: usize| (1..=k).map(|i| ((n + 1 - i) as f64 / i as f64).ln()).sum::<f64>();
    let pmf = |k: usize| (ln_choose(k) + k as f64 * p.ln() + (n - k) as f64 * (1.0 - p).ln()).exp();
    let mut tail = 0.0;
    for k in 0..=n {
        if tail + pmf(k) > alpha {
            return k;
        }
        tail += pmf(k);
    }
    n
}

/// Over 30 seeds of `one_straight` (0.15 N along +y at 0.17 m, its axial part included) at 1 mm,
/// the noise estimated, one force: along the true direction (0, 1, 0) the median error of the
/// force against the true full force is no larger than the sliding force's (whose model has no
/// axial part), and the 2σ interval of its magnitude covers the true |F| on at least the
/// binomial floor of 30 draws at a false-alarm rate of 1e-3 (the location's median error is
/// printed, not asserted: 5.0 mm both here, with the fit's 100 steps).
#[test]
fn along_the_true_direction_the_force_is_no_worse_than_sliding() {
    let sc = tendon("one_straight", 1e-3);
    let gt = truth::solve(&sc).expect("solves");
    let (s_true, f_true) = true_forces(&gt)[0];
    let opts = LmOptions::default();
    let (mut err, mut loc, mut covered) = ([Vec::new(), Vec::new()], [Vec::new(), Vec::new()], 0);
    for seed in 1..=30 {
        for (i, d) in [None, Some(Vector3::y())].into_iter().enumerate() {
            let p = problem(&sc, &gt, seed, d);
            let e = dirac(&p, DiracCount::Fixed(1), &opts).expect("fits");
            let f = &e.seq.fit.forces[0];
            err[i].push((f.force_n - f_true).norm());
            loc[i].push((f.s_m - s_true).abs());
            if i == 1 {
                let u = &e.uncertainty.as_ref().expect("σ").loads[0];
                covered += usize::from((u.magnitude_n - f_true.norm()).abs() <= 2.0 * u.magnitude_sd_n);
            }
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        0.5 * (v[v.len() / 2 - 1] + v[v.len() / 2])
    };
    let (e_slide, e_dir) = (median(&mut err[0]), median(&mut err[1]));
    let (l_slide, l_dir) = (median(&mut loc[0]), median(&mut loc[1]));
    let floor = binomial_floor(30, 1e-3);
    eprintln!(
        "|F − F_true| median: sliding {:.1} mN, directed {:.1} mN; location median: sliding {:.1} mm, directed \
         {:.1} mm; 2σ coverage of |F| {covered}/30 (floor {floor})",
        1e3 * e_slide,
        1e3 * e_dir,
        1e3 * l_slide,
        1e3 * l_dir
    );
    assert!(e_dir <= e_slide, "{e_dir} > {e_slide}");
    assert!(covered >= floor, "{covered} < {floor}");
}

/// Over 30 seeds of the two hung weights at 1 mm (the noise estimated, the count by the F-test:
/// 11 points resolve one force, rarely two), the directed fit's resultant ΣF̂ is no farther from
/// the true 0.15 N (straight down, full vectors) than the sliding fit's, in the median.
#[test]
fn hung_weights_resultant_is_no_worse_along_the_true_direction() {
    let sc = tendon("slack_two_weights", 1e-3);
    let gt = truth::solve(&sc).expect("solves");
    let total: Vector3<f64> = true_forces(&gt).iter().map(|f| f.1).sum();
    let opts = LmOptions::default();
    let mut err = [Vec::new(), Vec::new()];
    for seed in 1..=30 {
        for (i, d) in [None, Some(-Vector3::z())].into_iter().enumerate() {
            let p = problem(&sc, &gt, seed, d);
            let e = dirac(&p, DiracCount::DEFAULT, &opts).expect("fits");
            let sum: Vector3<f64> = e.seq.fit.forces.iter().map(|f| f.force_n).sum();
            err[i].push((sum - total).norm());
        }
    }
    for v in &mut err {
        v.sort_by(f64::total_cmp);
    }
    let (slide, dir) = (err[0][14] + err[0][15], err[1][14] + err[1][15]);
    eprintln!("|ΣF − ΣF_true| median: sliding {:.1} mN, directed {:.1} mN", 500.0 * slide, 500.0 * dir);
    assert!(dir <= slide, "{dir} > {slide}");
}

/// A false direction (0, 0, −1 for `one_straight`'s force along +y) cannot explain the shape:
/// over 10 seeds at 1 mm, one force, its RMS is more than twice the sliding fit's on every
/// seed. (The fit runs to large forces near the clamp and slowly; the bound `max_force_n` =
/// 1 N keeps it quick.)
#[test]
fn a_false_direction_raises_the_shape_error() {
    let sc = tendon("one_straight", 1e-3);
    let gt = truth::solve(&sc).expect("solves");
    let opts = LmOptions::default();
    let mut flagged = 0;
    for seed in 1..=10 {
        let rms_of = |d: Option<Vector3<f64>>| {
            let mut p = problem(&sc, &gt, seed, d);
            p.max_force_n = d.map(|_| 1.0);
            let e = dirac(&p, DiracCount::Fixed(1), &opts).expect("fits");
            (e.seq.fit.rms_m(), e.adequacy.consistent)
        };
        let ((slide, _), (wrong, consistent)) = (rms_of(None), rms_of(Some(-Vector3::z())));
        flagged += usize::from(!consistent);
        eprintln!("seed {seed}: RMS sliding {:.2} mm, false direction {:.2} mm", 1e3 * slide, 1e3 * wrong);
        assert!(wrong > 2.0 * slide, "seed {seed}: {wrong} against {slide}");
    }
    eprintln!("the adequacy test flagged {flagged} of 10 false-direction fits");
}
