//! Writers of result files: `shape.csv`, `truth.json`, `points.csv`, `points_truth.csv`.
//! The only code that knows their layout.
//!
//! `shape.csv`: `s_m,x_m,y_m,z_m,nx_n,ny_n,nz_n,mx_nm,my_nm,mz_nm,qw,qx,qy,qz`, one row per
//! output arc length; n and m are global-frame internal force and moment (left limits at
//! point loads), `q` is the material frame R(s) as a unit quaternion (scalar first).

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use nalgebra::Vector3;
use serde::Serialize;

use crate::error::OutputError;
use crate::math::so3;
use crate::observe::Observation;
use crate::report::plot::{ForceMark, PegMark, ShapePicture};
use crate::rod::{Frame, Method, RodState, Section};
use crate::scenario::Scenario;
use crate::truth::GroundTruth;

/// Write the sampled shape as CSV.
pub fn write_shape_csv(path: &Path, shape: &[RodState]) -> Result<(), OutputError> {
    let csv_err = |source| OutputError::Csv { path: path.to_path_buf(), source };
    let mut w = csv::Writer::from_path(path).map_err(csv_err)?;
    w.write_record([
        "s_m", "x_m", "y_m", "z_m", "nx_n", "ny_n", "nz_n", "mx_nm", "my_nm", "mz_nm", "qw", "qx", "qy", "qz",
    ])
    .map_err(csv_err)?;
    for st in shape {
        let q = so3::matrix_to_quat(&st.r);
        let row: Vec<String> = [st.s_m]
            .iter()
            .chain(st.p_m.iter())
            .chain(st.n_n.iter())
            .chain(st.m_nm.iter())
            .chain(q.iter())
            .map(|v| format!("{v:.12e}"))
            .collect();
        w.write_record(&row).map_err(csv_err)?;
    }
    w.flush().map_err(|source| OutputError::Io { path: path.to_path_buf(), source })
}

type V3 = [f64; 3];

fn arr(v: &Vector3<f64>) -> V3 {
    [v.x, v.y, v.z]
}

#[derive(Serialize)]
struct RodJson {
    length_m: f64,
    section: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    diameter_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    width_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    height_m: Option<f64>,
    youngs_modulus_pa: f64,
    shear_modulus_pa: f64,
    #[serde(skip_serializing_if = "Option::is_none")]
    density_kg_m3: Option<f64>,
    precurvature_rad_per_m: V3,
    area_m2: f64,
    /// E I_x, E I_y [N·m²].
    bending_stiffness_nm2: [f64; 2],
    /// G J [N·m²].
    torsional_stiffness_nm2: f64,
    /// G A \[N\].
    shear_stiffness_n: f64,
    /// E A \[N\].
    axial_stiffness_n: f64,
}

#[derive(Serialize)]
struct LoadJson {
    kind: &'static str,
    s_m: f64,
    position_m: V3,
    force_n: V3,
    magnitude_n: f64,
    moment_nm: V3,
    /// "global", "local" or "peg" (a contact force, normal to the rod and the peg axis).
    frame: &'static str,
}

fn frame_name(f: Frame) -> &'static str {
    match f {
        Frame::Global => "global",
        Frame::Local => "local",
    }
}

#[derive(Serialize)]
struct ContactJson {
    peg: usize,
    s_m: f64,
    position_m: V3,
    force_n: V3,
    magnitude_n: f64,
    /// Magnitude of the normal part (push away from the peg axis) \[N\].
    normal_n: f64,
    /// Magnitude of the tangential (friction) part \[N\] (0 for the frictionless Cosserat engine).
    tangential_n: f64,
    /// Signed rod–peg gap at the contact from parry (> 0 separated, < 0 penetrating) \[m\].
    gap_m: f64,
    at_tip: bool,
}

#[derive(Serialize)]
struct PegJson {
    center_m: V3,
    axis: V3,
    radius_m: f64,
    half_length_m: f64,
    /// Coulomb friction coefficient μ.
    friction: f64,
    active: bool,
}

/// Which engine made the truth (docs/engines.md).
#[derive(Serialize)]
struct EngineJson {
    kind: &'static str,
    /// Rigid segments (rapier); null for the continuous Cosserat model.
    segments: Option<usize>,
    /// Time steps (rapier) or Newton iterations over all pressing levels (Cosserat).
    steps: usize,
    /// The stop rule's residual, named by `residual_kind`.
    residual: f64,
    residual_kind: &'static str,
    elapsed_s: f64,
}

#[derive(Serialize)]
struct ObservationJson {
    seed: u64,
    points: usize,
    noise_sd_m: f64,
    arc_jitter_fraction: f64,
    in_plane_normal: Option<V3>,
    base_offset_m: V3,
    base_rotation_rad: V3,
    outlier_fraction: f64,
    outlier_sd_m: f64,
    outliers: usize,
}

#[derive(Serialize)]
struct DistributedJson {
    kind: &'static str,
    start_m: f64,
    end_m: f64,
    /// ∫ f ds \[N\], world frame.
    force_n: V3,
    magnitude_n: f64,
    frame: Frame,
}

#[derive(Serialize)]
struct ForceJson {
    force_n: V3,
    magnitude_n: f64,
}

#[derive(Serialize)]
struct BaseJson {
    position_m: V3,
    euler_xyz_rad: V3,
    /// n(0): internal force at the clamp \[N\].
    force_n: V3,
    /// m(0): internal moment at the clamp [N·m].
    moment_nm: V3,
}

#[derive(Serialize)]
struct TipJson {
    position_m: V3,
    tangent: V3,
}

#[derive(Serialize)]
struct SolverJson {
    method: &'static str,
    #[serde(skip_serializing_if = "Option::is_none")]
    max_step_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none")]
    tolerance: Option<f64>,
    newton_iterations: usize,
    load_steps: usize,
    /// |c| of eq. (5) at the solution, moments divided by L \[N\].
    tip_residual_n: f64,
    elapsed_s: f64,
}

#[derive(Serialize)]
struct TruthJson {
    scenario: String,
    rodload_version: &'static str,
    rod: RodJson,
    loads: Vec<LoadJson>,
    distributed_loads: Vec<DistributedJson>,
    contacts: Vec<ContactJson>,
    pegs: Vec<PegJson>,
    /// Smallest rod–peg gap anywhere along the rod \[m\] (null without pegs).
    min_gap_m: Option<f64>,
    gravity: bool,
    resultant: ForceJson,
    base: BaseJson,
    tip: TipJson,
    observation: ObservationJson,
    solver: SolverJson,
    engine: EngineJson,
}

/// Write `truth.json` for a solved scenario.
pub fn write_truth_json(path: &Path, scenario: &Scenario, truth: &GroundTruth) -> Result<(), OutputError> {
    let rod = &scenario.rod;
    let k = rod.stiffness();
    let (section, diameter_m, width_m, height_m) = match rod.section {
        Section::Circle { diameter_m } => ("circle", Some(diameter_m), None, None),
        Section::Rectangle { width_m, height_m } => ("rectangle", None, Some(width_m), Some(height_m)),
    };
    let mut loads: Vec<LoadJson> = truth
        .loads
        .point_loads()
        .iter()
        .zip(&truth.applied.points)
        .map(|(pl, ap)| LoadJson {
            kind: "point",
            s_m: ap.s_m,
            position_m: arr(&ap.position_m),
            force_n: arr(&ap.force_n),
            magnitude_n: ap.force_n.norm(),
            moment_nm: arr(&ap.moment_nm),
            frame: frame_name(pl.frame),
        })
        .collect();
    let contacts: Vec<ContactJson> = truth
        .contacts
        .iter()
        .zip(&truth.applied.contacts)
        .map(|(c, ap)| ContactJson {
            peg: c.peg,
            s_m: c.s_m,
            position_m: arr(&ap.position_m),
            force_n: arr(&c.force_n),
            magnitude_n: c.magnitude_n,
            normal_n: c.normal_n,
            tangential_n: c.tangential_n,
            gap_m: c.gap_m,
            at_tip: c.at_tip,
        })
        .collect();
    loads.extend(contacts.iter().map(|c| LoadJson {
        kind: "contact",
        s_m: c.s_m,
        position_m: c.position_m,
        force_n: c.force_n,
        magnitude_n: c.magnitude_n,
        moment_nm: [0.0; 3],
        frame: "peg",
    }));
    let pegs = scenario
        .pegs
        .iter()
        .enumerate()
        .map(|(k, p)| PegJson {
            center_m: arr(&p.center_m),
            axis: arr(&p.axis),
            radius_m: p.radius_m,
            half_length_m: p.half_length_m,
            friction: p.friction,
            active: truth.contacts.iter().any(|c| c.peg == k),
        })
        .collect();
    let o = &truth.observation.spec;
    let observation = ObservationJson {
        seed: o.seed,
        points: o.points,
        noise_sd_m: o.noise_sd_m,
        arc_jitter_fraction: o.arc_jitter_fraction,
        in_plane_normal: o.in_plane_normal.map(|v| arr(&v)),
        base_offset_m: arr(&o.base_offset_m),
        base_rotation_rad: arr(&o.base_rotation_rad),
        outlier_fraction: o.outlier_fraction,
        outlier_sd_m: o.outlier_sd_m,
        outliers: truth.observation.outlier.iter().filter(|&&b| b).count(),
    };
    let tip = &truth.applied.tip;
    if tip.force_n != Vector3::zeros() || tip.moment_nm != Vector3::zeros() {
        loads.push(LoadJson {
            kind: "tip",
            s_m: tip.s_m,
            position_m: arr(&tip.position_m),
            force_n: arr(&tip.force_n),
            magnitude_n: tip.force_n.norm(),
            moment_nm: arr(&tip.moment_nm),
            frame: frame_name(scenario.loads.tip().frame),
        });
    }
    let distributed_loads = truth
        .loads
        .distributed_loads()
        .iter()
        .zip(&truth.applied.distributed)
        .enumerate()
        .map(|(i, (d, ad))| DistributedJson {
            kind: if i < scenario.user_distributed_loads { "distributed" } else { "gravity" },
            start_m: ad.start_m,
            end_m: ad.end_m,
            force_n: arr(&ad.force_n),
            magnitude_n: ad.force_n.norm(),
            frame: d.frame,
        })
        .collect();
    let total = truth.applied.total_force_n();
    let last = truth.shape.last().copied();
    let (method, max_step_m, tolerance) = match scenario.solver.method {
        Method::Rk4 { max_step_m } => ("rk4", Some(max_step_m), None),
        Method::Dopri5 { rtol, .. } => ("dopri5", None, Some(rtol)),
    };
    let doc = TruthJson {
        scenario: scenario.name.clone(),
        rodload_version: env!("CARGO_PKG_VERSION"),
        rod: RodJson {
            length_m: rod.length_m,
            section,
            diameter_m,
            width_m,
            height_m,
            youngs_modulus_pa: rod.material.youngs_modulus_pa,
            shear_modulus_pa: rod.material.shear_modulus_pa,
            density_kg_m3: rod.material.density_kg_m3,
            precurvature_rad_per_m: arr(&rod.precurvature_rad_per_m),
            area_m2: k.area_m2,
            bending_stiffness_nm2: [k.k_bt.x, k.k_bt.y],
            torsional_stiffness_nm2: k.k_bt.z,
            shear_stiffness_n: k.k_se.x,
            axial_stiffness_n: k.k_se.z,
        },
        loads,
        distributed_loads,
        contacts,
        pegs,
        min_gap_m: truth.min_gap_m.is_finite().then_some(truth.min_gap_m),
        gravity: scenario.gravity_enabled,
        resultant: ForceJson { force_n: arr(&total), magnitude_n: total.norm() },
        base: BaseJson {
            position_m: arr(&scenario.base.position_m),
            euler_xyz_rad: arr(&scenario.base_euler_xyz_rad),
            force_n: arr(&truth.solution.base_force_n),
            moment_nm: arr(&truth.solution.base_moment_nm),
        },
        tip: TipJson {
            position_m: last.map(|s| arr(&s.p_m)).unwrap_or_default(),
            tangent: last.map(|s| arr(&s.r.column(2).into_owned())).unwrap_or_default(),
        },
        observation,
        solver: SolverJson {
            method,
            max_step_m,
            tolerance,
            newton_iterations: truth.solution.iterations,
            load_steps: truth.solution.load_steps,
            tip_residual_n: truth.solution.residual_n,
            elapsed_s: truth.elapsed_s,
        },
        engine: EngineJson {
            kind: truth.engine.kind.name(),
            segments: truth.engine.segments,
            steps: truth.engine.steps,
            residual: truth.engine.residual,
            residual_kind: truth.engine.residual_kind,
            elapsed_s: truth.engine.elapsed_s,
        },
    };
    let io_err = |source| OutputError::Io { path: path.to_path_buf(), source };
    let mut w = BufWriter::new(File::create(path).map_err(io_err)?);
    serde_json::to_writer_pretty(&mut w, &doc)
        .map_err(|source| OutputError::Json { path: path.to_path_buf(), source })?;
    writeln!(w).map_err(io_err)?;
    w.flush().map_err(io_err)
}

/// `points.csv`: the observed points, `x_m,y_m,z_m`, ordered base to tip.
pub fn write_points_csv(path: &Path, obs: &Observation) -> Result<(), OutputError> {
    let csv_err = |source| OutputError::Csv { path: path.to_path_buf(), source };
    let mut w = csv::Writer::from_path(path).map_err(csv_err)?;
    w.write_record(["x_m", "y_m", "z_m"]).map_err(csv_err)?;
    for p in &obs.points_m {
        w.write_record(p.iter().map(|v| format!("{v:.12e}"))).map_err(csv_err)?;
    }
    w.flush().map_err(|source| OutputError::Io { path: path.to_path_buf(), source })
}

/// `points_truth.csv`: what lies behind each observed point (for scoring only):
/// `nominal_s_m,s_m,x_m,y_m,z_m,outlier` with the noise-free position at the true arc length.
pub fn write_points_truth_csv(path: &Path, obs: &Observation) -> Result<(), OutputError> {
    let csv_err = |source| OutputError::Csv { path: path.to_path_buf(), source };
    let mut w = csv::Writer::from_path(path).map_err(csv_err)?;
    w.write_record(["nominal_s_m", "s_m", "x_m", "y_m", "z_m", "outlier"]).map_err(csv_err)?;
    for i in 0..obs.points_m.len() {
        let p = &obs.clean_m[i];
        let row = [obs.nominal_s_m[i], obs.true_s_m[i], p.x, p.y, p.z].map(|v| format!("{v:.12e}"));
        w.write_record(row.iter().map(String::as_str).chain([if obs.outlier[i] { "1" } else { "0" }]))
            .map_err(csv_err)?;
    }
    w.flush().map_err(|source| OutputError::Io { path: path.to_path_buf(), source })
}

/// The picture of a solved scenario: rod, pegs at their final positions, contact forces (or the
/// point loads when there are no pegs), observed points.
pub fn shape_picture(scenario: &Scenario, truth: &GroundTruth) -> ShapePicture {
    let pegs =
        scenario.pegs.iter().map(|p| PegMark { center_m: p.center_m, axis: p.axis, radius_m: p.radius_m }).collect();
    let forces = truth
        .applied
        .contacts
        .iter()
        .chain(&truth.applied.points)
        .chain((truth.applied.tip.force_n != Vector3::zeros()).then_some(&truth.applied.tip))
        .map(|a| ForceMark { at_m: a.position_m, force_n: a.force_n })
        .collect();
    let title = match &scenario.description {
        Some(d) => format!("{}: {d}", scenario.name),
        None => scenario.name.clone(),
    };
    // Distributed loads (gravity included) as their resultant, at the middle of their interval.
    let at =
        |s: f64| truth.shape.iter().min_by(|a, b| (a.s_m - s).abs().total_cmp(&(b.s_m - s).abs())).map(|st| st.p_m);
    let distributed = truth
        .applied
        .distributed
        .iter()
        .enumerate()
        .filter(|(_, d)| d.force_n.norm() > 0.0)
        .filter_map(|(i, d)| {
            let kind = if i < scenario.user_distributed_loads { "distributed load" } else { "gravity" };
            let mark = ForceMark { at_m: at(0.5 * (d.start_m + d.end_m))?, force_n: d.force_n };
            Some((mark, format!("{kind} (resultant)")))
        })
        .collect();
    ShapePicture {
        title,
        centreline_m: truth.shape.iter().map(|s| s.p_m).collect(),
        pegs,
        forces,
        points_m: truth.observation.points_m.clone(),
        curve_label: None,
        distributed,
    }
}

#[derive(Serialize)]
struct EstimatedLoadJson {
    s_m: f64,
    force_n: V3,
    magnitude_n: f64,
    /// (c_x, c_y, 0) in the material frame R(σ) \[N\].
    local_force_n: V3,
}

#[derive(Serialize)]
struct EstimateBaseJson {
    position_m: V3,
    euler_xyz_rad: V3,
    force_n: V3,
    moment_nm: V3,
}

/// The keys every estimate starts with.
#[derive(Serialize)]
struct FitHeaderJson {
    model: &'static str,
    terms: usize,
    rms_m: f64,
    converged: bool,
    termination: crate::estimate::solver::Termination,
    iterations: usize,
    evaluations: usize,
    elapsed_s: f64,
    /// |c| of eq. (5) at the solution (moments / L) \[N\].
    constraint_residual_n: f64,
    /// Noise level estimated from the data: expected RMS of a correct model \[m\].
    noise_rms_m: f64,
    points: usize,
    /// Whether the fit explains the data (`estimate::selection::Adequacy`).
    adequacy: Option<crate::estimate::selection::Adequacy>,
    /// How the model was chosen (`--model auto`, `--terms auto`): `estimate::auto::Selection`.
    #[serde(skip_serializing_if = "Option::is_none")]
    selection: Option<crate::estimate::auto::Selection>,
}

impl FitHeaderJson {
    fn new(
        model: &'static str,
        terms: usize,
        report: &crate::estimate::solver::FitReport,
        converged: bool,
        elapsed_s: f64,
        noise_rms_m: f64,
        adequacy: Option<crate::estimate::selection::Adequacy>,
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
}

/// `conditioning` of an estimate's JSON (see `estimate::conditioning`).
#[derive(Serialize)]
struct ConditioningJson {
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
}

/// `conditioning` of the JSON; with `keep`, only the loads at those arc lengths.
fn conditioning_json(
    u: Option<&crate::estimate::conditioning::FitUncertainty>,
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
            })
            .collect(),
        resultant_sd_n: u.resultant_sd_n,
    })
}

#[derive(Serialize)]
struct EstimateJson {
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
    stages: Vec<crate::estimate::dirac::Stage>,
    keep_out_m: f64,
    loads: Vec<EstimatedLoadJson>,
    resultant: ForceJson,
    base: EstimateBaseJson,
    /// Fitted arc length of every observed point \[m\].
    point_s_m: Vec<f64>,
    conditioning: Option<ConditioningJson>,
    #[serde(skip_serializing_if = "Option::is_none")]
    probe: Option<ProbeJson>,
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

impl From<crate::estimate::dirac::CountRule> for SelectionRuleJson {
    fn from(r: crate::estimate::dirac::CountRule) -> Self {
        use crate::estimate::dirac::CountRule;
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
fn fitted_base_json(
    problem: &crate::estimate::problem::FitProblem,
    layout: &crate::estimate::layout::ParamLayout,
    globals: &nalgebra::DVector<f64>,
    ev: &crate::estimate::problem::Evaluation,
) -> EstimateBaseJson {
    let base = problem.base_pose(layout, globals);
    EstimateBaseJson {
        position_m: arr(&base.position_m),
        euler_xyz_rad: arr(&crate::math::so3::matrix_to_euler_xyz(&base.rotation)),
        force_n: [ev.z[0], ev.z[1], ev.z[2]],
        moment_nm: [ev.z[3], ev.z[4], ev.z[5]],
    }
}

/// What `estimate` reports, gathered by the caller.
pub struct EstimateSummary<'a> {
    /// The Dirac fit.
    pub fit: &'a crate::estimate::dirac::DiracFit,
    /// The problem it solved.
    pub problem: &'a crate::estimate::problem::FitProblem,
    /// Sequential tolerance, if the procedure ran.
    pub tolerance_m: Option<f64>,
    /// RMS per number of forces.
    pub rms_by_terms_m: Vec<f64>,
    /// The sequential procedure's stages (empty for a fixed number of terms).
    pub stages: &'a [crate::estimate::dirac::Stage],
    /// The rule that chose the count (None for a fixed number of terms).
    pub rule: Option<crate::estimate::dirac::CountRule>,
    /// Whether the fit explains the data.
    pub adequacy: Option<crate::estimate::selection::Adequacy>,
    /// Estimated noise RMS \[m\].
    pub noise_rms_m: f64,
    /// Whether the fit counts as converged (and, if sequential, reached its tolerance).
    pub converged: bool,
    /// Wall time \[s\].
    pub elapsed_s: f64,
    /// Conditioning and uncertainties.
    pub uncertainty: Option<&'a crate::estimate::conditioning::FitUncertainty>,
    /// The non-uniqueness probe, if run.
    pub probe: Option<&'a crate::estimate::dirac::Probe>,
    /// How the model was chosen, if it was.
    pub selection: Option<&'a crate::estimate::auto::Selection>,
}

/// The JSON text of an estimate.
pub fn estimate_json(e: &EstimateSummary) -> Result<String, serde_json::Error> {
    let fit = e.fit;
    let ev = &fit.report.evaluation;
    let total: Vector3<f64> = fit.forces.iter().map(|f| f.force_n).sum();
    let l = e.problem.rod.length_m;
    let h = e.problem.observed.spacing_m(l);
    let nominal = e.problem.observed.nominal_s_m(l);
    let mut header =
        FitHeaderJson::new("dirac", fit.forces.len(), &fit.report, e.converged, e.elapsed_s, e.noise_rms_m, e.adequacy);
    header.selection = e.selection.cloned();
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
            })
            .collect(),
        resultant: ForceJson { force_n: arr(&total), magnitude_n: total.norm() },
        base: fitted_base_json(e.problem, &fit.layout, &fit.params.globals, ev),
        point_s_m: (0..nominal.len())
            .map(|i| crate::estimate::layout::s_of_alpha(nominal[i], fit.params.alpha[i], h, l).0)
            .collect(),
        conditioning: conditioning_json(e.uncertainty, None),
        probe: e.probe.map(|p| ProbeJson {
            starts: p.starts,
            within_tolerance: p.within_tolerance,
            location_spread_m: p.location_spread_m.clone(),
            magnitude_spread_n: p.magnitude_spread_n.clone(),
            resultant_spread_n: Some(p.resultant_spread_n).filter(|x| x.is_finite()),
        }),
    };
    serde_json::to_string_pretty(&doc)
}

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
struct FourierJson {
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
    distribution: Vec<SampleJson>,
    /// The 4N + 2 coefficients in the order of eq. (9) [N/m].
    coefficients: Vec<f64>,
    conditioning: Option<ConditioningJson>,
}

/// What a Fourier estimate reports, gathered by the caller.
pub struct FourierSummary<'a> {
    /// The chosen candidate: its problem (with its weights), penalty, fit, uncertainty, adequacy.
    pub chosen: &'a crate::estimate::auto::FourierCandidate,
    /// How it was chosen, if it was.
    pub selection: Option<&'a crate::estimate::auto::Selection>,
    /// Estimated noise RMS \[m\].
    pub noise_rms_m: f64,
    /// Wall time \[s\].
    pub elapsed_s: f64,
}

/// The JSON text of a Fourier estimate.
pub fn fourier_json(e: &FourierSummary) -> Result<String, serde_json::Error> {
    let c = e.chosen;
    let (fit, problem, penalty, uncertainty) = (&c.fit, &c.problem, c.penalty, c.uncertainty.as_ref());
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
    let doc = FourierJson {
        header,
        roughness_tau: penalty.tau,
        roughness_weight: problem.roughness_weight,
        sparsity_rho: penalty.rho,
        sparsity_weight: problem.sparsity_weight,
        sparsity_epsilon_n_per_m: problem.sparsity_epsilon_n_per_m,
        prune_z: penalty.prune_z,
        pruned_lobes: fit.pruned_lobes,
        clamp_weight: problem.clamp_weight,
        keep_out_m: problem.keep_out_m,
        loads: significant.iter().map(|&i| peak_json(i)).collect(),
        loads_rule: format!(
            "the lobes whose integral |∫f ds| is at least {SIGNIFICANT_Z} times its 1-σ (where computed) and at least \
             {:.0}% of the largest lobe's; every lobe is under `lobes`",
            100.0 * SIGNIFICANT_FRACTION
        ),
        lobes: (0..fit.peaks.len()).map(peak_json).collect(),
        resultant: ForceJson { force_n: arr(&fit.resultant_n), magnitude_n: fit.resultant_n.norm() },
        base: fitted_base_json(problem, &fit.layout, &fit.params.globals, ev),
        distribution: fit.distribution.iter().map(|(s, f)| SampleJson { s_m: *s, f_n_per_m: arr(f) }).collect(),
        coefficients: fit
            .params
            .globals
            .rows(fit.layout.model().start, fit.layout.model_len())
            .iter()
            .copied()
            .collect(),
        conditioning: conditioning_json(uncertainty, Some(&keep)),
    };
    serde_json::to_string_pretty(&doc)
}

/// A Fourier lobe is significant when its integral is at least this many times its 1-σ.
pub const SIGNIFICANT_Z: f64 = 3.0;
/// A Fourier lobe is significant when its integral is at least this fraction of the largest.
pub const SIGNIFICANT_FRACTION: f64 = 0.05;

/// The uncertainty entry of Fourier lobe `i` (matched by its peak's arc length).
fn lobe_uncertainty<'a>(
    fit: &crate::estimate::fourier::FourierFit,
    uncertainty: Option<&'a crate::estimate::conditioning::FitUncertainty>,
    i: usize,
) -> Option<&'a crate::estimate::conditioning::LoadUncertainty> {
    let s = fit.peaks.get(i)?.s_m;
    uncertainty?.loads.iter().find(|l| (l.s_m - s).abs() <= 1e-12 * (1.0 + s.abs()))
}

/// 1-σ of the integral of Fourier lobe `i` \[N\], where computed.
pub fn lobe_sd_n(
    fit: &crate::estimate::fourier::FourierFit,
    uncertainty: Option<&crate::estimate::conditioning::FitUncertainty>,
    i: usize,
) -> Option<f64> {
    lobe_uncertainty(fit, uncertainty, i).map(|l| l.magnitude_sd_n).filter(|x| x.is_finite())
}

/// 1-σ of the location of Fourier lobe `i`'s peak \[m\], where computed.
pub fn lobe_s_sd_m(
    fit: &crate::estimate::fourier::FourierFit,
    uncertainty: Option<&crate::estimate::conditioning::FitUncertainty>,
    i: usize,
) -> Option<f64> {
    lobe_uncertainty(fit, uncertainty, i).and_then(|l| l.s_sd_m).filter(|x| x.is_finite())
}

/// The significant lobes of a Fourier fit, as indices into `fit.peaks` (highest peak first):
/// |∫f ds| ≥ [`SIGNIFICANT_Z`] × its 1-σ where that is known, and ≥ [`SIGNIFICANT_FRACTION`]
/// of the largest lobe integral. The others are noise-level ripple of the truncated series.
pub fn significant_lobes(
    fit: &crate::estimate::fourier::FourierFit,
    uncertainty: Option<&crate::estimate::conditioning::FitUncertainty>,
) -> Vec<usize> {
    let largest = fit.peaks.iter().map(|p| p.force_n.norm()).fold(0.0, f64::max);
    (0..fit.peaks.len())
        .filter(|&i| {
            let m = fit.peaks[i].force_n.norm();
            let big = m > 0.0 && m >= SIGNIFICANT_FRACTION * largest;
            let sure = lobe_sd_n(fit, uncertainty, i).is_none_or(|sd| m >= SIGNIFICANT_Z * sd);
            big && sure
        })
        .collect()
}

/// The summary lines of a Fourier fit's significant lobes, by arc length.
pub fn fourier_load_lines(
    fit: &crate::estimate::fourier::FourierFit,
    uncertainty: Option<&crate::estimate::conditioning::FitUncertainty>,
) -> Vec<crate::report::summary_text::LoadLine> {
    let mut lines: Vec<_> = significant_lobes(fit, uncertainty)
        .into_iter()
        .map(|i| crate::report::summary_text::LoadLine {
            s_m: fit.peaks[i].s_m,
            s_sd_m: lobe_s_sd_m(fit, uncertainty, i),
            magnitude_n: fit.peaks[i].force_n.norm(),
            magnitude_sd_n: lobe_sd_n(fit, uncertainty, i),
        })
        .collect();
    lines.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
    lines
}

/// The summary lines of a sliding-Dirac fit's forces, by arc length.
pub fn dirac_load_lines(
    fit: &crate::estimate::dirac::DiracFit,
    uncertainty: Option<&crate::estimate::conditioning::FitUncertainty>,
) -> Vec<crate::report::summary_text::LoadLine> {
    let mut lines: Vec<_> = fit
        .forces
        .iter()
        .map(|f| {
            let u =
                uncertainty.and_then(|u| u.loads.iter().find(|l| (l.s_m - f.s_m).abs() <= 1e-12 * (1.0 + f.s_m.abs())));
            crate::report::summary_text::LoadLine {
                s_m: f.s_m,
                s_sd_m: u.and_then(|u| u.s_sd_m).filter(|x| x.is_finite()),
                magnitude_n: f.force_n.norm(),
                magnitude_sd_n: u.map(|u| u.magnitude_sd_n).filter(|x| x.is_finite()),
            }
        })
        .collect();
    lines.sort_by(|a, b| a.s_m.total_cmp(&b.s_m));
    lines
}

/// The fitted shape, data and forces of an evaluation, for `shape.png`-style panels: `forces`
/// are (σ, global force) drawn at the model point nearest σ.
pub fn fitted_picture(
    problem: &crate::estimate::problem::FitProblem,
    params: &crate::estimate::problem::FitParams,
    ev: &crate::estimate::problem::Evaluation,
    forces: &[(f64, Vector3<f64>)],
) -> ShapePicture {
    let l = problem.rod.length_m;
    let h = problem.observed.spacing_m(l);
    let s: Vec<f64> = problem
        .observed
        .nominal_s_m(l)
        .iter()
        .zip(params.alpha.iter())
        .map(|(n, a)| crate::estimate::layout::s_of_alpha(*n, *a, h, l).0)
        .collect();
    let at = |sigma: f64| {
        let i = (0..s.len()).min_by(|&a, &b| (s[a] - sigma).abs().total_cmp(&(s[b] - sigma).abs())).unwrap_or(0);
        ev.model_points[i]
    };
    ShapePicture {
        title: String::new(),
        centreline_m: ev.model_points.clone(),
        pegs: Vec::new(),
        forces: forces.iter().map(|(sigma, f)| ForceMark { at_m: at(*sigma), force_n: *f }).collect(),
        points_m: problem.observed.points_m.clone(),
        curve_label: Some("fitted shape".into()),
        distributed: Vec::new(),
    }
}
