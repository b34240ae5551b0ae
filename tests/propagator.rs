//! The step propagator (`rod::propagate`: one 12 × 12 map per RK4 step for all tangent
//! columns, the sources folded in) against taking every column through the RK4 stages
//! (`rod::integrate` with `DynTangent`): the same discrete map, so the same state bit for bit
//! and the same tangent to rounding, at every output and at the tip. Beyond the Fourier case of
//! tests/jacobian.rs: sliding point forces (σ and force columns, their jumps), a directed force,
//! and frictionless tendons (a helix to the tip, a straight one terminated at 0.6 L, kinks at
//! the point loads) with the tension scale's column (T13) and with a Fourier series.

use nalgebra::{Const, Dyn, OMatrix, Vector3};

#[path = "support/tendon_robot.rs"]
mod tendon_robot;
use rodload::math::so3;
use rodload::rod::equations::{PointColumns, RodOde};
use rodload::rod::integrate::{self, DynTangent, Method};
use rodload::rod::state::{self, TDIM};
use rodload::rod::{BasePose, DistributedLoad, FourierSeries, Frame, LoadSet, PointLoad, Tendon, TipWrench, propagate};
use tendon_robot::{backbone, point};

type Cols = OMatrix<f64, Const<TDIM>, Dyn>;

/// The loads: two point forces (one follower, one dead), a follower distributed force and a tip
/// wrench; with `tendons`, the robot's two tendons; with `order`, a Fourier follower series.
fn loads(tendons: bool, order: Option<usize>) -> LoadSet {
    let l = backbone().length_m;
    let points = vec![
        PointLoad {
            s_m: 0.09,
            force_n: Vector3::new(0.05, -0.03, 0.01),
            moment_nm: Vector3::zeros(),
            frame: Frame::Local,
        },
        point(0.2, [-0.02, 0.04, 0.01], Frame::Global),
    ];
    let distributed = vec![DistributedLoad {
        start_m: 0.1,
        end_m: 0.18,
        force_start_n_per_m: Vector3::new(-0.3, 0.1, 0.0),
        force_end_n_per_m: Vector3::new(0.2, 0.05, 0.0),
        frame: Frame::Local,
    }];
    let tip = TipWrench {
        force_n: Vector3::new(0.01, 0.02, 0.0),
        moment_nm: Vector3::new(0.0, 1e-4, 0.0),
        frame: Frame::Local,
    };
    let mut set = LoadSet::new(l, points, distributed, tip).expect("loads");
    if tendons {
        let robot = vec![Tendon::helix(0.008, 1.49, 3.0, 2.5, l), Tendon::straight(0.006, 3.6, 1.2, 0.6 * l)];
        set = set.with_tendons(l, robot).expect("tendons");
    }
    if let Some(order) = order {
        let coefficients: Vec<f64> =
            (0..FourierSeries::len_for(order)).map(|i| 0.2 * ((i as f64) * 1.7).sin()).collect();
        set = set.with_series(FourierSeries { order, length_m: l, coefficients }).expect("series");
    }
    set
}

/// The worst relative difference of the tangent columns between the two integrations (their
/// states must be the same bits), and the largest column norm at the tip (not vacuous).
fn compare(ode: &RodOde, ncol: usize) -> (f64, f64) {
    let l = ode.length_m;
    let base =
        BasePose { position_m: Vector3::zeros(), rotation: so3::euler_xyz_to_matrix(&Vector3::new(0.1, 0.3, -0.2)) };
    let y0 = base.initial_state(&Vector3::new(0.1, -0.2, -3.5), &Vector3::new(0.004, -0.01, 0.002));
    let mut d0 = Cols::zeros(ncol);
    for j in 0..8 {
        for r in 0..TDIM {
            d0[(r, j)] = ((r * 7 + j * 3) as f64 * 0.37).cos();
        }
    }
    let outputs: Vec<f64> = (0..=23).map(|i| l * (i as f64 / 23.0).powf(1.3)).collect();
    let max_step_m = l / 40.0;
    let mut stagewise: Vec<(state::Y, Cols)> = Vec::new();
    let mut t = DynTangent { y: y0, d: d0.clone() };
    integrate::integrate(ode, Method::Rk4 { max_step_m }, &mut t, 0.0, l, &outputs, |_, _, st| {
        stagewise.push((st.y, st.d.clone()))
    })
    .expect("stage by stage");
    let mut propagated: Vec<(state::Y, Cols)> = Vec::new();
    let mut tp = DynTangent { y: y0, d: d0 };
    propagate::integrate(ode, (max_step_m, 1), &mut tp, 0.0, l, &outputs, |_, _, ys, ds| {
        propagated.push((*ys, ds.clone()))
    })
    .expect("propagated");
    assert_eq!(propagated.len(), outputs.len());
    stagewise.push((t.y, t.d));
    propagated.push((tp.y, tp.d));
    let mut worst = 0.0_f64;
    for ((ya, da), (yb, db)) in propagated.iter().zip(&stagewise) {
        assert_eq!(ya, yb, "the state must be the same bits");
        for j in 0..ncol {
            let scale = db.column(j).amax().max(1e-300);
            worst = worst.max((da.column(j) - db.column(j)).amax() / scale);
        }
    }
    let tip = &stagewise.last().expect("tip").1;
    let smallest = (8..ncol).map(|j| tip.column(j).amax()).fold(f64::INFINITY, f64::min);
    (worst, smallest)
}

/// Sliding point-force columns: (σ, F_x, F_y, F_z) of the follower force, a along a direction
/// for the dead one.
fn force_columns(n_points: usize) -> Vec<PointColumns> {
    let mut columns = vec![
        PointColumns { sigma: Some(8), force: [Some(9), Some(10), Some(11)], along: None },
        PointColumns { sigma: Some(12), force: [None; 3], along: Some((13, Vector3::new(0.0, 0.6, 0.8))) },
    ];
    columns.resize(n_points, PointColumns::default());
    columns
}

#[test]
fn point_force_columns_propagate_as_stagewise() {
    let loads = loads(false, None);
    let columns = force_columns(loads.point_loads().len());
    let mut ode = RodOde::new(&backbone(), &loads);
    ode.point_columns = &columns;
    assert!(propagate::applies(&ode, propagate::MIN_COLUMNS));
    let (worst, smallest) = compare(&ode, 14);
    eprintln!("worst relative difference {worst:.1e}, smallest tip column {smallest:.1e}");
    assert!(worst < 1e-12, "tangent columns differ by {worst:e} relative");
    assert!(smallest > 1e-9, "a force column stayed zero ({smallest:e})");
}

#[test]
fn tendon_columns_propagate_as_stagewise() {
    let loads = loads(true, None);
    let columns = force_columns(loads.point_loads().len());
    let mut ode = RodOde::new(&backbone(), &loads);
    ode.point_columns = &columns;
    ode.tension_column = Some(14);
    let (worst, smallest) = compare(&ode, 15);
    eprintln!("worst relative difference {worst:.1e}, smallest tip column {smallest:.1e}");
    assert!(worst < 1e-12, "tangent columns differ by {worst:e} relative");
    assert!(smallest > 1e-9, "a column stayed zero ({smallest:e})");
}

#[test]
fn tendon_and_fourier_columns_propagate_as_stagewise() {
    let order = 3;
    let loads = loads(true, Some(order));
    let mut ode = RodOde::new(&backbone(), &loads);
    ode.series_columns = Some(8);
    ode.tension_column = Some(8 + FourierSeries::len_for(order));
    let (worst, smallest) = compare(&ode, 9 + FourierSeries::len_for(order));
    eprintln!("worst relative difference {worst:.1e}, smallest tip column {smallest:.1e}");
    assert!(worst < 1e-12, "tangent columns differ by {worst:e} relative");
    assert!(smallest > 1e-12, "a column stayed zero ({smallest:e})");
}

#[test]
fn friction_keeps_the_stagewise_integration() {
    let l = backbone().length_m;
    let mut tendon = Tendon::straight(0.008, 0.0, 1.5, l);
    tendon.friction = 0.1;
    let loads = LoadSet::new(l, vec![], vec![], TipWrench::default()).expect("loads").with_tendons(l, vec![tendon]);
    let loads = loads.expect("tendons");
    let ode = RodOde::new(&backbone(), &loads);
    assert!(!propagate::applies(&ode, 200));
}
