//! The automatic choices: the Fourier order and penalty ([`FourierOrder::Auto`](crate::FourierOrder::Auto)) and the load model
//! ([`Model::Auto`](crate::Model::Auto)), by the Bayesian information criterion.
//!
//! Every candidate is fitted to the same points and scored by
//!
//! ```text
//! BIC = χ² + k ln n,     χ² = Σ|r_i|² / σ̂² (the adequacy's, same σ̂ for all),   n = 3 N_p
//! ```
//!
//! with k the effective number of parameters: the trace of the fit's influence matrix for a
//! penalised Fourier fit ([`crate::estimate::conditioning::Conditioning::effective_parameters`]), the
//! count of unknowns (3 per force and the base's) for point forces. The arc-length offsets α,
//! common to every candidate, are left out of k. The lowest score wins.
//!
//! Why BIC rather than AIC or cross-validation: the question is which load class produced the
//! data (point forces or a distributed load), and BIC is consistent for it (it picks the true
//! class with probability → 1 as the data grow), where AIC, tuned for prediction, prefers the
//! larger model. On the paper's point loads the two disagree (AIC picks the sparse Fourier
//! series on Table I tests 1, 5 and Table II test 1, by 1–3 units; BIC picks the point forces
//! by 6–24): see `docs/model-selection.md`.
//!
//! The Fourier family ([`crate::estimate::auto::FourierVariant`]): the sparse default (the paper's order 21 with the
//! sparsity penalty, for point-like loads), and unpenalised smooth series of order
//! 1..=[`crate::estimate::auto::SMOOTH_ORDERS`], with and without the clamp prior. The base force of a distributed
//! load is determined only through such a model: a load next to the clamp hardly bends the rod,
//! so with a free base pose a high-order series leaves it undetermined (its 1-σ grows from
//! 8 % of the load at N = 1 to 50 % at N = 2 on a uniform load without the clamp prior).

use serde::Serialize;

use super::problem::FitProblem;
use super::selection::Adequacy;

mod family;

pub use family::{
    FourierCandidate, FourierChoice, candidate_weights, fourier, fourier_candidate, fourier_candidate_options,
    scored_fourier,
};

/// The criterion's name in the JSON.
pub const CRITERION: &str = "bic";

/// The highest order of the smooth Fourier candidates. A smooth candidate of order N has
/// 4N + 2 coefficients: at N = 5 its BIC penalty (22 ln n ≈ 130 at 134 points) exceeds the
/// sparse order-21 fit's (k ≈ 10–12, about 65) by about 65 χ² units, so it could only win on a
/// load with several lobes that the sparse fit misses by that much, the kind of load the sparse
/// fit is for; orders 1–4 cover the smooth shapes (uniform, ramp, one or two broad bumps).
pub const SMOOTH_ORDERS: usize = 4;

/// BIC = χ² + k ln n ([module docs](self)).
pub fn bic(chi2: f64, parameters: f64, residuals: usize) -> f64 {
    chi2 + parameters * (residuals.max(1) as f64).ln()
}

/// The members of the Fourier family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum FourierVariant {
    /// The given penalty (sparsity, roughness, pruning) and the clamp prior: point-like loads.
    Sparse,
    /// No penalty but the clamp prior (no load on [0, keep-out]): a smooth load off the clamp.
    Smooth,
    /// No penalty at all: a smooth load that may reach the clamp.
    SmoothToClamp,
}

/// The JSON name of a variant (`sparse`, `smooth`, `smooth_to_clamp`).
pub fn variant_name(v: FourierVariant) -> &'static str {
    match v {
        FourierVariant::Sparse => "sparse",
        FourierVariant::Smooth => "smooth",
        FourierVariant::SmoothToClamp => "smooth_to_clamp",
    }
}

impl FourierVariant {
    /// Its JSON name ([`variant_name`]).
    pub fn name(self) -> &'static str {
        variant_name(self)
    }
}

/// One scored candidate.
#[derive(Debug, Clone, Serialize)]
pub struct Candidate {
    /// `"dirac"` or `"fourier"`.
    pub model: &'static str,
    /// Point forces, or the Fourier order N.
    pub terms: usize,
    /// The Fourier family member (None for point forces).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub variant: Option<FourierVariant>,
    /// BIC (lower is better).
    pub score: f64,
    /// χ² of the residuals against the estimated noise.
    pub chi2: f64,
    /// Effective number of parameters k.
    pub parameters: f64,
    /// RMS shape error \[m\].
    pub rms_m: f64,
    /// Whether its solve converged (a candidate that did not is chosen only if none did).
    pub converged: bool,
    /// Its base force n(0), global \[N\].
    pub base_force_n: [f64; 3],
    /// The 1-σ of |n(0)| from its covariance \[N\] (None where not computed).
    pub base_force_sd_n: Option<f64>,
    /// The 1-σ of |n(0)| with the penalty's exact Hessian \[N\]
    /// ([`crate::estimate::conditioning`], (V1); penalised Fourier candidates only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub base_force_sd_exact_n: Option<f64>,
    /// First-order bias of |n(0)| from the Fourier penalties \[N\]
    /// ([`crate::estimate::conditioning`], (B2); Fourier candidates only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub base_force_bias_n: Option<f64>,
    /// The bias of |n(0)| against the family's richer candidates that contain this one \[N\],
    /// [`nested_bias_n`] (smooth candidates only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub base_force_model_bias_n: Option<f64>,
    /// (σ_e² + bias² + model bias²)^½ \[N\], σ_e the exact-Hessian 1-σ where known (Fourier
    /// candidates only).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub base_force_sd_total_n: Option<f64>,
}

impl Candidate {
    /// The candidate of a fit: `model`, `terms`, `variant`, its score, its RMS and base force
    /// n(0) (the first three shooting unknowns of `ev`) with 1-σ `sd_n`, and convergence.
    pub fn new(
        (model, terms, variant): (&'static str, usize, Option<FourierVariant>),
        scored: &Scored,
        ev: &super::problem::Evaluation,
        sd_n: Option<f64>,
        converged: bool,
    ) -> Self {
        let Scored { score, adequacy, parameters } = *scored;
        let n0 = crate::rod::BaseWrench::from_z(&ev.z).force_n;
        Self {
            model,
            terms,
            variant,
            score,
            chi2: adequacy.chi2,
            parameters,
            rms_m: ev.rms_m(),
            converged,
            base_force_n: [n0[0], n0[1], n0[2]],
            base_force_sd_n: sd_n.filter(|x| x.is_finite()),
            base_force_sd_exact_n: None,
            base_force_bias_n: None,
            base_force_model_bias_n: None,
            base_force_sd_total_n: None,
        }
    }

    fn base_force_magnitude_n(&self) -> f64 {
        self.base_force_n.iter().map(|x| x * x).sum::<f64>().sqrt()
    }

    /// The variance part of the total: σ_e where known, else σ.
    fn variance_sd_n(&self) -> Option<f64> {
        self.base_force_sd_exact_n.filter(|x| x.is_finite()).or(self.base_force_sd_n)
    }

    /// Set the total 1-σ from σ_e (or σ) and the two biases.
    fn set_total(&mut self) {
        let biases = [self.base_force_bias_n, self.base_force_model_bias_n];
        self.base_force_sd_total_n =
            self.variance_sd_n().map(|sd| crate::conditioning::total_sd(sd, &biases)).filter(|x| x.is_finite());
    }

    /// Whether `self` is nested in the richer candidate `other` of the Fourier family: a smooth
    /// series of order N lies in the one of order N + 1 with the same prior, and in the one of
    /// the same order without the clamp prior.
    fn nested_in(&self, other: &Self) -> bool {
        use FourierVariant::{Smooth, SmoothToClamp};
        let (n, m) = (self.terms, other.terms);
        match (self.variant, other.variant) {
            (Some(Smooth), Some(Smooth)) | (Some(SmoothToClamp), Some(SmoothToClamp)) => m == n + 1,
            (Some(Smooth), Some(SmoothToClamp)) => m == n,
            _ => false,
        }
    }
}

/// The bias of candidate `i`'s |n(0)| against the richer candidates of the family that
/// contain it (order N in order N + 1 of the same prior, and in order N without the clamp
/// prior), by the variance of a difference of nested estimators (Hausman 1978; exact for
/// nested unpenalised least squares, approximate under the clamp prior): with F_j the
/// richer (less biased) fit, E(F_i − F_j)² = (b_i − b_j)² + σ_j² − σ_i², so
///
/// ```text
/// b̂_i² = max(0, max_j [(F_i − F_j)² − |σ_j² − σ_i²|])                              (B3)
/// ```
/// is the positive part of an unbiased estimate of the squared truncation (and clamp-prior)
/// bias. Where the richer fit is no noisier than this one, a disagreement counts in full;
/// where the data do not determine its base force (σ_j ≫ σ_i), only a disagreement beyond
/// σ_j does. None when no richer candidate converged.
pub fn nested_bias_n(candidates: &[Candidate], i: usize) -> Option<f64> {
    let c = candidates.get(i)?;
    let (fi, si) = (c.base_force_magnitude_n(), c.variance_sd_n()?);
    candidates
        .iter()
        .filter(|o| o.converged && c.nested_in(o))
        .filter_map(|o| o.variance_sd_n().map(|sj| (o.base_force_magnitude_n(), sj)))
        .map(|(fj, sj)| ((fi - fj).powi(2) - (sj * sj - si * si).abs()).max(0.0))
        .reduce(f64::max)
        .map(f64::sqrt)
}

/// The base force |n(0)| averaged over the candidates with BIC weights, with an unconditional
/// 1-σ that includes the spread between the models (Buckland, Burnham & Augustin 1997):
///
/// ```text
/// w_i ∝ exp(−(BIC_i − BIC_min)/2),   F̄ = Σ w_i F_i,   σ̄² = Σ w_i (σ_i² + (F_i − F̄)²)
/// ```
///
/// over the converged candidates with a σ. Where the data cannot tell the models apart (a
/// distributed load next to the clamp), their disagreement shows here instead of hiding
/// behind the chosen model's covariance, which ignores the bias of its prior. The same with
/// each σ_i replaced by its total (σ_e,i² + b_i² + b̂_i²)^½ (exact-Hessian σ (V1), penalty bias
/// (B2), nested bias (B3)) is `magnitude_sd_total_n`.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct AveragedForce {
    /// F̄ \[N\].
    pub magnitude_n: f64,
    /// σ̄ \[N\].
    pub magnitude_sd_n: f64,
    /// σ̄ with each candidate's total 1-σ \[N\] (its σ where it has none).
    pub magnitude_sd_total_n: f64,
    /// Candidates averaged.
    pub candidates: usize,
}

impl AveragedForce {
    /// The average over `candidates`; None when none qualifies.
    pub fn of(candidates: &[Candidate]) -> Option<Self> {
        let usable: Vec<(&Candidate, f64)> = candidates
            .iter()
            .filter(|c| c.converged && c.score.is_finite())
            .filter_map(|c| c.base_force_sd_n.map(|sd| (c, sd)))
            .collect();
        let best = usable.iter().map(|(c, _)| c.score).fold(f64::INFINITY, f64::min);
        let w: Vec<f64> = usable.iter().map(|(c, _)| (-(c.score - best) / 2.0).exp()).collect();
        let total: f64 = w.iter().sum();
        if usable.is_empty() || total.is_nan() || total <= 0.0 {
            return None;
        }
        let mean = usable.iter().zip(&w).map(|((c, _), w)| w * c.base_force_magnitude_n()).sum::<f64>() / total;
        let var_with = |total_sd: bool| {
            usable
                .iter()
                .zip(&w)
                .map(|((c, sd), w)| {
                    let s = if total_sd { c.base_force_sd_total_n.unwrap_or(*sd) } else { *sd };
                    w * (s * s + (c.base_force_magnitude_n() - mean).powi(2))
                })
                .sum::<f64>()
                / total
        };
        Some(Self {
            magnitude_n: mean,
            magnitude_sd_n: var_with(false).sqrt(),
            magnitude_sd_total_n: var_with(true).sqrt(),
            candidates: usable.len(),
        })
    }
}

/// `selection` of an estimate's JSON: what was chosen, by which criterion, among which
/// candidates.
#[derive(Debug, Clone, Serialize)]
pub struct Selection {
    /// The chosen model, `"dirac"` or `"fourier"`.
    pub chosen: &'static str,
    /// Its index in `candidates`.
    pub chosen_candidate: usize,
    /// [`CRITERION`].
    pub criterion: &'static str,
    /// Every candidate, in the order fitted.
    pub candidates: Vec<Candidate>,
    /// The base force averaged over the candidates ([`AveragedForce`]).
    pub base_force_averaged: Option<AveragedForce>,
}

/// The evidence a candidate needs to displace the reference (the sparse Fourier fit within the
/// Fourier family; the point forces under [`Model::Auto`](crate::Model::Auto)): a BIC lower by at least 2, "positive"
/// evidence on the scale of Kass & Raftery (1995), posterior odds e¹ ≈ 2.7 : 1. Closer
/// candidates are not told apart by the data (a point load near the tip and a smooth load
/// differ by under 1 unit on Table I tests 7 and 8), and the reference, validated on its load
/// class, is kept.
pub const EVIDENCE_MARGIN: f64 = 2.0;

/// Every Fourier candidate's fit stops once a step (after [`SCORE_TAIL_AFTER`] iterations)
/// lowers the cost by less than this many χ² units ([`selection::chi2_cost_tolerance`](crate::selection::chi2_cost_tolerance); the
/// sparse one always does, [`crate::fourier::SPARSE_CHI2_TOLERANCE`]): its score is then known to far
/// better than the [`EVIDENCE_MARGIN`] of 2 units that the choice between candidates needs.
pub const SCORE_CHI2_TOLERANCE: f64 = 0.05;

/// [`SCORE_CHI2_TOLERANCE`] applies from this iteration on ([`LmOptions::tail_tolerance`](crate::solver::LmOptions::tail_tolerance)):
/// well past the 6–8 iterations the candidates with a well-determined base take on the paper
/// cases, so that only the creeping fits are cut short (the sparse one keeps its own rule).
pub const SCORE_TAIL_AFTER: usize = 15;

/// [`Model::Auto`](crate::Model::Auto)'s rule: the Fourier family's choice `fourier` displaces the point forces
/// `dirac` (the reference) as [`Selection::of`] decides between the two.
pub fn prefers_fourier(dirac: &Candidate, fourier: &Candidate) -> bool {
    Selection::of(vec![dirac.clone(), fourier.clone()], 0).is_some_and(|s| s.chosen_candidate == 1)
}

impl Selection {
    /// The lowest-scoring candidate (converged ones first), unless it beats the converged
    /// candidate `reference` by less than [`EVIDENCE_MARGIN`]; None when empty.
    pub fn of(candidates: Vec<Candidate>, reference: usize) -> Option<Self> {
        let best = candidates
            .iter()
            .enumerate()
            .min_by(|(_, a), (_, b)| {
                (!a.converged, a.score).partial_cmp(&(!b.converged, b.score)).unwrap_or(std::cmp::Ordering::Equal)
            })
            .map(|(i, _)| i)?;
        let chosen = match candidates.get(reference) {
            Some(r) if r.converged && r.score - candidates[best].score < EVIDENCE_MARGIN => reference,
            _ => best,
        };
        let base_force_averaged = AveragedForce::of(&candidates);
        Some(Self {
            chosen: candidates[chosen].model,
            chosen_candidate: chosen,
            criterion: CRITERION,
            candidates,
            base_force_averaged,
        })
    }

    /// [`Model::Auto`](crate::Model::Auto): `dirac` (the reference) against the Fourier family's choice `fourier`,
    /// with every candidate listed (the point forces first).
    pub fn between(dirac: Candidate, fourier: Selection) -> Self {
        let fourier_chosen = prefers_fourier(&dirac, &fourier.candidates[fourier.chosen_candidate]);
        let chosen_candidate = if fourier_chosen { 1 + fourier.chosen_candidate } else { 0 };
        let mut candidates = vec![dirac];
        candidates.extend(fourier.candidates);
        let base_force_averaged = AveragedForce::of(&candidates);
        Self {
            chosen: candidates[chosen_candidate].model,
            chosen_candidate,
            criterion: CRITERION,
            candidates,
            base_force_averaged,
        }
    }
}

/// A fit's BIC with what it was computed from.
#[derive(Debug, Clone, Copy)]
pub struct Scored {
    /// BIC.
    pub score: f64,
    /// The adequacy (its χ²).
    pub adequacy: Adequacy,
    /// Effective parameters k.
    pub parameters: f64,
}

/// The score of a fit with evaluation `ev` and `parameters` effective parameters.
pub fn score(problem: &FitProblem, ev: &super::problem::Evaluation, parameters: f64) -> Scored {
    let adequacy = ev.adequacy(&problem.observed.noise(), parameters);
    Scored { score: bic(adequacy.chi2, parameters, 3 * problem.observed.len()), adequacy, parameters }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cand(model: &'static str, score: f64, converged: bool, force_n: f64, sd_n: f64) -> Candidate {
        Candidate {
            model,
            terms: 1,
            variant: None,
            score,
            chi2: score,
            parameters: 0.0,
            rms_m: 0.0,
            converged,
            base_force_n: [force_n, 0.0, 0.0],
            base_force_sd_n: Some(sd_n),
            base_force_sd_exact_n: None,
            base_force_bias_n: None,
            base_force_model_bias_n: None,
            base_force_sd_total_n: None,
        }
    }

    fn smooth(variant: FourierVariant, terms: usize, force_n: f64, sd_n: f64) -> Candidate {
        Candidate { variant: Some(variant), terms, ..cand("fourier", 0.0, true, force_n, sd_n) }
    }

    #[test]
    fn the_nested_bias_is_the_excess_of_the_difference_over_its_noise() {
        use FourierVariant::{Smooth, SmoothToClamp};
        let c = [
            smooth(Smooth, 1, 1.0, 0.03),
            smooth(SmoothToClamp, 1, 1.5, 0.4),
            smooth(Smooth, 2, 1.2, 0.05),
            smooth(SmoothToClamp, 2, 4.0, 5.0),
        ];
        // Smooth 1 against smooth 2: 0.2² − (0.05² − 0.03²) = 0.0384; against smooth-to-clamp 1:
        // 0.5² − (0.4² − 0.03²) = 0.0909, the larger.
        let b = nested_bias_n(&c, 0).expect("richer candidates");
        assert!((b * b - 0.0909).abs() < 1e-12, "{b}");
        // Smooth-to-clamp 1 in smooth-to-clamp 2: a difference within the noise counts as none.
        assert_eq!(nested_bias_n(&c, 1), Some(0.0));
        // Nothing richer than the richest, nor anything that contains the sparse fit.
        assert_eq!(nested_bias_n(&c, 3), None);
        let sparse = [smooth(FourierVariant::Sparse, 21, 1.0, 0.1), smooth(Smooth, 1, 2.0, 0.1)];
        assert_eq!(nested_bias_n(&sparse, 0), None);
    }

    #[test]
    fn bic_is_chi2_plus_k_log_n() {
        assert!((bic(100.0, 3.0, 400) - (100.0 + 3.0 * 400f64.ln())).abs() < 1e-12);
    }

    #[test]
    fn the_reference_needs_positive_evidence_to_be_displaced() {
        let keep = Selection::of(vec![cand("dirac", 100.0, true, 1.0, 0.1), cand("fourier", 98.5, true, 1.0, 0.1)], 0);
        assert_eq!(keep.map(|s| s.chosen), Some("dirac"));
        let leave = Selection::of(vec![cand("dirac", 100.0, true, 1.0, 0.1), cand("fourier", 97.9, true, 1.0, 0.1)], 0);
        assert_eq!(leave.map(|s| s.chosen_candidate), Some(1));
        // A candidate that did not converge is not chosen while one that did exists.
        let s = Selection::of(vec![cand("dirac", 100.0, true, 1.0, 0.1), cand("fourier", 50.0, false, 1.0, 0.1)], 1);
        assert_eq!(s.map(|s| s.chosen), Some("dirac"));
        assert!(Selection::of(Vec::new(), 0).is_none());
    }

    #[test]
    fn the_average_includes_the_spread_between_models() {
        // Equal scores: equal weights; mean 1.5, variance σ² + 0.5² = 0.01 + 0.25.
        let a = AveragedForce::of(&[cand("a", 10.0, true, 1.0, 0.1), cand("b", 10.0, true, 2.0, 0.1)]).expect("two");
        assert!((a.magnitude_n - 1.5).abs() < 1e-12 && (a.magnitude_sd_n - 0.26f64.sqrt()).abs() < 1e-12);
        // A BIC higher by 2 ln 9 has weight 1/9.
        let b =
            AveragedForce::of(&[cand("a", 10.0, true, 1.0, 0.0), cand("b", 10.0 + 2.0 * 9f64.ln(), true, 2.0, 0.0)])
                .expect("two");
        assert!((b.magnitude_n - 1.1).abs() < 1e-12, "{}", b.magnitude_n);
    }
}
