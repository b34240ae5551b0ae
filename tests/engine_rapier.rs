//! The rapier engine (src/engine/rapier.rs) against references it shares no code with:
//!
//! - the Cosserat engine on the same frictionless scenarios (one peg: Table I test 10; two pegs
//!   from opposite sides): shape within 0.5 % of L, contact force within 2 %;
//! - convergence in the segment count at a measured order (the clamp joint's doubled stiffness
//!   makes the chain a trapezoidal rule: order 2);
//! - statics: the moment the clamp joint's spring transmits equals the moment of every
//!   external load about the base (contact forces read from rapier's impulses), and the base
//!   reaction matches the Cosserat n(0), m(0);
//! - friction: the Cosserat engine refuses μ > 0; with μ = 0.5 rapier's tangential force is
//!   non-zero and inside the Coulomb cone;
//! - the estimators run on rapier truth unchanged.
//!
//! Small segment counts keep `make test` fast; `benches/rapier.rs` times a paper case.
#![cfg(feature = "rapier")]

use std::path::Path;

use nalgebra::Vector3;
use rodload::engine::EngineKind;
use rodload::scenario::Scenario;
use rodload::trial::{self, TrialModel};
use rodload::truth::{self, GroundTruth};

fn scenario(text: &str) -> Scenario {
    Scenario::from_toml_str(text, Path::new("inline.toml")).unwrap_or_else(|e| panic!("{e}"))
}

fn paper(name: &str) -> Scenario {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("scenarios/paper").join(format!("{name}.toml"));
    Scenario::from_path(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn solve(sc: &Scenario, kind: EngineKind) -> GroundTruth {
    let sc = sc.clone().with_engine(kind);
    truth::solve(&sc).unwrap_or_else(|e| panic!("{} ({kind}): {e}", sc.name))
}

/// Largest distance between the two shapes at the scenario's output points, over L.
fn shape_error(a: &GroundTruth, b: &GroundTruth, length_m: f64) -> f64 {
    a.shape.iter().zip(&b.shape).map(|(x, y)| (x.p_m - y.p_m).norm()).fold(0.0, f64::max) / length_m
}

const TWO_PEGS: &str = r#"
name = "two_pegs"
[rod]
length_m = 0.2
diameter_m = 1.4e-3
youngs_modulus_pa = 207e9
shear_modulus_pa = 79e9
density_kg_m3 = 7850
[[peg]]
center_m = [-0.0007, 0.0, 0.09]
approach = [1, 0, 0]
[[peg]]
center_m = [0.0093, 0.0, 0.17]
approach = [-1, 0, 0]
"#;

fn cross_validate(sc: &Scenario, expected_contacts: usize) {
    let c = solve(sc, EngineKind::Cosserat);
    let r = solve(sc, EngineKind::Rapier);
    let l = sc.rod.length_m;
    let shape = shape_error(&c, &r, l);
    assert_eq!(c.contacts.len(), expected_contacts, "{}: cosserat contacts", sc.name);
    assert_eq!(r.contacts.len(), expected_contacts, "{}: rapier contacts {:?}", sc.name, r.contacts);
    let ds = l / r.engine.segments.expect("segments") as f64;
    eprintln!(
        "{}: shape error {:.3} % of L, {} steps, residual {:.1e}",
        sc.name,
        100.0 * shape,
        r.engine.steps,
        r.engine.residual
    );
    assert!(shape < 5e-3, "{}: shape error {:.3} % of L", sc.name, 100.0 * shape);
    for (cc, rc) in c.contacts.iter().zip(&r.contacts) {
        assert_eq!(cc.peg, rc.peg);
        let rel = rc.magnitude_n / cc.magnitude_n - 1.0;
        eprintln!(
            "  peg {}: s {:.2} vs {:.2} mm, |F| {:.4} vs {:.4} N ({:+.2} %)",
            cc.peg,
            cc.s_m * 1e3,
            rc.s_m * 1e3,
            cc.magnitude_n,
            rc.magnitude_n,
            100.0 * rel
        );
        assert!(rel.abs() < 0.02, "{} peg {}: contact force off by {:.2} %", sc.name, cc.peg, 100.0 * rel);
        assert!((rc.s_m - cc.s_m).abs() < ds, "{} peg {}: contact at {} vs {} m", sc.name, cc.peg, rc.s_m, cc.s_m);
        // Frictionless: the force is normal to the peg.
        assert!(rc.tangential_n <= 1e-9 * rc.normal_n, "{:?}", rc);
        assert!(cc.tangential_n == 0.0 && (cc.normal_n - cc.magnitude_n).abs() < 1e-12);
    }
}

#[test]
fn rapier_matches_cosserat_on_one_peg_table_i_test_10() {
    cross_validate(&paper("table1_test10"), 1);
}

#[test]
fn rapier_matches_cosserat_on_two_pegs_from_opposite_sides() {
    cross_validate(&scenario(TWO_PEGS), 2);
}

/// A moderate tip load (tip deflection about 2 % of L), settled tightly so that the
/// discretisation error dominates the stopping error.
fn cantilever(segments: usize) -> Scenario {
    scenario(&format!(
        r#"
[rod]
length_m = 0.2
diameter_m = 1.4e-3
youngs_modulus_pa = 207e9
shear_modulus_pa = 79e9
density_kg_m3 = 7850
[tip]
force_n = [0.06, 0, 0]
[engine]
segments = {segments}
velocity_tolerance_m_s = 1e-9
tolerance = 1e-7
max_steps = 20000
"#
    ))
}

#[test]
fn rapier_tip_converges_at_second_order_in_the_segment_count() {
    let reference = solve(&cantilever(8), EngineKind::Cosserat);
    let tip0 = reference.shape.last().expect("tip").p_m;
    let errors: Vec<(usize, f64)> = [8usize, 16, 32]
        .iter()
        .map(|&n| {
            let r = solve(&cantilever(n), EngineKind::Rapier);
            (n, (r.shape.last().expect("tip").p_m - tip0).norm())
        })
        .collect();
    let orders: Vec<f64> = errors.windows(2).map(|w| (w[0].1 / w[1].1).log2()).collect();
    eprintln!("tip errors {errors:?} (deflection {:.3e} m), orders {orders:?}", tip0.x);
    for p in &orders {
        assert!((1.7..2.3).contains(p), "order {p} from {errors:?}");
    }
}

#[test]
fn rapier_base_reaction_balances_the_external_loads() {
    // Gravity (distributed), a follower point load, a dead tip wrench and one peg.
    let sc = scenario(
        r#"
[rod]
length_m = 0.2
diameter_m = 1.4e-3
youngs_modulus_pa = 207e9
shear_modulus_pa = 79e9
density_kg_m3 = 7850
[gravity]
acceleration_m_s2 = [-9.81, 0, 0]
[[point_load]]
s_m = 0.12
force_n = [0.3, 0, 0]
frame = "local"
[tip]
force_n = [0, 0.05, 0]
moment_nm = [0, 0, 0.002]
[[peg]]
center_m = [0.0030, 0.0, 0.06]
approach = [-1, 0, 0]
"#,
    );
    let r = solve(&sc, EngineKind::Rapier);
    let c = solve(&sc, EngineKind::Cosserat);
    assert_eq!(c.contacts.len(), 1, "{:?}", c.contacts);
    assert_eq!(r.contacts.len(), 1, "{:?}", r.contacts);
    let p0 = sc.base.position_m;
    let (m_spring, m_loads) = (r.solution.base_moment_nm, r.applied.total_moment_about_nm(&p0));
    let imbalance = (m_spring - m_loads).norm() / m_loads.norm();
    eprintln!("clamp spring {m_spring:?} vs loads {m_loads:?}: {imbalance:.2e}");
    assert!(imbalance < sc.engine.rapier.tolerance, "{imbalance}");
    let n_loads = r.applied.total_force_n();
    assert!((r.solution.base_force_n - n_loads).norm() <= 1e-12 * n_loads.norm());
    let rel = |a: Vector3<f64>, b: Vector3<f64>| (a - b).norm() / b.norm();
    let (en, em) = (rel(r.solution.base_force_n, c.solution.base_force_n), rel(m_spring, c.solution.base_moment_nm));
    eprintln!("base force vs cosserat {:.2} %, moment {:.2} %", 100.0 * en, 100.0 * em);
    assert!(en < 0.02 && em < 0.02, "n0 {en}, m0 {em}");
}

fn with_friction(sc: &Scenario, mu: f64) -> Scenario {
    let mut sc = sc.clone();
    for p in &mut sc.pegs {
        p.friction = mu;
    }
    sc
}

#[test]
fn cosserat_refuses_friction_and_rapier_resists_sliding() {
    let sc = with_friction(&paper("table1_test10"), 0.5);
    let err = truth::solve(&sc.clone().with_engine(EngineKind::Cosserat)).expect_err("cosserat has no friction");
    let msg = err.to_string();
    assert!(msg.contains("peg[0].friction = 0.5") && msg.contains("rapier"), "{msg}");
    let r = solve(&sc, EngineKind::Rapier);
    let c = &r.contacts[0];
    let ratio = c.tangential_n / c.normal_n;
    eprintln!("μ = 0.5: normal {:.4} N, tangential {:.4} N, ratio {ratio:.3}", c.normal_n, c.tangential_n);
    assert!(ratio > 0.05, "tangential force not measurably non-zero: {ratio}");
    assert!(ratio <= 0.5 * (1.0 + 1e-6), "outside the Coulomb cone: {ratio}");
    assert!((c.force_n.norm() - c.magnitude_n).abs() < 1e-12);
}

#[test]
fn estimators_run_on_rapier_truth_unchanged() {
    let sc = paper("table1_test10");
    let r = solve(&sc, EngineKind::Rapier);
    assert_eq!(r.observation.points_m.len(), sc.observation.points);
    let trial =
        trial::run(&sc, &r, &r.observation, &TrialModel::Dirac { rule: trial::DEFAULT_COUNT_RULE, max_forces: 4 })
            .unwrap_or_else(|e| panic!("{e}"));
    eprintln!("dirac on rapier truth: {:?}, truth {:?}", trial.estimate, trial.truth);
    assert_eq!(trial.truth.len(), 1);
    assert!(!trial.estimate.is_empty());
}

#[test]
fn engine_table_is_validated() {
    let base = "[rod]\nlength_m = 0.2\ndiameter_m = 1.4e-3\nyoungs_modulus_pa = 207e9\nshear_modulus_pa = 79e9\n";
    let bad = |extra: &str| {
        Scenario::from_toml_str(&format!("{base}{extra}"), Path::new("x.toml")).expect_err(extra).to_string()
    };
    assert!(bad("[engine]\nkind = \"bullet\"\n").contains("kind"));
    assert!(bad("[engine]\nsegment = 3\n").contains("segment"));
    let e = bad("[engine]\nsegments = 1\n");
    assert!(e.contains("engine.segments") && e.contains('1'), "{e}");
    let e = bad("[engine]\ntime_step_s = 1\n");
    assert!(e.contains("engine.time_step_s") && e.contains("seconds"), "{e}");
    let e = bad("[[peg]]\ncenter_m = [0.01, 0, 0.1]\nfriction = -0.1\n");
    assert!(e.contains("peg[0].friction") && e.contains("-0.1"), "{e}");
    let ok =
        Scenario::from_toml_str(&format!("{base}[engine]\nkind = \"rapier\"\nsegments = 12\n"), Path::new("x.toml"))
            .expect("valid");
    assert_eq!((ok.engine.kind, ok.engine.rapier.segments), (EngineKind::Rapier, 12));
}

#[test]
fn truth_json_records_the_engine_and_the_force_parts() {
    let sc = scenario(TWO_PEGS).with_engine(EngineKind::Rapier);
    let r = truth::solve(&sc).expect("solves");
    let dir = std::env::temp_dir().join(format!("rodload_engine_{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("tmp");
    let path = dir.join("truth.json");
    rodload::output::write_truth_json(&path, &sc, &r).expect("writes");
    let v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).expect("reads")).expect("json");
    let e = &v["engine"];
    assert_eq!(e["kind"], "rapier");
    assert_eq!(e["segments"], 40);
    assert!(e["steps"].as_u64().expect("steps") > 0 && e["residual"].as_f64().expect("residual") < 1e-3);
    assert!(e["elapsed_s"].as_f64().expect("elapsed") > 0.0);
    for c in v["contacts"].as_array().expect("contacts") {
        assert!(c["normal_n"].as_f64().expect("normal") > 0.0);
        assert!(c["tangential_n"].as_f64().expect("tangential") >= 0.0);
    }
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn rapier_matches_cosserat_on_a_precurved_rod_in_3d() {
    // Precurved about local y (an arc of 1 rad in the x-z plane) and pushed out of that plane
    // at the tip: bending about both axes and torsion.
    let sc = scenario(
        r#"
[rod]
length_m = 0.2
diameter_m = 1.4e-3
youngs_modulus_pa = 207e9
shear_modulus_pa = 79e9
density_kg_m3 = 7850
precurvature_rad_per_m = [0, 5, 0]
[tip]
force_n = [0, 0.1, 0]
"#,
    );
    let c = solve(&sc, EngineKind::Cosserat);
    let r = solve(&sc, EngineKind::Rapier);
    let shape = shape_error(&c, &r, sc.rod.length_m);
    let tip = c.shape.last().expect("tip").p_m;
    eprintln!("precurved: tip {tip:?}, shape error {:.3} % of L, {} steps", 100.0 * shape, r.engine.steps);
    assert!(tip.y.abs() > 0.01 * sc.rod.length_m, "the load must bend it out of plane: {tip:?}");
    assert!(shape < 5e-3, "shape error {:.3} % of L", 100.0 * shape);
}
