//! Small numerical helpers shared by the rod model and its users: rotations, the damped
//! Newton method, dot products.
pub mod newton;
pub mod simd;
pub mod so3;

// Two dot products, one rounding each. Both sum four partial sums (lane l takes the indices
// ≡ l mod 4) and combine them as (s0 + s2) + (s1 + s3) + tail; they differ only in the products:
// `dot` rounds each product before adding it, `dot_fused` does not (`f64::mul_add`). Each has
// the same bits with or without the FMA instruction. They stay two because the fits' iterates
// depend on the last bits of both: the QR kernels take `dot_fused` (which with FMA is one
// instruction per lane), the penalty and the held model `dot`; either one everywhere would
// change the fits' results in their last digits (the CI sweep's CSVs would no longer be
// byte-identical), for no gain in accuracy.

/// Dot product with four partial sums, each product rounded before it is added.
#[inline]
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; 4];
    let (ca, cb) = (a.chunks_exact(4), b.chunks_exact(4));
    let (ra, rb) = (ca.remainder(), cb.remainder());
    for (x, y) in ca.zip(cb) {
        for l in 0..4 {
            acc[l] += x[l] * y[l];
        }
    }
    let tail: f64 = ra.iter().zip(rb).map(|(x, y)| x * y).sum();
    (acc[0] + acc[2]) + (acc[1] + acc[3]) + tail
}

/// Dot product with four partial sums of fused multiply-adds (`f64::mul_add`, exactly rounded
/// with or without the FMA instruction); the tail (length mod 4) plain. See [`dot`].
#[inline(always)]
pub fn dot_fused(a: &[f64], b: &[f64]) -> f64 {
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
