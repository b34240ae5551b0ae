//! Tendons routed through the rod's cross-section (Rucker & Webster, IEEE T-RO 27(6), 2011),
//! as known loads on the backbone. `../shared/reference/tendon-model.md` and docs/tendons.md
//! give the model in this project's notation; equation numbers (T1)–(T9) refer to docs/tendons.md.
//!
//! Tendon i runs at r_i(s) in the cross-section (material frame, r_i · e_z = 0). In the body
//! frame its path has the tangent ṗ_i = v + u × r_i + r_i' (T1) and the unit tangent
//! h_i = ṗ_i/|ṗ_i|, t_i = R h_i in the world. With the tension τ_i it loads the backbone with
//!
//! ```text
//! f_i = τ_i P̂_i p̈_i / |ṗ_i|,   P̂_i = I − h_i h_iᵀ,   l_i = r_i × f_i         (T2, body frame)
//! p̈_i = c_i + v' − r̂_i u',     c_i = u × ṗ_i + u × r_i' + r_i''               (T3)
//! ```
//! on s < ℓ_i, and with F_i = −τ_i t_i(ℓ_i⁻), L_i = (R r_i) × F_i at its termination ℓ_i (T4).
//! Since f_i depends on v', u', the balance laws (eq. 3) with the constitutive law (eq. 4) give a
//! 6 × 6 linear system for w = (v', u') at every stage (T5):
//!
//! ```text
//! [K_se + A   G      ] [v']   [−u × n_b − f_e − Σ a_i              ]
//! [B          K_bt + H] [u'] = [−u × m_b − v × n_b − Σ r̂_i a_i     ]
//! A = Σ P_i,  G = −Σ P_i r̂_i,  B = Σ r̂_i P_i,  H = −Σ r̂_i P_i r̂_i,  P_i = τ_i P̂_i/|ṗ_i|,  a_i = P_i c_i
//! ```
//! (n_b = Rᵀn, m_b = Rᵀm, f_e the external distributed force in the body frame). A tendon with
//! friction (μ_i > 0) has a tension τ_i(s) carried beside the state (T10, `tendon/friction.rs`); the
//! others have τ_i along the whole tendon.

mod friction;
mod jacobian;

pub(crate) use friction::stage_jacobian as friction_jacobian;
pub(crate) use jacobian::stage_jacobian;
use jacobian::{force_partials, state_columns, turn_columns};

use nalgebra::{Cholesky, Matrix3, Matrix6, U6, Vector3, Vector6};

use std::sync::Arc;

pub use super::route_table::Route;
use super::route_table::RouteTable;
use super::section::Rod;
use super::state::RodState;
use crate::error::RodError;

/// Most tendons on one rod.
pub const MAX_TENDONS: usize = 16;

/// One tendon: a helical routing (straight when the angle rate is 0) at a constant offset, or
/// a tabulated routing r(s) ([`RouteTable`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Tendon {
    /// Distance ρ of the tendon from the centreline \[m\].
    pub offset_m: f64,
    /// Angle θ0 of the tendon in the cross-section at s = 0, from the material x axis \[rad\].
    pub angle_rad: f64,
    /// Helix rate θ' (θ(s) = θ0 + θ' s) [rad/m]; 0 for a straight routing.
    pub angle_rate_rad_per_m: f64,
    /// Tension τ at the base end \[N\] (pulled by the actuator; ≥ 0).
    pub tension_n: f64,
    /// Arc length ℓ where the tendon terminates (its disc) \[m\], in (0, L].
    pub end_s_m: f64,
    /// A tabulated routing in place of the helix (offset, angle and rate are then unused, 0);
    /// `None`: the helix.
    pub table: Option<Arc<RouteTable>>,
    /// Capstan coefficient μ ≥ 0 (T10): with μ > 0 the tension falls along the path while the
    /// actuator pulls; 0: frictionless, the tension is τ along the whole tendon.
    pub friction: f64,
}

impl Tendon {
    /// A straight tendon at `offset_m`, angle `angle_rad`, tension `tension_n`, ending at `end_s_m`.
    pub fn straight(offset_m: f64, angle_rad: f64, tension_n: f64, end_s_m: f64) -> Self {
        Self::helix(offset_m, angle_rad, 0.0, tension_n, end_s_m)
    }

    /// A helical tendon, θ(s) = `angle_rad` + `angle_rate_rad_per_m` s at `offset_m`.
    pub fn helix(offset_m: f64, angle_rad: f64, angle_rate_rad_per_m: f64, tension_n: f64, end_s_m: f64) -> Self {
        Self { offset_m, angle_rad, angle_rate_rad_per_m, tension_n, end_s_m, table: None, friction: 0.0 }
    }

    /// The same tendon with the capstan coefficient `mu` (T10).
    pub fn with_friction(mut self, mu: f64) -> Self {
        self.friction = mu;
        self
    }

    /// A tendon routed along `table`.
    pub fn tabulated(table: RouteTable, tension_n: f64, end_s_m: f64) -> Self {
        Self {
            offset_m: 0.0,
            angle_rad: 0.0,
            angle_rate_rad_per_m: 0.0,
            tension_n,
            end_s_m,
            table: Some(Arc::new(table)),
            friction: 0.0,
        }
    }

    /// The largest distance from the centreline \[m\]: ρ, or the table's largest |r|.
    pub fn largest_offset_m(&self) -> f64 {
        match &self.table {
            Some(t) => t.largest_offset_m(),
            None => self.offset_m,
        }
    }

    /// r(s) and its derivatives: the table's spline, or the helix's
    /// r(s) = ρ (cos θ, sin θ, 0), θ = θ0 + θ' s.
    #[inline]
    pub fn route(&self, s: f64) -> Route {
        if let Some(t) = &self.table {
            return t.route(s);
        }
        let th = self.angle_rad + self.angle_rate_rad_per_m * s;
        let (sn, cs) = th.sin_cos();
        let rho = self.offset_m;
        let w = self.angle_rate_rad_per_m;
        Route {
            r: Vector3::new(rho * cs, rho * sn, 0.0),
            r_s: Vector3::new(-rho * w * sn, rho * w * cs, 0.0),
            r_ss: Vector3::new(-rho * w * w * cs, -rho * w * w * sn, 0.0),
        }
    }

    /// Check the tendon on a rod of length `length_m`.
    pub fn check(&self, length_m: f64) -> Result<(), RodError> {
        let finite =
            |name: &'static str, v: f64| if v.is_finite() { Ok(()) } else { Err(RodError::NotFinite { name }) };
        finite("tendon.offset_m", self.offset_m)?;
        finite("tendon.angle_rad", self.angle_rad)?;
        finite("tendon.angle_rate_rad_per_m", self.angle_rate_rad_per_m)?;
        finite("tendon.tension_n", self.tension_n)?;
        finite("tendon.friction", self.friction)?;
        if self.friction < 0.0 {
            return Err(RodError::NotPositive { name: "tendon.friction", value: self.friction });
        }
        if self.offset_m < 0.0 {
            return Err(RodError::NotPositive { name: "tendon.offset_m", value: self.offset_m });
        }
        if self.tension_n < 0.0 {
            return Err(RodError::NotPositive { name: "tendon.tension_n", value: self.tension_n });
        }
        if !(self.end_s_m.is_finite() && self.end_s_m > 0.0 && self.end_s_m <= length_m) {
            return Err(RodError::OutsideRod { name: "tendon.end_s_m", value: self.end_s_m, length_m });
        }
        if let Some(t) = &self.table {
            t.check(self.end_s_m, length_m)?;
        }
        Ok(())
    }
}

/// What the tendon loads at one stage depend on besides the tendons themselves (body frame).
#[derive(Debug, Clone, Copy)]
pub(crate) struct StageState {
    pub v: Vector3<f64>,
    pub u: Vector3<f64>,
    pub n_b: Vector3<f64>,
    pub m_b: Vector3<f64>,
    /// External distributed force, body frame [N/m].
    pub f_ext_b: Vector3<f64>,
    /// diag(K_se), diag(K_bt).
    pub k_se: Vector3<f64>,
    pub k_bt: Vector3<f64>,
}

/// The tensions at one stage: λ τ_i of a frictionless tendon, the carried τ_k of one with
/// friction (T10; `slots` as [`super::loads::LoadSet::friction_slots`], empty when none has).
#[derive(Debug, Clone, Copy)]
pub(crate) struct StageTensions<'a> {
    pub lam: f64,
    pub slots: &'a [Option<usize>],
    pub carried: &'a [f64],
}

impl StageTensions<'_> {
    /// Tendon `i`'s tension and its slot in the carried state.
    #[inline]
    pub fn of(&self, i: usize, t: &Tendon) -> (f64, Option<usize>) {
        if self.slots.is_empty() {
            return (self.lam * t.tension_n, None);
        }
        match self.slots.get(i).copied().flatten() {
            Some(k) => (self.carried[k], Some(k)),
            None => (self.lam * t.tension_n, None),
        }
    }

    /// Whether some tendon carries its tension (has friction).
    #[inline]
    pub fn with_friction(&self) -> bool {
        !self.slots.is_empty()
    }
}

/// One active tendon's quantities of (T1)–(T3) at one stage.
#[derive(Debug, Clone, Copy)]
struct Local {
    r: Vector3<f64>,
    r_s: Vector3<f64>,
    p_dot: Vector3<f64>,
    len: f64,
    h: Vector3<f64>,
    /// P_i = τ P̂_i / |ṗ_i|.
    p: Matrix3<f64>,
    c: Vector3<f64>,
    tau: f64,
}

fn local(t: &Tendon, tau: f64, s: f64, v: &Vector3<f64>, u: &Vector3<f64>) -> Local {
    let rt = t.route(s);
    let p_dot = v + u.cross(&rt.r) + rt.r_s;
    let len = p_dot.norm();
    let h = p_dot / len;
    let p = (Matrix3::identity() - h * h.transpose()) * (tau / len);
    let c = u.cross(&p_dot) + u.cross(&rt.r_s) + rt.r_ss;
    Local { r: rt.r, r_s: rt.r_s, p_dot, len, h, p, c, tau }
}

/// The tendon loads of one stage: their sum f_T = Σ f_i and l_T = Σ r_i × f_i (body frame), and
/// the strain rates w = (v', u') of (T5).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageTendonLoads {
    /// Σ f_i [N/m], body frame.
    pub force_b: Vector3<f64>,
    /// Σ r_i × f_i \[N\], body frame.
    pub moment_b: Vector3<f64>,
    /// (v', u') [1/m, rad/m²].
    pub strain_rates: Vector6<f64>,
}

/// The active tendons at a stage: those with s_mid < ℓ_i and a tension, as [`Local`]s with the
/// tensions of `tens`.
fn active<'a>(
    tendons: &'a [Tendon],
    tens: &'a StageTensions<'a>,
    s: f64,
    s_mid: f64,
    st: &'a StageState,
) -> impl Iterator<Item = Local> + 'a {
    tendons
        .iter()
        .enumerate()
        .filter(move |(_, t)| s_mid < t.end_s_m && t.tension_n > 0.0)
        .map(move |(i, t)| local(t, tens.of(i, t).0, s, &st.v, &st.u))
}

/// [`active`] with each tendon's friction: its slot in the carried state and μ, if it has.
fn active_with_friction<'a>(
    tendons: &'a [Tendon],
    tens: &'a StageTensions<'a>,
    s: f64,
    s_mid: f64,
    st: &'a StageState,
) -> impl Iterator<Item = (Option<(usize, f64)>, Local)> + 'a {
    tendons.iter().enumerate().filter(move |(_, t)| s_mid < t.end_s_m && t.tension_n > 0.0).map(move |(i, t)| {
        let (tau, slot) = tens.of(i, t);
        (slot.map(|k| (k, t.friction)), local(t, tau, s, &st.v, &st.u))
    })
}

/// The tendons' part of (T5): M − diag(K) = Σ Qᵢᵀ P_i Qᵢ with Qᵢ = [I, −r̂_i] (so M is symmetric
/// and positive definite: A = Σ P_i, G = Bᵀ = −Σ P_i r̂_i, H = −Σ r̂_i P_i r̂_i), and
/// Σ [a_i; r̂_i a_i], a_i = P_i c_i. `None` if no tendon is active.
fn tendon_blocks(
    tendons: &[Tendon],
    tens: &StageTensions,
    s: f64,
    s_mid: f64,
    st: &StageState,
) -> Option<(Matrix6<f64>, Vector6<f64>)> {
    let mut m = Matrix6::zeros();
    let mut a = Vector6::zeros();
    let mut any = false;
    for l in active(tendons, tens, s, s_mid, st) {
        any = true;
        let rh = l.r.cross_matrix();
        let ai = l.p * l.c;
        let pr = l.p * rh;
        let rp = rh * l.p;
        let mut blk = m.fixed_view_mut::<3, 3>(0, 0);
        blk += l.p;
        let mut blk = m.fixed_view_mut::<3, 3>(0, 3);
        blk -= pr;
        let mut blk = m.fixed_view_mut::<3, 3>(3, 0);
        blk += rp;
        let mut blk = m.fixed_view_mut::<3, 3>(3, 3);
        blk -= rp * rh;
        let mut top = a.fixed_rows_mut::<3>(0);
        top += ai;
        let mut bottom = a.fixed_rows_mut::<3>(3);
        bottom += rh * ai;
    }
    any.then_some((m, a))
}

/// The full M = diag(K_se, K_bt) + (tendon part) and d of (T5).
fn system(t: &Matrix6<f64>, a: &Vector6<f64>, st: &StageState) -> (Matrix6<f64>, Vector6<f64>) {
    let mut m = *t;
    for k in 0..3 {
        m[(k, k)] += st.k_se[k];
        m[(k + 3, k + 3)] += st.k_bt[k];
    }
    let dv = -st.u.cross(&st.n_b) - st.f_ext_b;
    let du = -st.u.cross(&st.m_b) - st.v.cross(&st.n_b);
    let d = Vector6::new(dv.x, dv.y, dv.z, du.x, du.y, du.z) - a;
    (m, d)
}

/// The solved stage system (T5): the tendons' part of M, M's Cholesky factor and the loads;
/// the stage Jacobian ([`stage_jacobian`]) reuses the factor.
pub(crate) struct StageSolve {
    t: Matrix6<f64>,
    chol: Cholesky<f64, U6>,
    /// The tendon loads and strain rates of the stage.
    pub loads: StageTendonLoads,
}

/// Solve (T5) at one stage: the tendon loads, (f_T, l_T) = Σ [a_i; r̂_i a_i] + (M − diag K) w
/// (with friction, T10, plus the friction loads Σ Qᵢᵀ τ_i' h_i, which w depends on:
/// [`friction::solve`], its rates τ_k' written to `rates` by slot); `None` if no tendon is
/// active or M is not positive definite (a tension beyond what the section can carry).
pub(crate) fn stage_solve(
    tendons: &[Tendon],
    tens: &StageTensions,
    (s, s_mid): (f64, f64),
    st: &StageState,
    rates: &mut [f64],
) -> Option<StageSolve> {
    let (t, a) = tendon_blocks(tendons, tens, s, s_mid, st)?;
    let (m, d) = system(&t, &a, st);
    let chol = m.cholesky()?;
    let mut w = chol.solve(&d);
    let mut fl = a + t * w;
    if tens.with_friction() {
        let (wf, q) = friction::solve(tendons, tens, (s, s_mid), st, (&chol, &d), w, rates);
        w = wf;
        fl = a + t * w + q;
    }
    let loads = StageTendonLoads {
        force_b: fl.fixed_rows::<3>(0).into_owned(),
        moment_b: fl.fixed_rows::<3>(3).into_owned(),
        strain_rates: w,
    };
    Some(StageSolve { t, chol, loads })
}

/// The response of a stage's tendon loads to a common scale κ of the tensions (T13 of
/// docs/tendons.md), per unit φ = ln κ: every tendon term of (T5) is linear in τ, so with
/// E(w, φ) = M w − d, ∂E/∂φ = (M − diag K) w + Σ [a_i; r̂_i a_i] = (f_T, l_T), δw = −M⁻¹ (f_T, l_T)
/// and δ(f_T, l_T) = (f_T, l_T) + (M − diag K) δw = diag(K) M⁻¹ (f_T, l_T) (body frame).
/// Frictionless tendons only (with friction the carried tensions scale too).
pub(crate) fn scale_response(solved: &StageSolve, st: &StageState) -> Vector6<f64> {
    let loads = &solved.loads;
    let fl = Vector6::new(
        loads.force_b.x,
        loads.force_b.y,
        loads.force_b.z,
        loads.moment_b.x,
        loads.moment_b.y,
        loads.moment_b.z,
    );
    let x = solved.chol.solve(&fl);
    let k = Vector6::new(st.k_se.x, st.k_se.y, st.k_se.z, st.k_bt.x, st.k_bt.y, st.k_bt.z);
    x.component_mul(&k)
}

/// A tendon's world unit tangent t = R h at a state with strains v, u (T1), at arc length s.
#[inline]
pub(crate) fn unit_tangent_b(
    t: &Tendon,
    s: f64,
    v: &Vector3<f64>,
    u: &Vector3<f64>,
) -> (Vector3<f64>, f64, Vector3<f64>) {
    let rt = t.route(s);
    let p_dot = v + u.cross(&rt.r) + rt.r_s;
    let len = p_dot.norm();
    (p_dot / len, len, rt.r)
}

/// Tendon `t`'s pull on the rod at the section of `st`: −τ t(s), acting at p + R r(s), and its
/// moment about p(s), with t from the section's strains (eq. 4, T1). At s = 0 this is the
/// tendon's part of the base wrench: n(0) = Σ F_ext + Σ_i pull_i, m(0) = M_ext(p0) + Σ_i moment_i (T9).
pub fn pull_at(rod: &Rod, t: &Tendon, st: &RodState) -> (Vector3<f64>, Vector3<f64>) {
    let k = rod.stiffness();
    let v = st.r.tr_mul(&st.n_n).component_mul(&k.k_se_inv) + Vector3::z();
    let u = st.r.tr_mul(&st.m_nm).component_mul(&k.k_bt_inv) + rod.precurvature_rad_per_m;
    let (h, _, r) = unit_tangent_b(t, st.s_m, &v, &u);
    let f = -t.tension_n * (st.r * h);
    (f, (st.r * r).cross(&f))
}

/// The stage tensions of the tests: λ = 1, no friction.
#[cfg(test)]
pub(crate) const FRICTIONLESS: StageTensions<'static> = StageTensions { lam: 1.0, slots: &[], carried: &[] };

/// The paper's explicit form of f_i (body frame): −τ (ṗ^×)² p̈ / |ṗ|³ with p̈ from (T3), given
/// the strain rates; the reference the blocks of (T5) are checked against.
pub fn explicit_force_b(
    t: &Tendon,
    s: f64,
    v: &Vector3<f64>,
    u: &Vector3<f64>,
    v_s: &Vector3<f64>,
    u_s: &Vector3<f64>,
) -> Vector3<f64> {
    let rt = t.route(s);
    let p_dot = v + u.cross(&rt.r) + rt.r_s;
    let p_dd = u.cross(&p_dot) + v_s + u_s.cross(&rt.r) + u.cross(&rt.r_s) + rt.r_ss;
    let x = p_dot.cross_matrix();
    -(x * x * p_dd) * (t.tension_n / p_dot.norm().powi(3))
}

#[cfg(test)]
mod tests {
    use super::*;

    const U_STAR: Vector3<f64> = Vector3::new(2.0, -1.0, 0.5);

    /// A stage state whose strains follow the constitutive law from n_b, m_b (u* = `U_STAR`).
    fn state() -> StageState {
        let mut st = StageState {
            v: Vector3::zeros(),
            u: Vector3::zeros(),
            n_b: Vector3::new(0.3, -0.2, -2.0),
            m_b: Vector3::new(0.01, 0.02, -0.003),
            f_ext_b: Vector3::new(0.1, 0.2, -0.3),
            k_se: Vector3::new(50.0, 50.0, 130.0),
            k_bt: Vector3::new(0.02, 0.025, 0.015),
        };
        constitutive(&mut st);
        st
    }

    fn constitutive(st: &mut StageState) {
        st.v = st.n_b.component_div(&st.k_se) + Vector3::z();
        st.u = st.m_b.component_div(&st.k_bt) + U_STAR;
    }

    fn tendons() -> Vec<Tendon> {
        vec![Tendon::helix(0.008, 0.3, 4.0, 2.0, 0.3), Tendon::straight(0.006, 2.0, 1.5, 0.3)]
    }

    /// The blocks of (T5): the solved strain rates satisfy the balance laws with the explicit
    /// force, and M's columns are the explicit force's derivatives (central differences).
    #[test]
    fn stage_system_matches_the_explicit_force() {
        let st = state();
        let ts = tendons();
        let (s, s_mid) = (0.1, 0.1);
        let out = stage_solve(&ts, &FRICTIONLESS, (s, s_mid), &st, &mut []).expect("active").loads;
        let (vs, us) =
            (out.strain_rates.fixed_rows::<3>(0).into_owned(), out.strain_rates.fixed_rows::<3>(3).into_owned());
        let force = |vs: &Vector3<f64>, us: &Vector3<f64>| -> (Vector3<f64>, Vector3<f64>) {
            let mut f = Vector3::zeros();
            let mut l = Vector3::zeros();
            for t in &ts {
                let fi = explicit_force_b(t, s, &st.v, &st.u, vs, us);
                f += fi;
                l += t.route(s).r.cross(&fi);
            }
            (f, l)
        };
        let (f, l) = force(&vs, &us);
        assert!((out.force_b - f).norm() < 1e-12 * f.norm().max(1.0));
        assert!((out.moment_b - l).norm() < 1e-12 * l.norm().max(1.0));
        // Balance laws in the body frame: K_se v' + u × n_b = −f_e − f_T, K_bt u' + u × m_b = −v × n_b − l_T.
        let rn = st.k_se.component_mul(&vs) + st.u.cross(&st.n_b) + st.f_ext_b + f;
        let rm = st.k_bt.component_mul(&us) + st.u.cross(&st.m_b) + st.v.cross(&st.n_b) + l;
        assert!(rn.norm() < 1e-12 && rm.norm() < 1e-12, "{rn} {rm}");
        // ∂(f_T, l_T)/∂(v', u') by central differences against A, G, B, H.
        let (m, _) = tendon_blocks(&ts, &FRICTIONLESS, s, s_mid, &st).expect("active");
        for j in 0..6 {
            let h = 1e-4;
            let mut wp = out.strain_rates;
            let mut wm = out.strain_rates;
            wp[j] += h;
            wm[j] -= h;
            let (fp, lp) = force(&wp.fixed_rows::<3>(0).into(), &wp.fixed_rows::<3>(3).into());
            let (fm, lm) = force(&wm.fixed_rows::<3>(0).into(), &wm.fixed_rows::<3>(3).into());
            let mut col = Vector6::zeros();
            col.fixed_rows_mut::<3>(0).copy_from(&((fp - fm) / (2.0 * h)));
            col.fixed_rows_mut::<3>(3).copy_from(&((lp - lm) / (2.0 * h)));
            let expect = m.column(j).into_owned();
            assert!((col - expect).norm() < 1e-8 * expect.norm().max(1.0), "column {j}: {col} vs {expect}");
        }
    }

    /// (T6) against central differences of [`stage_solve`] in the body-frame state and f_e.
    #[test]
    fn stage_jacobian_matches_central_differences() {
        let st = state();
        let ts = tendons();
        let f_dead = Vector3::new(0.05, -0.1, 0.2);
        let solved = stage_solve(&ts, &FRICTIONLESS, (0.1, 0.1), &st, &mut []).expect("active");
        let (jx, je) = stage_jacobian(&ts, &FRICTIONLESS, 0.1, 0.1, &st, &f_dead, &solved);
        let eval = |st: &StageState| {
            let o = stage_solve(&ts, &FRICTIONLESS, (0.1, 0.1), st, &mut []).expect("active").loads;
            let mut x = Vector6::zeros();
            x.fixed_rows_mut::<3>(0).copy_from(&o.force_b);
            x.fixed_rows_mut::<3>(3).copy_from(&o.moment_b);
            x
        };
        for j in 0..12 {
            let e = Vector3::ith(j % 3, 1.0);
            let h = 1e-6;
            let perturbed = |sign: f64| {
                let mut p = st;
                match j / 3 {
                    // δR = R hat(δθ): n_b, m_b and the dead load turn by −δθ.
                    0 => {
                        let rot = nalgebra::Rotation3::new(e * (sign * h));
                        p.n_b = rot.transpose() * st.n_b;
                        p.m_b = rot.transpose() * st.m_b;
                        p.f_ext_b = st.f_ext_b - f_dead + rot.transpose() * f_dead;
                    }
                    1 => p.n_b += e * (sign * h),
                    2 => p.m_b += e * (sign * h),
                    _ => p.f_ext_b += e * (sign * h),
                }
                constitutive(&mut p);
                p
            };
            let col = (eval(&perturbed(1.0)) - eval(&perturbed(-1.0))) / (2.0 * h);
            let exact: Vector6<f64> = if j < 9 { jx.column(j).into() } else { je.column(j - 9).into() };
            assert!((col - exact).norm() < 1e-6 * exact.norm().max(1e-3), "direction {j}: {col} vs {exact}");
        }
    }
}
