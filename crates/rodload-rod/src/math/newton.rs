//! One damped Newton method with Jacobian reuse (simplified Newton), for the cantilever's
//! shooting (paper eq. 5, `rod::shooting`) and the contact equilibrium (`contact::solve`).
//!
//! ```text
//! J_k δ = −F(x_k),   x_{k+1} = x_k + t δ,   t = min(1, radius/|δ|) halved until
//! |F(x_{k+1})| ≤ (1 − 10⁻⁴ t) |F(x_k)|       (Armijo on |F|)
//! ```
//! J_k is the last exact Jacobian: it is recomputed only after an accepted step that reduced
//! |F| by less than a factor [`REFRESH`] (or when a held one gives no descent at all: retry
//! with an exact one before shortening the step). Knows nothing of rods.

/// A held Jacobian is recomputed after an accepted step with |F_new| > REFRESH · |F|.
pub const REFRESH: f64 = 0.1;

/// The system F(x) = 0.
pub trait NewtonSystem {
    /// Unknowns x and residuals F (the same type: square systems).
    type Vector: Clone;
    /// A factorised Jacobian ∂F/∂x.
    type Factor;
    /// F(x), or `None` where it cannot be evaluated (a failed step).
    fn residual(&self, x: &Self::Vector) -> Option<Self::Vector>;
    /// F(x) and the factorised ∂F/∂x at x.
    fn linearise(&self, x: &Self::Vector) -> Option<(Self::Vector, Self::Factor)>;
    /// The Newton step δ = −J⁻¹ F, or `None` if J is singular.
    fn newton_step(&self, factor: &Self::Factor, f: &Self::Vector) -> Option<Self::Vector>;
    /// x + t δ.
    fn advance(&self, x: &Self::Vector, t: f64, step: &Self::Vector) -> Self::Vector;
    /// |F| (the merit of the line search and the convergence test).
    fn norm(&self, f: &Self::Vector) -> f64;
    /// The length of a step, against [`NewtonOptions::radius`].
    fn step_length(&self, step: &Self::Vector) -> f64;
}

/// Controls of [`solve`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NewtonOptions {
    /// Converged at |F| ≤ `tolerance`.
    pub tolerance: f64,
    /// Iteration limit.
    pub max_iterations: usize,
    /// Steps longer than this (in [`NewtonSystem::step_length`]) are shortened to it
    /// (`f64::INFINITY`: full steps first).
    pub radius: f64,
    /// Step halvings of the line search.
    pub halvings: usize,
    /// At the round-off floor (a full step from |F| ≤ 10³ tol that no longer reduces |F| but at
    /// most doubles it): return the trial point if it is better (`true`), or the current one.
    pub floor_takes_better: bool,
    /// On a refresh, replace F by the linearisation's F at the same point (`true`) or keep the
    /// plain evaluation's.
    pub refresh_residual: bool,
}

/// Where [`solve`] starts: x, F(x), a factorised Jacobian near x, and whether it is exact at x.
pub struct NewtonStart<S: NewtonSystem> {
    /// The unknowns.
    pub x: S::Vector,
    /// F(x).
    pub f: S::Vector,
    /// A factorised Jacobian.
    pub factor: S::Factor,
    /// Whether `factor` is the exact Jacobian at x.
    pub fresh: bool,
}

/// Drive F to zero from `start`: `Ok((x, iterations, |F|))` when |F| ≤ tolerance, else
/// `Err((iterations, |F|))`.
pub fn solve<S: NewtonSystem>(
    sys: &S,
    start: NewtonStart<S>,
    opts: &NewtonOptions,
) -> Result<(S::Vector, usize, f64), (usize, f64)> {
    let tol = opts.tolerance;
    let NewtonStart { mut x, mut f, mut factor, mut fresh } = start;
    let mut norm = sys.norm(&f);
    let mut it = 0;
    while it < opts.max_iterations {
        if norm <= tol {
            return Ok((x, it, norm));
        }
        it += 1;
        let Some(step) = sys.newton_step(&factor, &f) else {
            return Err((it, norm));
        };
        let mut t = (opts.radius / sys.step_length(&step)).min(1.0);
        let mut accepted = None;
        for halvings in 0..opts.halvings {
            let x_try = sys.advance(&x, t, &step);
            if let Some(f_try) = sys.residual(&x_try) {
                let n_try = sys.norm(&f_try);
                if n_try <= (1.0 - 1e-4 * t) * norm {
                    accepted = Some((x_try, f_try, n_try));
                    break;
                }
                // Round-off floor: a full step that no longer reduces a tiny residual.
                if halvings == 0 && norm <= 1e3 * tol && n_try <= 2.0 * norm {
                    return Ok(if opts.floor_takes_better && n_try < norm {
                        (x_try, it, n_try)
                    } else {
                        (x, it, norm)
                    });
                }
            }
            if !fresh {
                break; // retry with an exact Jacobian before shortening the step
            }
            t *= 0.5;
        }
        let refresh = match accepted {
            Some((x_new, f_new, n_new)) => {
                let ratio = n_new / norm;
                x = x_new;
                f = f_new;
                norm = n_new;
                fresh = false;
                ratio > REFRESH && norm > tol
            }
            None if !fresh => true,
            None => return Err((it, norm)),
        };
        if refresh {
            let Some((f_lin, factor_lin)) = sys.linearise(&x) else {
                return Err((it, norm));
            };
            if opts.refresh_residual {
                f = f_lin;
                norm = sys.norm(&f);
            }
            factor = factor_lin;
            fresh = true;
        }
    }
    if norm <= tol { Ok((x, it, norm)) } else { Err((it, norm)) }
}
