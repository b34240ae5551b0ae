//! How finely the fit's forward model integrates the rod: a fixed RK4 step count, or the
//! coarsest count whose discretisation error cannot move any estimate by more than a stated
//! fraction of its own σ (`Steps::Auto`, the default).
//!
//! **The rule.** Let δ be the discretisation error of the model's residuals at the fitted
//! parameters (3 N_p components). To first order it moves the least-squares estimate by
//! Δx = (JᵀJ)⁻¹Jᵀδ, and for any linear function cᵀx of the parameters, by Cauchy–Schwarz,
//! |cᵀΔx| ≤ ‖δ‖₂ · √(cᵀ(JᵀJ)⁻¹c) = (‖δ‖₂/σ) · sd(cᵀx), σ the noise per component. So
//! ‖δ‖₂ ≤ ε σ, ε = [`DISCRETISATION_FRACTION`] = 1 %, bounds the bias of every estimate (a
//! location, a magnitude, a base coordinate) by 1 % of its σ. δ is measured a posteriori by
//! step halving: RK4's global error is O(h⁴), so δ(n) ≈ (16/15)(r(n) − r(2n)), the residuals
//! at n and 2n steps with the shooting re-solved at each. σ is the larger component σ of the
//! noise (estimated, or known: [`crate::ObservedPoints::noise`]), floored at 10⁻⁶ L
//! ([`crate::noise::noise_floor_var_m2`]).
//!
//! `Auto` fits point forces at [`AUTO_START_STEPS`] and a Fourier series (or both models) at
//! [`FOURIER_START_STEPS`], the fixed count of earlier versions: its distributed load varies
//! on the scale of L/N. Where the bound fails, it refits with every step split into the k the
//! O(h⁴) law asks for (× 1.25 margin, k ≥ 2; [`Method::refined`]) and checks again, at most
//! twice and within [`AUTO_MAX_STEPS`] steps over the rod; a refit that fails leaves the last
//! fit standing, reported outside its bound. The observed points and the loads' breakpoints
//! are stops of every integration: with ~100 points on the rod they set the partition whatever
//! the count, so the check splits each step rather than halving the count (which would leave a
//! span shorter than half a step as it was); with the 10–20 points of a robot the count is the
//! cost of every integration.

use serde::Serialize;

use crate::error::EstimateError;
use crate::pipeline::{self, FittedModel, Model, Outcome};
use crate::problem::{Evaluation, FitProblem};
use crate::rod::Method;
use crate::solver::LmOptions;

/// The fraction ε of the noise σ that the discretisation error ‖δ‖₂ may reach.
pub const DISCRETISATION_FRACTION: f64 = 0.01;
/// The step count `Auto` starts point forces from.
pub const AUTO_START_STEPS: usize = 25;
/// The step count `Auto` starts a Fourier series from (and `--model auto`, which fits both).
pub const FOURIER_START_STEPS: usize = 100;
/// The most steps over the rod `Auto` uses (count × split).
pub const AUTO_MAX_STEPS: usize = 1600;

/// The RK4 step count of the fit's forward model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Steps {
    /// Exactly this many steps over the rod (plus the stops at points and loads).
    Fixed(usize),
    /// The coarsest count that meets the bound of this module's rule.
    Auto,
}

/// How the fit was integrated and how large its discretisation error is (the estimate JSON's
/// `integration`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct StepReport {
    /// `"auto"` or `"fixed"`.
    pub rule: &'static str,
    /// RK4 steps over the rod of the reported fit, before the split.
    pub steps: usize,
    /// Steps per step of that count (1 unless a refit split them).
    pub split: usize,
    /// ‖δ‖₂ of the residuals at the fit, by step halving \[m\] (None if the finer integration
    /// failed).
    pub discretisation_error_m: Option<f64>,
    /// ε σ \[m\].
    pub bound_m: f64,
    /// Whether the error is within the bound.
    pub within_bound: bool,
    /// Refits at a finer count.
    pub refits: usize,
}

/// The discretisation error ‖δ‖₂ ≈ (16/15) ‖r(h) − r(h/2)‖₂ of the fit `model` of `problem`,
/// the finer integration splitting each of its steps in two, or None if that one fails.
pub fn discretisation_error_m(problem: &FitProblem, model: &FittedModel) -> Option<f64> {
    let (layout, params, ev) = model.solution();
    let mut fine = problem.clone();
    fine.method = problem.method.refined(2);
    let e: Evaluation = fine.evaluate(layout, params, Some(ev.z), false).ok()?;
    let ss: f64 = ev.residuals.iter().zip(&e.residuals).map(|(a, b)| (a - b).norm_squared()).sum();
    Some(16.0 / 15.0 * ss.sqrt())
}

/// The step report of a fit `model` of `problem` at its own fixed method (a fit this module's
/// rule did not choose, as under the `--at-discs` prior): its count, its error and the bound.
pub fn report(problem: &FitProblem, model: &FittedModel) -> StepReport {
    let bound = bound_m(problem);
    let error = discretisation_error_m(problem, model);
    let (max_step_m, split) = problem.method.rk4_partition().unwrap_or((problem.rod.length_m, 1));
    let steps = (problem.rod.length_m / max_step_m).round() as usize;
    let within_bound = error.is_some_and(|e| e <= bound);
    StepReport { rule: "fixed", steps, split, discretisation_error_m: error, bound_m: bound, within_bound, refits: 0 }
}

/// ε σ of `problem`'s points \[m\].
pub fn bound_m(problem: &FitProblem) -> f64 {
    let noise = problem.observed.noise().floored(problem.rod.length_m);
    DISCRETISATION_FRACTION * noise.max_var_m2().sqrt()
}

/// The split k that the O(h⁴) law asks for an error `error_m` to fall to `bound_m`, with a
/// margin of 1.25: at least 2, and at most what keeps `steps` × `split` × k within
/// [`AUTO_MAX_STEPS`] (at least 1).
fn predicted_split(steps: usize, split: usize, error_m: f64, bound_m: f64) -> usize {
    let ratio = (error_m / bound_m).max(1.0);
    let k = (ratio.powf(0.25) * 1.25).ceil() as usize;
    let room = (AUTO_MAX_STEPS / (steps * split).max(1)).max(1);
    k.max(2).min(room)
}

/// The count `steps` starts `request` from.
fn start_steps(request: &Model, steps: Steps) -> usize {
    match (steps, request) {
        (Steps::Fixed(n), _) => n,
        (Steps::Auto, Model::Dirac(_)) => AUTO_START_STEPS,
        (Steps::Auto, Model::Fourier(..) | Model::Auto { .. }) => FOURIER_START_STEPS,
    }
}

/// Fit `request` ([`pipeline::estimate`]) with the step count `steps` says; returns the problem
/// as integrated, the outcome and the step report.
pub fn estimate(
    problem: &FitProblem,
    request: &Model,
    opts: &LmOptions,
    peaks: usize,
    steps: Steps,
) -> Result<(FitProblem, Outcome, StepReport), EstimateError> {
    let bound = bound_m(problem);
    let rule = if steps == Steps::Auto { "auto" } else { "fixed" };
    let n = start_steps(request, steps);
    let mut p = problem.clone();
    p.method = Method::rk4_steps(problem.rod.length_m, n);
    let (mut split, mut refits) = (1, 0);
    // The last fit and its report, kept should a refit fail: then it stands, outside its bound.
    let mut previous: Option<(FitProblem, Outcome, StepReport)> = None;
    loop {
        let outcome = match (pipeline::estimate(&p, request, opts, peaks), previous.take()) {
            (Ok(o), _) => o,
            (Err(_), Some(last)) => return Ok(last),
            (Err(e), None) => return Err(e),
        };
        let error = discretisation_error_m(&p, &outcome.estimate);
        let within = error.is_some_and(|e| e <= bound);
        // A failed finer integration says nothing of the error: refine as if it were 16× over.
        let k = predicted_split(n, split, error.unwrap_or(16.0 * bound), bound);
        let report = StepReport {
            rule,
            steps: n,
            split,
            discretisation_error_m: error,
            bound_m: bound,
            within_bound: within,
            refits,
        };
        if steps != Steps::Auto || within || refits == 2 || k < 2 {
            return Ok((p, outcome, report));
        }
        previous = Some((p.clone(), outcome, report));
        p.method = p.method.refined(k);
        split *= k;
        refits += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_split_follows_the_fourth_power_law() {
        // 16× over the bound: half the step, times the margin: 2.5 → 3.
        assert_eq!(predicted_split(25, 1, 16.0, 1.0), 3);
        // Barely over: still split in two.
        assert_eq!(predicted_split(25, 1, 1.01, 1.0), 2);
        // 10⁸× over: 125, capped by the budget of 1600 steps.
        assert_eq!(predicted_split(100, 1, 1e8, 1.0), 16);
        assert_eq!(predicted_split(800, 2, 1e8, 1.0), 1);
    }
}
