//! The Fourier-series estimator (paper eq. 7): a smooth follower load of order N, with
//! optional sparsity and roughness penalties (see [`crate::estimate::problem::FourierPenalty`]).
//!
//! Reporting as in the paper: load locations are the highest peaks of |f(s)|; each peak's
//! magnitude is the integral of f over its lobe (from the minimum of |f| before it to the one
//! after it); the integral over the whole rod is the resultant (= the base force for a free tip).

use nalgebra::{DVector, Matrix3, Vector3};

use super::layout::{ModelKind, ParamLayout};
use super::problem::{FitParams, FitProblem, FourierWeights};
use super::solver::{self, FitReport, LmOptions};
use crate::error::EstimateError;
use crate::rod;

/// A peak of the estimated distribution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Arc length of the maximum of |f| \[m\].
    pub s_m: f64,
    /// |f| there [N/m].
    pub peak_n_per_m: f64,
    /// The lobe around it \[m\].
    pub lobe_m: (f64, f64),
    /// The lobe's first and last samples in [`FourierFit::distribution`].
    pub lobe_samples: (usize, usize),
    /// ∫ f ds over the lobe, global frame \[N\].
    pub force_n: Vector3<f64>,
}

/// A fitted Fourier model.
#[derive(Debug, Clone)]
pub struct FourierFit {
    /// Layout of the parameters.
    pub layout: ParamLayout,
    /// The solution.
    pub params: FitParams,
    /// Solver report.
    pub report: FitReport,
    /// f(s) in the global frame on a uniform grid: (s \[m\], f [N/m]).
    pub distribution: Vec<(f64, Vector3<f64>)>,
    /// The material frames R(s) of the fitted rod at the samples of `distribution`.
    pub frames: Vec<Matrix3<f64>>,
    /// Peaks, highest first.
    pub peaks: Vec<Peak>,
    /// ∫ f ds over the rod \[N\].
    pub resultant_n: Vector3<f64>,
    /// Lobes pruned by [`crate::prune::fit_pruned`] before this fit (0: none, or a plain fit).
    pub pruned_lobes: usize,
    /// The penalty weights it was fitted with (the pruned lobes' multipliers included).
    pub weights: FourierWeights,
}

impl FourierFit {
    /// RMS shape error \[m\].
    pub fn rms_m(&self) -> f64 {
        self.report.evaluation.rms_m()
    }
}

/// A fit with the sparsity penalty stops when an accepted step lowers the penalised cost by
/// less than this many χ² units σ̂² (σ̂ the noise RMS): a relative decrease of
/// κ / (3 N_p) of a cost at its expected 3 N_p σ̂² (1.2e-4 at 134 points).
///
/// The smoothed L1 term leaves a long tail of steps that each lower the cost by about 0.01
/// χ² units: on Table I test 6 the last 23 of 33 iterations lowered it by 0.23 units in all,
/// so the estimate stopped here is well inside its own standard error (Δχ² = 1). Against the
/// earlier relative tolerance of 1e-6 (0.0004 units), on the paper's single loads (5 seeds)
/// the mean location error moved from 3.06 to 3.58 mm and the magnitude error from 7.5% to
/// 7.0%, on the tuning set's from 8.7 to 5.2 mm and 14.1% to 14.0%; the iterations halved.
pub const SPARSE_CHI2_TOLERANCE: f64 = 0.05;

/// The relative cost tolerance of [`SPARSE_CHI2_TOLERANCE`] for `points` observed points.
pub fn sparse_cost_tolerance(points: usize) -> f64 {
    super::selection::chi2_cost_tolerance(SPARSE_CHI2_TOLERANCE, points)
}

/// Samples of the distribution.
const SAMPLES: usize = 401;

/// The default Fourier order for a problem: [`crate::FOURIER_ORDER`] (the paper's 21), lowered
/// to the highest order the observed points support ([`crate::estimate::layout::max_fourier_order`];
/// 0 when they support none, which the fit refuses with its reason).
pub fn default_order(problem: &FitProblem) -> usize {
    default_order_for(problem.observed.len(), problem.fixed_unknowns())
}

/// [`default_order`] for `points` observed points and `base_len` base parameters.
pub fn default_order_for(points: usize, base_len: usize) -> usize {
    crate::FOURIER_ORDER.min(crate::estimate::layout::max_fourier_order(points, base_len))
}

/// Fit a Fourier series of order `order` with the penalty `weights` from zero load and the
/// nominal base pose.
pub fn fit(
    problem: &FitProblem,
    weights: &FourierWeights,
    order: usize,
    opts: &LmOptions,
) -> Result<FourierFit, EstimateError> {
    let (layout, params) = start(problem, order)?;
    fit_from(problem, weights, layout, params, None, opts)
}

/// The layout of order `order` and the start of a fit: zero load, the nominal base pose.
pub(crate) fn start(problem: &FitProblem, order: usize) -> Result<(ParamLayout, FitParams), EstimateError> {
    let np = problem.observed.len();
    let base = problem.fixed_unknowns();
    let max = crate::estimate::layout::max_fourier_order(np, base);
    let bad = |reason: String| EstimateError::BadOption { name: "terms", value: order.to_string(), reason };
    if max == 0 {
        return Err(bad(format!(
            "{np} observed points are too few for any Fourier fit ({} unknowns at N = 1)",
            base + 6
        )));
    }
    if order == 0 || order > crate::rod::loads::MAX_FOURIER_ORDER {
        return Err(bad(format!("the Fourier order must lie in 1..={}", crate::rod::loads::MAX_FOURIER_ORDER)));
    }
    let layout = problem.layout(ModelKind::Fourier { order });
    if order > max {
        return Err(EstimateError::TooLarge {
            name: "terms",
            value: order,
            max,
            reason: format!(
                "order {order} has {} unknowns but {np} observed points support at most {} (N ≤ {max})",
                layout.globals_len(),
                crate::estimate::layout::max_globals(np)
            ),
        });
    }
    let mut g = DVector::zeros(layout.globals_len());
    problem.set_base_start(&layout, &mut g);
    Ok((layout, FitParams { globals: g, alpha: DVector::zeros(problem.observed.len()) }))
}

/// Fit from `params`, with `start` the report of an earlier solve that ended there when known
/// ([`solver::resume`]).
pub(crate) fn fit_from(
    problem: &FitProblem,
    weights: &FourierWeights,
    layout: ParamLayout,
    mut params: FitParams,
    start: Option<FitReport>,
    opts: &LmOptions,
) -> Result<FourierFit, EstimateError> {
    let opts = fourier_options(problem, weights, opts);
    let report = match start {
        Some(report) => solver::resume(problem, &layout, weights, &mut params, report, &opts)?,
        None => solver::solve(problem, &layout, weights, &mut params, &opts)?,
    };
    FourierFit::from_solution(problem, weights.clone(), layout, params, report)
}

/// [`fit_from`] `params` with `ev` their evaluation with the Jacobian (computed for other
/// points at the same comparison arc lengths, the residuals replaced: [`solver::solve_from`]).
pub(crate) fn fit_from_evaluation(
    problem: &FitProblem,
    weights: &FourierWeights,
    layout: ParamLayout,
    mut params: FitParams,
    ev: crate::problem::Evaluation,
    opts: &LmOptions,
) -> Result<FourierFit, EstimateError> {
    let opts = fourier_options(problem, weights, opts);
    let report = solver::solve_from(problem, &layout, weights, &mut params, ev, &opts)?;
    FourierFit::from_solution(problem, weights.clone(), layout, params, report)
}

impl FourierFit {
    /// The fit of a solved Fourier problem: its distribution, peaks and resultant at `params`
    /// (the solution `report` reached).
    pub fn from_solution(
        problem: &FitProblem,
        weights: FourierWeights,
        layout: ParamLayout,
        params: FitParams,
        report: FitReport,
    ) -> Result<Self, EstimateError> {
        let Described { distribution, frames, peaks, resultant_n } =
            describe(problem, &layout, &params, &report.evaluation.z)?;
        Ok(Self { layout, params, report, distribution, frames, peaks, resultant_n, pruned_lobes: 0, weights })
    }
}

/// The solver options of a Fourier fit: the Jacobian held and the held model minimised
/// ([`solver::Acceleration::HeldModel`]), and the χ² stopping rule with the sparsity penalty.
fn fourier_options(problem: &FitProblem, weights: &FourierWeights, opts: &LmOptions) -> LmOptions {
    let mut opts = *opts;
    opts.acceleration = solver::Acceleration::HeldModel;
    if weights.sparsity > 0.0 {
        opts.cost_tolerance = opts.cost_tolerance.max(sparse_cost_tolerance(problem.observed.len()));
    }
    opts
}

/// `fit` with the step [`LmOptions::defer_last_step`] left in its report taken: the fit as it
/// would have ended without that option.
pub(crate) fn finished(problem: &FitProblem, fit: FourierFit, opts: &LmOptions) -> Result<FourierFit, EstimateError> {
    if fit.report.last_step.is_none() {
        return Ok(fit);
    }
    let FourierFit { layout, mut params, mut report, weights, .. } = fit;
    solver::take_last_step(problem, &layout, &mut params, &mut report, &fourier_options(problem, &weights, opts))?;
    FourierFit::from_solution(problem, weights, layout, params, report)
}

/// What [`describe`] finds.
struct Described {
    distribution: Vec<(f64, Vector3<f64>)>,
    frames: Vec<Matrix3<f64>>,
    peaks: Vec<Peak>,
    resultant_n: Vector3<f64>,
}

/// The trapezoid weights \[m\] of the uniform samples `a..=b` of spacing `h` \[m\]: ∫_{s_a}^{s_b} g ds
/// ≈ Σ w_i g(s_i), as used for the lobe integrals of [`Peak::force_n`] (empty for a = b).
pub fn lobe_weights(a: usize, b: usize, h: f64) -> impl Iterator<Item = (usize, f64)> {
    (a..=b).filter(move |_| b > a).map(move |i| (i, if i == a || i == b { 0.5 * h } else { h }))
}

/// Sample f(s) = R(s) (f_x, f_y, 0) on the fitted shape; find peaks and lobes.
fn describe(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
    z: &rod::shooting::Vec6,
) -> Result<Described, EstimateError> {
    let l = problem.rod.length_m;
    let loads = problem.loads(layout, &params.globals)?;
    let y0 = problem.initial_state(layout, &params.globals, z);
    let s: Vec<f64> = (0..SAMPLES).map(|i| l * i as f64 / (SAMPLES - 1) as f64).collect();
    let states = rod::shooting::sample(&problem.rod, &loads, problem.method, &y0, &s)?;
    let series = loads.series().expect("the Fourier model carries a series");
    let distribution: Vec<(f64, Vector3<f64>)> = states
        .iter()
        .map(|st| {
            let (fx, fy) = series.value(st.s_m);
            (st.s_m, st.r * Vector3::new(fx, fy, 0.0))
        })
        .collect();
    let mag: Vec<f64> = distribution.iter().map(|(_, f)| f.norm()).collect();
    let h = l / (SAMPLES - 1) as f64;
    let integrate = |a: usize, b: usize| -> Vector3<f64> {
        lobe_weights(a, b, h).map(|(i, w)| w * distribution[i].1).sum::<Vector3<f64>>()
    };
    let resultant_n = integrate(0, SAMPLES - 1);
    let mut peaks = Vec::new();
    for i in 0..SAMPLES {
        let left = i == 0 || mag[i] > mag[i - 1];
        let right = i + 1 == SAMPLES || mag[i] >= mag[i + 1];
        if !(left && right) {
            continue;
        }
        let mut a = i;
        while a > 0 && mag[a - 1] <= mag[a] {
            a -= 1;
        }
        let mut b = i;
        while b + 1 < SAMPLES && mag[b + 1] <= mag[b] {
            b += 1;
        }
        peaks.push(Peak {
            s_m: s[i],
            peak_n_per_m: mag[i],
            lobe_m: (s[a], s[b]),
            lobe_samples: (a, b),
            force_n: integrate(a, b),
        });
    }
    peaks.sort_by(|x, y| y.peak_n_per_m.total_cmp(&x.peak_n_per_m));
    let frames = states.iter().map(|st| st.r).collect();
    Ok(Described { distribution, frames, peaks, resultant_n })
}
