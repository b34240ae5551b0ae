//! The sequential procedure runs some fits ahead on the other core (the unloaded model's scan
//! beside its fit; the two-force count's pair starts beside the one-force count): the numbers
//! must not depend on it. The same estimate on a pool of one thread (everything inline, in
//! order) and of two (run ahead, taken or cancelled) agrees bit for bit.

use std::path::Path;

use rodload::estimate::dirac;
use rodload::estimate::solver::LmOptions;
use rodload::scenario::Scenario;
use rodload::trial;
use rodload::truth;

fn problem(rel: &str, seed: u64) -> rodload::estimate::problem::FitProblem {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios").join(rel);
    let mut sc = Scenario::from_path(&path).expect("bundled scenario");
    sc.observation.seed = seed;
    let gt = truth::solve(&sc).expect("solves");
    let obs = truth::observe(&sc, &gt, &sc.observation).expect("observes");
    trial::fit_problem(&sc, &obs).expect("problem")
}

/// Everything of a sequential estimate but its timings, exactly (`{:?}` of an f64 round-trips).
fn numbers(seq: &dirac::Sequential) -> String {
    let stages: Vec<_> = seq.stages.iter().map(|s| (s.terms, s.rms_m, s.screened, s.p_value)).collect();
    format!(
        "{:?} {:?} {:?} {:?} {:?} {:?}",
        seq.fit.params.globals,
        seq.fit.params.alpha,
        seq.fit.report.termination,
        seq.fit.report.iterations,
        seq.rms_by_terms_m,
        stages
    )
}

fn on_threads(threads: usize, p: &rodload::estimate::problem::FitProblem) -> String {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a pool");
    let seq = pool.install(|| dirac::sequential_test(p, 0.01, 6, &LmOptions::default())).expect("estimates");
    numbers(&seq)
}

#[test]
fn one_thread_and_two_give_the_same_estimate_bit_for_bit() {
    // Seed 4: the two-force fit of both comes from the pairs run ahead (fitting them with one
    // start fewer there changes these estimates, and 2 of the 120 paper estimates at seeds 1–5);
    // the default seeds: a single load (the pairs run ahead are cancelled) and two loads whose
    // one-force count is not significant (the look-ahead grows from it: cancelled).
    let cases = [
        ("paper/table2_test1.toml", 4),
        ("paper/table1_test03.toml", 4),
        ("paper/table1_test10.toml", 1),
        ("paper/table2_test3.toml", 1),
    ];
    for (case, seed) in cases {
        let p = problem(case, seed);
        let one = on_threads(1, &p);
        for _ in 0..2 {
            assert_eq!(on_threads(2, &p), one, "{case} at seed {seed}");
        }
    }
}
