//! The rod state `{p, R, n, m}` at one arc length and its packed ODE vector `y ∈ R¹³`.
//!
//! R is carried as a unit quaternion `q` (4 numbers instead of 9). The integrators
//! renormalise `q` after every step ([`normalize`]), so `R(q)` is orthonormal to machine
//! precision everywhere along the rod. This file is the only code that knows the layout of `y`:
//!
//! ```text
//! y = [ p (0..3) | q = (w, x, y, z) (3..7) | n (7..10) | m (10..13) ]
//! ```

use nalgebra::{Matrix3, SVector, Vector3, Vector4};

use crate::math::so3;

/// Length of the packed state vector.
pub const DIM: usize = 13;
/// Packed state vector.
pub type Y = SVector<f64, DIM>;

const P: usize = 0;
const Q: usize = 3;
const N: usize = 7;
const M: usize = 10;

/// Position p \[m\] (global frame).
#[inline]
pub fn p(y: &Y) -> Vector3<f64> {
    y.fixed_rows::<3>(P).into_owned()
}
/// Orientation quaternion q (unit length after each step).
#[inline]
pub fn q(y: &Y) -> Vector4<f64> {
    y.fixed_rows::<4>(Q).into_owned()
}
/// Internal force n \[N\] (global frame).
#[inline]
pub fn n(y: &Y) -> Vector3<f64> {
    y.fixed_rows::<3>(N).into_owned()
}
/// Internal moment m [N·m] (global frame).
#[inline]
pub fn m(y: &Y) -> Vector3<f64> {
    y.fixed_rows::<3>(M).into_owned()
}

/// Length of a tangent vector `δy = (δp, δθ, δn, δm)`, where `δR = R hat(δθ)` is a body-frame
/// rotation perturbation (12 numbers: the quaternion's norm constraint has no tangent).
///
/// ```text
/// δy = [ δp (0..3) | δθ (3..6) | δn (6..9) | δm (9..12) ]
/// ```
pub const TDIM: usize = 12;

/// The three-vector blocks of a tangent vector.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Block {
    /// Position perturbation δp \[m\].
    P,
    /// Body-frame rotation perturbation δθ \[rad\].
    Theta,
    /// Internal force perturbation δn \[N\].
    N,
    /// Internal moment perturbation δm [N·m].
    M,
}

impl Block {
    /// First row of the block in a tangent vector.
    #[inline]
    pub const fn row(self) -> usize {
        match self {
            Block::P => 0,
            Block::Theta => 3,
            Block::N => 6,
            Block::M => 9,
        }
    }
}

/// One block of a tangent column.
#[inline]
pub fn tangent_block<S: nalgebra::Storage<f64, nalgebra::Const<TDIM>, nalgebra::Const<1>>>(
    col: &nalgebra::Matrix<f64, nalgebra::Const<TDIM>, nalgebra::Const<1>, S>,
    block: Block,
) -> Vector3<f64> {
    let i = block.row();
    Vector3::new(col[i], col[i + 1], col[i + 2])
}

/// Add `delta` to one block of a tangent column.
#[inline]
pub fn add_to_tangent_block<S: nalgebra::StorageMut<f64, nalgebra::Const<TDIM>, nalgebra::Const<1>>>(
    col: &mut nalgebra::Matrix<f64, nalgebra::Const<TDIM>, nalgebra::Const<1>, S>,
    block: Block,
    delta: &Vector3<f64>,
) {
    let i = block.row();
    col[i] += delta.x;
    col[i + 1] += delta.y;
    col[i + 2] += delta.z;
}

/// Write all four blocks of a tangent column.
#[inline]
pub fn set_tangent_blocks<S: nalgebra::StorageMut<f64, nalgebra::Const<TDIM>, nalgebra::Const<1>>>(
    col: &mut nalgebra::Matrix<f64, nalgebra::Const<TDIM>, nalgebra::Const<1>, S>,
    dp: &Vector3<f64>,
    dtheta: &Vector3<f64>,
    dn: &Vector3<f64>,
    dm: &Vector3<f64>,
) {
    for (k, v) in [dp, dtheta, dn, dm].into_iter().enumerate() {
        col[3 * k] = v.x;
        col[3 * k + 1] = v.y;
        col[3 * k + 2] = v.z;
    }
}

/// Pack the four blocks (`q` as given) into `y`.
#[inline]
pub fn pack(p: &Vector3<f64>, q: &Vector4<f64>, n: &Vector3<f64>, m: &Vector3<f64>) -> Y {
    let mut y = Y::zeros();
    set_blocks(&mut y, p, q, n, m);
    y
}

/// Write the four blocks into a `y`-shaped column.
#[inline]
pub fn set_blocks(y: &mut Y, p: &Vector3<f64>, q: &Vector4<f64>, n: &Vector3<f64>, m: &Vector3<f64>) {
    y.fixed_rows_mut::<3>(P).copy_from(p);
    y.fixed_rows_mut::<4>(Q).copy_from(q);
    y.fixed_rows_mut::<3>(N).copy_from(n);
    y.fixed_rows_mut::<3>(M).copy_from(m);
}

/// Add `delta` to the internal force block (used by point-load jumps).
#[inline]
pub fn add_to_n(y: &mut Y, delta: &Vector3<f64>) {
    let mut b = y.fixed_rows_mut::<3>(N);
    b += delta;
}

/// Add `delta` to the internal moment block.
#[inline]
pub fn add_to_m(y: &mut Y, delta: &Vector3<f64>) {
    let mut b = y.fixed_rows_mut::<3>(M);
    b += delta;
}

/// Renormalise the quaternion block of `y`.
#[inline]
pub fn normalize(y: &mut Y) {
    let mut b = y.fixed_rows_mut::<4>(Q);
    let inv = 1.0 / b.norm();
    b *= inv;
}

/// The unpacked state at one arc length, for output and for users of the solver.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RodState {
    /// Arc length s \[m\].
    pub s_m: f64,
    /// Centreline position p \[m\], global frame.
    pub p_m: Vector3<f64>,
    /// Material frame R (columns: local x, y, z axes in the global frame).
    pub r: Matrix3<f64>,
    /// Internal force n \[N\], global frame.
    pub n_n: Vector3<f64>,
    /// Internal moment m [N·m], global frame.
    pub m_nm: Vector3<f64>,
}

impl RodState {
    /// Unpack `y` at arc length `s`.
    pub fn from_y(s_m: f64, y: &Y) -> Self {
        Self { s_m, p_m: p(y), r: so3::quat_to_matrix(&q(y)), n_n: n(y), m_nm: m(y) }
    }
}
