//! The Dormand–Prince 5(4) steps of [`super::integrate`] with local error control, the
//! tensions of tendons with friction (T10) carried beside the state.

use super::{IntegrationStats, OdeState, OdeSystem, Segment, Tensions};
use crate::error::SolveError;

/// The step control of [`super::Method::Dopri5`].
#[derive(Debug, Clone, Copy)]
pub(super) struct Dopri5Tolerances {
    /// Relative tolerance.
    pub rtol: f64,
    /// Absolute tolerance.
    pub atol: f64,
    /// Largest step \[m\].
    pub max_step_m: f64,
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

pub(super) struct DopriState<S> {
    h: f64,
    k: [S; 7],
    y5: S,
    tmp: S,
    err: S,
    /// The tensions' stages, then y5, tmp, err (empty without friction).
    t: [Tensions; 10],
}

impl<S: OdeState> DopriState<S> {
    pub(super) fn new(method: super::Method, span: f64, y: &S, ten: &Tensions) -> Self {
        let h = match method {
            super::Method::Dopri5 { max_step_m, .. } => max_step_m.min(span * 0.01),
            super::Method::Rk4 { .. } | super::Method::Rk4Split { .. } => 0.0,
        };
        let t = std::array::from_fn(|_| ten.clone());
        Self { h, k: std::array::from_fn(|_| y.clone()), y5: y.clone(), tmp: y.clone(), err: y.clone(), t }
    }

    /// Adaptive steps over the `segment` under the tolerances `tol`.
    pub(super) fn advance<Sys: OdeSystem<S>>(
        &mut self,
        sys: &Sys,
        (y, ten): (&mut S, &mut Tensions),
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
            let err_norm = self.trial(sys, (y, ten), (s, h, mid), (rtol, atol));
            stats.evaluations += 7;
            if !err_norm.is_finite() {
                return Err(SolveError::NonFinite { s_m: s });
            }
            let factor = if err_norm == 0.0 { 5.0 } else { (0.9 * err_norm.powf(-0.2)).clamp(0.2, 5.0) };
            if err_norm <= 1.0 {
                std::mem::swap(y, &mut self.y5);
                std::mem::swap(ten, &mut self.t[7]);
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

    /// One trial step of `h` from `s` (the seven stages into `self.k`, `self.y5` the 5th-order
    /// result), and its weighted error norm.
    fn trial<Sys: OdeSystem<S>>(
        &mut self,
        sys: &Sys,
        (y, ten): (&S, &Tensions),
        (s, h, mid): (f64, f64, f64),
        (rtol, atol): (f64, f64),
    ) -> f64 {
        let [k1, k2, k3, k4, k5, k6, k7] = &mut self.k;
        let [t1, t2, t3, t4, t5, t6, t7, t5th, tt, te] = &mut self.t;
        let tmp = &mut self.tmp;
        sys.rhs(s, mid, y, ten, k1, t1);
        tmp.set_lincomb(y, &[(h * A21, k1)]);
        tt.set_lincomb(Some(ten), &[(h * A21, t1)]);
        sys.rhs(s + C2 * h, mid, tmp, tt, k2, t2);
        tmp.set_lincomb(y, &[(h * A31, k1), (h * A32, k2)]);
        tt.set_lincomb(Some(ten), &[(h * A31, t1), (h * A32, t2)]);
        sys.rhs(s + C3 * h, mid, tmp, tt, k3, t3);
        tmp.set_lincomb(y, &[(h * A41, k1), (h * A42, k2), (h * A43, k3)]);
        tt.set_lincomb(Some(ten), &[(h * A41, t1), (h * A42, t2), (h * A43, t3)]);
        sys.rhs(s + C4 * h, mid, tmp, tt, k4, t4);
        tmp.set_lincomb(y, &[(h * A51, k1), (h * A52, k2), (h * A53, k3), (h * A54, k4)]);
        tt.set_lincomb(Some(ten), &[(h * A51, t1), (h * A52, t2), (h * A53, t3), (h * A54, t4)]);
        sys.rhs(s + C5 * h, mid, tmp, tt, k5, t5);
        tmp.set_lincomb(y, &[(h * A61, k1), (h * A62, k2), (h * A63, k3), (h * A64, k4), (h * A65, k5)]);
        tt.set_lincomb(Some(ten), &[(h * A61, t1), (h * A62, t2), (h * A63, t3), (h * A64, t4), (h * A65, t5)]);
        sys.rhs(s + h, mid, tmp, tt, k6, t6);
        self.y5.set_lincomb(y, &[(h * B1, k1), (h * B3, k3), (h * B4, k4), (h * B5, k5), (h * B6, k6)]);
        t5th.set_lincomb(Some(ten), &[(h * B1, t1), (h * B3, t3), (h * B4, t4), (h * B5, t5), (h * B6, t6)]);
        sys.rhs(s + h, mid, &self.y5, t5th, k7, t7);
        // Local error estimate y5 − y4 = h Σ eᵢ kᵢ.
        self.err.set_sum(&[(h * E1, k1), (h * E3, k3), (h * E4, k4), (h * E5, k5), (h * E6, k6), (h * E7, k7)]);
        let mut err_norm = sys.error_norm(&self.err, y, &self.y5, rtol, atol);
        if !ten.is_empty() {
            te.set_lincomb(None, &[(h * E1, t1), (h * E3, t3), (h * E4, t4), (h * E5, t5), (h * E6, t6), (h * E7, t7)]);
            // The tensions join the RMS: (DIM ‖e_y‖² + Σ e_τ²) / (DIM + n).
            let dim = crate::rod::state::DIM as f64;
            let sum = dim * err_norm * err_norm + sys.tension_error(te, ten, t5th, rtol, atol);
            err_norm = (sum / (dim + ten.len() as f64)).sqrt();
        }
        err_norm
    }
}
