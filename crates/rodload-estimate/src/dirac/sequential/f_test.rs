//! The F-test rule of the sequential procedure ([`sequential_test`]): the counts grown, the
//! score-test screen, the removal refits and the Wald guard.

use std::sync::atomic::{AtomicBool, Ordering};

use crate::ahead::Alone;

use super::super::scan::{LazyScan, Scan, linear_scan};
use super::super::{
    DiracFit, Origin, PairsAhead, STARTS, best_of, best_of_with, default_tolerance_m, fit_count, fit_unloaded,
    forces_of,
};
use super::removal::removal_starts;
use super::{ABANDON_AFTER, ABANDON_FACTOR, CountRule, Sequential, Stage, stages_of};
use crate::error::EstimateError;
use crate::noise::NoiseEstimate;
use crate::problem::FitProblem;
use crate::selection::{self, CorrelatedNoise};
use crate::solver::{self, LmOptions};

/// The sequential procedure by statistics: fit 0, 1, 2, … forces, each from several starts
/// (`fit_count`), and keep adding while the F-test of the added force is significant at
/// `alpha` ([`selection::added_force_test`]) and every force of the larger fit is
/// distinguishable from zero at the same α (a Wald test on its magnitude, |F| ≥ z_{α/2} σ_F, from
/// the fit's covariance; required only of a marginal step, α/100 ≤ p < α, between two fits that
/// both pass the adequacy test: it keeps a fit that explains the data from gaining a
/// meaningless force). When one more force is not significant, two more
/// are tried against the same count (a look-ahead: two loads may only explain the shape
/// together); if neither is significant the procedure stops. The selected count is the last
/// significant one.
///
/// The global optimum at every count: after a significant step from j to k forces, the j-force
/// fit is refitted from the k-force fit with each choice of k − j forces removed; if that finds
/// a better j-force optimum the test is repeated against it (a local optimum at j makes any k
/// look significant).
///
/// Speed: before a count is fitted, the linearised scan of the fit it extends (if that fit
/// converged and passes the adequacy test) gives the decrease of the RSS that the best new
/// force (or pair) achieves to first order (a score test); below [`SCREEN_FRACTION`] of the
/// critical value the count cannot be significant and is not fitted (its stage is reported
/// from the scan); below the critical value itself only the scan's best location (or pair) and
/// the previous optimum are tried. Within a count, the remaining starts are skipped once one reaches the RSS
/// expected of a correct model (c ν, [`selection`]). Fits that extend an adequate fit stop
/// after [`EXPLORE_ITERATIONS`]; any exploratory fit stops when still above `ABANDON_FACTOR` ×
/// the default tolerance after `ABANDON_AFTER` iterations, or once a step lowers the cost by
/// less than [`EXPLORE_CHI2_TOLERANCE`]; the selected fit is then finished. The linearised scan
/// of a fit is computed once, and only when a count needs it (`LazyScan`).
///
/// Some fits run ahead on the other core when this estimate runs alone in the process
/// ([`sequential_test_with`], [`crate::ahead::Alone`]); the numbers are the same as with every
/// fit in place.
pub fn sequential_test(
    problem: &FitProblem,
    alpha: f64,
    max_forces: usize,
    opts: &LmOptions,
) -> Result<Sequential, EstimateError> {
    let running = Alone::enter();
    sequential_test_with(problem, alpha, max_forces, opts, running.alone)
}

/// [`sequential_test`], with (`run_ahead`) or without work run ahead on another core: the
/// unloaded model's scan beside its fit; the two-force count's pair starts beside the
/// one-force count (`PairsAhead`); a significant step's larger fit scanned and finished
/// beside the retest at the optimum (`After`); a multi-start's next start beside the current
/// one, kept only where it is the run in turn (`dirac/beside.rs`). Each is a pure computation
/// used only where the procedure in place would compute the same thing from the same inputs,
/// so both give the same numbers, bit for bit (tests/parallel.rs). Without: every fit in
/// place, in order, on the calling thread.
pub fn sequential_test_with(
    problem: &FitProblem,
    alpha: f64,
    max_forces: usize,
    opts: &LmOptions,
    run_ahead: bool,
) -> Result<Sequential, EstimateError> {
    let tests = Tests::new(problem, alpha);
    let stage_opts = exploratory_options(problem, opts);
    // Every run needs the unloaded model's scan (the one-force starts) and its fit: one on
    // each core (rayon); the scan outside the clock of any stage, as it always was.
    let unloaded = || {
        let t0 = std::time::Instant::now();
        (fit_unloaded(problem, opts), t0.elapsed().as_secs_f64())
    };
    let (scan0, unloaded) = if run_ahead {
        rayon::join(|| linear_scan(problem, None), unloaded)
    } else {
        let scan0 = linear_scan(problem, None);
        (scan0, unloaded())
    };
    let scan0 = LazyScan::computed(problem, None, scan0?);
    let mut counts = Counts::new(max_forces);
    counts.fits[0] = Some(unloaded.0?);
    counts.elapsed[0] = unloaded.1;
    // The two-force count's first starts run ahead on the other core while the one-force count
    // is fitted and screened (with the exploratory options: `Search::fit_next`); taken if that
    // is what follows, else cancelled.
    let pairs = PairsAhead::new(tests.good_enough_m(2), stage_opts);
    let search =
        Search { problem, tests, stage_opts, opts, pairs: (run_ahead && max_forces >= 2).then_some(&pairs), run_ahead };
    let scan0_done = scan0.get()?;
    let grow_and_finish = |counts: &mut Counts| {
        let grown = search.grow(&scan0, counts, max_forces);
        pairs.cancel();
        let (tried, reached, selected) = grown?;
        finish(problem, counts, selected, opts)?;
        let selected = wald_guard(problem, &search.tests, counts, selected, &search.stage_opts, opts)?;
        Ok::<_, EstimateError>((tried, reached, selected))
    };
    // The scope waits for a cancelled run to reach its next check: the selected fit is
    // finished meanwhile.
    let grown = if let Some(ahead) = search.pairs {
        rayon::scope(|s| {
            s.spawn(|_| ahead.run(problem, scan0_done));
            grow_and_finish(&mut counts)
        })
    } else {
        grow_and_finish(&mut counts)
    };
    let (tried, reached, selected) = grown?;
    let fit = counts.fits[selected].clone().expect("the selected count was fitted");
    let (stages, rms_by_terms_m) =
        counts.stages(&search.tests.floored, (problem.observed.len(), problem.params_per_force()), tried, selected);
    let ev = &fit.report.evaluation;
    let noise_correlation = Some(CorrelatedNoise::from_residuals(&ev.residuals, &ev.model_points));
    Ok(Sequential {
        fit,
        rms_by_terms_m,
        stages,
        rule: CountRule::FTest { alpha },
        tolerance_m: None,
        reached,
        noise_correlation,
    })
}

/// What [`sequential_test`] fits and tests every count with.
struct Search<'a> {
    problem: &'a FitProblem,
    tests: Tests<'a>,
    /// The exploratory fits' options ([`exploratory_options`]).
    stage_opts: LmOptions,
    /// The caller's options.
    opts: &'a LmOptions,
    /// The two-force count's fits from the unloaded model's pairs, run ahead (`sequential_test`).
    pairs: Option<&'a PairsAhead>,
    /// Whether work runs ahead ([`sequential_test_with`]).
    run_ahead: bool,
}

/// What one tried count decides ([`Search::try_count`]).
enum Next {
    /// Not significant: the same count stays selected; `refitted` if its fit was replaced by a
    /// better optimum (its scan is stale).
    Stay { refitted: bool },
    /// Significant: this count is selected.
    Select(usize),
}

impl Search<'_> {
    /// The counts grown from the unloaded fit in `counts`, by one or (the look-ahead) two
    /// forces at a time, until neither is significant or `max_forces` is reached: the largest
    /// count tried, whether the rule finished (a further force was not significant, or one
    /// could still have been added) and the selected count.
    fn grow(
        &self,
        scan0: &LazyScan,
        counts: &mut Counts,
        max_forces: usize,
    ) -> Result<(usize, bool, usize), EstimateError> {
        // The scan of the selected fit (selected > 0), until it changes.
        let mut current: Option<LazyScan> = None;
        let mut tried = 0;
        let mut selected = 0;
        'grow: loop {
            for added in 1..=2 {
                let k = selected + added;
                if k > max_forces {
                    return Ok((tried, selected < max_forces, selected));
                }
                tried = tried.max(k);
                let t_count = std::time::Instant::now();
                let from = counts.fits[selected].clone().expect("the selected count was fitted");
                if selected > 0 && current.is_none() {
                    current = Some(match counts.after.as_mut().and_then(|a| a.scan_of(&from)) {
                        Some(scan) => LazyScan::computed(self.problem, Some(from.clone()), scan),
                        None => LazyScan::new(self.problem, Some(from.clone())),
                    });
                }
                let scan = current.as_ref().unwrap_or(scan0);
                match self.try_count(counts, selected, added, (&from, scan, scan0), t_count)? {
                    Next::Stay { refitted } => {
                        if refitted {
                            current = None;
                        }
                    }
                    Next::Select(next) => {
                        selected = next;
                        current = None;
                        continue 'grow;
                    }
                }
            }
            return Ok((tried, true, selected));
        }
    }

    /// Count `selected + added` fitted from the selected count's fit (`at`: that fit, its scan
    /// and the unloaded model's) unless screened, and its step tested; if significant, tested
    /// again against a better optimum of the selected count, and (two more forces) the count
    /// between tried.
    fn try_count(
        &self,
        counts: &mut Counts,
        selected: usize,
        added: usize,
        at: (&DiracFit, &LazyScan, &LazyScan),
        t_count: std::time::Instant,
    ) -> Result<Next, EstimateError> {
        let from = at.0;
        let k = selected + added;
        let Some(to) = self.fit_next(counts, selected, added, at, t_count)? else {
            return Ok(Next::Stay { refitted: false });
        };
        let step = self.tests.step(from, &to);
        counts.against[k] = Some((step.var_m2, step.dof));
        if !self.tests.significant(from, &to, &step) {
            return Ok(Next::Stay { refitted: false });
        }
        // Significant: make sure the count it is tested against is at its optimum. Meanwhile,
        // on the other core, what follows if `to` stays selected: its scan and its finish.
        if selected > 0 && !self.run_ahead {
            if self.retest_at_optimum(counts, selected, added, from, &to)? == Some(false) {
                return Ok(Next::Stay { refitted: true });
            }
        } else if selected > 0 {
            // `done`: the retest is over (the work after it then runs here, in order, and the
            // finish is left to be computed where it is needed).
            let (stays, done) = (AtomicBool::new(true), AtomicBool::new(false));
            let (retest, after) = rayon::join(
                || {
                    let r = self.retest_at_optimum(counts, selected, added, from, &to);
                    if matches!(r, Ok(Some(false))) {
                        stays.store(false, Ordering::Release);
                    }
                    done.store(true, Ordering::Release);
                    r
                },
                || {
                    let beside = !done.load(Ordering::Acquire);
                    stays.load(Ordering::Acquire).then(|| After::of(self.problem, &to, self.opts, beside))
                },
            );
            counts.after = after;
            if retest? == Some(false) {
                return Ok(Next::Stay { refitted: true });
            }
        }
        if added == 2 && self.count_between_suffices(counts, selected, &to)? {
            return Ok(Next::Select(selected + 1));
        }
        Ok(Next::Select(k))
    }

    /// The score test of count `k` = `selected + added` from the linearised scan of an
    /// adequate `from`: None when it cannot be significant (below [`SCREEN_FRACTION`] of the
    /// critical value; its stage is then the scan's RSS), else whether it is significant to
    /// first order (true when not screened at all).
    fn screen(
        &self,
        counts: &mut Counts,
        k: usize,
        added: usize,
        from: &DiracFit,
        scan: &LazyScan,
        t_count: std::time::Instant,
    ) -> Result<Option<bool>, EstimateError> {
        let scan = scan.get()?;
        let tests = &self.tests;
        let gain =
            if added == 2 { scan.best_pair_gain_m2(self.problem.rod.length_m) } else { scan.best_single_gain_m2() };
        let q = self.problem.params_per_force() * added;
        let stat = gain / (q as f64 * tests.floored.max_var_m2());
        if stat < SCREEN_FRACTION * tests.critical(q) {
            counts.screened_rss[k] = Some((rss(from) - gain).max(0.0));
            counts.elapsed[k] += t_count.elapsed().as_secs_f64();
            return Ok(None);
        }
        Ok(Some(stat >= tests.critical(q)))
    }

    /// The best fit of count `selected + added` from the selected count's fit (`at` as in
    /// [`Search::try_count`]), kept in `counts`; None when the score test screens it out.
    fn fit_next(
        &self,
        counts: &mut Counts,
        selected: usize,
        added: usize,
        at: (&DiracFit, &LazyScan, &LazyScan),
        t_count: std::time::Instant,
    ) -> Result<Option<DiracFit>, EstimateError> {
        let (from, scan, scan0) = at;
        let k = selected + added;
        let adequate = from.report.termination.converged() && self.tests.adequate(from);
        let mut lin_significant = true;
        if adequate && counts.fits[k].is_none() {
            match self.screen(counts, k, added, from, scan, t_count)? {
                Some(significant) => lin_significant = significant,
                None => {
                    self.pairs.filter(|_| k == 2).inspect(|p| p.cancel());
                    return Ok(None);
                }
            }
        }
        if k == 2 && !lin_significant {
            // The probe from the scan's best pair only: not the thorough starts run ahead.
            self.pairs.inspect(|p| p.cancel());
        }
        let extra = counts.fits[k - 1].as_ref().filter(|_| k - 1 > selected);
        // An adequate fit's extension is probably spurious: probe it with the cap, from the
        // scan's best location (or pair) only unless the score test is already significant.
        // One that does not explain the data needs more forces: search and fit them fully.
        let (count_opts, count) = if adequate {
            (self.stage_opts, if lin_significant { STARTS } else { 1 })
        } else {
            (LmOptions { max_iterations: self.opts.max_iterations, ..self.stage_opts }, STARTS)
        };
        let origin = Origin { from, scan, scan0, extra, pairs: self.pairs, speculate: self.run_ahead };
        let fit = match fit_count(self.problem, k, origin, self.tests.good_enough_m(k), &count_opts, count) {
            Ok(fit) => fit,
            // No start of k forces reached a fit (few, noisy points: each start's solve failed,
            // or the scan left no place for another force): the data do not support k forces,
            // as for a count the score test screens out.
            Err(EstimateError::Solve(_) | EstimateError::NoStart { .. }) if counts.fits[k].is_none() => {
                counts.elapsed[k] += t_count.elapsed().as_secs_f64();
                return Ok(None);
            }
            Err(e) => return Err(e),
        };
        keep_better(&mut counts.fits[k], fit);
        counts.screened_rss[k] = None;
        counts.elapsed[k] += t_count.elapsed().as_secs_f64();
        Ok(Some(counts.fits[k].clone().expect("just fitted")))
    }

    /// The selected count refitted from `to` (`added` more forces) with each choice of
    /// `added` forces removed: None if that finds no better optimum than `from`, else whether
    /// the step to `to` is still significant against the better one (which replaces it).
    fn retest_at_optimum(
        &self,
        counts: &mut Counts,
        selected: usize,
        added: usize,
        from: &DiracFit,
        to: &DiracFit,
    ) -> Result<Option<bool>, EstimateError> {
        let t_refit = std::time::Instant::now();
        let starts = removal_starts(self.problem, to, added);
        let refit = best_of_with(self.problem, selected, &starts, Some(to), (0.0, self.run_ahead), &self.stage_opts)?;
        counts.elapsed[selected] += t_refit.elapsed().as_secs_f64();
        if refit.rms_m() < from.rms_m() {
            counts.fits[selected] = Some(refit);
            let from = counts.fits[selected].as_ref().expect("just set");
            let step = self.tests.step(from, to);
            counts.against[selected + added] = Some((step.var_m2, step.dof));
            return Ok(Some(self.tests.significant(from, to, &step)));
        }
        Ok(None)
    }

    /// Two more forces: the count between, refitted from the larger fit `to` (each force
    /// removed, near pairs merged), may be enough after all: the look-ahead jumped it because
    /// its own search failed (a coincident pair standing for one load that the one-force
    /// starts missed, as under a large deflection). Whether it is (significant against the
    /// selected count, and `to` not significant against it).
    fn count_between_suffices(
        &self,
        counts: &mut Counts,
        selected: usize,
        to: &DiracFit,
    ) -> Result<bool, EstimateError> {
        let (mid, k) = (selected + 1, selected + 2);
        let tests = &self.tests;
        let t_refit = std::time::Instant::now();
        let starts = removal_starts(self.problem, to, 1);
        let refit = best_of_with(self.problem, mid, &starts, Some(to), (0.0, self.run_ahead), &self.stage_opts)?;
        counts.elapsed[mid] += t_refit.elapsed().as_secs_f64();
        if !counts.fits[mid].as_ref().is_none_or(|f| refit.rms_m() < f.rms_m()) {
            return Ok(false);
        }
        let from = counts.fits[selected].clone().expect("the selected count was fitted");
        let (low, high) = (tests.step(&from, &refit), tests.step(&refit, to));
        let enough = tests.significant(&from, &refit, &low) && !tests.significant(&refit, to, &high);
        counts.fits[mid] = Some(refit);
        counts.against[mid] = Some((low.var_m2, low.dof));
        if enough {
            counts.against[k] = Some((high.var_m2, high.dof));
        }
        Ok(enough)
    }
}

/// The Wald guard on the selected count of [`sequential_test`] (finished): while the selected
/// fit does not explain the data (the adequacy test rejects it, so the noise model behind the
/// steps' F-tests is in doubt) and some force of it is not distinguishable from zero at α (|F| < z_{α/2} σ_F, σ_F honest under
/// correlated residuals, [`crate::conditioning::FitUncertainty::dirac`]), the count below is
/// refitted from it (each force removed, near pairs merged) and selected instead. The steps'
/// F-test counts a force that lowers the RSS beyond the noise model's reach as found; but a
/// force the shape does not determine (by the clamp it trades against the base pose: 41 ± 38 N
/// on the window photograph of Table I test 7, where the load is 0.32 N at 163 mm) is not a
/// load found, whatever it buys in RSS against a noise model that a smooth error outgrows. A
/// fit that explains the data stands on its F-tests (and the Wald condition of marginal
/// steps): two loads so close that each is uncertain alone (stress22: 1.9 ± 1.2 N and
/// 1.6 ± 1.2 N, 25 mm apart) are still two.
fn wald_guard(
    problem: &FitProblem,
    tests: &Tests,
    counts: &mut Counts,
    mut selected: usize,
    stage_opts: &LmOptions,
    opts: &LmOptions,
) -> Result<usize, EstimateError> {
    while selected > 0 {
        let to = counts.fits[selected].clone().expect("the selected count was fitted");
        if tests.adequate(&to) || tests.distinct(&to) {
            break;
        }
        let lower = selected - 1;
        if lower > 0 {
            let t = std::time::Instant::now();
            let refit = best_of(problem, lower, &removal_starts(problem, &to, 1), Some(&to), 0.0, stage_opts)?;
            keep_better(&mut counts.fits[lower], refit);
            counts.elapsed[lower] += t.elapsed().as_secs_f64();
            finish(problem, counts, lower, opts)?;
        }
        selected = lower;
    }
    Ok(selected)
}

/// Finish count `k`'s fit with the caller's options: every exploratory fit stopped at the χ²
/// tail tolerance or its iteration limit; the unloaded fit already has them.
fn finish(problem: &FitProblem, counts: &mut Counts, k: usize, opts: &LmOptions) -> Result<(), EstimateError> {
    if k == 0 {
        return Ok(());
    }
    let t = std::time::Instant::now();
    let fit = counts.fits[k].as_ref().expect("the count was fitted");
    let done = match counts.after.as_mut().and_then(|a| a.finished_of(fit)) {
        Some(done) => done,
        None => finished(problem, fit, opts)?,
    };
    counts.fits[k] = Some(done);
    counts.elapsed[k] += t.elapsed().as_secs_f64();
    Ok(())
}

/// `fit` finished with the caller's options ([`finish`]).
fn finished(problem: &FitProblem, fit: &DiracFit, opts: &LmOptions) -> Result<DiracFit, EstimateError> {
    let mut params = fit.params.clone();
    let report = solver::solve_near(problem, &fit.layout, &mut params, Some(fit.report.evaluation.z), opts)?;
    let forces = forces_of(problem, &fit.layout, &params, &report.evaluation.z)?;
    Ok(DiracFit { layout: fit.layout, params, report, forces })
}

/// What follows a significant step if its larger fit stays selected, computed beside the
/// retest at the optimum ([`Search::try_count`]): the fit's linearised scan (the next count's
/// screen) and the fit finished with the caller's options (if it is the one selected in the
/// end). Each is used only for that same fit (the same layout, parameters and base wrench, bit
/// for bit), so the numbers are those computed in place. An error is left to recur there.
struct After {
    fit: DiracFit,
    scan: Option<Scan>,
    finished: Option<DiracFit>,
}

impl After {
    /// `finish`: the finish too (it may not be needed: only on a core that would be idle).
    fn of(problem: &FitProblem, fit: &DiracFit, opts: &LmOptions, finish: bool) -> Self {
        let scan = linear_scan(problem, Some(fit)).ok();
        let finished = if finish { finished(problem, fit, opts).ok() } else { None };
        Self { fit: fit.clone(), scan, finished }
    }

    fn is_for(&self, fit: &DiracFit) -> bool {
        let (a, b) = (&self.fit, fit);
        a.layout == b.layout && a.params == b.params && a.report.evaluation.z == b.report.evaluation.z
    }

    /// The scan, if computed for `fit` (once).
    fn scan_of(&mut self, fit: &DiracFit) -> Option<Scan> {
        if self.is_for(fit) { self.scan.take() } else { None }
    }

    /// The finished fit, if computed for `fit` (once).
    fn finished_of(&mut self, fit: &DiracFit) -> Option<DiracFit> {
        if self.is_for(fit) { self.finished.take() } else { None }
    }
}

/// The options of [`sequential_test`]'s exploratory fits: given up when still far above the
/// noise after `ABANDON_AFTER` iterations, at most [`EXPLORE_ITERATIONS`], and stopped by the
/// χ² tail tolerance ([`EXPLORE_CHI2_TOLERANCE`]).
fn exploratory_options(problem: &FitProblem, opts: &LmOptions) -> LmOptions {
    let l = problem.rod.length_m;
    let points = &problem.observed.points_m;
    let far_m = ABANDON_FACTOR * default_tolerance_m(&problem.observed).max(selection::noise_floor_var_m2(l).sqrt());
    LmOptions {
        abandon: Some((ABANDON_AFTER, far_m)),
        max_iterations: EXPLORE_ITERATIONS.min(opts.max_iterations),
        tail_tolerance: Some((ABANDON_AFTER, selection::chi2_cost_tolerance(EXPLORE_CHI2_TOLERANCE, points.len()))),
        ..*opts
    }
}

/// Σ|r_i|² of a fit \[m²\].
fn rss(f: &DiracFit) -> f64 {
    f.report.evaluation.sum_squares()
}

/// Whether `to`, with more forces than `from` (both fits to `problem`'s points), passes the
/// sequential procedure's test of a step at `alpha` ([`sequential_test`]: the F-test against
/// the residuals' noise model, and the Wald condition of a marginal step).
pub fn step_significant(problem: &FitProblem, alpha: f64, from: &DiracFit, to: &DiracFit) -> bool {
    let tests = Tests::new(problem, alpha);
    let step = tests.step(from, to);
    tests.significant(from, to, &step)
}

/// The tests of [`sequential_test`] on one problem: the F-test of added forces against the
/// floored noise estimate, with the Wald condition on marginal steps, and the adequacy test.
struct Tests<'a> {
    problem: &'a FitProblem,
    floored: NoiseEstimate,
    alpha: f64,
    /// z_{α/2}: the Wald condition's multiple of σ_F.
    z_alpha: f64,
}

impl<'a> Tests<'a> {
    fn new(problem: &'a FitProblem, alpha: f64) -> Self {
        let floored = problem.observed.noise().floored(problem.rod.length_m);
        let z_alpha = selection::z_two_sided(alpha);
        Self { problem, floored, alpha, z_alpha }
    }

    /// The F-test's critical value for `q` added parameters.
    fn critical(&self, q: usize) -> f64 {
        selection::f_critical(self.alpha, q as f64, self.floored.dof.max(1.0))
    }

    /// The RMS a correct model with k forces leaves on average: c ν / N_p.
    fn good_enough_m(&self, k: usize) -> f64 {
        let p = (5 + self.problem.params_per_force() * k) as f64;
        (self.floored.scale_m2() * self.floored.residual_dof(p) / self.problem.observed.len() as f64).sqrt()
    }

    /// Whether a fit explains the data ([`selection::adequacy`]).
    fn adequate(&self, fit: &DiracFit) -> bool {
        let ev = &fit.report.evaluation;
        selection::adequacy(&self.floored, &ev.residuals, &ev.model_points, fit.layout.globals_len() as f64).consistent
    }

    /// The Wald condition: every force of the fit distinguishable from zero at the same α
    /// (|F| ≥ z σ_F): the F-test alone accepts a huge, meaningless force where the shape hardly
    /// sees one (next to the clamp, 20 ± 29 N), which lowers the RSS by a noise-sized amount.
    fn distinct(&self, fit: &DiracFit) -> bool {
        crate::conditioning::FitUncertainty::dirac_with(self.problem, fit, crate::conditioning::Numbers::Skip)
            .is_none_or(|u| u.loads.iter().all(|l| l.magnitude_n >= self.z_alpha * l.magnitude_sd_n))
    }

    /// The F-test of the step from `from` to `to`, against the noise of the fits' residuals
    /// ([`Tests::against`]). Against the smaller fit's noise model (the null hypothesis's) and
    /// the larger's, the larger p-value: a spurious force absorbs some of a smooth error, so
    /// the larger fit's residuals understate it. But against the larger's alone when the
    /// smaller fit's residuals hold a shape it misses rather than noise: when the larger fit's
    /// residuals are white (the added forces explained all of the smaller's correlation), or
    /// the smaller's are smoother than any noise model ([`CorrelatedNoise::saturated`]).
    fn step(&self, from: &DiracFit, to: &DiracFit) -> Step {
        let (ev_to, ev_from) = (&to.report.evaluation, &from.report.evaluation);
        let change: Vec<_> = ev_to.model_points.iter().zip(&ev_from.model_points).map(|(a, b)| a - b).collect();
        let q = self.problem.params_per_force() * (to.forces.len() - from.forces.len());
        // `against`'s third value: Some(saturated) when the residuals are correlated.
        let (var_to, dof_to, to_correlated) = self.against(to, &change);
        let p_to = selection::added_force_test_against(var_to, dof_to, rss(from), rss(to), q).1;
        let (var_null, dof_null, from_correlated) = self.against(from, &change);
        let misfit = from_correlated == Some(true) || to_correlated.is_none();
        let p_null = selection::added_force_test_against(var_null, dof_null, rss(from), rss(to), q).1;
        let (p, var_m2, dof) =
            if misfit || p_to >= p_null { (p_to, var_to, dof_to) } else { (p_null, var_null, dof_null) };
        Step { p, var_m2, dof }
    }

    /// The noise variance \[m²\] and dof to measure a change `change` of the fitted shape
    /// against, from the residuals of `fit`. When they are correlated along the rod
    /// ([`CorrelatedNoise`], tested at [`selection::CORRELATION_ALPHA`]): the noise variance along
    /// the change, at least the floored white estimate, with the correlated estimate's fewer
    /// dof (a smooth sensor error is as large along a force's smooth signature as its
    /// long-range variance, which fourth differences do not see). White residuals: the floored
    /// white estimate of [`selection::added_force_test`].
    /// Also, when they are correlated, whether they are saturated ([`CorrelatedNoise::saturated`]).
    fn against(&self, fit: &DiracFit, change: &[nalgebra::Vector3<f64>]) -> (f64, f64, Option<bool>) {
        let ev = &fit.report.evaluation;
        let corr = CorrelatedNoise::from_residuals(&ev.residuals, &ev.model_points);
        if corr.detected {
            let along = corr.var_along_m2(change, &ev.model_points);
            (along.max(self.floored.max_var_m2()), corr.dof.min(self.floored.dof), Some(corr.saturated()))
        } else {
            (self.floored.max_var_m2(), self.floored.dof, None)
        }
    }

    /// Whether the step from `from` to `to` ([`Tests::step`]) is significant. The Wald condition presumes a
    /// correct model, and it only keeps a fit that already explains the data from gaining a
    /// meaningless force: a step from a fit that does not explain the data, or to one that does
    /// not (its covariance scaled by a residual full of misfit), is not held to it. And it only
    /// judges marginal steps (α/100 ≤ p < α), where the location search makes the F-test's
    /// nominal rate least trustworthy; a step far beyond noise stands on the F-test.
    fn significant(&self, from: &DiracFit, to: &DiracFit, step: &Step) -> bool {
        let p = step.p;
        p < self.alpha
            && (p < WALD_BAND * self.alpha || !self.adequate(from) || !self.adequate(to) || self.distinct(to))
    }
}

/// One step's F-test ([`Tests::step`]): its p-value, and the noise variance \[m²\] and dof it
/// was measured against.
struct Step {
    p: f64,
    var_m2: f64,
    dof: f64,
}

/// Per count of [`sequential_test`]: the best fit found, or the scan's RSS when the count was
/// screened, the noise variance and dof its last test used, and the wall time spent on it.
struct Counts {
    fits: Vec<Option<DiracFit>>,
    screened_rss: Vec<Option<f64>>,
    against: Vec<Option<(f64, f64)>>,
    elapsed: Vec<f64>,
    /// The scan and finish of the last significant step's larger fit, computed ahead.
    after: Option<After>,
}

impl Counts {
    fn new(max_forces: usize) -> Self {
        Self {
            fits: vec![None; max_forces + 1],
            screened_rss: vec![None; max_forces + 1],
            against: vec![None; max_forces + 1],
            elapsed: vec![0.0; max_forces + 1],
            after: None,
        }
    }

    /// The stages of the counts up to `tried` (each tested against the one before) and the
    /// RMS of each count ≥ 1 (`per_force`: the unknowns of one force).
    fn stages(
        &self,
        floored: &NoiseEstimate,
        (np, per_force): (usize, usize),
        tried: usize,
        selected: usize,
    ) -> (Vec<Stage>, Vec<f64>) {
        let rms_of = |j: usize| match (&self.fits[j], self.screened_rss[j]) {
            (Some(f), _) => f.rms_m(),
            (None, Some(r)) => (r / np as f64).sqrt(),
            (None, None) => f64::NAN,
        };
        let counts: Vec<usize> =
            (0..=tried).filter(|&j| self.fits[j].is_some() || self.screened_rss[j].is_some()).collect();
        let listed: Vec<(usize, f64)> = counts.iter().map(|&j| (j, rms_of(j))).collect();
        // The noise its last test measured a count against (from the count selected then).
        let mut stages = stages_of(floored, (&listed, per_force), np, selected, |t| self.against[t]);
        for st in &mut stages {
            st.screened = self.fits[st.terms].is_none();
            st.elapsed_s = self.elapsed[st.terms];
        }
        let rms_by_terms_m = counts.iter().filter(|&&j| j > 0).map(|&j| rms_of(j)).collect();
        (stages, rms_by_terms_m)
    }
}

/// Keep the better (lower RMS) of `slot` and `fit`.
fn keep_better(slot: &mut Option<DiracFit>, fit: DiracFit) {
    if slot.as_ref().is_none_or(|f| fit.rms_m() < f.rms_m()) {
        *slot = Some(fit);
    }
}

/// The Wald condition of [`sequential_test`] judges steps with α × WALD_BAND ≤ p < α only.
pub const WALD_BAND: f64 = 0.01;

/// The exploratory fits of [`sequential_test`] stop once an accepted step after the first
/// `ABANDON_AFTER` iterations lowers the cost by less than this many χ² units σ̂²
/// ([`selection::chi2_cost_tolerance`], [`LmOptions::tail_tolerance`]; from the first iteration
/// on, it stopped a three-force fit of the ramp (stress11, seed 1) at 0.1171 mm instead of
/// 0.1129 mm, before its new force had moved): the F-test's critical
/// decrease is q F_crit ≈ 10 units for one more force, so the RSS is known well enough for it.
/// Multi-force fits of ill-conditioned loads creep along a valley in the locations: on the
/// stress case with four loads, iterations 61–97 of the four-force fit lowered the cost by 0.4
/// units in all, about 0.01 per step. The selected fit is finished with the caller's tolerance.
/// The price: a fit that creeps more slowly still stops short by a fraction of a unit, which
/// can move a marginal step across the Wald band (stress22, two loads 25 mm apart: the
/// two-force fit stops at 0.1146 mm, 0.7 % above its optimum, p = 2e-4 instead of 5e-5, and
/// one force is chosen; at 0.01 units the same, at 0 the quad takes 60 % longer).
pub const EXPLORE_CHI2_TOLERANCE: f64 = 0.05;

/// Iteration limit of the exploratory fits of [`sequential_test`] (a count that may be
/// rejected); the selected fit is finished with the caller's limit.
pub const EXPLORE_ITERATIONS: usize = 40;

/// A count is not fitted when the score test's statistic (the linearised decrease of the RSS)
/// is below this fraction of the critical value ([`sequential_test`]). Near the previous
/// optimum the new forces are small and the linearisation accurate: the fitted statistic over
/// the linearised one was at most 1.29 on 355 probes of adequate fits (the stress scenarios at
/// seeds 1–6 and the paper's at seeds 101–102, fitted with the screen off; 1.035 among those
/// with the linearised statistic at 0.7–1 × the critical value), so a count screened below
/// 1/1.29 ≈ 0.775 of the critical value would need a worse linearisation than any seen there to
/// be significant. Rounded down to 0.75: no decision there changed from the screen off (or at
/// the earlier 0.5), and the four-force look-ahead of Table II test 6 (0.61 × the critical
/// value) is no longer fitted.
pub const SCREEN_FRACTION: f64 = 0.75;
