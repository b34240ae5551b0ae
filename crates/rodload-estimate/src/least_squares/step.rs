//! One damped step of the fit: the data rows (offsets eliminated), the penalty rows and the
//! damping stacked into one QR, with the offsets' bounds as an active set.

use nalgebra::{DMatrix, DVector, Vector3};

use super::linalg::StackedQr;

/// Penalty rows at the current parameters, if the problem has them.
pub(super) type PenaltyRows = Option<(DVector<f64>, DMatrix<f64>)>;

/// The linearisation a step is computed from: ∂r/∂g and the tangents p'(s_i) of the last
/// evaluation with the Jacobian (an earlier iterate's when [`Acceleration::HoldJacobian`](super::Acceleration::HoldJacobian) holds
/// it), numbered so that [`DataFactor`] knows when it is stale.
pub(super) struct Linearisation<'a> {
    pub(super) jac: &'a DMatrix<f64>,
    pub(super) rates: &'a [Vector3<f64>],
    pub(super) generation: usize,
}

/// The damped linear model a step is taken in: the offsets' box, the linearisation, the
/// residuals r_i at the current iterate, and the damping μ.
#[derive(Clone, Copy)]
pub(super) struct DampedModel<'a> {
    pub(super) bx: &'a OffsetBox,
    pub(super) lin: &'a Linearisation<'a>,
    pub(super) res: &'a [Vector3<f64>],
    pub(super) mu: f64,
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
/// Jacobian ([`Acceleration::HoldJacobian`](super::Acceleration::HoldJacobian)). Its offsets are undamped (μ_α = 0), so that their
/// exact elimination projects point i's rows normal to t_i: each free point gives the two rows
/// n_kᵀ J_i (n_1, n_2 ⊥ t̂_i), a held point its three. The factor then depends on neither the
/// residuals nor μ, and a step reuses it while the linearisation and the free points stay the
/// same, at the cost of the small QR of R, the penalty rows and the damping.
#[derive(Debug, Clone)]
pub(crate) struct DataFactor {
    pub(super) generation: usize,
    free: Vec<bool>,
    /// The direction each row measures, with its point.
    pub(super) rows: Vec<(usize, Vector3<f64>)>,
    pub(super) qr: StackedQr,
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
    pub(super) fn find<'f>(factors: &'f mut Vec<Self>, lin: &Linearisation, free: &[bool]) -> &'f Self {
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
pub(super) fn step(
    lin: &Linearisation,
    res: &[Vector3<f64>],
    penalty: &PenaltyRows,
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
pub(super) fn offsets_step(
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
pub(super) struct Step {
    pub(super) dg: DVector<f64>,
    pub(super) ds: DVector<f64>,
    pub(super) alpha: DVector<f64>,
    /// The points whose offsets moved (off their bounds or stepping inwards).
    pub(super) free: Vec<bool>,
    /// The factorised least squares system of the step (R of its Gauss–Newton metric).
    pub(super) factor: StackedQr,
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
pub(super) fn bounded_step(
    model: &DampedModel,
    mut free: Vec<bool>,
    penalty: &PenaltyRows,
    mut factors: Option<&mut Vec<DataFactor>>,
) -> Option<Step> {
    let DampedModel { bx, lin, res, mu } = *model;
    let np = free.len();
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
        let alpha = bx.clamp_all(&free, &mut ds);
        return Some(Step { dg, ds, alpha, free, factor });
    }
}

/// The offsets' box: offset i places its residual block at s_i = s_i* + (h/2) sin α_i, kept in
/// [max(lo, s_i* − h/2), min(hi, s_i* + h/2)] for the problem's range [lo, hi] (the fit's
/// points stay on the rod, [0, L]). [`OffsetBox::none`] for a problem without offsets.
#[derive(Debug, Clone)]
pub struct OffsetBox {
    nominal: Vec<f64>,
    h: f64,
    alpha: DVector<f64>,
    s_now: Vec<f64>,
    bounds: Vec<(f64, f64)>,
}

impl OffsetBox {
    /// The box of offsets α about the centres s_i* (`nominal`, spacing `h`) within `range`.
    pub fn new(nominal: Vec<f64>, h: f64, range: (f64, f64), alpha: &DVector<f64>) -> Self {
        let (lo, hi) = range;
        let s_now = nominal.iter().zip(alpha.iter()).map(|(&s, &a)| offset_s(s, a, h, range).0).collect();
        let bounds = nominal.iter().map(|&s| ((s - 0.5 * h).max(lo), (s + 0.5 * h).min(hi))).collect();
        Self { nominal, h, alpha: alpha.clone(), s_now, bounds }
    }

    /// No offsets (every block's offset held; [`LeastSquares::free_offsets`](super::LeastSquares::free_offsets) empty).
    pub fn none() -> Self {
        Self { nominal: Vec::new(), h: 1.0, alpha: DVector::zeros(0), s_now: Vec::new(), bounds: Vec::new() }
    }

    /// Whether point i sits on a bound and `ds` points outwards.
    fn pushes_out(&self, i: usize, ds: f64) -> bool {
        let eps = 1e-12 * self.h;
        let (lo, hi) = self.bounds[i];
        (ds > 0.0 && self.s_now[i] >= hi - eps) || (ds < 0.0 && self.s_now[i] <= lo + eps)
    }

    /// Stop the free points' steps `ds` on their bounds (zero the others') and return the new
    /// offsets α_i = asin((s_i − s_i*)/(h/2)).
    pub(super) fn clamp_all(&self, free: &[bool], ds: &mut DVector<f64>) -> DVector<f64> {
        let mut alpha = self.alpha.clone();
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

/// The place of an offset: s = s* + (h/2) sin α clamped to `range` = [lo, hi], and ds/dα (zero
/// only strictly outside, so a point sitting exactly on an end, like the fit's last one at
/// α = 0, can still move inwards).
#[inline]
pub fn offset_s(nominal: f64, alpha: f64, h: f64, range: (f64, f64)) -> (f64, f64) {
    let s = nominal + 0.5 * h * alpha.sin();
    if s < range.0 {
        (range.0, 0.0)
    } else if s > range.1 {
        (range.1, 0.0)
    } else {
        (s, 0.5 * h * alpha.cos())
    }
}
