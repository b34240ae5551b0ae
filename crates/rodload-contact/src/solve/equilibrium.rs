//! The equilibrium at one travel: the unknowns (z, then σ_k, μ_k per contact), the residual
//! r(x) (tip conditions, gaps, tangency) with its exact Jacobian, and Newton on it.

use nalgebra::{DMatrix, DVector, Vector3};

use super::ContactOptions;
use crate::error::SolveError;
use crate::math::newton::{self, NewtonOptions, NewtonStart, NewtonSystem};
use crate::math::so3;
use crate::peg::{self, Peg};
use crate::rod::equations::{ContactColumns, RodOde};
use crate::rod::integrate::{self, DynTangent, Method};
use crate::rod::shooting::{self, BasePose, BaseWrench};
use crate::rod::state::{self, Block, RodState};
use crate::rod::{ContactLoad, LoadSet, Rod};

#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Active {
    pub(super) peg: usize,
    pub(super) sigma: f64,
    pub(super) mu: f64,
    pub(super) at_tip: bool,
}

pub(super) struct Problem<'a> {
    pub(super) rod: &'a Rod,
    pub(super) base: &'a BasePose,
    pub(super) user: &'a LoadSet,
    pub(super) pegs: &'a [Peg],
    pub(super) starts: Vec<Vector3<f64>>,
    /// Unit direction of each peg's travel (the side it pushes from).
    pub(super) approach: Vec<Vector3<f64>>,
    pub(super) rod_radius_m: f64,
    pub(super) force_scale_n: f64,
}

/// Unknowns: z then (σ, μ) per interior contact or μ per tip contact.
pub(super) fn pack(z: &[f64; 6], active: &[Active]) -> DVector<f64> {
    let mut x: Vec<f64> = z.to_vec();
    for a in active {
        if !a.at_tip {
            x.push(a.sigma);
        }
        x.push(a.mu);
    }
    DVector::from_vec(x)
}

pub(super) fn unpack(x: &DVector<f64>, active: &mut [Active], length_m: f64) -> [f64; 6] {
    let mut i = 6;
    for a in active.iter_mut() {
        if !a.at_tip {
            a.sigma = x[i].clamp(1e-9 * length_m, length_m);
            i += 1;
        }
        a.mu = x[i];
        i += 1;
    }
    [x[0], x[1], x[2], x[3], x[4], x[5]]
}

impl Problem<'_> {
    pub(super) fn center(&self, k: usize, t: f64) -> Vector3<f64> {
        self.starts[k] + t * (self.pegs[k].center_m - self.starts[k])
    }

    pub(super) fn r_sum(&self, k: usize) -> f64 {
        self.pegs[k].radius_m + self.rod_radius_m
    }

    /// Analytic clearance of peg k from a sampled rod: smallest axis distance minus the
    /// contact distance (the infinite-cylinder gap, used for step control only) \[m\].
    pub(super) fn clearance_of(&self, k: usize, t: f64, shape: &[RodState]) -> f64 {
        let c = self.center(k, t);
        shape.iter().map(|st| self.pegs[k].axis_offset(&c, &st.p_m).0).fold(f64::INFINITY, f64::min) - self.r_sum(k)
    }

    /// Clearance of peg k at travel t from the rod under the user loads and `active` contacts
    /// with zero base wrench guesses; only used at t = 0 where no contact acts.
    pub(super) fn clearance(&self, k: usize, t: f64, active: &[Active]) -> f64 {
        let l = self.rod.length_m;
        match self.loads(active, t).and_then(|loads| {
            let sol =
                shooting::solve_cantilever(self.rod, self.base, &loads, &shooting::ShootingOptions::new(self.rod))?;
            let s: Vec<f64> = (0..=200).map(|i| l * i as f64 / 200.0).collect();
            shooting::sample(self.rod, &loads, Method::rk4_steps(l, 100), &sol.initial_state(self.base), &s)
        }) {
            Ok(shape) => self.clearance_of(k, t, &shape),
            Err(_) => 0.0,
        }
    }

    pub(super) fn loads(&self, active: &[Active], t: f64) -> Result<LoadSet, SolveError> {
        let contacts: Vec<ContactLoad> =
            active.iter().map(|a| self.pegs[a.peg].contact_load(&self.center(a.peg, t), a.sigma, a.mu)).collect();
        Ok(self.user.with_contacts(self.rod.length_m, contacts)?)
    }

    /// Residual r(x) and, if asked, its Jacobian, at travel t.
    pub(super) fn evaluate(
        &self,
        x: &DVector<f64>,
        active: &[Active],
        t: f64,
        method: Method,
        want_jacobian: bool,
    ) -> Result<(DVector<f64>, Option<DMatrix<f64>>), SolveError> {
        let l = self.rod.length_m;
        let mut act = active.to_vec();
        let z = unpack(x, &mut act, l);
        let loads = self.loads(&act, t)?;
        let n = x.len();
        let (columns, rows) = unknown_columns(&act);
        let mut ode = RodOde::new(self.rod, &loads);
        ode.contact_columns = &columns;
        ode.force_scale_n = self.force_scale_n;
        let (order, outputs) = contact_order(&act);
        let y0 = self.base.initial_state_of(&BaseWrench::from_slice(&z));
        let fs = self.force_scale_n;
        let mut r = DVector::zeros(n);
        let mut jac = want_jacobian.then(|| DMatrix::zeros(n, n));
        let mut contact_rows =
            |i: usize, y: &state::Y, d: Option<&nalgebra::OMatrix<f64, nalgebra::Const<12>, nalgebra::Dyn>>| {
                let k = order[i];
                let a = &act[k];
                let c = &loads.contacts()[k];
                let p = state::p(y);
                let rot = so3::quat_to_matrix(&state::q(y));
                let d3 = rot.column(2).into_owned();
                let (nu, dist) = c.direction(&p);
                let g = dist - self.r_sum(a.peg);
                let h = nu.dot(&d3);
                r[rows[k]] = fs * g / l;
                if !a.at_tip {
                    r[rows[k] + 1] = fs * h;
                }
                let (Some(jac), Some(d)) = (jac.as_mut(), d) else { return };
                let row_g = rows[k];
                let mut put = |j: usize, dp: Vector3<f64>, dth: Vector3<f64>| {
                    jac[(row_g, j)] += fs * nu.dot(&dp) / l;
                    if !a.at_tip {
                        let dnu = c.direction_derivative(&nu, dist, &dp);
                        jac[(row_g + 1, j)] += fs * (dnu.dot(&d3) + nu.dot(&(rot * dth.cross(&Vector3::z()))));
                    }
                };
                for j in 0..n {
                    let cj = d.column(j);
                    put(j, state::tangent_block(&cj, Block::P), state::tangent_block(&cj, Block::Theta));
                }
                // Moving σ_k moves the evaluation point along the rod: + y'(σ⁻) δσ.
                if let Some(js) = columns[k].sigma {
                    let rate = ode.tangent_rate(a.sigma, a.sigma - 1e-9 * l, y);
                    put(js, state::tangent_block(&rate, Block::P), state::tangent_block(&rate, Block::Theta));
                }
            };
        if want_jacobian {
            let mut tan = DynTangent { y: y0, d: wrench_seed(n) };
            crate::rod::tangents::integrate_tangents(&ode, method, &mut tan, 0.0, l, &outputs, |i, _, y, d| {
                contact_rows(i, y, Some(d))
            })?;
            finite(&tan.y, l)?;
            let c = shooting::tip_conditions(&ode, &tan.y);
            r.rows_mut(0, 6).copy_from(&c);
            if let Some(jac) = jac.as_mut() {
                let mut top = jac.fixed_rows_mut::<6>(0);
                shooting::tip_condition_rows(&ode, &tan.y, &tan.d, &mut top);
            }
        } else {
            let mut y = y0;
            integrate::integrate(&ode, method, &mut y, 0.0, l, &outputs, |i, _, st| contact_rows(i, st, None))?;
            finite(&y, l)?;
            r.rows_mut(0, 6).copy_from(&shooting::tip_conditions(&ode, &y));
        }
        Ok((r, jac))
    }

    /// Damped Newton from `x` at travel t ([`crate::math::newton`]: the Jacobian reused while a
    /// step still reduces |r| by a factor 10; an exact Jacobian costs about as much as
    /// `1 + columns/2` plain residuals). Returns the solution, iterations and |r|.
    pub(super) fn newton(
        &self,
        x: DVector<f64>,
        active: &[Active],
        t: f64,
        method: Method,
        tolerance: f64,
        opts: &ContactOptions,
    ) -> Result<(DVector<f64>, usize, f64), (usize, f64)> {
        let sys = Equilibrium { problem: self, active, t, method };
        let Some((f, factor)) = sys.linearise(&x) else {
            return Err((0, f64::INFINITY));
        };
        let newton_opts = NewtonOptions {
            tolerance: tolerance * self.force_scale_n,
            max_iterations: opts.max_iterations,
            radius: f64::INFINITY,
            halvings: 25,
            floor_takes_better: false,
            refresh_residual: true,
        };
        newton::solve(&sys, NewtonStart { x, f, factor, fresh: true }, &newton_opts)
    }

    /// The shape at travel t, sampled every `ds` metres (plus every contact point).
    pub(super) fn shape(
        &self,
        z: &[f64; 6],
        active: &[Active],
        t: f64,
        method: Method,
        ds: f64,
    ) -> Result<Vec<RodState>, SolveError> {
        let l = self.rod.length_m;
        let loads = self.loads(active, t)?;
        let n = (l / ds).ceil() as usize;
        let outputs: Vec<f64> = (0..=n).map(|i| l * i as f64 / n as f64).collect();
        let y0 = self.base.initial_state_of(&BaseWrench::from_slice(z));
        shooting::sample(self.rod, &loads, method, &y0, &outputs)
    }
}

/// r(x) = 0 at travel t with the contacts `active`, for [`crate::math::newton::solve`].
struct Equilibrium<'p, 'a> {
    problem: &'p Problem<'a>,
    active: &'p [Active],
    t: f64,
    method: Method,
}

impl NewtonSystem for Equilibrium<'_, '_> {
    type Vector = DVector<f64>;
    type Factor = nalgebra::LU<f64, nalgebra::Dyn, nalgebra::Dyn>;

    fn residual(&self, x: &DVector<f64>) -> Option<DVector<f64>> {
        self.problem.evaluate(x, self.active, self.t, self.method, false).ok().map(|(r, _)| r)
    }

    fn linearise(&self, x: &DVector<f64>) -> Option<(DVector<f64>, Self::Factor)> {
        match self.problem.evaluate(x, self.active, self.t, self.method, true) {
            Ok((r, Some(jac))) => Some((r, jac.lu())),
            _ => None,
        }
    }

    fn newton_step(&self, lu: &Self::Factor, r: &DVector<f64>) -> Option<DVector<f64>> {
        lu.solve(&(-r))
    }

    fn advance(&self, x: &DVector<f64>, t: f64, step: &DVector<f64>) -> DVector<f64> {
        x + t * step
    }

    fn norm(&self, r: &DVector<f64>) -> f64 {
        r.norm()
    }

    fn step_length(&self, step: &DVector<f64>) -> f64 {
        step.norm()
    }
}

pub(super) fn finite(y: &state::Y, s_m: f64) -> Result<(), SolveError> {
    if y.iter().all(|v| v.is_finite()) { Ok(()) } else { Err(SolveError::NonFinite { s_m }) }
}

/// parry's gap between the peg and the rod within ±0.5 mm of the contact, sampled every 20 µm
/// (chords then deviate from the curve by κ h²/8 < 1 nm).
pub(super) fn local_gap(
    problem: &Problem,
    a: &Active,
    loads: &LoadSet,
    method: Method,
    y0: &state::Y,
) -> Result<f64, SolveError> {
    let l = problem.rod.length_m;
    let (lo, hi) = ((a.sigma - 5e-4).max(0.0), (a.sigma + 5e-4).min(l));
    let n = ((hi - lo) / 2e-5).ceil().max(2.0) as usize;
    let s: Vec<f64> = (0..=n).map(|i| lo + (hi - lo) * i as f64 / n as f64).collect();
    let states = shooting::sample(problem.rod, loads, method, y0, &s)?;
    let peg = &problem.pegs[a.peg];
    Ok(peg::min_gap_along(peg, &problem.center(a.peg, 1.0), &states, problem.rod_radius_m, 1e-3)
        .map(|g| g.0)
        .unwrap_or(f64::INFINITY))
}

/// The columns of the unknowns (0..6 the base wrench, then each contact's σ, interior only,
/// and μ) and the first residual row of each contact (its gap, then its tangency if interior).
fn unknown_columns(act: &[Active]) -> (Vec<ContactColumns>, Vec<usize>) {
    let mut columns = Vec::with_capacity(act.len());
    let mut rows = Vec::with_capacity(act.len());
    let mut col = 6;
    let mut row = 6;
    for a in act {
        let sigma = if a.at_tip {
            None
        } else {
            col += 1;
            Some(col - 1)
        };
        columns.push(ContactColumns { sigma, magnitude: Some(col) });
        col += 1;
        rows.push(row);
        row += if a.at_tip { 1 } else { 2 };
    }
    (columns, rows)
}

/// The integration's outputs: every contact's arc length (left limit, before its own jump),
/// ascending, with the contacts in that order.
fn contact_order(act: &[Active]) -> (Vec<usize>, Vec<f64>) {
    let mut order: Vec<usize> = (0..act.len()).collect();
    order.sort_by(|&i, &j| act[i].sigma.total_cmp(&act[j].sigma));
    let outputs: Vec<f64> = order.iter().map(|&i| act[i].sigma).collect();
    (order, outputs)
}

/// The tangent seed of the n unknowns: the base wrench's six columns set, the contacts' zero.
fn wrench_seed(n: usize) -> nalgebra::OMatrix<f64, nalgebra::Const<12>, nalgebra::Dyn> {
    let mut dt = nalgebra::OMatrix::<f64, nalgebra::Const<12>, nalgebra::Dyn>::zeros(n);
    for j in 0..3 {
        dt[(Block::N.row() + j, j)] = 1.0;
        dt[(Block::M.row() + j, 3 + j)] = 1.0;
    }
    dt
}
