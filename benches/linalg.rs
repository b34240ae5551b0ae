//! The solver's Householder QR (`estimate::solver::linalg::StackedQr`) against faer's on the
//! fits' real sizes, each a least squares solve (factor, Qᵀb, back substitution) with 91
//! unknowns (the Fourier fit of order 21 with the base fitted, 134 points):
//!
//! - 268 × 91: the held model's data factor (two normal rows per free point), plain dense;
//! - 368 × 91: a held step, R of that factor on top (triangular) + 186 penalty rows + the
//!   91 damping rows (diagonal);
//! - 679 × 91: a full step, 402 data rows + 186 penalty rows + the 91 damping rows.
//!
//! faer sees the same matrices as dense ones (it has no triangular-top or diagonal-block
//! layout), single-threaded. Build with `--features bench-faer` for the faer side (an
//! optional dependency, so that ordinary builds do not compile faer).

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use rodload::estimate::solver::linalg::StackedQr;
use std::hint::black_box;

fn lcg(seed: &mut u64) -> f64 {
    *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
    (*seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
}

/// A case: dense rows of A above the optional diagonal block, columns, triangular top.
struct Case {
    label: &'static str,
    dense: usize,
    cols: usize,
    stacked: bool,
    triangular_top: bool,
}

const CASES: [Case; 3] = [
    Case { label: "268x91_data_factor", dense: 268, cols: 91, stacked: false, triangular_top: false },
    Case { label: "368x91_held_step", dense: 277, cols: 91, stacked: true, triangular_top: true },
    Case { label: "679x91_full_step", dense: 588, cols: 91, stacked: true, triangular_top: false },
];

/// The case's matrix with its right-hand side as the last column (column-major, rows × (n + 1)).
fn matrix(case: &Case) -> (usize, Vec<f64>) {
    let mut seed = 18u64;
    let n = case.cols;
    let rows = case.dense + if case.stacked { n } else { 0 };
    let mut data = vec![0.0; rows * (n + 1)];
    for j in 0..=n {
        for i in 0..case.dense {
            if !(case.triangular_top && j < n && i < n && i > j) {
                data[j * rows + i] = lcg(&mut seed);
            }
        }
        if case.stacked {
            for i in 0..n {
                data[j * rows + case.dense + i] = if i == j { 0.5 + lcg(&mut seed) } else { 0.0 };
            }
            if j == n {
                for i in 0..n {
                    data[j * rows + case.dense + i] = lcg(&mut seed);
                }
            }
        }
    }
    (rows, data)
}

fn qr(c: &mut Criterion) {
    let mut group = c.benchmark_group("qr_least_squares");
    for case in &CASES {
        let (rows, data) = matrix(case);
        let n = case.cols;
        let mut ours = StackedQr::zeros(case.dense, n, case.stacked);
        ours.set_triangular_top(case.triangular_top);
        for j in 0..=n {
            for i in 0..rows {
                *ours.at(i, j) = data[j * rows + i];
            }
        }
        group.bench_function(format!("rodload_{}", case.label), |b| {
            b.iter_batched(|| ours.clone(), |mut q| black_box(q.solve()), BatchSize::SmallInput)
        });
        #[cfg(feature = "bench-faer")]
        {
            use faer::linalg::solvers::SolveLstsq;
            let a = faer::Mat::<f64>::from_fn(rows, n, |i, j| data[j * rows + i]);
            let rhs = faer::Mat::<f64>::from_fn(rows, 1, |i, _| data[n * rows + i]);
            let x_ours = ours.clone().solve().expect("full rank");
            let x_faer = a.qr().solve_lstsq(&rhs);
            let err = (0..n).map(|i| (x_ours[i] - x_faer[(i, 0)]).abs()).fold(0.0, f64::max) / x_ours.amax();
            assert!(err < 1e-10, "{}: the two solutions differ by {err:e}", case.label);
            group.bench_function(format!("faer_{}", case.label), |b| {
                b.iter(|| black_box(black_box(&a).qr().solve_lstsq(black_box(&rhs))))
            });
        }
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = qr
}
criterion_main!(benches);
