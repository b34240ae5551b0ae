//! The loads an estimate reports, with their 1-σ: every point force of a sliding-Dirac fit, and
//! the significant lobes of a Fourier fit (the others are noise-level ripple of the truncated
//! series).

use nalgebra::Vector3;

use super::conditioning::{FitUncertainty, LoadUncertainty};
use super::dirac::DiracFit;
use super::fourier::FourierFit;

/// A Fourier lobe is significant when its integral is at least this many times its 1-σ.
pub const SIGNIFICANT_Z: f64 = 3.0;
/// A Fourier lobe is significant when its integral is at least this fraction of the largest.
pub const SIGNIFICANT_FRACTION: f64 = 0.05;

/// One reported load: a point force, or a Fourier lobe's integral placed at its peak.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Load {
    /// Location: arc length from the clamp \[m\] (a lobe: its peak).
    pub s_m: f64,
    /// 1-σ of the location \[m\], where computed.
    pub s_sd_m: Option<f64>,
    /// Force in the global frame \[N\] (a lobe: ∫ f ds over it).
    pub force_n: Vector3<f64>,
    /// |force| \[N\].
    pub magnitude_n: f64,
    /// 1-σ of the magnitude \[N\], where computed.
    pub magnitude_sd_n: Option<f64>,
    /// A Fourier lobe's extent \[m\]; None for a point force.
    pub lobe_m: Option<(f64, f64)>,
}

/// The uncertainty entry of the load at `s_m` (matched by arc length).
fn uncertainty_at(uncertainty: Option<&FitUncertainty>, s_m: f64) -> Option<&LoadUncertainty> {
    uncertainty?.loads.iter().find(|l| (l.s_m - s_m).abs() <= 1e-12 * (1.0 + s_m.abs()))
}

/// 1-σ of the integral of Fourier lobe `i` \[N\], where computed.
pub fn lobe_sd_n(fit: &FourierFit, uncertainty: Option<&FitUncertainty>, i: usize) -> Option<f64> {
    uncertainty_at(uncertainty, fit.peaks.get(i)?.s_m).map(|l| l.magnitude_sd_n).filter(|x| x.is_finite())
}

/// 1-σ of the location of Fourier lobe `i`'s peak \[m\], where computed.
pub fn lobe_s_sd_m(fit: &FourierFit, uncertainty: Option<&FitUncertainty>, i: usize) -> Option<f64> {
    uncertainty_at(uncertainty, fit.peaks.get(i)?.s_m).and_then(|l| l.s_sd_m).filter(|x| x.is_finite())
}

/// The 1-σ that decides whether Fourier lobe `i` is a load \[N\]: the one with the penalty's
/// exact Hessian ((V1) of [`crate::conditioning`]; the Gauss–Newton sandwich understates the
/// variance of a sparse fit) where computed, else the Gauss–Newton one; None where neither is.
pub fn lobe_significance_sd_n(fit: &FourierFit, uncertainty: Option<&FitUncertainty>, i: usize) -> Option<f64> {
    let u = uncertainty_at(uncertainty, fit.peaks.get(i)?.s_m)?;
    u.magnitude_sd_exact_n.filter(|x| x.is_finite()).or(Some(u.magnitude_sd_n).filter(|x| x.is_finite()))
}

/// The significant lobes of a Fourier fit, as indices into `fit.peaks` (highest peak first):
/// |∫f ds| ≥ [`SIGNIFICANT_Z`] × its 1-σ ([`lobe_significance_sd_n`]), and ≥
/// [`SIGNIFICANT_FRACTION`] of the largest lobe integral. A lobe without a 1-σ is not a load
/// (issue 26: an unloaded rod listed noise-level lobes with `magnitude_sd_n: null`).
pub fn significant_lobes(fit: &FourierFit, uncertainty: Option<&FitUncertainty>) -> Vec<usize> {
    let largest = fit.peaks.iter().map(|p| p.force_n.norm()).fold(0.0, f64::max);
    (0..fit.peaks.len())
        .filter(|&i| {
            let m = fit.peaks[i].force_n.norm();
            let big = m > 0.0 && m >= SIGNIFICANT_FRACTION * largest;
            let sure = lobe_significance_sd_n(fit, uncertainty, i).is_some_and(|sd| m >= SIGNIFICANT_Z * sd);
            big && sure
        })
        .collect()
}

/// The significant lobes of a Fourier fit as loads, ordered by arc length.
pub fn fourier_loads(fit: &FourierFit, uncertainty: Option<&FitUncertainty>) -> Vec<Load> {
    let mut loads: Vec<Load> = significant_lobes(fit, uncertainty)
        .into_iter()
        .map(|i| {
            let p = &fit.peaks[i];
            Load {
                s_m: p.s_m,
                s_sd_m: lobe_s_sd_m(fit, uncertainty, i),
                force_n: p.force_n,
                magnitude_n: p.force_n.norm(),
                magnitude_sd_n: lobe_sd_n(fit, uncertainty, i),
                lobe_m: Some(p.lobe_m),
            }
        })
        .collect();
    loads.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
    loads
}

/// The point forces of a sliding-Dirac fit as loads, ordered by arc length.
pub fn dirac_loads(fit: &DiracFit, uncertainty: Option<&FitUncertainty>) -> Vec<Load> {
    let mut loads: Vec<Load> = fit
        .forces
        .iter()
        .map(|f| {
            let u = uncertainty_at(uncertainty, f.s_m);
            Load {
                s_m: f.s_m,
                s_sd_m: u.and_then(|u| u.s_sd_m).filter(|x| x.is_finite()),
                force_n: f.force_n,
                magnitude_n: f.force_n.norm(),
                magnitude_sd_n: u.map(|u| u.magnitude_sd_n).filter(|x| x.is_finite()),
                lobe_m: None,
            }
        })
        .collect();
    loads.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
    loads
}
