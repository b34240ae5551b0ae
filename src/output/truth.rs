//! `truth.json`: the scenario, the true loads and contacts, the pegs, the observation settings
//! and how the truth was solved.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::Path;

use nalgebra::Vector3;
use serde::Serialize;

use super::{ForceJson, V3, arr};
use crate::error::OutputError;
use crate::rod::{Frame, Method, Section};
use crate::scenario::Scenario;
use crate::truth::GroundTruth;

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
    correlated_sd_m: f64,
    correlation_length_m: f64,
    outlier_count: usize,
    outlier_size_m: f64,
    missing_tip_fraction: f64,
    missing_base_fraction: f64,
    density_ratio: f64,
    scale_error_fraction: f64,
    /// Outliers of either kind (`outlier_fraction`, `outlier_count`).
    outliers: usize,
    /// Points observed (fewer than `points` when a part of the arc is missing).
    points_observed: usize,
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

/// One tendon of `tendons` (issue 28): its routing, tension and pull on the base.
#[derive(Serialize)]
struct TendonJson {
    #[serde(flatten)]
    routing: super::estimate::RoutingJson,
    tension_n: f64,
    end_s_m: f64,
    friction: f64,
    /// −τ t(0): the tendon's part of the base force n(0) \[N\].
    base_force_n: V3,
    /// (R r(0)) × (−τ t(0)): its part of the base moment m(0) about p(0) [N·m].
    base_moment_nm: V3,
}

/// The base wrench split into the external loads' and the tendons' parts (issue 28).
#[derive(Serialize)]
struct SplitJson {
    /// Σ of the external loads (points, contacts, distributed, tip) \[N\]: what an estimate is
    /// compared against (the same as `resultant`).
    external_force_n: V3,
    /// Their moment about p(0) [N·m].
    external_moment_nm: V3,
    /// Σ of the tendons' pulls at the base \[N\]; n(0) = external + tendons.
    tendon_force_n: V3,
    /// Σ of their moments about p(0) [N·m]; m(0) = external + tendons.
    tendon_moment_nm: V3,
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
    /// The tendons (absent without).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    tendons: Vec<TendonJson>,
    /// The base wrench's external and tendon parts (absent without tendons).
    #[serde(skip_serializing_if = "Option::is_none")]
    base_split: Option<SplitJson>,
    base: BaseJson,
    tip: TipJson,
    observation: ObservationJson,
    solver: SolverJson,
    engine: EngineJson,
}

/// Write `truth.json` for a solved scenario.
pub fn write_truth_json(path: &Path, scenario: &Scenario, truth: &GroundTruth) -> Result<(), OutputError> {
    write_pretty(path, &truth_doc(scenario, truth))
}

/// The text of `truth.json` (pretty, no final newline): the Python bindings' `Truth.to_dict()`.
pub fn truth_json(scenario: &Scenario, truth: &GroundTruth) -> Result<String, serde_json::Error> {
    serde_json::to_string_pretty(&truth_doc(scenario, truth))
}

fn truth_doc(scenario: &Scenario, truth: &GroundTruth) -> TruthJson {
    let contacts = contacts_json(truth);
    let total = truth.applied.total_force_n();
    let last = truth.shape.last().copied();
    TruthJson {
        scenario: scenario.name.clone(),
        rodload_version: env!("CARGO_PKG_VERSION"),
        rod: rod_json(scenario),
        loads: loads_json(scenario, truth, &contacts),
        distributed_loads: distributed_json(scenario, truth),
        contacts,
        pegs: pegs_json(scenario, truth),
        min_gap_m: truth.min_gap_m.is_finite().then_some(truth.min_gap_m),
        gravity: scenario.gravity_enabled,
        resultant: ForceJson { force_n: arr(&total), magnitude_n: total.norm() },
        tendons: tendons_json(scenario, truth),
        base_split: split_json(scenario, truth),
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
        observation: observation_json(truth),
        solver: solver_json(scenario, truth),
        engine: engine_json(truth),
    }
}

/// `tendons`: each tendon and its pull on the base, from the solved base state.
fn tendons_json(scenario: &Scenario, truth: &GroundTruth) -> Vec<TendonJson> {
    let Some(st0) = truth.shape.first() else { return Vec::new() };
    truth
        .loads
        .tendons()
        .iter()
        .map(|t| {
            let (f, m) = crate::rod::tendon::pull_at(&scenario.rod, t, st0);
            TendonJson {
                routing: super::estimate::RoutingJson::of(t),
                tension_n: t.tension_n,
                end_s_m: t.end_s_m,
                friction: t.friction,
                base_force_n: arr(&f),
                base_moment_nm: arr(&m),
            }
        })
        .collect()
}

/// `base_split`: the external loads' resultant and the tendons' pulls at the base.
fn split_json(scenario: &Scenario, truth: &GroundTruth) -> Option<SplitJson> {
    let st0 = truth.shape.first()?;
    if truth.loads.tendons().is_empty() {
        return None;
    }
    let (mut f, mut m) = (Vector3::zeros(), Vector3::zeros());
    for t in truth.loads.tendons() {
        let (ft, mt) = crate::rod::tendon::pull_at(&scenario.rod, t, st0);
        f += ft;
        m += mt;
    }
    Some(SplitJson {
        external_force_n: arr(&truth.applied.total_force_n()),
        external_moment_nm: arr(&truth.applied.total_moment_about_nm(&st0.p_m)),
        tendon_force_n: arr(&f),
        tendon_moment_nm: arr(&m),
    })
}

/// Pretty JSON and a final newline.
fn write_pretty(path: &Path, doc: &impl Serialize) -> Result<(), OutputError> {
    let io_err = |source| OutputError::Io { path: path.to_path_buf(), source };
    let mut w = BufWriter::new(File::create(path).map_err(io_err)?);
    serde_json::to_writer_pretty(&mut w, doc)
        .map_err(|source| OutputError::Json { path: path.to_path_buf(), source })?;
    writeln!(w).map_err(io_err)?;
    w.flush().map_err(io_err)
}

/// `rod`: the section, material and the stiffnesses derived from them.
fn rod_json(scenario: &Scenario) -> RodJson {
    let rod = &scenario.rod;
    let k = rod.stiffness();
    let (section, diameter_m, width_m, height_m) = match rod.section {
        Section::Circle { diameter_m } => ("circle", Some(diameter_m), None, None),
        Section::Rectangle { width_m, height_m } => ("rectangle", None, Some(width_m), Some(height_m)),
    };
    RodJson {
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
    }
}

/// `contacts`: each rod–peg contact with its force and gap.
fn contacts_json(truth: &GroundTruth) -> Vec<ContactJson> {
    truth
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
        .collect()
}

/// `loads`: the point loads, then the contact forces, then the tip wrench (if not zero).
fn loads_json(scenario: &Scenario, truth: &GroundTruth, contacts: &[ContactJson]) -> Vec<LoadJson> {
    let mut loads: Vec<LoadJson> = truth
        .loads
        .point_loads()
        .iter()
        .zip(&truth.applied.points)
        .enumerate()
        .map(|(i, (pl, ap))| LoadJson {
            kind: if i + scenario.disc_loads >= truth.loads.point_loads().len() && scenario.disc_loads > 0 {
                "disc"
            } else {
                "point"
            },
            s_m: ap.s_m,
            position_m: arr(&ap.position_m),
            force_n: arr(&ap.force_n),
            magnitude_n: ap.force_n.norm(),
            moment_nm: arr(&ap.moment_nm),
            frame: frame_name(pl.frame),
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
    loads
}

/// `pegs`: each peg and whether the rod touches it.
fn pegs_json(scenario: &Scenario, truth: &GroundTruth) -> Vec<PegJson> {
    scenario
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
        .collect()
}

/// `observation`: the settings of the observed points and how many are outliers.
fn observation_json(truth: &GroundTruth) -> ObservationJson {
    let o = &truth.observation.spec;
    ObservationJson {
        seed: o.seed,
        points: o.points,
        noise_sd_m: o.noise_sd_m,
        arc_jitter_fraction: o.arc_jitter_fraction,
        in_plane_normal: o.in_plane_normal.map(|v| arr(&v)),
        base_offset_m: arr(&o.base_offset_m),
        base_rotation_rad: arr(&o.base_rotation_rad),
        outlier_fraction: o.outlier_fraction,
        outlier_sd_m: o.outlier_sd_m,
        correlated_sd_m: o.correlated_sd_m,
        correlation_length_m: o.correlation_length_m,
        outlier_count: o.outlier_count,
        outlier_size_m: o.outlier_size_m,
        missing_tip_fraction: o.missing_tip_fraction,
        missing_base_fraction: o.missing_base_fraction,
        density_ratio: o.density_ratio,
        scale_error_fraction: o.scale_error_fraction,
        outliers: truth.observation.outlier.iter().filter(|&&b| b).count(),
        points_observed: truth.observation.points_m.len(),
    }
}

/// `distributed_loads`: the scenario's distributed loads, then gravity, as resultants.
fn distributed_json(scenario: &Scenario, truth: &GroundTruth) -> Vec<DistributedJson> {
    truth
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
        .collect()
}

/// `solver`: the integrator and the Newton solve of the Cosserat truth.
fn solver_json(scenario: &Scenario, truth: &GroundTruth) -> SolverJson {
    let (method, max_step_m, tolerance) = match scenario.solver.method {
        Method::Rk4 { max_step_m } | Method::Rk4Split { max_step_m, .. } => ("rk4", Some(max_step_m), None),
        Method::Dopri5 { rtol, .. } => ("dopri5", None, Some(rtol)),
    };
    SolverJson {
        method,
        max_step_m,
        tolerance,
        newton_iterations: truth.solution.iterations,
        load_steps: truth.solution.load_steps,
        tip_residual_n: truth.solution.residual_n,
        elapsed_s: truth.elapsed_s,
    }
}

/// `engine`: which engine made the truth and its stop rule.
fn engine_json(truth: &GroundTruth) -> EngineJson {
    EngineJson {
        kind: truth.engine.kind.name(),
        segments: truth.engine.segments,
        steps: truth.engine.steps,
        residual: truth.engine.residual,
        residual_kind: truth.engine.residual_kind,
        elapsed_s: truth.engine.elapsed_s,
    }
}
