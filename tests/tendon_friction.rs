//! Issue 28: capstan friction on tendons (T10–T12 of docs/tendons.md) against independent
//! references.
//!
//! - (a) the planar straight tendon: exact bend angle θ(s) = (1/μ) ln(1 + μρτ0 s/EI), and the
//!   centreline by quadrature of the exact strains (and the inextensible closed form to within
//!   the axial compliance);
//! - (b) equilibrium (T9) with the base tensions τ_i(0): two tendons, one with friction, gravity,
//!   point loads and a tip wrench;
//! - (c) the tangents (the shooting Jacobian, the many-column tangent of the fit with sliding
//!   point loads) against central differences;
//! - (d) μ → 0 recovers the frictionless rod, linearly in μ; μ = 0 creates no tension state;
//! - the estimator on `scenarios/tendon/one_straight_friction.toml`.

use std::path::Path;

use nalgebra::{Const, Dyn, OMatrix, Vector3};

#[path = "support/tendon_robot.rs"]
mod tendon_robot;
use rodload::math::so3;
use rodload::rod::equations::{PointColumns, RodOde};
use rodload::rod::integrate::{self, DynTangent, Method};
use rodload::rod::state::{self, Block, TDIM};
use rodload::rod::{self, BasePose, DistributedLoad, Frame, LoadSet, PointLoad, Tendon, TipWrench};
use tendon_robot::{backbone, equilibrium_residuals, grid, point, solve, worst_jacobian_column};

/// (a) A straight tendon at ρ in the bending plane on a free rod, terminating at the tip. Between
/// the ends n + τ t and m + (R r) × τ t are constant (T9), zero at the free tip: n = −τ t and the
/// section moment is τρ, so κ = τ(s)ρ/EI exactly (the tendon's tangent is the centreline's: no
/// shear), and |dt/ds| = κ gives τ' = −μτκ = −μρτ²/EI (T10):
///
/// ```text
/// 1/τ(s) = 1/τ0 + μρs/EI,   θ(s) = ∫κ = (1/μ) ln(1 + μρτ0 s/EI)
/// p(s) = ∫ (1 − τ/EA) (sin θ r̂ + cos θ e_z) ds     (the axial strain v_z = 1 − τ/EA)
/// ```
/// The angle is exact for the extensible rod too; the centreline is integrated here by Simpson's
/// rule. The inextensible closed form (v_z = 1) differs from it by at most max(τ/EA) L.
#[test]
fn straight_tendon_with_friction_bends_the_capstan_arc() {
    let rod = backbone();
    let l = rod.length_m;
    let k = rod.stiffness();
    let (ei, ea, rho) = (k.k_bt.x, k.k_se.z, 0.008);
    for (angle_deg, tau0, mu) in [(0.0, 3.8, 0.2), (85.4, 3.8, 0.3), (200.0, 1.5, 0.1)] {
        let th0 = f64::to_radians(angle_deg);
        let rhat = Vector3::new(th0.cos(), th0.sin(), 0.0);
        let t = Tendon::straight(rho, th0, tau0, l).with_friction(mu);
        let loads = LoadSet::none().with_tendons(l, vec![t]).expect("tendon");
        let states = solve(&rod, &BasePose::default(), &loads, &grid(l, 27));
        let a = mu * rho * tau0 / ei;
        let theta = |s: f64| (a * s).ln_1p() / mu;
        let tau = |s: f64| tau0 / (1.0 + a * s);
        let dir = |s: f64, vz: f64| vz * (theta(s).sin() * rhat + theta(s).cos() * Vector3::z());
        let simpson = |s: f64, extensible: bool| {
            let n = 2000;
            let h = s / n as f64;
            let f = |x: f64| dir(x, if extensible { 1.0 - tau(x) / ea } else { 1.0 });
            let mut sum = f(0.0) + f(s);
            for i in 1..n {
                sum += f(i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
            }
            sum * (h / 3.0)
        };
        let (mut worst_p, mut worst_th, mut worst_inext): (f64, f64, f64) = (0.0, 0.0, 0.0);
        for st in &states {
            let d = st.r * Vector3::z();
            let th = d.dot(&rhat).atan2(d.z);
            worst_th = worst_th.max((th - theta(st.s_m)).abs());
            worst_p = worst_p.max((st.p_m - simpson(st.s_m, true)).norm());
            worst_inext = worst_inext.max((st.p_m - simpson(st.s_m, false)).norm());
        }
        let tip = states.last().expect("tip");
        let compliance = tau0 / ea * l;
        eprintln!(
            "capstan arc at {angle_deg}°, τ0 = {tau0} N, μ = {mu}: tip angle {:.4} rad (frictionless {:.4}), \
             τ(L) = {:.3} N; max |θ − θ_exact| = {worst_th:.2e} rad, max |p − p_exact| = {:.2e} L, \
             inextensible closed form {:.2e} L (compliance bound τ0 L/EA = {:.2e} L)",
            theta(l),
            tau0 * rho * l / ei,
            tau(l),
            worst_p / l,
            worst_inext / l,
            compliance / l
        );
        assert!(worst_th < 1e-7, "{angle_deg}°: angle {worst_th:e}");
        assert!(worst_p < 1e-7 * l, "{angle_deg}°: {worst_p:e} m");
        assert!(worst_inext < compliance, "{angle_deg}°: inextensible {worst_inext:e} m");
        // The base wrench: n(0) = −τ0 t(0) = −τ0 e_z.
        assert!((states[0].n_n + tau0 * Vector3::z()).norm() < 1e-7 * tau0, "{}", states[0].n_n);
        // The tip carries the reduced tension: n(L⁻) = −τ(L) t(L).
        assert!((tip.n_n.norm() - tau(l)).abs() < 1e-7 * tau0, "{} vs {}", tip.n_n.norm(), tau(l));
    }
}

/// Two tendons (a helix with friction, a straight frictionless one ending at 0.6 L), gravity,
/// point loads at and between the discs and a tip wrench on a tilted clamp.
fn robot(mu: f64) -> Vec<Tendon> {
    let l = backbone().length_m;
    vec![Tendon::helix(0.008, 1.49, 3.0, 2.5, l).with_friction(mu), Tendon::straight(0.006, 3.6, 1.2, 0.6 * l)]
}

fn robot_points() -> Vec<PointLoad> {
    let l = backbone().length_m;
    vec![
        point(0.1, [0.05, -0.02, 0.01], Frame::Global),
        point(0.6 * l, [0.0, 0.03, 0.0], Frame::Local),
        point(0.2, [-0.02, 0.0, 0.04], Frame::Global),
    ]
}

/// (b) With friction the tendon's loads still telescope (n + Σ τ_i t_i is constant between
/// external loads), to its pull at the base with τ_i(0).
#[test]
fn tendon_robot_with_friction_is_in_equilibrium() {
    for mu in [0.1, 0.3] {
        let (rn, rm, without_pulls) = equilibrium_residuals(&robot(mu), robot_points(), 2.5 + 1.2);
        eprintln!("equilibrium with μ = {mu}: residual force {rn:.2e}, moment {rm:.2e} (of τ, τ L)");
        assert!(rn < 1e-9 && rm < 1e-9, "μ = {mu}: force {rn:e}, moment {rm:e}");
        assert!(without_pulls > 0.5);
    }
}

/// (c) The shooting Jacobian with friction (the stage system's tangent T12 with the δτ columns,
/// the terminations and kinks with the carried tension) against central differences.
#[test]
fn shooting_jacobian_with_friction_matches_central_differences() {
    let rod = backbone();
    let l = rod.length_m;
    let base =
        BasePose { position_m: Vector3::zeros(), rotation: so3::euler_xyz_to_matrix(&Vector3::new(0.2, -0.4, 0.3)) };
    let gravity = DistributedLoad::uniform(0.0, l, Vector3::new(0.0, -0.05, 0.0), Frame::Global);
    let cases = [
        ("friction alone", vec![], vec![]),
        ("with gravity", vec![], vec![gravity]),
        ("with point loads", robot_points(), vec![]),
    ];
    for (name, points, distributed) in cases {
        let loads = LoadSet::new(l, points, distributed, TipWrench::default())
            .expect("loads")
            .with_tendons(l, robot(0.3))
            .expect("tendons");
        let z = rod::shooting::Vec6::new(0.1, -0.2, -3.5, 0.004, -0.01, 0.002);
        let worst = worst_jacobian_column(&rod, &base, &loads, &z);
        eprintln!("{name}, μ = 0.3: worst column of ∂c/∂z against central differences {worst:.2e}");
        assert!(worst < 1e-6, "{name}: {worst:e}");
    }
}

/// The tip state of an integration from the base state `y0` (400 RK4 steps).
fn tip_state(ode: &RodOde, y0: &state::Y) -> state::Y {
    let mut y = *y0;
    let l = ode.length_m;
    integrate::integrate(ode, Method::rk4_steps(l, 400), &mut y, 0.0, l, &[], |_, _, _| {}).expect("integrates");
    y
}

/// (c) The many-column tangent (the fit's Jacobian: [`rod::tangents::integrate_tangents`] with a
/// [`DynTangent`]) with friction, against central differences of the tip state: columns of the
/// base force and moment, and of a sliding point load's σ and force (whose jump moves the
/// tendon's kink and its tension's rate, ∂τ(σ⁺)/∂σ = τ'(σ⁻) − τ'(σ⁺)).
#[test]
fn fit_tangent_with_friction_matches_central_differences() {
    for mu in [0.0, 0.3] {
        let worst = worst_fit_tangent_column(mu);
        eprintln!("fit tangent, μ = {mu} (10 columns, σ and force of a point load): worst column {worst:.2e}");
        assert!(worst < 1e-5, "μ = {mu}: {worst:e}");
    }
}

/// The worst column of the fit's tangent against central differences, relative to its norm.
fn worst_fit_tangent_column(mu: f64) -> f64 {
    let rod = backbone();
    let l = rod.length_m;
    let base =
        BasePose { position_m: Vector3::zeros(), rotation: so3::euler_xyz_to_matrix(&Vector3::new(0.1, 0.3, -0.2)) };
    let y0 = base.initial_state(&Vector3::new(0.1, -0.2, -3.5), &Vector3::new(0.004, -0.01, 0.002));
    let loads_at = |sigma: f64, f: Vector3<f64>| {
        let p = PointLoad { s_m: sigma, force_n: f, moment_nm: Vector3::zeros(), frame: Frame::Global };
        LoadSet::new(l, vec![p], vec![], TipWrench::default())
            .expect("loads")
            .with_tendons(l, robot(mu))
            .expect("tendons")
    };
    let (sigma, f) = (0.13, Vector3::new(0.04, -0.03, 0.02));
    let loads = loads_at(sigma, f);
    let columns = [PointColumns { sigma: Some(6), force: [Some(7), Some(8), Some(9)], along: None }];
    let mut ode = RodOde::new(&rod, &loads);
    ode.point_columns = &columns;
    let mut d0 = OMatrix::<f64, Const<TDIM>, Dyn>::zeros(10);
    for c in 0..6 {
        d0[(Block::N.row() + c, c)] = 1.0;
    }
    let mut t = DynTangent { y: y0, d: d0 };
    rod::tangents::integrate_tangents(&ode, Method::rk4_steps(l, 400), &mut t, 0.0, l, &[], |_, _, _, _| {})
        .expect("tangents");
    let diff = |ode_p: &RodOde, ode_m: &RodOde, y_p: &state::Y, y_m: &state::Y, h: f64| {
        let (a, b) = (tip_state(ode_p, y_p), tip_state(ode_m, y_m));
        let mut out = nalgebra::SVector::<f64, TDIM>::zeros();
        let (ra, rb) = (so3::quat_to_matrix(&state::q(&a)), so3::quat_to_matrix(&state::q(&b)));
        let r_tip = so3::quat_to_matrix(&state::q(&t.y));
        // δR = R hat(δθ): hat(δθ) ≈ Rᵀ (R₊ − R₋) / 2h.
        let w = r_tip.transpose() * (ra - rb) / (2.0 * h);
        let dth = Vector3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) / 2.0;
        state::set_tangent_blocks(
            &mut out,
            &((state::p(&a) - state::p(&b)) / (2.0 * h)),
            &dth,
            &((state::n(&a) - state::n(&b)) / (2.0 * h)),
            &((state::m(&a) - state::m(&b)) / (2.0 * h)),
        );
        out
    };
    let plain = RodOde::new(&rod, &loads);
    let mut worst: f64 = 0.0;
    for j in 0..10 {
        let fd = if j < 6 {
            let h = if j < 3 { 1e-6 } else { 1e-8 };
            let (mut yp, mut ym) = (y0, y0);
            yp[7 + j] += h;
            ym[7 + j] -= h;
            diff(&plain, &plain, &yp, &ym, h)
        } else {
            let h = 1e-6;
            let (lp, lm) = if j == 6 {
                (loads_at(sigma + h, f), loads_at(sigma - h, f))
            } else {
                let e = Vector3::ith(j - 7, h);
                (loads_at(sigma, f + e), loads_at(sigma, f - e))
            };
            diff(&RodOde::new(&rod, &lp), &RodOde::new(&rod, &lm), &y0, &y0, h)
        };
        let exact = t.d.column(j).into_owned();
        worst = worst.max((fd - exact).norm() / exact.norm());
    }
    worst
}

/// (d) μ → 0: the solution converges to the frictionless one, linearly in μ; μ = 0 creates no
/// tension state (the frictionless code runs: the CLI outputs of scenarios/tendon are identical
/// to those before friction existed, docs/tendons.md).
#[test]
fn vanishing_friction_recovers_the_frictionless_rod() {
    let rod = backbone();
    let l = rod.length_m;
    let s = grid(l, 9);
    let shape = |mu: f64| {
        let loads = LoadSet::new(l, robot_points(), vec![], TipWrench::default())
            .expect("loads")
            .with_tendons(l, robot(mu))
            .expect("tendons");
        solve(&rod, &BasePose::default(), &loads, &s)
    };
    let free = LoadSet::none().with_tendons(l, robot(0.0)).expect("tendons");
    assert_eq!(free.friction_count(), 0);
    assert!(RodOde::new(&rod, &free).initial_tensions(3).is_empty());
    let zero = shape(0.0);
    let gap = |mu: f64| shape(mu).iter().zip(&zero).map(|(a, b)| (a.p_m - b.p_m).norm()).fold(0.0, f64::max);
    let (g3, g6, g9) = (gap(1e-3), gap(1e-6), gap(1e-9));
    eprintln!("μ → 0: max |p(μ) − p(0)| = {g3:.2e}, {g6:.2e}, {g9:.2e} m at μ = 1e-3, 1e-6, 1e-9");
    assert!(g9 < 1e-9 * l, "{g9:e}");
    assert!(
        (g6 / g3 * 1e3 - 1.0).abs() < 0.01 && (g9 / g6 * 1e3 - 1.0).abs() < 0.01,
        "linear in μ: {g3:e} {g6:e} {g9:e}"
    );
}

/// The estimator with the friction robot's tendon known: it finds the external force.
#[test]
fn estimator_with_a_friction_tendon_finds_the_force() {
    use rodload::scenario::Scenario;
    use rodload::trial::{normal_parts, truth_forces};
    use rodload::truth;
    use rodload_estimate::{Estimator, Model};
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/tendon/one_straight_friction.toml");
    let sc = Scenario::from_path(&path).expect("scenario");
    assert!(sc.loads.tendons()[0].friction > 0.0);
    let gt = truth::solve(&sc).expect("solves");
    let truth_loads = truth_forces(&gt);
    let s_true = truth_loads[0].s_m;
    let f_true = normal_parts(&sc, &gt, &truth_loads)[0].expect("sampled");
    let setup = sc.fit_setup(false).expect("setup");
    let mut right = 0;
    for seed in 1..=3u64 {
        let mut spec = sc.observation;
        spec.seed = seed;
        let obs = truth::observe(&sc, &gt, &spec).expect("observes");
        let e = Estimator::from_setup(setup.clone()).estimate(&obs.points_m, &Model::dirac()).expect("estimates");
        assert!(e.converged, "seed {seed}");
        if e.terms == 1 {
            let ld = &e.loads[0];
            let (s_sd, f_sd) = (ld.s_sd_m.expect("σ_s"), ld.magnitude_sd_n.expect("σ_F"));
            eprintln!(
                "friction robot, seed {seed}: s = {:.1} ± {:.1} mm (true {:.1}), |F| = {:.3} ± {:.3} N (normal part {f_true:.3})",
                1e3 * ld.s_m,
                1e3 * s_sd,
                1e3 * s_true,
                ld.magnitude_n,
                f_sd
            );
            assert!((ld.s_m - s_true).abs() < 3.0 * s_sd, "seed {seed}");
            assert!((ld.magnitude_n - f_true).abs() < 3.0 * f_sd, "seed {seed}");
            right += 1;
        }
    }
    assert!(right >= 2, "{right} of 3 seeds with one force");
}

/// The tensions in the adaptive integrator: the capstan arc (a) by Dormand–Prince at 1e-10, the
/// tension joining its error norm.
#[test]
fn capstan_arc_by_dormand_prince() {
    let rod = backbone();
    let l = rod.length_m;
    let (ei, rho, tau0, mu) = (rod.stiffness().k_bt.x, 0.008, 3.8, 0.2);
    let loads =
        LoadSet::none().with_tendons(l, vec![Tendon::straight(rho, 0.0, tau0, l).with_friction(mu)]).expect("tendon");
    let mut opts = rod::ShootingOptions::new(&rod);
    opts.method = Method::dopri5(l, 1e-10);
    let base = BasePose::default();
    let sol = rod::solve_cantilever(&rod, &base, &loads, &opts).expect("shooting");
    let states = rod::shooting::sample(&rod, &loads, opts.method, &sol.initial_state(&base), &[l]).expect("sample");
    let d = states[0].r * Vector3::z();
    let exact = (mu * rho * tau0 * l / ei).ln_1p() / mu;
    let err = (d.x.atan2(d.z) - exact).abs();
    eprintln!("capstan arc by Dormand–Prince at 1e-10: tip angle error {err:.2e} rad");
    assert!(err < 1e-7, "{err:e}");
}
