//! Smoothing over time: a Kalman filter on the tracked point forces (off by default).
//!
//! Each load k has the state x_k = (s_k, c_x,k, c_y,k): its arc length and its two components
//! in the material frame there (the parameters of the paper's §II-C2 model, with s in place of
//! β). Between frames the state is a random walk, x_t = x_{t−1} + w_t with
//! w_t ~ N(0, Q), Q = diag(q_s², q_F², q_F²) per load ([`Smoothing`]). A frame's fit is a
//! measurement z_t = x_t + v_t, v_t ~ N(0, C_t), with C_t the fit's covariance of its load
//! parameters (the white [`crate::conditioning::Conditioning::covariance`] over (β, c_x, c_y),
//! mapped to s by ds/dβ), the loads of all forces together. The filter is
//!
//! ```text
//! (K1)  P⁻ = P + Q,   S = P⁻ + C_t,   K = P⁻ S⁻¹
//! (K2)  x ← x + K (z_t − x),           P ← (I − K) P⁻ (I − K)ᵀ + K C_t Kᵀ   (Joseph form)
//! ```
//!
//! To first order this is the maximum a posteriori fit of the frame under the random-walk
//! prior: the Gauss–Newton Hessian of the data term is C_t⁻¹ at the data-only solution z_t,
//! and the prior adds (P + Q)⁻¹. The fits themselves stay data-only (the next frame starts
//! from the last fit, not from the filter), so the raw estimate of every frame is reported
//! unchanged beside the smoothed one.
//!
//! The filter restarts from the frame's own estimate (x = z_t, P = C_t) when the frame is not
//! a point-force fit with a covariance, when its count differs from the filter's, and when the
//! innovation fails the χ² test at the tracker's α: (z − x)ᵀ S⁻¹ (z − x) > χ²_{3K}(1 − α). A
//! load that jumps farther than the process noise allows is so followed at once. Loads are
//! matched by their order along the rod.
//!
//! A smoothed force is reported in the global frame through the material frame of the frame's
//! fitted shape at the smoothed arc length; its magnitude is |(c_x, c_y)| and its σ the
//! delta method's on P.

use nalgebra::{DMatrix, DVector, Matrix3, Vector3};
use statrs::distribution::{ChiSquared, ContinuousCDF};

use super::super::dirac::DiracFit;
use super::super::error::EstimateError;
use super::super::layout;
use super::super::loads::Load;
use super::super::problem::FitProblem;

/// How the loads move between frames in the smoothing filter's prior.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Motion {
    /// x_t = x_{t−1} + w_t: each parameter wanders (the issue's random-walk prior). A load
    /// that moves steadily is followed with a lag of about C/Q frames.
    #[default]
    RandomWalk,
    /// (x, ẋ)_t = (x + ẋ, ẋ)_{t−1} + w_t: each parameter moves at a rate that wanders (the
    /// discrete white-noise acceleration model, Q = q² [[1/4, 1/2], [1/2, 1]] per parameter).
    /// A load sliding at a steady rate is followed without lag.
    ConstantVelocity,
}

impl Motion {
    /// Its name in options (`--smooth-motion`).
    pub fn name(self) -> &'static str {
        match self {
            Self::RandomWalk => "random-walk",
            Self::ConstantVelocity => "constant-velocity",
        }
    }

    /// State entries per parameter: the value, and its rate for [`Motion::ConstantVelocity`].
    fn order(self) -> usize {
        match self {
            Self::RandomWalk => 1,
            Self::ConstantVelocity => 2,
        }
    }
}

/// The process noise of the smoothing filter, per frame (module doc). Larger values follow
/// faster changes and smooth less; 0 for a load that does not move ([`Motion::RandomWalk`])
/// or moves at a constant rate ([`Motion::ConstantVelocity`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Smoothing {
    /// σ of a load's change of location per frame \[m\] (of its rate per frame, \[m/frame\],
    /// for [`Motion::ConstantVelocity`]).
    pub location_m: f64,
    /// σ of the change of each of a load's two force components per frame \[N\] (of their
    /// rate, \[N/frame\], for [`Motion::ConstantVelocity`]).
    pub force_n: f64,
    /// The motion model.
    pub motion: Motion,
}

impl Smoothing {
    /// Process noise `location_m` \[m\] and `force_n` \[N\] per frame, each finite and ≥ 0.
    pub fn new(location_m: f64, force_n: f64, motion: Motion) -> Result<Self, EstimateError> {
        for (name, value) in [("smooth_location_m", location_m), ("smooth_force_n", force_n)] {
            if !(value.is_finite() && value >= 0.0) {
                let why = "a process noise is a standard deviation: finite and at least 0";
                return Err(super::super::estimator::bad(name, value.to_string(), why));
            }
        }
        Ok(Self { location_m, force_n, motion })
    }

    /// σ of parameter `i`'s process noise (s, c_x, c_y per load).
    fn q(&self, i: usize) -> f64 {
        if i.is_multiple_of(PER_LOAD) { self.location_m } else { self.force_n }
    }
}

/// Parameters per load in the filter's state: s, c_x, c_y.
const PER_LOAD: usize = 3;

/// The variance of an unknown rate at a restart, in units of the parameter's measurement
/// variance: a diffuse prior, so that the second frame sets the rate (var ≈ 2 C).
const DIFFUSE_RATE: f64 = 1e6;

/// The filter's state over the loads ordered by arc length: per parameter its value, then
/// (constant velocity) its rate; the parameters' values are x[0..n], their rates x[n..2n].
#[derive(Debug, Clone)]
pub(super) struct Filter {
    x: DVector<f64>,
    p: DMatrix<f64>,
    motion: Motion,
}

/// One frame's measurement of the loads: z and C_t (module doc), ordered by arc length.
struct Measurement {
    z: DVector<f64>,
    c: DMatrix<f64>,
}

impl Measurement {
    /// The load parameters of `fit` and their covariance `cov` over the globals, with β
    /// mapped to s.
    fn of(problem: &FitProblem, fit: &DiracFit, cov: &DMatrix<f64>) -> Option<Self> {
        let layout = &fit.layout;
        let g = &fit.params.globals;
        let n = layout.forces();
        if n == 0 || cov.nrows() != g.len() || cov.ncols() != g.len() {
            return None;
        }
        let (keep_out, l) = (problem.keep_out_m, problem.rod.length_m);
        let mut order: Vec<(f64, usize)> =
            (0..n).map(|k| (layout::sigma_of_beta(g[layout.beta().start + k], keep_out, l).0, k)).collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        // Row j of T maps the globals to the j-th measured quantity (first order).
        let mut t = DMatrix::zeros(PER_LOAD * n, g.len());
        let mut z = DVector::zeros(PER_LOAD * n);
        for (i, &(s, k)) in order.iter().enumerate() {
            let (jb, jx, jy) = (layout.beta().start + k, layout.cx().start + k, layout.cy().start + k);
            let (_, ds_dbeta) = layout::sigma_of_beta(g[jb], keep_out, l);
            z[PER_LOAD * i] = s;
            z[PER_LOAD * i + 1] = g[jx];
            z[PER_LOAD * i + 2] = g[jy];
            t[(PER_LOAD * i, jb)] = ds_dbeta;
            t[(PER_LOAD * i + 1, jx)] = 1.0;
            t[(PER_LOAD * i + 2, jy)] = 1.0;
        }
        let c = &t * cov * t.transpose();
        (z.iter().all(|v| v.is_finite()) && c.iter().all(|v| v.is_finite())).then_some(Self { z, c })
    }
}

impl Filter {
    /// The filter after the frame whose point-force fit is `fit` with the covariance `cov` of
    /// its globals, from `prev` (None, or a filter of another count or motion: a restart), and
    /// its smoothed loads. None when the frame gives no measurement (no forces, no covariance).
    pub(super) fn update(
        prev: Option<Self>,
        problem: &FitProblem,
        fit: &DiracFit,
        cov: &DMatrix<f64>,
        (smoothing, alpha): (Smoothing, f64),
    ) -> Option<(Self, Vec<Load>)> {
        let m = Measurement::of(problem, fit, cov)?;
        let order = smoothing.motion.order();
        let filter = prev
            .filter(|f| f.motion == smoothing.motion && f.x.len() == order * m.z.len())
            .and_then(|f| f.step(&m, smoothing, alpha))
            .unwrap_or_else(|| Self::start(&m, smoothing.motion));
        let loads = filter.loads(problem, fit)?;
        Some((filter, loads))
    }

    /// A filter started at the measurement `m` (rates unknown: [`DIFFUSE_RATE`]).
    fn start(m: &Measurement, motion: Motion) -> Self {
        let n = m.z.len();
        let order = motion.order();
        let mut x = DVector::zeros(order * n);
        x.rows_mut(0, n).copy_from(&m.z);
        let mut p = DMatrix::zeros(order * n, order * n);
        p.view_mut((0, 0), (n, n)).copy_from(&m.c);
        for i in n..order * n {
            p[(i, i)] = DIFFUSE_RATE * m.c[(i - n, i - n)];
        }
        Self { x, p, motion }
    }

    /// x⁻ = F x, P⁻ = F P Fᵀ + Q (module doc and [`Motion`]).
    fn predict(&self, smoothing: Smoothing) -> (DVector<f64>, DMatrix<f64>) {
        let dim = self.x.len();
        let n = dim / self.motion.order();
        let mut f = DMatrix::identity(dim, dim);
        let mut q = DMatrix::zeros(dim, dim);
        for i in 0..n {
            let v = smoothing.q(i).powi(2);
            match self.motion {
                Motion::RandomWalk => q[(i, i)] = v,
                Motion::ConstantVelocity => {
                    f[(i, n + i)] = 1.0;
                    q[(i, i)] = 0.25 * v;
                    q[(i, n + i)] = 0.5 * v;
                    q[(n + i, i)] = 0.5 * v;
                    q[(n + i, n + i)] = v;
                }
            }
        }
        (&f * &self.x, &f * &self.p * f.transpose() + q)
    }

    /// (K1)–(K2) with H = [I 0]; None when the innovation fails the χ² test at `alpha` or S is
    /// singular.
    fn step(&self, m: &Measurement, smoothing: Smoothing, alpha: f64) -> Option<Self> {
        let (x_pred, p_pred) = self.predict(smoothing);
        let (dim, n) = (x_pred.len(), m.z.len());
        let s = p_pred.view((0, 0), (n, n)) + &m.c;
        let chol = s.cholesky()?;
        let innovation = &m.z - x_pred.rows(0, n);
        let d2 = innovation.dot(&chol.solve(&innovation));
        let limit = ChiSquared::new(n as f64).ok()?.inverse_cdf(1.0 - alpha);
        if d2.is_nan() || d2 > limit {
            return None;
        }
        // K = P⁻ Hᵀ S⁻¹ = (S⁻¹ H P⁻)ᵀ.
        let k = chol.solve(&p_pred.rows(0, n).into_owned()).transpose();
        let x = &x_pred + &k * innovation;
        let mut i_kh = DMatrix::identity(dim, dim);
        let mut left = i_kh.columns_mut(0, n);
        left -= &k;
        let p = &i_kh * &p_pred * i_kh.transpose() + &k * &m.c * k.transpose();
        Some(Self { x, p: 0.5 * (&p + p.transpose()), motion: self.motion })
    }

    /// The smoothed loads, in the global frame through the material frames of `fit`'s shape.
    fn loads(&self, problem: &FitProblem, fit: &DiracFit) -> Option<Vec<Load>> {
        let n = self.x.len() / self.motion.order() / PER_LOAD;
        let l = problem.rod.length_m;
        let s: Vec<f64> = (0..n).map(|i| self.x[PER_LOAD * i].clamp(0.0, l)).collect();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| s[a].total_cmp(&s[b]));
        let ascending: Vec<f64> = order.iter().map(|&i| s[i]).collect();
        let mut frames = vec![Matrix3::identity(); n];
        for (&i, r) in order.iter().zip(material_frames(problem, fit, &ascending)?) {
            frames[i] = r;
        }
        let loads = (0..n)
            .map(|i| {
                let b = PER_LOAD * i;
                let (cx, cy) = (self.x[b + 1], self.x[b + 2]);
                let magnitude_n = cx.hypot(cy);
                let var_mag = if magnitude_n > 0.0 {
                    let (ux, uy) = (cx / magnitude_n, cy / magnitude_n);
                    ux * ux * self.p[(b + 1, b + 1)]
                        + 2.0 * ux * uy * self.p[(b + 1, b + 2)]
                        + uy * uy * self.p[(b + 2, b + 2)]
                } else {
                    self.p[(b + 1, b + 1)].max(self.p[(b + 2, b + 2)])
                };
                Load {
                    s_m: s[i],
                    s_sd_m: Some(self.p[(b, b)].max(0.0).sqrt()),
                    force_n: frames[i] * Vector3::new(cx, cy, 0.0),
                    magnitude_n,
                    magnitude_sd_n: Some(var_mag.max(0.0).sqrt()),
                    lobe_m: None,
                }
            })
            .collect();
        Some(loads)
    }
}

/// The material frames R(s) of `fit`'s shape at the ascending arc lengths `s`.
fn material_frames(problem: &FitProblem, fit: &DiracFit, s: &[f64]) -> Option<Vec<Matrix3<f64>>> {
    let loads = problem.loads(&fit.layout, &fit.params.globals).ok()?;
    let solution = (&fit.layout, &fit.params, &fit.report.evaluation.z);
    let states = super::super::dirac::states_at(problem, solution, &loads, s).ok()?;
    (states.len() == s.len()).then(|| states.iter().map(|st| st.r).collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn filter(x: &[f64], p: &[f64]) -> Filter {
        let p = DMatrix::from_diagonal(&DVector::from_column_slice(p));
        Filter { x: DVector::from_column_slice(x), p, motion: Motion::RandomWalk }
    }

    fn measurement(z: &[f64], c: &[f64]) -> Measurement {
        Measurement { z: DVector::from_column_slice(z), c: DMatrix::from_diagonal(&DVector::from_column_slice(c)) }
    }

    /// Without process noise, two measurements combine as the inverse-variance weighted mean,
    /// with the variance ab/(a + b) (the closed form).
    #[test]
    fn no_process_noise_is_the_weighted_mean() {
        let (a, b) = ([4e-6, 0.01, 0.04], [1e-6, 0.03, 0.04]);
        let (x1, x2) = ([0.100, 1.0, -0.5], [0.101, 1.2, -0.3]);
        let f = filter(&x1, &a)
            .step(&measurement(&x2, &b), Smoothing::new(0.0, 0.0, Motion::RandomWalk).unwrap(), 1e-9)
            .unwrap();
        for i in 0..3 {
            let mean = (b[i] * x1[i] + a[i] * x2[i]) / (a[i] + b[i]);
            let var = a[i] * b[i] / (a[i] + b[i]);
            assert!((f.x[i] - mean).abs() <= 1e-12 * (1.0 + mean.abs()), "{i}: {} vs {mean}", f.x[i]);
            assert!((f.p[(i, i)] - var).abs() <= 1e-12 * var, "{i}: {} vs {var}", f.p[(i, i)]);
        }
    }

    /// Without process noise, T measurements with full (non-proportional) covariances C_t
    /// combine as the information-weighted mean x = (Σ C_t⁻¹)⁻¹ Σ C_t⁻¹ z_t, P = (Σ C_t⁻¹)⁻¹
    /// (the closed form of the batch estimate).
    #[test]
    fn no_process_noise_is_the_information_weighted_mean() {
        let quiet = Smoothing::new(0.0, 0.0, Motion::RandomWalk).unwrap();
        let measurements: Vec<Measurement> = (0..8)
            .map(|t| {
                let t = t as f64;
                let a = DMatrix::from_fn(3, 3, |i, j| ((1 + i + 3 * j) as f64 * (0.7 + t)).sin() * 1e-2);
                let c = &a * a.transpose() + DMatrix::from_diagonal_element(3, 3, 1e-5 * (1.0 + t));
                let z = DVector::from_fn(3, |i, _| 0.1 * i as f64 + 1e-3 * (t * (i + 1) as f64).cos());
                Measurement { z, c }
            })
            .collect();
        let mut f = Filter::start(&measurements[0], Motion::RandomWalk);
        for m in &measurements[1..] {
            f = f.step(m, quiet, 1e-300).unwrap();
        }
        let mut info = DMatrix::zeros(3, 3);
        let mut info_z = DVector::zeros(3);
        for m in &measurements {
            let ci = m.c.clone().try_inverse().unwrap();
            info_z += &ci * &m.z;
            info += ci;
        }
        let p = info.try_inverse().unwrap();
        let x = &p * info_z;
        assert!((&f.x - &x).norm() < 1e-10 * x.norm(), "{} against {x}", f.x);
        assert!((&f.p - &p).norm() < 1e-8 * p.norm(), "{} against {p}", f.p);
    }

    /// Process noise adds q² to the prior's variance before the update: the gain is
    /// (P + q²)/(P + q² + C).
    #[test]
    fn process_noise_widens_the_prior() {
        let (p, c, q) = (1e-6, 1e-6, 1e-3);
        let f = filter(&[0.1, 0.0, 0.0], &[p, 1.0, 1.0])
            .step(
                &measurement(&[0.1005, 0.0, 0.0], &[c, 1.0, 1.0]),
                Smoothing::new(q, 0.0, Motion::RandomWalk).unwrap(),
                1e-9,
            )
            .unwrap();
        let gain = (p + q * q) / (p + q * q + c);
        assert!((f.x[0] - (0.1 + gain * 0.0005)).abs() < 1e-15);
        assert!((f.p[(0, 0)] - (1.0 - gain) * (p + q * q)).abs() < 1e-18);
    }

    /// An innovation beyond χ²_3(1 − α) restarts the filter; one within it does not.
    #[test]
    fn the_innovation_test_restarts_on_a_jump() {
        let quiet = Smoothing::new(0.0, 0.0, Motion::RandomWalk).unwrap();
        let f = filter(&[0.1, 1.0, 0.0], &[1e-6, 1e-4, 1e-4]);
        // χ²_3(0.99) = 11.34; an innovation of 5 σ of S in s alone gives 25.
        let sd = (2e-6f64).sqrt();
        assert!(f.step(&measurement(&[0.1 + 5.0 * sd, 1.0, 0.0], &[1e-6, 1e-4, 1e-4]), quiet, 0.01).is_none());
        assert!(f.step(&measurement(&[0.1 + 3.0 * sd, 1.0, 0.0], &[1e-6, 1e-4, 1e-4]), quiet, 0.01).is_some());
    }

    /// Constant velocity without process noise: measurements on a line x_t = a + b t are
    /// followed from the second frame on (to the weight of the diffuse rate prior), and the variance of the value after T equal
    /// measurements of variance c is that of the least-squares line's end point,
    /// c (4T − 2)/(T (T + 1)) (the closed form).
    #[test]
    fn constant_velocity_fits_a_line() {
        let smoothing = Smoothing::new(0.0, 0.0, Motion::ConstantVelocity).unwrap();
        let c = [1e-6, 1e-4, 1e-4];
        let line = |t: f64| [0.1 + 1e-3 * t, 1.0 - 0.02 * t, 0.5];
        let mut f = Filter::start(&measurement(&line(0.0), &c), Motion::ConstantVelocity);
        for t in 1..10 {
            f = f.step(&measurement(&line(t as f64), &c), smoothing, 1e-9).unwrap();
            let want = line(t as f64);
            for (i, w) in want.iter().enumerate() {
                // The diffuse rate prior weighs 1/DIFFUSE_RATE of a frame.
                let tol = 4.0 / DIFFUSE_RATE * (1.0 + w.abs());
                assert!((f.x[i] - w).abs() < tol, "t = {t}, {i}: {} vs {w}", f.x[i]);
            }
            let frames = (t + 1) as f64;
            let var = c[0] * (4.0 * frames - 2.0) / (frames * (frames + 1.0));
            assert!((f.p[(0, 0)] / var - 1.0).abs() < 1e-5, "t = {t}: {} vs {var}", f.p[(0, 0)]);
        }
    }

    #[test]
    fn bad_process_noise_is_refused() {
        assert!(Smoothing::new(-1e-3, 0.1, Motion::RandomWalk).is_err());
        assert!(Smoothing::new(1e-3, f64::NAN, Motion::ConstantVelocity).is_err());
        assert!(Smoothing::new(0.0, 0.0, Motion::RandomWalk).is_ok());
    }
}
