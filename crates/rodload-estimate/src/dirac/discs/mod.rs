//! Point forces at known candidate locations: the discs of a tendon-driven robot
//! (`estimate --at-discs`, issue 28 part 4; docs/tendons.md, "Priors: loads at discs").
//!
//! Every point force of eq. (8) sits at one of the discs s_1 … s_D (those at or beyond the
//! keep-out): its location is a discrete choice, not the fitted σ(β) of eq. (10). The unknowns of
//! a fit are the registration, the offsets α and the components (c_x, c_y) of each force
//! ([`fit_held`]); the discs are chosen by a search ([`search`]): greedy addition, then
//! coordinate re-choice of each force's disc given the others, to a fixed point. Two forces
//! never share a disc.
//!
//! The count: the sequential F-test of each added force as for sliding forces, with q = 2
//! parameters per force (the location is not a continuous parameter),
//!
//! ```text
//! F = (RSS_{K−1} − RSS_K) / (2 v̂_max)  ~  F(2, ν̂)   under "K − 1 forces suffice"
//! ```
//! Choosing the best of the free discs is a selection: the statistic of the best disc is the
//! largest of D − K + 1 correlated F statistics, so the false-alarm rate exceeds α (measured in
//! docs/tendons.md). How sure each disc is: for every force the RSS with it at each other free
//! disc, the others held, as Δχ² = ΔRSS / c (c the noise scale of the adequacy test) and the
//! likelihood weight w_d = exp(−Δχ²_d / 2) / Σ exp(−Δχ²/2) ([`DiscChoice`]).

mod fit;
mod search;

use std::time::Instant;

use serde::Serialize;

pub use fit::{HeldFit, fit_held, unloaded};
pub use search::{MAX_SWEEPS, Searched, brute_force, search};

use super::{CountRule, EXPLORE_CHI2_TOLERANCE, Sequential, Stage};
use crate::conditioning::FitUncertainty;
use crate::error::EstimateError;
use crate::layout;
use crate::problem::FitProblem;
use crate::selection;
use crate::solver::LmOptions;

/// Parameters per force at a disc: c_x and c_y (the location is chosen, not fitted).
pub const PARAMS_PER_DISC_FORCE: usize = 2;

/// The search's fits stop once an accepted step after this many iterations lowers the cost by
/// less than [`EXPLORE_CHI2_TOLERANCE`] χ² units (the held fit is linear in the components to
/// first order); the selected fit is then finished with the caller's options.
const SEARCH_TAIL_AFTER: usize = 5;

/// A search fit is given up after this many iterations when its RMS is still above
/// [`SEARCH_ABANDON_FACTOR`] × the default tolerance (1.3 × the noise RMS).
const SEARCH_ABANDON_AFTER: usize = 10;
/// See [`SEARCH_ABANDON_AFTER`].
const SEARCH_ABANDON_FACTOR: f64 = 4.0;

/// The spreads of [`ForceAtDisc`] run over the discs within the location's profile-likelihood
/// confidence set at this level: Δχ² ≤ χ²₁(1 − α), 3.84 at α = 5 %.
pub const DISC_SET_ALPHA: f64 = 0.05;

/// The discs a prior places the forces at.
#[derive(Debug, Clone, PartialEq)]
pub struct DiscPrior {
    /// Every disc's arc length, ascending \[m\].
    pub discs_s_m: Vec<f64>,
    /// The index in `discs_s_m` of each candidate: the discs at or beyond the keep-out.
    pub candidates: Vec<usize>,
}

impl DiscPrior {
    /// The prior of discs at `discs_s_m` on `problem`'s rod: each finite and in (0, L], sorted
    /// and distinct; the candidates are those at or beyond `problem.keep_out_m` (the keep-out
    /// applies as to sliding forces: a force next to the clamp trades against the base pose).
    pub fn new(problem: &FitProblem, discs_s_m: &[f64]) -> Result<Self, EstimateError> {
        let l = problem.rod.length_m;
        let bad = |value: String, reason: String| EstimateError::BadOption { name: "at discs", value, reason };
        if discs_s_m.is_empty() {
            return Err(bad(
                "no discs".into(),
                "the rod file has no [discs] (count, mass_kg): loads at discs need the discs".into(),
            ));
        }
        let mut s = discs_s_m.to_vec();
        if let Some(x) = s.iter().find(|x| !(x.is_finite() && **x > 0.0 && **x <= l)) {
            return Err(bad(format!("a disc at {x} m"), format!("every disc must lie in (0, {l}] m")));
        }
        s.sort_by(f64::total_cmp);
        if s.windows(2).any(|w| w[1] - w[0] <= 1e-9 * l) {
            return Err(bad("two discs at one place".into(), "the discs must be distinct".into()));
        }
        let candidates: Vec<usize> = (0..s.len()).filter(|&i| s[i] >= problem.keep_out_m).collect();
        if candidates.is_empty() {
            return Err(bad(
                format!("{} discs", s.len()),
                format!(
                    "every disc lies within the keep-out of {:.4} m from the clamp, where no force is fitted: lower \
                     `--keep-out-m`",
                    problem.keep_out_m
                ),
            ));
        }
        Ok(Self { discs_s_m: s, candidates })
    }

    /// The candidates' arc lengths \[m\].
    pub fn candidates_s_m(&self) -> Vec<f64> {
        self.candidates.iter().map(|&i| self.discs_s_m[i]).collect()
    }
}

/// One disc a force could sit at, the other forces held at theirs.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct DiscAlternative {
    /// The disc's number k (1-based, in the ascending list of discs).
    pub disc: usize,
    /// Its arc length \[m\].
    pub s_m: f64,
    /// Σ|r_i|² with the force there \[m²\].
    pub rss_m2: f64,
    /// (RSS − the least RSS of this force's discs) / c.
    pub delta_chi2: f64,
    /// exp(−Δχ²/2), normalised over this force's discs.
    pub weight: f64,
    /// The force's |c| with it there \[N\].
    pub magnitude_n: f64,
}

/// One force's disc and how sure it is.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ForceAtDisc {
    /// Its disc's number k (1-based).
    pub disc: usize,
    /// Its arc length \[m\].
    pub s_m: f64,
    /// The chosen disc's likelihood weight among the force's discs.
    pub weight: f64,
    /// Every candidate disc no other force holds (its own included), by arc length.
    pub alternatives: Vec<DiscAlternative>,
    /// (Σ_d w_d (s_d − s)² / Σ_d w_d)^½ over the alternatives within the location's 95 %
    /// profile-likelihood set (Δχ² ≤ 3.84, [`DISC_SET_ALPHA`]): the spread of the location over
    /// the discs \[m\].
    pub s_spread_m: f64,
    /// (Σ_d w_d (|c_d| − |c|)² / Σ_d w_d)^½ over the same discs \[N\]: the part of the
    /// magnitude's 1-σ from the doubt about the disc ([`DiscChoice::averaged`]).
    pub magnitude_spread_n: f64,
}

/// What the prior chose.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DiscChoice {
    /// Every disc's arc length \[m\].
    pub discs_s_m: Vec<f64>,
    /// The candidates' arc lengths (beyond the keep-out) \[m\].
    pub candidates_s_m: Vec<f64>,
    /// The selected forces by arc length.
    pub forces: Vec<ForceAtDisc>,
    /// Held fits the search ran over all counts.
    pub fits: usize,
}

impl DiscChoice {
    /// The loads' uncertainty `held` (the locations held, [`HeldFit::uncertainty`]) averaged
    /// over each force's discs by their weights w_d (a mixture over the discs, each with the
    /// chosen disc's σ), about the reported magnitude |c|:
    ///
    /// ```text
    /// σ_|c|² = σ_held² + Σ_d w_d (|c_d| − |c|)² / Σ_d w_d      (ForceAtDisc::magnitude_spread_n)
    /// ```
    /// with |c_d| the force's magnitude fitted at disc d, the others held, over the discs of
    /// the location's 95 % profile-likelihood set (Δχ²_d ≤ χ²₁(0.95) = 3.84): a disc the data
    /// reject can still hold a weight of 10⁻³ and, next to the clamp where the base pose
    /// absorbs most of its effect, a force of newtons that would swamp the σ. Where one disc has
    /// all the weight it is the held σ; where neighbouring discs share it, the doubt about the
    /// disc enters (docs/tendons.md, "Priors: loads at discs"). The location keeps no σ
    /// (`s_sd_m` None: it is a choice); its spread over the discs is
    /// [`ForceAtDisc::s_spread_m`].
    pub fn averaged(&self, mut held: FitUncertainty) -> FitUncertainty {
        for (load, force) in held.loads.iter_mut().zip(&self.forces) {
            load.magnitude_sd_n = load.magnitude_sd_n.hypot(force.magnitude_spread_n);
        }
        held
    }
}

/// The fit at discs and how it was chosen.
#[derive(Debug, Clone)]
pub struct AtDiscs {
    /// The selected fit (its evaluation with the full layout's Jacobian) and its stages.
    pub seq: Sequential,
    /// The selected fit with its evaluation's held Jacobian (for σ with the locations held).
    pub held: HeldFit,
    /// The discs chosen.
    pub choice: DiscChoice,
}

/// Fit forces at the discs of `prior`: `forces` forces (`rule` None), or at most `forces`, the
/// count chosen by `rule` (module docs), with at most one force per candidate disc and no more than the points support
/// (2 unknowns a force within [`layout::max_globals`]).
pub fn select_at_discs(
    problem: &FitProblem,
    prior: &DiscPrior,
    (rule, forces): (Option<CountRule>, usize),
    opts: &LmOptions,
) -> Result<AtDiscs, EstimateError> {
    let cands = prior.candidates_s_m();
    let most = limits(problem, cands.len(), rule, forces)?;
    let grown = grow(problem, &cands, (rule, most), opts)?;
    let selected = grown.selected;
    let held = finish(problem, &cands, &grown.fits[selected], opts)?;
    let choice = choice(problem, prior, &held, grown.searched[selected].as_ref(), &grown.searched);
    let stages = if rule.is_none() { Vec::new() } else { grown.stages(problem) };
    let full = held.clone().full_jacobian(problem)?;
    let rms_by_terms_m = if rule.is_none() {
        vec![full.fit.rms_m()]
    } else {
        grown.fits.iter().skip(1).map(|f| f.fit.rms_m()).collect()
    };
    let seq = Sequential {
        fit: full.fit,
        rms_by_terms_m,
        stages,
        rule: rule.unwrap_or(CountRule::FTest { alpha: selection::DEFAULT_ALPHA }),
        tolerance_m: match rule {
            Some(CountRule::Tolerance { rms_m }) => Some(rms_m),
            _ => None,
        },
        reached: grown.reached,
        noise_correlation: None,
    };
    Ok(AtDiscs { seq, held, choice })
}

/// The most forces to try: no more than the candidates, the points support, or `wanted`; a
/// fixed count (`rule` None) beyond that is refused.
fn limits(
    problem: &FitProblem,
    candidates: usize,
    rule: Option<CountRule>,
    wanted: usize,
) -> Result<usize, EstimateError> {
    let np = problem.observed.len();
    let nb = layout::BaseParams::of(problem.base_known).len();
    let limit = layout::max_globals(np).saturating_sub(nb) / PARAMS_PER_DISC_FORCE;
    let most = wanted.min(candidates).min(limit);
    if (rule.is_none() && most < wanted) || wanted == 0 {
        return Err(EstimateError::TooLarge {
            name: "terms",
            value: wanted,
            max: most,
            reason: format!(
                "forces at distinct discs: {candidates} candidate discs beyond the keep-out, and {np} points support \
                 {limit} forces at discs ({PARAMS_PER_DISC_FORCE} unknowns each)"
            ),
        });
    }
    Ok(most)
}

/// The options of the search's fits: a fit still far above the noise after a few iterations
/// cannot be the best disc (the best is at the noise when the count suffices; ill-conditioned
/// sets near the clamp creep for tens of iterations).
fn search_options(problem: &FitProblem, opts: &LmOptions) -> LmOptions {
    let np = problem.observed.len();
    let far_m = SEARCH_ABANDON_FACTOR * super::default_tolerance_m(&problem.observed);
    LmOptions {
        max_iterations: super::EXPLORE_ITERATIONS.min(opts.max_iterations),
        abandon: Some((SEARCH_ABANDON_AFTER, far_m)),
        tail_tolerance: Some((SEARCH_TAIL_AFTER, selection::chi2_cost_tolerance(EXPLORE_CHI2_TOLERANCE, np))),
        ..*opts
    }
}

/// The counts grown by [`grow`]: each count's best fit (0 = unloaded) and search, its wall
/// time, the selected count and whether the rule finished.
struct Grown {
    fits: Vec<HeldFit>,
    searched: Vec<Option<Searched>>,
    elapsed: Vec<f64>,
    selected: usize,
    reached: bool,
}

impl Grown {
    /// The F-test of count k against k − 1 (statistic, p-value), q = 2.
    fn test(&self, problem: &FitProblem, k: usize) -> (f64, f64) {
        let noise = problem.observed.noise().floored(problem.rod.length_m);
        let (before, after) = (self.fits[k - 1].rss_m2(), self.fits[k].rss_m2());
        selection::added_force_test(&noise, before, after, PARAMS_PER_DISC_FORCE)
    }

    /// Every count tried, tested against the one before.
    fn stages(&self, problem: &FitProblem) -> Vec<Stage> {
        let np = problem.observed.len();
        (0..self.fits.len())
            .map(|k| {
                let (statistic, p_value) = if k > 0 { Some(self.test(problem, k)).unzip() } else { (None, None) };
                let rss_m2 = self.fits[k].rss_m2();
                Stage {
                    terms: k,
                    rms_m: (rss_m2 / np as f64).sqrt(),
                    rss_m2,
                    statistic,
                    p_value,
                    selected: k == self.selected,
                    screened: false,
                    elapsed_s: self.elapsed[k],
                }
            })
            .collect()
    }
}

/// Counts 0, 1, … up to `most` searched in turn (each from the one before) until the rule
/// (None: a fixed count, every count up to `most`) stops.
fn grow(
    problem: &FitProblem,
    cands: &[f64],
    (rule, most): (Option<CountRule>, usize),
    opts: &LmOptions,
) -> Result<Grown, EstimateError> {
    let search_opts = search_options(problem, opts);
    let t0 = Instant::now();
    let fits = vec![unloaded(problem, opts)?];
    let mut g =
        Grown { fits, searched: vec![None], elapsed: vec![t0.elapsed().as_secs_f64()], selected: 0, reached: true };
    let tolerance = match rule {
        Some(CountRule::Tolerance { rms_m }) => Some(rms_m),
        _ => None,
    };
    for k in 1..=most {
        if tolerance.is_some_and(|t| k > 1 && g.fits[k - 1].fit.rms_m() <= t) {
            break;
        }
        let t = Instant::now();
        let s = match search(problem, cands, &g.fits[k - 1], &search_opts) {
            Ok(s) => s,
            // No fit of one more force: the data do not support it (as a screened count).
            Err(EstimateError::NoStart { .. } | EstimateError::Solve(_)) if rule.is_some() => break,
            Err(e) => return Err(e),
        };
        g.fits.push(s.fit.clone());
        g.searched.push(Some(s));
        g.elapsed.push(t.elapsed().as_secs_f64());
        if let Some(CountRule::FTest { alpha }) = rule
            && g.test(problem, k).1 >= alpha
        {
            break;
        }
        g.selected = k;
        // The last count was significant and one more cannot be tried.
        g.reached = !(k == most && matches!(rule, Some(CountRule::FTest { .. })));
    }
    if let Some(t) = tolerance {
        g.reached = g.fits[g.selected].fit.rms_m() <= t;
    }
    Ok(g)
}

/// The selected fit `fit` refitted at its discs with the caller's options (the search's fits
/// stop at the χ² tail tolerance).
fn finish(problem: &FitProblem, cands: &[f64], fit: &HeldFit, opts: &LmOptions) -> Result<HeldFit, EstimateError> {
    if fit.discs.is_empty() {
        return Ok(fit.clone());
    }
    fit_held(problem, cands, &fit.discs, (fit, &fit.components()), opts)
}

/// The [`DiscChoice`] of the selected fit `held` (`at`: the search that found it, None for no
/// force; `all`: every count's search, for the number of fits).
fn choice(
    problem: &FitProblem,
    prior: &DiscPrior,
    held: &HeldFit,
    at: Option<&Searched>,
    all: &[Option<Searched>],
) -> DiscChoice {
    let c = problem.observed.noise().floored(problem.rod.length_m).scale_m2().max(f64::MIN_POSITIVE);
    let disc_of = |d: usize| prior.candidates[d];
    let components = held.components();
    // χ²₁(1 − α) = F(1, ∞)'s critical value.
    let set_chi2 = selection::f_critical(DISC_SET_ALPHA, 1.0, f64::INFINITY);
    let mut forces: Vec<ForceAtDisc> = held
        .discs
        .iter()
        .enumerate()
        .map(|(i, &own)| {
            // The force's own disc at the final fit's magnitude; the others at the search's.
            let magnitude = components[i].0.hypot(components[i].1);
            let row: Vec<(usize, f64, f64)> = at
                .map(|s| {
                    let at_disc = |d: usize, r: Option<f64>| {
                        let m = if d == own { Some(magnitude) } else { s.magnitude_n[i][d] };
                        r.zip(m).map(|(r, m)| (d, r, m))
                    };
                    s.rss_m2[i].iter().enumerate().filter_map(|(d, r)| at_disc(d, *r)).collect()
                })
                .unwrap_or_default();
            let least = row.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
            let total: f64 = row.iter().map(|&(_, r, _)| (-(r - least) / (2.0 * c)).exp()).sum();
            let alternatives: Vec<DiscAlternative> = row
                .iter()
                .map(|&(d, r, magnitude_n)| {
                    let delta_chi2 = (r - least) / c;
                    let weight = (-0.5 * delta_chi2).exp() / total;
                    let k = disc_of(d);
                    DiscAlternative { disc: k + 1, s_m: prior.discs_s_m[k], rss_m2: r, delta_chi2, weight, magnitude_n }
                })
                .collect();
            let k = disc_of(own);
            let s_m = prior.discs_s_m[k];
            let weight = alternatives.iter().find(|a| a.disc == k + 1).map_or(1.0, |a| a.weight);
            // Over the discs of the location's 95 % profile-likelihood set, their weights
            // renormalised (a disc beyond it, next to the clamp, can carry a force of newtons).
            let set: Vec<&DiscAlternative> = alternatives.iter().filter(|a| a.delta_chi2 <= set_chi2).collect();
            let mass: f64 = set.iter().map(|a| a.weight).sum();
            let spread = |x: &dyn Fn(&DiscAlternative) -> f64| {
                (set.iter().map(|a| a.weight * x(a) * x(a)).sum::<f64>() / mass.max(f64::MIN_POSITIVE)).sqrt()
            };
            let s_spread_m = spread(&|a| a.s_m - s_m);
            let magnitude_spread_n = spread(&|a| a.magnitude_n - magnitude);
            ForceAtDisc { disc: k + 1, s_m, weight, alternatives, s_spread_m, magnitude_spread_n }
        })
        .collect();
    forces.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
    DiscChoice {
        discs_s_m: prior.discs_s_m.clone(),
        candidates_s_m: prior.candidates_s_m(),
        forces,
        fits: all.iter().flatten().map(|s| s.fits).sum(),
    }
}
