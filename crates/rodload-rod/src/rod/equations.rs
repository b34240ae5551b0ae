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

use nalgebra::{Const, Dim, Matrix, Matrix3, SVector, Storage, StorageMut, Vector3};

use super::loads::{LineForce, LoadSet, MAX_FOURIER_ORDER};
use super::section::{Rod, Stiffness};
use super::state::{self, Block, Y};
use super::tendon::{self, StageTendonLoads};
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct PointColumns {
    /// Column of ∂/∂σ.
    pub sigma: Option<usize>,
    /// Columns of ∂/∂F_x, ∂/∂F_y, ∂/∂F_z.
    pub force: [Option<usize>; 3],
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
        let kin = self.derivative_without_tendons(lf, y, dy);
        if let Some((_, loads)) = self.tendon_stage(at, lf, y, &kin) {
            let (n_s, m_s) = (state::n(dy) - kin.r * loads.force_b, state::m(dy) - kin.r * loads.moment_b);
            state::set_blocks(dy, &kin.p_s, &state::q(dy), &n_s, &m_s);
        }
        kin
    }

    /// The tendon stage state and loads (T5) at `at`, `None` where no tendon acts.
    fn tendon_stage(
        &self,
        at: (f64, f64),
        lf: &LineForce,
        y: &Y,
        kin: &Kinematics,
    ) -> Option<(tendon::StageState, StageTendonLoads)> {
        let f_dead_b = kin.r.tr_mul(&(self.load_factor * lf.global_n_per_m));
        let st = self.tendon_stage_state(
            &kin.v,
            &kin.u,
            &kin.r.tr_mul(&state::n(y)),
            &kin.r.tr_mul(&state::m(y)),
            &(f_dead_b + kin.f_local),
        );
        let loads = tendon::stage_loads(self.loads.tendons(), self.load_factor, at.0, at.1, &st)?;
        Some((st, loads))
    }

    /// Add the tendons' part of the tangent equations at a stage with tendons (`lf.tendon_at`
    /// set; nothing otherwise) to the columns `dd` computed by [`RodOde::tangent_derivative`]
    /// or [`RodOde::tangent_derivative_with`] for the tangent `d` at `y`: the linearised stage
    /// loads (T6) and, for the Fourier coefficients' columns, the tendons' response to the load.
    /// `phi`: the Fourier basis at the stage (as there; computed here if empty and needed).
    #[inline(never)]
    pub fn add_tendon_tangents_at<C: Dim, S1, S2>(
        &self,
        lf: &LineForce,
        phi: &[f64],
        y: &Y,
        kin: &Kinematics,
        d: &Matrix<f64, Const<{ state::TDIM }>, C, S1>,
        dd: &mut Matrix<f64, Const<{ state::TDIM }>, C, S2>,
    ) where
        S1: Storage<f64, Const<{ state::TDIM }>, C>,
        S2: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
        let Some(at) = lf.tendon_at else { return };
        let Some((st, loads)) = self.tendon_stage(at, lf, y, kin) else { return };
        let f_dead_b = kin.r.tr_mul(&(self.load_factor * lf.global_n_per_m));
        let Some((x, e)) = tendon::stage_jacobian(
            self.loads.tendons(),
            self.load_factor,
            at.0,
            at.1,
            &st,
            &f_dead_b,
            &loads.strain_rates,
        ) else {
            return;
        };
        let tj = TendonJacobian { x, e, force_b: loads.force_b, moment_b: loads.moment_b };
        self.add_tendon_tangents(&tj, kin, d, dd);
        if let (Some(first), Some(series)) = (self.series_columns, self.loads.series()) {
            let mut own = [0.0; 2 * MAX_FOURIER_ORDER + 1];
            let phi = if phi.is_empty() {
                series.basis(at.0, &mut own);
                &own[..]
            } else {
                phi
            };
            let m = 2 * series.order + 1;
            for dir in 0..2 {
                // ∂(n', m')_T/∂a = −R J_e λ e_dir φ(s).
                let de = tj.e.column(dir) * self.load_factor;
                let tn = -(kin.r * Vector3::new(de[0], de[1], de[2]));
                let tm = -(kin.r * Vector3::new(de[3], de[4], de[5]));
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

    /// The loads at arc length `s` (step midpoint `s_mid`) that [`RodOde::derivative_with`] and
    /// [`RodOde::tangent_derivative_with`] need, with the Fourier basis there when the series
    /// coefficients have tangent columns.
    #[inline]
    pub fn stage_loads(&self, s: f64, s_mid: f64) -> StageLoads {
        let mut out = StageLoads { line: LineForce::default(), phi: [0.0; 2 * MAX_FOURIER_ORDER + 1] };
        out.line = if self.series_columns.is_some() {
            self.loads.line_force_with_basis(s, s_mid, &mut out.phi)
        } else {
            self.loads.line_force(s, s_mid)
        };
        out
    }

    /// Tangent derivative `δy'` of every column of `d`, given the kinematics at `y`.
    #[inline]
    pub fn tangent_derivative<C: Dim, S1, S2>(
        &self,
        s: f64,
        y: &Y,
        kin: &Kinematics,
        d: &Matrix<f64, Const<{ state::TDIM }>, C, S1>,
        dd: &mut Matrix<f64, Const<{ state::TDIM }>, C, S2>,
    ) where
        S1: Storage<f64, Const<{ state::TDIM }>, C>,
        S2: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
        if let (Some(_), Some(series)) = (self.series_columns, self.loads.series()) {
            let mut phi = [0.0; 2 * MAX_FOURIER_ORDER + 1];
            series.basis(s, &mut phi);
            self.tangent_derivative_with(&phi, y, kin, d, dd);
        } else {
            self.tangent_derivative_with(&[], y, kin, d, dd);
        }
    }

    /// [`RodOde::tangent_derivative`] with the Fourier basis `phi` at the arc length given
    /// (as written by [`super::loads::FourierSeries::basis`]; read only when the series
    /// coefficients have tangent columns).
    ///
    /// The linear map δy ↦ δy' is assembled once as the 12 × 9 matrix acting on (δθ, δn, δm)
    /// (δp does not enter), from the equations in the module documentation:
    ///
    /// ```text
    /// A_pθ = R (K_se⁻¹ hat(n_b) − hat(v))    A_pn = R K_se⁻¹ Rᵀ
    /// A_θθ = K_bt⁻¹ hat(m_b) − hat(u)        A_θm = K_bt⁻¹ Rᵀ
    /// A_nθ = R hat(λ f_local)
    /// A_mθ = hat(n) A_pθ                     A_mn = hat(n) A_pn − hat(p')
    /// ```
    #[inline]
    pub fn tangent_derivative_with<C: Dim, S1, S2>(
        &self,
        phi: &[f64],
        y: &Y,
        kin: &Kinematics,
        d: &Matrix<f64, Const<{ state::TDIM }>, C, S1>,
        dd: &mut Matrix<f64, Const<{ state::TDIM }>, C, S2>,
    ) where
        S1: Storage<f64, Const<{ state::TDIM }>, C>,
        S2: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
        if d.ncols() < BLOCKS_MIN_COLUMNS {
            self.tangent_columns_direct(y, kin, d, dd);
            self.add_series_sources(phi, kin, dd);
            return;
        }
        let a = self.tangent_blocks(y, kin);
        for j in 0..d.ncols() {
            let col = d.column(j);
            let dth = state::tangent_block(&col, Block::Theta);
            let dn = state::tangent_block(&col, Block::N);
            let dm = state::tangent_block(&col, Block::M);
            let dp_s = a.p_theta * dth + a.p_n * dn;
            let dth_s = a.theta_theta * dth + a.theta_m * dm;
            let dn_s = a.n_theta * dth;
            let dm_s = a.m_theta * dth + a.m_n * dn;
            let mut out = dd.column_mut(j);
            state::set_tangent_blocks(&mut out, &dp_s, &dth_s, &dn_s, &dm_s);
        }
        self.add_series_sources(phi, kin, dd);
    }

    /// The tangent equations column by column, straight from their formulas (cheaper than
    /// assembling the blocks for a few columns).
    #[inline]
    fn tangent_columns_direct<C: Dim, S1, S2>(
        &self,
        y: &Y,
        kin: &Kinematics,
        d: &Matrix<f64, Const<{ state::TDIM }>, C, S1>,
        dd: &mut Matrix<f64, Const<{ state::TDIM }>, C, S2>,
    ) where
        S1: Storage<f64, Const<{ state::TDIM }>, C>,
        S2: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
        let n = state::n(y);
        let n_b = kin.r.tr_mul(&n);
        let m_b = kin.r.tr_mul(&state::m(y));
        let k = &self.stiffness;
        let follower = kin.f_local != Vector3::zeros();
        for j in 0..d.ncols() {
            let col = d.column(j);
            let dth = state::tangent_block(&col, Block::Theta);
            let dn = state::tangent_block(&col, Block::N);
            let dm = state::tangent_block(&col, Block::M);
            let dv = (n_b.cross(&dth) + kin.r.tr_mul(&dn)).component_mul(&k.k_se_inv);
            let du = (m_b.cross(&dth) + kin.r.tr_mul(&dm)).component_mul(&k.k_bt_inv);
            let dp_s = kin.r * (dth.cross(&kin.v) + dv);
            let dth_s = du - kin.u.cross(&dth);
            let dn_s = if follower { -(kin.r * dth.cross(&kin.f_local)) } else { Vector3::zeros() };
            let dm_s = -(dp_s.cross(&n) + kin.p_s.cross(&dn));
            let mut out = dd.column_mut(j);
            state::set_tangent_blocks(&mut out, &dp_s, &dth_s, &dn_s, &dm_s);
        }
    }

    /// The Fourier coefficients' sources ∂n'/∂a = −λ R e_dir φ(s), added to their columns.
    #[inline]
    fn add_series_sources<C: Dim, S2>(
        &self,
        phi: &[f64],
        kin: &Kinematics,
        dd: &mut Matrix<f64, Const<{ state::TDIM }>, C, S2>,
    ) where
        S2: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
        if let (Some(first), Some(series)) = (self.series_columns, self.loads.series()) {
            let m = 2 * series.order + 1;
            for dir in 0..2 {
                let e: Vector3<f64> = -self.load_factor * kin.r.column(dir);
                for (b, p) in phi[..m].iter().enumerate() {
                    let j = first + series.coefficient_index(dir, b);
                    let mut out = dd.column_mut(j);
                    state::add_to_tangent_block(&mut out, Block::N, &(*p * e));
                }
            }
        }
    }

    /// The nonzero 3 × 3 blocks of ∂δy'/∂(δθ, δn, δm) (see [`RodOde::tangent_derivative_with`]).
    #[inline]
    pub(crate) fn tangent_blocks(&self, y: &Y, kin: &Kinematics) -> TangentBlocks {
        let n = state::n(y);
        let n_b = kin.r.tr_mul(&n);
        let m_b = kin.r.tr_mul(&state::m(y));
        let k = &self.stiffness;
        let r = &kin.r;
        let rt = r.transpose();
        let kse = Matrix3::from_diagonal(&k.k_se_inv);
        let kbt = Matrix3::from_diagonal(&k.k_bt_inv);
        let hat_n = n.cross_matrix();
        let p_theta = r * (kse * n_b.cross_matrix() - kin.v.cross_matrix());
        let p_n = r * kse * rt;
        TangentBlocks {
            p_theta,
            p_n,
            theta_theta: kbt * m_b.cross_matrix() - kin.u.cross_matrix(),
            theta_m: kbt * rt,
            n_theta: r * kin.f_local.cross_matrix(),
            m_theta: hat_n * p_theta,
            m_n: hat_n * p_n - kin.p_s.cross_matrix(),
        }
    }

    /// Apply the jump at breakpoint `k` (point loads and contact force, and on a rod with
    /// tendons their terminations and kinks, T4 and T7 of docs/tendons.md) to the state.
    #[inline]
    pub fn apply_jump(&self, k: usize, y: &mut Y) {
        if self.loads.tendons().is_empty() {
            self.apply_external_jump(k, y);
        } else {
            let y_minus = *y;
            self.apply_external_jump(k, y);
            self.apply_tendon_jump(k, &y_minus, y);
        }
    }

    /// The strains v, u and n_b, m_b at a state (eq. 4).
    fn strains(&self, r: &Matrix3<f64>, y: &Y) -> [Vector3<f64>; 4] {
        let n_b = r.tr_mul(&state::n(y));
        let m_b = r.tr_mul(&state::m(y));
        let v = n_b.component_mul(&self.stiffness.k_se_inv) + Vector3::z();
        let u = m_b.component_mul(&self.stiffness.k_bt_inv) + self.precurvature_rad_per_m;
        [v, u, n_b, m_b]
    }

    /// The tendons' jumps at breakpoint `k`, after the external ones took `y_minus` to `y`:
    /// a tendon terminating here pulls with F_i = −λτ_i t_i(ℓ⁻), L_i = (R r_i) × F_i (T4); one
    /// passing through, whose unit tangent the external jump kinked (the shear and stretch
    /// strains jump with n and m), presses with P_i = λτ_i (t_i⁺ − t_i⁻) and (R r_i) × P_i (T7).
    /// t_i⁺ depends on n⁺, m⁺: a fixed point, by iteration (contraction ≈ τ/(GA)).
    #[inline(never)]
    fn apply_tendon_jump(&self, k: usize, y_minus: &Y, y: &mut Y) {
        let s = self.loads.breakpoints()[k];
        let lam = self.load_factor;
        let r = so3::quat_to_matrix(&state::q(y_minus));
        let [v, u, ..] = self.strains(&r, y_minus);
        for (i, t) in self.loads.tendons().iter().enumerate() {
            if self.loads.tendon_breakpoint(i) == k && t.tension_n > 0.0 {
                let (h, _, rr) = tendon::unit_tangent_b(t, s, &v, &u);
                let f = -(lam * t.tension_n) * (r * h);
                state::add_to_n(y, &(-f));
                state::add_to_m(y, &(-(r * rr).cross(&f)));
            }
        }
        let through = |i: usize| self.loads.tendon_breakpoint(i) > k && self.loads.tendons()[i].tension_n > 0.0;
        let changed = (0..state::DIM).any(|i| y[i].to_bits() != y_minus[i].to_bits());
        if !changed || !(0..self.loads.tendons().len()).any(through) {
            return;
        }
        let y_ext = *y;
        for _ in 0..KINK_ITERATIONS {
            let [vp, up, ..] = self.strains(&r, y);
            let mut next = y_ext;
            for (i, t) in self.loads.tendons().iter().enumerate() {
                if through(i) {
                    let (hm, _, rr) = tendon::unit_tangent_b(t, s, &v, &u);
                    let (hp, _, _) = tendon::unit_tangent_b(t, s, &vp, &up);
                    let p = (lam * t.tension_n) * (r * (hp - hm));
                    state::add_to_n(&mut next, &(-p));
                    state::add_to_m(&mut next, &(-(r * rr).cross(&p)));
                }
            }
            *y = next;
        }
    }

    /// A tendon's world unit tangent t = R h at state `y` and its variation as a linear map of
    /// the tangent column's (δθ, δn, δm), δt = D (δθ; δn; δm), from δt = R (δθ × h + P̂ δṗ/|ṗ|),
    /// δṗ = δv + δu × r, δv = K_se⁻¹ (n_b × δθ + Rᵀδn), δu = K_bt⁻¹ (m_b × δθ + Rᵀδm) (T1, eq. 4).
    /// Also r(s).
    fn tendon_tangent_map(
        &self,
        t: &super::tendon::Tendon,
        s: f64,
        r: &Matrix3<f64>,
        y: &Y,
    ) -> (Vector3<f64>, nalgebra::SMatrix<f64, 3, 9>, Vector3<f64>) {
        let [v, u, n_b, m_b] = self.strains(r, y);
        let (h, len, rr) = tendon::unit_tangent_b(t, s, &v, &u);
        let kse = Matrix3::from_diagonal(&self.stiffness.k_se_inv);
        let kbt = Matrix3::from_diagonal(&self.stiffness.k_bt_inv);
        let proj = (Matrix3::identity() - h * h.transpose()) / len;
        let rh = rr.cross_matrix();
        // δṗ = K_se⁻¹ hat(n_b) δθ + K_se⁻¹ Rᵀ δn − hat(r) K_bt⁻¹ hat(m_b) δθ − hat(r) K_bt⁻¹ Rᵀ δm.
        let d_theta = r * (-h.cross_matrix() + proj * (kse * n_b.cross_matrix() - rh * kbt * m_b.cross_matrix()));
        let d_n = r * proj * kse * r.transpose();
        let d_m = -(r * proj * rh * kbt * r.transpose());
        let mut d = nalgebra::SMatrix::<f64, 3, 9>::zeros();
        d.fixed_columns_mut::<3>(0).copy_from(&d_theta);
        d.fixed_columns_mut::<3>(3).copy_from(&d_n);
        d.fixed_columns_mut::<3>(6).copy_from(&d_m);
        (r * h, d, rr)
    }

    /// The tangent of [`RodOde::apply_tendon_jump`]: `d_minus` the columns before the jump,
    /// `d` after the external jump's linearisation (updated in place); `y_minus`, `y` the states.
    ///
    /// A termination adds δF = −λτ D⁻ x⁻ and δL = hat(F) R hat(r) δθ + hat(R r) δF (x = (δθ, δn,
    /// δm), D from [`RodOde::tendon_tangent_map`]). A kink's δP = λτ (D⁺ x⁺ − D⁻ x⁻) depends on
    /// the columns after the jump: with w = (δn⁺, δm⁺), A w = b with
    /// A = I + Σ [λτ D⁺_n, λτ D⁺_m; hat(R r) λτ D⁺_n, hat(R r) λτ D⁺_m] (one 6 × 6 solve per jump).
    #[inline(never)]
    fn apply_tendon_jump_tangent<C: Dim, S2>(
        &self,
        k: usize,
        y_minus: &Y,
        y: &Y,
        d_minus: &nalgebra::DMatrix<f64>,
        d: &mut Matrix<f64, Const<{ state::TDIM }>, C, S2>,
    ) where
        S2: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
        let s = self.loads.breakpoints()[k];
        let lam = self.load_factor;
        let r = so3::quat_to_matrix(&state::q(y_minus));
        let tendons = self.loads.tendons();
        let through = |i: usize| self.loads.tendon_breakpoint(i) > k && tendons[i].tension_n > 0.0;
        let ending = |i: usize| self.loads.tendon_breakpoint(i) == k && tendons[i].tension_n > 0.0;
        let kinks = (0..state::DIM).any(|i| y[i].to_bits() != y_minus[i].to_bits()) && (0..tendons.len()).any(through);
        // Per tendon: λτ, t⁻, D⁻, R r, and for a kink t⁺ and D⁺.
        struct Map {
            tau: f64,
            t_minus: Vector3<f64>,
            d_minus: nalgebra::SMatrix<f64, 3, 9>,
            rr_w: Vector3<f64>,
            rh_r: Matrix3<f64>,
            plus: Option<(Vector3<f64>, nalgebra::SMatrix<f64, 3, 9>)>,
            ends: bool,
        }
        let mut maps = Vec::new();
        for (i, t) in tendons.iter().enumerate() {
            if !(ending(i) || (kinks && through(i))) {
                continue;
            }
            let (t_minus, dm, rr) = self.tendon_tangent_map(t, s, &r, y_minus);
            let plus = (!ending(i)).then(|| {
                let (tp, dp, _) = self.tendon_tangent_map(t, s, &r, y);
                (tp, dp)
            });
            maps.push(Map {
                tau: lam * t.tension_n,
                t_minus,
                d_minus: dm,
                rr_w: r * rr,
                rh_r: r * rr.cross_matrix(),
                plus,
                ends: ending(i),
            });
        }
        if maps.is_empty() {
            return;
        }
        let mut a = nalgebra::Matrix6::<f64>::identity();
        for m in &maps {
            if let Some((_, dp)) = &m.plus {
                let (dn, dmm) = (dp.fixed_columns::<3>(3) * m.tau, dp.fixed_columns::<3>(6) * m.tau);
                let hr = m.rr_w.cross_matrix();
                let mut b = a.fixed_view_mut::<3, 3>(0, 0);
                b += dn;
                let mut b = a.fixed_view_mut::<3, 3>(0, 3);
                b += dmm;
                let mut b = a.fixed_view_mut::<3, 3>(3, 0);
                b += hr * dn;
                let mut b = a.fixed_view_mut::<3, 3>(3, 3);
                b += hr * dmm;
            }
        }
        let lu = kinks.then(|| a.lu());
        for j in 0..d.ncols() {
            let mut x_minus = SVector::<f64, 9>::zeros();
            for (b, blk) in [Block::Theta, Block::N, Block::M].into_iter().enumerate() {
                for c in 0..3 {
                    x_minus[3 * b + c] = d_minus[(blk.row() + c, j)];
                }
            }
            let dth = x_minus.fixed_rows::<3>(0).into_owned();
            let mut col = d.column_mut(j);
            let mut b_n = state::tangent_block(&col, Block::N);
            let mut b_m = state::tangent_block(&col, Block::M);
            for m in &maps {
                let dt_minus = m.d_minus * x_minus;
                match &m.plus {
                    None if m.ends => {
                        let (f, df) = (-m.tau * m.t_minus, -m.tau * dt_minus);
                        b_n -= df;
                        b_m -= f.cross_matrix() * m.rh_r * dth + m.rr_w.cross(&df);
                    }
                    Some((t_plus, dp)) => {
                        // The parts of δP that do not depend on w, and P's moment lever term.
                        let p = m.tau * (t_plus - m.t_minus);
                        let known = m.tau * (dp.fixed_columns::<3>(0) * dth - dt_minus);
                        b_n -= known;
                        b_m -= p.cross_matrix() * m.rh_r * dth + m.rr_w.cross(&known);
                    }
                    None => {}
                }
            }
            let (n_new, m_new) = match &lu {
                Some(lu) => {
                    let w =
                        lu.solve(&nalgebra::Vector6::new(b_n.x, b_n.y, b_n.z, b_m.x, b_m.y, b_m.z)).unwrap_or_default();
                    (Vector3::new(w[0], w[1], w[2]), Vector3::new(w[3], w[4], w[5]))
                }
                None => (b_n, b_m),
            };
            let (n0, m0) = (state::tangent_block(&col, Block::N), state::tangent_block(&col, Block::M));
            state::add_to_tangent_block(&mut col, Block::N, &(n_new - n0));
            state::add_to_tangent_block(&mut col, Block::M, &(m_new - m0));
        }
    }

    /// The external part of [`RodOde::apply_jump`]: point loads and the contact force.
    #[inline]
    fn apply_external_jump(&self, k: usize, y: &mut Y) {
        let jmp = self.loads.jump(k);
        let r = so3::quat_to_matrix(&state::q(y));
        let lam = self.load_factor;
        let mut f = lam * (jmp.force_global_n + r * jmp.force_local_n);
        let mo = lam * (jmp.moment_global_nm + r * jmp.moment_local_nm);
        if let Some(c) = jmp.contact {
            let contact = &self.loads.contacts()[c];
            f += contact.magnitude_n * contact.direction(&state::p(y)).0;
        }
        state::add_to_n(y, &(-f));
        state::add_to_m(y, &(-mo));
    }

    /// The jump at breakpoint `k` applied to the state and to its tangent columns, including
    /// the columns of the contact's σ and μ when [`RodOde::contact_columns`] names them.
    pub fn apply_jump_with_tangent<C: Dim, S>(
        &self,
        k: usize,
        y: &mut Y,
        d: &mut Matrix<f64, Const<{ state::TDIM }>, C, S>,
    ) where
        S: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
        let jmp = *self.loads.jump(k);
        let cols = jmp.contact.and_then(|c| self.contact_columns.get(c)).copied().unwrap_or_default();
        let s = self.loads.breakpoints()[k];
        let eps = 1e-9 * self.length_m;
        // Point loads at this breakpoint whose parameters have columns.
        let here = |i: &usize| self.loads.point_breakpoint(*i) == k;
        let points: Vec<(usize, PointColumns)> = (0..self.point_columns.len())
            .filter(here)
            .map(|i| (i, self.point_columns[i]))
            .filter(|(_, c)| c.sigma.is_some() || c.force.iter().any(Option::is_some))
            .collect();
        let sigma_columns: Vec<usize> =
            cols.sigma.into_iter().chain(points.iter().filter_map(|(_, c)| c.sigma)).collect();
        if !sigma_columns.is_empty() {
            let rate = self.tangent_rate(s, s - eps, y);
            for &j in &sigma_columns {
                let mut col = d.column_mut(j);
                col += rate;
            }
        }
        let before = (!self.loads.tendons().is_empty())
            .then(|| (*y, nalgebra::DMatrix::from_iterator(state::TDIM, d.ncols(), d.iter().copied())));
        let r = so3::quat_to_matrix(&state::q(y));
        let lam = self.load_factor;
        let follower = jmp.force_local_n != Vector3::zeros() || jmp.moment_local_nm != Vector3::zeros();
        let contact = jmp.contact.map(|c| {
            let contact = self.loads.contacts()[c];
            let (nu, dist) = contact.direction(&state::p(y));
            (contact, nu, dist)
        });
        for j in 0..d.ncols() {
            let mut col = d.column_mut(j);
            if follower {
                let dth = state::tangent_block(&col, Block::Theta);
                state::add_to_tangent_block(&mut col, Block::N, &(-lam * (r * dth.cross(&jmp.force_local_n))));
                state::add_to_tangent_block(&mut col, Block::M, &(-lam * (r * dth.cross(&jmp.moment_local_nm))));
            }
            if let Some((c, nu, dist)) = &contact {
                let dp = state::tangent_block(&col, Block::P);
                let dnu = c.direction_derivative(nu, *dist, &dp);
                state::add_to_tangent_block(&mut col, Block::N, &(-c.magnitude_n * dnu));
            }
        }
        if let (Some(j), Some((_, nu, _))) = (cols.magnitude, &contact) {
            let mut col = d.column_mut(j);
            state::add_to_tangent_block(&mut col, Block::N, &(-nu));
        }
        for (i, pc) in &points {
            let frame = self.loads.point_loads()[*i].frame;
            for (c, j) in pc.force.iter().enumerate() {
                if let Some(j) = j {
                    let e = Vector3::ith(c, 1.0);
                    let dir = match frame {
                        super::loads::Frame::Global => e,
                        super::loads::Frame::Local => r * e,
                    };
                    let mut col = d.column_mut(*j);
                    state::add_to_tangent_block(&mut col, Block::N, &(-lam * dir));
                }
            }
        }
        self.apply_jump(k, y);
        if let Some((y_minus, d_minus)) = &before {
            self.apply_tendon_jump_tangent(k, y_minus, y, d_minus, d);
        }
        if !sigma_columns.is_empty() {
            let rate = self.tangent_rate(s, s + eps, y);
            for &j in &sigma_columns {
                let mut col = d.column_mut(j);
                col -= rate;
            }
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
