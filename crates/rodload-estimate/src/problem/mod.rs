//! The fit problem of eq. (1): residuals r_i = p(s_i; x) − d_i and their exact Jacobian.
//!
//! For each iterate the base wrench z = (n0, m0) is solved from the tip conditions c = 0
//! (eq. 5) by shooting, so the constraints hold at every accepted point. One integration of
//! the state with tangent columns `[θx, θy, n0 (3), m0 (3), q]` then gives ∂p_i/∂(·) at every
//! s_i and ∂c/∂(·) at the tip, and the implicit function theorem folds z in:
//!
//! ```text
//! dz/dw = −C_z⁻¹ C_w                  (w = θx, θy, q;  C = ∂c/∂(·))
//! ∂r_i/∂w = P_i,w + P_i,z dz/dw        ∂r_i/∂p0 = I        ∂r_i/∂α_i = p'(s_i) ds_i/dα_i
//! ```
//! The fit never sees a scenario's pegs or true loads: only the rod, its nominal base pose,
//! the known loads and the observed points.
//!
//! The parts: this module (the setup, the problem, its base and its loads), `evaluate` (one
//! evaluation: the shooting, the residuals, the exact Jacobian) and `penalty` (the Fourier
//! penalties' weights and rows).

use nalgebra::{DVector, Vector3};

use super::layout::{self, ModelKind, ParamLayout};
use super::observed::ObservedPoints;
use crate::error::{EstimateError, SolveError};
use crate::math::so3;
use crate::rod::integrate::Method;
use crate::rod::shooting::{BasePose, Vec6};
use crate::rod::state;
use crate::rod::{FourierSeries, Frame, LoadSet, PointLoad, Rod};

mod evaluate;
mod penalty;

pub use evaluate::{Evaluation, EvaluationKind, TRIAL_NEWTON_ITERATIONS};
pub use penalty::{
    FourierPenalty, FourierWeights, PenaltyModel, clamp_weight, roughness_weight, sparsity_epsilon_n_per_m,
    sparsity_psi, sparsity_samples_s_m, sparsity_weight,
};

/// What the estimator may know of a rod besides its observed points: the rod, its clamp and the
/// known loads. The app builds it (`Scenario::fit_setup`); the estimator never sees a scenario,
/// its pegs, true loads or observation settings.
#[derive(Debug, Clone)]
pub struct FitSetup {
    /// The rod.
    pub rod: Rod,
    /// Nominal clamp position p(0) \[m\].
    pub base_position_m: Vector3<f64>,
    /// Nominal clamp orientation as x-y-z Euler angles \[rad\] (the fit's base parameters;
    /// R(0) is derived from them, [`BasePose::from_euler_xyz`]).
    pub base_euler_xyz_rad: Vector3<f64>,
    /// The clamp's pose is exact (not fitted).
    pub base_known: bool,
    /// Known loads (gravity, a known tip wrench).
    pub known: LoadSet,
}

/// Everything the estimator knows: the rod, its nominal clamp, known loads, the data.
#[derive(Debug, Clone)]
pub struct FitProblem {
    /// The rod.
    pub rod: Rod,
    /// Nominal base pose (the starting point of the registration).
    pub base: BasePose,
    /// Nominal base Euler angles \[rad\]; θz stays fixed (roll gauge).
    pub base_euler_xyz_rad: Vector3<f64>,
    /// Known loads (gravity, a known tip wrench, …), added to the model's.
    pub known: LoadSet,
    /// The observed points.
    pub observed: ObservedPoints,
    /// Integrator of the fit.
    pub method: Method,
    /// Keep-out near the clamp: point forces lie in [keep_out_m, L] \[m\].
    pub keep_out_m: f64,
    /// The clamp's pose is known (`base` exactly): the fit has no base parameters.
    pub base_known: bool,
    /// `--fit-tension`: a common scale κ of the tendons' tensions is fitted (T13; the known
    /// tendons' `tension_n` are then the command). Off by default ([`FitProblem::new`]).
    pub fit_tension: bool,
    /// A known direction of every point force (world frame, unit; `--direction`): the point
    /// forces are F_k = a_k d ([`ModelKind::Directed`]), 2 unknowns each. None: the paper's
    /// local components (eq. 8).
    pub direction: Option<Vector3<f64>>,
    /// A bound on every point force's magnitude, |F_k| ≤ F_max \[N\] (`--max-force-n`): a
    /// constraint of the fit ([`FitProblem::project_forces`]). None: unbounded.
    pub max_force_n: Option<f64>,
}

/// The current unknowns (the solver's: the globals named by [`ParamLayout`], p0, θx, θy, q,
/// and the arc-length offsets α_1 … α_Np, α_1 staying 0).
pub use crate::least_squares::FitParams;

impl FitProblem {
    /// The fit problem of `setup` (everything the estimator may know besides the points):
    /// RK4 with `steps` steps; no Fourier penalties (set them for the Fourier model).
    pub fn new(setup: FitSetup, observed: ObservedPoints, steps: usize, keep_out_m: f64) -> Self {
        let l = setup.rod.length_m;
        Self {
            rod: setup.rod,
            base: BasePose::from_euler_xyz(setup.base_position_m, &setup.base_euler_xyz_rad),
            base_euler_xyz_rad: setup.base_euler_xyz_rad,
            known: setup.known,
            observed,
            method: Method::rk4_steps(l, steps),
            keep_out_m,
            base_known: setup.base_known,
            fit_tension: false,
            direction: None,
            max_force_n: None,
        }
    }

    /// `g` with every point force's components projected onto |F_k| ≤ F_max
    /// ([`FitProblem::max_force_n`]): (c_x, c_y) scaled onto the disc of radius F_max, a directed
    /// force's a clamped to [−F_max, F_max]; None when there is no bound or `g` satisfies it.
    pub fn project_forces(&self, layout: &ParamLayout, g: &DVector<f64>) -> Option<DVector<f64>> {
        let bound = self.max_force_n?;
        let mut out: Option<DVector<f64>> = None;
        for k in 0..layout.forces() {
            let (c1, c2) = layout.components(g, k);
            let magnitude = c1.hypot(c2);
            if magnitude > bound {
                let scale = bound / magnitude;
                let (first, second) = layout.component_columns(k);
                let p = out.get_or_insert_with(|| g.clone());
                p[first] = c1 * scale;
                if let Some(j) = second {
                    p[j] = c2 * scale;
                }
            }
        }
        out
    }

    /// `jac` with the magnitude direction u of every force at its bound held, J ← J − (J u) uᵀ,
    /// where the cost would rather grow the force (uᵀJᵀr < 0, `res` the residuals r): u is
    /// (c_x, c_y)/|c| on its two columns, sign(a) on a directed force's. None: nothing held.
    pub fn hold_bound_forces(
        &self,
        layout: &ParamLayout,
        g: &DVector<f64>,
        jac: &nalgebra::DMatrix<f64>,
        res: &[Vector3<f64>],
    ) -> Option<nalgebra::DMatrix<f64>> {
        self.max_force_n?;
        let mut out: Option<nalgebra::DMatrix<f64>> = None;
        for k in (0..layout.forces()).filter(|&k| self.at_force_bound(layout, g, k)) {
            let (c1, c2) = layout.components(g, k);
            let mag = c1.hypot(c2);
            let (first, second) = layout.component_columns(k);
            let cols: Vec<(usize, f64)> =
                std::iter::once((first, c1 / mag)).chain(second.map(|j| (j, c2 / mag))).collect();
            let j = out.as_ref().unwrap_or(jac);
            let ju = cols.iter().fold(DVector::zeros(j.nrows()), |acc, &(c, w)| acc + j.column(c) * w);
            let outward: f64 = res.iter().enumerate().map(|(i, r)| r.dot(&ju.fixed_rows::<3>(3 * i))).sum();
            if outward < 0.0 {
                let m = out.get_or_insert_with(|| jac.clone());
                for &(c, w) in &cols {
                    let mut col = m.column_mut(c);
                    col.axpy(-w, &ju, 1.0);
                }
            }
        }
        out
    }

    /// Whether point force k of `g` is at the bound F_max (to 1e-9 of it).
    pub fn at_force_bound(&self, layout: &ParamLayout, g: &DVector<f64>, k: usize) -> bool {
        let (c1, c2) = layout.components(g, k);
        self.max_force_n.is_some_and(|b| c1.hypot(c2) >= b * (1.0 - 1e-9))
    }

    /// The unknowns of one point force: 3 (c_x, c_y, σ), or 2 (a, σ) along a known direction.
    pub fn params_per_force(&self) -> usize {
        if self.direction.is_some() { 2 } else { 3 }
    }

    /// The box of the arc-length offsets at `params`: each point within half a spacing of its
    /// nominal arc length, and in [0, L].
    pub(crate) fn offset_box(&self, params: &FitParams) -> crate::least_squares::OffsetBox {
        let l = self.rod.length_m;
        let h = self.observed.spacing_m(l);
        crate::least_squares::OffsetBox::new(self.observed.nominal_s_m(l), h, (0.0, l), &params.alpha)
    }

    /// The parameter layout of `model` for this problem (base fitted unless known). With a
    /// known direction ([`FitProblem::direction`]) the point forces of `ModelKind::Dirac` are
    /// directed ([`ModelKind::Directed`]).
    pub fn layout(&self, model: ModelKind) -> ParamLayout {
        let model = match (model, self.direction) {
            (ModelKind::Dirac { forces }, Some(_)) => ModelKind::Directed { forces },
            (m, _) => m,
        };
        ParamLayout {
            points: self.observed.len(),
            model,
            base: layout::BaseParams::of(self.base_known),
            tension: self.fit_tension,
        }
    }

    /// Write the start of the base parameters into `g` (nothing when the base is known): the
    /// nominal pose of the rod file, unless the data contradict it — the first point more than
    /// 10% of L from the nominal base position, or the chord from it to the point at about 5% of
    /// the points more than 0.5 rad from the nominal base tangent R0 e_z — in which case the
    /// start is the first point and the tilt that turns e_z onto that chord (R0 e_z =
    /// (sin θy, −sin θx cos θy, cos θx cos θy), the roll kept), so that any rigid frame of the
    /// points gives the same loads.
    pub fn set_base_start(&self, layout: &ParamLayout, g: &mut DVector<f64>) {
        if !layout.fits_base() {
            return;
        }
        let (p0, euler) = self.base_start();
        g.rows_mut(layout.p0().start, 3).copy_from(&p0);
        g[layout.theta().start] = euler.x;
        g[layout.theta().start + 1] = euler.y;
    }

    /// With a known base, whether the data agree with it: the first point must lie within
    /// s_0 + 2 h + 5 σ̂ of the clamp (s_0 its measured arc length if given, else 0; h the nominal spacing, σ̂ the noise RMS of
    /// [`crate::noise::NoiseEstimate`]: the first point is at most h/2 along the rod from the
    /// clamp, and noise rarely moves it 5 σ̂). Points farther off are in another frame, or
    /// begin past an unobserved base: a fit held to the known clamp would explain that offset
    /// with huge loads next to it.
    pub fn check_known_base(&self) -> Result<(), EstimateError> {
        if !self.base_known {
            return Ok(());
        }
        let first = self.observed.points_m[0];
        let off = (first - self.base.position_m).norm();
        let h = self.observed.spacing_m(self.rod.length_m);
        let sigma = self.observed.noise().rms_m();
        let (_, s0) = self.observed.arc_range_m(self.rod.length_m);
        let limit = s0 + 2.0 * h + 5.0 * sigma;
        if off > limit {
            let p = self.base.position_m;
            return Err(EstimateError::BadOption {
                name: "known base",
                value: format!("clamp at ({:.4}, {:.4}, {:.4}) m", p.x, p.y, p.z),
                reason: format!(
                    "the first point is {off:.4} m from the known clamp (at most {limit:.4} m expected: its arc \
                     length, two point spacings and 5 × the noise): the points are in another frame, or begin past the \
                     clamp (give each point's arc length in an `s_m` column). Fit the base instead, or give the \
                     clamp's pose in the rod file's [base]"
                ),
            });
        }
        Ok(())
    }

    /// The start of the base pose (see [`FitProblem::set_base_start`]): position \[m\] and Euler
    /// angles \[rad\].
    pub fn base_start(&self) -> (Vector3<f64>, Vector3<f64>) {
        let nominal = (self.base.position_m, self.base_euler_xyz_rad);
        let pts = &self.observed.points_m;
        let n = pts.len();
        if n < 3 {
            return nominal;
        }
        let k = ((0.05 * (n - 1) as f64).round() as usize).clamp(2, n - 1);
        let Some(t) = (pts[k] - pts[0]).try_normalize(1e-300) else { return nominal };
        let t_nominal = self.base.rotation * Vector3::z();
        let off = (pts[0] - self.base.position_m).norm();
        if t.dot(&t_nominal) >= 0.5f64.cos() && off <= 0.1 * self.rod.length_m {
            return nominal;
        }
        let theta_y = t.x.clamp(-1.0, 1.0).asin();
        let theta_x = (-t.y).atan2(t.z);
        (pts[0], Vector3::new(theta_x, theta_y, self.base_euler_xyz_rad.z))
    }

    /// Base Euler angles of the parameters \[rad\] (θz held at its nominal value; all nominal
    /// when the base is known).
    pub fn base_euler(&self, layout: &ParamLayout, g: &DVector<f64>) -> Vector3<f64> {
        if !layout.fits_base() {
            return self.base_euler_xyz_rad;
        }
        let th = g.rows(layout.theta().start, 2);
        Vector3::new(th[0], th[1], self.base_euler_xyz_rad.z)
    }

    /// Base pose of the parameters (θz held at its nominal value; the nominal pose when the
    /// base is known).
    pub fn base_pose(&self, layout: &ParamLayout, g: &DVector<f64>) -> BasePose {
        if !layout.fits_base() {
            return self.base;
        }
        let p0 = g.rows(layout.p0().start, 3);
        BasePose {
            position_m: Vector3::new(p0[0], p0[1], p0[2]),
            rotation: so3::euler_xyz_to_matrix(&self.base_euler(layout, g)),
        }
    }

    /// The rod state at s = 0 of the parameters with the solved base wrench `z` of their
    /// evaluation (to sample the fitted rod without solving it again).
    pub fn initial_state(&self, layout: &ParamLayout, g: &DVector<f64>, z: &Vec6) -> state::Y {
        self.base_pose(layout, g).initial_state_of(&crate::rod::BaseWrench::from_z(z))
    }

    /// The unknowns besides the load model's: the base pose's (5, or 0 when known) and the
    /// tension scale φ with `--fit-tension`. What the points' budget of unknowns
    /// ([`layout::max_forces`], [`layout::max_fourier_order`]) leaves the loads is counted after them.
    pub fn fixed_unknowns(&self) -> usize {
        layout::BaseParams::of(self.base_known).len() + usize::from(self.fit_tension)
    }

    /// The unknowns of one point force: (c_x, c_y, β), or (a, β) along a known direction.
    pub fn unknowns_per_force(&self) -> usize {
        self.layout(ModelKind::Dirac { forces: 1 }).model_len()
    }

    /// The tension scale κ = e^φ of the parameters (T13): 1 unless fitted.
    pub fn tension_scale(&self, layout: &ParamLayout, g: &DVector<f64>) -> f64 {
        layout.tension_scale().map_or(1.0, |j| g[j].exp())
    }

    /// The known tendons at the parameters: each `tension_n` times the tension scale κ when it
    /// is fitted (T13), else as given.
    pub fn tendons(&self, layout: &ParamLayout, g: &DVector<f64>) -> Vec<crate::rod::Tendon> {
        let mut tendons = self.known.tendons().to_vec();
        if layout.tension_scale().is_some() {
            let kappa = self.tension_scale(layout, g);
            for t in &mut tendons {
                t.tension_n *= kappa;
            }
        }
        tendons
    }

    /// The model's point forces (local frame, the paper's eq. 8; or a_k d in the world frame
    /// along a known direction) plus the known loads.
    pub fn loads(&self, layout: &ParamLayout, g: &DVector<f64>) -> Result<LoadSet, SolveError> {
        let l = self.rod.length_m;
        let forces = layout.forces();
        let mut points = self.known.point_loads().to_vec();
        for k in 0..forces {
            let (sigma, _) = layout::sigma_of_beta(g[layout.beta().start + k], self.keep_out_m, l);
            let (c1, c2) = layout.components(g, k);
            let (force_n, frame) = match (layout.directed(), self.direction) {
                (true, Some(d)) => (c1 * d, Frame::Global),
                _ => (Vector3::new(c1, c2, 0.0), Frame::Local),
            };
            points.push(PointLoad { s_m: sigma, force_n, moment_nm: Vector3::zeros(), frame });
        }
        let loads = LoadSet::new(l, points, self.known.distributed_loads().to_vec(), *self.known.tip())?
            .with_tendons(l, self.tendons(layout, g))?;
        Ok(match layout.model {
            ModelKind::Fourier { order } => loads.with_series(FourierSeries {
                order,
                length_m: l,
                coefficients: g.rows(layout.model().start, layout.model_len()).iter().copied().collect(),
            })?,
            ModelKind::Dirac { .. } | ModelKind::Directed { .. } => loads,
        })
    }
}
