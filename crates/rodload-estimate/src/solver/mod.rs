//! The fit's solves: [`FitProblem`] with its layout as a [`LeastSquares`] problem of
//! [`crate::least_squares`] (Levenberg–Marquardt with the arc-length offsets α eliminated
//! exactly), and the entry points the estimators call.
//!
//! Each α_i moves only point i, along t_i = p'(s_i), so the points are the solver's residual
//! blocks and the α_i their offsets, in the box s_i ∈ [max(0, s_i* − h/2), min(L, s_i* + h/2)].
//! A trial's shooting starts from the first-order prediction of its base wrench,
//! z + (∂z/∂g) δg, with the linearisation's ∂c/∂z for Newton's first step (saves a tangent
//! integration). The Fourier penalties are the solver's penalty rows.

use nalgebra::{DMatrix, DVector, Vector3};

use super::layout::ParamLayout;
use super::problem::{Evaluation, EvaluationKind, FitProblem, FourierWeights, PenaltyModel};
use crate::error::SolveError;
use crate::least_squares::{self, Evaluated, LeastSquares, OffsetBox, Report};
use crate::rod::shooting::{Mat6, Vec6};

pub use crate::least_squares::{
    Acceleration, FitParams, HELD_MODEL_DATA_GAIN, HOLD_BELOW_DECREASE, HOLD_DATA_GAIN, LmOptions, Merge, Termination,
    linalg,
};
pub(crate) use crate::least_squares::{normals, upper_factor};

/// Outcome of a fit's solve.
pub type FitReport = Report<Evaluation>;

impl Report<Evaluation> {
    /// True when the termination counts as converged and the tip conditions hold to 1e-8 of
    /// `load_scale_n` \[N\] (the criterion for the constraint residual).
    pub fn converged(&self, load_scale_n: f64) -> bool {
        self.termination.converged() && self.evaluation.constraint_n <= 1e-8 * load_scale_n.max(1e-12)
    }
}

impl Evaluated for Evaluation {
    fn residuals(&self) -> &[nalgebra::Vector3<f64>] {
        &self.residuals
    }

    fn rates(&self) -> &[nalgebra::Vector3<f64>] {
        &self.rates
    }

    fn jacobian(&self) -> Option<&nalgebra::DMatrix<f64>> {
        self.jacobian.as_ref()
    }

    fn sum_squares(&self) -> f64 {
        Evaluation::sum_squares(self)
    }
}

/// The fit problem with its layout and the choice of derivatives: the solver's [`LeastSquares`].
struct Fit<'a> {
    problem: &'a FitProblem,
    layout: &'a ParamLayout,
    weights: &'a FourierWeights,
    finite_differences: bool,
    merge: Option<&'a dyn Merge>,
    /// The base wrench the first shooting solve starts from (an earlier fit's).
    z_first: Option<Vec6>,
}

impl<'a> Fit<'a> {
    fn new(problem: &'a FitProblem, layout: &'a ParamLayout, weights: &'a FourierWeights, opts: &LmOptions) -> Self {
        Self { problem, layout, weights, finite_differences: opts.finite_differences, merge: None, z_first: None }
    }
}

impl LeastSquares for Fit<'_> {
    type Evaluation = Evaluation;
    /// The predicted base wrench and ∂c/∂z at the linearisation.
    type Start = (Vec6, Option<Mat6>);
    type Penalty = PenaltyModel;
    type Error = SolveError;

    fn trial(&self, params: &FitParams, start: &Self::Start) -> Result<Evaluation, SolveError> {
        // A trial point the shooting cannot reach from the predicted base wrench is a rejected
        // step (the damping grows), not worth a load continuation.
        self.problem.evaluate_from(self.layout, params, Some(start.0), start.1.as_ref(), EvaluationKind::Trial)
    }

    /// Exact, or by forward finite differences with [`LmOptions::finite_differences`]; the
    /// shooting started from `near`'s base wrench (at first, from `z_first`).
    fn linearise(&self, params: &FitParams, near: Option<&Evaluation>) -> Result<Evaluation, SolveError> {
        let z = near.map_or(self.z_first, |e| Some(e.z));
        match near {
            _ if self.finite_differences => self.problem.evaluate_finite_differences(self.layout, params, z),
            Some(e) => self.problem.linearise_near(self.layout, params, e),
            None => self.problem.evaluate(self.layout, params, z, true),
        }
    }

    fn trial_start(&self, current: &Evaluation, linearised: &Evaluation, dg: &DVector<f64>) -> Self::Start {
        linearised.shooting_start(current, dg)
    }

    fn penalty(&self) -> Option<PenaltyModel> {
        self.problem.penalty_model(self.layout, self.weights)
    }

    fn offset_box(&self, params: &FitParams) -> OffsetBox {
        self.problem.offset_box(params)
    }

    fn free_offsets(&self) -> Vec<bool> {
        self.layout.free_offsets()
    }

    fn spacing_m(&self) -> f64 {
        self.problem.observed.spacing_m(self.problem.rod.length_m)
    }

    fn merged(&self, params: &FitParams, rss_m2: f64) -> bool {
        self.merge.is_some_and(|m| m.merged(params, rss_m2))
    }

    fn project(&self, g: &DVector<f64>) -> Option<DVector<f64>> {
        self.problem.project_forces(self.layout, g)
    }

    fn hold_active(&self, g: &DVector<f64>, jac: &DMatrix<f64>, res: &[Vector3<f64>]) -> Option<DMatrix<f64>> {
        self.problem.hold_bound_forces(self.layout, g, jac, res)
    }
}

/// Minimise ½ Σ|r_i|² plus the penalty of `weights` from `params` (updated in place to the
/// solution).
pub fn solve(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &mut FitParams,
    opts: &LmOptions,
) -> Result<FitReport, SolveError> {
    least_squares::minimise(&Fit::new(problem, layout, weights, opts), params, opts)
}

/// [`solve`] of a point-force model (no penalty) with the first shooting solve started from
/// the base wrench `z_guess` (an earlier fit's, whose parameters the start perturbs), falling
/// back to continuation if it fails.
pub fn solve_near(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &mut FitParams,
    z_guess: Option<Vec6>,
    opts: &LmOptions,
) -> Result<FitReport, SolveError> {
    solve_merging(problem, layout, params, z_guess, None, opts)
}

/// [`solve_near`], given up once `merge` says the iterate has entered the basin of a known
/// solution ([`Termination::Merged`]).
pub fn solve_merging(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &mut FitParams,
    z_guess: Option<Vec6>,
    merge: Option<&dyn Merge>,
    opts: &LmOptions,
) -> Result<FitReport, SolveError> {
    let fit = Fit { merge, z_first: z_guess, ..Fit::new(problem, layout, FourierWeights::none(), opts) };
    least_squares::minimise(&fit, params, opts)
}

/// [`solve`] from `ev`, an evaluation with the Jacobian at `params` (for example the last one
/// of an earlier fit to the same points); `ev` is not counted among the evaluations.
pub fn solve_from(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &mut FitParams,
    ev: Evaluation,
    opts: &LmOptions,
) -> Result<FitReport, SolveError> {
    least_squares::minimise_from(&Fit::new(problem, layout, weights, opts), params, ev, opts)
}

/// [`solve_from`] the solution of an earlier solve (`params`, the parameters it returned, and
/// its `report`, for example with other penalty weights over the same points), reusing the
/// factors of the data rows it computed at that evaluation's Jacobian
/// ([`least_squares::resume`]). The same result as [`solve_from`] from `report.evaluation`,
/// bit for bit; a step `report` left over ([`LmOptions::defer_last_step`]) is dropped.
pub fn resume(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &mut FitParams,
    report: FitReport,
    opts: &LmOptions,
) -> Result<FitReport, SolveError> {
    least_squares::resume(&Fit::new(problem, layout, weights, opts), params, report, opts)
}

/// Take the step [`LmOptions::defer_last_step`] left in `report` (if any): `params` become its
/// parameters and `report.evaluation` their evaluation with the Jacobian, as the solve would
/// have ended without the option.
pub fn take_last_step(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &mut FitParams,
    report: &mut FitReport,
    opts: &LmOptions,
) -> Result<(), SolveError> {
    least_squares::take_last_step(&Fit::new(problem, layout, FourierWeights::none(), opts), params, report)
}
