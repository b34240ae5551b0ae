//! Levenberg–Marquardt for nonlinear least squares with bounded per-block offsets, over any
//! problem that implements [`LeastSquares`] (it knows nothing of rods; the fit's
//! implementation is in [`crate::solver`]).
//!
//! The residuals come in blocks of three, r_i ∈ ℝ³ (the fit's: one observed point each), and
//! a block may have an offset α_i that moves only it, along a rate t_i = ∂r_i/∂s_i, where
//! s_i = s_i* + (h/2) sin α_i stays in a box ([`OffsetBox`]): the fit's arc-length offsets, or
//! the errors in the independent variable of an orthogonal-distance regression. The solver
//! steps s_i itself (see `bounded_step`), so the damped Gauss–Newton system separates: with
//! Marquardt scaling (damping μ · diag JᵀJ), the s_i step is
//! `δs_i = −t_iᵀ(r_i + J_i δg) / (|t_i|²(1 + μ))`, and the step δg of the global parameters
//! solves the least squares problem
//!
//! ```text
//! min ‖ W_i^½ (r_i + J_i δg) ‖² + μ ‖D δg‖² + ‖p + W δg‖²,    W_i^½ = I − (1 − √(μ/(1+μ))) t̂_i t̂_iᵀ
//! ```
//! by Householder QR of the stacked matrix, never forming JᵀJ; p are the optional penalty
//! rows ([`Penalty`]). With μ → 0 it is the exact Gauss–Newton step of the full problem.
//!
//! The parts: [`linalg`] (the Householder QR and its kernels), `step` (one damped step with
//! the offsets' active set), `held` (the L-BFGS minimiser of a held model) and `lm` (the
//! driver).
//!
//! # Example
//!
//! Fit y = a·exp(b·x) to exact data: scalar residuals, one per block (the other two
//! components zero), no offsets, no penalty.
//!
//! ```
//! use nalgebra::{DMatrix, DVector, Vector3};
//! use rodload_estimate::least_squares::{self, Evaluated, FitParams, LeastSquares, LmOptions, NoPenalty};
//!
//! struct Exponential { x: Vec<f64>, y: Vec<f64> }
//! struct Eval { r: Vec<Vector3<f64>>, j: Option<DMatrix<f64>> }
//!
//! impl Evaluated for Eval {
//!     fn residuals(&self) -> &[Vector3<f64>] { &self.r }
//!     fn jacobian(&self) -> Option<&DMatrix<f64>> { self.j.as_ref() }
//! }
//!
//! impl Exponential {
//!     fn eval(&self, p: &FitParams, jacobian: bool) -> Eval {
//!         let (a, b) = (p.globals[0], p.globals[1]);
//!         let r = self.x.iter().zip(&self.y).map(|(x, y)| Vector3::new(a * (b * x).exp() - y, 0.0, 0.0)).collect();
//!         // ∂r/∂(a, b): 3 rows per block.
//!         let j = jacobian.then(|| {
//!             DMatrix::from_fn(3 * self.x.len(), 2, |row, col| match (row % 3, col) {
//!                 (0, 0) => (b * self.x[row / 3]).exp(),
//!                 (0, _) => a * self.x[row / 3] * (b * self.x[row / 3]).exp(),
//!                 _ => 0.0,
//!             })
//!         });
//!         Eval { r, j }
//!     }
//! }
//!
//! impl LeastSquares for Exponential {
//!     type Evaluation = Eval;
//!     type Start = ();
//!     type Penalty = NoPenalty;
//!     type Error = std::convert::Infallible;
//!     fn trial(&self, p: &FitParams, _: &()) -> Result<Eval, Self::Error> { Ok(self.eval(p, false)) }
//!     fn linearise(&self, p: &FitParams, _: Option<&Eval>) -> Result<Eval, Self::Error> { Ok(self.eval(p, true)) }
//!     fn trial_start(&self, _: &Eval, _: &Eval, _: &DVector<f64>) {}
//! }
//!
//! let x: Vec<f64> = (0..20).map(|i| 0.1 * i as f64).collect();
//! let y = x.iter().map(|x| 2.5 * (-1.3 * x).exp()).collect();
//! let mut params = FitParams { globals: DVector::from_vec(vec![1.0, 0.0]), alpha: DVector::zeros(0) };
//! let report = least_squares::minimise(&Exponential { x, y }, &mut params, &LmOptions::default())?;
//! assert!(report.termination.converged(), "{:?}", report.termination);
//! assert!((params.globals[0] - 2.5).abs() < 1e-8 && (params.globals[1] + 1.3).abs() < 1e-8, "{params:?}");
//! # Ok::<(), std::convert::Infallible>(())
//! ```

use nalgebra::{DMatrix, DVector, Vector3};

mod held;
pub mod linalg;
mod lm;
mod step;

pub use held::HELD_MODEL_DATA_GAIN;
pub(crate) use linalg::upper_factor;
use lm::solve_factored;
pub use lm::{HOLD_BELOW_DECREASE, HOLD_DATA_GAIN};
use step::DataFactor;
pub(crate) use step::normals;
pub use step::{OffsetBox, offset_s};

/// The unknowns: the global parameters and one offset per residual block (none for a problem
/// without offsets).
#[derive(Debug, Clone, PartialEq)]
pub struct FitParams {
    /// The global parameters g (the fit's: p0, θx, θy, q, named by its `ParamLayout`).
    pub globals: DVector<f64>,
    /// The offsets α_1 … α_Np (the fit's arc-length offsets; α_1 stays 0). Empty without
    /// offsets.
    pub alpha: DVector<f64>,
}

/// What the solver reads of an evaluation: the residual blocks, their rates and the Jacobian.
pub trait Evaluated {
    /// The residual blocks r_i.
    fn residuals(&self) -> &[Vector3<f64>];
    /// ∂r_i/∂s_i, the rate at which block i's offset moves it (empty: a problem without
    /// offsets).
    fn rates(&self) -> &[Vector3<f64>] {
        &[]
    }
    /// ∂r/∂g, 3 N × n_g (block i in rows 3i..3i+3), if this evaluation has it.
    fn jacobian(&self) -> Option<&DMatrix<f64>>;
    /// Σ |r_i|².
    fn sum_squares(&self) -> f64 {
        self.residuals().iter().map(|r| r.norm_squared()).sum()
    }
}

/// Penalty rows p(g) added to the cost (‖p‖²; the fit's Fourier penalties).
pub trait Penalty {
    /// The rows p at g and their Jacobian ∂p/∂g.
    fn rows(&self, g: &DVector<f64>) -> (DVector<f64>, DMatrix<f64>);
    /// The rows p at g alone (the same values as [`Penalty::rows`]'s).
    fn values(&self, g: &DVector<f64>) -> DVector<f64>;
    /// ‖p(g)‖² and its gradient.
    fn cost_gradient(&self, g: &DVector<f64>) -> (f64, DVector<f64>);
}

/// No penalty: the [`LeastSquares::Penalty`] of a problem without one.
#[derive(Debug, Clone, Copy)]
pub enum NoPenalty {}

impl Penalty for NoPenalty {
    fn rows(&self, _: &DVector<f64>) -> (DVector<f64>, DMatrix<f64>) {
        match *self {}
    }
    fn values(&self, _: &DVector<f64>) -> DVector<f64> {
        match *self {}
    }
    fn cost_gradient(&self, _: &DVector<f64>) -> (f64, DVector<f64>) {
        match *self {}
    }
}

/// A least-squares problem for [`minimise`]: minimise Σ|r_i|² + ‖p(g)‖² over the global
/// parameters g and the offsets α ([`FitParams`]). On the pattern of
/// `rodload_rod::math::newton::NewtonSystem`: the solver asks for evaluations at trial points
/// (without the Jacobian) and linearisations (with it); everything else has a default for a
/// problem without offsets, penalty or merging.
pub trait LeastSquares {
    /// One evaluation at some parameters.
    type Evaluation: Evaluated;
    /// What a trial evaluation starts from, predicted from the linearisation (the fit's: the
    /// base wrench to first order and ∂c/∂z, to start its shooting); `()` if nothing.
    type Start;
    /// The penalty rows' model ([`NoPenalty`] without).
    type Penalty: Penalty;
    /// Why an evaluation failed (at a trial point it only rejects the step).
    type Error;
    /// The evaluation at a trial point, without the Jacobian.
    fn trial(&self, params: &FitParams, start: &Self::Start) -> Result<Self::Evaluation, Self::Error>;
    /// The evaluation with the Jacobian, near the evaluation `near` if given (the one at these
    /// parameters without the Jacobian, or the last one).
    fn linearise(&self, params: &FitParams, near: Option<&Self::Evaluation>) -> Result<Self::Evaluation, Self::Error>;
    /// The start of the trial at g + `dg`, from `current` (the evaluation at g) and
    /// `linearised` (the one whose Jacobian gave the step; the same as `current` unless the
    /// Jacobian is held).
    fn trial_start(&self, current: &Self::Evaluation, linearised: &Self::Evaluation, dg: &DVector<f64>) -> Self::Start;
    /// The penalty, if the problem has penalty rows.
    fn penalty(&self) -> Option<Self::Penalty> {
        None
    }
    /// The offsets' box at `params`.
    fn offset_box(&self, _params: &FitParams) -> OffsetBox {
        OffsetBox::none()
    }
    /// Which blocks' offsets may move (empty: none).
    fn free_offsets(&self) -> Vec<bool> {
        Vec::new()
    }
    /// The scale of a negligible offset step (the fit's: the spacing h of the nominal arc
    /// lengths \[m\]).
    fn spacing_m(&self) -> f64 {
        1.0
    }
    /// Whether the iterate `params` (its Σ|r_i|² `rss_m2`) has entered the basin of an earlier
    /// solution ([`Termination::Merged`]; a caller's [`Merge`] hook).
    fn merged(&self, _params: &FitParams, _rss_m2: f64) -> bool {
        false
    }
    /// The projection of the global parameters `g` onto their feasible set, if they are
    /// constrained and `g` lies outside it (None: feasible, or no constraint; the fit's: each
    /// point force's magnitude at most a bound). The solver projects every step's end point
    /// g + δg and takes the projected step (a projected Levenberg–Marquardt step).
    fn project(&self, _g: &DVector<f64>) -> Option<DVector<f64>> {
        None
    }
    /// The Jacobian `jac` at `g` (residuals `res`) with the directions of the active
    /// constraints held, if any: J (I − u uᵀ) for each unit direction u of a constraint that `g`
    /// sits on and whose cost gradient points out of the feasible set (uᵀJᵀr < 0: moving
    /// inwards would raise the cost), so that the damped step moves along the bound, not
    /// against it (the active set of a projected Gauss–Newton step). None: nothing held.
    fn hold_active(&self, _g: &DVector<f64>, _jac: &DMatrix<f64>, _res: &[Vector3<f64>]) -> Option<DMatrix<f64>> {
        None
    }
}

/// A rule that ends a solve early: the iterate `params` (its Σ|r_i|² `rss_m2`) has entered the
/// basin of a solution the caller already has ([`Termination::Merged`]). The solver knows no
/// more of it; the point forces' multi-start supplies one (`dirac::Incumbent`), and a
/// [`LeastSquares`] problem consults it in [`LeastSquares::merged`].
pub trait Merge {
    /// Whether the iterate has entered the basin.
    fn merged(&self, params: &FitParams, rss_m2: f64) -> bool;
}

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
    /// Given up: the iterate came within the [`Merge`] hook's neighbourhood of an earlier solution at
    /// a higher cost, so it was descending into that solution's basin
    /// ([`LeastSquares::merged`]). Not converged; its optimum is the earlier solution.
    Merged,
}

impl Termination {
    /// Whether this counts as converged.
    pub fn converged(self) -> bool {
        matches!(self, Self::CostConverged | Self::StepConverged | Self::GradientConverged)
    }
}

/// How the solver saves Jacobians (tangent integrations and full QRs) over the tail of a fit.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Acceleration {
    /// Every accepted step is followed by a fresh Jacobian.
    #[default]
    None,
    /// Hold the Jacobian over accepted steps that lower the cost by less than
    /// [`HOLD_BELOW_DECREASE`] while it still predicts the decrease of Σ|r_i|² to
    /// [`HOLD_DATA_GAIN`] (a held step costs one plain integration and a small QR instead of
    /// the tangent integration and the full QR); relinearise after a rejected held step and
    /// before stopping, so that the stopping rule is always met with a fresh Jacobian.
    HoldJacobian,
    /// [`Acceleration::HoldJacobian`], and with penalty rows (without them the same as
    /// `HoldJacobian`): the first step, and the step after an accepted one whose decrease of
    /// Σ|r_i|² the linear model predicted to within [`HELD_MODEL_DATA_GAIN`], goes to the
    /// minimum of the model (the data rows linearised, the penalty exact; `minimise_held_model`,
    /// an L-BFGS) instead of taking one Gauss–Newton step of it; the Jacobian is recomputed at
    /// the point it reaches (or, if that point is worse, a plain step follows from a fresh
    /// linearisation). The penalty is the nonlinear part of the Fourier fits (its Gauss–Newton
    /// model is too curved, so plain steps converge linearly), while the data rows are close
    /// to linear there.
    HeldModel,
}

/// Settings of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmOptions {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction, or when the
    /// damping has grown past 1e4 (the step is then a vanishing gradient step).
    pub cost_tolerance: f64,
    /// `(k, tolerance)`: from iteration k on, also stop once an accepted step lowers the cost by
    /// less than `tolerance` (relative): a looser tolerance for the tail of a fit whose cost is
    /// needed to a fraction of a χ² unit only (the fit's `selection::chi2_cost_tolerance`). Not
    /// before k: the first steps from a start with a zero force can lower the cost little before
    /// the force's location moves.
    pub tail_tolerance: Option<(usize, f64)>,
    /// Initial damping μ.
    pub initial_damping: f64,
    /// Use forward finite differences instead of the exact Jacobian (for comparison only; read
    /// by a problem that offers them, such as the fit's).
    pub finite_differences: bool,
    /// `(k, rms_m)`: stop after k iterations if the RMS is still above rms_m.
    pub abandon: Option<(usize, f64)>,
    /// Whether and how Jacobians are held (the one acceleration strategy).
    pub acceleration: Acceleration,
    /// On convergence, stop at the point of the last linearisation instead of taking the
    /// converged step and linearising after it: the step (evaluated, without the Jacobian) is
    /// left in [`Report::last_step`], and [`take_last_step`] completes the solve exactly as
    /// without this option. For a fit that is only a start for another one from its solution
    /// (the stopping rule then holds at a point that has its Jacobian, and one Jacobian
    /// evaluation is saved).
    pub defer_last_step: bool,
}

impl Default for LmOptions {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            cost_tolerance: 1e-9,
            tail_tolerance: None,
            initial_damping: 1e-3,
            finite_differences: false,
            abandon: None,
            acceleration: Acceleration::None,
            defer_last_step: false,
        }
    }
}

/// Outcome of a solve.
#[derive(Debug, Clone)]
pub struct Report<E> {
    /// Why it stopped.
    pub termination: Termination,
    /// Accepted plus rejected steps.
    pub iterations: usize,
    /// Model evaluations (each one of the fit's is a shooting solve and integration).
    pub evaluations: usize,
    /// The evaluation at the returned parameters, with its Jacobian (the last accepted one;
    /// with [`LmOptions::defer_last_step`], the one before the converged step).
    pub evaluation: E,
    /// With [`LmOptions::defer_last_step`]: the converged step not taken (its parameters and
    /// evaluation, without the Jacobian).
    pub last_step: Option<(FitParams, E)>,
    /// The factors of the data rows at `evaluation`'s Jacobian that the solve computed (for a
    /// solve that continues from it, [`resume`]).
    factors: Vec<DataFactor>,
}

/// Minimise the cost of `problem` from `params` (updated in place to the solution).
pub fn minimise<P: LeastSquares>(
    problem: &P,
    params: &mut FitParams,
    opts: &LmOptions,
) -> Result<Report<P::Evaluation>, P::Error> {
    let ev = problem.linearise(params, None)?;
    let mut report = solve_factored(problem, params, ev, Vec::new(), opts)?;
    report.evaluations += 1;
    Ok(report)
}

/// [`minimise`] from `ev`, an evaluation with the Jacobian at `params` (for example the last
/// one of an earlier solve of a problem with the same residuals); `ev` is not counted among the
/// evaluations.
pub fn minimise_from<P: LeastSquares>(
    problem: &P,
    params: &mut FitParams,
    ev: P::Evaluation,
    opts: &LmOptions,
) -> Result<Report<P::Evaluation>, P::Error> {
    solve_factored(problem, params, ev, Vec::new(), opts)
}

/// [`minimise_from`] the solution of an earlier solve (`params`, the parameters it returned,
/// and its `report`, for example with other penalty weights over the same residuals), reusing
/// the factors of the data rows it computed at that evaluation's Jacobian (they depend on
/// neither the residuals nor the penalty). The same result as [`minimise_from`] from
/// `report.evaluation`, bit for bit; a step `report` left over ([`LmOptions::defer_last_step`])
/// is dropped.
pub fn resume<P: LeastSquares>(
    problem: &P,
    params: &mut FitParams,
    report: Report<P::Evaluation>,
    opts: &LmOptions,
) -> Result<Report<P::Evaluation>, P::Error> {
    let mut factors = report.factors;
    for f in &mut factors {
        f.generation = 0;
    }
    solve_factored(problem, params, report.evaluation, factors, opts)
}

/// Take the step [`LmOptions::defer_last_step`] left in `report` (if any): `params` become its
/// parameters and `report.evaluation` their evaluation with the Jacobian, as the solve would
/// have ended without the option.
pub fn take_last_step<P: LeastSquares>(
    problem: &P,
    params: &mut FitParams,
    report: &mut Report<P::Evaluation>,
) -> Result<(), P::Error> {
    if let Some((next, new)) = report.last_step.take() {
        report.factors.clear();
        *params = next;
        report.evaluation = problem.linearise(params, Some(&new))?;
        report.evaluations += 1;
    }
    Ok(())
}
