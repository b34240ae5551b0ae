//! The start of the shooting: the small-deflection guess of the base wrench, the loads' size
//! (the residual's scale) and their bending load parameter β.

use nalgebra::Vector3;

use super::{BasePose, Vec6};
use crate::error::SolveError;
use crate::rod::equations::RodOde;
use crate::rod::integrate::{self, Method};
use crate::rod::loads::{Frame, LoadSet};
use crate::rod::section::Rod;
use crate::rod::state::RodState;

/// The bending load parameter β = Σ |F_k| σ_k² / EI + Σ |M_k| σ_k / EI + ∫ |f| s² ds / EI
/// (plus the tip wrench at σ = L): P L²/(EI) for a tip load, the size of the deflection angle
/// in radians for small β.
pub fn bending_load_parameter(rod: &Rod, loads: &LoadSet) -> f64 {
    let k = rod.stiffness();
    let ei = k.k_bt.x.min(k.k_bt.y);
    let l = rod.length_m;
    let pts: f64 =
        loads.point_loads().iter().map(|p| p.force_n.norm() * p.s_m * p.s_m + p.moment_nm.norm() * p.s_m).sum();
    let dist: f64 = loads
        .distributed_loads()
        .iter()
        .map(|d| {
            // ∫ |f| s² ds by the midpoint rule on 16 cells (an estimate is all that is needed).
            let h = (d.end_m - d.start_m) / 16.0;
            (0..16).map(|i| d.start_m + (i as f64 + 0.5) * h).map(|s| d.force_at(s).norm() * s * s * h).sum::<f64>()
        })
        .sum();
    let tip = loads.tip();
    let beta = (pts + dist + tip.force_n.norm() * l * l + tip.moment_nm.norm() * l) / ei;
    if loads.tendons().is_empty() {
        return beta;
    }
    // A tendon bends its span by the angle τ ρ ℓ / EI (its section moment τ ρ, T8).
    beta + loads.tendons().iter().map(|t| t.tension_n * t.largest_offset_m() * t.end_s_m).sum::<f64>() / ei
}

/// Sum of load magnitudes \[N\] (moments divided by L): the natural scale of the residual.
pub(super) fn load_size_n(rod: &Rod, loads: &LoadSet) -> f64 {
    let l = rod.length_m;
    let pts: f64 = loads.point_loads().iter().map(|p| p.force_n.norm() + p.moment_nm.norm() / l).sum();
    let dist: f64 = loads
        .distributed_loads()
        .iter()
        .map(|d| 0.5 * (d.force_start_n_per_m.norm() + d.force_end_n_per_m.norm()) * (d.end_m - d.start_m))
        .sum();
    let tip = loads.tip();
    let size = pts + dist + tip.force_n.norm() + tip.moment_nm.norm() / l;
    if loads.tendons().is_empty() {
        return size;
    }
    size + loads.tendons().iter().map(|t| t.tension_n * (1.0 + t.largest_offset_m() / l)).sum::<f64>()
}

/// Initial guess for z: the base wrench that balances all loads acting on the *unloaded*
/// shape (exact in the small-deflection limit).
///
/// ```text
/// n0 = Σ F_k + ∫ f ds + F_tip
/// m0 = Σ [(p_k − p0) × F_k + M_k] + ∫ (p − p0) × f ds + (p_L − p0) × F_tip + M_tip
/// ```
pub(super) fn balance_guess(rod: &Rod, base: &BasePose, loads: &LoadSet) -> Result<Vec6, SolveError> {
    const CELLS: usize = 64;
    let l = rod.length_m;
    let mut outputs: Vec<f64> = (0..CELLS).map(|i| (i as f64 + 0.5) * l / CELLS as f64).collect();
    outputs.extend(loads.point_loads().iter().map(|p| p.s_m));
    outputs.push(l);
    outputs.sort_by(f64::total_cmp);
    let unloaded = LoadSet::none();
    let ode = RodOde::new(rod, &unloaded);
    let mut y = base.initial_state(&Vector3::zeros(), &Vector3::zeros());
    let mut shape = Vec::with_capacity(outputs.len());
    integrate::integrate(&ode, Method::rk4_steps(l, CELLS), &mut y, 0.0, l, &outputs, |_, s, y| {
        shape.push(RodState::from_y(s, y))
    })?;
    let at = |s: f64| -> &RodState {
        let i = shape.partition_point(|st| st.s_m < s).min(shape.len() - 1);
        &shape[i]
    };
    let to_world = |frame: Frame, st: &RodState, v: &Vector3<f64>| match frame {
        Frame::Global => *v,
        Frame::Local => st.r * v,
    };
    let p0 = base.position_m;
    let (mut n0, mut m0) = (Vector3::zeros(), Vector3::zeros());
    for pl in loads.point_loads() {
        let st = at(pl.s_m);
        let f = to_world(pl.frame, st, &pl.force_n);
        n0 += f;
        m0 += (st.p_m - p0).cross(&f) + to_world(pl.frame, st, &pl.moment_nm);
    }
    let h = l / CELLS as f64;
    for i in 0..CELLS {
        let s = (i as f64 + 0.5) * h;
        let st = at(s);
        let lf = loads.line_force(s, s);
        let f = (lf.global_n_per_m + st.r * lf.local_n_per_m) * h;
        n0 += f;
        m0 += (st.p_m - p0).cross(&f);
    }
    let tip = loads.tip();
    let st = at(l);
    let f = to_world(tip.frame, st, &tip.force_n);
    n0 += f;
    m0 += (st.p_m - p0).cross(&f) + to_world(tip.frame, st, &tip.moment_nm);
    // Each tendon adds its pull where it leaves the base, −τ t(0) at R r(0) (T9), with t(0) of
    // the unstrained rod.
    let r0 = base.rotation;
    for t in loads.tendons() {
        let rt = t.route(0.0);
        let f = -t.tension_n * (r0 * (Vector3::z() + rt.r_s).normalize());
        n0 += f;
        m0 += (r0 * rt.r).cross(&f);
    }
    let mut z = Vec6::zeros();
    z.fixed_rows_mut::<3>(0).copy_from(&n0);
    z.fixed_rows_mut::<3>(3).copy_from(&m0);
    Ok(z)
}
