//! Issue 28: tendons in the rod model against independent references (docs/tendons.md).
//!
//! - a straight tendon: the exact constant-strain arc of the shearable, extensible rod (T8);
//! - a helical tendon: a separate RK4 and shooting of the tendon ODE written here, in the
//!   strains (v, u) with R as a matrix and the tendon force from the paper's explicit formula;
//! - equilibrium: n(0) = Σ F_ext − Σ τ_i t_i(0) and the moment with the offsets (T9).

use nalgebra::{Matrix3, Matrix6, Vector3, Vector6};

#[path = "support/tendon_robot.rs"]
mod tendon_robot;
use rodload::math::so3;
use rodload::rod::{self, BasePose, DistributedLoad, Frame, LoadSet, Tendon, TipWrench};
use tendon_robot::{backbone, equilibrium_residuals, grid, point, solve, worst_jacobian_column};

/// A straight frictionless tendon on a free rod. With N = n + τ t = 0 and M = m + (R r) × τ t = 0
/// (no external load), n_b = −τ e_z and m_b = τ e_z × r solve every equation with constant
/// strains v = (1 − τ/EA) e_z, u = τ e_z × r / EI: the centreline is the circular arc
/// p(s) = (v_z/κ) [(1 − cos κs) r̂ + sin(κs) e_z], κ = τρ/EI, exactly (no shear: the tendon's
/// tangent stays along the centreline's).
#[test]
fn straight_tendon_bends_the_exact_arc() {
    let rod = backbone();
    let l = rod.length_m;
    let k = rod.stiffness();
    for (angle_deg, tension_n) in [(0.0, 3.8), (85.4, 3.8), (200.0, 1.0)] {
        let theta = f64::to_radians(angle_deg);
        let t = Tendon::straight(0.008, theta, tension_n, l);
        let loads = LoadSet::none().with_tendons(l, vec![t]).expect("tendon");
        let s = grid(l, 27);
        let states = solve(&rod, &BasePose::default(), &loads, &s);
        let kappa = tension_n * 0.008 / k.k_bt.x;
        let vz = 1.0 - tension_n / k.k_se.z;
        let rhat = Vector3::new(theta.cos(), theta.sin(), 0.0);
        let mut worst: f64 = 0.0;
        for st in &states {
            let exact = (vz / kappa) * ((1.0 - (kappa * st.s_m).cos()) * rhat + (kappa * st.s_m).sin() * Vector3::z());
            worst = worst.max((st.p_m - exact).norm());
        }
        eprintln!(
            "straight tendon at {angle_deg}°, τ = {tension_n} N: bend {:.3} rad, max |p − arc| = {worst:.3e} m ({:.2e} L)",
            kappa * l,
            worst / l
        );
        assert!(worst < 1e-4 * l, "{angle_deg}°: {worst} m");
        // And the base wrench of the arc: n(0) = −τ e_z, m(0) = τ e_z × r (to the RK4 error of
        // 200 steps, about 1e-8 relative).
        let st = &states[0];
        assert!((st.n_n + tension_n * Vector3::z()).norm() < 1e-7 * tension_n, "{}", st.n_n);
        let m0 = tension_n * Vector3::z().cross(&(0.008 * rhat));
        assert!((st.m_nm - m0).norm() < 1e-7 * tension_n * 0.008, "{} vs {m0}", st.m_nm);
    }
}

/// The oracle: the rod ODE in the strains y = (p, R, v, u), with the tendon force from the
/// paper's formula f = −τ (ṗ^×)² p̈ / |ṗ|³ (body frame), which is affine in (v', u'); the 6 × 6
/// system is assembled from that formula at the unit vectors and solved by LU.
mod oracle {
    use super::*;

    pub struct Setup {
        pub k_se: Vector3<f64>,
        pub k_bt: Vector3<f64>,
        pub rho: f64,
        pub theta0: f64,
        pub rate: f64,
        pub tau: f64,
    }

    #[derive(Clone, Copy)]
    pub struct S {
        pub p: Vector3<f64>,
        pub r: Matrix3<f64>,
        pub v: Vector3<f64>,
        pub u: Vector3<f64>,
    }

    fn route(c: &Setup, s: f64) -> [Vector3<f64>; 3] {
        let th = c.theta0 + c.rate * s;
        let (a, b) = (c.rho * th.cos(), c.rho * th.sin());
        [Vector3::new(a, b, 0.0), Vector3::new(-b, a, 0.0) * c.rate, -Vector3::new(a, b, 0.0) * c.rate * c.rate]
    }

    fn tendon_force(c: &Setup, s: f64, y: &S, w: &Vector6<f64>) -> (Vector3<f64>, Vector3<f64>) {
        let [r, r1, r2] = route(c, s);
        let vs = Vector3::new(w[0], w[1], w[2]);
        let us = Vector3::new(w[3], w[4], w[5]);
        let pd = y.v + y.u.cross(&r) + r1;
        let pdd = y.u.cross(&pd) + vs + us.cross(&r) + y.u.cross(&r1) + r2;
        let x = so3::hat(&pd);
        let f = -(x * x * pdd) * (c.tau / pd.norm().powi(3));
        (f, r.cross(&f))
    }

    /// Balance residual of the strain rates w (body frame, eqs. 3–4 with the tendon).
    fn residual(c: &Setup, s: f64, y: &S, w: &Vector6<f64>) -> Vector6<f64> {
        let nb = c.k_se.component_mul(&(y.v - Vector3::z()));
        let mb = c.k_bt.component_mul(&y.u);
        let (f, l) = tendon_force(c, s, y, w);
        let vs = Vector3::new(w[0], w[1], w[2]);
        let us = Vector3::new(w[3], w[4], w[5]);
        let a = c.k_se.component_mul(&vs) + y.u.cross(&nb) + f;
        let b = c.k_bt.component_mul(&us) + y.u.cross(&mb) + y.v.cross(&nb) + l;
        Vector6::new(a.x, a.y, a.z, b.x, b.y, b.z)
    }

    fn rates(c: &Setup, s: f64, y: &S) -> S {
        let r0 = residual(c, s, y, &Vector6::zeros());
        let mut m = Matrix6::zeros();
        for j in 0..6 {
            m.set_column(j, &(residual(c, s, y, &Vector6::ith(j, 1.0)) - r0));
        }
        let w = m.lu().solve(&(-r0)).expect("regular");
        S {
            p: y.r * y.v,
            r: y.r * so3::hat(&y.u),
            v: Vector3::new(w[0], w[1], w[2]),
            u: Vector3::new(w[3], w[4], w[5]),
        }
    }

    fn axpy(y: &S, h: f64, k: &S) -> S {
        S { p: y.p + k.p * h, r: y.r + k.r * h, v: y.v + k.v * h, u: y.u + k.u * h }
    }

    /// Plain RK4 with `steps` steps from the clamp (p = 0, R = I) with strains (v0, u0); the
    /// states at the step ends.
    pub fn integrate(c: &Setup, l: f64, v0: Vector3<f64>, u0: Vector3<f64>, steps: usize) -> Vec<(f64, S)> {
        let h = l / steps as f64;
        let mut y = S { p: Vector3::zeros(), r: Matrix3::identity(), v: v0, u: u0 };
        let mut out = vec![(0.0, y)];
        for i in 0..steps {
            let s = i as f64 * h;
            let k1 = rates(c, s, &y);
            let k2 = rates(c, s + h / 2.0, &axpy(&y, h / 2.0, &k1));
            let k3 = rates(c, s + h / 2.0, &axpy(&y, h / 2.0, &k2));
            let k4 = rates(c, s + h, &axpy(&y, h, &k3));
            y = S {
                p: y.p + (k1.p + 2.0 * k2.p + 2.0 * k3.p + k4.p) * (h / 6.0),
                r: y.r + (k1.r + 2.0 * k2.r + 2.0 * k3.r + k4.r) * (h / 6.0),
                v: y.v + (k1.v + 2.0 * k2.v + 2.0 * k3.v + k4.v) * (h / 6.0),
                u: y.u + (k1.u + 2.0 * k2.u + 2.0 * k3.u + k4.u) * (h / 6.0),
            };
            // Re-orthonormalise R (polar factor by SVD).
            let svd = y.r.svd(true, true);
            y.r = svd.u.expect("u") * svd.v_t.expect("v");
            out.push((s + h, y));
        }
        out
    }

    /// Free tip with the tendon terminating there: n(L⁻) = −τ t, m(L⁻) = −(R r) × τ t, i.e. in
    /// the body frame K_se (v − e_z) = −τ h and K_bt u = −r × τ h.
    fn tip(c: &Setup, l: f64, y: &S) -> Vector6<f64> {
        let [r, r1, _] = route(c, l);
        let pd = y.v + y.u.cross(&r) + r1;
        let h = pd / pd.norm();
        let a = c.k_se.component_mul(&(y.v - Vector3::z())) + c.tau * h;
        let b = c.k_bt.component_mul(&y.u) + r.cross(&(c.tau * h));
        Vector6::new(
            a.x / c.tau,
            a.y / c.tau,
            a.z / c.tau,
            b.x / (c.tau * c.rho),
            b.y / (c.tau * c.rho),
            b.z / (c.tau * c.rho),
        )
    }

    /// Newton with a central-difference Jacobian on (v0, u0).
    pub fn shoot(c: &Setup, l: f64, steps: usize) -> Vec<(f64, S)> {
        let [r0, ..] = route(c, 0.0);
        let mut x = Vector6::zeros();
        x[2] = 1.0 - c.tau / c.k_se.z;
        let u0 = Vector3::z().cross(&r0) * c.tau;
        for i in 0..3 {
            x[3 + i] = u0[i] / c.k_bt[i];
        }
        let f = |x: &Vector6<f64>| {
            let path = integrate(c, l, Vector3::new(x[0], x[1], x[2]), Vector3::new(x[3], x[4], x[5]), steps);
            tip(c, l, &path.last().expect("states").1)
        };
        for _ in 0..30 {
            let r = f(&x);
            if r.norm() < 1e-12 {
                break;
            }
            let mut j = Matrix6::zeros();
            for k in 0..6 {
                let h = 1e-7 * (1.0 + x[k].abs()) * if k < 3 { 1e-2 } else { 1.0 };
                let (mut xp, mut xm) = (x, x);
                xp[k] += h;
                xm[k] -= h;
                j.set_column(k, &((f(&xp) - f(&xm)) / (2.0 * h)));
            }
            x -= j.lu().solve(&r).expect("regular");
        }
        assert!(f(&x).norm() < 1e-9, "oracle shooting: {}", f(&x).norm());
        integrate(c, l, Vector3::new(x[0], x[1], x[2]), Vector3::new(x[3], x[4], x[5]), steps)
    }
}

/// A helical tendon (a third of a turn over the rod, and a full turn) against the oracle.
#[test]
fn helical_tendon_matches_an_independent_integration() {
    let rod = backbone();
    let l = rod.length_m;
    let k = rod.stiffness();
    for (rate_deg_per_m, tension_n) in [(120.0 / 0.27, 2.0), (360.0 / 0.27, 1.0)] {
        let t = Tendon::helix(0.008, 0.4, f64::to_radians(rate_deg_per_m), tension_n, l);
        let c = oracle::Setup {
            k_se: k.k_se,
            k_bt: k.k_bt,
            rho: t.offset_m,
            theta0: t.angle_rad,
            rate: t.angle_rate_rad_per_m,
            tau: tension_n,
        };
        let path = oracle::shoot(&c, l, 400);
        let s: Vec<f64> = path.iter().step_by(20).map(|(s, _)| *s).collect();
        let loads = LoadSet::none().with_tendons(l, vec![t]).expect("tendon");
        let states = solve(&rod, &BasePose::default(), &loads, &s);
        let mut worst: f64 = 0.0;
        for (st, (_, y)) in states.iter().zip(path.iter().step_by(20)) {
            worst = worst.max((st.p_m - y.p).norm());
        }
        let tip = path.last().expect("tip").1.p;
        eprintln!(
            "helix {rate_deg_per_m:.0}°/m, τ = {tension_n} N: tip {tip:?}, max |p − oracle| = {worst:.3e} m ({:.2e} L)",
            worst / l
        );
        // Genuinely three-dimensional: the tip leaves the plane of the tendon's start.
        assert!(tip.norm() > 0.1 * l);
        assert!(worst < 1e-6 * l, "{worst} m");
    }
}

/// n(0) = Σ F_ext − Σ τ_i t_i(0) and m(0) = M_ext(p0) − Σ (R r_i(0)) × τ_i t_i(0), with t_i(0) from
/// the solved base strains; two tendons (one helical, one ending at 0.6 L), gravity, point loads
/// between and at the discs (where they kink the tendons) and a tip wrench, on a tilted clamp.
#[test]
fn tendon_robot_is_in_equilibrium() {
    let l = backbone().length_m;
    let tendons = vec![Tendon::helix(0.008, 1.49, 3.0, 2.5, l), Tendon::straight(0.006, 3.6, 1.2, 0.6 * l)];
    let points = vec![
        point(0.1, [0.05, -0.02, 0.01], Frame::Global),
        point(0.6 * l, [0.0, 0.03, 0.0], Frame::Local),
        point(0.2, [-0.02, 0.0, 0.04], Frame::Global),
    ];
    let (rn, rm, without_pulls) = equilibrium_residuals(&tendons, points, 2.5 + 1.2);
    eprintln!("equilibrium residual: force {rn:.2e}, moment {rm:.2e} (of τ, τ L)");
    assert!(rn < 1e-9 && rm < 1e-9, "force {rn:e}, moment {rm:e}");
    // The tendons matter: without their pull the balance is off by about τ.
    assert!(without_pulls > 0.5);
}

/// The shooting Jacobian ∂c/∂z with tendons (the stage system's linearisation T6, the
/// terminations and kinks) against central differences of the tip conditions; loads as in the
/// equilibrium test. The tangent is the linearised ODE integrated by the same RK4 steps, so it
/// agrees with the discrete map's derivative to O(h⁴) (measured: 2.5e-5, 1.6e-6, 7e-8 at 100,
/// 200, 400 steps for the helix at a far-from-equilibrium z), hence 400 steps here.
#[test]
fn shooting_jacobian_with_tendons_matches_central_differences() {
    let rod = backbone();
    let l = rod.length_m;
    let base =
        BasePose { position_m: Vector3::zeros(), rotation: so3::euler_xyz_to_matrix(&Vector3::new(0.2, -0.4, 0.3)) };
    let tendons = vec![Tendon::helix(0.008, 1.49, 3.0, 2.5, l), Tendon::straight(0.006, 3.6, 1.2, 0.6 * l)];
    let gravity = DistributedLoad::uniform(0.0, l, Vector3::new(0.0, -0.05, 0.0), Frame::Global);
    let cases = [
        ("tendons alone", vec![], vec![]),
        ("with gravity", vec![], vec![gravity]),
        (
            "with point loads",
            vec![point(0.1, [0.05, -0.02, 0.01], Frame::Global), point(0.6 * l, [0.0, 0.03, 0.0], Frame::Local)],
            vec![],
        ),
    ];
    for (name, points, distributed) in cases {
        let loads = LoadSet::new(l, points, distributed, TipWrench::default())
            .expect("loads")
            .with_tendons(l, tendons.clone())
            .expect("tendons");
        let z = rod::shooting::Vec6::new(0.1, -0.2, -3.5, 0.004, -0.01, 0.002);
        let worst = worst_jacobian_column(&rod, &base, &loads, &z);
        eprintln!("{name}: worst column of ∂c/∂z against central differences {worst:.2e}");
        assert!(worst < 1e-6, "{name}: {worst:e}");
    }
}

/// The keys of `[[tendon]]` and `[discs]`: refused with the key named, never a panic.
#[test]
fn tendon_and_disc_keys_are_checked() {
    let rod = "[rod]\nlength_m = 0.27\ndiameter_m = 1e-3\nyoungs_modulus_pa = 60e9\nshear_modulus_pa = 23e9\ndensity_kg_m3 = 6450\n";
    let parse = |extra: &str| {
        rodload::scenario::Scenario::from_toml_str(&format!("{rod}{extra}"), std::path::Path::new("t.toml"))
    };
    let ok = parse("[[tendon]]\noffset_m = 0.008\nangle_deg = 85.4\ntension_n = 3.8\n").expect("a valid tendon");
    assert_eq!(ok.loads.tendons().len(), 1);
    assert!((ok.loads.tendons()[0].end_s_m - 0.27).abs() < 1e-15, "end defaults to L");
    for (extra, key) in [
        ("[[tendon]]\noffset_m = 0.008\nangle_deg = 0\ntension_n = 1\nspeed = 2\n", "speed"),
        ("[[tendon]]\noffset_m = -0.008\nangle_deg = 0\ntension_n = 1\n", "tendon[0].offset_m"),
        ("[[tendon]]\noffset_m = 8\nangle_deg = 0\ntension_n = 1\n", "tendon[0].offset_m"),
        ("[[tendon]]\noffset_m = 0.008\nangle_deg = 0\ntension_n = -1\n", "tendon[0].tension_n"),
        ("[[tendon]]\noffset_m = 0.008\nangle_deg = 0\ntension_n = 1\nend_s_m = 0.3\n", "tendon[0].end_s_m"),
        ("[[tendon]]\noffset_m = 0.008\nangle_deg = 0\ntension_n = 1\nend_s_m = 0\n", "tendon[0].end_s_m"),
        ("[[tendon]]\noffset_m = 0.008\nangle_deg = 0\ntension_n = 1\nfriction = -0.1\n", "tendon[0].friction"),
        ("[[tendon]]\noffset_m = 0.008\nangle_deg = 0\ntension_n = 1\nfriction = nan\n", "tendon[0].friction"),
        ("[[tendon]]\noffset_m = 0.008\nangle_deg = 0\ntension_n = nan\n", "tendon[0].tension_n"),
        ("[[tendon]]\noffset_m = 0.008\ntension_n = 1\n", "angle_deg"),
        ("[discs]\ncount = 10\nmass_kg = 0.002\n", "discs"),
        ("[gravity]\nacceleration_m_s2 = [0, -9.81, 0]\n[discs]\ncount = 0\nmass_kg = 0.002\n", "discs.count"),
        ("[gravity]\nacceleration_m_s2 = [0, -9.81, 0]\n[discs]\ncount = 10\nmass_kg = -1\n", "discs.mass_kg"),
        ("[gravity]\nacceleration_m_s2 = [0, -9.81, 0]\n[discs]\ncount = 10\n", "mass_kg"),
    ] {
        let err = parse(extra).expect_err(extra).to_string();
        assert!(err.contains(key), "{extra}: {err}");
    }
}
