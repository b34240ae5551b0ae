//! Two photographs → one 3D centreline, triangulated ([`crate::twoview`]) and checked for views
//! that disagree.

use image::RgbImage;
use nalgebra::{Vector2, Vector3};

use super::curve::{arc_lengths, even_arc_lengths, polyline_distance, resample};
use super::{ExtractOptions, Extraction, Method, RodGeometry, default_points, extract};
use crate::error::CameraError;
use crate::model::Camera;
use crate::twoview::Triangulation;

/// How far the two views' triangulated clamp may lie from the known one before the views are
/// said to disagree: two rod diameters, and at least 1 mm.
pub fn two_view_base_tolerance_m(rod: &RodGeometry) -> f64 {
    (2.0 * rod.diameter_m).max(1e-3)
}

/// How far (along its image curve) a view's tip may lie beyond the last point matched in the
/// other view before the views are said to disagree: two rod widths (the end cap seen from
/// two directions), and at least 4 px.
pub fn two_view_tip_tolerance_px(rod_width_px: f64) -> f64 {
    (2.0 * rod_width_px).max(4.0)
}

/// Extract the rod's 3D centreline from two photographs of it (`normal` method): each view is
/// traced as by [`extract`] (and refused for the same reasons), the two image centrelines are
/// triangulated ([`crate::twoview::triangulate`]), and the result resampled from the clamp to
/// the tip. Refused as disagreeing views (a camera's pose or calibration off, the camera files
/// swapped, two different rods) when the triangulated clamp lies more than
/// [`two_view_base_tolerance_m`] from the known one, when either view's tip lies more than
/// [`two_view_tip_tolerance_px`] beyond its last point matched in the other, or when the
/// triangulated arc is longer than the rod by more than that base tolerance. Two pictures that
/// another 3D curve explains pass these checks: on a rod bending little, the two cameras of a
/// pair turned round the rod's axis, swapped, give a wrong curve of the right length.
pub fn extract_two_views(
    images: [&RgbImage; 2],
    cameras: [&Camera; 2],
    rod: &RodGeometry,
    opts: &ExtractOptions,
) -> Result<Extraction, CameraError> {
    let opts = ExtractOptions { method: Method::Normal, ..*opts };
    let view = |k: usize| {
        extract(images[k], cameras[k], rod, &opts).map_err(|e| match e {
            CameraError::Extract(m) => CameraError::Extract(format!("view {}: {m}", k + 1)),
            e => e,
        })
    };
    let (a, b) = (view(0)?, view(1)?);
    let t = crate::twoview::triangulate(cameras[0], &a.centreline_px, cameras[1], &b.centreline_px)?;
    let tol = check_base(&t, rod)?;
    check_tips(&a, &b, &t)?;
    let dense = carried_to_clamp(&t.points_m, rod);
    let s = arc_lengths(&dense, 8);
    let arc_m = s.last().copied().unwrap_or(0.0);
    // A rod does not stretch: a triangulated arc longer than the rod is two pictures that no
    // one rod explains (a wrong pose, two different rods).
    if arc_m > rod.length_m + tol {
        return Err(CameraError::Extract(format!(
            "the two views disagree: the triangulated centreline is {:.1} mm long, {:.1} mm more than the rod's \
             length_m {:.1} mm (more than {:.2} mm): check both cameras' rotation and translation_m, that each \
             --camera belongs to its --image, and that both photographs show the same rod",
            arc_m * 1e3,
            (arc_m - rod.length_m) * 1e3,
            rod.length_m * 1e3,
            tol * 1e3
        )));
    }
    let pts = opts.points.unwrap_or_else(|| default_points(rod.length_m)).max(2);
    let points_m = resample(&dense, &s, pts);
    let mut ss = 0.0;
    for p in &points_m {
        for (cam, line) in [(cameras[0], &a.centreline_px), (cameras[1], &b.centreline_px)] {
            let q = cam.project(p).unwrap_or(Vector2::new(f64::INFINITY, 0.0));
            ss += polyline_distance(line, q).powi(2);
        }
    }
    Ok(Extraction {
        reprojection_rms_px: (ss / (2 * points_m.len()).max(1) as f64).sqrt(),
        s_m: even_arc_lengths(arc_m, points_m.len()),
        points_m,
        centreline_px: a.centreline_px,
        window_path_px: a.window_path_px,
        component: a.component,
        plane: None,
        arc_m,
        gaps_bridged: a.gaps_bridged + b.gaps_bridged,
        rod_width_px: a.rod_width_px,
    })
}

/// The triangulated clamp must lie within [`two_view_base_tolerance_m`] of the known one:
/// that tolerance \[m\], or the views disagree.
fn check_base(t: &Triangulation, rod: &RodGeometry) -> Result<f64, CameraError> {
    let off = (t.points_m[0] - rod.base_m).norm();
    let tol = two_view_base_tolerance_m(rod);
    if off > tol {
        return Err(CameraError::Extract(format!(
            "the two views disagree: their centrelines meet {:.2} mm from the clamp (more than {:.2} mm): check both \
             cameras' rotation and translation_m, and that both see the same rod",
            off * 1e3,
            tol * 1e3
        )));
    }
    Ok(tol)
}

/// The tips must correspond: the last point of each view that found its match in the other
/// lies at that view's tip, within [`two_view_tip_tolerance_px`] (the tip's own uncertainty).
/// Two views that disagree (a wrong pose, the camera files swapped, two different rods) match
/// the first view's tip into the middle of the second's curve, or leave one view's far end
/// unmatched.
fn check_tips(a: &Extraction, b: &Extraction, t: &Triangulation) -> Result<(), CameraError> {
    let tail_px = |line: &[Vector2<f64>], from: f64| -> f64 {
        let j = from.floor().max(0.0) as usize;
        if j + 1 >= line.len() {
            return 0.0;
        }
        let f = from - j as f64;
        let mut d = (line[j + 1] - line[j]).norm() * (1.0 - f);
        for k in j + 1..line.len() - 1 {
            d += (line[k + 1] - line[k]).norm();
        }
        d
    };
    let a_tail = tail_px(&a.centreline_px, t.a_index.last().copied().unwrap_or(0) as f64);
    let b_tail = tail_px(&b.centreline_px, t.b_position.last().copied().unwrap_or(0.0));
    let tip_tol = [a.rod_width_px, b.rod_width_px].map(two_view_tip_tolerance_px);
    for (k, tail, tol) in [(1, a_tail, tip_tol[0]), (2, b_tail, tip_tol[1])] {
        if tail > tol {
            return Err(CameraError::Extract(format!(
                "the two views disagree: the rod's last {tail:.0} px in view {k} match nothing in view {} (more than \
                 {tol:.0} px, two rod widths): the tips do not correspond. Check that each --camera belongs to its \
                 --image (same order), both cameras' rotation and translation_m, and that both photographs show the \
                 same rod",
                3 - k
            )));
        }
    }
    Ok(())
}

/// The triangulated curve from the clamp's cross-section: the first view's centre at the
/// clamp has no clean match (the second view's centreline starts there too, cut by the
/// clamp), so the first triangulated point lies about a pixel along the rod; without it every
/// point would sit that far along its nominal arc length. The curve is carried back along the
/// base tangent to the clamp's plane, keeping its offset across the rod: a pose error that
/// shifts the whole curve stays a shift (the fit's base pose takes it), not a kink at the clamp.
fn carried_to_clamp(points_m: &[Vector3<f64>], rod: &RodGeometry) -> Vec<Vector3<f64>> {
    let mut dense = Vec::with_capacity(points_m.len() + 1);
    let axis = rod.base_tangent.normalize();
    let along = (points_m[0] - rod.base_m).dot(&axis);
    if along > 1e-9 {
        dense.push(points_m[0] - axis * along);
    }
    dense.extend_from_slice(points_m);
    dense
}
