//! Tracking speed (issue 29): the cost of one frame warm (`Tracker::update`, fallbacks
//! included) against a cold estimate of the same frames (`Estimator::estimate`), on the
//! sequences of scenarios/tracking simulated by the contact solver (fresh noise per frame).
//! Frames are fed back and forth (0, 1, …, n−1, n−2, …) so that each differs from the one
//! before by one step of the motion.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use nalgebra::Vector3;
use rodload::estimate::{Estimator, Model, TrackOptions, Tracker};
use rodload::scenario::Scenario;

/// The scenario and its frames `range`, simulated.
fn frames(name: &str, range: std::ops::Range<usize>) -> (Scenario, Vec<Vec<Vector3<f64>>>) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/tracking").join(name);
    let sc = Scenario::from_path(&path).expect("bundled scenario");
    let frames = range
        .map(|f| {
            let at = sc.at_frame(f).expect("frame");
            rodload::truth::solve(&at).expect("simulates").observation.points_m
        })
        .collect();
    (sc, frames)
}

/// 0, 1, …, n−1, n−2, …, 1: one step of the motion between any two in a row, cyclically.
fn ping_pong(n: usize) -> Vec<usize> {
    (0..n).chain((1..n - 1).rev()).collect()
}

fn track(c: &mut Criterion) {
    let mut group = c.benchmark_group("track");
    let cases = [
        ("dirac_single_sliding_peg", "sliding_peg.toml", 0..30, Model::dirac()),
        ("dirac_double_jump", "jump.toml", 15..30, Model::dirac()),
        ("fourier_sliding_peg", "sliding_peg.toml", 0..30, Model::fourier()),
    ];
    for (label, file, range, model) in cases {
        let (sc, frames) = frames(file, range);
        let order = ping_pong(frames.len());
        let estimator = Estimator::from_setup(sc.fit_setup(false).expect("setup"));
        let mut tracker = Tracker::new(estimator.clone(), model, TrackOptions::default()).expect("tracker");
        tracker.update(&frames[0]).expect("first frame");
        let mut i = 0;
        group.bench_function(format!("warm_{label}"), |b| {
            b.iter(|| {
                i = (i + 1) % order.len();
                tracker.update(black_box(&frames[order[i]])).expect("frame")
            })
        });
        let mut j = 0;
        group.bench_function(format!("cold_{label}"), |b| {
            b.iter(|| {
                j = (j + 1) % order.len();
                estimator.estimate(black_box(&frames[order[j]]), &model).expect("frame")
            })
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(4));
    targets = track
}
criterion_main!(benches);
