//! The front door: [`Estimator`] holds what is known of a rod besides its shape (the rod, its
//! clamp, the known loads, the fit's settings, each checked when set), and
//! [`Estimator::estimate`] turns observed points into an [`Estimate`] that owns its results.
//!
//! Underneath, [`Estimator::problem`] builds the checked [`FitProblem`] and
//! [`crate::pipeline::estimate`] fits it; callers that need every intermediate (the stages of
//! the sequential procedure, the Fourier candidates) use those two directly.

use nalgebra::Vector3;

use super::conditioning::FitUncertainty;
use super::dirac;
use super::error::EstimateError;
use super::loads::{self, Load};
use super::observed::ObservedPoints;
use super::pipeline::{self, DiracCount, FittedModel, FourierOrder, Model};
use super::problem::{FitProblem, FitSetup, FourierPenalty};
use super::rod::{BasePose, BaseWrench, LoadSet, Rod};
use super::selection::{self, Adequacy};
use super::solver::LmOptions;
use super::steps::{self, StepReport, Steps};

/// RK4 steps of the fit's forward model where a fixed count is needed and none was given
/// (the tracker's frames); a single estimate chooses its own by default ([`Steps::Auto`]).
pub const DEFAULT_STEPS: usize = 100;
/// Fewest RK4 steps of the fit's forward model.
pub const MIN_STEPS: usize = 10;
/// The default keep-out near the clamp, as a fraction of the rod's length.
pub const DEFAULT_KEEP_OUT_FRACTION: f64 = 0.05;
/// The keep-out must stay below this fraction of the rod's length.
pub const MAX_KEEP_OUT_FRACTION: f64 = 0.9;
/// Fourier peaks that get uncertainties: all of them (a lobe without its 1-σ is never a
/// reported load, [`crate::loads::significant_lobes`]; each costs one quadratic form).
pub const REPORTED_PEAKS: usize = usize::MAX;

/// What is known of a rod besides its observed shape, and the fit's settings. Each setter
/// checks its value and says what is wrong by the parameter's name.
#[derive(Debug, Clone)]
pub struct Estimator {
    setup: FitSetup,
    steps: Steps,
    keep_out_m: Option<f64>,
    options: LmOptions,
    fit_tension: bool,
    direction: Option<Vector3<f64>>,
    max_force_n: Option<f64>,
}

/// An estimate: the loads, the clamp's fitted pose and wrench, and how well the model explains
/// the points. It owns its results.
#[derive(Debug, Clone)]
pub struct Estimate {
    /// `"dirac"` (point forces) or `"fourier"`.
    pub model: &'static str,
    /// Point forces, or the Fourier order N.
    pub terms: usize,
    /// The reported loads, by arc length ([`crate::loads`]).
    pub loads: Vec<Load>,
    /// The clamp's pose (the given one with a known base, else fitted).
    pub base: BasePose,
    /// The base wrench n(0), m(0): for a free tip, n(0) balances the loads.
    pub base_wrench: BaseWrench,
    /// 1-σ of |n(0)| \[N\], where computed.
    pub base_force_sd_n: Option<f64>,
    /// The Fourier load density f(s), global frame, on a uniform grid (s \[m\], f \[N/m\]);
    /// empty for point forces.
    pub density_n_per_m: Vec<(f64, Vector3<f64>)>,
    /// RMS shape residual \[m\].
    pub rms_m: f64,
    /// The noise RMS estimated from the points \[m\].
    pub noise_rms_m: f64,
    /// Whether the residuals are consistent with the noise.
    pub adequacy: Adequacy,
    /// The solve converged and the count rule finished.
    pub converged: bool,
    /// How the model was chosen ([`Model::Auto`], an automatic Fourier order).
    pub selection: Option<crate::auto::Selection>,
    /// Indices of the points dropped as outliers.
    pub dropped_points: Vec<usize>,
    /// The arc covered by the points when they stop short of the tip \[m\].
    pub covered_arc_m: Option<f64>,
    /// How the fit was integrated, its step count and discretisation error ([`crate::steps`];
    /// None for a tracked frame, which keeps one fixed count).
    pub integration: Option<StepReport>,
    /// The fitted tension scale κ (`fit_tension`, T13 of docs/tendons.md), its 1-σ and its
    /// correlations with the loads; None unless fitted.
    pub tension_scale: Option<crate::conditioning::TensionScale>,
}

impl Estimator {
    /// A rod clamped at the origin along +z, its pose fitted, no known loads.
    pub fn new(rod: Rod) -> Self {
        Self::from_setup(FitSetup {
            rod,
            base_position_m: Vector3::zeros(),
            base_euler_xyz_rad: Vector3::zeros(),
            base_known: false,
            known: LoadSet::default(),
        })
    }

    /// From a whole setup (as the app builds it from a rod file).
    pub fn from_setup(setup: FitSetup) -> Self {
        Self {
            setup,
            steps: Steps::Auto,
            keep_out_m: None,
            options: LmOptions::default(),
            fit_tension: false,
            direction: None,
            max_force_n: None,
        }
    }

    /// The clamp's nominal pose: position \[m\] and x-y-z Euler angles \[rad\].
    pub fn base(mut self, position_m: Vector3<f64>, euler_xyz_rad: Vector3<f64>) -> Result<Self, EstimateError> {
        for (name, v) in [("base position_m", position_m), ("base euler_xyz_rad", euler_xyz_rad)] {
            if !v.iter().all(|x| x.is_finite()) {
                return Err(bad(name, format!("{v:?}"), "must be finite"));
            }
        }
        self.setup.base_position_m = position_m;
        self.setup.base_euler_xyz_rad = euler_xyz_rad;
        Ok(self)
    }

    /// Whether the clamp's pose is known exactly (not fitted).
    pub fn known_base(mut self, known: bool) -> Self {
        self.setup.base_known = known;
        self
    }

    /// Known loads (gravity, a known tip wrench), added to the estimated ones.
    pub fn known(mut self, loads: LoadSet) -> Self {
        self.setup.known = loads;
        self
    }

    /// Point forces lie in [keep_out_m, L], and the Fourier load is pulled to zero on
    /// [0, keep_out_m] \[m\]; 0 switches both off. Default 5 % of L.
    pub fn keep_out_m(mut self, keep_out_m: f64) -> Result<Self, EstimateError> {
        let max = MAX_KEEP_OUT_FRACTION * self.setup.rod.length_m;
        if !(keep_out_m.is_finite() && (0.0..max).contains(&keep_out_m)) {
            return Err(bad("keep_out_m", keep_out_m.to_string(), format!("must lie in [0, 0.9 L) = [0, {max:.4}) m")));
        }
        self.keep_out_m = Some(keep_out_m);
        Ok(self)
    }

    /// A fixed count of RK4 steps of the fit's forward model (at least [`MIN_STEPS`]); by
    /// default the estimate chooses its own ([`Steps::Auto`], [`crate::steps`]).
    pub fn steps(mut self, steps: usize) -> Result<Self, EstimateError> {
        if steps < MIN_STEPS {
            return Err(bad("steps", steps.to_string(), "the fit's forward model needs at least 10 RK4 steps"));
        }
        self.steps = Steps::Fixed(steps);
        Ok(self)
    }

    /// Every point force along one known world direction (a rope, a hung weight: `0, 0, −1`):
    /// F_k = a_k d with d = `direction` / |`direction`| and a signed magnitude a_k, so each force
    /// has 2 unknowns (a_k, σ_k) instead of 3 ([`crate::layout::ModelKind::Directed`]); unlike
    /// the local components of eq. (8), such a force may have an axial part. Point forces only
    /// ([`Model::Dirac`]); refused for a zero or non-finite vector.
    pub fn direction(mut self, direction: Vector3<f64>) -> Result<Self, EstimateError> {
        let norm = direction.norm();
        if !(direction.iter().all(|c| c.is_finite()) && norm > 1e-12) {
            let v = format!("{}, {}, {}", direction.x, direction.y, direction.z);
            return Err(bad("direction", v, "must be a finite, non-zero vector (x, y, z), world frame"));
        }
        self.direction = Some(direction / norm);
        Ok(self)
    }

    /// Every point force's magnitude at most `max_force_n` \[N\] (> 0): |F_k| ≤ F_max, a
    /// constraint of the fit (each Levenberg–Marquardt step projected onto it,
    /// [`FitProblem::project_forces`]); a force on the bound has its σ from the free
    /// directions only. Point forces only ([`Model::Dirac`]).
    pub fn max_force_n(mut self, max_force_n: f64) -> Result<Self, EstimateError> {
        if !(max_force_n.is_finite() && max_force_n > 0.0) {
            return Err(bad("max_force_n", max_force_n.to_string(), "must be finite and > 0 [N]"));
        }
        self.max_force_n = Some(max_force_n);
        Ok(self)
    }

    /// Whether a magnitude bound is set ([`Estimator::max_force_n`]).
    pub fn has_force_bound(&self) -> bool {
        self.max_force_n.is_some()
    }

    /// The known direction of the point forces (unit, world frame), if set.
    pub fn known_direction(&self) -> Option<Vector3<f64>> {
        self.direction
    }

    /// The step rule: [`Steps::Auto`] (the default) or a fixed count ([`Estimator::steps`]).
    pub fn step_rule(mut self, steps: Steps) -> Result<Self, EstimateError> {
        match steps {
            Steps::Fixed(n) => self.steps(n),
            Steps::Auto => {
                self.steps = Steps::Auto;
                Ok(self)
            }
        }
    }

    /// The step count of a fit that integrates at one count throughout (the tracker's
    /// frames): the fixed one, else [`DEFAULT_STEPS`].
    pub fn fixed_steps(&self) -> usize {
        match self.steps {
            Steps::Fixed(n) => n,
            Steps::Auto => DEFAULT_STEPS,
        }
    }

    /// The rod.
    pub fn rod(&self) -> &Rod {
        &self.setup.rod
    }

    /// The keep-out in force \[m\].
    pub fn keep_out_or_default_m(&self) -> f64 {
        self.keep_out_m.unwrap_or(DEFAULT_KEEP_OUT_FRACTION * self.setup.rod.length_m)
    }

    /// Whether the rod is straight when unloaded and has no known tip moment: its points must
    /// not bend more at the tip than at the clamp ([`ObservedPoints::check_shape`]).
    pub fn free_straight_rod(&self) -> bool {
        self.setup.rod.precurvature_rad_per_m.norm() == 0.0 && self.setup.known.tip().moment_nm.norm() == 0.0
    }

    /// The checked fit problem of `observed`: a known base that the first point contradicts is
    /// refused ([`FitProblem::check_known_base`]), and so is a tension scale without tendons.
    pub fn problem(&self, observed: ObservedPoints) -> Result<FitProblem, EstimateError> {
        let mut problem =
            FitProblem::new(self.setup.clone(), observed, self.fixed_steps(), self.keep_out_or_default_m());
        problem.direction = self.direction;
        problem.max_force_n = self.max_force_n;
        problem.check_known_base()?;
        if self.fit_tension {
            check_fit_tension(problem.known.tendons())?;
            problem.fit_tension = true;
        }
        Ok(problem)
    }

    /// Fit a common scale κ > 0 of the known tendons' tensions with the loads (`--fit-tension`,
    /// T13 of docs/tendons.md): each tendon's `tension_n` is then the actuator's command, and its
    /// tension κ × command. The fit's unknown is φ = ln κ (start 0, κ = 1: the command). Needs
    /// frictionless tendons among the known loads ([`Estimator::known`]); checked when the
    /// problem is built.
    pub fn fit_tension(mut self, on: bool) -> Self {
        self.fit_tension = on;
        self
    }

    /// Estimate the loads from `points_m` (global frame, ordered from the clamp to the tip
    /// \[m\]) with `model`.
    pub fn estimate(&self, points_m: &[Vector3<f64>], model: &Model) -> Result<Estimate, EstimateError> {
        model.check()?;
        let observed = ObservedPoints::new(points_m.to_vec(), self.setup.rod.length_m, "points")?;
        self.estimate_observed(observed, model)
    }

    /// [`Estimator::estimate`] of points already read and checked, e.g. with their measured
    /// arc lengths from the clamp ([`ObservedPoints::with_arc_lengths`]) or per-point σ
    /// ([`ObservedPoints::with_sigma_m`]).
    pub fn estimate_observed(&self, observed: ObservedPoints, model: &Model) -> Result<Estimate, EstimateError> {
        model.check()?;
        self.check_direction(model)?;
        let problem = self.checked_observed(observed, model)?;
        let (problem, outcome, integration) =
            steps::estimate(&problem, model, &self.options, REPORTED_PEAKS, self.steps)?;
        let mut estimate = Estimate::of(&problem, outcome);
        estimate.integration = Some(integration);
        Ok(estimate)
    }

    /// The fit problem of `observed` for `model`, after the shape checks.
    pub(crate) fn checked_observed(
        &self,
        observed: ObservedPoints,
        model: &Model,
    ) -> Result<FitProblem, EstimateError> {
        let l = self.setup.rod.length_m;
        observed.check_shape("points", l, self.free_straight_rod(), model.tolerance_rule())?;
        self.problem(observed)
    }

    /// A known direction is a prior on point forces: refused with another model.
    pub fn check_direction(&self, model: &Model) -> Result<(), EstimateError> {
        if let (Some(f), Model::Fourier(..) | Model::Auto { .. }) = (self.max_force_n, model) {
            return Err(bad("max_force_n", f.to_string(), "a magnitude bound applies to point forces only"));
        }
        match (self.direction, model) {
            (Some(d), Model::Fourier(..) | Model::Auto { .. }) => Err(bad(
                "direction",
                format!("{}, {}, {}", d.x, d.y, d.z),
                "a known load direction applies to point forces only (the Dirac model), not to the Fourier series \
                 or the model choice",
            )),
            _ => Ok(()),
        }
    }

    /// The solver's settings.
    pub(crate) fn lm_options(&self) -> &LmOptions {
        &self.options
    }
}

impl Estimate {
    /// The owned summary of a pipeline outcome on `problem`.
    pub fn of(problem: &FitProblem, outcome: pipeline::Outcome) -> Self {
        let converged = outcome.estimate.converged();
        let adequacy = *outcome.estimate.adequacy();
        let (candidate, layout, params, report, unc, loads, density) = match &outcome.estimate {
            FittedModel::Dirac(d) => {
                let f = &d.seq.fit;
                let u = d.uncertainty.as_ref();
                (&d.candidate, &f.layout, &f.params, &f.report, u, loads::dirac_loads(f, u), Vec::new())
            }
            FittedModel::Fourier(c) => {
                let f = &c.fit;
                let u = c.uncertainty.as_ref();
                (&c.candidate, &f.layout, &f.params, &f.report, u, loads::fourier_loads(f, u), f.distribution.clone())
            }
        };
        let o = &problem.observed;
        Self {
            model: candidate.model,
            terms: candidate.terms,
            loads,
            base: problem.base_pose(layout, &params.globals),
            base_wrench: BaseWrench::from_z(&report.evaluation.z),
            base_force_sd_n: unc.and_then(|u: &FitUncertainty| u.resultant_sd_n),
            density_n_per_m: density,
            rms_m: report.evaluation.rms_m(),
            noise_rms_m: o.noise().rms_m(),
            adequacy,
            converged,
            selection: outcome.selection,
            dropped_points: o.dropped().to_vec(),
            covered_arc_m: o.covered_m(),
            integration: None,
            tension_scale: crate::conditioning::tension_scale(problem, layout, params, &report.evaluation, unc),
        }
    }
}

impl Model {
    /// Both models with their defaults, the lower BIC chosen: the sequential point forces by
    /// the F-test at 1 %, up to 6, and the Fourier order chosen by BIC with the default penalty.
    pub fn auto() -> Self {
        Self::Auto { dirac: DiracCount::DEFAULT, fourier: FourierOrder::Default, penalty: FourierPenalty::DEFAULT }
    }

    /// The sequential point forces by the F-test at 1 %, up to 6.
    pub fn dirac() -> Self {
        Self::Dirac(DiracCount::DEFAULT)
    }

    /// The Fourier order chosen by BIC with the default penalty.
    pub fn fourier() -> Self {
        Self::Fourier(FourierOrder::Default, FourierPenalty::DEFAULT)
    }

    /// Whether the point-force count is chosen by the paper's RMS tolerance.
    pub fn tolerance_rule(&self) -> bool {
        let rule = match self {
            Self::Dirac(c) | Self::Auto { dirac: c, .. } => c,
            Self::Fourier(..) => return false,
        };
        matches!(rule, DiracCount::Select { rule: dirac::CountRule::Tolerance { .. }, .. })
    }

    /// Check the settings: a count rule's α or tolerance, at least one force, penalties ≥ 0.
    pub fn check(&self) -> Result<(), EstimateError> {
        match self {
            Self::Dirac(c) => c.check(),
            Self::Fourier(_, p) => p.check(),
            Self::Auto { dirac, penalty, .. } => dirac.check().and_then(|()| penalty.check()),
        }
    }
}

impl DiracCount {
    /// The sequential procedure by the F-test at [`selection::DEFAULT_ALPHA`], up to 6 forces.
    pub const DEFAULT: Self =
        Self::Select { rule: dirac::CountRule::FTest { alpha: selection::DEFAULT_ALPHA }, max_forces: 6 };

    /// Check the count: at least one force; the rule's α in (0, 0.5] or a positive tolerance.
    pub fn check(&self) -> Result<(), EstimateError> {
        match *self {
            Self::Fixed(0) => Err(bad("terms", "0".into(), "need at least one force")),
            Self::Fixed(_) => Ok(()),
            Self::Select { max_forces: 0, .. } => {
                Err(bad("max_forces", "0".into(), "the sequential procedure needs at least one force"))
            }
            Self::Select { rule, .. } => rule.check(),
        }
    }
}

/// `--fit-tension` needs tendons, all frictionless (the tangent of a scale of the carried
/// tensions, T12, is not built).
pub(crate) fn check_fit_tension(tendons: &[crate::rod::Tendon]) -> Result<(), EstimateError> {
    if tendons.iter().all(|t| t.tension_n <= 0.0) {
        return Err(bad(
            "--fit-tension",
            "on".into(),
            "the rod file has no `[[tendon]]` with a tension: there is no tension to scale",
        ));
    }
    if let Some(i) = tendons.iter().position(|t| t.friction > 0.0) {
        return Err(bad(
            "--fit-tension",
            "on".into(),
            format!(
                "`[[tendon]]` {} has `friction` > 0: a tension scale with capstan friction is not supported yet \
                 (give friction = 0, or fit without --fit-tension)",
                i + 1
            ),
        ));
    }
    Ok(())
}

/// An invalid setting, by its parameter's name.
pub(crate) fn bad(name: &'static str, value: String, reason: impl Into<String>) -> EstimateError {
    EstimateError::BadOption { name, value, reason: reason.into() }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn setters_refuse_by_the_parameters_name() {
        let e = Estimator::new(Rod::spring_steel_wire(0.2));
        let msg = e.clone().keep_out_m(0.19).unwrap_err().to_string();
        assert!(msg.contains("`keep_out_m` = 0.19") && msg.contains("0.1800"), "{msg}");
        assert!(e.clone().keep_out_m(f64::NAN).is_err());
        assert!(e.clone().steps(9).unwrap_err().to_string().contains("`steps` = 9"));
        assert!(e.clone().base(Vector3::new(0.0, f64::INFINITY, 0.0), Vector3::zeros()).is_err());
        assert!((e.keep_out_or_default_m() - 0.01).abs() < 1e-15);
        let zero = Model::Dirac(DiracCount::Select { rule: dirac::CountRule::FTest { alpha: 0.01 }, max_forces: 0 });
        assert!(zero.check().unwrap_err().to_string().contains("`max_forces` = 0"));
        let alpha = Model::Dirac(DiracCount::Select { rule: dirac::CountRule::FTest { alpha: 0.7 }, max_forces: 3 });
        assert!(alpha.check().unwrap_err().to_string().contains("`alpha` = 0.7"));
        let tau = Model::Fourier(FourierOrder::Default, FourierPenalty { tau: -1.0, ..FourierPenalty::DEFAULT });
        assert!(tau.check().unwrap_err().to_string().contains("`roughness_tau` = -1"));
        assert!(Model::auto().check().is_ok() && !Model::auto().tolerance_rule());
    }
}
