//! One fit with every point force held at a given arc length: the point-force layout of
//! eq. (10) with β fixed, so the unknowns are the base registration, the offsets α and the
//! components (c_x, c_y) of each force.
//!
//! ```text
//! g_full = [ p0 θx θy | c_x (N) | c_y (N) | β (N) ]      (layout::ParamLayout, Dirac)
//! g_held = [ p0 θx θy | c_x (N) | c_y (N) ]              β_k = β(s_k) held
//! ∂r/∂g_held = the first 5 + 2N (or 2N) columns of ∂r/∂g_full
//! ```
//! The β columns are last in the layout, so the held problem's Jacobian is a leading block of
//! the full one: the same exact tangent integration, the β columns dropped.

use nalgebra::DVector;

use crate::conditioning::{self, FitUncertainty, LoadUncertainty};
use crate::dirac::{DiracFit, forces_of};
use crate::error::{EstimateError, SolveError};
use crate::layout::{self, ModelKind, ParamLayout};
use crate::least_squares::{self, LeastSquares, NoPenalty, OffsetBox};
use crate::problem::{Evaluation, EvaluationKind, FitParams, FitProblem, FourierWeights};
use crate::rod::shooting::{Mat6, Vec6};
use crate::solver::LmOptions;

/// The fit of [`fit_held`]: a [`DiracFit`] of the full layout (β at the held arc lengths) whose
/// evaluation carries the held Jacobian (its leading 5 + 2N columns; 2N with a known base)
/// until [`HeldFit::full_jacobian`].
#[derive(Debug, Clone)]
pub struct HeldFit {
    /// The candidate (an index into the candidates' arc lengths) of each force, in layout order.
    pub discs: Vec<usize>,
    /// The fit, in the full point-force layout (β at the held arc lengths).
    pub fit: DiracFit,
}

impl HeldFit {
    /// Σ|r_i|² \[m²\].
    pub fn rss_m2(&self) -> f64 {
        self.fit.report.evaluation.sum_squares()
    }

    /// The fit with its evaluation's Jacobian over all of the layout's columns (one more
    /// linearisation at the solution), as every other point-force fit carries it.
    pub fn full_jacobian(mut self, problem: &FitProblem) -> Result<Self, EstimateError> {
        let f = &self.fit;
        let ev = problem.evaluate(&f.layout, &f.params, Some(f.report.evaluation.z), true)?;
        self.fit.report.evaluation = ev;
        Ok(self)
    }
}

impl HeldFit {
    /// Each force's components (c_x, c_y) \[N\], in layout order.
    pub fn components(&self) -> Vec<(f64, f64)> {
        let (g, lay) = (&self.fit.params.globals, &self.fit.layout);
        (0..self.discs.len()).map(|k| (g[lay.cx().start + k], g[lay.cy().start + k])).collect()
    }

    /// The 1-σ of the loads and the resultant with the locations held (before
    /// [`HeldFit::full_jacobian`]): the conditioning and the covariance
    /// σ̂² (J̃ᵀJ̃)⁻¹ of the held unknowns ([`conditioning::analyse`] of the held Jacobian, the
    /// offsets eliminated; σ̂ the told noise, or RSS / (n_eff − 5 − 2N)), propagated to |c_k| and
    /// |n(0)|. No location σ (`s_sd_m` None): the disc is a choice ([`super::DiscChoice`] says
    /// how sure it is). The white covariance only: no correlated-residual sandwich.
    pub fn uncertainty(&self, problem: &FitProblem) -> Option<FitUncertainty> {
        let f = &self.fit;
        let ev = &f.report.evaluation;
        let (nb, n) = (f.layout.base_len(), self.discs.len());
        let held_len = nb + 2 * n;
        if ev.jacobian.as_ref()?.ncols() != held_len {
            return None;
        }
        let g = &f.params.globals;
        let held = FitParams { globals: g.rows(0, held_len).into_owned(), alpha: f.params.alpha.clone() };
        let c = conditioning::analyse(problem, &f.layout, &FourierWeights::NONE, &held, ev)?;
        let l = problem.rod.length_m;
        let mut loads: Vec<LoadUncertainty> = (0..n)
            .map(|k| {
                let (cx, cy) = (g[nb + k], g[nb + n + k]);
                let mag = cx.hypot(cy);
                let mut grad = DVector::zeros(held_len);
                if mag > 0.0 {
                    grad[nb + k] = cx / mag;
                    grad[nb + n + k] = cy / mag;
                }
                let (s_m, _) = layout::sigma_of_beta(g[f.layout.beta().start + k], problem.keep_out_m, l);
                LoadUncertainty {
                    s_m,
                    s_sd_m: None,
                    magnitude_n: mag,
                    magnitude_sd_n: c.sd(&grad),
                    magnitude_bias_n: None,
                    magnitude_sd_exact_n: None,
                }
            })
            .collect();
        loads.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
        let resultant_sd_n = conditioning::resultant_sd_n(&c, ev);
        Some(FitUncertainty::unpenalised(c, loads, resultant_sd_n))
    }
}

/// The held problem as a [`LeastSquares`] problem.
struct Held<'a> {
    problem: &'a FitProblem,
    layout: ParamLayout,
    beta: Vec<f64>,
    z_first: Option<Vec6>,
}

impl Held<'_> {
    /// Number of held unknowns (base and components).
    fn held_len(&self) -> usize {
        self.layout.base_len() + 2 * self.layout.forces()
    }

    /// The full parameters of the held ones.
    fn full(&self, params: &FitParams) -> FitParams {
        let n = self.held_len();
        let mut g = DVector::zeros(self.layout.globals_len());
        g.rows_mut(0, n).copy_from(&params.globals);
        for (k, b) in self.beta.iter().enumerate() {
            g[self.layout.beta().start + k] = *b;
        }
        FitParams { globals: g, alpha: params.alpha.clone() }
    }

    /// An evaluation of the full layout with its derivative columns cut to the held ones.
    fn held(&self, mut ev: Evaluation) -> Evaluation {
        let n = self.held_len();
        ev.jacobian = ev.jacobian.map(|j| j.columns(0, n).into_owned());
        ev.dz_dglobals = ev.dz_dglobals.map(|d| d.columns(0, n).into_owned());
        ev
    }
}

impl LeastSquares for Held<'_> {
    type Evaluation = Evaluation;
    type Start = (Vec6, Option<Mat6>);
    type Penalty = NoPenalty;
    type Error = SolveError;

    fn trial(&self, params: &FitParams, start: &Self::Start) -> Result<Evaluation, SolveError> {
        let full = self.full(params);
        self.problem.evaluate_from(&self.layout, &full, Some(start.0), start.1.as_ref(), EvaluationKind::Trial)
    }

    fn linearise(&self, params: &FitParams, near: Option<&Evaluation>) -> Result<Evaluation, SolveError> {
        let full = self.full(params);
        let ev = match near {
            Some(e) => self.problem.linearise_near(&self.layout, &full, e)?,
            None => self.problem.evaluate(&self.layout, &full, self.z_first, true)?,
        };
        Ok(self.held(ev))
    }

    fn trial_start(&self, current: &Evaluation, linearised: &Evaluation, dg: &DVector<f64>) -> Self::Start {
        linearised.shooting_start(current, dg)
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
}

/// Fit forces held at the candidates `discs` (indices into `candidates_s_m`, each in
/// [keep_out_m, L]) from `start`'s registration, offsets and base wrench, force k starting
/// from `components[k]` (c_x, c_y) \[N\] where given, else from zero.
pub fn fit_held(
    problem: &FitProblem,
    candidates_s_m: &[f64],
    discs: &[usize],
    (start, components): (&HeldFit, &[(f64, f64)]),
    opts: &LmOptions,
) -> Result<HeldFit, EstimateError> {
    let l = problem.rod.length_m;
    let n = discs.len();
    let layout = problem.layout(ModelKind::Dirac { forces: n });
    let beta: Vec<f64> =
        discs.iter().map(|&d| layout::beta_of_sigma(candidates_s_m[d], problem.keep_out_m, l)).collect();
    let nb = layout.base_len();
    let mut g = DVector::zeros(nb + 2 * n);
    let prev = &start.fit;
    g.rows_mut(0, nb).copy_from(&prev.params.globals.rows(0, nb));
    for (k, &(cx, cy)) in components.iter().take(n).enumerate() {
        g[nb + k] = cx;
        g[nb + n + k] = cy;
    }
    let mut params = FitParams { globals: g, alpha: prev.params.alpha.clone() };
    let held = Held { problem, layout, beta, z_first: Some(prev.report.evaluation.z) };
    let report = least_squares::minimise(&held, &mut params, opts)?;
    let params = held.full(&params);
    let forces = forces_of(problem, &layout, &params, &report.evaluation.z)?;
    Ok(HeldFit { discs: discs.to_vec(), fit: DiracFit { layout, params, report, forces } })
}

/// The registration-only fit as a [`HeldFit`] without forces (the start of every search).
pub fn unloaded(problem: &FitProblem, opts: &LmOptions) -> Result<HeldFit, EstimateError> {
    Ok(HeldFit { discs: Vec::new(), fit: crate::dirac::fit_unloaded(problem, opts)? })
}
