//! The covariance of the globals (module docs of [`super`]): the reduced system J̃, A = [J̃; W] D⁻¹,
//! and the sandwich from the QR of A (full rank) or its pseudo-inverse.

use nalgebra::{DMatrix, DVector, Vector3};

use super::sd;
use crate::layout::ParamLayout;
use crate::problem::{Evaluation, FitParams, FitProblem, FourierWeights};

/// The covariance of the globals alone, without the conditioning numbers (what
/// [`crate::prune::fit_pruned`] needs; [`super::analyse`] adds the rest).
#[derive(Debug, Clone)]
pub struct Covariance {
    form: CovarianceForm,
    /// σ̂² \[m²\].
    pub(super) noise_var: f64,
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
pub(super) struct Reduced {
    /// J̃, (3 N_p − free) × n_g.
    pub(super) jr: DMatrix<f64>,
    /// The point and direction of each row of J̃.
    pub(super) directions: Vec<(usize, Vector3<f64>)>,
    /// The observed coordinates 3 N_p.
    pub(super) observations: usize,
    /// [J̃; W] D⁻¹.
    pub(super) a: DMatrix<f64>,
    /// The column norms D.
    pub(super) d: Vec<f64>,
    /// |r̃|² \[m²\].
    pub(super) rss: f64,
    /// Free offsets.
    pub(super) free: usize,
    /// Wᵀp, the gradient of ½|p|² at the fit (None without a penalty).
    pub(super) penalty_gradient: Option<DVector<f64>>,
    /// The known noise variance per coordinate \[m²\] (`--noise-sd-m`): the covariance's σ²
    /// in place of |r̃|²/dof (None: estimated from the residuals).
    pub(super) known_var_m2: Option<f64>,
}

pub(super) fn reduce(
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
            directions.extend(crate::solver::normals(&t).map(|n| (i, n)));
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
    let known_var_m2 = problem.observed.known_noise_sd_m().map(|s| s * s);
    Some(Reduced { jr, directions, observations: 3 * np, a, d, rss, free, penalty_gradient, known_var_m2 })
}

/// Singular values, largest first.
pub(super) fn sorted_singular_values(m: DMatrix<f64>) -> Vec<f64> {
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
pub(super) fn full_rank_inverse(red: &Reduced, r: &DMatrix<f64>, s_all: Option<&[f64]>) -> Option<DMatrix<f64>> {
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
pub(super) fn covariance_of(red: &Reduced, rinv: Option<DMatrix<f64>>) -> Option<Covariance> {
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
    let noise_var = red.known_var_m2.unwrap_or(red.rss / dof);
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

#[cfg(test)]
pub(in crate::conditioning) mod tests {
    use super::*;

    /// A seeded uniform generator on [−½, ½) for the random systems of the tests.
    pub(in crate::conditioning) struct Lcg(pub(in crate::conditioning) u64);

    impl Lcg {
        pub(in crate::conditioning) fn next(&mut self) -> f64 {
            self.0 = self.0.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
            (self.0 >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        }
    }

    /// A random reduced system: `rows_d` data rows J̃ over `ng` unknowns, then `npen` penalty
    /// rows of scale `pen` below them in A (D = I, no offsets).
    pub(in crate::conditioning) fn random_system(
        rng: &mut Lcg,
        rows_d: usize,
        npen: usize,
        ng: usize,
        pen: f64,
    ) -> Reduced {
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
            known_var_m2: None,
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
}
