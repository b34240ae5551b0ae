//! Truth → photograph (`rodload render`): a scenario's true shape as a camera sees it. Harness
//! code (it draws the truth), so it lives in the app, not in rodload-camera.
//!
//! The scene, back to front: a light pegboard (holes on a 25.4 mm grid, 6.35 mm across, 15 mm
//! behind the rod's plane), an optional distractor (a green stroke on the board, away from the
//! rod), the pegs (white discs: each cylinder's cross-section at the rod's depth), the rod (a
//! tube of its real diameter, green like the paper's, Lambert-shaded under a light at the
//! camera), the clamp (a dark block the rod leaves from). Then optical blur (Gaussian, σ px),
//! sensor noise (Gaussian per channel, σ in 8-bit steps, from a ChaCha8 generator seeded with
//! [`RenderSpec::seed`]) and 8-bit quantisation.
//!
//! Anti-aliasing is analytic: each pixel near the rod gets the exact box-filter coverage of the
//! tube across its axis (and the shading integrated over it), so the rod's chroma across a
//! pixel row is linear in the covered fraction, and sub-pixel extraction is meaningful. The
//! rod is projected through the camera's full model (distortion included) point by point along
//! a dense centreline; the board's holes and the pegs are discs at their centres' projections.

use image::RgbImage;
use nalgebra::{Vector2, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::camera::{Camera, Plane};
use crate::contact::Peg;

/// The photograph's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderSpec {
    /// Optical blur: Gaussian σ [px] (0: none).
    pub blur_px: f64,
    /// Sensor noise: Gaussian σ per channel in 8-bit steps (0: none).
    pub noise_dn: f64,
    /// Seed of the noise (ChaCha8).
    pub seed: u64,
    /// Draw a green stroke on the board, away from the rod (a mark the extraction must not take).
    pub distractor: bool,
}

impl Default for RenderSpec {
    fn default() -> Self {
        Self { blur_px: 0.7, noise_dn: 2.0, seed: 1, distractor: false }
    }
}

/// The rod's paint (linear 0-1 RGB).
pub const ROD_RGB: [f32; 3] = [0.20, 0.62, 0.24];
const BOARD_RGB: [f32; 3] = [0.82, 0.80, 0.77];
const HOLE_RGB: [f32; 3] = [0.10, 0.09, 0.09];
const PEG_RGB: [f32; 3] = [0.96, 0.96, 0.95];
const CLAMP_RGB: [f32; 3] = [0.10, 0.10, 0.11];
/// Ambient and diffuse parts of the tube's shading.
const AMBIENT: f64 = 0.35;
const DIFFUSE: f64 = 0.65;

/// What the picture shows: the true centreline (clamp to tip) and what stands around it.
#[derive(Debug, Clone)]
pub struct Scene<'a> {
    /// The true centreline, s = 0 … L, densely sampled \[m\].
    pub centreline_m: &'a [Vector3<f64>],
    /// Rod diameter \[m\].
    pub diameter_m: f64,
    /// The base tangent (the clamp's axis).
    pub base_tangent: Vector3<f64>,
    /// The pegs.
    pub pegs: &'a [Peg],
    /// The board's normal (towards the camera side of the rod's plane is found here).
    pub board_normal: Vector3<f64>,
}

/// A float RGB canvas.
struct Canvas {
    w: usize,
    h: usize,
    px: Vec<[f32; 3]>,
}

impl Canvas {
    fn blend(&mut self, x: usize, y: usize, rgb: [f32; 3], alpha: f32) {
        let p = &mut self.px[y * self.w + x];
        for c in 0..3 {
            p[c] = p[c] * (1.0 - alpha) + rgb[c] * alpha;
        }
    }

    /// An anti-aliased disc (coverage from the distance to its edge).
    fn disc(&mut self, c: Vector2<f64>, r: f64, rgb: [f32; 3], rim: Option<[f32; 3]>) {
        let (x0, x1) = ((c.x - r - 1.0).floor().max(0.0) as usize, ((c.x + r + 1.0).ceil().max(0.0) as usize).min(self.w));
        let (y0, y1) = ((c.y - r - 1.0).floor().max(0.0) as usize, ((c.y + r + 1.0).ceil().max(0.0) as usize).min(self.h));
        for y in y0..y1 {
            for x in x0..x1 {
                let d = (Vector2::new(x as f64, y as f64) - c).norm();
                let a = (0.5 + r - d).clamp(0.0, 1.0) as f32;
                if a > 0.0 {
                    let col = match rim {
                        // A shaded rim on the outer fifth of the radius.
                        Some(rim) => {
                            let f = ((d / r - 0.8) / 0.2).clamp(0.0, 1.0) as f32;
                            [0, 1, 2].map(|k| rgb[k] * (1.0 - f) + rim[k] * f)
                        }
                        None => rgb,
                    };
                    self.blend(x, y, col, a);
                }
            }
        }
    }

    /// An anti-aliased convex polygon (vertices in order, either orientation).
    fn polygon(&mut self, v: &[Vector2<f64>], rgb: [f32; 3]) {
        let area: f64 = (0..v.len()).map(|i| v[i].perp(&v[(i + 1) % v.len()])).sum();
        let sign = if area >= 0.0 { 1.0 } else { -1.0 };
        let (mut lo, mut hi) = (Vector2::repeat(f64::INFINITY), Vector2::repeat(f64::NEG_INFINITY));
        for p in v {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let (x0, x1) = ((lo.x - 1.0).floor().max(0.0) as usize, ((hi.x + 1.0).ceil().max(0.0) as usize).min(self.w));
        let (y0, y1) = ((lo.y - 1.0).floor().max(0.0) as usize, ((hi.y + 1.0).ceil().max(0.0) as usize).min(self.h));
        for y in y0..y1 {
            for x in x0..x1 {
                let q = Vector2::new(x as f64, y as f64);
                // Signed distance inside: the smallest over the edges.
                let mut sd = f64::INFINITY;
                for i in 0..v.len() {
                    let (a, b) = (v[i], v[(i + 1) % v.len()]);
                    let e = b - a;
                    let l = e.norm();
                    if l > 0.0 {
                        sd = sd.min(sign * e.perp(&(q - a)) / l);
                    }
                }
                let a = (0.5 + sd).clamp(0.0, 1.0) as f32;
                if a > 0.0 {
                    self.blend(x, y, rgb, a);
                }
            }
        }
    }

    /// A shaded tube along an image polyline with per-vertex half-widths [px]; the far end is
    /// cut square, the near end is left open (under the clamp).
    fn tube(&mut self, line: &[Vector2<f64>], half_w: &[f64], rgb: [f32; 3]) {
        if line.len() < 2 {
            return;
        }
        let (mut lo, mut hi) = (Vector2::repeat(f64::INFINITY), Vector2::repeat(f64::NEG_INFINITY));
        let wmax = half_w.iter().copied().fold(0.0, f64::max);
        for p in line {
            lo = lo.inf(p);
            hi = hi.sup(p);
        }
        let m = wmax + 2.0;
        let bx0 = (lo.x - m).floor().max(0.0) as usize;
        let by0 = (lo.y - m).floor().max(0.0) as usize;
        let bx1 = ((hi.x + m).ceil().max(0.0) as usize).min(self.w);
        let by1 = ((hi.y + m).ceil().max(0.0) as usize).min(self.h);
        if bx1 <= bx0 || by1 <= by0 {
            return;
        }
        let bw = bx1 - bx0;
        // Per pixel of the box: the distance to the nearest segment, its half-width, and how far
        // past the tip (along the last segment) the pixel centre lies.
        let mut best = vec![(f64::INFINITY, 0.0f64, f64::NEG_INFINITY); bw * (by1 - by0)];
        let last = line.len() - 2;
        for i in 0..=last {
            let (a, b) = (line[i], line[i + 1]);
            let ab = b - a;
            let l2 = ab.norm_squared();
            if l2 <= 0.0 {
                continue;
            }
            let l = l2.sqrt();
            let r = half_w[i].max(half_w[i + 1]) + 1.5;
            let (x0, x1) = ((a.x.min(b.x) - r).floor().max(bx0 as f64) as usize, ((a.x.max(b.x) + r).ceil() as usize).min(bx1));
            let (y0, y1) = ((a.y.min(b.y) - r).floor().max(by0 as f64) as usize, ((a.y.max(b.y) + r).ceil() as usize).min(by1));
            for y in y0..y1 {
                for x in x0..x1 {
                    let q = Vector2::new(x as f64, y as f64);
                    let t_raw = (q - a).dot(&ab) / l2;
                    let past = if i == last { (t_raw - 1.0) * l } else { f64::NEG_INFINITY };
                    let t = if i == last { t_raw.max(0.0) } else { t_raw.clamp(0.0, 1.0) };
                    let d = (a + ab * t - q).norm();
                    let slot = &mut best[(y - by0) * bw + (x - bx0)];
                    if d < slot.0 {
                        let hw = half_w[i] + (half_w[i + 1] - half_w[i]) * t.min(1.0);
                        *slot = (d, hw, past);
                    }
                }
            }
        }
        // ∫ shade over u ∈ [u0, u1] (u = offset / half-width): AMBIENT u + DIFFUSE (u√(1−u²) + asin u)/2.
        let prim = |u: f64| AMBIENT * u + DIFFUSE * 0.5 * (u * (1.0 - u * u).max(0.0).sqrt() + u.asin());
        for y in by0..by1 {
            for x in bx0..bx1 {
                let (d, hw, past) = best[(y - by0) * bw + (x - bx0)];
                if !(d < hw + 0.5) || hw <= 0.0 {
                    continue;
                }
                let (lo_x, hi_x) = ((d - 0.5).max(-hw), (d + 0.5).min(hw));
                if hi_x <= lo_x {
                    continue;
                }
                let cover = hi_x - lo_x;
                let shade = hw * (prim(hi_x / hw) - prim(lo_x / hw));
                let along = (0.5 - past).clamp(0.0, 1.0);
                let alpha = (cover * along) as f32;
                if alpha <= 0.0 {
                    continue;
                }
                let s = (shade / cover) as f32;
                self.blend(x, y, [rgb[0] * s, rgb[1] * s, rgb[2] * s], alpha);
            }
        }
    }

    /// Separable Gaussian blur, σ [px], edges clamped.
    fn blur(&mut self, sigma: f64) {
        if sigma <= 0.0 {
            return;
        }
        let r = (3.0 * sigma).ceil() as isize;
        let k: Vec<f32> = (-r..=r).map(|i| (-(i * i) as f64 / (2.0 * sigma * sigma)).exp() as f32).collect();
        let sum: f32 = k.iter().sum();
        let k: Vec<f32> = k.iter().map(|x| x / sum).collect();
        let (w, h) = (self.w as isize, self.h as isize);
        let mut tmp = vec![[0.0f32; 3]; self.px.len()];
        for y in 0..h {
            let row = &self.px[(y * w) as usize..((y + 1) * w) as usize];
            let out = &mut tmp[(y * w) as usize..((y + 1) * w) as usize];
            for x in 0..w {
                let mut acc = [0.0f32; 3];
                for (j, kv) in k.iter().enumerate() {
                    let xx = (x + j as isize - r).clamp(0, w - 1) as usize;
                    let p = row[xx];
                    acc[0] += kv * p[0];
                    acc[1] += kv * p[1];
                    acc[2] += kv * p[2];
                }
                out[x as usize] = acc;
            }
        }
        for y in 0..h {
            for x in 0..w {
                let mut acc = [0.0f32; 3];
                for (j, kv) in k.iter().enumerate() {
                    let yy = (y + j as isize - r).clamp(0, h - 1) as usize;
                    let p = tmp[yy * w as usize + x as usize];
                    acc[0] += kv * p[0];
                    acc[1] += kv * p[1];
                    acc[2] += kv * p[2];
                }
                self.px[(y * w + x) as usize] = acc;
            }
        }
    }
}

/// The unit vectors (e1 along the base tangent, e2 across it in the board) and the board's
/// normal pointing to the camera.
fn board_frame(camera: &Camera, scene: &Scene, base: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>, Vector3<f64>) {
    let e1 = scene.base_tangent.normalize();
    let mut n = scene.board_normal - scene.board_normal.dot(&e1) * e1;
    if n.norm() < 1e-9 {
        n = e1.cross(&Vector3::x());
    }
    let mut n = n.normalize();
    if n.dot(&(camera.centre_m() - base)) < 0.0 {
        n = -n;
    }
    (e1, n.cross(&e1), n)
}

/// Draw the scene. Every random draw (the noise) comes from ChaCha8 seeded with `spec.seed`.
pub fn render(camera: &Camera, scene: &Scene, spec: &RenderSpec) -> RgbImage {
    let [w, h] = camera.image_size_px.map(|x| x as usize);
    let mut cv = Canvas { w, h, px: vec![BOARD_RGB; w * h] };
    let base = scene.centreline_m.first().copied().unwrap_or_default();
    let (e1, e2, n) = board_frame(camera, scene, &base);
    let board = Plane { point_m: base - 0.015 * n, normal: n };
    let px_of = |x: &Vector3<f64>| camera.project(x);
    let radius_px = |x: &Vector3<f64>, r: f64| r / camera.metres_per_px(x).max(1e-12);

    // The holes: over the board's part that the image sees.
    let (mut a0, mut a1, mut b0, mut b1) = (f64::INFINITY, f64::NEG_INFINITY, f64::INFINITY, f64::NEG_INFINITY);
    for (u, v) in [(0.0, 0.0), (w as f64 - 1.0, 0.0), (0.0, h as f64 - 1.0), (w as f64 - 1.0, h as f64 - 1.0)] {
        if let Some(p) = camera.back_project(Vector2::new(u, v), &board) {
            let q = p - board.point_m;
            a0 = a0.min(q.dot(&e1));
            a1 = a1.max(q.dot(&e1));
            b0 = b0.min(q.dot(&e2));
            b1 = b1.max(q.dot(&e2));
        }
    }
    let pitch = 0.0254;
    if a0.is_finite() && a1 - a0 < 1000.0 * pitch && b1 - b0 < 1000.0 * pitch {
        let (i0, i1) = ((a0 / pitch).floor() as i64 - 1, (a1 / pitch).ceil() as i64 + 1);
        let (j0, j1) = ((b0 / pitch).floor() as i64 - 1, (b1 / pitch).ceil() as i64 + 1);
        for i in i0..=i1 {
            for j in j0..=j1 {
                // Half a pitch off the clamp's axis, so the rod runs between two rows.
                let c = board.point_m + e1 * ((i as f64 + 0.5) * pitch) + e2 * ((j as f64 + 0.5) * pitch);
                if let Some(p) = px_of(&c) {
                    cv.disc(p, radius_px(&c, 3.175e-3), HOLE_RGB, None);
                }
            }
        }
    }
    let project_line = |pts: &[Vector3<f64>], d: f64| -> (Vec<Vector2<f64>>, Vec<f64>) {
        let mut line = Vec::with_capacity(pts.len());
        let mut hw = Vec::with_capacity(pts.len());
        for p in pts {
            if let Some(q) = px_of(p) {
                line.push(q);
                hw.push(radius_px(p, 0.5 * d));
            }
        }
        (line, hw)
    };
    if spec.distractor {
        // A 25 mm green stroke on the board, halfway along the rod, on the side the rod bends
        // away from.
        let tip = scene.centreline_m.last().copied().unwrap_or(base);
        let side = if (tip - base).dot(&e2) > 0.0 { -1.0 } else { 1.0 };
        let l = (tip - base).norm().max(0.05);
        let start = board.point_m + e1 * (0.45 * l) + e2 * (side * 0.06);
        let stroke: Vec<Vector3<f64>> = (0..=50).map(|k| start + (e1 * 0.9 + e2 * 0.3).normalize() * (0.025 * k as f64 / 50.0)).collect();
        let (line, hw) = project_line(&stroke, 2.0 * scene.diameter_m);
        cv.tube(&line, &hw, ROD_RGB);
    }
    for peg in scene.pegs {
        // The cross-section at the rod's depth (the centre's plane).
        if let Some(p) = px_of(&peg.center_m) {
            cv.disc(p, radius_px(&peg.center_m, peg.radius_m), PEG_RGB, Some([0.72, 0.72, 0.72]));
        }
    }
    // The rod, from 5 mm inside the clamp (along the base axis) to the tip.
    let mut rod_pts: Vec<Vector3<f64>> = (0..=10).map(|k| base - e1 * (0.005 * (10 - k) as f64 / 10.0)).collect();
    rod_pts.pop();
    rod_pts.extend_from_slice(scene.centreline_m);
    let (line, hw) = project_line(&rod_pts, scene.diameter_m);
    cv.tube(&line, &hw, ROD_RGB);
    // The clamp: a block 40 mm long, 16 mm wide, its face at the base.
    let corners = [(-0.04, -0.008), (0.0, -0.008), (0.0, 0.008), (-0.04, 0.008)];
    let quad: Vec<Vector2<f64>> = corners.iter().filter_map(|&(a, b)| px_of(&(base + e1 * a + e2 * b))).collect();
    if quad.len() == 4 {
        cv.polygon(&quad, CLAMP_RGB);
    }
    cv.blur(spec.blur_px);
    let mut rng = ChaCha8Rng::seed_from_u64(spec.seed);
    let sd = (spec.noise_dn / 255.0) as f32;
    let mut out = RgbImage::new(w as u32, h as u32);
    for (dst, src) in out.as_mut().chunks_exact_mut(3).zip(&cv.px) {
        for c in 0..3 {
            let noise: f32 = if sd > 0.0 {
                let z: f64 = StandardNormal.sample(&mut rng);
                sd * z as f32
            } else {
                0.0
            };
            dst[c] = ((src[c] + noise).clamp(0.0, 1.0) * 255.0).round() as u8;
        }
    }
    out
}

/// Rows of the true centreline drawn (s = 0 … L): 0.15 mm apart on a 0.3 m rod, so the
/// polyline's chords stray from the arc by under 1e-4 px.
pub const CENTRELINE_ROWS: usize = 2001;

/// The rod's diameter as the camera sees it: the circle's, or the larger side of a rectangle.
pub fn seen_diameter_m(rod: &crate::rod::Rod) -> f64 {
    match rod.section {
        crate::rod::Section::Circle { diameter_m } => diameter_m,
        crate::rod::Section::Rectangle { width_m, height_m } => width_m.max(height_m),
    }
}

/// Solve a scenario's truth (with [`CENTRELINE_ROWS`] rows) and photograph it: the image and
/// the true centreline drawn.
pub fn render_scenario(
    scenario: &crate::scenario::Scenario,
    camera: &Camera,
    spec: &RenderSpec,
) -> Result<(RgbImage, Vec<Vector3<f64>>), crate::error::ContactError> {
    let mut sc = scenario.clone();
    sc.solver.output_points = sc.solver.output_points.max(CENTRELINE_ROWS);
    let gt = crate::truth::solve(&sc)?;
    let centreline: Vec<Vector3<f64>> = gt.shape.iter().map(|s| s.p_m).collect();
    let board_normal = scenario.pegs.first().map(|p| p.axis).unwrap_or_else(|| {
        let t = scenario.base.rotation.column(2).into_owned();
        let v = camera.centre_m() - scenario.base.position_m;
        v - v.dot(&t) * t
    });
    let scene = Scene {
        centreline_m: &centreline,
        diameter_m: seen_diameter_m(&scenario.rod),
        base_tangent: scenario.base.rotation.column(2).into_owned(),
        pegs: &scenario.pegs,
        board_normal,
    };
    Ok((render(camera, &scene, spec), centreline))
}
