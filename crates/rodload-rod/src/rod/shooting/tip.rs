//! The tip conditions of eq. (5) and their rows of ∂c/∂(parameters).

use nalgebra::{Const, Dim, Matrix, Storage, StorageMut};

use super::Vec6;
use crate::math::so3;
use crate::rod::equations::RodOde;
use crate::rod::loads::Frame;
use crate::rod::state::{self, Block, Y};

/// The tip conditions c of eq. (5) at the state `y` = y(L⁺), moment rows divided by L:
///
/// ```text
/// c = [ n(L) − λ F_tip ;  (m(L) − λ M_tip) / L ]      (F_tip = R(L) F_l for a follower tip load)
/// ```
pub fn tip_conditions(ode: &RodOde, y: &Y) -> Vec6 {
    let tip = ode.loads.tip();
    let lam = ode.load_factor;
    let r = so3::quat_to_matrix(&state::q(y));
    let (f_t, m_t) = match tip.frame {
        Frame::Global => (tip.force_n, tip.moment_nm),
        Frame::Local => (r * tip.force_n, r * tip.moment_nm),
    };
    let cn = state::n(y) - lam * f_t;
    let cm = (state::m(y) - lam * m_t) / ode.length_m;
    Vec6::new(cn.x, cn.y, cn.z, cm.x, cm.y, cm.z)
}

/// ∂c/∂(parameters) from the tangent columns `d` at y(L⁺), written into the six rows of `out`.
pub fn tip_condition_rows<C: Dim, S1, S2>(
    ode: &RodOde,
    y: &Y,
    d: &Matrix<f64, Const<{ state::TDIM }>, C, S1>,
    out: &mut Matrix<f64, Const<6>, C, S2>,
) where
    S1: Storage<f64, Const<{ state::TDIM }>, C>,
    S2: StorageMut<f64, Const<6>, C>,
{
    let tip = ode.loads.tip();
    let lam = ode.load_factor;
    let r = so3::quat_to_matrix(&state::q(y));
    for j in 0..d.ncols() {
        let col = d.column(j);
        let mut dn = state::tangent_block(&col, Block::N);
        let mut dm = state::tangent_block(&col, Block::M);
        if tip.frame == Frame::Local {
            let dth = state::tangent_block(&col, Block::Theta);
            dn -= lam * (r * dth.cross(&tip.force_n));
            dm -= lam * (r * dth.cross(&tip.moment_nm));
        }
        dm /= ode.length_m;
        for i in 0..3 {
            out[(i, j)] = dn[i];
            out[(3 + i, j)] = dm[i];
        }
    }
}
