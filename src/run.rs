//! The main job: simulate each scenario, estimate its loads and score the estimate
//! (`rodload run`), with both load models. Its tables (the paper's Tables I and II, `loads.csv`,
//! `summary.md`) are built in `report::run_tables`, its pictures in `report::pictures`.

use anyhow::Context;
use nalgebra::Vector3;
use std::path::{Path, PathBuf};

use crate::estimate::{Candidate, FourierPenalty};
use crate::metrics::{self, PointForce};
use crate::scenario::Scenario;
use crate::trial::{self, Fitted, TrialModel};
use crate::truth;

/// One scored estimate.
#[derive(Debug, Clone)]
pub struct CaseResult {
    /// Scenario name.
    pub name: String,
    /// The pegs that touch nothing ([`crate::engine::idle_pegs`]): `run` warns of them.
    pub idle_pegs: Vec<String>,
    /// Rod length \[m\].
    pub length_m: f64,
    /// Observation seed.
    pub seed: u64,
    /// True loads (contacts and point loads), by arc length.
    pub truth: Vec<PointForce>,
    /// Estimated forces, by arc length.
    pub estimate: Vec<PointForce>,
    /// RMS shape error of the fit \[m\].
    pub rms_m: f64,
    /// The score.
    pub score: metrics::Score,
    /// Whether the fit converged and reached its tolerance.
    pub converged: bool,
    /// Wall time of the estimate \[s\].
    pub elapsed_s: f64,
    /// The Fourier estimate (order 21, default roughness penalty).
    pub fourier: FourierResult,
    /// True base force |n(0)| \[N\] (every load's resultant for a free tip, distributed ones
    /// included).
    pub base_force_true_n: f64,
    /// Dirac fit: |n(0)| \[N\], its 1-σ, and whether the fit explains the data.
    pub base_force: BaseForce,
    /// Dirac fit: distance of the fitted base position from the true (registered) one \[m\].
    pub base_position_err_m: f64,
    /// Dirac fit: 1-σ uncertainties of the estimated forces, by arc length.
    pub uncertainties: Vec<crate::estimate::LoadUncertainty>,
    /// Dirac fit: RMS distance of the fitted shape from the noise-free truth at the observed
    /// points, normal to the rod \[m\] (the paper could only report the distance to the noisy
    /// data).
    pub shape_err_m: f64,
    /// The Dirac fit's BIC score.
    pub candidate: Candidate,
}

impl CaseResult {
    /// What `--model auto` chooses here: `"dirac"` or `"fourier"` by the BIC of the two estimates
    /// ([`crate::estimate::prefers_fourier`]), as [`crate::estimate::Outcome::of`] does.
    pub fn auto_model(&self) -> &'static str {
        if crate::estimate::prefers_fourier(&self.candidate, &self.fourier.candidate) { "fourier" } else { "dirac" }
    }
}

/// A fit's base force |n(0)| with its 1-σ, and its adequacy.
#[derive(Debug, Clone, Copy)]
pub struct BaseForce {
    /// |n(0)| \[N\].
    pub n: f64,
    /// 1-σ \[N\].
    pub sd_n: Option<f64>,
    /// The adequacy test's verdict.
    pub adequate: bool,
}

impl BaseForce {
    fn of(t: &trial::Trial) -> Self {
        Self { n: t.base_force_n(), sd_n: t.resultant_sd_n, adequate: t.adequacy.consistent }
    }
}

/// The Fourier model's estimate, reported as the paper does.
#[derive(Debug, Clone)]
pub struct FourierResult {
    /// RMS shape error \[m\].
    pub rms_m: f64,
    /// The highest peaks of |f| (as many as true loads), with their lobe integrals.
    pub peaks: Vec<PointForce>,
    /// ∫ f ds over the rod \[N\].
    pub resultant_n: Vector3<f64>,
    /// Location errors of the matched peaks and the resultant error.
    pub score: metrics::Score,
    /// Wall time \[s\].
    pub elapsed_s: f64,
    /// 1-σ uncertainties of the reported peaks, by arc length.
    pub uncertainties: Vec<crate::estimate::LoadUncertainty>,
    /// Its base force and adequacy.
    pub base_force: BaseForce,
    /// The chosen Fourier candidate (order, variant) and its BIC.
    pub candidate: Candidate,
}

/// Fourier order of the main job (the paper's choice); it lives with the estimator.
pub use crate::estimate::FOURIER_ORDER;

/// Scenario files named by `paths` (files, or directories of `*.toml`), sorted.
pub fn scenario_files(paths: &[PathBuf]) -> anyhow::Result<Vec<PathBuf>> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut here: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("reading {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| f.extension().is_some_and(|x| x == "toml"))
                .collect();
            here.sort();
            files.extend(here);
        } else {
            files.push(p.clone());
        }
    }
    Ok(files)
}

/// Simulate, estimate (sequential sliding Dirac and Fourier) and score one scenario for one
/// seed; with `figure`, also draw the paper's Fig. 4 style picture there. `engine` overrides
/// the scenario's `[engine] kind` (`run --engine`).
pub fn run_case(
    path: &Path,
    seed: u64,
    figure: Option<&Path>,
    engine: Option<crate::engine::EngineKind>,
) -> anyhow::Result<Option<CaseResult>> {
    let mut sc = Scenario::from_path(path)?;
    if let Some(kind) = engine {
        sc = sc.with_engine(kind);
    }
    sc.observation.seed = seed;
    let mut gt = truth::solve(&sc).with_context(|| format!("simulating {}", path.display()))?;
    if !sc.cameras.is_empty() {
        // A photographed scenario (issue 25): photograph → extract replaces the noise on points.
        gt.observation = crate::render::observe_scenario(&sc, &gt, &sc.observation)?;
    }
    let obs = &gt.observation;
    let d = trial::run(&sc, &gt, obs, &TrialModel::Dirac { rule: trial::DEFAULT_COUNT_RULE, max_forces: 6 })?;
    // The paper's order, lowered to what the observed points support (estimate::layout::max_globals).
    let order = crate::estimate::default_fourier_order_for(
        obs.points_m.len(),
        crate::estimate::BaseParams::of(sc.base_known).len(),
    )
    .max(1);
    let f = trial::run(&sc, &gt, obs, &TrialModel::FourierAuto { order, penalty: FourierPenalty::DEFAULT })?;
    let (Fitted::Dirac(seq), Fitted::Fourier(ff)) = (&d.fitted, &f.fitted) else {
        unreachable!("trial::run returns the model it was asked for")
    };
    if let Some(fig) = figure {
        let pic = crate::report::pictures::run_picture(&sc, seed, &d, seq, ff);
        crate::report::plot::estimate_png(fig, &pic)?;
    }
    let fourier = FourierResult {
        rms_m: f.rms_m,
        peaks: f.estimate.clone(),
        resultant_n: f.resultant_n,
        score: f.score.clone(),
        elapsed_s: f.elapsed_s,
        uncertainties: f.uncertainties.clone(),
        base_force: BaseForce::of(&f),
        candidate: f.candidate.clone(),
    };
    Ok(Some(CaseResult {
        name: sc.name.clone(),
        idle_pegs: crate::engine::idle_pegs(&sc, &gt),
        length_m: sc.rod.length_m,
        seed,
        truth: d.truth.clone(),
        estimate: d.estimate.clone(),
        rms_m: d.rms_m,
        score: d.score.clone(),
        converged: d.converged,
        elapsed_s: d.elapsed_s,
        fourier,
        base_force_true_n: gt.solution.base_force_n.norm(),
        base_force: BaseForce::of(&d),
        base_position_err_m: d.base_position_err_m,
        uncertainties: d.uncertainties.clone(),
        shape_err_m: d.shape_err_m,
        candidate: d.candidate.clone(),
    }))
}

/// The tables of `rodload run` (built in `report::run_tables`), under their former paths.
pub use crate::report::run_tables::{loads_table, summary, write_tables};
