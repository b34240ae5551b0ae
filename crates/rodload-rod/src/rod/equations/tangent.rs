//! The tangent (variational) equations of [`RodOde`] between breakpoints: δy' per column,
//! the Fourier coefficients' sources and the blocks of the linearised right-hand side.

use nalgebra::{Const, Dim, Matrix, Matrix3, Storage, StorageMut, Vector3};

use super::{BLOCKS_MIN_COLUMNS, Kinematics, LineForce, MAX_FOURIER_ORDER, RodOde, StageLoads, TangentBlocks};
use crate::rod::state::{self, Block, Y};

impl RodOde<'_> {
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
    /// (as written by [`crate::rod::loads::FourierSeries::basis`]; read only when the series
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
}
