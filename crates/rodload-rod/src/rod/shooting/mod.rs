//! Boundary-value shooting for the cantilever: the base pose is clamped, the tip wrench is
//! known; find the base wrench `z = (n0, m0)` such that
//!
//! ```text
//! c(z) = [ n(L⁺) − F_tip ;  (m(L⁺) − M_tip) / L ] = 0            (paper eq. 5)
//! ```
//!
//! Newton's method on the six residuals with the Jacobian `∂c/∂z` from the variational
//! equations (see [`super::equations`]) integrated alongside the state, reused while it keeps
//! converging fast (simplified Newton), and a backtracking line search on |c|. Moderate loads
//! (β ≤ 10, see [`bending_load_parameter`]) start from the small-deflection guess; larger
//! loads, or a failed direct solve, use load continuation (λ from 0 to 1, adaptive increments,
//! secant predictor, a corrector-size check that keeps the path on one branch). Moments are
//! divided by L so that both halves of `c` are in newtons.

mod continuation;
mod guess;
mod tip;

use std::cell::RefCell;

use nalgebra::{Const, Matrix3, SMatrix, SVector, Vector3};

use super::equations::{LineCache, RodOde};
use super::integrate::{self, Method, Tangent};
use super::loads::LoadSet;
use super::section::Rod;
use super::state::{self, Block, RodState, Y};
use crate::error::SolveError;
use crate::math::newton::{self, NewtonOptions, NewtonStart, NewtonSystem};
use crate::math::so3;

use self::continuation::continuation;
use self::guess::{balance_guess, load_size_n};

pub use self::guess::bending_load_parameter;
pub use self::tip::{tip_condition_rows, tip_conditions};

/// Pose of the clamped base: position and orientation (third column = rod tangent at s = 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BasePose {
    /// p(0) \[m\].
    pub position_m: Vector3<f64>,
    /// R(0).
    pub rotation: Matrix3<f64>,
}

impl Default for BasePose {
    /// Origin, identity: the rod leaves along +z.
    fn default() -> Self {
        Self { position_m: Vector3::zeros(), rotation: Matrix3::identity() }
    }
}

impl BasePose {
    /// The pose at `position_m` with R(0) from the x-y-z Euler angles `euler_xyz_rad`
    /// ([`so3::euler_xyz_to_matrix`]).
    pub fn from_euler_xyz(position_m: Vector3<f64>, euler_xyz_rad: &Vector3<f64>) -> Self {
        Self { position_m, rotation: so3::euler_xyz_to_matrix(euler_xyz_rad) }
    }

    /// The initial state y(0) for base wrench `(n0, m0)`.
    pub fn initial_state(&self, n0: &Vector3<f64>, m0: &Vector3<f64>) -> Y {
        state::pack(&self.position_m, &so3::matrix_to_quat(&self.rotation), n0, m0)
    }

    /// The initial state y(0) for the base wrench `w`.
    pub fn initial_state_of(&self, w: &BaseWrench) -> Y {
        self.initial_state(&w.force_n, &w.moment_nm)
    }
}

/// The base wrench: the internal force n(0) and moment m(0) just inside the clamp, the
/// reaction the clamp exerts on the rod (global frame). Packed as `z = (n0, m0)` by the shooting
/// solve and the fit ([`BaseWrench::from_z`], [`BaseWrench::z`]).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct BaseWrench {
    /// n(0) \[N\].
    pub force_n: Vector3<f64>,
    /// m(0) [N·m].
    pub moment_nm: Vector3<f64>,
}

impl BaseWrench {
    /// From `z = (n0, m0)`.
    pub fn from_z(z: &Vec6) -> Self {
        Self { force_n: z.fixed_rows::<3>(0).into_owned(), moment_nm: z.fixed_rows::<3>(3).into_owned() }
    }

    /// From the first six numbers of `z`, (n0, m0) (a contact solve's unknowns).
    pub fn from_slice(z: &[f64]) -> Self {
        Self { force_n: Vector3::new(z[0], z[1], z[2]), moment_nm: Vector3::new(z[3], z[4], z[5]) }
    }

    /// As `z = (n0, m0)`.
    pub fn z(&self) -> Vec6 {
        let mut z = Vec6::zeros();
        z.fixed_rows_mut::<3>(0).copy_from(&self.force_n);
        z.fixed_rows_mut::<3>(3).copy_from(&self.moment_nm);
        z
    }
}

/// Controls of the shooting solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ShootingOptions {
    /// Integrator used inside Newton.
    pub method: Method,
    /// Convergence: |c| ≤ `tolerance` × force scale (force scale = max(E I/L², load size)).
    pub tolerance: f64,
    /// Newton iterations per load level.
    pub max_iterations: usize,
    /// Load levels tried by continuation before giving up.
    pub max_load_steps: usize,
    /// Whether a Newton solve from a given guess that fails falls back to the small-deflection
    /// guess and load continuation (`true`), or fails at once (`false`: an optimiser's trial
    /// point, which it then rejects as a step instead of paying for a continuation).
    pub fallback: bool,
}

impl ShootingOptions {
    /// RK4 with 200 steps, |c| ≤ 1e-12 of the force scale.
    pub fn new(rod: &Rod) -> Self {
        Self {
            method: Method::rk4_steps(rod.length_m, 200),
            tolerance: 1e-12,
            max_iterations: 30,
            max_load_steps: 2000,
            fallback: true,
        }
    }
}

/// A converged cantilever solve.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CantileverSolution {
    /// Base reaction n(0) \[N\] (internal force just inside the clamp).
    pub base_force_n: Vector3<f64>,
    /// Base reaction m(0) [N·m].
    pub base_moment_nm: Vector3<f64>,
    /// Newton iterations over all load levels.
    pub iterations: usize,
    /// Load levels solved (1 when no continuation was needed).
    pub load_steps: usize,
    /// |c| at the solution \[N\] (moment part divided by L).
    pub residual_n: f64,
}

impl CantileverSolution {
    /// The solved initial state.
    pub fn initial_state(&self, base: &BasePose) -> Y {
        base.initial_state(&self.base_force_n, &self.base_moment_nm)
    }

    /// The base wrench z = (n0, m0).
    pub fn z(&self) -> Vec6 {
        let (n, m) = (&self.base_force_n, &self.base_moment_nm);
        Vec6::new(n.x, n.y, n.z, m.x, m.y, m.z)
    }
}

/// Six-vector: the unknown base wrench z = (n0, m0) or the tip residual c.
pub type Vec6 = SVector<f64, 6>;

/// Newton iterations over all continuation levels before the solve gives up.
const MAX_TOTAL_ITERATIONS: usize = 5000;
/// Largest load parameter β (see [`bending_load_parameter`]) solved without continuation.
/// The elastica tests confirm the direct solve finds the physical branch up to β = 10.
const DIRECT_MAX_BETA: f64 = 10.0;
/// Largest change of β per continuation level.
const MAX_BETA_STEP: f64 = 1.0;
/// 6 × 6 Jacobian ∂c/∂z.
pub type Mat6 = SMatrix<f64, 6, 6>;

struct Newton<'a> {
    ode: RodOde<'a>,
    base: BasePose,
    method: Method,
    length_m: f64,
    /// Extra stops of the integration (sorted arc lengths), so that c is computed on the same
    /// step partition as an integration that reports there.
    stops: &'a [f64],
    /// Where [`Newton::residual`] keeps the states of its last integration, if wanted.
    recorder: Option<&'a RefCell<Option<StopStates>>>,
}

/// The states of one integration of c(z) at the stops and at the tip, for base wrench `z`.
#[derive(Debug, Clone, PartialEq)]
pub struct StopStates {
    /// The base wrench integrated from.
    pub z: Vec6,
    /// The state at each stop, in order.
    pub at_stops: Vec<Y>,
    /// The state at the tip (after any jump there).
    pub tip: Y,
}

impl Newton<'_> {
    /// Norm of a change of z with moments divided by L (newtons).
    fn dist(&self, v: &Vec6) -> f64 {
        (v.fixed_rows::<3>(0).norm_squared() + v.fixed_rows::<3>(3).norm_squared() / (self.length_m * self.length_m))
            .sqrt()
    }

    fn start(&self, z: &Vec6) -> Y {
        self.base.initial_state_of(&BaseWrench::from_z(z))
    }

    fn finite(y: &Y, s_m: f64) -> Result<(), SolveError> {
        if y.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(SolveError::NonFinite { s_m }) }
    }

    /// c(z) alone, from one plain integration.
    fn residual(&self, z: &Vec6) -> Result<Vec6, SolveError> {
        if let Some(cache) = self.ode.line_cache {
            cache.rewind();
        }
        let mut y = self.start(z);
        let mut at_stops = self.recorder.map(|_| Vec::with_capacity(self.stops.len()));
        integrate::integrate(&self.ode, self.method, &mut y, 0.0, self.length_m, self.stops, |_, _, st| {
            if let Some(v) = at_stops.as_mut() {
                v.push(*st);
            }
        })?;
        if let (Some(cell), Some(at_stops)) = (self.recorder, at_stops) {
            *cell.borrow_mut() = Some(StopStates { z: *z, at_stops, tip: y });
        }
        Self::finite(&y, self.length_m)?;
        Ok(tip_conditions(&self.ode, &y))
    }

    /// c(z) and the exact ∂c/∂z, from one integration of the state with six tangent directions.
    fn residual_and_jacobian(&self, z: &Vec6) -> Result<(Vec6, Mat6), SolveError> {
        let mut d = SMatrix::<f64, { state::TDIM }, 6>::zeros();
        for j in 0..3 {
            d[(Block::N.row() + j, j)] = 1.0; // δn0
            d[(Block::M.row() + j, 3 + j)] = 1.0; // δm0
        }
        let mut t = Tangent { y: self.start(z), d };
        if let Some(cache) = self.ode.line_cache {
            cache.rewind();
        }
        integrate::integrate(&self.ode, self.method, &mut t, 0.0, self.length_m, self.stops, |_, _, _| {})?;
        Self::finite(&t.y, self.length_m)?;
        let mut jac = Mat6::zeros();
        tip_condition_rows(&self.ode, &t.y, &t.d, &mut jac);
        Ok((tip_conditions(&self.ode, &t.y), jac))
    }

    /// Damped Newton from `z` ([`crate::math::newton`], with Jacobian reuse): steps longer than
    /// `radius` (in the scaled norm [`Newton::dist`]) are shortened to it. `Ok((z, iterations,
    /// |c|))` when |c| ≤ tol. `jacobian`: ∂c/∂z known near `z` (a start for the simplified
    /// Newton, refreshed like a stale one).
    fn solve(
        &self,
        z: Vec6,
        jacobian: Option<&Mat6>,
        tol: f64,
        max_iterations: usize,
        radius: f64,
    ) -> Result<(Vec6, usize, f64), (usize, f64)> {
        // A start that already meets the tolerance (the warm start of a re-evaluation at a
        // solved point) needs no Jacobian: one plain integration instead of a tangent one.
        let c0 = self.residual(&z);
        if let Ok(c0) = c0
            && c0.norm() <= tol
        {
            return Ok((z, 0, c0.norm()));
        }
        let start = match (jacobian, c0) {
            (Some(j), Ok(c0)) => NewtonStart { x: z, f: c0, factor: j.lu(), fresh: false },
            _ => match self.residual_and_jacobian(&z) {
                Ok((c, j)) => NewtonStart { x: z, f: c, factor: j.lu(), fresh: true },
                Err(_) => return Err((0, f64::INFINITY)),
            },
        };
        let opts = NewtonOptions {
            tolerance: tol,
            max_iterations,
            radius,
            halvings: 30,
            floor_takes_better: true,
            refresh_residual: false,
        };
        newton::solve(self, start, &opts)
    }
}

/// c(z) = 0 for [`crate::math::newton::solve`].
impl NewtonSystem for Newton<'_> {
    type Vector = Vec6;
    type Factor = nalgebra::LU<f64, Const<6>, Const<6>>;

    fn residual(&self, z: &Vec6) -> Option<Vec6> {
        Newton::residual(self, z).ok()
    }

    fn linearise(&self, z: &Vec6) -> Option<(Vec6, Self::Factor)> {
        self.residual_and_jacobian(z).ok().map(|(c, j)| (c, j.lu()))
    }

    fn newton_step(&self, lu: &Self::Factor, c: &Vec6) -> Option<Vec6> {
        lu.solve(&(-c))
    }

    fn advance(&self, z: &Vec6, t: f64, step: &Vec6) -> Vec6 {
        z + t * step
    }

    fn norm(&self, c: &Vec6) -> f64 {
        c.norm()
    }

    fn step_length(&self, step: &Vec6) -> f64 {
        self.dist(step)
    }
}

/// Solve the clamped–free (or known tip wrench) cantilever for its base wrench.
pub fn solve_cantilever(
    rod: &Rod,
    base: &BasePose,
    loads: &LoadSet,
    opts: &ShootingOptions,
) -> Result<CantileverSolution, SolveError> {
    solve_cantilever_from(rod, base, loads, opts, None)
}

/// [`solve_cantilever`] starting Newton from `guess` (n0, m0) when given, e.g. the solution of
/// a nearby problem; falls back to the small-deflection guess and continuation if that fails.
pub fn solve_cantilever_from(
    rod: &Rod,
    base: &BasePose,
    loads: &LoadSet,
    opts: &ShootingOptions,
    guess: Option<Vec6>,
) -> Result<CantileverSolution, SolveError> {
    solve_cantilever_with_stops(rod, base, loads, opts, guess, None, &[]).map(|(sol, _)| sol)
}

/// [`solve_cantilever_from`] with the integration also stopping at the sorted arc lengths
/// `stops` (in [0, L]): the tip conditions then hold to the tolerance on the same RK step
/// partition as an integration that reports the state there (the fit's residuals), not only on
/// the plain one (the two differ by their truncation errors). `guess_jacobian`: ∂c/∂z near
/// `guess` (saves the tangent integration of Newton's first step). Also returns the states at
/// the stops and at the tip of the integration from the solution (the one whose tip
/// conditions met the tolerance), when the solve ended on one and the method is RK4: the
/// shape at the stops without integrating again. (Dormand–Prince's steps follow the shooting's
/// own error scale, so another integration with them would not take the same steps.)
pub fn solve_cantilever_with_stops(
    rod: &Rod,
    base: &BasePose,
    loads: &LoadSet,
    opts: &ShootingOptions,
    guess: Option<Vec6>,
    guess_jacobian: Option<&Mat6>,
    stops: &[f64],
) -> Result<(CantileverSolution, Option<StopStates>), SolveError> {
    let recorded = RefCell::new(None);
    let scale = residual_scale_n(rod, loads);
    let tol = opts.tolerance * scale;
    let cache = LineCache::default();
    let mut newton = newton(rod, base, loads, opts.method);
    newton.stops = stops;
    newton.recorder = matches!(opts.method, Method::Rk4 { .. }).then_some(&recorded);
    newton.ode.force_scale_n = scale;
    if loads.series().is_some() {
        newton.ode.line_cache = Some(&cache);
    }
    let sol = solve_shooting(&mut newton, rod, base, loads, opts, (guess, guess_jacobian), tol)?;
    let z = sol.z();
    let same = |st: &StopStates| st.z.iter().zip(z.iter()).all(|(a, b)| a.to_bits() == b.to_bits());
    Ok((sol, recorded.into_inner().filter(same)))
}

/// The scale of the shooting's residual |c| \[N\]: the larger of the rod's force scale and the
/// loads' size. A solve stops at |c| ≤ [`ShootingOptions::tolerance`] × this.
pub fn residual_scale_n(rod: &Rod, loads: &LoadSet) -> f64 {
    rod.force_scale_n().max(load_size_n(rod, loads))
}

/// The solve of [`solve_cantilever_with_stops`] with its configured `newton`: from `warm` =
/// (the guess, its Jacobian) when given; else, or when that fails and `opts.fallback` allows,
/// Newton from the small-deflection guess for moderate loads, [`continuation`] beyond.
fn solve_shooting(
    newton: &mut Newton<'_>,
    rod: &Rod,
    base: &BasePose,
    loads: &LoadSet,
    opts: &ShootingOptions,
    warm: (Option<Vec6>, Option<&Mat6>),
    tol: f64,
) -> Result<CantileverSolution, SolveError> {
    if let Some(g) = warm.0 {
        match newton.solve(g, warm.1, tol, opts.max_iterations, f64::INFINITY) {
            Ok((z, it, res)) => return Ok(solution(z, it, 1, res)),
            Err((iterations, residual_n)) if !opts.fallback => {
                return Err(not_converged(rod, loads, iterations, residual_n, 0.0));
            }
            Err(_) => {}
        }
    }
    let guess = balance_guess(rod, base, loads)?;

    // Moderate loads: Newton straight from the small-deflection guess. Beyond that the rod
    // has other equilibria (loops) that Newton could land on, so follow the loading path.
    let beta = bending_load_parameter(rod, loads);
    let limit = MAX_BETA_STEP * opts.max_load_steps as f64;
    if beta > limit {
        return Err(SolveError::LoadTooLarge { beta, limit });
    }
    if beta <= DIRECT_MAX_BETA
        && let Ok((z, it, res)) = newton.solve(guess, None, tol, opts.max_iterations, f64::INFINITY)
    {
        return Ok(solution(z, it, 1, res));
    }
    continuation(newton, rod, loads, opts, guess, beta, tol)
}

/// The shooting's failure after `iterations` at load factor λ = `load_factor`.
fn not_converged(rod: &Rod, loads: &LoadSet, iterations: usize, residual_n: f64, load_factor: f64) -> SolveError {
    SolveError::NotConverged {
        iterations,
        residual_n,
        load_factor,
        load_size_n: load_size_n(rod, loads),
        force_scale_n: rod.force_scale_n(),
    }
}

fn solution(z: Vec6, iterations: usize, load_steps: usize, residual_n: f64) -> CantileverSolution {
    let w = BaseWrench::from_z(&z);
    CantileverSolution { base_force_n: w.force_n, base_moment_nm: w.moment_nm, iterations, load_steps, residual_n }
}

fn newton<'a>(rod: &Rod, base: &BasePose, loads: &'a LoadSet, method: Method) -> Newton<'a> {
    Newton { ode: RodOde::new(rod, loads), base: *base, method, length_m: rod.length_m, stops: &[], recorder: None }
}

/// The tip residual c(z) of eq. (5) for base wrench `z = (n0, m0)` (moment rows divided by L).
pub fn tip_residual(rod: &Rod, base: &BasePose, loads: &LoadSet, method: Method, z: &Vec6) -> Result<Vec6, SolveError> {
    newton(rod, base, loads, method).residual(z)
}

/// c(z) and its Jacobian ∂c/∂z from the variational equations.
pub fn tip_residual_and_jacobian(
    rod: &Rod,
    base: &BasePose,
    loads: &LoadSet,
    method: Method,
    z: &Vec6,
) -> Result<(Vec6, Mat6), SolveError> {
    newton(rod, base, loads, method).residual_and_jacobian(z)
}

/// The rod states at the requested (ascending) arc lengths for a given initial state.
pub fn sample(
    rod: &Rod,
    loads: &LoadSet,
    method: Method,
    y0: &Y,
    outputs: &[f64],
) -> Result<Vec<RodState>, SolveError> {
    let ode = RodOde::new(rod, loads);
    let mut y = *y0;
    let mut out = Vec::with_capacity(outputs.len());
    integrate::integrate(&ode, method, &mut y, 0.0, rod.length_m, outputs, |_, s, y| out.push(RodState::from_y(s, y)))?;
    Ok(out)
}

/// The state at s = L, after any jump there.
pub fn tip_state(rod: &Rod, loads: &LoadSet, method: Method, y0: &Y) -> Result<Y, SolveError> {
    let ode = RodOde::new(rod, loads);
    let mut y = *y0;
    integrate::integrate(&ode, method, &mut y, 0.0, rod.length_m, &[], |_, _, _| {})?;
    Ok(y)
}
