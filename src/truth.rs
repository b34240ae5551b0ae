//! Scenario → ground truth: the solved cantilever (with peg contact when the scenario has
//! pegs), its shape, the loads acting on it, and a synthetic observation of it. The only
//! caller of the contact solver and of the engines ([`crate::engine`]): the scenario's
//! `[engine] kind` picks the Cosserat solver or the rapier chain; both fill the same
//! [`GroundTruth`], and the observation (points.csv) is drawn the same way from either shape.

use std::time::Instant;

use crate::contact::{self, ContactOptions, SolvedContact};
use crate::engine::{EngineKind, EngineReport};
use crate::error::{ContactError, SolveError};
use crate::observe::{self, Observation, ObservationSpec};
use crate::rod::resultant::{self, AppliedLoads};
use crate::rod::{self, CantileverSolution, LoadSet, RodState};
use crate::scenario::Scenario;

/// The exactly known answer for one scenario.
#[derive(Debug, Clone)]
pub struct GroundTruth {
    /// The base reaction and solver statistics (with pegs: `load_steps` counts the pressing
    /// levels, `residual_n` includes the contact conditions).
    pub solution: CantileverSolution,
    /// Every load acting, peg contacts included.
    pub loads: LoadSet,
    /// Peg contacts (empty without pegs).
    pub contacts: Vec<SolvedContact>,
    /// Smallest rod–peg gap anywhere \[m\] (∞ without pegs).
    pub min_gap_m: f64,
    /// States at the scenario's output arc lengths (s = 0 … L).
    pub shape: Vec<RodState>,
    /// External loads on the solved shape, in world coordinates.
    pub applied: AppliedLoads,
    /// The synthetic observation.
    pub observation: Observation,
    /// Wall time of the solve \[s\].
    pub elapsed_s: f64,
    /// Which engine solved it, with its step count and residual.
    pub engine: EngineReport,
    /// How many of the last point loads are disc weights (known loads, [`Scenario::disc_loads`]).
    pub disc_loads: usize,
    /// The settled chain of the rapier engine (the shape behind re-observations).
    #[cfg(feature = "rapier")]
    chain: Option<std::sync::Arc<crate::engine::rapier::ChainSolution>>,
}

impl GroundTruth {
    /// Centreline points at arc lengths `s_m` from the engine that solved the scenario.
    pub fn positions(&self, scenario: &Scenario, s_m: &[f64]) -> Result<Vec<nalgebra::Vector3<f64>>, SolveError> {
        #[cfg(feature = "rapier")]
        if let Some(chain) = &self.chain {
            return Ok(s_m.iter().map(|&s| chain.position(s)).collect());
        }
        let (rod_, base, method) = (&scenario.rod, &scenario.base, scenario.solver.method);
        let y0 = self.solution.initial_state(base);
        rod::shooting::sample(rod_, &self.loads, method, &y0, s_m).map(|v| v.iter().map(|x| x.p_m).collect())
    }
}

/// Refuse friction the Cosserat engine cannot model.
fn check_frictionless(scenario: &Scenario) -> Result<(), ContactError> {
    match scenario.pegs.iter().enumerate().find(|(_, p)| p.friction > 0.0) {
        Some((peg, p)) => Err(ContactError::FrictionUnsupported { peg, friction: p.friction }),
        None => Ok(()),
    }
}

/// Solve the scenario with its engine (`[engine] kind`) and observe it.
pub fn solve(scenario: &Scenario) -> Result<GroundTruth, ContactError> {
    match scenario.engine.kind {
        EngineKind::Cosserat => solve_cosserat(scenario),
        #[cfg(feature = "rapier")]
        EngineKind::Rapier => solve_rapier(scenario),
        #[cfg(not(feature = "rapier"))]
        EngineKind::Rapier => Err(ContactError::Engine {
            reason: "this build has no rapier engine: rebuild with the default features (cargo feature `rapier`)"
                .into(),
        }),
    }
}

fn solve_cosserat(scenario: &Scenario) -> Result<GroundTruth, ContactError> {
    check_frictionless(scenario)?;
    let t0 = Instant::now();
    let st = &scenario.solver;
    let (rod_, base) = (&scenario.rod, &scenario.base);
    let (solution, loads, contacts, min_gap_m) = if scenario.pegs.is_empty() {
        let sol = rod::solve_cantilever(rod_, base, &scenario.loads, &st.shooting)?;
        (sol, scenario.loads.clone(), Vec::new(), f64::INFINITY)
    } else {
        let opts = ContactOptions::new(rod_, st.method);
        let c = contact::solve_contact(rod_, base, &scenario.loads, &scenario.pegs, &opts)?;
        let sol = CantileverSolution {
            base_force_n: c.base_force_n,
            base_moment_nm: c.base_moment_nm,
            iterations: c.iterations,
            load_steps: c.levels,
            residual_n: c.residual_n,
        };
        (sol, c.loads, c.contacts, c.min_gap_m)
    };
    let y0 = solution.initial_state(base);
    let shape = rod::shooting::sample(rod_, &loads, st.method, &y0, &scenario.output_arc_lengths())?;
    let applied = resultant::applied_loads(rod_, &loads, st.method, &y0)?;
    let observation = observe_solved(scenario, &solution, &loads, &scenario.observation)?;
    let elapsed_s = t0.elapsed().as_secs_f64();
    let engine = EngineReport {
        kind: EngineKind::Cosserat,
        segments: None,
        steps: solution.iterations,
        residual: solution.residual_n,
        residual_kind: if scenario.pegs.is_empty() { "tip_residual_n" } else { "tip_and_contact_residual_n" },
        elapsed_s,
    };
    Ok(GroundTruth {
        solution,
        loads,
        contacts,
        min_gap_m,
        shape,
        applied,
        observation,
        elapsed_s,
        engine,
        disc_loads: scenario.disc_loads,
        #[cfg(feature = "rapier")]
        chain: None,
    })
}

#[cfg(feature = "rapier")]
fn solve_rapier(scenario: &Scenario) -> Result<GroundTruth, ContactError> {
    use crate::engine::rapier::{self, LoadOrigin};
    use crate::rod::resultant::{AppliedDistributed, AppliedPoint};
    use nalgebra::Vector3;

    let t0 = Instant::now();
    let friction: Vec<f64> = scenario.pegs.iter().map(|p| p.friction).collect();
    let chain = rapier::solve(
        &scenario.rod,
        &scenario.base,
        &scenario.loads,
        &scenario.pegs,
        &friction,
        &scenario.engine.rapier,
    )?;
    let l = scenario.rod.length_m;
    let p0 = scenario.base.position_m;
    let shape: Vec<RodState> = scenario.output_arc_lengths().iter().map(|&s| chain.state(s)).collect();
    let solution = CantileverSolution {
        base_force_n: chain.total_force_n(),
        base_moment_nm: chain.joint_moments_nm.first().copied().unwrap_or_default(),
        iterations: 0,
        load_steps: 0,
        residual_n: f64::NAN,
    };
    let point = |origin: LoadOrigin| {
        chain.loads.iter().find(|(o, _)| *o == origin).map(|(_, c)| AppliedPoint {
            s_m: c.s_m,
            position_m: c.point_m,
            force_n: c.force_n,
            moment_nm: c.moment_nm,
        })
    };
    let loads = &scenario.loads;
    let points: Vec<AppliedPoint> = (0..loads.point_loads().len())
        .map(|i| {
            point(LoadOrigin::Point(i)).unwrap_or(AppliedPoint {
                s_m: loads.point_loads()[i].s_m,
                position_m: chain.position(loads.point_loads()[i].s_m),
                force_n: Vector3::zeros(),
                moment_nm: Vector3::zeros(),
            })
        })
        .collect();
    let distributed: Vec<AppliedDistributed> = loads
        .distributed_loads()
        .iter()
        .enumerate()
        .map(|(i, d)| {
            let parts = chain.loads.iter().filter(|(o, _)| *o == LoadOrigin::Distributed(i)).map(|(_, c)| c);
            let (f, m) = parts.fold((Vector3::zeros(), Vector3::zeros()), |(f, m), c| {
                (f + c.force_n, m + (c.point_m - p0).cross(&c.force_n))
            });
            AppliedDistributed { start_m: d.start_m, end_m: d.end_m, force_n: f, moment_about_base_nm: m }
        })
        .collect();
    let tip = point(LoadOrigin::Tip).unwrap_or(AppliedPoint {
        s_m: l,
        position_m: chain.position(l),
        force_n: Vector3::zeros(),
        moment_nm: Vector3::zeros(),
    });
    let contacts_applied: Vec<AppliedPoint> = chain
        .contacts
        .iter()
        .map(|c| AppliedPoint {
            s_m: c.s_m,
            position_m: chain.position(c.s_m),
            force_n: c.force_n,
            moment_nm: Vector3::zeros(),
        })
        .collect();
    let applied = AppliedLoads { points, contacts: contacts_applied, distributed, tip };
    let observation = observe::observe(&scenario.observation, l, &p0, |s: &[f64]| {
        Ok::<_, SolveError>(s.iter().map(|&s| chain.position(s)).collect())
    })?;
    let elapsed_s = t0.elapsed().as_secs_f64();
    let engine = EngineReport {
        kind: EngineKind::Rapier,
        segments: Some(chain.segments()),
        steps: chain.steps,
        residual: chain.residual,
        residual_kind: "relative_moment_imbalance",
        elapsed_s,
    };
    Ok(GroundTruth {
        solution,
        loads: loads.clone(),
        contacts: chain.contacts.clone(),
        min_gap_m: chain.min_gap_m,
        shape,
        applied,
        observation,
        elapsed_s,
        engine,
        disc_loads: scenario.disc_loads,
        chain: Some(std::sync::Arc::new(chain)),
    })
}

/// Observe the solved rod of a scenario again with another observation spec (seed, noise,
/// point count), without solving it again.
pub fn observe(scenario: &Scenario, truth: &GroundTruth, spec: &ObservationSpec) -> Result<Observation, SolveError> {
    observe::observe(spec, scenario.rod.length_m, &scenario.base.position_m, |s| truth.positions(scenario, s))
}

fn observe_solved(
    scenario: &Scenario,
    solution: &CantileverSolution,
    loads: &LoadSet,
    spec: &ObservationSpec,
) -> Result<Observation, SolveError> {
    let (rod_, base, method) = (&scenario.rod, &scenario.base, scenario.solver.method);
    let y0 = solution.initial_state(base);
    observe::observe(spec, rod_.length_m, &base.position_m, |s| {
        rod::shooting::sample(rod_, loads, method, &y0, s).map(|v| v.iter().map(|x| x.p_m).collect())
    })
}
