//! One photograph + its camera + the rod's clamp → the rod's ordered centreline, in metres in
//! the world frame, from the clamp to the tip.
//!
//! 1. The image must have the camera file's size; the base must project inside it.
//! 2. The rod's pixels: an HSV colour box ([`ColourRange`]); the connected component that
//!    leaves the clamp (8-connected, from the rod pixels nearest the projected base) is the
//!    rod, so a mark of the same colour elsewhere is never taken.
//! 3. Ordering, from the projected base along the projected base tangent, by one of two methods:
//!    - [`Method::Window`], the paper's: a square window slides along; the centroid of the rod's
//!      pixels in it is a point, and the window moves a fixed distance on in the direction from
//!      the previous centroid to this one, until it holds no rod pixels;
//!    - [`Method::Normal`] (default): every pixel along the rod, the centre *across* the local
//!      normal as the centroid of the pixels' chroma (linear in the rod's coverage of each
//!      pixel, so sub-pixel), the tangent from the centres behind; at the end, the tip where the
//!      rod's chroma along its axis falls to half.
//!
//!    Short gaps (a peg's shadow, glare) are bridged: the search goes on straight ahead for up
//!    to [`ExtractOptions::max_gap_px`].
//! 4. One view: each image point is undistorted and its ray met with the rod's plane (default:
//!    through the clamp, containing the base axis, facing the camera as squarely as possible).
//! 5. The 3D curve is resampled from s = 0 at a fixed arc spacing, the tip last.

mod curve;
mod pixels;
mod trace;
mod two_views;

use image::RgbImage;
use nalgebra::{Vector2, Vector3};

use crate::error::CameraError;
use crate::model::{Camera, Plane};
use crate::segment::ColourRange;

use self::curve::{arc_lengths, even_arc_lengths, resample};
use self::pixels::{Img, rod_component};
use self::trace::{Trace, trace_normal, trace_window};

pub use self::curve::polyline_distance;
pub use self::two_views::{extract_two_views, two_view_base_tolerance_m, two_view_tip_tolerance_px};

/// How the image centreline is found.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Method {
    /// The paper's sliding window of pixel centroids (binary mask).
    Window,
    /// Sub-pixel centres across the local normal (chroma-weighted), the tip at half chroma.
    #[default]
    Normal,
}

impl std::fmt::Display for Method {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Window => "window",
            Self::Normal => "normal",
        })
    }
}

/// What the extraction knows of the rod: its length and diameter and its clamp (no loads, no
/// truth).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RodGeometry {
    /// Arc length L \[m\].
    pub length_m: f64,
    /// Diameter (the width seen in the picture) \[m\].
    pub diameter_m: f64,
    /// p(0): where the rod leaves the clamp \[m\].
    pub base_m: Vector3<f64>,
    /// The base tangent (unit), the direction the rod leaves the clamp in.
    pub base_tangent: Vector3<f64>,
}

/// The extraction's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ExtractOptions {
    /// Ordering method.
    pub method: Method,
    /// The rod's colour.
    pub colour: ColourRange,
    /// The rod's plane normal (default: facing the camera, containing the base axis).
    pub plane_normal: Option<Vector3<f64>>,
    /// Output points, s = 0 … L (default: 98 for a 0.2 m rod, 134 for 0.3 m, as the paper;
    /// else a 2.26 mm spacing).
    pub points: Option<usize>,
    /// Longest gap bridged \[px\] (default: four rod widths, at least 12 px).
    pub max_gap_px: Option<f64>,
}

impl Default for ExtractOptions {
    fn default() -> Self {
        Self {
            method: Method::Normal,
            colour: ColourRange::default(),
            plane_normal: None,
            points: None,
            max_gap_px: None,
        }
    }
}

/// An extracted centreline.
#[derive(Debug, Clone)]
pub struct Extraction {
    /// Ordered points, clamp to tip, world frame \[m\].
    pub points_m: Vec<Vector3<f64>>,
    /// Each point's arc length from the clamp, as measured along the extracted curve \[m\]
    /// (evenly spaced for `normal` and two views; for `window`, the first centroid's distance
    /// from the clamp, then the chords between centroids).
    pub s_m: Vec<f64>,
    /// The traced image centreline \[px\] (dense for `normal`, the centroids for `window`).
    pub centreline_px: Vec<Vector2<f64>>,
    /// The window centres \[px\] (the path the search took).
    pub window_path_px: Vec<Vector2<f64>>,
    /// The pixels of the rod's connected component (row-major indices).
    pub component: Vec<u32>,
    /// The plane the points were placed on (one view; None for two).
    pub plane: Option<Plane>,
    /// Arc covered from the clamp to the last point \[m\].
    pub arc_m: f64,
    /// RMS distance of the points' projections from the traced centreline \[px\].
    pub reprojection_rms_px: f64,
    /// Gaps bridged.
    pub gaps_bridged: usize,
    /// Rod width in the image at the base \[px\].
    pub rod_width_px: f64,
}

/// The default number of points for a rod of length `length_m`: the paper's 98 (0.2 m) and
/// 134 (0.3 m), else a 2.26 mm spacing (as the scenario files' `[observation] points`).
pub fn default_points(length_m: f64) -> usize {
    if (length_m - 0.2).abs() < 1e-9 {
        98
    } else if (length_m - 0.3).abs() < 1e-9 {
        134
    } else {
        ((length_m / 2.26e-3).round() as usize + 1).max(3)
    }
}

/// The default plane: through the clamp, containing the base tangent, its normal as close to
/// the line of sight as that allows.
pub fn default_plane(camera: &Camera, rod: &RodGeometry) -> Result<Plane, CameraError> {
    let t = rod.base_tangent.normalize();
    let v = (camera.centre_m() - rod.base_m).normalize();
    let n = v - v.dot(&t) * t;
    if n.norm() < 1e-3 {
        return Err(CameraError::Extract(
            "the camera looks along the rod's base axis, so no plane containing it faces the camera: give \
             --plane-normal"
                .into(),
        ));
    }
    Ok(Plane { point_m: rod.base_m, normal: n.normalize() })
}

/// Extract the rod's centreline from one photograph.
pub fn extract(
    image: &RgbImage,
    camera: &Camera,
    rod: &RodGeometry,
    opts: &ExtractOptions,
) -> Result<Extraction, CameraError> {
    check_inputs(image, camera, rod)?;
    let plane = rod_plane(camera, rod, opts.plane_normal)?;
    let (w, h) = (image.width() as usize, image.height() as usize);
    let (base_px, d0, mpp) = projected_base(camera, rod, (w, h))?;
    let width_px = rod.diameter_m / mpp;
    let img = Img { raw: image.as_raw(), w, h };
    let (component, in_component) = rod_component(&img, &opts.colour, base_px, d0, width_px)?;

    let pts = opts.points.unwrap_or_else(|| default_points(rod.length_m)).max(2);
    let spacing_m = rod.length_m / (pts - 1) as f64;
    let length_px = rod.length_m / mpp;
    let max_gap = opts.max_gap_px.unwrap_or((4.0 * width_px).max(12.0));
    let trace = match opts.method {
        Method::Normal => trace_normal(&img, &opts.colour, base_px, d0, width_px, length_px, max_gap)?,
        Method::Window => trace_window(&img, &in_component, base_px, d0, width_px, spacing_m / mpp, length_px, max_gap),
    };

    if trace.centre.len() < 2 {
        return Err(CameraError::Extract(format!(
            "no rod pixels leave the clamp at ({:.1}, {:.1}) px along the base tangent: check the rod file's [base] \
             and the camera pose",
            base_px.x, base_px.y
        )));
    }
    let BackProjected { dense_m, s, arc_m } = back_project(camera, &plane, rod, &trace, opts.method)?;
    if trace.left_image {
        return Err(CameraError::Extract(format!(
            "the rod leaves the image at ({:.0}, {:.0}) px, {:.1} mm along its {:.1} mm: move the camera back or \
             turn it so the whole rod is in view",
            trace.centre.last().map_or(0.0, |p| p.x),
            trace.centre.last().map_or(0.0, |p| p.y),
            arc_m * 1e3,
            rod.length_m * 1e3
        )));
    }
    let (points_m, s_m) = match opts.method {
        Method::Window => {
            let first = arc_m - s.last().copied().unwrap_or(0.0);
            (dense_m, s.iter().map(|v| first + v).collect())
        }
        Method::Normal => {
            let p = resample(&dense_m, &s, pts);
            let at = even_arc_lengths(arc_m, p.len());
            (p, at)
        }
    };
    let reprojection_rms_px = reprojection_rms_px(camera, &points_m, &trace.centre);
    Ok(Extraction {
        points_m,
        s_m,
        centreline_px: trace.centre,
        window_path_px: trace.windows,
        component,
        plane: Some(plane),
        arc_m,
        reprojection_rms_px,
        gaps_bridged: trace.gaps,
        rod_width_px: width_px,
    })
}

/// The image must have the camera file's size, the rod a finite, positive length and diameter.
fn check_inputs(image: &RgbImage, camera: &Camera, rod: &RodGeometry) -> Result<(), CameraError> {
    let (w, h) = (image.width() as usize, image.height() as usize);
    let [cw, ch] = camera.image_size_px;
    if (w, h) != (cw as usize, ch as usize) {
        return Err(CameraError::Image {
            path: Default::default(),
            reason: format!(
                "it is {w}×{h} px but the camera file says {cw}×{ch}: use the calibration made at this resolution \
                 (for a resized image scale focal_px and principal_point_px by the same factor)"
            ),
        });
    }
    if !(rod.length_m.is_finite() && rod.length_m > 0.0 && rod.diameter_m.is_finite() && rod.diameter_m > 0.0) {
        return Err(CameraError::Invalid {
            key: "rod".into(),
            value: format!("length {} m, diameter {} m", rod.length_m, rod.diameter_m),
            reason: "must be finite and positive".into(),
        });
    }
    Ok(())
}

/// The rod's plane: through the clamp with the given normal (which the camera must not see
/// edge-on), else [`default_plane`].
fn rod_plane(camera: &Camera, rod: &RodGeometry, normal: Option<Vector3<f64>>) -> Result<Plane, CameraError> {
    match normal {
        Some(n) => {
            let v = (camera.centre_m() - rod.base_m).normalize();
            if !(n.iter().all(|c| c.is_finite()) && n.norm() > 0.0) || n.normalize().dot(&v).abs() < 0.05 {
                return Err(CameraError::Invalid {
                    key: "--plane-normal".into(),
                    value: format!("{:?}", n.as_slice()),
                    reason: "must be a non-zero vector, and the plane must not be seen edge-on from the camera".into(),
                });
            }
            Ok(Plane { point_m: rod.base_m, normal: n.normalize() })
        }
        None => default_plane(camera, rod),
    }
}

/// The base projected into the `w` × `h` image, the image direction d0 of the base tangent
/// there, and the metres per pixel at the base.
fn projected_base(
    camera: &Camera,
    rod: &RodGeometry,
    (w, h): (usize, usize),
) -> Result<(Vector2<f64>, Vector2<f64>, f64), CameraError> {
    let t0 = rod.base_tangent.normalize();
    let base_px = camera.project(&rod.base_m);
    let base_px = match base_px {
        Some(p) if camera.contains(p) => p,
        _ => {
            return Err(CameraError::Extract(format!(
                "the rod's base {:?} m projects at {}, outside the {w}×{h} image: check the camera's rotation and \
                 translation_m, and the rod file's [base]",
                rod.base_m.as_slice(),
                base_px.map_or("a point behind the camera".to_string(), |p| format!("({:.1}, {:.1}) px", p.x, p.y))
            )));
        }
    };
    let mpp = camera.metres_per_px(&rod.base_m);
    let ahead = camera
        .project(&(rod.base_m + t0 * (4.0 * mpp)))
        .ok_or_else(|| CameraError::Extract("the rod's base axis points behind the camera".into()))?;
    let d0 = (ahead - base_px).normalize();
    if !(d0.x.is_finite() && d0.y.is_finite()) {
        return Err(CameraError::Extract(
            "the rod's base axis points at the camera: view the rod from its side".into(),
        ));
    }
    Ok((base_px, d0, mpp))
}

/// The traced centres on the rod's plane \[m\].
struct BackProjected {
    /// The centres back-projected.
    dense_m: Vec<Vector3<f64>>,
    /// Their arc lengths from the first \[m\].
    s: Vec<f64>,
    /// The arc from the clamp to the last \[m\].
    arc_m: f64,
}

/// The traced centres back-projected onto the rod's plane, with their arc lengths.
fn back_project(
    camera: &Camera,
    plane: &Plane,
    rod: &RodGeometry,
    trace: &Trace,
    method: Method,
) -> Result<BackProjected, CameraError> {
    const DECIMATE: usize = 8;
    let mut dense_m = Vec::with_capacity(trace.centre.len() + 1);
    for p in &trace.centre {
        let x = camera.back_project(*p, plane).ok_or_else(|| {
            CameraError::Extract(format!("the ray through ({:.1}, {:.1}) px misses the rod's plane", p.x, p.y))
        })?;
        dense_m.push(x);
    }
    // Arc lengths from the clamp: over chords of every `DECIMATE`-th centre (≈ 8 px), so that
    // the centres' noise (≈ 0.05 px from one pixel to the next) does not lengthen the arc
    // (it would by ≈ 0.2 %); the chords fall short of the arc by κ²c²/24 only (2e-5 of it for
    // a 2 mm chord on a 0.1 m radius). Centres between two chord ends get their arc length by
    // index.
    let s = arc_lengths(
        &dense_m,
        match method {
            Method::Normal => DECIMATE,
            Method::Window => 1,
        },
    );
    let arc_m = s.last().copied().unwrap_or(0.0)
        + match method {
            // The window's first centroid lies half a window out of the clamp.
            Method::Window => dense_m.first().map_or(0.0, |p| (p - rod.base_m).norm()),
            Method::Normal => 0.0,
        };
    Ok(BackProjected { dense_m, s, arc_m })
}

/// RMS distance \[px\] from the projected points to the image centreline.
fn reprojection_rms_px(camera: &Camera, points_m: &[Vector3<f64>], centre: &[Vector2<f64>]) -> f64 {
    let mut ss = 0.0;
    for p in points_m {
        let q = camera.project(p).unwrap_or(Vector2::new(f64::INFINITY, 0.0));
        ss += polyline_distance(centre, q).powi(2);
    }
    (ss / points_m.len().max(1) as f64).sqrt()
}
