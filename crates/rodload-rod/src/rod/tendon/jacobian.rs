//! The stage Jacobian of the tendon loads (T6 of docs/tendons.md) and its parts, shared with the
//! friction tangent (T12).

use nalgebra::{Matrix3, Matrix6, SMatrix, Vector3};

use super::{Local, StageSolve, StageState, StageTensions, Tendon, active};

/// The derivatives of the tendon loads at one stage: with respect to the state (δθ, δn_b, δm_b)
/// as 6 × 9 (rows: δf_T, δl_T in the body frame; columns: δθ, then δn, δm in the **body** frame)
/// and with respect to the external body-frame force f_e (6 × 3). `f_dead_b` is the dead part of
/// f_e (λ Rᵀ f_global), which turns with δθ; `solved` the stage's system ([`stage_solve`]).
///
/// Differentiating the residual E(w, x) = M w − d of (T5) at the solution gives
/// δw = −M⁻¹ ∂E/∂x δx with ∂E/∂x δx built from δv = K_se⁻¹ δn_b, δu = K_bt⁻¹ δm_b and, per tendon,
/// δ_x f_i = δP_i p̈_i + P_i δc_i (T6), where for δṗ = δv + δu × r
///
/// ```text
/// δ(P y) = −(τ/|ṗ|) [δh (h·y) + h (δh·y)] − P y (h·δṗ)/|ṗ|,   δh = P̂ δṗ/|ṗ|
/// δc = δu × ṗ + u × δṗ + δu × r'
/// ```
/// and then δ(f_T, l_T) = Σ [δ_x f_i; r̂_i δ_x f_i] + (M − diag K) δw. Assembled as matrices in
/// the nine directions δn_b, δm_b, δf_e (one solve of M for their nine columns); the δθ columns
/// are their combination, since δθ enters only through δn_b = n_b × δθ, δm_b = m_b × δθ and the
/// turned dead load δf_e = f_dead × δθ.
pub(crate) fn stage_jacobian(
    tendons: &[Tendon],
    tens: &StageTensions,
    s: f64,
    s_mid: f64,
    st: &StageState,
    f_dead_b: &Vector3<f64>,
    solved: &StageSolve,
) -> (SMatrix<f64, 6, 9>, SMatrix<f64, 6, 3>) {
    let (t, chol, w) = (&solved.t, &solved.chol, &solved.loads.strain_rates);
    let (vs, us) = (w.fixed_rows::<3>(0).into_owned(), w.fixed_rows::<3>(3).into_owned());
    let uh = st.u.cross_matrix();
    // ∂(Σ f_i; Σ r̂_i f_i)/∂(δv, δu) at fixed w: per tendon δṗ = δv − r̂ δu,
    // δ(P y) = A δṗ with A = −(τ/|ṗ|²) [(h·y) I + h yᵀ] P̂ − (P y) hᵀ/|ṗ|, δc = û δṗ − hat(ṗ + r') δu,
    // so δf = B δv − (B r̂ + P hat(ṗ + r')) δu with B = A + P û.
    let mut s_vu = Matrix6::zeros();
    for l in active(tendons, tens, s, s_mid, st) {
        let (b, f_u, _) = force_partials(&l, &vs, &us, &uh);
        let rh = l.r.cross_matrix();
        let mut blk = s_vu.fixed_view_mut::<3, 3>(0, 0);
        blk += b;
        let mut blk = s_vu.fixed_view_mut::<3, 3>(0, 3);
        blk += f_u;
        let mut blk = s_vu.fixed_view_mut::<3, 3>(3, 0);
        blk += rh * b;
        let mut blk = s_vu.fixed_view_mut::<3, 3>(3, 3);
        blk += rh * f_u;
    }
    let (sx, ex) = state_columns(&s_vu, st);
    let dw = -chol.solve(&ex);
    let out = sx + t * dw;
    turn_columns(&out, st, f_dead_b)
}

/// ∂f_i/∂v and ∂f_i/∂u at fixed w = (v', u') (T6), and p̈_i = c_i + v' − r̂_i u' (T3):
/// δ(P y) = A δṗ with A = −(τ/|ṗ|²) [(h·y) I + h yᵀ] P̂ − (P y) hᵀ/|ṗ|, δc = û δṗ − hat(ṗ + r') δu,
/// so δf = B δv − (B r̂ + P hat(ṗ + r')) δu with B = A + P û.
#[inline(always)]
pub(super) fn force_partials(
    l: &Local,
    vs: &Vector3<f64>,
    us: &Vector3<f64>,
    uh: &Matrix3<f64>,
) -> (Matrix3<f64>, Matrix3<f64>, Vector3<f64>) {
    let y = l.c + vs - l.r.cross(us);
    let py = l.p * y;
    let proj = Matrix3::identity() - l.h * l.h.transpose();
    let hy = Matrix3::from_diagonal_element(l.h.dot(&y)) + l.h * y.transpose();
    let b = -(hy * proj) * (l.tau / (l.len * l.len)) - py * (l.h.transpose() / l.len) + l.p * uh;
    let rh = l.r.cross_matrix();
    let f_u = -(b * rh) - l.p * (l.p_dot + l.r_s).cross_matrix();
    (b, f_u, y)
}

/// From ∂(loads)/∂(v, u) at fixed w, `s_vu`: its columns in δn_b, δm_b (δv = K_se⁻¹ δn_b,
/// δu = K_bt⁻¹ δm_b) and δf_e (no direct part), `sx`, and ∂E/∂x = sx + the balance laws' own
/// terms δ(u × n_b) + δf_e and δ(u × m_b + v × n_b), `ex`.
#[inline(always)]
pub(super) fn state_columns(s_vu: &Matrix6<f64>, st: &StageState) -> (SMatrix<f64, 6, 9>, SMatrix<f64, 6, 9>) {
    let (kse_inv, kbt_inv) = (st.k_se.map(|k| 1.0 / k), st.k_bt.map(|k| 1.0 / k));
    let mut sx = SMatrix::<f64, 6, 9>::zeros();
    sx.fixed_columns_mut::<3>(0).copy_from(&(s_vu.fixed_columns::<3>(0) * Matrix3::from_diagonal(&kse_inv)));
    sx.fixed_columns_mut::<3>(3).copy_from(&(s_vu.fixed_columns::<3>(3) * Matrix3::from_diagonal(&kbt_inv)));
    let uh = st.u.cross_matrix();
    let (nh, mh) = (st.n_b.cross_matrix(), st.m_b.cross_matrix());
    let mut ex = sx;
    let mut add = |r: usize, c: usize, m: Matrix3<f64>| {
        let mut blk = ex.fixed_view_mut::<3, 3>(r, c);
        blk += m;
    };
    add(0, 0, uh);
    add(0, 3, -(nh * Matrix3::from_diagonal(&kbt_inv)));
    add(0, 6, Matrix3::identity());
    add(3, 0, st.v.cross_matrix() - nh * Matrix3::from_diagonal(&kse_inv));
    add(3, 3, uh - mh * Matrix3::from_diagonal(&kbt_inv));
    (sx, ex)
}

/// Columns (δn_b, δm_b, δf_e) of `out` to (δθ, δn_b, δm_b) and δf_e: δθ turns n_b, m_b and
/// the dead load, δn_b = n_b × δθ, δm_b = m_b × δθ, δf_e = f_dead × δθ.
#[inline(always)]
pub(super) fn turn_columns<const R: usize>(
    out: &SMatrix<f64, R, 9>,
    st: &StageState,
    f_dead_b: &Vector3<f64>,
) -> (SMatrix<f64, R, 9>, SMatrix<f64, R, 3>) {
    let (nh, mh) = (st.n_b.cross_matrix(), st.m_b.cross_matrix());
    let (jn, jm, je) = (out.fixed_columns::<3>(0), out.fixed_columns::<3>(3), out.fixed_columns::<3>(6));
    let jth = jn * nh + jm * mh + je * f_dead_b.cross_matrix();
    let mut x = SMatrix::<f64, R, 9>::zeros();
    x.fixed_columns_mut::<3>(0).copy_from(&jth);
    x.fixed_columns_mut::<3>(3).copy_from(&jn);
    x.fixed_columns_mut::<3>(6).copy_from(&jm);
    (x, je.into_owned())
}
