//! One trial: fit one load model to one observation of a solved scenario and score it against
//! the truth. `rodload run` and `rodload sweep` are both built from trials.

use std::time::Instant;

use nalgebra::Vector3;

use crate::estimate::dirac::discs::DiscPrior;
use crate::estimate::{
    Adequacy, Candidate, Conditioning, CountRule, DEFAULT_ALPHA, DiracCount, FitProblem, FittedModel, FourierFit,
    FourierOrder, FourierPenalty, LmOptions, LoadUncertainty, Model, ObservedPoints, Outcome, Selection, Sequential,
    Steps, Termination, steps,
};
use crate::metrics::{self, PointForce, Score};
use crate::observe::Observation;
use crate::scenario::Scenario;
use crate::truth::GroundTruth;

/// Fraction of the rod length kept clear of point forces near the clamp (the Fourier clamp
/// prior acts there too).
pub const KEEP_OUT_FRACTION: f64 = 0.05;
/// RK4 steps of the fit problem as [`fit_problem`] builds it; a trial's own fit chooses its
/// count ([`Steps::Auto`], as `rodload estimate` does).
pub const FIT_STEPS: usize = 100;

/// The load model of a trial.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TrialModel {
    /// Sliding Dirac deltas by the sequential procedure (§II-D).
    Dirac {
        /// How the number of forces is chosen: the paper's RMS tolerance, or the F-test of each
        /// added force at a false-alarm rate α (`rodload estimate --tol-m` / `--alpha`; the
        /// default is the F-test at [`crate::estimate::DEFAULT_ALPHA`]).
        rule: CountRule,
        /// Most forces tried.
        max_forces: usize,
    },
    /// Fourier series of order `order` with its penalties (and the clamp prior).
    Fourier {
        /// Order N.
        order: usize,
        /// Roughness τ and sparsity ρ.
        penalty: FourierPenalty,
    },
    /// Fourier series with the order and penalty chosen by BIC
    /// ([`crate::estimate::Outcome`]; `order`: the sparse candidate's).
    FourierAuto {
        /// Order N of the sparse candidate.
        order: usize,
        /// Its roughness τ and sparsity ρ.
        penalty: FourierPenalty,
    },
    /// The model chosen by BIC: the sequential point forces (F-test) or the Fourier family.
    Auto {
        /// The false-alarm rate α of the point forces' F-test (checked by [`check_alpha`]).
        alpha: f64,
        /// Most forces tried.
        max_forces: usize,
        /// Order N of the sparse Fourier candidate.
        order: usize,
        /// Its roughness τ and sparsity ρ.
        penalty: FourierPenalty,
    },
}

/// The sequential procedure's default: the F-test at [`DEFAULT_ALPHA`] (1 %), as
/// `rodload estimate --model dirac` without `--tol-m` or `--alpha`.
pub const DEFAULT_COUNT_RULE: CountRule = CountRule::FTest { alpha: DEFAULT_ALPHA };

/// Check a false-alarm rate α of the F-test (`estimate --alpha`, the sweep's `alpha`): finite,
/// in (0, 0.5]. `name` is how the user gave it, for the message.
pub fn check_alpha(name: &str, alpha: f64) -> anyhow::Result<f64> {
    CountRule::FTest { alpha }.check().map_err(|e| crate::error::named(e, name))?;
    Ok(alpha)
}

impl TrialModel {
    /// The estimate pipeline's request.
    pub fn request(&self) -> Model {
        match *self {
            Self::Dirac { rule, max_forces } => Model::Dirac(DiracCount::Select { rule, max_forces }),
            Self::Fourier { order, penalty } => Model::Fourier(FourierOrder::Fixed(order), penalty),
            Self::FourierAuto { order, penalty } => Model::Fourier(FourierOrder::Auto(order), penalty),
            Self::Auto { alpha, max_forces, order, penalty } => Model::Auto {
                dirac: DiracCount::Select { rule: CountRule::FTest { alpha }, max_forces },
                fourier: FourierOrder::Auto(order),
                penalty,
            },
        }
    }
}

/// The fit behind a trial.
#[derive(Debug, Clone)]
pub enum Fitted {
    /// The sequential sliding-Dirac result.
    Dirac(Box<Sequential>),
    /// The Fourier fit.
    Fourier(Box<FourierFit>),
}

/// A scored estimate.
#[derive(Debug, Clone)]
pub struct Trial {
    /// The problem that was fitted (what the estimator saw).
    pub problem: FitProblem,
    /// The fit.
    pub fitted: Fitted,
    /// True point loads (contacts and point loads), by arc length.
    pub truth: Vec<PointForce>,
    /// Each true load's part normal to the true rod at its place \[N\] ([`normal_parts`]).
    pub truth_normal_n: Vec<Option<f64>>,
    /// Estimated forces by arc length: the point forces, or the highest Fourier peaks (as many
    /// as true loads) with their lobe integrals.
    pub estimate: Vec<PointForce>,
    /// Σ F (Dirac) or ∫ f ds (Fourier) \[N\].
    pub resultant_n: Vector3<f64>,
    /// The resultant of the true unknown loads (point loads, contacts, distributed loads) \[N\].
    pub true_resultant_n: Vector3<f64>,
    /// RMS shape error of the fit \[m\].
    pub rms_m: f64,
    /// The sequential tolerance used \[m\] (Dirac).
    pub tolerance_m: Option<f64>,
    /// Converged, constraints hold, and (Dirac) the tolerance was reached.
    pub converged: bool,
    /// Why the last solve stopped.
    pub termination: Termination,
    /// Solver iterations of the accepted fit.
    pub iterations: usize,
    /// Wall time of the estimate \[s\].
    pub elapsed_s: f64,
    /// Errors against the truth.
    pub score: Score,
    /// Fitted base position against the true (misregistered) one \[m\].
    pub base_position_err_m: f64,
    /// RMS distance of the fitted shape from the noise-free truth, normal to the rod \[m\].
    pub shape_err_m: f64,
    /// Conditioning and covariance at the solution.
    pub conditioning: Option<Conditioning>,
    /// 1-σ uncertainties of `estimate` (same order).
    pub uncertainties: Vec<LoadUncertainty>,
    /// 1-σ of the resultant |n0| \[N\].
    pub resultant_sd_n: Option<f64>,
    /// Whether the fit explains the data.
    pub adequacy: Adequacy,
    /// How the model was chosen (the automatic models).
    pub selection: Option<Selection>,
    /// The fit's own BIC score ([`crate::estimate::Candidate`]).
    pub candidate: Candidate,
}

/// The true point loads of a solved scenario (contacts and point loads), by arc length; the
/// discs' weights, known to the estimator, are not among them (the last `disc_loads` points).
pub fn truth_forces(gt: &GroundTruth) -> Vec<PointForce> {
    let unknown = gt.applied.points.len() - gt.disc_loads.min(gt.applied.points.len());
    let mut v: Vec<PointForce> = gt
        .applied
        .contacts
        .iter()
        .chain(&gt.applied.points[..unknown])
        .map(|a| PointForce { s_m: a.s_m, force_n: a.force_n })
        .collect();
    v.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
    v
}

/// What a trial's estimator is told beyond the rod file (the sweep's `noise_known` and
/// `base_known`, issue 28): by default nothing, the scenario's own.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Told {
    /// The observation's iid noise sd, as `estimate --noise-sd-m`.
    pub noise: bool,
    /// The clamp's pose is known (`Some(true)`, as `--known-base`) or fitted (`Some(false)`);
    /// None: the scenario's `[base] known`.
    pub base: Option<bool>,
    /// Every point force at one of the scenario's `[discs]` (as `--at-discs`).
    pub at_discs: bool,
}

/// The fit problem of `observation` before any model's weights: what the pipeline receives
/// (each Fourier candidate sets its own weights).
fn observed_problem(scenario: &Scenario, observation: &Observation, told: Told) -> anyhow::Result<FitProblem> {
    let l = scenario.rod.length_m;
    let points = observation.points_m.clone();
    let mut observed = match &observation.measured_s_m {
        Some(s) => ObservedPoints::with_arc_lengths(points, s, l, &scenario.name)?,
        None => ObservedPoints::new(points, l, &scenario.name)?,
    };
    if told.noise {
        anyhow::ensure!(
            observation.measured_s_m.is_none(),
            "the noise of a photographed observation is not an iid noise the estimator could be told"
        );
        observed = observed.with_noise_sd_m(observation.spec.noise_sd_m, l, &scenario.name)?;
    }
    let mut setup = scenario.fit_setup(false)?;
    if let Some(b) = told.base {
        setup.base_known = b;
    }
    Ok(FitProblem::new(setup, observed, FIT_STEPS, KEEP_OUT_FRACTION * l))
}

/// The fit problem a trial solves for `observation` (for callers that fit it themselves;
/// a Fourier model's weights: `FourierWeights::of(&problem, penalty)`).
pub fn fit_problem(scenario: &Scenario, observation: &Observation) -> anyhow::Result<FitProblem> {
    observed_problem(scenario, observation, Told::default())
}

impl Trial {
    /// The fitted base force |n(0)| \[N\] (the resultant of all loads for a free tip).
    pub fn base_force_n(&self) -> f64 {
        let z = match &self.fitted {
            Fitted::Dirac(s) => s.fit.report.evaluation.z,
            Fitted::Fourier(f) => f.report.evaluation.z,
        };
        crate::rod::BaseWrench::from_z(&z).force_n.norm()
    }
}

/// Fit `model` to `observation` of the solved `scenario` and score it. Errors are fits that
/// failed outright (a solve that did not converge is a trial with `converged = false`).
pub fn run(
    scenario: &Scenario,
    gt: &GroundTruth,
    observation: &Observation,
    model: &TrialModel,
) -> anyhow::Result<Trial> {
    run_told(scenario, gt, observation, model, Told::default())
}

/// Each true load's part normal to the true rod at its place, |F − t (t · F)| \[N\]: what the
/// point-force model (forces normal to the rod, eq. 8) estimates. None where the true rod
/// cannot be sampled there.
pub fn normal_parts(scenario: &Scenario, gt: &GroundTruth, truth: &[PointForce]) -> Vec<Option<f64>> {
    let y0 = gt.solution.initial_state(&scenario.base);
    let s: Vec<f64> = truth.iter().map(|f| f.s_m).collect();
    match crate::rod::shooting::sample(&scenario.rod, &gt.loads, scenario.solver.method, &y0, &s) {
        Ok(states) if states.len() == truth.len() => truth
            .iter()
            .zip(&states)
            .map(|(f, st)| {
                let t = st.r.column(2).into_owned();
                Some((f.force_n - t * t.dot(&f.force_n)).norm())
            })
            .collect(),
        _ => vec![None; truth.len()],
    }
}

/// [`run`] with the estimator told what `told` says.
pub fn run_told(
    scenario: &Scenario,
    gt: &GroundTruth,
    observation: &Observation,
    model: &TrialModel,
    told: Told,
) -> anyhow::Result<Trial> {
    let truth = truth_forces(gt);
    let truth_normal_n = normal_parts(scenario, gt, &truth);
    let t0 = Instant::now();
    let problem = observed_problem(scenario, observation, told)?;
    let (problem, outcome) = outcome(scenario, &problem, model, told, truth.len())?;
    let selection = outcome.selection;
    let (fitted, estimate, resultant_n, tolerance_m, unc, adequacy, candidate) = match outcome.estimate {
        FittedModel::Dirac(d) => {
            let d = *d;
            let est: Vec<PointForce> =
                d.seq.fit.forces.iter().map(|f| PointForce { s_m: f.s_m, force_n: f.force_n }).collect();
            let total = est.iter().map(|f| f.force_n).sum();
            let tol = d.seq.tolerance_m;
            (Fitted::Dirac(Box::new(d.seq)), est, total, tol, d.uncertainty, d.adequacy, d.candidate)
        }
        FittedModel::Fourier(f) => {
            let f = *f;
            let mut peaks: Vec<PointForce> =
                f.fit.peaks.iter().take(truth.len()).map(|p| PointForce { s_m: p.s_m, force_n: p.force_n }).collect();
            peaks.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
            let r = f.fit.resultant_n;
            (Fitted::Fourier(Box::new(f.fit)), peaks, r, None, f.uncertainty, f.adequacy, f.candidate)
        }
    };
    let elapsed_s = t0.elapsed().as_secs_f64();
    let (layout, params, report) = match &fitted {
        Fitted::Dirac(s) => (s.fit.layout, &s.fit.params, &s.fit.report),
        Fitted::Fourier(f) => (f.layout, &f.params, &f.report),
    };
    let ev = &report.evaluation;
    let scale =
        estimate.iter().map(|f| f.force_n.norm()).sum::<f64>() + resultant_n.norm() + scenario.rod.force_scale_n();
    let mut converged = report.converged(scale);
    if let Fitted::Dirac(s) = &fitted {
        converged &= s.reached;
    }
    let mut score = match &fitted {
        Fitted::Dirac(_) => metrics::score_point_forces(&truth, &estimate),
        Fitted::Fourier(_) => metrics::score_fourier(&truth, &estimate, &resultant_n),
    };
    // Distributed loads count in the true resultant (point loads alone: unchanged).
    let true_resultant_n: Vector3<f64> =
        truth.iter().map(|f| f.force_n).chain(gt.applied.distributed.iter().map(|d| d.force_n)).sum();
    if !gt.applied.distributed.is_empty() {
        score = score.with_true_resultant(&resultant_n, &true_resultant_n);
    }
    let fitted_base = problem.base_pose(&layout, &params.globals);
    let true_base = scenario.base.position_m + observation.spec.base_offset_m;
    let base_position_err_m = (fitted_base.position_m - true_base).norm();
    let shape_err_m =
        metrics::shape_err_m(&ev.model_points, &observation.clean_registered_m(&scenario.base.position_m));
    let (conditioning, uncertainties, resultant_sd_n) = match unc {
        Some(u) => (Some(u.conditioning), u.loads, u.resultant_sd_n),
        None => (None, Vec::new(), None),
    };
    Ok(Trial {
        rms_m: ev.rms_m(),
        termination: report.termination,
        iterations: report.iterations,
        problem,
        fitted,
        truth,
        truth_normal_n,
        estimate,
        resultant_n,
        true_resultant_n,
        tolerance_m,
        converged,
        elapsed_s,
        score,
        base_position_err_m,
        shape_err_m,
        conditioning,
        uncertainties,
        resultant_sd_n,
        adequacy,
        selection,
        candidate,
    })
}

/// The estimate of a trial and the problem as integrated: `model` with the step count chosen
/// ([`Steps::Auto`]), or its point forces at the scenario's discs if `told` says so
/// (`--at-discs`, at the problem's fixed count); `peaks`: Fourier peaks with uncertainties.
fn outcome(
    scenario: &Scenario,
    problem: &FitProblem,
    model: &TrialModel,
    told: Told,
    peaks: usize,
) -> anyhow::Result<(FitProblem, Outcome)> {
    let lm = LmOptions::default();
    if !told.at_discs {
        let (problem, outcome, _) = steps::estimate(problem, &model.request(), &lm, peaks, Steps::Auto)?;
        return Ok((problem, outcome));
    }
    let discs = scenario.discs.ok_or_else(|| anyhow::anyhow!("`at_discs`: the scenario has no [discs] table"))?;
    let prior = DiscPrior::new(problem, &discs.arc_lengths_m(scenario.rod.length_m))?;
    Ok((problem.clone(), Outcome::at_discs(problem, &model.request(), &prior, &lm)?))
}

/// A one-line reason for a failed trial (for the sweep's failure rows).
pub fn failure_reason(e: &anyhow::Error) -> String {
    format!("{e:#}").replace(['\n', '\r'], " ")
}
