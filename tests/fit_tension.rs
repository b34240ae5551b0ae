//! Issue 28, item 3: `--fit-tension`, a common scale κ of the tendons' tensions fitted with the
//! loads (T13 of docs/tendons.md), against independent references:
//!
//! - the tangent column of φ = ln κ (the stage system's response, the terminations and the
//!   kinks) against central differences of the tip state in φ;
//! - the estimator on `scenarios/tendon/one_straight.toml`: noise-free points from the file's
//!   tension give κ to 1e-6 when told a command 20 % low; noisy seeds (below).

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

/// The central difference of the tip state between two integrations, in tangent coordinates
/// (δR = R hat(δθ) at `r_tip`).
fn tip_difference(a: &state::Y, b: &state::Y, r_tip: &nalgebra::Matrix3<f64>, h: f64) -> nalgebra::SVector<f64, TDIM> {
    let mut out = nalgebra::SVector::<f64, TDIM>::zeros();
    let (ra, rb) = (so3::quat_to_matrix(&state::q(a)), so3::quat_to_matrix(&state::q(b)));
    let w = r_tip.transpose() * (ra - rb) / (2.0 * h);
    let dth = Vector3::new(w[(2, 1)] - w[(1, 2)], w[(0, 2)] - w[(2, 0)], w[(1, 0)] - w[(0, 1)]) / 2.0;
    state::set_tangent_blocks(
        &mut out,
        &((state::p(a) - state::p(b)) / (2.0 * h)),
        &dth,
        &((state::n(a) - state::n(b)) / (2.0 * h)),
        &((state::m(a) - state::m(b)) / (2.0 * h)),
    );
    out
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
    let mut columns = vec![PointColumns { sigma: Some(6), force: [Some(7), Some(8), Some(9)] }];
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
    let fd =
        tip_difference(&tip_state(&RodOde::new(&rod, &lp), &y0), &tip_state(&RodOde::new(&rod, &lm), &y0), &r_tip, h);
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
