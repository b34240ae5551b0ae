//! The summary of an estimate that a person reads (printed on stderr by `rodload estimate`,
//! turned off by `--quiet`): one line per load, the RMS residual against the noise, and the
//! verdict. Plain data in, text out; the only unit conversion is m → mm for display.
//!
//! ```text
//! sliding Dirac: 1 load
//!   load 1 at 67.21 ± 0.35 mm: 4.162 ± 0.021 N
//!   RMS residual 0.1105 mm, 1.30 × the noise estimated from the data (0.0853 mm)
//!   verdict: converged; adequacy not tested
//! ```

use std::fmt::Write as _;

/// The warning printed when a fit is not consistent with the data
/// ([`crate::estimate::Adequacy::consistent`] false).
pub const INADEQUATE_WARNING: &str = "warning: the model does not explain the data: more loads, an unmodelled load \
     (gravity?), a wrong stiffness or frame";

/// One estimated load.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoadLine {
    /// Location (arc length from the clamp) \[m\].
    pub s_m: f64,
    /// 1-σ of the location \[m\], if known.
    pub s_sd_m: Option<f64>,
    /// Magnitude \[N\].
    pub magnitude_n: f64,
    /// 1-σ of the magnitude \[N\], if known.
    pub magnitude_sd_n: Option<f64>,
}

/// What the summary says.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateText<'a> {
    /// The model, as a person names it (e.g. "sliding Dirac", "Fourier N = 21").
    pub model: &'a str,
    /// The loads, by arc length.
    pub loads: &'a [LoadLine],
    /// RMS residual of the fit \[m\].
    pub rms_m: f64,
    /// Noise RMS estimated from the data, or known \[m\] (what a correct model's RMS should be).
    pub noise_rms_m: f64,
    /// Whether the noise was known (`--noise-sd-m`) rather than estimated.
    pub noise_known: bool,
    /// Whether the fit converged.
    pub converged: bool,
    /// Whether the model is adequate (residuals consistent with the noise); None: not tested.
    pub adequate: Option<bool>,
}

/// Decimals that show `sd` to two significant digits and `value` to at least three.
fn decimals(value: f64, sd: Option<f64>) -> usize {
    let digits = |x: f64, sig: i32| -> i32 {
        if x.is_finite() && x.abs() > 0.0 { sig - 1 - x.abs().log10().floor() as i32 } else { 0 }
    };
    let from_value = digits(value, 3);
    let from_sd = sd.filter(|s| s.is_finite() && *s > 0.0).map_or(from_value.max(digits(value, 4)), |s| digits(s, 2));
    from_value.max(from_sd).clamp(0, 12) as usize
}

/// `value ± sd` with matching decimals (`value` alone when `sd` is unknown).
pub fn plus_minus(value: f64, sd: Option<f64>) -> String {
    let d = decimals(value, sd);
    match sd.filter(|s| s.is_finite()) {
        Some(s) => format!("{value:.d$} ± {s:.d$}"),
        None => format!("{value:.d$}"),
    }
}

/// The summary text (ends with a newline).
pub fn estimate_text(e: &EstimateText) -> String {
    let mut s = String::new();
    let n = e.loads.len();
    let _ = writeln!(s, "{}: {n} load{}", e.model, if n == 1 { "" } else { "s" });
    for (k, l) in e.loads.iter().enumerate() {
        let _ = writeln!(
            s,
            "  load {} at {} mm: {} N",
            k + 1,
            plus_minus(l.s_m * 1e3, l.s_sd_m.map(|x| x * 1e3)),
            plus_minus(l.magnitude_n, l.magnitude_sd_n)
        );
    }
    if e.noise_rms_m > 0.0 && e.noise_rms_m.is_finite() {
        let _ = writeln!(
            s,
            "  RMS residual {:.4} mm, {:.2} × the noise {} ({:.4} mm)",
            e.rms_m * 1e3,
            e.rms_m / e.noise_rms_m,
            if e.noise_known { "known (--noise-sd-m)" } else { "estimated from the data" },
            e.noise_rms_m * 1e3
        );
    } else {
        let _ = writeln!(s, "  RMS residual {:.3e} mm; the data show no noise to compare it with", e.rms_m * 1e3);
    }
    let converged = if e.converged { "converged" } else { "did NOT converge (see the error below)" };
    let adequate = match e.adequate {
        Some(true) => "adequate (the residuals are consistent with the noise)",
        Some(false) => "NOT adequate (the residuals exceed the noise: another load or model is needed)",
        None => "adequacy not tested",
    };
    let _ = writeln!(s, "  verdict: {converged}; {adequate}");
    s
}

/// Notes on the input before the fit: the rows dropped as outliers (0-based indices, printed
/// as data rows from 1) and the arc covered when the tip is missing (empty when neither).
pub fn observed_note(dropped: &[usize], covered_m: Option<f64>, length_m: f64) -> String {
    let mut s = String::new();
    if !dropped.is_empty() {
        let rows: Vec<String> = dropped.iter().map(|r| (r + 1).to_string()).collect();
        let _ = writeln!(
            s,
            "note: {} outlier{} dropped (data row{} {}): far from the curve through their neighbours (JSON `observed.dropped_rows`)",
            dropped.len(),
            if dropped.len() == 1 { "" } else { "s" },
            if dropped.len() == 1 { "" } else { "s" },
            rows.join(", ")
        );
    }
    if let Some(c) = covered_m {
        let _ = writeln!(
            s,
            "note: the points cover {:.1} mm of the {:.1} mm rod ({:.1}%): the tip is taken as missing, the points spread over the arc they cover",
            c * 1e3,
            length_m * 1e3,
            100.0 * c / length_m
        );
    }
    s
}

/// The note on loads whose magnitude is within `z` of its 1-σ of zero (the shape does not
/// determine them; within a tenth of `length_m` of the clamp such a force trades against the
/// base pose); empty when there are none.
pub fn undetermined_note(loads: &[LoadLine], z: f64, length_m: f64) -> String {
    let mut s = String::new();
    for (k, l) in loads.iter().enumerate() {
        if let Some(sd) = l.magnitude_sd_n.filter(|sd| l.magnitude_n < z * sd) {
            let _ = writeln!(
                s,
                "  note: load {} ({} N at {:.1} mm) is within {z:.1} σ of zero: the shape does not determine it{}",
                k + 1,
                plus_minus(l.magnitude_n, Some(sd)),
                l.s_m * 1e3,
                if l.s_m < 0.1 * length_m { " (near the clamp a force trades against the base pose)" } else { "" }
            );
        }
    }
    s
}

/// The note on residuals correlated along the rod (`rms_m` and `length_m` of the correlated
/// part, in metres).
pub fn correlated_note(rms_m: f64, length_m: f64) -> String {
    format!(
        "  the residuals are correlated along the rod (about {:.4} mm RMS over {:.1} mm): a smooth measurement error or an unmodelled load; each force was tested against it\n",
        rms_m * 1e3,
        length_m * 1e3
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn digits_follow_the_uncertainty() {
        assert_eq!(plus_minus(67.2134, Some(0.3512)), "67.21 ± 0.35");
        assert_eq!(plus_minus(4.16234, Some(0.0213)), "4.162 ± 0.021");
        // A 5 mN load is not rounded to 0.01 N.
        assert_eq!(plus_minus(0.0050123, Some(0.00031)), "0.00501 ± 0.00031");
        assert_eq!(plus_minus(0.0050123, None), "0.005012");
        assert_eq!(plus_minus(0.0, None), "0");
        assert_eq!(plus_minus(12.0, Some(f64::NAN)), "12.00");
    }

    /// A load within z σ of zero gets the note, one beyond it none; the clamp remark only
    /// within a tenth of the rod.
    #[test]
    fn undetermined_loads_are_named() {
        let line = |s_m: f64, m: f64, sd: f64| LoadLine { s_m, s_sd_m: None, magnitude_n: m, magnitude_sd_n: Some(sd) };
        let t = undetermined_note(&[line(0.01, 34.4, 19.2), line(0.1, 1.0, 0.1), line(0.15, 0.7, 33.8)], 2.576, 0.2);
        assert_eq!(t.lines().count(), 2, "{t}");
        assert!(t.contains("load 1 (34.4 ± 19.2 N at 10.0 mm)") && t.contains("trades against the base pose"), "{t}");
        assert!(t.contains("load 3") && !t.contains("load 2"), "{t}");
        assert_eq!(t.lines().filter(|l| l.contains("clamp")).count(), 1, "{t}");
    }

    #[test]
    fn one_line_per_load_and_the_verdict() {
        let loads = [
            LoadLine { s_m: 0.0672, s_sd_m: Some(3.5e-4), magnitude_n: 4.162, magnitude_sd_n: Some(0.021) },
            LoadLine { s_m: 0.15, s_sd_m: None, magnitude_n: 0.005, magnitude_sd_n: Some(0.0003) },
        ];
        let t = estimate_text(&EstimateText {
            model: "sliding Dirac",
            loads: &loads,
            rms_m: 1.1e-4,
            noise_rms_m: 8.5e-5,
            noise_known: false,
            converged: true,
            adequate: Some(false),
        });
        assert!(t.starts_with("sliding Dirac: 2 loads\n"), "{t}");
        assert!(t.contains("load 1 at 67.20 ± 0.35 mm: 4.162 ± 0.021 N"), "{t}");
        assert!(t.contains("load 2 at 150.0 mm: 0.00500 ± 0.00030 N"), "{t}");
        assert!(t.contains("1.29 × the noise"), "{t}");
        assert!(t.contains("verdict: converged; NOT adequate"), "{t}");
    }
}
