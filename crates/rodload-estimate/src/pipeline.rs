//! One estimate, from a fit problem to a scored fit: the point forces (a fixed count, or the
//! sequential procedure), the Fourier series (a fixed order, or chosen by BIC), or the model
//! chosen by BIC ([`crate::estimate::auto`]). `rodload estimate` and the trials of `run` and `sweep` both
//! call [`crate::estimate::pipeline::estimate`], so that they fit, score and describe a model the same way.

use super::auto::{self, Candidate, FourierCandidate, FourierVariant, Selection};
use super::conditioning::{FitUncertainty, Numbers};
use super::dirac::discs::{DiscChoice, DiscPrior};
use super::dirac::{self, CountRule, Sequential};
use super::layout::ParamLayout;
use super::problem::{Evaluation, FitParams, FitProblem, FourierPenalty};
use super::selection::Adequacy;
use super::solver::LmOptions;
use crate::error::EstimateError;

/// How many point forces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum DiracCount {
    /// Exactly this many.
    Fixed(usize),
    /// The sequential procedure with `rule`, up to `max_forces`.
    Select {
        /// The rule that chooses the count.
        rule: CountRule,
        /// Most forces tried.
        max_forces: usize,
    },
}

/// Which Fourier order.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FourierOrder {
    /// Exactly N, with the given penalty.
    Fixed(usize),
    /// Chosen by BIC among the sparse fit at N and the smooth candidates ([`auto::fourier`]).
    Auto(usize),
    /// [`FourierOrder::Auto`] at the paper's N = 21, lowered to what the points support
    /// ([`super::fourier::default_order`]).
    Default,
}

/// What to fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Model {
    /// Sliding point forces.
    Dirac(DiracCount),
    /// The Fourier series with the penalty of its sparse candidate.
    Fourier(FourierOrder, FourierPenalty),
    /// Both, the lower BIC chosen.
    Auto {
        /// The point forces' count.
        dirac: DiracCount,
        /// The Fourier order (normally [`FourierOrder::Auto`]).
        fourier: FourierOrder,
        /// The Fourier penalty.
        penalty: FourierPenalty,
    },
}

/// A point-force estimate (of the problem it was fitted to, which it does not hold).
#[derive(Debug, Clone)]
pub struct DiracEstimate {
    /// The fit and how its count was chosen (a fixed count: no stages, and its `rule` is not
    /// consulted: [`DiracEstimate::rule`]).
    pub seq: Sequential,
    /// What was asked for.
    pub count: DiracCount,
    /// Its uncertainty.
    pub uncertainty: Option<FitUncertainty>,
    /// Its adequacy.
    pub adequacy: Adequacy,
    /// Converged, constraints hold, and the rule finished.
    pub converged: bool,
    /// Its score.
    pub candidate: Candidate,
    /// The discs chosen, when the forces were placed at discs ([`dirac_at_discs`]).
    pub discs: Option<DiscChoice>,
}

/// The chosen fit.
#[derive(Debug, Clone)]
pub enum FittedModel {
    /// Point forces.
    Dirac(Box<DiracEstimate>),
    /// A Fourier series.
    Fourier(Box<FourierCandidate>),
}

/// An estimate with how it was chosen.
#[derive(Debug, Clone)]
pub struct Outcome {
    /// The chosen fit.
    pub estimate: FittedModel,
    /// The candidates and their scores (None when only one model was fitted).
    pub selection: Option<Selection>,
}

impl Outcome {
    /// Fit what `request` asks for ([`estimate`]); `peaks`: how many Fourier peaks get
    /// uncertainties. The whole outcome, intermediates included, of what
    /// [`Estimator::estimate`](crate::Estimator::estimate) condenses into an
    /// [`Estimate`](crate::Estimate).
    pub fn of(problem: &FitProblem, request: &Model, opts: &LmOptions, peaks: usize) -> Result<Self, EstimateError> {
        estimate(problem, request, opts, peaks)
    }

    /// [`Outcome::of`] with every point force at one of the discs of `prior`
    /// ([`dirac_at_discs`]); point forces only (`request` a [`Model::Dirac`]).
    pub fn at_discs(
        problem: &FitProblem,
        request: &Model,
        prior: &DiscPrior,
        opts: &LmOptions,
    ) -> Result<Self, EstimateError> {
        let Model::Dirac(count) = *request else {
            return Err(EstimateError::BadOption {
                name: "at discs",
                value: "a Fourier or automatic model".into(),
                reason: "forces at discs are point forces: use them with the point-force model (--model dirac)".into(),
            });
        };
        if problem.direction.is_some() || problem.max_force_n.is_some() {
            return Err(EstimateError::BadOption {
                name: "direction or max_force_n",
                value: "with forces at discs".into(),
                reason: "a known load direction and a magnitude bound are priors on sliding point forces; they do \
                         not combine with forces at discs"
                    .into(),
            });
        }
        if problem.fit_tension {
            return Err(EstimateError::BadOption {
                name: "fit_tension",
                value: "with forces at discs".into(),
                reason: "the held disc fit has no tension scale: fit the tension scale or place the forces at \
                         discs, not both"
                    .into(),
            });
        }
        let d = dirac_at_discs(problem, count, prior, opts)?;
        Ok(Self { estimate: FittedModel::Dirac(Box::new(d)), selection: None })
    }
}

impl DiracEstimate {
    /// The rule that chose the count; None for a fixed count.
    pub fn rule(&self) -> Option<CountRule> {
        match self.count {
            DiracCount::Fixed(_) => None,
            DiracCount::Select { rule, .. } => Some(rule),
        }
    }
}

impl FittedModel {
    /// Its adequacy.
    pub fn adequacy(&self) -> &Adequacy {
        match self {
            Self::Dirac(d) => &d.adequacy,
            Self::Fourier(f) => &f.adequacy,
        }
    }

    /// Its layout, parameters and final evaluation.
    pub fn solution(&self) -> (&ParamLayout, &FitParams, &Evaluation) {
        match self {
            Self::Dirac(d) => (&d.seq.fit.layout, &d.seq.fit.params, &d.seq.fit.report.evaluation),
            Self::Fourier(f) => (&f.fit.layout, &f.fit.params, &f.fit.report.evaluation),
        }
    }

    /// Whether it converged.
    pub fn converged(&self) -> bool {
        match self {
            Self::Dirac(d) => d.converged,
            Self::Fourier(f) => f.candidate.converged,
        }
    }
}

/// Fit point forces.
pub fn dirac(problem: &FitProblem, count: DiracCount, opts: &LmOptions) -> Result<DiracEstimate, EstimateError> {
    let seq = match count {
        DiracCount::Fixed(n) => {
            let fit = dirac::fit_n(problem, n, dirac::default_tolerance_m(&problem.observed), opts)?;
            let rms_by_terms_m = vec![fit.rms_m()];
            let rule = CountRule::FTest { alpha: super::selection::DEFAULT_ALPHA };
            Sequential {
                fit,
                rms_by_terms_m,
                stages: Vec::new(),
                rule,
                tolerance_m: None,
                reached: true,
                noise_correlation: None,
            }
        }
        DiracCount::Select { rule, max_forces } => dirac::select(problem, rule, max_forces, opts)?,
    };
    Ok(scored_dirac(problem, seq, count, Numbers::Compute))
}

/// The point-force estimate of a finished fit `seq` (its count asked for as `count`): its
/// convergence, uncertainty (with its conditioning numbers or not: `numbers`), adequacy and
/// score.
pub fn scored_dirac(problem: &FitProblem, seq: Sequential, count: DiracCount, numbers: Numbers) -> DiracEstimate {
    let fit = &seq.fit;
    let load_scale = fit.forces.iter().map(|f| f.force_n.norm()).sum::<f64>() + problem.rod.force_scale_n();
    let converged = fit.report.converged(load_scale) && seq.reached;
    let uncertainty = FitUncertainty::dirac_with(problem, fit, numbers);
    let k = fit.layout.globals_len() as f64;
    let scored = auto::score(problem, &fit.report.evaluation, k);
    let sd = uncertainty.as_ref().and_then(|u| u.resultant_sd_n);
    let ev = &fit.report.evaluation;
    let candidate = Candidate::new(("dirac", fit.forces.len(), None), &scored, ev, sd, converged);
    let adequacy = scored.adequacy;
    DiracEstimate { seq, count, uncertainty, adequacy, converged, candidate, discs: None }
}

/// Point forces at the discs of `prior` (`estimate --at-discs`; [`dirac::discs`]): `count`
/// forces, or the count chosen by its rule with 2 parameters a force. Its σ hold the locations
/// ([`dirac::discs::HeldFit::uncertainty`]), its adequacy and score count 2 parameters a
/// force, and `discs` says which discs were chosen and how sure each is.
pub fn dirac_at_discs(
    problem: &FitProblem,
    count: DiracCount,
    prior: &DiscPrior,
    opts: &LmOptions,
) -> Result<DiracEstimate, EstimateError> {
    if let DiracCount::Select { rule, .. } = count {
        rule.check()?;
    }
    let asked = match count {
        DiracCount::Fixed(n) => (None, n),
        DiracCount::Select { rule, max_forces } => (Some(rule), max_forces),
    };
    let at = dirac::discs::select_at_discs(problem, prior, asked, opts)?;
    let fit = &at.seq.fit;
    let load_scale = fit.forces.iter().map(|f| f.force_n.norm()).sum::<f64>() + problem.rod.force_scale_n();
    let converged = fit.report.converged(load_scale) && at.seq.reached;
    let uncertainty = at.held.uncertainty(problem).map(|u| at.choice.averaged(u));
    let k = (fit.layout.base_len() + dirac::discs::PARAMS_PER_DISC_FORCE * fit.forces.len()) as f64;
    let scored = auto::score(problem, &fit.report.evaluation, k);
    let sd = uncertainty.as_ref().and_then(|u| u.resultant_sd_n);
    let candidate = Candidate::new(("dirac", fit.forces.len(), None), &scored, &fit.report.evaluation, sd, converged);
    let adequacy = scored.adequacy;
    Ok(DiracEstimate { seq: at.seq, count, uncertainty, adequacy, converged, candidate, discs: Some(at.choice) })
}

/// Fit a Fourier series: `order` fixed (the sparse candidate alone, a fixed order) or chosen.
pub fn fourier(
    problem: &FitProblem,
    order: FourierOrder,
    penalty: FourierPenalty,
    opts: &LmOptions,
    peaks: usize,
) -> Result<(FourierCandidate, Option<Selection>), EstimateError> {
    match order {
        FourierOrder::Default => {
            fourier(problem, FourierOrder::Auto(super::fourier::default_order(problem)), penalty, opts, peaks)
        }
        FourierOrder::Fixed(n) => {
            let mut c = auto::fourier_candidate(problem, (FourierVariant::Sparse, n), penalty, opts, peaks)?;
            c.fill_numbers(problem);
            Ok((c, None))
        }
        FourierOrder::Auto(n) => {
            let mut choice = auto::fourier(problem, n, penalty, opts, peaks)?;
            // The candidates' conditioning numbers were left out: the chosen one's reported.
            choice.chosen.fill_numbers(problem);
            Ok((choice.chosen, Some(choice.selection)))
        }
    }
}

/// Fit what `request` asks for; `peaks`: how many Fourier peaks get uncertainties.
pub fn estimate(
    problem: &FitProblem,
    request: &Model,
    opts: &LmOptions,
    peaks: usize,
) -> Result<Outcome, EstimateError> {
    if (problem.direction.is_some() || problem.max_force_n.is_some()) && !matches!(request, Model::Dirac(_)) {
        return Err(EstimateError::BadOption {
            name: "direction or max_force_n",
            value: "with a Fourier or automatic model".into(),
            reason: "a known load direction or magnitude bound applies to point forces only (the Dirac model)".into(),
        });
    }
    match *request {
        Model::Dirac(count) => {
            Ok(Outcome { estimate: FittedModel::Dirac(Box::new(dirac(problem, count, opts)?)), selection: None })
        }
        Model::Fourier(order, penalty) => {
            let (f, selection) = fourier(problem, order, penalty, opts, peaks)?;
            Ok(Outcome { estimate: FittedModel::Fourier(Box::new(f)), selection })
        }
        Model::Auto { dirac: count, fourier: order, penalty } => {
            // The two families are independent: one on each core (rayon).
            let (d, f) = rayon::join(|| dirac(problem, count, opts), || fourier(problem, order, penalty, opts, peaks));
            let (d, (f, fsel)) = (d?, f?);
            let fourier_selection = match fsel {
                Some(s) => s,
                None => Selection::of(vec![f.candidate.clone()], 0).ok_or_else(|| EstimateError::BadOption {
                    name: "model",
                    value: "auto".into(),
                    reason: "no Fourier candidate could be fitted".into(),
                })?,
            };
            let selection = Selection::between(d.candidate.clone(), fourier_selection);
            let estimate = if selection.chosen_candidate == 0 {
                FittedModel::Dirac(Box::new(d))
            } else {
                FittedModel::Fourier(Box::new(f))
            };
            Ok(Outcome { estimate, selection: Some(selection) })
        }
    }
}
