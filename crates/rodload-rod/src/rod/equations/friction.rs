//! The tendons' capstan friction (T10–T12 of docs/tendons.md) in [`RodOde`]: the tensions
//! carried beside the state, their rates and their tangent columns.

use nalgebra::{Const, Dim, Matrix, SVector, Storage, StorageMut, Vector3};

use super::{Kinematics, LineForce, MAX_FOURIER_ORDER, RodOde, TendonStage};
use crate::rod::state::{self, Block, Y};
use crate::rod::tendon::{self, MAX_TENDONS};
use crate::rod::tension::Tensions;

impl RodOde<'_> {
    /// The tensions carried from the base (T10): λ τ_i(0) of each tendon with friction, with
    /// `columns` tangent columns (δτ(0) = 0); empty when no tendon has friction.
    pub fn initial_tensions(&self, columns: usize) -> Tensions {
        let slots = self.loads.friction_slots();
        if slots.is_empty() {
            return Tensions::default();
        }
        let mut values = [0.0; MAX_TENDONS];
        let mut n = 0;
        for (t, slot) in self.loads.tendons().iter().zip(slots) {
            if let Some(k) = slot {
                values[*k] = self.load_factor * t.tension_n;
                n = n.max(k + 1);
            }
        }
        Tensions::new(&values[..n], columns)
    }

    /// The tensions' part of a local error estimate: Σ (e_k / (atol F + rtol max|τ_k|))², F
    /// the force scale of [`RodOde::error_norm`].
    pub fn tension_error(&self, err: &Tensions, t0: &Tensions, t1: &Tensions, rtol: f64, atol: f64) -> f64 {
        let mut sum = 0.0;
        for ((e, a), b) in err.values().iter().zip(t0.values()).zip(t1.values()) {
            let sc = atol * self.force_scale_n + rtol * a.abs().max(b.abs());
            sum += (e / sc) * (e / sc);
        }
        sum
    }

    /// [`RodOde::derivative_with`] with the carried tensions `ten` (T10), their rates in `dten`.
    pub fn derivative_with_tensions(
        &self,
        lf: &LineForce,
        y: &Y,
        ten: &Tensions,
        dy: &mut Y,
        dten: &mut Tensions,
    ) -> Kinematics {
        match lf.tendon_at {
            Some(at) => self.derivative_with_tendon_stage(at, lf, y, ten.values(), dy, Some(dten)).0,
            None => {
                dten.clear();
                self.derivative_with(lf, y, dy)
            }
        }
    }

    /// [`RodOde::tangent_rate`] with the carried tensions `ten` (T10), and their rates τ_k'.
    pub fn tangent_rate_with(
        &self,
        s: f64,
        s_mid: f64,
        y: &Y,
        ten: &Tensions,
    ) -> (SVector<f64, { state::TDIM }>, [f64; MAX_TENDONS]) {
        if ten.is_empty() {
            return (self.tangent_rate(s, s_mid, y), [0.0; MAX_TENDONS]);
        }
        let mut dy = Y::zeros();
        let mut dten = Tensions::new(ten.values(), 0);
        let kin = self.derivative_with_tensions(&self.loads.line_force(s, s_mid), y, ten, &mut dy, &mut dten);
        let mut out = SVector::<f64, { state::TDIM }>::zeros();
        state::set_tangent_blocks(&mut out, &kin.p_s, &kin.u, &state::n(&dy), &state::m(&dy));
        let mut rates = [0.0; MAX_TENDONS];
        rates[..dten.len()].copy_from_slice(dten.values());
        (out, rates)
    }

    /// [`RodOde::add_tendon_tangents_at`] with friction (T12): per column, with x = (δθ, Rᵀδn,
    /// Rᵀδm) and its tensions δτ, (δf_T, δl_T) = J_x x + J_τ δτ enter δn', δm' as without
    /// friction, and δτ' = G_x x + G_τ δτ; the Fourier coefficients' columns get J_e, G_e.
    pub(super) fn add_friction_tangents<C: Dim, S1, S2>(
        &self,
        stage: &TendonStage,
        phi: &[f64],
        kin: &Kinematics,
        (d, ten): (&Matrix<f64, Const<{ state::TDIM }>, C, S1>, &Tensions),
        (dd, dten): (&mut Matrix<f64, Const<{ state::TDIM }>, C, S2>, &mut Tensions),
    ) where
        S1: Storage<f64, Const<{ state::TDIM }>, C>,
        S2: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
        let TendonStage { at, st, f_dead_b, solved, carried } = stage;
        let tens = self.stage_tensions(carried);
        let fj = tendon::friction_jacobian(self.loads.tendons(), &tens, *at, st, f_dead_b, solved);
        let (force_b, moment_b) = (solved.loads.force_b, solved.loads.moment_b);
        let nf = ten.len();
        for j in 0..d.ncols() {
            let col = d.column(j);
            let dth = state::tangent_block(&col, Block::Theta);
            let mut x = SVector::<f64, 9>::zeros();
            x.fixed_rows_mut::<3>(0).copy_from(&dth);
            x.fixed_rows_mut::<3>(3).copy_from(&kin.r.tr_mul(&state::tangent_block(&col, Block::N)));
            x.fixed_rows_mut::<3>(6).copy_from(&kin.r.tr_mul(&state::tangent_block(&col, Block::M)));
            let dtau = ten.column(j);
            let mut dl = fj.x * x;
            let mut rates = fj.gx * x;
            for (k, dt) in dtau.iter().enumerate() {
                dl += fj.tau.column(k) * *dt;
                rates += fj.gt.column(k) * *dt;
            }
            let df_b = Vector3::new(dl[0], dl[1], dl[2]);
            let dl_b = Vector3::new(dl[3], dl[4], dl[5]);
            let mut out = dd.column_mut(j);
            state::add_to_tangent_block(&mut out, Block::N, &(-(kin.r * (dth.cross(&force_b) + df_b))));
            state::add_to_tangent_block(&mut out, Block::M, &(-(kin.r * (dth.cross(&moment_b) + dl_b))));
            dten.column_mut(j).copy_from_slice(&rates.as_slice()[..nf]);
        }
        let (Some(first), Some(series)) = (self.series_columns, self.loads.series()) else { return };
        let mut own = [0.0; 2 * MAX_FOURIER_ORDER + 1];
        let phi = if phi.is_empty() {
            series.basis(at.0, &mut own);
            &own[..]
        } else {
            phi
        };
        for dir in 0..2 {
            // ∂(n', m')_T/∂a = −R J_e λ e_dir φ(s), ∂τ'/∂a = G_e λ e_dir φ(s).
            let de = fj.e.column(dir) * self.load_factor;
            let dg = fj.ge.column(dir) * self.load_factor;
            let tn = -(kin.r * Vector3::new(de[0], de[1], de[2]));
            let tm = -(kin.r * Vector3::new(de[3], de[4], de[5]));
            for (b, p) in phi[..2 * series.order + 1].iter().enumerate() {
                let j = first + series.coefficient_index(dir, b);
                let mut out = dd.column_mut(j);
                state::add_to_tangent_block(&mut out, Block::N, &(*p * tn));
                state::add_to_tangent_block(&mut out, Block::M, &(*p * tm));
                for (r, g) in dten.column_mut(j).iter_mut().zip(dg.iter()) {
                    *r += *p * g;
                }
            }
        }
    }
}
