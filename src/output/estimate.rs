//! The JSON of a sliding-Dirac estimate, and the parts every estimate's JSON shares (the fit
//! header, `conditioning`, the fitted base).

use nalgebra::Vector3;
use serde::Serialize;

use super::{ForceJson, V3, arr};

#[derive(Serialize)]
struct EstimatedLoadJson {
    s_m: f64,
    force_n: V3,
    magnitude_n: f64,
    /// (c_x, c_y, 0) in the material frame R(σ) \[N\] (Rᵀ a d for a directed force).
    local_force_n: V3,
    /// The signed magnitude a along the known direction d, F = a d \[N\] (`--direction`
    /// only).
    #[serde(skip_serializing_if = "Option::is_none")]
    along_n: Option<f64>,
    /// Whether |F| is at the bound `--max-force-n` (its magnitude held there; `--max-force-n`
    /// only).
    #[serde(skip_serializing_if = "Option::is_none")]
    at_bound: Option<bool>,
}

#[derive(Serialize)]
pub(super) struct EstimateBaseJson {
    position_m: V3,
    euler_xyz_rad: V3,
    force_n: V3,
    moment_nm: V3,
}

/// One known tendon of an estimate's `tendons` (issue 28): its routing and tension, and its pull
/// on the fitted rod's base (−τ t(0) at R r(0), from the fitted base state).
#[derive(Serialize)]
pub(super) struct TendonEstimateJson {
    #[serde(flatten)]
    routing: RoutingJson,
    /// The tension \[N\]: the file's, or κ × the command under `--fit-tension`.
    tension_n: f64,
    /// Under `--fit-tension`: the command, the file's `tension_n` \[N\] (absent otherwise).
    #[serde(skip_serializing_if = "Option::is_none")]
    command_n: Option<f64>,
    /// Capstan μ (T10).
    friction: f64,
    end_s_m: f64,
    /// Its part of the base force n(0) \[N\].
    base_force_n: V3,
    /// Its part of the base moment m(0) about p(0) [N·m].
    base_moment_nm: V3,
}

/// A tendon's routing in the JSON outputs: `offset_m`, `angle_deg`, `angle_rate_deg_per_m` of a
/// helix, or `route`, the rows [s_m, x_m, y_m] of a table (material frame).
#[derive(Serialize)]
pub(super) struct RoutingJson {
    #[serde(skip_serializing_if = "Option::is_none")]
    offset_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    angle_deg: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    angle_rate_deg_per_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    route: Option<Vec<[f64; 3]>>,
}

impl RoutingJson {
    pub(super) fn of(t: &crate::rod::Tendon) -> Self {
        match &t.table {
            Some(table) => {
                Self { offset_m: None, angle_deg: None, angle_rate_deg_per_m: None, route: Some(table.rows().to_vec()) }
            }
            None => Self {
                offset_m: Some(t.offset_m),
                angle_deg: Some(t.angle_rad.to_degrees()),
                angle_rate_deg_per_m: Some(t.angle_rate_rad_per_m.to_degrees()),
                route: None,
            },
        }
    }
}

/// The base wrench without the tendons' pulls: what the external loads carry into the clamp
/// (n(0) = external + Σ tendons, the same for m(0) about p(0)).
#[derive(Serialize)]
pub(super) struct ExternalBaseJson {
    force_n: V3,
    moment_nm: V3,
}

/// `tendons` and `external_base` of an estimate's JSON (both absent without tendons).
pub(super) fn tendons_json(
    problem: &crate::estimate::FitProblem,
    layout: &crate::estimate::ParamLayout,
    globals: &nalgebra::DVector<f64>,
    ev: &crate::estimate::Evaluation,
) -> (Vec<TendonEstimateJson>, Option<ExternalBaseJson>) {
    if problem.known.tendons().is_empty() {
        return (Vec::new(), None);
    }
    // The fitted tensions (κ × command under `--fit-tension`), whose pulls the fit balanced.
    let tendons = problem.tendons(layout, globals);
    let commands = problem.known.tendons();
    let fitted = layout.tension_scale().is_some();
    let st0 = crate::rod::RodState::from_y(0.0, &problem.initial_state(layout, globals, &ev.z));
    let (mut f, mut m) = (st0.n_n, st0.m_nm);
    let each = tendons
        .iter()
        .zip(commands)
        .map(|(t, command)| {
            let (ft, mt) = crate::rod::tendon::pull_at(&problem.rod, t, &st0);
            f -= ft;
            m -= mt;
            TendonEstimateJson {
                routing: RoutingJson::of(t),
                tension_n: t.tension_n,
                command_n: fitted.then_some(command.tension_n),
                friction: t.friction,
                end_s_m: t.end_s_m,
                base_force_n: arr(&ft),
                base_moment_nm: arr(&mt),
            }
        })
        .collect();
    (each, Some(ExternalBaseJson { force_n: arr(&f), moment_nm: arr(&m) }))
}

/// `tension_scale` of an estimate's JSON (`--fit-tension`; absent without): κ, its 1-σ and its
/// correlations (`estimate::conditioning::tension_scale`).
#[derive(Serialize)]
pub(super) struct TensionScaleJson {
    /// κ: the fitted tensions are κ × the command (each tendon's `command_n`).
    value: f64,
    /// 1-σ of κ (null without the fit's uncertainty).
    sd: Option<f64>,
    correlation: TensionCorrelationJson,
}

/// κ's correlations: with the base force |n(0)| and, per point force as `loads` lists them, with
/// its location, magnitude and local components.
#[derive(Serialize)]
pub(super) struct TensionCorrelationJson {
    base_force: Option<f64>,
    loads: Vec<crate::estimate::conditioning::LoadCorrelation>,
}

/// The `tension_scale` of a fit (None unless it fits one).
pub(super) fn tension_scale_json(
    problem: &crate::estimate::FitProblem,
    layout: &crate::estimate::ParamLayout,
    params: &crate::estimate::problem::FitParams,
    ev: &crate::estimate::Evaluation,
    unc: Option<&crate::estimate::FitUncertainty>,
) -> Option<TensionScaleJson> {
    let t = crate::estimate::conditioning::tension_scale(problem, layout, params, ev, unc)?;
    Some(TensionScaleJson {
        value: t.value,
        sd: t.sd,
        correlation: TensionCorrelationJson { base_force: t.base_force, loads: t.loads },
    })
}

/// The keys every estimate starts with.
#[derive(Serialize)]
pub(super) struct FitHeaderJson {
    model: &'static str,
    terms: usize,
    rms_m: f64,
    converged: bool,
    termination: crate::estimate::Termination,
    iterations: usize,
    evaluations: usize,
    elapsed_s: f64,
    /// |c| of eq. (5) at the solution (moments / L) \[N\].
    constraint_residual_n: f64,
    /// Noise level estimated from the data: expected RMS of a correct model \[m\].
    noise_rms_m: f64,
    points: usize,
    /// Whether the fit explains the data (`estimate::selection::Adequacy`).
    adequacy: Option<crate::estimate::Adequacy>,
    /// How the model was chosen (`--model auto`, `--terms auto`): `estimate::auto::Selection`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) selection: Option<crate::estimate::Selection>,
    /// What of the input the fit used: the rows dropped as outliers, the arc covered.
    pub(super) observed: Option<ObservedJson>,
    /// The fit's RK4 step count and discretisation error (`estimate::steps`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub(super) integration: Option<crate::estimate::StepReport>,
}

/// `observed` of an estimate's JSON (`estimate::observed::ObservedPoints`).
#[derive(Serialize)]
pub(super) struct ObservedJson {
    /// Rows of the points file read.
    points_read: usize,
    /// Data rows (1 = the first row after the header) dropped as outliers.
    dropped_rows: Vec<usize>,
    /// The arc the points cover \[m\]: the rod length unless the tip (or, with measured arc
    /// lengths, the base) is missing.
    covered_arc_m: f64,
    /// `covered_arc_m` / L.
    covered_fraction: f64,
    /// The plane assumed for points given with two coordinates: `xz` (y = 0) or `yz`
    /// (x = 0); null for three.
    plane: Option<&'static str>,
    /// Whether the fit weighted the points by their `sigma_m` column
    /// (`estimate::observed::ObservedPoints::weights`).
    weighted: bool,
    /// Where the points' nominal arc lengths came from: `measured` (their `s_m` column),
    /// `chords` (unevenly spaced points) or `even` (even slots over the covered arc).
    arc_lengths: &'static str,
    /// The arc length of the first point \[m\]: 0 unless measured (`s_m`).
    first_s_m: f64,
    /// The known noise per coordinate (`--noise-sd-m`) \[m\], which the tests and σ used in
    /// place of the estimate; absent when the noise was estimated from the points.
    #[serde(skip_serializing_if = "Option::is_none")]
    noise_sd_known_m: Option<f64>,
}

impl ObservedJson {
    /// The summary of `problem`'s observed points.
    pub(super) fn of(problem: &crate::estimate::FitProblem) -> Self {
        let o = &problem.observed;
        let l = problem.rod.length_m;
        let (end, first) = o.arc_range_m(l);
        let covered = end - first;
        let arc_lengths = if o.given_s_m().is_some() {
            "measured"
        } else if o.is_uneven() {
            "chords"
        } else {
            "even"
        };
        Self {
            points_read: o.len() + o.dropped().len(),
            dropped_rows: o.dropped().iter().map(|r| r + 1).collect(),
            covered_arc_m: covered,
            covered_fraction: covered / l,
            plane: o.plane_assumed().map(|p| p.name()),
            weighted: o.sigma_m().is_some(),
            arc_lengths,
            first_s_m: first,
            noise_sd_known_m: o.known_noise_sd_m(),
        }
    }
}

/// `noise_correlation` of a point-force estimate's JSON (`estimate::selection::CorrelatedNoise`
/// of the selected fit's residuals).
#[derive(Serialize)]
struct NoiseCorrelationJson {
    /// Whether the residuals are correlated along the rod (lag-1 test at 1 %).
    detected: bool,
    /// √(N) × the lag-1 autocorrelation (the larger of the two normal components).
    lag1_z: f64,
    /// RMS of the white part per point \[m\].
    white_rms_m: f64,
    /// RMS of the correlated part per point \[m\].
    correlated_rms_m: f64,
    /// Its correlation between neighbouring points.
    rho: f64,
    /// Its correlation length, −h / ln ρ \[m\] (0 when white).
    correlation_length_m: f64,
}

impl FitHeaderJson {
    pub(super) fn new(
        model: &'static str,
        terms: usize,
        report: &crate::estimate::FitReport,
        converged: bool,
        elapsed_s: f64,
        noise_rms_m: f64,
        adequacy: Option<crate::estimate::Adequacy>,
    ) -> Self {
        let ev = &report.evaluation;
        Self {
            model,
            terms,
            rms_m: ev.rms_m(),
            converged,
            termination: report.termination,
            iterations: report.iterations,
            evaluations: report.evaluations,
            elapsed_s,
            constraint_residual_n: ev.constraint_n,
            noise_rms_m,
            points: ev.residuals.len(),
            adequacy,
            selection: None,
            observed: None,
            integration: None,
        }
    }
}

#[derive(Serialize)]
struct LoadUncertaintyJson {
    s_m: f64,
    /// 1-σ of the location \[m\] (null where first-order propagation does not apply).
    s_sd_m: Option<f64>,
    magnitude_n: f64,
    magnitude_sd_n: f64,
    /// First-order penalty bias of the magnitude \[N\] (Fourier only).
    #[serde(skip_serializing_if = "Option::is_none")]
    magnitude_bias_n: Option<f64>,
    /// 1-σ with the penalty's exact Hessian \[N\] (penalised Fourier fits only).
    #[serde(skip_serializing_if = "Option::is_none")]
    magnitude_sd_exact_n: Option<f64>,
    /// (σ² + bias²)^½ \[N\] (Fourier only).
    #[serde(skip_serializing_if = "Option::is_none")]
    magnitude_sd_total_n: Option<f64>,
}

/// `conditioning` of an estimate's JSON (see `estimate::conditioning`).
#[derive(Serialize)]
pub(super) struct ConditioningJson {
    /// Singular values of the reduced Jacobian with unit-norm columns, largest first.
    singular_values: Vec<f64>,
    /// s_max / s_min, capped at 1/ε (numerically singular).
    condition_number: f64,
    /// The same with the Fourier penalty rows.
    condition_number_regularized: f64,
    rank: usize,
    rank_tolerance: f64,
    parameters: usize,
    /// Trace of the hat matrix.
    effective_parameters: f64,
    /// Noise sd per coordinate estimated from the residuals \[m\].
    noise_sd_m: f64,
    /// Generalised cross-validation score \[m²\].
    gcv_m2: f64,
    /// Gauss–Newton 1-σ uncertainties of the reported loads, by arc length.
    loads: Vec<LoadUncertaintyJson>,
    /// 1-σ of the resultant (base force) magnitude \[N\].
    resultant_sd_n: Option<f64>,
    /// First-order bias of the resultant from the Fourier penalties \[N\] (Fourier only;
    /// `estimate::conditioning`, (B2)).
    #[serde(skip_serializing_if = "Option::is_none")]
    resultant_bias_n: Option<f64>,
    /// The truncation and clamp-prior bias against the richer candidates of `--terms auto`
    /// \[N\] (`estimate::auto::nested_bias_n`, (B3)).
    #[serde(skip_serializing_if = "Option::is_none")]
    resultant_model_bias_n: Option<f64>,
    /// (resultant_sd_exact_n² + resultant_bias_n² + resultant_model_bias_n²)^½, a bound of
    /// the RMS error \[N\] (Fourier only).
    #[serde(skip_serializing_if = "Option::is_none")]
    resultant_sd_total_n: Option<f64>,
    /// 1-σ with the penalty's exact Hessian in the sandwich \[N\] (Fourier only;
    /// `estimate::conditioning`, (V1)).
    #[serde(skip_serializing_if = "Option::is_none")]
    resultant_sd_exact_n: Option<f64>,
}

/// `conditioning` of the JSON; with `keep`, only the loads at those arc lengths.
pub(super) fn conditioning_json(
    u: Option<&crate::estimate::FitUncertainty>,
    keep: Option<&[f64]>,
) -> Option<ConditioningJson> {
    let u = u?;
    let kept = |s: f64| keep.is_none_or(|k| k.iter().any(|&x| (x - s).abs() <= 1e-12 * (1.0 + s.abs())));
    let c = &u.conditioning;
    Some(ConditioningJson {
        singular_values: c.singular_values.clone(),
        condition_number: c.condition_number,
        condition_number_regularized: c.condition_number_regularized,
        rank: c.rank,
        rank_tolerance: c.rank_tolerance,
        parameters: c.parameters,
        effective_parameters: c.effective_parameters,
        noise_sd_m: c.noise_sd_m,
        gcv_m2: c.gcv_m2,
        loads: u
            .loads
            .iter()
            .filter(|l| kept(l.s_m))
            .map(|l| LoadUncertaintyJson {
                s_m: l.s_m,
                s_sd_m: l.s_sd_m,
                magnitude_n: l.magnitude_n,
                magnitude_sd_n: l.magnitude_sd_n,
                magnitude_bias_n: l.magnitude_bias_n,
                magnitude_sd_exact_n: l.magnitude_sd_exact_n,
                magnitude_sd_total_n: l.magnitude_bias_n.map(|_| l.magnitude_sd_total_n()),
            })
            .collect(),
        resultant_sd_n: u.resultant_sd_n,
        resultant_bias_n: u.resultant_bias_n,
        resultant_model_bias_n: u.resultant_model_bias_n,
        resultant_sd_total_n: u.resultant_bias_n.and(u.resultant_sd_total_n()),
        resultant_sd_exact_n: u.resultant_sd_exact_n,
    })
}

#[derive(Serialize)]
struct EstimateJson<'a> {
    #[serde(flatten)]
    header: FitHeaderJson,
    /// Tolerance of the sequential procedure \[m\] (null for a fixed number of terms).
    tolerance_m: Option<f64>,
    /// RMS for each number of forces tried by the sequential procedure \[m\].
    rms_by_terms_m: Vec<f64>,
    /// How the number of forces was chosen: `{kind: "f_test", alpha}` or `{kind: "tolerance",
    /// tolerance_m}` (absent for a fixed number of terms).
    #[serde(skip_serializing_if = "Option::is_none")]
    selection_rule: Option<SelectionRuleJson>,
    /// Every count tried by the sequential procedure, with its test against the count before.
    stages: Vec<crate::estimate::Stage>,
    keep_out_m: f64,
    loads: Vec<EstimatedLoadJson>,
    resultant: ForceJson,
    base: EstimateBaseJson,
    /// The known tendons and their pulls on the base (absent without tendons; issue 28).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    tendons: Vec<TendonEstimateJson>,
    /// The base wrench less the tendons' pulls (absent without tendons).
    #[serde(skip_serializing_if = "Option::is_none")]
    external_base: Option<ExternalBaseJson>,
    /// The fitted tension scale (`--fit-tension`; absent without).
    #[serde(skip_serializing_if = "Option::is_none")]
    tension_scale: Option<TensionScaleJson>,
    /// Fitted arc length of every observed point \[m\].
    point_s_m: Vec<f64>,
    conditioning: Option<ConditioningJson>,
    #[serde(skip_serializing_if = "Option::is_none")]
    probe: Option<ProbeJson>,
    /// The residual noise model the count test used (null for a fixed count or the tolerance
    /// rule).
    noise_correlation: Option<NoiseCorrelationJson>,
    /// n(s), m(s) and the bending stress of the fitted rod (`output::profile`).
    #[serde(skip_serializing_if = "Option::is_none")]
    profile: Option<super::profile::ProfileJson<'a>>,
    /// The prior on the loads' locations (`--at-discs`; absent without one).
    #[serde(skip_serializing_if = "Option::is_none")]
    prior: Option<PriorJson<'a>>,
    /// The prior on the loads' direction (`--direction`; absent without one).
    #[serde(skip_serializing_if = "Option::is_none")]
    direction: Option<DirectionJson>,
    /// The bound on every force's magnitude \[N\] (`--max-force-n`; absent without one).
    #[serde(skip_serializing_if = "Option::is_none")]
    max_force_n: Option<f64>,
}

/// `direction` of a point-force estimate's JSON: every force F = a d along the known unit
/// direction d (world frame), a signed (each load's `along_n`); 2 unknowns per force.
#[derive(Serialize)]
struct DirectionJson {
    /// d, normalised \[1\].
    unit: V3,
    /// Unknowns per force: a and the location.
    parameters_per_force: usize,
}

/// `prior` of a point-force estimate's JSON: every force at one of the discs
/// (`estimate::dirac::discs::DiscChoice`: the discs, the candidates beyond the keep-out, each
/// force's disc and the RSS, Δχ² and likelihood weight of every disc it could sit at).
#[derive(Serialize)]
struct PriorJson<'a> {
    at_discs: bool,
    /// How the discs were chosen.
    search: &'static str,
    #[serde(flatten)]
    choice: &'a crate::estimate::dirac::discs::DiscChoice,
}

/// `selection_rule` of an estimate's JSON.
#[derive(Serialize)]
struct SelectionRuleJson {
    kind: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    alpha: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    tolerance_m: Option<f64>,
}

impl From<crate::estimate::CountRule> for SelectionRuleJson {
    fn from(r: crate::estimate::CountRule) -> Self {
        use crate::estimate::CountRule;
        match r {
            CountRule::FTest { alpha } => Self { kind: "f_test", alpha: Some(alpha), tolerance_m: None },
            CountRule::Tolerance { rms_m } => Self { kind: "tolerance", alpha: None, tolerance_m: Some(rms_m) },
        }
    }
}

/// `probe` of an estimate's JSON (see `estimate::dirac::probe`).
#[derive(Serialize)]
struct ProbeJson {
    starts: usize,
    within_tolerance: usize,
    /// Per force by arc length: max − min location of the solutions within the tolerance \[m\].
    location_spread_m: Vec<f64>,
    magnitude_spread_n: Vec<f64>,
    resultant_spread_n: Option<f64>,
}

/// The fitted base pose and the base wrench of an estimate.
pub(super) fn fitted_base_json(
    problem: &crate::estimate::FitProblem,
    layout: &crate::estimate::ParamLayout,
    globals: &nalgebra::DVector<f64>,
    ev: &crate::estimate::Evaluation,
) -> EstimateBaseJson {
    let base = problem.base_pose(layout, globals);
    let wrench = crate::rod::BaseWrench::from_z(&ev.z);
    EstimateBaseJson {
        position_m: arr(&base.position_m),
        euler_xyz_rad: arr(&crate::math::so3::matrix_to_euler_xyz(&base.rotation)),
        force_n: arr(&wrench.force_n),
        moment_nm: arr(&wrench.moment_nm),
    }
}

/// What `estimate` reports, gathered by the caller.
pub struct EstimateSummary<'a> {
    /// The Dirac fit.
    pub fit: &'a crate::estimate::DiracFit,
    /// The problem it solved.
    pub problem: &'a crate::estimate::FitProblem,
    /// Sequential tolerance, if the procedure ran.
    pub tolerance_m: Option<f64>,
    /// RMS per number of forces.
    pub rms_by_terms_m: Vec<f64>,
    /// The sequential procedure's stages (empty for a fixed number of terms).
    pub stages: &'a [crate::estimate::Stage],
    /// The rule that chose the count (None for a fixed number of terms).
    pub rule: Option<crate::estimate::CountRule>,
    /// Whether the fit explains the data.
    pub adequacy: Option<crate::estimate::Adequacy>,
    /// Estimated noise RMS \[m\].
    pub noise_rms_m: f64,
    /// Whether the fit counts as converged (and, if sequential, reached its tolerance).
    pub converged: bool,
    /// Wall time \[s\].
    pub elapsed_s: f64,
    /// Conditioning and uncertainties.
    pub uncertainty: Option<&'a crate::estimate::FitUncertainty>,
    /// The non-uniqueness probe, if run.
    pub probe: Option<&'a crate::estimate::Probe>,
    /// How the model was chosen, if it was.
    pub selection: Option<&'a crate::estimate::Selection>,
    /// The residual noise model of the count test, if it ran.
    pub noise_correlation: Option<&'a crate::estimate::CorrelatedNoise>,
    /// The fitted rod's internal loads, if computed.
    pub profile: Option<&'a super::Profile>,
    /// The step count and discretisation error of the fit.
    pub integration: Option<&'a crate::estimate::StepReport>,
    /// The discs chosen under `--at-discs` (None without the prior).
    pub discs: Option<&'a crate::estimate::dirac::discs::DiscChoice>,
}

/// Whether a force `force_n` sits on the bound `bound_n` of `--max-force-n` (|F| within 1e-9 of
/// it): each load's `at_bound`, and the stderr summary's count.
pub fn at_bound(bound_n: f64, force_n: &Vector3<f64>) -> bool {
    force_n.norm() >= bound_n * (1.0 - 1e-9)
}

/// The JSON text of an estimate.
pub fn estimate_json(e: &EstimateSummary) -> Result<String, serde_json::Error> {
    let fit = e.fit;
    let ev = &fit.report.evaluation;
    let total: Vector3<f64> = fit.forces.iter().map(|f| f.force_n).sum();
    let l = e.problem.rod.length_m;
    let h = e.problem.observed.spacing_m(l);
    let nominal = e.problem.observed.nominal_s_m(l);
    let (tendons, external_base) = tendons_json(e.problem, &fit.layout, &fit.params.globals, ev);
    let mut header =
        FitHeaderJson::new("dirac", fit.forces.len(), &fit.report, e.converged, e.elapsed_s, e.noise_rms_m, e.adequacy);
    header.selection = e.selection.cloned();
    header.observed = Some(ObservedJson::of(e.problem));
    header.integration = e.integration.copied();
    let doc = EstimateJson {
        header,
        tolerance_m: e.tolerance_m,
        rms_by_terms_m: e.rms_by_terms_m.clone(),
        selection_rule: e.rule.map(Into::into),
        stages: e.stages.to_vec(),
        keep_out_m: e.problem.keep_out_m,
        loads: fit
            .forces
            .iter()
            .map(|f| EstimatedLoadJson {
                s_m: f.s_m,
                force_n: arr(&f.force_n),
                magnitude_n: f.force_n.norm(),
                local_force_n: arr(&f.local_n),
                along_n: e.problem.direction.map(|d| f.force_n.dot(&d)),
                at_bound: e.problem.max_force_n.map(|b| at_bound(b, &f.force_n)),
            })
            .collect(),
        resultant: ForceJson { force_n: arr(&total), magnitude_n: total.norm() },
        base: fitted_base_json(e.problem, &fit.layout, &fit.params.globals, ev),
        tendons,
        external_base,
        tension_scale: tension_scale_json(e.problem, &fit.layout, &fit.params, ev, e.uncertainty),
        point_s_m: (0..nominal.len())
            .map(|i| crate::estimate::s_of_alpha(nominal[i], fit.params.alpha[i], h, l).0)
            .collect(),
        conditioning: conditioning_json(e.uncertainty, None),
        probe: e.probe.map(|p| ProbeJson {
            starts: p.starts,
            within_tolerance: p.within_tolerance,
            location_spread_m: p.location_spread_m.clone(),
            magnitude_spread_n: p.magnitude_spread_n.clone(),
            resultant_spread_n: Some(p.resultant_spread_n).filter(|x| x.is_finite()),
        }),
        noise_correlation: e.noise_correlation.map(|c| NoiseCorrelationJson {
            detected: c.detected,
            lag1_z: c.lag1_z,
            white_rms_m: (c.white_var_m2[0] + c.white_var_m2[1]).sqrt(),
            correlated_rms_m: c.correlated_rms_m(),
            rho: c.rho,
            correlation_length_m: c.correlation_points() * h,
        }),
        profile: e.profile.map(super::Profile::json),
        prior: e.discs.map(|choice| PriorJson { at_discs: true, search: "greedy, then coordinate re-choice", choice }),
        direction: e.problem.direction.map(|d| DirectionJson { unit: arr(&d), parameters_per_force: 2 }),
        max_force_n: e.problem.max_force_n,
    };
    serde_json::to_string_pretty(&doc)
}
