//! Levenberg–Marquardt for the fit, with the arc-length offsets α eliminated exactly.
//!
//! Each α_i moves only point i, along t_i = p'(s_i); the solver steps s_i = s_i* + (h/2) sin α_i
//! itself (see `bounded_step`), so the damped Gauss–Newton system separates: with Marquardt
//! scaling (damping μ · diag JᵀJ), the s_i step is `δs_i = −t_iᵀ(r_i + J_i δg) / (|t_i|²(1 + μ))`,
//! and the global step δg solves the least squares problem
//!
//! ```text
//! min ‖ W_i^½ (r_i + J_i δg) ‖² + μ ‖D δg‖²,    W_i^½ = I − (1 − √(μ/(1+μ))) t̂_i t̂_iᵀ
//! ```
//! by Householder QR of the stacked (3N_p + n_g) × n_g matrix, never forming JᵀJ. With μ → 0 it
//! is the exact Gauss–Newton step of the full problem.

use nalgebra::{DMatrix, DVector, Vector3};

use super::layout::ParamLayout;
use super::problem::{Evaluation, FitParams, FitProblem, PenaltyModel};
use crate::error::SolveError;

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
}

impl Termination {
    /// Whether this counts as converged.
    pub fn converged(self) -> bool {
        matches!(self, Self::CostConverged | Self::StepConverged | Self::GradientConverged)
    }
}

/// Settings of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LmOptions {
    /// Iteration limit.
    pub max_iterations: usize,
    /// Stop when an accepted step lowers the cost by less than this fraction, or when the
    /// damping has grown past 1e4 (the step is then a vanishing gradient step).
    pub cost_tolerance: f64,
    /// Initial damping μ.
    pub initial_damping: f64,
    /// Use forward finite differences instead of the exact Jacobian (for comparison only).
    pub finite_differences: bool,
    /// `(k, rms_m)`: stop after k iterations if the RMS is still above rms_m.
    pub abandon: Option<(usize, f64)>,
    /// Hold the Jacobian over accepted steps that lower the cost by less than
    /// [`HOLD_BELOW_DECREASE`] while it still predicts the decrease of Σ|r_i|² to
    /// [`HOLD_DATA_GAIN`] (a held step costs one plain integration and a small QR instead of
    /// the tangent integration and the full QR); relinearise after a rejected held step and
    /// before stopping, so that the stopping rule is always met with a fresh Jacobian.
    pub reuse_jacobian: bool,
    /// With [`LmOptions::reuse_jacobian`] and penalty rows: the first step, and the step after
    /// an accepted one whose decrease of Σ|r_i|² the linear model predicted to within
    /// [`HELD_MODEL_DATA_GAIN`], goes to the minimum of the model (the data rows linearised, the
    /// penalty exact; `minimise_held_model` in this module) instead of taking one Gauss–Newton step of it;
    /// the Jacobian is recomputed at the point it reaches (or, if that point is worse, a plain
    /// step follows from a fresh linearisation). The penalty is the nonlinear part of the
    /// Fourier fits (its Gauss–Newton model is too curved, so plain steps converge linearly),
    /// while the data rows are close to linear there.
    pub solve_held_model: bool,
    /// On convergence, stop at the point of the last linearisation instead of taking the
    /// converged step and linearising after it: the step (evaluated, without the Jacobian) is
    /// left in [`FitReport::last_step`], and [`take_last_step`] completes the solve exactly as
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
            initial_damping: 1e-3,
            finite_differences: false,
            abandon: None,
            reuse_jacobian: false,
            solve_held_model: false,
            defer_last_step: false,
        }
    }
}

/// Outcome of a solve.
#[derive(Debug, Clone)]
pub struct FitReport {
    /// Why it stopped.
    pub termination: Termination,
    /// Accepted plus rejected steps.
    pub iterations: usize,
    /// Model evaluations (each one shooting solve and integration).
    pub evaluations: usize,
    /// The evaluation at the returned parameters, with its Jacobian (the last accepted one;
    /// with [`LmOptions::defer_last_step`], the one before the converged step).
    pub evaluation: Evaluation,
    /// With [`LmOptions::defer_last_step`]: the converged step not taken (its parameters and
    /// evaluation, without the Jacobian).
    pub last_step: Option<(FitParams, Evaluation)>,
    /// The factors of the data rows at `evaluation`'s Jacobian that the solve computed (for a
    /// solve that continues from it, [`resume`]).
    factors: Vec<DataFactor>,
}

impl FitReport {
    /// True when the termination counts as converged and the tip conditions hold to 1e-8 of
    /// `load_scale_n` \[N\] (the issue's criterion for the constraint residual).
    pub fn converged(&self, load_scale_n: f64) -> bool {
        self.termination.converged() && self.evaluation.constraint_n <= 1e-8 * load_scale_n.max(1e-12)
    }
}

/// Smallest factor by which one accepted step lowers μ (Nielsen's rule uses 1/3). A gain ratio
/// ρ ≈ 1 says the linear model predicts the decrease exactly; the fits are close to linear
/// there (the Fourier model is linear in its coefficients), and with 1/3 the damping needed
/// about ten such steps to fall from μ₀ = 1e-3 to where the step is Gauss–Newton's.
const MIN_DAMPING_FACTOR: f64 = 1.0 / 30.0;

/// A held Jacobian is kept while the gain ratio of Σ|r_i|² alone (actual over predicted
/// decrease) stays within this of 1.
pub const HOLD_DATA_GAIN: f64 = 0.1;

/// The Jacobian is held only over steps that lower the cost by less than this fraction (the
/// tail of the fit, where the iterate no longer moves far from where it was linearised).
pub const HOLD_BELOW_DECREASE: f64 = 0.05;

/// Penalty rows at the current parameters, if the problem has them.
type Penalty = Option<(DVector<f64>, DMatrix<f64>)>;

/// Σ|r_i|² plus the penalty |p|².
fn objective(ev: &Evaluation, penalty: &Penalty) -> f64 {
    ev.sum_squares() + penalty.as_ref().map_or(0.0, |(p, _)| p.norm_squared())
}

/// Householder QR of a least squares matrix `[A; D]`, A dense (m × n) and D diagonal (n × n,
/// below A; absent for a plain dense A), with the right-hand side carried as column n, so that
/// Qᵀb comes out of the factorisation and Q is never formed.
///
/// Below its diagonal, column j is nonzero only in rows j..m of A and in rows 0..=j of D (the
/// reflectors of earlier columns fill the D rows in from the left), so reflector j spans the
/// contiguous rows j..m + j + 1 (j..m without D). When the first n rows of A are already upper
/// triangular (`triangular_top`: R of an earlier factor, with rows appended below), reflector j
/// spans row j and rows n..m + j + 1 only: rows j + 1..n stay zero in column j. Reflectors are
/// applied to the trailing columns four at a time, with each column staying in cache.
#[derive(Debug, Clone)]
struct StackedQr {
    /// Rows of A.
    dense: usize,
    /// Columns n (plus the right-hand side).
    cols: usize,
    /// Whether the diagonal block D sits below A.
    stacked: bool,
    /// Whether rows 0..n of A are upper triangular.
    triangular_top: bool,
    /// Column-major, rows() × (cols + 1).
    data: Vec<f64>,
    /// τ of each reflector (after [`StackedQr::factor`]).
    taus: Vec<f64>,
    /// The diagonal of R (after [`StackedQr::factor`]).
    diag: Vec<f64>,
}

/// The rows of reflector j below its head row j, for a matrix with `dense` rows of A, n
/// columns, and the options of [`StackedQr`].
#[inline(always)]
fn reflector_tail(j: usize, dense: usize, cols: usize, stacked: bool, triangular_top: bool) -> std::ops::Range<usize> {
    let start = if triangular_top { cols.max(j + 1) } else { j + 1 };
    start..dense + if stacked { j + 1 } else { 0 }
}

/// a ← (I − τ v vᵀ) a over reflector j's rows: its head row j (v = 1 there) and `tail`,
/// summed together when they are contiguous.
#[inline(always)]
fn reflect(j: usize, tail: std::ops::Range<usize>, tau: f64, v: &[f64], a: &mut [f64]) {
    if tail.start == j + 1 {
        let (v, a) = (&v[j..tail.end], &mut a[j..tail.end]);
        let w = tau * dot(v, a);
        for (x, vi) in a.iter_mut().zip(v) {
            *x = (-w).mul_add(*vi, *x);
        }
    } else {
        let w = tau * (a[j] + dot(&v[tail.clone()], &a[tail.clone()]));
        a[j] -= w;
        for (x, vi) in a[tail.clone()].iter_mut().zip(&v[tail]) {
            *x = (-w).mul_add(*vi, *x);
        }
    }
}

impl StackedQr {
    fn zeros(dense: usize, cols: usize, stacked: bool) -> Self {
        let rows = dense + if stacked { cols } else { 0 };
        Self {
            dense,
            cols,
            stacked,
            triangular_top: false,
            data: vec![0.0; rows * (cols + 1)],
            taus: Vec::new(),
            diag: Vec::new(),
        }
    }

    #[inline(always)]
    fn rows(&self) -> usize {
        self.dense + if self.stacked { self.cols } else { 0 }
    }

    #[inline]
    fn at(&mut self, i: usize, j: usize) -> &mut f64 {
        let m = self.rows();
        &mut self.data[j * m + i]
    }

    /// Rows of reflector j below its head row j.
    #[inline(always)]
    fn tail(&self, j: usize) -> std::ops::Range<usize> {
        reflector_tail(j, self.dense, self.cols, self.stacked, self.triangular_top)
    }

    /// Make column j's reflector: overwrite its tail rows of column j with v (v = 1 in the head
    /// row j) and return (τ, β) with H = I − τ v vᵀ and H x = β e_j.
    #[inline(always)]
    fn reflector(&mut self, j: usize) -> (f64, f64) {
        let m = self.rows();
        let tail = self.tail(j);
        let col = &mut self.data[j * m..(j + 1) * m];
        let alpha = col[j];
        let sigma = dot(&col[tail.clone()], &col[tail.clone()]);
        if sigma == 0.0 {
            col[j] = 1.0;
            return (0.0, alpha);
        }
        let norm = (alpha * alpha + sigma).sqrt();
        let beta = if alpha > 0.0 { -norm } else { norm };
        let tau = (beta - alpha) / beta;
        let inv = 1.0 / (alpha - beta);
        for x in &mut col[tail] {
            *x *= inv;
        }
        col[j] = 1.0;
        (tau, beta)
    }

    /// Apply reflectors `first..first + taus.len()` to column k.
    #[inline(always)]
    fn apply(&mut self, first: usize, taus: &[f64], k: usize) {
        let m = self.rows();
        let (dense, cols, stacked, tri) = (self.dense, self.cols, self.stacked, self.triangular_top);
        let (left, right) = self.data.split_at_mut(k * m);
        let target = &mut right[..m];
        for (r, &tau) in taus.iter().enumerate() {
            if tau == 0.0 {
                continue;
            }
            let j = first + r;
            let tail = reflector_tail(j, dense, cols, stacked, tri);
            reflect(j, tail, tau, &left[j * m..(j + 1) * m], target);
        }
    }
    /// The rows below their head rows `first..first + BLOCK` that a full block of reflectors
    /// spans: from the first tail row common to all (rows between a reflector's head and that
    /// row are zero in its column, see [`StackedQr`]) to the last row of any.
    #[inline(always)]
    fn block_rows(&self, first: usize) -> std::ops::Range<usize> {
        let start = if self.triangular_top { self.cols.max(first + BLOCK) } else { first + BLOCK };
        start..self.tail(first + BLOCK - 1).end
    }

    /// v_r[i] of reflector first + r at a head row i of the block (0 above its own head row).
    #[inline(always)]
    fn head_v(&self, first: usize, r: usize, i: usize) -> f64 {
        let j = first + r;
        match i.cmp(&j) {
            std::cmp::Ordering::Less => 0.0,
            std::cmp::Ordering::Equal => 1.0,
            std::cmp::Ordering::Greater => self.data[j * self.rows() + i],
        }
    }

    /// Apply the full block of reflectors `first..first + BLOCK` (factors `taus`) to columns
    /// `k0..=cols` (their products two columns at a time), in the compact form of H_3 H_2 H_1 H_0 a = a − Σ_r y_r v_r with
    ///
    /// ```text
    /// y_r = τ_r (v_rᵀ a − Σ_{s<r} (v_rᵀ v_s) y_s)
    /// ```
    /// (the same as applying them in turn, since v_rᵀ (H_{r−1}···H_0 a) = v_rᵀ a − Σ_{s<r} y_s v_rᵀ v_s):
    /// one pass over each column for the four products and one for the update, instead of four
    /// of each.
    ///
    /// # Safety
    /// With `AVX` the CPU must have AVX2 and FMA.
    #[inline(always)]
    unsafe fn apply_block<const AVX: bool>(&mut self, first: usize, taus: &[f64; BLOCK], k0: usize) {
        let m = self.rows();
        let rows = self.block_rows(first);
        let head = first..first + BLOCK;
        let mut gram = [[0.0; BLOCK]; BLOCK];
        {
            let v: [&[f64]; BLOCK] =
                std::array::from_fn(|r| &self.data[(first + r) * m + rows.start..(first + r) * m + rows.end]);
            for r in 1..BLOCK {
                for s in 0..r {
                    gram[r][s] = dot(v[r], v[s])
                        + head.clone().map(|i| self.head_v(first, r, i) * self.head_v(first, s, i)).sum::<f64>();
                }
            }
        }
        let hv: [[f64; BLOCK]; BLOCK] =
            std::array::from_fn(|r| std::array::from_fn(|l| self.head_v(first, r, first + l)));
        let n = self.cols;
        let (left, right) = self.data.split_at_mut(k0 * m);
        let v: [&[f64]; BLOCK] =
            std::array::from_fn(|r| &left[(first + r) * m + rows.start..(first + r) * m + rows.end]);
        let block = CompactBlock { first, rows: rows.clone(), taus, gram, hv };
        let mut pairs = right[..(n + 1 - k0) * m].chunks_exact_mut(2 * m);
        for pair in &mut pairs {
            let (a0, a1) = pair.split_at_mut(m);
            // SAFETY: the caller's.
            let [w0, w1] = unsafe { dots4x2::<AVX>(&v, &a0[rows.clone()], &a1[rows.clone()]) };
            // SAFETY: the caller's.
            unsafe { block.apply2::<AVX>(&v, a0, w0, a1, w1) };
        }
        let last = pairs.into_remainder();
        if !last.is_empty() {
            // SAFETY: the caller's.
            let [w, _] = unsafe { dots4x2::<AVX>(&v, &last[rows.clone()], &last[rows.clone()]) };
            block.apply(&v, last, w);
        }
    }

    /// Factorise in place (the right-hand side column along).
    fn factor(&mut self) {
        #[cfg(target_arch = "x86_64")]
        if crate::math::simd::has_avx2_fma() {
            // SAFETY: the CPU has the features `factor_fma` is compiled for.
            unsafe { self.factor_fma() };
            return;
        }
        // SAFETY: without AVX the kernel is portable.
        unsafe { self.factor_kernel::<false>() };
    }

    /// [`StackedQr::factor`] compiled for AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn factor_fma(&mut self) {
        // SAFETY: this function runs only where the CPU has AVX2 and FMA (its own precondition).
        unsafe { self.factor_kernel::<true>() };
    }

    /// The factorisation; `AVX` (only from [`StackedQr::factor_fma`]) takes the dot products with
    /// AVX2 and FMA intrinsics, with the same operations and bits as the portable code.
    ///
    /// # Safety
    /// With `AVX` the CPU must have AVX2 and FMA.
    #[inline(always)]
    unsafe fn factor_kernel<const AVX: bool>(&mut self) {
        let n = self.cols;
        self.diag = vec![0.0; n];
        self.taus = vec![0.0; n];
        let mut first = 0;
        while first < n {
            let width = BLOCK.min(n - first);
            let mut taus = [0.0; BLOCK];
            for r in 0..width {
                let j = first + r;
                let (tau, beta) = self.reflector(j);
                taus[r] = tau;
                self.diag[j] = beta;
                for k in j + 1..first + width {
                    self.apply(j, &taus[r..r + 1], k);
                }
            }
            if width == BLOCK {
                // SAFETY: the caller's.
                unsafe { self.apply_block::<AVX>(first, &taus, first + width) };
            } else {
                for k in first + width..=n {
                    self.apply(first, &taus[..width], k);
                }
            }
            self.taus[first..first + width].copy_from_slice(&taus[..width]);
            first += width;
        }
    }

    /// Qᵀ b for a vector of rows() entries (after [`StackedQr::factor`]).
    fn apply_qt(&self, b: &mut [f64]) {
        #[cfg(target_arch = "x86_64")]
        if crate::math::simd::has_avx2_fma() {
            // SAFETY: the CPU has the features `apply_qt_fma` is compiled for.
            unsafe { self.apply_qt_fma(b) };
            return;
        }
        self.apply_qt_kernel(b);
    }

    /// [`StackedQr::apply_qt`] compiled for AVX2 and FMA.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma")]
    fn apply_qt_fma(&self, b: &mut [f64]) {
        self.apply_qt_kernel(b);
    }

    #[inline(always)]
    fn apply_qt_kernel(&self, b: &mut [f64]) {
        let m = self.rows();
        for (j, &tau) in self.taus.iter().enumerate() {
            if tau != 0.0 {
                reflect(j, self.tail(j), tau, &self.data[j * m..(j + 1) * m], b);
            }
        }
    }

    /// R[i, j] for i ≤ j (after [`StackedQr::factor`]).
    #[inline]
    fn r(&self, i: usize, j: usize) -> f64 {
        if i == j { self.diag[j] } else { self.data[j * self.rows() + i] }
    }

    /// Least squares solution of `[A; D] x ≈ b`, or `None` if R is singular (the factor is kept).
    fn solve(&mut self) -> Option<DVector<f64>> {
        self.factor();
        let n = self.cols;
        // Back substitution R x = (Qᵀ b)[0..n].
        let m = self.rows();
        let mut x = DVector::from_fn(n, |i, _| self.data[n * m + i]);
        for i in (0..n).rev() {
            if self.diag[i] == 0.0 {
                return None;
            }
            let xi = x[i] / self.diag[i];
            x[i] = xi;
            let col = &self.data[i * m..i * m + i];
            for (xk, r) in x.as_mut_slice()[..i].iter_mut().zip(col) {
                *xk -= r * xi;
            }
        }
        Some(x)
    }

    /// z = (RᵀR)⁻¹ q (after [`StackedQr::factor`], R nonsingular): the Gauss–Newton metric's
    /// inverse applied to q, by two triangular solves.
    fn solve_normal(&self, q: &DVector<f64>) -> DVector<f64> {
        let n = self.cols;
        let m = self.rows();
        let mut z = q.clone();
        for i in 0..n {
            let col = &self.data[i * m..i * m + i];
            let dot_prev: f64 = col.iter().zip(z.as_slice()).map(|(r, zk)| r * zk).sum();
            z[i] = (z[i] - dot_prev) / self.diag[i];
        }
        for i in (0..n).rev() {
            let zi = z[i] / self.diag[i];
            z[i] = zi;
            let col = &self.data[i * m..i * m + i];
            for (zk, r) in z.as_mut_slice()[..i].iter_mut().zip(col) {
                *zk -= r * zi;
            }
        }
        z
    }
}

/// R (n × n, upper triangular) of the Householder QR of the m × n matrix `a` (m ≥ n), with the
/// solver's factorisation (R's rows may differ from another QR's in sign).
pub(crate) fn upper_factor(a: &DMatrix<f64>) -> DMatrix<f64> {
    let (m, n) = a.shape();
    let mut qr = StackedQr::zeros(m, n, false);
    qr.data[..m * n].copy_from_slice(a.as_slice());
    qr.factor();
    DMatrix::from_fn(n, n, |i, j| if i <= j { qr.r(i, j) } else { 0.0 })
}

/// Reflectors per block of [`StackedQr::factor`].
const BLOCK: usize = 4;

/// What [`StackedQr::apply_block`] needs besides the reflectors' common rows.
struct CompactBlock<'t> {
    first: usize,
    rows: std::ops::Range<usize>,
    taus: &'t [f64; BLOCK],
    /// v_rᵀ v_s for s < r.
    gram: [[f64; BLOCK]; BLOCK],
    /// v_r at the head rows first..first + BLOCK.
    hv: [[f64; BLOCK]; BLOCK],
}

impl CompactBlock<'_> {
    /// a ← H_3 H_2 H_1 H_0 a, given w_r = v_rᵀ a over the common rows `v` (`v` of the block's
    /// reflectors, restricted to those rows).
    #[inline(always)]
    fn apply(&self, v: &[&[f64]; BLOCK], a: &mut [f64], w: [f64; BLOCK]) {
        let y = self.head(a, w);
        let body = &mut a[self.rows.clone()];
        let len = body.len();
        let (v0, v1, v2, v3) = (&v[0][..len], &v[1][..len], &v[2][..len], &v[3][..len]);
        let ny = y.map(|yr| -yr);
        for ((((x, p0), p1), p2), p3) in body.iter_mut().zip(v0).zip(v1).zip(v2).zip(v3) {
            *x = ny[3].mul_add(*p3, ny[2].mul_add(*p2, ny[1].mul_add(*p1, ny[0].mul_add(*p0, *x))));
        }
    }

    /// [`CompactBlock::apply`] to two columns at once (each v_r loaded once for both); with
    /// `AVX` as in [`dots4x2`], by [`update2_avx`].
    ///
    /// # Safety
    /// With `AVX` the CPU must have AVX2 and FMA.
    #[inline(always)]
    unsafe fn apply2<const AVX: bool>(
        &self,
        v: &[&[f64]; BLOCK],
        a: &mut [f64],
        wa: [f64; BLOCK],
        b: &mut [f64],
        wb: [f64; BLOCK],
    ) {
        let (ya, yb) = (self.head(a, wa), self.head(b, wb));
        let (a, b) = (&mut a[self.rows.clone()], &mut b[self.rows.clone()]);
        let len = a.len();
        let b = &mut b[..len];
        let (v0, v1, v2, v3) = (&v[0][..len], &v[1][..len], &v[2][..len], &v[3][..len]);
        let (na, nb) = (ya.map(|y| -y), yb.map(|y| -y));
        // SAFETY: the caller's (with AVX the CPU has the features).
        #[cfg(target_arch = "x86_64")]
        let done = if AVX { unsafe { update2_avx([v0, v1, v2, v3], a, na, b, nb) } } else { 0 };
        #[cfg(not(target_arch = "x86_64"))]
        let done = 0;
        for i in done..len {
            let (p0, p1, p2, p3) = (v0[i], v1[i], v2[i], v3[i]);
            a[i] = na[3].mul_add(p3, na[2].mul_add(p2, na[1].mul_add(p1, na[0].mul_add(p0, a[i]))));
            b[i] = nb[3].mul_add(p3, nb[2].mul_add(p2, nb[1].mul_add(p1, nb[0].mul_add(p0, b[i]))));
        }
    }

    /// The coefficients y_r of column `a` from its products `w` over the common rows, with the
    /// block's head rows of `a` updated.
    #[inline(always)]
    fn head(&self, a: &mut [f64], w: [f64; BLOCK]) -> [f64; BLOCK] {
        let (first, hv) = (self.first, &self.hv);
        let mut y = [0.0; BLOCK];
        for r in 0..BLOCK {
            let head_dot: f64 = (0..BLOCK).map(|l| hv[r][l] * a[first + l]).sum();
            let carried: f64 = (0..r).map(|s| self.gram[r][s] * y[s]).sum();
            y[r] = self.taus[r] * (w[r] + head_dot - carried);
        }
        for l in 0..BLOCK {
            a[first + l] -= (0..BLOCK).map(|r| y[r] * hv[r][l]).sum::<f64>();
        }
        y
    }
}

/// The four dot products v_r · a and v_r · b, with four partial sums each (each v_r loaded
/// once for both columns); with `AVX` (only inside [`StackedQr::factor_fma`]) by
/// [`partial_sums_avx`].
///
/// # Safety
/// With `AVX` the CPU must have AVX2 and FMA.
#[inline(always)]
unsafe fn dots4x2<const AVX: bool>(v: &[&[f64]; BLOCK], a: &[f64], b: &[f64]) -> [[f64; BLOCK]; 2] {
    let len = a.len();
    let chunks = len / 4;
    // SAFETY: the caller's (with AVX the CPU has the features).
    #[cfg(target_arch = "x86_64")]
    let acc = if AVX { unsafe { partial_sums_avx(v, a, b) } } else { partial_sums(v, a, b) };
    #[cfg(not(target_arch = "x86_64"))]
    let acc = partial_sums(v, a, b);
    let col = |c: usize, x: &[f64]| -> [f64; BLOCK] {
        std::array::from_fn(|r| {
            let tail: f64 = (4 * chunks..len).map(|i| v[r][i] * x[i]).sum();
            (acc[c][r][0] + acc[c][r][2]) + (acc[c][r][1] + acc[c][r][3]) + tail
        })
    };
    [col(0, a), col(1, b)]
}

/// The partial sums of [`dots4x2`] over the rows' whole chunks of four: lane l of
/// `[column][r]` sums v_r[i] x[i] over i ≡ l (mod 4), fused in row order.
#[inline(always)]
fn partial_sums(v: &[&[f64]; BLOCK], a: &[f64], b: &[f64]) -> [[[f64; 4]; BLOCK]; 2] {
    let mut acc = [[[0.0; 4]; BLOCK]; 2];
    for q in 0..a.len() / 4 {
        let i = 4 * q;
        let av: [f64; 4] = a[i..i + 4].try_into().expect("chunk of 4");
        let bv: [f64; 4] = b[i..i + 4].try_into().expect("chunk of 4");
        for r in 0..BLOCK {
            let vr: [f64; 4] = v[r][i..i + 4].try_into().expect("chunk of 4");
            for l in 0..4 {
                acc[0][r][l] = vr[l].mul_add(av[l], acc[0][r][l]);
                acc[1][r][l] = vr[l].mul_add(bv[l], acc[1][r][l]);
            }
        }
    }
    acc
}

/// [`partial_sums`] in four-lane registers: the same fused products in the same order, so the
/// same bits. The portable loop compiles to the same vector products but stores every
/// accumulator on each pass; so does this one if the accumulators are read back through
/// references (an iterator over them) instead of by index (6% on the whole fit).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn partial_sums_avx(v: &[&[f64]; BLOCK], a: &[f64], b: &[f64]) -> [[[f64; 4]; BLOCK]; 2] {
    use std::arch::x86_64::{__m256d, _mm256_fmadd_pd, _mm256_loadu_pd, _mm256_setzero_pd, _mm256_storeu_pd};
    let len = a.len();
    let b = &b[..len];
    let v: [&[f64]; BLOCK] = std::array::from_fn(|r| &v[r][..len]);
    let mut acc: [[__m256d; BLOCK]; 2] = [[_mm256_setzero_pd(); BLOCK]; 2];
    for q in 0..len / 4 {
        let i = 4 * q;
        // SAFETY: i + 4 ≤ len, the length of a, b and every v_r.
        unsafe {
            let av = _mm256_loadu_pd(a.as_ptr().add(i));
            let bv = _mm256_loadu_pd(b.as_ptr().add(i));
            for r in 0..BLOCK {
                let vr = _mm256_loadu_pd(v[r].as_ptr().add(i));
                acc[0][r] = _mm256_fmadd_pd(vr, av, acc[0][r]);
                acc[1][r] = _mm256_fmadd_pd(vr, bv, acc[1][r]);
            }
        }
    }
    std::array::from_fn(|c| {
        std::array::from_fn(|r| {
            let mut lanes = [0.0; 4];
            // SAFETY: lanes holds four f64.
            unsafe { _mm256_storeu_pd(lanes.as_mut_ptr(), acc[c][r]) };
            lanes
        })
    })
}

/// The update loop of [`CompactBlock::apply2`] over the rows' whole chunks of four, in
/// four-lane registers (a ← a + Σ_r na_r v_r, b likewise, fused in the order r = 0..3 as
/// there: the same bits), with the eight coefficients held in registers; the portable loop
/// reloads them on every pass. All slices have the length of `a`; returns the first row not
/// updated.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma")]
#[inline]
fn update2_avx(v: [&[f64]; BLOCK], a: &mut [f64], na: [f64; BLOCK], b: &mut [f64], nb: [f64; BLOCK]) -> usize {
    use std::arch::x86_64::{_mm256_fmadd_pd, _mm256_loadu_pd, _mm256_set1_pd, _mm256_storeu_pd};
    let len = a.len();
    assert!(b.len() == len && v.iter().all(|vr| vr.len() == len), "update2_avx: slices of unequal length");
    let ca = na.map(|c| _mm256_set1_pd(c));
    let cb = nb.map(|c| _mm256_set1_pd(c));
    let chunks = len / 4;
    for q in 0..chunks {
        let i = 4 * q;
        // SAFETY: i + 4 ≤ len, the length of every slice (asserted above).
        unsafe {
            let p = v.map(|vr| _mm256_loadu_pd(vr.as_ptr().add(i)));
            let mut x = _mm256_loadu_pd(a.as_ptr().add(i));
            let mut y = _mm256_loadu_pd(b.as_ptr().add(i));
            for r in 0..BLOCK {
                x = _mm256_fmadd_pd(ca[r], p[r], x);
                y = _mm256_fmadd_pd(cb[r], p[r], y);
            }
            _mm256_storeu_pd(a.as_mut_ptr().add(i), x);
            _mm256_storeu_pd(b.as_mut_ptr().add(i), y);
        }
    }
    4 * chunks
}

/// Dot product with four partial sums.
#[inline(always)]
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] = x[l].mul_add(y[l], acc[l]);
        }
    }
    let mut tail = 0.0;
    for (x, y) in ra.iter().zip(rb) {
        tail += x * y;
    }
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
}

/// The linearisation a step is computed from: ∂r/∂g and the tangents p'(s_i) of the last
/// evaluation with the Jacobian (an earlier iterate's when [`LmOptions::reuse_jacobian`] holds
/// it), numbered so that [`DataFactor`] knows when it is stale.
struct Linearisation<'a> {
    jac: &'a DMatrix<f64>,
    rates: &'a [Vector3<f64>],
    generation: usize,
}

/// The offsets' projections of a step at damping μ: t̂_i (0 for a held point) and
/// keep = 1 − √(μ/(1+μ)), so that W_i^½ x = x − keep · t̂_i (t̂_iᵀ x).
fn projections(rates: &[Vector3<f64>], free: &[bool], mu: f64) -> (Vec<Vector3<f64>>, f64) {
    let ahat = free
        .iter()
        .zip(rates)
        .map(|(&is_free, t)| if is_free && t.norm_squared() > 0.0 { t.normalize() } else { Vector3::zeros() })
        .collect();
    (ahat, 1.0 - (mu / (1.0 + mu)).sqrt())
}

/// Write the data rows W^½ J into rows 0..3 N_p of `qr` and the right-hand side −W^½ r into
/// its last column.
fn fill_data_rows(qr: &mut StackedQr, jac: &DMatrix<f64>, ahat: &[Vector3<f64>], keep: f64, res: &[Vector3<f64>]) {
    let ng = jac.ncols();
    for (i, (a, r)) in ahat.iter().zip(res).enumerate() {
        let block = jac.rows(3 * i, 3);
        let proj_j = a.transpose() * block;
        let proj_r = a.dot(r);
        for c in 0..3 {
            for j in 0..ng {
                *qr.at(3 * i + c, j) = block[(c, j)] - keep * a[c] * proj_j[j];
            }
            *qr.at(3 * i + c, ng) = -(r[c] - keep * a[c] * proj_r);
        }
    }
}

/// The data block of the step's least squares problem, factorised (Householder QR), for a held
/// Jacobian ([`LmOptions::reuse_jacobian`]). Its offsets are undamped (μ_α = 0), so that their
/// exact elimination projects point i's rows normal to t_i: each free point gives the two rows
/// n_kᵀ J_i (n_1, n_2 ⊥ t̂_i), a held point its three. The factor then depends on neither the
/// residuals nor μ, and a step reuses it while the linearisation and the free points stay the
/// same, at the cost of the small QR of R, the penalty rows and the damping.
#[derive(Debug, Clone)]
struct DataFactor {
    generation: usize,
    free: Vec<bool>,
    /// The direction each row measures, with its point.
    rows: Vec<(usize, Vector3<f64>)>,
    qr: StackedQr,
}

/// Two unit vectors completing the unit t to an orthonormal basis.
pub(crate) fn normals(t: &Vector3<f64>) -> [Vector3<f64>; 2] {
    let a = if t.x.abs() < 0.9 { Vector3::x() } else { Vector3::y() };
    let n1 = t.cross(&a).normalize();
    [n1, t.cross(&n1)]
}

impl DataFactor {
    fn new(lin: &Linearisation, free: &[bool]) -> Self {
        let jac = lin.jac;
        let ng = jac.ncols();
        let mut rows = Vec::with_capacity(3 * free.len());
        for (i, (&is_free, t)) in free.iter().zip(lin.rates).enumerate() {
            if is_free && t.norm_squared() > 0.0 {
                rows.extend(normals(&t.normalize()).map(|n| (i, n)));
            } else {
                rows.extend([Vector3::x(), Vector3::y(), Vector3::z()].map(|n| (i, n)));
            }
        }
        let mut qr = StackedQr::zeros(rows.len(), ng, false);
        let m = qr.rows();
        for (out, col) in qr.data.chunks_exact_mut(m).zip(jac.column_iter()) {
            for (x, (i, n)) in out.iter_mut().zip(&rows) {
                *x = n.x * col[3 * i] + n.y * col[3 * i + 1] + n.z * col[3 * i + 2];
            }
        }
        qr.factor();
        Self { generation: lin.generation, free: free.to_vec(), rows, qr }
    }

    /// The factor of `factors` for this linearisation and free set, built (and kept, two at
    /// most: all points free, and the free set after the active-set pass) if there is none.
    fn find<'f>(factors: &'f mut Vec<Self>, lin: &Linearisation, free: &[bool]) -> &'f Self {
        if let Some(k) = factors.iter().position(|f| f.generation == lin.generation && f.free == free) {
            return &factors[k];
        }
        factors.retain(|f| f.generation == lin.generation);
        if factors.len() >= FACTORS_KEPT {
            factors.remove(0);
        }
        factors.push(Self::new(lin, free));
        &factors[factors.len() - 1]
    }
}

/// Data factors kept by [`DataFactor::find`].
const FACTORS_KEPT: usize = 2;

/// One damped step (δg, δs) for damping μ from the linearisation `lin` at the residuals `res`;
/// only the points marked in `free` move. Without `factors` one QR of the stacked data rows
/// (offsets damped with μ), dense penalty rows and damping; with them (a held Jacobian) the
/// data rows come as R of their [`DataFactor`] (undamped offsets) with Qᵀ applied to the
/// right-hand side, and the QR is the small one of R, the penalty rows and the damping.
fn step(
    lin: &Linearisation,
    res: &[Vector3<f64>],
    penalty: &Penalty,
    mu: f64,
    free: &[bool],
    factors: Option<&mut Vec<DataFactor>>,
) -> Option<(DVector<f64>, DVector<f64>, StackedQr)> {
    let jac = lin.jac;
    let np = res.len();
    let ng = jac.ncols();
    let npen = penalty.as_ref().map_or(0, |(p, _)| p.len());
    let scale: Vec<f64> = (0..ng)
        .map(|j| {
            let pen = penalty.as_ref().map_or(0.0, |(_, w)| w.column(j).norm_squared());
            (jac.column(j).norm_squared() + pen).sqrt()
        })
        .collect();
    let smax = scale.iter().copied().fold(0.0, f64::max).max(1e-300);
    // Penalty rows with a single nonzero (the roughness rows) merge with that column's damping
    // row: ‖ρ δ_j + p‖² + μ s_j² δ_j² = (d δ_j + ρ p / d)² + const with d² = ρ² + μ s_j².
    let mut diag_sq: Vec<f64> = (0..ng).map(|j| mu * scale[j].max(1e-9 * smax).powi(2)).collect();
    let mut diag_rhs = vec![0.0; ng];
    let mut dense_penalty = Vec::new();
    if let Some((p, w)) = penalty {
        for r in 0..npen {
            let row = w.row(r);
            let mut nonzero = (0..ng).filter(|&j| row[j] != 0.0);
            match (nonzero.next(), nonzero.next()) {
                (Some(j), None) => {
                    diag_sq[j] += row[j] * row[j];
                    diag_rhs[j] -= row[j] * p[r];
                }
                _ => dense_penalty.push(r),
            }
        }
    }
    // The rows above the penalty: W^½ J (3 N_p), or R of its factor (n_g); μ of the offsets.
    let factor = factors.map(|f| DataFactor::find(f, lin, free));
    let top = if factor.is_some() { ng } else { 3 * np };
    let dense = top + dense_penalty.len();
    let mut qr = StackedQr::zeros(dense, ng, true);
    let mu_alpha = match factor {
        Some(f) => {
            let mut qtb: Vec<f64> = f.rows.iter().map(|(i, n)| -n.dot(&res[*i])).collect();
            f.qr.apply_qt(&mut qtb);
            for (j, &b) in qtb[..ng].iter().enumerate() {
                for i in 0..=j {
                    *qr.at(i, j) = f.qr.r(i, j);
                }
                *qr.at(j, ng) = b;
            }
            qr.triangular_top = true;
            0.0
        }
        None => {
            let (ahat, keep) = projections(lin.rates, free, mu);
            fill_data_rows(&mut qr, jac, &ahat, keep, res);
            mu
        }
    };
    if let Some((p, w)) = penalty {
        for (k, &r) in dense_penalty.iter().enumerate() {
            for j in 0..ng {
                *qr.at(top + k, j) = w[(r, j)];
            }
            *qr.at(top + k, ng) = -p[r];
        }
    }
    for j in 0..ng {
        let d = diag_sq[j].sqrt();
        *qr.at(dense + j, j) = d;
        *qr.at(dense + j, ng) = diag_rhs[j] / d;
    }
    let dg = qr.solve()?;
    let ds = offsets_step(lin, res, &dg, free, mu_alpha);
    Some((dg, ds, qr))
}

/// The offsets' steps that go with δg: δs_i = −t_iᵀ(r_i + J_i δg) / (|t_i|² (1 + μ_α)) for the
/// free points, 0 for the others.
fn offsets_step(
    lin: &Linearisation,
    res: &[Vector3<f64>],
    dg: &DVector<f64>,
    free: &[bool],
    mu_alpha: f64,
) -> DVector<f64> {
    let jdg = lin.jac * dg;
    let mut ds = DVector::zeros(res.len());
    for i in (0..res.len()).filter(|&i| free[i]) {
        let ti = lin.rates[i];
        let t2 = ti.norm_squared();
        if t2 > 0.0 {
            let ri = res[i] + jdg.fixed_rows::<3>(3 * i);
            ds[i] = -ti.dot(&ri) / (t2 * (1.0 + mu_alpha));
        }
    }
    ds
}

/// A trial step: δg, the projected arc-length steps δs_i and the new offsets α_i.
struct Step {
    dg: DVector<f64>,
    ds: DVector<f64>,
    alpha: DVector<f64>,
    /// The points whose offsets moved (off their bounds or stepping inwards).
    free: Vec<bool>,
    /// The factorised least squares system of the step (R of its Gauss–Newton metric).
    factor: StackedQr,
}

/// The damped step with the offsets moved in s rather than α, inside the box
/// s_i ∈ [max(0, s_i* − h/2), min(L, s_i* + h/2)] (the range of s_i* + (h/2) sin α_i within the
/// rod), treated as an active set: a point on a bound whose step points outwards is held there
/// and the step recomputed; a point that crosses a bound from inside stops on it. The new α_i =
/// asin((s_i − s_i*)/(h/2)).
///
/// Stepping in s is the same Gauss–Newton step (δs_i = (ds_i/dα_i) δα_i to first order) without
/// the blow-up of δα_i where ds_i/dα_i → 0, and the active set keeps the linear model honest:
/// without it the model keeps promising the decrease of pushing the last point past L, the gain
/// ratio stalls and the damping climbs.
#[allow(clippy::too_many_arguments)]
fn bounded_step(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
    lin: &Linearisation,
    res: &[Vector3<f64>],
    penalty: &Penalty,
    mu: f64,
    mut factors: Option<&mut Vec<DataFactor>>,
) -> Option<Step> {
    let bx = OffsetBox::new(problem, layout, params);
    let np = layout.points;
    let mut free: Vec<bool> = (0..np).map(|i| layout.free_alpha().contains(&i)).collect();
    loop {
        let (dg, mut ds, factor) = step(lin, res, penalty, mu, &free, factors.as_deref_mut())?;
        let mut changed = false;
        for i in 0..np {
            if free[i] && bx.pushes_out(i, ds[i]) {
                free[i] = false;
                changed = true;
            }
        }
        if changed {
            continue;
        }
        let alpha = bx.clamp_all(&free, &mut ds, &params.alpha);
        return Some(Step { dg, ds, alpha, free, factor });
    }
}

/// The offsets' box s_i ∈ [max(0, s_i* − h/2), min(L, s_i* + h/2)] at the current s_i.
struct OffsetBox {
    nominal: Vec<f64>,
    h: f64,
    s_now: Vec<f64>,
    bounds: Vec<(f64, f64)>,
}

impl OffsetBox {
    fn new(problem: &FitProblem, layout: &ParamLayout, params: &FitParams) -> Self {
        let l = problem.rod.length_m;
        let h = problem.observed.spacing_m(l);
        let nominal = problem.observed.nominal_s_m(l);
        let s_now =
            (0..layout.points).map(|i| super::layout::s_of_alpha(nominal[i], params.alpha[i], h, l).0).collect();
        let bounds = nominal.iter().map(|&s| ((s - 0.5 * h).max(0.0), (s + 0.5 * h).min(l))).collect();
        Self { nominal, h, s_now, bounds }
    }

    /// Whether point i sits on a bound and `ds` points outwards.
    fn pushes_out(&self, i: usize, ds: f64) -> bool {
        let eps = 1e-12 * self.h;
        let (lo, hi) = self.bounds[i];
        (ds > 0.0 && self.s_now[i] >= hi - eps) || (ds < 0.0 && self.s_now[i] <= lo + eps)
    }

    /// Stop the free points' steps `ds` on their bounds (zero the others') and return the new
    /// offsets α_i = asin((s_i − s_i*)/(h/2)).
    fn clamp_all(&self, free: &[bool], ds: &mut DVector<f64>, alpha: &DVector<f64>) -> DVector<f64> {
        let mut alpha = alpha.clone();
        for i in 0..free.len() {
            if !free[i] {
                ds[i] = 0.0;
                continue;
            }
            let (lo, hi) = self.bounds[i];
            ds[i] = (self.s_now[i] + ds[i]).clamp(lo, hi) - self.s_now[i];
            alpha[i] = ((self.s_now[i] + ds[i] - self.nominal[i]) / (0.5 * self.h)).clamp(-1.0, 1.0).asin();
        }
        alpha
    }
}

/// Iteration limit of [`minimise_held_model`].
const HELD_MODEL_ITERATIONS: usize = 100;

/// Correction pairs kept by [`minimise_held_model`]'s quasi-Newton updates.
const HELD_MODEL_MEMORY: usize = 30;

/// [`minimise_held_model`] refreshes its preconditioner (the Gauss–Newton metric at its
/// iterate) after this many iterations.
const HELD_MODEL_REFRESH: usize = 20;

/// With [`LmOptions::solve_held_model`], the Jacobian is held (and the next step minimises the
/// held model) after an accepted step whose decrease of Σ|r_i|² the linear model predicted to
/// within this fraction.
pub const HELD_MODEL_DATA_GAIN: f64 = 0.02;

/// [`minimise_held_model`] stops when its predicted decrease falls below this fraction of
/// the outer iteration's stopping decrease.
const HELD_MODEL_TOLERANCE: f64 = 0.1;

/// The data part of the held model, ‖R δ − β‖², R upper triangular (column-major, n × n).
struct HeldData {
    n: usize,
    r: Vec<f64>,
    beta: Vec<f64>,
}

impl HeldData {
    /// ‖R δ − β‖² and its gradient 2 Rᵀ(R δ − β).
    fn cost_gradient(&self, d: &DVector<f64>) -> (f64, DVector<f64>) {
        let n = self.n;
        let mut e: Vec<f64> = self.beta.iter().map(|b| -b).collect();
        for j in 0..n {
            let dj = d[j];
            for (ei, rij) in e[..=j].iter_mut().zip(&self.r[j * n..j * n + j + 1]) {
                *ei += rij * dj;
            }
        }
        let grad = DVector::from_fn(n, |j, _| 2.0 * crate::math::dot(&self.r[j * n..j * n + j + 1], &e[..=j]));
        (crate::math::dot(&e, &e), grad)
    }
}

/// The minimiser of the held model (a held Jacobian, [`LmOptions::solve_held_model`]), from
/// the first step `first` of that model at damping μ: the data rows linearised, with the
/// offsets eliminated (R of the [`DataFactor`] for `first`'s free points, undamped), and the
/// penalty rows exact,
///
/// ```text
/// Φ(δ) = ‖R δ − β‖² + ‖p(g + δ)‖²,    β = (Qᵀ b)[..n_g],  b = −n_kᵀ r_i
/// ```
/// by limited-memory BFGS preconditioned with the Gauss–Newton metric of the model (`first`'s
/// at the start, so that the first direction is `first`'s step; refreshed at the iterate every
/// [`HELD_MODEL_REFRESH`] iterations, since the metric of the smoothed L1 term changes by
/// orders of magnitude as a lobe shrinks), with a backtracking line search, until the
/// predicted decrease −½ ∇Φᵀd falls below `tolerance`. The model costs a few microseconds to
/// evaluate, against a trial evaluation and a QR for an iteration of the outer solver; the
/// offsets follow δ as in [`offsets_step`], stopping on their bounds.
#[allow(clippy::too_many_arguments)]
fn minimise_held_model(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
    lin: &Linearisation,
    res: &[Vector3<f64>],
    mu: f64,
    first: Step,
    factors: &mut Vec<DataFactor>,
    penalty: &PenaltyModel,
    tolerance: f64,
) -> Step {
    let ng = layout.globals_len();
    let data = {
        let f = DataFactor::find(factors, lin, &first.free);
        let mut qtb: Vec<f64> = f.rows.iter().map(|(i, n)| -n.dot(&res[*i])).collect();
        f.qr.apply_qt(&mut qtb);
        qtb.truncate(ng);
        let r =
            (0..ng).flat_map(|j| (0..ng).map(move |i| (i, j))).map(|(i, j)| if i <= j { f.qr.r(i, j) } else { 0.0 });
        HeldData { n: ng, r: r.collect(), beta: qtb }
    };
    let model = |d: &DVector<f64>| {
        let (data_cost, data_grad) = data.cost_gradient(d);
        let (cost, grad) = penalty.cost_gradient(&(&params.globals + d));
        (data_cost + cost, data_grad + grad)
    };
    let (mut phi, mut grad) = model(&DVector::zeros(ng));
    let mut d = DVector::zeros(ng);
    let mut metric = None;
    let mut pairs: Vec<(DVector<f64>, DVector<f64>, f64)> = Vec::with_capacity(HELD_MODEL_MEMORY);
    for it in 0..HELD_MODEL_ITERATIONS {
        if it > 0 && it % HELD_MODEL_REFRESH == 0 {
            let rows = Some(penalty.rows(&(&params.globals + &d)));
            if let Some((_, _, qr)) = step(lin, res, &rows, mu, &first.free, Some(factors)) {
                metric = Some(qr);
                pairs.clear();
            }
        }
        // Two-loop recursion, H₀ = (2 RₛᵀRₛ)⁻¹.
        let mut q = -&grad;
        let mut coef = vec![0.0; pairs.len()];
        for (k, (sk, yk, rho)) in pairs.iter().enumerate().rev() {
            coef[k] = rho * sk.dot(&q);
            q.axpy(-coef[k], yk, 1.0);
        }
        let mut dir = metric.as_ref().unwrap_or(&first.factor).solve_normal(&q) * 0.5;
        for (k, (sk, yk, rho)) in pairs.iter().enumerate() {
            let b = rho * yk.dot(&dir);
            dir.axpy(coef[k] - b, sk, 1.0);
        }
        let slope = grad.dot(&dir);
        // Also stops on a NaN slope.
        if slope.is_nan() || slope >= 0.0 || -0.5 * slope < tolerance {
            break;
        }
        let mut t = 1.0;
        let accepted = loop {
            let trial = &d + &dir * t;
            let (v, g) = model(&trial);
            if v <= phi + 1e-4 * t * slope {
                break Some((trial, v, g));
            }
            if t < 1e-6 {
                break None;
            }
            t *= 0.5;
        };
        let Some((next, v, g)) = accepted else { break };
        let sk = &next - &d;
        let yk = &g - &grad;
        let sy = sk.dot(&yk);
        if sy > 1e-12 * sk.norm() * yk.norm() {
            if pairs.len() == HELD_MODEL_MEMORY {
                pairs.remove(0);
            }
            pairs.push((sk, yk, 1.0 / sy));
        }
        d = next;
        phi = v;
        grad = g;
    }
    let mut ds = offsets_step(lin, res, &d, &first.free, 0.0);
    let alpha = OffsetBox::new(problem, layout, params).clamp_all(&first.free, &mut ds, &params.alpha);
    Step { dg: d, ds, alpha, ..first }
}

/// An evaluation with the Jacobian, exact or by finite differences as `opts` says.
fn with_jacobian(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
    z: Option<crate::rod::shooting::Vec6>,
    opts: &LmOptions,
) -> Result<Evaluation, SolveError> {
    if opts.finite_differences {
        problem.evaluate_finite_differences(layout, params, z)
    } else {
        problem.evaluate(layout, params, z, true)
    }
}

/// Minimise ½ Σ|r_i|² from `params` (updated in place to the solution).
pub fn solve(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &mut FitParams,
    opts: &LmOptions,
) -> Result<FitReport, SolveError> {
    let ev = with_jacobian(problem, layout, params, None, opts)?;
    let mut report = solve_from(problem, layout, params, ev, opts)?;
    report.evaluations += 1;
    Ok(report)
}

/// [`solve`] from `ev`, an evaluation with the Jacobian at `params` (for example the last one
/// of an earlier fit to the same points); `ev` is not counted among the evaluations.
pub fn solve_from(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &mut FitParams,
    ev: Evaluation,
    opts: &LmOptions,
) -> Result<FitReport, SolveError> {
    solve_factored(problem, layout, params, ev, Vec::new(), opts)
}

/// [`solve_from`] the solution of an earlier solve (`params`, the parameters it returned, and
/// its `report`, for example with other penalty weights over the same points), reusing the
/// factors of the data rows it computed at that evaluation's Jacobian (they depend on neither
/// the residuals nor the penalty). The same result as [`solve_from`] from `report.evaluation`,
/// bit for bit; a step `report` left over ([`LmOptions::defer_last_step`]) is dropped.
pub fn resume(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &mut FitParams,
    report: FitReport,
    opts: &LmOptions,
) -> Result<FitReport, SolveError> {
    let mut factors = report.factors;
    for f in &mut factors {
        f.generation = 0;
    }
    solve_factored(problem, layout, params, report.evaluation, factors, opts)
}

/// [`solve_from`] with `factors` of `ev`'s linearisation (generation 0) already computed.
fn solve_factored(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &mut FitParams,
    mut ev: Evaluation,
    mut factors: Vec<DataFactor>,
    opts: &LmOptions,
) -> Result<FitReport, SolveError> {
    let np = ev.residuals.len();
    let mut evaluations = 0;
    let mut mu = opts.initial_damping;
    let mut nu = 2.0;
    let mut iterations = 0;
    let mut termination = Termination::MaxIterations;
    let mut rejected_in_a_row = 0;
    let penalty_model = problem.penalty_model(layout);
    let mut penalty = penalty_model.as_ref().map(|m| m.rows(&params.globals));
    // The held linearisation while `ev` has no Jacobian (LmOptions::reuse_jacobian).
    let mut held: Option<Evaluation> = None;
    // LmOptions::solve_held_model: whether the next step minimises the model of the current
    // linearisation (the first one does; see the hold rule below).
    let held_model = opts.reuse_jacobian && opts.solve_held_model && penalty_model.is_some();
    let mut model_next = held_model;
    let mut generation = 0;
    let mut last_step = None;
    while iterations < opts.max_iterations {
        if let Some((k, rms)) = opts.abandon
            && iterations >= k
            && ev.rms_m() > rms
        {
            termination = Termination::Abandoned;
            break;
        }
        iterations += 1;
        let cost = objective(&ev, &penalty);
        // The step, and the decrease of Σ|r_i|² and of the penalty that the linearised model
        // predicts, for the gain ratios.
        // The penalty model when this step minimises the held model.
        let inner = if model_next { penalty_model.as_ref() } else { None };
        let (step, predicted_data, predicted, (z_guess, dc_dz)) = {
            let src = held.as_ref().unwrap_or(&ev);
            let Some(jac) = src.jacobian.as_ref() else {
                termination = Termination::NoProgress;
                break;
            };
            let lin = Linearisation { jac, rates: &src.rates, generation };
            let Some(mut st) = bounded_step(
                problem,
                layout,
                params,
                &lin,
                &ev.residuals,
                &penalty,
                mu,
                opts.reuse_jacobian.then_some(&mut factors),
            ) else {
                termination = Termination::NoProgress;
                break;
            };
            if let Some(model) = inner {
                let tolerance = HELD_MODEL_TOLERANCE * opts.cost_tolerance * cost;
                st = minimise_held_model(
                    problem,
                    layout,
                    params,
                    &lin,
                    &ev.residuals,
                    mu,
                    st,
                    &mut factors,
                    model,
                    tolerance,
                );
            }
            let jdg = jac * &st.dg;
            let linear: f64 = (0..np)
                .map(|i| (ev.residuals[i] + jdg.fixed_rows::<3>(3 * i) + src.rates[i] * st.ds[i]).norm_squared())
                .sum();
            // The held model's penalty is exact; a Gauss–Newton step's is linearised.
            let linear_penalty = match inner {
                Some(model) => model.cost_gradient(&(&params.globals + &st.dg)).0,
                None => penalty.as_ref().map_or(0.0, |(p, w)| (p + w * &st.dg).norm_squared()),
            };
            let sse = ev.sum_squares();
            // The base wrench to first order, z + (∂z/∂g) δg, to start the trial's shooting.
            let z_guess = match &src.dz_dglobals {
                Some(dz) if opts.reuse_jacobian => ev.z + dz * &st.dg,
                _ => ev.z,
            };
            let dc_dz = if opts.reuse_jacobian { src.dc_dz } else { None };
            (st, sse - linear, (cost - linear - linear_penalty).max(1e-300), (z_guess, dc_dz))
        };
        let Step { dg, ds, alpha, .. } = step;
        let trial = FitParams { globals: &params.globals + &dg, alpha };
        // Trial without the Jacobian: rejected trials cost one plain integration.
        let outcome = problem.evaluate_from(layout, &trial, Some(z_guess), dc_dz.as_ref(), false);
        evaluations += 1;
        // The trial's penalty rows, their Jacobian only once the step is taken.
        let trial_penalty = penalty_model.as_ref().map(|m| m.values(&trial.globals));
        match outcome.map(|new| {
            let new_cost = new.sum_squares() + trial_penalty.as_ref().map_or(0.0, |p| p.norm_squared());
            (new, new_cost)
        }) {
            Ok((new, new_cost)) if new_cost < cost => {
                penalty = penalty_model.as_ref().map(|m| m.rows(&trial.globals));
                let decrease = (cost - new_cost) / cost.max(1e-300);
                let step_size = dg.norm() / (params.globals.norm() + 1e-12);
                let data_rho = (ev.sum_squares() - new.sum_squares()) / predicted_data;
                let previous = std::mem::replace(params, trial);
                // Nielsen's damping update (Madsen, Nielsen & Tingleff 2004, §3.2), with the
                // decrease per step bounded by MIN_DAMPING_FACTOR instead of 1/3.
                let rho = (cost - new_cost) / predicted;
                mu = (mu * MIN_DAMPING_FACTOR.max(1.0 - (2.0 * rho - 1.0).powi(3))).max(1e-12);
                nu = 2.0;
                rejected_in_a_row = 0;
                let small = decrease < opts.cost_tolerance
                    || (step_size < 1e-12 && ds.amax() < 1e-12 * problem.observed.spacing_m(problem.rod.length_m));
                let keep = opts.reuse_jacobian
                    && inner.is_none()
                    && !small
                    && if held_model {
                        (data_rho - 1.0).abs() < HELD_MODEL_DATA_GAIN
                    } else {
                        decrease < HOLD_BELOW_DECREASE && (data_rho - 1.0).abs() < HOLD_DATA_GAIN
                    };
                model_next = keep && held_model;
                if keep {
                    if held.is_none() {
                        held = Some(std::mem::replace(&mut ev, new));
                    } else {
                        ev = new;
                    }
                    continue;
                }
                let was_held = held.take().is_some();
                if small && !was_held && opts.defer_last_step {
                    last_step = Some((std::mem::replace(params, previous), new));
                    termination = if decrease < opts.cost_tolerance {
                        Termination::CostConverged
                    } else {
                        Termination::StepConverged
                    };
                    break;
                }
                ev = with_jacobian(problem, layout, params, Some(new.z), opts)?;
                evaluations += 1;
                generation += 1;
                if small && !was_held {
                    termination = if decrease < opts.cost_tolerance {
                        Termination::CostConverged
                    } else {
                        Termination::StepConverged
                    };
                    break;
                }
            }
            _ if inner.is_some() => {
                // The model's minimum lies too far for its linearisation: a plain step next,
                // from a fresh linearisation.
                model_next = false;
                if held.take().is_some() {
                    ev = with_jacobian(problem, layout, params, Some(ev.z), opts)?;
                    evaluations += 1;
                    generation += 1;
                }
                continue;
            }
            _ if held.is_some() => {
                // A held linearisation gone stale: linearise here and try again, μ unchanged.
                held = None;
                ev = with_jacobian(problem, layout, params, Some(ev.z), opts)?;
                evaluations += 1;
                generation += 1;
                continue;
            }
            _ => {
                mu *= nu;
                nu *= 2.0;
                rejected_in_a_row += 1;
                if mu > 1e4 {
                    termination =
                        if rejected_in_a_row > 12 { Termination::NoProgress } else { Termination::CostConverged };
                    break;
                }
            }
        }
        // Gradient test: the global gradient Jᵀr relative to ‖J‖‖r‖.
        if let Some(j) = ev.jacobian.as_ref() {
            let r = DVector::from_iterator(3 * np, ev.residuals.iter().flat_map(|v| v.iter().copied()));
            let mut g = j.tr_mul(&r);
            if let Some((p, w)) = &penalty {
                g += w.tr_mul(p);
            }
            if g.amax() <= 1e-12 * j.amax() * r.norm().max(1e-300) {
                termination = Termination::GradientConverged;
                break;
            }
        }
    }
    // Only factors of the linearisation at `ev` are of use after the solve: none if `ev` is
    // evaluated anew here (a held linearisation leaves `ev` without its Jacobian).
    if ev.jacobian.is_none() {
        ev = with_jacobian(problem, layout, params, Some(ev.z), opts)?;
        evaluations += 1;
        factors.clear();
    }
    factors.retain(|f| f.generation == generation);
    Ok(FitReport { termination, iterations, evaluations, evaluation: ev, last_step, factors })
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
    if let Some((next, new)) = report.last_step.take() {
        report.factors.clear();
        *params = next;
        report.evaluation = with_jacobian(problem, layout, params, Some(new.z), opts)?;
        report.evaluations += 1;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lcg(seed: &mut u64) -> f64 {
        *seed = seed.wrapping_mul(6364136223846793005).wrapping_add(1442695040888963407);
        (*seed >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    }

    /// [`StackedQr::solve`] against the least squares solution of the explicitly stacked
    /// matrix by nalgebra's SVD, for plain, stacked and triangular-top layouts, with column
    /// counts that do and do not fill the reflector blocks.
    #[test]
    fn stacked_qr_solves_the_least_squares_problem_of_the_stacked_matrix() {
        let mut seed = 11u64;
        // The blocks' common rows have lengths ≡ 0, 1, 2, 3 (mod 4) among these (the vector
        // loops' tails).
        for (dense, cols, stacked, tri) in [
            (40, 8, false, false),
            (40, 11, false, false),
            (42, 10, false, false),
            (37, 9, true, false),
            (39, 9, true, false),
            (30, 13, true, true),
            (33, 10, true, true),
            (12, 12, true, true),
        ] {
            let mut qr = StackedQr::zeros(dense, cols, stacked);
            qr.triangular_top = tri;
            let rows = qr.rows();
            let mut full = DMatrix::zeros(rows, cols);
            let mut b = DVector::zeros(rows);
            for i in 0..dense {
                for j in 0..cols {
                    if !(tri && i < cols && i > j) {
                        full[(i, j)] = lcg(&mut seed);
                    }
                }
                b[i] = lcg(&mut seed);
            }
            if stacked {
                for j in 0..cols {
                    full[(dense + j, j)] = 0.5 + lcg(&mut seed);
                    b[dense + j] = lcg(&mut seed);
                }
            }
            for i in 0..rows {
                for j in 0..cols {
                    *qr.at(i, j) = full[(i, j)];
                }
                *qr.at(i, cols) = b[i];
            }
            // The AVX2/FMA build and the portable one give the same bits.
            let mut portable = qr.clone();
            // SAFETY: the portable kernel.
            unsafe { portable.factor_kernel::<false>() };
            let mut dispatched = qr.clone();
            dispatched.factor();
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&portable.data), bits(&dispatched.data), "{dense} × {cols}: factor");
            assert_eq!(bits(&portable.diag), bits(&dispatched.diag), "{dense} × {cols}: diagonal");
            assert_eq!(bits(&portable.taus), bits(&dispatched.taus), "{dense} × {cols}: τ");
            let x = qr.solve().expect("full rank");
            let reference = full.clone().svd(true, true).solve(&b, 1e-14).expect("solves");
            let err = (&x - &reference).amax() / reference.amax();
            assert!(err < 1e-12, "{dense} × {cols} stacked {stacked} triangular {tri}: relative error {err:e}");
            // The kept factor solves the normal equations AᵀA z = q.
            let q = DVector::from_fn(cols, |_, _| lcg(&mut seed));
            let z = qr.solve_normal(&q);
            let normal = full.tr_mul(&full);
            let err = (&normal * &z - &q).amax() / (normal.amax() * z.amax());
            assert!(err < 1e-13, "{dense} × {cols}: normal equations residual {err:e}");
        }
    }
}
