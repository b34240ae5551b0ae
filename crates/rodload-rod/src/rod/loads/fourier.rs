//! The Fourier series of a distributed follower force (paper eqs. 6, 7): its basis, the basis's
//! derivatives, and the force's value.

/// A distributed follower force over the whole rod as truncated Fourier series in the local
/// x and y directions (paper eqs. 6, 7):
///
/// ```text
/// f_x(s) = a_x0 + Σ_k a_xk sin(kπs/L) + b_xk cos(kπs/L)      (same for y),   f = R(s) (f_x, f_y, 0)
/// ```
/// Coefficients are stored as in eq. (9): `[a_x0..a_xN, a_y0..a_yN, b_x1..b_xN, b_y1..b_yN]`.
#[derive(Debug, Clone, PartialEq)]
pub struct FourierSeries {
    /// Order N.
    pub order: usize,
    /// Rod length L \[m\].
    pub length_m: f64,
    /// The 4N + 2 coefficients [N/m].
    pub coefficients: Vec<f64>,
}

impl FourierSeries {
    /// Number of coefficients, 4N + 2.
    pub fn len_for(order: usize) -> usize {
        4 * order + 2
    }

    /// Basis values at s, in coefficient order for one direction: [1, sin(kπs/L) (k = 1..N),
    /// cos(kπs/L) (k = 1..N)] written into `out` (length 2N + 1).
    #[inline]
    pub fn basis(&self, s: f64, out: &mut [f64]) {
        let n = self.order;
        let (head, rest) = out[..2 * n + 1].split_at_mut(1);
        head[0] = 1.0;
        let (sines, cosines) = rest.split_at_mut(n);
        harmonics(std::f64::consts::PI * s / self.length_m, n, |k, sk, ck| {
            sines[k - 1] = sk;
            cosines[k - 1] = ck;
        });
    }

    /// The basis of [`FourierSeries::basis`] at s with its first two derivatives in s:
    /// `[φ, φ', φ'']`, each of length 2N + 1, with ω_k = kπ/L:
    ///
    /// ```text
    /// φ = [1, sin ω_k s, cos ω_k s],  φ' = [0, ω_k cos ω_k s, −ω_k sin ω_k s],  φ'' = −ω_k² φ (k ≥ 1)
    /// ```
    /// Each harmonic by its own `sin_cos` (not the angle-addition recurrence of `basis`, which is
    /// the integrator's hot path): a few evaluations per fit, at the peaks.
    pub fn basis_with_derivatives(order: usize, length_m: f64, s: f64) -> [Vec<f64>; 3] {
        let w = std::f64::consts::PI / length_m;
        let mut out = [vec![0.0; 2 * order + 1], vec![0.0; 2 * order + 1], vec![0.0; 2 * order + 1]];
        out[0][0] = 1.0;
        for k in 1..=order {
            let kw = k as f64 * w;
            let (sn, cs) = (kw * s).sin_cos();
            out[0][k] = sn;
            out[1][k] = kw * cs;
            out[2][k] = -kw * kw * sn;
            out[0][order + k] = cs;
            out[1][order + k] = -kw * sn;
            out[2][order + k] = -kw * kw * cs;
        }
        out
    }

    /// Index of the coefficient multiplying basis function `b` (0..=2N) in direction `dir`
    /// (0 = x, 1 = y).
    #[inline]
    pub fn coefficient_index(&self, dir: usize, b: usize) -> usize {
        Self::index_of(self.order, dir, b)
    }

    /// [`FourierSeries::coefficient_index`] of a series of order `order`: the cosines and the
    /// constant of x, then of y (N + 1 each), then the sines of x, then of y (N each).
    #[inline]
    pub fn index_of(order: usize, dir: usize, b: usize) -> usize {
        let n = order;
        if b <= n { dir * (n + 1) + b } else { 2 * (n + 1) + dir * n + (b - n - 1) }
    }

    /// (f_x, f_y) at s [N/m].
    #[inline]
    pub fn value(&self, s: f64) -> (f64, f64) {
        let n = self.order;
        let c = &self.coefficients[..4 * n + 2];
        let (ax, rest) = c.split_at(n + 1);
        let (ay, rest) = rest.split_at(n + 1);
        let (bx, by) = rest.split_at(n);
        // Four partial sums (one per residue of k mod 4) keep the additions independent.
        let mut acc = [[0.0; 2]; 4];
        harmonics(std::f64::consts::PI * s / self.length_m, n, |k, sk, ck| {
            let a = &mut acc[k % 4];
            a[0] += ax[k] * sk + bx[k - 1] * ck;
            a[1] += ay[k] * sk + by[k - 1] * ck;
        });
        let fx = ax[0] + ((acc[0][0] + acc[1][0]) + (acc[2][0] + acc[3][0]));
        let fy = ay[0] + ((acc[0][1] + acc[1][1]) + (acc[2][1] + acc[3][1]));
        (fx, fy)
    }

    /// (f_x, f_y) at s from the basis values `phi` there (as written by [`FourierSeries::basis`]).
    #[inline]
    pub fn value_from_basis(&self, phi: &[f64]) -> (f64, f64) {
        let n = self.order;
        let c = &self.coefficients[..4 * n + 2];
        let (ax, rest) = c.split_at(n + 1);
        let (ay, rest) = rest.split_at(n + 1);
        let (bx, by) = rest.split_at(n);
        let phi = &phi[..2 * n + 1];
        let (sines, cosines) = phi[1..].split_at(n);
        let mut acc = [[0.0; 2]; 4];
        for k in 0..n {
            let a = &mut acc[k % 4];
            a[0] += ax[k + 1] * sines[k] + bx[k] * cosines[k];
            a[1] += ay[k + 1] * sines[k] + by[k] * cosines[k];
        }
        let fx = ax[0] + ((acc[0][0] + acc[1][0]) + (acc[2][0] + acc[3][0]));
        let fy = ay[0] + ((acc[0][1] + acc[1][1]) + (acc[2][1] + acc[3][1]));
        (fx, fy)
    }
}

/// Calls `f(k, sin kx, cos kx)` for k = 1..=n, in increasing k. Four interleaved recurrences
/// (each stepping k by 4 through the angle addition formulas) keep the dependency chains short.
#[inline(always)]
fn harmonics(x: f64, n: usize, mut f: impl FnMut(usize, f64, f64)) {
    if n == 0 {
        return;
    }
    let (s1, c1) = x.sin_cos();
    let (s2, c2) = (2.0 * s1 * c1, (c1 - s1) * (c1 + s1));
    let (s3, c3) = (s2 * c1 + c2 * s1, c2 * c1 - s2 * s1);
    let (s4, c4) = (2.0 * s2 * c2, (c2 - s2) * (c2 + s2));
    let mut sk = [s1, s2, s3, s4];
    let mut ck = [c1, c2, c3, c4];
    let mut k = 1;
    while k + 3 <= n {
        for l in 0..4 {
            f(k + l, sk[l], ck[l]);
        }
        for l in 0..4 {
            let (sn, cn) = (sk[l] * c4 + ck[l] * s4, ck[l] * c4 - sk[l] * s4);
            sk[l] = sn;
            ck[l] = cn;
        }
        k += 4;
    }
    for l in 0..(n + 1 - k) {
        f(k + l, sk[l], ck[l]);
    }
}

/// Largest Fourier order supported (basis values live on the stack).
pub const MAX_FOURIER_ORDER: usize = 64;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fourier_basis_and_value_match_direct_sums() {
        for order in [1usize, 2, 3, 4, 5, 7, 21, 64] {
            let coefficients: Vec<f64> = (0..FourierSeries::len_for(order)).map(|i| (i as f64 * 0.37).sin()).collect();
            let series = FourierSeries { order, length_m: 0.3, coefficients };
            let mut phi = vec![0.0; 2 * order + 1];
            for j in 0..=50 {
                let s = 0.3 * j as f64 / 50.0;
                series.basis(s, &mut phi);
                let (mut fx, mut fy) = (0.0, 0.0);
                for (b, p) in phi.iter().enumerate() {
                    let k = if b == 0 {
                        0
                    } else if b <= order {
                        b
                    } else {
                        b - order
                    } as f64;
                    let x = k * std::f64::consts::PI * s / 0.3;
                    let exact = if b == 0 {
                        1.0
                    } else if b <= order {
                        x.sin()
                    } else {
                        x.cos()
                    };
                    assert!((p - exact).abs() < 1e-13, "order {order}, s {s}, b {b}: {p} vs {exact}");
                    fx += series.coefficients[series.coefficient_index(0, b)] * exact;
                    fy += series.coefficients[series.coefficient_index(1, b)] * exact;
                }
                let (vx, vy) = series.value(s);
                let (wx, wy) = series.value_from_basis(&phi);
                for v in [vx - fx, vy - fy, wx - fx, wy - fy] {
                    assert!(v.abs() < 1e-12, "order {order}, s {s}: {v}");
                }
            }
        }
    }
}
