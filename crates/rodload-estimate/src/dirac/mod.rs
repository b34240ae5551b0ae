//! The sliding-Dirac estimator (paper eq. 8) and the sequential procedure of §II-D.
//!
//! Initial guesses come from the data: in the nominal base frame the deflection w(u) of a
//! cantilever under a point load P at a is, to first order (Euler–Bernoulli),
//!
//! ```text
//! g_a(u) = u² (3a − u) / (6 E I)   (u ≤ a),      a² (3u − a) / (6 E I)   (u > a)
//! w(u) ≈ w0 + θ u + P g_a(u)                      (w0, θ: rigid misregistration)
//! ```
//! which is linear in (w0, θ, P) for fixed a. Scanning a over the rod and solving the small
//! least-squares problem in closed form ranks the candidate load locations; the best few are
//! the starts of the nonlinear fit (a cheap multi-start). For the k-th force of the
//! sequential procedure the same scan runs on the residual deflection of the fit with k − 1
//! forces, and the earlier forces start where they were.

use std::sync::atomic::{AtomicBool, Ordering};

use nalgebra::{DVector, Vector3};

use crate::ahead::{Ahead, Alone};
use crate::error::{EstimateError, SolveError};
use crate::layout::{self, ModelKind, ParamLayout};
use crate::observed::ObservedPoints;
use crate::problem::{FitParams, FitProblem};
use crate::solver::{self, FitReport, LmOptions, Merge, Termination};

mod beside;
pub mod discs;
mod incumbent;
mod scan;
mod sequential;

pub use incumbent::{Incumbent, MERGE_LOCATION, MERGE_MAGNITUDE};

pub use scan::OneMoreForce;
use scan::{LazyScan, starts_after};
pub use sequential::{
    CountRule, EXPLORE_CHI2_TOLERANCE, EXPLORE_ITERATIONS, SCREEN_FRACTION, Sequential, Stage, WALD_BAND, select,
    sequential, sequential_test, sequential_test_with, step_significant,
};

/// An estimated point force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatedForce {
    /// Arc length σ \[m\].
    pub s_m: f64,
    /// Force in the local frame R(σ): (c_x, c_y, 0) \[N\] (Rᵀ a d, with its axial part, for
    /// a directed force).
    pub local_n: Vector3<f64>,
    /// Force in the global frame R(σ) c \[N\].
    pub force_n: Vector3<f64>,
}

/// One fitted model.
#[derive(Debug, Clone)]
pub struct DiracFit {
    /// Layout of the parameters.
    pub layout: ParamLayout,
    /// The solution.
    pub params: FitParams,
    /// Solver report (with the final evaluation).
    pub report: FitReport,
    /// Forces ordered by arc length.
    pub forces: Vec<EstimatedForce>,
}

impl DiracFit {
    /// RMS shape error \[m\].
    pub fn rms_m(&self) -> f64 {
        self.report.evaluation.rms_m()
    }
}

/// Starts tried for each new force.
const STARTS: usize = 3;

/// Parameters of a start: nominal base pose, zero offsets, the given forces (σ, c_x, c_y),
/// or (σ, a, ·) for directed forces.
fn start_params(problem: &FitProblem, layout: &ParamLayout, forces: &[(f64, f64, f64)]) -> FitParams {
    let l = problem.rod.length_m;
    let mut g = DVector::zeros(layout.globals_len());
    problem.set_base_start(layout, &mut g);
    for (k, &(s, cx, cy)) in forces.iter().enumerate() {
        let (first, second) = layout.component_columns(k);
        g[first] = cx;
        if let Some(j) = second {
            g[j] = cy;
        }
        g[layout.beta().start + k] = layout::beta_of_sigma(s, problem.keep_out_m, l);
    }
    // A start beyond the magnitude bound (`--max-force-n`) starts on it.
    if let Some(feasible) = problem.project_forces(layout, &g) {
        g = feasible;
    }
    FitParams { globals: g, alpha: DVector::zeros(problem.observed.len()) }
}

/// The forces of a solution, ordered by arc length, with their global vectors.
pub(crate) fn forces_of(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
    z: &crate::rod::shooting::Vec6,
) -> Result<Vec<EstimatedForce>, SolveError> {
    let l = problem.rod.length_m;
    let forces = layout.forces();
    let loads = problem.loads(layout, &params.globals)?;
    let mut out: Vec<EstimatedForce> = (0..forces)
        .map(|k| {
            let (s, _) = layout::sigma_of_beta(params.globals[layout.beta().start + k], problem.keep_out_m, l);
            let (c1, c2) = layout.components(&params.globals, k);
            match (layout.directed(), problem.direction) {
                (true, Some(d)) => EstimatedForce { s_m: s, local_n: c1 * d, force_n: c1 * d },
                _ => EstimatedForce { s_m: s, local_n: Vector3::new(c1, c2, 0.0), force_n: Vector3::new(c1, c2, 0.0) },
            }
        })
        .collect();
    out.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
    if !out.is_empty() {
        let s: Vec<f64> = out.iter().map(|f| f.s_m).collect();
        let states = states_at(problem, (layout, params, z), &loads, &s)?;
        for (f, st) in out.iter_mut().zip(&states) {
            if layout.directed() {
                f.local_n = st.r.tr_mul(&f.force_n);
            } else {
                f.force_n = st.r * f.local_n;
            }
        }
    }
    Ok(out)
}

/// The start of an estimated force: (σ, c_x, c_y), or (σ, a, 0) along the problem's known
/// direction (a = F · d).
pub(crate) fn guess_of(problem: &FitProblem, f: &EstimatedForce) -> ForceGuess {
    match problem.direction {
        Some(d) => (f.s_m, f.force_n.dot(&d), 0.0),
        None => (f.s_m, f.local_n.x, f.local_n.y),
    }
}

/// The fitted rod's states at the ascending arc lengths `s` of the solution (`layout`,
/// `params`, its base wrench `z`), integrated from the base under `loads` (its loads), on the
/// fit's own partition: the points' comparison arc lengths are stops too, so that the states
/// are those of the model the fit compared with the points, whatever the step count.
pub(crate) fn states_at(
    problem: &FitProblem,
    (layout, params, z): (&ParamLayout, &FitParams, &crate::rod::shooting::Vec6),
    loads: &crate::rod::LoadSet,
    s: &[f64],
) -> Result<Vec<crate::rod::RodState>, SolveError> {
    let y0 = problem.initial_state(layout, &params.globals, z);
    let (stops, _) = problem.comparison_arc_lengths(params);
    let mut all: Vec<f64> = stops.iter().chain(s).copied().collect();
    all.sort_by(f64::total_cmp);
    all.dedup();
    let states = crate::rod::shooting::sample(&problem.rod, loads, problem.method, &y0, &all)?;
    Ok(s.iter()
        .map(|si| {
            let k = all.partition_point(|a| a < si);
            states[k.min(states.len() - 1)]
        })
        .collect())
}

/// The best fit found so far over some start sets, and the last solver error.
#[derive(Default)]
struct Best<'c> {
    fit: Option<DiracFit>,
    err: Option<SolveError>,
    /// Run every start to its end: no start stops in the basin of the best so far
    /// ([`Incumbent`]), as for the reference multi-start of [`fit_from_starts`].
    independent: bool,
    /// A run ahead's cancellation ([`crate::ahead::Ahead`]): once set, the remaining starts
    /// are skipped and the running one stops at its next iteration (the result is discarded).
    cancel: Option<&'c AtomicBool>,
    /// Whether some start stopped at the iteration limit.
    capped: bool,
    /// Run two starts at a time where another thread is free ([`beside`]).
    speculate: bool,
}

/// A start's [`Merge`] hook: the basin of the best so far, or a cancelled run ahead.
struct Watch<'a> {
    incumbent: Option<Incumbent<'a>>,
    cancel: Option<&'a AtomicBool>,
}

impl Merge for Watch<'_> {
    fn merged(&self, params: &FitParams, rss_m2: f64) -> bool {
        stops(self.cancel) || self.incumbent.as_ref().is_some_and(|i| i.merged(params, rss_m2))
    }
}

/// Whether a run ahead (its cancellation flag) stops: cancelled, or another estimate started
/// ([`Alone::contended`]).
fn stops(cancel: Option<&AtomicBool>) -> bool {
    cancel.is_some_and(|c| c.load(Ordering::Acquire) || Alone::contended())
}

impl Best<'_> {
    /// Whether a run ahead stopped ([`stops`]).
    fn cancelled(&self) -> bool {
        stops(self.cancel)
    }

    /// Fit `n`-force models from each start set in turn, keeping the lowest RMS; stops once the
    /// best reaches `good_enough_m` (a start at the noise level is as good as the global optimum).
    /// With `speculate`, two starts at a time where another thread is free ([`beside`]; the
    /// same numbers).
    fn run(
        &mut self,
        problem: &FitProblem,
        n: usize,
        starts: &[Vec<ForceGuess>],
        previous: Option<&DiracFit>,
        good_enough_m: f64,
        opts: &LmOptions,
    ) -> Result<(), EstimateError> {
        let layout = problem.layout(ModelKind::Dirac { forces: n });
        let mut i = 0;
        while let Some(forces) = starts.get(i) {
            if self.reached(good_enough_m) || self.cancelled() {
                break;
            }
            match starts.get(i + 1).filter(|_| self.speculate && self.cancel.is_none()) {
                Some(next) => {
                    self.two_at_once(problem, &layout, [forces, next], previous, good_enough_m, opts)?;
                    i += 2;
                }
                None => {
                    let run = self.solve_start(problem, &layout, forces, previous, opts, None);
                    self.keep(problem, &layout, run)?;
                    i += 1;
                }
            }
        }
        Ok(())
    }

    /// The incumbent of the next start: the best fit so far, if converged (none for
    /// independent starts).
    fn incumbent<'a>(&'a self, problem: &'a FitProblem, layout: &'a ParamLayout) -> Option<Incumbent<'a>> {
        self.fit.as_ref().filter(|b| !self.independent && b.report.termination.converged()).map(|b| Incumbent {
            problem,
            layout,
            params: &b.params,
            rss_m2: b.report.evaluation.sum_squares(),
        })
    }

    /// Solve from one start set; `beside`: the merge hook of a start run beside the one before
    /// it ([`beside::Beside`]), else the incumbent's (and a run ahead's cancellation).
    fn solve_start(
        &self,
        problem: &FitProblem,
        layout: &ParamLayout,
        forces: &[ForceGuess],
        previous: Option<&DiracFit>,
        opts: &LmOptions,
        beside: Option<&beside::Beside<'_>>,
    ) -> (FitParams, Result<FitReport, SolveError>) {
        let mut params = start_params(problem, layout, forces);
        // Start from the previous fit's registration, offsets and base wrench (the first
        // shooting solve from it: the start only perturbs that fit's loads).
        if let Some(prev) = previous {
            let nb = layout.base_len();
            params.globals.rows_mut(0, nb).copy_from(&prev.params.globals.rows(0, nb));
            layout.carry_tension(&prev.layout, &prev.params.globals, &mut params.globals);
            params.alpha.copy_from(&prev.params.alpha);
        }
        let z_guess = previous.map(|p| p.report.evaluation.z);
        let report = match beside {
            Some(b) => solver::solve_merging(problem, layout, &mut params, z_guess, Some(b), opts),
            None => {
                // A start that runs into the basin of the best solution so far stops there.
                let watch = Watch { incumbent: self.incumbent(problem, layout), cancel: self.cancel };
                let merge = (watch.incumbent.is_some() || watch.cancel.is_some()).then_some(&watch as &dyn Merge);
                solver::solve_merging(problem, layout, &mut params, z_guess, merge, opts)
            }
        };
        (params, report)
    }

    /// Keep a start's fit if it is the best so far.
    fn keep(
        &mut self,
        problem: &FitProblem,
        layout: &ParamLayout,
        (params, report): (FitParams, Result<FitReport, SolveError>),
    ) -> Result<(), EstimateError> {
        match report {
            Ok(report) => {
                self.capped |= report.termination == Termination::MaxIterations;
                if self.fit.as_ref().is_none_or(|b| report.evaluation.rms_m() < b.rms_m()) {
                    let forces = forces_of(problem, layout, &params, &report.evaluation.z)?;
                    self.fit = Some(DiracFit { layout: *layout, params, report, forces });
                }
            }
            Err(e) => self.err = Some(e),
        }
        Ok(())
    }

    /// How a start's run would leave the best fit, for the start after it ([`beside::Resolution`]).
    fn resolution(
        &self,
        (params, report): &(FitParams, Result<FitReport, SolveError>),
        good_enough_m: f64,
    ) -> beside::Resolution {
        match report {
            Ok(r) if self.fit.as_ref().is_none_or(|b| r.evaluation.rms_m() < b.rms_m()) => {
                if r.evaluation.rms_m() <= good_enough_m {
                    beside::Resolution::Reached
                } else {
                    let converged = !self.independent && r.termination.converged();
                    beside::Resolution::New(
                        converged.then(|| beside::Basin { params: params.clone(), rss_m2: r.evaluation.sum_squares() }),
                    )
                }
            }
            _ => beside::Resolution::Same,
        }
    }

    /// Two starts: the second beside the first when another thread takes it, kept only where
    /// it is the run in turn ([`beside`]); else in turn after the first.
    fn two_at_once(
        &mut self,
        problem: &FitProblem,
        layout: &ParamLayout,
        [first, second]: [&Vec<ForceGuess>; 2],
        previous: Option<&DiracFit>,
        good_enough_m: f64,
        opts: &LmOptions,
    ) -> Result<(), EstimateError> {
        let (run, ran, verdict) = {
            let this = &*self;
            let beside = beside::Beside::new(problem, layout, this.incumbent(problem, layout));
            let (run, ran) = rayon::join_context(
                |_| {
                    let run = this.solve_start(problem, layout, first, previous, opts, None);
                    beside.resolve(this.resolution(&run, good_enough_m));
                    run
                },
                |ctx| {
                    (ctx.migrated() && !beside.unwanted())
                        .then(|| this.solve_start(problem, layout, second, previous, opts, Some(&beside)))
                },
            );
            let verdict = beside.verdict(ran.is_some());
            (run, ran, verdict)
        };
        self.keep(problem, layout, run)?;
        if self.reached(good_enough_m) {
            return Ok(());
        }
        match (verdict, ran) {
            (beside::Verdict::Keep, Some(run)) => self.keep(problem, layout, run),
            (beside::Verdict::Merged, _) => Ok(()),
            _ => {
                let run = self.solve_start(problem, layout, second, previous, opts, None);
                self.keep(problem, layout, run)
            }
        }
    }

    /// Whether the best fit is at most `rms_m`.
    fn reached(&self, rms_m: f64) -> bool {
        self.fit.as_ref().is_some_and(|b| b.rms_m() <= rms_m)
    }

    /// The best fit, or the last error (`n`: forces, for the message when nothing was tried).
    fn result(&self, n: usize) -> Result<DiracFit, EstimateError> {
        match (&self.fit, &self.err) {
            (Some(b), _) => Ok(b.clone()),
            (None, Some(e)) => Err(e.clone().into()),
            (None, None) => Err(EstimateError::NoStart { forces: n }),
        }
    }
}

/// Fit exactly `n`-force models from each start set; keep the best (see [`Best::run`]).
fn best_of(
    problem: &FitProblem,
    n: usize,
    starts: &[Vec<ForceGuess>],
    previous: Option<&DiracFit>,
    good_enough_m: f64,
    opts: &LmOptions,
) -> Result<DiracFit, EstimateError> {
    best_of_with(problem, n, starts, previous, (good_enough_m, false), opts)
}

/// [`best_of`], with two starts at a time where another thread is free (`speculate`:
/// [`beside`]; the same numbers).
fn best_of_with(
    problem: &FitProblem,
    n: usize,
    starts: &[Vec<ForceGuess>],
    previous: Option<&DiracFit>,
    (good_enough_m, speculate): (f64, bool),
    opts: &LmOptions,
) -> Result<DiracFit, EstimateError> {
    let mut best = Best { speculate, ..Best::default() };
    best.run(problem, n, starts, previous, good_enough_m, opts)?;
    best.result(n)
}

/// Fit `previous`'s forces and one more, from `previous`'s solution with the new force at
/// `new` (one start; the registration, offsets and base wrench of `previous`).
pub fn fit_one_more(
    problem: &FitProblem,
    previous: &DiracFit,
    new: ForceGuess,
    opts: &LmOptions,
) -> Result<DiracFit, EstimateError> {
    let mut start: Vec<ForceGuess> = previous.forces.iter().map(|f| guess_of(problem, f)).collect();
    start.push(new);
    best_of(problem, start.len(), &[start], Some(previous), 0.0, opts)
}

/// A force to start from: (σ \[m\], c_x \[N\], c_y \[N\]).
pub type ForceGuess = (f64, f64, f64);

/// Fit `n` forces from each of the given start sets (nominal registration) and keep the lowest
/// RMS: the plain multi-start, e.g. from random starts as a reference for the global optimum
/// (every start runs to its end).
pub fn fit_from_starts(
    problem: &FitProblem,
    n: usize,
    starts: &[Vec<ForceGuess>],
    opts: &LmOptions,
) -> Result<DiracFit, EstimateError> {
    let mut best = Best { independent: true, ..Best::default() };
    best.run(problem, n, starts, None, 0.0, opts)?;
    best.result(n)
}

/// Fit exactly `n` point forces, built up one force at a time with the starts of
/// `fit_count` (the remaining starts of the last count are skipped once one reaches
/// `good_enough_m`, e.g. the noise level).
pub fn fit_n(problem: &FitProblem, n: usize, good_enough_m: f64, opts: &LmOptions) -> Result<DiracFit, EstimateError> {
    if n == 0 {
        return Err(EstimateError::BadOption {
            name: "terms",
            value: "0".into(),
            reason: "need at least one force".into(),
        });
    }
    let np = problem.observed.len();
    let wanted = problem.layout(ModelKind::Dirac { forces: n });
    let max = layout::max_forces(np, problem.fixed_unknowns(), problem.unknowns_per_force());
    if n > max {
        return Err(EstimateError::TooLarge {
            name: "terms",
            value: n,
            max,
            reason: format!(
                "{n} point forces need {} unknowns but {np} observed points support at most {} ({max} forces)",
                wanted.globals_len(),
                layout::max_globals(np)
            ),
        });
    }
    let stage = |k: usize| if k == n { good_enough_m } else { 0.0 };
    let scan0 = LazyScan::new(problem, None);
    let mut fit = fit_unloaded(problem, opts)?;
    for k in 1..=n {
        let scan = (k > 1).then(|| LazyScan::new(problem, Some(fit.clone())));
        let origin = Origin {
            from: &fit,
            scan: scan.as_ref().unwrap_or(&scan0),
            scan0: &scan0,
            extra: None,
            pairs: None,
            speculate: false,
        };
        fit = fit_count(problem, k, origin, stage(k), opts, STARTS)?;
    }
    Ok(fit)
}

/// The registration-only fit (no forces): the null model of the first test.
fn fit_unloaded(problem: &FitProblem, opts: &LmOptions) -> Result<DiracFit, EstimateError> {
    best_of(problem, 0, &[Vec::new()], None, 0.0, opts)
}

/// Starts that split each force of `fit` in two, ±3% of L about it with half its components
/// each: where one fitted force stands for two close loads.
fn split_starts(problem: &FitProblem, fit: &DiracFit) -> Vec<Vec<ForceGuess>> {
    let l = problem.rod.length_m;
    let (lo, d) = (problem.keep_out_m, 0.03 * l);
    let base: Vec<ForceGuess> = fit.forces.iter().map(|f| guess_of(problem, f)).collect();
    (0..base.len())
        .map(|j| {
            let mut s = base.clone();
            let (a, cx, cy) = base[j];
            s[j] = ((a - d).clamp(lo, l), 0.5 * cx, 0.5 * cy);
            s.push(((a + d).clamp(lo, l), 0.5 * cx, 0.5 * cy));
            s
        })
        .collect()
}

/// Where [`fit_count`] starts from: the fit `from`, its linearised scan, the unloaded model's,
/// a fit with k − 1 forces to grow greedily, if one exists, and the fits from the unloaded
/// model's pairs run ahead, if they were.
#[derive(Clone, Copy)]
struct Origin<'a, 'p> {
    from: &'a DiracFit,
    scan: &'a LazyScan<'p>,
    scan0: &'a LazyScan<'p>,
    extra: Option<&'a DiracFit>,
    pairs: Option<&'a PairsAhead>,
    /// Run two starts at a time where another thread is free ([`beside`]).
    speculate: bool,
}

/// The best two-force fit and last error from the unloaded model's best pairs (`scan0`), the
/// first start set of a thorough two-force count ([`fit_count`]), and
/// whether a start stopped at the iteration limit.
type PairFits = Result<(Option<DiracFit>, Option<SolveError>, bool), EstimateError>;

/// [`PairFits`] of a problem.
fn pair_fits(
    problem: &FitProblem,
    scan0: &scan::Scan,
    good_enough_m: f64,
    opts: &LmOptions,
    cancel: Option<&AtomicBool>,
) -> PairFits {
    let mut best = Best { cancel, ..Best::default() };
    best.run(problem, 2, &scan0.pair_starts(problem.rod.length_m, STARTS), None, good_enough_m, opts)?;
    Ok((best.fit, best.err, best.capped))
}

/// [`PairFits`] run ahead on another core ([`Ahead`]) with these options, while the one-force
/// count is fitted and screened: the two-force count is often fitted next, from these starts
/// first. They serve a fit with a higher iteration limit too when no start stopped at theirs
/// (every start then ran as it would have with the higher limit).
struct PairsAhead {
    cell: Ahead<PairFits>,
    good_enough_m: f64,
    opts: LmOptions,
}

impl PairsAhead {
    fn new(good_enough_m: f64, opts: LmOptions) -> Self {
        Self { cell: Ahead::default(), good_enough_m, opts }
    }

    /// Run them (on a [`rayon::Scope`]'s thread).
    fn run(&self, problem: &FitProblem, scan0: &scan::Scan) {
        self.cell.run(|cancel| {
            let fits = pair_fits(problem, scan0, self.good_enough_m, &self.opts, Some(cancel));
            (!stops(Some(cancel))).then_some(fits)
        });
    }

    /// Not wanted.
    fn cancel(&self) {
        self.cell.cancel();
    }

    /// The fits, if they are the ones wanted (`opts`, `good_enough_m`); else None (cancelled,
    /// or run with a lower iteration limit that a start reached).
    fn take(&self, problem: &FitProblem, scan0: &scan::Scan, good_enough_m: f64, opts: &LmOptions) -> Option<PairFits> {
        let same = LmOptions { max_iterations: self.opts.max_iterations, ..*opts } == self.opts;
        let exact = good_enough_m.to_bits() == self.good_enough_m.to_bits();
        if !exact || !same || opts.max_iterations < self.opts.max_iterations {
            self.cancel();
            return None;
        }
        let fits = self.cell.take(|_| pair_fits(problem, scan0, good_enough_m, &self.opts, None))?;
        let capped = matches!(fits, Ok((_, _, true)));
        (opts.max_iterations == self.opts.max_iterations || !capped).then_some(fits)
    }
}

/// The best fit with `k` forces found from the fit `from` (j < k forces, its linearised scan
/// `scan`; `scan0` is the unloaded model's): for two forces the jointly fitted pairs of the
/// unloaded scan first (a double bend that neither load explains alone), then greedy growth
/// from `extra` (a fit with k − 1 forces, if one exists); for one more force the
/// previous optimum with a zero force, the scan's best new locations, and splits of each force;
/// for two more, the scan's best pairs added to `from`. Remaining starts are skipped once one reaches
/// `good_enough_m`. With `count` below [`STARTS`], only `count` locations (or pairs) of the scan
/// and the previous optimum are tried (no splits, no unloaded pairs, no growth from `extra`):
/// the probe of whether an adequate fit's best extension can be significant at all.
///
/// A failed search: one more force that ends worse than `from` (which it contains, with the new
/// force at zero) missed the basin, as the linearised starts do under a large deflection (a
/// 0.25 m wire with its tip turned 180°: one force at 47.7 mm RMS against 42 mm unloaded). It
/// is retried from `from` with the new force at zero, and at a quarter of its linearised
/// magnitude, at the scan's locations and at a quarter, half and three quarters of L, none
/// given up early ([`retry_starts`]).
fn fit_count(
    problem: &FitProblem,
    k: usize,
    origin: Origin<'_, '_>,
    good_enough_m: f64,
    opts: &LmOptions,
    count: usize,
) -> Result<DiracFit, EstimateError> {
    let fit = fit_count_from_starts(problem, k, origin, good_enough_m, opts, count);
    let from = origin.from;
    let failed = match &fit {
        Ok(f) => f.rms_m() > from.rms_m(),
        Err(_) => true,
    };
    if !failed || k != from.forces.len() + 1 {
        return fit;
    }
    let mut best = Best { fit: fit.ok(), speculate: origin.speculate, ..Best::default() };
    let starts = retry_starts(problem, from, origin.scan)?;
    best.run(problem, k, &starts, Some(from), good_enough_m, &LmOptions { abandon: None, ..*opts })?;
    best.result(k)
}

/// The starts of [`fit_count`]'s retry after a failed search for one more force than `from`.
fn retry_starts(
    problem: &FitProblem,
    from: &DiracFit,
    scan: &LazyScan<'_>,
) -> Result<Vec<Vec<ForceGuess>>, EstimateError> {
    let l = problem.rod.length_m;
    let kept: Vec<ForceGuess> = from.forces.iter().map(|f| guess_of(problem, f)).collect();
    let with = |new: ForceGuess| {
        let mut f = kept.clone();
        f.push(new);
        f
    };
    let mut starts = Vec::new();
    for start in scan.get()?.single_starts(l, false, STARTS) {
        if let Some(&(a, cx, cy)) = start.last() {
            starts.push(with((a, 0.0, 0.0)));
            starts.push(with((a, 0.25 * cx, 0.25 * cy)));
        }
    }
    starts.extend([0.25, 0.5, 0.75].map(|f| with(((f * l).max(problem.keep_out_m), 0.0, 0.0))));
    Ok(starts)
}

/// [`fit_count`] from its starts, without the retry.
fn fit_count_from_starts(
    problem: &FitProblem,
    k: usize,
    origin: Origin<'_, '_>,
    good_enough_m: f64,
    opts: &LmOptions,
    count: usize,
) -> Result<DiracFit, EstimateError> {
    let Origin { from, scan, scan0, extra, pairs, speculate } = origin;
    let l = problem.rod.length_m;
    let j = from.forces.len();
    let thorough = count >= STARTS;
    // Linearised magnitudes far beyond the loads so far (nearly collinear candidate columns)
    // make shapes that the shooting solves slowly and the fit cannot use: each start force is
    // scaled down to at most 3 × (Σ|F| of `from` + E I/L²), its location kept. Starts from the
    // unloaded model's scan (j = 0) keep their magnitudes: there is nothing to be collinear with.
    let cap = if j == 0 {
        f64::INFINITY
    } else {
        3.0 * (from.forces.iter().map(|f| f.force_n.norm()).sum::<f64>() + problem.rod.force_scale_n())
    };
    let capped = |mut starts: Vec<Vec<ForceGuess>>| {
        for f in starts.iter_mut().flatten() {
            let m = f.1.hypot(f.2);
            if m > cap {
                f.1 *= cap / m;
                f.2 *= cap / m;
            }
        }
        starts
    };
    let mut best = Best { speculate, ..Best::default() };
    if thorough && k == 2 {
        // From the fits run ahead if they were (the same computation: the first start set).
        let scan0 = scan0.get()?;
        match pairs.and_then(|p| p.take(problem, scan0, good_enough_m, opts)) {
            Some(fits) => (best.fit, best.err, best.capped) = fits?,
            None => best.run(problem, 2, &scan0.pair_starts(l, STARTS), None, good_enough_m, opts)?,
        }
    }
    if thorough
        && !best.reached(good_enough_m)
        && let Some(p) = extra
    {
        best.run(problem, k, &capped(starts_after(problem, Some(p))?), Some(p), good_enough_m, opts)?;
    }
    if best.reached(good_enough_m) {
        return best.result(k);
    }
    let scan = scan.get()?;
    let mut starts: Vec<Vec<ForceGuess>> = Vec::new();
    if k == j + 2 && j > 0 {
        // Pairs clear of the kept forces (2% of L, as for single candidates): a candidate on a
        // kept force makes its columns nearly collinear and the linearised magnitudes huge.
        let clear =
            |pair: &Vec<ForceGuess>| pair.iter().all(|p| scan.kept.iter().all(|q| (p.0 - q.0).abs() > 0.02 * l));
        starts.extend(scan.pair_starts(l, 4 * STARTS).into_iter().filter(clear).take(count).map(|pair| {
            let mut f = scan.kept.clone();
            f.extend(pair);
            f
        }));
    } else if k == j + 1 {
        let mut singles = scan.single_starts(l, j > 0, count);
        if j > 0 {
            // The previous optimum (with a zero force) first: it is often already the answer.
            singles.rotate_right(1);
        }
        starts.extend(singles);
        if thorough {
            starts.extend(split_starts(problem, from));
        }
    }
    let starts = capped(starts);
    if k == 1 && j == 0 && !starts.is_empty() {
        // The best-ranked single location first: if even it is given up (far above the noise,
        // as on a double bend), more single starts only cost time; the next count (pairs) and
        // the removal refit after it search the one-force fit again.
        best.run(problem, 1, &starts[..1], None, good_enough_m, opts)?;
        if best.fit.as_ref().is_some_and(|f| f.report.termination == Termination::Abandoned) {
            return best.result(1);
        }
        best.run(problem, 1, &starts[1..], None, good_enough_m, opts)?;
        return best.result(1);
    }
    best.run(problem, k, &starts, (j > 0).then_some(from), good_enough_m, opts)?;
    best.result(k)
}

/// The default tolerance of the sequential procedure: 1.3 × the expected RMS residual of a
/// correct model. The margin covers the scatter of the noise estimate (about 9%, from ~N_p/3
/// effectively independent fourth differences) and of the χ² of 2 N_p residual components
/// (about 5%) at roughly two standard deviations. Loads that change the RMS by less than
/// this are not resolved.
pub fn default_tolerance_m(observed: &ObservedPoints) -> f64 {
    1.3 * observed.noise().rms_m()
}

/// The non-uniqueness probe of a fit: refits from perturbed starts and the spread of the
/// solutions that fit the data as well as the tolerance allows.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    /// Starts tried (besides the fit itself).
    pub starts: usize,
    /// Solutions (the fit included) with RMS ≤ the tolerance and converged.
    pub within_tolerance: usize,
    /// Per force (by arc length): max − min location over those solutions \[m\].
    pub location_spread_m: Vec<f64>,
    /// Per force: max − min magnitude \[N\].
    pub magnitude_spread_n: Vec<f64>,
    /// max − min of the resultant |Σ F| \[N\].
    pub resultant_spread_n: f64,
}

/// Probe `fit` (N forces): each force's start moved by ±10% of L with the others kept, and all
/// moved together by ±5% of L (2N + 2 starts, from the fit's registration), refitted with N
/// forces. Locations are compared force by force in arc-length order.
pub fn probe(problem: &FitProblem, fit: &DiracFit, tolerance_m: f64, opts: &LmOptions) -> Probe {
    let l = problem.rod.length_m;
    let (lo, n) = (problem.keep_out_m, fit.forces.len());
    let base: Vec<ForceGuess> = fit.forces.iter().map(|f| guess_of(problem, f)).collect();
    let mut starts: Vec<Vec<ForceGuess>> = Vec::new();
    let shift = |v: &mut ForceGuess, d: f64| v.0 = (v.0 + d).clamp(lo, l);
    for k in 0..n {
        for d in [-0.1 * l, 0.1 * l] {
            let mut s = base.clone();
            shift(&mut s[k], d);
            starts.push(s);
        }
    }
    for d in [-0.05 * l, 0.05 * l] {
        let mut s = base.clone();
        s.iter_mut().for_each(|v| shift(v, d));
        starts.push(s);
    }
    let scale = |f: &DiracFit| f.forces.iter().map(|x| x.force_n.norm()).sum::<f64>() + problem.rod.force_scale_n();
    let mut good: Vec<Vec<EstimatedForce>> = Vec::new();
    if fit.rms_m() <= tolerance_m {
        good.push(fit.forces.clone());
    }
    for s in &starts {
        let mut params = start_params(problem, &fit.layout, s);
        let nb = fit.layout.base_len();
        params.globals.rows_mut(0, nb).copy_from(&fit.params.globals.rows(0, nb));
        fit.layout.carry_tension(&fit.layout, &fit.params.globals, &mut params.globals);
        params.alpha.copy_from(&fit.params.alpha);
        let Ok(report) = solver::solve(problem, &fit.layout, crate::problem::FourierWeights::none(), &mut params, opts)
        else {
            continue;
        };
        if report.evaluation.rms_m() > tolerance_m {
            continue;
        }
        let Ok(forces) = forces_of(problem, &fit.layout, &params, &report.evaluation.z) else { continue };
        let candidate = DiracFit { layout: fit.layout, params, report, forces };
        if candidate.report.converged(scale(&candidate)) {
            good.push(candidate.forces);
        }
    }
    let spread = |f: &dyn Fn(&[EstimatedForce]) -> f64| {
        let v: Vec<f64> = good.iter().map(|g| f(g)).collect();
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max) - v.iter().copied().fold(f64::INFINITY, f64::min)
    };
    let (location_spread_m, magnitude_spread_n) = if good.is_empty() {
        (Vec::new(), Vec::new())
    } else {
        ((0..n).map(|k| spread(&|g| g[k].s_m)).collect(), (0..n).map(|k| spread(&|g| g[k].force_n.norm())).collect())
    };
    let resultant_spread_n =
        if good.is_empty() { f64::NAN } else { spread(&|g| g.iter().map(|x| x.force_n).sum::<Vector3<f64>>().norm()) };
    Probe {
        starts: starts.len(),
        within_tolerance: good.len(),
        location_spread_m,
        magnitude_spread_n,
        resultant_spread_n,
    }
}
