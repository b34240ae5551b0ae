//! The static Cosserat rod equations as an ODE in arc length, and their linearisation.
//!
//! ```text
//! p' = R v,            R' = R û                        (eq. 2; R' carried as q' = ½ q ⊗ (0, u))
//! n' = −f,             m' = −p' × n − l                (eq. 3; l = 0 here, as in the paper)
//! v = K_se⁻¹ Rᵀ n + v*,  u = K_bt⁻¹ Rᵀ m + u*          (eq. 4 solved for v, u; v* = e3)
//! f = λ (f_global(s) + R f_local(s))                   (eq. 6 for the follower part)
//! ```
//!
//! The variational (tangent) equations, for a perturbation `δy = (δp, δθ, δn, δm)` with the
//! body-frame rotation perturbation `δR = R hat(δθ)`, are (with `n_b = Rᵀn`, `m_b = Rᵀm`)
//!
//! ```text
//! δv  = K_se⁻¹ (n_b × δθ + Rᵀ δn)        δu  = K_bt⁻¹ (m_b × δθ + Rᵀ δm)
//! δp' = R (δθ × v + δv)                  δθ' = δu − u × δθ
//! δn' = −λ R (δθ × f_local)              δm' = −(δp' × n + p' × δn)
//! ```
//! and the jump `n⁺ = n⁻ − λ (F_g + R F_l)` linearises to `δn⁺ = δn⁻ − λ R (δθ × F_l)` (same
//! for m); a contact jump `n⁺ = n⁻ − μ ν(p)` to `δn⁺ = δn⁻ − μ ∂ν/∂p δp − ν δμ`. Moving a jump
//! location σ (a parameter of contacts and sliding point loads) adds the column
//!
//! ```text
//! ∂y(σ⁺)/∂σ = DJ · y'(σ⁻) − y'(σ⁺)          (DJ: the linearised jump)
//! ``` They are integrated with the same Runge–Kutta steps as the state, so the
//! derivatives agree with those of the discrete solution to the order of the method
//! (central differences confirm this in the tests).

mod friction;
mod jumps;
mod stage_tangent;
mod tangent;
mod tendon_jumps;

pub use stage_tangent::{INPUT_ROW, StageTangent};

use nalgebra::{Const, Dim, Matrix, Matrix3, SVector, Storage, StorageMut, Vector3};

use super::loads::{LineForce, LoadSet, MAX_FOURIER_ORDER};
use super::section::{Rod, Stiffness};
use super::state::{self, Block, Y};
use super::tendon;
use super::tension::Tensions;
use crate::math::so3;

/// The right-hand side of the rod ODE for one rod under one load set, scaled by `λ`.
#[derive(Debug, Clone, Copy)]
pub struct RodOde<'a> {
    /// Elementwise inverse stiffness and related quantities (eq. 4).
    pub stiffness: Stiffness,
    /// Stress-free curvature u* [rad/m].
    pub precurvature_rad_per_m: Vector3<f64>,
    /// The external loads.
    pub loads: &'a LoadSet,
    /// Load factor λ ∈ [0, 1] used by load continuation (1 = the full loads).
    pub load_factor: f64,
    /// Rod length \[m\], the scale of positions in the error norm.
    pub length_m: f64,
    /// Force scale \[N\] (E I / L² or the load size) for the error norm.
    pub force_scale_n: f64,
    /// Tangent columns of the contact parameters (σ, μ), indexed like [`LoadSet::contacts`];
    /// empty when the contacts are not differentiated.
    pub contact_columns: &'a [ContactColumns],
    /// Tangent columns of point-load parameters (σ and the three force components in the
    /// load's frame), indexed like [`LoadSet::point_loads`]; empty when not differentiated.
    pub point_columns: &'a [PointColumns],
    /// First tangent column of the Fourier coefficients (4N + 2 consecutive, in the order of
    /// [`super::loads::FourierSeries`]); `None` when not differentiated.
    pub series_columns: Option<usize>,
    /// Line forces recorded by an earlier integration over the same step partition
    /// ([`LineCache`]); `None`: evaluated at every stage.
    pub line_cache: Option<&'a LineCache>,
    /// Tangent column of ∂/∂φ, φ = ln κ the log of a scale κ of every tendon's tension (T13 of
    /// docs/tendons.md: τ_i = κ τ_i,file); `None` when not differentiated. Frictionless tendons
    /// only (the estimator refuses friction with it).
    pub tension_column: Option<usize>,
}

/// The line forces of one integration, in the order the integrator asked for them, replayed by
/// later integrations over the same step partition (a shooting solve integrates the same
/// loads at the same arc lengths in every Newton iteration; a Fourier load costs a series
/// evaluation per stage). An entry is replayed only if its arc lengths match bit for bit, so
/// the forces are exactly those [`LoadSet::line_force`] gives; [`LineCache::rewind`] before each
/// integration.
#[derive(Debug, Default)]
pub struct LineCache {
    entries: std::cell::RefCell<Vec<(f64, f64, LineForce)>>,
    cursor: std::cell::Cell<usize>,
}

impl LineCache {
    /// Start replaying from the first stage.
    pub fn rewind(&self) {
        self.cursor.set(0);
    }

    /// The recorded force of the next stage if it is at (s, s_mid), else `force()` recorded.
    fn next(&self, s: f64, s_mid: f64, force: impl FnOnce() -> LineForce) -> LineForce {
        let k = self.cursor.get();
        self.cursor.set(k + 1);
        let mut entries = self.entries.borrow_mut();
        if let Some(&(a, b, lf)) = entries.get(k)
            && a.to_bits() == s.to_bits()
            && b.to_bits() == s_mid.to_bits()
        {
            return lf;
        }
        let lf = force();
        entries.truncate(k);
        entries.push((s, s_mid, lf));
        lf
    }
}

/// Which tangent columns carry the derivatives with respect to one point load's arc length
/// σ and its force components (in the load's own frame).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PointColumns {
    /// Column of ∂/∂σ.
    pub sigma: Option<usize>,
    /// Columns of ∂/∂F_x, ∂/∂F_y, ∂/∂F_z.
    pub force: [Option<usize>; 3],
    /// A force along a fixed unit direction d (in the load's frame), F = a d: the column of
    /// ∂/∂a and d. The jump n⁺ = n⁻ − λ a d gives δn⁺ = δn⁻ − λ d δa (R d for a follower).
    pub along: Option<(usize, Vector3<f64>)>,
}

/// Which tangent columns carry the derivatives with respect to one contact's arc length σ
/// and force magnitude μ.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct ContactColumns {
    /// Column of ∂/∂σ.
    pub sigma: Option<usize>,
    /// Column of ∂/∂μ.
    pub magnitude: Option<usize>,
}

/// The loads at one arc length, shared by the Runge–Kutta stages evaluated there.
#[derive(Debug, Clone, Copy)]
pub struct StageLoads {
    /// The distributed force.
    pub line: LineForce,
    /// The Fourier basis (first 2N + 1 entries; zero unless the series has tangent columns).
    pub phi: [f64; 2 * MAX_FOURIER_ORDER + 1],
}

/// The stage Jacobian of the tendon loads ([`tendon`], T6) and the loads themselves.
#[derive(Debug, Clone, Copy)]
struct TendonJacobian {
    /// ∂(f_T, l_T)/∂(δθ, δn_b, δm_b), body frame.
    x: nalgebra::SMatrix<f64, 6, 9>,
    /// ∂(f_T, l_T)/∂f_e, body frame.
    e: nalgebra::SMatrix<f64, 6, 3>,
    force_b: Vector3<f64>,
    moment_b: Vector3<f64>,
}

/// One stage's tendon system, solved ([`RodOde::derivative_with_tendon_stage`]), for its tangent.
pub struct TendonStage<'t> {
    at: (f64, f64),
    st: tendon::StageState,
    f_dead_b: Vector3<f64>,
    solved: tendon::StageSolve,
    /// The carried tensions of the tendons with friction (T10); empty without.
    carried: &'t [f64],
}

/// From this many tangent columns on, the tangent equations are applied as assembled 3 × 3
/// blocks ([`RodOde::tangent_derivative_with`]); below it, column by column from the formulas.
const BLOCKS_MIN_COLUMNS: usize = 12;

/// Fixed-point iterations of a tendon's kink at a jump ([`RodOde::apply_jump`]): each gains a
/// factor ≈ τ/(GA) (below 1e-3 for any tendon the rod can carry), so six reach rounding.
const KINK_ITERATIONS: usize = 6;

/// The nonzero blocks of the tangent equations' matrix (δp does not enter).
#[derive(Debug, Clone, Copy)]
pub(crate) struct TangentBlocks {
    p_theta: Matrix3<f64>,
    p_n: Matrix3<f64>,
    theta_theta: Matrix3<f64>,
    theta_m: Matrix3<f64>,
    n_theta: Matrix3<f64>,
    m_theta: Matrix3<f64>,
    m_n: Matrix3<f64>,
}

impl TangentBlocks {
    /// The whole 12 × 12 matrix of the tangent equations, δy' = A δy (zero columns for δp).
    pub(crate) fn dense(&self) -> nalgebra::SMatrix<f64, { state::TDIM }, { state::TDIM }> {
        let mut a = nalgebra::SMatrix::<f64, { state::TDIM }, { state::TDIM }>::zeros();
        let (th, n, m) = (Block::Theta.row(), Block::N.row(), Block::M.row());
        for (row, col, block) in [
            (Block::P.row(), th, &self.p_theta),
            (Block::P.row(), n, &self.p_n),
            (th, th, &self.theta_theta),
            (th, m, &self.theta_m),
            (n, th, &self.n_theta),
            (m, th, &self.m_theta),
            (m, n, &self.m_n),
        ] {
            a.fixed_view_mut::<3, 3>(row, col).copy_from(block);
        }
        a
    }
}

/// Quantities of one right-hand-side evaluation that the tangent equations reuse.
#[derive(Debug, Clone, Copy)]
pub struct Kinematics {
    /// R(q).
    pub r: Matrix3<f64>,
    /// Shear/extension strain v (body frame).
    pub v: Vector3<f64>,
    /// Curvature/twist u (body frame) [rad/m].
    pub u: Vector3<f64>,
    /// p' = R v.
    pub p_s: Vector3<f64>,
    /// λ f_local [N/m] (body frame).
    pub f_local: Vector3<f64>,
}

impl<'a> RodOde<'a> {
    /// The ODE for `rod` under `loads`, at full load.
    pub fn new(rod: &Rod, loads: &'a LoadSet) -> Self {
        let stiffness = rod.stiffness();
        let force_scale_n = rod.force_scale_n();
        Self {
            stiffness,
            precurvature_rad_per_m: rod.precurvature_rad_per_m,
            loads,
            load_factor: 1.0,
            length_m: rod.length_m,
            force_scale_n,
            contact_columns: &[],
            point_columns: &[],
            series_columns: None,
            line_cache: None,
            tension_column: None,
        }
    }

    /// The distributed force at `s` ([`LoadSet::line_force`]), from the [`LineCache`] if set.
    #[inline]
    pub fn line_force(&self, s: f64, s_mid: f64) -> LineForce {
        match self.line_cache {
            Some(cache) => cache.next(s, s_mid, || self.loads.line_force(s, s_mid)),
            None => self.loads.line_force(s, s_mid),
        }
    }

    /// `y'` in tangent coordinates, `(p', u, n', m')`: the σ-derivative of the state along the
    /// flow (rotation as the body rate u, since δR = R hat(δθ) and R' = R hat(u)).
    pub fn tangent_rate(&self, s: f64, s_mid: f64, y: &Y) -> SVector<f64, { state::TDIM }> {
        let mut dy = Y::zeros();
        let kin = self.derivative(s, s_mid, y, &mut dy);
        let mut out = SVector::<f64, { state::TDIM }>::zeros();
        state::set_tangent_blocks(&mut out, &kin.p_s, &kin.u, &state::n(&dy), &state::m(&dy));
        out
    }

    /// State derivative `y'` at arc length `s` in the step whose midpoint is `s_mid`.
    #[inline]
    pub fn derivative(&self, s: f64, s_mid: f64, y: &Y, dy: &mut Y) -> Kinematics {
        self.derivative_with(&self.loads.line_force(s, s_mid), y, dy)
    }

    /// State derivative `y'` given the distributed force `lf` at its arc length.
    #[inline]
    pub fn derivative_with(&self, lf: &LineForce, y: &Y, dy: &mut Y) -> Kinematics {
        if let Some(at) = lf.tendon_at {
            return self.derivative_with_tendons(at, lf, y, dy);
        }
        self.derivative_without_tendons(lf, y, dy)
    }

    /// [`RodOde::derivative_with`] of the external line force alone (eqs. 2–4).
    #[inline(always)]
    fn derivative_without_tendons(&self, lf: &LineForce, y: &Y, dy: &mut Y) -> Kinematics {
        let q = state::q(y);
        let n = state::n(y);
        let m = state::m(y);
        let r = so3::quat_to_matrix(&q);
        let k = &self.stiffness;
        let v = (r.tr_mul(&n)).component_mul(&k.k_se_inv) + Vector3::z();
        let u = (r.tr_mul(&m)).component_mul(&k.k_bt_inv) + self.precurvature_rad_per_m;
        let p_s = r * v;
        let f_local = self.load_factor * lf.local_n_per_m;
        let f = self.load_factor * lf.global_n_per_m + r * f_local;
        let q_s = so3::quat_rate(&q, &u);
        let m_s = -p_s.cross(&n);
        state::set_blocks(dy, &p_s, &q_s, &(-f), &m_s);
        Kinematics { r, v, u, p_s, f_local }
    }

    /// [`RodOde::derivative_with`] on a rod with tendons, at the stage `at` = (s, s_mid):
    /// n' = −f − R f_T, m' = −p' × n − R l_T with the tendon loads of (T2, T5), added to the
    /// external load's rates (−(f + a) = −f − a exactly in floating point).
    #[inline(never)]
    fn derivative_with_tendons(&self, at: (f64, f64), lf: &LineForce, y: &Y, dy: &mut Y) -> Kinematics {
        self.derivative_with_tendon_stage(at, lf, y, &[], dy, None).0
    }

    /// `RodOde::derivative_with_tendons`, also returning the stage's solved system (T5) for
    /// the tangent ([`RodOde::add_tendon_tangents_at`]); `None` where no tendon acts. With
    /// friction, `carried` holds the tensions τ_k (T10; empty: λ τ_i of every tendon) and their
    /// rates τ_k' are written to `dten`.
    #[inline(always)]
    pub fn derivative_with_tendon_stage<'t>(
        &self,
        at: (f64, f64),
        lf: &LineForce,
        y: &Y,
        carried: &'t [f64],
        dy: &mut Y,
        dten: Option<&mut Tensions>,
    ) -> (Kinematics, Option<TendonStage<'t>>) {
        let kin = self.derivative_without_tendons(lf, y, dy);
        let rates = match dten {
            Some(dten) if !dten.is_empty() => {
                dten.clear();
                dten.values_mut()
            }
            _ => &mut [],
        };
        let stage = self.tendon_stage(at, lf, y, &kin, (carried, rates));
        if let Some(TendonStage { solved, .. }) = &stage {
            let loads = &solved.loads;
            let (n_s, m_s) = (state::n(dy) - kin.r * loads.force_b, state::m(dy) - kin.r * loads.moment_b);
            state::set_blocks(dy, &kin.p_s, &state::q(dy), &n_s, &m_s);
        }
        (kin, stage)
    }

    /// The stage's tensions (T10): the carried ones where given, else λ τ_i.
    fn stage_tensions<'t>(&'t self, carried: &'t [f64]) -> tendon::StageTensions<'t> {
        let slots = if carried.is_empty() { &[][..] } else { self.loads.friction_slots() };
        tendon::StageTensions { lam: self.load_factor, slots, carried }
    }

    /// The tendon stage state and its solved system (T5) at `at`, `None` where no tendon acts;
    /// with the carried tensions and their rates (T10) written to `rates`.
    fn tendon_stage<'t>(
        &self,
        at: (f64, f64),
        lf: &LineForce,
        y: &Y,
        kin: &Kinematics,
        (carried, rates): (&'t [f64], &mut [f64]),
    ) -> Option<TendonStage<'t>> {
        let f_dead_b = kin.r.tr_mul(&(self.load_factor * lf.global_n_per_m));
        let st = self.tendon_stage_state(
            &kin.v,
            &kin.u,
            &kin.r.tr_mul(&state::n(y)),
            &kin.r.tr_mul(&state::m(y)),
            &(f_dead_b + kin.f_local),
        );
        let solved = tendon::stage_solve(self.loads.tendons(), &self.stage_tensions(carried), at, &st, rates)?;
        Some(TendonStage { at, st, f_dead_b, solved, carried })
    }

    /// Add the tendons' part of the tangent equations at a stage with tendons (`stage`, from
    /// [`RodOde::derivative_with_tendon_stage`]; nothing if `None`) to the columns `dd` computed
    /// by [`RodOde::tangent_derivative`] or [`RodOde::tangent_derivative_with`] for the tangent
    /// `d`: the linearised stage loads (T6) and, for the Fourier coefficients' columns, the
    /// tendons' response to the load. `phi`: the Fourier basis at the stage (as there; computed
    /// here if empty and needed). With friction (T10) the columns' tensions `ten` enter, and
    /// their rates are written to `dten` (T12, `RodOde::add_friction_tangents`).
    #[inline(never)]
    pub fn add_tendon_tangents_at<C: Dim, S1, S2>(
        &self,
        stage: Option<&TendonStage>,
        phi: &[f64],
        kin: &Kinematics,
        (d, ten): (&Matrix<f64, Const<{ state::TDIM }>, C, S1>, &Tensions),
        (dd, dten): (&mut Matrix<f64, Const<{ state::TDIM }>, C, S2>, &mut Tensions),
    ) where
        S1: Storage<f64, Const<{ state::TDIM }>, C>,
        S2: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
        let Some(stage) = stage else { return };
        if !stage.carried.is_empty() {
            return self.add_friction_tangents(stage, phi, kin, (d, ten), (dd, dten));
        }
        let tj = self.tendon_jacobian(stage);
        self.add_tendon_tangents(&tj, kin, d, dd);
        if let Some(j) = self.tension_column {
            let (tn, tm) = stage_tangent::tendon_scale_source(stage, kin);
            let mut out = dd.column_mut(j);
            state::add_to_tangent_block(&mut out, Block::N, &tn);
            state::add_to_tangent_block(&mut out, Block::M, &tm);
        }
        if let (Some(first), Some(series)) = (self.series_columns, self.loads.series()) {
            let mut own = [0.0; 2 * MAX_FOURIER_ORDER + 1];
            let phi = if phi.is_empty() {
                series.basis(stage.at.0, &mut own);
                &own[..]
            } else {
                phi
            };
            let m = 2 * series.order + 1;
            for (dir, (tn, tm)) in self.tendon_series_sources(&tj, kin).into_iter().enumerate() {
                for (b, p) in phi[..m].iter().enumerate() {
                    let j = first + series.coefficient_index(dir, b);
                    let mut out = dd.column_mut(j);
                    state::add_to_tangent_block(&mut out, Block::N, &(*p * tn));
                    state::add_to_tangent_block(&mut out, Block::M, &(*p * tm));
                }
            }
        }
    }

    fn tendon_stage_state(
        &self,
        v: &Vector3<f64>,
        u: &Vector3<f64>,
        n_b: &Vector3<f64>,
        m_b: &Vector3<f64>,
        f_ext_b: &Vector3<f64>,
    ) -> tendon::StageState {
        tendon::StageState {
            v: *v,
            u: *u,
            n_b: *n_b,
            m_b: *m_b,
            f_ext_b: *f_ext_b,
            k_se: self.stiffness.k_se,
            k_bt: self.stiffness.k_bt,
        }
    }

    /// Add the tendons' part of δn', δm' to every column of `dd`:
    /// δn'_T = −R (δθ × f_T + δf_T), δm'_T = −R (δθ × l_T + δl_T), (δf_T, δl_T) = J (δθ, Rᵀδn, Rᵀδm).
    fn add_tendon_tangents<C: Dim, S1, S2>(
        &self,
        tj: &TendonJacobian,
        kin: &Kinematics,
        d: &Matrix<f64, Const<{ state::TDIM }>, C, S1>,
        dd: &mut Matrix<f64, Const<{ state::TDIM }>, C, S2>,
    ) where
        S1: Storage<f64, Const<{ state::TDIM }>, C>,
        S2: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
        for j in 0..d.ncols() {
            let col = d.column(j);
            let dth = state::tangent_block(&col, Block::Theta);
            let dn_b = kin.r.tr_mul(&state::tangent_block(&col, Block::N));
            let dm_b = kin.r.tr_mul(&state::tangent_block(&col, Block::M));
            let mut x = SVector::<f64, 9>::zeros();
            x.fixed_rows_mut::<3>(0).copy_from(&dth);
            x.fixed_rows_mut::<3>(3).copy_from(&dn_b);
            x.fixed_rows_mut::<3>(6).copy_from(&dm_b);
            let dl = tj.x * x;
            let df_b = Vector3::new(dl[0], dl[1], dl[2]);
            let dl_b = Vector3::new(dl[3], dl[4], dl[5]);
            let mut out = dd.column_mut(j);
            state::add_to_tangent_block(&mut out, Block::N, &(-(kin.r * (dth.cross(&tj.force_b) + df_b))));
            state::add_to_tangent_block(&mut out, Block::M, &(-(kin.r * (dth.cross(&tj.moment_b) + dl_b))));
        }
    }

    /// Weighted RMS norm of a local error estimate (Hairer, Nørsett & Wanner, eq. II.4.11),
    /// with positions scaled by L, forces by `force_scale_n` and moments by `force_scale_n · L`.
    pub fn error_norm(&self, err: &Y, y0: &Y, y1: &Y, rtol: f64, atol: f64) -> f64 {
        let mut sum = 0.0;
        for i in 0..state::DIM {
            let scale = match i {
                0..=2 => self.length_m,
                3..=6 => 1.0,
                7..=9 => self.force_scale_n,
                _ => self.force_scale_n * self.length_m,
            };
            let sc = atol * scale + rtol * y0[i].abs().max(y1[i].abs());
            let e = err[i] / sc;
            sum += e * e;
        }
        (sum / state::DIM as f64).sqrt()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A rewound cache replays the recorded forces without evaluating them, and evaluates
    /// (and records anew) from the first stage whose arc lengths differ.
    #[test]
    fn line_cache_replays_matching_stages_only() {
        let cache = LineCache::default();
        let calls = std::cell::Cell::new(0);
        let force = |x: f64| {
            calls.set(calls.get() + 1);
            LineForce { local_n_per_m: Vector3::new(x, 0.0, 0.0), global_n_per_m: Vector3::zeros(), tendon_at: None }
        };
        let stages = [(0.0, 0.05), (0.05, 0.05), (0.1, 0.15)];
        for &(s, m) in &stages {
            cache.next(s, m, || force(s));
        }
        assert_eq!(calls.get(), 3);
        cache.rewind();
        for &(s, m) in &stages {
            assert_eq!(cache.next(s, m, || force(-1.0)).local_n_per_m.x.to_bits(), s.to_bits());
        }
        assert_eq!(calls.get(), 3);
        // A different second stage: evaluated, and the third is evaluated again too.
        cache.rewind();
        cache.next(0.0, 0.05, || force(-1.0));
        assert_eq!(cache.next(0.06, 0.05, || force(0.06)).local_n_per_m.x.to_bits(), 0.06f64.to_bits());
        assert_eq!(cache.next(0.1, 0.15, || force(0.1)).local_n_per_m.x.to_bits(), 0.1f64.to_bits());
        assert_eq!(calls.get(), 5);
    }
}
