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
pub use super::tension::Tensions;
use crate::error::SolveError;
use dopri::{Dopri5Tolerances, DopriState};
use lincomb::lincomb_slice;

mod dopri;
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
    /// Number of tangent columns carried (0 for a plain state): the δτ columns of the
    /// [`Tensions`] beside it.
    fn columns(&self) -> usize {
        0
    }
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
            #[inline]
            fn columns(&self) -> usize {
                self.d.ncols()
            }
        }

        impl<$(const $k: usize)?> OdeSystem<$ty> for RodOde<'_> {
            type Point = $point;
            #[inline]
            fn point(&self, s: f64, s_mid: f64) -> $point {
                $make(self, s, s_mid)
            }
            #[inline]
            fn rhs_at(&self, s: f64, point: &$point, y: &$ty, ten: &Tensions, dy: &mut $ty, dten: &mut Tensions) {
                $rhs(self, s, point, y, ten, dy, dten)
            }
            fn breakpoints(&self) -> &[f64] {
                self.loads.breakpoints()
            }
            fn jump(&self, k: usize, y: &mut $ty, ten: &mut Tensions) {
                self.apply_jump_with_tangent(k, &mut y.y, &mut y.d, ten);
            }
            fn initial_tensions(&self, columns: usize) -> Tensions {
                RodOde::initial_tensions(self, columns)
            }
            fn tension_error(&self, err: &Tensions, t0: &Tensions, t1: &Tensions, rtol: f64, atol: f64) -> f64 {
                RodOde::tension_error(self, err, t0, t1, rtol, atol)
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
    |ode: &RodOde, s, lf: &LineForce, y: &Tangent<K>, ten: &Tensions, dy: &mut Tangent<K>, dten: &mut Tensions| {
        if let Some(at) = lf.tendon_at {
            return tendon_rhs(ode, s, at, lf, &[], (y, ten), (dy, dten));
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
    |ode: &RodOde, _s, point: &StageLoads, y: &DynTangent, ten: &Tensions, dy: &mut DynTangent, dten: &mut Tensions| {
        if let Some(at) = point.line.tendon_at {
            return tendon_rhs(ode, _s, at, &point.line, &point.phi, (y, ten), (dy, dten));
        }
        let kin = ode.derivative_with(&point.line, &y.y, &mut dy.y);
        ode.tangent_derivative_with(&point.phi, &y.y, &kin, &y.d, &mut dy.d);
    }
);

/// The state and tangent derivative at a stage with tendons (kept out of the tendon-free
/// path): the plain tangent equations plus the tendons' part ([`RodOde::add_tendon_tangents_at`]),
/// and the tensions' rates where tendons have friction (T10).
#[inline(never)]
fn tendon_rhs<T: TangentParts>(
    ode: &RodOde,
    s: f64,
    at: (f64, f64),
    lf: &LineForce,
    phi: &[f64],
    (y, ten): (&T, &Tensions),
    (dy, dten): (&mut T, &mut Tensions),
) {
    let (yy, d) = y.parts();
    let (dyy, dd) = dy.parts_mut();
    // One solve of the stage system (T5) serves the state and the tangent (T6).
    let (kin, stage) = ode.derivative_with_tendon_stage(at, lf, yy, ten.values(), dyy, Some(dten));
    if phi.is_empty() {
        ode.tangent_derivative(s, yy, &kin, d, dd);
    } else {
        ode.tangent_derivative_with(phi, yy, &kin, d, dd);
    }
    ode.add_tendon_tangents_at(stage.as_ref(), phi, &kin, (d, ten), (dd, dten));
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
    /// `dy = y'(s)` (and the tensions' `dten = τ'`, T10) given the point data at `s`.
    fn rhs_at(&self, s: f64, point: &Self::Point, y: &S, ten: &Tensions, dy: &mut S, dten: &mut Tensions);
    /// `dy = y'(s)` for a step whose midpoint is `s_mid`.
    #[inline]
    fn rhs(&self, s: f64, s_mid: f64, y: &S, ten: &Tensions, dy: &mut S, dten: &mut Tensions) {
        let point = self.point(s, s_mid);
        self.rhs_at(s, &point, y, ten, dy, dten);
    }
    /// Sorted arc lengths where the integration must stop and [`OdeSystem::jump`] applies.
    fn breakpoints(&self) -> &[f64];
    /// Apply the discontinuity at breakpoint `k`.
    fn jump(&self, k: usize, y: &mut S, ten: &mut Tensions);
    /// The tensions carried beside the state from the start, with `columns` tangent columns
    /// (none: no tendon with friction).
    fn initial_tensions(&self, _columns: usize) -> Tensions {
        Tensions::default()
    }
    /// The tensions' part of a local error estimate: the sum of their squared weighted errors.
    fn tension_error(&self, _err: &Tensions, _t0: &Tensions, _t1: &Tensions, _rtol: f64, _atol: f64) -> f64 {
        0.0
    }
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
    fn rhs_at(&self, _s: f64, point: &LineForce, y: &Y, ten: &Tensions, dy: &mut Y, dten: &mut Tensions) {
        if ten.is_empty() {
            self.derivative_with(point, y, dy);
        } else {
            self.derivative_with_tensions(point, y, ten, dy, dten);
        }
    }
    fn breakpoints(&self) -> &[f64] {
        self.loads.breakpoints()
    }
    fn jump(&self, k: usize, y: &mut Y, ten: &mut Tensions) {
        self.apply_jump(k, y, ten);
    }
    fn initial_tensions(&self, columns: usize) -> Tensions {
        RodOde::initial_tensions(self, columns)
    }
    fn tension_error(&self, err: &Tensions, t0: &Tensions, t1: &Tensions, rtol: f64, atol: f64) -> f64 {
        RodOde::tension_error(self, err, t0, t1, rtol, atol)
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
/// Where tendons have friction, their tensions (T10) are integrated beside `y` from their base
/// values ([`OdeSystem::initial_tensions`]: an integration with friction starts at the base).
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
    let mut ten = sys.initial_tensions(y.columns());
    let mut dp = DopriState::new(method, s1 - s0, y, &ten);
    let mut rk = Rk4Work::new(y, &ten);
    // The RK4 point data at the current s, carried over from the last stage of the previous
    // segment; dropped at a jump (the loads there may differ on the two sides).
    let mut start: Option<Sys::Point> = None;
    loop {
        while io < outputs.len() && outputs[io] <= s {
            observe(io, outputs[io], y);
            io += 1;
        }
        while ib < bps.len() && bps[ib] <= s {
            sys.jump(ib, y, &mut ten);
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
            Method::Rk4 { max_step_m } => {
                rk.advance(sys, (y, &mut ten), segment, (max_step_m, 1), &mut start, &mut stats)?
            }
            Method::Rk4Split { max_step_m, split } => {
                rk.advance(sys, (y, &mut ten), segment, (max_step_m, split.max(1)), &mut start, &mut stats)?
            }
            Method::Dopri5 { rtol, atol, max_step_m } => {
                dp.advance(sys, (y, &mut ten), segment, Dopri5Tolerances { rtol, atol, max_step_m }, &mut stats)?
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

struct Rk4Work<S> {
    k1: S,
    k2: S,
    k3: S,
    k4: S,
    tmp: S,
    /// The tensions' stages (empty without friction).
    t: [Tensions; 5],
}

impl<S: OdeState> Rk4Work<S> {
    fn new(y: &S, ten: &Tensions) -> Self {
        let t = std::array::from_fn(|_| ten.clone());
        Self { k1: y.clone(), k2: y.clone(), k3: y.clone(), k4: y.clone(), tmp: y.clone(), t }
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
        (y, ten): (&mut S, &mut Tensions),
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
        let [t1, t2, t3, t4, tt] = &mut self.t;
        let fric = !ten.is_empty();
        for (si, end, h) in rk4_steps(s, target, max_step, split) {
            n += 1;
            sys.rhs_at(si, &p0, y, ten, &mut self.k1, t1);
            let ph = sys.point(si + 0.5 * h, mid);
            self.tmp.set_lincomb(y, &[(0.5 * h, &self.k1)]);
            if fric {
                tt.set_lincomb(Some(ten), &[(0.5 * h, t1)]);
            }
            sys.rhs_at(si + 0.5 * h, &ph, &self.tmp, tt, &mut self.k2, t2);
            self.tmp.set_lincomb(y, &[(0.5 * h, &self.k2)]);
            if fric {
                tt.set_lincomb(Some(ten), &[(0.5 * h, t2)]);
            }
            sys.rhs_at(si + 0.5 * h, &ph, &self.tmp, tt, &mut self.k3, t3);
            p0 = sys.point(end, mid);
            self.tmp.set_lincomb(y, &[(h, &self.k3)]);
            if fric {
                tt.set_lincomb(Some(ten), &[(h, t3)]);
            }
            sys.rhs_at(end, &p0, &self.tmp, tt, &mut self.k4, t4);
            self.tmp
                .set_lincomb(y, &[(h / 6.0, &self.k1), (h / 3.0, &self.k2), (h / 3.0, &self.k3), (h / 6.0, &self.k4)]);
            if fric {
                tt.set_lincomb(Some(ten), &[(h / 6.0, t1), (h / 3.0, t2), (h / 3.0, t3), (h / 6.0, t4)]);
            }
            std::mem::swap(y, &mut self.tmp);
            if fric {
                std::mem::swap(ten, tt);
            }
            sys.project(y);
        }
        *start = Some(p0);
        stats.steps += n;
        stats.evaluations += 4 * n;
        Ok(())
    }
}
