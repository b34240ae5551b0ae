//! Frictionless contact equilibrium of the clamped rod against rigid pegs.
//!
//! Unknowns: the base wrench `z = (n0, m0)` and, per active contact k, its arc length σ_k and
//! force magnitude μ_k ≥ 0. The force acts at σ_k along the push direction ν_k (from the peg
//! axis to the centreline, see [`crate::rod::ContactLoad`]). Equations, besides the tip
//! conditions c(z) = 0 of eq. (5):
//!
//! ```text
//! g_k = |(I − a aᵀ)(p(σ_k) − c_k)| − (r_peg + r_rod) = 0     the rod surface touches the peg
//! h_k = ν_k · R(σ_k) e3 = 0                                  and is tangent to it there
//! ```
//! A contact at the free end (σ_k = L) drops h_k: the rod's end corner rests on the peg.
//! Newton's method uses the exact Jacobian from the variational equations (columns for σ_k
//! and μ_k included, see [`crate::rod::equations`]).
//!
//! Complementarity (μ ≥ 0, gap ≥ 0, μ·gap = 0) is enforced by an active-set loop: a contact
//! whose force comes out negative is released; a peg that penetrates the rod becomes a
//! contact at its deepest point. The pegs travel from outside the rod to their final
//! positions by continuation in the travel fraction t ∈ [0, 1] — the way a person presses the
//! rod into the pegboard — so the side each peg pushes from is the physical one.

//! The parts: this module (the options, the solution and the pressing path: levels,
//! refinement, settling), `equilibrium` (the unknowns, the residual and its exact Jacobian,
//! Newton), `active_set` (the complementarity checks) and `paths` (the pegs checked, and the
//! paths they travel).

use nalgebra::{DVector, Vector3};

use super::peg::{self, Peg};
use crate::error::ContactError;
use crate::rod::integrate::Method;
use crate::rod::shooting::{self, BasePose, BaseWrench};
use crate::rod::{LoadSet, Rod};

mod active_set;
mod equilibrium;
mod paths;

use active_set::{Check, update_active_set};
use equilibrium::{Active, Problem, local_gap, pack, unpack};
pub use paths::{PegPaths, peg_paths, validate_pegs};

/// Controls of the contact solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactOptions {
    /// Integrator during the pressing continuation.
    pub coarse: Method,
    /// Integrator of the final solution (the truth's accuracy).
    pub fine: Method,
    /// Newton stops at |residual| ≤ tolerance × force scale (gaps scaled by force scale / L).
    pub tolerance: f64,
    /// The same for the intermediate pressing levels, which only need to stay on the path.
    pub pressing_tolerance: f64,
    /// Newton iterations per solve.
    pub max_iterations: usize,
    /// Continuation levels before giving up.
    pub max_levels: usize,
    /// Largest increment of the travel fraction t per level (the step control may take less).
    pub max_step: f64,
    /// Largest penetration accepted anywhere along the final rod \[m\].
    pub max_penetration_m: f64,
}

impl ContactOptions {
    /// RK4 with 50 steps while pressing, `fine` at the end; penetration below 1 µm.
    pub fn new(rod: &Rod, fine: Method) -> Self {
        Self {
            coarse: Method::rk4_steps(rod.length_m, 50),
            fine,
            tolerance: 1e-11,
            pressing_tolerance: 1e-7,
            max_iterations: 40,
            max_levels: 400,
            max_step: 0.5,
            max_penetration_m: 1e-6,
        }
    }
}

/// One contact of the solution.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SolvedContact {
    /// Index of the peg.
    pub peg: usize,
    /// Arc length of the contact \[m\].
    pub s_m: f64,
    /// Force on the rod, global frame \[N\].
    pub force_n: Vector3<f64>,
    /// |force| \[N\].
    pub magnitude_n: f64,
    /// Magnitude of the normal part (along the push direction, away from the peg axis) \[N\].
    pub normal_n: f64,
    /// Magnitude of the tangential (friction) part \[N\]; 0 for the frictionless Cosserat engine.
    pub tangential_n: f64,
    /// Signed rod–peg gap near the contact from parry's capsule–cylinder query \[m\]
    /// (≈ 0: touching; see [`peg`] for the sign).
    pub gap_m: f64,
    /// True when the contact is at the free end (s = L).
    pub at_tip: bool,
}

/// The solved contact equilibrium.
#[derive(Debug, Clone)]
pub struct ContactSolution {
    /// n(0) \[N\].
    pub base_force_n: Vector3<f64>,
    /// m(0) [N·m].
    pub base_moment_nm: Vector3<f64>,
    /// Active contacts, ordered by peg index.
    pub contacts: Vec<SolvedContact>,
    /// User loads plus the contact loads (for sampling the shape).
    pub loads: LoadSet,
    /// Smallest rod–peg gap over all pegs and the whole rod \[m\] (≥ −max_penetration).
    pub min_gap_m: f64,
    /// Continuation levels taken.
    pub levels: usize,
    /// Newton iterations over all levels.
    pub iterations: usize,
    /// Final residual norm (scaled, N).
    pub residual_n: f64,
}
/// Solve the contact equilibrium of `rod` (clamped at `base`, loaded by `loads`) against `pegs`.
pub fn solve_contact(
    rod: &Rod,
    base: &BasePose,
    loads: &LoadSet,
    pegs: &[Peg],
    opts: &ContactOptions,
) -> Result<ContactSolution, ContactError> {
    let l = rod.length_m;
    let rod_radius_m = rod.section.outer_radius_m();
    validate_pegs(rod, base, pegs, rod_radius_m)?;
    let PegPaths { starts, approach } = peg_paths(rod, base, pegs, rod_radius_m)?;
    let scale = rod.force_scale_n().max(user_load_size(loads));
    let problem = Problem { rod, base, user: loads, pegs, starts, approach, rod_radius_m, force_scale_n: scale };

    // t = 0: the pegs are clear of the rod; only the user loads act.
    let mut shoot = shooting::ShootingOptions::new(rod);
    shoot.method = opts.coarse;
    let sol0 = shooting::solve_cantilever(rod, base, loads, &shoot)?;
    let mut z: [f64; 6] = sol0.z().into();
    let mut active: Vec<Active> = Vec::new();
    let mut t = 0.0_f64;
    let mut iterations = sol0.iterations;
    let mut levels = 0;
    let travel: Vec<f64> = pegs.iter().enumerate().map(|(k, p)| (p.center_m - problem.starts[k]).norm()).collect();
    // A peg not yet touching may close at most its clearance plus half the contact distance
    // per level, so its axis never passes the rod within one step (the contact would flip
    // sides). It closes at the larger of its own speed and the rate seen over the last level
    // (the rod moves towards it when other pegs push).
    let step_limit = |active: &[Active], clearance: &[f64], closing: &[f64]| {
        (0..pegs.len())
            .filter(|k| !active.iter().any(|a| a.peg == *k))
            .map(|k| (clearance[k].max(0.0) + 0.5 * problem.r_sum(k)) / travel[k].max(closing[k]).max(1e-300))
            .fold(opts.max_step, f64::min)
    };
    let mut clearance: Vec<f64> = (0..pegs.len()).map(|k| problem.clearance(k, 0.0, &[])).collect();
    let mut dt_max = step_limit(&active, &clearance, &travel);
    let mut dt = dt_max;
    // The last two accepted levels, for a secant predictor while the active set is unchanged.
    let mut history: Vec<(f64, DVector<f64>, Vec<Active>)> = vec![(0.0, pack(&z, &active), active.clone())];
    let check_ds = l / 100.0;
    while t < 1.0 {
        if levels >= opts.max_levels || dt < 1e-6 {
            return Err(stalled(t, levels, &active));
        }
        levels += 1;
        let t_try = (t + dt.min(dt_max)).min(1.0);
        let (z_pred, act_pred) = predict(&history, t_try, l);
        let acc = Accuracy { method: opts.coarse, tolerance: opts.pressing_tolerance, check_ds };
        match settle(&problem, &z_pred, &act_pred, t_try, acc, opts) {
            Ok(Settled { z: z_new, active: act_new, iterations: it, clearance: new_clearance }) => {
                iterations += it;
                let closing: Vec<f64> =
                    clearance.iter().zip(&new_clearance).map(|(c0, c1)| (c0 - c1) / (t_try - t)).collect();
                clearance = new_clearance;
                z = z_new;
                active = act_new;
                t = t_try;
                history.push((t, pack(&z, &active), active.clone()));
                if history.len() > 2 {
                    history.remove(0);
                }
                dt_max = step_limit(&active, &clearance, &closing);
                dt = (dt * 1.5).min(dt_max);
            }
            Err(it) => {
                iterations += it;
                dt = 0.5 * dt.min(dt_max);
            }
        }
    }
    refine(&problem, &z, &active, opts, levels, iterations)
}

/// The pressing continuation stopped at `progress` after `levels` levels with `active` in
/// contact.
fn stalled(progress: f64, levels: usize, active: &[Active]) -> ContactError {
    let touching = if active.is_empty() {
        "no peg".to_string()
    } else {
        active.iter().map(|a| format!("peg[{}]", a.peg)).collect::<Vec<_>>().join(", ")
    };
    ContactError::NoEquilibrium {
        progress,
        reason: format!(
            "the pressing continuation stalled after {levels} levels with {touching} in contact (a contact \
             that slides off the rod's end or a peg pressed far past it has no equilibrium)"
        ),
    }
}

/// The equilibrium at t = 1 re-settled with the fine integrator from the pressing's last level
/// (`z`, `active`), its contacts and the closest approach of every peg.
fn refine(
    problem: &Problem,
    z: &[f64; 6],
    active: &[Active],
    opts: &ContactOptions,
    levels: usize,
    mut iterations: usize,
) -> Result<ContactSolution, ContactError> {
    let Problem { rod, base, pegs, rod_radius_m, .. } = *problem;
    let l = rod.length_m;
    let check_ds = (l / 400.0).min(5e-4);
    let acc = Accuracy { method: opts.fine, tolerance: opts.tolerance, check_ds };
    let Settled { z, active, iterations: it, .. } = settle(problem, z, active, 1.0, acc, opts).map_err(|_| {
        ContactError::NoEquilibrium { progress: 1.0, reason: "the final refinement did not converge".into() }
    })?;
    iterations += it;
    let x = pack(&z, &active);
    let (r, _) = problem.evaluate(&x, &active, 1.0, opts.fine, false)?;
    let final_loads = problem.loads(&active, 1.0)?;
    let shape = problem.shape(&z, &active, 1.0, opts.fine, check_ds)?;
    let y0 = base.initial_state_of(&BaseWrench::from_slice(&z));
    let mut contacts = Vec::with_capacity(active.len());
    for (k, a) in active.iter().enumerate() {
        let c = &final_loads.contacts()[k];
        let st = shooting::sample(rod, &final_loads, opts.fine, &y0, &[a.sigma])?;
        let force_n = a.mu * c.direction(&st[0].p_m).0;
        let gap_m = local_gap(problem, a, &final_loads, opts.fine, &y0)?;
        contacts.push(SolvedContact {
            peg: a.peg,
            s_m: a.sigma,
            force_n,
            magnitude_n: force_n.norm(),
            normal_n: force_n.norm(),
            tangential_n: 0.0,
            gap_m,
            at_tip: a.at_tip,
        });
    }
    contacts.sort_by_key(|c| c.peg);
    let min_gap_m = pegs
        .iter()
        .enumerate()
        .filter_map(|(k, p)| peg::min_gap_along(p, &problem.center(k, 1.0), &shape, rod_radius_m, 1e-3).map(|g| g.0))
        .fold(f64::INFINITY, f64::min)
        .min(contacts.iter().map(|c| c.gap_m).fold(f64::INFINITY, f64::min));
    if min_gap_m < -opts.max_penetration_m {
        return Err(ContactError::NoEquilibrium {
            progress: 1.0,
            reason: format!("a peg still penetrates the rod by {:.3e} m", -min_gap_m),
        });
    }
    let w = BaseWrench::from_slice(&z);
    Ok(ContactSolution {
        base_force_n: w.force_n,
        base_moment_nm: w.moment_nm,
        contacts,
        loads: final_loads,
        min_gap_m,
        levels,
        iterations,
        residual_n: r.norm(),
    })
}

/// How precisely a level is solved.
#[derive(Debug, Clone, Copy)]
struct Accuracy {
    method: Method,
    /// Newton tolerance (relative to the force scale).
    tolerance: f64,
    /// Spacing of the shape samples for the penetration check \[m\].
    check_ds: f64,
}

/// A solved level.
struct Settled {
    z: [f64; 6],
    active: Vec<Active>,
    iterations: usize,
    /// Analytic clearance of every peg \[m\].
    clearance: Vec<f64>,
}

/// Newton plus the active-set loop at travel t; `Err(iterations)` when the level fails.
fn settle(
    problem: &Problem,
    z: &[f64; 6],
    active: &[Active],
    t: f64,
    acc: Accuracy,
    opts: &ContactOptions,
) -> Result<Settled, usize> {
    let Accuracy { method, tolerance, check_ds } = acc;
    let l = problem.rod.length_m;
    let mut active = active.to_vec();
    let mut z = *z;
    let mut iterations = 0;
    for _pass in 0..12 {
        let x0 = pack(&z, &active);
        let (x, it, _) = problem.newton(x0, &active, t, method, tolerance, opts).map_err(|(it, _)| iterations + it)?;
        iterations += it;
        z = unpack(&x, &mut active, l);
        match update_active_set(problem, &z, &mut active, t, method, check_ds) {
            Ok(Check::Consistent(clearance)) => return Ok(Settled { z, active, iterations, clearance }),
            Ok(Check::Changed) => continue,
            Ok(Check::WrongSide) | Err(_) => return Err(iterations),
        }
    }
    Err(iterations)
}

/// The starting guess for travel `t`: the last level, or a secant extrapolation of the last
/// two when they share the same active set.
fn predict(history: &[(f64, DVector<f64>, Vec<Active>)], t: f64, length_m: f64) -> ([f64; 6], Vec<Active>) {
    let (t1, x1, a1) = &history[history.len() - 1];
    let x = match history.len() {
        2 if history[0].2.iter().map(|a| (a.peg, a.at_tip)).eq(a1.iter().map(|a| (a.peg, a.at_tip))) => {
            let (t0, x0, _) = &history[0];
            x1 + (x1 - x0) * ((t - t1) / (t1 - t0))
        }
        _ => x1.clone(),
    };
    let mut active = a1.clone();
    let z = unpack(&x, &mut active, length_m);
    (z, active)
}

fn user_load_size(loads: &LoadSet) -> f64 {
    loads.point_loads().iter().map(|p| p.force_n.norm()).sum::<f64>() + loads.tip().force_n.norm()
}
