//! The complementarity checks after a converged level, which change the active set.

use super::{Active, Problem};
use crate::error::SolveError;
use crate::peg;
use crate::rod::integrate::Method;
use crate::rod::state::RodState;

/// Outcome of the complementarity checks at one level.
pub(super) enum Check {
    /// The active set is consistent; the analytic clearance of every peg \[m\].
    Consistent(Vec<f64>),
    /// The active set changed: solve again.
    Changed,
    /// A contact pushes from the wrong side: reject the level.
    WrongSide,
}

/// Complementarity checks after a converged solve; changes `active` when it is violated.
pub(super) fn update_active_set(
    problem: &Problem,
    z: &[f64; 6],
    active: &mut Vec<Active>,
    t: f64,
    method: Method,
    check_ds: f64,
) -> Result<Check, SolveError> {
    let l = problem.rod.length_m;
    let shape = problem.shape(z, active, t, method, check_ds)?;
    // 0. Every peg must still be on the side it presses from.
    if passed_through(problem, &shape, active, t) {
        return Ok(Check::WrongSide);
    }
    // 1. A pulling contact is released (the most negative first).
    if let Some((k, _)) = active.iter().enumerate().filter(|(_, a)| a.mu < 0.0).min_by(|a, b| a.1.mu.total_cmp(&b.1.mu))
    {
        active.remove(k);
        return Ok(Check::Changed);
    }
    // 2. An interior contact that slid to the free end becomes an end contact.
    if let Some(a) = active.iter_mut().find(|a| !a.at_tip && a.sigma >= l * (1.0 - 1e-9)) {
        a.sigma = l;
        a.at_tip = true;
        return Ok(Check::Changed);
    }
    // 3. An end contact whose gap grows towards the tip is really tangent before the tip.
    for a in active.iter_mut().filter(|a| a.at_tip) {
        let c = problem.pegs[a.peg].contact_load(&problem.center(a.peg, t), l, a.mu);
        let (n_last, n_prev) = (&shape[shape.len() - 1], &shape[shape.len() - 2]);
        let g_last = c.direction(&n_last.p_m).1;
        let g_prev = c.direction(&n_prev.p_m).1;
        if g_last > g_prev {
            a.at_tip = false;
            a.sigma = n_prev.s_m;
            return Ok(Check::Changed);
        }
    }
    // 4. A peg that penetrates the rod becomes a contact at its deepest point.
    if let Some((k, s)) = deepest_penetration(problem, &shape, active, t) {
        let at_tip = s >= l * (1.0 - 1e-6);
        active.push(Active { peg: k, sigma: if at_tip { l } else { s }, mu: 0.0, at_tip });
        return Ok(Check::Changed);
    }
    let clearance = (0..problem.pegs.len()).map(|k| problem.clearance_of(k, t, &shape)).collect();
    Ok(Check::Consistent(clearance))
}

/// Whether a peg is no longer on the side it presses from: a contact whose push direction
/// opposes its peg's approach, or a nearby free peg with the rod behind it, means a peg passed
/// through the rod within the last step. Not a state of this pressing path.
fn passed_through(problem: &Problem, shape: &[RodState], active: &[Active], t: f64) -> bool {
    for (k, peg) in problem.pegs.iter().enumerate() {
        let c = problem.center(k, t);
        let load = peg.contact_load(&c, 0.0, 0.0);
        let a = &problem.approach[k];
        let side = match active.iter().find(|a| a.peg == k) {
            Some(act) => {
                let i = shape.partition_point(|st| st.s_m < act.sigma).min(shape.len() - 1);
                load.direction(&shape[i].p_m).0.dot(a)
            }
            None => {
                let (dist, nu) = shape
                    .iter()
                    .map(|st| load.direction(&st.p_m))
                    .map(|(nu, d)| (d, nu))
                    .min_by(|x, y| x.0.total_cmp(&y.0))
                    .unwrap_or((f64::INFINITY, *a));
                if dist < 1.5 * problem.r_sum(k) { nu.dot(a) + 0.1 } else { 1.0 }
            }
        };
        if side < 0.0 {
            return true;
        }
    }
    false
}

/// The free peg that penetrates the rod deepest, and the arc length of its deepest point.
fn deepest_penetration(problem: &Problem, shape: &[RodState], active: &[Active], t: f64) -> Option<(usize, f64)> {
    let mut worst: Option<(usize, f64, f64)> = None;
    for (k, peg) in problem.pegs.iter().enumerate() {
        if active.iter().any(|a| a.peg == k) {
            continue;
        }
        if let Some((gap, s)) = peg::min_gap_along(peg, &problem.center(k, t), shape, problem.rod_radius_m, 1e-3)
            && gap < 0.0
            && worst.is_none_or(|(_, g, _)| gap < g)
        {
            worst = Some((k, gap, s));
        }
    }
    worst.map(|(k, _, s)| (k, s))
}
