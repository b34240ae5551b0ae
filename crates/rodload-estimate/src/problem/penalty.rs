//! The Fourier fit's penalties: their weights ([`FourierPenalty`] → [`FourierWeights`]) and
//! their rows ([`PenaltyModel`]: the clamp prior, the roughness, the smoothed-L1 sparsity).

use nalgebra::{DMatrix, DVector};

use super::FitProblem;
use crate::error::EstimateError;
use crate::layout::{ModelKind, ParamLayout};
use crate::rod::{FourierSeries, Rod};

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
    /// from the noise RMS estimated from the points ([`crate::noise::noise_rms_m`]).
    pub fn of(problem: &FitProblem, penalty: FourierPenalty) -> Self {
        let noise = problem.observed.noise().rms_m();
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

impl crate::least_squares::Penalty for PenaltyModel {
    fn rows(&self, g: &DVector<f64>) -> (DVector<f64>, DMatrix<f64>) {
        PenaltyModel::rows(self, g)
    }

    fn values(&self, g: &DVector<f64>) -> DVector<f64> {
        PenaltyModel::values(self, g)
    }

    fn cost_gradient(&self, g: &DVector<f64>) -> (f64, DVector<f64>) {
        PenaltyModel::cost_gradient(self, g)
    }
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
}
