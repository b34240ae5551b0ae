//! The Levenberg–Marquardt driver.

use nalgebra::DVector;

use super::held::{HELD_MODEL_DATA_GAIN, HELD_MODEL_TOLERANCE, minimise_held_model};
use super::step::{DataFactor, Linearisation, Step, bounded_step, objective};
use super::{FitReport, LmOptions, Termination, with_jacobian};
use crate::error::SolveError;
use crate::estimate::layout::ParamLayout;
use crate::estimate::problem::{Evaluation, FitParams, FitProblem};

/// Smallest factor by which one accepted step lowers μ (Nielsen's rule uses 1/3). A gain ratio
/// ρ ≈ 1 says the linear model predicts the decrease exactly; the fits are close to linear
/// there (the Fourier model is linear in its coefficients), and with 1/3 the damping needed
/// about ten such steps to fall from μ₀ = 1e-3 to where the step is Gauss–Newton's.
const MIN_DAMPING_FACTOR: f64 = 1.0 / 30.0;

/// A held Jacobian is kept while the gain ratio of Σ|r_i|² alone (actual over predicted
/// decrease) stays within this of 1.
pub const HOLD_DATA_GAIN: f64 = 0.1;

/// The Jacobian is held only over steps that lower the cost by less than this fraction (the
/// tail of the fit, where the iterate no longer moves far from where it was linearised).
pub const HOLD_BELOW_DECREASE: f64 = 0.05;

/// [`solve_from`] with `factors` of `ev`'s linearisation (generation 0) already computed.
pub(super) fn solve_factored(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &mut FitParams,
    mut ev: Evaluation,
    mut factors: Vec<DataFactor>,
    opts: &LmOptions,
) -> Result<FitReport, SolveError> {
    let np = ev.residuals.len();
    let mut evaluations = 0;
    let mut mu = opts.initial_damping;
    let mut nu = 2.0;
    let mut iterations = 0;
    let mut termination = Termination::MaxIterations;
    let mut rejected_in_a_row = 0;
    let penalty_model = problem.penalty_model(layout);
    let mut penalty = penalty_model.as_ref().map(|m| m.rows(&params.globals));
    // The held linearisation while `ev` has no Jacobian (LmOptions::reuse_jacobian).
    let mut held: Option<Evaluation> = None;
    // LmOptions::solve_held_model: whether the next step minimises the model of the current
    // linearisation (the first one does; see the hold rule below).
    let held_model = opts.reuse_jacobian && opts.solve_held_model && penalty_model.is_some();
    let mut model_next = held_model;
    let mut generation = 0;
    let mut last_step = None;
    while iterations < opts.max_iterations {
        if let Some((k, rms)) = opts.abandon
            && iterations >= k
            && ev.rms_m() > rms
        {
            termination = Termination::Abandoned;
            break;
        }
        iterations += 1;
        let cost = objective(&ev, &penalty);
        // The step, and the decrease of Σ|r_i|² and of the penalty that the linearised model
        // predicts, for the gain ratios.
        // The penalty model when this step minimises the held model.
        let inner = if model_next { penalty_model.as_ref() } else { None };
        let (step, predicted_data, predicted, (z_guess, dc_dz)) = {
            let src = held.as_ref().unwrap_or(&ev);
            let Some(jac) = src.jacobian.as_ref() else {
                termination = Termination::NoProgress;
                break;
            };
            let lin = Linearisation { jac, rates: &src.rates, generation };
            let Some(mut st) = bounded_step(
                problem,
                layout,
                params,
                &lin,
                &ev.residuals,
                &penalty,
                mu,
                opts.reuse_jacobian.then_some(&mut factors),
            ) else {
                termination = Termination::NoProgress;
                break;
            };
            if let Some(model) = inner {
                let tolerance = HELD_MODEL_TOLERANCE * opts.cost_tolerance * cost;
                st = minimise_held_model(
                    problem,
                    layout,
                    params,
                    &lin,
                    &ev.residuals,
                    mu,
                    st,
                    &mut factors,
                    model,
                    tolerance,
                );
            }
            let jdg = jac * &st.dg;
            let linear: f64 = (0..np)
                .map(|i| (ev.residuals[i] + jdg.fixed_rows::<3>(3 * i) + src.rates[i] * st.ds[i]).norm_squared())
                .sum();
            // The held model's penalty is exact; a Gauss–Newton step's is linearised.
            let linear_penalty = match inner {
                Some(model) => model.cost_gradient(&(&params.globals + &st.dg)).0,
                None => penalty.as_ref().map_or(0.0, |(p, w)| (p + w * &st.dg).norm_squared()),
            };
            let sse = ev.sum_squares();
            // The base wrench to first order, z + (∂z/∂g) δg, to start the trial's shooting.
            let z_guess = match &src.dz_dglobals {
                Some(dz) if opts.reuse_jacobian => ev.z + dz * &st.dg,
                _ => ev.z,
            };
            let dc_dz = if opts.reuse_jacobian { src.dc_dz } else { None };
            (st, sse - linear, (cost - linear - linear_penalty).max(1e-300), (z_guess, dc_dz))
        };
        let Step { dg, ds, alpha, .. } = step;
        let trial = FitParams { globals: &params.globals + &dg, alpha };
        // Trial without the Jacobian: rejected trials cost one plain integration.
        let outcome = problem.evaluate_from(layout, &trial, Some(z_guess), dc_dz.as_ref(), false);
        evaluations += 1;
        // The trial's penalty rows, their Jacobian only once the step is taken.
        let trial_penalty = penalty_model.as_ref().map(|m| m.values(&trial.globals));
        match outcome.map(|new| {
            let new_cost = new.sum_squares() + trial_penalty.as_ref().map_or(0.0, |p| p.norm_squared());
            (new, new_cost)
        }) {
            Ok((new, new_cost)) if new_cost < cost => {
                penalty = penalty_model.as_ref().map(|m| m.rows(&trial.globals));
                let decrease = (cost - new_cost) / cost.max(1e-300);
                let step_size = dg.norm() / (params.globals.norm() + 1e-12);
                let data_rho = (ev.sum_squares() - new.sum_squares()) / predicted_data;
                let previous = std::mem::replace(params, trial);
                // Nielsen's damping update (Madsen, Nielsen & Tingleff 2004, §3.2), with the
                // decrease per step bounded by MIN_DAMPING_FACTOR instead of 1/3.
                let rho = (cost - new_cost) / predicted;
                mu = (mu * MIN_DAMPING_FACTOR.max(1.0 - (2.0 * rho - 1.0).powi(3))).max(1e-12);
                nu = 2.0;
                rejected_in_a_row = 0;
                let small = decrease < opts.cost_tolerance
                    || (step_size < 1e-12 && ds.amax() < 1e-12 * problem.observed.spacing_m(problem.rod.length_m));
                let keep = opts.reuse_jacobian
                    && inner.is_none()
                    && !small
                    && if held_model {
                        (data_rho - 1.0).abs() < HELD_MODEL_DATA_GAIN
                    } else {
                        decrease < HOLD_BELOW_DECREASE && (data_rho - 1.0).abs() < HOLD_DATA_GAIN
                    };
                model_next = keep && held_model;
                if keep {
                    if held.is_none() {
                        held = Some(std::mem::replace(&mut ev, new));
                    } else {
                        ev = new;
                    }
                    continue;
                }
                let was_held = held.take().is_some();
                if small && !was_held && opts.defer_last_step {
                    last_step = Some((std::mem::replace(params, previous), new));
                    termination = if decrease < opts.cost_tolerance {
                        Termination::CostConverged
                    } else {
                        Termination::StepConverged
                    };
                    break;
                }
                ev = with_jacobian(problem, layout, params, Some(new.z), opts)?;
                evaluations += 1;
                generation += 1;
                if small && !was_held {
                    termination = if decrease < opts.cost_tolerance {
                        Termination::CostConverged
                    } else {
                        Termination::StepConverged
                    };
                    break;
                }
            }
            _ if inner.is_some() => {
                // The model's minimum lies too far for its linearisation: a plain step next,
                // from a fresh linearisation.
                model_next = false;
                if held.take().is_some() {
                    ev = with_jacobian(problem, layout, params, Some(ev.z), opts)?;
                    evaluations += 1;
                    generation += 1;
                }
                continue;
            }
            _ if held.is_some() => {
                // A held linearisation gone stale: linearise here and try again, μ unchanged.
                held = None;
                ev = with_jacobian(problem, layout, params, Some(ev.z), opts)?;
                evaluations += 1;
                generation += 1;
                continue;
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
            let r = DVector::from_iterator(3 * np, ev.residuals.iter().flat_map(|v| v.iter().copied()));
            let mut g = j.tr_mul(&r);
            if let Some((p, w)) = &penalty {
                g += w.tr_mul(p);
            }
            if g.amax() <= 1e-12 * j.amax() * r.norm().max(1e-300) {
                termination = Termination::GradientConverged;
                break;
            }
        }
    }
    // Only factors of the linearisation at `ev` are of use after the solve: none if `ev` is
    // evaluated anew here (a held linearisation leaves `ev` without its Jacobian).
    if ev.jacobian.is_none() {
        ev = with_jacobian(problem, layout, params, Some(ev.z), opts)?;
        evaluations += 1;
        factors.clear();
    }
    factors.retain(|f| f.generation == generation);
    Ok(FitReport { termination, iterations, evaluations, evaluation: ev, last_step, factors })
}
