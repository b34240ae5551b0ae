//! The Fourier-series estimator (paper eq. 7): a smooth follower load of order N, with
//! optional sparsity and roughness penalties (see [`super::problem::FourierPenalty`]).
//!
//! Reporting as in the paper: load locations are the highest peaks of |f(s)|; each peak's
//! magnitude is the integral of f over its lobe (from the minimum of |f| before it to the one
//! after it); the integral over the whole rod is the resultant (= the base force for a free tip).

use nalgebra::{DVector, Vector3};

use super::layout::{ModelKind, ParamLayout};
use super::problem::{FitParams, FitProblem};
use super::solver::{self, FitReport, LmOptions};
use crate::error::EstimateError;
use crate::rod;

/// A peak of the estimated distribution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Arc length of the maximum of |f| [m].
    pub s_m: f64,
    /// |f| there [N/m].
    pub peak_n_per_m: f64,
    /// The lobe around it [m].
    pub lobe_m: (f64, f64),
    /// ∫ f ds over the lobe, global frame [N].
    pub force_n: Vector3<f64>,
}

/// A fitted Fourier model.
#[derive(Debug, Clone)]
pub struct FourierFit {
    /// Layout of the parameters.
    pub layout: ParamLayout,
    /// The solution.
    pub params: FitParams,
    /// Solver report.
    pub report: FitReport,
    /// f(s) in the global frame on a uniform grid: (s [m], f [N/m]).
    pub distribution: Vec<(f64, Vector3<f64>)>,
    /// Peaks, highest first.
    pub peaks: Vec<Peak>,
    /// ∫ f ds over the rod [N].
    pub resultant_n: Vector3<f64>,
}

impl FourierFit {
    /// RMS shape error [m].
    pub fn rms_m(&self) -> f64 {
        self.report.evaluation.rms_m()
    }
}

/// A fit with the sparsity penalty stops when an accepted step lowers the penalised cost by
/// less than this many χ² units σ̂² (σ̂ the noise RMS): a relative decrease of
/// κ / (3 N_p) of a cost at its expected 3 N_p σ̂² (1.2e-4 at 134 points).
///
/// The smoothed L1 term leaves a long tail of steps that each lower the cost by about 0.01
/// χ² units: on Table I test 6 the last 23 of 33 iterations lowered it by 0.23 units in all,
/// so the estimate stopped here is well inside its own standard error (Δχ² = 1). Against the
/// earlier relative tolerance of 1e-6 (0.0004 units), on the paper's single loads (5 seeds)
/// the mean location error moved from 3.06 to 3.58 mm and the magnitude error from 7.5% to
/// 7.0%, on the tuning set's from 8.7 to 5.2 mm and 14.1% to 14.0%; the iterations halved.
pub const SPARSE_CHI2_TOLERANCE: f64 = 0.05;

/// The relative cost tolerance of [`SPARSE_CHI2_TOLERANCE`] for `points` observed points.
pub fn sparse_cost_tolerance(points: usize) -> f64 {
    SPARSE_CHI2_TOLERANCE / (3.0 * points.max(1) as f64)
}

/// Samples of the distribution.
const SAMPLES: usize = 401;

/// Fit a Fourier series of order `order` from zero load and the nominal base pose.
pub fn fit(problem: &FitProblem, order: usize, opts: &LmOptions) -> Result<FourierFit, EstimateError> {
    if order == 0 || order > crate::rod::loads::MAX_FOURIER_ORDER {
        return Err(EstimateError::BadOption {
            name: "terms",
            value: order.to_string(),
            reason: format!("the Fourier order must lie in 1..={}", crate::rod::loads::MAX_FOURIER_ORDER),
        });
    }
    let layout = ParamLayout { points: problem.observed.len(), model: ModelKind::Fourier { order } };
    let mut g = DVector::zeros(layout.globals_len());
    g.rows_mut(layout.p0().start, 3).copy_from(&problem.base.position_m);
    g[layout.theta().start] = problem.base_euler_xyz_rad.x;
    g[layout.theta().start + 1] = problem.base_euler_xyz_rad.y;
    let mut params = FitParams { globals: g, alpha: DVector::zeros(problem.observed.len()) };
    let mut opts = *opts;
    if problem.sparsity_weight > 0.0 {
        opts.cost_tolerance = opts.cost_tolerance.max(sparse_cost_tolerance(problem.observed.len()));
    }
    let report = solver::solve(problem, &layout, &mut params, &opts)?;
    let (distribution, peaks, resultant_n) = describe(problem, &layout, &params, &report.evaluation.z)?;
    Ok(FourierFit { layout, params, report, distribution, peaks, resultant_n })
}

type Described = (Vec<(f64, Vector3<f64>)>, Vec<Peak>, Vector3<f64>);

/// Sample f(s) = R(s) (f_x, f_y, 0) on the fitted shape; find peaks and lobes.
fn describe(
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
    z: &rod::shooting::Vec6,
) -> Result<Described, EstimateError> {
    let l = problem.rod.length_m;
    let loads = problem.loads(layout, &params.globals)?;
    let y0 = problem.initial_state(layout, &params.globals, z);
    let s: Vec<f64> = (0..SAMPLES).map(|i| l * i as f64 / (SAMPLES - 1) as f64).collect();
    let states = rod::shooting::sample(&problem.rod, &loads, problem.method, &y0, &s)?;
    let series = loads.series().expect("the Fourier model carries a series");
    let distribution: Vec<(f64, Vector3<f64>)> = states
        .iter()
        .map(|st| {
            let (fx, fy) = series.value(st.s_m);
            (st.s_m, st.r * Vector3::new(fx, fy, 0.0))
        })
        .collect();
    let mag: Vec<f64> = distribution.iter().map(|(_, f)| f.norm()).collect();
    let h = l / (SAMPLES - 1) as f64;
    let integrate = |a: usize, b: usize| -> Vector3<f64> {
        (a..b).map(|i| 0.5 * h * (distribution[i].1 + distribution[i + 1].1)).sum::<Vector3<f64>>()
    };
    let resultant_n = integrate(0, SAMPLES - 1);
    let mut peaks = Vec::new();
    for i in 0..SAMPLES {
        let left = i == 0 || mag[i] > mag[i - 1];
        let right = i + 1 == SAMPLES || mag[i] >= mag[i + 1];
        if !(left && right) {
            continue;
        }
        let mut a = i;
        while a > 0 && mag[a - 1] <= mag[a] {
            a -= 1;
        }
        let mut b = i;
        while b + 1 < SAMPLES && mag[b + 1] <= mag[b] {
            b += 1;
        }
        peaks.push(Peak { s_m: s[i], peak_n_per_m: mag[i], lobe_m: (s[a], s[b]), force_n: integrate(a, b) });
    }
    peaks.sort_by(|x, y| y.peak_n_per_m.total_cmp(&x.peak_n_per_m));
    Ok((distribution, peaks, resultant_n))
}
