//! The blocked application of four reflectors at once (the compact form of
//! `StackedQr::apply_block`), with its dot products and updates as AVX2/FMA
//! intrinsics where the CPU has them.

/// Reflectors per block of [`StackedQr::factor`](super::StackedQr::factor).
pub(super) const BLOCK: usize = 4;

/// What `StackedQr::apply_block` needs besides the reflectors' common rows.
pub(super) struct CompactBlock<'t> {
    pub(super) first: usize,
    pub(super) rows: std::ops::Range<usize>,
    pub(super) taus: &'t [f64; BLOCK],
    /// v_rᵀ v_s for s < r.
    pub(super) gram: [[f64; BLOCK]; BLOCK],
    /// v_r at the head rows first..first + BLOCK.
    pub(super) hv: [[f64; BLOCK]; BLOCK],
}

impl CompactBlock<'_> {
    /// a ← H_3 H_2 H_1 H_0 a, given w_r = v_rᵀ a over the common rows `v` (`v` of the block's
    /// reflectors, restricted to those rows).
    #[inline(always)]
    pub(super) fn apply(&self, v: &[&[f64]; BLOCK], a: &mut [f64], w: [f64; BLOCK]) {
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
    pub(super) unsafe fn apply2<const AVX: bool>(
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
    pub(super) fn head(&self, a: &mut [f64], w: [f64; BLOCK]) -> [f64; BLOCK] {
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
/// once for both columns); with `AVX` (only inside `StackedQr::factor_fma`) by
/// [`partial_sums_avx`].
///
/// # Safety
/// With `AVX` the CPU must have AVX2 and FMA.
#[inline(always)]
pub(super) unsafe fn dots4x2<const AVX: bool>(v: &[&[f64]; BLOCK], a: &[f64], b: &[f64]) -> [[f64; BLOCK]; 2] {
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
