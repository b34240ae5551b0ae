//! Initial-value integration of the rod ODE on [s0, s1]: fixed-step RK4 and adaptive
//! Dormand–Prince 5(4), both stopping exactly at every breakpoint (point-load jumps, ends of
//! distributed loads) and at every requested output arc length.
//!
//! At a stop that is both an output and a jump, the output is the left limit (state before
//! the jump): s = 0 reports the base reaction, s = L the load carried into the tip.
//! Nothing is allocated inside the step loop: stage buffers live on the stack (fixed-size
//! states) or are created once per call.

use nalgebra::{Const, Dyn, OMatrix, SMatrix};

use super::equations::{RodOde, StageLoads};
use super::loads::LineForce;
use super::state::{self, Y};
use crate::error::SolveError;
use lincomb::lincomb_slice;

mod lincomb;

/// Integration method and its step controls.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Method {
    /// Classic fourth-order Runge–Kutta with equal steps no longer than `max_step_m` between stops.
    Rk4 {
        /// Largest step \[m\].
        max_step_m: f64,
    },
    /// [`Method::Rk4`]'s steps, each split into `split` equal steps: a refinement of its
    /// partition whatever the stops (halving `max_step_m` leaves a span shorter than half a
    /// step as it was). The estimator's step check compares the two ([`Method::refined`]).
    Rk4Split {
        /// Largest step before the split \[m\].
        max_step_m: f64,
        /// Steps per step of [`Method::Rk4`] (≥ 1).
        split: usize,
    },
    /// Dormand–Prince 5(4) with local error control (`rtol`, `atol` relative to the rod's length and
    /// force scales; see [`RodOde::error_norm`]). With `rtol = ∞` every step is accepted and the
    /// method runs with fixed steps of `max_step_m`.
    Dopri5 {
        /// Relative tolerance.
        rtol: f64,
        /// Absolute tolerance (in units of L, E I/L², E I/L).
        atol: f64,
        /// Largest step \[m\].
        max_step_m: f64,
    },
}

impl Method {
    /// RK4 with `steps` equal steps over a rod of length `length_m` (more where stops force them).
    pub fn rk4_steps(length_m: f64, steps: usize) -> Self {
        Method::Rk4 { max_step_m: length_m / steps.max(1) as f64 }
    }
    /// This RK4 method with every step split into `factor` more (a Dormand–Prince method is
    /// returned as it is).
    pub fn refined(self, factor: usize) -> Self {
        match self {
            Method::Rk4 { max_step_m } => Method::Rk4Split { max_step_m, split: factor.max(1) },
            Method::Rk4Split { max_step_m, split } => Method::Rk4Split { max_step_m, split: split * factor.max(1) },
            m @ Method::Dopri5 { .. } => m,
        }
    }
    /// The RK4 partition's largest step and split ((max step, 1) for [`Method::Rk4`]); None for
    /// Dormand–Prince.
    pub fn rk4_partition(self) -> Option<(f64, usize)> {
        match self {
            Method::Rk4 { max_step_m } => Some((max_step_m, 1)),
            Method::Rk4Split { max_step_m, split } => Some((max_step_m, split.max(1))),
            Method::Dopri5 { .. } => None,
        }
    }
    /// Dormand–Prince at tolerance `tol` (relative and absolute), steps at most L/20.
    pub fn dopri5(length_m: f64, tol: f64) -> Self {
        Method::Dopri5 { rtol: tol, atol: tol, max_step_m: length_m / 20.0 }
    }
}

/// Counters of one integration.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IntegrationStats {
    /// Accepted steps.
    pub steps: usize,
    /// Rejected steps (Dormand–Prince only).
    pub rejected: usize,
    /// Right-hand-side evaluations.
    pub evaluations: usize,
}

/// A state that Runge–Kutta stages can combine.
pub trait OdeState: Clone {
    /// `self = base + Σ cᵢ kᵢ`.
    fn set_lincomb(&mut self, base: &Self, terms: &[(f64, &Self)]);
    /// `self = Σ cᵢ kᵢ`.
    fn set_sum(&mut self, terms: &[(f64, &Self)]);
}

impl OdeState for Y {
    #[inline]
    fn set_lincomb(&mut self, base: &Self, terms: &[(f64, &Self)]) {
        let mut t: [(f64, &[f64]); 7] = [(0.0, &[]); 7];
        for (slot, (c, k)) in t.iter_mut().zip(terms) {
            *slot = (*c, k.as_slice());
        }
        lincomb_slice(self.as_mut_slice(), Some(base.as_slice()), &t[..terms.len()]);
    }
    #[inline]
    fn set_sum(&mut self, terms: &[(f64, &Self)]) {
        let mut t: [(f64, &[f64]); 7] = [(0.0, &[]); 7];
        for (slot, (c, k)) in t.iter_mut().zip(terms) {
            *slot = (*c, k.as_slice());
        }
        lincomb_slice(self.as_mut_slice(), None, &t[..terms.len()]);
    }
}

/// The state together with `K` tangent directions `∂y/∂z` (one column per parameter, layout
/// of [`state::TDIM`]), on the stack.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tangent<const K: usize> {
    /// The state.
    pub y: Y,
    /// Its derivative with respect to the parameters.
    pub d: SMatrix<f64, { state::TDIM }, K>,
}

/// The state with a run-time number of tangent columns, allocated once per integration.
#[derive(Debug, Clone, PartialEq)]
pub struct DynTangent {
    /// The state.
    pub y: Y,
    /// Its derivative with respect to the parameters (`TDIM` rows).
    pub d: OMatrix<f64, Const<{ state::TDIM }>, Dyn>,
}

/// The shared implementation of [`OdeState`] and [`OdeSystem`] for the two tangent types.
macro_rules! tangent_impls {
    ($ty:ty, $point:ty, $make:expr, $rhs:expr $(, $k:ident)?) => {
        impl<$(const $k: usize)?> OdeState for $ty {
            #[inline]
            fn set_lincomb(&mut self, base: &Self, terms: &[(f64, &Self)]) {
                let (ty, td) = split_terms(terms, |t| (t.y.as_slice(), t.d.as_slice()));
                lincomb_slice(self.y.as_mut_slice(), Some(base.y.as_slice()), &ty[..terms.len()]);
                lincomb_slice(self.d.as_mut_slice(), Some(base.d.as_slice()), &td[..terms.len()]);
            }
            #[inline]
            fn set_sum(&mut self, terms: &[(f64, &Self)]) {
                let (ty, td) = split_terms(terms, |t| (t.y.as_slice(), t.d.as_slice()));
                lincomb_slice(self.y.as_mut_slice(), None, &ty[..terms.len()]);
                lincomb_slice(self.d.as_mut_slice(), None, &td[..terms.len()]);
            }
        }

        impl<$(const $k: usize)?> OdeSystem<$ty> for RodOde<'_> {
            type Point = $point;
            #[inline]
            fn point(&self, s: f64, s_mid: f64) -> $point {
                $make(self, s, s_mid)
            }
            #[inline]
            fn rhs_at(&self, s: f64, point: &$point, y: &$ty, dy: &mut $ty) {
                $rhs(self, s, point, y, dy)
            }
            fn breakpoints(&self) -> &[f64] {
                self.loads.breakpoints()
            }
            fn jump(&self, k: usize, y: &mut $ty) {
                self.apply_jump_with_tangent(k, &mut y.y, &mut y.d);
            }
            #[inline]
            fn project(&self, y: &mut $ty) {
                state::normalize(&mut y.y);
            }
            fn error_norm(&self, err: &$ty, y0: &$ty, y1: &$ty, rtol: f64, atol: f64) -> f64 {
                RodOde::error_norm(self, &err.y, &y0.y, &y1.y, rtol, atol)
            }
        }
    };
}

// Few fixed columns (the shooting Jacobian): the basis, if needed, is evaluated per stage.
tangent_impls!(
    Tangent<K>,
    LineForce,
    |ode: &RodOde, s, s_mid| ode.line_force(s, s_mid),
    |ode: &RodOde, s, lf: &LineForce, y: &Tangent<K>, dy: &mut Tangent<K>| {
        if let Some(at) = lf.tendon_at {
            return tendon_rhs(ode, s, at, lf, &[], y, dy);
        }
        let kin = ode.derivative_with(lf, &y.y, &mut dy.y);
        ode.tangent_derivative(s, &y.y, &kin, &y.d, &mut dy.d);
    },
    K
);
// Many columns (the fit's Jacobian): the loads and the Fourier basis once per arc length.
tangent_impls!(
    DynTangent,
    StageLoads,
    |ode: &RodOde, s, s_mid| ode.stage_loads(s, s_mid),
    |ode: &RodOde, _s, point: &StageLoads, y: &DynTangent, dy: &mut DynTangent| {
        if let Some(at) = point.line.tendon_at {
            return tendon_rhs(ode, _s, at, &point.line, &point.phi, y, dy);
        }
        let kin = ode.derivative_with(&point.line, &y.y, &mut dy.y);
        ode.tangent_derivative_with(&point.phi, &y.y, &kin, &y.d, &mut dy.d);
    }
);

/// The state and tangent derivative at a stage with tendons (kept out of the tendon-free
/// path): the plain tangent equations plus the tendons' part ([`RodOde::add_tendon_tangents_at`]).
#[inline(never)]
fn tendon_rhs<T: TangentParts>(ode: &RodOde, s: f64, at: (f64, f64), lf: &LineForce, phi: &[f64], y: &T, dy: &mut T) {
    let (yy, d) = y.parts();
    let (dyy, dd) = dy.parts_mut();
    // One solve of the stage system (T5) serves the state and the tangent (T6).
    let (kin, stage) = ode.derivative_with_tendon_stage(at, lf, yy, dyy);
    if phi.is_empty() {
        ode.tangent_derivative(s, yy, &kin, d, dd);
    } else {
        ode.tangent_derivative_with(phi, yy, &kin, d, dd);
    }
    ode.add_tendon_tangents_at(stage.as_ref(), phi, &kin, d, dd);
}

/// The tangent columns of a tangent type with `D` columns in storage `S`.
type Columns<D, S> = nalgebra::Matrix<f64, Const<{ state::TDIM }>, D, S>;

/// The state and the tangent columns of the two tangent types.
trait TangentParts {
    type D: nalgebra::Dim;
    type S: nalgebra::StorageMut<f64, Const<{ state::TDIM }>, Self::D>;
    fn parts(&self) -> (&Y, &Columns<Self::D, Self::S>);
    fn parts_mut(&mut self) -> (&mut Y, &mut Columns<Self::D, Self::S>);
}

impl<const K: usize> TangentParts for Tangent<K> {
    type D = Const<K>;
    type S = nalgebra::ArrayStorage<f64, { state::TDIM }, K>;
    fn parts(&self) -> (&Y, &SMatrix<f64, { state::TDIM }, K>) {
        (&self.y, &self.d)
    }
    fn parts_mut(&mut self) -> (&mut Y, &mut SMatrix<f64, { state::TDIM }, K>) {
        (&mut self.y, &mut self.d)
    }
}

impl TangentParts for DynTangent {
    type D = Dyn;
    type S = nalgebra::VecStorage<f64, Const<{ state::TDIM }>, Dyn>;
    fn parts(&self) -> (&Y, &OMatrix<f64, Const<{ state::TDIM }>, Dyn>) {
        (&self.y, &self.d)
    }
    fn parts_mut(&mut self) -> (&mut Y, &mut OMatrix<f64, Const<{ state::TDIM }>, Dyn>) {
        (&mut self.y, &mut self.d)
    }
}

type Terms<'a> = [(f64, &'a [f64]); 7];

/// Up to seven `(c, state)` terms as slices of the state and of its tangent (stack only).
#[inline(always)]
fn split_terms<'a, T>(
    terms: &[(f64, &'a T)],
    parts: impl Fn(&'a T) -> (&'a [f64], &'a [f64]),
) -> (Terms<'a>, Terms<'a>) {
    let mut ty: Terms<'a> = [(0.0, &[]); 7];
    let mut td: Terms<'a> = [(0.0, &[]); 7];
    for (i, (c, k)) in terms.iter().enumerate() {
        let (a, b) = parts(k);
        ty[i] = (*c, a);
        td[i] = (*c, b);
    }
    (ty, td)
}

/// What the integrators need from an ODE: its right-hand side, jumps and projection.
pub trait OdeSystem<S: OdeState> {
    /// What the right-hand side needs at one arc length apart from the state (here: the loads
    /// there), so that stages at the same arc length evaluate it once.
    type Point;
    /// The [`OdeSystem::Point`] at `s` for a step whose midpoint is `s_mid`.
    fn point(&self, s: f64, s_mid: f64) -> Self::Point;
    /// `dy = y'(s)` given the point data at `s`.
    fn rhs_at(&self, s: f64, point: &Self::Point, y: &S, dy: &mut S);
    /// `dy = y'(s)` for a step whose midpoint is `s_mid`.
    #[inline]
    fn rhs(&self, s: f64, s_mid: f64, y: &S, dy: &mut S) {
        let point = self.point(s, s_mid);
        self.rhs_at(s, &point, y, dy);
    }
    /// Sorted arc lengths where the integration must stop and [`OdeSystem::jump`] applies.
    fn breakpoints(&self) -> &[f64];
    /// Apply the discontinuity at breakpoint `k`.
    fn jump(&self, k: usize, y: &mut S);
    /// Pull the state back onto its manifold after a step (here: |q| = 1).
    fn project(&self, y: &mut S);
    /// Weighted norm of a local error estimate; ≤ 1 means acceptable.
    fn error_norm(&self, err: &S, y0: &S, y1: &S, rtol: f64, atol: f64) -> f64;
}

impl OdeSystem<Y> for RodOde<'_> {
    type Point = LineForce;
    #[inline]
    fn point(&self, s: f64, s_mid: f64) -> LineForce {
        self.line_force(s, s_mid)
    }
    #[inline]
    fn rhs_at(&self, _s: f64, point: &LineForce, y: &Y, dy: &mut Y) {
        self.derivative_with(point, y, dy);
    }
    fn breakpoints(&self) -> &[f64] {
        self.loads.breakpoints()
    }
    fn jump(&self, k: usize, y: &mut Y) {
        self.apply_jump(k, y);
    }
    #[inline]
    fn project(&self, y: &mut Y) {
        state::normalize(y);
    }
    fn error_norm(&self, err: &Y, y0: &Y, y1: &Y, rtol: f64, atol: f64) -> f64 {
        RodOde::error_norm(self, err, y0, y1, rtol, atol)
    }
}

/// Integrate `y` from `s0` to `s1`, calling `observe(i, outputs[i], &y)` at each requested arc
/// length (sorted, within [s0, s1]). On return `y` is the state at `s1` after any jump there.
pub fn integrate<S, Sys, F>(
    sys: &Sys,
    method: Method,
    y: &mut S,
    s0: f64,
    s1: f64,
    outputs: &[f64],
    mut observe: F,
) -> Result<IntegrationStats, SolveError>
where
    S: OdeState,
    Sys: OdeSystem<S>,
    F: FnMut(usize, f64, &S),
{
    check_outputs(outputs, s0, s1)?;
    let mut stats = IntegrationStats::default();
    let bps = sys.breakpoints();
    let mut ib = bps.partition_point(|&b| b < s0);
    let mut io = 0;
    let mut s = s0;
    let mut dp = DopriState::new(method, s1 - s0, y);
    let mut rk = Rk4Work::new(y);
    // The RK4 point data at the current s, carried over from the last stage of the previous
    // segment; dropped at a jump (the loads there may differ on the two sides).
    let mut start: Option<Sys::Point> = None;
    loop {
        while io < outputs.len() && outputs[io] <= s {
            observe(io, outputs[io], y);
            io += 1;
        }
        while ib < bps.len() && bps[ib] <= s {
            sys.jump(ib, y);
            start = None;
            ib += 1;
        }
        if s >= s1 {
            return Ok(stats);
        }
        let mut target = s1;
        if ib < bps.len() && bps[ib] < target {
            target = bps[ib];
        }
        if io < outputs.len() && outputs[io] < target {
            target = outputs[io];
        }
        let segment = Segment { s, target };
        match method {
            Method::Rk4 { max_step_m } => rk.advance(sys, y, segment, (max_step_m, 1), &mut start, &mut stats)?,
            Method::Rk4Split { max_step_m, split } => {
                rk.advance(sys, y, segment, (max_step_m, split.max(1)), &mut start, &mut stats)?
            }
            Method::Dopri5 { rtol, atol, max_step_m } => {
                dp.advance(sys, y, segment, Dopri5Tolerances { rtol, atol, max_step_m }, &mut stats)?
            }
        }
        s = target;
    }
}

pub(crate) fn check_outputs(outputs: &[f64], s0: f64, s1: f64) -> Result<(), SolveError> {
    for (i, &o) in outputs.iter().enumerate() {
        if o.is_nan() || o < s0 || o > s1 {
            return Err(SolveError::OutputOutsideRod { s_m: o, start_m: s0, end_m: s1 });
        }
        if i > 0 && o < outputs[i - 1] {
            return Err(SolveError::OutputsNotSorted { index: i, s_m: o });
        }
    }
    Ok(())
}

/// The equal RK4 steps from `s` to `target` (> s) of at most `max_step`, each split into
/// `split`: (start, end, h) of each, the last ending exactly at `target`.
pub(crate) fn rk4_steps(s: f64, target: f64, max_step: f64, split: usize) -> impl Iterator<Item = (f64, f64, f64)> {
    let span = target - s;
    let n = ((span / max_step) * (1.0 - 1e-12)).ceil().max(1.0) as usize * split.max(1);
    let h = span / n as f64;
    (0..n).map(move |i| {
        let si = s + i as f64 * h;
        (si, if i + 1 == n { target } else { si + h }, h)
    })
}

/// One segment of an integration, from `s` to `target` (> s unless empty), with no breakpoint
/// or output strictly inside.
#[derive(Debug, Clone, Copy)]
struct Segment {
    /// Start \[m\].
    s: f64,
    /// End \[m\].
    target: f64,
}

/// The step control of [`Method::Dopri5`].
#[derive(Debug, Clone, Copy)]
struct Dopri5Tolerances {
    /// Relative tolerance.
    rtol: f64,
    /// Absolute tolerance.
    atol: f64,
    /// Largest step \[m\].
    max_step_m: f64,
}

struct Rk4Work<S> {
    k1: S,
    k2: S,
    k3: S,
    k4: S,
    tmp: S,
}

impl<S: OdeState> Rk4Work<S> {
    fn new(y: &S) -> Self {
        Self { k1: y.clone(), k2: y.clone(), k3: y.clone(), k4: y.clone(), tmp: y.clone() }
    }

    /// Equal RK4 steps of at most `max_step` over the `segment` from `s` to `target`.
    ///
    /// ```text
    /// k1 = f(s, y)            k2 = f(s + h/2, y + h/2 k1)
    /// k3 = f(s + h/2, y + h/2 k2)   k4 = f(s + h, y + h k3)
    /// y ← y + h/6 (k1 + 2 k2 + 2 k3 + k4)
    /// ```
    /// The state-independent part of f ([`OdeSystem::point`]) is evaluated once per arc length:
    /// k2 and k3 share it, and k4 hands it to the next step's k1. `start` holds it at `s` if
    /// known (a segment ending where no jump follows passes it on) and at `target` on return.
    fn advance<Sys: OdeSystem<S>>(
        &mut self,
        sys: &Sys,
        y: &mut S,
        segment: Segment,
        (max_step, split): (f64, usize),
        start: &mut Option<Sys::Point>,
        stats: &mut IntegrationStats,
    ) -> Result<(), SolveError> {
        let Segment { s, target } = segment;
        let span = target - s;
        if span <= 0.0 {
            return Ok(());
        }
        if max_step.is_nan() || max_step <= 0.0 {
            return Err(SolveError::BadStep { step_m: max_step });
        }
        let mid = 0.5 * (s + target);
        let mut p0 = start.take().unwrap_or_else(|| sys.point(s, mid));
        let mut n = 0;
        for (si, end, h) in rk4_steps(s, target, max_step, split) {
            n += 1;
            sys.rhs_at(si, &p0, y, &mut self.k1);
            let ph = sys.point(si + 0.5 * h, mid);
            self.tmp.set_lincomb(y, &[(0.5 * h, &self.k1)]);
            sys.rhs_at(si + 0.5 * h, &ph, &self.tmp, &mut self.k2);
            self.tmp.set_lincomb(y, &[(0.5 * h, &self.k2)]);
            sys.rhs_at(si + 0.5 * h, &ph, &self.tmp, &mut self.k3);
            p0 = sys.point(end, mid);
            self.tmp.set_lincomb(y, &[(h, &self.k3)]);
            sys.rhs_at(end, &p0, &self.tmp, &mut self.k4);
            self.tmp
                .set_lincomb(y, &[(h / 6.0, &self.k1), (h / 3.0, &self.k2), (h / 3.0, &self.k3), (h / 6.0, &self.k4)]);
            std::mem::swap(y, &mut self.tmp);
            sys.project(y);
        }
        *start = Some(p0);
        stats.steps += n;
        stats.evaluations += 4 * n;
        Ok(())
    }
}

// Dormand & Prince (1980) 5(4) tableau, as in Hairer, Nørsett & Wanner, Table II.5.2.
const C2: f64 = 1.0 / 5.0;
const C3: f64 = 3.0 / 10.0;
const C4: f64 = 4.0 / 5.0;
const C5: f64 = 8.0 / 9.0;
const A21: f64 = 1.0 / 5.0;
const A31: f64 = 3.0 / 40.0;
const A32: f64 = 9.0 / 40.0;
const A41: f64 = 44.0 / 45.0;
const A42: f64 = -56.0 / 15.0;
const A43: f64 = 32.0 / 9.0;
const A51: f64 = 19372.0 / 6561.0;
const A52: f64 = -25360.0 / 2187.0;
const A53: f64 = 64448.0 / 6561.0;
const A54: f64 = -212.0 / 729.0;
const A61: f64 = 9017.0 / 3168.0;
const A62: f64 = -355.0 / 33.0;
const A63: f64 = 46732.0 / 5247.0;
const A64: f64 = 49.0 / 176.0;
const A65: f64 = -5103.0 / 18656.0;
const B1: f64 = 35.0 / 384.0;
const B3: f64 = 500.0 / 1113.0;
const B4: f64 = 125.0 / 192.0;
const B5: f64 = -2187.0 / 6784.0;
const B6: f64 = 11.0 / 84.0;
// E = b(5th order) − b̂(4th order).
const E1: f64 = 71.0 / 57600.0;
const E3: f64 = -71.0 / 16695.0;
const E4: f64 = 71.0 / 1920.0;
const E5: f64 = -17253.0 / 339200.0;
const E6: f64 = 22.0 / 525.0;
const E7: f64 = -1.0 / 40.0;

/// Largest number of accepted plus rejected Dormand–Prince steps in one integration.
const MAX_ADAPTIVE_STEPS: usize = 1_000_000;

struct DopriState<S> {
    h: f64,
    k: [S; 7],
    y5: S,
    tmp: S,
    err: S,
}

impl<S: OdeState> DopriState<S> {
    fn new(method: Method, span: f64, y: &S) -> Self {
        let h = match method {
            Method::Dopri5 { max_step_m, .. } => max_step_m.min(span * 0.01),
            Method::Rk4 { .. } | Method::Rk4Split { .. } => 0.0,
        };
        Self { h, k: std::array::from_fn(|_| y.clone()), y5: y.clone(), tmp: y.clone(), err: y.clone() }
    }

    /// Adaptive steps over the `segment` under the tolerances `tol`.
    fn advance<Sys: OdeSystem<S>>(
        &mut self,
        sys: &Sys,
        y: &mut S,
        segment: Segment,
        tol: Dopri5Tolerances,
        stats: &mut IntegrationStats,
    ) -> Result<(), SolveError> {
        let Segment { s: s_start, target } = segment;
        let Dopri5Tolerances { rtol, atol, max_step_m: max_step } = tol;
        if max_step.is_nan() || max_step <= 0.0 {
            return Err(SolveError::BadStep { step_m: max_step });
        }
        let mid = 0.5 * (s_start + target);
        let min_step = 1e-14 * (target.abs() + 1.0);
        let mut s = s_start;
        while s < target {
            let remaining = target - s;
            let mut h = self.h.min(max_step);
            let last = h >= remaining * (1.0 - 1e-10);
            if last {
                h = remaining;
            }
            let [k1, k2, k3, k4, k5, k6, k7] = &mut self.k;
            let tmp = &mut self.tmp;
            sys.rhs(s, mid, y, k1);
            tmp.set_lincomb(y, &[(h * A21, k1)]);
            sys.rhs(s + C2 * h, mid, tmp, k2);
            tmp.set_lincomb(y, &[(h * A31, k1), (h * A32, k2)]);
            sys.rhs(s + C3 * h, mid, tmp, k3);
            tmp.set_lincomb(y, &[(h * A41, k1), (h * A42, k2), (h * A43, k3)]);
            sys.rhs(s + C4 * h, mid, tmp, k4);
            tmp.set_lincomb(y, &[(h * A51, k1), (h * A52, k2), (h * A53, k3), (h * A54, k4)]);
            sys.rhs(s + C5 * h, mid, tmp, k5);
            tmp.set_lincomb(y, &[(h * A61, k1), (h * A62, k2), (h * A63, k3), (h * A64, k4), (h * A65, k5)]);
            sys.rhs(s + h, mid, tmp, k6);
            self.y5.set_lincomb(y, &[(h * B1, k1), (h * B3, k3), (h * B4, k4), (h * B5, k5), (h * B6, k6)]);
            sys.rhs(s + h, mid, &self.y5, k7);
            // Local error estimate y5 − y4 = h Σ eᵢ kᵢ.
            self.err.set_sum(&[(h * E1, k1), (h * E3, k3), (h * E4, k4), (h * E5, k5), (h * E6, k6), (h * E7, k7)]);
            let err_norm = sys.error_norm(&self.err, y, &self.y5, rtol, atol);
            stats.evaluations += 7;
            if !err_norm.is_finite() {
                return Err(SolveError::NonFinite { s_m: s });
            }
            let factor = if err_norm == 0.0 { 5.0 } else { (0.9 * err_norm.powf(-0.2)).clamp(0.2, 5.0) };
            if err_norm <= 1.0 {
                std::mem::swap(y, &mut self.y5);
                sys.project(y);
                stats.steps += 1;
                s = if last { target } else { s + h };
                // A step shortened to hit a stop does not shrink the next one.
                self.h = if last { self.h.max(h * factor) } else { h * factor };
            } else {
                stats.rejected += 1;
                self.h = h * factor.min(1.0);
                if self.h < min_step {
                    return Err(SolveError::StepTooSmall { s_m: s, step_m: self.h });
                }
            }
            if stats.steps + stats.rejected > MAX_ADAPTIVE_STEPS {
                return Err(SolveError::TooManySteps { s_m: s, steps: MAX_ADAPTIVE_STEPS });
            }
        }
        Ok(())
    }
}
