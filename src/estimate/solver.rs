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
    /// Given up: still above [`LmOptions::abandon`]'s RMS after its iterations (an exploratory
    /// fit that cannot be accepted). Not converged.
    Abandoned,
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
    /// `(k, rms_m)`: stop after k iterations if the RMS is still above rms_m.
    pub abandon: Option<(usize, f64)>,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            cost_tolerance: 1e-9,
            initial_damping: 1e-3,
            finite_differences: false,
            abandon: None,
        }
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

impl FitReport {
    /// True when the termination counts as converged and the tip conditions hold to 1e-8 of
    /// `load_scale_n` [N] (the issue's criterion for the constraint residual).
    pub fn converged(&self, load_scale_n: f64) -> bool {
        self.termination.converged() && self.evaluation.constraint_n <= 1e-8 * load_scale_n.max(1e-12)
    }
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

/// Householder QR of a stacked least squares matrix `[A; D]`, A dense (m × n) and D diagonal
/// (n × n, below A), with the right-hand side carried as column n, so that Qᵀb comes out of
/// the factorisation and Q is never formed.
///
/// Below its diagonal, column j is nonzero only in rows j..m of A and in rows 0..=j of D (the
/// reflectors of earlier columns fill the D rows in from the left), so reflector j spans the
/// contiguous rows j..m + j + 1. Reflectors are applied to the trailing columns four at a
/// time, with each column staying in cache.
struct StackedQr {
    /// Rows of A.
    dense: usize,
    /// Columns n (plus the right-hand side).
    cols: usize,
    /// Column-major, (dense + cols) × (cols + 1).
    data: Vec<f64>,
}

impl StackedQr {
    fn zeros(dense: usize, cols: usize) -> Self {
        Self { dense, cols, data: vec![0.0; (dense + cols) * (cols + 1)] }
    }

    fn rows(&self) -> usize {
        self.dense + self.cols
    }

    #[inline]
    fn at(&mut self, i: usize, j: usize) -> &mut f64 {
        let m = self.rows();
        &mut self.data[j * m + i]
    }

    /// Rows spanned by reflector j.
    #[inline]
    fn span(&self, j: usize) -> std::ops::Range<usize> {
        j..self.dense + j + 1
    }

    /// Make column j's reflector: overwrite rows span(j) of column j with v (v₀ = 1) and
    /// return (τ, β) with H = I − τ v vᵀ and H x = β e₀.
    fn reflector(&mut self, j: usize) -> (f64, f64) {
        let m = self.rows();
        let range = self.span(j);
        let col = &mut self.data[j * m..(j + 1) * m][range];
        let alpha = col[0];
        let sigma = dot(&col[1..], &col[1..]);
        if sigma == 0.0 {
            col[0] = 1.0;
            return (0.0, alpha);
        }
        let norm = (alpha * alpha + sigma).sqrt();
        let beta = if alpha > 0.0 { -norm } else { norm };
        let tau = (beta - alpha) / beta;
        let inv = 1.0 / (alpha - beta);
        for x in &mut col[1..] {
            *x *= inv;
        }
        col[0] = 1.0;
        (tau, beta)
    }

    /// Apply reflectors `first..first + taus.len()` to column k.
    #[inline]
    fn apply(&mut self, first: usize, taus: &[f64], k: usize) {
        let m = self.rows();
        let (left, right) = self.data.split_at_mut(k * m);
        let target = &mut right[..m];
        for (r, &tau) in taus.iter().enumerate() {
            if tau == 0.0 {
                continue;
            }
            let j = first + r;
            let range = j..self.dense + j + 1;
            let v = &left[j * m..(j + 1) * m][range.clone()];
            let a = &mut target[range];
            let w = tau * dot(v, a);
            for (x, vi) in a.iter_mut().zip(v) {
                *x -= w * vi;
            }
        }
    }

    /// Least squares solution of `[A; D] x ≈ b`, or `None` if R is singular.
    fn solve(mut self) -> Option<DVector<f64>> {
        const BLOCK: usize = 4;
        let n = self.cols;
        let mut diag = vec![0.0; n];
        let mut first = 0;
        while first < n {
            let width = BLOCK.min(n - first);
            let mut taus = [0.0; BLOCK];
            for r in 0..width {
                let j = first + r;
                let (tau, beta) = self.reflector(j);
                taus[r] = tau;
                diag[j] = beta;
                for k in j + 1..first + width {
                    self.apply(j, &taus[r..r + 1], k);
                }
            }
            for k in first + width..=n {
                self.apply(first, &taus[..width], k);
            }
            first += width;
        }
        // Back substitution R x = (Qᵀ b)[0..n].
        let m = self.rows();
        let mut x = DVector::from_fn(n, |i, _| self.data[n * m + i]);
        for i in (0..n).rev() {
            if diag[i] == 0.0 {
                return None;
            }
            let xi = x[i] / diag[i];
            x[i] = xi;
            let col = &self.data[i * m..i * m + i];
            for (xk, r) in x.as_mut_slice()[..i].iter_mut().zip(col) {
                *xk -= r * xi;
            }
        }
        Some(x)
    }
}

/// Dot product with four partial sums.
#[inline]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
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
    // Penalty rows with a single nonzero (the roughness rows) merge with that column's damping
    // row: ‖ρ δ_j + p‖² + μ s_j² δ_j² = (d δ_j + ρ p / d)² + const with d² = ρ² + μ s_j².
    let mut diag_sq: Vec<f64> = (0..ng).map(|j| mu * scale[j].max(1e-9 * smax).powi(2)).collect();
    let mut diag_rhs = vec![0.0; ng];
    let mut dense_penalty = Vec::new();
    if let Some((p, w)) = penalty {
        for r in 0..npen {
            let row = w.row(r);
            let mut nonzero = (0..ng).filter(|&j| row[j] != 0.0);
            match (nonzero.next(), nonzero.next()) {
                (Some(j), None) => {
                    diag_sq[j] += row[j] * row[j];
                    diag_rhs[j] -= row[j] * p[r];
                }
                _ => dense_penalty.push(r),
            }
        }
    }
    let dense = 3 * np + dense_penalty.len();
    let mut qr = StackedQr::zeros(dense, ng);
    for (i, (&is_free, (ti, ri))) in free.iter().zip(ev.rates.iter().zip(&ev.residuals)).enumerate() {
        let ahat = if is_free && ti.norm_squared() > 0.0 { ti.normalize() } else { ti * 0.0 };
        let block = jac.rows(3 * i, 3);
        // W^½ x = x − keep · â (âᵀ x)
        let proj_j = ahat.transpose() * block;
        let proj_r = ahat.dot(ri);
        for c in 0..3 {
            for j in 0..ng {
                *qr.at(3 * i + c, j) = block[(c, j)] - keep * ahat[c] * proj_j[j];
            }
            *qr.at(3 * i + c, ng) = -(ri[c] - keep * ahat[c] * proj_r);
        }
    }
    if let Some((p, w)) = penalty {
        for (k, &r) in dense_penalty.iter().enumerate() {
            for j in 0..ng {
                *qr.at(3 * np + k, j) = w[(r, j)];
            }
            *qr.at(3 * np + k, ng) = -p[r];
        }
    }
    for j in 0..ng {
        let d = diag_sq[j].sqrt();
        *qr.at(dense + j, j) = d;
        *qr.at(dense + j, ng) = diag_rhs[j] / d;
    }
    let dg = qr.solve()?;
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
    let mut penalty = problem.penalty_rows(layout, &params.globals);
    while iterations < opts.max_iterations {
        if let Some((k, rms)) = opts.abandon
            && iterations >= k
            && ev.rms_m() > rms
        {
            termination = Termination::Abandoned;
            break;
        }
        iterations += 1;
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
        let trial_penalty = problem.penalty_rows(layout, &trial.globals);
        match outcome.map(|new| {
            let new_cost = objective(&new, &trial_penalty);
            (new, new_cost)
        }) {
            Ok((new, new_cost)) if new_cost < cost => {
                penalty = trial_penalty;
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
            if let Some((p, w)) = &penalty {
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
