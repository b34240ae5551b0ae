//! Which loads an estimate reports: the significant lobes of a Fourier fit, and the summary
//! lines of either estimator's loads (with their 1-σ, where computed).

/// A Fourier lobe is significant when its integral is at least this many times its 1-σ.
pub const SIGNIFICANT_Z: f64 = 3.0;
/// A Fourier lobe is significant when its integral is at least this fraction of the largest.
pub const SIGNIFICANT_FRACTION: f64 = 0.05;

/// The uncertainty entry of Fourier lobe `i` (matched by its peak's arc length).
fn lobe_uncertainty<'a>(
    fit: &crate::estimate::fourier::FourierFit,
    uncertainty: Option<&'a crate::estimate::conditioning::FitUncertainty>,
    i: usize,
) -> Option<&'a crate::estimate::conditioning::LoadUncertainty> {
    let s = fit.peaks.get(i)?.s_m;
    uncertainty?.loads.iter().find(|l| (l.s_m - s).abs() <= 1e-12 * (1.0 + s.abs()))
}

/// 1-σ of the integral of Fourier lobe `i` \[N\], where computed.
pub fn lobe_sd_n(
    fit: &crate::estimate::fourier::FourierFit,
    uncertainty: Option<&crate::estimate::conditioning::FitUncertainty>,
    i: usize,
) -> Option<f64> {
    lobe_uncertainty(fit, uncertainty, i).map(|l| l.magnitude_sd_n).filter(|x| x.is_finite())
}

/// 1-σ of the location of Fourier lobe `i`'s peak \[m\], where computed.
pub fn lobe_s_sd_m(
    fit: &crate::estimate::fourier::FourierFit,
    uncertainty: Option<&crate::estimate::conditioning::FitUncertainty>,
    i: usize,
) -> Option<f64> {
    lobe_uncertainty(fit, uncertainty, i).and_then(|l| l.s_sd_m).filter(|x| x.is_finite())
}

/// The significant lobes of a Fourier fit, as indices into `fit.peaks` (highest peak first):
/// |∫f ds| ≥ [`SIGNIFICANT_Z`] × its 1-σ where that is known, and ≥ [`SIGNIFICANT_FRACTION`]
/// of the largest lobe integral. The others are noise-level ripple of the truncated series.
pub fn significant_lobes(
    fit: &crate::estimate::fourier::FourierFit,
    uncertainty: Option<&crate::estimate::conditioning::FitUncertainty>,
) -> Vec<usize> {
    let largest = fit.peaks.iter().map(|p| p.force_n.norm()).fold(0.0, f64::max);
    (0..fit.peaks.len())
        .filter(|&i| {
            let m = fit.peaks[i].force_n.norm();
            let big = m > 0.0 && m >= SIGNIFICANT_FRACTION * largest;
            let sure = lobe_sd_n(fit, uncertainty, i).is_none_or(|sd| m >= SIGNIFICANT_Z * sd);
            big && sure
        })
        .collect()
}

/// The summary lines of a Fourier fit's significant lobes, by arc length.
pub fn fourier_load_lines(
    fit: &crate::estimate::fourier::FourierFit,
    uncertainty: Option<&crate::estimate::conditioning::FitUncertainty>,
) -> Vec<crate::report::summary_text::LoadLine> {
    let mut lines: Vec<_> = significant_lobes(fit, uncertainty)
        .into_iter()
        .map(|i| crate::report::summary_text::LoadLine {
            s_m: fit.peaks[i].s_m,
            s_sd_m: lobe_s_sd_m(fit, uncertainty, i),
            magnitude_n: fit.peaks[i].force_n.norm(),
            magnitude_sd_n: lobe_sd_n(fit, uncertainty, i),
        })
        .collect();
    lines.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
    lines
}

/// The summary lines of a sliding-Dirac fit's forces, by arc length.
pub fn dirac_load_lines(
    fit: &crate::estimate::dirac::DiracFit,
    uncertainty: Option<&crate::estimate::conditioning::FitUncertainty>,
) -> Vec<crate::report::summary_text::LoadLine> {
    let mut lines: Vec<_> = fit
        .forces
        .iter()
        .map(|f| {
            let u =
                uncertainty.and_then(|u| u.loads.iter().find(|l| (l.s_m - f.s_m).abs() <= 1e-12 * (1.0 + f.s_m.abs())));
            crate::report::summary_text::LoadLine {
                s_m: f.s_m,
                s_sd_m: u.and_then(|u| u.s_sd_m).filter(|x| x.is_finite()),
                magnitude_n: f.force_n.norm(),
                magnitude_sd_n: u.map(|u| u.magnitude_sd_n).filter(|x| x.is_finite()),
            }
        })
        .collect();
    lines.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
    lines
}
