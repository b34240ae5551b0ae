//! The tendons' jumps at breakpoints (T4 terminations, T7 kinks of docs/tendons.md) on the
//! state and on its tangent columns.

use nalgebra::{Const, Dim, Matrix, Matrix3, SVector, StorageMut, Vector3};

use super::{KINK_ITERATIONS, RodOde};
use crate::math::so3;
use crate::rod::state::{self, Block, Y};
use crate::rod::tendon;
use crate::rod::tension::Tensions;

impl RodOde<'_> {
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
    /// t_i⁺ depends on n⁺, m⁺: a fixed point, by iteration (contraction ≈ τ/(GA)). The
    /// tension is the carried τ_i(s) of a tendon with friction (`carried`, T10), else λτ_i.
    #[inline(never)]
    pub(super) fn apply_tendon_jump(&self, k: usize, y_minus: &Y, y: &mut Y, carried: &[f64]) {
        let s = self.loads.breakpoints()[k];
        let tens = self.stage_tensions(carried);
        let r = so3::quat_to_matrix(&state::q(y_minus));
        let [v, u, ..] = self.strains(&r, y_minus);
        for (i, t) in self.loads.tendons().iter().enumerate() {
            if self.loads.tendon_breakpoint(i) == k && t.tension_n > 0.0 {
                let (h, _, rr) = tendon::unit_tangent_b(t, s, &v, &u);
                let f = -tens.of(i, t).0 * (r * h);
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
                    let p = tens.of(i, t).0 * (r * (hp - hm));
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
        t: &crate::rod::tendon::Tendon,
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
    /// A termination adds δF = −λτ D⁻ x⁻ − δτ t⁻ and δL = hat(F) R hat(r) δθ + hat(R r) δF (x = (δθ, δn,
    /// δm), D from [`RodOde::tendon_tangent_map`]; δτ the column's carried tension, T10, else 0). A
    /// kink's δP = λτ (D⁺ x⁺ − D⁻ x⁻) + δτ (t⁺ − t⁻) depends on the columns after the jump: with
    /// w = (δn⁺, δm⁺), A w = b with
    /// A = I + Σ [λτ D⁺_n, λτ D⁺_m; hat(R r) λτ D⁺_n, hat(R r) λτ D⁺_m] (one 6 × 6 solve per jump).
    #[inline(never)]
    pub(super) fn apply_tendon_jump_tangent<C: Dim, S2>(
        &self,
        k: usize,
        (y_minus, y): (&Y, &Y),
        d_minus: &nalgebra::DMatrix<f64>,
        d: &mut Matrix<f64, Const<{ state::TDIM }>, C, S2>,
        ten: &Tensions,
    ) where
        S2: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
        let (maps, kinks) = self.tendon_maps(k, y_minus, y, ten.values());
        if maps.is_empty() {
            return;
        }
        let lu = kinks.then(|| kink_system(&maps).lu());
        for j in 0..d.ncols() {
            let mut x_minus = SVector::<f64, 9>::zeros();
            for (b, blk) in [Block::Theta, Block::N, Block::M].into_iter().enumerate() {
                for c in 0..3 {
                    x_minus[3 * b + c] = d_minus[(blk.row() + c, j)];
                }
            }
            let mut col = d.column_mut(j);
            let scale = self.tension_column == Some(j);
            let (b_n, b_m) = known_parts(
                &maps,
                (&x_minus, ten.column(j), scale),
                state::tangent_block(&col, Block::N),
                state::tangent_block(&col, Block::M),
            );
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

    /// The maps of the tendons that terminate at breakpoint `k`, or pass through a kink there
    /// (the external jump took `y_minus` to a different `y`), and whether there is a kink.
    fn tendon_maps(&self, k: usize, y_minus: &Y, y: &Y, carried: &[f64]) -> (Vec<TendonMap>, bool) {
        let s = self.loads.breakpoints()[k];
        let tens = self.stage_tensions(carried);
        let r = so3::quat_to_matrix(&state::q(y_minus));
        let tendons = self.loads.tendons();
        let through = |i: usize| self.loads.tendon_breakpoint(i) > k && tendons[i].tension_n > 0.0;
        let ending = |i: usize| self.loads.tendon_breakpoint(i) == k && tendons[i].tension_n > 0.0;
        let kinks = (0..state::DIM).any(|i| y[i].to_bits() != y_minus[i].to_bits()) && (0..tendons.len()).any(through);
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
            let (tau, slot) = tens.of(i, t);
            maps.push(TendonMap {
                tau,
                slot,
                t_minus,
                d_minus: dm,
                rr_w: r * rr,
                rh_r: r * rr.cross_matrix(),
                plus,
                ends: ending(i),
            });
        }
        (maps, kinks)
    }
}

/// One tendon at a jump ([`RodOde::apply_tendon_jump_tangent`]): λτ, t⁻, D⁻, R r, and for a
/// kink t⁺ and D⁺.
struct TendonMap {
    tau: f64,
    /// The slot of the carried tension (friction, T10).
    slot: Option<usize>,
    t_minus: Vector3<f64>,
    d_minus: nalgebra::SMatrix<f64, 3, 9>,
    rr_w: Vector3<f64>,
    rh_r: Matrix3<f64>,
    plus: Option<(Vector3<f64>, nalgebra::SMatrix<f64, 3, 9>)>,
    ends: bool,
}

/// A = I + Σ [λτ D⁺_n, λτ D⁺_m; hat(R r) λτ D⁺_n, hat(R r) λτ D⁺_m] over the kinks: the
/// system A w = b of the columns after the jump, w = (δn⁺, δm⁺).
fn kink_system(maps: &[TendonMap]) -> nalgebra::Matrix6<f64> {
    let mut a = nalgebra::Matrix6::<f64>::identity();
    for m in maps {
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
    a
}

/// The right-hand side b = (b_n, b_m) of one column: its (δn, δm) after the external jump,
/// `b_n`, `b_m`, less the terminations' δF, δL and the parts of the kinks' δP that do not
/// depend on w (and P's moment lever term), from the column before the jump `x_minus` =
/// (δθ, δn, δm), and its carried tensions `dtau` (T10; empty without friction). The tension
/// scale's column (`scale`, T13: φ = ln κ) has δτ_i = τ_i for every tendon: δF = F, δP = P.
fn known_parts(
    maps: &[TendonMap],
    (x_minus, dtau, scale): (&SVector<f64, 9>, &[f64], bool),
    mut b_n: Vector3<f64>,
    mut b_m: Vector3<f64>,
) -> (Vector3<f64>, Vector3<f64>) {
    let dth = x_minus.fixed_rows::<3>(0).into_owned();
    for m in maps {
        let dt_minus = m.d_minus * x_minus;
        let dtau_i = if scale { Some(m.tau) } else { m.slot.and_then(|k| dtau.get(k).copied()) };
        match &m.plus {
            None if m.ends => {
                let (f, mut df) = (-m.tau * m.t_minus, -m.tau * dt_minus);
                if let Some(dt) = dtau_i {
                    df -= dt * m.t_minus;
                }
                b_n -= df;
                b_m -= f.cross_matrix() * m.rh_r * dth + m.rr_w.cross(&df);
            }
            Some((t_plus, dp)) => {
                let p = m.tau * (t_plus - m.t_minus);
                let mut known = m.tau * (dp.fixed_columns::<3>(0) * dth - dt_minus);
                if let Some(dt) = dtau_i {
                    known += dt * (t_plus - m.t_minus);
                }
                b_n -= known;
                b_m -= p.cross_matrix() * m.rh_r * dth + m.rr_w.cross(&known);
            }
            None => {}
        }
    }
    (b_n, b_m)
}
