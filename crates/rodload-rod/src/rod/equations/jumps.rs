//! The jumps at breakpoints (eq. 3 across a point load or contact: n⁺ = n⁻ − λ (F_g + R F_l),
//! m likewise) on the state and on its tangent columns, the σ columns' ∂y(σ⁺)/∂σ included;
//! the tendons' part is in `tendon_jumps`.

use nalgebra::{Const, Dim, Matrix, StorageMut, Vector3};

use super::{ContactColumns, PointColumns, RodOde};
use crate::math::so3;
use crate::rod::loads::Jump;
use crate::rod::state::{self, Block, Y};
use crate::rod::tension::Tensions;

impl RodOde<'_> {
    /// Apply the jump at breakpoint `k` (point loads and contact force, and on a rod with
    /// tendons their terminations and kinks, T4 and T7 of docs/tendons.md, with the carried
    /// tensions `ten` of those with friction, T10) to the state.
    #[inline]
    pub fn apply_jump(&self, k: usize, y: &mut Y, ten: &Tensions) {
        if self.loads.tendons().is_empty() {
            self.apply_external_jump(k, y);
        } else {
            let y_minus = *y;
            self.apply_external_jump(k, y);
            self.apply_tendon_jump(k, &y_minus, y, ten.values());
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
    /// the columns of the contact's σ and μ when [`RodOde::contact_columns`] names them; with
    /// friction (T10) the columns' tensions `ten` too (∂τ(σ⁺)/∂σ = τ'(σ⁻) − τ'(σ⁺)).
    pub fn apply_jump_with_tangent<C: Dim, S>(
        &self,
        k: usize,
        y: &mut Y,
        d: &mut Matrix<f64, Const<{ state::TDIM }>, C, S>,
        ten: &mut Tensions,
    ) where
        S: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
        let jmp = *self.loads.jump(k);
        let cols = jmp.contact.and_then(|c| self.contact_columns.get(c)).copied().unwrap_or_default();
        let s = self.loads.breakpoints()[k];
        let eps = 1e-9 * self.length_m;
        let points = self.point_columns_at(k);
        let sigma_columns: Vec<usize> =
            cols.sigma.into_iter().chain(points.iter().filter_map(|(_, c)| c.sigma)).collect();
        if !sigma_columns.is_empty() {
            let (rate, trate) = self.tangent_rate_with(s, s - eps, y, ten);
            for &j in &sigma_columns {
                let mut col = d.column_mut(j);
                col += rate;
                for (c, r) in ten.column_mut(j).iter_mut().zip(trate) {
                    *c += r;
                }
            }
        }
        let before = (!self.loads.tendons().is_empty())
            .then(|| (*y, nalgebra::DMatrix::from_iterator(state::TDIM, d.ncols(), d.iter().copied())));
        self.add_external_jump_tangent(&jmp, cols, &points, y, d);
        self.apply_jump(k, y, ten);
        if let Some((y_minus, d_minus)) = &before {
            self.apply_tendon_jump_tangent(k, (y_minus, y), d_minus, d, ten);
        }
        if !sigma_columns.is_empty() {
            let (rate, trate) = self.tangent_rate_with(s, s + eps, y, ten);
            for &j in &sigma_columns {
                let mut col = d.column_mut(j);
                col -= rate;
                for (c, r) in ten.column_mut(j).iter_mut().zip(trate) {
                    *c -= r;
                }
            }
        }
    }

    /// The point loads at breakpoint `k` whose parameters have tangent columns.
    fn point_columns_at(&self, k: usize) -> Vec<(usize, PointColumns)> {
        let here = |i: &usize| self.loads.point_breakpoint(*i) == k;
        (0..self.point_columns.len())
            .filter(here)
            .map(|i| (i, self.point_columns[i]))
            .filter(|(_, c)| c.sigma.is_some() || c.force.iter().any(Option::is_some) || c.along.is_some())
            .collect()
    }

    /// The external jump `jmp` linearised at the state `y` before it, added to the columns `d`:
    /// the follower loads' δn⁺ = δn⁻ − λ R (δθ × F_l) (m likewise), the contact's
    /// −μ ∂ν/∂p δp and its magnitude's column −ν (`cols`), and the point forces' components'
    /// columns −λ e (R e for a follower), a directed force's magnitude column −λ d.
    fn add_external_jump_tangent<C: Dim, S>(
        &self,
        jmp: &Jump,
        cols: ContactColumns,
        points: &[(usize, PointColumns)],
        y: &Y,
        d: &mut Matrix<f64, Const<{ state::TDIM }>, C, S>,
    ) where
        S: StorageMut<f64, Const<{ state::TDIM }>, C>,
    {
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
        for (i, pc) in points {
            let frame = self.loads.point_loads()[*i].frame;
            let world = |e: Vector3<f64>| match frame {
                crate::rod::loads::Frame::Global => e,
                crate::rod::loads::Frame::Local => r * e,
            };
            for (c, j) in pc.force.iter().enumerate() {
                if let Some(j) = j {
                    let mut col = d.column_mut(*j);
                    state::add_to_tangent_block(&mut col, Block::N, &(-lam * world(Vector3::ith(c, 1.0))));
                }
            }
            if let Some((j, dir)) = pc.along {
                let mut col = d.column_mut(j);
                state::add_to_tangent_block(&mut col, Block::N, &(-lam * world(dir)));
            }
        }
    }
}
