//! One evaluation of the fit: the shooting solve, the residuals at the comparison arc lengths
//! and, with the tangent integration, the exact Jacobian (the implicit function theorem folds
//! the base wrench in).

use nalgebra::{Const, DMatrix, DVector, Dyn, Matrix3, OMatrix, Vector3};

use super::{FitParams, FitProblem};
use crate::error::SolveError;
use crate::layout::{self, ModelKind, ParamLayout, TangentColumns};
use crate::math::so3;
use crate::rod::equations::{PointColumns, RodOde};
use crate::rod::integrate::{self, DynTangent};
use crate::rod::shooting::{self, BasePose, ShootingOptions, Vec6};
use crate::rod::state::{self, Block};

/// Newton iterations of the shooting solve at a solver's trial point (`fallback = false` in
/// [`FitProblem::evaluate_from`]; elsewhere [`ShootingOptions::new`]'s 30). The trial's guess is
/// the first-order prediction of the base wrench, whose error is second order in the step, so
/// Newton converges in a few iterations where the fit's linearisation holds; a trial that needs
/// more lies outside that region, and the solver's rejection (a shorter step) is cheaper than
/// the solve. The limit is the 99.5th percentile of the successful trial solves on the tuning
/// set (the stress scenarios at seeds 3–6 and the paper's at seeds 101–102: 35,860 solves, 99th
/// percentile 10 iterations); there, failing solves ran 30 iterations with line searches, about
/// 17 ms each.
pub const TRIAL_NEWTON_ITERATIONS: usize = 11;

/// One evaluation of the fit at some parameters.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// r_i = w_i (p(s_i) − d_i) \[m\]: w_i = 1, or the weight of the points' per-point
    /// 1-σ ([`ObservedPoints::weights`](crate::observed::ObservedPoints::weights)).
    pub residuals: Vec<Vector3<f64>>,
    /// ∂r_i/∂α_i [m/rad].
    pub d_alpha: Vec<Vector3<f64>>,
    /// p'(s_i), the rod tangent at the comparison arc lengths (= ∂r_i/∂s_i, nonzero even where
    /// ds_i/dα_i vanishes).
    pub rates: Vec<Vector3<f64>>,
    /// ∂r/∂globals, 3 N_p × (5 + q) (absent when not requested).
    pub jacobian: Option<DMatrix<f64>>,
    /// ∂z/∂globals of the solved base wrench z = (n0, m0), 6 × (5 + q), by the implicit
    /// function theorem (absent when the Jacobian was not requested).
    pub dz_dglobals: Option<DMatrix<f64>>,
    /// ∂c/∂z of the tip conditions at the solved base wrench (absent when the Jacobian was
    /// not requested): the start of the next shooting solve nearby.
    pub dc_dz: Option<shooting::Mat6>,
    /// The solved base wrench.
    pub z: Vec6,
    /// |c| of eq. (5) at this point \[N\] (moments / L).
    pub constraint_n: f64,
    /// Model point positions p(s_i) \[m\].
    pub model_points: Vec<Vector3<f64>>,
    /// The parameters at which `z` solves the shooting to its tolerance, if it does.
    pub solved_at: Option<SolvedAt>,
}

/// Where an evaluation's base wrench z solves the shooting to its tolerance, |c(z)| ≤ tol by
/// the plain integration on its stops: the load model and its globals (the base and the loads),
/// the stops (the comparison arc lengths) and the integration. A relinearisation there
/// ([`FitProblem::linearise_near`]) would find z converged at its first integration, so it
/// skips that integration (the same z, bit for bit).
#[derive(Debug, Clone, PartialEq)]
pub struct SolvedAt {
    model: ModelKind,
    globals: DVector<f64>,
    stops: Vec<f64>,
    method: crate::rod::Method,
}

/// Where the shooting of an evaluation starts.
#[derive(Debug, Clone, Copy)]
enum Start<'a> {
    /// From a guess (None: the small-deflection guess), with ∂c/∂z near it if known.
    Guess(Option<Vec6>, Option<&'a shooting::Mat6>),
    /// At a base wrench known to solve the shooting at these parameters ([`SolvedAt`]).
    Solved(Vec6),
}

/// What [`FitProblem::evaluate_from`] computes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum EvaluationKind {
    /// A solver's trial point: the residuals only, and a shooting solve that fails at once when
    /// it cannot converge from its guess in [`TRIAL_NEWTON_ITERATIONS`] (the solver rejects the
    /// step instead of paying for a continuation; [`ShootingOptions::fallback`]).
    Trial,
    /// The residuals, the shooting falling back to continuation if needed.
    Residuals,
    /// The residuals and the Jacobian (the tangent integration).
    Linearised,
}

/// The fitted shape at the comparison arc lengths.
struct Shape {
    model_points: Vec<Vector3<f64>>,
    rates: Vec<Vector3<f64>>,
    /// The tip conditions c.
    tip_c: Vec6,
    /// The tangent rows ∂p_i/∂(·) and ∂c/∂(·), with the Jacobian.
    rows: Option<(DMatrix<f64>, OMatrix<f64, nalgebra::Const<6>, nalgebra::Dyn>)>,
}

impl Evaluation {
    /// The shooting's start at a trial step `dg` of the globals from `current`, predicted by
    /// this linearisation: z + (∂z/∂g) dg (its error second order in the step; `current`'s z
    /// without ∂z/∂g), with this ∂c/∂z as the first Newton Jacobian.
    pub fn shooting_start(&self, current: &Evaluation, dg: &DVector<f64>) -> (Vec6, Option<shooting::Mat6>) {
        let z = match &self.dz_dglobals {
            Some(dz) => current.z + dz * dg,
            None => current.z,
        };
        (z, self.dc_dz)
    }

    /// The adequacy of a fit ending here ([`crate::selection::adequacy`]) against the noise of
    /// its data ([`crate::observed::ObservedPoints::noise`]), with `parameters` effective
    /// parameters.
    pub fn adequacy(&self, noise: &crate::noise::NoiseEstimate, parameters: f64) -> crate::selection::Adequacy {
        crate::selection::adequacy(noise, &self.residuals, &self.model_points, parameters)
    }
}

impl Evaluation {
    /// Σ |r_i|² \[m²\].
    pub fn sum_squares(&self) -> f64 {
        self.residuals.iter().map(|r| r.norm_squared()).sum()
    }
    /// RMS shape error √(Σ|r_i|²/N_p) \[m\] (the objective of eq. 1).
    pub fn rms_m(&self) -> f64 {
        (self.sum_squares() / self.residuals.len() as f64).sqrt()
    }
}

impl FitProblem {
    /// Like [`FitProblem::evaluate`] with the Jacobian, but its columns by forward finite
    /// differences of the residuals (one shooting solve and integration per global parameter,
    /// step 1e-7 relative): the naive alternative, for comparison in the benchmarks.
    pub fn evaluate_finite_differences(
        &self,
        layout: &ParamLayout,
        params: &FitParams,
        z_guess: Option<Vec6>,
    ) -> Result<Evaluation, SolveError> {
        let mut ev = self.evaluate(layout, params, z_guess, false)?;
        let np = ev.residuals.len();
        let mut jac = DMatrix::zeros(3 * np, layout.globals_len());
        let mut dz = DMatrix::zeros(6, layout.globals_len());
        for j in 0..layout.globals_len() {
            let h = 1e-7 * (1.0 + params.globals[j].abs());
            let mut p = params.clone();
            p.globals[j] += h;
            let e = self.evaluate(layout, &p, Some(ev.z), false)?;
            dz.column_mut(j).copy_from(&((e.z - ev.z) / h));
            for i in 0..np {
                let d = (e.residuals[i] - ev.residuals[i]) / h;
                jac.fixed_view_mut::<3, 1>(3 * i, j).copy_from(&d);
            }
        }
        ev.jacobian = Some(jac);
        ev.dz_dglobals = Some(dz);
        Ok(ev)
    }

    /// Evaluate residuals (and the Jacobian when `want_jacobian`), warm-starting the shooting
    /// solve from `z_guess`.
    pub fn evaluate(
        &self,
        layout: &ParamLayout,
        params: &FitParams,
        z_guess: Option<Vec6>,
        want_jacobian: bool,
    ) -> Result<Evaluation, SolveError> {
        let kind = if want_jacobian { EvaluationKind::Linearised } else { EvaluationKind::Residuals };
        self.evaluate_from(layout, params, z_guess, None, kind)
    }

    /// [`FitProblem::evaluate`] with ∂c/∂z near `z_guess` known (an earlier evaluation's
    /// [`Evaluation::dc_dz`]), which saves the shooting solve its first tangent integration.
    /// `kind` says what is computed and how hard the shooting tries ([`EvaluationKind`]).
    pub fn evaluate_from(
        &self,
        layout: &ParamLayout,
        params: &FitParams,
        z_guess: Option<Vec6>,
        dc_dz: Option<&shooting::Mat6>,
        kind: EvaluationKind,
    ) -> Result<Evaluation, SolveError> {
        self.evaluate_start(layout, params, Start::Guess(z_guess, dc_dz), kind)
    }

    /// [`FitProblem::evaluate`] with the Jacobian, the shooting started from `near` (an earlier
    /// evaluation): where `near` solved it at exactly these parameters ([`Evaluation::solved_at`],
    /// an accepted trial point), its z is taken without the shooting's check integration.
    pub fn linearise_near(
        &self,
        layout: &ParamLayout,
        params: &FitParams,
        near: &Evaluation,
    ) -> Result<Evaluation, SolveError> {
        let here = self.solved_at(layout, params);
        let start = if near.solved_at.as_ref() == Some(&here) {
            Start::Solved(near.z)
        } else {
            Start::Guess(Some(near.z), None)
        };
        self.evaluate_start(layout, params, start, EvaluationKind::Linearised)
    }

    /// The key of a shooting solved at `params` ([`SolvedAt`]).
    fn solved_at(&self, layout: &ParamLayout, params: &FitParams) -> SolvedAt {
        self.solved_key(layout, &params.globals, self.comparison_arc_lengths(params).0)
    }

    fn solved_key(&self, layout: &ParamLayout, globals: &DVector<f64>, stops: Vec<f64>) -> SolvedAt {
        SolvedAt { model: layout.model, globals: globals.clone(), stops, method: self.method }
    }

    fn evaluate_start(
        &self,
        layout: &ParamLayout,
        params: &FitParams,
        start: Start,
        kind: EvaluationKind,
    ) -> Result<Evaluation, SolveError> {
        let g = &params.globals;
        let base = self.base_pose(layout, g);
        let loads = self.loads(layout, g)?;
        let shoot = self.shooting_options(kind);
        let (s, ds) = self.comparison_arc_lengths(params);
        // Shoot on the step partition of the integration below (it stops at every s_i), so that
        // the tip conditions hold to the shooting tolerance for the residuals' discretisation.
        // Without the Jacobian, the shape at the s_i is that of the shooting's last integration.
        let (z, y0, at_stops, residual_n) = match start {
            Start::Guess(z_guess, dc_dz) => {
                let (sol, at_stops) =
                    shooting::solve_cantilever_with_stops(&self.rod, &base, &loads, &shoot, z_guess, dc_dz, &s)?;
                (sol.z(), sol.initial_state(&base), at_stops, sol.residual_n)
            }
            Start::Solved(z) => {
                let w = shooting::BaseWrench::from_z(&z);
                (z, base.initial_state(&w.force_n, &w.moment_nm), None, 0.0)
            }
        };
        let tol = shoot.tolerance * shooting::residual_scale_n(&self.rod, &loads);
        let solved_at = (residual_n <= tol).then(|| self.solved_key(layout, g, s.clone()));
        let tc = layout.tangent_columns();
        let point_columns = self.point_columns(layout, &tc);
        let mut ode = RodOde::new(&self.rod, &loads);
        ode.point_columns = &point_columns;
        if matches!(layout.model, ModelKind::Fourier { .. }) {
            ode.series_columns = Some(tc.model().start);
        }
        ode.tension_column = tc.tension_scale();
        let shape = match kind {
            EvaluationKind::Linearised => self.linearised_shape(&ode, layout, g, &base, y0, &s, tc.count())?,
            EvaluationKind::Trial | EvaluationKind::Residuals => self.shape(&ode, y0, at_stops, &s)?,
        };
        let Shape { model_points, rates, tip_c, rows } = shape;
        let mut residuals: Vec<Vector3<f64>> =
            model_points.iter().zip(&self.observed.points_m).map(|(p, d)| p - d).collect();
        let mut d_alpha: Vec<Vector3<f64>> = rates.iter().zip(&ds).map(|(r, d)| r * *d).collect();
        let (mut jacobian, dz_dglobals, dc_dz) = match rows {
            Some((p_rows, c_rows)) => {
                let (j, dz) = self.fold_jacobian(layout, g, &p_rows, &c_rows);
                (Some(j), Some(dz), Some(c_rows.fixed_columns::<6>(TangentColumns::WRENCH.start).into_owned()))
            }
            None => (None, None, None),
        };
        // Per-point 1-σ (the points' `sigma_m`): point i's rows weighted by w_i
        // ([`ObservedPoints::weights`]), so the residuals are w_i (p_i − d_i).
        if let Some(w) = self.observed.weights() {
            for (i, &wi) in w.iter().enumerate() {
                residuals[i] *= wi;
                d_alpha[i] *= wi;
                if let Some(j) = jacobian.as_mut() {
                    j.rows_mut(3 * i, 3).scale_mut(wi);
                }
            }
        }
        Ok(Evaluation {
            residuals,
            d_alpha,
            rates,
            jacobian,
            dz_dglobals,
            dc_dz,
            z,
            constraint_n: tip_c.norm(),
            model_points,
            solved_at,
        })
    }

    /// The shooting's options for an evaluation of `kind`: the fit's integrator; a trial
    /// point's solve gives up after [`TRIAL_NEWTON_ITERATIONS`] without falling back to
    /// continuation.
    fn shooting_options(&self, kind: EvaluationKind) -> ShootingOptions {
        let fallback = kind != EvaluationKind::Trial;
        let mut shoot = ShootingOptions::new(&self.rod);
        shoot.method = self.method;
        shoot.fallback = fallback;
        if !fallback {
            shoot.max_iterations = shoot.max_iterations.min(TRIAL_NEWTON_ITERATIONS);
        }
        shoot
    }

    /// The comparison arc lengths s_i(α_i) of the points and ds_i/dα_i.
    pub(crate) fn comparison_arc_lengths(&self, params: &FitParams) -> (Vec<f64>, Vec<f64>) {
        let l = self.rod.length_m;
        let h = self.observed.spacing_m(l);
        let nominal = self.observed.nominal_s_m(l);
        (0..self.observed.len()).map(|i| layout::s_of_alpha(nominal[i], params.alpha[i], h, l)).unzip()
    }

    /// The tangent columns of the point loads: none for the known loads, (c_x, c_y, σ) for each
    /// fitted force, (a, σ) for a directed one (its magnitude's column along d, world frame).
    fn point_columns(&self, layout: &ParamLayout, tc: &TangentColumns) -> Vec<PointColumns> {
        let n_known = self.known.point_loads().len();
        let forces = layout.forces();
        let mut point_columns = vec![PointColumns::default(); n_known + forces];
        for k in 0..forces {
            point_columns[n_known + k] = match (layout.directed(), self.direction) {
                (true, Some(d)) => {
                    let [a, sigma] = tc.directed(k);
                    PointColumns { sigma: Some(sigma), force: [None; 3], along: Some((a, d)) }
                }
                _ => {
                    let [cx, cy, sigma] = tc.force(k);
                    PointColumns { sigma: Some(sigma), force: [Some(cx), Some(cy), None], along: None }
                }
            };
        }
        point_columns
    }

    /// The shape at the comparison arc lengths `s` with its tangent rows: the state and its
    /// `ncol` tangent columns integrated from the base (δR0 = hat(ω) R0 for θx, θy; unit
    /// columns for the base wrench), ∂p/∂(·) at each s_i and ∂c/∂(·) at the tip.
    #[allow(clippy::too_many_arguments)]
    fn linearised_shape(
        &self,
        ode: &RodOde,
        layout: &ParamLayout,
        g: &DVector<f64>,
        base: &BasePose,
        y0: state::Y,
        s: &[f64],
        ncol: usize,
    ) -> Result<Shape, SolveError> {
        let l = self.rod.length_m;
        let np = s.len();
        let mut model_points = Vec::with_capacity(np);
        let mut rates = Vec::with_capacity(np);
        let mut p_rows = DMatrix::<f64>::zeros(3 * np, ncol);
        let mut c_rows = OMatrix::<f64, nalgebra::Const<6>, nalgebra::Dyn>::zeros(ncol);
        let mut d0 = OMatrix::<f64, nalgebra::Const<{ state::TDIM }>, nalgebra::Dyn>::zeros(ncol);
        // δR0 = hat(ω) R0 = R0 hat(R0ᵀ ω): ω = e_x for θx, Rx e_y for θy.
        let th = self.base_euler(layout, g);
        let rx = so3::euler_xyz_to_matrix(&Vector3::new(th.x, 0.0, 0.0));
        let r0t: Matrix3<f64> = base.rotation.transpose();
        for (j, w) in [Vector3::x(), rx * Vector3::y()].iter().enumerate() {
            let b = r0t * w;
            for c in 0..3 {
                d0[(Block::Theta.row() + c, j)] = b[c];
            }
        }
        for c in 0..3 {
            d0[(Block::N.row() + c, TangentColumns::WRENCH.start + c)] = 1.0;
            d0[(Block::M.row() + c, TangentColumns::WRENCH.start + 3 + c)] = 1.0;
        }
        let mut t = DynTangent { y: y0, d: d0 };
        let mut observe = |i: usize, si: f64, y: &state::Y, d: &OMatrix<f64, Const<{ state::TDIM }>, Dyn>| {
            model_points.push(state::p(y));
            rates.push(state::tangent_block(&ode.tangent_rate(si, si - 1e-9 * l, y), Block::P));
            for j in 0..ncol {
                let dp = state::tangent_block(&d.column(j), Block::P);
                for c in 0..3 {
                    p_rows[(3 * i + c, j)] = dp[c];
                }
            }
        };
        // The Fourier model: one propagator per step for all columns; others stage by stage.
        crate::rod::tangents::integrate_tangents(ode, self.method, &mut t, 0.0, l, s, &mut observe)?;
        let tip_c = shooting::tip_conditions(ode, &t.y);
        shooting::tip_condition_rows(ode, &t.y, &t.d, &mut c_rows);
        Ok(Shape { model_points, rates, tip_c, rows: Some((p_rows, c_rows)) })
    }

    /// The shape at the comparison arc lengths `s` without tangents: the shooting's last
    /// integration where it stopped at them (`at_stops`), else one more integration from `y0`.
    fn shape(
        &self,
        ode: &RodOde,
        y0: state::Y,
        at_stops: Option<shooting::StopStates>,
        s: &[f64],
    ) -> Result<Shape, SolveError> {
        let l = self.rod.length_m;
        let np = s.len();
        let mut model_points = Vec::with_capacity(np);
        let mut rates = Vec::with_capacity(np);
        let tip_c = if let Some(st) = at_stops {
            for (si, y) in s.iter().zip(&st.at_stops) {
                model_points.push(state::p(y));
                rates.push(state::tangent_block(&ode.tangent_rate(*si, si - 1e-9 * l, y), Block::P));
            }
            shooting::tip_conditions(ode, &st.tip)
        } else {
            let mut y = y0;
            integrate::integrate(ode, self.method, &mut y, 0.0, l, s, |_, si, st| {
                model_points.push(state::p(st));
                rates.push(state::tangent_block(&ode.tangent_rate(si, si - 1e-9 * l, st), Block::P));
            })?;
            shooting::tip_conditions(ode, &y)
        };
        Ok(Shape { model_points, rates, tip_c, rows: None })
    }

    /// (∂r/∂globals, ∂z/∂globals) from the tangent rows: identity for p0, the implicit z for
    /// the rest, and the chain rule σ(β).
    fn fold_jacobian(
        &self,
        layout: &ParamLayout,
        g: &DVector<f64>,
        p_rows: &DMatrix<f64>,
        c_rows: &OMatrix<f64, nalgebra::Const<6>, nalgebra::Dyn>,
    ) -> (DMatrix<f64>, DMatrix<f64>) {
        let np = self.observed.len();
        let tc = layout.tangent_columns();
        debug_assert_eq!(p_rows.ncols(), tc.count());
        // Columns w (everything but z): θx, θy, model columns.
        let w_cols: Vec<usize> = TangentColumns::TILT.chain(tc.model()).chain(tc.tension_scale()).collect();
        let cz = c_rows.fixed_columns::<6>(TangentColumns::WRENCH.start).into_owned();
        let cw = DMatrix::from_fn(6, w_cols.len(), |i, j| c_rows[(i, w_cols[j])]);
        let lu = cz.lu();
        let dz = DMatrix::from_fn(6, w_cols.len(), |i, j| {
            lu.solve(&cw.column(j).into_owned()).map(|v| -v[i]).unwrap_or(0.0)
        });
        // jw = P_w + P_z dz, column by column (six axpys each, in a fixed order on every CPU).
        let mut jw = DMatrix::zeros(3 * np, w_cols.len());
        for (j, &w) in w_cols.iter().enumerate() {
            let mut col = jw.column_mut(j);
            col.copy_from(&p_rows.column(w));
            for c in 0..6 {
                col.axpy(dz[(c, j)], &p_rows.column(TangentColumns::WRENCH.start + c), 1.0);
            }
        }
        let mut jac = DMatrix::zeros(3 * np, layout.globals_len());
        let mut dzg = DMatrix::zeros(6, layout.globals_len());
        if layout.fits_base() {
            for i in 0..np {
                for c in 0..3 {
                    jac[(3 * i + c, layout.p0().start + c)] = 1.0;
                }
            }
            let tilt = tc.folded(TangentColumns::TILT.start);
            jac.columns_mut(layout.theta().start, 2).copy_from(&jw.columns(tilt, 2));
            dzg.columns_mut(layout.theta().start, 2).copy_from(&dz.columns(tilt, 2));
        }
        if let (Some(j), Some(c)) = (layout.tension_scale(), tc.tension_scale()) {
            jac.column_mut(j).copy_from(&jw.column(tc.folded(c)));
            dzg.column_mut(j).copy_from(&dz.column(tc.folded(c)));
        }
        if let ModelKind::Fourier { .. } = layout.model {
            let (q, n) = (tc.folded(tc.model().start), layout.model_len());
            jac.columns_mut(layout.model().start, n).copy_from(&jw.columns(q, n));
            dzg.columns_mut(layout.model().start, n).copy_from(&dz.columns(q, n));
            return (jac, dzg);
        }
        // Model columns are ordered (c_x, c_y, σ) per force in the tangent (a, σ if directed);
        // map to the layout.
        let forces = layout.forces();
        let l = self.rod.length_m;
        if layout.directed() {
            for k in 0..forces {
                let (_, dsig) = layout::sigma_of_beta(g[layout.beta().start + k], self.keep_out_m, l);
                let [a, sigma] = tc.directed(k).map(|c| tc.folded(c));
                let (ja, jb) = (layout.magnitude().start + k, layout.beta().start + k);
                jac.column_mut(ja).copy_from(&jw.column(a));
                jac.column_mut(jb).copy_from(&(jw.column(sigma) * dsig));
                dzg.column_mut(ja).copy_from(&dz.column(a));
                dzg.column_mut(jb).copy_from(&(dz.column(sigma) * dsig));
            }
            return (jac, dzg);
        }
        for k in 0..forces {
            let (_, dsig) = layout::sigma_of_beta(g[layout.beta().start + k], self.keep_out_m, l);
            let [cx, cy, sigma] = tc.force(k).map(|c| tc.folded(c));
            jac.column_mut(layout.cx().start + k).copy_from(&jw.column(cx));
            jac.column_mut(layout.cy().start + k).copy_from(&jw.column(cy));
            jac.column_mut(layout.beta().start + k).copy_from(&(jw.column(sigma) * dsig));
            dzg.column_mut(layout.cx().start + k).copy_from(&dz.column(cx));
            dzg.column_mut(layout.cy().start + k).copy_from(&dz.column(cy));
            dzg.column_mut(layout.beta().start + k).copy_from(&(dz.column(sigma) * dsig));
        }
        (jac, dzg)
    }
}
