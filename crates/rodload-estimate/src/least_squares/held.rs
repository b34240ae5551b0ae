//! The minimiser of the held model (limited-memory BFGS), for
//! [`super::Acceleration::HeldModel`].

use nalgebra::DVector;

use super::linalg::StackedQr;
use super::step::{DampedModel, DataFactor, Step, offsets_step, step};
use super::{FitParams, Penalty};

/// Iteration limit of [`minimise_held_model`].
const HELD_MODEL_ITERATIONS: usize = 100;

/// Correction pairs kept by [`minimise_held_model`]'s quasi-Newton updates.
const HELD_MODEL_MEMORY: usize = 30;

/// [`minimise_held_model`] refreshes its preconditioner (the Gauss–Newton metric at its
/// iterate) after this many iterations.
const HELD_MODEL_REFRESH: usize = 20;

/// With [`Acceleration::HeldModel`](super::Acceleration::HeldModel), the Jacobian is held (and the next step minimises the
/// held model) after an accepted step whose decrease of Σ|r_i|² the linear model predicted to
/// within this fraction.
pub const HELD_MODEL_DATA_GAIN: f64 = 0.02;

/// [`minimise_held_model`] stops when its predicted decrease falls below this fraction of
/// the outer iteration's stopping decrease.
pub(super) const HELD_MODEL_TOLERANCE: f64 = 0.1;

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

/// The minimiser of the held model (a held Jacobian, [`Acceleration::HeldModel`](super::Acceleration::HeldModel)), from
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
pub(super) fn minimise_held_model(
    model: &DampedModel,
    params: &FitParams,
    first: Step,
    factors: &mut Vec<DataFactor>,
    penalty: &impl Penalty,
    tolerance: f64,
) -> Step {
    let DampedModel { bx, lin, res, mu } = *model;
    let ng = params.globals.len();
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
        let dir = lbfgs_direction(&grad, &pairs, metric.as_ref().unwrap_or(&first.factor));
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
    let alpha = bx.clamp_all(&first.free, &mut ds);
    Step { dg: d, ds, alpha, ..first }
}

/// The L-BFGS direction −H ∇Φ by the two-loop recursion over the correction `pairs`
/// (s_k, y_k, 1/(s_kᵀy_k)), with H₀ = (2 RₛᵀRₛ)⁻¹ for R of the `metric`.
fn lbfgs_direction(
    grad: &DVector<f64>,
    pairs: &[(DVector<f64>, DVector<f64>, f64)],
    metric: &StackedQr,
) -> DVector<f64> {
    let mut q = -grad;
    let mut coef = vec![0.0; pairs.len()];
    for (k, (sk, yk, rho)) in pairs.iter().enumerate().rev() {
        coef[k] = rho * sk.dot(&q);
        q.axpy(-coef[k], yk, 1.0);
    }
    let mut dir = metric.solve_normal(&q) * 0.5;
    for (k, (sk, yk, rho)) in pairs.iter().enumerate() {
        let b = rho * yk.dot(&dir);
        dir.axpy(coef[k] - b, sk, 1.0);
    }
    dir
}
