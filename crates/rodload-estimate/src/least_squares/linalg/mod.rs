//! Householder QR of the solver's stacked least squares matrices, with kernels compiled for
//! AVX2 and FMA where the CPU has them (the same bits as the portable code).
//!
//! The AVX2 path keeps two loops as intrinsics (`partial_sums_avx`, `update2_avx`) behind
//! `unsafe fn …<const AVX: bool>`: portable versions of both compiled under
//! `#[target_feature(enable = "avx2,fma")]` (the pattern of `rod/propagate.rs`), with the
//! accumulators and coefficients as locals, gave the same bits but measured 10–35% slower
//! (benches/linalg.rs; docs/performance.md).

use nalgebra::{DMatrix, DVector};

use crate::math::dot_fused as dot;

mod block;

use block::{BLOCK, CompactBlock, dots4x2};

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
pub struct StackedQr {
    /// Rows of A.
    dense: usize,
    /// Columns n (plus the right-hand side).
    cols: usize,
    /// Whether the diagonal block D sits below A.
    stacked: bool,
    /// Whether rows 0..n of A are upper triangular.
    pub(crate) triangular_top: bool,
    /// Column-major, rows() × (cols + 1).
    pub(crate) data: Vec<f64>,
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
    /// All zeros: `dense` rows of A (n = `cols` columns) and, if `stacked`, the n rows of D.
    pub fn zeros(dense: usize, cols: usize, stacked: bool) -> Self {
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

    /// Whether rows 0..n of A are upper triangular (R of an earlier factor on top).
    pub fn set_triangular_top(&mut self, yes: bool) {
        self.triangular_top = yes;
    }

    /// Rows of `[A; D]`.
    #[inline(always)]
    pub fn rows(&self) -> usize {
        self.dense + if self.stacked { self.cols } else { 0 }
    }

    /// Entry (i, j) of `[A; D | b]` (column n is the right-hand side).
    #[inline]
    pub fn at(&mut self, i: usize, j: usize) -> &mut f64 {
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
    pub fn factor(&mut self) {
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
    pub(crate) fn apply_qt(&self, b: &mut [f64]) {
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
    pub(crate) fn r(&self, i: usize, j: usize) -> f64 {
        if i == j { self.diag[j] } else { self.data[j * self.rows() + i] }
    }

    /// Least squares solution of `[A; D] x ≈ b`, or `None` if R is singular (the factor is kept).
    pub fn solve(&mut self) -> Option<DVector<f64>> {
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
    pub(crate) fn solve_normal(&self, q: &DVector<f64>) -> DVector<f64> {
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
