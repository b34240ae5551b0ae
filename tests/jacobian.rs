//! The variational (tangent) equations against central differences of the forward solution,
//! with every load type that enters the linearisation: follower point forces and moments,
//! a follower distributed force, dead loads and a follower tip wrench.

use nalgebra::{Matrix3, SMatrix, Vector3};
use rodload::math::so3;
use rodload::rod::integrate::{self, Tangent};
use rodload::rod::shooting::{self, Vec6};
use rodload::rod::state::{self, Block};
use rodload::rod::{BasePose, DistributedLoad, Frame, LoadSet, Method, PointLoad, Rod, TipWrench, equations::RodOde};

fn setup() -> (Rod, BasePose, LoadSet) {
    let rod = Rod::spring_steel_wire(0.2);
    let base = BasePose {
        position_m: Vector3::new(0.001, 0.0, 0.0),
        rotation: so3::euler_xyz_to_matrix(&Vector3::new(0.1, 0.2, -0.3)),
    };
    let points = vec![
        PointLoad {
            s_m: 0.07,
            force_n: Vector3::new(2.0, -0.5, 0.0),
            moment_nm: Vector3::new(0.0, 0.0, 0.003),
            frame: Frame::Local,
        },
        PointLoad {
            s_m: 0.13,
            force_n: Vector3::new(-0.4, 0.2, 0.1),
            moment_nm: Vector3::zeros(),
            frame: Frame::Global,
        },
    ];
    let distributed = vec![DistributedLoad {
        start_m: 0.1,
        end_m: 0.18,
        force_start_n_per_m: Vector3::new(-6.0, 2.0, 0.0),
        force_end_n_per_m: Vector3::new(3.0, 1.0, 0.0),
        frame: Frame::Local,
    }];
    let tip = TipWrench {
        force_n: Vector3::new(0.1, 0.05, 0.0),
        moment_nm: Vector3::new(0.0, 0.002, 0.001),
        frame: Frame::Local,
    };
    (rod.clone(), base, LoadSet::new(rod.length_m, points, distributed, tip).unwrap())
}

fn z0() -> Vec6 {
    Vec6::new(0.8, -0.3, 0.2, -0.05, 0.12, 0.004)
}

#[test]
fn shooting_jacobian_matches_central_differences() {
    let (rod, base, loads) = setup();
    let method = Method::rk4_steps(rod.length_m, 200);
    let z = z0();
    let (_, jac) = shooting::tip_residual_and_jacobian(&rod, &base, &loads, method, &z).unwrap();
    let mut worst: f64 = 0.0;
    for j in 0..6 {
        let h = 1e-6 * (1.0 + z[j].abs());
        let mut zp = z;
        let mut zm = z;
        zp[j] += h;
        zm[j] -= h;
        let cp = shooting::tip_residual(&rod, &base, &loads, method, &zp).unwrap();
        let cm = shooting::tip_residual(&rod, &base, &loads, method, &zm).unwrap();
        let fd = (cp - cm) / (2.0 * h);
        let e = (fd - jac.column(j)).norm() / jac.column(j).norm();
        worst = worst.max(e);
        println!("column {j}: relative difference {e:.2e}");
    }
    // Central differences are accurate to ~h² ≈ 1e-12 relative plus round-off ε/h ≈ 1e-10; the
    // tangent follows the discrete RK4 solution to O(h_step⁴).
    assert!(worst < 1e-7, "worst column {worst:e}");
}

/// vee(Rᵀ dR): the body-frame rotation rate of a matrix derivative.
fn body_rate(r: &Matrix3<f64>, dr: &Matrix3<f64>) -> Vector3<f64> {
    let w = r.transpose() * dr;
    Vector3::new(0.5 * (w[(2, 1)] - w[(1, 2)]), 0.5 * (w[(0, 2)] - w[(2, 0)]), 0.5 * (w[(1, 0)] - w[(0, 1)]))
}

#[test]
fn full_tangent_at_tip_matches_central_differences() {
    let (rod, base, loads) = setup();
    let method = Method::rk4_steps(rod.length_m, 200);
    let ode = RodOde::new(&rod, &loads);
    let z = z0();
    let start = |z: &Vec6| base.initial_state(&z.fixed_rows::<3>(0).into_owned(), &z.fixed_rows::<3>(3).into_owned());
    let mut d = SMatrix::<f64, { state::TDIM }, 6>::zeros();
    for j in 0..3 {
        d[(Block::N.row() + j, j)] = 1.0;
        d[(Block::M.row() + j, 3 + j)] = 1.0;
    }
    let mut t = Tangent { y: start(&z), d };
    integrate::integrate(&ode, method, &mut t, 0.0, rod.length_m, &[], |_, _, _| {}).unwrap();
    let tip = |z: &Vec6| {
        let mut y = start(z);
        integrate::integrate(&ode, method, &mut y, 0.0, rod.length_m, &[], |_, _, _| {}).unwrap();
        y
    };
    let r_tip = so3::quat_to_matrix(&state::q(&t.y));
    for j in 0..6 {
        let h = 1e-6;
        let (mut zp, mut zm) = (z, z);
        zp[j] += h;
        zm[j] -= h;
        let (yp, ym) = (tip(&zp), tip(&zm));
        let fd_p = (state::p(&yp) - state::p(&ym)) / (2.0 * h);
        let fd_n = (state::n(&yp) - state::n(&ym)) / (2.0 * h);
        let fd_m = (state::m(&yp) - state::m(&ym)) / (2.0 * h);
        let dr = (so3::quat_to_matrix(&state::q(&yp)) - so3::quat_to_matrix(&state::q(&ym))) / (2.0 * h);
        let fd_th = body_rate(&r_tip, &dr);
        let col = t.d.column(j);
        for (name, fd, an) in [
            ("p", fd_p, state::tangent_block(&col, Block::P)),
            ("theta", fd_th, state::tangent_block(&col, Block::Theta)),
            ("n", fd_n, state::tangent_block(&col, Block::N)),
            ("m", fd_m, state::tangent_block(&col, Block::M)),
        ] {
            let scale = an.norm().max(fd.norm()).max(1e-12);
            let e = (fd - an).norm() / scale;
            assert!(e < 1e-6, "column {j}, block {name}: relative difference {e:e} (fd {fd:?}, tangent {an:?})");
        }
    }
}

/// The fit's Jacobian integration by step propagators (one 12 × 12 map per RK4 step for all
/// columns, the Fourier sources folded in) against taking every column through the RK4
/// stages: the same discrete map, so the same state bit for bit and the same tangent to
/// rounding, at every output and at the tip; on a precurved rod under a Fourier follower load
/// of order 6 and the loads of `setup` (point loads with jumps, a distributed follower load, a
/// follower tip wrench), with eight generic start columns.
#[test]
fn fourier_propagator_matches_the_stagewise_tangent_integration() {
    use nalgebra::{Const, Dyn, OMatrix};
    use rodload::rod::integrate::DynTangent;
    use rodload::rod::{FourierSeries, propagate};
    let (mut rod, base, loads) = setup();
    rod.precurvature_rad_per_m = Vector3::new(3.0, -1.0, 0.5);
    let l = rod.length_m;
    let order = 6;
    let coefficients: Vec<f64> = (0..FourierSeries::len_for(order)).map(|i| 4.0 * ((i as f64) * 1.7).sin()).collect();
    let loads = loads.with_series(FourierSeries { order, length_m: l, coefficients }).unwrap();
    assert!(!loads.breakpoints().is_empty());
    let mut ode = RodOde::new(&rod, &loads);
    ode.series_columns = Some(8);
    assert!(propagate::applies(&ode, 8 + FourierSeries::len_for(order)));
    let ncol = 8 + FourierSeries::len_for(order);
    let mut d0 = OMatrix::<f64, Const<{ state::TDIM }>, Dyn>::zeros(ncol);
    for j in 0..8 {
        for r in 0..state::TDIM {
            d0[(r, j)] = ((r * 7 + j * 3) as f64 * 0.37).cos();
        }
    }
    let y0 = base.initial_state(&z0().fixed_rows::<3>(0).into_owned(), &z0().fixed_rows::<3>(3).into_owned());
    let outputs: Vec<f64> = (0..=37).map(|i| l * (i as f64 / 37.0).powf(1.3)).collect();
    let max_step_m = l / 50.0;
    type Cols = OMatrix<f64, Const<{ state::TDIM }>, Dyn>;
    let mut seen_stagewise: Vec<(state::Y, Cols)> = Vec::new();
    let mut t = DynTangent { y: y0, d: d0.clone() };
    integrate::integrate(&ode, Method::Rk4 { max_step_m }, &mut t, 0.0, l, &outputs, |_, _, st| {
        seen_stagewise.push((st.y, st.d.clone()))
    })
    .unwrap();
    let mut seen: Vec<(state::Y, Cols)> = Vec::new();
    let mut tp = DynTangent { y: y0, d: d0 };
    propagate::integrate(&ode, (max_step_m, 1), &mut tp, 0.0, l, &outputs, |_, _, ys, ds| seen.push((*ys, ds.clone())))
        .unwrap();
    assert_eq!(seen.len(), outputs.len());
    seen.push((tp.y, tp.d));
    seen_stagewise.push((t.y, t.d));
    let mut worst = 0.0_f64;
    for ((ya, da), (yb, db)) in seen.iter().zip(&seen_stagewise) {
        assert_eq!(ya, yb, "the state must be the same bits");
        for j in 0..ncol {
            let scale = db.column(j).amax().max(1e-300);
            worst = worst.max((da.column(j) - db.column(j)).amax() / scale);
        }
    }
    assert!(worst < 1e-12, "tangent columns differ by {worst:e} relative");
    // Not a vacuous comparison: the Fourier columns carry their sources.
    assert!(seen_stagewise.last().unwrap().1.column(8 + 3).amax() > 1e-9);
}
