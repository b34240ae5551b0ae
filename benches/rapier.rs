//! rapier engine speed on a paper case: Table I test 10 (one peg, 0.3 m wire), frictionless and
//! with μ = 0.5, at the default 40 segments, from the peg outside the rod (200 pressing steps)
//! to the settle rule (link speeds ≤ 1e-5 m/s and relative moment imbalance ≤ 1e-3). Before
//! timing, one solve of each prints its steps, time per step and residual.

use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, criterion_group, criterion_main};
use rodload::engine::rapier;
use rodload::scenario::Scenario;

fn rapier_paper_case(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper/table1_test10.toml");
    let sc = Scenario::from_path(&path).expect("bundled scenario");
    let mut group = c.benchmark_group("rapier_settle");
    for mu in [0.0, 0.5] {
        let friction = vec![mu; sc.pegs.len()];
        let settings = sc.engine.rapier;
        let solve =
            || rapier::solve(&sc.rod, &sc.base, black_box(&sc.loads), &sc.pegs, &friction, &settings).expect("settles");
        let once = solve();
        eprintln!(
            "table1_test10 mu = {mu}: {} segments, {} steps, {:.3} s, {:.2} ms/step, residual {:.2e}, \
             largest link speed {:.1e} m/s",
            once.segments(),
            once.steps,
            once.elapsed_s,
            1e3 * once.elapsed_s / once.steps as f64,
            once.residual,
            once.max_speed_m_s
        );
        group.bench_function(format!("table1_test10_mu{mu}"), |b| b.iter(solve));
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(10).measurement_time(std::time::Duration::from_secs(20));
    targets = rapier_paper_case
}
criterion_main!(benches);
