//! Truth → photograph (`rodload render`): a scenario's true shape as a camera sees it. Harness
//! code (it draws the truth), so it lives in the app, not in rodload-camera.
//!
//! The scene, back to front: a light pegboard (holes on a 25.4 mm grid, 6.35 mm across, 15 mm
//! behind the rod's plane), an optional distractor (a green stroke on the board, away from the
//! rod), the pegs (white discs: each cylinder's cross-section at the rod's depth), the rod (a
//! tube of its real diameter, green like the paper's, Lambert-shaded under a light at the
//! camera), the clamp (a dark block the rod leaves from). Then optical blur (Gaussian, σ px),
//! sensor noise (Gaussian per channel, σ in 8-bit steps, from a ChaCha8 generator seeded with
//! [`RenderSpec::seed`]: two draws per 32-bit output, each the quantile of one of 2¹⁶
//! equiprobable bins, so the tails stop at ±4.3 σ) and 8-bit quantisation.
//!
//! Anti-aliasing is analytic: each pixel near the rod gets the exact box-filter coverage of the
//! tube across its axis (and the shading integrated over it), so the rod's chroma across a
//! pixel row is linear in the covered fraction, and sub-pixel extraction is meaningful. The
//! rod is projected through the camera's full model (distortion included) point by point along
//! a dense centreline; the board's holes and the pegs are discs at their centres' projections.

use image::RgbImage;
use nalgebra::{Vector2, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::camera::{Camera, Plane};
use crate::contact::Peg;

/// The photograph's settings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RenderSpec {
    /// Optical blur: Gaussian σ \[px\] (0: none).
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
        let (x0, x1) =
            ((c.x - r - 1.0).floor().max(0.0) as usize, ((c.x + r + 1.0).ceil().max(0.0) as usize).min(self.w));
        let (y0, y1) =
            ((c.y - r - 1.0).floor().max(0.0) as usize, ((c.y + r + 1.0).ceil().max(0.0) as usize).min(self.h));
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

    /// A shaded tube along an image polyline with per-vertex half-widths \[px\]; the far end is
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
            let (x0, x1) =
                ((a.x.min(b.x) - r).floor().max(bx0 as f64) as usize, ((a.x.max(b.x) + r).ceil() as usize).min(bx1));
            let (y0, y1) =
                ((a.y.min(b.y) - r).floor().max(by0 as f64) as usize, ((a.y.max(b.y) + r).ceil() as usize).min(by1));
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
                if d.is_nan() || d >= hw + 0.5 || hw <= 0.0 {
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

    /// Separable Gaussian blur, σ \[px\], edges clamped. Both passes are sums of shifted rows
    /// (axpy over contiguous slices, which the compiler vectorises).
    fn blur(&mut self, sigma: f64) {
        if sigma <= 0.0 {
            return;
        }
        let r = (3.0 * sigma).ceil() as usize;
        let k: Vec<f32> = (0..=2 * r)
            .map(|i| {
                let d = i as f64 - r as f64;
                (-(d * d) / (2.0 * sigma * sigma)).exp() as f32
            })
            .collect();
        let sum: f32 = k.iter().sum();
        let k: Vec<f32> = k.iter().map(|x| x / sum).collect();
        let (w, h) = (self.w, self.h);
        let row = 3 * w;
        let flat = self.px.as_flattened_mut();
        let mut tmp = vec![0.0f32; flat.len()];
        // Horizontal: the interior by shifted slices, the r pixels at each end clamped.
        for y in 0..h {
            let src = &flat[y * row..(y + 1) * row];
            let dst = &mut tmp[y * row..(y + 1) * row];
            if w > 2 * r {
                let n = 3 * (w - 2 * r);
                for (j, &kj) in k.iter().enumerate() {
                    for (d, s) in dst[3 * r..3 * r + n].iter_mut().zip(&src[3 * j..3 * j + n]) {
                        *d += kj * s;
                    }
                }
            }
            for x in (0..r.min(w)).chain(w.saturating_sub(r).max(r.min(w))..w) {
                for c in 0..3 {
                    let mut acc = 0.0;
                    for (j, &kj) in k.iter().enumerate() {
                        let xx = (x + j).saturating_sub(r).min(w - 1);
                        acc += kj * src[3 * xx + c];
                    }
                    dst[3 * x + c] = acc;
                }
            }
        }
        // Vertical: each output row a weighted sum of whole rows.
        for y in 0..h {
            let dst = &mut flat[y * row..(y + 1) * row];
            dst.fill(0.0);
            for (j, &kj) in k.iter().enumerate() {
                let yy = (y + j).saturating_sub(r).min(h - 1);
                for (d, s) in dst.iter_mut().zip(&tmp[yy * row..(yy + 1) * row]) {
                    *d += kj * s;
                }
            }
        }
    }
}

/// The standard normal quantile Φ⁻¹(p), 0 < p < 1 (Acklam's rational approximation, relative
/// error below 1.2e-9).
fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.38357751867269e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] =
        [-5.447609879822406e1, 1.615858368580409e2, -1.556989798598866e2, 6.680131188771972e1, -1.328068155288572e1];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [7.784695709041462e-3, 3.224671290700398e-1, 2.445134137142996, 3.754408661907416];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

/// Sensor noise: Gaussian draws as the quantiles of 2¹⁶ equiprobable bins (Φ⁻¹((i + ½)/2¹⁶)),
/// two per 32-bit ChaCha8 output: the normal law to within its bins, tails cut at ±4.3 σ.
struct Noise {
    table: Vec<f32>,
}

impl Noise {
    fn new(sd: f32) -> Self {
        Self { table: (0..1u32 << 16).map(|i| sd * normal_quantile((f64::from(i) + 0.5) / 65536.0) as f32).collect() }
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
        let stroke: Vec<Vector3<f64>> =
            (0..=50).map(|k| start + (e1 * 0.9 + e2 * 0.3).normalize() * (0.025 * k as f64 / 50.0)).collect();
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
    let mut out = RgbImage::new(w as u32, h as u32);
    let quantise = |v: f32| (v.clamp(0.0, 1.0) * 255.0).round() as u8;
    let src = cv.px.as_flattened();
    if spec.noise_dn > 0.0 {
        let noise = Noise::new((spec.noise_dn / 255.0) as f32);
        let dst = out.as_mut();
        for (d, s) in dst.chunks_mut(2).zip(src.chunks(2)) {
            let z = rng.next_u32();
            d[0] = quantise(s[0] + noise.table[(z & 0xffff) as usize]);
            if d.len() > 1 {
                d[1] = quantise(s[1] + noise.table[(z >> 16) as usize]);
            }
        }
    } else {
        for (d, s) in out.as_mut().iter_mut().zip(src) {
            *d = quantise(*s);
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

/// The scene of a scenario around its true centreline: the board faces the camera along the
/// pegs' axis (or, without pegs, the default extraction plane's normal).
pub fn scene<'a>(
    scenario: &'a crate::scenario::Scenario,
    camera: &Camera,
    centreline: &'a [Vector3<f64>],
) -> Scene<'a> {
    let t = scenario.base.rotation.column(2).into_owned();
    let board_normal = scenario.pegs.first().map(|p| p.axis).unwrap_or_else(|| {
        let v = camera.centre_m() - scenario.base.position_m;
        v - v.dot(&t) * t
    });
    Scene {
        centreline_m: centreline,
        diameter_m: seen_diameter_m(&scenario.rod),
        base_tangent: t,
        pegs: &scenario.pegs,
        board_normal,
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
    let scene = scene(scenario, camera, &centreline);
    Ok((render(camera, &scene, spec), centreline))
}

// ---------------------------------------------------------------------------------------------
// The camera in the harness (issue 25, item 3): a scenario's `[camera]` (or `[[camera]]` for two
// views) makes its observation a photograph of the truth, extracted as a user's would be.

/// A camera of a scenario (`[camera]`, or each `[[camera]]`):
///
/// ```toml
/// [camera]
/// file = "../../cameras/paper_1080p.toml"   # the true camera (relative to the scenario file)
/// blur_px = 0.7                             # optical blur σ [px] (default 0.7)
/// noise_dn = 2.0                            # sensor noise σ [8-bit steps] (default 2)
/// jpeg_quality = 90                         # optional: JPEG round trip (default: none, PNG)
/// distractor = false                        # a green mark on the board (default false)
/// method = "normal"                         # extraction: "normal" (default) or "window"
/// focal_error_fraction = 0.0                # calibration error: the extractor is told
/// position_error_m = [0, 0, 0]              #   fx, fy × (1 + e), the centre moved by this
/// rotation_error_rad = [0, 0, 0]            #   [m, world], R turned by this rotation vector
/// distortion_error = [0, 0, 0, 0, 0]        #   [rad, camera frame], k1 … k3 + these
/// ```
#[derive(Debug, Clone, PartialEq)]
pub struct CameraSetup {
    /// The camera file, as resolved.
    pub file: std::path::PathBuf,
    /// The true camera (the one that takes the photograph).
    pub camera: Camera,
    /// The rod's colour for the extractor (the file's `[segment]`, else green).
    pub colour: crate::camera::ColourRange,
    /// Optical blur σ \[px\].
    pub blur_px: f64,
    /// Sensor noise σ \[8-bit steps\].
    pub noise_dn: f64,
    /// JPEG quality of a round trip through JPEG (None: the 8-bit image as it is).
    pub jpeg_quality: Option<u8>,
    /// Whether a green mark is drawn on the board.
    pub distractor: bool,
    /// The extraction method.
    pub method: crate::camera::Method,
    /// What the extractor is told instead of the true camera.
    pub error: CalibrationError,
}

/// A calibration error: the camera the extractor is told is the true one with these changes.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct CalibrationError {
    /// fx and fy × (1 + e).
    pub focal_fraction: f64,
    /// The camera centre moved by this \[m\], world frame.
    pub position_m: Vector3<f64>,
    /// R turned by this rotation vector, camera frame: R' = Rodrigues(θ) R \[rad\].
    pub rotation_rad: Vector3<f64>,
    /// Added to k1, k2, p1, p2, k3.
    pub distortion: [f64; 5],
}

impl CalibrationError {
    /// Whether the extractor is told the true camera.
    pub fn is_zero(&self) -> bool {
        self.focal_fraction == 0.0
            && self.position_m == Vector3::zeros()
            && self.rotation_rad == Vector3::zeros()
            && self.distortion.iter().all(|d| *d == 0.0)
    }

    /// The camera told to the extractor.
    pub fn told(&self, camera: &Camera) -> Camera {
        if self.is_zero() {
            return camera.clone();
        }
        let rotation = crate::camera::model::rodrigues(self.rotation_rad) * camera.rotation;
        let centre = camera.centre_m() + self.position_m;
        let mut d = camera.distortion.to_array();
        for (k, e) in d.iter_mut().zip(self.distortion) {
            *k += e;
        }
        Camera {
            focal_px: camera.focal_px.map(|f| f * (1.0 + self.focal_fraction)),
            distortion: crate::camera::Distortion::from_array(d),
            rotation,
            translation_m: -(rotation * centre),
            ..camera.clone()
        }
    }
}

#[derive(Debug, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraTable {
    file: std::path::PathBuf,
    blur_px: Option<f64>,
    noise_dn: Option<f64>,
    jpeg_quality: Option<u8>,
    distractor: Option<bool>,
    method: Option<String>,
    focal_error_fraction: Option<f64>,
    position_error_m: Option<[f64; 3]>,
    rotation_error_rad: Option<[f64; 3]>,
    distortion_error: Option<Vec<f64>>,
}

/// Parse a method name (`normal`, `window`).
pub fn parse_method(s: &str) -> Option<crate::camera::Method> {
    match s {
        "normal" => Some(crate::camera::Method::Normal),
        "window" => Some(crate::camera::Method::Window),
        _ => None,
    }
}

/// A scenario's `camera` value (`[camera]`: one table; `[[camera]]`: one or two) → its cameras,
/// checked (`path`: the scenario file; camera files are found relative to it).
pub fn camera_setups(
    value: &toml::Value,
    path: &std::path::Path,
) -> Result<Vec<CameraSetup>, crate::error::ScenarioError> {
    use crate::error::ScenarioError;
    let invalid = |key: String, value: String, reason: String| ScenarioError::Invalid {
        path: path.to_path_buf(),
        key,
        value,
        reason,
    };
    let tables: Vec<(String, &toml::Value)> = match value {
        toml::Value::Table(_) => vec![("camera".into(), value)],
        toml::Value::Array(a) => a.iter().enumerate().map(|(i, v)| (format!("camera[{i}]"), v)).collect(),
        v => {
            return Err(invalid(
                "camera".into(),
                v.to_string(),
                "give a [camera] table, or [[camera]] tables for two views".into(),
            ));
        }
    };
    if !(1..=2).contains(&tables.len()) {
        return Err(invalid(
            "camera".into(),
            format!("{} tables", tables.len()),
            "give one camera (a rod bending in a plane) or two (two views, triangulated)".into(),
        ));
    }
    let dir = path.parent().unwrap_or(std::path::Path::new("."));
    let mut out = Vec::new();
    for (key, v) in tables {
        let t: CameraTable = v.clone().try_into().map_err(|e: toml::de::Error| ScenarioError::Parse {
            path: path.to_path_buf(),
            message: format!("in `{key}`: {}", e.to_string().trim_end()),
        })?;
        let file_path = dir.join(&t.file);
        let file = crate::camera::CameraFile::from_path(&file_path).map_err(|e| {
            invalid(
                format!("{key}.file"),
                t.file.display().to_string(),
                format!("{e} (the path is relative to the scenario file)"),
            )
        })?;
        let k = |name: &str| format!("{key}.{name}");
        let in_range = |name: &str, v: f64, lo: f64, hi: f64, unit: &str| {
            if v.is_finite() && (lo..=hi).contains(&v) {
                Ok(v)
            } else {
                Err(invalid(k(name), v.to_string(), format!("must lie in [{lo}, {hi}]{unit}")))
            }
        };
        let blur_px = in_range("blur_px", t.blur_px.unwrap_or(0.7), 0.0, 50.0, " px")?;
        let noise_dn = in_range("noise_dn", t.noise_dn.unwrap_or(2.0), 0.0, 50.0, " (8-bit steps)")?;
        if let Some(q) = t.jpeg_quality.filter(|q| !(1..=100).contains(q)) {
            return Err(invalid(k("jpeg_quality"), q.to_string(), "must lie in 1-100".into()));
        }
        let method = match t.method.as_deref() {
            None => crate::camera::Method::Normal,
            Some(m) => parse_method(m)
                .ok_or_else(|| invalid(k("method"), format!("{m:?}"), "must be \"normal\" or \"window\"".into()))?,
        };
        let focal_fraction = in_range("focal_error_fraction", t.focal_error_fraction.unwrap_or(0.0), -0.5, 0.5, "")?;
        let vec3 = |name: &str, a: Option<[f64; 3]>, most: f64, unit: &str| -> Result<Vector3<f64>, ScenarioError> {
            let a = a.unwrap_or([0.0; 3]);
            if a.iter().all(|x| x.is_finite() && x.abs() <= most) {
                Ok(Vector3::new(a[0], a[1], a[2]))
            } else {
                Err(invalid(
                    k(name),
                    format!("{a:?}"),
                    format!("each component must be finite and within ±{most}{unit}"),
                ))
            }
        };
        let position_m = vec3("position_error_m", t.position_error_m, 0.1, " m (keys are in metres: 1 mm is 1e-3)")?;
        let rotation_rad = vec3("rotation_error_rad", t.rotation_error_rad, 0.2, " rad")?;
        let mut distortion = [0.0; 5];
        if let Some(d) = &t.distortion_error {
            if d.len() > 5 || d.iter().any(|x| !x.is_finite()) {
                return Err(invalid(
                    k("distortion_error"),
                    format!("{d:?}"),
                    "give up to 5 finite values: k1, k2, p1, p2, k3".into(),
                ));
            }
            distortion[..d.len()].copy_from_slice(d);
        }
        let error = CalibrationError { focal_fraction, position_m, rotation_rad, distortion };
        let setup = CameraSetup {
            file: file_path,
            camera: file.camera,
            colour: file.segment.unwrap_or_default(),
            blur_px,
            noise_dn,
            jpeg_quality: t.jpeg_quality,
            distractor: t.distractor.unwrap_or(false),
            method,
            error,
        };
        setup.told().validate().map_err(|e| {
            invalid(
                key.clone(),
                "the calibration error".into(),
                format!("the camera told to the extractor is not valid: {e}"),
            )
        })?;
        out.push(setup);
    }
    if out.len() == 2 && out.iter().any(|c| c.method == crate::camera::Method::Window) {
        return Err(invalid(
            "camera[1].method".into(),
            "\"window\"".into(),
            "two views are triangulated from the `normal` method's sub-pixel centres: drop `method`".into(),
        ));
    }
    Ok(out)
}

impl CameraSetup {
    /// The camera the extractor is told.
    pub fn told(&self) -> Camera {
        self.error.told(&self.camera)
    }
}

/// The seed of view `k`'s sensor noise for an observation seed: `seed + k · 2³²` (view 0 uses
/// the observation's seed itself, as `rodload render --seed`).
pub fn view_seed(seed: u64, k: usize) -> u64 {
    seed.wrapping_add((k as u64) << 32)
}

/// Photograph the solved rod with each camera of `cameras` and extract its points as a user
/// would (one view: on the plane; two: triangulated), told each camera's calibration error.
/// `centreline_m`: the true centreline densely sampled, s = 0 … L ([`CENTRELINE_ROWS`]);
/// `points`: the points extracted (s = 0 … L, evenly). Every random draw is the sensor noise,
/// ChaCha8 seeded by [`view_seed`]`(seed, k)`.
pub fn photograph_and_extract(
    scenario: &crate::scenario::Scenario,
    cameras: &[CameraSetup],
    centreline_m: &[Vector3<f64>],
    seed: u64,
    points: usize,
) -> anyhow::Result<crate::camera::Extraction> {
    anyhow::ensure!((1..=2).contains(&cameras.len()), "{} cameras: give one or two", cameras.len());
    let images: Vec<RgbImage> = cameras
        .iter()
        .enumerate()
        .map(|(k, c)| -> anyhow::Result<RgbImage> {
            let sc = scene(scenario, &c.camera, centreline_m);
            let spec = RenderSpec {
                blur_px: c.blur_px,
                noise_dn: c.noise_dn,
                seed: view_seed(seed, k),
                distractor: c.distractor,
            };
            let img = render(&c.camera, &sc, &spec);
            Ok(match c.jpeg_quality {
                Some(q) => {
                    let mut buf = Vec::new();
                    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut buf, q).encode_image(&img)?;
                    image::load_from_memory(&buf)?.to_rgb8()
                }
                None => img,
            })
        })
        .collect::<anyhow::Result<_>>()?;
    let rod = crate::commands::extract::rod_geometry(scenario);
    let told: Vec<Camera> = cameras.iter().map(CameraSetup::told).collect();
    let opts = crate::camera::ExtractOptions {
        method: cameras[0].method,
        colour: cameras[0].colour,
        points: Some(points),
        ..Default::default()
    };
    let ex = if cameras.len() == 2 {
        crate::camera::extract_two_views([&images[0], &images[1]], [&told[0], &told[1]], &rod, &opts)?
    } else {
        crate::camera::extract(&images[0], &told[0], &rod, &opts)?
    };
    Ok(ex)
}

/// The observation of a photographed scenario (`scenario.cameras` not empty): the extracted
/// points with the arc lengths the extraction measured (told to the estimator, as
/// `extract`'s `s_m` column), with the truth there as the noise-free points (what a perfect fit reproduces). `positions`: the
/// truth's centreline at given arc lengths. `spec` gives the seed and the number of points
/// (its noise keys do not apply: the camera's errors replace them).
pub fn observe_photographed(
    scenario: &crate::scenario::Scenario,
    spec: &crate::observe::ObservationSpec,
    positions: impl Fn(&[f64]) -> anyhow::Result<Vec<Vector3<f64>>>,
) -> anyhow::Result<crate::observe::Observation> {
    let l = scenario.rod.length_m;
    // s_i = i L/(n − 1), the last exactly L (i L/(n − 1) may round past it).
    let evenly =
        |n: usize| -> Vec<f64> { (0..n).map(|i| if i + 1 == n { l } else { l * i as f64 / (n - 1) as f64 }).collect() };
    let dense_s = evenly(CENTRELINE_ROWS);
    let centreline = positions(&dense_s)?;
    let ex = photograph_and_extract(scenario, &scenario.cameras, &centreline, spec.seed, spec.points)?;
    let n = ex.points_m.len();
    anyhow::ensure!(n >= 3, "the extraction found {n} points: the fit needs at least 3");
    let s = ex.s_m.clone();
    let clean_m = positions(&s)?;
    Ok(crate::observe::Observation {
        spec: *spec,
        points_m: ex.points_m,
        nominal_s_m: s.clone(),
        true_s_m: s,
        clean_m,
        outlier: vec![false; n],
        measured_s_m: Some(ex.s_m),
    })
}

/// The observation of a solved scenario for `spec`: photographed and extracted when the
/// scenario has cameras ([`observe_photographed`]), else noise on points
/// ([`crate::truth::observe`]).
pub fn observe_scenario(
    scenario: &crate::scenario::Scenario,
    truth: &crate::truth::GroundTruth,
    spec: &crate::observe::ObservationSpec,
) -> anyhow::Result<crate::observe::Observation> {
    if scenario.cameras.is_empty() {
        return Ok(crate::truth::observe(scenario, truth, spec)?);
    }
    observe_photographed(scenario, spec, |s| Ok(truth.positions(scenario, s)?))
        .map_err(|e| e.context(format!("photographing {} (its [camera])", scenario.name)))
}
