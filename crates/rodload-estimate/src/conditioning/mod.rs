//! Ill-conditioning and uncertainty of a fit, from its exact Jacobian at the solution.
//!
//! The fit's unknowns after gauge fixing are the globals g (p0, θx, θy, load parameters q;
//! n0, m0 are eliminated by the tip constraints, eq. 5) and the arc-length offsets α. Each free
//! α_i moves point i along a_i = ∂r_i/∂α_i only, so eliminating it (the Schur complement) projects
//! point i's rows normal to a_i:
//!
//! ```text
//! J̃_i = (I − â_i â_iᵀ) J_i,     r̃_i = (I − â_i â_iᵀ) r_i        (J: ∂r/∂g on the constraint manifold)
//! ```
//! The singular values of J̃ with unit-norm columns measure the conditioning in units-free form;
//! the condition number is their ratio and the numerical rank counts those above
//! `max(m, n) ε s_max`. With D = diag(column norms of [J̃; W]) (W: the Fourier penalty rows, if
//! any) the same for [J̃; W] D⁻¹ gives the conditioning of the regularised problem.
//!
//! Uncertainty: the Gauss–Newton (sandwich) covariance of the penalised linearised estimator,
//! with A = [J̃; W] D⁻¹ = U S Vᵀ and U_d the data rows of U,
//!
//! ```text
//! Cov(g) = σ̂² D⁻¹ V S⁻¹ (U_dᵀ U_d) S⁻¹ Vᵀ D⁻¹,   edf = ‖U_d‖²_F (the hat matrix's trace),
//! σ̂² = RSS / (n_eff − edf),   n_eff = 3 N_p − #free α,   GCV = n_eff RSS / (n_eff − edf)²
//! ```
//! (without a penalty U_dᵀU_d = I and Cov = σ̂² (J̃ᵀJ̃)⁻¹). Directions with s < rank tolerance are
//! dropped (pseudo-inverse). Derived quantities get 1-σ uncertainties by first-order propagation
//! sd(h) = √(∇hᵀ Cov ∇h): for point forces σ_k(β_k) and |c_k|; for the resultant |n0| via
//! ∂z/∂g (implicit function theorem); for Fourier peaks the implicit derivative of the peak
//! condition d|f|²/ds = 0 and the lobe integral with the frames R(s) held at the estimate.
//!
//! Bias of a penalised fit (docs/model-selection.md, "The bias of the Fourier base force"): the fit
//! minimises ½|r̃(g)|² + ½|p(g)|² (p: the penalty rows), so linearising r̃ and p about the true
//! g₀ gives H (ĝ − g₀) ≈ J̃ᵀε − Wᵀp(g₀) with H = J̃ᵀJ̃ + WᵀW = D AᵀA D, i.e. the first-order bias
//!
//! ```text
//! b(g₀) = −H⁻¹ Wᵀp(g₀)                                                          (B1)
//! b̂ = −H⁻¹ Wᵀp(ĝ − b̂₁),   b̂₁ = −H⁻¹ Wᵀp(ĝ)                                     (B2)
//! ```
//! The plug-in b̂₁ sees the already shrunk ĝ: for a linear penalty (p = W g: the roughness and
//! the clamp prior) with S = H⁻¹WᵀW, E ĝ = (I − S) g₀ and E b̂₁ = (I − S) b; the one deflated
//! step (B2) gives E b̂ = (I − S²) b. Directions that the penalty holds almost alone (S ≈ 1)
//! keep their bias unseen: the data do not determine them. For the smoothed L1 term Wᵀp is its
//! subgradient, λ/2 along f where |f| ≫ ε, and (B1) is the lasso's first-order bias. The
//! bias of a derived quantity is ∇hᵀ b̂.
//!
//! The same linearisation gives the estimator's sensitivity to the noise with the penalty's
//! exact Hessian H_e = J̃ᵀJ̃ + ∇²(½|p|²), not its Gauss–Newton part WᵀW:
//!
//! ```text
//! Cov_e(g) = σ̂² H_e⁻¹ J̃ᵀJ̃ H_e⁻¹                                                (V1)
//! ```
//! The two agree for the quadratic penalties (roughness, clamp prior); for the smoothed L1
//! term WᵀW has a radial curvature λΔs/(4|f|) (and twice the tangential one) where ψ has
//! about none, so the Gauss–Newton sandwich understates the variance of a sparse fit (by
//! 1.1–1.5 × on the stress and paper cases). σ_total = (σ_e² + (∇hᵀ b̂)²)^½ bounds the RMS
//! error; `resultant_sd_n` keeps its meaning (the Gauss–Newton sandwich).

mod covariance;
mod report;
mod sandwich;
mod tension;

use nalgebra::{DMatrix, DVector};

use self::covariance::{Reduced, covariance_of, full_rank_inverse, reduce, sorted_singular_values};
use self::sandwich::exact_covariance;
use super::layout::ParamLayout;
use super::problem::{Evaluation, FitParams, FitProblem, FourierWeights};

pub use self::covariance::Covariance;

pub use self::report::held_sd;
pub use self::report::{
    FitUncertainty, SdOf, dirac_loads, fourier_peaks, fourier_peaks_biased, resultant_bias_n, resultant_sd_n,
};
pub use self::sandwich::{CorrelatedSandwich, ExactCovariance, sparse_hessian_correction};
pub use self::tension::{LoadCorrelation, TensionScale, tension_scale};

/// The largest reported condition number, 1/ε: a matrix at it is numerically singular.
pub const MAX_CONDITION: f64 = 1.0 / f64::EPSILON;

/// The conditioning of one fit and the covariance of its globals.
#[derive(Debug, Clone)]
pub struct Conditioning {
    /// Singular values of the reduced data Jacobian J̃ with unit-norm columns, largest first.
    pub singular_values: Vec<f64>,
    /// s_max / s_min of the column-normalised J̃, capped at [`MAX_CONDITION`].
    pub condition_number: f64,
    /// The same for the penalised system [J̃; W] D⁻¹ (equal to `condition_number` without a
    /// penalty, up to the column scaling).
    pub condition_number_regularized: f64,
    /// Singular values of the column-normalised J̃ above `rank_tolerance`.
    pub rank: usize,
    /// max(m, n) ε s_max.
    pub rank_tolerance: f64,
    /// Number of global unknowns (columns).
    pub parameters: usize,
    /// Effective number of parameters: trace of the hat matrix.
    pub effective_parameters: f64,
    /// σ̂: noise sd per coordinate estimated from the residuals \[m\].
    pub noise_sd_m: f64,
    /// Generalised cross-validation score n_eff RSS / (n_eff − edf)² \[m²\].
    pub gcv_m2: f64,
    /// Covariance of the globals (layout order).
    pub covariance: DMatrix<f64>,
    /// First-order bias of the globals from the penalties, b̂ of (B2) (None without a penalty).
    pub penalty_bias: Option<DVector<f64>>,
    /// The covariance of the globals by (V1), with the penalty's exact Hessian (None without a
    /// penalty).
    pub covariance_exact: Option<ExactCovariance>,
    /// A penalised fit's covariance in factored form, for H⁻¹ = (AᵀA)⁻¹ with the penalty rows
    /// in A (None without a penalty, where H⁻¹ = C/σ̂²): the bread of [`CorrelatedSandwich`],
    /// formed only when the residuals are correlated.
    pub penalised: Option<Covariance>,
}

impl Conditioning {
    /// 1-σ uncertainty of a quantity with gradient `grad` with respect to the globals.
    pub fn sd(&self, grad: &DVector<f64>) -> f64 {
        sd(&self.covariance, grad)
    }

    /// First-order penalty bias ∇hᵀ b̂ of a quantity with gradient `grad` (None without a penalty).
    pub fn bias(&self, grad: &DVector<f64>) -> Option<f64> {
        self.penalty_bias.as_ref().map(|b| grad.dot(b))
    }
}

/// (σ_e² + Σ b²)^½: a total 1-σ, the bound of the RMS error from the variance part σ_e and the
/// biases (absent ones count as 0).
pub fn total_sd(variance_sd: f64, biases: &[Option<f64>]) -> f64 {
    let b2: f64 = biases.iter().map(|b| b.unwrap_or(0.0).powi(2)).sum();
    (variance_sd * variance_sd + b2).sqrt()
}

/// √(gᵀ C g), the 1-σ of a quantity with gradient g under the covariance C.
fn sd(covariance: &DMatrix<f64>, grad: &DVector<f64>) -> f64 {
    grad.dot(&(covariance * grad)).max(0.0).sqrt()
}

/// An estimated load with its 1-σ uncertainties.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadUncertainty {
    /// Location \[m\].
    pub s_m: f64,
    /// 1-σ of the location \[m\] (None where first-order propagation does not apply, e.g. a
    /// Fourier peak at an end of the rod).
    pub s_sd_m: Option<f64>,
    /// Magnitude \[N\].
    pub magnitude_n: f64,
    /// 1-σ of the magnitude \[N\].
    pub magnitude_sd_n: f64,
    /// First-order penalty bias of the magnitude \[N\] (None without a penalty; module docs).
    pub magnitude_bias_n: Option<f64>,
    /// 1-σ of the magnitude by (V1) \[N\] (None without a penalty).
    pub magnitude_sd_exact_n: Option<f64>,
}

impl LoadUncertainty {
    /// (σ_e² + b²)^½ of the magnitude \[N\] (σ_e of (V1), σ where it is not known).
    pub fn magnitude_sd_total_n(&self) -> f64 {
        total_sd(self.magnitude_sd_exact_n.unwrap_or(self.magnitude_sd_n), &[self.magnitude_bias_n])
    }
}

/// The covariance of the globals at an evaluation that carries its Jacobian (as in [`analyse`],
/// without the conditioning numbers).
pub fn covariance(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &FitParams,
    ev: &Evaluation,
) -> Option<Covariance> {
    let red = reduce(problem, layout, weights, params, ev)?;
    let r = super::solver::upper_factor(&red.a);
    let rinv = full_rank_inverse(&red, &r, None);
    covariance_of(&red, rinv)
}

/// Whether [`analyse`] computes the conditioning numbers: the singular values, condition
/// numbers and rank of [`Conditioning`] (one more QR and two SVDs, about a third of a Fourier
/// fit's covariance). Only a reported fit needs them; a candidate of a selection, a step of the
/// count rule or a tracked frame does not ([`Conditioning::fill_numbers`] adds them later).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Numbers {
    /// Computed.
    Compute,
    /// Left out: `singular_values` empty, the condition numbers and `rank_tolerance` NaN,
    /// `rank` 0. The covariance and everything else are the same.
    Skip,
}

/// Conditioning and covariance at an evaluation that carries its Jacobian.
pub fn analyse(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &FitParams,
    ev: &Evaluation,
) -> Option<Conditioning> {
    let red = reduce(problem, layout, weights, params, ev)?;
    analyse_reduced(problem, layout, weights, params, &red, Numbers::Compute)
}

/// The singular values of the column-normalised J̃ and the conditioning numbers of
/// [`Conditioning`] from them and from `s_all`, those of R (R of the QR of A).
struct ConditionNumbers {
    singular_values: Vec<f64>,
    condition_number: f64,
    condition_number_regularized: f64,
    rank: usize,
    rank_tolerance: f64,
}

impl ConditionNumbers {
    fn of(red: &Reduced, s_all: &[f64]) -> Self {
        let ng = red.jr.ncols();
        // The data-only conditioning uses its own column norms (a column that only the penalty
        // sees must not look rank-deficient because of the penalty's scale).
        let mut data = red.jr.clone();
        for j in 0..ng {
            let nrm = data.column(j).norm();
            if nrm > 0.0 {
                data.column_mut(j).scale_mut(1.0 / nrm);
            }
        }
        // Tall matrices: QR first, then the SVD of the small triangular factor (same singular
        // values; A = Q R, R = U_r S Vᵀ gives A = (Q U_r) S Vᵀ).
        let sv = sorted_singular_values(super::solver::upper_factor(&data));
        let smax = sv.first().copied().unwrap_or(0.0);
        let rank_tolerance = red.observations.max(ng) as f64 * f64::EPSILON * smax;
        let rank = sv.iter().filter(|&&s| s > rank_tolerance).count();
        // Capped at 1/ε: beyond it the matrix is singular in double precision.
        let ratio = |v: &[f64]| {
            let lo = v.last().copied().unwrap_or(0.0);
            let hi = v.first().copied().unwrap_or(0.0);
            if lo * MAX_CONDITION > hi { hi / lo } else { MAX_CONDITION }
        };
        Self {
            condition_number: ratio(&sv),
            condition_number_regularized: ratio(s_all),
            singular_values: sv,
            rank,
            rank_tolerance,
        }
    }

    /// The placeholders of [`Numbers::Skip`].
    fn skipped() -> Self {
        Self {
            singular_values: Vec::new(),
            condition_number: f64::NAN,
            condition_number_regularized: f64::NAN,
            rank: 0,
            rank_tolerance: f64::NAN,
        }
    }
}

impl Conditioning {
    /// Whether the conditioning numbers were left out ([`Numbers::Skip`]).
    pub fn numbers_skipped(&self) -> bool {
        self.rank_tolerance.is_nan()
    }

    /// Compute the conditioning numbers left out by [`Numbers::Skip`], at the evaluation `ev`
    /// this conditioning was analysed at (no-op when they are there). The same numbers as
    /// [`analyse`] gives.
    pub fn fill_numbers(
        &mut self,
        problem: &FitProblem,
        layout: &ParamLayout,
        weights: &FourierWeights,
        params: &FitParams,
        ev: &Evaluation,
    ) {
        if !self.numbers_skipped() {
            return;
        }
        let Some(red) = reduce(problem, layout, weights, params, ev) else { return };
        let s_all = sorted_singular_values(super::solver::upper_factor(&red.a));
        self.set_numbers(ConditionNumbers::of(&red, &s_all));
    }

    fn set_numbers(&mut self, n: ConditionNumbers) {
        self.singular_values = n.singular_values;
        self.condition_number = n.condition_number;
        self.condition_number_regularized = n.condition_number_regularized;
        self.rank = n.rank;
        self.rank_tolerance = n.rank_tolerance;
    }
}

/// [`analyse`] of an already reduced system, with or without the conditioning numbers.
fn analyse_reduced(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &FitParams,
    red: &Reduced,
    numbers: Numbers,
) -> Option<Conditioning> {
    let r = super::solver::upper_factor(&red.a);
    // Full rank decided from R's singular values when they are computed anyway, else from
    // norm bounds of R and R⁻¹ (the same decision: [`full_rank_inverse`]).
    let (numbers, rinv) = match numbers {
        Numbers::Compute => {
            let s_all = sorted_singular_values(r.clone());
            (ConditionNumbers::of(red, &s_all), full_rank_inverse(red, &r, Some(&s_all)))
        }
        Numbers::Skip => (ConditionNumbers::skipped(), full_rank_inverse(red, &r, None)),
    };
    let cov = covariance_of(red, rinv)?;
    let penalty_bias =
        red.penalty_gradient.as_ref().and_then(|wtp| penalty_bias(problem, layout, weights, params, &cov, wtp));
    let covariance_exact = exact_covariance(problem, layout, weights, params, red, &r, cov.noise_var);
    let ConditionNumbers { singular_values, condition_number, condition_number_regularized, rank, rank_tolerance } =
        numbers;
    Some(Conditioning {
        singular_values,
        condition_number,
        condition_number_regularized,
        rank,
        rank_tolerance,
        parameters: red.jr.ncols(),
        effective_parameters: cov.effective_parameters,
        noise_sd_m: cov.noise_sd_m,
        gcv_m2: cov.gcv_m2,
        covariance: cov.matrix(),
        penalty_bias,
        covariance_exact,
        penalised: (red.a.nrows() > red.jr.nrows()).then_some(cov),
    })
}

/// The deflated first-order penalty bias b̂ of the globals, (B2) of the module docs, from
/// `wtp` = Wᵀp(ĝ) and the covariance's factor of H; None if it is not finite.
fn penalty_bias(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &FitParams,
    cov: &Covariance,
    wtp: &DVector<f64>,
) -> Option<DVector<f64>> {
    let model = problem.penalty_model(layout, weights)?;
    let b1 = -cov.solve_hessian(wtp);
    // Wᵀp at ĝ − b̂₁, the first estimate of g₀ (cost_gradient gives 2 Wᵀp).
    let (_, grad) = model.cost_gradient(&(&params.globals - &b1));
    let b = cov.solve_hessian(&grad) * -0.5;
    b.iter().all(|x| x.is_finite()).then_some(b)
}
