//! Two views against known geometry: a rod curving out of every plane, seen by two orthogonal
//! distorted cameras, comes back from its two image curves; a camera told a pose 5 mm off
//! moves the curve off the clamp by those 5 mm.

use nalgebra::{Matrix3, Vector2, Vector3};
use rodload_camera::model::{Camera, Distortion};
use rodload_camera::twoview::triangulate;

/// A 0.2 m rod leaving the origin along +z, bending in x and y.
fn curve(s: f64) -> Vector3<f64> {
    Vector3::new(0.05 * (1.0 - (s / 0.2).cos()), 0.02 * (s / 0.15).sin() * (s / 0.2), s)
}

fn camera(rotation: Matrix3<f64>, centre: Vector3<f64>) -> Camera {
    Camera {
        image_size_px: [1920, 1080],
        focal_px: [2000.0, 2003.0],
        principal_point_px: [962.5, 537.0],
        distortion: Distortion::from_array([-0.12, 0.05, 5e-4, -3e-4, 0.0]),
        rotation,
        translation_m: -(rotation * centre),
    }
}

/// The front view (along +y) and the side view (along −x), both 0.56 m away.
fn cameras() -> (Camera, Camera) {
    let front = camera(Matrix3::new(0.0, 0.0, 1.0, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0), Vector3::new(0.0, -0.56, 0.1));
    let side = camera(Matrix3::new(0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -1.0, 0.0, 0.0), Vector3::new(0.56, 0.0, 0.1));
    (front, side)
}

fn dense(n: usize) -> Vec<Vector3<f64>> {
    (0..=n).map(|i| curve(0.2 * i as f64 / n as f64)).collect()
}

fn distance(line: &[Vector3<f64>], q: &Vector3<f64>) -> f64 {
    line.windows(2)
        .map(|s| {
            let ab = s[1] - s[0];
            let t = ((q - s[0]).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0);
            (s[0] + ab * t - q).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn two_orthogonal_views_give_back_a_3d_curve() {
    let (front, side) = cameras();
    front.validate().expect("front");
    side.validate().expect("side");
    let truth = dense(8000);
    let a: Vec<Vector2<f64>> = dense(200).iter().map(|p| front.project(p).expect("in front")).collect();
    let b: Vec<Vector2<f64>> = dense(4000).iter().map(|p| side.project(p).expect("in front")).collect();
    assert!(a.iter().chain(&b).all(|p| front.contains(*p)), "both views see the whole rod");
    let t = triangulate(&front, &a, &side, &b).expect("triangulates");
    assert!(t.points_m.len() >= 195, "{} of 201 matched", t.points_m.len());
    // The second curve is a polyline 0.05 mm a chord: its sagitta (< 1e-8 m) bounds the error.
    let worst = t.points_m.iter().map(|p| distance(&truth, p)).fold(0.0, f64::max);
    assert!(worst < 1e-7, "worst {worst:e} m");
    assert!(t.ray_gap_m.iter().all(|g| *g < 1e-7));
    // Ordered from the clamp.
    assert!(t.points_m.windows(2).all(|w| w[1].z > w[0].z));
}

/// Matched along epipolar planes, the two rays always meet (both lie in the plane), so a wrong
/// pose is not seen in the rays' gap: it bends the triangulated curve, and shows at the clamp,
/// whose position is known — there a check catches it.
#[test]
fn a_wrong_pose_moves_the_curve_off_the_clamp() {
    let (front, side) = cameras();
    let a: Vec<Vector2<f64>> = dense(200).iter().map(|p| front.project(p).expect("in front")).collect();
    let b: Vec<Vector2<f64>> = dense(4000).iter().map(|p| side.project(p).expect("in front")).collect();
    // The side camera believed 5 mm off along world y (across its own image).
    let told = Camera { translation_m: side.translation_m - side.rotation * Vector3::new(0.0, 0.005, 0.0), ..side };
    let t = triangulate(&front, &a, &told, &b).expect("triangulates");
    assert!(t.ray_gap_m.iter().all(|g| *g < 1e-7), "the rays still meet");
    let base_off = t.points_m[0].norm();
    assert!((base_off - 0.005).abs() < 0.5e-3, "the first point {base_off:e} m from the clamp");
}
