//! Rotations: hat map, XYZ Euler angles and unit quaternions. Knows nothing of rods.
//!
//! Quaternions are `Vector4` in the order `[w, x, y, z]` (scalar first), acting as
//! `R(q) v = q ⊗ (0, v) ⊗ q̄`.

use nalgebra::{Matrix3, Vector3, Vector4};

/// The hat map R³ → so(3): `hat(u) v = u × v`.
pub fn hat(u: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -u.z, u.y, u.z, 0.0, -u.x, -u.y, u.x, 0.0)
}

/// Rotation from XYZ Euler angles \[rad\]: `R = R_x(θx) R_y(θy) R_z(θz)` (intrinsic x, then y', then z'').
///
/// This is the θ0 parameterisation of the base orientation R0 in the paper's eq. (9).
pub fn euler_xyz_to_matrix(theta_rad: &Vector3<f64>) -> Matrix3<f64> {
    let (sx, cx) = theta_rad.x.sin_cos();
    let (sy, cy) = theta_rad.y.sin_cos();
    let (sz, cz) = theta_rad.z.sin_cos();
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cx, -sx, 0.0, sx, cx);
    let ry = Matrix3::new(cy, 0.0, sy, 0.0, 1.0, 0.0, -sy, 0.0, cy);
    let rz = Matrix3::new(cz, -sz, 0.0, sz, cz, 0.0, 0.0, 0.0, 1.0);
    rx * ry * rz
}

/// Inverse of [`euler_xyz_to_matrix`], with θy in [−π/2, π/2].
pub fn matrix_to_euler_xyz(r: &Matrix3<f64>) -> Vector3<f64> {
    // R[0,2] = sin θy; R[1,2] = −sin θx cos θy; R[2,2] = cos θx cos θy;
    // R[0,1] = −cos θy sin θz; R[0,0] = cos θy cos θz.
    let sy = r[(0, 2)].clamp(-1.0, 1.0);
    let ty = sy.asin();
    if sy.abs() < 1.0 - 1e-12 {
        Vector3::new((-r[(1, 2)]).atan2(r[(2, 2)]), ty, (-r[(0, 1)]).atan2(r[(0, 0)]))
    } else {
        // Gimbal lock: put the whole rotation about the common axis into θx.
        Vector3::new(r[(2, 1)].atan2(r[(1, 1)]), ty, 0.0)
    }
}

/// Rotation matrix of a unit quaternion `[w, x, y, z]`.
///
/// ```text
///     | 1−2(y²+z²)   2(xy−wz)    2(xz+wy)  |
/// R = | 2(xy+wz)     1−2(x²+z²)  2(yz−wx)  |
///     | 2(xz−wy)     2(yz+wx)    1−2(x²+y²)|
/// ```
#[inline]
pub fn quat_to_matrix(q: &Vector4<f64>) -> Matrix3<f64> {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    Matrix3::new(
        1.0 - 2.0 * (y * y + z * z),
        2.0 * (x * y - w * z),
        2.0 * (x * z + w * y),
        2.0 * (x * y + w * z),
        1.0 - 2.0 * (x * x + z * z),
        2.0 * (y * z - w * x),
        2.0 * (x * z - w * y),
        2.0 * (y * z + w * x),
        1.0 - 2.0 * (x * x + y * y),
    )
}

/// Directional derivative of [`quat_to_matrix`] at `q` along `dq`.
#[inline]
pub fn quat_to_matrix_derivative(q: &Vector4<f64>, dq: &Vector4<f64>) -> Matrix3<f64> {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    let (dw, dx, dy, dz) = (dq[0], dq[1], dq[2], dq[3]);
    Matrix3::new(
        -4.0 * (y * dy + z * dz),
        2.0 * (x * dy + y * dx - w * dz - z * dw),
        2.0 * (x * dz + z * dx + w * dy + y * dw),
        2.0 * (x * dy + y * dx + w * dz + z * dw),
        -4.0 * (x * dx + z * dz),
        2.0 * (y * dz + z * dy - w * dx - x * dw),
        2.0 * (x * dz + z * dx - w * dy - y * dw),
        2.0 * (y * dz + z * dy + w * dx + x * dw),
        -4.0 * (x * dx + y * dy),
    )
}

/// `½ q ⊗ (0, u)`: the quaternion form of `R' = R û` (paper eq. 2) for body-frame rate `u`.
#[inline]
pub fn quat_rate(q: &Vector4<f64>, u: &Vector3<f64>) -> Vector4<f64> {
    let (w, x, y, z) = (q[0], q[1], q[2], q[3]);
    0.5 * Vector4::new(
        -x * u.x - y * u.y - z * u.z,
        w * u.x + y * u.z - z * u.y,
        w * u.y + z * u.x - x * u.z,
        w * u.z + x * u.y - y * u.x,
    )
}

/// Unit quaternion of a rotation matrix (Shepperd's method; `w ≥ 0`).
pub fn matrix_to_quat(r: &Matrix3<f64>) -> Vector4<f64> {
    let t = r.trace();
    let q = if t > 0.0 {
        let s = 2.0 * (t + 1.0).sqrt();
        Vector4::new(0.25 * s, (r[(2, 1)] - r[(1, 2)]) / s, (r[(0, 2)] - r[(2, 0)]) / s, (r[(1, 0)] - r[(0, 1)]) / s)
    } else if r[(0, 0)] > r[(1, 1)] && r[(0, 0)] > r[(2, 2)] {
        let s = 2.0 * (1.0 + r[(0, 0)] - r[(1, 1)] - r[(2, 2)]).sqrt();
        Vector4::new((r[(2, 1)] - r[(1, 2)]) / s, 0.25 * s, (r[(0, 1)] + r[(1, 0)]) / s, (r[(0, 2)] + r[(2, 0)]) / s)
    } else if r[(1, 1)] > r[(2, 2)] {
        let s = 2.0 * (1.0 + r[(1, 1)] - r[(0, 0)] - r[(2, 2)]).sqrt();
        Vector4::new((r[(0, 2)] - r[(2, 0)]) / s, (r[(0, 1)] + r[(1, 0)]) / s, 0.25 * s, (r[(1, 2)] + r[(2, 1)]) / s)
    } else {
        let s = 2.0 * (1.0 + r[(2, 2)] - r[(0, 0)] - r[(1, 1)]).sqrt();
        Vector4::new((r[(1, 0)] - r[(0, 1)]) / s, (r[(0, 2)] + r[(2, 0)]) / s, (r[(1, 2)] + r[(2, 1)]) / s, 0.25 * s)
    };
    let q = q / q.norm();
    if q[0] < 0.0 { -q } else { q }
}

/// Largest entry of |RᵀR − I|: the distance of `r` from SO(3) used in tests and checks.
pub fn orthonormality_error(r: &Matrix3<f64>) -> f64 {
    (r.transpose() * r - Matrix3::identity()).abs().max()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_round_trip() {
        let th = Vector3::new(0.3, -0.7, 1.9);
        let r = euler_xyz_to_matrix(&th);
        assert!(orthonormality_error(&r) < 1e-15);
        assert!((matrix_to_euler_xyz(&r) - th).norm() < 1e-14);
    }

    #[test]
    fn quaternion_matches_matrix_and_rate() {
        let r = euler_xyz_to_matrix(&Vector3::new(0.4, 0.2, -2.5));
        let q = matrix_to_quat(&r);
        assert!((quat_to_matrix(&q) - r).abs().max() < 1e-15);
        // d/ds R(q(s)) = R û when q' = ½ q ⊗ (0, u).
        let u = Vector3::new(0.3, -1.1, 0.7);
        let dr = quat_to_matrix_derivative(&q, &quat_rate(&q, &u));
        assert!((dr - r * hat(&u)).abs().max() < 1e-14);
    }

    #[test]
    fn matrix_derivative_matches_central_difference() {
        let q = Vector4::new(0.5, -0.3, 0.7, 0.1);
        let dq = Vector4::new(0.2, 0.1, -0.4, 0.9);
        let h = 1e-6;
        let fd = (quat_to_matrix(&(q + h * dq)) - quat_to_matrix(&(q - h * dq))) / (2.0 * h);
        assert!((fd - quat_to_matrix_derivative(&q, &dq)).abs().max() < 1e-9);
    }
}
