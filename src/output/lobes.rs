//! The summary lines of either estimator's loads (with their 1-σ, where computed); which loads
//! are reported is the estimator's rule ([`crate::estimate::Load`]).

use crate::estimate::{Load, dirac_loads, fourier_loads};
pub use crate::estimate::{SIGNIFICANT_FRACTION, SIGNIFICANT_Z, lobe_s_sd_m, lobe_sd_n, significant_lobes};
use crate::report::summary_text::LoadLine;

fn line(l: &Load) -> LoadLine {
    LoadLine { s_m: l.s_m, s_sd_m: l.s_sd_m, magnitude_n: l.magnitude_n, magnitude_sd_n: l.magnitude_sd_n }
}

/// The summary lines of a Fourier fit's significant lobes, by arc length.
pub fn fourier_load_lines(
    fit: &crate::estimate::FourierFit,
    uncertainty: Option<&crate::estimate::FitUncertainty>,
) -> Vec<LoadLine> {
    fourier_loads(fit, uncertainty).iter().map(line).collect()
}

/// The summary lines of a sliding-Dirac fit's forces, by arc length.
pub fn dirac_load_lines(
    fit: &crate::estimate::DiracFit,
    uncertainty: Option<&crate::estimate::FitUncertainty>,
) -> Vec<LoadLine> {
    dirac_loads(fit, uncertainty).iter().map(line).collect()
}
