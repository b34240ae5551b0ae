//! The reported uncertainties: first-order propagation of the globals' covariance (and bias) to
//! the resultant |n0|, the point forces and the Fourier peaks.

use nalgebra::{DVector, Vector3};

use super::covariance::reduce;
use super::sandwich::{CorrelatedSandwich, ExactCovariance};
use super::{Conditioning, LoadUncertainty, Numbers, analyse_reduced, total_sd};
use crate::fourier::FourierFit;
use crate::layout::{self, ParamLayout};
use crate::problem::{Evaluation, FitParams, FitProblem, FourierWeights};

/// The gradient of |n0| (the base force, = the resultant for a free tip) and its value.
pub(super) fn resultant_gradient(ev: &Evaluation) -> Option<(f64, DVector<f64>)> {
    let dz = ev.dz_dglobals.as_ref()?;
    let n0 = crate::rod::BaseWrench::from_z(&ev.z).force_n;
    let mag = n0.norm();
    let u = if mag > 0.0 { n0 / mag } else { Vector3::zeros() };
    Some((mag, dz.rows(0, 3).transpose() * u))
}

/// The unit vector e_j of `n` globals.
pub(super) fn unit(n: usize, j: usize) -> DVector<f64> {
    DVector::from_fn(n, |i, _| if i == j { 1.0 } else { 0.0 })
}

/// 1-σ of the resultant |n0| \[N\].
pub fn resultant_sd_n(c: &Conditioning, ev: &Evaluation) -> Option<f64> {
    resultant_gradient(ev).map(|(_, g)| c.sd(&g))
}

/// First-order penalty bias of the resultant |n0| \[N\] (None without a penalty).
pub fn resultant_bias_n(c: &Conditioning, ev: &Evaluation) -> Option<f64> {
    resultant_gradient(ev).and_then(|(_, g)| c.bias(&g))
}

/// Uncertainties of the sliding point forces (in layout order, not sorted); `sd` gives the
/// 1-σ of a quantity from its gradient with respect to the globals. A force at the magnitude
/// bound (`--max-force-n`, [`FitProblem::at_force_bound`]) has its magnitude held there: every
/// σ is then that of the free directions only ([`held_sd`]), its own magnitude's 0.
pub fn dirac_loads(
    sd: impl Fn(&DVector<f64>) -> f64,
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
) -> Vec<LoadUncertainty> {
    let g = &params.globals;
    let held: Vec<DVector<f64>> = (0..layout.forces())
        .filter(|&k| problem.at_force_bound(layout, g, k))
        .map(|k| magnitude_gradient(layout, g, k))
        .collect();
    if held.is_empty() {
        return free_dirac_loads(sd, problem, layout, params);
    }
    free_dirac_loads(|v| held_sd(&sd, v, &held), problem, layout, params)
}

/// The gradient of |F_k| = |c_k| (|a_k| for a directed force) with respect to the globals.
pub(super) fn magnitude_gradient(layout: &ParamLayout, g: &DVector<f64>, k: usize) -> DVector<f64> {
    let (jx, jy) = layout.component_columns(k);
    let (cx, cy) = layout.components(g, k);
    let mag = cx.hypot(cy);
    let mut gm = DVector::zeros(g.len());
    if mag > 0.0 {
        gm[jx] = cx / mag;
        if let Some(jy) = jy {
            gm[jy] = cy / mag;
        }
    }
    gm
}

/// The 1-σ of a quantity with gradient `v` given the linear functions `held` (gradients u_j)
/// fixed: the conditional variance
///
/// ```text
/// var = vᵀΣv − bᵀ M⁻¹ b,   M_ij = u_iᵀ Σ u_j,   b_i = u_iᵀ Σ v
/// ```
/// of the fit's covariance Σ, each product from `sd` alone by polarisation
/// (xᵀΣy = (sd(x + y)² − sd(x − y)²) / 4): the covariance of the fit with those directions
/// held, to first order.
pub fn held_sd(sd: &impl Fn(&DVector<f64>) -> f64, v: &DVector<f64>, held: &[DVector<f64>]) -> f64 {
    let dot = |x: &DVector<f64>, y: &DVector<f64>| (sd(&(x + y)).powi(2) - sd(&(x - y)).powi(2)) / 4.0;
    let n = held.len();
    let m = nalgebra::DMatrix::from_fn(n, n, |i, j| dot(&held[i], &held[j]));
    let b = DVector::from_fn(n, |i, _| dot(&held[i], v));
    let reduced = match m.clone().cholesky() {
        Some(c) => b.dot(&c.solve(&b)),
        None => m.pseudo_inverse(1e-12).map_or(0.0, |p| b.dot(&(p * &b))),
    };
    (sd(v).powi(2) - reduced).max(0.0).sqrt()
}

/// [`dirac_loads`] with the σ of `sd` as given.
fn free_dirac_loads(
    sd: impl Fn(&DVector<f64>) -> f64,
    problem: &FitProblem,
    layout: &ParamLayout,
    params: &FitParams,
) -> Vec<LoadUncertainty> {
    let l = problem.rod.length_m;
    let g = &params.globals;
    (0..layout.forces())
        .map(|k| {
            let jb = layout.beta().start + k;
            let (s, dsig) = layout::sigma_of_beta(g[jb], problem.keep_out_m, l);
            let mut gs = DVector::zeros(g.len());
            gs[jb] = dsig;
            // |F| = |c| (|a| for a directed force: ∂|a|/∂a = sign a).
            let (cx, cy) = layout.components(g, k);
            let mag = cx.hypot(cy);
            let gm = magnitude_gradient(layout, g, k);
            LoadUncertainty {
                s_m: s,
                s_sd_m: Some(sd(&gs)),
                magnitude_n: mag,
                magnitude_sd_n: sd(&gm),
                magnitude_bias_n: None,
                magnitude_sd_exact_n: None,
            }
        })
        .collect()
}

/// Uncertainties of the reported Fourier peaks (the first `count`, highest first).
///
/// The location's gradient follows the peak condition f·f' = 0; the magnitude's is that of
/// |F|, F = Σ_i w_i R(s_i) f(s_i) the lobe's trapezoid sum on the samples of the fit's
/// distribution (the quadrature of [`crate::fourier::Peak::force_n`]), with the frames R(s_i) held.
/// `sd` gives the 1-σ of a quantity from its gradient with respect to the globals
/// ([`Conditioning::sd`], [`super::Covariance::sd`]).
pub fn fourier_peaks(sd: impl Fn(&DVector<f64>) -> f64, fit: &FourierFit, count: usize) -> Vec<LoadUncertainty> {
    fourier_peaks_biased(sd, None, None, fit, count)
}

/// The 1-σ of a quantity from its gradient with respect to the globals.
pub type SdOf<'a> = &'a dyn Fn(&DVector<f64>) -> f64;

/// [`fourier_peaks`] with the magnitudes' first-order penalty bias ∇hᵀ b̂ when `bias` (the
/// globals' b̂, [`Conditioning::penalty_bias`]) is given, and their 1-σ by (V1) when `exact` is.
pub fn fourier_peaks_biased(
    sd: impl Fn(&DVector<f64>) -> f64,
    bias: Option<&DVector<f64>>,
    exact: Option<SdOf<'_>>,
    fit: &FourierFit,
    count: usize,
) -> Vec<LoadUncertainty> {
    let layout = &fit.layout;
    let order = layout.order();
    let g = &fit.params.globals;
    let samples = &fit.distribution;
    let (Some(first), Some(last)) = (samples.first(), samples.last()) else { return Vec::new() };
    let l = last.0;
    let h = (last.0 - first.0) / (samples.len().max(2) - 1) as f64;
    let series = crate::rod::FourierSeries {
        order,
        length_m: l,
        coefficients: g.rows(layout.model().start, layout.model_len()).iter().copied().collect(),
    };
    let col = |dir: usize, b: usize| layout.fourier_column(dir, b).expect("a Fourier layout");
    let value = |phi: &[f64], dir: usize| (0..phi.len()).map(|b| g[col(dir, b)] * phi[b]).sum::<f64>();
    let mut phi = vec![0.0; 2 * order + 1];
    let mut out = Vec::new();
    for peak in fit.peaks.iter().take(count) {
        let [p0, d1, d2] = crate::rod::FourierSeries::basis_with_derivatives(order, l, peak.s_m);
        let (fx, fy) = (value(&p0, 0), value(&p0, 1));
        let (fx1, fy1) = (value(&d1, 0), value(&d1, 1));
        let (fx2, fy2) = (value(&d2, 0), value(&d2, 1));
        // h(s) = f·f' = 0 at an interior peak; ds* = −(∂h/∂q · dq) / (∂h/∂s).
        let dh_ds = fx1 * fx1 + fx * fx2 + fy1 * fy1 + fy * fy2;
        let interior = peak.s_m > 0.0 && peak.s_m < l && dh_ds < 0.0;
        let s_sd_m = interior.then(|| {
            let mut grad = DVector::zeros(g.len());
            for b in 0..p0.len() {
                grad[col(0, b)] = -(p0[b] * fx1 + fx * d1[b]) / dh_ds;
                grad[col(1, b)] = -(p0[b] * fy1 + fy * d1[b]) / dh_ds;
            }
            sd(&grad)
        });
        let u = if peak.force_n.norm() > 0.0 { peak.force_n.normalize() } else { Vector3::zeros() };
        let mut grad = DVector::zeros(g.len());
        let (a, b) = peak.lobe_samples;
        for (i, w) in crate::fourier::lobe_weights(a, b, h) {
            series.basis(samples[i].0, &mut phi);
            // uᵀ R e_dir
            let r = &fit.frames[i];
            let (ux, uy) = (w * u.dot(&r.column(0)), w * u.dot(&r.column(1)));
            for (bb, p) in phi.iter().enumerate() {
                grad[col(0, bb)] += ux * p;
                grad[col(1, bb)] += uy * p;
            }
        }
        out.push(LoadUncertainty {
            s_m: peak.s_m,
            s_sd_m,
            magnitude_n: peak.force_n.norm(),
            magnitude_sd_n: sd(&grad),
            magnitude_bias_n: bias.map(|b| grad.dot(b)),
            magnitude_sd_exact_n: exact.map(|e| e(&grad)),
        });
    }
    out
}

/// Conditioning plus the 1-σ uncertainties of the reported loads and the resultant.
#[derive(Debug, Clone)]
pub struct FitUncertainty {
    /// Conditioning and covariance.
    pub conditioning: Conditioning,
    /// Per reported load, ordered by arc length.
    pub loads: Vec<LoadUncertainty>,
    /// 1-σ of the resultant |n0| \[N\].
    pub resultant_sd_n: Option<f64>,
    /// First-order penalty bias of |n0| \[N\] (module docs, (B2)): 0 for an unpenalised Fourier
    /// fit, None for point forces.
    pub resultant_bias_n: Option<f64>,
    /// The truncation and clamp-prior bias of |n0| against the richer candidates of
    /// [`FourierOrder::Auto`](crate::FourierOrder::Auto) \[N\] ([`crate::auto::nested_bias_n`], (B3); None outside it or without
    /// a richer candidate).
    pub resultant_model_bias_n: Option<f64>,
    /// 1-σ of |n0| by (V1), with the penalty's exact Hessian \[N\] (`resultant_sd_n` where
    /// the fit has no penalty; None for point forces).
    pub resultant_sd_exact_n: Option<f64>,
    /// 1-σ of the tension scale's φ = ln κ (`--fit-tension`, T13; None when not fitted), by the
    /// same rule as the loads' σ.
    pub tension_scale_sd: Option<f64>,
}

impl FitUncertainty {
    /// The effective number of parameters of a fit with `layout`: the hat matrix's trace when
    /// its uncertainty is known (a penalised Fourier fit has fewer than its unknowns), else the
    /// number of global unknowns.
    pub fn effective_parameters(unc: Option<&Self>, layout: &ParamLayout) -> f64 {
        unc.map_or(layout.globals_len() as f64, |u| u.conditioning.effective_parameters)
    }

    /// For a sliding-Dirac fit (None when its evaluation has no Jacobian).
    ///
    /// When the fit's residuals are correlated along the rod
    /// ([`crate::selection::CorrelatedNoise`]), the 1-σ of the loads and the resultant are the
    /// sandwich (gᵀH⁻¹ J̃ᵀ Σ J̃ H⁻¹ g)^½ with Σ that white + AR(1) model ([`CorrelatedSandwich`]),
    /// at least the white σ.
    pub fn dirac(problem: &FitProblem, fit: &crate::dirac::DiracFit) -> Option<Self> {
        Self::dirac_with(problem, fit, Numbers::Compute)
    }

    /// [`FitUncertainty::dirac`], the conditioning numbers computed or not (`numbers`).
    pub fn dirac_with(problem: &FitProblem, fit: &crate::dirac::DiracFit, numbers: Numbers) -> Option<Self> {
        let ev = &fit.report.evaluation;
        let none = FourierWeights::NONE;
        let red = reduce(problem, &fit.layout, &none, &fit.params, ev)?;
        let c = analyse_reduced(problem, &fit.layout, &none, &fit.params, &red, numbers)?;
        let sandwich = CorrelatedSandwich::of(red, ev, &c);
        let sd = |g: &DVector<f64>| sandwich.as_ref().map_or(c.sd(g), |w| w.sd(g).max(c.sd(g)));
        let mut loads = dirac_loads(sd, problem, &fit.layout, &fit.params);
        loads.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
        let resultant_sd_n = resultant_gradient(ev).map(|(_, g)| sd(&g));
        let tension_scale_sd = fit.layout.tension_scale().map(|j| sd(&unit(fit.params.globals.len(), j)));
        Some(Self { tension_scale_sd, ..Self::unpenalised(c, loads, resultant_sd_n) })
    }

    /// The uncertainty of an unpenalised fit (point forces): no penalty bias, and σ where
    /// (V1)'s exact σ would be.
    pub fn unpenalised(conditioning: Conditioning, loads: Vec<LoadUncertainty>, resultant_sd_n: Option<f64>) -> Self {
        Self {
            conditioning,
            loads,
            resultant_sd_n,
            resultant_bias_n: None,
            resultant_model_bias_n: None,
            resultant_sd_exact_n: None,
            tension_scale_sd: None,
        }
    }

    /// (σ_e² + b² + b_model²)^½ of |n0| \[N\], a bound of its RMS error: σ_e of (V1) (σ where
    /// it is not known), the penalties' bias (B2) and, under [`FourierOrder::Auto`](crate::FourierOrder::Auto), the nested bias
    /// (B3).
    pub fn resultant_sd_total_n(&self) -> Option<f64> {
        let biases = [self.resultant_bias_n, self.resultant_model_bias_n];
        self.resultant_sd_exact_n.or(self.resultant_sd_n).map(|sd| total_sd(sd, &biases))
    }

    /// For a Fourier fit, with the first `peaks` peaks (highest first) reported. Under
    /// correlated residuals (as [`FitUncertainty::dirac`]) the 1-σ of the peaks and the
    /// resultant are the sandwich with the penalised H⁻¹ as its bread, at least the white σ,
    /// and (V1)'s σ grows by the same ratio; the penalty biases are unchanged.
    pub fn fourier(problem: &FitProblem, fit: &FourierFit, peaks: usize) -> Option<Self> {
        Self::fourier_with(problem, fit, peaks, Numbers::Compute)
    }

    /// [`FitUncertainty::fourier`], the conditioning numbers computed or not (`numbers`).
    pub fn fourier_with(problem: &FitProblem, fit: &FourierFit, peaks: usize, numbers: Numbers) -> Option<Self> {
        let ev = &fit.report.evaluation;
        let red = reduce(problem, &fit.layout, &fit.weights, &fit.params, ev)?;
        let c = analyse_reduced(problem, &fit.layout, &fit.weights, &fit.params, &red, numbers)?;
        let sandwich = CorrelatedSandwich::of(red, ev, &c);
        let sd = |g: &DVector<f64>| sandwich.as_ref().map_or(c.sd(g), |w| w.sd(g).max(c.sd(g)));
        // An unpenalised fit has no penalty bias: zero, reported as such.
        let zero = DVector::zeros(fit.params.globals.len());
        let bias = c.penalty_bias.as_ref().unwrap_or(&zero);
        // (V1)'s σ, inflated by the sandwich's ratio to the white σ under correlated residuals.
        let exact_sd = |ce: &ExactCovariance, g: &DVector<f64>| {
            let white = c.sd(g);
            let ratio = sandwich.as_ref().map_or(1.0, |w| if white > 0.0 { (w.sd(g) / white).max(1.0) } else { 1.0 });
            ce.sd(g) * ratio
        };
        let exact = c.covariance_exact.as_ref().map(|ce| move |g: &DVector<f64>| exact_sd(ce, g));
        let exact_dyn = exact.as_ref().map(|f| f as SdOf<'_>);
        let mut loads = fourier_peaks_biased(sd, Some(bias), exact_dyn, fit, peaks);
        loads.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
        let grad = resultant_gradient(ev).map(|(_, g)| g);
        let resultant_sd_n = grad.as_ref().map(sd);
        let resultant_bias_n = grad.as_ref().map(|g| g.dot(bias));
        let resultant_sd_exact_n = match (&exact, &grad) {
            (Some(e), Some(g)) => Some(e(g)),
            _ => resultant_sd_n,
        };
        let tension_scale_sd = fit.layout.tension_scale().map(|j| sd(&unit(fit.params.globals.len(), j)));
        Some(Self {
            conditioning: c,
            loads,
            resultant_sd_n,
            resultant_bias_n,
            resultant_model_bias_n: None,
            resultant_sd_exact_n,
            tension_scale_sd,
        })
    }
}
