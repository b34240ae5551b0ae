//! The photograph's pixels as the tracers see them: colour tests, chroma weights sampled and
//! summed across the rod, and the rod's connected component.

use std::collections::VecDeque;

use nalgebra::Vector2;

use crate::error::CameraError;
use crate::segment::ColourRange;

pub(super) struct Img<'a> {
    pub(super) raw: &'a [u8],
    pub(super) w: usize,
    pub(super) h: usize,
}

impl Img<'_> {
    pub(super) fn rgb(&self, x: usize, y: usize) -> [u8; 3] {
        let i = 3 * (y * self.w + x);
        [self.raw[i], self.raw[i + 1], self.raw[i + 2]]
    }
    pub(super) fn inside(&self, p: Vector2<f64>, margin: f64) -> bool {
        p.x >= margin && p.y >= margin && p.x <= self.w as f64 - 1.0 - margin && p.y <= self.h as f64 - 1.0 - margin
    }
}

/// The chroma weight field, evaluated lazily.
pub(super) struct Weights<'a> {
    pub(super) img: &'a Img<'a>,
    pub(super) w: [f32; 3],
    pub(super) floor: f32,
}

impl Weights<'_> {
    pub(super) fn at(&self, x: usize, y: usize) -> f32 {
        ColourRange::weight(&self.w, self.img.rgb(x, y), self.floor)
    }
    /// Bilinear.
    pub(super) fn sample(&self, p: Vector2<f64>) -> f64 {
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
    pub(super) fn across(&self, c: Vector2<f64>, d: Vector2<f64>, half_len: f64, half_w: f64) -> (f64, f64) {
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

/// The rod's connected component, seeded by the rod pixels nearest the base (a little ahead of
/// it along `d0`, out of the clamp): its pixel indices and mask. Refused when no rod pixel is
/// near the base, or the component is smaller than a rod width's square.
pub(super) fn rod_component(
    img: &Img,
    colour: &ColourRange,
    base_px: Vector2<f64>,
    d0: Vector2<f64>,
    width_px: f64,
) -> Result<(Vec<u32>, Vec<bool>), CameraError> {
    let (w, h) = (img.w, img.h);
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
            if dist <= seed_radius && dist < best && colour.contains(img.rgb(x as usize, y as usize)) {
                best = dist;
                seed = Some((x as usize, y as usize));
            }
        }
    }
    let Some(seed) = seed else { return Err(no_rod_at_base(img, colour, base_px)) };
    let (component, in_component) = flood(img, colour, seed);
    // A rod shows at least a rod width's square of pixels; a few stray pixels are not a rod.
    if (component.len() as f64) < width_px * width_px {
        return Err(no_rod_at_base(img, colour, base_px));
    }
    Ok((component, in_component))
}
