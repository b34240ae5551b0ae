//! The Fourier family's candidates (the sparse default and the smooth orders, with and without
//! the clamp prior) fitted, scored and chosen by BIC ([`fourier`]).

use super::{
    Candidate, FourierVariant, SCORE_CHI2_TOLERANCE, SCORE_TAIL_AFTER, SMOOTH_ORDERS, Selection, nested_bias_n, score,
};
use crate::conditioning::{FitUncertainty, Numbers};
use crate::error::EstimateError;
use crate::fourier::FourierFit;
use crate::problem::{FitProblem, FourierPenalty, FourierWeights};
use crate::selection::{self, Adequacy};
use crate::solver::LmOptions;
use rayon::prelude::*;

/// A fitted Fourier candidate.
#[derive(Debug, Clone)]
pub struct FourierCandidate {
    /// The penalty it used (its weights: [`FourierFit::weights`]).
    pub penalty: FourierPenalty,
    /// The fit.
    pub fit: FourierFit,
    /// Its uncertainty.
    pub uncertainty: Option<FitUncertainty>,
    /// Its adequacy.
    pub adequacy: Adequacy,
    /// Its score.
    pub candidate: Candidate,
}

impl FourierCandidate {
    /// Its uncertainty's conditioning numbers, left out by [`scored_fourier`]
    /// ([`crate::conditioning::Conditioning::fill_numbers`]).
    pub fn fill_numbers(&mut self, problem: &FitProblem) {
        let f = &self.fit;
        if let Some(u) = self.uncertainty.as_mut() {
            u.conditioning.fill_numbers(problem, &f.layout, &f.weights, &f.params, &f.report.evaluation);
        }
    }
}

/// The Fourier fit chosen by BIC among the family ([`FourierOrder::Auto`](crate::FourierOrder::Auto)).
#[derive(Debug, Clone)]
pub struct FourierChoice {
    /// The chosen candidate.
    pub chosen: FourierCandidate,
    /// The scores of all.
    pub selection: Selection,
}

/// Fit one Fourier candidate: `variant` at `order` (the sparse one with `penalty`), with the
/// uncertainty of its first `peaks` peaks.
pub fn fourier_candidate(
    problem: &FitProblem,
    (variant, order): (FourierVariant, usize),
    penalty: FourierPenalty,
    opts: &LmOptions,
    peaks: usize,
) -> Result<FourierCandidate, EstimateError> {
    let p = problem;
    let (penalty, weights) = candidate_weights(p, variant, penalty);
    // A score needs χ² to well under the evidence margin, not to 1e-9 of the cost: the smooth
    // fits without the clamp prior creep at orders 3-4 (their base tilt is nearly flat).
    let opts = &fourier_candidate_options(p, opts);
    let fit = crate::prune::fit_pruned(p, &weights, order, opts, penalty.prune_z)?;
    Ok(scored_fourier(p, fit, (variant, order), penalty, peaks))
}

/// The penalty and weights of a `variant` candidate with the sparse candidate's `penalty`: the
/// smooth candidates have none but the clamp prior, which [`FourierVariant::SmoothToClamp`]
/// drops too.
pub fn candidate_weights(
    problem: &FitProblem,
    variant: FourierVariant,
    penalty: FourierPenalty,
) -> (FourierPenalty, FourierWeights) {
    let penalty = match variant {
        FourierVariant::Sparse => penalty,
        FourierVariant::Smooth | FourierVariant::SmoothToClamp => FourierPenalty { tau: 0.0, rho: 0.0, prune_z: 0.0 },
    };
    let mut weights = FourierWeights::of(problem, penalty);
    if variant == FourierVariant::SmoothToClamp {
        weights.clamp = 0.0;
    }
    (penalty, weights)
}

/// The solver options of a Fourier candidate's fit: `opts` with the tail tolerance of a score.
pub fn fourier_candidate_options(problem: &FitProblem, opts: &LmOptions) -> LmOptions {
    LmOptions {
        tail_tolerance: Some((
            SCORE_TAIL_AFTER,
            selection::chi2_cost_tolerance(SCORE_CHI2_TOLERANCE, problem.observed.len()),
        )),
        ..*opts
    }
}

/// The candidate of a finished Fourier fit (`variant` at `order` with `penalty`): its
/// uncertainty (`peaks` of them), convergence, adequacy and score. The uncertainty's
/// conditioning numbers are left out ([`Numbers::Skip`]): a candidate that is reported gets
/// them from [`FourierCandidate::fill_numbers`].
pub fn scored_fourier(
    p: &FitProblem,
    fit: FourierFit,
    (variant, order): (FourierVariant, usize),
    penalty: FourierPenalty,
    peaks: usize,
) -> FourierCandidate {
    let uncertainty = FitUncertainty::fourier_with(p, &fit, peaks.min(fit.peaks.len()), Numbers::Skip);
    let k = FitUncertainty::effective_parameters(uncertainty.as_ref(), &fit.layout);
    let scored = score(p, &fit.report.evaluation, k);
    let converged = fit.report.converged(fit.resultant_n.norm() + p.rod.force_scale_n());
    let sd = uncertainty.as_ref().and_then(|u| u.resultant_sd_n);
    let ev = &fit.report.evaluation;
    let mut candidate = Candidate::new(("fourier", order, Some(variant)), &scored, ev, sd, converged);
    candidate.base_force_bias_n = uncertainty.as_ref().and_then(|u| u.resultant_bias_n).filter(|x| x.is_finite());
    candidate.base_force_sd_exact_n =
        uncertainty.as_ref().filter(|u| u.conditioning.covariance_exact.is_some()).and_then(|u| u.resultant_sd_exact_n);
    candidate.set_total();
    let adequacy = scored.adequacy;
    FourierCandidate { penalty, fit, uncertainty, adequacy, candidate }
}

/// Whether a candidate determines the base force: it converged and its 1-σ is at most half
/// of |n(0)| (a 2-σ interval that excludes zero). Without the clamp prior, a load next to the
/// clamp is held only by the series' smoothness, and once an order loses the base force (σ 52 %
/// of the load at order 2, 375 % at order 3 on the uniform stress case) the higher orders,
/// which exist to estimate it, cannot say more: the [`FourierVariant::SmoothToClamp`] ladder
/// stops there.
fn determines_base_force(c: &Candidate) -> bool {
    let n = c.base_force_magnitude_n();
    c.converged && c.base_force_sd_n.is_some_and(|sd| sd <= 0.5 * n)
}

/// [`FourierOrder::Auto`](crate::FourierOrder::Auto): the sparse fit at `sparse_order` with `penalty`, and the smooth fits of
/// order 1..=[`crate::estimate::auto::SMOOTH_ORDERS`] (at most `sparse_order`) with and without the clamp prior
/// (without only when the problem has a keep-out, and only up to the first order that does not
/// determine the base force: `determines_base_force`), chosen by BIC. Candidates that cannot be
/// fitted (too few points for their order) are left out; the first error is returned when
/// none can.
pub fn fourier(
    problem: &FitProblem,
    sparse_order: usize,
    penalty: FourierPenalty,
    opts: &LmOptions,
    peaks: usize,
) -> Result<FourierChoice, EstimateError> {
    let fit = |variant, order| fourier_candidate(problem, (variant, order), penalty, opts, peaks);
    let orders = 1..=SMOOTH_ORDERS.min(sparse_order);
    // Three independent streams on the cores (rayon): the sparse fit, the smooth ladder, and
    // the ladder with the clamp prior, which stops at the first order whose fit does not
    // determine the base force (`determines_base_force`; a failed order does not stop it).
    let ((sparse, smooth), to_clamp) = rayon::join(
        || {
            rayon::join(
                || fit(FourierVariant::Sparse, sparse_order),
                || orders.clone().into_par_iter().map(|n| fit(FourierVariant::Smooth, n)).collect::<Vec<_>>(),
            )
        },
        || {
            let mut ladder = Vec::new();
            if problem.keep_out_m > 0.0 {
                let mut last: Option<bool> = None;
                for n in orders.clone() {
                    if last == Some(false) {
                        break;
                    }
                    let c = fit(FourierVariant::SmoothToClamp, n);
                    if let Ok(c) = &c {
                        last = Some(determines_base_force(&c.candidate));
                    }
                    ladder.push(c);
                }
            }
            ladder
        },
    );
    // In the plan's order: sparse, then per order the smooth fit and the one with the prior.
    let mut results = vec![sparse];
    let mut to_clamp = to_clamp.into_iter();
    for s in smooth {
        results.push(s);
        results.extend(to_clamp.next());
    }
    let mut fitted: Vec<FourierCandidate> = Vec::new();
    let mut first_error = None;
    for r in results {
        match r {
            Ok(c) => fitted.push(c),
            Err(e) => {
                first_error.get_or_insert(e);
            }
        }
    }
    // The nested bias (B3) of every smooth candidate, from the family's richer fits.
    let all: Vec<Candidate> = fitted.iter().map(|c| c.candidate.clone()).collect();
    for (i, c) in fitted.iter_mut().enumerate() {
        let b = nested_bias_n(&all, i);
        c.candidate.base_force_model_bias_n = b;
        c.candidate.set_total();
        if let Some(u) = c.uncertainty.as_mut() {
            u.resultant_model_bias_n = b;
        }
    }
    // The sparse candidate is the reference when it was fitted (it is the first planned).
    let reference = if fitted.first().is_some_and(|c| c.candidate.variant == Some(FourierVariant::Sparse)) {
        0
    } else {
        usize::MAX
    };
    let Some(selection) = Selection::of(fitted.iter().map(|c| c.candidate.clone()).collect(), reference) else {
        return Err(first_error.unwrap_or(EstimateError::BadOption {
            name: "terms",
            value: "auto".into(),
            reason: "no Fourier candidate could be fitted".into(),
        }));
    };
    let chosen = fitted.swap_remove(selection.chosen_candidate);
    Ok(FourierChoice { chosen, selection })
}
