//! Command-line definitions (clap). No logic here.
// The field docs are clap's help text, where `[m]` is the unit notation and `[rod]` a TOML
// table, not links.
#![allow(rustdoc::broken_intra_doc_links)]

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand, ValueEnum};

use crate::estimate::{FourierPenalty, Steps};
use crate::sweep::grid::{DiracRule, Shard, SweepModel};

/// Load models of `estimate`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum ModelArg {
    /// Sliding Dirac deltas (point forces, eq. 8).
    Dirac,
    /// Truncated Fourier series (eq. 7).
    Fourier,
    /// Both, the one with the lower BIC chosen (JSON `selection`; docs/model-selection.md).
    Auto,
}

/// `--terms`: a count, or `auto`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Terms {
    /// Chosen from the data (the sequential procedure; the Fourier order by BIC).
    Auto,
    /// Exactly this many point forces, or this Fourier order.
    Count(usize),
}

impl Terms {
    /// The count, None for `auto`.
    pub fn count(self) -> Option<usize> {
        match self {
            Self::Auto => None,
            Self::Count(n) => Some(n),
        }
    }
}

/// Parse `--terms`: `auto` or a non-negative integer.
fn parse_terms(s: &str) -> Result<Terms, String> {
    if s.eq_ignore_ascii_case("auto") {
        return Ok(Terms::Auto);
    }
    s.parse::<usize>().map(Terms::Count).map_err(|e| format!("`{s}` is neither `auto` nor a count ({e})"))
}

/// Parse `--steps`: `auto` or a count.
fn parse_steps(s: &str) -> Result<Steps, String> {
    if s.eq_ignore_ascii_case("auto") {
        return Ok(Steps::Auto);
    }
    s.parse::<usize>().map(Steps::Fixed).map_err(|e| format!("`{s}` is neither `auto` nor a step count ({e})"))
}

/// Parse `--direction`: three finite numbers `x,y,z`, not all zero (a world-frame direction,
/// normalised by the estimator).
pub fn parse_direction(s: &str) -> Result<[f64; 3], String> {
    let parts: Vec<&str> = s.split(',').map(str::trim).collect();
    if parts.len() != 3 {
        return Err(format!("`--direction {s}`: give three components x,y,z (e.g. 0,0,-1), not {}", parts.len()));
    }
    let mut d = [0.0; 3];
    for (v, p) in d.iter_mut().zip(&parts) {
        *v = p.parse::<f64>().map_err(|e| format!("`--direction {s}`: `{p}` is not a number ({e})"))?;
        if !v.is_finite() {
            return Err(format!("`--direction {s}`: every component must be finite"));
        }
    }
    if d.iter().all(|&v| v == 0.0) {
        return Err(format!("`--direction {s}`: the zero vector has no direction"));
    }
    Ok(d)
}

/// Physics engines of `simulate`, `run` and `sweep` (override the scenario's `[engine] kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum EngineArg {
    /// Cosserat rod ODE + shooting, frictionless contact (the estimators' own model).
    Cosserat,
    /// rapier3d multibody chain of rigid capsules, Coulomb friction at the pegs.
    Rapier,
}

/// rodload: estimate the loads along a thin elastic rod from its observed shape.
#[derive(Debug, Parser)]
#[command(name = "rodload", version, about)]
pub struct Cli {
    /// What to do.
    #[command(subcommand)]
    pub command: Command,
}

/// The verbs.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Solve a scenario (peg contact included) and write DIR/shape.csv, truth.json,
    /// points.csv (the noisy observation), points_truth.csv and shape.png.
    Simulate {
        /// Scenario file (TOML).
        scenario: PathBuf,
        /// Output directory (created if missing).
        #[arg(long)]
        out: PathBuf,
        /// Observation seed (overrides `[observation] seed`).
        #[arg(long)]
        seed: Option<u64>,
        /// Turn on the scenario's `[gravity]` even where it has `enabled = false`.
        #[arg(long)]
        gravity: bool,
        /// Skip shape.png.
        #[arg(long)]
        no_plot: bool,
        /// Physics engine (overrides the scenario's `[engine] kind`; see docs/engines.md).
        #[arg(long, value_enum)]
        engine: Option<EngineArg>,
        /// Make warnings errors (exit 1, nothing written): a peg that touches nothing.
        #[arg(long)]
        strict: bool,
    },
    /// Estimate the loads along a rod from observed shape points (the paper's §II).
    Estimate(EstimateArgs),
    /// Photograph a scenario's true shape (the rod, pegs, pegboard, clamp; blur, sensor noise,
    /// 8-bit; PNG, or JPEG by the extension): docs/camera.md.
    Render(RenderArgs),
    /// Photograph + camera + rod → the rod's ordered points (points.csv, `x_m,y_m,z_m`, clamp
    /// to tip, metres, world frame): docs/camera.md.
    Extract(ExtractArgs),
    /// The main job: simulate each scenario, estimate its loads with both models (sequential
    /// sliding Dirac and Fourier N = 21), score against the truth, and write loads.csv (every
    /// load of any scenario: true, estimated, errors, 1-σ), the paper's table1.csv and
    /// table2.csv, and summary.md.
    Run {
        /// Scenario files or directories (default: scenarios/paper).
        paths: Vec<PathBuf>,
        /// Noise draws per scenario (seeds 1..=K).
        #[arg(long, default_value_t = 1)]
        seeds: u64,
        /// Output directory.
        #[arg(long, default_value = "results/paper")]
        out: PathBuf,
        /// Physics engine of the truth (overrides each scenario's `[engine] kind`; see
        /// docs/engines.md).
        #[arg(long, value_enum)]
        engine: Option<EngineArg>,
    },
    /// Sweep a grid (model × Fourier order × tolerance × noise × points × engine × friction ×
    /// segments × seeds) over scenarios:
    /// DIR/rows.csv (one row per trial, appended as it finishes; rerun to resume),
    /// DIR/summary.csv (per cell: mean, median, p05, p95), DIR/choose_n.csv, DIR/sweep.json.
    Sweep(Box<SweepArgs>),
    /// Join the directories of a sharded sweep into one (rows.csv, summary.csv, choose_n.csv).
    Merge {
        /// Shard directories.
        dirs: Vec<PathBuf>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
    },
    /// Redraw a sweep's plots from its summary.csv (PNG and SVG), without refitting.
    Plot {
        /// A sweep's summary.csv (or its directory).
        csv: PathBuf,
        /// Output directory (default: plots/ next to the CSV).
        #[arg(long)]
        out: Option<PathBuf>,
    },
    /// Compare a sweep summary with a baseline, per metric and cell; exit 1 on a regression.
    Regress {
        /// Baseline summary.csv (e.g. results/baseline/summary.csv).
        #[arg(long)]
        baseline: PathBuf,
        /// Current summary.csv.
        #[arg(long, default_value = "results/sweep/ci/summary.csv")]
        current: PathBuf,
        /// Tolerances (TOML); default: results/baseline/tolerances.toml next to the baseline
        /// if present, else built-in defaults.
        #[arg(long)]
        tolerances: Option<PathBuf>,
    },
    /// Track the loads of a moving rod frame by frame, each frame started from the last
    /// (docs/tracking.md): DIR/track.csv (one row per frame and load), DIR/track.jsonl and
    /// DIR/track.png (the timeline); `--frames -` reads stdin as it arrives and prints one JSON
    /// line per frame.
    Track(TrackArgs),
    /// Regenerate the paper's cases (Tables I and II, Fig. 5) as scenario files with pegs,
    /// and check that the contact solver reproduces each intended contact.
    PaperScenarios {
        /// Output directory, normally scenarios/paper.
        #[arg(long)]
        out: PathBuf,
    },
}

/// The options of `rodload estimate`.
#[derive(Debug, Clone, Args)]
pub struct EstimateArgs {
    /// Rod description: a scenario file; only [rod], [base] and the known loads (gravity;
    /// the tip wrench with --known-tip) are read, never its pegs or other loads.
    #[arg(long)]
    pub rod: PathBuf,
    /// Observed points, CSV with header `x_m,y_m,z_m` (or `x_m,z_m` / `y_m,z_m` for points in
    /// that plane; optionally then `sigma_m`, each point's 1-σ, as weights), ordered base to
    /// tip (with `--image`: where the extracted points are written, default IMAGE.points.csv).
    #[arg(long, required_unless_present = "image", default_value = IMAGE_POINTS, hide_default_value = true)]
    pub points: PathBuf,
    /// From a photograph: extract the points first (`rodload extract`).
    #[command(flatten)]
    pub photo: PhotoArgs,
    /// Load model: `dirac` (sliding point forces), `fourier`, or `auto` (both, the lower BIC).
    #[arg(long, value_enum)]
    pub model: ModelArg,
    /// Number of point forces (dirac) or Fourier order N; `auto` (the default): dirac runs the
    /// sequential procedure, fourier chooses the order and penalty by BIC among the sparse
    /// N = 21 fit and smooth fits of order 1-4.
    #[arg(long, value_parser = parse_terms)]
    pub terms: Option<Terms>,
    /// The paper's rule for the sequential procedure: stop at the first count whose RMS is at
    /// most this [m]. Default: the F-test of each added force at `--alpha`.
    #[arg(long, allow_negative_numbers = true)]
    pub tol_m: Option<f64>,
    /// False-alarm rate of the sequential procedure's F-test: a force is added only if noise
    /// alone lowers the residual this much with probability below alpha.
    #[arg(long, default_value_t = crate::estimate::DEFAULT_ALPHA, allow_negative_numbers = true)]
    pub alpha: f64,
    /// The clamp's pose is known: take it from the rod file's [base] (default: origin, rod
    /// along +z) instead of fitting it (also `[base] known = true` in the file).
    #[arg(long)]
    pub known_base: bool,
    /// Most point forces the sequential procedure tries.
    #[arg(long, default_value_t = 6)]
    pub max_terms: usize,
    /// Point forces are kept at least this far from the clamp, and the Fourier load is pulled
    /// to zero there [m]; default 5% of L; 0 switches both off.
    #[arg(long)]
    pub keep_out_m: Option<f64>,
    /// RK4 steps of the fit's forward model: `auto` (the coarsest whose discretisation error
    /// moves no estimate by more than 1 % of its σ, checked by step halving; JSON
    /// `integration`; docs/numerics.md) or a count (≥ 10).
    #[arg(long, default_value = "auto", value_parser = parse_steps)]
    pub steps: Steps,
    /// Treat the file's [tip] wrench as known (default: a free tip).
    #[arg(long)]
    pub known_tip: bool,
    /// Fourier: roughness penalty τ (a load derivative of E I/L³ costs τ² × the noise
    /// budget); 0 switches it off.
    #[arg(long, default_value_t = FourierPenalty::DEFAULT.tau, allow_negative_numbers = true)]
    pub roughness_tau: f64,
    /// Fourier: sparsity penalty ρ (a smoothed L1 norm of the load: a total load of E I/L²
    /// costs ρ × the noise budget); 0 switches it off.
    #[arg(long, default_value_t = FourierPenalty::DEFAULT.rho, allow_negative_numbers = true)]
    pub sparsity: f64,
    /// Fourier: refit with the lobes whose integral is below Z times its own 1-σ
    /// uncertainty pruned (their sparsity weight × 10); 0 switches pruning off. Only with
    /// `--sparsity` > 0.
    #[arg(long, default_value_t = FourierPenalty::DEFAULT.prune_z, allow_negative_numbers = true)]
    pub prune_z: f64,
    /// Write the JSON here instead of standard output.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Draw the data, the fitted shape and the estimated loads (the paper's Fig. 4) here.
    #[arg(long)]
    pub plot: Option<PathBuf>,
    /// Write the fitted rod's internal force n(s), moment m(s) and surface bending stress here
    /// (CSV, SI, global frame; the same table as the JSON's `profile`; docs/cli.md).
    #[arg(long)]
    pub profile: Option<PathBuf>,
    /// Dirac: probe non-uniqueness (refit from 2N + 2 perturbed starts; JSON key `probe`:
    /// the spread of the solutions within the tolerance).
    #[arg(long)]
    pub probe: bool,
    /// The sensor's noise, known: each coordinate's 1-σ [m] (an EM tracker's or a camera's
    /// specification). The count test, the adequacy test and the loads' σ use it instead of
    /// the noise estimated from the points, which 10-20 points cannot pin down. Not with a
    /// `sigma_m` column.
    #[arg(long, allow_negative_numbers = true)]
    pub noise_sd_m: Option<f64>,
    /// Dirac: every point force sits at one of the rod file's `[discs]` (s_k = k L / count,
    /// those beyond the keep-out): the location is chosen among the discs, not fitted; the
    /// JSON's `prior` says which and how sure (docs/tendons.md). Needs `--model dirac`.
    #[arg(long)]
    pub at_discs: bool,
    /// Do not print the human summary (loads ± 1σ, RMS against the noise, verdict) on stderr.
    #[arg(long)]
    pub quiet: bool,
    /// Fit a common scale κ of the rod file's tendon tensions with the loads: each `[[tendon]]`'s
    /// `tension_n` is the actuator's command, its tension κ × command (docs/tendons.md, T13).
    /// The JSON's `tension_scale` gives κ, its 1-σ and its correlations with the loads. Needs
    /// frictionless tendons; not with `--at-discs`.
    #[arg(long)]
    pub fit_tension: bool,
    /// Every point force along this known world direction `x,y,z` (normalised; e.g. `0,0,-1`
    /// for weights hung by ropes): F = a d with a signed magnitude a, 2 unknowns per force
    /// instead of 3; each load's `along_n` is a. Needs `--model dirac`; not with `--at-discs`.
    #[arg(long, value_parser = parse_direction, allow_hyphen_values = true, value_name = "X,Y,Z")]
    pub direction: Option<[f64; 3]>,
    /// Every point force's magnitude at most F [N] (> 0): a constraint of the fit (each step
    /// projected onto |F_k| ≤ F); each load's `at_bound` says whether it sits on it (its σ then
    /// from the free directions only). Needs `--model dirac`; not with `--at-discs`.
    #[arg(long, value_name = "F")]
    pub max_force_n: Option<f64>,
}

/// The options of `rodload track`.
#[derive(Debug, Clone, Args)]
pub struct TrackArgs {
    /// Rod description, as for `estimate --rod` (only [rod], [base] and the known loads are read).
    #[arg(long)]
    pub rod: PathBuf,
    /// Frames, CSV with header `frame,x_m,y_m,z_m`: the rows of a frame together, clamp to tip,
    /// frames in increasing order; `-` reads stdin as it arrives (end each frame with an empty
    /// line to have it estimated at once).
    #[arg(long, required_unless_present = "images", conflicts_with = "images")]
    pub frames: Option<PathBuf>,
    /// Photographs instead of `--frames`: a quoted pattern (`'run/*.png'`; `*`, `?` and `[…]`
    /// in any component), taken in sorted order as frames 0, 1, 2, …, each extracted as
    /// `rodload extract` does with `--camera`.
    #[arg(long, requires = "camera")]
    pub images: Option<String>,
    /// The photographs' camera file (rodload TOML, or OpenCV YAML / JSON).
    #[arg(long, requires = "images")]
    pub camera: Option<PathBuf>,
    /// Extraction method of `--images` (see `rodload extract`).
    #[arg(long, value_enum, default_value_t = MethodArg::Normal)]
    pub method: MethodArg,
    /// The rod's colour in `--images` (see `rodload extract --colour`).
    #[arg(long)]
    pub colour: Option<String>,
    /// Output directory: track.csv, track.jsonl, track.png (created if missing). Without it,
    /// one JSON line per frame goes to stdout.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Load model: `dirac` (sliding point forces), `fourier`, or `auto` (both at the first
    /// and every cold frame, the lower BIC).
    #[arg(long, value_enum, default_value = "dirac")]
    pub model: ModelArg,
    /// Number of point forces (dirac) or Fourier order N; `auto` (the default): chosen at
    /// each cold frame.
    #[arg(long, value_parser = parse_terms)]
    pub terms: Option<Terms>,
    /// False-alarm rate of the count test and of the tracker's tests.
    #[arg(long, default_value_t = crate::estimate::DEFAULT_ALPHA, allow_negative_numbers = true)]
    pub alpha: f64,
    /// Most point forces the sequential procedure tries.
    #[arg(long, default_value_t = 6)]
    pub max_terms: usize,
    /// The clamp's pose is known (as for `estimate`).
    #[arg(long)]
    pub known_base: bool,
    /// Treat the file's [tip] wrench as known.
    #[arg(long)]
    pub known_tip: bool,
    /// Keep-out near the clamp [m] (as for `estimate`).
    #[arg(long)]
    pub keep_out_m: Option<f64>,
    /// RK4 steps of the fit's forward model.
    #[arg(long, default_value_t = 100)]
    pub steps: usize,
    /// The sensor's noise, known: each coordinate's 1-σ [m] (an EM tracker's or a camera's
    /// specification). The count test, the adequacy test and the loads' σ use it instead of
    /// the noise estimated from the points, which 10-20 points cannot pin down. Not with a
    /// `sigma_m` column.
    #[arg(long, allow_negative_numbers = true)]
    pub noise_sd_m: Option<f64>,
    /// Iteration budget of a warm fit; one that needs more falls back to a cold estimate.
    #[arg(long, default_value_t = crate::estimate::DEFAULT_WARM_ITERATIONS)]
    pub max_iterations: usize,
    /// Estimate every frame from scratch (the reference for warm starts).
    #[arg(long)]
    pub cold: bool,
    /// Smooth the point forces over time (a Kalman filter, docs/tracking.md): the σ of a
    /// load's random walk in location per frame [m]. Off unless this or --smooth-force-n is
    /// given (the other is then 0).
    #[arg(long, allow_negative_numbers = true)]
    pub smooth_location_m: Option<f64>,
    /// Smoothing: the σ of the random walk of each force component per frame [N].
    #[arg(long, allow_negative_numbers = true)]
    pub smooth_force_n: Option<f64>,
    /// Smoothing's motion model: `random-walk` (each parameter wanders), or
    /// `constant-velocity` (its rate wanders; the two σ are then of the rates' change per
    /// frame): a load sliding steadily is followed without lag.
    #[arg(long, value_enum, default_value_t = MotionArg::RandomWalk)]
    pub smooth_motion: MotionArg,
    /// Track only every K-th frame (by frame number: 0, K, 2K, …): a slower camera, or K
    /// times the motion between frames.
    #[arg(long, default_value_t = 1, value_parser = clap::value_parser!(u64).range(1..))]
    pub every: u64,
    /// True loads per frame for the timeline, CSV `frame,load,s_m,force_x_n,force_y_n,force_z_n`
    /// (`simulate` of a scenario with [motion] writes it as frames_truth.csv).
    #[arg(long)]
    pub truth: Option<PathBuf>,
    /// A bad frame (bad rows, out of order, too few points, a failed fit) ends the run with
    /// exit 1; without it the frame is reported and skipped, and the run exits 1 at the end.
    #[arg(long)]
    pub strict: bool,
    /// Do not print the summary on stderr.
    #[arg(long)]
    pub quiet: bool,
}

/// The options of `rodload sweep`.
#[derive(Debug, Clone, Args)]
pub struct SweepArgs {
    /// Scenario files or directories (added to the config file's `scenarios`).
    pub paths: Vec<PathBuf>,
    /// A TOML file with a `[sweep]` table; its keys: scenarios, model, terms, dirac_rule, alpha,
    /// tol_factor, tol_m, noise_m, points, seeds, fourier_tau, fourier_sparsity,
    /// fourier_prune_z, max_forces, engine, friction, segments (lists where the flag takes a
    /// list). Flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Models: fourier, dirac, both (fourier and dirac), auto (`estimate --model auto`: point
    /// forces by the F-test or the Fourier family, the lower BIC), or all three.
    #[arg(long, value_enum)]
    pub model: Option<SweepModel>,
    /// Fourier orders N: a list and/or inclusive ranges, and `auto` (the order and penalty
    /// chosen by BIC, as `estimate --terms auto`), e.g. `1..40` or `5,21,auto`.
    #[arg(long)]
    pub terms: Option<String>,
    /// Count rules of the sequential Dirac cells, a list: `tolerance` (the paper's, with
    /// --tol-factor / --tol-m), `ftest` (each added force kept by the F-test at --alpha,
    /// default 1 %, `estimate --model dirac`'s default) or `tolerance,ftest` (default: tolerance).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub dirac_rule: Option<Vec<DiracRule>>,
    /// False-alarm rates α of the F-test, a list, e.g. `0.01,0.05`: one cell per α for the
    /// `ftest` Dirac cells and the `--model auto` cells (default 0.01; each in (0, 0.5]).
    #[arg(long, allow_hyphen_values = true)]
    pub alpha: Option<String>,
    /// Sequential tolerances as multiples of the data's noise estimate, e.g. `1,1.3,2`
    /// (default 1.3).
    #[arg(long)]
    pub tol_factor: Option<String>,
    /// Sequential tolerances in metres, e.g. `1e-4,2e-4`.
    #[arg(long)]
    pub tol_m: Option<String>,
    /// Observation noise sd [m], e.g. `4e-5,8e-5,1.6e-4` (default: each scenario's).
    #[arg(long)]
    pub noise_m: Option<String>,
    /// Numbers of observed points, e.g. `50,134` (default: each scenario's).
    #[arg(long)]
    pub points: Option<String>,
    /// Noise draws: seeds 1..=K.
    #[arg(long)]
    pub seeds: Option<u64>,
    /// Fourier roughness penalties τ, e.g. `0,0.001,0.003,0.01` (default 0.0001; 0: off).
    #[arg(long)]
    pub fourier_tau: Option<String>,
    /// Fourier sparsity penalties ρ, a list (default 0.03).
    #[arg(long)]
    pub fourier_sparsity: Option<String>,
    /// Fourier lobe-pruning significances z, a list (default 3; 0: off).
    #[arg(long)]
    pub fourier_prune_z: Option<String>,
    /// Engines of the truth, a list: `cosserat`, `rapier` or `cosserat,rapier` (default:
    /// each scenario's `[engine] kind`; see docs/engines.md).
    #[arg(long, value_enum, value_delimiter = ',')]
    pub engine: Option<Vec<EngineArg>>,
    /// Coulomb friction μ applied to every peg, a list, e.g. `0,0.1,0.3` (default: each
    /// peg's own; μ > 0 needs the rapier engine).
    #[arg(long)]
    pub friction: Option<String>,
    /// Rigid segments of the rapier chain, a list, e.g. `10,20,40` (default: each
    /// scenario's `[engine] segments`, 40).
    #[arg(long)]
    pub segments: Option<String>,
    /// Run only every M-th work item starting at the K-th (K/M, 1 ≤ K ≤ M), or `slurm`: K and
    /// M from a Slurm job array's SLURM_ARRAY_TASK_ID / _COUNT; join the shard directories
    /// with `rodload merge` (docs/cluster.md).
    #[arg(long)]
    pub shard: Option<Shard>,
    /// Worker threads (default: one per core).
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Also draw the plots (PNG and SVG) into DIR/plots.
    #[arg(long)]
    pub plot: bool,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

/// Smoothing motion models of `track` (`--smooth-motion`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MotionArg {
    /// Each load parameter is a random walk.
    RandomWalk,
    /// Each load parameter's rate is a random walk.
    ConstantVelocity,
}

impl From<MotionArg> for crate::estimate::Motion {
    fn from(m: MotionArg) -> Self {
        match m {
            MotionArg::RandomWalk => Self::RandomWalk,
            MotionArg::ConstantVelocity => Self::ConstantVelocity,
        }
    }
}

/// Extraction methods of `extract`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum MethodArg {
    /// Sub-pixel centres across the rod's local normal (chroma-weighted); the tip at half chroma.
    Normal,
    /// The paper's sliding window of rod-pixel centroids.
    Window,
}

/// The options of `rodload render`.
#[derive(Debug, Clone, Args)]
pub struct RenderArgs {
    /// Scenario file (TOML): its truth is drawn (rod, pegs, clamp).
    pub scenario: PathBuf,
    /// Camera file: rodload TOML (`[camera]`), or OpenCV YAML / JSON (docs/camera.md).
    #[arg(long)]
    pub camera: PathBuf,
    /// The photograph: `.png`, or `.jpg` / `.jpeg` (JPEG at `--jpeg-quality`).
    #[arg(long)]
    pub out: PathBuf,
    /// Optical blur: Gaussian σ [px].
    #[arg(long, default_value_t = 0.7)]
    pub blur_px: f64,
    /// Sensor noise: Gaussian σ per channel [8-bit steps].
    #[arg(long, default_value_t = 2.0)]
    pub noise_dn: f64,
    /// Seed of the sensor noise (ChaCha8; recorded in the sidecar JSON).
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Also draw a green mark on the board, away from the rod.
    #[arg(long)]
    pub distractor: bool,
    /// JPEG quality 1-100 (for a `.jpg` / `.jpeg` output).
    #[arg(long, default_value_t = 90)]
    pub jpeg_quality: u8,
    /// Also write the true centreline drawn (`x_m,y_m,z_m`, s = 0 … L) here.
    #[arg(long)]
    pub truth_out: Option<PathBuf>,
}

/// The options of `rodload extract`.
#[derive(Debug, Clone, Args)]
pub struct ExtractArgs {
    /// The photograph (PNG or JPEG); give `--image` twice (with two `--camera`) for two views
    /// of the rod: the 3D centreline by triangulation, no plane assumed.
    #[arg(long, required = true)]
    pub image: Vec<PathBuf>,
    /// Its camera file: rodload TOML (`[camera]`, optional `[segment]`), or OpenCV YAML / JSON;
    /// one per `--image`, in the same order.
    #[arg(long, required = true)]
    pub camera: Vec<PathBuf>,
    /// Rod description: a scenario file; only [rod] (length, diameter) and [base] (the clamp)
    /// are read.
    #[arg(long)]
    pub rod: PathBuf,
    /// Where to write the points (CSV `x_m,y_m,z_m`, clamp to tip).
    #[arg(long)]
    pub out: PathBuf,
    /// Ordering method.
    #[arg(long, value_enum, default_value_t = MethodArg::Normal)]
    pub method: MethodArg,
    /// The rod's colour, HSV: `H1-H2` (hue degrees) or `H1-H2,S1-S2,V1-V2` (saturation and
    /// value 0-1); default: the camera file's [segment], else green (75-165,0.25-1,0.12-1).
    #[arg(long)]
    pub colour: Option<String>,
    /// Normal of the rod's plane, `x,y,z` (default: through the clamp, containing the base
    /// axis, facing the camera as squarely as possible).
    #[arg(long, allow_hyphen_values = true)]
    pub plane_normal: Option<String>,
    /// Number of points, s = 0 … L (default: 98 for 0.2 m, 134 for 0.3 m, else 2.26 mm apart).
    #[arg(long)]
    pub points: Option<usize>,
    /// Longest gap in the rod's pixels that is bridged [px] (default: four rod widths, ≥ 12).
    #[arg(long)]
    pub max_gap_px: Option<f64>,
    /// Draw the rod's pixels, the search path and the points on the photograph here (PNG).
    #[arg(long)]
    pub debug: Option<PathBuf>,
}

/// `estimate --points`'s stand-in when `--image` is given without it: IMAGE with the
/// extension `.points.csv`.
pub const IMAGE_POINTS: &str = "IMAGE.points.csv";

/// `estimate --image … --camera …`: the photograph the points are extracted from.
#[derive(Debug, Clone, Args)]
pub struct PhotoArgs {
    /// A photograph (PNG or JPEG) to extract the points from, instead of reading `--points`;
    /// twice for two views (see `rodload extract`).
    #[arg(long, requires = "camera")]
    pub image: Vec<PathBuf>,
    /// The photograph's camera file (rodload TOML, or OpenCV YAML / JSON); one per `--image`.
    #[arg(long, requires = "image")]
    pub camera: Vec<PathBuf>,
    /// Extraction method (see `rodload extract`).
    #[arg(long, value_enum, default_value_t = MethodArg::Normal)]
    pub method: MethodArg,
    /// The rod's colour (see `rodload extract --colour`).
    #[arg(long)]
    pub colour: Option<String>,
    /// Normal of the rod's plane, `x,y,z` (see `rodload extract`).
    #[arg(long, allow_hyphen_values = true)]
    pub plane_normal: Option<String>,
}
