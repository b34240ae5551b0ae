//! The covariances beyond the white Gauss–Newton sandwich: under residuals correlated along the
//! rod ([`CorrelatedSandwich`]) and with the penalty's exact Hessian, (V1) of [`super`].

use nalgebra::{DMatrix, DVector};

use super::Conditioning;
use super::covariance::Reduced;
use crate::layout::ParamLayout;
use crate::problem::{Evaluation, FitParams, FitProblem, FourierWeights};

/// The covariance of a fit under noise correlated along the rod: for a gradient g,
/// v = J̃ H⁻¹ g (H⁻¹ = C/σ̂², C the white covariance) over the rows of J̃, each row's
/// direction projected on the normal frames of [`crate::noise::normal_frames`], and
/// var = vᵀ Σ v with Σ the residuals' [`crate::selection::CorrelatedNoise`].
pub struct CorrelatedSandwich {
    jr: DMatrix<f64>,
    /// Per row of J̃: its point and its projections on the point's two normal frames.
    rows: Vec<(usize, [f64; 2])>,
    points: usize,
    /// H⁻¹ times `bread_scale`: the white covariance C = σ̂² H⁻¹ of an unpenalised fit (with
    /// `bread_scale` = σ̂²), the penalised H⁻¹ itself (1).
    bread: DMatrix<f64>,
    bread_scale: f64,
    noise: crate::selection::CorrelatedNoise,
}

impl CorrelatedSandwich {
    /// The sandwich of a fit whose residuals are correlated (None when they are white), from
    /// its reduced system `red` and white conditioning `c`.
    pub(super) fn of(red: Reduced, ev: &Evaluation, c: &Conditioning) -> Option<Self> {
        let noise = crate::selection::CorrelatedNoise::from_residuals(&ev.residuals, &ev.model_points);
        let white_var = c.noise_sd_m * c.noise_sd_m;
        if !noise.detected || white_var <= 0.0 {
            return None;
        }
        let frames = crate::noise::normal_frames(&ev.model_points);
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
/// ([`crate::problem::PenaltyModel`]'s rows). Returns K − M².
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
    let crate::layout::ModelKind::Fourier { order } = layout.model else { return None };
    if weights.sparsity <= 0.0 {
        return None;
    }
    let ng = g.len();
    let l = problem.rod.length_m;
    let series = crate::rod::FourierSeries { order, length_m: l, coefficients: Vec::new() };
    let nb = 2 * order + 1;
    let column = |dir: usize, b: usize| layout.fourier_column(dir, b).expect("a Fourier layout");
    let cols: [Vec<usize>; 2] = std::array::from_fn(|dir| (0..nb).map(|b| column(dir, b)).collect());
    let samples = crate::problem::sparsity_samples_s_m(order, l);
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
pub(super) fn exact_covariance(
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::conditioning::covariance::tests::{Lcg, random_system};
    use crate::conditioning::covariance::{covariance_of, full_rank_inverse};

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
