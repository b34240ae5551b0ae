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

use std::collections::VecDeque;

use image::RgbImage;
use nalgebra::{Vector2, Vector3};

use crate::error::CameraError;
use crate::model::{Camera, Plane};
use crate::segment::ColourRange;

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

struct Img<'a> {
    raw: &'a [u8],
    w: usize,
    h: usize,
}

impl Img<'_> {
    fn rgb(&self, x: usize, y: usize) -> [u8; 3] {
        let i = 3 * (y * self.w + x);
        [self.raw[i], self.raw[i + 1], self.raw[i + 2]]
    }
    fn inside(&self, p: Vector2<f64>, margin: f64) -> bool {
        p.x >= margin && p.y >= margin && p.x <= self.w as f64 - 1.0 - margin && p.y <= self.h as f64 - 1.0 - margin
    }
}

/// The chroma weight field, evaluated lazily.
struct Weights<'a> {
    img: &'a Img<'a>,
    w: [f32; 3],
    floor: f32,
}

impl Weights<'_> {
    fn at(&self, x: usize, y: usize) -> f32 {
        ColourRange::weight(&self.w, self.img.rgb(x, y), self.floor)
    }
    /// Bilinear.
    fn sample(&self, p: Vector2<f64>) -> f64 {
        let (x0, y0) = (p.x.floor(), p.y.floor());
        if x0 < 0.0 || y0 < 0.0 || x0 + 1.0 >= self.img.w as f64 || y0 + 1.0 >= self.img.h as f64 {
            return 0.0;
        }
        let (fx, fy) = (p.x - x0, p.y - y0);
        let (x, y) = (x0 as usize, y0 as usize);
        let a = f64::from(self.at(x, y)) * (1.0 - fx) + f64::from(self.at(x + 1, y)) * fx;
        let b = f64::from(self.at(x, y + 1)) * (1.0 - fx) + f64::from(self.at(x + 1, y + 1)) * fx;
        a * (1.0 - fy) + b * fy
    }
    /// Chroma-weighted offset across `n` and the total weight, over the pixels whose centres
    /// lie within `half_len` along `d` and `half_w` across it from `c`.
    fn across(&self, c: Vector2<f64>, d: Vector2<f64>, half_len: f64, half_w: f64) -> (f64, f64) {
        let n = Vector2::new(-d.y, d.x);
        let r = half_len.hypot(half_w);
        let (x0, x1) = ((c.x - r).floor().max(0.0) as usize, ((c.x + r).ceil() as usize).min(self.img.w - 1));
        let (y0, y1) = ((c.y - r).floor().max(0.0) as usize, ((c.y + r).ceil() as usize).min(self.img.h - 1));
        let (mut sw, mut swo) = (0.0, 0.0);
        for y in y0..=y1 {
            for x in x0..=x1 {
                let q = Vector2::new(x as f64, y as f64) - c;
                let (a, o) = (q.dot(&d), q.dot(&n));
                if a.abs() <= half_len && o.abs() <= half_w {
                    let wt = f64::from(self.at(x, y));
                    sw += wt;
                    swo += wt * o;
                }
            }
        }
        (if sw > 0.0 { swo / sw } else { 0.0 }, sw)
    }
}

/// Extract the rod's centreline from one photograph.
pub fn extract(
    image: &RgbImage,
    camera: &Camera,
    rod: &RodGeometry,
    opts: &ExtractOptions,
) -> Result<Extraction, CameraError> {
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
    let plane = match opts.plane_normal {
        Some(n) => {
            let v = (camera.centre_m() - rod.base_m).normalize();
            if !(n.iter().all(|c| c.is_finite()) && n.norm() > 0.0) || n.normalize().dot(&v).abs() < 0.05 {
                return Err(CameraError::Invalid {
                    key: "--plane-normal".into(),
                    value: format!("{:?}", n.as_slice()),
                    reason: "must be a non-zero vector, and the plane must not be seen edge-on from the camera".into(),
                });
            }
            Plane { point_m: rod.base_m, normal: n.normalize() }
        }
        None => default_plane(camera, rod)?,
    };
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
    let width_px = rod.diameter_m / mpp;
    let img = Img { raw: image.as_raw(), w, h };

    // The rod's component, seeded by the rod pixels nearest the base (a little ahead of it, out
    // of the clamp).
    let seed_radius = (width_px + 3.0).max(4.0);
    let mut seed = None;
    let mut best = f64::INFINITY;
    let probe = base_px + d0 * (0.5 * width_px + 1.0);
    let r = seed_radius.ceil() as i64;
    for dy in -r..=r {
        for dx in -r..=r {
            let (x, y) = (probe.x.round() as i64 + dx, probe.y.round() as i64 + dy);
            if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
                continue;
            }
            let dist = (Vector2::new(x as f64, y as f64) - probe).norm();
            if dist <= seed_radius && dist < best && opts.colour.contains(img.rgb(x as usize, y as usize)) {
                best = dist;
                seed = Some((x as usize, y as usize));
            }
        }
    }
    let Some(seed) = seed else { return Err(no_rod_at_base(&img, &opts.colour, base_px)) };
    let (component, in_component) = flood(&img, &opts.colour, seed);
    // A rod shows at least a rod width's square of pixels; a few stray pixels are not a rod.
    if (component.len() as f64) < width_px * width_px {
        return Err(no_rod_at_base(&img, &opts.colour, base_px));
    }

    let pts = opts.points.unwrap_or_else(|| default_points(rod.length_m)).max(2);
    let spacing_m = rod.length_m / (pts - 1) as f64;
    const DECIMATE: usize = 8;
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
    // Back-projection.
    let mut dense_m = Vec::with_capacity(trace.centre.len() + 1);
    for p in &trace.centre {
        let x = camera.back_project(*p, &plane).ok_or_else(|| {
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
        match opts.method {
            Method::Normal => DECIMATE,
            Method::Window => 1,
        },
    );
    let arc_m = s.last().copied().unwrap_or(0.0)
        + match opts.method {
            // The window's first centroid lies half a window out of the clamp.
            Method::Window => dense_m.first().map_or(0.0, |p| (p - rod.base_m).norm()),
            Method::Normal => 0.0,
        };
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
            (dense_m.clone(), s.iter().map(|v| first + v).collect())
        }
        Method::Normal => {
            let p = resample(&dense_m, &s, pts);
            let at = even_arc_lengths(arc_m, p.len());
            (p, at)
        }
    };
    let reprojection_rms_px = {
        let mut ss = 0.0;
        for p in &points_m {
            let q = camera.project(p).unwrap_or(Vector2::new(f64::INFINITY, 0.0));
            ss += polyline_distance(&trace.centre, q).powi(2);
        }
        (ss / points_m.len().max(1) as f64).sqrt()
    };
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
    // The tips must correspond: the last point of each view that found its match in the
    // other lies at that view's tip (to the tip's own uncertainty). Two views that disagree
    // (a wrong pose, the camera files swapped, two different rods) match the first view's tip
    // into the middle of the second's curve, or leave one view's far end unmatched.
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
    // The curve starts at the clamp's cross-section: the first view's centre at the clamp has
    // no clean match (the second view's centreline starts there too, cut by the clamp), so the
    // first triangulated point lies about a pixel along the rod; without it every point would
    // sit that far along its nominal arc length. The curve is carried back along the base
    // tangent to the clamp's plane, keeping its offset across the rod: a pose error that shifts
    // the whole curve stays a shift (the fit's base pose takes it), not a kink at the clamp.
    let mut dense = Vec::with_capacity(t.points_m.len() + 1);
    let axis = rod.base_tangent.normalize();
    let along = (t.points_m[0] - rod.base_m).dot(&axis);
    if along > 1e-9 {
        dense.push(t.points_m[0] - axis * along);
    }
    dense.extend_from_slice(&t.points_m);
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

/// Why no rod pixel was found at the base: a colour that finds nothing, or a rod elsewhere.
fn no_rod_at_base(img: &Img, colour: &ColourRange, base_px: Vector2<f64>) -> CameraError {
    let mut nearest: Option<(f64, usize, usize)> = None;
    let mut count = 0usize;
    for y in (0..img.h).step_by(2) {
        for x in (0..img.w).step_by(2) {
            if colour.contains(img.rgb(x, y)) {
                count += 1;
                let d = (Vector2::new(x as f64, y as f64) - base_px).norm();
                if nearest.is_none_or(|n| d < n.0) {
                    nearest = Some((d, x, y));
                }
            }
        }
    }
    let range = format!(
        "hue {:.0}-{:.0}°, saturation {:.2}-{:.2}, value {:.2}-{:.2}",
        colour.hue_deg[0],
        colour.hue_deg[1],
        colour.saturation[0],
        colour.saturation[1],
        colour.value[0],
        colour.value[1]
    );
    match nearest {
        None => CameraError::Extract(format!(
            "the colour range ({range}) finds no pixel in the image: give the rod's colour with --colour \
             (HUE_LO-HUE_HI,SAT_LO-SAT_HI,VAL_LO-VAL_HI) or a [segment] table in the camera file"
        )),
        Some((d, x, y)) => CameraError::Extract(format!(
            "no rod pixels at the base, which projects at ({:.1}, {:.1}) px; the nearest of the {} pixels of the \
             colour ({range}) is at ({x}, {y}) px, {d:.0} px away: check the camera pose and the rod file's [base] \
             (or --colour, if that is not the rod)",
            base_px.x,
            base_px.y,
            count * 4
        )),
    }
}

/// The 8-connected component of colour pixels containing `seed`: its pixel indices and a mask.
fn flood(img: &Img, colour: &ColourRange, seed: (usize, usize)) -> (Vec<u32>, Vec<bool>) {
    let mut mask = vec![false; img.w * img.h];
    let mut out = Vec::new();
    let mut queue = VecDeque::new();
    mask[seed.1 * img.w + seed.0] = true;
    queue.push_back(seed);
    // A cap far above any rod (a colour range that takes the background stops here).
    let cap = img.w * img.h / 4;
    while let Some((x, y)) = queue.pop_front() {
        out.push((y * img.w + x) as u32);
        if out.len() >= cap {
            break;
        }
        for dy in -1i64..=1 {
            for dx in -1i64..=1 {
                let (nx, ny) = (x as i64 + dx, y as i64 + dy);
                if nx < 0 || ny < 0 || nx >= img.w as i64 || ny >= img.h as i64 {
                    continue;
                }
                let (nx, ny) = (nx as usize, ny as usize);
                let i = ny * img.w + nx;
                if !mask[i] && colour.contains(img.rgb(nx, ny)) {
                    mask[i] = true;
                    queue.push_back((nx, ny));
                }
            }
        }
    }
    // `mask` also marks queued pixels, all of which are in the component but for a capped run.
    (out, mask)
}

struct Trace {
    centre: Vec<Vector2<f64>>,
    windows: Vec<Vector2<f64>>,
    left_image: bool,
    gaps: usize,
}

/// Sub-pixel centres across the normal, every pixel along the rod; the tip at half chroma.
fn trace_normal(
    img: &Img,
    colour: &ColourRange,
    base: Vector2<f64>,
    d0: Vector2<f64>,
    width_px: f64,
    length_px: f64,
    max_gap: f64,
) -> Result<Trace, CameraError> {
    let wts = colour.chroma_weights().map(|x| x as f32);
    // The rod's chroma: the brightest weight just out of the clamp.
    let probe = Weights { img, w: wts, floor: 0.0 };
    let mut rod_chroma = 0.0f64;
    for k in 1..=4 {
        for o in -2..=2 {
            let p = base + d0 * (k as f64) + Vector2::new(-d0.y, d0.x) * (o as f64 * 0.25 * width_px);
            if img.inside(p, 1.0) {
                rod_chroma = rod_chroma.max(f64::from(probe.at(p.x.round() as usize, p.y.round() as usize)));
            }
        }
    }
    // The clamp hides the rod behind its base: rod chroma there means the base is placed
    // wrongly (the pose or [base] is off along the rod).
    let mut behind = 0.0f64;
    for k in 3..=6 {
        for o in -2..=2 {
            let p = base - d0 * (k as f64) + Vector2::new(-d0.y, d0.x) * (o as f64 * 0.25 * width_px);
            if img.inside(p, 1.0) {
                behind = behind.max(f64::from(probe.at(p.x.round() as usize, p.y.round() as usize)));
            }
        }
    }
    if rod_chroma > 0.0 && behind > 0.5 * rod_chroma {
        return Err(CameraError::Extract(format!(
            "the rod goes on behind where its base projects, ({:.1}, {:.1}) px, instead of leaving a clamp there: the \
             camera's rotation / translation_m or the rod file's [base] is off along the rod",
            base.x, base.y
        )));
    }
    // The floor: a tenth of the rod's chroma (removes the grey background and its noise, the
    // same at both edges, so the centre stays unbiased).
    let weights = Weights { img, w: wts, floor: (0.1 * rod_chroma) as f32 };
    let half_w = 0.5 * width_px + 3.0;
    let half_len = 1.5;
    let step = 1.0;
    let full = (0.9 * rod_chroma * width_px * 2.0 * half_len).max(1e-9);
    let lost = 0.3 * full;
    let mut centre = Vec::new();
    let mut windows = Vec::new();
    let (mut c, mut d) = (base, d0);
    let mut gaps = 0;
    let mut left_image = false;
    let max_steps = (3.0 * length_px) as usize + 100;
    // The first centre is the base itself, measured across.
    let mut pred = c;
    let mut gap_run = 0.0;
    let mut in_gap = false;
    let mut typical = 0.0f64;
    for _ in 0..max_steps {
        // The window may be clipped by the border (a rod close to the edge is still measured);
        // a centre within a pixel of it means the rod runs out of the picture.
        // (During a gap the search has passed the last rod pixel: the border ends it there.)
        if !img.inside(pred, 1.0) {
            left_image = !in_gap;
            break;
        }
        windows.push(pred);
        let (mut off, mut sw) = weights.across(pred, d, half_len, half_w);
        let mut q = pred + Vector2::new(-d.y, d.x) * off;
        if sw > lost {
            // Re-centre once: the window was placed on the prediction.
            (off, sw) = weights.across(q, d, half_len, half_w);
            q += Vector2::new(-d.y, d.x) * off;
        }
        // A window with clearly less chroma than the rod's usual is cut by something (a shadow,
        // glare, the tip): its centroid would lean to the side left in view, so it counts as a
        // gap (the tip's half-chroma search finds the end). The first centres, by the clamp,
        // set the usual.
        let whole = centre.len() < 3 || sw >= 0.75 * typical;
        if sw > lost && whole {
            typical = if centre.len() < 3 { typical.max(sw) } else { 0.9 * typical + 0.1 * sw };
            if in_gap {
                gaps += 1;
                in_gap = false;
            }
            gap_run = 0.0;
            centre.push(q);
            c = q;
            // The tangent from the centre about 4 rod widths back (smooths the noise).
            let back = (4.0 * width_px).max(6.0) as usize;
            if centre.len() > back {
                let t = q - centre[centre.len() - 1 - back];
                if t.norm() > 0.0 {
                    d = t.normalize();
                }
            }
            pred = c + d * step;
        } else {
            if centre.is_empty() && gap_run > 2.0 * width_px {
                break;
            }
            gap_run += step;
            in_gap = true;
            if gap_run > max_gap {
                break;
            }
            pred += d * step;
        }
    }
    if (centre.len() as f64) < 2.0 * width_px {
        return Err(CameraError::Extract(format!(
            "no rod pixels leave the clamp at ({:.1}, {:.1}) px along the base tangent: check the rod file's [base] \
             and the camera pose",
            base.x, base.y
        )));
    }
    if !left_image {
        // The tip: where the chroma summed across the rod falls to half, along d from the last
        // centre.
        let n = Vector2::new(-d.y, d.x);
        let across = |t: f64| -> f64 {
            let mut s = 0.0;
            let mut o = -half_w;
            while o <= half_w {
                s += weights.sample(c + d * t + n * o);
                o += 0.5;
            }
            s
        };
        let reference = (across(-3.0) + across(-2.0)) / 2.0;
        let mut t = -2.0;
        let mut prev = across(t);
        while t < 2.0 * width_px + 4.0 {
            let next = across(t + 0.25);
            if next < 0.5 * reference {
                let f = if prev > next { (prev - 0.5 * reference) / (prev - next) } else { 0.0 };
                let tip_t = t + 0.25 * f;
                if tip_t > 0.0 {
                    centre.push(c + d * tip_t);
                }
                break;
            }
            prev = next;
            t += 0.25;
        }
    }
    Ok(Trace { centre, windows, left_image, gaps })
}

/// The paper's sliding window: the centroid of the rod's pixels in a square window, then a
/// fixed step on in the direction from the previous centroid.
#[allow(clippy::too_many_arguments)]
fn trace_window(
    img: &Img,
    in_component: &[bool],
    base: Vector2<f64>,
    d0: Vector2<f64>,
    width_px: f64,
    step_px: f64,
    length_px: f64,
    max_gap: f64,
) -> Trace {
    let half = (width_px + 2.0).max(step_px * 0.5).ceil();
    let min_pixels = (0.25 * width_px * half).max(2.0);
    let mut centre: Vec<Vector2<f64>> = Vec::new();
    let mut windows = Vec::new();
    let (mut c, mut d) = (base + d0 * half, d0);
    let mut prev = base;
    let mut gaps = 0;
    let mut gap_run = 0.0;
    let mut left_image = false;
    let max_steps = (3.0 * length_px / step_px.max(1.0)) as usize + 100;
    for _ in 0..max_steps {
        if !img.inside(c, 1.0) {
            left_image = gap_run <= 0.0;
            break;
        }
        windows.push(c);
        let (x0, x1) = ((c.x - half).round().max(0.0) as usize, ((c.x + half).round() as usize).min(img.w - 1));
        let (y0, y1) = ((c.y - half).round().max(0.0) as usize, ((c.y + half).round() as usize).min(img.h - 1));
        let (mut n, mut sx, mut sy) = (0.0, 0.0, 0.0);
        for y in y0..=y1 {
            for x in x0..=x1 {
                if in_component[y * img.w + x] {
                    n += 1.0;
                    sx += x as f64;
                    sy += y as f64;
                }
            }
        }
        if n >= min_pixels {
            if gap_run > 0.0 {
                gaps += 1;
            }
            gap_run = 0.0;
            let m = Vector2::new(sx / n, sy / n);
            let t = m - prev;
            // At the tip the centroid stops advancing (or falls back): the end, not a turn.
            if !centre.is_empty() && t.dot(&d) < 0.25 * step_px {
                break;
            }
            if t.norm() > 1e-9 {
                d = t.normalize();
            }
            centre.push(m);
            prev = m;
            c = m + d * step_px;
        } else {
            gap_run += step_px;
            if gap_run > max_gap {
                break;
            }
            c += d * step_px;
        }
    }
    Trace { centre, windows, left_image, gaps }
}

/// Arc lengths along a polyline, from chords between every `m`-th point (and the last),
/// interpolated by index in between.
fn arc_lengths(p: &[Vector3<f64>], m: usize) -> Vec<f64> {
    let n = p.len();
    let mut s = vec![0.0; n];
    if n < 2 {
        return s;
    }
    let m = m.clamp(1, n - 1);
    let mut knots: Vec<usize> = (0..n).step_by(m).collect();
    if knots.last() != Some(&(n - 1)) {
        knots.push(n - 1);
    }
    let mut acc = 0.0;
    for k in knots.windows(2) {
        let (a, b) = (k[0], k[1]);
        let chord = (p[b] - p[a]).norm();
        for (i, si) in s.iter_mut().enumerate().take(b + 1).skip(a + 1) {
            *si = acc + chord * (i - a) as f64 / (b - a) as f64;
        }
        acc += chord;
    }
    s
}

/// The arc lengths of [`resample`]'s `count` points over an arc `total` \[m\].
fn even_arc_lengths(total: f64, count: usize) -> Vec<f64> {
    (0..count).map(|k| if k + 1 == count { total } else { total * k as f64 / (count - 1).max(1) as f64 }).collect()
}

/// `count` points evenly spaced in arc length from the polyline's start to its end (linear
/// between its vertices, whose arc lengths are `s`).
fn resample(p: &[Vector3<f64>], s: &[f64], count: usize) -> Vec<Vector3<f64>> {
    let total = s.last().copied().unwrap_or(0.0);
    if p.len() < 2 || total <= 0.0 {
        return p.to_vec();
    }
    let mut out = Vec::with_capacity(count);
    let mut j = 0;
    for k in 0..count {
        let target = total * k as f64 / (count - 1) as f64;
        while j + 2 < s.len() && s[j + 1] < target {
            j += 1;
        }
        let f = if s[j + 1] > s[j] { (target - s[j]) / (s[j + 1] - s[j]) } else { 0.0 };
        out.push(p[j] + (p[j + 1] - p[j]) * f.clamp(0.0, 1.0));
    }
    out
}

/// Distance from `q` to a polyline.
pub fn polyline_distance(line: &[Vector2<f64>], q: Vector2<f64>) -> f64 {
    if line.len() == 1 {
        return (line[0] - q).norm();
    }
    line.windows(2)
        .map(|s| {
            let (a, b) = (s[0], s[1]);
            let ab = b - a;
            let l2 = ab.norm_squared();
            let t = if l2 > 0.0 { ((q - a).dot(&ab) / l2).clamp(0.0, 1.0) } else { 0.0 };
            (a + ab * t - q).norm()
        })
        .fold(f64::INFINITY, f64::min)
}
