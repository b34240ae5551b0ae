//! `rodload estimate` as a library call: rod + points + options → the estimate and its JSON.
//! The CLI (`commands::estimate`) and the Python bindings (crates/rodload-py, docs/python.md)
//! both go through here, so their JSON cannot drift apart.
//!
//! ```text
//! check_options ─→ problem (rod, points, checks) ─→ request (model) ─→ solve ─→ EstimateRun::json
//! ```
//! [`estimate`] chains them. Error messages are the CLI's (they name its flags).
//!
//! `rodload track` and the Python `rodload.Tracker` both build their tracker with [`tracker`]
//! from [`TrackerOptions`] (the flags of `rodload track`), and write each frame with
//! [`output::track_json_line`].

use nalgebra::Vector3;

use crate::cli::{EstimateArgs, ModelArg, Terms, TrackArgs};
use crate::estimate::dirac::discs::DiscPrior;
use crate::estimate::{
    CountRule, DEFAULT_ALPHA, DEFAULT_WARM_ITERATIONS, DiracCount, Estimator, FitProblem, FittedModel, FourierOrder,
    FourierPenalty, LmOptions, Model, Motion, ObservedPoints, Outcome, Probe, REPORTED_PEAKS, Smoothing, StepReport,
    Steps, TrackOptions, Tracker, default_fourier_order, default_tolerance_m, probe, steps,
};
use crate::output;
use crate::scenario::Scenario;

/// The options of an estimate: the flags of `rodload estimate`, with its defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct EstimateOptions {
    /// `--model`.
    pub model: ModelArg,
    /// `--terms` (None: auto).
    pub terms: Option<Terms>,
    /// `--tol-m` \[m\].
    pub tol_m: Option<f64>,
    /// `--alpha`.
    pub alpha: f64,
    /// `--known-base`.
    pub known_base: bool,
    /// `--max-terms`.
    pub max_terms: usize,
    /// `--keep-out-m` \[m\].
    pub keep_out_m: Option<f64>,
    /// `--steps` (`auto`, or a fixed count).
    pub steps: Steps,
    /// `--known-tip`.
    pub known_tip: bool,
    /// `--roughness-tau`.
    pub roughness_tau: f64,
    /// `--sparsity`.
    pub sparsity: f64,
    /// `--prune-z`.
    pub prune_z: f64,
    /// `--probe`.
    pub probe: bool,
    /// `--noise-sd-m` \[m\] (None: the noise is estimated from the points).
    pub noise_sd_m: Option<f64>,
    /// `--at-discs`.
    pub at_discs: bool,
    /// `--fit-tension`.
    pub fit_tension: bool,
    /// `--direction` (world frame, any length; None: the local components of eq. 8).
    pub direction: Option<[f64; 3]>,
    /// `--max-force-n` \[N\] (None: unbounded).
    pub max_force_n: Option<f64>,
}

impl Default for EstimateOptions {
    fn default() -> Self {
        Self {
            model: ModelArg::Auto,
            terms: None,
            tol_m: None,
            alpha: DEFAULT_ALPHA,
            known_base: false,
            max_terms: 6,
            keep_out_m: None,
            steps: Steps::Auto,
            known_tip: false,
            roughness_tau: FourierPenalty::DEFAULT.tau,
            sparsity: FourierPenalty::DEFAULT.rho,
            prune_z: FourierPenalty::DEFAULT.prune_z,
            probe: false,
            noise_sd_m: None,
            at_discs: false,
            fit_tension: false,
            direction: None,
            max_force_n: None,
        }
    }
}

impl From<&EstimateArgs> for EstimateOptions {
    fn from(a: &EstimateArgs) -> Self {
        Self {
            model: a.model,
            terms: a.terms,
            tol_m: a.tol_m,
            alpha: a.alpha,
            known_base: a.known_base,
            max_terms: a.max_terms,
            keep_out_m: a.keep_out_m,
            steps: a.steps,
            known_tip: a.known_tip,
            roughness_tau: a.roughness_tau,
            sparsity: a.sparsity,
            prune_z: a.prune_z,
            probe: a.probe,
            noise_sd_m: a.noise_sd_m,
            at_discs: a.at_discs,
            fit_tension: a.fit_tension,
            direction: a.direction,
            max_force_n: a.max_force_n,
        }
    }
}

/// Check the options that need neither rod nor points (sizes, α).
pub fn check_options(o: &EstimateOptions) -> anyhow::Result<()> {
    let fixed = o.terms.and_then(Terms::count);
    let steps = match o.steps {
        Steps::Fixed(n) => Some(n),
        Steps::Auto => None,
    };
    crate::limits::check_estimate(o.model == ModelArg::Fourier, fixed, o.max_terms, steps)?;
    // Checked for every model, as every flag is (Fourier ignores it, but 7 is a typo either way).
    crate::trial::check_alpha("`--alpha`", o.alpha)?;
    check_direction(o)?;
    check_max_force(o)?;
    Ok(())
}

/// `--direction`: three finite components, not all zero, with `--model dirac` and without
/// `--at-discs`.
fn check_direction(o: &EstimateOptions) -> anyhow::Result<()> {
    let Some(d) = o.direction else { return Ok(()) };
    let text = format!("{},{},{}", d[0], d[1], d[2]);
    crate::cli::parse_direction(&text).map_err(anyhow::Error::msg)?;
    if o.model != ModelArg::Dirac {
        anyhow::bail!(
            "`--direction` is a prior on point forces: use it with `--model dirac` (not with the Fourier series or \
             the model choice of `--model auto`)"
        );
    }
    if o.at_discs {
        anyhow::bail!("`--direction` and `--at-discs` do not combine: the disc fit has local force components");
    }
    Ok(())
}

/// `--max-force-n`: finite and > 0, with `--model dirac` and without `--at-discs`.
fn check_max_force(o: &EstimateOptions) -> anyhow::Result<()> {
    let Some(f) = o.max_force_n else { return Ok(()) };
    if !(f.is_finite() && f > 0.0) {
        anyhow::bail!("invalid `--max-force-n` = {f}: a bound on each force's magnitude must be finite and > 0 [N]");
    }
    if o.model != ModelArg::Dirac {
        anyhow::bail!(
            "`--max-force-n` bounds point forces: use it with `--model dirac` (not with the Fourier series or the \
             model choice of `--model auto`)"
        );
    }
    if o.at_discs {
        anyhow::bail!("`--max-force-n` and `--at-discs` do not combine: the disc fit is not bounded");
    }
    Ok(())
}

/// Points given as an array (not a file): checked as `ObservedPoints::from_csv` checks rows;
/// with `s_m`, each point's measured arc length from the clamp (the CSV's `s_m` column,
/// `ObservedPoints::with_arc_lengths`).
pub fn observed_points(
    points_m: Vec<Vector3<f64>>,
    s_m: Option<&[f64]>,
    length_m: f64,
    origin: &str,
) -> anyhow::Result<ObservedPoints> {
    crate::limits::check_points("the number of points", points_m.len())?;
    Ok(match s_m {
        Some(s) => ObservedPoints::with_arc_lengths(points_m, s, length_m, origin)?,
        None => ObservedPoints::new(points_m, length_m, origin)?,
    })
}

/// `observed` with the known noise `noise_sd_m` per coordinate (`--noise-sd-m`), if given
/// (`ObservedPoints::with_noise_sd_m`).
pub fn with_known_noise(
    observed: ObservedPoints,
    noise_sd_m: Option<f64>,
    length_m: f64,
    origin: &str,
) -> anyhow::Result<ObservedPoints> {
    Ok(match noise_sd_m {
        Some(sd) => observed.with_noise_sd_m(sd, length_m, origin)?,
        None => observed,
    })
}

/// The fit problem of `observed` on the rod of `scenario` (its known loads only), after the
/// checks of the shape; `origin` names the points in messages.
pub fn problem(
    scenario: &Scenario,
    observed: ObservedPoints,
    origin: &str,
    o: &EstimateOptions,
) -> anyhow::Result<FitProblem> {
    let l = scenario.rod.length_m;
    crate::limits::check_coordinates(origin, &observed.points_m)?;
    let observed = with_known_noise(observed, o.noise_sd_m, l, origin)?;
    // Known loads: gravity when the file enables it, the tip wrench on request; never the
    // file's point loads, distributed loads or pegs (those are what is being estimated).
    let setup = scenario.fit_setup(o.known_tip)?;
    let known_base = setup.base_known || o.known_base;
    let estimator = Estimator::from_setup(setup).known_base(known_base);
    observed.check_shape(origin, l, estimator.free_straight_rod(), o.tol_m.is_some())?;
    if o.fit_tension && o.at_discs {
        anyhow::bail!(
            "`--fit-tension` with `--at-discs` is not supported: the held disc fit has no tension scale (use one \
             of them)"
        );
    }
    let mut estimator = estimator.step_rule(o.steps)?.fit_tension(o.fit_tension);
    if let Some(k) = o.keep_out_m {
        estimator = estimator.keep_out_m(k)?;
    }
    if let Some(d) = o.direction {
        estimator = estimator.direction(Vector3::from(d))?;
    }
    if let Some(f) = o.max_force_n {
        estimator = estimator.max_force_n(f)?;
    }
    Ok(estimator.problem(observed)?)
}

/// The model request of the options, after checking them, and the notes the CLI prints on
/// stderr (the Fourier order the points support).
pub fn request(o: &EstimateOptions, problem: &FitProblem) -> anyhow::Result<(Model, Vec<String>)> {
    let mut notes = Vec::new();
    let penalty = FourierPenalty { tau: o.roughness_tau, rho: o.sparsity, prune_z: o.prune_z };
    let count = o.terms.and_then(Terms::count);
    let mut fourier_order = || -> anyhow::Result<FourierOrder> {
        if o.tol_m.is_some() && o.model == ModelArg::Fourier {
            anyhow::bail!("`--tol-m` applies to the sequential Dirac procedure only");
        }
        // The estimator's check names the penalties; the pruning threshold is not one.
        if !(penalty.prune_z.is_finite() && penalty.prune_z >= 0.0) {
            anyhow::bail!("invalid `--prune-z` = {}: must be ≥ 0 (0 prunes no lobe)", penalty.prune_z);
        }
        penalty.check()?;
        if o.model == ModelArg::Fourier
            && let Some(n) = count
        {
            return Ok(FourierOrder::Fixed(n));
        }
        let n = default_fourier_order(problem);
        if (1..crate::run::FOURIER_ORDER).contains(&n) {
            notes.push(format!(
                "note: {} points support Fourier order {n} at most (of the default {}): the sparse candidate has N = {n}",
                problem.observed.len(),
                crate::run::FOURIER_ORDER
            ));
        }
        Ok(FourierOrder::Auto(n))
    };
    let dirac_count = || -> anyhow::Result<DiracCount> {
        if count.is_some() && o.tol_m.is_some() {
            anyhow::bail!("`--tol-m` applies to the sequential procedure only: omit `--terms`, or drop `--tol-m`");
        }
        let ftest = DiracCount::Select { rule: CountRule::FTest { alpha: o.alpha }, max_forces: o.max_terms };
        ftest.check()?;
        if let Some(n) = count {
            return Ok(DiracCount::Fixed(n));
        }
        let rule = match o.tol_m {
            Some(t) => CountRule::Tolerance { rms_m: t },
            None => CountRule::FTest { alpha: o.alpha },
        };
        rule.check()?;
        Ok(DiracCount::Select { rule, max_forces: o.max_terms })
    };
    let model = match o.model {
        ModelArg::Dirac => Model::Dirac(dirac_count()?),
        ModelArg::Fourier => Model::Fourier(fourier_order()?, penalty),
        ModelArg::Auto => {
            if count.is_some() {
                anyhow::bail!(
                    "`--terms` fixes one model's size; `--model auto` chooses both: use --model dirac or fourier with --terms"
                );
            }
            Model::Auto { dirac: dirac_count()?, fourier: fourier_order()?, penalty }
        }
    };
    Ok((model, notes))
}

/// A solved estimate: what its JSON, plot and summary are made of.
pub struct EstimateRun {
    /// The problem it solved.
    pub problem: FitProblem,
    /// The chosen fit and how it was chosen.
    pub outcome: Outcome,
    /// Noise RMS estimated from the points \[m\].
    pub noise_rms_m: f64,
    /// The non-uniqueness probe (`--probe`, point forces only).
    pub probe: Option<Probe>,
    /// The solver options used.
    pub lm: LmOptions,
    /// The step count and the discretisation error of the fit (JSON `integration`).
    pub integration: StepReport,
    /// The fitted rod's n(s), m(s) and bending stress (the JSON's `profile`), or why the
    /// integration failed.
    pub profile: Result<output::Profile, String>,
}

/// The discs `--at-discs` places the forces at: the `[discs]` of the rod file (None without
/// `--at-discs`). Refused without `[discs]`, or with a model other than `--model dirac`.
pub fn disc_prior(scenario: &Scenario, problem: &FitProblem, o: &EstimateOptions) -> anyhow::Result<Option<DiscPrior>> {
    if !o.at_discs {
        return Ok(None);
    }
    if o.model != ModelArg::Dirac {
        anyhow::bail!(
            "`--at-discs` places point forces at the discs: use it with `--model dirac` (not with the Fourier series \
             or the model choice of `--model auto`)"
        );
    }
    if o.probe {
        anyhow::bail!(
            "`--probe` moves sliding forces; with `--at-discs` the JSON's `prior` says how sure each disc is"
        );
    }
    let Some(discs) = scenario.discs else {
        anyhow::bail!(
            "`--at-discs` needs the discs: the rod file {} has no [discs] table (count, mass_kg)",
            scenario.name
        );
    };
    Ok(Some(DiscPrior::new(problem, &discs.arc_lengths_m(problem.rod.length_m))?))
}

/// Fit `request` to `problem` (and probe it when asked).
pub fn solve(problem: FitProblem, request: &Model, o: &EstimateOptions) -> anyhow::Result<EstimateRun> {
    solve_at(problem, request, None, o)
}

/// [`solve`], with every point force at a disc of `prior` if given (`--at-discs`).
pub fn solve_at(
    problem: FitProblem,
    request: &Model,
    prior: Option<&DiscPrior>,
    o: &EstimateOptions,
) -> anyhow::Result<EstimateRun> {
    let lm = LmOptions::default();
    let noise_rms_m = problem.observed.noise().rms_m();
    let (problem, outcome, integration) = match prior {
        Some(p) => {
            let outcome = Outcome::at_discs(&problem, request, p, &lm)?;
            let integration = steps::report(&problem, &outcome.estimate);
            (problem, outcome, integration)
        }
        None => steps::estimate(&problem, request, &lm, REPORTED_PEAKS, o.steps)?,
    };
    let probe = match &outcome.estimate {
        FittedModel::Dirac(d) if o.probe => {
            let tol = d.seq.tolerance_m.unwrap_or_else(|| default_tolerance_m(&problem.observed));
            Some(probe(&problem, &d.seq.fit, tol, &lm))
        }
        _ => None,
    };
    let profile = match &outcome.estimate {
        FittedModel::Fourier(c) => {
            output::Profile::of_fit(&problem, &c.fit.layout, &c.fit.params, &c.fit.report.evaluation)
        }
        FittedModel::Dirac(d) => {
            let f = &d.seq.fit;
            output::Profile::of_fit(&problem, &f.layout, &f.params, &f.report.evaluation)
        }
    }
    .map_err(|e| e.to_string());
    Ok(EstimateRun { problem, outcome, noise_rms_m, probe, lm, integration, profile })
}

impl EstimateRun {
    /// The JSON text of `rodload estimate` (pretty, no final newline); `elapsed_s` is its
    /// `elapsed_s`.
    pub fn json(&self, elapsed_s: f64) -> Result<String, serde_json::Error> {
        self.json_of(elapsed_s, false)
    }

    /// [`EstimateRun::json`] without its two large arrays, the fitted rod's `profile` and a
    /// Fourier estimate's `distribution` (a few kB instead of 100–200 kB): what the Python
    /// bindings parse for their attributes.
    pub fn json_lean(&self, elapsed_s: f64) -> Result<String, serde_json::Error> {
        self.json_of(elapsed_s, true)
    }

    fn json_of(&self, elapsed_s: f64, lean: bool) -> Result<String, serde_json::Error> {
        let (problem, selection, noise_rms_m) = (&self.problem, self.outcome.selection.as_ref(), self.noise_rms_m);
        let profile = self.profile.as_ref().ok().filter(|_| !lean);
        match &self.outcome.estimate {
            FittedModel::Fourier(c) => output::fourier_json(&output::FourierSummary {
                problem,
                chosen: c,
                selection,
                noise_rms_m,
                elapsed_s,
                profile,
                integration: Some(&self.integration),
                lean,
            }),
            FittedModel::Dirac(d) => output::estimate_json(&output::EstimateSummary {
                fit: &d.seq.fit,
                problem,
                tolerance_m: d.seq.tolerance_m,
                rms_by_terms_m: d.seq.rms_by_terms_m.clone(),
                stages: &d.seq.stages,
                rule: d.rule(),
                adequacy: Some(d.adequacy),
                noise_rms_m,
                converged: d.converged,
                elapsed_s,
                uncertainty: d.uncertainty.as_ref(),
                probe: self.probe.as_ref(),
                selection,
                noise_correlation: d.seq.noise_correlation.as_ref(),
                profile,
                integration: Some(&self.integration),
                discs: d.discs.as_ref(),
            }),
        }
    }
}

/// The whole estimate of points given as an array: options, problem, request, solve. Returns
/// the run and the CLI's notes.
pub fn estimate(
    scenario: &Scenario,
    points_m: Vec<Vector3<f64>>,
    origin: &str,
    o: &EstimateOptions,
) -> anyhow::Result<(EstimateRun, Vec<String>)> {
    check_options(o)?;
    let observed = observed_points(points_m, None, scenario.rod.length_m, origin)?;
    let problem = problem(scenario, observed, origin, o)?;
    let (request, notes) = request(o, &problem)?;
    let prior = disc_prior(scenario, &problem, o)?;
    Ok((solve_at(problem, &request, prior.as_ref(), o)?, notes))
}

/// `rodload simulate` without the files: solve `scenario` (peg contact included) and observe
/// it (through its cameras when it has a `[camera]` table). Returns the truth and the
/// warnings of pegs that touch nothing; `label` names the scenario in messages.
pub fn simulate(scenario: &Scenario, label: &str) -> anyhow::Result<(crate::truth::GroundTruth, Vec<String>)> {
    use anyhow::Context;
    let mut gt = crate::truth::solve(scenario).with_context(|| format!("solving scenario {label}"))?;
    let idle = crate::engine::idle_pegs(scenario, &gt);
    if !scenario.cameras.is_empty() {
        gt.observation = crate::render::observe_scenario(scenario, &gt, &scenario.observation)?;
    }
    Ok((gt, idle))
}

/// The options of a tracker: the flags of `rodload track` that shape its estimates, with its
/// defaults (not those of the input and output: `--frames`, `--out`, `--every`, `--truth`,
/// `--strict`, `--quiet`).
#[derive(Debug, Clone, PartialEq)]
pub struct TrackerOptions {
    /// `--model`.
    pub model: ModelArg,
    /// `--terms` (None: auto).
    pub terms: Option<Terms>,
    /// `--alpha`.
    pub alpha: f64,
    /// `--max-terms`.
    pub max_terms: usize,
    /// `--known-base`.
    pub known_base: bool,
    /// `--known-tip`.
    pub known_tip: bool,
    /// `--keep-out-m` \[m\].
    pub keep_out_m: Option<f64>,
    /// `--steps`.
    pub steps: usize,
    /// `--max-iterations`.
    pub max_iterations: usize,
    /// `--cold`.
    pub cold: bool,
    /// `--smooth-location-m` \[m\] (None: 0 when `smooth_force_n` is given).
    pub smooth_location_m: Option<f64>,
    /// `--smooth-force-n` \[N\] (None: 0 when `smooth_location_m` is given). Smoothing is
    /// on when either is given.
    pub smooth_force_n: Option<f64>,
    /// `--smooth-motion`.
    pub smooth_motion: Motion,
    /// `--noise-sd-m` \[m\] (None: each frame's noise is estimated from its points).
    pub noise_sd_m: Option<f64>,
}

impl Default for TrackerOptions {
    fn default() -> Self {
        Self {
            model: ModelArg::Dirac,
            terms: None,
            alpha: DEFAULT_ALPHA,
            max_terms: 6,
            known_base: false,
            known_tip: false,
            keep_out_m: None,
            steps: 100,
            max_iterations: DEFAULT_WARM_ITERATIONS,
            cold: false,
            smooth_location_m: None,
            smooth_force_n: None,
            smooth_motion: Motion::RandomWalk,
            noise_sd_m: None,
        }
    }
}

impl From<&TrackArgs> for TrackerOptions {
    fn from(a: &TrackArgs) -> Self {
        Self {
            model: a.model,
            terms: a.terms,
            alpha: a.alpha,
            max_terms: a.max_terms,
            known_base: a.known_base,
            known_tip: a.known_tip,
            keep_out_m: a.keep_out_m,
            steps: a.steps,
            max_iterations: a.max_iterations,
            cold: a.cold,
            smooth_location_m: a.smooth_location_m,
            smooth_force_n: a.smooth_force_n,
            smooth_motion: a.smooth_motion.into(),
            noise_sd_m: a.noise_sd_m,
        }
    }
}

/// The tracker's model of the options, checked.
pub fn track_model(o: &TrackerOptions) -> anyhow::Result<Model> {
    crate::trial::check_alpha("`--alpha`", o.alpha)?;
    let count = o.terms.and_then(Terms::count);
    crate::limits::check_estimate(o.model == ModelArg::Fourier, count, o.max_terms, Some(o.steps))?;
    let rule = CountRule::FTest { alpha: o.alpha };
    let dirac = count.map_or(DiracCount::Select { rule, max_forces: o.max_terms }, DiracCount::Fixed);
    let fourier = count.map_or(FourierOrder::Default, FourierOrder::Fixed);
    let model = match o.model {
        ModelArg::Dirac => Model::Dirac(dirac),
        ModelArg::Fourier => Model::Fourier(fourier, FourierPenalty::DEFAULT),
        ModelArg::Auto if count.is_some() => {
            anyhow::bail!("`--terms` fixes one model's size; `--model auto` chooses both: use --model dirac or fourier")
        }
        ModelArg::Auto => Model::Auto { dirac, fourier, penalty: FourierPenalty::DEFAULT },
    };
    model.check()?;
    Ok(model)
}

/// The tracker of the rod of `scenario` (its known loads only, as for [`estimate`]) with the
/// options `o`: what `rodload track` and `rodload.Tracker` run.
pub fn tracker(scenario: &Scenario, o: &TrackerOptions) -> anyhow::Result<Tracker> {
    let setup = scenario.fit_setup(o.known_tip)?;
    let known_base = setup.base_known || o.known_base;
    let mut estimator = Estimator::from_setup(setup).known_base(known_base).steps(o.steps)?;
    if let Some(k) = o.keep_out_m {
        estimator = estimator.keep_out_m(k)?;
    }
    let smoothing = match (o.smooth_location_m, o.smooth_force_n) {
        (None, None) => None,
        (s, f) => Some(Smoothing::new(s.unwrap_or(0.0), f.unwrap_or(0.0), o.smooth_motion)?),
    };
    let options = TrackOptions { max_iterations: o.max_iterations, cold: o.cold, smoothing };
    Ok(Tracker::new(estimator, track_model(o)?, options)?)
}
