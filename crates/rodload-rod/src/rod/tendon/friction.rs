//! Capstan friction along a tendon (T10 of docs/tendons.md): while the actuator pulls, the
//! tension falls with the angle the tendon wraps,
//!
//! ```text
//! τ_i' = −μ_i τ_i |dt_i/ds| = −μ_i |f_i|          (T10, f_i of T2)
//! ```
//! and the backbone carries the friction too: the tendon's load per unit length is
//! d(τ_i t_i)/ds = f_i + τ_i' t_i, in the body frame f_i + τ_i' h_i, with the moment
//! r_i × (f_i + τ_i' h_i). Since f_i depends on w = (v', u') and τ_i' h_i enters the balance
//! laws, (T5) becomes M w = d − Σ Qᵢᵀ τ_i'(w) h_i (T11), solved by fixed-point iteration on M's
//! Cholesky factor (each iteration gains ≈ μ τ/(EA)); its tangent (T12) by one LU solve of
//! M_eff = M + Σ Qᵢᵀ h_i ∂τ_i'/∂w.

use nalgebra::{Cholesky, Matrix3, Matrix6, RowVector3, SMatrix, U6, Vector3, Vector6};

use super::{
    Local, MAX_TENDONS, StageSolve, StageState, StageTensions, Tendon, active_with_friction, force_partials,
    state_columns, turn_columns,
};

/// An active tendon with friction: its slot, μ and [`Local`].
#[derive(Debug, Clone, Copy)]
struct Frictional {
    slot: usize,
    mu: f64,
    l: Local,
}

/// Most fixed-point iterations of (T11); they stop earlier once w is unchanged to rounding.
const ITERATIONS: usize = 30;

/// The per-tendon friction rate τ_i' = −μ_i |f_i| with f_i = P_i p̈_i, p̈_i = c_i + v' − r̂_i u'.
#[inline]
fn rate(l: &Local, mu: f64, w: &Vector6<f64>) -> f64 {
    let (vs, us) = (w.fixed_rows::<3>(0).into_owned(), w.fixed_rows::<3>(3).into_owned());
    -mu * (l.p * (l.c + vs - l.r.cross(&us))).norm()
}

/// The friction loads Σ Qᵢᵀ τ_i' h_i = Σ [τ_i' h_i; r_i × τ_i' h_i] at `w`, and the rates by slot.
fn loads(ls: &[Option<Frictional>], w: &Vector6<f64>, rates: &mut [f64]) -> Vector6<f64> {
    let mut q = Vector6::zeros();
    for Frictional { slot, mu, l } in ls.iter().flatten() {
        let g = rate(l, *mu, w);
        if let Some(r) = rates.get_mut(*slot) {
            *r = g;
        }
        let qi = g * l.h;
        let mut top = q.fixed_rows_mut::<3>(0);
        top += qi;
        let mut bottom = q.fixed_rows_mut::<3>(3);
        bottom += l.r.cross(&qi);
    }
    q
}

/// The active tendons with friction at a stage, on the stack.
fn frictional(
    tendons: &[Tendon],
    tens: &StageTensions,
    s: (f64, f64),
    st: &StageState,
) -> [Option<Frictional>; MAX_TENDONS] {
    let mut out = [None; MAX_TENDONS];
    let with = active_with_friction(tendons, tens, s.0, s.1, st)
        .filter_map(|(f, l)| f.map(|(slot, mu)| Frictional { slot, mu, l }));
    for (o, f) in out.iter_mut().zip(with) {
        *o = Some(f);
    }
    out
}

/// (T11): w and the friction loads q = Σ Qᵢᵀ τ_i' h_i, from the frictional part's first
/// iterate `w0` = M⁻¹ d (M's factor `chol`, d of T5); the rates τ_k' written by slot.
pub(super) fn solve(
    tendons: &[Tendon],
    tens: &StageTensions,
    s: (f64, f64),
    st: &StageState,
    (chol, d): (&Cholesky<f64, U6>, &Vector6<f64>),
    w0: Vector6<f64>,
    rates: &mut [f64],
) -> (Vector6<f64>, Vector6<f64>) {
    let ls = frictional(tendons, tens, s, st);
    let mut w = w0;
    for _ in 0..ITERATIONS {
        let q = loads(&ls, &w, rates);
        let next = chol.solve(&(d - q));
        let done = (next - w).norm() <= 4.0 * f64::EPSILON * next.norm();
        w = next;
        if done {
            break;
        }
    }
    let q = loads(&ls, &w, rates);
    (w, q)
}

/// The stage Jacobian with friction (T12): the tendon loads' and the rates' derivatives with
/// respect to (δθ, δn_b, δm_b), δf_e and the carried tensions δτ.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FrictionJacobian {
    /// ∂(f_T, l_T)/∂(δθ, δn_b, δm_b), body frame.
    pub x: SMatrix<f64, 6, 9>,
    /// ∂(f_T, l_T)/∂f_e.
    pub e: SMatrix<f64, 6, 3>,
    /// ∂(f_T, l_T)/∂τ_k (column k: slot k).
    pub tau: SMatrix<f64, 6, MAX_TENDONS>,
    /// ∂τ_k'/∂(δθ, δn_b, δm_b).
    pub gx: SMatrix<f64, MAX_TENDONS, 9>,
    /// ∂τ_k'/∂f_e.
    pub ge: SMatrix<f64, MAX_TENDONS, 3>,
    /// ∂τ_k'/∂τ_m.
    pub gt: SMatrix<f64, MAX_TENDONS, MAX_TENDONS>,
}

/// The partial derivatives of one stage's loads L = Σ Qᵢᵀ (f_i + τ_i' h_i) and rates at fixed w.
struct Partials {
    /// ∂L/∂(v, u).
    s_vu: Matrix6<f64>,
    /// ∂L/∂w.
    t_eff: Matrix6<f64>,
    /// ∂L/∂τ_k.
    l_tau: SMatrix<f64, 6, MAX_TENDONS>,
    /// ∂τ_k'/∂(v, u), ∂τ_k'/∂w, ∂τ_k'/∂τ_k.
    g_vu: SMatrix<f64, MAX_TENDONS, 6>,
    g_w: SMatrix<f64, MAX_TENDONS, 6>,
    g_tau: [f64; MAX_TENDONS],
}

fn add3(m: &mut Matrix6<f64>, r: usize, c: usize, b: &Matrix3<f64>) {
    let mut blk = m.fixed_view_mut::<3, 3>(r, c);
    blk += b;
}

/// [`Partials`] at the solved stage: per tendon, with p̈ = y, f = P y, g = τ' = −μ|f|,
/// f̂ = f/|f| (0 where f = 0: the one-sided derivative of |·|), q = g h, δh = P̂ δṗ/|ṗ|,
/// δṗ = δv − r̂ δu:
///
/// ```text
/// ∂g/∂(v, u) = −μ f̂ᵀ [B, F_u],  ∂g/∂w = −μ f̂ᵀ P [I, −r̂],  ∂g/∂τ = −μ |P̂ y|/|ṗ|
/// ∂q/∂v = h ∂g/∂v + g P̂/|ṗ|,   ∂q/∂u = h ∂g/∂u − g P̂ r̂/|ṗ|,  ∂q/∂w = h ∂g/∂w
/// ∂f/∂τ = P̂ y/|ṗ|              (B, F_u: ∂f/∂v, ∂f/∂u of T6)
/// ```
fn partials(tendons: &[Tendon], tens: &StageTensions, s: (f64, f64), st: &StageState, solved: &StageSolve) -> Partials {
    let w = &solved.loads.strain_rates;
    let (vs, us) = (w.fixed_rows::<3>(0).into_owned(), w.fixed_rows::<3>(3).into_owned());
    let uh = st.u.cross_matrix();
    let mut p = Partials {
        s_vu: Matrix6::zeros(),
        t_eff: solved.t,
        l_tau: SMatrix::zeros(),
        g_vu: SMatrix::zeros(),
        g_w: SMatrix::zeros(),
        g_tau: [0.0; MAX_TENDONS],
    };
    for (friction, l) in active_with_friction(tendons, tens, s.0, s.1, st) {
        let (mut dv, mut du, y) = force_partials(&l, &vs, &us, &uh);
        let rh = l.r.cross_matrix();
        if let Some((k, mu)) = friction {
            let f = l.p * y;
            let fnorm = f.norm();
            let fhat: RowVector3<f64> = if fnorm > 0.0 { (f / fnorm).transpose() } else { RowVector3::zeros() };
            let g = -mu * fnorm;
            let proj = (Matrix3::identity() - l.h * l.h.transpose()) / l.len;
            let (gv, gu) = (-mu * (fhat * dv), -mu * (fhat * du));
            let (gwv, gwu) = (-mu * (fhat * l.p), mu * (fhat * l.p * rh));
            let f_tilde = proj * y;
            let gt = -mu * f_tilde.norm();
            dv += l.h * gv + proj * g;
            du += l.h * gu - proj * rh * g;
            let (qwv, qwu) = (l.h * gwv, l.h * gwu);
            add3(&mut p.t_eff, 0, 0, &qwv);
            add3(&mut p.t_eff, 0, 3, &qwu);
            add3(&mut p.t_eff, 3, 0, &(rh * qwv));
            add3(&mut p.t_eff, 3, 3, &(rh * qwu));
            let lt = f_tilde + l.h * gt;
            p.l_tau.fixed_view_mut::<3, 1>(0, k).copy_from(&lt);
            p.l_tau.fixed_view_mut::<3, 1>(3, k).copy_from(&(rh * lt));
            for c in 0..3 {
                p.g_vu[(k, c)] = gv[c];
                p.g_vu[(k, 3 + c)] = gu[c];
                p.g_w[(k, c)] = gwv[c];
                p.g_w[(k, 3 + c)] = gwu[c];
            }
            p.g_tau[k] = gt;
        }
        add3(&mut p.s_vu, 0, 0, &dv);
        add3(&mut p.s_vu, 0, 3, &du);
        add3(&mut p.s_vu, 3, 0, &(rh * dv));
        add3(&mut p.s_vu, 3, 3, &(rh * du));
    }
    p
}

/// (T12): differentiating E(w, x, τ) = diag(K) w + L(v, u, w, τ) − d₀(x) at the solution,
/// δw = −M_eff⁻¹ (∂E/∂x δx + ∂E/∂τ δτ), M_eff = diag(K) + ∂L/∂w; then
/// δL = ∂L/∂x δx + ∂L/∂τ δτ + ∂L/∂w δw and δτ' = ∂g/∂x δx + ∂g/∂τ δτ + ∂g/∂w δw.
pub(crate) fn stage_jacobian(
    tendons: &[Tendon],
    tens: &StageTensions,
    s: (f64, f64),
    st: &StageState,
    f_dead_b: &Vector3<f64>,
    solved: &StageSolve,
) -> FrictionJacobian {
    let p = partials(tendons, tens, s, st, solved);
    let (sx, ex) = state_columns(&p.s_vu, st);
    let mut m_eff = p.t_eff;
    for k in 0..3 {
        m_eff[(k, k)] += st.k_se[k];
        m_eff[(k + 3, k + 3)] += st.k_bt[k];
    }
    let lu = m_eff.lu();
    let dw_x = -lu.solve(&ex).unwrap_or_default();
    let dw_t = -lu.solve(&p.l_tau).unwrap_or_default();
    let out = sx + p.t_eff * dw_x;
    let (x, e) = turn_columns(&out, st, f_dead_b);
    let tau = p.l_tau + p.t_eff * dw_t;
    // The rates' direct columns in δn_b, δm_b (δv = K_se⁻¹ δn_b, δu = K_bt⁻¹ δm_b), none in δf_e.
    let mut gsx = SMatrix::<f64, MAX_TENDONS, 9>::zeros();
    for k in 0..MAX_TENDONS {
        for c in 0..3 {
            gsx[(k, c)] = p.g_vu[(k, c)] / st.k_se[c];
            gsx[(k, 3 + c)] = p.g_vu[(k, 3 + c)] / st.k_bt[c];
        }
    }
    let (gx, ge) = turn_columns(&(gsx + p.g_w * dw_x), st, f_dead_b);
    let gt = SMatrix::<f64, MAX_TENDONS, MAX_TENDONS>::from_diagonal(&nalgebra::SVector::from(p.g_tau)) + p.g_w * dw_t;
    FrictionJacobian { x, e, tau, gx, ge, gt }
}
