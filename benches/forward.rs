//! Forward-model speed: one RK4 integration with outputs, one cantilever shooting solve, and
//! the Fourier fit's tangent integration (94 columns) stage by stage against by step
//! propagators. Compare medians as ratios within one run; the machines are shared.

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use rodload::rod::{self, BasePose, Frame, LoadSet, Method, PointLoad, Rod, ShootingOptions, TipWrench};
use std::hint::black_box;

fn one_load(rod: &Rod, s_m: f64, force_n: Vector3<f64>) -> LoadSet {
    let pl = PointLoad { s_m, force_n, moment_nm: Vector3::zeros(), frame: Frame::Local };
    LoadSet::new(rod.length_m, vec![pl], vec![], TipWrench::default()).expect("valid load")
}

fn integration(c: &mut Criterion) {
    // 0.3 m wire, 134 output points (the paper's N_p), one interior load, RK4 with h ≤ L/100.
    let rod = Rod::spring_steel_wire(0.3);
    let loads = one_load(&rod, 0.1, Vector3::new(4.43, 0.0, 0.0));
    let base = BasePose::default();
    let sol = rod::solve_cantilever(&rod, &base, &loads, &ShootingOptions::new(&rod)).expect("solves");
    let y0 = sol.initial_state(&base);
    let outputs: Vec<f64> = (0..134).map(|i| rod.length_m * i as f64 / 133.0).collect();
    let mut group = c.benchmark_group("rk4_integration_0.3m");
    // Steps of at most L/100 between stops; with 134 outputs that is one step per output gap.
    let method = Method::rk4_steps(rod.length_m, 100);
    group.bench_function("134_outputs", |b| {
        b.iter(|| {
            let st = rod::shooting::sample(&rod, &loads, method, black_box(&y0), black_box(&outputs)).unwrap();
            black_box(st.last().map(|s| s.p_m))
        })
    });
    group.bench_function("100_steps_tip_only", |b| {
        b.iter(|| black_box(rod::shooting::tip_state(&rod, &loads, method, black_box(&y0)).unwrap()))
    });
    group.finish();
}

/// The tangent integration of a Fourier fit of order 21 (8 + 86 columns) over the 0.3 m wire
/// with 134 outputs: every column through the RK4 stages, and by one propagator per step.
fn fourier_tangent(c: &mut Criterion) {
    use nalgebra::{Const, Dyn, OMatrix};
    use rodload::rod::equations::RodOde;
    use rodload::rod::integrate::{self, DynTangent};
    use rodload::rod::{FourierSeries, propagate, state};
    let rod = Rod::spring_steel_wire(0.3);
    let l = rod.length_m;
    let order = 21;
    let coefficients: Vec<f64> = (0..FourierSeries::len_for(order)).map(|i| 2.0 * (i as f64 * 1.3).sin()).collect();
    let loads = LoadSet::new(l, vec![], vec![], TipWrench::default())
        .expect("valid")
        .with_series(FourierSeries { order, length_m: l, coefficients })
        .expect("valid series");
    let mut ode = RodOde::new(&rod, &loads);
    ode.series_columns = Some(8);
    let ncol = 8 + FourierSeries::len_for(order);
    let mut d0 = OMatrix::<f64, Const<{ state::TDIM }>, Dyn>::zeros(ncol);
    for c in 0..3 {
        d0[(state::Block::N.row() + c, 2 + c)] = 1.0;
        d0[(state::Block::M.row() + c, 5 + c)] = 1.0;
    }
    let base = BasePose::default();
    let y0 = base.initial_state(&Vector3::new(1.0, 0.2, 0.0), &Vector3::new(0.0, -0.1, 0.02));
    let outputs: Vec<f64> = (0..134).map(|i| l * i as f64 / 133.0).collect();
    let max_step_m = l / 100.0;
    let mut group = c.benchmark_group("fourier21_tangent_94_columns_134_outputs");
    group.bench_function("stage_by_stage", |b| {
        b.iter(|| {
            let mut t = DynTangent { y: y0, d: d0.clone() };
            integrate::integrate(&ode, Method::Rk4 { max_step_m }, &mut t, 0.0, l, black_box(&outputs), |_, _, _| {})
                .unwrap();
            black_box(t.d[(0, ncol - 1)])
        })
    });
    group.bench_function("step_propagators", |b| {
        b.iter(|| {
            let mut t = DynTangent { y: y0, d: d0.clone() };
            propagate::integrate(&ode, (max_step_m, 1), &mut t, 0.0, l, black_box(&outputs), |_, _, _, _| {}).unwrap();
            black_box(t.d[(0, ncol - 1)])
        })
    });
    group.finish();
}

fn shooting(c: &mut Criterion) {
    // Table I test 1: 4.17 N at 0.067 m on the 0.2 m wire.
    let rod = Rod::spring_steel_wire(0.2);
    let loads = one_load(&rod, 0.067, Vector3::new(4.17, 0.0, 0.0));
    let base = BasePose::default();
    let mut group = c.benchmark_group("shooting_4.17N_at_0.067m");
    for steps in [50usize, 100, 200] {
        let mut opts = ShootingOptions::new(&rod);
        opts.method = Method::rk4_steps(rod.length_m, steps);
        group.bench_function(format!("rk4_{steps}_steps"), |b| {
            b.iter(|| rod::solve_cantilever(&rod, &base, black_box(&loads), &opts).unwrap())
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(60).measurement_time(std::time::Duration::from_secs(3));
    targets = integration, shooting, fourier_tangent
}
criterion_main!(benches);
