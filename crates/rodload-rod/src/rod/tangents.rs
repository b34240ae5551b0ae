//! The tangent integration of the fit's Jacobian and of the contact equilibrium: the state and
//! its tangent columns, by the step propagator where it pays off ([`propagate`]) and stage by
//! stage otherwise ([`integrate`]). Above both, so that neither names the other's caller.

use nalgebra::{Const, Dyn, OMatrix};

use super::equations::RodOde;
use super::integrate::{self, DynTangent, Method};
use super::propagate;
use super::state::{self, Y};
use crate::error::SolveError;

/// Integrate the state and its tangent columns `t` from `s0` to `s1`, calling
/// `observe(i, outputs[i], &y, &d)` at each requested arc length: by one step propagator for
/// all columns where it pays off (RK4 with the Fourier coefficients' columns,
/// [`propagate::applies`]), else stage by stage as [`integrate::integrate`] does
/// with [`DynTangent`]. The two give the same discrete map. The one tangent integration of the
/// fit's Jacobian and of the contact equilibrium's.
pub fn integrate_tangents<F>(
    ode: &RodOde,
    method: Method,
    t: &mut DynTangent,
    s0: f64,
    s1: f64,
    outputs: &[f64],
    mut observe: F,
) -> Result<(), SolveError>
where
    F: FnMut(usize, f64, &Y, &OMatrix<f64, Const<{ state::TDIM }>, Dyn>),
{
    match method.rk4_partition() {
        Some(partition) if propagate::applies(ode, t.d.ncols()) => {
            propagate::integrate(ode, partition, t, s0, s1, outputs, observe)
        }
        _ => {
            integrate::integrate(ode, method, t, s0, s1, outputs, |i, si, st| observe(i, si, &st.y, &st.d)).map(|_| ())
        }
    }
}
