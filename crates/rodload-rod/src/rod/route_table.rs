//! A tendon's routing given as a table: rows (s, x, y) of its position in the cross-section
//! (material frame), interpolated by a C² cubic spline so that r, r' and r'' are continuous
//! (r'' enters the tendon's load through p̈, T3 of docs/tendons.md).
//!
//! Each component is the not-a-knot cubic spline through the rows: on [s_k, s_k+1] with
//! h = s_k+1 − s_k and the second derivatives M_k at the rows,
//!
//! ```text
//! S(s) = y_k + q (δ_k − h (2 M_k + M_k+1)/6) + q² M_k/2 + q³ (M_k+1 − M_k)/(6h),   q = s − s_k
//! h_k−1 M_k−1 + 2 (h_k−1 + h_k) M_k + h_k M_k+1 = 6 (δ_k − δ_k−1),   δ_k = (y_k+1 − y_k)/h_k
//! ```
//! at the interior rows, and S''' continuous at the second and the last but one row (the
//! not-a-knot ends; no end derivative is assumed, unlike the natural spline's S'' = 0). For a
//! smooth routing the errors are O(h⁴) in r, O(h³) in r', O(h²) in r''; a constant or linear
//! table is reproduced exactly (up to rounding).

use nalgebra::Vector3;

use crate::error::RodError;

/// A tendon's position in the cross-section and its first two arc-length derivatives at one s
/// (material frame): \[m\], \[1\], \[1/m\].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Route {
    /// r(s).
    pub r: Vector3<f64>,
    /// r'(s).
    pub r_s: Vector3<f64>,
    /// r''(s).
    pub r_ss: Vector3<f64>,
}

/// Fewest rows of a table (the not-a-knot spline through 4 rows is their cubic).
pub const MIN_ROUTE_ROWS: usize = 4;

/// Most rows of a table.
pub const MAX_ROUTE_ROWS: usize = 100_000;

/// A tabulated routing r(s) = (x(s), y(s), 0) and its spline.
#[derive(Debug, Clone, PartialEq)]
pub struct RouteTable {
    /// The rows (s \[m\], x \[m\], y \[m\]) as given.
    rows: Vec<[f64; 3]>,
    /// The spline's second derivatives at the rows, (x'', y'') [1/m].
    second: Vec<[f64; 2]>,
}

impl RouteTable {
    /// The spline through `rows` = (s, x, y): at least [`MIN_ROUTE_ROWS`] rows, finite, with s
    /// strictly increasing. Coverage of the tendon and the offset's bound are checked by
    /// [`RouteTable::check`].
    pub fn new(rows: Vec<[f64; 3]>) -> Result<Self, RodError> {
        if rows.len() < MIN_ROUTE_ROWS || rows.len() > MAX_ROUTE_ROWS {
            return Err(RodError::RouteTable {
                row: 0,
                reason: format!(
                    "{} rows: a table needs {MIN_ROUTE_ROWS} to {MAX_ROUTE_ROWS} rows (s_m, x_m, y_m)",
                    rows.len()
                ),
            });
        }
        for (i, r) in rows.iter().enumerate() {
            if !r.iter().all(|c| c.is_finite()) {
                return Err(RodError::RouteTable { row: i, reason: format!("{r:?} is not finite") });
            }
            if i > 0 && r[0] <= rows[i - 1][0] {
                return Err(RodError::RouteTable {
                    row: i,
                    reason: format!(
                        "s_m = {} does not exceed the row before ({}): rows must be sorted by s, without repeats",
                        r[0],
                        rows[i - 1][0]
                    ),
                });
            }
        }
        let s: Vec<f64> = rows.iter().map(|r| r[0]).collect();
        let mx = not_a_knot(&s, &rows.iter().map(|r| r[1]).collect::<Vec<_>>());
        let my = not_a_knot(&s, &rows.iter().map(|r| r[2]).collect::<Vec<_>>());
        let second = mx.into_iter().zip(my).map(|(a, b)| [a, b]).collect();
        Ok(Self { rows, second })
    }

    /// The table on a tendon ending at `end_s_m` of a rod of length `length_m`: its rows cover
    /// [0, `end_s_m`] and lie within L/5 of the centreline (as a helix's offset must).
    pub fn check(&self, end_s_m: f64, length_m: f64) -> Result<(), RodError> {
        let (first, last) = (self.rows[0][0], self.rows[self.rows.len() - 1][0]);
        if first > 0.0 || last < end_s_m {
            return Err(RodError::RouteTable {
                row: if first > 0.0 { 0 } else { self.rows.len() - 1 },
                reason: format!("the rows span s = [{first}, {last}] m: they must cover the tendon, [0, {end_s_m}] m"),
            });
        }
        for (i, r) in self.rows.iter().enumerate() {
            if r[1].hypot(r[2]) > 0.2 * length_m {
                return Err(RodError::RouteTable {
                    row: i,
                    reason: format!(
                        "(x, y) = ({}, {}) m lies more than a fifth of the rod's length ({length_m} m) from the \
                         centreline: positions are in metres (8 mm is 0.008)",
                        r[1], r[2]
                    ),
                });
            }
        }
        Ok(())
    }

    /// The rows (s, x, y) as given.
    pub fn rows(&self) -> &[[f64; 3]] {
        &self.rows
    }

    /// The largest distance of a row from the centreline \[m\] (the load scale).
    pub fn largest_offset_m(&self) -> f64 {
        self.rows.iter().map(|r| r[1].hypot(r[2])).fold(0.0, f64::max)
    }

    /// r(s), r'(s), r''(s) from the spline (the end intervals' cubics beyond the rows).
    #[inline]
    pub fn route(&self, s: f64) -> Route {
        let n = self.rows.len();
        let k = self.rows.partition_point(|r| r[0] <= s).clamp(1, n - 1) - 1;
        let (a, b) = (&self.rows[k], &self.rows[k + 1]);
        let (ma, mb) = (&self.second[k], &self.second[k + 1]);
        let h = b[0] - a[0];
        let q = s - a[0];
        let mut out = [[0.0; 3]; 3];
        for c in 0..2 {
            // S = y_a + q (β + q (γ + q δ)): exact for a constant table.
            let (m0, m1) = (ma[c], mb[c]);
            let beta = (b[c + 1] - a[c + 1]) / h - h * (2.0 * m0 + m1) / 6.0;
            let (gamma, delta) = (0.5 * m0, (m1 - m0) / (6.0 * h));
            out[0][c] = a[c + 1] + q * (beta + q * (gamma + q * delta));
            out[1][c] = beta + q * (2.0 * gamma + 3.0 * delta * q);
            out[2][c] = m0 + (m1 - m0) * q / h;
        }
        Route { r: Vector3::from(out[0]), r_s: Vector3::from(out[1]), r_ss: Vector3::from(out[2]) }
    }
}

/// The second derivatives of the not-a-knot cubic spline through (s_k, y_k), n ≥ 4: the
/// interior equations with M_0 and M_n−1 eliminated by the not-a-knot conditions
/// M_0 = (1 + h_0/h_1) M_1 − (h_0/h_1) M_2 (and mirrored), a tridiagonal system solved by the
/// Thomas algorithm (diagonally dominant).
fn not_a_knot(s: &[f64], y: &[f64]) -> Vec<f64> {
    let n = s.len();
    let h: Vec<f64> = s.windows(2).map(|w| w[1] - w[0]).collect();
    let d: Vec<f64> = (0..n - 1).map(|k| (y[k + 1] - y[k]) / h[k]).collect();
    // Unknowns M_1 … M_n−2: rows i = 1 … n − 2 with sub-, main and super-diagonals.
    let m = n - 2;
    let (mut lo, mut di, mut up, mut rhs) = (vec![0.0; m], vec![0.0; m], vec![0.0; m], vec![0.0; m]);
    for i in 1..n - 1 {
        let j = i - 1;
        lo[j] = h[i - 1];
        di[j] = 2.0 * (h[i - 1] + h[i]);
        up[j] = h[i];
        rhs[j] = 6.0 * (d[i] - d[i - 1]);
    }
    let (h0, h1) = (h[0], h[1]);
    di[0] += h0 + h0 * h0 / h1;
    up[0] -= h0 * h0 / h1;
    let (ha, hb) = (h[n - 3], h[n - 2]);
    di[m - 1] += hb + hb * hb / ha;
    lo[m - 1] -= hb * hb / ha;
    // Thomas: forward elimination, back substitution.
    for j in 1..m {
        let w = lo[j] / di[j - 1];
        di[j] -= w * up[j - 1];
        rhs[j] -= w * rhs[j - 1];
    }
    let mut x = vec![0.0; m];
    x[m - 1] = rhs[m - 1] / di[m - 1];
    for j in (0..m - 1).rev() {
        x[j] = (rhs[j] - up[j] * x[j + 1]) / di[j];
    }
    let mut out = Vec::with_capacity(n);
    out.push((1.0 + h0 / h1) * x[0] - (h0 / h1) * x[1]);
    out.extend_from_slice(&x);
    out.push((1.0 + hb / ha) * x[m - 1] - (hb / ha) * x[m - 2]);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cubic is reproduced exactly (the not-a-knot spline's defining property), on uneven rows,
    /// with its derivatives; and r, r', r'' are continuous across a row.
    #[test]
    fn a_cubic_is_reproduced_and_the_spline_is_c2() {
        let f = |s: f64| [0.002 + 0.01 * s - 0.03 * s * s + 0.5 * s * s * s, -0.004 + 0.2 * s * s * s];
        let df = |s: f64| [0.01 - 0.06 * s + 1.5 * s * s, 0.6 * s * s];
        let ddf = |s: f64| [-0.06 + 3.0 * s, 1.2 * s];
        let s = [0.0, 0.03, 0.05, 0.11, 0.2, 0.23, 0.3];
        let rows: Vec<[f64; 3]> = s.iter().map(|&s| [s, f(s)[0], f(s)[1]]).collect();
        let t = RouteTable::new(rows).expect("table");
        for k in 0..=60 {
            let x = 0.3 * k as f64 / 60.0;
            let r = t.route(x);
            for c in 0..2 {
                assert!((r.r[c] - f(x)[c]).abs() < 1e-15, "r at {x}");
                assert!((r.r_s[c] - df(x)[c]).abs() < 1e-13, "r' at {x}");
                assert!((r.r_ss[c] - ddf(x)[c]).abs() < 1e-11, "r'' at {x}");
            }
            assert!(r.r.z.to_bits() == 0, "z = {}", r.r.z);
        }
        // A non-polynomial table: continuity of r, r', r'' at an interior row.
        let rows: Vec<[f64; 3]> =
            (0..9).map(|i| i as f64 * 0.03).map(|s| [s, (9.0 * s).sin(), (s * s).exp()]).collect();
        let t = RouteTable::new(rows).expect("table");
        let (a, b) = (t.route(0.09 - 1e-12), t.route(0.09 + 1e-12));
        assert!((a.r - b.r).norm() < 1e-10 && (a.r_s - b.r_s).norm() < 1e-9 && (a.r_ss - b.r_ss).norm() < 1e-8);
    }

    /// The errors against a smooth routing fall as h⁴, h³, h² (r, r', r'').
    #[test]
    fn spline_errors_fall_with_the_expected_orders() {
        let err = |n: usize| {
            let rows: Vec<[f64; 3]> =
                (0..n).map(|i| 0.3 * i as f64 / (n - 1) as f64).map(|s| [s, (10.0 * s).cos(), 0.0]).collect();
            let t = RouteTable::new(rows).expect("table");
            let mut e = [0.0f64; 3];
            for k in 0..=997 {
                let s = 0.3 * k as f64 / 997.0;
                let r = t.route(s);
                e[0] = e[0].max((r.r.x - (10.0 * s).cos()).abs());
                e[1] = e[1].max((r.r_s.x + 10.0 * (10.0 * s).sin()).abs());
                e[2] = e[2].max((r.r_ss.x + 100.0 * (10.0 * s).cos()).abs());
            }
            e
        };
        let (a, b) = (err(41), err(81));
        for (c, order) in [(0, 4.0), (1, 3.0), (2, 2.0)] {
            let observed = (a[c] / b[c]).log2();
            assert!((observed - order).abs() < 0.3, "derivative {c}: order {observed}");
        }
    }

    #[test]
    fn bad_tables_are_refused_with_the_row() {
        let ok = |n: usize| (0..n).map(|i| [0.1 * i as f64, 0.008, 0.0]).collect::<Vec<_>>();
        assert!(RouteTable::new(ok(3)).is_err());
        let mut r = ok(5);
        r[3][0] = r[2][0];
        assert!(RouteTable::new(r).unwrap_err().to_string().contains("row 3"));
        let mut r = ok(5);
        r[1][2] = f64::NAN;
        assert!(RouteTable::new(r).unwrap_err().to_string().contains("row 1"));
        let t = RouteTable::new(ok(5)).expect("table");
        assert!(t.check(0.4, 1.0).is_ok());
        assert!(t.check(0.41, 1.0).unwrap_err().to_string().contains("cover"));
        assert!(t.check(0.4, 0.03).unwrap_err().to_string().contains("fifth"));
    }
}
