//! Load continuation for the cantilever's shooting: λ from 0 to 1 in adaptive increments, a
//! secant predictor, and a corrector-size check that keeps the path on one branch.

use super::{
    CantileverSolution, MAX_BETA_STEP, MAX_TOTAL_ITERATIONS, Newton, ShootingOptions, Vec6, not_converged, solution,
};
use crate::error::SolveError;
use crate::rod::loads::LoadSet;
use crate::rod::section::Rod;

/// The solve by load continuation from the small-deflection `guess` of a load with bending
/// parameter `beta` ([`super::bending_load_parameter`]), each level to the tolerance `tol` × λ.
pub(super) fn continuation(
    newton: &mut Newton<'_>,
    rod: &Rod,
    loads: &LoadSet,
    opts: &ShootingOptions,
    guess: Vec6,
    beta: f64,
    tol: f64,
) -> Result<CantileverSolution, SolveError> {
    // Load continuation: λ = 0 is the unloaded rod with z = 0 exactly. Each level changes the
    // load parameter β by at most MAX_BETA_STEP; a level is rejected (and Δλ halved) when
    // Newton fails or its correction exceeds half the predicted change, which keeps the path
    // on one branch.
    let max_dlam = (MAX_BETA_STEP / beta.max(1e-300)).min(0.5);
    let mut dlam = (0.5 * MAX_BETA_STEP / beta.max(1e-300)).min(0.25);
    let mut lam: f64 = 0.0;
    let mut z = Vec6::zeros();
    let mut prev: Option<(f64, Vec6)> = None;
    let mut total_it = 0;
    let mut steps = 0;
    let mut last_res = f64::INFINITY;
    for _ in 0..opts.max_load_steps {
        let lam_try = (lam + dlam).min(1.0);
        // Secant predictor from the last two levels; the linear guess from the unloaded rod first.
        let z_pred = match prev {
            Some((lp, zp)) => z + (z - zp) * ((lam_try - lam) / (lam - lp)),
            None => guess * lam_try,
        };
        newton.ode.load_factor = lam_try;
        // The corrector may move at most half as far as the predictor did.
        let radius = 0.5 * newton.dist(&(z_pred - z)) + tol;
        let outcome = newton.solve(z_pred, None, tol * lam_try, opts.max_iterations, radius);
        let accepted = match outcome {
            Ok((z_new, it, res)) => {
                total_it += it;
                last_res = res;
                (newton.dist(&(z_new - z_pred)) <= radius).then_some(z_new)
            }
            Err((it, res)) => {
                total_it += it;
                last_res = res;
                None
            }
        };
        match accepted {
            Some(z_new) => {
                steps += 1;
                prev = Some((lam, z));
                lam = lam_try;
                z = z_new;
                if lam >= 1.0 {
                    return Ok(solution(z, total_it, steps, last_res));
                }
                dlam = (dlam * 1.5).min(max_dlam);
            }
            None => {
                dlam *= 0.5;
                if dlam < 1e-6 || total_it > MAX_TOTAL_ITERATIONS {
                    break;
                }
            }
        }
    }
    Err(not_converged(rod, loads, total_it, last_res, lam))
}
