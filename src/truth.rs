//! Scenario → ground truth: the solved cantilever (with peg contact when the scenario has
//! pegs), its shape, the loads acting on it, and a synthetic observation of it. The only
//! caller of the contact solver.

use std::time::Instant;

use crate::contact::{self, ContactOptions, SolvedContact};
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
}

/// Solve the scenario and observe it.
pub fn solve(scenario: &Scenario) -> Result<GroundTruth, ContactError> {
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
    Ok(GroundTruth {
        solution,
        loads,
        contacts,
        min_gap_m,
        shape,
        applied,
        observation,
        elapsed_s: t0.elapsed().as_secs_f64(),
    })
}

/// Observe the solved rod of a scenario again with another observation spec (seed, noise,
/// point count), without solving it again.
pub fn observe(scenario: &Scenario, truth: &GroundTruth, spec: &ObservationSpec) -> Result<Observation, SolveError> {
    observe_solved(scenario, &truth.solution, &truth.loads, spec)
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
