//! The linearised candidate scan: where one more force (or a pair) lowers the residual most, to
//! first order, from the Jacobian of the current fit with zero-magnitude candidate forces.

use nalgebra::{DMatrix, DVector, Matrix2};

use super::{DiracFit, ForceGuess, STARTS, guess_of, start_params};
use crate::error::EstimateError;
use crate::layout::ModelKind;
use crate::problem::FitProblem;

/// Candidate locations scanned for a new force.
const CANDIDATES: usize = 60;

/// Starts for one more force: the forces of `previous` (none for the first) plus each of the
/// best new locations of a linearised scan. The scan evaluates the exact Jacobian of the
/// current model with `CANDIDATES` extra zero-magnitude forces spread over [s_lo, L]; for each
/// candidate it solves the Gauss–Newton problem in the base pose, the existing forces and that
/// candidate's two components (residuals projected normal to the rod, since the arc-length
/// offsets absorb the tangential part), and ranks candidates by the cost that remains.
pub(super) fn starts_after(
    problem: &FitProblem,
    previous: Option<&DiracFit>,
) -> Result<Vec<Vec<ForceGuess>>, EstimateError> {
    Ok(linear_scan(problem, previous)?.single_starts(problem.rod.length_m, previous.is_some(), STARTS))
}

/// The linearised candidate scan: candidate locations, each candidate's two force columns
/// and the residual, all projected normal to the rod and orthogonal to the base pose and the
/// existing forces.
pub(super) struct Scan {
    cand: Vec<f64>,
    cols: Vec<DMatrix<f64>>,
    r_perp: DVector<f64>,
    pub(super) kept: Vec<ForceGuess>,
}

impl Scan {
    /// Columns per candidate: 2 (c_x, c_y), or 1 (a) along a known direction.
    fn width(&self) -> usize {
        self.cols.first().map_or(2, |c| c.ncols())
    }

    /// Least-squares fit of the residual with the given candidates' columns: (cost, magnitudes;
    /// (a, 0) for a directed candidate).
    fn fit(&self, which: &[usize]) -> Option<(f64, Vec<(f64, f64)>)> {
        let w = self.width();
        let c = DMatrix::from_fn(self.r_perp.len(), w * which.len(), |i, j| self.cols[which[j / w]][(i, j % w)]);
        let qr = c.clone().qr();
        let mut rhs = -self.r_perp.clone();
        qr.q_tr_mul(&mut rhs);
        let coef = qr.r().solve_upper_triangular(&rhs.rows(0, w * which.len()).into_owned())?;
        let cost = (&c * &coef + &self.r_perp).norm_squared();
        let second = |k: usize| if w == 2 { coef[2 * k + 1] } else { 0.0 };
        Some((cost, (0..which.len()).map(|k| (coef[w * k], second(k))).collect()))
    }

    /// The largest decrease of the residual's squared norm one candidate achieves (linearised).
    pub(super) fn best_single_gain_m2(&self) -> f64 {
        let r2 = self.r_perp.norm_squared();
        (0..self.cand.len()).filter_map(|j| self.fit(&[j])).map(|(c, _)| r2 - c).fold(0.0, f64::max)
    }

    /// The largest decrease a pair of candidates at least 5% of L apart achieves (linearised).
    pub(super) fn best_pair_gain_m2(&self, l: f64) -> f64 {
        let r2 = self.r_perp.norm_squared();
        self.pair_costs(0.05 * l).iter().map(|(c, _, _)| r2 - c).fold(0.0, f64::max)
    }

    /// The kept forces plus each of the best `count` candidates (at least 8% of L apart and 2%
    /// from a kept force) with its linearised magnitude; with `zero_start`, the best one also
    /// at zero magnitude (that start is exactly the previous optimum, so the fit can only
    /// improve on it).
    pub(super) fn single_starts(&self, l: f64, zero_start: bool, count: usize) -> Vec<Vec<ForceGuess>> {
        let mut scored: Vec<(f64, f64, f64, f64)> = Vec::with_capacity(self.cand.len());
        for (j, &a) in self.cand.iter().enumerate() {
            if let Some((cost, m)) = self.fit(&[j]) {
                scored.push((cost, a, m[0].0, m[0].1));
            }
        }
        scored.sort_by(|x, y| x.0.total_cmp(&y.0));
        let mut picks: Vec<ForceGuess> = Vec::new();
        for &(_, a, px, py) in &scored {
            if picks.iter().all(|p| (p.0 - a).abs() > 0.08 * l) && self.kept.iter().all(|p| (p.0 - a).abs() > 0.02 * l)
            {
                picks.push((a, px, py));
            }
            if picks.len() == count {
                break;
            }
        }
        let with = |new: ForceGuess| {
            let mut f = self.kept.clone();
            f.push(new);
            f
        };
        let mut starts: Vec<Vec<ForceGuess>> = picks.iter().map(|&new| with(new)).collect();
        if zero_start && let Some(&(a, _, _)) = picks.first() {
            starts.push(with((a, 0.0, 0.0)));
        }
        starts
    }

    /// Starts from the best `count` pairs of candidate locations (of the unloaded-model scan),
    /// fitted jointly: what a double bend needs, where neither load alone explains the shape.
    /// Pairs are at least 5% of L apart, and each differs from the earlier picks by as much in
    /// one of its locations.
    pub(super) fn pair_starts(&self, l: f64, count: usize) -> Vec<Vec<ForceGuess>> {
        let mut scored = self.pair_costs(0.05 * l);
        scored.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut picks: Vec<Vec<ForceGuess>> = Vec::new();
        for &(_, j, k) in &scored {
            let (a, b) = (self.cand[j], self.cand[k]);
            if picks.iter().all(|p| (p[0].0 - a).abs() > 0.05 * l || (p[1].0 - b).abs() > 0.05 * l)
                && let Some((_, m)) = self.fit(&[j, k])
            {
                picks.push(vec![(a, m[0].0, m[0].1), (b, m[1].0, m[1].1)]);
            }
            if picks.len() == count {
                break;
            }
        }
        picks
    }

    /// The cost [`Scan::fit`] leaves for every pair j < k of candidates at least `min_gap_m`
    /// apart, in that order, without a QR per pair: with an orthonormal basis Q_j of each
    /// candidate's two columns, a_j = Q_jᵀ r and M = Q_jᵀ Q_k, the residual's projection on
    /// span[Q_j Q_k] has squared norm |a_j|² + wᵀ (I − MᵀM)⁻¹ w with w = a_k − Mᵀ a_j. Pairs whose
    /// planes nearly share a direction (smallest eigenvalue of I − MᵀM, sin² of the smallest
    /// principal angle, below 1e-4, where this loses digits) take [`Scan::fit`] itself.
    fn pair_costs(&self, min_gap_m: f64) -> Vec<(f64, usize, usize)> {
        if self.width() != 2 {
            return self.pair_costs_by_fit(min_gap_m);
        }
        let n = self.cand.len();
        let mut q = DMatrix::zeros(self.r_perp.len(), 2 * n);
        let mut full_rank = vec![true; n];
        for (j, c) in self.cols.iter().enumerate() {
            let qr = c.clone().qr();
            let r = qr.r();
            full_rank[j] = r[(0, 0)] != 0.0 && r[(1, 1)] != 0.0;
            q.columns_mut(2 * j, 2).copy_from(&qr.q());
        }
        // Qᵀ Q by a matrix product (`tr_mul` takes a dot product per entry).
        let gram = q.transpose() * &q;
        let a = q.tr_mul(&self.r_perp);
        let r2 = self.r_perp.norm_squared();
        let mut out = Vec::with_capacity(n * (n - 1) / 2);
        for j in 0..n {
            let aj = a.fixed_rows::<2>(2 * j);
            for k in j + 1..n {
                if self.cand[k] - self.cand[j] < min_gap_m {
                    continue;
                }
                let m: Matrix2<f64> = gram.fixed_view::<2, 2>(2 * j, 2 * k).into_owned();
                let s = Matrix2::identity() - m.transpose() * m;
                let half_trace = 0.5 * s.trace();
                let smallest = half_trace - (half_trace * half_trace - s.determinant()).max(0.0).sqrt();
                let cost = match s.try_inverse() {
                    Some(inv) if full_rank[j] && full_rank[k] && smallest >= 1e-4 => {
                        let w = a.fixed_rows::<2>(2 * k) - m.transpose() * aj;
                        r2 - aj.norm_squared() - w.dot(&(inv * w))
                    }
                    _ => match self.fit(&[j, k]) {
                        Some((cost, _)) => cost,
                        None => continue,
                    },
                };
                out.push((cost, j, k));
            }
        }
        out
    }

    /// [`Scan::pair_costs`] by a small QR per pair (directed candidates: one column each).
    fn pair_costs_by_fit(&self, min_gap_m: f64) -> Vec<(f64, usize, usize)> {
        let n = self.cand.len();
        let mut out = Vec::with_capacity(n * n.saturating_sub(1) / 2);
        for j in 0..n {
            for k in j + 1..n {
                if self.cand[k] - self.cand[j] >= min_gap_m
                    && let Some((cost, _)) = self.fit(&[j, k])
                {
                    out.push((cost, j, k));
                }
            }
        }
        out
    }
}

/// A fit's linearised scan ([`linear_scan`]), computed when first needed: a count whose
/// joint pairs already reach the noise level never uses its predecessor's scan, and the two
/// counts tried from one fit ([`sequential_test`]'s one and two more forces) share it.
pub(super) struct LazyScan<'a> {
    problem: &'a FitProblem,
    from: Option<DiracFit>,
    scan: std::sync::OnceLock<Scan>,
}

impl<'a> LazyScan<'a> {
    pub(super) fn new(problem: &'a FitProblem, from: Option<DiracFit>) -> Self {
        Self { problem, from, scan: std::sync::OnceLock::new() }
    }

    /// The scan of `from` already computed ([`linear_scan`]).
    pub(super) fn computed(problem: &'a FitProblem, from: Option<DiracFit>, scan: Scan) -> Self {
        Self { problem, from, scan: std::sync::OnceLock::from(scan) }
    }

    pub(super) fn get(&self) -> Result<&Scan, EstimateError> {
        if let Some(scan) = self.scan.get() {
            return Ok(scan);
        }
        let scan = linear_scan(self.problem, self.from.as_ref())?;
        Ok(self.scan.get_or_init(|| scan))
    }
}

pub(super) fn linear_scan(problem: &FitProblem, previous: Option<&DiracFit>) -> Result<Scan, EstimateError> {
    Ok(linear_scan_with_basis(problem, previous)?.0)
}

/// [`linear_scan`], and the orthonormal basis of the columns its candidates are orthogonal to.
fn linear_scan_with_basis(
    problem: &FitProblem,
    previous: Option<&DiracFit>,
) -> Result<(Scan, DMatrix<f64>), EstimateError> {
    let l = problem.rod.length_m;
    let lo = problem.keep_out_m;
    let kept: Vec<(f64, f64, f64)> =
        previous.map(|fit| fit.forces.iter().map(|f| guess_of(problem, f)).collect()).unwrap_or_default();
    let n_prev = kept.len();
    let mut all = kept.clone();
    let cand: Vec<f64> = (0..CANDIDATES).map(|j| lo + (l - lo) * (j as f64 + 0.5) / CANDIDATES as f64).collect();
    all.extend(cand.iter().map(|&a| (a, 0.0, 0.0)));
    let layout = problem.layout(ModelKind::Dirac { forces: all.len() });
    let mut params = start_params(problem, &layout, &all);
    if let Some(fit) = previous {
        let nb = layout.base_len();
        params.globals.rows_mut(0, nb).copy_from(&fit.params.globals.rows(0, nb));
        layout.carry_tension(&fit.layout, &fit.params.globals, &mut params.globals);
        params.alpha.copy_from(&fit.params.alpha);
    }
    let ev = problem.evaluate(&layout, &params, previous.map(|f| f.report.evaluation.z), true)?;
    let jac = ev.jacobian.as_ref().expect("requested");
    let np = ev.residuals.len();
    // Normal projection per point.
    let mut r = DVector::zeros(3 * np);
    let mut jp = jac.clone();
    for i in 0..np {
        let a = ev.d_alpha[i];
        let ahat = if layout.free_alpha().contains(&i) && a.norm_squared() > 0.0 { a.normalize() } else { a * 0.0 };
        let ri = ev.residuals[i] - ahat * ahat.dot(&ev.residuals[i]);
        r.fixed_rows_mut::<3>(3 * i).copy_from(&ri);
        for j in 0..jp.ncols() {
            let col = jac.fixed_view::<3, 1>(3 * i, j).into_owned();
            let pc = col - ahat * ahat.dot(&col);
            jp.fixed_view_mut::<3, 1>(3 * i, j).copy_from(&pc);
        }
    }
    // Columns always in the model: p0, θ and every component of the existing forces.
    let mut base_cols: Vec<usize> = (0..layout.base_len()).collect();
    base_cols.extend(layout.tension_scale());
    for k in 0..n_prev {
        // (c_x, c_y, β), or (a, β): the order of the basis's QR.
        let (first, second) = layout.component_columns(k);
        base_cols.push(first);
        base_cols.extend(second);
        base_cols.push(layout.beta().start + k);
    }
    let b = DMatrix::from_fn(3 * np, base_cols.len(), |i, j| jp[(i, base_cols[j])]);
    let qb = b.qr().q();
    let qbt = qb.transpose();
    let r_perp = &r - &qb * (&qbt * &r);
    // Two columns (c_x, c_y) per candidate; one (a) along a known direction. All at once:
    // C − Q_b (Q_bᵀ C) by two matrix products.
    let candidate_cols: Vec<usize> = (0..cand.len())
        .flat_map(|j| {
            let (first, second) = layout.component_columns(n_prev + j);
            std::iter::once(first).chain(second)
        })
        .collect();
    let w = candidate_cols.len() / cand.len().max(1);
    let c = DMatrix::from_fn(3 * np, candidate_cols.len(), |i, j| jp[(i, candidate_cols[j])]);
    let c_perp = &c - &qb * (&qbt * &c);
    let cols = (0..cand.len()).map(|j| c_perp.columns(w * j, w).into_owned()).collect();
    Ok((Scan { cand, cols, r_perp, kept }, qb))
}

/// The linearised scan for one more force of a fit, kept to test the residuals of later fits
/// of nearby shapes without a new Jacobian: the scan's candidate planes (orthonormal bases)
/// and the basis of the fit's own columns they were made orthogonal to. For a fit to other
/// points of about the same shape (the next frames of a sequence), the planes and the basis
/// change to first order in the change of shape only.
#[derive(Debug, Clone)]
pub struct OneMoreForce {
    cand: Vec<f64>,
    planes: Vec<(DMatrix<f64>, Matrix2<f64>)>,
    fitted: DMatrix<f64>,
    gain_m2: f64,
}

impl OneMoreForce {
    /// The linearised scan of `fit` (60 candidate locations, the exact Jacobian).
    pub fn new(problem: &FitProblem, fit: &DiracFit) -> Result<Self, EstimateError> {
        let (scan, fitted) = linear_scan_with_basis(problem, Some(fit))?;
        let gain_m2 = scan.best_single_gain_m2();
        let planes = scan
            .cols
            .iter()
            .map(|c| {
                let qr = c.clone().qr();
                (qr.q(), qr.r().fixed_view::<2, 2>(0, 0).into_owned())
            })
            .collect();
        Ok(Self { cand: scan.cand, planes, fitted, gain_m2 })
    }

    /// The largest decrease of Σ|r_i|² one more force brings to the fit it was made from \[m²\].
    pub fn gain_m2(&self) -> f64 {
        self.gain_m2
    }

    /// The same for the residuals of `fit` (a fit to other points of about the same shape),
    /// through the kept planes, with the best candidate as a start (its location and its
    /// linearised components); None when `fit` has another number of points.
    pub fn gain_for_m2(&self, fit: &DiracFit) -> Option<(f64, ForceGuess)> {
        let ev = &fit.report.evaluation;
        let np = ev.residuals.len();
        if 3 * np != self.fitted.nrows() {
            return None;
        }
        let mut r = DVector::zeros(3 * np);
        for i in 0..np {
            let a = ev.d_alpha[i];
            let free = fit.layout.free_alpha().contains(&i) && a.norm_squared() > 0.0;
            let ahat = if free { a.normalize() } else { a * 0.0 };
            r.fixed_rows_mut::<3>(3 * i).copy_from(&(ev.residuals[i] - ahat * ahat.dot(&ev.residuals[i])));
        }
        let r = &r - &self.fitted * self.fitted.tr_mul(&r);
        let mut best = (0.0, (self.cand[0], 0.0, 0.0));
        for ((q, rr), &a) in self.planes.iter().zip(&self.cand) {
            let qtr = q.tr_mul(&r);
            let gain = qtr.norm_squared();
            if gain > best.0 {
                let c = rr.try_inverse().map_or(nalgebra::Vector2::zeros(), |inv| -(inv * qtr));
                best = (gain, (a, c.x, c.y));
            }
        }
        Some(best)
    }
}
