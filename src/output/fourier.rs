//! The JSON of a Fourier estimate: its significant lobes, every lobe, the distribution and the
//! coefficients.

use serde::Serialize;

use super::estimate::{
    ConditioningJson, EstimateBaseJson, ExternalBaseJson, FitHeaderJson, TendonEstimateJson, conditioning_json,
    fitted_base_json, tendons_json,
};
use super::lobes::{SIGNIFICANT_FRACTION, SIGNIFICANT_Z, lobe_sd_n, significant_lobes};
use super::{ForceJson, V3, arr};

#[derive(Serialize)]
struct PeakJson {
    /// Location of the peak of |f| \[m\].
    s_m: f64,
    /// ∫ f ds over the peak's lobe, global \[N\].
    force_n: V3,
    magnitude_n: f64,
    /// |f| at the peak [N/m].
    peak_n_per_m: f64,
    lobe_start_m: f64,
    lobe_end_m: f64,
    /// 1-σ of the lobe integral \[N\] (null where not computed).
    magnitude_sd_n: Option<f64>,
}

#[derive(Serialize)]
struct SampleJson {
    s_m: f64,
    /// f(s) in the global frame [N/m].
    f_n_per_m: V3,
}

#[derive(Serialize)]
struct FourierJson<'a> {
    #[serde(flatten)]
    header: FitHeaderJson,
    roughness_tau: f64,
    roughness_weight: f64,
    sparsity_rho: f64,
    sparsity_weight: f64,
    sparsity_epsilon_n_per_m: f64,
    /// Lobes below this significance (integral / its 1-σ) were pruned and the fit repeated.
    prune_z: f64,
    /// How many.
    pruned_lobes: usize,
    clamp_weight: f64,
    keep_out_m: f64,
    /// The significant lobes (see [`significant_lobes`]), highest peak first.
    loads: Vec<PeakJson>,
    /// The rule that selects `loads` from `lobes`.
    loads_rule: String,
    /// Every lobe of |f|, highest peak first, with its integral.
    lobes: Vec<PeakJson>,
    resultant: ForceJson,
    base: EstimateBaseJson,
    /// The known tendons and their pulls on the base (absent without tendons; issue 28).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    tendons: Vec<TendonEstimateJson>,
    /// The base wrench less the tendons' pulls (absent without tendons).
    #[serde(skip_serializing_if = "Option::is_none")]
    external_base: Option<ExternalBaseJson>,
    /// The fitted tension scale (`--fit-tension`; absent without; no per-load correlations).
    #[serde(skip_serializing_if = "Option::is_none")]
    tension_scale: Option<super::estimate::TensionScaleJson>,
    /// Absent only from the lean text of [`FourierSummary::lean`].
    #[serde(skip_serializing_if = "Option::is_none")]
    distribution: Option<Vec<SampleJson>>,
    /// The 4N + 2 coefficients in the order of eq. (9) [N/m].
    coefficients: Vec<f64>,
    conditioning: Option<ConditioningJson>,
    /// n(s), m(s) and the bending stress of the fitted rod (`output::profile`).
    #[serde(skip_serializing_if = "Option::is_none")]
    profile: Option<super::profile::ProfileJson<'a>>,
}

/// What a Fourier estimate reports, gathered by the caller.
pub struct FourierSummary<'a> {
    /// The problem it was fitted to.
    pub problem: &'a crate::estimate::FitProblem,
    /// The chosen candidate: its penalty, fit (with its weights), uncertainty, adequacy.
    pub chosen: &'a crate::estimate::FourierCandidate,
    /// How it was chosen, if it was.
    pub selection: Option<&'a crate::estimate::Selection>,
    /// Estimated noise RMS \[m\].
    pub noise_rms_m: f64,
    /// Wall time \[s\].
    pub elapsed_s: f64,
    /// The fitted rod's internal loads, if computed.
    pub profile: Option<&'a super::Profile>,
    /// The step count and discretisation error of the fit.
    pub integration: Option<&'a crate::estimate::StepReport>,
    /// Leave out the sampled distribution (the lean text the Python bindings read their
    /// attributes from; the CLI's JSON always has it).
    pub lean: bool,
}

/// The JSON text of a Fourier estimate.
pub fn fourier_json(e: &FourierSummary) -> Result<String, serde_json::Error> {
    let c = e.chosen;
    let (fit, problem, penalty, uncertainty) = (&c.fit, e.problem, c.penalty, c.uncertainty.as_ref());
    let weights = &fit.weights;
    let (noise_rms_m, converged, elapsed_s, adequacy) =
        (e.noise_rms_m, c.candidate.converged, e.elapsed_s, Some(c.adequacy));
    let ev = &fit.report.evaluation;
    let significant = significant_lobes(fit, uncertainty);
    let sd_of = |i: usize| lobe_sd_n(fit, uncertainty, i);
    let peak_json = |i: usize| {
        let p = &fit.peaks[i];
        PeakJson {
            s_m: p.s_m,
            force_n: arr(&p.force_n),
            magnitude_n: p.force_n.norm(),
            peak_n_per_m: p.peak_n_per_m,
            lobe_start_m: p.lobe_m.0,
            lobe_end_m: p.lobe_m.1,
            magnitude_sd_n: sd_of(i),
        }
    };
    let keep: Vec<f64> = significant.iter().map(|&i| fit.peaks[i].s_m).collect();
    let mut header =
        FitHeaderJson::new("fourier", fit.layout.order(), &fit.report, converged, elapsed_s, noise_rms_m, adequacy);
    header.selection = e.selection.cloned();
    header.observed = Some(super::estimate::ObservedJson::of(problem));
    header.integration = e.integration.copied();
    let doc = FourierJson {
        header,
        roughness_tau: penalty.tau,
        roughness_weight: weights.roughness,
        sparsity_rho: penalty.rho,
        sparsity_weight: weights.sparsity,
        sparsity_epsilon_n_per_m: weights.sparsity_epsilon_n_per_m,
        prune_z: penalty.prune_z,
        pruned_lobes: fit.pruned_lobes,
        clamp_weight: weights.clamp,
        keep_out_m: problem.keep_out_m,
        loads: significant.iter().map(|&i| peak_json(i)).collect(),
        loads_rule: format!(
            "the lobes whose integral |∫f ds| is at least {SIGNIFICANT_Z} times its 1-σ (`magnitude_sd_exact_n` of \
             `conditioning.loads` where computed, else `magnitude_sd_n`; a lobe without a 1-σ is not a load) and at \
             least {:.0}% of the largest lobe's; every lobe is under `lobes`",
            100.0 * SIGNIFICANT_FRACTION
        ),
        lobes: (0..fit.peaks.len()).map(peak_json).collect(),
        resultant: ForceJson { force_n: arr(&fit.resultant_n), magnitude_n: fit.resultant_n.norm() },
        base: fitted_base_json(problem, &fit.layout, &fit.params.globals, ev),
        tendons: tendons_json(problem, &fit.layout, &fit.params.globals, ev).0,
        external_base: tendons_json(problem, &fit.layout, &fit.params.globals, ev).1,
        tension_scale: super::estimate::tension_scale_json(problem, &fit.layout, &fit.params, ev, uncertainty),
        distribution: (!e.lean)
            .then(|| fit.distribution.iter().map(|(s, f)| SampleJson { s_m: *s, f_n_per_m: arr(f) }).collect()),
        coefficients: fit
            .params
            .globals
            .rows(fit.layout.model().start, fit.layout.model_len())
            .iter()
            .copied()
            .collect(),
        conditioning: conditioning_json(uncertainty, Some(&keep)),
        profile: e.profile.map(super::Profile::json),
    };
    serde_json::to_string_pretty(&doc)
}
