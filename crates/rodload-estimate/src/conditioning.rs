//! Ill-conditioning and uncertainty of a fit, from its exact Jacobian at the solution.
//!
//! The fit's unknowns after gauge fixing are the globals g (p0, θx, θy, load parameters q;
//! n0, m0 are eliminated by the tip constraints, eq. 5) and the arc-length offsets α. Each free
//! α_i moves point i along a_i = ∂r_i/∂α_i only, so eliminating it (the Schur complement) projects
//! point i's rows normal to a_i:
//!
//! ```text
//! J̃_i = (I − â_i â_iᵀ) J_i,     r̃_i = (I − â_i â_iᵀ) r_i        (J: ∂r/∂g on the constraint manifold)
//! ```
//! The singular values of J̃ with unit-norm columns measure the conditioning in units-free form;
//! the condition number is their ratio and the numerical rank counts those above
//! `max(m, n) ε s_max`. With D = diag(column norms of [J̃; W]) (W: the Fourier penalty rows, if
//! any) the same for [J̃; W] D⁻¹ gives the conditioning of the regularised problem.
//!
//! Uncertainty: the Gauss–Newton (sandwich) covariance of the penalised linearised estimator,
//! with A = [J̃; W] D⁻¹ = U S Vᵀ and U_d the data rows of U,
//!
//! ```text
//! Cov(g) = σ̂² D⁻¹ V S⁻¹ (U_dᵀ U_d) S⁻¹ Vᵀ D⁻¹,   edf = ‖U_d‖²_F (the hat matrix's trace),
//! σ̂² = RSS / (n_eff − edf),   n_eff = 3 N_p − #free α,   GCV = n_eff RSS / (n_eff − edf)²
//! ```
//! (without a penalty U_dᵀU_d = I and Cov = σ̂² (J̃ᵀJ̃)⁻¹). Directions with s < rank tolerance are
//! dropped (pseudo-inverse). Derived quantities get 1-σ uncertainties by first-order propagation
//! sd(h) = √(∇hᵀ Cov ∇h): for point forces σ_k(β_k) and |c_k|; for the resultant |n0| via
//! ∂z/∂g (implicit function theorem); for Fourier peaks the implicit derivative of the peak
//! condition d|f|²/ds = 0 and the lobe integral with the frames R(s) held at the estimate.
//!
//! Bias of a penalised fit (docs/model-selection.md, "The bias of the Fourier base force"): the fit
//! minimises ½|r̃(g)|² + ½|p(g)|² (p: the penalty rows), so linearising r̃ and p about the true
//! g₀ gives H (ĝ − g₀) ≈ J̃ᵀε − Wᵀp(g₀) with H = J̃ᵀJ̃ + WᵀW = D AᵀA D, i.e. the first-order bias
//!
//! ```text
//! b(g₀) = −H⁻¹ Wᵀp(g₀)                                                          (B1)
//! b̂ = −H⁻¹ Wᵀp(ĝ − b̂₁),   b̂₁ = −H⁻¹ Wᵀp(ĝ)                                     (B2)
//! ```
//! The plug-in b̂₁ sees the already shrunk ĝ: for a linear penalty (p = W g: the roughness and
//! the clamp prior) with S = H⁻¹WᵀW, E ĝ = (I − S) g₀ and E b̂₁ = (I − S) b; the one deflated
//! step (B2) gives E b̂ = (I − S²) b. Directions that the penalty holds almost alone (S ≈ 1)
//! keep their bias unseen: the data do not determine them. For the smoothed L1 term Wᵀp is its
//! subgradient, λ/2 along f where |f| ≫ ε, and (B1) is the lasso's first-order bias. The
//! bias of a derived quantity is ∇hᵀ b̂.
//!
//! The same linearisation gives the estimator's sensitivity to the noise with the penalty's
//! exact Hessian H_e = J̃ᵀJ̃ + ∇²(½|p|²), not its Gauss–Newton part WᵀW:
//!
//! ```text
//! Cov_e(g) = σ̂² H_e⁻¹ J̃ᵀJ̃ H_e⁻¹                                                (V1)
//! ```
//! The two agree for the quadratic penalties (roughness, clamp prior); for the smoothed L1
//! term WᵀW has a radial curvature λΔs/(4|f|) (and twice the tangential one) where ψ has
//! about none, so the Gauss–Newton sandwich understates the variance of a sparse fit (by
//! 1.1–1.5 × on the stress and paper cases). σ_total = (σ_e² + (∇hᵀ b̂)²)^½ bounds the RMS
//! error; `resultant_sd_n` keeps its meaning (the Gauss–Newton sandwich).

use nalgebra::{DMatrix, DVector, Vector3};

use super::fourier::FourierFit;
use super::layout::{self, ParamLayout};
use super::problem::{Evaluation, FitParams, FitProblem, FourierWeights};

/// The largest reported condition number, 1/ε: a matrix at it is numerically singular.
pub const MAX_CONDITION: f64 = 1.0 / f64::EPSILON;

/// The conditioning of one fit and the covariance of its globals.
#[derive(Debug, Clone)]
pub struct Conditioning {
    /// Singular values of the reduced data Jacobian J̃ with unit-norm columns, largest first.
    pub singular_values: Vec<f64>,
    /// s_max / s_min of the column-normalised J̃, capped at [`MAX_CONDITION`].
    pub condition_number: f64,
    /// The same for the penalised system [J̃; W] D⁻¹ (equal to `condition_number` without a
    /// penalty, up to the column scaling).
    pub condition_number_regularized: f64,
    /// Singular values of the column-normalised J̃ above `rank_tolerance`.
    pub rank: usize,
    /// max(m, n) ε s_max.
    pub rank_tolerance: f64,
    /// Number of global unknowns (columns).
    pub parameters: usize,
    /// Effective number of parameters: trace of the hat matrix.
    pub effective_parameters: f64,
    /// σ̂: noise sd per coordinate estimated from the residuals \[m\].
    pub noise_sd_m: f64,
    /// Generalised cross-validation score n_eff RSS / (n_eff − edf)² \[m²\].
    pub gcv_m2: f64,
    /// Covariance of the globals (layout order).
    pub covariance: DMatrix<f64>,
    /// First-order bias of the globals from the penalties, b̂ of (B2) (None without a penalty).
    pub penalty_bias: Option<DVector<f64>>,
    /// The covariance of the globals by (V1), with the penalty's exact Hessian (None without a
    /// penalty).
    pub covariance_exact: Option<ExactCovariance>,
    /// A penalised fit's covariance in factored form, for H⁻¹ = (AᵀA)⁻¹ with the penalty rows
    /// in A (None without a penalty, where H⁻¹ = C/σ̂²): the bread of [`CorrelatedSandwich`],
    /// formed only when the residuals are correlated.
    pub penalised: Option<Covariance>,
}

impl Conditioning {
    /// 1-σ uncertainty of a quantity with gradient `grad` with respect to the globals.
    pub fn sd(&self, grad: &DVector<f64>) -> f64 {
        sd(&self.covariance, grad)
    }

    /// First-order penalty bias ∇hᵀ b̂ of a quantity with gradient `grad` (None without a penalty).
    pub fn bias(&self, grad: &DVector<f64>) -> Option<f64> {
        self.penalty_bias.as_ref().map(|b| grad.dot(b))
    }
}

/// (σ_e² + Σ b²)^½: a total 1-σ, the bound of the RMS error from the variance part σ_e and the
/// biases (absent ones count as 0).
pub fn total_sd(variance_sd: f64, biases: &[Option<f64>]) -> f64 {
    let b2: f64 = biases.iter().map(|b| b.unwrap_or(0.0).powi(2)).sum();
    (variance_sd * variance_sd + b2).sqrt()
}

/// √(gᵀ C g), the 1-σ of a quantity with gradient g under the covariance C.
fn sd(covariance: &DMatrix<f64>, grad: &DVector<f64>) -> f64 {
    grad.dot(&(covariance * grad)).max(0.0).sqrt()
}

/// An estimated load with its 1-σ uncertainties.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadUncertainty {
    /// Location \[m\].
    pub s_m: f64,
    /// 1-σ of the location \[m\] (None where first-order propagation does not apply, e.g. a
    /// Fourier peak at an end of the rod).
    pub s_sd_m: Option<f64>,
    /// Magnitude \[N\].
    pub magnitude_n: f64,
    /// 1-σ of the magnitude \[N\].
    pub magnitude_sd_n: f64,
    /// First-order penalty bias of the magnitude \[N\] (None without a penalty; module docs).
    pub magnitude_bias_n: Option<f64>,
    /// 1-σ of the magnitude by (V1) \[N\] (None without a penalty).
    pub magnitude_sd_exact_n: Option<f64>,
}

impl LoadUncertainty {
    /// (σ_e² + b²)^½ of the magnitude \[N\] (σ_e of (V1), σ where it is not known).
    pub fn magnitude_sd_total_n(&self) -> f64 {
        total_sd(self.magnitude_sd_exact_n.unwrap_or(self.magnitude_sd_n), &[self.magnitude_bias_n])
    }
}

/// The covariance of the globals alone, without the conditioning numbers (what
/// [`crate::prune::fit_pruned`] needs; [`analyse`] adds the rest).
#[derive(Debug, Clone)]
pub struct Covariance {
    form: CovarianceForm,
    /// σ̂² \[m²\].
    noise_var: f64,
    /// Effective number of parameters: trace of the hat matrix.
    pub effective_parameters: f64,
    /// σ̂: noise sd per coordinate estimated from the residuals \[m\].
    pub noise_sd_m: f64,
    /// Generalised cross-validation score n_eff RSS / (n_eff − edf)² \[m²\].
    pub gcv_m2: f64,
}

/// How [`Covariance`] holds the covariance of the globals, C = σ̂² D⁻¹ C_s D⁻¹.
#[derive(Debug, Clone)]
enum CovarianceForm {
    /// Full rank: C_s = R⁻¹ (I − Q_pᵀ Q_p) R⁻ᵀ, with Q_p = A_p R⁻¹ the penalty rows of Q
    /// (absent without a penalty) and the column norms D.
    Full { rinv: DMatrix<f64>, qp: Option<DMatrix<f64>>, d: Vec<f64> },
    /// The matrix C itself and the pseudo-inverse H⁺ of H = D AᵀA D (rank-deficient systems).
    Dense(DMatrix<f64>, DMatrix<f64>),
}

impl Covariance {
    /// 1-σ uncertainty of a quantity with gradient `grad` with respect to the globals: for a
    /// full-rank system σ̂ (|w|² − |Q_p w|²)^½ with w = R⁻ᵀ D⁻¹ grad, without forming C.
    pub fn sd(&self, grad: &DVector<f64>) -> f64 {
        match &self.form {
            CovarianceForm::Full { rinv, qp, d } => {
                let u = DVector::from_fn(grad.len(), |i, _| grad[i] / d[i]);
                let w = rinv.tr_mul(&u);
                let pen = qp.as_ref().map_or(0.0, |q| (q * &w).norm_squared());
                (self.noise_var * (w.norm_squared() - pen)).max(0.0).sqrt()
            }
            CovarianceForm::Dense(c, _) => sd(c, grad),
        }
    }

    /// H⁻¹ v with H = J̃ᵀJ̃ + WᵀW = D AᵀA D the Gauss–Newton Hessian of the penalised cost:
    /// D⁻¹ R⁻¹ R⁻ᵀ D⁻¹ v from the covariance's own factor (H⁺ v when rank-deficient).
    pub fn solve_hessian(&self, v: &DVector<f64>) -> DVector<f64> {
        match &self.form {
            CovarianceForm::Full { rinv, d, .. } => {
                let u = DVector::from_fn(v.len(), |i, _| v[i] / d[i]);
                let x = rinv * rinv.tr_mul(&u);
                DVector::from_fn(v.len(), |i, _| x[i] / d[i])
            }
            CovarianceForm::Dense(_, hinv) => hinv * v,
        }
    }

    /// H⁻¹ = (AᵀA)⁻¹ of the globals (layout order), [`Covariance::solve_hessian`] as a matrix.
    pub fn hessian_inverse(&self) -> DMatrix<f64> {
        match &self.form {
            CovarianceForm::Full { rinv, d, .. } => {
                let ng = rinv.nrows();
                let h = rinv * rinv.transpose();
                DMatrix::from_fn(ng, ng, |i, j| h[(i, j)] / (d[i] * d[j]))
            }
            CovarianceForm::Dense(_, hinv) => hinv.clone(),
        }
    }

    /// Covariance of the globals (layout order).
    pub fn matrix(&self) -> DMatrix<f64> {
        match &self.form {
            CovarianceForm::Full { rinv, qp, d } => {
                let ng = rinv.nrows();
                let mut inner = DMatrix::identity(ng, ng);
                if let Some(q) = qp {
                    inner -= q.transpose() * q;
                }
                let cov_scaled = rinv * inner * rinv.transpose();
                DMatrix::from_fn(ng, ng, |i, j| cov_scaled[(i, j)] / (d[i] * d[j])) * self.noise_var
            }
            CovarianceForm::Dense(c, _) => c.clone(),
        }
    }
}

/// The reduced, penalised system of a fit: J̃ (offsets eliminated), A = [J̃; W] D⁻¹ and what
/// the covariance needs besides.
///
/// The offset of a free point i moves it along t_i, so eliminating it leaves the residual's
/// components normal to t_i: J̃ has the two rows n_kᵀ J_i (n_1, n_2 ⊥ t̂_i) for such a point
/// (the same J̃ᵀJ̃ as the projected three rows (I − t̂_i t̂_iᵀ) J_i) and the three rows J_i for a
/// held one.
struct Reduced {
    /// J̃, (3 N_p − free) × n_g.
    jr: DMatrix<f64>,
    /// The point and direction of each row of J̃.
    directions: Vec<(usize, Vector3<f64>)>,
    /// The observed coordinates 3 N_p.
    observations: usize,
    /// [J̃; W] D⁻¹.
    a: DMatrix<f64>,
    /// The column norms D.
    d: Vec<f64>,
    /// |r̃|² \[m²\].
    rss: f64,
    /// Free offsets.
    free: usize,
    /// Wᵀp, the gradient of ½|p|² at the fit (None without a penalty).
    penalty_gradient: Option<DVector<f64>>,
}

fn reduce(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &FitParams,
    ev: &Evaluation,
) -> Option<Reduced> {
    let jac = ev.jacobian.as_ref()?;
    let np = ev.residuals.len();
    let ng = jac.ncols();
    let mut rss = 0.0;
    let mut directions = Vec::with_capacity(3 * np);
    for i in 0..np {
        let a = ev.d_alpha[i];
        let ahat = if layout.free_alpha().contains(&i) && a.norm_squared() > 0.0 {
            let t = a.normalize();
            directions.extend(super::solver::normals(&t).map(|n| (i, n)));
            t
        } else {
            directions.extend([Vector3::x(), Vector3::y(), Vector3::z()].map(|n| (i, n)));
            Vector3::zeros()
        };
        let r = ev.residuals[i] - ahat * ahat.dot(&ev.residuals[i]);
        rss += r.norm_squared();
    }
    let rows_d = directions.len();
    let free = 3 * np - rows_d;
    let rows = problem.penalty_rows(layout, weights, &params.globals);
    let penalty_gradient = rows.as_ref().map(|(p, w)| w.tr_mul(p));
    let penalty = rows.map(|(_, w)| w);
    let npen = penalty.as_ref().map_or(0, |w| w.nrows());
    let mut a = DMatrix::zeros(rows_d + npen, ng);
    for (j, col) in jac.column_iter().enumerate() {
        for (k, (i, n)) in directions.iter().enumerate() {
            a[(k, j)] = n.x * col[3 * i] + n.y * col[3 * i + 1] + n.z * col[3 * i + 2];
        }
    }
    let jr = a.rows(0, rows_d).into_owned();
    if let Some(w) = &penalty {
        a.rows_mut(rows_d, npen).copy_from(w);
    }
    let d: Vec<f64> = (0..ng).map(|j| a.column(j).norm().max(1e-300)).collect();
    for (j, dj) in d.iter().enumerate() {
        a.column_mut(j).scale_mut(1.0 / dj);
    }
    Some(Reduced { jr, directions, observations: 3 * np, a, d, rss, free, penalty_gradient })
}

/// Singular values, largest first.
fn sorted_singular_values(m: DMatrix<f64>) -> Vec<f64> {
    let mut sv: Vec<f64> = m.singular_values().iter().copied().collect();
    sv.sort_by(|x, y| y.total_cmp(x));
    sv
}

/// The singular values of R below which [`covariance_of`] treats A as rank-deficient, for the
/// largest one `s_top` (or an upper bound of it).
fn rank_cut(red: &Reduced, s_top: f64) -> f64 {
    let (m, ng) = red.a.shape();
    (red.observations + m - red.jr.nrows()).max(ng) as f64 * f64::EPSILON * s_top
}

/// R of the QR of A, and R⁻¹ when A has full rank (its singular values all above
/// [`rank_cut`]): decided from ‖R‖_F ≥ s_max and 1/‖R⁻¹‖_F ≤ s_min when that suffices, from
/// the singular values `s_all` (computed if not given) otherwise.
fn full_rank_inverse(red: &Reduced, r: &DMatrix<f64>, s_all: Option<&[f64]>) -> Option<DMatrix<f64>> {
    let rinv = upper_inverse(r);
    let full = match (s_all, &rinv) {
        (Some(s), _) => s.last().is_some_and(|&lo| lo > rank_cut(red, s[0])),
        (None, Some(inv)) if inv.iter().all(|x| x.is_finite()) && 1.0 / inv.norm() > rank_cut(red, r.norm()) => true,
        (None, _) => {
            let s = sorted_singular_values(r.clone());
            s.last().is_some_and(|&lo| lo > rank_cut(red, s[0]))
        }
    };
    if full { rinv } else { None }
}

/// R⁻¹ of an upper triangular R (upper triangular itself), column by column by back
/// substitution over its nonzero rows only; `None` if a diagonal entry is zero.
fn upper_inverse(r: &DMatrix<f64>) -> Option<DMatrix<f64>> {
    debug_assert!(r.is_square(), "upper_inverse of a {} × {} matrix", r.nrows(), r.ncols());
    let n = r.ncols();
    if (0..n).any(|i| r[(i, i)] == 0.0) {
        return None;
    }
    let mut inv = DMatrix::zeros(n, n);
    for j in 0..n {
        let x = &mut inv.as_mut_slice()[j * n..j * n + j + 1];
        x[j] = 1.0;
        for k in (0..=j).rev() {
            let xk = x[k] / r[(k, k)];
            x[k] = xk;
            for (xi, rik) in x[..k].iter_mut().zip(&r.as_slice()[k * n..k * n + k]) {
                *xi -= rik * xk;
            }
        }
    }
    Some(inv)
}

/// The covariance of the reduced system, from R⁻¹ (R of the QR of A) when A has full rank
/// ([`full_rank_inverse`]), by a pseudo-inverse otherwise.
fn covariance_of(red: &Reduced, rinv: Option<DMatrix<f64>>) -> Option<Covariance> {
    let (m, ng) = red.a.shape();
    let rows_d = red.jr.nrows();
    let edf;
    // Cov_scaled = (AᵀA)⁺ J_dᵀ J_d (AᵀA)⁺ with J_d = Q_d R.
    let form = if let Some(rinv) = rinv {
        // Full rank: R⁻¹ Q_dᵀ Q_d R⁻ᵀ with Q_dᵀ Q_d = I − Q_pᵀ Q_p, Q_p = A_p R⁻¹ the penalty
        // rows of Q (none without a penalty); edf = ‖Q_d‖²_F = n − ‖Q_p‖²_F.
        let qp = (m > rows_d).then(|| red.a.rows(rows_d, m - rows_d) * &rinv);
        edf = ng as f64 - qp.as_ref().map_or(0.0, |q| q.norm_squared());
        CovarianceForm::Full { rinv, qp, d: red.d.clone() }
    } else {
        // Rank-deficient: pseudo-inverse through R = U_r S Vᵀ (A = (Q U_r) S Vᵀ), dropping
        // directions with s ≤ cut; Q and R of one factorisation.
        let qr = red.a.clone().qr();
        let (q, r) = (qr.q(), qr.r());
        let qd = q.rows(0, rows_d);
        let svd = r.svd(true, true);
        let cut = rank_cut(red, svd.singular_values.max());
        let (ur, vt) = (svd.u.as_ref()?, svd.v_t.as_ref()?);
        let s = &svd.singular_values;
        let keep: Vec<usize> = (0..s.len()).filter(|&k| s[k] > cut).collect();
        let ud = qd * ur;
        let mut mm = DMatrix::zeros(rows_d, keep.len());
        let mut e = 0.0;
        for (c, &k) in keep.iter().enumerate() {
            let col = ud.column(k);
            e += col.norm_squared();
            mm.column_mut(c).copy_from(&(col / s[k]));
        }
        edf = e;
        let v = DMatrix::from_fn(ng, keep.len(), |i, c| vt[(keep[c], i)]);
        let cov_scaled = &v * (mm.transpose() * &mm) * v.transpose();
        // (AᵀA)⁺ = V S⁻² Vᵀ over the kept directions.
        let vs = DMatrix::from_fn(ng, keep.len(), |i, c| v[(i, c)] / (s[keep[c]] * s[keep[c]]));
        let h_scaled = vs * v.transpose();
        // Undo the column scaling: Cov = D⁻¹ Cov_scaled D⁻¹ (times σ̂² below), H⁺ likewise.
        let d = &red.d;
        let unscale = |m: &DMatrix<f64>| DMatrix::from_fn(ng, ng, |i, j| m[(i, j)] / (d[i] * d[j]));
        CovarianceForm::Dense(unscale(&cov_scaled), unscale(&h_scaled))
    };
    let n_eff = (red.observations - red.free) as f64;
    let dof = (n_eff - edf).max(1.0);
    let noise_var = red.rss / dof;
    let form = match form {
        CovarianceForm::Dense(c, h) => CovarianceForm::Dense(c * noise_var, h),
        full => full,
    };
    Some(Covariance {
        form,
        noise_var,
        effective_parameters: edf,
        noise_sd_m: noise_var.sqrt(),
        gcv_m2: n_eff * red.rss / (dof * dof),
    })
}

/// The covariance of the globals at an evaluation that carries its Jacobian (as in [`analyse`],
/// without the conditioning numbers).
pub fn covariance(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &FitParams,
    ev: &Evaluation,
) -> Option<Covariance> {
    let red = reduce(problem, layout, weights, params, ev)?;
    let r = super::solver::upper_factor(&red.a);
    let rinv = full_rank_inverse(&red, &r, None);
    covariance_of(&red, rinv)
}

/// Conditioning and covariance at an evaluation that carries its Jacobian.
pub fn analyse(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &FitParams,
    ev: &Evaluation,
) -> Option<Conditioning> {
    analyse_reduced(problem, layout, weights, params, &reduce(problem, layout, weights, params, ev)?)
}

/// [`analyse`] of an already reduced system.
fn analyse_reduced(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &FitParams,
    red: &Reduced,
) -> Option<Conditioning> {
    let ng = red.jr.ncols();
    // The data-only conditioning uses its own column norms (a column that only the penalty
    // sees must not look rank-deficient because of the penalty's scale).
    let mut data = red.jr.clone();
    for j in 0..ng {
        let nrm = data.column(j).norm();
        if nrm > 0.0 {
            data.column_mut(j).scale_mut(1.0 / nrm);
        }
    }
    // Tall matrices: QR first, then the SVD of the small triangular factor (same singular
    // values; A = Q R, R = U_r S Vᵀ gives A = (Q U_r) S Vᵀ).
    let sv = sorted_singular_values(super::solver::upper_factor(&data));
    let smax = sv.first().copied().unwrap_or(0.0);
    let rank_tolerance = red.observations.max(ng) as f64 * f64::EPSILON * smax;
    let rank = sv.iter().filter(|&&s| s > rank_tolerance).count();
    // Capped at 1/ε: beyond it the matrix is singular in double precision.
    let ratio = |v: &[f64]| {
        let lo = v.last().copied().unwrap_or(0.0);
        let hi = v.first().copied().unwrap_or(0.0);
        if lo * MAX_CONDITION > hi { hi / lo } else { MAX_CONDITION }
    };
    let condition_number = ratio(&sv);
    let r = super::solver::upper_factor(&red.a);
    let s_all = sorted_singular_values(r.clone());
    let condition_number_regularized = ratio(&s_all);
    let rinv = full_rank_inverse(red, &r, Some(&s_all));
    let cov = covariance_of(red, rinv)?;
    let penalty_bias =
        red.penalty_gradient.as_ref().and_then(|wtp| penalty_bias(problem, layout, weights, params, &cov, wtp));
    let covariance_exact = exact_covariance(problem, layout, weights, params, red, &r, cov.noise_var);
    Some(Conditioning {
        singular_values: sv,
        condition_number,
        condition_number_regularized,
        rank,
        rank_tolerance,
        parameters: ng,
        effective_parameters: cov.effective_parameters,
        noise_sd_m: cov.noise_sd_m,
        gcv_m2: cov.gcv_m2,
        covariance: cov.matrix(),
        penalty_bias,
        covariance_exact,
        penalised: (red.a.nrows() > red.jr.nrows()).then_some(cov),
    })
}

/// The covariance of a fit under noise correlated along the rod: for a gradient g,
/// v = J̃ H⁻¹ g (H⁻¹ = C/σ̂², C the white covariance) over the rows of J̃, each row's
/// direction projected on the normal frames of [`super::selection::normal_frames`], and
/// var = vᵀ Σ v with Σ the residuals' [`super::selection::CorrelatedNoise`].
pub struct CorrelatedSandwich {
    jr: DMatrix<f64>,
    /// Per row of J̃: its point and its projections on the point's two normal frames.
    rows: Vec<(usize, [f64; 2])>,
    points: usize,
    /// H⁻¹ times `bread_scale`: the white covariance C = σ̂² H⁻¹ of an unpenalised fit (with
    /// `bread_scale` = σ̂²), the penalised H⁻¹ itself (1).
    bread: DMatrix<f64>,
    bread_scale: f64,
    noise: super::selection::CorrelatedNoise,
}

impl CorrelatedSandwich {
    /// The sandwich of a fit whose residuals are correlated (None when they are white), from
    /// its reduced system `red` and white conditioning `c`.
    fn of(red: Reduced, ev: &Evaluation, c: &Conditioning) -> Option<Self> {
        let noise = super::selection::CorrelatedNoise::from_residuals(&ev.residuals, &ev.model_points);
        let white_var = c.noise_sd_m * c.noise_sd_m;
        if !noise.detected || white_var <= 0.0 {
            return None;
        }
        let frames = super::selection::normal_frames(&ev.model_points);
        let rows = red.directions.iter().map(|&(i, n)| (i, [n.dot(&frames[i][0]), n.dot(&frames[i][1])])).collect();
        let (bread, bread_scale) = match &c.penalised {
            Some(cov) => (cov.hessian_inverse(), 1.0),
            None => (c.covariance.clone(), white_var),
        };
        Some(Self { jr: red.jr, rows, points: ev.residuals.len(), bread, bread_scale, noise })
    }

    /// 1-σ of a quantity with gradient `grad` with respect to the globals.
    pub fn sd(&self, grad: &DVector<f64>) -> f64 {
        let x = &self.bread * grad / self.bread_scale;
        let v = &self.jr * x;
        let mut a = [vec![0.0; self.points], vec![0.0; self.points]];
        for (k, &(i, e)) in self.rows.iter().enumerate() {
            a[0][i] += v[k] * e[0];
            a[1][i] += v[k] * e[1];
        }
        self.noise.quadratic_form_m2(&a).max(0.0).sqrt()
    }
}

/// The covariance (V1) in factored form: σ̂² |J̃ H_e⁻¹ g|² for a gradient g.
#[derive(Debug, Clone)]
pub struct ExactCovariance {
    chol: nalgebra::Cholesky<f64, nalgebra::Dyn>,
    jr: DMatrix<f64>,
    noise_var: f64,
}

impl ExactCovariance {
    /// 1-σ of a quantity with gradient `grad` with respect to the globals.
    pub fn sd(&self, grad: &DVector<f64>) -> f64 {
        let x = self.chol.solve(grad);
        (self.noise_var * (&self.jr * x).norm_squared()).max(0.0).sqrt()
    }
}

/// The sparsity term's exact Hessian and its Gauss–Newton part at one sample, as 2 × 2
/// matrices in (f_x, f_y): for ½ c ψ(|f|) with c = λ Δs_j (times the pruning multiplier),
/// ψ = r²/R (R = (r² + ε²)^½), ψ'/r = (r² + 2ε²)/R³ across f and ψ'' = ε²(2ε² − r²)/R⁵ along
/// it (with `clip`, set to 0 where negative, r > √2 ε), against M² with M = √c R^{-½} (I − ½ f fᵀ/R²)
/// ([`super::problem::PenaltyModel`]'s rows). Returns K − M².
fn sparse_curvature_correction(f: [f64; 2], c: f64, eps: f64, clip: bool) -> [[f64; 2]; 2] {
    let r2 = f[0] * f[0] + f[1] * f[1];
    let big2 = r2 + eps * eps;
    let big = big2.sqrt();
    let across = (r2 + 2.0 * eps * eps) / (big2 * big);
    let along = eps * eps * (2.0 * eps * eps - r2) / (big2 * big2 * big);
    let along = if clip { along.max(0.0) } else { along };
    let u = if r2 > 0.0 { [f[0] / r2.sqrt(), f[1] / r2.sqrt()] } else { [1.0, 0.0] };
    let w2 = c / big;
    std::array::from_fn(|a| {
        std::array::from_fn(|b| {
            let id = if a == b { 1.0 } else { 0.0 };
            let k = 0.5 * c * (along * u[a] * u[b] + across * (id - u[a] * u[b]));
            // M² = w² (I − ½ffᵀ/R²)² = w² (I − (1 − r²/(4R²)) f fᵀ/R²).
            let m2 = w2 * (id - (1.0 - r2 / (4.0 * big2)) * f[a] * f[b] / big2);
            k - m2
        })
    })
}

/// Σ_j B_jᵀ (K_j − M_j²) B_j: the exact Hessian of the sparsity term ½λ Σ_j Δs_j ψ(|f(s_j)|)
/// less its Gauss–Newton part, in the globals at `g` (B_j maps the coefficients to f(s_j);
/// `sparse_curvature_correction`). `clip`: ψ'' < 0 set to 0, as (V1) uses it. None without
/// the sparsity term (or for point forces).
pub fn sparse_hessian_correction(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    g: &DVector<f64>,
    clip: bool,
) -> Option<DMatrix<f64>> {
    let super::layout::ModelKind::Fourier { order } = layout.model else { return None };
    if weights.sparsity <= 0.0 {
        return None;
    }
    let ng = g.len();
    let l = problem.rod.length_m;
    let series = crate::rod::FourierSeries { order, length_m: l, coefficients: Vec::new() };
    let nb = 2 * order + 1;
    let column = |dir: usize, b: usize| layout.fourier_column(dir, b).expect("a Fourier layout");
    let cols: [Vec<usize>; 2] = std::array::from_fn(|dir| (0..nb).map(|b| column(dir, b)).collect());
    let samples = super::problem::sparsity_samples_s_m(order, l);
    let ds = l / (samples.len().max(2) - 1) as f64;
    let eps = weights.sparsity_epsilon_n_per_m;
    // B = [B_j] (rows f_x(s_j), f_y(s_j)) and Z = [Δ_j B_j]; the sum is Bᵀ Z.
    let mut b = DMatrix::zeros(2 * samples.len(), ng);
    let mut z = DMatrix::zeros(2 * samples.len(), ng);
    let mut phi = vec![0.0; nb];
    for (j, &s) in samples.iter().enumerate() {
        let trap = if j == 0 || j + 1 == samples.len() { 0.5 } else { 1.0 };
        let c = weights.sparsity * ds * trap * weights.sparsity_sample_weights.get(j).copied().unwrap_or(1.0);
        series.basis(s, &mut phi);
        let f: [f64; 2] = std::array::from_fn(|dir| (0..nb).map(|k| g[cols[dir][k]] * phi[k]).sum());
        let delta = sparse_curvature_correction(f, c, eps, clip);
        for (dir, cd) in cols.iter().enumerate() {
            for (k, &col) in cd.iter().enumerate() {
                b[(2 * j + dir, col)] = phi[k];
                for a in 0..2 {
                    z[(2 * j + a, col)] = delta[a][dir] * phi[k];
                }
            }
        }
    }
    Some(b.tr_mul(&z))
}

/// (V1) in factored form: H_e = D RᵀR D (the Gauss–Newton Hessian from R of the QR of A) plus
/// [`sparse_hessian_correction`] (the quadratic penalties are exact in it already). None
/// without the sparsity term or when H_e is not positive definite.
fn exact_covariance(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &FitParams,
    red: &Reduced,
    r: &DMatrix<f64>,
    noise_var: f64,
) -> Option<ExactCovariance> {
    let correction = sparse_hessian_correction(problem, layout, weights, &params.globals, true)?;
    let ng = r.ncols();
    let rd = DMatrix::from_fn(ng, ng, |i, j| r[(i, j)] * red.d[j]);
    let h = rd.tr_mul(&rd) + correction;
    let chol = h.cholesky()?;
    Some(ExactCovariance { chol, jr: red.jr.clone(), noise_var })
}

/// The deflated first-order penalty bias b̂ of the globals, (B2) of the module docs, from
/// `wtp` = Wᵀp(ĝ) and the covariance's factor of H; None if it is not finite.
fn penalty_bias(
    problem: &FitProblem,
    layout: &ParamLayout,
    weights: &FourierWeights,
    params: &FitParams,
    cov: &Covariance,
    wtp: &DVector<f64>,
) -> Option<DVector<f64>> {
    let model = problem.penalty_model(layout, weights)?;
    let b1 = -cov.solve_hessian(wtp);
    // Wᵀp at ĝ − b̂₁, the first estimate of g₀ (cost_gradient gives 2 Wᵀp).
    let (_, grad) = model.cost_gradient(&(&params.globals - &b1));
    let b = cov.solve_hessian(&grad) * -0.5;
    b.iter().all(|x| x.is_finite()).then_some(b)
}

/// The gradient of |n0| (the base force, = the resultant for a free tip) and its value.
fn resultant_gradient(ev: &Evaluation) -> Option<(f64, DVector<f64>)> {
    let dz = ev.dz_dglobals.as_ref()?;
    let n0 = crate::rod::BaseWrench::from_z(&ev.z).force_n;
    let mag = n0.norm();
    let u = if mag > 0.0 { n0 / mag } else { Vector3::zeros() };
    Some((mag, dz.rows(0, 3).transpose() * u))
}

/// 1-σ of the resultant |n0| \[N\].
pub fn resultant_sd_n(c: &Conditioning, ev: &Evaluation) -> Option<f64> {
    resultant_gradient(ev).map(|(_, g)| c.sd(&g))
}

/// First-order penalty bias of the resultant |n0| \[N\] (None without a penalty).
pub fn resultant_bias_n(c: &Conditioning, ev: &Evaluation) -> Option<f64> {
    resultant_gradient(ev).and_then(|(_, g)| c.bias(&g))
}

/// Uncertainties of the sliding point forces (in layout order, not sorted); `sd` gives the
/// 1-σ of a quantity from its gradient with respect to the globals.
pub fn dirac_loads(
    sd: impl Fn(&DVector<f64>) -> f64,
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
) -> Vec<LoadUncertainty> {
    let l = problem.rod.length_m;
    let g = &params.globals;
    (0..layout.forces())
        .map(|k| {
            let (jx, jy, jb) = (layout.cx().start + k, layout.cy().start + k, layout.beta().start + k);
            let (s, dsig) = layout::sigma_of_beta(g[jb], problem.keep_out_m, l);
            let mut gs = DVector::zeros(g.len());
            gs[jb] = dsig;
            let (cx, cy) = (g[jx], g[jy]);
            let mag = cx.hypot(cy);
            let mut gm = DVector::zeros(g.len());
            if mag > 0.0 {
                gm[jx] = cx / mag;
                gm[jy] = cy / mag;
            }
            LoadUncertainty {
                s_m: s,
                s_sd_m: Some(sd(&gs)),
                magnitude_n: mag,
                magnitude_sd_n: sd(&gm),
                magnitude_bias_n: None,
                magnitude_sd_exact_n: None,
            }
        })
        .collect()
}

/// Uncertainties of the reported Fourier peaks (the first `count`, highest first).
///
/// The location's gradient follows the peak condition f·f' = 0; the magnitude's is that of
/// |F|, F = Σ_i w_i R(s_i) f(s_i) the lobe's trapezoid sum on the samples of the fit's
/// distribution (the quadrature of [`super::fourier::Peak::force_n`]), with the frames R(s_i) held.
/// `sd` gives the 1-σ of a quantity from its gradient with respect to the globals
/// ([`Conditioning::sd`], [`Covariance::sd`]).
pub fn fourier_peaks(sd: impl Fn(&DVector<f64>) -> f64, fit: &FourierFit, count: usize) -> Vec<LoadUncertainty> {
    fourier_peaks_biased(sd, None, None, fit, count)
}

/// The 1-σ of a quantity from its gradient with respect to the globals.
pub type SdOf<'a> = &'a dyn Fn(&DVector<f64>) -> f64;

/// [`fourier_peaks`] with the magnitudes' first-order penalty bias ∇hᵀ b̂ when `bias` (the
/// globals' b̂, [`Conditioning::penalty_bias`]) is given, and their 1-σ by (V1) when `exact` is.
pub fn fourier_peaks_biased(
    sd: impl Fn(&DVector<f64>) -> f64,
    bias: Option<&DVector<f64>>,
    exact: Option<SdOf<'_>>,
    fit: &FourierFit,
    count: usize,
) -> Vec<LoadUncertainty> {
    let layout = &fit.layout;
    let order = layout.order();
    let g = &fit.params.globals;
    let samples = &fit.distribution;
    let (Some(first), Some(last)) = (samples.first(), samples.last()) else { return Vec::new() };
    let l = last.0;
    let h = (last.0 - first.0) / (samples.len().max(2) - 1) as f64;
    let series = crate::rod::FourierSeries {
        order,
        length_m: l,
        coefficients: g.rows(layout.model().start, layout.model_len()).iter().copied().collect(),
    };
    let col = |dir: usize, b: usize| layout.fourier_column(dir, b).expect("a Fourier layout");
    let value = |phi: &[f64], dir: usize| (0..phi.len()).map(|b| g[col(dir, b)] * phi[b]).sum::<f64>();
    let mut phi = vec![0.0; 2 * order + 1];
    let mut out = Vec::new();
    for peak in fit.peaks.iter().take(count) {
        let [p0, d1, d2] = crate::rod::FourierSeries::basis_with_derivatives(order, l, peak.s_m);
        let (fx, fy) = (value(&p0, 0), value(&p0, 1));
        let (fx1, fy1) = (value(&d1, 0), value(&d1, 1));
        let (fx2, fy2) = (value(&d2, 0), value(&d2, 1));
        // h(s) = f·f' = 0 at an interior peak; ds* = −(∂h/∂q · dq) / (∂h/∂s).
        let dh_ds = fx1 * fx1 + fx * fx2 + fy1 * fy1 + fy * fy2;
        let interior = peak.s_m > 0.0 && peak.s_m < l && dh_ds < 0.0;
        let s_sd_m = interior.then(|| {
            let mut grad = DVector::zeros(g.len());
            for b in 0..p0.len() {
                grad[col(0, b)] = -(p0[b] * fx1 + fx * d1[b]) / dh_ds;
                grad[col(1, b)] = -(p0[b] * fy1 + fy * d1[b]) / dh_ds;
            }
            sd(&grad)
        });
        let u = if peak.force_n.norm() > 0.0 { peak.force_n.normalize() } else { Vector3::zeros() };
        let mut grad = DVector::zeros(g.len());
        let (a, b) = peak.lobe_samples;
        for (i, w) in super::fourier::lobe_weights(a, b, h) {
            series.basis(samples[i].0, &mut phi);
            // uᵀ R e_dir
            let r = &fit.frames[i];
            let (ux, uy) = (w * u.dot(&r.column(0)), w * u.dot(&r.column(1)));
            for (bb, p) in phi.iter().enumerate() {
                grad[col(0, bb)] += ux * p;
                grad[col(1, bb)] += uy * p;
            }
        }
        out.push(LoadUncertainty {
            s_m: peak.s_m,
            s_sd_m,
            magnitude_n: peak.force_n.norm(),
            magnitude_sd_n: sd(&grad),
            magnitude_bias_n: bias.map(|b| grad.dot(b)),
            magnitude_sd_exact_n: exact.map(|e| e(&grad)),
        });
    }
    out
}

/// Conditioning plus the 1-σ uncertainties of the reported loads and the resultant.
#[derive(Debug, Clone)]
pub struct FitUncertainty {
    /// Conditioning and covariance.
    pub conditioning: Conditioning,
    /// Per reported load, ordered by arc length.
    pub loads: Vec<LoadUncertainty>,
    /// 1-σ of the resultant |n0| \[N\].
    pub resultant_sd_n: Option<f64>,
    /// First-order penalty bias of |n0| \[N\] (module docs, (B2)): 0 for an unpenalised Fourier
    /// fit, None for point forces.
    pub resultant_bias_n: Option<f64>,
    /// The truncation and clamp-prior bias of |n0| against the richer candidates of
    /// [`FourierOrder::Auto`](crate::FourierOrder::Auto) \[N\] ([`super::auto::nested_bias_n`], (B3); None outside it or without
    /// a richer candidate).
    pub resultant_model_bias_n: Option<f64>,
    /// 1-σ of |n0| by (V1), with the penalty's exact Hessian \[N\] (`resultant_sd_n` where
    /// the fit has no penalty; None for point forces).
    pub resultant_sd_exact_n: Option<f64>,
}

impl FitUncertainty {
    /// The effective number of parameters of a fit with `layout`: the hat matrix's trace when
    /// its uncertainty is known (a penalised Fourier fit has fewer than its unknowns), else the
    /// number of global unknowns.
    pub fn effective_parameters(unc: Option<&Self>, layout: &ParamLayout) -> f64 {
        unc.map_or(layout.globals_len() as f64, |u| u.conditioning.effective_parameters)
    }

    /// For a sliding-Dirac fit (None when its evaluation has no Jacobian).
    ///
    /// When the fit's residuals are correlated along the rod
    /// ([`super::selection::CorrelatedNoise`]), the 1-σ of the loads and the resultant are the
    /// sandwich (gᵀH⁻¹ J̃ᵀ Σ J̃ H⁻¹ g)^½ with Σ that white + AR(1) model ([`CorrelatedSandwich`]),
    /// at least the white σ.
    pub fn dirac(problem: &FitProblem, fit: &super::dirac::DiracFit) -> Option<Self> {
        let ev = &fit.report.evaluation;
        let none = FourierWeights::NONE;
        let red = reduce(problem, &fit.layout, &none, &fit.params, ev)?;
        let c = analyse_reduced(problem, &fit.layout, &none, &fit.params, &red)?;
        let sandwich = CorrelatedSandwich::of(red, ev, &c);
        let sd = |g: &DVector<f64>| sandwich.as_ref().map_or(c.sd(g), |w| w.sd(g).max(c.sd(g)));
        let mut loads = dirac_loads(sd, problem, &fit.layout, &fit.params);
        loads.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
        let resultant_sd_n = resultant_gradient(ev).map(|(_, g)| sd(&g));
        Some(Self {
            conditioning: c,
            loads,
            resultant_sd_n,
            resultant_bias_n: None,
            resultant_model_bias_n: None,
            resultant_sd_exact_n: None,
        })
    }

    /// (σ_e² + b² + b_model²)^½ of |n0| \[N\], a bound of its RMS error: σ_e of (V1) (σ where
    /// it is not known), the penalties' bias (B2) and, under [`FourierOrder::Auto`](crate::FourierOrder::Auto), the nested bias
    /// (B3).
    pub fn resultant_sd_total_n(&self) -> Option<f64> {
        let biases = [self.resultant_bias_n, self.resultant_model_bias_n];
        self.resultant_sd_exact_n.or(self.resultant_sd_n).map(|sd| total_sd(sd, &biases))
    }

    /// For a Fourier fit, with the first `peaks` peaks (highest first) reported. Under
    /// correlated residuals (as [`FitUncertainty::dirac`]) the 1-σ of the peaks and the
    /// resultant are the sandwich with the penalised H⁻¹ as its bread, at least the white σ,
    /// and (V1)'s σ grows by the same ratio; the penalty biases are unchanged.
    pub fn fourier(problem: &FitProblem, fit: &FourierFit, peaks: usize) -> Option<Self> {
        let ev = &fit.report.evaluation;
        let red = reduce(problem, &fit.layout, &fit.weights, &fit.params, ev)?;
        let c = analyse_reduced(problem, &fit.layout, &fit.weights, &fit.params, &red)?;
        let sandwich = CorrelatedSandwich::of(red, ev, &c);
        let sd = |g: &DVector<f64>| sandwich.as_ref().map_or(c.sd(g), |w| w.sd(g).max(c.sd(g)));
        // An unpenalised fit has no penalty bias: zero, reported as such.
        let zero = DVector::zeros(fit.params.globals.len());
        let bias = c.penalty_bias.as_ref().unwrap_or(&zero);
        // (V1)'s σ, inflated by the sandwich's ratio to the white σ under correlated residuals.
        let exact_sd = |ce: &ExactCovariance, g: &DVector<f64>| {
            let white = c.sd(g);
            let ratio = sandwich.as_ref().map_or(1.0, |w| if white > 0.0 { (w.sd(g) / white).max(1.0) } else { 1.0 });
            ce.sd(g) * ratio
        };
        let exact = c.covariance_exact.as_ref().map(|ce| move |g: &DVector<f64>| exact_sd(ce, g));
        let exact_dyn = exact.as_ref().map(|f| f as SdOf<'_>);
        let mut loads = fourier_peaks_biased(sd, Some(bias), exact_dyn, fit, peaks);
        loads.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
        let grad = resultant_gradient(ev).map(|(_, g)| g);
        let resultant_sd_n = grad.as_ref().map(sd);
        let resultant_bias_n = grad.as_ref().map(|g| g.dot(bias));
        let resultant_sd_exact_n = match (&exact, &grad) {
            (Some(e), Some(g)) => Some(e(g)),
            _ => resultant_sd_n,
        };
        Some(Self {
            conditioning: c,
            loads,
            resultant_sd_n,
            resultant_bias_n,
            resultant_model_bias_n: None,
            resultant_sd_exact_n,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A seeded uniform generator on [−½, ½) for the random systems of the tests.
    struct Lcg(u64);

    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        }
    }

    /// A random reduced system: `rows_d` data rows J̃ over `ng` unknowns, then `npen` penalty
    /// rows of scale `pen` below them in A (D = I, no offsets).
    fn random_system(rng: &mut Lcg, rows_d: usize, npen: usize, ng: usize, pen: f64) -> Reduced {
        let jr = DMatrix::from_fn(rows_d, ng, |_, _| rng.next());
        let mut a = DMatrix::zeros(rows_d + npen, ng);
        a.rows_mut(0, rows_d).copy_from(&jr);
        a.rows_mut(rows_d, npen).copy_from(&DMatrix::from_fn(npen, ng, |_, _| pen * rng.next()));
        Reduced {
            jr,
            directions: Vec::new(),
            observations: rows_d,
            a,
            d: vec![1.0; ng],
            rss: 2.0,
            free: 4,
            penalty_gradient: None,
        }
    }

    /// The full-rank covariance R⁻¹ (I − Q_pᵀ Q_p) R⁻ᵀ against R⁻¹ Q_dᵀ Q_d R⁻ᵀ with Q formed
    /// explicitly, and edf = n − ‖Q_p‖²_F against ‖Q_d‖²_F, on a random penalised system.
    #[test]
    fn covariance_without_q_matches_the_explicit_q_formula() {
        let (rows_d, npen, ng) = (40, 12, 9);
        let mut rng = Lcg(7);
        let red = random_system(&mut rng, rows_d, npen, ng, 3.0);
        let mut rnd = || rng.next();
        let a = red.a.clone();
        let r = crate::estimate::solver::upper_factor(&a);
        let s_all = sorted_singular_values(r.clone());
        // The norm bounds decide full rank here, and agree with the singular values.
        let rinv = full_rank_inverse(&red, &r, None).expect("full rank by the bounds");
        assert_eq!(Some(&rinv), full_rank_inverse(&red, &r, Some(&s_all)).as_ref());
        // R⁻¹ is R's inverse, upper triangular.
        let eye = DMatrix::<f64>::identity(ng, ng);
        assert!((&r * &rinv - &eye).amax() < 1e-12 && (&rinv * &r - &eye).amax() < 1e-12);
        assert!((0..ng).all(|j| (j + 1..ng).all(|i| rinv[(i, j)] == 0.0)));
        let cov = covariance_of(&red, Some(rinv)).expect("full rank");
        // Its 1-σ of a gradient without forming C agrees with gᵀ C g.
        let c = cov.matrix();
        let g = DVector::from_fn(ng, |_, _| rnd());
        let dense = sd(&c, &g);
        assert!((cov.sd(&g) - dense).abs() < 1e-12 * dense, "{} vs {dense}", cov.sd(&g));
        let qr = a.clone().qr();
        let (q, r) = (qr.q(), qr.r());
        let qd = q.rows(0, rows_d).into_owned();
        let z = r.solve_upper_triangular(&qd.transpose()).expect("invertible");
        let edf = qd.norm_squared();
        let noise_var = 2.0 / ((rows_d - 4) as f64 - edf);
        let reference = &z * z.transpose() * noise_var;
        assert!(
            (cov.effective_parameters - edf).abs() < 1e-12 * ng as f64,
            "edf {} vs {edf}",
            cov.effective_parameters
        );
        let err = (&c - &reference).amax() / reference.amax();
        assert!(err < 1e-12, "relative difference {err:e}");
        // H⁻¹ g from the factor, against H = AᵀA solved directly (D = I here).
        let h = a.transpose() * &a;
        let x = cov.solve_hessian(&g);
        assert!((&h * &x - &g).amax() < 1e-10 * g.amax(), "H H⁻¹ g = g");
        // A repeated column: rank-deficient however R's diagonal rounds.
        let mut b = a.clone();
        let c0 = b.column(0).into_owned();
        b.column_mut(3).copy_from(&c0);
        let red_b = Reduced { a: b.clone(), ..red };
        let rb = crate::estimate::solver::upper_factor(&b);
        assert!(full_rank_inverse(&red_b, &rb, None).is_none());
        let cov_b = covariance_of(&red_b, None).expect("pseudo-inverse");
        // H⁺: H H⁺ H g = H g.
        let hb = b.transpose() * &b;
        let hg = &hb * &g;
        assert!((&hb * cov_b.solve_hessian(&hg) - &hg).amax() < 1e-9 * hg.amax(), "H H⁺ H = H");
    }

    /// The correlated sandwich's bread: for a penalised fit H⁻¹ = (AᵀA)⁻¹ with the penalty
    /// rows in A, and var = gᵀH⁻¹J̃ᵀΣJ̃H⁻¹g against the dense product on a random penalised
    /// system under a white + AR(1) Σ; unpenalised, with white Σ = σ̂² I, it is the white σ.
    #[test]
    fn correlated_sandwich_is_the_dense_product() {
        let (points, npen, ng) = (30, 10, 7);
        let rows_d = 2 * points;
        let mut rng = Lcg(11);
        let red = random_system(&mut rng, rows_d, npen, ng, 2.0);
        let mut rnd = || rng.next();
        let (jr, a) = (red.jr.clone(), red.a.clone());
        let r = crate::estimate::solver::upper_factor(&a);
        let cov = covariance_of(&red, full_rank_inverse(&red, &r, None)).expect("full rank");
        let hinv = cov.hessian_inverse();
        let eye = DMatrix::<f64>::identity(ng, ng);
        assert!((a.transpose() * &a * &hinv - &eye).amax() < 1e-10, "H H⁻¹ = I");
        // Row 2i is point i's first normal component, row 2i + 1 its second.
        let rows: Vec<(usize, [f64; 2])> =
            (0..rows_d).map(|k| (k / 2, if k % 2 == 0 { [1.0, 0.0] } else { [0.0, 1.0] })).collect();
        let (w, gc, rho) = ([2e-9, 1e-9], [4e-9, 3e-9], 0.7);
        let noise = crate::selection::CorrelatedNoise {
            white_var_m2: w,
            correlated_var_m2: gc,
            rho,
            lag1_z: 5.0,
            detected: true,
            dof: 10.0,
        };
        let sandwich = CorrelatedSandwich {
            jr: jr.clone(),
            rows: rows.clone(),
            points,
            bread: hinv.clone(),
            bread_scale: 1.0,
            noise,
        };
        let sigma = DMatrix::from_fn(rows_d, rows_d, |p, q| {
            let (i, j, c) = (p / 2, q / 2, p % 2);
            if c != q % 2 {
                0.0
            } else {
                gc[c] * rho.powi((i as i32 - j as i32).abs()) + if i == j { w[c] } else { 0.0 }
            }
        });
        let g = DVector::from_fn(ng, |_, _| rnd());
        let v = &jr * (&hinv * &g);
        let dense = (v.transpose() * &sigma * &v)[(0, 0)].sqrt();
        let got = sandwich.sd(&g);
        assert!((got - dense).abs() < 1e-12 * dense, "{got} vs {dense}");
        // No penalty, white Σ = σ̂² I: the white σ, from the covariance as the bread.
        let red_u = Reduced { a: jr.clone(), ..red };
        let ru = crate::estimate::solver::upper_factor(&jr);
        let cov_u = covariance_of(&red_u, full_rank_inverse(&red_u, &ru, None)).expect("full rank");
        let var = cov_u.noise_sd_m * cov_u.noise_sd_m;
        let white = crate::selection::CorrelatedNoise {
            white_var_m2: [var, var],
            correlated_var_m2: [0.0; 2],
            rho: 0.0,
            lag1_z: 0.0,
            detected: true,
            dof: 10.0,
        };
        let plain = CorrelatedSandwich { jr, rows, points, bread: cov_u.matrix(), bread_scale: var, noise: white };
        assert!((plain.sd(&g) - cov_u.sd(&g)).abs() < 1e-12 * cov_u.sd(&g), "{} vs {}", plain.sd(&g), cov_u.sd(&g));
    }
}
