//! Tracking a moving rod frame by frame: each [`Tracker::update`] starts from the last
//! frame's solution and keeps it unless the new points say the model has changed.
//!
//! A frame is fitted **warm**: the last solution's parameters (base pose, arc-length offsets,
//! the loads' locations and components, or the Fourier coefficients) and its base wrench are
//! the start of one Levenberg–Marquardt solve of the same model, at most
//! [`TrackOptions::max_iterations`] iterations. The warm fit is kept when all of these hold:
//!
//! 1. it converged within the budget, with the tip conditions met (as a cold fit must);
//! 2. it is **adequate**: the residuals pass the χ² and runs tests of the cold estimate
//!    ([`crate::selection::adequacy`]); where the last cold fit itself was inadequate (a
//!    smooth sensor error no model here explains), the warm fit must not be worse by more
//!    than the F test at the count rule's α allows: `(RMS/σ)² ≤ (RMS/σ)²_cold · F(1 − α; ν, ν)`;
//! 3. point forces: every force is still **significant**, |F| ≥ z_{α/2} σ_|F| (two-sided Wald
//!    test at the count rule's α); a load that fades fails it;
//! 4. point forces: **no load is missing**: one more force does not pass the count rule.
//!    As in the sequential procedure, a score test screens first: the linearised scan for one
//!    more force ([`crate::dirac::OneMoreForce`]) must lower the residual by at least the
//!    F test's critical value at α; only then is the force fitted, from the warm fit at the
//!    scan's best location, and the step tested exactly as the procedure tests it (the noise
//!    model of the residuals, the Wald condition). The scan is made at each cold fit and again
//!    every [`PROBE_REFRESH_FRAMES`] frames; in between the new residuals are screened through
//!    its kept columns, at no Jacobian's cost. (For the paper's tolerance rule: the RMS stays
//!    within the tolerance.)
//! 5. Fourier: the number of significant lobes is unchanged ([`crate::loads`]).
//!
//! Otherwise the frame falls back to a **cold** estimate ([`crate::pipeline::estimate`], as
//! [`crate::Estimator::estimate`]), which re-derives the count and the model, and becomes the
//! new reference. A fixed count or order is never re-derived (tests 3–5 are skipped).
//!
//! Optionally ([`TrackOptions::smoothing`]) a Kalman filter smooths the point forces over
//! time under a random-walk prior ([`smoothing`]); each frame then also carries the smoothed
//! loads beside its own.

use nalgebra::{DVector, Vector3};

use super::auto::{self, FourierCandidate, FourierVariant};
use super::dirac::{self, CountRule, DiracFit, OneMoreForce, Sequential};
use super::error::EstimateError;
use super::estimator::{Estimate, Estimator, REPORTED_PEAKS};
use super::fourier::{self, FourierFit};
use super::layout::ModelKind;
use super::loads;
use super::observed::ObservedPoints;
use super::pipeline::{self, DiracCount, DiracEstimate, FittedModel, FourierOrder, Model, Outcome};
use super::problem::{Evaluation, FitParams, FitProblem, FourierPenalty, FourierWeights};
use super::selection::{self, Adequacy};
use super::solver::{self, LmOptions};

pub mod smoothing;

use smoothing::Filter;
pub use smoothing::{Motion, Smoothing};

/// Default iteration budget of a warm fit.
pub const DEFAULT_WARM_ITERATIONS: usize = 20;
/// A warm fit stops once a step lowers the cost by less than this many χ² units
/// ([`selection::chi2_cost_tolerance`]): its parameters are then within a few hundredths of
/// their 1-σ of the optimum (Δχ² = δᵀ C⁻¹ δ), far inside the frame's own noise.
pub const WARM_CHI2_TOLERANCE: f64 = 0.001;
/// Frames test 4's scan is kept before it is made again from the current fit.
pub const PROBE_REFRESH_FRAMES: usize = 16;

/// How a [`Tracker`] fits its frames.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackOptions {
    /// Levenberg–Marquardt iterations of a warm fit; one that needs more falls back to cold.
    pub max_iterations: usize,
    /// Estimate every frame from scratch (the reference warm starts are measured against).
    pub cold: bool,
    /// Smooth the point forces over time with this process noise ([`smoothing`]); None
    /// (the default): no smoothing.
    pub smoothing: Option<Smoothing>,
}

impl Default for TrackOptions {
    fn default() -> Self {
        Self { max_iterations: DEFAULT_WARM_ITERATIONS, cold: false, smoothing: None }
    }
}

/// Why a frame was estimated cold.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ColdReason {
    /// The first frame.
    First,
    /// Every frame is cold ([`TrackOptions::cold`]).
    Requested,
    /// The warm fit did not converge within its budget.
    NotConverged,
    /// The warm fit does not explain the points (test 2 of the module doc).
    Inadequate,
    /// A point force fell below significance (test 3).
    Faded,
    /// The residuals show one more load (test 4).
    AnotherLoad,
    /// The number of significant Fourier lobes changed (test 5).
    LobesChanged,
    /// The warm solve failed (the shooting did not reach the new points).
    WarmFailed,
}

impl ColdReason {
    /// The name in files (`track.csv`'s `start` column).
    pub fn name(self) -> &'static str {
        match self {
            Self::First => "first",
            Self::Requested => "requested",
            Self::NotConverged => "not_converged",
            Self::Inadequate => "inadequate",
            Self::Faded => "faded",
            Self::AnotherLoad => "another_load",
            Self::LobesChanged => "lobes_changed",
            Self::WarmFailed => "warm_failed",
        }
    }
}

/// One tracked frame.
#[derive(Debug, Clone)]
pub struct TrackedFrame {
    /// Frames estimated so far, this one included.
    pub frame: usize,
    /// The estimate, with everything [`Estimator::estimate`] gives (a warm frame has no
    /// `selection`: the model is the last cold frame's).
    pub estimate: Estimate,
    /// None: warm; else why it was estimated cold.
    pub cold: Option<ColdReason>,
    /// Levenberg–Marquardt iterations of the frame's fit (cold: of the chosen model's final
    /// fit), plus those of a rejected warm attempt.
    pub iterations: usize,
    /// The loads smoothed over time, ordered by arc length ([`smoothing`]): None without
    /// [`TrackOptions::smoothing`], and for a frame without point forces or their covariance
    /// (a Fourier model).
    pub smoothed: Option<Vec<super::loads::Load>>,
}

/// The last solution a frame starts from.
#[derive(Debug, Clone)]
enum HeldFit {
    Dirac(Box<DiracFit>),
    Fourier { fit: Box<FourierFit>, variant: FourierVariant, penalty: FourierPenalty },
}

/// What the last cold fit said, for the tests of the warm ones.
#[derive(Debug, Clone)]
struct Reference {
    adequacy: Adequacy,
    /// The one-more-force probe of test 4; None: off (uninformative, or not a count rule).
    probe: Option<Probe>,
}

/// Test 4's linearised scan, and the frames since it was made.
#[derive(Debug, Clone)]
struct Probe {
    scan: OneMoreForce,
    age: usize,
}

#[derive(Debug, Clone)]
struct Held {
    fit: HeldFit,
    loads: usize,
    reference: Reference,
    /// The nominal arc lengths of the points the fit was made to.
    nominal_s_m: Vec<f64>,
}

/// A tracker of one rod's loads over a sequence of frames (module doc).
#[derive(Debug, Clone)]
pub struct Tracker {
    estimator: Estimator,
    model: Model,
    options: TrackOptions,
    held: Option<Held>,
    /// The smoothing filter's state (with [`TrackOptions::smoothing`]).
    filter: Option<Filter>,
    frames: usize,
}

impl Tracker {
    /// A tracker of `model` on the rod and settings of `estimator`.
    pub fn new(estimator: Estimator, model: Model, options: TrackOptions) -> Result<Self, EstimateError> {
        model.check()?;
        if options.max_iterations == 0 {
            return Err(super::estimator::bad("max_iterations", "0".into(), "a warm fit needs at least one iteration"));
        }
        if let Some(d) = estimator.known_direction() {
            let v = format!("{}, {}, {}", d.x, d.y, d.z);
            return Err(super::estimator::bad("direction", v, "the tracker fits forces in the local frame only"));
        }
        if estimator.has_force_bound() {
            return Err(super::estimator::bad("max_force_n", "set".into(), "the tracker's forces are not bounded"));
        }
        Ok(Self { estimator, model, options, held: None, filter: None, frames: 0 })
    }

    /// Forget the last solution: the next frame is estimated cold (and the smoothing starts
    /// again from it).
    pub fn reset(&mut self) {
        self.held = None;
        self.filter = None;
    }

    /// Estimate the loads of the next frame's points (global frame, from the clamp to the tip
    /// \[m\]). A frame refused for its points (too few, not finite) leaves the tracker as it
    /// was.
    pub fn update(&mut self, points_m: &[Vector3<f64>]) -> Result<TrackedFrame, EstimateError> {
        let observed = ObservedPoints::new(points_m.to_vec(), self.estimator.rod().length_m, "points")?;
        self.update_observed(observed)
    }

    /// [`Tracker::update`] of points already read and checked, e.g. with their measured arc
    /// lengths from the clamp ([`ObservedPoints::with_arc_lengths`]: a frame that covers only
    /// part of the rod).
    pub fn update_observed(&mut self, observed: ObservedPoints) -> Result<TrackedFrame, EstimateError> {
        let problem = self.estimator.checked_observed(observed, &self.model)?;
        let nominal_s_m = problem.observed.nominal_s_m(problem.rod.length_m);
        let mut held = self.held.take();
        let (reason, warm_iterations) = match (&mut held, self.options.cold) {
            (_, true) => (ColdReason::Requested, 0),
            (None, false) => (ColdReason::First, 0),
            (Some(h), false) => match self.warm(&problem, h, &nominal_s_m) {
                Ok((outcome, fit, iterations)) => {
                    let smoothed = self.smooth(&problem, &outcome.estimate);
                    let estimate = Estimate::of(&problem, outcome);
                    h.fit = fit;
                    h.loads = estimate.loads.len();
                    h.nominal_s_m = nominal_s_m;
                    self.held = held;
                    self.frames += 1;
                    return Ok(TrackedFrame { frame: self.frames, estimate, cold: None, iterations, smoothed });
                }
                Err(why) => why,
            },
        };
        let outcome = match pipeline::estimate(&problem, &self.model, self.estimator.lm_options(), REPORTED_PEAKS) {
            Ok(o) => o,
            Err(e) => {
                self.held = held;
                return Err(e);
            }
        };
        let (fit, iterations) = held_fit(&outcome.estimate);
        let probe = match (&fit, self.dirac_count()) {
            (HeldFit::Dirac(f), Some(c)) if !self.options.cold => fresh_probe(&problem, f, c),
            _ => None,
        };
        let reference = Reference { adequacy: *outcome.estimate.adequacy(), probe };
        let smoothed = self.smooth(&problem, &outcome.estimate);
        let estimate = Estimate::of(&problem, outcome);
        self.held = Some(Held { fit, loads: estimate.loads.len(), reference, nominal_s_m });
        self.frames += 1;
        let iterations = iterations + warm_iterations;
        Ok(TrackedFrame { frame: self.frames, estimate, cold: Some(reason), iterations, smoothed })
    }

    /// The smoothed loads of a frame fitted as `estimate` (None without smoothing, or for a
    /// frame that gives the filter no measurement, which restarts it at the next).
    fn smooth(&mut self, problem: &FitProblem, estimate: &FittedModel) -> Option<Vec<super::loads::Load>> {
        let smoothing = self.options.smoothing?;
        let prev = self.filter.take();
        let FittedModel::Dirac(d) = estimate else { return None };
        let cov = &d.uncertainty.as_ref()?.conditioning.covariance;
        let (filter, loads) = Filter::update(prev, problem, &d.seq.fit, cov, (smoothing, self.alpha()))?;
        self.filter = Some(filter);
        Some(loads)
    }

    /// The count rule of the point forces (None for a fixed count or a Fourier model).
    fn dirac_count(&self) -> Option<(CountRule, usize)> {
        match self.model {
            Model::Dirac(DiracCount::Select { rule, max_forces })
            | Model::Auto { dirac: DiracCount::Select { rule, max_forces }, .. } => Some((rule, max_forces)),
            _ => None,
        }
    }

    /// The warm fit of `problem` from `held`, if it passes the module doc's tests; else why
    /// not, and the iterations it took.
    fn warm(
        &self,
        problem: &FitProblem,
        held: &mut Held,
        nominal_s_m: &[f64],
    ) -> Result<(Outcome, HeldFit, usize), (ColdReason, usize)> {
        let tail = selection::chi2_cost_tolerance(WARM_CHI2_TOLERANCE, problem.observed.len());
        let opts = LmOptions {
            max_iterations: self.options.max_iterations,
            tail_tolerance: Some((1, tail)),
            ..*self.estimator.lm_options()
        };
        let alpha = self.alpha();
        let same_s = held.nominal_s_m == nominal_s_m;
        match &held.fit {
            HeldFit::Dirac(prev) => {
                let reuse = same_s.then(|| reused_evaluation(problem, &prev.report.evaluation)).flatten();
                let d = warm_dirac(problem, prev, reuse, self.requested_count(), &opts)
                    .map_err(|_| (ColdReason::WarmFailed, 0))?;
                let iterations = d.seq.fit.report.iterations;
                let fail = |r| Err((r, iterations));
                if !d.converged {
                    return fail(ColdReason::NotConverged);
                }
                if !adequate(&d.adequacy, &held.reference.adequacy, alpha) {
                    return fail(ColdReason::Inadequate);
                }
                if let Some(count) = self.dirac_count() {
                    let z = selection::z_two_sided(alpha);
                    let faded = loads::dirac_loads(&d.seq.fit, d.uncertainty.as_ref())
                        .iter()
                        .any(|l| l.magnitude_sd_n.is_none_or(|sd| l.magnitude_n < z * sd));
                    if faded {
                        return fail(ColdReason::Faded);
                    }
                    if missing_load(problem, &d.seq.fit, count, &mut held.reference.probe, &opts) {
                        return fail(ColdReason::AnotherLoad);
                    }
                }
                let fit = HeldFit::Dirac(Box::new(d.seq.fit.clone()));
                Ok((Outcome { estimate: FittedModel::Dirac(Box::new(d)), selection: None }, fit, iterations))
            }
            HeldFit::Fourier { fit: prev, variant, penalty } => {
                let reuse = same_s.then(|| reused_evaluation(problem, &prev.report.evaluation)).flatten();
                let c = warm_fourier(problem, prev, reuse, (*variant, *penalty), &opts)
                    .map_err(|_| (ColdReason::WarmFailed, 0))?;
                let iterations = c.fit.report.iterations;
                let fail = |r| Err((r, iterations));
                if !c.candidate.converged {
                    return fail(ColdReason::NotConverged);
                }
                if !adequate(&c.adequacy, &held.reference.adequacy, alpha) {
                    return fail(ColdReason::Inadequate);
                }
                let fixed = matches!(self.model, Model::Fourier(FourierOrder::Fixed(_), _));
                if !fixed && loads::significant_lobes(&c.fit, c.uncertainty.as_ref()).len() != held.loads {
                    return fail(ColdReason::LobesChanged);
                }
                let fit = HeldFit::Fourier { fit: Box::new(c.fit.clone()), variant: *variant, penalty: *penalty };
                Ok((Outcome { estimate: FittedModel::Fourier(Box::new(c)), selection: None }, fit, iterations))
            }
        }
    }

    /// The count as asked for (a warm fit keeps the held count; this only names the rule).
    fn requested_count(&self) -> DiracCount {
        match self.model {
            Model::Dirac(c) | Model::Auto { dirac: c, .. } => c,
            Model::Fourier(..) => DiracCount::DEFAULT,
        }
    }

    /// The false-alarm rate of the tests: the count rule's α (the default for other rules).
    fn alpha(&self) -> f64 {
        match self.dirac_count() {
            Some((CountRule::FTest { alpha }, _)) => alpha,
            _ => selection::DEFAULT_ALPHA,
        }
    }
}

/// The solution a cold outcome leaves to start from, and its fit's iterations.
fn held_fit(estimate: &FittedModel) -> (HeldFit, usize) {
    match estimate {
        FittedModel::Dirac(d) => (HeldFit::Dirac(Box::new(d.seq.fit.clone())), d.seq.fit.report.iterations),
        FittedModel::Fourier(c) => {
            let variant = c.candidate.variant.unwrap_or(FourierVariant::Sparse);
            let fit = HeldFit::Fourier { fit: Box::new(c.fit.clone()), variant, penalty: c.penalty };
            (fit, c.fit.report.iterations)
        }
    }
}

/// Test 2 of the module doc.
fn adequate(a: &Adequacy, reference: &Adequacy, alpha: f64) -> bool {
    if a.consistent {
        return true;
    }
    if reference.consistent {
        return false;
    }
    let f = selection::f_critical(alpha, a.dof.max(1.0), reference.dof.max(1.0));
    a.rms_over_noise.powi(2) <= reference.rms_over_noise.powi(2) * f
}

/// Test 4 of the module doc: whether one more force passes the count rule. The kept scan
/// `probe` (made again from `fit` when older than [`PROBE_REFRESH_FRAMES`] or of other points)
/// screens the residuals as the sequential procedure's score test does; only when it finds one
/// more force significant is that force fitted (from `fit`, at the scan's best location) and
/// the step tested as the procedure tests it ([`dirac::step_significant`]).
fn missing_load(
    problem: &FitProblem,
    fit: &DiracFit,
    (rule, max_forces): (CountRule, usize),
    probe: &mut Option<Probe>,
    opts: &LmOptions,
) -> bool {
    if fit.forces.len() >= max_forces {
        return false;
    }
    let alpha = match rule {
        CountRule::Tolerance { rms_m } => return fit.rms_m() > rms_m,
        CountRule::FTest { alpha } => alpha,
    };
    let Some(p) = probe else { return false };
    p.age += 1;
    let kept = p.scan.gain_for_m2(fit).filter(|_| p.age < PROBE_REFRESH_FRAMES);
    let screened = match kept {
        Some(g) => Some(g),
        None => match OneMoreForce::new(problem, fit) {
            Ok(scan) => {
                *p = Probe { scan, age: 0 };
                p.scan.gain_for_m2(fit)
            }
            Err(_) => return false,
        },
    };
    let Some((gain, start)) = screened else { return false };
    if !significant_gain(problem, fit, gain, alpha) {
        return false;
    }
    dirac::fit_one_more(problem, fit, start, opts)
        .is_ok_and(|bigger| dirac::step_significant(problem, alpha, fit, &bigger))
}

/// A new scan of a cold fit for test 4 (None: not the F-test's rule, or the count is at its
/// most).
fn fresh_probe(problem: &FitProblem, fit: &DiracFit, (rule, max_forces): (CountRule, usize)) -> Option<Probe> {
    if !matches!(rule, CountRule::FTest { .. }) || fit.forces.len() >= max_forces {
        return None;
    }
    OneMoreForce::new(problem, fit).ok().map(|scan| Probe { scan, age: 0 })
}

/// Whether lowering `fit`'s Σ|r_i|² by `gain_m2` with one more force passes the F test at `alpha`.
fn significant_gain(problem: &FitProblem, fit: &DiracFit, gain_m2: f64, alpha: f64) -> bool {
    let noise = problem.observed.noise().floored(problem.rod.length_m);
    let rss = fit.report.evaluation.sum_squares();
    let (_, p) = selection::added_force_test(&noise, rss, rss - gain_m2, selection::PARAMS_PER_FORCE);
    p < alpha
}

/// `prev`'s parameters as the start on `problem`: the arc-length offsets reset when the
/// number of points changed.
fn start_from(problem: &FitProblem, prev: &FitParams) -> FitParams {
    let mut params = prev.clone();
    if params.alpha.len() != problem.observed.len() {
        params.alpha = DVector::zeros(problem.observed.len());
    }
    params
}

/// The last evaluation of the previous frame's fit with the residuals of `problem`'s points:
/// where the comparison arc lengths are the same (the same number of points, spaced alike,
/// and the same offsets), the shape and the Jacobian at the start of a warm solve are those
/// the previous frame ended with, so the solve starts without an integration.
fn reused_evaluation(problem: &FitProblem, prev: &Evaluation) -> Option<Evaluation> {
    // Weighted points (σ per point) have weighted residual rows: not reused.
    if prev.jacobian.is_none()
        || prev.model_points.len() != problem.observed.len()
        || problem.observed.sigma_m().is_some()
    {
        return None;
    }
    let mut ev = prev.clone();
    ev.residuals = ev.model_points.iter().zip(&problem.observed.points_m).map(|(p, d)| p - d).collect();
    Some(ev)
}

/// The point forces of `prev` refitted to `problem` from its solution (`reuse`: its
/// evaluation, [`reused_evaluation`]).
fn warm_dirac(
    problem: &FitProblem,
    prev: &DiracFit,
    reuse: Option<Evaluation>,
    count: DiracCount,
    opts: &LmOptions,
) -> Result<DiracEstimate, EstimateError> {
    let layout = problem.layout(ModelKind::Dirac { forces: prev.forces.len() });
    let mut params = start_from(problem, &prev.params);
    let report = match reuse {
        Some(ev) => solver::solve_from(problem, &layout, FourierWeights::none(), &mut params, ev, opts)?,
        None => solver::solve_near(problem, &layout, &mut params, Some(prev.report.evaluation.z), opts)?,
    };
    let forces = dirac::forces_of(problem, &layout, &params, &report.evaluation.z)?;
    let fit = DiracFit { layout, params, report, forces };
    let rule = match count {
        DiracCount::Select { rule, .. } => rule,
        DiracCount::Fixed(_) => CountRule::FTest { alpha: selection::DEFAULT_ALPHA },
    };
    let seq = Sequential {
        rms_by_terms_m: vec![fit.rms_m()],
        fit,
        stages: Vec::new(),
        rule,
        tolerance_m: None,
        reached: true,
        noise_correlation: None,
    };
    // A tracked frame reports no conditioning numbers (`Estimate` has none).
    Ok(pipeline::scored_dirac(problem, seq, count, crate::conditioning::Numbers::Skip))
}

/// The Fourier series of `prev` (a `variant` candidate of `penalty`) refitted to `problem` from
/// its solution, with its pruned lobes' weights.
fn warm_fourier(
    problem: &FitProblem,
    prev: &FourierFit,
    reuse: Option<Evaluation>,
    (variant, penalty): (FourierVariant, FourierPenalty),
    opts: &LmOptions,
) -> Result<FourierCandidate, EstimateError> {
    let order = prev.layout.order();
    let (penalty, mut weights) = auto::candidate_weights(problem, variant, penalty);
    weights.sparsity_sample_weights.clone_from(&prev.weights.sparsity_sample_weights);
    let layout = problem.layout(ModelKind::Fourier { order });
    let params = start_from(problem, &prev.params);
    let opts = auto::fourier_candidate_options(problem, opts);
    let fit = match reuse {
        Some(ev) => fourier::fit_from_evaluation(problem, &weights, layout, params, ev, &opts)?,
        None => fourier::fit_from(problem, &weights, layout, params, None, &opts)?,
    };
    Ok(auto::scored_fourier(problem, fit, (variant, order), penalty, REPORTED_PEAKS))
}
