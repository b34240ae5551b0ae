//! The sequential procedure (§II-D): how many point forces, by the paper's tolerance or by the
//! F-test of each added force (issue 15), with the look-ahead, the removal refits and the
//! score-test screen.

mod f_test;
mod removal;

use super::scan::{linear_scan, starts_after};
use super::{Best, DiracFit, STARTS, best_of};
use crate::error::EstimateError;
use crate::layout;
use crate::problem::FitProblem;
use crate::selection::{self, CorrelatedNoise, NoiseEstimate};
use crate::solver::{LmOptions, Termination};

pub use self::f_test::{
    EXPLORE_CHI2_TOLERANCE, EXPLORE_ITERATIONS, SCREEN_FRACTION, WALD_BAND, sequential_test, sequential_test_with,
    step_significant,
};

/// How the sequential procedure decides the number of point forces.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CountRule {
    /// Add forces while each added one lowers the RSS by more than noise explains: the F-test
    /// of [`selection::added_force_test`] at false-alarm rate `alpha` (default
    /// [`selection::DEFAULT_ALPHA`]).
    FTest {
        /// False-alarm rate of each test.
        alpha: f64,
    },
    /// The paper's rule (§II-D): the first count whose RMS is at most `rms_m` \[m\].
    Tolerance {
        /// RMS tolerance \[m\].
        rms_m: f64,
    },
}

impl CountRule {
    /// Check the rule: α in (0, 0.5], or a positive, finite tolerance.
    pub fn check(&self) -> Result<(), EstimateError> {
        match *self {
            Self::FTest { alpha } if !(alpha.is_finite() && alpha > 0.0 && alpha <= 0.5) => {
                Err(EstimateError::BadOption {
                    name: "alpha",
                    value: alpha.to_string(),
                    reason: "the F-test's false-alarm rate must lie in (0, 0.5], e.g. 0.01 (the default) or 0.05"
                        .into(),
                })
            }
            Self::Tolerance { rms_m } if !(rms_m.is_finite() && rms_m > 0.0) => Err(EstimateError::BadOption {
                name: "tolerance rms_m",
                value: rms_m.to_string(),
                reason: "must be a positive RMS in metres".into(),
            }),
            _ => Ok(()),
        }
    }
}

/// One tried count of the sequential procedure.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Stage {
    /// Number of point forces.
    pub terms: usize,
    /// RMS shape error \[m\].
    pub rms_m: f64,
    /// Residual sum of squares Σ|r_i|² \[m²\].
    pub rss_m2: f64,
    /// F statistic of this count against the one before (None for the first tried). Under the
    /// F-test rule a count is selected only if, besides, each of its forces is distinguishable
    /// from zero (see [`sequential_test`]).
    pub statistic: Option<f64>,
    /// Its p-value: the chance that noise alone lowers the RSS this much.
    pub p_value: Option<f64>,
    /// Whether this count was chosen.
    pub selected: bool,
    /// Not fitted: the RSS is the linearised scan's (the score test showed the count cannot be
    /// significant; [`sequential_test`]).
    pub screened: bool,
    /// Wall time spent on this count (its fits and scans) \[s\], on the estimate's own thread:
    /// fits run ahead on another core (the two-force count's pair starts) count only where it
    /// waited for them.
    pub elapsed_s: f64,
}

/// Result of the sequential procedure.
#[derive(Debug, Clone)]
pub struct Sequential {
    /// The accepted fit.
    pub fit: DiracFit,
    /// RMS of each N ≥ 1 tried \[m\].
    pub rms_by_terms_m: Vec<f64>,
    /// Every tried count (0 forces included under the F-test rule).
    pub stages: Vec<Stage>,
    /// The rule that chose the count.
    pub rule: CountRule,
    /// The tolerance used (the paper's rule only) \[m\].
    pub tolerance_m: Option<f64>,
    /// Whether the rule finished: the tolerance was reached, or (F-test) a further force was
    /// not significant before `max_forces`.
    pub reached: bool,
    /// The residual noise model of the selected fit (F-test rule only): whether its residuals
    /// are correlated along the rod, and how ([`CorrelatedNoise`]); the count test measured
    /// each added force against it.
    pub noise_correlation: Option<CorrelatedNoise>,
}

/// The stages of a list of fits (counts in order), each tested against the one before with the
/// floored noise estimate ([`NoiseEstimate::floored`]), or with the noise variance and dof
/// `against(terms)` that the test of the step to `terms` used; `selected` the chosen count;
/// `per_force` the unknowns of one force ([`FitProblem::params_per_force`]).
fn stages_of(
    noise: &NoiseEstimate,
    (fits, per_force): (&[(usize, f64)], usize),
    np: usize,
    selected: usize,
    against: impl Fn(usize) -> Option<(f64, f64)>,
) -> Vec<Stage> {
    let mut out: Vec<Stage> = Vec::with_capacity(fits.len());
    for (j, &(terms, rms_m)) in fits.iter().enumerate() {
        let rss_m2 = rms_m * rms_m * np as f64;
        let (statistic, p_value) = match j.checked_sub(1).map(|i| fits[i]) {
            Some((before, rms_b)) => {
                let rss_b = rms_b * rms_b * np as f64;
                let (f, p) = match against(terms) {
                    Some((var, dof)) => {
                        selection::added_force_test_against(var, dof, rss_b, rss_m2, per_force * (terms - before))
                    }
                    None => selection::added_force_test(noise, rss_b, rss_m2, per_force * (terms - before)),
                };
                (Some(f), Some(p))
            }
            None => (None, None),
        };
        out.push(Stage {
            terms,
            rms_m,
            rss_m2,
            statistic,
            p_value,
            selected: terms == selected,
            screened: false,
            elapsed_s: 0.0,
        });
    }
    out
}

/// Iterations after which an exploratory stage still above [`ABANDON_FACTOR`] × the tolerance
/// is given up.
const ABANDON_AFTER: usize = 15;
/// See [`ABANDON_AFTER`].
const ABANDON_FACTOR: f64 = 4.0;

/// §II-D: N = 1, 2, … point forces until the RMS shape error is at most `tolerance_m`.
///
/// When the best-ranked one-force start is abandoned (still above `ABANDON_FACTOR` × the
/// tolerance after `ABANDON_AFTER` iterations), the other one-force starts are deferred: the
/// joint pairs go first, and the remaining one-force starts run (and may still accept N = 1,
/// or seed greedy growth exactly as before) only if no pair reaches the tolerance. If a pair
/// does, `rms_by_terms_m[0]` is the abandoned first start's RMS.
pub fn sequential(
    problem: &FitProblem,
    tolerance_m: f64,
    max_forces: usize,
    opts: &LmOptions,
) -> Result<Sequential, EstimateError> {
    let l = problem.rod.length_m;
    let mut rms_by_terms_m = Vec::new();
    // A stage with fewer than `max_forces` forces whose fit is still far above the tolerance
    // after a few iterations is abandoned: it cannot be accepted, and it only seeds the next
    // stage (converging such a mis-specified fit fully takes up to 100 iterations).
    let stage = |n: usize| {
        if n < max_forces {
            LmOptions { abandon: Some((ABANDON_AFTER, ABANDON_FACTOR * tolerance_m)), ..*opts }
        } else {
            *opts
        }
    };
    // One scan of the unloaded model ranks both the one-force starts and the pairs.
    let scan = linear_scan(problem, None)?;
    let singles = scan.single_starts(l, false, STARTS);
    let (first, mut deferred) = singles.split_at(singles.len().min(1));
    let mut one = Best::default();
    one.run(problem, 1, first, None, tolerance_m, &stage(1))?;
    let abandoned = one.fit.as_ref().is_some_and(|f| f.report.termination == Termination::Abandoned);
    if !abandoned {
        one.run(problem, 1, deferred, None, tolerance_m, &stage(1))?;
        deferred = &[];
    }
    let mut fit = one.result(1)?;
    rms_by_terms_m.push(fit.rms_m());
    while fit.rms_m() > tolerance_m && fit.forces.len() < max_forces {
        let n = fit.forces.len() + 1;
        // Two forces: the best jointly fitted pairs of locations first (greedy growth misses
        // loads that only explain the shape together, a double bend), then greedy growth
        // from the one-force fit unless a pair already reached the tolerance.
        let pairs = if n == 2 {
            best_of(problem, 2, &scan.pair_starts(l, STARTS), None, tolerance_m, &stage(2)).ok()
        } else {
            None
        };
        let next = match pairs {
            Some(p) if p.rms_m() <= tolerance_m => p,
            pairs => {
                if !deferred.is_empty() {
                    // No pair reached the tolerance: finish the one-force stage first.
                    one.run(problem, 1, deferred, None, tolerance_m, &stage(1))?;
                    deferred = &[];
                    fit = one.result(1)?;
                    rms_by_terms_m[0] = fit.rms_m();
                    if fit.rms_m() <= tolerance_m {
                        break;
                    }
                }
                let greedy =
                    best_of(problem, n, &starts_after(problem, Some(&fit))?, Some(&fit), tolerance_m, &stage(n))?;
                match pairs {
                    Some(p) if p.rms_m() < greedy.rms_m() => p,
                    _ => greedy,
                }
            }
        };
        rms_by_terms_m.push(next.rms_m());
        fit = next;
    }
    let reached = fit.rms_m() <= tolerance_m;
    let noise = problem.observed.noise().floored(l);
    let tried: Vec<(usize, f64)> = rms_by_terms_m.iter().enumerate().map(|(k, &r)| (k + 1, r)).collect();
    let stages =
        stages_of(&noise, (&tried, problem.params_per_force()), problem.observed.len(), fit.forces.len(), |_| None);
    Ok(Sequential {
        fit,
        rms_by_terms_m,
        stages,
        rule: CountRule::Tolerance { rms_m: tolerance_m },
        tolerance_m: Some(tolerance_m),
        reached,
        noise_correlation: None,
    })
}

/// The sequential procedure under `rule`: the paper's tolerance ([`sequential`]) or the
/// F-test ([`sequential_test`]).
pub fn select(
    problem: &FitProblem,
    rule: CountRule,
    max_forces: usize,
    opts: &LmOptions,
) -> Result<Sequential, EstimateError> {
    // No more forces than the points support (layout::max_forces).
    let base = problem.fixed_unknowns();
    let per_force = problem.unknowns_per_force();
    let max_forces = max_forces.min(layout::max_forces(problem.observed.len(), base, per_force));
    if max_forces == 0 {
        return Err(EstimateError::BadOption {
            name: "points",
            value: problem.observed.len().to_string(),
            reason: format!("too few observed points for one point force ({} unknowns)", base + per_force),
        });
    }
    match rule {
        CountRule::Tolerance { rms_m } => sequential(problem, rms_m, max_forces, opts),
        CountRule::FTest { alpha } => sequential_test(problem, alpha, max_forces, opts),
    }
}
