//! The Levenberg–Marquardt driver over a [`LeastSquares`] problem: [`LmState`] is what it
//! carries from one iteration to the next, and [`StepOutcome`] what one iteration did.

use nalgebra::{DVector, Vector3};

use super::held::{HELD_MODEL_DATA_GAIN, HELD_MODEL_TOLERANCE, minimise_held_model};
use super::step::{DampedModel, DataFactor, Linearisation, PenaltyRows, Step, bounded_step};
use super::{Acceleration, Evaluated, FitParams, LeastSquares, LmOptions, Penalty, Report, Termination};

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

/// What the driver carries from one iteration to the next.
struct LmState<E> {
    /// The evaluation at the current parameters (without the Jacobian while one is held).
    ev: E,
    /// The held linearisation while `ev` has no Jacobian.
    held: Option<E>,
    /// Number of the current linearisation (the data factors' key).
    generation: usize,
    /// Factors of the data rows of the current linearisation.
    factors: Vec<DataFactor>,
    /// Penalty rows at the current parameters.
    penalty: PenaltyRows,
    /// The damping μ and its growth factor ν (Nielsen's update).
    mu: f64,
    nu: f64,
    rejected_in_a_row: usize,
    /// Whether the next step minimises the held model ([`Acceleration::HeldModel`]).
    model_next: bool,
    iterations: usize,
    evaluations: usize,
    /// The converged step not taken ([`LmOptions::defer_last_step`]).
    last_step: Option<(FitParams, E)>,
}

/// What one iteration did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum StepOutcome {
    /// The step was taken and the Jacobian held over it.
    Held,
    /// The step was taken and the fit linearised at the new point.
    Taken,
    /// The held model's minimum was rejected (too far for its linearisation): a plain step
    /// next, from a fresh linearisation.
    ModelRejected,
    /// The step of a stale held linearisation was rejected: linearised anew, μ unchanged.
    Relinearised,
    /// The step was rejected: more damping.
    Damped,
    /// The solve ends.
    Stop(Termination),
}

/// A proposed step with what the linear model predicts of it.
struct Proposal<S> {
    step: Step,
    /// The predicted decrease of Σ|r_i|² alone and of the whole cost.
    predicted_data: f64,
    predicted: f64,
    /// The start of the trial's evaluation ([`LeastSquares::trial_start`]).
    start: S,
}

/// The fixed part of one solve.
struct Driver<'a, P: LeastSquares> {
    fit: &'a P,
    opts: &'a LmOptions,
    penalty_model: Option<P::Penalty>,
    /// Whether accepted steps may hold the Jacobian.
    hold: bool,
    /// Whether held steps minimise the held model (with penalty rows only).
    held_model: bool,
}

/// Σ|r_i|² plus the penalty |p|².
fn objective(ev: &impl Evaluated, penalty: &PenaltyRows) -> f64 {
    ev.sum_squares() + penalty.as_ref().map_or(0.0, |(p, _)| p.norm_squared())
}

/// Minimise from `ev` (an evaluation with the Jacobian at `params`), with `factors` of `ev`'s
/// linearisation (generation 0) already computed.
pub(super) fn solve_factored<P: LeastSquares>(
    fit: &P,
    params: &mut FitParams,
    ev: P::Evaluation,
    factors: Vec<DataFactor>,
    opts: &LmOptions,
) -> Result<Report<P::Evaluation>, P::Error> {
    let penalty_model = fit.penalty();
    let hold = opts.acceleration != Acceleration::None;
    let held_model = opts.acceleration == Acceleration::HeldModel && penalty_model.is_some();
    let driver = Driver { fit, opts, penalty_model, hold, held_model };
    let mut st = LmState {
        ev,
        held: None,
        generation: 0,
        factors,
        penalty: driver.penalty_model.as_ref().map(|m| m.rows(&params.globals)),
        mu: opts.initial_damping,
        nu: 2.0,
        rejected_in_a_row: 0,
        model_next: held_model,
        iterations: 0,
        evaluations: 0,
        last_step: None,
    };
    let termination = loop {
        if st.iterations >= opts.max_iterations {
            break Termination::MaxIterations;
        }
        if let Some((k, rms)) = opts.abandon
            && st.iterations >= k
            && (st.ev.sum_squares() / st.ev.residuals().len() as f64).sqrt() > rms
        {
            break Termination::Abandoned;
        }
        st.iterations += 1;
        match driver.iterate(&mut st, params)? {
            StepOutcome::Held | StepOutcome::ModelRejected | StepOutcome::Relinearised => continue,
            StepOutcome::Taken | StepOutcome::Damped => {}
            StepOutcome::Stop(t) => break t,
        }
        if driver.fit.merged(params, st.ev.sum_squares()) {
            break Termination::Merged;
        }
        if st.gradient_vanishes() {
            break Termination::GradientConverged;
        }
    };
    // Only factors of the linearisation at `ev` are of use after the solve: none if `ev` is
    // evaluated anew here (a held linearisation leaves `ev` without its Jacobian).
    if st.ev.jacobian().is_none() {
        st.ev = fit.linearise(params, Some(&st.ev))?;
        st.evaluations += 1;
        st.factors.clear();
    }
    let generation = st.generation;
    st.factors.retain(|f| f.generation == generation);
    Ok(Report {
        termination,
        iterations: st.iterations,
        evaluations: st.evaluations,
        evaluation: st.ev,
        last_step: st.last_step,
        factors: st.factors,
    })
}

impl<E: Evaluated> LmState<E> {
    /// The gradient test: the global gradient Jᵀr (plus the penalty's) relative to ‖J‖‖r‖.
    fn gradient_vanishes(&self) -> bool {
        let Some(j) = self.ev.jacobian() else { return false };
        let residuals = self.ev.residuals();
        let r = DVector::from_iterator(3 * residuals.len(), residuals.iter().flat_map(|v| v.iter().copied()));
        let mut g = j.tr_mul(&r);
        if let Some((p, w)) = &self.penalty {
            g += w.tr_mul(p);
        }
        g.amax() <= 1e-12 * j.amax() * r.norm().max(1e-300)
    }

    /// A rejected step: Nielsen's growth of μ; gives up once μ > 1e4.
    fn damp(&mut self) -> StepOutcome {
        self.mu *= self.nu;
        self.nu *= 2.0;
        self.rejected_in_a_row += 1;
        if self.mu > 1e4 {
            StepOutcome::Stop(if self.rejected_in_a_row > 12 {
                Termination::NoProgress
            } else {
                Termination::CostConverged
            })
        } else {
            StepOutcome::Damped
        }
    }
}

impl<P: LeastSquares> Driver<'_, P> {
    /// One iteration: propose a step, evaluate its trial point, accept or reject it.
    fn iterate(&self, st: &mut LmState<P::Evaluation>, params: &mut FitParams) -> Result<StepOutcome, P::Error> {
        let cost = objective(&st.ev, &st.penalty);
        // The penalty model when this step minimises the held model.
        let inner = if st.model_next { self.penalty_model.as_ref() } else { None };
        let Some(proposal) = self.propose(st, params, cost, inner) else {
            return Ok(StepOutcome::Stop(Termination::NoProgress));
        };
        let Proposal { step, predicted_data, predicted, start } = proposal;
        let Step { dg, ds, alpha, .. } = step;
        let trial = FitParams { globals: &params.globals + &dg, alpha };
        // Trial without the Jacobian: rejected trials cost one plain integration.
        let outcome = self.fit.trial(&trial, &start);
        st.evaluations += 1;
        // The trial's penalty rows, their Jacobian only once the step is taken.
        let trial_penalty = self.penalty_model.as_ref().map(|m| m.values(&trial.globals));
        let scored = outcome.map(|new| {
            let new_cost = new.sum_squares() + trial_penalty.as_ref().map_or(0.0, |p| p.norm_squared());
            (new, new_cost)
        });
        match scored {
            Ok((new, new_cost)) if new_cost < cost => {
                let step = Accepted { cost, new_cost, predicted_data, predicted, dg, ds, from_model: inner.is_some() };
                self.accept(st, params, trial, new, step)
            }
            _ if inner.is_some() => {
                st.model_next = false;
                if st.held.take().is_some() {
                    self.relinearise(st, params, None)?;
                }
                Ok(StepOutcome::ModelRejected)
            }
            _ if st.held.is_some() => {
                st.held = None;
                self.relinearise(st, params, None)?;
                Ok(StepOutcome::Relinearised)
            }
            _ => Ok(st.damp()),
        }
    }

    /// The damped step from the current linearisation (the held one, if any), or the held
    /// model's minimum when `inner` is its penalty; `None` when there is no step.
    fn propose(
        &self,
        st: &mut LmState<P::Evaluation>,
        params: &FitParams,
        cost: f64,
        inner: Option<&P::Penalty>,
    ) -> Option<Proposal<P::Start>> {
        let src = st.held.as_ref().unwrap_or(&st.ev);
        let res = st.ev.residuals();
        let held_active = self.fit.hold_active(&params.globals, src.jacobian()?, res);
        let jac = held_active.as_ref().map_or(src.jacobian()?, |j| j);
        // A problem without offsets: every block held, its rate zero.
        let (mut no_rates, mut free) = (Vec::new(), self.fit.free_offsets());
        let rates = match src.rates() {
            [] => {
                free = vec![false; res.len()];
                no_rates.resize(res.len(), Vector3::zeros());
                &no_rates[..]
            }
            rates => rates,
        };
        let lin = Linearisation { jac, rates, generation: st.generation };
        let bx = self.fit.offset_box(params);
        let factors = self.hold.then_some(&mut st.factors);
        let damped = DampedModel { bx: &bx, lin: &lin, res, mu: st.mu };
        let mut step = bounded_step(&damped, free, &st.penalty, factors)?;
        if let Some(model) = inner {
            let tolerance = HELD_MODEL_TOLERANCE * self.opts.cost_tolerance * cost;
            step = minimise_held_model(&damped, params, step, &mut st.factors, model, tolerance);
        }
        if let Some(feasible) = self.fit.project(&(&params.globals + &step.dg)) {
            step.dg = feasible - &params.globals;
        }
        let jdg = jac * &step.dg;
        let linear: f64 =
            (0..res.len()).map(|i| (res[i] + jdg.fixed_rows::<3>(3 * i) + rates[i] * step.ds[i]).norm_squared()).sum();
        // The held model's penalty is exact; a Gauss–Newton step's is linearised.
        let linear_penalty = match inner {
            Some(model) => model.cost_gradient(&(&params.globals + &step.dg)).0,
            None => st.penalty.as_ref().map_or(0.0, |(p, w)| (p + w * &step.dg).norm_squared()),
        };
        let sse = st.ev.sum_squares();
        let start = self.fit.trial_start(&st.ev, src, &step.dg);
        Some(Proposal {
            step,
            predicted_data: sse - linear,
            predicted: (cost - linear - linear_penalty).max(1e-300),
            start,
        })
    }

    /// Take the step to `trial` (evaluated as `new`): update μ, then hold the Jacobian, stop, or
    /// linearise at the new point.
    fn accept(
        &self,
        st: &mut LmState<P::Evaluation>,
        params: &mut FitParams,
        trial: FitParams,
        new: P::Evaluation,
        a: Accepted,
    ) -> Result<StepOutcome, P::Error> {
        let opts = self.opts;
        st.penalty = self.penalty_model.as_ref().map(|m| m.rows(&trial.globals));
        let decrease = (a.cost - a.new_cost) / a.cost.max(1e-300);
        let step_size = a.dg.norm() / (params.globals.norm() + 1e-12);
        let data_rho = (st.ev.sum_squares() - new.sum_squares()) / a.predicted_data;
        let previous = std::mem::replace(params, trial);
        // Nielsen's damping update (Madsen, Nielsen & Tingleff 2004, §3.2), with the
        // decrease per step bounded by MIN_DAMPING_FACTOR instead of 1/3.
        let rho = (a.cost - a.new_cost) / a.predicted;
        st.mu = (st.mu * MIN_DAMPING_FACTOR.max(1.0 - (2.0 * rho - 1.0).powi(3))).max(1e-12);
        st.nu = 2.0;
        st.rejected_in_a_row = 0;
        let tolerance = match opts.tail_tolerance {
            Some((k, t)) if st.iterations >= k => t.max(opts.cost_tolerance),
            _ => opts.cost_tolerance,
        };
        let small = decrease < tolerance || (step_size < 1e-12 && a.ds.amax() < 1e-12 * self.fit.spacing_m());
        let keep = self.hold
            && !a.from_model
            && !small
            && if self.held_model {
                (data_rho - 1.0).abs() < HELD_MODEL_DATA_GAIN
            } else {
                decrease < HOLD_BELOW_DECREASE && (data_rho - 1.0).abs() < HOLD_DATA_GAIN
            };
        st.model_next = keep && self.held_model;
        if keep {
            if st.held.is_none() {
                st.held = Some(std::mem::replace(&mut st.ev, new));
            } else {
                st.ev = new;
            }
            return Ok(StepOutcome::Held);
        }
        let was_held = st.held.take().is_some();
        let converged = (small && !was_held).then_some(if decrease < tolerance {
            Termination::CostConverged
        } else {
            Termination::StepConverged
        });
        if let Some(t) = converged
            && opts.defer_last_step
        {
            st.last_step = Some((std::mem::replace(params, previous), new));
            return Ok(StepOutcome::Stop(t));
        }
        self.relinearise(st, params, Some(new))?;
        Ok(converged.map_or(StepOutcome::Taken, StepOutcome::Stop))
    }

    /// Linearise at `params` near `new` (the evaluation there without the Jacobian; the current
    /// one if `None`): a new generation of the data factors.
    fn relinearise(
        &self,
        st: &mut LmState<P::Evaluation>,
        params: &FitParams,
        new: Option<P::Evaluation>,
    ) -> Result<(), P::Error> {
        st.ev = self.fit.linearise(params, Some(new.as_ref().unwrap_or(&st.ev)))?;
        st.evaluations += 1;
        st.generation += 1;
        Ok(())
    }
}

/// An accepted step: the costs before and after, the decreases the linear model predicted
/// (of Σ|r_i|² alone and of the whole cost), and the step.
struct Accepted {
    cost: f64,
    new_cost: f64,
    predicted_data: f64,
    predicted: f64,
    dg: DVector<f64>,
    ds: DVector<f64>,
    /// Whether it is the held model's minimum.
    from_model: bool,
}
