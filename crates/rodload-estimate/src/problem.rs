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

use nalgebra::{Const, DMatrix, DVector, Dyn, Matrix3, OMatrix, Vector3};

use super::layout::{self, ModelKind, ParamLayout, TangentColumns};
use super::observed::ObservedPoints;
use crate::error::{EstimateError, SolveError};
use crate::math::so3;
use crate::rod::equations::{PointColumns, RodOde};
use crate::rod::integrate::{self, DynTangent, Method};
use crate::rod::shooting::{self, BasePose, ShootingOptions, Vec6};
use crate::rod::state::{self, Block};
use crate::rod::{FourierSeries, Frame, LoadSet, PointLoad, Rod};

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
}

/// The smoothed L1 norm of the sparsity penalty, ψ(f) = |f|² / (|f|² + ε²)^{1/2}: |f| − O(ε²/|f|)
/// for |f| ≫ ε, |f|²/ε near 0. Written as a squared residual |w(f) f|² with
/// w(f) = (|f|² + ε²)^{-1/4}, so that Gauss–Newton sees its exact Jacobian.
pub fn sparsity_psi(f: f64, eps: f64) -> f64 {
    f * f / f.hypot(eps)
}

/// The Fourier model's penalty weights: what a penalised Fourier fit minimises besides the
/// data's Σ|r_i|² (all 0: no penalty; the point-force model has none). A fit's weights belong
/// to its model, not to the problem: each Fourier candidate carries its own
/// ([`crate::fourier::FourierFit::weights`]), set by the named rules from a
/// [`FourierPenalty`] ([`FourierWeights::of`]).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FourierWeights {
    /// Weight w of the roughness penalty w² ∫ |f'(s)|² ds [m^2.5/N]; 0 switches it off. See
    /// [`roughness_weight`].
    pub roughness: f64,
    /// Weight of the clamp prior, which pulls f(s) towards 0 on [0, keep_out_m] (rows w_c f(s_j)
    /// at 8 points there) [m²/N]; 0 switches it off. See [`clamp_weight`].
    pub clamp: f64,
    /// Weight λ of the sparsity penalty λ ∫ ψ(|f(s)|) ds, a smoothed L1 norm of the load
    /// [m²/N]; 0 switches it off. See [`sparsity_weight`] and [`sparsity_psi`].
    pub sparsity: f64,
    /// The smoothing ε of the sparsity penalty [N/m] (|f| ≫ ε: ψ ≈ |f|).
    pub sparsity_epsilon_n_per_m: f64,
    /// Multipliers of the sparsity weight at its 4N + 1 samples (see
    /// [`crate::prune::fit_pruned`]); empty: all 1.
    pub sparsity_sample_weights: Vec<f64>,
}

impl FourierWeights {
    /// No penalty (the point-force model's, and an unpenalised Fourier fit's).
    pub const NONE: Self = Self {
        roughness: 0.0,
        clamp: 0.0,
        sparsity: 0.0,
        sparsity_epsilon_n_per_m: 0.0,
        sparsity_sample_weights: Vec::new(),
    };

    /// [`FourierWeights::NONE`], borrowed for as long as needed.
    pub fn none() -> &'static Self {
        static NONE: FourierWeights = FourierWeights::NONE;
        &NONE
    }

    /// The weights of `penalty` for `problem` by their named rules ([`clamp_weight`],
    /// [`roughness_weight`] with τ, [`sparsity_weight`] with ρ, [`sparsity_epsilon_n_per_m`]),
    /// from the noise RMS estimated from the points ([`crate::selection::noise_rms_m`]).
    pub fn of(problem: &FitProblem, penalty: FourierPenalty) -> Self {
        let noise = crate::selection::noise_rms_m(&problem.observed.points_m);
        let (rod, n) = (&problem.rod, problem.observed.len());
        Self {
            roughness: roughness_weight(rod, n, noise, penalty.tau),
            clamp: clamp_weight(rod, n, noise),
            sparsity: sparsity_weight(rod, n, noise, penalty.rho),
            sparsity_epsilon_n_per_m: sparsity_epsilon_n_per_m(rod),
            sparsity_sample_weights: Vec::new(),
        }
    }
}

/// The dimensionless settings of the Fourier model's penalties: roughness τ
/// ([`roughness_weight`]), sparsity ρ ([`sparsity_weight`]) and the significance z below which
/// a lobe is pruned ([`crate::prune::fit_pruned`], only with ρ > 0); 0 switches any off.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FourierPenalty {
    /// Roughness τ.
    pub tau: f64,
    /// Sparsity ρ.
    pub rho: f64,
    /// Pruning significance z (lobe integral / its 1-σ).
    pub prune_z: f64,
}

impl FourierPenalty {
    /// The default (`estimate`, `run`, `sweep`): sparse with a light roughness penalty, chosen
    /// on the tuning set `scenarios/tuning/` (README, "The Fourier estimator"), and lobes
    /// below 3 σ pruned (the conventional significance; on the tuning set the criterion is flat
    /// from z = 3 to 5, and at 6 real second loads start to go).
    pub const DEFAULT: Self = Self { tau: 1e-4, rho: 0.03, prune_z: 3.0 };
    /// Roughness only (the earlier default): about 4× faster, much less accurate on point loads.
    pub const ROUGHNESS_ONLY: Self = Self { tau: 0.003, rho: 0.0, prune_z: 0.0 };

    /// Check that each setting is finite and ≥ 0 (0 switches it off).
    pub fn check(&self) -> Result<(), EstimateError> {
        for (name, v) in [("roughness_tau", self.tau), ("sparsity", self.rho), ("prune_z", self.prune_z)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(EstimateError::BadOption {
                    name,
                    value: v.to_string(),
                    reason: "must be ≥ 0 (0 switches the penalty off)".into(),
                });
            }
        }
        Ok(())
    }
}

/// The named rule for the clamp prior of the Fourier model: a load of E I/L³ (the force scale
/// per length) over the keep-out costs as much as the data's noise budget N_p σ̂².
pub fn clamp_weight(rod: &Rod, points: usize, noise_rms_m: f64) -> f64 {
    let k = rod.stiffness();
    let l = rod.length_m;
    let f = k.k_bt.x.min(k.k_bt.y) / l.powi(3);
    noise_rms_m * (points as f64).sqrt() / (f * (2.0 * CLAMP_SAMPLES as f64).sqrt())
}

/// Points of the clamp prior.
const CLAMP_SAMPLES: usize = 8;
/// Samples of the sparsity penalty per Fourier order (uniform on [0, L]; 4 per half period of
/// the highest term).
const SPARSITY_SAMPLES_PER_ORDER: usize = 4;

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

/// Arc lengths of the sparsity penalty's samples for a Fourier model of order `order` \[m\].
pub fn sparsity_samples_s_m(order: usize, length_m: f64) -> Vec<f64> {
    let n = SPARSITY_SAMPLES_PER_ORDER * order + 1;
    let ds = length_m / (n - 1) as f64;
    (0..n).map(|j| ds * j as f64).collect()
}

/// The named rule for the sparsity weight: a total load of E I / L² (the rod's force scale,
/// [`Rod::force_scale_n`]) costs `rho` times the data's noise budget N_p σ̂²:
/// λ = ρ N_p σ̂² / (E I / L²) [m²/N].
pub fn sparsity_weight(rod: &Rod, points: usize, noise_rms_m: f64, rho: f64) -> f64 {
    rho * points as f64 * noise_rms_m * noise_rms_m / rod.force_scale_n()
}

/// The smoothing ε of the sparsity penalty: 1% of the force-per-length scale E I / L³ [N/m].
pub fn sparsity_epsilon_n_per_m(rod: &Rod) -> f64 {
    0.01 * rod.force_scale_n() / rod.length_m
}

/// The named rule for the Fourier roughness weight: a load whose derivative has RMS
/// `E I / L³` per metre along the rod (it changes by the force scale E I/L² per length L)
/// costs `tau²` times the data's noise budget N_p σ̂² (σ̂ the noise RMS estimated from the
/// points). Larger `tau` means smoother estimates.
pub fn roughness_weight(rod: &Rod, points: usize, noise_rms_m: f64, tau: f64) -> f64 {
    let k = rod.stiffness();
    let l = rod.length_m;
    let f_prime = k.k_bt.x.min(k.k_bt.y) / l.powi(3);
    tau * noise_rms_m * (points as f64).sqrt() / (f_prime * l.sqrt())
}

/// The current unknowns.
#[derive(Debug, Clone, PartialEq)]
pub struct FitParams {
    /// Named by [`ParamLayout`]: p0, θx, θy, q.
    pub globals: DVector<f64>,
    /// α_1 … α_Np (α_1 stays 0).
    pub alpha: DVector<f64>,
}

/// One evaluation of the fit at some parameters.
#[derive(Debug, Clone)]
pub struct Evaluation {
    /// r_i = w_i (p(s_i) − d_i) \[m\]: w_i = 1, or the weight of the points' per-point
    /// 1-σ ([`ObservedPoints::weights`]).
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
    /// The adequacy of a fit ending here ([`crate::selection::fit_adequacy`]) against the data
    /// `points_m`, with `parameters` effective parameters.
    pub fn adequacy(&self, points_m: &[Vector3<f64>], parameters: f64) -> crate::selection::Adequacy {
        crate::selection::fit_adequacy(points_m, &self.residuals, &self.model_points, parameters)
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

/// The Fourier basis (1, sin kπs/L, cos kπs/L) at a set of samples, stored basis function by
/// basis function (each a contiguous column over the samples), with the coefficients' places
/// in the parameters g (the layout of eq. 9: a_0..a_N multiply 1 and the sines, b_1..b_N the
/// cosines, per direction).
#[derive(Debug, Clone)]
struct SampledBasis {
    /// The series (without coefficients), for its order and coefficient layout.
    series: FourierSeries,
    samples: usize,
    /// Column b (0..=2N) over the samples.
    columns: Vec<f64>,
    /// Where a_0 of direction x sits in g.
    first: usize,
}

impl SampledBasis {
    fn new(order: usize, length_m: f64, first: usize, s_m: &[f64]) -> Self {
        let series = FourierSeries { order, length_m, coefficients: Vec::new() };
        let mut columns = vec![0.0; s_m.len() * (2 * order + 1)];
        let mut phi = vec![0.0; 2 * order + 1];
        for (j, &s) in s_m.iter().enumerate() {
            series.basis(s, &mut phi);
            for (b, v) in phi.iter().enumerate() {
                columns[b * s_m.len() + j] = *v;
            }
        }
        Self { series, samples: s_m.len(), columns, first }
    }

    fn order(&self) -> usize {
        self.series.order
    }

    /// The column of g that basis function b multiplies in direction dir.
    fn coefficient(&self, dir: usize, b: usize) -> usize {
        self.first + self.series.coefficient_index(dir, b)
    }

    fn column(&self, b: usize) -> &[f64] {
        &self.columns[b * self.samples..(b + 1) * self.samples]
    }

    /// f_dir at the samples for the coefficients in g [N/m].
    fn values(&self, dir: usize, g: &[f64]) -> Vec<f64> {
        let mut f = vec![0.0; self.samples];
        for b in 0..=2 * self.order() {
            let c = g[self.coefficient(dir, b)];
            for (x, v) in f.iter_mut().zip(self.column(b)) {
                *x += c * v;
            }
        }
        f
    }

    /// grad[col(dir, b)] += Σ_j u_j φ_b(s_j): the transpose of [`SampledBasis::values`].
    fn add_transpose(&self, dir: usize, u: &[f64], grad: &mut [f64]) {
        for b in 0..=2 * self.order() {
            grad[self.coefficient(dir, b)] += crate::math::dot(self.column(b), u);
        }
    }
}

/// The Fourier model's penalty rows, with the series basis at their samples evaluated once
/// ([`FitProblem::penalty_model`]):
/// - the clamp prior, rows w_c f_x(s_j), w_c f_y(s_j) at 8 points on [0, s_lo];
/// - the roughness, linear in the coefficients q with |p|² = w² ∫|f'|² ds, by the orthogonality
///   of sin(kπs/L) (and of cos) on [0, L]: ∫ (d/ds a_k sin(kπs/L))² ds = (kπ/L)² a_k² L/2, one
///   row per sine and cosine coefficient;
/// - the sparsity, rows w(f_j) f_j √(λ Δs_j) at uniform samples (trapezoid weights, times the
///   pruning multipliers), Jacobian √(λ Δs_j) w (I − ½ f fᵀ/(|f|² + ε²)) ∂f_j/∂q
///   ([`sparsity_psi`]).
#[derive(Debug, Clone)]
pub struct PenaltyModel {
    globals: usize,
    clamp_weight: f64,
    clamp: SampledBasis,
    /// (column, weight) of each roughness row.
    roughness: Vec<(usize, f64)>,
    epsilon: f64,
    sparse: SampledBasis,
    /// √(λ Δs_j) at each sparsity sample.
    sparse_scale: Vec<f64>,
}

/// The sparsity rows of one sample: w(f) f and the 2 × 2 factor M of their Jacobian M ∂f/∂q.
fn sparse_rows(f: [f64; 2], scale: f64, eps: f64) -> ([f64; 2], [[f64; 2]; 2]) {
    let r2 = f[0] * f[0] + f[1] * f[1] + eps * eps;
    let wj = scale / r2.sqrt().sqrt();
    let m = std::array::from_fn(|a| {
        std::array::from_fn(|dir| wj * (if a == dir { 1.0 } else { 0.0 } - 0.5 * f[a] * f[dir] / r2))
    });
    ([wj * f[0], wj * f[1]], m)
}

impl PenaltyModel {
    /// Rows: the clamp prior's 2 per sample, the roughness's, the sparsity's 2 per sample.
    fn len(&self) -> usize {
        2 * self.clamp.samples + self.roughness.len() + 2 * self.sparse.samples
    }

    /// The rows p and their Jacobian W = ∂p/∂g at the parameters g.
    pub fn rows(&self, g: &DVector<f64>) -> (DVector<f64>, DMatrix<f64>) {
        let mut w = DMatrix::zeros(self.len(), self.globals);
        let p = self.fill(g, Some(&mut w));
        (p, w)
    }

    /// The rows p at g alone (the same values as [`PenaltyModel::rows`]'s).
    pub fn values(&self, g: &DVector<f64>) -> DVector<f64> {
        self.fill(g, None)
    }

    /// The rows p at g, and their Jacobian into `w` if given.
    fn fill(&self, g: &DVector<f64>, mut w: Option<&mut DMatrix<f64>>) -> DVector<f64> {
        let mut p = DVector::zeros(self.len());
        let clamp: [Vec<f64>; 2] = std::array::from_fn(|dir| self.clamp.values(dir, g.as_slice()));
        for j in 0..self.clamp.samples {
            for (dir, values) in clamp.iter().enumerate() {
                let row = 2 * j + dir;
                p[row] = self.clamp_weight * values[j];
                if let Some(w) = w.as_deref_mut() {
                    for b in 0..=2 * self.clamp.order() {
                        w[(row, self.clamp.coefficient(dir, b))] = self.clamp_weight * self.clamp.column(b)[j];
                    }
                }
            }
        }
        let mut row = 2 * self.clamp.samples;
        for &(col, weight) in &self.roughness {
            if let Some(w) = w.as_deref_mut() {
                w[(row, col)] = weight;
            }
            p[row] = weight * g[col];
            row += 1;
        }
        let f: [Vec<f64>; 2] = std::array::from_fn(|dir| self.sparse.values(dir, g.as_slice()));
        for (j, (&fx, &fy)) in f[0].iter().zip(&f[1]).enumerate() {
            let (value, m) = sparse_rows([fx, fy], self.sparse_scale[j], self.epsilon);
            for a in 0..2 {
                p[row + a] = value[a];
                if let Some(w) = w.as_deref_mut() {
                    for dir in 0..2 {
                        for b in 0..=2 * self.sparse.order() {
                            w[(row + a, self.sparse.coefficient(dir, b))] = m[a][dir] * self.sparse.column(b)[j];
                        }
                    }
                }
            }
            row += 2;
        }
        p
    }

    /// |p|² at g and its gradient 2 Wᵀp, without forming W.
    pub fn cost_gradient(&self, g: &DVector<f64>) -> (f64, DVector<f64>) {
        let mut grad = DVector::zeros(self.globals);
        let mut cost = 0.0;
        for dir in 0..2 {
            let u: Vec<f64> = self.clamp.values(dir, g.as_slice()).iter().map(|f| self.clamp_weight * f).collect();
            cost += crate::math::dot(&u, &u);
            let u2: Vec<f64> = u.iter().map(|v| 2.0 * self.clamp_weight * v).collect();
            self.clamp.add_transpose(dir, &u2, grad.as_mut_slice());
        }
        for &(col, weight) in &self.roughness {
            let v = weight * g[col];
            cost += v * v;
            grad[col] += 2.0 * weight * v;
        }
        let f: [Vec<f64>; 2] = std::array::from_fn(|dir| self.sparse.values(dir, g.as_slice()));
        let mut u = [vec![0.0; self.sparse.samples], vec![0.0; self.sparse.samples]];
        for (j, (&fx, &fy)) in f[0].iter().zip(&f[1]).enumerate() {
            let (value, m) = sparse_rows([fx, fy], self.sparse_scale[j], self.epsilon);
            cost += value[0] * value[0] + value[1] * value[1];
            for dir in 0..2 {
                u[dir][j] = 2.0 * (m[0][dir] * value[0] + m[1][dir] * value[1]);
            }
        }
        for (dir, u) in u.iter().enumerate() {
            self.sparse.add_transpose(dir, u, grad.as_mut_slice());
        }
        (cost, grad)
    }
}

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
        }
    }

    /// The parameter layout of `model` for this problem (base fitted unless known).
    pub fn layout(&self, model: ModelKind) -> ParamLayout {
        ParamLayout { points: self.observed.len(), model, base: layout::BaseParams::of(self.base_known) }
    }

    /// Penalty rows p and their Jacobian W = ∂p/∂g ([`PenaltyModel::rows`]); `None` without a
    /// penalty.
    pub fn penalty_rows(
        &self,
        layout: &ParamLayout,
        weights: &FourierWeights,
        g: &DVector<f64>,
    ) -> Option<(DVector<f64>, DMatrix<f64>)> {
        self.penalty_model(layout, weights).map(|m| m.rows(g))
    }

    /// The Fourier model's penalties with `weights`, their basis evaluated at their samples
    /// once; `None` without a penalty (or for the Dirac model).
    pub fn penalty_model(&self, layout: &ParamLayout, weights: &FourierWeights) -> Option<PenaltyModel> {
        let ModelKind::Fourier { order } = layout.model else { return None };
        let clamp = weights.clamp > 0.0 && self.keep_out_m > 0.0;
        let sparse = weights.sparsity > 0.0;
        if weights.roughness <= 0.0 && !clamp && !sparse {
            return None;
        }
        let l = self.rod.length_m;
        let first = layout.model().start;
        let clamp_s: Vec<f64> = if clamp {
            (0..CLAMP_SAMPLES).map(|j| self.keep_out_m * j as f64 / (CLAMP_SAMPLES - 1) as f64).collect()
        } else {
            Vec::new()
        };
        let roughness = (0..2)
            .flat_map(|dir| (1..=2 * order).map(move |b| (dir, b)))
            .map(|(dir, b)| {
                let k = if b <= order { b } else { b - order } as f64;
                (
                    layout.fourier_column(dir, b).expect("a Fourier layout"),
                    weights.roughness * k * std::f64::consts::PI / l * (0.5 * l).sqrt(),
                )
            })
            .collect();
        let sparse_s = if sparse { sparsity_samples_s_m(order, l) } else { Vec::new() };
        let ds = l / (sparse_s.len().max(2) - 1) as f64;
        let sparse_scale = (0..sparse_s.len())
            .map(|j| {
                let trap = if j == 0 || j + 1 == sparse_s.len() { 0.5 } else { 1.0 }
                    * weights.sparsity_sample_weights.get(j).copied().unwrap_or(1.0);
                (weights.sparsity * ds * trap).sqrt()
            })
            .collect();
        Some(PenaltyModel {
            globals: layout.globals_len(),
            clamp_weight: weights.clamp,
            clamp: SampledBasis::new(order, l, first, &clamp_s),
            roughness,
            epsilon: weights.sparsity_epsilon_n_per_m,
            sparse: SampledBasis::new(order, l, first, &sparse_s),
            sparse_scale,
        })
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
    /// 2 h + 5 σ̂ of the clamp (h the nominal spacing, σ̂ the noise RMS of
    /// [`crate::selection::NoiseEstimate`]: the first point is at most h/2 along the rod from the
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
        let sigma = crate::selection::NoiseEstimate::from_points(&self.observed.points_m).rms_m();
        let limit = 2.0 * h + 5.0 * sigma;
        if off > limit {
            let p = self.base.position_m;
            return Err(EstimateError::BadOption {
                name: "known base",
                value: format!("clamp at ({:.4}, {:.4}, {:.4}) m", p.x, p.y, p.z),
                reason: format!(
                    "the first point is {off:.4} m from the known clamp (at most {limit:.4} m expected: two point \
                     spacings and 5 × the noise): the points are in another frame, or do not begin at the clamp. \
                     Fit the base instead, or give the clamp's pose in the rod file's [base]"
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

    /// The model's point forces (local frame, the paper's eq. 8) plus the known loads.
    pub fn loads(&self, layout: &ParamLayout, g: &DVector<f64>) -> Result<LoadSet, SolveError> {
        let l = self.rod.length_m;
        let forces = layout.forces();
        let mut points = self.known.point_loads().to_vec();
        for k in 0..forces {
            let (sigma, _) = layout::sigma_of_beta(g[layout.beta().start + k], self.keep_out_m, l);
            points.push(PointLoad {
                s_m: sigma,
                force_n: Vector3::new(g[layout.cx().start + k], g[layout.cy().start + k], 0.0),
                moment_nm: Vector3::zeros(),
                frame: Frame::Local,
            });
        }
        let loads = LoadSet::new(l, points, self.known.distributed_loads().to_vec(), *self.known.tip())?
            .with_tendons(l, self.known.tendons().to_vec())?;
        Ok(match layout.model {
            ModelKind::Fourier { order } => loads.with_series(FourierSeries {
                order,
                length_m: l,
                coefficients: g.rows(layout.model().start, layout.model_len()).iter().copied().collect(),
            })?,
            ModelKind::Dirac { .. } => loads,
        })
    }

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
        let g = &params.globals;
        let base = self.base_pose(layout, g);
        let loads = self.loads(layout, g)?;
        let shoot = self.shooting_options(kind);
        let (s, ds) = self.comparison_arc_lengths(params);
        // Shoot on the step partition of the integration below (it stops at every s_i), so that
        // the tip conditions hold to the shooting tolerance for the residuals' discretisation.
        // Without the Jacobian, the shape at the s_i is that of the shooting's last integration.
        let (sol, at_stops) =
            shooting::solve_cantilever_with_stops(&self.rod, &base, &loads, &shoot, z_guess, dc_dz, &s)?;
        let z = sol.z();
        let y0 = sol.initial_state(&base);
        let tc = layout.tangent_columns();
        let point_columns = self.point_columns(layout, &tc);
        let mut ode = RodOde::new(&self.rod, &loads);
        ode.point_columns = &point_columns;
        if matches!(layout.model, ModelKind::Fourier { .. }) {
            ode.series_columns = Some(tc.model().start);
        }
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
    fn comparison_arc_lengths(&self, params: &FitParams) -> (Vec<f64>, Vec<f64>) {
        let l = self.rod.length_m;
        let h = self.observed.spacing_m(l);
        let nominal = self.observed.nominal_s_m(l);
        (0..self.observed.len()).map(|i| layout::s_of_alpha(nominal[i], params.alpha[i], h, l)).unzip()
    }

    /// The tangent columns of the point loads: none for the known loads, (c_x, c_y, σ) for each
    /// fitted force.
    fn point_columns(&self, layout: &ParamLayout, tc: &TangentColumns) -> Vec<PointColumns> {
        let n_known = self.known.point_loads().len();
        let forces = layout.forces();
        let mut point_columns = vec![PointColumns::default(); n_known + forces];
        for k in 0..forces {
            let [cx, cy, sigma] = tc.force(k);
            point_columns[n_known + k] = PointColumns { sigma: Some(sigma), force: [Some(cx), Some(cy), None] };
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
        let w_cols: Vec<usize> = TangentColumns::TILT.chain(tc.model()).collect();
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
        if let ModelKind::Fourier { .. } = layout.model {
            let (q, n) = (tc.folded(tc.model().start), layout.model_len());
            jac.columns_mut(layout.model().start, n).copy_from(&jw.columns(q, n));
            dzg.columns_mut(layout.model().start, n).copy_from(&dz.columns(q, n));
            return (jac, dzg);
        }
        // Model columns are ordered (c_x, c_y, σ) per force in the tangent; map to the layout.
        let forces = layout.forces();
        let l = self.rod.length_m;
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
