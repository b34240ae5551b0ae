//! The sequential procedure runs some fits ahead on the other core (the unloaded model's scan
//! beside its fit; the two-force count's pair starts beside the one-force count; a significant
//! step's larger fit scanned and finished beside the retest; a multi-start's next start beside
//! the current one): the numbers must not depend on it. The same estimate with every fit in
//! place (`sequential_test_with(.., false)`) and with work run ahead on a pool of one thread
//! and of two agrees bit for bit.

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

fn on_threads(threads: usize, p: &rodload::estimate::problem::FitProblem, run_ahead: bool) -> String {
    let pool = rayon::ThreadPoolBuilder::new().num_threads(threads).build().expect("a pool");
    let opts = LmOptions::default();
    let seq = pool.install(|| dirac::sequential_test_with(p, 0.01, 6, &opts, run_ahead)).expect("estimates");
    numbers(&seq)
}

#[test]
fn run_ahead_or_in_place_on_one_thread_or_two_the_estimate_is_the_same_bit_for_bit() {
    // Seed 4: the two-force fit of both comes from the pairs run ahead (fitting them with one
    // start fewer there changes these estimates, and 2 of the 120 paper estimates at seeds 1–5;
    // finishing the fit ahead with a looser limit changes the doubles);
    // the default seeds: a single load (the pairs run ahead are cancelled) and two loads whose
    // one-force count is not significant (the look-ahead grows from it: cancelled). Table II
    // tests 1 at seed 2 and 5 at seeds 2 and 3: a start run beside the one before it that, in
    // turn, would have entered the basin of the new best (keeping such a run as it ended, or
    // running it with the old incumbent only, changes them).
    let cases = [
        ("paper/table2_test1.toml", 2),
        ("paper/table2_test5.toml", 2),
        ("paper/table2_test5.toml", 3),
        ("paper/table2_test1.toml", 4),
        ("paper/table1_test03.toml", 4),
        ("paper/table1_test10.toml", 1),
        ("paper/table2_test3.toml", 1),
    ];
    for (case, seed) in cases {
        let p = problem(case, seed);
        let in_place = on_threads(2, &p, false);
        assert_eq!(on_threads(1, &p, true), in_place, "{case} at seed {seed}, one thread");
        for _ in 0..2 {
            assert_eq!(on_threads(2, &p, true), in_place, "{case} at seed {seed}, two threads");
        }
    }
}
