//! The camera model: a pinhole with OpenCV's distortion (k1, k2, p1, p2, k3) and the pose
//! `x_cam = R x_world + t`, in OpenCV's conventions (camera x right, y down, z forward; pixel
//! (0, 0) is the *centre* of the top-left pixel, so pixel (u, v) covers [u − ½, u + ½] ×
//! [v − ½, v + ½]).
//!
//! World → pixel:
//!
//! ```text
//! X = R x + t;  (x', y') = (X/Z, Y/Z);  r² = x'² + y'²
//! x'' = x' (1 + k1 r² + k2 r⁴ + k3 r⁶) + 2 p1 x' y' + p2 (r² + 2 x'²)
//! y'' = y' (1 + k1 r² + k2 r⁴ + k3 r⁶) + p1 (r² + 2 y'²) + 2 p2 x' y'
//! u = fx x'' + cx;  v = fy y'' + cy
//! ```
//!
//! The inverse of the distortion has no closed form in general: [`Camera::undistort`] solves it
//! by Newton's method on the 2×2 system with the exact Jacobian, started from the distorted point.

use nalgebra::{Matrix2, Matrix3, Vector2, Vector3};

use crate::error::CameraError;

/// OpenCV's five distortion coefficients.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    /// Radial r².
    pub k1: f64,
    /// Radial r⁴.
    pub k2: f64,
    /// Tangential (decentring), y.
    pub p1: f64,
    /// Tangential (decentring), x.
    pub p2: f64,
    /// Radial r⁶.
    pub k3: f64,
}

impl Distortion {
    /// From OpenCV's order `[k1, k2, p1, p2, k3]`.
    pub fn from_array(a: [f64; 5]) -> Self {
        Self { k1: a[0], k2: a[1], p1: a[2], p2: a[3], k3: a[4] }
    }

    /// OpenCV's order `[k1, k2, p1, p2, k3]`.
    pub fn to_array(self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// Normalised undistorted (x', y') → normalised distorted (x'', y'').
    pub fn apply(&self, p: Vector2<f64>) -> Vector2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        Vector2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// The Jacobian of [`Distortion::apply`] at `p`.
    pub fn jacobian(&self, p: Vector2<f64>) -> Matrix2<f64> {
        let (x, y) = (p.x, p.y);
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        // d radial / d r²
        let dradial = self.k1 + r2 * (2.0 * self.k2 + 3.0 * r2 * self.k3);
        let (drx, dry) = (2.0 * x * dradial, 2.0 * y * dradial);
        Matrix2::new(
            radial + x * drx + 2.0 * self.p1 * y + 6.0 * self.p2 * x,
            x * dry + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            y * drx + 2.0 * self.p1 * x + 2.0 * self.p2 * y,
            radial + y * dry + 6.0 * self.p1 * y + 2.0 * self.p2 * x,
        )
    }

    /// Whether every coefficient is zero.
    pub fn is_zero(&self) -> bool {
        self.to_array().iter().all(|c| *c == 0.0)
    }

    /// The inverse of [`Distortion::apply`]: the undistorted normalised point whose distortion
    /// is `d`, by Newton's method (exact Jacobian, at most 50 steps, stop at a step below
    /// 1e-15). None when it does not converge (a point beyond the fold of a strong distortion).
    pub fn invert(&self, d: Vector2<f64>) -> Option<Vector2<f64>> {
        if self.is_zero() {
            return Some(d);
        }
        let mut p = d;
        for _ in 0..50 {
            let r = self.apply(p) - d;
            let step = self.jacobian(p).lu().solve(&r)?;
            p -= step;
            if !(p.x.is_finite() && p.y.is_finite()) {
                return None;
            }
            if step.norm() <= 1e-15 * (1.0 + p.norm()) {
                return Some(p);
            }
        }
        ((self.apply(p) - d).norm() <= 1e-12).then_some(p)
    }
}

/// A calibrated camera: intrinsics, distortion and pose (world → camera).
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    /// Width and height of the image \[px\].
    pub image_size_px: [u32; 2],
    /// fx, fy \[px\].
    pub focal_px: [f64; 2],
    /// cx, cy \[px\] (the centre of the top-left pixel is (0, 0)).
    pub principal_point_px: [f64; 2],
    /// OpenCV's k1, k2, p1, p2, k3.
    pub distortion: Distortion,
    /// R: world → camera, orthonormal with determinant +1.
    pub rotation: Matrix3<f64>,
    /// t \[m\]: `x_cam = R x_world + t`.
    pub translation_m: Vector3<f64>,
}

/// A ray in the world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// The camera centre \[m\].
    pub origin_m: Vector3<f64>,
    /// Unit direction.
    pub direction: Vector3<f64>,
}

/// A plane in the world frame: the points x with `normal · (x − point_m) = 0`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// A point on it \[m\].
    pub point_m: Vector3<f64>,
    /// Unit normal.
    pub normal: Vector3<f64>,
}

impl Ray {
    /// Where the ray meets the plane, in front of the camera; None if it runs parallel to it
    /// (|cos| < 1e-9) or meets it behind the camera.
    pub fn intersect(&self, plane: &Plane) -> Option<Vector3<f64>> {
        let den = plane.normal.dot(&self.direction);
        if den.abs() < 1e-9 {
            return None;
        }
        let lambda = plane.normal.dot(&(plane.point_m - self.origin_m)) / den;
        (lambda > 0.0).then(|| self.origin_m + lambda * self.direction)
    }
}

/// Tolerance of the orthonormality check of R: max |RᵀR − I| (a rotation written with 9
/// significant digits passes; one a degree off does not).
pub const ORTHONORMAL_TOLERANCE: f64 = 1e-6;

/// A camera file's invalid `key` (named `camera.{key}`).
fn invalid(key: &str, value: String, reason: &str) -> CameraError {
    CameraError::Invalid { key: format!("camera.{key}"), value, reason: reason.into() }
}

impl Camera {
    /// Check every field (sizes, finiteness, R orthonormal with det +1); `key` names the
    /// file's keys in the errors (`camera.focal_px`, …).
    pub fn validate(&self) -> Result<(), CameraError> {
        self.validate_intrinsics()?;
        self.validate_pose()?;
        self.validate_distortion_inverse()
    }

    /// The image size, focal lengths and principal point, and finite distortion coefficients.
    fn validate_intrinsics(&self) -> Result<(), CameraError> {
        let [w, h] = self.image_size_px;
        if !(1..=100_000).contains(&w) || !(1..=100_000).contains(&h) {
            return Err(invalid(
                "image_size_px",
                format!("{:?}", self.image_size_px),
                "width and height must be 1-100000 px",
            ));
        }
        if !self.focal_px.iter().all(|f| f.is_finite() && *f > 0.0) {
            return Err(invalid(
                "focal_px",
                format!("{:?}", self.focal_px),
                "fx and fy must be finite and positive [px]",
            ));
        }
        let [cx, cy] = self.principal_point_px;
        if !(cx.is_finite() && cy.is_finite()) {
            return Err(invalid("principal_point_px", format!("{:?}", self.principal_point_px), "must be finite [px]"));
        }
        if !(-0.5..=f64::from(w) - 0.5).contains(&cx) || !(-0.5..=f64::from(h) - 0.5).contains(&cy) {
            return Err(invalid(
                "principal_point_px",
                format!("{:?}", self.principal_point_px),
                "must lie in the image (pixel centres run 0 … width − 1, 0 … height − 1)",
            ));
        }
        let d = self.distortion.to_array();
        if !d.iter().all(|c| c.is_finite()) {
            return Err(invalid("distortion", format!("{d:?}"), "k1, k2, p1, p2, k3 must be finite"));
        }
        Ok(())
    }

    /// R finite, orthonormal with det +1, and t finite.
    fn validate_pose(&self) -> Result<(), CameraError> {
        let r = &self.rotation;
        if !r.iter().all(|c| c.is_finite()) {
            return Err(invalid("rotation", format!("{:?}", rows(r)), "every entry must be finite"));
        }
        let off = (r.transpose() * r - Matrix3::identity()).abs().max();
        if off > ORTHONORMAL_TOLERANCE {
            return Err(invalid(
                "rotation",
                format!("{:?}", rows(r)),
                &format!(
                    "R is not orthonormal (max |RᵀR − I| = {off:.2e} > {ORTHONORMAL_TOLERANCE:.0e}): give R world → camera \
                     with unit, mutually orthogonal rows (from OpenCV's rvec use cv::Rodrigues)"
                ),
            ));
        }
        if r.determinant() < 0.0 {
            return Err(invalid(
                "rotation",
                format!("{:?}", rows(r)),
                "det R = −1 (a reflection): flip the sign of one row",
            ));
        }
        if !self.translation_m.iter().all(|c| c.is_finite()) {
            return Err(invalid("translation_m", format!("{:?}", self.translation_m.as_slice()), "must be finite [m]"));
        }
        Ok(())
    }

    /// The distortion is one-to-one over the image: the image corners undistort and distort
    /// back, on the lens's own branch.
    fn validate_distortion_inverse(&self) -> Result<(), CameraError> {
        let [w, h] = self.image_size_px;
        let [cx, cy] = self.principal_point_px;
        let d = self.distortion.to_array();
        let (wf, hf) = (f64::from(w) - 0.5, f64::from(h) - 0.5);
        for (u, v) in [(-0.5, -0.5), (wf, -0.5), (-0.5, hf), (wf, hf), (wf, cy), (cx, hf)] {
            let px = Vector2::new(u, v);
            // A root exists, and the radial part d(r (1 + k1 r² + k2 r⁴ + k3 r⁶))/dr stays
            // positive out to it (so it is the root on the lens's own branch).
            let dd = &self.distortion;
            let monotone = |r_max: f64| {
                (0..=200).all(|i| {
                    let r2 = (r_max * i as f64 / 200.0).powi(2);
                    1.0 + r2 * (3.0 * dd.k1 + r2 * (5.0 * dd.k2 + r2 * 7.0 * dd.k3)) > 0.0
                })
            };
            let ok = self
                .undistort_normalised(px)
                .map(|p| (self.normalised_to_pixel(p) - px).norm() < 1e-6 && monotone(p.norm()));
            if ok != Some(true) {
                return Err(invalid(
                    "distortion",
                    format!("{d:?}"),
                    &format!(
                        "the distortion cannot be inverted at the image corner ({u}, {v}) px: check the signs and size of k1, k2, k3"
                    ),
                ));
            }
        }
        Ok(())
    }

    /// The camera centre in the world frame, −Rᵀ t \[m\].
    pub fn centre_m(&self) -> Vector3<f64> {
        -(self.rotation.transpose() * self.translation_m)
    }

    /// World → camera coordinates \[m\].
    pub fn to_camera(&self, x_world: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * x_world + self.translation_m
    }

    /// Normalised undistorted (x', y') → pixel, through the distortion.
    pub fn normalised_to_pixel(&self, p: Vector2<f64>) -> Vector2<f64> {
        let d = self.distortion.apply(p);
        Vector2::new(
            self.focal_px[0] * d.x + self.principal_point_px[0],
            self.focal_px[1] * d.y + self.principal_point_px[1],
        )
    }

    /// Pixel → normalised *distorted* (x'', y'').
    pub fn pixel_to_distorted(&self, px: Vector2<f64>) -> Vector2<f64> {
        Vector2::new(
            (px.x - self.principal_point_px[0]) / self.focal_px[0],
            (px.y - self.principal_point_px[1]) / self.focal_px[1],
        )
    }

    /// Pixel → normalised undistorted (x', y') (the iterative inverse of the distortion).
    pub fn undistort_normalised(&self, px: Vector2<f64>) -> Option<Vector2<f64>> {
        self.distortion.invert(self.pixel_to_distorted(px))
    }

    /// Pixel → the pixel an ideal (distortion-free) camera with the same intrinsics sees.
    pub fn undistort(&self, px: Vector2<f64>) -> Option<Vector2<f64>> {
        self.undistort_normalised(px).map(|p| {
            Vector2::new(
                self.focal_px[0] * p.x + self.principal_point_px[0],
                self.focal_px[1] * p.y + self.principal_point_px[1],
            )
        })
    }

    /// World → pixel; None for a point at or behind the camera plane (Z ≤ 1e-9 m).
    pub fn project(&self, x_world: &Vector3<f64>) -> Option<Vector2<f64>> {
        let c = self.to_camera(x_world);
        (c.z > 1e-9).then(|| self.normalised_to_pixel(Vector2::new(c.x / c.z, c.y / c.z)))
    }

    /// The ray through a pixel (undistorted), in the world frame.
    pub fn ray(&self, px: Vector2<f64>) -> Option<Ray> {
        let p = self.undistort_normalised(px)?;
        let d = self.rotation.transpose() * Vector3::new(p.x, p.y, 1.0);
        Some(Ray { origin_m: self.centre_m(), direction: d.normalize() })
    }

    /// The pixel's ray met with a plane: the world point it sees there.
    pub fn back_project(&self, px: Vector2<f64>, plane: &Plane) -> Option<Vector3<f64>> {
        self.ray(px)?.intersect(plane)
    }

    /// Whether a pixel position lies inside the image (pixel centres 0 … w − 1, 0 … h − 1,
    /// with the half-pixel border).
    pub fn contains(&self, px: Vector2<f64>) -> bool {
        let [w, h] = self.image_size_px;
        (-0.5..f64::from(w) - 0.5).contains(&px.x) && (-0.5..f64::from(h) - 0.5).contains(&px.y)
    }

    /// The local scale at a world point: metres per pixel of a displacement perpendicular to
    /// the line of sight (from the pinhole, distortion ignored: Z / fx).
    pub fn metres_per_px(&self, x_world: &Vector3<f64>) -> f64 {
        self.to_camera(x_world).z / self.focal_px[0]
    }

    /// The same camera at `factor` times the resolution (the same field of view): the image
    /// size rounded, the focal lengths scaled, the principal point scaled about the image's
    /// corner at (−½, −½) px (pixel centres at integers), the distortion and pose unchanged.
    /// What a calibration made at one resolution becomes for the image resized by `factor`.
    pub fn scaled(&self, factor: f64) -> Camera {
        let [w, h] = self.image_size_px;
        let size = [(f64::from(w) * factor).round().max(1.0) as u32, (f64::from(h) * factor).round().max(1.0) as u32];
        // The exact factor of each axis after rounding the size.
        let f = [f64::from(size[0]) / f64::from(w), f64::from(size[1]) / f64::from(h)];
        Camera {
            image_size_px: size,
            focal_px: [self.focal_px[0] * f[0], self.focal_px[1] * f[1]],
            principal_point_px: [
                (self.principal_point_px[0] + 0.5) * f[0] - 0.5,
                (self.principal_point_px[1] + 0.5) * f[1] - 0.5,
            ],
            ..self.clone()
        }
    }

    /// The same camera carried round the world line through `point_m` along `axis` by
    /// `angle_rad` (right-handed): it sees the world turned by −angle about that line, so a
    /// second view of a scene round the rod's base axis. The centre moves to Q (C − p) + p and
    /// R becomes R Qᵀ, Q the rotation about `axis`.
    pub fn turned_about(&self, point_m: &Vector3<f64>, axis: &Vector3<f64>, angle_rad: f64) -> Camera {
        let q = rodrigues(axis.normalize() * angle_rad);
        let centre = q * (self.centre_m() - point_m) + point_m;
        let rotation = self.rotation * q.transpose();
        Camera { rotation, translation_m: -(rotation * centre), ..self.clone() }
    }
}

/// R's rows, for messages.
pub(crate) fn rows(r: &Matrix3<f64>) -> [[f64; 3]; 3] {
    [[r[(0, 0)], r[(0, 1)], r[(0, 2)]], [r[(1, 0)], r[(1, 1)], r[(1, 2)]], [r[(2, 0)], r[(2, 1)], r[(2, 2)]]]
}

/// Rodrigues' formula: a rotation vector (axis × angle, OpenCV's `rvec`) → R.
pub fn rodrigues(rvec: Vector3<f64>) -> Matrix3<f64> {
    let theta = rvec.norm();
    if theta < 1e-300 {
        return Matrix3::identity();
    }
    let k = rvec / theta;
    let kx = Matrix3::new(0.0, -k.z, k.y, k.z, 0.0, -k.x, -k.y, k.x, 0.0);
    Matrix3::identity() + theta.sin() * kx + (1.0 - theta.cos()) * kx * kx
}
