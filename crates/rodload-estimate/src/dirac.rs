//! The sliding-Dirac estimator (paper eq. 8) and the sequential procedure of §II-D.
//!
//! Initial guesses come from the data: in the nominal base frame the deflection w(u) of a
//! cantilever under a point load P at a is, to first order (Euler–Bernoulli),
//!
//! ```text
//! g_a(u) = u² (3a − u) / (6 E I)   (u ≤ a),      a² (3u − a) / (6 E I)   (u > a)
//! w(u) ≈ w0 + θ u + P g_a(u)                      (w0, θ: rigid misregistration)
//! ```
//! which is linear in (w0, θ, P) for fixed a. Scanning a over the rod and solving the small
//! least-squares problem in closed form ranks the candidate load locations; the best few are
//! the starts of the nonlinear fit (a cheap multi-start). For the k-th force of the
//! sequential procedure the same scan runs on the residual deflection of the fit with k − 1
//! forces, and the earlier forces start where they were.

use nalgebra::{DMatrix, DVector, Matrix2, Vector3};

use super::layout::{self, ModelKind, ParamLayout};
use super::problem::{FitParams, FitProblem};
use super::selection::{self, NoiseEstimate};
use super::solver::{self, FitReport, LmOptions, Termination};
use crate::error::{EstimateError, SolveError};

/// An estimated point force.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EstimatedForce {
    /// Arc length σ \[m\].
    pub s_m: f64,
    /// Force in the local frame R(σ): (c_x, c_y, 0) \[N\].
    pub local_n: Vector3<f64>,
    /// Force in the global frame R(σ) c \[N\].
    pub force_n: Vector3<f64>,
}

/// One fitted model.
#[derive(Debug, Clone)]
pub struct DiracFit {
    /// Layout of the parameters.
    pub layout: ParamLayout,
    /// The solution.
    pub params: FitParams,
    /// Solver report (with the final evaluation).
    pub report: FitReport,
    /// Forces ordered by arc length.
    pub forces: Vec<EstimatedForce>,
}

impl DiracFit {
    /// RMS shape error \[m\].
    pub fn rms_m(&self) -> f64 {
        self.report.evaluation.rms_m()
    }
}

/// Starts tried for each new force.
const STARTS: usize = 3;

/// Parameters of a start: nominal base pose, zero offsets, the given forces (σ, c_x, c_y).
fn start_params(problem: &FitProblem, layout: &ParamLayout, forces: &[(f64, f64, f64)]) -> FitParams {
    let l = problem.rod.length_m;
    let mut g = DVector::zeros(layout.globals_len());
    problem.set_base_start(layout, &mut g);
    for (k, &(s, cx, cy)) in forces.iter().enumerate() {
        g[layout.cx().start + k] = cx;
        g[layout.cy().start + k] = cy;
        g[layout.beta().start + k] = layout::beta_of_sigma(s, problem.keep_out_m, l);
    }
    FitParams { globals: g, alpha: DVector::zeros(problem.observed.len()) }
}

/// The forces of a solution, ordered by arc length, with their global vectors.
fn forces_of(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
    z: &crate::rod::shooting::Vec6,
) -> Result<Vec<EstimatedForce>, SolveError> {
    let l = problem.rod.length_m;
    let forces = layout.forces();
    let loads = problem.loads(layout, &params.globals)?;
    let mut out: Vec<EstimatedForce> = (0..forces)
        .map(|k| {
            let (s, _) = layout::sigma_of_beta(params.globals[layout.beta().start + k], problem.keep_out_m, l);
            let c = Vector3::new(params.globals[layout.cx().start + k], params.globals[layout.cy().start + k], 0.0);
            EstimatedForce { s_m: s, local_n: c, force_n: c }
        })
        .collect();
    out.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
    if !out.is_empty() {
        let y0 = problem.initial_state(layout, &params.globals, z);
        let s: Vec<f64> = out.iter().map(|f| f.s_m).collect();
        let states = crate::rod::shooting::sample(&problem.rod, &loads, problem.method, &y0, &s)?;
        for (f, st) in out.iter_mut().zip(&states) {
            f.force_n = st.r * f.local_n;
        }
    }
    Ok(out)
}

/// The best fit found so far over some start sets, and the last solver error.
#[derive(Default)]
struct Best {
    fit: Option<DiracFit>,
    err: Option<SolveError>,
}

impl Best {
    /// Fit `n`-force models from each start set in turn, keeping the lowest RMS; stops once the
    /// best reaches `good_enough_m` (a start at the noise level is as good as the global optimum).
    fn run(
        &mut self,
        problem: &FitProblem,
        n: usize,
        starts: &[Vec<ForceGuess>],
        previous: Option<&DiracFit>,
        good_enough_m: f64,
        opts: &LmOptions,
    ) -> Result<(), EstimateError> {
        let layout = problem.layout(ModelKind::Dirac { forces: n });
        for forces in starts {
            if self.reached(good_enough_m) {
                break;
            }
            let mut params = start_params(problem, &layout, forces);
            // Start from the previous fit's registration, offsets and base wrench (the first
            // shooting solve from it: the start only perturbs that fit's loads).
            if let Some(prev) = previous {
                let nb = layout.base_len();
                params.globals.rows_mut(0, nb).copy_from(&prev.params.globals.rows(0, nb));
                params.alpha.copy_from(&prev.params.alpha);
            }
            let z_guess = previous.map(|p| p.report.evaluation.z);
            match solver::solve_near(problem, &layout, &mut params, z_guess, opts) {
                Ok(report) => {
                    if self.fit.as_ref().is_none_or(|b| report.evaluation.rms_m() < b.rms_m()) {
                        let forces = forces_of(problem, &layout, &params, &report.evaluation.z)?;
                        self.fit = Some(DiracFit { layout, params, report, forces });
                    }
                }
                Err(e) => self.err = Some(e),
            }
        }
        Ok(())
    }

    /// Whether the best fit is at most `rms_m`.
    fn reached(&self, rms_m: f64) -> bool {
        self.fit.as_ref().is_some_and(|b| b.rms_m() <= rms_m)
    }

    /// The best fit, or the last error (`n`: forces, for the message when nothing was tried).
    fn result(&self, n: usize) -> Result<DiracFit, EstimateError> {
        match (&self.fit, &self.err) {
            (Some(b), _) => Ok(b.clone()),
            (None, Some(e)) => Err(e.clone().into()),
            (None, None) => Err(EstimateError::BadOption {
                name: "terms",
                value: n.to_string(),
                reason: "no start to fit from".into(),
            }),
        }
    }
}

/// Fit exactly `n`-force models from each start set; keep the best (see [`Best::run`]).
fn best_of(
    problem: &FitProblem,
    n: usize,
    starts: &[Vec<ForceGuess>],
    previous: Option<&DiracFit>,
    good_enough_m: f64,
    opts: &LmOptions,
) -> Result<DiracFit, EstimateError> {
    let mut best = Best::default();
    best.run(problem, n, starts, previous, good_enough_m, opts)?;
    best.result(n)
}

/// A force to start from: (σ \[m\], c_x \[N\], c_y \[N\]).
pub type ForceGuess = (f64, f64, f64);

/// Fit `n` forces from each of the given start sets (nominal registration) and keep the lowest
/// RMS: the plain multi-start, e.g. from random starts as a reference for the global optimum.
pub fn fit_from_starts(
    problem: &FitProblem,
    n: usize,
    starts: &[Vec<ForceGuess>],
    opts: &LmOptions,
) -> Result<DiracFit, EstimateError> {
    best_of(problem, n, starts, None, 0.0, opts)
}

/// Candidate locations scanned for a new force.
const CANDIDATES: usize = 60;

/// Starts for one more force: the forces of `previous` (none for the first) plus each of the
/// best new locations of a linearised scan. The scan evaluates the exact Jacobian of the
/// current model with `CANDIDATES` extra zero-magnitude forces spread over [s_lo, L]; for each
/// candidate it solves the Gauss–Newton problem in the base pose, the existing forces and that
/// candidate's two components (residuals projected normal to the rod, since the arc-length
/// offsets absorb the tangential part), and ranks candidates by the cost that remains.
fn starts_after(problem: &FitProblem, previous: Option<&DiracFit>) -> Result<Vec<Vec<ForceGuess>>, EstimateError> {
    Ok(linear_scan(problem, previous)?.single_starts(problem.rod.length_m, previous.is_some(), STARTS))
}

/// The linearised candidate scan: candidate locations, each candidate's two force columns
/// and the residual, all projected normal to the rod and orthogonal to the base pose and the
/// existing forces.
struct Scan {
    cand: Vec<f64>,
    cols: Vec<DMatrix<f64>>,
    r_perp: DVector<f64>,
    kept: Vec<ForceGuess>,
}

impl Scan {
    /// Least-squares fit of the residual with the given candidates' columns: (cost, magnitudes).
    fn fit(&self, which: &[usize]) -> Option<(f64, Vec<(f64, f64)>)> {
        let c = DMatrix::from_fn(self.r_perp.len(), 2 * which.len(), |i, j| self.cols[which[j / 2]][(i, j % 2)]);
        let qr = c.clone().qr();
        let mut rhs = -self.r_perp.clone();
        qr.q_tr_mul(&mut rhs);
        let coef = qr.r().solve_upper_triangular(&rhs.rows(0, 2 * which.len()).into_owned())?;
        let cost = (&c * &coef + &self.r_perp).norm_squared();
        Some((cost, (0..which.len()).map(|k| (coef[2 * k], coef[2 * k + 1])).collect()))
    }

    /// The largest decrease of the residual's squared norm one candidate achieves (linearised).
    fn best_single_gain_m2(&self) -> f64 {
        let r2 = self.r_perp.norm_squared();
        (0..self.cand.len()).filter_map(|j| self.fit(&[j])).map(|(c, _)| r2 - c).fold(0.0, f64::max)
    }

    /// The largest decrease a pair of candidates at least 5% of L apart achieves (linearised).
    fn best_pair_gain_m2(&self, l: f64) -> f64 {
        let r2 = self.r_perp.norm_squared();
        self.pair_costs(0.05 * l).iter().map(|(c, _, _)| r2 - c).fold(0.0, f64::max)
    }

    /// The kept forces plus each of the best `count` candidates (at least 8% of L apart and 2%
    /// from a kept force) with its linearised magnitude; with `zero_start`, the best one also
    /// at zero magnitude (that start is exactly the previous optimum, so the fit can only
    /// improve on it).
    fn single_starts(&self, l: f64, zero_start: bool, count: usize) -> Vec<Vec<ForceGuess>> {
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
    fn pair_starts(&self, l: f64, count: usize) -> Vec<Vec<ForceGuess>> {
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
        let n = self.cand.len();
        let mut q = DMatrix::zeros(self.r_perp.len(), 2 * n);
        let mut full_rank = vec![true; n];
        for (j, c) in self.cols.iter().enumerate() {
            let qr = c.clone().qr();
            let r = qr.r();
            full_rank[j] = r[(0, 0)] != 0.0 && r[(1, 1)] != 0.0;
            q.columns_mut(2 * j, 2).copy_from(&qr.q());
        }
        let gram = q.tr_mul(&q);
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
}

/// A fit's linearised scan ([`linear_scan`]), computed when first needed: a count whose
/// joint pairs already reach the noise level never uses its predecessor's scan, and the two
/// counts tried from one fit ([`sequential_test`]'s one and two more forces) share it.
struct LazyScan<'a> {
    problem: &'a FitProblem,
    from: Option<DiracFit>,
    scan: std::cell::OnceCell<Scan>,
}

impl<'a> LazyScan<'a> {
    fn new(problem: &'a FitProblem, from: Option<DiracFit>) -> Self {
        Self { problem, from, scan: std::cell::OnceCell::new() }
    }

    fn get(&self) -> Result<&Scan, EstimateError> {
        if let Some(scan) = self.scan.get() {
            return Ok(scan);
        }
        let scan = linear_scan(self.problem, self.from.as_ref())?;
        Ok(self.scan.get_or_init(|| scan))
    }
}

fn linear_scan(problem: &FitProblem, previous: Option<&DiracFit>) -> Result<Scan, EstimateError> {
    let l = problem.rod.length_m;
    let lo = problem.keep_out_m;
    let kept: Vec<(f64, f64, f64)> =
        previous.map(|fit| fit.forces.iter().map(|f| (f.s_m, f.local_n.x, f.local_n.y)).collect()).unwrap_or_default();
    let n_prev = kept.len();
    let mut all = kept.clone();
    let cand: Vec<f64> = (0..CANDIDATES).map(|j| lo + (l - lo) * (j as f64 + 0.5) / CANDIDATES as f64).collect();
    all.extend(cand.iter().map(|&a| (a, 0.0, 0.0)));
    let layout = problem.layout(ModelKind::Dirac { forces: all.len() });
    let mut params = start_params(problem, &layout, &all);
    if let Some(fit) = previous {
        let nb = layout.base_len();
        params.globals.rows_mut(0, nb).copy_from(&fit.params.globals.rows(0, nb));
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
    for k in 0..n_prev {
        base_cols.extend([layout.cx().start + k, layout.cy().start + k, layout.beta().start + k]);
    }
    let b = DMatrix::from_fn(3 * np, base_cols.len(), |i, j| jp[(i, base_cols[j])]);
    let qb = b.qr().q();
    let perp = |v: &DVector<f64>| v - &qb * (qb.transpose() * v);
    let r_perp = perp(&r);
    let cols = (0..cand.len())
        .map(|j| {
            let k = n_prev + j;
            let cx = perp(&jp.column(layout.cx().start + k).into_owned());
            let cy = perp(&jp.column(layout.cy().start + k).into_owned());
            DMatrix::from_columns(&[cx, cy])
        })
        .collect();
    Ok(Scan { cand, cols, r_perp, kept })
}

/// Fit exactly `n` point forces, built up one force at a time with the starts of
/// `fit_count` (the remaining starts of the last count are skipped once one reaches
/// `good_enough_m`, e.g. the noise level).
pub fn fit_n(problem: &FitProblem, n: usize, good_enough_m: f64, opts: &LmOptions) -> Result<DiracFit, EstimateError> {
    if n == 0 {
        return Err(EstimateError::BadOption {
            name: "terms",
            value: "0".into(),
            reason: "need at least one force".into(),
        });
    }
    let np = problem.observed.len();
    let wanted = problem.layout(ModelKind::Dirac { forces: n });
    let max = layout::max_forces(np, wanted.base_len());
    if n > max {
        return Err(EstimateError::BadOption {
            name: "terms",
            value: n.to_string(),
            reason: format!(
                "{n} point forces need {} unknowns but {np} observed points support at most {} ({max} forces): use --terms {max} or fewer, or more points",
                wanted.globals_len(),
                layout::max_globals(np)
            ),
        });
    }
    let stage = |k: usize| if k == n { good_enough_m } else { 0.0 };
    let scan0 = LazyScan::new(problem, None);
    let mut fit = fit_unloaded(problem, opts)?;
    for k in 1..=n {
        let scan = (k > 1).then(|| LazyScan::new(problem, Some(fit.clone())));
        let origin = Origin { from: &fit, scan: scan.as_ref().unwrap_or(&scan0), scan0: &scan0, extra: None };
        fit = fit_count(problem, k, origin, stage(k), opts, STARTS)?;
    }
    Ok(fit)
}

/// How the sequential procedure decides the number of point forces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CountRule {
    /// Add forces while each added one lowers the RSS by more than noise explains: the F-test
    /// of [`selection::added_force_test`] at false-alarm rate `alpha` (default
    /// [`selection::DEFAULT_ALPHA`]).
    FTest {
        /// False-alarm rate of each test.
        alpha: f64,
    },
    /// The paper's rule (§II-D): the first count whose RMS is at most `rms_m` \[m\].
    Tolerance {
        /// RMS tolerance \[m\].
        rms_m: f64,
    },
}

/// One tried count of the sequential procedure.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stage {
    /// Number of point forces.
    pub terms: usize,
    /// RMS shape error \[m\].
    pub rms_m: f64,
    /// Residual sum of squares Σ|r_i|² \[m²\].
    pub rss_m2: f64,
    /// F statistic of this count against the one before (None for the first tried). Under the
    /// F-test rule a count is selected only if, besides, each of its forces is distinguishable
    /// from zero (see [`sequential_test`]).
    pub statistic: Option<f64>,
    /// Its p-value: the chance that noise alone lowers the RSS this much.
    pub p_value: Option<f64>,
    /// Whether this count was chosen.
    pub selected: bool,
    /// Not fitted: the RSS is the linearised scan's (the score test showed the count cannot be
    /// significant; [`sequential_test`]).
    pub screened: bool,
    /// Wall time spent on this count (its fits and scans) \[s\].
    pub elapsed_s: f64,
}

/// Result of the sequential procedure.
#[derive(Debug, Clone)]
pub struct Sequential {
    /// The accepted fit.
    pub fit: DiracFit,
    /// RMS of each N ≥ 1 tried \[m\].
    pub rms_by_terms_m: Vec<f64>,
    /// Every tried count (0 forces included under the F-test rule).
    pub stages: Vec<Stage>,
    /// The rule that chose the count.
    pub rule: CountRule,
    /// The tolerance used (the paper's rule only) \[m\].
    pub tolerance_m: Option<f64>,
    /// Whether the rule finished: the tolerance was reached, or (F-test) a further force was
    /// not significant before `max_forces`.
    pub reached: bool,
}

/// The stages of a list of fits (counts in order), each tested against the one before with the
/// floored noise estimate ([`NoiseEstimate::floored`]), with `selected` the chosen count.
fn stages_of(noise: &NoiseEstimate, fits: &[(usize, f64)], np: usize, selected: usize) -> Vec<Stage> {
    let mut out: Vec<Stage> = Vec::with_capacity(fits.len());
    for (j, &(terms, rms_m)) in fits.iter().enumerate() {
        let rss_m2 = rms_m * rms_m * np as f64;
        let (statistic, p_value) = match j.checked_sub(1).map(|i| fits[i]) {
            Some((before, rms_b)) => {
                let (f, p) = added_force_test(noise, rms_b * rms_b * np as f64, rss_m2, terms - before);
                (Some(f), Some(p))
            }
            None => (None, None),
        };
        out.push(Stage {
            terms,
            rms_m,
            rss_m2,
            statistic,
            p_value,
            selected: terms == selected,
            screened: false,
            elapsed_s: 0.0,
        });
    }
    out
}

/// [`selection::added_force_test`] for `added_forces` more forces.
fn added_force_test(noise: &NoiseEstimate, rss_before_m2: f64, rss_after_m2: f64, added_forces: usize) -> (f64, f64) {
    selection::added_force_test(noise, rss_before_m2, rss_after_m2, selection::PARAMS_PER_FORCE * added_forces)
}

/// Iterations after which an exploratory stage still above [`ABANDON_FACTOR`] × the tolerance
/// is given up.
const ABANDON_AFTER: usize = 15;
/// See [`ABANDON_AFTER`].
const ABANDON_FACTOR: f64 = 4.0;

/// §II-D: N = 1, 2, … point forces until the RMS shape error is at most `tolerance_m`.
///
/// When the best-ranked one-force start is abandoned (still above `ABANDON_FACTOR` × the
/// tolerance after `ABANDON_AFTER` iterations), the other one-force starts are deferred: the
/// joint pairs go first, and the remaining one-force starts run (and may still accept N = 1,
/// or seed greedy growth exactly as before) only if no pair reaches the tolerance. If a pair
/// does, `rms_by_terms_m[0]` is the abandoned first start's RMS.
pub fn sequential(
    problem: &FitProblem,
    tolerance_m: f64,
    max_forces: usize,
    opts: &LmOptions,
) -> Result<Sequential, EstimateError> {
    let l = problem.rod.length_m;
    let mut rms_by_terms_m = Vec::new();
    // A stage with fewer than `max_forces` forces whose fit is still far above the tolerance
    // after a few iterations is abandoned: it cannot be accepted, and it only seeds the next
    // stage (converging such a mis-specified fit fully takes up to 100 iterations).
    let stage = |n: usize| {
        if n < max_forces {
            LmOptions { abandon: Some((ABANDON_AFTER, ABANDON_FACTOR * tolerance_m)), ..*opts }
        } else {
            *opts
        }
    };
    // One scan of the unloaded model ranks both the one-force starts and the pairs.
    let scan = linear_scan(problem, None)?;
    let singles = scan.single_starts(l, false, STARTS);
    let (first, mut deferred) = singles.split_at(singles.len().min(1));
    let mut one = Best::default();
    one.run(problem, 1, first, None, tolerance_m, &stage(1))?;
    let abandoned = one.fit.as_ref().is_some_and(|f| f.report.termination == Termination::Abandoned);
    if !abandoned {
        one.run(problem, 1, deferred, None, tolerance_m, &stage(1))?;
        deferred = &[];
    }
    let mut fit = one.result(1)?;
    rms_by_terms_m.push(fit.rms_m());
    while fit.rms_m() > tolerance_m && fit.forces.len() < max_forces {
        let n = fit.forces.len() + 1;
        // Two forces: the best jointly fitted pairs of locations first (greedy growth misses
        // loads that only explain the shape together, a double bend), then greedy growth
        // from the one-force fit unless a pair already reached the tolerance.
        let pairs = if n == 2 {
            best_of(problem, 2, &scan.pair_starts(l, STARTS), None, tolerance_m, &stage(2)).ok()
        } else {
            None
        };
        let next = match pairs {
            Some(p) if p.rms_m() <= tolerance_m => p,
            pairs => {
                if !deferred.is_empty() {
                    // No pair reached the tolerance: finish the one-force stage first.
                    one.run(problem, 1, deferred, None, tolerance_m, &stage(1))?;
                    deferred = &[];
                    fit = one.result(1)?;
                    rms_by_terms_m[0] = fit.rms_m();
                    if fit.rms_m() <= tolerance_m {
                        break;
                    }
                }
                let greedy =
                    best_of(problem, n, &starts_after(problem, Some(&fit))?, Some(&fit), tolerance_m, &stage(n))?;
                match pairs {
                    Some(p) if p.rms_m() < greedy.rms_m() => p,
                    _ => greedy,
                }
            }
        };
        rms_by_terms_m.push(next.rms_m());
        fit = next;
    }
    let reached = fit.rms_m() <= tolerance_m;
    let noise = NoiseEstimate::from_points(&problem.observed.points_m).floored(l);
    let tried: Vec<(usize, f64)> = rms_by_terms_m.iter().enumerate().map(|(k, &r)| (k + 1, r)).collect();
    let stages = stages_of(&noise, &tried, problem.observed.len(), fit.forces.len());
    Ok(Sequential {
        fit,
        rms_by_terms_m,
        stages,
        rule: CountRule::Tolerance { rms_m: tolerance_m },
        tolerance_m: Some(tolerance_m),
        reached,
    })
}

/// The sequential procedure under `rule`: the paper's tolerance ([`sequential`]) or the
/// F-test ([`sequential_test`]).
pub fn select(
    problem: &FitProblem,
    rule: CountRule,
    max_forces: usize,
    opts: &LmOptions,
) -> Result<Sequential, EstimateError> {
    // No more forces than the points support (layout::max_forces).
    let base = layout::BaseParams::of(problem.base_known).len();
    let max_forces = max_forces.min(layout::max_forces(problem.observed.len(), base));
    if max_forces == 0 {
        return Err(EstimateError::BadOption {
            name: "points",
            value: problem.observed.len().to_string(),
            reason: format!("too few observed points for one point force ({} unknowns)", base + 3),
        });
    }
    match rule {
        CountRule::Tolerance { rms_m } => sequential(problem, rms_m, max_forces, opts),
        CountRule::FTest { alpha } => sequential_test(problem, alpha, max_forces, opts),
    }
}

/// The registration-only fit (no forces): the null model of the first test.
fn fit_unloaded(problem: &FitProblem, opts: &LmOptions) -> Result<DiracFit, EstimateError> {
    best_of(problem, 0, &[Vec::new()], None, 0.0, opts)
}

/// Starts that split each force of `fit` in two, ±3% of L about it with half its components
/// each: where one fitted force stands for two close loads.
fn split_starts(problem: &FitProblem, fit: &DiracFit) -> Vec<Vec<ForceGuess>> {
    let l = problem.rod.length_m;
    let (lo, d) = (problem.keep_out_m, 0.03 * l);
    let base: Vec<ForceGuess> = fit.forces.iter().map(|f| (f.s_m, f.local_n.x, f.local_n.y)).collect();
    (0..base.len())
        .map(|j| {
            let mut s = base.clone();
            let (a, cx, cy) = base[j];
            s[j] = ((a - d).clamp(lo, l), 0.5 * cx, 0.5 * cy);
            s.push(((a + d).clamp(lo, l), 0.5 * cx, 0.5 * cy));
            s
        })
        .collect()
}

/// Where [`fit_count`] starts from: the fit `from`, its linearised scan, the unloaded model's,
/// and a fit with k − 1 forces to grow greedily, if one exists.
#[derive(Clone, Copy)]
struct Origin<'a, 'p> {
    from: &'a DiracFit,
    scan: &'a LazyScan<'p>,
    scan0: &'a LazyScan<'p>,
    extra: Option<&'a DiracFit>,
}

/// The best fit with `k` forces found from the fit `from` (j < k forces, its linearised scan
/// `scan`; `scan0` is the unloaded model's): for two forces the jointly fitted pairs of the
/// unloaded scan (a double bend that neither load explains alone); for one more force the
/// previous optimum with a zero force, the scan's best new locations, and splits of each force;
/// for two more, the scan's best pairs added to `from`; greedy growth from `extra` (a fit with
/// k − 1 forces, if one exists) goes first. Remaining starts are skipped once one reaches
/// `good_enough_m`. With `count` below [`STARTS`], only `count` locations (or pairs) of the scan
/// and the previous optimum are tried (no splits, no unloaded pairs, no growth from `extra`):
/// the probe of whether an adequate fit's best extension can be significant at all.
fn fit_count(
    problem: &FitProblem,
    k: usize,
    origin: Origin<'_, '_>,
    good_enough_m: f64,
    opts: &LmOptions,
    count: usize,
) -> Result<DiracFit, EstimateError> {
    let Origin { from, scan, scan0, extra } = origin;
    let l = problem.rod.length_m;
    let j = from.forces.len();
    let thorough = count >= STARTS;
    // Linearised magnitudes far beyond the loads so far (nearly collinear candidate columns)
    // make shapes that the shooting solves slowly and the fit cannot use: each start force is
    // scaled down to at most 3 × (Σ|F| of `from` + E I/L²), its location kept. Starts from the
    // unloaded model's scan (j = 0) keep their magnitudes: there is nothing to be collinear with.
    let cap = if j == 0 {
        f64::INFINITY
    } else {
        3.0 * (from.forces.iter().map(|f| f.force_n.norm()).sum::<f64>() + problem.rod.force_scale_n())
    };
    let capped = |mut starts: Vec<Vec<ForceGuess>>| {
        for f in starts.iter_mut().flatten() {
            let m = f.1.hypot(f.2);
            if m > cap {
                f.1 *= cap / m;
                f.2 *= cap / m;
            }
        }
        starts
    };
    let mut best = Best::default();
    if thorough && let Some(p) = extra {
        best.run(problem, k, &capped(starts_after(problem, Some(p))?), Some(p), good_enough_m, opts)?;
    }
    if thorough && k == 2 {
        best.run(problem, 2, &scan0.get()?.pair_starts(l, STARTS), None, good_enough_m, opts)?;
    }
    if best.reached(good_enough_m) {
        return best.result(k);
    }
    let scan = scan.get()?;
    let mut starts: Vec<Vec<ForceGuess>> = Vec::new();
    if k == j + 2 && j > 0 {
        // Pairs clear of the kept forces (2% of L, as for single candidates): a candidate on a
        // kept force makes its columns nearly collinear and the linearised magnitudes huge.
        let clear =
            |pair: &Vec<ForceGuess>| pair.iter().all(|p| scan.kept.iter().all(|q| (p.0 - q.0).abs() > 0.02 * l));
        starts.extend(scan.pair_starts(l, 4 * STARTS).into_iter().filter(clear).take(count).map(|pair| {
            let mut f = scan.kept.clone();
            f.extend(pair);
            f
        }));
    } else if k == j + 1 {
        let mut singles = scan.single_starts(l, j > 0, count);
        if j > 0 {
            // The previous optimum (with a zero force) first: it is often already the answer.
            singles.rotate_right(1);
        }
        starts.extend(singles);
        if thorough {
            starts.extend(split_starts(problem, from));
        }
    }
    let starts = capped(starts);
    if k == 1 && j == 0 && !starts.is_empty() {
        // The best-ranked single location first: if even it is given up (far above the noise,
        // as on a double bend), more single starts only cost time; the next count (pairs) and
        // the removal refit after it search the one-force fit again.
        best.run(problem, 1, &starts[..1], None, good_enough_m, opts)?;
        if best.fit.as_ref().is_some_and(|f| f.report.termination == Termination::Abandoned) {
            return best.result(1);
        }
        best.run(problem, 1, &starts[1..], None, good_enough_m, opts)?;
        return best.result(1);
    }
    best.run(problem, k, &starts, (j > 0).then_some(from), good_enough_m, opts)?;
    best.result(k)
}

/// The sequential procedure by statistics: fit 0, 1, 2, … forces, each from several starts
/// (`fit_count`), and keep adding while the F-test of the added force is significant at
/// `alpha` ([`selection::added_force_test`]) and every force of the larger fit is
/// distinguishable from zero at the same α (a Wald test on its magnitude, |F| ≥ z_{α/2} σ_F, from
/// the fit's covariance; required only of a marginal step, α/100 ≤ p < α, between two fits that
/// both pass the adequacy test: it keeps a fit that explains the data from gaining a
/// meaningless force). When one more force is not significant, two more
/// are tried against the same count (a look-ahead: two loads may only explain the shape
/// together); if neither is significant the procedure stops. The selected count is the last
/// significant one.
///
/// The global optimum at every count: after a significant step from j to k forces, the j-force
/// fit is refitted from the k-force fit with each choice of k − j forces removed; if that finds
/// a better j-force optimum the test is repeated against it (a local optimum at j makes any k
/// look significant).
///
/// Speed: before a count is fitted, the linearised scan of the fit it extends (if that fit
/// converged and passes the adequacy test) gives the decrease of the RSS that the best new
/// force (or pair) achieves to first order (a score test); below [`SCREEN_FRACTION`] of the
/// critical value the count cannot be significant and is not fitted (its stage is reported
/// from the scan); below the critical value itself only the scan's best location (or pair) and
/// the previous optimum are tried. Within a count, the remaining starts are skipped once one reaches the RSS
/// expected of a correct model (c ν, [`selection`]). Fits that extend an adequate fit stop
/// after [`EXPLORE_ITERATIONS`]; any exploratory fit stops when still above `ABANDON_FACTOR` ×
/// the default tolerance after `ABANDON_AFTER` iterations, or once a step lowers the cost by
/// less than [`EXPLORE_CHI2_TOLERANCE`]; the selected fit is then finished. The linearised scan
/// of a fit is computed once, and only when a count needs it (`LazyScan`).
pub fn sequential_test(
    problem: &FitProblem,
    alpha: f64,
    max_forces: usize,
    opts: &LmOptions,
) -> Result<Sequential, EstimateError> {
    let l = problem.rod.length_m;
    let np = problem.observed.len();
    let floored = NoiseEstimate::from_points(&problem.observed.points_m).floored(l);
    let far_m =
        ABANDON_FACTOR * default_tolerance_m(&problem.observed.points_m).max(selection::noise_floor_var_m2(l).sqrt());
    let stage_opts = LmOptions {
        abandon: Some((ABANDON_AFTER, far_m)),
        max_iterations: EXPLORE_ITERATIONS.min(opts.max_iterations),
        tail_tolerance: Some((ABANDON_AFTER, selection::chi2_cost_tolerance(EXPLORE_CHI2_TOLERANCE, np))),
        ..*opts
    };
    // The RMS a correct model with k forces leaves on average: c ν / N_p.
    let good_enough_m = |k: usize| {
        let p = (5 + selection::PARAMS_PER_FORCE * k) as f64;
        (floored.scale_m2() * floored.residual_dof(p) / np as f64).sqrt()
    };
    let critical = |q: usize| selection::f_critical(alpha, q as f64, floored.dof.max(1.0));
    let rss = |f: &DiracFit| f.report.evaluation.sum_squares();
    // The Wald condition: every force of the larger fit distinguishable from zero at the same
    // α (|F| ≥ z σ_F): the F-test alone accepts a huge, meaningless force where the shape hardly
    // sees one (next to the clamp, 20 ± 29 N), which lowers the RSS by a noise-sized amount.
    let z_alpha =
        statrs::distribution::ContinuousCDF::inverse_cdf(&statrs::distribution::Normal::standard(), 1.0 - 0.5 * alpha);
    // It presumes a correct model, and it only keeps a fit that already explains the data from
    // gaining a meaningless force: a step from a fit that does not explain the data, or to one
    // that does not (its covariance scaled by a residual full of misfit), is not held to it.
    let adequate_fit = |fit: &DiracFit| {
        let ev = &fit.report.evaluation;
        selection::adequacy(&floored, &ev.residuals, &ev.model_points, fit.layout.globals_len() as f64).consistent
    };
    let distinct = |fit: &DiracFit| {
        super::conditioning::FitUncertainty::dirac(problem, fit)
            .is_none_or(|u| u.loads.iter().all(|l| l.magnitude_n >= z_alpha * l.magnitude_sd_n))
    };
    // And it only judges marginal steps (α/100 ≤ p < α), where the location search makes the
    // F-test's nominal rate least trustworthy; a step far beyond noise stands on the F-test.
    let significant = |from: &DiracFit, to: &DiracFit| {
        let p = added_force_test(&floored, rss(from), rss(to), to.forces.len() - from.forces.len()).1;
        p < alpha && (p < WALD_BAND * alpha || !adequate_fit(from) || !adequate_fit(to) || distinct(to))
    };
    let scan0 = LazyScan::new(problem, None);
    scan0.get()?;
    // The scan of the selected fit (selected > 0), until it changes.
    let mut current: Option<LazyScan> = None;
    // Per count: the best fit found, or the scan's RSS when the count was screened.
    let mut fits: Vec<Option<DiracFit>> = vec![None; max_forces + 1];
    let mut screened_rss: Vec<Option<f64>> = vec![None; max_forces + 1];
    let mut elapsed = vec![0.0; max_forces + 1];
    let t0 = std::time::Instant::now();
    fits[0] = Some(fit_unloaded(problem, opts)?);
    elapsed[0] = t0.elapsed().as_secs_f64();
    let mut tried = 0;
    let mut selected = 0;
    let mut reached = false;
    'grow: loop {
        for added in 1..=2 {
            let k = selected + added;
            if k > max_forces {
                break 'grow;
            }
            tried = tried.max(k);
            let t_count = std::time::Instant::now();
            let from = fits[selected].clone().expect("the selected count was fitted");
            if selected > 0 && current.is_none() {
                current = Some(LazyScan::new(problem, Some(from.clone())));
            }
            let scan_ref = current.as_ref().unwrap_or(&scan0);
            let adequate = from.report.termination.converged() && adequate_fit(&from);
            let mut lin_significant = true;
            if adequate && fits[k].is_none() {
                let scan = scan_ref.get()?;
                let gain = if added == 2 { scan.best_pair_gain_m2(l) } else { scan.best_single_gain_m2() };
                let q = selection::PARAMS_PER_FORCE * added;
                let stat = gain / (q as f64 * floored.max_var_m2());
                lin_significant = stat >= critical(q);
                if stat < SCREEN_FRACTION * critical(q) {
                    screened_rss[k] = Some((rss(&from) - gain).max(0.0));
                    elapsed[k] += t_count.elapsed().as_secs_f64();
                    continue;
                }
            }
            let extra = fits[k - 1].as_ref().filter(|_| k - 1 > selected);
            // An adequate fit's extension is probably spurious: probe it with the cap, from the
            // scan's best location (or pair) only unless the score test is already significant.
            // One that does not explain the data needs more forces: search and fit them fully.
            let (count_opts, count) = if adequate {
                (stage_opts, if lin_significant { STARTS } else { 1 })
            } else {
                (LmOptions { max_iterations: opts.max_iterations, ..stage_opts }, STARTS)
            };
            let origin = Origin { from: &from, scan: scan_ref, scan0: &scan0, extra };
            let fit = fit_count(problem, k, origin, good_enough_m(k), &count_opts, count)?;
            keep_better(&mut fits[k], fit);
            screened_rss[k] = None;
            elapsed[k] += t_count.elapsed().as_secs_f64();
            let to = fits[k].clone().expect("just fitted");
            if !significant(&from, &to) {
                continue;
            }
            // Significant: make sure the count it is tested against is at its optimum.
            if selected > 0 {
                let t_refit = std::time::Instant::now();
                let starts = removal_starts(&to, added);
                let refit = best_of(problem, selected, &starts, Some(&to), 0.0, &stage_opts)?;
                elapsed[selected] += t_refit.elapsed().as_secs_f64();
                if refit.rms_m() < from.rms_m() {
                    fits[selected] = Some(refit);
                    current = None;
                    let from = fits[selected].as_ref().expect("just set");
                    if !significant(from, &to) {
                        continue;
                    }
                }
            }
            selected = k;
            current = None;
            continue 'grow;
        }
        reached = true;
        break;
    }
    if !reached && selected < max_forces {
        reached = true;
    }
    let mut fit = fits[selected].clone().expect("the selected count was fitted");
    let t_finish = std::time::Instant::now();
    // Finished with the caller's options: an exploratory fit stops at the χ² tolerance (or its
    // iteration limit); the unloaded fit already has them.
    if selected > 0 && (stage_opts.tail_tolerance.is_some() || !fit.report.termination.converged()) {
        let mut params = fit.params.clone();
        let report = solver::solve_near(problem, &fit.layout, &mut params, Some(fit.report.evaluation.z), opts)?;
        let forces = forces_of(problem, &fit.layout, &params, &report.evaluation.z)?;
        fit = DiracFit { layout: fit.layout, params, report, forces };
        fits[selected] = Some(fit.clone());
    }
    elapsed[selected] += t_finish.elapsed().as_secs_f64();
    let rms_of = |j: usize| match (&fits[j], screened_rss[j]) {
        (Some(f), _) => f.rms_m(),
        (None, Some(r)) => (r / np as f64).sqrt(),
        (None, None) => f64::NAN,
    };
    let counts: Vec<usize> = (0..=tried).filter(|&j| fits[j].is_some() || screened_rss[j].is_some()).collect();
    let listed: Vec<(usize, f64)> = counts.iter().map(|&j| (j, rms_of(j))).collect();
    let mut stages = stages_of(&floored, &listed, np, selected);
    for st in &mut stages {
        st.screened = fits[st.terms].is_none();
        st.elapsed_s = elapsed[st.terms];
    }
    let rms_by_terms_m = counts.iter().filter(|&&j| j > 0).map(|&j| rms_of(j)).collect();
    Ok(Sequential { fit, rms_by_terms_m, stages, rule: CountRule::FTest { alpha }, tolerance_m: None, reached })
}

/// Keep the better (lower RMS) of `slot` and `fit`.
fn keep_better(slot: &mut Option<DiracFit>, fit: DiracFit) {
    if slot.as_ref().is_none_or(|f| fit.rms_m() < f.rms_m()) {
        *slot = Some(fit);
    }
}

/// Starts for `fit.forces.len() − removed` forces: `fit` with each choice of `removed` (1 or 2)
/// of its forces left out.
fn removal_starts(fit: &DiracFit, removed: usize) -> Vec<Vec<ForceGuess>> {
    let all: Vec<ForceGuess> = fit.forces.iter().map(|f| (f.s_m, f.local_n.x, f.local_n.y)).collect();
    let n = all.len();
    let keep = |skip: &[usize]| all.iter().enumerate().filter(|(i, _)| !skip.contains(i)).map(|(_, f)| *f).collect();
    match removed {
        1 => (0..n).map(|i| keep(&[i])).collect(),
        _ => (0..n).flat_map(|i| (i + 1..n).map(move |j| (i, j))).map(|(i, j)| keep(&[i, j])).collect(),
    }
}

/// The Wald condition of [`sequential_test`] judges steps with α × WALD_BAND ≤ p < α only.
pub const WALD_BAND: f64 = 0.01;

/// The exploratory fits of [`sequential_test`] stop once an accepted step after the first
/// `ABANDON_AFTER` iterations lowers the cost by less than this many χ² units σ̂²
/// ([`selection::chi2_cost_tolerance`], [`LmOptions::tail_tolerance`]; from the first iteration
/// on, it stopped a three-force fit of the ramp (stress11, seed 1) at 0.1171 mm instead of
/// 0.1129 mm, before its new force had moved): the F-test's critical
/// decrease is q F_crit ≈ 10 units for one more force, so the RSS is known well enough for it.
/// Multi-force fits of ill-conditioned loads creep along a valley in the locations: on the
/// stress case with four loads, iterations 61–97 of the four-force fit lowered the cost by 0.4
/// units in all, about 0.01 per step. The selected fit is finished with the caller's tolerance.
/// The price: a fit that creeps more slowly still stops short by a fraction of a unit, which
/// can move a marginal step across the Wald band (stress22, two loads 25 mm apart: the
/// two-force fit stops at 0.1146 mm, 0.7 % above its optimum, p = 2e-4 instead of 5e-5, and
/// one force is chosen; at 0.01 units the same, at 0 the quad takes 60 % longer).
pub const EXPLORE_CHI2_TOLERANCE: f64 = 0.05;

/// Iteration limit of the exploratory fits of [`sequential_test`] (a count that may be
/// rejected); the selected fit is finished with the caller's limit.
pub const EXPLORE_ITERATIONS: usize = 40;

/// A count is not fitted when the score test's statistic (the linearised decrease of the RSS)
/// is below this fraction of the critical value ([`sequential_test`]). Near the previous
/// optimum the new forces are small and the linearisation accurate, so the margin of 2 covers
/// its error.
pub const SCREEN_FRACTION: f64 = 0.5;

/// Noise level of the data: the expected RMS residual of a correct model, √(v_1 + v_2) \[m\],
/// from the fourth differences of the points ([`NoiseEstimate::from_points`]).
pub fn noise_rms_m(points: &[Vector3<f64>]) -> f64 {
    NoiseEstimate::from_points(points).rms_m()
}

/// The default tolerance of the sequential procedure: 1.3 × the expected RMS residual of a
/// correct model. The margin covers the scatter of the noise estimate (about 9%, from ~N_p/3
/// effectively independent fourth differences) and of the χ² of 2 N_p residual components
/// (about 5%) at roughly two standard deviations. Loads that change the RMS by less than
/// this are not resolved.
pub fn default_tolerance_m(points: &[Vector3<f64>]) -> f64 {
    1.3 * noise_rms_m(points)
}

/// The non-uniqueness probe of a fit: refits from perturbed starts and the spread of the
/// solutions that fit the data as well as the tolerance allows.
#[derive(Debug, Clone, PartialEq)]
pub struct Probe {
    /// Starts tried (besides the fit itself).
    pub starts: usize,
    /// Solutions (the fit included) with RMS ≤ the tolerance and converged.
    pub within_tolerance: usize,
    /// Per force (by arc length): max − min location over those solutions \[m\].
    pub location_spread_m: Vec<f64>,
    /// Per force: max − min magnitude \[N\].
    pub magnitude_spread_n: Vec<f64>,
    /// max − min of the resultant |Σ F| \[N\].
    pub resultant_spread_n: f64,
}

/// Probe `fit` (N forces): each force's start moved by ±10% of L with the others kept, and all
/// moved together by ±5% of L (2N + 2 starts, from the fit's registration), refitted with N
/// forces. Locations are compared force by force in arc-length order.
pub fn probe(problem: &FitProblem, fit: &DiracFit, tolerance_m: f64, opts: &LmOptions) -> Probe {
    let l = problem.rod.length_m;
    let (lo, n) = (problem.keep_out_m, fit.forces.len());
    let base: Vec<ForceGuess> = fit.forces.iter().map(|f| (f.s_m, f.local_n.x, f.local_n.y)).collect();
    let mut starts: Vec<Vec<ForceGuess>> = Vec::new();
    let shift = |v: &mut ForceGuess, d: f64| v.0 = (v.0 + d).clamp(lo, l);
    for k in 0..n {
        for d in [-0.1 * l, 0.1 * l] {
            let mut s = base.clone();
            shift(&mut s[k], d);
            starts.push(s);
        }
    }
    for d in [-0.05 * l, 0.05 * l] {
        let mut s = base.clone();
        s.iter_mut().for_each(|v| shift(v, d));
        starts.push(s);
    }
    let scale = |f: &DiracFit| f.forces.iter().map(|x| x.force_n.norm()).sum::<f64>() + problem.rod.force_scale_n();
    let mut good: Vec<Vec<EstimatedForce>> = Vec::new();
    if fit.rms_m() <= tolerance_m {
        good.push(fit.forces.clone());
    }
    for s in &starts {
        let mut params = start_params(problem, &fit.layout, s);
        let nb = fit.layout.base_len();
        params.globals.rows_mut(0, nb).copy_from(&fit.params.globals.rows(0, nb));
        params.alpha.copy_from(&fit.params.alpha);
        let Ok(report) = solver::solve(problem, &fit.layout, &mut params, opts) else { continue };
        if report.evaluation.rms_m() > tolerance_m {
            continue;
        }
        let Ok(forces) = forces_of(problem, &fit.layout, &params, &report.evaluation.z) else { continue };
        let candidate = DiracFit { layout: fit.layout, params, report, forces };
        if candidate.report.converged(scale(&candidate)) {
            good.push(candidate.forces);
        }
    }
    let spread = |f: &dyn Fn(&[EstimatedForce]) -> f64| {
        let v: Vec<f64> = good.iter().map(|g| f(g)).collect();
        v.iter().copied().fold(f64::NEG_INFINITY, f64::max) - v.iter().copied().fold(f64::INFINITY, f64::min)
    };
    let (location_spread_m, magnitude_spread_n) = if good.is_empty() {
        (Vec::new(), Vec::new())
    } else {
        ((0..n).map(|k| spread(&|g| g[k].s_m)).collect(), (0..n).map(|k| spread(&|g| g[k].force_n.norm())).collect())
    };
    let resultant_spread_n =
        if good.is_empty() { f64::NAN } else { spread(&|g| g.iter().map(|x| x.force_n).sum::<Vector3<f64>>().norm()) };
    Probe {
        starts: starts.len(),
        within_tolerance: good.len(),
        location_spread_m,
        magnitude_spread_n,
        resultant_spread_n,
    }
}
