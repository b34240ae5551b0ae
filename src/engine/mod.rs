//! Physics engines for the ground truth: which one solves a scenario, its settings, and what
//! it reports.
//!
//! * `cosserat` (default): the Cosserat rod ODE with shooting and the frictionless contact
//!   solver of [`crate::contact`] — the same model the estimators invert.
//! * `rapier`: an independent discrete model in [`rapier`] (feature `rapier`, on by default):
//!   a chain of rigid capsules joined by elastic spherical joints in rapier3d's reduced-coordinate
//!   multibody, settled by damped stepping against kinematic cylinder pegs, with Coulomb
//!   friction. It shares no code with the Cosserat solver beyond the scenario, the load
//!   definitions and the peg approach paths.
//!
//! Both fill the same [`crate::truth::GroundTruth`], so `points.csv`, the noise model and every
//! estimator are the same for either.

#[cfg(feature = "rapier")]
pub mod rapier;

use serde::{Deserialize, Serialize};

/// Which engine solves a scenario.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum EngineKind {
    /// Cosserat rod ODE + shooting + frictionless contact (the estimators' own model).
    #[default]
    Cosserat,
    /// rapier3d multibody chain of rigid capsules (independent; friction allowed).
    Rapier,
}

impl EngineKind {
    /// The name used in scenario files, on the command line and in truth.json.
    pub fn name(self) -> &'static str {
        match self {
            EngineKind::Cosserat => "cosserat",
            EngineKind::Rapier => "rapier",
        }
    }

    /// Parse a name (`cosserat` or `rapier`).
    pub fn from_name(s: &str) -> Option<Self> {
        match s {
            "cosserat" => Some(EngineKind::Cosserat),
            "rapier" => Some(EngineKind::Rapier),
            _ => None,
        }
    }

    /// Whether this build can run the engine (`rapier` needs the cargo feature `rapier`).
    pub fn available(self) -> bool {
        match self {
            EngineKind::Cosserat => true,
            EngineKind::Rapier => cfg!(feature = "rapier"),
        }
    }
}

impl std::fmt::Display for EngineKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Settings of the rapier engine (`[engine]` keys; defaults in [`RapierSettings::DEFAULT`]).
///
/// The stop rule ("settled") is checked once the pegs have reached their final positions:
///
/// ```text
/// max over links |v| ≤ velocity_tolerance_m_s           (the chain has stopped moving)
/// max_j |m_spring,j − m_ext,j| ≤ tolerance × max_j |m_ext,j|   (relative moment imbalance)
/// ```
/// where, at joint j (arc length s_j), `m_spring,j = R_parent (k ⊙ θ_j)` is the moment the
/// elastic joint transmits and `m_ext,j = Σ_{loads beyond s_j} (p − p_j) × F + M` the moment
/// of every external load distal to it (contact forces read from the contact impulses).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RapierSettings {
    /// Rigid segments (capsules) along the rod.
    pub segments: usize,
    /// Time step \[s\].
    pub time_step_s: f64,
    /// Steps over which the pegs travel from their start to their final centres.
    pub press_steps: usize,
    /// Steps before giving up (pressing included).
    pub max_steps: usize,
    /// Largest link speed of a settled chain \[m/s\].
    pub velocity_tolerance_m_s: f64,
    /// Largest relative moment imbalance of a settled chain.
    pub tolerance: f64,
    /// Kelvin–Voigt time constant τ_d of the joint dampers (d = k τ_d) \[s\].
    pub damping_time_s: f64,
    /// Gauss–Seidel sweeps of the contact solver per step.
    pub contact_iterations: usize,
}

impl RapierSettings {
    /// 40 segments, 1 ms steps, 200 pressing steps, at most 4000 steps; settled at
    /// |v| ≤ 1e-5 m/s and a relative moment imbalance ≤ 1e-3; τ_d = 5 ms; 8 contact sweeps.
    pub const DEFAULT: RapierSettings = RapierSettings {
        segments: 40,
        time_step_s: 1e-3,
        press_steps: 200,
        max_steps: 4000,
        velocity_tolerance_m_s: 1e-5,
        tolerance: 1e-3,
        damping_time_s: 5e-3,
        contact_iterations: 8,
    };
}

impl Default for RapierSettings {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// The `[engine]` table of a scenario, validated.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EngineSettings {
    /// Which engine.
    pub kind: EngineKind,
    /// Settings used when `kind` is rapier.
    pub rapier: RapierSettings,
}

/// What the engine reports about a solve (truth.json `engine`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EngineReport {
    /// Which engine solved it.
    pub kind: EngineKind,
    /// Rigid segments (rapier); `None` for the continuous Cosserat model.
    pub segments: Option<usize>,
    /// Time steps taken (rapier), or Newton iterations over all pressing levels (Cosserat).
    pub steps: usize,
    /// The stop rule's residual: relative moment imbalance (rapier), or the scaled tip and
    /// contact residual \[N\] (Cosserat).
    pub residual: f64,
    /// Name of the residual (what `residual` measures).
    pub residual_kind: &'static str,
    /// Wall time of the solve \[s\].
    pub elapsed_s: f64,
}

/// The pegs that touch nothing in a solved scenario (issue 26 item 4): for each peg without a
/// contact force, a sentence with its index and its smallest gap to the solved rod. A peg that
/// touches nothing adds no load, which is seldom what its author meant (a centre a little too
/// far out, or an approach from the wrong side); `simulate`, `run` and `sweep` print these as
/// warnings (`run` and `sweep` once per scenario) and `simulate --strict` refuses them.
pub fn idle_pegs(scenario: &crate::scenario::Scenario, gt: &crate::truth::GroundTruth) -> Vec<String> {
    let radius = scenario.rod.section.outer_radius_m();
    let mut out = Vec::new();
    for (k, p) in scenario.pegs.iter().enumerate() {
        if gt.contacts.iter().any(|c| c.peg == k && c.magnitude_n > 0.0) {
            continue;
        }
        let gap = crate::contact::peg::min_gap_along(p, &p.center_m, &gt.shape, radius, f64::INFINITY)
            .map(|(gap, s)| format!(", {:.2} mm from the rod at s = {:.1} mm", gap * 1e3, s * 1e3))
            .unwrap_or_default();
        out.push(format!(
            "peg[{k}] touches nothing{gap}: it adds no load; move its `center_m` towards the rod or check its \
             `approach`"
        ));
    }
    out
}
