//! Levenberg–Marquardt for the fit, with the arc-length offsets α eliminated exactly.
//!
//! Each α_i moves only point i, along t_i = p'(s_i); the solver steps s_i = s_i* + (h/2) sin α_i
//! itself (see `bounded_step`), so the damped Gauss–Newton system separates: with Marquardt
//! scaling (damping μ · diag JᵀJ), the s_i step is `δs_i = −t_iᵀ(r_i + J_i δg) / (|t_i|²(1 + μ))`,
//! and the global step δg solves the least squares problem
//!
//! ```text
//! min ‖ W_i^½ (r_i + J_i δg) ‖² + μ ‖D δg‖²,    W_i^½ = I − (1 − √(μ/(1+μ))) t̂_i t̂_iᵀ
//! ```
//! by Householder QR of the stacked (3N_p + n_g) × n_g matrix, never forming JᵀJ. With μ → 0 it
//! is the exact Gauss–Newton step of the full problem.

use nalgebra::{DMatrix, DVector};

use super::layout::ParamLayout;
use super::problem::{Evaluation, FitParams, FitProblem};
use crate::error::SolveError;

/// Why the solver stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    /// The relative decrease of the cost fell below the tolerance.
    CostConverged,
    /// The step became negligible relative to the parameters.
    StepConverged,
    /// The scaled gradient vanished.
    GradientConverged,
    /// The iteration limit was reached.
    MaxIterations,
    /// No step reduced the cost even with heavy damping.
    NoProgress,
}

impl Termination {
    /// Whether this counts as converged.
    pub fn converged(self) -> bool {
        matches!(self, Self::CostConverged | Self::StepConverged | Self::GradientConverged)
    }
}

/// Settings of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmOptions {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction, or when the
    /// damping has grown past 1e4 (the step is then a vanishing gradient step).
    pub cost_tolerance: f64,
    /// Initial damping μ.
    pub initial_damping: f64,
    /// Use forward finite differences instead of the exact Jacobian (for comparison only).
    pub finite_differences: bool,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self { max_iterations: 100, cost_tolerance: 1e-9, initial_damping: 1e-3, finite_differences: false }
    }
}

/// Outcome of a solve.
#[derive(Debug, Clone)]
pub struct FitReport {
    /// Why it stopped.
    pub termination: Termination,
    /// Accepted plus rejected steps.
    pub iterations: usize,
    /// Model evaluations (each one shooting solve and integration).
    pub evaluations: usize,
    /// The last accepted evaluation.
    pub evaluation: Evaluation,
}

/// Smallest factor by which one accepted step lowers μ (Nielsen's rule uses 1/3). A gain ratio
/// ρ ≈ 1 says the linear model predicts the decrease exactly; the fits are close to linear
/// there (the Fourier model is linear in its coefficients), and with 1/3 the damping needed
/// about ten such steps to fall from μ₀ = 1e-3 to where the step is Gauss–Newton's.
const MIN_DAMPING_FACTOR: f64 = 1.0 / 30.0;

/// Penalty rows at the current parameters, if the problem has them.
type Penalty = Option<(DVector<f64>, DMatrix<f64>)>;

/// Σ|r_i|² plus the penalty |p|².
fn objective(ev: &Evaluation, penalty: &Penalty) -> f64 {
    ev.sum_squares() + penalty.as_ref().map_or(0.0, |(p, _)| p.norm_squared())
}

/// One damped step (δg, δs) for damping μ; only the points marked in `free` move.
fn step(ev: &Evaluation, penalty: &Penalty, mu: f64, free: &[bool]) -> Option<(DVector<f64>, DVector<f64>)> {
    let jac = ev.jacobian.as_ref()?;
    let np = ev.residuals.len();
    let ng = jac.ncols();
    let npen = penalty.as_ref().map_or(0, |(p, _)| p.len());
    let scale: Vec<f64> = (0..ng)
        .map(|j| {
            let pen = penalty.as_ref().map_or(0.0, |(_, w)| w.column(j).norm_squared());
            (jac.column(j).norm_squared() + pen).sqrt()
        })
        .collect();
    let smax = scale.iter().copied().fold(0.0, f64::max).max(1e-300);
    let keep = 1.0 - (mu / (1.0 + mu)).sqrt();
    let mut a = DMatrix::zeros(3 * np + npen + ng, ng);
    let mut b = DVector::zeros(3 * np + npen + ng);
    for i in 0..np {
        let ti = ev.rates[i];
        let ahat = if free[i] && ti.norm_squared() > 0.0 { ti.normalize() } else { ti * 0.0 };
        let block = jac.rows(3 * i, 3);
        // W^½ x = x − keep · â (âᵀ x)
        let proj_j = ahat.transpose() * block;
        let proj_r = ahat.dot(&ev.residuals[i]);
        for c in 0..3 {
            for j in 0..ng {
                a[(3 * i + c, j)] = block[(c, j)] - keep * ahat[c] * proj_j[j];
            }
            b[3 * i + c] = -(ev.residuals[i][c] - keep * ahat[c] * proj_r);
        }
    }
    if let Some((p, w)) = penalty {
        a.rows_mut(3 * np, npen).copy_from(w);
        b.rows_mut(3 * np, npen).copy_from(&(-p));
    }
    for j in 0..ng {
        a[(3 * np + npen + j, j)] = mu.sqrt() * scale[j].max(1e-9 * smax);
    }
    let qr = a.qr();
    let mut rhs = b;
    qr.q_tr_mul(&mut rhs);
    let r = qr.r();
    let dg = r.solve_upper_triangular(&rhs.rows(0, ng).into_owned())?;
    let jdg = jac * &dg;
    let mut ds = DVector::zeros(np);
    for i in (0..np).filter(|&i| free[i]) {
        let ti = ev.rates[i];
        let t2 = ti.norm_squared();
        if t2 > 0.0 {
            let ri = ev.residuals[i] + jdg.fixed_rows::<3>(3 * i);
            ds[i] = -ti.dot(&ri) / (t2 * (1.0 + mu));
        }
    }
    Some((dg, ds))
}

/// A trial step: δg, the projected arc-length steps δs_i and the new offsets α_i.
struct Step {
    dg: DVector<f64>,
    ds: DVector<f64>,
    alpha: DVector<f64>,
}

/// The damped step with the offsets moved in s rather than α, inside the box
/// s_i ∈ [max(0, s_i* − h/2), min(L, s_i* + h/2)] (the range of s_i* + (h/2) sin α_i within the
/// rod), treated as an active set: a point on a bound whose step points outwards is held there
/// and the step recomputed; a point that crosses a bound from inside stops on it. The new α_i =
/// asin((s_i − s_i*)/(h/2)).
///
/// Stepping in s is the same Gauss–Newton step (δs_i = (ds_i/dα_i) δα_i to first order) without
/// the blow-up of δα_i where ds_i/dα_i → 0, and the active set keeps the linear model honest:
/// without it the model keeps promising the decrease of pushing the last point past L, the gain
/// ratio stalls and the damping climbs.
fn bounded_step(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
    ev: &Evaluation,
    penalty: &Penalty,
    mu: f64,
) -> Option<Step> {
    let l = problem.rod.length_m;
    let h = problem.observed.spacing_m(l);
    let nominal = problem.observed.nominal_s_m(l);
    let np = layout.points;
    let s_now: Vec<f64> = (0..np).map(|i| super::layout::s_of_alpha(nominal[i], params.alpha[i], h, l).0).collect();
    let bounds: Vec<(f64, f64)> = nominal.iter().map(|&s| ((s - 0.5 * h).max(0.0), (s + 0.5 * h).min(l))).collect();
    let mut free: Vec<bool> = (0..np).map(|i| layout.free_alpha().contains(&i)).collect();
    let eps = 1e-12 * h;
    loop {
        let (dg, mut ds) = step(ev, penalty, mu, &free)?;
        let mut changed = false;
        for i in 0..np {
            if !free[i] {
                continue;
            }
            let (lo, hi) = bounds[i];
            if (ds[i] > 0.0 && s_now[i] >= hi - eps) || (ds[i] < 0.0 && s_now[i] <= lo + eps) {
                free[i] = false;
                changed = true;
            }
            ds[i] = (s_now[i] + ds[i]).clamp(lo, hi) - s_now[i];
        }
        if changed {
            continue;
        }
        let mut alpha = params.alpha.clone();
        for i in (0..np).filter(|&i| free[i]) {
            alpha[i] = ((s_now[i] + ds[i] - nominal[i]) / (0.5 * h)).clamp(-1.0, 1.0).asin();
        }
        for i in (0..np).filter(|&i| !free[i]) {
            ds[i] = 0.0;
        }
        return Some(Step { dg, ds, alpha });
    }
}

/// An evaluation with the Jacobian, exact or by finite differences as `opts` says.
fn with_jacobian(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
    z: Option<crate::rod::shooting::Vec6>,
    opts: &LmOptions,
) -> Result<Evaluation, SolveError> {
    if opts.finite_differences {
        problem.evaluate_finite_differences(layout, params, z)
    } else {
        problem.evaluate(layout, params, z, true)
    }
}

/// Minimise ½ Σ|r_i|² from `params` (updated in place to the solution).
pub fn solve(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &mut FitParams,
    opts: &LmOptions,
) -> Result<FitReport, SolveError> {
    let mut ev = with_jacobian(problem, layout, params, None, opts)?;
    let mut evaluations = 1;
    let mut mu = opts.initial_damping;
    let mut nu = 2.0;
    let mut iterations = 0;
    let mut termination = Termination::MaxIterations;
    let mut rejected_in_a_row = 0;
    while iterations < opts.max_iterations {
        iterations += 1;
        let penalty = problem.penalty_rows(layout, &params.globals);
        let Some(Step { dg, ds, alpha }) = bounded_step(problem, layout, params, &ev, &penalty, mu) else {
            termination = Termination::NoProgress;
            break;
        };
        let trial = FitParams { globals: &params.globals + &dg, alpha };
        let cost = objective(&ev, &penalty);
        // Decrease predicted by the linearised model, for the gain ratio ρ.
        let jdg = ev.jacobian.as_ref().map(|j| j * &dg).unwrap_or_else(|| DVector::zeros(3 * ev.residuals.len()));
        let linear: f64 = (0..ev.residuals.len())
            .map(|i| (ev.residuals[i] + jdg.fixed_rows::<3>(3 * i) + ev.rates[i] * ds[i]).norm_squared())
            .sum();
        let linear_penalty = penalty.as_ref().map_or(0.0, |(p, w)| (p + w * &dg).norm_squared());
        let predicted = (cost - linear - linear_penalty).max(1e-300);
        // Trial without the Jacobian: rejected trials cost one plain integration.
        let outcome = problem.evaluate(layout, &trial, Some(ev.z), false);
        evaluations += 1;
        match outcome {
            Ok(new) if objective(&new, &problem.penalty_rows(layout, &trial.globals)) < cost => {
                let new_cost = objective(&new, &problem.penalty_rows(layout, &trial.globals));
                let decrease = (cost - new_cost) / cost.max(1e-300);
                let step_size = dg.norm() / (params.globals.norm() + 1e-12);
                *params = trial;
                ev = with_jacobian(problem, layout, params, Some(new.z), opts)?;
                evaluations += 1;
                // Nielsen's damping update (Madsen, Nielsen & Tingleff 2004, §3.2), with the
                // decrease per step bounded by MIN_DAMPING_FACTOR instead of 1/3.
                let rho = (cost - new_cost) / predicted;
                mu = (mu * MIN_DAMPING_FACTOR.max(1.0 - (2.0 * rho - 1.0).powi(3))).max(1e-12);
                nu = 2.0;
                rejected_in_a_row = 0;
                if decrease < opts.cost_tolerance {
                    termination = Termination::CostConverged;
                    break;
                }
                if step_size < 1e-12 && ds.amax() < 1e-12 * problem.observed.spacing_m(problem.rod.length_m) {
                    termination = Termination::StepConverged;
                    break;
                }
            }
            _ => {
                mu *= nu;
                nu *= 2.0;
                rejected_in_a_row += 1;
                if mu > 1e4 {
                    termination =
                        if rejected_in_a_row > 12 { Termination::NoProgress } else { Termination::CostConverged };
                    break;
                }
            }
        }
        // Gradient test: the global gradient Jᵀr relative to ‖J‖‖r‖.
        if let Some(j) = ev.jacobian.as_ref() {
            let r = DVector::from_iterator(3 * ev.residuals.len(), ev.residuals.iter().flat_map(|v| v.iter().copied()));
            let mut g = j.transpose() * &r;
            if let Some((p, w)) = problem.penalty_rows(layout, &params.globals) {
                g += w.transpose() * p;
            }
            if g.amax() <= 1e-12 * j.amax() * r.norm().max(1e-300) {
                termination = Termination::GradientConverged;
                break;
            }
        }
    }
    Ok(FitReport { termination, iterations, evaluations, evaluation: ev })
}
